"""Incremental map building from views of a tour (docs/model.md §16, docs/mapping.md).

    b = MapBuilder(objects, scenes)
    for frame ...:                                    # or b.add_view(View(...)) with views made elsewhere
        b.add_frame(t, detections, pose=(x, y, yaw))  # pose: odometry of the frame
    b.add_mark(mark)                                  # semloc.drivers.marks.RoomMark (optional)
    world = b.world()                                 # the map so far (semloc.core.WorldMap)

A *view* is what the pipeline's segmentation makes an observation step of
(semloc.pipeline.segment): a run of frames whose top detection has one class.
Its position is the median of the odometry-frame positions of that class's
detections in its frames (§16 "Locate"). Views are associated into
*instances* (nodes): same class, nearest within a gate that grows with the
distance driven since the instance was last seen (odometry drift), and the
sequence of instances visited gives the edges, their bearings and the rooms.
"""
from __future__ import annotations

import bisect
import copy
import math
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Optional, Sequence

import numpy as np

from semloc.core.maps import Edge, Node, Supernode, WorldMap
from semloc.core.model import wrap_angle
from semloc.core.scene import context_factor
from semloc.core.params import ParamTable, param
from semloc.mapping.posegraph import (ScaleEstimator, Stop, WallOdometry, close_loops, corrected, corrected_others,
                                      covisible_points, distinct, reassociate, rescaled, solve, wall_drift)
from semloc.errors import SemlocError
from semloc.pipeline.segment import (STAMP_TOL_S, FrameObs, PipelineConfig, ViewSegmenter, circular_mean,
                                     resultant_length)

__all__ = ["MapBuilder", "MappingConfig", "MappingError", "View", "WORLD_COUNTS", "locate"]


class MappingError(SemlocError, ValueError):
    """A tour or an input that cannot make a map; the message names it."""


@dataclass(frozen=True)
class MappingConfig(ParamTable):
    """How views become a map (docs/model.md §16). CLI: ``semloc map build --setting NAME=VALUE``."""

    _what = "mapping setting"

    gate: float = param(1.0, "a view joins an instance of its class within this distance (m) ...", "§16",
                        low=0.0, high=100.0)
    drift_gate: float = param(0.05, "... plus this much per metre driven since the instance was last seen "
                                    "(odometry drift)", "§16", low=0.0, high=10.0)
    max_gate: float = param(3.0, "the gate never grows beyond this (m)", "§16", low=0.0, high=100.0)
    min_frames: int = param(5, "an instance seen in fewer frames (all its views) is spurious and dropped", "§16",
                            low=1)
    min_view_frames: int = param(PipelineConfig().min_view_frames,
                                 "a view with fewer frames of its class is short: dropped, or pooled with the short "
                                 "views next to it (flicker) (map building's own; its default is the pipeline's)",
                                 "§16", low=1)
    max_rate_hz: float = param(5.0, "frames are taken at most this often (Hz; a faster camera's frames in between "
                                    "are skipped): the frame counts above (min_frames, min_view_frames, ...) were set "
                                    "on 5 Hz tours; 0: every frame", "§16", low=0.0, high=1000.0)
    max_range: float = param(8.0, "detections farther than this from the camera (m) are not located", "§16",
                             low=0.1, high=100.0)
    correct_drift: bool = param(True, "on a re-observation of an instance seen far back, shift later positions "
                                      "by the measured offset (translation only)", "§16")
    correct_after: float = param(5.0, "a re-observation corrects drift only when the robot drove at least this "
                                      "far (m) since the instance was last seen", "§16", low=0.0, high=1e6)
    correct_gain: float = param(0.5, "fraction of the measured offset applied per correction", "§16",
                                low=0.0, high=1.0)
    stop_m: float = param(0.6, "views one after the other within this distance (m) are one stop in front of "
                               "one object (its class: the one seen in most frames)", "§16", low=0.0, high=10.0)
    stop_gap_s: float = param(1.5, "... and at most this far apart in time (s)", "§16", low=0.0, high=3600.0)
    min_visit_s: float = param(0.5, "a stop that faces its object (within face_deg of the image centre) for less "
                                    "than this is a glimpse (a neighbour swept past while turning to another "
                                    "object): it supports its object but is no step of the tour's sequence (edges)",
                               "§16", low=0.0, high=3600.0)
    door_neighbour: bool = param(True, "rooms: a door reached straight from another door (out of one room, "
                                       "across a corridor) takes the room of the visit after it, not of the "
                                       "last object before it", "§16")
    face_deg: float = param(15.0, "a frame faces an object when its detection is within this angle (degrees) of "
                                  "the optical axis", "§16", low=0.0, high=90.0)
    pose_graph: bool = param(True, "when the map is made, correct drift by a pose graph with landmarks (robot pose at "
                                   "each stop, object positions; least squares), then re-associate", "§16")
    final_gate: float = param(1.0, "pose graph: after each solve, a stop joins an instance of its class within this "
                                   "distance (m) of it (the drift taken out, no growing gate), and two kept "
                                   "instances of a class this close are one", "§16", low=0.0, high=100.0)
    covisible: bool = param(True, "two detections of a class at least covisible_min_m apart in one frame are two "
                                  "objects: a stop does not join an instance when the other one seen beside it "
                                  "(or beside the instance's stops) lies nearer than the instance", "§16")
    covisible_min_m: float = param(0.5, "... this far apart (m; closer: one object detected twice)", "§16",
                                   low=0.0, high=10.0)
    covisible_frames: int = param(3, "... in at least this many frames of the stop (fewer: a false detection)",
                                  "§16", low=1, high=1000)
    beside: bool = param(True, "an instance seen in fewer than min_frames frames of its own views (a short stop the "
                               "detector missed or misread) also counts the frames in which it was detected beside "
                               "another object the robot faced, within beside_m of it", "§16")
    beside_m: float = param(0.5, "... this near (m)", "§16", low=0.0, high=10.0)
    beside_min_frames: int = param(3, "... when its own views have at least this many frames", "§16", low=1)
    bearings: str = param("turns", "an edge's bearing: \"turns\", the circular mean of the heading changes measured on "
                                   "its traversals (one or two views at each end); \"headings\", the difference "
                                   "of its two nodes' headings (each the mean over all of its stops) where both "
                                   "nodes are seen from one direction (heading_agree), the turns elsewhere",
                          "§16", choices=("turns", "headings"))
    heading_agree: float = param(0.9, "... a node is seen from one direction when the mean resultant length of its "
                                      "stops' headings is at least this (1: all equal; a door seen from both "
                                      "sides is near 0)", "§16", low=0.0, high=1.0)
    flicker: bool = param(True, "views shorter than min_view_frames one straight after the other at one place (a "
                                "detector flipping between two classes on one object) are pooled into one view, "
                                "of the class with the most summed class probability, when together they have "
                                "min_view_frames frames", "§16")
    context: bool = param(True, "a node whose frames were read as more than one class (doors apart) takes the "
                                "one its room's other objects make likelier (the co-occurrence of the "
                                "models, §7), when that one's summed class probability times the factor "
                                "is the larger: a kitchen's sink read as a whiteboard in its only stop",
                          "§16")
    door_passage: bool = param(True, "a node read as a door that the robot never drove through (its path, within "
                                     "door_pass_s of a stop in front of it, crosses the door's plane no farther "
                                     "than door_pass_m from it) is no door when its frames also read another "
                                     "class enough (door_unpassed_share): a cabinet against a wall read as a door",
                               "§16")
    door_pass_m: float = param(0.55, "... this far (m) beside the door's centre (half a doorway)", "§16",
                               low=0.0, high=10.0)
    door_pass_s: float = param(20.0, "... within this long (s) before or after a stop in front of it", "§16",
                               low=0.0, high=3600.0)
    door_unpassed_share: float = param(0.3, "... it takes the non-door class with the most summed class "
                                            "probability over its frames when that is more than this share of "
                                            "the door's (development tours: 0.19 at most on true doors, 0.67 "
                                            "on the cabinet)", "§16", low=0.0, high=1e6)
    pose_graph_iters: int = param(4, "pose-graph solve / re-associate rounds", "§16", low=1, high=20)
    loop_search: float = param(6.0, "pose graph: a run of stops the association took for new places is matched, as "
                                    "a constellation, onto the instances seen before within this shift (m): "
                                    "a revisit drift carried beyond the gate (0: off)", "§16", low=0.0, high=1000.0)
    loop_max_yaw: float = param(0.5, "... under a turn of at most this (rad)", "§16", low=0.0, high=3.2)
    scale_fit: bool = param(True, "pose graph: estimate each tour's odometry scale from depth (an object tracked "
                                  "while the robot drives seems to move when the scale is off) and divide the "
                                  "odometry by it before the solve", "§16")
    scale_face_deg: float = param(30.0, "... from detections within this angle (degrees) of the optical axis",
                                  "§16", low=0.0, high=90.0)
    scale_max: float = param(0.1, "... applied only within 1 ± this (an estimate beyond is not trusted)", "§16",
                             low=0.0, high=0.5)
    scale_min_motion: float = param(5.0, "... applied only with at least this much motion while tracking (Σ of "
                                         "squared displacements about each run's mean, m²)", "§16",
                                    low=0.0, high=1e6)
    odom_heading_rw: float = param(0.01, "pose graph: odometry heading error, random walk (rad/√s)", "§16",
                                   low=1e-6, high=10.0)
    odom_scale_err: float = param(0.02, "pose graph: odometry translation error per metre driven", "§16",
                                  low=1e-6, high=10.0)
    obs_sigma: float = param(0.15, "pose graph: error of a stop's object position from depth (m)", "§16",
                             low=1e-3, high=10.0)
    register_gate: float = param(1.0, "a later tour's instance is an inlier of a registration within this (m)",
                                 "§16", low=0.01, high=100.0)
    walls: bool = param(True, "pose graph: the direction of the walls in each frame's depth gives the robot's "
                               "heading modulo 90° (a building of right angles), which takes the odometry's "
                               "heading drift out", "§16")
    wall_sigma: float = param(0.1, "... error of a stop's wall heading (rad; with wall_odometry, 0.1 mapped the "
                                   "development tours of floor 0 better than 0.03)", "§16", low=1e-4, high=1.0)
    wall_gate: float = param(0.15, "... a stop's wall heading is used only within this (rad), plus three times the "
                                   "heading random walk since the last one used, of what the odometry predicts",
                             "§16", low=0.0, high=0.8)
    wall_vanishing: bool = param(True, "... where depth sees no wall (beyond its range: a long corridor), the "
                                       "colour image's straight edges give the walls' direction instead: their "
                                       "vanishing points on the horizon of the level camera", "§16")
    wall_odometry: bool = param(True, "with walls: while the tour is read, every frame's walls correct the "
                                      "odometry's heading error (a Kalman filter on its random walk) and each "
                                      "odometry step is turned by that estimate before it is added up, so "
                                      "the translation a drifting heading bent is straightened too", "§16")
    wall_smooth: bool = param(True, "... and when the map is made, the heading error is smoothed over the whole "
                                    "tour (the walls seen after a stretch without them count too) and the stops "
                                    "are moved onto that trajectory before the pose graph", "§16")
    wall_frame_sigma: float = param(0.012, "... error of one frame's walls against the odometry's heading (rad; "
                                           "the reported yaw's own noise included)", "§16", low=1e-4, high=1.0)
    wall_frame_gate: float = param(0.05, "... a frame's walls are used only within this (rad), plus three of the "
                                         "filter's standard deviations, of its estimate", "§16",
                                   low=0.0, high=0.8)
    wall_relock: int = param(5, "... this many frames in a row outside the gate that agree among themselves "
                                "(within twice it) reset the estimate to them (0: never)", "§16", low=0, high=1000)


