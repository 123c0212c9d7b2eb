"""The row reconstruction of the adaptive precompute on the device (``kernels/dti_reconstruct.cl``)
and the numpy references of its kernels (built from :mod:`.reconstruct`).

A block of rows stays on the device from its geometric factors G (``dti_rows``) through the
choice of entries, their shadow rays (``dti_chosen``), the fit in the cluster's subspace and the
held-out check, to the run-time projection; the host gets back what it stores (the traced
entries, the check's errors, labels and coefficients) and the T rows of the run-time model's
fitting sample. The kernels work in float32 where the references work in float64: chosen
columns agree except where a sampling target falls within rounding of a column's boundary, and
fitted rows agree to ~1e-4 given the same entries (the tests state the bounds).
"""
from __future__ import annotations

from typing import Optional

import numpy as np
import pyopencl as cl

from ..device import Runtime
from .entries import launch
from .haar import RMAX, padded_length
from .reconstruct import fit_rows, heldout_error, sampling_probability, systematic

KMAX, TKMAX = 16, 32          # DTI_REC_KMAX, DTI_REC_TKMAX of the kernels


class RowKernels:
    """The V model (explored rows, bases, leverage) and, once fitted, the run-time T bases on the
    device, and the per-block launches."""

    def __init__(self, rt: Runtime, explored_V: np.ndarray, v_comps: np.ndarray,
                 lev: np.ndarray, tbasis: Optional[np.ndarray] = None):
        mf = cl.mem_flags
        ro = mf.READ_ONLY | mf.COPY_HOST_PTR
        self.rt = rt
        C, self.k, self.N = v_comps.shape
        if self.k > KMAX:
            raise ValueError(f"v_components {self.k} > {KMAX}, the kernels' limit")
        buf = lambda a, dt: cl.Buffer(rt.ctx, ro, hostbuf=np.ascontiguousarray(a, dt))  # noqa
        self._slots = {}
        self.d_vexp = buf(explored_V if len(explored_V) else np.zeros((1, self.N)), np.uint8)
        self.d_comps = buf(v_comps if v_comps.size else np.zeros(1), np.float32)
        self.d_lev = buf(lev, np.float32)
        self.d_tbasis, self.K = None, 0
        if tbasis is not None:
            self.set_tbasis(tbasis)

    def set_tbasis(self, tbasis: np.ndarray) -> None:
        """The run-time bases (C, K + 1, N), mean first."""
        self.K = tbasis.shape[1] - 1
        if self.K > TKMAX:
            raise ValueError(f"t_components {self.K} > {TKMAX}, the kernels' limit")
        self.d_tbasis = cl.Buffer(self.rt.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                                  hostbuf=np.ascontiguousarray(tbasis, np.float32))

    def rows_buffer(self, n: int) -> cl.Buffer:
        """The block's x rows (float32 (n, N)), as :meth:`fit` writes them."""
        return self._slot("x", 4 * n * self.N)

    def _slot(self, name: str, nbytes: int) -> cl.Buffer:
        """A device buffer of at least ``nbytes`` kept between blocks (grown when too small):
        no buffer is made and released per launch, which is cheaper, and Oclgrind's
        uninitialised-value checker mistakes new buffers for uninitialised after others were
        released (seen here: reports on the next kernel's reads of fully written buffers); a new
        slot comes from Runtime.scratch, which starts it from host zeros there."""
        buf = self._slots.get(name)
        if buf is None or buf.size < nbytes:
            buf = self._slots[name] = self.rt.scratch(max(int(nbytes), 4))
        return buf

    def _in(self, name: str, a: np.ndarray, dtype) -> cl.Buffer:
        """``a`` uploaded into slot ``name``."""
        a = np.ascontiguousarray(a, dtype)
        buf = self._slot(name, a.nbytes)
        if a.size:
            cl.enqueue_copy(self.rt.queue, buf, a)
        return buf

    def _k(self, name: str):
        return self.rt.kernel("dti_reconstruct.cl", name)

    def choose(self, d_g, lab: np.ndarray, off1: np.ndarray, off2: np.ndarray, s: int, h: int,
               mix: float) -> dict:
        """Entries of each row of a block (G on the device): device buffers cols (n, s + h),
        use (n, s + h), W (n, s), live (n,) = number of columns with G > 0."""
        n, S = len(lab), s + h
        out = {"cols": self._slot("cols", 4 * n * S), "use": self._slot("use", n * S),
               "W": self._slot("W", 4 * n * s), "live": self._slot("live", 4 * n),
               "lab": self._in("lab", lab, np.int32)}
        launch(self.rt, self._k("dti_rec_choose"), n, np.uint32(n), np.uint32(self.N),
               np.uint32(s), np.uint32(h), np.float32(mix), d_g, self.d_lev, out["lab"],
               self._in("off1", off1, np.float32), self._in("off2", off2, np.float32),
               out["cols"], out["use"], out["W"], out["live"])
        return out

    def fit(self, d_g, nbr: np.ndarray, nbw: np.ndarray, ch: dict, d_vals, n: int, s: int,
            h: int, ridge: float, refit: bool = True) -> tuple:
        """(d_x float32 (n, N) on the device, err (n,) on the host) of a block; ``refit``: the
        rows fitted again to the held-out entries too, once they have given the check."""
        nb = nbr.shape[1]
        d_x = self.rows_buffer(n)
        d_err = self._slot("err", 4 * n)
        launch(self.rt, self._k("dti_rec_fit"), n, np.uint32(n), np.uint32(self.N),
               np.uint32(self.k), np.uint32(s), np.uint32(h), np.uint32(nb), np.float32(ridge),
               np.uint32(bool(refit)), d_g, self.d_vexp, self._in("nbr", nbr, np.int32),
               self._in("nbw", nbw, np.float32),
               ch["lab"], self.d_comps, ch["cols"], ch["use"], d_vals, ch["W"], d_x, d_err)
        err = np.empty(n, np.float32)
        if n:
            cl.enqueue_copy(self.rt.queue, err, d_err)
        return d_x, err

    def vals(self, V: np.ndarray) -> cl.Buffer:
        """Stored entries (uint8 (n, s + h)) uploaded for a replay."""
        return self._in("vals", V, np.uint8)

    def put(self, d_x, at: np.ndarray, V: np.ndarray) -> None:
        """x[at[r]] = V[r] (uint8 rows) on the device."""
        if len(at):
            launch(self.rt, self._k("dti_rec_put"), len(at) * self.N, np.uint32(len(at)),
                   np.uint32(self.N), self._in("put_at", at, np.int32),
                   self._in("put_V", V, np.uint8), d_x)

    def take(self, d_g, d_x, at: np.ndarray) -> np.ndarray:
        """T = G x of the block's rows ``at``, float32 on the host."""
        T = np.zeros((len(at), self.N), np.float32)
        if len(at):
            d_t = self._slot("take", T.nbytes)
            launch(self.rt, self._k("dti_rec_take"), T.size, np.uint32(len(at)),
                   np.uint32(self.N), self._in("take_at", at, np.int32), d_g, d_x, d_t)
            cl.enqueue_copy(self.rt.queue, T, d_t)
        return T

    def project(self, d_g, d_x, cand: np.ndarray) -> tuple:
        """(labels (n,) int32, coef (n, K) float32): each row's best candidate cluster of the
        run-time bases (``cand`` (n, n_cand)) and its coefficients."""
        n = len(cand)
        labels, coef = np.empty(n, np.int32), np.zeros((n, self.K), np.float32)
        if n == 0:
            return labels, coef
        d_l, d_c = self._slot("labels", 4 * n), self._slot("coef", coef.nbytes)
        launch(self.rt, self._k("dti_rec_project"), n, np.uint32(n), np.uint32(self.N),
               np.uint32(self.K), np.uint32(cand.shape[1]), d_g, d_x, self.d_tbasis,
               self._in("cand", cand, np.int32),
               d_l, d_c)
        cl.enqueue_copy(self.rt.queue, labels, d_l)
        if coef.size:
            cl.enqueue_copy(self.rt.queue, coef, d_c)
        return labels, coef

    def residual(self, d_g, d_x, labels: np.ndarray, coef: np.ndarray, m: int) -> tuple:
        """(idx (n, m) uint16, val (n, m) float32): the m largest Haar coefficients of each row's
        residual T - (mean + coef . components) of its run-time cluster (:mod:`.haar`)."""
        n = len(labels)
        Nh = padded_length(self.N)
        if m > min(RMAX, Nh):
            raise ValueError(f"t_residual {m} > {min(RMAX, Nh)}, the kernel's limit here")
        idx, val = np.zeros((n, m), np.uint16), np.zeros((n, m), np.float32)
        if n == 0 or m == 0:
            return idx, val
        d_i, d_v = self._slot("ridx", idx.nbytes), self._slot("rval", val.nbytes)
        coef = coef if coef.size else np.zeros((n, 1), np.float32)
        launch(self.rt, self._k("dti_rec_residual"), n, np.uint32(n), np.uint32(self.N),
               np.uint32(Nh), np.uint32(self.K), np.uint32(m), d_g, d_x, self.d_tbasis,
               self._in("rlab", labels, np.int32), self._in("rcoef", coef, np.float32),
               self._slot("rwork", 4 * n * Nh), d_i, d_v)
        cl.enqueue_copy(self.rt.queue, idx, d_i)
        cl.enqueue_copy(self.rt.queue, val, d_v)
        return idx, val


