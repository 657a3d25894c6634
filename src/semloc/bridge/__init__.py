"""semloc.bridge: the robot's Zenoh link to monitors and teleop (layer 5, no ROS).

* :class:`Bridge` (robot side) publishes pose, posteriors, scene and status,
  serves the map and the full node posterior, and turns teleop commands into
  ``on_cmd_vel(linear_x, angular_z)`` through :class:`TeleopLease` (the pure
  teleop state machine: a lease whose secret only its driver holds, clamping,
  deadman, zero-hold, release, expiry, link drop);
* :class:`MonitorClient` and :class:`TeleopClient` (laptop side) are what
  ``semloc monitor`` and ``semloc teleop`` run;
* :mod:`semloc.bridge.wire` is the byte-level format of docs/bridge.md.

Zenoh is imported only when a session is opened, so ``wire`` works without it.
"""
from . import wire
from .errors import BridgeError, SessionError
from .lease import TeleopLease
from .motion import Profile, VelocityLimiter, load_profile
from .session import Keys, make_config

__all__ = ["Bridge", "BridgeError", "SessionError", "MonitorClient", "TeleopClient", "TeleopLease", "TeleopRefused", "Keys", "Profile",
           "VelocityLimiter", "load_profile", "make_config", "wire"]


def __getattr__(name):  # lazy: importing semloc.bridge.wire must not need zenoh
    if name == "Bridge":
        from .bridge import Bridge

        return Bridge
    if name == "MonitorClient":
        from .monitor import MonitorClient

        return MonitorClient
    if name in ("TeleopClient", "TeleopRefused"):
        from . import teleop

        return getattr(teleop, name)
    raise AttributeError(name)
