"""Orthonormal shading frames from unit normals (Duff et al. 2017): numpy mirror of kernels/frame.h.

A frame is a (..., 3, 3) array whose rows are the tangent t, bitangent b and normal n, so
``to_local`` is ``basis @ v`` and ``to_world`` is ``basis.T @ v``.
"""
from __future__ import annotations

import numpy as np
import pyopencl as cl

from ..device import Runtime
from ..selfcheck import check
from .launch import global_size, local_size_for


def unit_vectors(v, name: str) -> np.ndarray:
    """v as float64 (..., 3), or a ValueError naming ``name`` unless finite and unit to 1e-3."""
    a = np.asarray(v, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (..., 3), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    length = np.linalg.norm(a, axis=-1)
    if a.size and np.max(np.abs(length - 1.0)) > 1e-3:
        raise ValueError(f"{name} must be unit vectors, got a length of "
                         f"{length.flat[np.argmax(np.abs(length - 1.0))]:.6g}")
    return a


def frame_numpy(normals: np.ndarray) -> np.ndarray:
    """Frames of unit normals (..., 3): (..., 3, 3) with rows t, b, n, as frame_from_normal()."""
    n = unit_vectors(normals, "normals")
    x, y, z = n[..., 0], n[..., 1], n[..., 2]
    s = np.copysign(1.0, z)  # -0.0 takes the south branch, as copysign does on the device
    a = -1.0 / (s + z)
    c = x * y * a
    t = np.stack([1.0 + s * x * x * a, s * c, -s * x], axis=-1)
    b = np.stack([c, s + y * y * a, -y], axis=-1)
    return np.stack([t, b, n], axis=-2)


def to_local_numpy(basis: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World vectors (..., 3) -> coordinates in the frames ``basis`` (..., 3, 3)."""
    return np.einsum("...ij,...j->...i", basis, v)


def to_world_numpy(basis: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Coordinates (..., 3) in the frames ``basis`` -> world vectors."""
    return np.einsum("...ji,...j->...i", basis, v)


def frame_device(rt: Runtime, normals: np.ndarray, v: np.ndarray = None,
                 local_size: int = None) -> tuple:
    """The device's frames of unit normals (n, 3), and v (n, 3) taken to local and to world.

    Returns ``(basis (n, 3, 3), local (n, 3), world (n, 3))`` in float32.
    """
    normals = unit_vectors(normals, "normals").astype(np.float32).reshape(-1, 3)
    n = len(normals)
    v = np.zeros_like(normals) if v is None else \
        np.ascontiguousarray(v, dtype=np.float32).reshape(-1, 3)
    if len(v) != n:
        raise ValueError(f"v must have one vector per normal ({n}), got {len(v)}")
    basis = np.empty((n, 3, 3), dtype=np.float32)
    local, world = np.empty((n, 3), np.float32), np.empty((n, 3), np.float32)
    if n == 0:
        return basis, local, world
    mf = cl.mem_flags
    d_n = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=normals)
    d_v = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=v)
    d_b, d_l, d_w = (cl.Buffer(rt.ctx, mf.WRITE_ONLY, a.nbytes) for a in (basis, local, world))
    knl = rt.kernel("sampling.cl", "frame_batch")
    ls = local_size_for(rt, knl, local_size)
    knl(rt.queue, (global_size(n, ls),), ls, np.uint32(n), d_n, d_v, d_b, d_l, d_w)
    for host, dev in ((basis, d_b), (local, d_l), (world, d_w)):
        cl.enqueue_copy(rt.queue, host, dev)
    return basis, local, world


def hard_normals(rng: np.random.Generator, n_random: int) -> np.ndarray:
    """Unit normals that stress a frame builder: poles, near-poles, axes, signed zeros, random."""
    eps = np.array([1e-7, 1e-5, 1e-3])
    special = [np.array(s, dtype=np.float64) for s in
               ((0, 0, 1), (0, 0, -1), (1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0))]
    for e in eps:
        for zs in (1.0, -1.0):
            special += [np.array([e, 0.0, zs]), np.array([0.0, -e, zs]), np.array([e, e, zs])]
    special.append(np.array([1.0, 0.0, -0.0]))  # equator with a negative zero z
    random = rng.normal(size=(n_random, 3))
    out = np.concatenate([np.array(special), random])
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def orthonormality_error(basis: np.ndarray) -> float:
    """max |B B^T - I| over frames (..., 3, 3)."""
    gram = np.einsum("...ij,...kj->...ik", basis.astype(np.float64), basis.astype(np.float64))
    return float(np.max(np.abs(gram - np.eye(3)))) if basis.size else 0.0


@check("frame: orthonormal bases vs numpy")
def _check_frames(rt: Runtime) -> tuple:
    normals = hard_normals(np.random.default_rng(7), 16 if rt.oclgrind else 2000)
    basis, _, _ = frame_device(rt, normals)
    err = max(float(np.max(np.abs(basis - frame_numpy(normals.astype(np.float32))))),
              orthonormality_error(basis))
    return err, 1e-6
