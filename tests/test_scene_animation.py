"""Keyframed rigid animation in the scene format, the cornell-animated scene, run-time lights."""
import numpy as np
import pytest

from pyclrender.animation.lights import LightError, load_lights, parse_light
from pyclrender.scene import SceneError, load_scene, scene_from_dict
from pyclrender.scene.animation import Keyframe, Track, quaternion, quaternion_matrix, slerp
from pyclrender.scene.transforms import rotate

DOC = {
    "name": "anim", "camera": {"eye": [0, 0, 5], "target": [0, 0, 0],
                               "keyframes": [{"frame": 0}, {"frame": 10, "translate": [0, 0, -1]}]},
    "animation": {"start": 0, "end": 10, "fps": 25},
    "material": [{"name": "m", "type": "lambert", "albedo": 0.5}],
    "shape": [{"type": "cube", "name": "box", "material": "m", "pivot": [0, 0, 0],
               "keyframes": [{"frame": 0}, {"frame": 10, "translate": [2, 0, 0],
                                            "rotate": [0, 1, 0, 90], "scale": 2}]},
              {"type": "rectangle", "name": "still", "material": "m"}]}


def test_slerp_is_the_rotation_at_the_fraction_of_the_angle():
    q0, q1 = quaternion((0, 0, 1), 0), quaternion((0, 0, 1), 120)
    for u in (0.0, 0.25, 0.5, 1.0):
        np.testing.assert_allclose(quaternion_matrix(slerp(q0, q1, u)),
                                   rotate((0, 0, 1), 120 * u)[:3, :3], atol=1e-12)
    # the short way round: -q is the same rotation
    np.testing.assert_allclose(quaternion_matrix(slerp(q0, -q1, 0.5)),
                               rotate((0, 0, 1), 60)[:3, :3], atol=1e-12)


def test_track_is_linear_between_keys_and_holds_outside():
    tr = Track((Keyframe(2.0), Keyframe(6.0, (4.0, 0.0, 0.0), tuple(quaternion((0, 1, 0), 90)),
                                        (3.0, 3.0, 3.0))))
    m = tr.matrix(4.0)
    np.testing.assert_allclose(m[:3, 3], [2, 0, 0])
    np.testing.assert_allclose(m[:3, :3], 2.0 * rotate((0, 1, 0), 45)[:3, :3], atol=1e-12)
    np.testing.assert_allclose(tr.matrix(0.0), np.eye(4))
    np.testing.assert_allclose(tr.matrix(9.0), tr.matrix(6.0))


def test_toml_keyframes_move_shapes_and_camera():
    scene = scene_from_dict(DOC)
    assert scene.animation.n_frames == 11 and scene.animation.fps == 25
    box = scene.shapes[0]
    end = scene.at_frame(10)
    rest = scene.vertices[box.vertices].astype(np.float64)
    want = (2.0 * rest) @ rotate((0, 1, 0), 90)[:3, :3].T + [2, 0, 0]
    np.testing.assert_allclose(end.vertices[box.vertices], want, atol=1e-5)
    still = scene.shapes[1]
    np.testing.assert_array_equal(end.vertices[still.vertices], scene.vertices[still.vertices])
    assert end.camera.eye == pytest.approx((0, 0, 4))
    assert scene.at_frame(5).camera.eye == pytest.approx((0, 0, 4.5))
    with pytest.raises(SceneError, match="outside the animation's frames 0..10"):
        scene.at_frame(11)


@pytest.mark.parametrize("change, message", [
    (lambda d: d.pop("animation"), "keyframes need an \\[animation\\] table"),
    (lambda d: d["shape"][0]["keyframes"].append({"frame": 5}), "strictly increasing"),
    (lambda d: d["shape"][0]["keyframes"][1].update(rotate=[0, 1, 0]), "rotate is"),
    (lambda d: d["shape"][0]["keyframes"][1].update(spin=1), "unknown key 'spin'"),
    (lambda d: d["animation"].update(end=-1), "start <= end"),
    (lambda d: d["shape"][1].update(pivot=[0, 0, 0]), "pivot: given without keyframes"),
])
def test_bad_animation_input_names_the_field(change, message):
    import copy
    doc = copy.deepcopy(DOC)
    change(doc)
    with pytest.raises(SceneError, match=message):
        scene_from_dict(doc, "anim.toml")


