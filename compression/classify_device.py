"""LPCA classification with the distances on an OpenCL device (kernels/lpca_classify.cl).

Two strategies with the host's signature (:mod:`.classify`):

* ``sortcluster`` on a device: the bound scan and the survivors' distances in one kernel, one work
  item per vector; no (N, k) array is formed anywhere.
* ``brute-device``: every cluster's distance in a kernel, for measuring the ratio on a GPU.

The kernel's distances are float32 with a proven error bound (the derivation is at the top of the
kernel file); a vector whose nearest cluster the intervals cannot prove is flagged "ambiguous" and
settled here by the host's float64 routine and :func:`.classify.resolve_labels` over all k
clusters, so the labels are the canonical argmin, identical to :func:`.classify.classify_brute`.

The data (N, D) go to the device once per array and stay there between iterations
(:class:`ResidentData`); per iteration only the model (k (m + 1) D floats) and the scan's inputs
travel.
"""
from __future__ import annotations

import math
import time
import weakref

import numpy as np
import pyopencl as cl

from ..core.launch import global_size, local_size_for
from ..device import Runtime
from .bounds import _up32, pair_quantities
from .distance import distances_to_all, error_scale

_F32 = np.float32
_U = 2.0 ** -24                     # float32 unit roundoff


def padded_dim(n_features: int) -> int:
    """D rounded up to a multiple of 8 (the kernel reads float8 lanes)."""
    return (n_features + 7) // 8 * 8


def _gamma(n: int) -> float:
    return n * _U / (1.0 - n * _U)


def kernel_constants(padded: int, m: int) -> tuple:
    """(kappa, eps_c, gs) of lpca_classify.cl for rows of ``padded`` floats and m components."""
    n8 = padded // 8 + 4
    return error_constant(padded, m), _gamma(n8) * (1.0 + _U) + _U, _gamma(n8)


def error_constant(padded: int, m: int) -> float:
    """kappa: |d2 - f(r_hat)^2| <= kappa * s for the kernel's float32 distance (lpca_classify.cl).

    n8 = DP/8 + 4 roundings bound each lane sum plus the tree; eps_c bounds a coefficient's error
    relative to |r|; the terms are the sum of squares, the coefficients' squares, the m-term sum and
    the final subtraction; (1 + 2 gamma(n8)) turns |r|^2 into the computed s; 1.01 is room.
    """
    n8 = padded // 8 + 4
    g = _gamma(n8)
    eps_c = g * (1.0 + _U) + _U
    sm = math.sqrt(m)
    K = g + eps_c * (2.0 * sm + m * eps_c) + _gamma(m + 1) * (1.0 + sm * eps_c) ** 2 + 2.02 * _U
    return K * (1.0 + 2.0 * g) * 1.01


class ResidentData:
    """X as padded float32 on one device, with its norms rounded up; reused while X lives."""

    _cache: dict = {}

    def __init__(self, rt: Runtime, X: np.ndarray):
        n, D = X.shape
        self.n, self.D, self.DP = n, D, padded_dim(D)
        X32 = np.zeros((n, self.DP), dtype=_F32)
        X32[:, :D] = X
        mf = cl.mem_flags
        self.X = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=X32)
        self.xn = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                            hostbuf=_up32(np.sqrt(np.einsum("ij,ij->i", X, X))))

    @classmethod
    def of(cls, rt: Runtime, X: np.ndarray) -> "ResidentData":
        """The resident copy of X on rt, made on first use and reused while the same array, with
        the same contents (sum of its entries as a fingerprint), is classified on the same
        runtime; dropped when X or rt is garbage."""
        key = (id(rt), id(X))
        stamp = (X.shape, float(np.add.reduce(X, axis=None)))
        hit = cls._cache.get(key)
        if hit is not None and hit[0]() is X and hit[1]() is rt and hit[2] == stamp:
            return hit[3]
        for k in [k for k, v in cls._cache.items() if v[0]() is None or v[1]() is None]:
            del cls._cache[k]
        data = cls(rt, X)
        cls._cache[key] = (weakref.ref(X), weakref.ref(rt), stamp, data)
        return data


