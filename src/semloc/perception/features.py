"""Region and frame features (OpenCV + numpy).

Region features (object recognizer): HOG of the grey patch, a colour
histogram of the region's foreground pixels (hue × saturation and value,
HSV), and the region's metric geometry from depth and intrinsics (width and
height in metres, distance, top and bottom height relative to the camera,
fill ratio, whether the box touches the top, the bottom or a side of the image), and width and height again
as triangular soft bins 0.2 m apart, so the linear classifier can prefer a range of sizes (a door is 0.9–1.2 m
wide, a cabinet 0.6–1.1 m).

Frame features (scene recognizer, docs/model.md §7 "global image features"),
layout ``bands`` (the default since issue #13): the frame is cut into
``bands`` horizontal bands (top to bottom: ceiling and upper wall, wall,
furniture, floor) and each band gets a hue × saturation and a value
histogram, the mean and spread of its Lab colour, a histogram of gradient
orientations weighted by magnitude, edge and texture strength (mean gradient,
mean |Laplacian|, fractions of weak and strong edges) and depth statistics
(fraction valid, 10/50/90 % quantiles). Statistics per band separate what a
room *type* shares (floor material, wall paint family, clutter along the wall)
from what one room *instance* happens to show; the older whole-frame layout
(``grid``: one hue × saturation histogram of the whole frame, a 4×4 grid of
mean Lab colour, a 4×3 grid of gradient-orientation histograms and depth
statistics) keyed on the colours of the particular rooms it was trained on
and collapsed on unseen ones (P0 ≈ 0.5 on some held-out seeds). Models keep
their layout in their header, so older ``grid`` models still load and run.

HOG is computed here (Dalal–Triggs: unsigned gradients, 9 orientation bins
with linear interpolation, 8×8-pixel cells, 2×2-cell blocks, L2-Hys) in
vectorized numpy on cv2.Sobel gradients: OpenCV 5 no longer ships
``cv2.HOGDescriptor`` in its main modules.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import NamedTuple

import cv2
import numpy as np


@dataclass(frozen=True)
class ObjectFeatureSettings:
    patch: int = 48  # HOG patch side (pixels), a multiple of cell
    cell: int = 8
    bins: int = 9
    hue_bins: int = 12
    sat_bins: int = 4
    val_bins: int = 6
    size_bins: int = 13  # > 0: width and height (m) also as soft bins 0.2 m apart (non-monotonic size cues)
    size_step_m: float = 0.2
    depth_cols: int = 4  # > 0: median depth of this many column strips of the region minus its median (m), and IQR

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict) -> "ObjectFeatureSettings":
        d = dict(d)
        d.setdefault("size_bins", 0)  # models written before size bins / depth shape existed
        d.setdefault("depth_cols", 0)
        return cls(**{k: d[k] for k in cls.__dataclass_fields__ if k in d})

    @property
    def dim(self) -> int:
        c = self.patch // self.cell
        return ((c - 1) ** 2 * 4 * self.bins + self.hue_bins * self.sat_bins + self.val_bins + len(GEOMETRY_NAMES)
                + 2 * self.size_bins + (self.depth_cols + 1 if self.depth_cols > 0 else 0))


@dataclass(frozen=True)
class SceneFeatureSettings:
    width: int = 64  # the frame is reduced to width × height first
    height: int = 48
    hue_bins: int = 8
    sat_bins: int = 4
    colour_grid: int = 4
    grad_cells: tuple = (4, 3)  # (columns, rows)
    bins: int = 9
    depth_bins: int = 8
    depth_max_m: float = 8.0
    depth_grid: int = 3
    layout: str = "bands"  # "bands" (per horizontal band) or "grid" (whole-frame statistics, models before #13)
    bands: int = 4
    band_width: int = 80  # the frame is reduced to band_width × band_height for the band layout
    band_height: int = 60
    band_sat_bins: int = 3
    band_val_bins: int = 4
    band_orient_bins: int = 8
    # bands layout: leave the detected objects' boxes out of the statistics (module docstring). Models written
    # before this setting existed read it as False.
    mask_objects: bool = True
    mask_min_fraction: float = 0.1  # a band with less left than this uses the frame's remaining pixels, a
    # frame with less left than this is described whole
    # every feature x becomes sign(x)·|x|^power (power normalisation: the means, spreads, edge fractions and
    # depth quantiles of the layout get the square-root compression its histograms already have). Models
    # written before this setting existed read it as 1 (features unchanged).
    power: float = 0.5

    def to_json(self) -> dict:
        d = asdict(self)
        d["grad_cells"] = list(self.grad_cells)
        return d

    @classmethod
    def from_json(cls, d: dict) -> "SceneFeatureSettings":
        d = dict(d)
        d.setdefault("layout", "grid")  # models written before the band layout existed
        d.setdefault("mask_objects", False)  # models written before object masking existed
        d.setdefault("power", 1.0)  # models written before power normalisation existed
        if d["layout"] not in ("grid", "bands"):
            raise ValueError(f"unknown scene feature layout {d['layout']!r} (known: grid, bands)")
        if not isinstance(d["power"], (int, float)) or isinstance(d["power"], bool) or not 0 < d["power"] <= 1:
            raise ValueError(f"scene feature power {d['power']!r} is not a number in (0, 1]")
        kw = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        if "grad_cells" in kw:
            kw["grad_cells"] = tuple(kw["grad_cells"])
        return cls(**kw)


GEOMETRY_NAMES = ("width_m", "height_m", "log_aspect", "distance_m", "top_m", "bottom_m", "fill", "at_top",
                  "at_bottom", "at_side")


# --------------------------------------------------------------------- HOG

def _cell_histograms(gray: np.ndarray, cell: int, bins: int, cells_xy: tuple[int, int]) -> np.ndarray:
    """Orientation histograms per cell of a batch of images (n, H, W) float32 → (n, cy, cx, bins)."""
    n, H, W = gray.shape
    gx = np.empty_like(gray)
    gy = np.empty_like(gray)
    for i in range(n):  # cv2.Sobel with ksize=1 is the centred [-1, 0, 1] derivative
        gx[i] = cv2.Sobel(gray[i], cv2.CV_32F, 1, 0, ksize=1)
        gy[i] = cv2.Sobel(gray[i], cv2.CV_32F, 0, 1, ksize=1)
    mag = np.sqrt(gx * gx + gy * gy)
    ang = np.arctan2(gy, gx)
    ang = np.where(ang < 0, ang + np.pi, ang)  # unsigned, [0, π]
    pos = ang * (bins / np.pi) - 0.5
    lo = np.floor(pos)
    w_hi = (pos - lo).astype(np.float32)
    lo = lo.astype(np.int64) % bins
    hi = (lo + 1) % bins
    cx, cy = cells_xy
    hist = np.zeros((n, cy, cx, bins), np.float32)
    # cell index of each pixel
    rows = np.minimum(np.arange(H) // cell, cy - 1)
    cols = np.minimum(np.arange(W) // cell, cx - 1)
    cell_id = (rows[:, None] * cx + cols[None, :]).ravel()
    flat = hist.reshape(n, cy * cx * bins)
    base = (np.arange(n)[:, None] * (cy * cx * bins))
    idx_lo = (base + cell_id[None, :] * bins + lo.reshape(n, -1)).ravel()
    idx_hi = (base + cell_id[None, :] * bins + hi.reshape(n, -1)).ravel()
    m = mag.reshape(n, -1)
    w = w_hi.reshape(n, -1)
    out = np.bincount(idx_lo, weights=(m * (1 - w)).ravel(), minlength=flat.size)
    out += np.bincount(idx_hi, weights=(m * w).ravel(), minlength=flat.size)
    return out.reshape(n, cy, cx, bins).astype(np.float32)


def hog(gray_patches: np.ndarray, cell: int = 8, bins: int = 9) -> np.ndarray:
    """HOG of square patches (n, P, P) uint8/float → (n, (P/cell − 1)² · 4 · bins), L2-Hys blocks."""
    g = np.asarray(gray_patches, dtype=np.float32)
    n, P, _ = g.shape
    c = P // cell
    h = _cell_histograms(g, cell, bins, (c, c))
    blocks = np.concatenate([h[:, :-1, :-1], h[:, :-1, 1:], h[:, 1:, :-1], h[:, 1:, 1:]], axis=-1)
    blocks = blocks.reshape(n, (c - 1) * (c - 1), 4 * bins)
    eps = 1e-3
    blocks = blocks / np.sqrt((blocks ** 2).sum(-1, keepdims=True) + eps * eps)
    blocks = np.minimum(blocks, 0.2)
    blocks = blocks / np.sqrt((blocks ** 2).sum(-1, keepdims=True) + eps * eps)
    return blocks.reshape(n, -1)


# ------------------------------------------------------------------ regions

def _hsv_hist(hsv: np.ndarray, mask, hue_bins: int, sat_bins: int, val_bins: int) -> np.ndarray:
    hs = cv2.calcHist([hsv], [0, 1], mask, [hue_bins, sat_bins], [0, 180, 0, 256]).ravel()
    v = cv2.calcHist([hsv], [2], mask, [val_bins], [0, 256]).ravel() if val_bins else np.zeros(0, np.float32)
    hs = hs / max(hs.sum(), 1.0)
    v = v / max(v.sum(), 1.0)
    return np.sqrt(np.concatenate([hs, v]))  # Hellinger: linear models like square-rooted histograms


def region_features(color: np.ndarray, depth: np.ndarray, boxes, masks, fx: float, fy: float, cx: float, cy: float,
                    settings: ObjectFeatureSettings = ObjectFeatureSettings()) -> np.ndarray:
    """Features of each region: boxes (x, y, w, h) in pixels of ``color``; masks the region's
    foreground (uint8, box-sized) or None; depth in mm → (n, settings.dim) float32."""
    n = len(boxes)
    s = settings
    if n == 0:
        return np.zeros((0, s.dim), np.float32)
    H, W = color.shape[:2]
    P = s.patch
    grays = np.empty((n, P, P), np.float32)
    colours = []
    geom = np.zeros((n, len(GEOMETRY_NAMES)), np.float32)
    nd = s.depth_cols
    shape = np.zeros((n, nd + 1 if nd > 0 else 0), np.float32)
    for i, (x, y, w, h) in enumerate(boxes):
        crop = color[y:y + h, x:x + w]
        patch = cv2.resize(crop, (P, P), interpolation=cv2.INTER_AREA if w > P else cv2.INTER_LINEAR)
        grays[i] = cv2.cvtColor(patch, cv2.COLOR_RGB2GRAY)
        small = cv2.resize(crop, (24, 24), interpolation=cv2.INTER_AREA)
        mask = masks[i] if masks is not None else None
        m24 = None
        if mask is not None:
            m24 = cv2.resize(mask, (24, 24), interpolation=cv2.INTER_NEAREST)
            if not m24.any():
                m24 = None
        colours.append(_hsv_hist(cv2.cvtColor(small, cv2.COLOR_RGB2HSV), m24, s.hue_bins, s.sat_bins, s.val_bins))
        d = depth[y:y + h, x:x + w]
        if mask is not None and mask.shape == d.shape:
            vals = d[(mask > 0) & (d > 0)]
        else:
            vals = d[d > 0]
        z = float(np.median(vals)) * 1e-3 if vals.size else 0.0
        if nd > 0 and vals.size:  # the region's depth profile across: flat (door, board) or receding (a side)
            valid = (d > 0) if mask is None or mask.shape != d.shape else (mask > 0) & (d > 0)
            edges = np.linspace(0, w, nd + 1).astype(int)
            for k in range(nd):
                v = d[:, edges[k]:edges[k + 1]][valid[:, edges[k]:edges[k + 1]]]
                shape[i, k] = float(np.clip(np.median(v) * 1e-3 - z, -1.0, 1.0)) if v.size else 0.0
            q1, q3 = np.percentile(vals, (25, 75))
            shape[i, nd] = min(1.0, float(q3 - q1) * 1e-3)
        fill = float((mask > 0).mean()) if mask is not None else 1.0
        geom[i] = (w * z / fx, h * z / fy, np.log(max(h, 1) / max(w, 1)), z,
                   (y - cy) * z / fy, (y + h - cy) * z / fy, fill,
                   float(y <= 1), float(y + h >= H - 1), float(x <= 1 or x + w >= W - 1))
    parts = [hog(grays, s.cell, s.bins), np.asarray(colours, np.float32), geom]
    if nd > 0:
        parts.append(shape)
    if s.size_bins > 0:  # triangular soft bins of width and height: a linear model can prefer a size range
        centres = np.arange(s.size_bins, dtype=np.float32) * s.size_step_m
        for col in (0, 1):
            parts.append(np.maximum(0.0, 1.0 - np.abs(geom[:, col:col + 1] - centres[None, :]) / s.size_step_m))
    return np.concatenate(parts, axis=1).astype(np.float32)


# -------------------------------------------------------------------- frame

def frame_features(color: np.ndarray, depth: np.ndarray, settings: SceneFeatureSettings = SceneFeatureSettings(),
                   boxes=None) -> np.ndarray:
    """Global features of one frame → 1-D float32 of a length fixed by ``settings``.

    color: H×W×3 uint8 RGB; depth: H×W uint16 millimetres; boxes: the frame's
    object boxes [(x, y, w, h)] in pixels (detections at run time, the ground
    truth's boxes in training), left out of the statistics when
    ``settings.mask_objects`` (bands layout); None or [] = nothing masked.
    """
    if settings.layout == "bands":
        f = _band_features(color, depth, settings, boxes if settings.mask_objects else None)
    else:
        f = _grid_features(color, depth, settings)
    return power_normalise(f, settings.power)


def power_normalise(f: np.ndarray, power: float) -> np.ndarray:
    """sign(f)·|f|^power elementwise (float32); ``power`` 1 returns ``f`` unchanged."""
    if power == 1:
        return f
    return (np.sign(f) * np.abs(f) ** power).astype(np.float32)


def object_mask(boxes, shape: tuple, size: tuple) -> np.ndarray:
    """Boolean ``size`` = (rows, cols) image, True outside every box, of boxes given in a ``shape`` = (H, W)
    image; each box is grown by one cell of the small image so its edges go too."""
    rows, cols = size
    keep = np.ones((rows, cols), bool)
    H, W = shape
    for b in boxes:
        x, y, w, h = (float(v) for v in b)
        c0 = int(np.floor(x * cols / W)) - 1
        c1 = int(np.ceil((x + w) * cols / W)) + 1
        r0 = int(np.floor(y * rows / H)) - 1
        r1 = int(np.ceil((y + h) * rows / H)) + 1
        keep[max(r0, 0):max(r1, 0), max(c0, 0):max(c1, 0)] = False
    return keep


class _BandImages(NamedTuple):
    """The reduced images the ``bands`` layout takes its statistics from."""
    hsv: np.ndarray
    lab: np.ndarray
    mag: np.ndarray  # gradient magnitude
    obin: np.ndarray  # gradient orientation bin
    lap: np.ndarray  # |Laplacian|
    dsmall: np.ndarray  # depth (m), half the size
    rows: np.ndarray  # band limits in the colour images
    drows: np.ndarray  # band limits in the depth image


def _band_images(color: np.ndarray, depth: np.ndarray, s: SceneFeatureSettings) -> _BandImages:
    small = cv2.resize(color, (s.band_width, s.band_height), interpolation=cv2.INTER_AREA)
    dsmall = cv2.resize(depth, (s.band_width // 2, s.band_height // 2),
                        interpolation=cv2.INTER_NEAREST).astype(np.float32) * 1e-3
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    lab = cv2.cvtColor(small, cv2.COLOR_RGB2Lab).astype(np.float32) / 255.0
    gray = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(gray, cv2.CV_32F, 0, 1, ksize=3)
    mag = np.sqrt(gx * gx + gy * gy)
    ang = np.mod(np.arctan2(gy, gx), np.pi)
    lap = np.abs(cv2.Laplacian(gray, cv2.CV_32F))
    ob = s.band_orient_bins
    obin = np.minimum((ang / np.pi * ob).astype(np.int64), ob - 1)
    rows = np.linspace(0, s.band_height, s.bands + 1).astype(int)
    drows = np.linspace(0, dsmall.shape[0], s.bands + 1).astype(int)
    return _BandImages(hsv, lab, mag, obin, lap, dsmall, rows, drows)


def _band_stats(hs, v, L, m, oh, lap_mean: float, d, s: SceneFeatureSettings) -> list:
    """One band's features, in order, from its histograms (hue × saturation ``hs``, value ``v``, orientation
    ``oh``), its Lab pixels ``L`` (n × 3), gradient magnitudes ``m``, mean |Laplacian| and depths ``d``."""
    dv = d[d > 0]
    return [np.sqrt(hs / max(hs.sum(), 1.0)), np.sqrt(v / max(v.sum(), 1.0)), L.mean(0), L.std(0),
            np.sqrt(oh / max(oh.sum(), 1e-6)),
            [np.log1p(m.mean()), np.log1p(lap_mean), (m > 40).mean(), (m > 120).mean()],
            [dv.size / d.size, *(np.percentile(dv, (10, 50, 90)) / s.depth_max_m)] if dv.size else np.zeros(4)]


def _band_features(color: np.ndarray, depth: np.ndarray, s: SceneFeatureSettings, boxes=None) -> np.ndarray:
    """The ``bands`` layout (module docstring): statistics per horizontal band, of the pixels outside
    ``boxes`` when given."""
    im = _band_images(color, depth, s)
    if boxes is not None and len(boxes):
        keep = object_mask(boxes, color.shape[:2], (s.band_height, s.band_width))
        dkeep = object_mask(boxes, color.shape[:2], im.dsmall.shape)
        if keep.mean() >= s.mask_min_fraction and dkeep.mean() >= s.mask_min_fraction:
            return _masked_band_features(im, s, keep, dkeep)
        # else the objects fill the frame: nothing else to describe, so it is described whole
    ob = s.band_orient_bins
    out = []
    for a in range(s.bands):
        band = slice(im.rows[a], im.rows[a + 1])
        hs = cv2.calcHist([im.hsv[band]], [0, 1], None, [s.hue_bins, s.band_sat_bins], [0, 180, 0, 256]).ravel()
        v = cv2.calcHist([im.hsv[band]], [2], None, [s.band_val_bins], [0, 256]).ravel()
        m = im.mag[band].ravel()
        oh = np.bincount(im.obin[band].ravel(), weights=m, minlength=ob)
        out += _band_stats(hs, v, im.lab[band].reshape(-1, 3), m, oh, im.lap[band].mean(),
                           im.dsmall[im.drows[a]:im.drows[a + 1]], s)
    return np.concatenate([np.asarray(x, np.float32).ravel() for x in out])


def _masked_band_features(im: _BandImages, s: SceneFeatureSettings, keep: np.ndarray,
                          dkeep: np.ndarray) -> np.ndarray:
    """:func:`_band_features` of the pixels where ``keep`` (colour) and ``dkeep`` (depth) are True (the same
    features, in the same order); a band with too little left uses every kept pixel of the frame."""
    ob = s.band_orient_bins
    hbin = np.minimum(im.hsv[..., 0].astype(np.int64) * s.hue_bins // 180, s.hue_bins - 1)
    sbin = np.minimum(im.hsv[..., 1].astype(np.int64) * s.band_sat_bins // 256, s.band_sat_bins - 1)
    vbin = np.minimum(im.hsv[..., 2].astype(np.int64) * s.band_val_bins // 256, s.band_val_bins - 1)
    rows, drows = im.rows, im.drows
    out = []
    for a in range(s.bands):
        sel = np.zeros_like(keep)
        sel[rows[a]:rows[a + 1]] = keep[rows[a]:rows[a + 1]]
        if sel.sum() < s.mask_min_fraction * (rows[a + 1] - rows[a]) * s.band_width:
            sel = keep
        dsel = np.zeros_like(dkeep)
        dsel[drows[a]:drows[a + 1]] = dkeep[drows[a]:drows[a + 1]]
        if dsel.sum() < s.mask_min_fraction * (drows[a + 1] - drows[a]) * im.dsmall.shape[1]:
            dsel = dkeep
        hs = np.bincount(hbin[sel] * s.band_sat_bins + sbin[sel], minlength=s.hue_bins * s.band_sat_bins)
        v = np.bincount(vbin[sel], minlength=s.band_val_bins)
        m = im.mag[sel]
        oh = np.bincount(im.obin[sel], weights=m, minlength=ob)
        out += _band_stats(hs, v, im.lab[sel], m, oh, im.lap[sel].mean(), im.dsmall[dsel], s)
    return np.concatenate([np.asarray(x, np.float32).ravel() for x in out])


def _grid_features(color: np.ndarray, depth: np.ndarray, s: SceneFeatureSettings) -> np.ndarray:
    """The ``grid`` layout of models written before issue #13 (whole-frame statistics)."""
    small = cv2.resize(color, (s.width, s.height), interpolation=cv2.INTER_AREA)
    hsv = cv2.cvtColor(small, cv2.COLOR_RGB2HSV)
    hs = cv2.calcHist([hsv], [0, 1], None, [s.hue_bins, s.sat_bins], [0, 180, 0, 256]).ravel()
    hs = np.sqrt(hs / max(hs.sum(), 1.0))
    lab = cv2.cvtColor(small, cv2.COLOR_RGB2Lab).astype(np.float32) / 255.0
    g = s.colour_grid
    grid = cv2.resize(lab, (g, g), interpolation=cv2.INTER_AREA).ravel()
    gray = cv2.cvtColor(small, cv2.COLOR_RGB2GRAY).astype(np.float32)
    gc, gr = s.grad_cells
    ch = _cell_histograms(gray[None], s.width // gc, s.bins, (gc, gr))[0]
    ch = ch / (np.sqrt((ch ** 2).sum(-1, keepdims=True)) + 1.0)
    # depth, on a decimated image (nearest, so holes stay holes)
    dsmall = cv2.resize(depth, (s.width, s.height), interpolation=cv2.INTER_NEAREST).astype(np.float32) * 1e-3
    valid = dsmall > 0
    frac = np.array([valid.mean()], np.float32)
    if valid.any():
        dh = np.histogram(np.minimum(dsmall[valid], s.depth_max_m - 1e-6), bins=s.depth_bins,
                          range=(0.0, s.depth_max_m))[0].astype(np.float32)
        dh /= dh.sum()
    else:
        dh = np.zeros(s.depth_bins, np.float32)
    k = s.depth_grid
    dg = np.zeros(k * k, np.float32)
    rs = np.linspace(0, s.height, k + 1).astype(int)
    cs = np.linspace(0, s.width, k + 1).astype(int)
    for a in range(k):
        for b in range(k):
            cellv = dsmall[rs[a]:rs[a + 1], cs[b]:cs[b + 1]]
            v = cellv[cellv > 0]
            dg[a * k + b] = float(np.median(v)) / s.depth_max_m if v.size else 0.0
    return np.concatenate([hs, grid, ch.ravel(), frac, np.sqrt(dh), dg]).astype(np.float32)
