"""``bench relight``: the issue's columns, transfer and compression cached on first use and
reused, frame times split into stages that add up."""
import csv

import numpy as np
import pytest
import trimesh

from pyclrender.cli import main
from pyclrender.device import all_devices, is_pocl


@pytest.fixture(scope="module")
def pocl():
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("bench relight CLI tests run on PoCL, which is not installed")


def test_bench_relight_writes_its_table_and_reuses_the_cache(pocl, tmp_path, capsys):
    m = trimesh.creation.icosphere(2)
    v = m.vertices * (1.0 + 0.4 * np.maximum(m.vertices[:, 1:2], 0.0) ** 4)
    trimesh.Trimesh(v, m.faces).export(tmp_path / "ball.ply")
    args = ["bench", "relight", "--mesh", str(tmp_path / "ball.ply"), "--device", "pocl",
            "--sizes", "32x24,48x30", "--order", "3", "--samples", "32", "--clusters", "4",
            "--components", "2", "--lpca-iter", "2", "--frames", "3", "--moves", "1",
            "--env", "constant:1,0.8,0.6", "--cache", str(tmp_path / "cache"),
            "--out", str(tmp_path / "out")]
    assert main(args) == 0
    first = capsys.readouterr().err
    assert "computing" in first and "compressing" in first
    with open(tmp_path / "out" / "relight.csv") as f:
        rows = list(csv.DictReader(f))
    header = "mesh,type,order,form,clusters,components,width,height,device,frame_ms,fps," \
             "camera_move_ms".split(",")
    assert list(rows[0])[:len(header)] == header
    assert [(r["type"], r["form"], r["width"], r["height"]) for r in rows] == [
        (t, f, w, h) for t, f in (("diffuse", "prt"), ("glossy", "prt"), ("glossy", "cpca"))
        for w, h in (("32", "24"), ("48", "30"))]
    for r in rows:
        assert r["order"] == "3" and r["mesh"] == "ball.ply"
        assert float(r["frame_ms"]) > 0 and float(r["camera_move_ms"]) > 0
        assert np.isclose(float(r["fps"]) * float(r["frame_ms"]), 1000.0, rtol=1e-3)
        parts = sum(float(r[k]) for k in ("lighting_ms", "kernels_ms", "readback_ms"))
        assert np.isclose(parts, float(r["frame_ms"]), rtol=1e-3)   # the median frame's split
        assert (r["clusters"], r["components"]) == (("4", "2") if r["form"] == "cpca"
                                                    else ("0", "0"))
        # per-kernel ms of a profiled pass: the frame's kernels, each timed
        kms = dict(kv.split("=") for kv in r["kernel_ms"].split(";"))
        assert {"relight_image_surface", "relight_image_background"} <= set(kms)
        assert ("relight_cpca_project" in kms) == (r["form"] == "cpca")
        assert all(float(v) > 0 for v in kms.values()) and r["background_step"] == "1"
    assert main(args) == 0                       # second run: nothing computed again
    second = capsys.readouterr().err
    assert "computing" not in second and "compressing" not in second


def test_bench_relight_refuses_bad_sizes(pocl, capsys):
    assert main(["bench", "relight", "--sizes", "640by360"]) == 2
    assert "--sizes" in capsys.readouterr().err
