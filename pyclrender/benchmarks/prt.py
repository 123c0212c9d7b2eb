"""``bench prt``: PRT precompute time and rays per second on the chosen device.

For each mesh, transfer type and order one precomputation is timed from the first launch to the
last result on the host (BVH build, uploads and program builds are done before, by
:meth:`~pyclrender.prt.transfer.TransferRunner.prepare`). Rays are the visibility and gather rays
actually traced (directions above each vertex's tangent plane); for glossy matrices most of the
time goes into the L**2 x L**2 projection rather than the rays, so mrays_per_s is lower there.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

from ..device import Runtime
from ..prt.mesh import load_prt_mesh
from ..prt.spec import TransferSpec
from ..prt.transfer import TransferRunner, array_shapes, available_memory, check_budget

COLUMNS = ("mesh", "type", "order", "vertices", "samples", "bounces", "seconds", "mrays_per_s",
           "device")
MATERIALS = {"diffuse": "lambert", "glossy": "phong:20"}


def bench_prt(rt: Runtime, meshes: Sequence, orders: Iterable[int] = (4, 5, 6),
              types: Iterable[str] = ("diffuse", "glossy"), samples: int = 1024,
              bounces: int = 0, seed: int = 0, progress=None) -> list:
    """One row a (mesh, type, order): the columns of :data:`COLUMNS`.

    Parameters
    ----------
    rt : Runtime
    meshes : sequence of paths (or :class:`~pyclrender.prt.mesh.PRTMesh`)
    orders : SH orders L (L**2 coefficients)
    types : "diffuse" and/or "glossy" (Phong exponent 20)
    samples, bounces, seed : as :class:`~pyclrender.prt.spec.TransferSpec`
    progress : callable(str), optional
        Told the row just measured.
    """
    rows = []
    for item in meshes:
        mesh = item if hasattr(item, "vertices") else load_prt_mesh(item)
        name = Path(mesh.source).stem if mesh.source else "mesh"
        for kind in types:
            for order in orders:
                spec = TransferSpec(kind=kind, order=int(order), samples=int(samples),
                                    bounces=int(bounces), material=MATERIALS[kind], seed=seed)
                check_budget(spec, mesh.n_vertices, available_memory(), "the memory budget")
                arrays = {k: np.zeros(s, np.float32)
                          for k, s in array_shapes(spec, mesh.n_vertices).items()}
                runner = TransferRunner(rt, mesh, spec)
                runner.prepare()
                t0 = time.perf_counter()
                runner.run(arrays)
                seconds = time.perf_counter() - t0
                del arrays
                rows.append({"mesh": name, "type": kind, "order": int(order),
                             "vertices": mesh.n_vertices, "samples": spec.n_dirs,
                             "bounces": spec.bounces, "seconds": seconds,
                             "mrays_per_s": runner.stats.rays / seconds / 1e6,
                             "device": rt.name})
                if progress:
                    progress(rows[-1])
    return rows
