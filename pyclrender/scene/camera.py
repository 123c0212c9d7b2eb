"""Pinhole camera: look-at frame, vertical field of view, resolution."""
from __future__ import annotations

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