@dataclass
class View:
    """One view (observation step) of a tour, located. ``position``: (x, y) in the odometry frame (None:
    no depth); ``heading``: robot yaw (rad) over the view; ``travelled``: odometry distance (m) driven before
    the view ended; ``tour``: which recording; ``pose``: the robot's odometry pose over the view (the pose
    graph needs it; views without it are not drift-corrected)."""

    cls: str
    t_start: float
    t_end: float
    position: Optional[tuple]
    heading: Optional[float]
    n_frames: int
    travelled: float = 0.0
    tour: int = 0
    pose: Optional[tuple] = None  # the robot's odometry pose (x, y, yaw) over the view (None: not known)
    facing: Optional[tuple] = None  # (first, last) time a frame faced the object (within face_deg); None: not known
    wall: Optional[float] = None  # the walls' direction in the odometry frame over the view, modulo π/2 (§16)
    others: tuple = ()  # points (odometry frame) where another object of its class was seen beside it (§16)
    beside: tuple = ()  # (cls, x, y) (odometry frame): its frames' other located detections (§16 "Seen beside")
    votes: Optional[dict] = None  # {cls: summed class probability of its frames' followed detections} (§16 "Flicker")
    seen: Optional[int] = None  # frames in which its class was the followed detection (None: not known)


class _FrameRecord(NamedTuple):
    """What a frame of the open view keeps until its view closes: ``located`` {cls: [xy]} (odometry frame),
    the odometry ``pose`` (None: none), ``facing`` {cls: t} of the classes it faces, ``wall``, the walls'
    direction in the odometry frame (mod π/2; None: not measured), and ``others`` {cls: [xy]}: where the
    frame saw another object of a class beside the one a view would follow (§16 "Co-visible objects")."""

    located: dict
    pose: Optional[tuple]
    facing: dict
    wall: Optional[float]
    others: dict = {}  # {cls: [xy]}: its other located detections of a class, apart from the followed one
    beside: tuple = ()  # (cls, x, y): its located detections other than the one a view follows
    followed: Optional[dict] = None  # {cls: probability} of the detection a view follows (None: none)


def locate(position, pose, cfg: MappingConfig = MappingConfig(), mount=None) -> Optional[tuple]:
    """docs/model.md §16: a detection's optical-frame point (x right, y down, z forward, m) to (x, y) in the
    odometry frame, given the robot's odometry ``pose`` (x, y, yaw) and the camera ``mount``
    (semloc.core.geometry.CameraMount; None: the default mount). None without depth or beyond ``max_range``."""
    from semloc.core.geometry import CameraMount, camera_to_world

    if position is None or pose is None:
        return None
    if not (0.0 < position[2] <= cfg.max_range):
        return None
    w = camera_to_world(np.asarray(position, dtype=float), pose, mount or CameraMount())
    return float(w[0]), float(w[1])


@dataclass
class _Instance:
    cls: str
    positions: list = field(default_factory=list)  # corrected positions of its views
    headings: list = field(default_factory=list)
    frames: int = 0
    views: int = 0
    last_travelled: float = 0.0
    first_t: float = 0.0
    tours: set = field(default_factory=set)
    others: list = field(default_factory=list)  # points where its stops saw another object of its class
    beside: list = field(default_factory=list)  # (cls, x, y): other detections its stops' frames located
    votes: dict = field(default_factory=dict)  # {cls: summed class probability} of its stops' frames (§16 "Room context")
    # (tour, t_start, t_end, xy, pose) of its door stops, on the tour's own odometry (§16 "Doors are passages")
    door_stops: list = field(default_factory=list)
    passed: bool = False  # driven through in a tour merged in (§16 "Doors are passages")

    def count(self, v: "View", door_class: str) -> None:
        """What view ``v`` adds besides its position and heading (the association's and the pose-graph solve's
        alike): its frames, its class votes, its tour and travel, and, for a door, its stop."""
        self.frames += v.n_frames
        self.views += 1
        self.votes = _summed([self.votes, v.votes])
        self.last_travelled = v.travelled
        self.tours.add(v.tour)
        if v.cls == door_class:
            self.door_stops.append((v.tour, v.t_start, v.t_end, v.position, v.pose))  # raw, for driven_through

    @property
    def position(self) -> Optional[tuple]:
        if not self.positions:
            return None
        a = np.array(self.positions)
        return float(np.median(a[:, 0])), float(np.median(a[:, 1]))


@dataclass
class _Visit:
    inst: int
    heading: Optional[float]
    t: float
    tour: int
    room: Optional[str] = None
    scene: Optional[str] = None
    seconds: float = math.inf  # how long the stop faced its object (its duration when that is not known)
    t_mid: float = math.nan  # the middle of the view: the time its room mark is looked up at


#: The pipeline's view settings that map building replaces with its own minimum in frames (§16 "Views and
#: stops"): setting them for map building would be silently ignored, so they are refused.
OWN_VIEW_MINIMUM = ("min_view_frames", "min_view_s")
#: Pipeline settings that act on the scene posteriors, which map building does not read: refused as well.
SCENE_ONLY = ("scene_context",)


def refuse_pipeline_min_view(pipeline_overrides, where: str, instead: str) -> None:
    """MappingError when ``pipeline_overrides`` (names of view-segmentation settings a user gave for map
    building) sets one that map building would silently ignore: the view minimum of :data:`OWN_VIEW_MINIMUM`
    (map building has its own, ``MappingConfig.min_view_frames``) or one of :data:`SCENE_ONLY`. ``where``: what
    precedes the name in the message (a flag and a space, or a parameter prefix); ``instead``: how to set
    mapping's own minimum."""
    why = {**{n: f"map building has its own min_view_frames (default {MappingConfig().min_view_frames}, "
                 f"docs/model.md §16); set {instead}" for n in OWN_VIEW_MINIMUM},
           **{n: "map building does not use the scene posteriors it acts on (docs/model.md §16); it is a setting "
                 "of localization" for n in SCENE_ONLY}}
    for name, reason in why.items():
        if name in (pipeline_overrides or ()):
            raise MappingError(f"{where}{name}: {reason}")


