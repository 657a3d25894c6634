"""The HMM's pieces: transitions (docs/model.md §2), GUC (§3), observation likelihood (§4).

Conventions: N nodes, C object classes. Transition entries are stored as the
sparse matrix ``AT`` = Aᵀ in CSR form, so that row i lists the predecessors j
of node i and the prediction Σ_j P'(s_j)·a_ji·GUC_ji is one ``AT @ P'``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import scipy.sparse as sp


def wrap_angle(a):
    """Wrap radians to (-π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a, dtype=float), 2 * np.pi)


@dataclass
class Transitions:
    """a_ji and β_ji for every stored pair (j → i) (docs/model.md §2, §3).

    The staying probabilities a_jj (β_jj = 0) are the vector ``stay``; the
    moves j → i (i ≠ j) are the CSR matrix ``AT`` (a_ji at [i, j], so row i
    lists the predecessors of i) with ``beta`` aligned with ``AT.data`` (NaN
    where an edge has none). The GUC factors are precomputed per entry by
    :meth:`prepare` so that one step costs a few vector passes over E.
    """

    stay: np.ndarray  # a_jj
    AT: sp.csr_matrix  # a_ji, i != j
    a: np.ndarray  # a_ji aligned with AT.data
    beta: np.ndarray  # β_ji aligned with AT.data, NaN = missing
    kappa: float = float("nan")
    eps_g: float = float("nan")

    def prepare(self, kappa: float, eps_g: float) -> None:
        """Cache κ·cos β, κ·sin β, a·(1 − ε_g)·e^(−κ) and a·ε_g per entry.

        GUC·a = a·ε + a·(1 − ε)·e^(−κ)·exp(κ cos β cos Δθ + κ sin β sin Δθ);
        a missing β gets the factors (0, 0, 0, a) so that its weight is a (GUC = 1).
        """
        if kappa == self.kappa and eps_g == self.eps_g:
            return
        has = ~np.isnan(self.beta)
        b0 = np.where(has, self.beta, 0.0)
        self.kcos = np.where(has, kappa * np.cos(b0), 0.0)
        self.ksin = np.where(has, kappa * np.sin(b0), 0.0)
        self.a1 = np.where(has, self.a * (1.0 - eps_g) * np.exp(-kappa), 0.0)
        self.aeps = np.where(has, self.a * eps_g, self.a)
        self._tmp = np.empty_like(self.a)
        self.kappa, self.eps_g = kappa, eps_g

    def kernel_factors(self, kappa: float) -> tuple[np.ndarray, np.ndarray]:
        """(κ·cos β, κ·sin β) per entry for :func:`semloc.core.kernels.eq1_pass`; κ·cos β is NaN
        where an edge has no β (GUC = 1). Cached per κ."""
        if getattr(self, "_kf_kappa", None) != kappa:
            has = ~np.isnan(self.beta)
            b0 = np.where(has, self.beta, 0.0)
            self._kcos_nan = np.where(has, kappa * np.cos(b0), np.nan)
            self._ksin_k = np.where(has, kappa * np.sin(b0), 0.0)
            self._kf_kappa = kappa
        return self._kcos_nan, self._ksin_k

    @property
    def N(self) -> int:
        return self.AT.shape[0]

    @property
    def nnz(self) -> int:
        """Stored transition entries: N staying + 2E moves."""
        return self.AT.nnz + self.N

    def dense(self) -> np.ndarray:
        """A with A[j, i] = a_ji (for tests and the dense baseline only)."""
        return self.AT.T.toarray() + np.diag(self.stay)


def build_transitions(N: int, src: np.ndarray, dst: np.ndarray, beta: Optional[np.ndarray] = None,
                      p_stay: float = 0.2) -> Transitions:
    """docs/model.md §2: a_jj = p_stay, a_ji = (1 − p_stay)/d_j for each neighbour i of j;
    a node with no neighbour keeps a_jj = 1. Cost O(N + E).

    ``src``/``dst`` list directed uses j → i (give both directions of an
    undirected edge); ``beta`` the expected heading change of each (NaN = none).
    """
    src = np.asarray(src, dtype=np.int64)
    dst = np.asarray(dst, dtype=np.int64)
    if beta is None:
        beta = np.full(src.shape, np.nan)
    beta = np.asarray(beta, dtype=float)
    deg = np.bincount(src, minlength=N)
    stay = np.where(deg > 0, p_stay, 1.0)
    move = np.where(deg > 0, (1.0 - p_stay) / np.maximum(deg, 1), 0.0)
    order = np.lexsort((src, dst))
    rows, cols, betas = dst[order], src[order], beta[order]
    vals = move[cols]
    idx = np.int32 if max(N, len(src)) < 2 ** 31 - 1 else np.int64  # 32-bit indices halve their memory traffic
    indptr = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=N), out=indptr[1:])
    AT = sp.csr_matrix((vals.copy(), cols.astype(idx), indptr.astype(idx)), shape=(N, N))
    return Transitions(stay, AT, vals, betas)


