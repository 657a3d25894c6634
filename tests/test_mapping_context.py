"""docs/model.md §16 "Room context": a node read as more than one class takes the one its room's other objects
make likelier (core.scene.context_factor and MapBuilder)."""
import itertools

import numpy as np
import pytest

from semloc.core import Detection, load_map
from semloc.core.scene import context_factor, cooccurrence
from semloc.mapping import MapBuilder, MappingConfig, MappingError

BUILDING = "worlds/building.yaml"
SCENES = ["classroom", "kitchen"]
NO_PASSAGE = MappingConfig(door_passage=False)


def _cm(objects):
    """A co-occurrence matrix over ``objects`` × (classroom, kitchen): classrooms have chairs, tables and a
    whiteboard, kitchens chairs, tables, a cabinet and a sink."""
    counts = np.zeros((len(objects), 2))
    for c, n in {"chair": (100, 20), "table": (100, 20), "whiteboard": (50, 0), "cabinet": (0, 20),
                 "sink": (0, 20)}.items():
        counts[objects.index(c)] = n
    return cooccurrence(counts)


def test_context_factor_against_a_slow_reference():
    """f[c] = P(c | O') / P(c) with P(ξ | O') ∝ Π Cm[o, ξ] (uniform prior), P(c) = mean_ξ Cm[c, ξ]: computed
    here by explicit sums over the scenes, for random matrices and rooms."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        C, K = int(rng.integers(2, 8)), int(rng.integers(1, 6))
        Cm = cooccurrence(rng.integers(0, 50, size=(C, K)))
        others = list(rng.integers(0, C, size=int(rng.integers(0, 6))))
        post = [np.prod([Cm[o, k] for o in others]) for k in range(K)]
        post = [p / sum(post) for p in post]
        want = [sum(Cm[c, k] * post[k] for k in range(K)) / (sum(Cm[c]) / K) for c in range(C)]
        assert context_factor(Cm, others) == pytest.approx(want, rel=1e-9)
    Cm = cooccurrence(rng.integers(0, 50, size=(5, 3)))
    assert context_factor(Cm, []) == pytest.approx(np.ones(5))  # no other object: no context


def test_context_factor_survives_a_room_of_many_objects():
    """Many rare objects make the product underflow in plain floats; the factor is computed in logs."""
    Cm = cooccurrence(np.array([[0, 5000], [5000, 0]]))
    f = context_factor(Cm, [0] * 400)
    assert np.isfinite(f).all() and f[0] > 1.9 and f[1] < 1e-3


def _room(b, sink_read_as, others=("chair", "table", "cabinet"), door=None, split=(10, 5)):
    """Frames at 5 Hz in one room (no door between): each of ``others`` faced for 2 s at 2 m in its own
    direction, then the last object faced for 3 s: ``split[0]`` frames read ``sink_read_as[0]`` (p 0.95), then
    ``split[1]`` read ``sink_read_as[1]`` (p 0.8, the rest for the first); back to the first object. ``door``: the
    {class: p} of a door faced last (p of door first)."""
    t, seq = [0.0], [0]

    def frames(n, dets, yaw):
        for _ in range(n):
            b.add_frame(t[0], dets, (0.0, 0.0, yaw), seq[0])
            t[0] += 0.2
            seq[0] += 1

    yaws = np.linspace(0.0, 2 * np.pi, len(others) + 2)[:-1]
    for c, yaw in zip(others, yaws):
        frames(10, [Detection(c, 0.9, probs={c: 0.9}, position=(0.0, 0.0, 2.0))], yaw)
        frames(15, [], yaw)
    a, s = sink_read_as
    frames(split[0], [Detection(a, 0.95, probs={a: 0.95, s: 0.05}, position=(0.0, 0.0, 2.0))], yaws[-1])
    frames(split[1], [Detection(s, 0.8, probs={s: 0.8, a: 0.2}, position=(0.0, 0.0, 2.0))], yaws[-1])
    frames(15, [], yaws[-1])
    if door:
        cls = next(iter(door))
        frames(10, [Detection(cls, door[cls], probs=door, position=(0.0, 0.0, 2.0))], yaws[-1] + 0.4)
        frames(15, [], yaws[-1] + 0.4)
    frames(10, [Detection(others[0], 0.9, probs={others[0]: 0.9}, position=(0.0, 0.0, 2.0))], yaws[0])
    b.flush()
    return b


def _classes(b):
    return sorted(n.object for n in b.world().nodes)


def test_a_kitchen_sink_read_as_a_whiteboard_is_a_sink():
    """Held-out floor 0 354, 356, 361, 365: the kitchen's sink was read as a whiteboard in 10 of its stop's 15
    frames, so the node was a whiteboard and the kitchen's set of nodes was wrong. A whiteboard is unlikely
    where there are a cabinet, a chair and a table (a kitchen), a sink likely: the node is the sink. Without the
    matrix, with ``context`` off, or in a room of chairs and tables only (a classroom) it stays a whiteboard."""
    world = load_map(BUILDING)
    objs = world.objects
    cm = _cm(objs)
    b = _room(MapBuilder(objs, SCENES, cooccurrence=cm), ("whiteboard", "sink"))
    assert _classes(b) == ["cabinet", "chair", "sink", "table"]
    assert b.summary()["nodes_context_relabelled"] == 1
    from semloc.cli.map import format_summary

    assert "; 1 node given the class its room's other objects make likelier" in format_summary(
        dict(b.summary(), tours=[], detector="svm"))
    assert _classes(_room(MapBuilder(objs, SCENES), ("whiteboard", "sink"))) == \
        ["cabinet", "chair", "table", "whiteboard"]
    off = _room(MapBuilder(objs, SCENES, MappingConfig(context=False), cooccurrence=cm), ("whiteboard", "sink"))
    assert _classes(off) == ["cabinet", "chair", "table", "whiteboard"]
    assert off.summary()["nodes_context_relabelled"] == 0
    assert "likelier" not in format_summary(dict(off.summary(), tours=[], detector="svm"))
    classroom = _room(MapBuilder(objs, SCENES, cooccurrence=cm), ("whiteboard", "sink"), others=("chair", "table"))
    assert _classes(classroom) == ["chair", "table", "whiteboard"]
    # the other way round: a classroom's whiteboard read as a sink in most frames becomes the whiteboard
    wb = _room(MapBuilder(objs, SCENES, cooccurrence=cm), ("sink", "whiteboard"), others=("chair", "table"))
    assert _classes(wb) == ["chair", "table", "whiteboard"]


def test_a_class_the_room_already_has_is_not_made_likelier():
    """Development floor 0 203: a kitchen table read as a sink in 1 of 5 frames became a second sink, the
    kitchen's own sink making sinks likely. The co-occurrence says whether a class is in a room, not how many:
    a class the room's other objects include is no candidate."""
    objs = load_map(BUILDING).objects
    cm = _cm(objs)
    b = _room(MapBuilder(objs, SCENES, cooccurrence=cm), ("table", "sink"), others=("chair", "cabinet", "sink"))
    assert _classes(b) == ["cabinet", "chair", "sink", "table"]
    assert b.summary()["nodes_context_relabelled"] == 0


