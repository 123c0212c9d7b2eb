"""Radiance caching with spherical harmonics (SHRC; Krivanek et al. 2005) of the glossy term.

Records hold incoming radiance projected onto real SH in the world frame (no rotation between
records), seeded by stratified hemisphere rays traced in one batch (radiance_batch), with radius
R = a d_hm (harmonic mean hit distance) clamped to pixel footprints and against neighbours; they
are placed with :func:`pyclrender.cache.records.place_records`. A pixel's glossy term is
L_o = max(0, sum_lm Lambda_lm f_lm), Lambda the weighted average of the records' coefficients and
f_lm the SH coefficients of f cos(theta) for the pixel's view direction (the "f_lm table" of the
pixel, by a fixed stratified lobe-sampling quadrature). Translational gradients are not used.

Order from gloss: a lobe of Phong-equivalent exponent n has SH coefficients falling like
exp(-l^2 / 2n), so keeping all above epsilon needs l_max = ceil(sqrt(2 n ln(1 / epsilon))).
Materials whose order exceeds the cap are handed to MC (glossy_mc on those pixels only), unless
``force=True``, which caches them at the cap: the failure regime (blurred reflections, ringing),
clamped at 0.

``effort`` sets the seed rays per record (samples_per_effort * effort) and the MC rays of handed-
over pixels (mc_rays_per_effort * effort).
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pyopencl as cl
import scipy.sparse

from ..core.rng import uniform_numpy
from ..core.sh import MAX_LMAX, sh_eval_numpy
from ..core.frame import frame_numpy, to_world_numpy
from ..integrators.glossy import GlossyResult, glossy_mc
from ..integrators.glossy_methods import check_effort
from ..integrators.pathtracer import DEFAULT_MAX_DEPTH
from .records import (WeightRule, check_positive, contributions, harmonic_mean_distance,
                      phong_equivalent_exponent, pixel_footprint, place_records, trace_padded)
from .sdrc_lobe import derived_seed, glossy_pixels, sample_lobes, stratified_uniforms

MAX_SEED_RAYS = 1 << 16


def required_order(material, epsilon: float) -> int:
    """SH band limit that keeps the lobe's coefficients above ``epsilon`` (0 for no lobe)."""
    n = phong_equivalent_exponent(material)
    if n <= 0:
        return 0
    return max(1, math.ceil(math.sqrt(2.0 * n * math.log(1.0 / epsilon))))


def hemisphere_directions(seed: int, ids: np.ndarray, normals: np.ndarray, n: int) -> np.ndarray:
    """``n`` jittered-stratified directions, uniform in solid angle over each normal's
    hemisphere (k x k strata in (cos theta, phi)), shape (len(ids), n, 3)."""
    k = int(math.ceil(math.sqrt(n)))
    cells = stratified_uniforms(n) - 0.5 / k
    u = cells[None] + uniform_numpy(seed, np.asarray(ids, np.uint32), n, 2) / k
    z = np.clip(u[..., 0], 0.0, 1.0)
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * np.pi * u[..., 1]
    local = np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)
    return to_world_numpy(frame_numpy(normals)[:, None], local)


def lobe_sh_tables_device(dscene, gbuf, pixels: np.ndarray, lmax: int, n_quad: int,
                          orders=None) -> np.ndarray:
    """:func:`lobe_sh_tables` by kernel ``shrc_lobe_tables`` (one work item a pixel, fp32),
    with bands above each pixel's ``orders`` (default ``lmax``) left 0. The numpy quadrature was
    SHRC's largest fixed cost: 3.0 of 4.5 s at its lowest effort on gloss-ladder at 256 px;
    35 s against 6 s for the kernel at 512 px, lmax 8 (2 busy cores)."""
    rt = dscene.rt
    pixels = np.asarray(pixels, np.int64)
    nc = (lmax + 1) ** 2
    out = np.zeros((len(pixels), nc, 3), np.float32)
    if len(pixels) == 0:
        return out.astype(np.float64)
    mf = cl.mem_flags

    def buf(a):
        return cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=np.ascontiguousarray(a))

    d_out = cl.Buffer(rt.ctx, mf.WRITE_ONLY, out.nbytes)
    n = len(pixels)
    orders = np.broadcast_to(np.asarray(lmax if orders is None else orders, np.int32), (n,))
    launch = n if rt.oclgrind else (n + 4095) // 4096 * 4096  # one shape: PoCL compiles per shape
    rt.kernel("shrc.cl", "shrc_lobe_tables")(
        rt.queue, (launch,), None, *dscene.args(), np.int32(n), buf(pixels.astype(np.int32)),
        buf(gbuf.shading_normal), buf(gbuf.geometric_normal), buf(gbuf.wo), buf(gbuf.material),
        np.int32(lmax), buf(orders), np.int32(n_quad),
        buf(stratified_uniforms(n_quad).astype(np.float32)),
        d_out)
    cl.enqueue_copy(rt.queue, out, d_out)
    return out.astype(np.float64)


