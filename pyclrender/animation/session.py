"""Relighting a precomputed animation: open a ``NAME.dti`` once, then ``frame(t, lights)`` often.

Per frame, all on the device (kernels/dti.cl): direct light at the gathers for that frame's
geometry (shadow rays in one launch), its projection once per cluster onto the run-time bases,
a dot product of k coefficients per view sample, and direct light at the view samples. The
frame's geometry, view samples and coefficients are uploaded when the frame is first shown and
kept (``cache_frames`` of them).

Near-light fall-back: when a light sits close to a surface, a few gathers carry most of the
light and the run-time compression's error at those columns dominates the frame. When the
hottest gathers (N / 64 of them, from 2 to ``hot_gathers``) hold more than ``hot_share`` of the
gathers' power, their columns are computed exactly for this frame (one batch of shadow rays)
and the compressed transfer is corrected at those columns. Columns are cached one by one per
frame, so a light dragged across a wall traces only the gathers that newly became hot.
``dense=True`` relights from the stored reconstructed rows (``keep_rows``) instead, each row its
own "cluster": the reference without run-time compression.
"""
from __future__ import annotations

import time
from collections import OrderedDict

import numpy as np
import pyopencl as cl

from ..device import Runtime
from ..scene import load_scene
from .entries import (FrameBuffers, haar_light_device, launch, project_device,
                      project_scratch_bytes)
from .haar import basis_at, padded_length
from .samples import Gathers, gather_frame
from .storage import DTIFileError, DTIStore


