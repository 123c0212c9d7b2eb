"""Animation relighting end to end on tiny settings: 100 % explored equals the dense tensor
exactly, linearity in the lights, identical frames give identical output, resumption is
bit-identical, the failure cases stay within a stated bound (or fall back to full exploration),
and the CLI writes frames and refuses bad input with exit code 2."""
import dataclasses
import numpy as np
import pytest

from pyclrender.animation.dense import dense_indirect
from pyclrender.animation.lights import parse_light
from pyclrender.animation.precompute import Settings, precompute_animation
from pyclrender.animation.session import DTISession
from pyclrender.animation.storage import DTIFileError, DTIStore
from pyclrender.device import get_runtime
from pyclrender.scene import load_scene
from pyclrender.scene.animation import Animation, Keyframe, Track, quaternion

W, H, N = 20, 12, 96
LIGHTS = ["spot:pos=0.1,0.9,0.2:dir=0,-1,-0.2:cone=45:color=5,5,4",
          "area:pos=-0.6,0.5,0.0:dir=1,-0.5,0:size=0.3,0.3:color=5,4,4",
          "point:pos=0.4,0.2,0.6:color=1,1,1.5"]


@pytest.fixture(scope="module")
def pocl():
    rt = get_runtime("pocl")
    yield rt
    rt.close()


def relerr(a, b):
    return float(np.sqrt(np.sum((a - b) ** 2) / max(np.sum(b ** 2), 1e-30)))


def run(rt, tmp_path, scene=None, frames=(0, 11, 23), name="a", **kw):
    scene = scene or load_scene("cornell-animated")
    st = precompute_animation(rt, scene, tmp_path / f"{name}.dti",
                              Settings(list(frames), W, H, N, **kw), source="cornell-animated")
    return st, DTISession(rt, tmp_path / f"{name}.dti", scene=scene)


def test_full_exploration_equals_the_dense_tensor_exactly(pocl, tmp_path):
    st, _ = run(pocl, tmp_path, explore=1.0, keep_rows=True)
    dense = DTISession(pocl, st.path, dense=True, scene=load_scene("cornell-animated"))
    assert st.meta["summary"]["explored_fraction"] == 1.0
    lights = [parse_light(s) for s in LIGHTS]
    for t in (0, 11, 23):
        fb = dense._frame(t)["fb"]
        rows = np.flatnonzero(fb.vmat >= 0)
        G, V = fb.rows(rows)
        stored = st.load(f"rows_{t:05d}.npy")
        np.testing.assert_array_equal(stored[rows], G * V)      # bit for bit
        assert not stored[fb.vmat < 0].any()
        want, _ = dense_indirect(dense, [lights], t)
        got = dense.frame(t, lights)["indirect"]
        np.testing.assert_allclose(got, want[0], rtol=1e-4, atol=1e-6 * want[0].max())


def test_relit_frames_are_linear_in_the_lights(pocl, tmp_path):
    _, s = run(pocl, tmp_path, explore=0.1)
    lights = [parse_light(x) for x in LIGHTS]
    for t in (0, 23):
        both = s.frame(t, lights)
        parts = [s.frame(t, [lt]) for lt in lights]
        for layer in ("direct", "indirect", "beauty"):
            total = sum(p[layer].astype(np.float64) for p in parts)
            np.testing.assert_allclose(both[layer], total, rtol=1e-4, atol=1e-6 * total.max())
        twice = s.frame(t, [dataclasses.replace(lights[0], color=(10, 10, 8))])["indirect"]
        np.testing.assert_allclose(twice, 2 * parts[0]["indirect"], rtol=1e-5,
                                   atol=1e-7 * twice.max())


def held_scene():
    """cornell-animated whose objects and camera hold still over frames 0..4, then move."""
    scene = load_scene("cornell-animated")
    a = scene.animation
    box = Track((Keyframe(4.0), Keyframe(9.0, (0.5, 0.0, 0.0))), a.shapes["diffuse-box"].pivot)
    return dataclasses.replace(scene, animation=Animation(0, 9, 24.0, {"diffuse-box": box}))