def lobe_sh_tables(records, gbuf, pixels: np.ndarray, lmax: int, n_quad: int,
                   chunk: int = 256) -> np.ndarray:
    """f_lm of f_glossy cos(theta) for each pixel's view direction, world-frame SH up to
    ``lmax``, shape (len(pixels), (lmax + 1)**2, 3), by a fixed stratified lobe quadrature."""
    out = np.zeros((len(pixels), (lmax + 1) ** 2, 3))
    u = stratified_uniforms(n_quad)
    for a in range(0, len(pixels), chunk):
        s = sample_lobes(records, gbuf, pixels[a:a + chunk], n_quad, 0, uniforms=u)
        local = np.searchsorted(pixels[a:a + chunk], s.pixel)
        y = sh_eval_numpy(s.direction, lmax)
        for c in range(3):
            m = scipy.sparse.csr_matrix((s.weight[:, c] / n_quad, (local, np.arange(len(local)))),
                                        shape=(min(chunk, len(pixels) - a), len(local)))
            out[a:a + chunk, :, c] = m @ y
    return out


class SHRC:
    """The SHRC glossy method (``name = "shrc"``); options are stored, checked in estimate.

    Parameters
    ----------
    samples_per_effort : float, default 64
        Seed rays per record per unit of effort.
    mc_rays_per_effort : float, default 4
        MC rays per pixel per unit of effort on handed-over surfaces.
    epsilon : float, default 0.35
        SH truncation level of the lobe (sets the order per material). 0.35 caches Phong 30 at
        order 8 and hands Ward 0.1 (n ~ 50) to MC: on gloss-ladder, forcing SHRC onto Ward 0.1
        measured worse than MC and onto Phong 30 better.
    lmax_cap : int, default 8
        Highest order cached (at most 8, the SH module's limit).
    force : bool, default False
        Cache every glossy surface at min(order, cap) instead of handing the shiny ones to MC.
    radius_scale : float, default 0.5
        a in R = a d_hm.
    r_min_px, r_max_px, coverage, normal_deg : record placement (see SDRC).
    n_quad : int, default 144
        Lobe quadrature points per pixel for the f_lm tables.
    """

    name = "shrc"

    def __init__(self, samples_per_effort: float = 64.0, mc_rays_per_effort: float = 4.0,
                 epsilon: float = 0.35, lmax_cap: int = MAX_LMAX, force: bool = False,
                 radius_scale: float = 0.5, r_min_px: float = 1.5, r_max_px: float = 16.0,
                 coverage: float = 0.5, normal_deg: float = 10.0, n_quad: int = 144,
                 max_depth: int = DEFAULT_MAX_DEPTH):
        self.samples_per_effort = samples_per_effort
        self.mc_rays_per_effort = mc_rays_per_effort
        self.epsilon = epsilon
        self.lmax_cap = lmax_cap
        self.force = force
        self.radius_scale = radius_scale
        self.r_min_px = r_min_px
        self.r_max_px = r_max_px
        self.coverage = coverage
        self.normal_deg = normal_deg
        self.n_quad = n_quad
        self.max_depth = max_depth

    def _check(self) -> None:
        for name in ("samples_per_effort", "mc_rays_per_effort", "radius_scale", "r_min_px",
                     "r_max_px", "coverage", "normal_deg"):
            check_positive(name, getattr(self, name))
        for name in ("lmax_cap", "n_quad", "max_depth"):
            check_positive(name, getattr(self, name), integer=True)
        if not 0 < self.epsilon < 1:
            raise ValueError(f"epsilon must lie in (0, 1), got {self.epsilon!r}")
        if self.lmax_cap > MAX_LMAX:
            raise ValueError(f"lmax_cap must be at most {MAX_LMAX}, got {self.lmax_cap!r}")
        if not isinstance(self.force, bool):
            raise ValueError(f"force must be True or False, got {self.force!r}")

    def plan(self, scene) -> dict:
        """Per material index: (required order, cached order or None when handed to MC)."""
        out = {}
        for mi, m in enumerate(scene.materials):
            if m.lobe == "none":
                continue
            need = required_order(m, self.epsilon)
            use = min(need, self.lmax_cap) if (need <= self.lmax_cap or self.force) else None
            out[mi] = (need, use)
        return out

    @property
    def max_effort(self) -> float:
        """The largest effort whose seed rays a record stay within MAX_SEED_RAYS (the equal-time
        harness never asks for more)."""
        return (MAX_SEED_RAYS - 0.5) / self.samples_per_effort

    def estimate(self, dscene, gbuf, effort: float, seed: int = 0) -> GlossyResult:
        self._check()
        effort = check_effort(effort)
        n_seed = max(16, int(round(self.samples_per_effort * effort)))
        n_mc = max(1, int(round(self.mc_rays_per_effort * effort)))
        if n_seed > MAX_SEED_RAYS:
            raise ValueError(f"effort {effort!r} asks for {n_seed} seed rays per record, more "
                             f"than {MAX_SEED_RAYS}; use a smaller effort")
        t0 = time.perf_counter()
        scene = dscene.scene
        records = scene.material_records()
        plan = self.plan(scene)
        glossy = glossy_pixels(records, gbuf)
        order = np.full(len(scene.materials), -1)
        for mi, (_, use) in plan.items():
            order[mi] = -1 if use is None else use
        pix_order = np.where(gbuf.material >= 0, order[np.maximum(gbuf.material, 0)], -1)
        cached = np.flatnonzero(glossy & (pix_order >= 0))
        handed = glossy & (pix_order < 0)
        image = np.zeros((gbuf.n, 3))
        rays, n_records, radius, rec_pix = 0, 0, np.zeros(0), np.zeros(0, np.int64)
        if len(cached):
            lmax = int(pix_order[cached].max())
            image_c, rays, rec_pix, radius = self._cache(dscene, gbuf, records, cached, lmax,
                                                         pix_order[cached], n_seed, seed)
            image[cached] = image_c
            n_records = len(rec_pix)
        if handed.any():
            masked = dataclasses.replace(gbuf, material=np.where(handed, gbuf.material, -1)
                                         .astype(np.int32))
            mc = glossy_mc(dscene, masked, n_mc, seed=derived_seed(seed, 7),
                           max_depth=self.max_depth, stratified=True)  # as the MC method
            image[handed] = mc.image.reshape(-1, 3)[handed]
            rays += mc.rays
        seconds = time.perf_counter() - t0
        per = {}
        for mi, (need, use) in plan.items():
            sel = gbuf.material[cached[rec_pix]] == mi if n_records else np.zeros(0, bool)
            per[scene.materials[mi].name] = {
                "lobe": scene.materials[mi].lobe,
                "phong_equivalent_exponent": round(phong_equivalent_exponent(
                    scene.materials[mi]), 3),
                "required_order": need, "order": use, "handed_to_mc": use is None,
                "records": int(sel.sum()),
                "mean_radius": float(radius[sel].mean()) if sel.any() else 0.0}
        n_glossy = int(glossy.sum())
        return GlossyResult(
            "shrc", image.reshape(gbuf.height, gbuf.width, 3).astype(np.float32), seconds, rays,
            records=n_records, samples_per_record=float(n_seed) if n_records else 0.0,
            hit_rate=len(cached) / n_glossy if n_glossy else 0.0,
            peak_mem_mb=(n_records * (MAX_LMAX + 1) ** 2 * 24 + len(cached) * 81 * 24) / 2 ** 20,
            parameters={"seed_rays_per_record": n_seed, "mc_rays_per_point": n_mc,
                        "epsilon": self.epsilon, "lmax_cap": self.lmax_cap, "force": self.force,
                        "radius_scale": self.radius_scale, "translational_gradients": False,
                        "materials": per})

    def _cache(self, dscene, gbuf, records, cached, lmax, orders, n_seed, seed) -> tuple:
        """The cached pixels' glossy term, rays traced, record pixels and radii."""
        pos = gbuf.position[cached].astype(np.float64)
        nrm = gbuf.shading_normal[cached].astype(np.float64)
        ng = gbuf.geometric_normal[cached].astype(np.float64)
        coeffs, rays = [], [0]

        def create(idx):
            dirs = hemisphere_directions(derived_seed(seed, 5), cached[idx], nrm[idx], n_seed)
            flat = dirs.reshape(-1, 3)
            rec = np.repeat(idx, n_seed)
            # directions below the true surface see nothing from the record
            up = np.einsum("ij,ij->i", flat, ng[rec]) > 1e-4
            L = np.zeros((len(flat), 3))
            t = np.full(len(flat), np.inf)
            sample = np.tile(np.arange(n_seed), len(idx))
            L[up], t[up], r = trace_padded(dscene, pos[rec[up]], ng[rec[up]], flat[up],
                                           cached[rec[up]], sample[up], derived_seed(seed, 6),
                                           self.max_depth)
            rays[0] += r
            y = sh_eval_numpy(flat, lmax).reshape(len(idx), n_seed, -1)
            coeffs.append(np.einsum("kjc,kjl->klc", L.reshape(len(idx), n_seed, 3), y)
                          * (2.0 * np.pi / n_seed))
            return self.radius_scale * harmonic_mean_distance(t.reshape(len(idx), n_seed))

        fp = pixel_footprint(dscene.scene.camera, gbuf.distance[cached])
        rule = WeightRule(normal_deg=self.normal_deg)
        pl = place_records(pos, nrm, cached, self.r_min_px * fp, self.r_max_px * fp, create,
                           seed=derived_seed(seed, 8), rule=rule, coverage=self.coverage)
        lam = np.concatenate(coeffs)  # (k, nc, 3), in placement order
        i, k, w = contributions(pos, nrm, pos[pl.point_index], nrm[pl.point_index], pl.radius,
                                rule)
        wm = scipy.sparse.csr_matrix((w, (i, k)), shape=(len(cached), len(lam)))
        wsum = np.asarray(wm.sum(axis=1)).ravel()
        Lam = (wm @ lam.reshape(len(lam), -1)).reshape(len(cached), -1, 3) / wsum[:, None, None]
        f = lobe_sh_tables_device(dscene, gbuf, cached, lmax, self.n_quad, orders)
        band = np.arange((lmax + 1) ** 2)[None, :] < ((orders + 1) ** 2)[:, None]
        value = np.einsum("plc,plc->pc", f * band[..., None], Lam)
        return np.maximum(value, 0.0), rays[0], pl.point_index, pl.radius


from ..selfcheck import check  # noqa: E402  (the selfcheck registry)


@check("shrc: per-pixel lobe SH tables vs the numpy quadrature")
def _selfcheck(rt) -> tuple:
    """The f_lm tables of gloss-ladder's glossy pixels by kernel and by the numpy quadrature;
    error: the largest difference relative to each pixel's largest coefficient."""
    from ..integrators.device_scene import DeviceScene
    from ..integrators.glossy import compute_gbuffer
    from ..scene import load_scene
    from .sdrc_lobe import glossy_pixels

    w, lmax, n_quad = (12, 2, 16) if rt.oclgrind else (48, 8, 144)
    scene = load_scene("gloss-ladder").with_resolution(w, w // 2)
    ds = DeviceScene(rt, scene)
    g = compute_gbuffer(ds)
    px = np.flatnonzero(glossy_pixels(scene.material_records(), g))
    want = lobe_sh_tables(scene.material_records(), g, px, lmax, n_quad)
    got = lobe_sh_tables_device(ds, g, px, lmax, n_quad)
    scale = np.abs(want).max(axis=(1, 2), keepdims=True) + 1e-6
    return float(np.max(np.abs(got - want) / scale, initial=0.0)), 1e-4
