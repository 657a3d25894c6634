"""The simulator is geometric (issue #12): poses in the layout, depth that back-projects to the objects' map
positions (docs/model.md §17), odometry that drifts within its model's bound, doors, room marks."""
import bisect
import math
import os

import numpy as np
import pytest
from conftest import load_script
from mcap_ros1.reader import read_ros1_messages

from semloc.core import load_map
from semloc.core.geometry import CameraMount, camera_to_world
from semloc.sim import layout as L
from semloc.sim.record import simulate

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M = os.path.join(ROOT, "worlds", "uc3m.yaml")
START = 7  # the laboratory's door to the garage: with seed 213 the tour goes to the garage and back
SCALE_MAX = 0.06  # 3 sigma of the odometry's scale error (semloc.sim.motion.Odometry, scale_sigma 0.02)


@pytest.fixture(scope="module")
def bp():
    return load_script("backprojection")


@pytest.fixture(scope="module")
def tour(tmp_path_factory, bp):
    world = load_map(UC3M)
    out = tmp_path_factory.mktemp("geo") / "tour.mcap"
    simulate(world, out, duration=60, seed=213, fps=10, start=world.node_index[START], marks="scenes")
    frames = bp.read_recording(str(out))
    marks = [(m.log_time_ns, m.ros_msg) for m in read_ros1_messages(str(out), topics=["/semloc/room_mark"])]
    cmds = [(m.log_time_ns, m.ros_msg) for m in read_ros1_messages(str(out), topics=["/cmd_vel"])]
    return world, L.Layout.from_world(world), frames, marks, cmds


def test_backprojection_with_the_true_pose_lands_on_the_object(tour, bp):
    world, lay, frames, _, _ = tour
    res = bp.evaluate(frames)  # objects at least half in view, not cut by the image border
    assert len(res["true"]) > 50
    # the objects' positions are their map nodes' positions
    for f in frames:
        for ob in f["truth"]["objects"]:
            assert ob["position"][:2] == pytest.approx(list(lay.positions[world.node_index[ob["node"]]]), abs=1e-3)
    assert np.median(res["true"]) < 0.05
    assert np.percentile(res["true"], 90) < 0.15


def test_backprojection_with_the_odometry_pose_stays_within_the_drift_bound(tour, bp):
    """Odometry integrates each step's true motion scaled by (1 + eps), |eps| <= SCALE_MAX, along a heading off
    by the drift e(t): its position error after s metres is at most s * (SCALE_MAX + 1.06 max|e|), and a point
    seen at range r is further off by r |e(t)|. The heading error e is read from the recording (/odom yaw vs the
    true yaw); 0.02 rad covers the white noise on the reported yaw, 0.15 m the depth estimate."""
    _, _, frames, _, _ = tour
    mount = CameraMount()
    s, e_max, checked, worse = 0.0, 0.0, 0, 0
    for f, tr, pose, odom, s in bp.poses(frames):
        e = abs(math.remainder(odom[2] - pose[2], 2 * math.pi)) + 0.02
        e_max = max(e_max, e)
        for ob in tr["objects"]:
            if ob["visible"] < 0.5 or bp.cut(ob["bbox"], f["depth"].shape):
                continue
            p = bp.box_point(f["depth"], ob["bbox"], f["intr"])
            if p is None:
                continue
            truth = np.asarray(ob["position"][:2])
            r = float(np.hypot(p[0], p[2]))
            err_odom = float(np.linalg.norm(camera_to_world(p, odom, mount)[:2] - truth))
            err_true = float(np.linalg.norm(camera_to_world(p, pose, mount)[:2] - truth))
            if err_true > 0.15:
                continue  # a poor depth estimate (cut box, occlusion): the true-pose test covers those
            assert err_odom <= 0.15 + s * (SCALE_MAX + 1.06 * e_max) + r * e, (s, err_odom)
            checked += 1
            worse += err_odom > err_true
    assert checked > 50 and worse > checked / 2  # the odometry does drift
    assert s > 15  # the tour drove some way


