"""SHRC: orders from gloss, the f_lm tables against quadrature albedos, stratified seeding, a
furnace through the estimator, the hand-over to MC and the forced failure on Phong 1000,
convergence along the effort ladder, determinism and bad input."""
import dataclasses

import numpy as np
import pytest

from pyclrender.cache.sdrc_lobe import derived_seed, glossy_pixels
from pyclrender.cache.shrc import SHRC, hemisphere_directions, lobe_sh_tables, required_order
from pyclrender.core.brdf import material_albedo_numpy
from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import compute_gbuffer, glossy_mc
from pyclrender.glossy.methods import get_method
from pyclrender.scene import load_scene
from pyclrender.scene import materials as M
from pyclrender.scene.builder import SceneBuilder
from pyclrender.scene.camera import Camera
from pyclrender.scene.shapes import cube, rectangle, sphere
from pyclrender.scene.transforms import compose, rotate, scale, translate


def furnace_box(material, size=16, albedo=0.5, emission=0.5):
    """A glossy ball (radius 0.15) in a closed box of emitting Lambertian walls: incoming
    indirect radiance albedo Le / (1 - albedo) from every direction (see test_sdrc.py)."""
    b = SceneBuilder("furnace-box")
    b.add_material(M.lambert("wall", albedo))
    b.add_material(material)
    v, t, _ = cube()
    b.add_mesh("box", v, t[:, ::-1], "wall", emission=emission)
    v, t, n = sphere((0.0, 0.0, 0.0), 0.15, 3)
    b.add_mesh("ball", v, t, material.name, normals=n)
    b.camera = Camera(eye=(0.2, 0.3, 0.8), target=(0, 0, 0), fov=24, width=size, height=size)
    return b.build()


def albedo_per_pixel(material, g):
    cos = np.clip(np.einsum("ij,ij->i", g.shading_normal, g.wo), 0, 1)
    table_t = np.linspace(0.0, 1.55, 24)
    table = np.array([material_albedo_numpy(material.to_record(), t)[0] for t in table_t])
    return np.interp(np.arccos(cos), table_t, table)


def test_orders_follow_gloss_and_the_cap():
    eps = 0.35
    assert required_order(M.phong("p", 0.5, 10), eps) == int(np.ceil(np.sqrt(20 * np.log(1 / eps))))
    assert required_order(M.lambert("l", 0.5), eps) == 0
    orders = [required_order(M.phong("p", 0.5, n), eps) for n in (10, 30, 100, 1000)]
    assert orders == sorted(orders) and orders[1] <= 8 < orders[2]
    scene = load_scene("gloss-ladder")
    plan = SHRC().plan(scene)
    by_name = {scene.materials[i].name: v for i, v in plan.items()}
    assert by_name["phong-10"][1] == by_name["phong-10"][0] <= 8
    assert by_name["phong-1000"][1] is None and by_name["ward-0.02"][1] is None
    forced = {scene.materials[i].name: v for i, v in SHRC(force=True).plan(scene).items()}
    assert forced["phong-1000"][1] == 8


@pytest.mark.parametrize("material", [M.phong("phong-10", 0.9, 10), M.ward("ward-0.3", 0.8, 0.3),
                                      M.phong("phong-1000", 1.0, 1000)], ids=lambda m: m.name)
def test_f00_is_the_directional_albedo_over_sqrt_4pi(rt, material):
    """The band-0 entry of a pixel's f_lm table is a_g(theta_o) Y_00; the albedo comes from
    deterministic quadrature (core.brdf), independent of the sampling routines."""
    if rt.oclgrind and material.name != "phong-10":
        pytest.skip("one case on Oclgrind")
    scene = furnace_box(material, 4 if rt.oclgrind else 16)
    g = compute_gbuffer(DeviceScene(rt, scene))
    # away from the silhouette, where the true (faceted) surface cuts lobe samples off
    facing = np.einsum("ij,ij->i", g.shading_normal, g.wo) > 0.35
    px = np.flatnonzero(glossy_pixels(scene.material_records(), g) & facing)
    f = lobe_sh_tables(scene.material_records(), g, px, 2, 144)
    want = albedo_per_pixel(material, g)[px] * 0.5 / np.sqrt(np.pi)
    np.testing.assert_allclose(f[:, 0, 0], want, rtol=0.03, atol=1e-3)