class MapBuilder:
    """Builds a map from views, incrementally (the ROS mapping node calls it while the robot drives;
    ``semloc map build`` calls it per recording). ``objects``/``scenes``: the vocabularies of the map made;
    ``door`` (if in ``objects``) makes door nodes, which split rooms without marks. ``cooccurrence``: the
    co-occurrence matrix P(O_c | ξ_k) of the models, shape (len(objects), K), rows in ``objects``' order
    (``Recognizer.Cm`` of a recognizer made ``for_world``), for §16 "Room context"; None: no room context."""

    def __init__(self, objects: Sequence[str], scenes: Sequence[str], config: Optional[MappingConfig] = None,
                 pipeline: PipelineConfig = PipelineConfig(), mount=None, door_class: str = "door",
                 cooccurrence=None):
        if not objects:
            raise MappingError("no object classes: give --objects or a --template map")
        if not scenes:
            raise MappingError("no scene names: give --scenes or a --template map")
        self.objects, self.scenes = list(objects), list(scenes)
        self.cfg = config or MappingConfig()
        self.mount = mount
        self.door_class = door_class
        self.cooccurrence = None
        if cooccurrence is not None:
            cm = np.asarray(cooccurrence, dtype=float)
            if cm.ndim != 2 or cm.shape[0] != len(self.objects) or not np.isfinite(cm).all() or (cm <= 0).any():
                raise MappingError(f"co-occurrence matrix of shape {cm.shape}: room context needs one positive row "
                                   f"per object class ({len(self.objects)})")
            self.cooccurrence = cm
        # the views of map building: the pipeline's rules, with mapping's own minimum length (§16), in frames
        # only (the pipeline's min_view_s plays no part); with ``flicker`` the segmenter keeps every view and
        # the builder applies min_view_frames (§16 "Flicker")
        self.segmenter = ViewSegmenter(pipeline.updated(
            {"min_view_frames": 1 if self.cfg.flicker else self.cfg.min_view_frames, "min_view_s": 0.0}),
            self.objects)
        self._short: list = []  # the short views of the current flicker run (§16 "Flicker")
        self._front: list = []  # ... of a run too short to pool, kept for the front of the next stop
        self.instances: list[_Instance] = []
        self.visits: list[_Visit] = []
        self.stops: list = []  # (stop view, its visit index, its instance) for the pose graph
        self.views: list[View] = []
        self.marks: list = []
        self.tour = 0
        self.correction = np.zeros(2)
        self.travelled = 0.0
        self._last_xy: Optional[tuple] = None
        self._frames: dict = {}  # seq -> _FrameRecord of the open view's frames
        self._track: dict = {}  # tour -> ([t], [x], [y]): the robot's path, on the odometry the views use
        self._stop: list = []  # the views of the current stop
        self.scale_est: dict = {}  # tour -> ScaleEstimator (§16 "Odometry scale")
        self.wall_odom: dict = {}  # tour -> posegraph.WallOdometry (§16 "Wall odometry")
        self.merged_wall_odom: list = []  # the WallOdometry of tours merged in (merge): for the summary only
        self.counts = {"frames": 0, "frames_no_pose": 0, "frames_with_detections": 0, "detections_located": 0,
                       "detections_unlocated": 0, "views": 0, "views_unlocated": 0, "views_relabelled": 0,
                       "corrections": 0, "frames_with_walls": 0, "frames_with_vanishing_walls": 0,
                       "views_short_dropped": 0, "views_pooled": 0, "views_short_joined": 0,
                       "nodes_context_relabelled": 0, "doors_not_passed": 0, "nodes_passage_relabelled": 0,
                       "frames_skipped": 0}
        self._last_taken: Optional[float] = None  # the stamp of this tour's last frame taken (max_rate_hz)

    # ------------------------------------------------------------------ input
    def add_mark(self, mark) -> None:
        """A room mark (``RoomMark``: t_start, t_end, room, scene); views are given the mark at their time."""
        if mark.scene is not None and mark.scene not in self.scenes:
            raise MappingError(f"room mark {mark.room!r} at {mark.t_start:g} s names scene {mark.scene!r}, "
                               f"which is not one of the map's scenes ({', '.join(self.scenes)})")
        self.marks.append(mark)
        self.marks.sort(key=lambda m: m.t_start)
        # a mark may arrive after views it covers have closed (a live node: the mark's topic lags the
        # detections'): the current tour's views from its start on take the mark in force at their middle
        for vis in self.visits:
            if vis.tour == self.tour and vis.t_mid >= mark.t_start:
                m = self.mark_at(vis.t_mid)
                vis.room, vis.scene = (m.room, m.scene) if m is not None else (None, None)

    def new_tour(self) -> None:
        """The next views come from another recording (another odometry frame): see :meth:`merge`."""
        self.flush()
        if self.tour in self.scale_est:
            self.scale_est[self.tour].end()
        self.tour += 1
        self.correction = np.zeros(2)
        self._last_xy = None
        self._last_taken = None

    def takes(self, t: float) -> bool:
        """Whether :meth:`add_frame` will use a frame stamped ``t`` (§16 "Frame rate"): with ``max_rate_hz`` > 0,
        only when at least 1/max_rate_hz (− 1 ms) has passed since the last frame taken in this tour, or the
        stamp went back. Callers may skip the recognition of a frame it will not take."""
        rate = self.cfg.max_rate_hz
        if rate <= 0 or self._last_taken is None or t < self._last_taken:
            return True
        return t - self._last_taken >= 1.0 / rate - STAMP_TOL_S

    def add_frame(self, t: float, detections, pose: Optional[tuple], seq: int = -1,
                  wall: Optional[float] = None, wall_source: str = "depth") -> list[View]:
        """One frame: its detections (semloc.core.Detection, the map's vocabulary, ``position`` in the
        optical frame) and the odometry pose (x, y, yaw) of its stamp; ``wall``: the direction of the walls in
        its depth image in the camera's horizontal frame (rad; semloc.perception.walls.wall_direction's
        ``angle``), None when not measured; ``wall_source``: ``"depth"``, or ``"vanishing"`` when it came from
        the colour image's vanishing points (semloc.perception.walls.frame_walls: it never relocks the wall
        odometry). Returns the views it completed."""
        if wall_source not in ("depth", "vanishing"):
            raise ValueError(f"wall_source: {wall_source!r} is neither 'depth' nor 'vanishing'")
        self.counts["frames"] += 1
        if not self.takes(float(t)):
            self.counts["frames_skipped"] += 1
            return []
        self._last_taken = float(t)
        if pose is None:
            self.counts["frames_no_pose"] += 1
        else:
            xy = (float(pose[0]), float(pose[1]))
            if self._last_xy is not None:
                self.travelled += math.hypot(xy[0] - self._last_xy[0], xy[1] - self._last_xy[1])
            self._last_xy = xy
        wall_odom = None
        if wall is not None and pose is not None and math.isfinite(wall):
            from semloc.perception.walls import wrap_quarter

            yaw = self.mount.yaw if self.mount is not None else 0.0
            wall_odom = wrap_quarter(float(pose[2]) + yaw + float(wall))
            self.counts["frames_with_walls"] += 1
            if wall_source == "vanishing":
                self.counts["frames_with_vanishing_walls"] += 1
        if pose is not None and self.cfg.walls and self.cfg.wall_odometry:
            # §16 "Wall odometry": the pose with the heading drift the walls measure taken out; everything
            # below (located objects, views, stops, the scale estimate) uses it
            wo = self.wall_odom.get(self.tour)
            if wo is None:
                wo = self.wall_odom[self.tour] = WallOdometry(self.cfg.odom_heading_rw, self.cfg.wall_frame_sigma,
                                                              self.cfg.wall_frame_gate, self.cfg.wall_relock)
            pose = wo.step(float(t), pose, wall_odom, relock=wall_source != "vanishing")
            if wall_odom is not None:  # (wrap_quarter was imported above, where wall_odom was made)
                wall_odom = wrap_quarter(wall_odom - wo.error)  # the walls in the corrected frame
        if pose is not None:
            tr = self._track.setdefault(self.tour, ([], [], []))
            tr[0].append(float(t)), tr[1].append(float(pose[0])), tr[2].append(float(pose[1]))
        dets = [d for d in detections if d.cls in self.segmenter.objects]
        if dets:
            self.counts["frames_with_detections"] += 1
        seq = self.counts["frames"] if seq is None or seq < 0 else int(seq)
        by_cls: dict = {}  # cls -> [(off-axis angle, odometry-frame xy, box)] of its located detections
        facing: dict = {}
        placed = []  # (detection, off-axis angle, odometry-frame xy or None)
        face = math.radians(self.cfg.face_deg)
        followed = self._faced(dets)
        beside = []
        for d in dets:
            off = _off_axis(d)
            if off <= face:
                facing[d.cls] = float(t)
            xy = locate(d.position, pose, self.cfg, self.mount)
            placed.append((d, off, xy))
            if xy is None:
                self.counts["detections_unlocated"] += 1
                continue
            self.counts["detections_located"] += 1
            by_cls.setdefault(d.cls, []).append((off, xy, d.bbox))
            if self.cfg.beside and d.p >= self.segmenter.cfg.min_detection_p and not any(d is f for f in followed):
                beside.append((d.cls, xy[0], xy[1]))
        if self.cfg.covisible:  # each class's detection nearest the optical axis first (the one a view follows)
            for lst in by_cls.values():
                lst.sort(key=lambda e: e[0])
        located = {c: [xy for _, xy, _ in lst] for c, lst in by_cls.items()}
        if pose is not None and self.cfg.scale_fit:
            self._track_scale(float(t), placed, pose)
        others = self._others(by_cls) if self.cfg.covisible else {}
        fd = followed[0] if followed else None
        self._frames[seq] = _FrameRecord(located, pose, facing, wall_odom, others, tuple(beside),
                                         None if fd is None else (fd.probs or {fd.cls: fd.p}))
        fo = FrameObs(float(t), seq, followed, None, None, None if pose is None else float(pose[2]), None)
        return self._views(self.segmenter.add(fo))

    def _others(self, by_cls: dict) -> dict:
        """§16 "Co-visible objects": per class with two or more located detections in the frame (``by_cls``:
        cls -> [(off-axis angle, xy, box)], nearest the optical axis first: the one a view follows), the
        positions of the others at least ``covisible_min_m`` from it whose image box is apart from its box
        (boxes that overlap or touch may be parts of one object)."""
        out = {}
        for c, lst in by_cls.items():
            if len(lst) < 2:
                continue
            _, f, fb = lst[0]
            far = [xy for _, xy, b in lst[1:] if math.hypot(xy[0] - f[0], xy[1] - f[1]) >= self.cfg.covisible_min_m
                   and _boxes_apart(fb, b)]
            if far:
                out[c] = far
        return out

    def _track_scale(self, t: float, placed, pose) -> None:
        """Feed the tour's odometry-scale estimate (§16 "Odometry scale") with the frame's ``placed``
        detections (detection, off-axis angle, located xy or None): per class, the one confident detection
        within ``scale_face_deg`` of the optical axis (two of a class in a frame: ambiguous, none)."""
        near = math.radians(self.cfg.scale_face_deg)
        by: dict = {}
        for d, off, xy in placed:
            if d.p >= self.segmenter.cfg.min_detection_p and off <= near:
                by.setdefault(d.cls, []).append(xy)
        points = {c: ((float(pose[0]), float(pose[1])), xys[0]) for c, xys in by.items()
                  if len(xys) == 1 and xys[0] is not None}
        self.scale_est.setdefault(self.tour, ScaleEstimator()).add(t, points)

    def scales(self) -> dict:
        """Per tour: the odometry scale the pose graph divides by (1.0 where not estimated or not trusted:
        ``scale_fit`` off, too little motion, beyond ``scale_max``) and the estimate's figures."""
        out = {}
        for tour, e in self.scale_est.items():
            k, sxx, n = e.scale()
            ok = self.cfg.scale_fit and sxx >= self.cfg.scale_min_motion and abs(k - 1.0) <= self.cfg.scale_max
            out[tour] = {"scale": k if ok else 1.0, "estimate": k, "motion_m2": sxx, "runs": n, "applied": ok}
        return out

    def _faced(self, dets) -> list:
        """The detection a view of the tour follows (§16 "Views and stops"): of those confident enough to open a
        view (the pipeline's ``min_detection_p``), the one nearest the optical axis (the object the robot faces;
        detections without depth count as farthest, then the most probable). A neighbour at the edge of the
        image, however confident, does not take the view from the object in front."""
        good = [d for d in dets if d.p >= self.segmenter.cfg.min_detection_p]
        return [min(good, key=lambda d: (_off_axis(d), -d.p))] if good else []

    def flush(self) -> list[View]:
        """End of the stream: the open view and stop are closed."""
        out = self._views(self.segmenter.flush())
        out += self._end_flicker()
        self._drop_front()
        self._close_stop()
        return out

    def _views(self, obs_list) -> list[View]:
        out = []
        for obs in obs_list:
            recs = [self._frames[s] for s in range(obs.seq_first, obs.seq_last + 1) if s in self._frames]
            if self.cfg.covisible:  # the object the view follows, not the others of its class beside it
                pts = [r.located[obs.cls][0] for r in recs if obs.cls in r.located]
            else:
                pts = [xy for r in recs for xy in r.located.get(obs.cls, [])]
            pos = None
            if pts:
                a = np.array(pts)
                pos = (float(np.median(a[:, 0])), float(np.median(a[:, 1])))
            poses = [r.pose for r in recs]
            faced = [r.facing[obs.cls] for r in recs if obs.cls in r.facing]
            walls = [r.wall for r in recs if r.wall is not None]
            others = tuple(xy for r in recs for xy in r.others.get(obs.cls, ()))
            beside = tuple(b for r in recs for b in r.beside)
            votes = _summed(r.followed for r in recs)
            v = View(obs.cls, obs.t_start, obs.t, pos, obs.heading, obs.n_frames, self.travelled, self.tour,
                     _median_pose([q for q in poses if q is not None]),
                     (min(faced), max(faced)) if faced else (math.nan, math.nan), _quarter_median(walls), others,
                     beside, votes, obs.n_seen)
            if self.cfg.flicker and obs.n_seen < self.cfg.min_view_frames:
                out += self._flicker(v)
                continue
            out += self._end_flicker()
            self.add_view(v)
            out.append(v)
        if obs_list:  # frames before the last closed view are no longer needed
            last = obs_list[-1].seq_last
            for s in [s for s in self._frames if s <= last]:
                del self._frames[s]
        if len(self._frames) > 4096:  # a long run without views: keep the recent frames only
            for s in sorted(self._frames)[:-1024]:
                del self._frames[s]
        return out

    def _flicker(self, v: View) -> list[View]:
        """A view shorter than ``min_view_frames`` (§16 "Flicker"): it continues the current run of short views
        when it starts within the pipeline's ``view_gap_s`` of the run's last view and lies within ``stop_m`` of its
        first; otherwise the run ends and a new one starts with it. Returns the views the run made."""
        out = []
        run = self._short
        gap = self.segmenter.cfg.view_gap_s + STAMP_TOL_S
        if run and not (v.tour == run[-1].tour and v.t_start - run[-1].t_end <= gap
                        and v.position is not None and run[0].position is not None
                        and math.hypot(v.position[0] - run[0].position[0], v.position[1] - run[0].position[1])
                        <= self.cfg.stop_m):
            out = self._end_flicker()
        self._short.append(v)
        return out

    def _end_flicker(self) -> list[View]:
        """End the run of short views: two or more with ``min_view_frames`` frames of their own classes between
        them are one view (its class: the largest sum of class probabilities over the run's frames, first in the
        map's order on a tie; its frames: all of the run's); anything less is dropped."""
        run, self._short = self._short, []
        if not run:
            return []
        if len(run) < 2 or sum(x.seen for x in run) < self.cfg.min_view_frames or run[0].position is None:
            # too short to pool: a view that continues the open stop joins it, the rest wait for the next stop
            for x in run:
                if self._stop and self._continues(self._stop[-1], x):
                    self._stop.append(x)
                    self.counts["views_short_joined"] += 1
                elif x.position is not None:
                    if self._front and not self._continues(self._front[-1], x):
                        self._drop_front()
                    self._front.append(x)
                else:
                    self.counts["views_short_dropped"] += 1
            return []
        votes = _summed(x.votes for x in run)
        rank = {c: k for k, c in enumerate(self.objects)}
        votes = {c: q for c, q in votes.items() if c in rank}  # classes the map lacks do not vote
        if not votes:  # ... none left: each view's frames vote for its own class
            for x in run:
                votes[x.cls] = votes.get(x.cls, 0.0) + float(x.seen)
        cls = max(votes, key=lambda c: (votes[c], -rank.get(c, len(rank))))
        a = np.array([x.position for x in run for _ in range(max(1, x.n_frames))])  # every view of a run has one
        mine = [x for x in run if x.cls == cls]
        span = _facing_span(run)
        v = View(cls, run[0].t_start, run[-1].t_end, (float(np.median(a[:, 0])), float(np.median(a[:, 1]))),
                 circular_mean([x.heading for x in run]), sum(x.n_frames for x in run), run[-1].travelled, run[-1].tour,
                 _median_pose([x.pose for x in run if x.pose is not None]),
                 span if span is not None else (math.nan, math.nan),
                 _quarter_median([x.wall for x in run if x.wall is not None]),
                 tuple(p for x in mine for p in x.others), tuple(b for x in run for b in x.beside), votes,
                 sum(x.n_frames for x in run))
        self.counts["views_pooled"] += 1
        self.add_view(v)
        return [v]

    def add_view(self, v: View) -> None:
        """One located view (§16 "Stops"): views one after the other at one place (within ``stop_m``, at most
        ``stop_gap_s`` apart) are one *stop* in front of one object, whose class is the one seen in most of
        their frames (a few frames of another class there are a misclassification); a stop is associated
        when the next one begins (or at :meth:`flush` / :meth:`world`)."""
        self.views.append(v)
        self.counts["views"] += 1
        if v.cls not in self.segmenter.objects:
            raise MappingError(f"view of class {v.cls!r}, which is not one of the map's objects "
                               f"({', '.join(self.objects)})")
        front, self._front = self._front, []
        if v.position is None:
            self.counts["views_unlocated"] += 1
            self.counts["views_short_dropped"] += len(front)
            return
        p = self._stop
        if p and self._continues(p[-1], v):
            p.append(v)
            self.counts["views_short_dropped"] += len(front)
            return
        self._close_stop()
        self._stop = [v]
        while front and self._continues(front[-1], self._stop[0]):  # short views just before it open the stop
            self._stop.insert(0, front.pop())
            self.counts["views_short_joined"] += 1
        self.counts["views_short_dropped"] += len(front)

    def _continues(self, a: View, b: View) -> bool:
        """Whether located view ``b`` continues the stop whose last view is ``a``: same tour, at most
        ``stop_gap_s`` after it ends, within ``stop_m`` of it (§16 "Stops")."""
        return (a.tour == b.tour and b.t_start - a.t_end <= self.cfg.stop_gap_s + STAMP_TOL_S
                and b.position is not None
                and math.hypot(b.position[0] - a.position[0], b.position[1] - a.position[1]) <= self.cfg.stop_m)

    def _drop_front(self) -> None:
        self.counts["views_short_dropped"] += len(self._front)
        self._front = []

    def _close_stop(self) -> Optional[int]:
        views, self._stop = self._stop, []
        if not views:
            return None
        frames: dict = {}
        for v in views:
            frames[v.cls] = frames.get(v.cls, 0) + v.n_frames
        cls = max(frames, key=lambda c: frames[c])  # first on a tie
        mine = [v for v in views if v.cls == cls]
        a = np.array([v.position for v in mine])
        if len(views) > len(mine):
            self.counts["views_relabelled"] += len(views) - len(mine)
        v = View(cls, views[0].t_start, views[-1].t_end, (float(np.median(a[:, 0])), float(np.median(a[:, 1]))),
                 circular_mean([x.heading for x in views]), frames[cls], views[-1].travelled, views[-1].tour,
                 _median_pose([x.pose for x in mine if x.pose is not None]) if all(x.pose is not None for x in mine)
                 else None, _facing_span(mine),
                 _quarter_median([x.wall for x in mine if x.wall is not None], [x.n_frames for x in mine
                                                                                if x.wall is not None]),
                 covisible_points([p for x in mine for p in x.others], 0.5 * self.cfg.covisible_min_m,
                                  self.cfg.covisible_frames), tuple(b for x in views for b in x.beside),
                 _summed([x.votes for x in views]))
        return self._associate_view(v)

    def _associate_view(self, v: View) -> int:
        """Associate one stop (§16 "Associate"); returns its instance index."""
        pos = np.array(v.position, dtype=float) + self.correction
        others = [tuple(np.asarray(o, dtype=float) + self.correction) for o in v.others] if self.cfg.covisible else []
        k = self._associate(v.cls, pos, v.travelled, v.tour, others)
        if k is None:
            self.instances.append(_Instance(v.cls, first_t=v.t_start))
            k = len(self.instances) - 1
        else:
            inst = self.instances[k]
            gap = v.travelled - inst.last_travelled
            if (self.cfg.correct_drift and gap >= self.cfg.correct_after and inst.tours == {v.tour}
                    and inst.frames >= self.cfg.min_frames and v.n_frames >= self.cfg.min_frames):
                # a confident re-observation (both the instance and this view are well seen)
                offset = np.array(inst.position) - pos
                self.correction = self.correction + self.cfg.correct_gain * offset
                pos = pos + self.cfg.correct_gain * offset
                self.counts["corrections"] += 1
        inst = self.instances[k]
        inst.positions.append((float(pos[0]), float(pos[1])))
        inst.others.extend((float(o[0]), float(o[1])) for o in others)
        inst.beside.extend((c, float(x + self.correction[0]), float(y + self.correction[1])) for c, x, y in v.beside)
        if v.heading is not None:
            inst.headings.append(float(v.heading))
        inst.count(v, self.door_class)
        mark = self.mark_at(0.5 * (v.t_start + v.t_end))
        faced = v.t_end - v.t_start if v.facing is None else (
            0.0 if math.isnan(v.facing[0]) else v.facing[1] - v.facing[0])
        self.visits.append(_Visit(k, v.heading, v.t_end, v.tour, None if mark is None else mark.room,
                                  None if mark is None else mark.scene, faced, 0.5 * (v.t_start + v.t_end)))
        self.stops.append((v, len(self.visits) - 1, k))
        return k

    def _associate(self, cls: str, pos: np.ndarray, travelled: float, tour: int, others=()) -> Optional[int]:
        best, best_d = None, math.inf
        for k, inst in enumerate(self.instances):
            if inst.cls != cls or inst.position is None:
                continue
            # the gate grows with the distance driven since last seen, for established instances only (a
            # few-frame instance is likely a false detection: it must not collect the noise of a whole tour)
            est = inst.frames >= self.cfg.min_frames
            gap = max(0.0, travelled - inst.last_travelled) if (tour in inst.tours and est) else 0.0
            g = min(self.cfg.gate + self.cfg.drift_gate * gap, self.cfg.max_gate)
            d = float(np.hypot(*(np.array(inst.position) - pos)))
            if d <= g and d < best_d and not (self.cfg.covisible and distinct(inst.position, pos, inst.others, others)):
                best, best_d = k, d
        return best

    def mark_at(self, t: float):
        """The room mark holding at time ``t`` (semloc.drivers.marks.mark_at), None outside marks; views before
        the first mark take it (docs/mapping.md: a tour is marked from its first room on)."""
        from semloc.drivers.marks import mark_at

        m = mark_at(self.marks, t)
        if m is None and self.marks and t < self.marks[0].t_start:
            m = self.marks[0]  # before the tour's first mark: the room the teleoperator was about to name
        return m if m is not None and m.room else None

    # ----------------------------------------------------------- several tours
    def merge(self, other: "MapBuilder") -> dict:
        """Register ``other`` (a later tour, its own odometry frame) onto this map (class-consistent rigid
        registration, §16 "Several tours") and merge its instances and visits. Returns the registration."""
        from semloc.mapping.register import register_points

        other.flush()
        other._apply_solution()
        self._apply_solution()
        mine = self._kept()
        theirs = other._kept()
        a = [(self.instances[k].cls, self.instances[k].position) for k in mine]
        b = [(other.instances[k].cls, other.instances[k].position) for k in theirs]
        reg = register_points(b, a, self.cfg.register_gate)
        R, t = reg["R"], reg["t"]
        yaw = math.atan2(R[1, 0], R[0, 0])
        tour = max([v.tour for v in self.visits] + [self.tour]) + 1
        remap: dict = {}
        for k in theirs:  # its own weak candidates stay out (each tour filters its noise first)
            inst = other.instances[k]
            pts = [tuple(R @ np.array(p) + t) for p in inst.positions]
            hs = [float(wrap_angle(h + yaw)) for h in inst.headings]
            oth = [tuple(R @ np.array(p) + t) for p in inst.others]
            bes = [(c, *map(float, R @ np.array((x, y)) + t)) for c, x, y in inst.beside]
            med = np.median(np.array(pts), axis=0) if pts else None
            j = self._associate(inst.cls, med, 0.0, tour, oth if self.cfg.covisible else ()) if med is not None \
                else None
            if j is None:
                self.instances.append(_Instance(inst.cls, first_t=inst.first_t))
                j = len(self.instances) - 1
            tgt = self.instances[j]
            tgt.positions += pts
            tgt.others += oth
            tgt.beside += bes
            tgt.headings += hs
            tgt.frames += inst.frames
            tgt.views += inst.views
            tgt.votes = _summed([tgt.votes, inst.votes])
            tgt.passed = tgt.passed or other.driven_through(inst)  # its stops' times are on the other's path
            tgt.tours.add(tour)
            remap[k] = j
        for vis in other.visits:
            if vis.inst not in remap:
                continue
            self.visits.append(replace(vis, inst=remap[vis.inst], tour=tour,
                                       heading=None if vis.heading is None else float(wrap_angle(vis.heading + yaw))))
        for key, n in other.counts.items():
            self.counts[key] = self.counts.get(key, 0) + n
        self.merged_wall_odom += list(other.wall_odom.values()) + other.merged_wall_odom
        self.views += other.views
        self.tour = tour
        reg["yaw"] = yaw
        return reg

    # ------------------------------------------------------------------ output
    def _kept(self) -> list[int]:
        """Instances in the map: seen in at least ``min_frames`` frames, and not at the place of an instance
        seen in more frames: of another class within ``stop_m`` (two objects do not stand that close: the
        weaker is a misclassification of the stronger), of its class within ``gate`` (one object found twice,
        e.g. first seen in too few frames to get the drift gate). Its visits go to the stronger (_sequences)."""
        seen = self._frames_seen()
        cand = [k for k, inst in enumerate(self.instances)
                if inst.position is not None and seen[k] >= self.cfg.min_frames]
        same = self.cfg.final_gate if self.cfg.pose_graph else self.cfg.gate
        self._alias = {}
        for k in sorted(cand, key=lambda k: -self.instances[k].frames):
            if k in self._alias:
                continue
            ik = self.instances[k]
            pk = np.array(ik.position)
            for j in cand:
                ij = self.instances[j]
                if j != k and j not in self._alias and ij.frames <= ik.frames \
                        and float(np.hypot(*(np.array(ij.position) - pk))) <= (
                            self.cfg.stop_m if ij.cls != ik.cls else same) \
                        and not (ij.cls == ik.cls and self.cfg.covisible
                                 and distinct(pk, ij.position, ik.others, ij.others)):
                    self._alias[j] = k
        kept = [k for k in cand if k not in self._alias]
        self._kept_beside = sum(1 for k in kept if self.instances[k].frames < self.cfg.min_frames)
        return kept

    def _frames_seen(self) -> list[int]:
        """Per instance, the frames it was seen in (§16 "Seen beside"): its views' frames; when fewer than
        ``min_frames`` but at least ``beside_min_frames``, plus the points where other instances' stops located a
        detection of its class beside the object they faced, within ``beside_m`` of it."""
        out = [inst.frames for inst in self.instances]
        weak = [k for k, inst in enumerate(self.instances) if self.cfg.beside and inst.position is not None
                and self.cfg.beside_min_frames <= inst.frames < self.cfg.min_frames]
        if not weak:
            return out
        pts: dict = {}  # cls -> ([x, y] list, [owner] list)
        for j, o in enumerate(self.instances):
            for c, x, y in o.beside:
                e = pts.setdefault(c, ([], []))
                e[0].append((x, y))
                e[1].append(j)
        arr = {c: (np.array(xy, dtype=float), np.array(own)) for c, (xy, own) in pts.items()}
        for k in weak:
            inst = self.instances[k]
            if inst.cls not in arr:
                continue
            xy, own = arr[inst.cls]
            d2 = ((xy - np.array(inst.position)) ** 2).sum(axis=1)
            out[k] += int(((d2 <= self.cfg.beside_m ** 2) & (own != k)).sum())
        return out

    def _sequences(self, kept: set) -> list[list[_Visit]]:
        """Per tour, the visits of kept instances with repeats of one instance collapsed."""
        tours: dict = {}
        alias = getattr(self, "_alias", {})
        for vis in self.visits:
            if vis.inst in alias:
                vis = replace(vis, inst=alias[vis.inst])
            if vis.inst not in kept or vis.seconds < self.cfg.min_visit_s - STAMP_TOL_S:
                continue  # a glimpse of a neighbour while facing another object is not a visit
            seq = tours.setdefault(vis.tour, [])
            if seq and seq[-1].inst == vis.inst:
                seq[-1] = replace(seq[-1], t=vis.t, heading=seq[-1].heading if vis.heading is None else vis.heading,
                                  room=seq[-1].room or vis.room, scene=seq[-1].scene or vis.scene)
                continue
            seq.append(vis)
        return [tours[k] for k in sorted(tours)]

    def _solved(self) -> Optional[tuple]:
        """(instances, visits) after the pose-graph drift correction (§16 "Drift: pose graph"): solve, place
        every stop's observation with its corrected pose, re-associate the stops, ``pose_graph_iters`` rounds.
        None when it does not apply (switched off, no stops, a stop without odometry pose, visits merged from
        another tour)."""
        if not self.cfg.pose_graph or not self.stops or len(self.stops) != len(self.visits) \
                or any(v.pose is None or v.position is None for v, _, _ in self.stops):
            return None
        stops = [self._stop_of(v) for v, _, _ in self.stops]
        if self.cfg.scale_fit:
            stops = rescaled(stops, {k: e["scale"] for k, e in self.scales().items()})
        assoc = [k for _, _, k in self.stops]
        weights = [v.n_frames for v, _, _ in self.stops]
        if self._smoothing():
            # the stops are on the smoothed wall odometry: associate them afresh there, with the plain gate,
            # rather than start the solve from the reading-time association (made on the causal poses, its gate
            # grown with the distance driven: in look-alike rooms it merges what the solve then bends to fit)
            own = [np.asarray(st.others, dtype=float).reshape(-1, 2) for st in stops] if self.cfg.covisible else None
            assoc = reassociate(stops, np.array([st.obs for st in stops], dtype=float), self.cfg.final_gate, weights,
                                own)
        def solved(assoc):
            P, _ = solve(stops, assoc, heading_rw=self.cfg.odom_heading_rw, scale_err=self.cfg.odom_scale_err,
                         obs_sigma=self.cfg.obs_sigma, wall_sigma=self.cfg.wall_sigma, wall_gate=self.cfg.wall_gate)
            return P, corrected(stops, P)

        P, Q = solved(assoc)
        for _ in range(self.cfg.pose_graph_iters):
            new = reassociate(stops, Q, self.cfg.final_gate, weights,
                              corrected_others(stops, P) if self.cfg.covisible else None)
            if self.cfg.loop_search > 0:
                new = close_loops(stops, Q, new, self.cfg.final_gate, self.cfg.loop_search, self.cfg.loop_max_yaw)
            if new == assoc:
                break
            assoc = new
            P, Q = solved(assoc)
        instances: dict = {}
        visits = list(self.visits)
        placed_others = corrected_others(stops, P)
        placed_beside = corrected_others(stops, P, [[(x, y) for _, x, y in st.beside] for st in stops])
        for i, (v, vi, _) in enumerate(self.stops):
            k = assoc[i]
            inst = instances.setdefault(k, _Instance(v.cls, first_t=v.t_start))
            inst.positions.append((float(Q[i, 0]), float(Q[i, 1])))
            inst.others.extend((float(o[0]), float(o[1])) for o in placed_others[i])
            inst.beside.extend((c, float(o[0]), float(o[1])) for (c, _, _), o in zip(stops[i].beside, placed_beside[i]))
            h = None if v.heading is None else float(wrap_angle(v.heading + P[i, 2] - v.pose[2]))
            if h is not None:
                inst.headings.append(h)
            inst.count(v, self.door_class)
            visits[vi] = replace(visits[vi], inst=k, heading=h)
        order = sorted(instances)
        index = {k: j for j, k in enumerate(order)}
        return [instances[k] for k in order], [replace(x, inst=index[x.inst]) for x in visits]

    def _smoothing(self) -> bool:
        """Whether the pose graph's stops are moved onto the smoothed wall odometry (§16 "Wall odometry")."""
        return bool(self.cfg.walls and self.cfg.wall_odometry and self.cfg.wall_smooth and self.wall_odom)

    def _stop_of(self, v: View):
        """The pose graph's stop of view ``v``; with ``wall_smooth``, its pose and object moved onto the tour's
        smoothed wall odometry (§16 "Wall odometry")."""
        t = 0.5 * (v.t_start + v.t_end)
        pose, xy, wall = v.pose, v.position, v.wall if self.cfg.walls else None
        others = v.others if self.cfg.covisible else ()
        beside = v.beside
        wo = self.wall_odom.get(v.tour)
        if wo is not None and self._smoothing():
            others = tuple(wo.resmoothed(t, pose, o)[1] for o in others)
            beside = tuple((c, *wo.resmoothed(t, pose, (x, y))[1]) for c, x, y in beside)
            pose, xy = wo.resmoothed(t, pose, xy)
            if wall is not None:
                wall = wo.smoothed_wall(v.t_start, v.t_end)
        return Stop(v.cls, pose, xy, t, v.travelled, v.tour, wall, others, beside)

    def _apply_solution(self) -> None:
        """Make the pose graph's correction the builder's state (before a merge: positions are final)."""
        self._end_flicker()
        self._drop_front()
        self._close_stop()
        sol = self._solved()
        if sol is not None:
            self.instances, self.visits = sol
        self.stops = []

    def world(self, name: Optional[str] = None) -> WorldMap:
        """The map so far (format 2: positions in the frame ``odom`` of the first tour), drift-corrected by the
        pose graph (§16). MappingError when no instance has been seen yet.

        The builder's stream is not changed: the open stop, run of short views and waiting short views are
        closed on a copy, so a map asked for while a stop is being faced (a live node publishing every second)
        does not split that stop or break up its flicker; the views of the open segmenter view are not in it
        (:meth:`flush` first for those)."""
        closed = self._closed()
        if closed is not self:
            try:
                return closed.world(name)
            finally:
                self._kept_beside = closed.nodes_seen_beside
                for key in WORLD_COUNTS:
                    self.counts[key] = closed.counts[key]
        sol = self._solved()
        if sol is None:
            return self._world(name)
        keep = self.instances, self.visits
        self.instances, self.visits = sol
        try:
            return self._world(name)
        finally:
            self.instances, self.visits = keep

    def _closed(self) -> "MapBuilder":
        """This builder when no stop, run of short views or waiting short view is open; else a copy with them
        closed (as at the end of the stream), the builder itself unchanged."""
        if not (self._short or self._front or self._stop):
            return self
        frames, self._frames = self._frames, {}  # the open view's frames: not needed to close the rest
        track, self._track = self._track, {}  # the paths: only read when closing, shared rather than copied
        try:
            closed = copy.deepcopy(self)
        finally:
            self._frames, self._track = frames, track
        closed._track = track
        closed._end_flicker()
        closed._drop_front()
        closed._close_stop()
        return closed

    def _world(self, name: Optional[str]) -> WorldMap:
        kept = self._kept()
        if not kept:
            raise MappingError(f"no object was located: {self._why_empty()}")
        ids = {k: n for n, k in enumerate(kept)}
        seqs = self._sequences(set(kept))
        # edges: consecutive instances of a tour, measured heading change a -> b
        turns: dict = {}
        for seq in seqs:
            for u, w in zip(seq, seq[1:]):
                a, b = ids[u.inst], ids[w.inst]
                d = None if (u.heading is None or w.heading is None) else float(wrap_angle(w.heading - u.heading))
                turns.setdefault((a, b), []).append(d)
        pairs = sorted({tuple(sorted(p)) for p in turns})
        heading = {ids[k]: _r(circular_mean(self.instances[k].headings)) for k in kept}
        one_way = {ids[k] for k in kept if self.cfg.bearings == "headings"
                   and resultant_length(self.instances[k].headings) >= self.cfg.heading_agree}
        edges = []
        for a, b in pairs:
            fwd = [d for d in turns.get((a, b), []) if d is not None]
            back = [d for d in turns.get((b, a), []) if d is not None]
            bearing, bearing_back = circular_mean(fwd), circular_mean(back)
            if a in one_way and b in one_way and heading[a] is not None and heading[b] is not None:
                # §16 "Bearings from headings": each heading averages every stop, a turn only its traversals'
                bearing = float(wrap_angle(heading[b] - heading[a]))
                bearing_back = -bearing
            if bearing is None and bearing_back is not None:
                bearing = -bearing_back  # one direction driven: the way back turns the other way
            elif bearing_back is None and bearing is not None:
                bearing_back = -bearing
            edges.append(Edge(a, b, _r(bearing), _r(bearing_back)))
        doors, own = self._passages(kept)
        rooms, scene_of = self._rooms(kept, ids, seqs, pairs, doors)
        classes = self._in_context(kept, ids, rooms, own)
        nodes = []
        for k in kept:
            inst = self.instances[k]
            kind = "door" if k in doors else "object"
            nodes.append(Node(ids[k], rooms[ids[k]], classes[k], kind, heading[ids[k]], None,
                              tuple(round(c, 3) + 0.0 for c in inst.position)))
        # a door that joins nothing (seen only at the end of a tour, or inside one room) is an ordinary node
        room_of = {n.id: n.supernode for n in nodes}
        joins = {n.id for n in nodes if n.kind == "door"
                 and any(room_of[e.a] != room_of[e.b] for e in edges if n.id in (e.a, e.b))}
        nodes = [replace(n, kind="object") if n.kind == "door" and n.id not in joins else n for n in nodes]
        order = []
        for n in nodes:
            if n.supernode not in order:
                order.append(n.supernode)
        sups = [Supernode(r, scene_of.get(r)) for r in order]
        return WorldMap(list(self.objects), list(self.scenes), sups, nodes, edges, name=name, frame="odom")

    def _passages(self, kept) -> tuple[set, dict]:
        """§16 "Doors are passages": (the kept instances that are doors, the class of every kept instance before
        room context). With ``door_passage`` on, a door-class instance the robot never drove through
        (:meth:`driven_through`) takes the non-door class with the largest summed class probability over its
        stops' frames (first in the map's objects on a tie) when that is more than ``door_unpassed_share`` times
        the door's, and is then no door; otherwise it keeps its class (a door it looked at and did not use)."""
        own = {k: self.instances[k].cls for k in kept}
        doors = {k for k in kept if own[k] == self.door_class}
        self.counts["doors_not_passed"] = self.counts["nodes_passage_relabelled"] = 0
        if not self.cfg.door_passage:
            return doors, own
        index = {c: j for j, c in enumerate(self.objects)}
        for k in sorted(doors):
            inst = self.instances[k]
            if self.driven_through(inst):
                continue
            self.counts["doors_not_passed"] += 1
            other = [c for c, q in inst.votes.items() if c != self.door_class and c in index
                     and q > self.cfg.door_unpassed_share * inst.votes.get(self.door_class, 0.0)]
            if other:
                own[k] = max(other, key=lambda c: (inst.votes[c], -index[c]))
                doors.discard(k)
                self.counts["nodes_passage_relabelled"] += 1
        return doors, own

    def driven_through(self, inst: "_Instance") -> bool:
        """Whether the robot drove through door-class instance ``inst`` (§16 "Doors are passages"): within
        ``door_pass_s`` before or after one of its stops, its path (the odometry the stop was located on)
        crosses the door's plane (through the door as that stop located it, facing the robot's position at the
        stop) no farther than ``door_pass_m`` from it. True when a stop's pose or its tour's path is not known
        (the door is taken as read)."""
        if inst.passed:
            return True
        w = self.cfg.door_pass_s + STAMP_TOL_S
        for tour, t0, t1, xy, pose in inst.door_stops:
            tr = self._track.get(tour)
            if pose is None or xy is None or tr is None:
                return True
            i0, i1 = bisect.bisect_left(tr[0], t0 - w), bisect.bisect_right(tr[0], t1 + w)
            if i1 - i0 < 2:
                continue
            n = np.array([xy[0] - pose[0], xy[1] - pose[1]])
            norm = float(np.hypot(*n))
            n = n / norm if norm > 1e-6 else np.array([math.cos(pose[2]), math.sin(pose[2])])
            dx, dy = np.asarray(tr[1][i0:i1]) - xy[0], np.asarray(tr[2][i0:i1]) - xy[1]
            ahead = dx * n[0] + dy * n[1]  # < 0: the side the robot faced it from
            side = dy * n[0] - dx * n[1]
            for i in np.flatnonzero((ahead[:-1] < 0) != (ahead[1:] < 0)):
                u = ahead[i] / (ahead[i] - ahead[i + 1])
                if abs(side[i] + u * (side[i + 1] - side[i])) <= self.cfg.door_pass_m:
                    return True
        return False

    def _in_context(self, kept, ids, rooms, own: dict) -> dict:
        """The class of every kept instance (§16 "Room context"): its own (``own``: after "Doors are passages"),
        unless ``context`` is on, the builder has a co-occurrence matrix, and another non-door class c its stops'
        frames were read as, which
        none of the other non-door objects of its room has, has
        votes(c)·f(c) > votes(own)·f(own) with f(c) > f(own), f the factor of :func:`context_factor` for the
        other non-door objects of its room (their own classes). Doors are never changed nor counted."""
        out = dict(own)
        self.counts["nodes_context_relabelled"] = 0
        if not self.cfg.context or self.cooccurrence is None:
            return out
        # a class never counted in any scene (one the models lack) has no context: no candidate, no other
        cm = self.cooccurrence
        index = {c: j for j, c in enumerate(self.objects)
                 if not np.allclose(cm[j], cm.min(axis=0), rtol=1e-12, atol=0.0)}
        members: dict = {}  # ``own``: the classes before context (``out`` changes as nodes are relabelled)
        for k in kept:
            if own[k] != self.door_class and own[k] in index:
                members.setdefault(rooms[ids[k]], []).append(k)
        for room, ks in members.items():
            for k in ks:
                inst = self.instances[k]
                others = [own[j] for j in ks if j != k]
                # a class the room already has is no candidate: the co-occurrence says whether a class is in a
                # scene, not how many (the kitchen's sink does not make its table a second sink)
                cand = [c for c, q in inst.votes.items() if q > 0 and c != own[k] and c != self.door_class
                        and c in index and c not in others]
                if not cand:
                    continue
                f = context_factor(self.cooccurrence, [index[c] for c in others])
                mine = inst.votes.get(own[k], 0.0) * f[index[own[k]]]
                best = max(cand, key=lambda c: (inst.votes[c] * f[index[c]], -index[c]))
                if f[index[best]] > f[index[own[k]]] and inst.votes[best] * f[index[best]] > mine:
                    out[k] = best
                    self.counts["nodes_context_relabelled"] += 1
        return out

    def _rooms(self, kept, ids, seqs, pairs, doors: set) -> tuple[dict, dict]:
        """Room of every node (§16 "Rooms"): the majority mark of its visits when marks are given, else the
        connected components of the edges between non-door nodes; a door belongs to the room it was first
        approached from."""
        n = len(kept)
        is_door = [k in doors for k in kept]  # doors: after §16 "Doors are passages"
        marked: dict = {}
        scene_of: dict = {}
        for seq in seqs:
            for vis in seq:
                if vis.room:
                    marked.setdefault(ids[vis.inst], []).append(vis.room)
                    if vis.scene and vis.room not in scene_of:
                        scene_of[vis.room] = vis.scene
        # a node seen only in glimpses (too short to be a visit, e.g. a neighbour in view while facing another
        # object) takes the marks of those glimpses
        alias = getattr(self, "_alias", {})
        glimpsed: dict = {}
        for vis in self.visits:
            k = alias.get(vis.inst, vis.inst)
            if vis.room and k in ids and ids[k] not in marked:
                glimpsed.setdefault(ids[k], []).append(vis.room)
        marked.update(glimpsed)
        parent = list(range(n))

        def find(i):
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        for a, b in pairs:
            if not is_door[a] and not is_door[b] and not (a in marked and b in marked):
                parent[find(a)] = find(b)
        # a node seen only in glimpses has no edge: it joins the room of the visit nearest in time to its first
        # glimpse (the one before on a tie; §16 "Rooms"; with marks it took its glimpses' marks above)
        linked = {i for p in pairs for i in p}
        first: dict = {}
        for vis in self.visits:
            k = alias.get(vis.inst, vis.inst)
            if k in ids and ids[k] not in linked and ids[k] not in marked and not is_door[ids[k]] \
                    and ids[k] not in first:
                first[ids[k]] = vis
        for i, g in first.items():
            near = [(abs(v.t - g.t), v.t > g.t, ids[v.inst]) for seq in seqs for v in seq
                    if v.tour == g.tour and ids[v.inst] != i and not is_door[ids[v.inst]]]
            if near:
                parent[find(i)] = find(min(near)[2])
        # doors: the room of the node visited just before the door's first visit (else just after)
        door_room: dict = {}
        for seq in seqs:
            for j, vis in enumerate(seq):
                d = ids[vis.inst]
                if not is_door[d] or d in door_room:
                    continue
                before = [ids[v.inst] for v in seq[:j] if not is_door[ids[v.inst]]]
                after = [ids[v.inst] for v in seq[j + 1:] if not is_door[ids[v.inst]]]
                prev = ids[seq[j - 1].inst] if j > 0 else None
                nxt = ids[seq[j + 1].inst] if j + 1 < len(seq) else None
                if self.cfg.door_neighbour and prev is not None and not is_door[prev]:
                    door_room[d] = prev
                elif self.cfg.door_neighbour and nxt is not None and not is_door[nxt]:
                    door_room[d] = nxt  # came from another door: the room it leads into
                elif before:
                    door_room[d] = before[-1]
                elif after:
                    door_room[d] = after[0]
        comp_name: dict = {}
        rooms: dict = {}
        for i in range(n):
            if i in marked:
                votes = marked[i]
                rooms[i] = max(dict.fromkeys(votes), key=votes.count)
        for i in range(n):
            if i in rooms:
                continue
            src = door_room.get(i, i) if is_door[i] else i
            if src in rooms:
                rooms[i] = rooms[src]
                continue
            r = find(src)
            if r not in comp_name:
                comp_name[r] = f"room{len(comp_name)}"
            rooms[i] = comp_name[r]
        return rooms, scene_of

    def _why_empty(self) -> str:
        c = self.counts
        if c["frames"] == 0:
            return "the tour has no frames"
        if c["frames_no_pose"] == c["frames"]:
            return f"none of its {c['frames']} frames has odometry (/odom)"
        if c["frames_with_detections"] == 0:
            return f"no detection in its {c['frames']} frames (is the detector right for this tour?)"
        if c["detections_located"] == 0:
            return (f"{c['detections_unlocated']} detection(s) but none with a depth position within "
                    f"{self.cfg.max_range:g} m")
        return f"{len(self.instances)} candidate object(s), each seen in fewer than {self.cfg.min_frames} frames"

    @property
    def nodes_seen_beside(self) -> int:
        """Of the nodes of the map last made (:meth:`world`), how many are there only because of the frames that
        saw them beside another object (§16 "Seen beside": fewer than ``min_frames`` frames of their own)."""
        return getattr(self, "_kept_beside", 0)

    def summary(self) -> dict:
        """What was found: counts of frames and views, and of the map's nodes per class, rooms, edges, doors."""
        b = self._closed()  # the figures of the map so far (world), the stream left as it is
        out = dict(b.counts)
        try:
            w = b.world()
        except MappingError:
            out.update(nodes=0, per_class={}, rooms=0, edges=0, doors=0, instances_dropped=len(b.instances))
            return out
        per: dict = {}
        for nd in w.nodes:
            per[nd.object] = per.get(nd.object, 0) + 1
        out.update({key: b.counts[key] for key in WORLD_COUNTS})  # of this world()
        out.update(nodes=w.N, per_class=per, rooms=w.M, edges=len(w.edges),
                   doors=sum(nd.kind == "door" for nd in w.nodes),
                   instances_dropped=len(b.instances) - w.N, tours=len({v.tour for v in b.visits}))
        out["nodes_seen_beside"] = b.nodes_seen_beside
        out["walls"] = b.walls_summary()
        return out

    def walls_summary(self) -> dict:
        """The wall headings of the pose graph (§16): on or off, the stops with a wall direction and those the
        unwrapping used (the rest disagreed with the odometry beyond the gate)."""
        stops = [Stop(v.cls, v.pose or (0.0, 0.0, 0.0), v.position or (0.0, 0.0), 0.5 * (v.t_start + v.t_end),
                      v.travelled, v.tour, v.wall) for v, _, _ in self.stops]
        used = wall_drift(stops, self.cfg.odom_heading_rw, self.cfg.wall_gate)
        wo = list(self.wall_odom.values()) + self.merged_wall_odom
        return {"on": bool(self.cfg.walls), "frames": self.counts["frames_with_walls"],
                "frames_vanishing": self.counts.get("frames_with_vanishing_walls", 0), "stops": len(stops),
                "stops_with_walls": sum(st.wall is not None for st in stops),
                "stops_used": sum(u is not None for u in used),
                "odometry": {"on": bool(self.cfg.walls and self.cfg.wall_odometry),
                             "frames_used": sum(w.used for w in wo), "frames_rejected": sum(w.rejected for w in wo),
                             "relocks": sum(w.relocks for w in wo)}}


