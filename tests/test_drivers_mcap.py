"""MCAPReplayDriver on real MCAP files written with mcap_ros1 (see tests/mcap_fixtures.py)."""
from __future__ import annotations

import json
import logging
import math
import os
import struct
import time

import numpy as np
import pytest

import mcap_fixtures as mf
from semloc.drivers import DriverError, DriverTimeout, Frame, MCAPReplayDriver, VideoMode


def _all(path, **kw):
    with MCAPReplayDriver(path, **kw) as drv:
        return list(drv)


def check_one_damaged_run(frames, n=30):
    """The frames of a recording of ``n`` with one damaged chunk: in order, past the damage, one gap."""
    ids = [(int(f.depth[-1, -1]) - 500) // 10 for f in frames]
    assert ids == sorted(ids) and ids[-1] == n - 1  # reading went on past the damage
    missing = sorted(set(range(n)) - set(ids))
    assert 1 <= len(missing) <= 8 and missing == list(range(missing[0], missing[-1] + 1))
    for f, i in zip(frames, ids):
        _check_frame(f, i)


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
# Recordings recover what they can (docs/drivers.md): a cut file ends normally after its last complete record
# with one warning, a damaged chunk is skipped and reported once with its offset, the summary section supplies
# the channels when the chunk that carried them is damaged. The files are built from records (mcap_fixtures).
def _recording(tmp_path, n=30, **kw):
    # small chunks: several frames per chunk, many chunks per file
    return mf.write_recording(tmp_path / "full.mcap", n=n, width=64, height=48, chunk_size=20_000, **kw)


def _read_all(path, caplog=None):
    """(frames, problems, warnings logged) of one replay that must end normally."""
    if caplog is not None:
        caplog.clear()
    with MCAPReplayDriver(path, rate=0) as drv:
        frames = list(drv)
        problems = list(drv.problems)
    warnings = [r.getMessage() for r in caplog.records if r.levelno >= logging.WARNING] if caplog else []
    return frames, problems, warnings


def _ids(frames):
    return [(int(f.depth[-1, -1]) - 500) // 10 for f in frames]


def _channel_ids(data):
    """topic -> channel id, from the channel records of the first chunk."""
    out = {}
    for op, b in mf.chunk_records(_chunks(data)[0][1]):
        if op == mf.OP_CHANNEL:
            cid, _, n = struct.unpack_from("<HHI", b)
            out[b[8:8 + n].decode()] = cid
    return out


def _chunks(data):
    return [(off, body) for off, op, body in mf.records(data) if op == mf.OP_CHUNK]


@pytest.mark.parametrize("keep", [0.35, 0.6, 0.9])
def test_cut_file_ends_normally_after_its_last_complete_record(tmp_path, keep, caplog):
    full = _recording(tmp_path)
    data = open(full, "rb").read()
    cut = int(len(data) * keep)
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(data[:cut])
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames, problems, warnings = _read_all(bad, caplog)
    assert [p.kind for p in problems] == ["truncated"]
    assert problems[0].offset <= cut and str(bad) in warnings[0] and f"byte offset {problems[0].offset}" in warnings[0]
    for i, f in enumerate(frames):
        _check_frame(f, i)
    # the cut is reported where the first incomplete record starts
    assert problems[0].offset == next(off for off, _, body in mf.records(data) if off + 9 + len(body) > cut)
    # every frame whose colour lies in a complete chunk before the cut was delivered (but one whose depth
    # may have been in the lost chunk)
    complete = [body for off, body in _chunks(data) if off + 9 + len(body) <= cut]
    colour = _channel_ids(data)[mf.COLOR_RAW]
    n_colour = sum(1 for body in complete for op, b in mf.chunk_records(body)
                   if op == mf.OP_MESSAGE and struct.unpack_from("<H", b)[0] == colour)
    assert n_colour >= 3 and len(frames) >= n_colour - 1


def test_file_cut_right_after_its_last_chunk_keeps_every_frame(tmp_path, caplog):
    """No data-end record, no summary, no footer: the last frame is there, the end is normal, one warning."""
    full = _recording(tmp_path, n=12)
    data = open(full, "rb").read()
    end = max(off + 9 + len(body) for off, body in _chunks(data))
    bad = tmp_path / "cut.mcap"
    bad.write_bytes(data[:end])
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames, problems, warnings = _read_all(bad, caplog)
    assert _ids(frames) == list(range(12))
    assert [p.kind for p in problems] == ["truncated"] and len(warnings) == 1
    assert "without its data-end record" in warnings[0]


def test_truncated_inside_magic_and_header(tmp_path):
    full = _recording(tmp_path, n=3)
    data = open(full, "rb").read()
    for cut in (5, 30):
        bad = tmp_path / f"cut{cut}.mcap"
        bad.write_bytes(data[:cut])
        with pytest.raises(DriverError, match=rf"cut{cut}.mcap .*(truncated|cut|without)"):
            MCAPReplayDriver(bad).open()


def _flip(data: bytearray, off: int, body: bytes, where: float = 0.5, n: int = 16):
    mid = off + 9 + int(len(body) * where)
    for k in range(n):
        data[mid + k] ^= 0xFF


def test_flipped_bytes_skip_the_bad_chunk_and_report_it_once(tmp_path, caplog):
    full = _recording(tmp_path)
    data = bytearray(open(full, "rb").read())
    assert len(_read_all(full)[0]) == 30
    chunks = _chunks(bytes(data))
    assert len(chunks) >= 5
    cpos, body = chunks[2]
    _flip(data, cpos, body)
    bad = tmp_path / "flipped.mcap"
    bad.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames, problems, warnings = _read_all(bad, caplog)
    assert [(p.kind, p.offset) for p in problems] == [("chunk", cpos)]
    assert sum(f"corrupt at byte offset {cpos}" in w for w in warnings) == 1
    check_one_damaged_run(frames)


def test_damaged_first_chunk_the_summary_supplies_the_channels(tmp_path, caplog):
    """The first chunk carries every schema and channel record; with it damaged, the summary's copies decode
    the messages of every other chunk."""
    full = _recording(tmp_path)
    data = bytearray(open(full, "rb").read())
    cpos, body = _chunks(bytes(data))[0]
    assert {op for op, _ in mf.chunk_records(body)} >= {mf.OP_SCHEMA, mf.OP_CHANNEL}
    _flip(data, cpos, body, where=0.9)
    bad = tmp_path / "first.mcap"
    bad.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames, problems, warnings = _read_all(bad, caplog)
    assert [(p.kind, p.offset) for p in problems] == [("chunk", cpos)]
    ids = _ids(frames)
    assert ids[-1] == 29 and len(ids) >= 22 and ids == sorted(ids)
    for f, i in zip(frames, ids):
        _check_frame(f, i)

    # without the summary (the file cut before it) the channels are gone with the first chunk: the error says
    # which topics are missing and where the file is damaged
    recs = mf.records(bytes(data))
    data_end = next(off for off, op, _ in recs if op == mf.OP_DATA_END)
    cut = tmp_path / "first-cut.mcap"
    cut.write_bytes(bytes(data[:data_end]))
    with pytest.raises(DriverError, match=rf"first-cut.mcap lacks required topic.*damaged: is corrupt at byte "
                                          rf"offset {cpos}"):
        MCAPReplayDriver(cut).open()


def test_broken_framing_resumes_at_the_next_chunk_of_the_index(tmp_path, caplog):
    full = _recording(tmp_path)
    data = bytearray(open(full, "rb").read())
    chunks = _chunks(bytes(data))
    target = chunks[3][0]
    data[target + 8] = 0x7F  # the length's top byte: the record now claims far more than the file holds
    bad = tmp_path / "len.mcap"
    bad.write_bytes(bytes(data))
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames, problems, warnings = _read_all(bad, caplog)
    assert [(p.kind, p.offset) for p in problems] == [("chunk", target)]
    assert f"resumed at the next chunk of the index (byte offset {chunks[4][0]}" in warnings[0]
    ids = _ids(frames)
    assert ids[-1] == 29 and 1 <= 30 - len(ids) <= 8
    # without the index (the summary cut off) the next chunk is found by its signature
    data_end = next(off for off, op, _ in mf.records(bytes(open(full, "rb").read())) if op == mf.OP_DATA_END)
    cut = tmp_path / "len-cut.mcap"
    cut.write_bytes(bytes(data[:data_end]))
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames2, problems, warnings = _read_all(cut, caplog)
    assert [(p.kind, p.offset) for p in problems] == [("chunk", target), ("truncated", data_end)]
    assert f"resumed at a chunk found after it (byte offset {chunks[4][0]}" in warnings[0]
    assert _ids(frames2) == ids
    # and a file cut inside that broken record (nothing after it) ends there, normally
    cut2 = tmp_path / "len-cut2.mcap"
    cut2.write_bytes(bytes(data[:chunks[4][0] - 100]))
    frames3, problems, _ = _read_all(cut2)
    assert [(p.kind, p.offset, p.stop) for p in problems] == [("truncated", target, True)]
    assert _ids(frames3) == ids[:len(frames3)] and len(frames3) >= 2


def test_lying_chunks_are_refused_without_inflating_them(tmp_path, caplog):
    """Chunks built record by record: one claims 2^40 uncompressed bytes, one a wrong CRC, one an unknown
    compression, one a zstd stream that inflates beyond its claim. Each is reported once; the good ones play."""
    full = _recording(tmp_path, n=12)
    data = open(full, "rb").read()
    recs = mf.records(data)
    chunks = [(off, body) for off, op, body in recs if op == mf.OP_CHUNK]
    assert len(chunks) >= 4
    inner = [mf.chunk_records(b) for _, b in chunks]
    meta = [(op, b) for x in inner for op, b in x if op in (mf.OP_SCHEMA, mf.OP_CHANNEL)]
    inner = [[(op, b) for op, b in x if op == mf.OP_MESSAGE] for x in inner]
    header = next(b for _, op, b in recs if op == mf.OP_HEADER)
    lies = [mf.chunk(inner[1], "zstd", claimed_size=1 << 40),
            mf.chunk(inner[2], crc=12345),
            mf.chunk(inner[3], compression="brotli")]
    if len(inner) > 5:
        lies.append(mf.chunk(inner[4], "zstd", claimed_size=100))
    good = [mf.chunk(x, "zstd") for x in inner[len(lies) + 1:]]
    bad = tmp_path / "lies.mcap"
    bad.write_bytes(mf.assemble([(mf.OP_HEADER, header), (mf.OP_CHUNK, mf.chunk(meta + inner[0]))]
                                + [(mf.OP_CHUNK, c) for c in lies + good] + [(mf.OP_DATA_END, b"\0\0\0\0")],
                                footer=True))
    import resource

    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames, problems, warnings = _read_all(bad, caplog)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 200_000  # kB: nothing was inflated to 1 TB
    assert [p.kind for p in problems] == ["chunk"] * len(lies)
    texts = " ".join(warnings)
    assert "more than the limit" in texts and "CRC" in texts and "brotli" in texts
    assert len(frames) >= 2 and _ids(frames) == sorted(_ids(frames)) and _ids(frames)[-1] == 11


def test_topic_with_the_wrong_message_type_is_refused_at_open(tmp_path):
    from mcap_ros1.writer import Writer
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import String

    p = tmp_path / "odd.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        hdr = mf._header(mf.T0_NS, "cam", 0)
        w.write_message(mf.COLOR_RAW, String(data="not an image"))
        w.write_message(mf.DEPTH_RAW, Image(header=hdr, height=4, width=4, encoding="16UC1", step=8, data=bytes(32)))
        w.write_message(mf.INFO, CameraInfo(header=hdr, height=4, width=4))
        w.finish()
    with pytest.raises(DriverError, match=r"topic /camera/rgb/image_raw \(color\) carries 'std_msgs/String'"):
        MCAPReplayDriver(p).open()


def test_undecodable_frames_are_skipped_and_counted(tmp_path, caplog):
    """A colour image whose data is short for its size, in the middle: that frame is skipped, the rest play."""
    from mcap_ros1.writer import Writer
    from sensor_msgs.msg import CameraInfo, Image

    p = tmp_path / "short.mcap"
    with open(p, "wb") as f:
        w = Writer(f)
        for i in range(6):
            st = mf.stamp_of(i)
            hdr = mf._header(st, "cam", i)
            data = mf.color_image(i, 64, 48).tobytes()
            w.write_message(mf.COLOR_RAW, Image(header=hdr, height=48, width=64, encoding="rgb8", step=192,
                                                data=data[:100] if i == 3 else data), log_time=st)
            w.write_message(mf.DEPTH_RAW, Image(header=hdr, height=48, width=64, encoding="16UC1", step=128,
                                                data=mf.depth_image(i, 64, 48).tobytes()), log_time=st)
            w.write_message(mf.INFO, CameraInfo(header=hdr, height=48, width=64), log_time=st)
        w.finish()
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames, problems, warnings = _read_all(p, caplog)
    assert _ids(frames) == [0, 1, 2, 4, 5]
    assert [p.kind for p in problems] == ["frame"] and f"stamp {mf.stamp_of(3)}" in warnings[0]


def test_truncated_summary_only_is_not_an_error(tmp_path):
    """Cutting into the summary section (after data end) loses no frame."""
    full = _recording(tmp_path, n=6)
    data = open(full, "rb").read()
    bad = tmp_path / "nosummary.mcap"
    bad.write_bytes(data[:-40])
    frames, problems, _ = _read_all(bad)
    assert len(frames) == 6 and problems == []
