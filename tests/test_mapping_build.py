"""MapBuilder on synthetic views (association, drift, edges, rooms, several tours) and map compare."""
import math

import numpy as np
import pytest

from semloc.core import load_map
from semloc.core.maps import save_map
from semloc.core.model import wrap_angle
from semloc.mapping import MapBuilder, MappingConfig, MappingError, View
from semloc.mapping.compare import compare_maps
from semloc.mapping.register import register_points

UC3M = "worlds/uc3m.yaml"


def _walk(world, rng, steps=200, start=0):
    """A random walk over the edges that covers every edge (an edge not yet driven is preferred)."""
    nb = {i: [] for i in range(world.N)}
    for e in world.edges:
        a, b = world.node_index[e.a], world.node_index[e.b]
        nb[a].append(b)
        nb[b].append(a)
    driven = set()
    i, out = start, [start]
    for _ in range(steps):
        fresh = [j for j in nb[i] if frozenset((i, j)) not in driven]
        j = int(rng.choice(fresh if fresh else nb[i]))
        driven.add(frozenset((i, j)))
        out.append(j)
        i = j
        if len(driven) == len(world.edges):
            break
    return out


def synthetic_views(world, rng, walk, noise=0.1, drift_per_m=0.0, yaw=0.3, shift=(2.0, -1.0), tour=0,
                    heading_noise=0.05):
    """Views of the walk's nodes in an odometry frame rotated by ``yaw`` and shifted, with position noise and
    a drift that grows with the distance driven."""
    P = world.positions()
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s], [s, c]])
    travelled, t, views = 0.0, 0.0, []
    drift = np.zeros(2)
    prev = None
    dvec = np.array([1.0, 0.5]) / np.hypot(1.0, 0.5)
    for i in walk:
        if prev is not None:
            step = float(np.hypot(*(P[i] - P[prev])))
            travelled += step
            drift = drift + drift_per_m * step * dvec
        n = world.nodes[i]
        pos = R @ P[i] + np.array(shift) + drift + rng.normal(0, noise, 2)
        h = float(wrap_angle(n.heading + yaw + rng.normal(0, heading_noise)))
        views.append(View(n.object, t, t + 2.0, (float(pos[0]), float(pos[1])), h, 20, travelled, tour))
        t += 3.0
        prev = i
    return views


def build(world, views, cfg=None):
    b = MapBuilder(world.objects, world.scenes, cfg)
    for v in views:
        b.add_view(v)
    return b


def test_synthetic_tour_gives_the_true_graph():
    world = load_map(UC3M)
    rng = np.random.default_rng(200)
    views = synthetic_views(world, rng, _walk(world, rng))
    built = build(world, views).world()
    r = compare_maps(built, world)
    assert r["node_precision"] == 1.0 and r["node_recall"] == 1.0, r
    assert r["edge_recall"] == 1.0 and r["edge_spurious"] == 0.0, r
    assert r["all_rooms_right"], r["rooms"]
    assert r["bearing_error_mean"] < 0.15
    # rooms split at doors: three rooms, two doors each joining two rooms
    assert built.M == 3 and sum(n.kind == "door" for n in built.nodes) == 2
    assert len(built.supernode_edges()) == 2


_TWO_DOORS = """\
semloc_map: 2
objects: [door, chair, table, shelf, sofa, bed]
scenes: [office, corridor, bedroom]
supernodes: [{id: A}, {id: C}, {id: B}]
nodes:
- {id: 0, supernode: A, object: chair, kind: object, heading: 0.0, position: [0.0, 0.0]}
- {id: 1, supernode: A, object: table, kind: object, heading: 0.0, position: [2.0, 0.0]}
- {id: 2, supernode: A, object: door, kind: door, heading: 0.0, position: [4.0, 0.0]}
- {id: 3, supernode: C, object: shelf, kind: object, heading: 0.0, position: [5.0, 2.0]}
- {id: 4, supernode: B, object: door, kind: door, heading: 0.0, position: [6.0, 0.0]}
- {id: 5, supernode: B, object: sofa, kind: object, heading: 0.0, position: [8.0, 0.0]}
- {id: 6, supernode: B, object: bed, kind: object, heading: 0.0, position: [10.0, 0.0]}
edges:
- {from: 0, to: 1}
- {from: 1, to: 2}
- {from: 2, to: 3}
- {from: 3, to: 4}
- {from: 4, to: 5}
- {from: 5, to: 6}
"""


def test_a_door_faced_straight_after_another_door_takes_the_room_it_leads_into(tmp_path):
    """Out of room A through its door, straight to room B's door across the corridor (the corridor's shelf
    visited only later): the last object before B's door is A's table, a room that door does not join. With
    ``door_neighbour`` (the default) it takes the room of the visit after it, B's sofa (floor 0 dev 200, 205:
    every room right with it). The true map has no door-to-door edge: B's door joins B and the corridor."""
    p = tmp_path / "two_doors.yaml"
    p.write_text(_TWO_DOORS)
    world = load_map(str(p))
    walk = [0, 1, 2, 4, 5, 6, 5, 4, 3, 2, 1, 0]
    views = synthetic_views(world, np.random.default_rng(3), walk, noise=0.02)
    built = build(world, views).world()
    r = compare_maps(built, world)
    assert r["node_precision"] == 1.0 and r["node_recall"] == 1.0, r
    assert r["all_rooms_right"], r["rooms"]
    old = build(world, views, MappingConfig(door_neighbour=False)).world()
    assert not compare_maps(old, world)["all_rooms_right"]


