#!/usr/bin/env python3
"""Time of one filter step with semantics (docs/model.md §3–9) on generated maps of
20, 10^3, 10^4, 10^5 and 10^6 nodes, against baselines measured in the same run:

* **floor** — the bare floor of a step on the same map: one CSR product with the
  stay term, the likelihood and the normalization (no GUC, no semantics), in numpy;
  the ratio "step / floor" is the figure docs/model.md and issue #11 ask for (≤ 2×);
* **numpy** — the same full step in the numpy formulation (``fast=False``), whose
  results the fused loops reproduce within 1e-12;
* **dense** — ``prior @ A * likelihood`` with a dense A, where A fits in memory.

    .venv/bin/python benchmarks/bench_core.py [--sizes 20,1000,100000,1000000] [--repeat 30]

One core: thread pools are pinned to 1 before numpy loads. The three steps are
run interleaved, round after round, and the minimum of each is reported (the
least disturbed run on a shared machine); the medians are printed too.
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
    ap.add_argument("--repeat", type=int, default=30)
    args = ap.parse_args()
    from semloc.core import kernels

    print(f"fused loops: {'numba ' + __import__('numba').__version__ if kernels.available() else 'not available (numpy only)'}"
          f" (used by default from {kernels.MIN_NODES:,d} nodes; measured here at every size)")
    rows = []
    for N in [int(s) for s in args.sizes.split(",")]:
        t0 = time.perf_counter()
        world = generated_world(N)
        fast = SemanticLocalizer(world, fast=True)
        ref = SemanticLocalizer(world, fast=False)
        build = time.perf_counter() - t0
        rng = np.random.default_rng(1)
        scene = np.array([0.6, 0.1, 0.2, 0.1])
        headings = iter(rng.uniform(-3, 3, 1_000_000))
        dets = [Detection(world.objects[2], 0.8), Detection(world.objects[1], 0.6)]
        tr, table = fast.tr, fast.likelihood_table(dets)
        state = {"p": np.full(N, 1.0 / N)}

        def floor():  # one CSR product + stay term, the likelihood, the normalization; kept as the next prior
            p = state["p"]
            m = tr.AT @ p
            m += tr.stay * p
            m *= table[world.node_class]
            m /= m.sum()
            state["p"] = m

        runs = {"step": lambda: fast.step(dets, heading=next(headings), scene=scene),
                "numpy": lambda: ref.step(dets, heading=next(headings), scene=scene), "floor": floor}
        if N <= DENSE_MAX:
            A = tr.dense()
            prior = np.full(N, 1.0 / N)
            lik = table[world.node_class]

            def dense_step():
                p = prior @ A * lik
                return p / p.sum()

            runs["dense"] = dense_step
        times = {k: [] for k in runs}
        for f in runs.values():
            f()  # warm-up (and the JIT's first call)
        for _ in range(args.repeat):
            for k, f in runs.items():
                t1 = time.perf_counter()
                f()
                times[k].append(time.perf_counter() - t1)
        best = {k: float(np.min(v)) for k, v in times.items()}
        med = {k: float(np.median(v)) for k, v in times.items()}
        rows.append((N, tr.nnz, build, best, med))
        print(f"  N={N:>9,d}: built in {build:.2f} s; step {best['step'] * 1e3:.3f} ms, floor "
              f"{best['floor'] * 1e3:.3f} ms ({best['step'] / best['floor']:.2f}x)", flush=True)

    print()
    print("| nodes | stored a_ji (N+2E) | step, with semantics | floor (CSR + stay + likelihood + norm.) "
          "| **step / floor** | numpy formulation | dense `prior @ A * lik` | step ns per (N+E) |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for N, nnz, build, b, m in rows:
        dense = f"{b['dense'] * 1e3:.3f} ms" if "dense" in b else "does not fit (N² floats)"
        print(f"| {N:,d} | {nnz:,d} | {b['step'] * 1e3:.3f} ms | {b['floor'] * 1e3:.3f} ms | "
              f"**{b['step'] / b['floor']:.2f}×** | {b['numpy'] * 1e3:.3f} ms | {dense} | {b['step'] * 1e9 / nnz:.1f} |")
    print()
    print("medians (ms): " + "; ".join(f"N={N:,d}: step {m['step'] * 1e3:.2f}, floor {m['floor'] * 1e3:.2f}, "
                                      f"numpy {m['numpy'] * 1e3:.2f}" for N, _, _, _, m in rows))


if __name__ == "__main__":
    main()
