"""Scene model: materials, emitters, camera, transforms, procedural shapes, the builder's checks."""
import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pyclrender.core import material as core
from pyclrender.scene import (Camera, Emitter, SceneBuilder, SceneError, ggx, lambert, phong,
                              point_light, spot_light, ward)
from pyclrender.scene import shapes, transforms
from pyclrender.scene.builder import signed_volume


def _builder():
    b = SceneBuilder("test")
    b.add_material(lambert("white", 0.8))
    b.camera = Camera(eye=(0, 0, 5), target=(0, 0, 0))
    return b


def test_material_records_match_core_constructors():
    cases = [(lambert("a", (0.1, 0.2, 0.3)), core.lambert((0.1, 0.2, 0.3))),
             (phong("b", 0.5, 100, kd=0.2), core.phong(0.5, 100, kd=0.2)),
             (ward("c", 0.3, 0.05, kd=(0.1, 0.2, 0.3)), core.ward(0.3, 0.05, kd=(0.1, 0.2, 0.3))),
             (ggx("d", (0.9, 0.7, 0.4), 0.2, "schlick"), core.ggx((0.9, 0.7, 0.4), 0.2, "schlick"))]
    for m, rec in cases:
        assert m.to_record().tobytes() == rec.tobytes(), m.name
    assert [m.kind for m, _ in cases] == ["lambert", "layered-phong", "layered-ward", "ggx"]


@pytest.mark.parametrize("make, words", [
    (lambda: phong("p", 0.7, 50, kd=0.5), ["'p'", "kd + ks"]),
    (lambda: ward("w", 0.2, 0.0), ["'w'", "alpha"]),
    (lambda: lambert("l", 1.5), ["'l'", "albedo"]),
    (lambda: ggx("g", 0.5, 0.1, fresnel="fancy"), ["'g'", "fancy"]),
    (lambda: lambert("", 0.5), ["name"]),
])
def test_bad_materials_name_material_and_field(make, words):
    with pytest.raises(SceneError) as err:
        make()
    for w in words:
        assert w in str(err.value)


def test_emitter_checks_and_power():
    p = point_light((0, 1, 0), (2.0, 2.0, 2.0))
    assert p.intensity_power() == pytest.approx(4 * np.pi * 2.0)
    s = spot_light((0, 0, 0), (0, 0, -3), 1.0, cutoff_angle=30)
    assert s.direction == pytest.approx((0, 0, -1)) and s.beam_width == 22.5
    with pytest.raises(SceneError, match="beam_width"):
        Emitter("spot", beam_width=40, cutoff_angle=20)
    with pytest.raises(SceneError, match="radiance"):
        point_light((0, 0, 0), (-1, 0, 0))
    with pytest.raises(SceneError, match="kind 'laser'"):
        Emitter("laser")


def test_camera_checks():
    c = Camera(eye=(0, 0, 5), target=(0, 0, 0), up=(0, 1, 0), fov=45, width=64, height=32)
    r, u, f = c.basis()
    assert np.allclose(np.stack([r, u, f]) @ np.stack([r, u, f]).T, np.eye(3))
    assert np.allclose(f, (0, 0, -1)) and np.allclose(r, (1, 0, 0)) and c.aspect == 2
    for kwargs, word in [({"fov": 0}, "fov"), ({"width": 0}, "width"), ({"height": 2.5}, "height"),
                         ({"target": (0, 0, 5)}, "coincide"), ({"up": (0, 0, 1)}, "parallel")]:
        with pytest.raises(SceneError, match=word):
            Camera(**{"eye": (0, 0, 5), "target": (0, 0, 0), **kwargs})


def test_transforms_against_scipy(rng):
    axis, angle = rng.normal(size=3), 73.0
    ref = Rotation.from_rotvec(np.radians(angle) * axis / np.linalg.norm(axis)).as_matrix()
    assert np.allclose(transforms.rotate(axis, angle)[:3, :3], ref)
    m = transforms.compose(transforms.scale(2), transforms.translate((1, 0, 0)))
    assert np.allclose(transforms.apply_points(m, [[1, 1, 1]]), [[3, 2, 2]])  # scale acts first
    la = transforms.look_at((1, 2, 3), (1, 2, 0), (0, 1, 0))
    assert np.allclose(la[:3, 2], (0, 0, -1)) and np.allclose(la[:3, 1], (0, 1, 0))
    assert np.allclose(la[:3, 3], (1, 2, 3)) and np.linalg.det(la[:3, :3]) == pytest.approx(1)
    n = transforms.apply_normals(transforms.scale((1, 4, 1)), [[1, 1, 0]])
    assert np.allclose(n, [[4, 1, 0] / np.sqrt(17)])  # inverse transpose keeps n perpendicular
    with pytest.raises(ValueError, match="scale"):
        transforms.scale(0)


