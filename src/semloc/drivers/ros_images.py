"""The one ROS 1 message <-> numpy converter: images, camera_info, odometry, stamps.

Every reader of ROS messages uses this module: the MCAP and ``.bag`` replay
drivers (messages decoded by mcap_ros1 or by Debian's rosbag) and the ROS
nodes (rospy messages, through :mod:`semloc.ros.convert`).  It works on any
object with the sensor_msgs / nav_msgs field names (duck-typed: genpy, rospy,
mcap_ros1 and rosbag messages alike) and never imports rospy.  Vectorised
only: ``np.frombuffer`` + reshape for raw images, ``cv2.imdecode`` for
JPEG/PNG.

What comes out (the arrays a :class:`semloc.drivers.Frame` carries):

* colour -> H×W×3 uint8 RGB, C-contiguous and writable.  Raw encodings
  ``rgb8``, ``bgr8``, ``rgba8``, ``bgra8`` (alpha dropped), ``mono8`` /
  ``8UC1`` (grey repeated into 3 channels), ``8UC3`` (read as rgb8);
  sensor_msgs/CompressedImage JPEG or PNG as image_transport's
  ``compressed`` transport writes it (format ``"rgb8; jpeg compressed
  bgr8"``, older bare ``"jpeg"``/``"png"``).
* depth -> H×W uint16 millimetres, 0 = no reading.  Raw ``16UC1`` /
  ``mono16`` (mm, either byte order), ``32FC1`` (metres); CompressedImage
  from image_transport's ``compressedDepth`` transport (12-byte ConfigHeader,
  then a PNG: 16UC1 directly, 32FC1 as quantised inverse depth) and a bare
  16-bit PNG (the ``compressed`` transport of a 16UC1 image).

**The one rule for depth that a uint16 millimetre image cannot hold**
(:func:`metres_to_mm`): a value that is not finite (NaN, ±inf: what depth
drivers write for "no return"), not positive, or beyond 65 535 mm after
rounding to the millimetre becomes **0 = no reading**.  Clipping a far value
to 65 535 mm would invent a wall at 65.5 m where the sensor saw nothing
usable, and every consumer already masks 0 out, so "no reading" is the only
value that cannot mislead.  16-bit depth is passed through as it is.

Every malformed message — a buffer shorter or longer than ``step × height``,
a ``step`` shorter than a row, an empty image, an unknown encoding, a
compressed payload that does not decode or decodes to the wrong depth, an
image beyond :data:`MAX_SIDE` / :data:`MAX_PIXELS` (raw, or as a PNG/JPEG
header claims it), a non-finite camera matrix or quaternion — raises :class:`BadMessage` with one
line naming the field.  :class:`BadMessage` is a :class:`DriverError` (the
drivers layer's error) and a ``ValueError``; ``semloc.ros.convert.BadMessage``
is the same class.
"""
from __future__ import annotations

import math
import struct
from typing import NamedTuple, Optional

import numpy as np

from semloc.drivers.base import CameraIntrinsics, DriverError


class BadMessage(DriverError, ValueError):
    """A message whose content cannot be used; the text names the field."""


#: the former name of :class:`BadMessage` (same class)
ImageDecodeError = BadMessage

_PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_JPEG_MAGIC = b"\xff\xd8"
#: image_transport's compressedDepth ConfigHeader: int32 format + float32 depthParam[2].
COMPRESSED_DEPTH_HEADER = 12
#: Largest image decoded (pixels) and largest side: a message may claim any uint32 size, and a PNG/JPEG
#: header costs a few bytes to forge (decoding it would allocate width × height × channels first).
MAX_PIXELS = 1 << 26
MAX_SIDE = 1 << 15

#: raw colour encodings: name -> (channels, index of R, G, B in the pixel)
COLOR_ENCODINGS = {
    "rgb8": (3, (0, 1, 2)), "bgr8": (3, (2, 1, 0)), "rgba8": (4, (0, 1, 2)), "bgra8": (4, (2, 1, 0)),
    "mono8": (1, None), "8UC1": (1, None), "8UC3": (3, (0, 1, 2)),
}
#: raw depth encodings: name -> (numpy dtype of one little-endian pixel, unit)
DEPTH_ENCODINGS = {"16UC1": ("<u2", "mm"), "mono16": ("<u2", "mm"), "32FC1": ("<f4", "m")}


