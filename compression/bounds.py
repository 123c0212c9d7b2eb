"""Host side of the SortCluster bounds: per-pair quantities, per-vector thresholds, and the scan.

The derivation and the float32 error argument are in ``kernels/lpca_bounds.cl``; in short, for x in
cluster i, cluster j is pruned only when a lower bound of d(x, A_j) exceeds an upper bound of
d_i(x) (B1 with the mean of i as anchor, B2 with the projection of x on A_i). Everything here is
computed in float64 and rounded towards safety when it becomes float32: lower bounds round down
(``_down32``), thresholds round up (``_up32``), and the float64 rounding of the distances
themselves is covered by the slack ``gamma * S`` of :func:`.distance.error_scale`.

:func:`bound_scan_numpy` is both the numpy path of the estimator (``device=None``) and the
reference the kernel is tested against; :func:`bound_scan_device` runs the kernel.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyopencl as cl

from ..core.launch import global_size, local_size_for
from ..device import Runtime
from ..selfcheck import check
from .distance import distances_to_cluster, error_scale
from .pca import members

_F32 = np.float32


def _down32(v) -> np.ndarray:
    """The largest float32 at or below v (float32 rounding, then one step down: always <= v)."""
    return np.nextafter(np.asarray(v, dtype=np.float64).astype(_F32), _F32(-np.inf))


def _up32(v) -> np.ndarray:
    """The smallest-ish float32 at or above v."""
    return np.nextafter(np.asarray(v, dtype=np.float64).astype(_F32), _F32(np.inf))


@dataclass
class PairQuantities:
    """Per-pair quantities of one iteration's model, float32, computed once per iteration."""
    order: np.ndarray          # (k, k) int32: row i sorted by kappa_ij ascending (stable)
    kappa_sorted: np.ndarray   # (k, k) float32 lower bounds of d(mu_i, A_j), along ``order``
    a: np.ndarray              # (k, k) |r_ij|^2
    g: np.ndarray              # (k, k, m) U_i r_ij
    C: np.ndarray              # (k, k, m, m) U_j U_i^T
    dmu: np.ndarray            # (k, k) >= |mu'_i| + |mu'_j| >= |mu_i - mu_j| (centred means)
    gamma: float               # the float64 error scale of the host's distances


def pair_quantities(means: np.ndarray, components: np.ndarray, gamma: float) -> PairQuantities:
    """kappa, a, g and C for every ordered pair (i, j): O(k^2 D m) work in three BLAS products,
    O(k^2 m^2) memory; no (k, k, D) array.

    With delta_ij = mu_i - mu_j and proj_ij = U_j delta_ij:
    a_ij = |delta_ij|^2 - |proj_ij|^2 = |r_ij|^2, g_ij = U_i delta_ij - U_i U_j^T proj_ij = U_i r_ij.
    The means are first centred on their average (which changes no delta), so the expanded forms
    cancel against |mu'| = |mu - mean(mu)| rather than the data's offset. Each dot product carries
    a float64 error of at most about D u times its magnitudes, all bounded by
    M_ij = |mu'_i| + |mu'_j| (>= |delta_ij|): the errors of a, g and C stay below
    gamma M_ij^2, gamma M_ij and gamma, which ``dmu`` >= M_ij (used for the kernel's host_gamma
    term and for kappa's lower bound) covers with room.
    """
    k, m, D = components.shape
    Mc = means - means.mean(axis=0)
    nrm = np.einsum("jd,jd->j", Mc, Mc)
    dsq = np.maximum(nrm[:, None] + nrm[None, :] - 2.0 * (Mc @ Mc.T), 0.0)
    flat = components.reshape(k * m, D)
    P = (Mc @ flat.T).reshape(k, k, m)                               # [i, j, l] = u_jl . mu'_i
    own = P[np.arange(k), np.arange(k)]                              # [j, l] = u_jl . mu'_j
    proj = P - own[None, :, :]                                       # U_j delta_ij
    a = np.maximum(dsq - np.einsum("ijl,ijl->ij", proj, proj), 0.0)
    np.fill_diagonal(a, 0.0)
    G = (flat @ flat.T).reshape(k, m, k, m)                          # [i, q, j, l] = u_iq . u_jl
    # U_i delta_ij = own[i] - P[j, i]; (U_i U_j^T proj)_q = sum_l G[i, q, j, l] proj_l
    g = (own[:, None, :] - P.transpose(1, 0, 2)) - np.einsum("iqjl,ijl->ijq", G, proj)
    C = G.astype(_F32).transpose(0, 2, 3, 1)                         # [i, j, l, l'] = u_jl . u_il'
    # (float32 first, then the strided copy: half the bytes moved)
    rn = np.sqrt(nrm)
    M = rn[:, None] + rn[None, :]
    kappa_low = _down32(np.sqrt(np.maximum(a - gamma * M ** 2, 0.0)))
    np.fill_diagonal(kappa_low, 0.0)
    order = np.argsort(kappa_low, axis=1, kind="stable").astype(np.int32)
    return PairQuantities(
        order=order,
        kappa_sorted=np.ascontiguousarray(np.take_along_axis(kappa_low, order, axis=1)),
        a=a.astype(_F32), g=np.ascontiguousarray(g, dtype=_F32),
        C=np.ascontiguousarray(C), dmu=_up32(M), gamma=float(gamma))


