"""SDRC: the directional cells (hash, octahedral map, lookup kernel) against brute force and a
host reference, caps, the lobe samples against the MC kernel, the distance probes (one ray each),
a furnace through the estimator, convergence along the effort ladder, the chess board's
reflections of the pieces (the parallax bias of issue 4), a tiny memory cap, the hand-over to MC,
corners, no black pixels, determinism and bad input."""
import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest

from pyclrender.cache.sdrc import SDRC, rank_within
from pyclrender.cache.sdrc_handover import COST_PROBE_STRIDE, HANDOVER_MAX_FACTOR, handover_rays
from pyclrender.cache.sdrc_cells import (BLOCK, CellTable, bilinear_reference, block_of,
                                         cell_resolution, lookup_device, octahedral_cell,
                                         octahedral_position)
from pyclrender.cache.sdrc_lobe import (derived_seed, glossy_pixels, probe_directions,
                                        sample_lobes)
from pyclrender.core.brdf import material_albedo_numpy
from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import compute_gbuffer, glossy_mc, radiance_batch
from pyclrender.glossy.methods import get_method
from pyclrender.scene import load_scene
from pyclrender.scene import materials as M
from pyclrender.scene.builder import SceneBuilder
from pyclrender.scene.camera import Camera
from pyclrender.scene.shapes import cube, sphere

CACHE_ONLY = {"handover_pixels_per_record": 0.0, "min_cache_cells": 0}  # the cache on every material


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _filled_table(rt, rng, n_rec, n_samples, batches=3):
    """A table filled in several batches (as the waves do), with the samples kept for
    reference: (table, per-record resolution, records, directions, radiance)."""
    res = rng.integers(1, 60, n_rec).astype(np.int32)
    res[0] = 1  # one cell for the whole sphere
    table = CellTable(rt, 16)  # small: it must grow while filled
    recs, dirs, rads = [], [], []
    for _ in range(batches):
        r = rng.integers(0, n_rec - 1, n_samples)  # the last record stays empty
        d = unit(rng.normal(size=(n_samples, 3))).astype(np.float32)
        L = rng.uniform(0, 2, (n_samples, 3)).astype(np.float32)
        table.add(r, octahedral_cell(d, res[r]), L)
        recs.append(r), dirs.append(d), rads.append(L)
    return table, res, np.concatenate(recs), np.concatenate(dirs), np.concatenate(rads)


def test_cell_means_on_the_device_equal_a_host_reference(rt, rng):
    n_rec, n = (5, 40) if rt.oclgrind else (50, 3000)
    table, res, rec, d, L = _filled_table(rt, rng, n_rec, n)
    assert table.capacity >= table.used / 0.5 and table.samples == len(rec)
    hi, lo, sums, counts = table.download()
    np.testing.assert_array_equal(hi, table.key_hi)
    np.testing.assert_array_equal(lo, table.key_lo)
    np.testing.assert_array_equal(counts, table.count)
    np.testing.assert_allclose(sums, table.sum, rtol=1e-5, atol=1e-5)
    # reference: group the samples by (record, cell) with numpy, no hash table
    key = (rec.astype(np.int64) << 32) | octahedral_cell(d, res[rec]).astype(np.int64)
    uk, inv = np.unique(key, return_inverse=True)
    inv = inv.reshape(-1)
    want_n = np.bincount(inv)
    want_mean = np.stack([np.bincount(inv, L[:, c].astype(np.float64)) for c in range(3)], 1) \
        / want_n[:, None]
    assert table.cells == len(uk) == int((counts > 0).sum())
    blocks = np.unique((uk >> 32) << 32 | block_of(uk & 0xFFFFFFFF)[0].astype(np.int64))
    assert table.used == len(blocks) == int((hi != 0).sum())
    mean, cnt = table.mean(uk >> 32, uk & 0xFFFFFFFF)
    np.testing.assert_array_equal(cnt, want_n)
    np.testing.assert_allclose(mean, want_mean, rtol=1e-5, atol=1e-6)


