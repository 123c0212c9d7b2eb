"""SDRC's directional lazy evaluation, wave by wave (the loop of ``kernels/sdrc.cl``).

Per wave, ``sdrc_request`` draws each pixel's N lobe directions (a shifted lattice, or
independent draws) and asks, for each direction that no record answers with a full cell, for one
sample in the cell of its heaviest up-facing record; the host keeps the first K - count requests
a cell (in item order: one vectorised pass), traces them from the record and adds them to the
table (:meth:`DirectionalWaves._fill`); ``sdrc_shade`` then shades the wave. Mixed into the run
of :mod:`.sdrc`, whose state it reads and updates.
"""
from __future__ import annotations

import time

import numpy as np
import pyopencl as cl

from ..core.lattice import lattice_generator
from ..core.launch import global_size
from ..core.rng import split_seed
from .records import point_priorities
from .sdrc_lobe import derived_seed

_LAUNCH_QUANTUM = 4096  # global sizes rounded up to it: PoCL compiles a variant per shape
# sdrc_shade reuses the slots sdrc_request found (False: it searches every pair again; the
# image is the same, only slower: tests compare the two)
REUSE_REQUEST_SLOTS = True


def rank_within(groups: np.ndarray) -> np.ndarray:
    """0, 1, 2, ... within each group value, in array order."""
    order = np.argsort(groups, kind="stable")
    g = groups[order]
    rank = np.empty(len(g), np.int64)
    rank[order] = np.arange(len(g)) - np.searchsorted(g, g, side="left")
    return rank


