"""Traversal kernels (kernels/traverse.cl) against the float64 brute force and against Embree."""
from pathlib import Path

import numpy as np
import pytest

from pyclrender.accel.bvh import build_bvh
from pyclrender.accel.device_bvh import DeviceBVH, max_batch_rays, random_soup
from pyclrender.accel.embree import EmbreeBackend
from pyclrender.accel.raybench import box_rays, camera_rays, load_triangles, surface_rays
from pyclrender.accel.rays import BruteForceBackend, Hits, hit_disagreements

MESHES = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "meshes"


def small_sphere(inverted: bool = False) -> np.ndarray:
    """An icosphere of 320 triangles, a small closed mesh made procedurally."""
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
    faces = m.faces[:, ::-1] if inverted else m.faces
    return m.vertices[faces].astype(np.float32)


def soup_rays(rng, n):
    orig = rng.uniform(-0.5, 1.5, (n, 3)).astype(np.float32)
    dirs = (rng.uniform(0, 1, (n, 3)) - orig).astype(np.float32)
    return orig, dirs


def barycentric_points(tris, hits, mask):
    v = tris[hits.tri[mask]].astype(np.float64)
    u, w = hits.u[mask, None].astype(np.float64), hits.v[mask, None].astype(np.float64)
    return (1 - u - w) * v[:, 0] + u * v[:, 1] + w * v[:, 2]


def assert_agree(got: Hits, want: Hits, tris, max_fraction=0.0, rtol=1e-4, atol=0.0, what=""):
    """Hit/miss, triangle and t agree on all but max_fraction of the rays (the count is in the
    message); where they agree, both backends' barycentrics name the same point."""
    bad = hit_disagreements(got, want, rtol, atol)
    allowed = int(max_fraction * len(bad))
    assert bad.sum() <= allowed, (f"{what}: {bad.sum()} of {len(bad)} rays differ "
                                  f"(allowed {allowed}); first {np.nonzero(bad)[0][:10]}")
    both = got.hit & want.hit & ~bad
    size = float(np.ptp(tris.reshape(-1, 3), axis=0).max())
    np.testing.assert_allclose(barycentric_points(tris, got, both),
                               barycentric_points(tris, want, both), atol=1e-5 * size)
    return int(bad.sum())


def test_closest_hit_matches_brute_force_on_soup(rt, rng):
    n_tris, n_rays = (60, 200) if rt.oclgrind else (500, 20000)
    tris = random_soup(rng, n_tris)
    orig, dirs = soup_rays(rng, n_rays)
    got = DeviceBVH.from_triangles(rt, tris).closest_hit(orig, dirs)
    want = BruteForceBackend(tris).closest_hit(orig, dirs)
    assert 0.2 < want.hit.mean() < 0.95, "the scene should give both hits and misses"
    assert_agree(got, want, tris, atol=1e-6, what="soup")  # float32 rounding near t = 0
    # Barycentrics reproduce the hit point o + t d.
    h = got.hit
    np.testing.assert_allclose(barycentric_points(tris, got, h),
                               orig[h] + got.t[h, None] * dirs[h], atol=1e-5)


def test_any_hit_matches_brute_force_with_finite_tmax(rt, rng):
    n_tris, n_rays = (60, 200) if rt.oclgrind else (500, 20000)
    tris = random_soup(rng, n_tris)
    orig, dirs = soup_rays(rng, n_rays)
    tmax = rng.uniform(0.05, 1.0, n_rays).astype(np.float32)
    tmin = (tmax * rng.uniform(0, 0.5, n_rays)).astype(np.float32)
    dev = DeviceBVH.from_triangles(rt, tris)
    want = BruteForceBackend(tris).any_hit(orig, dirs, tmin, tmax)
    assert 0.02 < want.mean() < 0.9
    np.testing.assert_array_equal(dev.any_hit(orig, dirs, tmin, tmax), want)
    # Per-ray limits agree with the closest hit's.
    np.testing.assert_array_equal(dev.closest_hit(orig, dirs, tmin, tmax).hit, want)


