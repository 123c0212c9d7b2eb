"""``render --integrator mc|shrc|sdrc``: the glossy term by a method, everything else by the path
tracer, composed by the one function ``bench glossy`` uses (``pyclrender.glossy.compose``)."""
import json

import numpy as np
import pytest

from pyclrender.cli import main
from pyclrender.glossy.compose import (DEFAULT_EFFORT, check_integrator, render_with,
                                       with_glossy)
from pyclrender.glossy.methods import REGISTRY
from pyclrender.imageio import read_exr
from pyclrender.scene import load_scene


def test_with_glossy_swaps_the_term_in_beauty_and_indirect_only():
    rng = np.random.default_rng(0)
    layers = {k: rng.random((3, 4, 3), dtype=np.float32) for k in
              ("beauty", "direct", "indirect", "glossy_indirect", "normal")}
    new = rng.random((3, 4, 3), dtype=np.float32)
    out = with_glossy(layers, layers["glossy_indirect"], new)
    for k in ("beauty", "indirect"):
        np.testing.assert_allclose(out[k], layers[k] - layers["glossy_indirect"] + new, rtol=1e-6)
        assert out[k].dtype == np.float32
    np.testing.assert_array_equal(out["glossy_indirect"], new)
    for k in ("direct", "normal"):
        assert out[k] is layers[k]
    # with its own term handed back, the buffers come back unchanged (to float rounding)
    back = with_glossy(out, new, layers["glossy_indirect"])
    np.testing.assert_allclose(back["beauty"], layers["beauty"], atol=1e-6)


@pytest.mark.parametrize("method", ["mc", "shrc", "sdrc"])
def test_render_with_a_method_keeps_the_path_traced_rest(rt, method):
    if rt.oclgrind:
        pytest.skip("an integration of whole renders; each kernel has its own Oclgrind test")
    scene = load_scene("cornell-glossy").with_resolution(24, 24)
    path = render_with(rt, scene, "path", spp=32, seed=5)
    res = render_with(rt, scene, method, spp=32, seed=5, effort=16)
    p, m = path.layers, res.layers
    for k in ("direct", "normal", "depth"):
        np.testing.assert_array_equal(m[k], p[k])           # the path tracer's own buffers
    rest_p, rest_m = p["beauty"] - p["glossy_indirect"], m["beauty"] - m["glossy_indirect"]
    np.testing.assert_allclose(rest_m, rest_p, atol=1e-6)  # everything but the glossy term
    assert not np.array_equal(m["glossy_indirect"], p["glossy_indirect"])
    assert np.isfinite(m["beauty"]).all() and (m["glossy_indirect"] >= 0).all()
    # the same term, estimated another way: means agree (pixel centres against pixel averages)
    assert m["glossy_indirect"].mean() == pytest.approx(p["glossy_indirect"].mean(), rel=0.15)
    assert res.metadata["integrator"] == method and res.metadata["effort"] == 16
    assert res.metadata["parameters"] and res.rays > path.rays


def test_integrator_checks():
    assert check_integrator("path") is None
    assert check_integrator("mc") == DEFAULT_EFFORT
    for bad, message in ((("path", 4.0), "not to path"), (("bdpt",), "unknown integrator"),
                         (("mc", 0.0), "effort"), (("mc", None, 3), "depth")):
        with pytest.raises(ValueError, match=message):
            check_integrator(*bad)
    assert {"mc", "shrc", "sdrc"} <= set(REGISTRY)


def test_cli_render_sdrc_writes_its_parameters(tmp_path, capsys):
    out = tmp_path / "s.exr"
    assert main(["render", "cornell-glossy", "--integrator", "sdrc", "--effort", "2", "--spp",
                 "2", "--width", "16", "--device", "pocl", "-o", str(out), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["integrator"] == "sdrc" and summary["effort"] == 2.0
    layers, meta = read_exr(out)
    assert meta["integrator"] == "sdrc" and meta["effort"] == "2"
    params = json.loads(meta["parameters"])
    assert params == summary["parameters"] and params
    for k, v in params.items():
        assert f"param.{k}" in meta
        if isinstance(v, (int, str)):
            assert meta[f"param.{k}"] == str(v)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.exr", "s.png"]


@pytest.mark.parametrize("argv, message", [
    (["--integrator", "path", "--effort", "3"], "not to path"),
    (["--integrator", "mc", "--effort", "-1"], "effort"),
    (["--integrator", "shrc", "--max-depth", "3"], "depth"),
])
def test_cli_render_bad_integrator_options_exit_2(argv, message, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["render", "cornell-glossy", "-o", "x.exr", *argv]) == 2
    assert message in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_cli_render_list_and_version(capsys):
    from pyclrender.scene import list_builtin_scenes
    assert main(["render", "--list"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert [ln.split()[0] for ln in lines] == list_builtin_scenes()
    assert all(len(ln.split()) > 3 for ln in lines)          # each with what it is
    assert main(["render"]) == 2 and "--list" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    import pyclrender
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"pyclrender {pyclrender.__version__}"
