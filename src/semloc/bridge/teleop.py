"""The laptop side of teleoperation: :class:`TeleopClient` (no terminal needed).

It claims the robot's single-driver lease, holds a liveliness token so the
bridge sees it leave, and sends ``cmd_vel`` at a steady rate (the bridge's
deadman stops the robot when these stop). Keys map to target velocities:

    w / s   faster forward / backward (one linear step)
    a / d   turn left / right (one angular step)
    space   stop (targets to zero)
    q       quit (release the robot)
"""
from __future__ import annotations

import os
import threading
import time
from typing import Callable, Optional

from . import wire
from .bridge import qos
from .motion import Profile, VelocityLimiter
from .session import Keys


class TeleopRefused(RuntimeError):
    """The robot is driven by someone else, refused us, or did not answer."""


class TeleopClient:
    def __init__(self, session, robot: str, profile: Optional[Profile] = None, rate_hz: float = 20.0,
                 linear_step: Optional[float] = None, angular_step: Optional[float] = None,
                 driver_id: Optional[int] = None, clock: Callable[[], float] = time.monotonic):
        self.session = session
        self.keys = Keys(robot)
        self.robot = robot
        self.profile = profile or Profile()
        self.rate_hz = float(rate_hz)
        if not self.rate_hz > 1.0 / self.profile.deadman_timeout:
            raise ValueError(f"send rate {rate_hz} Hz is too slow for a {self.profile.deadman_timeout} s deadman")
        self.linear_step = linear_step if linear_step is not None else self.profile.max_linear / 5
        self.angular_step = angular_step if angular_step is not None else self.profile.max_angular / 5
        self.driver_id = driver_id if driver_id is not None else int.from_bytes(os.urandom(8), "little") or 1
        self.clock = clock
        self.target = (0.0, 0.0)
        self.limiter = VelocityLimiter(self.profile)
        self.sent = 0
        self.seq = 0
        self.holder: Optional[int] = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: Optional[threading.Thread] = None
        self._token = None
        self._pub = session.declare_publisher(self.keys.cmd_vel, **qos("cmd_vel"))

    # ------------------------------------------------------------ lease
    def _claim_query(self, release: bool, timeout: float):
        self.seq += 1
        payload = wire.encode_claim(self.seq, time.time(), self.driver_id, release)
        replies = self.session.get(self.keys.claim, payload=payload, timeout=timeout)
        for reply in replies:
            if reply.ok is not None:
                msg = wire.Decoder()(reply.ok.payload.to_bytes(), expect=wire.CLAIM_REPLY)
                if msg is not None:
                    return msg
            elif reply.err is not None:
                raise TeleopRefused(f"robot {self.robot!r} refused the claim: "
                                    f"{reply.err.payload.to_bytes().decode('utf-8', 'replace')}")
        return None

    def claim(self, timeout: float = 2.0) -> bool:
        """Take the robot's lease. Raises :class:`TeleopRefused` when another driver holds it
        or when no bridge answers within ``timeout``."""
        if self._token is None:
            self._token = self.session.liveliness().declare_token(self.keys.driver(self.driver_id))
        msg = self._claim_query(False, timeout)
        if msg is None:
            raise TeleopRefused(f"no bridge for robot {self.robot!r} answered on {self.keys.claim} within {timeout} s")
        self.holder = msg.holder
        if not msg.granted:
            raise TeleopRefused(f"robot {self.robot!r} refused: {msg.reason}")
        return True

    # ------------------------------------------------------------ commands
    def send(self, v: float, w: float, release: bool = False):
        """Send one command now (clamped to the profile's limits)."""
        now = self.clock()
        if release:
            self.limiter.stop(now)
            v = w = 0.0
        else:
            v, w = self.limiter(v, w, now)
        self.seq += 1
        self._pub.put(wire.encode_cmd_vel(self.seq, time.time(), self.driver_id, v, w, release))
        self.sent += 1
        return v, w

    def set_target(self, v: float, w: float):
        p = self.profile
        with self._lock:
            self.target = (max(-p.max_linear, min(p.max_linear, v)), max(-p.max_angular, min(p.max_angular, w)))

    def key(self, k: str) -> bool:
        """Apply one key; returns False for quit."""
        v, w = self.target
        if k in ("w", "W"):
            v += self.linear_step
        elif k in ("s", "S"):
            v -= self.linear_step
        elif k in ("a", "A"):
            w += self.angular_step
        elif k in ("d", "D"):
            w -= self.angular_step
        elif k == " ":
            v = w = 0.0
        elif k in ("q", "Q", "\x03", "\x04"):
            return False
        else:
            return True
        self.set_target(round(v, 6), round(w, 6))
        return True

    def start(self):
        """Claim the robot and start sending the target at ``rate_hz``."""
        self.claim()
        self._stop.clear()
        self._thread = threading.Thread(target=self._loop, name="teleop-sender", daemon=True)
        self._thread.start()

    def _loop(self):
        period = 1.0 / self.rate_hz
        nxt = time.monotonic()
        while not self._stop.is_set():
            with self._lock:
                v, w = self.target
            try:
                self.send(v, w)
            except Exception:
                pass  # a closed session: the bridge's deadman takes over
            nxt += period
            self._stop.wait(max(0.0, nxt - time.monotonic()))

    def pause(self):
        """Stop sending without releasing (what a frozen laptop looks like)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None

    def close(self, release: bool = True):
        """Stop sending, release the lease (zero velocity at once) and drop the token."""
        self.pause()
        if release:
            try:
                self.send(0.0, 0.0, release=True)
            except Exception:
                pass
        for ent in (self._token, self._pub):
            if ent is not None:
                try:
                    ent.undeclare()
                except Exception:
                    pass
        self._token = None

    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.close()
