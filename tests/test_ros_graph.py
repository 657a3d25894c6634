"""The ROS graph for real: a roscore of our own on loopback, roslaunch of the
package's launch files, and a rospy subscriber in this process.

* localization.launch fed with good and malformed detections (NaN, unknown
  class, mismatched and empty arrays): the node keeps running and publishing,
  counts what it dropped, and its services work.
* replay.launch on a simulated recording: the semantic pose reaches the true
  room for most of the run and every distribution sums to 1.
* recognition_node's detector backends (onnx, topic) and their start-up errors.

Every fixture tears down what it started and checks that no process with
this test's ROS_MASTER_URI is left.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
import yaml
from semloc.util import free_port, stop_process_group  # noqa: E402

from ros_fixtures import (Collector, Launch, _describe, _detections, _node_procs, _nodes, _procs_with,  # noqa: F401
                          _stamp, _wait, check_interface, localization_launch)

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")

pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")


# ------------------------------------------------------ localization_node
@pytest.fixture(scope="module")
def localization(ros):
    yield from localization_launch(ros, "tloc", UC3M)


def test_localization_node_survives_malformed_detections(ros, localization):
    import rospy
    from std_msgs.msg import String, UInt32

    from semloc.msg import DetectionArray, Distribution, SemanticPose

    poses = Collector("/tloc/semantic_pose", SemanticPose)
    dists = Collector("/tloc/node_distribution_semantic", Distribution)
    bad = Collector("/tloc/localization_node/bad_messages", UInt32)
    room = Collector("/tloc/current_room", String)
    pub = rospy.Publisher("/tloc/detections", DetectionArray, queue_size=200)
    try:
        _wait(lambda: pub.get_num_connections() > 0 and poses.sub.get_num_connections() > 0, 30, "connections")
        # A walk through the laboratory: chair, table, monitor, cabinet (views of 8 frames each).
        walk = ["chair", "table", "monitor", "cabinet", "chair", "table"]
        i = 0
        for cls in walk:
            for _ in range(8):
                pub.publish(_detections(i, cls))
                i += 1
                time.sleep(0.01)
        _wait(lambda: poses.snapshot(), 20, "a semantic pose from good detections")
        n_before = len(poses.snapshot())
        # The bad ones: NaN probability, unknown class, a class vector with no class_names,
        # all-zero class probabilities (not a distribution).
        for m in (_detections(i, "chair", p=math.nan), _detections(i + 1, "unicorn"),
                  _detections(i + 2, "chair", probs=[0.9]),
                  _detections(i + 3, "chair", probs=[0.0, 0.0, 0.0], names=["door", "chair", "table"])):
            pub.publish(m)
            time.sleep(0.05)
        i += 4
        pub.publish(_detections(i, None))  # empty detections array: a valid "nothing seen" message
        i += 1
        _wait(lambda: bad.snapshot() and bad.snapshot()[-1][1].data >= 4, 20, "the bad-message counter to reach 4")
        for cls in ["whiteboard", "chair", "table", "monitor"]:
            for _ in range(8):
                pub.publish(_detections(i, cls))
                i += 1
                time.sleep(0.01)
        _wait(lambda: len(poses.snapshot()) > n_before + 10, 20, "semantic poses after the bad messages")
        assert localization.alive(), localization.output()
        assert "/tloc/localization_node" in _nodes(ros)
        import rospy

        # exactly the four bad ones (the empty array is fine); ~bad_messages also counts what a loaded machine
        # made the node drop (queue reasons), never less than the bad ones
        _wait(lambda: rospy.get_param("/tloc/localization_node/stats/dropped/bad_content", 0) >= 4, 10, "stats")
        assert rospy.get_param("/tloc/localization_node/stats/dropped/bad_content") == 4
        assert bad.snapshot()[-1][1].data >= 4
        out = localization.output()
        assert "probability" in out and "unicorn" in out  # logged through rosout, naming the field
        for _, d in dists.snapshot():
            assert abs(sum(d.probabilities) - 1.0) < 1e-6 and len(d.ids) == 20 and d.semantic
        assert room.snapshot() and room.snapshot()[-1][1].data in {"laboratory", "garage", "classroom"}
    finally:
        for c in (poses, dists, bad, room):
            c.close()
        pub.unregister()


def test_localization_services(ros, localization, tmp_path):
    import rospy
    from std_srvs.srv import Trigger

    from semloc.core import load_map
    from semloc.msg import DetectionArray, Distribution
    from semloc.srv import SaveMap, SetInitialNode

    for s in ("global_localization", "global_localization_trigger", "set_initial_node", "save_map"):
        rospy.wait_for_service(f"/tloc/{s}", timeout=20)
    r = rospy.ServiceProxy("/tloc/set_initial_node", SetInitialNode)(node="nowhere")
    assert not r.success and "nowhere" in r.message
    assert rospy.ServiceProxy("/tloc/set_initial_node", SetInitialNode)(node="9").success
    dists = Collector("/tloc/node_distribution", Distribution)
    pub = rospy.Publisher("/tloc/detections", DetectionArray, queue_size=200)
    try:
        _wait(lambda: pub.get_num_connections() > 0 and dists.sub.get_num_connections() > 0, 30, "connections")
        i = 10_000
        for cls in ["bicycle", "shelf", "bicycle"]:  # garage objects, near node 9
            for _ in range(8):
                pub.publish(_detections(i, cls))
                i += 1
                time.sleep(0.01)
        _wait(lambda: dists.snapshot(), 20, "a distribution after set_initial_node")
        d = dists.snapshot()[-1][1]
        garage = sum(p for nid, p in zip(d.ids, d.probabilities) if 8 <= int(nid) <= 12)
        assert garage > 0.9  # started at node 9 (garage) and saw garage objects
        r = rospy.ServiceProxy("/tloc/global_localization_trigger", Trigger)()
        assert r.success and "uniform" in r.message
        out = tmp_path / "learned.yaml"
        r = rospy.ServiceProxy("/tloc/save_map", SaveMap)(path=str(out))
        assert r.success and r.path == str(out)
        assert load_map(out).node_ids == load_map(UC3M).node_ids
        r = rospy.ServiceProxy("/tloc/save_map", SaveMap)(path=str(tmp_path / "no" / "such" / "dir.yaml"))
        assert not r.success and "no/such" in r.message
    finally:
        dists.close()
        pub.unregister()


def test_unknown_parameter_stops_the_node_at_start(ros, tmp_path):
    """A mistyped parameter (the old ~step_policy) is an error naming the valid one, not silently ignored."""
    params = tmp_path / "params.yaml"
    params.write_text("step_policy: frame\n")
    launch = Launch(ros["env"], ros["tmp"], "semloc", "localization.launch", "robot:=tbad", f"map:={UC3M}",
                    f"params:={params}")
    try:
        _wait(lambda: "did you mean ~pipeline/step_policy" in launch.output(), 60, "the node's start-up error")
        assert "unknown parameter ~step_policy" in launch.output()
        _wait(lambda: "/tbad/localization_node" not in _nodes(ros), 20, "localization_node to exit")
    finally:
        launch.stop()


# ------------------------------------------------------------ replay.launch
@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "uc3m.mcap"
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    out = subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "7", "--duration", "60", "--fps", "15",
                          "--out", str(path)], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return str(path)


def test_replay_launch_localizes_in_the_true_room(ros, recording):
    from std_msgs.msg import String

    from semloc.msg import Distribution, SemanticPose

    poses = Collector("/mobe/semantic_pose", SemanticPose)
    truth = Collector("/mobe/ground_truth", String)
    dists = [Collector(f"/mobe/{t}", Distribution) for t in
             ("node_distribution", "node_distribution_semantic", "supernode_distribution",
              "supernode_distribution_semantic")]
    # SEMLOC_TEST_MODELS: other trained models than the shipped ones (e.g. while retraining them)
    models = os.environ.get("SEMLOC_TEST_MODELS", "")
    before = set(_node_procs(ros["uri"]))  # e.g. localization.launch of the tests above, still up
    launch = Launch(ros["env"], ros["tmp"], "semloc", "replay.launch", f"recording:={recording}", "rate:=1.5",
                    f"models:={models}")
    try:
        # the recording lasts 60 s; at rate 1.5 about 40 s, then camera_node says so
        _wait(lambda: "end of recording" in launch.output() or not launch.alive(), 120, "the end of the replay", 0.5)
        assert launch.alive(), launch.output()[-3000:]
        time.sleep(1.0)  # the last frames through recognition and localization
        truth_of, viewing = {}, set()
        for _, m in truth.snapshot():
            doc = json.loads(m.data)
            truth_of[doc["stamp_ns"]] = str(doc["supernode"])
            if doc["node"] is not None:
                viewing.add(doc["stamp_ns"])
        got = [(p.header.stamp.to_nsec(), p) for _, p in poses.snapshot()]
        assert len(truth_of) > 400 and len(got) > 50, (len(truth_of), len(got), launch.output()[-3000:])
        assert all(s in truth_of for s, _ in got)  # every pose carries the stamp of a camera image
        # scored while the robot looks at an object: during a transit (a long drive through a door) the pose
        # holds the room of the last observation, by design; and after the first 5 s (stamp time), when the
        # first estimates (from the uniform prior, one object seen) are guesses
        t0 = min(truth_of)
        matched = [(truth_of[s], p.supernode) for s, p in got if s in viewing and s >= t0 + 5_000_000_000]
        assert len(matched) > 30
        right = sum(t == s for t, s in matched) / len(matched)
        print(f"replay.launch: {len(got)} poses for {len(truth_of)} frames, {100 * right:.1f} % in the true room")
        assert right > 0.6, f"the semantic pose was in the true room for only {100 * right:.0f} % of the run"
        for c in dists:
            msgs = c.snapshot()
            assert len(msgs) >= len(got) - 5
            for _, d in msgs:
                assert abs(sum(d.probabilities) - 1.0) < 1e-6
                assert all(p >= 0 for p in d.probabilities)
        assert all(0.0 <= p.p_node <= 1.0 and 0.0 <= p.p_supernode <= 1.0 and math.isfinite(p.entropy) for _, p in got)
    finally:
        for c in (poses, truth, *dists):
            c.close()
        launch.stop()
    left = set(_node_procs(ros["uri"])) - before
    assert not left, f"processes of replay.launch survived: {_describe(left)}"


# ------------------------------------------------------------- zenoh_bridge
@pytest.mark.zenoh
def test_zenoh_bridge_node_carries_pose_out_and_teleop_in(ros, localization):
    """zenoh_bridge next to localization_node: poses reach a Zenoh client, a teleop command comes
    back on cmd_vel clamped to MOB-E's limits, and the driver's room mark on /semloc/room_mark."""
    import rospy
    from geometry_msgs.msg import Twist

    from semloc.bridge import TeleopClient, make_config, wire
    from semloc.bridge.motion import load_profile
    from semloc.bridge.session import open_session
    from semloc.msg import DetectionArray, RoomMark
    from semloc.srv import MarkRoom

    port = free_port()
    log = open(os.path.join(ros["tmp"], "zenoh_bridge.log"), "w")
    node = subprocess.Popen([os.path.join(ROOT, "nodes", "zenoh_bridge"), "__ns:=/tloc", f"_map:={UC3M}",
                             f"_listen:=tcp/127.0.0.1:{port}"], env=ros["env"], stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True)
    cmd = Collector("/tloc/cmd_vel", Twist)
    marks = Collector("/semloc/room_mark", RoomMark)
    pub = rospy.Publisher("/tloc/detections", DetectionArray, queue_size=200)
    session = None
    poses = []
    try:
        _wait(lambda: "on Zenoh key" in open(log.name).read() or node.poll() is not None, 60, "zenoh_bridge")
        assert node.poll() is None, open(log.name).read()
        from semloc.ros import zenoh_bridge

        check_interface(ros["master"], "/tloc/zenoh_bridge", "/tloc", zenoh_bridge.INTERFACE)  # docs/ros.md's table
        session = open_session(make_config(mode="client", connect=[f"tcp/127.0.0.1:{port}"]), "test client")
        sub = session.declare_subscriber("semloc/tloc/pose", lambda s: poses.append(wire.decode(bytes(s.payload.to_bytes()))))
        _wait(lambda: pub.get_num_connections() > 0, 30, "localization_node on detections")
        time.sleep(1.0)  # the bridge's subscriptions to localization_node connect
        i = 20_000
        for cls in ["bicycle", "shelf", "cabinet", "bicycle", "shelf"]:
            for _ in range(8):
                pub.publish(_detections(i, cls))
                i += 1
                time.sleep(0.01)
        _wait(lambda: poses, 20, "a pose on Zenoh")
        assert poses[-1].supernode in {"laboratory", "garage", "classroom"} and 0 < poses[-1].p_supernode <= 1
        teleop = TeleopClient(session, "tloc")
        assert teleop.claim()
        limit = load_profile(os.path.join(ROOT, "firmware_config", "robot", "mobe.yaml")).max_linear
        for _ in range(20):
            teleop.send(5.0, 0.0)  # far over the limit
            time.sleep(0.05)
        _wait(lambda: any(m.linear.x > 0 for _, m in cmd.snapshot()), 10, "cmd_vel from the bridge")
        assert max(m.linear.x for _, m in cmd.snapshot()) <= limit + 1e-9
        # the driver's room mark comes out on /semloc/room_mark, stamped on arrival; ~mark_room does the same
        t0 = rospy.Time.now()
        teleop.mark("lab", "laboratory")
        _wait(lambda: marks.snapshot(), 10, "the room mark on /semloc/room_mark")
        m = marks.snapshot()[-1][1]
        assert (m.room, m.scene) == ("lab", "laboratory") and m.header.stamp >= t0
        mark_room = rospy.ServiceProxy("/tloc/zenoh_bridge/mark_room", MarkRoom)
        assert mark_room(room="garage", scene="").success
        assert not mark_room(room="", scene="garage").success  # an end of room has no scene
        _wait(lambda: len(marks.snapshot()) == 2, 10, "the service's mark")
        assert (marks.snapshot()[-1][1].room, marks.snapshot()[-1][1].scene) == ("garage", "")
        sub.undeclare()
    finally:
        if session is not None:
            session.close()
        cmd.close()
        marks.close()
        pub.unregister()
        stop_process_group(node)
        log.close()


def test_docs_bring_your_own_detector_example_runs(ros, localization, tmp_path):
    """docs/ros.md's detector example, run as written, moves localization_node."""
    import re

    from std_msgs.msg import UInt32

    from semloc.msg import SemanticPose

    text = open(os.path.join(ROOT, "docs", "ros.md")).read()
    (code,) = [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if "my_detector" in b]
    script = tmp_path / "my_detector.py"
    script.write_text(code)
    poses = Collector("/tloc/semantic_pose", SemanticPose)
    bad = Collector("/tloc/localization_node/bad_messages", UInt32)
    try:
        _wait(lambda: poses.sub.get_num_connections() > 0, 30, "semantic_pose connection")
        time.sleep(0.5)
        n_bad = bad.snapshot()[-1][1].data if bad.snapshot() else 0
        t0 = time.time()
        out = subprocess.run([sys.executable, str(script)], env=dict(ros["env"], ROS_NAMESPACE="/tloc"),
                             capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        _wait(lambda: [p for _, p in poses.snapshot() if p.header.stamp.to_sec() >= t0], 10, "poses from the example")
        assert (bad.snapshot()[-1][1].data if bad.snapshot() else 0) == n_bad
    finally:
        poses.close()
        bad.close()


# ------------------------------------------------- recognition_node's detector backends
# ~detector onnx with an ONNX model built by the test gives, image for image, the detections of
# `semloc replay --detector onnx` on the same recording; ~detector topic maps an external detector's
# labels and reclassifies the scene with them; a broken model, a class map naming an unknown class and
# an unsupported output layout stop the node with one fatal line (exit code 2).

class Node(Launch):
    """One node script of ours (its own session) instead of a launch file; output() and stop() as Launch's."""

    def __init__(self, ros, name, *args):
        self.log = open(os.path.join(ros["tmp"], f"{name}-{time.time():.3f}.log"), "w")
        self.proc = subprocess.Popen([os.path.join(ROOT, "nodes", name), *args], env=ros["env"], stdout=self.log,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)


@pytest.fixture(scope="module")
def det_files(tmp_path_factory):
    pytest.importorskip("onnx", reason="the test extras install onnx (pip install -e '.[test]')")
    from detector_fixtures import make_model, make_recording

    d = tmp_path_factory.mktemp("rosdet")
    return {"rec": make_recording(str(d / "rec.mcap")), "model": make_model(str(d / "m.onnx")), "dir": d}


def test_onnx_detections_are_the_same_offline_and_through_recognition_node(ros, det_files):
    from detector_fixtures import semloc

    from semloc.msg import DetectionArray

    offline = det_files["dir"] / "offline.jsonl"
    out = semloc("replay", det_files["rec"], "--map", UC3M, "--detector", "onnx", "--model", det_files["model"],
                 "--class-map", "coco", "--detections-out", str(offline))
    assert out.returncode == 0, out.stderr
    want = {f["stamp_ns"]: f["detections"] for f in map(json.loads, open(offline))}
    dets = Collector("/tdet/detections", DetectionArray)
    rec = Node(ros, "recognition_node", "__ns:=/tdet", f"_map:={UC3M}", "_detector:=onnx",
               f"_model:={det_files['model']}", "_class_map:=coco")
    cam = None
    try:
        _wait(lambda: "waiting for" in rec.output() or rec.proc.poll() is not None, 60, "recognition_node")
        assert rec.proc.poll() is None, rec.output()
        assert "detector onnx" in rec.output()
        _wait(lambda: dets.sub.get_num_connections() > 0, 30, "a connection to /tdet/detections")
        cam = Node(ros, "camera_node", "__ns:=/tdet/camera", "_driver:=mcap", f"_recording:={det_files['rec']}",
                   "_restamp:=false", "_rate:=1.0", "_publish_truth:=false", "_publish_odom:=false")
        _wait(lambda: "end of recording" in cam.output() or cam.proc.poll() is not None, 60, "the end of the replay")
        time.sleep(1.0)
        got = {m.header.stamp.to_nsec(): m for _, m in dets.snapshot()}
        assert len(got) >= 0.8 * len(want), (len(got), len(want), rec.output()[-2000:])
        for stamp, m in got.items():
            w = want[stamp]  # every image the node saw is one of the recording's, with its stamp
            assert [d.class_name for d in m.detections] == [x["class"] for x in w]
            for d, x in zip(m.detections, w):
                assert d.probability == pytest.approx(x["p"], abs=1e-5)
                assert (d.bbox.x_offset, d.bbox.y_offset, d.bbox.width, d.bbox.height) == tuple(int(v) for v in x["bbox"])
                assert d.has_position
                assert (d.position.x, d.position.y, d.position.z) == pytest.approx(tuple(x["position"]), abs=1e-3)
    finally:
        dets.close()
        for n in (cam, rec):
            if n is not None:
                n.stop()


def test_topic_backend_maps_external_detections_and_reclassifies_the_scene(ros, det_files, tmp_path):
    import rospy
    from sensor_msgs.msg import CameraInfo, Image

    from semloc.core import Detection, load_map
    from semloc.drivers.base import CameraIntrinsics
    from semloc.msg import Detection as DetMsg
    from semloc.msg import DetectionArray, SceneEstimate
    from semloc.perception import Recognizer
    from semloc.perception.detectors import ClassMap, TopicDetector
    from semloc.ros import convert

    cm = tmp_path / "cm.yaml"
    cm.write_text(yaml.safe_dump({"names": ["person", "desk", "dining table", "chair"],
                                  "map": {"desk": "table", "dining table": "table", "chair": "chair"}}))
    out_dets = Collector("/ttop/detections", DetectionArray)
    scenes = Collector("/ttop/scene", SceneEstimate)
    pubs = {"rgb": rospy.Publisher("/ttop/camera/rgb/image_raw", Image, queue_size=5),
            "depth": rospy.Publisher("/ttop/camera/depth/image_raw", Image, queue_size=5),
            "info": rospy.Publisher("/ttop/camera/rgb/camera_info", CameraInfo, queue_size=5, latch=True),
            "dets": rospy.Publisher("/ttop/yolo/detections", DetectionArray, queue_size=5)}
    node = Node(ros, "recognition_node", "__ns:=/ttop", f"_map:={UC3M}", "_detector:=topic",
                "_detections_in:=yolo/detections", f"_class_map:={cm}")
    try:
        _wait(lambda: "waiting for" in node.output() or node.proc.poll() is not None, 60, "recognition_node")
        assert node.proc.poll() is None, node.output()
        _wait(lambda: all(p.get_num_connections() > 0 for p in pubs.values()) and out_dets.sub.get_num_connections()
              and scenes.sub.get_num_connections(), 30, "the node's connections")
        K = CameraIntrinsics.xtion(320, 240)
        rng = np.random.default_rng(5)
        color = rng.integers(0, 255, (240, 320, 3), dtype=np.uint8)
        depth = np.full((240, 320), 2400, np.uint16)
        stamp = rospy.Time(2000, 0)
        pubs["info"].publish(convert.camera_info_msg(K, stamp, "cam"))
        time.sleep(0.3)
        arr = DetectionArray(class_names=["person", "desk", "dining table", "chair"])
        arr.header.stamp = stamp
        arr.detections.append(DetMsg(class_name="dining table", probability=0.5, class_probs=[0.3, 0.2, 0.5, 0.0]))
        arr.detections[0].bbox.x_offset, arr.detections[0].bbox.y_offset = 40, 60
        arr.detections[0].bbox.width, arr.detections[0].bbox.height = 100, 80
        arr.detections.append(DetMsg(class_name="person", probability=0.9))
        pubs["dets"].publish(arr)  # before its images: the node waits for them
        pubs["rgb"].publish(convert.image_to_msg(color, stamp, "cam"))
        pubs["depth"].publish(convert.image_to_msg(depth, stamp, "cam"))
        _wait(lambda: out_dets.snapshot() and scenes.snapshot(), 20, "detections and scene from the node")
        (m,) = [m for _, m in out_dets.snapshot()]
        (s,) = [s for _, s in scenes.snapshot()]
        assert m.header.stamp == stamp and s.header.stamp == stamp
        (d,) = m.detections  # the person is not mapped
        assert d.class_name == "table" and d.probability == pytest.approx(0.7)  # desk 0.2 + dining table 0.5
        assert d.has_position and d.position.z == pytest.approx(2.4)
        # the same as the recognizer offline: P0 from the image, reclassified with the mapped detections
        world = load_map(UC3M)
        rec = Recognizer.load(detector=TopicDetector(ClassMap.load(str(cm)).with_names(None))).for_world(
            world.objects, world.scenes)
        r = rec.recognize(color, depth, K, detections=[Detection("dining table", 0.5,
                                                                 {"person": 0.3, "desk": 0.2, "dining table": 0.5},
                                                                 (40, 60, 100, 80))])
        assert list(s.scene_names) == world.scenes
        np.testing.assert_allclose(s.p0, r.p0, atol=1e-6)
        np.testing.assert_allclose(s.posterior, r.scene, atol=1e-6)
        assert not np.allclose(np.log(np.asarray(s.posterior)), np.log(np.asarray(s.p0)))
    finally:
        for c in (out_dets, scenes):
            c.close()
        for p in pubs.values():
            p.unregister()
        node.stop()


def test_bad_detector_setups_stop_the_node_with_one_fatal_line(ros, det_files, tmp_path):
    from semloc.perception.detectors.synthetic import fixed_output_model

    broken = tmp_path / "broken.onnx"
    broken.write_bytes(b"\x08\x07garbage")
    cm = tmp_path / "cm.yaml"
    cm.write_text(yaml.safe_dump({"map": {"tv": "screen"}}))
    seg = fixed_output_model(str(tmp_path / "seg.onnx"), np.full((1, 116, 30), 0.1, np.float32), (320, 320))
    cases = [([f"_model:={broken}"], [str(broken), "not an ONNX file"]),
             ([f"_model:={det_files['model']}", f"_class_map:={cm}"], [str(cm), "'tv'", "'screen'", "door, chair"]),
             ([f"_model:={seg}"], [seg, "is not a supported layout"])]
    for k, (args, needles) in enumerate(cases):
        node = Node(ros, "recognition_node", f"__ns:=/tbad{k}", f"_map:={UC3M}", "_detector:=onnx", *args)
        try:
            node.proc.wait(timeout=60)
            text = node.output()
            assert node.proc.returncode == 2, text
            (line,) = [ln for ln in text.splitlines() if "recognition_node:" in ln and "FATAL" in ln]
            for n in needles:
                assert n in line, (n, line)
        finally:
            node.stop()
