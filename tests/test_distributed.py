"""Scale-out on Dask (pyclrender.distributed) with a LocalCluster of 2 worker processes.

Oracles: the single-process run (the same bytes for precompute and compress, also after a worker
is killed by its pid in the middle of a run, and after the driver is interrupted and resumed), and
the error cases (no Dask, an unreachable scheduler, a worker without the device) giving exit code
2 within seconds. One cluster serves the module (starting one costs seconds).
"""
import os
import signal
import sys
import time

import numpy as np
import pytest
import trimesh

from pyclrender import api
from pyclrender.cli import compress
from pyclrender.device import all_devices, get_runtime, is_pocl
from pyclrender.prt.compressed import compress_to_folder
from pyclrender.prt.mesh import prt_mesh
from pyclrender.prt.spec import TransferSpec
from pyclrender.prt.storage import load_transfer, partial_path, precompute_to_folder

distributed = pytest.importorskip("distributed", reason="needs the dask extra: "
                                                        'pip install "pyclrender[dask]"')
from pyclrender.distributed import DistributedError, attach, connect  # noqa: E402
from pyclrender.distributed.lpca import DaskEngine  # noqa: E402
from pyclrender.distributed.prt import DaskBlockExecutor  # noqa: E402

CPCA = ("labels", "means", "components", "coefficients")
# glossy with a bounce: three passes, the last reading both earlier ones (scattered per pass)
SPEC = TransferSpec(kind="glossy", order=3, samples=64, bounces=1, material="phong:10",
                    albedo=0.3, specular=0.7, seed=5)


@pytest.fixture(scope="module")
def pocl():
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("the distributed tests run on PoCL, which is not installed")
    return "pocl"


@pytest.fixture(scope="module")
def cluster(pocl):
    with connect(workers=2, device=pocl) as c:
        yield c


@pytest.fixture(scope="module")
def mesh():
    """A bumpy sphere over a slab: occlusion and interreflection, 1,300 vertices."""
    s = trimesh.creation.icosphere(3)
    v = s.vertices * (1.0 + 0.4 * np.maximum(s.vertices[:, 1:2], 0.0) ** 4)
    b = trimesh.creation.box((3, 0.2, 3))
    b.apply_translation((0, -1.3, 0))
    m = trimesh.util.concatenate([trimesh.Trimesh(v, s.faces), b])
    return prt_mesh(m.vertices, m.faces)


@pytest.fixture(scope="module")
def plain(pocl, mesh, tmp_path_factory):
    """The single-process .prt and .cpca every distributed run must equal."""
    base = tmp_path_factory.mktemp("plain")
    rt = get_runtime(pocl)
    try:
        prt = precompute_to_folder(rt, mesh, SPEC, base / "p.prt")
        cpca = compress_to_folder(load_transfer(prt), base / "p.cpca", 6, 3, max_iter=6, tol=0.0,
                                  seed=3, rt=rt)
    finally:
        rt.close()
    return prt, cpca


def same_bytes(a, b, names):
    for name in names:
        assert (a / f"{name}.npy").read_bytes() == (b / f"{name}.npy").read_bytes(), name


def worker_pids(cluster) -> list:
    return sorted(cluster.client.run(os.getpid).values())


def test_precompute_and_compress_on_two_workers_write_the_single_process_bytes(
        cluster, plain, mesh, tmp_path):
    assert cluster.n_workers == 2
    prt = api.precompute(mesh, tmp_path / "d.prt", type="glossy", order=3, samples=64,
                         bounces=1, material="phong:10", albedo=0.3, specular=0.7, seed=5,
                         device="pocl", client=cluster.client)
    same_bytes(plain[0], prt.path, ("transfer", "vertices", "triangles", "normals"))
    assert "Dask workers" in prt.meta["device"]
    c = api.compress(plain[0], tmp_path / "d.cpca", 6, 3, max_iter=6, tol=0.0, seed=3,
                     device="pocl", client=cluster.client)
    same_bytes(plain[1], c.path, CPCA)
    assert c.meta["iterations"] == 6 and "Dask workers" in c.meta["device"]


