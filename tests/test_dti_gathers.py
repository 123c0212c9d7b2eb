"""Gather samples are evenly spread by area, not only one a stratum of the triangle list: inside a
large triangle (a Cornell wall is two) the count in any sub-rectangle stays within a few of its
area share for every seed, where i.i.d. uniform points scatter by the binomial's sqrt(N p)."""
import numpy as np

from pyclrender.animation.samples import gather_samples, points_on
from pyclrender.scene import load_scene


def test_gathers_fill_each_wall_evenly():
    scene = load_scene("cornell-animated", sphere_subdivisions=1)
    assert scene.shapes[0].name == "floor"     # two triangles, the box's base coplanar with them
    total = float(sum(0.5 * np.linalg.norm(np.cross(*(scene.vertices[t[1:]] - scene.vertices[t[0]])))
                      for t in scene.triangles))
    n = 1024
    worst = 0.0
    for seed in range(8):
        g = gather_samples(scene, n, seed)
        p = points_on(scene.vertices, scene.triangles, g.tri, g.bary)
        assert np.allclose(g.weight, total / n)
        floor = np.isin(g.tri, np.arange(scene.n_triangles)[scene.shapes[0].triangles])
        for x0, z0, s in ((-1.0, -1.0, 1.0), (0.0, 0.3, 0.7), (-0.9, 0.2, 0.5), (0.2, -0.8, 0.6)):
            inside = floor & (p[:, 0] >= x0) & (p[:, 0] < x0 + s) & (p[:, 2] >= z0) \
                & (p[:, 2] < z0 + s)
            want = n * s * s / total
            worst = max(worst, abs(inside.sum() - want) / max(np.sqrt(want), 1.0))
    # i.i.d. points: ~N(0, 1) in these units, so the worst of 32 is about 2
    assert worst < 1.1, worst   # lattice: 0.70 here; i.i.d. (the old sampler): 1.86


def test_a_folder_made_with_another_gather_sampler_is_not_resumed(tmp_path):
    import json

    import pytest

    from pyclrender.animation.precompute import Settings, precompute_animation
    from pyclrender.animation.storage import DTIFileError
    from pyclrender.device import get_runtime

    rt = get_runtime("pocl")
    scene = load_scene("cornell-animated", sphere_subdivisions=1)
    out = tmp_path / "a.dti"
    settings = Settings([0], 8, 5, 32)
    precompute_animation(rt, scene, out, settings, source="cornell-animated")
    meta = json.loads((out / "meta.json").read_text())
    del meta["params"]["gather_sampler"]          # as written before the lattice sampler
    (out / "meta.json").write_text(json.dumps(meta))
    with pytest.raises(DTIFileError, match="gather_sampler"):
        precompute_animation(rt, scene, out, settings, source="cornell-animated")
