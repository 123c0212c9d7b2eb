"""Material record: host/device layout, constructors, and clear errors for bad parameters."""
import numpy as np
import pytest

from pyclrender.core.material import (FRESNEL_NONE, FRESNEL_SCHLICK, LOBE_GGX, LOBE_NONE,
                                      LOBE_PHONG, LOBE_WARD, MATERIAL_DTYPE, check_material_table,
                                      ggx, lambert, material_table, phong, ward)
from pyclrender.core.structs import layout_mismatches


def test_dtype_is_48_bytes_with_the_header_offsets():
    assert MATERIAL_DTYPE.itemsize == 48
    assert {n: MATERIAL_DTYPE.fields[n][1] for n in MATERIAL_DTYPE.names} == {
        "diffuse": 0, "specular": 16, "exponent": 32, "alpha": 36, "lobe": 40, "fresnel": 44}


def test_device_layout_matches_dtype(rt):
    assert layout_mismatches(rt, "material.h", "Material", MATERIAL_DTYPE) == []


def test_layout_probe_detects_a_wrong_dtype(rt):
    # The probe must be able to fail: a dtype with the fields in another order disagrees.
    swapped = np.dtype([("diffuse", np.float32, (4,)), ("specular", np.float32, (4,)),
                        ("alpha", np.float32), ("exponent", np.float32),
                        ("lobe", np.int32), ("fresnel", np.int32)])
    problems = layout_mismatches(rt, "material.h", "Material", swapped)
    assert len(problems) == 2 and any("alpha" in p for p in problems)


def test_constructors_fill_the_fields():
    m = lambert(0.25)
    assert m["lobe"] == LOBE_NONE and np.allclose(m["diffuse"], [0.25, 0.25, 0.25, 0])
    assert np.all(m["specular"] == 0)
    m = phong((0.5, 0.4, 0.3), 20.0, kd=0.2)
    assert m["lobe"] == LOBE_PHONG and m["exponent"] == 20.0
    assert np.allclose(m["specular"][:3], [0.5, 0.4, 0.3]) and np.allclose(m["diffuse"][:3], 0.2)
    m = ward(0.3, 0.1, kd=(0.1, 0.2, 0.3))
    assert m["lobe"] == LOBE_WARD and np.isclose(m["alpha"], 0.1)
    assert np.allclose(m["diffuse"][:3], [0.1, 0.2, 0.3])
    m = ggx(0.9, 0.2)
    assert m["lobe"] == LOBE_GGX and m["fresnel"] == FRESNEL_NONE
    assert ggx(0.04, 0.2, fresnel="schlick")["fresnel"] == FRESNEL_SCHLICK
    for rec in (lambert(1), phong(1, 1), ward(1, 0.1), ggx(1, 0.1)):
        assert rec.dtype == MATERIAL_DTYPE and rec["diffuse"][3] == 0 and rec["specular"][3] == 0


def test_material_table_stacks_records():
    table = material_table([lambert(0.5), ggx(0.9, 0.3)])
    assert table.dtype == MATERIAL_DTYPE and table.shape == (2,) and table.flags.c_contiguous
    assert list(table["lobe"]) == [LOBE_NONE, LOBE_GGX]


@pytest.mark.parametrize("make, match", [
    (lambda: lambert(1.2), "albedo"),
    (lambda: lambert(-0.1), "albedo"),
    (lambda: lambert((0.5, 0.5)), "albedo"),
    (lambda: lambert(float("nan")), "albedo"),
    (lambda: phong(0.5, -1.0), "exponent"),
    (lambda: phong(0.5, float("inf")), "exponent"),
    (lambda: phong(1.5, 10.0), "ks"),
    (lambda: phong(0.6, 10.0, kd=0.5), "kd \\+ ks"),
    (lambda: ward(0.5, 0.0), "alpha"),
    (lambda: ward(0.5, 1.5), "alpha"),
    (lambda: ward(0.7, 0.1, kd=(0.2, 0.4, 0.2)), "kd \\+ rho_s"),
    (lambda: ggx(0.5, -0.1), "alpha"),
    (lambda: ggx(0.5, 0.1, fresnel="fresnel"), "fresnel"),
    (lambda: ggx(0.5, 0.1, fresnel="schlick", kd=0.1), "kd must be 0"),
    (lambda: ggx(0.9, 0.1, kd=0.2), "kd \\+ reflectance"),
])
def test_bad_parameters_raise_value_error_naming_them(make, match):
    with pytest.raises(ValueError, match=match):
        make()


def test_energy_limit_is_per_channel():
    phong((0.5, 0.2, 0.1), 10.0, kd=(0.5, 0.8, 0.9))  # sums of exactly 1 are allowed
    with pytest.raises(ValueError, match="kd \\+ ks"):
        phong((0.5, 0.2, 0.1), 10.0, kd=(0.4, 0.81, 0.1))


def test_table_check_names_the_bad_record():
    table = material_table([lambert(0.5), ward(0.5, 0.1)])
    bad = table.copy()
    bad["lobe"][1] = 7
    with pytest.raises(ValueError, match=r"materials\[1\]: lobe"):
        check_material_table(bad)
    bad = table.copy()
    bad["alpha"][1] = 0.0
    with pytest.raises(ValueError, match=r"materials\[1\]: alpha"):
        check_material_table(bad)
    bad = table.copy()
    bad["fresnel"][0] = FRESNEL_SCHLICK
    with pytest.raises(ValueError, match=r"materials\[0\]: fresnel applies to GGX only"):
        check_material_table(bad)
    with pytest.raises(ValueError, match="MATERIAL_DTYPE"):
        check_material_table(np.zeros(2, dtype=np.float32))