def test_axis_parallel_and_box_grazing_rays(rt, rng):
    # Rays along the axes or in axis planes (zero and negative-zero direction components) start
    # exactly on planes of node boxes, where a naive slab test meets 0 * inf = NaN; a quarter of
    # the triangles lie in planes z = const, so some boxes are flat.
    n_tris, n_rays = (40, 240) if rt.oclgrind else (400, 12000)
    tris = random_soup(rng, n_tris)
    flat = rng.uniform(size=n_tris) < 0.25
    tris[flat, :, 2] = tris[flat, :1, 2]
    dev = DeviceBVH.from_triangles(rt, tris, leaf_size=1)
    nodes = dev.bvh.nodes
    assert np.any(nodes["bmin"][:, 2] == nodes["bmax"][:, 2]), "some boxes should be flat"
    axis = rng.integers(0, 3, n_rays)
    dirs = np.zeros((n_rays, 3), np.float32)
    dirs[np.arange(n_rays), axis] = rng.choice([-1.0, 1.0], n_rays)
    tilt = rng.uniform(size=n_rays) < 0.4            # one zero component instead of two
    dirs[tilt, (axis[tilt] + 1) % 3] = rng.uniform(-1, 1, tilt.sum())
    dirs[dirs == 0] = np.where(rng.uniform(size=(dirs == 0).sum()) < 0.5, 0.0, -0.0)
    orig = rng.uniform(-0.25, 1.25, (n_rays, 3)).astype(np.float32)
    # One zero-direction coordinate per ray is moved onto a box plane along that axis (only one,
    # so that no ray passes exactly through a vertex and the answer stays unique).
    on_plane = (axis + 2) % 3
    planes = np.concatenate([nodes["bmin"], nodes["bmax"]])
    rows = np.arange(n_rays)
    orig[rows, on_plane] = planes[rng.integers(0, len(planes), n_rays), on_plane]
    got = dev.closest_hit(orig, dirs)
    want = BruteForceBackend(tris).closest_hit(orig, dirs)
    assert want.hit.sum() > n_rays // 20
    assert not np.any(np.isnan(got.t)) and not np.any(np.isnan(got.u))
    assert_agree(got, want, tris, atol=1e-6, what="axis-parallel")
    np.testing.assert_array_equal(dev.any_hit(orig, dirs), want.hit)


@pytest.mark.parametrize("perm", [(0, 1, 2), (1, 2, 0), (2, 0, 1)])
@pytest.mark.parametrize("face", ["min", "max"])
@pytest.mark.parametrize("zero", [0.0, -0.0])
def test_ray_in_box_face_plane_hits_edge_in_that_face(rt, perm, face, zero):
    # The triangle's edge from (c, 0, 0) to (c, 1, 1) lies in its box's face x = c; a ray in that
    # plane (direction x component +-0, so 0 * inf = NaN in the slab test) crosses the edge at
    # t = 1.5, every step exact in float32. A slab test that lets NaN cull the box misses it.
    c, other = (0.0, 1.0) if face == "min" else (1.0, 0.0)
    tri = np.array([[c, 0, 0], [other, 0, 0], [c, 1, 1]], np.float32)
    far = random_soup(np.random.default_rng(5), 7) + np.float32([5, 0, 0])
    tris = np.concatenate([tri[None], far])[:, :, perm]
    orig = np.array([[c, 0.5, -1.0], [c, 0.5, 2.0]], np.float32)[:, perm]
    dirs = np.array([[zero, zero, 1.0], [zero, -zero, -1.0]], np.float32)[:, perm]
    dev = DeviceBVH.from_triangles(rt, tris, leaf_size=1)
    hits = dev.closest_hit(orig, dirs)
    np.testing.assert_array_equal(hits.tri, [0, 0])
    np.testing.assert_array_equal(hits.t, [1.5, 1.5])
    np.testing.assert_array_equal(dev.any_hit(orig, dirs), [True, True])
    np.testing.assert_array_equal(BruteForceBackend(tris).closest_hit(orig, dirs).tri, [0, 0])


