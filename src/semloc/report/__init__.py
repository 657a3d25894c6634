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
from semloc.errors import SemlocError
from semloc.util import atomic_write_many, json_default

__all__ = ["ReportError", "load_records", "scene_accuracy", "poor_scene_warning", "POOR_SCENE_ACCURACY", "summarize", "findings", "format_summary", "write_report"]


class ReportError(SemlocError, ValueError):
    """Bad input to the report (the message names the file and line or the field)."""


#: Longest run record read (bytes): a replay record of a 10 000-node map is ~0.5 MB.
MAX_RECORD_BYTES = 64 << 20


def load_records(path: str) -> list[dict]:
    """Parse a run's JSON Lines (a file, a pipe, ``-`` = stdin); a bad line raises
    ReportError naming it and the field (docs/reliability.md)."""
    import sys

    from semloc.core.events import EventError, decode_json_line
    from semloc.util import bounded_lines

    if path != "-" and os.path.isdir(path):
        raise ReportError(f"{path}: is a directory, not a run's records")
    try:
        fh = sys.stdin.buffer if path == "-" else open(path, "rb")
    except OSError as exc:
        raise ReportError(f"{path}: {exc.strerror}") from None
    out = []
    with fh:
        for lineno, line in bounded_lines(fh, MAX_RECORD_BYTES):
            if not line.strip():
                continue
            try:
                obj = decode_json_line(line, "record", limit=MAX_RECORD_BYTES)
            except EventError as exc:
                raise ReportError(f"{path}:{lineno}: {str(exc).split(': ', 1)[-1]}") from None
            if not isinstance(obj, dict):
                raise ReportError(f"{path}:{lineno}: a run record is a JSON object")
            out.append(obj)
            if len(out) == 1:
                _check_header(obj, f"{path}:{lineno}")
            _check_record(out[0], obj, f"{path}:{lineno}")
    if not out:
        raise ReportError(f"{path}: no records (an empty run)")
    return out


def check_records(records: Sequence[dict], where: str = "<records>") -> None:
    """The fields every figure needs, with their types and lengths; raises ReportError naming what is wrong."""
    if not records:
        raise ReportError(f"{where}: no records")
    _check_header(records[0], f"{where}: record 1")
    for k, r in enumerate(records):
        _check_record(records[0], r, f"{where}: record {k + 1}")


def _ok_id(v) -> bool:
    return isinstance(v, str) or (isinstance(v, int) and not isinstance(v, bool) and abs(v) < 2 ** 63)


def _ok_number(v) -> bool:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    return abs(v) < 2 ** 63 if isinstance(v, int) else bool(np.isfinite(v))


def _check_header(h: dict, where: str) -> None:
    from semloc.util import short_repr

    if not isinstance(h, dict):
        raise ReportError(f"{where}: a run record is a JSON object")
    for key in ("node_ids", "supernode_ids", "scenes"):
        if key not in h:
            raise ReportError(f"{where}: the first record lacks '{key}' (not the output of semloc localize or replay)")
        v = h[key]
        if not isinstance(v, list) or not v or not all((isinstance(x, str) if key == "scenes" else _ok_id(x))
                                                       for x in v):
            raise ReportError(f"{where}: '{key}' must be a non-empty list of "
                              f"{'names' if key == 'scenes' else 'ids'}, got {short_repr(v)}")


_BOOLS = ("kidnap", "lost", "tie_node", "tie_node_g", "tie_supernode", "tie_supernode_g")


