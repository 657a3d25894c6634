"""The bundled worlds' layouts (scripts/make_worlds.py) and the simulator's geometry of them (semloc.sim.layout)."""
import math
import os

import numpy as np
import pytest
from conftest import load_script

from semloc.core import load_map
from semloc.core.maps import dump_map
from semloc.sim import layout as L

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
UC3M_HEADINGS = [0.0, 0.6, 1.2, 1.9, 2.6, -2.8, -2.1, -1.5, -1.0, -0.3, 0.5, 1.3, 2.2, 3.0, -2.6, -1.9, -1.2, -0.5,
                 0.3, 1.0]


@pytest.fixture(scope="module")
def make_worlds():
    return load_script("make_worlds")


@pytest.fixture(scope="module")
def uc3m():
    return load_map(os.path.join(ROOT, "worlds", "uc3m.yaml"))


@pytest.fixture(scope="module")
def building():
    return load_map(os.path.join(ROOT, "worlds", "building.yaml"))


def test_bundled_worlds_have_a_layout(uc3m, building):
    for w in (uc3m, building):
        assert w.has_positions and w.extents() is not None and w.frame == "map"
        lay = L.Layout.from_world(w)
        for i in range(w.N):  # every node lies in (objects) or at the wall of (doors) its room
            room = lay.rooms[int(lay.node_room[i])]
            assert room.distance(lay.positions[i]) <= (0.6 if w.nodes[i].kind == "door" else 0.0)
        ext = w.extents()  # rooms of one floor never overlap
        for a in range(w.M):
            for b in range(a + 1, w.M):
                if lay.rooms[a].floor == lay.rooms[b].floor:
                    ox = min(ext[a, 2], ext[b, 2]) - max(ext[a, 0], ext[b, 0])
                    oy = min(ext[a, 3], ext[b, 3]) - max(ext[a, 1], ext[b, 1])
                    assert ox <= 0 or oy <= 0, (w.supernodes[a].id, w.supernodes[b].id)
    # uc3m keeps the paper's graph and its headings, and bearings follow from headings
    assert [n.heading for n in uc3m.nodes] == UC3M_HEADINGS
    h = {n.id: n.heading for n in uc3m.nodes}
    for e in uc3m.edges:
        assert e.bearing == pytest.approx(math.remainder(h[e.b] - h[e.a], 2 * math.pi), abs=1e-3)
        assert e.bearing_back == pytest.approx(math.remainder(h[e.a] - h[e.b], 2 * math.pi), abs=1e-3)


def test_doors_sit_in_the_walls_they_lead_through(uc3m, building):
    lay = L.Layout.from_world(uc3m)
    ids = [r.id for r in lay.rooms]
    by_node = {uc3m.nodes[d.node].id: d for d in lay.doors}
    assert (ids[by_node[7].room], ids[by_node[7].other]) == ("laboratory", "garage")
    assert (ids[by_node[13].room], ids[by_node[13].other]) == ("classroom", "laboratory")
    for d in lay.doors:
        assert d.recess == pytest.approx(L.WALL) and not d.portals
        # the robot looks at a door from its own room, facing the wall
        h = uc3m.nodes[d.node].heading
        assert np.dot(L.unit(h), -np.asarray(d.normal)) > math.cos(math.radians(10))
    blay = L.Layout.from_world(building)
    portals = [d for d in blay.doors if d.portals]
    assert len(portals) == 1 and building.nodes[portals[0].node].id == 164  # the stairs, to floor 1
    assert blay.rooms[portals[0].portals[0]].id == "f1r00_corridor" and portals[0].other is None
    for d in blay.doors:
        if d is portals[0]:
            continue
        own, other = blay.rooms[d.room].id, blay.rooms[d.other].id
        assert own[:2] == other[:2]  # same floor
        assert "corridor" in other or "corridor" in own  # every door opens onto a hall
        # its edges lead to the room behind its wall
        i = d.node
        nbrs = {int(blay.node_room[building.node_index[e.b if building.node_index[e.a] == i else e.a]])
                for e in building.edges if i in (building.node_index[e.a], building.node_index[e.b])}
        assert nbrs <= {d.room, d.other}


