"""Run-time lights of animation relighting: point, spot and rectangular area lights.

They are not part of the precompute: any number of them, anywhere, in any frame, optionally with
keyframes (position, direction and colour interpolated linearly, the direction renormalised).

On the command line a light is ``KIND:key=value:key=value...``::

    point:pos=-0.5,1.2,0.8:color=2,2,3
    spot:pos=0.3,1.8,0.5:dir=0,-1,0:cone=40:falloff=10:color=6,5,4
    area:pos=0,0.95,0:dir=0,-1,0:size=0.5,0.5:color=8,8,8

``pos`` is the position (an area light's centre), ``dir`` the spot's axis or the side an area light
emits to (or ``target=x,y,z`` instead of ``dir``), ``cone`` the spot's cutoff half-angle in degrees,
``falloff`` the width in degrees of its soft edge inside the cone (default cone / 4, as Mitsuba's
beam width of 3/4 the cutoff), ``color`` the intensity (point, spot: W/sr) or radiance (area), and
``size`` an area light's width and height. An area light's width runs along ``dir x up``
(``up`` = +y unless ``dir`` is nearly vertical, then +z); it is sampled on a fixed
``samples`` x ``samples`` grid (default 4), the same in every frame, so it cannot flicker.
A ``--lights FILE.toml`` holds ``[[light]]`` tables with the same keys (vectors as arrays) and,
optionally, ``keyframes = [{frame = 0, pos = [..]}, {frame = 23, pos = [..], color = [..]}]``.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Optional

import numpy as np

from ..scene.errors import SceneError

KINDS = {"point": 1, "spot": 2, "area": 0}
_KEYS = {"point": {"pos", "color"},
         "spot": {"pos", "dir", "target", "cone", "falloff", "color"},
         "area": {"pos", "dir", "target", "size", "color", "samples"}}
_KEYFRAME_KEYS = {"frame", "pos", "dir", "target", "color"}

# Mirrors dti_light_t of kernels/dti.cl (96 bytes); a test asserts the layout on every device.
LIGHT_DTYPE = np.dtype([("position", np.float32, 4), ("direction", np.float32, 4),
                        ("color", np.float32, 4), ("edge_u", np.float32, 4),
                        ("edge_v", np.float32, 4), ("cos_cutoff", np.float32),
                        ("cos_beam", np.float32), ("kind", np.int32), ("samples", np.int32)])


class LightError(SceneError):
    """A light specification is wrong; the message names the light, the key and the value."""


@dataclass(frozen=True)
class Light:
    """One run-time light; ``keys`` are (frame, {field: value}) keyframes overriding the base."""

    kind: str
    position: tuple
    color: tuple
    direction: tuple = (0.0, -1.0, 0.0)
    cone: float = 30.0
    falloff: float = 7.5
    size: tuple = (0.5, 0.5)
    samples: int = 4
    keys: tuple = field(default=())

    def at(self, t: float) -> "Light":
        """The light at frame ``t``: keyframes interpolated linearly, held outside their range."""
        if not self.keys:
            return self
        frames = [k[0] for k in self.keys]
        if t <= frames[0]:
            vals = dict(self.keys[0][1])
        elif t >= frames[-1]:
            vals = dict(self.keys[-1][1])
        else:
            i = int(np.searchsorted(frames, t, side="right")) - 1
            (fa, a), (fb, b) = self.keys[i], self.keys[i + 1]
            u = (t - fa) / (fb - fa)
            vals = {}
            for name in set(a) | set(b):
                va = np.asarray(a.get(name, getattr(self, name)))
                vb = np.asarray(b.get(name, getattr(self, name)))
                vals[name] = tuple((1 - u) * va + u * vb)
        if "direction" in vals:
            d = np.asarray(vals["direction"], np.float64)
            vals["direction"] = tuple(d / max(np.linalg.norm(d), 1e-30))
        return replace(self, keys=(), **vals)

    def frame_basis(self) -> tuple:
        """(edge_u, edge_v): half-size edge vectors of an area light's rectangle."""
        d = np.asarray(self.direction, np.float64)
        up = np.array([0.0, 1.0, 0.0]) if abs(d[1]) < 0.9 else np.array([0.0, 0.0, 1.0])
        u = np.cross(d, up)
        u /= np.linalg.norm(u)
        v = np.cross(u, d)
        return u * self.size[0] / 2, v * self.size[1] / 2

    def record(self) -> np.void:
        r = np.zeros((), LIGHT_DTYPE)
        r["position"][:3] = self.position
        r["direction"][:3] = self.direction
        r["color"][:3] = self.color
        r["kind"] = KINDS[self.kind]
        r["samples"] = self.samples
        if self.kind == "spot":
            r["cos_cutoff"] = math.cos(math.radians(self.cone))
            r["cos_beam"] = math.cos(math.radians(self.cone - self.falloff))
        if self.kind == "area":
            u, v = self.frame_basis()
            r["edge_u"][:3], r["edge_v"][:3] = u, v
        return r

    def power(self) -> float:
        """Emitted power (mean over rgb, W); an upper bound for a spot."""
        c = float(np.mean(self.color))
        if self.kind == "point":
            return 4 * math.pi * c
        if self.kind == "spot":
            return 2 * math.pi * c * (1 - math.cos(math.radians(self.cone)))
        return math.pi * c * self.size[0] * self.size[1]


