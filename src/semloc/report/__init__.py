"""The run report: the paper's Figs. 6-8, camera frames, experiments, summary.json and report.html.

    from semloc.report import load_records, write_report, format_summary
    records = load_records("run.jsonl")            # semloc localize / replay output
    summary = write_report(records, "demo-report", frames=[(rgb, detections, "caption")],
                           experiments=[result, ...], title="uc3m demo")
    print(format_summary(summary))

``write_report`` writes into ``out_dir``: ``report.html`` (self-contained:
the PNGs are embedded as base64, so it opens from disk), ``fig6.png``,
``fig7.png``, ``fig8.png``, ``fig_truth.png``, ``frames_NN.png`` (one per
frame given), ``exp_<name>.png`` (one per experiment) and ``summary.json``
(docs/model.md §10 figures of the run, scene accuracies where the records carry
them, each experiment's figures). It returns the summary dict.
"""
from __future__ import annotations

import json
import os
from typing import Any, Iterable, Optional, Sequence

import numpy as np

from semloc.core.metrics import PAPER, format_figures, run_figures
from semloc.util import atomic_write, json_default

__all__ = ["ReportError", "load_records", "scene_accuracy", "summarize", "findings", "format_summary", "write_report"]


class ReportError(ValueError):
    """Bad input to the report (the message names the file and line or the field)."""


def load_records(path: str) -> list[dict]:
    """Parse a run's JSON Lines; a bad line raises ReportError naming it."""
    try:
        fh = open(path, "r", encoding="utf-8")
    except OSError as exc:
        raise ReportError(f"{path}: {exc.strerror}") from None
    out = []
    with fh:
        for lineno, line in enumerate(fh, start=1):
            if not line.strip():
                continue
            try:
                obj = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ReportError(f"{path}:{lineno}: invalid JSON: {exc.msg} at column {exc.colno}") from None
            if not isinstance(obj, dict):
                raise ReportError(f"{path}:{lineno}: a run record is a JSON object")
            out.append(obj)
    if not out:
        raise ReportError(f"{path}: no records (an empty run)")
    check_records(out, path)
    return out


def check_records(records: Sequence[dict], where: str = "<records>") -> None:
    """The fields every figure needs; raises ReportError naming what is missing."""
    if not records:
        raise ReportError(f"{where}: no records")
    for key in ("node_ids", "supernode_ids", "scenes"):
        if key not in records[0]:
            raise ReportError(f"{where}: the first record lacks '{key}' (not the output of semloc localize or replay)")
    for k, r in enumerate(records):
        for key in ("supernode", "supernode_g"):
            if key not in r:
                raise ReportError(f"{where}: record {k + 1} lacks '{key}'")


def _argmax_name(v, scenes: Sequence[str]) -> Optional[str]:
    if v is None:
        return None
    if isinstance(v, dict):
        return max(v, key=v.get) if v else None
    v = list(v)
    return scenes[int(np.argmax(v))] if len(v) == len(scenes) else None


def scene_accuracy(records: Sequence[dict]) -> Optional[dict]:
    """Top-1 accuracy of P0 (``p0``) and of P(ξ | O) (``scene``) against the
    true scene (``scene_true`` or ``truth.scene``), over the steps that have
    both; None when no step has a true scene."""
    scenes = records[0]["scenes"]
    res: dict[str, Any] = {}
    for key, name in (("p0", "p0"), ("scene", "posterior")):
        ok = []
        for r in records:
            truth = r.get("scene_true", (r.get("truth") or {}).get("scene"))
            if isinstance(truth, (list, tuple)):
                truth = _argmax_name(truth, scenes)
            guess = _argmax_name(r.get(key), scenes)
            if truth is None or guess is None:
                continue
            ok.append(guess == truth)
        res[name] = float(np.mean(ok)) if ok else None
        res[f"{name}_steps"] = len(ok)
    if res["p0_steps"] == 0 and res["posterior_steps"] == 0:
        return None
    return res


