"""Cameras for relighting: the default framing, and an orbit about the target (the viewer's drag
and zoom), each a plain :class:`~pyclrender.scene.camera.Camera`."""
from __future__ import annotations

import math

import numpy as np

from ..scene.camera import Camera, framing_camera  # noqa: F401 (the default framing, re-exported)

MAX_PITCH = 89.0   # degrees: the view never reaches the up axis, where up x forward vanishes


def orbit(camera: Camera, yaw: float = 0.0, pitch: float = 0.0, zoom: float = 1.0) -> Camera:
    """``camera`` turned about its target: ``yaw`` degrees about its up vector, ``pitch`` degrees
    toward it (the elevation clamped to +-89 degrees), the distance divided by ``zoom`` (> 0)."""
    for name, v in (("yaw", yaw), ("pitch", pitch), ("zoom", zoom)):
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v}")
    if zoom <= 0:
        raise ValueError(f"zoom must be > 0, got {zoom}")
    target = np.asarray(camera.target)
    u = np.asarray(camera.up) / np.linalg.norm(camera.up)
    off = np.asarray(camera.eye) - target
    dist = float(np.linalg.norm(off))
    flat = off - (off @ u) * u                  # the view's heading: yaw 0 keeps it
    a = flat / np.linalg.norm(flat)             # nonzero: Camera refuses up along the view
    b = np.cross(u, a)
    el = math.degrees(math.asin(max(-1.0, min(1.0, float(off @ u) / dist)))) + pitch
    el = math.radians(max(-MAX_PITCH, min(MAX_PITCH, el)))
    az = math.radians(yaw)
    eye = target + (dist / zoom) * (math.cos(el) * (math.cos(az) * a + math.sin(az) * b) +
                                    math.sin(el) * u)
    return Camera(tuple(eye), camera.target, camera.up, camera.fov, camera.width, camera.height)