def test_poses_stay_in_rooms_or_doorways(tour):
    world, lay, frames, _, _ = tour
    for f in frames:
        p = np.asarray(f["truth"]["pose"][:2])
        if lay.room_at(p, margin=0.1) is not None:
            continue
        # otherwise inside a doorway: between the faces, within the opening
        ok = False
        for d in lay.doors:
            n = np.asarray(d.normal)
            t = np.array([-n[1], n[0]])
            rel = p - np.asarray(d.center)
            if abs(rel @ t) <= d.width / 2 - 0.1 and -1.2 <= rel @ n <= d.recess + 0.1:
                ok = True
        assert ok, f["truth"]["pose"]


def test_rooms_change_through_doors_and_are_marked(tour):
    world, lay, frames, marks, _ = tour
    rooms = [f["truth"]["supernode"] for f in frames]
    changes = [k for k in range(1, len(rooms)) if rooms[k] != rooms[k - 1]]
    assert changes, "the tour never left its first room"
    for k in changes:
        # the robot was driving through the doorway of a door joining the two rooms
        door = frames[k]["truth"]["door"] or frames[k - 1]["truth"]["door"]
        assert door is not None, k
        d = lay.doors[lay.door_of_node[world.node_index[door]]]
        assert {lay.rooms[d.room].id, lay.rooms[d.other].id} == {rooms[k - 1], rooms[k]}
        p = np.asarray(frames[k]["truth"]["pose"][:2])
        n = np.asarray(d.normal)
        assert abs((p - np.asarray(d.center)) @ np.array([-n[1], n[0]])) < d.width / 2
    # a mark on the first frame and at every change, with the room and (--marks scenes) its scene
    stamps = [f["truth"]["stamp_ns"] for f in frames]
    assert [t for t, _ in marks] == [stamps[0]] + [stamps[k] for k in changes]
    for (t, m), k in zip(marks, [0] + changes):
        assert m.room == str(rooms[k]) and m.scene == frames[k]["truth"]["scene"] != ""
        assert m.header.stamp.to_nsec() == t


def test_cmd_vel_drives_the_true_motion(tour):
    """Between frames the true pose moves as the teleop command in force says: forward along its heading at
    linear.x, turning at angular.z (except across a change of command, and while carried)."""
    _, _, frames, _, cmds = tour
    t_cmd = [t for t, _ in cmds]
    ok = n = 0
    for a, b in zip(frames, frames[1:]):
        ta, tb = a["truth"]["stamp_ns"], b["truth"]["stamp_ns"]
        k = bisect.bisect_right(t_cmd, ta) - 1
        if k < 0 or (k + 1 < len(t_cmd) and t_cmd[k + 1] <= tb and cmds[k + 1][1] != cmds[k][1]):
            continue  # the command changes in between
        dt = (tb - ta) * 1e-9
        pa, pb = np.asarray(a["truth"]["pose"]), np.asarray(b["truth"]["pose"])
        c = cmds[k][1]
        fwd = (pb[:2] - pa[:2]) @ np.array([math.cos(pa[2]), math.sin(pa[2])])
        lat = (pb[:2] - pa[:2]) @ np.array([-math.sin(pa[2]), math.cos(pa[2])])
        dyaw = math.remainder(pb[2] - pa[2], 2 * math.pi)
        n += 1
        ok += abs(fwd - c.linear.x * dt) < 0.01 and abs(lat) < 0.01 and abs(dyaw - c.angular.z * dt) < 0.01
    assert n > 300 and ok > 0.95 * n


def test_marks_none_and_rooms(tmp_path):
    world = load_map(UC3M)
    for marks, want in (("none", 0), ("rooms", 1)):
        out = tmp_path / f"{marks}.mcap"
        simulate(world, out, duration=1, seed=3, fps=5, width=80, height=60, marks=marks)
        got = [m.ros_msg for m in read_ros1_messages(str(out), topics=["/semloc/room_mark"])]
        assert len(got) == want
        assert all(m.scene == "" and m.room in {str(s) for s in world.supernode_ids} for m in got)
    with pytest.raises(ValueError, match="marks"):
        simulate(world, tmp_path / "x.mcap", duration=1, marks="all")
