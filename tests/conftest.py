"""Every test that takes ``rt`` runs once per OpenCL device present (PyOpenCL's habit).

``PYCLRENDER_TEST_DEVICES`` narrows the set (comma-separated substrings of what ``--device``
matches: device or platform name, ``pocl``, the type, e.g. ``pocl`` or ``oclgrind``).
On Oclgrind any diagnostic it logs during a test (invalid access, data race, uninitialised value)
fails that test at teardown. pytest's header names the devices and the seed of the randomised
tests (``PYCLRENDER_TEST_SEED``, default 42). ``-m "not slow"`` is the fast lane: it leaves out
the tests marked ``slow`` (whole-pipeline runs and long statistics).
"""
import os

import numpy as np
import pytest

from pyclrender.device import NoOpenCLError, Runtime, all_devices, is_oclgrind, is_pocl, labels

_RUNTIMES = {}
SEED = int(os.environ.get("PYCLRENDER_TEST_SEED", "42"))


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: a long test left out of the fast lane "
                                       '(pytest -m "not slow")')


def pytest_report_header(config):
    devices = present_devices()
    names = ", ".join(f"{device_id(d)} = {d.name.strip()} ({d.platform.name.strip()})"
                      for d in devices) or 'none found (pip install "pyclrender[pocl]")'
    narrowed = os.environ.get("PYCLRENDER_TEST_DEVICES")
    return [f"pyclrender devices: {names}" + (f" [PYCLRENDER_TEST_DEVICES={narrowed}]"
                                              if narrowed else ""),
            f"pyclrender seed: {SEED} (PYCLRENDER_TEST_SEED)"]


def present_devices():
    try:
        devices = all_devices()
    except NoOpenCLError:
        return []
    wanted = [w.strip().lower() for w in os.environ.get("PYCLRENDER_TEST_DEVICES", "").split(",")
              if w.strip()]
    if wanted:
        devices = [d for d in devices if any(w in labels(d) for w in wanted)]
    return devices


def device_id(d) -> str:
    if is_oclgrind(d):
        return "oclgrind"
    if is_pocl(d):
        return "pocl"
    return "".join(c if c.isalnum() else "-" for c in d.name.strip().lower())[:24]


def pytest_generate_tests(metafunc):
    if "rt" in metafunc.fixturenames:
        devices = present_devices()
        if devices:
            metafunc.parametrize("rt", devices, ids=[device_id(d) for d in devices],
                                 indirect=True)
        else:
            metafunc.parametrize("rt", [pytest.param(None, marks=pytest.mark.skip(
                reason='no OpenCL device found: pip install "pyclrender[pocl]"'))], indirect=True)


@pytest.fixture
def rt(request):
    device = request.param
    key = device.int_ptr
    runtime = _RUNTIMES.get(key)
    if runtime is None:
        runtime = _RUNTIMES[key] = Runtime(device)
    runtime.oclgrind_report()  # discard anything an earlier test left
    yield runtime
    report = runtime.oclgrind_report()
    if report:
        pytest.fail("Oclgrind reported:\n" + report[:4000], pytrace=False)


@pytest.fixture
def rng():
    """A seeded numpy generator; PYCLRENDER_TEST_SEED sweeps seeds."""
    return np.random.default_rng(SEED)