def read(rt: Runtime, d, shape, dtype) -> np.ndarray:
    out = np.empty(shape, dtype)
    if out.size:
        cl.enqueue_copy(rt.queue, out, d)
    return out


# ---------------------------------------------------------------- numpy references

def choose_numpy(G: np.ndarray, lev_rows: np.ndarray, off1, off2, s: int, h: int,
                 mix: float) -> dict:
    """dti_rec_choose's reference (float64): cols (n, s + h), use, W (n, s), live (n,)."""
    G = np.asarray(G, np.float64)
    p = sampling_probability(np.asarray(lev_rows, np.float64), G, mix)
    cols, ok = systematic(p, s, np.asarray(off1, np.float64))
    live = (G > 0).astype(np.float64)
    hcols, hok = systematic(live / np.maximum(live.sum(1, keepdims=True), 1), h,
                            np.asarray(off2, np.float64))
    hok &= ~np.any(hcols[:, :, None] == cols[:, None, :], axis=2)
    g_sel, p_sel = np.take_along_axis(G, cols, 1), np.take_along_axis(p, cols, 1)
    norm = np.maximum(np.sum(G * G, axis=1, keepdims=True), 1e-300)
    W = np.where(ok & (p_sel > 0), g_sel ** 2 / np.maximum(s * p_sel, 1e-300) / norm, 0.0)
    return {"cols": np.concatenate([cols, hcols], 1), "use": np.concatenate([ok, hok], 1),
            "W": W, "live": (G > 0).sum(1)}


