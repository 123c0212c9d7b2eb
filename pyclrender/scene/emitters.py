"""Emitter records: area lights (on scene triangles), point, spot and environment lights.

Units follow Mitsuba 3: an area light's ``radiance`` (W sr^-1 m^-2), a point or spot light's
``intensity`` (W sr^-1, stored in ``radiance``), an environment's radiance times ``scale``.
An area light's triangles are those whose ``Scene.triangle_emitter`` equals its index.
A spot light is full strength inside ``beam_width`` and falls off smoothly to zero at
``cutoff_angle`` (both half-angles in degrees, as in Mitsuba's ``spot``).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .errors import SceneError

KINDS = ("area", "point", "spot", "environment")
IDENTITY16 = tuple(float(x) for x in np.eye(4).reshape(-1))


def _triple(value, what: str, nonnegative: bool = False) -> tuple:
    if isinstance(value, np.ndarray):
        value = value.tolist()
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.size != 3 or not np.all(np.isfinite(a)):
        raise SceneError(f"{what} must be one or three finite numbers, got {value!r}")
    if nonnegative and np.any(a < 0):
        raise SceneError(f"{what} must be non-negative, got {value!r}")
    return tuple(float(x) for x in a)


@dataclass(frozen=True)
class Emitter:
    """One row of the emitter table; build it with :func:`area_light`, :func:`point_light`, ... .

    ``filename`` (environment only) is a lat-long EXR/HDR map whose texels are scaled by
    ``scale``; without it the environment is the constant ``radiance``. ``to_world`` (16 floats,
    row-major) orients the environment map. An area light with ``radius`` > 0 is a sphere of
    that radius around ``position`` whose triangles are inscribed in it: it is sampled by the
    cone it subtends.
    """

    kind: str
    radiance: tuple = (1.0, 1.0, 1.0)
    position: tuple = (0.0, 0.0, 0.0)
    direction: tuple = (0.0, 0.0, 1.0)
    cutoff_angle: float = 20.0
    beam_width: float = 15.0
    filename: Optional[str] = None
    scale: float = 1.0
    to_world: tuple = field(default=IDENTITY16)
    radius: float = 0.0

    def __post_init__(self):
        if self.kind not in KINDS:
            raise SceneError(f"emitter kind {self.kind!r} is unknown (one of {KINDS})")
        label = f"{self.kind} emitter"
        object.__setattr__(self, "radiance", _triple(self.radiance, f"{label} radiance", True))
        object.__setattr__(self, "position", _triple(self.position, f"{label} position"))
        d = np.asarray(_triple(self.direction, f"{label} direction"))
        if np.linalg.norm(d) == 0:
            raise SceneError(f"{label} direction must be non-zero, got {self.direction!r}")
        object.__setattr__(self, "direction", tuple(float(x) for x in d / np.linalg.norm(d)))
        cut, beam = float(self.cutoff_angle), float(self.beam_width)
        if self.kind == "spot" and not (0 < beam <= cut <= 90):
            raise SceneError(f"spot emitter needs 0 < beam_width <= cutoff_angle <= 90 degrees, "
                             f"got beam_width={beam}, cutoff_angle={cut}")
        object.__setattr__(self, "cutoff_angle", cut)
        object.__setattr__(self, "beam_width", beam)
        if not (np.isfinite(self.scale) and self.scale >= 0):
            raise SceneError(f"{label} scale must be finite and >= 0, got {self.scale!r}")
        object.__setattr__(self, "scale", float(self.scale))
        if not (np.isfinite(self.radius) and self.radius >= 0) or (self.radius
                                                                    and self.kind != "area"):
            raise SceneError(f"{label} radius must be finite and >= 0 (area lights only), got "
                             f"{self.radius!r}")
        object.__setattr__(self, "radius", float(self.radius))
        if self.filename is not None and self.kind != "environment":
            raise SceneError(f"{label}: filename applies to environment emitters only")
        m = np.asarray(self.to_world, dtype=np.float64).reshape(-1)
        if m.size != 16 or not np.all(np.isfinite(m)):
            raise SceneError(f"{label} to_world must be 16 finite numbers")
        object.__setattr__(self, "to_world", tuple(float(x) for x in m))

    def intensity_power(self) -> float:
        """Emitted power (mean over rgb) of a point light, W; for a spot an upper bound.

        Area lights: see :meth:`Scene.emitter_power`.
        """
        s = float(np.mean(self.radiance))
        if self.kind == "point":
            return 4 * np.pi * s
        if self.kind == "spot":
            # Full intensity out to the cutoff bounds Mitsuba's smooth falloff from above.
            return 2 * np.pi * s * (1 - np.cos(np.radians(self.cutoff_angle)))
        raise SceneError(f"intensity_power() is for point and spot emitters, not {self.kind}")


def area_light(radiance, center=(0.0, 0.0, 0.0), radius: float = 0.0) -> Emitter:
    """Diffuse emission ``radiance`` from the triangles of the shape that carries it (a sphere
    of ``radius`` around ``center`` when radius > 0, its triangles inscribed in it)."""
    return Emitter("area", radiance=radiance, position=center, radius=radius)


def point_light(position, intensity) -> Emitter:
    """Isotropic point light at ``position`` with ``intensity`` (W/sr, rgb)."""
    return Emitter("point", radiance=intensity, position=position)


def spot_light(position, target, intensity, cutoff_angle: float = 20.0,
               beam_width: Optional[float] = None) -> Emitter:
    """Spot light at ``position`` aimed at ``target``; ``beam_width`` defaults to 3/4 cutoff."""
    beam = 0.75 * cutoff_angle if beam_width is None else beam_width
    d = np.subtract(_triple(target, "spot target"), _triple(position, "spot position"))
    return Emitter("spot", radiance=intensity, position=position, direction=d,
                   cutoff_angle=cutoff_angle, beam_width=beam)


def environment_light(radiance=(1.0, 1.0, 1.0), filename: Optional[str] = None,
                      scale: float = 1.0, to_world=IDENTITY16) -> Emitter:
    """Distant light: constant ``radiance``, or a lat-long map ``filename`` times ``scale``."""
    return Emitter("environment", radiance=radiance, filename=filename, scale=scale,
                   to_world=tuple(np.asarray(to_world, dtype=np.float64).reshape(-1)))