@pytest.mark.parametrize("name", ["uc3m", "building"])
def test_objects_are_seen_against_far_walls(name, uc3m, building):
    """From where the robot stops to look at an object (1-1.8 m, a little to either side) the object is
    in the middle of the view, no other object is in the way, and the wall behind is beyond the object
    detector's depth range (4.2 m)."""
    w = uc3m if name == "uc3m" else building
    lay = L.Layout.from_world(w)
    depths = []
    for i, n in enumerate(w.nodes):
        if n.kind == "door":
            continue
        h = lay.heading(i)
        m = int(lay.node_room[i])
        for d in L.VIEW_DISTANCE:
            for lat in (-0.25, 0.0, 0.25):
                s = lay.view_spot(i, d, lat)
                assert lay.rooms[m].contains(s, L.ROBOT_RADIUS)
                assert lay.clearance(s, lay.positions[i], m, exclude=(i,)) > 0.05, (n.id, d, lat)
                depths.append(lay.wall_depths(s, h).min())
    assert min(depths) > 4.4


def _drive_legs(w, lay, pairs):
    out = []
    for a, b in pairs:
        i, j = w.node_index[a], w.node_index[b]
        di = L.DOOR_VIEW_DISTANCE if w.nodes[i].kind == "door" else L.VIEW_DISTANCE
        s, t = lay.view_spot(i, di[0]), lay.view_spot(j, 2.5)
        out.append((a, b, s, L.route(lay, s, int(lay.node_room[i]), t, int(lay.node_room[j]), exclude=(i, j))))
    return out


def test_routes_between_neighbours_are_clear(uc3m, building, make_worlds):
    for w, only in ((uc3m, None), (building, {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 80, 81, 82, 83, 84, 164})):
        lay = L.Layout.from_world(w)
        pairs = [(e.a, e.b) for e in w.edges if only is None or e.a in only or e.b in only]
        pairs += [(b, a) for a, b in pairs]
        for a, b, s, legs in _drive_legs(w, lay, pairs):
            jumps = [leg for leg in legs if leg.jump]
            assert len(jumps) == (1 if 164 in (a, b) and lay.rooms[int(lay.node_room[w.node_index[b]])].floor
                                  != lay.rooms[int(lay.node_room[w.node_index[a]])].floor else 0), (a, b)
            worst, _ = make_worlds.leg_clearance(lay, legs, s, (w.node_index[a], w.node_index[b]))
            assert worst >= L.ROBOT_RADIUS - 1e-6, (a, b)


def test_make_worlds_regenerates_the_bundled_files(uc3m, building, make_worlds):
    doors = (uc3m.nodes[uc3m.node_index[7]].position[0], uc3m.nodes[uc3m.node_index[13]].position[1])
    assert dump_map(make_worlds.uc3m(doors=doors)) == open(os.path.join(ROOT, "worlds", "uc3m.yaml")).read()
    assert dump_map(make_worlds.building()) == open(os.path.join(ROOT, "worlds", "building.yaml")).read()


def test_auto_layout_for_a_map_without_positions(tmp_path):
    p = tmp_path / "w.yaml"
    p.write_text(
        "semloc_map: 1\nobjects: [door, chair, table]\nscenes: [office, kitchen]\n"
        "supernodes:\n- {id: roomA}\n- {id: roomB, scene: kitchen}\n- {id: roomC}\n"
        "nodes:\n- {id: 0, supernode: roomA, object: chair, heading: 0.5}\n"
        "- {id: 1, supernode: roomA, object: door, kind: door}\n"
        "- {id: 2, supernode: roomB, object: table}\n- {id: 3, supernode: roomB, object: door}\n"
        "- {id: 4, supernode: roomC, object: chair, heading: -1.0}\n"
        "edges:\n- {from: 0, to: 1}\n- {from: 1, to: 2}\n- {from: 2, to: 3}\n- {from: 3, to: 4}\n- {from: 1, to: 4}\n")
    w = load_map(str(p))
    laid = L.auto_layout(w)
    assert laid.has_positions and laid.extents() is not None
    assert laid.nodes[0].heading == 0.5 and laid.nodes[4].heading == -1.0  # the map's headings are kept
    lay = L.Layout.from_world(w)  # without positions: laid out automatically
    assert len(lay.doors) == 2 and all(d.other is not None or d.portals for d in lay.doors)
    # every pair of rooms the doors join is reachable
    for a, b, s, legs in _drive_legs(laid, lay, [(0, 2), (2, 4), (4, 0)]):
        assert legs[-1].points
