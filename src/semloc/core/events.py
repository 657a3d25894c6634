"""Observation events (the ``semloc localize`` input) as validated filter inputs.

One event is one observation step::

    {"t": 0.5, "detections": [{"class": "chair", "p": 0.9, "probs": {"chair": 0.9, "table": 0.1}}],
     "heading": 1.2, "scene": {"laboratory": 0.7, "garage": 0.1, "classroom": 0.2},
     "truth": {"node": 3}}

``probs``, ``heading``, ``scene`` and ``truth`` are optional. This module
works on parsed dicts (:func:`parse_event`) and on the raw bytes of one line
(:func:`parse_event_line`: UTF-8, JSON, nesting and size checked, every
failure an :class:`EventError`); reading files is the caller's business.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np

from semloc.core.detection import Detection, ProbabilityError, check_distribution, check_probability
from semloc.core.errors import CoreError
from semloc.core.maps import WorldMap
from semloc.util import short_repr

#: Longest event line read (bytes); a longer one is a bad line.
MAX_LINE_BYTES = 1 << 20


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


def _finite(v) -> bool:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    if isinstance(v, int):
        return abs(v) < 2 ** 63
    return math.isfinite(v)


def decode_json_line(raw: bytes, field: str = "<json>", limit: int = MAX_LINE_BYTES) -> Any:
    """One JSON text from the bytes of a line; EventError naming the byte (column) on
    non-UTF-8, invalid JSON, nesting deeper than Python can parse or a number too long."""
    if len(raw) > limit:
        raise EventError(field, f"line of more than {limit} bytes (the limit)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise EventError(field, f"not UTF-8: byte 0x{raw[exc.start]:02x} at column {exc.start + 1}") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise EventError(field, f"invalid JSON: {exc.msg} at column {exc.colno}") from None
    except RecursionError:
        raise EventError(field, "invalid JSON: nested too deeply") from None
    except ValueError:  # the only other failure of json.loads: an integer of more than 4300 digits
        raise EventError(field, "invalid JSON: a number of thousands of digits") from None


def parse_event_line(raw: bytes, world: WorldMap) -> Event:
    """:func:`parse_event` of one line's bytes (see :func:`decode_json_line`)."""
    return parse_event(decode_json_line(raw), world)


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
            key = name if len(name) <= 40 else short_repr(name, 40)  # JSON keys are strings
            raise EventError(f"{where}.{key}", f"unknown {what} {short_repr(name)}; the map's are {', '.join(names)}")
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
    if t is not None and not _finite(t):
        raise EventError("t", f"must be a finite number of seconds, got {short_repr(t)}")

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
            raise EventError(f"{where}.class", f"unknown class {short_repr(cls)}; the map's are "
                                               f"{', '.join(world.objects)}")
        if "p" not in d:
            raise EventError(f"{where}.p", "missing")
        p = _prob(d["p"], f"{where}.p")
        probs = None
        if d.get("probs") is not None:
            vec = _distribution(d["probs"], world.objects, f"{where}.probs", "class")
            probs = {c: float(q) for c, q in zip(world.objects, vec) if q > 0}
        dets.append(Detection(cls, p, probs, source="events"))

    heading = obj.get("heading")
    if heading is not None and not _finite(heading):
        raise EventError("heading", f"must be a finite number (radians), got {short_repr(heading)}")
    scene = obj.get("scene")
    scene_vec = _distribution(scene, world.scenes, "scene", "scene") if scene is not None else None

    truth = obj.get("truth")
    if truth is not None:
        if not isinstance(truth, dict):
            raise EventError("truth", "must be an object like {\"node\": 3} or {\"supernode\": \"lab\"}")
        for key, finder in (("node", world.find_node), ("supernode", world.find_supernode)):
            if truth.get(key) is not None:
                v = truth[key]
                if isinstance(v, bool) or not (isinstance(v, str) or (isinstance(v, int) and abs(v) < 2 ** 63)):
                    raise EventError(f"truth.{key}", f"must be a {key} id (an integer or a string), got {short_repr(v)}")
                try:
                    finder(truth[key])
                except KeyError as exc:
                    raise EventError(f"truth.{key}", str(exc.args[0])) from None
    kidnap = obj.get("kidnap", False)
    if not isinstance(kidnap, bool):  # "false" is a string, not false
        raise EventError("kidnap", f"must be true or false, got {short_repr(kidnap)}")
    return Event(float(t) if t is not None else None, dets, float(heading) if heading is not None else None,
                 scene_vec, truth, kidnap)
