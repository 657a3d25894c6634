"""The external backends ``topic`` and ``events``: detections that arrive from elsewhere.

They do no image work. They exist so that the pipeline, the CLI and ROS name
the source of detections uniformly, and so that detections made by another
program go through the same class map and get the same completion as the
image backends (:meth:`ExternalDetector.adopt`): labels mapped to the map's
classes (unlisted ones dropped), ``probs`` over the detector's labels summed
into the map's classes, and a position from the depth image when a detection
has a box but no position. The scene model still runs on the images.

* ``topic``: a ROS ``semloc/DetectionArray`` topic (recognition_node ``~detections_in``);
* ``events``: a JSONL file, one line per frame::

      {"t": 12.5, "detections": [{"class": "chair", "p": 0.8, "bbox": [10, 20, 50, 80]}]}

  matched to a frame by ``stamp_ns``, else ``seq``, else ``t`` (within 1 ms);
  ``semloc replay --detections-out`` writes this format.
"""
from __future__ import annotations

import json
import math
from typing import Optional, Sequence

import numpy as np

from semloc.core.detection import Detection
from semloc.perception.detectors.base import Detector, intrinsics_tuple, position_from_depth
from semloc.perception.detectors.classmap import ClassMap
from semloc.perception.model_io import PerceptionError

__all__ = ["EventsDetector", "ExternalDetector", "TopicDetector", "read_frame_detections"]


class ExternalDetector(Detector):
    """Detections from elsewhere, mapped to the map's vocabulary (see the module doc)."""

    external = True

    def __init__(self, class_map: Optional[ClassMap] = None, classes: Optional[Sequence[str]] = None):
        self.class_map = class_map
        self._classes = list(classes) if classes is not None else (
            list(dict.fromkeys(class_map.mapping.values())) if class_map is not None else [])
        self.dropped = 0  # detections of labels that are neither mapped nor map classes

    def for_world(self, objects: Sequence[str], world: str = "the map") -> "ExternalDetector":
        new = object.__new__(type(self))
        new.__dict__.update(self.__dict__)
        if self.class_map is not None:
            new.class_map = self.class_map.for_world(objects, world)
            targets = set(new.class_map.mapping.values())
            new._classes = [c for c in objects if c in targets]
        else:
            new._classes = list(objects)
        return new

    def detect(self, color, depth=None, intrinsics=None, timings=None) -> list:
        raise PerceptionError(f"detector {self.name!r} takes its detections from elsewhere "
                              f"({'a DetectionArray topic' if self.name == 'topic' else 'an events file'}); "
                              f"it does not look at images")

    def _label(self, label: str) -> Optional[str]:
        if self.class_map is not None:
            return self.class_map.target(label)
        return label if label in self._classes else None

    def adopt(self, detections, depth: Optional[np.ndarray] = None, intrinsics=None) -> list:
        out = []
        K = None
        for d in detections:
            cls = self._label(d.cls)
            if cls is None or cls not in self._classes:
                self.dropped += 1
                continue
            p, probs = float(d.p), None
            if d.probs:
                acc: dict = {}
                for label, v in d.probs.items():
                    c = self._label(label)
                    if c in self._classes:
                        acc[c] = acc.get(c, 0.0) + float(v)
                s = sum(acc.values())
                if s > 0:
                    probs = {c: v / s for c, v in acc.items()}
                    if self.class_map is not None:  # many-to-one: the class's score is its labels' sum
                        p = min(1.0, sum(float(v) for label, v in d.probs.items() if self._label(label) == cls))
            pos = d.position
            if pos is None and d.bbox is not None and depth is not None:
                H, W = depth.shape[:2]
                if K is None:
                    K = intrinsics_tuple(intrinsics, W, H)
                pos = position_from_depth(depth, tuple(int(round(v)) for v in d.bbox), K)
            out.append(Detection(cls=cls, p=p, probs=probs, bbox=d.bbox, position=pos, source=self.name))
        return out

    def describe(self) -> dict:
        return {"detector": self.name, "classes": self.classes,
                "class_map": self.class_map.describe() if self.class_map is not None else None}