# --------------------------------------------------------------------------- stamps
def stamp_to_ns(stamp) -> int:
    """A ROS time (``secs``, ``nsecs``) -> integer nanoseconds."""
    try:
        return int(stamp.secs) * 1_000_000_000 + int(stamp.nsecs)
    except (AttributeError, TypeError, ValueError, OverflowError):
        raise BadMessage(f"header stamp {stamp!r} is not a ROS time (secs, nsecs)") from None


def stamp_ns(header) -> int:
    """std_msgs/Header stamp -> integer nanoseconds."""
    return stamp_to_ns(header.stamp)


# --------------------------------------------------------------------------- raw images
def _int_field(msg, name: str, what: str) -> int:
    v = getattr(msg, name, None)
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
        raise BadMessage(f"{what}: field {name}={v!r} is not an integer")
    return int(v)


def _data_bytes(msg, what: str):
    data = getattr(msg, "data", None)
    if isinstance(data, (bytes, bytearray, memoryview)):
        return data
    try:  # a list/tuple of ints (a message built by hand)
        return bytes(data)
    except (TypeError, ValueError):
        raise BadMessage(f"{what}: data is not a byte buffer ({type(data).__name__})") from None


def check_size(width, height, what: str) -> tuple[int, int]:
    """(width, height) of an image, refused when empty or beyond MAX_SIDE / MAX_PIXELS (the one size rule)."""
    try:
        w, h = int(width), int(height)
    except (TypeError, ValueError, OverflowError):
        raise BadMessage(f"{what}: size {width!r}x{height!r} is not a pair of integers") from None
    if w <= 0 or h <= 0:
        raise BadMessage(f"{what}: image is empty ({w}x{h})")
    if w > MAX_SIDE or h > MAX_SIDE or w * h > MAX_PIXELS:
        raise BadMessage(f"{what}: image of {w}x{h} pixels is larger than the limit "
                         f"({MAX_SIDE} a side, {MAX_PIXELS} pixels)")
    return w, h


def _geometry(msg, what: str) -> tuple[int, int, int]:
    h, w, step = (_int_field(msg, n, what) for n in ("height", "width", "step"))
    check_size(w, h, what)
    return h, w, step


def _rows(msg, channels: int, itemsize: int, what: str) -> np.ndarray:
    """The pixel rows of a raw image as an H × (W·channels·itemsize) uint8 view, checked."""
    h, w, step = _geometry(msg, what)
    row = w * channels * itemsize
    if step < row:
        raise BadMessage(f"{what}: step {step} is shorter than a row of {w} pixels ({row} bytes)")
    data = _data_bytes(msg, what)
    n = len(data)
    if n != step * h:
        raise BadMessage(f"{what}: data has {n} bytes, {h} rows of step {step} need {step * h}")
    return np.frombuffer(data, dtype=np.uint8).reshape(h, step)[:, :row]


def _what(msg, kind: str) -> str:
    return f"{kind} image {getattr(msg, 'width', '?')}x{getattr(msg, 'height', '?')} {getattr(msg, 'encoding', '?')!s}"


def decode_color_image(msg) -> np.ndarray:
    """sensor_msgs/Image -> H×W×3 uint8 RGB."""
    enc = getattr(msg, "encoding", None)
    spec = COLOR_ENCODINGS.get(enc)
    if spec is None:
        raise BadMessage(f"colour image encoding {enc!r} is not supported (use one of {', '.join(COLOR_ENCODINGS)})")
    ch, order = spec
    what = _what(msg, "colour")
    rows = _rows(msg, ch, 1, what)
    img = rows.reshape(rows.shape[0], -1, ch)
    if order is None:  # grey -> 3 channels
        out = np.repeat(img, 3, axis=2)
    elif order == (0, 1, 2) and ch == 3:
        out = np.array(img, dtype=np.uint8, order="C", copy=True)
    else:
        out = np.ascontiguousarray(img[:, :, list(order)])
    # always a fresh, writable array (np.frombuffer on the message bytes is read-only)
    return out if out.flags.writeable and out.flags.owndata else out.copy()


