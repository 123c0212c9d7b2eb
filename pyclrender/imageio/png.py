"""PNG previews of linear images: exposure, a tone curve, the sRGB transfer function, 8 bits."""
from __future__ import annotations

import os
from typing import Union

import numpy as np

from .atomic import atomic_path

TONEMAPS = ("clamp", "reinhard")


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def tonemap_srgb(image: np.ndarray, exposure: float = 0.0, tonemap: str = "clamp") -> np.ndarray:
    """Linear (H, W[, 3]) -> uint8 sRGB: scale by 2**exposure, then clamp or Reinhard x/(1+x).
    NaN and negative values (which a correct renderer never makes) show as black."""
    if tonemap not in TONEMAPS:
        raise ValueError(f"tonemap must be one of {TONEMAPS}, got {tonemap!r}")
    x = np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    x = np.maximum(x, 0.0) * 2.0 ** float(exposure)
    if tonemap == "reinhard":
        x = x / (1.0 + x)
    return np.round(srgb_encode(x) * 255.0).astype(np.uint8)


def write_png(path: Union[str, os.PathLike], image: np.ndarray, exposure: float = 0.0,
              tonemap: str = "clamp") -> None:
    from PIL import Image  # Pillow: a dependency of the package

    pixels = tonemap_srgb(image, exposure, tonemap)
    if pixels.ndim == 3 and pixels.shape[2] == 1:
        pixels = pixels[..., 0]
    with atomic_path(path) as tmp:
        Image.fromarray(pixels).save(tmp, format="PNG")
