"""The ROS graph under load and on rosbags, on a real roscore (tests/ros_fixtures.py).

* A flood of 5,000 DetectionArray messages: every message is either processed
  or counted as dropped (sequence gaps + the node's full queue), and the next
  good message is handled within a bounded latency instead of behind a backlog.
* robot.launch without a camera: camera_node says so once and is restarted
  every respawn_delay seconds, not as fast as it dies.
* A bag recorded with ``rosbag record`` from the running graph replays through
  ``semloc replay`` with the same steps as its MCAP twin, and through
  bag.launch (``rosbag play --clock``, use_sim_time) with the same poses.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import pytest
from ros_fixtures import Collector, Launch, _describe, _node_procs, _wait  # the `ros` fixture: tests/conftest.py
from semloc.util import stop_process_group

pytestmark = [pytest.mark.ros, pytest.mark.slow]

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")

pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")


def _param(name, default=None):
    import rospy

    try:
        return rospy.get_param(name)
    except KeyError:
        return default


def _stable(names, timeout=20.0, quiet=2.5):
    """The values of ``names`` once none has changed for ``quiet`` seconds (the nodes' stats thread)."""
    end = time.monotonic() + timeout
    last, since = None, time.monotonic()
    while time.monotonic() < end:
        now = tuple(_param(n) for n in names)
        if now != last:
            last, since = now, time.monotonic()
        elif time.monotonic() - since >= quiet and None not in now:
            return dict(zip(names, now))
        time.sleep(0.2)
    raise AssertionError(f"{names} did not settle: {last}")


# ------------------------------------------------------------------ the flood
def test_flood_of_detections_is_counted_and_latency_stays_bounded(ros):
    import rospy

    from semloc.msg import Detection, DetectionArray, SemanticPose

    launch = Launch(ros["env"], ros["tmp"], "semloc", "localization.launch", "robot:=tflood", f"map:={UC3M}")
    poses = Collector("/tflood/semantic_pose", SemanticPose)
    pub = rospy.Publisher("/tflood/detections", DetectionArray, queue_size=10_000)
    node = "/tflood/localization_node"
    sent = 0

    def msg(i, cls):
        m = DetectionArray(class_names=["door", "chair", "table"])
        m.header.stamp = rospy.Time(2_000 + i // 1000, (i % 1000) * 1_000_000)  # 1 ms apart
        m.detections.append(Detection(class_name=cls, probability=0.9))
        return m

    try:
        _wait(lambda: pub.get_num_connections() > 0 and poses.sub.get_num_connections() > 0, 60, "connections")
        i = 0
        for cls in ["chair", "table", "door", "chair"]:  # a walk: views of 8 frames, 30 ms apart
            for _ in range(8):
                pub.publish(msg(i, cls))
                i += 30
                sent += 1
                time.sleep(0.01)
        _wait(lambda: poses.snapshot(), 20, "poses before the flood")
        # the flood: 5,000 messages as fast as rospy sends them
        t0 = time.monotonic()
        for _ in range(5000):
            pub.publish(msg(i, "table"))
            i += 1
            sent += 1
        flood_s = time.monotonic() - t0
        # the next good message, right behind the flood: a new view (door), 0.5 s of stamps later
        i += 500
        good = msg(i, "door")
        t_good = time.monotonic()
        pub.publish(good)
        sent += 1
        want = good.header.stamp.to_nsec()
        got = _wait(lambda: [t for t, p in poses.snapshot() if p.header.stamp.to_nsec() == want], 30,
                    "the pose of the good message after the flood")
        latency = time.monotonic() - t_good
        stats = _stable([f"{node}/stats/received", f"{node}/stats/processed",
                         f"{node}/stats/dropped/queue_overflow", f"{node}/stats/dropped/queue_full",
                         f"{node}/stats/dropped/bad_content", f"{node}/stats/bad_messages"])
        processed = stats[f"{node}/stats/processed"]
        overflow, full = stats[f"{node}/stats/dropped/queue_overflow"], stats[f"{node}/stats/dropped/queue_full"]
        print(f"flood: sent {sent} in {flood_s:.2f} s, processed {processed}, dropped {overflow} (seq gaps) "
              f"+ {full} (queue full); the next good message's pose after {1000 * latency:.0f} ms")
        assert got and launch.alive(), launch.output()[-2000:]
        assert stats[f"{node}/stats/dropped/bad_content"] == 0
        assert overflow + full == sent - processed  # every message is processed or counted
        assert stats[f"{node}/stats/bad_messages"] == overflow + full
        assert stats[f"{node}/stats/received"] == sent - overflow  # what rospy lost shows up as seq gaps
        assert processed < sent  # the flood was too fast to process: drops happened and were counted
        # bounded: at most ~queue_size (20) steps behind, not thousands; generous for a loaded machine
        assert latency < 2.0, f"{latency:.1f} s behind the flood"
    finally:
        poses.close()
        pub.unregister()
        launch.stop()


# ------------------------------------------------------------- no camera
def test_robot_launch_without_a_camera_says_so_once_and_waits_between_restarts(ros):
    launch = Launch(ros["env"], ros["tmp"], "semloc", "robot.launch", "robot:=tcam", "camera_respawn_delay:=2",
                    f"map:={UC3M}")
    try:
        _wait(lambda: "no camera" in launch.output() or not launch.alive(), 60, "camera_node's first attempt")
        t0 = time.monotonic()
        time.sleep(8.0)
        out = launch.output()
        attempts = _param("/tcam/camera/camera_node/stats/start_attempts", 0)
        died = out.count("camera_node-1] process has died")
        print(f"robot.launch without a camera: {died} restarts in {time.monotonic() - t0:.0f} s, "
              f"{attempts} attempts counted")
        assert launch.alive()
        assert out.count("no camera") == 1, out[-3000:]  # once, not once per restart
        assert "exit code 3" in out
        assert 2 <= died <= 6  # every 2 s plus the node's start-up, not 27 times in 30 s
        assert attempts >= 2
    finally:
        launch.stop()


# ---------------------------------------------------------------- rosbag
def _near_tie(rec, key="node_g"):
    """Whether the two most likely entries of a record's distribution are within float32 precision."""
    for k in (key, "node", "supernode_g", "supernode"):
        v = rec.get(k)
        if isinstance(v, list) and len(v) >= 2 and all(isinstance(x, (int, float)) for x in v):
            a, b = sorted(v)[-2:]
            return b - a < 1e-4
    return False


def _approx_equal(a, b, path=""):
    if isinstance(a, dict) and isinstance(b, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _approx_equal(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), path
        for k, (x, y) in enumerate(zip(a, b)):
            _approx_equal(x, y, f"{path}[{k}]")
    elif isinstance(a, float) or isinstance(b, float):
        assert a == pytest.approx(b, abs=1e-9), path
    else:
        assert a == b, path


@pytest.fixture(scope="module")
def recorded_bag(ros, tmp_path_factory):
    """A simulated MCAP, replayed by replay.launch while `rosbag record` records the graph."""
    import rospy

    tmp = tmp_path_factory.mktemp("bag")
    mcap = tmp / "twin.mcap"
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "202", "--duration", "20", "--fps", "15",
                    "--out", str(mcap)], check=True, capture_output=True, timeout=300)
    bag = tmp / "graph.bag"
    topics = ["/trec/camera/rgb/image_raw", "/trec/camera/depth/image_raw", "/trec/camera/rgb/camera_info",
              "/trec/odom", "/trec/ground_truth", "/trec/semantic_pose", "/trec/detections"]
    rec_log = open(tmp / "record.log", "w")
    record = subprocess.Popen(["rosbag", "record", "-O", str(bag), *topics], env=ros["env"], stdout=rec_log,
                              stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True)
    rospy.set_param("/trec/camera/camera_node/restamp", False)  # the recording's stamps, as in its twin
    launch = None
    try:
        _wait(lambda: "/record_" in " ".join(_node_names()) or record.poll() is not None, 30, "rosbag record")
        time.sleep(1.0)
        launch = Launch(ros["env"], ros["tmp"], "semloc", "replay.launch", f"recording:={mcap}", "robot:=trec",
                        "rate:=1.0")
        _wait(lambda: "end of recording" in launch.output() or not launch.alive(), 120, "the end of the replay", 0.5)
        time.sleep(1.5)
    finally:
        record.send_signal(signal.SIGINT)  # rosbag record closes the bag (writes its index) on SIGINT
        try:
            record.wait(30)
        finally:
            stop_process_group(record)
            rec_log.close()
            if launch is not None:
                launch.stop()
    assert bag.exists(), open(tmp / "record.log").read()[-2000:]
    return {"mcap": str(mcap), "bag": str(bag), "tmp": tmp}


def _node_names():
    try:
        import rosnode

        return rosnode.get_node_names()
    except Exception:
        return []


def _replay(semloc, rec, out, *extra):
    r = subprocess.run([semloc, "replay", rec, "--map", UC3M, "--out", out, "--json", *extra],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    return [json.loads(line) for line in open(out)]


def test_recorded_bag_replays_with_the_same_steps_as_its_mcap_twin(ros, recorded_bag):
    from semloc.drivers import recording_driver

    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    info = subprocess.run(["rosbag", "info", recorded_bag["bag"]], capture_output=True, text=True).stdout
    assert "/trec/camera/rgb/image_raw" in info and "/trec/semantic_pose" in info
    with recording_driver(recorded_bag["bag"], rate=0) as d:
        first = d.read().stamp_ns
    with recording_driver(recorded_bag["mcap"], rate=0) as d:
        t0 = d.read().stamp_ns
    # rosbag record connects after the camera starts: the bag begins a few frames in
    skip = (first - t0) * 1e-9
    assert 0 <= skip < 3.0
    # the twin: the MCAP recording's frames that the bag holds (rosbag record misses the first frames,
    # and on a loaded machine a publisher's queue may drop one: a live recording)
    with recording_driver(recorded_bag["bag"], rate=0) as d:
        stamps = {f.stamp_ns for f in d}
    # per topic: rosbag record subscribes to each topic on its own, so the bag may hold a frame's image
    # but not its odometry, or odometry from before its first image (start-up, or a drop); the twin keeps
    # exactly the messages the bag holds, topic by topic
    import rosbag

    held = {}
    with rosbag.Bag(recorded_bag["bag"]) as b:
        for topic, m, _ in b.read_messages():
            st = json.loads(m.data)["stamp_ns"] if topic.endswith("ground_truth") else m.header.stamp.to_nsec()
            held.setdefault(topic, set()).add(st)
    counterpart = {"/odom": "/trec/odom", "/camera/rgb/image_raw/compressed": "/trec/camera/rgb/image_raw",
                   "/camera/depth/image_raw/compressedDepth": "/trec/camera/depth/image_raw",
                   "/camera/rgb/camera_info": "/trec/camera/rgb/camera_info",
                   "/semloc/ground_truth": "/trec/ground_truth"}
    n_mcap = 0
    twin_path = recorded_bag["tmp"] / "twin_frames.mcap"
    from mcap_ros1.reader import read_ros1_messages
    from mcap_ros1.writer import Writer

    with open(recorded_bag["mcap"], "rb") as src, open(twin_path, "wb") as dst:
        w = Writer(dst)
        for m in read_ros1_messages(src):
            header = getattr(m.ros_msg, "header", None)
            st = json.loads(m.ros_msg.data)["stamp_ns"] if m.channel.topic.endswith("ground_truth") else \
                (header.stamp.to_nsec() if header is not None else None)
            n_mcap += m.channel.topic == "/camera/rgb/image_raw/compressed"
            if st is None or st in held.get(counterpart.get(m.channel.topic), ()):
                w.write_message(m.channel.topic, m.ros_msg, log_time=m.log_time_ns, publish_time=m.log_time_ns)
        w.finish()
    print(f"rosbag record: {len(stamps)} of the recording's {n_mcap} frames (from {skip:.2f} s in)")
    assert len(stamps) >= 0.8 * n_mcap
    bag = _replay(semloc, recorded_bag["bag"], str(recorded_bag["tmp"] / "bag.jsonl"))
    twin = _replay(semloc, str(twin_path), str(recorded_bag["tmp"] / "mcap.jsonl"))
    assert len(bag) >= 5
    _approx_equal(bag, twin)


def test_bag_launch_plays_the_recorded_bag_with_the_same_poses(ros, recorded_bag):
    from std_msgs.msg import String

    from semloc.msg import SemanticPose

    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    offline = {}
    for rec in _replay(semloc, recorded_bag["bag"], str(recorded_bag["tmp"] / "bag2.jsonl")):
        offline[rec["step"]] = rec
    poses = Collector("/trec/semantic_pose", SemanticPose)
    truth = Collector("/trec/ground_truth", String)  # a subscriber for every played topic
    before = set(_node_procs(ros["uri"]))
    launch = Launch(ros["env"], ros["tmp"], "semloc", "bag.launch", f"bag:={recorded_bag['bag']}", "robot:=trec",
                    "rate:=0.5", "wait_for_subscribers:=true", "delay:=1")
    try:
        _wait(lambda: "rosbag_play-1] process has finished" in launch.output() or not launch.alive(), 180,
              "the end of rosbag play", 0.5)
        n, since = -1, time.monotonic()
        while time.monotonic() - since < 3.0:  # the last frames through recognition and localization
            if len(poses.snapshot()) != n:
                n, since = len(poses.snapshot()), time.monotonic()
            time.sleep(0.2)
        dropped = {k: v for k, v in (_param("/trec/recognition_node/stats/dropped") or {}).items() if v}
        assert launch.alive(), launch.output()[-3000:]
        got = [p for _, p in poses.snapshot()]
        assert truth.snapshot(), "the bag's ground truth was played"
        # the recorded graph's own semantic_pose is in the bag but not played: every pose here is new
        assert got and all(p.step in offline for p in got), launch.output()[-3000:]
        steps = {p.step: p for p in got}
        # every step but the last: semloc replay closes the view still open at the end (flush); a live
        # graph cannot know that the stream has ended
        assert set(steps) <= set(offline) and set(offline) - set(steps) <= {max(offline)}, (sorted(steps), dropped)
        mismatch = [k for k, p in steps.items()
                    if (p.node, p.supernode) != (str(offline[k]["map_node_g"]), str(offline[k]["map_supernode_g"]))
                    and not _near_tie(offline[k])]
        print(f"bag.launch: {len(got)} poses, {len(steps)} steps, {len(mismatch)} differ from semloc replay; "
              f"recognition dropped {dropped}")
        assert not mismatch, [(k, steps[k].node, offline[k]["map_node_g"]) for k in mismatch]
        assert all(0 <= p.p_node <= 1 and math.isfinite(p.entropy) for p in got)
    finally:
        poses.close()
        truth.close()
        launch.stop()
        import rospy

        try:  # bag.launch's global use_sim_time outlives it on the master: later launches must not inherit it
            rospy.delete_param("/use_sim_time")
        except KeyError:
            pass
    left = set(_node_procs(ros["uri"])) - before
    assert not left, f"processes of bag.launch survived: {_describe(left)}"
