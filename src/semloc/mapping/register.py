"""Class-consistent rigid registration of two labelled point sets in the plane (docs/model.md §16).

Used to put a later tour's instances onto the map so far (``MapBuilder.merge``) and to align a built map
with the true one before they are compared (``semloc map compare``): one code for both.
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

__all__ = ["fit_rigid", "register_points"]


def fit_rigid(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation R (2x2, det +1) and translation t with dst ≈ R·src + t (Kabsch)."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    if len(src) == 0:
        return np.eye(2), np.zeros(2)
    cs, cd = src.mean(0), dst.mean(0)
    if len(src) == 1:
        return np.eye(2), cd - cs
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    R = Vt.T @ D @ U.T
    return R, cd - R @ cs


def _nearest(R, t, S, Sc, T, Tc, gate):
    P = S @ R.T + t
    d = np.hypot(P[:, None, 0] - T[None, :, 0], P[:, None, 1] - T[None, :, 1])
    d[Sc[:, None] != Tc[None, :]] = np.inf
    j = np.argmin(d, axis=1)
    dj = d[np.arange(len(S)), j]
    return dj <= gate, j, dj


def register_points(src: Sequence[tuple], dst: Sequence[tuple], gate: float = 1.0,
                    max_pairs: int = 400) -> dict:
    """The rigid transform taking ``src`` [(class, (x, y))] onto ``dst`` under which most same-class points
    coincide: every pair of source points is hypothesised onto every pair of target points of the same
    classes and about the same separation; the hypothesis with the best soft score
    Σ max(0, 1 − (d/gate)²) over the source points (d: distance to the nearest target point of the class)
    wins and is refined by least squares on its inliers with a shrinking gate (ICP). Returns
    ``{"R", "t", "inliers", "rms", "score"}``; the identity when nothing agrees."""
    S = np.array([p for _, p in src], float).reshape(-1, 2)
    T = np.array([p for _, p in dst], float).reshape(-1, 2)
    Sc = np.array([c for c, _ in src], dtype=object)
    Tc = np.array([c for c, _ in dst], dtype=object)
    best = {"R": np.eye(2), "t": np.zeros(2), "inliers": 0, "rms": math.inf, "score": 0.0}
    if len(S) == 0 or len(T) == 0:
        return best

    def score(R, t, g=gate):
        ok, j, dj = _nearest(R, t, S, Sc, T, Tc, g)
        n = int(ok.sum())
        soft = float(np.sum(np.clip(1.0 - (dj[ok] / g) ** 2, 0.0, None))) if n else 0.0
        return soft, (float(np.sqrt(np.mean(dj[ok] ** 2))) if n else math.inf), ok, j

    def consider(R, t):
        soft, rms, ok, _ = score(R, t)
        if soft > best["score"]:
            best.update(R=R, t=t, score=soft, rms=rms, inliers=int(ok.sum()))

    consider(np.eye(2), np.zeros(2))
    spairs = [(i, k) for i in range(len(S)) for k in range(i + 1, len(S))]
    spairs.sort(key=lambda p: -np.hypot(*(S[p[0]] - S[p[1]])))  # long baselines fix the rotation best
    for i, k in spairs[:max_pairs]:
        ds = np.hypot(*(S[i] - S[k]))
        for a in np.flatnonzero(Tc == Sc[i]):
            for b in np.flatnonzero(Tc == Sc[k]):
                if b == a or abs(np.hypot(*(T[a] - T[b])) - ds) > 2 * gate:
                    continue
                consider(*fit_rigid(S[[i, k]], T[[a, b]]))
    for g in (gate, gate, 0.5 * gate, 0.5 * gate):
        _, _, ok, j = score(best["R"], best["t"], g)
        if ok.sum() < 2:
            break
        consider(*fit_rigid(S[ok], T[j[ok]]))
    return best
