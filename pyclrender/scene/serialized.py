"""Mitsuba's ``.serialized`` meshes: zlib-compressed triangle meshes, several to a file.

Layout (Mitsuba's documentation of the ``serialized`` shape; little-endian): each mesh is the
header ``uint16 0x041C, uint16 version (3 or 4)`` and one zlib stream holding ``uint32 flags``,
the name (version 4: null-terminated UTF-8), ``uint64`` vertex and triangle counts, positions,
then normals, texture coordinates and colours when the flags say so, then the triangles'
vertex indices (``uint32``; ``uint64`` beyond 2^32 vertices). The file ends with each mesh's byte
offset (``uint64``; ``uint32`` in version 3) and the ``uint32`` number of meshes.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from ..imageio.atomic import atomic_path
from .errors import SceneError

MAGIC = 0x041C
HAS_NORMALS, HAS_TEXCOORDS, HAS_COLORS, FACE_NORMALS = 0x0001, 0x0002, 0x0008, 0x0010
SINGLE, DOUBLE = 0x1000, 0x2000


def _offsets(data: bytes, path: Path) -> tuple:
    if len(data) < 8:
        raise SceneError(f"{path}: not a Mitsuba serialized mesh (only {len(data)} bytes)")
    magic, version = struct.unpack_from("<HH", data, 0)
    if magic != MAGIC or version not in (3, 4):
        raise SceneError(f"{path}: not a Mitsuba serialized mesh (header {magic:#06x}, "
                         f"version {version}; expected 0x041c, version 3 or 4)")
    (count,) = struct.unpack_from("<I", data, len(data) - 4)
    width = 8 if version == 4 else 4
    table = len(data) - 4 - width * count
    if count == 0 or table < 0:
        raise SceneError(f"{path}: corrupt serialized file (its table names {count} meshes)")
    offsets = struct.unpack_from(f"<{count}{'Q' if width == 8 else 'I'}", data, table)
    return version, list(offsets), table


def load_serialized(path, shape_index: int = 0) -> tuple:
    """(vertices (V, 3), triangles (T, 3), normals (V, 3) or None) of mesh ``shape_index``."""
    path = Path(path)
    if not path.is_file():
        raise SceneError(f"{path}: filename: mesh file not found")
    data = path.read_bytes()
    version, offsets, end = _offsets(data, path)
    if not 0 <= shape_index < len(offsets):
        raise SceneError(f"{path}: shape_index {shape_index} is out of range (the file holds "
                         f"{len(offsets)} meshes)")
    start = offsets[shape_index] + 4
    stop = offsets[shape_index + 1] if shape_index + 1 < len(offsets) else end
    try:
        raw = zlib.decompressobj().decompress(data[start:stop])
    except zlib.error as exc:
        raise SceneError(f"{path}: mesh {shape_index}: corrupt zlib stream ({exc})") from None
    try:
        return _parse(raw, version)
    except (struct.error, ValueError) as exc:
        raise SceneError(f"{path}: mesh {shape_index}: truncated or corrupt ({exc})") from None


def _parse(raw: bytes, version: int) -> tuple:
    (flags,), pos = struct.unpack_from("<I", raw, 0), 4
    if version == 4:
        pos = raw.index(b"\0", pos) + 1
    nv, nt = struct.unpack_from("<QQ", raw, pos)
    pos += 16
    real = np.float64 if flags & DOUBLE else np.float32

    def take(dtype, count):
        nonlocal pos
        a = np.frombuffer(raw, dtype=np.dtype(dtype).newbyteorder("<"), count=count, offset=pos)
        pos += a.nbytes
        return a

    v = take(real, 3 * nv).reshape(-1, 3).astype(np.float64)
    n = take(real, 3 * nv).reshape(-1, 3).astype(np.float64) if flags & HAS_NORMALS else None
    if flags & HAS_TEXCOORDS:
        take(real, 2 * nv)
    if flags & HAS_COLORS:
        take(real, 3 * nv)
    t = take(np.uint64 if nv > 2 ** 32 else np.uint32, 3 * nt).reshape(-1, 3).astype(np.int64)
    if flags & FACE_NORMALS:
        n = None
    return v, t, n


def write_serialized(path, meshes: Sequence[tuple], names: Optional[Sequence[str]] = None
                     ) -> None:
    """Write meshes ``(vertices, triangles[, normals])`` as a version-4 serialized file."""
    out, offsets = bytearray(), []
    for i, mesh in enumerate(meshes):
        v = np.asarray(mesh[0], dtype="<f4")
        t = np.asarray(mesh[1], dtype="<u4")
        n = np.asarray(mesh[2], dtype="<f4") if len(mesh) > 2 and mesh[2] is not None else None
        name = (names[i] if names else f"mesh{i}").encode() + b"\0"
        body = struct.pack("<I", SINGLE | (HAS_NORMALS if n is not None else 0)) + name
        body += struct.pack("<QQ", len(v), len(t)) + v.tobytes()
        if n is not None:
            body += n.tobytes()
        body += t.tobytes()
        offsets.append(len(out))
        out += struct.pack("<HH", MAGIC, 4) + zlib.compress(body)
    out += struct.pack(f"<{len(offsets)}Q", *offsets) + struct.pack("<I", len(offsets))
    with atomic_path(path) as tmp:
        tmp.write_bytes(bytes(out))
