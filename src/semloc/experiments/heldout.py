"""The held-out evaluation behind the README's accuracy figures (``make evaluate``, scripts/evaluate.sh).

For every bundled world and every held-out seed (1–10: never trained or tuned on, docs seeds policy) a
short recording is simulated and replayed through the full pipeline (recognizers + core) once; from that
one pass come

* step-level scene accuracy of P0 and of P(ξ | O) (docs/model.md §7; :func:`semloc.report.scene_accuracy`),
* object precision and recall per class (every frame's detections against the ground truth's countable
  boxes, as ``semloc train --evaluate`` counts them),
* the §10 figures: node and room gains and MAP accuracy with and without semantics.

``python -m semloc.experiments.heldout --out out/evaluate`` writes ``summary.json`` and ``summary.md``
there and prints the summary; a seed that misses the issue #13 targets (P0 ≥ 0.85, P(ξ|O) above P0) is
named in the findings.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Callable, Optional, Sequence

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
WORLDS = ("uc3m", "building")
SEEDS = tuple(range(1, 11))
P0_TARGET = 0.85
#: The run `make evaluate` makes of each seed (scripts/evaluate.sh passes no other unless told).
DURATION_S = 240.0
FPS = 10.0


def evaluate_seed(world, seed: int, duration: float, fps: float, work: str, recognizer,
                  keep: bool = False, config=None) -> dict:
    """Simulate ``seed`` of ``world`` and replay it once: the seed's figures and its object counts.
    ``config``: the PipelineConfig of the replay (None: the defaults)."""
    from semloc.perception.training import Evaluation, split_countable
    from semloc.pipeline.replay import replay_recording
    from semloc.pipeline.segment import PipelineConfig
    from semloc.report import scene_accuracy
    from semloc.sim.record import simulate

    name = os.path.splitext(os.path.basename(world.path or "world"))[0]
    path = os.path.join(work, f"{name}-{seed}.mcap")
    r = recognizer.for_world(world.objects, world.scenes)
    cidx = {c: i for i, c in enumerate(r.classes)}
    ev = Evaluation(r.classes, r.scenes)

    def on_frame(res, frame):
        truth = frame.truth or {}
        H, W = frame.depth.shape[:2]
        objs = [o for o in truth.get("objects") or [] if o.get("class") in cidx]
        gt, ignore = split_countable([(cidx[o["class"]], tuple(int(v) for v in o["bbox"])) for o in objs],
                                     [float(o.get("visible", 1.0)) for o in objs], W, H, 0.01, 0.5)
        ev.add([(cidx[d.cls], d.bbox) for d in res.detections if d.cls in cidx and d.bbox is not None], gt,
               ignore_boxes=ignore)

    try:
        simulate(world, path, duration=duration, seed=seed, fps=fps)
        t0 = time.perf_counter()
        res = replay_recording(path, world, recognizer=r, on_frame=on_frame, config=config or PipelineConfig())
        secs = time.perf_counter() - t0
    finally:
        if not keep and os.path.exists(path):
            os.unlink(path)
    f = res.figures
    sa = scene_accuracy(res.records) or {}
    return {"world": name, "seed": seed, "steps": f["steps"], "frames": res.frames, "replay_s": secs,
            "p0": sa.get("p0"), "post": sa.get("posterior"),
            "p0_frames": f["scene_accuracy_frames"]["p0"], "post_frames": f["scene_accuracy_frames"]["reclassified"],
            "node_pp": f["node_improvement_pp"], "room_pp": f["supernode_improvement_pp"],
            "acc_node": f["map_accuracy"]["node"], "acc_node_g": f["map_accuracy"]["node_g"],
            "acc_room": f["map_accuracy"]["supernode"], "acc_room_g": f["map_accuracy"]["supernode_g"],
            **{f"time_{k}": v for k, v in (f.get("time_accuracy") or {}).items()},
            "labels": dict(zip([str(s) for s in world.supernode_ids], res.labels)),
            "object_confusion": ev.obj_conf.tolist(), "classes": list(r.classes)}


def _stat(xs) -> dict:
    v = [x for x in xs if x is not None]
    if not v:
        return {"min": None, "mean": None, "max": None, "n": 0}
    return {"min": float(min(v)), "mean": float(np.mean(v)), "max": float(max(v)), "n": len(v)}


def _objects(rows: list) -> dict:
    """Precision and recall per class over the rows' summed object confusions."""
    per: dict = {}
    for r in rows:
        m = np.asarray(r["object_confusion"])
        C = len(r["classes"])
        for c, name in enumerate(r["classes"]):
            d = per.setdefault(name, {"tp": 0, "detections": 0, "truth": 0})
            d["tp"] += int(m[c, c])
            d["detections"] += int(m[:, c].sum())
            d["truth"] += int(m[c, :C + 1].sum())
    for d in per.values():
        d["precision"] = d["tp"] / d["detections"] if d["detections"] else None
        d["recall"] = d["tp"] / d["truth"] if d["truth"] else None
    return per


