"""BagReplayDriver on real ROS 1 bags written with Debian's rosbag (tests/mcap_fixtures.write_bag),
next to their MCAP twins; damaged bags; the registry; `semloc convert` and `semloc replay` on bags."""
from __future__ import annotations

import logging
import os
import struct
import subprocess

import numpy as np
import pytest

pytest.importorskip("rosbag")

import mcap_fixtures as mf  # noqa: E402
from semloc.drivers import BagReplayDriver, DriverError, MCAPReplayDriver, open_driver, recording_driver  # noqa: E402
from test_drivers_mcap import _check_frame, check_one_damaged_run  # noqa: E402


def _all(drv):
    with drv:
        return list(drv)


def _same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert np.array_equal(x.color, y.color) and np.array_equal(x.depth, y.depth)
        assert (x.stamp_ns, x.seq, x.truth, x.odom_heading, x.odom_xy, x.intrinsics, x.extras) == \
               (y.stamp_ns, y.seq, y.truth, y.odom_heading, y.odom_xy, y.intrinsics, y.extras)


@pytest.mark.parametrize("color,depth,compression", [("raw", "raw", "none"), ("jpeg", "compressedDepth", "bz2"),
                                                      ("bgr8", "png", "lz4")])
def test_bag_replays_like_its_mcap_twin(tmp_path, color, depth, compression):
    kw = dict(n=12, color=color, depth=depth)
    m = mf.write_recording(tmp_path / "r.mcap", **kw)
    b = mf.write_bag(tmp_path / "r.bag", compression=compression, **kw)
    frames = _all(BagReplayDriver(b, rate=0))
    _same(frames, _all(MCAPReplayDriver(m, rate=0)))
    for i, f in enumerate(frames):
        _check_frame(f, i, jpeg=color == "jpeg")
        assert f.extras["cmd_vel"] == pytest.approx((0.2, 0.01 * i))
    drv = BagReplayDriver(b, rate=0)
    drv.open()
    assert drv.frame_count() == 12 and drv.video_modes()[0].fps == 30
    drv.close()


def test_rate_loop_and_offset_as_mcap(tmp_path):
    m = mf.write_recording(tmp_path / "r.mcap", n=10)
    b = mf.write_bag(tmp_path / "r.bag", n=10)
    for kw in (dict(rate=0, loop=True), dict(rate=0, start_offset=0.1)):
        got = []
        for path, cls in ((m, MCAPReplayDriver), (b, BagReplayDriver)):
            drv = cls(path, **kw)
            drv.open()
            got.append([(f.stamp_ns, f.seq, dict(f.extras)) for f, _ in zip(drv, range(25))])
            drv.close()
        assert got[0] == got[1]
    assert len(got[1]) == 7 and got[1][0][0] == mf.stamp_of(3)  # 0.1 s at 30 Hz skips 3 frames
    import time

    drv = BagReplayDriver(b, rate=1.0)
    drv.open()
    t0 = time.monotonic()
    assert len(list(drv)) == 10
    assert time.monotonic() - t0 >= 9 / 30 * 0.9  # paced at the recorded 30 Hz
    drv.close()


def test_topics_under_a_robot_namespace_are_found(tmp_path):
    b = mf.write_bag(tmp_path / "ns.bag", n=4, namespace="/mobe")
    drv = BagReplayDriver(b, rate=0)
    frames = _all(drv)
    assert len(frames) == 4 and drv.topics["color"] == "/mobe/camera/rgb/image_raw"
    assert drv.topics["truth"] == "/mobe/semloc/ground_truth" and frames[2].truth["node"] == 0
    assert frames[1].odom_heading == pytest.approx(mf.yaw(1))


def test_registry_and_format_by_content(tmp_path):
    b = mf.write_bag(tmp_path / "r.bag", n=3)
    assert isinstance(open_driver(str(b)), BagReplayDriver)
    assert isinstance(open_driver(f"bag://{b}?rate=0"), BagReplayDriver)
    disguised = tmp_path / "really_mcap.bag"
    disguised.write_bytes(open(mf.write_recording(tmp_path / "m.mcap", n=3), "rb").read())
    assert isinstance(recording_driver(disguised), MCAPReplayDriver)  # the magic decides, not the name
    junk = tmp_path / "junk.bag"
    junk.write_bytes(b"#ROSBAG V1.2\n" + bytes(100))
    with pytest.raises(DriverError, match=r"junk.bag is a rosbag of version '1.2'"):
        BagReplayDriver(junk).open()
    junk.write_bytes(b"nothing like a bag" * 5)
    with pytest.raises(DriverError, match=r"junk.bag is not a ROS 1 bag \(bad magic at byte offset 0\)"):
        BagReplayDriver(junk).open()
    other = tmp_path / "junk.dat"
    other.write_bytes(b"nothing like a bag" * 5)
    with pytest.raises(DriverError, match=r"junk.dat is neither an MCAP file nor a ROS 1 bag"):
        recording_driver(other)


