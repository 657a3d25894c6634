#!/usr/bin/env python3
"""Regenerate the bundled worlds in worlds/ (deterministic).

    .venv/bin/python scripts/make_worlds.py

uc3m.yaml      the paper's environment (Fig. 1): laboratory, garage and
               classroom, 20 nodes, two doors.
building.yaml  a two-floor building of 32 rooms in which scene types repeat
               (offices, laboratories, classrooms, ...), with floors as level 2.
"""
import math
import os
import random
import sys

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "src"))
from semloc.core.maps import Edge, Group, Node, Supernode, WorldMap, save_map  # noqa: E402

OUT = os.path.join(os.path.dirname(__file__), "..", "worlds")


def wrap(a):
    return round(math.pi - math.fmod(math.pi - a + 8 * math.pi, 2 * math.pi), 3)


def bearing_edges(nodes, pairs):
    h = {n.id: n.heading for n in nodes}
    return [Edge(a, b, wrap(h[b] - h[a]), wrap(h[a] - h[b])) for a, b in pairs]


def uc3m():
    objects = ["door", "chair", "table", "monitor", "cabinet", "shelf", "bicycle", "whiteboard"]
    scenes = ["laboratory", "garage", "classroom"]
    sups = [Supernode("laboratory"), Supernode("garage"), Supernode("classroom")]
    # (id, supernode, object, heading): the robot's heading when it faces the object.
    spec = [
        (0, "laboratory", "chair", 0.0), (1, "laboratory", "table", 0.6), (2, "laboratory", "monitor", 1.2),
        (3, "laboratory", "cabinet", 1.9), (4, "laboratory", "chair", 2.6), (5, "laboratory", "table", -2.8),
        (6, "laboratory", "monitor", -2.1), (7, "laboratory", "door", -1.5),
        (8, "garage", "shelf", -1.0), (9, "garage", "bicycle", -0.3), (10, "garage", "cabinet", 0.5),
        (11, "garage", "shelf", 1.3), (12, "garage", "bicycle", 2.2),
        (13, "classroom", "door", 3.0), (14, "classroom", "chair", -2.6), (15, "classroom", "table", -1.9),
        (16, "classroom", "whiteboard", -1.2), (17, "classroom", "chair", -0.5), (18, "classroom", "table", 0.3),
        (19, "classroom", "monitor", 1.0),
    ]
    nodes = [Node(i, s, o, "door" if o == "door" else "object", h) for i, s, o, h in spec]
    pairs = [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5), (5, 6), (6, 7), (0, 6), (1, 5),  # laboratory
             (7, 8),  # door 1: laboratory -> garage
             (8, 9), (9, 10), (10, 11), (11, 12), (8, 12),  # garage
             (0, 13), (4, 13),  # door 2: laboratory -> classroom
             (13, 14), (14, 15), (15, 16), (16, 17), (17, 18), (18, 19), (14, 18), (13, 19)]  # classroom
    return WorldMap(objects, scenes, sups, nodes, bearing_edges(nodes, pairs), name="uc3m")


def building(seed=11):
    rng = random.Random(seed)
    objects = ["door", "chair", "table", "monitor", "cabinet", "shelf", "bicycle", "whiteboard", "sofa", "sink", "bed"]
    scenes = ["laboratory", "garage", "classroom", "office", "kitchen", "corridor"]
    contents = {
        "laboratory": ["table", "monitor", "chair", "cabinet", "monitor"],
        "garage": ["shelf", "bicycle", "cabinet", "bicycle"],
        "classroom": ["chair", "table", "whiteboard", "chair", "table"],
        "office": ["table", "chair", "monitor", "shelf"],
        "kitchen": ["sink", "table", "chair", "cabinet"],
        "corridor": ["sofa", "shelf"],
    }
    layout = ["corridor", "office", "office", "laboratory", "classroom", "office", "kitchen", "laboratory",
              "classroom", "office", "garage", "office", "classroom", "laboratory", "office", "corridor"]
    sups, nodes, pairs, groups = [], [], [], [Group("floor0", "building"), Group("floor1", "building")]
    nid = 0
    hubs = {}
    for f in range(2):
        corridor_doors = []
        for r, scene in enumerate(layout):
            rid = f"f{f}r{r:02d}_{scene}"
            sups.append(Supernode(rid, None, f"floor{f}"))
            room = []
            items = list(contents[scene])
            rng.shuffle(items)
            for obj in items:
                nodes.append(Node(nid, rid, obj, "object", round(rng.uniform(-math.pi, math.pi), 3)))
                room.append(nid)
                nid += 1
            for a, b in zip(room, room[1:]):
                pairs.append((a, b))
            if len(room) > 2:
                pairs.append((room[0], room[-1]))
            door = nid
            nodes.append(Node(door, rid, "door", "door", round(rng.uniform(-math.pi, math.pi), 3)))
            nid += 1
            pairs.append((room[0], door))
            corridor_doors.append(door)
            if scene == "corridor":
                hubs.setdefault(f, []).append(room[-1])
        # Rooms open onto the floor's two corridors, in sequence along the floor.
        hub_a, hub_b = hubs[f]
        for k, d in enumerate(corridor_doors):
            r = nodes[d].supernode
            if r.endswith("corridor"):
                continue
            pairs.append((d, hub_a if k < len(layout) // 2 else hub_b))
        # The two corridors are joined through their own door nodes.
        corr_doors = [d for d in corridor_doors if nodes[d].supernode.endswith("corridor")]
        pairs.append((corr_doors[0], hub_b))
        pairs.append((corr_doors[1], hub_a))
    # The stairs: a door of floor 0's first corridor to floor 1's first corridor.
    stairs0 = nid
    nodes.append(Node(stairs0, "f0r00_corridor", "door", "door", 0.0))
    nid += 1
    pairs.append((hubs[0][0], stairs0))
    pairs.append((stairs0, hubs[1][0]))
    seen, uniq = set(), []
    for a, b in pairs:
        key = frozenset((a, b))
        if a != b and key not in seen:
            seen.add(key)
            uniq.append((a, b))
    return WorldMap(objects, scenes, sups, nodes, bearing_edges(nodes, uniq), groups=groups,
                    level_names=["node", "room", "floor", "building"], name="building")


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    for name, world in (("uc3m", uc3m()), ("building", building())):
        path = os.path.join(OUT, f"{name}.yaml")
        save_map(world, path)
        print(f"{path}: {world.N} nodes, {len(world.edges)} edges, {world.M} supernodes, {len(world.levels)} levels")
