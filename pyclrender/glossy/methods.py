"""The registry of glossy-term methods: name -> the class that estimates the term.

A method is an object with a ``name`` and ``estimate(dscene, gbuf, effort, seed) ->
GlossyResult`` (:class:`pyclrender.integrators.glossy_methods.GlossyMethod`). Methods are
registered with their module path and imported on first use, so a cache's code is loaded only
when asked for. The registry lives above both ``integrators`` and ``cache``, so neither of those
refers to the other's classes.
"""
from __future__ import annotations

import importlib

from ..integrators.glossy_methods import GlossyMethod

# name -> "module:attribute" of a class whose instances are GlossyMethods.
REGISTRY = {"mc": "pyclrender.integrators.glossy_methods:MonteCarlo",
            "sdrc": "pyclrender.cache.sdrc:SDRC",
            # SDRC with the fixed-count hand-over (bit-reproducible; the time share's baseline)
            "sdrc-fixed": "pyclrender.cache.sdrc:SDRCFixedHandover",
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
