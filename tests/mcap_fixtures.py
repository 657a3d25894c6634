"""Small MCAP recordings (ROS 1 profile) written with mcap_ros1's Writer, for tests and benchmarks.

Frame ``i`` is recognisable after decoding: its colour has red = ``red(i)``
everywhere (green/blue are gradients), its depth is ``depth_mm(i)`` except a
top-left block of zeros ("no reading").  Side channels: ``/odom`` with yaw
``yaw(i)``, ``/cmd_vel`` (0.2, 0.01·i), ground truth with node ``i // 3``.
"""
from __future__ import annotations

import json
import math
import os
import struct

import cv2
import genpy
import numpy as np
from geometry_msgs.msg import Twist
from mcap_ros1.writer import Writer
from nav_msgs.msg import Odometry
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import String

T0_NS = 1_700_000_000_000_000_000
COLOR_RAW = "/camera/rgb/image_raw"
COLOR_JPEG = "/camera/rgb/image_raw/compressed"
DEPTH_RAW = "/camera/depth/image_raw"
DEPTH_CD = "/camera/depth/image_raw/compressedDepth"
DEPTH_PNG = "/camera/depth/image_raw/compressed"
INFO = "/camera/rgb/camera_info"
ODOM, CMD_VEL, TRUTH = "/odom", "/cmd_vel", "/semloc/ground_truth"


def red(i: int) -> int:
    return (40 + 20 * i) % 256


def depth_mm(i: int) -> int:
    return 500 + 10 * i


def yaw(i: int) -> float:
    return math.remainder(0.1 * i, 2 * math.pi)


