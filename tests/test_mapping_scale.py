"""docs/model.md §16 "Odometry scale": the odometry's scale error estimated from depth while objects are
tracked, and the pose graph's odometry divided by it."""
import math

import numpy as np
import pytest

from semloc.core import Detection
from semloc.core.geometry import world_to_camera
from semloc.mapping import MapBuilder, MappingConfig
from semloc.mapping.posegraph import ScaleEstimator, Stop, rescaled

OBJECTS = ["chair", "table", "monitor", "door", "shelf"]


def _approaches(k, rng, n_obj=5, depth_noise=0.02):
    """A robot driving up to ``n_obj`` objects in turn (2.5 m straight at each, 5 Hz, 0.5 m/s), its odometry
    reporting k m per metre (heading exact). Yields (t, true pose, odometry pose, object, true object xy)."""
    t, true_xy, odo_xy = 0.0, np.zeros(2), np.zeros(2)
    for j in range(n_obj):
        yaw = float(rng.uniform(-math.pi, math.pi))
        u = np.array([math.cos(yaw), math.sin(yaw)])
        obj = true_xy + 3.5 * u + rng.normal(0, 0.05, 2)
        for _ in range(26):
            yield t, (*true_xy, yaw), (*odo_xy, yaw), OBJECTS[j % len(OBJECTS)], obj, rng.normal(0, depth_noise, 2)
            true_xy, odo_xy, t = true_xy + 0.1 * u, odo_xy + 0.1 * k * u, t + 0.2
        t += 5.0  # a transit with nothing in view


@pytest.mark.parametrize("k", [0.95, 1.0, 1.04])
def test_the_estimate_recovers_the_scale_from_tracked_objects(k):
    rng = np.random.default_rng(11)
    e = ScaleEstimator()
    for t, tp, op, cls, obj, noise in _approaches(k, rng):
        q = np.array(op[:2]) + (obj - np.array(tp[:2])) + noise  # the true offset placed with the odometry pose
        e.add(t, {cls: (op[:2], tuple(q))})
    est, motion, runs = e.scale()
    assert runs == 5 and motion > 5.0
    assert est == pytest.approx(k, abs=0.005)


def test_a_jump_to_another_object_of_the_class_is_not_read_as_scale():
    """Two chairs 1 m apart taken in turn by the detector: without splitting the run at the jump, the
    estimate would follow the jump; the runs are split and the scale stays right."""
    e = ScaleEstimator()
    for i in range(30):
        p = (0.1 * i, 0.0)
        q = (4.0 if i < 15 else 5.0, 0.0)  # fixed objects, odometry exact; the second is farther along
        e.add(0.2 * i, {"chair": (p, q)})
    assert e.scale()[0] == pytest.approx(1.0, abs=1e-9)
    e2 = ScaleEstimator(max_jump=10.0)
    for i in range(30):
        e2.add(0.2 * i, {"chair": ((0.1 * i, 0.0), (4.0 if i < 15 else 5.0, 0.0))})
    assert abs(e2.scale()[0] - 1.0) > 0.1  # what the split prevents