def decode_depth_image(msg) -> np.ndarray:
    """sensor_msgs/Image (16UC1/mono16 in mm or 32FC1 in m) -> H×W uint16 mm."""
    enc = getattr(msg, "encoding", None)
    spec = DEPTH_ENCODINGS.get(enc)
    if spec is None:
        raise BadMessage(f"depth image encoding {enc!r} is not supported (use 16UC1 or mono16 in mm, 32FC1 in m)")
    dtype, unit = spec
    itemsize = np.dtype(dtype).itemsize
    what = _what(msg, "depth")
    rows = _rows(msg, 1, itemsize, what)
    if getattr(msg, "is_bigendian", 0):
        dtype = ">" + dtype[1:]
    values = np.ascontiguousarray(rows).view(dtype).reshape(rows.shape[0], -1)
    if unit == "mm":
        return values.astype(np.uint16)  # native byte order, a fresh array
    return metres_to_mm(values)


def metres_to_mm(metres: np.ndarray) -> np.ndarray:
    """Depth in metres -> uint16 mm; not finite, <= 0 or > 65 535 mm -> 0 (no reading; see the module doc)."""
    m = np.asarray(metres, dtype=np.float64)
    with np.errstate(invalid="ignore", over="ignore"):
        mm = np.rint(m * 1000.0)
        valid = np.isfinite(mm) & (mm > 0) & (mm <= 65535)
    return np.where(valid, mm, 0).astype(np.uint16)


# --------------------------------------------------------------------------- compressed images
def _cv2():
    import cv2  # imported lazily: only compressed images need it

    return cv2


def encoded_size(payload: bytes) -> Optional[tuple[int, int]]:
    """(width, height) from a PNG IHDR or a JPEG SOF marker, None when not found."""
    if payload[:8] == _PNG_MAGIC and len(payload) >= 24 and payload[12:16] == b"IHDR":
        return struct.unpack(">II", payload[16:24])
    if payload[:2] == _JPEG_MAGIC:
        i = 2
        n = len(payload)
        while i + 4 <= n:
            if payload[i] != 0xFF:
                return None
            marker = payload[i + 1]
            if marker == 0xFF:  # fill byte
                i += 1
                continue
            if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:
                i += 2
                continue
            seg = struct.unpack(">H", payload[i + 2:i + 4])[0]
            if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
                if i + 9 > n:
                    return None
                h, w = struct.unpack(">HH", payload[i + 5:i + 9])
                return w, h
            i += 2 + seg
    return None