def test_inverted_winding_hits_the_same(rt, rng):
    n = 100 if rt.oclgrind else 5000
    orig = (rng.normal(size=(n, 3)) * 3).astype(np.float32)
    dirs = (rng.normal(size=(n, 3)) * 0.3 - orig).astype(np.float32)
    outward = DeviceBVH.from_triangles(rt, small_sphere()).closest_hit(orig, dirs)
    inward = DeviceBVH.from_triangles(rt, small_sphere(inverted=True)).closest_hit(orig, dirs)
    assert outward.hit.mean() > 0.5
    np.testing.assert_array_equal(inward.tri, outward.tri)
    np.testing.assert_allclose(inward.t, outward.t, rtol=1e-5)


def test_small_mesh_matches_brute_force(rt, rng):
    tris = small_sphere(inverted=True)
    n = 150 if rt.oclgrind else 10000
    orig, dirs = box_rays(tris, n, rng)
    dev = DeviceBVH.from_triangles(rt, tris)
    brute = BruteForceBackend(tris)
    assert_agree(dev.closest_hit(orig, dirs), brute.closest_hit(orig, dirs), tris,
                 what="sphere box")
    so, sd, tmin = surface_rays(tris, n, rng)
    inward = -sd                                        # from the surface across the inside
    assert_agree(dev.closest_hit(so, inward, tmin), brute.closest_hit(so, inward, tmin),
                 tris, what="sphere surface")
    assert not dev.any_hit(so, sd, tmin).any(), "outward rays leave a convex mesh unoccluded"


@pytest.mark.parametrize("batch_size, local_size", [(37, 1), (1000, 8), (None, 16)])
def test_independent_of_batch_and_work_group_size(rt, rng, batch_size, local_size):
    tris = random_soup(rng, 100)
    orig, dirs = soup_rays(rng, 64 if rt.oclgrind else 3000)
    dev = DeviceBVH.from_triangles(rt, tris)
    whole = dev.closest_hit(orig, dirs)
    part = dev.closest_hit(orig, dirs, batch_size=batch_size, local_size=local_size)
    for f in ("t", "tri", "u", "v"):
        np.testing.assert_array_equal(getattr(part, f), getattr(whole, f))
    tmax = rng.uniform(0.1, 1.0, len(orig)).astype(np.float32)       # per-ray limits, batched
    np.testing.assert_array_equal(dev.any_hit(orig, dirs, 0, tmax, batch_size=batch_size),
                                  dev.any_hit(orig, dirs, 0, tmax))
    np.testing.assert_array_equal(dev.closest_hit(orig, dirs, 0, tmax, batch_size=batch_size).t,
                                  dev.closest_hit(orig, dirs, 0, tmax).t)


def test_empty_batch_and_empty_mesh(rt, rng):
    dev = DeviceBVH.from_triangles(rt, random_soup(rng, 10))
    empty = np.zeros((0, 3), np.float32)
    assert len(dev.closest_hit(empty, empty)) == 0 and dev.any_hit(empty, empty).shape == (0,)
    none = DeviceBVH.from_triangles(rt, np.zeros((0, 3, 3), np.float32))
    orig, dirs = soup_rays(rng, 5)
    assert not none.closest_hit(orig, dirs).hit.any() and not none.any_hit(orig, dirs).any()
    assert max_batch_rays(rt) >= 1


@pytest.mark.parametrize("orig, dirs, kw, match", [
    (np.zeros((2, 2)), np.ones((2, 3)), {}, "orig"),
    (np.zeros((2, 3)), np.ones((3, 3)), {}, "dirs has 3"),
    (np.zeros((2, 3)), np.zeros((2, 3)), {}, r"dirs\[0\] is the zero vector"),
    (np.zeros((2, 3)), np.ones((2, 3)), {"tmax": np.ones(3)}, "tmax"),
    (np.zeros((2, 3)), np.ones((2, 3)), {"tmin": np.nan}, "tmin"),
    (np.full((2, 3), np.nan), np.ones((2, 3)), {}, "orig holds NaN"),
])
def test_bad_rays_are_refused(rt, orig, dirs, kw, match):
    dev = DeviceBVH.from_triangles(rt, random_soup(np.random.default_rng(0), 4))
    with pytest.raises(ValueError, match=match):
        dev.closest_hit(orig, dirs, **kw)


