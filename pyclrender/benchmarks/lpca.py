"""``pyclrender bench lpca``: SortCluster-LPCA against brute-force classification (identical
labels checked every iteration) and the seeding table, on a synthetic set with known subspace
structure and on PRT transfer data given as ``.prt`` folders.

The tables are in the shape of the thesis's Table 1; ``phi`` is the variance-normalised objective.
"""
from __future__ import annotations

from typing import Callable, Iterable, Optional

from pathlib import Path

import numpy as np

from ..compression.bench import (LPCA_COLUMNS, SEEDING_COLUMNS, lpca_rows, seeding_rows,
                                 synthetic_dataset)
from ..device import Runtime

__all__ = ["LPCA_COLUMNS", "SEEDING_COLUMNS", "bench_lpca"]


INITS = ("random", "kmeans++", "sortmeans++R1", "sortmeans++R2")


def bench_lpca(rt: Optional[Runtime], datasets: Iterable[tuple], n_clusters: int,
               n_components: int, seeds: Iterable[int] = range(5), inits: Iterable[str] = INITS,
               max_iter: int = 100, progress: Optional[Callable[[str], None]] = None,
               lpca_done: Optional[Callable[[list], None]] = None) -> tuple:
    """(lpca rows, seeding rows) for each (X, name) in ``datasets``; ``lpca_done`` is given the
    classification rows as soon as they exist, before the (longer) seeding runs."""
    lpca, seeding = [], []
    inits, seeds = tuple(inits), tuple(seeds)
    datasets = [(np.asarray(X), name) for X, name in datasets]
    for X, name in datasets:
        if progress:
            progress(f"{name}: {X.shape[0]:,} x {X.shape[1]} brute vs sortcluster")
        lpca += lpca_rows(X, name, n_clusters, n_components, inits=inits, rt=rt,
                          max_iter=max_iter)
    if lpca_done:
        lpca_done(lpca)
    for X, name in datasets:
        if progress:
            progress(f"{name}: seeding over seeds {list(seeds)}")
        seeding += seeding_rows(X, name, n_clusters, n_components, inits=inits, seeds=seeds,
                                rt=rt, max_iter=max_iter)
    return lpca, seeding


def prt_dataset(path) -> tuple:
    """(X, name) from a ``.prt`` folder: one row a vertex, its transfer vector or matrix
    flattened (float64), named after the mesh, type and order."""
    from ..prt.storage import load_transfer
    data = load_transfer(path)
    X = np.asarray(data.transfer, dtype=np.float64).reshape(len(data.transfer), -1)
    meta = data.meta
    mesh = Path(str(meta.get("source") or path)).stem
    kind = meta.get("spec", {}).get("kind", "prt")
    return X, f"{mesh}-{kind}-order{meta.get('order', '?')}"


def default_datasets(quick: bool, vectors: int = 20000, dim: int = 128) -> list:
    """The synthetic set: 32 overlapping 6-dimensional subspaces (4000 x 64 when quick)."""
    if quick:
        vectors, dim = 4000, 64
    return [synthetic_dataset(n_samples=vectors, n_features=dim)]