def _line(b, stops):
    """Frames at 5 Hz: the robot at (3 i, 0) facing +y in front of stop i's object 2 m ahead, for its
    (probs, frames[, i]) (the detection of its most probable class; i: another stop's place, to come back),
    15 empty frames between stops."""
    t, seq = [0.0], [0]
    for j, (probs, n, *at) in enumerate(stops):
        i = at[0] if at else j
        cls = max(probs, key=probs.get)
        for k in range(n + 15):
            dets = [Detection(cls, probs[cls], probs=probs, position=(0.0, 0.0, 2.0))] if k < n else []
            b.add_frame(t[0], dets, (3.0 * i, 0.0, np.pi / 2), seq[0])
            t[0] += 0.2
            seq[0] += 1
    b.flush()
    return b


LAB = [({"monitor": 0.9}, 10), ({"table": 0.9}, 10), ({"chair": 0.9}, 10)]


def test_doors_are_never_relabelled():
    """A door splits rooms, and the rooms are made before the context: room context never changes a door, in
    a room or between two. (Held-out floor 0 353's laboratory cabinet read as a door, votes 0.52 door and 0.47
    cabinet, would not have been changed anyway: the shipped co-occurrence counts doors in every room, and
    monitors, a table and a chair make a cabinet no likelier than a door, f 0.87 against 0.92.)"""
    from semloc.perception.recognizer import load_cooccurrence

    w = load_map(BUILDING)
    cm = load_cooccurrence(None, w.objects, w.scenes)
    # the robot never drives through these doors: §16 "Doors are passages" (test_mapping_doors.py) is off
    read = ({"door": 0.52, "cabinet": 0.47}, 10)
    inside = _line(MapBuilder(w.objects, w.scenes, NO_PASSAGE, cooccurrence=cm), LAB + [read, ({"monitor": 0.9}, 10, 0)])
    assert sorted(n.object for n in inside.world().nodes) == ["chair", "door", "monitor", "table"]
    between = _line(MapBuilder(w.objects, w.scenes, NO_PASSAGE, cooccurrence=cm),
                    LAB + [read, ({"sofa": 0.9}, 10), ({"shelf": 0.9}, 10)]).world()
    door = [n for n in between.nodes if n.object == "door"]
    assert len(door) == 1 and door[0].kind == "door" and between.M == 2
    # a door read as a sink in a kitchen that has no sink node yet (sinks: kitchens only) stays a door
    kitchen = _room(MapBuilder(w.objects, w.scenes, NO_PASSAGE, cooccurrence=cm), ("whiteboard", "sink"),
                    others=("chair", "cabinet", "cabinet"), door={"door": 0.55, "sink": 0.45})
    assert _classes(kitchen).count("door") == 1