# --- Agreement with Embree on scanned meshes (PoCL and other fast devices) -----------------------

def mesh_or_skip(name):
    path = MESHES / name
    if not path.is_file():
        pytest.skip(f"shared mesh {name} absent (expected in ../shared/data/meshes)")
    return load_triangles(path)


_BUILT = {}


def backends(rt, name):
    if name not in _BUILT:
        tris = mesh_or_skip(name)
        _BUILT[name] = (tris, build_bvh(tris), EmbreeBackend(tris))
    tris, bvh, embree = _BUILT[name]
    return tris, DeviceBVH(rt, bvh), embree


@pytest.mark.parametrize("name", ["horse.ply", "stanford-bunny.obj"])
@pytest.mark.parametrize("kind", ["box", "camera", "surface"])
def test_agrees_with_embree_on_scanned_meshes(rt, name, kind):
    if rt.oclgrind:
        pytest.skip("100k-triangle meshes are too slow on Oclgrind; see the small-mesh tests")
    rng = np.random.default_rng(7)
    tris, ours, embree = backends(rt, name)
    tmin = np.float32(0)
    if kind == "box":
        orig, dirs = box_rays(tris, 50000, rng)
    elif kind == "camera":
        orig, dirs = camera_rays(tris, 224, 224)
    else:
        orig, dirs, tmin = surface_rays(tris, 50000, rng)
    got, want = ours.closest_hit(orig, dirs, tmin), embree.closest_hit(orig, dirs, tmin)
    assert want.hit.mean() > 0.02
    n_bad = assert_agree(got, want, tris, max_fraction=1e-3, what=f"{name} {kind} closest hit")
    print(f"{name} {kind}: {n_bad} of {len(orig)} rays differ from Embree, "
          f"{want.hit.sum()} hits")
    # Occlusion within a finite distance: half the distance to Embree's hit, or a fixed length.
    tmax = np.where(want.hit, 0.5 * want.t, 0.05).astype(np.float32)
    tmax[::2] = np.where(want.hit[::2], 1.5 * want.t[::2], 0.05)
    occ, occ_want = ours.any_hit(orig, dirs, tmin, tmax), embree.any_hit(orig, dirs, tmin, tmax)
    n_occ = int((occ != occ_want).sum())
    assert n_occ <= len(orig) // 1000, f"{name} {kind} any hit: {n_occ} rays differ from Embree"


def test_horse_has_inverted_winding_and_is_still_hit(rt):
    if rt.oclgrind:
        pytest.skip("the horse is too large for Oclgrind; test_inverted_winding covers it")
    tris, ours, _ = backends(rt, "horse.ply")
    t = tris.astype(np.float64)
    volume = np.einsum("ij,ij->", t[:, 0], np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])) / 6
    assert volume < 0, "the shared horse is expected to have inverted winding"
    centre = 0.5 * (t.reshape(-1, 3).min(0) + t.reshape(-1, 3).max(0))
    # Rays from far away aimed at triangle centroids must hit (their front, which faces away).
    rng = np.random.default_rng(3)
    target = t[rng.integers(0, len(t), 2000)].mean(axis=1)
    away = (target - centre) / np.linalg.norm(target - centre, axis=1, keepdims=True)
    orig = centre + 1.0 * away                        # 1 unit out: the horse is 0.2 across
    hits = ours.closest_hit(orig.astype(np.float32), (target - orig).astype(np.float32))
    assert hits.hit.all()
    assert np.all(hits.t <= 1 + 1e-4)
