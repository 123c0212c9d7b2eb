"""``bench glossy``: the harness's files and figures, its reference cache, calibration, crops and
command line."""
import argparse
import csv
import json
import math
import warnings

import numpy as np
import pytest
from PIL import Image

from pyclrender.benchmarks import glossy_reference as gref
from pyclrender.benchmarks.glossy import (COLUMNS, MATERIAL_COLUMNS, PLANNED_METHODS, CostModel,
                                          bench_glossy, calibrate, check_budgets, split_methods)
from pyclrender.benchmarks.glossy_charts import glossiest_window, plot_error_vs_time
from pyclrender.cli import UsageError, add_device_option
from pyclrender.cli.bench_glossy import add_parser
from pyclrender.device import all_devices, is_pocl
from pyclrender.imageio import read_exr
from pyclrender.integrators.device_scene import DeviceScene
from pyclrender.integrators.glossy import compute_gbuffer
from pyclrender.glossy.methods import REGISTRY
from pyclrender.integrators.glossy_methods import MAX_EFFORT
from pyclrender.scene import load_scene
from pyclrender.scene.errors import SceneError


def _tiny(rt):
    """Arguments small enough for Oclgrind (a few dozen work items; MC only there: the caches'
    kernels have their own Oclgrind tests)."""
    if rt.oclgrind:
        return {"width": 8, "budgets": [0.05], "reference_rays": 4, "reference_spp": 1,
                "methods": ("mc", *[m for m in PLANNED_METHODS if m not in REGISTRY])}
    return {"width": 16, "budgets": [0.05, 0.1], "reference_rays": 64, "reference_spp": 2,
            "methods": PLANNED_METHODS}


def _read_csv(path):
    with open(path, newline="") as f:
        r = csv.reader(f)
        header = next(r)
        return header, [dict(zip(header, row)) for row in r]


