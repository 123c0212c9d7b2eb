"""A data set with known subspace structure: k affine subspaces of dimension n in R^D, plus noise.

Means are spread by ``spread``; each subspace has a random orthonormal basis (QR of a Gaussian)
and Gaussian coefficients with standard deviations falling from 1 to 0.3, so the principal
directions are well separated; isotropic noise of standard deviation ``noise`` is added.
The best possible objective is then about N (D - n) noise^2.
"""
from __future__ import annotations

import numpy as np


def make_subspace_data(n_samples: int, n_features: int, n_clusters: int, n_components: int,
                       noise: float = 0.05, spread: float = 3.0, random_state=None) -> tuple:
    """Vectors (N, D) drawn from ``n_clusters`` subspaces, and the truth.

    Returns
    -------
    X : ndarray (n_samples, n_features)
    truth : dict with "labels" (N,), "means" (k, D), "bases" (k, n, D), "noise"
    """
    for name, v, lo in (("n_samples", n_samples, 1), ("n_features", n_features, 1),
                        ("n_clusters", n_clusters, 1), ("n_components", n_components, 0)):
        if int(v) != v or v < lo:
            raise ValueError(f"{name}={v!r}: expected an integer >= {lo}")
    if n_components > n_features:
        raise ValueError(f"n_components={n_components} exceeds n_features={n_features}")
    if noise < 0 or spread < 0:
        raise ValueError(f"noise={noise} and spread={spread} must be >= 0")
    rng = np.random.default_rng(random_state)
    means = rng.normal(scale=spread, size=(n_clusters, n_features))
    bases = np.empty((n_clusters, n_components, n_features))
    for j in range(n_clusters):
        q, _ = np.linalg.qr(rng.normal(size=(n_features, n_components)))
        bases[j] = q.T
    labels = rng.integers(n_clusters, size=n_samples)
    scales = np.linspace(1.0, 0.3, n_components) if n_components else np.zeros(0)
    coefs = rng.normal(size=(n_samples, n_components)) * scales
    X = means[labels] + np.einsum("nl,nld->nd", coefs, bases[labels])
    X += rng.normal(scale=noise, size=X.shape)
    return X, {"labels": labels, "means": means, "bases": bases, "noise": noise}
