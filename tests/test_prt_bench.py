"""bench_prt: one row a (mesh, type, order) with the issue's columns and honest ray counts."""
import numpy as np
import pytest
import trimesh

from pyclrender.benchmarks.prt import COLUMNS, bench_prt
from pyclrender.prt.mesh import prt_mesh


@pytest.mark.slow
def test_bench_rows_have_the_columns_and_count_traced_rays(rt):
    s = trimesh.creation.icosphere(0 if rt.oclgrind else 2)
    v = np.asarray(s.vertices)
    mesh = prt_mesh(v, s.faces, normals=v, source="ball.ply")
    rows = bench_prt(rt, [mesh], orders=(2, 3), types=("diffuse", "glossy"),
                     samples=32 if rt.oclgrind else 256)
    assert [(r["type"], r["order"]) for r in rows] == [
        ("diffuse", 2), ("diffuse", 3), ("glossy", 2), ("glossy", 3)]
    assert COLUMNS == ("mesh", "type", "order", "vertices", "samples", "bounces", "seconds",
                       "mrays_per_s", "device")
    for r in rows:
        assert set(COLUMNS) <= set(r) and r["mesh"] == "ball" and r["device"] == rt.name
        assert r["vertices"] == mesh.n_vertices and r["seconds"] > 0
        # rays above each tangent plane: half the sphere's directions, up to stratification
        rays = r["mrays_per_s"] * r["seconds"] * 1e6
        assert abs(rays - mesh.n_vertices * r["samples"] / 2) < 0.03 * rays
