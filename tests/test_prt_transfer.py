"""PRT transfer kernels (kernels/prt_transfer.cl) against numpy + Embree, analytic irradiance
(Ramamoorthi & Hanrahan 2001), the albedo furnace and the interreflection energy bound."""
import math

import numpy as np
import pytest
import trimesh

from pyclrender.core.sh import sh_eval_numpy
from pyclrender.prt.mesh import prt_mesh
from pyclrender.prt.reference import ReferenceTransfer, prt_directions
from pyclrender.prt.relight import diffuse_exit_radiance
from pyclrender.prt.lighting import constant_lighting
from pyclrender.prt.spec import TransferSpec
from pyclrender.prt.transfer import (TransferRunner, TransferTooLarge, array_shapes,
                                     precompute_transfer)


def sphere_over_plane(subdiv: int = 0):
    """A sphere above a slab: occlusion and interreflection between the two (20 vertices at 0)."""
    s = trimesh.creation.icosphere(subdiv)
    b = trimesh.creation.box((3, 0.2, 3))
    b.apply_translation((0, -1.2, 0))
    m = trimesh.util.concatenate([s, b])
    return prt_mesh(m.vertices, m.faces)


def unit_sphere(subdiv: int):
    """An icosphere with exact normals (the vertex positions)."""
    s = trimesh.creation.icosphere(subdiv)
    v = np.asarray(s.vertices)
    return prt_mesh(v, s.faces, normals=v / np.linalg.norm(v, axis=1, keepdims=True))


def reference(mesh, spec):
    n_z, n_phi = spec.strata
    eps = float(np.float32(spec.offset * max(mesh.scale(), 1e-30)))
    return ReferenceTransfer(mesh, spec.lmax, spec.seed, n_z, n_phi, eps)


def run(rt, mesh, spec, batch=None, local_size=None):
    arrays = {k: np.zeros(s, np.float32) for k, s in array_shapes(spec, mesh.n_vertices).items()}
    TransferRunner(rt, mesh, spec, batch_vertices=batch, local_size=local_size).run(arrays)
    return arrays


def rel_err(got, want):
    return float(np.max(np.abs(got - want)) / np.max(np.abs(want)))


def test_directions_are_stratified_and_unit():
    d = prt_directions(7, [0, 5], 4, 12)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    z = d[..., 2]
    # stratum row k/12 holds z in (1 - 2(r+1)/4, 1 - 2r/4)
    row = np.arange(48) // 12
    assert np.all(z <= 1 - 2 * row / 4 + 1e-12) and np.all(z >= 1 - 2 * (row + 1) / 4 - 1e-12)
    assert not np.allclose(d[0], d[1])  # each vertex has its own jitter and rotation


@pytest.mark.parametrize("shadowed", [False, True])
def test_diffuse_direct_matches_numpy_and_embree(rt, shadowed):
    mesh = sphere_over_plane(0 if rt.oclgrind else 1)
    spec = TransferSpec(order=3, samples=32 if rt.oclgrind else 256, shadowed=shadowed, seed=11)
    got = run(rt, mesh, spec, batch=7)["transfer"]
    want = reference(mesh, spec).diffuse_direct(shadowed, spec.albedo)
    assert rel_err(got, want) < 1e-5


@pytest.mark.slow
def test_diffuse_bounces_match_numpy_and_embree(rt):
    mesh = sphere_over_plane(0 if rt.oclgrind else 1)
    spec = TransferSpec(order=2, samples=32 if rt.oclgrind else 256, bounces=2, seed=3)
    arrays = run(rt, mesh, spec, batch=9)
    ref = reference(mesh, spec)
    d0 = ref.diffuse_direct(True, spec.albedo)
    d1 = ref.diffuse_bounce(d0, 1, spec.albedo)
    d2 = ref.diffuse_bounce(arrays["d1"], 2, spec.albedo)
    assert rel_err(arrays["d0"], d0) < 1e-5
    assert np.abs(d1).max() > 0.01 * np.abs(d0).max()  # the slab really lights the sphere
    assert rel_err(arrays["d1"], d1) < 1e-4
    assert rel_err(arrays["d2"], d2) < 1e-4
    assert np.array_equal(arrays["transfer"], (arrays["d0"] + arrays["d1"]) + arrays["d2"])


@pytest.mark.parametrize("material,bounces", [("phong:20", 0), ("ward:0.1", 1)])
def test_glossy_matrices_match_numpy_and_embree(rt, material, bounces):
    mesh = sphere_over_plane(0)
    spec = TransferSpec(kind="glossy", material=material, order=2 if rt.oclgrind else 3,
                        samples=24 if rt.oclgrind else 128, bounces=bounces, seed=5)
    got = run(rt, mesh, spec, batch=6)["transfer"]
    ref = reference(mesh, spec)
    want = ref.glossy_direct()
    if bounces:
        want = want + ref.glossy_bounce(ref.diffuse_direct(True, spec.albedo), 1)
    assert got.shape == (mesh.n_vertices, spec.n_coeffs, spec.n_coeffs)
    assert rel_err(got, want) < 1e-5


@pytest.mark.slow
def test_independent_of_batch_and_work_group_size(rt):
    mesh = sphere_over_plane(0)
    spec = TransferSpec(kind="glossy", material="phong:10", order=2, samples=16, bounces=1)
    a = run(rt, mesh, spec, batch=mesh.n_vertices)
    b = run(rt, mesh, spec, batch=3, local_size=1)
    assert np.array_equal(a["transfer"], b["transfer"]) and np.array_equal(a["d0"], b["d0"])


