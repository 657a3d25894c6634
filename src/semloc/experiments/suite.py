"""The experiments beyond the paper (and the multi-seed baseline), one function each.

Each ``exp_<name>(seeds, quick, bar)`` returns an :class:`ExperimentResult`
whose figures are averaged over ``seeds`` (mean ± std). ``bar(iterable,
desc)`` wraps loops with a progress bar. Runs are event-level synthetic runs
(:mod:`semloc.sim.events`) through :class:`semloc.core.SemanticLocalizer`.
"""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np
from matplotlib.figure import Figure

from semloc.core.metrics import PAPER
from semloc.experiments.base import (ExperimentResult, Trace, get_world, make_events, parse_all, pct, ppf,
                                     run_trace, stat)
from semloc.report.figures import DARK_GREEN, LIGHT_GREEN, draw_bars, png_bytes, scene_colours
from semloc.sim.events import SynthConfig, measured_accuracy, synth_events, true_scenes

SEC_PER_STEP = 2.7  # mean view + transit of teleop_walk (seconds), to place a kidnap mid-run
C_ALPHA = ["#1f6b2a", "#2f6fd0", "#b03a8c"]


def _bars(ax, groups, series, ylabel, title, hline=None, annotate=False):
    draw_bars(ax, groups, series, ylabel, title, hline=hline, annotate=annotate, fontsize=7)


def _m(s):
    return s["mean"]


def _s(s):
    return s["std"]


def _basic(tr: Trace) -> dict:
    return {"node_pp": tr.improvement_pp(0), "supernode_pp": tr.improvement_pp(1),
            "acc_node": tr.accuracy(0, False), "acc_node_g": tr.accuracy(0, True),
            "acc_supernode": tr.accuracy(1, False), "acc_supernode_g": tr.accuracy(1, True),
            "ties_broken": int(np.sum(tr.tie_node & ~tr.tie_node_g))}


def _agg(per: list[dict]) -> dict:
    return {k: stat([p[k] for p in per]) for k in per[0]}


def _hurt_lines(what: str, a0: dict, a1: dict, level: str, big: float = 0.01) -> list[str]:
    """Plain words when semantics lowers an accuracy: HURTS beyond ``big``
    (1 point), 'slightly lower' below it."""
    if a0["mean"] is None or a1["mean"] is None:
        return []
    d = a1["mean"] - a0["mean"]
    if d <= -big:
        return [f"{what}: semantics HURTS {level} MAP accuracy ({100 * a0['mean']:.1f} % → {100 * a1['mean']:.1f} %)."]
    if d < -1e-12:
        return [f"{what}: semantics lowers {level} MAP accuracy slightly ({100 * a0['mean']:.1f} % → "
                f"{100 * a1['mean']:.1f} %, {100 * d:+.1f} points)."]
    return []


# ----------------------------------------------------------------- baseline
def exp_baseline(seeds, quick, bar) -> ExperimentResult:
    w = get_world("uc3m")
    steps = 60 if quick else 150
    per = []
    for s in bar(seeds, "baseline"):
        per.append(_basic(run_trace(w, make_events(w, s, steps))))
    f = _agg(per)
    f["per_seed"] = per
    f["seeds_helped"] = {"node": sum(p["node_pp"] > 0 for p in per), "supernode": sum(p["supernode_pp"] > 0 for p in per),
                         "of": len(per)}
    rows = [["P(true node) improvement", "", "", ppf(f["node_pp"]), f"{PAPER['node_improvement_pp']:+.2f} pp"],
            ["P(true room) improvement", "", "", ppf(f["supernode_pp"]), f"{PAPER['supernode_improvement_pp']:+.2f} pp"],
            ["node MAP accuracy", pct(f["acc_node"]), pct(f["acc_node_g"]), "", ""],
            ["room MAP accuracy", pct(f["acc_supernode"]), pct(f["acc_supernode_g"]), "", ""]]
    find = [f"Over {len(seeds)} seeds on uc3m ({steps} steps each), semantics raised P(true node) by "
            f"{ppf(f['node_pp'])} and P(true room) by {ppf(f['supernode_pp'])} (mean ± std; the paper: "
            f"{PAPER['node_improvement_pp']} and {PAPER['supernode_improvement_pp']} on its own recording).",
            f"Semantics helped in {f['seeds_helped']['node']}/{len(per)} seeds at the node level and "
            f"{f['seeds_helped']['supernode']}/{len(per)} at the room level."]
    find += _hurt_lines("uc3m", f["acc_node"], f["acc_node_g"], "node")
    find += _hurt_lines("uc3m", f["acc_supernode"], f["acc_supernode_g"], "room")
    if f["node_pp"]["mean"] is not None and f["node_pp"]["mean"] < PAPER["node_improvement_pp"]:
        find.append("The improvement is smaller than the paper's: the synthetic HMM alone is already right most of "
                    "the time (odometry headings make the path nearly unique), so there is less to improve.")
    fig = Figure(figsize=(10, 4))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    _bars(ax1, ["node", "room"], {"semantic − HMM (this work)": ([_m(f["node_pp"]), _m(f["supernode_pp"])],
                                                                 [_s(f["node_pp"]), _s(f["supernode_pp"])], DARK_GREEN),
                                  "paper": ([PAPER["node_improvement_pp"], PAPER["supernode_improvement_pp"]], [0, 0], "#bbbbbb")},
          "improvement of P(true state), pp", "mean improvement (± std over seeds)", hline=0, annotate=True)
    _bars(ax2, ["node", "room"], {"HMM alone": ([_m(f["acc_node"]), _m(f["acc_supernode"])],
                                                [_s(f["acc_node"]), _s(f["acc_supernode"])], LIGHT_GREEN),
                                  "semantic": ([_m(f["acc_node_g"]), _m(f["acc_supernode_g"])],
                                               [_s(f["acc_node_g"]), _s(f["acc_supernode_g"])], DARK_GREEN)},
          "MAP accuracy", "MAP accuracy (± std over seeds)", annotate=True)
    ax2.set_ylim(0, 1.08)
    fig.tight_layout()
    return ExperimentResult(
        "baseline", "Baseline: semantic localization vs the HMM alone on uc3m",
        "The paper's experiment on synthetic runs of the uc3m world (labels learned online, feedback off): the mean "
        "gain of P(true node) and P(true room) from semantics and the MAP accuracy at both levels.",
        f, {"columns": ["figure", "HMM alone", "semantic", "semantic − HMM", "paper"], "rows": rows}, find,
        png_bytes(fig), list(seeds), {"world": "uc3m", "steps": steps, "synth": SynthConfig().__dict__})


