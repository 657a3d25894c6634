"""``semloc demo``: the paper's experiment end to end (what ``make demo`` runs).

1. simulate a teleoperated run through worlds/uc3m.yaml (seed 7, never used in training);
2. replay it through MCAPReplayDriver, the recognizers and the core — the
   same pipeline the ROS nodes use;
3. build a map from a simulated tour (``semloc map build``), draw it beside the true one and localize the
   recording on both; run the experiments beyond the paper (event-level, several seeds each);
4. write demo-report/: report.html, fig6/7/8.png, frames, summary.json, and
   print the docs/model.md §10 table next to the paper's figures.
"""
from __future__ import annotations

import json
import os
import sys
import time

from semloc.cli import CLIError
from semloc.cli.common import load_world, progress

def default_world() -> str:
    """worlds/uc3m.yaml of the working directory if there, else the bundled one (package data)."""
    from semloc.data import world_path

    local = os.path.join("worlds", "uc3m.yaml")
    return local if os.path.isfile(local) else world_path("uc3m")


def add_arguments(p):
    p.add_argument("--out", default="demo-report", metavar="DIR", help="report directory (default: demo-report)")
    p.add_argument("--world", default=None, metavar="MAP.yaml", help="the world (default: worlds/uc3m.yaml)")
    p.add_argument("--seed", type=int, default=7, help="simulation seed (default 7; models were trained on others)")
    p.add_argument("--duration", type=float, default=120.0, help="seconds of teleoperation to simulate (default 120)")
    p.add_argument("--resolution", choices=("qvga", "vga"), default="qvga", help="camera resolution (default qvga)")
    p.add_argument("--models", metavar="DIR", help="trained models (default: the shipped models)")
    p.add_argument("--experiments", default="all", metavar="NAMES",
                   help="comma-separated experiments to run, 'all' (default) or 'none'")
    p.add_argument("--pipeline-seeds", type=int, default=0, metavar="N",
                   help="also run the full pipeline (simulate + replay) on N more seeds (1..N) and report mean ± std")
    p.add_argument("--pipeline-duration", type=float, default=60.0, metavar="S",
                   help="seconds per extra pipeline seed (default 60)")
    p.add_argument("--map-tour-seed", type=int, default=307, metavar="SEED",
                   help="seed of the simulated tour the demo builds a map from (default 307, a map-building "
                        "held-out seed)")
    p.add_argument("--map-tour-duration", type=float, default=600.0, metavar="S",
                   help="seconds of that tour (default 600; 90 with --quick)")
    p.add_argument("--no-mapping", action="store_true", help="skip building a map from a tour")
    p.add_argument("--quick", action="store_true", help="a short demo (for tests): quick experiments")
    p.add_argument("--keep-recording", action="store_true", help="keep the simulated MCAP in the report directory")


def _stage(msg: str) -> None:
    print(f"[demo] {msg}", file=sys.stderr, flush=True)


class FramePicker:
    """Keeps a few camera frames with their detections for the report: one per
    true scene, plus one with several detections."""

    def __init__(self, scenes, limit: int = 4):
        self.want = list(scenes)
        self.limit = limit
        self.frames: list = []
        self.taken: set = set()
        self.view_frames = 0
        self.t0 = None

    def __call__(self, res, frame):
        if self.t0 is None:
            self.t0 = frame.t
        dets = res.detections
        self.view_frames = self.view_frames + 1 if dets else 0
        if len(self.frames) >= self.limit or not dets or self.view_frames < 12:
            return
        scene = (frame.truth or {}).get("scene")
        key = "several" if len(dets) >= 2 and "several" not in self.taken else scene
        if key in self.taken or key is None:
            return
        self.taken.add(key)
        boxes = [{"class": d.cls, "p": d.p, "bbox": d.bbox} for d in dets]
        where = f"true room: {(frame.truth or {}).get('supernode')} ({scene})"
        self.frames.append((frame.color.copy(), boxes, f"t = {frame.t - self.t0:.1f} s, {where}"))


