"""The lat-long environment-map convention (Mitsuba 3's) shared by the path tracer
(``kernels/lights.h``) and PRT lighting: directions <-> (u, v), and texel solid angles."""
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
