"""Real orthonormal spherical harmonics up to l = 8: numpy reference, ``kernels/sh.cl`` wrapper.

Conventions
-----------
- Real orthonormal SH ``Y_lm`` for bands ``l = 0 .. lmax`` (``lmax <= 8``), so ``n_coeffs(lmax) =
  (lmax + 1)**2`` coefficients (81 at most), stored at index ``i = l*(l + 1) + m``.
- No Condon-Shortley phase in the real basis: the graphics convention of Sloan, "Stupid Spherical
  Harmonics (SH) Tricks" (2008), so ``Y_1,-1 = c*y``, ``Y_10 = c*z``, ``Y_11 = c*x`` with
  ``c = sqrt(3 / (4*pi))``. With ``K_lm = sqrt((2l + 1) / (4 pi) * (l - m)! / (l + m)!)`` and
  ``P_l^m`` the associated Legendre function *without* the ``(-1)**m`` phase:
  ``m > 0: sqrt(2) K_lm cos(m phi) P_l^m(cos theta)``,
  ``m < 0: sqrt(2) K_l|m| sin(|m| phi) P_l^|m|(cos theta)``, ``m = 0: K_l0 P_l(cos theta)``.
- The API counts bands by ``lmax`` (the highest band, inclusive) everywhere. Code that thinks in
  "order L" = L bands (the PRT issue's usage, L**2 coefficients) should call
  :func:`lmax_from_n_bands`.
- Directions are unit vectors (x, y, z) with ``z = cos theta``, ``x + i y = sin theta e^(i phi)``.

Evaluation uses no trigonometry and never divides by ``sin theta``, so it is exact in form at the
poles: ``sin^m theta cos(m phi)`` and ``sin^m theta sin(m phi)`` are the real and imaginary parts of
``(x + i y)**m`` (a complex multiplication recurrence), and the normalised Legendre part
``q_l^m(z) = sqrt(2 - delta_m0) K_lm P_l^m(z) / sin^m theta`` follows the stable three-term
recurrence of fully normalised associated Legendre functions,
``q_l^m = a_lm (z q_{l-1}^m - b_lm q_{l-2}^m)``, ``a_lm = sqrt((4l^2 - 1) / (l^2 - m^2))``,
``b_lm = sqrt(((l - 1)^2 - m^2) / (4 (l - 1)^2 - 1))``, started from
``q_m^m = sqrt(2 - delta_m0) sqrt(1 / (4 pi)) prod_{k=1..m} sqrt((2k + 1) / (2k))``
(e.g. Holmes & Featherstone, J. Geodesy 76, 2002, eq. 11-12, without their sin factor).
:func:`sh_eval_numpy` runs the same recurrence in float64; the tests check it against SciPy's
complex ``sph_harm_y``, an independent formulation.
"""
from __future__ import annotations

import math
import operator
from typing import Callable

import numpy as np
import pyopencl as cl

from ..device import Runtime
from ..selfcheck import check
from .launch import global_size, local_size_for

MAX_LMAX = 8  # kernels/sh.h holds recurrence tables up to this band (SH_MAX_LMAX)


def check_lmax(lmax) -> int:
    """``lmax`` as an int in 0..MAX_LMAX, else a ValueError that names it."""
    try:
        value = operator.index(lmax)
    except TypeError:
        raise ValueError(f"lmax must be an integer in 0..{MAX_LMAX}, got {lmax!r}") from None
    if isinstance(lmax, bool) or not 0 <= value <= MAX_LMAX:
        raise ValueError(f"lmax must be an integer in 0..{MAX_LMAX}, got {lmax!r}")
    return value


def n_coeffs(lmax: int) -> int:
    """Number of real SH coefficients of bands 0..lmax: (lmax + 1)**2."""
    return (check_lmax(lmax) + 1) ** 2


def lmax_from_n_bands(n_bands: int) -> int:
    """The ``lmax`` of "order L" = L bands (L**2 coefficients): L - 1."""
    try:
        n = operator.index(n_bands)
    except TypeError:
        raise ValueError(
            f"n_bands must be an integer in 1..{MAX_LMAX + 1}, got {n_bands!r}") from None
    if isinstance(n_bands, bool) or not 1 <= n <= MAX_LMAX + 1:
        raise ValueError(f"n_bands must be an integer in 1..{MAX_LMAX + 1}, got {n_bands!r}")
    return n - 1


def sh_index(l: int, m: int) -> int:
    """Index of Y_lm in a coefficient vector: l*(l + 1) + m."""
    if not (0 <= l and -l <= m <= l):
        raise ValueError(f"need l >= 0 and -l <= m <= l, got l={l}, m={m}")
    return l * (l + 1) + m


