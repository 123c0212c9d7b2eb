"""Spatial directional radiance caching (SDRC; Gassenbauer, Krivanek, Bouatouch, EGSR 2009) of
the glossy term, batched: records placed in rounds, then directional lazy evaluation in waves.

1. Records (position, normal, validity radius) are placed on the glossy pixels in rounds
   (:func:`pyclrender.cache.records.place_records`). A new record at pixel q is seeded with q's own
   lobe samples, traced from q; its radius is R = a d_min min(1, sigma_f) (sigma_f the lobe
   width), clamped to pixel footprints and against neighbours (design notes,
   ``shared/notes/sdrc.md``). d_min is the nearest hit of the seeds and of a few probe rays in
   the lobe widened ``probe_widening`` times (traced one bounce deep, for the distance only).
   Why the minimum and the probes: with the harmonic mean of the seeds alone, a record on the
   chess board whose narrow lobe missed every piece (d = inf) got the largest radius, and served
   neighbours whose lobes do hit a piece with the black sky it saw: the board's reflections of
   the pieces came out 40-70% too dark at every effort (a bias floor, not noise).
2. Pixels are split into interleaved waves (by a seeded hash of the pixel index, so later waves
   reuse what earlier ones traced). For each lobe sample w_j of a pixel and each record k with
   positive weight whose tangent plane w_j is above, the record's stored sample nearest to w_j
   is reused when within the tolerance alpha_j = kappa sqrt(Omega_j / pi), Omega_j =
   1 / (M pdf_j) the solid angle the sample stands for at the cache's directional resolution M;
   misses are deduplicated per record in octahedral cells of size alpha_j, traced from p_k in
   one batch (radiance_batch) and stored. With ``miss_policy="all"`` (the paper) every
   contributing record traces its misses; with "best" (default) a direction is traced only
   when no record holds it, in the record of largest weight.
3. L~(w_j) = sum_k w_k L_k(w_j) / sum_k w_k over the records that gave a value;
   L_o = 1/N sum_j f cos L~(w_j) / pdf_j. A direction that no record can see is traced from
   the pixel itself, so no pixel is left black.

``effort`` sets M = round(samples_per_effort * effort) (and N = oversampling * M samples per
pixel): through alpha_j it sets the directional density, so the samples per record, of the cache.
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np

from ..integrators.glossy import GlossyResult
from ..integrators.glossy_methods import check_effort
from ..integrators.pathtracer import DEFAULT_MAX_DEPTH
from .records import (WeightRule, check_positive, contributions, lobe_width,
                      phong_equivalent_exponent, pixel_footprint, place_records,
                      point_priorities, strongest, trace_padded)
from .sdrc_lobe import derived_seed, glossy_pixels, probe_directions, sample_lobes
from .sdrc_ltree import LTreeStore, cell_keys, octahedral_cells

MAX_SAMPLES_PER_PIXEL = 4096
_FALLBACK_ID = 1 << 31  # ray stream ids of pixel fallbacks, apart from record ids


def expand_pairs(pair_pixel: np.ndarray, start: np.ndarray, count: np.ndarray) -> tuple:
    """Cross every (pixel, record) pair with its pixel's sample rows start..start+count.

    Returns (pair index, sample row) per query, in pair order then sample order.
    """
    c = count[pair_pixel]
    pair = np.repeat(np.arange(len(pair_pixel)), c)
    offset = np.arange(len(pair)) - np.repeat(np.cumsum(c) - c, c)
    return pair, start[pair_pixel][pair] + offset


def rank_within(groups: np.ndarray) -> np.ndarray:
    """0, 1, 2, ... within each group value, in array order."""
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    rank = np.empty(len(g), np.int64)
    rank[order] = np.arange(len(g)) - np.searchsorted(g, g, side="left")
    return rank


class SDRC:
    """The SDRC glossy method (``name = "sdrc"``); options are stored, checked in estimate.

    Parameters
    ----------
    samples_per_effort : float, default 8
        Directional resolution M of the cache per unit of effort: the tolerance is set as if
        each pixel drew M lobe samples, and records are seeded with M.
    oversampling : int, default 1
        Pixels shade with N = oversampling * M lobe samples (more directions per pixel for
        the same tolerance; on gloss-ladder at 128 x 64 it did not pay per ray, so off).
    tolerance : float, default 1.5
        kappa of the angular tolerance alpha_j = kappa sqrt(Omega_j / pi), Omega_j =
        1 / (M pdf_j).
    radius_scale : float, default 0.5
        a in R = a d_min min(1, sigma_f).
    probe_rays : int, default 16
        Distance probes a record, in its lobe widened ``probe_widening`` times (exponent
        divided by it); 0: the seeds alone set d_min.
    probe_widening : float, default 16
        Exponent divisor of the probe lobe (16: four times the lobe's angular width).
    r_min_px, r_max_px : float, default 0.5 and 16
        Radius bounds in pixel footprints at the record. Below one footprint a record serves
        only its own pixel: on sharp lobes the BRDF-aware radius is that small, and a larger
        floor turned parallax into visible bias (Phong 1000 on gloss-ladder).
    coverage : float, default 0.5
        A pixel needs this weight sum, else a record is made there.
    normal_deg : float, default 20
        Normal deviation at which a record's weight reaches 0.
    waves : int, default 8
        Interleaved pixel subsets of the directional lazy evaluation.
    miss_policy : {"best", "all"}, default "best"
        "all" traces a miss in every contributing record (the paper's lazy evaluation per
        L-tree); "best" averages the records that hold a sample within tolerance and traces
        only where none does, in the record of largest weight (at most one ray a direction).
    max_records_per_pixel : int, default 4
        Only the records with the largest weights at a pixel contribute (each costs lookups and
        misses).
    max_samples_per_record, max_total_samples : int, optional
        Memory caps of the L-trees (None: no cap).
    lookup : {"device", "host"}, default "device"
        Where the L-tree searches run: kernel ``ltree_nearest`` or a host kd-tree (same
        results up to fp32 rounding of near ties).
    max_depth : int
        Path length bound of the traced rays.
    """

    name = "sdrc"

    def __init__(self, samples_per_effort: float = 8.0, oversampling: int = 1,
                 tolerance: float = 1.5,
                 radius_scale: float = 0.5, probe_rays: int = 16, probe_widening: float = 16.0,
                 r_min_px: float = 0.5, r_max_px: float = 16.0,
                 coverage: float = 0.5, normal_deg: float = 20.0, waves: int = 8,
                 max_records_per_pixel: int = 4, miss_policy: str = "best",
                 max_samples_per_record: Optional[int] = None,
                 max_total_samples: Optional[int] = None, lookup: str = "device",
                 max_depth: int = DEFAULT_MAX_DEPTH):
        self.samples_per_effort = samples_per_effort
        self.oversampling = oversampling
        self.tolerance = tolerance
        self.radius_scale = radius_scale
        self.probe_rays = probe_rays
        self.probe_widening = probe_widening
        self.r_min_px = r_min_px
        self.r_max_px = r_max_px
        self.coverage = coverage
        self.normal_deg = normal_deg
        self.waves = waves
        self.max_records_per_pixel = max_records_per_pixel
        self.miss_policy = miss_policy
        self.max_samples_per_record = max_samples_per_record
        self.max_total_samples = max_total_samples
        self.lookup = lookup
        self.max_depth = max_depth

    def _check(self) -> None:
        for name in ("samples_per_effort", "tolerance", "radius_scale", "probe_widening",
                     "r_min_px", "r_max_px", "coverage", "normal_deg"):
            check_positive(name, getattr(self, name))
        for name in ("waves", "max_depth", "max_records_per_pixel", "oversampling"):
            check_positive(name, getattr(self, name), integer=True)
        if not (isinstance(self.probe_rays, (int, np.integer)) and not isinstance(
                self.probe_rays, bool) and self.probe_rays >= 0):
            raise ValueError(f"probe_rays must be an integer >= 0, got {self.probe_rays!r}")
        for name in ("max_samples_per_record", "max_total_samples"):
            check_positive(name, getattr(self, name), integer=True, allow_none=True)
        if self.lookup not in ("device", "host"):
            raise ValueError(f"lookup must be 'device' or 'host', got {self.lookup!r}")
        if self.miss_policy not in ("best", "all"):
            raise ValueError(f"miss_policy must be 'best' or 'all', got {self.miss_policy!r}")
        if self.r_min_px > self.r_max_px:
            raise ValueError(f"r_min_px ({self.r_min_px}) must not exceed r_max_px "
                             f"({self.r_max_px})")

    def resolution(self, effort: float) -> int:
        """M, the cache's directional resolution (seed rays per record) for ``effort``."""
        return max(1, int(round(self.samples_per_effort * check_effort(effort))))

    def samples_per_pixel(self, effort: float) -> int:
        n = self.resolution(effort) * int(self.oversampling)
        if n > MAX_SAMPLES_PER_PIXEL:
            raise ValueError(f"effort {effort!r} asks for {n} samples per pixel, more than "
                             f"{MAX_SAMPLES_PER_PIXEL}; use a smaller effort")
        return n

    def estimate(self, dscene, gbuf, effort: float, seed: int = 0) -> GlossyResult:
        self._check()
        n_dirs = self.samples_per_pixel(effort)
        t0 = time.perf_counter()
        run = _SDRCRun(self, dscene, gbuf, n_dirs, self.resolution(effort), seed)
        image = run.render()
        seconds = time.perf_counter() - t0
        return GlossyResult("sdrc", image.reshape(gbuf.height, gbuf.width, 3).astype(np.float32),
                            seconds, run.rays, records=run.n_records,
                            samples_per_record=run.store.size / max(1, run.n_records),
                            hit_rate=run.hits / max(1, run.queries),
                            peak_mem_mb=run.peak_bytes / 2 ** 20, parameters=run.parameters())


class _SDRCRun:
    """One estimate: the state of the cache while it is built and used."""

    def __init__(self, opts: SDRC, dscene, gbuf, n_dirs: int, resolution: int, seed: int):
        self.o, self.ds, self.g, self.n_dirs, self.seed = opts, dscene, gbuf, n_dirs, seed
        self.m = resolution
        self.scene = dscene.scene
        self.mat_records = self.scene.material_records()
        self.pixels = np.flatnonzero(glossy_pixels(self.mat_records, gbuf))
        self.rays = 0
        self.hits = self.queries = 0
        self.peak_bytes = 0
        self.rule = WeightRule(normal_deg=opts.normal_deg)
        self.store = LTreeStore(len(self.pixels), opts.max_samples_per_record,
                                opts.max_total_samples,
                                rt=dscene.rt if opts.lookup == "device" else None)
        self.traced = np.zeros(len(self.pixels), np.int64)  # rays traced per record
        self.n_records = 0
        self.traced_by = {}
        self.pairs = 0

    def _trace(self, origins, normals, dirs, ids, samples, kind: str,
               max_depth: Optional[int] = None):
        L, t, rays = trace_padded(self.ds, origins, normals, dirs, ids, samples,
                                  derived_seed(self.seed, 2), max_depth or self.o.max_depth)
        self.rays += rays
        self.traced_by[kind] = self.traced_by.get(kind, 0) + len(L)
        return L, t

    def render(self) -> np.ndarray:
        g, P = self.g, self.pixels
        image = np.zeros((g.n, 3))
        self.image = image
        if len(P) == 0:
            return image
        S = self.s = sample_lobes(self.mat_records, g, P, self.n_dirs, derived_seed(self.seed, 1))
        local = np.searchsorted(P, S.pixel)  # sample row -> index into P
        self.count = np.bincount(local, minlength=len(P))
        self.start = np.cumsum(self.count) - self.count
        self.sigma = np.array([lobe_width(m) for m in self.scene.materials])
        self.n_eq = np.array([phong_equivalent_exponent(m) for m in self.scene.materials])
        pos = g.position[P].astype(np.float64)
        nrm = g.shading_normal[P].astype(np.float64)
        fp = pixel_footprint(self.scene.camera, g.distance[P])
        self.placement = place_records(pos, nrm, P, self.o.r_min_px * fp, self.o.r_max_px * fp,
                                       self._create, seed=derived_seed(self.seed, 3),
                                       rule=self.rule, coverage=self.o.coverage)
        rec = self.placement.point_index
        self.rec_pos, self.rec_nrm = pos[rec], nrm[rec]
        self.rec_ng = g.geometric_normal[P[rec]].astype(np.float64)
        i, k, w = contributions(pos, nrm, self.rec_pos, self.rec_nrm, self.placement.radius,
                                self.rule)
        i, k, w = strongest(i, k, w, self.o.max_records_per_pixel)
        self.pairs = len(i)
        wave = np.floor(point_priorities(P, derived_seed(self.seed, 4)) * self.o.waves)
        for v in range(self.o.waves):
            sel = wave[i] == v
            self._wave(i[sel], k[sel], w[sel], np.flatnonzero(wave == v), image)
        return image

    def _create(self, idx: np.ndarray) -> np.ndarray:
        """Seed records at pixels P[idx] (ids n_records...) with those pixels' lobe samples."""
        k = self.n_records + np.arange(len(idx))
        self.n_records += len(idx)
        pair, row = expand_pairs(np.arange(len(idx)), self.start[idx], self.count[idx])
        first = self.s.slot[row] < self.m  # the first M of the pixel's samples seed it
        pair, row = pair[first], row[first]
        rec = k[pair]
        P = self.pixels
        p = self.g.position[P[idx]][pair]
        ng = self.g.geometric_normal[P[idx]][pair]
        samples = rank_within(rec)
        L, t = self._trace(p, ng, self.s.direction[row], rec, samples, "seed")
        self.traced[k] = np.bincount(pair, minlength=len(idx))
        self.store.insert(rec, self.s.direction[row], L, t)
        d_min = np.full(len(idx), np.inf)
        np.minimum.at(d_min, pair, t)  # a miss is t = inf
        d_min = np.minimum(d_min, self._probe_distance(idx, k))
        sigma = np.minimum(1.0, self.sigma[self.g.material[P[idx]]])
        return self.o.radius_scale * d_min * sigma

    def _probe_distance(self, idx: np.ndarray, k: np.ndarray) -> np.ndarray:
        """Nearest hit of the probe rays of new records k at pixels P[idx] (inf: none hit)."""
        n = int(self.o.probe_rays)
        if n == 0 or len(idx) == 0:
            return np.full(len(idx), np.inf)
        px = self.pixels[idx]
        expo = np.maximum(1.0, self.n_eq[self.g.material[px]] / self.o.probe_widening)
        dirs = probe_directions(self.g, px, expo, n).reshape(-1, 3)
        ng = np.repeat(self.g.geometric_normal[px].astype(np.float64), n, axis=0)
        up = np.einsum("ij,ij->i", dirs, ng) > 1e-4  # a probe cannot leave below the surface
        t = np.full(len(dirs), np.inf)
        # their own sample indices (from 2**30) keep them apart from the seeds' and misses'
        samples = (1 << 30) + np.tile(np.arange(n), len(idx))
        _, t[up] = self._trace(np.repeat(self.g.position[px], n, axis=0)[up], ng[up], dirs[up],
                               np.repeat(k, n)[up], samples[up], "probe", max_depth=1)
        return t.reshape(len(idx), n).min(axis=1)

    def _wave(self, pi, pk, pw, wave_pixels, image) -> None:
        """Directional lazy evaluation for the pixel-record pairs (pi, pk, pw) of one wave."""
        S, n = self.s, self.n_dirs
        pair, row = expand_pairs(pi, self.start, self.count)
        k, w = pk[pair], pw[pair]
        d = S.direction[row]
        up = np.einsum("ij,ij->i", d, self.rec_ng[k]) > 1e-4
        pair, row, k, w, d = pair[up], row[up], k[up], w[up], d[up]
        alpha = np.minimum(0.5, self.o.tolerance * np.sqrt(1.0 / (self.m * S.pdf[row] * np.pi)))
        idx, ang = self.store.nearest(k, d)
        hit = ang <= alpha
        value = np.zeros((len(k), 3))
        value[hit] = self.store.radiance[idx[hit]]
        use = hit.copy()  # the queries that give a value
        if self.o.miss_policy == "all":
            miss = np.flatnonzero(~hit)
        else:  # "best": a direction no record can answer is traced in its heaviest record only
            answered = np.bincount(row[hit], minlength=len(S.pixel)) > 0
            order = np.lexsort((-w, row))
            first = order[np.r_[True, row[order][1:] != row[order][:-1]]] if len(order) else order
            miss = np.sort(first[~answered[row[first]]])
        use[miss] = True
        if len(miss):
            key = cell_keys(k[miss], octahedral_cells(d[miss], alpha[miss]))
            _, rep, inv = np.unique(key, return_index=True, return_inverse=True)
            rep = miss[rep]
            kr = k[rep]
            samples = self.traced[kr] + rank_within(kr)
            L, t = self._trace(self.rec_pos[kr], self.rec_ng[kr], d[rep], kr, samples, "miss")
            np.add.at(self.traced, kr, 1)
            self.store.insert(kr, d[rep], L, t)
            value[miss] = L[inv.reshape(-1)]
        self.hits += int(hit.sum())
        self.queries += len(k)
        num = np.zeros((len(S.pixel), 3))
        den = np.zeros(len(S.pixel))
        np.add.at(num, row[use], w[use, None] * value[use])
        np.add.at(den, row[use], w[use])
        self.peak_bytes = max(self.peak_bytes, self.store.nbytes() + 120 * len(k))
        # this wave's sample rows, and those no record could look up
        rows = np.flatnonzero(np.isin(S.pixel, self.pixels[wave_pixels]))
        orphan = rows[den[rows] <= 0]
        L_tilde = np.zeros((len(S.pixel), 3))
        good = rows[den[rows] > 0]
        L_tilde[good] = num[good] / den[good, None]
        if len(orphan):
            px = S.pixel[orphan]
            L, _ = self._trace(self.g.position[px], self.g.geometric_normal[px],
                               S.direction[orphan], _FALLBACK_ID + px, S.slot[orphan],
                               "fallback")
            L_tilde[orphan] = L
        np.add.at(image, S.pixel[rows], S.weight[rows] * L_tilde[rows] / n)

    def parameters(self) -> dict:
        per = {}
        mats = self.g.material[self.pixels] if len(self.pixels) else np.zeros(0, np.int64)
        rec_mat = mats[self.placement.point_index] if self.n_records else mats[:0]
        alpha = np.zeros(0)
        if hasattr(self, "s"):
            alpha = np.minimum(0.5, self.o.tolerance * np.sqrt(1.0 / (self.m * self.s.pdf * np.pi)))
            row_mat = self.g.material[self.s.pixel]
        for mi in np.unique(mats):
            m = self.scene.materials[mi]
            r = self.placement.radius[rec_mat == mi] if self.n_records else np.zeros(0)
            a = alpha[row_mat == mi] if len(alpha) else alpha
            per[m.name] = {"lobe": m.lobe, "phong_equivalent_exponent":
                           round(phong_equivalent_exponent(m), 3),
                           "sigma_f": round(float(self.sigma[mi]), 5),
                           "radius_factor": round(self.o.radius_scale * min(1, self.sigma[mi]), 5),
                           "records": int((rec_mat == mi).sum()),
                           "mean_radius": float(r.mean()) if len(r) else 0.0,
                           "median_tolerance_rad": float(np.median(a)) if len(a) else 0.0}
        return {"samples_per_pixel": self.n_dirs, "directional_resolution": self.m,
                "tolerance": self.o.tolerance, "miss_policy": self.o.miss_policy,
                "lookup": self.o.lookup,
                "radius_scale": self.o.radius_scale, "probe_rays": self.o.probe_rays,
                "probe_widening": self.o.probe_widening, "waves": self.o.waves,
                "max_samples_per_record": self.o.max_samples_per_record,
                "max_total_samples": self.o.max_total_samples,
                "stored_samples": self.store.size, "lookups": self.queries,
                "traced": dict(self.traced_by),
                "records_per_pixel": round(self.pairs / max(1, len(self.pixels)), 3),
                "materials": per}
