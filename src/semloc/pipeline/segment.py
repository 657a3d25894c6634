"""From per-frame recognitions to observation steps.

The HMM of docs/model.md advances one node per *observation* (paper §III-A:
"observations ... are the objects perceived while the robot moves"), not per
camera frame: at 30 Hz a robot facing a chair for two seconds sees it sixty
times, and p_stay = 0.2 per step would make no sense per frame. The pipeline
therefore groups frames into *views*: a maximal run of frames whose most
confident detection has the same class, with gaps of at most ``view_gap_s``.
One view is one observation step; it is emitted when the view ends.

Policies (``PipelineConfig.step_policy``):

* ``view`` (default): as above.
* ``frame``: every frame with a detection or a scene posterior is a step
  (for detectors that already publish one message per observation).

All numbers are documented defaults (docs/pipeline.md), overridable.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np

from semloc.core.detection import Detection
from semloc.core.params import ParamTable, param

__all__ = ["FrameObs", "Observation", "PipelineConfig", "STAMP_TOL_S", "ViewSegmenter", "circular_mean",
           "resultant_length"]

#: s: two times this close are one instant when a duration is compared with a setting (docs/model.md §11
#: "Equal times"). A recording's stamps are ~1.7e9 s, where float64 rounds to 2.4e-7 s, so a gap of exactly
#: three frames at 10 Hz reads 0.29999995 or 0.30000019 s depending on the epoch; the tolerance makes a
#: recording's steps the same whatever its start time. Far below any frame period, far above the rounding.
STAMP_TOL_S = 1e-3


@dataclass(frozen=True)
class PipelineConfig(ParamTable):
    """How frames become observation steps (docs/model.md §11). ROS: ``~pipeline/NAME`` of
    localization_node; CLI: ``semloc replay --setting NAME=VALUE``."""

    _what = "pipeline setting"

    step_policy: str = param("view", '"view": one step per view of an object; "frame": one step per frame with a '
                                     "detection or a scene posterior", "§11", choices=("view", "frame"))
    min_detection_p: float = param(0.5, "detections below this confidence neither open nor extend a view", "§11",
                                   low=0.0, high=1.0)
    view_gap_s: float = param(0.3, "a view ends when its class has not been seen for longer than this (s)", "§11",
                              low=0.0, high=3600.0)
    min_view_frames: int = param(3, "a view seen in fewer frames is spurious and dropped", "§11", low=1)
    min_view_s: float = param(0.2, "a view whose class was seen over less than this time (s, first to last sighting) "
                                   "is spurious and dropped too; 0: min_view_frames alone decides", "§11", low=0.0,
                              high=3600.0)
    max_view_s: float = param(6.0, "a view is cut into a step when it has lasted this long (s)", "§11", low=1e-3,
                              high=3600.0)
    secondary_fraction: float = param(0.5, "another class seen in this fraction of a view's frames is a secondary "
                                           "detection of its step", "§11", low=0.0, high=1.0)
    scene_context: str = param("none", '"room": a step\'s P(ξ | O) also counts the objects of the views before it '
                                        'since the last door view (the co-occurrence of the models); "none": the '
                                        "step's own frames only (the paper)", "§11", choices=("none", "room"))


@dataclass
class FrameObs:
    """What one frame contributes: its checked detections (map vocabulary), its
    scene vectors over the map's scenes, heading, truth."""

    t: float
    seq: int
    dets: list  # [Detection], checked against the map
    p0: Optional[np.ndarray]
    scene: Optional[np.ndarray]
    heading: Optional[float]
    truth: Optional[dict]


@dataclass
class Observation:
    """One observation step: the aggregate of a view's frames."""

    t: float
    t_start: float
    seq_first: int
    seq_last: int
    n_frames: int
    cls: Optional[str]  # the view's class (None: a frame-policy step without detection)
    detections: list  # [Detection]: per class seen, mean p and probs, box/position of its last frame; view's class first
    p0: Optional[np.ndarray]
    scene: Optional[np.ndarray]
    heading: Optional[float]
    truth: Optional[dict]
    n_seen: int = 0  # frames in which its class was detected (the count min_view_frames is checked against)
    scene_view: Optional[np.ndarray] = None  # the view's own P(ξ | O) when scene_context changed ``scene``


def circular_mean(angles) -> Optional[float]:
    a = [x for x in angles if x is not None]
    if not a:
        return None
    return float(math.atan2(np.mean(np.sin(a)), np.mean(np.cos(a))))


def resultant_length(angles) -> float:
    """Mean resultant length of angles (rad), the length of the vector whose direction :func:`circular_mean`
    gives: 1 when all are equal, near 0 when they point every way; 0 for none."""
    a = [x for x in angles if x is not None]
    if not a:
        return 0.0
    return float(math.hypot(np.mean(np.sin(a)), np.mean(np.cos(a))))


