#!/usr/bin/env python3
"""Why corridors need the vanishing points (docs/mapping.md "Vanishing points in corridors", docs/model.md §16).

    python scripts/vanishing_figure.py [--seed 203] [--t 1280] [--figure docs/img/vanishing.png]

Renders a frame of a simulated covering tour of building floor 0 (development seed 203 by default, the
corridor stretch where the walls were beyond the depth range) and draws, side by side: the colour image
with the line segments of semloc.perception.walls.vanishing_direction (green: towards one of the two
vanishing points of the angle it found; red: towards neither, or vertical and so left out), its two
vanishing points where they fall in the picture, and the depth image (black: no reading). Prints what the depth and the image each say, and the
true answer (the robot's true heading; the floor's walls run along 0 and 90°).
"""
from __future__ import annotations

import argparse
import inspect
import math
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=203, help="tour seed (development seeds 200-299; default 203)")
    ap.add_argument("--t", type=float, default=1280.0, help="the frame's time in the tour (s; default 1280)")
    ap.add_argument("--figure", default=os.path.join(ROOT, "docs", "img", "vanishing.png"),
                    help="PNG to write (default docs/img/vanishing.png)")
    a = ap.parse_args(argv)
    if not (math.isfinite(a.t) and a.t >= 0):
        print(f"--t {a.t}: must be a time in the tour, >= 0 s", file=sys.stderr)
        return 2
    import cv2

    from semloc.mapping.evaluate import truth_world
    from semloc.perception import walls as W
    from semloc.sim.layout import Layout
    from semloc.sim.record import walk_frames
    from semloc.sim.render import Renderer

    world = truth_world("floor0")
    lay = Layout.from_world(world)
    frames = [f for f in walk_frames(world, lay, a.t + 1.0, 5.0, a.seed, walk="cover")]
    if not frames:
        print(f"--t {a.t}: the tour has no frame by then", file=sys.stderr)
        return 2
    fr = min(frames, key=lambda f: abs(f.t - a.t))
    rend = Renderer(world, 320, 240, seed=a.seed, layout=lay)
    rf = rend.render(fr, np.random.default_rng([a.seed, 4]))
    boxes = [o["bbox"] for o in rf.objects]
    fx, fy, cx, cy = (rend.intr.fx, rend.intr.fy, rend.intr.cx, rend.intr.cy)
    depth_w = W.wall_direction(rf.depth, rend.intr, boxes=boxes)
    v = W.vanishing_direction(rf.color, rend.intr, boxes=boxes)
    truth = W.wrap_quarter(-fr.pose[2])
    print(f"frame at t = {fr.t:.1f} s: depth gives {'no direction' if depth_w is None else f'{depth_w.angle:+.4f} rad'}; "
          f"vanishing points {'none' if v is None else f'{v.angle:+.4f} rad ({v.segments} of {v.used} segments, support {v.support:.2f})'}; "
          f"true {truth:+.4f} rad")
    img = np.ascontiguousarray(rf.color[..., ::-1]).copy()  # RGB -> BGR for OpenCV
    gray = cv2.cvtColor(np.ascontiguousarray(rf.color), cv2.COLOR_RGB2GRAY)
    S = W._segments(gray)
    if v is not None and len(S):
        mid = 0.5 * (S[:, :2] + S[:, 2:])
        d = S[:, 2:] - S[:, :2]
        length = np.hypot(d[:, 0], d[:, 1])
        unit = d / np.maximum(length, 1e-9)[:, None]
        # the tolerance and the shortest segment of vanishing_direction's own defaults, not restated here
        defaults = {k: p.default for k, p in inspect.signature(W.vanishing_direction).parameters.items()}
        width = rf.color.shape[1]
        w = W._vp_weights(v.angle, mid, unit, fx, cx, cy, math.radians(defaults["tol_deg"]))[0]
        for (x1, y1, x2, y2), wi, li in zip(S, w, length):
            if li < defaults["min_length"] * width:
                continue
            cv2.line(img, (int(x1), int(y1)), (int(x2), int(y2)), (0, 200, 0) if wi > 0 else (0, 0, 220), 1,
                     cv2.LINE_AA)
        for b in (v.angle, v.angle + math.pi / 2):
            c = math.cos(b)
            if abs(c) > 1e-6:
                u = (cx * c - fx * math.sin(b)) / c
                if -20 <= u <= width + 20:
                    cv2.circle(img, (int(round(u)), int(round(cy))), 5, (0, 255, 255), 2)
    z = rf.depth.astype(np.float32) * (1e-3 if rf.depth.dtype.kind in "ui" else 1.0)
    dv = cv2.applyColorMap(np.clip(z / 8.0 * 255, 0, 255).astype(np.uint8), cv2.COLORMAP_JET)
    dv[z <= 0] = 0
    out = np.hstack([img, np.full((img.shape[0], 6, 3), 255, np.uint8), dv])
    try:
        written = cv2.imwrite(a.figure, out)
    except cv2.error:
        written = False
    if not written:
        print(f"--figure {a.figure}: cannot write a PNG there", file=sys.stderr)
        return 2
    print(f"figure: {a.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
