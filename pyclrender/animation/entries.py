"""Tensor entries, direct light and the run-time shading of ``kernels/dti.cl``, and their numpy
references (numpy + Embree for the rays).

A :class:`FrameBuffers` holds one frame on the device: its BVH, view samples and gathers. Entries
come back as G (float32, the exact geometric factor) and V (uint8 visibility); T = G V.
Batches are sized from the device's allocation limit, so the full tensor is never formed.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import pyopencl as cl

from ..accel.bvh import build_bvh, triangle_soup
from ..accel.device_bvh import DeviceBVH
from ..core.brdf import brdf_eval_numpy
from ..core.launch import global_size, local_size_for
from ..core.frame import frame_numpy, to_local_numpy
from ..device import Runtime
from ..integrators.device_scene import RAY_EPS
from .haar import haar_rows, padded_length
from .lights import light_table

# Entries a launch computes at most (bounded below by the device's allocation limit too).
MAX_BATCH = 1 << 24
# Every launch uses this work-group size, the global size rounded up to it (the kernels guard
# their ends): left to PoCL, the work-group size follows the global size's factors, and PoCL
# compiles the kernel again (~0.3 s) for each new one, and a prime-ish size gets groups of 1.
LOCAL_SIZE = 64


def launch(rt: Runtime, knl, n: int, *args) -> None:
    """Enqueue ``knl`` over at least ``n`` work-items in groups of LOCAL_SIZE (nothing if n = 0)."""
    if n <= 0:
        return
    limit = knl.get_work_group_info(cl.kernel_work_group_info.WORK_GROUP_SIZE, rt.device)
    ls = local_size_for(rt, knl, min(LOCAL_SIZE, int(limit)))
    knl(rt.queue, (global_size(n, ls),), ls, *args)


def pack_views(views: np.ndarray) -> tuple:
    """VIEW_DTYPE records -> (float32 (P, 12), int32 materials (P,)) as the kernels read them."""
    flat = np.concatenate([views["position"], views["normal"], views["geo_normal"], views["wo"]],
                          axis=1).astype(np.float32)
    return np.ascontiguousarray(flat), np.ascontiguousarray(views["material"], np.int32)


def pack_gathers(g: dict) -> np.ndarray:
    out = np.zeros((len(g["position"]), 8), np.float32)
    out[:, :3], out[:, 3:6], out[:, 6] = g["position"], g["normal"], g["weight"]
    return out


def row_colour(materials, views: np.ndarray) -> np.ndarray:
    """The rgb factor of each view sample's BRDF, (kd + ks) / mean(kd + ks): the kernels carry
    the mean over rgb, so T's colour is exact when kd and ks have one chroma (Lambert: always)."""
    kd = np.array([m.diffuse for m in materials] + [(0, 0, 0)], np.float64)
    ks = np.array([m.specular for m in materials] + [(0, 0, 0)], np.float64)
    c = kd + ks
    mean = c.mean(axis=1, keepdims=True)
    c = np.divide(c, mean, out=np.zeros_like(c), where=mean > 0)
    return c[views["material"]].astype(np.float32)   # material -1 takes the zero row


# Pairs closer than sqrt(NEAR_FIELD A_j) (4 gather spacings) take the exact form factor of the
# gather's patch instead of the point formula (kernels/dti.cl, dti_patch): the two differ by
# about 2 % at the switch and the point formula's error falls as A_j / r^2 beyond it.
NEAR_FIELD = 16.0


