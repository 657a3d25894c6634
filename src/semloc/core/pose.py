"""Metric pose from a topological posterior and back (docs/model.md §15).

With node positions in the map (``position: [x, y]`` in the map's ``frame``),
the node posterior P(s^G) becomes a metric pose with a covariance, the way
AMCL reports its particle cloud: :func:`metric_pose`. The other direction, a
metric pose with its covariance (RViz's "2D Pose Estimate", ``/initialpose``)
becomes a prior over the nodes: :func:`position_prior`. Room outlines for
drawing the map (RViz markers, the monitor) are :func:`room_outlines`.

Everything here works on arrays; a map without positions gives None.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from semloc.core.detection import ProbabilityError
from semloc.core.params import Params

__all__ = ["MetricPose", "convex_hull", "metric_pose", "pose_moments", "position_prior", "room_outlines"]

#: The variance of a heading that nothing is known about: that of a uniform angle on (−π, π].
YAW_UNKNOWN_VAR = math.pi ** 2 / 3.0


@dataclass(frozen=True)
class MetricPose:
    """The robot's metric pose in the map's frame (docs/model.md §15).

    ``yaw`` is None when no node with probability mass has a heading (then
    ``yaw_variance`` is :data:`YAW_UNKNOWN_VAR`)."""

    position: tuple  # (x, y) metres
    covariance: tuple  # ((σxx, σxy), (σxy, σyy)) m²
    yaw: Optional[float]  # rad, map frame
    yaw_variance: float  # rad²
    frame: str = "map"


def pose_moments(positions: np.ndarray, p: np.ndarray, headings: Optional[np.ndarray] = None,
                 estimate: str = "mean", sigma: float = 0.5, yaw_sigma: float = 0.2):
    """docs/model.md §15 on arrays: (mean (2,), covariance (2, 2), yaw or None, yaw variance).

    positions: (N, 2) node positions; p: the node posterior (N,), sums to 1;
    headings: (N,) node headings h_i in rad, NaN where a node has none;
    estimate: ``"mean"`` (the posterior mean) or ``"map"`` (the MAP node's
    position, first on a tie); sigma / yaw_sigma: the spread of the robot
    around a node it is at (m / rad).
    """
    x = np.asarray(positions, dtype=float)
    p = np.asarray(p, dtype=float)
    if x.ndim != 2 or x.shape[1] != 2 or p.shape != (x.shape[0],):
        raise ProbabilityError(f"metric pose: {p.shape} probabilities for positions of shape {x.shape}")
    k = int(np.argmax(p))
    mu = p @ x if estimate == "mean" else x[k].copy()
    d = x - mu
    cov = (d * p[:, None]).T @ d + (sigma ** 2) * np.eye(2)
    cov = 0.5 * (cov + cov.T)
    yaw, var = None, YAW_UNKNOWN_VAR
    if headings is not None:
        h = np.asarray(headings, dtype=float)
        has = np.isfinite(h)
        wh = float(p[has].sum())
        if wh > 0.0:
            c = complex(float(p[has] @ np.cos(h[has])), float(p[has] @ np.sin(h[has]))) / wh
            if estimate == "map" and has[k]:
                yaw = float(h[k])
                r = float(p[has] @ np.cos(h[has] - yaw)) / wh
            else:
                yaw = math.atan2(c.imag, c.real) if abs(c) > 0 else None
                r = abs(c)
            if yaw is not None and r > 0.0:
                var = min(-2.0 * math.log(min(r, 1.0)) + yaw_sigma ** 2, YAW_UNKNOWN_VAR)
    return mu, cov, yaw, var


def metric_pose(world, p_nodes: np.ndarray, params: Optional[Params] = None) -> Optional[MetricPose]:
    """docs/model.md §15: the metric pose of a node posterior over ``world`` (None without positions).

    The choice (``pose_estimate``) and the spreads (``pose_sigma``,
    ``yaw_sigma``) come from ``params`` (default: the map's)."""
    positions = world.positions()
    if positions is None:
        return None
    prm = params or world.params
    headings = np.array([math.nan if n.heading is None else n.heading for n in world.nodes], dtype=float)
    mu, cov, yaw, var = pose_moments(positions, p_nodes, headings, prm.pose_estimate, prm.pose_sigma,
                                     prm.yaw_sigma)
    return MetricPose((float(mu[0]), float(mu[1])), ((float(cov[0, 0]), float(cov[0, 1])),
                                                      (float(cov[1, 0]), float(cov[1, 1]))),
                      yaw, float(var), world.frame)


def position_prior(positions: np.ndarray, xy: Sequence[float], cov: Optional[np.ndarray] = None,
                   sigma: float = 0.5) -> np.ndarray:
    """docs/model.md §15: a prior over the nodes from a metric position with its covariance.

    P(s_i) ∝ exp(−½ (x_i − z)ᵀ (Σ_z + σ² I)⁻¹ (x_i − z)); with Σ_z + σ² I
    singular (σ = 0 and no covariance) all the mass goes to the nearest node
    (the first of equals). Raises ProbabilityError for a covariance that is
    not a finite symmetric positive semi-definite 2×2 matrix.
    """
    x = np.asarray(positions, dtype=float)
    z = np.asarray(xy, dtype=float)
    if z.shape != (2,) or not np.all(np.isfinite(z)):
        raise ProbabilityError(f"position prior: position {list(np.ravel(z))} is not two finite numbers")
    S = np.zeros((2, 2)) if cov is None else np.asarray(cov, dtype=float)
    if S.shape != (2, 2) or not np.all(np.isfinite(S)) or abs(S[0, 1] - S[1, 0]) > 1e-9 * (1 + abs(S).max()):
        raise ProbabilityError(f"position prior: covariance {S.tolist()} is not a finite symmetric 2x2 matrix")
    if np.linalg.eigvalsh(S).min() < -1e-12 * (1 + abs(S).max()):
        raise ProbabilityError(f"position prior: covariance {S.tolist()} is not positive semi-definite")
    S = S + (sigma ** 2) * np.eye(2)
    d = x - z
    p = np.zeros(x.shape[0])
    if np.linalg.det(S) <= 1e-18:
        p[int(np.argmin((d * d).sum(axis=1)))] = 1.0
        return p
    m = np.einsum("ni,ij,nj->n", d, np.linalg.inv(S), d)
    logw = -0.5 * (m - m.min())
    p = np.exp(logw)
    return p / p.sum()


# ------------------------------------------------------------ room outlines
def convex_hull(points: np.ndarray) -> np.ndarray:
    """The convex hull of 2-D points, counter-clockwise, without repeating the first
    (Andrew's monotone chain). Fewer than three distinct points are returned as they are."""
    pts = sorted(set(map(tuple, np.asarray(points, dtype=float).tolist())))
    if len(pts) < 3:
        return np.array(pts, dtype=float).reshape(-1, 2)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for q in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list = []
    for q in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def room_outlines(world, margin: float = 0.5) -> Optional[list]:
    """One closed outline per supernode (a (k, 2) polygon, counter-clockwise), for drawing.

    The map's ``extent`` rectangles when it has them; otherwise the convex
    hull of the supernode's node positions grown by ``margin`` metres (a room
    with one or two nodes gets a box around them). None without positions."""
    positions = world.positions()
    if positions is None:
        return None
    extents = world.extents() if hasattr(world, "extents") else None
    out = []
    for m in range(world.M):
        if extents is not None:
            x0, y0, x1, y1 = extents[m]
            out.append(np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float))
            continue
        pts = positions[world.node_supernode == m]
        hull = convex_hull(pts)
        if len(hull) < 3:  # a point or a segment: its bounding box, grown
            lo, hi = pts.min(axis=0) - margin, pts.max(axis=0) + margin
            out.append(np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]], dtype=float))
            continue
        c = hull.mean(axis=0)
        r = np.linalg.norm(hull - c, axis=1, keepdims=True)
        out.append(hull + (hull - c) / np.maximum(r, 1e-12) * margin)
    return out
