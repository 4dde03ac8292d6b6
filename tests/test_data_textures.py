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
RMS z 1.05 against it, 2.8 against the filter's average alone, at 4 spp).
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


def expected_shading(texels, samples, steps=48):
    """Each pixel's expected texel^EXPONENT over Cycles' ``samples`` samples (module
    docstring): the centre's value / N plus (1 - 1/N) x the Blackman-Harris average, by
    quadrature over the filter's support (image rows top-down, as the EXR is read)."""
    kernel = kernels.blackman_harris(1.5)
    reach = kernel.reach * kernel.radius_px
    offsets = (np.arange(steps) + 0.5) / steps * 2 * reach - reach
    dx, dy = np.meshgrid(offsets, offsets)
    weights = kernel.evaluate(dx / kernel.radius_px, dy / kernel.radius_px)
    weights /= weights.sum()
    rows, cols = np.meshgrid(np.arange(RES), np.arange(RES), indexing="ij")
    x = cols[..., None, None] + 0.5 + dx  # raster, pixels
    y = rows[..., None, None] + 0.5 + dy
    u = (x / RES) * UV_TILES  # the plane fills the frame: UV 0 at the left and the bottom
    v = (1.0 - y / RES) * UV_TILES
    height, width = texels.shape
    values = bilinear_repeat(texels, u * width, v * height) ** EXPONENT
    centre = bilinear_repeat(texels, (cols + 0.5) / RES * UV_TILES * width,
                             (1.0 - (rows + 0.5) / RES) * UV_TILES * height) ** EXPONENT
    return centre / samples + (1.0 - 1.0 / samples) * np.einsum("ijab,ab->ij", values, weights)


def read(path):
    import OpenImageIO as oiio
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)[..., 0].astype(np.float64)


@pytest.mark.parametrize("preset", [None, "Reference"], ids=["node path", "OSL path"])
def test_data_read_where_samples_land_averages_the_shading_the_filter_does_not(tmp_path,
                                                                                 preset):
    """The default preset's node path and the Reference preset's OSL script alike."""
    gravel = skimage.data.gravel()
    texture = tmp_path / "gravel.png"
    Image.fromarray(gravel).save(texture)
    job = {"out_dir": str(tmp_path), "texture": str(texture), "res": RES, "uv_tiles": UV_TILES,
           "exponent": EXPONENT, "seeds": SEEDS, "spp": SPP, "preset": preset}
    (tmp_path / "job.json").write_text(json.dumps(job))
    done = subprocess.run([sys.executable, JOB, str(tmp_path / "job.json")], capture_output=True,
                          text=True, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((tmp_path / "result.json").read_text())
    assert result["usage"]["class"] == "data"
    assert result["usage"]["feeds"] == ["Emission: Color (after Math)"]
    if preset is None:
        assert result["path"].startswith("Blender's read: data")
        assert result["filtered_path"].startswith("Node path")
    else:
        assert result["path"].startswith("OSL script, data")
        assert result["filtered_path"].startswith("OSL script (exact")

    exact = expected_shading(np.flipud(gravel).astype(np.float64) / 255.0, SPP)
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
    # the filtered value shaded (set to colour by hand, 1 spp) is darker, far beyond that
    filtered = read(tmp_path / "filtered.exr")[inner]
    assert filtered.mean() - exact.mean() < -20 * frame_error
    assert filtered.mean() < 0.9 * exact.mean()