def test_cell_lookup_kernel_equals_brute_force_nearest_cell_search(rt, rng):
    """For each query the kernel's cell is the octahedral cell the numpy mirror computes, and
    its slot is the one entry of the table holding (record, block of the cell), found by
    scanning every entry; absent cells and the empty record give count 0, absent blocks slot
    -1; any work-group size."""
    n_rec, n, n_q = (5, 40, 60) if rt.oclgrind else (50, 3000, 20000)
    table, res, rec, d, _ = _filled_table(rt, rng, n_rec, n)
    q_rec = rng.integers(0, n_rec, n_q).astype(np.int32)
    q_dir = unit(rng.normal(size=(n_q, 3))).astype(np.float32)
    q_rec[:10], q_dir[:10] = rec[:10], d[:10]  # stored directions: their cells exist
    cell, slot, mean, count, _, _ = lookup_device(table, res, q_rec, q_dir)
    host_cell = octahedral_cell(q_dir, res[q_rec])
    assert np.mean(cell == host_cell) > 0.999  # fp32 on both; at most rare boundary ties
    bkey, sub = block_of(cell)
    live = np.flatnonzero(table.key_hi)
    match = (table.key_hi[live][None] == (q_rec[:, None] + 1).astype(np.uint32)) & (
        table.key_lo[live][None] == bkey[:, None])
    in_table = match.any(axis=1)
    want = np.where(in_table, live[np.argmax(match, axis=1)], -1)
    np.testing.assert_array_equal(slot, want)
    found = in_table & (table.count[np.maximum(want, 0), sub] > 0)
    assert found[:10].all() and not in_table[q_rec == n_rec - 1].any()
    np.testing.assert_array_equal(count[found], table.count[slot[found], sub[found]])
    np.testing.assert_allclose(mean[found], table.sum[slot[found], sub[found]]
                               / table.count[slot[found], sub[found]][:, None],
                               rtol=1e-5, atol=1e-6)
    assert np.all(mean[~found] == 0) and np.all(count[~found] == 0)
    np.testing.assert_array_equal(lookup_device(table, res, q_rec, q_dir, local_size=1)[1], slot)
    assert len(lookup_device(table, res, q_rec[:0], q_dir[:0])[0]) == 0


def test_bilinear_lookup_kernel_equals_the_host_definition(rt, rng):
    """The shade kernel's record estimate (through sdrc_lookup): the samples of the 2 x 2 cells
    around a direction weighted by the bilinear hat, equals the numpy definition; queries sit
    next to stored directions, so that most have neighbours in other blocks and some cells of
    the four are empty."""
    n_rec, n, n_q = (5, 40, 60) if rt.oclgrind else (50, 3000, 20000)
    table, res, rec, d, _ = _filled_table(rt, rng, n_rec, n)
    pick = rng.integers(0, len(rec), n_q)
    q_rec = rec[pick].astype(np.int32)
    q_dir = unit(d[pick] + 0.05 * rng.normal(size=(n_q, 3))).astype(np.float32)
    want, want_ok = bilinear_reference(table, res, q_rec, q_dir)
    got, ok = lookup_device(table, res, q_rec, q_dir)[4:]
    assert np.mean(ok == want_ok) > 0.999 and want_ok.mean() > 0.5 and not want_ok.all()
    both = ok & want_ok
    close = np.all(np.abs(got[both] - want[both]) <= 1e-4 * np.maximum(want[both], 1), axis=1)
    assert close.mean() > 0.999  # fp32 floor() at cell-centre ties may pick another pair
    # the estimate lies between the means it blends, and a uniform table returns its value
    x, y = octahedral_position(q_dir, res[q_rec])
    crosses = ((np.floor(x - 0.5).astype(int) + 1) % BLOCK == 0) | \
        ((np.floor(y - 0.5).astype(int) + 1) % BLOCK == 0)
    assert crosses[both].any()  # some reads span two blocks
    flat = CellTable(rt, 16)
    flat.add(rec, octahedral_cell(d, res[rec]), np.full((len(rec), 3), 0.75, np.float32))
    got_flat, ok_flat = lookup_device(flat, res, q_rec, q_dir)[4:]
    np.testing.assert_allclose(got_flat[ok_flat], 0.75, rtol=1e-6)


