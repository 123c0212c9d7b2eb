"""One image from the path tracer and a glossy-term method: every buffer by the path tracer except
the glossy term (indirect light reflected by the glossy lobe at the first hit), which the method
estimates at pixel centres. ``bench glossy`` judges the methods by the same split, through
:func:`with_glossy`.
"""
from __future__ import annotations

import json
import time
from typing import Callable, Optional

import numpy as np

from ..integrators.device_scene import DeviceScene
from ..integrators.glossy import compute_gbuffer
from ..integrators.glossy_methods import check_effort
from ..integrators.pathtracer import DEFAULT_MAX_DEPTH, PathTracer, RenderResult
from .methods import REGISTRY, get_method

INTEGRATORS = ("path", "mc", "shrc", "sdrc")
# The effort when none is given: MC 8 rays a pixel, SHRC 512 seed rays a record, SDRC M = 64.
DEFAULT_EFFORT = 8.0
# Buffers that hold the glossy term besides ``glossy_indirect`` itself.
HOLD_GLOSSY = ("beauty", "indirect")
# The method's seed is the render's seed xor this odd constant, so its rays never repeat the path
# tracer's random numbers (both key streams by pixel and sample index).
_METHOD_SALT = 0xD6E8FEB86659FD93


def with_glossy(layers: dict, replaced: np.ndarray, glossy: np.ndarray) -> dict:
    """``layers`` with the glossy term they hold (``replaced``) exchanged for ``glossy``.

    ``beauty`` and ``indirect``, where present, become ``L - replaced + glossy``;
    ``glossy_indirect`` becomes ``glossy``; other buffers are kept as they are.
    """
    glossy = np.asarray(glossy, np.float32)
    out = dict(layers)
    for name in HOLD_GLOSSY:
        if name in out:
            out[name] = np.asarray(out[name] - replaced + glossy, np.float32)
    out["glossy_indirect"] = glossy
    return out


def check_integrator(integrator: str, effort: Optional[float] = None,
                     max_depth: int = DEFAULT_MAX_DEPTH) -> Optional[float]:
    """The effort to run ``integrator`` at (None for the path tracer); ValueError for an unknown
    integrator, an effort given to ``path``, or a path depth a glossy method would not share."""
    if integrator not in INTEGRATORS or (integrator != "path" and integrator not in REGISTRY):
        known = [i for i in INTEGRATORS if i == "path" or i in REGISTRY]
        raise ValueError(f"unknown integrator {integrator!r}: expected one of {', '.join(known)}")
    if integrator == "path":
        if effort is not None:
            raise ValueError("effort applies to the glossy methods (mc, shrc, sdrc), not to path")
        return None
    if max_depth != DEFAULT_MAX_DEPTH:
        raise ValueError(f"max_depth={max_depth}: the glossy methods trace paths to depth "
                         f"{DEFAULT_MAX_DEPTH}, so the path tracer must too for the image to add up")
    return check_effort(DEFAULT_EFFORT if effort is None else effort)


def render_with(rt, scene, integrator: str = "path", spp: Optional[int] = None,
                seconds: Optional[float] = None, effort: Optional[float] = None, seed: int = 0,
                max_depth: int = DEFAULT_MAX_DEPTH,
                progress: Optional[Callable[[int, float], None]] = None) -> RenderResult:
    """Render ``scene``: the path tracer for everything, and for the glossy term ``integrator``.

    Parameters
    ----------
    integrator : {"path", "mc", "shrc", "sdrc"}, default="path"
        ``path`` keeps the path tracer's own glossy term.
    spp, seconds : int or float
        The path tracer's budget (exactly one).
    effort : float, optional
        The glossy method's one quality parameter (MC: rays a pixel; SHRC: 64 * effort seed rays
        a record; SDRC: 8 * effort directions a record); default :data:`DEFAULT_EFFORT`.

    Returns
    -------
    RenderResult whose ``metadata`` holds the integrator, its effort and the parameters the
    method chose (SH order, record spacing, ...), and whose time and rays include the method's.
    """
    effort = check_integrator(integrator, effort, max_depth)
    dscene = DeviceScene(rt, scene)
    pt = PathTracer(rt, scene, seed=seed, max_depth=max_depth, device_scene=dscene)
    result = pt.run(spp=spp, seconds=seconds, progress=progress)
    if integrator == "path":
        return result
    method = get_method(integrator)
    t0 = time.perf_counter()
    gbuf = compute_gbuffer(dscene)
    est = method.estimate(dscene, gbuf, effort, seed=(int(seed) ^ _METHOD_SALT) % 2 ** 64)
    glossy_s = time.perf_counter() - t0
    layers = with_glossy(result.layers, result.layers["glossy_indirect"], est.image)
    bad = int((~np.isfinite(layers["beauty"])).any(axis=-1).sum())
    metadata = {"integrator": integrator, "max_depth": max_depth, "effort": effort,
                "glossy_seconds": glossy_s, "glossy_rays": int(est.rays),
                "records": int(est.records), "parameters": dict(est.parameters),
                "nonfinite_pixels": bad}
    return RenderResult(layers, result.spp, result.seconds + glossy_s, result.rays + int(est.rays),
                        result.seed, result.device, metadata)


def parameter_metadata(parameters: dict) -> dict:
    """EXR header attributes of a method's chosen parameters: each as ``param.NAME``, and all of
    them as JSON in ``parameters`` (``bench glossy`` and ``render`` write the same)."""
    meta = {"parameters": json.dumps(parameters, sort_keys=True, default=str)}
    meta.update({f"param.{k}": v for k, v in parameters.items()})
    return meta


def exr_metadata(result: RenderResult) -> dict:
    """EXR header attributes of a render: the integrator, its effort and the method's parameters."""
    meta = {k: (f"{v:.6g}" if isinstance(v, float) else v)
            for k, v in result.metadata.items() if k != "parameters"}
    if "parameters" in result.metadata:
        meta.update(parameter_metadata(result.metadata["parameters"]))
    return meta
