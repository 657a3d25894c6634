"""`semloc simulate`: the MCAP recording (ROS 1 profile), read back with mcap + mcap_ros1."""
import hashlib
import json
import math
import os
import struct
import subprocess
import sys

import cv2
import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros1.decoder import DecoderFactory

from semloc.cli import main as semloc_main
from semloc.core import load_map
from semloc.drivers import CameraIntrinsics
from semloc.sim.record import simulate

UC3M = "worlds/uc3m.yaml"
DURATION = 3.0  # s: 90 frames, ~2.5 MB


def read_all(path):
    with open(path, "rb") as f:
        r = make_reader(f, decoder_factories=[DecoderFactory()])
        profile = r.get_header().profile
        msgs = [(ch.topic, sch.name, m.log_time, dec) for sch, ch, m, dec in r.iter_decoded_messages()]
    return profile, msgs


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A small recording made deterministically (seed 7), shared by the tests."""
    out = tmp_path_factory.mktemp("sim") / "rec.mcap"
    assert semloc_main(["simulate", "--world", UC3M, "--duration", str(DURATION), "--seed", "7",
                        "--out", str(out)]) == 0
    return out


def test_topics_types_and_stamps(recording):
    profile, msgs = read_all(recording)
    assert profile == "ros1"
    types = {t: s for t, s, _, _ in msgs}
    assert types == {
        "/camera/rgb/image_raw/compressed": "sensor_msgs/CompressedImage",
        "/camera/depth/image_raw/compressedDepth": "sensor_msgs/CompressedImage",
        "/camera/rgb/camera_info": "sensor_msgs/CameraInfo",
        "/odom": "nav_msgs/Odometry",
        "/cmd_vel": "geometry_msgs/Twist",
        "/semloc/ground_truth": "std_msgs/String",
        "/semloc/room_mark": "semloc/RoomMark",  # --marks rooms (the default)
    }
    by = {}
    for t, _, lt, d in msgs:
        by.setdefault(t, []).append((lt, d))
    n = int(DURATION * 30)
    for t in ("/camera/rgb/image_raw/compressed", "/camera/depth/image_raw/compressedDepth",
              "/camera/rgb/camera_info", "/odom", "/semloc/ground_truth"):
        assert len(by[t]) == n, t
    # one frame = identical header stamps and log times on every topic
    for k in range(n):
        lt = by["/camera/rgb/image_raw/compressed"][k][0]
        truth = json.loads(by["/semloc/ground_truth"][k][1].data)
        assert truth["stamp_ns"] == lt
        for t in ("/camera/rgb/image_raw/compressed", "/camera/depth/image_raw/compressedDepth",
                  "/camera/rgb/camera_info", "/odom"):
            t_lt, msg = by[t][k]
            assert t_lt == lt and msg.header.stamp.to_nsec() == lt, t
    stamps = [lt for lt, _ in by["/odom"]]
    assert np.allclose(np.diff(stamps), 1e9 / 30, atol=2)
    # cmd_vel at >= 10 Hz
    assert len(by["/cmd_vel"]) >= n // 3


def test_images_decode(recording):
    _, msgs = read_all(recording)
    col = [d for t, _, _, d in msgs if t == "/camera/rgb/image_raw/compressed"]
    dep = [d for t, _, _, d in msgs if t == "/camera/depth/image_raw/compressedDepth"]
    info = [d for t, _, _, d in msgs if t == "/camera/rgb/camera_info"]
    assert col[0].format == "rgb8; jpeg compressed bgr8"
    assert dep[0].format == "16UC1; compressedDepth png"
    img = cv2.imdecode(np.frombuffer(bytes(col[0].data), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (240, 320, 3)
    raw = bytes(dep[0].data)
    assert struct.unpack("<iff", raw[:12]) == (0, 0.0, 0.0)
    assert raw[12:20] == b"\x89PNG\r\n\x1a\n"
    d = cv2.imdecode(np.frombuffer(raw[12:], np.uint8), cv2.IMREAD_UNCHANGED)
    assert d.dtype == np.uint16 and d.shape == (240, 320)
    assert 0 < (d == 0).mean() < 0.6 and d.max() <= 8000
    K = CameraIntrinsics.xtion(320, 240).K().ravel()
    assert np.allclose(info[0].K, K) and info[0].header.frame_id == "camera_rgb_optical_frame"
    assert (info[0].width, info[0].height) == (320, 240)


def test_ground_truth_and_odometry(recording):
    world = load_map(UC3M)
    _, msgs = read_all(recording)
    truths = [json.loads(d.data) for t, _, _, d in msgs if t == "/semloc/ground_truth"]
    odom = [d for t, _, _, d in msgs if t == "/odom"]
    assert set(truths[0]) == {"stamp_ns", "node", "supernode", "scene", "at_node", "kidnap", "objects", "pose",
                              "odom_to_map", "door"}
    scenes = {"laboratory", "garage", "classroom"}
    in_view = 0
    for tr in truths:
        assert tr["scene"] in scenes and tr["supernode"] in world.supernode_ids
        assert tr["at_node"] in world.node_index
        if tr["node"] is None:
            assert tr["objects"] == []
        else:
            in_view += 1
            nodes = [o["node"] for o in tr["objects"]]
            assert tr["node"] in nodes
            for o in tr["objects"]:
                assert len(o["position"]) == 3
                x, y, w, h = o["bbox"]
                assert o["class"] == world.nodes[world.node_index[o["node"]]].object
                assert x >= 0 and y >= 0 and w > 0 and h > 0 and x + w <= 320 and y + h <= 240
    assert 0.3 < in_view / len(truths) < 0.95
    for od in odom:
        assert od.header.frame_id == "odom" and od.child_frame_id == "base_link"
        q = od.pose.pose.orientation
        assert abs(q.z ** 2 + q.w ** 2 - 1) < 1e-9


def test_odometry_drifts_from_the_true_heading(tmp_path):
    """The odometry yaw is the true yaw in the odom frame (which starts at the true start pose, ground truth
    odom_to_map) plus a drift: close to the truth, not equal to it, and departing further over time."""
    world = load_map(UC3M)
    out = tmp_path / "r.mcap"
    simulate(world, out, duration=30, seed=2, width=80, height=60, fps=10)
    _, msgs = read_all(out)
    truths = [json.loads(d.data) for t, _, _, d in msgs if t == "/semloc/ground_truth"]
    odom = [d for t, _, _, d in msgs if t == "/odom"]
    o = odom[0].pose.pose
    assert (o.position.x, o.position.y, o.orientation.z) == (0.0, 0.0, pytest.approx(0.0, abs=0.03))
    assert truths[0]["odom_to_map"] == truths[0]["pose"]  # odom frame = the start pose
    err = []
    for tr, od in zip(truths, odom):
        yaw = 2 * math.atan2(od.pose.pose.orientation.z, od.pose.pose.orientation.w)
        err.append(math.remainder(yaw + tr["odom_to_map"][2] - tr["pose"][2], 2 * math.pi))
    err = np.abs(err)
    assert np.median(err) < 0.2  # close to the truth...
    assert err.max() > 0.005  # ...but not equal to it
    assert np.mean(err[-50:]) > np.mean(err[:50])  # the bias walks away


def test_same_seed_same_bytes(recording, tmp_path):
    again = tmp_path / "again.mcap"
    other = tmp_path / "other.mcap"
    world = load_map(UC3M)
    simulate(world, again, duration=DURATION, seed=7)
    simulate(world, other, duration=DURATION, seed=8)
    digest = lambda p: hashlib.sha256(open(p, "rb").read()).hexdigest()  # noqa: E731
    assert digest(again) == digest(recording)
    assert digest(other) != digest(recording)


def test_size_budget(recording):
    """A QVGA minute at 30 Hz, compressed, stays under 60 MB (extrapolated from the sample)."""
    per_frame = os.path.getsize(recording) / (DURATION * 30)
    assert per_frame * 1800 < 60e6
    assert os.path.getsize(recording) < 8e6  # a few MB


def test_raw_mode(tmp_path):
    out = tmp_path / "raw.mcap"
    simulate(load_map(UC3M), out, duration=0.4, seed=1, raw=True)
    _, msgs = read_all(out)
    topics = {t for t, _, _, _ in msgs}
    assert "/camera/rgb/image_raw" in topics and "/camera/depth/image_raw" in topics
    assert "/camera/rgb/image_raw/compressed" not in topics
    img = next(d for t, _, _, d in msgs if t == "/camera/rgb/image_raw")
    dep = next(d for t, _, _, d in msgs if t == "/camera/depth/image_raw")
    assert img.encoding == "rgb8" and len(img.data) == 320 * 240 * 3
    assert dep.encoding == "16UC1" and dep.step == 640 and len(dep.data) == 320 * 240 * 2


def test_replay_driver_reads_it(recording):
    from semloc.drivers.mcap_replay import MCAPReplayDriver

    d = MCAPReplayDriver(str(recording), rate=0)
    d.open()
    frames = []
    while True:
        fr = d.read()
        if fr is None:
            break
        frames.append(fr)
    d.close()
    assert len(frames) == int(DURATION * 30)
    assert frames[0].color.shape == (240, 320, 3) and frames[0].depth.dtype == np.uint16
    assert frames[0].truth["scene"] in ("laboratory", "garage", "classroom")
    assert frames[0].odom_heading is not None


def test_kidnap_and_start_node(tmp_path):
    out = tmp_path / "k.mcap"
    assert semloc_main(["simulate", "--world", UC3M, "--duration", "12", "--fps", "5", "--seed", "3",
                        "--kidnap-at", "3", "--start-node", "9", "--out", str(out)]) == 0
    _, msgs = read_all(out)
    truths = [json.loads(d.data) for t, _, _, d in msgs if t == "/semloc/ground_truth"]
    assert truths[0]["at_node"] == 9 and truths[0]["supernode"] == "garage"
    k = [i for i, t in enumerate(truths) if t["kidnap"]]
    assert len(k) == 1 and truths[k[0]]["supernode"] != truths[k[0] - 1]["supernode"]


def test_vga(tmp_path):
    out = tmp_path / "v.mcap"
    assert semloc_main(["simulate", "--world", UC3M, "--duration", "0.2", "--resolution", "vga",
                        "--out", str(out)]) == 0
    _, msgs = read_all(out)
    info = next(d for t, _, _, d in msgs if t == "/camera/rgb/camera_info")
    assert (info.width, info.height) == (640, 480)


@pytest.mark.parametrize("args, message", [
    (["--world", "nope.yaml"], "nope.yaml"),
    (["--world", UC3M, "--start-node", "99"], "--start-node '99'"),
    (["--world", UC3M, "--kidnap-at", "50", "--duration", "5"], "--kidnap-at 50"),
    (["--world", UC3M, "--scene-of", "garage"], "--scene-of 'garage'"),
    (["--world", UC3M, "--scene-of", "attic=office"], "no supernode 'attic'"),
])
def test_errors_name_the_bad_input(tmp_path, capsys, args, message):
    out = tmp_path / "e.mcap"
    assert semloc_main(["simulate", *args, "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_scene_of_needed_for_unnamed_rooms(tmp_path, capsys):
    p = tmp_path / "w.yaml"
    p.write_text(
        "semloc_map: 1\nobjects: [door, chair, sofa]\nscenes: [office, kitchen]\n"
        "supernodes:\n- {id: roomA}\n- {id: roomB}\n"
        "nodes:\n- {id: 0, supernode: roomA, object: chair}\n- {id: 1, supernode: roomA, object: door, kind: door}\n"
        "- {id: 2, supernode: roomB, object: sofa}\n"
        "edges:\n- {from: 0, to: 1}\n- {from: 1, to: 2}\n")
    out = tmp_path / "x.mcap"
    assert semloc_main(["simulate", "--world", str(p), "--duration", "1", "--out", str(out)]) == 2
    assert "roomA" in capsys.readouterr().err
    assert semloc_main(["simulate", "--world", str(p), "--duration", "1", "--fps", "5", "--out", str(out),
                        "--scene-of", "roomA=office", "--scene-of", "roomB=kitchen"]) == 0
    _, msgs = read_all(out)
    scenes = {json.loads(d.data)["scene"] for t, _, _, d in msgs if t == "/semloc/ground_truth"}
    assert scenes <= {"office", "kitchen"} and scenes


def test_a_crash_leaves_the_old_file_and_a_partial_one(tmp_path):
    """docs/reliability.md: the old recording is untouched, what was recorded is kept as <out>.partial."""
    out = tmp_path / "crash.mcap"
    out.write_bytes(b"previous")

    def boom(frames):
        for k, f in enumerate(frames):
            if k == 5:
                raise RuntimeError("disk on fire")
            yield f

    with pytest.raises(RuntimeError):
        simulate(load_map(UC3M), out, duration=1, seed=0, progress=boom)
    assert out.read_bytes() == b"previous"  # untouched
    assert sorted(os.listdir(tmp_path)) == ["crash.mcap", "crash.mcap.partial"]  # no temp file left
    assert (tmp_path / "crash.mcap.partial").read_bytes()[:8] == b"\x89MCAP0\r\n"


def test_cli_prints_summary_and_help():
    env = dict(os.environ)
    r = subprocess.run([sys.executable, "-m", "semloc", "simulate", "--help"], capture_output=True, text=True, env=env)
    assert r.returncode == 0
    for flag in ("--world", "--duration", "--seed", "--out", "--resolution", "--fps", "--raw", "--kidnap-at",
                 "--start-node", "--scene-of"):
        assert flag in r.stdout
