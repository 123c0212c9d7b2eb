"""The run-time compression's fit: LPCA of reconstructed T rows, classified in a sketch of their
span, then one block step of each cluster's subspace in the full space of the gathers.

The run-time model's error is mostly its fitting sample's size: with ~100 rows a cluster, the
16-dimensional subspaces of 1,024- or 4,096-dimensional rows are poorly estimated, and more
clusters or components made it worse (cornell-animated 128 x 72, 1,024 gathers, 8 frames:
relit error against the dense tensor 7.3 % with 12,000 rows x 120 clusters x 16 components; the
reconstructed rows alone 3.4 %). Four times the rows made brute-force LPCA in the full space too
slow (its classification is rows x clusters x components x gathers), so:

1. a randomized range finder with one power step (Halko, Martinsson and Tropp 2011, algorithm 4.3
   with q = 1) gives an orthonormal ``sketch_dim``-column basis Q of the rows' span (256 columns
   kept 96 % of the energy of those 1,024-gather rows);
2. :class:`pyclrender.compression.LPCA` runs on the rows' coordinates X Q (classification and
   subspaces in ``sketch_dim`` dimensions instead of N);
3. each cluster's subspace, lifted to the full space (components Q^T), takes one warm block step
   with Rayleigh-Ritz on the cluster's full rows (:func:`..compression.pca_warm.warm_subspace`),
   which recovers what the sketch left out, near-field spikes local to a cluster above all.

Measured on the rows above (offline, against the dense tensor; contended timings): 48,000 rows,
120 clusters, 16 components: exact full-space PCA after the sketched LPCA 4.64 % (26 s for that
PCA), the lifted subspaces alone 6.48 %, one block step 4.55 % (3.2 s); 240 clusters 3.65 %,
24 components 3.69 %.
"""
from __future__ import annotations

import numpy as np

from ..compression import LPCA
from ..compression.pca_warm import fit_subspaces_warm


def sketch_basis(X: np.ndarray, dim: int, seed: int) -> np.ndarray:
    """Orthonormal (N, dim) float32 basis of (most of) the row space of X (n, N): the range of
    X^T X Omega for a seeded Gaussian Omega (N, dim)."""
    rng = np.random.default_rng([seed, 59])
    omega = rng.standard_normal((X.shape[1], dim)).astype(np.float32)
    Y = X.T @ (X @ omega)                                  # one power step
    Q, _ = np.linalg.qr(Y.astype(np.float64))
    return Q.astype(np.float32)


def fit_runtime_bases(X: np.ndarray, n_clusters: int, n_components: int, *, iterations: int,
                      sketch_dim: int, seed: int, block_steps: int = 1) -> tuple:
    """(tbasis (C, K + 1, N) float32, mean first; labels (n,) int32; info dict) of the rows X
    (n, N) float32. ``sketch_dim`` >= N classifies in the full space (no sketch);
    ``block_steps`` = 0 keeps the lifted subspaces (what the sketch alone gives: tests)."""
    X = np.ascontiguousarray(X, np.float32)
    n, N = X.shape
    C = int(min(n_clusters, n))
    k = int(min(n_components, N - 1))
    if sketch_dim >= N or sketch_dim <= k:
        Q = None
        Z = X.astype(np.float64)
    else:
        Q = sketch_basis(X, int(sketch_dim), seed)
        Z = (X @ Q).astype(np.float64)
    model = LPCA(n_clusters=C, n_components=k, init="random", classify="brute",
                 max_iter=int(iterations), random_state=seed).fit(Z)
    labels = model.labels_.astype(np.int32)
    info = {"lpca_iterations": int(model.n_iter_), "objective": model.objective_["phi_var"],
            "rows": int(n), "sketch_dim": 0 if Q is None else int(Q.shape[1])}
    if Q is None:
        tbasis = np.concatenate([model.means_[:, None], model.components_], axis=1)
        return tbasis.astype(np.float32), labels, info
    lifted = model.components_ @ Q.T.astype(np.float64)                  # (C, k, N)
    if block_steps == 0:
        sums = np.zeros((C, N))
        np.add.at(sums, labels, X)                             # empty clusters: zero means
        means = sums / np.maximum(np.bincount(labels, minlength=C), 1)[:, None]
        return np.concatenate([means[:, None], lifted], axis=1).astype(np.float32), labels, info
    used = np.count_nonzero(np.any(model.components_ != 0, axis=2), axis=1)
    # tol = 0: exactly block_steps steps a cluster, from its lifted subspace
    means, comps, _, _ = fit_subspaces_warm(X, labels, C, k, previous_components=lifted,
                                            previous_used=used, tol=0.0,
                                            max_steps=int(block_steps))
    return np.concatenate([means[:, None], comps], axis=1).astype(np.float32), labels, info