# --------------------------------------------------------------------------- damaged bags
def _chunks(data: bytes) -> list[tuple[int, int]]:
    """(offset, total length) of each chunk record of a bag, from its own framing."""
    pos, out = 13, []
    while pos < len(data):
        (hl,) = struct.unpack_from("<I", data, pos)
        header = data[pos + 4:pos + 4 + hl]
        (dl,) = struct.unpack_from("<I", data, pos + 4 + hl)
        if b"op=\x05" in header:
            out.append((pos, 8 + hl + dl))
        pos += 8 + hl + dl
    return out


def _read_damaged(path):
    """Every frame the damaged bag holds (a normal end, as for MCAP), and the problems, as one text."""
    with BagReplayDriver(path, rate=0) as drv:
        frames = list(drv)
    assert drv.problems
    return frames, "; ".join(f"recording {path} {p.text}" for p in drv.problems), drv


def _ids(frames):
    return [(int(f.depth[-1, -1]) - 500) // 10 for f in frames]


@pytest.fixture
def small_chunks(tmp_path):
    path = mf.write_bag(tmp_path / "full.bag", n=30, chunk_threshold=20_000)
    data = open(path, "rb").read()
    assert len(_chunks(data)) >= 5
    return path, data


@pytest.mark.parametrize("keep", [0.35, 0.6, 0.9])
def test_truncated_bag_yields_its_intact_frames(tmp_path, small_chunks, keep):
    _, data = small_chunks
    cut = int(len(data) * keep)
    bad = tmp_path / "cut.bag"
    bad.write_bytes(data[:cut])
    frames, msg, drv = _read_damaged(bad)
    assert str(bad) in msg and "truncated at byte offset" in msg and drv.truncated
    offset = int(msg.split("byte offset ")[1].split(" ")[0])
    assert 13 <= offset <= cut
    assert _ids(frames) == list(range(len(frames)))  # consecutive, from the start
    for i, f in enumerate(frames):
        _check_frame(f, i)
    chunks = _chunks(data)
    complete = [p for p, n in chunks if p + n <= cut]  # every chunk wholly before the cut was read
    assert len(frames) >= int(len(complete) * 30 / len(chunks)) - 2


def test_unindexed_bag_reads_every_chunk_with_one_warning(tmp_path, small_chunks, caplog):
    """What `rosbag record` leaves when it is killed: no index (index_pos 0), no index section."""
    _, data = small_chunks
    chunks = _chunks(data)
    end = chunks[-1][0] + chunks[-1][1]
    (hl,) = struct.unpack_from("<I", data, 13)
    header = bytearray(data[17:17 + hl])
    i = header.index(b"index_pos=") + len(b"index_pos=")
    header[i:i + 8] = bytes(8)
    # the last chunk's connection-index records follow it; cut right after them (where the index section began)
    index_pos = struct.unpack_from("<Q", data, 17 + data[17:17 + hl].index(b"index_pos=") + 10)[0]
    bad = tmp_path / "recorded.bag.active"
    bad.write_bytes(data[:17] + bytes(header) + data[17 + hl:index_pos])
    assert end <= index_pos
    with pytest.raises(Exception):  # rosbag itself refuses it
        import rosbag

        rosbag.Bag(str(bad))
    with caplog.at_level(logging.WARNING, logger="semloc.drivers"):
        frames = _all(BagReplayDriver(bad, rate=0))
    assert _ids(frames) == list(range(30))
    assert sum("has no index" in r.getMessage() and "rosbag reindex" in r.getMessage() for r in caplog.records) >= 1
    assert open(bad, "rb").read()[:17 + hl] == data[:17] + bytes(header)  # never written to


def test_corrupt_chunk_is_skipped_and_reported(tmp_path):
    path = mf.write_bag(tmp_path / "full.bag", n=30, chunk_threshold=20_000, compression="bz2")
    data = bytearray(open(path, "rb").read())
    chunks = _chunks(bytes(data))
    cpos, clen = chunks[2]
    mid = cpos + clen // 2
    for k in range(16):
        data[mid + k] ^= 0xFF
    bad = tmp_path / "flipped.bag"
    bad.write_bytes(bytes(data))
    frames, msg, drv = _read_damaged(bad)
    assert str(bad) in msg and f"corrupt at byte offset {cpos}" in msg and "bz2" in msg
    assert drv.damaged_chunks == 1 and not drv.truncated
    check_one_damaged_run(frames)


def test_first_chunk_lost_connections_come_from_the_index(tmp_path):
    path = mf.write_bag(tmp_path / "full.bag", n=30, chunk_threshold=20_000, compression="bz2")
    data = bytearray(open(path, "rb").read())
    cpos, clen = _chunks(bytes(data))[0]
    for k in range(16):
        data[cpos + clen // 2 + k] ^= 0xFF
    bad = tmp_path / "first.bag"
    bad.write_bytes(bytes(data))
    frames, msg, _ = _read_damaged(bad)
    assert f"corrupt at byte offset {cpos}" in msg
    assert _ids(frames)[-1] == 29 and len(frames) >= 20


# --------------------------------------------------------------------------- the commands
def test_semloc_convert_both_ways(tmp_path, semloc_cmd):
    m = mf.write_recording(tmp_path / "r.mcap", n=8, color="jpeg", depth="compressedDepth")
    b = tmp_path / "r.bag"
    out = subprocess.run(semloc_cmd + ["convert", m, str(b), "--compression", "lz4"], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert "converted 48 messages on 6 topics" in out.stdout
    info = subprocess.run(["rosbag", "info", str(b)], capture_output=True, text=True).stdout
    assert "lz4" in info and "/camera/rgb/image_raw/compressed" in info
    back = tmp_path / "back.mcap"
    assert subprocess.run(semloc_cmd + ["convert", str(b), str(back)], capture_output=True).returncode == 0
    _same(_all(MCAPReplayDriver(back, rate=0)), _all(MCAPReplayDriver(m, rate=0)))
    # a damaged input: what can be read is converted, each damage on one line, exit 1; a good output survives
    data = open(b, "rb").read()
    cut = tmp_path / "cut.bag"
    cut.write_bytes(data[:len(data) * 2 // 3])
    out = subprocess.run(semloc_cmd + ["convert", str(cut), str(back)], capture_output=True, text=True)
    assert out.returncode == 1 and "truncated at byte offset" in out.stderr and "Traceback" not in out.stderr
    assert len(_all(MCAPReplayDriver(back, rate=0))) >= 3
    for args, needle in (([m, str(tmp_path / "x.txt")], "name it .mcap or .bag"),
                         ([m, str(tmp_path / "no" / "x.bag")], "does not exist"),
                         ([str(tmp_path / "none.mcap"), str(b)], "does not exist")):
        before = open(b, "rb").read()
        out = subprocess.run(semloc_cmd + ["convert", *args], capture_output=True, text=True)
        assert out.returncode == 2 and needle in out.stderr and len(out.stderr.strip().splitlines()) == 1
        assert open(b, "rb").read() == before


@pytest.mark.slow
def test_semloc_replay_of_a_bag_equals_its_mcap_twin(tmp_path, semloc_cmd, uc3m_path):
    """A simulated recording written as a bag with the rosbag API: the same steps and figures."""
    import json

    m = tmp_path / "sim.mcap"
    subprocess.run(semloc_cmd + ["simulate", "--world", uc3m_path, "--seed", "202", "--duration", "20",
                                 "--fps", "10", "--out", str(m)], check=True, capture_output=True)
    b = tmp_path / "sim.bag"
    subprocess.run(semloc_cmd + ["convert", str(m), str(b)], check=True, capture_output=True)
    runs = {}
    for rec in (m, b):
        out = tmp_path / f"{rec.suffix[1:]}.jsonl"
        r = subprocess.run(semloc_cmd + ["replay", str(rec), "--map", uc3m_path, "--out", str(out), "--json"],
                           capture_output=True, text=True)
        assert r.returncode == 0, r.stderr
        fig = json.loads(r.stdout)
        fig.pop("fps")
        runs[rec.suffix] = (fig, [json.loads(line) for line in open(out)])
    assert runs[".bag"] == runs[".mcap"] and runs[".bag"][0]["steps"] >= 3
