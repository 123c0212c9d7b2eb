"""Radiance caches for the glossy term: SHRC (spherical harmonics) and SDRC (spatial directional)."""
