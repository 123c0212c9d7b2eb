"""The interface of a glossy-term estimator, and MC, the one that needs no cache.

A method is an object with a ``name`` and ``estimate(dscene, gbuf, effort, seed) ->
GlossyResult``. ``effort`` is the method's one quality parameter (> 0), and its run time grows
with it (about linearly), so the equal-time harness can calibrate an effort to a time budget.
What else the method needs (SH order, record spacing, angular tolerance) it derives from the
scene's BRDFs and the effort, and reports in ``GlossyResult.parameters``.

The registry of methods by name is :mod:`pyclrender.glossy.methods` (above this stage and
``cache``, so that ``cache`` builds on this module and nothing here refers back to it).
"""
from __future__ import annotations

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
    """BRDF importance sampling: ``effort`` rays per shading point (rounded, at least 1).

    ``splits`` and ``light_samples`` choose the secondary estimator at each ray's hit (the
    mean of that many continuations, each with that many light samples; see
    :func:`pyclrender.integrators.glossy.radiance_batch`). ``stratified`` (default): the directions
    of a point form a randomly shifted rank-1 lattice
    (:func:`~pyclrender.integrators.glossy.glossy_mc`): at equal time on gloss-ladder, 512 px,
    relMSE x time 0.72 and 0.80 of independent directions' at 8 and 16 s.
    """

    name = "mc"

    def __init__(self, splits: int = 1, light_samples: int = 1, stratified: bool = True):
        self.splits = splits
        self.light_samples = light_samples
        self.stratified = stratified

    def estimate(self, dscene, gbuf, effort, seed=0) -> GlossyResult:
        n = max(1, int(round(check_effort(effort))))
        return glossy_mc(dscene, gbuf, n, seed=seed, splits=self.splits,
                         light_samples=self.light_samples, stratified=self.stratified)
