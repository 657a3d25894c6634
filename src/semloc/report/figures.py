"""The paper's figures (Figs. 6-8) and the camera-frame panels, drawn from run records.

Every function takes the run's records (``semloc localize`` / ``semloc
replay`` JSON Lines, parsed) and returns a matplotlib :class:`Figure` (Agg,
no pyplot state), or None when the records lack what the figure needs.
"""
from __future__ import annotations

import io
from typing import Optional, Sequence

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

# Paper colours (Fig. 6): green laboratory, yellow garage, blue classroom.
SCENE_COLOURS = {"laboratory": "#2e9e44", "garage": "#f2c318", "classroom": "#2f6fd0"}
PALETTE = ["#e07b24", "#b03a8c", "#8c564b", "#17becf", "#7f7f7f", "#bcbd22", "#d62728", "#9467bd"]
UNKNOWN = "#c8c8c8"
LIGHT_GREEN, DARK_GREEN = "#9fd89a", "#1f6b2a"


def scene_colours(scenes: Sequence[str]) -> dict:
    out, k = {}, 0
    for s in scenes:
        if s in SCENE_COLOURS:
            out[s] = SCENE_COLOURS[s]
        else:
            out[s] = PALETTE[k % len(PALETTE)]
            k += 1
    return out


def png_bytes(fig: Figure, dpi: int = 110) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    return buf.getvalue()


# --------------------------------------------------------------- run access
def header(records: Sequence[dict]) -> dict:
    """The vocabularies of a run (from its first record)."""
    if not records:
        raise ValueError("a run with no records")
    h = records[0]
    for key in ("node_ids", "supernode_ids", "scenes"):
        if key not in h:
            raise ValueError(f"the first record lacks '{key}': not a semloc localize/replay run")
    return h


def _index(ids: Sequence, key) -> Optional[int]:
    if key is None:
        return None
    for k, v in enumerate(ids):
        if v == key or str(v) == str(key):
            return k
    return None


def truth_of(rec: dict, h: dict) -> tuple[Optional[int], Optional[int], Optional[str]]:
    """(node index, supernode index, scene name) of a record's ground truth."""
    tr = rec.get("truth") or {}
    i = _index(h["node_ids"], tr.get("node"))
    m = _index(h["supernode_ids"], tr.get("supernode"))
    sc = rec.get("scene_true", tr.get("scene"))
    if isinstance(sc, (list, tuple)):
        sc = h["scenes"][int(np.argmax(sc))]
    return i, m, sc


def scene_vector(value, scenes: Sequence[str]) -> Optional[np.ndarray]:
    """A record's scene field (list over ``scenes`` or {scene: p}) as a vector."""
    if value is None:
        return None
    if isinstance(value, dict):
        return np.array([float(value.get(s, 0.0)) for s in scenes])
    v = np.asarray(value, dtype=float)
    return v if v.shape == (len(scenes),) else None


def supernode_scenes(records: Sequence[dict]) -> list[Optional[str]]:
    """The scene of each supernode, for colouring: the true scene seen in the
    records' ground truth, else the scene name in its id, else its last label."""
    h = header(records)
    sids, scenes = h["supernode_ids"], h["scenes"]
    out: list[Optional[str]] = [None] * len(sids)
    for r in records:
        i, m, sc = truth_of(r, h)
        if m is None and i is not None:
            continue
        if m is not None and sc is not None and out[m] is None:
            out[m] = sc
    last = records[-1].get("labels") or [None] * len(sids)
    for m, sid in enumerate(sids):
        if out[m] is None:
            found = [s for s in scenes if s.lower() in str(sid).lower()]
            out[m] = max(found, key=len) if found else (last[m] if m < len(last) else None)
    return out


def _true_supernode(rec: dict, h: dict, node_sup: Optional[dict]) -> Optional[int]:
    i, m, _ = truth_of(rec, h)
    if m is None and i is not None and node_sup is not None:
        m = node_sup.get(i)
    return m


