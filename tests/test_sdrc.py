"""SDRC: L-tree lookups against brute force, caps, the lobe samples against the MC kernel, the
distance probes, a furnace through the estimator, convergence along the effort ladder, the chess
board's reflections of the pieces (the parallax bias of issue 4), a tiny memory cap, corners, no
black pixels, determinism and bad input."""
from types import SimpleNamespace

import numpy as np
import pytest

from pyclrender.cache.sdrc import SDRC, expand_pairs, rank_within
from pyclrender.cache.sdrc_lobe import glossy_pixels, probe_directions, sample_lobes
from pyclrender.cache.sdrc_ltree import (LTreeStore, chord_to_angle, nearest_device,
                                         nearest_kdtree, octahedral_cells)
from pyclrender.core.brdf import material_albedo_numpy
from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import compute_gbuffer, glossy_mc, radiance_batch
from pyclrender.glossy.methods import get_method
from pyclrender.scene import load_scene
from pyclrender.scene import materials as M
from pyclrender.scene.builder import SceneBuilder
from pyclrender.scene.camera import Camera
from pyclrender.scene.shapes import cube, sphere


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def test_ltree_lookups_equal_brute_force_nearest_direction(rng):
    n_rec = 7
    store = LTreeStore(n_rec + 1)  # the last record stays empty
    for _ in range(3):  # several insertions, as the waves do
        rec = rng.integers(0, n_rec, 400)
        store.insert(rec, unit(rng.normal(size=(400, 3))), rng.uniform(size=(400, 3)),
                     rng.uniform(1, 2, 400))
    q_rec = rng.integers(0, n_rec + 1, 2000)
    q_dir = unit(rng.normal(size=(2000, 3)))
    q_dir[:50] = store.direction[store.record == q_rec[0]][0]  # exact hits
    q_rec[:50] = q_rec[0]
    idx, ang = store.nearest(q_rec, q_dir)
    cos = q_dir @ store.direction.T
    cos[store.record[None, :] != q_rec[:, None]] = -np.inf
    want = np.argmax(cos, axis=1)
    has = q_rec < n_rec
    np.testing.assert_array_equal(idx[has], want[has])
    np.testing.assert_allclose(ang[has], np.arccos(np.clip(cos[has, want[has]], -1, 1)),
                               atol=2e-6)
    assert np.all(idx[~has] == -1) and np.all(np.isinf(ang[~has]))
    assert np.all(ang[:50] < 1e-6)
    assert chord_to_angle(2.0) == pytest.approx(np.pi)


def test_ltree_nearest_kernel_equals_brute_force_on_every_device(rt, rng):
    n_rec, n_q = (6, 150) if rt.oclgrind else (40, 20000)
    counts = rng.integers(0, 40, n_rec)
    counts[1] = 0  # an empty record
    rec = np.repeat(np.arange(n_rec), counts)
    dirs = unit(rng.normal(size=(len(rec), 3))).astype(np.float32)
    offset = np.concatenate([[0], np.cumsum(counts)])
    q_rec = rng.integers(0, n_rec, n_q)
    q_dir = unit(rng.normal(size=(n_q, 3))).astype(np.float32)
    idx, ang = nearest_device(rt, offset, dirs, q_rec, q_dir)
    d64 = dirs.astype(np.float64)
    chord2 = ((q_dir.astype(np.float64)[:, None] - d64[None]) ** 2).sum(-1)
    chord2[rec[None, :] != q_rec[:, None]] = np.inf
    want = np.argmin(chord2, axis=1)
    has = counts[q_rec] > 0
    assert np.all(idx[~has] == -1) and np.all(np.isinf(ang[~has]))
    got_c2 = chord2[np.flatnonzero(has), idx[has]]
    best_c2 = chord2[np.flatnonzero(has), want[has]]
    np.testing.assert_allclose(got_c2, best_c2, atol=2e-6)  # fp32: equal up to near ties
    assert np.mean(idx[has] == want[has]) > 0.999
    np.testing.assert_allclose(ang[has], chord_to_angle(np.sqrt(best_c2)), atol=2e-3)
    # the same on the host kd-tree, any work-group size, and an empty batch is a no-op
    h_idx, _ = nearest_kdtree(rec, dirs, q_rec, q_dir)
    assert np.mean(h_idx == idx) > 0.999
    np.testing.assert_array_equal(nearest_device(rt, offset, dirs, q_rec, q_dir, 1)[0], idx)
    assert len(nearest_device(rt, offset, dirs, q_rec[:0], q_dir[:0])[0]) == 0


