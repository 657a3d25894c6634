"""The one ROS message -> numpy converter (semloc.drivers.ros_images), through every path that uses it.

One table of colour and depth messages is decoded three ways and must give
identical arrays (and the expected ones):

* the node path: the message serialized and deserialized as rospy delivers
  it, then ``semloc.ros.image_inputs.frame_from_msgs`` (what recognition_node calls);
* the MCAP driver: written with mcap_ros1, replayed by MCAPReplayDriver;
* the bag driver: written with Debian's rosbag, replayed by BagReplayDriver.

Malformed messages give one clear error: the same text from the node path
(BadMessage) and inside the drivers' DriverError (which adds file and offset).
"""
from __future__ import annotations

import io
import math
import os
import struct

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")
pytest.importorskip("rosbag")
pytest.importorskip("mcap_ros1")

from semloc.drivers import DriverError, recording_driver  # noqa: E402
from semloc.drivers import ros_images  # noqa: E402

W, H = 8, 6
T0 = 1_700_000_000_000_000_000
RNG = np.random.default_rng(3)
RGB = RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)
GREY = RNG.integers(0, 256, (H, W), dtype=np.uint8)
MM = RNG.integers(0, 9000, (H, W), dtype=np.uint16)
MM[0, 0] = 0  # no reading stays no reading
METRES = np.array([1.5, np.nan, np.inf, -np.inf, -1.0, 0.0, 70.0, 0.0004, 65.535, 65.5356, 0.00049, 2.25],
                  np.float32)
METRES_MM = [1500, 0, 0, 0, 0, 0, 0, 0, 65535, 0, 0, 2250]  # the one rule: not finite, <= 0, > 65535 mm -> 0


