"""Packaging: every package folder ships, kernels and data files inside the installed package."""
import configparser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _declared():
    cfg = configparser.ConfigParser()
    cfg.read(ROOT / "setup.cfg")
    return set(cfg["options"]["packages"].split())


def test_every_package_folder_is_declared_in_setup_cfg():
    if not (ROOT / "setup.cfg").is_file():
        pytest.skip("not run from a source tree")
    found = {".".join(p.parent.relative_to(ROOT).parts)
             for p in (ROOT / "pyclrender").rglob("__init__.py")}
    found |= {"pyclrender.kernels", "pyclrender.compression", "pyclrender.scenes"}
    missing = found - _declared()
    assert not missing, f"add to [options] packages in setup.cfg: {sorted(missing)}"


def test_installed_kernels_match_the_source_tree():
    from pyclrender.device import kernel_dir
    src = {p.name for p in (ROOT / "kernels").glob("*") if p.suffix in (".cl", ".h")}
    installed = {p.name for p in kernel_dir().glob("*") if p.suffix in (".cl", ".h")}
    assert src <= installed, f"not installed: {sorted(src - installed)}"