def recurrence_tables(lmax: int = MAX_LMAX) -> tuple:
    """Float64 constants of the Legendre recurrence: (diag, a, b).

    ``diag[m] = q_m^m`` (sqrt(2) folded in for m > 0); ``a[p]``, ``b[p]`` for the packed index
    ``p = l*(l + 1)/2 + m`` of (l, m >= 0), zero where unused (l = m). ``kernels/sh.h`` holds the
    same numbers rounded to float32.
    """
    lmax = check_lmax(lmax)
    diag = np.empty(lmax + 1)
    q = math.sqrt(1.0 / (4.0 * math.pi))
    for m in range(lmax + 1):
        if m > 0:
            q *= math.sqrt((2 * m + 1) / (2 * m))
        diag[m] = q * (math.sqrt(2.0) if m > 0 else 1.0)
    n_packed = (lmax + 1) * (lmax + 2) // 2
    a, b = np.zeros(n_packed), np.zeros(n_packed)
    for l in range(1, lmax + 1):
        for m in range(l):
            p = l * (l + 1) // 2 + m
            a[p] = math.sqrt((4 * l * l - 1) / (l * l - m * m))
            b[p] = math.sqrt(((l - 1) ** 2 - m * m) / (4 * (l - 1) ** 2 - 1))
    return diag, a, b


def check_dirs(dirs, name: str = "dirs") -> np.ndarray:
    """Directions as a float64 (n, 3) array of unit vectors, else a ValueError naming ``name``."""
    d = np.asarray(dirs, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3), got {d.shape}")
    if not np.all(np.isfinite(d)):
        raise ValueError(f"{name} holds non-finite values")
    if len(d):
        length = np.sqrt(np.einsum("ij,ij->i", d, d))
        k = int(np.argmax(np.abs(length - 1.0)))
        if abs(length[k] - 1.0) > 1e-4:  # float32 normalisation is good to ~1e-7
            raise ValueError(f"{name} must be unit vectors; {name}[{k}] = {d[k].tolist()} "
                             f"has length {length[k]:.6g}")
    return d


def sh_eval_numpy(dirs, lmax: int) -> np.ndarray:
    """Real SH of bands 0..lmax at unit directions, float64.

    Parameters
    ----------
    dirs : array-like of shape (n, 3)
        Unit direction vectors (x, y, z).
    lmax : int
        Highest band, 0..8.

    Returns
    -------
    ndarray of shape (n, (lmax + 1)**2)
        ``out[k, l*(l + 1) + m] = Y_lm(dirs[k])``.
    """
    lmax = check_lmax(lmax)
    d = check_dirs(dirs)
    x, y, z = d[:, 0], d[:, 1], d[:, 2]
    diag, a, b = recurrence_tables(lmax)
    out = np.empty((len(d), (lmax + 1) ** 2))
    c, s = np.ones_like(x), np.zeros_like(x)  # Re, Im of (x + i y)^m
    for m in range(lmax + 1):
        q_prev, q = np.zeros_like(z), np.full_like(z, diag[m])
        for l in range(m, lmax + 1):
            if l > m:
                p = l * (l + 1) // 2 + m
                q_prev, q = q, a[p] * (z * q - b[p] * q_prev)
            i = l * (l + 1)
            if m == 0:
                out[:, i] = q
            else:
                out[:, i + m] = q * c
                out[:, i - m] = q * s
        c, s = x * c - y * s, x * s + y * c
    return out


def sphere_quadrature(degree: int, hemisphere: bool = False) -> tuple:
    """Gauss-Legendre in cos(theta) times a uniform rule in phi, exact for polynomials in (x, y, z)
    of total degree <= ``degree`` on the sphere (or on the upper hemisphere z >= 0).

    A degree-d polynomial is, in phi, a trigonometric polynomial of order <= d (integrated exactly
    by d + 1 equispaced points) whose coefficients are polynomials of degree <= d in z for even
    orders; ceil((d + 1) / 2) Gauss nodes integrate those exactly. Odd orders carry a factor
    sin(theta) that is not polynomial in z, but the uniform phi rule already sums them to zero.

    Returns
    -------
    dirs : ndarray of shape (n, 3)
    weights : ndarray of shape (n,)
        Sum to 4 pi (2 pi for the hemisphere).
    """
    if operator.index(degree) < 0:
        raise ValueError(f"degree must be >= 0, got {degree}")
    n_z, n_phi = degree // 2 + 1, degree + 1
    z, wz = np.polynomial.legendre.leggauss(n_z)
    if hemisphere:
        z, wz = 0.5 * (z + 1.0), 0.5 * wz
    phi = (np.arange(n_phi) + 0.5) * (2.0 * np.pi / n_phi)
    zz, pp = np.meshgrid(z, phi, indexing="ij")
    r = np.sqrt(np.maximum(0.0, 1.0 - zz ** 2))
    dirs = np.stack([r * np.cos(pp), r * np.sin(pp), zz], axis=-1).reshape(-1, 3)
    weights = np.repeat(wz * (2.0 * np.pi / n_phi), n_phi)
    return dirs, weights