def point_thresholds(d_sq: np.ndarray, rho_sq: np.ndarray, coef: np.ndarray, slack_scale: np.ndarray,
                     gamma: float) -> tuple:
    """Float32 inputs of the scan for vectors whose current cluster gave (d^2, rho^2, coef).

    ``slack_scale`` is S_max = |x|^2 + max_j |mu_j|^2: every computed squared distance of x is
    within gamma S_max of the truth. d_up^2 = d^2 + 3 gamma S_max then bounds the canonical d_i^2
    from above and every other canonical d_j^2 from below by a margin (classify.py needs that).

    Returns coef32 (n, m), thr1 (n,), thr2sq (n,).
    """
    slack = gamma * slack_scale
    d_up = np.sqrt(d_sq + 3.0 * slack)
    rho_up = np.sqrt(rho_sq + slack)
    coef32 = np.ascontiguousarray(coef, dtype=_F32)
    # |c - coef32| <= 2^-24 |c| (rounding) + gamma sqrt(S) (float64 error of c): 2^-23 covers both.
    dc = 2.0 ** -23 * np.sqrt(np.einsum("ij,ij->i", coef, coef)) + gamma * np.sqrt(slack_scale)
    return coef32, _up32(rho_up + d_up), _up32((2.0 * d_up + dc) ** 2)


def bound_scan_numpy(labels: np.ndarray, coef32: np.ndarray, thr1: np.ndarray,
                     thr2sq: np.ndarray, pq: PairQuantities) -> np.ndarray:
    """Candidate mask (n, k) uint8: 1 where cluster j survives the bound tests (own cluster: 1).

    Same float32 inputs and the same tests as the kernel, evaluated in float64 (the error term E
    is the kernel's, so anything pruned here is pruned safely too).
    """
    n = len(labels)
    k = pq.order.shape[0]
    m = pq.g.shape[2]
    cand = np.zeros((n, k), dtype=np.uint8)
    if n == 0:
        return cand
    eps = float(np.finfo(_F32).eps)
    kappa = np.empty((k, k))
    np.put_along_axis(kappa, pq.order.astype(np.int64), pq.kappa_sorted.astype(np.float64), axis=1)
    for i in np.unique(labels):
        rows = np.nonzero(labels == i)[0]
        c = coef32[rows].astype(np.float64)                           # (r, m)
        ca = np.abs(c)
        b1 = kappa[i][None, :] > thr1[rows, None].astype(np.float64)   # pruned by B1
        g = pq.g[i].astype(np.float64)                                 # (k, m)
        Cf = pq.C[i].astype(np.float64).reshape(k * m, m)              # rows (j, l)
        Cc = (c @ Cf.T).reshape(-1, k, m)
        tC = np.square((ca @ np.abs(Cf).T).reshape(-1, k, m)).sum(axis=2)
        cc = np.einsum("rl,rl->r", c, c)[:, None]
        a = pq.a[i].astype(np.float64)[None]
        q = a + 2.0 * (c @ g.T) + cc - np.einsum("rjl,rjl->rj", Cc, Cc)
        dm = pq.dmu[i].astype(np.float64)[None] + np.sqrt(cc)
        err = ((6.0 * m + 16.0) * eps * (a + 2.0 * (ca @ np.abs(g).T) + cc + tC)
               + 4.0 * pq.gamma * dm * dm)
        b2 = q - err > thr2sq[rows, None].astype(np.float64)
        keep = ~(b1 | b2)
        keep[:, i] = True
        cand[rows] = keep
    return cand