def test_identical_frames_give_identical_output(pocl, tmp_path):
    scene = held_scene()
    st, s = run(pocl, tmp_path, scene=scene, frames=range(0, 10), explore=0.05)
    assert st.meta["aliases"] == {str(t): 0 for t in range(1, 5)}
    lights = [parse_light(x) for x in LIGHTS]
    ref = s.frame(0, lights)["beauty"]
    for t in range(1, 5):
        np.testing.assert_array_equal(s.frame(t, lights)["beauty"], ref)
    assert not np.array_equal(s.frame(9, lights)["beauty"], ref)


@pytest.mark.parametrize("where", [("explore", 0.3), ("explore", 0.8), ("reconstruct", 0.4)],
                         ids=["first-wave", "second-wave", "reconstruct"])
def test_an_interrupted_precompute_resumes_bit_identically(pocl, tmp_path, where):
    full, _ = run(pocl, tmp_path, name="full", explore=0.15)   # both waves non-empty
    assert full.meta["explore_budget"] > 16 * 3           # more than the first wave's floor

    class Stop(Exception):
        pass

    def stop(stage, frac):
        if stage == where[0] and frac > where[1]:
            raise Stop
    scene = load_scene("cornell-animated")
    settings = Settings([0, 11, 23], W, H, N, explore=0.15)
    with pytest.raises(Stop):
        precompute_animation(pocl, scene, tmp_path / "cut.dti", settings, stop,
                             source="cornell-animated")
    with pytest.raises(DTIFileError, match="incomplete"):
        DTIStore.open(tmp_path / "cut.dti")
    done = precompute_animation(pocl, scene, tmp_path / "cut.dti", settings,
                                source="cornell-animated")
    names = sorted(p.name for p in full.path.glob("*.np*"))
    assert names == sorted(p.name for p in done.path.glob("*.np*"))
    for n in names:
        if n.endswith(".npy"):
            np.testing.assert_array_equal(np.load(full.path / n), np.load(done.path / n))
        else:
            a, b = np.load(full.path / n), np.load(done.path / n)
            for k in a.files:
                np.testing.assert_array_equal(a[k], b[k])
    with pytest.raises(DTIFileError, match="other parameters"):
        precompute_animation(pocl, scene, tmp_path / "cut.dti",
                             Settings([0, 11, 23], W, H, N, explore=0.1))


def cut_scene():
    """A camera cut between frames 5 and 6: the camera jumps to the side and turns."""
    scene = load_scene("cornell-animated")
    cam = Track((Keyframe(5.0), Keyframe(5.001, (1.2, 0.3, -0.8),
                                         tuple(quaternion((0, 1, 0), 25)))))
    return dataclasses.replace(scene, animation=dataclasses.replace(scene.animation, camera=cam))


def entering_scene():
    """The diffuse box slides in from behind the red wall (out of view) to the middle."""
    scene = load_scene("cornell-animated")
    a = scene.animation
    box = Track((Keyframe(0.0, (-1.5, 0.0, 0.0)), Keyframe(23.0, (0.5, 0.0, 0.0))),
                a.shapes["diffuse-box"].pivot)
    return dataclasses.replace(scene, animation=dataclasses.replace(
        a, shapes={**a.shapes, "diffuse-box": box}))


