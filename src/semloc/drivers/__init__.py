"""Camera drivers behind one OpenNI-style interface (see :mod:`semloc.drivers.base`).

``open_driver("openni2://#1")`` opens the Xtion, ``open_driver("run.mcap")`` or
``open_driver("run.bag")`` a recording; all hand out the same :class:`Frame`.
``recording_driver(path)`` picks the MCAP or rosbag driver by the file's content.  The driver classes are
imported lazily, so ``import semloc.drivers`` needs neither OpenNI2 nor mcap.
"""
from semloc.drivers.base import CameraIntrinsics, Driver, DriverError, DriverTimeout, Frame, VideoMode
from semloc.drivers.recording import recording_driver
from semloc.drivers.registry import available_drivers, make_driver, open_driver, register_driver, unregister_driver

__all__ = [
    "CameraIntrinsics", "Driver", "DriverError", "DriverTimeout", "Frame", "VideoMode",
    "BagReplayDriver", "MCAPReplayDriver", "OpenNI2Driver",
    "available_drivers", "make_driver", "open_driver", "recording_driver", "register_driver", "unregister_driver",
]


def __getattr__(name):
    if name == "MCAPReplayDriver":
        from semloc.drivers.mcap_replay import MCAPReplayDriver

        return MCAPReplayDriver
    if name == "BagReplayDriver":
        from semloc.drivers.bag_replay import BagReplayDriver

        return BagReplayDriver
    if name == "OpenNI2Driver":
        from semloc.drivers.openni2 import OpenNI2Driver

        return OpenNI2Driver
    raise AttributeError(f"module 'semloc.drivers' has no attribute {name!r}")
