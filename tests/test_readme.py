"""The README's examples run as written, from the project root, without ../shared: the Python
example, and every command block but the install lines (which .ci/run exercises)."""
import os
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from pyclrender.device import all_devices, is_pocl

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
INSTALL = ("python3 -m venv", ". .venv/bin/activate", "pip install")


def fenced_blocks(language: str) -> list:
    """(index of the line before it, text) of every ```language block in the README."""
    lines = README.read_text().splitlines()
    blocks, inside, start = [], None, 0
    for i, line in enumerate(lines):
        if inside is None and line.strip() == f"```{language}":
            inside, start = [], i
        elif inside is not None and line.strip() == "```":
            blocks.append((lines[start - 1] if start else "", "\n".join(inside)))
            inside = None
        elif inside is not None:
            inside.append(line)
    return blocks


def commands(block: str) -> list:
    """The block's commands, with the install steps of ``a && b && c`` chains left out."""
    out = []
    for line in block.splitlines():
        for part in (p.strip() for p in line.split("&&")):
            if part and not part.startswith(INSTALL) and not part.startswith("#"):
                out.append(part)
    return out


def project_copy(tmp_path: Path) -> Path:
    """A work folder that looks like the project root: outputs land here, not in the checkout."""
    (tmp_path / "scenes").symlink_to(ROOT / "scenes")
    return tmp_path


def env_for_examples() -> dict:
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    return env


@pytest.fixture(autouse=True)
def _need_pocl():
    if not any(is_pocl(d) for d in all_devices()):
        pytest.skip("PoCL is not installed")


def test_readme_has_the_examples():
    python = fenced_blocks("python")
    assert len(python) == 1 and "readme: python example" in python[0][0]
    bash = [c for _, b in fenced_blocks("bash") for c in commands(b)]
    assert any(c.startswith("pyclrender precompute scenes/") for c in bash)
    assert not any("../shared" in b for _, b in fenced_blocks("bash") + python)


def test_readme_python_example_runs(tmp_path):
    (_, code), = fenced_blocks("python")
    work = project_copy(tmp_path)
    r = subprocess.run([sys.executable, "-c", code], cwd=work, env=env_for_examples(),
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "relit image (96, 96, 3)" in r.stdout and "'beauty': (48, 48, 3)" in r.stdout
    assert (work / "trefoil-py.prt" / "meta.json").is_file()


@pytest.mark.slow
def test_readme_command_blocks_run(tmp_path):
    work = project_copy(tmp_path)
    cmds = [c for _, b in fenced_blocks("bash") for c in commands(b) if c != "pytest"]
    assert cmds
    for cmd in cmds:
        argv = shlex.split(cmd)
        assert argv[0] == "pyclrender", cmd
        r = subprocess.run(argv, cwd=work, env=env_for_examples(), capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, f"{cmd}\n{r.stdout}{r.stderr}"
    outputs = [a for c in cmds for a in re.findall(r"-o (\S+)", c)]
    assert outputs and all((work / o).exists() for o in outputs)
