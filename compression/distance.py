"""Squared distances from vectors to affine subspaces: the one routine every classifier uses.

A cluster j is a mean ``mu_j`` (D,) and a basis ``U_j`` (m, D) with orthonormal rows, padded with
zero rows when the cluster has fewer than m directions (a zero row spans nothing, so it changes no
distance). For a vector x, r = x - mu_j, c = U_j r, and the squared distance to the subspace is
d^2 = |r|^2 - |c|^2.

Fast path (:func:`distances_to_cluster`): BLAS products of the expanded form
|x|^2 - 2 x.mu + |mu|^2 - |U x - U mu|^2. Its rounding error is bounded by ``gamma * S`` with
S = |x|^2 + |mu_j|^2 and ``gamma`` from :func:`error_scale` (dot-product error bounds, e.g. Higham,
"Accuracy and Stability of Numerical Algorithms", 2002, section 3.1, with a safety factor).
Different callers may batch rows differently, so BLAS may round the same pair differently; the
labels are nevertheless identical because ties within the error band are settled by
:func:`canonical_distance_sq`, which is exactly rounded sums (math.fsum) and so depends on nothing
but the pair. See ``classify.resolve_labels``.
"""
from __future__ import annotations

import math

import numpy as np

# Where d^2 < this fraction of |r|^2 the subtraction |r|^2 - |c|^2 has cancelled away most digits:
# recompute those from the explicit residual r - U^T c (the notes' pitfall).
_CANCELLATION = 1e-6


def error_scale(n_features: int, n_components: int) -> float:
    """gamma: |computed d^2 - true d^2| <= gamma * (|x|^2 + |mu|^2) for the fast path.

    The terms |x|^2, x.mu, |mu|^2 and the m squared coefficients each carry a dot-product error of
    at most about D u times their magnitude (u = 2**-53); all are bounded by S, and the m
    coefficient terms by 4 sqrt(m) D u S. A factor 32 (m + 1) (D + 8) u covers them with room.
    """
    return 32.0 * (n_components + 1) * (n_features + 8) * 2.0 ** -53


def distances_to_cluster(X: np.ndarray, x_sq: np.ndarray, mean: np.ndarray,
                         basis: np.ndarray) -> tuple:
    """Squared distances of rows X to one affine subspace, by BLAS.

    Parameters
    ----------
    X : ndarray of shape (n, D), float64
    x_sq : ndarray of shape (n,), the rows' squared norms
    mean : ndarray of shape (D,)
    basis : ndarray of shape (m, D), orthonormal (or zero) rows

    Returns
    -------
    d_sq : ndarray (n,), squared distance to the subspace
    rho_sq : ndarray (n,), squared distance to the mean
    coef : ndarray (n, m), coordinates U (x - mean)
    """
    W = np.concatenate([mean[None, :], basis], axis=0)      # (m + 1, D): one product for all
    P = X @ W.T                                              # (n, m + 1)
    mu_w = W @ mean                                          # |mu|^2 and U mu
    rho_sq = np.maximum(x_sq - 2.0 * P[:, 0] + mu_w[0], 0.0)
    coef = P[:, 1:] - mu_w[1:]
    d_sq = np.maximum(rho_sq - np.einsum("ij,ij->i", coef, coef), 0.0)
    bad = d_sq < _CANCELLATION * rho_sq
    if np.any(bad):
        R = X[bad] - mean
        coef_b = R @ basis.T
        E = R - coef_b @ basis
        d_sq[bad] = np.einsum("ij,ij->i", E, E)
        rho_sq[bad] = np.einsum("ij,ij->i", R, R)
        coef[bad] = coef_b
    return d_sq, rho_sq, coef


def distances_to_all(X: np.ndarray, x_sq: np.ndarray, means: np.ndarray,
                     components: np.ndarray, chunk: int = 8192) -> np.ndarray:
    """Squared distances (n, k) of rows X to every subspace: one BLAS product per row chunk.

    The brute-force classification's kernel, and the honest baseline: N k D (m + 1) flops in a
    single matrix product, the expanded form and its cancellation fix as in
    :func:`distances_to_cluster`.
    """
    k, m, D = components.shape
    W = np.concatenate([means[:, None, :], components], axis=1).reshape(k * (m + 1), D)
    mu_w = np.einsum("jld,jd->jl", W.reshape(k, m + 1, D), means)      # |mu_j|^2, U_j mu_j
    out = np.empty((len(X), k))
    for s in range(0, len(X), chunk):
        P = (X[s:s + chunk] @ W.T).reshape(-1, k, m + 1)
        rho_sq = np.maximum(x_sq[s:s + chunk, None] - 2.0 * P[:, :, 0] + mu_w[None, :, 0], 0.0)
        coef = P[:, :, 1:] - mu_w[None, :, 1:]
        d_sq = np.maximum(rho_sq - np.einsum("njl,njl->nj", coef, coef), 0.0)
        rows, cols = np.nonzero(d_sq < _CANCELLATION * rho_sq)
        for j in np.unique(cols):
            r = rows[cols == j]
            d_sq[r, j] = residuals_sq(X[s + r], means[j], components[j])
        out[s:s + chunk] = d_sq
    return out


def residuals_sq(X: np.ndarray, mean: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Squared residuals |r - U^T U r|^2 from explicit residual vectors (accurate; for phi)."""
    R = X - mean
    E = R - (R @ basis.T) @ basis
    return np.einsum("ij,ij->i", E, E)


def canonical_distance_sq(x: np.ndarray, mean: np.ndarray, basis: np.ndarray) -> float:
    """d^2 of one vector to one subspace with exactly rounded sums: a function of the pair only.

    Used only to settle near-ties, so its cost (O(D m) Python-level fsum calls) does not matter.
    """
    r = np.asarray(x, dtype=np.float64) - mean
    e = r.copy()
    for u in basis:
        c = math.fsum(r * u)
        if c != 0.0:
            e -= c * u
    return math.fsum(e * e)
