"""The near-field term of the transfer's geometric factor: the form factor of a gather's patch
(dti_patch in kernels/dti.cl, patch_numpy in pyclrender/animation/entries.py) against brute-force
quadrature, its far-field limit, and the kernel against numpy where every pair is near."""
import numpy as np
import pytest

from pyclrender.animation.entries import NEAR_FIELD, FrameBuffers, geometry_numpy, patch_numpy
from pyclrender.animation.samples import gather_frame, gather_samples, view_samples
from pyclrender.core.frame import frame_numpy
from pyclrender.scene import load_scene


def quadrature(x, n, y, nj, a, k=600):
    """pi F by the midpoint rule on a k x k grid over the square: int cos+ cos+ / r^2 dA."""
    f = frame_numpy(nj[None])[0]
    s = np.sqrt(a)
    u = (np.arange(k) + 0.5) / k - 0.5
    p = y + s * (u[:, None, None] * f[0] + u[None, :, None] * f[1])
    w = p.reshape(-1, 3) - x
    r2 = np.einsum("ij,ij->i", w, w)
    w /= np.sqrt(r2)[:, None]
    ci = np.maximum(w @ n, 0.0)
    cj = np.maximum(-(w @ nj), 0.0)
    return float(np.sum(ci * cj / r2) * a / k ** 2)


def unit(v):
    v = np.asarray(v, np.float64)
    return v / np.linalg.norm(v)


CASES = [  # (x, n, y, nj, a): receiver point and normal, patch centre, normal and area
    ((0.0, 0.0, 0.3), (0, 0, -1), (0, 0, 0), (0, 0, 1), 0.04),         # facing, on axis
    ((0.05, 0.07, 0.03), (0.3, 0.2, 0.93), (0, 0, 0), (0, 0, 1), 0.09),  # tilted, clipped
    ((0.0, 0.004, 0.0), (1, 0, 0), (0.1, 0, 0), (0, 1, 0), 0.04),       # contact: wall on floor
    ((-0.08, 0.05, 0.02), (0.6, -0.8, 0.0), (0, 0, 0), (0, 1, 0), 0.02),  # half of it behind
    ((0.3, 0.25, -0.1), (-0.5, -0.5, 0.7), (0, 0, 0), unit((0.2, 1, 0.1)), 0.05),
]


@pytest.mark.parametrize("case", CASES)
def test_patch_form_factor_equals_quadrature(case):
    x, n, y, nj, a = case
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    n, nj = unit(n), unit(nj)
    got = patch_numpy(x[None], n[None], y[None], nj[None], np.array([a]))[0]
    want = quadrature(x, n, y, nj, a)
    assert want > 1e-3
    np.testing.assert_allclose(got, want, rtol=2e-3)


def test_patch_form_factor_limits():
    # far: the point formula cos cos A / r^2, to O(A / r^2); touching a large facing patch: pi
    a = np.array([0.01])
    for h in (1.0, 3.0):
        got = patch_numpy([[0, 0, h]], [[0, 0, -1]], [[0, 0, 0]], [[0, 0, 1]], a)[0]
        assert abs(got / (a[0] / h ** 2) - 1) < a[0] / h ** 2
    got = patch_numpy([[0, 0, 1e-4]], [[0, 0, -1]], [[0, 0, 0]], [[0, 0, 1]], np.array([1.0]))
    assert got[0] == pytest.approx(np.pi, rel=1e-3)
    # a point on a wall at the edge of a large floor patch sees a quarter sphere: pi / 2
    got = patch_numpy([[0, 1e-4, 0]], [[1, 0, 0]], [[0.5, 0, 0]], [[0, 1, 0]], np.array([1.0]))
    assert got[0] == pytest.approx(np.pi / 2, rel=1e-3)


def test_kernel_patch_term_equals_numpy_when_every_pair_is_near(rt):
    w, h, n = (8, 5, 24) if rt.oclgrind else (24, 14, 192)
    scene = load_scene("cornell-animated", width=w, height=h, sphere_subdivisions=1)
    f = scene.at_frame(5)
    gd = gather_frame(f, scene, gather_samples(scene, n, seed=4))
    views = view_samples(rt, f)
    rows = np.repeat(np.arange(w * h), n)
    cols = np.tile(np.arange(n), w * h)
    for near in (NEAR_FIELD, 1e30):
        fb = FrameBuffers(rt, f, views, gd, near_field=near)
        G, _ = fb.rows(np.arange(fb.n_views), trace=False)
        want = geometry_numpy(f.material_records(), fb.vflat, fb.vmat, fb.gflat, rows, cols,
                              near)
        assert (want > 0).mean() > 0.2
        np.testing.assert_allclose(G.ravel(), want, rtol=2e-4, atol=1e-6 * want.max())
    # the default threshold leaves the patch term to a real share of these (coarse) pairs
    r2 = np.sum((fb.vflat[rows, :3] - fb.gflat[cols, :3]) ** 2, axis=1)
    assert (r2[want > 0] < NEAR_FIELD * fb.gflat[cols[want > 0], 6]).mean() > 0.05


@pytest.mark.parametrize("lobe", ["phong", "ward", "ggx"])
def test_kernel_widens_glossy_lobes_as_numpy(rt, lobe):
    # the glossy sphere as each lobe; G's glossy rows differ from the unwidened BRDF's
    import dataclasses

    from pyclrender.scene.materials import ggx, phong, ward

    w, h, n = (12, 7, 32) if rt.oclgrind else (24, 14, 96)
    scene = load_scene("cornell-animated", width=w, height=h, sphere_subdivisions=1)
    make = {"phong": lambda: phong("glossy-sphere", (0.45,) * 3, 40, kd=(0.3,) * 3),
            "ward": lambda: ward("glossy-sphere", (0.45,) * 3, 0.15, kd=(0.3,) * 3),
            "ggx": lambda: ggx("glossy-sphere", (0.45,) * 3, 0.15, kd=(0.3,) * 3)}[lobe]
    scene = dataclasses.replace(scene, materials=[make() if m.name == "glossy-sphere" else m
                                                  for m in scene.materials])
    f = scene.at_frame(0)
    fb = FrameBuffers(rt, f, view_samples(rt, f),
                      gather_frame(f, scene, gather_samples(scene, n, seed=2)))
    glossy = [i for i, m in enumerate(scene.materials) if m.name == "glossy-sphere"]
    rows = np.flatnonzero(np.isin(fb.vmat, glossy)).astype(np.int32)
    assert len(rows) >= 1
    G, _ = fb.rows(rows, trace=False)
    rr, cc = np.repeat(rows, n), np.tile(np.arange(n), len(rows))
    mats = f.material_records()
    want = geometry_numpy(mats, fb.vflat, fb.vmat, fb.gflat, rr, cc)
    np.testing.assert_allclose(G.ravel(), want, rtol=5e-4, atol=1e-6 * want.max())
    plain = geometry_numpy(mats, fb.vflat, fb.vmat, fb.gflat, rr, cc, widen=False)
    assert np.abs(want - plain).max() > 0.05 * want.max()
