"""Direction sampling with pdfs w.r.t. solid angle: numpy references and the kernels of
``kernels/sampling.cl`` (routines in ``kernels/sampling.h``, whose comments give the conventions
and the papers).

Kinds: ``uniform_sphere``, ``cosine_hemisphere``, ``phong`` (exponent, lobe around reflect(wo)),
``ward`` (alpha, Walter 2005 half-vector sampling) and ``ggx`` (alpha, Heitz 2018 visible
normals). Every sampler maps uniforms ``u`` (n, 2) in [0, 1) to unit directions (n, 3) and pdfs
(n,); ``pdf_<kind>_numpy`` gives the same density for any direction. A pdf of 0 marks a sample to
discard. The numpy references work in float64; the kernels in float32.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np
import pyopencl as cl

from ..device import Runtime
from ..selfcheck import check
from .frame import unit_vectors, frame_numpy, to_world_numpy
from .launch import global_size, local_size_for
from .rng import split_seed

INV_PI = 1.0 / np.pi


def _angles(u: np.ndarray) -> tuple:
    phi = 2.0 * np.pi * u[..., 1]
    return np.cos(phi), np.sin(phi)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.sum(a * b, axis=-1)


def reflect_local_numpy(wo: np.ndarray) -> np.ndarray:
    """reflect(wo) = (-wo.x, -wo.y, wo.z) in the local shading frame."""
    return np.asarray(wo, dtype=np.float64) * np.array([-1.0, -1.0, 1.0])


def _reflect_about(w: np.ndarray, h: np.ndarray) -> np.ndarray:
    return 2.0 * _dot(w, h)[..., None] * h - w


# ---- uniform sphere ------------------------------------------------------------------------------

def pdf_uniform_sphere_numpy(wi: np.ndarray) -> np.ndarray:
    """1 / (4 pi) for every direction wi (..., 3)."""
    return np.full(np.shape(wi)[:-1], 0.25 * INV_PI)


def sample_uniform_sphere_numpy(u: np.ndarray) -> tuple:
    """Uniform directions on the sphere from uniforms u (..., 2); returns (dirs, pdf)."""
    u = np.asarray(u, dtype=np.float64)
    z = 1.0 - 2.0 * u[..., 0]
    r = 2.0 * np.sqrt(u[..., 0] * (1.0 - u[..., 0]))
    c, s = _angles(u)
    dirs = np.stack([r * c, r * s, z], axis=-1)
    return dirs, pdf_uniform_sphere_numpy(dirs)


# ---- cosine hemisphere ---------------------------------------------------------------------------

def pdf_cosine_hemisphere_numpy(wi: np.ndarray) -> np.ndarray:
    """cos(theta) / pi above the surface (z > 0), else 0."""
    z = np.asarray(wi, dtype=np.float64)[..., 2]
    return np.where(z > 0.0, z * INV_PI, 0.0)


def sample_cosine_hemisphere_numpy(u: np.ndarray) -> tuple:
    """Cosine-weighted directions around z (Malley's method); returns (dirs, pdf)."""
    u = np.asarray(u, dtype=np.float64)
    r, z = np.sqrt(u[..., 0]), np.sqrt(1.0 - u[..., 0])
    c, s = _angles(u)
    return np.stack([r * c, r * s, z], axis=-1), z * INV_PI


# ---- normalized modified Phong lobe --------------------------------------------------------------

def pdf_phong_lobe_numpy(wi: np.ndarray, axis: np.ndarray, exponent: float) -> np.ndarray:
    """(n + 1) / (2 pi) cos^n(alpha) where cos(alpha) = wi . axis > 0, else 0."""
    c = _dot(np.asarray(wi, dtype=np.float64), np.asarray(axis, dtype=np.float64))
    with np.errstate(invalid="ignore", divide="ignore"):
        lobe = (exponent + 1.0) * 0.5 * INV_PI * np.maximum(c, 0.0) ** exponent
    return np.where(c > 0.0, lobe, 0.0)


def sample_phong_lobe_numpy(u: np.ndarray, axis: np.ndarray, exponent: float) -> tuple:
    """Directions of the cos^n lobe around unit axes (..., 3); returns (dirs, pdf)."""
    u = np.asarray(u, dtype=np.float64)
    log_c = np.log1p(-u[..., 0]) / (exponent + 1.0)
    cos_a = np.exp(log_c)
    sin_a = np.sqrt(np.maximum(0.0, -np.expm1(2.0 * log_c)))
    c, s = _angles(u)
    local = np.stack([sin_a * c, sin_a * s, cos_a], axis=-1)
    basis = frame_numpy(np.broadcast_to(axis, local.shape))
    pdf = (exponent + 1.0) * 0.5 * INV_PI * np.exp(exponent * log_c)
    return to_world_numpy(basis, local), pdf


def pdf_phong_numpy(wi: np.ndarray, wo: np.ndarray, exponent: float) -> np.ndarray:
    """The Phong lobe's density around reflect(wo)."""
    return pdf_phong_lobe_numpy(wi, reflect_local_numpy(wo), exponent)


def sample_phong_numpy(u: np.ndarray, wo: np.ndarray, exponent: float) -> tuple:
    """Samples of the Phong lobe around reflect(wo); may fall below the surface."""
    return sample_phong_lobe_numpy(u, reflect_local_numpy(wo), exponent)


# ---- half vectors, Ward, GGX ---------------------------------------------------------------------

def _half_vector_up(wo: np.ndarray, wi: np.ndarray) -> tuple:
    """(h, valid): unit (wo + wi) flipped into z >= 0; invalid where wi = -wo."""
    hv = np.asarray(wo, dtype=np.float64) + np.asarray(wi, dtype=np.float64)
    length = np.linalg.norm(hv, axis=-1)
    valid = length > 0.0
    h = hv / np.where(valid, length, 1.0)[..., None]
    return np.where((h[..., 2] < 0.0)[..., None], -h, h), valid


def ward_half_pdf_numpy(h: np.ndarray, alpha: float) -> np.ndarray:
    """Walter's p_h(h) = exp(-tan^2 / alpha^2) / (pi alpha^2 cos^3), 0 for h.z <= 0."""
    a2 = alpha * alpha
    z = h[..., 2]
    up = z > 0.0
    zs = np.where(up, z, 1.0)
    tan2 = (h[..., 0] ** 2 + h[..., 1] ** 2) / zs ** 2
    return np.where(up, np.exp(-tan2 / a2) / (np.pi * a2 * zs ** 3), 0.0)


def pdf_ward_numpy(wi: np.ndarray, wo: np.ndarray, alpha: float) -> np.ndarray:
    """p_h(h) / (4 |wo . h|) with h the upper half vector of (wo, wi)."""
    h, valid = _half_vector_up(wo, wi)
    oh = np.abs(_dot(np.broadcast_to(wo, h.shape), h))
    ok = valid & (oh > 0.0)
    return np.where(ok, ward_half_pdf_numpy(h, alpha) / (4.0 * np.where(ok, oh, 1.0)), 0.0)


def sample_ward_numpy(u: np.ndarray, wo: np.ndarray, alpha: float) -> tuple:
    """Walter 2005: tan^2 = -alpha^2 ln u, phi = 2 pi v; wi = wo mirrored about h."""
    u = np.asarray(u, dtype=np.float64)
    wo = np.broadcast_to(np.asarray(wo, dtype=np.float64), u.shape[:-1] + (3,))
    a2 = alpha * alpha
    up = 1.0 - u[..., 0]
    tan2 = -a2 * np.log1p(-u[..., 0])
    cos_h = 1.0 / np.sqrt(1.0 + tan2)
    sin_h = np.sqrt(tan2) * cos_h
    c, s = _angles(u)
    h = np.stack([sin_h * c, sin_h * s, cos_h], axis=-1)
    oh = np.abs(_dot(wo, h))
    p_h = up / (np.pi * a2 * cos_h ** 3)
    pdf = np.where(oh > 0.0, p_h / (4.0 * np.where(oh > 0.0, oh, 1.0)), 0.0)
    return _reflect_about(wo, h), pdf


def ggx_d_numpy(h: np.ndarray, alpha: float) -> np.ndarray:
    """Trowbridge-Reitz D(h) = alpha^2 / (pi (alpha^2 cos^2 + sin^2)^2), 0 for h.z <= 0."""
    a2 = alpha * alpha
    k = h[..., 0] ** 2 + h[..., 1] ** 2 + a2 * h[..., 2] ** 2
    return np.where(h[..., 2] > 0.0, a2 / (np.pi * k * k), 0.0)


def ggx_g1_numpy(w: np.ndarray, alpha: float) -> np.ndarray:
    """Smith G1(w) = 2 / (1 + sqrt(1 + alpha^2 tan^2 theta)), 0 for w.z <= 0."""
    z = w[..., 2]
    root = np.sqrt(z * z + alpha * alpha * (w[..., 0] ** 2 + w[..., 1] ** 2))
    return np.where(z > 0.0, 2.0 * z / np.where(z > 0.0, z + root, 1.0), 0.0)


def pdf_ggx_numpy(wi: np.ndarray, wo: np.ndarray, alpha: float) -> np.ndarray:
    """G1(wo) D(h) / (4 wo.z), h = (wo + wi) / |wo + wi|; 0 unless wo.z > 0 and h.z > 0."""
    wi = np.asarray(wi, dtype=np.float64)
    wo = np.broadcast_to(np.asarray(wo, dtype=np.float64), wi.shape)
    hv = wo + wi
    length = np.linalg.norm(hv, axis=-1)
    h = hv / np.where(length > 0.0, length, 1.0)[..., None]
    zo = wo[..., 2]
    ok = (zo > 0.0) & (length > 0.0)
    value = ggx_g1_numpy(wo, alpha) * ggx_d_numpy(h, alpha) / (4.0 * np.where(ok, zo, 1.0))
    return np.where(ok, value, 0.0)


def ggx_visible_normal_numpy(u: np.ndarray, wo: np.ndarray, alpha: float) -> np.ndarray:
    """Heitz 2018, listing 1, isotropic: a normal of the GGX lobe visible from wo (z > 0)."""
    u = np.asarray(u, dtype=np.float64)
    wo = np.broadcast_to(np.asarray(wo, dtype=np.float64), u.shape[:-1] + (3,))
    vh = wo * np.array([alpha, alpha, 1.0])
    vh = vh / np.linalg.norm(vh, axis=-1, keepdims=True)
    lensq = vh[..., 0] ** 2 + vh[..., 1] ** 2
    inv = 1.0 / np.sqrt(np.where(lensq > 0.0, lensq, 1.0))
    zero = np.zeros_like(lensq)
    t1 = np.where((lensq > 0.0)[..., None],
                  np.stack([-vh[..., 1] * inv, vh[..., 0] * inv, zero], axis=-1),
                  np.array([1.0, 0.0, 0.0]))
    t2 = np.cross(vh, t1)
    r = np.sqrt(u[..., 0])
    c, s = _angles(u)
    p1 = r * c
    blend = 0.5 * (1.0 + vh[..., 2])
    p2 = (1.0 - blend) * np.sqrt(np.maximum(0.0, 1.0 - p1 * p1)) + blend * r * s
    p3 = np.sqrt(np.maximum(0.0, 1.0 - p1 * p1 - p2 * p2))
    nh = p1[..., None] * t1 + p2[..., None] * t2 + p3[..., None] * vh
    ne = np.stack([alpha * nh[..., 0], alpha * nh[..., 1], np.maximum(0.0, nh[..., 2])], axis=-1)
    return ne / np.linalg.norm(ne, axis=-1, keepdims=True)


def sample_ggx_numpy(u: np.ndarray, wo: np.ndarray, alpha: float) -> tuple:
    """Visible-normal sampling: h from D_wo, wi = wo mirrored about h; may fall below."""
    u = np.asarray(u, dtype=np.float64)
    wo = np.broadcast_to(np.asarray(wo, dtype=np.float64), u.shape[:-1] + (3,))
    h = ggx_visible_normal_numpy(u, wo, alpha)
    zo = wo[..., 2]
    pdf = np.where(zo > 0.0, ggx_g1_numpy(wo, alpha) * ggx_d_numpy(h, alpha)
                   / (4.0 * np.where(zo > 0.0, zo, 1.0)), 0.0)
    return _reflect_about(wo, h), pdf


# ---- registry: one place that knows each kind's id, references and parameter ---------------------

# ---- uniform cone (the solid angle of a sphere light) ------------------------------------------

def _one_minus_cos(wi: np.ndarray) -> np.ndarray:
    w = np.asarray(wi, dtype=np.float64)
    x2y2 = w[..., 0] ** 2 + w[..., 1] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(w[..., 2] > 0.0, x2y2 / (1.0 + w[..., 2]), 1.0 - w[..., 2])


def pdf_cone_numpy(wi: np.ndarray, one_minus_cos: float) -> np.ndarray:
    """1 / (2 pi (1 - cos theta_max)) inside the cone around z, else 0."""
    inside = _one_minus_cos(wi) <= one_minus_cos
    return np.where(inside, 0.5 * INV_PI / one_minus_cos, 0.0)


def sample_cone_numpy(u: np.ndarray, one_minus_cos: float) -> tuple:
    """Uniform directions in the cone around z with 1 - cos(theta_max) = ``one_minus_cos``."""
    u = np.asarray(u, dtype=np.float64)
    t = u[..., 0] * one_minus_cos
    r = np.sqrt(np.maximum(t * (2.0 - t), 0.0))
    c, s = _angles(u)
    dirs = np.stack([r * c, r * s, 1.0 - t], axis=-1)
    return dirs, np.full(t.shape, 0.5 * INV_PI / one_minus_cos)


@dataclass(frozen=True)
class Sampler:
    """A sampling routine: its id in sampling.h, numpy references and parameter rules."""
    kind_id: int
    sample: Callable  # (u, wo, param) -> (dirs, pdf)
    pdf: Callable  # (wi, wo, param) -> pdf
    param: Optional[str] = None  # name of its parameter, None when it takes none
    needs_wo: bool = False
    wo_above: bool = False  # wo must point above the surface (z > 0)
    param_positive: bool = True  # param > 0 (alpha) rather than >= 0 (exponent)


KINDS = {
    "uniform_sphere": Sampler(0, lambda u, wo, p: sample_uniform_sphere_numpy(u),
                              lambda wi, wo, p: pdf_uniform_sphere_numpy(wi)),
    "cosine_hemisphere": Sampler(1, lambda u, wo, p: sample_cosine_hemisphere_numpy(u),
                                 lambda wi, wo, p: pdf_cosine_hemisphere_numpy(wi)),
    "phong": Sampler(2, sample_phong_numpy, pdf_phong_numpy, "exponent", True, False, False),
    "ward": Sampler(3, sample_ward_numpy, pdf_ward_numpy, "alpha", True, True),
    "ggx": Sampler(4, sample_ggx_numpy, pdf_ggx_numpy, "alpha", True, True),
    "cone": Sampler(5, lambda u, wo, p: sample_cone_numpy(u, p),
                    lambda wi, wo, p: pdf_cone_numpy(wi, p), "one_minus_cos"),
}


def _sampler(kind: str) -> Sampler:
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}, got {kind!r}")
    return KINDS[kind]


