"""Spatial directional radiance caching (SDRC; Gassenbauer, Krivanek, Bouatouch, EGSR 2009) of
the glossy term, batched: records placed in rounds, then directional lazy evaluation in waves
whose loop runs on the device (``kernels/sdrc.cl``).

1. Records (position, normal, validity radius) are placed on the glossy pixels in rounds
   (:func:`pyclrender.cache.records.place_records`). A new record at pixel q is seeded with M of
   q's lobe samples, traced from q; its radius is R = a d_min min(1, sigma_f) (sigma_f the lobe
   width), clamped to pixel footprints and against neighbours (design notes,
   ``shared/notes/sdrc.md``). d_min is the nearest hit of the seeds and of a few probe rays in
   the lobe widened ``probe_widening`` times (one ray each: depth 0 gives the hit distance).
   Why the minimum and the probes: with the harmonic mean of the seeds alone, a record on the
   chess board whose narrow lobe missed every piece (d = inf) got the largest radius, and served
   neighbours whose lobes do hit a piece with the black sky it saw (a bias floor, not noise).
2. A record's samples are binned in octahedral directional cells (:mod:`.sdrc_cells`), about
   M cells to its lobe; a cell is refilled until it holds K, and a record answers for a
   direction with the samples of the 2 x 2 cells around it under a bilinear hat
   (``reconstruction``). Pixels are split into interleaved waves (a seeded hash of the pixel
   index, so later waves reuse what earlier ones traced). Per wave, kernel ``sdrc_request``
   draws each pixel's N lobe directions and asks, for each direction that no record answers
   with a full cell, for one sample in the cell of its heaviest up-facing record; the host
   keeps the first K - count requests a cell (in item order: one vectorised pass), traces them
   from the record (radiance_batch) and adds them to the table; kernel ``sdrc_shade`` then
   shades the wave (:mod:`.sdrc_waves`).
3. L~(w_j) = sum_k w_k L_k(w_j) / sum_k w_k over the records whose cells hold a sample;
   L_o = 1/N sum_j f cos L~(w_j) / pdf_j. A direction that no record answers is traced from the
   pixel itself, so no pixel is left black (and a memory cap costs time, not correctness).

4. Hand-over: a material whose records would serve fewer than ``handover_pixels_per_record``
   pixels each is shaded by MC instead (sharp lobes, small images): a pilot of depth-0 probes
   decides before placement, the pixels per placed record after it. The handed-over pixels
   get the rays MC would give them at the run's total time (the cache's time counts as MC's
   on the cached pixels, at MC's measured cost a pixel and ray: :mod:`.sdrc_handover`), so
   that at equal time they are not starved by the cache's share. Below ``min_cache_cells``
   cells a lobe (low efforts) nothing is cached: the cache cannot pay in that little time.

N (directions a pixel integrates, cheap: O(1) lookups) is decoupled from M (the cache's
directional resolution) and K (samples a cell averages); ``effort`` sets all three
(:meth:`SDRC.schedule`). A pixel's N directions are a randomly shifted rank-1 lattice through its
lobe's sampling (:mod:`pyclrender.core.lattice`): unbiased, and they integrate the piecewise-
constant cell means far better than independent draws.
"""
from __future__ import annotations

import time
from typing import Optional

import numpy as np
import pyopencl as cl

from ..integrators.glossy import GlossyResult, check_secondary
from ..integrators.glossy_methods import check_effort
from ..integrators.pathtracer import DEFAULT_MAX_DEPTH
from .records import (WeightRule, check_positive, contributions, lobe_width,
                      phong_equivalent_exponent, pixel_footprint, place_records,
                      strongest, trace_padded)
from .sdrc_cells import CellTable, cell_resolution, octahedral_cell
from .sdrc_handover import HandOver
from .sdrc_lobe import derived_seed, glossy_pixels, probe_directions, sample_lobes
from .sdrc_waves import DirectionalWaves, rank_within

MAX_SAMPLES_PER_PIXEL = 4096
INITIAL_TABLE_SLOTS = 1 << 12  # blocks of cells (sdrc_cells.BLOCK_CELLS each)
RECONSTRUCTIONS = ("bilinear", "nearest")


