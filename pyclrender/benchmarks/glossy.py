"""``pyclrender bench glossy``: the glossy-term methods (MC, SHRC, SDRC) at equal time.

Protocol (one run, one machine, fixed seeds):
1. G-buffer of pixel centres, shared by every method; a converged reference
   (:mod:`.glossy_reference`, cached on disk).
2. Per method: a warm-up call (program builds), then calibration runs at growing effort fit a
   linear cost model t = a + b * effort (relative least squares).
3. Per budget and method: the effort the model predicts for the budget and a timed run (its wall
   time is ``time_s``, record creation included), whose point is added to the model; a run more
   than RETRY_TOLERANCE off its budget is redone once at its effort scaled by budget / time, and
   the last run is reported as measured, even when it still misses the budget.

Errors, over the pixels whose material has a glossy lobe (the others carry no glossy term):
- ``relmse_glossy`` = mean((x - ref)^2 / (ref^2 + eps)) over pixels and channels, with
  eps = EPS_REL * mean(ref)^2 (so near-black pixels do not dominate and the figure does not depend
  on the scene's brightness); ``rmse_glossy`` = sqrt(mean((x - ref)^2)).
- ``relmse_beauty``: a method's beauty is the reference beauty with the glossy reference replaced
  by the method's glossy term, B - G_ref + G_method, compared with B (eps from B likewise). Every
  method thus shares one non-glossy part, and the beauty error isolates the glossy term, weighted
  by how much it matters in the image.
The reference's own noise is estimated per pixel from its two independent halves A and B
(Var(ref) = (A - B)^2 / 4 for equal halves) and subtracted from every error: E[(x - ref)^2] =
E[(x - true)^2] + Var(ref) for a method independent of the reference, so ``relmse_glossy`` is
mean((x - ref)^2 / (ref^2 + eps)) minus mean(Var(ref) / (ref^2 + eps)) (likewise the beauty
relMSE, the RMSE's squared error and the per-material rows), an unbiased estimate of the error
against the true image; it can come out slightly negative for a method more accurate than the
reference's noise can tell. The subtracted floor is ``reference.noise_floor_relmse_glossy`` in
summary.json.

Derived columns: ``seconds_per_ray`` = time_s / rays; ``effective_samples_per_path``: MC's error
at the largest budget gives c = relMSE_mc x (MC paths per glossy pixel); a method's error is
worth n_eff = c / relMSE MC paths a pixel, divided by the paths (radiance samples, each a path of
several rays) it traced per glossy pixel (1 for MC by construction; larger: each traced path
serves several pixels); ``records_per_pixel``: record-pixel pairs per glossy pixel (caches). ``reference.pt_glossy_over_reference_mean`` compares the path tracer's glossy layer
with the MC reference (about 1; lower at small sizes, where pixel-averaged silhouettes dilute it).
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path
from typing import Callable, Optional, Sequence

import numpy as np

from ..imageio import atomic_path, write_exr
from ..integrators.device_scene import DeviceScene
from ..integrators.glossy import compute_gbuffer
from ..glossy.compose import parameter_metadata, with_glossy
from ..glossy.methods import REGISTRY, get_method
from ..integrators.glossy_methods import MAX_EFFORT
from ..scene import load_scene
from .csvout import ensure_dir, write_csv
from .glossy_charts import glossiest_window, plot_crops, plot_error_vs_time
from .glossy_reference import auto_reference_rays, glossy_reference

COLUMNS = ("scene", "method", "width", "budget_s", "time_s", "relmse_glossy", "rmse_glossy",
           "relmse_beauty", "rays", "seconds_per_ray", "effective_samples_per_path",
           "records", "records_per_pixel", "samples_per_record", "hit_rate", "peak_mem_mb")
MATERIAL_COLUMNS = ("scene", "method", "budget_s", "material", "lobe", "exponent", "alpha",
                    "relmse_glossy")
EPS_REL = 1e-2
PLANNED_METHODS = ("mc", "shrc", "sdrc")   # the methods: skipped until registered
MAX_BUDGET_S = 3600.0
# A run off its budget by more than this fraction is redone once at its effort scaled by
# budget / time (caches' cost is not linear in effort); the discarded attempt is in the summary.
RETRY_TOLERANCE = 0.3
MAX_ATTEMPTS = 2
SIZE_RANGE = (4, 2048)
QUICK = {"budgets": (1.0, 2.0, 4.0), "size": 256, "ref_factor": 4, "ref_min": 256, "spp": 16}
FULL = {"budgets": (2.0, 4.0, 8.0, 16.0), "size": 512, "ref_factor": 4, "ref_min": 512, "spp": 32}


def check_budgets(budgets) -> list:
    """Budgets in seconds as floats; ValueError unless each is finite, > 0 and <= MAX_BUDGET_S."""
    try:
        values = [float(b) for b in budgets]
    except (TypeError, ValueError):
        raise ValueError(f"budgets must be numbers of seconds, got {budgets!r}") from None
    if not values:
        raise ValueError("budgets: give at least one time budget")
    for b in values:
        if not (math.isfinite(b) and 0 < b <= MAX_BUDGET_S):
            raise ValueError(f"budget {b!r} s: each budget must be > 0 and <= {MAX_BUDGET_S:g} s")
    return sorted(set(values))


def split_methods(methods: Sequence[str]) -> tuple:
    """(runnable, skipped) where skipped maps a planned but unregistered method to the reason;
    a name neither registered nor planned is a ValueError (a typo, not a missing method)."""
    if isinstance(methods, str):
        methods = [m for m in methods.split(",") if m]
    runnable, skipped = [], {}
    for m in dict.fromkeys(methods):
        if m in REGISTRY:
            runnable.append(m)
        elif m in PLANNED_METHODS:
            skipped[m] = (f"method {m!r} is not registered yet (registered: "
                          f"{', '.join(REGISTRY)}): skipped, not run")
        else:
            raise ValueError(f"unknown glossy method {m!r}: registered {', '.join(REGISTRY)}; "
                             f"planned {', '.join(PLANNED_METHODS)}")
    if not runnable:
        raise ValueError(f"methods {list(methods)!r}: none is registered "
                         f"(registered: {', '.join(REGISTRY)})")
    return runnable, skipped


def glossy_mask(scene, gbuf) -> np.ndarray:
    """(H, W) bool: pixels whose first hit has a material with a glossy lobe."""
    lobed = np.array([m.lobe != "none" for m in scene.materials] + [False])
    return lobed[np.where(gbuf.hit, gbuf.material, -1)].reshape(gbuf.height, gbuf.width)


def epsilon(ref: np.ndarray, mask: np.ndarray) -> float:
    """EPS_REL * mean(ref)^2 over ``mask`` (pixels and channels); a tiny floor if that is 0."""
    m = float(np.mean(ref[mask], dtype=np.float64)) if mask.any() else 0.0
    return max(EPS_REL * m * m, 1e-30)


def relmse(x: np.ndarray, ref: np.ndarray, mask: np.ndarray, eps: float,
           noise: Optional[np.ndarray] = None) -> float:
    """mean((x - ref)^2 / (ref^2 + eps)) over ``mask``, less mean(noise / (ref^2 + eps)) when
    the reference's per-pixel variance ``noise`` is given (see the module docstring)."""
    d = x[mask].astype(np.float64) - ref[mask]
    e2 = d * d
    if noise is not None:
        e2 = e2 - noise[mask]
    return float(np.mean(e2 / (ref[mask].astype(np.float64) ** 2 + eps)))


