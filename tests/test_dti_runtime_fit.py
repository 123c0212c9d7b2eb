"""The run-time compression's fit (pyclrender/animation/runtime_fit.py): the sketch spans the
rows, and the block step recovers what a too-small sketch leaves out."""
import numpy as np

from pyclrender.animation.runtime_fit import fit_runtime_bases, sketch_basis
from pyclrender.compression import make_subspace_data
from pyclrender.compression.pca import fit_subspaces


def residual(X, tbasis, labels):
    """Sum of squared residuals of each row in its cluster's affine subspace."""
    tb = tbasis.astype(np.float64)
    R = X - tb[labels, 0]
    A = np.einsum("nkd,nd->nk", tb[labels, 1:], R)
    return float(np.sum(R * R) - np.sum(A * A))


def test_the_sketch_is_orthonormal_and_spans_low_rank_rows():
    rng = np.random.default_rng(0)
    X = (rng.standard_normal((300, 12)) @ rng.standard_normal((12, 200))).astype(np.float32)
    Q = sketch_basis(X, 16, seed=1)
    assert Q.shape == (200, 16)
    np.testing.assert_allclose(Q.T @ Q, np.eye(16), atol=1e-5)
    left = X - (X @ Q) @ Q.T                         # rank 12 <= 16: nothing left out
    assert np.linalg.norm(left) < 1e-4 * np.linalg.norm(X)
    np.testing.assert_array_equal(Q, sketch_basis(X, 16, seed=1))     # seeded


def test_the_block_step_recovers_what_a_small_sketch_misses():
    # 8 clusters x (mean + 4 directions) span ~40 dimensions: a 16-column sketch misses most
    X, _ = make_subspace_data(1600, 400, 8, 4, noise=0.01, random_state=3)
    X = X.astype(np.float32)
    kw = dict(iterations=6, sketch_dim=16, seed=0)
    tb0, lab0, info = fit_runtime_bases(X, 8, 4, block_steps=0, **kw)
    tb1, lab1, _ = fit_runtime_bases(X, 8, 4, block_steps=1, **kw)
    assert info["sketch_dim"] == 16 and tb1.shape == (8, 5, 400)
    np.testing.assert_array_equal(lab0, lab1)        # the step changes subspaces, not labels
    r0, r1 = residual(X, tb0, lab0), residual(X, tb1, lab1)
    means, comps, _ = fit_subspaces(X.astype(np.float64), lab1, 8, 4)
    exact = residual(X, np.concatenate([means[:, None], comps], 1).astype(np.float32), lab1)
    assert r0 > 1.2 * exact                  # the lifted subspaces miss much of the clusters
    assert exact <= r1 < exact + 0.1 * (r0 - exact)   # one step closes 90 % of the gap


def test_without_a_sketch_the_fit_is_plain_lpca():
    from pyclrender.compression import LPCA
    X, _ = make_subspace_data(600, 48, 3, 2, noise=0.01, random_state=5)
    X = X.astype(np.float32)
    tb, lab, info = fit_runtime_bases(X, 3, 2, iterations=10, sketch_dim=48, seed=0)
    assert info["sketch_dim"] == 0
    m = LPCA(n_clusters=3, n_components=2, init="random", classify="brute", max_iter=10,
             random_state=0).fit(X.astype(np.float64))
    np.testing.assert_array_equal(lab, m.labels_)
    np.testing.assert_allclose(tb[:, 0], m.means_, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(tb[:, 1:], m.components_, rtol=1e-6, atol=1e-6)