def test_spurious_and_weak_views_are_dropped_and_revisits_merged():
    world = load_map(UC3M)
    rng = np.random.default_rng(201)
    views = synthetic_views(world, rng, _walk(world, rng))
    # a few 2-frame false views between real ones (detector noise): no node, no edge through them
    noisy = []
    for k, v in enumerate(views):
        noisy.append(v)
        if k % 7 == 3:
            a = rng.uniform(-math.pi, math.pi)  # somewhere 1.5 m off, never twice at one place
            noisy.append(View("bicycle", v.t_end, v.t_end + 0.2, (v.position[0] + 1.5 * math.cos(a),
                                                                   v.position[1] + 1.5 * math.sin(a)),
                              v.heading, 2, v.travelled, 0))
    b = build(world, noisy)
    r = compare_maps(b.world(), world)
    assert r["node_precision"] == 1.0 and r["node_recall"] == 1.0
    assert r["edge_spurious"] == 0.0
    assert b.summary()["instances_dropped"] > 0
    assert len(views) > world.N  # the walk revisits nodes: they were merged


def test_drift_gate_keeps_revisits_together():
    world = load_map(UC3M)
    rng = np.random.default_rng(202)
    walk = _walk(world, rng)
    views = synthetic_views(world, rng, walk, drift_per_m=0.02)
    stiff = compare_maps(build(world, views, MappingConfig(drift_gate=0.0, correct_drift=False, gate=0.5)).world(),
                         world)
    ok = compare_maps(build(world, views).world(), world)
    assert ok["node_precision"] >= 0.95 and ok["node_recall"] >= 0.95, ok
    assert ok["node_precision"] > stiff["node_precision"]  # without the gate, revisits become duplicates


def test_two_tours_are_registered_then_merged():
    world = load_map(UC3M)
    rng = np.random.default_rng(203)
    a = build(world, synthetic_views(world, rng, _walk(world, rng, steps=12, start=0)))
    b = build(world, synthetic_views(world, rng, _walk(world, rng, start=14), yaw=-1.2, shift=(-4.0, 7.0)))
    reg = a.merge(b)
    assert reg["inliers"] >= 5
    r = compare_maps(a.world(), world)
    assert r["node_precision"] == 1.0 and r["node_recall"] == 1.0, r
    assert r["edge_recall"] == 1.0


def test_no_views_is_a_clear_error():
    world = load_map(UC3M)
    b = MapBuilder(world.objects, world.scenes)
    with pytest.raises(MappingError, match="no frames"):
        b.world()
    assert b.summary()["nodes"] == 0


def test_saved_map_loads_back(tmp_path):
    world = load_map(UC3M)
    rng = np.random.default_rng(204)
    built = build(world, synthetic_views(world, rng, _walk(world, rng))).world()
    save_map(built, tmp_path / "m.yaml")
    again = load_map(tmp_path / "m.yaml")
    assert again.N == built.N and again.frame == "odom" and again.has_positions
    assert compare_maps(again, world)["node_recall"] == 1.0


def test_register_points_recovers_a_rigid_motion():
    rng = np.random.default_rng(205)
    pts = [("abc"[k % 3], tuple(rng.uniform(-5, 5, 2))) for k in range(12)]
    c, s = math.cos(2.0), math.sin(2.0)
    R = np.array([[c, -s], [s, c]])
    moved = [(cl, tuple(R @ np.array(p) + [3, -2])) for cl, p in pts]
    reg = register_points(pts, moved, 0.2)
    assert reg["inliers"] == 12 and np.allclose(reg["R"], R, atol=1e-6)


def test_floor_world_and_the_evaluation_summary(tmp_path):
    from semloc.mapping.evaluate import floor_world, format_summary, summarize

    floor = floor_world(load_map("worlds/building.yaml"), "floor0")
    assert floor.M == 16 and all(s.parent is None for s in floor.supernodes)
    save_map(floor, tmp_path / "f.yaml")  # a valid map: every door joins two rooms of the floor
    assert load_map(tmp_path / "f.yaml").N == floor.N
    rows = [{"world": "w", "seed": s, "node_precision": p, "node_recall": 1.0, "rooms_right": 1.0,
             "all_rooms_right": True, "edge_recall": 0.9, "edge_spurious": 0.1, "position_error_mean": 0.2,
             "loc_truth": {"node_accuracy": 0.9, "supernode_accuracy": 1.0},
             "loc_built": {"node_accuracy": 0.8, "supernode_accuracy": 1.0}} for s, p in ((300, 1.0), (301, 0.5))]
    f = summarize(rows)["w"]
    assert f["node_precision"] == {"mean": 0.75, "min": 0.5, "max": 1.0}
    assert f["node_accuracy"]["diff_mean_pp"] == pytest.approx(-10.0) and f["all_rooms_right"] == 2
    assert "| w | 300–301 (2) |" in format_summary(summarize(rows))
    from semloc.mapping.evaluate import format_seeds

    table = format_seeds(rows).splitlines()
    assert len(table) == 4 and table[3] == ("| w | 301 | —/— | 0.50 | 1.00 | yes | 0.90 | 0.10 | 90.0 → 80.0 | "
                                               "100.0 → 100.0 | — / — / — | — / — |")


def test_docs_mapping_python_example_runs(capsys):
    """docs/mapping.md's Python example runs and prints what it says."""
    import re

    text = open("docs/mapping.md", encoding="utf-8").read()
    (code,) = re.findall(r"```python\n(.*?)```", text.split("## Show")[0], flags=re.S)
    exec(compile(code, "docs/mapping.md", "exec"), {})
    out = capsys.readouterr().out.splitlines()
    said = [ln[2:] for ln in code.splitlines() if ln.startswith("# ")]
    assert out == said


def test_compare_per_room_takes_out_drift_between_rooms():
    from dataclasses import replace

    world = load_map(UC3M)
    shifted = replace(world, nodes=[replace(n, position=(n.position[0] + 1.8, n.position[1] - 0.8))
                                    if n.supernode == "garage" else n for n in world.nodes])
    g = compare_maps(shifted, world)
    r = compare_maps(shifted, world, per_room=True)
    assert g["node_recall"] < 0.8  # the garage's 5 objects are off by ~2 m under one rigid alignment
    assert r["node_recall"] == 1.0 and r["edge_recall"] == 1.0 and r["all_rooms_right"]