def _as_dict(e) -> dict:
    return e.as_dict() if hasattr(e, "as_dict") else dict(e)


def findings(fig: dict, scene_acc: Optional[dict] = None) -> list[str]:
    """Plain statements about the run, saying so when semantics hurts."""
    out = []
    a = fig["map_accuracy"]
    for lvl, key in (("node", "node_improvement_pp"), ("supernode", "supernode_improvement_pp")):
        v = fig.get(key)
        if v is None:
            continue
        paper = PAPER[key]
        if v > 0:
            out.append(f"Semantics raised the probability of the true {lvl} by {v:+.2f} pp on average "
                       f"(paper: {paper:+.2f} pp).")
        elif v < 0:
            out.append(f"Semantics HURT at the {lvl} level: the true {lvl}'s probability fell by {-v:.2f} pp on "
                       f"average (paper: {paper:+.2f} pp).")
        else:
            out.append(f"Semantics had no effect at the {lvl} level.")
        acc0, acc1 = a.get(lvl), a.get(f"{lvl}_g")
        if acc0 is not None and acc1 is not None:
            if acc1 < acc0:
                out.append(f"Semantics HURT {lvl} MAP accuracy: {100 * acc0:.1f} % without, {100 * acc1:.1f} % with.")
            elif acc1 > acc0:
                out.append(f"{lvl.capitalize()} MAP accuracy rose from {100 * acc0:.1f} % to {100 * acc1:.1f} % with semantics.")
            else:
                out.append(f"{lvl.capitalize()} MAP accuracy is the same with and without semantics ({100 * acc0:.1f} %).")
    tb = fig.get("ties_broken") or {}
    if tb:
        out.append(f"Ties broken by semantics: {tb.get('node', 0)} at the node level, {tb.get('supernode', 0)} "
                   "at the supernode level.")
    if scene_acc:
        parts = []
        if scene_acc.get("p0") is not None:
            parts.append(f"P0 {100 * scene_acc['p0']:.1f} %")
        if scene_acc.get("posterior") is not None:
            parts.append(f"P(ξ | O) {100 * scene_acc['posterior']:.1f} %")
        if parts:
            out.append("Scene accuracy: " + ", ".join(parts) + ".")
        if scene_acc.get("p0") is not None and scene_acc.get("posterior") is not None \
                and scene_acc["posterior"] < scene_acc["p0"]:
            out.append("Object reclassification HURT scene accuracy (P(ξ | O) below P0).")
    return out


def summarize(records: Sequence[dict], experiments: Iterable = (), title: Optional[str] = None) -> dict:
    """summary.json's content: run_figures + scene accuracy + labels + experiments."""
    check_records(records)
    fig = run_figures(records)
    sa = scene_accuracy(records)
    last = records[-1]
    summary = {"title": title or "semloc run report", **fig, "scene_accuracy": sa}
    labels = last.get("labels")
    if labels is not None:
        summary["labels"] = {str(s): lab for s, lab in zip(records[0]["supernode_ids"], labels)}
    summary["findings"] = findings(fig, sa)
    exps = [_as_dict(e) for e in experiments]
    summary["experiments"] = {e["name"]: {"title": e.get("title"), "figures": e.get("figures"),
                                          "findings": e.get("findings", [])} for e in exps}
    return summary


def format_summary(summary: dict) -> str:
    """The summary as the terminal table (docs/model.md §10, scene accuracy, experiments)."""
    lines = [format_figures(summary)]
    sa = summary.get("scene_accuracy")
    if sa:
        f = lambda v: "n/a" if v is None else f"{100 * v:.1f} %"  # noqa: E731
        lines.append(f"scene accuracy: P0 {f(sa.get('p0'))} ({sa.get('p0_steps', 0)} steps), "
                     f"P(xi|O) {f(sa.get('posterior'))} ({sa.get('posterior_steps', 0)} steps)")
    for name, e in (summary.get("experiments") or {}).items():
        fl = e.get("findings") or []
        lines.append(f"experiment {name}: " + (fl[0] if fl else "(no findings)"))
    return "\n".join(lines)




