"""kernels/relight.cl on every device against its numpy reference (pyclrender/relight/reference.py),
and the relighting session's images against today's host relighting (pyclrender.prt.relight).

Inputs are small (a bumpy sphere of 42 or 162 vertices, a few hundred pixels) so Oclgrind runs
them in seconds; transfer and LPCA arrays are random, which every kernel must handle alike.
"""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pyclrender.imageio.png import tonemap_srgb
from pyclrender.prt.compressed import CompressedData
from pyclrender.prt.mesh import prt_mesh
from pyclrender.prt.relight import brdf_coefficients, camera_rays, render_relit
from pyclrender.prt.spec import TransferSpec
from pyclrender.prt.storage import PRTData
from pyclrender.relight import reference as ref
from pyclrender.relight.orbit import framing_camera, orbit
from pyclrender.relight.session import RelightSession

ORDER = 3
NC = ORDER * ORDER


def bumpy_sphere(oclgrind: bool):
    m = trimesh.creation.icosphere(1 if oclgrind else 2)
    v = m.vertices * (1.0 + 0.4 * np.maximum(m.vertices[:, 1:2], 0.0) ** 4)
    return prt_mesh(v, m.faces)


def spec(kind: str, oclgrind: bool) -> TransferSpec:
    if kind == "diffuse":
        return TransferSpec(kind="diffuse", order=ORDER, samples=64)
    # a wide lobe keeps b(wo)'s sphere rule small on the simulator
    return TransferSpec(kind="glossy", order=ORDER, samples=64,
                        material="ward:0.5" if oclgrind else "phong:20", albedo=0.2,
                        specular=0.8)


def prt_data(kind, mesh, rng, oclgrind):
    s = spec(kind, oclgrind)
    shape = (mesh.n_vertices,) + s.result_shape_per_vertex
    t = (rng.normal(size=shape) * 0.1 + (0.3 if kind == "diffuse" else 0.0)).astype(np.float32)
    if kind == "glossy":
        t += 0.5 * np.eye(NC, dtype=np.float32)
    return PRTData({"type": kind, "spec": s.to_meta()}, t, mesh, Path("x.prt"))


def cpca_data(kind, mesh, rng, oclgrind, k=5, n=3):
    s = spec(kind, oclgrind)
    tshape = s.result_shape_per_vertex
    d = int(np.prod(tshape))
    comps = rng.normal(size=(k, n, d)).astype(np.float32) * 0.2
    comps[-1, -1] = 0.0               # a cluster with fewer components (zero rows)
    meta = {"source": {"type": kind, "spec": s.to_meta()}, "transfer_shape": list(tshape)}
    return CompressedData(meta, rng.integers(0, k, mesh.n_vertices).astype(np.int32),
                          rng.normal(size=(k, d)).astype(np.float32) * 0.3, comps,
                          rng.normal(size=(mesh.n_vertices, n)).astype(np.float32), mesh,
                          Path("x.cpca"))


def lighting(rng):
    light = rng.normal(size=(NC + 7, 3)) * 0.4   # longer than the transfer: the rest is unused
    light[0] = 2.5
    return light


def make(kind, form, rt, rng, size=(20, 14)):
    mesh = bumpy_sphere(rt.oclgrind)
    data = (cpca_data if form == "cpca" else prt_data)(kind, mesh, rng, rt.oclgrind)
    cam = framing_camera(mesh.vertices, 40, *size)
    return data, cam, RelightSession(rt, data, cam, fold=form != "unfolded")


# unfolded: glossy .prt with b . (M l) every frame instead of (M^T b) . l
CASES = [(k, f) for k in ("diffuse", "glossy") for f in ("prt", "unfolded", "cpca")
         if (k, f) != ("diffuse", "unfolded")]


