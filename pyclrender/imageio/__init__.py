"""Image files: OpenEXR (linear float, named layers), Radiance HDR (RGBE), PNG previews.

Every writer is atomic: it writes a temporary file beside the target and renames it, so an
interrupted run never leaves a half-written image.
"""
from .atomic import atomic_path
from .exr import read_exr, write_exr
from .hdr import read_hdr, write_hdr
from .png import tonemap_srgb, write_png
from .envmap import read_envmap

__all__ = ["atomic_path", "read_exr", "write_exr", "read_hdr", "write_hdr", "tonemap_srgb",
           "write_png", "read_envmap"]
