"""Shifted rank-1 lattices (pyclrender/core/lattice.py, kernels/lattice.h), the stratified lobe
directions of SDRC and MC: the generator against brute force, the one-point-a-row-and-column
property, the kernel against numpy on every device, chi-square of a shifted point through a
lobe sampler, and the variance it saves on a piecewise-constant integrand."""
import math

import numpy as np
import pytest

from chi2 import SphereGrid, chi2_test, warped_theta_edges
from pyclrender.core.lattice import lattice_device, lattice_generator, lattice_points
from pyclrender.core.sampling import pdf_numpy, reflect_local_numpy, sample_device

FIBONACCI = [13, 21, 34, 55, 89, 144, 233]


def min_wrapped_distance(p):
    """Smallest wrapped distance between two of the points p (n, 2), by all pairs."""
    d = np.abs(p[:, None, :] - p[None, :, :])
    d = np.minimum(d, 1.0 - d)
    d2 = (d ** 2).sum(-1)
    d2[np.arange(len(p)), np.arange(len(p))] = np.inf
    return math.sqrt(d2.min())


def test_fibonacci_sizes_spread_at_least_as_far_as_the_fibonacci_lattice():
    for a, b in zip(FIBONACCI[:-1], FIBONACCI[1:]):   # n = b, the Fibonacci generator a
        fib = min_wrapped_distance(lattice_points(b, g=a))
        assert min_wrapped_distance(lattice_points(b)) >= fib - 1e-12, b


@pytest.mark.parametrize("n", [3, 16, 50, 96, 97])
def test_generator_is_coprime_and_no_other_spreads_the_points_further(n):
    g = lattice_generator(n)
    assert math.gcd(g, n) == 1 and 1 <= g < n
    best = min_wrapped_distance(lattice_points(n, g=g))
    others = [min_wrapped_distance(lattice_points(n, g=c)) for c in range(1, n)
              if math.gcd(c, n) == 1]
    assert best >= max(others) - 1e-12


@pytest.mark.parametrize("n", [1, 2, 7, 96, 240])
def test_every_row_and_column_holds_one_point_whatever_the_shift(rng, n):
    for shift in rng.random((5, 2)):
        p = lattice_points(n, shift)
        assert p.min() >= 0 and p.max() < 1
        for axis in range(2):
            cells = np.floor((p[:, axis] - shift[axis]) * n + 0.5).astype(int) % n
            assert sorted(cells) == list(range(n))


def test_the_largest_mc_effort_gets_a_lattice(rng):
    """1e5 rays a point (MC's largest effort) is within MAX_POINTS; its generator, from a strided
    subset of candidates, still puts one point in every row and column."""
    n = 100_000
    g = lattice_generator(n)
    assert math.gcd(g, n) == 1 and 1 < g < n
    p = lattice_points(n, (0.3, 0.7))
    for axis, s in ((0, 0.3), (1, 0.7)):
        cells = np.floor((p[:, axis] - s) * n + 0.5).astype(int) % n
        assert len(np.unique(cells)) == n


def test_bad_sizes_are_refused():
    for n in (0, -3, (1 << 17) + 1):
        with pytest.raises(ValueError, match="lattice size"):
            lattice_generator(n)


@pytest.mark.parametrize("n", [1, 7, 96, 4096])
def test_kernel_equals_numpy(rt, rng, n):
    m = 64 if rt.oclgrind else 4096
    j = rng.integers(0, n, m)
    shift = rng.random((m, 2)).astype(np.float32)
    shift[:4] = [[0, 0], [0.9999999, 0.9999999], [0.5, 0.0], [1 - 1 / n, 1 - 1 / n]]
    got = lattice_device(rt, n, j, shift)
    want = lattice_points(n, g=lattice_generator(n))[j] + shift.astype(np.float64)
    want -= np.floor(want)
    assert got.min() >= 0 and got.max() < 1
    d = np.abs(got - want)
    np.testing.assert_array_less(np.minimum(d, 1 - d), 2e-6)   # equal up to float32 and wrap


def test_kernel_refuses_an_index_past_the_lattice(rt):
    with pytest.raises(ValueError, match="out of range"):
        lattice_device(rt, 8, np.array([8]), np.zeros((1, 2)))


def test_chi2_of_one_shifted_point_through_the_phong_sampler(rt, rng, tmp_path):
    """Point j of a pixel's lattice, over random shifts, is uniform, so its direction has the
    lobe's pdf: the estimator stays unbiased."""
    if rt.oclgrind:
        pytest.skip("2e5 samples are too many for the simulator; the kernel equals numpy above")
    n, m = 96, 200_000
    u = lattice_device(rt, n, np.full(m, 37), rng.random((m, 2)))
    wo = np.array([math.sin(0.6), 0.0, math.cos(0.6)])
    dirs, _ = sample_device(rt, "phong", u, wo.astype(np.float32), 30.0)
    grid = SphereGrid(theta_edges=warped_theta_edges(41, warp=2), axis=reflect_local_numpy(wo))
    result = chi2_test(dirs, lambda w: pdf_numpy("phong", w, wo, 30.0), grid, n_tests=2)
    assert result.ok, result.report(tmp_path)


def test_lattice_integrates_cell_means_with_far_less_variance_than_independent_points(rng):
    """What a cached pixel integrates: a piecewise-constant function on cells. Both estimators
    are unbiased; the lattice's variance is a small fraction of independent points'."""
    cells = rng.random((6, 6))
    f = lambda p: cells[(p[:, 0] * 6).astype(int), (p[:, 1] * 6).astype(int)]
    n, reps = 96, 400
    lat = np.array([f(lattice_points(n, s)).mean() for s in rng.random((reps, 2))])
    iid = np.array([f(rng.random((n, 2))).mean() for _ in range(reps)])
    exact = cells.mean()
    for est in (lat, iid):
        assert abs(est.mean() - exact) < 4 * est.std() / math.sqrt(reps) + 1e-12
    assert lat.var() < 0.2 * iid.var(), (lat.var(), iid.var())