def _check_param(s: Sampler, kind: str, param) -> float:
    if s.param is None:
        if param is not None:
            raise ValueError(f"param: {kind} takes no parameter, got {param!r}")
        return 0.0
    if param is None:
        raise ValueError(f"param: {kind} needs its {s.param}")
    p = float(param)
    if kind == "cone" and p > 2.0:
        raise ValueError(f"param: cone one_minus_cos must lie in (0, 2], got {param!r}")
    if not np.isfinite(p) or p < 0.0 or (s.param_positive and p == 0.0):
        bound = "> 0" if s.param_positive else ">= 0"
        raise ValueError(f"param: {kind} {s.param} must be finite and {bound}, got {param!r}")
    return p


def _check_wo(s: Sampler, kind: str, wo, n: int) -> np.ndarray:
    """wo as (n, 3) or (1, 3) float64; (1, 3) = (0, 0, 1) for kinds that ignore it."""
    if not s.needs_wo:
        return np.array([[0.0, 0.0, 1.0]])
    if wo is None:
        raise ValueError(f"wo: {kind} needs wo, the unit direction towards the viewer")
    w = unit_vectors(wo, "wo").reshape(-1, 3)
    if len(w) not in (1, n):
        raise ValueError(f"wo must be one vector or one per item ({n}), got {len(w)}")
    if s.wo_above and np.any(w[:, 2] <= 0.0):
        raise ValueError(f"wo: {kind} needs wo above the surface (z > 0), got z = "
                         f"{w[:, 2].min():.6g}")
    return w


