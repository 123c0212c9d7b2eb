"""The path tracer's reference for animation relighting shades the same point samples as the view
samples: its direct light equals a float64 numpy + brute-force computation at the pixel-centre
first hits, pixel by pixel (a jittered, box-filtered reference does not, at every silhouette and
shadow edge: that mismatch was most of the bench's distance between the dense tensor and the path
tracer)."""
import numpy as np
import pytest

from pyclrender.accel.bvh import triangle_soup
from pyclrender.animation.entries import direct_numpy, pack_views
from pyclrender.animation.lights import parse_light
from pyclrender.animation.reference import path_traced_one_bounce
from pyclrender.animation.samples import view_samples
from pyclrender.scene import load_scene

LIGHTS = {"point": "point:pos=-0.2,0.3,0.75:color=1.5,1.2,1.0",
          "spot": "spot:pos=-0.35,0.95,0.3:dir=0.25,-1,-0.2:cone=35:falloff=10:color=9,8,6"}


@pytest.mark.parametrize("kind", sorted(LIGHTS))
def test_reference_direct_equals_numpy_at_the_view_samples(rt, kind):
    w, h, spp = (8, 5, 1) if rt.oclgrind else (32, 18, 2)
    scene = load_scene("cornell-animated", width=w, height=h, sphere_subdivisions=1)
    f = scene.at_frame(7)
    lights = [parse_light(LIGHTS[kind])]
    views = view_samples(rt, f)
    v, mat = pack_views(views)
    want = direct_numpy(lights, 7, f.material_records(), v[:, :3], v[:, 3:6], v[:, 6:9],
                        v[:, 9:12], mat, False, triangle_soup(f.vertices, f.triangles))
    want = want.reshape(h, w, 3)
    layers = path_traced_one_bounce(rt, f, lights, 7, spp=spp)
    # pixel centres that graze an edge between two surfaces may pick either (a tie): compare
    # where the path tracer's first hit is the view sample's (same normal and distance)
    same = (np.abs(layers["normal"].reshape(-1, 3) - views["normal"]).max(axis=1) < 1e-4) \
        & (np.abs(layers["depth"].ravel() - views["depth"]) < 1e-4 * (1 + views["depth"]))
    assert same.mean() > 0.9
    assert (want.reshape(-1, 3)[same].max(axis=1) > 0).mean() > 0.1   # lit pixels among them
    np.testing.assert_allclose(layers["direct"].reshape(-1, 3)[same], want.reshape(-1, 3)[same],
                               rtol=2e-3, atol=1e-5 * want.max())