class DTISession:
    """The run time of animation relighting for one NAME.dti folder."""

    def __init__(self, rt: Runtime, path, scene=None, dense: bool = False,
                 cache_frames: int = 64, hot_gathers: int = 16, hot_share: float = 0.25):
        self.rt = rt
        self.store = DTIStore.open(path)
        p = self.store.meta["params"]
        self.params = p
        self.frames = list(p["frames"])
        self.aliases = {int(k): int(v) for k, v in self.store.meta.get("aliases", {}).items()}
        self.width, self.height, self.n_gathers = p["width"], p["height"], p["gathers"]
        if scene is None:
            try:
                scene = load_scene(p["source"] or p["scene"])
            except Exception as exc:   # the scene moved or changed: say which
                raise DTIFileError(f"{self.store.path}: cannot reload its scene "
                                   f"{p['source'] or p['scene']!r}: {exc}") from None
        if scene.name != p["scene"]:
            raise DTIFileError(f"{self.store.path}: made for scene {p['scene']!r}, "
                               f"given {scene.name!r}")
        from .precompute import scene_digest
        from .samples import GATHER_SAMPLER
        if p.get("gather_sampler") != GATHER_SAMPLER:   # G or the gathers changed since
            raise DTIFileError(f"{self.store.path}: made with gathers "
                               f"{p.get('gather_sampler')!r}, this version uses "
                               f"{GATHER_SAMPLER!r}; precompute again")
        if p.get("scene_digest") != scene_digest(scene):
            raise DTIFileError(f"{self.store.path}: the scene {p['scene']!r} changed since the "
                               f"precompute (its geometry or materials differ); precompute again")
        self.scene = scene.with_resolution(self.width, self.height)
        gz = self.store.load_npz("gathers.npz")
        self.gathers = Gathers(gz["tri"], gz["bary"], gz["weight"], gz["key"])
        if int(self.gathers.tri.max()) >= self.scene.n_triangles:
            raise DTIFileError(f"{self.store.path}: its gathers name triangles the scene "
                               f"{self.scene.name!r} does not have (the scene changed)")
        self.dense = dense
        if dense and not p.get("keep_rows"):
            raise DTIFileError(f"{self.store.path}: dense relighting needs a precompute with "
                               f"keep_rows")
        mf = cl.mem_flags
        if not dense:
            tb = self.store.load("tbasis.npy")
            self.tbasis = tb
            self.n_clusters, self.n_basis = tb.shape[0], tb.shape[1]
            self.d_basis = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=tb)
            self.d_proj = rt.scratch(12 * tb.shape[0] * tb.shape[1])
            self.d_partial = rt.scratch(project_scratch_bytes(tb.shape[0] * tb.shape[1],
                                                              tb.shape[2]))
        n = self.width * self.height
        # the sparse Haar residual of the run-time model (format version 2; none in 1)
        self.n_res = 0 if dense else int(self.store.meta.get("derived", {}).get("t_residual", 0))
        self.n_haar = padded_length(self.n_gathers)
        self.d_hwork = rt.scratch(12 * self.n_haar)
        self.d_hlight = rt.scratch(12 * self.n_haar)
        self.d_grad = rt.scratch(12 * self.n_gathers)
        self.d_vdirect = rt.scratch(12 * n)
        self.d_ind = rt.scratch(12 * n)
        self.d_beauty = rt.scratch(12 * n)
        self._cache = OrderedDict()
        self.cache_frames = int(cache_frames)
        self.last_ms = {}
        for name in ("dti_project_partial", "dti_project_sum", "dti_shade", "dti_direct",
                     "dti_pairs", "dti_haar_light"):
            rt.kernel("dti.cl", name)          # built at open, not inside the first frame's time
        self.hot_gathers, self.hot_share = int(hot_gathers), float(hot_share)
        self._hot = OrderedDict()
        self.hot_frames = 0
        self._hot_frames_kept = 4                  # frames whose exact columns are kept
        self._hot_columns_kept = 8 * self.hot_gathers   # columns kept a frame

    def check_frame(self, t: int) -> int:
        if t not in self.frames:
            raise DTIFileError(f"{self.store.path}: frame {t} was not precomputed (frames "
                               f"{self.frames[0]}..{self.frames[-1]})")
        return t

    def _frame(self, t: int) -> tuple:
        t = self.aliases.get(t, t)      # a held pose shares its first frame's data
        if t in self._cache:
            self._cache.move_to_end(t)
            return self._cache[t]
        fs = self.scene.at_frame(t)
        views = self.store.load(f"views_{t:05d}.npy")
        fbuf = FrameBuffers(self.rt, fs, views, gather_frame(fs, self.scene, self.gathers))
        mf = cl.mem_flags
        ro = mf.READ_ONLY | mf.COPY_HOST_PTR
        colour = self.store.load(f"colour_{t:05d}.npy")
        labels = self.store.load(f"labels_{t:05d}.npy")
        if self.dense:
            rows = np.ascontiguousarray(self.store.load(f"rows_{t:05d}.npy"), np.float32)
            coef = np.zeros((len(labels), 1), np.float32)
            extra = {"d_rows": cl.Buffer(self.rt.ctx, ro, hostbuf=rows),
                     "d_proj": self.rt.scratch(12 * len(rows)),
                     "d_partial": self.rt.scratch(project_scratch_bytes(len(rows),
                                                                        self.n_gathers)),
                     "n_coef": 0}
            labels = np.where(labels >= 0, np.arange(len(labels)), -1).astype(np.int32)
        else:
            coef = np.ascontiguousarray(self.store.load(f"coef_{t:05d}.npy"), np.float32)
            extra = {"n_coef": coef.shape[1]}
            if coef.shape[1] == 0:
                coef = np.zeros((len(labels), 1), np.float32)
        if self.n_res:
            ridx, rval, rscale = self.store.residual_half(t)
            ridx = np.ascontiguousarray(ridx, np.uint16)
            rval = np.ascontiguousarray(rval, np.float16)
            rscale = np.ascontiguousarray(rscale, np.float32)
            if ridx.shape != (len(labels), self.n_res) or rval.shape != ridx.shape or \
                    rscale.shape != (len(labels),):
                raise DTIFileError(f"{self.store.path}: ridx_{t:05d}.npy / rval_{t:05d}.npy / "
                                   f"rscale_{t:05d}.npy have shapes {ridx.shape} / "
                                   f"{rval.shape} / {rscale.shape}, expected "
                                   f"{(len(labels), self.n_res)} and {(len(labels),)}")
        else:
            ridx, rval = np.zeros((len(labels), 1), np.uint16), np.zeros((len(labels), 1),
                                                                         np.float16)
            rscale = np.zeros(len(labels), np.float32)
        extra["d_ridx"] = cl.Buffer(self.rt.ctx, ro, hostbuf=ridx)
        extra["d_rval"] = cl.Buffer(self.rt.ctx, ro, hostbuf=rval)
        extra["d_rscale"] = cl.Buffer(self.rt.ctx, ro, hostbuf=rscale)
        bufs = {"fb": fbuf, "d_labels": cl.Buffer(self.rt.ctx, ro, hostbuf=labels),
                "d_coef": cl.Buffer(self.rt.ctx, ro, hostbuf=coef),
                "d_colour": cl.Buffer(self.rt.ctx, ro, hostbuf=np.ascontiguousarray(
                    colour, np.float32)), **extra}
        self._cache[t] = bufs
        while len(self._cache) > self.cache_frames:
            self._cache.popitem(last=False)
        return bufs

    def _hot_columns(self, t: int, b: dict):
        """(rows, correction (rows, 3)) of the near-light fall-back, or None when the gathers'
        power is not concentrated."""
        fbuf = b["fb"]
        rad = np.empty((self.n_gathers, 3), np.float32)
        cl.enqueue_copy(self.rt.queue, rad, self.d_grad)
        power = rad.mean(axis=1).astype(np.float64) * fbuf.gflat[:, 6]
        total = power.sum()
        m = int(np.clip(self.n_gathers // 64, 2, self.hot_gathers))   # a few percent at most
        J = np.sort(np.argpartition(-power, m - 1)[:m])
        if not total > 0 or power[J].sum() <= self.hot_share * total:
            return None
        self.hot_frames += 1
        hot = self._hot_frame(t, fbuf)
        cols = hot["cols"]
        new = [int(j) for j in J if int(j) not in cols]
        if new:   # a dragged light changes the set a few gathers at a time: trace only those
            rows, k = hot["rows"], len(new)
            rr, cc = np.repeat(rows, k), np.tile(np.asarray(new), len(rows))
            G, V = fbuf.pairs(rr, cc)
            exact = (G * V).reshape(len(rows), k).astype(np.float64)
            # the new columns of every cluster's basis first, then per row: (R, K + 1, k)
            tb = self.tbasis[:, :, new].astype(np.float64)[hot["labels"]]
            approx = tb[:, 0] + np.einsum("rk,rkm->rm", hot["coef"], tb[:, 1:])
            for i, j in enumerate(new):
                if self.n_res:      # what the row's sparse residual adds at column j
                    approx[:, i] += np.einsum("rm,rm->r", hot["rval"],
                                              basis_at(hot["ridx"], self.n_haar, [j])[..., 0])
                cols[j] = exact[:, i] - approx[:, i]
            while len(cols) > self._hot_columns_kept:
                cols.popitem(last=False)
        for j in J:
            cols.move_to_end(int(j))
        diff = np.stack([cols[int(j)] for j in J], axis=1)                  # (R, m)
        return hot["rows"], (hot["colour"] * (diff @ rad[J].astype(np.float64))).astype(
            np.float32)

    def _hot_frame(self, t: int, fbuf) -> dict:
        """The near-light fall-back's state of frame ``t``: its rows, their labels, coefficients
        and colours, and the exact-minus-compressed columns computed so far (least recently used
        dropped first; a few frames kept)."""
        t = self.aliases.get(t, t)
        hot = self._hot.get(t)
        if hot is None:
            rows = np.flatnonzero(fbuf.vmat >= 0)
            hot = {"rows": rows, "cols": OrderedDict(),
                   "labels": self.store.load(f"labels_{t:05d}.npy")[rows],
                   "coef": self.store.load(f"coef_{t:05d}.npy")[rows].astype(np.float64),
                   "colour": self.store.load(f"colour_{t:05d}.npy")[rows].astype(np.float64)}
            if self.n_res:
                ridx, rval = self.store.residual(t)
                hot["ridx"], hot["rval"] = ridx[rows], rval[rows].astype(np.float64)
            self._hot[t] = hot
            while len(self._hot) > self._hot_frames_kept:
                self._hot.popitem(last=False)
        self._hot.move_to_end(t)
        return hot

    def frame(self, t: int, lights) -> dict:
        """Layers ``direct``, ``indirect``, ``beauty`` (H, W, 3) float32 of frame ``t``."""
        self.check_frame(t)
        t0 = time.perf_counter()
        b = self._frame(t)
        t1 = time.perf_counter()
        fbuf = b["fb"]
        q = self.rt.queue
        fbuf.direct_device(lights, t, "gather", self.d_grad)
        hot = None if self.dense else self._hot_columns(t, b)
        if self.dense:
            project_device(self.rt, fbuf.n_views, self.n_gathers, b["d_rows"], self.d_grad,
                           b["d_partial"], b["d_proj"])
            proj = b["d_proj"]
        else:
            project_device(self.rt, self.n_clusters * self.n_basis, self.n_gathers,
                           self.d_basis, self.d_grad, self.d_partial, self.d_proj)
            proj = self.d_proj
        if self.n_res:
            haar_light_device(self.rt, self.n_gathers, self.d_grad, self.d_hwork, self.d_hlight)
        fbuf.direct_device(lights, t, "view", self.d_vdirect)
        n = fbuf.n_views
        launch(self.rt, self.rt.kernel("dti.cl", "dti_shade"), n, np.uint32(n),
               np.uint32(b["n_coef"]), b["d_labels"], b["d_coef"], b["d_colour"], proj,
               self.d_vdirect, np.uint32(self.n_res), b["d_ridx"], b["d_rval"], b["d_rscale"],
               self.d_hlight, self.d_ind, self.d_beauty)
        out = {}
        for name, buf in (("direct", self.d_vdirect), ("indirect", self.d_ind),
                          ("beauty", self.d_beauty)):
            a = np.empty((n, 3), np.float32)
            cl.enqueue_copy(q, a, buf)
            out[name] = a.reshape(self.height, self.width, 3)
        if hot is not None:
            rows, delta = hot
            for name in ("indirect", "beauty"):
                flat = out[name].reshape(-1, 3)
                flat[rows] += delta
        t2 = time.perf_counter()
        self.last_ms = {"upload_ms": 1e3 * (t1 - t0), "frame_ms": 1e3 * (t2 - t1)}
        return out
