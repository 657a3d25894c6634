"""A built map beside the true one, for the demo's report (``semloc demo``, stage 3).

:func:`tour_section` simulates a teleoperated tour of a world, builds its map with the shipped recognizer
(:func:`semloc.mapping.tour.build_map`), compares it with the world (:func:`semloc.mapping.compare.compare_maps`),
localizes another recording on both maps with semantics on (node identity through the comparison's matching,
rooms through the majority of their matched nodes, as docs/mapping.md's figures) and returns the result in the
shape of an experiment (name, title, description, table, findings, png), which :func:`semloc.report.write_report`
renders. Nothing here is tuned on the demo: the tour seed is a map-building held-out seed (300-319).
"""
from __future__ import annotations

import os
from typing import Callable, Optional

from semloc.core.maps import WorldMap, save_map

__all__ = ["summary_lines", "tour_section"]


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def tour_section(world: WorldMap, work_dir: str, recording: str, tour_seed: int = 307, duration: float = 600.0,
                 fps: float = 5.0, models_dir: Optional[str] = None, progress: Optional[Callable] = None,
                 recognized: Optional[list] = None) -> dict:
    """Build a map from a simulated covering tour (``semloc simulate --walk cover``: a teleoperator mapping
    a building visits every object; ``tour_seed``, ``duration`` s at ``fps``) of ``world``, compare it
    with ``world`` and localize ``recording`` on both. Writes ``built_map.yaml`` into ``work_dir``; the tour's
    recording is deleted. Returns the experiment-shaped dict (with ``figures`` holding the numbers).
    ``recognized``: ``recording``'s frames already recognized (:func:`semloc.mapping.evaluate.localize_on`),
    so that it is not decoded and recognized a second time."""
    from semloc.mapping.compare import compare_maps
    from semloc.mapping.evaluate import localize_on
    from semloc.mapping.show import maps_figure
    from semloc.mapping.tour import build_map
    from semloc.report.figures import png_bytes
    from semloc.sim.record import simulate

    os.makedirs(work_dir, exist_ok=True)
    tour = os.path.join(work_dir, f".tour{tour_seed}.mcap")
    try:
        simulate(world, tour, duration=duration, seed=tour_seed, fps=fps, progress=progress, walk="cover")
        built, summary = build_map([tour], world.objects, world.scenes, models_dir=models_dir,
                                   name=f"built from tour {tour_seed}")
    finally:
        if os.path.exists(tour):
            os.unlink(tour)
    save_map(built, os.path.join(work_dir, "built_map.yaml"))
    r = compare_maps(built, world)
    on_truth, on_built = localize_on(recording, [(world, None, None), (built, r["match"], r["room_match"])],
                                     models_dir, recognized=recognized)
    figs = {k: r[k] for k in ("node_precision", "node_recall", "all_rooms_right", "edge_recall", "edge_spurious",
                              "built_nodes", "true_nodes", "built_edges", "true_edges", "built_rooms", "true_rooms")}
    figs.update(tour_seed=tour_seed, tour_seconds=duration, views=summary.get("views"),
                localization_truth={k: on_truth[k] for k in ("steps", "node_accuracy", "supernode_accuracy")},
                localization_built={k: on_built[k] for k in ("steps", "node_accuracy", "supernode_accuracy")})
    rows = [["nodes (built / true)", f"{r['built_nodes']} / {r['true_nodes']}", ""],
            ["node precision / recall (same class within 0.5 m)",
             f"{r['node_precision']:.2f} / {r['node_recall']:.2f}", ""],
            ["rooms (built / true), every room's nodes right", f"{r['built_rooms']} / {r['true_rooms']}",
             "yes" if r["all_rooms_right"] else "no"],
            ["edges found / spurious", f"{r['edge_recall']:.2f} / {r['edge_spurious']:.2f}", ""],
            ["node MAP accuracy, true map → built map", _pct(on_truth["node_accuracy"]),
             _pct(on_built["node_accuracy"])],
            ["room MAP accuracy, true map → built map", _pct(on_truth["supernode_accuracy"]),
             _pct(on_built["supernode_accuracy"])]]
    findings = []
    dn = None if None in (on_built["node_accuracy"], on_truth["node_accuracy"]) else \
        100 * (on_built["node_accuracy"] - on_truth["node_accuracy"])
    dm = None if None in (on_built["supernode_accuracy"], on_truth["supernode_accuracy"]) else \
        100 * (on_built["supernode_accuracy"] - on_truth["supernode_accuracy"])
    if dn is not None and dm is not None:
        ok = dm >= -2.0 and dn >= -5.0
        findings.append(f"localizing the demo's recording on the built map: node MAP accuracy {dn:+.1f} points, "
                        f"room {dm:+.1f} points against the hand-made map "
                        + ("(within the 5 / 2 points asked)" if ok else "(NOT within the 5 / 2 points asked)"))
    if r["node_precision"] < 0.95 or r["node_recall"] < 0.95:
        findings.append(f"the built map misses or invents objects (precision {r['node_precision']:.2f}, "
                        f"recall {r['node_recall']:.2f}; the goal is 0.95)")
    return {"name": "mapping", "title": "A map built from a teleoperated tour, beside the true one",
            "description": f"semloc map build on a simulated {duration:.0f} s covering tour (seed {tour_seed}, {fps:g} fps, "
                           "shipped detector, default drift), compared with the world by semloc map compare; "
                           "then the demo's recording localized on both maps, semantics on",
            "figures": figs, "table": {"columns": ["figure", "value", ""], "rows": rows}, "findings": findings,
            "png": png_bytes(maps_figure(built, world, r))}


def summary_lines(f: dict) -> list:
    """The two lines ``semloc demo`` prints for a :func:`tour_section`'s ``figures``."""
    lt, lb = f["localization_truth"], f["localization_built"]
    return [f"map built from a {f['tour_seconds']:.0f} s tour (seed {f['tour_seed']}): {f['built_nodes']} nodes "
            f"(true {f['true_nodes']}), precision {f['node_precision']:.2f}, recall {f['node_recall']:.2f}, "
            f"edges found {f['edge_recall']:.2f}, spurious {f['edge_spurious']:.2f}, rooms right: "
            f"{'yes' if f['all_rooms_right'] else 'no'}",
            f"localized on the true / built map: node MAP {_pct(lt['node_accuracy'])} / {_pct(lb['node_accuracy'])}, "
            f"room MAP {_pct(lt['supernode_accuracy'])} / {_pct(lb['supernode_accuracy'])}"]
