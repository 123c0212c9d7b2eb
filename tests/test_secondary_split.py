"""pt_trace_split (kernels/pathtrace.h): the secondary estimator that averages several
continuations (each with several light samples) sharing one ray, used by SDRC's stored samples.
Its reference is the one-path estimator (pt_trace): the same mean, less variance per ray."""
import numpy as np
import pytest

from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import (check_secondary, compute_gbuffer, glossy_mc,
                                           radiance_batch)
from pyclrender.scene import load_scene


def _rays(n, seed=0):
    rng = np.random.default_rng(seed)
    o = rng.uniform(-0.3, 0.3, (n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o, d


def test_split_radiance_is_deterministic_batch_independent_and_one_split_is_pt_trace(rt):
    n = 12 if rt.oclgrind else 2000
    ds = DeviceScene(rt, load_scene("cornell-glossy").with_resolution(4, 4))
    o, d = _rays(n)
    ids, samples = np.arange(n) % 5, np.arange(n)
    a = radiance_batch(ds, o, d, d, ids, samples, seed=3, splits=3, light_samples=2)
    b = radiance_batch(ds, o, d, d, ids, samples, seed=3, splits=3, light_samples=2,
                       batch=max(1, n // 4))
    np.testing.assert_array_equal(a[0], b[0])
    assert a[2] == b[2]
    one = radiance_batch(ds, o, d, d, ids, samples, seed=3)
    same = radiance_batch(ds, o, d, d, ids, samples, seed=3, splits=1, light_samples=1)
    np.testing.assert_array_equal(one[0], same[0])
    # the hit distance is the shared first ray's; the continuations cost more rays
    np.testing.assert_array_equal(a[1], one[1])
    assert a[2] > one[2]
    assert np.all(np.isfinite(a[0])) and a[0].min() >= 0
    # a miss gathers nothing and costs one ray
    miss = radiance_batch(ds, np.full((2, 3), 50.0), np.ones((2, 3)) / np.sqrt(3),
                          np.ones((2, 3)) / np.sqrt(3), [0, 1], [0, 1], splits=4, light_samples=3)
    assert miss[2] == 2 and np.all(miss[0] == 0) and np.all(np.isinf(miss[1]))


def test_split_radiance_has_the_one_path_mean_and_less_variance(rt):
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    ds = DeviceScene(rt, load_scene("cornell-glossy").with_resolution(4, 4))
    n_dir, reps = 64, 256
    o, d = _rays(n_dir, seed=1)
    O, D = np.repeat(o, reps, 0), np.repeat(d, reps, 0)
    ids, samples = np.repeat(np.arange(n_dir), reps), np.tile(np.arange(reps), n_dir)
    one, _, r1 = radiance_batch(ds, O, D, D, ids, samples, seed=7)
    four, _, r4 = radiance_batch(ds, O, D, D, ids, samples, seed=8, splits=4, light_samples=3)
    one, four = (x.reshape(n_dir, reps, 3) for x in (one, four))
    m1, m4 = one.mean(1), four.mean(1)
    se = np.sqrt(one.var(1) / reps + four.var(1) / reps)
    assert np.all(np.abs(m1 - m4) <= 5 * se + 1e-3 * (np.abs(m1) + 1e-3)), (m1 - m4) / se
    # the overall means agree tightly (many directions pooled)
    tot1, tot4 = one.mean(), four.mean()
    assert abs(tot1 - tot4) < 0.02 * tot1
    assert four.var(1).mean() < 0.5 * one.var(1).mean()
    assert r1 < r4 < 4 * 4 * r1


def test_glossy_mc_with_splits_has_the_same_mean(rt):
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    scene = load_scene("gloss-ladder").with_resolution(24, 12)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    a = glossy_mc(ds, g, 256, seed=1).image
    b = glossy_mc(ds, g, 128, seed=2, splits=2, light_samples=2)
    assert b.parameters == {"rays_per_point": 128, "splits": 2, "light_samples": 2,
                            "stratified": False}
    on = a.sum(-1) > 0
    assert abs(b.image[on].mean() / a[on].mean() - 1) < 0.03


@pytest.mark.parametrize("bad", [0, -1, 1.5, True, 2000, "2"])
def test_secondary_options_are_checked(bad):
    with pytest.raises(ValueError, match="splits"):
        check_secondary(bad, 1)
    with pytest.raises(ValueError, match="light_samples"):
        check_secondary(1, bad)
