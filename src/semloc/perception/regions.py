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
    background_width: float = 0.6
    margin_m: float = 0.12
    margin_rel: float = 0.04
    jump_m: float = 0.08
    jump_rel: float = 0.04
    min_area: float = 0.004
    min_size_m: float = 0.12
    max_regions: int = 8
    max_depth_m: float = 7.0

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "RegionSettings":
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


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
    k = max(3, int(round(s.background_width * w)) | 1)
    line = np.ones((1, k), np.uint8)
    bg = cv2.morphologyEx(d, cv2.MORPH_CLOSE, line, borderType=cv2.BORDER_REPLICATE)
    fg = valid & (d < bg - (s.margin_m + s.margin_rel * bg))
    # cut along depth jumps
    jump = s.jump_m + s.jump_rel * d
    dx = np.zeros_like(fg)
    dy = np.zeros_like(fg)
    dx[:, 1:] = np.abs(d[:, 1:] - d[:, :-1]) > jump[:, 1:]
    dy[1:, :] = np.abs(d[1:, :] - d[:-1, :]) > jump[1:, :]
    fg &= ~(dx | dy)
    m = fg.astype(np.uint8)
    m = cv2.morphologyEx(m, cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
    n, labels, stats, _ = cv2.connectedComponentsWithStats(m, connectivity=4)
    cands = []
    min_px = s.min_area * h * w
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        if area < min_px:
            continue
        z = float(np.median(d[labels == i]))
        if max(bw * f * z / fx, bh * f * z / fy) < s.min_size_m:
            continue
        cands.append((area, i, x, y, bw, bh))
    cands.sort(reverse=True)
    boxes, masks = [], []
    for area, i, x, y, bw, bh in cands[: s.max_regions]:
        X, Y = x * f, y * f
        Wb, Hb = min(bw * f, W - X), min(bh * f, H - Y)
        small = (labels[y:y + bh, x:x + bw] == i).astype(np.uint8)
        mask = cv2.resize(small, (bw * f, bh * f), interpolation=cv2.INTER_NEAREST)[:Hb, :Wb]
        boxes.append((int(X), int(Y), int(Wb), int(Hb)))
        masks.append(mask)
    return boxes, masks
