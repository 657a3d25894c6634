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

Where the walls are beyond the depth camera's range (a long corridor: the band above the horizon reads
nothing) the colour image still shows them: :func:`vanishing_direction` finds the same angle from the
image's straight edges (the floor–wall and ceiling–wall lines, skirtings, door frames, ceiling lights), which
in a building of right angles run towards one of two vanishing points on the horizon of a level camera.
:func:`frame_walls` (what map building calls per frame) uses it when depth gives no direction.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np

from semloc.core.geometry import _intr

__all__ = ["VanishingDirection", "WallDirection", "frame_wall_angle", "frame_walls", "vanishing_direction",
           "wall_direction", "wrap_quarter"]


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
    fx, _, cx, _ = _intr(intrinsics)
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


@dataclass(frozen=True)
class VanishingDirection:
    """``angle``: the walls' direction in the camera's horizontal frame, as :attr:`WallDirection.angle`
    (radians in [-π/4, π/4)); ``support``: the fraction of the line segments' length that runs towards one of
    its two vanishing points; ``segments``: how many segments do; ``used``: how many segments were voted."""

    angle: float
    support: float
    segments: int
    used: int


_LSD = None


def _segments(gray: np.ndarray) -> np.ndarray:
    """The image's straight line segments (OpenCV's LSD line segment detector): (N, 4) x1, y1, x2, y2."""
    global _LSD
    import cv2

    if _LSD is None:
        _LSD = cv2.createLineSegmentDetector()
    s = _LSD.detect(gray)[0]
    return np.zeros((0, 4)) if s is None else s.reshape(-1, 4).astype(float)


def _vp_weights(angles, mid: np.ndarray, unit: np.ndarray, fx: float, cx: float, cy: float,
                tol: float) -> np.ndarray:
    """Per candidate angle a and segment, how well the segment runs towards the vanishing point of direction
    a or of a + π/2 (both horizontal, camera level): 1 − (sin of the angle off / sin ``tol``)², at least 0
    (len(angles), N)."""
    angles = np.asarray(angles, dtype=float).reshape(-1)
    out = np.zeros((len(angles), len(mid)))
    st = math.sin(tol)
    for b in (angles, angles + math.pi / 2):
        # a horizontal direction at angle b to the left of the optical axis is, in the optical frame (x right,
        # y down, z forward), (−sin b, 0, cos b); its vanishing point is K·d (homogeneous: at infinity when
        # the direction is parallel to the image)
        c, s = np.cos(b)[:, None], np.sin(b)[:, None]
        tx = (cx * c - fx * s) - mid[None, :, 0] * c
        ty = cy * c - mid[None, :, 1] * c
        norm = np.maximum(np.hypot(tx, ty), 1e-12)
        off = np.abs(unit[None, :, 0] * ty - unit[None, :, 1] * tx) / norm
        out = np.maximum(out, np.clip(1.0 - (off / st) ** 2, 0.0, None))
    return out


