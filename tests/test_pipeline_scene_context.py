"""docs/model.md §11 "Room context" (pipeline setting ``scene_context``): a step's P(ξ | O) times the object
likelihoods of the views before it since the last door view. Hand-computed cases through the real pipeline with
the shipped co-occurrence, the core functions' edge cases, and a real simulated recording checked against a slow,
literal reference computed from the records of the same run without context."""
import dataclasses
import json
import os

import numpy as np
import pytest

from semloc.core import Detection, load_map
from semloc.core.scene import context_posterior, view_log_likelihood
from semloc.perception.recognizer import load_cooccurrence
from semloc.pipeline import Pipeline, PipelineConfig

HERE = os.path.dirname(os.path.abspath(__file__))
UC3M = os.path.join(HERE, "..", "worlds", "uc3m.yaml")


# ----------------------------------------------------------------------- core

def test_view_log_likelihood_by_hand():
    Cm = np.array([[0.5, 0.1], [0.3, 0.1], [0.2, 0.8]])  # C = 3 classes, K = 2 scenes
    got = view_log_likelihood(Cm, [(0, 0.9), (2, 0.6)])
    want = np.log(0.9 * Cm[0] + 0.1 / 3) + np.log(0.6 * Cm[2] + 0.4 / 3)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    np.testing.assert_array_equal(view_log_likelihood(Cm, []), np.zeros(2))