def test_a_few_runs_on_a_moving_point_do_not_skew_the_estimate():
    """The median of the runs' slopes, not the pooled sums: nine approaches at k = 1.04, then two long runs
    whose point slides 0.5 m per metre driven (depth on a wrong surface; 0.05 m per frame, within max_jump).
    Pooled sums follow the two long runs; the median keeps the nine."""
    rng = np.random.default_rng(5)
    e = ScaleEstimator()
    runs: dict = {}
    t = 0.0
    for t, tp, op, cls, obj, noise in _approaches(1.04, rng, n_obj=9):
        q = np.array(op[:2]) + (obj - np.array(tp[:2])) + noise
        e.add(t, {cls: (op[:2], tuple(q))})
        runs.setdefault((cls, round(t // 10.0)), []).append((*op[:2], *q))
    for j in range(2):
        t += 5.0
        for i in range(60):  # 6 m of odometry each
            p, q = (100.0 + 0.1 * i, 10.0 * j), (104.0 + 0.05 * i, 10.0 * j)
            e.add(t, {"table": (p, q)})
            runs.setdefault(("slide", j), []).append((*p, *q))
            t += 0.2
    est, _, n = e.scale()
    assert n == 11 and len(runs) == 11
    assert est == pytest.approx(1.04, abs=0.005)
    sxy = sxx = 0.0  # the pooled sums over the same eleven runs
    for r in runs.values():
        a = np.array(r)
        pc, qc = a[:, :2] - a[:, :2].mean(axis=0), a[:, 2:] - a[:, 2:].mean(axis=0)
        sxy, sxx = sxy + float((pc * qc).sum()), sxx + float((pc * pc).sum())
    assert 1.0 / (1.0 - sxy / sxx) > 1.5


def test_without_motion_there_is_no_estimate():
    e = ScaleEstimator()
    for i in range(50):  # turning in place
        e.add(0.2 * i, {"chair": ((0.0, 0.0), (2.0, 0.01 * (i % 3)))})
    assert e.scale() == (1.0, 0.0, 0)


def test_rescaled_keeps_the_first_stop_and_moves_observations_with_their_stops():
    stops = [Stop("chair", (1.0, 1.0, 0.0), (2.0, 1.0), 0.0, 0.0), Stop("table", (3.1, 1.0, 0.5), (4.1, 1.5), 5.0, 2.1),
             Stop("door", (0.0, 0.0, 0.0), (0.5, 0.0), 0.0, 0.0, tour=1)]
    out = rescaled(stops, {0: 1.05})
    assert out[0].pose == stops[0].pose and out[0].obs == stops[0].obs
    assert out[1].pose[:2] == pytest.approx((1.0 + 2.1 / 1.05, 1.0))
    assert out[1].pose[2] == 0.5
    assert np.subtract(out[1].obs, out[1].pose[:2]) == pytest.approx(np.subtract(stops[1].obs, stops[1].pose[:2]))
    assert out[1].travelled == pytest.approx(2.0)
    assert out[2] == stops[2]  # another tour, no scale given


def _build(k, cfg=None):
    """MapBuilder frames of the approaches: detections in the optical frame from the true geometry, poses
    from the scaled odometry."""
    rng = np.random.default_rng(5)
    b = MapBuilder(OBJECTS, ["laboratory"], cfg)
    truth = {}
    for seq, (t, tp, op, cls, obj, noise) in enumerate(_approaches(k, rng)):
        truth[cls] = obj
        rel = np.array(op[:2]) + (obj - np.array(tp[:2])) + noise  # where depth puts it, in the odometry frame
        pos = world_to_camera(np.array([rel[0], rel[1], 0.5]), op)
        dist = float(np.hypot(*(obj - np.array(tp[:2]))))
        dets = [Detection(cls, 0.95, position=tuple(float(x) for x in pos))] if dist <= 8.0 else []
        b.add_frame(t, dets, op, seq)
    b.flush()
    return b, truth


def _errors(world, truth):
    """Each built node's distance (m) from its true place after one rigid alignment (docs/mapping.md)."""
    from semloc.mapping.register import fit_rigid

    names = sorted(n.object for n in world.nodes)
    pos = {n.object: n.position for n in world.nodes}
    X, Y = np.array([pos[a] for a in names], dtype=float), np.array([truth[a] for a in names])
    R, t = fit_rigid(X, Y)
    return np.linalg.norm(X @ R.T + t - Y, axis=1)


def test_the_builder_divides_the_odometry_by_the_measured_scale():
    b, truth = _build(1.05)
    sc = b.scales()[0]
    assert sc["applied"] and sc["scale"] == pytest.approx(1.05, abs=0.005)
    w = b.world()
    assert w.N == 5
    assert _errors(w, truth).max() < 0.03
    plain, _ = _build(1.05, MappingConfig(scale_fit=False))
    assert plain.scales() == {}
    assert _errors(plain.world(), truth).min() > 0.04  # what it corrects (12 m of driving, 5 % long)


def test_an_estimate_beyond_scale_max_is_not_applied():
    b, _ = _build(1.05, MappingConfig(scale_max=0.02))
    sc = b.scales()[0]
    assert sc["estimate"] == pytest.approx(1.05, abs=0.005)
    assert not sc["applied"] and sc["scale"] == 1.0