def _majority_truth(truths: list) -> Optional[dict]:
    ts = [t for t in truths if t]
    if not ts:
        return None
    with_node = [t for t in ts if t.get("node") is not None]
    if not with_node:
        return ts[len(ts) // 2]
    counts: dict = {}
    for t in with_node:
        counts[str(t["node"])] = counts.get(str(t["node"]), 0) + 1
    best = max(counts.values())
    for t in with_node:  # the first node to reach the top count, in time order
        if counts[str(t["node"])] == best:
            return t
    return None


def _mean_vec(vs) -> Optional[np.ndarray]:
    vs = [v for v in vs if v is not None]
    if not vs:
        return None
    m = np.mean(vs, axis=0)
    s = m.sum()
    return m / s if s > 0 else None


class ViewSegmenter:
    """Feed frames with :meth:`add`; each call returns the observation steps
    that the frame completed (usually none, sometimes one). ``objects``: the
    map's class names (the order of the mean probability vectors)."""

    def __init__(self, config: PipelineConfig = PipelineConfig(), objects: Sequence[str] = ()):
        self.cfg = config
        self.objects = list(objects)
        self.frames: list[FrameObs] = []
        self.cls: Optional[str] = None
        self.last_seen: Optional[float] = None
        self.dropped_views = 0

    def reset(self) -> None:
        self.frames, self.cls, self.last_seen = [], None, None

    def top(self, fo: FrameObs) -> Optional[Detection]:
        good = [d for d in fo.dets if d.p >= self.cfg.min_detection_p]
        if not good:
            return None
        return good[int(np.argmax([d.p for d in good]))]  # first on a tie (docs/model.md §4)

    def add(self, fo: FrameObs) -> list[Observation]:
        if self.cfg.step_policy == "frame":
            if not fo.dets and fo.scene is None:
                return []
            self.frames = [fo]
            top = self.top(fo)
            self.cls = top.cls if top is not None else None
            return [self._emit(0 if top is None else 1)]
        out: list[Observation] = []
        top = self.top(fo)
        if (self.cls is not None and self.last_seen is not None
                and fo.t - self.last_seen > self.cfg.view_gap_s + STAMP_TOL_S):
            out += self._close()
        if top is None:
            if self.cls is not None:
                self.frames.append(fo)  # a frame inside a short gap still counts for scene and heading
            return out
        if self.cls is not None and top.cls != self.cls:
            out += self._close()
        if self.cls is None:
            self.cls, self.frames = top.cls, []
        self.frames.append(fo)
        self.last_seen = fo.t
        if fo.t - self.frames[0].t >= self.cfg.max_view_s - STAMP_TOL_S:
            out += self._close()
        return out

    def flush(self) -> list[Observation]:
        """End of stream: close the open view."""
        return self._close() if self.cls is not None else []

    def _seen(self, f: FrameObs) -> bool:
        return any(d.cls == self.cls for d in f.dets)

    def _close(self) -> list[Observation]:
        # trailing frames after the last sighting belong to the gap, not the view
        while self.frames and self.cls is not None and not self._seen(self.frames[-1]):
            self.frames.pop()
        sightings = [f.t for f in self.frames if self._seen(f)]
        seen = len(sightings)
        long_enough = seen >= self.cfg.min_view_frames and (
            self.cfg.min_view_s <= 0 or sightings[-1] - sightings[0] >= self.cfg.min_view_s - STAMP_TOL_S)
        obs = [self._emit(seen)] if long_enough else []
        if not obs and self.frames:
            self.dropped_views += 1
        self.frames, self.cls, self.last_seen = [], None, None
        return obs

    def _probs_vector(self, d: Detection) -> Optional[np.ndarray]:
        if not d.probs:
            return None
        return np.array([float(d.probs.get(c, 0.0)) for c in self.objects])

    def _emit(self, seen: int) -> Observation:
        fr = self.frames
        per_class: dict[str, list] = {}
        for f in fr:
            best: dict[str, Detection] = {}
            for d in f.dets:  # the most confident detection of each class in the frame
                if d.cls not in best or d.p > best[d.cls].p:
                    best[d.cls] = d
            for c, d in best.items():
                per_class.setdefault(c, []).append(d)
        rank = {c: k for k, c in enumerate(self.objects)}
        order = ([self.cls] if self.cls is not None else []) + sorted(
            (c for c in per_class if c != self.cls), key=lambda c: rank.get(c, len(rank)))
        dets = []
        n = len(fr)
        for c in order:
            ds = per_class.get(c, [])
            if not ds or (c != self.cls and len(ds) < self.cfg.secondary_fraction * n):
                continue
            mean = _mean_vec([self._probs_vector(d) for d in ds])
            probs = None if mean is None else {o: float(q) for o, q in zip(self.objects, mean) if q > 0}
            dets.append(replace(ds[-1], p=float(np.mean([d.p for d in ds])), probs=probs))
        return Observation(
            t=fr[-1].t, t_start=fr[0].t, seq_first=fr[0].seq, seq_last=fr[-1].seq, n_frames=n, cls=self.cls,
            detections=dets, p0=_mean_vec([f.p0 for f in fr]), scene=_mean_vec([f.scene for f in fr]),
            heading=circular_mean([f.heading for f in fr]), truth=_majority_truth([f.truth for f in fr]),
            n_seen=seen)