def color_image(i: int, w: int, h: int) -> np.ndarray:
    img = np.empty((h, w, 3), np.uint8)
    img[:, :, 0] = red(i)
    img[:, :, 1] = (np.arange(w, dtype=np.uint32) * 255 // max(1, w - 1)).astype(np.uint8)[None, :]
    img[:, :, 2] = (np.arange(h, dtype=np.uint32) * 255 // max(1, h - 1)).astype(np.uint8)[:, None]
    return img


def depth_image(i: int, w: int, h: int) -> np.ndarray:
    d = np.full((h, w), depth_mm(i), np.uint16)
    d[: h // 4, : w // 4] = 0
    return d


def stamp_of(i: int, fps: float = 30.0, t0_ns: int = T0_NS) -> int:
    return t0_ns + int(round(i * 1e9 / fps))


def _header(stamp_ns: int, frame_id: str, seq: int):
    from std_msgs.msg import Header

    return Header(seq=seq, stamp=genpy.Time(stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000), frame_id=frame_id)


def _intrinsics(w: int, h: int):
    f = 570.3 * w / 640.0
    return f, (w - 1) / 2.0, (h - 1) / 2.0


def write_recording(
    path,
    n: int = 10,
    width: int = 64,
    height: int = 48,
    fps: float = 30.0,
    color: str = "raw",  # raw | bgr8 | jpeg
    depth: str = "raw",  # raw | compressedDepth (12-byte header + PNG) | png (bare PNG on .../compressed)
    side: bool = True,  # odom, cmd_vel, ground truth
    omit: tuple = (),  # topics not to write
    chunk_size: int = 1024 * 1024,
    unmatched_color_every: int = 0,  # every k-th frame gets a colour with no depth partner (stamp + 1 ns)
    jpeg_quality: int = 95,
    texture: bool = False,  # add camera-like noise (benchmarks: defeats zstd's best case)
) -> str:
    """Write ``n`` frames and return the path."""
    rng = np.random.default_rng(0)
    path = os.fspath(path)
    fx, cx, cy = _intrinsics(width, height)
    with open(path, "wb") as f:
        w = Writer(f, chunk_size=chunk_size)
        for i in range(n):
            st = stamp_of(i, fps)
            if side and ODOM not in omit:
                od = Odometry()
                od.header = _header(st, "odom", i)
                od.pose.pose.orientation.z = math.sin(yaw(i) / 2)
                od.pose.pose.orientation.w = math.cos(yaw(i) / 2)
                w.write_message(ODOM, od, log_time=st)
            if side and CMD_VEL not in omit:
                tw = Twist()
                tw.linear.x = 0.2
                tw.angular.z = 0.01 * i
                w.write_message(CMD_VEL, tw, log_time=st)
            rgb = color_image(i, width, height)
            if texture:
                rgb = np.clip(rgb.astype(np.int16) + rng.integers(-12, 13, rgb.shape), 0, 255).astype(np.uint8)
            if color in ("raw", "bgr8"):
                topic = COLOR_RAW
                pix = rgb if color == "raw" else rgb[:, :, ::-1].copy()
                msg = Image(header=_header(st, "camera_rgb_optical_frame", i), height=height, width=width,
                            encoding="rgb8" if color == "raw" else "bgr8", is_bigendian=0, step=width * 3,
                            data=pix.tobytes())
            elif color == "jpeg":
                topic = COLOR_JPEG
                ok, buf = cv2.imencode(".jpg", rgb[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality])
                assert ok
                msg = CompressedImage(header=_header(st, "camera_rgb_optical_frame", i),
                                      format="rgb8; jpeg compressed bgr8", data=buf.tobytes())
            else:
                raise ValueError(color)
            if topic not in omit:
                w.write_message(topic, msg, log_time=st)
                if unmatched_color_every and i % unmatched_color_every == unmatched_color_every - 1:
                    msg.header.stamp = genpy.Time(st // 10**9, st % 10**9 + 1)
                    w.write_message(topic, msg, log_time=st + 1)
                    msg.header.stamp = genpy.Time(st // 10**9, st % 10**9)
            dep = depth_image(i, width, height)
            if texture:
                yy = np.arange(height, dtype=np.int32)[:, None]
                dep = (dep.astype(np.int32) + 3 * yy + rng.integers(-4, 5, dep.shape)).clip(0, 65535)
                dep[: height // 4, : width // 4] = 0
                dep = dep.astype(np.uint16)
            if depth == "raw":
                topic = DEPTH_RAW
                msg = Image(header=_header(st, "camera_rgb_optical_frame", i), height=height, width=width,
                            encoding="16UC1", is_bigendian=0, step=width * 2, data=dep.astype("<u2").tobytes())
            elif depth in ("compressedDepth", "png"):
                ok, buf = cv2.imencode(".png", dep)
                assert ok
                data = buf.tobytes()
                if depth == "compressedDepth":
                    topic = DEPTH_CD
                    data = struct.pack("<iff", 0, 0.0, 0.0) + data  # image_transport ConfigHeader
                    fmt = "16UC1; compressedDepth png"
                else:
                    topic = DEPTH_PNG
                    fmt = "16UC1; png compressed"
                msg = CompressedImage(header=_header(st, "camera_rgb_optical_frame", i), format=fmt, data=data)
            else:
                raise ValueError(depth)
            if topic not in omit:
                w.write_message(topic, msg, log_time=st)
            if INFO not in omit:
                info = CameraInfo(header=_header(st, "camera_rgb_optical_frame", i), height=height, width=width,
                                  distortion_model="plumb_bob", D=[0.0] * 5,
                                  K=[fx, 0, cx, 0, fx, cy, 0, 0, 1], R=[1, 0, 0, 0, 1, 0, 0, 0, 1],
                                  P=[fx, 0, cx, 0, 0, fx, cy, 0, 0, 0, 1, 0])
                w.write_message(INFO, info, log_time=st)
            if side and TRUTH not in omit:
                truth = {"stamp_ns": st, "node": i // 3, "supernode": f"room{i // 5}", "scene": "kitchen"}
                w.write_message(TRUTH, String(data=json.dumps(truth)), log_time=st)
        w.finish()
    return path


def write_bag(path, chunk_threshold: int = 768 * 1024, compression: str = "none", namespace: str = "",
              **kw) -> str:
    """The recording of :func:`write_recording` (same keyword arguments) as a ROS 1 bag written
    with Debian's rosbag (topics optionally under ``namespace``, e.g. "/mobe")."""
    import tempfile

    import rosbag
    from mcap_ros1.reader import read_ros1_messages

    path = os.fspath(path)
    with tempfile.TemporaryDirectory() as tmp:
        src = write_recording(os.path.join(tmp, "src.mcap"), **kw)
        with open(src, "rb") as f, rosbag.Bag(path, "w", compression=compression,
                                               chunk_threshold=chunk_threshold) as bag:
            for m in read_ros1_messages(f):
                t = genpy.Time(m.log_time_ns // 10**9, m.log_time_ns % 10**9)
                bag.write(namespace + m.channel.topic, m.ros_msg, t)
    return path
# ------------------------------------------------------------------ record-level editing (corrupt-file tests)
MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_DATA_END = 0x07, 0x08, 0x0B, 0x0F


def records(data: bytes) -> list:
    """[(offset, opcode, body)] of every top-level record of an intact MCAP file (data and summary sections)."""
    assert data[:8] == MAGIC
    out, pos = [], 8
    while pos + 9 <= len(data) - 8:
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((pos, op, data[pos + 9:pos + 9 + length]))
        pos += 9 + length
    return out


def record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def chunk_records(body: bytes) -> list:
    """[(opcode, body)] of the records inside a chunk record's body (any compression mcap writes)."""
    start, end, size, crc, clen = struct.unpack_from("<QQQII", body, 0)
    comp = body[32:32 + clen].decode()
    (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
    data = body[40 + clen:40 + clen + dlen]
    if comp == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    elif comp == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(data)
    out, pos = [], 0
    while pos < len(data):
        op, length = struct.unpack_from("<BQ", data, pos)
        out.append((op, data[pos + 9:pos + 9 + length]))
        pos += 9 + length
    return out


def chunk(inner: list, compression: str = "", claimed_size=None, crc=None, start: int = 0, end: int = 0) -> bytes:
    """A chunk record's body holding ``inner`` [(opcode, body)], uncompressed or zstd; ``claimed_size`` /
    ``crc`` override what the chunk says about its records (to build lying chunks)."""
    import zlib

    raw = b"".join(record(op, b) for op, b in inner)
    data = raw
    if compression == "zstd":
        import zstandard

        data = zstandard.ZstdCompressor().compress(raw)
    size = len(raw) if claimed_size is None else claimed_size
    c = zlib.crc32(raw) if crc is None else crc
    comp = compression.encode()
    return struct.pack("<QQQII", start, end, size, c, len(comp)) + comp + struct.pack("<Q", len(data)) + data


def assemble(recs: list, footer: bool = False) -> bytes:
    """MAGIC + records [(opcode, body)] (+ an empty footer and the closing magic when ``footer``)."""
    out = MAGIC + b"".join(record(op, b) for op, b in recs)
    if footer:
        out += record(OP_FOOTER, struct.pack("<QQI", 0, 0, 0)) + MAGIC
    return out