def test_a_worker_killed_mid_run_changes_no_byte(cluster, plain, mesh, tmp_path):
    """SIGKILL to a worker's process after the first finished block (precompute) and after the
    first iteration (compress): its tasks run elsewhere, the nanny starts a new worker."""
    killed = []

    def kill_one(done, total, rate):
        if done and not killed:
            pid = worker_pids(cluster)[0]
            os.kill(pid, signal.SIGKILL)
            killed.append(pid)
    ex = DaskBlockExecutor(cluster, progress=kill_one)
    ex.progress.every = 0.0
    prt = precompute_to_folder(None, mesh, SPEC, tmp_path / "k.prt", executor=ex)
    assert killed
    same_bytes(plain[0], prt, ("transfer",))

    data = load_transfer(plain[0])
    killed.clear()
    engine = DaskEngine(cluster, data.path / "transfer.npy", len(data.transfer),
                        int(np.prod(data.transfer.shape[1:])))

    def kill_after_first(state, row):
        if state.iteration == 1:
            kill_one(1, 1, 0.0)
    out = compress_to_folder(data, tmp_path / "k.cpca", 6, 3, max_iter=6, tol=0.0, seed=3,
                             on_iteration=kill_after_first, engine=engine)
    assert killed
    same_bytes(plain[1], out, CPCA)
    cluster.client.wait_for_workers(2, timeout=30)      # the nanny's new worker, for what follows


def test_an_interrupted_driver_resumes_from_its_checkpoint(cluster, plain, mesh, tmp_path):
    out = tmp_path / "r.prt"
    calls = []

    def interrupt(done, total):
        calls.append(done)
        if len(calls) == 4:               # a few blocks into the first pass
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        precompute_to_folder(None, mesh, SPEC, out, progress=interrupt,
                             executor=DaskBlockExecutor(cluster))
    assert partial_path(out).is_dir() and not out.exists()
    logs = []
    precompute_to_folder(None, mesh, SPEC, out, executor=DaskBlockExecutor(cluster),
                         log=logs.append)
    assert logs and logs[0].startswith("resuming")
    same_bytes(plain[0], out, ("transfer",))


def test_a_worker_without_the_device_is_refused_by_name(cluster):
    with pytest.raises(DistributedError, match="cannot open its OpenCL device.*no-such-device"):
        attach(cluster.client, "no-such-device")
    assert attach(cluster.client, "pocl").n_workers == 2          # and the cluster recovers


