"""Mitsuba ``<spectrum>`` values as linear sRGB, the way Mitsuba 3's RGB variants reduce them.

A single number is a constant spectrum: for a reflectance it is that grey; for an emitter Mitsuba
keeps the spectrum's hue, the slightly purple sRGB of the equal-energy white (``xyz_to_srgb(1)``).
Wavelength:value pairs are interpolated linearly and integrated against the CIE 1931 2-degree
observer; the observer here is the multi-lobe Gaussian fit of Wyman, Sloan and Shirley (2013,
JCGT 2(2)), within about 1 % of the tabulated curves. Reflectances are white-balanced so that a
constant spectrum of 1 stays white (Mitsuba integrates them under D65 to the same end; the
von Kries balance in sRGB used here agrees within a few per cent for smooth spectra) and clamped
to [0, 1]; emitters are left unbalanced and unbounded.
"""
from __future__ import annotations

import numpy as np
from scipy.integrate import trapezoid

from .errors import SceneError

CIE_MIN, CIE_MAX = 360.0, 830.0
# XYZ -> linear sRGB (Rec. 709 primaries, D65 white), as Mitsuba's xyz_to_srgb.
XYZ_TO_SRGB = np.array([[3.240479, -1.537150, -0.498535],
                        [-0.969256, 1.875991, 0.041556],
                        [0.055648, -0.204043, 1.057311]])

# (weight, mean nm, sigma below the mean, sigma above) of each lobe of x-bar, y-bar, z-bar.
_LOBES = (((1.056, 599.8, 37.9, 31.0), (0.362, 442.0, 16.0, 26.7), (-0.065, 501.1, 20.4, 26.2)),
          ((0.821, 568.8, 46.9, 40.5), (0.286, 530.9, 16.3, 31.1)),
          ((1.217, 437.0, 11.8, 36.0), (0.681, 459.0, 26.0, 13.8)))


def cie_xyz(wavelengths: np.ndarray) -> np.ndarray:
    """CIE 1931 colour-matching functions (N, 3) at ``wavelengths`` in nm."""
    w = np.asarray(wavelengths, dtype=np.float64)
    out = np.zeros((w.size, 3))
    for k, lobes in enumerate(_LOBES):
        for a, mu, s1, s2 in lobes:
            s = np.where(w < mu, s1, s2)
            out[:, k] += a * np.exp(-0.5 * ((w - mu) / s) ** 2)
    return out


_GRID = np.linspace(CIE_MIN, CIE_MAX, 2001)
_CMF = cie_xyz(_GRID)
_Y_NORM = float(trapezoid(_CMF[:, 1], _GRID))   # so that a constant 1 has luminance Y = 1


def _integrate(values: np.ndarray) -> np.ndarray:
    return XYZ_TO_SRGB @ (trapezoid(values[:, None] * _CMF, _GRID, axis=0) / _Y_NORM)


_WHITE = _integrate(np.ones_like(_GRID))   # sRGB of the equal-energy spectrum 1


def parse_spectrum(text: str, where: str) -> tuple:
    """(wavelengths, values) of ``"400:0.1, 500:0.3"``, or (None, [v]) for a constant ``"v"``."""
    tokens = [t for t in text.replace(",", " ").split() if t]
    try:
        if len(tokens) == 1 and ":" not in tokens[0]:
            return None, np.array([float(tokens[0])])
        pairs = [t.split(":") for t in tokens]
        if any(len(p) != 2 for p in pairs):
            raise ValueError
        wl = np.array([float(p[0]) for p in pairs])
        v = np.array([float(p[1]) for p in pairs])
    except ValueError:
        raise SceneError(f"{where}: expected a number or wavelength:value pairs, got {text!r}"
                         ) from None
    if wl.size < 2 or np.any(np.diff(wl) <= 0):
        raise SceneError(f"{where}: a spectrum needs at least two wavelengths in increasing "
                         f"order, got {text!r}")
    return wl, v


def spectrum_to_rgb(wavelengths, values, emitter: bool) -> np.ndarray:
    """Linear sRGB (3,) of a spectrum (``wavelengths`` None: a constant ``values[0]``)."""
    if wavelengths is None:
        v = float(values[0])
        return v * _WHITE if emitter else np.full(3, v)
    wl = np.asarray(wavelengths, dtype=np.float64)
    inside = (_GRID >= wl[0]) & (_GRID <= wl[-1])
    s = np.where(inside, np.interp(_GRID, wl, np.asarray(values, dtype=np.float64)), 0.0)
    rgb = _integrate(s)
    if emitter:
        return np.maximum(rgb, 0.0)
    return np.clip(rgb / _WHITE, 0.0, 1.0)


# Complex indices of refraction of Mitsuba's named conductors, reduced to linear sRGB (eta, k):
# Mitsuba 3's RGB variants integrate the tabulated spectral data against the CIE observer.
CONDUCTORS = {
    "Ag": ((0.155276, 0.116728, 0.138388), (4.82835, 3.12222, 2.14690)),
    "Al": ((1.65750, 0.880405, 0.521244), (9.22381, 6.26950, 4.83700)),
    "Au": ((0.143036, 0.375307, 1.44205), (3.98300, 2.38556, 1.60336)),
    "Cr": ((4.36967, 2.91651, 1.65490), (5.20655, 4.23131, 3.75470)),
    "Cu": ((0.201005, 0.923750, 1.10222), (3.91326, 2.45305, 2.14209)),
}


def conductor_f0(eta, k) -> np.ndarray:
    """Fresnel reflectance at normal incidence of a conductor of complex IOR eta + i k (rgb)."""
    eta, k = np.asarray(eta, np.float64), np.asarray(k, np.float64)
    return ((eta - 1) ** 2 + k ** 2) / ((eta + 1) ** 2 + k ** 2)