def _imdecode(payload, what: str) -> np.ndarray:
    raw = bytes(payload)
    if not raw:
        raise BadMessage(f"{what}: no data")
    size = encoded_size(raw)
    if size is None:
        raise BadMessage(f"{what}: data is neither a PNG nor a JPEG with a readable header")
    check_size(size[0], size[1], what)  # before decoding it
    cv2 = _cv2()
    img = cv2.imdecode(np.frombuffer(raw, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        kind = "PNG" if raw[:8] == _PNG_MAGIC else "JPEG"
        raise BadMessage(f"{what}: the {kind} data does not decode")
    return img


def _format(msg) -> str:
    fmt = getattr(msg, "format", "")
    return fmt if isinstance(fmt, str) else str(fmt)


def decode_compressed_color(msg) -> np.ndarray:
    """sensor_msgs/CompressedImage (JPEG or PNG of bgr8/rgb8/mono8/bgra8) -> H×W×3 uint8 RGB.

    image_transport's format string is ``"<orig encoding>; <jpeg|png> compressed
    <coded encoding>"``; the coded pixels are BGR for colour (cv2 wrote them),
    unless the coded encoding says ``rgb8``.
    """
    fmt = _format(msg)
    what = f"compressed colour image ({fmt!r})"
    img = _imdecode(_data_bytes(msg, what), what)
    if img.dtype != np.uint8:
        raise BadMessage(f"{what}: decodes to {img.dtype} pixels, expected 8-bit colour")
    if img.ndim == 2:
        return np.ascontiguousarray(np.repeat(img[:, :, None], 3, axis=2))
    if img.ndim != 3 or img.shape[2] not in (3, 4):
        raise BadMessage(f"{what}: decodes to shape {img.shape}, expected grey or 3/4 channels")
    low = fmt.lower()
    coded = low.split("compressed", 1)[1].strip() if "compressed" in low else "bgr8"
    if coded.startswith("rgb"):  # stored in the message's own order: cv2 took them as they are
        return np.ascontiguousarray(img[:, :, :3])
    return np.ascontiguousarray(img[:, :, 2::-1])


def decode_compressed_depth(msg) -> np.ndarray:
    """sensor_msgs/CompressedImage with depth -> H×W uint16 mm.

    * image_transport ``compressedDepth``: a 12-byte ConfigHeader (int32
      format, float32 depthQuantA, float32 depthQuantB) then a PNG.  Format
      ``"16UC1; compressedDepth[ png]"``: the PNG holds the millimetres.
      ``"32FC1; compressedDepth[ png]"``: it holds quantised inverse depth v,
      depth = depthQuantA / (v − depthQuantB) metres (v = 0: no reading),
      then :func:`metres_to_mm`.  ``rvl`` coding is refused (record PNG).
    * a bare 16-bit PNG (the ``compressed`` transport of a 16UC1 image).
    """
    fmt = _format(msg)
    what = f"compressed depth image ({fmt!r})"
    raw = bytes(_data_bytes(msg, what))
    low = fmt.lower()
    if "rvl" in low:
        raise BadMessage(f"{what}: RVL coding is not supported; record compressedDepth with format png")
    header = None
    if raw[:8] == _PNG_MAGIC:
        payload = raw
    elif raw[COMPRESSED_DEPTH_HEADER:COMPRESSED_DEPTH_HEADER + 8] == _PNG_MAGIC:
        header, payload = raw[:COMPRESSED_DEPTH_HEADER], raw[COMPRESSED_DEPTH_HEADER:]
    else:
        raise BadMessage(f"{what}: holds no PNG (neither at byte 0 nor after the "
                         f"{COMPRESSED_DEPTH_HEADER}-byte compressedDepth header)")
    img = _imdecode(payload, what)
    if img.dtype != np.uint16 or img.ndim != 2:
        raise BadMessage(f"{what}: decodes to {img.dtype} {img.shape}, expected a 16-bit single-channel PNG")
    if low.startswith("32fc1"):
        if header is None:
            raise BadMessage(f"{what}: 32FC1 compressedDepth needs the {COMPRESSED_DEPTH_HEADER}-byte header "
                             f"with its quantisation parameters")
        _, qa, qb = struct.unpack("<iff", header)
        if not (math.isfinite(qa) and math.isfinite(qb)) or qa == 0:
            raise BadMessage(f"{what}: quantisation parameters depthQuantA={qa}, depthQuantB={qb} are not usable")
        v = img.astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            metres = np.where(img > 0, np.float32(qa) / (v - qb), np.nan)
        return metres_to_mm(metres)
    return img


def is_compressed(msg) -> bool:
    """A sensor_msgs/CompressedImage (``format``, no ``encoding``) rather than an Image."""
    return hasattr(msg, "format") and not hasattr(msg, "encoding")


def decode_color(msg) -> np.ndarray:
    """Raw or compressed colour message -> RGB array (dispatch on the fields present)."""
    return decode_compressed_color(msg) if is_compressed(msg) else decode_color_image(msg)


def decode_depth(msg) -> np.ndarray:
    """Raw or compressed depth message -> uint16 mm array."""
    return decode_compressed_depth(msg) if is_compressed(msg) else decode_depth_image(msg)


def decode_pair(color_msg, depth_msg) -> tuple[np.ndarray, np.ndarray]:
    """Colour and its registered depth; their sizes must agree."""
    color = decode_color(color_msg)
    depth = decode_depth(depth_msg)
    if depth.shape != color.shape[:2]:
        raise BadMessage(f"depth image {depth.shape[1]}x{depth.shape[0]} does not match colour image "
                         f"{color.shape[1]}x{color.shape[0]} (depth must be registered to colour)")
    return color, depth


# --------------------------------------------------------------------------- encoding (arrays -> fields)
def image_fields(array: np.ndarray, encoding: Optional[str] = None) -> dict:
    """The sensor_msgs/Image fields (height, width, encoding, is_bigendian, step, data) of an array.

    Default encodings: H×W×3 uint8 -> ``rgb8``, H×W uint16 -> ``16UC1``,
    H×W float32 -> ``32FC1``, H×W uint8 -> ``mono8``.  Multi-byte data is
    little-endian."""
    a = np.ascontiguousarray(array)
    if encoding is None:
        if a.ndim == 3 and a.shape[2] == 3 and a.dtype == np.uint8:
            encoding = "rgb8"
        elif a.ndim == 2 and a.dtype == np.uint16:
            encoding = "16UC1"
        elif a.ndim == 2 and a.dtype == np.float32:
            encoding = "32FC1"
        elif a.ndim == 2 and a.dtype == np.uint8:
            encoding = "mono8"
        else:
            raise ValueError(f"no ROS encoding for an array of shape {a.shape} and dtype {a.dtype}")
    if a.dtype.itemsize > 1 and a.dtype.byteorder == ">":
        a = a.astype(a.dtype.newbyteorder("<"))
    h, w = a.shape[:2]
    return {"height": h, "width": w, "encoding": encoding, "is_bigendian": 0, "step": a.strides[0],
            "data": a.tobytes()}


# --------------------------------------------------------------------------- camera_info
def intrinsics_from_camera_info(info, width: Optional[int] = None, height: Optional[int] = None) -> CameraIntrinsics:
    """sensor_msgs/CameraInfo -> CameraIntrinsics, scaled to the image size when it differs.

    An all-zero K is how ROS marks an uncalibrated camera: it yields the
    nominal Xtion intrinsics for the image size.  Any other K must be nine
    finite numbers with fx, fy > 0, else :class:`BadMessage`.
    """
    try:
        K = [float(v) for v in info.K]
    except (TypeError, ValueError, AttributeError):
        raise BadMessage(f"camera_info K={getattr(info, 'K', None)!r} is not a list of numbers") from None
    w_info, h_info = int(getattr(info, "width", 0) or 0), int(getattr(info, "height", 0) or 0)
    width = int(width or w_info)
    height = int(height or h_info)
    if width <= 0 or height <= 0:
        raise BadMessage(f"camera_info size {w_info}x{h_info} is empty and no image size is known")
    if len(K) != 9 or not all(math.isfinite(v) for v in K):
        raise BadMessage(f"camera_info K={K} is not a 3x3 matrix of finite numbers")
    if not any(K):
        return CameraIntrinsics.xtion(width, height)
    if K[0] <= 0 or K[4] <= 0:
        raise BadMessage(f"camera_info K={K} is not a valid pinhole matrix (fx, fy must be > 0)")
    if w_info <= 0 or h_info <= 0:
        return CameraIntrinsics(width, height, K[0], K[4], K[2], K[5])
    sx, sy = width / w_info, height / h_info
    return CameraIntrinsics(width, height, K[0] * sx, K[4] * sy, K[2] * sx, K[5] * sy)


# --------------------------------------------------------------------------- odometry
class OdomPose(NamedTuple):
    """The planar pose of a nav_msgs/Odometry: position (m) and heading (rad, yaw about z)."""

    x: float
    y: float
    heading: float


def yaw_of_quaternion(q) -> float:
    """Heading (rotation about z) of a geometry_msgs/Quaternion; BadMessage when it is not a rotation."""
    try:
        x, y, z, w = float(q.x), float(q.y), float(q.z), float(q.w)
    except (AttributeError, TypeError, ValueError):
        raise BadMessage(f"orientation {q!r} is not a quaternion") from None
    vals = (x, y, z, w)
    if not all(math.isfinite(v) for v in vals) or sum(v * v for v in vals) < 1e-12:
        raise BadMessage(f"odometry orientation {vals} is not a valid quaternion")
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def odometry_pose(msg) -> OdomPose:
    """nav_msgs/Odometry -> (x, y, heading) of ``pose.pose``."""
    pose = msg.pose.pose
    heading = yaw_of_quaternion(pose.orientation)
    try:
        x, y = float(pose.position.x), float(pose.position.y)
    except (AttributeError, TypeError, ValueError):
        raise BadMessage(f"odometry position {pose.position!r} is not a point") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise BadMessage(f"odometry position ({x}, {y}) is not finite")
    return OdomPose(x, y, heading)


def heading_from_odometry(msg) -> float:
    """Yaw (radians) of an Odometry's orientation quaternion."""
    return yaw_of_quaternion(msg.pose.pose.orientation)
