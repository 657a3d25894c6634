"""A built map against the true one (``semloc map compare``, the tests and the evaluation: one code).

    from semloc.mapping.compare import compare_maps
    r = compare_maps(load_map("built.yaml"), load_map("worlds/uc3m.yaml"))
    r["node_precision"], r["node_recall"], r["rooms_right"], r["edge_recall"], r["edge_spurious"]

The built map (odometry frame) is first aligned rigidly onto the true one (the class-consistent
registration of :mod:`semloc.mapping.register`), then nodes are matched one to one (same class, within
``match_m``, least total distance). docs/mapping.md "Compare" defines every figure.
"""
from __future__ import annotations

import math
import numpy as np

from semloc.core.maps import WorldMap
from semloc.core.model import wrap_angle
from semloc.mapping.builder import MappingError
from semloc.mapping.register import register_points

__all__ = ["MATCH_M", "compare_maps", "format_comparison"]

MATCH_M = 0.5  # m: a built node matches a true node of its class within this distance (issue 12)


def _key(x):
    return str(x)


def compare_maps(built: WorldMap, truth: WorldMap, match_m: float = MATCH_M, align: bool = True,
                 align_gate: float = 1.0, scale: bool = False) -> dict:
    """Scores of ``built`` against ``truth`` (both need node positions). ``align``: register ``built`` onto
    ``truth`` first (a built map is in its tour's odometry frame). ``scale``: also fit a scale (a diagnostic:
    how much of the position error is odometry scale error rather than association)."""
    from scipy.optimize import linear_sum_assignment

    for w, what in ((built, "built map"), (truth, "true map")):
        if not w.has_positions:
            raise MappingError(f"{what} {w.path or w.name or ''}: its nodes have no positions; compare needs them")
    B, T = built.positions(), truth.positions()
    bc = [n.object for n in built.nodes]
    tc = [n.object for n in truth.nodes]
    R, t, inl = np.eye(2), np.zeros(2), None
    if align:
        reg = register_points(list(zip(bc, map(tuple, B))), list(zip(tc, map(tuple, T))), align_gate)
        R, t, inl = reg["R"], reg["t"], reg["inliers"]
        if scale:
            R, t = _similarity(B, T, bc, tc, R, t, align_gate)
    P = B @ R.T + t
    d = np.hypot(P[:, None, 0] - T[None, :, 0], P[:, None, 1] - T[None, :, 1])
    same = np.array([[a == b for b in tc] for a in bc], dtype=bool).reshape(len(bc), len(tc))
    cost = np.where(same & (d <= match_m), d, 1e6)
    rows, cols = linear_sum_assignment(cost)
    match = {}  # built node index -> true node index
    for r, c in zip(rows, cols):
        if cost[r, c] < 1e6:
            match[int(r)] = int(c)
    n_match = len(match)
    inv = {c: r for r, c in match.items()}

    # rooms: a true room is right when one built room holds exactly its object nodes (all matched, nothing
    # else); a door may sit in either room it joins (docs/mapping.md "Door membership").
    t_room = {i: truth.nodes[i].supernode for i in range(truth.N)}
    b_room = {i: built.nodes[i].supernode for i in range(built.N)}
    joins: dict = {}
    for e in truth.edges:
        ia, ib = truth.node_index[e.a], truth.node_index[e.b]
        for x, y in ((ia, ib), (ib, ia)):
            if truth.nodes[x].kind == "door":
                joins.setdefault(x, {t_room[x]}).add(t_room[y])
    room_map = _majority_rooms(built, match, t_room)  # built room -> true room
    rooms = []
    for sid in truth.supernode_ids:
        objs = {i for i in range(truth.N) if t_room[i] == sid and truth.nodes[i].kind != "door"}
        homes = {b_room[inv[i]] for i in objs if i in inv}
        ok = all(i in inv for i in objs) and len(homes) <= 1  # a room of doors only has no object to get wrong
        if ok and homes:
            home = next(iter(homes))
            members = {i for i in range(built.N) if b_room[i] == home and built.nodes[i].kind != "door"}
            ok = {match.get(i) for i in members} == objs
        doors_ok = True
        for i in range(truth.N):
            if truth.nodes[i].kind == "door" and t_room[i] == sid:
                if i not in inv:
                    doors_ok = False
                    continue
                doors_ok &= room_map.get(b_room[inv[i]]) in joins.get(i, {sid})
        rooms.append({"room": sid, "objects_right": ok, "doors_right": doors_ok,
                      "built_room": None if not homes else sorted(map(str, homes))})

    # edges
    t_edges = {}
    for e in truth.edges:
        t_edges[frozenset((truth.node_index[e.a], truth.node_index[e.b]))] = e
    found, spurious, bearing_err = 0, 0, []
    mapped = set()
    for e in built.edges:
        ia, ib = built.node_index[e.a], built.node_index[e.b]
        if ia in match and ib in match:
            key = frozenset((match[ia], match[ib]))
            te = t_edges.get(key)
            if te is not None:
                mapped.add(key)
                if e.bearing is not None and te.bearing is not None:
                    b = e.bearing if truth.node_index[te.a] == match[ia] else e.bearing_back
                    if b is not None:
                        bearing_err.append(abs(float(wrap_angle(b - te.bearing))))
                continue
        spurious += 1
    found = len(mapped)
    found_edges = sorted([sorted((truth.node_ids[x] for x in k), key=str) for k in mapped], key=str)
    out = {
        "built_nodes": built.N, "true_nodes": truth.N, "matched": n_match,
        "node_precision": n_match / built.N if built.N else 0.0,
        "node_recall": n_match / truth.N if truth.N else 0.0,
        "rooms": rooms, "built_rooms": built.M, "true_rooms": truth.M,
        "rooms_right": sum(r["objects_right"] and r["doors_right"] for r in rooms) / len(rooms) if rooms else 0.0,
        "all_rooms_right": all(r["objects_right"] and r["doors_right"] for r in rooms) and built.M == truth.M,
        "built_edges": len(built.edges), "true_edges": len(truth.edges), "edges_found": found,
        "edge_recall": found / len(truth.edges) if truth.edges else 1.0,
        "edge_spurious": spurious / len(built.edges) if built.edges else 0.0,
        "bearing_error_mean": float(np.mean(bearing_err)) if bearing_err else None,
        "position_error_mean": float(np.mean([d[r, c] for r, c in match.items()])) if match else None,
        "alignment": {"yaw": float(math.atan2(R[1, 0], R[0, 0])), "t": [float(t[0]), float(t[1])],
                      "inliers": inl, "scale": float(np.sqrt(abs(np.linalg.det(R))))},
        "match": {_key(built.node_ids[r]): truth.node_ids[c] for r, c in sorted(match.items())},
        "found_edges": found_edges,
        "room_match": {_key(k): v for k, v in room_map.items()},
    }
    return out