# STAMP_TOL_S (the pipeline's, §11 "Equal times"): a duration compared with a setting is this much short of it
# before it counts as shorter (§16 "Edges"): a stop faced in 3 frames at 5 Hz spans 0.39999986 or 0.40000010 s
# by the float64 rounding of 1.7e9 s stamps


#: counts that each world() sets afresh (of the map it made), not summed over the stream
WORLD_COUNTS = ("nodes_context_relabelled", "doors_not_passed", "nodes_passage_relabelled")


def _summed(votes) -> dict:
    """The sum of class-probability dicts {cls: p}, by class (None adds nothing)."""
    out: dict = {}
    for d in votes:
        for c, q in (d or {}).items():
            out[c] = out.get(c, 0.0) + float(q)
    return out


def _r(x: Optional[float], nd: int = 4) -> Optional[float]:
    return None if x is None else round(float(x), nd) + 0.0  # never -0.0


def _boxes_apart(a, b) -> bool:
    """Whether two image boxes (x, y, w, h) are apart left to right (a gap between them); True when either is
    not known."""
    if a is None or b is None:
        return True
    return max(a[0], b[0]) - min(a[0] + a[2], b[0] + b[2]) > 0


def _off_axis(d) -> float:
    """|angle| (rad) of a detection's optical-frame position off the optical axis; inf without depth in front."""
    q = d.position
    return abs(math.atan2(q[0], q[2])) if q is not None and q[2] > 0 else math.inf


