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
from dataclasses import dataclass, field, fields
from typing import Any, Optional

import numpy as np


@dataclass(frozen=True)
class PipelineConfig:
    step_policy: str = "view"  # "view" or "frame"
    min_detection_p: float = 0.5  # detections below this confidence do not open or extend a view
    view_gap_s: float = 0.3  # a view ends when its class has not been seen for this long
    min_view_frames: int = 3  # shorter views are spurious: dropped (no step)
    max_view_s: float = 6.0  # a longer view is cut into several steps (the robot stays: p_stay)
    secondary_fraction: float = 0.5  # another class seen in this fraction of a view's frames is a secondary detection

    def __post_init__(self):
        if self.step_policy not in ("view", "frame"):
            raise ValueError(f"step_policy {self.step_policy!r}: must be 'view' or 'frame'")
        for name in ("min_detection_p", "secondary_fraction"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"{name}={v}: must be in [0, 1]")
        if self.view_gap_s < 0 or self.max_view_s <= 0 or self.min_view_frames < 1:
            raise ValueError("view_gap_s >= 0, max_view_s > 0 and min_view_frames >= 1 are required")

    @classmethod
    def names(cls) -> list[str]:
        return [f.name for f in fields(cls)]

    def updated(self, overrides: Optional[dict]) -> "PipelineConfig":
        from dataclasses import replace

        if not overrides:
            return self
        unknown = sorted(set(overrides) - set(self.names()))
        if unknown:
            raise ValueError(f"unknown pipeline setting(s) {', '.join(unknown)}; known: {', '.join(self.names())}")
        return replace(self, **overrides)


@dataclass
class FrameObs:
    """What one frame contributes: its detections as class-index vectors over
    the map's classes, its scene vectors over the map's scenes, heading, truth."""

    t: float
    seq: int
    dets: list  # [(class index, p, probs vector, source detection)]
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
    cls: Optional[int]  # the view's class (None: a frame-policy step without detection)
    detections: list  # [(class index, p, probs vector, last source detection)], the view's class first
    p0: Optional[np.ndarray]
    scene: Optional[np.ndarray]
    heading: Optional[float]
    truth: Optional[dict]


def circular_mean(angles) -> Optional[float]:
    a = [x for x in angles if x is not None]
    if not a:
        return None
    return float(math.atan2(np.mean(np.sin(a)), np.mean(np.cos(a))))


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
    that the frame completed (usually none, sometimes one)."""

    def __init__(self, config: PipelineConfig = PipelineConfig()):
        self.cfg = config
        self.frames: list[FrameObs] = []
        self.cls: Optional[int] = None
        self.last_seen: Optional[float] = None
        self.dropped_views = 0

    def reset(self) -> None:
        self.frames, self.cls, self.last_seen = [], None, None

    def top(self, fo: FrameObs):
        good = [d for d in fo.dets if d[1] >= self.cfg.min_detection_p]
        if not good:
            return None
        return good[int(np.argmax([d[1] for d in good]))]  # first on a tie (docs/model.md §4)

    def add(self, fo: FrameObs) -> list[Observation]:
        if self.cfg.step_policy == "frame":
            if not fo.dets and fo.scene is None:
                return []
            self.frames = [fo]
            self.cls = self.top(fo)[0] if self.top(fo) else None
            return [self._emit()]
        out: list[Observation] = []
        top = self.top(fo)
        if self.cls is not None and self.last_seen is not None and fo.t - self.last_seen > self.cfg.view_gap_s:
            out += self._close()
        if top is None:
            if self.cls is not None:
                self.frames.append(fo)  # a frame inside a short gap still counts for scene and heading
            return out
        if self.cls is not None and top[0] != self.cls:
            out += self._close()
        if self.cls is None:
            self.cls, self.frames = top[0], []
        self.frames.append(fo)
        self.last_seen = fo.t
        if fo.t - self.frames[0].t >= self.cfg.max_view_s:
            out += self._close()
        return out

    def flush(self) -> list[Observation]:
        """End of stream: close the open view."""
        return self._close() if self.cls is not None else []

    def _close(self) -> list[Observation]:
        # trailing frames after the last sighting belong to the gap, not the view
        while self.frames and self.cls is not None and not any(d[0] == self.cls for d in self.frames[-1].dets):
            self.frames.pop()
        seen = sum(1 for f in self.frames if any(d[0] == self.cls for d in f.dets))
        obs = [self._emit()] if seen >= self.cfg.min_view_frames else []
        if not obs and self.frames:
            self.dropped_views += 1
        self.frames, self.cls, self.last_seen = [], None, None
        return obs

    def _emit(self) -> Observation:
        fr = self.frames
        per_class: dict[int, list] = {}
        for f in fr:
            best: dict[int, tuple] = {}
            for d in f.dets:
                if d[0] not in best or d[1] > best[d[0]][1]:
                    best[d[0]] = d
            for c, d in best.items():
                per_class.setdefault(c, []).append(d)
        dets = []
        order = ([self.cls] if self.cls is not None else []) + sorted(c for c in per_class if c != self.cls)
        n = len(fr)
        for c in order:
            ds = per_class.get(c, [])
            if not ds or (c != self.cls and len(ds) < self.cfg.secondary_fraction * n):
                continue
            probs = _mean_vec([d[2] for d in ds])
            p = float(np.mean([d[1] for d in ds]))
            dets.append((c, p, probs, ds[-1][3]))
        return Observation(
            t=fr[-1].t, t_start=fr[0].t, seq_first=fr[0].seq, seq_last=fr[-1].seq, n_frames=n, cls=self.cls,
            detections=dets, p0=_mean_vec([f.p0 for f in fr]), scene=_mean_vec([f.scene for f in fr]),
            heading=circular_mean([f.heading for f in fr]), truth=_majority_truth([f.truth for f in fr]))
