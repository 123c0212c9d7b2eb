"""The reference path tracer against analytic cases, furnaces, convergence and determinism."""
import numpy as np
import pytest

from pyclrender.core.brdf import material_albedo_numpy
from pyclrender.core.structs import layout_mismatches
from pyclrender.integrators.checks import closed_box_scene
from pyclrender.integrators.device_scene import LIGHT_DTYPE
from pyclrender.integrators.pathtracer import PathTracer, camera_vectors, render
from pyclrender.scene import materials as M
from pyclrender.scene.builder import SceneBuilder
from pyclrender.scene.camera import Camera
from pyclrender.scene.emitters import environment_light, point_light, spot_light
from pyclrender.scene.shapes import rectangle, sphere
from pyclrender.scene import load_scene


def test_light_struct_layout(rt):
    assert layout_mismatches(rt, "lights.h", "light_t", LIGHT_DTYPE) == []


def test_closed_emitting_box_has_known_radiance(rt):
    size, spp = (4, 4) if rt.oclgrind else (16, 32)
    res = render(rt, closed_box_scene(0.5, 0.5, size), spp=spp, seed=3)
    beauty = res.layers["beauty"]
    assert np.all(np.isfinite(beauty)) and beauty.min() >= 0
    assert beauty.mean() == pytest.approx(1.0, rel=0.03 if not rt.oclgrind else 0.3)
    if not rt.oclgrind:  # the direct part is Le (emitted by walls) times albedo: 0.25
        assert res.layers["direct"].mean() == pytest.approx(0.25, rel=0.03)


def furnace(material, size=24):
    """A faceted sphere (geometric normals only) under a constant white environment."""
    b = SceneBuilder("furnace")
    b.add_material(material)
    v, t, _ = sphere(radius=1.0, subdivisions=3)
    b.add_mesh("ball", v, t, material.name)
    b.add_emitter(environment_light((1.0, 1.0, 1.0)))
    b.camera = furnace_camera(size)
    return b.build()


def furnace_camera(size):
    return Camera(eye=(0, 0, 6), target=(0, 0, 0), fov=22, width=size, height=size)


FURNACE_MATERIALS = [
    M.lambert("lambert", 1.0),
    M.phong("phong-30", 0.8, 30, kd=0.2),
    M.phong("phong-1000", 1.0, 1000),
    M.ward("ward", 0.9, 0.1),
    M.ggx("ggx", 1.0, 0.3),
    M.ggx("ggx-schlick", 0.9, 0.2, fresnel="schlick"),
]


@pytest.mark.parametrize("material", FURNACE_MATERIALS, ids=lambda m: m.name)
def test_white_furnace_gives_directional_albedo(material, rt):
    if rt.oclgrind and material.name != "ggx":
        pytest.skip("one furnace case on Oclgrind is enough (it is slow)")
    size, spp = (6, 2) if rt.oclgrind else (24, 64)
    res = render(rt, furnace(material, size), spp=spp, seed=1)
    beauty, normal = res.layers["beauty"], res.layers["normal"]
    on = np.linalg.norm(normal, axis=2) > 0.99   # pixels whose every sample hit the sphere
    assert np.all(np.isfinite(beauty)) and beauty.min() >= 0
    if rt.oclgrind:
        return
    # predict each pixel from its facet normal and view direction: the directional albedo by
    # quadrature (pyclrender.core.brdf), independent of every sampling routine
    cam = camera_vectors(furnace_camera(size)).reshape(4, 4)[:, :3]
    ys, xs = np.mgrid[0:size, 0:size]
    d = (cam[3] + (2 * (xs[..., None] + 0.5) / size - 1) * cam[1]
         + (1 - 2 * (ys[..., None] + 0.5) / size) * cam[2])
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    theta_o = np.arccos(np.clip(np.einsum("ijk,ijk->ij", normal, -d)[on], 0, 1))
    table_t = np.linspace(0.0, 1.5, 16)
    table = np.array([material_albedo_numpy(material.to_record(), t)[0] for t in table_t])
    want = np.interp(theta_o, table_t, table)
    got = beauty[on][:, 0]
    assert abs(got.mean() - want.mean()) < 0.01 * want.mean(), (got.mean(), want.mean())
    assert got.mean() <= 1.0 + 2e-3


def plane_under(light, albedo=0.6, size=9):
    b = SceneBuilder("plane")
    b.add_material(M.lambert("floor", albedo))
    v, t, _ = rectangle()
    b.add_mesh("floor", v * 50, t, "floor")
    b.add_emitter(light)
    b.camera = Camera(eye=(0, 0, 5), target=(0, 0, 0), up=(0, 1, 0), fov=2, width=size,
                      height=size)
    return b.build()