# ------------------------------------------------------------------- kidnap
def exp_kidnap(seeds, quick, bar) -> ExperimentResult:
    w = get_world("uc3m")
    steps = 80 if quick else 200
    alphas = [0.0, 0.02, 0.05]
    per: dict = {a: [] for a in alphas}
    for s in bar(seeds, "kidnap"):
        evs = make_events(w, s, steps, kidnap_at=SEC_PER_STEP * steps / 2)
        for a in alphas:
            tr = run_trace(w, evs, w.params.updated({"alpha": a}))
            if len(tr.starts) < 2:
                continue
            k = tr.starts[1]
            c, cg = tr.recovery(False)[1], tr.recovery(True)[1]
            per[a].append({"recovered": c is not None, "recovered_g": cg is not None, "steps": c, "steps_g": cg,
                           "converge": tr.convergence(False)[1], "converge_g": tr.convergence(True)[1],
                           "acc_after": float(np.mean(tr.ok[1][k:])), "acc_after_g": float(np.mean(tr.ok_g[1][k:])),
                           "acc_before": float(np.mean(tr.ok[1][:k])), "acc_before_g": float(np.mean(tr.ok_g[1][:k]))})
    f: dict = {}
    rows = []
    for a in alphas:
        p = per[a]
        d = {key: stat([x[key] for x in p]) for key in ("steps", "steps_g", "converge", "converge_g", "acc_after", "acc_after_g",
                                                       "acc_before", "acc_before_g")}
        d["recovery_rate"] = float(np.mean([x["recovered"] for x in p])) if p else None
        d["recovery_rate_g"] = float(np.mean([x["recovered_g"] for x in p])) if p else None
        d["runs"] = len(p)
        f[f"alpha={a}"] = d
        for sem in (False, True):
            g = "_g" if sem else ""
            rr = d[f"recovery_rate{g}"]
            st = d[f"steps{g}"]
            rows.append([f"α = {a}", "semantic" if sem else "HMM alone",
                         "n/a" if rr is None else f"{100 * rr:.0f} %",
                         "n/a" if st["mean"] is None else f"{st['mean']:.1f} ± {st['std']:.1f}",
                         "n/a" if d[f"converge{g}"]["mean"] is None else f"{d[f'converge{g}']['mean']:.1f} ± {d[f'converge{g}']['std']:.1f}",
                         pct(d[f"acc_after{g}"]), pct(d[f"acc_before{g}"])])
    find = []
    for a in alphas:
        d = f[f"alpha={a}"]
        s0, s1 = d["steps"]["mean"], d["steps_g"]["mean"]
        if s0 is not None and s1 is not None:
            verb = "faster" if s1 < s0 else ("SLOWER — semantics HURT recovery" if s1 > s0 else "as fast")
            find.append(f"α = {a}: the room estimate recovers in {s0:.1f} steps without semantics and {s1:.1f} with "
                        f"({verb}); recovered in {100 * d['recovery_rate']:.0f} % / {100 * d['recovery_rate_g']:.0f} % of runs.")
    a0, a1 = f["alpha=0.0"], f[f"alpha={alphas[-1]}"]
    if a0["steps"]["mean"] is not None and a1["steps"]["mean"] is not None:
        find.append(f"α > 0 {'shortens' if a1['steps']['mean'] < a0['steps']['mean'] else 'does not shorten'} recovery "
                    f"(HMM alone: {a0['steps']['mean']:.1f} → {a1['steps']['mean']:.1f} steps at α = {alphas[-1]}); "
                    f"room accuracy before the kidnap: {pct(a0['acc_before'])} at α = 0, {pct(a1['acc_before'])} at α = {alphas[-1]}.")
    for a in alphas:
        d = f[f"alpha={a}"]
        find += _hurt_lines(f"α = {a}, after the kidnap", d["acc_after"], d["acc_after_g"], "room")
    fig = Figure(figsize=(10, 4))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    groups = [f"α = {a}" for a in alphas]
    _bars(ax1, groups, {"HMM alone": ([_m(f[f"alpha={a}"]["steps"]) for a in alphas], [_s(f[f"alpha={a}"]["steps"]) for a in alphas], LIGHT_GREEN),
                        "semantic": ([_m(f[f"alpha={a}"]["steps_g"]) for a in alphas], [_s(f[f"alpha={a}"]["steps_g"]) for a in alphas], DARK_GREEN)},
          "steps", "steps to recover the room after the kidnap", annotate=True)
    _bars(ax2, groups, {"HMM alone": ([_m(f[f"alpha={a}"]["acc_after"]) for a in alphas], [_s(f[f"alpha={a}"]["acc_after"]) for a in alphas], LIGHT_GREEN),
                        "semantic": ([_m(f[f"alpha={a}"]["acc_after_g"]) for a in alphas], [_s(f[f"alpha={a}"]["acc_after_g"]) for a in alphas], DARK_GREEN)},
          "room MAP accuracy", "room accuracy after the kidnap", annotate=True)
    ax2.set_ylim(0, 1.08)
    fig.tight_layout()
    return ExperimentResult(
        "kidnap", "Kidnapped robot: recovery with and without semantics, α = 0 and α > 0",
        f"uc3m, {steps} steps; mid-run the robot is carried to a random node of another room (teleop_walk kidnap_at). "
        "Steps to recover = steps from the kidnap until the MAP room is right for 5 steps in a row, averaged over "
        "the runs that recover; '§10 convergence' = docs/model.md's steps to the first step from which the MAP room stays "
        "right until the end (one late error at a door resets it, so it is much noisier).",
        f, {"columns": ["α", "model", "recovered", "steps to recover", "§10 convergence", "room acc. after", "room acc. before"], "rows": rows},
        find, png_bytes(fig), list(seeds), {"world": "uc3m", "steps": steps, "alphas": alphas})


