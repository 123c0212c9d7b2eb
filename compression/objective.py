"""The LPCA objective phi: the sum of squared distances of the vectors to their clusters' subspaces.

phi_raw = sum_n d_{a(n)}(x_n)^2. Two normalisations are reported: by sum |x_n|^2 (the energy) and by
sum |x_n - xbar|^2 (the variance about the global mean). The tables (lpca.csv, seeding.csv) use the
latter, ``phi_var``: it is the fraction of variance left unexplained, 1 for a single cluster with
no components, independent of an offset of the data (PRT data carry a large mean), and comparable
across data sets. The thesis's Table 1 does not say which it used.
"""
from __future__ import annotations

import numpy as np

from .blas import single_thread
from .distance import residuals_sq
from .pca import members


def point_residuals(X: np.ndarray, labels: np.ndarray, means: np.ndarray,
                    components: np.ndarray) -> np.ndarray:
    """Squared residual of every vector to its own cluster's subspace (explicit residuals).

    A function of (X, labels, model) only, so brute and sortcluster get identical values.
    """
    out = np.zeros(len(X))
    with single_thread():                        # one small product per cluster (blas.py)
        for j, idx in enumerate(members(labels, len(means))):
            if len(idx):
                out[idx] = residuals_sq(X[idx], means[j], components[j])
    return out


def objective_raw(X: np.ndarray, labels: np.ndarray, means: np.ndarray,
                  components: np.ndarray) -> float:
    """phi_raw: the sum of squared residuals."""
    return float(np.sum(point_residuals(X, labels, means, components)))


def normalisers(X: np.ndarray) -> dict:
    """sum |x|^2 ("energy") and sum |x - xbar|^2 ("variance") of the data."""
    X = np.asarray(X, dtype=np.float64)
    return {"energy": float(np.sum(X * X)),
            "variance": float(np.sum((X - X.mean(axis=0)) ** 2))}


def normalised(phi_raw: float, norms: dict) -> dict:
    """phi_raw with both normalisations; a zero normaliser (all-zero or constant data) gives 0."""
    def ratio(den):
        return phi_raw / den if den > 0 else 0.0
    return {"phi_raw": phi_raw, "phi_energy": ratio(norms["energy"]),
            "phi_var": ratio(norms["variance"])}