class TopicDetector(ExternalDetector):
    """Detections from a ROS DetectionArray topic (recognition_node ``~detector: topic``)."""

    name = "topic"


class EventsDetector(ExternalDetector):
    """Per-frame detections from a JSONL file (``semloc replay --detector events --events FILE``)."""

    name = "events"

    def __init__(self, path: str, class_map: Optional[ClassMap] = None, classes=None):
        super().__init__(class_map, classes)
        self.path = path
        self.by_stamp, self.by_seq, self.by_t, self.lines = read_frame_detections(path)
        self.matched = 0

    def detections_for(self, stamp_ns: Optional[int] = None, seq: Optional[int] = None,
                       t: Optional[float] = None) -> list:
        """The detections (detector labels) of the frame with this stamp, sequence number or time; [] if none."""
        hit = None
        if stamp_ns is not None:
            hit = self.by_stamp.get(int(stamp_ns))
        if hit is None and seq is not None:
            hit = self.by_seq.get(int(seq))
        if hit is None and t is not None and self.by_t:
            hit = self.by_t.get(int(round(float(t) * 1000)))
        if hit is not None:
            self.matched += 1
        return list(hit or [])

    def describe(self) -> dict:
        return {**super().describe(), "path": self.path, "lines": self.lines, "matched": self.matched}


def _det_from_json(d, where: str) -> Detection:
    if not isinstance(d, dict):
        raise PerceptionError(f"{where}: a detection is an object {{\"class\", \"p\", ...}}")
    cls, p = d.get("class"), d.get("p", 1.0)
    if not isinstance(cls, str) or not cls:
        raise PerceptionError(f"{where}.class: must be a label name, got {cls!r}")
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not (0.0 <= p <= 1.0 + 1e-3):
        raise PerceptionError(f"{where}.p: must be a probability, got {p!r}")
    probs = d.get("probs")
    if probs is not None and (not isinstance(probs, dict)
                              or not all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                                         and v >= 0 for v in probs.values())):
        raise PerceptionError(f"{where}.probs: must be an object {{label: probability}}")
    out = {}
    for key, n in (("bbox", 4), ("position", 3)):
        v = d.get(key)
        if v is not None:
            if (not isinstance(v, list) or len(v) != n
                    or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v)):
                raise PerceptionError(f"{where}.{key}: must be a list of {n} finite numbers")
            out[key] = tuple(float(x) for x in v)
    return Detection(cls=cls, p=min(float(p), 1.0), probs=probs, bbox=out.get("bbox"), position=out.get("position"),
                     source="events")


def read_frame_detections(path: str):
    """({stamp_ns: dets}, {seq: dets}, {t in ms: dets}, lines) of a per-frame detections JSONL file."""
    by_stamp, by_seq, by_t = {}, {}, {}
    lines = 0
    try:
        fh = open(path, encoding="utf-8")
    except OSError as exc:
        raise PerceptionError(f"detections file {path}: {exc.strerror}") from None
    with fh:
        for n, line in enumerate(fh, 1):
            if not line.strip():
                continue
            where = f"{path}, line {n}"
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise PerceptionError(f"{where}: not JSON ({exc.msg} at column {exc.colno})") from None
            if not isinstance(obj, dict) or not isinstance(obj.get("detections", []), list):
                raise PerceptionError(f"{where}: expected {{\"t\"|\"stamp_ns\"|\"seq\": ..., \"detections\": [...]}}")
            dets = [_det_from_json(d, f"{where}, detections[{k}]") for k, d in enumerate(obj.get("detections") or [])]
            keyed = False
            for key, table, conv in (("stamp_ns", by_stamp, int), ("seq", by_seq, int),
                                     ("t", by_t, lambda v: int(round(float(v) * 1000)))):
                v = obj.get(key)
                if v is None:
                    continue
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise PerceptionError(f"{where}.{key}: must be a number, got {v!r}")
                table[conv(v)] = dets
                keyed = True
            if not keyed:
                raise PerceptionError(f"{where}: no frame key: give \"stamp_ns\", \"seq\" or \"t\"")
            lines += 1
    return by_stamp, by_seq, by_t, lines
