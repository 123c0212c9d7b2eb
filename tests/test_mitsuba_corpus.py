"""Scenes written in Mitsuba 3's documented style (tests/data/mitsuba) load unchanged, and, with
the optional ``[mitsuba]`` extra, render like Mitsuba 3 does (mean over the image) through the
same camera; the files' own cameras, fields of view and materials agree with Mitsuba's reading.
Without Mitsuba the comparisons skip with the reason."""
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from pyclrender.cli import main
from pyclrender.scene import SceneError, load_mitsuba_string, load_scene
from pyclrender.scene.serialized import load_serialized, write_serialized
from pyclrender.scene.spectra import CONDUCTORS, conductor_f0, parse_spectrum, spectrum_to_rgb

DATA = Path(__file__).parent / "data" / "mitsuba"
CORPUS = sorted(p.name for p in DATA.glob("*.xml"))


def quiet_load(path, **params):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_scene(path, **params)


def mitsuba():
    from pyclrender.benchmarks.mitsuba_compare import mitsuba_status

    ok, why = mitsuba_status()
    if not ok:
        pytest.skip(why)
    import mitsuba as mi
    return mi


def test_the_corpus_has_the_seven_kinds():
    assert {"rectangle.xml", "sphere.xml", "spot.xml", "perspective.xml", "copper.xml",
            "depth.xml", "veach_mis.xml"} <= set(CORPUS)


@pytest.mark.parametrize("name", CORPUS)
def test_corpus_scene_loads(name):
    s = quiet_load(DATA / name)
    assert s.n_triangles > 0 and s.emitters and s.spp is not None


def test_include_path_and_parameters_from_the_including_file_and_the_caller():
    s = load_scene(DATA / "rectangle.xml")
    # sensor.xml (found through <path value="common"/>) reads $eye and $target of rectangle.xml
    assert np.allclose(s.camera.eye, (0, 3, 6)) and (s.camera.width, s.camera.height) == (32, 24)
    assert s.spp == 16 and s.max_depth is None   # path, max_depth -1: unlimited
    s = load_scene(DATA / "rectangle.xml", spp="3", res="10", height="5", eye="0, 1, 9")
    assert (s.spp, s.camera.width, s.camera.height) == (3, 10, 5)
    assert np.allclose(s.camera.eye, (0, 1, 9))
    # the panel is defined once and referenced; its shape gets Mitsuba's black default bsdf
    lamp = s.shapes[0]
    assert s.emitters[lamp.emitter].radiance == (6, 5, 4)
    assert s.materials[lamp.material].diffuse == (0, 0, 0)


def test_integrator_depth_is_a_parameter():
    assert load_scene(DATA / "depth.xml").max_depth == 2
    assert load_scene(DATA / "depth.xml", depth="2").max_depth == 1   # Mitsuba 2: direct light
    with pytest.raises(SceneError, match="max_depth must be -1 or >= 1"):
        load_scene(DATA / "depth.xml", depth="0")


