"""Environment-map importance sampling tables for ``kernels/lights.h`` (the lat-long convention
itself is :mod:`pyclrender.imageio.latlong`).

Texels are chosen with probability proportional to luminance times sin(theta) of their row (a
piecewise-constant density over the map), rows by a marginal CDF and columns by a conditional CDF
per row; a direction's solid-angle pdf is p_texel * W * H / (2 pi^2 sin(theta)).
"""
from __future__ import annotations

import numpy as np

from ..imageio.latlong import (LUMINANCE, direction_to_uv,  # noqa: F401  (re-exported)
                               texel_solid_angles, uv_to_direction)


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
