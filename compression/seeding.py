"""Seeding of LPCA: random vectors, k-means++, and the two readings of SortMeans++.

* ``random``: k distinct vectors, uniformly.
* ``kmeans++``: D^2 sampling (Arthur and Vassilvitskii 2007), one draw per seed.
* SortMeans++ reading **R1**: the same k-means++ sped up by the triangle inequality. When seed s_t
  is added, a vector whose nearest seed s_j is at distance D(x) cannot come closer to s_t when
  |s_j - s_t| >= 2 D(x) (|x - s_t| >= |s_j - s_t| - D(x) >= D(x)); each seed's cell is kept sorted by
  D(x), descending, so the vectors to examine are a prefix. Same random draws, same seeds.
* SortMeans++ reading **R2**: k-means++ seeds refined by k-means whose assignment is Phillips's
  sort-means (2002): centres sorted by distance from the current centre i, scan stopped at the
  first centre with |c_i - c_j| >= 2 |x - c_i|. Its partition initialises LPCA.

Seeds become the initial partition by one nearest-seed classification (ties to the lowest index).
"""
from __future__ import annotations

import numpy as np

# Relative margin on the pruning tests, far above the relative rounding (D u) of squared
# distances computed from explicit differences, so a pruned vector would not have moved.
_MARGIN = 1e-9


_CHUNK = 4096      # rows per temporary: keeps the differences in cache instead of N x D at once


def _rowdist(A: np.ndarray, s: np.ndarray, rows: np.ndarray = None) -> np.ndarray:
    """Squared distances of rows of A (or of A[rows]) to s; per-row sums, so a row's value
    ignores the others and the chunking (the same value whichever caller asks)."""
    n = len(A) if rows is None else len(rows)
    out = np.empty(n)
    for c in range(0, n, _CHUNK):
        block = A[c:c + _CHUNK] if rows is None else A[rows[c:c + _CHUNK]]
        d = block - s
        out[c:c + _CHUNK] = np.einsum("ij,ij->i", d, d)
    return out


def _draw(rng: np.random.Generator, d2: np.ndarray, chosen: list) -> int:
    """One D^2-weighted draw (one uniform used); all weights 0 -> the first vector not chosen."""
    pot = np.cumsum(d2)
    u = rng.random() * pot[-1]
    if not pot[-1] > 0:
        taken = set(chosen)
        return next((i for i in range(len(d2)) if i not in taken), 0)
    return int(min(np.searchsorted(pot, u, side="right"), len(d2) - 1))


def random_seeds(X: np.ndarray, k: int, rng: np.random.Generator) -> tuple:
    """k distinct indices, uniformly. Returns (indices, distance computations = 0)."""
    return np.sort(rng.choice(len(X), size=k, replace=False)), 0


def kmeans_plusplus(X: np.ndarray, k: int, rng: np.random.Generator) -> tuple:
    """Plain k-means++: returns (seed indices in draw order, distance computations)."""
    first = int(rng.integers(len(X)))
    chosen = [first]
    d2 = _rowdist(X, X[first])
    for _ in range(1, k):
        t = _draw(rng, d2, chosen)
        chosen.append(t)
        np.minimum(d2, _rowdist(X, X[t]), out=d2)
    return np.array(chosen), len(X) * k


def kmeans_plusplus_sorted(X: np.ndarray, k: int, rng: np.random.Generator) -> tuple:
    """SortMeans++ R1: k-means++ with triangle-inequality pruning; identical seeds and D^2.

    Vectorised over the vectors: with a(x) the index of x's nearest seed, x is examined for the
    new seed s_t only when D^2(x) > |s_a(x) - s_t|^2 / 4 (with a margin), one mask over all x per
    seed instead of a walk over sorted cells; the examined set is the same, so are the seeds.
    """
    n = len(X)
    first = int(rng.integers(n))
    chosen = [first]
    d2 = _rowdist(X, X[first])
    owner = np.zeros(n, dtype=np.int64)                 # index into ``chosen`` of the nearest
    count = n
    for t in range(1, k):
        s_idx = _draw(rng, d2, chosen)
        s = X[s_idx]
        limit = _rowdist(X, s, np.array(chosen)) / (4.0 * (1.0 + _MARGIN))   # |s_j - s_t|^2 / 4
        chosen.append(s_idx)
        cand = np.nonzero(d2 > limit[owner])[0]
        if len(cand) == 0:
            continue
        new = _rowdist(X, s, cand)
        count += len(cand)
        move = new < d2[cand]
        d2[cand[move]] = new[move]
        owner[cand[move]] = t
    return np.array(chosen), count