def fit_numpy(G, vexp, nbr, nbw, lab, comps, cols, use, vals, W, s: int,
              ridge: float, refit: bool = True) -> tuple:
    """dti_rec_fit's reference (float64): (x (n, N), err (n,))."""
    G = np.asarray(G, np.float64)
    prior = np.einsum("bq,bqn->bn", nbw, np.asarray(vexp, np.float64)[nbr])
    vals = np.where(use, vals, 0).astype(np.float64)
    c, hc, ok, hok = cols[:, :s], cols[:, s:], use[:, :s], use[:, s:]
    basis = np.asarray(comps, np.float64)[lab]

    def fitted(cc, vv, ww):
        x = fit_rows(prior, basis, cc, vv, ww, ridge)
        np.clip(x, 0.0, 1.0, out=x)
        # computed entries kept exactly (only the valid ones: put_along_axis with a repeated
        # column would let the repeat's stale value overwrite the kept one)
        bi, mi = np.nonzero(ok)
        x[bi, c[bi, mi]] = vals[:, :s][bi, mi]
        return x

    x = fitted(c, vals[:, :s], W)
    err = heldout_error(x, hc, vals[:, s:], G, hok)
    if refit:
        # every traced entry, the two samples' importance weights mixed s : h (the held-out
        # sample is uniform over the live columns)
        S = cols.shape[1]
        live = (G > 0).sum(axis=1, keepdims=True)
        norm = np.maximum((G * G).sum(axis=1, keepdims=True), 1e-30)
        wh = np.where(hok, np.take_along_axis(G, hc, 1) ** 2 * live / (S * norm), 0.0)
        x = fitted(cols, vals, np.concatenate([W * s / S, wh], axis=1))
    bi, mi = np.nonzero(hok)
    x[bi, hc[bi, mi]] = vals[:, s:][bi, mi]
    return x, err


def project_numpy(T: np.ndarray, tbasis: np.ndarray, cand: np.ndarray) -> tuple:
    """dti_rec_project's reference (float64): (labels, coef) of the best candidate (the first
    of equals)."""
    T = np.asarray(T, np.float64)
    best = best_err = best_coef = None
    for c in np.asarray(cand).T:
        tb = np.asarray(tbasis, np.float64)[c]
        r = T - tb[:, 0]
        a = np.einsum("bkn,bn->bk", tb[:, 1:], r)
        e = np.sum(r * r, axis=1) - np.sum(a * a, axis=1)
        if best is None:
            best, best_err, best_coef = c.copy(), e, a
        else:
            better = e < best_err
            best[better], best_coef[better] = c[better], a[better]
            best_err = np.minimum(e, best_err)
    return best, best_coef