def test_cli_workers_and_errors(cluster, plain, tmp_path, monkeypatch, capsys):
    """--workers 1 through the CLI equals the plain bytes; an unreachable scheduler and a
    missing extra are exit 2 within seconds, naming the address and the extra."""
    out = tmp_path / "w1.cpca"
    assert compress.main([str(plain[0]), "-k", "6", "-n", "3", "--max-iter", "6", "--tol", "0",
                          "--seed", "3", "-o", str(out), "--workers", "1", "--device", "pocl"]
                         ) == 0
    same_bytes(plain[1], out, CPCA)
    assert "dask: 1 worker on" in capsys.readouterr().err

    t0 = time.perf_counter()
    rc = compress.main([str(plain[0]), "-k", "6", "-n", "3", "-o", str(tmp_path / "s.cpca"),
                        "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "tcp://127.0.0.1:9" in err and "cannot reach" in err
    assert time.perf_counter() - t0 < 10
    assert not (tmp_path / "s.cpca.partial").exists()

    monkeypatch.setitem(sys.modules, "distributed", None)      # as if the extra were missing
    rc = compress.main([str(plain[0]), "-k", "6", "-n", "3", "-o", str(tmp_path / "n.cpca"),
                        "--workers", "2"])
    assert rc == 2 and 'pip install "pyclrender[dask]"' in capsys.readouterr().err


def test_bench_scale_rows_and_bad_options(capsys):
    """speedup = seconds(1 worker) / seconds(N); overhead = (N seconds - plain) / plain."""
    from pyclrender.benchmarks.scale import COLUMNS, _rows
    from pyclrender.cli import main

    rows = _rows("lpca", {"seconds": 10.0}, {1: {"seconds": 11.0}, 2: {"seconds": 5.5}})
    assert [r["workers"] for r in rows] == [0, 1, 2]
    assert set().union(*rows) <= set(COLUMNS)
    assert rows[1]["speedup"] == 1.0 and rows[2]["speedup"] == 2.0
    assert rows[1]["overhead_fraction"] == pytest.approx(0.1)
    assert rows[2]["overhead_fraction"] == pytest.approx(0.1)
    assert main(["bench", "scale", "--workers", "2"]) == 2
    assert "including 1" in capsys.readouterr().err


def test_animation_tensor_on_two_workers_writes_the_single_process_arrays(cluster, pocl,
                                                                          tmp_path, monkeypatch):
    """precompute-animation's explored rows in blocks of frames x rows on 2 workers: every array
    of the NAME.dti equals the plain run's (.npy byte for byte; .npz member by member, since a
    zip member carries its write time)."""
    from pyclrender.animation.precompute import Settings, precompute_animation
    from pyclrender.distributed import dti
    from pyclrender.distributed.dti import DaskTensorExecutor, frame_blocks
    from pyclrender.scene import load_scene

    monkeypatch.setattr(dti, "MIN_BLOCK_ROWS", 5)       # many uneven blocks on a tiny frame

    scene = load_scene("cornell-animated")
    settings = dict(frames=[0, 13], width=20, height=12, gathers=64, explore=0.3, seed=4)
    rt = get_runtime(pocl)
    try:
        a = precompute_animation(rt, scene, tmp_path / "a.dti", Settings(**settings))
        seen = []
        ex = DaskTensorExecutor(cluster, lambda done, total, rate: seen.append((done, total)))
        b = precompute_animation(rt, scene, tmp_path / "b.dti", Settings(**settings),
                                 executor=ex)
    finally:
        rt.close()
    # the explore step's two waves, each farmed out in blocks
    wave1 = {t: a.load(f"wave1plan_{t:05d}.npy") for t in settings["frames"]}
    wave2 = {t: np.setdiff1d(a.load(f"plan_{t:05d}.npy"), wave1[t]).astype(np.int32)
             for t in settings["frames"]}
    n1, n2 = (len(frame_blocks(p, settings["frames"], cluster.n_workers)) for p in (wave1, wave2))
    assert min(n1, n2) >= 3 * len(settings["frames"])   # several blocks of rows a frame
    assert (n1, n1) in seen and seen[-1] == (n1 + n2, n1 + n2)      # counted over the run
    assert a.meta["summary"]["rays"] == b.meta["summary"]["rays"]
    names = sorted(p.name for p in a.path.iterdir() if p.suffix in (".npy", ".npz"))
    assert names == sorted(p.name for p in b.path.iterdir() if p.suffix in (".npy", ".npz"))
    assert any(n.startswith("explored_") for n in names)
    for name in names:
        if name.endswith(".npy"):
            assert (a.path / name).read_bytes() == (b.path / name).read_bytes(), name
        else:
            za, zb = a.load_npz(name), b.load_npz(name)
            assert sorted(za) == sorted(zb), name
            for k in za:
                assert za[k].dtype == zb[k].dtype and np.array_equal(za[k], zb[k]), (name, k)


def test_cli_precompute_animation_with_workers(cluster, tmp_path, capsys):
    """--workers on precompute-animation gives the plain run's explored rows; a bad count is
    exit 2 with no folder written."""
    from pyclrender.cli import main

    args = ["precompute-animation", "cornell-animated", "--frames", "0:0", "--width", "16",
            "--height", "9", "--gathers", "32", "--explore", "0.2", "--device", "pocl",
            "--quiet"]
    assert main(args + ["-o", str(tmp_path / "p.dti")]) == 0
    assert main(args + ["-o", str(tmp_path / "w.dti"), "--workers", "1"]) == 0
    assert "dask: 1 worker on" in capsys.readouterr().err
    za = np.load(tmp_path / "p.dti" / "explored_00000.npz")
    zb = np.load(tmp_path / "w.dti" / "explored_00000.npz")
    for k in za:
        assert np.array_equal(za[k], zb[k]), k
    for name in ("coef_00000.npy", "labels_00000.npy"):
        assert (tmp_path / "p.dti" / name).read_bytes() == (tmp_path / "w.dti" / name).read_bytes()
    assert main(args + ["-o", str(tmp_path / "x.dti"), "--workers", "0"]) == 2
    assert not (tmp_path / "x.dti").exists()
