"""The ``turntable`` built-in: it builds from the shared horse (skipped without ../shared/data) or
the packaged trefoil knot, the mesh turns by exactly 15 degrees a frame about its axis (vertex
positions against the rotation), nothing else moves, the red wall bleeds onto the mesh's near side
(DTI relit frames, measured), and ``render --frame`` and ``precompute-animation`` run on it."""
import numpy as np
import pytest

from pyclrender.animation.lights import parse_light
from pyclrender.animation.precompute import Settings, precompute_animation
from pyclrender.animation.session import DTISession
from pyclrender.scene import SceneError, load_scene
from pyclrender.scene.decimate import cluster_vertices
from pyclrender.scene.transforms import rotate
from pyclrender.scenes import turntable

HORSE = turntable.shared_mesh("horse.ply")
MESHES = ["trefoil", pytest.param("horse", marks=pytest.mark.skipif(
    HORSE is None, reason="shared mesh data (../shared/data/meshes/horse.ply) is absent"))]


def mesh_shape(scene):
    return next(s for s in scene.shapes if s.name == "mesh")


@pytest.mark.parametrize("mesh", MESHES)
def test_the_mesh_turns_by_the_keyed_rotation_and_nothing_else_moves(mesh):
    scene = load_scene("turntable", mesh=mesh)
    assert scene.animation.n_frames >= 24 and scene.animation.fps == 24
    assert set(scene.animation.shapes) == {"mesh"}
    sh = mesh_shape(scene)
    assert sh.source.endswith("horse.ply" if mesh == "horse" else "trefoil.ply")
    assert scene.materials[sh.material].kind == "lambert"
    rest = scene.vertices[sh.vertices].astype(np.float64)
    pivot = np.asarray(turntable.CENTRE)
    others = np.ones(len(scene.vertices), bool)
    others[sh.vertices] = False
    for t in (1, 5, 6, 13, 23):
        ft = scene.at_frame(t)
        want = (rest - pivot) @ rotate((0, 1, 0), 15.0 * t)[:3, :3].T + pivot
        np.testing.assert_allclose(ft.vertices[sh.vertices], want, atol=2e-6)
        np.testing.assert_array_equal(ft.vertices[others], scene.vertices[others])
    # frames differ: the mesh's far end sweeps round (a quarter turn moves it by ~its length)
    a, b = scene.at_frame(0).vertices[sh.vertices], scene.at_frame(6).vertices[sh.vertices]
    assert np.abs(a - b).max() > 0.3


def test_auto_picks_the_shared_horse_or_the_packaged_knot():
    sh = mesh_shape(load_scene("turntable"))
    assert sh.source.endswith("horse.ply" if HORSE is not None else "trefoil.ply")
    with pytest.raises(SceneError, match="mesh: one of auto, horse, trefoil"):
        load_scene("turntable", mesh="teapot")


def test_without_shared_data_the_knot_stands_in(monkeypatch):
    monkeypatch.setattr(turntable, "shared_mesh", lambda name: None)
    assert mesh_shape(load_scene("turntable")).source.endswith("trefoil.ply")
    with pytest.raises(SceneError, match="horse asked for, but ../shared/data/meshes/horse.ply"):
        load_scene("turntable", mesh="horse")


def test_vertex_clustering_keeps_winding_and_shape():
    import trimesh
    m = trimesh.creation.icosphere(4)                         # 5,120 triangles, radius 1
    v, t = cluster_vertices(m.vertices, m.faces, 12)
    assert 200 < len(t) < len(m.faces) and t.max() == len(v) - 1
    assert len(np.unique(np.sort(t, axis=1), axis=0)) == len(t)   # no duplicates
    assert (t[:, 0] != t[:, 1]).all() and (t[:, 1] != t[:, 2]).all()
    r = np.linalg.norm(v, axis=1)
    assert r.max() <= 1 + 1e-9 and r.min() > 0.9              # means of points on the sphere
    c = v[t].mean(axis=1)
    n = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
    assert ((n * c).sum(axis=1) > 0).mean() > 0.99            # still wound outwards


@pytest.mark.parametrize("mesh", MESHES)
def test_the_red_wall_bleeds_onto_the_near_side(tmp_path, mesh):
    """Relit indirect light (DTI, every row explored: the dense transfer) on the mesh: the red
    share R / (R + G + B) where its normal faces the red wall (-x) exceeds the share where it
    faces away (+x, white walls) by a clear margin (measured: 0.43-0.51 against 0.34)."""
    from pyclrender.device import get_runtime
    scene = load_scene("turntable", mesh=mesh)
    rt = get_runtime("pocl")
    try:
        st = precompute_animation(rt, scene, tmp_path / "t.dti",
                                  Settings([0, 6], 64, 36, 128, explore=1.0))
        s = DTISession(rt, st.path, scene=scene)
        k = scene.shapes.index(mesh_shape(scene))
        light = [parse_light("point:pos=-0.3,0.8,0.5:color=3,3,3")]
        near, far = np.zeros(3), np.zeros(3)
        for t in (0, 6):
            ind = s.frame(t, light)["indirect"].reshape(-1, 3).astype(np.float64)
            views = st.load(f"views_{t:05d}.npy")
            on, nx = views["shape"] == k, views["normal"][:, 0]
            assert (on & (nx < -0.5)).sum() >= 3 and (on & (nx > 0.5)).sum() >= 3
            near += ind[on & (nx < -0.5)].sum(axis=0)
            far += ind[on & (nx > 0.5)].sum(axis=0)
    finally:
        rt.close()
    red_near, red_far = near[0] / near.sum(), far[0] / far.sum()
    assert red_far < 0.37                  # the far side's bounce light is nearly white
    assert red_near > red_far + 0.06, (red_near, red_far)


def test_render_and_precompute_cli(tmp_path, capsys):
    from pyclrender.cli import main
    out = tmp_path / "f.exr"
    assert main(["render", "turntable", "--frame", "7", "--spp", "1", "--width", "32",
                 "--height", "18", "-o", str(out), "--quiet", "--device", "pocl"]) == 0
    assert out.is_file() and "turntable frame 7" in capsys.readouterr().out
    dti = tmp_path / "t.dti"
    assert main(["precompute-animation", "turntable", "--frames", "0:23:23", "--width", "16",
                 "--height", "9", "--gathers", "32", "--explore", "0.3", "-o", str(dti),
                 "--quiet", "--device", "pocl"]) == 0
    assert (dti / "meta.json").is_file() and "turntable: 2 frames" in capsys.readouterr().out
