"""Mesh files through trimesh: formats, transforms, validation, and the horse's inverted winding."""
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pyclrender.scene import SceneError, load_scene, scene_from_dict
from pyclrender.scene.meshes import load_mesh_file

MESHES = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "meshes"
CAMERA = {"eye": [0, 0, 5], "target": [0, 0, 0]}


def _scene(shape: dict, base: Path):
    doc = {"camera": CAMERA, "material": [{"name": "m", "type": "lambert", "albedo": 0.5}],
           "shape": [{"material": "m", **shape}]}
    return scene_from_dict(doc, "test.toml", base)


@pytest.mark.parametrize("ext", ["obj", "ply", "stl", "glb"])
def test_formats_load_with_transform(tmp_path, ext):
    box = trimesh.creation.box(extents=(1, 2, 3))
    path = tmp_path / f"box.{ext}"
    box.export(path)
    v, f, _ = load_mesh_file(path)
    assert len(f) == 12
    scene = _scene({"type": ext, "file": f"box.{ext}",
                    "transform": [{"scale": 2}, {"translate": [10, 0, 0]}]}, tmp_path)
    lo, hi = scene.bounds()
    assert np.allclose(lo, [9, -2, -3]) and np.allclose(hi, [11, 2, 3])
    assert scene.shapes[0].signed_volume == pytest.approx(48.0)  # 1 x 2 x 3 scaled by 2
    assert not scene.shapes[0].inverted


def test_inverted_box_detected(tmp_path):
    box = trimesh.creation.box()
    (tmp_path / "inv.obj").write_text(trimesh.exchange.obj.export_obj(
        trimesh.Trimesh(box.vertices, box.faces[:, ::-1], process=False)))
    scene = _scene({"type": "mesh", "file": "inv.obj"}, tmp_path)
    assert scene.shapes[0].inverted and scene.summary()["inverted_shapes"] == ["inv"]


def test_missing_and_unreadable_files(tmp_path):
    with pytest.raises(SceneError, match=r"nothere\.ply: filename: mesh file not found"):
        _scene({"type": "mesh", "file": "nothere.ply"}, tmp_path)
    (tmp_path / "junk.ply").write_bytes(b"ply\nformat nonsense\n\x00\x01garbage")
    with pytest.raises(SceneError, match=r"junk\.ply: unreadable mesh"):
        _scene({"type": "mesh", "file": "junk.ply"}, tmp_path)
    with pytest.raises(SceneError, match="type 'obj' but the file is 'junk.ply'"):
        _scene({"type": "obj", "file": "junk.ply"}, tmp_path)
    (tmp_path / "mesh.xyz").write_text("1 2 3\n")
    with pytest.raises(SceneError, match="unsupported mesh format 'xyz'"):
        _scene({"type": "mesh", "file": "mesh.xyz"}, tmp_path)


def test_nan_vertices_name_the_file(tmp_path):
    (tmp_path / "nan.obj").write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(SceneError) as err:
        _scene({"type": "mesh", "file": "nan.obj"}, tmp_path)
    msg = str(err.value)
    assert "nan.obj" in msg and "vertices" in msg and "NaN" in msg


def test_degenerate_triangles_in_a_file_warn(tmp_path):
    (tmp_path / "deg.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\n"
                                      "f 1 2 3\nf 1 2 4\nf 1 1 3\n")
    with pytest.warns(UserWarning, match=r"deg\.obj: dropped 2 degenerate"):
        scene = _scene({"type": "mesh", "file": "deg.obj"}, tmp_path)
    assert scene.n_triangles == 1


@pytest.mark.skipif(not (MESHES / "horse.ply").is_file(),
                    reason="shared mesh data (../shared/data/meshes) is absent")
def test_horse_has_negative_signed_volume(tmp_path):
    scene_file = tmp_path / "horse.toml"
    scene_file.write_text(f"""
[camera]
eye = [0, 0, 1]
[[material]]
name = "m"
type = "lambert"
albedo = 0.5
[[shape]]
name = "horse"
type = "mesh"
file = {str((MESHES / "horse.ply").resolve())!r}
material = "m"
""")
    scene = load_scene(scene_file)
    horse = scene.shapes[0]
    assert horse.inverted and horse.signed_volume < 0
    assert scene.n_triangles == 96966 and np.isfinite(scene.vertices).all()


@pytest.mark.skipif(not (MESHES / "stanford-bunny.obj").is_file(),
                    reason="shared mesh data (../shared/data/meshes) is absent")
def test_open_bunny_has_no_volume(tmp_path):
    scene = _scene({"type": "obj", "file": str((MESHES / "stanford-bunny.obj").resolve())},
                   tmp_path)
    assert np.isnan(scene.shapes[0].signed_volume) and not scene.shapes[0].inverted  # has holes