# --------------------------------------------------------- repeated scenes
def _confusion(tr: Trace, scene_of: list) -> dict:
    same_mask = np.array([[scene_of[m] == scene_of[t] and m != t for m in range(len(scene_of))] for t in range(len(scene_of))])
    other_mask = np.array([[scene_of[m] != scene_of[t] for m in range(len(scene_of))] for t in range(len(scene_of))])
    sm, om = same_mask[tr.true_sup], other_mask[tr.true_sup]
    return {"same": float(np.mean((tr.sup * sm).sum(1))), "same_g": float(np.mean((tr.sup_g * sm).sum(1))),
            "other": float(np.mean((tr.sup * om).sum(1))), "other_g": float(np.mean((tr.sup_g * om).sum(1)))}


def exp_repeated_scenes(seeds, quick, bar) -> ExperimentResult:
    w0 = get_world("building")
    scene_of = true_scenes(w0)
    w_lab = w0.with_labels(scene_of)
    steps = 100 if quick else 300
    kinds = sorted({s for s in scene_of if s})
    count = {k: scene_of.count(k) for k in kinds}
    per = {"online": [], "labelled": []}
    per_scene: dict = {"online": {k: [] for k in kinds}, "labelled": {k: [] for k in kinds}}
    for s in bar(seeds, "repeated-scenes"):
        raw = synth_events(w0, s, steps=steps)
        for mode, w in (("online", w0), ("labelled", w_lab)):
            tr = run_trace(w, parse_all(w, raw))
            d = _basic(tr)
            d.update(_confusion(tr, scene_of))
            fr, lr = tr.confidently_wrong(False)
            frg, lrg = tr.confidently_wrong(True)
            d.update(conf_wrong=fr, conf_wrong_g=frg, longest_wrong=lr, longest_wrong_g=lrg,
                     labelled=sum(1 for x in tr.labels if x is not None))
            per[mode].append(d)
            gain = tr.p_true_g[1] - tr.p_true[1]
            ts = np.array([scene_of[m] for m in tr.true_sup])
            for k in kinds:
                sel = ts == k
                if sel.any():
                    per_scene[mode][k].append(100.0 * float(np.mean(gain[sel])))
    f = {mode: _agg(per[mode]) for mode in per}
    for mode in per:
        f[mode]["by_scene_pp"] = {k: stat(per_scene[mode][k]) for k in kinds}
    f["rooms_per_scene"] = count
    rows = []
    for mode, name in (("online", "labels learned online"), ("labelled", "labels known (saved map)")):
        d = f[mode]
        rows.append([name, pct(d["acc_supernode"]), pct(d["acc_supernode_g"]), ppf(d["supernode_pp"]),
                     f"{_m(d['other']):.3f} → {_m(d['other_g']):.3f}", f"{_m(d['same']):.3f} → {_m(d['same_g']):.3f}",
                     f"{_m(d['longest_wrong']):.1f} / {_m(d['longest_wrong_g']):.1f}",
                     f"{_m(d['labelled']):.1f} of {w0.M}"])
    find = []
    for mode, name in (("online", "With labels learned online"), ("labelled", "With known labels")):
        d = f[mode]
        find.append(f"{name}: semantics moves probability off rooms of another scene type "
                    f"({_m(d['other']):.3f} → {_m(d['other_g']):.3f}) but cannot separate rooms of the same type "
                    f"({_m(d['same']):.3f} → {_m(d['same_g']):.3f}); room gain {ppf(d['supernode_pp'])}.")
        lw, lwg = _m(d["longest_wrong"]), _m(d["longest_wrong_g"])
        if lwg > lw:
            find.append(f"{name}: semantics HURT here — the longest run of confidently wrong room estimates "
                        f"(P ≥ 0.8) grows from {lw:.1f} to {lwg:.1f} steps on average "
                        f"({100 * _m(d['conf_wrong']):.1f} % → {100 * _m(d['conf_wrong_g']):.1f} % of steps).")
        else:
            find.append(f"{name}: semantics never makes the filter confidently wrong for long: the longest run of "
                        f"confidently wrong room estimates (P ≥ 0.8) is {lwg:.1f} steps with semantics vs {lw:.1f} without.")
        find += _hurt_lines(name, d["acc_supernode"], d["acc_supernode_g"], "room")
    bs = f["labelled"]["by_scene_pp"]
    worst = min(kinds, key=lambda k: bs[k]["mean"] if bs[k]["mean"] is not None else 1e9)
    best = max(kinds, key=lambda k: bs[k]["mean"] if bs[k]["mean"] is not None else -1e9)
    find.append(f"By scene type (known labels): the largest gain is in {best} rooms ({ppf(bs[best])}), the smallest in "
                f"{worst} rooms ({ppf(bs[worst])}; {count[worst]} rooms of that type).")
    fig = Figure(figsize=(11, 4.2))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    d = f["labelled"]
    _bars(ax1, ["other scene type", "same scene type"],
          {"HMM alone": ([_m(d["other"]), _m(d["same"])], [_s(d["other"]), _s(d["same"])], LIGHT_GREEN),
           "semantic": ([_m(d["other_g"]), _m(d["same_g"])], [_s(d["other_g"]), _s(d["same_g"])], DARK_GREEN)},
          "mean probability on wrong rooms", "where the wrong-room probability sits (known labels)", annotate=True)
    col = scene_colours(w0.scenes)
    x = np.arange(len(kinds))
    for mode, off, alpha in (("online", -0.2, 0.45), ("labelled", 0.2, 1.0)):
        b = f[mode]["by_scene_pp"]
        ax2.bar(x + off, [b[k]["mean"] or 0 for k in kinds], 0.4, yerr=[b[k]["std"] or 0 for k in kinds],
                color=[col[k] for k in kinds], alpha=alpha, capsize=3, edgecolor="black", linewidth=0.4,
                label="labels learned online" if mode == "online" else "labels known")
    ax2.axhline(0, color="black", lw=0.8)
    ax2.set_xticks(x)
    ax2.set_xticklabels([f"{k}\n({count[k]} rooms)" for k in kinds], fontsize=8)
    ax2.set_ylabel("gain of P(true room), pp")
    ax2.set_title("room gain by the true room's scene type", fontsize=10)
    ax2.legend(fontsize=7)
    fig.tight_layout()
    return ExperimentResult(
        "repeated-scenes", "Repeated scene types: the 32-room building",
        f"worlds/building.yaml ({w0.M} rooms on 2 floors, {len(kinds)} scene types, every type in several rooms), "
        f"{steps} steps from global localization. Semantics can only tell rooms of different scene types apart. "
        "Run with labels learned online (as in the paper) and with the labels known (a map saved after exploration).",
        f, {"columns": ["labels", "room acc. HMM", "room acc. semantic", "room gain", "P on other-type rooms",
                        "P on same-type rooms", "longest conf.-wrong run HMM / sem.", "rooms labelled"], "rows": rows},
        find, png_bytes(fig), list(seeds), {"world": "building", "steps": steps})