def rmse(x: np.ndarray, ref: np.ndarray, mask: np.ndarray,
         noise: Optional[np.ndarray] = None) -> float:
    """sqrt(mean((x - ref)^2) - mean(noise)) (0 where the noise estimate exceeds the error)."""
    d = x[mask].astype(np.float64) - ref[mask]
    mse = float(np.mean(d * d)) - (float(np.mean(noise[mask], dtype=np.float64))
                                   if noise is not None else 0.0)
    return float(np.sqrt(max(mse, 0.0)))


class CostModel:
    """t = a + b * effort fitted to (effort, seconds) points by least squares on relative error
    (weights 1/t), with a >= 0 and b > 0; efforts outside [``min_effort``, ``max_effort``] are
    never predicted (``max_effort``: the method's own limit, e.g. SHRC's seed rays a record)."""

    def __init__(self, min_effort: float = 0.0, max_effort: float = MAX_EFFORT):
        self.points: list = []
        self.min_effort = float(min_effort)
        self.max_effort = float(max_effort)

    def add(self, effort: float, seconds: float) -> None:
        self.points.append((float(effort), max(float(seconds), 1e-6)))

    def fit(self) -> tuple:
        e, t = np.array(self.points).T
        if len(set(e)) >= 2:
            A = np.stack([np.ones_like(e), e], axis=1) / t[:, None]
            (a, b), *_ = np.linalg.lstsq(A, np.ones_like(t), rcond=None)
            if a >= 0 and b > 0:
                return float(a), float(b)
            if b > 0:  # a negative intercept is noise: refit through the origin
                return 0.0, float(np.sum(e / t) / np.sum(e * e / t ** 2))
        i = int(np.argmax(e))
        return 0.0, float(t[i] / e[i])

    def effort_for(self, seconds: float) -> float:
        """The effort predicted to take ``seconds``, within [min_effort, max_effort] (a run capped
        at max_effort finishes early and says so in its time)."""
        a, b = self.fit()
        return min(max((seconds - a) / b, self.min_effort), self.max_effort)


