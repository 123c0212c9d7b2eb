"""SortCluster's distance bounds: lower bounds by an independent oracle, kernel == numpy reference."""
import numpy as np
import pytest

from pyclrender.compression import bounds
from pyclrender.compression.bounds import bound_scan_device, bound_scan_numpy, pair_quantities
from pyclrender.compression.distance import error_scale
from pyclrender.compression.pca import fit_subspaces
from pyclrender.compression.synthetic import make_subspace_data


def oracle_distance(x, mean, basis):
    """Distance to the affine subspace by least squares (numpy's lstsq, not our routine)."""
    B = basis[np.any(basis != 0, axis=1)].T
    r = x - mean
    if B.shape[1] == 0:
        return float(np.linalg.norm(r))
    coef = np.linalg.lstsq(B, r, rcond=None)[0]
    return float(np.linalg.norm(r - B @ coef))


def random_model(rng, k, D, m, spread=1.0):
    means = rng.normal(scale=spread, size=(k, D))
    comps = np.zeros((k, m, D))
    for j in range(k):
        mj = m if j % 3 else max(m - 2, 0)          # some clusters padded with zero rows
        if mj:
            comps[j, :mj] = np.linalg.qr(rng.normal(size=(D, mj)))[0].T
    return means, comps


def scan_inputs(X, labels, means, comps):
    """What classify_sortcluster hands to the scan."""
    x_sq = np.einsum("ij,ij->i", X, X)
    return bounds.scan_inputs(X, x_sq, labels, means, comps,
                              bounds.own_distances(X, x_sq, labels, means, comps))


def fitted_scenario(n, k, D, m, seed):
    X, truth = make_subspace_data(n, D, k, m, noise=0.2, spread=1.5, random_state=seed)
    labels = truth["labels"].copy()
    rng = np.random.default_rng(seed)
    flip = rng.random(n) < 0.2                       # some vectors start in a wrong cluster
    labels[flip] = rng.integers(k, size=int(flip.sum()))
    means, comps, _ = fit_subspaces(X, labels, k, m)
    return X, labels, means, comps


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounds_never_exceed_the_true_distance(seed):
    rng = np.random.default_rng(seed)
    k, D, m = 6, 9, 3
    means, comps = random_model(rng, k, D, m)
    X = rng.normal(size=(300, D)) * rng.choice([0.1, 1.0, 4.0], size=(300, 1))
    labels = rng.integers(k, size=len(X))
    pq = pair_quantities(means, comps, error_scale(D, m))
    kappa = np.empty((k, k))
    np.put_along_axis(kappa, pq.order.astype(np.int64), pq.kappa_sorted.astype(float), axis=1)
    for x, i in zip(X, labels):
        d_true = np.array([oracle_distance(x, means[j], comps[j]) for j in range(k)])
        rho_i = np.linalg.norm(x - means[i])
        c = comps[i] @ (x - means[i])
        p = means[i] + c @ comps[i]
        for j in range(k):
            assert kappa[i, j] - rho_i <= d_true[j] + 1e-9                     # B1
            dp = oracle_distance(p, means[j], comps[j])
            assert dp - d_true[i] <= d_true[j] + 1e-9                          # B2
            Cc = pq.C[i, j].astype(float) @ c                                  # closed form
            q = pq.a[i, j] + 2 * pq.g[i, j].astype(float) @ c + c @ c - Cc @ Cc
            assert abs(q - dp ** 2) <= 1e-5 * (1 + dp ** 2 + c @ c + pq.dmu[i, j] ** 2)


@pytest.mark.parametrize("seed", [3, 4])
def test_pruned_clusters_are_farther_and_pruning_happens(seed):
    X, labels, means, comps = fitted_scenario(1500, 8, 20, 3, seed)
    cand = bound_scan_numpy(labels, *scan_inputs(X, labels, means, comps))
    pruned = np.argwhere(cand == 0)
    assert len(pruned) > 0.3 * cand.size               # the bounds do something here
    for r, j in pruned[::7]:
        assert oracle_distance(X[r], means[j], comps[j]) > \
            oracle_distance(X[r], means[labels[r]], comps[labels[r]])
    assert np.all(cand[np.arange(len(X)), labels] == 1)


