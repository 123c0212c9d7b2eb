"""``compress`` (NAME.prt -> NAME.cpca) and relighting from the compressed form.

Oracles: the LPCA estimator fitted directly (same labels and model), the reconstructed transfer
relit by the uncompressed path (the same image to float precision), the uncompressed image (the
error falls as n grows), and an uninterrupted run (a resumed one writes the same bytes).
"""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from pyclrender.cli import compress, relight
from pyclrender.compression import LPCA
from pyclrender.device import all_devices, get_runtime, is_pocl
from pyclrender.imageio import read_exr
from pyclrender.prt.compressed import (load_compressed, reconstruct_transfer, transfer_vectors)
from pyclrender.prt.lighting import parse_environment
from pyclrender.prt.mesh import prt_mesh
from pyclrender.prt.relight import exit_radiance
from pyclrender.prt.spec import TransferSpec
from pyclrender.prt.storage import load_transfer, precompute_to_folder

ARRAYS = ("labels", "means", "components", "coefficients", "vertices", "triangles", "normals")


@pytest.fixture(scope="module")
def pocl():
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("compress CLI tests run on PoCL, which is not installed")
    return "pocl"


@pytest.fixture(scope="module")
def prts(pocl, tmp_path_factory):
    """A diffuse and a glossy order-3 transfer of a 162-vertex sphere with a bump (shadowing)."""
    m = trimesh.creation.icosphere(2)
    v = m.vertices * (1.0 + 0.4 * np.maximum(m.vertices[:, 1:2], 0.0) ** 4)
    mesh = prt_mesh(v, m.faces)
    base = tmp_path_factory.mktemp("prt")
    rt = get_runtime(pocl)
    try:
        diffuse = precompute_to_folder(rt, mesh, TransferSpec(kind="diffuse", order=3,
                                                              samples=256), base / "d.prt")
        glossy = precompute_to_folder(rt, mesh, TransferSpec(
            kind="glossy", order=3, samples=64, material="phong:10", albedo=0.2, specular=0.8),
            base / "g.prt")
    finally:
        rt.close()
    return {"diffuse": diffuse, "glossy": glossy}


def run_compress(prt, out, k, n, *extra):
    return compress.main([str(prt), "-k", str(k), "-n", str(n), "--device", "pocl", "-o",
                          str(out), "--quiet", *extra])


def test_compress_equals_the_estimator_and_relights_as_the_reconstruction(prts, tmp_path):
    light, _ = parse_environment("constant:1,0.5,0.25", 3)
    light = light + np.random.default_rng(3).normal(0.0, 0.3, light.shape)  # not only band 0
    eye = (0.3, 0.5, 4.0)
    for kind, prt in prts.items():
        out = tmp_path / f"{kind}.cpca"
        assert run_compress(prt, out, 6, 3, "--seed", "7", "--tol", "0") == 0
        c = load_compressed(out)
        data = load_transfer(prt)
        model = LPCA(6, 3, random_state=7, tol=0.0).fit(transfer_vectors(data))
        assert np.array_equal(c.labels, model.labels_)
        assert np.allclose(c.means, model.means_, rtol=1e-6, atol=1e-7)
        assert c.meta["objective_history"] == model.objective_history_
        assert c.meta["iterations"] == model.n_iter_
        # relit from the compressed form == the reconstructed transfer relit the plain way
        fast = exit_radiance(c, light, eye)
        data.transfer = reconstruct_transfer(c)
        slow = exit_radiance(data, light, eye)
        assert np.allclose(fast, slow, rtol=1e-10, atol=1e-12 * np.abs(slow).max())


