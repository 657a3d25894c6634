"""The detection type every layer shares, and the one probability check (docs/model.md §4).

A :class:`Detection` is what any detector backend reports for one object in
one image, in the *map's* vocabulary (a backend's own labels are mapped
before, see docs/perception.md): a class name, its probability, optionally
the probability of every class, the box and the 3-D position. The core turns
it into the class-probability vector q of docs/model.md §4 with
:func:`class_vector`.

Probabilities are checked in one place, :func:`check_probability` and
:func:`check_distribution`, with one tolerance, :data:`SUM_TOL`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from semloc.core.errors import CoreError

__all__ = ["Detection", "ProbabilityError", "SUM_TOL", "check_distribution", "check_probability", "class_vector"]

#: A probability may exceed 1, and a distribution's sum may differ from 1, by this
#: much (rounding in detectors and in JSON); the value is then clipped / renormalized.
SUM_TOL = 1e-3


class ProbabilityError(CoreError):
    """A probability or a distribution that is not one; the message names it."""


def check_probability(v: Any, what: str) -> float:
    """``v`` as a probability in [0, 1]: a finite number, at most :data:`SUM_TOL` above 1 (then clipped)."""
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        raise ProbabilityError(f"{what}: a probability must be a number, got {_short(v)}")
    if isinstance(v, int) and abs(v) > 2:  # float() of a 400-digit integer overflows
        raise ProbabilityError(f"{what}: probability {_short(v)} is outside [0, 1]")
    f = float(v)
    if not math.isfinite(f):
        raise ProbabilityError(f"{what}: probability {f} is not finite")
    if f < 0.0 or f > 1.0 + SUM_TOL:
        raise ProbabilityError(f"{what}: probability {f:g} is outside [0, 1]")
    return min(f, 1.0)


def check_distribution(values, names: Sequence[str], what: str, *, partial: bool = False,
                       unknown: str = "error", require_sum: bool = True) -> np.ndarray:
    """A probability distribution over ``names`` as a vector in their order, summing to 1.

    ``values``: a mapping {name: probability} or a sequence of len(names)
    probabilities. Each value passes :func:`check_probability`.

    * ``partial``: a mapping may leave names out (they get 0);
    * ``unknown``: a mapping key not in ``names`` is an ``"error"`` or ``"ignore"``\\ d
      (a detector's class that the map does not use);
    * ``require_sum``: the values must sum to 1 within :data:`SUM_TOL`; else they
      are only renormalized (values over a sub-vocabulary).

    An all-zero distribution is always refused (it says nothing and would
    divide by zero). The result is renormalized to sum exactly 1.
    """
    n = len(names)
    vec = np.zeros(n)
    if isinstance(values, Mapping):
        if not values:
            raise ProbabilityError(f"{what}: empty distribution")
        index = {c: k for k, c in enumerate(names)}
        seen = 0
        for name, v in values.items():
            k = index.get(name)
            if k is None:
                if unknown == "ignore":
                    check_probability(v, f"{what}[{_short(name)}]")
                    continue
                raise ProbabilityError(f"{what}: unknown name {_short(name)}; known: {', '.join(names)}")
            vec[k] = check_probability(v, f"{what}[{name}]")
            seen += 1
        if not partial and seen != n and unknown == "error":
            missing = [c for c in names if c not in values]
            raise ProbabilityError(f"{what}: no probability for {', '.join(missing[:5])}")
    else:
        try:
            seq = list(values)
        except TypeError:
            raise ProbabilityError(f"{what}: expected {n} probabilities, got {_short(values)}") from None
        if len(seq) != n:
            raise ProbabilityError(f"{what}: expected {n} probabilities (one per name), got {len(seq)}")
        for k, v in enumerate(seq):
            vec[k] = check_probability(v, f"{what}[{names[k]}]")
    s = float(vec.sum())
    if s <= 0.0:
        raise ProbabilityError(f"{what}: all probabilities are 0")
    if require_sum and abs(s - 1.0) > SUM_TOL:
        raise ProbabilityError(f"{what}: probabilities sum to {s:.6g}, not 1 (tolerance {SUM_TOL:g})")
    return vec / s


def _short(v) -> str:
    from semloc.util import short_repr

    return short_repr(v, 40)


@dataclass(frozen=True)
class Detection:
    """One detected object (docs/model.md §4), the same type for every backend.

    cls: class name in the map's vocabulary; p: its probability;
    probs: probability of every class {name: p} given that the region is an
    object (optional: without it §4's top-class rule makes the vector);
    bbox: (x, y, w, h) pixels in the colour image; position: (x, y, z)
    metres in the camera optical frame (x right, y down, z forward), from
    depth, None without depth; source: the backend that made it ("svm",
    "onnx", "topic", "events", ...).
    """

    cls: str
    p: float
    probs: Optional[Mapping[str, float]] = None
    bbox: Optional[tuple] = None
    position: Optional[tuple] = None
    source: str = ""

    def checked(self, objects: Sequence[str], what: str = "detection", unknown: str = "error") -> "Detection":
        """This detection validated against the vocabulary ``objects``: a known class,
        a probability, ``probs`` a distribution over ``objects`` (keys of other
        classes ignored and the rest renormalized), finite box and position.
        Raises ProbabilityError naming the field; ``unknown="ignore"`` returns
        None for a class outside ``objects`` instead."""
        if not isinstance(self.cls, str) or not self.cls:
            raise ProbabilityError(f"{what}: class {_short(self.cls)} is not a name")
        if self.cls not in objects:
            if unknown == "ignore":
                return None
            raise ProbabilityError(f"{what}: unknown class {_short(self.cls)}; the map's are {', '.join(objects)}")
        p = check_probability(self.p, f"{what} ({self.cls}) p")
        probs = None
        if self.probs is not None:
            if not isinstance(self.probs, Mapping):
                raise ProbabilityError(f"{what} ({self.cls}) probs: must be a mapping {{class: probability}}")
            vec = check_distribution(self.probs, objects, f"{what} ({self.cls}) probs", partial=True,
                                     unknown="ignore", require_sum=False)
            probs = {c: float(q) for c, q in zip(objects, vec) if q > 0}
        bbox = _finite_tuple(self.bbox, 4, f"{what} ({self.cls}) bbox")
        position = _finite_tuple(self.position, 3, f"{what} ({self.cls}) position")
        return replace(self, p=p, probs=probs, bbox=bbox, position=position)


def _finite_tuple(v, n: int, what: str) -> Optional[tuple]:
    if v is None:
        return None
    if isinstance(v, (str, bytes, Mapping)) or isinstance(v, bool):
        raise ProbabilityError(f"{what}: expected {n} numbers, got {_short(v)}")
    try:
        t = tuple(float(x) for x in v)
    except (TypeError, ValueError, OverflowError):
        raise ProbabilityError(f"{what}: expected {n} numbers, got {_short(v)}") from None
    if len(t) != n or not all(math.isfinite(x) for x in t):
        raise ProbabilityError(f"{what}: expected {n} finite numbers, got {_short(v)}")
    return t


def class_vector(det: Detection, objects: Sequence[str]) -> np.ndarray:
    """docs/model.md §4: the class-probability vector q of one (checked) detection over
    ``objects``. With ``probs``: those values in ``objects`` order (renormalized);
    with only the top class c and its probability p: q(c) = p and
    (1 − p)/(C − 1) elsewhere."""
    C = len(objects)
    if det.probs:
        q = np.array([float(det.probs.get(c, 0.0)) for c in objects])
        s = q.sum()
        if s > 0:
            return q / s
    q = np.full(C, (1.0 - det.p) / (C - 1) if C > 1 else 0.0)
    q[list(objects).index(det.cls)] = det.p
    return q
