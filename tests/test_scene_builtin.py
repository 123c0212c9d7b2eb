"""Built-in procedural scenes: load, small, valid, lit, and framed by their cameras."""
import numpy as np
import pytest

from pyclrender.core import material as core
from pyclrender.scene import list_builtin_scenes, load_scene
from pyclrender.scenes import chess, gloss_ladder


def project(camera, points):
    """Pixel coordinates (x right, y down) and depth of world points through the pinhole."""
    r, u, f = camera.basis()
    d = np.asarray(points, np.float64) - camera.eye
    depth = d @ f
    t = np.tan(np.radians(camera.fov) / 2)
    x = (d @ r / depth / (t * camera.aspect) + 1) / 2 * camera.width
    y = (1 - d @ u / depth / t) / 2 * camera.height
    return x, y, depth


def test_list():
    assert list_builtin_scenes() == ["chess", "cornell-animated", "cornell-glossy", "gloss-ladder",
                                    "turntable"]


@pytest.mark.parametrize("name", list_builtin_scenes())
def test_builtin_scene_is_valid(name):
    s = load_scene(name)
    assert 500 < s.n_triangles < 15000, "built-ins must stay small"
    assert s.vertices.dtype == np.float32 and np.isfinite(s.vertices).all()
    assert s.triangles.min() >= 0 and s.triangles.max() < len(s.vertices)
    assert (s.triangle_areas() > 0).all()
    assert s.triangle_material.min() >= 0 and s.triangle_material.max() < len(s.materials)
    core.check_material_table(s.material_records())
    assert len({m.name for m in s.materials}) == len(s.materials)
    assert any(m.lobe != "none" for m in s.materials), "every built-in has glossy materials"
    assert s.emitters and all(s.emitter_power(i) > 0 for i in range(len(s.emitters)))
    lo, hi = s.bounds()
    center = (lo + hi) / 2
    for i, e in enumerate(s.emitters):
        if e.kind == "area":
            tris = s.emitter_triangles(i)
            assert s.emitter_area(i) > 0 and len(tris) > 0
            v = s.vertices[s.triangles[tris]].astype(np.float64)
            normal = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
            # Area lights emit on their winding's side: it must face the scene.
            assert np.all((normal * (center - v.mean(axis=1))).sum(axis=1) > 0)
    # The camera is outside the glossy objects and sees every one of them.
    glossy = [sh for sh in s.shapes if s.materials[sh.material].lobe != "none"]
    centroids = [s.vertices[sh.vertices].mean(axis=0) for sh in glossy]
    x, y, depth = project(s.camera, centroids)
    assert (depth > 0).all() and (x > 0).all() and (x < s.camera.width).all()
    assert (y > 0).all() and (y < s.camera.height).all()
    assert s.summary()["triangles"] == s.n_triangles


@pytest.mark.parametrize("name", list_builtin_scenes())
def test_builtin_scene_is_deterministic_and_resizable(name):
    a, b = load_scene(name), load_scene(name, width=40, height=30)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.triangles, b.triangles)
    assert (b.camera.width, b.camera.height) == (40, 30)


def test_gloss_ladder_steps():
    s = load_scene("gloss-ladder")
    phong = sorted(m.exponent for m in s.materials if m.lobe == "phong")
    ward = sorted((m.alpha for m in s.materials if m.lobe == "ward"), reverse=True)
    assert phong == list(gloss_ladder.PHONG_EXPONENTS) == [10, 30, 100, 300, 1000]
    assert ward == pytest.approx([0.3, 0.1, 0.05, 0.02])
    assert [e.kind for e in s.emitters] == ["area"]


def test_chess_board_alternates_and_pieces_are_closed():
    s = load_scene("chess")
    square = {sh.name: s.materials[sh.material].name for sh in s.shapes
              if sh.name.startswith("square-")}
    assert len(square) == 64
    assert square["square-a1"] != square["square-b1"] != square["square-b2"]
    assert square["square-a1"] == square["square-b2"]
    pieces = [sh for sh in s.shapes if sh.name.startswith(("white-", "black-"))
              and "cross" not in sh.name]
    assert len(pieces) == len(chess.POSITION)
    # Lathed pieces are closed and wound outwards: their volume is positive.
    assert all(sh.signed_volume > 0 for sh in pieces)
    assert {s.materials[sh.material].lobe for sh in pieces} == {"phong", "ggx"}
