"""Record infrastructure shared by SHRC and SDRC: weights, radius clamping, separated selection,
placement in rounds, against brute force and closed forms."""
import numpy as np
import pytest

from pyclrender.cache.records import (WeightRule, clamp_radii, contributions, harmonic_mean_distance,
                                      lobe_width, neighbour_pairs, phong_equivalent_exponent,
                                      place_records, record_weights, select_separated,
                                      weight_sums)
from pyclrender.scene import lambert, phong, ward


def _brute_clamp(p, r):
    # with a metric, one all-pairs step reaches the fixed point: min_j R_j + |p_i - p_j|
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    return np.min(r[None, :] + d, axis=1)


def test_clamp_radii_is_the_order_independent_fixed_point(rng):
    p = rng.uniform(0, 1, (300, 3))
    r = rng.exponential(0.2, 300)
    got = clamp_radii(p, r)
    np.testing.assert_allclose(got, _brute_clamp(p, r), rtol=1e-12)
    assert np.all(got <= r)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    assert np.all(got[:, None] <= got[None, :] + d + 1e-12)
    perm = rng.permutation(300)
    np.testing.assert_array_equal(clamp_radii(p[perm], r[perm]), got[perm])


def test_neighbour_pairs_match_brute_force(rng):
    a, b = rng.uniform(0, 1, (80, 3)), rng.uniform(0, 1, (50, 3))
    i, k, d = neighbour_pairs(a, b, 0.3)
    dd = np.linalg.norm(a[:, None] - b[None], axis=2)
    want = np.argwhere(dd <= 0.3)
    np.testing.assert_array_equal(np.stack([i, k], 1), want)
    np.testing.assert_allclose(d, dd[dd <= 0.3])
    assert len(neighbour_pairs(a[:0], b, 0.3)[0]) == 0


def test_record_weights_closed_form():
    n = np.array([[0.0, 0.0, 1.0]] * 4)
    p = np.array([[0.0, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [0.25, 0, 0]])
    w = record_weights(p, n, np.zeros((4, 3)), n, np.ones(4))
    np.testing.assert_allclose(w, [1.0, 0.5, 0.0, 0.75])
    # a normal turned by the full tolerance angle gives weight 0; half the 1-cos gives 1-1/sqrt2
    rule = WeightRule(normal_deg=10.0)
    c = 1 - 0.5 * (1 - np.cos(np.radians(10)))
    nk = np.array([[np.sqrt(1 - c * c), 0, c], [np.sin(np.radians(10)), 0, np.cos(np.radians(10))]])
    w = record_weights(np.zeros((2, 3)), n[:2], np.zeros((2, 3)), nk, np.ones(2), rule)
    np.testing.assert_allclose(w, [1 - np.sqrt(0.5), 0.0], atol=1e-9)
    # a record in front of the point (above its surface) is rejected, one behind is not
    w = record_weights(np.zeros((2, 3)), n[:2], np.array([[0, 0, 0.3], [0, 0, -0.3]]), n[:2],
                       np.ones(2))
    assert w[0] == 0.0 and w[1] > 0.6


def test_contributions_agree_with_dense_weights(rng):
    p = rng.uniform(0, 1, (200, 3)); p[:, 2] = 0
    n = np.tile([0.0, 0, 1], (200, 1))
    rk = rng.uniform(0.05, 0.2, 30)
    i, k, w = contributions(p, n, p[:30], n[:30], rk)
    dense = np.maximum(0, 1 - np.linalg.norm(p[:, None] - p[None, :30], axis=2) / rk)
    np.testing.assert_allclose(weight_sums(200, i, w), dense.sum(1), atol=1e-12)
    assert np.all(w > 0)
    with pytest.raises(ValueError, match="kappa"):
        WeightRule(kappa=0)


def test_select_separated_is_maximal_separated_and_order_free(rng):
    p = rng.uniform(0, 1, (400, 3))
    prio = rng.uniform(size=400)
    sep = rng.uniform(0.05, 0.15, 400)
    m = select_separated(p, prio, sep)
    d = np.linalg.norm(p[:, None] - p[None], axis=2)
    lim = np.minimum(sep[:, None], sep[None])
    c = np.flatnonzero(m)
    close = (d[np.ix_(c, c)] < lim[np.ix_(c, c)]) & ~np.eye(len(c), dtype=bool)
    assert not close.any()  # separated
    blocked = ((d < lim) & m[None, :]).any(axis=1)
    assert np.all(m | blocked)  # maximal: every point left out has a chosen one too close
    perm = rng.permutation(400)
    np.testing.assert_array_equal(select_separated(p[perm], prio[perm], sep[perm]), m[perm])


def test_place_records_covers_every_point_deterministically(rng):
    side = 40
    y, x = np.mgrid[0:side, 0:side]
    p = np.stack([x.ravel() / side, y.ravel() / side, np.zeros(side * side)], 1)
    n = np.tile([0.0, 0, 1], (len(p), 1))
    ids = np.arange(len(p))
    r_min, r_max = np.full(len(p), 1.5 / side), np.full(len(p), 0.5)
    # radius varies across the plane: small on the left
    created = []

    def creator(pts):
        def create(idx):
            created.append(len(idx))
            return 0.02 + 0.3 * pts[idx, 0]
        return create

    pl = place_records(p, n, ids, r_min, r_max, creator(p), seed=5, coverage=0.5)
    i, _, w = contributions(p, n, p[pl.point_index], n[pl.point_index], pl.radius)
    assert weight_sums(len(p), i, w).min() >= 0.5
    assert np.all(pl.radius >= r_min[pl.point_index] - 1e-12)
    np.testing.assert_allclose(pl.radius, clamp_radii(p[pl.point_index], pl.radius))
    assert len(np.unique(pl.point_index)) == len(pl.point_index) == sum(created)
    assert len(pl.point_index) < len(p) / 3  # records are shared, not one a point
    left = p[pl.point_index, 0] < 0.3
    assert left.sum() > (~left).sum() / 2.3  # denser where radii are small
    perm = rng.permutation(len(p))
    pl2 = place_records(p[perm], n[perm], ids[perm], r_min, r_max, creator(p[perm]), seed=5)
    assert sorted(ids[perm][pl2.point_index]) == sorted(pl.point_index)
    pl3 = place_records(p, n, ids, r_min, r_max, creator(p), seed=6)
    assert sorted(pl3.point_index) != sorted(pl.point_index)


def test_lobe_widths_and_harmonic_mean():
    assert phong_equivalent_exponent(phong("a", 0.5, 100)) == 100
    assert phong_equivalent_exponent(ward("b", 0.5, 0.1)) == pytest.approx(50, rel=1e-5)
    assert lobe_width(phong("a", 0.5, 100)) == pytest.approx(0.1)
    assert lobe_width(lambert("c", 0.5)) == 1.0 and lobe_width(phong("d", 0.5, 1.0)) == 1.0
    t = np.array([[1.0, 2.0, np.inf, 4.0], [np.inf] * 4])
    np.testing.assert_allclose(harmonic_mean_distance(t), [4 / (1 + 0.5 + 0.25), np.inf])
