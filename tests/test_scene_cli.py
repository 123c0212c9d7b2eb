"""Bad scene input through ``pyclrender render``: a message naming the problem and exit code 2."""
import pytest

from pyclrender.cli import main

CAMERA = '[camera]\neye = [0, 0, 5]\n[[material]]\nname = "m"\ntype = "lambert"\nalbedo = 0.5\n'
SHAPE = '[[shape]]\ntype = "{type}"\nfile = "{file}"\nmaterial = "{material}"\n{extra}\n'


@pytest.mark.parametrize("files, message", [
    ({"s.toml": CAMERA + SHAPE.format(type="obj", file="gone.obj", material="m", extra="")},
     "gone.obj: filename: mesh file not found"),
    ({"s.toml": CAMERA + SHAPE.format(type="obj", file="t.obj", material="chrome", extra=""),
      "t.obj": "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"}, "unknown material 'chrome'"),
    ({"s.toml": CAMERA + SHAPE.format(type="obj", file="t.obj", material="m", extra=""),
      "t.obj": "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n"}, "t.obj: vertices: 1 vertices are NaN"),
    ({"s.toml": CAMERA + SHAPE.format(type="obj", file="t.obj", material="m",
                                      extra="emission = [1, 1, 1]"),
      "t.obj": "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n"}, "t.obj: emission: the area light has zero"),
    ({"s.xml": '<scene version="3.0.0">\n  <shape type="cylinder"/>\n</scene>'},
     's.xml:2: unsupported element <shape type="cylinder">'),
])
def test_bad_scene_exits_2(files, message, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    for name, text in files.items():
        (tmp_path / name).write_text(text)
    scene = next(n for n in files if n.startswith("s."))
    assert main(["render", scene, "-o", "out.exr"]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out.exr").exists()

