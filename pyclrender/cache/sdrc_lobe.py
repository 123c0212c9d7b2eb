"""Glossy-lobe importance samples at G-buffer points, in numpy, for the caches (SDRC shades with
them; SHRC projects the lobe onto SH with them).

Sample j of pixel i is the lobe's sampling routine (``pyclrender.core.sampling``) applied to the
uniforms of stream (seed, i), sample j: a function of (seed, pixel, j) alone, so any subset or
order of pixels gives the same directions. Samples below the shading or the geometric surface
are dropped (they count as zero, as in the MC kernel).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np

from ..core.brdf import glossy_numpy
from ..core.frame import frame_numpy, to_local_numpy, to_world_numpy
from ..core.rng import uniform_numpy
from ..core.sampling import sample_numpy, sample_phong_lobe_numpy

_LOBE_KIND = {1: "phong", 2: "ward", 3: "ggx"}  # material record lobe code -> sampler kind


def derived_seed(seed: int, purpose: int) -> int:
    """A seed for one purpose of a method, distinct from the others (64-bit mix)."""
    return (int(seed) * 0x9E3779B97F4A7C15 + 0x632BE59BD9B4E019 * (purpose + 1)) % 2 ** 64


def glossy_pixels(records: np.ndarray, gbuf) -> np.ndarray:
    """Mask of pixels whose material has a glossy lobe and that face the viewer."""
    mat = gbuf.material
    ok = mat >= 0
    lobe = np.zeros(gbuf.n, np.int32)
    lobe[ok] = records["lobe"][mat[ok]]
    facing = np.einsum("ij,ij->i", gbuf.shading_normal, gbuf.wo) > 0
    return ok & (lobe != 0) & facing


@dataclass
class LobeSamples:
    """Flat arrays over the kept samples."""

    pixel: np.ndarray      # (m,) int64 pixel index
    slot: np.ndarray       # (m,) int64 sample index j within the pixel
    direction: np.ndarray  # (m, 3) float64 world unit vectors
    weight: np.ndarray     # (m, 3) f_glossy cos(theta) / pdf
    pdf: np.ndarray        # (m,) solid-angle pdf
    n: int                 # samples drawn per pixel (the estimator divides by it)


def stratified_uniforms(n: int) -> np.ndarray:
    """Cell centres of a k x k grid, k = ceil(sqrt(n)), first n in row order, shape (n, 2)."""
    k = int(np.ceil(np.sqrt(n)))
    g = (np.stack(np.meshgrid(np.arange(k), np.arange(k), indexing="ij"), -1).reshape(-1, 2)
         + 0.5) / k
    return g[:n]


def sample_lobes(records: np.ndarray, gbuf, pixels: np.ndarray, n: int, seed: int,
                 uniforms: Optional[np.ndarray] = None) -> LobeSamples:
    """``n`` lobe samples at each of ``pixels`` (glossy pixels, see :func:`glossy_pixels`).

    ``uniforms`` (n, 2), when given, are used for every pixel (a fixed quadrature) instead of
    the per-pixel random streams.
    """
    pixels = np.asarray(pixels, np.int64)
    ns = gbuf.shading_normal[pixels].astype(np.float64)
    ns /= np.linalg.norm(ns, axis=1, keepdims=True)
    basis = frame_numpy(ns)
    wo = to_local_numpy(basis, gbuf.wo[pixels].astype(np.float64))
    wo /= np.linalg.norm(wo, axis=1, keepdims=True)
    if uniforms is None:
        u = uniform_numpy(seed, pixels.astype(np.uint32), n, 2).astype(np.float64)
    else:
        u = np.broadcast_to(np.asarray(uniforms, np.float64)[None], (len(pixels), n, 2))
    m = records[gbuf.material[pixels]]
    dirs = np.zeros((len(pixels), n, 3))
    pdf = np.zeros((len(pixels), n))
    for code, kind in _LOBE_KIND.items():
        sel = np.flatnonzero(m["lobe"] == code)
        for param in np.unique(m["exponent" if code == 1 else "alpha"][sel]):
            s = sel[(m["exponent" if code == 1 else "alpha"][sel] == param)]
            s = s[wo[s, 2] > 1e-6]
            if len(s) == 0:
                continue
            d, p = sample_numpy(kind, u[s].reshape(-1, 2), np.repeat(wo[s], n, axis=0),
                                float(param))
            dirs[s], pdf[s] = d.reshape(-1, n, 3), p.reshape(-1, n)
    wo_all = np.repeat(wo[:, None], n, axis=1)
    world = to_world_numpy(basis[:, None], dirs)
    ng = gbuf.geometric_normal[pixels].astype(np.float64)
    keep = (pdf > 0) & (dirs[..., 2] > 0) & (np.einsum("pnj,pj->pn", world, ng) > 0)
    pi, sj = np.nonzero(keep)
    f = glossy_numpy(m[pi], dirs[pi, sj], wo_all[pi, sj])
    weight = f * (dirs[pi, sj, 2] / pdf[pi, sj])[:, None]
    w = world[pi, sj]
    return LobeSamples(pixels[pi], sj.astype(np.int64), w / np.linalg.norm(w, axis=1)[:, None],
                       weight, pdf[pi, sj], n)


def probe_directions(gbuf, pixels: np.ndarray, exponents: np.ndarray, n: int) -> np.ndarray:
    """``n`` stratified directions per pixel of a Phong lobe about the mirror direction of the
    view, with exponent ``exponents`` (one a pixel), shape (len(pixels), n, 3), world space.

    SDRC traces them from a new record only for their hit distances: a lobe widened a few times
    finds the geometry that a neighbouring point's lobe would see (the record's own lobe can miss
    a nearby object that the lobe of a point a little way off hits).
    """
    pixels = np.asarray(pixels, np.int64)
    ns = gbuf.shading_normal[pixels].astype(np.float64)
    ns /= np.linalg.norm(ns, axis=1, keepdims=True)
    wo = gbuf.wo[pixels].astype(np.float64)
    axis = 2.0 * np.einsum("ij,ij->i", wo, ns)[:, None] * ns - wo
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    u = stratified_uniforms(n)
    exponents = np.asarray(exponents, np.float64)
    dirs = np.zeros((len(pixels), n, 3))
    for e in np.unique(exponents):
        sel = exponents == e
        d, _ = sample_phong_lobe_numpy(np.broadcast_to(u, (int(sel.sum()), n, 2)),
                                       axis[sel][:, None], float(e))
        dirs[sel] = d
    return dirs
