"""Image files: EXR layers and metadata, Radiance HDR decoding, PNG tone mapping, atomic writes."""
from pathlib import Path

import numpy as np
import pytest

from pyclrender.imageio import (read_envmap, read_exr, read_hdr, tonemap_srgb, write_exr,
                                write_hdr, write_png)
from pyclrender.imageio.hdr import HDRFormatError, float_to_rgbe, rgbe_to_float

ENVMAPS = Path(__file__).resolve().parents[1] / ".." / "shared" / "data" / "envmaps"


def test_exr_round_trip_with_layers_and_metadata(tmp_path, rng):
    layers = {"beauty": rng.random((6, 7, 3), dtype=np.float32) * 100,
              "direct": rng.random((6, 7, 3), dtype=np.float32),
              "depth": rng.random((6, 7), dtype=np.float32)}
    write_exr(tmp_path / "a.exr", layers, {"spp": 16, "scene": "cornell-glossy"})
    got, meta = read_exr(tmp_path / "a.exr")
    assert set(got) == set(layers)
    for k in layers:
        np.testing.assert_array_equal(got[k], layers[k])
    assert meta == {"spp": "16", "scene": "cornell-glossy"}


def test_exr_refuses_mismatched_layers(tmp_path):
    with pytest.raises(ValueError, match="differ in size"):
        write_exr(tmp_path / "a.exr", {"a": np.zeros((2, 2, 3)), "b": np.zeros((3, 2, 3))})
    assert not list(tmp_path.iterdir())


def test_failed_write_leaves_target_untouched(tmp_path, monkeypatch):
    target = tmp_path / "keep.png"
    target.write_bytes(b"old")
    import PIL.Image

    def boom(*a, **k):
        raise RuntimeError("disk full")
    monkeypatch.setattr(PIL.Image.Image, "save", boom)
    with pytest.raises(RuntimeError):
        write_png(target, np.ones((2, 2, 3)))
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.png"]


def test_hdr_round_trip_within_rgbe_precision(tmp_path, rng):
    img = (rng.random((5, 9, 3)) * 10.0 ** rng.uniform(-3, 4, (5, 9, 1))).astype(np.float32)
    img[0, 0] = 0
    write_hdr(tmp_path / "a.hdr", img)
    got = read_hdr(tmp_path / "a.hdr")
    assert got.shape == img.shape and got[0, 0].tolist() == [0, 0, 0]
    # the largest channel keeps 8 mantissa bits: error below 1/256 of it
    err = np.abs(got - img).max(axis=-1) / np.maximum(img.max(axis=-1), 1e-30)
    assert err.max() < 1 / 256 + 1e-6


def test_rgbe_decoding_follows_radiance():
    # mantissa 128, exponent 129: (128 + 0.5) * 2**(129 - 136)
    assert rgbe_to_float(np.array([128, 0, 0, 129]))[0] == pytest.approx(128.5 / 128)
    assert rgbe_to_float(np.array([10, 10, 10, 0])).tolist() == [0, 0, 0]
    assert float_to_rgbe(np.array([1.0, 0.5, 0.0])).tolist() == [128, 64, 0, 129]


def _rle_channel(values):
    """One channel of a new-style RLE scanline: a run, then literals."""
    return bytes([128 + 5, values[0]]) + bytes([len(values) - 5]) + bytes(values[5:])


def test_hdr_decodes_new_run_length_encoding(tmp_path):
    width = 12
    chans = [[7] * 5 + list(range(1, 8)), [9] * 5 + list(range(11, 18)),
             [0] * 5 + [3] * 7, [130] * 5 + [128] * 7]
    line = bytes([2, 2, 0, width]) + b"".join(_rle_channel(c) for c in chans)
    data = b"#?RADIANCE\n#?RADIANCE\n# comment\nPRIMARIES=0 0 0 0 0 0 0 0\n" \
           b"FORMAT=32-bit_rle_rgbe\n\n-Y 1 +X 12\n" + line
    (tmp_path / "r.hdr").write_bytes(data)
    got = read_hdr(tmp_path / "r.hdr")
    want = rgbe_to_float(np.array(chans, dtype=np.uint8).T[None])
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("data, match", [
    (b"P6\n1 1\n255\n", "signature"),
    (b"#?RADIANCE\nFORMAT=32-bit_rle_xyze\n\n-Y 1 +X 1\n\0\0\0\0", "FORMAT"),
    (b"#?RADIANCE\n\n+Y 1 +X 1\n\0\0\0\0", "resolution"),
    (b"#?RADIANCE\n\n-Y 2 +X 1\n\0\0\0\0", "truncated"),
])
def test_bad_hdr_files_name_the_fault(tmp_path, data, match):
    (tmp_path / "bad.hdr").write_bytes(data)
    with pytest.raises(HDRFormatError, match=match) as info:
        read_hdr(tmp_path / "bad.hdr")
    assert "bad.hdr" in str(info.value)


@pytest.mark.parametrize("name, peak", [("noon_grass_1k", 64000), ("chinese_garden_1k", 68000),
                                        ("aerodynamics_workshop_1k", 36)])
def test_shared_envmaps_decode_to_their_documented_peaks(name, peak):
    path = ENVMAPS / f"{name}.hdr"
    if not path.is_file():
        pytest.skip(f"shared environment maps absent ({path})")
    img = read_envmap(path)
    assert img.shape == (512, 1024, 3)
    lum = img @ np.array([0.2126, 0.7152, 0.0722])
    assert lum.max() == pytest.approx(peak, rel=0.05)


def test_tonemap_srgb_values():
    px = tonemap_srgb(np.array([[0.0, 1.0, 0.5, 4.0, np.nan, -1.0]]))
    assert px.tolist() == [[0, 255, 188, 255, 0, 0]]
    assert tonemap_srgb(np.array([0.25]), exposure=1).tolist() == [188]
    assert tonemap_srgb(np.array([1.0]), tonemap="reinhard").tolist() == [188]
    with pytest.raises(ValueError, match="tonemap"):
        tonemap_srgb(np.zeros(1), tonemap="aces")


def test_png_is_written(tmp_path):
    from PIL import Image
    write_png(tmp_path / "p.png", np.full((3, 4, 3), 0.5))
    im = np.asarray(Image.open(tmp_path / "p.png"))
    assert im.shape == (3, 4, 3) and (im == 188).all()


def test_written_files_get_the_usual_permissions(tmp_path):
    import os
    import stat
    umask = os.umask(0o022)
    try:
        write_png(tmp_path / "p.png", np.zeros((2, 2, 3)))
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "p.png").stat().st_mode) == 0o644
