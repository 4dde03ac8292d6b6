# SPDX-License-Identifier: GPL-3.0-or-later
"""Issue 16: a data texture's samples average the shading, not shade the average.

A pixel converges to its filter's average of the *shading*. Shaded non-linearly (here
the texture to the 4th power, emitted), a data texture is read where each jittered
sample lands, so the mean of many renders is that average; the filtered value, shaded,
is darker (the power is convex). Against the exact expectation in NumPy: the texture
read as Blender reads it (bilinear, texel centres at half-integers, repeated), shaded,
and weighted as Cycles' N samples weight it — the first sample of every seed sits on the
pixel centre (as the only one does at 1 spp), the others follow the Blackman-Harris 1.5
filter, so the expectation is centre / N + (1 - 1/N) x the filter's average (measured:
RMS z 1.05 against it, 2.8 against the filter's average alone, at 4 spp). At 1 spp the
add-on moves that one read where a jittered sample would land (``core.jitter``): the
expectation is then the filter's average itself, and a flat field stays flat, frame
after frame, with noise that has no pattern in space or time.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
import skimage.data
from PIL import Image

from ewa_texture_filter.core import kernels

JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender", "shading_mean_job.py")
#: 16 texels per pixel, 4 samples: on the OSL path each sample's kernel (the pixel's scaled
#: by 4^(-1/3)) then still spans texels, so filtering data there would show
RES, UV_TILES, EXPONENT, SEEDS, SPP = 16, 0.5, 4.0, 24, 4


def bilinear_repeat(texels, x, y):
    """Blender's Linear read of ``texels`` (rows bottom-up) at texel coordinates x, y."""
    height, width = texels.shape
    x0, y0 = np.floor(x - 0.5), np.floor(y - 0.5)
    fx, fy = x - 0.5 - x0, y - 0.5 - y0
    x0, y0 = x0.astype(int) % width, y0.astype(int) % height
    x1, y1 = (x0 + 1) % width, (y0 + 1) % height
    return ((1 - fy) * ((1 - fx) * texels[y0, x0] + fx * texels[y0, x1])
            + fy * ((1 - fx) * texels[y1, x0] + fx * texels[y1, x1]))


def filter_average(texels, res=RES, uv_tiles=UV_TILES, steps=48, centre=False):
    """Each pixel's Blackman-Harris average of texel^EXPONENT, by quadrature over the
    filter's support (image rows top-down, as the EXR is read); ``centre``: the value
    at the pixel centre instead."""
    kernel = kernels.blackman_harris(1.5)
    reach = kernel.reach * kernel.radius_px
    offsets = (np.arange(steps) + 0.5) / steps * 2 * reach - reach
    dx, dy = (np.zeros((1, 1)),) * 2 if centre else np.meshgrid(offsets, offsets)
    weights = kernel.evaluate(dx / kernel.radius_px, dy / kernel.radius_px)
    weights /= weights.sum()
    rows, cols = np.meshgrid(np.arange(res), np.arange(res), indexing="ij")
    x = cols[..., None, None] + 0.5 + dx  # raster, pixels
    y = rows[..., None, None] + 0.5 + dy
    u = (x / res) * uv_tiles  # the plane fills the frame: UV 0 at the left and the bottom
    v = (1.0 - y / res) * uv_tiles
    height, width = texels.shape
    values = bilinear_repeat(texels, u * width, v * height) ** EXPONENT
    return np.einsum("ijab,ab->ij", values, weights)


def expected_shading(texels, samples):
    """Each pixel's expected texel^EXPONENT over Cycles' ``samples`` samples (module
    docstring): the centre's value / N plus (1 - 1/N) x the Blackman-Harris average."""
    centre = filter_average(texels, centre=True)
    return centre / samples + (1.0 - 1.0 / samples) * filter_average(texels)