def guc(delta_theta: Optional[float], beta, kappa: float = 2.0, eps_g: float = 0.05):
    """docs/model.md §3: GUC_ji = ε_g + (1 − ε_g)·exp(κ·(cos(Δθ_t − β_ji) − 1)).

    No heading measurement (``delta_theta`` None) or no β (NaN): GUC = 1.
    """
    beta = np.asarray(beta, dtype=float)
    if delta_theta is None:
        return np.ones_like(beta)
    g = eps_g + (1.0 - eps_g) * np.exp(kappa * (np.cos(delta_theta - beta) - 1.0))
    return np.where(np.isnan(beta), 1.0, g)


def guc_weights(tr: Transitions, delta_theta: Optional[float], kappa: float, eps_g: float,
                out: Optional[np.ndarray] = None) -> Optional[np.ndarray]:
    """a_ji·GUC_ji (docs/model.md §3 applied to §2) for every stored move, or None
    when there is no heading measurement (then the weights are a_ji).

    The same quantity as ``tr.a * guc(delta_theta, tr.beta, kappa, eps_g)``,
    computed from the factors cached by :meth:`Transitions.prepare`.
    """
    if delta_theta is None:
        return None
    tr.prepare(kappa, eps_g)
    out = np.multiply(tr.kcos, np.cos(delta_theta), out=out)
    out += np.multiply(tr.ksin, np.sin(delta_theta), out=tr._tmp)
    np.exp(out, out=out)
    out *= tr.a1
    out += tr.aeps
    return out


def predict(tr: Transitions, prior: np.ndarray, delta_theta: Optional[float], kappa: float, eps_g: float,
            out: Optional[np.ndarray] = None) -> np.ndarray:
    """The sum of Eq. 1 (docs/model.md §5): Σ_j P'(s_j)·a_ji·GUC_ji for every i."""
    w = guc_weights(tr, delta_theta, kappa, eps_g, out=out)
    g_stay = 1.0 if delta_theta is None else float(guc(delta_theta, 0.0, kappa, eps_g))  # β_jj = 0
    AT = tr.AT
    if w is not None:
        AT.data = w
    try:
        moved = AT @ prior
    finally:
        AT.data = tr.a
    moved += (g_stay * tr.stay) * prior
    return moved


def observation_likelihood(q: np.ndarray, node_class: np.ndarray, eps_o: float = 0.05) -> np.ndarray:
    """docs/model.md §4: P(b | s_i) = (1 − ε_o)·q(obj(i)) + ε_o / C."""
    C = q.shape[0]
    return ((1.0 - eps_o) * q + eps_o / C)[node_class]


def most_confident(confidences: Sequence[float]) -> int:
    """Index of the most confident detection, the first on a tie (docs/model.md §4)."""
    return int(np.argmax(np.asarray(confidences, dtype=float)))


def abstract(p: np.ndarray, of_node: np.ndarray, size: int) -> np.ndarray:
    """docs/model.md §6 (paper Eq. 2): P(S_m) = Σ_{i: sup(i) = m} P(s_i)."""
    return np.bincount(of_node, weights=p, minlength=size)


def map_estimate(p: np.ndarray, tol: float = 1e-9) -> tuple[int, bool]:
    """MAP index and whether it is a tie (docs/model.md §6, §10): the tied states are those
    within ``tol`` of the maximum; the MAP is the first of them in map order, and a tie
    means there are two or more. (Taking the first *tied* state, not the first exact
    maximum, makes the MAP independent of rounding in the last bits.)"""
    k = int(np.argmax(p))
    tied = np.flatnonzero(p >= p[k] - tol)
    return int(tied[0]), len(tied) >= 2


def fuse(P_S: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, bool]:
    """docs/model.md §9 (paper Eq. 5): P(S_m^G) = P(S_m)·w_m / Σ_m' P(S_m')·w_m'.

    Returns (P(S^G), ok); a zero or non-finite denominator keeps P(S^G) = P(S)
    and ok = False.
    """
    num = P_S * w
    z = num.sum()
    if not np.isfinite(z) or z <= 0.0:
        return P_S.copy(), False
    return num / z, True


def propagate(p_nodes: np.ndarray, of_node: np.ndarray, P_S: np.ndarray, P_SG: np.ndarray) -> np.ndarray:
    """docs/model.md §9 (paper Eq. 6): P(s_i^G) = P(s_i)·P(S^G_sup(i)) / P(S_sup(i)),
    0 where P(S) = 0."""
    ratio = np.divide(P_SG, P_S, out=np.zeros_like(P_SG), where=P_S > 0)
    return p_nodes * ratio[of_node]


def entropy(p: np.ndarray) -> float:
    """Shannon entropy in nats (0·log 0 = 0)."""
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum())
