"""The HMM's pieces: transitions (MODEL.md §2), GUC (§3), observation likelihood (§4).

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
    """a_ji and β_ji for every stored pair (j → i), CSR over i (MODEL.md §2, §3).

    ``AT`` holds a_ji at [i, j]; ``beta`` (aligned with ``AT.data``) holds β_ji,
    NaN where the edge has none; β_jj = 0 on the diagonal.
    """

    AT: sp.csr_matrix
    a: np.ndarray  # a_ji, aligned with AT.data
    beta: np.ndarray  # β_ji, NaN = missing
    cos_beta: np.ndarray
    sin_beta: np.ndarray
    has_beta: np.ndarray  # bool mask
    all_beta: bool  # every entry has a β (fast path)

    @property
    def N(self) -> int:
        return self.AT.shape[0]

    @property
    def nnz(self) -> int:
        return self.AT.nnz


def build_transitions(N: int, src: np.ndarray, dst: np.ndarray, beta: Optional[np.ndarray] = None,
                      p_stay: float = 0.2) -> Transitions:
    """MODEL.md §2: a_jj = p_stay, a_ji = (1 − p_stay)/d_j for each neighbour i of j;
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
    nodes = np.arange(N, dtype=np.int64)
    rows = np.concatenate([nodes, dst])  # i
    cols = np.concatenate([nodes, src])  # j
    vals = np.concatenate([stay, move[src]])
    betas = np.concatenate([np.zeros(N), beta])  # β_jj = 0
    order = np.lexsort((cols, rows))
    rows, cols, vals, betas = rows[order], cols[order], vals[order], betas[order]
    indptr = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(np.bincount(rows, minlength=N), out=indptr[1:])
    AT = sp.csr_matrix((vals.copy(), cols, indptr), shape=(N, N))
    has = ~np.isnan(betas)
    b0 = np.where(has, betas, 0.0)
    return Transitions(AT, vals, betas, np.cos(b0), np.sin(b0), has, bool(has.all()))


def guc(delta_theta: Optional[float], beta, kappa: float = 2.0, eps_g: float = 0.05):
    """MODEL.md §3: GUC_ji = ε_g + (1 − ε_g)·exp(κ·(cos(Δθ_t − β_ji) − 1)).

    No heading measurement (``delta_theta`` None) or no β (NaN): GUC = 1.
    """
    beta = np.asarray(beta, dtype=float)
    if delta_theta is None:
        return np.ones_like(beta)
    g = eps_g + (1.0 - eps_g) * np.exp(kappa * (np.cos(delta_theta - beta) - 1.0))
    return np.where(np.isnan(beta), 1.0, g)


def guc_weights(tr: Transitions, delta_theta: Optional[float], kappa: float, eps_g: float,
                out: Optional[np.ndarray] = None) -> Optional[np.ndarray]:
    """a_ji·GUC_ji for every stored entry (MODEL.md §3 applied to §2), or None
    when there is no heading measurement (then the weights are a_ji).

    Uses cos(Δθ − β) = cos Δθ·cos β + sin Δθ·sin β with cos β, sin β cached,
    so a step costs a few vector operations over the E entries.
    """
    if delta_theta is None:
        return None
    c, s = np.cos(delta_theta), np.sin(delta_theta)
    out = np.multiply(tr.cos_beta, c, out=out)
    out += s * tr.sin_beta
    out -= 1.0
    out *= kappa
    np.exp(out, out=out)
    out *= 1.0 - eps_g
    out += eps_g
    if not tr.all_beta:
        out[~tr.has_beta] = 1.0
    out *= tr.a
    return out


def detection_vector(cls: int, p: float, C: int, probs: Optional[np.ndarray] = None) -> np.ndarray:
    """MODEL.md §4: the class-probability vector q of one detection. With only
    the top class c and its probability p: q(c) = p, (1 − p)/(C − 1) elsewhere."""
    if probs is not None:
        return np.asarray(probs, dtype=float)
    q = np.full(C, (1.0 - p) / (C - 1) if C > 1 else 0.0)
    q[cls] = p
    return q


def observation_likelihood(q: np.ndarray, node_class: np.ndarray, eps_o: float = 0.05) -> np.ndarray:
    """MODEL.md §4: P(b | s_i) = (1 − ε_o)·q(obj(i)) + ε_o / C."""
    C = q.shape[0]
    return (1.0 - eps_o) * q[node_class] + eps_o / C


def most_confident(confidences: Sequence[float]) -> int:
    """Index of the most confident detection, the first on a tie (MODEL.md §4)."""
    return int(np.argmax(np.asarray(confidences, dtype=float)))


def abstract(p: np.ndarray, of_node: np.ndarray, size: int) -> np.ndarray:
    """MODEL.md §6 (paper Eq. 2): P(S_m) = Σ_{i: sup(i) = m} P(s_i)."""
    return np.bincount(of_node, weights=p, minlength=size)


def map_estimate(p: np.ndarray, tol: float = 1e-9) -> tuple[int, bool]:
    """MAP index (first of the maxima) and whether it is a tie: two or more
    states within ``tol`` of the maximum (MODEL.md §6, §10)."""
    k = int(np.argmax(p))
    tie = int(np.count_nonzero(p >= p[k] - tol)) >= 2
    return k, tie


def fuse(P_S: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, bool]:
    """MODEL.md §9 (paper Eq. 5): P(S_m^G) = P(S_m)·w_m / Σ_m' P(S_m')·w_m'.

    Returns (P(S^G), ok); a zero or non-finite denominator keeps P(S^G) = P(S)
    and ok = False.
    """
    num = P_S * w
    z = num.sum()
    if not np.isfinite(z) or z <= 0.0:
        return P_S.copy(), False
    return num / z, True


def propagate(p_nodes: np.ndarray, of_node: np.ndarray, P_S: np.ndarray, P_SG: np.ndarray) -> np.ndarray:
    """MODEL.md §9 (paper Eq. 6): P(s_i^G) = P(s_i)·P(S^G_sup(i)) / P(S_sup(i)),
    0 where P(S) = 0."""
    ratio = np.divide(P_SG, P_S, out=np.zeros_like(P_SG), where=P_S > 0)
    return p_nodes * ratio[of_node]


def entropy(p: np.ndarray) -> float:
    """Shannon entropy in nats (0·log 0 = 0)."""
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum())
