"""Rendering what an Asus Xtion on a teleoperated robot would see.

A cheap, vectorised 2.5-D renderer (numpy + OpenCV, no GPU):

* **Rooms** are rectangular; each supernode gets a cylindrical *panorama*
  (colour + depth) of its walls, floor and ceiling, rendered once with its
  scene's wall paint, floor material and clutter (windows, posters, racks,
  lockers, ...).  A frame is the slice of that panorama the robot's heading
  looks at, so turning pans the background and the same node is always seen
  against the same part of its room.
* **Objects** are upright *sprites* drawn with polygons at a reference scale
  (colour, depth offset, mask, material), one instance per map node (its
  size, colours, style and yaw drawn from the node's own random stream) and
  scaled to the distance at which the robot sees them.  They stand on the
  floor in front of the walls (walls are >= 4.3 m away, objects 0.6-4 m).
* **Depth** follows the Xtion: 0.5-8 m range, disparity-quantised (steps grow
  as Z^2), noise growing with distance, holes at depth edges (the projector's
  shadow to the left of a near object and dropouts along edges), on dark
  surfaces and on shiny ones (screens, glass, chrome, whiteboards).

The camera is 0.8 m above the floor, looking horizontally, with the nominal
Xtion intrinsics (:meth:`semloc.drivers.CameraIntrinsics.xtion`).

Public API: :class:`Renderer` (``render(truth, rng)`` for a walk frame and
``render_view(scene, object_class, distance, rng)`` for labelled training
images), :class:`RenderedFrame`, :func:`true_scene`, :data:`SCENES`,
:data:`CLASSES`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional, Sequence

import cv2
import numpy as np

from semloc.drivers import CameraIntrinsics
from semloc.sim.scenes import scene_of_room

SCENES = ("laboratory", "garage", "classroom", "office", "kitchen", "corridor")
CLASSES = ("door", "chair", "table", "monitor", "cabinet", "shelf", "bicycle", "whiteboard", "sofa", "sink", "bed",
           "refrigerator", "toilet", "potted_plant", "laptop", "oven")

CAMERA_HEIGHT = 0.8  # m above the floor
MIN_WALL = 5.0  # walls are at least this far (range; depth >= 4.37 m at the image edge; objects <= 4 m)
DEPTH_MIN, DEPTH_MAX = 0.5, 8.0  # Xtion range (m): nearer or farther reads 0
BASELINE = 0.075  # projector-camera baseline (m): width of the IR shadow


# --------------------------------------------------------------------------- scene labels
def true_scene(world, supernode_index: int, scene_of: Optional[dict] = None) -> str:
    """The true scene type of supernode ``supernode_index`` of ``world`` by the rule of
    :func:`semloc.sim.scenes.scene_of_room` (preset ``scene:``, else ``scene_of``, else the scene named in its id,
    among the map's scenes, then every scene the renderer knows).

    Raises ValueError naming the supernode when none applies.
    """
    found = scene_of_room(world, supernode_index, scene_of, SCENES)
    if found is None:
        sn = world.supernodes[supernode_index]
        raise ValueError(
            f"supernode {sn.id!r} has no preset scene and its id names no scene type "
            f"({', '.join(world.scenes)}); give one with --scene-of {sn.id}=SCENE"
        )
    return found


@dataclass
class RenderedFrame:
    color: np.ndarray  # H x W x 3 uint8 RGB
    depth: np.ndarray  # H x W uint16 millimetres, 0 = no reading
    objects: list  # [{"class": str, "node": id | None, "bbox": [x, y, w, h], "visible": 0..1}]
    scene: str


# --------------------------------------------------------------------------- helpers
def _rgb(rng, base, jitter=18):
    c = np.asarray(base, float) + rng.uniform(-jitter, jitter, 3)
    return tuple(int(v) for v in np.clip(c, 0, 255))


def _hsv(rng, h, s, v):
    """An RGB colour from H (0-179, OpenCV), S, V (0-255) ranges or values."""
    pick = lambda x: float(rng.uniform(*x)) if isinstance(x, tuple) else float(x)  # noqa: E731
    hsv = np.uint8([[[int(pick(h)) % 180, int(np.clip(pick(s), 0, 255)), int(np.clip(pick(v), 0, 255))]]])
    return tuple(int(c) for c in cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0, 0])


def _shade(c, k):
    return tuple(int(np.clip(v * k, 0, 255)) for v in c)


def _lowres_noise(rng, h, w, cells_h, cells_w, dtype=np.float32):
    small = rng.standard_normal((max(2, cells_h), max(2, cells_w))).astype(dtype)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


MAT_NONE, MAT_SHINY = 0, 1


class _Canvas:
    """A sprite being drawn: coordinates in metres, x right from the left
    edge, y up from the floor; every primitive writes colour, depth offset
    (m, + = farther), mask, material and texture id."""

    TEX_NONE, TEX_WOOD, TEX_FABRIC, TEX_METAL, TEX_PLASTIC = 0, 1, 2, 3, 4

    def __init__(self, w_m: float, h_m: float, ppm: float):
        self.w_m, self.h_m, self.ppm = w_m, h_m, ppm
        self.W = max(2, int(math.ceil(w_m * ppm)))
        self.H = max(2, int(math.ceil(h_m * ppm)))
        self.color = np.zeros((self.H, self.W, 3), np.uint8)
        self.doff = np.zeros((self.H, self.W), np.float32)
        self.mask = np.zeros((self.H, self.W), np.uint8)
        self.mat = np.zeros((self.H, self.W), np.uint8)
        self.tex = np.zeros((self.H, self.W), np.uint8)

    def _p(self, pts):
        a = np.asarray(pts, float)
        out = np.empty_like(a)
        out[:, 0] = a[:, 0] * self.ppm
        out[:, 1] = (self.h_m - a[:, 1]) * self.ppm
        return np.round(out).astype(np.int32)

    def _fill(self, fn, col, d, tex, mat):
        fn(self.color, tuple(int(c) for c in col))
        fn(self.doff, float(d))
        fn(self.mask, 255)
        fn(self.mat, int(mat))
        fn(self.tex, int(tex))

    def poly(self, pts, col, d=0.0, tex=0, mat=0):
        p = [self._p(pts)]
        self._fill(lambda img, c: cv2.fillPoly(img, p, c), col, d, tex, mat)

    def rect(self, x0, y0, x1, y1, col, d=0.0, tex=0, mat=0):
        self.poly([(x0, y0), (x1, y0), (x1, y1), (x0, y1)], col, d, tex, mat)

    def line(self, x0, y0, x1, y1, width, col, d=0.0, tex=0, mat=0):
        p0, p1 = self._p([(x0, y0), (x1, y1)])
        t = max(1, int(round(width * self.ppm)))
        self._fill(lambda img, c: cv2.line(img, tuple(map(int, p0)), tuple(map(int, p1)), c, t), col, d, tex, mat)

    def circle(self, x, y, r, col, d=0.0, width=None, tex=0, mat=0):
        (px, py), = self._p([(x, y)])
        rr = max(1, int(round(r * self.ppm)))
        t = -1 if width is None else max(1, int(round(width * self.ppm)))
        self._fill(lambda img, c: cv2.circle(img, (int(px), int(py)), rr, c, t), col, d, tex, mat)

    def ellipse(self, x, y, rx, ry, col, d=0.0, tex=0, mat=0):
        (px, py), = self._p([(x, y)])
        axes = (max(1, int(round(rx * self.ppm))), max(1, int(round(ry * self.ppm))))
        self._fill(lambda img, c: cv2.ellipse(img, (int(px), int(py)), axes, 0, 0, 360, c, -1), col, d, tex, mat)

    def finish(self, rng, yaw: float = 0.0) -> "_Sprite":
        """Apply textures and the yaw (a horizontal squash by cos(yaw) and a
        depth ramp across the width)."""
        H, W = self.H, self.W
        used = set(np.unique(self.tex).tolist()) - {0}
        if used:
            mult = np.ones((H, W), np.float32)
            yy = np.arange(H, dtype=np.float32)[:, None] / self.ppm
            xx = np.arange(W, dtype=np.float32)[None, :] / self.ppm
            for t in used:
                m = self.tex == t
                if t == self.TEX_WOOD:
                    warp = _lowres_noise(rng, H, W, 4, 3) * 0.6
                    f = 1.0 + 0.09 * np.sin(2 * np.pi * (yy / rng.uniform(0.012, 0.03) + warp)) \
                        + 0.04 * _lowres_noise(rng, H, W, max(2, H // 6), 3)
                elif t == self.TEX_FABRIC:
                    f = 1.0 + 0.07 * rng.standard_normal((H, W)).astype(np.float32) \
                        + 0.06 * _lowres_noise(rng, H, W, max(2, H // 20), max(2, W // 20))
                    f *= 1.0 + 0.05 * np.sign(np.sin(2 * np.pi * (xx + yy) / 0.012))
                elif t == self.TEX_METAL:
                    streak = 1.0 + 0.06 * rng.standard_normal((1, W)).astype(np.float32)
                    f = streak * (1.12 - 0.24 * yy / max(self.h_m, 1e-3))
                else:  # plastic: smooth with a soft highlight
                    f = 1.0 + 0.10 * np.exp(-((xx - self.w_m * 0.35) ** 2) / (2 * (0.25 * self.w_m + 1e-3) ** 2)) \
                        + 0.02 * rng.standard_normal((H, W)).astype(np.float32)
                mult[m] = np.broadcast_to(f, (H, W))[m]
            col = self.color.astype(np.float32) * mult[:, :, None]
            self.color = np.clip(col, 0, 255).astype(np.uint8)
        sprite = _Sprite(self.color, self.doff, self.mask, self.mat, self.w_m, self.h_m)
        if abs(yaw) > 1e-3:
            sprite = sprite.yawed(yaw)
        return sprite


@dataclass
class _Sprite:
    color: np.ndarray
    doff: np.ndarray
    mask: np.ndarray
    mat: np.ndarray
    w_m: float
    h_m: float
    _fill: Optional[float] = None

    @property
    def fill(self) -> float:
        """Fraction of the sprite's bounding rectangle its mask covers (cached)."""
        if self._fill is None:
            self._fill = float(np.count_nonzero(self.mask >= 128)) / max(1, self.mask.size)
        return self._fill

    def yawed(self, yaw: float) -> "_Sprite":
        c = math.cos(yaw)
        W = max(2, int(round(self.color.shape[1] * c)))
        H = self.color.shape[0]
        sz = (W, H)
        color = cv2.resize(self.color, sz, interpolation=cv2.INTER_AREA)
        mask = cv2.resize(self.mask, sz, interpolation=cv2.INTER_NEAREST)
        doff = cv2.resize(self.doff, sz, interpolation=cv2.INTER_NEAREST)
        mat = cv2.resize(self.mat, sz, interpolation=cv2.INTER_NEAREST)
        w_m = self.w_m * c
        ramp = (np.linspace(-w_m / 2, w_m / 2, W, dtype=np.float32) * math.tan(yaw))[None, :]
        doff = doff + ramp
        doff -= float(doff[mask > 0].min()) if mask.any() else 0.0
        return _Sprite(color, doff.astype(np.float32), mask, mat, w_m, self.h_m)


# --------------------------------------------------------------------------- object classes
def _door(rng, ppm):
    w, h = rng.uniform(0.82, 1.0), rng.uniform(1.98, 2.12)
    fr = rng.uniform(0.05, 0.08)
    cv = _Canvas(w + 2 * fr, h + fr, ppm)
    style = rng.choice(["wood", "painted", "metal"], p=[0.45, 0.35, 0.2])
    if style == "wood":
        leaf, tex = _hsv(rng, (8, 18), (110, 190), (90, 170)), _Canvas.TEX_WOOD
    elif style == "painted":
        leaf, tex = _hsv(rng, (0, 179), (40, 140), (110, 200)), _Canvas.TEX_PLASTIC
    else:
        leaf, tex = _rgb(rng, (150, 155, 160), 20), _Canvas.TEX_METAL
    frame = _rgb(rng, (235, 235, 230), 15) if rng.random() < 0.5 else _shade(leaf, 0.6)
    W, H = w + 2 * fr, h + fr
    cv.rect(0, 0, W, H, frame, 0.0, _Canvas.TEX_PLASTIC)
    cv.rect(fr, 0, fr + w, h, leaf, 0.04, tex)
    kind = rng.choice(["panels", "glass", "plain"])
    if kind == "panels":
        for (y0, y1) in ((0.15, 0.95), (1.1, h - 0.15)):
            cv.rect(fr + 0.12, y0, fr + w - 0.12, y1, _shade(leaf, 0.82), 0.05, tex)
            cv.rect(fr + 0.14, y0 + 0.02, fr + w - 0.14, y1 - 0.02, _shade(leaf, 0.95), 0.05, tex)
    elif kind == "glass":
        cv.rect(fr + 0.15, 1.2, fr + w - 0.15, h - 0.2, _rgb(rng, (170, 195, 210), 15), 0.05, 0, MAT_SHINY)
        cv.line(fr + w / 2, 1.2, fr + w / 2, h - 0.2, 0.02, _shade(leaf, 0.7), 0.05)
    if rng.random() < 0.5:
        cv.rect(fr + 0.02, 0.0, fr + w - 0.02, 0.22, _rgb(rng, (185, 185, 180), 10), 0.04, _Canvas.TEX_METAL, MAT_SHINY)
    side = rng.choice([-1, 1])
    hx = fr + (w - 0.1 if side > 0 else 0.1)
    metal = _rgb(rng, (200, 200, 195), 15)
    cv.circle(hx, 1.02, 0.035, metal, 0.0, None, 0, MAT_SHINY)
    cv.rect(min(hx, hx - side * 0.14), 1.0, max(hx, hx - side * 0.14), 1.04, metal, -0.02, 0, MAT_SHINY)
    if rng.random() < 0.6:  # room sign
        cv.rect(fr + w / 2 - 0.12, 1.5, fr + w / 2 + 0.12, 1.6, _rgb(rng, (240, 240, 240), 10), 0.03)
        cv.rect(fr + w / 2 - 0.09, 1.53, fr + w / 2 + 0.05, 1.57, (40, 40, 40), 0.03)
    cv.rect(fr, 0, fr + w, 0.012, (30, 30, 30), 0.06)  # gap under the door
    return cv


def _chair(rng, ppm):
    w = rng.uniform(0.42, 0.52)
    seat_h = rng.uniform(0.43, 0.48)
    office = rng.random() < 0.4
    back_top = rng.uniform(0.85, 1.05) if office else rng.uniform(0.8, 0.92)
    cv = _Canvas(w + 0.16, back_top + 0.02, ppm)
    x0 = 0.08
    if office:
        col, tex = _hsv(rng, (0, 179), (0, 120), (25, 90)), _Canvas.TEX_FABRIC
        metal = _rgb(rng, (60, 60, 65), 15)
        cx = x0 + w / 2
        for dx in (-0.3, -0.15, 0.15, 0.3):
            cv.line(cx, 0.06, cx + dx * 0.9, 0.04, 0.03, metal, 0.1)
            cv.circle(cx + dx * 0.9, 0.03, 0.03, (20, 20, 20), 0.1)
        cv.circle(cx, 0.03, 0.03, (20, 20, 20), 0.0)
        cv.rect(cx - 0.02, 0.05, cx + 0.02, seat_h - 0.04, _rgb(rng, (130, 130, 135), 15), 0.2, _Canvas.TEX_METAL, MAT_SHINY)
        cv.rect(x0 + 0.03, seat_h + 0.08, x0 + w - 0.03, back_top, col, 0.3, tex)
        cv.rect(x0, seat_h - 0.05, x0 + w, seat_h + 0.04, _shade(col, 1.15), 0.0, tex)
        cv.rect(x0 - 0.04, seat_h + 0.12, x0 + 0.02, seat_h + 0.16, metal, 0.1)
        cv.rect(x0 + w - 0.02, seat_h + 0.12, x0 + w + 0.04, seat_h + 0.16, metal, 0.1)
    else:
        col = _hsv(rng, (0, 179), (120, 240), (90, 220))
        tex = _Canvas.TEX_PLASTIC
        metal = _rgb(rng, (170, 170, 170), 40)
        lw = 0.022
        for xl, d in ((x0 + 0.03, 0.35), (x0 + w - 0.03, 0.35)):  # back legs (farther)
            cv.line(xl, 0.0, xl, seat_h, lw, _shade(metal, 0.8), d, _Canvas.TEX_METAL)
            cv.line(xl, seat_h, xl, back_top - 0.05, lw, metal, 0.38, _Canvas.TEX_METAL)
        cv.rect(x0 + 0.01, back_top - 0.3, x0 + w - 0.01, back_top, col, 0.4, tex)
        cv.rect(x0, seat_h - 0.035, x0 + w, seat_h + 0.01, col, 0.0, tex)
        cv.rect(x0 + 0.01, seat_h + 0.01, x0 + w - 0.01, seat_h + 0.04, _shade(col, 1.2), 0.05, tex)
        for xl in (x0 + 0.02, x0 + w - 0.02):  # front legs
            cv.line(xl, 0.0, xl, seat_h - 0.03, lw, metal, 0.0, _Canvas.TEX_METAL)
        if rng.random() < 0.5:
            cv.line(x0 + 0.02, 0.18, x0 + w - 0.02, 0.18, 0.015, metal, 0.02)
    return cv


def _table(rng, ppm):
    w = rng.uniform(1.0, 1.7)
    h = rng.uniform(0.71, 0.77)
    t = rng.uniform(0.03, 0.05)
    cv = _Canvas(w, h, ppm)
    top = (_hsv(rng, (10, 20), (60, 150), (150, 215)) if rng.random() < 0.55 else _rgb(rng, (215, 215, 210), 25))
    leg = _rgb(rng, (90, 90, 95), 50)
    style = rng.choice(["legs", "panel", "frame"])
    lw = rng.uniform(0.03, 0.05)
    if style == "legs" or style == "frame":
        for xl in (0.12, w - 0.12):
            cv.rect(xl - lw / 2, 0, xl + lw / 2, h - t, _shade(leg, 0.75), 0.7, _Canvas.TEX_METAL)
        for xl in (lw / 2 + 0.02, w - lw / 2 - 0.02):
            cv.rect(xl - lw / 2, 0, xl + lw / 2, h - t, leg, 0.0, _Canvas.TEX_METAL)
        if style == "frame":
            cv.rect(0.02, h - t - 0.08, w - 0.02, h - t, _shade(leg, 0.9), 0.01, _Canvas.TEX_METAL)
            cv.rect(0.02, 0.12, w - 0.02, 0.15, _shade(leg, 0.8), 0.35)
    else:
        for xl in (0.0, w - 0.04):
            cv.rect(xl, 0, xl + 0.04, h - t, top, 0.0, _Canvas.TEX_WOOD)
        cv.rect(0.04, 0.25, w - 0.04, h - t, _shade(top, 0.7), 0.45, _Canvas.TEX_WOOD)
    cv.rect(0, h - t, w, h, top, 0.0, _Canvas.TEX_WOOD)
    cv.rect(0, h - t, w, h - t + 0.006, _shade(top, 0.6), 0.0)
    return cv


def _monitor(rng, ppm):
    sw = rng.uniform(0.5, 0.68)
    sh = sw * rng.choice([9 / 16, 10 / 16, 0.62])
    bottom = rng.uniform(0.86, 0.98)
    bez = rng.uniform(0.012, 0.025)
    W = sw + 2 * bez
    cv = _Canvas(max(W, 0.56), bottom + sh + 2 * bez, ppm)
    x0 = (cv.w_m - W) / 2
    frame = _rgb(rng, (25, 25, 28), 12) if rng.random() < 0.75 else _rgb(rng, (175, 178, 182), 12)
    cx = cv.w_m / 2
    # floor stand: tripod feet and a pole
    pole = _rgb(rng, (60, 60, 62), 15)
    cv.line(cx, 0.03, cx - 0.27, 0.0, 0.035, pole, 0.05)
    cv.line(cx, 0.03, cx + 0.27, 0.0, 0.035, pole, 0.05)
    cv.rect(cx - 0.025, 0.0, cx + 0.025, bottom + 0.05, pole, 0.08, _Canvas.TEX_METAL)
    cv.rect(x0, bottom, x0 + W, bottom + sh + 2 * bez, frame, 0.0, _Canvas.TEX_PLASTIC)
    # screen content: a desktop
    bg = _hsv(rng, (0, 179), (60, 230), (50, 220))
    sx0, sy0, sx1, sy1 = x0 + bez, bottom + bez, x0 + bez + sw, bottom + bez + sh
    cv.rect(sx0, sy0, sx1, sy1, bg, 0.0, 0, MAT_SHINY)
    for _ in range(int(rng.integers(1, 4))):
        ww, hh = rng.uniform(0.3, 0.7) * sw, rng.uniform(0.3, 0.7) * sh
        ax, ay = sx0 + rng.uniform(0, sw - ww), sy0 + rng.uniform(0.06, 1.0) * (sh - hh)
        cv.rect(ax, ay, ax + ww, ay + hh, _rgb(rng, (235, 235, 235), 20), 0.0, 0, MAT_SHINY)
        cv.rect(ax, ay + hh - 0.02, ax + ww, ay + hh, _hsv(rng, (100, 120), (100, 200), (120, 220)), 0.0, 0, MAT_SHINY)
        for k in range(int(rng.integers(2, 6))):
            ly = ay + hh - 0.04 - k * 0.025
            if ly > ay + 0.01:
                cv.rect(ax + 0.015, ly - 0.006, ax + ww * rng.uniform(0.4, 0.95), ly, (60, 60, 60), 0.0, 0, MAT_SHINY)
    cv.rect(sx0, sy0, sx1, sy0 + 0.025, _rgb(rng, (40, 40, 50), 15), 0.0, 0, MAT_SHINY)  # taskbar
    if rng.random() < 0.6:
        cv.circle(x0 + W - 0.03, bottom + bez / 2, 0.004, (60, 200, 255), 0.0)
    return cv


def _cabinet(rng, ppm):
    w = rng.uniform(0.5, 1.0)
    h = rng.uniform(0.95, 1.9)
    depth = 0.45
    metal = rng.random() < 0.6
    col = (_hsv(rng, (0, 179), (0, 70), (120, 200)) if metal else _hsv(rng, (10, 20), (90, 170), (100, 180)))
    tex = _Canvas.TEX_METAL if metal else _Canvas.TEX_WOOD
    side_w = 0.12
    cv = _Canvas(w + side_w, h, ppm)
    left = rng.random() < 0.5
    fx0 = side_w if left else 0.0
    sx0 = 0.0 if left else w
    cv.poly([(sx0, 0), (sx0 + side_w, 0), (sx0 + side_w, h), (sx0, h - 0.03)] if left else
            [(sx0, 0), (sx0 + side_w, 0), (sx0 + side_w, h - 0.03), (sx0, h)], _shade(col, 0.7), 0.2, tex)
    cv.rect(fx0, 0, fx0 + w, h, col, 0.0, tex)
    cv.rect(fx0, 0, fx0 + w, 0.07, _shade(col, 0.45), 0.01)
    handle = _rgb(rng, (205, 205, 200), 15) if metal else _rgb(rng, (60, 50, 40), 10)
    if rng.random() < 0.5:  # drawers
        n = int(rng.integers(2, 5))
        dh = (h - 0.09) / n
        for i in range(n):
            y0 = 0.08 + i * dh
            cv.rect(fx0 + 0.02, y0 + 0.01, fx0 + w - 0.02, y0 + dh - 0.01, _shade(col, 1.05), 0.0, tex)
            cv.rect(fx0 + w / 2 - 0.08, y0 + dh * 0.62, fx0 + w / 2 + 0.08, y0 + dh * 0.62 + 0.025, handle, -0.02, 0,
                    MAT_SHINY)
            cv.rect(fx0 + w / 2 - 0.04, y0 + dh * 0.78, fx0 + w / 2 + 0.04, y0 + dh * 0.86, (235, 235, 225), 0.0)
    else:  # two doors
        cv.rect(fx0 + w / 2 - 0.006, 0.07, fx0 + w / 2 + 0.006, h - 0.02, _shade(col, 0.4), 0.0)
        for xh in (fx0 + w / 2 - 0.05, fx0 + w / 2 + 0.035):
            cv.rect(xh, h * 0.45, xh + 0.015, h * 0.45 + 0.16, handle, -0.02, 0, MAT_SHINY)
        if rng.random() < 0.5:
            cv.rect(fx0 + w / 2 + 0.05, h * 0.45 + 0.2, fx0 + w / 2 + 0.08, h * 0.45 + 0.23, (40, 40, 40), 0.0)
    return cv


def _shelf(rng, ppm):
    w = rng.uniform(0.7, 1.2)
    h = rng.uniform(1.4, 2.0)
    rack = rng.random() < 0.35  # metal rack with boxes (garage) vs bookcase
    cv = _Canvas(w, h, ppm)
    frame = _hsv(rng, (5, 25), (120, 230), (150, 240)) if rack else _hsv(rng, (10, 22), (70, 180), (80, 200))
    back = _shade(frame, 0.45) if not rack else (45, 45, 48)
    n = int(rng.integers(4, 7))
    t = 0.025
    cv.rect(0, 0, w, h, back, 0.3, _Canvas.TEX_WOOD if not rack else 0)
    gap = (h - t) / n
    for i in range(n):
        y0 = i * gap + t
        x = 0.04
        while x < w - 0.06:
            if rack:
                bw, bh = rng.uniform(0.15, 0.35), rng.uniform(0.4, 0.85) * (gap - t)
                c = _hsv(rng, (10, 20), (90, 150), (120, 190)) if rng.random() < 0.7 else _hsv(rng, (0, 179), (150, 240), (120, 230))
                if x + bw < w - 0.04:
                    cv.rect(x, y0, x + bw, y0 + bh, c, 0.1, _Canvas.TEX_PLASTIC)
                    cv.rect(x, y0 + bh * 0.55, x + bw, y0 + bh * 0.62, _shade(c, 0.75), 0.1)
                x += bw + rng.uniform(0.02, 0.12)
            else:
                bw = rng.uniform(0.02, 0.06)
                bh = rng.uniform(0.55, 0.92) * (gap - t)
                if rng.random() < 0.08:
                    x += rng.uniform(0.05, 0.15)
                    continue
                if x + bw < w - 0.04:
                    c = _hsv(rng, (0, 179), (80, 240), (50, 220))
                    cv.rect(x, y0, x + bw, y0 + bh, c, 0.06 + rng.uniform(0, 0.05))
                    cv.rect(x, y0 + bh * 0.8, x + bw, y0 + bh * 0.85, _shade(c, 1.4), 0.06)
                x += bw + 0.003
        cv.rect(0, y0 - t, w, y0, frame, 0.0, _Canvas.TEX_METAL if rack else _Canvas.TEX_WOOD)
    cv.rect(0, h - t, w, h, frame, 0.0, _Canvas.TEX_METAL if rack else _Canvas.TEX_WOOD)
    side = 0.035
    for x in (0.0, w - side):
        cv.rect(x, 0, x + side, h, frame, 0.0, _Canvas.TEX_METAL if rack else _Canvas.TEX_WOOD)
        if rack:
            for yy in np.arange(0.05, h, 0.05):
                cv.rect(x + 0.012, yy, x + 0.022, yy + 0.015, (30, 30, 30), 0.0)
    return cv


def _bicycle(rng, ppm):
    r = rng.uniform(0.31, 0.36)
    wb = rng.uniform(1.0, 1.1)  # wheelbase
    L = wb + 2 * r + 0.04
    top = 2 * r + 0.38
    cv = _Canvas(L, top, ppm)
    flip = rng.random() < 0.5
    X = (lambda x: L - x) if flip else (lambda x: x)
    rear, front = (r + 0.02, r), (r + 0.02 + wb, r)
    frame = _hsv(rng, (0, 179), (150, 250), (100, 230))
    tyre = _rgb(rng, (22, 22, 22), 6)
    rim = _rgb(rng, (190, 190, 195), 20)
    tube = 0.032
    for (wx, wy) in (rear, front):
        cv.circle(X(wx), wy, r, tyre, 0.02, 0.045)
        cv.circle(X(wx), wy, r - 0.035, rim, 0.02, 0.012, 0, MAT_SHINY)
        for a in np.linspace(0, np.pi, 9, endpoint=False):
            dx, dy = (r - 0.04) * math.cos(a), (r - 0.04) * math.sin(a)
            cv.line(X(wx - dx), wy - dy, X(wx + dx), wy + dy, 0.004, rim, 0.02)
        cv.circle(X(wx), wy, 0.03, rim, 0.02, None, 0, MAT_SHINY)
    bb = (rear[0] + wb * 0.42, r - 0.03)
    seat_top = (rear[0] + wb * 0.3, 2 * r + 0.22)
    head = (front[0] - 0.16, 2 * r + 0.2)
    head_lo = (front[0] - 0.12, 2 * r + 0.05)
    for a, b in ((rear, bb), (rear, seat_top), (bb, seat_top), (bb, head_lo), (seat_top, head), (head, head_lo)):
        cv.line(X(a[0]), a[1], X(b[0]), b[1], tube, frame, 0.0)
    cv.line(X(head_lo[0]), head_lo[1], X(front[0]), front[1], 0.025, _shade(frame, 0.8), 0.0)
    cv.line(X(seat_top[0]), seat_top[1], X(seat_top[0] - 0.03), seat_top[1] + 0.1, 0.02, rim, 0.0)
    cv.poly([(X(seat_top[0] - 0.15), seat_top[1] + 0.1), (X(seat_top[0] + 0.1), seat_top[1] + 0.12),
             (X(seat_top[0] + 0.1), seat_top[1] + 0.15), (X(seat_top[0] - 0.15), seat_top[1] + 0.15)],
            (25, 25, 25), 0.0, _Canvas.TEX_FABRIC)
    hb = (head[0] + 0.02, head[1] + 0.12)
    cv.line(X(head[0]), head[1], X(hb[0]), hb[1], 0.025, rim, 0.0)
    cv.line(X(hb[0] - 0.12), hb[1] + 0.02, X(hb[0] + 0.05), hb[1], 0.03, (30, 30, 30), -0.1)
    cv.circle(X(bb[0]), bb[1], 0.07, rim, 0.0, 0.015, 0, MAT_SHINY)
    cv.line(X(bb[0]), bb[1], X(rear[0]), rear[1] + 0.02, 0.008, (50, 50, 50), 0.0)
    return cv


def _whiteboard(rng, ppm):
    w = rng.uniform(1.2, 1.8)
    bh = rng.uniform(0.85, 1.2)
    b0 = rng.uniform(0.75, 0.88)
    fr = 0.03
    cv = _Canvas(w + 0.1, b0 + bh + 0.05, ppm)
    metal = _rgb(rng, (185, 188, 192), 12)
    x0 = 0.05
    for xl in (x0 + 0.02, x0 + w - 0.02):  # stand legs and feet with castors
        cv.rect(xl - 0.02, 0.05, xl + 0.02, b0 + bh * 0.5, metal, 0.05, _Canvas.TEX_METAL, MAT_SHINY)
        cv.rect(xl - 0.3 if xl > x0 + w / 2 else xl - 0.05, 0.05, xl + 0.05 if xl > x0 + w / 2 else xl + 0.3,
                0.09, metal, 0.05, _Canvas.TEX_METAL)
        cv.circle(xl, 0.03, 0.03, (25, 25, 25), 0.05)
    cv.rect(x0, b0, x0 + w, b0 + bh, metal, 0.0, _Canvas.TEX_METAL, MAT_SHINY)
    surf = _rgb(rng, (242, 244, 246), 8)
    cv.rect(x0 + fr, b0 + fr, x0 + w - fr, b0 + bh - fr, surf, 0.0)
    # specular highlight (shiny: depth holes)
    hx = x0 + rng.uniform(0.25, 0.75) * w
    cv.ellipse(hx, b0 + bh * rng.uniform(0.4, 0.8), w * 0.12, bh * 0.25, (255, 255, 255), 0.0, 0, MAT_SHINY)
    for _ in range(int(rng.integers(3, 9))):  # marker writing
        c = [(20, 40, 160), (20, 20, 20), (180, 30, 30), (20, 130, 50)][int(rng.integers(4))]
        y = b0 + fr + rng.uniform(0.1, 0.9) * (bh - 2 * fr)
        xs = x0 + fr + rng.uniform(0.05, 0.5) * w
        n = int(rng.integers(3, 10))
        pts = [(xs + k * 0.05, y + rng.uniform(-0.02, 0.02)) for k in range(n)]
        for a, b in zip(pts[:-1], pts[1:]):
            if b[0] < x0 + w - fr - 0.02:
                cv.line(a[0], a[1], b[0], b[1], 0.006, c, 0.0)
    cv.rect(x0 + 0.1, b0 - 0.03, x0 + w - 0.1, b0, metal, -0.05, _Canvas.TEX_METAL)  # marker tray
    return cv


def _sofa(rng, ppm):
    w = rng.uniform(1.5, 2.2)
    back = rng.uniform(0.78, 0.92)
    seat = rng.uniform(0.4, 0.46)
    arm = rng.uniform(0.55, 0.65)
    aw = rng.uniform(0.12, 0.2)
    cv = _Canvas(w, back, ppm)
    col = _hsv(rng, (0, 179), (40, 170), (50, 170))
    tex = _Canvas.TEX_FABRIC
    leg = _rgb(rng, (50, 35, 25), 10)
    for xl in (aw * 0.5, w - aw * 0.5):
        cv.rect(xl - 0.03, 0, xl + 0.03, 0.1, leg, 0.05)
    cv.rect(aw * 0.6, seat, w - aw * 0.6, back, _shade(col, 0.85), 0.55, tex)
    n = int(rng.integers(2, 4))
    cw = (w - 2 * aw) / n
    for i in range(n):
        x = aw + i * cw
        cv.rect(x + 0.01, seat + 0.1, x + cw - 0.01, back - 0.04, _shade(col, 0.95), 0.45, tex)
    cv.rect(aw * 0.6, 0.09, w - aw * 0.6, seat - 0.1, _shade(col, 0.8), 0.0, tex)
    for i in range(n):
        x = aw + i * cw
        cv.rect(x + 0.005, seat - 0.12, x + cw - 0.005, seat + 0.03, _shade(col, 1.1), 0.02, tex)
    for x0 in (0.0, w - aw):
        cv.rect(x0, 0.09, x0 + aw, arm - 0.03, col, 0.0, tex)
        cv.ellipse(x0 + aw / 2, arm - 0.04, aw / 2, 0.04, _shade(col, 1.1), 0.0, tex)
    if rng.random() < 0.6:  # a cushion
        cc = _hsv(rng, (0, 179), (80, 220), (120, 230))
        x = aw + rng.uniform(0.05, 0.4)
        cv.rect(x, seat + 0.03, x + 0.35, seat + 0.33, cc, 0.3, tex)
    return cv


def _sink(rng, ppm):
    if rng.random() < 0.5:  # pedestal washbasin with mirror
        w = rng.uniform(0.5, 0.65)
        cv = _Canvas(w + 0.1, 1.75, ppm)
        x0 = 0.05
        ceramic = _rgb(rng, (240, 240, 236), 8)
        cx = x0 + w / 2
        cv.poly([(cx - 0.09, 0), (cx + 0.09, 0), (cx + 0.06, 0.68), (cx - 0.06, 0.68)], _shade(ceramic, 0.93), 0.1,
                _Canvas.TEX_PLASTIC)
        cv.ellipse(cx, 0.78, w / 2, 0.1, ceramic, 0.0, _Canvas.TEX_PLASTIC)
        cv.rect(x0, 0.78, x0 + w, 0.86, ceramic, 0.0, _Canvas.TEX_PLASTIC)
        chrome = _rgb(rng, (200, 205, 210), 10)
        cv.rect(cx - 0.015, 0.86, cx + 0.015, 0.98, chrome, 0.15, _Canvas.TEX_METAL, MAT_SHINY)
        cv.rect(cx - 0.015, 0.96, cx + 0.09, 0.985, chrome, 0.12, _Canvas.TEX_METAL, MAT_SHINY)
        cv.rect(cx - 0.05, 0.87, cx + 0.05, 0.9, chrome, 0.15, 0, MAT_SHINY)
        m0 = rng.uniform(1.12, 1.22)
        cv.rect(x0 - 0.02, m0, x0 + w + 0.02, 1.75, _rgb(rng, (120, 120, 125), 15), 0.2)
        cv.rect(x0, m0 + 0.02, x0 + w, 1.73, _rgb(rng, (165, 185, 195), 15), 0.2, 0, MAT_SHINY)
        return cv
    w = rng.uniform(0.8, 1.2)
    cv = _Canvas(w, 1.4, ppm)
    unit = _rgb(rng, (235, 235, 230), 15) if rng.random() < 0.5 else _hsv(rng, (12, 20), (80, 160), (130, 200))
    tiles = _rgb(rng, (225, 230, 228), 20)
    cv.rect(0, 0.9, w, 1.4, tiles, 0.6)
    for yy in np.arange(0.9, 1.4, 0.1):
        cv.rect(0, yy, w, yy + 0.006, _shade(tiles, 0.75), 0.6)
    for xx in np.arange(0, w, 0.1):
        cv.rect(xx, 0.9, xx + 0.006, 1.4, _shade(tiles, 0.75), 0.6)
    cv.rect(0, 0, w, 0.86, unit, 0.02, _Canvas.TEX_PLASTIC)
    cv.rect(0, 0, w, 0.08, _shade(unit, 0.4), 0.05)
    cv.rect(w / 2 - 0.005, 0.08, w / 2 + 0.005, 0.84, _shade(unit, 0.6), 0.02)
    for xh in (w / 2 - 0.06, w / 2 + 0.04):
        cv.rect(xh, 0.6, xh + 0.02, 0.75, (150, 150, 150), 0.0, 0, MAT_SHINY)
    top = _rgb(rng, (60, 60, 62), 30) if rng.random() < 0.6 else _rgb(rng, (220, 215, 205), 15)
    cv.rect(0, 0.86, w, 0.91, top, 0.0, _Canvas.TEX_PLASTIC)
    cv.rect(0.1, 0.905, w - 0.1, 0.92, (170, 175, 180), 0.05, 0, MAT_SHINY)  # basin rim
    chrome = _rgb(rng, (205, 208, 212), 8)
    fx = w * rng.uniform(0.4, 0.6)
    cv.rect(fx - 0.015, 0.91, fx + 0.015, 1.2, chrome, 0.3, _Canvas.TEX_METAL, MAT_SHINY)
    cv.ellipse(fx + 0.08, 1.2, 0.09, 0.03, chrome, 0.3, 0, MAT_SHINY)
    cv.rect(fx + 0.15, 1.06, fx + 0.18, 1.2, chrome, 0.25, 0, MAT_SHINY)
    if rng.random() < 0.6:  # washing-up liquid
        bx = w * rng.uniform(0.1, 0.25)
        cv.rect(bx, 0.91, bx + 0.06, 1.12, _hsv(rng, (30, 100), (150, 250), (120, 230)), 0.25, _Canvas.TEX_PLASTIC)
    return cv


def _bed(rng, ppm):
    L = rng.uniform(1.9, 2.1)
    top = rng.uniform(0.5, 0.6)
    head_h = rng.uniform(0.95, 1.2)
    cv = _Canvas(L + 0.06, head_h, ppm)
    wood = _hsv(rng, (8, 20), (90, 190), (60, 160))
    left = rng.random() < 0.5
    hx0 = 0.0 if left else L
    x0, x1 = (0.06, L + 0.06) if left else (0.0, L)
    cv.rect(hx0, 0, hx0 + 0.06, head_h, wood, 0.2, _Canvas.TEX_WOOD)
    cv.rect(x0, 0.0, x1, 0.08, _shade(wood, 0.7), 0.1)
    for xl in (x0 + 0.02, x1 - 0.06):
        cv.rect(xl, 0, xl + 0.04, 0.1, _shade(wood, 0.5), 0.0)
    cv.rect(x0, 0.1, x1, 0.3, wood, 0.0, _Canvas.TEX_WOOD)
    sheet = _rgb(rng, (240, 240, 235), 10)
    cv.rect(x0, 0.3, x1, top, sheet, 0.0, _Canvas.TEX_FABRIC)
    blanket = _hsv(rng, (0, 179), (60, 200), (80, 210))
    bx = (x0 + (x1 - x0) * 0.33, x1) if left else (x0, x1 - (x1 - x0) * 0.33)
    cv.rect(bx[0], 0.2, bx[1], top + 0.05, blanket, -0.02, _Canvas.TEX_FABRIC)
    for k in range(int(rng.integers(0, 6))):  # stripes
        yy = 0.25 + k * 0.07
        if yy < top:
            cv.rect(bx[0], yy, bx[1], yy + 0.02, _shade(blanket, 0.7), -0.02)
    px = x0 + 0.06 if left else x1 - 0.56
    cv.ellipse(px + 0.25, top + 0.08, 0.26, 0.09, _rgb(rng, (245, 245, 245), 8), 0.2, _Canvas.TEX_FABRIC)
    return cv


def _refrigerator(rng, ppm):
    w, h = rng.uniform(0.6, 0.9), rng.uniform(1.6, 1.95)
    cv = _Canvas(w, h, ppm)
    body = _rgb(rng, (236, 236, 232), 10) if rng.random() < 0.6 else _rgb(rng, (175, 180, 186), 15)
    steel = body[0] < 200  # brushed steel (diffuse enough for the projector) or white enamel
    cv.rect(0, 0.03, w, h, body, 0.0, _Canvas.TEX_METAL if steel else _Canvas.TEX_PLASTIC)
    cv.rect(0.03, 0.0, w - 0.03, 0.05, _shade(body, 0.35), 0.05)  # plinth grille
    split = h * rng.uniform(0.55, 0.68)  # freezer below or above
    cv.rect(0, split - 0.008, w, split + 0.008, _shade(body, 0.55), 0.01)
    side = w - 0.06 if rng.random() < 0.5 else 0.035
    handle = _rgb(rng, (150, 152, 158), 20)
    cv.rect(side, split + 0.1, side + 0.025, split + 0.5, handle, -0.03, _Canvas.TEX_METAL, MAT_SHINY)
    cv.rect(side, split - 0.45, side + 0.025, split - 0.1, handle, -0.03, _Canvas.TEX_METAL, MAT_SHINY)
    for _ in range(int(rng.integers(0, 5))):  # magnets and notes
        x, y = rng.uniform(0.08, w - 0.2), rng.uniform(split + 0.15, h - 0.2)
        cv.rect(x, y, x + rng.uniform(0.07, 0.15), y + rng.uniform(0.08, 0.16), _hsv(rng, (0, 179), (0, 120),
                (170, 250)), -0.005)
    return cv


def _toilet(rng, ppm):
    w = rng.uniform(0.36, 0.44)
    cv = _Canvas(w + 0.08, rng.uniform(0.75, 0.85), ppm)
    ceramic = _rgb(rng, (242, 242, 238), 6)
    cx = cv.w_m / 2
    tank_y = rng.uniform(0.4, 0.45)
    cv.rect(cx - w / 2 - 0.02, tank_y, cx + w / 2 + 0.02, cv.h_m - 0.02, ceramic, 0.45, _Canvas.TEX_PLASTIC)
    cv.rect(cx - w / 2 - 0.03, cv.h_m - 0.04, cx + w / 2 + 0.03, cv.h_m, _shade(ceramic, 0.95), 0.43,
            _Canvas.TEX_PLASTIC)
    cv.rect(cx - 0.03, cv.h_m - 0.035, cx + 0.03, cv.h_m - 0.005, (190, 192, 196), 0.42, 0, MAT_SHINY)  # flush
    cv.poly([(cx - 0.11, 0), (cx + 0.11, 0), (cx + 0.14, 0.3), (cx - 0.14, 0.3)], _shade(ceramic, 0.9), 0.1,
            _Canvas.TEX_PLASTIC)
    cv.ellipse(cx, 0.36, w / 2, 0.07, ceramic, 0.0, _Canvas.TEX_PLASTIC)
    seat = ceramic if rng.random() < 0.7 else _rgb(rng, (60, 60, 62), 15)
    cv.ellipse(cx, 0.4, w / 2 - 0.01, 0.035, seat, -0.01, _Canvas.TEX_PLASTIC)
    cv.rect(cx - w / 2 + 0.03, 0.39, cx + w / 2 - 0.03, 0.41, _shade(seat, 0.8), -0.01)
    return cv


def _potted_plant(rng, ppm):
    pw, ph = rng.uniform(0.28, 0.42), rng.uniform(0.25, 0.4)
    h = ph + rng.uniform(0.55, 1.1)
    fw = min(0.75, pw + rng.uniform(0.2, 0.35))
    cv = _Canvas(fw, h, ppm)
    cx = fw / 2
    pot = _hsv(rng, (5, 18), (120, 200), (110, 190)) if rng.random() < 0.6 else _rgb(rng, (225, 225, 220), 20)
    cv.poly([(cx - pw * 0.4, 0), (cx + pw * 0.4, 0), (cx + pw / 2, ph), (cx - pw / 2, ph)], pot, 0.05,
            _Canvas.TEX_PLASTIC)
    cv.rect(cx - pw / 2 - 0.01, ph - 0.04, cx + pw / 2 + 0.01, ph, _shade(pot, 0.85), 0.04)
    green = _hsv(rng, (38, 75), (110, 220), (60, 150))
    cv.rect(cx - 0.012, ph, cx + 0.012, ph + (h - ph) * 0.5, _hsv(rng, (15, 25), (80, 150), (50, 100)), 0.15)
    for _ in range(int(rng.integers(14, 26))):  # leaves: ellipses around the stem
        x = cx + rng.normal(0, fw / 5)
        y = ph + rng.uniform(0.15, 0.95) * (h - ph - 0.08)
        cv.ellipse(float(np.clip(x, 0.06, fw - 0.06)), y, rng.uniform(0.04, 0.09), rng.uniform(0.02, 0.05),
                   _shade(green, rng.uniform(0.75, 1.25)), float(rng.uniform(0.0, 0.3)), _Canvas.TEX_FABRIC)
    return cv


def _laptop(rng, ppm):
    # an open laptop on a small side table (seen from 1-4 m a laptop on the floor would be a few pixels)
    tw, th = rng.uniform(0.45, 0.6), rng.uniform(0.68, 0.76)
    cv = _Canvas(tw, th + 0.3, ppm)
    wood = _hsv(rng, (8, 22), (60, 170), (90, 200))
    cv.rect(0, th - 0.03, tw, th, wood, 0.0, _Canvas.TEX_WOOD)
    for x in (0.03, tw - 0.06):
        cv.rect(x, 0, x + 0.03, th - 0.03, _shade(wood, 0.7), 0.05)
    lw = rng.uniform(0.3, 0.38)
    x0 = (tw - lw) / 2
    shell = _rgb(rng, (190, 192, 196), 20) if rng.random() < 0.5 else _rgb(rng, (45, 45, 50), 10)
    cv.rect(x0 - 0.01, th, x0 + lw + 0.01, th + 0.018, shell, 0.1, _Canvas.TEX_PLASTIC)  # base
    sh = lw * rng.uniform(0.6, 0.68)
    cv.rect(x0, th + 0.018, x0 + lw, th + 0.018 + sh, shell, 0.2, _Canvas.TEX_PLASTIC)  # lid
    bez = 0.012
    screen = _hsv(rng, (0, 179), (40, 200), (90, 230))
    cv.rect(x0 + bez, th + 0.018 + bez, x0 + lw - bez, th + 0.018 + sh - bez, screen, 0.2, 0, MAT_SHINY)
    for k in range(int(rng.integers(2, 5))):  # windows on the desktop
        ww, hh = rng.uniform(0.3, 0.6) * lw, rng.uniform(0.3, 0.6) * sh
        ax = x0 + bez + rng.uniform(0, lw - 2 * bez - ww)
        ay = th + 0.018 + bez + rng.uniform(0, sh - 2 * bez - hh)
        cv.rect(ax, ay, ax + ww, ay + hh, _rgb(rng, (235, 235, 235), 20), 0.2, 0, MAT_SHINY)
    return cv


def _oven(rng, ppm):
    w, h = rng.uniform(0.58, 0.75), rng.uniform(0.85, 0.92)
    cv = _Canvas(w, h, ppm)
    body = _rgb(rng, (235, 235, 230), 10) if rng.random() < 0.5 else _rgb(rng, (70, 72, 76), 15)
    cv.rect(0, 0, w, h, body, 0.0, _Canvas.TEX_METAL)
    cv.rect(0, 0, w, 0.08, _shade(body, 0.5), 0.04)  # drawer / plinth
    panel = _rgb(rng, (40, 40, 44), 10)
    cv.rect(0, h - 0.12, w, h - 0.02, panel, 0.0, _Canvas.TEX_PLASTIC)
    for k in range(int(rng.integers(3, 6))):  # knobs
        x = w * (k + 1) / 6.5
        cv.circle(x, h - 0.07, 0.018, (205, 205, 208), -0.02, None, 0, MAT_SHINY)
    cv.rect(0.0, h - 0.02, w, h, _rgb(rng, (30, 30, 32), 8), 0.3)  # the hob's edge
    cv.rect(0.05, 0.14, w - 0.05, h - 0.2, _shade(body, 0.85), 0.0)  # door
    cv.rect(0.09, 0.2, w - 0.09, h - 0.3, (25, 22, 20), 0.02, 0, MAT_SHINY)  # window
    if rng.random() < 0.5:
        cv.rect(0.12, 0.24, w - 0.12, 0.3, (200, 120, 40), 0.3)  # a lit element inside
    cv.rect(0.08, h - 0.25, w - 0.08, h - 0.23, (200, 200, 205), -0.04, _Canvas.TEX_METAL, MAT_SHINY)  # handle
    return cv


_DRAW = {"door": _door, "chair": _chair, "table": _table, "monitor": _monitor, "cabinet": _cabinet,
         "shelf": _shelf, "bicycle": _bicycle, "whiteboard": _whiteboard, "sofa": _sofa, "sink": _sink, "bed": _bed,
         "refrigerator": _refrigerator, "toilet": _toilet, "potted_plant": _potted_plant, "laptop": _laptop,
         "oven": _oven}
_MAX_YAW = {"door": 0.35, "bicycle": 0.45, "whiteboard": 0.4, "bed": 0.3, "sofa": 0.4}


def make_sprite(object_class: str, rng: np.random.Generator, ppm: float) -> _Sprite:
    """One random instance of a class drawn at ``ppm`` pixels per metre."""
    try:
        draw = _DRAW[object_class]
    except KeyError:
        raise ValueError(f"unknown object class {object_class!r}; the renderer knows {', '.join(CLASSES)}") from None
    cv = draw(rng, ppm)
    my = _MAX_YAW.get(object_class, 0.5)
    return cv.finish(rng, yaw=float(rng.uniform(-my, my)))


# --------------------------------------------------------------------------- rooms (panoramas)
# Each scene TYPE has its own characteristic look (wall paint, floor, clutter,
# light), drawn from a type-specific distribution with moderate per-room
# variation, so a scene classifier trained on some rooms generalises to others.
# Laboratories and classrooms deliberately overlap (shared off-white walls and
# grey lino, chairs and tables, windows and noticeboards in both) so they are
# confused at times, as in the paper.
_SHARED_WHITE = (230, 230, 224)
_WALLS = {
    "laboratory": ([(206, 214, 220), (196, 210, 222), _SHARED_WHITE, (214, 214, 214), (226, 220, 200)],
                   [3, 2, 3, 2, 1]),
    "classroom": ([(232, 224, 190), (226, 220, 200), _SHARED_WHITE, (216, 224, 200), (206, 214, 220)],
                  [3, 2, 3, 1, 1]),
    "garage": ([(150, 150, 145), (150, 82, 62), (120, 125, 130), (100, 100, 96)], [3, 2, 2, 1]),
    "office": ([(225, 215, 195), (205, 215, 230), (238, 238, 236), (222, 205, 200), (214, 222, 205)], [3, 2, 2, 1, 1]),
    "kitchen": ([(242, 242, 236), (232, 222, 168), (200, 226, 200), (240, 215, 190)], [3, 2, 2, 1]),
    "corridor": ([(196, 210, 186), (216, 204, 182), (226, 226, 220), (190, 200, 215)], [2, 2, 2, 1]),
}
_FLOORS = {  # (kind, colour, weight)
    "laboratory": [("lino", (150, 158, 164), 3), ("lino", (132, 146, 150), 1), ("lino", (168, 168, 162), 3),
                   ("lino", (186, 176, 156), 1)],
    "classroom": [("lino", (186, 176, 156), 3), ("wood", (170, 120, 80), 1), ("lino", (168, 168, 162), 3),
                  ("lino", (150, 158, 164), 1)],
    "garage": [("concrete", (112, 112, 106), 1), ("concrete", (96, 98, 96), 1)],
    "office": [("carpet", (78, 88, 120), 1), ("carpet", (100, 100, 100), 1), ("carpet", (118, 98, 80), 1),
               ("wood", (160, 112, 74), 1)],
    "kitchen": [("checker", (222, 222, 216), 1), ("checker", (178, 96, 64), 1), ("tiles", (200, 196, 186), 1)],
    "corridor": [("terrazzo", (186, 180, 170), 1), ("terrazzo", (160, 160, 152), 1), ("lino", (150, 150, 140), 1)],
}
# light: (gain range, colour cast of the lamps as an RGB factor, per-room jitter of the cast)
_LIGHT = {"laboratory": ((0.85, 1.15), (0.98, 1.0, 1.03)), "classroom": ((0.85, 1.15), (1.02, 1.0, 0.97)),
          "garage": ((0.75, 1.0), (1.0, 1.0, 0.98)), "office": ((0.85, 1.1), (1.03, 1.0, 0.96)),
          "kitchen": ((0.9, 1.15), (1.0, 1.0, 1.0)), "corridor": ((0.8, 1.05), (1.0, 1.01, 1.0))}
_ROOM_SIZE = {"laboratory": (10.5, 15), "classroom": (10.5, 14), "garage": (11, 17), "office": (10, 12),
              "kitchen": (10, 12), "corridor": (10, 11)}
_WALL_H = {"garage": (3.0, 4.0), "corridor": (2.6, 2.9)}
_CLUTTER = {
    "laboratory": {"window": 2.0, "poster": 2.0, "noticeboard": 1.5, "radiator": 1.5, "pipes": 1.5, "rack": 2.0,
                   "bench": 2.0, "boxes": 1, "chalkboard": 0.5},
    "classroom": {"window": 2.5, "poster": 2.0, "noticeboard": 2, "radiator": 1.5, "chalkboard": 2.0, "hooks": 1.0,
                  "bench": 0.8, "pipes": 0.5, "rack": 0.5},
    "garage": {"shutter": 2, "pegboard": 2, "tyres": 2, "boxes": 2, "pipes": 1.5, "extinguisher": 1, "window": 0.5},
    "office": {"window": 2, "painting": 2, "plant": 2, "radiator": 1, "boxes": 0.7, "noticeboard": 1, "poster": 0.5},
    "kitchen": {"counter": 3, "fridge": 1.5, "window": 1.5, "poster": 0.5, "radiator": 0.5, "plant": 0.5},
    "corridor": {"lockers": 2.5, "extinguisher": 1.5, "exit": 1.5, "noticeboard": 2, "hooks": 1, "plant": 1,
                 "poster": 1, "pipes": 1},
}
_N_CLUTTER = {"corridor": (12, 20), "laboratory": (10, 18), "classroom": (10, 18)}


@dataclass
class _Panorama:
    color: np.ndarray  # H x Wp x 3 uint8
    depth: np.ndarray  # H x Wp float32 m
    shiny: np.ndarray  # H x Wp bool
    scene: str
    light: tuple  # (gain, cast rgb)


def _pick(rng, items, weights):
    p = np.asarray(weights, float)
    return items[int(rng.choice(len(items), p=p / p.sum()))]


def make_panorama(scene: str, rng: np.random.Generator, width: int, height: int,
                  intr: CameraIntrinsics, cam_h: float = CAMERA_HEIGHT) -> _Panorama:
    """A 360° cylindrical view (colour, depth) of one room of type ``scene``."""
    if scene not in _WALLS:
        raise ValueError(f"unknown scene {scene!r}; the renderer knows {', '.join(SCENES)}")
    f, cy = intr.fx, intr.cy
    Wp = int(round(2 * math.pi * f))
    H = height
    lo, hi = _ROOM_SIZE[scene]
    if scene == "corridor":
        Lx, Ly = rng.uniform(24, 40), rng.uniform(lo, hi)
    else:
        Lx, Ly = rng.uniform(lo, hi), rng.uniform(lo, hi)
    px, py = Lx / 2 + rng.uniform(-0.4, 0.4), Ly / 2 + rng.uniform(-0.4, 0.4)
    if scene == "corridor":
        px = rng.uniform(6, Lx - 6)
    wall_h = rng.uniform(*_WALL_H.get(scene, (2.7, 3.2)))
    phi = (np.arange(Wp) + 0.5) / Wp * 2 * math.pi
    c, s = np.cos(phi), np.sin(phi)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 1e-9, (Lx - px) / c, np.where(c < -1e-9, -px / c, np.inf))
        ty = np.where(s > 1e-9, (Ly - py) / s, np.where(s < -1e-9, -py / s, np.inf))
    r = np.minimum(tx, ty)
    hx, hy = px + r * c, py + r * s
    wall_id = np.where(tx < ty, np.where(c > 0, 1, 3), np.where(s > 0, 2, 0))
    S = np.select([wall_id == 0, wall_id == 1, wall_id == 2], [hx, Lx + hy, Lx + Ly + (Lx - hx)],
                  2 * Lx + Ly + (Ly - hy)).astype(np.float32)
    Zw = np.maximum(r, MIN_WALL).astype(np.float32)
    v = np.arange(H, dtype=np.float32)[:, None]
    Z = cam_h + (cy - v) * Zw[None, :] / f  # height on the wall
    with np.errstate(divide="ignore", invalid="ignore"):
        Zf = np.where(v > cy, cam_h * f / np.maximum(v - cy, 1e-6), np.inf)
        Zc = np.where(v < cy, (wall_h - cam_h) * f / np.maximum(cy - v, 1e-6), np.inf)
    floor = Zf < Zw[None, :]
    ceil = Zc < Zw[None, :]
    depth = np.where(floor, Zf, np.where(ceil, Zc, Zw[None, :])).astype(np.float32)
    depth = np.broadcast_to(depth, (H, Wp)).copy()
    color = np.empty((H, Wp, 3), np.float32)
    shiny = np.zeros((H, Wp), bool)
    pal, w = _WALLS[scene]
    wall_c = np.asarray(_rgb(rng, _pick(rng, pal, w), 8), np.float32)
    noise = rng.standard_normal((H, Wp)).astype(np.float32)
    # walls
    wallm = ~(floor | ceil)
    tex = 1.0 + 0.015 * noise + 0.03 * _lowres_noise(rng, H, Wp, 4, 40)
    wc = wall_c[None, None, :] * tex[:, :, None]
    Sg = np.broadcast_to(S[None, :], (H, Wp))
    if scene == "garage" and (wall_c[0] - wall_c[2]) > 40 or (scene == "garage" and rng.random() < 0.4):
        row = np.floor(Z / 0.075)
        off = (row % 2) * 0.11
        mortar = ((Z % 0.075) < 0.014) | (((Sg + off) % 0.22) < 0.014)
        wc[mortar] = 0.5 * wc[mortar] + 0.5 * np.asarray((175, 170, 160), np.float32)
        wc *= (1 + 0.08 * _lowres_noise(rng, H, Wp, H // 4, Wp // 10))[:, :, None]
    if scene == "kitchen":
        tile_c = np.asarray(_rgb(rng, _pick(rng, [(250, 250, 250), (180, 210, 230), (210, 230, 200)], [2, 1, 1]), 8),
                            np.float32)
        tm = (Z > 0.9) & (Z < 1.55)
        grout = ((Z % 0.15) < 0.012) | ((Sg % 0.15) < 0.012)
        wc[tm] = tile_c
        wc[tm & grout] = tile_c * 0.7
    if scene == "corridor" or (scene in ("classroom", "office") and rng.random() < 0.3):
        dado_c = np.asarray(_rgb(rng, _shade(wall_c, 0.7), 12), np.float32)
        wc[Z < 1.0] = dado_c
        wc[(Z >= 1.0) & (Z < 1.05)] = dado_c * 0.6
    wc[Z < 0.1] = np.asarray(_rgb(rng, (80, 70, 60), 20), np.float32)  # skirting board
    color[:] = wc
    # floor
    floors = _FLOORS[scene]
    kind, fc, _ = _pick(rng, floors, [x[2] for x in floors])
    fc = np.asarray(_rgb(rng, fc, 10), np.float32)
    rr = np.where(floor, Zf, 0.0)
    fxw, fyw = px + rr * c[None, :], py + rr * s[None, :]
    if kind == "lino":
        ft = 1 + 0.06 * noise
        ft = ft * np.where(((fxw % 0.5) < 0.01) | ((fyw % 0.5) < 0.01), 0.85, 1.0)
    elif kind == "wood":
        ft = 1 + 0.08 * np.sin(fyw * 90 + 3 * np.sin(fxw * 2)) + 0.03 * noise
        ft = ft * np.where((fyw % 0.14) < 0.008, 0.75, 1.0)
    elif kind == "concrete":
        ft = 1 + 0.05 * noise + 0.18 * _lowres_noise(rng, H, Wp, 10, 60)
        ft = ft * np.where((np.abs(fyw - py - 1.5) < 0.05), 1.9, 1.0)
    elif kind == "carpet":
        ft = 1 + 0.16 * noise + 0.05 * _lowres_noise(rng, H, Wp, 12, 80)
    elif kind == "checker":
        ft = np.where(((np.floor(fxw / 0.3) + np.floor(fyw / 0.3)) % 2) == 0, 1.0, 0.35) + 0.03 * noise
    elif kind == "tiles":
        ft = np.where(((fxw % 0.4) < 0.012) | ((fyw % 0.4) < 0.012), 0.7, 1.0) + 0.03 * noise
    else:  # terrazzo, glossy: speckles and ceiling-light reflections
        ft = 1 + 0.12 * np.where(noise > 1.6, 1.0, 0.0) + 0.03 * noise
        ft = ft + 0.35 * np.exp(-((fxw % 3.0) - 1.5) ** 2 / 0.1)
    fcol = fc[None, None, :] * ft[:, :, None]
    fcol *= np.clip(0.75 + 0.25 * np.exp(-rr / 6.0), 0.6, 1.0)[:, :, None]
    color[floor] = fcol[floor]
    # ceiling with light panels
    rc = np.where(ceil, Zc, 0.0)
    cxw, cyw = px + rc * c[None, :], py + rc * s[None, :]
    panel = ((cxw % 2.4) < 1.2) & ((cyw % 2.4) < 0.6)
    cc = np.where(panel, 255.0, 215.0)
    color[ceil] = np.repeat(cc[:, :, None], 3, axis=2)[ceil]
    # clutter on and along the walls
    vocab = _CLUTTER[scene]
    names = list(vocab)
    P = float(2 * (Lx + Ly))
    n_items = int(rng.integers(*_N_CLUTTER.get(scene, (7, 15))))
    for _ in range(n_items):
        kind = _pick(rng, names, [vocab[k] for k in names])
        _clutter(kind, rng, color, depth, shiny, Sg, Z, Zw, wallm, P, wall_h)
    gains, cast = _LIGHT[scene]
    light = (float(rng.uniform(*gains)), tuple(float(c * x) for c, x in zip(cast, rng.uniform(0.97, 1.03, 3))))
    col8 = np.clip(color, 0, 255).astype(np.uint8)
    return _Panorama(col8, depth, shiny, scene, light)


def _clutter(kind, rng, color, depth, shiny, Sg, Z, Zw, wallm, P, wall_h):
    """Draw one clutter item (a rectangle on the wall, in perimeter coordinate
    s and height z) into the panorama."""
    size = {"window": ((1.0, 2.0), (0.9, 2.2)), "poster": ((0.4, 0.8), (1.2, 1.9)),
            "noticeboard": ((0.8, 1.6), (1.0, 1.9)), "radiator": ((0.8, 1.6), (0.15, 0.75)),
            "pipes": ((3.0, 8.0), (2.2, 2.32)), "rack": ((0.6, 1.2), (0.0, 1.9)), "bench": ((1.8, 3.5), (0.0, 0.92)),
            "boxes": ((0.6, 1.4), (0.0, 0.9)), "chalkboard": ((2.5, 4.0), (0.9, 2.1)), "hooks": ((1.5, 3.0), (1.3, 1.75)),
            "shutter": ((2.5, 3.5), (0.0, 2.5)), "pegboard": ((1.0, 2.0), (1.0, 1.9)), "tyres": ((0.6, 0.7), (0.0, 0.8)),
            "extinguisher": ((0.18, 0.22), (0.3, 0.9)), "painting": ((0.6, 1.1), (1.2, 1.8)),
            "plant": ((0.4, 0.7), (0.0, 1.3)), "counter": ((2.0, 3.5), (0.0, 0.9)), "fridge": ((0.6, 0.75), (0.0, 1.8)),
            "lockers": ((1.5, 3.5), (0.0, 1.85)), "exit": ((0.3, 0.4), (2.25, 2.4))}[kind]
    w = rng.uniform(*size[0])
    z0, z1 = size[1]
    if kind in ("poster", "painting", "noticeboard"):
        hh = rng.uniform(0.4, 0.9)
        z0 = rng.uniform(1.0, 1.5)
        z1 = z0 + hh
    z1 = min(z1, wall_h - 0.05)
    s0 = rng.uniform(0, P - w)
    s1 = s0 + w
    cols = np.flatnonzero((Sg[0] >= s0) & (Sg[0] < s1))
    if len(cols) == 0:
        return
    c0, c1 = cols[0], cols[-1] + 1
    if c1 - c0 != len(cols):  # wraps around: skip
        return
    zz = Z[:, c0:c1]
    ss = Sg[:, c0:c1]
    m = (zz >= z0) & (zz < z1) & wallm[:, c0:c1]
    if not m.any():
        return
    a = (ss - s0) / w  # 0..1 across
    b = (zz - z0) / max(z1 - z0, 1e-3)  # 0..1 up
    col = color[:, c0:c1]
    dep = depth[:, c0:c1]
    shn = shiny[:, c0:c1]
    proud = {"rack": 0.5, "bench": 0.6, "boxes": 0.4, "tyres": 0.45, "plant": 0.35, "counter": 0.6, "fridge": 0.6,
             "lockers": 0.4, "radiator": 0.08, "extinguisher": 0.12}.get(kind, 0.0)
    inset = {"window": 0.1, "shutter": 0.05}.get(kind, 0.0)

    def put(mask, rgb, sh=False):
        col[mask] = np.asarray(rgb, np.float32)
        if sh:
            shn[mask] = True

    if kind == "window":
        put(m, _rgb(rng, (235, 235, 235), 10))
        g = m & (np.abs(a - 0.5) < 0.46) & (np.abs(b - 0.5) < 0.45)
        sky = np.stack([150 + 60 * b, 185 + 40 * b, 225 + 20 * b], -1)
        col[g] = sky[g]
        shn[g] = True
        put(m & (np.abs(a - 0.5) < 0.015), (230, 230, 230))
    elif kind in ("poster", "painting"):
        put(m, _rgb(rng, (240, 240, 240), 15) if kind == "poster" else _rgb(rng, (90, 60, 35), 20))
        inner = m & (np.abs(a - 0.5) < 0.42) & (np.abs(b - 0.5) < 0.42)
        put(inner, _hsv(rng, (0, 179), (80, 220), (80, 230)))
        for _ in range(2):
            y0 = rng.uniform(0.1, 0.7)
            put(inner & (b > y0) & (b < y0 + rng.uniform(0.05, 0.2)), _hsv(rng, (0, 179), (50, 255), (40, 250)))
    elif kind == "noticeboard":
        put(m, (150, 105, 60))
        for _ in range(int(rng.integers(4, 10))):
            x0, y0 = rng.uniform(0.05, 0.8), rng.uniform(0.05, 0.75)
            put(m & (a > x0) & (a < x0 + rng.uniform(0.08, 0.18)) & (b > y0) & (b < y0 + rng.uniform(0.12, 0.25)),
                _rgb(rng, (240, 240, 225), 25))
    elif kind == "radiator":
        put(m, _rgb(rng, (235, 235, 228), 8))
        put(m & ((a * w) % 0.06 < 0.015), (190, 190, 185))
    elif kind == "pipes":
        put(m, _rgb(rng, (160, 160, 160), 40))
        put(m & (b < 0.3), (110, 110, 110))
    elif kind == "rack":
        put(m, _rgb(rng, (30, 32, 36), 8))
        put(m & ((b * 1.9) % 0.09 < 0.008), (90, 90, 95))
        led = m & ((a * w) % 0.07 < 0.015) & ((b * 1.9) % 0.09 > 0.04) & ((b * 1.9) % 0.09 < 0.05)
        put(led & (rng.random() < 0.5), (40, 230, 60))
    elif kind == "bench":
        put(m, _rgb(rng, (215, 215, 210), 20))
        put(m & (b > 0.92), (50, 50, 55))
        for _ in range(int(rng.integers(2, 5))):  # equipment on the bench
            x0 = rng.uniform(0.0, 0.85)
            hh = rng.uniform(0.15, 0.35)
            em = (zz >= z1) & (zz < z1 + hh) & (a > x0) & (a < x0 + rng.uniform(0.08, 0.15)) & wallm[:, c0:c1]
            put(em, _hsv(rng, (0, 179), (0, 80), (30, 200)))
            dep[em] = np.minimum(dep[em], (Zw[c0:c1][None, :] - 0.5 + 0 * zz)[em])
    elif kind == "boxes":
        put(m, _hsv(rng, (10, 20), (90, 150), (110, 180)))
        put(m & ((b * 0.9) % 0.3 < 0.012), (90, 65, 40))
        put(m & (np.abs(a - 0.5) < 0.04), (200, 190, 160))
    elif kind == "chalkboard":
        put(m, _rgb(rng, (120, 90, 60), 10))
        bd = m & (np.abs(a - 0.5) < 0.48) & (np.abs(b - 0.5) < 0.45)
        put(bd, _rgb(rng, (40, 70, 55), 10) if rng.random() < 0.6 else (35, 38, 40))
        chalk = bd & (np.sin(a * w * 60) * np.sin(b * 40) > 0.97)
        put(chalk, (210, 210, 205))
    elif kind == "hooks":
        put(m & (b > 0.85) & (b < 0.92), (110, 80, 50))
        for _ in range(int(rng.integers(1, 5))):
            x0 = rng.uniform(0.0, 0.9)
            put(m & (a > x0) & (a < x0 + 0.07) & (b < 0.85), _hsv(rng, (0, 179), (60, 220), (40, 200)))
    elif kind == "shutter":
        put(m, _rgb(rng, (170, 172, 175), 15))
        put(m & ((b * 2.5) % 0.1 < 0.02), (120, 122, 125))
    elif kind == "pegboard":
        put(m, (175, 140, 100))
        put(m & ((a * w) % 0.05 < 0.01) & ((b * 0.9) % 0.05 < 0.01), (90, 70, 50))
        for _ in range(int(rng.integers(3, 8))):
            x0, y0 = rng.uniform(0.05, 0.9), rng.uniform(0.1, 0.7)
            put(m & (a > x0) & (a < x0 + 0.03) & (b > y0) & (b < y0 + rng.uniform(0.15, 0.3)),
                _hsv(rng, (0, 179), (100, 250), (40, 200)))
    elif kind == "tyres":
        put(m, (25, 25, 25))
        put(m & ((b * 0.8) % 0.2 < 0.03), (60, 60, 60))
    elif kind == "extinguisher":
        put(m, (200, 25, 25))
        put(m & (b > 0.9), (30, 30, 30))
    elif kind == "plant":
        pot = m & (b < 0.3) & (np.abs(a - 0.5) < 0.3)
        put(pot, _hsv(rng, (5, 20), (100, 200), (80, 160)))
        leaves = m & (b >= 0.3) & (_lowres_noise(rng, m.shape[0], m.shape[1], 12, 6) > 0.2)
        leaves &= (np.abs(a - 0.5) < 0.5 * (1.2 - b))
        col[leaves] = np.asarray(_hsv(rng, (40, 70), (120, 220), (50, 140)), np.float32) \
            * (0.8 + 0.4 * rng.random(int(leaves.sum())))[:, None]
        m = pot | leaves
    elif kind == "counter":
        put(m, _rgb(rng, (235, 235, 230), 15) if rng.random() < 0.5 else _hsv(rng, (12, 20), (80, 160), (130, 200)))
        put(m & (b > 0.93), (50, 50, 50))
        put(m & ((a * w) % 0.6 < 0.01), (120, 120, 120))
        put(m & ((a * w) % 0.6 > 0.26) & ((a * w) % 0.6 < 0.34) & (b > 0.7) & (b < 0.74), (160, 160, 160))
        up = (zz >= 1.55) & (zz < 2.2) & (ss >= s0) & (ss < s1) & wallm[:, c0:c1]
        put(up, _shade(_rgb(rng, (225, 225, 220), 15), 0.95))
        put(up & ((a * w) % 0.6 < 0.01), (120, 120, 120))
    elif kind == "fridge":
        put(m, _rgb(rng, (240, 240, 238), 6) if rng.random() < 0.7 else (170, 172, 176))
        put(m & (np.abs(b - 0.62) < 0.006), (140, 140, 140))
        put(m & (np.abs(a - 0.88) < 0.03) & (b > 0.65) & (b < 0.8), (150, 150, 150))
    elif kind == "lockers":
        put(m, _hsv(rng, (0, 179), (20, 120), (100, 190)))
        put(m & ((a * w) % 0.4 < 0.01), (60, 60, 60))
        put(m & ((a * w) % 0.4 > 0.33) & ((a * w) % 0.4 < 0.35) & (np.abs(b - 0.5) < 0.05), (200, 200, 200))
        put(m & ((a * w) % 0.4 > 0.1) & ((a * w) % 0.4 < 0.3) & ((b > 0.84) & (b < 0.9)) &
            ((a * w * 100).astype(int) % 3 == 0), (50, 50, 50))
    elif kind == "exit":
        put(m, (20, 160, 70))
        put(m & (np.abs(b - 0.5) < 0.15) & (np.abs(a - 0.5) < 0.3), (240, 240, 240))
    if proud:
        zwall = np.broadcast_to(Zw[c0:c1][None, :], m.shape)
        dep[m] = np.maximum(zwall[m] - proud, MIN_WALL - 0.15)
    elif inset:
        dep[m] = dep[m] + inset


# --------------------------------------------------------------------------- the renderer
@dataclass
class _Placed:
    sprite: _Sprite
    Z: float  # distance of the sprite's front plane (m)
    u_left: float  # image column of its left edge
    cls: Optional[str]  # None for clutter occluders
    node: object = None
    position: Optional[list] = None  # map-frame [x, y, z] of its front centre (geometric frames)


class Renderer:
    """Renders frames of a walk over ``world`` (and free training views).

    ``Renderer(world, width=320, height=240, seed=0, scene_of=None)``;
    ``render(truth, rng)`` -> :class:`RenderedFrame`.  Everything that is a
    property of the world (a room's look, a node's instance) derives from
    ``seed``; per-frame noise from ``rng``.  Frames of one view segment must
    be rendered in order (the object enters and leaves the view on opposite
    sides).  ``world`` may be None for :meth:`render_view` only.
    """

    def __init__(self, world=None, width: int = 320, height: int = 240, seed: int = 0,
                 scene_of: Optional[dict] = None, cam_h: float = CAMERA_HEIGHT, layout=None):
        self.world = world
        self._layout = layout
        self.width, self.height, self.seed = int(width), int(height), int(seed)
        self.intr = CameraIntrinsics.xtion(self.width, self.height)
        self.cam_h = cam_h
        self.scene_of = dict(scene_of or {})
        self.ppm_ref = self.intr.fx / 0.85
        self._pano: dict = {}
        self._pool: dict = {}
        self._sprites: dict = {}
        self._seg: dict = {}
        self.scenes = [true_scene(world, m, self.scene_of) for m in range(world.M)] if world is not None else []
        yy, xx = np.mgrid[0:self.height, 0:self.width].astype(np.float32)
        rr = ((xx - self.intr.cx) / self.width) ** 2 + ((yy - self.intr.cy) / self.height) ** 2
        self._vignette = (1.0 - 0.35 * rr).astype(np.float32)
        self._xs = (xx[0] - self.intr.cx) / self.width
        self._alpha = np.arctan((np.arange(self.width) - self.intr.cx) / self.intr.fx)
        self._cosa = np.cos(self._alpha).astype(np.float32)
        self._my = np.ascontiguousarray(
            (self.intr.cy + (yy - self.intr.cy) * self._cosa[None, :]).astype(np.float32))

    # -- world-derived, cached
    def panorama(self, m: int) -> _Panorama:
        p = self._pano.get(m)
        if p is None:
            p = make_panorama(self.scenes[m], np.random.default_rng([self.seed, 3, m]), self.width, self.height,
                              self.intr, self.cam_h)
            self._pano[m] = p
        return p

    def scene_panorama(self, scene: str, k: int) -> _Panorama:
        key = (scene, k)
        p = self._pool.get(key)
        if p is None:
            sidx = SCENES.index(scene) if scene in SCENES else 99
            p = make_panorama(scene, np.random.default_rng([self.seed, 5, sidx, k]), self.width, self.height,
                              self.intr, self.cam_h)
            self._pool[key] = p
        return p

    def node_sprite(self, i: int) -> _Sprite:
        sp = self._sprites.get(i)
        if sp is None:
            cls = self.world.nodes[i].object
            sp = make_sprite(cls, np.random.default_rng([self.seed, 7, i]), self.ppm_ref)
            self._sprites[i] = sp
        return sp

    @property
    def layout(self):
        """The world's :class:`semloc.sim.layout.Layout` (built on first use)."""
        if self._layout is None:
            from semloc.sim.layout import Layout

            self._layout = Layout.from_world(self.world)
        return self._layout

    #: distances (m) at which :meth:`node_mid_depth` measures a sprite
    MID_DEPTH_AT = (1.2, 2.0, 3.0, 4.0)

    def node_mid_depth(self, i: int, Z: float) -> float:
        """How far behind its front plane (m) the median depth the Xtion reads off node i's sprite lies when its
        front is ``Z`` m away: measured once per distance of MID_DEPTH_AT on frames of the sprite alone, head-on,
        in its room's light, in front of a far grey wall (valid depth nearer than 4.2 m, more than 5 cm above
        the floor, in its box), interpolated in between. A geometric frame puts that depth at the node's map
        position, so the object's depth back-projects to it (docs/simulate.md)."""
        cache = self.__dict__.setdefault("_mid", {})
        if i not in cache:
            sp = self.node_sprite(i)
            H = self.height
            light = self.panorama(int(self.world.node_supernode[i])).light
            pano = _Panorama(np.full((H, 64, 3), 128, np.uint8), np.full((H, 64), 7.0, np.float32),
                             np.zeros((H, 64), bool), "", light)
            mids = []
            for k, z in enumerate(self.MID_DEPTH_AT):
                placed = [_Placed(sp, z, self.intr.cx - sp.w_m * self.intr.fx / z / 2, "x", 0)]
                fr = self._compose(pano, 0.0, placed, np.random.default_rng([self.seed, 17, i, k]), light[0],
                                   light[1], "")
                mid = mids[-1] if mids else 0.0
                if fr.objects:
                    x, y, w, h = fr.objects[0]["bbox"]
                    d = fr.depth[y:y + h, x:x + w] * 1e-3
                    rows = np.arange(y, y + h, dtype=np.float64)[:, None]
                    above = self.cam_h - (rows - self.intr.cy) * d / self.intr.fy > 0.05
                    v = d[(d > 0) & (d < 4.2) & above]
                    if v.size >= 10:
                        mid = float(np.median(v)) - z
                mids.append(mid)
            cache[i] = np.array(mids)
        return float(np.interp(Z, self.MID_DEPTH_AT, cache[i]))

    # -- frames of a walk
    def render(self, truth, rng: np.random.Generator) -> RenderedFrame:
        """A frame of a walk. A geometric frame (``truth.pose`` set, :mod:`semloc.sim.motion`) is drawn from the
        true camera pose; a graph-only frame places the viewed object at ``truth.distance``, entering and leaving
        the view by ``truth.visibility``."""
        if truth.pose is not None:
            return self._render_pose(truth, rng)
        w = self.world
        m = int(w.node_supernode[truth.at_node])
        pano = self.panorama(m)
        placed: list[_Placed] = []
        if truth.node is not None:
            i = int(truth.node)
            st = self._segment_state(truth.segment, i)
            if truth.visibility >= 0.999:
                st["peaked"] = True
            side = st["leave"] if st["peaked"] else st["enter"]
            main = self._place(self.node_sprite(i), truth.distance, truth.visibility, side, st["jitter"],
                               w.nodes[i].object, w.nodes[i].id)
            placed.append(main)
            if st["second"] is not None:
                j, dz, frac = st["second"]
                sp = self.node_sprite(j)
                placed.append(self._place(sp, float(np.clip(truth.distance + dz, 1.0, 4.0)), frac, -side, 0.0,
                                          w.nodes[j].object, w.nodes[j].id))
            if st["occluder"] is not None:
                occ, zf, frac, oside = st["occluder"]
                placed.append(self._place(occ, max(0.6, truth.distance * zf), frac, oside, 0.0, None))
        gain = pano.light[0] * (1.0 + 0.015 * float(rng.standard_normal()))
        return self._compose(pano, truth.heading, placed, rng, gain, pano.light[1], pano.scene)

    #: range (m, along the optical axis) in which the room's other objects are drawn beside the viewed one
    OTHERS_Z = (0.8, 4.2)

    def _render_pose(self, truth, rng: np.random.Generator) -> RenderedFrame:
        """The frame seen from the true pose (docs/model.md §17): during a view, the viewed node and the room's
        other nodes in the field of view (within OTHERS_Z) are drawn at their true depth and column
        (u = cx + fx·X/Z of their front centre), standing on the floor; transits show the room only."""
        from semloc.core.geometry import CameraMount, world_to_camera

        w = self.world
        m = int(truth.room) if truth.room is not None else int(w.node_supernode[truth.at_node])
        pano = self.panorama(m)
        placed: list[_Placed] = []
        if truth.node is not None:
            lay = self.layout
            i = int(truth.node)
            st = self._segment_state(truth.segment, i)
            mount = CameraMount(z=self.cam_h)
            others = [int(j) for j in np.flatnonzero(lay.node_room == int(lay.node_room[i])) if j != i]
            Z_main = None
            for j in [i] + others:
                sp = self.node_sprite(j)
                pw = [float(lay.positions[j][0]), float(lay.positions[j][1]), sp.h_m / 2]
                X, _, Z = (float(v) for v in world_to_camera(pw, truth.pose, mount))
                # the front plane is nearer than the node by the median depth the camera reads off the object
                mid = self.node_mid_depth(j, max(Z - 0.2, 0.5))
                X, Z = X * (Z - mid) / max(Z, 1e-6), Z - mid
                if Z < 0.3 or (j != i and not self.OTHERS_Z[0] <= Z <= self.OTHERS_Z[1]):
                    continue
                u_c = self.intr.cx + self.intr.fx * X / Z
                half = sp.w_m * self.intr.fx / Z / 2
                if u_c + half < 0 or u_c - half > self.width:
                    continue
                placed.append(_Placed(sp, Z, u_c - half, w.nodes[j].object, w.nodes[j].id,
                                      [round(v, 4) for v in pw]))
                if j == i:
                    Z_main = Z
            if st["occluder"] is not None and Z_main is not None:
                occ, zf, frac, oside = st["occluder"]
                placed.append(self._place(occ, max(0.6, Z_main * zf), frac, oside, 0.0, None))
        gain = pano.light[0] * (1.0 + 0.015 * float(rng.standard_normal()))
        return self._compose(pano, float(truth.pose[2]), placed, rng, gain, pano.light[1], pano.scene)

    def _segment_state(self, seg: int, i: int) -> dict:
        st = self._seg.get(seg)
        if st is not None and st["node"] == i:
            return st
        r = np.random.default_rng([self.seed, 11, seg])
        enter = 1 if r.random() < 0.5 else -1
        st = {"node": i, "enter": enter, "leave": -enter, "peaked": False, "jitter": float(r.uniform(-0.12, 0.12)),
              "second": None, "occluder": None}
        w = self.world
        same = [j for j in np.flatnonzero(w.node_supernode == w.node_supernode[i]) if j != i]
        if same and r.random() < 0.35:
            st["second"] = (int(r.choice(same)), float(r.uniform(-0.5, 1.2)), float(r.uniform(0.3, 0.6)))
        if r.random() < 0.15:
            st["occluder"] = (_occluder(r, self.ppm_ref), float(r.uniform(0.5, 0.8)), float(r.uniform(0.3, 0.6)),
                              int(r.choice([-1, 1])))
        self._seg = {seg: st}  # only the current segment is needed
        return st

    def _place(self, sp: _Sprite, Z: float, vis: float, side: int, jitter: float, cls, node=None) -> _Placed:
        f, W = self.intr.fx, self.width
        wpx = sp.w_m * f / Z
        if vis >= 0.999:
            u_center = self.intr.cx + jitter * W
            u_left = u_center - wpx / 2
            # keep a fully visible object inside the frame when it fits
            if wpx < W:
                u_left = min(max(u_left, 0.0), W - wpx)
        else:
            shown = max(2.0, vis * min(wpx, W))
            u_left = (W - shown) if side > 0 else (shown - wpx)
        return _Placed(sp, float(Z), float(u_left), cls, node)

    # -- free views for training
    def render_view(self, scene: str, object_class: Optional[str], distance: float, rng: np.random.Generator,
                    extra_objects: Sequence = (), visibility: float = 1.0, heading: Optional[float] = None,
                    pool: int = 8) -> RenderedFrame:
        """A labelled frame of one random instance of ``object_class`` (None:
        background only) at ``distance`` m in a room of type ``scene``.

        ``extra_objects``: class names (or ``(class, distance)`` pairs) placed
        partially in view at the sides.  The room is one of ``pool`` cached
        rooms of the scene type; the instance, heading and lighting come from
        ``rng``.  Objects carry ``"node": None``.
        """
        if scene not in SCENES:
            raise ValueError(f"unknown scene {scene!r}; the renderer knows {', '.join(SCENES)}")
        pano = self.scene_panorama(scene, int(rng.integers(pool)))
        h = float(rng.uniform(-math.pi, math.pi)) if heading is None else heading
        ppm = self.intr.fx / max(0.6, distance) * 1.2
        placed = []
        if object_class is not None:
            sp = make_sprite(object_class, rng, ppm)
            side = 1 if rng.random() < 0.5 else -1
            placed.append(self._place(sp, float(distance), visibility, side, float(rng.uniform(-0.12, 0.12)),
                                      object_class))
        for k, extra in enumerate(extra_objects):
            cls, dz = (extra, None) if isinstance(extra, str) else extra
            z = float(np.clip(distance + rng.uniform(-0.5, 1.2), 1.0, 4.0)) if dz is None else float(dz)
            sp = make_sprite(cls, rng, self.intr.fx / max(0.6, z) * 1.2)
            side = (-1 if k % 2 == 0 else 1) * (1 if rng.random() < 0.5 else -1)
            placed.append(self._place(sp, z, float(rng.uniform(0.3, 0.6)), side, 0.0, cls))
        gain = pano.light[0] * float(rng.uniform(0.85, 1.15))
        cast = tuple(c * float(rng.uniform(0.97, 1.03)) for c in pano.light[1])
        return self._compose(pano, h, placed, rng, gain, cast, scene)

    # -- composition
    def _compose(self, pano: _Panorama, heading: float, placed: list, rng, gain: float, cast, scene) -> RenderedFrame:
        W, H = self.width, self.height
        f, cx, cy = self.intr.fx, self.intr.cx, self.intr.cy
        Wp = pano.color.shape[1]
        # pinhole view out of the cylindrical panorama: image column u looks at
        # angle heading - alpha(u) (x grows clockwise); its rows are the
        # panorama's compressed by cos(alpha) about the horizon, and its depth
        # (along the optical axis) is the panorama's range times cos(alpha).
        mx = ((heading - self._alpha) / (2 * math.pi) * Wp - 0.5) % Wp
        mx = np.ascontiguousarray(np.broadcast_to(mx.astype(np.float32)[None, :], (H, W)))
        color = cv2.remap(pano.color, mx, self._my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP).astype(np.float32)
        mxn = np.round(mx).astype(np.float32) % Wp
        myn = np.round(self._my)
        zbuf = cv2.remap(pano.depth, mxn, myn, cv2.INTER_NEAREST, borderMode=cv2.BORDER_WRAP) * self._cosa[None, :]
        shiny = cv2.remap(pano.shiny.view(np.uint8), mxn, myn, cv2.INTER_NEAREST,
                          borderMode=cv2.BORDER_WRAP).astype(bool)
        label = np.full((H, W), -1, np.int16)
        bump = int(round(float(rng.normal(0, 0.6))))
        shadows = []
        full_px = [0.0] * len(placed)
        for k, p in enumerate(placed):
            sp = p.sprite
            s = f / p.Z
            wpx = max(1, int(round(sp.w_m * s)))
            hpx = max(1, int(round(sp.h_m * s)))
            full_px[k] = sp.fill * wpx * hpx
            u0 = int(round(p.u_left))
            v1 = int(round(cy + self.cam_h * s)) + bump  # floor contact row
            v0 = v1 - hpx
            x0, x1 = max(0, u0), min(W, u0 + wpx)
            y0, y1 = max(0, v0), min(H, v0 + hpx)
            if x1 <= x0 or y1 <= y0:
                continue
            sc = sp.color.shape[1] / wpx
            sr = sp.color.shape[0] / hpx
            # crop the source to the visible part before resizing
            sx0, sx1 = int(math.floor((x0 - u0) * sc)), int(math.ceil((x1 - u0) * sc))
            sy0, sy1 = int(math.floor((y0 - v0) * sr)), int(math.ceil((y1 - v0) * sr))
            sx1, sy1 = min(sx1, sp.color.shape[1]), min(sy1, sp.color.shape[0])
            size = (x1 - x0, y1 - y0)
            csrc = sp.color[sy0:sy1, sx0:sx1]
            msrc = sp.mask[sy0:sy1, sx0:sx1]
            interp = cv2.INTER_AREA if sc > 1 else cv2.INTER_LINEAR
            cm = cv2.resize(csrc, size, interpolation=interp).astype(np.float32)
            am = cv2.resize(msrc, size, interpolation=interp).astype(np.float32) * (1 / 255.0)
            dm = cv2.resize(sp.doff[sy0:sy1, sx0:sx1], size, interpolation=cv2.INTER_NEAREST)
            mt = cv2.resize(sp.mat[sy0:sy1, sx0:sx1], size, interpolation=cv2.INTER_NEAREST)
            zo = p.Z + dm
            sub_z = zbuf[y0:y1, x0:x1]
            vis = (am >= 0.5) & (zo < sub_z)
            if not vis.any():
                continue
            cm /= np.maximum(am, 1e-3)[:, :, None]
            color[y0:y1, x0:x1][vis] = cm[vis]
            sub_z[vis] = zo[vis]
            shiny[y0:y1, x0:x1][vis] = mt[vis] == MAT_SHINY
            label[y0:y1, x0:x1][vis] = k
            shadows.append((k, p.Z, x0, x1, y0, y1))
        # objects and their exact visible boxes
        objects = []
        for k, p in enumerate(placed):
            if p.cls is None:
                continue
            ys, xs = np.nonzero(label == k)
            if len(xs) == 0:
                continue
            bx0, by0 = int(xs.min()), int(ys.min())
            # visible: the fraction of the object's (unoccluded, uncropped) pixels that are in the image
            visible = min(1.0, len(xs) / max(full_px[k], 1.0))
            ob = {"class": p.cls, "node": p.node, "bbox": [bx0, by0, int(xs.max()) - bx0 + 1, int(ys.max()) - by0 + 1],
                  "visible": round(visible, 3)}
            if p.position is not None:
                ob["position"] = p.position
            objects.append(ob)
        # lighting: gain, colour cast, a gradient across the image, vignetting, sensor noise
        grad = 1.0 + float(rng.uniform(-0.12, 0.12)) * self._xs
        light = (gain * self._vignette * grad[None, :])[:, :, None] * np.asarray(cast, np.float32)[None, None, :]
        color *= light
        color += self._noise(rng, 3) * 2.0
        color8 = np.clip(color, 0, 255).astype(np.uint8)
        depth = self._xtion_depth(zbuf, label, shiny, color8, shadows, rng)
        return RenderedFrame(color8, depth, objects, scene)

    def _noise(self, rng, channels: int) -> np.ndarray:
        """Unit Gaussian pixel noise, H x W x channels: a random crop of a
        fixed bank (drawn once from the seed), much cheaper than fresh draws."""
        if getattr(self, "_bank", None) is None:
            br = np.random.default_rng([self.seed, 13])
            self._bank = br.standard_normal((2 * self.height, 2 * self.width, 3), dtype=np.float32)
        y, x = int(rng.integers(self.height)), int(rng.integers(self.width))
        return self._bank[y:y + self.height, x:x + self.width, :channels]

    def _xtion_depth(self, z, label, shiny, color8, shadows, rng) -> np.ndarray:
        H, W = z.shape
        f = self.intr.fx
        # disparity quantisation (1/8 px) with noise growing with distance: the
        # depth step grows as Z^2; the noise is mostly spatially correlated
        # (block matching), with a little per-pixel jitter near step edges
        k = BASELINE * f * (640.0 / self.width) * 8.0  # disparity in 1/8 px at VGA scale
        corr = _lowres_noise(rng, H, W, H // 8, W // 8)
        disp = k / np.maximum(z, 1e-3) + 0.45 * corr + 0.03 * self._noise(rng, 1)[:, :, 0]
        zq = k / np.maximum(np.round(disp), 1.0)
        hole = (zq < DEPTH_MIN) | (zq > DEPTH_MAX) | ~np.isfinite(z)
        blob = _lowres_noise(rng, H, W, H // 12, W // 12)
        hole |= (z > 5.0) & (blob < (z - 5.0) / 2.5 - 1.6)  # sparse returns far away, in patches
        # IR shadow: left of each object, as wide as the projector parallax
        for k_, Zo, x0, x1, y0, y1 in shadows:
            bg = float(np.median(z[y0:y1, max(0, x0 - 3):x0])) if x0 > 0 else 6.0
            s = int(round(BASELINE * f * max(0.0, 1.0 / Zo - 1.0 / max(bg, Zo + 0.3))))
            if s <= 0:
                continue
            xa = max(0, x0 - s)
            m = (label[y0:y1, xa:x1] == k_).astype(np.uint8)
            # a pixel is in shadow if the object covers any of the s pixels to its right
            sh = cv2.dilate(m, np.ones((1, s + 1), np.uint8), anchor=(0, 0), borderType=cv2.BORDER_CONSTANT,
                            borderValue=0).astype(bool)
            hole[y0:y1, xa:x1] |= sh & (m == 0) & (z[y0:y1, xa:x1] > Zo + 0.3)
        # dropouts along depth edges
        dzx = np.abs(np.diff(z, axis=1, append=z[:, -1:]))
        dzy = np.abs(np.diff(z, axis=0, append=z[-1:, :]))
        edge = (dzx > 0.15) | (dzy > 0.15)
        edge = cv2.dilate(edge.astype(np.uint8), np.ones((2, 2), np.uint8)).astype(bool)
        hole |= edge & (blob > -0.8)
        # dark and shiny surfaces
        lum = color8[:, :, 1].astype(np.int16)
        hole |= (lum < 38) & (blob > -0.6)
        hole |= shiny & (blob > -0.3)
        out = np.where(hole, 0.0, zq * 1000.0)
        return np.clip(out, 0, 65535).astype(np.uint16)


def _occluder(rng, ppm) -> _Sprite:
    """A foreground clutter item (box, bin, pillar edge) that partly hides an object."""
    kind = rng.choice(["box", "bin", "pillar"])
    if kind == "box":
        w, h = rng.uniform(0.4, 0.7), rng.uniform(0.3, 0.6)
        cv = _Canvas(w, h, ppm)
        c = _hsv(rng, (10, 20), (90, 150), (110, 180))
        cv.rect(0, 0, w, h, c, 0.0, _Canvas.TEX_PLASTIC)
        cv.rect(w / 2 - 0.03, 0, w / 2 + 0.03, h, _shade(c, 1.2), 0.0)
    elif kind == "bin":
        w, h = rng.uniform(0.3, 0.45), rng.uniform(0.5, 0.75)
        cv = _Canvas(w, h, ppm)
        c = _hsv(rng, (0, 179), (60, 200), (60, 180))
        cv.poly([(0.03, 0), (w - 0.03, 0), (w, h), (0, h)], c, 0.0, _Canvas.TEX_PLASTIC)
    else:
        w, h = rng.uniform(0.3, 0.5), 2.6
        cv = _Canvas(w, h, ppm)
        cv.rect(0, 0, w, h, _rgb(rng, (220, 220, 215), 15), 0.0, _Canvas.TEX_PLASTIC)
    return cv.finish(rng)
