"""Hand-computed expectations for every equation of docs/model.md §2–9."""
import math

import numpy as np
import pytest

from semloc.core import Detection, SemanticLocalizer, parse_map
from semloc.core.detection import class_vector
from semloc.core.model import (abstract, build_transitions, fuse, guc, map_estimate,
                               most_confident, observation_likelihood, propagate)
from semloc.core.scene import cooccurrence, reclassify


def tiny_world(**params):
    """Two rooms: A = {0 chair, 1 door}, B = {2 door, 3 table}; chain 0-1-2-3."""
    doc = {
        "semloc_map": 1,
        "objects": ["door", "chair", "table"],
        "scenes": ["lab", "garage"],
        "supernodes": [{"id": "A"}, {"id": "B"}],
        "nodes": [
            {"id": 0, "supernode": "A", "object": "chair"},
            {"id": 1, "supernode": "A", "object": "door", "kind": "door"},
            {"id": 2, "supernode": "B", "object": "door", "kind": "door"},
            {"id": 3, "supernode": "B", "object": "table"},
        ],
        "edges": [{"from": 0, "to": 1, "bearing": 0.5, "bearing_back": -0.5}, {"from": 1, "to": 2}, {"from": 2, "to": 3}],
        "params": params,
    }
    return parse_map(doc)


# §2 -------------------------------------------------------------------------
def test_transitions_rows_sum_to_one_and_match_definition():
    tr = build_transitions(3, np.array([0, 1, 1, 2]), np.array([1, 0, 2, 1]), p_stay=0.2)
    A = tr.dense()  # A[j, i] = a_ji
    np.testing.assert_allclose(A, [[0.2, 0.8, 0.0], [0.4, 0.2, 0.4], [0.0, 0.8, 0.2]])
    np.testing.assert_allclose(A.sum(axis=1), 1.0)


def test_isolated_node_keeps_all_its_mass():
    tr = build_transitions(2, np.array([], dtype=int), np.array([], dtype=int), p_stay=0.2)
    np.testing.assert_allclose(tr.dense(), np.eye(2))


# §3 -------------------------------------------------------------------------
def test_guc_hand_computed():
    # ε + (1 − ε)·exp(κ(cos(Δθ − β) − 1)) with κ = 2, ε = 0.05, Δθ = π/2, β = 0
    expected = 0.05 + 0.95 * math.exp(2.0 * (math.cos(math.pi / 2) - 1.0))
    assert guc(math.pi / 2, 0.0) == pytest.approx(expected)
    assert guc(0.3, 0.3) == pytest.approx(1.0)
    assert guc(math.pi, 0.0) == pytest.approx(0.05 + 0.95 * math.exp(-4.0))
    # no heading measurement, or no β: 1
    assert guc(None, 0.7) == 1.0
    assert guc(1.0, float("nan")) == 1.0


# §4 -------------------------------------------------------------------------
def test_top_class_only_detection_vector_and_likelihood():
    q = class_vector(Detection("chair", 0.7), ["door", "chair", "table"])
    np.testing.assert_allclose(q, [0.15, 0.7, 0.15])
    lik = observation_likelihood(q, np.array([1, 0, 2]), eps_o=0.05)
    np.testing.assert_allclose(lik, [0.95 * 0.7 + 0.05 / 3, 0.95 * 0.15 + 0.05 / 3, 0.95 * 0.15 + 0.05 / 3])


def test_most_confident_detection_first_on_tie():
    assert most_confident([0.4, 0.9, 0.9, 0.1]) == 1


# §5 -------------------------------------------------------------------------
def test_node_filter_one_step_hand_computed():
    w = tiny_world()
    loc = SemanticLocalizer(w, semantic=False)
    res = loc.step([Detection("chair", 0.8)])  # a chair, no heading
    # Prediction from uniform: a_ji columns: node 0 gets 0.25*(0.2 + 0.4); 1: 0.25*(0.8+0.2+0.4);
    # 2: 0.25*(0.4+0.2+0.8); 3: 0.25*(0.4+0.2)
    pred = 0.25 * np.array([0.6, 1.4, 1.4, 0.6])
    q = np.array([0.1, 0.8, 0.1])
    lik = 0.95 * q[[1, 0, 0, 2]] + 0.05 / 3
    expected = pred * lik / (pred * lik).sum()
    np.testing.assert_allclose(res.node, expected)
    np.testing.assert_allclose(res.node_g, expected)  # semantics off
    np.testing.assert_allclose(res.supernode, [expected[:2].sum(), expected[2:].sum()])