# ------------------------------------------------------------------- levels
def exp_levels(seeds, quick, bar, floor_acc: float = 0.9, floor_weight: float = 0.8) -> ExperimentResult:
    w0 = get_world("building")
    w = w0.with_labels(true_scenes(w0))
    steps = 100 if quick else 300
    L = min(3, len(w.levels))
    names = [lv.name for lv in w.levels[:L]]
    conds = ["scene only", "floor only", "scene + floor"]
    per = {c: [] for c in conds}
    hmm = []
    for s in bar(seeds, "levels"):
        evs = make_events(w, s, steps)
        rng = np.random.default_rng([s, 99])
        nf = len(w.levels[2].ids)
        ev_floor = []
        for ev in evs:  # a barometer / floor-sign detector, right with probability floor_acc
            f_true = int(w.levels[2].of_node[w.find_node(ev.truth["node"])])
            f_rep = f_true if rng.random() < floor_acc else int(rng.choice([j for j in range(nf) if j != f_true]))
            v = np.full(nf, (1 - floor_weight) / max(nf - 1, 1))
            v[f_rep] = floor_weight
            ev_floor.append({2: v})
        for c in conds:
            tr = run_trace(w, evs, scene=(c != "floor only"),
                           level_evidence=(lambda k, ev: ev_floor[k]) if "floor" in c else None)
            per[c].append({f"acc_{n}": tr.accuracy(l, True) for l, n in enumerate(names)} |
                          {f"pp_{n}": tr.improvement_pp(l) for l, n in enumerate(names)})
        hmm.append({f"acc_{n}": tr.accuracy(l, False) for l, n in enumerate(names)})
    f = {"hmm": _agg(hmm)} | {c: _agg(per[c]) for c in conds}
    f["floor_sensor"] = {"accuracy": floor_acc, "weight": floor_weight}
    rows = [["HMM alone"] + [pct(f["hmm"][f"acc_{n}"]) for n in names] + ["" for _ in names]]
    for c in conds:
        rows.append([c] + [pct(f[c][f"acc_{n}"]) for n in names] + [ppf(f[c][f"pp_{n}"]) for n in names])
    find = []
    fo, so, bo = f["floor only"], f["scene only"], f["scene + floor"]
    find.append(f"Floor evidence (level 2) alone lifts floor accuracy {pct(f['hmm']['acc_' + names[2]])} → "
                f"{pct(fo['acc_' + names[2]])} and, propagated down, room accuracy {pct(f['hmm']['acc_' + names[1]])} → "
                f"{pct(fo['acc_' + names[1]])} and node accuracy {pct(f['hmm']['acc_' + names[0]])} → {pct(fo['acc_' + names[0]])}.")
    find.append(f"Scene evidence (level 1) alone changes floor accuracy to {pct(so['acc_' + names[2]])} "
                f"(P(true floor) {ppf(so['pp_' + names[2]])}): the floors hold the same scene types, so room semantics "
                "says little about the floor.")
    find.append(f"Both together: node {pct(bo['acc_' + names[0]])}, room {pct(bo['acc_' + names[1]])}, "
                f"floor {pct(bo['acc_' + names[2]])}.")
    for c in conds:
        for n in names:
            find += _hurt_lines(c, f["hmm"][f"acc_{n}"], f[c][f"acc_{n}"], n)
    fig = Figure(figsize=(9, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    colours = [LIGHT_GREEN, "#2f6fd0", "#e07b24", DARK_GREEN]
    series = {"HMM alone": ([_m(f["hmm"][f"acc_{n}"]) for n in names], [_s(f["hmm"][f"acc_{n}"]) for n in names], colours[0])}
    for c, col in zip(conds, colours[1:]):
        series[c] = ([_m(f[c][f"acc_{n}"]) for n in names], [_s(f[c][f"acc_{n}"]) for n in names], col)
    _bars(ax, names, series, "MAP accuracy", "MAP accuracy at each level (± std over seeds)", annotate=True)
    ax.set_ylim(0, 1.1)
    fig.tight_layout()
    return ExperimentResult(
        "levels", "More levels: node / room / floor in the building world",
        f"worlds/building.yaml has levels {', '.join(lv.name for lv in w.levels)}. A synthetic floor detector "
        f"(barometer or floor sign, right with probability {floor_acc}, weight {floor_weight} on the floor it reports) "
        "is fused at level 2 through SemanticLocalizer.step(level_evidence=...) and propagated to the rooms and nodes; "
        "scene evidence is fused at level 1. Scene labels known (saved map).",
        f, {"columns": ["evidence"] + [f"{n} acc." for n in names] + [f"{n} gain" for n in names], "rows": rows},
        find, png_bytes(fig), list(seeds), {"world": "building", "steps": steps, "floor_acc": floor_acc})


# ------------------------------------------------------------- multi-object
def exp_multi_object(seeds, quick, bar) -> ExperimentResult:
    w = get_world("uc3m")
    steps = 60 if quick else 150
    conds = [("1 detection", 0, "room", "single"),
             ("+2 background, single", 2, "room", "single"), ("+2 background, product", 2, "room", "product"),
             ("+2 repeated looks, single", 2, "same", "single"), ("+2 repeated looks, product", 2, "same", "product")]
    per = {c[0]: [] for c in conds}
    for s in bar(seeds, "multi-object"):
        cache = {}
        for name, n, mode, model in conds:
            key = (n, mode)
            if key not in cache:
                cache[key] = make_events(w, s, steps, SynthConfig(extra_detections=n, extra_mode=mode))
            per[name].append(_basic(run_trace(w, cache[key], w.params.updated({"multi_object": model}))))
    f = {c: _agg(per[c]) for c in per}
    rows = [[c, pct(f[c]["acc_node"]), pct(f[c]["acc_node_g"]), pct(f[c]["acc_supernode_g"]), ppf(f[c]["node_pp"])]
            for c in per]
    base = f["1 detection"]["acc_node"]["mean"]
    find = []
    for c in list(per)[1:]:
        a = f[c]["acc_node"]["mean"]
        verb = "better than" if a > base + 1e-9 else ("WORSE than" if a < base - 1e-9 else "the same as")
        find.append(f"{c}: node accuracy of the HMM {100 * a:.1f} %, {verb} one detection ({100 * base:.1f} %).")
    pb, sb = f["+2 background, product"]["acc_node"]["mean"], f["+2 background, single"]["acc_node"]["mean"]
    if pb < sb:
        find.append("The product model HURTS when the extra detections are other objects in the background: it "
                    "treats every detection as evidence about the node being faced.")
    pr, sr = f["+2 repeated looks, product"]["acc_node"]["mean"], f["+2 repeated looks, single"]["acc_node"]["mean"]
    if pr > sr:
        find.append("The product model helps when the detections are independent looks at the same object.")
    fig = Figure(figsize=(10, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    names = list(per)
    _bars(ax, [n.replace(", ", ",\n") for n in names],
          {"HMM alone": ([_m(f[n]["acc_node"]) for n in names], [_s(f[n]["acc_node"]) for n in names], LIGHT_GREEN),
           "semantic": ([_m(f[n]["acc_node_g"]) for n in names], [_s(f[n]["acc_node_g"]) for n in names], DARK_GREEN)},
          "node MAP accuracy", "several objects at once: multi_object = single vs product", annotate=True)
    ax.set_ylim(0, 1.1)
    fig.tight_layout()
    return ExperimentResult(
        "multi-object", "Several objects at once (the paper's future work)",
        "uc3m; each step carries the viewed object's detection plus two more: either background objects of the same "
        "room (seen smaller, less confident) or repeated independent looks at the viewed object. multi_object = "
        "'single' (the paper: the most confident detection) against 'product' (independent detections multiply).",
        f, {"columns": ["detections, model", "node acc. HMM", "node acc. semantic", "room acc. semantic", "node gain"],
            "rows": rows}, find, png_bytes(fig), list(seeds), {"world": "uc3m", "steps": steps})


# ----------------------------------------------------------------- feedback
def exp_feedback(seeds, quick, bar) -> ExperimentResult:
    w = get_world("uc3m")
    steps = 80 if quick else 200
    conds = [(sa, fb) for sa in (0.8, 0.5) for fb in (False, True)]
    per = {c: [] for c in conds}
    hmm = {sa: [] for sa in (0.8, 0.5)}
    for s in bar(seeds, "feedback"):
        for sa in (0.8, 0.5):
            evs = make_events(w, s, steps, SynthConfig(scene_acc=sa), kidnap_at=SEC_PER_STEP * steps / 2)
            for fb in (False, True):
                tr = run_trace(w, evs, w.params.updated({"feedback": fb}))
                conv = tr.recovery(True)
                _, lw = tr.confidently_wrong(True)
                per[(sa, fb)].append({"acc_node_g": tr.accuracy(0, True), "acc_supernode_g": tr.accuracy(1, True),
                                      "recover_g": conv[1] if len(conv) > 1 else None, "longest_wrong_g": lw,
                                      "recovered_g": len(conv) > 1 and conv[1] is not None})
                if not fb:
                    c0 = tr.recovery(False)
                    _, lw0 = tr.confidently_wrong(False)
                    hmm[sa].append({"acc_node": tr.accuracy(0, False), "acc_supernode": tr.accuracy(1, False),
                                    "recover": c0[1] if len(c0) > 1 else None, "longest_wrong": lw0})
    f = {}
    rows = []
    for sa in (0.8, 0.5):
        h = _agg(hmm[sa])
        f[f"scene_acc={sa}"] = {"hmm": h}
        rows.append([f"{sa}", "HMM alone", pct(h["acc_node"]), pct(h["acc_supernode"]),
                     f"{_m(h['recover']):.1f}" if _m(h["recover"]) is not None else "n/a", f"{_m(h['longest_wrong']):.1f}"])
        for fb in (False, True):
            d = _agg(per[(sa, fb)])
            d["recovery_rate_g"] = float(np.mean([x["recovered_g"] for x in per[(sa, fb)]]))
            f[f"scene_acc={sa}"][f"feedback={str(fb).lower()}"] = d
            rows.append([f"{sa}", f"feedback: {str(fb).lower()}", pct(d["acc_node_g"]), pct(d["acc_supernode_g"]),
                         f"{_m(d['recover_g']):.1f}" if _m(d["recover_g"]) is not None else "never",
                         f"{_m(d['longest_wrong_g']):.1f}"])
    find = []
    for sa in (0.8, 0.5):
        d0, d1 = f[f"scene_acc={sa}"]["feedback=false"], f[f"scene_acc={sa}"]["feedback=true"]
        for lvl, key in (("node", "acc_node_g"), ("room", "acc_supernode_g")):
            a0, a1 = d0[key]["mean"], d1[key]["mean"]
            hurt = _hurt_lines(f"scene accuracy {sa}, feedback: true", d0[key], d1[key], lvl)
            find += hurt or [f"scene accuracy {sa}: feedback: true gives {lvl} accuracy {100 * a1:.1f} % against "
                             f"{100 * a0:.1f} % without feedback."]
        r0, r1 = _m(d0["recover_g"]), _m(d1["recover_g"])
        if r0 is not None and r1 is not None:
            find.append(f"scene accuracy {sa}: after the kidnap the room is recovered in {r1:.1f} steps with feedback, "
                        f"{r0:.1f} without" + (" — feedback HURTS recovery." if r1 > r0 + 0.5 else "."))
        if _m(d1["longest_wrong_g"]) > _m(d0["longest_wrong_g"]):
            find.append(f"scene accuracy {sa}: with feedback the filter stays confidently wrong longer "
                        f"({_m(d0['longest_wrong_g']):.1f} → {_m(d1['longest_wrong_g']):.1f} steps): semantics HURTS there.")
    fig = Figure(figsize=(10, 4.2))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    groups = ["scene acc. 0.8", "scene acc. 0.5"]
    for ax, level, name in ((ax1, "supernode", "room"), (ax2, "node", "node")):
        ser = {}
        for lab, run, key, col in (("HMM alone", "hmm", f"acc_{level}", LIGHT_GREEN),
                                   ("feedback: false", "feedback=false", f"acc_{level}_g", "#2f6fd0"),
                                   ("feedback: true", "feedback=true", f"acc_{level}_g", "#e07b24")):
            vals = [f[f"scene_acc={sa}"][run][key] for sa in (0.8, 0.5)]
            ser[lab] = ([_m(v) for v in vals], [_s(v) for v in vals], col)
        _bars(ax, groups, ser, f"{name} MAP accuracy", f"{name} accuracy", annotate=True)
        ax.set_ylim(0, 1.1)
    fig.tight_layout()
    return ExperimentResult(
        "feedback", "Feedback: P(s^G) as the next prior (feedback: true) against the paper's false",
        f"uc3m, {steps} steps with a kidnap mid-run, a good (0.8) and a poor (0.5) scene recognizer.",
        f, {"columns": ["scene acc.", "model", "node acc.", "room acc.", "steps to recover", "longest conf.-wrong run"],
            "rows": rows}, find, png_bytes(fig), list(seeds), {"world": "uc3m", "steps": steps})


# -------------------------------------------------------------------- noise
def exp_noise(seeds, quick, bar) -> ExperimentResult:
    w = get_world("uc3m")
    steps = 60 if quick else 150
    sweeps = {
        "det_acc": ([0.4, 0.9] if quick else [0.3, 0.45, 0.6, 0.75, 0.9, 0.97], "detector accuracy"),
        "scene_acc": ([0.4, 0.9] if quick else [0.35, 0.5, 0.65, 0.8, 0.95], "scene-classifier accuracy"),
        "odom_noise": ([0.02, 0.6] if quick else [0.02, 0.2, 0.4, 0.7, 1.0], "odometry heading noise (rad)"),
    }
    f: dict = {}
    for key, (values, _) in sweeps.items():
        pts = []
        for v in bar(values, f"noise {key}"):
            per = []
            for s in seeds:
                raw = synth_events(w, s, steps=steps, config=SynthConfig(**{key: v}))
                acc = measured_accuracy(w, raw)
                d = _basic(run_trace(w, parse_all(w, raw)))
                d.update(measured_det=acc["detector"], measured_scene=acc["scene"],
                         dacc_node=100 * (d["acc_node_g"] - d["acc_node"]), dacc_sup=100 * (d["acc_supernode_g"] - d["acc_supernode"]))
                per.append(d)
            pts.append({"value": v, **_agg(per)})
        f[key] = pts
    find = []
    for key, (values, label) in sweeps.items():
        lo, hi = f[key][0], f[key][-1]
        find.append(f"{label} {lo['value']} → {hi['value']}: node gain {ppf(lo['node_pp'])} → {ppf(hi['node_pp'])}, "
                    f"room gain {ppf(lo['supernode_pp'])} → {ppf(hi['supernode_pp'])}.")
    for key, (values, label) in sweeps.items():
        for lvl, k in (("node", "node_pp"), ("room", "supernode_pp")):
            bad = [pt for pt in f[key] if pt[k]["mean"] < 0]
            if bad:
                find.append(f"Semantics HURTS P(true {lvl}) at {label} " +
                            ", ".join(f"{pt['value']} ({pt[k]['mean']:+.2f} pp)" for pt in bad) + ".")
        for lvl, k in (("node", "dacc_node"), ("room", "dacc_sup")):
            bad = [pt for pt in f[key] if pt[k]["mean"] < -1e-9]
            if bad:
                worst = min(pt[k]["mean"] for pt in bad)
                verb = "HURTS" if worst <= -1.0 else "lowers slightly"
                find.append(f"Semantics {verb} {lvl} MAP accuracy at {label} " +
                            ", ".join(str(pt["value"]) for pt in bad) + f" (by up to {-worst:.1f} points), "
                            "while raising the mean probability of the true state: a wrong scene estimate "
                            "sometimes flips a close MAP decision.")
    fig = Figure(figsize=(14, 4.2))
    for j, (key, (values, label)) in enumerate(sweeps.items()):
        ax = fig.add_subplot(1, 3, j + 1)
        pts = f[key]
        xs = [p["value"] for p in pts]
        for k, lab, col, ls in (("node_pp", "gain of P(true node), pp", DARK_GREEN, "-"),
                                ("supernode_pp", "gain of P(true room), pp", "#2f6fd0", "-"),
                                ("dacc_node", "node MAP accuracy change, points", DARK_GREEN, "--"),
                                ("dacc_sup", "room MAP accuracy change, points", "#2f6fd0", "--")):
            mu = np.array([p[k]["mean"] for p in pts])
            sd = np.array([p[k]["std"] for p in pts])
            ax.plot(xs, mu, marker="o", ls=ls, color=col, label=lab, ms=4)
            ax.fill_between(xs, mu - sd, mu + sd, color=col, alpha=0.12 if ls == "-" else 0.06, linewidth=0)
        ax.axhline(0, color="black", lw=0.8, ls=":")
        if key != "odom_noise":
            mk = "measured_det" if key == "det_acc" else "measured_scene"
            sec = ax.secondary_xaxis("top")
            sec.set_xticks(xs)
            sec.set_xticklabels([f"{p[mk]['mean']:.2f}" for p in pts], fontsize=7)
            sec.set_xlabel("measured accuracy", fontsize=8)
        ax.set_xlabel(label)
        ax.set_ylabel("semantic − HMM alone")
        ax.grid(alpha=0.3)
        if j == 0:
            ax.legend(fontsize=7)
    fig.suptitle("Improvement from semantics as the recognizers degrade (mean ± std over seeds)")
    fig.tight_layout()
    rows = []
    for key, (values, label) in sweeps.items():
        for pt in f[key]:
            rows.append([label, pt["value"], ppf(pt["node_pp"]), ppf(pt["supernode_pp"]),
                         f"{pt['dacc_node']['mean']:+.1f}", f"{pt['dacc_sup']['mean']:+.1f}"])
    return ExperimentResult(
        "noise", "Noise sweeps: detector, scene classifier, odometry",
        f"uc3m, {steps} steps. One recognizer at a time is degraded, in a controlled way (semloc.sim.events: "
        "calibrated confidences, look-alike confusions), the others at their defaults (detector 0.85, scene 0.8, "
        "odometry noise 0.02 rad). The walk of each seed is the same at every noise level.",
        f, {"columns": ["degraded", "value", "node gain", "room gain", "node acc. change", "room acc. change"], "rows": rows},
        find, png_bytes(fig), list(seeds), {"world": "uc3m", "steps": steps})


# ------------------------------------------------------------------ relabel
def _bad_first_visits(world, events: list[dict], p_wrong: float = 0.85) -> list[dict]:
    """The events with every room's first visit misread: its scene vectors give ``p_wrong`` to another scene
    (the next in the map's list after the true one), as the shipped scene model did on an unseen classroom."""
    scenes = list(world.scenes)
    seen, current, out = set(), None, []
    for ev in events:
        ev = dict(ev)
        room, true = ev["truth"]["supernode"], ev["truth"].get("scene")
        if room != current:
            current = room
            first = room not in seen
            seen.add(room)
        if first and true in scenes:
            wrong = scenes[(scenes.index(true) + 1) % len(scenes)]
            rest = (1.0 - p_wrong) / (len(scenes) - 1)
            ev["scene"] = {k: (p_wrong if k == wrong else rest) for k in scenes}
        out.append(ev)
    return out


def exp_relabel(seeds, quick, bar) -> ExperimentResult:
    w = get_world("uc3m")
    steps = 90 if quick else 200
    truth = true_scenes(w)
    conds = [(bad, rl) for bad in (True, False) for rl in (False, True)]
    per = {c: [] for c in conds}
    hmm = {bad: [] for bad in (True, False)}
    for s in bar(seeds, "relabel"):
        raw = synth_events(w, s, steps=steps)
        for bad in (True, False):
            evs = parse_all(w, _bad_first_visits(w, raw) if bad else raw)
            for rl in (False, True):
                tr = run_trace(w, evs, w.params.updated({"relabel": rl}))
                right = [lab == t for lab, t in zip(tr.labels, truth) if t is not None]
                per[(bad, rl)].append({"labels_right": float(np.mean(right)), "acc_node_g": tr.accuracy(0, True),
                                       "acc_supernode_g": tr.accuracy(1, True)})
                if not rl:
                    hmm[bad].append({"acc_node": tr.accuracy(0, False), "acc_supernode": tr.accuracy(1, False)})
    f, rows, find = {}, [], []
    for bad in (True, False):
        world_name = "first visits misread" if bad else "scene model as usual"
        h = _agg(hmm[bad])
        f[world_name] = {"hmm": h}
        rows.append([world_name, "HMM alone", "", pct(h["acc_node"]), pct(h["acc_supernode"])])
        for rl in (False, True):
            d = _agg(per[(bad, rl)])
            f[world_name][f"relabel={str(rl).lower()}"] = d
            rows.append([world_name, f"relabel: {str(rl).lower()}", pct(d["labels_right"]), pct(d["acc_node_g"]),
                         pct(d["acc_supernode_g"])])
        d0, d1 = f[world_name]["relabel=false"], f[world_name]["relabel=true"]
        find.append(f"{world_name}: labels right at the end {100 * _m(d0['labels_right']):.0f} % with the paper's "
                    f"frozen rule, {100 * _m(d1['labels_right']):.0f} % with relabel: true; room MAP accuracy "
                    f"{100 * _m(d0['acc_supernode_g']):.1f} % → {100 * _m(d1['acc_supernode_g']):.1f} % "
                    f"(HMM alone {100 * _m(h['acc_supernode']):.1f} %).")
        find += _hurt_lines(f"{world_name}, relabel: true", d0["acc_node_g"], d1["acc_node_g"], "node")
        find += _hurt_lines(f"{world_name}, relabel: true", d0["acc_supernode_g"], d1["acc_supernode_g"], "room")
        find += _hurt_lines(f"{world_name}, relabel: {str(False).lower()}", h["acc_supernode"], d0["acc_supernode_g"],
                            "room")
    fig = Figure(figsize=(10, 4.2))
    ax1, ax2 = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    groups = list(f)
    _bars(ax1, groups, {lab: ([_m(f[g][key]["labels_right"]) for g in groups],
                              [_s(f[g][key]["labels_right"]) for g in groups], col)
                        for lab, key, col in (("relabel: false", "relabel=false", "#2f6fd0"),
                                              ("relabel: true", "relabel=true", "#e07b24"))},
          "fraction of rooms labelled right", "scene labels at the end of the run", annotate=True)
    ax1.set_ylim(0, 1.1)
    ser = {"HMM alone": ([_m(f[g]["hmm"]["acc_supernode"]) for g in groups],
                         [_s(f[g]["hmm"]["acc_supernode"]) for g in groups], LIGHT_GREEN)}
    for lab, key, col in (("relabel: false", "relabel=false", "#2f6fd0"), ("relabel: true", "relabel=true", "#e07b24")):
        ser[lab] = ([_m(f[g][key]["acc_supernode_g"]) for g in groups],
                    [_s(f[g][key]["acc_supernode_g"]) for g in groups], col)
    _bars(ax2, groups, ser, "room MAP accuracy", "room accuracy", annotate=True)
    ax2.set_ylim(0, 1.1)
    fig.tight_layout()
    prm = w.params
    return ExperimentResult(
        "relabel", "Scene-label revision (docs/model.md §14): relabel: true against the paper's frozen labels",
        f"uc3m, {steps} steps, labels learned online. 'first visits misread': every room's first visit gets scene "
        "vectors that give 0.85 to a wrong scene (a scene model meeting a room look it was not trained on); later "
        f"visits are as usual (scene accuracy 0.8). Revision window n_r = {prm.relabel_n}, margin δ_r = "
        f"{prm.relabel_margin}.",
        f, {"columns": ["run", "rule", "labels right", "node acc.", "room acc."], "rows": rows}, find,
        png_bytes(fig), list(seeds), {"world": "uc3m", "steps": steps, "relabel_n": prm.relabel_n,
                                      "relabel_margin": prm.relabel_margin})


REGISTRY: dict[str, tuple[Callable, int, str]] = {
    # name: (function, default seeds, one-line help)
    "baseline": (exp_baseline, 10, "semantic vs HMM alone on uc3m at both levels"),
    "kidnap": (exp_kidnap, 10, "kidnapped robot: steps to recover, with/without semantics, alpha = 0 / > 0"),
    "repeated-scenes": (exp_repeated_scenes, 6, "the 32-room building where rooms share scene types"),
    "levels": (exp_levels, 6, "node/room/floor localization with a floor detector fused at level 2"),
    "multi-object": (exp_multi_object, 10, "several detections per step: single vs product likelihood"),
    "feedback": (exp_feedback, 10, "feedback: true against the paper's false"),
    "noise": (exp_noise, 8, "improvement as detector, scene classifier and odometry degrade"),
    "relabel": (exp_relabel, 10, "scene-label revision (§14) when first visits are misread, and when they are not"),
}