def write_report(records: Sequence[dict], out_dir: str, frames: Optional[Sequence] = None,
                 experiments: Iterable = (), title: Optional[str] = None, max_instants: int = 40) -> dict:
    """Write report.html, the PNGs and summary.json into ``out_dir``; return the summary.

    records: the run's records (see :func:`load_records`); frames: camera
    frames as ``(rgb uint8 HxWx3, detections [{class, p, bbox (x, y, w, h)}],
    caption)``; experiments: results of :mod:`semloc.experiments` (objects
    with ``as_dict()`` or dicts with name, title, description, figures,
    table {columns, rows}, findings, png bytes).
    """
    from semloc.report import figures as F
    from semloc.report.html import render_html

    records = list(records)
    check_records(records)
    exps = [_as_dict(e) for e in experiments]
    try:
        os.makedirs(out_dir, exist_ok=True)
    except OSError as exc:
        raise ReportError(f"--out {out_dir}: {exc.strerror}") from None
    summary = summarize(records, exps, title)

    images: list[tuple[str, str, bytes, str]] = []  # (section, file, png, caption)
    has_nodes = "node" in records[0] and "node_g" in records[0]
    fig = F.fig6(records, max_instants=max_instants)
    images.append(("fig6", "fig6.png", F.png_bytes(fig),
                   "Fig. 6: at each instant three columns — P(S) (HMM alone), P(ξ | O ∈ S) (scene recognition), "
                   "P(S^G) (with semantics) — coloured by scene; the strip underneath is the true room."))
    if has_nodes:
        steps7 = F.fig7_steps(records)
        fig = F.fig7(records)
        if fig is not None:
            images.append(("fig7", "fig7.png", F.png_bytes(fig),
                           f"Fig. 7: node distributions at steps {steps7[0]} and {steps7[1]} "
                           f"(light: HMM alone, dark: with semantics); the second: {steps7[2]}."))
            summary["fig7_steps"] = {"clear": steps7[0], "tie": steps7[1], "tie_how": steps7[2]}
        fig = F.fig8(records)
        if fig is not None:
            images.append(("fig8", "fig8.png", F.png_bytes(fig),
                           "Fig. 8: probability of the most probable node over time, without (light) and with "
                           "(dark) semantics; ticks below: steps whose MAP node is wrong."))
    fig = F.fig_truth(records)
    if fig is not None:
        images.append(("truth", "fig_truth.png", F.png_bytes(fig),
                       "Probability of the true node and true room over time, with and without semantics."))
    for n, fr in enumerate(frames or []):
        rgb, dets = fr[0], fr[1]
        cap = fr[2] if len(fr) > 2 else f"frame {n}"
        images.append(("frames", f"frames_{n:02d}.png", F.png_bytes(F.frame_figure(rgb, dets, cap), dpi=90), cap))
    if not has_nodes:
        summary["findings"].append("The records carry no node distributions: Figs. 7 and 8 are left out.")

    for e in exps:
        png = e.get("png")
        if png:
            fname = f"exp_{e['name']}.png"
            atomic_write(os.path.join(out_dir, fname), png)
            e["png_file"] = fname
    for _, fname, png, _ in images:
        atomic_write(os.path.join(out_dir, fname), png)
    summary["files"] = ["report.html", "summary.json"] + [f for _, f, _, _ in images] + \
        [e["png_file"] for e in exps if e.get("png_file")]
    html = render_html(summary, images, exps)
    atomic_write(os.path.join(out_dir, "report.html"), html.encode("utf-8"))
    atomic_write(os.path.join(out_dir, "summary.json"),
                 (json.dumps(summary, indent=2, allow_nan=False, default=json_default) + "\n").encode("utf-8"))
    return summary