def test_guc_enters_the_prediction_per_edge():
    w = tiny_world()
    loc = SemanticLocalizer(w, semantic=False, initial_node=0)
    loc.step([], heading=0.0)
    res = loc.step([], heading=0.5)  # Δθ = 0.5 = β_01
    # from the first (prediction) step the prior is [0.2, 0.8, 0, 0]; now Δθ = 0.5:
    g_stay = guc(0.5, 0.0)
    g01, g10 = guc(0.5, 0.5), guc(0.5, -0.5)
    p0 = np.array([0.2, 0.8, 0.0, 0.0])
    pred = np.array([p0[0] * 0.2 * g_stay + p0[1] * 0.4 * g10,
                     p0[0] * 0.8 * g01 + p0[1] * 0.2 * g_stay,
                     p0[1] * 0.4 * 1.0,  # edge 1→2 has no β: GUC = 1
                     0.0])
    np.testing.assert_allclose(res.node, pred / pred.sum())
    assert res.delta_theta == pytest.approx(0.5)


def test_prediction_step_without_detection_is_pure_prediction():
    w = tiny_world()
    loc = SemanticLocalizer(w, semantic=False, initial_node=3)
    res = loc.step([])
    np.testing.assert_allclose(res.node, [0, 0, 0.8, 0.2])


def test_zero_likelihood_resets_to_uniform_and_reports_lost():
    w = tiny_world(eps_obs=0.0)
    loc = SemanticLocalizer(w, initial_node=0)
    # certainty of a table (probs vector) seen from node 0: only node 3 is a table,
    # but node 3 is two hops away -> the product is 0 everywhere.
    res = loc.step([Detection("table", 1.0, probs={"table": 1.0})])
    assert res.lost
    np.testing.assert_allclose(res.node, 0.25)
    assert not np.isnan(res.node_g).any()
    assert res.fusion == "lost"


def test_kidnap_recovery_mixing():
    w = tiny_world(alpha=0.1)
    loc = SemanticLocalizer(w, semantic=False, initial_node=3)
    res = loc.step([])
    np.testing.assert_allclose(res.node, 0.9 * np.array([0, 0, 0.8, 0.2]) + 0.1 / 4)


# §6 -------------------------------------------------------------------------
def test_abstraction_and_ties():
    p = np.array([0.1, 0.4, 0.4, 0.1])
    np.testing.assert_allclose(abstract(p, np.array([0, 0, 1, 1]), 2), [0.5, 0.5])
    assert map_estimate(p) == (1, True)
    assert map_estimate(np.array([0.2, 0.5, 0.3])) == (1, False)
    assert map_estimate(np.array([0.5, 0.5 - 1e-10]))[1] is True  # within 1e-9 is a tie


# §7 -------------------------------------------------------------------------
def test_cooccurrence_laplace_and_reclassification_hand_computed():
    Cm = cooccurrence(np.array([[3, 0], [1, 1]]))  # C = 2 classes, K = 2 scenes
    np.testing.assert_allclose(Cm, [[4 / 6, 1 / 3], [2 / 6, 2 / 3]])
    P0 = np.array([0.5, 0.5])
    L = 0.9 * Cm[0] + 0.1 / 2
    np.testing.assert_allclose(reclassify(P0, Cm, [(0, 0.9)]), L * P0 / (L * P0).sum())
    L2 = L * (0.6 * Cm[1] + 0.4 / 2)
    np.testing.assert_allclose(reclassify(P0, Cm, [(0, 0.9), (1, 0.6)]), L2 * P0 / (L2 * P0).sum())
    np.testing.assert_allclose(reclassify(np.array([0.3, 0.7]), Cm, []), [0.3, 0.7])


# §9 -------------------------------------------------------------------------
def test_fusion_and_propagation_hand_computed():
    P_S = np.array([0.5, 0.5])
    w = np.array([0.8, 0.5])  # S0 labelled (P(ξ = label) = 0.8), S1 unlabelled with K = 2
    P_SG, ok = fuse(P_S, w)
    assert ok
    np.testing.assert_allclose(P_SG, [0.4 / 0.65, 0.25 / 0.65])
    p = np.array([0.1, 0.4, 0.5, 0.0])
    pg = propagate(p, np.array([0, 0, 1, 1]), P_S, P_SG)
    np.testing.assert_allclose(pg, [0.1 * P_SG[0] / 0.5, 0.4 * P_SG[0] / 0.5, 0.5 * P_SG[1] / 0.5, 0.0])


def test_fusion_zero_denominator_keeps_prior():
    P_SG, ok = fuse(np.array([0.3, 0.7]), np.array([0.0, 0.0]))
    assert not ok
    np.testing.assert_allclose(P_SG, [0.3, 0.7])


