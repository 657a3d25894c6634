"""semloc as a ROS citizen, on a real roscore (issue #14): the metric pose and AMCL's map → odom
(tf2 lookups of map → base_link during a replay), RViz markers, AMCL-compatible services and
inputs (global_localization as std_srvs/Empty, /initialpose, evidence), /diagnostics,
dynamic_reconfigure, effective parameters in rosparam, launch hygiene (relative paths against
the caller's directory, a fatal error in a required node ends the launch) and docs/ros.md's
interface tables against what the nodes advertise."""
from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import time

import numpy as np
import pytest

from ros_fixtures import (UC3M, Collector, Launch, _detections, _node_procs, _describe, _nodes, _wait, check_interface,
                          localization_launch, positioned_map)  # noqa: F401

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")


@pytest.fixture(scope="module")
def pmap(tmp_path_factory):
    return positioned_map(UC3M, tmp_path_factory.mktemp("map") / "uc3m_pos.yaml")


@pytest.fixture(scope="module")
def world(pmap):
    from semloc.core import load_map

    return load_map(pmap)


@pytest.fixture(scope="module")
def loc(ros, pmap):
    yield from localization_launch(ros, "tcit", pmap)


def _publisher(topic, cls, sub=None):
    import rospy

    pub = rospy.Publisher(topic, cls, queue_size=200)
    _wait(lambda: pub.get_num_connections() > 0 and (sub is None or sub.sub.get_num_connections() > 0), 30,
          f"connections on {topic}")
    return pub


def _views(pub, classes, start, frames=8):
    """One view per class: ``frames`` detections messages each (docs/model.md §11)."""
    i = start
    for cls in classes:
        for _ in range(frames):
            pub.publish(_detections(i, cls))
            i += 1
            time.sleep(0.01)
    return i


def test_markers_one_per_node_at_its_position(ros, loc, world):
    from visualization_msgs.msg import MarkerArray

    markers = Collector("/tcit/localization_node/markers", MarkerArray)
    try:
        _wait(lambda: markers.snapshot(), 20, "the latched marker array")
        arr = markers.snapshot()[-1][1]
        nodes = sorted((m for m in arr.markers if m.ns == "nodes"), key=lambda m: m.id)
        assert [m.id for m in nodes] == list(range(world.N))
        pos = world.positions()
        for m in nodes:
            assert (m.pose.position.x, m.pose.position.y) == pytest.approx(tuple(pos[m.id]))
            assert m.header.frame_id == "map"
        doors = {m.id for m in nodes if m.type == m.CUBE}
        assert doors == {i for i, n in enumerate(world.nodes) if n.kind == "door"}
        labels = {m.id: m.text for m in arr.markers if m.ns == "labels"}
        assert labels[0] == f"0 {world.nodes[0].object}\n{world.nodes[0].supernode}"
        assert len([m for m in arr.markers if m.ns == "rooms"]) == world.M
        (edges,) = [m for m in arr.markers if m.ns == "edges"]
        assert len(edges.points) == 2 * len(world.edges)
    finally:
        markers.close()


