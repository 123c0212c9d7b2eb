"""Classification of vectors to their nearest affine subspace: brute force and SortCluster.

Both strategies return identical labels: argmin_j of :func:`.distance.canonical_distance_sq`, ties
to the lowest index. How that holds despite rounding:

* Every squared distance either path computes, by whatever batching of BLAS, lies within
  gamma * S_j of the true value (S_j = |x|^2 + |mu_j|^2, gamma from ``distance.error_scale``), and
  so does the canonical (exactly rounded) value.
* :func:`resolve_labels` keeps the window of clusters whose interval [d^2 - 2 gamma S, d^2 +
  2 gamma S] reaches below the smallest upper end; the canonical argmin is always inside it. A
  window of one is the answer; otherwise the canonical values of the window decide. Either way the
  result is the canonical argmin over the clusters that were evaluated.
* SortCluster evaluates only the clusters its bounds (bounds.py, kernels/lpca_bounds.cl) cannot
  prove strictly farther, in canonical distance, than the current cluster; the canonical argmin
  over all clusters is therefore among them, and so is every lower-index tie.

Strategies are module-level functions with one signature, chosen in one place (:data:`STRATEGIES`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..device import Runtime
from .bounds import bound_scan_device, bound_scan_numpy, own_distances, scan_inputs
from .classify_device import classify_brute_device, classify_sortcluster_device
from .distance import canonical_distance_sq, distances_to_all, distances_to_cluster, error_scale


@dataclass
class ClassifyStats:
    """What one classification cost: exact distance computations done and skipped, seconds."""
    computed: int = 0
    skipped: int = 0
    canonical: int = 0          # near-tie distances settled by the exactly rounded routine
    ambiguous: int = 0          # vectors the device's float32 intervals left to the host
    seconds: dict = field(default_factory=dict)


def resolve_labels(X: np.ndarray, dist_sq: np.ndarray, scale: np.ndarray, gamma: float,
                   means: np.ndarray, components: np.ndarray) -> tuple:
    """Labels from computed squared distances (n, k); np.inf marks clusters not evaluated.

    ``scale`` (n, k) is S = |x|^2 + |mu_j|^2. Returns (labels, number of canonical evaluations).
    """
    band = 2.0 * gamma * scale
    hi = np.min(dist_sq + band, axis=1)
    window = (dist_sq - band) <= hi[:, None]
    labels = np.argmax(window, axis=1)                   # the only member where the window is one
    n_canonical = 0
    for r in np.nonzero(np.count_nonzero(window, axis=1) > 1)[0]:
        js = np.nonzero(window[r])[0]
        exact = [canonical_distance_sq(X[r], means[j], components[j]) for j in js]
        labels[r] = js[int(np.argmin(exact))]            # argmin takes the first: lowest index
        n_canonical += len(js)
    return labels.astype(np.int64), n_canonical


def _scale(x_sq: np.ndarray, means: np.ndarray) -> np.ndarray:
    return x_sq[:, None] + np.einsum("jd,jd->j", means, means)[None, :]


def classify_brute(X: np.ndarray, x_sq: np.ndarray, means: np.ndarray, components: np.ndarray,
                   previous: np.ndarray = None, rt: Runtime = None) -> tuple:
    """All N k distances by one BLAS product per row chunk, then :func:`resolve_labels`.

    ``previous`` and ``rt`` are accepted for a common signature and unused.
    """
    k, m, D = components.shape
    gamma = error_scale(D, m)
    stats = ClassifyStats()
    t0 = time.perf_counter()
    dist = distances_to_all(X, x_sq, means, components)
    stats.seconds["distances"] = time.perf_counter() - t0
    labels, stats.canonical = resolve_labels(X, dist, _scale(x_sq, means), gamma, means,
                                             components)
    stats.computed = dist.size
    return labels, stats


def classify_sortcluster(X: np.ndarray, x_sq: np.ndarray, means: np.ndarray,
                         components: np.ndarray, previous: np.ndarray, rt: Runtime = None) -> tuple:
    """SortCluster: exact distance to the previous cluster, bound tests, exact distances of the rest.

    With ``rt``, the scan and the survivors' distances run in one kernel
    (:func:`.classify_device.classify_sortcluster_device`). Without, the bound tests run in numpy
    (:func:`.bounds.bound_scan_numpy`) and the surviving candidates' distances are computed here in
    float64 by the same routine as brute force, grouped per cluster (the reference path).
    """
    if rt is not None:                           # scan and survivors in one kernel
        return classify_sortcluster_device(X, x_sq, means, components, previous, rt)
    n = len(X)
    k, m, D = components.shape
    if m == 0:                                   # a zero row spans nothing: same distances
        components = np.zeros((k, 1, D))
        m = 1
    gamma = error_scale(D, m)
    stats = ClassifyStats()
    previous = np.asarray(previous, dtype=np.int64)
    t0 = time.perf_counter()
    own = own_distances(X, x_sq, previous, means, components)
    d_own = own[0]
    t1 = time.perf_counter()
    args = scan_inputs(X, x_sq, previous, means, components, own)
    scan = bound_scan_numpy if rt is None else (
        lambda *a: bound_scan_device(rt, *a))
    cand = scan(previous, *args).astype(bool)
    t2 = time.perf_counter()
    dist = np.full((n, k), np.inf)
    dist[np.arange(n), previous] = d_own
    cand[np.arange(n), previous] = False
    for j in range(k):
        rows = np.nonzero(cand[:, j])[0]
        if len(rows):
            dist[rows, j] = distances_to_cluster(X[rows], x_sq[rows], means[j], components[j])[0]
    t3 = time.perf_counter()
    labels, stats.canonical = resolve_labels(X, dist, _scale(x_sq, means), gamma, means,
                                             components)
    stats.computed = n + int(np.count_nonzero(cand))
    stats.skipped = n * k - stats.computed
    stats.seconds.update(own=t1 - t0, bounds=t2 - t1, candidates=t3 - t2)
    return labels, stats


STRATEGIES = {"brute": classify_brute, "sortcluster": classify_sortcluster,
              "brute-device": classify_brute_device}


def classify(strategy: str, X: np.ndarray, x_sq: np.ndarray, means: np.ndarray,
             components: np.ndarray, previous: np.ndarray = None, rt: Runtime = None) -> tuple:
    """Labels and :class:`ClassifyStats` by the named strategy ("brute" or "sortcluster").

    SortCluster needs ``previous`` labels (its first candidates); without them it falls back on
    brute force, which gives the same labels.
    """
    try:
        fn = STRATEGIES[strategy]
    except KeyError:
        raise ValueError(f"classify={strategy!r}: expected one of {sorted(STRATEGIES)}") from None
    if previous is None:
        fn = classify_brute
    return fn(X, x_sq, means, components, previous, rt)
