"""The MC baseline of the glossy term (``glossy_methods.MonteCarlo``): furnaces with known answers,
convergence to the reference as its effort grows, and refusal of bad efforts.

The furnace is a closed cube whose inward faces all emit Le: Lambert walls of albedo rho and a
floor with a glossy lobe. Incoming *indirect* radiance (what the glossy term integrates: the light
reflected at the hit, not its emission) is then
- exactly rho * Le after one bounce (max_depth=1: light sampling at the wall hit sees emitters in
  every direction, whatever the floor's BRDF), so the glossy term on the floor is
  a_g(theta_o) * rho * Le with a_g the lobe's directional albedo;
- with all bounces, between a_min / (1 - a_min) * Le and a_max / (1 - a_max) * Le, where
  [a_min, a_max] bounds every surface's directional albedo (the Neumann series of a positive
  operator; it is exactly rho / (1 - rho) only when every surface has albedo rho, which a glossy
  lobe's direction-dependent albedo cannot have).
a_g comes from quadrature (pyclrender.core.brdf.material_albedo_numpy), independent of sampling.
"""
import math

import numpy as np
import pytest

from pyclrender.benchmarks.glossy import epsilon, glossy_mask, relmse
from pyclrender.benchmarks.glossy_reference import glossy_reference
from pyclrender.core.brdf import material_albedo_numpy
from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import compute_gbuffer, glossy_mc
from pyclrender.glossy.methods import get_method
from pyclrender.scene import materials as M
from pyclrender.scene.builder import SceneBuilder
from pyclrender.scene.camera import Camera
from pyclrender.scene.shapes import cube

LE = 1.0
RHO = 0.5


def glossy_furnace(floor, size=16, rho=RHO):
    """The emitting cube [-1, 1]^3 seen from inside, looking down at its floor (y = -1)."""
    b = SceneBuilder("glossy-furnace")
    b.add_material(M.lambert("wall", rho))
    b.add_material(floor)
    v, t, _ = cube()
    t = t[:, ::-1]                                   # inward winding emits inward
    on_floor = np.all(v[t][:, :, 1] == -1, axis=1)
    b.add_mesh("walls", v, t[~on_floor], "wall", emission=LE)
    b.add_mesh("floor", v, t[on_floor], floor.name, emission=LE)
    b.camera = Camera(eye=(0.1, 0.3, 0.2), target=(-0.2, -1.0, -0.1), fov=60, width=size,
                      height=size)
    return b.build()