class FrameBuffers:
    """One frame on the device: BVH, view samples, gathers, material table."""

    def __init__(self, rt: Runtime, frame_scene, views: np.ndarray, gathers: dict,
                 near_field: float = NEAR_FIELD, bvh=None):
        """``bvh``: the frame's host BVH (:func:`pyclrender.accel.bvh.build_bvh`) if already
        built (a pass over the frames again), else built here. ``near_field``: pairs with
        r^2 < near_field A_j take the gather's patch form factor (see kernels/dti.cl)."""
        mf = cl.mem_flags
        ro = mf.READ_ONLY | mf.COPY_HOST_PTR
        self.rt = rt
        self.scene = frame_scene
        if bvh is None:
            bvh = build_bvh(triangle_soup(frame_scene.vertices, frame_scene.triangles))
        self.host_bvh = bvh
        self.bvh = DeviceBVH(rt, bvh)
        self.views, self.gathers = views, gathers
        vflat, vmat = pack_views(views)
        self.n_views, self.n_gathers = len(views), len(gathers["position"])
        self.vflat, self.vmat, self.gflat = vflat, vmat, pack_gathers(gathers)
        self.d_view = cl.Buffer(rt.ctx, ro, hostbuf=vflat)
        self.d_vmat = cl.Buffer(rt.ctx, ro, hostbuf=vmat)
        self.d_gath = cl.Buffer(rt.ctx, ro, hostbuf=self.gflat)
        self.d_mat = cl.Buffer(rt.ctx, ro, hostbuf=frame_scene.material_records())
        self.gather_mat = (None if "material" not in gathers
                           else np.ascontiguousarray(gathers["material"], np.int32))
        self.d_gmat = (None if self.gather_mat is None else
                       cl.Buffer(rt.ctx, ro, hostbuf=self.gather_mat))
        self.near_field = float(near_field)

    def _batch(self, per_item: int) -> int:
        limit = int(self.rt.device.max_mem_alloc_size) // 4 // max(per_item, 1)
        return max(1, min(MAX_BATCH, limit))

    def rows(self, rows: np.ndarray, trace: bool = True) -> tuple:
        """Full rows: (G (len(rows), N) float32, V uint8 or None)."""
        rows = np.ascontiguousarray(rows, np.int32)
        n, N = len(rows), self.n_gathers
        G = np.zeros((n, N), np.float32)
        V = np.zeros((n, N), np.uint8) if trace else None
        if n == 0:
            return G, V
        knl = self.rt.kernel("dti.cl", "dti_rows")
        step = max(1, self._batch(1) // N)
        mf = cl.mem_flags
        q = self.rt.queue
        for s in range(0, n, step):
            part = rows[s:s + step]
            m = len(part) * N
            d_rows = cl.Buffer(self.rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=part)
            d_g = cl.Buffer(self.rt.ctx, mf.WRITE_ONLY, 4 * m)
            d_v = cl.Buffer(self.rt.ctx, mf.WRITE_ONLY, max(m, 4))
            launch(self.rt, knl, m, np.uint32(len(part)), np.uint32(N), d_rows, self.d_view,
                   self.d_vmat, self.d_gath, self.d_mat, self.bvh.nodes, self.bvh.verts,
                   np.float32(self.near_field), np.float32(RAY_EPS), np.int32(trace), d_g, d_v)
            cl.enqueue_copy(q, G[s:s + len(part)], d_g)
            if trace:
                cl.enqueue_copy(q, V[s:s + len(part)], d_v)
        return G, V

    def _slot(self, name: str, nbytes: int) -> cl.Buffer:
        """A buffer kept between calls, grown when too small (see RowKernels._slot)."""
        slots = self.__dict__.setdefault("_slots", {})
        buf = slots.get(name)
        if buf is None or buf.size < nbytes:
            buf = slots[name] = self.rt.scratch(max(int(nbytes), 4))
        return buf

    def rows_g_device(self, rows: np.ndarray) -> tuple:
        """G of full rows left on the device: (d_rows int32 (n,), d_g float32 (n, N)), valid
        until the next call; the caller bounds n * N (one launch)."""
        rows = np.ascontiguousarray(rows, np.int32)
        n, N = len(rows), self.n_gathers
        d_rows, d_g = self._slot("rows", rows.nbytes), self._slot("g", 4 * n * N)
        if n:
            cl.enqueue_copy(self.rt.queue, d_rows, rows)
        launch(self.rt, self.rt.kernel("dti.cl", "dti_rows"), n * N, np.uint32(n), np.uint32(N),
               d_rows, self.d_view, self.d_vmat, self.d_gath, self.d_mat, self.bvh.nodes,
               self.bvh.verts, np.float32(self.near_field), np.float32(RAY_EPS), np.int32(0), d_g,
               self._slot("no_v", 4))                         # v_out: not written (trace 0)
        return d_rows, d_g

    def chosen_device(self, d_rows, n: int, S: int, d_cols, d_use):
        """V (uint8 (n, S), on the device until the next call) of the entries
        (rows[b], cols[b, m]) where use."""
        d_v = self._slot("chosen", n * S)
        launch(self.rt, self.rt.kernel("dti.cl", "dti_chosen"), n * S, np.uint32(n),
               np.uint32(S), d_rows, d_cols, d_use, self.d_view, self.d_vmat, self.d_gath,
               self.d_mat, self.bvh.nodes, self.bvh.verts, np.float32(self.near_field),
               np.float32(RAY_EPS), d_v)
        return d_v

    def pairs(self, rows: np.ndarray, cols: np.ndarray) -> tuple:
        """Scattered entries: (G (n,) float32, V (n,) uint8)."""
        rows = np.ascontiguousarray(rows, np.int32)
        cols = np.ascontiguousarray(cols, np.int32)
        n = len(rows)
        G, V = np.zeros(n, np.float32), np.zeros(n, np.uint8)
        if n == 0:
            return G, V
        knl = self.rt.kernel("dti.cl", "dti_pairs")
        step = self._batch(4)
        mf = cl.mem_flags
        ro = mf.READ_ONLY | mf.COPY_HOST_PTR
        q = self.rt.queue
        for s in range(0, n, step):
            sl = slice(s, min(n, s + step))
            m = sl.stop - sl.start
            d_r = cl.Buffer(self.rt.ctx, ro, hostbuf=rows[sl])
            d_c = cl.Buffer(self.rt.ctx, ro, hostbuf=cols[sl])
            d_g = cl.Buffer(self.rt.ctx, mf.WRITE_ONLY, 4 * m)
            d_v = cl.Buffer(self.rt.ctx, mf.WRITE_ONLY, max(m, 4))
            launch(self.rt, knl, m, np.uint32(m), d_r, d_c, self.d_view, self.d_vmat,
                   self.d_gath, self.d_mat, self.bvh.nodes, self.bvh.verts,
                   np.float32(self.near_field), np.float32(RAY_EPS), d_g, d_v)
            cl.enqueue_copy(q, G[sl], d_g)
            cl.enqueue_copy(q, V[sl], d_v)
        return G, V

    def direct(self, lights, t: float, at: str) -> np.ndarray:
        """Direct light (rgb, float32) at the view samples (``at="view"``: reflected to the eye)
        or the gathers (``at="gather"``: diffuse radiance leaving them)."""
        n = self.n_views if at == "view" else self.n_gathers
        out = np.zeros((n, 3), np.float32)
        cl.enqueue_copy(self.rt.queue, out, self.direct_device(lights, t, at))
        return out

    def direct_device(self, lights, t: float, at: str, out: Optional[cl.Buffer] = None):
        """:meth:`direct` left on the device: the (n, 3) float32 buffer ``out`` (made if None)."""
        mf = cl.mem_flags
        ro = mf.READ_ONLY | mf.COPY_HOST_PTR
        table = light_table(lights, t)
        if at == "view":
            n, pts, stride, mat, diffuse = self.n_views, self.d_view, 12, self.d_vmat, 0
        elif at == "gather":
            if self.gather_mat is None:
                raise ValueError("gathers were given without their materials ('material')")
            n, pts, stride, diffuse = self.n_gathers, self.d_gath, 8, 1
            mat = self.d_gmat
        else:
            raise ValueError(f"at must be 'view' or 'gather', got {at!r}")
        d_l = cl.Buffer(self.rt.ctx, ro, hostbuf=table)
        # held until this call comes again (its launch long done by then), not released while
        # the launch may still be queued (see shade_device)
        self.__dict__.setdefault("_light_tables", {})[at] = d_l
        d_out = out if out is not None else self.rt.scratch(12 * n)
        knl = self.rt.kernel("dti.cl", "dti_direct")
        launch(self.rt, knl, n, np.uint32(n), pts, np.int32(stride), mat, np.int32(diffuse),
               self.d_mat, d_l, np.int32(len(lights)), self.bvh.nodes, self.bvh.verts,
               np.float32(RAY_EPS), d_out)
        return d_out


# ---------------------------------------------------------------- numpy + Embree references

def _rays(vflat, gflat, rows, cols, eps=RAY_EPS):
    x, ng = vflat[rows, 0:3].astype(np.float64), vflat[rows, 6:9].astype(np.float64)
    y = gflat[cols, 0:3].astype(np.float64)
    w = y - x
    r = np.linalg.norm(w, axis=1)
    w = w / np.maximum(r, 1e-300)[:, None]
    scale = eps * (1 + np.abs(x).max(axis=1))
    o = x + np.where(np.einsum("ij,ij->i", w, ng) >= 0, scale, -scale)[:, None] * ng
    scale_j = eps * (1 + np.abs(y).max(axis=1))
    tmax = np.linalg.norm(y - o, axis=1) * (1 - 1e-4) - scale_j
    return o, w, tmax


def patch_numpy(x, n, y, nj, a) -> np.ndarray:
    """pi x the form factor from points x (unit normals n) (M, 3) to the squares of area a (M,)
    centred at y in the planes of the unit normals nj, edges along frame_numpy(nj), clipped to
    n . (p - x) >= 0 (dti_patch's reference): Lambert's contour formula on the clipped polygon."""
    x, n, y, nj = (np.asarray(v, np.float64) for v in (x, n, y, nj))
    M = len(x)
    f = frame_numpy(nj)
    h = 0.5 * np.sqrt(np.asarray(a, np.float64))[:, None]
    t, b, c = f[:, 0] * h, f[:, 1] * h, y - x
    p = np.stack([c - t - b, c + t - b, c + t + b, c - t + b], axis=1)         # (M, 4, 3)
    d = np.einsum("mkj,mj->mk", p, n)
    # Sutherland-Hodgman against one plane, in fixed slots (vertex k, then edge k's crossing)
    slots, valid = np.zeros((M, 8, 3)), np.zeros((M, 8), bool)
    for k in range(4):
        k1 = (k + 1) % 4
        cross = (d[:, k] >= 0) != (d[:, k1] >= 0)
        s = d[:, k] / np.where(cross, d[:, k] - d[:, k1], 1.0)
        slots[:, 2 * k], valid[:, 2 * k] = p[:, k], d[:, k] >= 0
        slots[:, 2 * k + 1] = p[:, k] + s[:, None] * (p[:, k1] - p[:, k])
        valid[:, 2 * k + 1] = cross
    order = np.argsort(~valid, axis=1, kind="stable")                   # kept slots first, in order
    q = np.take_along_axis(slots, order[:, :, None], axis=1)
    m = valid.sum(axis=1)
    length = np.linalg.norm(q, axis=2)
    u = q / np.maximum(length, 1e-300)[:, :, None]
    total = np.zeros(M)
    for k in range(8):
        k1 = np.where(k + 1 < m, k + 1, 0)
        v, l1 = u[np.arange(M), k1], length[np.arange(M), k1]
        e = np.cross(u[:, k], v)
        el = np.linalg.norm(e, axis=1)
        ang = np.arctan2(el, np.einsum("ij,ij->i", u[:, k], v))
        live = (k < m) & (length[:, k] > 0) & (l1 > 0) & (el > 0)
        total += np.where(live, ang * np.einsum("ij,ij->i", e, n) / np.maximum(el, 1e-300), 0.0)
    return 0.5 * np.abs(total)


def widened_numpy(table: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Material records (one a pair) with their glossy lobe widened by a gather's footprint of
    solid angle ``omega`` (dti_widen's reference)."""
    t = table.copy()
    om = np.asarray(omega, np.float64)
    ph = (t["lobe"] == 1) & (t["exponent"] > 0)
    t["exponent"][ph] = 1.0 / (1.0 / t["exponent"][ph].astype(np.float64) + om[ph] / (4 * np.pi))
    wg = (t["lobe"] == 2) | (t["lobe"] == 3)
    t["alpha"][wg] = np.sqrt(t["alpha"][wg].astype(np.float64) ** 2 + om[wg] / (8 * np.pi))
    return t


def geometry_numpy(materials_table, vflat, vmat, gflat, rows, cols,
                   near_field: float = NEAR_FIELD, widen: bool = True) -> np.ndarray:
    """G of the pairs (rows[k], cols[k]) in float64 (dti_geometry's reference)."""
    rows, cols = np.asarray(rows), np.asarray(cols)
    x = vflat[rows, 0:3].astype(np.float64)
    ns, ng, wo = (vflat[rows, a:a + 3].astype(np.float64) for a in (3, 6, 9))
    y, nj = gflat[cols, 0:3].astype(np.float64), gflat[cols, 3:6].astype(np.float64)
    w = y - x
    r2 = np.einsum("ij,ij->i", w, w)
    w = w / np.sqrt(np.maximum(r2, 1e-300))[:, None]
    ci, cj = np.einsum("ij,ij->i", ns, w), -np.einsum("ij,ij->i", nj, w)
    m = vmat[rows]
    ok = (m >= 0) & (r2 > 0) & (ci > 0) & (cj > 0) & (np.einsum("ij,ij->i", ng, w) > 0)
    out = np.zeros(len(rows))
    if not ok.any():
        return out
    basis = frame_numpy(ns[ok] / np.linalg.norm(ns[ok], axis=1, keepdims=True))
    wi_l = to_local_numpy(basis, w[ok])
    wo_l = to_local_numpy(basis, wo[ok] / np.linalg.norm(wo[ok], axis=1, keepdims=True))
    a = gflat[cols[ok], 6].astype(np.float64)
    table, idx = material_table_numpy(materials_table), m[ok]
    if widen:
        table = widened_numpy(table[idx], np.minimum(a * cj[ok] / r2[ok], 2 * np.pi))
        idx = np.arange(len(idx))
    fr = brdf_eval_numpy(table, idx, wi_l / np.linalg.norm(wi_l, axis=1)[:, None],
                         wo_l / np.linalg.norm(wo_l, axis=1)[:, None]).mean(axis=1)
    geo = ci[ok] * cj[ok] * a / r2[ok]
    near = r2[ok] < near_field * a
    if near.any():
        k = np.flatnonzero(ok)[near]
        geo[near] = patch_numpy(x[k], ns[k], y[k], nj[k], a[near])
    out[ok] = fr * geo
    return out


EMBREE_TMIN = 1e-4


def visibility_embree(tris: np.ndarray, vflat, gflat, rows, cols) -> np.ndarray:
    """V of the pairs by Embree on the same shadow rays (1 = unoccluded); 0 where tmax <= 0.

    Embree (through embreex, tnear fixed at 0) reports hits at t = 0 for origins this close to a
    surface, so its rays start ``EMBREE_TMIN`` further along (our kernel needs no such margin)."""
    from ..accel.embree import EmbreeBackend

    o, w, tmax = _rays(vflat, gflat, np.asarray(rows), np.asarray(cols))
    vis = np.zeros(len(o), np.uint8)
    ok = tmax > 0
    if ok.any():
        vis[ok] = ~EmbreeBackend(tris).any_hit(o[ok].astype(np.float32), w[ok].astype(np.float32),
                                               EMBREE_TMIN, tmax[ok].astype(np.float32))
    return vis


@dataclass
class ShadeInputs:
    """What :func:`shade_numpy` needs for one frame."""

    labels: np.ndarray      # (P,) cluster of each view sample, -1 for none
    coef: np.ndarray        # (P, K)
    colour: np.ndarray      # (P, 3)
    basis: np.ndarray       # (C, K + 1, N): mean first
    radiance: np.ndarray    # (N, 3) gathers' outgoing radiance
    direct: np.ndarray      # (P, 3)
    ridx: Optional[np.ndarray] = None   # (P, m) uint16: sparse Haar residual (:mod:`.haar`)
    rval: Optional[np.ndarray] = None   # (P, m) float16 over rscale (:func:`.haar.quantize`)
    rscale: Optional[np.ndarray] = None  # (P,) float32


PROJECT_CHUNK = 128      # DTI_CHUNK of kernels/dti.cl


def project_scratch_bytes(n_rows: int, n_gathers: int) -> int:
    """Bytes of the partial sums :func:`project_device` needs for ``n_rows`` basis rows."""
    return 12 * n_rows * (-(-n_gathers // PROJECT_CHUNK))


def project_device(rt: Runtime, n_rows: int, n_gathers: int, d_basis, d_radiance, d_partial,
                   d_proj) -> None:
    """proj (n_rows, 3) = basis (n_rows, N) @ radiance (N, 3) on the device: dti_project_partial
    then dti_project_sum (``d_partial`` of :func:`project_scratch_bytes`)."""
    n_chunks = -(-n_gathers // PROJECT_CHUNK)
    launch(rt, rt.kernel("dti.cl", "dti_project_partial"), n_rows * n_chunks, np.uint32(n_rows),
           np.uint32(n_gathers), d_basis, d_radiance, d_partial)
    launch(rt, rt.kernel("dti.cl", "dti_project_sum"), n_rows, np.uint32(n_rows),
           np.uint32(n_gathers), d_partial, d_proj)


def haar_light_device(rt: Runtime, n_gathers: int, d_radiance, d_work, d_haar) -> None:
    """haar (Nh, 3) = the Haar coefficients of the gathers' light (N, 3) on the device
    (dti_haar_light; ``d_work`` and ``d_haar`` of 12 Nh bytes, Nh = haar.padded_length(N))."""
    launch(rt, rt.kernel("dti.cl", "dti_haar_light"), 3, np.uint32(n_gathers),
           np.uint32(padded_length(n_gathers)), d_radiance, d_work, d_haar)


def shade_numpy(s: ShadeInputs) -> tuple:
    """(indirect, beauty) (P, 3) float64: the reference of the projection + dti_shade."""
    proj = np.einsum("ckj,jr->ckr", s.basis.astype(np.float64), s.radiance.astype(np.float64))
    ok = s.labels >= 0
    ind = np.zeros((len(s.labels), 3))
    p = proj[s.labels[ok]]
    val = p[:, 0] + np.einsum("ik,ikr->ir", s.coef[ok].astype(np.float64), p[:, 1:])
    if s.ridx is not None and s.ridx.shape[1]:
        N = s.radiance.shape[0]
        hl = haar_rows(np.asarray(s.radiance, np.float64).T, padded_length(N)).T   # (Nh, 3)
        rval = s.rval[ok].astype(np.float64) * np.asarray(s.rscale, np.float64)[ok, None]
        val += np.einsum("im,imr->ir", rval, hl[s.ridx[ok]])
    ind[ok] = val * s.colour[ok]
    return ind, ind + s.direct


def shade_device(rt: Runtime, s: ShadeInputs) -> tuple:
    """(indirect, beauty) (P, 3) float32 by project_device and dti_shade (one-off buffers; the
    run-time session keeps its buffers on the device instead)."""
    mf = cl.mem_flags
    ro = mf.READ_ONLY | mf.COPY_HOST_PTR
    C, K1, N = s.basis.shape
    P = len(s.labels)
    buf = lambda a, dt: cl.Buffer(rt.ctx, ro, hostbuf=np.ascontiguousarray(a, dt))  # noqa: E731
    # every buffer made (and held) before the first launch: buffers made or released between
    # launches were seen to make Oclgrind flag fully written buffers as uninitialised
    d_basis, d_rad = buf(s.basis, np.float32), buf(s.radiance, np.float32)
    d_proj = rt.scratch(12 * C * K1)
    d_partial = rt.scratch(project_scratch_bytes(C * K1, N))
    ind, beauty = np.zeros((P, 3), np.float32), np.zeros((P, 3), np.float32)
    d_ind = cl.Buffer(rt.ctx, mf.WRITE_ONLY, ind.nbytes)
    d_b = cl.Buffer(rt.ctx, mf.WRITE_ONLY, beauty.nbytes)
    coef = s.coef if s.coef.size else np.zeros((P, 1), np.float32)
    d_lab, d_coef = buf(s.labels, np.int32), buf(coef, np.float32)
    d_col, d_dir = buf(s.colour, np.float32), buf(s.direct, np.float32)
    n_res = 0 if s.ridx is None else s.ridx.shape[1]
    ridx = s.ridx if n_res else np.zeros((P, 1), np.uint16)
    rval = s.rval if n_res else np.zeros((P, 1), np.float16)
    rscale = s.rscale if n_res else np.zeros(P, np.float32)
    d_ridx, d_rval = buf(ridx, np.uint16), buf(rval, np.float16)
    d_rscale = buf(rscale, np.float32)
    Nh = padded_length(N)
    d_hwork, d_hl = rt.scratch(12 * Nh), rt.scratch(12 * Nh)
    project_device(rt, C * K1, N, d_basis, d_rad, d_partial, d_proj)
    haar_light_device(rt, N, d_rad, d_hwork, d_hl)
    launch(rt, rt.kernel("dti.cl", "dti_shade"), P, np.uint32(P), np.uint32(K1 - 1), d_lab,
           d_coef, d_col, d_proj, d_dir, np.uint32(n_res), d_ridx, d_rval, d_rscale, d_hl, d_ind,
           d_b)
    cl.enqueue_copy(rt.queue, ind, d_ind)
    cl.enqueue_copy(rt.queue, beauty, d_b)
    return ind, beauty


def direct_numpy(lights, t: float, materials_table, pts: np.ndarray, ns, ng, wo, mat,
                 diffuse_only: bool, tris: np.ndarray) -> np.ndarray:
    """Reference of dti_direct in float64, shadow rays by brute force (small scenes only)."""
    from ..accel.rays import BruteForceBackend

    table = material_table_numpy(materials_table)
    pts, ns, ng, wo = (np.asarray(a, np.float64) for a in (pts, ns, ng, wo))
    n = len(pts)
    out = np.zeros((n, 3))
    occl = BruteForceBackend(tris)
    live = np.asarray(mat) >= 0
    basis = frame_numpy(np.where(live[:, None], ns, [0, 0, 1.0]))
    for light in lights:                      # a handful of lights: the loop is not per point
        L = light.at(t).record()
        k = int(L["kind"])
        ns_ = int(L["samples"]) if k == 0 else 1
        grid = (2 * (np.arange(ns_) + 0.5) / ns_ - 1)
        su, sv = np.meshgrid(grid, grid, indexing="ij")
        for a, b in zip(su.ravel(), sv.ravel()):
            q = L["position"][:3].astype(np.float64)
            e = np.tile(L["color"][:3].astype(np.float64), (n, 1))
            if k == 0:
                q = q + a * L["edge_u"][:3] + b * L["edge_v"][:3]
            w = q - pts
            r2 = np.einsum("ij,ij->i", w, w)
            w = w / np.sqrt(np.maximum(r2, 1e-300))[:, None]
            cos_p = np.einsum("ij,ij->i", ns, w)
            ok = live & (r2 > 0) & (cos_p > 0) & (np.einsum("ij,ij->i", ng, w) > 0)
            if k == 0:
                cos_l = -w @ L["direction"][:3].astype(np.float64)
                area = 4 * np.linalg.norm(L["edge_u"][:3]) * np.linalg.norm(L["edge_v"][:3])
                ok &= cos_l > 0
                e *= (np.maximum(cos_l, 0) * area / ns_ ** 2)[:, None]
            elif k == 2:
                c = -w @ L["direction"][:3].astype(np.float64)
                cut, beam = np.arccos(L["cos_cutoff"]), np.arccos(L["cos_beam"])
                tt = np.clip((cut - np.arccos(np.clip(c, -1, 1))) / (cut - beam), 0, 1)
                fall = np.where(c <= L["cos_cutoff"], 0.0,
                                np.where(c >= L["cos_beam"], 1.0, tt))
                e *= fall[:, None]
            ok &= e.max(axis=1) > 0
            if not ok.any():
                continue
            scale = RAY_EPS * (1 + np.abs(pts[ok]).max(axis=1))
            o = pts[ok] + np.where(np.einsum("ij,ij->i", w[ok], ng[ok]) >= 0, scale,
                                   -scale)[:, None] * ng[ok]
            tmax = np.linalg.norm(q - o, axis=1) * (1 - 1e-5)
            vis = ~occl.any_hit(o, w[ok], 0.0, tmax)
            idx = np.flatnonzero(ok)
            if diffuse_only:
                fr = table["diffuse"][np.asarray(mat)[idx], :3] / np.pi
            else:
                fr = brdf_eval_numpy(table, np.asarray(mat)[idx],
                                     to_local_numpy(basis[idx], w[idx]),
                                     to_local_numpy(basis[idx], wo[idx]))
            out[idx] += vis[:, None] * fr * e[idx] * (cos_p[idx] / r2[idx])[:, None]
    return out


def material_table_numpy(records) -> np.ndarray:
    from ..core.material import material_table
    return material_table(records)
