"""The TOML scene format: the documented example, round trips, overrides and bad input."""
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from pyclrender.scene import (SceneError, list_builtin_scenes, load_scene, save_scene,
                              scene_from_dict, spot_light)
from pyclrender.scene.format import scene_to_toml

DOC = Path(__file__).resolve().parents[1] / "docs" / "scene-format.md"


def _doc_example() -> str:
    text = DOC.read_text()
    return re.search(r"### Example\s+```toml\n(.*?)```", text, re.S).group(1)


def assert_same_scene(a, b):
    for field in ("vertices", "triangles", "triangle_material", "triangle_emitter"):
        x, y = getattr(a, field), getattr(b, field)
        assert x.dtype == y.dtype and np.array_equal(x, y), field
    assert (a.normals is None) == (b.normals is None)
    if a.normals is not None:
        assert np.array_equal(a.normals, b.normals)
    assert a.materials == b.materials and a.emitters == b.emitters and a.camera == b.camera
    strip = [(s.name, s.vertex_start, s.vertex_count, s.triangle_start, s.triangle_count,
              s.material, s.emitter, s.inverted) for s in a.shapes]
    assert strip == [(s.name, s.vertex_start, s.vertex_count, s.triangle_start, s.triangle_count,
                      s.material, s.emitter, s.inverted) for s in b.shapes]


def test_documented_example_loads(tmp_path):
    path = tmp_path / "example.toml"
    path.write_text(_doc_example())
    scene = load_scene(path)
    assert scene.name == "two-spheres"
    assert [m.kind for m in scene.materials] == ["lambert", "layered-phong", "ggx"]
    assert [e.kind for e in scene.emitters] == ["area", "environment"]
    assert scene.emitter_area(0) == pytest.approx(1.0)  # the 2 x 2 rectangle scaled by 0.5
    assert scene.camera.width == 320 and scene.camera.fov == 35
    assert scene.n_triangles == 2 + 1280 + 12 + 2


@pytest.mark.parametrize("name", list_builtin_scenes())
def test_builtin_round_trip(tmp_path, name):
    scene = load_scene(name)
    path = save_scene(scene, tmp_path / f"{name}.toml")
    assert_same_scene(scene, load_scene(path))
    assert not list(tmp_path.glob("*.tmp"))  # written atomically


def test_round_trip_of_every_emitter_kind(tmp_path):
    env_map = tmp_path / "maps" / "sky.hdr"
    env_map.parent.mkdir()
    env_map.write_bytes(b"#?RADIANCE\n")  # only its path is read here
    doc = tomllib.loads(_doc_example())
    doc["emitter"] = [
        {"type": "point", "position": [0, 2, 0], "intensity": [1, 2, 3]},
        {"type": "spot", "position": [0, 2, 0], "target": [0.3, 0, 0.1], "intensity": 5,
         "cutoff_angle": 25},
        {"type": "environment", "file": "maps/sky.hdr", "scale": 2.0,
         "transform": [{"rotate": [0, 1, 0, 90]}]}]
    scene = scene_from_dict(doc, "x.toml", tmp_path)
    assert scene.emitters[2] == spot_light((0, 2, 0), (0.3, 0, 0.1), 5, 25)
    assert scene.emitters[3].filename == str(env_map)
    out = tmp_path / "out" / "scene.toml"
    out.parent.mkdir()
    save_scene(scene, out)
    assert 'file = "../maps/sky.hdr"' in out.read_text()
    again = load_scene(out)
    assert_same_scene(scene, again)


def test_resolution_override():
    scene = load_scene("cornell-glossy", width=32, height=24)
    assert (scene.camera.width, scene.camera.height) == (32, 24)


def _bad(doc_edit, tmp_path):
    doc = tomllib.loads(_doc_example())
    doc_edit(doc)
    return scene_from_dict(doc, "bad.toml", tmp_path)


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["shape"][1].update(material="chrome"), ["bad.toml", "unknown material 'chrome'"]),
    (lambda d: d["shape"][1].update(type="torus"), ["shape[1]", "type", "'torus'"]),
    (lambda d: d["material"][0].update(colour=1), ["material[0]", "unknown key 'colour'"]),
    (lambda d: d["material"][1].update(exponent=-3), ["'plastic'", "exponent"]),
    (lambda d: d["shape"][0].update(transform=[{"shear": 1}]), ["transform[0]", "'shear'"]),
    (lambda d: d["shape"][3].update(transform=[{"scale": [1, 0, 1]}]), ["transform[0]", "scale"]),
    (lambda d: d["camera"].update(fov=190), ["[camera]", "fov", "190"]),
    (lambda d: d.pop("camera"), ["camera"]),
    (lambda d: d["emitter"][0].update(type="sun"), ["emitter[0]", "'sun'"]),
    (lambda d: d["emitter"][0].update(file="none.exr"), ["emitter[0]", "none.exr", "not found"]),
    (lambda d: d["shape"].append({"type": "mesh", "file": "gone.obj", "material": "floor"}),
     ["gone.obj", "not found"]),
])
def test_bad_input_names_file_field_and_value(tmp_path, edit, words):
    with pytest.raises(SceneError) as err:
        _bad(edit, tmp_path)
    for w in words:
        assert w in str(err.value)


def test_bad_files_and_names(tmp_path):
    with pytest.raises(SceneError, match="nope.toml: scene file not found"):
        load_scene(tmp_path / "nope.toml")
    (tmp_path / "broken.toml").write_text("[camera\n")
    with pytest.raises(SceneError, match="broken.toml: not valid TOML"):
        load_scene(tmp_path / "broken.toml")
    with pytest.raises(SceneError, match="not a built-in scene"):
        load_scene("cornell")
    with pytest.raises(SceneError, match="unknown parameter 'colour'"):
        load_scene("chess", colour="red")
    (tmp_path / "ok.toml").write_text(_doc_example())
    with pytest.raises(SceneError, match="unknown override 'spp'"):
        load_scene(tmp_path / "ok.toml", spp=4)


def test_saved_text_is_plain_toml(tmp_path):
    text = scene_to_toml(load_scene("cornell-glossy"))
    doc = tomllib.loads(text)
    assert [m["name"] for m in doc["material"]][:3] == ["white", "red", "green"]
    assert doc["shape"][5]["name"] == "light" and doc["shape"][5]["emission"] == [17.0, 12.0, 4.0]
