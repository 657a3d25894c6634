"""Scene reclassification with objects (docs/model.md §7, paper Eqs. 3 and 4).

The co-occurrence matrix ``Cm[c, k] = P(O_c | ξ_k)`` is learned by counting
labelled data with Laplace smoothing (+1) and normalizing each column over c.
"""
from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

__all__ = ["context_factor", "context_posterior", "cooccurrence", "count_cooccurrence", "object_likelihood",
           "reclassify", "view_log_likelihood"]


def cooccurrence(counts: np.ndarray) -> np.ndarray:
    """docs/model.md §7: Cm[c, k] = (n_ck + 1) / Σ_c' (n_c'k + 1)."""
    counts = np.asarray(counts, dtype=float)
    sm = counts + 1.0
    return sm / sm.sum(axis=0, keepdims=True)


def count_cooccurrence(pairs: Iterable[tuple[int, int]], C: int, K: int) -> np.ndarray:
    """Counts n_ck of (object class c seen in scene k) pairs."""
    n = np.zeros((C, K))
    for c, k in pairs:
        n[c, k] += 1
    return n


def object_likelihood(Cm: np.ndarray, c: int, p: float) -> np.ndarray:
    """docs/model.md §7: L_k = p·Cm[c, k] + (1 − p)/C for one detection of class c."""
    C = Cm.shape[0]
    return p * Cm[c] + (1.0 - p) / C


def reclassify(P0: np.ndarray, Cm: np.ndarray, detections: Sequence[tuple[int, float]]) -> np.ndarray:
    """docs/model.md §7 (Eqs. 3, 4): P(ξ_k | O) = L_k·P0(ξ_k) / Σ_k' L_k'·P0(ξ_k').

    Several detections multiply their L_k; with none, P(ξ | O) = P0.
    """
    P0 = np.asarray(P0, dtype=float)
    if not detections:
        return P0.copy()
    L = np.ones_like(P0)
    for c, p in detections:
        L *= object_likelihood(Cm, c, p)
    num = L * P0
    z = num.sum()  # Eq. 4: P(O) = Σ_k P(O | ξ_k)·P0(ξ_k)
    if not np.isfinite(z) or z <= 0.0:
        return P0.copy()
    return num / z


def view_log_likelihood(Cm: np.ndarray, detections: Sequence[tuple[int, float]]) -> np.ndarray:
    """docs/model.md §7 "Room context": the log object likelihood of one view, Σ_d log L_k(d).

    Parameters
    ----------
    Cm : ndarray, shape (C, K)
        The co-occurrence matrix P(O_c | ξ_k).
    detections : sequence of (int, float)
        The view's detections as (class index, confidence p); each gives
        L_k = p·Cm[c, k] + (1 − p)/C (:func:`object_likelihood`).

    Returns
    -------
    logL : ndarray, shape (K,)
        Zeros for a view without detections.
    """
    Cm = np.asarray(Cm, dtype=float)
    out = np.zeros(Cm.shape[1])
    for c, p in detections:
        out += np.log(object_likelihood(Cm, c, p))
    return out


def context_posterior(scene: np.ndarray, log_context: np.ndarray) -> np.ndarray:
    """docs/model.md §7 "Room context": a step's P(ξ | O) times the object likelihoods of the room's earlier
    views, P_ctx(ξ_k) ∝ P(ξ_k | O)·exp(Λ_k), with Λ the sum of their :func:`view_log_likelihood`.

    Parameters
    ----------
    scene : ndarray, shape (K,)
        The step's own scene posterior (sums to 1).
    log_context : ndarray, shape (K,)
        Λ; zeros leave ``scene`` as it is.

    Returns
    -------
    post : ndarray, shape (K,)
        Normalized; ``scene`` unchanged when the product vanishes or is not finite.
    """
    scene = np.asarray(scene, dtype=float)
    lam = np.asarray(log_context, dtype=float)
    if scene.shape != lam.shape:
        raise ValueError(f"scene has {scene.shape} entries, the context {lam.shape}")
    if not np.all(np.isfinite(lam)):
        return scene.copy()
    num = scene * np.exp(lam - lam.max())
    z = num.sum()
    if not np.isfinite(z) or z <= 0.0:
        return scene.copy()
    return num / z


def context_factor(Cm: np.ndarray, others: Sequence[int]) -> np.ndarray:
    """docs/model.md §16 "Room context": how much the other objects of a room make each class more or less
    likely than it is anywhere, f[c] = P(c | O') / P(c).

    Parameters
    ----------
    Cm : ndarray, shape (C, K)
        The co-occurrence matrix P(O_c | ξ_k) (:func:`cooccurrence`).
    others : sequence of int
        Class indices of the room's other objects O' (repeats count).

    Returns
    -------
    f : ndarray, shape (C,)
        With P(ξ_k | O') ∝ Π_{o ∈ O'} Cm[o, k] (a uniform scene prior), P(c | O') = Σ_k Cm[c, k]·P(ξ_k | O')
        and P(c) = mean_k Cm[c, k]. With no others, every f[c] = 1.
    """
    Cm = np.asarray(Cm, dtype=float)
    C, K = Cm.shape
    logp = np.zeros(K)
    for o in others:
        logp += np.log(Cm[o])
    pk = np.exp(logp - logp.max())
    pk /= pk.sum()
    return (Cm @ pk) / Cm.mean(axis=1)
