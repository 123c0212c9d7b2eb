"""Relighting: diffuse PRT converges to the path tracer's direct light as the order grows, a
convex furnace relights to its albedo, glossy exit radiance against brute-force quadrature."""
import math

import numpy as np
import pytest
import trimesh
from scipy.ndimage import binary_erosion

from pyclrender.core.brdf import phong_numpy, ward_numpy
from pyclrender.core.frame import frame_numpy
from pyclrender.core.sh import sh_eval_numpy, sphere_quadrature
from pyclrender.imageio import write_exr
from pyclrender.prt.lighting import constant_lighting, lighting_to_envmap
from pyclrender.prt.mesh import prt_mesh
from pyclrender.prt.relight import glossy_exit_radiance, render_relit
from pyclrender.scene.camera import camera_rays
from pyclrender.prt.spec import TransferSpec
from pyclrender.prt.storage import PRTData
from pyclrender.prt.transfer import precompute_transfer
from pyclrender.scene.camera import Camera


def sphere_and_ground():
    s = trimesh.creation.icosphere(2)
    g = trimesh.creation.box((3, 0.1, 3)).subdivide_to_size(0.15)
    g.apply_translation((0, -1.15, 0))
    m = trimesh.util.concatenate([s, g])
    return prt_mesh(m.vertices, m.faces)


def sun_and_sky_lighting():
    """A non-negative environment of bands l <= 7 (a degree-7 polynomial in the direction):
    a broad sun lobe and a blue sky, projected exactly by a degree-14 sphere rule."""
    sun = np.array([0.5, 0.8, 0.3]) / np.linalg.norm([0.5, 0.8, 0.3])

    def f(d):
        lobe = 3.0 * (0.5 * (1.0 + d @ sun)) ** 7
        sky = 0.3 * (0.5 * (1.0 + d[:, 1])) ** 2
        return np.stack([lobe + 0.6 * sky, lobe + 0.8 * sky, lobe + 1.2 * sky], axis=-1)
    q, w = sphere_quadrature(14)
    return sh_eval_numpy(q, 7).T @ (f(q) * w[:, None])


@pytest.mark.slow
def test_shadowed_prt_converges_to_path_traced_direct_light(rt, tmp_path):
    if rt.oclgrind:
        pytest.skip("the path-traced reference takes minutes on Oclgrind; the transfer kernels "
                    "are checked there by test_prt_transfer.py")
    from pyclrender.integrators.pathtracer import render
    from pyclrender.scene.builder import SceneBuilder
    from pyclrender.scene.emitters import environment_light
    from pyclrender.scene.materials import lambert

    mesh = sphere_and_ground()
    light = sun_and_sky_lighting()
    env = lighting_to_envmap(light, 256, 512)
    assert env.min() >= 0
    write_exr(tmp_path / "env.exr", {"beauty": env})
    cam = Camera((0, 1.5, 4.5), (0, -0.3, 0), (0, 1, 0), 40, 48, 48)
    b = SceneBuilder("prt")
    b.add_material(lambert("m", (0.7, 0.7, 0.7)))
    b.add_mesh("o", mesh.vertices, mesh.triangles, "m", normals=mesh.normals)
    b.add_emitter(environment_light(filename=str(tmp_path / "env.exr")))
    b.camera = cam
    pt = render(rt, b.build(), spp=512, seed=1, max_depth=1).layers["direct"]
    errors, biases = {}, {}
    for order in (2, 4, 6, 8):
        t = precompute_transfer(rt, mesh, TransferSpec(order=order, samples=512, albedo=0.7))
        layers = render_relit(rt, PRTData({"type": "diffuse"}, t, mesh, None), light, cam)
        mask = binary_erosion(layers["alpha"][..., 0] > 0, iterations=1)  # no silhouette pixels
        diff = layers["surface"][mask] - pt[mask]
        errors[order] = float(np.sqrt(np.mean(diff ** 2)) / np.mean(pt[mask]))
        biases[order] = float(np.mean(diff) / np.mean(pt[mask]))
    print("relative RMSE per order:", errors, "relative bias:", biases)
    assert errors[2] > 3 * errors[8]
    assert errors[8] <= errors[4] + 0.003 and errors[6] <= errors[4] + 0.003
    assert errors[8] < 0.06       # about the path tracer's own noise at 512 spp (3.5 %)
    assert abs(biases[8]) < 0.01  # no systematic difference left once the lighting is in band
    assert abs(biases[2]) > 0.03


