"""Warm-started subspace iteration against the full eigendecomposition (pca.py)."""
import numpy as np
import pytest

from pyclrender.compression.objective import objective_raw
from pyclrender.compression.pca import fit_subspaces, principal_subspace
from pyclrender.compression.pca_warm import fit_subspaces_warm, warm_subspace
from pyclrender.compression.synthetic import make_subspace_data


def captured(B, Q):
    return float(np.sum((B @ Q.T) ** 2))


@pytest.mark.parametrize("n, D", [(400, 30), (60, 120)])      # n > D and the Gram side n < D
def test_warm_start_converges_to_the_top_subspace(n, D):
    rng = np.random.default_rng(0)
    m = 5
    scales = np.concatenate([np.geomspace(10.0, 4.0, m), np.geomspace(2.0, 0.01, D - m)])
    P = rng.normal(size=(n, D)) * scales + 3.0
    mean, exact, used = principal_subspace(P, m)
    B = P - mean
    start = exact + 0.05 * rng.normal(size=exact.shape)       # a perturbed previous basis
    start = np.linalg.qr(start.T)[0].T
    res = warm_subspace(B, start, tol=1e-12, max_steps=60)
    assert res is not None
    basis, keep, steps = res
    assert keep == used == m
    np.testing.assert_allclose(basis @ basis.T, np.eye(m), atol=1e-12)      # orthonormal
    lead = captured(B, exact)
    assert abs(captured(B, basis) - lead) <= 1e-10 * lead                   # same objective
    assert np.allclose(np.abs(basis @ exact.T), np.eye(m), atol=1e-5)        # same directions


def test_each_step_captures_at_least_the_start():
    """No gap (slow convergence): a few steps need not reach the top, but never lose variance."""
    rng = np.random.default_rng(1)
    P = rng.normal(size=(300, 40)) * np.geomspace(1.0, 0.9, 40)
    mean, exact, _ = principal_subspace(P, 4)
    B = P - mean
    start = np.linalg.qr(rng.normal(size=(40, 4)))[0].T
    prev = captured(B, start)
    for steps in (1, 2, 3):
        basis, keep, n = warm_subspace(B, start, tol=0.0, max_steps=steps)
        assert n == steps and captured(B, basis) >= prev * (1 - 1e-12)
        prev = captured(B, basis)
    assert prev <= captured(B, exact) * (1 + 1e-12)


def test_lpca_round_matches_full_pca_and_never_raises_phi():
    X, truth = make_subspace_data(3000, 24, 6, 3, noise=0.2, spread=1.0, random_state=2)
    k, m = 6, 3
    rng = np.random.default_rng(3)
    labels = truth["labels"].copy()
    flip = rng.random(len(X)) < 0.3
    labels[flip] = rng.integers(k, size=int(flip.sum()))
    labels[:2] = 5                       # cluster 5 may shrink; one tiny cluster takes the exact route
    means, comps, used = fit_subspaces(X, labels, k, m)
    phi = objective_raw(X, labels, means, comps)
    from pyclrender.compression.classify import classify_brute
    x_sq = np.einsum("ij,ij->i", X, X)
    gaps = []
    for _ in range(4):
        labels = classify_brute(X, x_sq, means, comps)[0]
        full = fit_subspaces(X, labels, k, m, previous_means=means)
        means, comps, used, warm_steps = fit_subspaces_warm(X, labels, k, m, means, comps, used)
        np.testing.assert_array_equal(used, full[2])
        np.testing.assert_allclose(means, full[0], rtol=0, atol=1e-12)
        assert warm_steps > 0
        for j in range(k):
            np.testing.assert_allclose(comps[j] @ comps[j].T, np.eye(m), atol=1e-12)
        phi_full = objective_raw(X, labels, full[0], full[1])
        new = objective_raw(X, labels, means, comps)
        gaps.append(abs(new - phi_full) / phi_full)
        assert new <= phi * (1 + 1e-12)
        phi = new
    # far from converged labels the first round is within 1 %; the rounds refine it (1e-9 here)
    assert gaps[0] < 1e-2 and gaps[-1] < 1e-7
    assert all(b < a for a, b in zip(gaps, gaps[1:]))