def test_render_command_takes_mitsuba_parameters(tmp_path, capsys):
    out = tmp_path / "r.exr"
    rc = main(["render", str(DATA / "depth.xml"), "-D", "spp=2", "-D", "res=8", "-D", "height=6",
               "-D", "depth=2", "-o", str(out), "--json", "--device", "pocl"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["spp"] == 2 and summary["resolution"] == [8, 6] and out.is_file()
    assert main(["render", str(DATA / "depth.xml"), "-D", "spp", "-o", str(out)]) == 2
    assert "NAME=VALUE" in capsys.readouterr().err


def test_include_errors_name_file_and_line(tmp_path):
    (tmp_path / "a.xml").write_text('<scene version="3.0.0">\n<include filename="b.xml"/>\n'
                                    '</scene>')
    (tmp_path / "b.xml").write_text('<scene version="3.0.0">\n\n<include filename="a.xml"/>\n'
                                    '</scene>')
    with pytest.raises(SceneError, match=r"b\.xml:3: <include>: .*includes itself"):
        load_scene(tmp_path / "a.xml")
    (tmp_path / "c.xml").write_text('<scene version="3.0.0">\n<include filename="nope.xml"/>\n'
                                    '</scene>')
    with pytest.raises(SceneError, match=r"c\.xml:2: <include>: filename 'nope.xml': file not"):
        load_scene(tmp_path / "c.xml")
    (tmp_path / "d.xml").write_text('<scene version="3.0.0">\n<include filename="e.xml"/>\n'
                                    '</scene>')
    (tmp_path / "e.xml").write_text('<scene version="3.0.0">\n<shape type="disk"/>\n</scene>')
    with pytest.raises(SceneError, match=r"e\.xml:2: unsupported element <shape type=\"disk\">"):
        load_scene(tmp_path / "d.xml")


def test_fov_axis_variants():
    def fov(axis, w, h):
        text = (f'<scene version="3.0.0"><sensor type="perspective"><float name="fov" '
                f'value="60"/><string name="fov_axis" value="{axis}"/><film type="hdrfilm">'
                f'<integer name="width" value="{w}"/><integer name="height" value="{h}"/></film>'
                f'</sensor><shape type="cube"/></scene>')
        return load_mitsuba_string(text, "f.xml").camera.fov
    t = np.tan(np.radians(30))
    assert fov("y", 40, 20) == pytest.approx(60)
    assert np.tan(np.radians(fov("x", 40, 20)) / 2) == pytest.approx(t / 2)
    assert fov("smaller", 40, 20) == pytest.approx(60)            # y is the smaller side
    assert np.tan(np.radians(fov("larger", 40, 20)) / 2) == pytest.approx(t / 2)
    diagonal = np.tan(np.radians(fov("diagonal", 40, 20)) / 2)
    assert diagonal == pytest.approx(t * 20 / np.hypot(40, 20))
    with pytest.raises(SceneError, match="fov_axis 'z' is unknown"):
        fov("z", 4, 4)


def test_spectra():
    # a number is a constant spectrum: grey for a reflectance
    assert np.allclose(spectrum_to_rgb(*parse_spectrum("0.25", "w"), emitter=False), 0.25)
    flat = spectrum_to_rgb(*parse_spectrum("360:1, 830:1", "w"), emitter=False)
    assert np.allclose(flat, 1.0, atol=2e-3)
    # Mitsuba 3.9.1 scalar_rgb reads these as (0.75503, 0.641415, 0.323239) and, for an emitter,
    # (0.886932, 0.614419, 0.285147); the equal-energy white as (1.20479, 0.948291, 0.908916)
    refl = spectrum_to_rgb(*parse_spectrum("400:0.2, 500:0.5, 600:0.8, 700:0.3", "w"), False)
    assert refl == pytest.approx([0.75503, 0.641415, 0.323239], abs=0.03)
    emit = spectrum_to_rgb(*parse_spectrum("400:0.2, 500:0.5, 600:0.8, 700:0.3", "w"), True)
    assert emit == pytest.approx([0.886932, 0.614419, 0.285147], abs=0.005)
    assert spectrum_to_rgb(None, [1.0], True) == pytest.approx([1.20479, 0.948291, 0.908916],
                                                              abs=0.006)
    for bad in ("400:1", "500:1, 400:2", "a:b", "400:1:2"):
        with pytest.raises(SceneError, match="w: "):
            parse_spectrum(bad, "w")


def test_named_conductor_is_schlick_of_its_normal_incidence_reflectance():
    s = quiet_load(DATA / "copper.xml")
    cu = s.materials[s.material_index("copper")]
    assert cu.fresnel == "schlick" and cu.alpha == pytest.approx(0.2)
    assert cu.specular == pytest.approx(tuple(conductor_f0(*CONDUCTORS["Cu"])), abs=1e-6)
    assert cu.specular[0] > cu.specular[1] > cu.specular[2]   # copper is red


def test_serialized_meshes_round_trip(tmp_path):
    box = (np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float),
           np.array([[0, 1, 2], [0, 2, 3]]))
    tri = (np.array([[0, 0, 1], [2, 0, 1], [0, 3, 1]], float), np.array([[0, 1, 2]]),
           np.array([[0, 0, 1]] * 3, float))
    path = tmp_path / "m.serialized"
    write_serialized(path, [box, tri])
    v, f, n = load_serialized(path, 0)
    assert np.array_equal(v, box[0]) and np.array_equal(f, box[1]) and n is None
    v, f, n = load_serialized(path, 1)
    assert np.array_equal(v, tri[0]) and np.array_equal(n, tri[2])
    with pytest.raises(SceneError, match="shape_index 2 is out of range"):
        load_serialized(path, 2)
    (tmp_path / "bad.serialized").write_bytes(path.read_bytes()[:40])
    with pytest.raises(SceneError, match="bad.serialized"):
        load_serialized(tmp_path / "bad.serialized", 1)
    text = ('<scene version="3.0.0"><sensor type="perspective"/>'
            '<shape type="serialized"><string name="filename" value="m.serialized"/>'
            '<integer name="shape_index" value="1"/></shape></scene>')
    s = load_mitsuba_string(text, "s.xml", base=tmp_path)
    assert s.n_triangles == 1 and s.shapes[0].source.endswith("m.serialized[1]")


def test_unsupported_still_names_element_and_line():
    text = ('<scene version="3.0.0">\n<sensor type="perspective"/>\n<shape type="cube">\n'
            '<bsdf type="diffuse"><texture type="checkerboard" name="reflectance"/></bsdf>\n'
            '</shape>\n<integrator type="volpath"/>\n</scene>')
    with pytest.raises(SceneError, match=r"u\.xml:4: .*<texture"):
        load_mitsuba_string(text, "u.xml")
    with pytest.raises(SceneError, match=r"u\.xml:6: unsupported element <integrator "
                                         r"type=\"volpath\">"):
        load_mitsuba_string(text.replace('type="checkerboard" name="reflectance"',
                                         'type="x" name="y"').replace("<texture", "<!--")
                            .replace('name="y"/>', 'name="y"-->'), "u.xml")


def test_filters_and_samplers_other_than_ours_warn():
    with pytest.warns(UserWarning, match="gaussian.*box filter"):
        load_scene(DATA / "perspective.xml")


# --- against Mitsuba 3 -------------------------------------------------------------------------

def test_cameras_match_mitsubas_reading():
    mi = mitsuba()
    for name in CORPUS:
        ours = quiet_load(DATA / name).camera
        sensor = mi.load_file(str(DATA / name)).sensors()[0]
        m = np.array(sensor.world_transform().matrix, dtype=float).reshape(4, 4)
        assert np.allclose(m[:3, 3], ours.eye, atol=1e-5), name
        fwd = np.subtract(ours.target, ours.eye)
        assert np.allclose(m[:3, 2], fwd / np.linalg.norm(fwd), atol=1e-5), name
        x_fov = float(np.asarray(mi.traverse(sensor)["x_fov"], dtype=float).reshape(-1)[0])
        ours_x = 2 * np.degrees(np.arctan(np.tan(np.radians(ours.fov) / 2) * ours.aspect))
        assert ours_x == pytest.approx(x_fov, rel=1e-4), name


def test_serialized_file_reads_the_same_in_mitsuba(tmp_path):
    mi = mitsuba()
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 2, 0], [0, 1, 3]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    write_serialized(tmp_path / "m.serialized", [(v[:3], f[:1]), (v, f)])
    shape = mi.load_dict({"type": "serialized", "filename": str(tmp_path / "m.serialized"),
                          "shape_index": 1})
    assert shape.face_count() == 2 and shape.vertex_count() == 4
    params = mi.traverse(shape)
    assert np.allclose(np.array(params["vertex_positions"]).reshape(-1, 3), v)


