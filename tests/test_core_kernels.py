"""The fused loops (semloc.core.kernels) give the numpy formulation's results within 1e-12.

Random maps and random step sequences (hypothesis, the strategies of
test_core_properties), every option that changes the step path: semantics on
and off, kidnap mixing, feedback, both multi-object models, missing
bearings, steps without heading, scene or detections, lost steps, ties
(uniform starts), and evidence at levels >= 2 on the bundled building.
"""
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semloc.core import Detection, SemanticLocalizer, kernels, load_map

from test_core_properties import steps, worlds

pytestmark = pytest.mark.skipif(not kernels.available(), reason="numba not installed (SEMLOC_NO_JIT or no numba)")

TOL = 1e-12


def assert_same(ra, rb):
    assert ra.lost == rb.lost and ra.fusion == rb.fusion and ra.assigned == rb.assigned
    assert list(ra.label_index) == list(rb.label_index)
    for la, lb in zip(ra.levels, rb.levels):
        np.testing.assert_allclose(la.p, lb.p, rtol=0, atol=TOL)
        np.testing.assert_allclose(la.p_g, lb.p_g, rtol=0, atol=TOL)
        assert (la.map, la.tie, la.map_g, la.tie_g) == (lb.map, lb.tie, lb.map_g, lb.tie_g), la.name


@settings(max_examples=120, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fused_loops_equal_the_numpy_formulation(data):
    world = data.draw(worlds())
    for semantic in (True, False):
        fast = SemanticLocalizer(world, semantic=semantic, fast=True)
        ref = SemanticLocalizer(world, semantic=semantic, fast=False)
        assert fast.fast and not ref.fast
        for dets, heading, scene in data.draw(steps(world)):
            assert_same(fast.step(dets, heading, scene), ref.step(dets, heading, scene))


def test_lost_step_and_recovery_are_the_same(uc3m_path):
    world = load_map(uc3m_path)
    world.params = world.params.updated({"eps_obs": 0.0})
    fast, ref = SemanticLocalizer(world, fast=True, initial_node=0), SemanticLocalizer(world, fast=False, initial_node=0)
    lost = []
    for det in ([Detection("whiteboard", 1.0, probs={"whiteboard": 1.0})], [Detection("chair", 0.9)], []):
        ra, rb = fast.step(det, 0.2), ref.step(det, 0.2)
        assert_same(ra, rb)
        lost.append(ra.lost)
    assert lost == [True, False, False]  # a whiteboard two rooms away from certainty at node 0: Eq. 1 sums to 0


def test_level_evidence_and_levels_above_the_supernodes(building_path):
    world = load_map(building_path)
    floors = len(world.levels[2].ids)
    fast, ref = SemanticLocalizer(world, fast=True), SemanticLocalizer(world, fast=False)
    rng = np.random.default_rng(3)
    for k in range(25):
        det = [Detection(world.objects[int(rng.integers(world.C))], float(rng.uniform(0.4, 1.0)))]
        heading = float(rng.uniform(-3, 3))
        scene = rng.dirichlet(np.ones(world.K))
        ev = {2: rng.dirichlet(np.ones(floors))} if k % 3 == 0 else None
        assert_same(fast.step(det, heading, scene, level_evidence=ev), ref.step(det, heading, scene, level_evidence=ev))


def test_results_a_caller_keeps_are_never_overwritten(uc3m_path):
    """The fused path recycles node arrays of earlier steps only when no caller holds them."""
    world = load_map(uc3m_path)
    loc = SemanticLocalizer(world, fast=True)
    kept = [loc.step([Detection("chair", 0.9)], 0.1, np.array([0.6, 0.2, 0.2])) for _ in range(3)]
    copies = [(r.node.copy(), r.node_g.copy()) for r in kept]
    for k in range(10):
        loc.step([Detection(["table", "door", "monitor"][k % 3], 0.8)], 0.3 * k, np.array([0.2, 0.2, 0.6]))
    for r, (p, pg) in zip(kept, copies):
        np.testing.assert_array_equal(r.node, p)
        np.testing.assert_array_equal(r.node_g, pg)


@pytest.mark.parametrize("kappa", [0.0, 0.3, 2.0, 10.0, 60.0, 700.0])
def test_the_guc_kernel_is_exp_to_its_error_bound(kappa):
    """kernels.guc_pass's exp in plain arithmetic against numpy's exp over the whole range of
    Δθ − β, and NaN where an edge has no β (docs/model.md §3): relative error within 1e-13, or within
    2^m · 5e-16 where the m squarings (κ > 25) amplify it; κ = 700 takes the loop of squarings (m > 12)."""
    rng = np.random.default_rng(3)
    beta = np.concatenate([rng.uniform(-np.pi, np.pi, 20000), [0.0, np.pi, -np.pi, np.nan]])
    kcos, ksin = kappa * np.cos(beta), np.where(np.isnan(beta), 0.0, kappa * np.sin(beta))
    for delta in (0.0, 1.0, np.pi, -2.5):
        g = np.empty_like(beta)
        kernels.guc_pass(kcos, ksin, np.cos(delta), np.sin(delta), kappa, kernels.squarings(kappa), g)
        ref = np.exp(kcos * np.cos(delta) + ksin * np.sin(delta) - kappa)
        ok = ~np.isnan(beta)
        assert np.isnan(g[~ok]).all()
        rtol = max(1e-13, 2.0 ** kernels.squarings(kappa) * 5e-16)
        np.testing.assert_allclose(g[ok], ref[ok], rtol=rtol, atol=1e-300)
        assert (g[ok] <= 1.0 + 1e-15).all() and (g[ok] >= 0.0).all()
