"""The direction of a room's walls from one depth image (docs/model.md §16 "Wall headings").

In a building of right angles every wall runs along one of two perpendicular directions, so the direction of
the walls in view gives the robot's heading modulo 90° — with no drift. Map building uses it to take the
odometry's heading drift out of long tours (semloc.mapping).

    w = wall_direction(depth_mm, intrinsics, boxes=[d.bbox for d in detections])
    if w is not None:
        manhattan = robot_yaw + mount.yaw + w.angle   # the same, modulo pi/2, at every stop of a right-angled building

Method: the pixel columns of a band of rows above the horizon (walls, not the floor; ``rows``), each
column's median depth back-projected to a point on the floor plane; the detections' boxes are left out
(objects are not walls). For each candidate direction (1° apart over 90°) the points are projected onto it
and onto its perpendicular; a wall is many points at one offset, so the direction whose two histograms
have the highest peaks wins; it is refined by a straight line fitted to the points of each of the two walls.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

__all__ = ["WallDirection", "frame_wall_angle", "wall_direction", "wrap_quarter"]


@dataclass(frozen=True)
class WallDirection:
    """``angle``: the walls' direction in the camera's horizontal frame (x along the optical axis, y to its
    left), radians in [-π/4, π/4) — a wall along x + angle or x + angle + π/2; ``support``: the fraction of
    the columns used that lie on the two dominant walls (within 2 bins); ``columns``: how many were used;
    ``length``: how far (m) the longer of the two runs in view."""

    angle: float
    support: float
    columns: int
    length: float


def wrap_quarter(a):
    """Angle(s) modulo π/2, in [-π/4, π/4) (scalar or array)."""
    q = math.pi / 2
    w = (np.asarray(a, dtype=float) + q / 2) % q - q / 2
    return float(w) if np.ndim(w) == 0 else w


def _peaks(P: np.ndarray, angles: np.ndarray, bin_m: float, width: int) -> np.ndarray:
    """For each angle a: the largest count of points within ``width`` bins along a, plus the same along
    a + π/2 (len(angles),)."""
    out = np.zeros(len(angles))
    kern = np.ones(width)
    for k, a in enumerate(angles):
        for b in (a, a + math.pi / 2):
            pr = P[:, 0] * math.cos(b) + P[:, 1] * math.sin(b)
            h = np.bincount(((pr - pr.min()) / bin_m).astype(np.int64))
            out[k] += np.convolve(h, kern, "valid").max() if len(h) >= width else h.sum()
    return out


def wall_direction(depth, intrinsics, boxes: Sequence = (), rows: tuple = (0.15, 0.5), min_columns: float = 0.2,
                   min_support: float = 0.7, min_length: float = 1.5, box_margin: int = 4,
                   bin_m: float = 0.12, vertical_tol: float = 0.03, max_gap: float = 0.15,
                   max_angle_err: float = 0.05, depth_step: float = 2.9e-3) -> Optional[WallDirection]:
    """The direction of the walls in one depth image, or None when too little wall is in view.

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        Depth along the optical axis: integer millimetres (uint16, as the Xtion gives it) or float metres;
        0 (or NaN) is no reading.
    intrinsics : CameraIntrinsics or (fx, fy, cx, cy)
        The depth camera's pinhole intrinsics at this image size.
    boxes : sequence of (x, y, w, h)
        Pixel boxes to leave out (the frame's detections: objects are not walls), each grown by
        ``box_margin`` pixels.
    rows : (float, float)
        The band of rows used, as fractions of H from the top (above the horizon: walls, not floor).
    min_columns : float
        The fraction of columns that must have a reading in at least 30 % of the band's rows, and be vertical
        (see ``vertical_tol``).
    min_support : float
        The fraction of those columns that must lie on the two dominant walls.
    min_length : float
        How long (m) the longer of the two walls found must run in view.
    box_margin : int
        Pixels each box is grown by.
    bin_m : float
        The histogram bin (m) of the direction search.
    vertical_tol : float
        A column is a vertical surface (a wall) when at least 30 % of the band's rows lie within this fraction
        of its median depth; only those rows count. A ceiling's depth changes down the column, and its column
        medians would line up as a false wall square to the optical axis.
    max_gap : float
        A wall is one unbroken run of columns: where more than this fraction of the columns (not counting
        boxed ones) lies between two of its points, it is split and its largest run kept.
    max_angle_err : float
        A wall counts only when its direction is fixed to about this (rad): the rms spread of its points
        across the fitted line, times √12, but at least ``depth_step``·Z², over its length.
    depth_step : float
        The sensor's depth step at range Z is ``depth_step``·Z² (m; a structured-light camera such as the
        Xtion resolves 1/8 px of disparity: Z²/(8·f·B) = 2.9e-3·Z² at VGA, 0.17 m at 7.7 m). Points of a far
        wall sit on one or two steps and look straight whatever its direction.

    Returns
    -------
    WallDirection or None
    """
    d = np.asarray(depth)
    if d.ndim != 2:
        raise ValueError(f"depth: expected an H x W image, got shape {d.shape}")
    fx, _, cx, _ = ((intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy) if hasattr(intrinsics, "fx")
                    else tuple(intrinsics))
    H, W = d.shape
    r0, r1 = int(rows[0] * H), max(int(rows[0] * H) + 1, int(rows[1] * H))
    z = d[r0:r1].astype(np.float32)
    if np.issubdtype(d.dtype, np.integer):
        z *= 1e-3
    z[~np.isfinite(z) | (z <= 0)] = np.nan
    boxed = np.zeros(W, bool)  # columns a box covers (a gap there is an object in front of the wall)
    for b in boxes:
        x, y, w, h = (int(round(v)) for v in b)
        ya, yb = max(0, y - box_margin - r0), min(r1 - r0, y + h + box_margin - r0)
        if yb > ya:
            z[ya:yb, max(0, x - box_margin):max(0, x + w + box_margin)] = np.nan
            boxed[max(0, x - box_margin):max(0, x + w + box_margin)] = True
    free = np.cumsum(~boxed)  # free[c]: columns not boxed up to c
    good = np.isfinite(z)
    ok = good.sum(axis=0) >= 0.3 * (r1 - r0)
    if ok.sum() < max(3, min_columns * W):
        return None
    u = np.flatnonzero(ok)
    Z = np.nanmedian(z[:, u], axis=0)
    # a wall is vertical: down a column its depth stays put; a ceiling's (or floor's) changes row by row, and
    # its column medians would line up as a false wall square to the optical axis
    near = np.abs(z[:, u] - Z) <= vertical_tol * Z
    vertical = near.sum(axis=0) >= 0.3 * (r1 - r0)
    if vertical.sum() < max(3, min_columns * W):
        return None
    u = u[vertical]
    Z = np.nanmedian(np.where(near[:, vertical], z[:, u], np.nan), axis=0)
    P = np.stack([Z, -(u - float(cx)) * Z / float(fx)], axis=1)  # floor plane: x forward, y left (m)
    coarse = np.deg2rad(np.arange(0.0, 90.0, 1.0))
    s = _peaks(P, coarse, bin_m, 2)
    a = float(coarse[int(np.argmax(s))])
    # refine: the points on each of the two walls found (within a band about the densest offset along the
    # direction), a straight line fitted to each (principal axis), the two combined modulo π/2 weighted by
    # points × length² (a longer wall fixes its direction better); twice, the band narrowed the second time
    for band in (bin_m, bin_m / 2):
        on = np.zeros(len(P), bool)
        longest, num, den = 0.0, 0.0, 0.0
        for b in (a, a + math.pi / 2):
            n = np.array([math.cos(b), math.sin(b)])
            pr = P @ n
            h = np.bincount(((pr - pr.min()) / band).astype(np.int64))
            k = int(np.argmax(np.convolve(h, np.ones(2), "full")[1:]))  # bins k and k+1
            lo = pr.min() + k * band
            inl = (pr >= lo) & (pr < lo + 2 * band)
            on |= inl
            # one wall is one unbroken run of columns: split where more than max_gap of the image's columns
            # (not boxed) lie between two of its points, keep the run with the most points
            idx = np.flatnonzero(inl)
            if len(idx) >= 2:
                cut = np.flatnonzero(np.diff(free[u[idx]]) > max_gap * W) + 1
                runs = np.split(idx, cut)
                idx = max(runs, key=len)
            if len(idx) < 5:
                continue
            Q = P[idx] - P[idx].mean(axis=0)
            along = Q @ np.array([-n[1], n[0]])
            length = float(along.max() - along.min())
            _, sv, vt = np.linalg.svd(Q, full_matrices=False)
            # how well the line's direction is fixed: the points' spread across it (depth noise and the
            # Xtion's depth steps, 0.17 m at 7.7 m) over its length; a short, far wall is left out
            zmid = float(np.mean(P[idx, 0]))
            across = max(sv[1] / math.sqrt(len(idx)) * math.sqrt(12.0), depth_step * zmid ** 2)
            if length <= 0 or across / length > max_angle_err:
                continue
            longest = max(longest, length)
            normal = math.atan2(vt[1, 1], vt[1, 0])  # the least-variance axis: the wall's normal
            off = wrap_quarter(normal - a)
            wgt = len(idx) * length ** 2
            num += wgt * off
            den += wgt
        if den > 0:
            a = a + num / den
    support = float(on.mean())
    if support < min_support or longest < min_length or den == 0:
        return None
    return WallDirection(wrap_quarter(a), support, int(len(P)), longest)


def frame_wall_angle(depth, intrinsics, detections) -> Optional[float]:
    """What map building takes from a frame (``semloc map build`` and the live mapping node alike): the walls'
    :attr:`WallDirection.angle` in ``depth`` with the boxes of ``detections`` (semloc.core.Detection) left
    out, or None when there is no depth or no wall direction."""
    if depth is None:
        return None
    w = wall_direction(depth, intrinsics, boxes=[d.bbox for d in detections if d.bbox is not None])
    return None if w is None else w.angle
