"""Candidate object regions from the depth image: objects stand in front of the background.

On a decimated depth image (about 160 pixels wide, nearest-neighbour so
holes stay holes):

1. pixels farther than ``object_range_m`` are background (walls are farther
   than any object), and so is the floor plane (camera height estimated per
   frame); optionally (``background_width`` > 0) pixels must also be nearer
   than a horizontal grey closing of the depth;
2. holes that are *dark* in colour (``dark``: the IR misses dark surfaces,
   e.g. a black bicycle frame or tyres) and touch the foreground join it, so
   the valid fragments of a dark object become one region;
3. holes enclosed by foreground within ``fill_holes`` pixels are filled, and
   a small closing (``bridge``) joins thin parts (chair legs, bicycle tubes);
4. connected components are split where their depths form clusters more than
   ``split_gap_m + split_rel·z`` apart (an object beside or in front of one it
   touches in the image), each cluster holding ≥ ``split_min`` of the pixels;
5. a region's box bounds its pixels *with depth* (``box_from_valid``), so
   filled holes such as the IR shadow strip beside an object never stretch it;
   components smaller than ``min_area`` of the image or ``min_size_m`` in
   metres are dropped; the ``max_regions`` largest are kept.

Boxes and masks are returned at the full resolution of the depth image.
A frame whose depth is all holes has no region.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Optional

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
    split_gap_m: float = 0.3  # > 0: split a region whose depths fall into clusters this far apart (+ split_rel·z)
    split_rel: float = 0.05
    split_min: float = 0.12  # a depth cluster must hold this fraction of the region's pixels to be its own region
    dark: int = 45  # > 0: holes whose colour is darker than this grey level (dark surfaces the IR misses) join
    dark_near: int = 2  # ... when within this many (decimated) pixels of a foreground region
    box_from_valid: bool = True  # a region's box bounds its pixels with depth (not the holes filled into it)
    min_area: float = 0.004
    min_size_m: float = 0.12
    max_regions: int = 8
    max_depth_m: float = 8.0
    # extra candidate regions per component (scored by the classifier, then non-maximum suppression)
    to_floor: float = 0.15  # > 0: a region ending this fraction of its height above the floor also as a box down to it
    col_split: float = 0.2  # > 0: split a region where its top edge jumps by this fraction of its height
    col_split_m: float = 0.15  # ... or its column median depth jumps by this much (+ split_rel·z)
    merge_gap_m: float = 0.3  # > 0: two regions at about the same depth this close side by side also as one
    max_candidates: int = 24

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "RegionSettings":
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})


def floor_mask(d: np.ndarray, fy: float, cy: float, f: int, tol_m: float, tol_rel: float) -> np.ndarray:
    """Pixels on the floor plane of a level camera: Y = (v − cy)·z/fy equals the camera height, which is
    estimated per frame as the mode of Y over the lower half of the image (no floor: all False)."""
    return _floor(d, fy, cy, f, tol_m, tol_rel)[0]


def _floor(d, fy, cy, f, tol_m, tol_rel):
    """(floor mask, camera height in metres or None)."""
    h, w = d.shape
    v = (np.arange(h, dtype=np.float32) * f + (f - 1) / 2.0 - cy)[:, None]
    Y = v * d / fy
    low = d[h // 2 + 1:] > 0
    ys = Y[h // 2 + 1:][low]
    ys = ys[(ys > 0.2) & (ys < 2.5)]
    if ys.size < 0.05 * low.size or ys.size < 20:
        return np.zeros_like(d, bool), None
    hist, edges = np.histogram(ys, bins=115, range=(0.2, 2.5))
    j = int(np.argmax(hist))
    if hist[j] < 0.02 * low.size:
        return np.zeros_like(d, bool), None
    sel = ys[(ys >= edges[max(0, j - 1)]) & (ys <= edges[min(len(edges) - 1, j + 2)])]
    cam_h = float(np.median(sel))
    return (d > 0) & (np.abs(Y - cam_h) < tol_m + tol_rel * d) & (v > 0), cam_h


def _column_splits(sub: np.ndarray, dz: np.ndarray, vsel: np.ndarray, s) -> list:
    """Columns where a region (bool mask ``sub`` of its box) is likely two objects side by side: its top
    edge jumps by ``col_split`` of its height, or the median depth of its columns jumps by ``col_split_m``
    (+ split_rel·z). At most two, the strongest; each side keeps ≥ 15 % of the width."""
    bh, bw = sub.shape
    if bw < 8 or bh < 6:
        return []
    any_c = sub.any(0)
    top = np.where(any_c, sub.argmax(0), bh).astype(np.float32)
    cnt = vsel.sum(0)
    zsum = np.where(vsel, dz, 0.0).sum(0)
    zc = np.where(cnt > 0, zsum / np.maximum(cnt, 1), np.nan)
    # a 3-column median against single-column noise
    pad = np.pad(top, 1, mode="edge")
    top = np.median(np.stack([pad[:-2], pad[1:-1], pad[2:]]), 0)
    score = np.zeros(bw - 1, np.float32)
    if s.col_split > 0:
        score = np.maximum(score, np.abs(np.diff(top)) / (s.col_split * bh))
    if s.col_split_m > 0:
        zf = zc.copy()
        ok = ~np.isnan(zf)
        if ok.sum() >= 4:
            idx = np.arange(bw)
            zf = np.interp(idx, idx[ok], zf[ok])
            pz = np.pad(zf, 1, mode="edge")
            zf = np.median(np.stack([pz[:-2], pz[1:-1], pz[2:]]), 0)
            jump = np.abs(np.diff(zf)) / (s.col_split_m + s.split_rel * np.minimum(zf[1:], zf[:-1]))
            score = np.maximum(score, jump)
    lo, hi = max(2, int(0.15 * bw)), min(bw - 2, int(0.85 * bw))
    out = []
    for c in np.argsort(-score):
        if score[c] < 1.0 or len(out) == 2:
            break
        if lo <= c + 1 <= hi and all(abs(c + 1 - o) > 0.15 * bw for o in out):
            out.append(int(c) + 1)
    return out


def _depth_clusters(z: np.ndarray, gap_m: float, rel: float, min_frac: float) -> list:
    """Split points of a region's depths z (sorted): gaps wider than gap_m + rel·z between clusters
    that each hold at least min_frac of the samples."""
    if z.size < 20:
        return []
    q = np.sort(z)
    jumps = np.diff(q)
    thr = gap_m + rel * q[:-1]
    cand = np.flatnonzero(jumps > thr)
    cuts, last = [], 0
    n = q.size
    for i in cand:
        if (i + 1 - last) >= min_frac * n and (n - i - 1) >= min_frac * n:
            cuts.append(0.5 * (q[i] + q[i + 1]))
            last = i + 1
    return cuts


def _split_by_depth(d, valid, labels, stats, n, s):
    """Split components whose depths form separate clusters (an object in front of or beside another
    one it touches in the image): every valid pixel goes to its depth cluster, every filled hole pixel
    to the cluster of the nearest valid pixel of the component; then components again."""
    out = np.zeros_like(labels)
    nxt = 1
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        sub = labels[y:y + bh, x:x + bw] == i
        zs = d[y:y + bh, x:x + bw]
        vsel = sub & valid[y:y + bh, x:x + bw]
        cuts = _depth_clusters(zs[vsel], s.split_gap_m, s.split_rel, s.split_min) if area >= 20 else []
        if not cuts:
            out[y:y + bh, x:x + bw][sub] = nxt
            nxt += 1
            continue
        cl = np.zeros(sub.shape, np.int32)
        cl[vsel] = np.searchsorted(np.asarray(cuts), zs[vsel]) + 1
        holes = sub & ~vsel
        if holes.any():
            seeds = (cl == 0).astype(np.uint8)  # distance transform to the nearest labelled (zero) pixel
            _, lab = cv2.distanceTransformWithLabels(seeds, cv2.DIST_L1, 3, labelType=cv2.DIST_LABEL_PIXEL)
            idx = np.zeros(int(lab.max()) + 1, np.int32)
            zy, zx = np.nonzero(cl > 0)
            idx[lab[zy, zx]] = cl[zy, zx]
            cl[holes] = idx[lab[holes]]
        for k in range(1, len(cuts) + 2):
            part = (cl == k).astype(np.uint8)
            if not part.any():
                continue
            m2, lab2 = cv2.connectedComponents(part, connectivity=8)
            for j in range(1, m2):
                out[y:y + bh, x:x + bw][lab2 == j] = nxt
                nxt += 1
    stats = np.zeros((nxt, 5), np.int32)
    for i in range(1, nxt):
        ys, xs = np.nonzero(out == i)
        stats[i] = (xs.min(), ys.min(), xs.max() - xs.min() + 1, ys.max() - ys.min() + 1, xs.size)
    return nxt, out, stats


def propose_regions(depth: np.ndarray, fx: float, fy: float, cx: float, cy: float,
                    settings: RegionSettings = RegionSettings(), color: Optional[np.ndarray] = None):
    """(boxes, masks): boxes (x, y, w, h) in full-resolution pixels, masks uint8 arrays of the box size.
    ``color`` (RGB, registered) is used only with ``settings.dark``."""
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
    cam_h = None
    if s.floor:
        fl, cam_h = _floor(d, fy, cy, f, s.floor_tol_m, s.floor_tol_rel)
        fg &= ~fl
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
    if s.dark > 0 and color is not None:  # dark holes next to foreground: the dark parts of an object
        g = color[::f, ::f].min(axis=2) if color.ndim == 3 else color[::f, ::f]
        dark = (~valid) & (g[:h, :w] < s.dark)
        if dark.any() and fg.any():
            r = 2 * s.dark_near + 1
            near = cv2.dilate(fg.astype(np.uint8), np.ones((r, r), np.uint8)).astype(bool)
            nd, dl = cv2.connectedComponents(dark.astype(np.uint8), connectivity=8)
            touch = np.zeros(nd, bool)
            touch[np.unique(dl[near & dark])] = True
            touch[0] = False
            fg |= touch[dl]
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
    if s.split_gap_m > 0 and n > 1:
        n, labels, stats = _split_by_depth(d, valid, labels, stats, n, s)
    min_px = s.min_area * h * w
    base = []
    for i in range(1, n):
        x, y, bw, bh, area = stats[i]
        if area < min_px:
            continue
        base.append((int(area), i, int(x), int(y), int(bw), int(bh)))
    base.sort(reverse=True)
    cands = []  # (x, y, bw, bh, mask of the box, explicit box?) at the decimated scale
    objlike = None
    for area, i, x, y, bw, bh in base[: s.max_regions]:
        sub = (labels[y:y + bh, x:x + bw] == i) & fg[y:y + bh, x:x + bw]
        cand = _candidate(sub, x, y, valid, d, fx, fy, f, s)
        if cand is None:
            continue
        cands.append(cand)
        extra = []
        if s.col_split > 0 or s.col_split_m > 0:
            vsel = sub & valid[y:y + bh, x:x + bw]
            for c in _column_splits(sub, d[y:y + bh, x:x + bw], vsel, s):
                left, right = sub.copy(), sub.copy()
                left[:, c:] = False
                right[:, :c] = False
                extra += [_candidate(left, x, y, valid, d, fx, fy, f, s),
                          _candidate(right, x, y, valid, d, fx, fy, f, s)]
        if s.to_floor > 0 and cam_h is not None:
            if objlike is None:  # pixels an object standing on the floor may cover: not floor, not far wall
                objlike = ~valid | fg
            for c in [cand] + [e for e in extra if e is not None]:
                e = _to_floor(c, objlike, d, valid, cam_h, fy, cy, f, s, h)
                if e is not None:
                    extra.append(e)
        cands += [e for e in extra if e is not None]
    if s.merge_gap_m > 0 and len(base) > 1:  # fragments of one object (bicycle wheels, chair parts)
        cands += _merged(base[: s.max_regions], labels, fg, valid, d, fx, fy, cy, f, s, cam_h, h)
    boxes, masks = [], []
    for x, y, bw, bh, small in cands[: s.max_candidates]:
        X, Y = x * f, y * f
        Wb, Hb = min(bw * f, W - X), min(bh * f, H - Y)
        mask = cv2.resize(small.astype(np.uint8), (bw * f, bh * f), interpolation=cv2.INTER_NEAREST)[:Hb, :Wb]
        boxes.append((int(X), int(Y), int(Wb), int(Hb)))
        masks.append(mask)
    return boxes, masks


def _merged(base, labels, fg, valid, d, fx, fy, cy, f, s, cam_h, h):
    """Unions of two components at about the same depth (within split_gap_m + split_rel·z) whose boxes
    overlap vertically and are at most ``merge_gap_m`` apart horizontally (and their floor extensions)."""
    info = []
    for area, i, x, y, bw, bh in base:
        m = (labels[y:y + bh, x:x + bw] == i) & fg[y:y + bh, x:x + bw]
        v = m & valid[y:y + bh, x:x + bw]
        if not v.any():
            continue
        info.append((i, x, y, bw, bh, float(np.median(d[y:y + bh, x:x + bw][v]))))
    out = []
    for a in range(len(info)):
        for b in range(a + 1, len(info)):
            i, x, y, bw, bh, za = info[a]
            j, x2, y2, bw2, bh2, zb = info[b]
            z = min(za, zb)
            if abs(za - zb) > s.split_gap_m + s.split_rel * z:
                continue
            gap = max(x, x2) - min(x + bw, x2 + bw2)  # < 0: overlapping columns
            if gap * f * z / fx > s.merge_gap_m or min(y + bh, y2 + bh2) <= max(y, y2):
                continue
            X0, Y0 = min(x, x2), min(y, y2)
            X1, Y1 = max(x + bw, x2 + bw2), max(y + bh, y2 + bh2)
            lab = labels[Y0:Y1, X0:X1]
            sub = ((lab == i) | (lab == j)) & fg[Y0:Y1, X0:X1]
            c = _candidate(sub, X0, Y0, valid, d, fx, fy, f, s)
            if c is None:
                continue
            out.append(c)
            if s.to_floor > 0 and cam_h is not None:
                e = _to_floor(c, ~valid | fg, d, valid, cam_h, fy, cy, f, s, h)
                if e is not None:
                    out.append(e)
    return out


def _candidate(sub, x, y, valid, d, fx, fy, f, s):
    """(x, y, bw, bh, mask) of the pixels ``sub`` of the box at (x, y) (decimated), or None when it is too
    small or has no depth; the box bounds the pixels with depth when ``box_from_valid``."""
    if not sub.any():
        return None
    bh, bw = sub.shape
    sel = sub & valid[y:y + bh, x:x + bw]
    if not sel.any():
        return None
    z = float(np.median(d[y:y + bh, x:x + bw][sel]))
    ys, xs = np.nonzero(sel if s.box_from_valid else sub)
    x0, y0, x1, y1 = int(xs.min()), int(ys.min()), int(xs.max()) + 1, int(ys.max()) + 1
    if max((x1 - x0) * f * z / fx, (y1 - y0) * f * z / fy) < s.min_size_m:
        return None
    return (x + x0, y + y0, x1 - x0, y1 - y0, sub[y0:y1, x0:x1])


def _to_floor(c, objlike, d, valid, cam_h, fy, cy, f, s, h):
    """The candidate ``c`` extended down to the floor row of its depth (objects stand on the floor; thin
    legs are often holes), when it ends more than ``to_floor`` of its height above it; None otherwise."""
    x, y, bw, bh, small = c
    zs = d[y:y + bh, x:x + bw][small & valid[y:y + bh, x:x + bw]]
    if not zs.size:
        return None
    z = float(np.percentile(zs, 25))
    v_floor = cy + cam_h * fy / z  # full-resolution row where the floor meets an object at depth z
    yb = min(h, int(round((v_floor - (f - 1) / 2.0) / f)) + 1)
    if yb - (y + bh) <= max(1, s.to_floor * bh):
        return None
    ext = np.zeros((yb - y, bw), bool)
    ext[:bh] = small
    cols = small.any(0)
    ext[bh:] = objlike[y + bh:yb, x:x + bw] & cols[None, :]
    return (x, y, bw, yb - y, ext)
