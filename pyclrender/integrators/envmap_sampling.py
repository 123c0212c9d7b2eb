"""Environment-map importance sampling tables and the lat-long convention of ``kernels/lights.h``.

Texels are chosen with probability proportional to luminance times sin(theta) of their row (a
piecewise-constant density over the map), rows by a marginal CDF and columns by a conditional CDF
per row; a direction's solid-angle pdf is p_texel * W * H / (2 pi^2 sin(theta)).
"""
from __future__ import annotations

import numpy as np

LUMINANCE = np.array([0.2126, 0.7152, 0.0722])


def direction_to_uv(d: np.ndarray) -> np.ndarray:
    """Unit directions (..., 3) in map space -> (u, v) in [0, 1)^2 (Mitsuba 3's convention)."""
    d = np.asarray(d, dtype=np.float64)
    u = np.mod(np.arctan2(d[..., 0], -d[..., 2]) / (2 * np.pi), 1.0)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / np.pi
    return np.stack([u, v], axis=-1)


def uv_to_direction(uv: np.ndarray) -> np.ndarray:
    uv = np.asarray(uv, dtype=np.float64)
    phi, theta = 2 * np.pi * uv[..., 0], np.pi * uv[..., 1]
    return np.stack([np.sin(theta) * np.sin(phi), np.cos(theta), -np.sin(theta) * np.cos(phi)], -1)


def texel_solid_angles(h: int, w: int) -> np.ndarray:
    """Solid angle of each texel row (h,): 2 pi / w * (cos theta0 - cos theta1)."""
    edges = np.linspace(0.0, np.pi, h + 1)
    return 2 * np.pi / w * (np.cos(edges[:-1]) - np.cos(edges[1:]))


def sampling_tables(rgb: np.ndarray) -> tuple:
    """(marginal (h+1,), conditional (h, w+1)) CDFs, float32, for an (h, w, 3) map.

    Weights are luminance times sin(theta) at the row centre; a map that is black everywhere is
    sampled uniformly over texels so the tables stay valid."""
    h, w = rgb.shape[:2]
    sin_t = np.sin((np.arange(h) + 0.5) / h * np.pi)
    weight = np.maximum(rgb.astype(np.float64) @ LUMINANCE, 0.0) * sin_t[:, None]
    if not weight.sum() > 0:
        weight = np.broadcast_to(sin_t[:, None], (h, w)).copy()
    rows = weight.sum(axis=1)
    marginal = np.concatenate([[0.0], np.cumsum(rows)]) / rows.sum()
    safe = np.where(rows > 0, rows, 1.0)
    conditional = np.concatenate([np.zeros((h, 1)), np.cumsum(weight, axis=1)], axis=1) / safe[:, None]
    conditional[rows == 0] = np.linspace(0.0, 1.0, w + 1)
    marginal[-1] = 1.0
    conditional[:, -1] = 1.0
    return marginal.astype(np.float32), conditional.astype(np.float32)


def mean_radiance(rgb: np.ndarray) -> float:
    """Mean over the sphere (solid-angle weighted) of the map's mean RGB radiance."""
    omega = texel_solid_angles(*rgb.shape[:2])
    return float((rgb.mean(axis=2) * omega[:, None]).sum() / (4 * np.pi))
