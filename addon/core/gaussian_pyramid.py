# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path's levels: the texture blurred by Gaussians one Cubic read apart.

Level 0 is the texture's own texels, whose Cubic read (the cubic B-spline) has
variance 1/3 texel^2: Blender's Cubic look, the Linear look blurred a little. Level
``l >= 1`` holds the texture blurred by a Gaussian of variance ``2^(l - 1)`` level-0
texels^2, stored as cubic B-spline coefficients, so that one Cubic read of the Image
Texture node *is* that Gaussian-blurred texture (the cardinal spline of its samples).
Level ``l`` is sampled every ``2^(l // 2)`` texels: its deviation is 1 sample at odd
levels and 0.71 at even ones (level 2 every 2 texels: measured as exact as every texel
on test 2, for a quarter of its texels; docs/math.md section 8). ``node_filter`` blends the two levels around the variance a footprint
needs (docs/math.md, "The node path"); ``node_atlas`` packs them into one file.
"""

import math

import numpy as np

from .wrap import check as check_wrap
from .wrap import wrap_index

#: Level 0 holds the texels themselves: their Cubic read (the cubic B-spline) has this
#: variance, level-0 texels^2.
SOURCE_VARIANCE = 4.0 / 12.0
#: Level 1's Gaussian variance, level-0 texels^2; level l >= 1 has 2^(l - 1) times it.
GAUSSIAN_VARIANCE = 1.0
#: Taps of the truncated inverse B-spline filter on each side (0.268^10 = 1.9e-6).
_PREFILTER_REACH = 10


def level_step(level):
    """Level-0 texels per sample of ``level`` (before rounding sizes up)."""
    return 1 if level == 0 else 2 ** (level // 2)


def level_sizes(width, height):
    """(W_l, H_l) of every level: ceil(size / step); the last is the first 1 x 1 pair."""
    if width < 1 or height < 1:
        raise ValueError(f"bad texture size {width} x {height}")
    sizes, level = [], 0
    while True:
        step = level_step(level)
        size = (-(-width // step), -(-height // step))
        sizes.append(size)
        if size == (1, 1) and level >= 2 and level % 2 == 0:
            return sizes
        level += 1


def level_variance(level):
    """The variance that a Cubic read of ``level`` carries, level-0 texels^2."""
    level = np.asarray(level)
    gaussian = GAUSSIAN_VARIANCE * 2.0 ** (np.maximum(level, 1) - 1.0)
    out = np.where(level == 0, SOURCE_VARIANCE, gaussian)
    return float(out) if out.ndim == 0 else out


def _gaussian_taps(variance):
    """A normalised sampled Gaussian of ``variance`` (samples^2): (offsets, weights)."""
    if variance <= 0.0:
        return np.zeros(1, dtype=np.int64), np.ones(1)
    reach = max(1, int(math.ceil(4.0 * math.sqrt(variance))))
    n = np.arange(-reach, reach + 1)
    w = np.exp(-0.5 * n * n / variance)
    return n, w / w.sum()


def _prefilter_taps():
    """The inverse of the sampled cubic B-spline (1, 4, 1) / 6, truncated: convolved with
    it, samples become the coefficients whose B-spline passes through them."""
    pole = math.sqrt(3.0) - 2.0
    n = np.arange(-_PREFILTER_REACH, _PREFILTER_REACH + 1)
    w = (6.0 * pole / (1.0 - pole * pole)) * pole ** np.abs(n) * -1.0
    return n, w / w.sum()


def _convolve(values, taps, axis, wrap):
    """``values`` convolved along ``axis`` with (offsets, weights), extended per ``wrap``."""
    offsets, weights = taps
    size = values.shape[axis]
    reach = int(np.abs(offsets).max())
    index = wrap_index(np.arange(-reach, size + reach), size, wrap)
    padded = np.take(values, np.maximum(index, 0), axis=axis)
    if wrap == "clip":
        shape = [1] * values.ndim
        shape[axis] = index.size
        padded = padded * (index >= 0).reshape(shape)
    out = np.zeros_like(values)
    for offset, weight in zip(offsets, weights):
        out += weight * np.take(padded, np.arange(size) + reach + offset, axis=axis)
    return out


def _resample(values, new_size, axis, wrap):
    """Sample ``values`` at the centres of ``new_size`` equal cells of the same extent
    (linear interpolation; pairs are averaged when the size halves exactly)."""
    size = values.shape[axis]
    if new_size == size:
        return values
    centres = (np.arange(new_size) + 0.5) * (size / new_size) - 0.5
    base = np.floor(centres).astype(np.int64)
    frac = centres - base
    shape = [1] * values.ndim
    shape[axis] = new_size
    frac = frac.reshape(shape)
    lo, hi = (wrap_index(base + k, size, wrap) for k in (0, 1))
    pick = lambda i: np.take(values, np.maximum(i, 0), axis=axis) * (i >= 0).reshape(shape)
    return (1.0 - frac) * pick(lo) + frac * pick(hi)


def _resample_variance(size, new_size):
    """Variance (in old samples^2) that ``_resample`` adds: t (1 - t) averaged."""
    if new_size == size:
        return 0.0
    frac = np.mod((np.arange(new_size) + 0.5) * (size / new_size) - 0.5, 1.0)
    return float(np.mean(frac * (1.0 - frac)))


def bake_levels(pixels, wrap, report=None):
    """The node path's levels of an (H, W, C) float texture, float32, finest first: the
    texels (level 0), then B-spline coefficients of the texture blurred by Gaussians of
    variance ``level_variance(l)``.

    Channel by channel and level by level, so the peak is a few copies of one channel.
    """
    check_wrap(wrap)
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    height, width, channels = pixels.shape
    sizes = level_sizes(width, height)
    levels = [np.zeros((h, w, channels), dtype=np.float32) for w, h in sizes]
    prefilter = _prefilter_taps()
    for c in range(channels):
        samples = np.asarray(pixels[:, :, c], dtype=np.float32)
        levels[0][:, :, c] = samples
        have = 0.0  # Gaussian variance the samples carry, level-0 texels^2
        for level, (w, h) in enumerate(sizes[1:], start=1):
            step_x, step_y = width / w, height / h
            prev_h, prev_w = samples.shape
            # Blur on the previous grid, leaving room for what resampling adds.
            for axis, step, old, new in ((1, step_x, prev_w, w), (0, step_y, prev_h, h)):
                old_step = (width if axis == 1 else height) / old
                need = (level_variance(level) - have) / (old_step * old_step)
                need -= _resample_variance(old, new)
                if need > 1e-12:
                    samples = _convolve(samples, _gaussian_taps(need), axis, wrap)
                samples = _resample(samples, new, axis, wrap)
            have = level_variance(level)
            coeffs = _convolve(_convolve(samples, prefilter, 1, wrap), prefilter, 0, wrap)
            levels[level][:, :, c] = coeffs
            if report:
                report(c * len(sizes) + level + 1, channels * len(sizes))
    return levels