def _pipeline_seeds(world, n: int, duration: float, models, width, height, out_dir) -> dict:
    """The full pipeline on seeds 1..n: mean ± std of the §10 improvements (``models``: the Recognizer)."""
    import numpy as np

    from semloc.pipeline.replay import replay_recording
    from semloc.sim.record import simulate

    rows = []
    for seed in range(1, n + 1):
        path = os.path.join(out_dir, f".seed{seed}.mcap")
        try:
            simulate(world, path, duration=duration, seed=seed, width=width, height=height)
            r = replay_recording(path, world, recognizer=models)
        finally:
            if os.path.exists(path):
                os.unlink(path)
        f = r.figures
        rows.append({"seed": seed, "node_improvement_pp": f["node_improvement_pp"],
                     "supernode_improvement_pp": f["supernode_improvement_pp"],
                     **{f"acc_{k}": v for k, v in f["map_accuracy"].items()}})
        _stage(f"  seed {seed}: node {f['node_improvement_pp']:+.2f} pp, supernode {f['supernode_improvement_pp']:+.2f} pp")

    def ms(key):
        xs = np.array([r[key] for r in rows if r[key] is not None], dtype=float)
        return {"mean": float(xs.mean()), "std": float(xs.std(ddof=1)) if len(xs) > 1 else 0.0, "n": int(len(xs))}

    keys = ["node_improvement_pp", "supernode_improvement_pp", "acc_node", "acc_node_g", "acc_supernode", "acc_supernode_g"]
    figs = {k: ms(k) for k in keys}
    table = {"columns": ["figure", "mean", "std", "seeds"],
             "rows": [[k, f"{v['mean']:.3f}", f"{v['std']:.3f}", v["n"]] for k, v in figs.items()]}
    helps = figs["node_improvement_pp"]["mean"] > 0 and figs["supernode_improvement_pp"]["mean"] > 0
    return {"name": "pipeline-seeds", "title": f"Full pipeline on {n} seeds of {os.path.basename(world.path or 'the world')}",
            "description": f"simulate {duration:.0f} s + replay through the recognizers and the core, seeds 1..{n}",
            "figures": figs, "per_seed": rows, "table": table,
            "findings": ["semantics improves on the HMM alone at both levels on average" if helps else
                         "semantics does NOT improve on the HMM alone at both levels on average (it hurts)"]}