def _node_supernode_map(records: Sequence[dict]) -> dict:
    """node index → supernode index, learned from records with both in the truth."""
    h = header(records)
    out = {}
    for r in records:
        i, m, _ = truth_of(r, h)
        if i is not None and m is not None:
            out[i] = m
    return out


def pick_instants(n: int, max_instants: int) -> list[int]:
    if n <= max_instants:
        return list(range(n))
    return sorted({int(round(x)) for x in np.linspace(0, n - 1, max_instants)})


# ------------------------------------------------------------------- Fig. 6
def fig6(records: Sequence[dict], max_instants: int = 40) -> Figure:
    """Stacked columns per instant: P(S), P(ξ | O ∈ S), P(S^G), coloured by
    scene, with the true room's scene as a strip underneath."""
    h = header(records)
    scenes, sids = h["scenes"], h["supernode_ids"]
    col = scene_colours(scenes)
    sup_scene = supernode_scenes(records)
    sup_col = [col.get(s, UNKNOWN) if s else UNKNOWN for s in sup_scene]
    node_sup = _node_supernode_map(records)
    steps = pick_instants(len(records), max_instants)
    width = max(8.0, 0.32 * len(steps) + 2.0)
    fig = Figure(figsize=(width, 4.6))
    ax = fig.add_axes([0.06, 0.22, 0.78, 0.68])
    strip = fig.add_axes([0.06, 0.12, 0.78, 0.05], sharex=ax)
    bw = 0.28
    any_scene = False
    for x, t in enumerate(steps):
        r = records[t]
        for j, (key, xs) in enumerate((("supernode", -bw), (None, 0.0), ("supernode_g", bw))):
            bottom = 0.0
            if key is None:
                v = scene_vector(r.get("scene"), scenes)
                if v is None:
                    ax.bar(x + xs, 1.0, bw, bottom=0, color="white", edgecolor="#bbbbbb", hatch="//", linewidth=0.4)
                    continue
                any_scene = True
                for k, s in enumerate(scenes):
                    ax.bar(x + xs, v[k], bw, bottom=bottom, color=col[s], edgecolor="white", linewidth=0.3)
                    bottom += v[k]
            else:
                v = np.asarray(r[key], dtype=float)
                for m in range(len(sids)):
                    if v[m] <= 0:
                        continue
                    ax.bar(x + xs, v[m], bw, bottom=bottom, color=sup_col[m], edgecolor="white", linewidth=0.3)
                    bottom += v[m]
        m_true = _true_supernode(r, h, node_sup)
        if m_true is not None:
            strip.add_patch(Rectangle((x - 0.5, 0), 1.0, 1.0, color=sup_col[m_true], linewidth=0))
    ax.set_xlim(-0.6, len(steps) - 0.4)
    ax.set_ylim(0, 1.0)
    ax.set_ylabel("probability")
    ax.set_title("Fig. 6 — per instant: P(S)  |  P(ξ | O ∈ S)  |  P(S$^G$), coloured by scene")
    ax.tick_params(axis="x", labelbottom=False)
    strip.set_ylim(0, 1)
    strip.set_yticks([])
    strip.set_ylabel("true\nroom", rotation=0, ha="right", va="center", fontsize=8)
    every = max(1, len(steps) // 20)
    strip.set_xticks(range(0, len(steps), every))
    strip.set_xticklabels([str(steps[k]) for k in range(0, len(steps), every)], fontsize=8)
    strip.set_xlabel("step")
    handles = [Patch(color=col[s], label=s) for s in scenes]
    if any(c == UNKNOWN for c in sup_col):
        handles.append(Patch(color=UNKNOWN, label="unknown scene"))
    if not any_scene:
        handles.append(Patch(facecolor="white", edgecolor="#bbbbbb", hatch="//", label="no P(ξ|O) recorded"))
    fig.legend(handles=handles, loc="center left", bbox_to_anchor=(0.85, 0.55), fontsize=9, frameon=False)
    return fig


# ------------------------------------------------------------------- Fig. 7
def _margin(p: np.ndarray) -> float:
    top = np.sort(p)[-2:]
    return float(top[1] - top[0]) if len(top) == 2 else 1.0


def fig7_steps(records: Sequence[dict]) -> Optional[tuple[int, int, str]]:
    """(clear step, tie step, how the tie step was chosen).

    The clear step has the largest single-step gain P(s*^G) − P(s*) with a
    correct MAP node; the tie step is one where semantics breaks a tie
    (``tie_node`` and not ``tie_node_g``), else the step closest to a tie
    without semantics whose MAP node semantics makes right (or clearer)."""
    h = header(records)
    cand = [(k, r) for k, r in enumerate(records) if "node" in r and "node_g" in r]
    if not cand:
        return None
    best, best_gain = cand[0][0], -np.inf
    for k, r in cand:
        i, _, _ = truth_of(r, h)
        if i is None:
            continue
        pg = np.asarray(r["node_g"])
        gain = pg[i] - r["node"][i]
        if int(np.argmax(pg)) == i and gain > best_gain:
            best, best_gain = k, gain
    ties = [k for k, r in cand if r.get("tie_node") and not r.get("tie_node_g")]
    if ties:
        right = [k for k in ties if truth_of(records[k], h)[0] == int(np.argmax(records[k]["node_g"]))]
        return best, (right or ties)[0], "semantics breaks a tie"
    scored = []
    for k, r in cand:
        p, pg = np.asarray(r["node"]), np.asarray(r["node_g"])
        i, _, _ = truth_of(r, h)
        ok = i is not None and int(np.argmax(pg)) == i
        fixed = i is not None and int(np.argmax(p)) != i and ok
        # Semantics cannot separate two nodes of the same room (Eq. 6 keeps
        # their ratio): prefer near-ties whose top two it does separate.
        b, a = np.argsort(p)[-2:]
        separated = p[b] > 0 and pg[b] > 0 and abs((pg[a] / pg[b]) / (p[a] / p[b]) - 1.0) > 0.05
        scored.append((not fixed, not separated, not ok, _margin(p), k))
    scored.sort()
    k = scored[0][-1]
    how = ("the closest to a tie (no exact tie in this run): semantics makes the MAP node right" if not scored[0][0]
           else "the closest to a tie between rooms (no exact tie in this run): semantics separates them"
           if not scored[0][1] else "the closest to a tie (no exact tie in this run)")
    if k == best and len(scored) > 1:
        k = scored[1][-1]
    return best, k, how


def fig7(records: Sequence[dict], steps: Optional[tuple[int, int]] = None) -> Optional[Figure]:
    """Node distributions P(s) and P(s^G) at two steps."""
    picked = fig7_steps(records) if steps is None else (steps[0], steps[1], "chosen by the caller")
    if picked is None:
        return None
    h = header(records)
    ids = h["node_ids"]
    fig = Figure(figsize=(max(8.0, 0.32 * len(ids) + 2), 6.2))
    axes = [fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2)]
    titles = ["a clear step", picked[2]]
    x = np.arange(len(ids))
    for ax, k, title in zip(axes, picked[:2], titles):
        r = records[k]
        p, pg = np.asarray(r["node"]), np.asarray(r["node_g"])
        ax.bar(x - 0.2, p, 0.4, color=LIGHT_GREEN, label="P(s) — HMM alone")
        ax.bar(x + 0.2, pg, 0.4, color=DARK_GREEN, label="P(s$^G$) — with semantics")
        i, _, _ = truth_of(r, h)
        if i is not None:
            ax.annotate("true", (x[i], max(p[i], pg[i])), xytext=(0, 8), textcoords="offset points", ha="center",
                        fontsize=8, arrowprops=dict(arrowstyle="-|>", color="black", lw=0.8))
        ax.set_ylim(0, min(1.0, max(p.max(), pg.max()) * 1.25 + 0.02))
        ax.set_ylabel("probability")
        t0 = records[0].get("t")
        when = f"t = {r['t'] - t0:.1f} s" if isinstance(r.get("t"), (int, float)) and isinstance(t0, (int, float)) else f"t = {r.get('t')}"
        ax.set_title(f"step {k} ({when}) — {title}", fontsize=10)
        if len(ids) <= 60:
            ax.set_xticks(x)
            ax.set_xticklabels([str(v) for v in ids], fontsize=7, rotation=90 if len(ids) > 30 else 0)
        ax.legend(fontsize=8, loc="upper right")
    axes[1].set_xlabel("node")
    fig.suptitle("Fig. 7 — node distributions with and without semantics")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------------- Fig. 8
