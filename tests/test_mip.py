# SPDX-License-Identifier: GPL-3.0-or-later
"""Mip baking: colour conversion against OCIO, exact area averages, gutters, files, errors."""

import math
import os

import numpy as np
import pytest
import skimage.data
from PIL import Image

from ewa_texture_filter.core import box_pyramid, exr, osl_atlas, source_image
from ewa_texture_filter.core.atlas import wrap_indices
from ewa_texture_filter.core.wrap import WRAPS

import PyOpenColorIO as ocio  # noqa: E402  (after OIIO on purpose: both OCIO builds coexist)

SRGB = "sRGB Encoded Rec.709 (sRGB)"
LINEAR = "Linear Rec.709 (sRGB)"


def ocio_srgb_to_linear(values):
    """PyOpenColorIO's own sRGB texture -> Linear Rec.709 conversion of RGB values."""
    config = ocio.Config.CreateFromBuiltinConfig("cg-config-latest")
    processor = config.getProcessor(SRGB, LINEAR).getDefaultCPUProcessor()
    rgb = np.ascontiguousarray(values, dtype=np.float32).copy()
    processor.applyRGB(rgb)
    return rgb


def write_png(path, array):
    Image.fromarray(np.asarray(array, dtype=np.uint8)).save(path)
    return path


def listing(folder):
    return sorted(os.listdir(folder))


# --- colour -------------------------------------------------------------------

def test_8bit_srgb_png_matches_pyopencolorio_for_all_code_values(tmp_path):
    codes = np.arange(256, dtype=np.uint8)
    image = np.stack([codes, codes[::-1], np.roll(codes, 77)], axis=-1)[None]
    texture = source_image.load_texture(write_png(tmp_path / "ramp.png", image))
    assert texture.colorspace == SRGB and texture.alpha == "none"
    expected = ocio_srgb_to_linear(image / 255.0)
    assert texture.pixels.dtype == np.float32 and texture.pixels.shape == (1, 256, 3)
    assert np.abs(texture.pixels - expected).max() < 1e-4
    assert texture.pixels[0, 128, 0] == pytest.approx(((128 / 255 + 0.055) / 1.055) ** 2.4, abs=1e-5)


def test_8bit_srgb_png_matches_pyopencolorio_on_a_real_image(tmp_path):
    image = skimage.data.astronaut()
    texture = source_image.load_texture(write_png(tmp_path / "astronaut.png", image))
    expected = ocio_srgb_to_linear(image.reshape(-1, 3) / 255.0).reshape(image.shape)
    assert np.abs(texture.pixels - expected).max() < 1e-4


def test_colour_space_names_and_defaults(tmp_path):
    image = np.arange(48, dtype=np.uint8).reshape(4, 4, 3) * 5
    path = write_png(tmp_path / "data.png", image)
    for name in ("Non-Color", "Raw", "Linear", "Linear Rec.709"):
        texture = source_image.load_texture(path, colorspace=name)
        np.testing.assert_allclose(texture.pixels, image / 255.0, atol=1e-6)
    srgb = source_image.load_texture(path, colorspace="sRGB").pixels
    np.testing.assert_allclose(srgb, source_image.load_texture(path).pixels)
    assert not np.allclose(srgb, image / 255.0, atol=1e-3)
    with pytest.raises(source_image.TextureError,
                       match=r"data\.png.*unknown colour space 'Bogus'"):
        source_image.load_texture(path, colorspace="Bogus")


def test_float_exr_is_read_as_linear_unchanged(tmp_path):
    values = np.random.default_rng(3).random((5, 6, 3), dtype=np.float32) * 4
    exr.write(tmp_path / "lin.exr", values, {"kind": "test"}, compression="none")
    texture = source_image.load_texture(tmp_path / "lin.exr")
    assert texture.colorspace == LINEAR
    np.testing.assert_array_equal(texture.pixels, values)