def run(args) -> int:
    from semloc.drivers import DriverError
    from semloc.perception.model_io import ModelError
    from semloc.pipeline.replay import replay_recording
    from semloc.report import format_summary, write_report
    from semloc.sim.record import simulate

    import math

    from semloc.util import atomic_write, check_output_dir

    t_all = time.perf_counter()
    for flag, v in (("--duration", args.duration), ("--pipeline-duration", args.pipeline_duration),
                    ("--map-tour-duration", args.map_tour_duration)):
        if not (math.isfinite(v) and 0 < v <= 3600):
            raise CLIError(f"{flag} {v:g}: must be a number of seconds in (0, 3600]")
    if args.pipeline_seeds < 0:
        raise CLIError(f"--pipeline-seeds {args.pipeline_seeds}: must be 0 or more")
    names = []
    if args.experiments != "none":
        from semloc.experiments import NAMES

        names = NAMES if args.experiments == "all" else [n.strip() for n in args.experiments.split(",") if n.strip()]
        unknown = [n for n in names if n not in NAMES]
        if unknown:
            raise CLIError(f"--experiments: unknown {', '.join(unknown)[:200]}; known: {', '.join(NAMES)}")
    world_path = args.world or default_world()
    out = args.out
    check_output_dir(out, "--out")  # before any work: a read-only or full disk is refused now
    world = load_world(world_path)
    from semloc.perception import load_recognizer

    try:  # the models too, before minutes of simulation
        recognizer = load_recognizer(args.models, world=world)
    except ModelError as exc:
        raise CLIError(str(exc)) from None
    width, height = (320, 240) if args.resolution == "qvga" else (640, 480)
    duration = min(args.duration, 30.0) if args.quick else args.duration

    rec_path = os.path.join(out, "recording.mcap")
    _stage(f"1/4 simulating {duration:.0f} s of teleoperation in {world_path} (seed {args.seed}, {args.resolution})")
    summ = simulate(world, rec_path, duration=duration, seed=args.seed, width=width, height=height,
                    progress=lambda it, total=None: progress(it, total=total, desc="simulate", unit="frame"))
    _stage(f"    {summ}")

    _stage("2/4 replaying it through MCAPReplayDriver, the recognizers and the core")
    picker = FramePicker(world.scenes)
    recognized = []  # each frame's recognition, for localizing on the built map without recognizing it again

    def on_frame(res, frame):
        picker(res, frame)
        recognized.append((frame.t, frame.seq, frame.truth, frame.odom_heading, res.detections, res.scene, res.p0))

    try:
        result = replay_recording(rec_path, world, recognizer=recognizer, out=os.path.join(out, "run.jsonl"),
                                  events_out=os.path.join(out, "run.events.jsonl"), on_frame=on_frame,
                                  progress=lambda it, total: progress(it, total=total, desc="replay", unit="frame"))
    except (ModelError, DriverError) as exc:
        raise CLIError(str(exc)) from None
    _stage(f"    {result.frames} frames at {result.figures['fps']:.1f} FPS, {len(result.records)} observation steps")

    exps = []
    if not args.no_mapping:
        from semloc.mapping import MappingError
        from semloc.mapping.report import tour_section

        tour_s = min(args.map_tour_duration, 90.0) if args.quick else args.map_tour_duration
        _stage(f"3/4 a map from a {tour_s:.0f} s tour (seed {args.map_tour_seed}), and the recording localized on it")
        try:
            sec = tour_section(world, out, rec_path, tour_seed=args.map_tour_seed, duration=tour_s,
                               models_dir=args.models, recognized=recognized,
                               progress=lambda it, total=None: progress(it, total=total, desc="tour", unit="frame"))
        except (MappingError, ModelError, DriverError) as exc:
            raise CLIError(f"building the demo's map: {exc}") from None
        f = sec["figures"]
        _stage(f"    built map: {f['built_nodes']} nodes, precision {f['node_precision']:.2f}, recall "
               f"{f['node_recall']:.2f}, edges {f['edge_recall']:.2f} found; written to {out}/built_map.yaml")
        exps.append(sec)
    if names:
        from semloc.experiments import run_experiment

        _stage(f"3/4 experiments beyond the paper: {', '.join(names)}")
        for name in names:
            t0 = time.perf_counter()
            exps.append(run_experiment(name, quick=args.quick, out_dir=os.path.join(out, "experiments")))
            _stage(f"    {name}: {time.perf_counter() - t0:.1f} s")
    if args.pipeline_seeds:
        _stage(f"3/4 the full pipeline on {args.pipeline_seeds} more seeds ({args.pipeline_duration:.0f} s each)")
        ps = _pipeline_seeds(world, args.pipeline_seeds, args.pipeline_duration, recognizer, width, height, out)
        atomic_write(os.path.join(out, "pipeline-seeds.json"), json.dumps(ps, indent=2, default=str))
        exps.append(ps)

    _stage(f"4/4 writing the report to {out}/")
    summary = write_report(result.records, out, frames=picker.frames, experiments=exps,
                           title=f"semloc demo: {os.path.basename(world_path)}, seed {args.seed}")
    summary["replay"] = {"frames": result.frames, "fps": result.figures["fps"],
                         "scene_accuracy_frames": result.figures["scene_accuracy_frames"],
                         "dropped_views": result.figures["dropped_views"], "labels": result.labels,
                         "recording": {"frames": summ.frames, "megabytes": summ.size_bytes / 1e6,
                                       "seconds": summ.duration}}
    # MAP accuracy over time (docs/model.md §10): the replay has each frame's truth, the records alone do not
    summary.update({k: result.figures[k] for k in ("time_accuracy", "time_frames") if k in result.figures})
    atomic_write(os.path.join(out, "summary.json"), json.dumps(summary, indent=2, default=str))
    if not args.keep_recording and os.path.exists(rec_path):
        os.unlink(rec_path)

    print(format_summary(summary))
    sa = result.figures["scene_accuracy_frames"]
    if sa["frames"]:
        print(f"scene accuracy over {sa['frames']} frames: P0 {100 * sa['p0']:.1f} %, P(ξ|O) {100 * sa['reclassified']:.1f} %")
    for e in exps:
        if isinstance(e, dict) and e.get("name") == "mapping":
            from semloc.mapping.report import summary_lines

            print("\n".join(summary_lines(e["figures"])))
    print(f"report: {os.path.join(out, 'report.html')} ({time.perf_counter() - t_all:.0f} s)")
    return 0