def _check_uniforms(u) -> np.ndarray:
    a = np.asarray(u)
    if a.ndim != 2 or a.shape[1] != 2:
        raise ValueError(f"u must have shape (n, 2), got {a.shape}")
    if a.size and not (np.all(a >= 0.0) and np.all(a < 1.0)):
        raise ValueError("u must lie in [0, 1)")
    return a


def _check_directions(wi, dtype) -> np.ndarray:
    a = np.asarray(wi, dtype=dtype)
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"wi must have shape (n, 3), got {a.shape}")
    return a


def sample_numpy(kind: str, u: np.ndarray, wo=None, param=None) -> tuple:
    """Numpy reference of any kind: (dirs (n, 3), pdf (n,)) in float64."""
    s = _sampler(kind)
    u = _check_uniforms(u)
    return s.sample(u, _check_wo(s, kind, wo, len(u)), _check_param(s, kind, param))


def pdf_numpy(kind: str, wi: np.ndarray, wo=None, param=None) -> np.ndarray:
    """Numpy reference of the density of any kind at directions wi (n, 3)."""
    s = _sampler(kind)
    wi = _check_directions(wi, np.float64)
    return s.pdf(wi, _check_wo(s, kind, wo, len(wi)), _check_param(s, kind, param))


# ---- device --------------------------------------------------------------------------------------

