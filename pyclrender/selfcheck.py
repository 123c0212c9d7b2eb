"""``pyclrender selfcheck``: every kernel once on the chosen device against its numpy reference.

Each core module registers its checks with :func:`check`. A check takes a :class:`Runtime` and
returns ``(error, tolerance)``; it passes when the error is within tolerance and, on Oclgrind, the
simulator reported nothing. Checks size their inputs down on Oclgrind (``rt.oclgrind``).
"""
from __future__ import annotations

import importlib
import time
import traceback
from dataclasses import dataclass
from typing import Callable

from .device import Runtime

# Modules whose import registers their checks, in the order the table lists them.
_MODULES = ("pyclrender.core.rng", "pyclrender.core.sampling", "pyclrender.core.lattice",
            "pyclrender.core.brdf",
            "pyclrender.core.sh", "pyclrender.accel.device_bvh",
            "pyclrender.integrators.checks", "pyclrender.compression.bounds",
            "pyclrender.compression.classify_device", "pyclrender.cache.sdrc_cells",
            "pyclrender.cache.ball_pairs", "pyclrender.cache.shrc", "pyclrender.prt.transfer")

_CHECKS: dict = {}


def check(name: str) -> Callable:
    """Register ``fn(rt) -> (error, tolerance)`` as the selfcheck called ``name``."""
    def register(fn):
        if name in _CHECKS:
            raise ValueError(f"selfcheck {name!r} registered twice")
        _CHECKS[name] = fn
        return fn
    return register


@dataclass
class CheckResult:
    name: str
    ok: bool
    error: float
    tolerance: float
    seconds: float
    detail: str = ""


def registered() -> dict:
    for m in _MODULES:
        importlib.import_module(m)
    return dict(_CHECKS)


def run_checks(rt: Runtime, progress: Callable = None) -> list:
    results = []
    for name, fn in registered().items():
        t0 = time.perf_counter()
        try:
            error, tol = fn(rt)
            report = rt.oclgrind_report()
            ok = bool(error <= tol) and not report
            detail = ("Oclgrind: " + report.splitlines()[0]) if report else ""
        except Exception as exc:  # a failing kernel must show in the table, not end the run
            error, tol, ok = float("nan"), float("nan"), False
            detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        res = CheckResult(name, ok, float(error), float(tol), time.perf_counter() - t0, detail)
        results.append(res)
        if progress:
            progress(res)
    return results
