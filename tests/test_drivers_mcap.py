"""MCAPReplayDriver on real MCAP files written with mcap_ros1 (see tests/mcap_fixtures.py)."""
from __future__ import annotations

import json
import logging
import math
import os
import time

import numpy as np
import pytest

import mcap_fixtures as mf
from semloc.drivers import DriverError, DriverTimeout, Frame, MCAPReplayDriver, VideoMode


def _all(path, **kw):
    with MCAPReplayDriver(path, **kw) as drv:
        return list(drv)


def _check_frame(f: Frame, i: int, w=64, h=48, jpeg=False):
    """Frame f must be recording frame i (pixels, depth, stamp, side channels)."""
    assert f.color.shape == (h, w, 3) and f.color.dtype == np.uint8
    assert f.depth.shape == (h, w) and f.depth.dtype == np.uint16
    assert f.color.flags.writeable and f.depth.flags.writeable and f.color.flags.c_contiguous
    tol = 4 if jpeg else 0
    assert abs(int(f.color[h // 2, w // 2, 0]) - mf.red(i)) <= tol
    # green is a left->right gradient, blue top->bottom: proves RGB order and orientation
    assert f.color[h // 2, -1, 1] > 240 and f.color[h // 2, 0, 1] < 15
    assert f.color[-1, w // 2, 2] > 240 and f.color[0, w // 2, 2] < 15
    assert int(f.depth[-1, -1]) == mf.depth_mm(i)
    assert int(f.depth[0, 0]) == 0  # "no reading" block survives
    assert f.stamp_ns == mf.stamp_of(i)


@pytest.mark.parametrize("color,depth", [("raw", "raw"), ("bgr8", "raw"), ("jpeg", "compressedDepth"), ("raw", "png")])
def test_replays_every_frame_with_side_channels(tmp_path, color, depth):
    p = mf.write_recording(tmp_path / "r.mcap", n=12, color=color, depth=depth)
    frames = _all(p, rate=0)
    assert [f.seq for f in frames] == list(range(12))
    for i, f in enumerate(frames):
        _check_frame(f, i, jpeg=(color == "jpeg"))
        assert f.odom_heading == pytest.approx(mf.yaw(i), abs=1e-9)
        assert f.truth == {"stamp_ns": mf.stamp_of(i), "node": i // 3, "supernode": f"room{i // 5}", "scene": "kitchen"}
        assert f.extras["cmd_vel"] == pytest.approx((0.2, 0.01 * i))
        fx = 570.3 * 64 / 640
        assert (f.intrinsics.width, f.intrinsics.height) == (64, 48)
        assert f.intrinsics.fx == pytest.approx(fx) and f.intrinsics.cx == pytest.approx(31.5)


def test_video_modes_and_mode_check(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=4, width=80, height=60, fps=15)
    drv = MCAPReplayDriver(p, rate=0)
    drv.open()
    assert drv.video_modes() == [VideoMode(80, 60, 15, "rgb8")]
    with pytest.raises(DriverError, match=r"80x60.*cannot replay it in mode VGA"):
        drv.start("VGA")
    drv.start(VideoMode(80, 60, 15, "rgb8"))
    assert drv.read().color.shape == (60, 80, 3)
    drv.close()
    with pytest.raises(DriverError, match="not open"):
        drv.read()


def test_optional_topics_absent(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=3, side=False)
    frames = _all(p, rate=0)
    assert len(frames) == 3
    assert all(f.odom_heading is None and f.truth is None and "cmd_vel" not in f.extras for f in frames)


def test_missing_topics_are_named(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=3, omit=(mf.DEPTH_RAW, mf.INFO))
    with pytest.raises(DriverError) as ei:
        MCAPReplayDriver(p).open()
    msg = str(ei.value)
    assert str(p) in msg
    assert "/camera/depth/image_raw" in msg and "/camera/rgb/camera_info" in msg
    assert "/camera/rgb/image_raw" in msg.split("Topics in the file:")[1]  # what the file does have
    assert "colour" not in msg.split("Topics")[0]  # colour is present, so not reported missing


def test_topic_override(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=3, omit=(mf.TRUTH,))
    with MCAPReplayDriver(p, rate=0, topics={"odom": None, "color": mf.COLOR_RAW}) as drv:
        frames = list(drv)
        assert drv.topics["odom"] is None
    assert len(frames) == 3 and all(f.odom_heading is None for f in frames)
    with pytest.raises(DriverError, match="unknown topic role 'colour'"):
        MCAPReplayDriver(p, topics={"colour": "/x"})
    with pytest.raises(DriverError, match="lacks required topic.*color \\(/nope\\)"):
        MCAPReplayDriver(p, topics={"color": "/nope"}).open()


def test_unmatched_colour_is_dropped_not_paired(tmp_path, caplog):
    p = mf.write_recording(tmp_path / "r.mcap", n=9, unmatched_color_every=3)
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames = _all(p, rate=0)
    assert len(frames) == 9
    for i, f in enumerate(frames):
        _check_frame(f, i)
    assert any("no partner" in r.getMessage() for r in caplog.records)


def test_side_channels_written_after_images_still_attach(tmp_path):
    """Ground truth / camera_info / odom of a stamp may follow that stamp's images in the file."""
    from mcap_ros1.writer import Writer
    from std_msgs.msg import String
    from sensor_msgs.msg import Image, CameraInfo
    from nav_msgs.msg import Odometry

    p = tmp_path / "late.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        for i in range(4):
            st = mf.stamp_of(i)
            hdr = mf._header(st, "cam", i)
            w.write_message(mf.COLOR_RAW, Image(header=hdr, height=48, width=64, encoding="rgb8", step=192,
                                                data=mf.color_image(i, 64, 48).tobytes()), log_time=st)
            w.write_message(mf.DEPTH_RAW, Image(header=hdr, height=48, width=64, encoding="16UC1", step=128,
                                                data=mf.depth_image(i, 64, 48).tobytes()), log_time=st)
            k = 100.0 + i  # a per-frame focal length shows which camera_info got attached
            w.write_message(mf.INFO, CameraInfo(header=hdr, height=48, width=64, K=[k, 0, 31.5, 0, k, 23.5, 0, 0, 1]),
                            log_time=st)
            od = Odometry(header=hdr)
            od.pose.pose.orientation.z, od.pose.pose.orientation.w = math.sin(0.05 * i), math.cos(0.05 * i)
            w.write_message(mf.ODOM, od, log_time=st)
            w.write_message(mf.TRUTH, String(data=json.dumps({"stamp_ns": st, "node": f"n{i}", "supernode": 1,
                                                              "scene": "hall"})), log_time=st)
        w.finish()
    frames = _all(p, rate=0)
    assert [f.truth["node"] for f in frames] == ["n0", "n1", "n2", "n3"]
    assert [f.intrinsics.fx for f in frames] == [100.0, 101.0, 102.0, 103.0]
    assert [round(f.odom_heading, 6) for f in frames] == [round(0.1 * i, 6) for i in range(4)]


def test_recorded_speed_and_rate_factor(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=16, fps=30)  # 0.5 s of recording
    t = time.monotonic()
    assert len(_all(p, rate=1.0)) == 16
    real = time.monotonic() - t
    t = time.monotonic()
    assert len(_all(p, rate=4.0)) == 16
    fast = time.monotonic() - t
    assert real >= 0.45  # cannot be faster than the recording (15 intervals of 1/30 s)
    assert fast >= 0.11 and fast < real
    # frames are handed out at their due time: spacing follows the stamps
    with MCAPReplayDriver(p, rate=1.0) as drv:
        arrivals = [(f.stamp_ns, time.monotonic()) for f in drv]
    (s0, a0), (s1, a1) = arrivals[0], arrivals[-1]
    assert a1 - a0 >= (s1 - s0) * 1e-9 - 0.01


def test_read_timeout_keeps_the_frame(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=3, fps=2)  # 0.5 s apart
    with MCAPReplayDriver(p, rate=1.0) as drv:
        assert drv.read().seq == 0
        with pytest.raises(DriverTimeout):
            drv.read(timeout=0.05)
        assert drv.read().seq == 1  # not lost by the timeout


def test_loop_and_start_offset(tmp_path):
    p = mf.write_recording(tmp_path / "r.mcap", n=10, fps=10)  # stamps 0.0..0.9 s
    with MCAPReplayDriver(p, rate=0, start_offset=0.45) as drv:
        frames = list(drv)
    assert [f.stamp_ns for f in frames] == [mf.stamp_of(i, 10) for i in range(5, 10)]
    _check_frame_idx = [int(f.depth[-1, -1]) for f in frames]
    assert _check_frame_idx == [mf.depth_mm(i) for i in range(5, 10)]

    with MCAPReplayDriver(p, rate=0, loop=True, start_offset=0.45) as drv:
        frames = [drv.read() for _ in range(12)]
    assert [int(f.depth[-1, -1]) for f in frames] == [mf.depth_mm(5 + k % 5) for k in range(12)]
    assert [f.seq for f in frames] == list(range(12))
    stamps = [f.stamp_ns for f in frames]
    assert all(b > a for a, b in zip(stamps, stamps[1:]))  # monotonic across the wrap
    assert [f.extras["loop"] for f in frames] == [0] * 5 + [1] * 5 + [2] * 2
    assert frames[5].extras["recorded_stamp_ns"] == mf.stamp_of(5, 10)
    assert frames[5].truth["stamp_ns"] == mf.stamp_of(5, 10)


def test_bad_arguments(tmp_path):
    with pytest.raises(DriverError, match="rate must be >= 0"):
        MCAPReplayDriver("x.mcap", rate=-1)
    with pytest.raises(DriverError, match="start_offset"):
        MCAPReplayDriver("x.mcap", start_offset=-2)
    with pytest.raises(DriverError, match=r"does not exist"):
        MCAPReplayDriver(tmp_path / "none.mcap").open()
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not mcap at all" * 10)
    with pytest.raises(DriverError, match=r"junk.mcap is not an MCAP file \(bad magic at byte offset 0\)"):
        MCAPReplayDriver(junk).open()


def test_unsupported_encoding_fails_at_open(tmp_path):
    from mcap_ros1.writer import Writer
    from sensor_msgs.msg import Image, CameraInfo

    p = tmp_path / "yuv.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        hdr = mf._header(mf.T0_NS, "cam", 0)
        w.write_message(mf.COLOR_RAW, Image(header=hdr, height=4, width=4, encoding="yuv422", step=8, data=bytes(32)))
        w.write_message(mf.DEPTH_RAW, Image(header=hdr, height=4, width=4, encoding="16UC1", step=8, data=bytes(32)))
        w.write_message(mf.INFO, CameraInfo(header=hdr, height=4, width=4))
        w.finish()
    with pytest.raises(DriverError, match=r"colour message on /camera/rgb/image_raw .*byte offset \d+.*'yuv422'"):
        MCAPReplayDriver(p).open()


# ------------------------------------------------------------------ truncated and corrupt files
def _recording(tmp_path, n=30, **kw):
    # small chunks: several frames per chunk, many chunks per file
    return mf.write_recording(tmp_path / "full.mcap", n=n, width=64, height=48, chunk_size=20_000, **kw)


def _read_until_error(path):
    frames = []
    drv = MCAPReplayDriver(path, rate=0)
    drv.open()
    with pytest.raises(DriverError) as ei:
        for f in drv:
            frames.append(f)
    drv.close()
    return frames, str(ei.value)


@pytest.mark.parametrize("keep", [0.35, 0.6, 0.9])
def test_truncated_file_yields_intact_frames_then_error(tmp_path, keep):
    full = _recording(tmp_path)
    data = open(full, "rb").read()
    cut = int(len(data) * keep)
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(data[:cut])
    frames, msg = _read_until_error(bad)
    assert str(bad) in msg and "truncated" in msg
    offset = int(msg.split("byte offset ")[1].split(":")[0].split(" ")[0])
    assert 8 <= offset <= cut
    # every frame read is a correct, consecutive frame from the start
    assert len(frames) >= 1
    for i, f in enumerate(frames):
        _check_frame(f, i)
    # and no intact frame was lost: all frames whose records lie wholly before the cut were delivered.
    # The writer packs ~4 frames per 20 kB chunk; at most one chunk's worth may be missing.
    per_frame = len(data) / 30
    assert len(frames) >= int(cut / per_frame) - 6


def test_truncated_inside_magic_and_header(tmp_path):
    full = _recording(tmp_path, n=3)
    data = open(full, "rb").read()
    for cut in (5, 30):
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        with pytest.raises(DriverError, match=rf"cut{cut}.mcap .*truncated"):
            MCAPReplayDriver(bad).open()


def test_flipped_bytes_skip_the_bad_chunk_and_report_it(tmp_path):
    full = _recording(tmp_path)
    data = bytearray(open(full, "rb").read())
    good = _all(full, rate=0)
    assert len(good) == 30
    # locate the chunk records and damage the payload of the third one
    from mcap.stream_reader import StreamReader  # noqa: F401  (the format is MCAP; offsets from our own walk)
    import struct

    pos, chunks = 8, []
    while True:
        op, length = struct.unpack("<BQ", data[pos:pos + 9])
        if op == 0x0F:
            break
        if op == 0x06:
            chunks.append((pos, length))
        pos += 9 + length
    assert len(chunks) >= 5
    cpos, clen = chunks[2]
    mid = cpos + 9 + clen // 2
    for k in range(16):
        data[mid + k] ^= 0xFF
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    frames, msg = _read_until_error(bad)
    assert str(bad) in msg and f"corrupt at byte offset {cpos}" in msg
    # frames from the damaged chunk are missing, every other frame is delivered intact
    idx = [int(f.depth[-1, -1]) for f in frames]
    ids = [(d - 500) // 10 for d in idx]
    assert ids == sorted(ids) and len(ids) < 30
    assert ids[-1] == 29  # reading went on past the damage
    missing = sorted(set(range(30)) - set(ids))
    assert 1 <= len(missing) <= 8 and missing == list(range(missing[0], missing[-1] + 1))
    for f, i in zip(frames, ids):
        _check_frame(f, i)


def test_corrupt_record_length_stops_with_offset(tmp_path):
    full = _recording(tmp_path)
    data = bytearray(open(full, "rb").read())
    import struct

    pos, chunks = 8, []
    while True:
        op, length = struct.unpack("<BQ", data[pos:pos + 9])
        if op == 0x0F:
            break
        if op == 0x06:
            chunks.append(pos)
        pos += 9 + length
    target = chunks[3]
    data[target + 8] = 0x7F  # length's top byte: now claims far more than the file holds
    bad = tmp_path / "len.mcap"
    bad.write_bytes(bytes(data))
    frames, msg = _read_until_error(bad)
    assert f"byte offset {target}" in msg and str(bad) in msg
    for i, f in enumerate(frames):
        _check_frame(f, i)
    assert len(frames) >= max(1, int(target / (len(data) / 30)) - 2)


def test_truncated_summary_only_is_not_an_error(tmp_path):
    """Cutting into the summary section (after data end) loses no frame."""
    full = _recording(tmp_path, n=6)
    data = open(full, "rb").read()
    bad = tmp_path / "nosummary.mcap"
    bad.write_bytes(data[:-40])
    assert len(_all(bad, rate=0)) == 6
