"""`teleop_walk(walk=...)` / `semloc simulate --walk`: the random walk is unchanged, the covering tour drives
every edge and views every node of uc3m within the measured time (docs/simulate.md, "Covering tour")."""
import hashlib

import numpy as np
import pytest

from semloc.cli import main as semloc_main
from semloc.core import load_map
from semloc.sim.layout import Layout
from semloc.sim.motion import geometric_schedule, transit_estimate
from semloc.sim.record import GEOMETRIC_VIEW_S, simulate
from semloc.sim.walk import neighbours, teleop_walk

UC3M = "worlds/uc3m.yaml"
# seconds to cover every edge of uc3m: 249-324 s measured on development seeds 200-204 (docs/simulate.md)
UC3M_COVER_S = 330.0
# the nodes viewed by the geometric random walk of seed 7, recorded from main before walk= existed
SEED7_VIEWS = [17, 18, 14, 13, 4, 5, 6, 0, 1, 5, 4, 3, 2, 1, 0, 13, 14, 18, 17, 16, 15, 14, 13, 19, 18, 17, 16, 15,
               14, 18, 19, 13, 14, 18, 17, 16, 15, 16, 17, 18]


@pytest.fixture(scope="module")
def uc3m():
    world = load_map(UC3M)
    return world, Layout.from_world(world)


def walk_of(world, lay, seed, duration, **kw):
    rng = np.random.default_rng([seed, 1])  # as simulate() seeds it
    segs = teleop_walk(world, duration, rng, view_s=GEOMETRIC_VIEW_S, transit_time=transit_estimate(lay), **kw)
    return segs, rng


def as_tuples(segs):
    return [(s.kind, s.node, s.duration, s.heading, s.next_node, s.kidnap) for s in segs]


def test_random_walk_unchanged(uc3m):
    world, lay = uc3m
    default, _ = walk_of(world, lay, 7, 630.0)
    random, _ = walk_of(world, lay, 7, 630.0, walk="random")
    assert as_tuples(default) == as_tuples(random)
    assert [s.node for s in random if s.kind == "view"][:40] == SEED7_VIEWS
    assert len(random) == 171


def test_random_recording_same_bytes(tmp_path):
    world = load_map(UC3M)
    digest = lambda p: hashlib.sha256(open(p, "rb").read()).hexdigest()  # noqa: E731
    simulate(world, tmp_path / "a.mcap", duration=2.0, fps=10, seed=7)
    simulate(world, tmp_path / "b.mcap", duration=2.0, fps=10, seed=7, walk="random")
    simulate(world, tmp_path / "c.mcap", duration=2.0, fps=10, seed=7, walk="cover")
    assert digest(tmp_path / "a.mcap") == digest(tmp_path / "b.mcap")
    assert digest(tmp_path / "c.mcap") != digest(tmp_path / "a.mcap")


@pytest.mark.parametrize("seed", [200, 201, 202, 203, 204])
def test_cover_views_every_node_and_drives_every_edge(uc3m, seed):
    world, lay = uc3m
    segs, rng = walk_of(world, lay, seed, UC3M_COVER_S + 60.0, walk="cover")
    frames = geometric_schedule(world, lay, segs, 10.0, rng, n_frames=int(UC3M_COVER_S * 10))
    viewed = {f.node for f in frames if f.node is not None}
    driven = set()
    for f in frames:
        s = segs[f.segment]
        if s.kind == "transit" and f.at_node == s.next_node:  # past the middle of the drive from s.node
            driven.add(frozenset((s.node, s.next_node)))
    edges = {frozenset((a, b)) for a, bs in enumerate(neighbours(world)) for b in bs}
    assert viewed == set(range(world.N))
    assert driven == edges


def test_cover_is_deterministic_and_goes_on_at_random(uc3m):
    world, lay = uc3m
    a, _ = walk_of(world, lay, 200, 900.0, walk="cover")
    b, _ = walk_of(world, lay, 200, 900.0, walk="cover")
    assert as_tuples(a) == as_tuples(b)
    assert sum(s.duration for s in a) >= 900.0  # it does not stop when the tour is done
    # the tour drives each of the 25 edges once or a few times, not the ~70 transits of a 900 s walk
    transits = [frozenset((s.node, s.next_node)) for s in a if s.kind == "transit"]
    assert len(transits) > 2 * len(set(transits))


def test_cover_with_a_kidnap_still_covers(uc3m):
    world, lay = uc3m
    segs, _ = walk_of(world, lay, 201, 900.0, walk="cover", kidnap_at=60.0)
    assert sum(s.kidnap for s in segs) == 1
    driven = {frozenset((s.node, s.next_node)) for s in segs if s.kind == "transit"}
    assert driven == {frozenset((a, b)) for a, bs in enumerate(neighbours(world)) for b in bs}


def test_bad_walk(uc3m, tmp_path, capsys):
    world, lay = uc3m
    with pytest.raises(ValueError, match="walk 'tour'"):
        walk_of(world, lay, 1, 10.0, walk="tour")
    with pytest.raises(SystemExit):
        semloc_main(["simulate", "--world", UC3M, "--walk", "tour", "--out", str(tmp_path / "x.mcap")])
    assert "--walk" in capsys.readouterr().err


def test_cli_walk_cover(tmp_path):
    out = tmp_path / "cover.mcap"
    assert semloc_main(["simulate", "--world", UC3M, "--duration", "2", "--fps", "10", "--seed", "3",
                        "--walk", "cover", "--out", str(out)]) == 0
    ref = tmp_path / "ref.mcap"
    simulate(load_map(UC3M), ref, duration=2.0, fps=10, seed=3, walk="cover")
    assert open(out, "rb").read() == open(ref, "rb").read()
