"""NAME.prt folders: round trip, checks on load, the disk budget, and interrupt-and-resume giving
bit-identical results (in process, and a real subprocess stopped by SIGINT and SIGKILL)."""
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

from pyclrender.device import all_devices, is_pocl
from pyclrender.prt.mesh import prt_mesh
from pyclrender.prt.spec import TransferSpec
from pyclrender.prt.storage import (TransferFileError, load_transfer, partial_path,
                                    precompute_to_folder)
from pyclrender.prt.transfer import TransferTooLarge, precompute_transfer


def scene(subdiv=0):
    s = trimesh.creation.icosphere(subdiv)
    b = trimesh.creation.box((3, 0.2, 3))
    b.apply_translation((0, -1.2, 0))
    return trimesh.util.concatenate([s, b])


SPEC = TransferSpec(kind="glossy", material="ward:0.1", order=2, samples=16, bounces=1, seed=4)


@pytest.mark.slow
def test_round_trip_keeps_meta_and_bits(rt, tmp_path):
    mesh = prt_mesh(scene().vertices, scene().faces, source="scene")
    path = precompute_to_folder(rt, mesh, SPEC, tmp_path / "s.prt", batch_vertices=7)
    data = load_transfer(path, mesh=mesh)
    assert isinstance(data.transfer, np.memmap)
    assert np.array_equal(data.transfer, precompute_transfer(rt, mesh, SPEC, batch_vertices=20))
    m = data.meta
    assert (m["type"], m["order"], m["material"], m["samples"], m["bounces"], m["seed"]) == \
        ("glossy", 2, "ward:0.1", SPEC.n_dirs, 1, 4)
    assert m["n_vertices"] == mesh.n_vertices and m["mesh_hash"] == mesh.digest()
    assert m["device"] == rt.name and m["timings"]["seconds_this_run"] > 0
    assert data.spec == SPEC
    assert np.array_equal(data.mesh.normals, mesh.normals)
    assert sorted(p.name for p in path.iterdir()) == [
        "meta.json", "normals.npy", "transfer.npy", "triangles.npy", "vertices.npy"]
    assert not partial_path(path).exists()


def test_load_refuses_another_mesh_and_bad_folders(rt, tmp_path):
    m = scene()
    mesh = prt_mesh(m.vertices, m.faces)
    spec = TransferSpec(order=2, samples=8)
    path = precompute_to_folder(rt, mesh, spec, tmp_path / "s.prt")
    moved = prt_mesh(m.vertices + 0.01, m.faces, source="moved.ply")
    with pytest.raises(TransferFileError, match="computed for another mesh.*moved.ply"):
        load_transfer(path, mesh=moved)
    np.save(path / "transfer.npy", np.zeros((3, 4), np.float32))
    with pytest.raises(TransferFileError, match="meta.json says"):
        load_transfer(path)
    (path / "meta.json").unlink()
    with pytest.raises(TransferFileError, match="no meta.json"):
        load_transfer(path)


def test_disk_budget_is_checked_first(rt, tmp_path):
    m = scene()
    with pytest.raises(TransferTooLarge, match="the disk"):
        precompute_to_folder(rt, prt_mesh(m.vertices, m.faces), SPEC, tmp_path / "s.prt",
                             disk_budget=100)
    assert not any(tmp_path.iterdir())


class Stop(Exception):
    pass


@pytest.mark.slow
def test_resume_after_interruption_is_bit_identical(rt, tmp_path):
    m = scene()
    mesh = prt_mesh(m.vertices, m.faces)
    whole = precompute_to_folder(rt, mesh, SPEC, tmp_path / "whole.prt", batch_vertices=5)
    out = tmp_path / "cut.prt"
    seen = []

    def stop_after_three(done, total):
        seen.append(done)
        if len(seen) == 4:
            raise Stop
    with pytest.raises(Stop):
        precompute_to_folder(rt, mesh, SPEC, out, batch_vertices=5, progress=stop_after_three)
    progress = json.loads((partial_path(out) / "progress.json").read_text())
    assert progress == {"d0": 15}
    logs = []
    precompute_to_folder(rt, mesh, SPEC, out, batch_vertices=3, log=logs.append)
    assert logs and logs[0].startswith("resuming")
    assert (out / "transfer.npy").read_bytes() == (whole / "transfer.npy").read_bytes()


def pocl_or_skip():
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("the subprocess test runs on PoCL, which is not installed")


def start(args, cwd):
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1]))
    return subprocess.Popen([sys.executable, "-m", "pyclrender.cli.precompute"] + args, cwd=cwd,
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def wait_for_batches(proc, progress: Path, name: str, at_least: int, timeout: float = 60.0):
    t0 = time.time()
    while time.time() - t0 < timeout:
        if proc.poll() is not None:
            pytest.fail(f"precompute ended (rc {proc.returncode}) before it could be stopped: "
                        f"{proc.stderr.read()}")
        try:
            done = json.loads(progress.read_text()).get(name, 0)
        except (OSError, ValueError):
            done = 0
        if done >= at_least:
            return done
        time.sleep(0.01)
    pytest.fail(f"no progress in {timeout} s")


@pytest.mark.slow
def test_killed_subprocess_resumes_bit_identical(tmp_path):
    """SIGINT (Ctrl-C) in the first pass, SIGKILL in the second, then a run to the end: the
    bytes equal an uninterrupted run's."""
    pocl_or_skip()
    s = trimesh.creation.icosphere(4)
    b = trimesh.creation.box((3, 0.2, 3))
    b.apply_translation((0, -1.2, 0))
    trimesh.util.concatenate([s, b]).export(tmp_path / "m.ply")
    args = ["m.ply", "--type", "glossy", "--order", "4", "--samples", "512", "--bounces", "1",
            "--batch-vertices", "64", "--device", "pocl", "--quiet", "--seed", "7"]
    progress = tmp_path / "cut.prt.partial" / "progress.json"
    p = start(args + ["-o", "cut.prt"], tmp_path)
    wait_for_batches(p, progress, "d0", 128)
    p.send_signal(signal.SIGINT)
    assert p.wait(60) == 130
    first = json.loads(progress.read_text())
    assert 128 <= first["d0"] < 2570 and "transfer" not in first
    p = start(args + ["-o", "cut.prt"], tmp_path)
    wait_for_batches(p, progress, "transfer", 192)
    p.kill()
    p.wait(60)
    second = json.loads(progress.read_text())
    assert second["d0"] == 2570 and 192 <= second["transfer"] < 2570
    p = start(args + ["-o", "cut.prt"], tmp_path)
    out, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert "resuming" in err
    p = start(args + ["-o", "whole.prt"], tmp_path)
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    cut, whole = tmp_path / "cut.prt", tmp_path / "whole.prt"
    assert (cut / "transfer.npy").read_bytes() == (whole / "transfer.npy").read_bytes()
    assert not partial_path(cut).exists()
