"""Pinhole camera: look-at frame, vertical field of view, resolution."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SceneError


@dataclass(frozen=True)
class Camera:
    """Pinhole camera at ``eye`` looking at ``target``; ``fov`` is the vertical angle in degrees."""

    eye: tuple = (0.0, 0.0, 1.0)
    target: tuple = (0.0, 0.0, 0.0)
    up: tuple = (0.0, 1.0, 0.0)
    fov: float = 40.0
    width: int = 256
    height: int = 256

    def __post_init__(self):
        for name in ("eye", "target", "up"):
            v = np.asarray(getattr(self, name), dtype=np.float64).reshape(-1)
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise SceneError(f"camera {name} must be 3 finite numbers, "
                                 f"got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        fov = float(self.fov)
        if not 0 < fov < 180:
            raise SceneError(f"camera fov must be in (0, 180) degrees, got {self.fov!r}")
        object.__setattr__(self, "fov", fov)
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or not 1 <= int(v) <= 65536:
                raise SceneError(f"camera {name} must be an integer in [1, 65536], got {v!r}")
            object.__setattr__(self, name, int(v))
        self.basis()  # refuses eye == target and up parallel to the view

    def basis(self) -> tuple:
        """(right, up, forward) unit vectors (float64, right-handed: right = forward x up)."""
        f = np.subtract(self.target, self.eye)
        if np.linalg.norm(f) == 0:
            raise SceneError(f"camera eye and target coincide at {self.eye}")
        f /= np.linalg.norm(f)
        r = np.cross(f, self.up)
        if np.linalg.norm(r) < 1e-9:
            raise SceneError(f"camera up {self.up} is parallel to the view direction")
        r /= np.linalg.norm(r)
        return r, np.cross(r, f), f

    @property
    def aspect(self) -> float:
        """width / height."""
        return self.width / self.height

    def with_resolution(self, width: int, height: int) -> "Camera":
        """The same camera at another resolution (vertical fov kept)."""
        return Camera(self.eye, self.target, self.up, self.fov, width, height)


def camera_vectors(camera) -> np.ndarray:
    """eye, right, up, forward (4 floats each) with right/up scaled to the image plane."""
    right, up, forward = camera.basis()
    t = np.tan(np.radians(camera.fov) / 2)
    cam = np.zeros((4, 4), np.float32)
    cam[0, :3] = camera.eye
    cam[1, :3] = right * t * camera.aspect
    cam[2, :3] = up * t
    cam[3, :3] = forward
    return cam.reshape(-1)


def camera_rays(camera) -> tuple:
    """(origins, directions) of the camera's pixel-centre rays, (H*W, 3) float32, row-major."""
    cam = camera_vectors(camera).reshape(4, 4)[:, :3].astype(np.float64)
    eye, right, up, fwd = cam
    w, h = camera.width, camera.height
    sx = 2.0 * (np.arange(w) + 0.5) / w - 1.0
    sy = 1.0 - 2.0 * (np.arange(h) + 0.5) / h
    d = fwd + sx[None, :, None] * right + sy[:, None, None] * up
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    d = d.reshape(-1, 3).astype(np.float32)
    return np.broadcast_to(eye.astype(np.float32), d.shape).copy(), d


def framing_camera(vertices: np.ndarray, fov: float = 40.0, width: int = 512, height: int = 512,
                   up=(0.0, 1.0, 0.0)) -> Camera:
    """Looking at the bounding box's centre along -z (along +y when ``up`` is near z), far enough
    to frame its sphere."""
    u = np.asarray(up, dtype=np.float64)
    side = np.array([0.0, 0.0, 1.0])
    if abs(u @ side) > 0.7 * np.linalg.norm(u):
        side = np.array([0.0, -1.0, 0.0])
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    centre = (lo + hi) / 2.0
    radius = max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-6)
    half = math.radians(fov) / 2.0 * min(1.0, width / height)
    dist = 1.1 * radius / math.sin(half)
    return Camera(tuple(centre + dist * side), tuple(centre), tuple(up), fov, width, height)
