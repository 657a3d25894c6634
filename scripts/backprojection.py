#!/usr/bin/env python3
"""Proof that a simulated recording is geometrically consistent (issue #12, docs/simulate.md "Geometry").

    python scripts/backprojection.py [--duration 120] [--seed 200] [--fps 10] [--figure docs/img/backprojection.png]

Simulates a tour of worlds/uc3m.yaml, reads the recording back (MCAP: depth, camera_info, /odom, ground truth)
and back-projects each ground-truth object box: the median of the box's valid depth nearer than 4.2 m (the
object, not the wall behind) and not on the floor at the box centre, with the camera_info intrinsics, through the camera mount
(docs/model.md §17) and a robot pose — the *true* pose of the ground truth, and the *odometry* pose (/odom taken
to the map with the odom→map offset of the first frame: what a robot that knows where it started would use).
Reports the distance (x, y on the floor) to the object's true position, median and 95th percentile, and how the
odometry error grows with the distance driven; writes a figure. Seeds: development (200-299) by default.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
NEAR_M = 4.2  # depth nearer than this is the object (the walls behind are farther, docs/simulate.md)


def read_recording(path: str) -> list[dict]:
    """Per frame: stamp, depth (m), intrinsics, odom pose (x, y, yaw), truth dict."""
    import cv2
    from mcap_ros1.reader import read_ros1_messages

    frames: dict = {}
    for m in read_ros1_messages(path, topics=["/camera/depth/image_raw/compressedDepth", "/camera/depth/image_raw",
                                              "/camera/rgb/camera_info", "/odom", "/semloc/ground_truth"]):
        f = frames.setdefault(m.log_time_ns, {})
        msg = m.ros_msg
        if m.topic.endswith("compressedDepth"):
            f["depth"] = cv2.imdecode(np.frombuffer(bytes(msg.data[12:]), np.uint8), cv2.IMREAD_UNCHANGED) * 1e-3
        elif m.topic == "/camera/depth/image_raw":
            f["depth"] = np.frombuffer(bytes(msg.data), "<u2").reshape(msg.height, msg.width) * 1e-3
        elif m.topic == "/camera/rgb/camera_info":
            f["intr"] = (msg.K[0], msg.K[4], msg.K[2], msg.K[5])
        elif m.topic == "/odom":
            q = msg.pose.pose.orientation
            f["odom"] = (msg.pose.pose.position.x, msg.pose.pose.position.y, 2 * math.atan2(q.z, q.w))
        else:
            f["truth"] = json.loads(msg.data)
    return [frames[k] for k in sorted(frames)]


def box_point(depth: np.ndarray, bbox, intr, near: float = NEAR_M, cam_h: float = 0.8):
    """The optical-frame point of a box: the median depth of its valid pixels nearer than ``near`` that are not
    floor (more than 5 cm above it, the camera being ``cam_h`` m up), at the box centre; None if too few."""
    from semloc.core.geometry import backproject

    x, y, w, h = bbox
    d = depth[y:y + h, x:x + w]
    rows = np.arange(y, y + h, dtype=float)[:, None]
    height = cam_h - backproject(0.0, rows, d, intr)[..., 1]
    d = d[(d > 0) & (d < near) & (height > 0.05)]
    if d.size < 10:
        return None
    return backproject(x + (w - 1) / 2, y + (h - 1) / 2, float(np.median(d)), intr)


def cut(bbox, shape) -> bool:
    """Whether a box touches the image border (the object is cut off: the box centre is not the object's)."""
    x, y, w, h = bbox
    return x <= 0 or x + w >= shape[1]


def poses(frames: list[dict]):
    """Per frame (frame, truth, true pose, odometry pose in the map frame, metres driven so far), the poses as
    (x, y, yaw) arrays: what the evaluation and tests/test_sim_geometry.py back-project with."""
    from semloc.sim.motion import _compose

    origin = np.asarray(frames[0]["truth"]["odom_to_map"], float)
    s, last = 0.0, None
    for f in frames:
        tr = f["truth"]
        pose = np.asarray(tr["pose"], float)
        if last is not None:
            s += float(np.hypot(*(pose[:2] - last[:2])))
        last = pose
        yield f, tr, pose, _compose(origin, np.asarray(f["odom"], float)), s


def evaluate(frames: list[dict], min_visible: float = 0.5) -> dict:
    """Errors (m, on the floor) of every ground-truth object seen at least ``min_visible`` and not cut off by the
    left or right image border, with the true and the odometry pose, and the distance driven (m, true path)
    when it was seen."""
    from semloc.core.geometry import CameraMount, camera_to_world

    mount = CameraMount()
    true_err, odom_err, driven, classes = [], [], [], []
    s = 0.0
    for f, tr, pose, odom_map, s in poses(frames):
        for ob in tr["objects"]:
            if "position" not in ob or ob["visible"] < min_visible or cut(ob["bbox"], f["depth"].shape):
                continue
            p = box_point(f["depth"], ob["bbox"], f["intr"])
            if p is None:
                continue
            truth = np.asarray(ob["position"], float)
            true_err.append(float(np.linalg.norm(camera_to_world(p, pose, mount)[:2] - truth[:2])))
            odom_err.append(float(np.linalg.norm(camera_to_world(p, odom_map, mount)[:2] - truth[:2])))
            driven.append(s)
            classes.append(ob["class"])
    return {"true": np.array(true_err), "odom": np.array(odom_err), "driven": np.array(driven), "classes": classes,
            "distance": s}


def summary(res: dict) -> dict:
    out = {"objects": int(len(res["true"])), "driven_m": round(res["distance"], 1)}
    for k in ("true", "odom"):
        e = res[k]
        out[k] = {"median": round(float(np.median(e)), 3), "p95": round(float(np.percentile(e, 95)), 3)}
    # growth of the odometry error with the distance driven: per third of the tour
    edges = np.linspace(0, max(res["distance"], 1e-6), 4)
    out["odom_by_distance"] = []
    for a, b in zip(edges, edges[1:]):
        sel = (res["driven"] >= a) & (res["driven"] <= b)
        if sel.any():
            out["odom_by_distance"].append({"driven_m": [round(a, 1), round(b, 1)],
                                            "median": round(float(np.median(res["odom"][sel])), 3)})
    return out


def figure(res: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(10, 3.6))
    ax[0].scatter(res["driven"], res["odom"], s=4, alpha=0.5, color="tab:orange", label="odometry pose")
    ax[0].scatter(res["driven"], res["true"], s=4, alpha=0.5, color="tab:blue", label="true pose")
    ax[0].set_xlabel("distance driven when seen (m)")
    ax[0].set_ylabel("back-projection error (m)")
    ax[0].legend()
    bins = np.linspace(0, max(float(res["odom"].max()), 0.5), 40)
    ax[1].hist(res["true"], bins=bins, alpha=0.6, color="tab:blue", label="true pose")
    ax[1].hist(res["odom"], bins=bins, alpha=0.6, color="tab:orange", label="odometry pose")
    ax[1].set_xlabel("error on the floor (m)")
    ax[1].set_ylabel("objects (frames)")
    ax[1].legend()
    fig.suptitle("Depth of ground-truth boxes back-projected to the map vs the objects' true positions")
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=90)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--world", default=os.path.join(ROOT, "worlds", "uc3m.yaml"))
    ap.add_argument("--duration", type=float, default=120.0)
    ap.add_argument("--seed", type=int, default=200)
    ap.add_argument("--fps", type=float, default=10.0)
    ap.add_argument("--figure", default=os.path.join(ROOT, "docs", "img", "backprojection.png"))
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args(argv)
    from semloc.core import load_map
    from semloc.sim.record import simulate

    world = load_map(args.world)
    with tempfile.TemporaryDirectory() as tmp:
        rec = os.path.join(tmp, "tour.mcap")
        simulate(world, rec, duration=args.duration, seed=args.seed, fps=args.fps)
        res = evaluate(read_recording(rec))
    out = summary(res)
    print(json.dumps(out, indent=1))
    if args.figure:
        figure(res, args.figure)
        print(f"wrote {args.figure}", file=sys.stderr)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
