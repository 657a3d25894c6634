"""Camera drivers behind one OpenNI-style interface (see :mod:`semloc.drivers.base`)."""
from semloc.drivers.base import CameraIntrinsics, Driver, DriverError, Frame, VideoMode

__all__ = ["CameraIntrinsics", "Driver", "DriverError", "Frame", "VideoMode"]
