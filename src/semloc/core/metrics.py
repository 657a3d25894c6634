"""Run records and the figures of docs/model.md §10.

A *record* is the JSON object written for one step (``semloc localize`` and
``semloc replay`` share it). The first record of a run also carries the
vocabularies (``node_ids``, ``supernode_ids``, ``scenes``, ``level_names``)
so that a run file is readable without its map.
"""
from __future__ import annotations

import bisect
import math
from typing import Iterable, Optional, Sequence

import numpy as np

from semloc.core.filter import StepResult
from semloc.core.maps import WorldMap

PAPER = {"node_improvement_pp": 7.72, "supernode_improvement_pp": 6.18}


def _id(v):
    return v.item() if isinstance(v, np.generic) else v


def truth_indices(world: WorldMap, truth: Optional[dict]) -> tuple[Optional[int], Optional[int]]:
    """(node index, supernode index) of a ground truth; the supernode follows
    from the node when only the node is given."""
    if not truth:
        return None, None
    i = world.find_node(truth["node"]) if truth.get("node") is not None else None
    if truth.get("supernode") is not None:
        m = world.find_supernode(truth["supernode"])
    else:
        m = int(world.node_supernode[i]) if i is not None else None
    return i, m


def step_eval(res: StepResult, i: Optional[int], m: Optional[int]) -> Optional[dict]:
    """docs/model.md §10 per step: P(s*), P(s*^G), P(S*), P(S*^G) and MAP correctness."""
    if i is None and m is None:
        return None
    out: dict = {}
    if i is not None:
        out.update(p_node=float(res.node[i]), p_node_g=float(res.node_g[i]),
                   node_ok=res.map_node == i, node_g_ok=res.map_node_g == i)
    if m is not None:
        out.update(p_supernode=float(res.supernode[m]), p_supernode_g=float(res.supernode_g[m]),
                   supernode_ok=res.map_supernode == m, supernode_g_ok=res.map_supernode_g == m)
    return out


def step_record(world: WorldMap, res: StepResult, t: Optional[float], truth: Optional[dict] = None,
                kidnap: bool = False, header: bool = False, extra: Optional[dict] = None) -> dict:
    """The JSON record of one step (lists in map-file order, ids as in the map)."""
    l0, l1 = res.levels[0], res.levels[1]
    rec: dict = {"t": t}
    if header:
        rec.update(node_ids=list(map(_id, world.node_ids)), supernode_ids=list(map(_id, world.supernode_ids)),
                   scenes=list(world.scenes), objects=list(world.objects),
                   level_names=[lv.name for lv in res.levels])
    rec.update(
        node=l0.p.tolist(), supernode=l1.p.tolist(), node_g=l0.p_g.tolist(), supernode_g=l1.p_g.tolist(),
        map_node=_id(world.node_ids[l0.map]), map_node_g=_id(world.node_ids[l0.map_g]),
        map_supernode=_id(world.supernode_ids[l1.map]), map_supernode_g=_id(world.supernode_ids[l1.map_g]),
        tie_node=l0.tie, tie_node_g=l0.tie_g, tie_supernode=l1.tie, tie_supernode_g=l1.tie_g,
        labels=[None if k is None else world.scenes[k] for k in res.labels],
        lost=res.lost, fusion=res.fusion,
    )
    if res.assigned is not None:
        m, k = res.assigned
        rec["assigned"] = {"supernode": _id(world.supernode_ids[m]), "scene": world.scenes[k]}
    if len(res.levels) > 2:
        rec["levels"] = [{"name": lv.name, "p": lv.p.tolist(), "p_g": lv.p_g.tolist(), "map": _id(lv.ids[lv.map]),
                          "map_g": _id(lv.ids[lv.map_g]), "tie": lv.tie, "tie_g": lv.tie_g} for lv in res.levels[2:]]
    if kidnap:
        rec["kidnap"] = True
    if extra:
        rec.update(extra)
    if truth is not None:
        rec["truth"] = truth
        ev = step_eval(res, *truth_indices(world, truth))
        if ev is not None:
            rec["eval"] = ev
    return rec


def _mean(xs: Sequence[float]) -> Optional[float]:
    return float(np.mean(xs)) if len(xs) else None


def convergence(ok: Sequence[Optional[bool]], starts: Sequence[int]) -> list[Optional[int]]:
    """Steps to converge after each start (docs/model.md §10): from each start, the
    number of steps to the first step from which the MAP stays correct until the
    next start; None if it never does. Steps without truth (None) are skipped."""
    bounds = list(starts) + [len(ok)]
    out = []
    for s, e in zip(bounds[:-1], bounds[1:]):
        k = None
        for j in range(e - 1, s - 1, -1):
            if ok[j] is None:
                continue
            if not ok[j]:
                break
            k = j
        out.append(None if k is None else k - s)
    return out