class DirectionalWaves:
    """The waves' part of an SDRC run: request, fill and shade, on the device."""

    def _shade_all(self, pi: np.ndarray, pk: np.ndarray, pw: np.ndarray) -> None:
        g, rt, N = self.g, self.rt, self.n_dirs
        P = self.pixels
        lo, hi = split_seed(derived_seed(self.seed, 5))
        gb = [self._buf(a) for a in (g.position, g.shading_normal, g.geometric_normal, g.wo,
                                     g.material)]
        d_rec_ng = self._buf(self.rec_ng[:self.n_records].astype(np.float32))
        d_rec_res = self._buf(self.rec_res[:self.n_records])
        d_image = self._buf(np.zeros((g.n, 3), np.float32), write=True)
        d_rays = self._buf(np.zeros(g.n, np.uint32), write=True)
        wave = np.floor(point_priorities(P, derived_seed(self.seed, 4)) * self.o.waves)
        largest = int(np.bincount(wave.astype(np.int64), minlength=self.o.waves).max())
        cap = global_size(largest * N, (_LAUNCH_QUANTUM,))
        d_n = self._buf(np.zeros(1, np.int32), write=True)
        mf = cl.mem_flags
        d_item, d_rec, d_cell = (cl.Buffer(rt.ctx, mf.READ_WRITE, 4 * cap) for _ in range(3))
        d_dir = cl.Buffer(rt.ctx, mf.READ_WRITE, 12 * cap)
        # the request's lobe samples and slots, per (pixel, direction), for the shade kernel
        max_pairs = max(1, int(self.o.max_records_per_pixel))
        # sdrc_request writes every entry of the items it covers and shade reads only those, so
        # these need no initial contents (tests: the image equals searching again, on PoCL)
        d_item_dir, d_item_wt = (self.rt.scratch(12 * cap) for _ in range(2))
        d_item_slot = self.rt.scratch(4 * max_pairs * cap)
        d_stats = cl.Buffer(rt.ctx, mf.READ_WRITE, 12 * global_size(largest, (_LAUNCH_QUANTUM,)))
        request = rt.kernel("sdrc.cl", "sdrc_request")
        lattice_g = lattice_generator(N) if self.o.stratified_directions else 0
        shade = rt.kernel("sdrc.cl", "sdrc_shade")
        scene_args = self.ds.args()
        for v in range(self.o.waves):
            wl = np.flatnonzero((wave == v) & self.cached)  # indices into P, ascending
            if len(wl) == 0:
                continue
            sel = wave[pi] == v
            wi, wk, ww = pi[sel], pk[sel], pw[sel]
            start = np.concatenate([[0], np.cumsum(np.bincount(np.searchsorted(wl, wi),
                                                               minlength=len(wl)))])
            pix = [self._buf(P[wl].astype(np.int32)), *gb, self._buf(start.astype(np.int32)),
                   self._buf(wk.astype(np.int32)), self._buf(ww.astype(np.float32)),
                   d_rec_ng, d_rec_res]
            t_hi, t_lo, mask, t_sum, t_count = self.table.device_args()
            t0 = time.perf_counter()
            cl.enqueue_copy(rt.queue, d_n, np.zeros(1, np.int32))  # a copy: see Runtime.scratch
            n_items = len(wl) * N
            request(rt.queue, (global_size(n_items, (_LAUNCH_QUANTUM,)),), None, *scene_args,
                    np.int32(len(wl)), np.int32(N), *pix, t_hi, t_lo, mask, t_sum, t_count,
                    np.int32(self.k_full), np.uint32(lattice_g), np.uint32(lo), np.uint32(hi),
                    d_n, d_item, d_rec,
                    d_cell, d_dir, np.int32(max_pairs), d_item_dir, d_item_wt, d_item_slot)
            n_req = np.empty(1, np.int32)
            cl.enqueue_copy(rt.queue, n_req, d_n)
            t1 = time.perf_counter()
            self.stage_s["request"] += t1 - t0
            traced_before = self.stage_s["trace"]
            capacity_before = self.table.capacity
            self._fill(int(n_req[0]), d_item, d_rec, d_cell, d_dir)
            t2 = time.perf_counter()
            self.stage_s["fill"] += t2 - t1 - (self.stage_s["trace"] - traced_before)
            t_hi, t_lo, mask, t_sum, t_count = self.table.device_args()  # it may have grown
            shade(rt.queue, (global_size(len(wl), (_LAUNCH_QUANTUM,)),), None, *scene_args,
                  np.int32(len(wl)), np.int32(N), *pix, t_hi, t_lo, mask, t_sum, t_count,
                  np.uint32(lo), np.uint32(hi), np.int32(self.o.max_depth),
                  np.int32(self.o.splits), np.int32(self.o.light_samples),
                  np.int32(max_pairs), d_item_dir, d_item_wt, d_item_slot,
                  # a grown table was rebuilt: the request's slots no longer hold their keys
                  np.int32(REUSE_REQUEST_SLOTS and self.table.capacity == capacity_before),
                  np.int32(self.o.reconstruction == "bilinear"),
                  d_image, d_rays, d_stats)
            stats = np.empty((len(wl), 3), np.int32)
            cl.enqueue_copy(rt.queue, stats, d_stats)
            self.queries += int(stats[:, 0].sum())
            self.hits += int(stats[:, 1].sum())
            self.traced_by["fallback"] += int(stats[:, 2].sum())
            self.stage_s["shade"] += time.perf_counter() - t2
            self.peak_bytes = max(self.peak_bytes,
                                  self.table.nbytes() + (48 + 4 * max_pairs) * cap)
        image = np.empty((g.n, 3), np.float32)
        rays = np.empty(g.n, np.uint32)
        cl.enqueue_copy(rt.queue, image, d_image)
        cl.enqueue_copy(rt.queue, rays, d_rays)
        fallback_rays = int(rays.sum(dtype=np.int64))
        self.rays += fallback_rays
        self.rays_by["fallback"] += fallback_rays
        self.d_image_host = image

    def _fill(self, n_req: int, d_item, d_rec, d_cell, d_dir) -> None:
        """Trace the first K - count requests of each cell (in item order) and store them."""
        if n_req == 0:
            return
        rt = self.rt
        item = np.empty(n_req, np.int32)
        rec = np.empty(n_req, np.int32)
        cell = np.empty(n_req, np.uint32)
        dirs = np.empty((n_req, 3), np.float32)
        for a, b in ((item, d_item), (rec, d_rec), (cell, d_cell), (dirs, d_dir)):
            cl.enqueue_copy(rt.queue, a, b)
        order = np.argsort(item, kind="stable")  # the atomics' order is not deterministic
        rec, cell, dirs = rec[order].astype(np.int64), cell[order], dirs[order]
        key = (rec << 32) | cell.astype(np.int64)
        uk, first, inv = np.unique(key, return_index=True, return_inverse=True)
        _, have = self.table.mean(rec[first], cell[first])
        need = self.k_full - have[inv.reshape(-1)]
        keep = rank_within(key) < need
        rec, dirs = rec[keep], dirs[keep].astype(np.float64)
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        samples = self.traced[rec] + rank_within(rec)
        L, _ = self._trace(self.rec_pos[rec], self.rec_ng[rec], dirs, rec, samples, "miss")
        self.traced += np.bincount(rec, minlength=len(self.traced))
        self._store(rec, dirs, L)
