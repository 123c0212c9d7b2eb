"""The cluster update of LPCA: a mean and a principal subspace per cluster, deterministically.

Cluster j with n_j vectors gets m_j = min(m, n_j - 1) directions (n_j - 1 directions already pass
through all its points); directions whose variance is below ``rel_tol`` times the largest are
dropped rather than kept as noise, and missing rows are zero (never arbitrary vectors, which would
fake a low error). High D (PRT, BTF) is handled through the Gram matrix of the smaller side of the
centred n_j x D block, never a D x D covariance when n_j < D.
"""
from __future__ import annotations

import numpy as np


def principal_subspace(P: np.ndarray, m: int, rel_tol: float = 1e-10) -> tuple:
    """Mean and top principal directions of the rows of P.

    Returns
    -------
    mean : ndarray (D,)
    basis : ndarray (m, D): orthonormal rows, then zero rows
    m_used : int, the number of nonzero rows
    """
    n, D = P.shape
    mean = P.mean(axis=0)
    basis = np.zeros((m, D))
    m_max = min(m, n - 1)
    if m_max <= 0:
        return mean, basis, 0
    B = P - mean
    if n >= D:
        lam, V = np.linalg.eigh(B.T @ B)                 # ascending
        lam, V = lam[::-1], V[:, ::-1]
        dirs = V.T
    else:
        lam, V = np.linalg.eigh(B @ B.T)
        lam, V = lam[::-1], V[:, ::-1]
        dirs = None
    lam_max = lam[0]
    if not lam_max > 0:
        return mean, basis, 0
    keep = int(np.count_nonzero(lam[:m_max] > rel_tol * lam_max))
    if keep == 0:
        return mean, basis, 0
    if dirs is None:
        dirs = (B.T @ V[:, :keep]).T                     # U = B^T v / sigma, re-normalised below
    else:
        dirs = dirs[:keep]
    # Re-orthonormalise (the Gram route loses a little orthogonality), then fix each sign so the
    # largest-magnitude entry is positive (svd_flip style): the same input gives the same basis.
    Q, _ = np.linalg.qr(dirs.T)
    Q = Q.T
    big = np.argmax(np.abs(Q), axis=1)
    Q *= np.sign(Q[np.arange(keep), big])[:, None]
    basis[:keep] = Q
    return mean, basis, keep


def fit_subspaces(X: np.ndarray, labels: np.ndarray, n_clusters: int, n_components: int,
                  previous_means: np.ndarray = None) -> tuple:
    """PCA per cluster. An empty cluster keeps ``previous_means`` (or zeros) and no directions.

    Returns means (k, D), components (k, m, D), n_components_per_cluster (k,).
    """
    N, D = X.shape
    means = np.zeros((n_clusters, D))
    comps = np.zeros((n_clusters, n_components, D))
    used = np.zeros(n_clusters, dtype=np.int64)
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n_clusters + 1))
    for j in range(n_clusters):
        idx = order[bounds[j]:bounds[j + 1]]
        if len(idx) == 0:
            if previous_means is not None:
                means[j] = previous_means[j]
            continue
        means[j], comps[j], used[j] = principal_subspace(X[idx], n_components)
    return means, comps, used


def members(labels: np.ndarray, n_clusters: int) -> list:
    """Indices of each cluster's vectors, ascending."""
    order = np.argsort(labels, kind="stable")
    bounds = np.searchsorted(labels[order], np.arange(n_clusters + 1))
    return [order[bounds[j]:bounds[j + 1]] for j in range(n_clusters)]
