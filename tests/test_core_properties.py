"""Property tests (hypothesis): posteriors sum to 1 at every level, never NaN,
propagation preserves within-supernode ratios."""
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from semloc.core import Detection, SemanticLocalizer, parse_map
from semloc.core.model import propagate


@st.composite
def worlds(draw):
    n_sup = draw(st.integers(1, 4))
    per = [draw(st.integers(1, 4)) for _ in range(n_sup)]
    objects = ["door", "chair", "table", "lamp"]
    scenes = ["s0", "s1", "s2"][: draw(st.integers(1, 3))]
    nodes, edges = [], []
    nid = 0
    firsts = []
    for m, k in enumerate(per):
        ids = list(range(nid, nid + k))
        firsts.append(ids[0])
        for i in ids:
            nodes.append({"id": i, "supernode": f"S{m}", "object": draw(st.sampled_from(objects[1:]))})
        for a, b in zip(ids, ids[1:]):
            edges.append({"from": a, "to": b, "bearing": draw(st.floats(-3.1, 3.1)) if draw(st.booleans()) else None})
        nid += k
    # doors joining consecutive rooms
    for m in range(n_sup - 1):
        d = nid
        nodes.append({"id": d, "supernode": f"S{m}", "object": "door", "kind": "door"})
        edges.append({"from": firsts[m], "to": d})
        edges.append({"from": d, "to": firsts[m + 1]})
        nid += 1
    for e in edges:
        if e.get("bearing") is None:
            e.pop("bearing", None)
    labels = [draw(st.sampled_from([None] + scenes)) for _ in range(n_sup)]
    sups = [{"id": f"S{m}", **({"scene": lab} if lab else {})} for m, lab in enumerate(labels)]
    params = {"p_stay": draw(st.floats(0.0, 1.0)), "alpha": draw(st.sampled_from([0.0, 0.05])),
              "feedback": draw(st.booleans()), "n_assign": draw(st.integers(1, 3)),
              "eps_obs": draw(st.sampled_from([0.0, 0.05])), "multi_object": draw(st.sampled_from(["single", "product"]))}
    return parse_map({"semloc_map": 1, "objects": objects, "scenes": scenes, "supernodes": sups,
                      "nodes": nodes, "edges": edges, "params": params})


def prob_vectors(n):
    return st.lists(st.floats(0.0, 1.0), min_size=n, max_size=n).map(
        lambda v: (np.array(v) / sum(v)) if sum(v) > 0 else np.full(n, 1.0 / n))


@st.composite
def steps(draw, world):
    out = []
    for _ in range(draw(st.integers(1, 12))):
        dets = []
        for _ in range(draw(st.integers(0, 3))):
            c = draw(st.integers(0, world.C - 1))
            p = draw(st.floats(0.0, 1.0))
            probs = draw(prob_vectors(world.C)) if draw(st.booleans()) else None
            probs = None if probs is None else dict(zip(world.objects, probs))
            dets.append(Detection(world.objects[c], p, probs))
        heading = draw(st.one_of(st.none(), st.floats(-10, 10)))
        scene = draw(st.one_of(st.none(), prob_vectors(world.K)))
        out.append((dets, heading, scene))
    return out


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_posteriors_sum_to_one_and_never_nan(data):
    world = data.draw(worlds())
    for semantic in (True, False):
        loc = SemanticLocalizer(world, semantic=semantic)
        for dets, heading, scene in data.draw(steps(world)):
            res = loc.step(dets, heading, scene)
            for lv in res.levels:
                for p in (lv.p, lv.p_g):
                    assert np.all(np.isfinite(p))
                    assert np.all(p >= 0)
                    assert abs(p.sum() - 1.0) < 1e-9


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_propagation_preserves_within_supernode_ratios(data):
    n = data.draw(st.integers(2, 8))
    of = np.array(data.draw(st.lists(st.integers(0, 2), min_size=n, max_size=n)))
    p = data.draw(prob_vectors(n))
    P_S = np.bincount(of, weights=p, minlength=3)
    w = np.array(data.draw(st.lists(st.floats(0.01, 1.0), min_size=3, max_size=3)))
    P_SG = P_S * w / (P_S * w).sum()
    pg = propagate(p, of, P_S, P_SG)
    for m in range(3):
        idx = np.flatnonzero(of == m)
        if P_S[m] > 1e-12 and len(idx) > 1:
            np.testing.assert_allclose(pg[idx] / pg[idx].sum(), p[idx] / p[idx].sum(), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.bincount(of, weights=pg, minlength=3), P_SG, atol=1e-12)
