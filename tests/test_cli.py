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
