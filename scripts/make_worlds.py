#!/usr/bin/env python3
"""Regenerate the bundled worlds in worlds/ (deterministic).

    .venv/bin/python scripts/make_worlds.py

uc3m.yaml      the paper's environment (Fig. 1): laboratory, garage and
               classroom, 20 nodes, two doors. Laid out as three rooms: the
               laboratory (13 x 13 m) in the middle, the garage south of it
               (door 7 in their shared wall), the classroom (13 x 13 m) east of
               it (door 13), walls 0.5 m thick.
building.yaml  a two-floor building of 32 rooms in which scene types repeat
               (offices, laboratories, classrooms, ...), with floors as level 2.
               Each floor: two 12 m wide halls (corridors) end to end, seven
               rooms along each (four on the north side, three on the south),
               every room's door in its wall onto its hall; the stairs (a
               door of floor 0's first hall) lead to floor 1, laid out beside
               floor 0 (60 m further north in the map frame).

Node ids, classes, supernodes and edges are those the models and tests rely
on. Positions follow the simulator's geometry (semloc.sim.layout): each object
stands on the ray from its room's centre along its heading h_i, where the
robot, looking at it from nearer the centre, sees the far wall behind it; a
door's leaf sits at the far side of its wall. uc3m keeps its headings; the
building's random headings are spread apart where objects would collide or
block a doorway. Bearings are derived from the headings.
"""
import math
import os
import random
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "src"))
from semloc.core.maps import Edge, Group, Node, Supernode, WorldMap, save_map  # noqa: E402
from semloc.sim import layout as L  # noqa: E402

OUT = os.path.join(os.path.dirname(__file__), "..", "worlds")
T = L.WALL


def wrap(a):
    return round(math.pi - math.fmod(math.pi - a + 8 * math.pi, 2 * math.pi), 3)


def bearing_edges(nodes, pairs):
    h = {n.id: n.heading for n in nodes}
    return [Edge(a, b, wrap(h[b] - h[a]), wrap(h[a] - h[b])) for a, b in pairs]


def with_layout(world, positions, extents):
    from dataclasses import replace

    nodes = [replace(n, position=tuple(float(round(v, 3)) for v in positions[n.id])) for n in world.nodes]
    sups = [replace(s, extent=tuple(float(v) for v in extents[s.id])) for s in world.supernodes]
    return replace(world, nodes=nodes, supernodes=sups)


def door_lane(room_extent, door_pos, heading, d=1.7):
    """Angle, from the room's centre, of the spot the robot looks at the door from."""
    c = L.Room(0, None, room_extent).centre
    spot = np.asarray(door_pos) - L.unit(heading) * d
    return math.atan2(spot[1] - c[1], spot[0] - c[0])


def route_clearance(world):
    """The smallest clearance of the walk's straight legs (spot of a node -> start of the approach to a
    neighbour) and the number of edges that need a detour."""
    lay = L.Layout.from_world(world)
    worst, detours = math.inf, 0
    for e in world.edges:
        for a, b in ((e.a, e.b), (e.b, e.a)):
            i, j = world.node_index[a], world.node_index[b]
            di = L.DOOR_VIEW_DISTANCE if world.nodes[i].kind == "door" else L.VIEW_DISTANCE
            dj = L.DOOR_VIEW_DISTANCE if world.nodes[j].kind == "door" else L.VIEW_DISTANCE
            for d_i in di:
                for d_j in (dj[0] + L.APPROACH[0], dj[1] + L.APPROACH[1]):
                    s, t = lay.view_spot(i, d_i), lay.view_spot(j, d_j)
                    ri, rj = int(lay.node_room[i]), int(lay.node_room[j])
                    legs = L.route(lay, s, ri, t, rj)
                    here = s
                    for leg in legs:
                        if leg.jump:
                            here = leg.points[-1]
                            continue
                        pts = [here] + list(leg.points)
                        room = lay.room_at(pts[0]) if lay.room_at(pts[0]) is not None else ri
                        for p, q in zip(pts[:-1], pts[1:]):
                            m = lay.room_at((np.asarray(p) + np.asarray(q)) / 2)
                            if m is not None:
                                worst = min(worst, lay.clearance(p, q, m, exclude=(i, j)))
                        if len(leg.points) > 1 and leg.door is None:
                            detours += 1
                        here = pts[-1]
                        del room
    return worst, detours


