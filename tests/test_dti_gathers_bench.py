"""``python -m pyclrender.benchmarks.dti_gathers``: the dense tensor's distance to the path tracer
taken apart; a tiny setting on PoCL."""
import csv

import pytest

from pyclrender.benchmarks.dti_gathers import main
from pyclrender.device import all_devices, is_pocl


@pytest.fixture(scope="module")
def pocl():
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("the dti_gathers bench runs on PoCL, which is not installed")


def test_dti_gathers_table_and_its_decomposition(pocl, tmp_path):
    out = tmp_path / "out"
    base = ["--out", str(out), "--width", "16", "--height", "9", "--gathers", "48",
            "--frames", "0", "--spp", "8", "--device", "pocl"]
    assert main(base + ["--seeds", "0", "1"]) == 0
    rows = list(csv.DictReader(open(out / "dti_gathers.csv")))
    assert [int(r["seed"]) for r in rows] == [0, 1]
    for r in rows:
        shares = [float(r[f"share_{k}"]) for k in ("edge", "contact", "glossy", "light")]
        assert all(0.0 <= s <= 1.0 for s in shares)
        assert float(r["relrmse_path"]) > 0 and float(r["variance_part"]) > 0
        assert float(r["bias_part"]) ** 2 + float(r["variance_part"]) ** 2 == \
            pytest.approx(float(r["relrmse_path"]) ** 2, rel=1e-4) or float(r["bias_part"]) == 0
    assert (out / "cache").is_dir()                 # the path tracer's references, reused:
    assert main(base + ["--seeds", "0", "0"]) == 0  # one gather set twice: no variance part
    rows = list(csv.DictReader(open(out / "dti_gathers.csv")))
    assert float(rows[0]["variance_part"]) == 0.0
    assert float(rows[0]["bias_part"]) == pytest.approx(float(rows[0]["relrmse_path"]))
