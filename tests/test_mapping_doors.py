"""docs/model.md §16 "Doors are passages": a node read as a door that the robot never drove through is no door
when its frames also read another class enough (a cabinet against a wall read as a door)."""
import math

import pytest

from semloc.core import Detection
from semloc.mapping import MapBuilder, MappingConfig

OBJECTS = ["door", "chair", "cabinet", "sofa"]
SCENES = ["office"]
CABINET_LIKE = {"door": 0.6, "cabinet": 0.4}  # a door in every frame, a cabinet close behind (the flip)
DOOR_LIKE = {"door": 0.97, "cabinet": 0.03}  # a door seen clearly


class _Tour:
    """Frames at 5 Hz of a robot that moves in straight steps and faces objects 2 m ahead."""

    def __init__(self, b: MapBuilder):
        self.b, self.t, self.seq, self.pose = b, 0.0, 0, (0.0, 0.0, 0.0)

    def frames(self, n, dets=()):
        for _ in range(n):
            self.b.add_frame(self.t, list(dets), self.pose, self.seq)
            self.t += 0.2
            self.seq += 1

    def face(self, cls, probs=None, n=10, yaw=None):
        if yaw is not None:
            self.pose = (self.pose[0], self.pose[1], yaw)
        probs = probs or {cls: 0.9}
        self.frames(n, [Detection(cls, probs[cls], probs=probs, position=(0.0, 0.0, 2.0))])
        self.frames(10)

    def drive(self, x, y, step=0.1):
        x0, y0, _ = self.pose
        yaw = math.atan2(y - y0, x - x0)
        n = max(1, int(math.hypot(x - x0, y - y0) / step))
        for i in range(1, n + 1):
            self.pose = (x0 + (x - x0) * i / n, y0 + (y - y0) * i / n, yaw)
            self.frames(1)


def _tour(through=True, lateral=0.0, probs=CABINET_LIKE, wait=0, cfg=None, b=None):
    """A chair to the left, then a "door" 2 m ahead (at x ≈ 2); then, ``through``: (after ``wait`` frames still)
    drive along y = ``lateral`` past x = 2 to x = 5 and face a sofa to the left there; else turn round, drive
    back to x = -3 and face the sofa there."""
    b = b or MapBuilder(OBJECTS, SCENES, cfg or MappingConfig())
    tour = _Tour(b)
    tour.face("chair", yaw=math.pi / 2)
    tour.face("door", probs, yaw=0.0)
    tour.frames(wait)
    if through:
        tour.drive(0.0, lateral)
        tour.drive(5.0, lateral)
    else:
        tour.drive(-3.0, 0.0)
    tour.face("sofa", yaw=math.pi / 2)
    b.flush()
    return b


def _nodes(b):
    return {n.object: n.kind for n in b.world().nodes}


def test_a_door_driven_through_stays_a_door_and_joins_two_rooms():
    b = _tour(through=True)
    w = b.world()
    assert _nodes(b) == {"chair": "object", "door": "door", "sofa": "object"}
    assert w.M == 2
    s = b.summary()
    assert s["doors_not_passed"] == 0 and s["nodes_passage_relabelled"] == 0


def test_a_door_never_driven_through_takes_the_class_its_frames_also_read():
    b = _tour(through=False)
    assert _nodes(b) == {"chair": "object", "cabinet": "object", "sofa": "object"}
    assert b.world().M == 1  # it splits no room
    s = b.summary()
    assert s["doors_not_passed"] == 1 and s["nodes_passage_relabelled"] == 1
    from semloc.cli.map import format_summary

    assert "; 1 read as a door the robot never drove through, given the class its frames also read" in \
        format_summary(dict(s, tours=[], detector="svm"))
    assert "never drove through" not in format_summary(dict(_tour(through=True).summary(), tours=[], detector="svm"))
    # the rule off: the door as read
    off = _tour(through=False, cfg=MappingConfig(door_passage=False))
    assert "door" in _nodes(off) and off.summary()["nodes_passage_relabelled"] == 0


@pytest.mark.parametrize("door, other, relabelled", [(0.97, 0.03, False), (0.889, 0.111, False),
                                                     (0.598, 0.402, True), (0.77, 0.23, False), (0.76, 0.24, True)])
def test_a_door_never_driven_through_stays_a_door_unless_its_frames_read_the_other_class_enough(door, other,
                                                                                               relabelled):
    """A door the tour only looks at (a lift, a door off the floor) stays a door when its frames read another
    class at no more than door_unpassed_share (0.3) of the door's summed probability: development floor 0 203's
    entrance door, 0.125 (0.111 / 0.889), stays; its garage cabinet, 0.673 (0.402 / 0.598), becomes a cabinet;
    0.23 / 0.77 = 0.299 stays, 0.24 / 0.76 = 0.316 does not."""
    b = _tour(through=False, probs={"door": door, "cabinet": other})
    assert ("cabinet" in _nodes(b)) is relabelled and ("door" in _nodes(b)) is not relabelled
    assert b.summary()["doors_not_passed"] == 1 and b.summary()["nodes_passage_relabelled"] == int(relabelled)
    # the share is the comparison
    low = _tour(through=False, probs={"door": door, "cabinet": other}, cfg=MappingConfig(door_unpassed_share=0.02))
    assert "cabinet" in _nodes(low)


@pytest.mark.parametrize("lateral, wait, passed", [(0.3, 0, True), (-0.5, 0, True), (0.8, 0, False),
                                                   (-0.8, 0, False), (0.0, 60, True), (0.0, 120, False)])
def test_driving_through_means_across_its_plane_near_it_and_soon(lateral, wait, passed):
    """Across the door's plane within door_pass_m (0.55 m) of it and within door_pass_s (20 s) of the stop: 60
    frames still (12 s, the drive 6 s) pass; 120 (24 s) do not; 0.8 m beside it is past its frame, not through."""
    b = _tour(through=True, lateral=lateral, wait=wait)
    assert ("door" in _nodes(b)) is passed
    assert b.summary()["doors_not_passed"] == (0 if passed else 1)


def test_a_door_driven_through_on_another_tour_is_a_door():
    """Two tours of one place: the first only looks at the door, the second drives through it. Merged, the
    door is one that the robot drove through."""
    first = _tour(through=False)
    assert "cabinet" in _nodes(first)
    second = _tour(through=True)
    first.merge(second)
    assert _nodes(first)["door"] == "door"
    # the other way round: merged in from a tour that never drove through it, a door stays one the first did
    a, c = _tour(through=True), _tour(through=False)
    a.merge(c)
    assert _nodes(a)["door"] == "door"


def test_views_without_a_path_take_the_door_as_read():
    """Views given straight to add_view (no frames, so no path): nothing says the robot did not drive through."""
    from semloc.mapping.builder import View

    b = MapBuilder(OBJECTS, SCENES)
    for i, (cls, x) in enumerate([("chair", 0.0), ("door", 3.0), ("sofa", 6.0)]):
        b.add_view(View(cls, 10.0 * i, 10.0 * i + 2, (x, 1.0), 0.0, 10, 3.0 * i, 0, (x, 0.0, 0.0),
                        votes={cls: 9.0, "cabinet": 1.0} if cls == "door" else {cls: 9.0}))
    b.flush()
    assert "door" in _nodes(b)