def render_job(tmp_path, pixels, **job):
    """Run shading_mean_job.py on ``pixels`` (uint8, rows top-down) with ``job``'s
    settings over the module's; returns its result.json."""
    texture = tmp_path / "texture.png"
    Image.fromarray(pixels).save(texture)
    job = dict({"out_dir": str(tmp_path), "texture": str(texture), "res": RES,
                "uv_tiles": UV_TILES, "exponent": EXPONENT, "seeds": SEEDS, "spp": SPP,
                "preset": None}, **job)
    (tmp_path / "job.json").write_text(json.dumps(job))
    done = subprocess.run([sys.executable, JOB, str(tmp_path / "job.json")], capture_output=True,
                          text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads((tmp_path / "result.json").read_text())


def read(path):
    import OpenImageIO as oiio
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[..., 0].astype(np.float64)


@pytest.mark.parametrize("preset, spp", [(None, SPP), ("Reference", SPP), (None, 1),
                                         ("Reference", 1)],
                         ids=["node path", "OSL path", "node path 1 spp", "OSL path 1 spp"])
def test_data_read_where_samples_land_averages_the_shading_the_filter_does_not(tmp_path,
                                                                                 preset, spp):
    """The default preset's node path and the Reference preset's OSL script alike; at
    1 spp the one read is jittered, on both paths."""
    gravel = skimage.data.gravel()
    result = render_job(tmp_path, gravel, preset=preset, spp=spp)
    assert result["usage"]["class"] == "data"
    assert result["usage"]["feeds"] == ["Emission: Color (after Math)"]
    if spp == 1:
        assert result["path"] == "Blender's read where a jittered sample lands: data " \
            "(shading is not linear in it), 1 spp"
    elif preset is None:
        assert result["path"].startswith("Blender's read: data")
    else:
        assert result["path"].startswith("OSL script, data")
    if preset is None:
        assert result["filtered_path"].startswith("Node path")
    else:
        assert result["filtered_path"].startswith("OSL script (exact")

    texels = np.flipud(gravel).astype(np.float64) / 255.0
    exact = filter_average(texels) if spp == 1 else expected_shading(texels, spp)
    inner = (slice(1, -1), slice(1, -1))  # the border pixels' filters reach past the plane
    renders = np.stack([read(tmp_path / f"seed_{k}.exr")[inner] for k in range(SEEDS)])
    exact = exact[inner]
    mean = renders.mean(axis=0)
    error = renders.std(axis=0, ddof=1) / np.sqrt(SEEDS)
    # the frame's mean (the mean of many lookups) within 3 standard errors of the exact
    frame = renders.mean(axis=(1, 2))  # each render's mean over the frame
    frame_error = frame.std(ddof=1) / np.sqrt(SEEDS)
    bias = frame.mean() - exact.mean()
    assert abs(bias) <= 3 * frame_error, (bias, frame_error)
    # and each pixel within its own noise
    z = (mean - exact) / error
    assert np.sqrt(np.mean(z ** 2)) < 1.5, "pixels off their exact shading beyond their noise"
    if spp == 1:  # and not at the pixel centre, where Cycles' one sample sits
        centre = filter_average(texels, centre=True)[inner]
        assert np.sqrt(np.mean(((mean - centre) / error) ** 2)) > 3.0
    # the filtered value shaded (set to colour by hand, 1 spp) is darker, far beyond that
    filtered = read(tmp_path / "filtered.exr")[inner]
    assert filtered.mean() - exact.mean() < -20 * frame_error
    assert filtered.mean() < 0.9 * exact.mean()


#: The flat field: a one-texel checker of two values, seen ~11.3 texels to a pixel (no
#: whole number, so the pixel centres walk across the checker's phase: read there, the
#: frame shows a moiré of the two values and their blends).
FLAT_RES, FLAT_TEXELS, FLAT_UV_TILES, FRAMES = 24, 256, 24 * 11.3 / 256, 24


def _neighbour_correlation(residual):
    """Mean correlation of each frame's residual with its right and lower neighbours'."""
    pairs = [(residual[:, :, :-1], residual[:, :, 1:]), (residual[:, :-1, :], residual[:, 1:, :])]
    return [float(np.corrcoef(a.ravel(), b.ravel())[0, 1]) for a, b in pairs]


def test_data_at_one_sample_leaves_a_flat_field_flat_and_its_noise_without_pattern(tmp_path):
    """24 frames of an animation (Cycles' animated seed) at 1 spp on the default node
    path: their mean is the flat filter average everywhere (no fixed pattern), each
    frame's noise is uncorrelated between neighbouring pixels, and it changes from
    frame to frame (no flicker pattern, nothing stuck)."""
    checker = np.indices((FLAT_TEXELS, FLAT_TEXELS)).sum(axis=0) % 2
    pixels = np.where(checker == 1, 230, 77).astype(np.uint8)
    result = render_job(tmp_path, pixels, res=FLAT_RES, uv_tiles=FLAT_UV_TILES, spp=1,
                        seeds=0, frames=FRAMES)
    assert result["path"].startswith("Blender's read where a jittered sample lands")
    texels = pixels.astype(np.float64) / 255.0  # symmetric: no flip needed
    inner = (slice(1, -1), slice(1, -1))
    # under a filter ~48 texels wide the field's average is its mean over one period
    # (2 x 2 texels) of the shaded bilinear read, to well within the noise tested
    period = (np.arange(256) + 0.5) / 128.0
    px, py = np.meshgrid(period, period)
    exact = float(np.mean(bilinear_repeat(texels, px, py) ** EXPONENT))
    centre = filter_average(texels, FLAT_RES, FLAT_UV_TILES, centre=True)[inner]
    assert centre.std() > 0.3 * exact, "the pixel centres do not walk the checker"
    frames = np.stack([read(tmp_path / f"frame_{f}.exr")[inner] for f in range(1, FRAMES + 1)])
    residual = frames - exact
    # no fixed pattern: every pixel's mean over the frames within its noise of the field
    error = frames.std(axis=0, ddof=1) / np.sqrt(FRAMES)
    assert error.min() > 0.0, "a pixel reads the same in every frame"
    z = (frames.mean(axis=0) - exact) / error
    assert np.sqrt(np.mean(z ** 2)) < 1.5, "the frames' mean keeps a pattern"
    # no pattern in space: neighbours' noise uncorrelated
    assert all(abs(r) < 0.1 for r in _neighbour_correlation(residual))
    # no pattern in time: each frame's noise unlike the next frame's
    lag = np.corrcoef(residual[:-1].ravel(), residual[1:].ravel())[0, 1]
    assert abs(lag) < 0.1, lag
    # the noise is the field's own spread per read, the same in every frame
    per_frame = residual.std(axis=(1, 2))
    assert per_frame.max() < 1.5 * per_frame.min()