def _facing_span(views) -> Optional[tuple]:
    """The first and last facing time over ``views`` ((nan, nan): none faced; None: a view does not know)."""
    if any(v.facing is None for v in views):
        return None
    spans = [v.facing for v in views if not math.isnan(v.facing[0])]
    if not spans:
        return math.nan, math.nan
    return min(a for a, _ in spans), max(b for _, b in spans)


def _quarter_median(angles, weights=None) -> Optional[float]:
    """The central direction of angles taken modulo π/2 (the weighted median of each one's offset from their
    circular mean at period π/2), in [-π/4, π/4); None for none."""
    from semloc.perception.walls import wrap_quarter

    if not angles:
        return None
    a = np.asarray(angles, dtype=float)
    w = np.ones(len(a)) if weights is None else np.asarray(weights, dtype=float)
    m = math.atan2(float(np.sum(w * np.sin(4 * a))), float(np.sum(w * np.cos(4 * a)))) / 4
    d = wrap_quarter(a - m)
    order = np.argsort(d)
    c = np.cumsum(w[order])
    return float(wrap_quarter(m + d[order][int(np.searchsorted(c, 0.5 * c[-1]))]))


def _median_pose(poses) -> Optional[tuple]:
    """Median x, y and circular mean yaw of odometry poses (None for none)."""
    if not poses:
        return None
    a = np.array([p[:3] for p in poses], dtype=float)
    return float(np.median(a[:, 0])), float(np.median(a[:, 1])), float(circular_mean(list(a[:, 2])))