@pytest.mark.slow
def test_harness_writes_csv_chart_crops_and_exrs(rt, tmp_path):
    a = _tiny(rt)
    messages = []
    rows = bench_glossy(rt, "gloss-ladder", a["budgets"], tmp_path / "out",
                        methods=a["methods"], width=a["width"], seed=1,
                        progress=messages.append, cache_dir=tmp_path / "cache",
                        reference_rays=a["reference_rays"], reference_spp=a["reference_spp"])
    ran = [m for m in a["methods"] if m in REGISTRY]
    out = tmp_path / "out"
    header, csv_rows = _read_csv(out / "glossy.csv")
    assert tuple(header) == COLUMNS
    assert [(r["method"], float(r["budget_s"])) for r in csv_rows] == \
        [(m, b) for b in a["budgets"] for m in ran]
    assert len(rows) == len(csv_rows) and all(tuple(r) == COLUMNS for r in rows)
    for r in rows:
        assert r["time_s"] > 0 and r["rays"] > 0
        # finite; the relMSEs less the reference's noise may dip below 0 at this tiny size
        assert all(math.isfinite(r[k]) for k in ("relmse_glossy", "rmse_glossy", "relmse_beauty"))
        assert r["rmse_glossy"] >= 0
    summary = json.loads((out / "summary.json").read_text())
    # which secondary estimator each method used is reported (MC: one path, SDRC: split)
    assert summary["methods"]["mc"]["secondary_estimator"].startswith("one path")
    if "sdrc" in summary["methods"]:
        assert "continuations" in summary["methods"]["sdrc"]["secondary_estimator"]
    for m in a["methods"]:
        if m not in REGISTRY:  # reported as skipped, never faked
            assert m in summary["skipped"] and any(m in msg and "skipped" in msg
                                                   for msg in messages)
            assert not (out / f"{m}_{a['budgets'][0]:g}.exr").exists()
    for name in ("glossy.png", "crops.png"):
        with Image.open(out / name) as im:
            assert im.format == "PNG" and im.size[0] > 100 and im.size[1] > 100

    # the errors recomputed from the written images by the documented formulas
    ref, _ = read_exr(out / "reference.exr")
    G, B = ref["glossy"].astype(np.float64), ref["beauty"].astype(np.float64)
    scene = load_scene("gloss-ladder").with_resolution(*G.shape[1::-1])
    gbuf = compute_gbuffer(DeviceScene(rt, scene))
    lobed = np.array([m.lobe != "none" for m in scene.materials])
    mat = gbuf.material.reshape(G.shape[:2])
    mask = (mat >= 0) & lobed[np.maximum(mat, 0)]
    eps_g, eps_b = 1e-2 * G[mask].mean() ** 2, 1e-2 * B[mask].mean() ** 2
    # the reference's own noise (from its two halves) is subtracted from every error
    floor_g = summary["reference"]["noise_floor_relmse_glossy"]
    floor_b = summary["reference"]["noise_floor_relmse_beauty"]
    assert summary["noise_subtracted"] and floor_g > 0 and floor_b > 0
    for r in rows:
        layers, meta = read_exr(out / f"{r['method']}_{r['budget_s']:g}.exr")
        x = layers["glossy"].astype(np.float64)
        raw = np.mean((x[mask] - G[mask]) ** 2 / (G[mask] ** 2 + eps_g))
        assert r["relmse_glossy"] == pytest.approx(raw - floor_g, rel=1e-4, abs=1e-6 * raw)
        raw_rmse = np.sqrt(np.mean((x[mask] - G[mask]) ** 2))
        assert 0 <= r["rmse_glossy"] < raw_rmse
        assert r["relmse_beauty"] == pytest.approx(  # beauty differs by the glossy term only
            np.mean((x[mask] - G[mask]) ** 2 / (B[mask] ** 2 + eps_b)) - floor_b, rel=1e-3,
            abs=1e-6 * raw)
        assert r["width"] == G.shape[1]
        assert r["seconds_per_ray"] == pytest.approx(r["time_s"] / r["rays"])
        if r["method"] == "mc":
            assert r["records_per_pixel"] == 0
        if r["method"] == "sdrc":  # at 16 px its sharp lobes go to MC: records optional
            assert r["records_per_pixel"] >= 0
            by = next(x for x in summary["runs"] if x["method"] == "sdrc"
                      and x["budget_s"] == r["budget_s"])["parameters"]
            assert {"seed", "probe", "miss", "fallback"} <= set(by["rays_by_purpose"]) <= {
                "seed", "probe", "miss", "fallback", "mc"}
            assert sum(by["rays_by_purpose"].values()) == r["rays"]
    top_mc = max((r for r in rows if r["method"] == "mc"), key=lambda r: r["budget_s"])
    if top_mc["relmse_glossy"] > 0:  # MC is its own yardstick: one effective sample a path
        assert top_mc["effective_samples_per_path"] == pytest.approx(1.0)
        assert meta["method"] == r["method"] and json.loads(meta["parameters"])
        if r["method"] == "mc":
            assert int(meta["param.rays_per_point"]) >= 1
    header, mrows = _read_csv(out / "glossy_materials.csv")
    assert tuple(header) == MATERIAL_COLUMNS
    visible = {scene.materials[i].name for i in np.unique(mat[mask])}
    assert {r["material"] for r in mrows} == visible
    assert len(mrows) == len(visible) * len(rows)
    assert summary["reference"]["computed_rays_per_point"] == a["reference_rays"]

    # a second run reuses the cached reference: nothing recomputed
    bench_glossy(rt, "gloss-ladder", a["budgets"][:1], tmp_path / "again", methods=["mc"],
                 width=a["width"], seed=1, cache_dir=tmp_path / "cache",
                 reference_rays=a["reference_rays"], reference_spp=a["reference_spp"])
    again = json.loads((tmp_path / "again" / "summary.json").read_text())["reference"]
    assert again["computed_rays_per_point"] == 0 and again["computed_spp"] == 0
    assert again["cache"] == summary["reference"]["cache"]


