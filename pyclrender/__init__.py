"""pyclrender: glossy GI caching, PRT with LPCA compression, and relighting, on OpenCL.

>>> import pyclrender
>>> buffers = pyclrender.render("cornell-glossy", spp=4, integrator="mc", width=32)  # doctest: +SKIP

``import pyclrender`` is cheap and needs no OpenCL platform: ``__version__`` (the installed
package's metadata), the API's functions (:mod:`pyclrender.api`) and ``LPCA`` are looked up on
first use.
"""
from __future__ import annotations

from pathlib import Path as _Path

# Run from a source checkout (``python -m pyclrender...`` or ``import pyclrender`` with the
# project root as the working directory), this folder shadows the installed package, whose
# subpackages kernels/, compression/ and scenes/ live beside it in the checkout (setup.cfg maps
# them with package_dir): let the package look there too, so the checkout works as installed.
_CHECKOUT = _Path(__file__).resolve().parent.parent
if (_CHECKOUT / "setup.cfg").is_file() and (_CHECKOUT / "compression" / "lpca.py").is_file():
    __path__.append(str(_CHECKOUT))

# The stage package pyclrender/relight/ shares its name with the API function: import the (empty)
# package first, then bind the name to the function; later imports of pyclrender.relight.session
# find the package in sys.modules and leave this binding alone.
from . import relight as _relight_stage  # noqa: F401

_API = ("devices", "runtime", "load_scene", "render", "precompute", "compress")
__all__ = ["__version__", *_API, "relight", "LPCA", "Runtime"]


def relight(*args, **kwargs):
    """Relight ``NAME.prt`` / ``NAME.cpca`` data; see :func:`pyclrender.api.relight`."""
    from .api import relight as _relight
    return _relight(*args, **kwargs)


def __getattr__(name: str):
    if name == "__version__":
        from importlib import metadata
        try:
            return metadata.version("pyclrender")
        except metadata.PackageNotFoundError:  # a source tree that was never installed
            return "0+unknown"
    if name in _API:
        from . import api
        return getattr(api, name)
    if name == "LPCA":
        from .compression import LPCA
        return LPCA
    if name == "Runtime":
        from .device import Runtime
        return Runtime
    raise AttributeError(f"module 'pyclrender' has no attribute {name!r}")


def __dir__() -> list:
    return sorted(set(globals()) | set(__all__))
