"""Fused loops for one filter step at the memory floor (docs/model.md §5, §6, §9).

The numpy formulation of Eq. 1 (:func:`semloc.core.model.predict` and the
steps after it) makes about a dozen passes over the 2E transition entries
and the N nodes; at 10^6 nodes these passes, not the arithmetic, are what a
step costs. The three loops here compute the same quantities in two
passes over the entries (the GUC's kernel, with an exp in plain arithmetic
that vectorizes; the sparse product with the stay term and the likelihood) and two over the nodes (normalization, kidnap
mixing, abstraction to level 1 and the node MAP; propagation and its MAP) —
with :mod:`numba`, imported only when a map of at least :data:`MIN_NODES`
nodes is filtered. Without numba, or with ``SEMLOC_NO_JIT=1``,
:func:`available` is False and the filter uses the numpy formulation; both
give the same results within 1e-12 (``tests/test_core_kernels.py`` checks it
on random maps).

Shapes: N nodes, M supernodes, C classes, nnz = 2E stored moves (CSR of Aᵀ:
row i lists the predecessors j of i).
"""
from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["MIN_NODES", "available", "eq1_pass", "finish_pass", "guc_pass", "load", "squarings"]

#: below this many nodes a step costs microseconds either way and the numpy formulation is
#: used by default, so that small maps never pay for importing numba (about half a second)
MIN_NODES = 20_000

_loaded = None


def available() -> bool:
    """Whether the fused loops can be used (numba importable and ``SEMLOC_NO_JIT`` unset)."""
    return load() is not None


def load():
    """Import numba and define the loops (once); None when they cannot be used."""
    global _loaded
    if _loaded is None:
        if os.environ.get("SEMLOC_NO_JIT", "") in ("1", "true", "yes"):
            _loaded = False
        else:
            try:
                _loaded = _define()
            except ImportError:  # pragma: no cover - numba is a dependency; the numpy path stands in
                _loaded = False
    return _loaded or None


def eq1_pass(*args):
    return load().eq1_pass(*args)


def guc_pass(kcos, ksin, c, s, kappa, m, g):
    """g[e] = exp(κ·(cos(Δθ − β_e) − 1)) per entry (NaN where no β) with ``m`` = :func:`squarings` (κ);
    see ``make_guc_pass`` in :func:`_define`. One compiled pass per m, made at its first use (about half a
    second, once per κ and process: numba cannot cache closures)."""
    k = load()
    f = k.guc_passes.get(m)
    if f is None:
        f = k.guc_passes[m] = k.make_guc_pass(int(m))
    return f(kcos, ksin, c, s, kappa, g)


def squarings(kappa: float) -> int:
    """m such that the GUC exponent's range [−2κ, 0] divided by 2^m lies in [−1/4, 0] (:func:`guc_pass`)."""
    return max(0, math.ceil(math.log2(max(2.0 * kappa, 1e-300) / 0.25)))


def finish_pass(*args):
    return load().finish_pass(*args)


