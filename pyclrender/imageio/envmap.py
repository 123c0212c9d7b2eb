"""Lat-long environment maps from EXR or Radiance HDR files, as float32 (H, W, 3)."""
from __future__ import annotations

import os
from typing import Union

import numpy as np

from .exr import read_exr
from .hdr import read_hdr


def read_envmap(path: Union[str, os.PathLike]) -> np.ndarray:
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".hdr":
        image = read_hdr(path)
    elif ext == ".exr":
        layers, _ = read_exr(path)
        image = next(v for v in layers.values() if v.ndim == 3)
    else:
        raise ValueError(f"environment map {path}: unsupported extension {ext!r} (use .exr or .hdr)")
    h, w = image.shape[:2]
    if w != 2 * h:
        raise ValueError(f"environment map {path}: {w} x {h} is not a 2:1 lat-long image")
    if not np.all(np.isfinite(image)) or np.any(image < 0):
        raise ValueError(f"environment map {path}: contains negative, NaN or Inf values")
    return image