def _model_buffers(rt: Runtime, means: np.ndarray, components: np.ndarray, DP: int) -> tuple:
    k, m, D = components.shape
    mu = np.zeros((k, DP), dtype=_F32)
    mu[:, :D] = means
    U = np.zeros((k, m, DP), dtype=_F32)
    U[:, :, :D] = components
    mf = cl.mem_flags
    mk = lambda a: cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=a)  # noqa: E731
    mn = _up32(np.sqrt(np.einsum("jd,jd->j", means, means)))
    return mk(mu), mk(U), mk(mn)


def _settle(X, x_sq, means, components, labels, ambiguous, gamma, stats) -> np.ndarray:
    """The host's float64 decision for the flagged vectors (all k clusters, canonical ties)."""
    from .classify import resolve_labels
    rows = np.nonzero(ambiguous)[0]
    stats.ambiguous = len(rows)
    if len(rows):
        Xr, xr = X[rows], x_sq[rows]
        dist = distances_to_all(Xr, xr, means, components)
        scale = xr[:, None] + np.einsum("jd,jd->j", means, means)[None, :]
        labels[rows], stats.canonical = resolve_labels(Xr, dist, scale, gamma, means, components)
        stats.computed += dist.size
    return labels


def _padded_model(components: np.ndarray) -> np.ndarray:
    k, m, D = components.shape
    return np.zeros((k, 1, D)) if m == 0 else components     # a zero row spans nothing


def classify_brute_device(X: np.ndarray, x_sq: np.ndarray, means: np.ndarray,
                          components: np.ndarray, previous: np.ndarray = None,
                          rt: Runtime = None, local_size=None) -> tuple:
    """Brute force with the N k distances in the kernel ``lpca_classify_brute``."""
    from .classify import ClassifyStats
    if rt is None:
        raise ValueError("brute-device needs an OpenCL device (device=...)")
    components = _padded_model(components)
    k, m, D = components.shape
    stats = ClassifyStats()
    n = len(X)
    labels = np.zeros(n, dtype=np.int32)
    amb = np.zeros(n, dtype=np.uint8)
    t0 = time.perf_counter()
    if n:
        data = ResidentData.of(rt, X)
        mu, U, mn = _model_buffers(rt, means, components, data.DP)
        knl = rt.kernel("lpca_classify.cl", "lpca_classify_brute",
                        defines=(f"LPCA_M={m}", f"LPCA_DP={data.DP}"))
        ls = local_size_for(rt, knl, local_size)
        mf = cl.mem_flags
        d_lab = cl.Buffer(rt.ctx, mf.WRITE_ONLY, labels.nbytes)
        d_amb = cl.Buffer(rt.ctx, mf.WRITE_ONLY, amb.nbytes)
        knl(rt.queue, (global_size(n, ls),), ls, np.uint32(n), np.uint32(k), data.X, data.xn,
            mu, U, mn, _F32(_up32(error_constant(data.DP, m))), _F32(_up32(error_scale(D, m))),
            d_lab, d_amb)
        cl.enqueue_copy(rt.queue, labels, d_lab)
        cl.enqueue_copy(rt.queue, amb, d_amb)
    t1 = time.perf_counter()
    stats.computed = n * k
    labels = _settle(X, x_sq, means, components, labels.astype(np.int64), amb,
                     error_scale(D, m), stats)
    stats.seconds.update(kernel=t1 - t0, settle=time.perf_counter() - t1)
    return labels, stats