def rh_coefficient(l: int) -> float:
    """A_l of Ramamoorthi & Hanrahan 2001 (eq. 8/9): the clamped cosine's zonal SH factor."""
    if l == 0:
        return math.pi
    if l == 1:
        return 2 * math.pi / 3
    if l % 2:
        return 0.0
    return (2 * math.pi * (-1) ** (l // 2 - 1) / ((l + 2) * (l - 1))
            * math.factorial(l) / (2 ** l * math.factorial(l // 2) ** 2))


def test_rh_coefficients_are_the_published_ones():
    assert [rh_coefficient(l) for l in range(5)] == pytest.approx(
        [math.pi, 2 * math.pi / 3, math.pi / 4, 0.0, -math.pi / 24])


def test_unshadowed_sphere_relights_to_analytic_irradiance(rt, rng):
    """Exit radiance (a/pi) E(n), E(n) = sum_lm A_l L_lm Y_lm(n), for lighting of bands < L."""
    order = 3 if rt.oclgrind else 5
    mesh = unit_sphere(0 if rt.oclgrind else 2)
    samples = 128 if rt.oclgrind else 8192
    spec = TransferSpec(order=order, samples=samples, shadowed=False, albedo=0.7, seed=2)
    t = run(rt, mesh, spec)["transfer"]
    light = rng.normal(size=(order * order, 3))
    light[0] = 4.0  # positive overall, like real light
    got = diffuse_exit_radiance(t, light)
    a_l = np.array([rh_coefficient(int(math.isqrt(i))) for i in range(order * order)])
    want = 0.7 / math.pi * sh_eval_numpy(mesh.normals, order - 1) @ (a_l[:, None] * light)
    # stratified estimate of a smooth integrand: error falls faster than 1/sqrt(N)
    assert rel_err(got, want) < (0.06 if rt.oclgrind else 5e-3)


@pytest.mark.slow
def test_convex_object_under_white_light_has_exit_radiance_albedo(rt):
    mesh = unit_sphere(0 if rt.oclgrind else 2)
    for shadowed in (False, True):
        spec = TransferSpec(order=2, samples=256 if rt.oclgrind else 4096, shadowed=shadowed,
                            albedo=0.6, seed=9)
        t = run(rt, mesh, spec)["transfer"]
        radiance = diffuse_exit_radiance(t, constant_lighting((1.0, 1.0, 1.0), 2))
        assert np.allclose(radiance, 0.6, rtol=0.03 if rt.oclgrind else 0.005)


@pytest.mark.slow
def test_interreflection_stays_below_albedo_bound(rt):
    """Under a white furnace no vertex can leave more than albedo; bounces add, never exceed."""
    mesh = sphere_over_plane(0 if rt.oclgrind else 1)
    spec = TransferSpec(order=2, samples=96 if rt.oclgrind else 1024,
                        bounces=2 if rt.oclgrind else 3, albedo=0.9)
    arrays = run(rt, mesh, spec)
    white = constant_lighting((1.0, 1.0, 1.0), 2)
    direct = diffuse_exit_radiance(arrays["d0"], white)
    total = diffuse_exit_radiance(arrays["transfer"], white)
    assert np.all(total >= direct - 1e-6)
    assert total.max() > direct.max() + 0.01 or np.any(total > direct + 0.05)
    assert np.all(total <= 0.9 * (1 + (0.05 if rt.oclgrind else 0.01)))
    bounce = [diffuse_exit_radiance(arrays[f"d{b}"], white).max() for b in range(spec.bounces + 1)]
    assert all(b1 <= 0.9 * b0 * 1.01 for b0, b1 in zip(bounce[1:], bounce[2:]))


def test_budget_is_checked_before_running(rt):
    mesh = sphere_over_plane(0)
    spec = TransferSpec(kind="glossy", material="phong:20", order=8, samples=16)
    with pytest.raises(TransferTooLarge, match="needs .* MiB"):
        precompute_transfer(rt, mesh, spec, memory_budget=1000)


@pytest.mark.parametrize("kwargs,match", [
    ({"order": 9}, "order"), ({"order": 0}, "order"), ({"kind": "specular"}, "kind"),
    ({"samples": 0}, "samples"), ({"bounces": -1}, "bounces"), ({"albedo": 1.5}, "albedo"),
    ({"kind": "glossy"}, "glossy transfer needs"), ({"material": "phong:20"}, "diffuse"),
    ({"kind": "glossy", "material": "ward:0"}, "alpha"),
    ({"kind": "glossy", "material": "phong:x"}, "exponent"),
    ({"material": "blinn:3"}, "expected lambert"), ({"shadowed": False, "bounces": 1}, "bounces"),
])
def test_bad_spec_is_refused_by_name(kwargs, match):
    with pytest.raises(ValueError, match=match):
        TransferSpec(**kwargs)


def test_inverted_winding_gets_outward_normals():
    s = trimesh.creation.icosphere(1)
    a = prt_mesh(s.vertices, s.faces)
    b = prt_mesh(s.vertices, s.faces[:, ::-1])
    assert np.allclose(a.normals, b.normals)
    assert np.all(np.einsum("ij,ij->i", a.normals, s.vertices) > 0.9)