def _define():
    from types import SimpleNamespace

    from numba import njit

    @njit(cache=True, nogil=True, inline="always")
    def _taylor_exp(r):  # pragma: no cover - compiled
        """exp(r) for r in [−1/4, 0]: Taylor to degree 12 (truncation below 1e-17)."""
        return 1.0 + r * (1.0 + r * (1.0 / 2 + r * (1.0 / 6 + r * (1.0 / 24 + r * (1.0 / 120 + r * (
            1.0 / 720 + r * (1.0 / 5040 + r * (1.0 / 40320 + r * (1.0 / 362880 + r * (
                1.0 / 3628800 + r * (1.0 / 39916800 + r * (1.0 / 479001600))))))))))))

    def make_guc_pass(m):
        """The GUC kernel pass for ``m`` squarings, compiled for that m (the squarings unroll, the loop
        vectorizes): g[e] = exp(κ·cos β·cos Δθ + κ·sin β·sin Δθ − κ) = exp(κ·(cos(Δθ − β) − 1)) per entry
        (docs/model.md §3); NaN where the edge has no β (``kcos`` NaN: GUC = 1).

        The argument x lies in [−2κ, 0]; exp(x) = (exp(x / 2^m))^(2^m) with x / 2^m in [−1/4, 0]
        (m = :func:`squarings` (κ)): a degree-12 Taylor polynomial, then m squarings, each doubling the
        relative error: within 3e-15 of libm's exp for the default κ = 2 (m = 4). libm's scalar exp (or
        numpy's: no SIMD float64 exp without AVX-512) cost as much as the rest of a step, and a loop of a
        run-time number of squarings per entry keeps the compiler from vectorizing."""
        sc = 1.0 / (1 << m)

        @njit(nogil=True, fastmath={"contract", "nsz"}, error_model="numpy", boundscheck=False)
        def guc_pass(kcos, ksin, c, s, kappa, g):  # pragma: no cover - compiled
            for e in range(g.shape[0]):
                p = _taylor_exp((kcos[e] * c + ksin[e] * s - kappa) * sc)
                for _ in range(m):
                    p = p * p
                g[e] = p

        return guc_pass

    @njit(cache=True, nogil=True)
    def eq1_pass(indptr, indices, a, g, use_guc, eps_g, stay, g_stay, prior, lik_table, node_class, use_lik,
                 of_node, P_raw, out):  # pragma: no cover - compiled
        """out[i] = (Σ_j P'_j·a_ji·GUC_ji + GUC_ii·a_ii·P'_i)·P(b|s_i): Eq. 1 before normalization.

        indptr (N+1,), indices (nnz,): CSR of Aᵀ; a (nnz,): a_ji; g (nnz,): exp(κ·(cos(Δθ − β_ji) − 1))
        (NaN where the edge has no β: GUC = 1), read only when ``use_guc``; stay (N,): a_ii;
        g_stay: GUC_ii; prior (N,); lik_table (C,): P(b | class), read when ``use_lik``;
        node_class (N,); of_node (N,): level-1 index of each node, P_raw (M,) zeroed: Eq. 2 of ``out``
        accumulates in it (its sum is the normalizer of Eq. 1); out (N,).
        """
        n = prior.shape[0]
        one_m_eps = 1.0 - eps_g
        for i in range(n):
            acc = 0.0
            if use_guc:
                for e in range(indptr[i], indptr[i + 1]):
                    ge = g[e]
                    if ge == ge:
                        acc += prior[indices[e]] * a[e] * (eps_g + one_m_eps * ge)
                    else:
                        acc += prior[indices[e]] * a[e]
            else:
                for e in range(indptr[i], indptr[i + 1]):
                    acc += prior[indices[e]] * a[e]
            acc += g_stay * stay[i] * prior[i]
            if use_lik:
                acc *= lik_table[node_class[i]]
            out[i] = acc
            P_raw[of_node[i]] += acc

    @njit(cache=True, nogil=True)
    def finish_pass(raw, z, alpha, of_node, ratio, use_ratio, out_g):  # pragma: no cover - compiled
        """raw ← raw / z, then (1 − α)·raw + α/N when α > 0 (Eq. 1 normalized, kidnap mixing), in place;
        with ``use_ratio`` also out_g[i] = raw[i]·ratio[of_node[i]] (Eq. 6). Returns the first index of
        the maximum, the maximum and the largest value at any other index, of raw and of out_g (a tie
        when that value ≥ maximum − tol, docs/model.md §6)."""
        n = raw.shape[0]
        inv_n = 1.0 / n
        k = 0
        best = -np.inf
        second = -np.inf
        kg = 0
        bestg = -np.inf
        secondg = -np.inf
        for i in range(n):
            v = raw[i] / z
            if alpha > 0.0:
                v = (1.0 - alpha) * v + alpha * inv_n
            raw[i] = v
            if v > best:
                second = best
                best = v
                k = i
            elif v > second:
                second = v
            if use_ratio:
                u = v * ratio[of_node[i]]
                out_g[i] = u
                if u > bestg:
                    secondg = bestg
                    bestg = u
                    kg = i
                elif u > secondg:
                    secondg = u
        return k, best, second, kg, bestg, secondg

    return SimpleNamespace(eq1_pass=eq1_pass, make_guc_pass=make_guc_pass, guc_passes={}, finish_pass=finish_pass)
