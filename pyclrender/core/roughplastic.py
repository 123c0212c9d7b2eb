"""Mitsuba's ``roughplastic`` as a material record: a GGX dielectric coating over a Lambertian
base (kernels/material.h, FRESNEL_DIELECTRIC).

The base's light is scattered back and forth under the coating; Mitsuba sums that series with
the coating's internal reflectance Fdr, the cosine-weighted hemispherical albedo of the *rough*
interface seen from inside (relative index 1 / eta), and so does this module: by quadrature of
the same GGX lobe the kernels evaluate (the smooth-interface Fdr would be ~6 % too high at
alpha 0.1, and the base as much too bright).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np

from .brdf import directional_albedo, ggx_numpy
from .material import ETA_MAX, FRESNEL_DIELECTRIC, Color, _rgb, _roughness, ggx_coated

_NODES = 12   # Gauss-Legendre nodes in cos(theta), half each side of the critical angle


@lru_cache(maxsize=256)
def internal_reflectance(eta: float, alpha: float) -> float:
    """Fdr of a GGX interface of roughness ``alpha`` seen from the side of index ``eta``."""
    # Gauss-Legendre on each side of the critical angle, where the smooth R has its kink
    x, w = np.polynomial.legendre.leggauss(_NODES // 2)
    mu_c = np.sqrt(1.0 - 1.0 / eta ** 2)
    mu = np.concatenate([0.5 * mu_c * (x + 1.0), mu_c + 0.5 * (1.0 - mu_c) * (x + 1.0)])
    w = np.concatenate([w * mu_c, w * (1.0 - mu_c)])   # weights of the [0, 1] rule, times 2
    one = np.ones(3)

    def lobe(wi, wo):
        return ggx_numpy(one, alpha, np.full(len(wi), FRESNEL_DIELECTRIC), wi, wo,
                         np.full(len(wi), 1.0 / eta))

    r = [directional_albedo(lobe, float(np.arccos(m)), "half", alpha)[0] for m in mu]
    return float(np.sum(w * mu * np.asarray(r)))   # 2 int R mu dmu over [0, 1]


def roughplastic(kd: Color, alpha: float, eta: float, ks: Color = 1.0,
                 nonlinear: bool = False) -> np.void:
    """Mitsuba's ``roughplastic`` record.

    Parameters
    ----------
    kd : float or 3 floats in [0, 1]
        ``diffuse_reflectance`` of the base.
    alpha : float in [1e-3, 1]
        GGX roughness of the coating.
    eta : float in (1, 4]
        Relative index of refraction (``int_ior / ext_ior``).
    ks : float or 3 floats in [0, 1], default=1
        ``specular_reflectance``, a tint of the coating's Fresnel reflection.
    nonlinear : bool, default=False
        Mitsuba's ``nonlinear``: the base's colour shifts with internal scattering
        (``kd / (1 - kd Fdr)`` instead of ``kd / (1 - Fdr)``).

    The record keeps ``kd / ((1 - Fdr) eta^2)`` as its diffuse and eta as its exponent.
    """
    kd_, ks_ = _rgb(kd, "kd"), _rgb(ks, "ks")
    a = _roughness(alpha)
    e = float(eta)
    if not np.isfinite(e) or not 1.0 < e <= ETA_MAX:
        raise ValueError(f"eta must lie in (1, {ETA_MAX:g}], got {eta!r}")
    fdr = internal_reflectance(float(np.float32(e)), float(np.float32(a)))
    kd_eff = kd_ / ((1.0 - (kd_ * fdr if nonlinear else fdr)) * e * e)
    return ggx_coated(ks_, a, e, kd_eff)
