"""``pyclrender bench lpca``: SortCluster-LPCA against brute-force classification (identical
labels checked every iteration) and the seeding table, on a synthetic set with known subspace
structure and on PRT transfer data given as ``.prt`` folders.

The tables are in the shape of the thesis's Table 1; ``phi`` is the variance-normalised objective.
"""
from __future__ import annotations

from typing import Callable, Iterable, Optional

import numpy as np

from ..compression.bench import (LPCA_COLUMNS, SEEDING_COLUMNS, lpca_rows, seeding_rows,
                                 synthetic_dataset)
from ..device import Runtime

__all__ = ["LPCA_COLUMNS", "SEEDING_COLUMNS", "bench_lpca"]


def bench_lpca(rt: Optional[Runtime], datasets: Iterable[tuple], n_clusters: int,
               n_components: int, seeds: Iterable[int] = range(5),
               progress: Optional[Callable[[str], None]] = None) -> tuple:
    """(lpca rows, seeding rows) for each (X, name) in ``datasets``."""
    lpca, seeding = [], []
    for X, name in datasets:
        X = np.asarray(X)
        if progress:
            progress(f"{name}: {X.shape[0]:,} x {X.shape[1]} brute vs sortcluster")
        lpca += lpca_rows(X, name, n_clusters, n_components,
                          inits=("random", "kmeans++", "sortmeans++R1", "sortmeans++R2"), rt=rt)
        if progress:
            progress(f"{name}: seeding over seeds {list(seeds)}")
        seeding += seeding_rows(X, name, n_clusters, n_components, seeds=seeds, rt=rt)
    return lpca, seeding


def default_datasets(quick: bool, vectors: int = 20000, dim: int = 128) -> list:
    """The synthetic set: 32 overlapping 6-dimensional subspaces (4000 x 64 when quick)."""
    if quick:
        vectors, dim = 4000, 64
    return [synthetic_dataset(n_samples=vectors, n_features=dim)]
