"""Mitsuba 3 XML subset: supported elements, defaults and $substitution, refs, errors with lines."""
import warnings

import numpy as np
import pytest
import trimesh

from pyclrender.core.roughplastic import internal_reflectance
from pyclrender.scene import SceneError, load_mitsuba_string, load_scene

SENSOR = """
    <sensor type="perspective">
        <float name="fov" value="$fov"/>
        <string name="fov_axis" value="y"/>
        <transform name="to_world">
            <lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/>
        </transform>
        <sampler type="independent"><integer name="sample_count" value="16"/></sampler>
        <film type="hdrfilm">
            <integer name="width" value="$res"/>
            <integer name="height" value="48"/>
            <rfilter type="box"/>
        </film>
    </sensor>"""


DEFAULTS = '<default name="fov" value="40"/><default name="res" value="64"/>'


def xml(body: str, defaults: str = DEFAULTS) -> str:
    return (f'<scene version="3.0.0">\n{defaults}\n<integrator type="path"/>\n{SENSOR}\n'
            f'{body}\n</scene>')


RECT = '<shape type="rectangle">{inner}</shape>'


def load(body, **params):
    return load_mitsuba_string(xml(body), "t.xml", **params)


def test_sensor_defaults_and_substitution():
    s = load(RECT.format(inner=""))
    c = s.camera
    assert (c.width, c.height, c.fov) == (64, 48, 40.0)
    assert np.allclose(c.eye, (0, 0, 4)) and np.allclose(np.subtract(c.target, c.eye), (0, 0, -1))
    s = load(RECT.format(inner=""), fov=30, res=100)
    assert (s.camera.width, s.camera.fov) == (100, 30.0)
    # Mitsuba's default diffuse bsdf (reflectance 0.5) for a shape without one
    assert s.materials[0].diffuse == (0.5, 0.5, 0.5)


def test_horizontal_fov_becomes_vertical():
    text = xml(RECT.format(inner="")).replace('value="y"', 'value="x"')
    c = load_mitsuba_string(text, "t.xml", fov=90).camera
    assert np.tan(np.radians(c.fov) / 2) == pytest.approx(1.0 * 48 / 64)


def test_unknown_parameter_reference_names_line():
    with pytest.raises(SceneError, match=r"t\.xml:\d+: .*\$fov has no <default>"):
        load_mitsuba_string(xml(RECT.format(inner=""), defaults='<default name="res" value="8"/>'),
                            "t.xml")


def test_shapes_transforms_and_area_light():
    body = """
    <shape type="rectangle" id="lamp">
        <transform name="to_world"><scale x="0.5" y="0.25"/><translate value="0 2 0"/></transform>
        <emitter type="area"><rgb name="radiance" value="4, 3, 2"/></emitter>
    </shape>
    <shape type="cube">
        <transform name="to_world">
            <rotate y="1" angle="90"/><matrix value="1 0 0 5  0 1 0 0  0 0 1 0  0 0 0 1"/>
        </transform>
    </shape>
    <shape type="sphere">
        <point name="center" x="0" y="-3" z="0"/><float name="radius" value="0.5"/>
    </shape>
    """
    s = load(body)
    assert [sh.name for sh in s.shapes][0] == "lamp"
    assert s.emitters[0].kind == "area" and s.emitters[0].radiance == (4, 3, 2)
    assert s.emitter_area(0) == pytest.approx(0.5)
    lamp = s.vertices[s.shapes[0].vertices]
    assert np.allclose(lamp[:, 2], 0) and np.allclose(np.abs(lamp[:, 0]), 0.5)
    assert np.allclose(np.abs(lamp[:, 1] - 2), 0.25)
    cube = s.vertices[s.shapes[1].vertices]
    assert np.allclose(cube.min(0), (4, -1, -1)) and np.allclose(cube.max(0), (6, 1, 1))
    ball = s.vertices[s.shapes[2].vertices]
    assert np.allclose(np.linalg.norm(ball - (0, -3, 0), axis=1), 0.5)
    assert s.shapes[2].signed_volume == pytest.approx(4 / 3 * np.pi / 8, rel=0.02)


def test_mesh_files_relative_to_the_xml(tmp_path):
    trimesh.creation.box().export(tmp_path / "box.ply")
    trimesh.creation.box().export(tmp_path / "box.obj")
    body = ('<shape type="ply"><string name="filename" value="box.ply"/>'
            '<boolean name="face_normals" value="true"/></shape>'
            '<shape type="obj"><string name="filename" value="box.obj"/>'
            '<transform name="to_world"><translate x="3"/></transform></shape>')
    path = tmp_path / "scene.xml"
    path.write_text(xml(body))
    s = load_scene(path, width=16)
    assert s.n_triangles == 24 and s.camera.width == 16
    assert np.allclose(s.vertices[s.shapes[1].vertices].mean(0), (3, 0, 0))


