"""The estimators of the glossy term behind one interface, for ``bench glossy`` and tests.

A method is an object with a ``name`` and ``estimate(dscene, gbuf, effort, seed) ->
GlossyResult``. ``effort`` is the method's one quality parameter (> 0), and its run time grows
with it (about linearly), so the equal-time harness can calibrate an effort to a time budget.
What else the method needs (SH order, record spacing, angular tolerance) it derives from the
scene's BRDFs and the effort, and reports in ``GlossyResult.parameters``.

Methods are registered by name with their module path and imported on first use, so a cache's
code is loaded only when asked for.
"""
from __future__ import annotations

import importlib
import math
from typing import Protocol

from .device_scene import DeviceScene
from .glossy import GBuffer, GlossyResult, glossy_mc


class GlossyMethod(Protocol):
    name: str

    def estimate(self, dscene: DeviceScene, gbuf: GBuffer, effort: float,
                 seed: int = 0) -> GlossyResult:
        ...


# Far beyond any useful effort (MC: rays per shading point), and within the kernels' int32 counts.
MAX_EFFORT = 1e5


def check_effort(effort: float) -> float:
    effort = float(effort)
    if not (math.isfinite(effort) and 0 < effort <= MAX_EFFORT):
        raise ValueError(f"effort must be a finite number in (0, {MAX_EFFORT:g}], got {effort!r}")
    return effort


class MonteCarlo:
    """BRDF importance sampling: ``effort`` rays per shading point (rounded, at least 1)."""

    name = "mc"

    def estimate(self, dscene, gbuf, effort, seed=0) -> GlossyResult:
        n = max(1, int(round(check_effort(effort))))
        return glossy_mc(dscene, gbuf, n, seed=seed)


# name -> "module:attribute" of a class whose instances are GlossyMethods.
REGISTRY = {"mc": "pyclrender.integrators.glossy_methods:MonteCarlo",
            "sdrc": "pyclrender.cache.sdrc:SDRC",
            "shrc": "pyclrender.cache.shrc:SHRC"}


def register_method(name: str, target: str) -> None:
    if name in REGISTRY and REGISTRY[name] != target:
        raise ValueError(f"glossy method {name!r} is already registered as {REGISTRY[name]}")
    REGISTRY[name] = target


def get_method(name: str, **options) -> GlossyMethod:
    try:
        target = REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown glossy method {name!r}; known: {', '.join(REGISTRY)}") from None
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)(**options)
