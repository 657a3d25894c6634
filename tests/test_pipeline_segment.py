"""The pipeline's frames → observation steps, through Pipeline.localize (no models)."""
import numpy as np
import pytest

from semloc.core import load_map
from semloc.core import Detection
from semloc.pipeline import Pipeline, PipelineConfig, PipelineInputError, step_record

FPS = 30.0


@pytest.fixture
def world(uc3m_path):
    return load_map(uc3m_path)


def feed(pipe, plan, scene=None):
    """plan: [(class or None, n_frames, p)], frames at 30 Hz; returns the stepped results."""
    out, t, seq = [], 0.0, 0
    for cls, n, p in plan:
        for _ in range(n):
            dets = [Detection(cls, p, {cls: p, "door": 1 - p} if cls != "door" else None)] if cls else []
            r = pipe.localize(dets, scene, heading=0.1, t=t, seq=seq, truth={"node": 0, "scene": "laboratory"})
            if r.stepped:
                out.append(r)
            t += 1 / FPS
            seq += 1
    r = pipe.flush()
    if r is not None:
        out.append(r)
    return out


def test_one_step_per_view(world):
    pipe = Pipeline(world, load_models=False)
    steps = feed(pipe, [("chair", 40, 0.9), (None, 20, 0), ("table", 30, 0.8), (None, 20, 0), ("monitor", 30, 0.7)])
    assert [s.observation.cls for s in steps] == ["chair", "table", "monitor"]
    assert [s.observation.n_frames for s in steps] == [40, 30, 30]
    ob = steps[0].observation
    assert ob.detections[0].p == pytest.approx(0.9)
    assert ob.detections[0].probs["chair"] == pytest.approx(0.9)
    rec = step_record(world, steps[-1])
    assert rec["step"] == 2 and rec["detections"][0]["class"] == "monitor"
    assert abs(sum(rec["node_g"]) - 1) < 1e-9


def test_short_spurious_views_are_dropped_and_gaps_tolerated(world):
    pipe = Pipeline(world, load_models=False)
    # 2 frames of a "bicycle" are spurious; a 5-frame gap (0.17 s < 0.3 s) inside the chair view is tolerated
    steps = feed(pipe, [("bicycle", 2, 0.9), (None, 30, 0), ("chair", 20, 0.9), (None, 5, 0), ("chair", 20, 0.9)])
    assert len(steps) == 1 and steps[0].observation.n_frames == 45
    assert pipe.segmenter.dropped_views == 1


def test_low_confidence_detections_do_not_make_views(world):
    pipe = Pipeline(world, load_models=False)
    assert feed(pipe, [("chair", 60, 0.3)]) == []


def test_long_view_is_cut(world):
    pipe = Pipeline(world, load_models=False, config=PipelineConfig(max_view_s=1.0))
    steps = feed(pipe, [("chair", 100, 0.9)])
    assert len(steps) == 4  # 3 cuts of 31 frames (1 s) plus the last 7 at the end


def test_frame_policy_steps_every_frame(world):
    pipe = Pipeline(world, load_models=False, config=PipelineConfig(step_policy="frame"))
    steps = feed(pipe, [("chair", 5, 0.9), (None, 3, 0)])
    assert len(steps) == 5


def test_scene_vector_is_averaged_and_fused(world):
    w = world.with_labels(["laboratory", "garage", "classroom"])
    pipe = Pipeline(w, load_models=False)
    steps = feed(pipe, [("chair", 10, 0.9)], scene=np.array([0.8, 0.1, 0.1]))
    s = steps[0].step
    assert s.fusion == "applied"
    assert s.supernode_g[0] > s.supernode[0]  # evidence for the laboratory
    assert steps[0].pose.scene_label == "laboratory"
    assert steps[0].pose.supernode_id == "laboratory"


@pytest.mark.parametrize("det,needle", [
    (Detection("piano", 0.9), "unknown class 'piano'"),
    (Detection("chair", float("nan")), "not finite"),
    (Detection("chair", 1.7), "outside [0, 1]"),
    (Detection("", 0.5), "is not a name"),
])
def test_bad_detection_is_rejected_without_changing_state(world, det, needle):
    pipe = Pipeline(world, load_models=False)
    feed(pipe, [("chair", 10, 0.9)])
    before = pipe.localizer.prior.copy()
    with pytest.raises(PipelineInputError, match=needle.replace("[", r"\[").replace("]", r"\]")):
        pipe.localize([det], None, None, t=10.0)
    np.testing.assert_array_equal(pipe.localizer.prior, before)


def test_bad_scene_vector_rejected(world):
    pipe = Pipeline(world, load_models=False)
    with pytest.raises(PipelineInputError, match="expected 3 probabilities"):
        pipe.localize([], np.array([0.5, 0.5]), None, t=0.0)
    with pytest.raises(PipelineInputError, match="finite"):
        pipe.localize([], np.array([np.nan, 0.5, 0.5]), None, t=0.0)
    with pytest.raises(PipelineInputError, match="outside"):
        pipe.localize([], np.array([-0.5, 0.5, 0.5]), None, t=0.0)