def test_octahedral_cells_group_only_close_directions(rng):
    d = unit(rng.normal(size=(20000, 3)))
    res = cell_resolution(np.array([30.0]), 4, 1.0)[0]
    cells = octahedral_cell(d, res)
    _, inv = np.unique(cells, return_inverse=True)
    inv = inv.reshape(-1)
    first = np.zeros(inv.max() + 1, np.int64)
    first[inv[::-1]] = np.arange(len(d))[::-1]
    spread = np.arccos(np.clip(np.einsum("ij,ij->i", d, d[first[inv]]), -1, 1))
    width = 2 * np.sqrt(np.pi) / res  # about the angle a cell spans
    assert spread.max() < 2.5 * width  # the map stretches by at most about 2
    # sharper lobes and more cells a lobe give finer cells
    r = cell_resolution(np.array([10.0, 100.0, 1000.0]), 4, 1.0)
    assert r[0] < r[1] < r[2] and cell_resolution(np.array([100.0]), 16, 1.0)[0] > r[1]


def test_ranks_within_groups():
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
    r = SDRC(**CACHE_ONLY).estimate(ds, g, 0.5 if rt.oclgrind else 4, seed=2)
    sd = r.image.reshape(-1, 3)
    assert np.all(np.isfinite(sd)) and sd.min() >= 0
    assert r.parameters["traced"]["miss"] > 0 and "mc" not in r.parameters["traced"]
    if rt.oclgrind:
        return
    # the cache answered nearly every direction (few traced from the pixel itself)
    assert r.parameters["traced"]["fallback"] < 0.01 * on.sum() * SDRC().samples_per_pixel(4)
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
        r = SDRC(**CACHE_ONLY).estimate(ds, g, effort, seed=3)
        errs.append(relmse(r.image, ref, mask))
        results.append(r)
        img = r.image.reshape(-1, 3)
        assert np.all(np.isfinite(img)) and img.min() >= 0
        # against MC that traces as many paths a glossy pixel as the cache did
        paths = sum(v for k, v in r.parameters["traced"].items() if k != "probe")
        n_mc = max(1, int(np.ceil(paths / glossy_pixels(scene.material_records(), g).sum())))
        assert black_pixels(img, ref, mask, bright_ok=effort < 2) <= black_pixels(
            glossy_mc(ds, g, n_mc, seed=3).image, ref, mask) + 1
    assert errs[1] < 0.7 * errs[0] and errs[2] < 0.7 * errs[1], errs
    assert results[2].samples_per_record > 2 * results[0].samples_per_record
    assert results[2].rays > results[0].rays and results[0].records > 0
    p = results[1].parameters
    assert set(p["materials"]) == {m.name for m in scene.materials if m.lobe != "none"}
    assert p["materials"]["phong-1000"]["sigma_f"] < p["materials"]["phong-10"]["sigma_f"]
    tol = [p["materials"][f"phong-{n}"]["cell_width_rad"] for n in (10, 100, 1000)]
    assert tol[0] > tol[1] > tol[2] > 0  # sharper lobes, finer cells
    m, n, k = SDRC().schedule(8)
    assert n > m and k > 1  # many directions a pixel, several samples a cell
    assert [SDRC().schedule(e) for e in (0.5, 2, 8)] == sorted(
        SDRC().schedule(e) for e in (0.5, 2, 8))