def test_identical_clusters_are_never_pruned():
    """A tie (two identical subspaces) must stay a candidate so the lowest index can win."""
    X, labels, means, comps = fitted_scenario(400, 4, 10, 2, 5)
    means[0], comps[0] = means[3], comps[3]
    cand = bound_scan_numpy(labels, *scan_inputs(X, labels, means, comps))
    on3 = labels == 3
    assert np.all(cand[on3, 0] == 1)


def sizes(rt):
    return (200, 8, 16, 3) if rt.oclgrind else (4000, 16, 48, 6)


@pytest.mark.parametrize("seed", [0, 1])
def test_kernel_matches_numpy_reference(rt, seed):
    n, k, D, m = sizes(rt)
    X, labels, means, comps = fitted_scenario(n, k, D, m, seed)
    comps[1, m - 1:] = 0.0                              # a cluster with fewer directions
    args = scan_inputs(X, labels, means, comps)
    want = bound_scan_numpy(labels, *args)
    got = bound_scan_device(rt, labels, *args)
    assert 0 < want.sum() < want.size
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("local_size", [1, 8])
def test_kernel_independent_of_batch_and_work_group(rt, local_size):
    n, k, D, m = sizes(rt)
    X, labels, means, comps = fitted_scenario(n, k, D, m, 7)
    c32, t1, t2, pq = scan_inputs(X, labels, means, comps)
    whole = bound_scan_device(rt, labels, c32, t1, t2, pq, local_size=local_size)
    h = n // 3
    parts = [bound_scan_device(rt, labels[s], c32[s], t1[s], t2[s], pq)
             for s in (slice(0, h), slice(h, n))]
    np.testing.assert_array_equal(whole, np.concatenate(parts))
    np.testing.assert_array_equal(whole, bound_scan_device(rt, labels, c32, t1, t2, pq,
                                                           max_rows=37))


def test_kernel_empty_batch_is_noop(rt):
    X, labels, means, comps = fitted_scenario(50, 4, 8, 2, 0)
    c32, t1, t2, pq = scan_inputs(X, labels, means, comps)
    e = slice(0, 0)
    assert bound_scan_device(rt, labels[e], c32[e], t1[e], t2[e], pq).shape == (0, 4)
    assert bound_scan_numpy(labels[e], c32[e], t1[e], t2[e], pq).shape == (0, 4)


def tie_scenario(n=400, D=6, seed=11):
    """Two parallel lines 2 apart and vectors on the mid-plane between them: d_0 = d_1 = 1 and B2
    is tight (d(p_1, A_0) = 2 d_1). Rotated at random, so rounding is not trivially exact."""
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


def test_exact_ties_survive_the_float32_bounds():
    X, means, comps = tie_scenario()
    labels = np.ones(len(X), dtype=np.int64)          # all start in cluster 1
    cand = bound_scan_numpy(labels, *scan_inputs(X, labels, means, comps))
    assert np.all(cand[:, 0] == 1)


def test_near_ties_give_identical_labels_in_both_strategies(rt):
    """On the tie scenario the rounded distances disagree in the last bits; both strategies must
    still agree, settling ties by the exactly rounded distance (lowest index on equality)."""
    from pyclrender.compression.classify import classify_brute, classify_sortcluster
    X, means, comps = tie_scenario(n=100 if rt.oclgrind else 400)
    x_sq = np.einsum("ij,ij->i", X, X)
    brute, stats_b = classify_brute(X, x_sq, means, comps)
    for previous in (np.zeros(len(X), dtype=np.int64), np.ones(len(X), dtype=np.int64)):
        for device in (None, rt):
            sc, stats_s = classify_sortcluster(X, x_sq, means, comps, previous, device)
            np.testing.assert_array_equal(sc, brute)
    assert stats_b.canonical > 0 and stats_s.canonical > 0


def test_subspaces_of_dimension_zero_classify_like_brute(rt):
    """m = 0 (plain nearest means) is padded with a zero row on the device: same labels."""
    from pyclrender.compression.classify import classify_brute, classify_sortcluster
    rng = np.random.default_rng(8)
    X = rng.normal(size=(150, 5)) + rng.integers(0, 3, size=(150, 1)) * 2.0
    means = X[:6] + 0.1
    comps = np.zeros((6, 0, 5))
    x_sq = np.einsum("ij,ij->i", X, X)
    want, _ = classify_brute(X, x_sq, means, comps)
    got, stats = classify_sortcluster(X, x_sq, means, comps, rng.integers(6, size=150), rt)
    np.testing.assert_array_equal(got, want)
    assert stats.skipped > 0