def test_context_posterior_by_hand_and_its_edges():
    scene = np.array([0.7, 0.2, 0.1])
    lam = np.log([1.0, 4.0, 1.0])
    want = np.array([0.7, 0.8, 0.1]) / 1.6
    np.testing.assert_allclose(context_posterior(scene, lam), want, rtol=1e-12)
    np.testing.assert_allclose(context_posterior(scene, lam + 700.0), want, rtol=1e-12)  # no overflow
    np.testing.assert_allclose(context_posterior(scene, np.zeros(3)), scene, atol=1e-15)
    # a product that vanishes, or a context that is not finite, leaves the step's own posterior
    np.testing.assert_array_equal(context_posterior(np.array([1.0, 0.0, 0.0]), np.array([-np.inf, 0.0, 0.0])),
                                  [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(context_posterior(scene, np.array([np.nan, 0.0, 0.0])), scene)
    with pytest.raises(ValueError, match="scene has"):
        context_posterior(scene, np.zeros(2))


# ------------------------------------------------------------------- pipeline

def _view(pipe, t0, cls, p, scene, seq0, frames=4):
    """``frames`` frames 0.1 s apart seeing ``cls`` at ``p`` with the scene vector ``scene``."""
    for k in range(frames):
        pipe.localize([Detection(cls, p)], scene, None, t0 + 0.1 * k, seq=seq0 + k)


def _records_of(world, context, views):
    from semloc.pipeline.records import step_record

    pipe = Pipeline(world, load_models=False, config=PipelineConfig(scene_context=context))
    out = []
    t, seq = 0.0, 0
    for cls, p, scene in views:
        for k in range(4):
            res = pipe.localize([Detection(cls, p)], scene, None, t + 0.1 * k, seq=seq + k)
            if res.stepped:
                out.append(step_record(world, res))
        t, seq = t + 1.0, seq + 10
    res = pipe.flush()
    if res is not None:
        out.append(step_record(world, res))
    return pipe, out


def test_room_context_by_hand_through_the_pipeline():
    world = load_map(UC3M)
    Cm = load_cooccurrence(None, world.objects, world.scenes)
    C = len(world.objects)
    cls = world.object_index
    L = lambda c, p: p * Cm[cls[c]] + (1 - p) / C  # noqa: E731  (docs/model.md §7)
    s1, s2, s3, s4 = (np.array(v) / sum(v) for v in ([5, 3, 2], [2, 3, 5], [1, 1, 1], [3, 3, 4]))
    views = [("chair", 0.9, s1), ("monitor", 0.8, s2), ("door", 0.95, s3), ("table", 0.7, s4)]
    _, rec = _records_of(world, "room", views)
    assert [r["detections"][0]["class"] for r in rec] == ["chair", "monitor", "door", "table"]
    # the first step has no earlier view: its own posterior, and no scene_view
    np.testing.assert_allclose(rec[0]["scene"], s1, atol=1e-12)
    assert "scene_view" not in rec[0]
    # the second counts the chair before it
    want = s2 * L("chair", 0.9)
    np.testing.assert_allclose(rec[1]["scene"], want / want.sum(), rtol=1e-9)
    np.testing.assert_allclose(rec[1]["scene_view"], s2, atol=1e-12)
    # a door view empties the context: its own posterior
    np.testing.assert_allclose(rec[2]["scene"], s3, atol=1e-12)
    # after it only the door counts
    want = s4 * L("door", 0.95)
    np.testing.assert_allclose(rec[3]["scene"], want / want.sum(), rtol=1e-9)
    # the paper's way (the default before this setting): every step its own frames only
    _, rec0 = _records_of(world, "none", views)
    for r, s in zip(rec0, (s1, s2, s3, s4)):
        np.testing.assert_allclose(r["scene"], s, atol=1e-12)
        assert "scene_view" not in r


def test_a_reset_empties_the_room_context():
    world = load_map(UC3M)
    s = np.array([0.5, 0.3, 0.2])
    pipe = Pipeline(world, load_models=False, config=PipelineConfig(scene_context="room"))
    _view(pipe, 0.0, "chair", 0.9, s, 0)
    pipe.localize([], None, None, 1.0, seq=10)  # closes the chair's view (gap)
    pipe.reset()
    _view(pipe, 2.0, "monitor", 0.9, s, 20)
    res = pipe.flush()
    np.testing.assert_allclose(res.observation.scene, s, atol=1e-12)
    assert res.observation.scene_view is None


def test_scene_context_is_a_checked_setting():
    from semloc.core.params import ParamError

    assert PipelineConfig.names().count("scene_context") == 1
    with pytest.raises(ParamError, match="scene_context"):
        PipelineConfig().updated({"scene_context": "house"})


# ------------------------------------------------- a real recording, slowly

@pytest.mark.slow
def test_room_context_on_a_real_recording_matches_a_literal_reference(tmp_path):
    """The same simulated building run replayed with scene_context none and room: same steps, same P0 and
    detections; each room step's P(ξ | O) is, by a literal loop over the none run's records, its own posterior
    times Π L of every detection of the views since the last door view."""
    from semloc.pipeline.replay import replay_recording
    from semloc.sim.record import simulate

    world = load_map(os.path.join(HERE, "..", "worlds", "building.yaml"))
    path = str(tmp_path / "b.mcap")
    simulate(world, path, duration=150, seed=150, fps=10)  # a training seed: this checks arithmetic, not accuracy
    run = {c: replay_recording(path, world, config=dataclasses.replace(PipelineConfig(), scene_context=c))
           for c in ("none", "room")}
    a, b = run["none"].records, run["room"].records
    assert len(a) == len(b) > 10
    Cm = load_cooccurrence(None, world.objects, world.scenes)
    C = len(world.objects)
    doors = {n.object for n in world.nodes if n.kind == "door"}
    earlier = []  # the none run's detections of the views since the last door view
    changed = 0
    for ra, rb in zip(a, b):
        assert ra["frames"] == rb["frames"] and ra["p0"] == rb["p0"] and ra["detections"] == rb["detections"]
        if ra["detections"][0]["class"] in doors:
            earlier = []
        want = np.array(ra["scene"], dtype=float)
        for dets in earlier:
            for d in dets:
                want = want * (d["p"] * Cm[world.object_index[d["class"]]] + (1 - d["p"]) / C)
        want = want / want.sum()
        np.testing.assert_allclose(rb["scene"], want, rtol=1e-4, atol=1e-9)  # records round p to 6 digits
        if earlier:
            np.testing.assert_allclose(rb["scene_view"], ra["scene"], atol=1e-12)
            changed += 1
        earlier.append(ra["detections"])
    assert changed > 5
    json.dumps(b)  # records stay JSON


def test_room_context_without_a_cooccurrence_file_is_an_error_at_once(tmp_path):
    """A pipeline without a recognizer reads the co-occurrence file when it is made (or switched to "room"), so a
    bad models directory is refused before any frame, naming the file; "none" needs no file."""
    from semloc.perception import PerceptionError

    world = load_map(UC3M)
    empty = tmp_path / "models"
    empty.mkdir()
    with pytest.raises(PerceptionError, match="cooccurrence"):
        Pipeline(world, load_models=False, models_dir=str(empty), config=PipelineConfig(scene_context="room"))
    pipe = Pipeline(world, load_models=False, models_dir=str(empty))
    with pytest.raises(PerceptionError, match="cooccurrence"):
        pipe.update(config=PipelineConfig(scene_context="room"))
    assert pipe.config.scene_context == "none"  # the refused settings did not take effect


def test_the_localization_nodes_pipeline_takes_scene_context_and_the_models_cooccurrence():
    """localization_node (no recognizer: its frames come from recognition_node) with ~pipeline/scene_context room
    reads the co-occurrence of ~models (here the shipped ones) and applies it as replay does."""
    from semloc.ros.pipeline_setup import CONFIG_PARAMS, PIPELINE_PARAMS, make_pipeline

    p = {q.name: q.default for q in PIPELINE_PARAMS + CONFIG_PARAMS}
    p.update({"map": UC3M, "pipeline/scene_context": "room"})
    pipe = make_pipeline(p)
    assert pipe.recognizer is None and pipe.config.scene_context == "room"
    world = pipe.world
    np.testing.assert_array_equal(pipe._cooccurrence(), load_cooccurrence(None, world.objects, world.scenes))
    p["pipeline/scene_context"] = None  # unset: the table's default
    assert make_pipeline(p).config.scene_context == PipelineConfig().scene_context
