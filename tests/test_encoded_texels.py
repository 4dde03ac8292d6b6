# SPDX-License-Identifier: GPL-3.0-or-later
"""The texels the node path's levels are built from when Cycles blends an sRGB texture
encoded (``core.encoded_texels``): against a dense quadrature of the node's own image."""

import numpy as np
import pytest

from ewa_texture_filter.core import cache, encoded_texels, gaussian_pyramid, reconstruction
from ewa_texture_filter.core.source_image import save_pixels
from ewa_texture_filter.core.wrap import WRAPS


def decoded(codes):
    return reconstruction.srgb_decode(np.asarray(codes) / 255.0).astype(np.float32)


def random_texels(shape, seed=27):
    return decoded(np.random.default_rng(seed).integers(0, 256, size=shape))


def node_image(texels, kind, n):
    """Cycles' read of the texels (one channel, repeat) at n x n points per texel:
    the encoded texels blended by ``kind``, then decoded."""
    encoded = reconstruction.srgb_encode(texels).astype(np.float32)
    height, width = encoded.shape
    offsets = (np.arange(n) + 0.5) / n - 0.5
    image = np.zeros((height * n, width * n))
    for a, fx in enumerate(offsets):
        along = encoded_texels._blend_axis(encoded, fx, kind, 1, "repeat")
        for b, fy in enumerate(offsets):
            image[b::n, a::n] = reconstruction.srgb_decode(
                encoded_texels._blend_axis(along, fy, kind, 0, "repeat"))
    return image


def blurred(image, variance, spacing=1.0):
    """A periodic image blurred by a Gaussian of ``variance`` texels^2 (``spacing``
    texels between its samples)."""
    frequencies = np.fft.fftfreq(image.shape[0], d=spacing)
    gain = np.exp(-2 * np.pi ** 2 * variance * frequencies ** 2)
    return np.real(np.fft.ifft2(np.fft.fft2(image) * gain[:, None] * gain[None, :]))


def relative_error(image, reference):
    return float(((image - reference) ** 2).sum() / (reference ** 2).sum())