def test_propagation_is_zero_where_supernode_has_no_mass():
    pg = propagate(np.array([0.0, 0.0, 0.6, 0.4]), np.array([0, 0, 1, 1]), np.array([0.0, 1.0]), np.array([0.0, 1.0]))
    np.testing.assert_allclose(pg, [0, 0, 0.6, 0.4])


def test_empty_scene_vector_has_no_effect():
    w = tiny_world()
    a = SemanticLocalizer(w).step([Detection("chair", 0.8)], scene=None)
    np.testing.assert_allclose(a.node_g, a.node)
    np.testing.assert_allclose(a.supernode_g, a.supernode)
    assert a.fusion == "none"


def test_unlabelled_supernodes_get_uniform_weight():
    w = tiny_world()
    a = SemanticLocalizer(w).step([Detection("chair", 0.8)], scene=np.array([0.9, 0.1]))
    # no label yet: every w_m = 1/K -> no effect
    np.testing.assert_allclose(a.supernode_g, a.supernode)


def test_preset_label_is_fused_with_eq5():
    doc_world = tiny_world()
    w = doc_world.with_labels(["lab", None])
    loc = SemanticLocalizer(w)
    res = loc.step([], scene=np.array([0.9, 0.1]))
    P_S = res.supernode
    expected = P_S * np.array([0.9, 0.5]) / (P_S * np.array([0.9, 0.5])).sum()
    np.testing.assert_allclose(res.supernode_g, expected)
    np.testing.assert_allclose(res.node_g.sum(), 1.0)


def test_feedback_mode_uses_fused_posterior_as_prior():
    w = tiny_world().with_labels(["lab", "garage"])
    fb = SemanticLocalizer(w, params=w.params.updated({"feedback": True}))
    nofb = SemanticLocalizer(w)
    s = np.array([0.9, 0.1])
    r1f, r1 = fb.step([], scene=s), nofb.step([], scene=s)
    np.testing.assert_allclose(r1f.node_g, r1.node_g)
    np.testing.assert_allclose(fb.prior, r1f.node_g)
    np.testing.assert_allclose(nofb.prior, r1.node)


# §8 -------------------------------------------------------------------------
def test_label_assigned_after_exactly_n_assign_frames():
    w = tiny_world(n_assign=3, tau_assign=0.5)
    loc = SemanticLocalizer(w, initial_node=0)
    scene = np.array([0.2, 0.8])  # says "garage"
    for k in range(2):
        res = loc.step([Detection("chair", 0.95)], scene=scene)
        assert res.assigned is None and loc.labels == [None, None]
    res = loc.step([Detection("chair", 0.95)], scene=scene)
    assert res.assigned == (0, 1)
    assert loc.labels == [1, None]
    assert res.labels == [1, None]
    # in force from this same step's fusion: S0 weighted by P(garage | O) = 0.8, S1 by 1/K
    P_S = res.supernode
    np.testing.assert_allclose(res.supernode_g, P_S * [0.8, 0.5] / (P_S * [0.8, 0.5]).sum())


def test_label_sum_of_logs_first_on_tie():
    w = tiny_world(n_assign=2)
    loc = SemanticLocalizer(w, initial_node=0)
    loc.step([Detection("chair", 0.95)], scene=np.array([0.9, 0.1]))
    res = loc.step([Detection("chair", 0.95)], scene=np.array([0.1, 0.9]))
    assert res.assigned == (0, 0)  # log .9 + log .1 on both: a tie -> the first scene


def test_buffer_emptied_when_mass_drops_below_tau():
    w = tiny_world(n_assign=3, tau_assign=0.6)
    loc = SemanticLocalizer(w)
    scene = np.array([0.1, 0.9])
    r1 = loc.step([Detection("chair", 0.95)], scene=scene)  # a chair: room A is likely
    assert r1.supernode[0] >= 0.6 and len(loc._buffer) == 1
    r2 = loc.step([Detection("door", 0.6)], scene=scene)  # a door, still in A
    assert r2.supernode[0] >= 0.6 and len(loc._buffer) == 2
    r3 = loc.step([Detection("table", 0.9)], scene=scene)  # a table: the mass spreads over both rooms
    assert r3.supernode.max() < 0.6
    assert loc._buffer == [] and loc.labels == [None, None]
    assert r3.assigned is None


def test_buffer_emptied_by_a_step_without_scene():
    w = tiny_world(n_assign=2)
    loc = SemanticLocalizer(w, initial_node=0)
    loc.step([Detection("chair", 0.95)], scene=np.array([0.1, 0.9]))
    loc.step([Detection("chair", 0.95)], scene=None)
    res = loc.step([Detection("chair", 0.95)], scene=np.array([0.1, 0.9]))
    assert res.assigned is None  # only one vector since the interruption


