"""The map-building evaluation of docs/mapping.md "Figures" (``semloc map evaluate``, ``make evaluate-mapping``).

    python -m semloc.mapping.evaluate --out-dir eval-mapping          # held-out seeds 300-319
    python -m semloc.mapping.evaluate --seeds 200-204 --worlds uc3m   # development (tuning) seeds

For every world and seed: simulate a tour (default drift and detector noise), build its map with the
shipped svm detector, compare it with the true map (:func:`semloc.mapping.compare.compare_maps`), then
localize another recording of the same world (the next seed's tour) on the built map and on the true map,
with semantics on; node identity goes through the comparison's matching, rooms through the majority of
their matched nodes. Seeds policy (docs/mapping.md): tune on 200-299, report 300-319 only.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from typing import Optional, Sequence

import numpy as np

from semloc.core.maps import WorldMap, load_map, save_map
from semloc.mapping.builder import WORLD_COUNTS, MappingConfig, MappingError

WORLDS = {"uc3m": ("uc3m", None), "floor0": ("building", "floor0")}  # key: (bundled world, floor)
DURATION = {"uc3m": 600.0, "floor0": 2000.0}  # s: long enough for a covering tour (uc3m 249-324 s, floor 0 1660-1768 s)
HELD_OUT = list(range(300, 320))


def floor_world(world: WorldMap, floor) -> WorldMap:
    """The rooms of one floor of ``world`` as a map of their own (edges leaving the floor dropped; a door
    left joining nothing becomes an ordinary node)."""
    from dataclasses import replace

    sups = [s for s in world.supernodes if s.parent == floor]
    if not sups:
        raise ValueError(f"no supernode has parent {floor!r}")
    keep = {s.id for s in sups}
    nodes = [n for n in world.nodes if n.supernode in keep]
    ids = {n.id for n in nodes}
    edges = [e for e in world.edges if e.a in ids and e.b in ids]
    sup_of = {n.id: n.supernode for n in nodes}
    joins = {x for e in edges if sup_of[e.a] != sup_of[e.b] for x in (e.a, e.b)}
    nodes = [replace(n, kind="object") if n.kind == "door" and n.id not in joins else n for n in nodes]
    return WorldMap(list(world.objects), list(world.scenes), [replace(s, parent=None) for s in sups], nodes, edges,
                    params=world.params, name=f"{world.name or 'world'}-{floor}", frame=world.frame)


def truth_world(key: str, root: Optional[str] = None) -> WorldMap:
    """The true map of evaluation world ``key`` (a bundled world, or one floor of it); ``root``: a repository
    whose ``worlds/`` to read instead of the package's. MappingError names an unknown key."""
    from semloc.data import world_path

    if key not in WORLDS:
        raise MappingError(f"unknown world {key[:40]!r} (known: {', '.join(WORLDS)})")
    name, floor = WORLDS[key]
    w = load_map(os.path.join(root, "worlds", f"{name}.yaml") if root else world_path(name))
    return floor_world(w, floor) if floor else w


def simulate_tour(world: WorldMap, out: str, seed: int, duration: float, fps: float, walk: str = "random") -> str:
    from semloc.sim.record import simulate

    if not os.path.exists(out):
        simulate(world, out, duration=duration, seed=seed, fps=fps, walk=walk)
    return out


def _majority_node(truths: list):
    ids = [t.get("node") for t in truths if t and t.get("node") is not None]
    if not ids:
        return None
    return max(dict.fromkeys(ids), key=ids.count)


def _majority(truths: list, key: str):
    vals = [t.get(key) for t in truths if t and t.get(key) is not None]
    return max(dict.fromkeys(vals), key=vals.count) if vals else None


def localize(path: str, world: WorldMap, node_map: Optional[dict] = None, room_map: Optional[dict] = None,
             models_dir: Optional[str] = None) -> dict:
    """MAP accuracy (semantics on, docs/model.md §10) of replaying ``path`` on ``world``, the recording's truth
    (true map ids) compared through ``node_map`` {world node id (str): true node id} and ``room_map`` {world
    supernode id (str): true supernode id}; identity when None. A step's truth is the majority of its frames'."""
    return localize_on(path, [(world, node_map, room_map)], models_dir)[0]