def nearest_center(X: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """Index of the nearest centre (brute force, ties to the lowest index)."""
    x_sq = np.einsum("ij,ij->i", X, X)
    d2 = x_sq[:, None] - 2.0 * X @ centers.T + np.einsum("ij,ij->i", centers, centers)[None]
    return np.argmin(d2, axis=1)


def _nearest_seed(X: np.ndarray, centers: np.ndarray) -> np.ndarray:
    """The exact nearest centre by the LPCA brute-force classifier with m = 0 (one BLAS product
    per row chunk, canonical ties to the lowest index)."""
    from .classify import classify_brute
    x_sq = np.einsum("ij,ij->i", X, X)
    return classify_brute(X, x_sq, centers, np.zeros((len(centers), 0, X.shape[1])))[0]


def sort_means_assign(X: np.ndarray, centers: np.ndarray, labels: np.ndarray) -> tuple:
    """Phillips's sort-means assignment from the current labels: (labels, distance computations).

    Exact nearest centres: j is skipped only when |c_i - c_j| >= 2 |x - c_i| (with a margin), which
    gives |x - c_j| >= |x - c_i|. Ties go to the lowest index.
    """
    n, k = len(X), len(centers)
    cd2 = np.square(centers[:, None, :] - centers[None, :, :]).sum(axis=2)
    order = np.argsort(cd2, axis=1, kind="stable")
    anchor_d2 = np.empty(n)
    for i in range(k):
        rows = np.nonzero(labels == i)[0]
        if len(rows):
            anchor_d2[rows] = _rowdist(X[rows], centers[i])
    best, best_d2 = labels.copy(), anchor_d2.copy()
    count = n
    active = np.ones(n, dtype=bool)
    for t in range(k):
        js = order[labels, t]
        active &= cd2[labels, js] <= 4.0 * anchor_d2 * (1.0 + _MARGIN)
        rows = np.nonzero(active & (js != labels))[0]
        if len(rows) == 0:
            if not active.any():
                break
            continue
        d2 = np.square(X[rows] - centers[js[rows]]).sum(axis=1)
        count += len(rows)
        better = (d2 < best_d2[rows]) | ((d2 == best_d2[rows]) & (js[rows] < best[rows]))
        best[rows[better]] = js[rows[better]]
        best_d2[rows[better]] = d2[better]
    return best, count


def _cluster_sums(X: np.ndarray, labels: np.ndarray, k: int) -> tuple:
    """(sums (k, D), counts (k,)) by one sort and a segmented reduction (not np.add.at)."""
    order = np.argsort(labels, kind="stable")
    counts = np.bincount(labels, minlength=k)
    sums = np.zeros((k, X.shape[1]))
    nz = np.nonzero(counts)[0]
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])[nz]
    sums[nz] = np.add.reduceat(X[order], starts, axis=0)
    return sums, counts


def sort_means(X: np.ndarray, seeds: np.ndarray, max_iter: int = 50, rt=None) -> tuple:
    """k-means (Lloyd) from the given seed vectors with sort-means assignment.

    The assignment is the LPCA classifier with subspaces of dimension 0: with ``rt``, the
    SortCluster kernel, whose bound B1 with m = 0 is Phillips's sort-means test
    (|c_i - c_j| > 2 |x - c_i|, scan in sorted order); without, brute force by BLAS. Both give
    the exact nearest centre, ties to the lowest index (classify.py). An empty cluster takes the
    vector farthest from its centre (lowest index on ties).
    Returns (labels, iterations, distance computations).
    """
    from .classify import classify
    k, D = len(seeds), X.shape[1]
    x_sq = np.einsum("ij,ij->i", X, X)
    zero = np.zeros((k, 0, D))
    strategy = "brute" if rt is None else "sortcluster"
    labels, st = classify("brute", X, x_sq, X[seeds], zero)
    count = st.computed
    sums, counts = _cluster_sums(X, labels, k)
    for it in range(1, max_iter + 1):
        centers = sums / np.maximum(counts, 1)[:, None]
        empty = np.nonzero(counts == 0)[0]
        for j in empty:
            resid = np.square(X - centers[labels]).sum(axis=1)
            big = np.bincount(labels, minlength=k)[labels] > 1   # never empty another cluster
            r = int(np.argmax(np.where(big, resid, -1.0)))
            labels[r] = j
            centers[j] = X[r]
        if len(empty):
            sums, counts = _cluster_sums(X, labels, k)
        new, st = classify(strategy, X, x_sq, centers, zero, previous=labels, rt=rt)
        count += st.computed
        changed = np.nonzero(new != labels)[0]
        if len(changed) == 0:
            return labels, it, count
        # the sums move by the changed vectors only (late Lloyd steps move few of them)
        np.subtract.at(sums, labels[changed], X[changed])
        np.add.at(sums, new[changed], X[changed])
        counts = np.bincount(new, minlength=k)
        labels = new
    return labels, max_iter, count


INITS = ("random", "kmeans++", "sortmeans++")
READINGS = ("R1", "R2")


def initial_partition(X: np.ndarray, k: int, init: str, rng: np.random.Generator,
                      reading: str = "R2", rt=None) -> tuple:
    """The initial labels of LPCA for ``init`` in :data:`INITS` (``reading`` for sortmeans++).

    Returns (labels (N,), info) with info = {"seeds": indices or None, "distances": count,
    "kmeans_iterations": R2's Lloyd iterations or 0}.
    """
    if init not in INITS:
        raise ValueError(f"init={init!r}: expected one of {list(INITS)}")
    if reading not in READINGS:
        raise ValueError(f"sortmeans_reading={reading!r}: expected one of {list(READINGS)}")
    info = {"seeds": None, "distances": 0, "kmeans_iterations": 0}
    if init == "random":
        seeds, info["distances"] = random_seeds(X, k, rng)
    elif init == "kmeans++":
        seeds, info["distances"] = kmeans_plusplus(X, k, rng)
    elif reading == "R1":
        seeds, info["distances"] = kmeans_plusplus_sorted(X, k, rng)
    else:
        seeds, _ = kmeans_plusplus_sorted(X, k, rng)
        labels, info["kmeans_iterations"], info["distances"] = sort_means(X, seeds, rt=rt)
        info["seeds"] = seeds
        return labels, info
    info["seeds"] = seeds
    return _nearest_seed(X, X[seeds]), info
