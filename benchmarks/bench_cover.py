"""How long a covering tour (`semloc simulate --walk cover`) takes, in simulated seconds.

For each world and seed: the time until every node has been viewed and every
edge driven (past the middle of a transit along it), from the walk's
schedule (`geometric_schedule` at 10 Hz, no rendering). ``floor0`` is
worlds/building.yaml cut to floor0's rooms, their nodes and the edges between
them (doors left joining nothing dropped). The figures in docs/simulate.md
("Covering tour") come from this script.

    .venv/bin/python benchmarks/bench_cover.py [--walk cover] [--seeds 200 201 202 203 204]
"""
from __future__ import annotations

import argparse

import numpy as np
import yaml

from semloc.core.maps import load_map, parse_map
from semloc.sim.layout import Layout
from semloc.sim.motion import geometric_schedule, transit_estimate
from semloc.sim.record import GEOMETRIC_VIEW_S
from semloc.sim.walk import neighbours, teleop_walk


def floor_of(path: str, floor: str):
    d = yaml.safe_load(open(path, encoding="utf-8"))
    rooms = {s["id"] for s in d["supernodes"] if s.get("parent") == floor}
    d["supernodes"] = [s for s in d["supernodes"] if s["id"] in rooms]
    parent = {g["id"]: g.get("parent") for g in d.get("groups", [])}
    up, g = set(), floor
    while g is not None:  # the floor and the groups above it
        up.add(g)
        g = parent.get(g)
    d["groups"] = [g for g in d.get("groups", []) if g["id"] in up]
    nodes = [n for n in d["nodes"] if n["supernode"] in rooms]
    room_of = {n["id"]: n["supernode"] for n in nodes}
    edges = [e for e in d["edges"] if e["from"] in room_of and e["to"] in room_of]

    def joins(n):
        return any((e["from"] == n["id"] and room_of[e["to"]] != n["supernode"]) or
                   (e["to"] == n["id"] and room_of[e["from"]] != n["supernode"]) for e in edges)

    keep = {n["id"] for n in nodes if n.get("kind") != "door" or joins(n)}
    d["nodes"] = [n for n in nodes if n["id"] in keep]
    d["edges"] = [e for e in edges if e["from"] in keep and e["to"] in keep]
    return parse_map(d, source=f"{path}:{floor}")


def cover_times(world, seed: int, walk: str, duration: float):
    lay = Layout.from_world(world)
    rng = np.random.default_rng([seed, 1])  # as simulate() seeds it
    segs = teleop_walk(world, duration + 30.0, rng, view_s=GEOMETRIC_VIEW_S, transit_time=transit_estimate(lay),
                       walk=walk)
    frames = geometric_schedule(world, lay, segs, 10.0, rng, n_frames=int(duration * 10))
    edges = {frozenset((a, b)) for a, bs in enumerate(neighbours(world)) for b in bs if a != b}
    seen, driven, t_nodes, t_edges = set(), set(), None, None
    for f in frames:
        if f.node is not None:
            seen.add(f.node)
        s = segs[f.segment]
        if s.kind == "transit" and f.at_node == s.next_node:
            driven.add(frozenset((s.node, s.next_node)))
        if t_nodes is None and len(seen) == world.N:
            t_nodes = f.t
        if t_edges is None and driven >= edges:
            t_edges = f.t
    return len(seen), world.N, len(driven & edges), len(edges), t_nodes, t_edges


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--walk", choices=["random", "cover"], default="cover")
    ap.add_argument("--seeds", type=int, nargs="+", default=[200, 201, 202, 203, 204])
    ap.add_argument("--worlds", nargs="+", default=["uc3m", "floor0", "building"])
    a = ap.parse_args()
    worlds = {"uc3m": (lambda: load_map("worlds/uc3m.yaml"), 600.0),
              "floor0": (lambda: floor_of("worlds/building.yaml", "floor0"), 2400.0),
              "building": (lambda: load_map("worlds/building.yaml"), 5000.0)}
    fmt = lambda t: "-" if t is None else f"{t:.1f} s"  # noqa: E731
    for name in a.worlds:
        make, duration = worlds[name]
        world = make()
        for seed in a.seeds:
            v, n, d, e, tn, te = cover_times(world, seed, a.walk, duration)
            print(f"{name:9s} {a.walk} seed {seed}: viewed {v}/{n} nodes ({fmt(tn)}), drove {d}/{e} edges "
                  f"({fmt(te)}) in {duration:g} s", flush=True)


if __name__ == "__main__":
    main()