def test_rgba_png_is_premultiplied_after_linearisation(tmp_path):
    rng = np.random.default_rng(4)
    image = rng.integers(0, 256, (6, 7, 4), dtype=np.uint8)
    image[0, 0] = (255, 128, 0, 0)  # transparent texel with colour: must become 0
    path = write_png(tmp_path / "rgba.png", image)
    texture = source_image.load_texture(path)
    assert texture.alpha == "straight" and texture.source_channels == 4
    alpha = image[..., 3:] / 255.0
    expected_rgb = ocio_srgb_to_linear(image[..., :3].reshape(-1, 3) / 255.0).reshape(6, 7, 3)
    np.testing.assert_allclose(texture.pixels[..., 3:], alpha, atol=1e-6)
    np.testing.assert_allclose(texture.pixels[..., :3], expected_rgb * alpha, atol=1e-4)
    assert np.all(texture.pixels[0, 0] == 0)
    dropped = source_image.load_texture(path, alpha="none")
    assert dropped.pixels.shape == (6, 7, 3)
    np.testing.assert_allclose(dropped.pixels, expected_rgb, atol=1e-4)
    # Declared premultiplied: colour is un-premultiplied around the conversion.
    premul = source_image.load_texture(path, alpha="premultiplied").pixels
    a = image[..., 3:] / 255.0
    straight = np.where(a > 0, image[..., :3] / 255.0 / np.maximum(a, 1e-9), image[..., :3] / 255.0)
    want = ocio_srgb_to_linear(straight.reshape(-1, 3)).reshape(6, 7, 3) * np.where(a > 0, a, 1)
    np.testing.assert_allclose(premul[..., :3], want, atol=1e-4)


def test_grey_alpha_png_becomes_rgba(tmp_path):
    image = np.array([[[200, 255], [100, 51]]], dtype=np.uint8)
    texture = source_image.load_texture(write_png(tmp_path / "la.png", image),
                                        colorspace="Non-Color")
    assert texture.pixels.shape == (1, 2, 4) and texture.source_channels == 2
    np.testing.assert_allclose(texture.pixels[0, 1], [100 / 255 * 0.2] * 3 + [0.2], atol=1e-6)


# --- levels -------------------------------------------------------------------

