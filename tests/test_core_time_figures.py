"""docs/model.md §10 "Over time": MAP accuracy weighted by time (frames), not by step."""
import math

import pytest

from semloc.core import load_map, time_figures


def rec(first, last, node, sup, node_g=None, sup_g=None):
    return {"frames": [first, last], "map_node": node, "map_node_g": node if node_g is None else node_g,
            "map_supernode": sup, "map_supernode_g": sup if sup_g is None else sup_g}


def test_each_frame_is_judged_by_its_view_else_by_the_latest_view_before_it():
    records = [rec(2, 4, 1, "a"), rec(8, 9, 2, "b", node_g=3)]
    frames = [(0, None, "a"), (1, None, "a"),           # before the first step: no estimate, wrong
              (2, 1, "a"), (3, 1, "a"), (4, 1, "a"),    # the first view: node 1, room a (right)
              (5, None, "a"), (6, 2, "b"), (7, 2, "b"), # between views: still the first view's estimate
              (8, 2, "b"), (9, 2, "b"), (10, None, "b")]  # the second view: HMM node 2, semantic node 3
    f = time_figures(records, frames)
    assert f["time_frames"] == {"node": 7, "supernode": 11}
    a = f["time_accuracy"]
    assert a["node"] == pytest.approx(5 / 7)      # 2, 3, 4 and 8, 9 right; 6, 7 held the old node 1
    assert a["node_g"] == pytest.approx(3 / 7)    # the second view's semantic MAP (3) is wrong
    assert a["supernode"] == pytest.approx(7 / 11)  # 2–5 (a) and 8–10 (b) right; 6, 7 held a; 0, 1 had none
    assert a["supernode"] == a["supernode_g"]


def test_the_supernode_count_is_what_the_docstring_says():
    # one frame per case, so each fraction is read off directly
    records = [rec(1, 1, 5, "r")]
    assert time_figures(records, [(0, None, "r")])["time_accuracy"]["supernode"] == 0.0   # before the first step
    assert time_figures(records, [(1, None, "r")])["time_accuracy"]["supernode"] == 1.0   # in its view
    assert time_figures(records, [(2, None, "r")])["time_accuracy"]["supernode"] == 1.0   # after it
    assert time_figures(records, [(2, None, "s")])["time_accuracy"]["supernode"] == 0.0
    assert time_figures(records, [(2, None, "s")])["time_accuracy"]["node"] is None      # no node truth


def test_ids_compare_as_in_the_map_and_unordered_records_are_sorted():
    records = [rec(5, 6, "k", 7), rec(0, 1, 3, 7)]
    f = time_figures(records, [(0, 3, 7), (5, "k", 7), (6, "k", 7)])
    assert f["time_accuracy"]["node"] == 1.0 and f["time_accuracy"]["supernode"] == 1.0


def test_no_frames_gives_none_not_a_division_by_zero():
    f = time_figures([rec(0, 1, 1, "a")], [])
    assert f["time_frames"] == {"node": 0, "supernode": 0}
    assert all(v is None for v in f["time_accuracy"].values())


def _reference(records, frames):
    """A slow, literal reading of the rule: scan every step for every frame."""
    out = {"node": [0, 0], "supernode": [0, 0]}
    for seq, node, sup in frames:
        mine = [r for r in records if r["frames"][0] <= seq <= r["frames"][1]]
        before = [r for r in records if r["frames"][1] < seq]
        r = mine[0] if mine else (max(before, key=lambda r: r["frames"][1]) if before else None)
        for level, truth in (("node", node), ("supernode", sup)):
            if truth is None:
                continue
            out[level][1] += 1
            out[level][0] += r is not None and str(r["map_" + level + "_g"]) == str(truth)
    return {k: (a / n if n else None) for k, (a, n) in out.items()}


def test_a_replay_reports_the_reference_figures_over_time(tmp_path, uc3m_path):
    """A real simulated recording through the real pipeline: the replay's figures over time are the slow
    reference's, computed from its records and the recording's own per-frame truth."""
    from semloc.drivers import recording_driver
    from semloc.pipeline.replay import replay_recording
    from semloc.sim.record import simulate

    world = load_map(uc3m_path)
    path = str(tmp_path / "r.mcap")
    simulate(world, path, duration=40, seed=3, fps=5)
    res = replay_recording(path, world)
    frames = []
    with recording_driver(path) as drv:
        drv.start()
        for fr in drv:
            t = fr.truth
            frames.append((fr.seq, t.get("node"), t.get("supernode")))
    ref = _reference(res.records, frames)
    got = res.figures["time_accuracy"]
    assert res.figures["time_frames"]["supernode"] == len(frames) == res.frames
    assert res.figures["time_frames"]["node"] == sum(1 for _, n, _ in frames if n is not None) > 0
    assert got["node_g"] == pytest.approx(ref["node"]) and got["supernode_g"] == pytest.approx(ref["supernode"])
    assert 0 < got["supernode_g"] <= 1 and not math.isnan(got["node_g"])