def test_global_localization_empty_initialpose_and_evidence(ros, loc, world):
    import rospy
    from geometry_msgs.msg import PoseWithCovarianceStamped
    from std_msgs.msg import String
    from std_srvs.srv import Empty

    from semloc.msg import DetectionArray, Distribution, Evidence, SemanticPose
    from semloc.srv import SetInitialNode

    node = Collector("/tcit/node_distribution", Distribution)
    sup = Collector("/tcit/supernode_distribution", Distribution)
    sup_g = Collector("/tcit/supernode_distribution_semantic", Distribution)
    current = Collector("/tcit/current_node", String)
    poses = Collector("/tcit/semantic_pose", SemanticPose)
    det = _publisher("/tcit/detections", DetectionArray, node)
    init = _publisher("/tcit/initialpose", PoseWithCovarianceStamped)
    ev = _publisher("/tcit/evidence", Evidence)
    try:
        rospy.wait_for_service("/tcit/global_localization", timeout=20)
        assert rospy.ServiceProxy("/tcit/set_initial_node", SetInitialNode)(node="9").success
        i = _views(det, ["bicycle", "shelf", "bicycle"], 30_000)
        _wait(lambda: node.snapshot() and max(node.snapshot()[-1][1].probabilities) > 0.1, 20, "a concentrated P(s)")

        # std_srvs/Empty, as AMCL's: the belief is uniform again at once
        time.sleep(1.0)  # the last views through the filter
        n_before = len(node.snapshot())
        assert not np.allclose(node.snapshot()[-1][1].probabilities, 1.0 / world.N)
        rospy.ServiceProxy("/tcit/global_localization", Empty)()
        _wait(lambda: len(node.snapshot()) > n_before, 10, "the distribution after global_localization")
        d = node.snapshot()[n_before][1]
        assert d.probabilities == pytest.approx([1.0 / world.N] * world.N)

        # /initialpose next to node 15: it becomes the MAP node
        k = world.find_node(15)
        msg = PoseWithCovarianceStamped()
        msg.header.frame_id = "map"
        msg.header.stamp = rospy.Time.now()
        msg.pose.pose.position.x, msg.pose.pose.position.y = world.positions()[k] + [0.2, -0.1]
        msg.pose.pose.orientation.w = 1.0
        msg.pose.covariance = [0.0] * 36
        msg.pose.covariance[0] = msg.pose.covariance[7] = 0.25
        init.publish(msg)
        _wait(lambda: current.snapshot() and current.snapshot()[-1][1].data == "15", 10, "current_node 15")
        p = [pp for _, pp in poses.snapshot() if pp.step == -1][-1]
        assert p.node == "15"

        # evidence over the rooms, fused at the next step: P(S^G) = P(S)·v / Σ (docs/model.md §13)
        rospy.ServiceProxy("/tcit/global_localization", Empty)()
        v = {"laboratory": 1.0, "garage": 4.0, "classroom": 0.5}
        ev.publish(Evidence(level="supernode", ids=["garage", "classroom"], likelihoods=[4.0, 0.5],
                            default_likelihood=1.0))
        time.sleep(0.3)
        t0 = len(sup_g.snapshot())
        _views(det, ["chair", "table", "monitor"], i)

        def fused():
            plain = {m.header.stamp.to_nsec(): m for _, m in sup.snapshot()}
            for _, g in sup_g.snapshot()[t0:]:
                s = plain.get(g.header.stamp.to_nsec())
                if s is not None and not np.allclose(s.probabilities, g.probabilities):
                    return s, g
            return None

        s, g = _wait(fused, 20, "a step with the evidence fused in")
        w = np.array([v[r] for r in s.ids])
        P = np.array(s.probabilities)
        np.testing.assert_allclose(g.probabilities, P * w / (P * w).sum(), rtol=1e-9)
        assert loc.alive()
    finally:
        for c in (node, sup, sup_g, current, poses):
            c.close()
        for pub in (det, init, ev):
            pub.unregister()


def test_dynamic_reconfigure_alpha_takes_effect_on_the_next_step(ros, loc, world):
    import dynamic_reconfigure.client
    import rospy
    from std_srvs.srv import Empty

    from semloc.msg import DetectionArray, Distribution

    # effective parameters are in rosparam (the map's and the table's defaults included)
    assert rospy.get_param("/tcit/localization_node/p_stay") == world.params.p_stay
    assert rospy.get_param("/tcit/localization_node/pipeline/step_policy") == "view"
    assert rospy.get_param("/tcit/localization_node/global_frame_id") == "map"
    assert rospy.get_param("/tcit/localization_node/map") == world.path
    node = Collector("/tcit/node_distribution", Distribution)
    det = _publisher("/tcit/detections", DetectionArray, node)
    try:
        rospy.ServiceProxy("/tcit/global_localization", Empty)()
        i = _views(det, ["bicycle", "shelf", "cabinet", "bicycle"], 40_000)
        _wait(lambda: node.snapshot() and min(node.snapshot()[-1][1].probabilities) < 0.01, 20, "a peaked P(s)")
        client = dynamic_reconfigure.client.Client("/tcit/localization_node", timeout=10)
        cfg = client.update_configuration({"alpha": 0.5})
        assert cfg["alpha"] == 0.5 and rospy.get_param("/tcit/localization_node/alpha") == 0.5
        n = len(node.snapshot())
        _views(det, ["shelf", "bicycle"], i)
        _wait(lambda: len(node.snapshot()) > n + 8, 20, "steps after the change")
        # the next step mixes in α/N: every node keeps at least 0.5/N (docs/model.md §5)
        new = [m for _, m in node.snapshot()[n:] if min(m.probabilities) >= 0.5 / world.N - 1e-12]
        assert new, "no distribution after the change has the α floor"
        client.update_configuration({"alpha": 0.0})
        pipe = dynamic_reconfigure.client.Client("/tcit/localization_node/pipeline", timeout=10)
        assert pipe.get_configuration(timeout=5)["step_policy"] == "view"
    finally:
        node.close()
        det.unregister()


# ------------------------------------------------------------ replay.launch
@pytest.fixture(scope="module")
def rec_dir(tmp_path_factory, pmap):
    """A directory with a short recording and the positioned map, as a user would have them."""
    d = tmp_path_factory.mktemp("user")
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    out = subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "7", "--duration", "24", "--fps", "10",
                          "--out", str(d / "rec.mcap")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    shutil.copy(pmap, d / "map.yaml")
    return d