def fig8(records: Sequence[dict]) -> Optional[Figure]:
    """Probability of the most probable node over time, with and without semantics."""
    if not records or "node" not in records[0]:
        return None
    h = header(records)
    p = np.array([max(r["node"]) for r in records])
    pg = np.array([max(r["node_g"]) for r in records])
    t = np.arange(len(records))
    fig = Figure(figsize=(10, 3.8))
    ax = fig.add_subplot(1, 1, 1)
    ax.plot(t, p, color=LIGHT_GREEN, lw=2.0, label="without semantics: max P(s)")
    ax.plot(t, pg, color=DARK_GREEN, lw=1.4, label="with semantics: max P(s$^G$)")
    wrong = [k for k, r in enumerate(records) if truth_of(r, h)[0] is not None
             and int(np.argmax(r["node_g"])) != truth_of(r, h)[0]]
    wrong0 = [k for k, r in enumerate(records) if truth_of(r, h)[0] is not None
              and int(np.argmax(r["node"])) != truth_of(r, h)[0]]
    if wrong0:
        ax.plot(wrong0, np.full(len(wrong0), -0.03), "|", color=LIGHT_GREEN, ms=8, label="MAP node wrong (HMM)")
    if wrong:
        ax.plot(wrong, np.full(len(wrong), -0.07), "|", color=DARK_GREEN, ms=8, label="MAP node wrong (semantic)")
    for k, r in enumerate(records):
        if r.get("kidnap"):
            ax.axvline(k, color="red", ls="--", lw=1)
    ax.set_ylim(-0.1, 1.02)
    ax.set_xlim(0, max(1, len(records) - 1))
    ax.set_xlabel("step")
    ax.set_ylabel("probability of the MAP node")
    ax.set_title("Fig. 8 — most probable node over time")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=4, frameon=False)
    return fig


