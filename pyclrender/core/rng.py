"""Philox4x32-10 counter-based RNG: numpy reference and the device kernels of ``kernels/rng.cl``.

The stream convention is documented in ``kernels/philox.h``: key (seed_lo, seed_hi), counter
(sample, block, id_lo, id_hi), four uniforms per block.
"""
from __future__ import annotations

import numpy as np
import pyopencl as cl

from ..device import Runtime
from ..selfcheck import check
from .launch import global_size, local_size_for

M0, M1 = np.uint64(0xD2511F53), np.uint64(0xCD9E8D57)
W0, W1 = np.uint32(0x9E3779B9), np.uint32(0xBB67AE85)
_MASK = np.uint64(0xFFFFFFFF)


def philox4x32_10_numpy(ctr: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Philox4x32-10 of counters (..., 4) under keys (..., 2), all uint32; returns (..., 4)."""
    c = np.array(ctr, dtype=np.uint32)
    k = np.broadcast_to(np.asarray(key, dtype=np.uint32), c.shape[:-1] + (2,)).copy()
    for r in range(10):
        p0 = M0 * c[..., 0].astype(np.uint64)
        p1 = M1 * c[..., 2].astype(np.uint64)
        hi0, lo0 = (p0 >> np.uint64(32)).astype(np.uint32), (p0 & _MASK).astype(np.uint32)
        hi1, lo1 = (p1 >> np.uint64(32)).astype(np.uint32), (p1 & _MASK).astype(np.uint32)
        c = np.stack([hi1 ^ c[..., 1] ^ k[..., 0], lo1, hi0 ^ c[..., 3] ^ k[..., 1], lo0], axis=-1)
        if r < 9:
            k = np.stack([k[..., 0] + W0, k[..., 1] + W1], axis=-1)
    return c


def u01_numpy(x: np.ndarray) -> np.ndarray:
    """The kernel's uint -> [0, 1) float: the 24 high bits over 2**24."""
    return (np.asarray(x, dtype=np.uint32) >> np.uint32(8)).astype(np.float32) * np.float32(2.0 ** -24)


def split_seed(seed: int) -> tuple:
    seed = int(seed)
    if not 0 <= seed < 2 ** 64:
        raise ValueError(f"seed must be in [0, 2**64), got {seed}")
    return seed & 0xFFFFFFFF, seed >> 32


def uniform_numpy(seed: int, ids: np.ndarray, n_samples: int, n_dims: int) -> np.ndarray:
    """Uniforms of streams ``ids`` (uint32), shape (len(ids), n_samples, n_dims), as the kernel."""
    lo, hi = split_seed(seed)
    ids = np.asarray(ids, dtype=np.uint32)
    n_blocks = (n_dims + 3) // 4
    sample, block = np.meshgrid(np.arange(n_samples, dtype=np.uint32),
                                np.arange(n_blocks, dtype=np.uint32), indexing="ij")
    ctr = np.zeros(ids.shape + (n_samples, n_blocks, 4), dtype=np.uint32)
    ctr[..., 0] = sample
    ctr[..., 1] = block
    ctr[..., 2] = ids[:, None, None]
    key = np.broadcast_to(np.array([lo, hi], dtype=np.uint32), ctr.shape[:-1] + (2,))
    words = philox4x32_10_numpy(ctr, key).reshape(ids.shape + (n_samples, n_blocks * 4))
    return u01_numpy(words[..., :n_dims])


def philox_device(rt: Runtime, ctr: np.ndarray, key: np.ndarray, local_size=None) -> np.ndarray:
    """The device's Philox4x32-10 of counters (n, 4) under keys (n, 2)."""
    ctr = np.ascontiguousarray(ctr, dtype=np.uint32).reshape(-1, 4)
    key = np.ascontiguousarray(key, dtype=np.uint32).reshape(-1, 2)
    n = len(ctr)
    out = np.empty((n, 4), dtype=np.uint32)
    if n == 0:
        return out
    mf = cl.mem_flags
    d_c = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=ctr)
    d_k = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=key)
    d_o = cl.Buffer(rt.ctx, mf.WRITE_ONLY, out.nbytes)
    knl = rt.kernel("rng.cl", "philox_raw")
    ls = local_size_for(rt, knl, local_size)
    knl(rt.queue, (global_size(n, ls),), ls, np.uint32(n), d_c, d_k, d_o)
    cl.enqueue_copy(rt.queue, out, d_o)
    return out


def uniform_device(rt: Runtime, seed: int, id_base: int, n_ids: int, n_samples: int, n_dims: int,
                   local_size=None, out_buf=None) -> np.ndarray:
    """Uniforms of streams id_base .. id_base+n_ids-1 on the device, shape (n_ids, n_samples, n_dims)."""
    lo, hi = split_seed(seed)
    out = np.empty((n_ids, n_samples, n_dims), dtype=np.float32)
    if out.size == 0:
        return out
    d_o = out_buf if out_buf is not None else cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, out.nbytes)
    knl = rt.kernel("rng.cl", "rng_uniform")
    ls = local_size_for(rt, knl, local_size)
    n = n_ids * n_samples
    knl(rt.queue, (global_size(n, ls),), ls, np.uint32(lo), np.uint32(hi), np.uint32(id_base),
        np.uint32(n_ids), np.uint32(n_samples), np.uint32(n_dims), d_o)
    cl.enqueue_copy(rt.queue, out, d_o)
    return out


# Random123's known-answer vectors for philox4x32_10 (kat_vectors): counter, key, result.
KNOWN_ANSWERS = (
    ((0x00000000, 0x00000000, 0x00000000, 0x00000000), (0x00000000, 0x00000000),
     (0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8)),
    ((0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff), (0xffffffff, 0xffffffff),
     (0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd)),
    ((0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344), (0xa4093822, 0x299f31d0),
     (0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1)),
)


def known_answer_arrays() -> tuple:
    ctr = np.array([k[0] for k in KNOWN_ANSWERS], dtype=np.uint32)
    key = np.array([k[1] for k in KNOWN_ANSWERS], dtype=np.uint32)
    expected = np.array([k[2] for k in KNOWN_ANSWERS], dtype=np.uint32)
    return ctr, key, expected


@check("rng: philox4x32-10 known answers")
def _check_known_answers(rt: Runtime) -> tuple:
    ctr, key, expected = known_answer_arrays()
    wrong = np.count_nonzero(philox_device(rt, ctr, key) != expected)
    return float(wrong), 0.0


@check("rng: uniform streams vs numpy")
def _check_uniform(rt: Runtime) -> tuple:
    n_ids, n_samples, n_dims = (16, 4, 7) if rt.oclgrind else (1024, 16, 7)
    got = uniform_device(rt, 2024, 3, n_ids, n_samples, n_dims)
    want = uniform_numpy(2024, np.arange(3, 3 + n_ids), n_samples, n_dims)
    return float(np.max(np.abs(got - want))), 0.0