def bound_scan_device(rt: Runtime, labels: np.ndarray, coef32: np.ndarray, thr1: np.ndarray,
                      thr2sq: np.ndarray, pq: PairQuantities, local_size=None,
                      max_rows: int = None) -> np.ndarray:
    """The kernel ``lpca_bound_scan`` of kernels/lpca_bounds.cl; same result as the numpy path.

    Rows go in launches of at most ``max_rows`` (default: what the allocation limit allows).
    """
    n = len(labels)
    k = pq.order.shape[0]
    m = pq.g.shape[2]
    cand = np.zeros((n, k), dtype=np.uint8)
    if n == 0:
        return cand
    mf = cl.mem_flags

    def buf(a, dtype):
        return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR,
                         hostbuf=np.ascontiguousarray(a, dtype=dtype))

    knl = rt.kernel("lpca_bounds.cl", "lpca_bound_scan", defines=(f"LPCA_M={m}",))
    ls = local_size_for(rt, knl, local_size)
    pairs = [buf(pq.order, np.int32), buf(pq.kappa_sorted, _F32), buf(pq.a, _F32),
             buf(pq.g, _F32), buf(pq.C, _F32), buf(pq.dmu, _F32), _F32(pq.gamma)]
    # Rows per launch from the device's allocation limit (the widest per-row buffer is the
    # (rows, k) mask or the (rows, m) coefficients); results do not depend on the split.
    per_row = 4 * max(k, m, 1)
    step = max(1, min(n, int(rt.device.max_mem_alloc_size) // (2 * per_row), max_rows or n))
    for s in range(0, n, step):
        e = min(n, s + step)
        d_out = cl.Buffer(rt.ctx, mf.WRITE_ONLY, (e - s) * k)
        knl(rt.queue, (global_size(e - s, ls),), ls, np.uint32(e - s), np.uint32(k),
            buf(labels[s:e], np.int32), buf(coef32[s:e], _F32), buf(thr1[s:e], _F32),
            buf(thr2sq[s:e], _F32), *pairs, d_out)
        cl.enqueue_copy(rt.queue, cand[s:e], d_out)
    return cand


def own_distances(X: np.ndarray, x_sq: np.ndarray, labels: np.ndarray, means: np.ndarray,
                  components: np.ndarray) -> tuple:
    """(d^2, rho^2, coef) of every vector to its current cluster, by the brute-force routine."""
    n, m = len(X), components.shape[1]
    d, rho, coef = np.empty(n), np.empty(n), np.empty((n, m))
    for i, idx in enumerate(members(labels, len(means))):
        if len(idx):
            d[idx], rho[idx], coef[idx] = distances_to_cluster(X[idx], x_sq[idx], means[i],
                                                               components[i])
    return d, rho, coef


def scan_inputs(X: np.ndarray, x_sq: np.ndarray, labels: np.ndarray, means: np.ndarray,
                components: np.ndarray, own: tuple) -> tuple:
    """The scan's inputs from the own-cluster (d^2, rho^2, coef):
    (coef32, thr1, thr2sq, PairQuantities)."""
    k, m, D = components.shape
    gamma = error_scale(D, m)
    mu_sq = np.einsum("jd,jd->j", means, means)
    return (*point_thresholds(*own, x_sq + mu_sq.max(), gamma),
            pair_quantities(means, components, gamma))


@check("lpca: distance-bound scan vs numpy")
def _check_bound_scan(rt: Runtime) -> tuple:
    from .pca import fit_subspaces
    from .synthetic import make_subspace_data
    n, k, D, m = (200, 8, 16, 3) if rt.oclgrind else (4000, 16, 48, 6)
    X, truth = make_subspace_data(n, D, k, m, noise=0.2, spread=1.5, random_state=1)
    labels = truth["labels"].copy()
    labels[::5] = (labels[::5] + 1) % k
    means, comps, _ = fit_subspaces(X, labels, k, m)
    x_sq = np.einsum("ij,ij->i", X, X)
    args = scan_inputs(X, x_sq, labels, means, comps, own_distances(X, x_sq, labels, means, comps))
    wrong = np.count_nonzero(bound_scan_device(rt, labels, *args) != bound_scan_numpy(labels, *args))
    return float(wrong), 0.0