def fig_truth(records: Sequence[dict]) -> Optional[Figure]:
    """P of the true node and true supernode over time, with and without semantics."""
    h = header(records)
    node_sup = _node_supernode_map(records)
    rows = []
    for k, r in enumerate(records):
        i, _, _ = truth_of(r, h)
        m = _true_supernode(r, h, node_sup)
        if i is None and m is None:
            continue
        rows.append((k, r["node"][i] if i is not None and "node" in r else np.nan,
                     r["node_g"][i] if i is not None and "node_g" in r else np.nan,
                     r["supernode"][m] if m is not None else np.nan, r["supernode_g"][m] if m is not None else np.nan))
    if not rows:
        return None
    a = np.array(rows, dtype=float)
    fig = Figure(figsize=(10, 4.4))
    for j, (lvl, c0, c1) in enumerate((("node", 1, 2), ("supernode", 3, 4))):
        ax = fig.add_subplot(2, 1, j + 1)
        ax.plot(a[:, 0], a[:, c0], color=LIGHT_GREEN, lw=2.0, label=f"P(true {lvl}) — HMM alone")
        ax.plot(a[:, 0], a[:, c1], color=DARK_GREEN, lw=1.2, label=f"P(true {lvl})$^G$ — with semantics")
        ax.set_ylim(0, 1.02)
        ax.set_ylabel("probability")
        ax.legend(fontsize=8, loc="lower right")
    ax.set_xlabel("step")
    fig.suptitle("Probability of the true node and room over time")
    fig.tight_layout()
    return fig


