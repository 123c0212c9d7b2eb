"""Rows of the visibility V reconstructed from a few computed entries, in their cluster's subspace.

For a row i in cluster c (basis U_c, k x N, orthonormal rows), starting from a prior x0 (an
interpolation of its nearest explored rows):

- s entries are chosen by systematic sampling of p_ij, a mix of U_c's leverage scores
  (||U_c[:, j]||^2 / k: the columns that pin down the coefficients) and the row's share of the
  geometric factor G_ij (the columns that matter in T = G V), over the columns with G_ij > 0;
- a = argmin sum_j W_ij (x0_j + (U_c^T a)_j - V_ij)^2 + ridge ||a||^2 with W = G^2 / (s p)
  (importance weights: the sum estimates the error in T over the whole row), solved for all
  rows of a block at once (batched k x k systems);
- x = clip(x0 + U_c^T a, 0, 1), the computed entries kept exactly;
- held-out entries (chosen uniformly, not used in the fit) give the row's check: the G-weighted
  rms visibility error sqrt(sum G^2 (x - V)^2 / sum G^2) over them; rows above the threshold are
  computed in full instead;
- a row that passes is fitted again to every traced entry, the held-out ones too (the two
  samples' importance weights mixed s : h), so no traced entry is spent on the check alone.

Everything here is numpy on blocks of rows (no Python loop over rows or clusters).
"""
from __future__ import annotations

import numpy as np


def leverage(components: np.ndarray) -> np.ndarray:
    """(C, N) leverage scores of the clusters' bases (each row sums to 1; uniform for a cluster
    without directions)."""
    c = np.asarray(components, np.float64)
    lev = np.einsum("ckn,ckn->cn", c, c)
    total = lev.sum(axis=1, keepdims=True)
    n = components.shape[2]
    return np.where(total > 0, lev / np.maximum(total, 1e-300), 1.0 / n)


def systematic(prob: np.ndarray, s: int, offset: np.ndarray) -> tuple:
    """s columns per row of ``prob`` (B, N) (rows sum to 1, or 0 for an empty row) by systematic
    sampling with per-row offsets in [0, 1): (cols (B, s) int64, valid (B, s) bool; repeats of a
    column within a row and rows without mass are invalid)."""
    B, N = prob.shape
    cdf = np.cumsum(prob, axis=1)
    mass = cdf[:, -1:]
    cdf = np.where(mass > 0, cdf / np.maximum(mass, 1e-300), 0.0)
    cdf[:, -1] = np.where(mass[:, 0] > 0, 1.0, 0.0)
    u = (np.arange(s)[None, :] + offset[:, None]) / s                      # (B, s) in [0, 1)
    flat = (cdf + 2.0 * np.arange(B)[:, None]).ravel()                    # rows kept apart
    pos = np.searchsorted(flat, (u + 2.0 * np.arange(B)[:, None]).ravel(), side="right")
    cols = np.minimum(pos.reshape(B, s) - np.arange(B)[:, None] * N, N - 1)
    valid = np.ones((B, s), bool)
    valid[:, 1:] = cols[:, 1:] != cols[:, :-1]                             # sorted: repeats adjoin
    valid &= mass > 0
    return cols.astype(np.int64), valid


def sampling_probability(lev_rows: np.ndarray, G: np.ndarray, mix: float = 0.5) -> np.ndarray:
    """p_ij over the columns with G > 0: ``mix`` of leverage and ``1 - mix`` of the G share."""
    live = G > 0
    lv = np.where(live, lev_rows, 0.0)
    lv /= np.maximum(lv.sum(axis=1, keepdims=True), 1e-300)
    g = np.where(live, G, 0.0).astype(np.float64)
    g /= np.maximum(g.sum(axis=1, keepdims=True), 1e-300)
    return mix * lv + (1 - mix) * g


def fit_rows(prior: np.ndarray, basis: np.ndarray, cols: np.ndarray, vals: np.ndarray,
             weights: np.ndarray, ridge: float) -> np.ndarray:
    """x = prior + a U for every row of a block: ``basis`` (B, k, N) is each row's cluster basis,
    ``cols``/``vals``/``weights`` (B, s) the computed entries (weight 0 = unused)."""
    B, k, N = basis.shape
    if k == 0:
        return prior.copy()
    rows = np.arange(B)[:, None, None]
    U = basis[rows, np.arange(k)[None, :, None], cols[:, None, :]]           # (B, k, s)
    r = vals - np.take_along_axis(prior, cols, axis=1)                       # (B, s)
    Uw = U * weights[:, None, :]
    A = np.einsum("bks,bls->bkl", Uw, U) + ridge * np.eye(k)[None]
    b = np.einsum("bks,bs->bk", Uw, r)
    a = np.linalg.solve(A, b[..., None])[..., 0]
    return prior + np.einsum("bk,bkn->bn", a, basis)


def heldout_error(x: np.ndarray, cols: np.ndarray, vals: np.ndarray, G: np.ndarray,
                  valid: np.ndarray) -> np.ndarray:
    """Per row, sqrt(sum G^2 (x - V)^2 / sum G^2) over the valid held-out entries (0 if none)."""
    g = np.take_along_axis(G, cols, axis=1).astype(np.float64) * valid
    d = np.take_along_axis(x, cols, axis=1) - vals
    num = np.sum(g * g * d * d, axis=1)
    den = np.sum(g * g, axis=1)
    return np.sqrt(np.divide(num, den, out=np.zeros_like(num), where=den > 0))