def _to_device(rt: Runtime, a: np.ndarray):
    a = np.ascontiguousarray(a, dtype=np.float32)
    return cl.Buffer(rt.ctx, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR, hostbuf=a)


def _launch(rt: Runtime, name: str, n: int, local_size, *args) -> None:
    knl = rt.kernel("sampling.cl", name)
    ls = local_size_for(rt, knl, local_size)
    knl(rt.queue, (global_size(n, ls),), ls, np.uint32(n), *args)


def sample_device(rt: Runtime, kind: str, u: np.ndarray, wo=None, param=None,
                  local_size: Optional[int] = None) -> tuple:
    """Samples of ``kind`` on the device from uniforms u (n, 2): (dirs (n, 3), pdf (n,)), float32.

    wo: one unit vector (3,) or one per item (n, 3), for phong, ward and ggx; param: the Phong
    exponent or the Ward / GGX alpha.
    """
    s = _sampler(kind)
    u = _check_uniforms(u)
    n = len(u)
    wo_arr, p = _check_wo(s, kind, wo, n), _check_param(s, kind, param)
    dirs, pdf = np.empty((n, 3), np.float32), np.empty(n, np.float32)
    if n == 0:
        return dirs, pdf
    d_dirs = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, dirs.nbytes)
    d_pdf = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, pdf.nbytes)
    _launch(rt, "sample_batch", n, local_size, np.int32(s.kind_id), np.float32(p),
            _to_device(rt, u), _to_device(rt, wo_arr), np.uint32(len(wo_arr) > 1), d_dirs, d_pdf)
    cl.enqueue_copy(rt.queue, dirs, d_dirs)
    cl.enqueue_copy(rt.queue, pdf, d_pdf)
    return dirs, pdf