def test_hemisphere_directions_are_stratified_and_above(rng):
    normals = rng.normal(size=(5, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    d = hemisphere_directions(3, np.arange(5), normals, 64)
    assert d.shape == (5, 64, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-12)
    cos = np.einsum("kjc,kc->kj", d, normals)
    assert cos.min() >= 0
    # one direction per (cos theta, phi) stratum of the 8 x 8 grid: 8 per band of cos theta
    for k in range(5):
        assert np.array_equal(np.bincount(np.minimum((cos[k] * 8).astype(int), 7), minlength=8),
                              np.full(8, 8))


@pytest.mark.slow
@pytest.mark.parametrize("material", [M.phong("phong-10", 1.0, 10), M.ward("ward-0.3", 0.8, 0.3)],
                         ids=lambda m: m.name)
def test_furnace_through_shrc(rt, material):
    if rt.oclgrind and material.name != "phong-10":
        pytest.skip("one furnace case on Oclgrind")
    size = 3 if rt.oclgrind else 20
    scene = furnace_box(material, size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    res = SHRC().estimate(ds, g, 0.25 if rt.oclgrind else 4, seed=2)
    img = res.image.reshape(-1, 3)
    assert np.all(np.isfinite(img)) and img.min() >= 0
    if rt.oclgrind:
        return
    on = g.material == scene.material_index(material.name)
    assert res.parameters["materials"][material.name]["handed_to_mc"] is False
    want = albedo_per_pixel(material, g) * 0.5
    # SH truncation of the hemisphere's edge (order 4-5 here) and seed noise: 5% on the mean;
    # per pixel, the cache (256 seed rays a record) is less noisy than MC with 64 rays a pixel
    assert img[on, 0].mean() == pytest.approx(want[on].mean(), rel=0.05)
    mc = glossy_mc(ds, g, 64, seed=1).image.reshape(-1, 3)
    assert np.std(img[on, 0] / want[on]) < np.std(mc[on, 0] / want[on])
    assert np.all(img[~on] == 0)


def mirror_view(size):
    """A Phong-1000 floor reflecting a lit white stripe on a dark backdrop: a flat near-mirror,
    so the stripe's reflection is sharp across many rows of pixels."""
    b = SceneBuilder("mirror-floor")
    b.add_material(M.lambert("white", 0.8))
    b.add_material(M.lambert("dark", 0.05))
    b.add_material(M.phong("phong-1000", 0.9, 1000))
    v, t, _ = rectangle()
    b.add_mesh("floor", v, t, "phong-1000", transform=compose(scale(3), rotate((1, 0, 0), -90)))
    b.add_mesh("backdrop", v, t, "dark", transform=compose(scale((3, 2, 1)),
                                                             translate((0, 1, -1.5))))
    b.add_mesh("light", v, t, "white", emission=10.0,
               transform=compose(scale(0.5), rotate((1, 0, 0), 90), translate((0, 2.0, 0.3))))
    b.add_mesh("stripe", v, t, "white", transform=compose(scale((0.06, 0.6, 1)),
                                                            translate((0, 0.6, -1.4))))
    b.camera = Camera(eye=(0, 0.5, 1.5), target=(0, 0.0, -0.5), fov=30, width=size,
                      height=size)
    return b.build()


def test_automatic_mode_hands_phong_1000_to_mc(rt):
    size = 4 if rt.oclgrind else 16
    scene = mirror_view(size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    mi = scene.material_index("phong-1000")
    on = g.material == mi
    assert on.sum() >= (4 if rt.oclgrind else 100)
    res = SHRC().estimate(ds, g, 1, seed=3)
    assert res.parameters["materials"]["phong-1000"]["handed_to_mc"] is True
    masked = dataclasses.replace(g, material=np.where(on, g.material, -1).astype(np.int32))
    mc = glossy_mc(ds, masked, res.parameters["mc_rays_per_point"], seed=derived_seed(3, 7),
                   stratified=True)  # as the MC method
    np.testing.assert_array_equal(res.image.reshape(-1, 3)[on], mc.image.reshape(-1, 3)[on])


@pytest.mark.slow
def test_forced_onto_phong_1000_blurs_without_nan_or_negative(rt):
    """Forced onto the near-mirror, SHRC at order 8 smears the stripe's reflection: its error
    stays at a floor (bias) while MC's falls, and the reflection loses contrast."""
    if rt.oclgrind:
        pytest.skip("needs a converged reference; too slow on Oclgrind")
    scene = mirror_view(32)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    on = g.material == scene.material_index("phong-1000")
    ref = glossy_mc(ds, g, 2048, seed=11).image.reshape(-1, 3)[on, 0]

    def err(x):
        return np.mean((x - ref) ** 2) / np.mean(ref ** 2)

    def contrast(x):  # the brightest 5% of the floor against its mean
        return np.sort(x)[-len(x) // 20:].mean() / x.mean()
    errs = []
    for effort in (4, 16):
        forced = SHRC(force=True).estimate(ds, g, effort, seed=4)
        assert forced.parameters["materials"]["phong-1000"]["order"] == 8
        assert np.all(np.isfinite(forced.image)) and forced.image.min() >= 0
        errs.append(err(forced.image.reshape(-1, 3)[on, 0]))
    auto = SHRC().estimate(ds, g, 16, seed=4).image.reshape(-1, 3)[on, 0]
    assert errs[1] > 0.7 * errs[0] and errs[1] > 3 * err(auto), (errs, err(auto))
    img = forced.image.reshape(-1, 3)[on, 0]
    assert contrast(img) < 0.6 * contrast(ref), (contrast(img), contrast(ref))


def test_shrc_converges_along_the_effort_ladder(rt):
    if rt.oclgrind:
        pytest.skip("convergence needs many rays; too slow on Oclgrind")
    scene = load_scene("gloss-ladder").with_resolution(32, 16)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    ref = np.mean([glossy_mc(ds, g, 1024, seed=50 + s).image for s in range(2)], 0).reshape(-1, 3)
    cached = np.isin(g.material, [scene.material_index("phong-10"),
                                  scene.material_index("ward-0.3")])
    mask = ref.mean(1) > 1e-4
    errs = {"cached": [], "all": []}
    for effort in (0.25, 1, 4):
        img = SHRC().estimate(ds, g, effort, seed=5).image.reshape(-1, 3)
        assert np.all(np.isfinite(img)) and img.min() >= 0
        # no cached pixel is left black where the reference is lit (with 16 seed rays a record
        # the clamp at 0 can still black out a pixel: only from 64 up)
        assert effort < 1 or np.all(img[cached & (ref.mean(1) > 0.25 * np.median(ref.mean(1)[mask]))].max(1) > 0)
        for key, m in (("cached", cached & mask), ("all", mask)):
            errs[key].append(np.mean(((img - ref) ** 2).mean(1)[m] / (ref.mean(1)[m] ** 2 + 1e-2)))
    for e in errs.values():
        assert e[1] < 0.8 * e[0] and e[2] < 0.8 * e[1], errs


@pytest.mark.slow
def test_shrc_is_deterministic_on_every_device(rt):
    size = (8, 4) if rt.oclgrind else (24, 12)
    scene = load_scene("gloss-ladder").with_resolution(*size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    m = get_method("shrc")
    a, b = m.estimate(ds, g, 0.25, seed=1), m.estimate(ds, g, 0.25, seed=1)
    np.testing.assert_array_equal(a.image, b.image)
    assert a.rays == b.rays and a.rays > 0


@pytest.mark.parametrize("effort", [0, -2, float("nan"), float("inf"), 1e9])
def test_bad_effort_is_a_clear_error(rt, effort):
    if rt.oclgrind:
        pytest.skip("no device work")
    scene = load_scene("gloss-ladder").with_resolution(4, 2)
    ds = DeviceScene(rt, scene)
    with pytest.raises(ValueError, match="effort"):
        SHRC().estimate(ds, compute_gbuffer(ds), effort)


@pytest.mark.parametrize("option", [{"epsilon": 0}, {"epsilon": 1.5}, {"lmax_cap": 9},
                                    {"lmax_cap": 0}, {"force": "yes"}, {"samples_per_effort": -1},
                                    {"n_quad": 2.5}])
def test_bad_options_are_clear_errors(option):
    with pytest.raises(ValueError, match=list(option)[0]):
        SHRC(**option)._check()