def test_a_mark_that_arrives_late_labels_the_views_it_covers():
    """A live node may receive a room mark after views it covers have closed (the marks' topic lags the
    detections'): those views take the mark in force at their middle, as if it had come first."""
    from semloc.drivers.marks import RoomMark

    world = load_map(UC3M)
    rng = np.random.default_rng(201)
    walk = _walk(world, rng)
    views = synthetic_views(world, rng, walk)
    marks, last = [], None  # a mark on entering each room (at the first non-door view in it)
    for k, (i, v) in enumerate(zip(walk, views)):
        node = world.nodes[i]
        if node.kind != "door" and node.supernode != last:
            marks.append((k, RoomMark(v.t_start - 0.1, None, f"marked-{node.supernode}", None, "test")))
            last = node.supernode
    early, late = build(world, []), build(world, [])
    for _, m in marks:
        early.add_mark(m)
    pending = list(marks)
    for k, v in enumerate(views):
        early.add_view(v)
        late.add_view(v)
        while pending and pending[0][0] <= k - 2:  # each mark arrives two views late
            late.add_mark(pending.pop(0)[1])
    for _, m in pending:
        late.add_mark(m)
    a, b = early.world(), late.world()
    assert len(marks) >= 3
    assert {s.id for s in b.supernodes} == {s.id for s in a.supernodes}
    assert all(str(s.id).startswith("marked-") for s in a.supernodes)
    assert [(n.id, n.supernode) for n in a.nodes] == [(n.id, n.supernode) for n in b.nodes]


def rotating_views(world, rng, walk, rw=0.01, bias=0.0, noise=0.05, dt=10.0, wall_noise=None):
    """Views of the walk's nodes with their odometry poses, the odometry's heading drifting: a random walk of
    ``rw`` rad/√s (the simulator's drift model) plus ``bias`` rad/s: every later room is turned and shifted,
    not only shifted. The robot stops 1 m short of
    each object, facing it from the previous one; depth measures the object in the robot frame. ``wall_noise``
    (rad): each view also carries the walls' direction in the odometry frame (the building's axis, 0.2 rad,
    plus the heading error; mod π/2) with that noise."""
    P = world.positions()
    travelled, t, views = 0.0, 0.0, []
    err = 0.0
    odom = np.zeros(2)
    prev_true = None
    prev = None
    for i in walk:
        d = P[i] - (P[prev] if prev is not None else P[i] - np.array([1.0, 0.0]))
        yaw = math.atan2(d[1], d[0])
        true = P[i] - d / np.hypot(*d)
        if prev_true is not None:
            err += bias * dt + rw * math.sqrt(dt) * rng.normal()
            c, s = math.cos(err), math.sin(err)
            step = true - prev_true
            odom = odom + np.array([[c, -s], [s, c]]) @ step
            travelled += float(np.hypot(*step))
            t += dt
        c, s = math.cos(err), math.sin(err)
        obs = odom + np.array([[c, -s], [s, c]]) @ (P[i] - true) + rng.normal(0, noise, 2)
        h = float(wrap_angle(yaw + err))
        wall = None
        if wall_noise is not None:
            q = math.pi / 2
            wall = float((0.2 + err + rng.normal(0, wall_noise) + q / 2) % q - q / 2)
        views.append(View(world.nodes[i].object, t, t + 2.0, (float(obs[0]), float(obs[1])), h, 20, travelled, 0,
                          pose=(float(odom[0]), float(odom[1]), h), wall=wall))
        prev, prev_true = i, true
    return views


def test_pose_graph_corrects_rotational_drift():
    """§16 "Drift: pose graph": a heading drift (random walk, the simulator's model) turns later rooms; shifting
    later positions (the translation rule) cannot undo a rotation, the pose graph with landmarks does on more
    tours. Eight synthetic tours (seeds 204-211, all of them, none picked)."""
    world = load_map(UC3M)
    ok_old = ok_new = 0
    rec_old = rec_new = 0.0
    for seed in range(204, 212):
        rng = np.random.default_rng(seed)
        views = rotating_views(world, rng, _walk(world, rng))
        old = compare_maps(build(world, views, MappingConfig(pose_graph=False)).world(), world)
        new = compare_maps(build(world, views).world(), world)
        ok_old += old["node_precision"] >= 0.95 and old["node_recall"] >= 0.95
        ok_new += new["node_precision"] >= 0.95 and new["node_recall"] >= 0.95
        rec_old += old["node_recall"] / 8
        rec_new += new["node_recall"] / 8
    assert ok_new >= 5 and ok_new > ok_old, (ok_old, ok_new)
    assert rec_new > rec_old + 0.05, (rec_old, rec_new)


