"""The LPCA cluster update after the first iteration: only the top m of D directions, warm-started.

Every iteration changes few vectors, so each cluster's new principal subspace is close to its
previous one. Per cluster j (B = centred rows, n_j x D, Sigma = B^T B):

* Block step with Rayleigh-Ritz: S = orth([Q_prev, Sigma Q_prev]) (D x 2m), the top m eigenpairs
  of S^T Sigma S give Q. Q_prev lies in span(S), so Q captures at least the variance Q_prev does
  about the new mean: phi cannot rise by the update (the monotonicity argument of exact PCA holds).
* Repeated (from Q) until every Ritz pair's residual |Sigma q - theta q| <= ``tol`` * theta_1, at most
  ``max_steps`` times; a cluster that has not converged, or is too small for a warm start (fewer
  than 2m + 1 vectors, fewer directions than m before), gets the exact route of
  :func:`.pca.principal_subspace` (Gram matrix when n_j < D).
* A residual below tol theta_1 puts every Ritz value within tol^2 theta_1^2 / gap of an eigenvalue
  (Kato-Temple); with tol = 1e-7 the captured variance, hence phi, agrees with the full
  eigendecomposition to far below 1e-9 relative (tests/test_pca_warm.py measures it).

The means are recomputed from the sorted rows each iteration (the gather that B needs anyway), so a
resumed run reproduces an uninterrupted one bit for bit.
"""
from __future__ import annotations

import numpy as np

from .pca import principal_subspace


def _sign_fix(Q: np.ndarray) -> np.ndarray:
    """Rows orthonormalised (QR) and signed so the largest-magnitude entry is positive."""
    Q, _ = np.linalg.qr(Q.T)
    Q = Q.T
    big = np.argmax(np.abs(Q), axis=1)
    Q *= np.sign(Q[np.arange(len(Q)), big])[:, None]
    return Q


def warm_subspace(B: np.ndarray, Q0: np.ndarray, tol: float = 1e-7, max_steps: int = 4,
                  rel_tol: float = 1e-10):
    """Top len(Q0) principal directions of the centred block B from the start Q0 (m, D).

    Returns (basis (m, D), m_used) or None when it did not converge within max_steps.
    """
    m = len(Q0)
    Q = Q0.T                                                   # (D, m)
    for _ in range(max_steps):
        Y = B.T @ (B @ Q)                                      # Sigma Q
        S, _ = np.linalg.qr(np.concatenate([Q, Y], axis=1))   # (D, 2m), span holds Q
        BS = B @ S
        theta, V = np.linalg.eigh(BS.T @ BS)                   # ascending
        theta, V = theta[::-1][:m], V[:, ::-1][:, :m]
        Q = S @ V
        if not theta[0] > 0:
            return None
        R = B.T @ (BS @ V) - Q * theta[None, :]
        if np.all(np.linalg.norm(R, axis=0) <= tol * theta[0]):
            keep = int(np.count_nonzero(theta > rel_tol * theta[0]))
            basis = np.zeros((m, B.shape[1]))
            basis[:keep] = _sign_fix(Q[:, :keep].T)
            return basis, keep
    return None


def fit_subspaces_warm(X: np.ndarray, labels: np.ndarray, n_clusters: int, n_components: int,
                       previous_means: np.ndarray, previous_components: np.ndarray,
                       previous_used: np.ndarray, tol: float = 1e-7) -> tuple:
    """Like :func:`.pca.fit_subspaces` (same outputs) with each cluster warm-started from its
    previous basis. Returns means (k, D), components (k, m, D), n_components_per_cluster (k,),
    and the number of clusters that took the exact route."""
    N, D = X.shape
    k, m = n_clusters, n_components
    means = np.zeros((k, D))
    comps = np.zeros((k, m, D))
    used = np.zeros(k, dtype=np.int64)
    order = np.argsort(labels, kind="stable")
    Xs = X[order]                                              # clusters contiguous
    bounds = np.searchsorted(labels[order], np.arange(k + 1))
    exact = 0
    for j in range(k):
        P = Xs[bounds[j]:bounds[j + 1]]
        if len(P) == 0:
            means[j] = previous_means[j]
            continue
        res = None
        if len(P) > 2 * m and previous_used[j] == m:
            means[j] = P.mean(axis=0)
            res = warm_subspace(P - means[j], previous_components[j], tol)
        if res is None:
            means[j], comps[j], used[j] = principal_subspace(P, m)
            exact += 1
        else:
            comps[j], used[j] = res
    return means, comps, used, exact
