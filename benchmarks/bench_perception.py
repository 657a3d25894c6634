"""Perception pipeline speed at QVGA and VGA on one core, split by stage.

Stages per frame: decode (JPEG colour + 16-bit PNG depth, as in a
recording or a compressed ROS topic), regions (depth → candidate regions),
features (region HOG/colour/geometry + global frame features), classifiers
(object SVM, scene SVM, reclassification) and core (one step of the
semloc.core filter on the uc3m map).  Frames are rendered by the simulator
(uc3m world, seed 150: not an evaluation seed).

Baselines measured in the same run: the bare decode (what any consumer of
the recording pays), the region stage without decimation (``work_width`` =
the full width), to show what the decimated depth buys, and the region stage
with one candidate per depth component (no floor extension, column splits or
merges), to show what the extra candidates cost.

    .venv/bin/python benchmarks/bench_perception.py [--frames 60] [--models DIR]
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import cv2
import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
cv2.setNumThreads(1)

HERE = os.path.dirname(os.path.abspath(__file__))
WORLD = os.path.join(HERE, "..", "worlds", "uc3m.yaml")


def rendered_frames(width: int, height: int, n: int, seed: int = 150):
    """n (color, depth, truth) frames of a simulated walk through uc3m."""
    from semloc.core import load_map
    from semloc.sim.render import Renderer
    from semloc.sim.walk import frame_schedule, teleop_walk

    world = load_map(WORLD)
    rng = np.random.default_rng(seed)
    segs = teleop_walk(world, duration=n / 10.0 + 5, rng=rng)
    truths = frame_schedule(segs, 10.0, rng)[:n]
    r = Renderer(world, width, height, seed)
    out = []
    for ft in truths:
        res = r.render(ft, rng)
        out.append((res.color, res.depth))
    return out


def encode(color, depth):
    ok1, jpg = cv2.imencode(".jpg", color[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, 90])
    ok2, png = cv2.imencode(".png", depth)
    assert ok1 and ok2
    return jpg, png


def bench(width, height, frames, recognizer, world, repeats):
    from semloc.core import SemanticLocalizer
    from semloc.core import Detection
    from semloc.perception.regions import RegionSettings, propose_regions

    enc = [encode(c, d) for c, d in frames]
    loc = SemanticLocalizer(world)
    cidx = {c: i for i, c in enumerate(world.objects)}
    t = dict(decode=0.0, regions=0.0, features=0.0, classifiers=0.0, core=0.0)
    naive = single = 0.0
    ncand = nsingle = 0
    full = RegionSettings(**{**recognizer.region_settings.to_json(), "work_width": width})
    one = RegionSettings(**{**recognizer.region_settings.to_json(), "to_floor": 0.0, "col_split": 0.0,
                            "col_split_m": 0.0, "merge_gap_m": 0.0})
    n = 0
    fx = 570.3 * width / 640.0
    intr = (fx, fx, (width - 1) / 2.0, (height - 1) / 2.0)
    for _ in range(repeats):
        for jpg, png in enc:
            t0 = time.perf_counter()
            color = cv2.cvtColor(cv2.imdecode(jpg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
            depth = cv2.imdecode(png, cv2.IMREAD_UNCHANGED)
            t["decode"] += time.perf_counter() - t0
            rec = recognizer.recognize(color, depth, intr, timings=t)
            t0 = time.perf_counter()
            dets = [Detection(d.cls, d.p) for d in rec.detections if d.cls in cidx]
            loc.step(dets, heading=None, scene=rec.scene)
            t["core"] += time.perf_counter() - t0
            t0 = time.perf_counter()
            propose_regions(depth, *intr, full)
            naive += time.perf_counter() - t0
            t0 = time.perf_counter()
            nsingle += len(propose_regions(depth, *intr, one, color)[0])
            single += time.perf_counter() - t0
            ncand += len(propose_regions(depth, *intr, recognizer.region_settings, color)[0])
            n += 1
    return {k: v / n for k, v in t.items()}, (naive / n, single / n, ncand / n, nsingle / n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="distinct rendered frames per resolution (default 60)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the frames (default 3)")
    ap.add_argument("--models", default=None, help="models directory (default: the shipped models)")
    a = ap.parse_args(argv)
    from semloc.core import load_map
    from semloc.perception import Recognizer

    world = load_map(WORLD)
    rec = Recognizer.load(a.models).for_world(world.objects, world.scenes)
    print(f"perception pipeline, one core (OpenCV threads 1), {a.frames} rendered uc3m frames x {a.repeats}")
    rows = []
    for name, (w, h) in (("QVGA", (320, 240)), ("VGA", (640, 480))):
        frames = rendered_frames(w, h, a.frames)
        per, naive = bench(w, h, frames, rec, world, a.repeats)
        rows.append((name, per, naive))
    stages = ["decode", "regions", "features", "classifiers", "core"]
    head = f"{'mode':<6}" + "".join(f"{s:>13}" for s in stages) + f"{'total':>11}{'FPS':>8}{'goal 30':>9}"
    print(head)
    for name, per, naive in rows:
        tot = sum(per.values())
        print(f"{name:<6}" + "".join(f"{per[s] * 1e3:>10.2f} ms" for s in stages)
              + f"{tot * 1e3:>8.2f} ms{1.0 / tot:>8.1f}{(1.0 / tot) / 30.0:>8.2f}x")
    print("\nratios against baselines measured in this run:")
    for name, per, naive in rows:
        tot = sum(per.values())
        print(f"  {name}: end to end / decode alone = {tot / per['decode']:.2f}x; "
              f"regions decimated {per['regions'] * 1e3:.2f} ms vs full resolution {naive[0] * 1e3:.2f} ms "
              f"({naive[0] / max(per['regions'], 1e-9):.1f}x faster); {naive[2]:.1f} candidates a frame "
              f"vs {naive[3]:.1f} with one per component ({naive[1] * 1e3:.2f} ms, candidates cost "
              f"{per['regions'] / max(naive[1], 1e-9):.2f}x in the region stage)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