def test_stratified_directions_beat_independent_ones_at_the_same_effort(rt):
    """With the nearest-cell reconstruction a pixel integrates the cache's piecewise-constant
    cell means over its lobe: its N directions on a shifted lattice (the default) leave far
    less error than N independent draws of the same cache (same seed, so the same records and
    cells). (The bilinear reconstruction is smoother, which narrows the gap.)"""
    if rt.oclgrind:
        pytest.skip("two cached estimates at 128 px; too slow on Oclgrind")
    scene, ds, g, ref = ladder_reference(rt)
    mask = ref.mean(1) > 1e-4
    err = {s: relmse(SDRC(stratified_directions=s, reconstruction="nearest", **CACHE_ONLY)
                     .estimate(ds, g, 2, seed=3).image, ref, mask) for s in (True, False)}
    assert err[True] < 0.8 * err[False], err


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
    r = SDRC(**CACHE_ONLY).estimate(ds, g, 8, seed=1)
    # probes at depth 0: one ray each, for their hit distance
    assert r.parameters["traced"]["probe"] > 0
    assert r.parameters["rays_by_purpose"]["probe"] == r.parameters["traced"]["probe"]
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
    free = SDRC(**CACHE_ONLY).estimate(ds, g, 2, seed=4)
    capped = SDRC(max_samples_per_record=2, max_total_samples=200, **CACHE_ONLY).estimate(
        ds, g, 2, seed=4)
    assert capped.parameters["stored_samples"] <= 200 < free.parameters["stored_samples"]
    img = capped.image.reshape(-1, 3)
    assert np.all(np.isfinite(img)) and img.min() >= 0
    assert black_pixels(img, ref, mask, False) <= black_pixels(free.image, ref, mask) + 1
    # the cache holds fewer samples, so it reuses less and traces the rest from the pixels
    assert capped.hit_rate < free.hit_rate
    assert capped.parameters["traced"]["fallback"] > free.parameters["traced"]["fallback"]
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
    opts = CACHE_ONLY if method == "sdrc" else {}
    got = get_method(method, **opts).estimate(ds, g, 4, seed=9).image.reshape(-1, 3)[crop]
    low = 0.10 if method == "sdrc" else 0.20
    assert np.all(got.mean(0) < 1.10 * ref.mean(0)), (got.mean(0), ref.mean(0))
    assert np.all(got.mean(0) > (1 - low) * ref.mean(0)), (got.mean(0), ref.mean(0))
    assert np.all(got.max(1) > 0)


@pytest.mark.slow
def test_sdrc_is_deterministic_on_every_device(rt, monkeypatch):
    """Same seed, same image; and the image does not depend on where keys land in the hash
    table (a table that starts tiny and grows while waves run gives the same result)."""
    from pyclrender.cache import sdrc as sdrc_module
    size = (8, 4) if rt.oclgrind else (24, 12)
    scene = load_scene("gloss-ladder").with_resolution(*size)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    assert glossy_pixels(scene.material_records(), g).sum() >= 2
    m = SDRC(**CACHE_ONLY)
    a, b = m.estimate(ds, g, 0.5, seed=1), m.estimate(ds, g, 0.5, seed=1)
    np.testing.assert_array_equal(a.image, b.image)
    assert a.rays == b.rays and a.records == b.records and a.parameters["cells"] > 0
    monkeypatch.setattr(sdrc_module, "INITIAL_TABLE_SLOTS", 16)
    np.testing.assert_array_equal(m.estimate(ds, g, 0.5, seed=1).image, a.image)
    if not rt.oclgrind:
        assert not np.array_equal(a.image, m.estimate(ds, g, 0.5, seed=2).image)


def test_shading_with_the_request_kernels_slots_equals_searching_them_again(rt, monkeypatch):
    """sdrc_shade takes the lobe samples and table slots that sdrc_request found before the
    wave's fill; the image must be bit-identical to searching every (direction, record) pair
    in the filled table, with a table that grows during the waves (slots rebuilt) or not."""
    if rt.oclgrind:
        pytest.skip("four estimates are too slow on Oclgrind; "
                    "test_sdrc_is_deterministic_on_every_device runs these kernels there")
    from pyclrender.cache import sdrc as sdrc_module
    from pyclrender.cache import sdrc_waves
    scene = load_scene("gloss-ladder").with_resolution(32, 16)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    m = SDRC(**CACHE_ONLY)
    for slots in (1 << 14, 16):
        monkeypatch.setattr(sdrc_module, "INITIAL_TABLE_SLOTS", slots)
        monkeypatch.setattr(sdrc_waves, "REUSE_REQUEST_SLOTS", True)
        a = m.estimate(ds, g, 0.5, seed=3)
        monkeypatch.setattr(sdrc_waves, "REUSE_REQUEST_SLOTS", False)
        b = m.estimate(ds, g, 0.5, seed=3)
        assert a.parameters["lookups"] > 0 and a.parameters["cells"] > 0
        np.testing.assert_array_equal(a.image, b.image)
        assert a.rays == b.rays and a.hit_rate == b.hit_rate


