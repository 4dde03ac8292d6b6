# SPDX-License-Identifier: GPL-3.0-or-later
"""How a texture is read between texel centres: Blender's Image Texture interpolations.

Closest reads texel cells, Linear is bilinear, Cubic (and Smart) is Cycles' uniform
cubic B-spline. Each is a stack of unit boxes convolved per axis (1, 2 and 4), which
gives their variance and their Fourier transform sinc^boxes (docs/math.md,
"Magnification"). The filter, its NumPy mirror and the exact oracle read them here.
"""

import numpy as np

from . import constants

#: Unit boxes convolved per axis.
BOXES = {"closest": 1, "linear": 2, "cubic": 4}
#: Texels the kernel reaches on each side of the cell holding a point.
REACH = {"closest": 0, "linear": 1, "cubic": 2}
assert set(BOXES) == set(constants.RECON_CODES)


def check(reconstruction):
    """Refuse an unknown reconstruction with the list of valid ones."""
    if reconstruction not in BOXES:
        raise ValueError(f"unknown reconstruction {reconstruction!r}; choose one of "
                         f"{', '.join(BOXES)}")


def variance(reconstruction):
    """Per-axis variance of the reconstruction kernel, in texels^2 (1/12 per box)."""
    return BOXES[reconstruction] / 12.0


def weights(position, reconstruction):
    """Texels and weights of the reconstruction at texel-coordinate positions, per axis.

    Returns (first, weights (..., n)): texels first .. first + n - 1 carry the weights;
    n = 1 cells, 2 bilinear, 4 cubic B-spline (Cycles' SET_CUBIC_SPLINE_WEIGHTS).
    """
    position = np.asarray(position, dtype=np.float64)
    if reconstruction == "closest":
        return np.floor(position).astype(np.int64), np.ones(position.shape + (1,))
    shifted = position - 0.5
    base = np.floor(shifted)
    t = shifted - base
    if reconstruction == "linear":
        return base.astype(np.int64), np.stack([1.0 - t, t], axis=-1)
    u = 1.0 - t
    spline = np.stack([u**3, 3 * t**3 - 6 * t**2 + 4, -3 * t**3 + 3 * t**2 + 3 * t + 1, t**3],
                      axis=-1) / 6.0
    return base.astype(np.int64) - 1, spline


def srgb_encode(linear):
    """The sRGB transfer curve (``constants.SRGB_*``, shared with the shader), negative
    values as 0."""
    linear = np.maximum(linear, 0.0)
    return np.where(linear <= constants.SRGB_LINEAR_THRESHOLD, constants.SRGB_SLOPE * linear,
                    constants.SRGB_SCALE * linear ** (1 / constants.SRGB_GAMMA)
                    - constants.SRGB_OFFSET)


def srgb_decode(encoded):
    """Inverse of ``srgb_encode`` (Cycles' color_srgb_to_linear)."""
    encoded = np.maximum(encoded, 0.0)
    return np.where(encoded < constants.SRGB_ENCODED_THRESHOLD, encoded / constants.SRGB_SLOPE,
                    ((encoded + constants.SRGB_OFFSET) / constants.SRGB_SCALE) ** constants.SRGB_GAMMA)


def read_image(pixels, coords, interpolation, extension="repeat"):
    """Blender's Image Texture node reading ``pixels`` (H, W, C; the file's top row
    first) at UV ``coords`` (N, 2 or 3; v up): (color (N, 3), alpha (N,)), as Cycles
    reads it. ``interpolation`` closest, linear or cubic; ``extension`` a wrap mode
    (``wrap.WRAPS``; Clip reads texels outside as transparent black). One channel reads as
    grey, three with alpha 1 (what Cycles does with a data image)."""
    from .wrap import wrap_index
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    height, width, channels = pixels.shape
    coords = np.asarray(coords, dtype=np.float64)
    position = np.stack([coords[:, 0] * width, (1.0 - coords[:, 1]) * height], axis=-1)
    (fx, wx), (fy, wy) = (weights(position[:, k], interpolation) for k in (0, 1))
    out = np.zeros((coords.shape[0], channels))
    for b in range(wy.shape[-1]):
        j = wrap_index(fy + b, height, extension)
        for a in range(wx.shape[-1]):
            i = wrap_index(fx + a, width, extension)
            texels = pixels[np.maximum(j, 0), np.maximum(i, 0)].astype(np.float64)
            out += (wx[:, a] * wy[:, b] * ((i >= 0) & (j >= 0)))[:, None] * texels
    if channels < 3:
        return np.repeat(out[:, :1], 3, axis=1), np.ones(coords.shape[0])
    alpha = out[:, 3] if channels > 3 else np.ones(coords.shape[0])
    return out[:, :3], alpha
