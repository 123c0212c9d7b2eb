"""Bad input files end in exit code 2 with a message that names the file, never in a traceback or
a partial output: the cases users met, then a seeded fuzz over truncated and bit-flipped files."""
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from pyclrender.cli import main
from pyclrender.device import all_devices, is_pocl

ROOT = Path(__file__).resolve().parents[1]
MITSUBA = """<scene version="3.0.0">
    <sensor type="perspective">
        <float name="fov" value="40"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <film type="hdrfilm"><integer name="width" value="8"/><integer name="height" value="8"/></film>
    </sensor>
    <bsdf type="roughconductor" id="metal"><float name="alpha" value="0.2"/></bsdf>
    <shape type="sphere"><float name="radius" value="0.8"/><ref id="metal"/></shape>
    <shape type="rectangle">
        <transform name="to_world"><translate value="0, 2, 0"/></transform>
        <emitter type="area"><rgb name="radiance" value="5, 5, 5"/></emitter>
    </shape>
</scene>
"""


def toml_scene(env: str = "", mesh: str = "") -> str:
    """The scene-format document's example, small, optionally with a mesh and an env file."""
    text = (ROOT / "docs" / "scene-format.md").read_text()
    block = text.split("### Example", 1)[1].split("```toml", 1)[1].split("```", 1)[0]
    block = block.replace("width = 320", "width = 8").replace("height = 240", "height = 6")
    if mesh:
        block += f'\n[[shape]]\ntype = "mesh"\nfile = "{mesh}"\nmaterial = "floor"\n'
    if env:
        block = block.replace('radiance = [0.05, 0.06, 0.08]', f'file = "{env}"')
    return block


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Good inputs of every kind: scenes, meshes, an env map, a .prt and a .cpca."""
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("PoCL is not installed")
    import trimesh

    from pyclrender.imageio import write_hdr

    d = tmp_path_factory.mktemp("good")
    ball = trimesh.creation.icosphere(subdivisions=1)
    ball.export(d / "ball.ply")
    ball.export(d / "ball.obj")
    sky = np.ones((8, 16, 3), np.float32) * np.linspace(0.2, 2.0, 8)[:, None, None]
    write_hdr(d / "sky.hdr", sky)
    (d / "scene.toml").write_text(toml_scene())
    (d / "env.toml").write_text(toml_scene(env="sky.hdr"))
    (d / "mesh.toml").write_text(toml_scene(mesh="ball.ply"))
    (d / "scene.xml").write_text(MITSUBA)
    assert main(["precompute", str(d / "ball.ply"), "--order", "2", "--samples", "16",
                 "--device", "pocl", "-o", str(d / "ball.prt"), "--quiet"]) == 0
    assert main(["compress", str(d / "ball.prt"), "-k", "2", "-n", "1", "--classify", "brute",
                 "-o", str(d / "ball.cpca"), "--quiet"]) == 0
    return d


def run_cli(argv, workdir, capsys):
    """(exit code, stderr) of one command run in ``workdir``; fails on any traceback."""
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as exc:           # argparse's own usage errors are exit 2 too
        code = exc.code
    except BaseException as exc:        # noqa: BLE001 - the point: nothing may escape
        pytest.fail(f"{' '.join(argv)} raised {type(exc).__name__}: {exc}")
    return code, capsys.readouterr().err


# -- the cases users met ----------------------------------------------------------------------

@pytest.mark.parametrize("value", [np.nan, np.inf])
def test_compress_nonfinite_transfer_names_file_and_vertex(inputs, tmp_path, capsys, value):
    prt = tmp_path / "bad.prt"
    shutil.copytree(inputs / "ball.prt", prt)
    t = np.load(prt / "transfer.npy")
    t[17, 2] = value
    np.save(prt / "transfer.npy", t)
    code, err = run_cli(["compress", str(prt), "-k", "2", "-n", "1", "-o",
                         str(tmp_path / "out.cpca")], tmp_path, capsys)
    assert code == 2 and "transfer.npy" in err and "vertex 17" in err
    assert "Traceback" not in err and not (tmp_path / "out.cpca").exists()


def test_nonfinite_stored_vertices_are_a_file_error(inputs, tmp_path, capsys):
    prt = tmp_path / "bad.prt"
    shutil.copytree(inputs / "ball.prt", prt)
    v = np.load(prt / "vertices.npy")
    v[3, 1] = np.inf
    np.save(prt / "vertices.npy", v)
    for cmd in (["compress", str(prt), "-k", "2", "-n", "1", "-o", str(tmp_path / "o.cpca")],
                ["relight", str(prt), "--env", "constant:1,1,1", "-o", str(tmp_path / "o.exr")]):
        code, err = run_cli(cmd, tmp_path, capsys)
        assert code == 2 and str(prt) in err and "NaN or Inf" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.prt"]


def test_truncated_hdr_environment_names_the_file(inputs, tmp_path, capsys):
    data = (inputs / "sky.hdr").read_bytes()
    env = tmp_path / "cut.hdr"
    env.write_bytes(data[:len(data) - 100])
    code, err = run_cli(["relight", str(inputs / "ball.prt"), "--env", str(env), "--width", "4",
                         "--height", "4", "--device", "pocl", "-o", str(tmp_path / "o.exr")],
                        tmp_path, capsys)
    assert code == 2 and str(env) in err and "truncated" in err
    scene = tmp_path / "env.toml"
    scene.write_text(toml_scene(env="cut.hdr"))
    code, err = run_cli(["render", str(scene), "--spp", "1", "--device", "pocl", "-o",
                         str(tmp_path / "r.exr")], tmp_path, capsys)
    assert code == 2 and "cut.hdr" in err and "truncated" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cut.hdr", "env.toml"]


def test_unreadable_mesh_says_so_without_unrelated_import_errors(tmp_path, capsys):
    mesh = tmp_path / "junk.obj"
    mesh.write_bytes(bytes(range(256)) * 4)
    code, err = run_cli(["precompute", str(mesh), "-o", str(tmp_path / "j.prt")], tmp_path,
                        capsys)
    assert code == 2 and str(mesh) in err
    assert "ModuleNotFoundError" not in err and "charset_normalizer" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.obj"]


# -- the fuzz -----------------------------------------------------------------------------------

def mutate(data: bytes, rng: np.random.Generator) -> bytes:
    """Truncated at a random point, or 1 to 8 random bits flipped."""
    if len(data) > 1 and rng.random() < 0.5:
        return data[:int(rng.integers(0, len(data)))]
    b = bytearray(data)
    for _ in range(int(rng.integers(1, 9))):
        i = int(rng.integers(0, len(b)))
        b[i] ^= 1 << int(rng.integers(0, 8))
    return bytes(b)


# (command template, the input copied into the work folder, the file in it that is mutated)
TARGETS = [
    (["render", "{in}", "--spp", "1", "--width", "4", "--height", "3"], "scene.toml", "scene.toml"),
    (["render", "{in}", "--spp", "1", "--width", "4", "--height", "3"], "scene.xml", "scene.xml"),
    (["render", "{in}", "--spp", "1", "--width", "4", "--height", "3"], "mesh.toml", "ball.ply"),
    (["render", "{in}", "--spp", "1", "--width", "4", "--height", "3"], "env.toml", "sky.hdr"),
    (["precompute", "{in}", "--order", "1", "--samples", "8"], "ball.ply", "ball.ply"),
    (["precompute", "{in}", "--order", "1", "--samples", "8"], "ball.obj", "ball.obj"),
    (["compress", "{in}", "-k", "2", "-n", "1", "--classify", "brute"], "ball.prt",
     "ball.prt/meta.json"),
    (["compress", "{in}", "-k", "2", "-n", "1", "--classify", "brute"], "ball.prt",
     "ball.prt/transfer.npy"),
    (["compress", "{in}", "-k", "2", "-n", "1", "--classify", "brute"], "ball.prt",
     "ball.prt/triangles.npy"),
    (["relight", "{in}", "--env", "constant:1,1,1", "--width", "4", "--height", "4"], "ball.prt",
     "ball.prt/normals.npy"),
    (["relight", "{in}", "--env", "constant:1,1,1", "--width", "4", "--height", "4"], "ball.cpca",
     "ball.cpca/meta.json"),
    (["relight", "{in}", "--env", "constant:1,1,1", "--width", "4", "--height", "4"], "ball.cpca",
     "ball.cpca/coefficients.npy"),
    (["relight", "{in}", "--env", "constant:1,1,1", "--width", "4", "--height", "4"], "ball.cpca",
     "ball.cpca/labels.npy"),
]
OUTPUT = {"render": "out.exr", "precompute": "out.prt", "compress": "out.cpca", "relight": "out.exr"}
CASES_PER_TARGET = 4


@pytest.mark.parametrize("target", range(len(TARGETS)))
def test_fuzzed_inputs_exit_2_or_succeed_never_crash(target, inputs, tmp_path, capsys):
    template, source, victim = TARGETS[target]
    rng = np.random.default_rng(1000 + target)
    for case in range(CASES_PER_TARGET):
        work = tmp_path / f"case{case}"
        work.mkdir()
        for p in inputs.iterdir():      # every input beside it, as the scenes refer to them
            (shutil.copytree if p.is_dir() else shutil.copy)(p, work / p.name)
        path = work / victim
        original = path.read_bytes()
        path.write_bytes(mutate(original, rng))
        before = sorted(q.relative_to(work) for q in work.rglob("*"))
        out = work / OUTPUT[template[0]]
        argv = [a.replace("{in}", str(work / source)) for a in template]
        argv += ["--device", "pocl", "-o", str(out)]
        argv += ["--quiet"] if template[0] != "relight" else []
        code, err = run_cli(argv, work, capsys)
        what = f"case {case}: {' '.join(argv)} with {victim} mutated"
        assert code in (0, 2), f"{what}: exit {code}\n{err}"
        if code == 2:
            assert err.startswith("pyclrender: error:") and "Traceback" not in err, what
            after = sorted(q.relative_to(work) for q in work.rglob("*"))
            assert after == before, f"{what}: left {set(after) - set(before)}"
        else:
            assert out.exists(), what
            if out.suffix in (".prt", ".cpca"):
                json.loads((out / "meta.json").read_text())
