"""Radiance HDR (RGBE) images, read and written with numpy.

Written here rather than taken from a library: the image libraries on PyPI either lack HDR
(Pillow) or fetch a native plugin at run time (imageio's FreeImage), and the format is small.
Reads the new run-length encoding and flat scanlines, in the standard ``-Y H +X W`` orientation;
accepts the header quirks of real files (repeated ``#?RADIANCE``, comments, ``PRIMARIES=``).
Decoding follows Radiance's ``colr_color``: value = (mantissa + 0.5) * 2**(exponent - 136).
"""
from __future__ import annotations

import os
from typing import Union

import numpy as np

from .atomic import atomic_path


MAX_SIDE = 1 << 16   # a larger side is a corrupt header, not a map anyone has


class HDRFormatError(ValueError):
    """The file is not a readable Radiance HDR image; the message names the file and the fault."""


def _header(data: bytes, path: str) -> tuple:
    if not (data.startswith(b"#?RADIANCE") or data.startswith(b"#?RGBE")):
        raise HDRFormatError(f"{path}: not a Radiance HDR file (no '#?RADIANCE' signature)")
    pos, fmt = 0, None
    while True:
        end = data.find(b"\n", pos)
        if end < 0:
            raise HDRFormatError(f"{path}: header has no end (missing blank line)")
        line = data[pos:end].strip()
        pos = end + 1
        if not line:
            break
        if line.startswith(b"FORMAT="):
            fmt = line[7:].decode("ascii", "replace")
    if fmt not in (None, "32-bit_rle_rgbe"):
        raise HDRFormatError(f"{path}: FORMAT={fmt} is not supported (only 32-bit_rle_rgbe)")
    end = data.find(b"\n", pos)
    res = data[pos:end].split()
    if len(res) != 4 or res[0] != b"-Y" or res[2] != b"+X":
        raise HDRFormatError(f"{path}: resolution line {data[pos:end]!r} unsupported "
                             "(only the standard '-Y H +X W')")
    try:
        h, w = int(res[1]), int(res[3])
    except ValueError:
        h = w = 0
    if not (1 <= h <= MAX_SIDE and 1 <= w <= MAX_SIDE):
        raise HDRFormatError(f"{path}: resolution line {data[pos:end]!r}: sides must be integers "
                             f"in [1, {MAX_SIDE}]")
    return h, w, end + 1


def _scanline_rle(data: bytes, pos: int, width: int, out: np.ndarray, path: str, row: int) -> int:
    for c in range(4):
        x = 0
        while x < width:
            if pos >= len(data):
                raise HDRFormatError(f"{path}: truncated at scanline {row}")
            count = data[pos]
            pos += 1
            if count > 128:
                count -= 128
                if x + count > width:
                    raise HDRFormatError(f"{path}: run overflows scanline {row}")
                out[x:x + count, c] = data[pos]
                pos += 1
            else:
                if count == 0 or x + count > width:
                    raise HDRFormatError(f"{path}: bad literal run in scanline {row}")
                if pos + count > len(data):
                    raise HDRFormatError(f"{path}: truncated at scanline {row}")
                out[x:x + count, c] = np.frombuffer(data, np.uint8, count, pos)
                pos += count
            x += count
    return pos


def rgbe_to_float(rgbe: np.ndarray) -> np.ndarray:
    rgbe = np.asarray(rgbe, dtype=np.uint8)
    e = rgbe[..., 3].astype(np.int32)
    scale = np.where(e > 0, np.ldexp(1.0, e - 136), 0.0)
    return ((rgbe[..., :3].astype(np.float64) + 0.5) * scale[..., None]).astype(np.float32)


def float_to_rgbe(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb, dtype=np.float64)
    m = rgb.max(axis=-1)
    frac, exp = np.frexp(m)
    ok = m > 1e-32
    scale = np.where(ok, frac * 256.0 / np.where(ok, m, 1.0), 0.0)
    out = np.zeros(rgb.shape[:-1] + (4,), dtype=np.uint8)
    out[..., :3] = np.clip(np.floor(rgb * scale[..., None]), 0, 255).astype(np.uint8)
    out[..., 3] = np.where(ok, exp + 128, 0).astype(np.uint8)
    return out


def read_hdr(path: Union[str, os.PathLike]) -> np.ndarray:
    """A Radiance HDR file as float32 (H, W, 3), top row first."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such HDR file: {path}")
    with open(path, "rb") as f:
        data = f.read()
    height, width, pos = _header(data, path)
    rgbe = np.zeros((height, width, 4), dtype=np.uint8)
    for y in range(height):
        head = data[pos:pos + 4]
        if 8 <= width < 32768 and len(head) == 4 and head[0] == 2 and head[1] == 2 and \
                not head[2] & 0x80:
            if (head[2] << 8 | head[3]) != width:
                raise HDRFormatError(f"{path}: scanline {y} length {head[2] << 8 | head[3]} "
                                     f"differs from width {width}")
            pos = _scanline_rle(data, pos + 4, width, rgbe[y], path, y)
        else:  # flat scanline
            n = width * 4
            if pos + n > len(data):
                raise HDRFormatError(f"{path}: truncated at scanline {y}")
            flat = np.frombuffer(data, np.uint8, n, pos).reshape(width, 4)
            if np.any((flat[:, 0] == 1) & (flat[:, 1] == 1) & (flat[:, 2] == 1)):
                raise HDRFormatError(f"{path}: old-style run-length encoding is not supported")
            rgbe[y] = flat
            pos += n
    return rgbe_to_float(rgbe)


def write_hdr(path: Union[str, os.PathLike], image: np.ndarray) -> None:
    """Write float (H, W, 3) as a flat (uncompressed) Radiance HDR file, atomically."""
    image = np.asarray(image)
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"write_hdr: expected (H, W, 3), got {image.shape}")
    h, w = image.shape[:2]
    head = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {h} +X {w}\n".encode("ascii")
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(head)
            f.write(float_to_rgbe(image).tobytes())
