"""Candidate object regions from the depth image: objects stand in front of the background.

On a decimated depth image (about 160 pixels wide, nearest-neighbour so
holes stay holes):

1. the background depth is estimated by a grey-level *closing* (dilation then
   erosion) of the depth with a horizontal line of ``background_width`` of
   the image width: closing removes what is nearer than its surroundings and
   narrower than the line, and keeps planes (floor rows, walls seen at an
   angle) unchanged;
2. foreground = valid pixels nearer than the background by more than
   ``margin_m + margin_rel · depth``;
3. the foreground is cut along depth jumps (``jump_m + jump_rel · depth``
   between neighbours), so an object in front of another is its own region,
   opened to drop speckle, and split into connected components;
4. components smaller than ``min_area`` of the image or ``min_size_m`` in
   metres are dropped; the ``max_regions`` largest are kept.

Boxes and masks are returned at the full resolution of the depth image.
A frame whose depth is all holes has no region.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class RegionSettings:
    work_width: int = 160
    object_range_m: float = 4.2  # farther pixels are background (walls); 0 = no limit
    background_width: float = 0.0  # > 0: also require pixels nearer than a horizontal closing of the depth
    margin_m: float = 0.12
    margin_rel: float = 0.04
    floor: bool = True  # remove the floor plane (camera height estimated per frame)
    floor_tol_m: float = 0.04
    floor_tol_rel: float = 0.03
    jump_m: float = 0.0  # 0 = do not cut along depth jumps
    jump_rel: float = 0.04
    bridge: int = 2
    fill_holes: int = 8  # holes enclosed by a region within this many (decimated) pixels join it
    min_area: float = 0.004
    min_size_m: float = 0.12
    max_regions: int = 8
    max_depth_m: float = 8.0

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "RegionSettings":
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


def floor_mask(d: np.ndarray, fy: float, cy: float, f: int, tol_m: float, tol_rel: float) -> np.ndarray:
    """Pixels on the floor plane of a level camera: Y = (v − cy)·z/fy equals the camera height, which is
    estimated per frame as the mode of Y over the lower half of the image (no floor: all False)."""
    h, w = d.shape
    v = (np.arange(h, dtype=np.float32) * f + (f - 1) / 2.0 - cy)[:, None]
    Y = v * d / fy
    low = d[h // 2 + 1:] > 0
    ys = Y[h // 2 + 1:][low]
    ys = ys[(ys > 0.2) & (ys < 2.5)]
    if ys.size < 0.05 * low.size or ys.size < 20:
        return np.zeros_like(d, bool)
    hist, edges = np.histogram(ys, bins=115, range=(0.2, 2.5))
    j = int(np.argmax(hist))
    if hist[j] < 0.02 * low.size:
        return np.zeros_like(d, bool)
    sel = ys[(ys >= edges[max(0, j - 1)]) & (ys <= edges[min(len(edges) - 1, j + 2)])]
    cam_h = float(np.median(sel))
    return (d > 0) & (np.abs(Y - cam_h) < tol_m + tol_rel * d) & (v > 0)


def propose_regions(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                    settings: RegionSettings = RegionSettings()):
    """(boxes, masks): boxes (x, y, w, h) in full-resolution pixels, masks uint8 arrays of the box size."""
    s = settings
    H, W = depth.shape
    f = max(1, int(round(W / float(s.work_width))))
    d = depth[::f, ::f].astype(np.float32) * 1e-3
    d[d > s.max_depth_m] = 0.0
    valid = d > 0
    if not valid.any():
        return [], []
    h, w = d.shape
    fg = valid.copy()
    if s.object_range_m > 0:
        fg &= d < s.object_range_m
    if s.background_width > 0:
        k = max(3, int(round(s.background_width * w)) | 1)
        bg = cv2.morphologyEx(d, cv2.MORPH_CLOSE, np.ones((1, k), np.uint8), borderType=cv2.BORDER_REPLICATE)
        fg &= d < bg - (s.margin_m + s.margin_rel * bg)
    if s.floor:
        fg &= ~floor_mask(d, fy, cy, f, s.floor_tol_m, s.floor_tol_rel)
    if s.jump_m > 0:  # cut along depth jumps
        jump = s.jump_m + s.jump_rel * d
        cut = np.zeros_like(fg)
        cut[:, 1:] |= np.abs(d[:, 1:] - d[:, :-1]) > jump[:, 1:]
        cut[1:, :] |= np.abs(d[1:, :] - d[:-1, :]) > jump[1:, :]
        cut &= valid
        cut[:, :-1] &= valid[:, 1:]
        cut = cv2.dilate(cut.astype(np.uint8), np.ones((2, 2), np.uint8)).astype(bool)
        fg &= ~cut
    else:
        cut = None
    m = fg.astype(np.uint8)
    if s.fill_holes > 0:
        r = 2 * s.fill_holes + 1
        closed = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((r, r), np.uint8))
        fg |= (closed > 0) & ~valid
        m = fg.astype(np.uint8)
    if s.bridge > 0:  # join thin parts (bicycle frames, chair legs) broken by holes and noise
        r = 2 * s.bridge + 1
        m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((r, r), np.uint8))
    if cut is not None:  # bridging and filling never cross a depth jump
        m[cut] = 0
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=8)
    cands = []
    min_px = s.min_area * h * w
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        if area < min_px:
            continue
        sel = fg[y:y + bh, x:x + bw] & (labels[y:y + bh, x:x + bw] == i) & valid[y:y + bh, x:x + bw]
        if not sel.any():
            continue
        z = float(np.median(d[y:y + bh, x:x + bw][sel]))
        if max(bw * f * z / fx, bh * f * z / fy) < s.min_size_m:
            continue
        cands.append((int(area), i, x, y, bw, bh))
    cands.sort(reverse=True)
    boxes, masks = [], []
    for area, i, x, y, bw, bh in cands[: s.max_regions]:
        X, Y = x * f, y * f
        Wb, Hb = min(bw * f, W - X), min(bh * f, H - Y)
        small = ((labels[y:y + bh, x:x + bw] == i) & fg[y:y + bh, x:x + bw]).astype(np.uint8)
        mask = cv2.resize(small, (bw * f, bh * f), interpolation=cv2.INTER_NEAREST)[:Hb, :Wb]
        boxes.append((int(X), int(Y), int(Wb), int(Hb)))
        masks.append(mask)
    return boxes, masks