@pytest.mark.parametrize("kind", ["linear", "cubic"])
def test_blurred_texels_are_the_node_image_blurred(kind):
    """What every level holds -- the texels blurred by a Gaussian of variance v, the
    node's reconstruction counted in v -- is the node's own image blurred by the rest:
    within 1/100 of the decoded texels' error at v = 1, 2 and 4 texels^2, with its mean."""
    texels = random_texels((16, 16))
    n = 32
    image = node_image(texels, kind, n)
    corrected = encoded_texels.node_texels(texels[:, :, None], kind, "repeat")[:, :, 0]
    assert corrected.mean() == pytest.approx(image.mean(), rel=2e-4)  # n's midpoint error
    assert texels.mean() > 1.15 * image.mean()  # what the decoded texels would converge to
    for variance in (1.0, 2.0, 4.0):
        reference = blurred(image, variance - reconstruction.variance(kind), 1.0 / n)
        reference = reference[n // 2::n, n // 2::n]
        error = relative_error(blurred(corrected, variance), reference)
        assert error < 0.01 * relative_error(blurred(texels, variance), reference), variance


def test_texels_without_differences_and_closest_reads_are_unchanged():
    flat = np.full((8, 8, 3), 0.3, dtype=np.float32)
    for kind in encoded_texels.BLENDING:
        assert np.allclose(encoded_texels.node_texels(flat, kind, "repeat"), flat, atol=1e-6)
    texels = random_texels((8, 8, 3))
    assert np.array_equal(encoded_texels.node_texels(texels, "closest", "repeat"), texels)
    with pytest.raises(ValueError, match="unknown reconstruction"):
        encoded_texels.node_texels(texels, "smart", "repeat")


@pytest.mark.parametrize("wrap", WRAPS)
def test_strips_are_the_whole_image(wrap, monkeypatch):
    """Strips of rows (a few texels here) give the bytes the whole image gives, with every
    wrap mode; alpha is kept, and an opaque alpha channel changes no colour (but with
    Clip, whose transparent border Cycles unpremultiplies before the decode)."""
    texels = random_texels((37, 23, 4))
    texels[:, :, :3] *= texels[:, :, 3:]
    whole = encoded_texels.node_texels(texels, "cubic", wrap)
    monkeypatch.setattr(encoded_texels, "STRIP_TEXELS", 23 * 5)
    assert np.array_equal(encoded_texels.node_texels(texels, "cubic", wrap), whole)
    assert np.array_equal(whole[:, :, 3], texels[:, :, 3])
    if wrap == "clip":
        return
    opaque = texels.copy()
    opaque[:, :, 3] = 1.0
    opaque[:, :, :3] = random_texels((37, 23, 3))
    assert np.allclose(encoded_texels.node_texels(opaque, "linear", wrap)[:, :, :3],
                       encoded_texels.node_texels(opaque[:, :, :3], "linear", wrap), atol=2e-6)


def test_levels_of_an_encoded_blend_keep_its_mean():
    """Every Gaussian level of the corrected texels has the node's mean (repeat), where
    the decoded texels' levels are 20 % brighter."""
    texels = random_texels((32, 32, 3))
    image_mean = np.mean([node_image(texels[:, :, c], "linear", 8).mean() for c in range(3)])
    levels = gaussian_pyramid.bake_levels(encoded_texels.node_texels(texels, "linear", "repeat"),
                                          "repeat")
    plain = gaussian_pyramid.bake_levels(texels, "repeat")
    for level, reference in zip(levels, plain):
        assert level.mean() == pytest.approx(image_mean, rel=2e-3)
        assert reference.mean() > 1.15 * image_mean


def test_cache_key_follows_the_encoded_blend(tmp_path):
    """An encoded blend is part of the node atlas's key (Linear and Cubic differ); without
    one, the key is the one it always was (no field added)."""
    path = save_pixels(str(tmp_path / "t.png"), np.zeros((4, 4, 3), dtype=np.uint8))
    plain = cache.node_atlas_key(path, "sRGB", "straight", "repeat")
    keys = {cache.node_atlas_key(path, "sRGB", "straight", "repeat", encoded_blend=kind)
            for kind in encoded_texels.BLENDING}
    assert len(keys | {plain}) == 3
    fields = cache._node_fields("sRGB", "straight", "repeat", None, None, "scanline")
    assert "encoded_blend" not in fields


def test_osl_atlas_keeps_its_texels_and_builds_coarser_levels_from_the_encoded_blend(tmp_path):
    """The OSL path's atlas: level 0 the decoded texels (the script blends them encoded
    where it magnifies), levels 1 and below the box means of ``node_texels``; without an
    encoded blend, the atlas it always was. Its cache key follows the blend too."""
    from ewa_texture_filter.core import box_pyramid, osl_atlas
    codes = np.random.default_rng(3).integers(0, 256, size=(32, 32, 3), dtype=np.uint8)
    path = save_pixels(str(tmp_path / "t.png"), codes)
    osl_atlas.bake_mip(path, str(tmp_path / "plain.exr"), "repeat", dtype="float")
    osl_atlas.bake_mip(path, str(tmp_path / "blend.exr"), "repeat", dtype="float",
                       encoded_blend="linear")
    plain, _ = osl_atlas.read_mip(str(tmp_path / "plain.exr"))
    blend, meta = osl_atlas.read_mip(str(tmp_path / "blend.exr"))
    assert meta["encoded_blend"] == "linear"
    assert np.array_equal(blend[0], plain[0])
    expected = box_pyramid.build_levels(encoded_texels.node_texels(plain[0], "linear", "repeat"))
    for level, reference, decoded_level in zip(blend[1:], expected[1:], plain[1:]):
        assert np.allclose(level, reference, atol=1e-6)
        assert decoded_level.mean() > 1.15 * level.mean()
    keys = {cache.texture_key(path, "sRGB", "straight", "repeat", encoded_blend=kind)
            for kind in (None,) + encoded_texels.BLENDING}
    assert len(keys) == 3
