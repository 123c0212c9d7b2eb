"""Seeding: k-means++ draws by D^2, SortMeans++ R1 == k-means++, sort-means == brute force."""
import numpy as np
import pytest
from scipy import stats

from pyclrender.compression import make_subspace_data
from pyclrender.compression.seeding import (initial_partition, kmeans_plusplus,
                                            kmeans_plusplus_sorted, nearest_center, random_seeds,
                                            sort_means, sort_means_assign)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
@pytest.mark.parametrize("shape", [(2000, 16, 12, 3, 0.1), (500, 40, 30, 2, 1.0)])
def test_r1_returns_exactly_the_kmeanspp_seeds(seed, shape):
    N, D, k, m, noise = shape
    X, _ = make_subspace_data(N, D, k, m, noise=noise, spread=2.0, random_state=seed)
    plain, n_plain = kmeans_plusplus(X, k, np.random.default_rng(seed))
    fast, n_fast = kmeans_plusplus_sorted(X, k, np.random.default_rng(seed))
    np.testing.assert_array_equal(fast, plain)
    assert n_fast < n_plain                          # the triangle inequality saved work


def test_kmeanspp_draws_by_squared_distance():
    """Chi-square of the (first, second) seed pairs against P(a) D(b | a)^2 / sum D(. | a)^2."""
    X = np.array([[0.0, 0], [1, 0], [0, 2], [3, 3], [-1, 4], [5, -1]])
    n = len(X)
    d2 = np.square(X[:, None] - X[None]).sum(axis=2)
    expected = d2 / d2.sum(axis=1, keepdims=True) / n
    rng = np.random.default_rng(5)
    trials = 30000
    counts = np.zeros((n, n))
    for _ in range(trials):
        a, b = kmeans_plusplus(X, 2, rng)[0]
        counts[a, b] += 1
    assert np.all(counts[np.eye(n, dtype=bool)] == 0)    # never the same vector twice
    off = ~np.eye(n, dtype=bool)
    _, p = stats.chisquare(counts[off], expected[off] * trials)
    assert p > 1e-3


def test_degenerate_data_still_gives_k_distinct_seeds():
    X = np.ones((10, 3))
    for fn in (kmeans_plusplus, kmeans_plusplus_sorted):
        seeds, _ = fn(X, 4, np.random.default_rng(0))
        assert len(set(seeds.tolist())) == 4
    assert len(set(random_seeds(X, 10, np.random.default_rng(0))[0].tolist())) == 10


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sort_means_assignment_equals_brute_force(seed):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(3000, 10)) + rng.integers(0, 4, size=(3000, 1)) * 3.0
    centers = X[rng.choice(3000, 20, replace=False)] + 0.01
    start = rng.integers(20, size=3000)
    got, count = sort_means_assign(X, centers, start)
    want = np.argmin(np.square(X[:, None] - centers[None]).sum(axis=2), axis=1)
    np.testing.assert_array_equal(got, want)
    assert count < 3000 * 20


def test_sort_means_converges_to_a_lloyd_fixed_point():
    X, _ = make_subspace_data(1500, 8, 6, 2, noise=0.2, random_state=4)
    seeds, _ = kmeans_plusplus(X, 6, np.random.default_rng(0))
    labels, iters, _ = sort_means(X, seeds)
    assert iters < 50
    centers = np.array([X[labels == j].mean(axis=0) for j in range(6)])
    np.testing.assert_array_equal(nearest_center(X, centers), labels)


@pytest.mark.parametrize("init, reading", [("random", "R2"), ("kmeans++", "R2"),
                                           ("sortmeans++", "R1"), ("sortmeans++", "R2")])
def test_initial_partition_labels_every_vector(init, reading):
    X, _ = make_subspace_data(600, 8, 5, 2, random_state=1)
    labels, info = initial_partition(X, 5, init, np.random.default_rng(2), reading)
    assert labels.shape == (600,) and labels.min() >= 0 and labels.max() < 5
    assert len(set(info["seeds"].tolist())) == 5


def test_r1_partition_equals_kmeanspp_partition():
    X, _ = make_subspace_data(800, 8, 6, 2, random_state=3)
    a, _ = initial_partition(X, 6, "kmeans++", np.random.default_rng(9))
    b, _ = initial_partition(X, 6, "sortmeans++", np.random.default_rng(9), "R1")
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("init, reading, match", [("kmeans", "R1", "init"),
                                                  ("sortmeans++", "R9", "sortmeans_reading")])
def test_unknown_init_or_reading_is_refused(init, reading, match):
    with pytest.raises(ValueError, match=match):
        initial_partition(np.zeros((5, 2)), 2, init, np.random.default_rng(0), reading)
