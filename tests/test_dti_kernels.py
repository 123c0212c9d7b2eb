"""kernels/dti.cl against its numpy references on every device: tensor entries (G exact, V by our
traversal against float64 brute force and Embree), direct light at view samples and gathers, and
the run-time projection and shading."""
import numpy as np
import pytest

from pyclrender.accel.bvh import triangle_soup
from pyclrender.accel.rays import BruteForceBackend
from pyclrender.animation.entries import (FrameBuffers, ShadeInputs, _rays, direct_numpy,
                                          geometry_numpy, shade_device, shade_numpy,
                                          visibility_embree)
from pyclrender.animation.lights import LIGHT_DTYPE, parse_light
from pyclrender.animation.samples import gather_frame, gather_samples, view_samples
from pyclrender.core.structs import layout_mismatches
from pyclrender.scene import load_scene


def frame(rt, width, height, n_gathers, t=7):
    # a coarse sphere keeps the float64 brute-force oracle quick
    scene = load_scene("cornell-animated", width=width, height=height, sphere_subdivisions=1)
    g = gather_samples(scene, n_gathers, seed=3)
    f = scene.at_frame(t)
    return FrameBuffers(rt, f, view_samples(rt, f), gather_frame(f, scene, g)), f


def test_light_dtype_matches_the_device_struct(rt):
    assert LIGHT_DTYPE.itemsize == 96
    assert layout_mismatches(rt, "dti.h", "dti_light_t", LIGHT_DTYPE) == []


def test_entries_equal_numpy_geometry_and_brute_force_and_embree_visibility(rt):
    w, h, n = (8, 5, 24) if rt.oclgrind else (24, 14, 192)
    fb, f = frame(rt, w, h, n)
    G, V = fb.rows(np.arange(fb.n_views))
    rows = np.repeat(np.arange(fb.n_views), n)
    cols = np.tile(np.arange(n), fb.n_views)
    want = geometry_numpy(f.material_records(), fb.vflat, fb.vmat, fb.gflat, rows, cols,
                          fb.near_field)
    live = want > 0
    assert 0.2 < live.mean() < 0.9
    np.testing.assert_allclose(G.ravel(), want, rtol=2e-4, atol=1e-6 * want.max())
    tris = triangle_soup(f.vertices, f.triangles)
    o, d, tmax = _rays(fb.vflat, fb.gflat, rows[live], cols[live])
    brute = ~BruteForceBackend(tris).any_hit(o, d, 0.0, tmax)
    got = V.ravel()[live].astype(bool)
    assert 0.05 < (~brute).mean() < 0.95, "both visible and occluded pairs"
    np.testing.assert_array_equal(got, brute)
    emb = visibility_embree(tris, fb.vflat, fb.gflat, rows[live], cols[live]).astype(bool)
    # Embree (fp32, its own epsilons, rays started EMBREE_TMIN later) differs on a few grazing
    # rays near their ends; the float64 brute force above is the exact oracle
    assert (emb != got).mean() <= 0.01
    # Scattered pairs give the same entries as full rows; trace=0 gives G alone.
    pick = np.arange(0, len(rows), 7)
    Gp, Vp = fb.pairs(rows[pick], cols[pick])
    np.testing.assert_array_equal(Gp, G.ravel()[pick])
    np.testing.assert_array_equal(Vp, V.ravel()[pick])
    G0, V0 = fb.rows(np.arange(fb.n_views), trace=False)
    assert V0 is None
    np.testing.assert_array_equal(G0, G)


LIGHTS = ["spot:pos=0.3,0.9,0.5:dir=0,-1,0:cone=40:falloff=15:color=6,5,4",
          "area:pos=0,0.95,0:dir=0,-1,0:size=0.5,0.4:color=8,8,8:samples=3",
          "point:pos=-0.5,0.5,0.6:color=2,2,3"]


@pytest.mark.parametrize("at", ["view", "gather"])
def test_direct_light_equals_numpy_reference(rt, at):
    w, h, n = (8, 5, 24) if rt.oclgrind else (24, 14, 200)
    fb, f = frame(rt, w, h, n)
    lights = [parse_light(s) for s in LIGHTS]
    got = fb.direct(lights, 7, at)
    tris = triangle_soup(f.vertices, f.triangles)
    if at == "view":
        v = fb.vflat
        want = direct_numpy(lights, 7, f.material_records(), v[:, :3], v[:, 3:6], v[:, 6:9],
                            v[:, 9:12], fb.vmat, False, tris)
    else:
        g = fb.gflat
        want = direct_numpy(lights, 7, f.material_records(), g[:, :3], g[:, 3:6], g[:, 3:6],
                            g[:, 3:6], fb.gather_mat, True, tris)
    assert (want.max(axis=1) > 0).mean() > 0.3
    np.testing.assert_allclose(got, want, rtol=1e-3, atol=1e-5 * want.max())


def test_direct_light_is_linear_in_the_lights(rt):
    w, h, n = (8, 5, 24) if rt.oclgrind else (24, 14, 64)
    fb, _ = frame(rt, w, h, n)
    lights = [parse_light(s) for s in LIGHTS]
    parts = sum(fb.direct([lt], 7, "view").astype(np.float64) for lt in lights)
    np.testing.assert_allclose(fb.direct(lights, 7, "view"), parts, rtol=1e-5, atol=1e-7)


def test_projection_and_shading_equal_numpy(rt, rng):
    C, K, N, P = (3, 2, 300, 30) if rt.oclgrind else (12, 6, 500, 2000)   # N: 3 and 4 chunks
    s = ShadeInputs(labels=rng.integers(-1, C, P).astype(np.int32),
                    coef=rng.normal(size=(P, K)).astype(np.float32),
                    colour=rng.uniform(0, 2, (P, 3)).astype(np.float32),
                    basis=rng.normal(size=(C, K + 1, N)).astype(np.float32),
                    radiance=rng.uniform(0, 1, (N, 3)).astype(np.float32),
                    direct=rng.uniform(0, 1, (P, 3)).astype(np.float32))
    ind, beauty = shade_device(rt, s)
    want_ind, want_b = shade_numpy(s)
    scale = np.abs(want_ind).max()
    np.testing.assert_allclose(ind, want_ind, atol=1e-5 * scale)
    np.testing.assert_allclose(beauty, want_b, atol=1e-5 * scale)
    assert np.all(ind[s.labels < 0] == 0)