def test_ltree_caps_are_kept_in_order():
    store = LTreeStore(3, max_per_record=2, max_total=5)
    d = unit(np.ones((6, 3)))
    kept = store.insert([0, 0, 0, 1, 2, 1], d, np.ones((6, 3)), np.ones(6))
    np.testing.assert_array_equal(kept, [True, True, False, True, True, True])
    kept = store.insert([2, 2, 1], d[:3], np.ones((3, 3)), np.ones(3))
    assert store.size == 5 and not kept.any()
    np.testing.assert_array_equal(store.count, [2, 2, 1])


def test_octahedral_cells_group_only_close_directions(rng):
    d = unit(rng.normal(size=(20000, 3)))
    alpha = np.full(len(d), 0.1)
    cells = octahedral_cells(d, alpha)
    _, inv = np.unique(cells, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    first = np.zeros(inv.max() + 1, np.int64)
    first[inv[::-1]] = np.arange(len(d))[::-1]
    spread = np.arccos(np.clip(np.einsum("ij,ij->i", d, d[first[inv]]), -1, 1))
    assert spread.max() < 2.5 * 0.1  # a cell spans about alpha (the map stretches by <= ~2)
    assert np.array_equal(octahedral_cells(d[:10], alpha[:10]), cells[:10])


def test_expand_pairs_and_ranks():
    pair, row = expand_pairs(np.array([1, 0, 1]), np.array([0, 2]), np.array([2, 3]))
    np.testing.assert_array_equal(pair, [0, 0, 0, 1, 1, 2, 2, 2])
    np.testing.assert_array_equal(row, [2, 3, 4, 0, 1, 2, 3, 4])
    np.testing.assert_array_equal(rank_within(np.array([3, 1, 3, 3, 1])), [0, 0, 1, 2, 1])


def test_lobe_samples_with_radiance_batch_reproduce_the_mc_kernel(rt):
    """The numpy lobe sampling SDRC shades with, traced from the pixels, is the MC estimator."""
    if rt.oclgrind:
        pytest.skip("statistics need many samples; the kernels run on Oclgrind elsewhere")
    scene = load_scene("gloss-ladder").with_resolution(24, 12)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    recs = scene.material_records()
    px = np.flatnonzero(glossy_pixels(recs, g))
    n = 256
    s = sample_lobes(recs, g, px, n, seed=3)
    L, _, _ = radiance_batch(ds, g.position[s.pixel], g.geometric_normal[s.pixel], s.direction,
                             s.pixel, s.slot, seed=4)
    ours = np.zeros((g.n, 3))
    np.add.at(ours, s.pixel, s.weight * L / n)
    mc = glossy_mc(ds, g, 1024, seed=5).image.reshape(-1, 3)
    a, b = ours[px].sum(0), mc[px].sum(0)
    assert np.all(np.abs(a - b) < 0.03 * b), (a, b)


def furnace_box(material, size=16, albedo=0.5, emission=0.5):
    """A glossy ball of radius 0.15 in a closed box whose walls all emit ``emission`` and are
    Lambertian with ``albedo``: incoming indirect radiance is albedo Le / (1 - albedo) from every
    direction (up to the ball's own small share of the walls' view)."""
    b = SceneBuilder("furnace-box")
    b.add_material(M.lambert("wall", albedo))
    b.add_material(material)
    v, t, _ = cube()
    b.add_mesh("box", v, t[:, ::-1], "wall", emission=emission)
    v, t, n = sphere((0.0, 0.0, 0.0), 0.15, 3)
    b.add_mesh("ball", v, t, material.name, normals=n)
    b.camera = Camera(eye=(0.2, 0.3, 0.8), target=(0, 0, 0), fov=24, width=size, height=size)
    return b.build()


def furnace_expectation(scene, material, g, albedo=0.5, emission=0.5):
    on = g.material == scene.material_index(material.name)
    cos = np.clip(np.einsum("ij,ij->i", g.shading_normal, g.wo), 0, 1)
    table_t = np.linspace(0.0, 1.55, 24)
    table = np.array([material_albedo_numpy(material.to_record(), t)[0] for t in table_t])
    return on, np.interp(np.arccos(cos), table_t, table) * albedo * emission / (1 - albedo)


def test_probe_directions_follow_the_widened_phong_lobe_about_the_mirror_direction():
    """The probes are stratified samples of cos^e about the view's mirror direction, whose mean
    cosine to the axis is (e + 1) / (e + 2) (analytic)."""
    n = 6
    wo = unit(np.array([[0.3, 0.2, 1.0]] * n))
    nrm = np.tile([0.0, 0.0, 1.0], (n, 1))
    g = SimpleNamespace(shading_normal=nrm, wo=wo)
    expo = np.array([1.0, 1.0, 5.0, 5.0, 40.0, 40.0])
    d = probe_directions(g, np.arange(n), expo, 1024)
    assert d.shape == (n, 1024, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=2), 1.0, atol=1e-12)
    axis = 2 * wo[:, 2:3] * nrm - wo
    cos = np.einsum("pnj,pj->pn", d, axis)
    np.testing.assert_allclose(cos.mean(1), (expo + 1) / (expo + 2), atol=3e-3)