def test_point_light_irradiance_is_inverse_square(rt):
    size = 3 if rt.oclgrind else 9
    I, h, rho = 7.0, 2.0, 0.6
    res = render(rt, plane_under(point_light((0, 0, h), I), rho, size), spp=2, seed=0)
    centre = res.layers["beauty"][size // 2, size // 2]
    np.testing.assert_allclose(centre, rho / np.pi * I / h ** 2, rtol=2e-3)


def test_spot_light_is_full_inside_the_beam_and_dark_outside(rt):
    if rt.oclgrind:
        pytest.skip("covered by the point light on Oclgrind")
    I, h, rho = 3.0, 1.0, 0.5
    inside = render(rt, plane_under(spot_light((0, 0, h), (0, 0, 0), I, 30, 20), rho), spp=2)
    outside = render(rt, plane_under(spot_light((0, 0, h), (1, 0, 0), I, 30, 20), rho), spp=2)
    np.testing.assert_allclose(inside.layers["beauty"][4, 4], rho / np.pi * I / h ** 2, rtol=2e-3)
    assert outside.layers["beauty"].max() == 0.0


def test_small_area_light_matches_the_point_approximation(rt):
    if rt.oclgrind:
        pytest.skip("area lights run on Oclgrind in the closed box")
    b = SceneBuilder("area")
    b.add_material(M.lambert("floor", 0.5))
    v, t, _ = rectangle()
    b.add_mesh("floor", v * 50, t, "floor")
    s = 0.02  # a 0.04 x 0.04 square light at height 1, facing down
    b.add_mesh("light", v * s + [0, 0, 1], t[:, ::-1], "floor", emission=10.0)
    b.camera = Camera(eye=(0.0, 0.3, 5), target=(0, 0.3, 0), fov=1, width=3, height=3)
    res = render(rt, b.build(), spp=4096, seed=2)
    # E = L A cos cos / d^2 at (0, 0.3, 0): d^2 = 1.09, cos = 1 / sqrt(1.09)
    d2 = 1.0 + 0.3 ** 2
    want = 0.5 / np.pi * 10.0 * (2 * s) ** 2 / d2 ** 2
    assert res.layers["beauty"][1, 1].mean() == pytest.approx(want, rel=0.02)


def _cornell(size):
    return load_scene("cornell-glossy").with_resolution(size, size)


def test_same_seed_same_image_and_pass_split_does_not_matter(rt):
    size = 4 if rt.oclgrind else 24
    spp = 2 if rt.oclgrind else 8
    scene = _cornell(size)
    a = PathTracer(rt, scene, seed=5, spp_per_pass=spp).run(spp=spp)
    b = PathTracer(rt, scene, seed=5, spp_per_pass=spp).run(spp=spp)
    for k in a.layers:
        np.testing.assert_array_equal(a.layers[k], b.layers[k])
    if rt.oclgrind:
        return
    c = PathTracer(rt, scene, seed=5, spp_per_pass=1).run(spp=spp)
    np.testing.assert_allclose(c.layers["beauty"], a.layers["beauty"], rtol=1e-5, atol=1e-6)
    d = PathTracer(rt, scene, seed=6, spp_per_pass=spp).run(spp=spp)
    assert not np.array_equal(d.layers["beauty"], a.layers["beauty"])


def test_buffers_add_up_and_are_finite(rt):
    size = 4 if rt.oclgrind else 24
    res = render(rt, _cornell(size), spp=2 if rt.oclgrind else 16, seed=9)
    L = res.layers
    for k, v in L.items():
        assert np.all(np.isfinite(v)), k
    for k in ("beauty", "direct", "indirect", "glossy_indirect"):
        assert L[k].min() >= 0, k
    assert np.all(L["glossy_indirect"].sum(axis=(0, 1)) <= L["indirect"].sum(axis=(0, 1)) + 1e-3)
    assert res.rays >= size * size * res.spp


@pytest.mark.slow
def test_error_falls_like_one_over_sqrt_spp(rt):
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    scene = _cornell(24)
    ref = render(rt, scene, spp=1024, seed=100).layers["beauty"]
    errs = {}
    for spp in (4, 64):
        runs = [render(rt, scene, spp=spp, seed=s).layers["beauty"] for s in (1, 2)]
        errs[spp] = np.mean([np.mean((r - ref) ** 2) for r in runs])
    ratio = errs[4] / errs[64]   # MSE ~ 1/spp: ratio ~16 (less, the reference has noise too)
    assert 6 < ratio < 30, errs


def test_time_budget_and_bad_arguments(rt):
    if rt.oclgrind:
        pytest.skip("host-side checks")
    scene = _cornell(8)
    res = PathTracer(rt, scene).run(seconds=0.2)
    assert res.spp >= 1 and res.seconds >= 0.2
    with pytest.raises(ValueError, match="exactly one"):
        PathTracer(rt, scene).run()
    with pytest.raises(ValueError, match="spp"):
        PathTracer(rt, scene).run(spp=0)
    with pytest.raises(ValueError, match="max_depth"):
        PathTracer(rt, scene, max_depth=-1)


def test_environment_map_lighting_matches_quadrature(rt, tmp_path, rng):
    """A Lambert sphere under a small HDR map with a sun texel: each pixel is albedo E(n) / pi,
    E summed texel by texel (8 x 8 sub-samples each), independent of the importance sampling."""
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    from pyclrender.imageio import read_envmap, write_hdr
    from pyclrender.imageio.latlong import uv_to_direction

    h, w = 16, 32
    env = rng.uniform(0.05, 0.5, (h, w, 3)).astype(np.float32)
    env[3, 20] = [400.0, 380.0, 300.0]            # a sun: 1 texel, most of the energy
    write_hdr(tmp_path / "env.hdr", env)
    env = read_envmap(tmp_path / "env.hdr")        # what the renderer sees, after RGBE rounding
    b = SceneBuilder("envmap")
    b.add_material(M.lambert("white", 0.8))
    v, t, _ = sphere(radius=1.0, subdivisions=2)
    b.add_mesh("ball", v, t, "white")
    b.add_emitter(environment_light(filename=str(tmp_path / "env.hdr")))
    b.camera = Camera(eye=(0, 0, 6), target=(0, 0, 0), fov=22, width=16, height=16)
    res = render(rt, b.build(), spp=256, seed=4)
    normal, beauty = res.layers["normal"], res.layers["beauty"]
    on = np.linalg.norm(normal, axis=2) > 0.99
    sub = 8
    uu, vv = np.meshgrid((np.arange(w * sub) + 0.5) / (w * sub), (np.arange(h * sub) + 0.5) / (h * sub))
    dirs = uv_to_direction(np.stack([uu, vv], -1)).reshape(-1, 3)
    omega = (2 * np.pi / (w * sub)) * (np.pi / (h * sub)) * np.sin(np.pi * vv).reshape(-1)
    L = np.repeat(np.repeat(env, sub, 0), sub, 1).reshape(-1, 3)
    n = normal[on]
    E = np.clip(n @ dirs.T, 0, None) @ (L * omega[:, None])
    want = 0.8 * E / np.pi
    got = beauty[on]
    np.testing.assert_allclose(got.mean(axis=0), want.mean(axis=0), rtol=0.02)
    # pixel by pixel too (noise averages out less): within 10 % for most pixels
    rel = np.abs(got - want).max(axis=1) / want.max(axis=1)
    assert np.median(rel) < 0.05


def _sphere_light_scene(radius_flag: bool, size: int):
    b = SceneBuilder("sphere-light")
    b.add_material(M.lambert("floor", 0.5))
    b.add_material(M.lambert("black", 0.0))
    v, t, _ = rectangle()
    b.add_mesh("floor", v * 50, t, "floor")
    R, h = 0.3, 1.5    # a sphere of radius R whose centre is h above the floor
    sv, st, sn = sphere((0, 0, h), R, 4)
    b.add_mesh("light", sv, st, "black", normals=sn, emission=10.0,
               sphere=((0.0, 0.0, h), R) if radius_flag else None)
    b.camera = Camera(eye=(0.0, -0.2, 1.0), target=(0, 0, 0), fov=1, width=size, height=size)
    return b.build(), R, h


def test_sphere_light_by_its_cone_matches_area_sampling_and_the_closed_form(rt):
    """Right under a sphere light of radiance L, E = pi L sin^2(theta_max) (the inscribed mesh
    subtends 0.3 % less); the cone sampler and plain area sampling agree, the cone less noisy."""
    size, spp = (2, 16) if rt.oclgrind else (4, 2048)
    cone_scene, R, h = _sphere_light_scene(True, size)
    area_scene, _, _ = _sphere_light_scene(False, size)
    assert cone_scene.emitters[0].radius == R and area_scene.emitters[0].radius == 0
    cone = render(rt, cone_scene, spp=spp, seed=4).layers["beauty"]
    area = render(rt, area_scene, spp=spp, seed=4).layers["beauty"]
    if rt.oclgrind:
        assert np.all(np.isfinite(cone)) and cone.mean() > 0
        return
    want = 0.5 / np.pi * np.pi * 10.0 * (R / h) ** 2
    assert cone.mean() == pytest.approx(want, rel=0.01)
    assert area.mean() == pytest.approx(want, rel=0.02)
    assert cone.std() < 0.5 * area.std()
