"""Frames per second of `semloc simulate` rendering.

Prints, at QVGA and VGA: the renderer alone (the frames of `simulate`'s geometric walk), the
whole `simulate` loop (render + JPEG/PNG encoding + MCAP writing), and as the
baseline measured in the same run the background alone (a panorama slice with
the Xtion depth model, no objects); ratios are against that baseline and
against real time (30 Hz).

    .venv/bin/python benchmarks/bench_sim.py [--seconds 20]
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time

import numpy as np

from semloc.core import load_map
from semloc.sim.layout import Layout
from semloc.sim.record import simulate, walk_frames
from semloc.sim.render import Renderer


def fps_of(fn, n):
    t = time.perf_counter()
    for i in range(n):
        fn(i)
    return n / (time.perf_counter() - t)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per measurement (default 20)")
    ap.add_argument("--world", default="worlds/uc3m.yaml")
    a = ap.parse_args()
    world = load_map(a.world)
    rows = []
    for name, (w, h) in (("QVGA", (320, 240)), ("VGA", (640, 480))):
        secs = a.seconds if name == "QVGA" else a.seconds / 4
        lay = Layout.from_world(world)
        frames = walk_frames(world, lay, secs, 30, seed=0)  # the frames `simulate --seed 0` renders
        r = Renderer(world, w, h, seed=0, layout=lay)
        rr = np.random.default_rng(1)
        for f in frames[:60]:  # warm the caches (panoramas, sprites) as a long run would
            r.render(f, rr)
        pano = r.panorama(0)
        base = fps_of(lambda i: r._compose(pano, 0.01 * i, [], rr, 1.0, (1, 1, 1), "x"), len(frames))
        rend = fps_of(lambda i: r.render(frames[i], rr), len(frames))
        with tempfile.TemporaryDirectory() as d:
            out = os.path.join(d, "b.mcap")
            s = simulate(world, out, duration=secs, seed=0, width=w, height=h, renderer=r)
            sim = s.frames / s.seconds
            mb_min = s.size_bytes / s.frames * 1800 / 1e6
        rows.append((name, base, rend, sim, mb_min))
    print(f"{'resolution':<10} {'background fps':>15} {'render fps':>11} {'simulate fps':>13} "
          f"{'render/bg':>10} {'simulate/30Hz':>14} {'MB per minute':>14}")
    for name, base, rend, sim, mb in rows:
        print(f"{name:<10} {base:>15.0f} {rend:>11.0f} {sim:>13.0f} {rend / base:>10.2f} {sim / 30:>14.2f} {mb:>14.1f}")
    q = rows[0]
    print(f"\n`make demo` simulates 3600 QVGA frames: about {3600 / q[3]:.0f} s at the measured simulate rate.")


if __name__ == "__main__":
    main()