def test_bsdfs_refs_and_twosided():
    body = """
    <bsdf type="diffuse" id="red"><rgb name="reflectance" value="0.8 0.1 0.1"/></bsdf>
    <bsdf type="twosided" id="metal">
        <bsdf type="roughconductor">
            <string name="distribution" value="ggx"/><float name="alpha" value="0.2"/>
            <string name="material" value="none"/>
            <rgb name="specular_reflectance" value="0.9, 0.8, 0.5"/>
        </bsdf>
    </bsdf>
    <bsdf type="roughplastic" id="plastic">
        <string name="distribution" value="ggx"/>
        <rgb name="diffuse_reflectance" value="0.5"/><float name="int_ior" value="1.5"/>
        <float name="ext_ior" value="1.0"/>
    </bsdf>
    <shape type="cube"><ref id="metal"/></shape>
    <shape type="cube"><ref id="red"/></shape>
    <shape type="cube"><ref id="plastic"/></shape>
    <shape type="cube"><bsdf type="diffuse"><float name="reflectance" value="0.25"/></bsdf></shape>
    """
    s = load(body)
    names = [m.name for m in s.materials]
    assert names[:3] == ["red", "metal", "plastic"]
    red, metal, plastic, inline = s.materials
    assert red.kind == "lambert" and red.diffuse == pytest.approx((0.8, 0.1, 0.1))
    assert metal.lobe == "ggx" and metal.fresnel == "none" and metal.alpha == pytest.approx(0.2)
    assert metal.specular == pytest.approx((0.9, 0.8, 0.5)) and not any(metal.diffuse)
    # Mitsuba's roughplastic: a dielectric coating of eta 1.5 (default alpha 0.1) over the base,
    # whose record holds kd / ((1 - Fdr) eta^2) with Fdr the rough interface's from inside
    assert plastic.kind == "layered-ggx" and plastic.fresnel == "dielectric"
    assert plastic.exponent == pytest.approx(1.5) and plastic.specular == (1.0, 1.0, 1.0)
    fdr = internal_reflectance(1.5, float(np.float32(0.1)))
    assert plastic.diffuse == pytest.approx((0.5 / ((1 - fdr) * 2.25),) * 3, rel=1e-6)
    assert inline.diffuse == (0.25, 0.25, 0.25)
    assert [s.materials[sh.material].name for sh in s.shapes] == ["metal", "red", "plastic",
                                                                  names[3]]


def test_beckmann_is_approximated_with_a_warning():
    body = '<shape type="cube"><bsdf type="roughconductor"/></shape>'
    with pytest.warns(UserWarning, match="Beckmann"):
        s = load(body)
    assert s.materials[0].lobe == "ggx" and s.materials[0].alpha == pytest.approx(0.1)


def test_emitters(tmp_path):
    (tmp_path / "sky.exr").write_bytes(b"\x76\x2f\x31\x01")  # only the path is checked here
    body = """
    <shape type="rectangle"/>
    <emitter type="point">
        <point name="position" value="1, 2, 3"/><rgb name="intensity" value="5"/>
    </emitter>
    <emitter type="spot">
        <transform name="to_world"><lookat origin="0 3 0" target="0 0 0" up="0 0 1"/></transform>
        <float name="cutoff_angle" value="30"/><rgb name="intensity" value="7"/>
    </emitter>
    <emitter type="envmap">
        <string name="filename" value="sky.exr"/><float name="scale" value="2"/>
    </emitter>
    <emitter type="constant"><rgb name="radiance" value="0.1 0.2 0.3"/></emitter>
    """
    path = tmp_path / "lights.xml"
    path.write_text(xml(body))
    s = load_scene(path)
    point, spot, env, const = s.emitters
    assert point.kind == "point" and point.position == (1, 2, 3) and point.radiance == (5, 5, 5)
    assert spot.kind == "spot" and np.allclose(spot.direction, (0, -1, 0))
    assert spot.position == pytest.approx((0, 3, 0))
    assert spot.cutoff_angle == 30 and spot.beam_width == 22.5  # Mitsuba: 3/4 of the cutoff
    assert env.kind == "environment" and env.filename == str(tmp_path / "sky.exr")
    assert env.scale == 2
    assert const.kind == "environment" and const.filename is None
    assert const.radiance == (0.1, 0.2, 0.3)


@pytest.mark.parametrize("body, words", [
    ('<shape type="disk"/>', ['<shape type="disk">', "unsupported element"]),
    ('<shape type="cube"><bsdf type="dielectric"/></shape>', ['<bsdf type="dielectric">']),
    ('<shape type="cube"><bsdf type="diffuse"><texture type="bitmap" name="reflectance"/></bsdf>'
     '</shape>', ["<texture", "unsupported"]),
    ('<emitter type="directional"/>', ['<emitter type="directional">']),
    ('<medium type="homogeneous"/>', ["<medium"]),
    ('<shape type="cube"><float name="gloss" value="1"/></shape>',
     ["unsupported parameter 'gloss'"]),
    ('<shape type="cube"><ref id="nothing"/></shape>', ['<ref id="nothing">', "no bsdf"]),
    ('<shape type="cube"><bsdf type="roughconductor"><string name="material" value="Xy"/>'
     '</bsdf></shape>', ["material 'Xy' is not a known conductor"]),
    ('<shape type="cube"><bsdf type="roughconductor"><float name="alpha_u" value="0.1"/>'
     '<float name="alpha_v" value="0.3"/></bsdf></shape>', ["anisotropic"]),
    ('<shape type="cube"><bsdf type="diffuse"><rgb name="reflectance" value="2"/></bsdf></shape>',
     ['<bsdf type="diffuse">', "albedo", "2.0"]),
    ('<emitter type="spot"><float name="cutoff_angle" value="120"/></emitter>',
     ['<emitter type="spot">', "cutoff_angle=120"]),
    ('<shape type="obj"><string name="filename" value="missing.obj"/></shape>',
     ["missing.obj", "not found"]),
])
def test_unsupported_elements_name_element_and_line(body, words):
    text = xml("\n\n" + body)
    line = text[:text.index(body)].count("\n") + 1  # every element of the body is on this line
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(SceneError) as err:
            load_mitsuba_string(text, "t.xml")
    msg = str(err.value)
    for w in words:
        assert w in msg
    if "missing.obj" not in msg:
        assert f"t.xml:{line}" in msg


def test_malformed_xml_names_line():
    with pytest.raises(SceneError, match=r"t\.xml:3: malformed XML"):
        load_mitsuba_string('<scene>\n<shape type="cube">\n</scene>', "t.xml")