def _setup(rt, floor, size):
    scene = glossy_furnace(floor, size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    mask = glossy_mask(scene, g).reshape(-1)
    theta = np.arccos(np.clip(np.einsum("ij,ij->i", g.wo, g.shading_normal), 0.0, 1.0))
    return ds, g, mask, theta


def albedo_table(material, theta):
    """Directional albedo at ``theta`` (radians) by quadrature, interpolated from a table."""
    t = np.linspace(0.0, max(float(theta.max()), 0.1) + 1e-3, 14)
    a = np.array([material_albedo_numpy(material.to_record(), x) for x in t])
    return np.stack([np.interp(theta, t, a[:, c]) for c in range(3)], axis=1)


LOBES = [  # (floor with a diffuse base, its lobe alone)
    (M.phong("phong-30", 0.6, 30, kd=0.2), M.phong("lobe", 0.6, 30)),
    (M.phong("phong-1000", 0.8, 1000, kd=0.1), M.phong("lobe", 0.8, 1000)),
    (M.ward("ward-0.1", (0.5, 0.4, 0.3), 0.1, kd=0.2), M.ward("lobe", (0.5, 0.4, 0.3), 0.1)),
    (M.ggx("ggx-0.3", 0.7, 0.3, kd=0.1), M.ggx("lobe", 0.7, 0.3)),
]


@pytest.mark.slow
@pytest.mark.parametrize("floor,lobe", LOBES, ids=[f.name for f, _ in LOBES])
def test_mc_furnace_one_bounce_gives_lobe_albedo_times_rho_le(rt, floor, lobe):
    if rt.oclgrind and floor.name != "phong-30":
        pytest.skip("one furnace case on Oclgrind is enough (it is slow)")
    size, rays = (4, 4) if rt.oclgrind else (16, 256)
    ds, g, mask, theta = _setup(rt, floor, size)
    assert mask.sum() >= size * size // 2        # the view is mostly floor
    mc = get_method("mc")
    got = mc.estimate(ds, g, rays, seed=1).image  # full depth: positive, finite
    assert np.all(np.isfinite(got)) and got.min() >= 0
    one = glossy_mc(ds, g, rays, seed=2, max_depth=1).image.reshape(-1, 3)
    assert np.all(one[~mask] == 0)  # walls have no glossy lobe
    if rt.oclgrind:
        return
    want = albedo_table(lobe, theta[mask]) * RHO * LE
    d = one[mask] - want
    se = d.std(axis=0) / math.sqrt(mask.sum())
    assert np.all(np.abs(d.mean(axis=0)) < 4 * se + 0.005 * want.mean(axis=0)), \
        (one[mask].mean(axis=0), want.mean(axis=0), se)


def test_stratified_directions_stay_unbiased_in_the_furnace(rt):
    """One bounce in the furnace, the point's directions on a shifted lattice: the mean is the
    lobe's albedo times rho Le (unbiased; what the lattice saves is measured by the bench and
    on a piecewise-constant integrand in tests/test_lattice.py, the furnace's error being its
    light samples'); extending by ``sample0`` adds an independent lattice, and the MC method
    uses the lattice."""
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    lobe = M.ward("lobe", (0.5, 0.4, 0.3), 0.1)
    ds, g, mask, theta = _setup(rt, lobe, 16)
    want = albedo_table(lobe, theta[mask]) * RHO * LE
    got = glossy_mc(ds, g, 64, seed=4, max_depth=1, stratified=True).image.reshape(-1, 3)[mask]
    iid = glossy_mc(ds, g, 64, seed=4, max_depth=1).image.reshape(-1, 3)[mask]
    assert not np.allclose(got, iid)
    d = got - want
    se = d.std(axis=0) / math.sqrt(mask.sum())
    assert np.all(np.abs(d.mean(axis=0)) < 4 * se + 0.005 * want.mean(axis=0))
    second = glossy_mc(ds, g, 64, seed=4, sample0=64, max_depth=1,
                       stratified=True).image.reshape(-1, 3)[mask]
    assert not np.allclose(second, got)                  # another shift: another lattice
    err = float(np.mean((got - want) ** 2))
    assert float(np.mean(((got + second) / 2 - want) ** 2)) < 0.75 * err
    mc = get_method("mc")
    assert mc.stratified and mc.estimate(ds, g, 16, seed=4).parameters["stratified"]


def test_mc_furnace_all_bounces_stays_within_the_albedo_bounds(rt):
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    floor = M.phong("floor", 0.1, 30, kd=0.4)    # total albedo within [0.4, 0.5], walls 0.5
    ds, g, mask, theta = _setup(rt, floor, 16)
    grid = np.linspace(0.0, math.pi / 2 - 1e-3, 40)
    floor_albedo = np.array([material_albedo_numpy(floor.to_record(), x)[0] for x in grid])
    a_min, a_max = min(floor_albedo.min(), RHO), max(floor_albedo.max(), RHO)
    got = get_method("mc").estimate(ds, g, 256, seed=3).image.reshape(-1, 3)[mask, 0]
    ratio = got / (albedo_table(M.phong("lobe", 0.1, 30), theta[mask])[:, 0] * LE)
    lo, hi = a_min / (1 - a_min), a_max / (1 - a_max)
    se = ratio.std() / math.sqrt(len(ratio))
    assert lo - 4 * se <= ratio.mean() <= hi + 4 * se, (ratio.mean(), lo, hi)
    assert ratio.mean() > 0.5 * (lo + hi)  # the floor is 1/6 of the box: near the upper end


@pytest.mark.slow
def test_mc_error_falls_like_one_over_effort(rt, tmp_path):
    """MSE of an unbiased estimator is variance / effort: relMSE * effort stays put along the
    ladder (each rung its own seed), and the log-log slope is -1 within noise."""
    if rt.oclgrind:
        pytest.skip("statistics need many samples; too slow on Oclgrind")
    floor = M.ward("floor", (0.6, 0.5, 0.4), 0.15, kd=0.2)
    scene = glossy_furnace(floor, 32)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    mask = glossy_mask(scene, g)
    ref = glossy_reference(ds, g, 1024, 1, seed=0, cache_dir=tmp_path).glossy
    eps = epsilon(ref, mask)
    mc = get_method("mc")
    efforts = np.array([1, 4, 16])
    err = np.array([relmse(mc.estimate(ds, g, e, seed=10 + i).image, ref, mask, eps)
                    for i, e in enumerate(efforts)])
    slope = np.polyfit(np.log(efforts), np.log(err), 1)[0]
    assert -1.2 < slope < -0.8, (err, slope)
    scaled = err * efforts
    assert scaled.max() < 1.5 * scaled.min(), scaled
    assert err[-1] < 0.2 * err[0]


@pytest.mark.parametrize("effort", [0, -1, -0.5, float("nan"), float("inf")])
def test_mc_rejects_zero_negative_and_non_finite_effort(effort):
    with pytest.raises(ValueError, match="effort"):
        get_method("mc").estimate(None, None, effort)  # refused before any device work


def test_mc_rejects_absurd_effort(rt):
    scene = glossy_furnace(LOBES[0][0], 2)
    ds = DeviceScene(rt, scene)
    with pytest.raises(ValueError, match="effort"):
        get_method("mc").estimate(ds, compute_gbuffer(ds), 1e12)


def test_more_rays_from_sample0_extend_the_same_estimate(rt):
    """glossy_mc(n1, sample0=n0) draws rays n0 .. n0 + n1 - 1 of the sequence glossy_mc(n0)
    began, so the count-weighted mean of the two is glossy_mc(n0 + n1) (SDRC's time-shared
    hand-over extends its first batch this way)."""
    size, n0, n1 = (3, 2, 1) if rt.oclgrind else (8, 3, 5)
    ds, g, mask, _ = _setup(rt, M.phong("phong-30", 0.6, 30, kd=0.2), size)
    a = glossy_mc(ds, g, n0, seed=4)
    b = glossy_mc(ds, g, n1, seed=4, sample0=n0)
    whole = glossy_mc(ds, g, n0 + n1, seed=4)
    np.testing.assert_allclose((n0 * a.image + n1 * b.image) / (n0 + n1), whole.image,
                               rtol=1e-5, atol=1e-7)
    assert a.rays + b.rays == whole.rays and whole.image[mask.reshape(g.height, g.width)].max() > 0
    assert not np.allclose(b.image, glossy_mc(ds, g, n1, seed=4).image)  # other rays than 0..