def test_replay_tf_diagnostics_and_interface(ros, rec_dir, world):
    """replay.launch with relative paths from the user's directory: map → base_link resolves
    through tf2, /diagnostics carries every node's statuses, and each node advertises exactly
    its documented interface."""
    import rospy
    import tf2_ros
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseWithCovarianceStamped

    from semloc.ros import camera_node, localization_node, recognition_node

    diags = Collector("/diagnostics", DiagnosticArray)
    metric = Collector("/mobe/metric_pose", PoseWithCovarianceStamped)
    buf = tf2_ros.Buffer(cache_time=rospy.Duration(60))
    listener = tf2_ros.TransformListener(buf)  # noqa: F841
    before = set(_node_procs(ros["uri"]))
    launch = Launch(ros["env"], ros["tmp"], "semloc", "replay.launch", "recording:=rec.mcap", "map:=map.yaml",
                    "rate:=1.0", cwd=rec_dir)
    lookups = []
    try:
        def looked_up():
            try:
                tr = buf.lookup_transform("map", "base_link", rospy.Time(0), rospy.Duration(0.1))
            except (tf2_ros.LookupException, tf2_ros.ConnectivityException, tf2_ros.ExtrapolationException):
                return None
            lookups.append(tr)
            return len(lookups) >= 5 and metric.snapshot()

        _wait(lambda: looked_up() or not launch.alive(), 90, "map → base_link through tf2", 0.2)
        assert launch.alive(), launch.output()[-3000:]
        tr = lookups[-1]
        # map → base_link = map → odom · odom → base_link carries the last metric pose's position
        # (the recording's odometry only turns)
        positions = [(m.pose.pose.position.x, m.pose.pose.position.y) for _, m in metric.snapshot()]
        xy = (tr.transform.translation.x, tr.transform.translation.y)
        assert min(math.dist(xy, p) for p in positions) < 1e-6
        pos = world.positions()
        assert pos[:, 0].min() - 1 <= xy[0] <= pos[:, 0].max() + 1 and pos[:, 1].min() - 1 <= xy[1] <= pos[:, 1].max() + 1

        master = ros["master"]
        check_interface(master, "/mobe/localization_node", "/mobe", localization_node.INTERFACE)
        check_interface(master, "/mobe/recognition_node", "/mobe", recognition_node.INTERFACE,
                        unmet={"~detector topic"})  # the default detector: svm
        check_interface(master, "/mobe/camera/camera_node", "/mobe", camera_node.INTERFACE)

        wanted = {"mobe/camera/camera_node: camera", "mobe/recognition_node: recognition",
                  "mobe/localization_node: filter", "mobe/localization_node: scene recognition",
                  "mobe/localization_node: tf"}

        def statuses():
            return {s.name: s for _, a in diags.snapshot() for s in a.status}

        def ready():
            st = statuses()
            return wanted <= set(st) and any(kv.key == "latency median (ms)"
                                             for kv in st["mobe/localization_node: filter"].values)

        _wait(ready, 20, f"diagnostics {wanted} with poses")
        st = statuses()
        assert {kv.key for kv in st["mobe/camera/camera_node: camera"].values} >= {"camera rate (Hz)", "bad frames"}
        filt = {kv.key: kv.value for kv in st["mobe/localization_node: filter"].values}
        assert {"pose rate (Hz)", "latency median (ms)", "lost steps", "bad messages"} <= set(filt)
        assert st["mobe/localization_node: tf"].message == "map → odom: ok"
        scene = {kv.key for kv in st["mobe/localization_node: scene recognition"].values}
        assert "P0 accuracy against ground truth" in scene  # the recording has ground truth
        assert {kv.key for kv in st["mobe/recognition_node: recognition"].values} >= {
            "recognition rate (Hz)", "dropped frames (recognition behind the camera)"}
    finally:
        diags.close()
        metric.close()
        launch.stop()
    left = set(_node_procs(ros["uri"])) - before
    assert not left, f"processes of replay.launch survived: {_describe(left)}"


def test_a_fatal_error_in_a_required_node_ends_the_launch(ros, rec_dir):
    before = set(_node_procs(ros["uri"]))
    launch = Launch(ros["env"], ros["tmp"], "semloc", "replay.launch", "recording:=missing.mcap", "robot:=tfatal",
                    cwd=rec_dir)
    try:
        _wait(lambda: not launch.alive(), 90, "roslaunch to end after camera_node's fatal error", 0.5)
        out = launch.output()
        fatal = [ln for ln in out.splitlines() if "camera_node: cannot start" in ln]
        assert len(fatal) == 1, out[-3000:]
        assert str(rec_dir / "missing.mcap") in fatal[0]  # resolved against the caller's directory
        assert "REQUIRED process [tfatal/camera/camera_node" in out
    finally:
        launch.stop()
    left = set(_node_procs(ros["uri"])) - before
    assert not left, f"processes of replay.launch survived: {_describe(left)}"
