"""The Python API: a cheap import, the version, and each call resolving or borrowing a device."""
import subprocess
import sys
from importlib import metadata

import numpy as np
import pytest

import pyclrender


def test_import_is_cheap_and_needs_no_opencl():
    code = ("import sys, pyclrender; heavy = {'pyopencl', 'numpy', 'sklearn', 'trimesh'}; "
            "print(sorted(heavy & set(sys.modules)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_version_and_names():
    assert pyclrender.__version__ == metadata.version("pyclrender")
    for name in ("devices", "runtime", "load_scene", "render", "precompute", "compress",
                 "relight", "LPCA", "Runtime"):
        assert name in dir(pyclrender) and callable(getattr(pyclrender, name))
    from pyclrender.compression import LPCA
    assert pyclrender.LPCA is LPCA
    with pytest.raises(AttributeError, match="no attribute 'nothing'"):
        pyclrender.nothing


def test_devices_lists_what_the_cli_lists():
    from pyclrender.device import all_devices
    rows = pyclrender.devices()
    assert [r["name"] for r in rows] == [d.name.strip() for d in all_devices()]
    assert sum(r["default"] for r in rows) <= 1


def test_render_borrows_a_runtime_and_leaves_it_open(rt):
    if rt.oclgrind:
        pytest.skip("a whole render; the path-tracing kernel has its own Oclgrind tests")
    scene = pyclrender.load_scene("cornell-glossy", width=8, height=8)
    a = pyclrender.render(scene, spp=2, device=rt)
    b = pyclrender.render("cornell-glossy", spp=2, width=8, integrator="mc", effort=2,
                          device=rt)
    assert set(a) == set(b) == {"beauty", "direct", "indirect", "glossy_indirect", "normal",
                                "depth"}
    assert a["beauty"].shape == (8, 8, 3) and a["depth"].shape == (8, 8)
    np.testing.assert_array_equal(a["direct"], b["direct"])      # same seed, same path tracer
    assert rt.kernel("rng.cl", "rng_uniform") is not None        # still usable afterwards


def test_bad_device_and_bad_input_are_value_errors(tmp_path):
    with pytest.raises(ValueError, match="device"):
        pyclrender.render("cornell-glossy", spp=1, device=3.5)
    with pytest.raises(ValueError, match="not a built-in scene"):
        pyclrender.render("no-such-scene")
    with pytest.raises(ValueError, match="NAME.prt"):
        pyclrender.precompute("scenes/trefoil.ply", tmp_path / "x.out")
    with pytest.raises(ValueError, match="not to path"):
        pyclrender.render("cornell-glossy", effort=2.0, device="pocl")


def test_precompute_compress_relight(tmp_path):
    from pyclrender.device import all_devices, is_pocl
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("PoCL is not installed")
    import trimesh
    ball = trimesh.creation.icosphere(subdivisions=1)
    with pyclrender.runtime("pocl") as rt:
        prt = pyclrender.precompute((ball.vertices, ball.faces), tmp_path / "b.prt", order=2,
                                    samples=16, device=rt)
        cpca = pyclrender.compress(prt, tmp_path / "b.cpca", 3, 1, classify="brute")
        plain = pyclrender.relight(prt, "constant:1,1,1", width=6, height=6, device=rt)
        packed = pyclrender.relight(tmp_path / "b.cpca", "constant:1,1,1", width=6, height=6,
                                    device=rt)
    assert prt.transfer.shape == (42, 4) and cpca.labels.shape == (42,)
    assert plain["beauty"].shape == packed["beauty"].shape == (6, 6, 3)
    hit = plain["alpha"][..., 0] > 0
    assert hit.any()
    # three clusters of a 1-D subspace: close to the full transfer, not equal
    assert np.abs(packed["surface"][hit] - plain["surface"][hit]).max() < \
        0.2 * plain["surface"][hit].max()