def test_error_against_the_uncompressed_falls_as_n_grows(prts, tmp_path, capsys):
    light, _ = parse_environment("constant:1,1,1", 3)
    light = light + np.random.default_rng(5).normal(0.0, 0.3, light.shape)
    eye = (0.0, 0.0, 4.0)
    report = {}
    for kind, ns in (("diffuse", (1, 3, 8)), ("glossy", (1, 4, 16))):
        data = load_transfer(prts[kind])
        ref = exit_radiance(data, light, eye)
        errs = []
        for n in ns:
            out = tmp_path / f"{kind}{n}.cpca"
            assert run_compress(prts[kind], out, 4, n, "--classify", "brute") == 0
            got = exit_radiance(load_compressed(out), light, eye)
            errs.append(float(np.sqrt(np.mean((got - ref) ** 2) / np.mean(ref ** 2))))
        report[kind] = dict(zip(ns, errs))
        assert errs[0] > errs[1] > errs[2], (kind, errs)
        assert errs[2] < 0.3 * errs[0], (kind, errs)
    with capsys.disabled():
        print(f"\nrelative RMS error of compressed relighting (k=4) by n: {report}")


def test_interrupted_in_process_resumes_bit_identical(prts, tmp_path):
    from pyclrender.prt.compressed import compress_to_folder
    data = load_transfer(prts["glossy"])
    whole = compress_to_folder(data, tmp_path / "whole.cpca", 8, 2, init="random", tol=0.0,
                               classify="brute", seed=1)
    assert json.loads((whole / "meta.json").read_text())["iterations"] >= 3

    def stop(state, row):
        if state.iteration == 2:
            raise KeyboardInterrupt
    out = tmp_path / "cut.cpca"
    with pytest.raises(KeyboardInterrupt):
        compress_to_folder(data, out, 8, 2, init="random", tol=0.0, classify="brute", seed=1,
                           on_iteration=stop)
    assert not out.exists() and (tmp_path / "cut.cpca.partial" / "progress.json").is_file()
    logs, seen = [], []
    compress_to_folder(data, out, 8, 2, init="random", tol=0.0, classify="brute", seed=1,
                       log=logs.append, on_iteration=lambda s, r: seen.append(s.iteration))
    assert logs == [f"resuming {tmp_path / 'cut.cpca.partial'} after iteration 2"]
    assert seen[0] == 3
    for name in ARRAYS:
        assert (out / f"{name}.npy").read_bytes() == (whole / f"{name}.npy").read_bytes(), name
    a, b = (json.loads((p / "meta.json").read_text()) for p in (out, whole))
    assert a["objective_history"] == b["objective_history"]


