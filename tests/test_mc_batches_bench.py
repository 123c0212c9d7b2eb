"""``python -m pyclrender.benchmarks.mc_batches``: MC in one lattice against two batches; a tiny
setting on PoCL."""
import numpy as np
import pytest

from pyclrender.benchmarks.mc_batches import main, run
from pyclrender.device import Runtime, all_devices, is_pocl


@pytest.fixture(scope="module")
def pocl_rt():
    pocl = [d for d in all_devices() if is_pocl(d)]
    if not pocl:
        pytest.skip("the mc_batches bench runs on PoCL, which is not installed")
    return Runtime(pocl[0])


def test_variances_per_material_fall_with_the_rays(pocl_rt):
    few = run(pocl_rt, "gloss-ladder", 48, 2, 6, 4)
    many = run(pocl_rt, "gloss-ladder", 48, 8, 24, 4)
    assert set(few) == set(many) and "all" in few and "phong-10" in few
    for v in few.values():
        assert all(np.isfinite(x) and x > 0 for x in v)
    # four times the rays: about a quarter of the variance (or less, with the lattice)
    assert many["all"][0] < 0.5 * few["all"][0] and many["all"][1] < 0.5 * few["all"][1]


def test_bad_settings_are_refused(pocl_rt, capsys):
    with pytest.raises(ValueError, match="n0"):
        run(pocl_rt, "gloss-ladder", 16, 8, 8, 2)
    with pytest.raises(ValueError, match="2 seeds"):
        run(pocl_rt, "gloss-ladder", 16, 2, 8, 1)
    assert main(["--width", "16", "--n0", "2", "--n", "4", "--seeds", "2",
                 "--device", "pocl"]) == 0
    assert "two / one" in capsys.readouterr().out