def test_lathe_volume_is_the_inscribed_prism():
    n = 16  # a cylinder profile revolves into an n-gon prism of volume n/2 sin(2 pi / n) r^2 h
    v, f, normals = shapes.lathe([(0, 0), (0.5, 0), (0.5, 2), (0, 2)], n)
    assert signed_volume(v, f) == pytest.approx(n / 2 * np.sin(2 * np.pi / n) * 0.25 * 2)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1)
    assert np.all(np.sum(normals * (v - (0, 1, 0)), axis=1) > 0)  # shading normals point out


def test_sphere_and_cube_volumes():
    v, f, n = shapes.sphere((1, 2, 3), 2.0, 3)
    assert np.allclose(np.linalg.norm(v - (1, 2, 3), axis=1), 2)
    assert np.allclose(n * 2, v - (1, 2, 3))
    assert signed_volume(v, f) == pytest.approx(4 / 3 * np.pi * 8, rel=0.02)
    v, f, _ = shapes.cube()
    assert signed_volume(v, f) == pytest.approx(8.0)
    v, f, _ = shapes.rectangle()
    assert np.isnan(signed_volume(v, f))  # open: no volume


def test_builder_flattens_and_orders_emitters():
    b = _builder()
    b.add_material(phong("shiny", 0.5, 30))
    b.add_emitter(point_light((0, 3, 0), 1.0))
    v, f, _ = shapes.rectangle()
    b.add_mesh("floor", v, f, "white")
    b.add_mesh("light", v, f, "white", emission=(4, 4, 4),
               transform=transforms.scale((0.5, 0.25, 1)))
    sv, sf, sn = shapes.sphere(subdivisions=1)
    b.add_mesh("ball", sv, sf, "shiny", normals=sn)
    s = b.build()
    assert s.vertices.dtype == np.float32 and s.triangles.dtype == np.int32
    assert s.vertices.shape == (8 + len(sv), 3) and s.triangles.shape == (4 + len(sf), 3)
    assert [e.kind for e in s.emitters] == ["area", "point"]  # area lights first
    assert s.triangle_emitter.tolist()[:4] == [-1, -1, 0, 0]
    assert s.emitter_area(0) == pytest.approx(0.5)  # the 2 x 2 square scaled by 0.5 x 0.25
    assert s.emitter_power(0) == pytest.approx(np.pi * 4 * 0.5)
    assert (s.triangle_material == [0] * 4 + [1] * len(sf)).all()
    assert s.normals.shape == s.vertices.shape and not s.normals[:8].any()
    lo, hi = s.bounds()
    assert np.allclose(lo, -1) and np.allclose(hi, 1)
    assert s.summary()["triangles"] == len(s.triangles) and s.summary()["emitters"] == 2
    assert s.material_records()["lobe"].tolist() == [core.LOBE_NONE, core.LOBE_PHONG]


def test_builder_rejects_bad_input():
    b = _builder()
    v, f, _ = shapes.rectangle()
    with pytest.raises(SceneError, match="unknown material 'gold'"):
        b.add_mesh("x", v, f, "gold", source="a.obj")
    bad = v.copy()
    bad[2, 1] = np.nan
    with pytest.raises(SceneError) as err:
        b.add_mesh("x", bad, f, "white", source="bad.ply")
    for word in ("bad.ply", "vertices", "vertex 2", "NaN"):
        assert word in str(err.value)
    with pytest.raises(SceneError, match="out of range"):
        b.add_mesh("x", v, f + 2, "white")
    with pytest.raises(SceneError, match="material 'white' is defined twice"):
        b.add_material(lambert("white", 0.1))
    with pytest.raises(SceneError, match="camera"):
        SceneBuilder().build()


def test_degenerate_triangles_dropped_with_warning():
    b = _builder()
    v, f, _ = shapes.rectangle()
    f = np.vstack([f, [[0, 0, 1], [0, 1, 1], [0, 1, 1]]])  # three zero-area triangles
    with pytest.warns(UserWarning, match=r"tri\.obj: dropped 3 degenerate"):
        b.add_mesh("x", v, f, "white", source="tri.obj")
    assert b.build().n_triangles == 2


def test_zero_area_light_is_an_error():
    b = _builder()
    v = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0]], float)  # collinear
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(SceneError, match="light.ply: emission: the area light has zero area"):
            b.add_mesh("lamp", v, [[0, 1, 2]], "white", emission=1.0, source="light.ply")
