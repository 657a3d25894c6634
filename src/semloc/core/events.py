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
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from semloc.core.detection import Detection, ProbabilityError, check_distribution, check_probability
from semloc.core.errors import CoreError
from semloc.core.maps import WorldMap


class EventError(CoreError):
    """A bad event; ``field`` names the offending field (dotted path)."""

    def __init__(self, field: str, message: str):
        super().__init__(f"field '{field}': {message}")
        self.field = field


@dataclass
class Event:
    """One validated observation step: detections in the map's vocabulary,
    heading (rad) or None, scene P(ξ | O) over the map's scenes or None."""

    t: Optional[float]
    detections: list[Detection]
    heading: Optional[float]
    scene: Optional[np.ndarray]
    truth: Optional[dict]
    kidnap: bool = False


def _prob(v: Any, where: str) -> float:
    try:
        return check_probability(v, where)
    except ProbabilityError as exc:
        raise EventError(where, str(exc).split(": ", 1)[-1]) from None


def _distribution(d: Any, names, where: str, what: str) -> np.ndarray:
    if not isinstance(d, dict) or not d:
        raise EventError(where, f"must be a non-empty object {{{what}: probability}}")
    for name, v in d.items():
        if name not in names:
            raise EventError(f"{where}.{name}", f"unknown {what} {name!r}; the map's are {', '.join(names)}")
        _prob(v, f"{where}.{name}")
    try:
        return check_distribution(d, names, where, partial=True)
    except ProbabilityError as exc:
        raise EventError(where, str(exc).split(": ", 1)[-1]) from None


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
        if not isinstance(cls, str) or cls not in world.object_index:
            raise EventError(f"{where}.class", f"unknown class {cls!r}; the map's are {', '.join(world.objects)}")
        if "p" not in d:
            raise EventError(f"{where}.p", "missing")
        p = _prob(d["p"], f"{where}.p")
        probs = None
        if d.get("probs") is not None:
            vec = _distribution(d["probs"], world.objects, f"{where}.probs", "class")
            probs = {c: float(q) for c, q in zip(world.objects, vec) if q > 0}
        dets.append(Detection(cls, p, probs, source="events"))

    heading = obj.get("heading")
    if heading is not None and (isinstance(heading, bool) or not isinstance(heading, (int, float)) or not math.isfinite(heading)):
        raise EventError("heading", f"must be a number (radians), got {heading!r}")
    scene = obj.get("scene")
    scene_vec = _distribution(scene, world.scenes, "scene", "scene") if scene is not None else None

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
    kidnap = obj.get("kidnap", False)
    if not isinstance(kidnap, bool):  # "false" is a string, not false
        raise EventError("kidnap", f"must be true or false, got {kidnap!r}")
    return Event(float(t) if t is not None else None, dets, float(heading) if heading is not None else None,
                 scene_vec, truth, kidnap)
