"""Ray queries: a BVH built on the host and traversed in OpenCL, and an Embree backend.

- :mod:`.bvh`: binned-SAH build, flattened depth-first (``build_bvh``, ``NODE_DTYPE``)
- :mod:`.device_bvh`: the BVH in OpenCL buffers, batched closest / any hit (``DeviceBVH``)
- :mod:`.embree`: the same queries on the host with Embree (``EmbreeBackend``)
- :mod:`.rays`: the common interface (``RayBackend``, ``Hits``) and a brute-force oracle
- :mod:`.raybench`: the measurement behind ``pyclrender bench rays``
"""
from .bvh import BVH, NODE_DTYPE, build_bvh, triangle_soup
from .device_bvh import DeviceBVH
from .embree import EmbreeBackend
from .rays import BruteForceBackend, Hits, RayBackend

__all__ = ["BVH", "NODE_DTYPE", "build_bvh", "triangle_soup", "DeviceBVH", "EmbreeBackend",
           "BruteForceBackend", "Hits", "RayBackend"]