def test_cornell_animated_moves_a_diffuse_and_a_glossy_object_and_dollies():
    scene = load_scene("cornell-animated")
    anim = scene.animation
    assert anim.n_frames >= 24
    assert set(anim.shapes) == {"diffuse-box", "glossy-sphere"}
    kinds = {scene.materials[s.material].kind for s in scene.shapes if s.name in anim.shapes}
    assert kinds == {"lambert", "layered-phong"}
    a, b = scene.at_frame(0), scene.at_frame(anim.end)
    assert b.camera.eye[2] < a.camera.eye[2] - 0.3
    for name in anim.shapes:
        s = next(x for x in scene.shapes if x.name == name)
        assert np.linalg.norm(b.vertices[s.vertices].mean(0) - a.vertices[s.vertices].mean(0)) > 0.5


def test_render_frame_cli(tmp_path, capsys):
    from pyclrender.cli import main

    out = tmp_path / "f.exr"
    assert main(["render", "cornell-animated", "--frame", "12", "--spp", "1", "--width", "32",
                 "--height", "18", "-o", str(out), "--quiet", "--device", "pocl"]) == 0
    assert out.is_file() and out.with_suffix(".png").is_file()
    assert "frame 12" in capsys.readouterr().out
    assert main(["render", "cornell-animated", "--frame", "99", "-o",
                 str(tmp_path / "g.exr")]) == 2
    assert "outside the animation's frames" in capsys.readouterr().err
    assert not (tmp_path / "g.exr").exists()


def test_light_specs_parse_and_bad_ones_name_the_key():
    s = parse_light("spot:pos=0.3,1.8,0.5:dir=0,-2,0:cone=40:color=6,5,4")
    assert s.kind == "spot" and s.direction == (0, -1, 0) and s.cone == 40 and s.falloff == 10
    a = parse_light("area:pos=0,1,0:target=0,0,0:size=0.5,0.25:color=8")
    assert a.color == (8, 8, 8) and a.direction == (0, -1, 0) and a.size == (0.5, 0.25)
    u, v = a.frame_basis()
    assert np.dot(u, a.direction) == pytest.approx(0) and 2 * np.linalg.norm(v) == 0.25
    for spec, msg in [("laser:pos=0,0,0", "unknown light kind"),
                      ("point:pos=0,0:color=1", "pos: expected 3"),
                      ("point:color=1", "missing key 'pos'"),
                      ("spot:pos=0,0,0:color=1:cone=100", "cone: must be in"),
                      ("spot:pos=0,0,0:color=1:cone=20:falloff=30", "falloff: must be in"),
                      ("area:pos=0,0,0:color=1:size=0,1", "size"),
                      ("point:pos=0,0,0:color=-1", "non-negative"),
                      ("point:pos=0,0,0:color=1:cone=3", "unknown key 'cone'"),
                      ("point:pos=0,0,0:color", "is not key=value")]:
        with pytest.raises(LightError, match=msg):
            parse_light(spec)


def test_lights_file_with_keyframes(tmp_path):
    f = tmp_path / "lights.toml"
    f.write_text('[[light]]\ntype = "point"\npos = [0, 1, 0]\ncolor = [1, 1, 1]\n'
                 'keyframes = [{frame = 0, pos = [0, 1, 0]}, {frame = 10, pos = [1, 1, 0], '
                 'color = [3, 3, 3]}]\n'
                 '[[light]]\ntype = "spot"\npos = [0, 1, 0]\ndir = [0, -1, 0]\ncolor = 2\n')
    lights = load_lights(f)
    assert len(lights) == 2
    mid = lights[0].at(5)
    assert mid.position == pytest.approx((0.5, 1, 0)) and mid.color == pytest.approx((2, 2, 2))
    assert lights[0].at(20).position == pytest.approx((1, 1, 0))
    f.write_text('[[light]]\ntype = "point"\npos = [0, 1, 0]\ncolor = 1\n'
                 'keyframes = [{frame = 3}, {frame = 1}]\n')
    with pytest.raises(LightError, match="frames must increase"):
        load_lights(f)


def test_the_documented_animation_example_loads():
    import re
    import tomllib
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "scene-format.md").read_text()
    section = text[text.index("### `[animation]`"):text.index("### Run-time lights")]
    block = re.search(r"```toml\n(.*?)```", section, re.S).group(1)
    doc = tomllib.loads(block + '\n[[material]]\nname = "white"\ntype = "lambert"\n'
                                'albedo = 0.7\n')
    scene = scene_from_dict(doc)
    assert scene.animation.n_frames == 24
    box = scene.shapes[0]
    moved = scene.at_frame(23).vertices[box.vertices].mean(0) - scene.vertices[box.vertices].mean(0)
    np.testing.assert_allclose(moved, [1, 0, 0], atol=1e-5)
