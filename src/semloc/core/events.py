"""Observation events (the ``semloc localize`` input) as validated filter inputs.

One event is one observation step::

    {"t": 0.5, "detections": [{"class": "chair", "p": 0.9, "probs": {"chair": 0.9, "table": 0.1}}],
     "heading": 1.2, "scene": {"laboratory": 0.7, "garage": 0.1, "classroom": 0.2},
     "truth": {"node": 3}}

``probs``, ``heading``, ``scene`` and ``truth`` are optional. This module
works on parsed dicts; reading files is the caller's business.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

from semloc.core.filter import Detection
from semloc.core.maps import WorldMap

SUM_TOL = 1e-3


class EventError(ValueError):
    """A bad event; ``field`` names the offending field (dotted path)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"field '{field}': {message}")
        self.field = field


@dataclass
class Event:
    t: float
    detections: list[Detection]
    heading: Optional[float]
    scene: Optional[np.ndarray]
    truth: Optional[dict]
    kidnap: bool = False
    raw_detections: list = field(default_factory=list)


def _prob(v: Any, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise EventError(where, f"a probability must be a number, got {v!r}")
    v = float(v)
    if math.isnan(v):
        raise EventError(where, "probability is NaN")
    if v < 0.0 or v > 1.0 + SUM_TOL:
        raise EventError(where, f"probability {v} is outside [0, 1]")
    return min(v, 1.0)


def _distribution(d: Any, index: dict, where: str, what: str) -> np.ndarray:
    if not isinstance(d, dict) or not d:
        raise EventError(where, f"must be a non-empty object {{{what}: probability}}")
    vec = np.zeros(len(index))
    for name, v in d.items():
        if name not in index:
            raise EventError(f"{where}.{name}", f"unknown {what} {name!r}; the map's are {', '.join(index)}")
        vec[index[name]] = _prob(v, f"{where}.{name}")
    s = vec.sum()
    if abs(s - 1.0) > SUM_TOL:
        raise EventError(where, f"probabilities sum to {s:.6g}, not 1 (tolerance {SUM_TOL})")
    return vec


def parse_event(obj: Any, world: WorldMap) -> Event:
    """Validate one event against the map; raises EventError naming the field."""
    if not isinstance(obj, dict):
        raise EventError("<event>", f"an event is a JSON object, got {type(obj).__name__}")
    t = obj.get("t", None)
    if t is not None and (isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t)):
        raise EventError("t", f"must be a finite number of seconds, got {t!r}")

    dets_in = obj.get("detections", [])
    if dets_in is None:
        dets_in = []
    if not isinstance(dets_in, list):
        raise EventError("detections", "must be a list")
    dets: list[Detection] = []
    for k, d in enumerate(dets_in):
        where = f"detections[{k}]"
        if not isinstance(d, dict):
            raise EventError(where, "a detection is an object with 'class' and 'p'")
        cls = d.get("class")
        if cls not in world.object_index:
            raise EventError(f"{where}.class", f"unknown class {cls!r}; the map's are {', '.join(world.objects)}")
        if "p" not in d:
            raise EventError(f"{where}.p", "missing")
        p = _prob(d["p"], f"{where}.p")
        probs = _distribution(d["probs"], world.object_index, f"{where}.probs", "class") if d.get("probs") is not None else None
        dets.append(Detection(world.object_index[cls], p, probs))

    heading = obj.get("heading")
    if heading is not None and (isinstance(heading, bool) or not isinstance(heading, (int, float)) or not math.isfinite(heading)):
        raise EventError("heading", f"must be a number (radians), got {heading!r}")
    scene = obj.get("scene")
    scene_vec = _distribution(scene, world.scene_index, "scene", "scene") if scene is not None else None

    truth = obj.get("truth")
    if truth is not None:
        if not isinstance(truth, dict):
            raise EventError("truth", "must be an object like {\"node\": 3} or {\"supernode\": \"lab\"}")
        for key, finder in (("node", world.find_node), ("supernode", world.find_supernode)):
            if truth.get(key) is not None:
                try:
                    finder(truth[key])
                except KeyError as exc:
                    raise EventError(f"truth.{key}", str(exc.args[0])) from None
    kidnap = bool(obj.get("kidnap", False))
    return Event(float(t) if t is not None else None, dets, float(heading) if heading is not None else None,
                 scene_vec, truth, kidnap, dets_in)
