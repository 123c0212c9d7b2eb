"""LPCA iterations on Dask workers, as map and reduce over a shared memory-mapped transfer.

Per iteration (:class:`DaskEngine`, the ``engine`` of
:func:`pyclrender.compression.iterate.lpca_iterations`):

* **map**: every worker classifies its shards of rows against the broadcast model (means,
  components; SortCluster derives its per-pair bound quantities from them) and returns the shard's
  labels with its per-cluster counts and distance statistics. Labels are the canonical argmin of
  :mod:`pyclrender.compression.classify` whatever the shard, so their concatenation in shard order
  is what one process computes.
* **reduce**: the per-cluster subspace update, a task a contiguous group of clusters: the worker
  gathers each cluster's rows (ascending, as the single-process path does) and runs the same
  :func:`~pyclrender.compression.pca_warm.update_cluster`, then the rows' squared residuals; the
  driver places means, bases and residuals by cluster and row, and sums phi exactly as
  :func:`~pyclrender.compression.objective.objective_raw` does.

Why not Gram matrices: a per-cluster scatter matrix is D x D float64 per shard, 800 MB for the
thesis's k = 256 clusters of D = 625 (order-5 transfer matrices) in every shard's answer, and
reducing sums of them in another order than the single-process warm PCA (which works on the rows)
cannot give its bytes. The cluster-group update ships no rows either: workers read them from the
``.prt``'s memory-mapped ``transfer.npy`` at a path every worker sees (one machine, or a shared
file system), and keep their shards resident (host and device) between iterations.

Seeding (SortMeans++, k-means++) and the rare re-seeding of an empty cluster stay on the driver.
"""
from __future__ import annotations

import os

import numpy as np

from ..compression.blas import single_thread
from ..compression.classify import ClassifyStats, classify, classify_brute
from ..compression.distance import residuals_sq
from ..compression.pca_warm import update_cluster
from .blocks import Progress, map_blocks, share
from .cluster import Cluster

SHARDS_PER_WORKER = 2         # classification shards: enough to balance, few to keep resident


def file_stamp(path) -> tuple:
    """(path, size, mtime): the key of a file's contents in the workers' caches, so a file
    written again at the same path is read again (inodes differ between NFS clients; these do
    not)."""
    st = os.stat(path)
    return str(path), st.st_size, st.st_mtime_ns


def _rows(src: tuple, n_rows: int):
    """The memory-mapped transfer as (V, D) float32 rows (read-only), opened once a process."""
    from .worker import cached

    def open_():
        if file_stamp(src[0]) != src:
            raise RuntimeError(f"{src[0]}: changed while the LPCA ran (or another file is at "
                               "that path on this worker)")
        a = np.load(src[0], mmap_mode="r")
        return a.reshape(n_rows, -1)
    return cached(("lpca-mmap", src, n_rows), open_)


def _shard(path: tuple, n_rows: int, s0: int, s1: int) -> tuple:
    """Rows s0..s1 as float64 with their squared norms, kept in the process (so the device keeps
    its copy too: :class:`~pyclrender.compression.classify_device.ResidentData`)."""
    from .worker import cached

    def load():
        X = np.ascontiguousarray(_rows(path, n_rows)[s0:s1], dtype=np.float64)
        return X, np.einsum("ij,ij->i", X, X)
    return cached(("lpca-shard", path, n_rows, s0, s1), load)


def _classify_task(shard: tuple, path: tuple, n_rows: int, strategy: str, model: tuple,
                   previous: np.ndarray, use_device: bool) -> tuple:
    from .worker import DEVICE_LOCK, runtime
    s0, s1 = shard
    X, x_sq = _shard(path, n_rows, s0, s1)
    means, comps = model
    with DEVICE_LOCK:
        rt = runtime() if use_device else None
        labels, stats = classify(strategy, X, x_sq, means, comps,
                                 previous=None if previous is None else previous[s0:s1], rt=rt)
    counts = np.bincount(labels, minlength=len(means))
    return labels, counts, stats


def _assign_task(shard: tuple, path: tuple, n_rows: int, model: tuple) -> np.ndarray:
    s0, s1 = shard
    X, x_sq = _shard(path, n_rows, s0, s1)
    means, comps = model
    return classify_brute(X, x_sq, means, comps)[0]


def _coefficients_task(shard: tuple, path: tuple, n_rows: int, model: tuple,
                       labels: np.ndarray) -> np.ndarray:
    s0, s1 = shard
    X, _ = _shard(path, n_rows, s0, s1)
    means, comps = model
    lab = labels[s0:s1]
    return np.einsum("vld,vd->vl", comps[lab], X - means[lab])   # as compress_to_folder's


def _update_task(group: tuple, path: tuple, n_rows: int, m: int, model: tuple,
                 order: np.ndarray, bounds: np.ndarray) -> tuple:
    """Clusters j0..j1 of the new labels: means, bases, counts used, and every member's squared
    residual (rows in ``order[bounds[j0]:bounds[j1]]``'s order)."""
    j0, j1 = group
    prev_means, prev_comps, prev_used = model
    X = _rows(path, n_rows)
    D = X.shape[1]
    g = j1 - j0
    means, comps = np.zeros((g, D)), np.zeros((g, m, D))
    used = np.zeros(g, dtype=np.int64)
    resid = []
    rows_all = order[bounds[j0]:bounds[j1]]
    P_all = np.asarray(X[rows_all], dtype=np.float64)
    with single_thread():                  # as fit_subspaces_warm and point_residuals do
        for j in range(j0, j1):
            lo, hi = bounds[j] - bounds[j0], bounds[j + 1] - bounds[j0]
            P = P_all[lo:hi]
            update_cluster(P, j - j0, m, means, comps, used,
                           None if prev_means is None else prev_means[j0:j1],
                           None if prev_comps is None else prev_comps[j0:j1],
                           None if prev_used is None else prev_used[j0:j1],
                           1e-6, 3, 12)
            if len(P):
                resid.append(residuals_sq(np.array(P), means[j - j0],  # X[idx]: a copy
                                          comps[j - j0]))
    return means, comps, used, (np.concatenate(resid) if resid else np.zeros(0))