def localize_on(path: str, maps: Sequence[tuple], models_dir: Optional[str] = None,
                recognized: Optional[Sequence[tuple]] = None) -> list:
    """:func:`localize` of one recording on several maps ``[(world, node_map, room_map), ...]`` in one pass:
    each frame is recognized once (by the first map's pipeline) and localized on every map; maps whose
    vocabulary differs from the first's get their own recognition (the models are loaded once). Returns one
    result per map.

    ``recognized``: the recording's frames already recognized with the first map's vocabulary and these
    models (``semloc demo`` has them from its replay), in order, each ``(t, seq, truth, odom_heading,
    detections, scene, p0)``; the recording is then not read again. Every map must share the first's
    vocabulary then (ValueError otherwise)."""
    from semloc.drivers import recording_driver
    from semloc.pipeline import Pipeline

    same = [w.objects == maps[0][0].objects and w.scenes == maps[0][0].scenes for w, _, _ in maps]
    if recognized is not None and not all(same):
        raise ValueError("localize_on: recognized frames need every map to share the first map's vocabulary")
    first = Pipeline(maps[0][0], models_dir=models_dir, load_models=recognized is None)
    pipes = [first] + [Pipeline(w, recognizer=first.recognizer, load_models=recognized is None)
                       for w, _, _ in maps[1:]]
    truth_of: dict = {}
    steps: list = [[] for _ in maps]  # per map: (MAP node id, MAP supernode id, true node id, true supernode id)

    def keep(k, res):
        if res is None or not res.stepped:
            return
        obs = res.observation
        ts = [truth_of.get(s) for s in range(obs.seq_first, obs.seq_last + 1)]
        steps[k].append((res.pose.node_id, res.pose.supernode_id, _majority_node(ts), _majority(ts, "supernode")))

    def frames():
        """(t, seq, truth, heading, [(detections, scene, p0) per map]) of every frame, in order."""
        if recognized is not None:
            for t, seq, truth, heading, detections, scene, p0 in recognized:
                yield t, seq, truth, heading, [(detections, scene, p0)] * len(pipes)
            return
        with recording_driver(path, rate=0) as drv:
            drv.start()
            for frame in drv:
                truth = frame.truth
                frame.truth = None  # the built map's ids are not the truth's
                shared = first.recognize(frame)
                recs = [shared if same[k] else pipe.recognize(frame) for k, pipe in enumerate(pipes)]
                yield frame.t, frame.seq, truth, frame.odom_heading, [(r.detections, r.scene, r.p0) for r in recs]

    for t, seq, truth, heading, recs in frames():
        truth_of[seq] = truth
        for k, (pipe, (detections, scene, p0)) in enumerate(zip(pipes, recs)):
            keep(k, pipe.localize(detections, scene, heading, t, seq=seq, p0=p0))
    for k, pipe in enumerate(pipes):
        keep(k, pipe.flush())
    return [{**score_steps(st, nm, rm), "detail": [list(map(_plain, x)) for x in st]}
            for st, (_, nm, rm) in zip(steps, maps)]


def _plain(v):
    return v.item() if hasattr(v, "item") else v


def score_steps(steps, node_map: Optional[dict] = None, room_map: Optional[dict] = None) -> dict:
    """MAP node and supernode accuracy of localization steps (map ids) against their truth (true ids),
    through ``node_map``/``room_map`` (identity when None)."""
    node_ok = sup_ok = n_node = n_sup = 0
    for nid, sid, tn, tm in steps:
        got_n = node_map.get(str(nid)) if node_map is not None else nid
        got_m = room_map.get(str(sid)) if room_map is not None else sid
        if tn is not None:
            n_node += 1
            node_ok += str(got_n) == str(tn)
        if tm is not None:
            n_sup += 1
            sup_ok += str(got_m) == str(tm)
    return {"steps": len(steps), "node_accuracy": node_ok / n_node if n_node else None,
            "supernode_accuracy": sup_ok / n_sup if n_sup else None}