def sortcluster_kernel(rt: Runtime, X: np.ndarray, means: np.ndarray, components: np.ndarray,
                       previous: np.ndarray, pq=None, local_size=None) -> tuple:
    """One launch of ``lpca_classify_sortcluster``: (labels, ambiguous, evaluated) per vector,
    before the host settles the ambiguous ones. ``components`` with m >= 1 rows."""
    k, m, D = components.shape
    n = len(X)
    gamma = error_scale(D, m)
    if pq is None:
        pq = pair_quantities(means, components, gamma)
    labels = np.zeros(n, dtype=np.int32)
    amb = np.zeros(n, dtype=np.uint8)
    evaluated = np.zeros(n, dtype=np.uint32)
    if n == 0:
        return labels, amb, evaluated
    data = ResidentData.of(rt, X)
    mu, U, mn = _model_buffers(rt, means, components, data.DP)
    mf = cl.mem_flags

    def buf(a, dtype):
        return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                         hostbuf=np.ascontiguousarray(a, dtype=dtype))

    knl = rt.kernel("lpca_classify.cl", "lpca_classify_sortcluster",
                    defines=(f"LPCA_M={m}", f"LPCA_DP={data.DP}"))
    ls = local_size_for(rt, knl, local_size)
    perm = np.argsort(previous, kind="stable")          # a work-group shares its clusters
    d_lab = cl.Buffer(rt.ctx, mf.WRITE_ONLY, labels.nbytes)
    d_amb = cl.Buffer(rt.ctx, mf.WRITE_ONLY, amb.nbytes)
    d_ev = cl.Buffer(rt.ctx, mf.WRITE_ONLY, evaluated.nbytes)
    kappa, eps_c, gs = kernel_constants(data.DP, m)
    mn_max = _up32(np.sqrt(np.einsum("jd,jd->j", means, means).max()))
    knl(rt.queue, (global_size(n, ls),), ls, np.uint32(n), np.uint32(k), buf(perm, np.int32),
        data.X, data.xn, mu, U, mn, _F32(_up32(kappa)), _F32(_up32(gamma)),
        _F32(_up32(eps_c)), _F32(_up32(gs)), _F32(mn_max), buf(previous, np.int32),
        buf(pq.order, np.int32), buf(pq.kappa_sorted, _F32), buf(pq.a, _F32),
        buf(pq.g, _F32), buf(pq.C, _F32), buf(pq.dmu, _F32), _F32(pq.gamma),
        d_lab, d_amb, d_ev)
    cl.enqueue_copy(rt.queue, labels, d_lab)
    cl.enqueue_copy(rt.queue, amb, d_amb)
    cl.enqueue_copy(rt.queue, evaluated, d_ev)
    return labels, amb, evaluated


def classify_sortcluster_device(X: np.ndarray, x_sq: np.ndarray, means: np.ndarray,
                                components: np.ndarray, previous: np.ndarray, rt: Runtime,
                                local_size=None) -> tuple:
    """SortCluster with the scan and the survivors' distances in ``lpca_classify_sortcluster``."""
    from .classify import ClassifyStats
    components = _padded_model(components)
    k, m, D = components.shape
    n = len(X)
    stats = ClassifyStats()
    previous = np.asarray(previous, dtype=np.int64)
    gamma = error_scale(D, m)
    if n == 0:
        return np.zeros(0, dtype=np.int64), stats
    t0 = time.perf_counter()
    pq = pair_quantities(means, components, gamma)
    t1 = time.perf_counter()
    labels, amb, evaluated = sortcluster_kernel(rt, X, means, components, previous, pq,
                                                local_size)
    t2 = time.perf_counter()
    stats.computed = int(evaluated.sum(dtype=np.int64))
    labels = _settle(X, x_sq, means, components, labels.astype(np.int64), amb, gamma, stats)
    stats.skipped = max(n * k - stats.computed, 0)
    stats.seconds.update(pairs=t1 - t0, kernel=t2 - t1, settle=time.perf_counter() - t2)
    return labels, stats


from ..selfcheck import check  # noqa: E402  (the selfcheck registry; imported last, as bounds.py does)


@check("lpca: SortCluster classification kernel vs host brute force")
def _selfcheck(rt: Runtime) -> tuple:
    """Labels of the device SortCluster and brute-force kernels against float64 host brute force
    on overlapping subspaces (D not a multiple of 8); error: the fraction of labels that differ."""
    from .classify import classify_brute, classify_sortcluster
    from .pca import fit_subspaces
    from .synthetic import make_subspace_data

    n, D, k, m = (120, 13, 5, 3) if rt.oclgrind else (2000, 61, 16, 4)
    X, truth = make_subspace_data(n, D, k, m, noise=0.25, spread=1.0, random_state=3)
    X = X + 20.0                                       # PRT-like: a large common mean
    labels = np.roll(truth["labels"], 7)               # a poor previous labelling to start from
    means, comps, _ = fit_subspaces(X, truth["labels"], k, m)
    x_sq = np.einsum("ij,ij->i", X, X)
    want, _ = classify_brute(X, x_sq, means, comps)
    got, _ = classify_sortcluster(X, x_sq, means, comps, labels, rt)
    got_b, _ = classify_brute_device(X, x_sq, means, comps, None, rt)
    return float(np.mean(got != want) + np.mean(got_b != want)), 0.0