def test_named_conductors_match_mitsubas_tables():
    mi = mitsuba()
    for name, (eta, k) in CONDUCTORS.items():
        p = mi.traverse(mi.load_dict({"type": "conductor", "material": name}))
        assert np.allclose(np.array(p["eta.value"]).reshape(-1), eta, rtol=1e-4), name
        assert np.allclose(np.array(p["k.value"]).reshape(-1), k, rtol=1e-4), name


# Image means (leaving out the brightest 1 % of pixels, lights seen directly: their coverage noise
# would dominate) agree with Mitsuba's within these; the noise at 64 spp is ~0.5 %.
MEAN_TOLERANCE = {"veach_mis.xml": 0.03}


@pytest.mark.parametrize("name", CORPUS)
def test_corpus_scene_renders_like_mitsuba(name, tmp_path):
    mitsuba()
    from pyclrender.benchmarks.mitsuba_compare import compare_scene
    from pyclrender.device import get_runtime

    shutil.copytree(DATA, tmp_path / "s")
    rt = get_runtime("pocl")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            params = {"res": "48", "height": "32"} if name == "veach_mis.xml" else {}
            figures, _, _ = compare_scene(rt, tmp_path / "s" / name, params, spp=64)
    finally:
        rt.close()
    assert figures["mean_rel_diff_quiet"] < MEAN_TOLERANCE.get(name, 0.015), figures


def test_comparison_figures_on_synthetic_renders():
    """The figures of compare on images with known answers (no Mitsuba needed): a 2 % brighter
    image, twice the noise, and a crop."""
    from pyclrender.benchmarks.mitsuba_compare import Render, compare_renders, crop_mask

    g = np.random.default_rng(5)
    base = np.ones((64, 64, 3)) * np.linspace(0.5, 1.5, 64)[None, :, None]
    ref = Render([base + 0.01 * g.normal(size=base.shape) for _ in range(2)], 1.0, 16, "ref")
    ours = Render([1.02 * base + 0.02 * g.normal(size=base.shape) for _ in range(2)], 1.0, 16,
                  "ours")
    f = compare_renders(ours, ref)
    assert f["mean_rel_diff"] == pytest.approx(0.02, abs=1e-3)
    assert 0.02 <= f["p95_block"] < 0.025   # 2 %, plus the blocks' own noise
    assert f["noise_ratio"] == pytest.approx(2.0, rel=0.05)
    half = crop_mask((64, 64), (0, 0, 32, 64))
    assert compare_renders(ref, ref, half)["mean_rel_diff"] == 0.0
    assert compare_renders(ours, ref, half)["mean_ours"] < f["mean_ours"]  # the darker half
    with pytest.raises(ValueError, match="does not lie inside"):
        crop_mask((64, 64), (0, 0, 65, 10))