def _header(seq=0, i=0):
    import genpy
    from std_msgs.msg import Header

    st = T0 + i * 33_333_333
    return Header(seq=seq, stamp=genpy.Time(st // 10**9, st % 10**9), frame_id="cam")


def _image(enc, arr, big=False, pad=0):
    from sensor_msgs.msg import Image

    a = np.ascontiguousarray(arr)
    if big:
        a = a.astype(a.dtype.newbyteorder(">"))
    rows = a.reshape(a.shape[0], -1).view(np.uint8)
    if pad:
        rows = np.hstack([rows, np.full((rows.shape[0], pad), 7, np.uint8)])
    return Image(header=_header(), height=a.shape[0], width=a.shape[1], encoding=enc, is_bigendian=int(big),
                 step=rows.shape[1], data=rows.tobytes())


def _compressed(fmt, data):
    from sensor_msgs.msg import CompressedImage

    return CompressedImage(header=_header(), format=fmt, data=bytes(data))


def _enc(ext, arr, *params):
    ok, buf = cv2.imencode(ext, arr, list(params))
    assert ok
    return buf.tobytes()


def _jpeg_expected(data):
    return cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)[:, :, ::-1]


SMOOTH = np.dstack([np.tile(np.linspace(20, 230, W, dtype=np.uint8), (H, 1)),
                    np.tile(np.linspace(200, 60, H, dtype=np.uint8)[:, None], (1, W)),
                    np.full((H, W), 128, np.uint8)])
_JPEG = _enc(".jpg", SMOOTH[:, :, ::-1], cv2.IMWRITE_JPEG_QUALITY, 95)
_CD_HEADER_16 = struct.pack("<iff", 0, 0.0, 0.0)
# image_transport's 32FC1 compressedDepth: v = A / depth + B (uint16), depth = A / (v - B)
_QA, _DEPTH_MAX = 100.0 * 101.0, 10.0
_QB = 1.0 - _QA / _DEPTH_MAX
_DEPTH_M = (1.0 + MM.astype(np.float32) / 3000.0).astype(np.float32)
_DEPTH_M[0, 0] = np.nan
_INV = np.where(np.isfinite(_DEPTH_M), np.rint(_QA / np.where(np.isfinite(_DEPTH_M), _DEPTH_M, 1) + _QB), 0)
_INV = _INV.astype(np.uint16)
_INV_MM = np.where(_INV > 0, np.rint(1000.0 * (np.float32(_QA) / (_INV.astype(np.float64) - _QB))), 0)

COLOR_CASES = {
    "rgb8": (lambda: _image("rgb8", RGB), RGB),
    "bgr8": (lambda: _image("bgr8", RGB[:, :, ::-1]), RGB),
    "rgba8": (lambda: _image("rgba8", np.dstack([RGB, np.full((H, W), 9, np.uint8)])), RGB),
    "bgra8": (lambda: _image("bgra8", np.dstack([RGB[:, :, ::-1], np.full((H, W), 9, np.uint8)])), RGB),
    "mono8": (lambda: _image("mono8", GREY), np.repeat(GREY[:, :, None], 3, axis=2)),
    "rgb8 padded step": (lambda: _image("rgb8", RGB, pad=5), RGB),
    "jpeg (compressed transport)": (lambda: _compressed("rgb8; jpeg compressed bgr8", _JPEG), _jpeg_expected(_JPEG)),
    "png colour": (lambda: _compressed("bgr8; png compressed bgr8", _enc(".png", RGB[:, :, ::-1])), RGB),
    "png grey": (lambda: _compressed("mono8; png compressed mono8", _enc(".png", GREY)),
                 np.repeat(GREY[:, :, None], 3, axis=2)),
}

DEPTH_CASES = {
    "16UC1": (lambda: _image("16UC1", MM), MM),
    "16UC1 big-endian": (lambda: _image("16UC1", MM, big=True), MM),
    "mono16": (lambda: _image("mono16", MM), MM),
    "32FC1 metres, out of range -> 0": (lambda: _image("32FC1", np.resize(METRES, (H, W))),
                                        np.resize(np.array(METRES_MM, np.uint16), (H, W))),
    "compressedDepth 16UC1": (lambda: _compressed("16UC1; compressedDepth png", _CD_HEADER_16 + _enc(".png", MM)), MM),
    "compressedDepth 32FC1 (quantised)": (
        lambda: _compressed("32FC1; compressedDepth png", struct.pack("<iff", 0, _QA, _QB) + _enc(".png", _INV)),
        _INV_MM.astype(np.uint16)),
    "bare 16-bit png": (lambda: _compressed("16UC1; png compressed mono16", _enc(".png", MM)), MM),
}


def _info(w=W * 2, h=H * 2, K=None):
    from sensor_msgs.msg import CameraInfo

    K = K if K is not None else [500.0, 0, w / 2.0, 0, 510.0, h / 2.0, 0, 0, 1]
    return CameraInfo(header=_header(), width=w, height=h, K=K)


def _odom(yaw=0.7, x=1.25, y=-3.5):
    from nav_msgs.msg import Odometry

    o = Odometry(header=_header())
    o.pose.pose.position.x, o.pose.pose.position.y = x, y
    o.pose.pose.orientation.z, o.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return o


def _as_rospy_delivers(msg):
    """Serialized and deserialized into a fresh instance of the class (what a rospy callback gets)."""
    buf = io.BytesIO()
    msg.serialize(buf)
    out = type(msg)()
    out.deserialize(buf.getvalue())
    return out


def _topic(kind, msg):
    base = "/camera/rgb/image_raw" if kind == "color" else "/camera/depth/image_raw"
    if not ros_images.is_compressed(msg):
        return base
    return base + ("/compressed" if kind == "color" or "compressedDepth" not in msg.format else "/compressedDepth")


def _write(path, color, depth, info, odom=None):
    """A recording of two identical frames (the driver's probe reads two) in MCAP or bag format."""
    import genpy

    msgs = []
    for i in range(2):
        for kind, m in (("odom", odom), ("info", info), ("depth", depth), ("color", color)):
            if m is None:
                continue
            m = _as_rospy_delivers(m)
            m.header = _header(i, i)
            topic = {"odom": "/odom", "info": "/camera/rgb/camera_info"}.get(kind) or _topic(kind, m)
            msgs.append((topic, m, T0 + i * 33_333_333))
    if str(path).endswith(".mcap"):
        from mcap_ros1.writer import Writer

        with open(path, "wb") as f:
            w = Writer(f)
            for topic, m, t in msgs:
                w.write_message(topic, m, log_time=t)
            w.finish()
    else:
        import rosbag

        with rosbag.Bag(str(path), "w") as bag:
            for topic, m, t in msgs:
                bag.write(topic, m, genpy.Time(t // 10**9, t % 10**9))
    return str(path)


def _through_all_paths(tmp_path, color, depth, info=None, odom=None):
    """{path name: Frame} for the node, MCAP and bag paths."""
    from semloc.ros.image_inputs import frame_from_msgs

    out = {"node": frame_from_msgs(_as_rospy_delivers(color), _as_rospy_delivers(depth),
                                   None if info is None else _as_rospy_delivers(info))}
    for fmt in ("mcap", "bag"):
        p = _write(tmp_path / f"case.{fmt}", color, depth, info if info is not None else _info(), odom)
        with recording_driver(p, rate=0) as drv:
            frames = list(drv)
        assert len(frames) == 2, fmt
        out[fmt] = frames[0]
    return out


@pytest.mark.parametrize("name", list(COLOR_CASES))
def test_colour_encodings_decode_identically_on_every_path(tmp_path, name):
    build, expected = COLOR_CASES[name]
    frames = _through_all_paths(tmp_path, build(), _image("16UC1", MM), _info())
    for path, f in frames.items():
        assert f.color.dtype == np.uint8 and f.color.shape == (H, W, 3) and f.color.flags.writeable, path
        assert np.array_equal(f.color, expected), f"{name} via {path}"
        assert np.array_equal(f.depth, MM), path
    if name.startswith("jpeg"):  # lossy, but close to what was encoded
        assert np.abs(frames["node"].color.astype(int) - SMOOTH.astype(int)).mean() < 8


@pytest.mark.parametrize("name", list(DEPTH_CASES))
def test_depth_encodings_decode_identically_on_every_path(tmp_path, name):
    build, expected = DEPTH_CASES[name]
    frames = _through_all_paths(tmp_path, _image("rgb8", RGB), build(), _info())
    for path, f in frames.items():
        assert f.depth.dtype == np.uint16 and f.depth.shape == (H, W), path
        assert np.array_equal(f.depth, expected), f"{name} via {path}: {f.depth.ravel()[:12]}"
    if "quantised" in name:  # the inverse-depth quantisation stays within a few mm at 1-4 m
        ok = np.isfinite(_DEPTH_M)
        assert np.abs(frames["node"].depth[ok] - 1000 * _DEPTH_M[ok]).max() < 5
        assert frames["node"].depth[0, 0] == 0  # NaN -> 0


def test_metres_to_mm_rule():
    assert ros_images.metres_to_mm(METRES).tolist() == METRES_MM


def test_camera_info_and_odometry_identical_on_every_path(tmp_path):
    from semloc.drivers import CameraIntrinsics
    from semloc.ros import convert

    frames = _through_all_paths(tmp_path, _image("rgb8", RGB), _image("16UC1", MM), _info(), _odom())
    # camera_info of twice the image size: scaled to the image on every path
    want = CameraIntrinsics(W, H, 250.0, 255.0, W / 2.0, H / 2.0)
    for path, f in frames.items():
        assert f.intrinsics == pytest.approx(want), path
    for fmt in ("mcap", "bag"):
        assert frames[fmt].odom_heading == pytest.approx(0.7) and frames[fmt].odom_xy == (1.25, -3.5)
    pose = convert.odometry_pose(_as_rospy_delivers(_odom()))
    assert (pose.x, pose.y) == (1.25, -3.5) and pose.heading == pytest.approx(frames["bag"].odom_heading, abs=0)
    # an uncalibrated camera (K all zero) is the nominal Xtion on every path; a NaN K is a bad message
    uncal = _through_all_paths(tmp_path, _image("rgb8", RGB), _image("16UC1", MM), _info(K=[0.0] * 9))
    assert {f.intrinsics for f in uncal.values()} == {CameraIntrinsics.xtion(W, H)}
    with pytest.raises(ros_images.BadMessage, match=r"camera_info K=.*finite"):
        ros_images.intrinsics_from_camera_info(_info(K=[math.nan] * 9))


BAD = {
    "short buffer": (lambda: _cut(_image("rgb8", RGB), -1), "color", r"data has 143 bytes, 6 rows of step 24 need 144"),
    "long buffer": (lambda: _cut(_image("rgb8", RGB), +3), "color", r"data has 147 bytes, 6 rows of step 24 need 144"),
    "step shorter than a row": (lambda: _set(_image("rgb8", RGB), step=20), "color", r"step 20 is shorter than a row"),
    "empty image": (lambda: _set(_image("rgb8", RGB), width=0), "color", r"image is empty \(0x6\)"),
    "unknown colour encoding": (lambda: _set(_image("rgb8", RGB), encoding="yuv422"), "color",
                                r"colour image encoding 'yuv422' is not supported"),
    "depth encoding as colour": (lambda: _image("16UC1", MM), "color", r"colour image encoding '16UC1'"),
    "corrupt jpeg": (lambda: _compressed("rgb8; jpeg compressed bgr8", _JPEG[:_JPEG.index(b"\xff\xda") + 20]), "color",
                     r"JPEG data does not decode"),
    "not an image": (lambda: _compressed("jpeg", b"hello world, not a picture"), "color",
                     r"neither a PNG nor a JPEG"),
    "png bomb header": (lambda: _compressed("png", _bomb()), "color", r"60000x60000 pixels is larger than the limit"),
    "8-bit png as depth": (lambda: _compressed("16UC1; compressedDepth png", _CD_HEADER_16 + _enc(".png", GREY)),
                           "depth", r"expected a 16-bit single-channel PNG"),
    "rvl depth": (lambda: _compressed("16UC1; compressedDepth rvl", _CD_HEADER_16 + b"\x00" * 40), "depth",
                  r"RVL coding is not supported"),
    "depth buffer short": (lambda: _cut(_image("16UC1", MM), -2), "depth", r"data has 94 bytes"),
}


def _cut(msg, n):
    msg.data = msg.data[:n] if n < 0 else msg.data + bytes(n)
    return msg


def _set(msg, **kw):
    for k, v in kw.items():
        setattr(msg, k, v)
    return msg


def _bomb():
    png = bytearray(_enc(".png", GREY))
    png[16:24] = struct.pack(">II", 60000, 60000)  # IHDR claims a 3.6 GPixel image
    return bytes(png)


@pytest.mark.parametrize("name", list(BAD))
def test_malformed_messages_give_one_clear_error_on_every_path(tmp_path, name):
    from semloc.ros.image_inputs import frame_from_msgs

    build, kind, needle = BAD[name]
    color, depth = (build(), _image("16UC1", MM)) if kind == "color" else (_image("rgb8", RGB), build())
    with pytest.raises(ros_images.BadMessage, match=needle) as node_err:
        frame_from_msgs(_as_rospy_delivers(color), _as_rospy_delivers(depth))
    text = str(node_err.value)
    assert "\n" not in text
    for fmt in ("mcap", "bag"):
        p = _write(tmp_path / f"bad.{fmt}", color, depth, _info())
        with pytest.raises(DriverError) as drv_err:
            with recording_driver(p, rate=0) as drv:
                list(drv)
        msg = str(drv_err.value)
        # the same reason, with the file, the topic and the byte offset of the record
        assert text in msg and os.path.basename(p) in msg and "byte offset" in msg, (fmt, msg)


def test_mismatched_depth_size_is_one_error():
    from semloc.ros.image_inputs import frame_from_msgs

    with pytest.raises(ros_images.BadMessage, match=r"depth image 4x6 does not match colour image 8x6"):
        frame_from_msgs(_image("rgb8", RGB), _image("16UC1", MM[:, :4]))


def test_bad_message_is_the_layer_error_and_a_value_error():
    from semloc.errors import SemlocError
    from semloc.ros import convert

    assert convert.BadMessage is ros_images.BadMessage
    assert issubclass(ros_images.BadMessage, DriverError) and issubclass(ros_images.BadMessage, ValueError)
    assert issubclass(DriverError, SemlocError)


def test_image_fields_roundtrip_every_default_encoding():
    for arr, enc in ((RGB, "rgb8"), (MM, "16UC1"), (GREY, "mono8")):
        f = ros_images.image_fields(arr)
        assert f["encoding"] == enc

        class M:  # duck-typed: any object with the fields
            pass

        m = M()
        m.__dict__.update(f)
        dec = ros_images.decode_depth(m) if enc == "16UC1" else ros_images.decode_color(m)
        assert np.array_equal(dec, arr if arr.ndim == 3 or enc == "16UC1" else np.repeat(arr[:, :, None], 3, axis=2))
