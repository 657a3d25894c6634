"""Event-level synthetic runs (semloc.sim.events): valid localize input, controlled accuracy, deterministic."""
import json
import os

import numpy as np
import pytest

from semloc.core import load_map, parse_event
from semloc.sim.events import SynthConfig, measured_accuracy, synth_events, true_scene, true_scenes

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def uc3m():
    return load_map(os.path.join(ROOT, "worlds", "uc3m.yaml"))


@pytest.fixture(scope="module")
def building():
    return load_map(os.path.join(ROOT, "worlds", "building.yaml"))


def test_events_are_valid_localize_input_on_both_worlds(uc3m, building):
    for world in (uc3m, building):
        evs = synth_events(world, 3, steps=80, config=SynthConfig(extra_detections=1))
        assert len(evs) == 80
        for e in evs:
            ev = parse_event(e, world)  # raises on any bad field
            assert len(ev.detections) == 2 and ev.scene is not None and ev.heading is not None
            m = world.find_supernode(e["truth"]["supernode"])
            assert world.node_supernode[world.find_node(e["truth"]["node"])] == m
            assert e["truth"]["scene"] == true_scene(world, m)
            for d in e["detections"]:
                assert max(d["probs"], key=d["probs"].get) == d["class"]  # the reported class is the most probable


def test_true_scene_from_ids(uc3m, building):
    assert true_scenes(uc3m) == ["laboratory", "garage", "classroom"]
    assert true_scene(building, building.find_supernode("f0r03_laboratory")) == "laboratory"
    assert set(true_scenes(building)) <= set(building.scenes)


def test_deterministic_by_seed_and_noise_changes_only_the_recognizers(uc3m):
    a = synth_events(uc3m, 11, steps=50)
    assert a == synth_events(uc3m, 11, steps=50)
    assert a != synth_events(uc3m, 12, steps=50)
    noisy = synth_events(uc3m, 11, steps=50, config=SynthConfig(det_acc=0.4, scene_acc=0.4))
    assert [e["truth"] for e in noisy] == [e["truth"] for e in a]  # the same walk
    assert [e["detections"] for e in noisy] != [e["detections"] for e in a]


@pytest.mark.parametrize("acc", [0.45, 0.7, 0.9])
def test_accuracy_is_controlled_and_confidence_calibrated(building, acc):
    evs = synth_events(building, 5, steps=900, config=SynthConfig(det_acc=acc, scene_acc=acc))
    m = measured_accuracy(building, evs)
    assert abs(m["detector"] - acc) < 0.06
    assert abs(m["scene"] - acc) < 0.07
    ok = np.array([e["detections"][0]["class"] == building.nodes[building.find_node(e["truth"]["node"])].object for e in evs])
    p = np.array([e["detections"][0]["p"] for e in evs])
    assert abs(p.mean() - acc) < 0.04  # mean confidence = accuracy (calibrated)
    hi, lo = p >= np.quantile(p, 0.7), p <= np.quantile(p, 0.3)
    assert ok[hi].mean() > ok[lo].mean()  # confident detections are right more often


def test_wrong_classes_are_mostly_look_alikes(uc3m):
    evs = synth_events(uc3m, 2, steps=800, config=SynthConfig(det_acc=0.5))
    from semloc.sim.events import SIMILAR_OBJECTS

    wrong = [(uc3m.nodes[uc3m.find_node(e["truth"]["node"])].object, e["detections"][0]["class"]) for e in evs]
    wrong = [(t, d) for t, d in wrong if t != d]
    alike = sum(d in SIMILAR_OBJECTS.get(t, []) for t, d in wrong)
    assert len(wrong) > 100 and alike / len(wrong) > 0.6


def test_transit_steps_kidnap_and_extra_modes(uc3m):
    evs = synth_events(uc3m, 4, steps=120, config=SynthConfig(transit_step_prob=1.0))
    empty = [e for e in evs if not e["detections"]]
    assert 0.3 * len(evs) < len(empty) < 0.7 * len(evs)  # every transit became a prediction step
    ev_k = synth_events(uc3m, 4, steps=120, kidnap_at=150.0)
    k = [i for i, e in enumerate(ev_k) if e.get("kidnap")]
    assert len(k) == 1 and k[0] > 10
    before, after = ev_k[k[0] - 1]["truth"]["supernode"], ev_k[k[0]]["truth"]["supernode"]
    assert before != after  # carried to another room
    same = synth_events(uc3m, 4, steps=60, config=SynthConfig(det_acc=0.99, extra_detections=2, extra_mode="same"))
    for e in same:
        cls = uc3m.nodes[uc3m.find_node(e["truth"]["node"])].object
        assert len(e["detections"]) == 3 and sum(d["class"] == cls for d in e["detections"]) >= 2
    with pytest.raises(ValueError, match="extra_mode"):
        SynthConfig(extra_mode="bogus")
    with pytest.raises(ValueError, match="det_acc"):
        SynthConfig(det_acc=1.5)


def test_bundled_event_log_is_reproducible(uc3m, tmp_path):
    """worlds/uc3m.events.jsonl is what its documented command writes."""
    from semloc.sim.events import main

    out = tmp_path / "ev.jsonl"
    assert main(["--map", os.path.join(ROOT, "worlds", "uc3m.yaml"), "--seed", "7", "--steps", "150", "--out", str(out)]) == 0
    bundled = open(os.path.join(ROOT, "worlds", "uc3m.events.jsonl"), encoding="utf-8").read()
    assert out.read_text() == bundled
    assert len(bundled.splitlines()) == 150
    for line in bundled.splitlines()[:5]:
        parse_event(json.loads(line), uc3m)


@pytest.mark.parametrize("args, says", [
    (["--steps", "0"], "--steps 0: must be at least 1"),
    (["--steps", "-3"], "--steps -3: must be at least 1"),
    (["--kidnap-at", "nan"], "--kidnap-at nan: must be a time"),
    (["--kidnap-at", "-1"], "--kidnap-at -1: must be a time"),
])
def test_bad_counts_and_times_are_one_line(tmp_path, capsys, args, says):
    """No steps (a traceback before) or a kidnap time that is not a time: one line, exit 2, nothing written."""
    from semloc.sim.events import main

    out = tmp_path / "ev.jsonl"
    with pytest.raises(SystemExit) as e:
        main(["--map", os.path.join(ROOT, "worlds", "uc3m.yaml"), "--out", str(out)] + args)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert says in err[-1] and not out.exists()


def test_an_out_in_a_missing_directory_is_refused(tmp_path, capsys):
    """It used to be created; --out now behaves as semloc replay's: one line naming the directory, exit 2."""
    from semloc.sim.events import main

    out = tmp_path / "no-such-dir" / "ev.jsonl"
    assert main(["--map", os.path.join(ROOT, "worlds", "uc3m.yaml"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("semloc.sim.events: error: --out") and "does not exist" in err
    assert not out.parent.exists()
