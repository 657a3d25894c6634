"""The driver abstraction, in the spirit of OpenNI2's Device/VideoStream.

Every camera source (the Xtion through OpenNI2, an MCAP recording, later a ROS
topic or an .oni file) implements :class:`Driver`; consumers see only
:class:`Frame`. This module imports neither semloc.core nor semloc.perception.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass, field
from typing import Iterator, Optional

import numpy as np

from semloc.errors import SemlocError


class DriverError(SemlocError, RuntimeError):
    """A driver failure with a message that names the device, file or mode."""


class DriverTimeout(DriverError):
    """``read(timeout=...)`` found no frame in time; the stream is still alive.

    Distinct from end of stream (``read`` returns None) so that a live camera
    that is reconnecting does not end an iteration.
    """


@dataclass(frozen=True)
class VideoMode:
    width: int
    height: int
    fps: int
    pixel_format: str  # "rgb8" for colour, "depth_1_mm" for depth

    @property
    def name(self) -> str:
        return {(320, 240): "QVGA", (640, 480): "VGA"}.get((self.width, self.height), f"{self.width}x{self.height}")

    def __str__(self) -> str:
        return f"{self.name} {self.width}x{self.height}@{self.fps}Hz {self.pixel_format}"

    def same_geometry(self, other: "VideoMode") -> bool:
        """Same resolution and frame rate (pixel format ignored)."""
        return (self.width, self.height, self.fps) == (other.width, other.height, other.fps)

    @classmethod
    def parse(cls, spec: "str | VideoMode", pixel_format: str = "rgb8") -> "VideoMode":
        """``"VGA"``, ``"QVGA"``, ``"640x480"``, ``"640x480@30"`` (30 Hz default) or a VideoMode."""
        if isinstance(spec, VideoMode):
            return spec
        text = str(spec).strip()
        named = {"QVGA": (320, 240), "VGA": (640, 480), "SXGA": (1280, 1024)}
        head, _, fps_text = text.partition("@")
        fps_text = fps_text.lower().removesuffix("hz").strip()
        if head.upper() in named:
            w, h = named[head.upper()]
        else:
            try:
                w_text, h_text = head.lower().split("x")
                w, h = int(w_text), int(h_text)
            except ValueError:
                raise DriverError(
                    f"cannot parse video mode {spec!r}: use QVGA, VGA, WxH or WxH@FPS (e.g. 640x480@30)"
                ) from None
        try:
            fps = int(fps_text) if fps_text else 30
        except ValueError:
            raise DriverError(f"cannot parse frame rate in video mode {spec!r}") from None
        return cls(w, h, fps, pixel_format)


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics of the colour camera (depth registered to it)."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    @classmethod
    def xtion(cls, width: int = 640, height: int = 480) -> "CameraIntrinsics":
        """Nominal Asus Xtion intrinsics (58° H-FOV), scaled to the resolution."""
        s = width / 640.0
        return cls(width, height, 570.3 * s, 570.3 * s, (width - 1) / 2.0, (height - 1) / 2.0)

    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


@dataclass
class Frame:
    """One synchronized RGB-D frame.

    color: H×W×3 uint8, RGB.  depth: H×W uint16, millimetres, 0 = no reading.
    stamp_ns: capture time in nanoseconds.  seq: sequence number of the source.
    odom_heading: robot heading (rad, odometry frame) at the frame, when the
    source has odometry; odom_xy: the odometry position (x, y) in metres
    (odometry frame) of the same message.  truth: ground truth (``{"node", "supernode",
    "scene"}``) when the source is a labelled recording.  extras: anything
    else a source carries (e.g. ``cmd_vel``).
    """

    color: np.ndarray
    depth: np.ndarray
    stamp_ns: int
    seq: int
    intrinsics: CameraIntrinsics
    odom_heading: Optional[float] = None
    truth: Optional[dict] = None
    extras: dict = field(default_factory=dict)
    odom_xy: Optional[tuple] = None

    @property
    def t(self) -> float:
        return self.stamp_ns * 1e-9


class Driver(abc.ABC):
    """open(device) -> video_modes() -> start(mode) -> read()* -> close().

    Also a context manager (``with`` opens it when not yet open and always
    closes it) and an iterator over frames (ends at end of stream).
    Implementations set ``self._is_open`` in open()/close().
    """

    @abc.abstractmethod
    def open(self, device_id: str | None = None) -> None: ...

    @abc.abstractmethod
    def video_modes(self) -> list[VideoMode]: ...

    @abc.abstractmethod
    def start(self, mode: VideoMode | None = None) -> None: ...

    @abc.abstractmethod
    def read(self, timeout: float | None = None) -> Optional[Frame]:
        """The next synchronized frame, or None at end of stream."""

    @abc.abstractmethod
    def close(self) -> None: ...

    #: True for sources that end (recordings); False for live cameras.
    finite: bool = False

    @property
    def is_open(self) -> bool:
        return bool(getattr(self, "_is_open", False))

    def __enter__(self):
        if not self.is_open:
            self.open()
        return self

    def __exit__(self, *exc):
        self.close()
        return False

    def __iter__(self) -> Iterator[Frame]:
        while True:
            frame = self.read()
            if frame is None:
                return
            yield frame