def calibrate(run: Callable[[float], float], target_s: float, max_runs: int = 6,
              max_effort: float = MAX_EFFORT) -> CostModel:
    """Warm up with effort 1 (program builds), then time runs whose effort moves towards
    ``target_s``. Shrinking the effort stops where it no longer saves time (a method's minimum
    work, MC's one ray per point): that effort becomes the model's floor."""
    run(1.0)
    model, effort, last = CostModel(max_effort=max_effort), 1.0, None
    for _ in range(max_runs):
        t = run(effort)
        model.add(effort, t)
        if last is not None and effort < last[0] and t > 0.8 * last[1]:
            model.min_effort = last[0]
            break
        if 0.5 * target_s <= t <= 2.0 * target_s:
            break
        last = (effort, t)
        effort = min(effort * float(np.clip(target_s / max(t, 1e-4), 1 / 16, 16)), max_effort)
    return model


def _timed_run(method, model: CostModel, budget: float, dscene, gbuf, seed: int) -> tuple:
    """(result, effort, seconds, attempts) of the run at the effort ``model`` predicts for
    ``budget``, redone once when it misses by more than RETRY_TOLERANCE, at the effort scaled by
    budget / time (local proportionality holds better than the global fit for a cache whose cost
    is not linear, and it follows a machine whose speed drifts under load)."""
    attempts = []
    effort = model.effort_for(budget)
    while True:
        t0 = time.perf_counter()
        res = method.estimate(dscene, gbuf, effort, seed)
        wall = time.perf_counter() - t0
        model.add(effort, wall)
        attempts.append({"effort": effort, "time_s": wall})
        on_budget = abs(wall / budget - 1) <= RETRY_TOLERANCE
        if on_budget or len(attempts) == MAX_ATTEMPTS or effort <= model.min_effort:
            return res, effort, wall, attempts
        effort = min(max(effort * budget / wall, model.min_effort), model.max_effort)


