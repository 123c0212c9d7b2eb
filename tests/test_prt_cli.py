"""``precompute`` and ``relight`` commands: end to end on a small mesh, and bad input -> exit 2."""
import json

import numpy as np
import pytest
import trimesh

from pyclrender.cli import precompute, relight
from pyclrender.device import all_devices, is_pocl
from pyclrender.imageio import read_exr, write_hdr


@pytest.fixture(scope="module")
def pocl():
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("CLI tests run on PoCL, which is not installed")
    return "pocl"


@pytest.fixture
def sphere_file(tmp_path):
    path = tmp_path / "ball.ply"
    m = trimesh.creation.icosphere(2)
    m.faces = m.faces[:, ::-1]  # inverted winding, like the shared horse: normals must cope
    m.export(path)
    return path


def test_precompute_then_relight_constant_white(pocl, sphere_file, tmp_path, capsys):
    out = tmp_path / "ball.prt"
    rc = precompute.main([str(sphere_file), "--order", "3", "--samples", "1024", "--albedo", "0.5",
                          "--device", pocl, "-o", str(out), "--json"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["vertices"] == 162 and summary["coefficients"] == 9
    meta = json.loads((out / "meta.json").read_text())
    assert meta["type"] == "diffuse" and meta["order"] == 3
    exr = tmp_path / "white.exr"
    rc = relight.main([str(out), "--env", "constant:1,1,1", "--width", "40", "--height", "30",
                       "--device", pocl, "-o", str(exr), "--mesh", str(sphere_file)])
    assert rc == 0
    assert (tmp_path / "white.png").is_file()
    layers, _ = read_exr(exr)
    surface, alpha = layers["surface"], layers["alpha"][..., 0]
    assert surface.shape == (30, 40, 3) and 0.1 < alpha.mean() < 0.9
    assert np.allclose(surface[alpha > 0], 0.5, rtol=0.01)  # convex, albedo 0.5, white sky


def test_glossy_relight_with_a_rotated_hdr_map(pocl, sphere_file, tmp_path, capsys):
    out = tmp_path / "ball.prt"
    assert precompute.main([str(sphere_file), "--type", "glossy", "--material", "ward:0.1",
                            "--order", "3", "--samples", "128", "--device", pocl, "-o",
                            str(out), "--quiet"]) == 0
    sky = np.ones((16, 32, 3), np.float32)
    sky[2:4, 5:7] = 200.0
    write_hdr(tmp_path / "sky.hdr", sky)
    imgs = []
    for deg in ("0", "90"):
        exr = tmp_path / f"g{deg}.exr"
        assert relight.main([str(out), "--env", str(tmp_path / "sky.hdr"), "--rotate", deg,
                             "--camera", "0,0,4:0,0,0", "--width", "24", "--height", "24",
                             "--device", pocl, "-o", str(exr)]) == 0
        imgs.append(read_exr(exr)[0]["surface"])
    assert all(np.all(np.isfinite(i)) and i.max() > 0 for i in imgs)
    assert np.abs(imgs[0] - imgs[1]).max() > 0.05 * imgs[0].max()  # turning the sky shows


@pytest.mark.parametrize("args,match", [
    (["missing.ply", "-o", "x.prt"], "not found"),
    (["{mesh}", "--order", "9", "-o", "x.prt"], "order"),
    (["{mesh}", "-o", "x.out"], "NAME.prt"),
    (["{mesh}", "--type", "glossy", "--material", "lambert", "-o", "x.prt"], "glossy"),
    (["{mesh}", "--material", "ward:0.1", "-o", "x.prt"], "diffuse"),
    (["{mesh}", "--samples", "0", "-o", "x.prt"], "samples"),
])
def test_precompute_bad_input_exits_2(pocl, sphere_file, tmp_path, capsys, args, match):
    args = [a.replace("{mesh}", str(sphere_file)) for a in args]
    args = [str(tmp_path / a) if a.endswith((".prt", ".out")) or a == "missing.ply" else a
            for a in args]
    assert precompute.main(args + ["--device", pocl]) == 2
    assert match in capsys.readouterr().err


def test_relight_bad_input_exits_2(pocl, sphere_file, tmp_path, capsys):
    out = tmp_path / "ball.prt"
    assert precompute.main([str(sphere_file), "--order", "2", "--samples", "16", "--device",
                            pocl, "-o", str(out), "--quiet"]) == 0
    capsys.readouterr()
    other = tmp_path / "other.ply"
    trimesh.creation.icosphere(1).export(other)
    cases = [
        (["--env", "constant:1,1"], "constant:R,G,B"),
        (["--env", str(tmp_path / "none.exr")], "not found"),
        (["--env", "constant:1,1,1", "--mesh", str(other)], "another mesh"),
        (["--env", "constant:1,1,1", "--camera", "0,0,1"], "--camera"),
        (["--env", "constant:1,1,1", "--width", "0"], "--width"),
        (["--env", "constant:1,1,1", "-o", str(tmp_path / "a.png")], ".exr"),
    ]
    for extra, match in cases:
        assert relight.main([str(out), "--device", pocl] + extra) == 2, extra
        assert match in capsys.readouterr().err, extra
    assert relight.main([str(tmp_path / "nothing.prt"), "--env", "constant:1,1,1"]) == 2
    assert "no meta.json" in capsys.readouterr().err