def pdf_device(rt: Runtime, kind: str, wi: np.ndarray, wo=None, param=None,
               local_size: Optional[int] = None) -> np.ndarray:
    """The device's density of ``kind`` at directions wi (n, 3), float32."""
    s = _sampler(kind)
    wi = _check_directions(wi, np.float32)
    n = len(wi)
    wo_arr, p = _check_wo(s, kind, wo, n), _check_param(s, kind, param)
    pdf = np.empty(n, np.float32)
    if n == 0:
        return pdf
    d_pdf = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, pdf.nbytes)
    _launch(rt, "pdf_batch", n, local_size, np.int32(s.kind_id), np.float32(p),
            _to_device(rt, wi), _to_device(rt, wo_arr), np.uint32(len(wo_arr) > 1), d_pdf)
    cl.enqueue_copy(rt.queue, pdf, d_pdf)
    return pdf


def _launch_ggx_philox(rt: Runtime, seed: int, id_base: int, n: int, sample: int, alpha: float,
                       d_wo, wo_step: int, d_dirs, d_pdf, local_size=None) -> None:
    lo, hi = split_seed(seed)
    _launch(rt, "sample_ggx_philox", n, local_size, np.uint32(lo), np.uint32(hi),
            np.uint32(id_base), np.uint32(sample), np.float32(alpha), d_wo, np.uint32(wo_step),
            d_dirs, d_pdf)