@pytest.mark.slow
def test_convex_furnace_relights_to_albedo(rt):
    s = trimesh.creation.icosphere(1 if rt.oclgrind else 2)
    v = np.asarray(s.vertices)
    mesh = prt_mesh(v, s.faces, normals=v)
    t = precompute_transfer(rt, mesh, TransferSpec(order=2, samples=96 if rt.oclgrind else 1024,
                                                   albedo=0.45))
    n = 12 if rt.oclgrind else 32
    cam = Camera((0, 0, 3.5), (0, 0, 0), (0, 1, 0), 40, n, n)
    white = constant_lighting((1.0, 1.0, 1.0), 2)
    layers = render_relit(rt, PRTData({"type": "diffuse"}, t, mesh, None), white, cam)
    hit = layers["alpha"][..., 0] > 0
    assert 0.2 < hit.mean() < 0.8
    assert np.allclose(layers["surface"][hit], 0.45, rtol=0.06 if rt.oclgrind else 0.01)
    assert abs(layers["surface"][hit].mean() - 0.45) < 0.45 * (0.03 if rt.oclgrind else 0.003)
    assert np.allclose(layers["beauty"][~hit], 1.0)  # escaping rays see the white environment
    assert np.all(layers["surface"][~hit] == 0)


def test_camera_rays_follow_the_path_tracer_convention():
    cam = Camera((1, 2, 3), (0, 0, 0), (0, 1, 0), 50, 4, 3)
    o, d = camera_rays(cam)
    right, up, fwd = cam.basis()
    assert np.allclose(o, [1, 2, 3])
    t = math.tan(math.radians(25))
    x, y = 3, 0  # last column, top row
    sx, sy = 2 * (x + 0.5) / 4 - 1, 1 - 2 * (y + 0.5) / 3
    want = fwd + sx * t * (4 / 3) * right + sy * t * up
    assert np.allclose(d[y * 4 + x], want / np.linalg.norm(want), atol=1e-6)


@pytest.mark.parametrize("material", ["phong:20", "ward:0.1"])
def test_glossy_exit_radiance_matches_brute_force(rng, material):
    """With M = I (no shadowing: incident radiance is the lighting itself), b(wo) . M l must be
    integral (kd/pi + ks lobe) cos L over the hemisphere, by a dense local (theta, phi) grid."""
    order, nv = 4, 5
    light = rng.normal(size=(order * order, 3)) * 0.3
    light[0] = 3.0
    normals = rng.normal(size=(nv, 3)) * 0.5 + (0.0, 0.0, 1.0)  # facing the eye: the fixed rule
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)  # is not meant for grazing views
    pos = rng.normal(size=(nv, 3)) * 0.1
    eye = np.array([0.3, 0.2, 3.0])
    m = np.broadcast_to(np.eye(order * order, dtype=np.float32), (nv, 16, 16))
    got = glossy_exit_radiance(m, pos, normals, eye, light, material, 0.2, 0.8)
    kind, param = material.split(":")
    nt, npf = 600, 500
    theta = (np.arange(nt) + 0.5) * (np.pi / 2) / nt
    phi = (np.arange(npf) + 0.5) * 2 * np.pi / npf
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    wi_l = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], -1)
    wi_l = wi_l.reshape(-1, 3)
    dw = (np.sin(tt) * (np.pi / 2 / nt) * (2 * np.pi / npf)).reshape(-1)
    basis = frame_numpy(normals)
    for k in range(nv):
        wo = eye - pos[k]
        wo_l = basis[k] @ (wo / np.linalg.norm(wo))
        wo_f = np.broadcast_to(wo_l, wi_l.shape)
        lobe = (phong_numpy(1.0, float(param), wi_l, wo_f) if kind == "phong"
                else ward_numpy(1.0, float(param), wi_l, wo_f))[:, 0]
        f = 0.2 / np.pi + 0.8 * lobe
        radiance = sh_eval_numpy(wi_l @ basis[k], order - 1) @ light
        assert wo_l[2] > 0.2
        want = ((f * wi_l[:, 2] * dw)[:, None] * radiance).sum(axis=0)
        assert np.allclose(got[k], want, rtol=5e-3, atol=1e-4)
