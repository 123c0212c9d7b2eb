"""Rank-1 lattices: stratified 2D point sets of any size, for a pixel's N lobe directions.

Point j of n is (j / n, (j g mod n) / n) for a generator g coprime with n; the device adds one
random shift a pixel and wraps (a Cranley-Patterson rotation, kernels/sdrc.cl: ``sdrc_lattice``),
so every point alone is uniform on the unit square (the estimator stays unbiased) while a
pixel's n points cover the square evenly: each of the n columns and n rows holds one. For a
piecewise-constant integrand such as a cache's cell means this turns the 1/n variance of
independent points into about n^(-3/2) (Owen, "Monte Carlo theory, methods and examples",
ch. 15-17; Korobov lattices). The generator maximises the smallest wrapped distance between two
points (by that measure it matches or beats the Fibonacci lattice where n is a Fibonacci number:
0.132 against 0.129 at n = 55).
"""
from __future__ import annotations

import functools

import numpy as np
import pyopencl as cl

from ..selfcheck import check

# MC's largest effort (1e5 rays a point) fits; the search looks at every coprime generator while
# that costs at most SEARCH_BUDGET distance evaluations (n <= ~5,800: every SDRC and usual MC
# size), and at an evenly strided subset of them beyond, so that a huge n costs about a second.
MAX_POINTS = 1 << 17
SEARCH_BUDGET = 1 << 24


@functools.lru_cache(maxsize=64)
def lattice_generator(n: int) -> int:
    """The generator g in [1, n) coprime with n whose lattice's smallest wrapped distance between
    two points is largest (ties: the smallest g), among at most SEARCH_BUDGET // n candidates;
    1 for n <= 2."""
    n = int(n)
    if not 1 <= n <= MAX_POINTS:
        raise ValueError(f"lattice size must be in [1, {MAX_POINTS}], got {n}")
    if n <= 2:
        return 1
    g = np.arange(1, n // 2 + 1, dtype=np.int64)
    g = g[np.gcd(g, n) == 1]        # g and n - g give mirrored lattices: half the range will do
    most = max(1, SEARCH_BUDGET // n)
    if len(g) > most:
        g = g[np.linspace(0, len(g) - 1, most).astype(np.int64)]
    j = np.arange(1, n, dtype=np.int64)
    best_g, best_d = 1, -1.0
    for chunk in np.array_split(g, max(1, len(g) * n // (1 << 22))):
        # the lattice is a group, so the distance from point 0 to the others is the minimum
        x = j / n
        y = (j[None, :] * chunk[:, None] % n) / n
        dx, dy = np.minimum(x, 1.0 - x), np.minimum(y, 1.0 - y)
        d = np.min(dx[None, :] ** 2 + dy ** 2, axis=1)
        i = int(np.argmax(d))
        if d[i] > best_d + 1e-15:
            best_g, best_d = int(chunk[i]), float(d[i])
    return best_g


def lattice_points(n: int, shift=(0.0, 0.0), g: int | None = None) -> np.ndarray:
    """The n points (n, 2) of the lattice with generator g (default: :func:`lattice_generator`),
    shifted by ``shift`` and wrapped into [0, 1), in float64 (the device's in float32)."""
    g = lattice_generator(n) if g is None else int(g)
    j = np.arange(n, dtype=np.int64)
    p = np.stack([j / n, (j * g % n) / n], axis=1) + np.asarray(shift, np.float64)
    return p - np.floor(p)


def lattice_device(rt, n: int, j: np.ndarray, shift: np.ndarray,
                   g: int | None = None) -> np.ndarray:
    """The device's points j (m,) of the n-point lattice, each shifted by its shift (m, 2)
    (kernel ``lattice_batch`` of ``kernels/sampling.cl``, the routine SDRC and MC use); float32."""
    g = lattice_generator(n) if g is None else int(g)
    j = np.ascontiguousarray(j, np.uint32)
    shift = np.ascontiguousarray(shift, np.float32).reshape(len(j), 2)
    if len(j) and int(j.max()) >= n:
        raise ValueError(f"lattice point index {int(j.max())} out of range for {n} points")
    out = np.empty((len(j), 2), np.float32)
    if len(j) == 0:
        return out
    mf = cl.mem_flags
    d_j = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=j)
    d_s = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=shift)
    d_u = cl.Buffer(rt.ctx, mf.WRITE_ONLY, out.nbytes)
    rt.kernel("sampling.cl", "lattice_batch")(rt.queue, (len(j),), None, np.uint32(len(j)),
                                              np.uint32(n), np.uint32(g), d_j, d_s, d_u)
    cl.enqueue_copy(rt.queue, out, d_u)
    return out


@check("lattice: shifted rank-1 lattice vs numpy")
def _check_lattice(rt) -> tuple:
    """Largest wrapped difference between the kernel's and numpy's points (n = 96, random
    indices and shifts)."""
    g = np.random.default_rng(12)
    m, n = (32, 96) if rt.oclgrind else (4096, 96)
    j, shift = g.integers(0, n, m), g.random((m, 2)).astype(np.float32)
    want = lattice_points(n)[j] + shift.astype(np.float64)
    d = np.abs(lattice_device(rt, n, j, shift) - (want - np.floor(want)))
    return float(np.max(np.minimum(d, 1.0 - d))), 2e-6
