"""OpenEXR images: linear float32, one named layer per buffer (beauty, direct, indirect, ...).

The first layer (``beauty`` by convention) is written as the plain ``R, G, B`` channels so any
viewer shows it; the others as ``NAME.R, NAME.G, NAME.B`` (or ``NAME.Y`` for one channel).
Metadata are written as string attributes prefixed ``pyclrender:``.
"""
from __future__ import annotations

import os
from typing import Mapping, Union

import numpy as np
import OpenEXR

from .atomic import atomic_path

_PREFIX = "pyclrender:"


def _channels(name: str, image: np.ndarray, primary: bool) -> dict:
    image = np.asarray(image, dtype=np.float32)
    if image.ndim == 2:
        image = image[..., None]
    if image.ndim != 3 or image.shape[2] not in (1, 3):
        raise ValueError(f"layer {name!r}: expected (H, W), (H, W, 1) or (H, W, 3), got {image.shape}")
    base = "" if primary else f"{name}."
    names = ("Y",) if image.shape[2] == 1 else ("R", "G", "B")
    return {base + c: np.ascontiguousarray(image[..., i]) for i, c in enumerate(names)}


def write_exr(path: Union[str, os.PathLike], layers: Mapping[str, np.ndarray],
              metadata: Mapping[str, object] = None) -> None:
    """Write ``layers`` (name -> (H, W[, 3]) array) to ``path`` atomically, with ``metadata``."""
    if not layers:
        raise ValueError("write_exr: no layers to write")
    shapes = {np.shape(v)[:2] for v in layers.values()}
    if len(shapes) != 1:
        raise ValueError(f"write_exr: layers differ in size: {sorted(shapes)}")
    channels = {}
    for i, (name, image) in enumerate(layers.items()):
        channels.update(_channels(name, image, primary=(i == 0)))
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage,
              _PREFIX + "layers": ",".join(layers)}
    for k, v in (metadata or {}).items():
        header[_PREFIX + str(k)] = str(v)
    with atomic_path(path) as tmp:
        OpenEXR.File(header, channels).write(str(tmp))


def read_exr(path: Union[str, os.PathLike]) -> tuple:
    """(layers, metadata) of an EXR: layers name -> float32 (H, W, 3) or (H, W); the plain RGB
    channels are returned under the first layer name recorded by :func:`write_exr`, else 'rgb'."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such EXR file: {path}")
    try:
        f = OpenEXR.File(path, separate_channels=True)
    except Exception as exc:  # the binding raises RuntimeError and others for a damaged file
        raise ValueError(f"{path}: not a readable OpenEXR file ({exc})") from None
    header = f.header()
    meta = {k[len(_PREFIX):]: v for k, v in header.items() if str(k).startswith(_PREFIX)}
    order = meta.pop("layers", "").split(",")
    primary = order[0] if order and order[0] else "rgb"
    groups: dict = {}
    for cname, ch in f.channels().items():
        layer, _, comp = cname.rpartition(".")
        groups.setdefault(layer or primary, {})[comp] = np.asarray(ch.pixels, dtype=np.float32)
    layers = {}
    for layer, comps in groups.items():
        if {"R", "G", "B"} <= set(comps):
            layers[layer] = np.stack([comps["R"], comps["G"], comps["B"]], axis=-1)
        elif len(comps) == 1:
            layers[layer] = next(iter(comps.values()))
        else:
            for c, v in comps.items():
                layers[f"{layer}.{c}"] = v
    return layers, meta
