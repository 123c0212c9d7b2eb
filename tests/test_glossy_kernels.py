"""The glossy-term kernels: G-buffer, batched radiance sampling and the MC baseline, against the
path tracer's estimates of the same quantities."""
import dataclasses

import numpy as np
import pytest

from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import compute_gbuffer, glossy_mc, radiance_batch
from pyclrender.integrators.pathtracer import render
from pyclrender.scene import load_scene
from pyclrender.scene.camera import Camera


def test_gbuffer_matches_camera_rays(rt):
    size = 4 if rt.oclgrind else 32
    scene = load_scene("cornell-glossy").with_resolution(size, size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    assert g.hit.mean() > 0.8  # the box is open at the front
    eye = np.array(scene.camera.eye)
    np.testing.assert_allclose(np.linalg.norm(g.position[g.hit] - eye, axis=1),
                               g.distance[g.hit], rtol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(g.wo, axis=1), 1.0, atol=1e-5)
    assert np.all(np.einsum("ij,ij->i", g.shading_normal[g.hit], g.wo[g.hit]) > -1e-3)


def test_radiance_batch_is_deterministic_and_batch_independent(rt):
    n = 16 if rt.oclgrind else 2000
    scene = load_scene("cornell-glossy").with_resolution(8, 8)
    ds = DeviceScene(rt, scene)
    rng = np.random.default_rng(0)
    o = np.tile([[0.0, 0.0, 0.0]], (n, 1)) + rng.uniform(-0.3, 0.3, (n, 3))
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ids = np.arange(n) % 7
    samples = np.arange(n)
    L1, t1, r1 = radiance_batch(ds, o, d, d, ids, samples, seed=3)
    L2, t2, r2 = radiance_batch(ds, o, d, d, ids, samples, seed=3, batch=max(1, n // 3))
    np.testing.assert_array_equal(L1, L2)
    np.testing.assert_array_equal(t1, t2)
    assert r1 == r2 >= n
    assert np.all(np.isfinite(L1)) and L1.min() >= 0 and np.all(t1 > 0)
    L3, _, _ = radiance_batch(ds, o, d, d, ids, samples, seed=4)
    assert not np.array_equal(L1, L3)
    assert radiance_batch(ds, o[:0], d[:0], d[:0], ids[:0], samples[:0])[2] == 0


def _centre_view(scene, target, size=1):
    """The scene seen through a tiny field of view aimed at ``target``: pixel jitter changes
    nothing, so the path tracer's pixel equals a pixel-centre estimate."""
    c = scene.camera
    return dataclasses.replace(scene, camera=Camera(c.eye, target, c.up, 0.05, size, size))


def test_radiance_batch_agrees_with_the_path_tracer(rt):
    """Along a camera ray, incoming radiance = the path tracer's direct + indirect there."""
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    base = load_scene("cornell-glossy")
    lo, hi = base.bounds()
    scene = _centre_view(base, tuple((np.asarray(lo) + hi) / 2 + [0.3, -0.4, 0.0]))
    pt = render(rt, scene, spp=8192, seed=11).layers
    want = (pt["direct"] + pt["indirect"])[0, 0]
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    eye = np.array(scene.camera.eye)
    n = 8192
    d = np.repeat(-g.wo[:1], n, axis=0)
    L, _, _ = radiance_batch(ds, np.repeat(eye[None], n, 0), d, d, np.zeros(n), np.arange(n), 5)
    se = L.std(axis=0) / np.sqrt(n)
    assert np.all(np.abs(L.mean(axis=0) - want) < 5 * se + 0.02 * want), (L.mean(axis=0), want)


def test_glossy_mc_agrees_with_the_path_tracers_glossy_buffer(rt):
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    base = load_scene("cornell-glossy")
    glossy = [i for i, m in enumerate(base.materials) if m.lobe != "none"]
    tri = np.flatnonzero(np.isin(base.triangle_material, glossy))[0]
    centre = base.vertices[base.triangles[tri]].mean(axis=0)
    scene = _centre_view(base, tuple(centre))
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    if base.materials[g.material[0]].lobe == "none":
        pytest.skip("the aimed pixel is not on a glossy surface")
    mc = [glossy_mc(ds, g, 2048, seed=s).image[0, 0] for s in range(4)]
    pt = render(rt, scene, spp=8192, seed=12).layers["glossy_indirect"][0, 0]
    mean, se = np.mean(mc, axis=0), np.std(mc, axis=0) / 2
    assert np.all(np.abs(mean - pt) < 5 * se + 0.05 * np.abs(pt) + 1e-4), (mean, pt)


def test_glossy_mc_small_run_on_every_device(rt):
    size = 3 if rt.oclgrind else 16
    scene = load_scene("gloss-ladder").with_resolution(size, size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    a = glossy_mc(ds, g, 2, seed=1)
    b = glossy_mc(ds, g, 2, seed=1)
    np.testing.assert_array_equal(a.image, b.image)
    assert np.all(np.isfinite(a.image)) and a.image.min() >= 0 and a.rays >= 0
    with pytest.raises(ValueError, match="n_dirs"):
        glossy_mc(ds, g, 0)