def _similarity(B, T, bc, tc, R, t, gate):
    """Refine a rigid alignment to a similarity (Umeyama) on the same-class nearest pairs within ``gate``;
    returns (s·R, t)."""
    P = B @ R.T + t
    d = np.hypot(P[:, None, 0] - T[None, :, 0], P[:, None, 1] - T[None, :, 1])
    d[np.array(bc, dtype=object)[:, None] != np.array(tc, dtype=object)[None, :]] = np.inf
    j = np.argmin(d, axis=1)
    ok = d[np.arange(len(B)), j] <= gate
    if ok.sum() < 3:
        return R, t
    X, Y = B[ok], T[j[ok]]
    mx, my = X.mean(0), Y.mean(0)
    H = (X - mx).T @ (Y - my) / len(X)
    U, S, Vt = np.linalg.svd(H)
    D = np.diag([1.0, np.sign(np.linalg.det(Vt.T @ U.T)) or 1.0])
    Rr = Vt.T @ D @ U.T
    sc = float(np.trace(np.diag(S) @ D) / np.mean(np.sum((X - mx) ** 2, axis=1)))
    A = sc * Rr
    return A, my - A @ mx


def _majority_rooms(built: WorldMap, match: dict, t_room: dict) -> dict:
    """Each built room -> the true room most of its matched nodes lie in (None when none matched)."""
    votes: dict = {}
    for bi, ti in match.items():
        votes.setdefault(built.nodes[bi].supernode, []).append(t_room[ti])
    out = {}
    for sid in built.supernode_ids:
        v = votes.get(sid)
        out[sid] = max(dict.fromkeys(v), key=v.count) if v else None
    return out


def format_comparison(r: dict) -> str:
    lines = [
        f"nodes: {r['matched']} of {r['built_nodes']} built match one of {r['true_nodes']} true "
        f"(precision {r['node_precision']:.3f}, recall {r['node_recall']:.3f}; within {MATCH_M:g} m, same class)",
        f"rooms: {r['built_rooms']} built, {r['true_rooms']} true; right: "
        + ", ".join(f"{x['room']} {'yes' if x['objects_right'] and x['doors_right'] else 'no'}" for x in r["rooms"]),
        f"edges: {r['edges_found']} of {r['true_edges']} true found (recall {r['edge_recall']:.3f}); "
        f"{r['built_edges']} built, spurious {r['edge_spurious']:.3f}",
    ]
    if r.get("position_error_mean") is not None:
        lines.append(f"position error of matched nodes: {r['position_error_mean']:.3f} m (mean, after alignment)")
    if r.get("bearing_error_mean") is not None:
        lines.append(f"bearing error of found edges: {r['bearing_error_mean']:.3f} rad (mean)")
    a = r["alignment"]
    lines.append(f"alignment: yaw {a['yaw']:.3f} rad, t ({a['t'][0]:.2f}, {a['t'][1]:.2f}) m, {a['inliers']} inliers")
    return "\n".join(lines)


def node_map(r: dict) -> dict:
    """{built node id (str): true node id} from a comparison (node identity for localization)."""
    return dict(r["match"])


def room_map(r: dict) -> dict:
    """{built room id (str): true room id or None}: majority of the room's matched nodes."""
    return dict(r["room_match"])


__all__ += ["node_map", "room_map"]