def summarize(rows: list) -> dict:
    out: dict = {"worlds": {}, "findings": []}
    for w in dict.fromkeys(r["world"] for r in rows):
        rs = [r for r in rows if r["world"] == w]
        keys = ("p0", "post", "node_pp", "room_pp", "acc_node", "acc_node_g", "acc_room", "acc_room_g",
                "time_node", "time_node_g", "time_supernode", "time_supernode_g")
        s = {k: _stat([r.get(k) for r in rs]) for k in keys}
        s["objects"] = _objects(rs)
        s["seeds"] = [r["seed"] for r in rs]
        out["worlds"][w] = s
        bad = [r["seed"] for r in rs if r["p0"] is None or r["p0"] < P0_TARGET]
        worse = [r["seed"] for r in rs if r["p0"] is not None and r["post"] is not None and r["post"] < r["p0"]]
        above = [r["seed"] for r in rs if r["p0"] is not None and r["post"] is not None and r["post"] > r["p0"]]
        hurt_n = [r["seed"] for r in rs if r["acc_node_g"] < r["acc_node"]]
        hurt_r = [r["seed"] for r in rs if r["acc_room_g"] < r["acc_room"]]
        f = out["findings"]
        f.append(f"{w}: step-level P0 {_pct(s['p0']['min'])} min, {_pct(s['p0']['mean'])} mean; P(ξ|O) "
                 f"{_pct(s['post']['min'])} min, {_pct(s['post']['mean'])} mean over seeds {s['seeds']}.")
        f.append(f"{w}: P0 below {100 * P0_TARGET:.0f} % on seed(s) {bad}." if bad else
                 f"{w}: P0 at least {100 * P0_TARGET:.0f} % on every seed.")
        flat = [r["seed"] for r in rs if r["p0"] is not None and r["post"] is not None and r["post"] == r["p0"] < 1.0]
        f.append(f"{w}: P(ξ|O) BELOW P0 on seed(s) {worse}." if worse else
                 f"{w}: P(ξ|O) at least P0 on every seed (above it on {len(above)} of {len(rs)}"
                 + (f"; equal but below 100 % on seed(s) {flat}, where reclassification did not help)." if flat else
                    "; equal only where both are right on every step)."))
        if hurt_n or hurt_r:
            f.append(f"{w}: semantics HURT MAP accuracy on seed(s) {sorted(set(hurt_n + hurt_r))} "
                     f"(node: {hurt_n}, room: {hurt_r}).")
        else:
            f.append(f"{w}: semantics at least as good as the HMM alone in MAP accuracy at both levels on every seed.")
    out["per_seed"] = [{k: v for k, v in r.items() if k not in ("object_confusion", "classes")} for r in rows]
    return out


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _pp(v) -> str:
    return "n/a" if v is None else f"{v:+.2f} pp"