def brute_force_level(level0, w, h):
    """Average of the box reconstruction over each cell, on an exact common grid."""
    height, width = level0.shape[:2]
    nx, ny = math.lcm(width, w), math.lcm(height, h)
    fine = np.repeat(np.repeat(level0.astype(np.float64), ny // height, 0), nx // width, 1)
    return fine.reshape(h, ny // h, w, nx // w, -1).mean(axis=(1, 3))


@pytest.mark.parametrize("shape", [(23, 37), (3, 5), (7, 1), (1, 6), (12, 10)])
def test_levels_are_exact_area_averages(shape):
    level0 = np.random.default_rng(5).random(shape + (3,), dtype=np.float32)
    levels = box_pyramid.build_levels(level0)
    h, w = shape
    assert len(levels) == 1 + math.ceil(math.log2(max(w, h))) if max(w, h) > 1 else len(levels) == 1
    for n, level in enumerate(levels):
        size = (max(1, math.ceil(h / 2 ** n)), max(1, math.ceil(w / 2 ** n)))
        assert level.shape == size + (3,) and level.dtype == np.float32
        np.testing.assert_allclose(level.mean(axis=(0, 1)), level0.mean(axis=(0, 1)), atol=1e-6)
        np.testing.assert_allclose(level, brute_force_level(level0, size[1], size[0]), atol=1e-6)
    assert levels[-1].shape[:2] == (1, 1)


def test_power_of_two_levels_are_2x2_averages():
    level0 = np.random.default_rng(6).random((16, 64, 4), dtype=np.float32)
    levels = box_pyramid.build_levels(level0)
    assert [level.shape[:2] for level in levels] == [(16, 64), (8, 32), (4, 16), (2, 8),
                                                     (1, 4), (1, 2), (1, 1)]
    for fine, coarse in zip(levels, levels[1:]):
        if fine.shape[0] > 1:
            fine = (fine[0::2] + fine[1::2]) / 2
        np.testing.assert_allclose(coarse, (fine[:, 0::2] + fine[:, 1::2]) / 2, atol=1e-7)


# --- atlas --------------------------------------------------------------------

def test_atlas_layout_formula():
    layout = osl_atlas.atlas_layout(37, 23, gutter=2)
    assert layout.rects == ((2, 2, 37, 23), (43, 2, 19, 12), (43, 18, 10, 6), (43, 28, 5, 3),
                            (43, 35, 3, 2), (43, 41, 2, 1), (43, 46, 1, 1))
    assert (layout.width, layout.height) == (37 + 19 + 8, 49)
    tall = osl_atlas.atlas_layout(4, 64, gutter=3)
    assert tall.height == (32 + 16 + 8 + 4 + 2 + 1) + 6 * 6 and tall.width == 4 + 2 + 12
    square = osl_atlas.atlas_layout(8, 8, gutter=0)
    assert (square.width, square.height) == (12, 8)
    one = osl_atlas.atlas_layout(1, 1, gutter=2)
    assert one.rects == ((2, 2, 1, 1),) and (one.width, one.height) == (1 + 1 + 8, 5)


PAD_MODES = {"repeat": "wrap", "extend": "edge", "clip": "constant", "mirror": "symmetric"}


@pytest.mark.parametrize("wrap", WRAPS)
def test_atlas_gutters_equal_wrap_mode_lookups(wrap):
    level0 = np.random.default_rng(7).random((11, 13, 3), dtype=np.float32) + 0.5
    levels = box_pyramid.build_levels(level0)
    g = 3
    atlas = osl_atlas.build_atlas(levels, wrap, gutter=g)
    layout = osl_atlas.atlas_layout(13, 11, gutter=g)
    assert atlas.shape == (layout.height, layout.width, 3)
    covered = np.zeros(atlas.shape[:2], bool)
    for level, (x, y, w, h) in zip(levels, layout.rects):
        expected = np.pad(level, ((g, g), (g, g), (0, 0)), mode=PAD_MODES[wrap])
        np.testing.assert_array_equal(atlas[y - g:y + h + g, x - g:x + w + g], expected)
        assert not covered[y - g:y + h + g, x - g:x + w + g].any(), "framed levels overlap"
        covered[y - g:y + h + g, x - g:x + w + g] = True
    assert np.all(atlas[~covered] == 0)


def test_mirror_gutter_wider_than_the_level():
    level = np.array([[[1.0], [2.0]]], dtype=np.float32)
    assert list(wrap_indices(2, 4, "mirror")) == [0, 1, 1, 0, 0, 1, 1, 0, 0, 1]
    assert list(wrap_indices(2, 3, "repeat")) == [1, 0, 1, 0, 1, 0, 1, 0]
    assert list(wrap_indices(2, 2, "clip")) == [-1, -1, 0, 1, -1, -1]
    atlas = osl_atlas.build_atlas([level, level[:, :1]], "mirror", gutter=4)
    assert list(atlas[4, :10, 0]) == [1, 2, 2, 1, 1, 2, 2, 1, 1, 2]


# --- files --------------------------------------------------------------------

@pytest.mark.parametrize("dtype", ["half", "float"])
def test_bake_and_read_round_trip(tmp_path, dtype):
    image = np.random.default_rng(8).integers(0, 256, (21, 30, 4), dtype=np.uint8)
    src = write_png(tmp_path / "src.png", image)
    fractions = []
    meta = osl_atlas.bake_mip(src, tmp_path / "out" / "mip.exr", "mirror", dtype=dtype,
                              progress=fractions.append)
    assert fractions[0] == 0 and fractions[-1] == 1 and fractions == sorted(fractions)
    levels, read_meta = osl_atlas.read_mip(tmp_path / "out" / "mip.exr")
    assert read_meta == meta
    assert (meta["kind"], meta["wrap"], meta["channels"], meta["alpha"]) == (
        "mip-atlas", "mirror", 4, "premultiplied")
    assert meta["source_hash"] == __import__("hashlib").sha256(open(src, "rb").read()).hexdigest()
    assert [tuple(r) for r in meta["level_rects"]] == list(osl_atlas.level_rects(meta))
    expected = box_pyramid.build_levels(source_image.load_texture(src).pixels)
    assert len(levels) == len(expected) == meta["levels"]
    for got, want in zip(levels, expected):
        assert got.dtype == np.float32
        if dtype == "float":
            np.testing.assert_array_equal(got, want)
        else:
            np.testing.assert_array_equal(got, want.astype(np.float16).astype(np.float32))
    assert listing(tmp_path / "out") == ["mip.exr"]


@pytest.mark.parametrize("shape", [(1, 1), (1, 9), (9, 1)])
def test_tiny_textures_bake(tmp_path, shape):
    image = np.full(shape + (3,), 180, dtype=np.uint8)
    image.flat[0] = 0
    src = write_png(tmp_path / "tiny.png", image)
    osl_atlas.bake_mip(src, tmp_path / "tiny.exr", "repeat", dtype="float")
    levels, meta = osl_atlas.read_mip(tmp_path / "tiny.exr")
    assert levels[0].shape == shape + (3,) and levels[-1].shape == (1, 1, 3)
    assert meta["levels"] == 1 + math.ceil(math.log2(max(shape)))
    np.testing.assert_allclose(levels[-1][0, 0], levels[0].mean(axis=(0, 1)), atol=1e-6)


def test_read_mip_refuses_other_and_inconsistent_files(tmp_path):
    exr.write(tmp_path / "other.exr", np.zeros((4, 4, 3), np.float32), {"kind": "weight-map"})
    with pytest.raises(exr.ExrError, match=r"other\.exr.*'weight-map'"):
        osl_atlas.read_mip(tmp_path / "other.exr")
    layout = osl_atlas.atlas_layout(4, 4)
    meta = {"kind": "mip-atlas", "width": 4, "height": 4, "channels": 3, "levels": 3,
            "gutter": 2, "wrap": "repeat", "level_rects": [[0, 0, 4, 4]] * 3}
    exr.write(tmp_path / "bad.exr", np.zeros((layout.height, layout.width, 3), np.float32), meta)
    with pytest.raises(exr.ExrError, match=r"bad\.exr.*level rects"):
        osl_atlas.read_mip(tmp_path / "bad.exr")
    meta["level_rects"] = [list(r) for r in layout.rects]
    exr.write(tmp_path / "size.exr", np.zeros((layout.height, layout.width + 1, 3), np.float32), meta)
    with pytest.raises(exr.ExrError, match=r"size\.exr.*layout needs"):
        osl_atlas.read_mip(tmp_path / "size.exr")


def bad_inputs(folder):
    """Each broken source, made on demand, with the message expected for it."""
    valid_png = folder / "valid.png"
    write_png(valid_png, np.random.default_rng(9).integers(0, 256, (64, 64, 3), dtype=np.uint8))
    data = valid_png.read_bytes()
    (folder / "truncated.png").write_bytes(data[:len(data) // 2])
    exr.write(folder / "valid.exr", np.random.default_rng(9).random((64, 64, 3), dtype=np.float32),
              {"kind": "test"})
    data = (folder / "valid.exr").read_bytes()
    (folder / "truncated.exr").write_bytes(data[:len(data) // 2])
    (folder / "empty.png").write_bytes(b"")
    (folder / "text.png").write_text("this is not a picture\n")
    (folder / "notes.xyz").write_text("unknown format\n")
    for name in ("valid.png", "valid.exr"):
        os.unlink(folder / name)
    return {
        "missing.png": "no such file",
        "empty.png": "empty",
        "text.png": "cannot read image",
        "truncated.png": "cannot read image",
        "truncated.exr": "cannot read image",
        "notes.xyz": "cannot read image",
    }


def test_bad_inputs_raise_texture_error_naming_the_file_and_write_nothing(tmp_path):
    sources = tmp_path / "src"
    sources.mkdir()
    cases = bad_inputs(sources)
    before = listing(sources)
    out = tmp_path / "out"
    out.mkdir()
    for name, message in cases.items():
        with pytest.raises(source_image.TextureError) as caught:
            osl_atlas.bake_mip(sources / name, out / "mip.exr", "repeat")
        assert str(sources / name) in str(caught.value) and message in str(caught.value)
        assert isinstance(caught.value, ValueError)
    assert listing(out) == [] and listing(sources) == before


def test_bad_arguments_are_refused_before_reading(tmp_path):
    src = write_png(tmp_path / "a.png", np.zeros((2, 2, 3), np.uint8))
    with pytest.raises(ValueError, match="wrap"):
        osl_atlas.bake_mip(src, tmp_path / "o.exr", "wobble")
    with pytest.raises(source_image.TextureError, match=r"a\.png.*alpha mode"):
        source_image.load_texture(src, alpha="sometimes")
    with pytest.raises(source_image.TextureError, match=r"a\.png.*OCIO config"):
        source_image.load_texture(src, ocio_config=tmp_path / "missing.ocio")
    assert listing(tmp_path) == ["a.png"]