def leg_clearance(lay, legs, start, exclude):
    """(worst clearance of the driven legs, number of waypoints beyond the straight line)."""
    worst, extra, here = math.inf, 0, np.asarray(start, float)
    for leg in legs:
        if leg.jump:
            here = np.asarray(leg.points[-1], float)
            continue
        pts = [here] + [np.asarray(p, float) for p in leg.points]
        for p, q in zip(pts[:-1], pts[1:]):
            m = lay.room_at((p + q) / 2)
            if m is not None:
                worst = min(worst, lay.clearance(p, q, m, exclude=exclude))
        extra += len(leg.points) - (2 if leg.door is not None else 1)
        here = pts[-1]
    return worst, extra


def route_clearance(world, only=None):
    """The worst clearance from objects of the walk's routes (from the spot a node is looked at to the
    start of the approach to a neighbour, both ways, at the nearest and farthest view distances) and the
    number of detour waypoints; ``only``: node ids whose edges are checked (default all)."""
    lay = L.Layout.from_world(world)
    worst, detours = math.inf, 0
    for e in world.edges:
        if only is not None and e.a not in only and e.b not in only:
            continue
        for a, b in ((e.a, e.b), (e.b, e.a)):
            i, j = world.node_index[a], world.node_index[b]
            di = L.DOOR_VIEW_DISTANCE if world.nodes[i].kind == "door" else L.VIEW_DISTANCE
            dj = L.DOOR_VIEW_DISTANCE if world.nodes[j].kind == "door" else L.VIEW_DISTANCE
            for d_i in di:
                for d_j in (dj[0] + L.APPROACH[0], dj[1] + L.APPROACH[1]):
                    s, t = lay.view_spot(i, d_i), lay.view_spot(j, d_j)
                    legs = L.route(lay, s, int(lay.node_room[i]), t, int(lay.node_room[j]), exclude=(i, j))
                    c, x = leg_clearance(lay, legs, s, (i, j))
                    worst, detours = min(worst, c), detours + x
    return worst, detours


def view_depth(world):
    """(depth of the nearest wall in view, node id) over every object seen from its nearest spot, shifted
    sideways by up to 0.25 m: the wall behind an object must be beyond the detector's range (4.2 m)."""
    lay = L.Layout.from_world(world)
    worst = (math.inf, None)
    for i, n in enumerate(world.nodes):
        if n.kind == "door":
            continue
        for lat in (-0.25, 0.0, 0.25):
            d = float(lay.wall_depths(lay.view_spot(i, L.VIEW_DISTANCE[0], lat), lay.heading(i)).min())
            worst = min(worst, (d, n.id), key=lambda x: x[0])
    return worst


# ------------------------------------------------------------------------------------------------ uc3m
LAB, GARAGE, CLASSROOM = (0.0, 0.0, 13.0, 13.0), (0.0, -13.5, 13.0, -0.5), (13.5, -4.5, 26.5, 8.5)


def uc3m(doors=None):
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
    world = WorldMap(objects, scenes, sups, nodes, bearing_edges(nodes, pairs), name="uc3m")
    extents = {"laboratory": LAB, "garage": GARAGE, "classroom": CLASSROOM}
    rooms = {k: L.Room(0, k, v) for k, v in extents.items()}
    pos = {}
    for sid, room in rooms.items():
        items = [(i, o, h) for i, s, o, h in spec if s == sid and o != "door"]
        pos.update(L.place_objects(room, items))
    # the doors: door 7 in the laboratory's south wall (its leaf on the garage's face), door 13 in the
    # classroom's west wall (its leaf on the laboratory's face); where along the wall: the place whose
    # routes keep the most clearance from the objects
    def laid_out(x7, y13):
        p = dict(pos)
        p[7] = (float(x7), -0.5)
        p[13] = (13.0, float(y13))
        return with_layout(world, p, extents)

    if doors is not None:
        return laid_out(*doors)
    def score(w, door):
        c, x = route_clearance(w, only={door})
        return (min(round(c, 1), 0.6), -x)

    x7 = max(np.arange(2.0, 11.01, 0.5), key=lambda x: score(laid_out(x, 1.0), 7) + (-abs(x - 6.5),))
    y13 = max(np.arange(-3.0, 6.01, 0.5), key=lambda y: score(laid_out(x7, y), 13) + (-abs(y - 1.5),))
    return laid_out(x7, y13)


# ------------------------------------------------------------------------------------------------ building
RW, RD, CW = 13.0, 13.0, 12.0  # room width and depth, hall width (m)
HALL = 4 * RW + 3 * T  # hall length: four rooms along its north side
FLOOR_DY = 60.0  # floor 1 is laid out this far north of floor 0


