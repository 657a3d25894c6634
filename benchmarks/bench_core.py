#!/usr/bin/env python3
"""Time of one filter step with semantics (docs/model.md §3–9) on generated maps of
20, 10^3, 10^4, 10^5 and 10^6 nodes, beside a dense numpy forward step
(``prior @ A * likelihood``) measured in the same run where A fits in memory.

    .venv/bin/python benchmarks/bench_core.py [--sizes 20,1000,100000,1000000] [--repeat 20]

One core: thread pools are pinned to 1 before numpy loads.
"""
import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

from semloc.core import Detection, SemanticLocalizer  # noqa: E402
from semloc.core.maps import Edge, Node, Supernode, WorldMap  # noqa: E402

DENSE_MAX = 20_000  # an N×N float64 matrix of 20k nodes is 3.2 GB


def generated_world(N: int, room: int = 10, seed: int = 0) -> WorldMap:
    """Rooms of ``room`` nodes on a chain inside, each room's last node a door to the next room,
    plus one random chord per room: about 1.1 edges per node, every edge with β."""
    rng = np.random.default_rng(seed)
    objects = ["door", "chair", "table", "monitor", "cabinet", "shelf"]
    scenes = ["laboratory", "garage", "classroom", "office"]
    M = max(1, N // room)
    sups = [Supernode(m, scenes[m % 4] if m % 3 else None) for m in range(M)]
    cls = rng.integers(1, len(objects), N)
    nodes = []
    for i in range(N):
        m = min(i // room, M - 1)
        door = (i % room == room - 1) and m < M - 1
        nodes.append(Node(i, m, "door" if door else objects[cls[i]], "door" if door else "object", None))
    b = rng.uniform(-np.pi, np.pi, size=(N, 2))
    edges = [Edge(i, i + 1, float(b[i, 0]), float(b[i, 1])) for i in range(N - 1)]
    chords = set()
    for m in range(M):
        lo, hi = m * room, min(N, (m + 1) * room)
        if hi - lo > 3:
            a, c = sorted(rng.choice(np.arange(lo, hi), 2, replace=False))
            if c - a > 1 and (a, c) not in chords:
                chords.add((a, c))
                edges.append(Edge(int(a), int(c), 0.3, -0.3))
    return WorldMap(objects, scenes, sups, nodes, edges)


def timeit(fn, repeat):
    fn()  # warm-up
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="20,1000,10000,100000,1000000")
    ap.add_argument("--repeat", type=int, default=15)
    args = ap.parse_args()
    rows = []
    for N in [int(s) for s in args.sizes.split(",")]:
        t0 = time.perf_counter()
        world = generated_world(N)
        loc = SemanticLocalizer(world)
        build = time.perf_counter() - t0
        rng = np.random.default_rng(1)
        scene = np.array([0.6, 0.1, 0.2, 0.1])
        headings = iter(rng.uniform(-3, 3, 100000))

        def step():
            loc.step([Detection(world.objects[2], 0.8), Detection(world.objects[1], 0.6)], heading=next(headings), scene=scene)

        t_step = timeit(step, args.repeat)
        dense = None
        if N <= DENSE_MAX:
            A = loc.tr.dense()
            prior = np.full(N, 1.0 / N)
            lik = rng.random(N)

            def dense_step():
                p = prior @ A * lik
                return p / p.sum()

            dense = timeit(dense_step, args.repeat)
        rows.append((N, loc.tr.nnz, build, t_step, dense))
        print(f"  N={N:>9,d}: built in {build:.2f} s", flush=True)

    print()
    print("| nodes | stored a_ji (N+2E) | semloc step, with semantics | dense `prior @ A * lik` | dense / semloc | semloc ns per (N+E) |")
    print("|---:|---:|---:|---:|---:|---:|")
    for N, nnz, build, t, d in rows:
        dense = f"{d * 1e3:.3f} ms" if d is not None else "does not fit (N² floats)"
        ratio = f"{d / t:.1f}×" if d is not None else "—"
        print(f"| {N:,d} | {nnz:,d} | {t * 1e3:.3f} ms | {dense} | {ratio} | {t * 1e9 / nnz:.1f} |")


if __name__ == "__main__":
    main()