class DaskEngine:
    """Classification and subspace updates of one LPCA run on the workers of ``cluster``.

    Parameters
    ----------
    cluster : :class:`~.cluster.Cluster`
    transfer_path : path of the ``.npy`` (the ``.prt``'s ``transfer.npy``) every worker can read
    n_rows, dim : its rows (vertices) and their dimension
    progress : callable(done, total, rate), optional
    """

    def __init__(self, cluster: Cluster, transfer_path, n_rows: int, dim: int, progress=None):
        self.cluster, self.client = cluster, cluster.client
        self.path = file_stamp(transfer_path)      # what the workers open, and its identity
        self.n_rows, self.dim = int(n_rows), int(dim)
        self.device_name = f"{cluster.n_workers} Dask workers ({cluster.device_name})"
        self.progress = Progress(progress)
        n_shards = max(1, min(self.n_rows, SHARDS_PER_WORKER * cluster.n_workers))
        edges = np.linspace(0, self.n_rows, n_shards + 1).round().astype(int)
        self.shards = [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]
        self._workers = None

    def _run(self, fn, blocks, *shared, pinned: bool = False) -> dict:
        """{block: result}; ``pinned``: shard i preferably on the same worker every round, where
        its rows are resident (host and device)."""
        prefer = None
        if pinned:
            if self._workers is None:
                self._workers = sorted(self.client.scheduler_info()["workers"])
            prefer = self._workers
        try:
            return dict(map_blocks(self.client, fn, blocks, *shared, progress=self.progress,
                                   prefer=prefer))
        finally:
            self.progress.tick(final=True)

    def classify(self, strategy: str, means: np.ndarray, components: np.ndarray,
                 previous: np.ndarray) -> tuple:
        """Labels of all rows and the summed :class:`ClassifyStats` (the map step)."""
        model = share(self.client, (means, components))
        prev = None if previous is None else share(self.client, np.asarray(previous))
        res = self._run(_classify_task, self.shards, self.path, self.n_rows, strategy, model,
                        prev, strategy != "brute", pinned=True)
        labels = np.concatenate([res[s][0] for s in self.shards]).astype(np.int64)
        stats = ClassifyStats()
        for s in self.shards:                         # fixed order: the same integers anyway
            st = res[s][2]
            stats.computed += st.computed
            stats.skipped += st.skipped
            stats.canonical += st.canonical
            stats.ambiguous += st.ambiguous
            for key, v in st.seconds.items():
                stats.seconds[key] = stats.seconds.get(key, 0.0) + v
        return labels, stats

    def assign(self, means: np.ndarray, components: np.ndarray) -> np.ndarray:
        """Brute-force nearest subspaces of all rows (the estimator's last assignment)."""
        model = share(self.client, (means, components))
        res = self._run(_assign_task, self.shards, self.path, self.n_rows, model, pinned=True)
        return np.concatenate([res[s] for s in self.shards]).astype(np.int64)

    def coefficients(self, means: np.ndarray, components: np.ndarray,
                     labels: np.ndarray) -> np.ndarray:
        """Every row's coordinates in its cluster's subspace (V, n), float64."""
        model = share(self.client, (means, components))
        lab = share(self.client, np.asarray(labels))
        res = self._run(_coefficients_task, self.shards, self.path, self.n_rows, model, lab,
                        pinned=True)
        return np.concatenate([res[s] for s in self.shards])

    def groups(self, counts: np.ndarray) -> list:
        """Contiguous cluster ranges of about equal rows, a few a worker."""
        k = len(counts)
        n_groups = max(1, min(k, 3 * self.cluster.n_workers))
        cum = np.concatenate([[0], np.cumsum(counts)])
        cuts = np.searchsorted(cum, np.linspace(0, cum[-1], n_groups + 1)[1:-1], side="left")
        edges = np.unique(np.concatenate([[0], cuts, [k]]))
        return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]

    def update(self, labels: np.ndarray, k: int, m: int, previous_means, previous_components,
               previous_used) -> tuple:
        """(means, components, used, phi_raw) as fit_subspaces_warm + objective_raw give them."""
        labels = np.asarray(labels, dtype=np.int64)
        order = np.argsort(labels, kind="stable")
        bounds = np.searchsorted(labels[order], np.arange(k + 1))
        model = share(self.client, (previous_means, previous_components, previous_used))
        order_f = share(self.client, order)
        bounds_f = share(self.client, bounds)
        groups = self.groups(np.diff(bounds))
        res = self._run(_update_task, groups, self.path, self.n_rows, m, model, order_f, bounds_f)
        means, comps = np.zeros((k, self.dim)), np.zeros((k, m, self.dim))
        used = np.zeros(k, dtype=np.int64)
        resid = np.zeros(len(labels))
        for (j0, j1) in groups:
            gm, gc, gu, gr = res[(j0, j1)]
            means[j0:j1], comps[j0:j1], used[j0:j1] = gm, gc, gu
            resid[order[bounds[j0]:bounds[j1]]] = gr
        return means, comps, used, float(np.sum(resid))