@pytest.mark.parametrize("time_share", [True, False], ids=["time-shared", "fixed"])
def test_sharp_lobes_are_handed_over_to_mc(rt, time_share):
    """At 256 px the records of sharp lobes serve about one pixel each: those materials go to
    MC, the broad ones stay cached. The handed-over pixels get mc_rays_per_effort * effort rays
    (fixed), or the rays that the cache's measured time buys them (time-shared: MC's first
    batch extended by the same paths' streams, a second lattice of directions), and their image
    is MC's with that many rays (stratified, as the MC method)."""
    if rt.oclgrind:
        pytest.skip("too slow on Oclgrind")
    scene = load_scene("gloss-ladder").with_resolution(256, 128)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    # fixed: the registered bench baseline "sdrc-fixed" (64 rays an effort)
    m = get_method("sdrc" if time_share else "sdrc-fixed", handover_pixels_per_record=3)
    assert m.handover_time_share is time_share
    r = m.estimate(ds, g, 1, seed=1)
    mats = r.parameters["materials"]
    assert mats["phong-1000"]["handed_to_mc"] and not mats["phong-10"]["handed_to_mc"]
    n_mc, h = r.parameters["mc_rays_per_point"], r.parameters["handover"]
    floor = 16 if time_share else 64
    assert h["floor_rays"] == floor and h["rays"] == n_mc and h["cached_pixels"] > 0
    lobed = glossy_pixels(scene.material_records(), g)
    handed = np.isin(g.material, [scene.material_index(n) for n, p in mats.items()
                                  if p["handed_to_mc"]]) & lobed
    ratio = h["cached_over_handed_path_rays"]
    if time_share:
        # MC's cost on the cached pixels: the handed-over pixels' cost scaled by the ratio of
        # rays a path, from one MC ray at every COST_PROBE_STRIDE-th cached pixel
        cached_px = np.flatnonzero(lobed & ~handed)[::COST_PROBE_STRIDE]
        probe = dataclasses.replace(g, material=np.where(
            np.isin(np.arange(g.n), cached_px), g.material, -1).astype(np.int32))
        first = dataclasses.replace(g, material=np.where(handed, g.material, -1)
                                    .astype(np.int32))
        want = (glossy_mc(ds, probe, 1, seed=derived_seed(1, 8)).rays / len(cached_px)) / (
            glossy_mc(ds, first, floor, seed=derived_seed(1, 7), stratified=True).rays
            / (floor * handed.sum()))
        assert ratio == pytest.approx(want, rel=1e-5) and 0.25 < ratio < 4 and ratio != 1
        assert n_mc == handover_rays(floor, h["cache_s"], h["mc_seconds_per_pixel_ray"] * ratio,
                                     h["cached_pixels"])
    else:
        assert n_mc == floor and ratio == 1.0
    assert h["handed_pixels"] == int(handed.sum())
    assert r.parameters["traced"]["mc"] == n_mc * int(handed.sum())
    img = r.image.reshape(-1, 3)
    assert np.all(np.isfinite(img)) and np.all(img[handed].max(1) >= 0)
    masked = dataclasses.replace(g, material=np.where(handed, g.material, -1).astype(np.int32))
    mc = glossy_mc(ds, masked, floor, seed=derived_seed(1, 7), stratified=True).image
    if n_mc > floor:
        more = glossy_mc(ds, masked, n_mc - floor, seed=derived_seed(1, 7), sample0=floor,
                         stratified=True).image
        mc = (floor * mc + (n_mc - floor) * more) / n_mc
    mc = mc.reshape(-1, 3)
    np.testing.assert_allclose(img[handed], mc[handed], rtol=1e-5, atol=1e-7)