def light_table(lights, t: float = 0.0) -> np.ndarray:
    """The lights at frame ``t`` as one LIGHT_DTYPE array (at least one record: an all-zero
    light of colour 0 when there are none, since OpenCL has no empty buffers)."""
    recs = [lt.at(t).record() for lt in lights]
    return np.array(recs, LIGHT_DTYPE) if recs else np.zeros(1, LIGHT_DTYPE)


def _vector(value, n: int, what: str, positive: bool = False) -> tuple:
    if isinstance(value, str):
        try:
            value = [float(x) for x in value.split(",")]
        except ValueError:
            raise LightError(f"{what}: expected {n} comma-separated numbers, got {value!r}") \
                from None
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise LightError(f"{what}: expected {n} numbers, got {value!r}") from None
    if a.size == 1 and n == 3:
        a = np.repeat(a, 3)
    if a.size != n or not np.all(np.isfinite(a)):
        raise LightError(f"{what}: expected {n} finite numbers, got {value!r}")
    if positive and np.any(a < 0):
        raise LightError(f"{what}: must be non-negative, got {value!r}")
    return tuple(float(x) for x in a)


def _number(value, what: str, lo: float, hi: float) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise LightError(f"{what}: expected a number, got {value!r}") from None
    if not (lo < x <= hi):
        raise LightError(f"{what}: must be in ({lo:g}, {hi:g}], got {value!r}")
    return x


def _direction(table: dict, pos: tuple, where: str) -> tuple:
    if "dir" in table and "target" in table:
        raise LightError(f"{where}: give dir or target, not both")
    if "target" in table:
        d = np.subtract(_vector(table["target"], 3, f"{where}: target"), pos)
    else:
        d = np.asarray(_vector(table.get("dir", (0, -1, 0)), 3, f"{where}: dir"))
    n = np.linalg.norm(d)
    if n == 0:
        raise LightError(f"{where}: dir: the direction is the zero vector")
    return tuple(d / n)


def light_from_table(table: dict, where: str) -> Light:
    """A Light from a table of the CLI's keys (string or array values)."""
    kind = table.get("type")
    if kind not in _KEYS:
        raise LightError(f"{where}: unknown light kind {kind!r} (one of point, spot, area)")
    extra = sorted(set(table) - _KEYS[kind] - {"type", "keyframes"})
    if extra:
        raise LightError(f"{where}: unknown key {extra[0]!r} for a {kind} light "
                         f"(allowed: {', '.join(sorted(_KEYS[kind]))})")
    for k in ("pos", "color"):
        if k not in table:
            raise LightError(f"{where}: missing key {k!r} (a {kind} light needs pos and color)")
    pos = _vector(table["pos"], 3, f"{where}: pos")
    color = _vector(table["color"], 3, f"{where}: color", positive=True)
    light = Light(kind, pos, color)
    if kind in ("spot", "area"):
        light = replace(light, direction=_direction(table, pos, where))
    if kind == "spot":
        cone = _number(table.get("cone", 30.0), f"{where}: cone", 0.0, 90.0)
        falloff = _number(table.get("falloff", cone / 4), f"{where}: falloff", 0.0, cone)
        light = replace(light, cone=cone, falloff=falloff)
    if kind == "area":
        size = _vector(table.get("size", (0.5, 0.5)), 2, f"{where}: size")
        if min(size) <= 0:
            raise LightError(f"{where}: size: width and height must be > 0, got {size}")
        samples = table.get("samples", 4)
        try:
            ok = float(samples) == int(samples) and 1 <= int(samples) <= 16
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise LightError(f"{where}: samples: an integer in [1, 16], got {samples!r}")
        light = replace(light, size=size, samples=int(samples))
    if "keyframes" in table:
        light = replace(light, keys=_keyframes(table["keyframes"], light, where))
    return light


