"""Device layer: choice of device, program building and its errors, Oclgrind diagnostics."""
import os
import subprocess
import sys

import pyopencl as cl
import pytest

import pyclrender.device as device
from pyclrender.device import (DeviceChoiceError, KernelBuildError, Runtime, all_devices,
                               build_source, choose_device, describe, is_oclgrind, is_pocl)


def _find(pred, what):
    found = [d for d in all_devices() if pred(d)]
    if not found:
        pytest.skip(f"{what} is not installed (pip install 'pyclrender[pocl,test]')")
    return found[0]


def test_default_device_is_never_oclgrind(monkeypatch):
    monkeypatch.delenv("PYOPENCL_CTX", raising=False)
    _find(is_pocl, "PoCL")
    assert not is_oclgrind(choose_device(None))


def test_choose_by_index_and_by_name():
    devices = all_devices()
    for i, d in enumerate(devices):
        assert choose_device(str(i)) == d
    assert is_oclgrind(choose_device("oclgrind")) or not any(map(is_oclgrind, devices))
    pocl = _find(is_pocl, "PoCL")
    assert choose_device("POCL") == pocl


def test_pyopencl_ctx_is_honoured(monkeypatch):
    pocl = _find(is_pocl, "PoCL")
    platforms = cl.get_platforms()
    index = next(i for i, p in enumerate(platforms) if p == pocl.platform)
    monkeypatch.setenv("PYOPENCL_CTX", f"{index}:0")
    assert choose_device(None) == pocl
    monkeypatch.setenv("PYOPENCL_CTX", "no-such-platform")
    with pytest.raises(DeviceChoiceError, match="PYOPENCL_CTX"):
        choose_device(None)


def test_unknown_device_lists_what_is_present():
    with pytest.raises(DeviceChoiceError, match="matches no device; present: 0:"):
        choose_device("no-such-device-anywhere")
    with pytest.raises(DeviceChoiceError, match="only"):
        choose_device("999")


def test_describe_has_the_documented_keys():
    keys = {"platform", "name", "type", "compute_units", "global_mem_bytes", "local_mem_bytes",
            "max_alloc_bytes", "fp64", "version"}
    for d in all_devices():
        info = describe(d)
        assert keys <= set(info)
        assert info["global_mem_bytes"] > 0 and info["compute_units"] >= 1


def test_build_error_names_file_and_line(rt, tmp_path, monkeypatch):
    (tmp_path / "broken.cl").write_text("__kernel void k(__global float *a)\n{\n  a[0] = nope;\n}\n")
    monkeypatch.setattr(device, "kernel_dir", lambda: tmp_path)
    with pytest.raises(KernelBuildError) as info:
        device.build_program(rt.ctx, rt.device, "broken.cl")
    msg = str(info.value)
    assert "kernels/broken.cl" in msg
    assert "broken.cl:3" in msg, msg


def test_kernels_are_built_once_and_reused(rt):
    assert rt.kernel("rng.cl", "philox_raw") is rt.kernel("rng.cl", "philox_raw")


def test_oclgrind_reports_an_invalid_write():
    d = _find(is_oclgrind, "Oclgrind")
    rt = Runtime(d)
    try:
        prg = build_source(rt.ctx, d, "__kernel void k(__global float *a)"
                           "{ a[get_global_id(0) + 1] = 1.0f; }", "out-of-bounds probe")
        buf = cl.Buffer(rt.ctx, cl.mem_flags.READ_WRITE, 16)
        prg.k(rt.queue, (4,), None, buf)
        report = rt.oclgrind_report()
        assert "Invalid write" in report
        assert rt.oclgrind_report() == ""  # each report is returned once
    finally:
        rt.close()


@pytest.mark.slow
def test_no_platform_gives_one_clear_message_and_exit_2(tmp_path):
    env = dict(os.environ, OCL_ICD_VENDORS=str(tmp_path / "no-vendors"))
    env.pop("OCL_ICD_FILENAMES", None)
    env.pop("PYOPENCL_CTX", None)
    p = subprocess.run([sys.executable, "-m", "pyclrender", "devices"], env=env,
                       capture_output=True, text=True, cwd=tmp_path)
    if p.returncode == 0:
        pytest.skip("an OpenCL platform is registered outside OCL_ICD_VENDORS on this machine")
    assert p.returncode == 2, p.stderr
    assert 'pip install "pyclrender[pocl]"' in p.stderr
    assert "Traceback" not in p.stderr
