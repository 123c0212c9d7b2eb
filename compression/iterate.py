"""The LPCA loop as a generator of per-iteration states: classify, re-seed empties, PCA, objective.

The estimator consumes it; tests run two strategies in lockstep and compare every iteration; a
resumable CLI can checkpoint after each state. Iteration 0 is the PCA of the initial partition.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Iterator, Optional

import numpy as np

from ..device import Runtime
from .classify import ClassifyStats, classify
from .objective import objective_raw, point_residuals
from .pca import fit_subspaces
from .pca_warm import fit_subspaces_warm
from .seeding import initial_partition


@dataclass
class IterationState:
    """One iteration's model and what it cost."""
    iteration: int
    labels: np.ndarray
    means: np.ndarray
    components: np.ndarray
    n_components: np.ndarray
    phi_raw: float
    stats: Optional[ClassifyStats]       # None for iteration 0 (seeding)
    classify_s: float
    pca_s: float
    n_changed: int
    n_reseeded: int
    converged: bool = False


def reseed_empty(labels: np.ndarray, residuals: np.ndarray, n_clusters: int) -> tuple:
    """Give every empty cluster, in index order, the vector with the largest residual whose
    cluster keeps at least one other vector (lowest index on ties). Returns (labels, count)."""
    labels = labels.copy()
    counts = np.bincount(labels, minlength=n_clusters)
    resid = residuals.copy()
    n = 0
    for j in np.nonzero(counts == 0)[0]:
        eligible = counts[labels] > 1
        if not eligible.any():
            break
        r = int(np.argmax(np.where(eligible, resid, -np.inf)))
        counts[labels[r]] -= 1
        labels[r] = j
        counts[j] = 1
        resid[r] = -np.inf                     # a re-seeded vector is not taken twice
        n += 1
    return labels, n


def _fix_empty(X, labels, means, components, k) -> tuple:
    if np.all(np.bincount(labels, minlength=k) > 0):
        return labels, 0
    return reseed_empty(labels, point_residuals(X, labels, means, components), k)


def lpca_iterations(X: np.ndarray, n_clusters: int, n_components: int, init: str, strategy: str,
                    max_iter: int, tol: float, rng: np.random.Generator,
                    rt: Runtime = None, sortmeans_reading: str = "R2",
                    resume_from: Optional[IterationState] = None,
                    engine=None) -> Iterator[IterationState]:
    """Run LPCA on validated float64 data X (N, D); yield the state after every iteration.

    Stops when the labels no longer change (that state has ``converged=True`` and repeats the
    model), when the relative fall of phi is below ``tol``, or after ``max_iter`` iterations.

    ``resume_from``: a state this generator yielded earlier (for the same X and settings, e.g.
    reloaded from a checkpoint with its float64 arrays unchanged); the run goes on with the
    iteration after it and yields exactly what an uninterrupted run would have. ``rng`` is only
    drawn from by the seeding, so it is not needed past iteration 0.

    ``engine``: where the classification and the subspace update run (an object with
    ``classify(strategy, means, components, previous) -> (labels, stats)`` and ``update(labels,
    k, m, previous_means, previous_components, previous_used) -> (means, components, used,
    phi_raw)``, e.g. :class:`pyclrender.distributed.lpca.DaskEngine`); it must return what the
    in-process calls below return, bit for bit. Seeding and empty-cluster re-seeding stay here.
    """
    k, m = n_clusters, n_components
    x_sq = np.einsum("ij,ij->i", X, X)
    if resume_from is not None:
        if resume_from.converged:
            return
        yield from _iterate(X, x_sq, k, m, strategy, max_iter, tol, rt, resume_from, engine)
        return
    t0 = time.perf_counter()
    labels, _ = initial_partition(X, k, init, rng, sortmeans_reading, rt)
    labels = np.asarray(labels, dtype=np.int64)
    seed_s = time.perf_counter() - t0
    zero = np.zeros((k, m, X.shape[1]))
    start_means, _, _ = fit_subspaces(X, labels, k, 0)
    labels, n_re = _fix_empty(X, labels, start_means, zero, k)
    t0 = time.perf_counter()
    if engine is None:
        means, comps, used, _ = fit_subspaces_warm(X, labels, k, m, previous_means=start_means)
        phi = objective_raw(X, labels, means, comps)
    else:
        means, comps, used, phi = engine.update(labels, k, m, start_means, None, None)
    pca_s = time.perf_counter() - t0
    state = IterationState(0, labels, means, comps, used, phi, None, seed_s, pca_s, len(X), n_re)
    yield state
    yield from _iterate(X, x_sq, k, m, strategy, max_iter, tol, rt, state, engine)


def _iterate(X, x_sq, k, m, strategy, max_iter, tol, rt, start: IterationState, engine=None):
    """Classification rounds after ``start``: everything a round needs is in the state."""
    labels, means, comps, used, phi = (start.labels, start.means, start.components,
                                       start.n_components, start.phi_raw)
    for it in range(start.iteration + 1, max_iter + 1):
        t0 = time.perf_counter()
        if engine is None:
            new, stats = classify(strategy, X, x_sq, means, comps, previous=labels, rt=rt)
        else:
            new, stats = engine.classify(strategy, means, comps, labels)
        classify_s = time.perf_counter() - t0
        new, n_re = _fix_empty(X, new, means, comps, k)
        n_changed = int(np.count_nonzero(new != labels))
        if n_changed == 0:
            yield IterationState(it, labels, means, comps, used, phi, stats, classify_s, 0.0, 0,
                                 n_re, converged=True)
            return
        labels = new
        t0 = time.perf_counter()
        # warm-started from the previous bases (pca_warm.py: same subspaces within its tolerance)
        phi_prev = phi
        if engine is None:
            means, comps, used, _ = fit_subspaces_warm(X, labels, k, m, means, comps, used)
            phi = objective_raw(X, labels, means, comps)
        else:
            means, comps, used, phi = engine.update(labels, k, m, means, comps, used)
        pca_s = time.perf_counter() - t0
        small_fall = phi_prev - phi <= tol * phi_prev
        yield IterationState(it, labels, means, comps, used, phi, stats, classify_s, pca_s,
                             n_changed, n_re, converged=bool(small_fall))
        if small_fall:
            return
