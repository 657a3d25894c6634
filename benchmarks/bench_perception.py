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

Then the ``onnx`` detector backend beside the ``svm`` one, end to end on the
same frames (decode, letterbox + network, output decoding + NMS, the scene
model, the core): a YOLO v8-layout network of 80 labels at 320×320 and at
640×640 input, built on the spot (semloc.perception.detectors.synthetic, needs
the onnx package). It is a **stand-in, not a trained YOLO**: random 3×3
convolutions at strides 2–16 of about 0.28 / 1.1 GMAC (320 / 640), against
~4.4 GMAC for YOLOv8n at 640; its figures scale the network stage, not what a
trained model detects.

And the walls' direction that map building measures in every frame's depth
(semloc.perception.walls), against the svm pipeline's time per frame.

    .venv/bin/python benchmarks/bench_perception.py [--frames 60] [--models DIR] [--no-onnx]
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


def bench(width, height, frames, recognizer, world, repeats, candidates=True):
    from semloc.core import SemanticLocalizer
    from semloc.core import Detection
    from semloc.perception.regions import RegionSettings, propose_regions

    enc = [encode(c, d) for c, d in frames]
    loc = SemanticLocalizer(world)
    cidx = {c: i for i, c in enumerate(world.objects)}
    t = dict(decode=0.0, regions=0.0, features=0.0, classifiers=0.0, core=0.0)
    naive = single = 0.0
    ncand = nsingle = 0
    if candidates:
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
            n += 1
            if not candidates:
                continue
            t0 = time.perf_counter()
            propose_regions(depth, *intr, full)
            naive += time.perf_counter() - t0
            t0 = time.perf_counter()
            nsingle += len(propose_regions(depth, *intr, one, color)[0])
            single += time.perf_counter() - t0
            ncand += len(propose_regions(depth, *intr, recognizer.region_settings, color)[0])
    return {k: v / n for k, v in t.items()}, (naive / n, single / n, ncand / n, nsingle / n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="distinct rendered frames per resolution (default 60)")
    ap.add_argument("--repeats", type=int, default=3, help="passes over the frames (default 3)")
    ap.add_argument("--models", default=None, help="models directory (default: the shipped models)")
    ap.add_argument("--no-onnx", action="store_true", help="skip the onnx backend")
    a = ap.parse_args(argv)
    from semloc.core import load_map
    from semloc.perception import Recognizer

    world = load_map(WORLD)
    rec = Recognizer.load(a.models).for_world(world.objects, world.scenes)
    print(f"perception pipeline, one core (OpenCV threads 1), {a.frames} rendered uc3m frames x {a.repeats}")
    rows = []
    rendered = {}
    for name, (w, h) in (("QVGA", (320, 240)), ("VGA", (640, 480))):
        frames = rendered[name] = rendered_frames(w, h, a.frames)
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
    bench_walls(rendered, rows, a.repeats)
    if not a.no_onnx:
        bench_onnx(rendered, rows, world, a)
    return 0