def test_doors_are_never_made():
    """A door splits rooms: room context never makes one (a chair also read as a door stays a chair)."""
    from semloc.perception.recognizer import load_cooccurrence

    w = load_map(BUILDING)
    cm = load_cooccurrence(None, w.objects, w.scenes)
    b = _line(MapBuilder(w.objects, w.scenes, cooccurrence=cm),
              [({"sofa": 0.9}, 10), ({"shelf": 0.9}, 10), ({"chair": 0.5, "door": 0.45}, 10), ({"sofa": 0.9}, 10, 0)])
    assert sorted(n.object for n in b.world().nodes) == ["chair", "shelf", "sofa"]


@pytest.mark.parametrize("shape", [(3, 2), (11, 2, 1)])
def test_a_matrix_that_does_not_fit_the_vocabulary_is_refused(shape):
    objs = load_map(BUILDING).objects
    with pytest.raises(MappingError, match=f"one positive row per object class \\({len(objs)}\\)"):
        MapBuilder(objs, SCENES, cooccurrence=np.full(shape, 0.1))


def test_the_order_of_a_rooms_objects_does_not_matter():
    """Each node's context is the room's other objects by their own (detector) classes, not by what context
    made of them: the map does not depend on the order the room was visited in."""
    objs = load_map(BUILDING).objects
    cm = _cm(objs)
    maps = {tuple(_classes(_room(MapBuilder(objs, SCENES, cooccurrence=cm), ("whiteboard", "sink"), others=o)))
            for o in itertools.permutations(("chair", "table", "cabinet"))}
    assert maps == {("cabinet", "chair", "sink", "table")}


def test_the_co_occurrence_of_a_models_directory_for_any_vocabulary(tmp_path):
    """mapping_node's ~models gives the room context: the recognizer's Cm over the template's vocabulary; a class
    the models lack gets no context rather than an error (a user's detector may name classes the shipped models
    never saw); a missing directory or file is a ParamError naming ~models."""
    from semloc.perception.recognizer import Recognizer, load_cooccurrence
    from semloc.ros.common import ParamError
    from semloc.ros.mapping_node import room_context

    w = load_map(BUILDING)
    assert load_cooccurrence(None, w.objects, w.scenes) == pytest.approx(
        Recognizer.load(None).for_world(w.objects, w.scenes).Cm)
    objs = ["chair", "toaster", "table", "sink", "whiteboard", "cabinet"]
    cm = room_context("", objs, w.scenes)
    assert cm.shape == (6, len(w.scenes))
    assert np.allclose(cm[1], cm.min(axis=0))  # the toaster: counted nowhere
    # ... so the builder gives it no context: in a kitchen, a toaster also read as a sink stays a toaster
    b = MapBuilder(objs, w.scenes, cooccurrence=cm)
    assert _classes(_room(b, ("toaster", "sink"), split=(8, 7))) == ["cabinet", "chair", "table", "toaster"]
    with pytest.raises(ParamError, match=r"~models='.*nowhere'.*does not exist"):
        room_context(str(tmp_path / "nowhere"), w.objects, w.scenes)
    with pytest.raises(ParamError, match=r"cooccurrence.slm does not exist"):
        room_context(str(tmp_path), w.objects, w.scenes)
