"""Keyframed rigid animation of shapes and the camera: a frame range, a frame rate and tracks.

A :class:`Track` holds keyframes (frame, translation, rotation quaternion, scale); between two
keyframes translation and scale are linear and the rotation is a quaternion slerp, outside the
first and last keyframe the track holds still. The transform of frame ``t`` is
``translate(T) . rotate(R) . scale(S)`` (scale first), applied to a shape's rest pose (its vertices
as the scene file places them) about ``pivot``; for the camera it moves eye, target and up.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Sequence

import numpy as np

from .errors import SceneError


def quaternion(axis: Sequence[float], degrees: float) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a right-handed rotation by ``degrees`` about ``axis``."""
    a = np.asarray(axis, dtype=np.float64).reshape(-1)
    n = np.linalg.norm(a)
    if a.shape != (3,) or not np.isfinite(n) or n == 0:
        raise SceneError(f"rotation axis must be 3 finite numbers, not all zero, got {axis!r}")
    h = np.radians(float(degrees)) / 2
    return np.concatenate([[np.cos(h)], np.sin(h) * a / n])


def slerp(q0: np.ndarray, q1: np.ndarray, u: float) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions along the shorter arc."""
    q0, q1 = np.asarray(q0, np.float64), np.asarray(q1, np.float64)
    d = float(q0 @ q1)
    if d < 0:           # q and -q are the same rotation: take the short way round
        q1, d = -q1, -d
    if d > 0.9995:      # nearly parallel: lerp is exact to rounding and avoids 0 / 0
        q = q0 + u * (q1 - q0)
        return q / np.linalg.norm(q)
    theta = np.arccos(d)
    return (np.sin((1 - u) * theta) * q0 + np.sin(u * theta) * q1) / np.sin(theta)


def quaternion_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation of unit quaternion (w, x, y, z)."""
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


@dataclass(frozen=True)
class Keyframe:
    """A pose at ``frame``: translation (3,), rotation quaternion (w, x, y, z), scale (3,)."""

    frame: float
    translate: tuple = (0.0, 0.0, 0.0)
    rotate: tuple = (1.0, 0.0, 0.0, 0.0)
    scale: tuple = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class Track:
    """Keyframes in increasing frame order, and the pivot the rotation and scale act about."""

    keys: tuple
    pivot: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self):
        if not self.keys:
            raise SceneError("an animation track needs at least one keyframe")
        frames = [k.frame for k in self.keys]
        if any(b <= a for a, b in zip(frames, frames[1:])):
            raise SceneError(f"keyframes must have strictly increasing frames, got {frames}")

    def pose(self, t: float) -> tuple:
        """(translation, quaternion, scale) at frame ``t``, held outside the keyed range."""
        ks = self.keys
        if t <= ks[0].frame:
            k = ks[0]
            return np.asarray(k.translate), np.asarray(k.rotate), np.asarray(k.scale)
        if t >= ks[-1].frame:
            k = ks[-1]
            return np.asarray(k.translate), np.asarray(k.rotate), np.asarray(k.scale)
        i = int(np.searchsorted([k.frame for k in ks], t, side="right")) - 1
        a, b = ks[i], ks[i + 1]
        u = (t - a.frame) / (b.frame - a.frame)
        tr = (1 - u) * np.asarray(a.translate) + u * np.asarray(b.translate)
        sc = (1 - u) * np.asarray(a.scale) + u * np.asarray(b.scale)
        return tr, slerp(a.rotate, b.rotate, u), sc

    def matrix(self, t: float) -> np.ndarray:
        """4x4 transform at frame ``t``: about the pivot, scale, then rotate, then translate."""
        tr, q, sc = self.pose(t)
        p = np.asarray(self.pivot, np.float64)
        m = np.eye(4)
        m[:3, :3] = quaternion_matrix(q) @ np.diag(sc)
        m[:3, 3] = p - m[:3, :3] @ p + tr
        return m


@dataclass(frozen=True)
class Animation:
    """Frames ``start`` .. ``end`` (inclusive) at ``fps``; tracks by shape name; a camera track."""

    start: int = 0
    end: int = 0
    fps: float = 24.0
    shapes: dict = field(default_factory=dict)
    camera: Optional[Track] = None

    def __post_init__(self):
        if int(self.start) != self.start or int(self.end) != self.end or self.end < self.start:
            raise SceneError(f"animation frames must be integers start <= end, got "
                             f"{self.start}..{self.end}")
        if not (np.isfinite(self.fps) and self.fps > 0):
            raise SceneError(f"animation fps must be > 0, got {self.fps!r}")

    @property
    def frames(self) -> range:
        return range(int(self.start), int(self.end) + 1)

    @property
    def n_frames(self) -> int:
        return int(self.end) - int(self.start) + 1

    def check_frame(self, t: float, where: str = "frame") -> float:
        if not (self.start <= t <= self.end):
            raise SceneError(f"{where} {t} is outside the animation's frames "
                             f"{self.start}..{self.end}")
        return float(t)


def parse_keyframes(items, where: str) -> Track:
    """A track from TOML ``keyframes = [{frame=0, translate=[..], rotate=[x,y,z,deg], scale=..}]``
    (and an optional ``pivot``, given separately by the caller)."""
    from .transforms import _vec3

    if not isinstance(items, list) or not items:
        raise SceneError(f"{where}: keyframes must be a non-empty list of tables")
    keys = []
    for i, k in enumerate(items):
        at = f"{where}: keyframes[{i}]"
        if not isinstance(k, dict):
            raise SceneError(f"{at}: each keyframe is a table, got {k!r}")
        extra = sorted(set(k) - {"frame", "translate", "rotate", "scale"})
        if extra:
            raise SceneError(f"{at}: unknown key {extra[0]!r} (allowed: frame, translate, "
                             f"rotate, scale)")
        if "frame" not in k or isinstance(k["frame"], bool) or \
                not isinstance(k["frame"], (int, float)):
            raise SceneError(f"{at}: frame: a number is required, got {k.get('frame')!r}")
        try:
            tr = tuple(_vec3(k.get("translate", [0, 0, 0]), "translate"))
            rot = k.get("rotate", [0, 1, 0, 0])
            if not isinstance(rot, list) or len(rot) != 4:
                raise ValueError(f"rotate is [axis_x, axis_y, axis_z, degrees], got {rot!r}")
            q = tuple(quaternion(rot[:3], rot[3]))
            s = np.asarray(k.get("scale", 1.0), np.float64).reshape(-1)
            s = np.repeat(s, 3) if s.size == 1 else s
            sc = tuple(_vec3(s, "scale"))
            if any(x == 0 for x in sc):
                raise ValueError(f"scale factors must be non-zero, got {k['scale']!r}")
        except (ValueError, TypeError, SceneError) as exc:
            raise SceneError(f"{at}: {exc}") from None
        keys.append(Keyframe(float(k["frame"]), tr, q, sc))
    try:
        return Track(tuple(keys))
    except SceneError as exc:
        raise SceneError(f"{where}: {exc}") from None