def _check_record(h: dict, r: dict, where: str) -> None:
    """One record against the first one's vocabularies: every field the report reads has its type."""
    from semloc.util import short_repr

    def bad(key, what):
        raise ReportError(f"{where}: field '{key}' must be {what}, got {short_repr(r.get(key))}")

    def vector(key, n, required=False):
        v = r.get(key)
        if v is None:
            if required:
                raise ReportError(f"{where}: the record lacks '{key}'")
            return
        if not isinstance(v, list) or len(v) != n or not all(_ok_number(x) for x in v):
            bad(key, f"a list of {n} finite numbers")

    if not isinstance(r, dict):
        raise ReportError(f"{where}: a run record is a JSON object")
    vector("supernode", len(h["supernode_ids"]), True)
    vector("supernode_g", len(h["supernode_ids"]), True)
    vector("node", len(h["node_ids"]))
    vector("node_g", len(h["node_ids"]))
    for key in ("p0",):
        vector(key, len(h["scenes"]))
    sc = r.get("scene")
    if sc is not None and not (isinstance(sc, dict) and all(isinstance(k, str) and _ok_number(x) for k, x in sc.items())):
        vector("scene", len(h["scenes"]))
    if r.get("t") is not None and not _ok_number(r["t"]):
        bad("t", "a finite number of seconds")
    for key in _BOOLS:
        if r.get(key) is not None and not isinstance(r[key], bool):
            bad(key, "true or false")
    labels = r.get("labels")
    if labels is not None and not (isinstance(labels, list) and all(x is None or isinstance(x, str) for x in labels)):
        bad("labels", "a list of scene names or nulls")
    truth = r.get("truth")
    if truth is not None:
        if not isinstance(truth, dict):
            bad("truth", "an object {node, supernode, scene}")
        for key in ("node", "supernode"):
            if truth.get(key) is not None and not _ok_id(truth[key]):
                raise ReportError(f"{where}: field 'truth.{key}' must be an id, got {short_repr(truth[key])}")
        if truth.get("scene") is not None and not isinstance(truth["scene"], str):
            raise ReportError(f"{where}: field 'truth.scene' must be a scene name, got {short_repr(truth['scene'])}")
    st = r.get("scene_true")
    if st is not None and not isinstance(st, str):
        vector("scene_true", len(h["scenes"]))
    ev = r.get("eval")
    if ev is not None:
        if not isinstance(ev, dict) or not all(isinstance(x, bool) or _ok_number(x) or x is None for x in ev.values()):
            bad("eval", "an object of numbers and booleans")
        for a, b in (("p_node", "p_node_g"), ("p_supernode", "p_supernode_g")):
            if (a in ev) != (b in ev) or any(isinstance(ev.get(k), bool) or (k in ev and not _ok_number(ev[k]))
                                             for k in (a, b)):
                bad("eval", f"an object with both numbers {a} and {b} or neither")
    for key in ("assigned", "levels", "detections", "fusion", "frames"):
        if key in r and not isinstance(r[key], (dict, list, type(None), bool, int, float, str)):
            bad(key, "JSON")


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


#: Below this step-level (or frame-level) P0 accuracy a run's scene recognition is called poor: the
#: semantic terms of §6 then rest on a wrong P(ξ | O) and may lower MAP accuracy (issue #13).
POOR_SCENE_ACCURACY = 0.7


def poor_scene_warning(p0: Optional[float], unit: str = "steps") -> Optional[str]:
    """The plain-words warning for a run whose scene recognition was poor (P0 right on fewer than
    :data:`POOR_SCENE_ACCURACY` of its steps), else None (also when P0 was not measured)."""
    if p0 is None or p0 >= POOR_SCENE_ACCURACY:
        return None
    return (f"scene recognition was poor on this run (P0 {100 * p0:.1f} % of {unit} right): semantics may hurt "
            "(is the scene model trained on rooms that look like these? see semloc train --scenes-only)")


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
        warn = poor_scene_warning(scene_acc.get("p0"))
        if warn:
            out.append(warn[0].upper() + warn[1:] + ".")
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
        warn = poor_scene_warning(sa.get("p0"))
        if warn:
            lines.append("WARNING: " + warn)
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
    from semloc.util import OutputError, check_output_dir

    try:
        check_output_dir(out_dir, "--out")
    except OutputError as exc:
        raise ReportError(str(exc)) from None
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

    files: dict = {}
    for e in exps:
        png = e.get("png")
        if png:
            fname = f"exp_{e['name']}.png"
            files[os.path.join(out_dir, fname)] = png
            e["png_file"] = fname
    for _, fname, png, _ in images:
        files[os.path.join(out_dir, fname)] = png
    summary["files"] = ["report.html", "summary.json"] + [f for _, f, _, _ in images] + \
        [e["png_file"] for e in exps if e.get("png_file")]
    html = render_html(summary, images, exps)
    files[os.path.join(out_dir, "report.html")] = html.encode("utf-8")
    files[os.path.join(out_dir, "summary.json")] = \
        (json.dumps(summary, indent=2, allow_nan=False, default=json_default) + "\n").encode("utf-8")
    # every file on disk before any replaces its old version: a fault half way leaves the old report whole
    atomic_write_many(files)
    return summary


