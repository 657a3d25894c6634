"""The hierarchical semantic filter: docs/model.md §5 (Eq. 1), §6 (Eq. 2), §8, §9 (Eqs. 5, 6).

    loc = SemanticLocalizer(world)
    res = loc.step(detections=[Detection("chair", 0.9)], heading=0.3,
                   scene=np.array([0.7, 0.1, 0.2]))
    res.node, res.node_g, res.supernode, res.supernode_g, res.map_supernode_g
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Mapping, Optional, Sequence

import numpy as np

from semloc.core import kernels
from semloc.core.detection import Detection, ProbabilityError, class_vector
from semloc.core.maps import WorldMap
from semloc.core.model import (Transitions, abstract, build_transitions, fuse, guc, map_estimate, most_confident,
                               observation_likelihood, predict, propagate, wrap_angle)
from semloc.core.params import Params


@dataclass
class LevelEstimate:
    """Posterior at one level, without (``p``) and with (``p_g``) semantics."""

    name: str
    ids: list
    p: np.ndarray
    p_g: np.ndarray
    map: int
    map_g: int
    tie: bool
    tie_g: bool


@dataclass
class StepResult:
    levels: list[LevelEstimate]
    label_index: np.ndarray  # scene index per supernode, -1 = unlabelled
    lost: bool = False
    fusion: str = "none"  # "applied", "none" (no scene posterior / semantics off), "degenerate" (Eq. 5 denominator 0), "lost"
    assigned: Optional[tuple[int, int]] = None  # (supernode, scene) labelled at this step
    delta_theta: Optional[float] = None

    @property
    def labels(self) -> list[Optional[int]]:
        """Scene index per supernode (None = unlabelled) as of this step."""
        return [None if k < 0 else int(k) for k in self.label_index]

    # Level 0 and 1 shortcuts.
    @property
    def node(self) -> np.ndarray:
        return self.levels[0].p

    @property
    def node_g(self) -> np.ndarray:
        return self.levels[0].p_g

    @property
    def supernode(self) -> np.ndarray:
        return self.levels[1].p

    @property
    def supernode_g(self) -> np.ndarray:
        return self.levels[1].p_g

    @property
    def map_node(self) -> int:
        return self.levels[0].map

    @property
    def map_node_g(self) -> int:
        return self.levels[0].map_g

    @property
    def map_supernode(self) -> int:
        return self.levels[1].map

    @property
    def map_supernode_g(self) -> int:
        return self.levels[1].map_g


def world_transitions(world: WorldMap, p_stay: float, derive_bearing: bool = False) -> Transitions:
    """§2/§3 transitions of a map: both directions of each undirected edge,
    with β from ``bearing`` (a→b) and ``bearing_back`` (b→a)."""
    idx = world.node_index
    E = len(world.edges)
    a = np.fromiter((idx[e.a] for e in world.edges), dtype=np.int64, count=E)
    b = np.fromiter((idx[e.b] for e in world.edges), dtype=np.int64, count=E)
    nan = float("nan")
    fwd = np.array([nan if e.bearing is None else e.bearing for e in world.edges], dtype=float)
    back = np.array([nan if e.bearing_back is None else e.bearing_back for e in world.edges], dtype=float)
    if derive_bearing:  # documented option: β_ji = h_i − h_j when both headings are known
        h = np.array([nan if n.heading is None else n.heading for n in world.nodes], dtype=float)
        fwd = np.where(np.isnan(fwd), wrap_angle(h[b] - h[a]), fwd)
        back = np.where(np.isnan(back), wrap_angle(h[a] - h[b]), back)
    return build_transitions(world.N, np.concatenate([a, b]), np.concatenate([b, a]),
                             np.concatenate([fwd, back]), p_stay=p_stay)


def check_weights(w, n: int, what: str) -> np.ndarray:
    """A vector of ``n`` finite non-negative weights (likelihoods up to a factor), or ProbabilityError."""
    try:
        v = np.asarray(w, dtype=float)
    except (TypeError, ValueError):
        raise ProbabilityError(f"{what}: weights must be numbers") from None
    if v.shape != (n,):
        raise ProbabilityError(f"{what}: {v.size} weight(s) of shape {v.shape} for {n} entities "
                               f"(one weight per entity, in map order)")
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        bad = int(np.flatnonzero(~np.isfinite(v) | (v < 0))[0])
        raise ProbabilityError(f"{what}: weight {bad} is {v[bad]!r}; weights must be finite and >= 0")
    return v


class SemanticLocalizer:
    """HMM node filter + abstraction + scene assignment + semantic fusion.

    ``semantic=False`` runs the HMM and abstraction only (P^G = P).
    ``fast``: use the fused loops of :mod:`semloc.core.kernels` (default: for maps
    of at least ``kernels.MIN_NODES`` nodes, when numba is available); False
    runs the numpy formulation. Both give the same results within 1e-12.
    """

    def __init__(self, world: WorldMap, params: Optional[Params] = None, semantic: bool = True,
                 initial_node=None, transitions: Optional[Transitions] = None, fast: Optional[bool] = None):
        self.world = world
        self.params = params or world.params
        self.semantic = semantic
        self.tr = transitions or world_transitions(world, self.params.p_stay, self.params.derive_bearing)
        want = world.N >= kernels.MIN_NODES if fast is None else bool(fast)
        self.fast = want and kernels.available()
        self._w = None if self.fast else np.empty_like(self.tr.a)
        self._levels = world.levels
        self._sizes = [len(lv.ids) for lv in self._levels]
        self._ones_C = np.ones(world.C)
        self._g = None  # per-entry GUC buffer of the fused loops
        self._pool: list = []  # node-length arrays of earlier steps that nobody else holds any more
        small = np.int32 if max(world.N, world.C, max(self._sizes)) < 2 ** 31 else np.int64
        self._node_class = world.node_class.astype(small)
        self._of_node = self._levels[1].of_node.astype(small)
        self._counts1 = np.bincount(self._levels[1].of_node, minlength=self._sizes[1]).astype(float)
        self._ones_M = np.ones(self._sizes[1])
        self.reset(initial_node)

    # ---------------------------------------------------------------- state
    def reset(self, initial_node=None, keep_labels: bool = True, prior: Optional[np.ndarray] = None) -> None:
        """Back to global localization (uniform), certainty at ``initial_node``, or a given
        ``prior`` over the nodes (e.g. :func:`semloc.core.pose.position_prior`; docs/model.md §5)."""
        N = self.world.N
        if prior is not None:
            if initial_node is not None:
                raise ProbabilityError("reset: give an initial node or a prior, not both")
            self.prior = check_weights(prior, N, "reset prior")
            z = self.prior.sum()
            if z <= 0.0:
                raise ProbabilityError("reset prior: every node has probability 0")
            self.prior = self.prior / z
        elif initial_node is None:
            self.prior = np.full(N, 1.0 / N)
        else:
            self.prior = np.zeros(N)
            self.prior[self.world.find_node(initial_node)] = 1.0
        self.prev_heading: Optional[float] = None
        self._buffer_owner: Optional[int] = None
        self._buffer: list[np.ndarray] = []
        self._revision: dict[int, list[np.ndarray]] = {}  # §14: recent log P(ξ|O) of learned-label supernodes
        if not keep_labels or not hasattr(self, "_labels"):
            self._labels = np.array([-1 if k is None else k for k in self.world.preset_labels()], dtype=np.int64)
            self._preset = self._labels >= 0

    def set_params(self, params: Params) -> None:
        """New model parameters from the next step on (ROS dynamic_reconfigure); the
        transitions are rebuilt when ``p_stay`` or ``derive_bearing`` change."""
        old = self.params
        self.params = params
        if (params.p_stay, params.derive_bearing) != (old.p_stay, old.derive_bearing):
            self.tr = world_transitions(self.world, params.p_stay, params.derive_bearing)
            self._w = None if self.fast else np.empty_like(self.tr.a)

    @property
    def labels(self) -> list[Optional[int]]:
        """Scene index of each supernode's label (preset or learned), None where unlabelled."""
        return [None if k < 0 else int(k) for k in self._labels]

    def label_names(self) -> list[Optional[str]]:
        return [None if k is None else self.world.scenes[k] for k in self.labels]

    def world_with_labels(self) -> WorldMap:
        """The map with the scene labels learned so far (for save_map)."""
        return self.world.with_labels(self.label_names())

    # ----------------------------------------------------------------- step
    def likelihood_table(self, detections: Sequence[Detection]) -> Optional[np.ndarray]:
        """docs/model.md §4 per object class: P(b | s_i) = table[obj(i)], shape (C,).
        None for a prediction step (no detection: P(b|s) = 1)."""
        if not detections:
            return None
        eps, objects = self.params.eps_obs, self.world.objects
        for d in detections:
            if d.cls not in self.world.object_index:
                raise ProbabilityError(f"detection of unknown class {d.cls!r}; the map's are {', '.join(objects)}")
        C = self.world.C
        if self.params.multi_object == "product":  # option: independent detections multiply
            table = np.ones(C)
            for d in detections:
                table *= (1.0 - eps) * class_vector(d, objects) + eps / C
            return table
        d = detections[most_confident([d.p for d in detections])]
        return (1.0 - eps) * class_vector(d, objects) + eps / C

    def likelihood(self, detections: Sequence[Detection]) -> Optional[np.ndarray]:
        """docs/model.md §4: P(b | s_i) for every node, shape (N,); None for a prediction step."""
        table = self.likelihood_table(detections)
        return None if table is None else table[self.world.node_class]

    def predict(self, delta_theta: Optional[float]) -> np.ndarray:
        """Σ_j P'(s_j)·a_ji·GUC_ji for every i (the sum of Eq. 1)."""
        return predict(self.tr, self.prior, delta_theta, self.params.kappa, self.params.eps_guc, out=self._w)

    def step(self, detections: Sequence[Detection] = (), heading: Optional[float] = None,
             scene: Optional[np.ndarray] = None, level_evidence: Optional[Mapping[int, np.ndarray]] = None) -> StepResult:
        """One observation step.

        detections: this frame's detections (§4); heading: the robot's heading
        (rad), Δθ_t is its change since the previous step's heading (§3; no
        previous heading → GUC = 1); scene: P(ξ | O) of this frame over the
        map's scenes (§7), or None; level_evidence: optional extra evidence
        {level: weights over that level's entities, in map order} at any level
        (0 = nodes, 1 = supernodes, >= 2 above; §9, §13). A weight vector of the
        wrong length, or with a negative or non-finite weight, is a
        ProbabilityError naming its level (nothing is changed then).
        """
        prm = self.params
        N = self.world.N
        level_evidence = self.check_evidence(level_evidence)
        delta = None
        if heading is not None and self.prev_heading is not None:
            delta = float(wrap_angle(heading - self.prev_heading))
        self.prev_heading = heading

        # §5, Eq. 1, and §6, Eq. 2 to level 1. The fused loops leave the node vector unnormalized
        # (``raw``, divided by ``z`` in the last pass below); the numpy formulation normalizes here.
        table = self.likelihood_table(detections)
        raw = z = None
        if self.fast:
            raw, z, P1, lost = self._eq1_fused(delta, table)
            post = None if raw is not None else np.full(N, 1.0 / N)
        else:
            post = self.predict(delta)
            if table is not None:
                post = post * table[self.world.node_class]
            z = post.sum()
            lost = bool(not np.isfinite(z) or z <= 0.0)
            if lost:
                post = np.full(N, 1.0 / N)
            else:
                post = post / z
                if prm.alpha > 0.0:
                    post = (1.0 - prm.alpha) * post + prm.alpha / N
            P1 = abstract(post, self._levels[1].of_node, self._sizes[1])
        if lost:
            P1 = abstract(post, self._levels[1].of_node, self._sizes[1])
        P_up = self._abstract_up(P1, 1)  # levels 1, 2, ...

        # §8 scene assignment, then §9 fusion (Eq. 5) at level 1
        assigned = None
        fusion = "none"
        P_SG = None
        if self.semantic and not lost and scene is not None:
            scene = np.asarray(scene, dtype=float)
            assigned = self._assign(P1, scene)
            lab = self._labels
            u = float(scene.max()) if self.params.unlabelled_weight == "max" else 1.0 / self.world.K
            w = np.where(lab >= 0, scene[np.maximum(lab, 0)], u)
            P_SG, ok = fuse(P1, w)
            fusion = "applied" if ok else "degenerate"
            if not ok:
                P_SG = None
        else:
            self._clear_buffers()

        # Eq. 6 to the nodes (and, for the fused loops, the normalization and both node MAPs in one pass)
        node_map = node_map_g = None
        if raw is not None:
            post, post_g, node_map, node_map_g = self._finish_fused(raw, z, P1, P_SG)
        elif P_SG is not None:
            post_g = propagate(post, self._levels[1].of_node, P1, P_SG)
        else:
            post_g = post
        P = [post] + P_up
        P_G = P if P_SG is None else [post_g] + self._abstract_up(P_SG, 1)

        # level evidence (§9 for levels >= 2, §13 at any level), fused at its level and propagated to the nodes
        if self.semantic and not lost:
            for lvl in sorted(level_evidence or {}, reverse=True):
                lv = self._levels[lvl]
                P_l = P_G[lvl]
                P_lG, ok = fuse(P_l, np.asarray(level_evidence[lvl], dtype=float))
                if ok:
                    post_g = propagate(post_g, lv.of_node, P_l, P_lG)
                    P_G = self._abstract_all(post_g)
                    node_map_g = None
                    fusion = "applied"
        if lost:
            fusion = "lost"

        self.prior = post_g if (prm.feedback and self.semantic) else post
        levels = []
        for n, (lv, p, pg) in enumerate(zip(self._levels, P, P_G)):
            m, tie = node_map if (n == 0 and node_map is not None) else map_estimate(p, prm.tie_tol)
            if pg is p:
                mg, tie_g = m, tie
            elif n == 0 and node_map_g is not None:
                mg, tie_g = node_map_g
            else:
                mg, tie_g = map_estimate(pg, prm.tie_tol)
            levels.append(LevelEstimate(lv.name, lv.ids, p, pg, m, mg, tie, tie_g))
        return StepResult(levels, self._labels.copy(), lost, fusion, assigned, delta)

    def belief(self) -> StepResult:
        """The current prior (after a reset, or the next step's prior) as a StepResult:
        every level abstracted from it (Eq. 2), no fusion (P^G = P), ``fusion: "none"``."""
        P = self._abstract_all(self.prior.copy())
        levels = []
        for lv, p in zip(self._levels, P):
            m, tie = map_estimate(p, self.params.tie_tol)
            levels.append(LevelEstimate(lv.name, lv.ids, p, p, m, m, tie, tie))
        return StepResult(levels, self._labels.copy(), False, "none")

    def check_evidence(self, level_evidence: Optional[Mapping[int, np.ndarray]]) -> dict:
        """{level: weight vector} checked against the map's levels (docs/model.md §13)."""
        out = {}
        for lvl, w in (level_evidence or {}).items():
            if isinstance(lvl, bool) or not isinstance(lvl, (int, np.integer)) or not 0 <= lvl < len(self._levels):
                raise ProbabilityError(f"level evidence: level {lvl!r} is not one of the map's levels "
                                       f"0..{len(self._levels) - 1} ({', '.join(lv.name for lv in self._levels)})")
            out[int(lvl)] = check_weights(w, self._sizes[lvl], f"level evidence at level {lvl} "
                                                               f"({self._levels[lvl].name})")
        return out

    # ------------------------------------------------------- fused loops
    def _eq1_fused(self, delta: Optional[float], table: Optional[np.ndarray]):
        """Eq. 1 before normalization and Eq. 2 to level 1, normalized and mixed (kidnap α), in three
        passes over the entries (:mod:`semloc.core.kernels`). Returns (raw (N,) or None when the
        step is lost, z, P(S) (M,), lost)."""
        prm, tr, N = self.params, self.tr, self.world.N
        use_guc = delta is not None
        g = self._g
        if use_guc:
            kcos, ksin = tr.kernel_factors(prm.kappa)
            if g is None:
                g = self._g = np.empty_like(tr.a)
            kernels.guc_pass(kcos, ksin, math.cos(delta), math.sin(delta), float(prm.kappa),
                             kernels.squarings(float(prm.kappa)), g)  # NaN (no β) stays NaN
        g_stay = float(guc(delta, 0.0, prm.kappa, prm.eps_guc)) if use_guc else 1.0  # β_jj = 0
        use_lik = table is not None
        out = self._node_array()
        P_raw = np.zeros(self._sizes[1])
        kernels.eq1_pass(tr.AT.indptr, tr.AT.indices, tr.a, g if use_guc else tr.a, use_guc, float(prm.eps_guc),
                         tr.stay, g_stay, self.prior, table if use_lik else self._ones_C, self._node_class,
                         use_lik, self._of_node, P_raw, out)
        z = float(P_raw.sum())
        if not np.isfinite(z) or z <= 0.0:
            return None, z, None, True
        P1 = P_raw / z
        if prm.alpha > 0.0:
            P1 = (1.0 - prm.alpha) * P1 + prm.alpha * self._counts1 / N
        return out, z, P1, False

    def _finish_fused(self, raw: np.ndarray, z: float, P_S: np.ndarray, P_SG: Optional[np.ndarray]):
        """P(s) = raw / z (then kidnap mixing) in place, P(s^G) by Eq. 6 when ``P_SG`` is given, and
        the MAP node and tie flag of each, in one pass. Returns (P(s), P(s^G), (k, tie), (k_g, tie_g))."""
        tol = self.params.tie_tol

        def estimate(p, k, best, second):  # docs/model.md §6: the first state within tol of the maximum
            if second >= best - tol:  # a tie: find the first tied state (one more pass, only on ties)
                return int(np.flatnonzero(p >= best - tol)[0]), True
            return int(k), False

        if P_SG is None:
            k, best, second, _, _, _ = kernels.finish_pass(raw, z, float(self.params.alpha), self._of_node,
                                                          self._ones_M, False, raw)
            return raw, raw, estimate(raw, k, best, second), None
        ratio = np.divide(P_SG, P_S, out=np.zeros_like(P_SG), where=P_S > 0)
        out_g = self._node_array()
        k, best, second, kg, bestg, secondg = kernels.finish_pass(raw, z, float(self.params.alpha), self._of_node,
                                                                 ratio, True, out_g)
        return raw, out_g, estimate(raw, k, best, second), estimate(out_g, kg, bestg, secondg)

    def _node_array(self) -> np.ndarray:
        """A node-length array for this step's output: one of an earlier step's that no caller
        holds any more (reference count), else a new one. Reusing memory that is already mapped
        saves the page faults of a fresh 8 MB array per step at 10^6 nodes; an array a caller
        still holds (a StepResult it kept) is never reused."""
        for k, arr in enumerate(self._pool):
            if sys.getrefcount(arr) <= 3:  # the pool's list, the loop variable, getrefcount's argument
                del self._pool[k]
                self._pool.append(arr)
                return arr
        arr = np.empty(self.world.N)
        self._pool.append(arr)
        del self._pool[:-6]
        return arr

    def _abstract_up(self, p_level: np.ndarray, level: int) -> list[np.ndarray]:
        """Eq. 2 applied upward from ``level``: [P at level, level + 1, ...]."""
        out = [p_level]
        for lv, n in zip(self._levels[level:-1], self._sizes[level + 1:]):
            out.append(abstract(out[-1], lv.parent, n))
        return out

    def _abstract_all(self, p_nodes: np.ndarray) -> list[np.ndarray]:
        return [p_nodes] + self._abstract_up(abstract(p_nodes, self._levels[1].of_node, self._sizes[1]), 1)

    # ------------------------------------------------------------- §8 helpers
    def _clear_buffers(self) -> None:
        self._buffer_owner, self._buffer = None, []

    def _assign(self, P_S: np.ndarray, scene: np.ndarray) -> Optional[tuple[int, int]]:
        """docs/model.md §8: buffer log P(ξ|O) for the unlabelled MAP supernode while
        P(S_m*) ≥ τ_a; after n_a vectors label it with the argmax of their sum."""
        m, _ = map_estimate(P_S, self.params.tie_tol)  # the MAP supernode of §6 (first of the tied states)
        if self._labels[m] >= 0 or P_S[m] < self.params.tau_assign:
            self._clear_buffers()
            if self.params.relabel and self._labels[m] >= 0 and P_S[m] >= self.params.tau_assign:
                return self._revise(m, scene)
            return None
        if self._buffer_owner != m:  # every other buffer is emptied
            self._buffer_owner, self._buffer = m, []
        with np.errstate(divide="ignore"):
            self._buffer.append(np.log(scene))
        if len(self._buffer) < self.params.n_assign:
            return None
        k = int(np.argmax(np.sum(self._buffer, axis=0)))  # first on a tie
        self._labels[m] = k
        self._clear_buffers()
        return (m, k)

    #: floor of a scene probability in the §14 revision sums: one frame's zero cannot decide alone
    REVISION_FLOOR = 1e-6

    def _revise(self, m: int, scene: np.ndarray) -> Optional[tuple[int, int]]:
        """docs/model.md §14: keep the last n_r vectors log max(P(ξ|O), floor) of the confident, labelled
        supernode m (learned labels only); relabel m with scene k when their mean log-evidence for k
        exceeds that for the label by more than δ_r."""
        if self._preset[m]:
            return None
        win = self._revision.setdefault(m, [])
        win.append(np.log(np.maximum(scene, self.REVISION_FLOOR)))
        n = self.params.relabel_n
        if len(win) > n:
            del win[:len(win) - n]
        if len(win) < n:
            return None
        mean = np.mean(win, axis=0)
        k, lab = int(np.argmax(mean)), int(self._labels[m])  # first on a tie
        if k == lab or mean[k] - mean[lab] <= self.params.relabel_margin:
            return None
        self._labels[m] = k
        del self._revision[m]
        return (m, k)