def run_figures(records: Iterable[dict]) -> dict:
    """docs/model.md §10 over a run, computed from its records alone."""
    recs = list(records)
    ev = [r.get("eval") or {} for r in recs]
    dn = [e["p_node_g"] - e["p_node"] for e in ev if "p_node" in e]
    ds = [e["p_supernode_g"] - e["p_supernode"] for e in ev if "p_supernode" in e]

    def acc(key):
        xs = [bool(e[key]) for e in ev if key in e]
        return _mean(xs)

    starts = [0] + [k for k, r in enumerate(recs) if r.get("kidnap") and k > 0]
    ok = [e.get("supernode_ok") for e in ev]
    ok_g = [e.get("supernode_g_ok") for e in ev]
    broken_node = sum(1 for r in recs if r.get("tie_node") and not r.get("tie_node_g"))
    broken_sup = sum(1 for r in recs if r.get("tie_supernode") and not r.get("tie_supernode_g"))
    fig = {
        "steps": len(recs),
        "steps_with_truth": sum(1 for e in ev if e),
        "node_improvement_pp": None if not dn else 100.0 * float(np.mean(dn)),
        "supernode_improvement_pp": None if not ds else 100.0 * float(np.mean(ds)),
        "map_accuracy": {"node": acc("node_ok"), "node_g": acc("node_g_ok"),
                         "supernode": acc("supernode_ok"), "supernode_g": acc("supernode_g_ok")},
        "ties": {k: sum(1 for r in recs if r.get(f"tie_{k}")) for k in ("node", "node_g", "supernode", "supernode_g")},
        "ties_broken": {"node": broken_node, "supernode": broken_sup},
        "lost_steps": sum(1 for r in recs if r.get("lost")),
        "convergence": {"starts": starts, "steps": convergence(ok, starts), "steps_g": convergence(ok_g, starts)},
        "paper": dict(PAPER),
    }
    return fig


def time_figures(records: Iterable[dict], frames: Iterable[tuple]) -> dict:
    """docs/model.md §10 "Over time": MAP accuracy weighted by time instead of by step.

    records: a replay's step records, each with ``frames`` = [first, last] frame seq of its view;
    frames: (seq, node, supernode) per frame in time order, the frame's ground truth (ids as in the
    map, None where it has none; ``node`` is None while the robot faces no object).

    A frame is judged by the step of the view it belongs to, else by the latest step whose view ended
    before it (what the robot believes between views); a frame before the first step has no estimate
    and counts as wrong. Returns ``time_accuracy`` {node, node_g, supernode, supernode_g} (fractions of
    the frames with that truth; None where none has it) and ``time_frames`` {node, supernode} (how many
    frames each level was judged on)."""
    spans = []
    for r in records:
        fr = r.get("frames")
        if fr is None:
            continue
        spans.append((int(fr[0]), int(fr[1]), r))
    spans.sort(key=lambda s: (s[0], s[1]))
    firsts = [s[0] for s in spans]
    right = {"node": 0, "node_g": 0, "supernode": 0, "supernode_g": 0}
    n = {"node": 0, "supernode": 0}
    for seq, node, sup in frames:
        k = bisect.bisect_right(firsts, int(seq)) - 1
        rec = spans[k][2] if k >= 0 else None  # the view holding seq, or the latest one before it
        for level, truth in (("node", node), ("supernode", sup)):
            if truth is None:
                continue
            n[level] += 1
            if rec is None:
                continue
            for key in (level, level + "_g"):
                if str(rec["map_" + key]) == str(truth):
                    right[key] += 1
    acc = {k: (right[k] / n[k.replace("_g", "")] if n[k.replace("_g", "")] else None) for k in right}
    return {"time_accuracy": acc, "time_frames": n}


def _fmt(v, pct=False):
    if v is None:
        return "n/a"
    return f"{100 * v:.1f} %" if pct else f"{v:+.2f}"


def format_figures(fig: dict) -> str:
    """The §10 figures as a small table for the terminal."""
    a = fig["map_accuracy"]
    c = fig["convergence"]
    lines = [
        f"steps: {fig['steps']} (with ground truth: {fig['steps_with_truth']}), lost: {fig['lost_steps']}",
        f"{'':24s}{'HMM alone':>12s}{'semantic':>12s}{'improvement':>14s}{'paper':>8s}",
        f"{'node MAP accuracy':24s}{_fmt(a['node'], True):>12s}{_fmt(a['node_g'], True):>12s}"
        f"{_fmt(fig['node_improvement_pp']) + ' pp':>14s}{PAPER['node_improvement_pp']:>8.2f}",
        f"{'supernode MAP accuracy':24s}{_fmt(a['supernode'], True):>12s}{_fmt(a['supernode_g'], True):>12s}"
        f"{_fmt(fig['supernode_improvement_pp']) + ' pp':>14s}{PAPER['supernode_improvement_pp']:>8.2f}",
        f"ties (node/supernode): {fig['ties']['node']}/{fig['ties']['supernode']} without semantics, "
        f"{fig['ties']['node_g']}/{fig['ties']['supernode_g']} with; broken by semantics: "
        f"{fig['ties_broken']['node']}/{fig['ties_broken']['supernode']}",
        f"steps to converge after start/kidnap (supernode): {c['steps']} without, {c['steps_g']} with semantics",
    ]
    if fig.get("time_accuracy"):
        t = fig["time_accuracy"]
        lines.insert(4, f"{'node MAP, over time':24s}{_fmt(t['node'], True):>12s}{_fmt(t['node_g'], True):>12s}"
                        f"{'':>14s}  of {fig['time_frames']['node']} frames facing an object")
        lines.insert(5, f"{'supernode MAP, over time':24s}{_fmt(t['supernode'], True):>12s}"
                        f"{_fmt(t['supernode_g'], True):>12s}{'':>14s}  of {fig['time_frames']['supernode']} frames")
    return "\n".join(lines)