@pytest.mark.parametrize("kind, form", CASES)
def test_each_kernel_matches_its_reference(rt, rng, kind, form):
    data, cam, s = make(kind, form, rt, rng)
    tri, uv = s.deep_framebuffer()
    mesh = data.mesh
    mask = s.vertex_values("mask")
    assert np.array_equal(mask, ref.mark_visible(tri.reshape(-1), mesh.triangles, mesh.n_vertices))
    assert 0 < mask.sum() < mesh.n_vertices        # the back of the sphere is hidden
    light = lighting(rng)
    f = s.frame(light, rotation_deg=30.0, exposure=0.5, linear=True)
    lit = s.lighting_for(light, 30.0).astype(np.float64)
    if kind == "glossy":
        b = s.vertex_values("bcoef")
        want_b = brdf_coefficients(mesh.vertices, mesh.normals, cam.eye, NC, data.spec.material,
                                   data.spec.albedo, data.spec.specular) * mask[:, None]
        assert np.allclose(b, want_b, rtol=1e-4, atol=1e-5 * np.abs(want_b).max())
        assert np.abs(want_b[mask == 0]).max() == 0 and np.abs(want_b).max() > 0.1
    else:
        b = None
    if form == "cpca":
        k, n, d = data.components.shape
        proj = ref.cpca_project(data.means, data.components, d // NC, lit)
        want_v = (ref.cpca_glossy(data.labels, data.coefficients, proj, b, mask)
                  if kind == "glossy" else ref.cpca_diffuse(data.labels, data.coefficients, proj))
    else:
        want_v = (ref.glossy(data.transfer, b, mask, lit) if kind == "glossy"
                  else ref.diffuse(data.transfer, lit))
    if kind == "glossy" and form == "prt":
        folded = ref.glossy_fold(data.transfer, b, mask)
        assert np.allclose(s.vertex_values("folded"), folded, rtol=1e-5,
                           atol=1e-5 * np.abs(folded).max())
    got_v = s.vertex_values("radiance")
    scale = np.abs(want_v).max()
    assert np.allclose(got_v, want_v, rtol=1e-5, atol=1e-5 * scale)
    _, dirs = camera_rays(cam)
    want_lin, want_rgba = ref.image(tri.reshape(-1), uv.reshape(-1, 2), dirs, mesh.triangles,
                                    got_v, lit, True, 0.5)
    assert np.allclose(f.linear.reshape(-1, 4), want_lin, rtol=1e-5, atol=1e-6 * scale)
    diff = np.abs(f.rgba.reshape(-1, 4).astype(int) - want_rgba)
    assert diff.max() <= 1 and (diff > 0).mean() < 0.01   # 8-bit rounding at float boundaries
    # the 8-bit image is exactly relight_srgb8's reference of the kernel's own float image
    from pyclrender.relight.session import srgb8, srgb_lut
    lin = f.linear.reshape(-1, 4)[:, :3]
    x = np.where(np.isfinite(lin) & (lin >= 0), lin, np.float32(0)) * np.float32(2.0 ** 0.5)
    assert np.array_equal(f.rgba.reshape(-1, 4)[:, :3], srgb8(x, *srgb_lut()))


@pytest.mark.slow
@pytest.mark.parametrize("kind, form", CASES)
def test_session_images_equal_host_relighting(rt, rng, kind, form):
    """The whole pipeline against today's host path (float64 numpy exit radiance, DeviceBVH
    rays, numpy interpolation), also after a camera move, and the 8-bit image against
    tonemap_srgb of the host's beauty."""
    data, cam, s = make(kind, form, rt, rng, size=(16, 12) if rt.oclgrind else (40, 30))
    light = lighting(rng)[:NC]
    for c in (cam, orbit(cam, yaw=70.0, pitch=25.0, zoom=1.3)):
        if c is not cam:
            s.set_camera(c)
        want = render_relit(rt, data, light, c)
        f = s.frame(light, exposure=-0.5, linear=True)
        got = f.layers()
        scale = np.abs(want["beauty"]).max()
        for name in ("beauty", "surface", "alpha"):
            assert np.allclose(got[name], want[name], rtol=1e-5, atol=2e-6 * scale), name
        assert 0.1 < want["alpha"].mean() < 0.9
        diff = np.abs(f.rgba[..., :3].astype(int) - tonemap_srgb(want["beauty"], -0.5))
        assert diff.max() <= 1


def test_rotation_turns_the_environment(rt, rng):
    """A frame with the lighting rotated by the session equals one given the rotated lighting."""
    from pyclrender.prt.lighting import rotate_lighting, rotation_about_y, sh_rotation_matrix
    data, cam, s = make("diffuse", "prt", rt, rng)
    light = lighting(rng)[:NC]
    a = s.frame(light, rotation_deg=75.0, linear=True).linear
    b = s.frame(rotate_lighting(light, rotation_about_y(75.0)), linear=True).linear
    c = s.frame(light, linear=True).linear
    assert np.allclose(a, b, rtol=1e-5, atol=1e-6)
    assert np.abs(a - c).max() > 0.05
    # the session's Fourier series of the rotation is the quadrature's matrix at any angle
    for deg in (0.0, 1e-3, 33.0, 75.0, 180.0, -271.5, 1000.0):
        want = sh_rotation_matrix(rotation_about_y(deg), s.order)
        assert np.abs(s.rotation_about_y(deg) - want).max() < 1e-12, deg


def test_bad_lighting_is_refused(rt, rng):
    _, _, s = make("diffuse", "prt", rt, rng, size=(4, 4))
    with pytest.raises(ValueError, match="lighting must have shape"):
        s.frame(np.zeros((NC - 1, 3)))
    with pytest.raises(ValueError, match="exposure"):
        s.frame(np.zeros((NC, 3)), exposure=float("nan"))


def test_orbit_keeps_target_and_clamps_pitch():
    cam = framing_camera(np.array([[-1.0, -1, -1], [1, 1, 1]]), 40, 8, 8)
    d0 = np.linalg.norm(np.subtract(cam.eye, cam.target))
    o = orbit(cam, yaw=90.0, pitch=500.0, zoom=2.0)
    off = np.subtract(o.eye, o.target)
    assert o.target == cam.target
    assert np.isclose(np.linalg.norm(off), d0 / 2)
    assert np.isclose(np.degrees(np.arcsin(off[1] / np.linalg.norm(off))), 89.0)
    back = orbit(orbit(cam, yaw=40.0), yaw=-40.0)
    assert np.allclose(back.eye, cam.eye)
    with pytest.raises(ValueError, match="zoom"):
        orbit(cam, zoom=0.0)


def test_srgb_thresholds_give_tonemap_srgb():
    """relight_srgb8 counts the thresholds a value reaches; that count is tonemap_srgb's 8 bits."""
    from pyclrender.relight.session import srgb_thresholds
    thr = srgb_thresholds()
    assert np.all(np.diff(thr) > 0) and thr[0] > 0 and thr[-1] < 1
    x = np.concatenate([np.linspace(0, 1.2, 200001), np.geomspace(1e-7, 1e-2, 20001)])
    count = np.searchsorted(thr.astype(np.float64), x, side="right")
    want = tonemap_srgb(x[:, None])[:, 0]
    near = np.min(np.abs(x[:, None] - thr[None, :].astype(np.float64)), axis=1) < 1e-7
    assert np.array_equal(count[~near], want[~near])
    assert np.abs(count.astype(int) - want).max() <= 1


def test_srgb_bucket_table_is_the_threshold_count():
    """relight_srgb8's bucket table plus one comparison counts the thresholds exactly: at every
    threshold and its float32 neighbours, at every bucket edge, and on a dense sweep."""
    from pyclrender.relight.session import (SRGB_BUCKETS, SRGB_LO_BITS, srgb8, srgb_lut,
                                            srgb_thresholds)
    thr = srgb_thresholds()
    lut, padded = srgb_lut(thr)
    edges = ((np.arange(SRGB_BUCKETS + 1, dtype=np.uint32) << 16) + SRGB_LO_BITS).view(np.float32)
    x = np.concatenate([thr, np.nextafter(thr, np.float32(0)), np.nextafter(thr, np.float32(2)),
                        edges, np.nextafter(edges, np.float32(0)), np.float32([0, 1e-30, 1, 7]),
                        np.geomspace(1e-6, 1.5, 400001).astype(np.float32)]).astype(np.float32)
    want = np.searchsorted(thr, x, side="right")
    assert np.array_equal(srgb8(x, lut, padded), want)
    # a table that put two thresholds in one bucket is refused rather than silently wrong
    with pytest.raises(AssertionError, match="two thresholds"):
        srgb_lut(np.sort(np.append(thr[:-1], np.nextafter(thr[100], np.float32(1)))))


@pytest.mark.parametrize("step", [2, 4])
def test_background_grid_is_close_to_the_exact_background(rt, rng, step):
    """background_step >= 2 (exact SH sum on every step-th pixel, bilinear between) against the
    exact sum at every pixel: the surface is unchanged, the band-limited environment's error is
    below one 8-bit step. 0.25 degree a pixel, as at 160 pixels over 40 degrees."""
    from pyclrender.scene.camera import Camera
    size = (24, 16) if rt.oclgrind else (96, 64)
    data, cam, exact = make("diffuse", "prt", rt, rng, size=size)
    fov = 0.25 * size[1]   # pulled back so the sphere still covers part of the view
    eye = np.add(cam.target, np.subtract(cam.eye, cam.target) * (cam.fov / fov))
    narrow = Camera(eye=tuple(eye), target=cam.target, up=cam.up, fov=fov, width=size[0],
                    height=size[1])
    exact.set_camera(narrow)
    grid = RelightSession(rt, data, narrow, background_step=step)
    light = lighting(rng)[:NC]
    a = exact.frame(light, rotation_deg=40.0, exposure=0.5, linear=True)
    b = grid.frame(light, rotation_deg=40.0, exposure=0.5, linear=True)
    hit = a.linear[..., 3] > 0
    assert 0.05 < hit.mean() < 0.95
    assert np.array_equal(a.linear[hit], b.linear[hit]) and np.array_equal(a.rgba[hit], b.rgba[hit])
    err = np.abs(a.linear[~hit] - b.linear[~hit]).max()

    def encode(x):   # sRGB encoding in float64, before rounding to 8 bits
        x = np.clip(np.asarray(x, np.float64) * 2 ** 0.5, 0, 1)
        return np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    enc_err = np.abs(encode(a.linear[~hit][:, :3]) - encode(b.linear[~hit][:, :3])).max()
    assert 0 < err and enc_err < 0.5 / 255     # below half an 8-bit step after encoding
    assert np.abs(a.rgba.astype(int) - b.rgba).max() <= 1
    print(f"step {step}: max background error {err:.3g} of {np.abs(a.linear).max():.3g}, "
          f"encoded {enc_err * 255:.3g} of an 8-bit step")
    with pytest.raises(ValueError, match="background_step"):
        RelightSession(rt, data, narrow, background_step=0)