def _material_rows(scene, gbuf, name, method, budget, img, ref, mask, eps, noise=None) -> list:
    rows = []
    mat = gbuf.material.reshape(gbuf.height, gbuf.width)
    for i, m in enumerate(scene.materials):
        sel = mask & (mat == i)
        if m.lobe == "none" or not sel.any():
            continue
        rows.append({"scene": name, "method": method, "budget_s": budget, "material": m.name,
                     "lobe": m.lobe, "exponent": m.exponent, "alpha": m.alpha,
                     "relmse_glossy": relmse(img, ref, sel, eps, noise)})
    return rows


def _paths(res, glossy_pixels: int) -> int:
    """Radiance paths a run traced: MC's rays per point times the points it shaded; a cache's
    seeds, misses and fallbacks (probes are single rays for a distance, counted as rays only)."""
    traced = res.parameters.get("traced")
    if isinstance(traced, dict):
        return int(sum(v for k, v in traced.items() if k != "probe"))
    if "rays_per_point" in res.parameters:  # MC: that many paths at every glossy pixel
        return int(res.parameters["rays_per_point"]) * glossy_pixels
    return 0


def _effective_samples(rows: list, paths: dict, glossy_pixels: int) -> None:
    """effective_samples_per_path of each row from MC's error at its largest budget (0 where
    there is no MC row or an error is not positive)."""
    mc = [r for r in rows if r["method"] == "mc" and r["relmse_glossy"] > 0]
    if not mc or glossy_pixels == 0:
        return
    top = max(mc, key=lambda r: r["budget_s"])
    c = top["relmse_glossy"] * paths[("mc", top["budget_s"])] / glossy_pixels
    for r in rows:
        p = paths.get((r["method"], r["budget_s"]), 0) / glossy_pixels
        if r["relmse_glossy"] > 0 and p > 0:
            r["effective_samples_per_path"] = c / r["relmse_glossy"] / p


def secondary_estimator(method: str, parameters: dict) -> str:
    """What estimates the radiance along each ray a method traces (the light reflected at the
    ray's hit), from its run's parameters: one path unless the method says otherwise."""
    splits = int(parameters.get("splits", 1))
    lights = int(parameters.get("light_samples", 1))
    one = "one path (1 light sample and 1 continuation at the hit)"
    lattice = parameters.get("stratified", parameters.get("stratified_directions"))
    dirs = "" if lattice is None else \
        ("; a pixel's lobe directions: a shifted rank-1 lattice" if lattice
         else "; a pixel's lobe directions: independent draws")
    if splits == 1 and lights == 1:
        return one + dirs
    what = (f"{splits} continuations sharing the ray, {lights} light sample"
            f"{'s' if lights > 1 else ''} each at the hit")
    if method == "sdrc":  # its stored samples; the MC that takes handed-over materials: one path
        return f"stored samples: {what}; hand-over to MC: {one}{dirs}"
    return what + dirs


def _resolution(scene, width: int) -> tuple:
    """(width, height) with the scene camera's aspect kept."""
    w, h = scene.camera.width, scene.camera.height
    s = max(1, int(width))
    return s, max(1, round(s * h / w))


