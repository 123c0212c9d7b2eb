"""Named material records of the scene's material table.

Each :class:`Material` holds exactly the fields of the device's ``Material`` struct
(``kernels/material.h``: diffuse, specular, exponent, alpha, lobe, fresnel) plus the name scene
files use. :meth:`Material.to_record` goes through :mod:`pyclrender.core.material`'s constructors,
so the table obeys the same energy and range checks as every other material in the toolkit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core import material as core
from .errors import SceneError

LOBES = ("none", "phong", "ward", "ggx")          # LOBE_NONE 0 .. LOBE_GGX 3
FRESNELS = ("none", "schlick", "dielectric")      # FRESNEL_NONE 0, SCHLICK 1, DIELECTRIC 2


def _rgb(value, name: str, field: str) -> tuple:
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.size == 1:
        a = np.repeat(a, 3)
    if a.size != 3 or not np.all(np.isfinite(a)):
        raise SceneError(f"material {name!r}: {field} must be one or three finite numbers, "
                         f"got {value!r}")
    return tuple(float(np.float32(x)) for x in a)  # exactly what the float32 record holds


@dataclass(frozen=True)
class Material:
    """One row of the material table; build it with :func:`lambert`, :func:`phong`, ... .

    ``diffuse`` is the Lambertian base; ``specular`` the lobe's reflectance (Phong ks, Ward
    rho_s, GGX reflectance or Schlick F0). Diffuse plus a glossy lobe is the layered material.
    """

    name: str
    diffuse: tuple = (0.0, 0.0, 0.0)
    specular: tuple = (0.0, 0.0, 0.0)
    exponent: float = 0.0
    alpha: float = 0.0
    lobe: str = "none"
    fresnel: str = "none"

    def __post_init__(self):
        n = self.name
        if not isinstance(n, str) or not n:
            raise SceneError(f"material name must be a non-empty string, got {n!r}")
        if self.lobe not in LOBES:
            raise SceneError(f"material {n!r}: unknown lobe {self.lobe!r} (one of {LOBES})")
        if self.fresnel not in FRESNELS:
            raise SceneError(f"material {n!r}: unknown fresnel {self.fresnel!r} "
                             f"(one of {FRESNELS})")
        object.__setattr__(self, "diffuse", _rgb(self.diffuse, n, "diffuse"))
        object.__setattr__(self, "specular", _rgb(self.specular, n, "specular"))
        object.__setattr__(self, "exponent", float(np.float32(self.exponent)))
        object.__setattr__(self, "alpha", float(np.float32(self.alpha)))
        if self.lobe == "none" and any(self.specular):
            raise SceneError(f"material {n!r}: specular {self.specular} given without a lobe")
        coated = self.fresnel == "dielectric"   # the exponent holds the coating's eta
        if self.lobe == "phong" and self.alpha or (self.lobe in ("ward", "ggx") and self.exponent
                                                   and not coated):
            raise SceneError(f"material {n!r}: {self.lobe} takes "
                             f"{'exponent' if self.lobe == 'phong' else 'alpha'} only")
        self.to_record()  # the core constructors' checks, now rather than at render time

    @property
    def kind(self) -> str:
        """``lambert``, ``phong``, ``ward``, ``ggx``, or ``layered-<lobe>`` with a diffuse base."""
        if self.lobe == "none":
            return "lambert"
        return f"layered-{self.lobe}" if any(self.diffuse) else self.lobe

    def to_record(self) -> np.void:
        """This material as one record of ``pyclrender.core.material.MATERIAL_DTYPE``."""
        try:
            if self.lobe == "none":
                return core.lambert(self.diffuse)
            if self.lobe == "phong":
                return core.phong(self.specular, self.exponent, kd=self.diffuse)
            if self.lobe == "ward":
                return core.ward(self.specular, self.alpha, kd=self.diffuse)
            if self.fresnel == "dielectric":
                return core.ggx_coated(self.specular, self.alpha, self.exponent, self.diffuse)
            return core.ggx(self.specular, self.alpha, fresnel=self.fresnel, kd=self.diffuse)
        except ValueError as exc:
            raise SceneError(f"material {self.name!r} ({self.kind}): {exc}") from None


def material_table(materials) -> np.ndarray:
    """The records of ``materials`` as one ``MATERIAL_DTYPE`` array, in table order."""
    return core.material_table([m.to_record() for m in materials])


def lambert(name: str, albedo) -> Material:
    """Lambertian reflector with reflectance ``albedo`` (rgb in [0, 1])."""
    return Material(name, diffuse=albedo)


def phong(name: str, ks, exponent: float, kd=0.0) -> Material:
    """Normalised modified Phong lobe (Lafortune & Willems 1994) over a diffuse base ``kd``."""
    return Material(name, diffuse=kd, specular=ks, exponent=exponent, lobe="phong")


def ward(name: str, rho_s, alpha: float, kd=0.0) -> Material:
    """Isotropic Ward lobe (Ward 1992) of roughness ``alpha`` over a diffuse base ``kd``."""
    return Material(name, diffuse=kd, specular=rho_s, alpha=alpha, lobe="ward")


def roughplastic(name: str, kd, alpha: float, eta: float, ks=1.0,
                 nonlinear: bool = False) -> Material:
    """Mitsuba's roughplastic: GGX dielectric coating of index ``eta`` over diffuse ``kd``."""
    from ..core.roughplastic import roughplastic as record

    try:
        r = record(kd, alpha, eta, ks, nonlinear)
    except ValueError as exc:
        raise SceneError(f"material {name!r} (roughplastic): {exc}") from None
    return Material(name, diffuse=r["diffuse"][:3], specular=r["specular"][:3],
                    exponent=float(r["exponent"]), alpha=float(r["alpha"]), lobe="ggx",
                    fresnel="dielectric")


def ggx(name: str, reflectance, alpha: float, fresnel: str = "none", kd=0.0) -> Material:
    """GGX microfacet conductor (Walter et al. 2007); ``reflectance`` is F0 under Schlick."""
    return Material(name, diffuse=kd, specular=reflectance, alpha=alpha, lobe="ggx",
                    fresnel=fresnel)
