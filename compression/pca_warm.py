"""The LPCA cluster update after the first iteration: only the top m of D directions, warm-started.

Every iteration changes few vectors, so each cluster's new principal subspace is close to its
previous one. Per cluster j (B = centred rows, n_j x D, Sigma = B^T B):

* Block step with Rayleigh-Ritz: S = orth([Q_prev, Sigma Q_prev]) (D x 2m), the top m eigenpairs
  of S^T Sigma S give Q. Q_prev lies in span(S), so Q captures at least the variance Q_prev does
  about the new mean: phi cannot rise by the update (the monotonicity argument of exact PCA holds).
* Repeated (from Q) until a step raises the captured variance by at most ``tol`` times the cluster's
  residual energy, at most ``max_steps`` (3) times an iteration; the iterations of LPCA continue
  the refinement, so the subspaces converge with the labels. Clusters of at most 2m vectors take
  the exact route of :func:`.pca.principal_subspace`; a cluster without a previous basis of m
  directions starts from its own largest rows (:func:`cold_start`, up to 12 steps).
* Tolerance against the full eigendecomposition (tests/test_pca_warm.py): on converged labels the
  same subspaces to 1e-5 and the same captured variance to 1e-10 relative; over LPCA rounds the
  objective within 1e-3 relative of full-PCA LPCA, never rising.

The means are recomputed from the sorted rows each iteration (the gather that B needs anyway), so a
resumed run reproduces an uninterrupted one bit for bit.
"""
from __future__ import annotations

import numpy as np

from .blas import single_thread
from .pca import principal_subspace


def _sign_fix(Q: np.ndarray) -> np.ndarray:
    """Rows orthonormalised (QR) and signed so the largest-magnitude entry is positive."""
    Q, _ = np.linalg.qr(Q.T)
    Q = Q.T
    big = np.argmax(np.abs(Q), axis=1)
    Q *= np.sign(Q[np.arange(len(Q)), big])[:, None]
    return Q


def warm_subspace(B: np.ndarray, Q0: np.ndarray, tol: float = 1e-6, max_steps: int = 3,
                  rel_tol: float = 1e-10):
    """Top len(Q0) principal directions of the centred block B, from the start Q0 (m, D).

    Block steps with Rayleigh-Ritz until the captured variance sum(theta) rises by at most
    ``tol`` times the block's residual energy |B|^2 - sum(theta), or ``max_steps``. Each step's
    subspace contains the previous one, so the captured variance never falls.
    Returns (basis (m, D), m_used, steps), or None when B has no variance.
    """
    m = len(Q0)
    Q = Q0.T                                                   # (D, m)
    total = float(np.einsum("ij,ij->", B, B))
    cap_prev = float(np.sum((B @ Q) ** 2))
    for step in range(1, max_steps + 1):
        Y = B.T @ (B @ Q)                                      # Sigma Q
        S, _ = np.linalg.qr(np.concatenate([Q, Y], axis=1))   # (D, 2m), span holds Q
        BS = B @ S
        theta, V = np.linalg.eigh(BS.T @ BS)                   # ascending
        theta, V = theta[::-1][:m], V[:, ::-1][:, :m]
        Q = S @ V
        if not theta[0] > 0:
            return None
        cap = float(theta.sum())
        if cap - cap_prev <= tol * max(total - cap, 0.0):
            break
        cap_prev = cap
    keep = int(np.count_nonzero(theta > rel_tol * theta[0]))
    basis = np.zeros((m, B.shape[1]))
    basis[:keep] = _sign_fix(Q[:, :keep].T)
    return basis, keep, step


def cold_start(B: np.ndarray, m: int) -> np.ndarray:
    """A deterministic start for a cluster with no previous basis: its m rows of largest norm,
    orthonormalised (they lie in the data's span, so the first step is already informative)."""
    rows = np.argsort(-np.einsum("ij,ij->i", B, B), kind="stable")[:m]
    return np.linalg.qr(B[rows].T)[0].T


def fit_subspaces_warm(X: np.ndarray, labels: np.ndarray, n_clusters: int, n_components: int,
                       previous_means: np.ndarray = None, previous_components: np.ndarray = None,
                       previous_used: np.ndarray = None, tol: float = 1e-6,
                       max_steps: int = 3, cold_steps: int = 12) -> tuple:
    """Like :func:`.pca.fit_subspaces` (same outputs) with each cluster's subspace by block steps
    from its previous basis (or, without one, from :func:`cold_start` with ``cold_steps``).
    Clusters of at most 2m vectors take the exact route. Returns means (k, D), components
    (k, m, D), n_components_per_cluster (k,), and block steps taken in all."""
    N, D = X.shape
    k, m = n_clusters, n_components
    means = np.zeros((k, D))
    comps = np.zeros((k, m, D))
    used = np.zeros(k, dtype=np.int64)
    order = np.argsort(labels, kind="stable")
    Xs = X[order]                                              # clusters contiguous
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    steps = 0
    with single_thread():                                      # thousands of small products
        for j in range(k):
            steps += update_cluster(Xs[bounds[j]:bounds[j + 1]], j, m, means, comps, used,
                                     previous_means, previous_components, previous_used, tol,
                                     max_steps, cold_steps)
    return means, comps, used, steps


def update_cluster(P, j, m, means, comps, used, previous_means, previous_components,
                    previous_used, tol, max_steps, cold_steps) -> int:
    """Fill row j of means/comps/used from the cluster's rows P; returns the block steps.

    One cluster's update, a function of its rows and its previous row j alone: the workers of
    :mod:`pyclrender.distributed.lpca` call it on their clusters and get the same bytes."""
    if len(P) == 0:
        if previous_means is not None:
            means[j] = previous_means[j]
        return 0
    res = None
    if len(P) > 2 * m and m > 0:
        means[j] = P.mean(axis=0)
        B = P - means[j]
        warm = previous_components is not None and previous_used[j] == m
        start = previous_components[j] if warm else cold_start(B, m)
        res = warm_subspace(B, start, tol, max_steps if warm else cold_steps)
    if res is None:
        means[j], comps[j], used[j] = principal_subspace(P, m)
        return 0
    comps[j], used[j], n_steps = res
    return n_steps
