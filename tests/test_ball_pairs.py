"""kernels/ball_pairs.cl (the hashed-grid neighbour search of record placement) against a
brute-force search, on every device; and placement with it equals placement with host kd-trees."""
import numpy as np
import pytest

from pyclrender.cache.ball_pairs import ball_pairs_device, grid_hash
from pyclrender.cache.records import (ball_pairs, clamp_radii, neighbour_pairs, place_records,
                                      select_separated)


def brute(points, centres, radii):
    d = np.linalg.norm(points[:, None, :] - centres[None, :, :], axis=2)
    i, k = np.nonzero(d <= radii[None, :])
    return i, k, d, d[i, k]


def _assert_like_brute(got, points, centres, radii):
    i, k, dist = got
    bi, bk, d, _ = brute(points, centres, radii)
    # fp32 on the device: pairs whose distance is within 1e-5 of the radius may differ
    near = np.abs(d - radii[None, :]) <= 1e-5 * (1 + radii[None, :])
    want = set(zip(bi.tolist(), bk.tolist()))
    have = set(zip(i.tolist(), k.tolist()))
    for a, b in want ^ have:
        assert near[a, b], (a, b, d[a, b], radii[b])
    assert np.all(np.diff(i) >= 0)
    same_i = np.diff(i) == 0
    assert np.all(np.diff(k)[same_i] > 0)  # sorted by (i, k), no duplicates
    np.testing.assert_allclose(dist, d[i, k])


def test_grid_search_equals_brute_force(rt):
    rng = np.random.default_rng(3)
    n, m = (40, 25) if rt.oclgrind else (3000, 900)
    points = rng.uniform(-1, 1, (n, 3))
    centres = np.concatenate([rng.uniform(-1, 1, (m - 5, 3)), points[:5]])  # some coincide
    radii = 0.3 * np.exp(rng.uniform(np.log(1 / 40), 0, m))  # radius groups over 5 octaves
    radii[:3] = 0.0  # a zero radius finds only coincident points
    _assert_like_brute(ball_pairs_device(rt, points, centres, radii), points, centres, radii)
    # equal radii, a surface-like distribution (points on a plane, as pixels are)
    plane = np.c_[rng.uniform(0, 2, (n, 2)), np.full(n, 0.25)]
    r = np.full(m, 0.2)
    c = plane[rng.integers(0, n, m)]
    _assert_like_brute(ball_pairs_device(rt, plane, c, r), plane, c, r)
    # empty inputs
    e = ball_pairs_device(rt, points[:0], centres, radii)
    assert all(len(x) == 0 for x in e)
    e = ball_pairs_device(rt, points, centres[:0], radii[:0])
    assert all(len(x) == 0 for x in e)
    with pytest.raises(ValueError, match="radii"):
        ball_pairs_device(rt, points, centres, np.full(m, np.inf))


def test_grid_search_is_the_host_search_in_the_placement_functions(rt):
    rng = np.random.default_rng(5)
    n = 30 if rt.oclgrind else 1500
    pts = np.c_[rng.uniform(0, 1, (n, 2)), rng.uniform(0, 0.05, n)]
    r = rng.uniform(0.01, 0.1, n)
    for host, dev in ((ball_pairs(pts, pts[::3], r[::3]), ball_pairs(pts, pts[::3], r[::3], rt)),
                      (neighbour_pairs(pts, pts, 0.07), neighbour_pairs(pts, pts, 0.07, rt))):
        for a, b in zip(host, dev):
            np.testing.assert_allclose(a, b)
    if rt.oclgrind:
        pytest.skip("placement runs many searches; the kernels are checked on Oclgrind above")
    np.testing.assert_array_equal(clamp_radii(pts, r), clamp_radii(pts, r, rt=rt))
    pr = rng.uniform(size=n)
    np.testing.assert_array_equal(select_separated(pts, pr, r), select_separated(pts, pr, r, rt))
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))

    def create(idx):
        return 0.02 + 0.1 * (idx % 7) / 7.0

    a = place_records(pts, nrm, np.arange(n), np.full(n, 0.01), np.full(n, 0.2), create, seed=2)
    b = place_records(pts, nrm, np.arange(n), np.full(n, 0.01), np.full(n, 0.2), create, seed=2,
                      rt=rt)
    np.testing.assert_array_equal(a.point_index, b.point_index)
    np.testing.assert_array_equal(a.radius, b.radius)


def test_grid_hash_mirror_wraps_like_c():
    def c_hash(x, y, z):  # the kernel's arithmetic with Python integers, masked to 32 bits
        m = 0xFFFFFFFF
        h = ((x & m) * 0x8DA6B343 ^ (y & m) * 0xD8163841 ^ (z & m) * 0xCB1AB31F) & m
        h ^= h >> 16
        h = h * 0x85EBCA6B & m
        h ^= h >> 13
        h = h * 0xC2B2AE35 & m
        return h ^ (h >> 16)

    x = np.array([0, 1, -1, 2 ** 31 - 1, -(2 ** 31), 12345])
    y, z = x[::-1], np.roll(x, 2)
    h = grid_hash(x, y, z)
    assert h.dtype == np.uint32
    assert h.tolist() == [c_hash(int(a), int(b), int(c)) for a, b, c in zip(x, y, z)]


def test_all_zero_radii_find_coincident_points(rt):
    p = np.array([[0.0, 0, 0], [1, 1, 1], [1, 1, 1]])
    i, k, d = ball_pairs_device(rt, p, p[1:], np.zeros(2))
    assert list(zip(i, k)) == [(1, 0), (1, 1), (2, 0), (2, 1)] and np.all(d == 0)


def test_sdrc_with_device_placement_renders_the_same_image(rt):
    if rt.oclgrind:
        pytest.skip("a whole SDRC run; too slow on Oclgrind")
    from pyclrender.cache.sdrc import SDRC
    from pyclrender.integrators.device_scene import DeviceScene
    from pyclrender.integrators.glossy import compute_gbuffer
    from pyclrender.scene import load_scene
    ds = DeviceScene(rt, load_scene("gloss-ladder").with_resolution(64, 32))
    g = compute_gbuffer(ds)
    opts = {"handover_pixels_per_record": 0, "min_cache_cells": 0}  # cache at effort 0.5
    a = SDRC(device_placement=False, **opts).estimate(ds, g, 0.5, seed=1)
    b = SDRC(device_placement=True, **opts).estimate(ds, g, 0.5, seed=1)
    assert a.records == b.records > 0
    assert b.parameters["device_placement"] and not a.parameters["device_placement"]
    np.testing.assert_array_equal(a.image, b.image)