def vanishing_direction(image, intrinsics, boxes: Sequence = (), min_length: float = 0.05,
                        tol_deg: float = 1.5, vertical_deg: float = 15.0, horizon_px: float = 4.0,
                        min_segments: int = 3, min_support: float = 0.3) -> Optional[VanishingDirection]:
    """The direction of the walls from the straight edges of one image of a level camera, or None.

    Every horizontal edge of a building of right angles (floor–wall and ceiling–wall lines, skirtings, door
    and window frames, ceiling lights) runs along one of two perpendicular directions; in the image of a
    level camera it points at one of their two vanishing points, both on the horizon row ``cy``. For each
    candidate angle (0.5° apart over 90°, then 0.05° within 1° of the best) the segments are scored by how
    well they point at the nearer of the two (within ``tol_deg``), weighted by length; the best wins.

    Parameters
    ----------
    image : ndarray, shape (H, W) or (H, W, 3)
        Grey or colour (RGB or BGR: only edges count), uint8.
    intrinsics : CameraIntrinsics or (fx, fy, cx, cy)
        The camera's pinhole intrinsics at this image size. The optical axis must be horizontal (the mount
        has no pitch or roll, semloc.core.geometry.CameraMount).
    boxes : sequence of (x, y, w, h)
        Pixel boxes whose segments are left out (the frame's detections: an object's edges need not run
        along the walls).
    min_length : float
        Segments shorter than this fraction of the image width are left out.
    tol_deg : float
        How far (degrees) a segment may point off a vanishing point and still count.
    vertical_deg : float
        Segments within this of vertical (vertical edges, which say nothing of the heading) are left out.
    horizon_px : float
        A segment whose both ends lie within this of the horizon row points at every candidate: left out.
    min_segments : int
        At least this many segments must be voted, and this many must run towards the winner.
    min_support : float
        The fraction of the voted segments' length that must run towards the winner.

    Returns
    -------
    VanishingDirection or None
    """
    img = np.asarray(image)
    if img.ndim not in (2, 3):
        raise ValueError(f"image: expected an H x W or H x W x 3 image, got shape {img.shape}")
    fx, _, cx, cy = _intr(intrinsics)
    if img.ndim == 3:
        import cv2

        img = cv2.cvtColor(np.ascontiguousarray(img[..., :3]), cv2.COLOR_RGB2GRAY)
    if img.dtype != np.uint8:
        img = np.clip(img, 0, 255).astype(np.uint8)
    W = img.shape[1]
    S = _segments(np.ascontiguousarray(img))
    p, q = S[:, :2], S[:, 2:]
    d = q - p
    length = np.hypot(d[:, 0], d[:, 1])
    mid = 0.5 * (p + q)
    keep = length >= min_length * W
    keep &= np.degrees(np.arctan2(np.abs(d[:, 0]), np.abs(d[:, 1]))) > vertical_deg
    keep &= np.maximum(np.abs(p[:, 1] - cy), np.abs(q[:, 1] - cy)) > horizon_px
    for b in boxes:
        x, y, w, h = (float(v) for v in b)
        keep &= ~((mid[:, 0] >= x) & (mid[:, 0] <= x + w) & (mid[:, 1] >= y) & (mid[:, 1] <= y + h))
    if int(keep.sum()) < min_segments:
        return None
    d, length, mid = d[keep], length[keep], mid[keep]
    unit = d / length[:, None]
    tol = math.radians(tol_deg)

    def best(angles):
        return float(angles[int(np.argmax(_vp_weights(angles, mid, unit, fx, cx, cy, tol) @ length))])

    a = best(np.radians(np.arange(-45.0, 45.0, 0.5)))
    a = best(a + np.radians(np.arange(-1.0, 1.0 + 1e-9, 0.05)))
    w = _vp_weights(a, mid, unit, fx, cx, cy, tol)[0]
    support = float((w * length).sum() / length.sum())
    n = int((w > 0).sum())
    if n < min_segments or support < min_support:
        return None
    return VanishingDirection(wrap_quarter(a), support, n, int(len(length)))


def frame_walls(depth, intrinsics, detections, color=None, vanishing: bool = True) -> tuple:
    """What map building takes from a frame (``semloc map build`` and the live mapping node alike):
    ``(angle, source)``. The walls' :attr:`WallDirection.angle` in ``depth`` with the boxes of ``detections``
    (semloc.core.Detection) left out, source ``"depth"``; where depth gives none (no depth, or no wall within
    its range) and ``vanishing`` is on, the :func:`vanishing_direction` of ``color`` (the same camera's image,
    registered to the depth; brought onto the depth's pixel grid when its size differs) with the same boxes
    left out, source ``"vanishing"``; ``(None, None)`` when neither gives a direction."""
    boxes = [d.bbox for d in detections if d.bbox is not None]
    if depth is not None:
        w = wall_direction(depth, intrinsics, boxes=boxes)
        if w is not None:
            return w.angle, "depth"
    if vanishing and color is not None:
        color = np.asarray(color)
        if depth is not None and color.shape[:2] != np.shape(depth)[:2]:
            import cv2  # the intrinsics, boxes and depth share one pixel grid: bring the image onto it

            color = cv2.resize(color, (np.shape(depth)[1], np.shape(depth)[0]), interpolation=cv2.INTER_AREA)
        v = vanishing_direction(color, intrinsics, boxes=boxes)
        if v is not None:
            return v.angle, "vanishing"
    return None, None


def frame_wall_angle(depth, intrinsics, detections, color=None, vanishing: bool = True) -> Optional[float]:
    """The angle of :func:`frame_walls` (None when neither depth nor the image gives a direction)."""
    return frame_walls(depth, intrinsics, detections, color, vanishing)[0]