# ------------------------------------------------------------ camera frames
def frame_figure(rgb: np.ndarray, detections: Sequence, caption: str = "") -> Figure:
    """One camera frame with its detections drawn on (bbox = x, y, width, height in pixels)."""
    img = np.asarray(rgb)
    hgt, wid = img.shape[:2]
    fig = Figure(figsize=(6.4, 6.4 * hgt / max(wid, 1) + 0.5))
    ax = fig.add_axes([0, 0, 1, 0.92])
    ax.imshow(img)
    ax.set_axis_off()
    for d in detections or []:
        d = d if isinstance(d, dict) else getattr(d, "__dict__", {})
        cls = d.get("class", d.get("cls", "?"))
        p = d.get("p")
        bbox = d.get("bbox")
        label = f"{cls} {p:.2f}" if isinstance(p, (int, float)) else str(cls)
        if bbox is not None and len(bbox) == 4:
            x, y, w, hh = (float(v) for v in bbox)
            ax.add_patch(Rectangle((x, y), w, hh, fill=False, edgecolor="#00ff66", linewidth=2))
            ax.text(x, max(y - 3, 0), label, color="black", fontsize=9, va="bottom",
                    bbox=dict(facecolor="#00ff66", edgecolor="none", pad=1))
        else:
            ax.text(4, 14, label, color="black", fontsize=9, bbox=dict(facecolor="#00ff66", edgecolor="none", pad=1))
    fig.suptitle(caption or "camera frame", fontsize=10, y=0.99)
    return fig


# ---------------------------------------------------- experiment plot helper
def errorbar_plot(title: str, xlabel: str, ylabel: str, series: dict, xticks: Optional[Sequence] = None,
                  hline: Optional[float] = 0.0, figsize=(7.5, 4.2)) -> Figure:
    """Curves with ±1 std bands: ``series = {label: (x, mean, std, colour)}``."""
    fig = Figure(figsize=figsize)
    ax = fig.add_subplot(1, 1, 1)
    for label, (x, mu, sd, colour) in series.items():
        x, mu, sd = np.asarray(x, float), np.asarray(mu, float), np.asarray(sd, float)
        ax.plot(x, mu, "o-", color=colour, label=label, lw=1.6, ms=4)
        ax.fill_between(x, mu - sd, mu + sd, color=colour, alpha=0.18, linewidth=0)
    if hline is not None:
        ax.axhline(hline, color="black", lw=0.8, ls=":")
    if xticks is not None:
        ax.set_xticks(xticks)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    return fig


def draw_bars(ax, groups: Sequence[str], series: dict, ylabel: str, title: str, hline: Optional[float] = None,
              annotate: bool = False, ylim=None, fontsize: int = 8) -> None:
    """Grouped bars with ±1 std error bars on ``ax``: ``series = {label: (means, stds, colour)}``
    (None means are left out, None stds are 0); ``annotate`` writes each mean above its bar."""
    n = len(series)
    w = 0.8 / max(n, 1)
    x = np.arange(len(groups))
    for j, (label, (mu, sd, colour)) in enumerate(series.items()):
        mu = np.array([np.nan if v is None else v for v in mu], dtype=float)
        sd = np.array([0.0 if v is None else v for v in sd], dtype=float)
        xs = x - 0.4 + w * (j + 0.5)
        ax.bar(xs, mu, w, yerr=sd, color=colour, label=label, capsize=3)
        if annotate:
            for xx, m in zip(xs, mu):
                if np.isfinite(m):
                    ax.text(xx, m, f"{m:.2f}" if abs(m) < 10 else f"{m:.0f}", ha="center", va="bottom", fontsize=7)
    if hline is not None:
        ax.axhline(hline, color="black", lw=0.8, ls=":")
    ax.set_xticks(x)
    ax.set_xticklabels(groups, fontsize=fontsize + 1)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    if ylim:
        ax.set_ylim(*ylim)
    ax.legend(fontsize=fontsize - 1)
    ax.grid(axis="y", alpha=0.3)


def grouped_bars(title: str, ylabel: str, groups: Sequence[str], series: dict, figsize=(8, 4.2),
                 hline: Optional[float] = None, ylim=None) -> Figure:
    """A figure of :func:`draw_bars`: ``series = {label: (means, stds, colour)}``."""
    fig = Figure(figsize=figsize)
    draw_bars(fig.add_subplot(1, 1, 1), groups, series, ylabel, title, hline=hline, ylim=ylim)
    fig.tight_layout()
    return fig
