"""Mapping live on a real roscore: mapping.launch replays a short simulated tour (camera_node →
recognition_node → mapping_node), a room mark comes in through ~mark_room (over /semloc/room_mark, as the
teleop's marks do through zenoh_bridge), the map so far appears latched on ~map, and save_map writes a map
that loads; the node advertises exactly its documented interface."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ros_fixtures import UC3M, Collector, Launch, _describe, _node_procs, _nodes, _wait, check_interface

pytestmark = [pytest.mark.ros, pytest.mark.slow]
pytest.importorskip("semloc.msg", reason="catkin devel space not on PYTHONPATH (source scripts/semloc_env.sh)")
pytest.importorskip("semloc.mapping")


@pytest.fixture(scope="module")
def tour(tmp_path_factory):
    """A user's directory with a 20 s simulated tour of uc3m (the demo seed: a plumbing test, no figures)."""
    d = tmp_path_factory.mktemp("tour")
    semloc = os.path.join(os.path.dirname(sys.executable), "semloc")
    out = subprocess.run([semloc, "simulate", "--world", UC3M, "--seed", "7", "--duration", "20", "--fps", "10",
                          "--out", str(d / "tour.mcap")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    return d


def test_mapping_launch_builds_and_saves_the_map_of_a_replayed_tour(ros, tour):
    import rospy
    from std_msgs.msg import String

    from semloc.core import load_map
    from semloc.core.maps import load_yaml_document, parse_map
    from semloc.msg import RoomMark
    from semloc.ros import mapping_node
    from semloc.srv import MarkRoom, SaveMap

    before = set(_node_procs(ros["uri"]))
    maps = Collector("/tmap/mapping_node/map", String)
    marks = Collector("/semloc/room_mark", RoomMark)
    launch = Launch(ros["env"], ros["tmp"], "semloc", "mapping.launch", "robot:=tmap", "recording:=tour.mcap",
                    "out:=built.yaml", "publish_period:=0.5", cwd=tour)
    try:
        _wait(lambda: "/tmap/mapping_node" in _nodes(ros) or not launch.alive(), 60, "mapping_node")
        assert launch.alive(), launch.output()[-3000:]
        rospy.wait_for_service("/tmap/mapping_node/mark_room", timeout=30)
        mark = rospy.ServiceProxy("/tmap/mapping_node/mark_room", MarkRoom)
        bad = mark(room="lab", scene="kitchen")
        assert not bad.success and "laboratory" in bad.message  # names the known scenes
        ok = mark(room="lab", scene="laboratory")
        assert ok.success, ok.message
        _wait(lambda: marks.snapshot(), 10, "the mark on /semloc/room_mark")
        assert (marks.snapshot()[-1][1].room, marks.snapshot()[-1][1].scene) == ("lab", "laboratory")

        _wait(lambda: "end of recording" in launch.output() or not launch.alive(), 90, "the end of the tour", 0.5)
        assert launch.alive(), launch.output()[-3000:]
        _wait(lambda: maps.snapshot(), 10, "the map so far on ~map")
        so_far = parse_map(load_yaml_document(maps.snapshot()[-1][1].data, "~map"), source="~map")
        assert so_far.N >= 3 and so_far.positions() is not None

        rospy.wait_for_service("/tmap/save_map", timeout=10)
        res = rospy.ServiceProxy("/tmap/save_map", SaveMap)(path="")
        assert res.success, res.message
        assert res.path == str(tour / "built.yaml")  # ~map_out, relative to the caller's directory
        built = load_map(res.path)
        assert built.N >= so_far.N and set(built.objects) == set(load_map(UC3M).objects)
        rooms = {s.id: s.scene for s in built.supernodes}
        assert rooms.get("lab") == "laboratory", rooms  # the views after the mark are in the marked room
        assert f"{built.N} nodes" in res.message
        res = rospy.ServiceProxy("/tmap/save_map", SaveMap)(path="/nonexistent-dir/x.yaml")
        assert not res.success and "cannot save the map" in res.message

        check_interface(ros["master"], "/tmap/mapping_node", "/tmap", mapping_node.INTERFACE)
    finally:
        maps.close()
        marks.close()
        launch.stop()
    left = set(_node_procs(ros["uri"])) - before
    assert not left, f"processes of mapping.launch survived: {_describe(left)}"