def building_extents(f):
    """Extents of floor f's 16 rooms, in the order of the room list (hall A, rooms 1-7 on A, rooms 8-14 on
    B, hall B) and the side (+1 north, -1 south) each room lies on."""
    y0 = f * FLOOR_DY
    ext, side = {}, {}
    halls = [(0.0, y0, HALL, y0 + CW), (HALL + T, y0, 2 * HALL + T, y0 + CW)]
    ext[0], ext[15] = halls
    south_off = (HALL - (3 * RW + 2 * T)) / 2
    k = 1
    for hx in (0.0, HALL + T):
        for j in range(4):
            x = hx + j * (RW + T)
            ext[k] = (x, y0 + CW + T, x + RW, y0 + CW + T + RD)
            side[k] = 1
            k += 1
        for j in range(3):
            x = hx + south_off + j * (RW + T)
            ext[k] = (x, y0 - T - RD, x + RW, y0 - T)
            side[k] = -1
            k += 1
    return ext, side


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
    room_of = {}
    for f in range(2):
        corridor_doors = []
        for r, scene in enumerate(layout):
            rid = f"f{f}r{r:02d}_{scene}"
            sups.append(Supernode(rid, None, f"floor{f}"))
            room_of[rid] = (f, r)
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

    # ---- the layout: extents, doors, headings, positions
    from dataclasses import replace

    extents, pos, heading = {}, {}, {}
    for f in range(2):
        ext, side = building_extents(f)
        for s in sups:
            ff, r = room_of[s.id]
            if ff == f:
                extents[s.id] = ext[r]
    by_room = {}
    for n in nodes:
        by_room.setdefault(n.supernode, []).append(n)
    for rid, members in by_room.items():
        f, r = room_of[rid]
        ext, side = building_extents(f)
        x0, y0, x1, y1 = ext[r]
        room = L.Room(0, rid, ext[r])
        doors = [n for n in members if n.kind == "door"]
        objs = [n for n in members if n.kind != "door"]
        lanes = []
        if r in (0, 15):  # halls: the door to the other hall in the shared end wall; the stairs at the west end
            for d in doors:
                if d.id == stairs0:
                    pos[d.id], heading[d.id] = (x0 - T, (y0 + y1) / 2), math.pi
                elif r == 0:
                    pos[d.id], heading[d.id] = (x1 + T, y0 + 3.0), 0.0
                else:
                    pos[d.id], heading[d.id] = (x0 - T, y0 + 7.5), math.pi
            # hall objects look along the hall (its side walls are too near to see them against)
            items = []
            for n in objs:
                axis = 0.0 if math.cos(n.heading) >= 0 else math.pi
                items.append((n.id, n.object, axis + max(-0.3, min(0.3, wrap(n.heading - axis)))))
            spread = L.spread_headings(items, [])
            for k in spread:
                heading[k] = spread[k]
            items = [(k, c, spread[k]) for k, c, _ in items]
            pos.update(L.place_objects(room, items))
            continue
        (d,) = doors
        # the door in the wall onto the hall, where along it keeps its lane clear of the room's objects
        s = side[r]
        hd = -math.pi / 2 if s > 0 else math.pi / 2
        yy = (y0 - T) if s > 0 else (y1 + T)
        best = None
        for xd in np.arange(x0 + 1.5, x1 - 1.49, 0.25):
            lane = door_lane(ext[r], (xd, yy), hd)
            items = [(n.id, n.object, n.heading) for n in objs]
            spread = L.spread_headings(items, [lane])
            cost = sum(abs(wrap(spread[n.id] - n.heading)) for n in objs) + 0.05 * abs(xd - (x0 + x1) / 2)
            if best is None or cost < best[0]:
                best = (cost, xd, spread)
        _, xd, spread = best
        pos[d.id], heading[d.id] = (float(xd), yy), hd
        for k in spread:
            heading[k] = spread[k]
        pos.update(L.place_objects(room, [(n.id, n.object, spread[n.id]) for n in objs]))
    nodes = [replace(n, heading=round(heading[n.id], 3)) for n in nodes]
    world = WorldMap(objects, scenes, sups, nodes, bearing_edges(nodes, uniq), groups=groups,
                     level_names=["node", "room", "floor", "building"], name="building")
    return with_layout(world, pos, extents)


if __name__ == "__main__":
    os.makedirs(OUT, exist_ok=True)
    for name, world in (("uc3m", uc3m()), ("building", building())):
        path = os.path.join(OUT, f"{name}.yaml")
        save_map(world, path)
        clear, detours = route_clearance(world)
        depth, node = view_depth(world)
        print(f"{path}: {world.N} nodes, {len(world.edges)} edges, {world.M} supernodes, {len(world.levels)} levels; "
              f"routes keep {clear:.2f} m from objects ({detours} detour waypoints); walls behind objects "
              f">= {depth:.2f} m deep (node {node})")
        if depth < 4.4 or clear < L.ROBOT_RADIUS:
            raise SystemExit(f"{path}: layout check failed")
