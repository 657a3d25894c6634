"""Decoding of ROS 1 image messages into the arrays a :class:`Frame` carries.

Works on any object with the sensor_msgs field names (a genpy message from a
recording, a rospy message from a live topic), so the MCAP replay driver and
a future ROS-topic driver share it.  Vectorised only: ``np.frombuffer`` +
reshape for raw images, ``cv2.imdecode`` for JPEG/PNG.

* colour -> H×W×3 uint8 RGB (``rgb8``, ``bgr8``, ``rgba8``, ``bgra8``,
  ``mono8``; CompressedImage JPEG/PNG as image_transport writes it).
* depth -> H×W uint16 millimetres, 0 = no reading (``16UC1``/``mono16`` in
  mm; ``32FC1`` in metres is converted; CompressedImage PNG with or without
  image_transport's 12-byte compressedDepth header).
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from semloc.drivers.base import CameraIntrinsics, DriverError

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_JPEG_MAGIC = b"\xff\xd8"
#: image_transport's compressedDepth ConfigHeader: int32 format + float32 depthParam[2].
COMPRESSED_DEPTH_HEADER = 12

_CHANNELS = {"rgb8": 3, "bgr8": 3, "rgba8": 4, "bgra8": 4, "mono8": 1, "8UC1": 1, "8UC3": 3}


class ImageDecodeError(DriverError, ValueError):
    """The message is not a decodable colour/depth image; the text says why."""


#: Largest image decoded (pixels) and largest side: a message may claim any uint32 size.
MAX_PIXELS = 1 << 26
MAX_SIDE = 1 << 15


def check_size(width, height, what: str) -> tuple[int, int]:
    """(width, height) of an image message, refused when empty or beyond MAX_SIDE / MAX_PIXELS."""
    try:
        w, h = int(width), int(height)
    except (TypeError, ValueError, OverflowError):
        raise ImageDecodeError(f"{what}: size {width!r}x{height!r} is not a pair of integers") from None
    if w <= 0 or h <= 0:
        raise ImageDecodeError(f"{what}: image is empty ({w}x{h})")
    if w > MAX_SIDE or h > MAX_SIDE or w * h > MAX_PIXELS:
        raise ImageDecodeError(f"{what}: image of {w}x{h} pixels is larger than the limit "
                               f"({MAX_SIDE} a side, {MAX_PIXELS} pixels)")
    return w, h


def encoded_size(data: bytes) -> Optional[tuple[int, int]]:
    """(width, height) a PNG or JPEG declares in its header, None when it has no readable header."""
    b = data if isinstance(data, bytes) else bytes(data)
    if b[:8] == _PNG_MAGIC and len(b) >= 24 and b[12:16] == b"IHDR":
        return int.from_bytes(b[16:20], "big"), int.from_bytes(b[20:24], "big")
    if b[:2] == _JPEG_MAGIC:
        i = 2
        while i + 9 < len(b):
            if b[i] != 0xFF:
                return None
            marker = b[i + 1]
            if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                i += 2
                continue
            seg = int.from_bytes(b[i + 2:i + 4], "big")
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):  # a start of frame
                return int.from_bytes(b[i + 7:i + 9], "big"), int.from_bytes(b[i + 5:i + 7], "big")
            if seg < 2:
                return None
            i += 2 + seg
    return None


def _check_encoded(data, what: str) -> None:
    size = encoded_size(data)
    if size is None:
        raise ImageDecodeError(f"{what}: not a PNG or JPEG (no image header)")
    check_size(size[0], size[1], what)


def _cv2():
    import cv2  # imported lazily: only compressed images need it

    return cv2


def _rows(data, height: int, step: int, row_bytes: int, what: str) -> np.ndarray:
    try:
        buf = np.frombuffer(data, dtype=np.uint8)
    except (TypeError, ValueError):
        raise ImageDecodeError(f"{what}: image data is not a byte buffer") from None
    if step < row_bytes or buf.size < step * height:
        raise ImageDecodeError(
            f"{what}: {buf.size} data bytes for {height} rows of step {step} (need {max(step, row_bytes) * height})"
        )
    return buf[: step * height].reshape(height, step)[:, :row_bytes]


def decode_color_image(msg) -> np.ndarray:
    """sensor_msgs/Image -> H×W×3 uint8 RGB."""
    enc = msg.encoding
    w, h = check_size(msg.width, msg.height, f"colour image {enc!r}")
    ch = _CHANNELS.get(enc)
    if ch is None:
        raise ImageDecodeError(f"colour image encoding {enc!r} not supported (use rgb8, bgr8, rgba8, bgra8 or mono8)")
    rows = _rows(msg.data, h, int(msg.step), w * ch, f"colour image {w}x{h} {enc}")
    img = rows.reshape(h, w, ch)
    if enc == "rgb8" or enc == "8UC3":
        out = img
    elif enc == "bgr8":
        out = img[:, :, ::-1]
    elif enc == "rgba8":
        out = img[:, :, :3]
    elif enc == "bgra8":
        out = img[:, :, 2::-1]
    else:  # mono
        out = np.repeat(img, 3, axis=2)
    # a fresh, writable array (np.frombuffer on the message bytes is read-only)
    return np.array(out, dtype=np.uint8, order="C", copy=True)


def decode_depth_image(msg) -> np.ndarray:
    """sensor_msgs/Image (16UC1 mm or 32FC1 m) -> H×W uint16 mm."""
    enc = msg.encoding
    w, h = check_size(msg.width, msg.height, f"depth image {enc!r}")
    big = bool(msg.is_bigendian)
    if enc in ("16UC1", "mono16"):
        rows = _rows(msg.data, h, int(msg.step), w * 2, f"depth image {w}x{h} {enc}")
        depth = rows.view(">u2" if big else "<u2").reshape(h, w)
        return depth.astype(np.uint16, copy=True)
    if enc == "32FC1":
        rows = _rows(msg.data, h, int(msg.step), w * 4, f"depth image {w}x{h} {enc}")
        metres = rows.view(">f4" if big else "<f4").reshape(h, w)
        return metres_to_mm(metres)
    raise ImageDecodeError(f"depth image encoding {enc!r} not supported (use 16UC1 in mm or 32FC1 in m)")


def metres_to_mm(metres: np.ndarray) -> np.ndarray:
    mm = np.nan_to_num(np.asarray(metres, dtype=np.float32) * 1000.0, nan=0.0, posinf=0.0, neginf=0.0)
    mm = np.rint(mm)
    mm[(mm < 0) | (mm > 65535)] = 0
    return mm.astype(np.uint16)


def decode_compressed_color(msg) -> np.ndarray:
    """sensor_msgs/CompressedImage (JPEG or PNG of bgr8/rgb8/mono8) -> H×W×3 uint8 RGB.

    image_transport's format string is ``"<orig encoding>; jpeg compressed
    <coded encoding>"``; the coded pixels are BGR for colour, as cv2 writes them.
    """
    cv2 = _cv2()
    try:
        data = np.frombuffer(msg.data, dtype=np.uint8)
    except (TypeError, ValueError):
        raise ImageDecodeError(f"compressed colour image ({msg.format!r}) data is not a byte buffer") from None
    if data.size == 0:
        raise ImageDecodeError(f"compressed colour image ({msg.format!r}) has no data")
    _check_encoded(msg.data, f"compressed colour image ({msg.format!r})")  # its size before decoding it
    img = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ImageDecodeError(f"compressed colour image ({msg.format!r}) is not a decodable JPEG/PNG")
    fmt = (msg.format or "").lower()
    coded = fmt.split("compressed", 1)[1].strip() if "compressed" in fmt else "bgr8"
    if img.ndim == 2:
        return np.ascontiguousarray(np.repeat(img[:, :, None], 3, axis=2))
    if img.dtype != np.uint8:
        raise ImageDecodeError(f"compressed colour image ({msg.format!r}) is {img.dtype}, expected 8-bit")
    if img.shape[2] == 4:
        img = img[:, :, :3]
    if coded.startswith("rgb"):
        # cv2 treated the stored channels as BGR, i.e. they are already in the message order.
        return np.ascontiguousarray(img)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def decode_compressed_depth(msg) -> np.ndarray:
    """sensor_msgs/CompressedImage with a lossless 16-bit PNG of the depth (mm) -> H×W uint16.

    Accepts image_transport's compressedDepth layout (12-byte ConfigHeader
    before the PNG) and a bare PNG.  The quantised 32FC1 compressedDepth
    variant is refused (it is lossy).
    """
    try:
        raw = bytes(msg.data) if not isinstance(msg.data, (bytes, bytearray, memoryview)) else msg.data
    except (TypeError, ValueError):
        raise ImageDecodeError(f"compressed depth image ({msg.format!r}) data is not a byte buffer") from None
    mv = memoryview(raw)
    if bytes(mv[:8]) == _PNG_MAGIC:
        payload = mv
    elif bytes(mv[COMPRESSED_DEPTH_HEADER:COMPRESSED_DEPTH_HEADER + 8]) == _PNG_MAGIC:
        payload = mv[COMPRESSED_DEPTH_HEADER:]
    else:
        raise ImageDecodeError(
            f"compressed depth image ({msg.format!r}) holds no PNG (neither at byte 0 nor after the "
            f"{COMPRESSED_DEPTH_HEADER}-byte compressedDepth header)"
        )
    fmt = (msg.format or "").lower()
    if fmt.startswith("32fc1"):
        raise ImageDecodeError(f"compressed depth format {msg.format!r} (quantised 32FC1) not supported; record 16UC1")
    cv2 = _cv2()
    _check_encoded(bytes(payload), f"compressed depth image ({msg.format!r})")
    img = cv2.imdecode(np.frombuffer(payload, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ImageDecodeError(f"compressed depth image ({msg.format!r}) PNG does not decode")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise ImageDecodeError(
            f"compressed depth image ({msg.format!r}) decodes to {img.dtype} {img.shape}, expected 16-bit single channel"
        )
    return img


def decode_color(msg) -> np.ndarray:
    """Raw or compressed colour message -> RGB array (dispatch on the fields present)."""
    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        return decode_compressed_color(msg)
    return decode_color_image(msg)


def decode_depth(msg) -> np.ndarray:
    if hasattr(msg, "format") and not hasattr(msg, "encoding"):
        return decode_compressed_depth(msg)
    return decode_depth_image(msg)


def stamp_ns(header) -> int:
    """std_msgs/Header stamp -> integer nanoseconds."""
    st = header.stamp
    return int(st.secs) * 1_000_000_000 + int(st.nsecs)


def intrinsics_from_camera_info(info, width: int | None = None, height: int | None = None) -> CameraIntrinsics:
    """sensor_msgs/CameraInfo -> CameraIntrinsics, scaled to the image when sizes differ.

    A CameraInfo with an all-zero K (uncalibrated) yields the nominal Xtion
    intrinsics for the image size.
    """
    K = list(info.K)
    w_info, h_info = int(info.width), int(info.height)
    width = width or w_info
    height = height or h_info
    if (len(K) != 9 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in K) or K[0] <= 0
            or K[4] <= 0 or w_info <= 0 or h_info <= 0):
        return CameraIntrinsics.xtion(width, height)
    sx, sy = width / w_info, height / h_info
    return CameraIntrinsics(width, height, K[0] * sx, K[4] * sy, K[2] * sx, K[5] * sy)


def yaw_of_quaternion(q) -> float:
    """Heading (rotation about z) of a geometry_msgs/Quaternion."""
    x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