def test_below_min_cache_cells_every_glossy_pixel_is_plain_mc(rt):
    """An effort whose lobes get fewer than min_cache_cells cells caches nothing and runs no
    pilot: the image is MC's with uncached_mc_rays_per_effort * effort rays (same derived
    seed), reproducible; at the threshold the cache is used again."""
    scene = load_scene("gloss-ladder").with_resolution(32, 16)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    m = SDRC(handover_pixels_per_record=0)  # would cache every material, were M large enough
    effort = 0.5  # M = round(4 * 0.5) = 2 < 4
    assert m.resolution(effort) < m.min_cache_cells
    r = m.estimate(ds, g, effort, seed=2)
    p = r.parameters
    assert p["cache_off_below_min_cells"] and r.records == 0 and p["lookups"] == 0
    assert p["traced"]["probe"] == p["traced"]["seed"] == 0  # no pilot, no records
    assert all(x["handed_to_mc"] for x in p["materials"].values())
    n = round(m.uncached_mc_rays_per_effort * effort)
    assert p["mc_rays_per_point"] == p["handover"]["rays"] == n == 32
    lobed = glossy_pixels(scene.material_records(), g)
    assert p["handover"]["cached_pixels"] == 0 and p["handover"]["handed_pixels"] == lobed.sum()
    mc = glossy_mc(ds, g, n, seed=derived_seed(2, 7), stratified=True).image.reshape(-1, 3)
    img = r.image.reshape(-1, 3)
    np.testing.assert_allclose(img[lobed], mc[lobed], rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(m.estimate(ds, g, effort, seed=2).image, r.image)
    if not rt.oclgrind:  # a cached run: slow on the simulator
        on = SDRC(handover_pixels_per_record=0, min_cache_cells=2).estimate(ds, g, effort, seed=2)
        assert not on.parameters["cache_off_below_min_cells"] and on.records > 0


def test_handover_rays_give_the_run_mcs_time_at_that_many_rays():
    """n = cache_s / (c cached): then cache_s + c handed n = c (cached + handed) n, MC's time
    with n rays on every glossy pixel; clamped to [floor, HANDOVER_MAX_FACTOR floor]."""
    c, cached, handed = 2e-6, 1000, 3000
    n = handover_rays(8, 0.2, c, cached)
    assert n == 100
    assert 0.2 + c * handed * n == pytest.approx(c * (cached + handed) * n)
    assert handover_rays(8, 0.001, c, cached) == 8           # a cheap cache: the floor
    assert handover_rays(8, 100.0, c, cached) == 8 * HANDOVER_MAX_FACTOR
    assert handover_rays(8, 0.2, c, 0) == 8                  # nothing cached: the floor


@pytest.mark.parametrize("effort", [0, -1, float("nan"), float("inf"), 1e9])
def test_bad_effort_is_a_clear_error(effort):
    with pytest.raises(ValueError, match="effort"):
        SDRC().samples_per_pixel(effort)


@pytest.mark.parametrize("option", [{"tolerance": 0}, {"waves": 0}, {"waves": 1.5},
                                    {"max_samples_per_record": 0}, {"radius_scale": -1},
                                    {"r_min_px": 5, "r_max_px": 2},
                                    {"probe_rays": -1}, {"probe_rays": 2.5},
                                    {"probe_widening": 0}, {"samples_per_cell": 0},
                                    {"cells_per_effort": -1}, {"oversampling": 0},
                                    {"handover_pixels_per_record": -1},
                                    {"mc_rays_per_effort": 0}, {"splits": 0},
                                    {"handover_time_share": "yes"}, {"cache_time_share": 0},
                                    {"min_cache_cells": -1}, {"min_cache_cells": 2.5},
                                    {"uncached_mc_rays_per_effort": 0},
                                    {"light_samples": 1.5}])
def test_bad_options_are_clear_errors(option):
    with pytest.raises(ValueError, match=list(option)[0]):
        SDRC(**option)._check()