@pytest.mark.slow
def test_reference_cache_is_reused_extended_and_invalidated(rt, tmp_path, monkeypatch):
    size, (r1, s1), (r2, s2) = ((8, (2, 1), (4, 2)) if rt.oclgrind else (12, (16, 2), (48, 6)))
    scene = load_scene("gloss-ladder").with_resolution(size, size // 2)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    first = gref.glossy_reference(ds, g, r1, s1, seed=5, cache_dir=tmp_path / "c")
    assert (first.added_rays_per_point, first.added_spp) == (r1, s1)
    again = gref.glossy_reference(ds, g, r1, s1, seed=5, cache_dir=tmp_path / "c")
    assert (again.added_rays_per_point, again.added_spp) == (0, 0)
    np.testing.assert_array_equal(again.glossy, first.glossy)
    np.testing.assert_array_equal(again.beauty, first.beauty)
    fewer = gref.glossy_reference(ds, g, 2, 1, seed=5, cache_dir=tmp_path / "c")
    assert fewer.added_rays_per_point == 0 and fewer.rays_per_point == r1  # more is kept

    more = gref.glossy_reference(ds, g, r2, s2, seed=5, cache_dir=tmp_path / "c")
    assert (more.added_rays_per_point, more.added_spp) == (r2 - r1, s2 - s1)
    fresh = gref.glossy_reference(ds, g, r2, s2, seed=5, cache_dir=tmp_path / "fresh")
    assert fresh.added_rays_per_point == r2
    for name in ("glossy", "glossy_a", "glossy_b", "beauty", "pt_glossy"):
        np.testing.assert_allclose(getattr(more, name), getattr(fresh, name),
                                   rtol=1e-5, atol=1e-6, err_msg=name)
    assert more.glossy.max() > 0 and not np.array_equal(more.glossy_a, more.glossy_b)
    other_seed = gref.glossy_reference(ds, g, r1, s1, seed=6, cache_dir=tmp_path / "c")
    assert other_seed.added_rays_per_point == r1

    monkeypatch.setattr(gref, "code_version", lambda: "kernels-changed")
    changed = gref.glossy_reference(ds, g, r1, s1, seed=5, cache_dir=tmp_path / "c")
    assert (changed.added_rays_per_point, changed.added_spp) == (r1, s1)
    assert changed.path != more.path


def test_kernel_hash_follows_cl_and_h_files_only(tmp_path):
    (tmp_path / "a.cl").write_text("kernel void k() {}")
    (tmp_path / "b.h").write_text("#define X 1")
    (tmp_path / "notes.txt").write_text("x")
    h0 = gref.kernel_hash(tmp_path)
    (tmp_path / "notes.txt").write_text("y")
    assert gref.kernel_hash(tmp_path) == h0
    (tmp_path / "b.h").write_text("#define X 2")
    h1 = gref.kernel_hash(tmp_path)
    assert h1 != h0
    (tmp_path / "c.cl").write_text("")
    assert gref.kernel_hash(tmp_path) not in (h0, h1)


def test_code_version_follows_the_reference_programs_and_their_includes(tmp_path):
    (tmp_path / "glossy.cl").write_text('#include "pathtrace.h"\nkernel void g() {}')
    (tmp_path / "render.cl").write_text('#include "pathtrace.h"\nkernel void r() {}')
    (tmp_path / "pathtrace.h").write_text('#include "philox.h"\n')
    (tmp_path / "philox.h").write_text("#define P 1")
    (tmp_path / "sdrc.cl").write_text("kernel void s() {}")
    entries = gref.REFERENCE_PROGRAMS
    h0 = gref.kernel_hash(tmp_path, entries)
    (tmp_path / "sdrc.cl").write_text("kernel void s2() {}")   # another method's kernel
    assert gref.kernel_hash(tmp_path, entries) == h0
    (tmp_path / "philox.h").write_text("#define P 2")          # included two levels down
    h1 = gref.kernel_hash(tmp_path, entries)
    assert h1 != h0
    (tmp_path / "render.cl").write_text('#include "pathtrace.h"\nkernel void r2() {}')
    assert gref.kernel_hash(tmp_path, entries) not in (h0, h1)
    (tmp_path / "philox.h").unlink()
    with pytest.raises(FileNotFoundError, match="philox.h"):
        gref.kernel_hash(tmp_path, entries)
    assert gref.code_version() == gref.kernel_hash(entries=entries)
    assert gref.code_version() != gref.kernel_hash()


def test_scene_digest_sees_geometry_materials_and_camera():
    a = load_scene("gloss-ladder")
    assert gref.scene_digest(a) == gref.scene_digest(load_scene("gloss-ladder"))
    assert gref.scene_digest(a) != gref.scene_digest(a.with_resolution(10, 5))
    assert gref.scene_digest(a) != gref.scene_digest(load_scene("gloss-ladder",
                                                                sphere_subdivisions=2))


@pytest.mark.parametrize("budgets", [[0], [-1], [float("nan")], [float("inf")], [1e9], [],
                                     ["x"], [1, 0]])
def test_bad_budgets_are_refused(budgets):
    with pytest.raises(ValueError, match="budget"):
        check_budgets(budgets)


def test_unregistered_methods_are_skipped_and_unknown_ones_refused(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="unknown glossy method 'mcc'"):
        split_methods(["mc", "mcc"])
    for m in ("shrc", "sdrc"):
        monkeypatch.delitem(REGISTRY, m, raising=False)
    runnable, skipped = split_methods(["mc", "shrc", "sdrc"])
    assert runnable == ["mc"] and set(skipped) == {"shrc", "sdrc"}
    assert all("not registered" in why for why in skipped.values())
    with pytest.raises(ValueError, match="none is registered"):
        split_methods(["sdrc"])


@pytest.mark.slow
def test_harness_reports_an_unregistered_method_as_skipped(rt, tmp_path, monkeypatch):
    if rt.oclgrind:
        pytest.skip("the harness on Oclgrind is covered above; this is bookkeeping")
    monkeypatch.delitem(REGISTRY, "sdrc", raising=False)
    messages = []
    rows = bench_glossy(rt, "gloss-ladder", [0.05], tmp_path, methods=["mc", "sdrc"], width=8,
                        progress=messages.append, cache_dir=tmp_path / "c", reference_rays=8,
                        reference_spp=1)
    assert [r["method"] for r in rows] == ["mc"]
    assert "sdrc" in json.loads((tmp_path / "summary.json").read_text())["skipped"]
    assert any("sdrc" in msg and "skipped" in msg for msg in messages)
    assert not list(tmp_path.glob("sdrc_*.exr"))


def test_chart_with_nothing_above_the_noise_floor_says_so(tmp_path):
    """Errors at or below the reference's noise (0 or negative after it is subtracted) have no
    place on log axes: the chart says so instead of drawing empty axes with an empty legend
    (matplotlib warned about that legend in the harness tests)."""
    rows = [{"method": m, "budget_s": 1.0, "time_s": 0.5, "relmse_glossy": e, "relmse_beauty": e}
            for m, e in (("mc", 0.0), ("sdrc", -1e-6))]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        plot_error_vs_time(tmp_path / "chart.png", rows, "flat")
    assert Image.open(tmp_path / "chart.png").size[0] > 0


def test_bad_sizes_are_refused(tmp_path):
    for size in (0, 3, 5000, 2.5):
        with pytest.raises(ValueError, match="width"):
            bench_glossy(None, "chess", [1], tmp_path, width=size, methods=["mc"])


def test_calibration_predicts_the_effort_of_a_linear_cost():
    cost = lambda e: 0.01 + 0.002 * e
    model = calibrate(cost, target_s=0.2)
    assert model.effort_for(1.0) == pytest.approx((1.0 - 0.01) / 0.002, rel=1e-6)
    floor = calibrate(lambda e: 0.5 + 0.001 * max(e, 1.0), target_s=0.1)  # cannot go faster
    assert floor.min_effort == 1.0 and floor.effort_for(0.05) == 1.0
    m = CostModel()
    m.add(10, 1.0)
    assert m.effort_for(2.0) == pytest.approx(20.0)  # one point: proportional
    assert m.effort_for(1e9) == MAX_EFFORT          # never an effort the methods refuse


def test_a_run_off_its_budget_is_redone_once_at_the_rescaled_effort(monkeypatch):
    from pyclrender.benchmarks import glossy as harness

    clock = [0.0]
    monkeypatch.setattr(harness.time, "perf_counter", lambda: clock[0])

    class Sublinear:  # a cache whose cost grows slower than its effort: t = 0.1 sqrt(e)
        def estimate(self, dscene, gbuf, effort, seed):
            clock[0] += 0.1 * effort ** 0.5
            return effort

    model = CostModel()
    model.add(1.0, 0.1)                           # one point: proportional, 40 for 4 s
    res, effort, wall, attempts = harness._timed_run(Sublinear(), model, 4.0, None, None, 0)
    assert [a["effort"] for a in attempts] == pytest.approx([40.0, 40.0 * 4.0 / (0.1 * 40 ** .5)])
    assert res == effort == attempts[-1]["effort"] and wall == attempts[-1]["time_s"]
    assert abs(wall - 4.0) < abs(attempts[0]["time_s"] - 4.0)
    model = CostModel()
    model.add(1600.0, 4.0)                        # on budget: one attempt only
    assert len(harness._timed_run(Sublinear(), model, 4.0, None, None, 0)[3]) == 1


def test_crop_window_finds_the_brightest_glossy_region():
    img = np.zeros((40, 60, 3))
    img[25:31, 40:47] = 1.0
    y0, y1, x0, x1 = glossiest_window(img, 10)
    assert (y1 - y0, x1 - x0) == (10, 10)
    assert y0 <= 25 and y1 >= 31 and x0 <= 40 and x1 >= 47
    assert glossiest_window(img, 100) == (0, 40, 0, 60)


def _cli(argv):
    p = argparse.ArgumentParser()
    add_parser(p.add_subparsers(dest="bench"), add_device_option)
    args = p.parse_args(argv)
    return args.run(args)


@pytest.mark.parametrize("argv,what", [
    (["--budgets", "0"], "--budgets"), (["--budgets", "1,x"], "--budgets"),
    (["--budgets", "-2"], "--budgets"), (["--methods", "mc,foo"], "--methods"),
    (["--width", "1"], "--width"), (["--size", "1"], "--width"), (["--seed", "-1"], "--seed"),
    (["--reference-rays", "1"], "--reference-rays")])
def test_cli_refuses_bad_input_before_opening_a_device(argv, what):
    with pytest.raises(UsageError, match=what):
        _cli(["glossy", "chess", *argv])


def test_cli_refuses_an_unknown_scene():
    with pytest.raises(SceneError, match="no-such-scene"):
        _cli(["glossy", "no-such-scene", "--budgets", "1"])


def test_cli_runs_and_prints_the_table(tmp_path, capsys):
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("the CLI run uses PoCL")
    rc = _cli(["glossy", "gloss-ladder", "--width", "12", "--budgets", "0.05", "--methods", "mc",
               "--out", str(tmp_path / "o"), "--cache", str(tmp_path / "c"),
               "--reference-rays", "16", "--device", "pocl", "--quiet"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "bench glossy gloss-ladder 12x6" in text and "rays_per_point=" in text
    assert (tmp_path / "o" / "glossy.csv").is_file() and (tmp_path / "o" / "mc_0.05.exr").is_file()


def test_calibration_never_asks_a_method_for_more_than_its_own_limit():
    """A method that is very fast at a tiny size must not be calibrated past its own limit
    (SHRC refuses efforts whose seed rays a record exceed MAX_SEED_RAYS)."""
    from pyclrender.benchmarks.glossy import calibrate
    from pyclrender.cache.shrc import MAX_SEED_RAYS, SHRC

    model = calibrate(lambda effort: 1e-6 * effort, target_s=10.0, max_effort=50.0)
    assert all(e <= 50.0 for e, _ in model.points)
    assert model.effort_for(1e9) == 50.0
    shrc = SHRC()
    assert round(shrc.samples_per_effort * shrc.max_effort) <= MAX_SEED_RAYS
    assert round(shrc.samples_per_effort * shrc.max_effort * 1.01) > MAX_SEED_RAYS
    from pyclrender.cache.sdrc import MAX_SAMPLES_PER_PIXEL, SDRC
    for sdrc in (SDRC(), SDRC(cells_per_effort=3.0, oversampling=8)):
        sdrc.schedule(sdrc.max_effort)                    # accepted
        with pytest.raises(ValueError, match="samples per pixel"):
            sdrc.schedule(sdrc.max_effort * 1.01)
        assert sdrc.schedule(sdrc.max_effort)[1] <= MAX_SAMPLES_PER_PIXEL


def test_secondary_estimator_labels():
    from pyclrender.benchmarks.glossy import secondary_estimator
    assert secondary_estimator("mc", {"splits": 1, "light_samples": 1}).startswith("one path")
    assert secondary_estimator("shrc", {}).startswith("one path")
    s = secondary_estimator("sdrc", {"splits": 8, "light_samples": 1})
    assert s.startswith("stored samples: 8 continuations") and "hand-over to MC: one path" in s
    assert secondary_estimator("mc", {"splits": 2, "light_samples": 3}).startswith(
        "2 continuations sharing the ray, 3 light samples")