def bench_glossy(rt, scene_name: str, budgets: Optional[Sequence[float]], out_dir,
                 quick: bool = False, methods: Sequence[str] = PLANNED_METHODS,
                 width: Optional[int] = None, seed: int = 0,
                 progress: Optional[Callable[[str], None]] = None, cache_dir=None,
                 reference_rays: Optional[int] = None, reference_spp: Optional[int] = None,
                 size: Optional[int] = None) -> list:
    """Run the equal-time comparison; write DIR/glossy.csv, glossy_materials.csv, glossy.png,
    crops.png, reference.exr, <method>_<budget>.exr and summary.json; return the rows.

    Parameters
    ----------
    scene_name : str
        A built-in scene or a scene file.
    budgets : sequence of float, or None
        Seconds per method run; None: (1, 2, 4) with ``quick``, else (2, 4, 8, 16).
    quick : bool
        256 px wide, budgets 1, 2, 4 s and a smaller reference (under two minutes).
    width : int, optional
        The image's width in pixels, the camera's aspect kept (default 256 quick, 512
        otherwise: caching pays where records are shared by many pixels).
    progress : callable(str), optional
        Receives one-line messages (also the skipped methods).
    cache_dir : path, optional
        Where references are cached (default :func:`glossy_reference.default_cache_dir`).
    reference_rays, reference_spp : int, optional
        Override the reference's rays per point (default: a multiple of MC's effort at the largest
        budget) and its path-tracing spp.
    size : int, optional
        Former name of ``width``.
    """
    mode = QUICK if quick else FULL
    budgets = check_budgets(mode["budgets"] if budgets is None else budgets)
    width = size if width is None else width
    width = mode["size"] if width is None else width
    if isinstance(width, bool) or int(width) != width or not (
            SIZE_RANGE[0] <= width <= SIZE_RANGE[1]):
        raise ValueError(f"width (size) must be an integer in [{SIZE_RANGE[0]}, "
                         f"{SIZE_RANGE[1]}], got {width!r}")
    runnable, skipped = split_methods(methods)
    say = progress or (lambda msg: None)
    for reason in skipped.values():
        say(reason)
    out = Path(ensure_dir(out_dir))
    base = load_scene(scene_name)
    scene = base.with_resolution(*_resolution(base, width))
    dscene = DeviceScene(rt, scene)
    gbuf = compute_gbuffer(dscene)
    mask = glossy_mask(scene, gbuf)
    if not mask.any():
        raise ValueError(f"scene {scene_name!r}: no glossy surface in view at "
                         f"{gbuf.width}x{gbuf.height}; nothing to compare")
    cal_target = float(np.clip(0.5 * budgets[0], 0.03, 2.0))
    models, objects = {}, {}

    def timer(method):
        def run(effort):
            t0 = time.perf_counter()
            method.estimate(dscene, gbuf, effort, seed)
            return time.perf_counter() - t0
        return run

    sizing = [] if reference_rays else ["mc"]   # MC's cost sizes the reference
    for m in dict.fromkeys([*sizing, *runnable]):
        objects[m] = get_method(m)
        say(f"calibrating {m}")
        models[m] = calibrate(timer(objects[m]), cal_target,
                              max_effort=min(MAX_EFFORT, getattr(objects[m], "max_effort",
                                                                 MAX_EFFORT)))
    rays = reference_rays or auto_reference_rays(models["mc"].effort_for(budgets[-1]),
                                                 mode["ref_factor"], mode["ref_min"])
    ref = glossy_reference(dscene, gbuf, rays, reference_spp or mode["spp"], seed=seed,
                           cache_dir=cache_dir, progress=say)
    G, B = ref.glossy, ref.beauty
    eps_g, eps_b = epsilon(G, mask), epsilon(B, mask)
    noise = ref.noise_variance().astype(np.float64)  # Var(G), subtracted from every error
    if not np.all(np.isfinite(noise[mask])):
        noise = None
    write_exr(out / "reference.exr", {"glossy": G, "beauty": B, "pt_glossy": ref.pt_glossy},
              {"scene": scene.name, "rays_per_point": ref.rays_per_point, "spp": ref.spp})
    rows, mat_rows, runs, images, errors, paths = [], [], [], {}, {}, {}
    for budget in budgets:
        for m in runnable:
            res, effort, wall, attempts = _timed_run(objects[m], models[m], budget, dscene,
                                                     gbuf, seed)
            img = np.asarray(res.image, np.float32)
            # the reference's beauty with its glossy term swapped for the method's
            beauty = with_glossy({"beauty": B}, G, img)["beauty"]
            row = {"scene": scene.name, "method": m, "width": gbuf.width, "budget_s": budget,
                   "time_s": wall, "relmse_glossy": relmse(img, G, mask, eps_g, noise),
                   "rmse_glossy": rmse(img, G, mask, noise),
                   "relmse_beauty": relmse(beauty, B, mask, eps_b, noise),
                   "rays": int(res.rays), "seconds_per_ray": wall / max(1, int(res.rays)),
                   "effective_samples_per_path": 0.0,  # filled in below, from MC's error
                   "records": int(res.records),
                   "records_per_pixel": float(res.parameters.get("records_per_pixel", 0.0)),
                   "samples_per_record": float(res.samples_per_record),
                   "hit_rate": float(res.hit_rate), "peak_mem_mb": float(res.peak_mem_mb)}
            rows.append(row)
            paths[(m, budget)] = _paths(res, int(mask.sum()))
            mat_rows += _material_rows(scene, gbuf, scene.name, m, budget, img, G, mask, eps_g,
                                       noise)
            exr = out / f"{m}_{budget:g}.exr"
            meta = {"scene": scene.name, "method": m, "budget_s": budget, "time_s": f"{wall:.4f}",
                    "effort": f"{effort:.6g}", "seed": seed, "device": rt.name,
                    **parameter_metadata(res.parameters)}
            write_exr(exr, {"glossy": img, "beauty": beauty}, meta)
            runs.append({"method": m, "budget_s": budget, "effort": effort, "time_s": wall,
                         "attempts": attempts,
                         "method_seconds": res.seconds, "parameters": res.parameters,
                         "nonfinite_pixels": int((~np.isfinite(img)).any(axis=2).sum()),
                         "exr": exr.name})
            images[(m, budget)], errors[(m, budget)] = img, row["relmse_glossy"]
            say(f"{m} at {budget:g} s: effort {effort:.4g}, {wall:.3f} s, "
                f"relMSE {row['relmse_glossy']:.4g}")
    _effective_samples(rows, paths, int(mask.sum()))
    write_csv(out / "glossy.csv", rows, COLUMNS)
    write_csv(out / "glossy_materials.csv", mat_rows, MATERIAL_COLUMNS)
    title = f"{scene.name} {gbuf.width}x{gbuf.height} on {rt.name}"
    plot_error_vs_time(out / "glossy.png", rows, title)
    window = glossiest_window(np.where(mask[..., None], G, 0),
                              max(8, min(gbuf.width, gbuf.height) // 2))
    plot_crops(out / "crops.png", G, images, errors, runnable, budgets, window,
               f"glossy term at equal time, {title}")
    summary = {
        "scene": scene.name, "resolution": [gbuf.width, gbuf.height], "device": rt.name,
        "seed": seed, "quick": quick, "budgets_s": budgets, "glossy_pixels": int(mask.sum()),
        "epsilon": {"rel": EPS_REL, "glossy": eps_g, "beauty": eps_b},
        "noise_subtracted": noise is not None,
        "reference": {"rays_per_point": ref.rays_per_point, "spp": ref.spp,
                      "cache": str(ref.path), "computed_rays_per_point": ref.added_rays_per_point,
                      "computed_spp": ref.added_spp, "seconds": ref.seconds,
                      "noise_floor_relmse_glossy": float(np.mean(
                          ref.noise_variance()[mask] / (G[mask].astype(np.float64) ** 2
                                                        + eps_g))),
                      "noise_floor_relmse_beauty": float(np.mean(
                          ref.noise_variance()[mask] / (B[mask].astype(np.float64) ** 2
                                                        + eps_b))),
                      "pt_glossy_over_reference_mean": float(
                          ref.pt_glossy[mask].mean() / max(G[mask].mean(), 1e-30))},
        "crop_window": {"y0": window[0], "y1": window[1], "x0": window[2], "x1": window[3]},
        "methods": {m: {"cost_model_s": dict(zip(("a", "b"), models[m].fit())),
                        "calibration": models[m].points,
                        "secondary_estimator": secondary_estimator(m, next(
                            (r["parameters"] for r in runs if r["method"] == m), {}))}
                    for m in runnable},
        "skipped": skipped, "runs": runs, "rows": rows, "material_rows": mat_rows,
    }
    with atomic_path(out / "summary.json") as tmp:
        Path(tmp).write_text(json.dumps(summary, indent=2, default=str))
    return rows
