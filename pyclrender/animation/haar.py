"""The run-time model's sparse residual: what a row's cluster subspace misses, kept as its largest
coefficients in the orthonormal Haar basis over the gathers.

The gathers are ordered so that neighbours in space and normal are neighbours in index
(:mod:`.samples`), so the part of a T row that its cluster's subspace misses (a shadow edge or
a near-field bump of that row alone) is local in index and compact in a Haar basis, as
Hasan, Pellacini and Bala's direct-to-indirect transfer (SIGGRAPH 2006) kept whole rows. Measured
on cornell-animated, 320 x 180, 4,096 gathers, 4 frames, three unseen lights (relit error
against the dense tensor): the run-time model alone (240 clusters x 24 components) 5.3 %, plus
16 / 32 / 64 / 128 Haar residual coefficients a row 4.4 / 3.6 / 3.2 / 3.0 %, the reconstructed
rows themselves 2.9 %; the 64 largest entries in the gathers' own basis 4.8 %, and Haar
coefficients of the whole row (no subspace) 9.4 % with 64 and 4.2 % with 256.

At run time the light's Haar coefficients (O(N) work) meet each row's m coefficients in a
sparse dot product (``dti_shade``). Layout (a row of ``Nh`` = the next power of two >= N, zero
padded): index 0 the scaling coefficient; index c >= 1 with h = the largest power of two <= c is
the detail of span Nh / h starting at (c - h) Nh / h, +1/sqrt(span) on its first half and
-1/sqrt(span) on its second.
"""
from __future__ import annotations

import numpy as np

RMAX = 256                # DTI_REC_RMAX of kernels/dti_reconstruct.cl
MAX_GATHERS = 1 << 16     # indices are stored as uint16


def padded_length(n: int) -> int:
    """The Haar transform's length for ``n`` gathers: the next power of two."""
    return 1 << max(0, int(n - 1).bit_length())


def default_coefficients(n_gathers: int) -> int:
    """Residual coefficients a row: 256, at most an eighth of the padded row. Measured on
    cornell-animated 320 x 180, 4,096 gathers, against the dense tensor: 4 frames, 32 -> 3.6 %,
    64 -> 3.2 %, 128 -> 3.0 %; 24 frames (explore 4 %, two waves), 64 / 128 / 192 / 256 ->
    2.15 / 1.74 / 1.63 / 1.58 %, flicker 2.59 / 2.09 / 1.96 / 1.90 %. The storage is 4 bytes a
    coefficient (:func:`quantize`)."""
    return int(min(RMAX, max(1, padded_length(n_gathers) // 8)))


def quantize(val: np.ndarray) -> tuple:
    """(half (P, m) float16, scale (P,) float32): each row's coefficients over its largest
    magnitude, so a value keeps 11 significant bits relative to its row's largest (a stored
    coefficient costs 4 bytes with its uint16 index instead of 6)."""
    val = np.asarray(val, np.float32)
    scale = np.abs(val).max(axis=1) if val.shape[1] else np.zeros(len(val), np.float32)
    scale = np.where(scale > 0, scale, 1.0).astype(np.float32)
    return (val / scale[:, None]).astype(np.float16), scale


def dequantize(half: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """float32 (P, m) coefficients of :func:`quantize`'s output."""
    return np.asarray(half, np.float32) * np.asarray(scale, np.float32)[:, None]


def haar_rows(X: np.ndarray, Nh: int) -> np.ndarray:
    """(n, Nh) float64 orthonormal Haar coefficients of the rows of X (n, N <= Nh), zero padded:
    the reference of the kernels' transform, in the same order of operations."""
    X = np.asarray(X, np.float64)
    n, N = X.shape
    w = np.zeros((n, Nh))
    w[:, :N] = X
    out = np.empty((n, Nh))
    h = np.sqrt(0.5)
    length = Nh
    while length > 1:
        half = length // 2
        u, v = w[:, 0:length:2].copy(), w[:, 1:length:2].copy()
        w[:, :half] = (u + v) * h
        out[:, half:length] = (u - v) * h
        length = half
    out[:, 0] = w[:, 0]
    return out


def largest(H: np.ndarray, m: int) -> tuple:
    """(idx (n, m) int64, sorted; val (n, m)) of the m largest |H| per row (ties: the lower
    index), as dti_rec_residual keeps them."""
    H = np.asarray(H)
    n, Nh = H.shape
    m = int(min(m, Nh))
    cols = np.broadcast_to(np.arange(Nh), H.shape)
    order = np.lexsort((cols, -np.abs(H)), axis=1)[:, :m]
    idx = np.sort(order, axis=1)
    return idx, np.take_along_axis(H, idx, 1)


def basis_at(idx: np.ndarray, Nh: int, cols: np.ndarray) -> np.ndarray:
    """(..., m, len(cols)) values at columns ``cols`` of the Haar basis functions ``idx`` (...,
    m): what a row's sparse residual adds at those columns is ``einsum('...m,...mc', val, .)``."""
    idx = np.asarray(idx, np.int64)[..., None]
    cols = np.asarray(cols, np.int64)
    h = 2 ** np.floor(np.log2(np.maximum(idx, 1))).astype(np.int64)
    span = np.where(idx > 0, Nh // h, Nh)
    start = np.where(idx > 0, (idx - h) * span, 0)
    off = cols - start
    inside = (off >= 0) & (off < span)
    sign = np.where(idx > 0, np.where(off < span // 2, 1.0, -1.0), 1.0)
    return np.where(inside, sign / np.sqrt(span), 0.0)


def residual_numpy(T: np.ndarray, tbasis: np.ndarray, labels: np.ndarray, coef: np.ndarray,
                   m: int) -> tuple:
    """dti_rec_residual's reference (float64): (idx (n, m), val (n, m)) of the rows T (n, N)
    against their run-time cluster's mean + coef . components (label -1: a zero residual)."""
    T = np.asarray(T, np.float64)
    n, N = T.shape
    tb = np.asarray(tbasis, np.float64)
    ok = labels >= 0
    R = np.zeros_like(T)
    b = tb[labels[ok]]
    R[ok] = T[ok] - b[:, 0] - np.einsum("bk,bkn->bn", np.asarray(coef, np.float64)[ok], b[:, 1:])
    return largest(haar_rows(R, padded_length(N)), m)