@pytest.mark.slow
def test_killed_subprocess_resumes_bit_identical(pocl, tmp_path):
    """SIGKILL after the first checkpoints, then the same command again: the same bytes."""
    rng = np.random.default_rng(0)
    m = trimesh.creation.icosphere(4)                    # 2562 vertices
    mesh = prt_mesh(m.vertices, m.faces)
    spec = TransferSpec(kind="diffuse", order=8, samples=64, shadowed=False)
    prt = tmp_path / "big.prt"
    rt = get_runtime(pocl)
    try:
        precompute_to_folder(rt, mesh, spec, prt)
    finally:
        rt.close()
    # Replace the transfer by noisy subspace data, so LPCA from random seeds needs many rounds;
    # the folder stays valid (its hash covers the mesh, not the transfer).
    basis = rng.normal(size=(12, 3, 64))
    t = (np.einsum("vl,vld->vd", rng.normal(size=(len(m.vertices), 3)),
                   basis[rng.integers(12, size=len(m.vertices))])
         + 0.3 * rng.normal(size=(len(m.vertices), 64)))
    np.save(prt / "transfer.npy", t.astype(np.float32))
    args = [str(prt), "-k", "24", "-n", "3", "--init", "random", "--tol", "0", "--max-iter",
            "60", "--device", pocl, "--quiet"]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    t0 = time.perf_counter()
    assert subprocess.run([sys.executable, "-m", "pyclrender.cli.compress", *args, "-o",
                           str(tmp_path / "whole.cpca")], env=env, timeout=120).returncode == 0
    whole_s = time.perf_counter() - t0
    iters = json.loads((tmp_path / "whole.cpca" / "meta.json").read_text())["iterations"]
    assert iters >= 6, iters
    out = tmp_path / "cut.cpca"
    progress = tmp_path / "cut.cpca.partial" / "progress.json"
    proc = subprocess.Popen([sys.executable, "-m", "pyclrender.cli.compress", *args, "-o",
                             str(out)], env=env)
    deadline = time.perf_counter() + 2 * whole_s + 30
    killed_after = None
    while time.perf_counter() < deadline and proc.poll() is None:
        try:
            done = json.loads(progress.read_text())["rows"][-1]["iteration"]
        except (OSError, ValueError, KeyError, IndexError):
            done = -1
        if done >= 1:
            proc.send_signal(signal.SIGKILL)
            killed_after = done
            break
        time.sleep(0.002)
    proc.wait(timeout=30)
    assert killed_after is not None and not out.exists(), "the run ended before the kill"
    resumed = subprocess.run([sys.executable, "-m", "pyclrender.cli.compress", *args, "-o",
                              str(out)], env=env, timeout=120, capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert "resuming" in resumed.stderr
    for name in ARRAYS:
        assert (out / f"{name}.npy").read_bytes() == \
            (tmp_path / "whole.cpca" / f"{name}.npy").read_bytes(), name


def test_relight_cli_reads_cpca(prts, tmp_path, capsys):
    out = tmp_path / "g.cpca"
    assert run_compress(prts["glossy"], out, 4, 6) == 0
    capsys.readouterr()
    imgs = {}
    for src in (prts["glossy"], out):
        exr = tmp_path / f"{Path(src).suffix[1:]}.exr"
        assert relight.main([str(src), "--env", "constant:1,1,1", "--width", "24", "--height",
                             "20", "--device", "pocl", "-o", str(exr), "--json"]) == 0
        summary = json.loads(capsys.readouterr().out)
        assert summary["compressed"] == (src == out)
        imgs[src] = read_exr(exr)[0]["surface"]
    a, b = imgs[prts["glossy"]], imgs[out]
    assert a.max() > 0
    err = np.sqrt(np.mean((a - b) ** 2) / np.mean(a ** 2))
    assert err < 0.05, err


def test_bad_input_exits_2_with_a_message(prts, tmp_path, capsys):
    g = prts["glossy"]
    cases = [
        ([str(tmp_path), "-k", "2", "-n", "1", "-o", str(tmp_path / "a.cpca")], "NAME.prt"),
        ([str(tmp_path / "none.prt"), "-k", "2", "-n", "1", "-o", str(tmp_path / "a.cpca")],
         "no meta.json"),
        ([str(g), "-k", "2", "-n", "1", "-o", str(tmp_path / "a.prt")], "NAME.cpca"),
        ([str(g), "-k", "163", "-n", "1", "-o", str(tmp_path / "a.cpca")], "n_clusters=163"),
        ([str(g), "-k", "2", "-n", "81", "-o", str(tmp_path / "a.cpca")], "n_components=81"),
        ([str(g), "-k", "0", "-n", "1", "-o", str(tmp_path / "a.cpca")], "n_clusters=0"),
        ([str(g), "-k", "2", "-n", "1", "--max-iter", "0", "-o", str(tmp_path / "a.cpca")],
         "max_iter=0"),
        ([str(g), "-k", "2", "-n", "1", "--tol", "-1", "-o", str(tmp_path / "a.cpca")], "tol=-1"),
        ([str(g), "-k", "2", "-n", "1", "-o", str(tmp_path / "no" / "a.cpca")], "does not exist"),
    ]
    for argv, needle in cases:
        assert compress.main(argv + ["--device", "pocl"]) == 2, argv
        err = capsys.readouterr().err
        assert "error" in err and needle in err, (argv, err)
        assert "Traceback" not in err
    bad = tmp_path / "bad.cpca"
    assert run_compress(g, bad, 2, 1) == 0
    (bad / "coefficients.npy").unlink()
    assert relight.main([str(bad), "--env", "constant:1,1,1", "--width", "8", "--height", "8",
                         "--device", "pocl", "-o", str(tmp_path / "x.exr")]) == 2
    assert "coefficients.npy is missing" in capsys.readouterr().err