def test_truth_from_another_world_is_a_clear_error(world):
    pipe = Pipeline(world, load_models=False)
    with pytest.raises(PipelineInputError, match="does not belong to the map"):
        for k in range(20):
            pipe.localize([Detection("chair", 0.9)], None, None, t=k / 30, truth={"supernode": "kitchen"})
        pipe.flush()


# The sim's start time (semloc.sim.record.T0_NS) and 39 more, a frame period apart: float64 rounds a
# 1.7e9 s stamp to 2.4e-7 s, so a gap of exactly 0.3 s reads a little more than 0.3 on some of them.
EPOCHS_NS = [1_700_000_000_000_000_000 + k * 100_000_000 for k in range(40)]


def feed_stamps(pipe, plan, t_of):
    """plan: [(class or None, n_frames)] at p 0.9; frame k at time t_of(k). Returns the steps' frame counts."""
    out, k = [], 0
    for cls, n in plan:
        for _ in range(n):
            dets = [Detection(cls, 0.9, {cls: 0.9, "door": 0.1})] if cls else []
            r = pipe.localize(dets, None, heading=0.0, t=t_of(k), seq=k)
            if r.stepped:
                out.append(r.observation.n_frames)
            k += 1
    r = pipe.flush()
    if r is not None:
        out.append(r.observation.n_frames)
    return out


@pytest.mark.parametrize("epoch_ns", EPOCHS_NS)
def test_a_gap_of_exactly_view_gap_s_does_not_end_the_view_whatever_the_epoch(world, epoch_ns):
    """docs/model.md §11 "Equal times": at 10 Hz two frames without the class are a gap of exactly 0.3 s
    (view_gap_s), which does not close the view; three are 0.4 s, which does. Stamps as the drivers make
    them (ns → s)."""
    pipe = Pipeline(world, load_models=False)
    at = lambda k: (epoch_ns + k * 100_000_000) / 1e9  # noqa: E731
    assert feed_stamps(pipe, [("chair", 5), (None, 2), ("chair", 5), (None, 3), ("chair", 5)], at) == [12, 5]


def summed(start: float, period: float):
    """Times start, start + period, ... summed in floats frame by frame (a driver that adds its period)."""
    ts = [start]
    def at(k):
        while len(ts) <= k:
            ts.append(ts[-1] + period)
        return ts[k]
    return at


@pytest.mark.parametrize("start", [0.0, 0.05, 0.7, 1.3, 12.5, 100.0, 1.7e9])
def test_a_view_is_cut_at_exactly_max_view_s_whatever_the_epoch(world, start):
    """A view that has lasted max_view_s (6 s: 60 periods at 10 Hz) is closed with that frame: 61 frames,
    then the rest. Stamps summed in floats from the start (0.1 added 60 times is 5.999999999999998 s)."""
    pipe = Pipeline(world, load_models=False)
    assert feed_stamps(pipe, [("chair", 70)], summed(start, 0.1)) == [61, 9]


def test_min_view_s_drops_views_seen_over_less_time_whatever_the_frame_rate(world):
    """docs/model.md §11: min_view_s bounds the time from a view's first to last sighting, so a flicker of 3
    frames is dropped at 30 Hz (0.067 s) as it is at 10 Hz by min_view_frames alone; 0 leaves it to frames."""
    at30 = lambda k: k / 30  # noqa: E731
    plan = [("chair", 3), (None, 30), ("table", 7), (None, 30), ("monitor", 6), (None, 30)]
    assert feed_stamps(Pipeline(world, load_models=False, config=PipelineConfig(min_view_s=0.0)), plan, at30) == [3, 7, 6]
    timed = Pipeline(world, load_models=False, config=PipelineConfig(min_view_s=0.2))
    assert feed_stamps(timed, plan, at30) == [7]  # 7 frames span 0.2 s; 6 span 0.167 s
    assert timed.segmenter.dropped_views == 2


@pytest.mark.parametrize("epoch_ns", EPOCHS_NS)
def test_min_view_s_of_exactly_the_span_keeps_the_view_whatever_the_epoch(world, epoch_ns):
    """Three frames at 10 Hz span exactly 0.2 s: min_view_s 0.2 keeps them on every epoch (§11 "Equal times"),
    so at 10 Hz it drops nothing that min_view_frames 3 keeps."""
    pipe = Pipeline(world, load_models=False, config=PipelineConfig(min_view_s=0.2))
    at = lambda k: (epoch_ns + k * 100_000_000) / 1e9  # noqa: E731
    assert feed_stamps(pipe, [("chair", 3), (None, 5), ("table", 2), (None, 5)], at) == [3]


def test_min_view_s_is_checked_like_every_setting():
    from semloc.core import ParamError

    with pytest.raises(ParamError, match="min_view_s"):
        PipelineConfig().updated({"min_view_s": -0.1})
