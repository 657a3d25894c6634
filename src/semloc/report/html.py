"""report.html: one self-contained page (PNGs embedded as base64, inline CSS, no scripts)."""
from __future__ import annotations

import base64
import html
from typing import Optional, Sequence

from semloc.core.metrics import PAPER

CSS = """
body{font-family:-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;max-width:1150px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em;margin-bottom:.2em} h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.8em}
h3{margin-bottom:.3em}
table{border-collapse:collapse;margin:.6em 0;font-size:.92em}
th,td{border:1px solid #ccc;padding:.25em .6em;text-align:right} th{background:#f3f3f3}
td:first-child,th:first-child{text-align:left}
figure{margin:1em 0} figure img{max-width:100%;border:1px solid #eee}
figcaption{font-size:.88em;color:#555;margin-top:.3em}
.hurt{color:#a40000;font-weight:600} .ok{color:#1f6b2a}
ul.findings li{margin:.2em 0}
.frames{display:flex;flex-wrap:wrap;gap:1em} .frames figure{width:31%;min-width:260px}
.small{font-size:.85em;color:#666}
"""


def esc(v) -> str:
    return html.escape(str(v))


def img_tag(png: bytes, alt: str) -> str:
    return f'<img alt="{esc(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode("ascii")}">'


def _pct(v) -> str:
    return "n/a" if v is None else f"{100 * v:.1f} %"


def _pp(v) -> str:
    return "n/a" if v is None else f"{v:+.2f} pp"


def _finding_li(s: str) -> str:
    cls = "hurt" if "HURT" in s or "hurt" in s.split(":")[0] else ""
    return f'<li class="{cls}">{esc(s)}</li>'


def table_html(columns: Sequence[str], rows: Sequence[Sequence]) -> str:
    head = "".join(f"<th>{esc(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(f"<td>{esc('' if v is None else v)}</td>" for v in row) + "</tr>" for row in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def summary_table(s: dict) -> str:
    a = s["map_accuracy"]
    rows = [
        ["node", _pct(a.get("node")), _pct(a.get("node_g")), _pp(s.get("node_improvement_pp")),
         f"{PAPER['node_improvement_pp']:+.2f} pp"],
        ["supernode (room)", _pct(a.get("supernode")), _pct(a.get("supernode_g")), _pp(s.get("supernode_improvement_pp")),
         f"{PAPER['supernode_improvement_pp']:+.2f} pp"],
    ]
    out = table_html(["level", "MAP accuracy, HMM alone", "MAP accuracy, semantic",
                      "improvement of P(true state)", "paper"], rows)
    t, tb = s.get("ties", {}), s.get("ties_broken", {})
    rows2 = [["ties without semantics", t.get("node"), t.get("supernode")],
             ["ties with semantics", t.get("node_g"), t.get("supernode_g")],
             ["ties broken by semantics", tb.get("node"), tb.get("supernode")]]
    out += table_html(["", "node", "supernode"], rows2)
    sa = s.get("scene_accuracy")
    if sa:
        out += table_html(["scene recognition", "top-1 accuracy", "steps"],
                          [["P0 (global features)", _pct(sa.get("p0")), sa.get("p0_steps")],
                           ["P(ξ | O) (with objects)", _pct(sa.get("posterior")), sa.get("posterior_steps")]])
    c = s.get("convergence") or {}
    if c.get("starts"):
        out += table_html(["start / kidnap at step", "steps to converge (room), HMM alone", "with semantics"],
                          [[st, "never" if a_ is None else a_, "never" if b is None else b]
                           for st, a_, b in zip(c["starts"], c.get("steps", []), c.get("steps_g", []))])
    return out


def render_html(summary: dict, images: Sequence[tuple], experiments: Sequence[dict],
                title: Optional[str] = None) -> str:
    """The page: summary table and findings, Figs. 6-8, frames, experiments."""
    title = title or summary.get("title") or "semloc report"
    parts = [f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{esc(title)}</title>"
             f"<style>{CSS}</style></head><body>", f"<h1>{esc(title)}</h1>",
             f"<p class='small'>{summary.get('steps')} steps, {summary.get('steps_with_truth')} with ground truth, "
             f"{summary.get('lost_steps')} lost. Figures as defined in docs/model.md §10; the paper's are 7.72 pp (nodes) "
             "and 6.18 pp (supernodes) on its own recording.</p>",
             "<h2>Summary</h2>", summary_table(summary),
             "<h3>Findings</h3><ul class='findings'>" + "".join(_finding_li(f) for f in summary.get("findings", [])) + "</ul>"]
    labels = summary.get("labels")
    if labels:
        parts.append("<p class='small'>Scene labels at the end of the run: " +
                     ", ".join(f"{esc(k)} = {esc(v or '?')}" for k, v in labels.items()) + "</p>")
    sections = {"fig6": "Fig. 6 — supernode, scene and semantic supernode probabilities",
                "fig7": "Fig. 7 — node distributions at two steps", "fig8": "Fig. 8 — most probable node over time",
                "truth": "True node and room over time", "frames": "Camera frames with their detections"}
    done = set()
    for sec, _fname, png, cap in images:
        if sec not in done:
            if "frames" in done and sec != "frames":
                parts.append("</div>")
            parts.append(f"<h2>{esc(sections.get(sec, sec))}</h2>")
            if sec == "frames":
                parts.append("<div class='frames'>")
            done.add(sec)
        parts.append(f"<figure>{img_tag(png, cap)}<figcaption>{esc(cap)}</figcaption></figure>")
    if "frames" in done:
        parts.append("</div>")
    if experiments:
        parts.append("<h2>Beyond the paper: experiments</h2>")
        parts.append("<p class='small'>Each experiment averages several seeds (mean ± std over seeds) of "
                     "event-level synthetic runs (semloc.sim.events); `semloc experiment NAME` reproduces it.</p>")
    for e in experiments:
        parts.append(f"<h3 id='exp-{esc(e['name'])}'>{esc(e.get('title') or e['name'])}</h3>")
        if e.get("description"):
            parts.append(f"<p>{esc(e['description'])}</p>")
        if e.get("findings"):
            parts.append("<ul class='findings'>" + "".join(_finding_li(f) for f in e["findings"]) + "</ul>")
        tbl = e.get("table")
        if tbl:
            parts.append(table_html(tbl["columns"], tbl["rows"]))
        if e.get("png"):
            parts.append(f"<figure>{img_tag(e['png'], e.get('title') or e['name'])}</figure>")
        if e.get("seeds"):
            parts.append(f"<p class='small'>seeds: {esc(e['seeds'])}</p>")
    parts.append("</body></html>")
    return "\n".join(parts)