# levels >= 2 -----------------------------------------------------------------
def test_level_evidence_propagates_to_every_level_below(building_path):
    from semloc.core import load_map

    w = load_map(building_path)
    loc = SemanticLocalizer(w)
    floor = np.array([0.9, 0.1])
    res = loc.step([], level_evidence={2: floor})
    lv = res.levels[2]
    expected = lv.p * floor / (lv.p * floor).sum()
    np.testing.assert_allclose(lv.p_g, expected)
    # the rooms and nodes below keep their ratios within each floor
    rooms = res.levels[1]
    f_of_room = w.levels[1].parent
    ratio = expected / lv.p
    np.testing.assert_allclose(rooms.p_g, rooms.p * ratio[f_of_room])
    np.testing.assert_allclose(res.node_g.sum(), 1.0)
    np.testing.assert_allclose(res.levels[3].p_g, [1.0])


# §14 -------------------------------------------------------------------------
def _visit(loc, scene, n):
    return [loc.step([Detection("chair", 0.95)], scene=np.array(scene)) for _ in range(n)]


def test_labels_frozen_by_default_even_against_strong_evidence():
    loc = SemanticLocalizer(tiny_world(n_assign=3), initial_node=0)
    _visit(loc, [0.1, 0.9], 3)  # a bad first visit: garage
    assert loc.labels == [1, None]
    assert all(r.assigned is None for r in _visit(loc, [0.99, 0.01], 50))
    assert loc.labels == [1, None]


def test_relabel_after_n_r_vectors_beyond_the_margin_only():
    loc = SemanticLocalizer(tiny_world(n_assign=3, relabel=True, relabel_n=5, relabel_margin=1.0), initial_node=0)
    _visit(loc, [0.1, 0.9], 3)
    assert loc.labels == [1, None]
    # mean log-ratio log(0.6 / 0.4) = 0.41 < δ_r: never revised
    assert all(r.assigned is None for r in _visit(loc, [0.6, 0.4], 20))
    # log(0.9 / 0.1) = 2.2 > δ_r: the window of the last 5 turns after 3 more such vectors (2 weak ones left)
    res = _visit(loc, [0.9, 0.1], 5)
    got = [k for k, r in enumerate(res) if r.assigned is not None]
    mean_at = lambda j: (j * math.log(9) + (5 - j) * math.log(1.5)) / 5  # noqa: E731
    first = min(j for j in range(1, 6) if mean_at(j) > 1.0)
    assert got == [first - 1] and res[first - 1].assigned == (0, 0) and loc.labels[0] == 0


def test_relabel_never_touches_a_preset_label():
    w = tiny_world(n_assign=3, relabel=True, relabel_n=3, relabel_margin=0.5)
    w = w.with_labels(["garage", None])
    loc = SemanticLocalizer(w, initial_node=0)
    assert loc.labels == [1, None]
    assert all(r.assigned is None for r in _visit(loc, [0.99, 0.01], 20))
    assert loc.labels == [1, None]


# §9 unlabelled_weight ---------------------------------------------------------
def _fused_once(rule, scene):
    """One step seeing a door (in both rooms) with room A preset "lab" and B unlabelled."""
    w = tiny_world(unlabelled_weight=rule, n_assign=1000).with_labels(["lab", None])
    r = SemanticLocalizer(w).step([Detection("door", 0.95)], scene=np.array(scene))
    return r.supernode, r.supernode_g


@pytest.mark.parametrize("scene", [[0.9, 0.1], [0.2, 0.8], [0.5, 0.5]])
@pytest.mark.parametrize("rule", ["uniform", "max"])
def test_unlabelled_weight_is_eq5_with_the_documented_weight(rule, scene):
    P, PG = _fused_once(rule, scene)
    u = 1.0 / 2 if rule == "uniform" else max(scene)
    w = np.array([scene[0], u])
    np.testing.assert_allclose(PG, P * w / (P * w).sum())


def test_max_rule_never_favours_a_label_over_an_unlabelled_room():
    P, PG_uniform = _fused_once("uniform", [0.9, 0.1])
    _, PG_max = _fused_once("max", [0.9, 0.1])
    assert PG_uniform[0] > P[0] + 0.05  # the paper's rule: the agreeing label pulls the posterior to room A
    np.testing.assert_allclose(PG_max, P)  # max: an agreeing label is worth no more than no label
    _, PG_against = _fused_once("max", [0.1, 0.9])
    assert PG_against[0] < P[0] - 0.05  # but a disagreeing label still counts against its room


def test_unlabelled_weight_refuses_an_unknown_rule():
    with pytest.raises(Exception, match="unlabelled_weight"):
        tiny_world(unlabelled_weight="mean")
