"""SDRC's hand-over to MC: which materials the cache keeps, and the rays MC gives the others.

A material whose records would hardly be shared (sharp lobes: BRDF-aware radii of a pixel or so)
costs the cache more than it saves, so its pixels are shaded by MC instead:
- a pilot of depth-0 probes at every PILOT_STRIDE-th glossy pixel estimates, before any record
  is made, the pixels a record would serve (:meth:`HandOver._pilot`); placement checks it again
  with the records it made (pyclrender/cache/sdrc.py);
- the handed-over pixels get the rays MC would give them at the run's total time
  (:func:`handover_rays`): the cache's time counts as MC's on the cached pixels, at MC's cost a
  pixel and ray measured on the hand-over's first batch, scaled by MC's rays a path on the
  cached pixels against the handed-over ones (:meth:`HandOver._cached_path_rays`).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..integrators.glossy import glossy_mc
from .records import pixel_footprint
from .sdrc_lobe import derived_seed, glossy_pixels, probe_directions

PILOT_STRIDE = 16  # every 16th glossy pixel probes for the hand-over decision
PILOT_PROBES = 8
# The pilot's pi R^2 (harmonic mean over its pixels) over the pixels per record that placement
# then gives (coverage 0.5 and neighbour clamping pack records closer than R): 6.4-9.7 on
# gloss-ladder at 512 px. 5: what the pilot keeps is checked again after placement; what it
# hands over saves its placement (chess's board at 512 px: 25 s of host placement, then handed
# over anyway before the pilot used the harmonic mean).
PILOT_SCALE = 5.0
# The time-shared hand-over gives at most this many times its floor of rays (a cache that
# keeps a handful of pixels would otherwise buy the rest thousands of rays with its fixed costs)
HANDOVER_MAX_FACTOR = 16
# every 4th cached pixel traces one MC path to measure MC's path length there (1/4 of a ray a
# cached pixel: 0.1-0.6 % of the cache's time at 512 px)
COST_PROBE_STRIDE = 4


class HandOver:
    """The hand-over's part of an SDRC run (mixed into ``_SDRCRun``, whose state it reads: the
    options ``o``, the G-buffer ``g``, the cached pixels, the seed and the stage timers)."""

    def _pilot(self, P: np.ndarray, mat: np.ndarray) -> np.ndarray:
        """Materials to hand over to MC before any record is made: from every
        PILOT_STRIDE-th glossy pixel, a few probe rays (depth 0) give d_min and so the radius
        a record there would get; where pi R^2 (in pixels, harmonic mean) is below PILOT_SCALE *
        handover_pixels_per_record, records would hardly be shared. The check after placement
        (pixels per placed record) catches what the pilot lets through."""
        n_mat = len(self.scene.materials)
        thr = self.o.handover_pixels_per_record
        if thr <= 0 or len(P) == 0:
            return np.zeros(n_mat, bool)
        g = self.g
        sub = np.arange(0, len(P), PILOT_STRIDE)
        px = P[sub]
        n = PILOT_PROBES
        expo = np.maximum(1.0, self.n_eq[g.material[px]] / self.o.probe_widening)
        dirs = probe_directions(g, px, expo, n).reshape(-1, 3)
        ng = np.repeat(g.geometric_normal[px].astype(np.float64), n, axis=0)
        up = np.einsum("ij,ij->i", dirs, ng) > 1e-4
        t = np.full(len(dirs), np.inf)
        samples = (1 << 29) + np.tile(np.arange(n), len(px))
        _, t[up] = self._trace(np.repeat(g.position[px], n, axis=0)[up], ng[up], dirs[up],
                               np.repeat(px, n)[up], samples[up], "probe", max_depth=0)
        d_min = t.reshape(len(px), n).min(axis=1)
        fp = pixel_footprint(self.scene.camera, g.distance[px])
        r_px = np.clip(self.o.radius_scale * d_min * np.minimum(1.0, self.sigma[mat[sub]]) / fp,
                       self.o.r_min_px, self.o.r_max_px)
        est = np.zeros(n_mat)
        for mi in np.unique(mat[sub]):  # a loop over materials, not pixels
            # records needed ~ sum over pixels of 1 / (pi R^2): the harmonic mean, so that the
            # small radii near nearby geometry count (chess's board by its pieces)
            est[mi] = 1.0 / np.mean(1.0 / (np.pi * r_px[mat[sub] == mi] ** 2))
        self.pilot_pixels_per_record = est
        present = np.bincount(mat, minlength=n_mat) > 0
        return present & (est < PILOT_SCALE * thr)

    def _hand_over(self, image: np.ndarray) -> np.ndarray:
        """MC for the pixels of handed-over materials."""
        g = self.g
        lobed = glossy_pixels(self.mat_records, g)
        handed = lobed & (g.material >= 0) & self.handed_materials[np.maximum(g.material, 0)]
        if handed.any():
            masked = dataclasses.replace(g, material=np.where(handed, g.material, -1)
                                         .astype(np.int32))
            n_handed, n_cached = int(handed.sum()), int(np.sum(self.cached))
            cached_rpp, probe_rays = self._cached_path_rays() \
                if n_cached and self.o.handover_time_share else (0.0, 0)
            t0 = time.perf_counter()
            cache_s = t0 - self.t_start  # the path-length probe included: the cache's share
            # nothing cached (low effort, or every material handed over): plain MC, whose
            # rays follow the effort alone, so the image is reproducible for a seed
            seed = derived_seed(self.seed, 7)
            n0 = self.n_mc if n_cached else self.n_uncached
            mc = glossy_mc(self.ds, masked, n0, seed=seed, max_depth=self.o.max_depth,
                           stratified=self.o.stratified_directions)
            first_s = time.perf_counter() - t0
            c = first_s / (n0 * n_handed)  # MC's seconds a pixel and ray, measured here
            handed_rpp = mc.rays / (n0 * n_handed)  # rays a path on the handed-over pixels
            ratio = float(np.clip(cached_rpp / handed_rpp, 0.25, 4.0)) \
                if cached_rpp > 0 and handed_rpp > 0 else 1.0
            # MC's cost on the cached pixels: c scaled by their paths' length in rays
            self.n_mc = handover_rays(n0, cache_s / self.o.cache_time_share, c * ratio,
                                      n_cached) if self.o.handover_time_share else n0
            mc_image, mc_rays = mc.image.reshape(-1, 3), mc.rays + probe_rays
            if self.n_mc > n0:  # the same paths' streams, extended: rays n0 .. n_mc - 1
                more = glossy_mc(self.ds, masked, self.n_mc - n0, seed=seed, sample0=n0,
                                 max_depth=self.o.max_depth,
                                 stratified=self.o.stratified_directions)
                mc_image = (n0 * mc_image + (self.n_mc - n0) * more.image.reshape(-1, 3)) \
                    / self.n_mc
                mc_rays += more.rays
            self.stage_s["mc"] = time.perf_counter() - t0
            self.handover = {"cache_s": round(cache_s, 4), "floor_rays": n0,
                             "first_batch_s": round(first_s, 4),
                             "mc_seconds_per_pixel_ray": c,
                             "cached_over_handed_path_rays": round(ratio, 6),
                             "handed_pixels": n_handed,
                             "cached_pixels": n_cached, "rays": self.n_mc}
            image[handed] = mc_image[handed]
            self.rays += mc_rays
            self.rays_by["mc"] = mc_rays
            self.traced_by["mc"] = self.n_mc * n_handed
        return image

    def _cached_path_rays(self) -> tuple:
        """(rays a path of MC on the cached pixels, rays traced): one MC ray at every
        COST_PROBE_STRIDE-th cached pixel. MC's paths are shorter there on gloss-ladder (2.49
        against 2.86 rays on the handed-over pixels at 512 px; its time a pixel and ray 0.86x,
        following the rays), so the handed-over pixels' cost alone would undervalue the cache's
        time by about 13 % and give the handed-over pixels about 3 % too few rays a second."""
        g = self.g
        px = self.pixels[self.cached][::COST_PROBE_STRIDE]
        sel = np.zeros(g.n, bool)
        sel[px] = True
        probe = dataclasses.replace(g, material=np.where(sel, g.material, -1).astype(np.int32))
        r = glossy_mc(self.ds, probe, 1, seed=derived_seed(self.seed, 8),
                      max_depth=self.o.max_depth)
        return r.rays / max(1, len(px)), r.rays


def handover_rays(floor: int, cache_s: float, mc_seconds_per_pixel_ray: float,
                  cached_pixels: int) -> int:
    """Rays a handed-over pixel gets so that the run takes what MC takes with that many rays on
    every glossy pixel: the cache's ``cache_s`` seconds are MC's time on its ``cached_pixels``,
    so n = cache_s / (c cached_pixels); within [floor, HANDOVER_MAX_FACTOR floor]. With nothing
    cached, the floor (the cache's time was only the pilot that handed everything over)."""
    if cached_pixels <= 0 or not mc_seconds_per_pixel_ray > 0:
        return int(floor)
    n = cache_s / (mc_seconds_per_pixel_ray * cached_pixels)
    return int(min(max(round(n), floor), HANDOVER_MAX_FACTOR * floor))
