"""Mapping live on a real roscore: mapping.launch replays a short simulated tour (camera_node →
recognition_node → mapping_node) with room marks recorded in it (camera_node replays them on
/semloc/room_mark, as the teleop's marks come through zenoh_bridge), ~mark_room refuses an unknown scene,
the map so far appears latched on ~map, and save_map writes a map that loads, split into the marked rooms;
with bridge:=true the map so far reaches a Zenoh monitor and a teleop's room mark comes back through
zenoh_bridge to the mapping node (which serves a new map version); mapping_node advertises exactly its
documented interface (zenoh_bridge's is checked in test_ros_graph.py, without mapping.launch's remap)."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ros_fixtures import UC3M, Collector, Launch, _describe, _node_procs, _nodes, _wait, check_interface

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")
pytest.importorskip("semloc.mapping")


#: the room marks recorded in the tour: seconds from its start, room, scene
MARKS = [(0.0, "lab", "laboratory"), (10.0, "hall", "")]


@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    """A user's directory with a 20 s simulated tour of uc3m (the demo seed: a plumbing test, no figures),
    rewritten with room marks on /semloc/room_mark (as rosbag record of a teleoperated tour has them)."""
    import genpy
    from mcap_ros1.reader import read_ros1_messages
    from mcap_ros1.writer import Writer

    from semloc.drivers.marks import MARK_TOPIC
    from semloc.msg import RoomMark

    d = tmp_path_factory.mktemp("tour")
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    out = subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "7", "--duration", "20", "--fps", "10",
                          "--out", str(d / "sim.mcap")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    with open(d / "sim.mcap", "rb") as src, open(d / "tour.mcap", "wb") as dst:
        w = Writer(dst)
        pending, t0 = list(MARKS), None
        for m in read_ros1_messages(src):
            t0 = m.log_time_ns if t0 is None else t0
            if m.channel.topic == MARK_TOPIC:
                continue  # a simulator that records marks of its own: these are the test's
            while pending and t0 + int(pending[0][0] * 1e9) <= m.log_time_ns:
                t, room, scene = pending.pop(0)
                ns = t0 + int(t * 1e9)
                mark = RoomMark(room=room, scene=scene)
                mark.header.stamp = genpy.Time(ns // 10**9, ns % 10**9)
                w.write_message(MARK_TOPIC, mark, log_time=ns)
            w.write_message(m.channel.topic, m.ros_msg, log_time=m.log_time_ns)
        w.finish()
    return d


def test_mapping_launch_builds_and_saves_the_map_of_a_replayed_tour(ros, tour):
    import rospy
    from std_msgs.msg import String

    from semloc.core import load_map
    from semloc.core.maps import load_yaml_document, parse_map
    from semloc.msg import DetectionArray, RoomMark
    from semloc.ros import mapping_node
    from semloc.bridge import MonitorClient, TeleopClient, make_config
    from semloc.bridge.session import open_session
    from semloc.srv import MarkRoom, SaveMap
    from semloc.util import free_port

    from diagnostic_msgs.msg import DiagnosticArray

    before = set(_node_procs(ros["uri"]))
    diags = Collector("/diagnostics", DiagnosticArray)
    maps = Collector("/tmap/mapping_node/map", String)
    marks = Collector("/semloc/room_mark", RoomMark)
    dets = Collector("/tmap/detections", DetectionArray)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    launch = Launch(ros["env"], ros["tmp"], "semloc", "mapping.launch", "robot:=tmap", "recording:=tour.mcap",
                    "out:=built.yaml", "publish_period:=0.5", "bridge:=true", f"bridge_listen:={endpoint}", cwd=tour)
    session = mon = None
    try:
        _wait(lambda: "/tmap/mapping_node" in _nodes(ros) or not launch.alive(), 60, "mapping_node")
        assert launch.alive(), launch.output()[-3000:]
        rospy.wait_for_service("/tmap/mapping_node/mark_room", timeout=30)
        mark = rospy.ServiceProxy("/tmap/mapping_node/mark_room", MarkRoom)
        bad = mark(room="lab", scene="kitchen")
        assert not bad.success and "laboratory" in bad.message  # names the known scenes

        _wait(lambda: "end of recording" in launch.output() or not launch.alive(), 90, "the end of the tour", 0.5)
        assert launch.alive(), launch.output()[-3000:]
        # the recorded marks were replayed with the frames they precede
        assert [(m.room, m.scene) for _, m in marks.snapshot()] == [(room, scene) for _, room, scene in MARKS]
        _wait(lambda: maps.snapshot(), 10, "the map so far on ~map")
        # the last frames' detections may still be on their way (recognition lags on a busy machine): the map
        # is final once no detection came for 2 s and ~map had the time to follow
        _wait(lambda: dets.snapshot() and rospy.get_time() - dets.snapshot()[-1][0] > 2.0, 30,
              "the last detections of the tour", 0.2)
        rospy.sleep(1.0)
        so_far = parse_map(load_yaml_document(maps.snapshot()[-1][1].data, "~map"), source="~map")
        assert so_far.N >= 3 and so_far.positions() is not None

        # diagnostics say what the pose graph divides the odometry by (docs/model.md §16 "Odometry scale")
        def scale_said():
            for _, arr in diags.snapshot()[::-1]:
                for st in arr.status:
                    if "mapping" in st.name:
                        vals = {kv.key: kv.value for kv in st.values}
                        if vals.get("frames", "0") != "0":
                            return vals.get("odometry scale")
            return None

        said = _wait(scale_said, 10, "mapping_node's diagnostics")
        assert said.startswith(("not measured", "1 (estimate")) or float(said.split()[0]) > 0.5, said

        # ... and how many frames' depth images gave the walls' direction (§16 "Wall headings", on by default)
        def walls_said():
            for _, arr in diags.snapshot()[::-1]:
                for st in arr.status:
                    if "mapping" in st.name:
                        vals = {kv.key: kv.value for kv in st.values}
                        v = vals.get("wall headings", "")
                        # the frames' walls correct the odometry too (§16 "Wall odometry", on by default)
                        odo = vals.get("wall odometry", "")
                        vp = vals.get("wall headings from vanishing points", "")  # §16 "Vanishing points"
                        if not vals.get("nodes seen beside", "").isdigit():  # §16 "Seen beside", on
                            continue
                        if not vals.get("views pooled", "").isdigit():  # §16 "Flicker", on
                            continue
                        if not vals.get("views joined", "").isdigit():  # ... and its short views joining stops
                            continue
                        if not vals.get("nodes relabelled by context", "").isdigit():  # §16 "Room context", on
                            continue
                        if not (vals.get("doors not driven through", "").isdigit()  # §16 "Doors are passages"
                                and vals.get("doors relabelled", "").isdigit()):
                            continue
                        if v.endswith("frames") and int(v.split()[0]) > 0 and odo.startswith("heading error ") \
                                and int(odo.split("(")[1].split()[0]) > 0 and vp.endswith("frames") \
                                and int(vp.split()[0]) <= int(v.split()[0]):
                            return v, odo
            return None

        _wait(walls_said, 10, "wall headings and wall odometry in mapping_node's diagnostics")

        # the bridge serves the map so far; a teleop's mark goes the whole way round
        session = open_session(make_config(mode="client", connect=[endpoint]), "test laptop")
        mon = MonitorClient(session)
        ids = [str(i) for i in so_far.node_ids]

        def served():
            r = next(iter(mon.snapshot()["robots"]), None)
            return r if r and (r["layout"] or {}).get("node_ids") == ids and r["map_version"] else None

        try:
            first = _wait(served, 20, "the map so far at the monitor")
        except AssertionError:
            r = next(iter(mon.snapshot()["robots"]), {})
            raise AssertionError(f"the monitor has map version {r.get('map_version')} with "
                                 f"{(r.get('layout') or {}).get('node_ids')}, error {r.get('map_error')}; "
                                 f"~map has {ids}") from None
        assert first["zid"] is not None and not first["ignored"].get("foreign")
        assert first["layout"]["positions"] == [list(p) for p in so_far.positions().round(4).tolist()]
        teleop = TeleopClient(session, "tmap", name="mapper")
        teleop.claim()
        teleop.mark("hall", "")  # after the tour's last view: it changes no room, but the map is sent again
        _wait(lambda: len(marks.snapshot()) == len(MARKS) + 1, 10, "the teleop's mark on /semloc/room_mark")
        assert (marks.snapshot()[-1][1].room, marks.snapshot()[-1][1].scene) == ("hall", "")
        _wait(lambda: ((served() or {}).get("map_version") or 0) > first["map_version"], 10, "a new map version")
        teleop.close()

        # a malformed detections message is counted and dropped; the node goes on
        from std_msgs.msg import UInt32

        from semloc.msg import Detection

        bad_count = Collector("/tmap/mapping_node/bad_messages", UInt32)
        junk = rospy.Publisher("/tmap/detections", DetectionArray, queue_size=5)
        _wait(lambda: junk.get_num_connections() > 0, 10, "mapping_node on detections")
        m = DetectionArray(class_names=["chair", "table"])
        m.header.stamp = rospy.Time.now()
        m.detections.append(Detection(class_name="chair", probability=float("nan"), class_probs=[0.5]))
        junk.publish(m)
        _wait(lambda: any(c.data >= 1 for _, c in bad_count.snapshot()), 10, "the bad message counted")
        junk.unregister()
        bad_count.close()

        rospy.wait_for_service("/tmap/save_map", timeout=10)
        res = rospy.ServiceProxy("/tmap/save_map", SaveMap)(path="")
        assert res.success, res.message
        assert res.path == str(tour / "built.yaml")  # ~map_out, relative to the caller's directory
        built = load_map(res.path)
        assert built.N >= so_far.N and set(built.objects) == set(load_map(UC3M).objects)
        rooms = {s.id: s.scene for s in built.supernodes}
        assert rooms == {"lab": "laboratory", "hall": None}, rooms  # split by the marks, not by doors
        n_lab = sum(n.supernode == "lab" for n in built.nodes)
        assert 0 < n_lab < built.N
        assert f"{built.N} nodes" in res.message
        res = rospy.ServiceProxy("/tmap/save_map", SaveMap)(path="/nonexistent-dir/x.yaml")
        assert not res.success and "cannot save the map" in res.message

        check_interface(ros["master"], "/tmap/mapping_node", "/tmap", mapping_node.INTERFACE)
    finally:
        maps.close()
        marks.close()
        dets.close()
        if mon is not None:
            mon.close()
        if session is not None:
            session.close()
        launch.stop()
    left = set(_node_procs(ros["uri"])) - before
    assert not left, f"processes of mapping.launch survived: {_describe(left)}"