def format_markdown(summary: dict, title: str = "semloc held-out evaluation") -> str:
    from semloc.util import source_line

    L = [f"# {title}", ""]
    src = (summary.get("settings") or {}).get("source")
    if src:
        L += [source_line(src), ""]
    for w, s in summary["worlds"].items():
        L += [f"## {w} (seeds {s['seeds'][0]}–{s['seeds'][-1]})", "",
              "| figure | min | mean | max |", "|---|---|---|---|"]
        for k, name, fmt in (("p0", "step-level P0 accuracy", _pct), ("post", "step-level P(ξ|O) accuracy", _pct),
                             ("node_pp", "node gain (P(true node))", _pp), ("room_pp", "room gain (P(true room))", _pp),
                             ("acc_node", "node MAP accuracy, HMM alone", _pct),
                             ("acc_node_g", "node MAP accuracy, semantic", _pct),
                             ("acc_room", "room MAP accuracy, HMM alone", _pct),
                             ("acc_room_g", "room MAP accuracy, semantic", _pct),
                             ("time_node", "node MAP over time, HMM alone", _pct),
                             ("time_node_g", "node MAP over time, semantic", _pct),
                             ("time_supernode", "room MAP over time, HMM alone", _pct),
                             ("time_supernode_g", "room MAP over time, semantic", _pct)):
            v = s.get(k)
            if v is None or (k.startswith("time_") and not v["n"]):  # rows made before the figures over time
                continue
            L.append(f"| {name} | {fmt(v['min'])} | {fmt(v['mean'])} | {fmt(v['max'])} |")
        L += ["", "| class | precision | recall | truth | detections |", "|---|---|---|---|---|"]
        for c, d in s["objects"].items():
            if d["truth"] or d["detections"]:
                L.append(f"| {c} | {_pct(d['precision'])} | {_pct(d['recall'])} | {d['truth']} | {d['detections']} |")
        L.append("")
    L += ["## Per seed", "", "| world | seed | steps | P0 | P(ξ|O) | node gain | room gain | node acc. HMM → sem. | "
          "room acc. HMM → sem. | node / room over time, sem. |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in summary["per_seed"]:
        L.append(f"| {r['world']} | {r['seed']} | {r['steps']} | {_pct(r['p0'])} | {_pct(r['post'])} | "
                 f"{_pp(r['node_pp'])} | {_pp(r['room_pp'])} | {_pct(r['acc_node'])} → {_pct(r['acc_node_g'])} | "
                 f"{_pct(r['acc_room'])} → {_pct(r['acc_room_g'])} | "
                 f"{_pct(r.get('time_node_g'))} / {_pct(r.get('time_supernode_g'))} |")
    L += ["", "## Findings", ""] + [f"- {x}" for x in summary["findings"]]
    return "\n".join(L) + "\n"


def _world(w: str, params: Optional[dict] = None):
    from semloc.core import load_map

    world = load_map(w if w.endswith(".yaml") else os.path.join(ROOT, "worlds", f"{w}.yaml"))
    if params:
        world.params = world.params.updated(params)
    return world


def _task(w, s, duration, fps, out_dir, models_dir, keep, rec=None, params=None, settings=None) -> dict:
    from semloc.perception import Recognizer
    from semloc.pipeline.segment import PipelineConfig

    return evaluate_seed(_world(w, params), s, duration, fps, out_dir, rec or Recognizer.load(models_dir), keep,
                         PipelineConfig().updated(settings or {}))


def _log_row(r: dict, log: Callable) -> None:
    log(f"{r['world']} seed {r['seed']}: {r['steps']} steps, P0 {_pct(r['p0'])}, P(ξ|O) {_pct(r['post'])}, "
        f"node {_pct(r['acc_node'])} → {_pct(r['acc_node_g'])}, room {_pct(r['acc_room'])} → "
        f"{_pct(r['acc_room_g'])} ({r['replay_s']:.0f} s replay)")


def evaluate(out_dir: str, worlds: Sequence[str] = WORLDS, seeds: Sequence[int] = SEEDS, duration: float = DURATION_S,
             fps: float = FPS, models_dir: Optional[str] = None, log: Callable = print, keep: bool = False, jobs: int = 1,
             params: Optional[dict] = None, settings: Optional[dict] = None) -> dict:
    """Every (world, seed): :func:`evaluate_seed`; then summary.json and summary.md in ``out_dir``.
    ``params`` overrides docs/model.md parameters of every world's map (as ``--param``), ``settings`` the
    pipeline settings of every replay (as ``--setting``, docs/pipeline.md)."""
    from semloc.perception import Recognizer
    from semloc.util import atomic_write, source_version

    os.makedirs(out_dir, exist_ok=True)
    source = source_version(ROOT)  # the code this run measures, as it starts
    rec = Recognizer.load(models_dir)
    tasks = [(w, s) for w in worlds for s in seeds]
    if jobs > 1:
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(jobs) as pool:
            futs = [pool.submit(_task, w, s, duration, fps, out_dir, models_dir, keep, None, params, settings) for w, s in tasks]
            rows = []
            for fu in futs:
                rows.append(fu.result())
                _log_row(rows[-1], log)
    else:
        rows = []
        for w, s in tasks:
            rows.append(_task(w, s, duration, fps, out_dir, models_dir, keep, rec, params, settings))
            _log_row(rows[-1], log)
    summary = summarize(rows)
    summary["settings"] = {"duration_s": duration, "fps": fps, "models": rec.path, "seeds": list(seeds),
                           "worlds": list(worlds), "params": dict(params or {}), "settings": dict(settings or {}),
                           "source": source}
    atomic_write(os.path.join(out_dir, "summary.json"), json.dumps(summary, indent=1, default=str))
    atomic_write(os.path.join(out_dir, "summary.md"), format_markdown(summary))
    return summary


def main(argv: Optional[Sequence[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m semloc.experiments.heldout", description=__doc__.split("\n")[0])
    p.add_argument("--out", default="out/evaluate", metavar="DIR",
                   help="where summary.md and summary.json are written (default out/evaluate)")
    p.add_argument("--worlds", nargs="+", default=list(WORLDS), choices=WORLDS,
                   help=f"bundled worlds (default: {' '.join(WORLDS)})")
    p.add_argument("--seeds", nargs="+", type=int, default=list(SEEDS),
                   help=f"simulation seeds (default the held-out {SEEDS[0]}-{SEEDS[-1]}; 100-299 are for "
                        "training and tuning)")
    p.add_argument("--duration", type=float, default=DURATION_S,
                   help=f"seconds simulated per seed (default {DURATION_S:g}, as make evaluate)")
    p.add_argument("--fps", type=float, default=FPS, help=f"frames per second simulated (default {FPS:g})")
    p.add_argument("--models", default=None, metavar="DIR",
                   help="trained recognizers' directory (default: the shipped models)")
    p.add_argument("--keep", action="store_true", help="keep the recordings")
    p.add_argument("--jobs", type=int, default=2, help="seeds evaluated in parallel (default 2)")
    p.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override a docs/model.md parameter of every map (repeatable), e.g. --param relabel=true")
    p.add_argument("--setting", action="append", default=[], metavar="NAME=VALUE",
                   help="a pipeline setting of every replay (repeatable, docs/pipeline.md), e.g. "
                        "--setting min_view_frames=5")
    a = p.parse_args(argv)
    from semloc.cli import CLIError
    from semloc.cli.common import parse_param_overrides
    from semloc.util import OutputError, check_output_dir

    try:
        params = parse_param_overrides(a.param)
        from semloc.pipeline.segment import PipelineConfig

        settings = parse_param_overrides(a.setting, PipelineConfig, "--setting")  # checked here, before simulating
    except CLIError as exc:
        p.error(str(exc))
    for name in ("duration", "fps"):
        v = getattr(a, name)
        if not (v > 0 and v < float("inf")):
            p.error(f"--{name} {v:g}: must be a positive number")
    if a.jobs < 1:
        p.error(f"--jobs {a.jobs}: must be at least 1")
    if a.models is not None:
        from semloc.perception import PerceptionError, Recognizer

        try:
            Recognizer.load(a.models)
        except PerceptionError as exc:
            p.error(f"--models {a.models}: {exc}")
    try:  # before minutes of simulation
        check_output_dir(a.out, "--out")
    except OutputError as exc:
        p.error(str(exc))
    s = evaluate(a.out, a.worlds, a.seeds, a.duration, a.fps, a.models, keep=a.keep, jobs=a.jobs, params=params,
                 settings=settings)
    print(format_markdown(s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
