"""The command line: devices, selfcheck, bench kernels, and exit codes."""
import json

import pytest

from pyclrender.cli import main
from pyclrender.device import all_devices, is_oclgrind, is_pocl


def test_devices_json_lists_pocl(capsys):
    assert main(["devices", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert rows and all({"platform", "name", "type", "fp64", "version"} <= set(r) for r in rows)
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("PoCL is not installed")
    assert any("Portable Computing Language" in r["platform"] for r in rows)


def test_devices_table(capsys):
    assert main(["devices"]) == 0
    out = capsys.readouterr().out
    assert "platform:" in out and "compute units" in out


@pytest.mark.parametrize("which", ["pocl", "oclgrind"])
def test_selfcheck_passes(which, capsys):
    pred = is_pocl if which == "pocl" else is_oclgrind
    if not any(pred(d) for d in all_devices()):
        pytest.skip(f"{which} is not installed")
    code = main(["selfcheck", "--device", which, "--json"])
    result = json.loads(capsys.readouterr().out)
    failed = [c for c in result["checks"] if not c["ok"]]
    assert code == 0 and not failed, failed
    assert len(result["checks"]) >= 6


def test_bench_kernels_runs(capsys):
    assert main(["bench", "kernels", "-n", "4096", "--repeats", "2", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 3 and all(r["samples_per_s"] > 0 for r in rows)


def test_bad_values_exit_2(capsys):
    assert main(["selfcheck", "--device", "no-such-device"]) == 2
    assert "matches no device" in capsys.readouterr().err
    assert main(["bench", "kernels", "-n", "0"]) == 2


def test_render_writes_exr_and_png(tmp_path, capsys):
    from pyclrender.imageio import read_exr
    out = tmp_path / "c.exr"
    assert main(["render", "cornell-glossy", "--spp", "2", "--width", "16", "--device", "pocl",
                 "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["spp"] == 2 and summary["resolution"] == [16, 16] and summary["rays"] > 0
    layers, meta = read_exr(out)
    assert {"beauty", "direct", "indirect", "glossy_indirect", "normal", "depth"} <= set(layers)
    assert layers["beauty"].shape == (16, 16, 3) and meta["spp"] == "2"
    assert (tmp_path / "c.png").stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.exr", "c.png"]  # no temporaries


@pytest.mark.parametrize("argv, message", [
    (["render", "no-such-scene", "-o", "x.exr"], "not a built-in scene"),
    (["render", "missing.xml", "-o", "x.exr"], "not found"),
    (["render", "cornell-glossy", "--spp", "0", "-o", "x.exr"], "--spp"),
    (["render", "cornell-glossy", "-o", "x.png"], ".exr"),
])
def test_render_bad_input_exits_2(argv, message, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_bench_render_writes_csv(tmp_path, capsys):
    assert main(["bench", "render", "--size", "8", "--spp", "1", "--repeats", "1", "--device",
                 "pocl", "--out", str(tmp_path)]) == 0
    lines = (tmp_path / "render.csv").read_text().splitlines()
    from pyclrender.scene import list_builtin_scenes
    assert lines[0].startswith("scene,width,height")
    assert len(lines) == 1 + len(list_builtin_scenes())


@pytest.mark.slow
def test_bench_lpca_writes_both_tables(tmp_path, capsys):
    assert main(["bench", "lpca", "--vectors", "300", "--dim", "12", "--clusters", "4",
                 "--components", "2", "--seeds", "2", "--device", "pocl",
                 "--out", str(tmp_path)]) == 0
    lpca = (tmp_path / "lpca.csv").read_text().splitlines()
    seeding = (tmp_path / "seeding.csv").read_text().splitlines()
    assert lpca[0] == ("dataset,vectors,dim,k,n,init,brute_s,sortcluster_s,speedup,"
                       "skipped_fraction,pca_s,iterations,phi,fit_s")
    assert len(lpca) == 5 and len(seeding) == 1 + 4 * 2


def test_bench_prt_writes_csv(tmp_path, capsys):
    import trimesh
    mesh = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=1).export(mesh)
    assert main(["bench", "prt", "--mesh", str(mesh), "--orders", "2", "--samples", "32",
                 "--device", "pocl", "--out", str(tmp_path)]) == 0
    lines = (tmp_path / "prt.csv").read_text().splitlines()
    assert lines[0] == "mesh,type,order,vertices,samples,bounces,seconds,mrays_per_s,device"
    assert len(lines) == 3  # diffuse and glossy
    assert main(["bench", "prt", "--mesh", str(tmp_path / "none.ply")]) == 2


def test_precompute_and_relight_are_commands(tmp_path, capsys):
    import trimesh
    mesh = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=1).export(mesh)
    prt = tmp_path / "ball.prt"
    assert main(["precompute", str(mesh), "--type", "diffuse", "--order", "2", "--samples", "32",
                 "--device", "pocl", "-o", str(prt)]) == 0
    out = tmp_path / "ball.exr"
    assert main(["relight", str(prt), "--env", "constant:1,1,1", "--width", "16", "--height",
                 "16", "--device", "pocl", "-o", str(out)]) == 0
    assert out.is_file() and out.with_suffix(".png").is_file()
    # the transfer vectors are a data set for bench lpca
    assert main(["bench", "lpca", "--prt", str(prt), "--no-synthetic", "--clusters", "3",
                 "--components", "1", "--seeds", "1", "--inits", "random,sortmeans++R2",
                 "--device", "pocl", "--out", str(tmp_path)]) == 0
    rows = (tmp_path / "lpca.csv").read_text().splitlines()[1:]
    assert len(rows) == 2 and all(r.startswith("ball-diffuse-order2,42,4,") for r in rows)
    assert main(["bench", "lpca", "--no-synthetic"]) == 2
