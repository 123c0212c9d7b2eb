"""kernels/lpca_classify.cl: SortCluster and brute force on the device, labels identical to the
host's float64 brute force (the reference), ties to the lowest index, on every device."""
import numpy as np
import pytest

from pyclrender.compression.classify import classify_brute, classify_sortcluster
from pyclrender.compression.classify_device import (classify_brute_device, error_constant,
                                                    sortcluster_kernel)
from pyclrender.compression.pca import fit_subspaces
from pyclrender.compression.synthetic import make_subspace_data


def scenario(n, D, k, m, seed, offset=0.0):
    X, truth = make_subspace_data(n, D, k, m, noise=0.25, spread=1.0, random_state=seed)
    X = X + offset                                     # PRT-like: a large common mean
    rng = np.random.default_rng(seed)
    labels = truth["labels"].copy()
    flip = rng.random(n) < 0.25
    labels[flip] = rng.integers(k, size=int(flip.sum()))
    means, comps, _ = fit_subspaces(X, labels, k, m)
    comps[1, m - 1:] = 0.0                             # a cluster with fewer directions
    return X, np.einsum("ij,ij->i", X, X), labels, means, comps


def sizes(rt):
    return (160, 13, 6, 3) if rt.oclgrind else (3000, 61, 24, 5)   # D not a multiple of 8


@pytest.mark.parametrize("seed, offset", [(0, 0.0), (1, 40.0)])
def test_device_strategies_equal_host_brute_force(rt, seed, offset):
    n, D, k, m = sizes(rt)
    X, x_sq, labels, means, comps = scenario(n, D, k, m, seed, offset)
    want, _ = classify_brute(X, x_sq, means, comps)
    got, stats = classify_sortcluster(X, x_sq, means, comps, labels, rt)
    np.testing.assert_array_equal(got, want)
    assert 0 < stats.skipped and stats.ambiguous < 0.05 * n     # the kernel decides nearly all
    got_b, stats_b = classify_brute_device(X, x_sq, means, comps, None, rt)
    np.testing.assert_array_equal(got_b, want)
    assert stats_b.ambiguous < 0.05 * n


def test_undecided_vectors_are_flagged_never_guessed(rt):
    """Before the host settles them, every label the kernel claims is the reference's."""
    n, D, k, m = sizes(rt)
    X, x_sq, labels, means, comps = scenario(n, D, k, m, 2, 40.0)
    want, _ = classify_brute(X, x_sq, means, comps)
    lab, amb, ev = sortcluster_kernel(rt, X, means, comps, labels)
    sure = amb == 0
    np.testing.assert_array_equal(lab[sure], want[sure])
    assert np.all((ev >= 1) & (ev <= k))


def tie_scenario(n=300, D=6, seed=11):
    """Two parallel lines 2 apart, vectors on the mid-plane: exact ties, rotated at random."""
    rng = np.random.default_rng(seed)
    Q = np.linalg.qr(rng.normal(size=(D, D)))[0]
    means = np.zeros((2, D))
    means[0, 1] = 2.0
    comps = np.zeros((2, 1, D))
    comps[:, 0, 0] = 1.0
    Xl = np.zeros((n, D))
    Xl[:, 0] = rng.uniform(-5.0, 5.0, size=n)
    Xl[:, 1] = 1.0
    return Xl @ Q, means @ Q, comps @ Q


def test_ties_are_flagged_and_go_to_the_lowest_index(rt):
    X, means, comps = tie_scenario(n=60 if rt.oclgrind else 300)
    x_sq = np.einsum("ij,ij->i", X, X)
    want, _ = classify_brute(X, x_sq, means, comps)
    for previous in (np.zeros(len(X), dtype=np.int64), np.ones(len(X), dtype=np.int64)):
        _, amb, _ = sortcluster_kernel(rt, X, means, comps, previous)
        assert np.all(amb == 1)                          # float32 cannot separate a tie
        got, _ = classify_sortcluster(X, x_sq, means, comps, previous, rt)
        np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(classify_brute_device(X, x_sq, means, comps, None, rt)[0],
                                  want)


@pytest.mark.parametrize("local_size", [1, 8])
def test_independent_of_work_group_size(rt, local_size):
    n, D, k, m = sizes(rt)
    X, x_sq, labels, means, comps = scenario(n, D, k, m, 3, 5.0)
    a = sortcluster_kernel(rt, X, means, comps, labels)
    b = sortcluster_kernel(rt, X, means, comps, labels, local_size=local_size)
    for u, v in zip(a, b):
        np.testing.assert_array_equal(u, v)


def test_zero_dimensional_subspaces_are_nearest_means(rt):
    rng = np.random.default_rng(8)
    X = rng.normal(size=(150, 5)) + rng.integers(0, 3, size=(150, 1)) * 2.0
    means = X[:6] + 0.1
    comps = np.zeros((6, 0, 5))
    x_sq = np.einsum("ij,ij->i", X, X)
    want = np.argmin(np.square(X[:, None] - means[None]).sum(axis=2), axis=1)
    got, stats = classify_sortcluster(X, x_sq, means, comps, rng.integers(6, size=150), rt)
    np.testing.assert_array_equal(got, want)
    np.testing.assert_array_equal(classify_brute_device(X, x_sq, means, comps, None, rt)[0], want)


def test_error_constant_bounds_a_float32_distance():
    """The kernel's bound |d2 - f^2| <= kappa s (lpca_classify.cl), checked on float32 numpy
    arithmetic with sequential lane sums (the kernel's order), far from exceeded."""
    rng = np.random.default_rng(4)
    D, m = 61, 5
    DP = (D + 7) // 8 * 8
    kappa = error_constant(DP, m)
    worst = 0.0
    for _ in range(200):
        U = np.linalg.qr(rng.normal(size=(D, m)))[0].T
        x, mu = rng.normal(size=D) * 3, rng.normal(size=D) * 3
        r = np.zeros(DP, dtype=np.float32)
        r[:D] = x.astype(np.float32) - mu.astype(np.float32)
        U32 = np.zeros((m, DP), dtype=np.float32)
        U32[:, :D] = U
        lanes = r.reshape(-1, 8)
        s = np.float32(0)
        acc = np.zeros(8, dtype=np.float32)
        cs = np.zeros((m, 8), dtype=np.float32)
        for d in range(len(lanes)):
            acc += lanes[d] * lanes[d]
            cs += U32[:, d * 8:(d + 1) * 8] * lanes[d]
        s = acc.sum(dtype=np.float32)
        c = cs.sum(axis=1, dtype=np.float32)
        d2 = np.float32(s - np.sum(c * c, dtype=np.float32))
        rr = r[:D].astype(np.float64)
        exact = rr @ rr - np.sum((U @ rr) ** 2)
        worst = max(worst, abs(float(d2) - exact) / (kappa * float(s)))
    assert worst < 1.0


def test_resident_copy_follows_in_place_changes(rt):
    n, D, k, m = sizes(rt)
    X, x_sq, labels, means, comps = scenario(n, D, k, m, 5)
    classify_sortcluster(X, x_sq, means, comps, labels, rt)      # X now resident
    X[: n // 2] = X[n // 2: 2 * (n // 2)]                        # same array, new contents
    x_sq = np.einsum("ij,ij->i", X, X)
    want, _ = classify_brute(X, x_sq, means, comps)
    np.testing.assert_array_equal(classify_sortcluster(X, x_sq, means, comps, labels, rt)[0], want)