def _keyframes(items, light: Light, where: str) -> tuple:
    if not isinstance(items, list) or not items:
        raise LightError(f"{where}: keyframes: a non-empty list of tables")
    keys = []
    for i, k in enumerate(items):
        at = f"{where}: keyframes[{i}]"
        if not isinstance(k, dict) or "frame" not in k:
            raise LightError(f"{at}: a table with a frame, got {k!r}")
        extra = sorted(set(k) - _KEYFRAME_KEYS)
        if extra:
            raise LightError(f"{at}: unknown key {extra[0]!r} (allowed: "
                             f"{', '.join(sorted(_KEYFRAME_KEYS))})")
        frame = _number(k["frame"], f"{at}: frame", -1e9, 1e9)
        vals = {}
        pos = light.position
        if "pos" in k:
            vals["position"] = pos = _vector(k["pos"], 3, f"{at}: pos")
        if "color" in k:
            vals["color"] = _vector(k["color"], 3, f"{at}: color", positive=True)
        if "dir" in k or "target" in k:
            vals["direction"] = _direction(k, pos, at)
        keys.append((frame, vals))
    frames = [f for f, _ in keys]
    if any(b <= a for a, b in zip(frames, frames[1:])):
        raise LightError(f"{where}: keyframes: frames must increase strictly, got {frames}")
    return tuple(keys)


def parse_light(spec: str) -> Light:
    """A Light from the CLI form ``KIND:key=value:...``; LightError names the bad part."""
    where = f"light {spec!r}"
    parts = spec.split(":")
    table = {"type": parts[0].strip().lower()}
    if table["type"] not in _KEYS:
        raise LightError(f"{where}: unknown light kind {parts[0]!r} (one of point, spot, area; "
                         f"e.g. point:pos=0,1,0:color=1,1,1)")
    for part in parts[1:]:
        key, eq, value = part.partition("=")
        key = key.strip()
        if not eq or not key:
            raise LightError(f"{where}: {part!r} is not key=value")
        if key in table:
            raise LightError(f"{where}: key {key!r} given twice")
        table[key] = value.strip()
    return light_from_table(table, where)


def load_lights(path) -> list:
    """The ``[[light]]`` tables of a TOML file."""
    path = Path(path)
    if not path.is_file():
        raise LightError(f"{path}: lights file not found")
    try:
        with open(path, "rb") as fh:
            doc = tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise LightError(f"{path}: not valid TOML ({exc})") from None
    extra = sorted(set(doc) - {"light"})
    if extra:
        raise LightError(f"{path}: unknown key {extra[0]!r} (the file holds [[light]] tables)")
    items = doc.get("light", [])
    if not isinstance(items, list) or not items:
        raise LightError(f"{path}: light: no [[light]] tables")
    return [light_from_table(t, f"{path}: light[{i}]") for i, t in enumerate(items)]


def lights_from_args(specs: Optional[list], files: Optional[list]) -> list:
    """Lights from repeated ``--light`` specs and ``--lights`` files, in that order."""
    out = [parse_light(s) for s in (specs or [])]
    for f in files or []:
        out.extend(load_lights(f))
    return out


def light_to_table(light: Light) -> dict:
    """The table form of ``light`` (the keys of ``--lights FILE.toml``, vectors as lists):
    ``light_from_table(light_to_table(x), ...)`` gives ``x`` back (up to float rounding)."""
    t = {"type": light.kind, "pos": list(light.position), "color": list(light.color)}
    if light.kind in ("spot", "area"):
        t["dir"] = list(light.direction)
    if light.kind == "spot":
        t["cone"], t["falloff"] = light.cone, light.falloff
    if light.kind == "area":
        t["size"], t["samples"] = list(light.size), light.samples
    names = {"position": "pos", "direction": "dir", "color": "color"}
    if light.keys:
        t["keyframes"] = [{"frame": f, **{names[k]: list(v) for k, v in vals.items()}}
                          for f, vals in light.keys]
    return t