def tour_truth(path: str) -> tuple[set, set]:
    """(nodes viewed, edges driven) of a simulated recording from its ground truth: the sequence of nodes
    the robot faced, repeats collapsed (what a perfect builder could know of the world from this tour)."""
    from mcap.reader import make_reader
    from mcap_ros1.decoder import DecoderFactory

    seq = []
    with open(path, "rb") as fh:
        for _, _, _, msg in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/semloc/ground_truth"]):
            t = json.loads(msg.data)
            n = t.get("node")
            if n is not None and (not seq or seq[-1] != n):
                seq.append(n)
    return set(map(str, seq)), {frozenset((str(a), str(b))) for a, b in zip(seq, seq[1:]) if a != b}


def evaluate_one(key: str, seed: int, next_seed: int, work: str, fps: float, duration: Optional[float] = None,
                 config: Optional[MappingConfig] = None, localization: bool = True, root: Optional[str] = None,
                 walk: str = "cover", models_dir: Optional[str] = None,
                 map_models_dir: Optional[str] = None) -> dict:
    """One seed of ``key``: simulate its tour, build, compare, and localize the next seed's recording on the
    built and the true map. ``models_dir``: the recognizers used to build and to localize (None: shipped);
    ``map_models_dir``: the recognizers used to build only (None: ``models_dir``'s)."""
    from semloc.mapping.compare import compare_maps
    from semloc.mapping.tour import build_map

    truth = truth_world(key, root)
    dur = duration or DURATION[key]
    os.makedirs(work, exist_ok=True)
    tp = os.path.join(work, f"{key}-truth.yaml")
    save_map(truth, tp)
    # the map-building tour covers the building (a teleoperator mapping it visits every object); the
    # localization recording stays a random walk
    tour = simulate_tour(truth, os.path.join(work, f"{key}-{seed}-{walk}.mcap"), seed, dur, fps, walk)
    t0 = time.perf_counter()
    built, summary = build_map([tour], truth.objects, truth.scenes, models_dir=map_models_dir or models_dir,
                               config=config, name=f"{key}-{seed}")
    secs = time.perf_counter() - t0
    save_map(built, os.path.join(work, f"{key}-{seed}-built.yaml"))
    r = compare_maps(built, truth)
    out = {"world": key, "seed": seed, "walk": walk, "build_s": secs, "frames": summary["frames"],
           **{k: summary[k] for k in WORLD_COUNTS},
           **{k: r[k] for k in ("node_precision", "node_recall", "rooms_right", "all_rooms_right", "edge_recall",
                                "edge_spurious", "built_nodes", "true_nodes", "built_edges", "true_edges",
                                "built_rooms", "true_rooms", "position_error_mean", "bearing_error_mean")}}
    rs = compare_maps(built, truth, scale=True)  # diagnostic: with the odometry's scale error taken out
    out.update(node_precision_scaled=rs["node_precision"], node_recall_scaled=rs["node_recall"],
               edge_recall_scaled=rs["edge_recall"], odometry_scale=1.0 / rs["alignment"]["scale"])
    out.update(_room_aligned(built, truth))
    out.update(_drift_floor_figures(tour, truth, config))
    seen, driven = tour_truth(tour)
    matched = {str(x) for x in r["match"].values()}
    found = {frozenset(map(str, e)) for e in r["found_edges"]}
    true_edges = {frozenset((str(e.a), str(e.b))) for e in truth.edges}
    driven &= true_edges
    out.update(nodes_viewed=len(seen), edges_driven=len(driven),
               node_recall_viewed=len(matched & seen) / len(seen) if seen else None,
               edge_recall_driven=len(found & driven) / len(driven) if driven else None)
    if localization:
        rec = simulate_tour(truth, os.path.join(work, f"{key}-{next_seed}.mcap"), next_seed, dur, fps)
        on_truth, on_built = localize_on(rec, [(truth, None, None), (built, r["match"], r["room_match"])],
                                         models_dir)
        rr = compare_maps(built, truth, per_room=True)  # diagnostic: identity through the per-room matching
        out.update(loc_seed=next_seed, loc_truth=on_truth, loc_built=on_built,
                   loc_built_rooms=score_steps(on_built["detail"], rr["match"], rr["room_match"]))
    return out