FURNACE_BALLS = [M.phong("phong-30", 1.0, 30), M.ward("ward-0.1", 0.8, 0.1)]


@pytest.mark.parametrize("material", FURNACE_BALLS, ids=lambda m: m.name)
def test_furnace_through_sdrc_and_mc(rt, material):
    if rt.oclgrind and material.name != "phong-30":
        pytest.skip("one furnace case on Oclgrind")
    size = 3 if rt.oclgrind else 20
    scene = furnace_box(material, size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    on, want = furnace_expectation(scene, material, g)
    sd = SDRC().estimate(ds, g, 0.5 if rt.oclgrind else 4, seed=2).image.reshape(-1, 3)
    assert np.all(np.isfinite(sd)) and sd.min() >= 0
    if rt.oclgrind:
        return
    # the paper's policy (a miss traced in every record) through the same furnace
    sd_all = SDRC(miss_policy="all").estimate(ds, g, 4, seed=2).image.reshape(-1, 3)
    assert sd_all[on, 0].mean() == pytest.approx(want[on].mean(), rel=0.03)
    mc = glossy_mc(ds, g, 256, seed=1).image.reshape(-1, 3)
    assert on.sum() > 100
    # MC first: the box is a furnace to within the ball's share of the walls' view (< 2%)
    assert mc[on, 0].mean() == pytest.approx(want[on].mean(), rel=0.02)
    assert sd[on, 0].mean() == pytest.approx(want[on].mean(), rel=0.03)
    assert np.all(sd[~on] == 0)


def ladder_reference(rt, w=32, h=16):
    scene = load_scene("gloss-ladder").with_resolution(w, h)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    ref = np.mean([glossy_mc(ds, g, 1024, seed=50 + s).image for s in range(2)], axis=0)
    return scene, ds, g, ref.reshape(-1, 3)


def relmse(img, ref, mask):
    img = img.reshape(-1, 3)
    return float(np.mean(((img - ref) ** 2).mean(1)[mask] / (ref.mean(1)[mask] ** 2 + 1e-2)))


def black_pixels(img, ref, mask, bright_ok: bool = True) -> int:
    """Pixels left black where the reference is not. In dark regions (shadowed undersides) a
    few samples may all find no light, so the count is for comparison with MC at the same
    samples per pixel; with ``bright_ok=False`` none may be black in the brighter half."""
    img = img.reshape(-1, 3)
    black = mask & (img.max(1) <= 0)
    if not bright_ok:
        assert not np.any(black & (ref.mean(1) > np.median(ref.mean(1)[mask]))), \
            "a pixel is black where the reference is bright"
    return int(black.sum())


def test_sdrc_converges_along_the_effort_ladder_and_never_leaves_black_pixels(rt):
    if rt.oclgrind:
        pytest.skip("convergence needs many rays; too slow on Oclgrind")
    scene, ds, g, ref = ladder_reference(rt)
    mask = ref.mean(1) > 1e-4
    errs, results = [], []
    for effort in (0.5, 2, 8):
        r = SDRC().estimate(ds, g, effort, seed=3)
        errs.append(relmse(r.image, ref, mask))
        results.append(r)
        img = r.image.reshape(-1, 3)
        assert np.all(np.isfinite(img)) and img.min() >= 0
        assert black_pixels(img, ref, mask, bright_ok=effort < 2) <= black_pixels(
            glossy_mc(ds, g, SDRC().samples_per_pixel(effort), seed=3).image, ref, mask) + 1
    assert errs[1] < 0.7 * errs[0] and errs[2] < 0.7 * errs[1], errs
    assert results[2].samples_per_record > 2 * results[0].samples_per_record
    assert results[2].rays > results[0].rays and results[0].records > 0
    p = results[1].parameters
    assert set(p["materials"]) == {m.name for m in scene.materials if m.lobe != "none"}
    assert p["materials"]["phong-1000"]["sigma_f"] < p["materials"]["phong-10"]["sigma_f"]
    tol = [p["materials"][f"phong-{n}"]["median_tolerance_rad"] for n in (10, 100, 1000)]
    assert tol[0] > tol[1] > tol[2] > 0  # sharper lobes, tighter tolerances


def test_sdrc_reflections_of_the_chess_pieces_in_the_board_are_not_darkened(rt):
    """Issue 4: a record on the board whose narrow lobe missed every piece had d = inf, so the
    largest radius, and lent its black sky to neighbours whose lobes hit a piece; the board's
    glossy term came out 0.47-0.67 of the reference at effort 2 and 8 whatever the seed (a
    bias, flat along the effort ladder). With the nearest seed or probe hit setting the radius
    it is within 0.85-1.16 (seeds 1-3 measured 0.98-1.04 at effort 8)."""
    if rt.oclgrind:
        pytest.skip("needs a converged reference; too slow on Oclgrind")
    scene = load_scene("chess").with_resolution(40, 30)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    ref = np.mean([glossy_mc(ds, g, 1024, seed=60 + s).image for s in range(2)], axis=0)
    names = [m.name for m in scene.materials]
    board = np.isin(g.material, [names.index("board-light"), names.index("board-dark")])
    assert board.sum() > 200
    want = ref.reshape(-1, 3)[board].mean()
    r = SDRC().estimate(ds, g, 8, seed=1)
    assert r.parameters["traced"]["probe"] > 0
    got = r.image.reshape(-1, 3)[board].mean()
    assert 0.85 < got / want < 1.15, got / want
    # MC at the same samples per pixel passes the same bound: the bound is not below the noise
    mc = glossy_mc(ds, g, SDRC().samples_per_pixel(8), seed=1).image.reshape(-1, 3)[board]
    assert 0.85 < mc.mean() / want < 1.15


def test_sdrc_under_a_tiny_memory_cap_still_renders_correctly(rt):
    if rt.oclgrind:
        pytest.skip("too slow on Oclgrind")
    _, ds, g, ref = ladder_reference(rt)
    mask = ref.mean(1) > 1e-4
    free = SDRC().estimate(ds, g, 2, seed=4)
    capped = SDRC(max_samples_per_record=2, max_total_samples=200).estimate(ds, g, 2, seed=4)
    assert capped.parameters["stored_samples"] <= 200 < free.parameters["stored_samples"]
    img = capped.image.reshape(-1, 3)
    assert np.all(np.isfinite(img)) and img.min() >= 0
    assert black_pixels(img, ref, mask, False) <= black_pixels(free.image, ref, mask) + 1
    # the cache holds fewer samples, so it traces more and reuses less, but stays as accurate
    assert capped.hit_rate < free.hit_rate and capped.rays > free.rays
    assert relmse(img, ref, mask) < 1.5 * relmse(free.image, ref, mask) + 0.01


@pytest.mark.parametrize("method", ["sdrc", "shrc"])
def test_caching_near_corners_leaks_no_more_than_the_stated_bound(rt, method):
    """Glossy pixels within 0.2 of the floor in cornell-glossy (the Phong sphere and the GGX
    box touch it; SHRC caches the box and hands the Phong-120 sphere to MC): the cached
    estimate's crop mean exceeds MC's by at most 10% (light leaking through the contact would
    raise it) and no crop pixel is black. Bias the other way is bounded too: 10% for SDRC,
    20% for SHRC, whose order-7 records of the box measured 14% darker there."""
    if rt.oclgrind:
        pytest.skip("too slow on Oclgrind")
    scene = load_scene("cornell-glossy").with_resolution(40, 40)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    crop = glossy_pixels(scene.material_records(), g) & (g.position[:, 1] < -0.8)
    assert crop.sum() > 30
    ref = glossy_mc(ds, g, 1024, seed=8).image.reshape(-1, 3)[crop]
    got = get_method(method).estimate(ds, g, 4, seed=9).image.reshape(-1, 3)[crop]
    low = 0.10 if method == "sdrc" else 0.20
    assert np.all(got.mean(0) < 1.10 * ref.mean(0)), (got.mean(0), ref.mean(0))
    assert np.all(got.mean(0) > (1 - low) * ref.mean(0)), (got.mean(0), ref.mean(0))
    assert np.all(got.max(1) > 0)


@pytest.mark.slow
def test_sdrc_is_deterministic_on_every_device(rt):
    size = (8, 4) if rt.oclgrind else (24, 12)
    scene = load_scene("gloss-ladder").with_resolution(*size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    assert glossy_pixels(scene.material_records(), g).sum() >= 2
    m = get_method("sdrc")
    a, b = m.estimate(ds, g, 0.5, seed=1), m.estimate(ds, g, 0.5, seed=1)
    np.testing.assert_array_equal(a.image, b.image)
    assert a.rays == b.rays and a.records == b.records
    host = SDRC(lookup="host").estimate(ds, g, 0.5, seed=1)
    np.testing.assert_allclose(host.image, a.image, rtol=1e-5, atol=1e-7)
    if not rt.oclgrind:
        assert not np.array_equal(a.image, m.estimate(ds, g, 0.5, seed=2).image)


@pytest.mark.parametrize("effort", [0, -1, float("nan"), float("inf"), 1e9])
def test_bad_effort_is_a_clear_error(effort):
    with pytest.raises(ValueError, match="effort"):
        SDRC().samples_per_pixel(effort)


@pytest.mark.parametrize("option", [{"tolerance": 0}, {"waves": 0}, {"waves": 1.5},
                                    {"max_samples_per_record": 0}, {"radius_scale": -1},
                                    {"r_min_px": 5, "r_max_px": 2}, {"miss_policy": "some"},
                                    {"probe_rays": -1}, {"probe_rays": 2.5},
                                    {"probe_widening": 0},
                                    {"lookup": "gpu"}])
def test_bad_options_are_clear_errors(option):
    with pytest.raises(ValueError, match=list(option)[0]):
        SDRC(**option)._check()
