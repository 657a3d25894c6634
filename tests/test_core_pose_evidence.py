"""docs/model.md §13 (external evidence at any level) and §15 (metric pose, pose → prior), by hand."""
import math

import numpy as np
import pytest

from semloc.core import Detection, Params, ProbabilityError, SemanticLocalizer, parse_map
from semloc.core.pose import YAW_UNKNOWN_VAR, convex_hull, metric_pose, pose_moments, position_prior, room_outlines
from semloc.pipeline import Pipeline, PipelineConfig, PipelineInputError

POS = [[0.0, 0.0], [2.0, 0.0], [4.0, 0.0], [4.0, 3.0]]


def world(positions=True, headings=(0.0, None, math.pi / 2, math.pi), **params):
    """Two rooms: A = {0 chair, 1 door}, B = {2 door, 3 table}; chain 0-1-2-3; positions on an L."""
    nodes = [{"id": 0, "supernode": "A", "object": "chair"}, {"id": 1, "supernode": "A", "object": "door"},
             {"id": 2, "supernode": "B", "object": "door"}, {"id": 3, "supernode": "B", "object": "table"}]
    for n, xy, h in zip(nodes, POS, headings):
        if positions:
            n["position"] = xy
        if h is not None:
            n["heading"] = h
    doc = {"semloc_map": 2 if positions else 1, "objects": ["door", "chair", "table"], "scenes": ["lab", "garage"],
           "supernodes": [{"id": "A", "scene": "lab"}, {"id": "B"}], "nodes": nodes,
           "edges": [{"from": 0, "to": 1}, {"from": 1, "to": 2}, {"from": 2, "to": 3}], "params": params}
    return parse_map(doc)


# §15 ------------------------------------------------------------------------
def test_metric_pose_is_the_posterior_mean_with_the_mixture_covariance():
    p = np.array([0.5, 0.5, 0.0, 0.0])
    mp = metric_pose(world(), p, Params(pose_sigma=0.5))
    assert mp.position == pytest.approx((1.0, 0.0))
    # Σ = Σ_i p_i (x_i − μ)(x_i − μ)ᵀ + σ² I: two points 2 m apart → var x = 1, plus 0.25
    np.testing.assert_allclose(mp.covariance, [[1.25, 0.0], [0.0, 0.25]])
    assert mp.frame == "map"
    # yaw: node 1 has no heading, so the circular mean is over node 0 alone: h = 0, R = 1
    assert mp.yaw == pytest.approx(0.0) and mp.yaw_variance == pytest.approx(0.2 ** 2)


def test_metric_pose_map_choice_and_circular_yaw():
    p = np.array([0.1, 0.0, 0.6, 0.3])
    mu, cov, yaw, var = pose_moments(POS, p, [0.0, math.nan, math.pi / 2, math.pi], "map", 0.0, 0.0)
    np.testing.assert_allclose(mu, POS[2])  # the MAP node's position
    d = np.array(POS) - POS[2]
    np.testing.assert_allclose(cov, (d * p[:, None]).T @ d)  # the spread about it
    assert yaw == pytest.approx(math.pi / 2)
    r = 0.1 * math.cos(-math.pi / 2) + 0.6 + 0.3 * math.cos(math.pi / 2)  # Σ p_i cos(h_i − yaw) / w_H
    assert var == pytest.approx(-2 * math.log(r))
    mu, _, yaw, var = pose_moments(POS, p, [0.0, math.nan, math.pi / 2, math.pi], "mean", 0.0, 0.0)
    np.testing.assert_allclose(mu, np.array(p) @ np.array(POS))
    c = 0.1 * np.exp(0j) + 0.6 * np.exp(1j * math.pi / 2) + 0.3 * np.exp(1j * math.pi)
    assert yaw == pytest.approx(np.angle(c)) and var == pytest.approx(-2 * math.log(abs(c)))