class SDRC:
    """The SDRC glossy method (``name = "sdrc"``); options are stored, checked in estimate.

    Parameters
    ----------
    cells_per_effort : float, default 4
        M = round(cells_per_effort * effort): directional cells a lobe spans (and seeds a
        record).
    oversampling : int, default 8
        N = oversampling * M lobe directions a pixel integrates. Measured on gloss-ladder at
        512 px (effort 3, splits 8, independent directions): M = 2e, N = 8M gave relMSE 0.047 /
        0.059 on Phong 10 / Ward 0.3, M = 4e, N = 16M 0.014 / 0.023 at 2.2x the cache's time.
        With stratified directions 8 beats 16 at equal time (relMSE x time over MC's at 16 s,
        three seeds: 0.72, 0.81, 0.77 against 0.92, 0.83, 0.86); splits 4 instead of 8 gave
        0.77, 0.83, 0.78 and samples_per_cell 4 instead of 2 0.77, 0.98, 1.02.
    samples_per_cell : float, default 3
        K = max(1, round(samples_per_cell * sqrt(effort))): samples a cell averages before
        it stops being refilled. See ``splits`` for the measurement that chose 3 with
        4 splits (was 2 with 8).
    tolerance : float, default 0.7
        Cell size scale: a cell spans tolerance^2 / M of the lobe's solid angle. With the
        bilinear reconstruction finer cells pay: paired runs on gloss-ladder at 512 px (4
        seeds, fixed hand-over, splits 8, K 2), relMSE x time of the cached Phong 10 /
        Phong 30 / Ward 0.3 at 0.7 over 1.0's: 0.61 / 0.82 / 0.52 at effort 3 and 0.74 / 0.95 /
        0.75 at effort 6 (with the nearest cell 0.90 / 1.11 / 0.91 at effort 6, neutral); 0.8
        gave 0.83 / 0.86 / 0.56 at effort 3, 0.6 and 0.5 against 0.7 0.93 / 1.08 / 0.96 and
        1.00 / 1.22 / 0.86.
    radius_scale : float, default 0.5
        a in R = a d_min min(1, sigma_f).
    probe_rays : int, default 16
        Distance probes a record, in its lobe widened ``probe_widening`` times (exponent
        divided by it); 0: the seeds alone set d_min.
    probe_widening : float, default 16
    r_min_px, r_max_px : float, default 0.5 and 16
        Radius bounds in pixel footprints at the record.
    coverage : float, default 0.5
        A pixel needs this weight sum, else a record is made there.
    normal_deg : float, default 20
        Normal deviation at which a record's weight reaches 0.
    waves : int, default 4
        Interleaved pixel subsets of the directional lazy evaluation: a later wave reuses the
        cells an earlier one filled, and each wave costs a request, a fill and a shade pass.
        Paired runs on gloss-ladder at 512 px (relMSE x time of the cached Phong 10 / Phong 30
        / Ward 0.3 over 8 waves', fixed hand-over): 4 waves 0.71 / 0.90 / 0.81 at effort 3.7
        (3 seeds), 0.80 / 0.94 / 0.87 at 4.5 (6 seeds), 0.80 / 0.85 / 0.92 and 0.78 / 0.79 /
        1.35 at 6 (seeds 4-8 and 1-3); 3 waves 0.80 / 0.84 / 0.94 at 4.5, 2 0.79 / 0.86 /
        0.82 and 1 1.05 / 1.04 / 1.19 at 3.7, 16 1.27 / 1.10 / 1.16. With 4 the cache stored
        about 4 % more samples, in 11 % less to 2 % more time across these runs (fewer
        passes, more samples traced); why the error falls by more than that was not measured.
    max_records_per_pixel : int, default 4
        Only the records with the largest weights at a pixel contribute.
    handover_pixels_per_record : float, default 4
        A material whose glossy pixels number fewer than this many per record (sharp lobes:
        radii of a pixel or so, so records are hardly shared) is handed over to MC. Measured on
        gloss-ladder at 512 px, equal time: 11 and 24 pixels a record (Phong 10, Ward 0.3)
        gave 0.57 and 0.42 of MC's relMSE, 4.8 and 3.3 (Phong 30, Ward 0.1) 5.0 and 1.7 times.
        With split stored samples 4 paid against 8 (relMSE x time over MC's 0.87 / 0.94 against
        0.97 / 1.00 at 8 / 16 s). With stratified directions in both SDRC and MC, 2 also caches
        Phong 100 and Ward 0.1, which does not pay: mean over three seeds, relMSE x time over
        MC's 1.00 / 0.78 at 8 / 16 s with 2, 0.79 / 0.79 with 3 and 0.88 / 0.88 with 4 (3 and 4
        cache the same materials: their gap is the seeds' noise); Ward 0.1 cached 0.66-1.23,
        Phong 100 0.53-0.85. That was 4. With the bilinear reconstruction, tolerance 0.7 and
        splits 4 with samples_per_cell 3, 2 pays: bench glossy, two seeds, relMSE x time over
        MC's overall 0.64 / 0.60 at 8 s and 0.66 / 0.56 at 16 s with 2 against 0.82 / 0.73 and
        0.70 / 0.62 with 4; Phong 100 cached 0.43-0.64 of MC, Ward 0.1 0.41-0.76 (handed over
        0.72-1.14, MC against MC); 1.5 caches the same materials there. But on chess at
        512 px, 2 caches the light squares of the board (Ward 0.08), whose relMSE then came out
        at 2.2 times MC's at 16 s (0.077 against 0.034; overall 1.64 and 2.45 times MC's
        relMSE x time at 16 and 8 s), where 4 hands the whole board to MC. So the default stays
        4, which no scene measured here loses by.
    mc_rays_per_effort : float, default 16
        The least rays per pixel of the MC that takes the handed-over materials
        (round(this * effort)); with ``handover_time_share`` the first batch of them, whose
        time gives MC's seconds per pixel and ray. Without it, exactly these rays.
    handover_time_share : bool, default True
        Give the handed-over pixels the rays MC would give them at this run's total time: the
        cache's pixels count as costing what MC spent per pixel and ray on the handed-over
        ones scaled by the ratio of MC's rays a path there and on the handed-over ones (one
        MC ray at every COST_PROBE_STRIDE-th cached pixel measures it), so the cache's time
        t_c buys n = t_c / (c n_cached) rays a handed-over pixel
        (at least the floor above, at most HANDOVER_MAX_FACTOR times it). The whole run then
        takes what MC takes with n rays on every glossy pixel: at equal time the handed-over
        materials get MC's effort, and the cache the time MC would spend on its pixels. The
        rays follow measured time, so with a hand-over the image is not reproducible bit for
        bit (False: the fixed count above, which is). Before: 64 rays an effort, fixed, left
        the handed-over materials of gloss-ladder at 512 px 1.0-1.6x MC's relMSE (16 s).
    cache_time_share : float, default 1
        With ``handover_time_share``, the share of MC's time on the cached pixels that the
        cache is given: n = t_c / (share c n_cached). Below 1 the handed-over pixels get more
        than MC gives them at equal time and the cached ones less (the cached materials'
        error is the smaller part of the total where the cache wins: a trade to measure).
    min_cache_cells : int, default 4
        Below this many cells a lobe (M, from the effort) nothing is cached: every glossy
        pixel goes to MC with ``uncached_mc_rays_per_effort * effort`` rays, and not even the
        pilot runs. A lobe of one to three cells cannot beat MC in the little time those
        efforts leave, and the cache's fixed costs (pilot, placement, waves: 0.3-0.5 s at
        512 px) are most of it: on gloss-ladder at 512 px (idle, relMSE x time over MC's) M = 1
        (the 2 s budget) left the cached Phong 10 and Ward 0.3 at 2.05 and 1.54, M = 3 (4 s) at
        0.95 and 1.74, M = 4 and 5 at 0.54 / 0.66 and 0.53 / 0.60. 0: always cache.
    uncached_mc_rays_per_effort : float, default 64
        MC's rays a pixel per effort when nothing is cached (above, or when the pilot and
        placement hand every material over): 64, the old fixed hand-over, keeps the time of a
        run about continuous across ``min_cache_cells`` on gloss-ladder at 512 px (the
        time-shared hand-over gave 65-102 rays at efforts 0.8-1.3), which the bench's effort
        calibration needs.
    splits : int, default 4
    light_samples : int, default 1
        The secondary estimator of the cache's traced samples (stored, fallback): the mean
        of ``splits`` continuations sharing the ray, each with ``light_samples`` light samples
        at its hit (:func:`pyclrender.integrators.glossy.radiance_batch`). A stored sample
        is reused by many pixels, so its own noise is worth averaging: on gloss-ladder at
        512 px (effort 3) splits 1, 2, 4, 8 gave relMSE 0.078, 0.053, 0.047, 0.047 on Phong 10
        and 0.082, 0.069, 0.059, 0.059 on Ward 0.3 for 4-15 % more total time; 4 light samples
        instead gave 0.054 and 0.106. MC itself is best with 1, 1 (splits 2 and 4 cost it 1.3
        and 2x the relMSE at equal time: a pixel's ray is not reused). With the bilinear
        reconstruction (which pools the samples of 4 cells) and tolerance 0.7, cheaper stored
        samples and more of them a cell pay: paired runs as for ``tolerance``, relMSE x time
        of splits 4 with samples_per_cell 3 over splits 8 with 2: 0.93 / 0.90 / 0.73 at
        effort 3, about 0.8 / 0.85 / 0.67 at 4.5 and 0.91 / 0.95 / 0.80 at 6 (3 seeds); at
        4.5, against splits 4 with 3: splits 4 with 4 0.95 / 1.04 / 1.08, splits 3 with 4
        1.04 / 1.09 / 0.90, splits 2 with 4 1.11 / 1.26 / 0.88, splits 4 with 2 1.21 / 1.10 /
        1.28.
    stratified_directions : bool, default True
        A pixel's N lobe directions are the points of a randomly shifted rank-1 lattice
        (:mod:`pyclrender.core.lattice`) mapped through the lobe's sampling routine, instead of
        N independent draws: each direction alone has the lobe's distribution (unbiased), and
        together they cover the lobe evenly. What a pixel integrates is the cache's piecewise
        constant cell means, which stratification integrates far better than independent
        points do: gloss-ladder, 512 px, 16 s, side by side, relMSE of the cached Phong 10,
        Phong 30 and Ward 0.3 0.0057, 0.0065, 0.021 against 0.0115, 0.0140, 0.028. The
        hand-over's MC uses the lattice too, as the MC method does.
    reconstruction : {"bilinear", "nearest"}, default "bilinear"
        How a record answers for a direction: "nearest", the mean of the direction's own cell;
        "bilinear", the samples of the 2 x 2 cells around its octahedral position, each cell's
        weighted by the bilinear hat at the direction (sum w_c S_c / sum w_c n_c, so sparse
        cells weigh less). The cells are hashed in 4 x 4 blocks, so the four cells mostly cost
        one search. Paired runs on gloss-ladder at 512 px (same seeds, so the same records and
        samples; 4 seeds, fixed hand-over), relMSE of the cached Phong 10 / Phong 30 / Ward 0.3
        against "nearest": 0.86 / 0.94 / 0.77 at effort 6 and 0.89 / 0.91 / 0.85 at effort 3,
        with the shade stage at 0.75 s instead of 0.54 s of a 5.7 s cache. Weighting the four
        cell means by the hat alone (not by their counts) gained 0.89 / 0.99 / 0.83 at effort 6.
        A stochastic choice of one of the four by its hat weight (one lookup) raised the error
        by 19-33 %. Where a lobe spans few cells (the 128 px test scenes with every material
        cached, effort 2) "bilinear" can be the worse: 0.0017 against 0.0014.
    device_placement : bool, optional
        Search the pixel-record and record-record neighbours of placement on the device
        (a hashed grid, :mod:`.ball_pairs`) or with host kd-trees; the placement is the same.
        None (default): the device when it is a GPU, else the host. On PoCL with 2 busy cores
        the grid kernels were slower than cKDTree (chess 256 px, cache forced: placement 4.4 s
        against 2.7 s), as the kd-tree is the better CPU algorithm for radii that span 32x.
    max_samples_per_record, max_total_samples : int, optional
        Memory caps of the cells (None: no cap); requests beyond them are not traced, and the
        directions they leave unanswered are traced from the pixel.
    max_depth : int
        Path length bound of the traced rays.
    """

    name = "sdrc"

    def __init__(self, cells_per_effort: float = 4.0, oversampling: int = 8,
                 samples_per_cell: float = 3.0, tolerance: float = 0.7,
                 radius_scale: float = 0.5, probe_rays: int = 16, probe_widening: float = 16.0,
                 r_min_px: float = 0.5, r_max_px: float = 16.0,
                 coverage: float = 0.5, normal_deg: float = 20.0, waves: int = 4,
                 max_records_per_pixel: int = 4, handover_pixels_per_record: float = 4.0,
                 mc_rays_per_effort: float = 16.0, handover_time_share: bool = True,
                 cache_time_share: float = 1.0, min_cache_cells: int = 4,
                 uncached_mc_rays_per_effort: float = 64.0,
                 splits: int = 4, light_samples: int = 1,
                 stratified_directions: bool = True, reconstruction: str = "bilinear",
                 device_placement: Optional[bool] = None,
                 max_samples_per_record: Optional[int] = None,
                 max_total_samples: Optional[int] = None,
                 max_depth: int = DEFAULT_MAX_DEPTH):
        self.cells_per_effort = cells_per_effort
        self.oversampling = oversampling
        self.samples_per_cell = samples_per_cell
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
        self.handover_pixels_per_record = handover_pixels_per_record
        self.mc_rays_per_effort = mc_rays_per_effort
        self.handover_time_share = handover_time_share
        self.cache_time_share = cache_time_share
        self.min_cache_cells = min_cache_cells
        self.uncached_mc_rays_per_effort = uncached_mc_rays_per_effort
        self.splits = splits
        self.light_samples = light_samples
        self.stratified_directions = stratified_directions
        self.reconstruction = reconstruction
        self.device_placement = device_placement
        self.max_samples_per_record = max_samples_per_record
        self.max_total_samples = max_total_samples
        self.max_depth = max_depth

    def _check(self) -> None:
        if not (isinstance(self.handover_pixels_per_record, (int, float, np.integer, np.floating))
                and not isinstance(self.handover_pixels_per_record, bool)
                and 0 <= self.handover_pixels_per_record < np.inf):
            raise ValueError("handover_pixels_per_record must be a finite number >= 0, got "
                             f"{self.handover_pixels_per_record!r}")
        for name in ("cells_per_effort", "samples_per_cell", "tolerance", "radius_scale",
                     "mc_rays_per_effort", "cache_time_share", "uncached_mc_rays_per_effort",
                     "probe_widening", "r_min_px", "r_max_px", "coverage", "normal_deg"):
            check_positive(name, getattr(self, name))
        if not isinstance(self.handover_time_share, (bool, np.bool_)):
            raise ValueError("handover_time_share must be True or False, got "
                             f"{self.handover_time_share!r}")
        for name in ("waves", "max_depth", "max_records_per_pixel", "oversampling"):
            check_positive(name, getattr(self, name), integer=True)
        if self.reconstruction not in RECONSTRUCTIONS:
            raise ValueError(f"reconstruction must be one of {', '.join(RECONSTRUCTIONS)}, got "
                             f"{self.reconstruction!r}")
        for name in ("probe_rays", "min_cache_cells"):
            v = getattr(self, name)
            if not (isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v >= 0):
                raise ValueError(f"{name} must be an integer >= 0, got {v!r}")
        check_secondary(self.splits, self.light_samples)
        for name in ("max_samples_per_record", "max_total_samples"):
            check_positive(name, getattr(self, name), integer=True, allow_none=True)
        if self.r_min_px > self.r_max_px:
            raise ValueError(f"r_min_px ({self.r_min_px}) must not exceed r_max_px "
                             f"({self.r_max_px})")

    @property
    def max_effort(self) -> float:
        """The largest effort whose directions a pixel stay within MAX_SAMPLES_PER_PIXEL (the
        equal-time harness never asks for more: a fast hand-over at a tiny size once calibrated
        past it)."""
        return (MAX_SAMPLES_PER_PIXEL // int(self.oversampling) - 0.5) / self.cells_per_effort

    def schedule(self, effort: float) -> tuple:
        """(M, N, K) for ``effort``: cells a lobe, directions a pixel, samples a cell."""
        e = check_effort(effort)
        m = max(1, int(round(self.cells_per_effort * e)))
        n = m * int(self.oversampling)
        if n > MAX_SAMPLES_PER_PIXEL:
            raise ValueError(f"effort {effort!r} asks for {n} samples per pixel, more than "
                             f"{MAX_SAMPLES_PER_PIXEL}; use a smaller effort")
        return m, n, max(1, int(round(self.samples_per_cell * np.sqrt(e))))

    def resolution(self, effort: float) -> int:
        """M, the cache's directional resolution (cells a lobe, seeds a record)."""
        return self.schedule(effort)[0]

    def samples_per_pixel(self, effort: float) -> int:
        """N, the lobe directions each pixel integrates."""
        return self.schedule(effort)[1]

    def estimate(self, dscene, gbuf, effort: float, seed: int = 0) -> GlossyResult:
        self._check()
        m, n, k = self.schedule(effort)
        t0 = time.perf_counter()
        run = _SDRCRun(self, dscene, gbuf, m, n, k, seed)
        e = check_effort(effort)
        run.n_mc = max(1, int(round(self.mc_rays_per_effort * e)))
        run.n_uncached = max(1, int(round(self.uncached_mc_rays_per_effort * e)))
        run.cache_off = m < self.min_cache_cells
        image = run.render()
        seconds = time.perf_counter() - t0
        return GlossyResult("sdrc", image.reshape(gbuf.height, gbuf.width, 3).astype(np.float32),
                            seconds, run.rays, records=run.n_records,
                            samples_per_record=run.table.samples / max(1, run.n_records),
                            hit_rate=run.hits / max(1, run.queries),
                            peak_mem_mb=run.peak_bytes / 2 ** 20, parameters=run.parameters())


class SDRCFixedHandover(SDRC):
    """SDRC whose hand-over traces a fixed ``mc_rays_per_effort * effort`` rays a pixel (64 by
    default, the count before the time-shared hand-over; ``name = "sdrc-fixed"``): reproducible
    bit for bit for a seed, and the baseline that ``bench glossy`` can run beside SDRC."""

    name = "sdrc-fixed"

    def __init__(self, mc_rays_per_effort: float = 64.0, **options):
        options.setdefault("handover_time_share", False)
        super().__init__(mc_rays_per_effort=mc_rays_per_effort, **options)


class _SDRCRun(HandOver, DirectionalWaves):
    """One estimate: the state of the cache while it is built and used."""

    def __init__(self, opts: SDRC, dscene, gbuf, m: int, n_dirs: int, k_full: int, seed: int):
        self.t_start = time.perf_counter()  # the cache's time, up to the hand-over
        self.o, self.ds, self.g, self.seed = opts, dscene, gbuf, seed
        self.m, self.n_dirs, self.k_full = m, n_dirs, k_full
        self.rt = dscene.rt
        self.scene = dscene.scene
        self.mat_records = self.scene.material_records()
        self.pixels = np.flatnonzero(glossy_pixels(self.mat_records, gbuf))
        self.rays = 0
        self.hits = self.queries = 0
        self.peak_bytes = 0
        self.rule = WeightRule(normal_deg=opts.normal_deg)
        self.table = CellTable(self.rt, INITIAL_TABLE_SLOTS)
        self.traced = np.zeros(len(self.pixels), np.int64)  # rays traced per record
        self.stored = np.zeros(len(self.pixels), np.int64)  # samples stored per record
        self.n_records = 0
        self.traced_by = {"seed": 0, "probe": 0, "miss": 0, "fallback": 0}
        self.rays_by = dict(self.traced_by)
        self.stage_s = {"placement": 0.0, "trace": 0.0, "request": 0.0, "fill": 0.0,
                        "shade": 0.0}
        self.pairs = 0
        self.sigma = np.array([lobe_width(mt) for mt in self.scene.materials])
        self.n_eq = np.array([phong_equivalent_exponent(mt) for mt in self.scene.materials])
        self.res_of_material = cell_resolution(self.n_eq, m, opts.tolerance)
        self.rec_res = np.zeros(len(self.pixels), np.int32)
        on_device = opts.device_placement
        if on_device is None:
            on_device = bool(self.rt.device.type & cl.device_type.GPU)
        self.search_rt = self.rt if on_device else None

    def _trace(self, origins, normals, dirs, ids, samples, kind: str,
               max_depth: Optional[int] = None):
        depth = self.o.max_depth if max_depth is None else max_depth
        t0 = time.perf_counter()
        L, t, rays = trace_padded(self.ds, origins, normals, dirs, ids, samples,
                                  derived_seed(self.seed, 2), depth, splits=self.o.splits,
                                  light_samples=self.o.light_samples)
        self.stage_s["trace"] += time.perf_counter() - t0
        self.rays += rays
        self.rays_by[kind] += rays
        self.traced_by[kind] += len(L)
        return L, t

    def _buf(self, a, write: bool = False):
        mf = cl.mem_flags
        a = np.ascontiguousarray(a)
        return cl.Buffer(self.rt.ctx, (mf.READ_WRITE if write else mf.READ_ONLY)
                         | mf.COPY_HOST_PTR, hostbuf=a)

    def render(self) -> np.ndarray:
        g, P = self.g, self.pixels
        image = np.zeros((g.n, 3), np.float32)
        if len(P) == 0:
            return image
        mat = g.material[P]
        if self.cache_off:  # too few cells a lobe for the cache to pay: MC, without a pilot
            self.handed_materials = np.bincount(mat, minlength=len(self.scene.materials)) > 0
        else:
            self.handed_materials = self._pilot(P, mat)
        self.cached = ~self.handed_materials[mat]
        P = self.pixels = P[self.cached]
        self.traced = self.traced[:len(P)]
        self.stored = self.stored[:len(P)]
        self.rec_res = self.rec_res[:len(P)]
        if len(P) == 0:
            self.placement = None
            self.cached = np.zeros(0, bool)
            self.d_image_host = image
            return self._hand_over(image)
        pos = g.position[P].astype(np.float64)
        nrm = g.shading_normal[P].astype(np.float64)
        fp = pixel_footprint(self.scene.camera, g.distance[P])
        t0 = time.perf_counter()
        self.placement = place_records(pos, nrm, P, self.o.r_min_px * fp, self.o.r_max_px * fp,
                                       self._create, seed=derived_seed(self.seed, 3),
                                       rule=self.rule, coverage=self.o.coverage,
                                       rt=self.search_rt)
        rec = self.placement.point_index
        self.rec_pos = pos[rec]
        self.rec_ng = g.geometric_normal[P[rec]].astype(np.float64)
        i, k, w = contributions(pos, nrm, self.rec_pos, nrm[rec], self.placement.radius,
                                self.rule, self.search_rt)
        i, k, w = strongest(i, k, w, self.o.max_records_per_pixel)
        self.stage_s["placement"] += time.perf_counter() - t0 - self.stage_s["trace"]
        order = np.lexsort((k, -w, i))  # heaviest record first within a pixel
        i, k, w = i[order], k[order], w[order]
        # hand over to MC the materials whose records are hardly shared: there the cache costs
        # more than it saves (sharp lobes: BRDF-aware radii below a pixel or two)
        mat = g.material[P]
        n_px = np.bincount(mat, minlength=len(self.scene.materials))
        n_rec = np.bincount(mat[rec], minlength=len(self.scene.materials))
        late = (n_px > 0) & (n_px < self.o.handover_pixels_per_record * np.maximum(n_rec, 1))
        self.handed_materials |= late  # the pilot's estimate was too hopeful for these
        self.cached = ~self.handed_materials[mat]
        keep = self.cached[i]
        i, k, w = i[keep], k[keep], w[keep]
        self.pairs = len(i)
        self._shade_all(i, k, w)
        return self._hand_over(self.d_image_host)

    def _create(self, idx: np.ndarray) -> np.ndarray:
        """Seed records at pixels P[idx] (ids n_records...) with M of those pixels' lobe samples
        and probe their surroundings; returns their unclamped radii."""
        k = self.n_records + np.arange(len(idx))
        self.n_records += len(idx)
        px = self.pixels[idx]
        self.rec_res[k] = self.res_of_material[self.g.material[px]]
        s = sample_lobes(self.mat_records, self.g, px, self.m, derived_seed(self.seed, 1))
        local = np.searchsorted(px, s.pixel) if np.all(np.diff(px) > 0) else \
            _index_of(px, s.pixel)
        rec = k[local]
        samples = rank_within(rec)
        L, t = self._trace(self.g.position[s.pixel], self.g.geometric_normal[s.pixel],
                           s.direction, rec, samples, "seed")
        self.traced[k] = np.bincount(local, minlength=len(idx))
        self._store(rec, s.direction, L)
        d_min = np.full(len(idx), np.inf)
        np.minimum.at(d_min, local, t)  # a miss is t = inf
        d_min = np.minimum(d_min, self._probe_distance(idx, k))
        sigma = np.minimum(1.0, self.sigma[self.g.material[px]])
        return self.o.radius_scale * d_min * sigma

    def _store(self, rec: np.ndarray, dirs: np.ndarray, L: np.ndarray) -> None:
        """Add samples to their records' cells as far as the memory caps allow (in order)."""
        keep = np.ones(len(rec), bool)
        if self.o.max_samples_per_record is not None:
            keep &= rank_within(rec) < self.o.max_samples_per_record - self.stored[rec]
        if self.o.max_total_samples is not None:
            keep &= np.cumsum(keep) <= max(0, self.o.max_total_samples - self.table.samples)
        rec, dirs, L = rec[keep], dirs[keep], L[keep]
        self.table.add(rec, octahedral_cell(dirs, self.rec_res[rec]), L)
        self.stored += np.bincount(rec, minlength=len(self.stored))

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
        # depth 0: one ray, its hit distance (what the radius needs), no light
        _, t[up] = self._trace(np.repeat(self.g.position[px], n, axis=0)[up], ng[up], dirs[up],
                               np.repeat(k, n)[up], samples[up], "probe", max_depth=0)
        return t.reshape(len(idx), n).min(axis=1)

    def parameters(self) -> dict:
        per = {}
        mats = self.g.material[self.pixels] if len(self.pixels) else np.zeros(0, np.int64)
        rec_mat = mats[self.placement.point_index] if self.n_records else mats[:0]
        lobed = glossy_pixels(self.mat_records, self.g)
        pilot = getattr(self, "pilot_pixels_per_record", np.zeros(len(self.scene.materials)))
        for mi in np.unique(self.g.material[lobed]):
            m = self.scene.materials[mi]
            r = self.placement.radius[rec_mat == mi] if self.n_records else np.zeros(0)
            res = int(self.res_of_material[mi])
            per[m.name] = {"lobe": m.lobe, "phong_equivalent_exponent":
                           round(phong_equivalent_exponent(m), 3),
                           "sigma_f": round(float(self.sigma[mi]), 5),
                           "radius_factor": round(self.o.radius_scale * min(1, self.sigma[mi]), 5),
                           "records": int((rec_mat == mi).sum()),
                           "handed_to_mc": bool(self.handed_materials[mi])
                           if hasattr(self, "handed_materials") else False,
                           "mean_radius": float(r.mean()) if len(r) else 0.0,
                           "cells_per_side": res,
                           "pilot_pixels_per_record": round(float(pilot[mi]), 3),
                           "cell_width_rad": float(2.0 * np.sqrt(np.pi) / res)}
        return {"samples_per_pixel": self.n_dirs, "directional_resolution": self.m,
                "samples_per_cell": self.k_full, "tolerance": self.o.tolerance,
                "mc_rays_per_point": getattr(self, "n_mc", 0),
                "handover_time_share": bool(self.o.handover_time_share),
                "cache_time_share": self.o.cache_time_share,
                "handover": getattr(self, "handover", {}),
                "cache_off_below_min_cells": bool(getattr(self, "cache_off", False)),
                "min_cache_cells": self.o.min_cache_cells,
                "splits": self.o.splits, "light_samples": self.o.light_samples,
                "stratified_directions": bool(self.o.stratified_directions),
                "reconstruction": self.o.reconstruction,
                "device_placement": self.search_rt is not None,
                "handover_pixels_per_record": self.o.handover_pixels_per_record,
                "radius_scale": self.o.radius_scale, "probe_rays": self.o.probe_rays,
                "probe_widening": self.o.probe_widening, "waves": self.o.waves,
                "max_samples_per_record": self.o.max_samples_per_record,
                "max_total_samples": self.o.max_total_samples,
                "stored_samples": int(self.table.samples), "cells": int(self.table.cells),
                "cell_blocks": int(self.table.used),
                "lookups": self.queries, "traced": dict(self.traced_by),
                "rays_by_purpose": dict(self.rays_by),
                "seconds_by_stage": {k: round(v, 4) for k, v in self.stage_s.items()},
                "records_per_pixel": round(self.pairs / max(1, len(self.pixels)), 3),
                "materials": per}


def _index_of(sorted_or_not: np.ndarray, values: np.ndarray) -> np.ndarray:
    order = np.argsort(sorted_or_not, kind="stable")
    return order[np.searchsorted(sorted_or_not[order], values)]