# Failure cases: each scene/light stays within the bound against the dense tensor of the same
# samples (at this tiny size: 20 x 12 views, 96 gathers), or falls back to full exploration.
CASES = {
    "moving occluder before a light": (None, "spot:pos=-0.3,0.3,-0.3:dir=0,-1,0:cone=50:"
                                             "color=4,4,4", (0, 6, 12, 18, 23)),
    "light close to a wall": (None, "point:pos=0,0,-0.97:color=1,1,1", (0, 12, 23)),
    "object entering the frame": (entering_scene, LIGHTS[0], (0, 6, 12, 18, 23)),
    "camera cut": (cut_scene, LIGHTS[1], (0, 3, 5, 6, 9, 12)),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_failure_cases_stay_within_the_bound_or_fall_back(pocl, tmp_path, case):
    make, light, frames = CASES[case]
    scene = make() if make else load_scene("cornell-animated")
    st, s = run(pocl, tmp_path, scene=scene, frames=frames, explore=0.08)
    lights = [parse_light(light)]
    errs = []
    for t in frames:
        want, _ = dense_indirect(s, [lights], t)
        errs.append(relerr(s.frame(t, lights)["indirect"], want[0]))
    assert max(errs) < 0.25, errs
    assert np.isfinite(errs).all()
    if case == "light close to a wall":    # a few gathers hold the light: the exact columns
        # (2 of 96 here). Within 4 gather spacings G is the gather patch's form factor, not a
        # 1/r^2 flattened within one spacing, so the rows peak harder near the hot gathers and
        # their compression at this coarse setting leaves 8.5 % on frame 0 (4.0 % with the old
        # clamp); at 192 gathers both give 6-8 %, and bench dti's relrmse_dense is unchanged.
        assert s.hot_frames == len(frames) and max(errs) < 0.10


def test_cli_precompute_and_relight(tmp_path, capsys):
    from pyclrender.cli import main

    dti = tmp_path / "c.dti"
    assert main(["precompute-animation", "cornell-animated", "--frames", "0:23:23", "--width",
                 "16", "--height", "9", "--gathers", "64", "--explore", "0.2", "-o", str(dti),
                 "--quiet", "--device", "pocl"]) == 0
    assert "explored" in capsys.readouterr().out and (dti / "meta.json").is_file()
    out = tmp_path / "frames"
    assert main(["relight", str(dti), "--light", LIGHTS[0], "--light", LIGHTS[2], "-o",
                 str(out), "--device", "pocl"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["frame_00000.exr", "frame_00000.png",
                                                     "frame_00023.exr", "frame_00023.png"]
    capsys.readouterr()
    for args, msg in [(["--light", "spot:pos=0,0:color=1"], "pos: expected 3"),
                      ([], "give at least one --light"),
                      (["--light", LIGHTS[0], "--frames", "5:6"], "frame 5 is outside"),
                      (["--env", "constant:1,1,1"], "--env is for")]:
        bad = tmp_path / "bad"
        assert main(["relight", str(dti), *args, "-o", str(bad), "--device", "pocl"]) == 2
        assert msg in capsys.readouterr().err, args
        assert not bad.exists()
    assert main(["precompute-animation", "cornell-glossy", "-o", str(tmp_path / "x.dti")]) == 2
    assert "not animated" in capsys.readouterr().err


def test_a_changed_scene_is_refused(pocl, tmp_path):
    st, _ = run(pocl, tmp_path, frames=(0, 23), explore=0.1)
    other = load_scene("cornell-animated", sphere_subdivisions=2)
    with pytest.raises(DTIFileError, match="changed since the precompute"):
        DTISession(pocl, st.path, scene=other)
    # a file made with another G or gather layout (an earlier version) is refused, not mixed
    st.meta["params"]["gather_sampler"] = "fibonacci-lattice"
    st.flush()
    with pytest.raises(DTIFileError, match="'fibonacci-lattice', this version uses"):
        DTISession(pocl, st.path, scene=load_scene("cornell-animated"))


def test_a_dragged_near_light_traces_only_the_newly_hot_columns(pocl, tmp_path):
    """The near-light fall-back keeps exact columns one by one per frame: a light dragged away
    and back traces nothing new on its return, and each frame equals a fresh session's."""
    st, s = run(pocl, tmp_path, frames=(0,), explore=0.08)
    traced = []
    fb = s._frame(0)["fb"]
    pairs = fb.pairs
    fb.pairs = lambda rr, cc: (traced.append(len(np.unique(cc))), pairs(rr, cc))[1]
    here, there = ([parse_light(f"point:pos={x},0,-0.97:color=1,1,1")] for x in (0.0, 0.6))
    first = s.frame(0, here)["indirect"]
    s.frame(0, there)
    back = s.frame(0, here)["indirect"]
    m = int(np.clip(N // 64, 2, s.hot_gathers))
    assert s.hot_frames == 3 and traced == [m, m], traced   # the return traced nothing
    np.testing.assert_array_equal(back, first)
    fresh = DTISession(pocl, st.path, scene=load_scene("cornell-animated"))
    np.testing.assert_allclose(back, fresh.frame(0, here)["indirect"], rtol=1e-6, atol=1e-8)