def sh_project_numpy(f_values, dirs, weights, lmax: int) -> np.ndarray:
    """SH coefficients of a function by quadrature: sum_k w_k f(d_k) Y_lm(d_k), in float64.

    Parameters
    ----------
    f_values : array-like of shape (n,) or (n, channels)
        Function values at the quadrature directions.
    dirs : array-like of shape (n, 3)
        Unit quadrature directions.
    weights : array-like of shape (n,)
        Quadrature weights (solid angle), e.g. from :func:`sphere_quadrature`.
    lmax : int
        Highest band, 0..8.

    Returns
    -------
    ndarray of shape ((lmax + 1)**2,) or ((lmax + 1)**2, channels)
    """
    d = check_dirs(dirs)
    f = np.asarray(f_values, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if f.ndim not in (1, 2) or f.shape[0] != len(d):
        raise ValueError(f"f_values must have shape ({len(d)},) or ({len(d)}, channels), "
                         f"got {f.shape}")
    if w.shape != (len(d),):
        raise ValueError(f"weights must have shape ({len(d)},), got {w.shape}")
    return np.einsum("nc,n,n...->c...", sh_eval_numpy(d, lmax), w, f)


def _default_batch(rt: Runtime, lmax: int) -> int:
    """Directions per launch: the output chunk within a quarter of the device's max allocation."""
    per_dir = 4 * (lmax + 1) ** 2
    return max(1, min(1 << 22, int(rt.device.max_mem_alloc_size) // 4 // per_dir))


def sh_eval_device(rt: Runtime, dirs, lmax: int, local_size=None, batch=None) -> np.ndarray:
    """Real SH of bands 0..lmax at unit directions on the device, float32 (``kernels/sh.cl``).

    Parameters
    ----------
    rt : Runtime
    dirs : array-like of shape (n, 3)
        Unit directions; sent as float32.
    lmax : int
        Highest band, 0..8.
    local_size : int, optional
        Work-group size; the driver chooses when None.
    batch : int, optional
        Directions per kernel launch; by default from the device's max allocation.

    Returns
    -------
    ndarray of shape (n, (lmax + 1)**2), float32
    """
    lmax = check_lmax(lmax)
    d = np.ascontiguousarray(check_dirs(dirs), dtype=np.float32)
    nc = (lmax + 1) ** 2
    n = len(d)
    out = np.empty((n, nc), dtype=np.float32)
    if n == 0:
        return out
    if batch is None:
        batch = _default_batch(rt, lmax)
    elif operator.index(batch) < 1:
        raise ValueError(f"batch must be >= 1, got {batch}")
    batch = min(int(batch), n)
    knl = rt.kernel("sh.cl", "sh_eval_batch")
    ls = local_size_for(rt, knl, local_size)
    mf = cl.mem_flags
    d_in = cl.Buffer(rt.ctx, mf.READ_ONLY, batch * 3 * 4)
    d_out = cl.Buffer(rt.ctx, mf.WRITE_ONLY, batch * nc * 4)
    for start in range(0, n, batch):
        stop = min(n, start + batch)
        cl.enqueue_copy(rt.queue, d_in, d[start:stop])
        knl(rt.queue, (global_size(stop - start, ls),), ls, np.uint32(stop - start),
            np.int32(lmax), d_in, d_out)
        cl.enqueue_copy(rt.queue, out[start:stop], d_out)
    return out


def random_dirs(rng: np.random.Generator, n: int) -> np.ndarray:
    """n directions uniform on the sphere (normalised Gaussians), float64 (n, 3)."""
    v = rng.standard_normal((n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def special_dirs() -> np.ndarray:
    """Poles, the +-x and +-y axes and equator diagonals: where a trig-based evaluation would
    divide by sin(theta) = 0 or hit an atan2 branch cut."""
    h = math.sqrt(0.5)
    return np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0],
                     [h, h, 0], [-h, h, 0], [-h, -h, 0], [h, -h, 0]], dtype=np.float64)


def bench_sh(rt: Runtime, n: int, lmax: int = MAX_LMAX) -> Callable[[], None]:
    """Prepare device buffers for n random directions; return a function that evaluates SH of
    bands 0..lmax for all of them once (one launch) and waits. For ``pyclrender bench kernels``."""
    lmax = check_lmax(lmax)
    if operator.index(n) < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    dirs = random_dirs(np.random.default_rng(1), int(n)).astype(np.float32)
    mf = cl.mem_flags
    d_in = cl.Buffer(rt.ctx, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=dirs)
    d_out = cl.Buffer(rt.ctx, mf.WRITE_ONLY, int(n) * (lmax + 1) ** 2 * 4)
    knl = rt.kernel("sh.cl", "sh_eval_batch")
    args = (np.uint32(n), np.int32(lmax), d_in, d_out)

    def run() -> None:
        knl(rt.queue, (int(n),), None, *args)
        rt.queue.finish()

    return run


@check("sh: eval l<=8 vs numpy")
def _check_eval(rt: Runtime) -> tuple:
    n = 54 if rt.oclgrind else 4086
    dirs = np.concatenate([special_dirs(), random_dirs(np.random.default_rng(8), n)])
    want = sh_eval_numpy(dirs.astype(np.float32), MAX_LMAX)
    got = sh_eval_device(rt, dirs, MAX_LMAX)
    return float(np.max(np.abs(got - want)) / np.max(np.abs(want))), 1e-5