def sample_ggx_philox_device(rt: Runtime, seed: int, id_base: int, n: int, sample: int,
                             alpha: float, wo, local_size: Optional[int] = None) -> tuple:
    """GGX visible-normal samples of streams id_base.. id_base+n-1 with uniforms drawn on the
    device (sample index ``sample``, two uniforms): (dirs (n, 3), pdf (n,)), float32."""
    s = KINDS["ggx"]
    wo_arr, alpha = _check_wo(s, "ggx", wo, n), _check_param(s, "ggx", alpha)
    dirs, pdf = np.empty((n, 3), np.float32), np.empty(n, np.float32)
    if n == 0:
        return dirs, pdf
    d_dirs = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, dirs.nbytes)
    d_pdf = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, pdf.nbytes)
    _launch_ggx_philox(rt, seed, id_base, n, sample, alpha, _to_device(rt, wo_arr),
                       int(len(wo_arr) > 1), d_dirs, d_pdf, local_size)
    cl.enqueue_copy(rt.queue, dirs, d_dirs)
    cl.enqueue_copy(rt.queue, pdf, d_pdf)
    return dirs, pdf


def bench_sampling(rt: Runtime, n: int, alpha: float = 0.3, seed: int = 1) -> Callable[[], None]:
    """For ``pyclrender bench kernels``: device buffers for n GGX visible-normal samples (one wo
    per item, uniforms from Philox in the kernel); returns a function that launches the kernel
    once and waits for it."""
    if int(n) < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    n = int(n)
    u = np.random.default_rng(seed).random((n, 2))
    wo, _ = sample_cosine_hemisphere_numpy(u)
    wo[:, 2] = np.maximum(wo[:, 2], 1e-3)
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    d_wo = _to_device(rt, wo)
    d_dirs = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, n * 12)
    d_pdf = cl.Buffer(rt.ctx, cl.mem_flags.WRITE_ONLY, n * 4)
    calls = [0]

    def run() -> None:
        _launch_ggx_philox(rt, seed, 0, n, calls[0], alpha, d_wo, 1, d_dirs, d_pdf)
        calls[0] += 1
        rt.queue.finish()
    return run


# ---- selfchecks ----------------------------------------------------------------------------------

SELFCHECK_PARAMS = {"uniform_sphere": None, "cosine_hemisphere": None, "phong": 20.0,
                    "ward": 0.2, "ggx": 0.3, "cone": 0.05}


def well_conditioned(wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """Where |wo.h| = |wo + wi| / 2 > 0.01. Near wi = -wo (below the surface) half-vector pdfs,
    p_h / (4 |wo.h|), lose a relative 1e-7 / |wo.h| in fp32: compare kernels elsewhere."""
    return np.linalg.norm(np.asarray(wi, np.float64) + wo, axis=-1) / 2.0 > 1e-2


def _relative(got, want) -> float:
    return float(np.max(np.abs(got - want) / np.maximum(1.0, np.abs(want)), initial=0.0))


def _register_selfcheck(kind: str) -> None:
    @check(f"sampling: {kind} vs numpy")
    def _check_kind(rt: Runtime) -> tuple:
        """max |dirs - ref|, and pdf errors relative where the pdf exceeds 1, of the sampling
        kernel and of the pdf kernel (at float32 directions, the same input as numpy's)."""
        g = np.random.default_rng(11)
        n = 32 if rt.oclgrind else 4096
        u = g.random((n, 2)).astype(np.float32)
        wo = sample_cosine_hemisphere_numpy(g.random((n, 2)))[0].astype(np.float32)
        param = SELFCHECK_PARAMS[kind]
        dirs, pdf = sample_device(rt, kind, u, wo, param)
        want_dirs, want_pdf = sample_numpy(kind, u, wo, param)
        wi = want_dirs.astype(np.float32)
        at_wi, want_at_wi = pdf_device(rt, kind, wi, wo, param), pdf_numpy(kind, wi, wo, param)
        ok = well_conditioned(want_dirs, wo)
        err = max(float(np.max(np.abs(dirs - want_dirs))), _relative(pdf[ok], want_pdf[ok]),
                  _relative(at_wi[ok], want_at_wi[ok]))
        return err, 1e-4


for _kind in KINDS:
    _register_selfcheck(_kind)