def bench_walls(rendered: dict, svm_rows: list, repeats: int) -> None:
    """The walls' direction of map building (docs/model.md §16 "Wall headings") on the same frames, against
    the svm pipeline's end-to-end time measured above (what map building pays per frame anyway)."""
    from semloc.drivers.base import CameraIntrinsics
    from semloc.perception.walls import vanishing_direction, wall_direction

    def per_frame(fn, items) -> tuple:
        """(seconds a call, calls that gave a direction) of ``fn`` over ``items``, ``repeats`` passes."""
        found = 0
        t0 = time.perf_counter()
        for _ in range(repeats):
            for x in items:
                found += fn(x) is not None
        return (time.perf_counter() - t0) / (repeats * len(items)), found

    print("\nwall direction (map building, semloc.perception.walls), per frame:")
    for name, per, _ in svm_rows:
        frames = rendered[name]
        h, w = frames[0][1].shape
        intr = CameraIntrinsics.xtion(w, h)
        dt, found = per_frame(lambda depth: wall_direction(depth, intr), [depth for _, depth in frames])
        # where depth gives no direction, the colour image's vanishing points (§16 "Vanishing points")
        vp, found_v = per_frame(lambda color: vanishing_direction(color, intr), [color for color, _ in frames])
        tot = sum(per.values())
        calls = repeats * len(frames)
        print(f"  {name}: {dt * 1e3:.2f} ms ({dt / tot:.2f}x the svm pipeline's {tot * 1e3:.2f} ms; "
              f"{found} of {calls} frames gave one: these frames face their objects from close, "
              f"no boxes left out)")
        print(f"  vanishing points at {name}: {vp * 1e3:.2f} ms ({vp / dt:.2f}x the depth wall direction's "
              f"{dt * 1e3:.2f} ms measured with it, {vp / tot:.2f}x the svm pipeline's; {found_v} of "
              f"{calls} frames gave one; map building runs it only where depth gave none)")
    # the wall odometry's filter runs on every frame too, and its smoother once per map (docs/model.md §16)
    from semloc.mapping.posegraph import WallOdometry

    wo, n = WallOdometry(), 10000
    t0 = time.perf_counter()
    for k in range(n):
        wo.step(0.2 * k, (0.1 * k, 0.0, 0.001 * k), 0.001 * k if k % 3 else None)
    step = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    wo.smoothed()
    smooth = time.perf_counter() - t0
    print(f"  wall odometry (semloc.mapping.posegraph.WallOdometry): {step * 1e6:.1f} us a frame "
          f"({step / dt:.3f}x the wall direction's at {name}); its smoother over a {n}-frame tour (2000 s at "
          f"5 Hz), once when the map is made: {smooth * 1e3:.0f} ms")


def bench_onnx(rendered: dict, svm_rows: list, world, a) -> None:
    """The onnx backend (stand-in networks at 320 and 640 input) beside the svm, same frames, same run."""
    import tempfile

    try:
        from semloc.perception.detectors.synthetic import conv_model
    except ImportError:
        print("\nonnx backend: skipped (pip install onnx to build the stand-in networks)")
        return
    from semloc.perception import Recognizer
    from semloc.perception.detectors import ClassMap, make_detector

    names = ClassMap.load("coco").names
    print("\nonnx backend (YOLO v8-layout STAND-IN network with random weights, not a trained YOLO; "
          "0.28 GMAC at 320, 1.1 GMAC at 640), end to end, one core:")
    print(f"{'mode':<6}{'detector':<14}{'network':>12}{'postprocess':>13}{'total':>11}{'FPS':>8}{'vs svm':>9}")
    svm_total = {name: sum(per.values()) for name, per, _ in svm_rows}
    for name, _, _ in svm_rows:
        print(f"{name:<6}{'svm':<14}{'':>12}{'':>13}{svm_total[name] * 1e3:>8.2f} ms{1 / svm_total[name]:>8.1f}"
              f"{1.0:>8.2f}x")
    with tempfile.TemporaryDirectory() as tmp:
        for size in (320, 640):
            path = conv_model(os.path.join(tmp, f"standin{size}.onnx"), size, labels=80, names=names)
            det = make_detector("onnx", model=path)
            rec = Recognizer.load(a.models, detector=det).for_world(world.objects, world.scenes)
            for name, frames in rendered.items():
                h, w = frames[0][1].shape
                per, _ = bench(w, h, frames, rec, world, a.repeats, candidates=False)
                tot = sum(per.values())
                print(f"{name:<6}{f'onnx {size}x{size}':<14}{per.get('network', 0) * 1e3:>9.2f} ms"
                      f"{per.get('postprocess', 0) * 1e3:>10.2f} ms{tot * 1e3:>8.2f} ms{1 / tot:>8.1f}"
                      f"{svm_total[name] / tot:>8.2f}x")


if __name__ == "__main__":
    sys.exit(main())