def drift_floor(path: str, truth: WorldMap, config: Optional[MappingConfig] = None) -> dict:
    """What odometry drift alone leaves of a tour's map (a diagnostic: the best any builder could do with
    this tour and this odometry): perfect perception and association, taken from the simulated recording's
    ground truth (each run of frames facing one node is a stop observing that node exactly where it is,
    from the true pose), with the recorded odometry divided by its scale error (known exactly here: odometry
    distance over true distance; the builder estimates it from depth, §16 "Odometry scale"); then the pose
    graph of docs/model.md §16, without wall headings (the ground truth's stops carry no depth image; the
    builder's walls can do better than this "floor" where a tour does not come back). Returns the
    share of nodes within 0.5 m of their true place after one rigid alignment (as ``compare``), the median
    error, the same per room (each room aligned on its own), and the same without the pose graph."""
    from semloc.drivers import recording_driver
    from semloc.mapping.posegraph import Stop, corrected, rescaled, solve
    from semloc.mapping.register import fit_rigid

    cfg = config or MappingConfig()
    pos = {n.id: np.array(n.position, dtype=float) for n in truth.nodes}
    cls = {n.id: n.object for n in truth.nodes}
    room = {n.id: n.supernode for n in truth.nodes}
    runs: list = []  # [node, [(t, true pose, odometry pose, travelled)]]
    travelled, last = 0.0, None
    true_travelled, true_last = 0.0, None
    with recording_driver(path, rate=0) as drv:
        drv.start()
        for f in drv:
            if f.odom_xy is None or f.odom_heading is None:
                continue
            if last is not None:
                travelled += float(np.hypot(f.odom_xy[0] - last[0], f.odom_xy[1] - last[1]))
            last = f.odom_xy
            tr = f.truth or {}
            n, tp = tr.get("node"), tr.get("pose")
            if tp is not None:
                if true_last is not None:
                    true_travelled += float(np.hypot(tp[0] - true_last[0], tp[1] - true_last[1]))
                true_last = tp
            if n is None or tp is None or n not in pos:
                continue
            item = (f.t, tuple(tp[:3]), (f.odom_xy[0], f.odom_xy[1], f.odom_heading), travelled)
            if runs and runs[-1][0] == n and f.t - runs[-1][1][-1][0] < 1.0:
                runs[-1][1].append(item)
            else:
                runs.append([n, [item]])
    stops, assoc = [], []
    for n, items in runs:
        t, tp, op, d = items[len(items) // 2]
        # the object seen exactly from the true pose, placed with the odometry pose
        obs = corrected([Stop(cls[n], tp, tuple(pos[n]), t, d)], np.array([op]))[0]
        stops.append(Stop(cls[n], op, (float(obs[0]), float(obs[1])), t, d))
        assoc.append(n)
    if len(set(assoc)) < 3:
        raise MappingError(f"{path}: fewer than 3 nodes faced: no drift floor")
    scale = travelled / true_travelled if true_travelled > 0 else 1.0
    stops = rescaled(stops, {0: scale})
    P, L = solve(stops, assoc, heading_rw=cfg.odom_heading_rw, scale_err=cfg.odom_scale_err,
                 obs_sigma=cfg.obs_sigma)
    raw = {k: np.mean([s.obs for s, a in zip(stops, assoc) if a == k], axis=0) for k in set(assoc)}

    def score(est: dict) -> dict:
        ks = sorted(est, key=str)
        X, Y = np.array([est[k] for k in ks]), np.array([pos[k] for k in ks])
        R, t = fit_rigid(X, Y)
        e = np.linalg.norm(X @ R.T + t - Y, axis=1)
        per = []
        for r in {room[k] for k in ks}:
            idx = [i for i, k in enumerate(ks) if room[k] == r]
            R2, t2 = fit_rigid(X[idx], Y[idx])  # one node: a translation, no error
            per += list(np.linalg.norm(X[idx] @ R2.T + t2 - Y[idx], axis=1))
        return {"within_0.5": float(np.mean(e <= 0.5)), "median_m": float(np.median(e)),
                "within_0.5_rooms": float(np.mean(np.array(per) <= 0.5))}

    return {"nodes": len(set(assoc)), "stops": len(stops), "odometry_scale": scale, "pose_graph": score(L),
            "odometry": score(raw)}


def parse_seeds(text: str) -> list:
    """``300-304,310`` -> [300, ..., 304, 310]; MappingError naming a bad part."""
    out = []
    for part in text.split(","):
        try:
            if "-" in part.strip()[1:]:
                a, b = part.strip().split("-", 1)
                out += list(range(int(a), int(b) + 1))
            elif part.strip():
                out.append(int(part))
        except ValueError:
            raise MappingError(f"--seeds {text[:60]!r}: {part[:30]!r} is not a seed or a range A-B") from None
    if not out:
        raise MappingError(f"--seeds {text[:60]!r}: no seed")
    return out


def add_arguments(p):
    p.add_argument("--worlds", default="uc3m,floor0", help="worlds: uc3m, floor0 (building.yaml's floor 0)")
    p.add_argument("--seeds", default="300-319", help="tour seeds (default: the held-out 300-319); each is "
                                                       "localized on by the next one's recording")
    p.add_argument("--fps", type=float, default=5.0, help="simulated frame rate (default 5)")
    p.add_argument("--duration", type=float, help="tour length in s (default per world: uc3m 600, floor0 2000)")
    p.add_argument("--out-dir", default="eval-mapping", help="recordings, built maps and results.json")
    p.add_argument("--walk", default="cover", choices=("cover", "random"),
                   help="the map-building tours' walk (default cover: every object visited; the localization "
                        "recording is always a random walk)")
    p.add_argument("--no-localization", action="store_true", help="only build and compare")
    p.add_argument("--models", metavar="DIR", help="the recognizers' models directory used to build the maps and "
                   "to localize (default: the shipped models; e.g. one written by semloc train)")
    p.add_argument("--map-models", metavar="DIR", help="a models directory used to build the maps only "
                   "(default: --models'); the localization keeps --models")
    p.add_argument("--setting", action="append", metavar="NAME=VALUE", help="mapping setting")
    p.add_argument("--drift-floor", nargs="+", metavar="TOUR.mcap",
                   help="only print what odometry drift alone leaves of these simulated tours' maps (perfect "
                        "perception and association from the ground truth; one world, --worlds)")
    p.add_argument("--from-results", nargs="+", metavar="RESULTS.json",
                   help="only summarize the rows of earlier runs (e.g. seeds run in parallel)")


def summarize(rows: Sequence[dict]) -> dict:
    """Mean, min and max over seeds of every figure, per world."""
    out: dict = {}
    for key in sorted({r["world"] for r in rows}):
        rs = [r for r in rows if r["world"] == key]
        fig: dict = {"seeds": [r["seed"] for r in rs]}
        for name in ("node_precision", "node_recall", "rooms_right", "edge_recall", "edge_spurious",
                     "position_error_mean", "node_recall_viewed", "edge_recall_driven", "node_precision_scaled",
                     "node_recall_scaled", "edge_recall_scaled", "odometry_scale", "node_precision_rooms",
                     "node_recall_rooms", "edge_recall_rooms", "edge_spurious_rooms", "drift_floor",
                     "drift_floor_rooms", "drift_floor_odometry"):
            v = [r[name] for r in rs if r.get(name) is not None]
            fig[name] = {"mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v))} if v else None
        fig["all_rooms_right"] = sum(bool(r["all_rooms_right"]) for r in rs)
        fig["all_rooms_right_rooms"] = sum(bool(r.get("all_rooms_right_rooms")) for r in rs)
        for lv in ("node_accuracy", "supernode_accuracy"):
            d = [100 * (r["loc_built"][lv] - r["loc_truth"][lv]) for r in rs
                 if "loc_built" in r and r["loc_built"][lv] is not None and r["loc_truth"][lv] is not None]
            t = [100 * r["loc_truth"][lv] for r in rs if "loc_truth" in r and r["loc_truth"][lv] is not None]
            b = [100 * r["loc_built"][lv] for r in rs if "loc_built" in r and r["loc_built"][lv] is not None]
            fig[lv] = ({"truth_mean": float(np.mean(t)), "built_mean": float(np.mean(b)),
                        "diff_mean_pp": float(np.mean(d)), "diff_min_pp": float(np.min(d)),
                        "diff_max_pp": float(np.max(d))} if d else None)
        out[key] = fig
    return out


def format_summary(s: dict) -> str:
    lines = ["| world | seeds | node precision | node recall (of viewed) | all rooms right | edge recall (of driven) | "
             "spurious edges | node MAP % true map → built (diff pp; range) | supernode MAP % true map → built |",
             "|---|---|---|---|---|---|---|---|---|"]

    def mm(f, pct=False):
        if f is None:
            return "—"
        k = 100 if pct else 1
        return f"{k * f['mean']:.3f} [{k * f['min']:.3f}, {k * f['max']:.3f}]"

    def loc(f):
        if f is None:
            return "—"
        return (f"{f['truth_mean']:.1f} → {f['built_mean']:.1f} ({f['diff_mean_pp']:+.1f}; "
                f"[{f['diff_min_pp']:+.1f}, {f['diff_max_pp']:+.1f}])")

    for key, f in s.items():
        seeds = f["seeds"]
        span = (f"{seeds[0]}–{seeds[-1]}" if seeds == list(range(seeds[0], seeds[-1] + 1))
                else ", ".join(map(str, seeds)))
        lines.append(f"| {key} | {span} ({len(seeds)}) | {mm(f['node_precision'])} | "
                     f"{mm(f['node_recall'])} ({mm(f['node_recall_viewed'])}) | {f['all_rooms_right']}/{len(seeds)} | "
                     f"{mm(f['edge_recall'])} ({mm(f['edge_recall_driven'])}) | "
                     f"{mm(f['edge_spurious'])} | {loc(f['node_accuracy'])} | {loc(f['supernode_accuracy'])} |")
    lines.append("")
    lines.append("| world | each room aligned: node precision | node recall | all rooms right | edge recall | "
                 "spurious edges |")
    lines.append("|---|---|---|---|---|---|")
    for key, f in s.items():
        lines.append(f"| {key} | {mm(f.get('node_precision_rooms'))} | {mm(f.get('node_recall_rooms'))} | "
                     f"{f.get('all_rooms_right_rooms')}/{len(f['seeds'])} | {mm(f.get('edge_recall_rooms'))} | "
                     f"{mm(f.get('edge_spurious_rooms'))} |")
    lines.append("")
    lines.append("| world | node precision, scale fitted | node recall, scale fitted | edge recall, scale fitted | "
                 "scale left in the built map | position error of matches (m) | drift floor: nodes within 0.5 m (pose "
                 "graph without wall headings; each room aligned; odometry alone) |")
    lines.append("|---|---|---|---|---|---|---|")
    for key, f in s.items():
        lines.append(f"| {key} | {mm(f.get('node_precision_scaled'))} | {mm(f.get('node_recall_scaled'))} | "
                     f"{mm(f.get('edge_recall_scaled'))} | {mm(f.get('odometry_scale'))} | "
                     f"{mm(f.get('position_error_mean'))} | {mm(f.get('drift_floor'))}; "
                     f"{mm(f.get('drift_floor_rooms'))}; {mm(f.get('drift_floor_odometry'))} |")
    return "\n".join(lines)


def format_seeds(rows: Sequence[dict]) -> str:
    """The per-seed table of docs/mapping.md "Figures" (one row per world and seed, in the rows' order)."""
    def f2(v):
        return "—" if v is None else f"{v:.2f}"

    def yes(v):
        return "—" if v is None else ("yes" if v else "no")

    def acc(r, lv):
        t, b = (r.get("loc_truth") or {}).get(lv), (r.get("loc_built") or {}).get(lv)
        return "—" if t is None or b is None else f"{100 * t:.1f} → {100 * b:.1f}"

    lines = ["| world | seed | nodes built/true | precision | recall | all rooms right | edge recall | spurious | "
             "node MAP % true → built | room MAP % true → built | each room aligned: precision / recall / rooms "
             "right | drift floor (pose graph without walls / odometry) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['world']} | {r['seed']} | {r.get('built_nodes', '—')}/{r.get('true_nodes', '—')} | "
                     f"{f2(r.get('node_precision'))} | {f2(r.get('node_recall'))} | {yes(r.get('all_rooms_right'))} | "
                     f"{f2(r.get('edge_recall'))} | {f2(r.get('edge_spurious'))} | {acc(r, 'node_accuracy')} | "
                     f"{acc(r, 'supernode_accuracy')} | {f2(r.get('node_precision_rooms'))} / "
                     f"{f2(r.get('node_recall_rooms'))} / {yes(r.get('all_rooms_right_rooms'))} | "
                     f"{f2(r.get('drift_floor'))} / {f2(r.get('drift_floor_odometry'))} |")
    return "\n".join(lines)


def _room_aligned(built, truth) -> dict:
    """The per-room diagnostic of compare_maps (each built room aligned on its own)."""
    from semloc.mapping.compare import compare_maps

    rr = compare_maps(built, truth, per_room=True)
    return {"node_precision_rooms": rr["node_precision"], "node_recall_rooms": rr["node_recall"],
            "edge_recall_rooms": rr["edge_recall"], "edge_spurious_rooms": rr["edge_spurious"],
            "all_rooms_right_rooms": rr["all_rooms_right"]}


def _drift_floor_figures(tour: str, truth: WorldMap, config: Optional[MappingConfig]) -> dict:
    d = drift_floor(tour, truth, config)
    return {"drift_floor": d["pose_graph"]["within_0.5"], "drift_floor_rooms": d["pose_graph"]["within_0.5_rooms"],
            "drift_floor_odometry": d["odometry"]["within_0.5"]}


def _from_results(paths) -> tuple:
    """(rows, sources) of earlier runs' results.json (or progress logs); ``sources`` lists each results file's
    ``source`` (the commit it was measured at, :func:`semloc.util.source_version`) where it has one."""
    from semloc.mapping.compare import compare_maps

    rows, sources = [], []
    for p in paths:
        with open(p) as fh:
            text = fh.read()
        try:
            doc = json.loads(text)
            found = doc["rows"]
            if isinstance(doc.get("source"), dict):
                sources.append({"results": os.fspath(p), **doc["source"]})
        except (ValueError, KeyError, TypeError):  # the progress log of a run (one row per line on stderr)
            found = [json.loads(line) for line in text.splitlines() if line.startswith("{")]
        if not found:
            raise ValueError(f"{p}: no result rows")
        d = os.path.splitext(p)[0] if os.path.isdir(os.path.splitext(p)[0]) else os.path.dirname(p)
        for r in found:
            if "node_recall_rooms" not in r:  # older rows: the diagnostics from the saved built map
                bw = load_map(os.path.join(d, f"{r['world']}-{r['seed']}-built.yaml"))
                tw = load_map(os.path.join(d, f"{r['world']}-truth.yaml"))
                rs = compare_maps(bw, tw, scale=True)
                r.update(_room_aligned(bw, tw))
                r.update(node_precision_scaled=rs["node_precision"], node_recall_scaled=rs["node_recall"],
                         edge_recall_scaled=rs["edge_recall"], odometry_scale=1.0 / rs["alignment"]["scale"])
            tour = os.path.join(d, f"{r['world']}-{r['seed']}-{r.get('walk', 'cover')}.mcap")
            if "drift_floor" not in r and os.path.exists(tour):  # older rows: from the tour kept beside them
                r.update(_drift_floor_figures(tour, load_map(os.path.join(d, f"{r['world']}-truth.yaml")), None))
            rows.append(r)
    return rows, sources


def run(args) -> int:
    import semloc
    from semloc.cli.common import parse_param_overrides
    from semloc.util import atomic_write, source_line, source_version

    worlds = [w.strip() for w in args.worlds.split(",") if w.strip()]
    for w in worlds:
        if w not in WORLDS:
            raise MappingError(f"--worlds: unknown world {w[:40]!r} (known: {', '.join(WORLDS)})")
    if not worlds:
        raise MappingError("--worlds: no world")
    cfg = MappingConfig().updated(parse_param_overrides(args.setting, MappingConfig, "--setting"))
    if args.drift_floor:
        truth = truth_world(worlds[0])
        for path in args.drift_floor:
            print(json.dumps({"tour": os.path.basename(path), **drift_floor(path, truth, cfg)}), flush=True)
        return 0
    from semloc.util import OutputError, check_output_dir

    try:  # a file in its place or a read-only parent: refused before minutes of simulation
        check_output_dir(args.out_dir, "--out-dir", create=False)
    except OutputError as exc:
        raise MappingError(str(exc)) from None
    if args.from_results:
        for p in args.from_results:
            if not os.path.isfile(p) or not os.access(p, os.R_OK):
                why = "no such file" if not os.path.exists(p) else "not a readable file"
                raise MappingError(f"--from-results {p}: {why}")
        try:
            rows, sources = _from_results(args.from_results)
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise MappingError(f"--from-results: not the results of semloc map evaluate "
                               f"({type(exc).__name__}: {str(exc)[:100]})") from None
        summary = summarize(rows)
        atomic_write(os.path.join(args.out_dir, "summary.json"),
                     json.dumps({"rows": rows, "summary": summary, "sources": sources}, indent=1, default=str),
                     make_dirs=True)
        commits = sorted({x["commit"][:7] + ("+" if x.get("dirty") else "") for x in sources if x.get("commit")})
        if commits:
            print(f"Measured at commit(s) {', '.join(commits)} ('+': with uncommitted changes).\n")
        print(format_summary(summary))
        print("\nPer seed:\n\n" + format_seeds(rows))
        return 0
    seeds = parse_seeds(args.seeds)
    from semloc.perception.recognizer import Recognizer

    # a bad directory fails here, before minutes of simulation
    models, map_models = (Recognizer.load(d).path if d else None for d in (args.models, args.map_models))
    rows = []
    os.makedirs(args.out_dir, exist_ok=True)
    source = source_version(os.path.dirname(semloc.__file__))
    for key in worlds:
        for k, s in enumerate(seeds):
            nxt = seeds[(k + 1) % len(seeds)]
            r = evaluate_one(key, s, nxt, args.out_dir, args.fps, args.duration, cfg,
                             localization=not args.no_localization, models_dir=models,
                             map_models_dir=map_models)
            rows.append(r)
            print(json.dumps(r, default=str), file=sys.stderr, flush=True)
    summary = summarize(rows)
    atomic_write(os.path.join(args.out_dir, "results.json"),
                 json.dumps({"rows": rows, "summary": summary, "config": cfg.as_dict(), "source": source,
                             "models": models or "shipped", "map_models": map_models or models or "shipped"},
                            indent=1, default=str))
    print(source_line(source) + "\n")
    if models:
        print(f"Models: {models}\n")
    if map_models:
        print(f"Models the maps were built with: {map_models}\n")
    print(format_summary(summary))
    print("\nPer seed:\n\n" + format_seeds(rows))
    return 0


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m semloc.mapping.evaluate", description=__doc__.splitlines()[0])
    add_arguments(p)
    args = p.parse_args(argv)
    from semloc.cli import CLIError
    from semloc.core.params import ParamError
    from semloc.perception.model_io import ModelError

    try:
        return run(args)
    except (MappingError, ParamError, CLIError, ModelError) as exc:  # one line, exit 2, as `semloc map evaluate`
        print(f"{p.prog}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