def test_yaw_unknown_without_headings_and_none_without_positions():
    mp = metric_pose(world(headings=(None,) * 4), np.full(4, 0.25))
    assert mp.yaw is None and mp.yaw_variance == YAW_UNKNOWN_VAR
    # opposite headings with equal mass: no direction, the variance is capped at that of a uniform angle
    _, _, _, var = pose_moments(POS[:2], [0.5, 0.5], [0.0, math.pi], "mean", 0.0, 0.0)
    assert var == YAW_UNKNOWN_VAR
    assert metric_pose(world(positions=False), np.full(4, 0.25)) is None


def test_position_prior_is_a_gaussian_over_node_distances():
    p = position_prior(POS, (1.9, 0.2), np.zeros((2, 2)), sigma=0.5)
    assert int(np.argmax(p)) == 1 and p.sum() == pytest.approx(1.0)
    d2 = ((np.array(POS) - [1.9, 0.2]) ** 2).sum(axis=1)
    expected = np.exp(-0.5 * d2 / 0.25)
    np.testing.assert_allclose(p, expected / expected.sum())
    # a covariance widens it; σ = 0 and no covariance puts everything on the nearest node
    wide = position_prior(POS, (1.9, 0.2), np.eye(2) * 4.0, sigma=0.5)
    assert wide.max() < p.max()
    np.testing.assert_array_equal(position_prior(POS, (3.9, 2.0), None, sigma=0.0), [0, 0, 0, 1])
    # far from every node: no underflow, the nearest one wins
    far = position_prior(POS, (1e4, 1e4), None, sigma=0.1)
    assert far[3] == pytest.approx(1.0)
    with pytest.raises(ProbabilityError, match="positive semi-definite"):
        position_prior(POS, (0, 0), [[-1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(ProbabilityError, match="two finite numbers"):
        position_prior(POS, (math.nan, 0))


def test_room_outlines_cover_their_nodes():
    w = world()
    outlines = room_outlines(w, margin=0.5)
    assert len(outlines) == 2
    for m, poly in enumerate(outlines):
        pts = np.array(POS)[w.node_supernode == m]
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        assert np.all(pts >= lo) and np.all(pts <= hi)
    hull = convex_hull([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    assert len(hull) == 4 and [0.5, 0.5] not in hull.tolist()


# §13 ------------------------------------------------------------------------
def test_evidence_at_the_node_level_is_eq5_on_the_nodes():
    loc = SemanticLocalizer(world())
    w = np.array([1.0, 3.0, 1.0, 1.0])
    res = loc.step([Detection("door", 0.9)], level_evidence={0: w})
    expected = res.node * w / (res.node * w).sum()
    np.testing.assert_allclose(res.node_g, expected)
    np.testing.assert_allclose(res.supernode_g, [expected[:2].sum(), expected[2:].sum()])
    assert res.fusion == "applied"


def test_evidence_at_the_room_level_composes_with_the_scene():
    loc = SemanticLocalizer(world())
    scene = np.array([0.8, 0.2])  # room A is labelled lab: w_scene = (0.8, 1/K = 0.5)
    ev = np.array([0.25, 1.0])
    res = loc.step([Detection("door", 0.9)], scene=scene, level_evidence={1: ev})
    ws = np.array([0.8, 0.5])
    PS = res.supernode
    expected_S = PS * ws * ev / (PS * ws * ev).sum()
    np.testing.assert_allclose(res.supernode_g, expected_S)
    sup = np.array([0, 0, 1, 1])
    np.testing.assert_allclose(res.node_g, res.node * (expected_S / PS)[sup])


def test_evidence_of_the_wrong_length_or_value_is_refused_before_anything_changes():
    loc = SemanticLocalizer(world())
    prior = loc.prior.copy()
    with pytest.raises(ProbabilityError, match="1 weight.*for 2 entities"):
        loc.step([], level_evidence={1: np.array([0.5])})  # once silently broadcast
    with pytest.raises(ProbabilityError, match="weight 1 is"):
        loc.step([], level_evidence={0: [1.0, -1.0, 1.0, 1.0]})
    with pytest.raises(ProbabilityError, match="level 5 is not one of the map's levels"):
        loc.step([], level_evidence={5: [1.0]})
    np.testing.assert_array_equal(loc.prior, prior)
    res = loc.step([], level_evidence={1: np.zeros(2)})  # degenerate: skipped (§9), P^G = P
    np.testing.assert_allclose(res.node_g, res.node)


def test_pipeline_evidence_by_ids_multiplies_until_the_next_step():
    w = world(positions=False)
    pipe = Pipeline(w, load_models=False, config=PipelineConfig(step_policy="frame"))
    pipe.add_evidence("supernode", [0.5], ids=["B"], default=1.0)
    v = pipe.add_evidence(1, [0.5, 1.0])
    np.testing.assert_allclose(v, [0.5, 0.5] / np.float64(0.5))  # (0.5·1, 1·0.5), scaled to max 1
    res = pipe.localize([Detection("door", 0.9)], None, None, 0.0)
    np.testing.assert_allclose(res.step.supernode_g, res.step.supernode)  # equal weights: nothing moves
    assert pipe.evidence == {}
    pipe.add_evidence("room", [4.0], ids=["A"], default=1.0)
    res = pipe.localize([Detection("door", 0.9)], None, None, 1.0)
    PS = res.step.supernode
    np.testing.assert_allclose(res.step.supernode_g, PS * [4, 1] / (PS * [4, 1]).sum())
    with pytest.raises(PipelineInputError, match="not in the map"):
        pipe.add_evidence("supernode", [1.0], ids=["nowhere"])
    with pytest.raises(PipelineInputError, match="not one of the map's levels"):
        pipe.add_evidence("floor", [1.0])
    with pytest.raises(PipelineInputError, match="3 weight"):
        pipe.add_evidence("node", [1.0, 1.0, 1.0])


def test_pipeline_reset_at_position_and_metric_pose_on_the_result():
    pipe = Pipeline(world(), load_models=False)
    prior = pipe.reset_at_position((3.8, 2.9), np.eye(2) * 0.01)
    assert int(np.argmax(prior)) == 3
    np.testing.assert_allclose(pipe.localizer.prior, prior)
    pipe.update(config=pipe.config.updated({"step_policy": "frame"}))
    res = pipe.localize([Detection("table", 0.9)], None, None, 0.0)
    pose = res.pose
    assert pose.node_id == 3 and pose.frame == "map"
    mp = metric_pose(pipe.world, res.step.node_g, pipe.params)
    assert pose.position == mp.position and pose.covariance == mp.covariance and pose.yaw == mp.yaw
    with pytest.raises(PipelineInputError, match="has no node positions"):
        Pipeline(world(positions=False), load_models=False).reset_at_position((0, 0))


def test_set_params_rebuilds_the_transitions():
    loc = SemanticLocalizer(world())
    loc.set_params(loc.params.updated({"p_stay": 0.9}))
    np.testing.assert_allclose(loc.tr.stay, 0.9)
    res = loc.step([])
    fresh = SemanticLocalizer(world(p_stay=0.9)).step([])
    np.testing.assert_allclose(res.node, fresh.node)


def test_evidence_and_new_params_give_the_same_on_the_fused_loops():
    from semloc.core import kernels

    if not kernels.available():
        pytest.skip("numba not installed")
    out = []
    for fast in (False, True):
        loc = SemanticLocalizer(world(), fast=fast)
        loc.set_params(loc.params.updated({"p_stay": 0.7, "alpha": 0.2}))
        loc.step([Detection("door", 0.9)], heading=0.1, level_evidence={0: np.array([1.0, 2.0, 3.0, 4.0])})
        res = loc.step([Detection("table", 0.8)], heading=0.6, scene=np.array([0.3, 0.7]),
                       level_evidence={1: np.array([1.0, 2.0])})
        out.append((res.node, res.node_g, loc.belief().node))
    for a, b in zip(*out):
        np.testing.assert_allclose(a, b, atol=1e-12)