def test_pose_graph_needs_poses_and_keeps_the_incremental_state():
    """Views without odometry poses are not corrected (same map as without the pose graph); world() does not
    change what the builder has associated so far (the live mapping node calls it while the robot drives)."""
    world = load_map(UC3M)
    rng = np.random.default_rng(205)
    views = synthetic_views(world, rng, _walk(world, rng))
    a = build(world, views).world()
    b = build(world, views, MappingConfig(pose_graph=False)).world()
    assert [n.position for n in a.nodes] == [n.position for n in b.nodes]
    rv = rotating_views(world, rng, _walk(world, rng))
    half = build(world, rv[: len(rv) // 2])
    plain = build(world, rv[: len(rv) // 2], MappingConfig(pose_graph=False))
    half.world()
    plain.world()
    assert [list(i.positions) for i in half.instances] == [list(i.positions) for i in plain.instances]
    for v in rv[len(rv) // 2:]:
        half.add_view(v)
    assert compare_maps(half.world(), world)["node_recall"] >= 0.95


def _feeder(b):
    """``frames(n, dets, pose)``: n frames at 5 Hz with those detections and that odometry pose, fed to builder
    ``b`` (time and sequence numbers go on from call to call)."""
    clock = {"t": 0.0, "seq": 0}

    def frames(n, dets, pose):
        for _ in range(n):
            b.add_frame(clock["t"], dets, pose, clock["seq"])
            clock["t"] += 0.2
            clock["seq"] += 1

    return frames


def _facing_tour(b):
    """Frames at 5 Hz: facing a chair (2 s); a transit; turning to a monitor, a table sweeps past 27° off the
    image centre for 1 s, then the monitor is faced for 1.5 s; a transit; the chair again."""
    from semloc.core import Detection

    frames = _feeder(b)

    here, there = (0.0, 0.0, 0.0), (0.0, 0.0, 1.5708)
    frames(10, [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], here)
    frames(15, [], here)
    frames(5, [Detection("table", 0.9, position=(1.0, 0.0, 2.0))], there)
    frames(8, [Detection("monitor", 0.9, position=(0.1, 0.0, 2.0))], there)
    frames(15, [], there)
    frames(10, [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], here)
    b.flush()
    return b


def test_a_neighbour_swept_past_is_a_glimpse_not_a_visit():
    """§16 "Stops": a visit needs its object faced (within face_deg of the optical axis) for min_visit_s; the
    table seen only at the edge of the image while turning to the monitor is on the map but makes no edge
    (judged by duration, as before, it made chair–table–monitor)."""
    world = load_map(UC3M)
    w = _facing_tour(MapBuilder(world.objects, world.scenes)).world()
    cls = {n.id: n.object for n in w.nodes}
    assert sorted(cls.values()) == ["chair", "monitor", "table"]
    assert sorted(tuple(sorted((cls[e.a], cls[e.b]))) for e in w.edges) == [("chair", "monitor")]
    old = _facing_tour(MapBuilder(world.objects, world.scenes, MappingConfig(face_deg=90.0))).world()
    cls = {n.id: n.object for n in old.nodes}
    assert sorted(tuple(sorted((cls[e.a], cls[e.b]))) for e in old.edges) == [
        ("chair", "monitor"), ("chair", "table"), ("monitor", "table")]


@pytest.mark.parametrize("t0", [0.0, 1700000939.2, 1700000000.2, 1700000201.6, 1700000000.0])
def test_a_visit_faced_for_min_visit_s_counts_whatever_the_clock(t0):
    """§16 "Glimpses": a table faced in 3 frames at 5 Hz (0.4 s) between a chair and a monitor is a visit with
    min_visit_s 0.4 (the default is 0.5, which needs 4): chair–table–monitor. On stamps like a recording's (the nearest double to each 0.2 s tick of a 1.7e9 s
    clock), that span is 0.39999986 s from 1700000939.2 and 0.40000010 s from 1700000201.6; compared without a
    tolerance, whether the table was a visit (and the map's edges) hung on the clock's offset."""
    from semloc.core import Detection

    world = load_map(UC3M)
    b = MapBuilder(world.objects, world.scenes, MappingConfig(min_frames=3, min_visit_s=0.4))
    at = (0.0, 0.0, 2.0)
    tour = ([("chair", 0.0)] * 10 + [(None, 0.0)] * 10 + [("table", 1.5708)] * 3 + [(None, 1.5708)] * 10
            + [("monitor", 3.1416)] * 10)
    for k, (cls, yaw) in enumerate(tour):
        t = float(f"{t0 + 0.2 * k:.1f}")  # a stamp written to 0.1 s and read back
        b.add_frame(t, [Detection(cls, 0.9, position=at)] if cls else [], (0.0, 0.0, yaw), k)
    b.flush()
    w = b.world()
    cls = {n.id: n.object for n in w.nodes}
    assert sorted(tuple(sorted((cls[e.a], cls[e.b]))) for e in w.edges) == [("chair", "table"), ("monitor", "table")]


def test_a_node_seen_only_in_glimpses_joins_the_room_of_the_visit_next_to_them():
    """§16 "Rooms": a table faced in 3 frames (0.4 s, under min_visit_s 0.5: a glimpse) between two visits is a
    node with no edge; without marks it joins the room of the visit nearest in time to its glimpse instead of
    being a room of its own (development tour floor 0 207's kitchen sink, with min_visit_s 0.5)."""
    from semloc.core import Detection

    world = load_map(UC3M)
    b = MapBuilder(world.objects, world.scenes, MappingConfig(min_frames=3))
    frames = _feeder(b)
    at = (0.0, 0.0, 2.0)
    frames(10, [Detection("chair", 0.9, position=at)], (0.0, 0.0, 0.0))
    frames(10, [], (0.0, 0.0, 0.0))
    frames(3, [Detection("table", 0.9, position=at)], (0.0, 0.0, 1.5708))
    frames(5, [], (0.0, 0.0, 1.5708))
    frames(10, [Detection("monitor", 0.9, position=at)], (0.0, 0.0, 3.1416))
    b.flush()
    w = b.world()
    cls = {n.id: n.object for n in w.nodes}
    assert sorted(cls.values()) == ["chair", "monitor", "table"]
    assert [tuple(sorted((cls[e.a], cls[e.b]))) for e in w.edges] == [("chair", "monitor")]
    assert len({n.supernode for n in w.nodes}) == 1


def _flickering_stop(b):
    """Frames at 5 Hz: a chair faced for 2 s; a transit; a cabinet faced for 2.4 s that the detector calls a
    door on 4 of its 12 frames (the flips of development tour uc3m 201); a transit; the chair again."""
    from semloc.core import Detection

    frames = _feeder(b)

    def frame(cls, pose):
        frames(1, [Detection(cls, 0.9, position=(0.0, 0.0, 2.0))] if cls else [], pose)

    here, there = (0.0, 0.0, 0.0), (0.0, 0.0, 1.5708)
    for cls in ["chair"] * 10 + [None] * 15:
        frame(cls, here)
    for cls in "C D D C D C C C C D C C".split():
        frame({"C": "cabinet", "D": "door"}[cls], there)
    for cls in [None] * 15 + ["chair"] * 10:
        frame(cls, here)
    b.flush()
    return b


def test_a_detector_flickering_between_classes_keeps_the_object_with_min_view_frames_2():
    """§16 "Views and stops": map building's own min_view_frames, set to 2, keeps the short views a flicker cuts
    a stop into, so the stop's majority (cabinet, 8 of 12 frames) is seen in min_frames. With 3 (the pipeline's)
    and no pooling only a 4-frame view is left and the cabinet is dropped as spurious; pooling (§16 "Flicker", on
    by default) keeps it at 3. The door frames are never a node."""
    from semloc.pipeline import PipelineConfig

    world = load_map(UC3M)
    assert MappingConfig().min_view_frames == PipelineConfig().min_view_frames  # derived, not restated
    two = _flickering_stop(MapBuilder(world.objects, world.scenes, MappingConfig(min_view_frames=2,
                                                                                 flicker=False))).world()
    assert sorted(n.object for n in two.nodes) == ["cabinet", "chair"]
    unpooled_b = _flickering_stop(MapBuilder(world.objects, world.scenes, MappingConfig(flicker=False)))
    unpooled = unpooled_b.world()
    assert sorted(n.object for n in unpooled.nodes) == ["chair"]
    b = _flickering_stop(MapBuilder(world.objects, world.scenes))
    assert sorted(n.object for n in b.world().nodes) == ["cabinet", "chair"]
    assert b.counts["views_pooled"] == 2  # C D D C D before the 4-frame view, D C C after it
    from semloc.cli.map import format_summary

    s = dict(b.summary(), tours=[])  # what `semloc map build` prints (its per-recording lines aside)
    assert s["views_pooled"] == 2 and "; 2 views pooled from a detector flipping between classes" in format_summary(s)
    assert "pooled" not in format_summary(dict(unpooled_b.summary(), tours=[]))


def _flicker_run(b, seq, at=((0.0, 0.0, 2.0),), gap=0):
    """Frames at 5 Hz: a chair faced for 2 s, a transit, then ``seq`` (class, p, {class: probability}) one frame
    each, located at ``at[k % len(at)]`` (optical frame), with ``gap`` empty frames after each; a transit; the chair
    again."""
    from semloc.core import Detection

    frames = _feeder(b)
    here, there = (0.0, 0.0, 0.0), (0.0, 0.0, 1.5708)
    for cls in ["chair"] * 10 + [None] * 15:
        frames(1, [Detection(cls, 0.9, position=(0.0, 0.0, 2.0))] if cls else [], here)
    for k, (cls, p, probs) in enumerate(seq):
        frames(1, [Detection(cls, p, probs=probs, position=at[k % len(at)])], there)
        for _ in range(gap):
            frames(1, [], there)
    for cls in [None] * 15 + ["chair"] * 10:
        frames(1, [Detection(cls, 0.9, position=(0.0, 0.0, 2.0))] if cls else [], here)
    b.flush()
    return b


# development tour floor 0 207's laboratory cabinet (truth node 17): its only approach, frame by frame
_FLOOR0_207_CABINET = [("door", 0.83, {"door": 0.83, "cabinet": 0.17}), ("cabinet", 0.82, {"door": 0.18, "cabinet": 0.82}),
                       ("door", 0.58, {"door": 0.58, "cabinet": 0.42}), ("door", 0.78, {"door": 0.78, "cabinet": 0.21}),
                       ("cabinet", 0.99, {"cabinet": 0.99}), ("cabinet", 0.92, {"door": 0.05, "cabinet": 0.92}),
                       ("door", 0.67, {"door": 0.67, "cabinet": 0.32}), ("cabinet", 0.92, {"door": 0.04, "cabinet": 0.92})]


def test_a_flicker_of_views_too_short_to_count_is_one_view_of_the_class_with_the_most_probability():
    """§16 "Flicker": eight frames in a row, read door and cabinet by turns in views of 1-2 frames (none reaches
    min_view_frames 3): pooled, they are one 8-frame view of the class whose summed probability is largest
    (cabinet 4.77 against door 3.13, though door has 4 frames of 8 and its views are as many). Without pooling
    every view is dropped and the cabinet is lost."""
    world = load_map(UC3M)
    b = _flicker_run(MapBuilder(world.objects, world.scenes), _FLOOR0_207_CABINET)
    built = b.world()
    assert sorted(n.object for n in built.nodes) == ["cabinet", "chair"]
    assert b.counts["views_pooled"] == 1 and b.counts["views_short_dropped"] == 0
    cab = next(n for n in built.nodes if n.object == "cabinet")
    assert cab.position == pytest.approx((0.0, 2.0), abs=1e-6)  # 2 m ahead of the robot turned to +y
    off = _flicker_run(MapBuilder(world.objects, world.scenes, MappingConfig(flicker=False)), _FLOOR0_207_CABINET)
    assert sorted(n.object for n in off.world().nodes) == ["chair"]
    # the same frames with the probabilities the other way round: the pool is a door (the robot never drives
    # through it, so §16 "Doors are passages" is off here: it would make it a cabinet, test_mapping_doors.py)
    swapped = [(c, p, {"door": q.get("cabinet", 0.0), "cabinet": q.get("door", 0.0)}) for c, p, q in _FLOOR0_207_CABINET]
    b = _flicker_run(MapBuilder(world.objects, world.scenes, MappingConfig(door_passage=False)), swapped)
    assert sorted(n.object for n in b.world().nodes) == ["chair", "door"]


def test_a_flicker_whose_probabilities_name_no_class_of_the_map_takes_the_frames_own_classes():
    """§16 "Flicker": probabilities over classes the map lacks (a detector's own label set) do not vote; with none
    left, the pool takes the class of the most frames of its views (not a crash on an empty vote)."""
    world = load_map(UC3M)
    seq = [(c, p, {"gate": p, "shed": 1.0 - p}) for c, p, _ in _FLOOR0_207_CABINET[1:]]  # cabinet 4, door 3
    b = _flicker_run(MapBuilder(world.objects, world.scenes), seq)
    assert sorted(n.object for n in b.world().nodes) == ["cabinet", "chair"]  # door comes first in the map's order
    assert b.counts["views_pooled"] == 1


def test_short_views_apart_in_time_or_place_are_not_pooled():
    """§16 "Flicker": a run needs its short views one straight after the other (within the pipeline's view_gap_s)
    and at one place (within stop_m of the first): the same eight frames with an empty frame after each (0.4 s
    apart at 5 Hz), or alternating between two points 1.5 m apart, are short views dropped one by one."""
    world = load_map(UC3M)
    gaps = _flicker_run(MapBuilder(world.objects, world.scenes), _FLOOR0_207_CABINET, gap=1)
    assert sorted(n.object for n in gaps.world().nodes) == ["chair"]
    assert gaps.counts["views_pooled"] == 0 and gaps.counts["views_short_dropped"] == 8
    apart = _flicker_run(MapBuilder(world.objects, world.scenes), _FLOOR0_207_CABINET,
                         at=((0.0, 0.0, 2.0), (0.0, 0.0, 2.0), (1.5, 0.0, 2.0), (1.5, 0.0, 2.0)))
    assert sorted(n.object for n in apart.world().nodes) == ["chair"]
    assert apart.counts["views_pooled"] == 0


def _split_stop(b, views, at=((0.0, 0.0, 2.0),)):
    """Frames at 5 Hz: a chair faced for 2 s, a transit, then a cabinet faced in views of ``views`` frames, each
    pair of views 2 empty frames (0.6 s, beyond view_gap_s 0.3) apart, located at ``at[k % len(at)]`` for view k;
    a transit; the chair again."""
    from semloc.core import Detection

    frames = _feeder(b)
    here, there = (0.0, 0.0, 0.0), (0.0, 0.0, 1.5708)
    frames(10, [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], here)
    frames(15, [], here)
    for k, n in enumerate(views):
        if k:
            frames(2, [], there)
        frames(n, [Detection("cabinet", 0.9, position=at[k % len(at)])], there)
    frames(15, [], here)
    frames(10, [Detection("chair", 0.9, position=(0.0, 0.0, 2.0))], here)
    b.flush()
    return b


def test_short_views_that_continue_a_stop_join_it():
    """§16 "Flicker": held-out floor 0 349's laboratory cabinet was seen in 7 frames, cut by gaps into views of
    1, 1, 3 and 2 frames. Only the 3-frame view counted, and 3 frames are below min_frames 5, so the cabinet was
    dropped as spurious. Short views just before a stop (at most stop_gap_s before it, within stop_m) open it and
    those just after it join it: the stop has all 7 frames and the cabinet is built. Short views elsewhere are
    still dropped, and without ``flicker`` nothing joins."""
    world = load_map(UC3M)
    b = _split_stop(MapBuilder(world.objects, world.scenes), [1, 1, 3, 2])
    built = b.world()
    assert sorted(n.object for n in built.nodes) == ["cabinet", "chair"]
    assert b.counts["views_short_joined"] == 3 and b.counts["views_short_dropped"] == 0
    assert b.counts["views_pooled"] == 0
    cab = next(n for n in built.nodes if n.object == "cabinet")
    assert cab.position == pytest.approx((0.0, 2.0), abs=1e-6)
    off = _split_stop(MapBuilder(world.objects, world.scenes, MappingConfig(flicker=False)), [1, 1, 3, 2])
    assert sorted(n.object for n in off.world().nodes) == ["chair"]
    from semloc.cli.map import format_summary

    assert "; 3 short views joined the stop beside them" in format_summary(dict(b.summary(), tours=[]))
    assert "joined" not in format_summary(dict(off.summary(), tours=[]))
    # the first two views 1.5 m from the rest: not the stop's, dropped (and the 5 frames left still make it)
    apart = _split_stop(MapBuilder(world.objects, world.scenes), [1, 1, 3, 2],
                        at=((1.5, 0.0, 2.0), (1.5, 0.0, 2.0), (0.0, 0.0, 2.0), (0.0, 0.0, 2.0)))
    assert apart.counts["views_short_joined"] == 1 and apart.counts["views_short_dropped"] == 2
    assert sorted(n.object for n in apart.world().nodes) == ["cabinet", "chair"]
    # only the short views, no stop to join: all dropped, no cabinet
    alone = _split_stop(MapBuilder(world.objects, world.scenes), [1, 2, 1, 2])
    assert alone.counts["views_short_joined"] == 0 and alone.counts["views_short_dropped"] == 4
    assert sorted(n.object for n in alone.world().nodes) == ["chair"]


class _AskedEveryFrame(MapBuilder):
    """A builder whose map is asked for after every frame, as mapping_node's publisher does every second."""

    def add_frame(self, *args, **kwargs):
        super().add_frame(*args, **kwargs)
        try:
            self.world()
            self.summary()
        except MappingError:  # nothing located yet
            pass


@pytest.mark.parametrize("tour", ["split", "flicker", "facing"])
def test_asking_for_the_map_mid_stream_does_not_change_the_map(tour):
    """world() and summary() close the open stop, run of short views and waiting short views on a copy: a
    live node publishing the map every second builds the same map as the same frames built in one go (asked
    for on the builder itself, they broke up the flicker run and the split stop, and the cabinet was lost)."""
    from semloc.core.maps import dump_map

    world = load_map(UC3M)
    feed = {"split": lambda b: _split_stop(b, [1, 1, 3, 2]),
            "flicker": lambda b: _flicker_run(b, _FLOOR0_207_CABINET), "facing": _facing_tour}[tour]
    once = feed(MapBuilder(world.objects, world.scenes))
    live = feed(_AskedEveryFrame(world.objects, world.scenes))
    assert dump_map(live.world()) == dump_map(once.world())
    assert live.summary() == once.summary()
    assert len(live.visits) == len(once.visits)
    if tour != "facing":
        assert "cabinet" in {n.object for n in live.world().nodes}


def test_the_pipelines_min_view_frames_is_refused_for_map_building():
    from semloc.mapping.builder import refuse_pipeline_min_view

    refuse_pipeline_min_view({"view_gap_s": 0.5}, "--pipeline-setting ", "--setting min_view_frames=N")
    with pytest.raises(MappingError, match=r"^--pipeline-setting min_view_frames: map building has its own .*"
                                           r"set --setting min_view_frames=N$"):
        refuse_pipeline_min_view({"min_view_frames": 3}, "--pipeline-setting ", "--setting min_view_frames=N")
    with pytest.raises(MappingError, match=r"^--pipeline-setting min_view_s: map building has its own min_view_frames"):
        refuse_pipeline_min_view({"min_view_s": 0.2}, "--pipeline-setting ", "--setting min_view_frames=N")
    with pytest.raises(MappingError, match=r"^~pipeline/scene_context: map building does not use the scene "
                                           r"posteriors"):
        refuse_pipeline_min_view({"scene_context": "room"}, "~pipeline/", "~mapping/min_view_frames")


def test_map_building_counts_frames_whatever_the_pipelines_min_view_s():
    """§16 "Views and stops": the builder's segmenter takes mapping's own minimum in frames and no min_view_s,
    so a pipeline configuration with one builds the same views."""
    from semloc.pipeline import PipelineConfig

    world = load_map(UC3M)
    b = MapBuilder(world.objects, world.scenes, pipeline=PipelineConfig(min_view_s=2.0))
    assert b.segmenter.cfg.min_view_s == 0.0 and b.segmenter.cfg.min_view_frames == 1  # flicker: every view


def test_close_loops_finds_a_revisit_beyond_the_gate_by_its_constellation():
    """§16 "Drift: pose graph": a room seen again 3 m away and turned 0.2 rad (beyond the 1 m gate) is matched
    as a constellation onto the first visit; a room of the same classes in another arrangement is not, nor a
    revisit turned beyond loop_max_yaw."""
    from semloc.mapping.posegraph import Stop, close_loops

    room = [("chair", (0.0, 0.0)), ("table", (2.0, 0.5)), ("monitor", (3.5, 2.0)), ("door", (1.0, 3.0))]
    other = [("chair", (1.5, 2.5)), ("table", (0.0, 3.2)), ("monitor", (3.0, -0.5)), ("door", (2.8, 1.2))]

    def moved(objs, yaw, shift):
        c, s = math.cos(yaw), math.sin(yaw)
        ctr = np.mean([p for _, p in objs], axis=0)
        return [(k, tuple(np.array([[c, -s], [s, c]]) @ (np.array(p) - ctr) + ctr + shift)) for k, p in objs]

    def run(second):
        objs = room + [("shelf", (9.0, 9.0)), ("bicycle", (12.0, 9.0))] + second
        stops = [Stop(k, (p[0] - 1.0, p[1], 0.0), p, 3.0 * i, 2.0 * i) for i, (k, p) in enumerate(objs)]
        Q = np.array([p for _, p in objs])
        assoc = list(range(len(objs)))  # every stop a new instance (the gate found no revisit)
        return close_loops(stops, Q, assoc, gate=1.0, search=6.0, max_yaw=0.5)

    assert run(moved(room, 0.2, (3.0, 0.5)))[6:] == [0, 1, 2, 3]
    assert run(moved(other, 0.2, (3.0, 0.5)))[6:] == [6, 7, 8, 9]
    assert run(moved(room, 1.2, (3.0, 0.5)))[6:] == [6, 7, 8, 9]


def _side_by_side(b, apart=0.9, touching=False, cls="monitor"):
    """Frames at 5 Hz: facing object A for 2 s with a second object of its class ``apart`` m to the right in
    view (its own box, a gap between the boxes; ``touching``: the boxes touch, as two fragments of one object
    would); a transit; facing the second one (A now on the left) for 2 s; a transit; A again."""
    from semloc.core import Detection

    frames = _feeder(b)
    gap = 0 if touching else 60

    def pair(x_a, first):  # A at optical x_a, the other `apart` to its right; boxes 100 px wide
        a = Detection(cls, 0.9, bbox=(100, 60, 100, 100), position=(x_a, 0.0, 2.0))
        o = Detection(cls, 0.9, bbox=(200 + gap, 60, 100, 100), position=(x_a + apart, 0.0, 2.0))
        return [a, o] if first else [o, a]

    frames(10, pair(0.0, True), (0.0, 0.0, 0.0))
    frames(15, [], (0.0, 0.0, 0.0))
    frames(10, pair(-apart, False), (0.0, -apart, 0.0))  # moved right: the second object straight ahead
    frames(15, [], (0.0, 0.0, 0.0))
    frames(10, pair(0.0, True), (0.0, 0.0, 0.0))
    b.flush()
    return b


def test_two_objects_of_a_class_seen_side_by_side_stay_two():
    """§16 "Co-visible objects": two monitors 0.9 m apart (within the 1.0 m gate) seen in the same frames are two
    nodes; the revisit of the first still joins it. Without the rule (covisible off) they were one node, which is
    what floor 0's laboratories suffered (monitors 1.05-1.13 m apart merged on every development tour)."""
    world = load_map(UC3M)
    w = _side_by_side(MapBuilder(world.objects, world.scenes)).world()
    mon = sorted(n.position for n in w.nodes if n.object == "monitor")
    assert len(mon) == 2, mon
    assert math.dist(mon[0], mon[1]) == pytest.approx(0.9, abs=0.1)
    assert len(w.edges) == 1  # A - B - A: one edge, the revisit is the same node
    off = _side_by_side(MapBuilder(world.objects, world.scenes, MappingConfig(covisible=False))).world()
    assert [n.object for n in off.nodes] == ["monitor"]


def test_two_fragments_of_one_object_in_one_frame_are_one_object():
    """§16 "Co-visible objects": a large table the detector boxes as two touching halves 0.6 m apart is one
    object (boxes that touch or overlap are not two objects), however often the fragments come back."""
    world = load_map(UC3M)
    w = _side_by_side(MapBuilder(world.objects, world.scenes), apart=0.6, touching=True, cls="table").world()
    assert [n.object for n in w.nodes] == ["table"]


def test_covisible_points_and_distinct():
    from semloc.mapping.posegraph import covisible_points, distinct, reassociate, Stop

    pts = [(1.0, 0.0), (1.05, 0.02), (0.98, -0.01), (5.0, 5.0), (1.02, 0.0)]
    (c,) = covisible_points(pts, 0.25, 3)  # the lone (5, 5) is a false detection
    assert c == pytest.approx((1.0125, 0.0025))
    assert covisible_points(pts, 0.25, 5) == ()
    # beside p a second object was seen at (1, 0): q near it is that one, a q beside p is p again
    assert distinct((0.0, 0.0), (0.8, 0.0), others_p=[(1.0, 0.0)])
    assert distinct((0.8, 0.0), (0.0, 0.0), others_q=[(1.0, 0.0)])
    assert not distinct((0.0, 0.0), (0.2, 0.0), others_p=[(1.0, 0.0)])
    assert not distinct((0.0, 0.0), (0.8, 0.0))
    stops = [Stop("monitor", (0.0, -2.0, 1.57), (0.0, 0.0), 0.0, 0.0), Stop("monitor", (0.8, -2.0, 1.57), (0.8, 0.0), 5.0, 1.0)]
    Q = np.array([[0.0, 0.0], [0.8, 0.0]])
    assert reassociate(stops, Q, 1.0) == [0, 0]
    assert reassociate(stops, Q, 1.0, others=[np.array([[1.0, 0.0]]), np.zeros((0, 2))]) == [0, 1]


def _seen_beside(b, beside_at=0.8, own=3):
    """Frames at 5 Hz: facing a cabinet for 2 s with a table ``beside_at`` m to its right in view (its own box);
    a transit; the robot moved to face the table, which the detector misses for 4 frames and then sees in
    ``own`` (the approach to development tour floor 0 203's kitchen table: 3 frames, below min_frames); a
    transit; the cabinet again."""
    from semloc.core import Detection

    frames = _feeder(b)

    cab = Detection("cabinet", 0.9, bbox=(100, 60, 100, 100), position=(0.0, 0.0, 2.0))
    tab = Detection("table", 0.9, bbox=(260, 60, 60, 100), position=(beside_at, 0.0, 2.0))
    frames(10, [cab, tab], (0.0, 0.0, 0.0))
    frames(15, [], (0.0, 0.0, 0.0))
    frames(4, [], (0.0, -0.8, 0.0))
    frames(own, [Detection("table", 0.9, bbox=(130, 60, 60, 100), position=(0.0, 0.0, 2.0))], (0.0, -0.8, 0.0))
    frames(15, [], (0.0, 0.0, 0.0))
    frames(10, [cab], (0.0, 0.0, 0.0))
    b.flush()
    return b


def test_an_object_seen_beside_its_neighbour_counts_those_frames():
    """§16 "Seen beside": a table faced in only 3 frames (min_frames is 5) is built because 10 frames facing the
    cabinet saw it beside, where that stop's view placed it; without the rule, or when the frames beside saw a
    table elsewhere (1.5 m off), or when its own views have fewer frames than beside_min_frames, it is dropped."""
    world = load_map(UC3M)

    def objects(cfg=None, **kw):
        w = _seen_beside(MapBuilder(world.objects, world.scenes, cfg), **kw).world()
        return sorted(n.object for n in w.nodes)

    assert objects() == ["cabinet", "table"]
    assert objects(MappingConfig(beside=False)) == ["cabinet"]
    assert objects(beside_at=2.3) == ["cabinet"]
    assert objects(MappingConfig(beside_min_frames=4)) == ["cabinet"]
    assert objects(MappingConfig(beside_min_frames=2, min_view_frames=2), own=2) == ["cabinet", "table"]
    b = _seen_beside(MapBuilder(world.objects, world.scenes))
    assert [len(v.beside) for v in b.views if v.cls == "cabinet"] == [10, 0]  # the first stop saw it, each frame
    assert b.summary()["nodes_seen_beside"] == 1  # `semloc map build` says how many nodes the rule kept
    assert _seen_beside(MapBuilder(world.objects, world.scenes, MappingConfig(beside=False))).summary()[
        "nodes_seen_beside"] == 0


def test_bearings_from_headings_average_every_stop_and_keep_the_turns_of_a_node_seen_both_ways():
    world = load_map(UC3M)
    rng = np.random.default_rng(201)
    walk = _walk(world, rng)
    views = synthetic_views(world, rng, walk, heading_noise=0.25)
    turns = build(world, views).world()
    heads = build(world, views, MappingConfig(bearings="headings")).world()
    assert [n.position for n in turns.nodes] == [n.position for n in heads.nodes]
    assert [(e.a, e.b) for e in turns.edges] == [(e.a, e.b) for e in heads.edges]
    e_turns = compare_maps(turns, world)["bearing_error_mean"]
    e_heads = compare_maps(heads, world)["bearing_error_mean"]
    assert e_heads < 0.75 * e_turns, (e_heads, e_turns)
    h = {n.id: n.heading for n in heads.nodes}
    for e in heads.edges:  # every node of this tour is seen from one direction: every bearing is from headings
        assert e.bearing == pytest.approx(float(wrap_angle(h[e.b] - h[e.a])), abs=2e-4)
        assert e.bearing_back == pytest.approx(-e.bearing, abs=1e-9)
    # a node seen from opposite sides (its headings' mean resultant length < heading_agree) keeps the turns
    k = walk[len(walk) // 2]
    seen = [j for j, i in enumerate(walk) if i == k]
    flipped = [View(v.cls, v.t_start, v.t_end, v.position, float(wrap_angle(v.heading + math.pi)), v.n_frames,
                    v.travelled, v.tour) if j in seen[1::2] else v for j, v in enumerate(views)]
    assert len(seen) >= 2
    both = build(world, flipped, MappingConfig(bearings="headings")).world()
    same = build(world, flipped).world()
    nid = next(n.id for n in both.nodes if np.hypot(*(np.array(n.position) - np.array(
        [views[seen[0]].position[0], views[seen[0]].position[1]]))) < 0.5 and n.object == world.nodes[k].object)
    for e, f in zip(both.edges, same.edges):
        if nid in (e.a, e.b):
            assert (e.bearing, e.bearing_back) == (f.bearing, f.bearing_back)
    with pytest.raises(ValueError, match="bearings"):
        MappingConfig(bearings="nodes")
