# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path's levels: the texture blurred by Gaussians one Cubic read apart.

Level 0 is the texture's own texels, whose Cubic read (the cubic B-spline) has
variance 1/3 texel^2: Blender's Cubic look, the Linear look blurred a little. Level
``l >= 1`` holds the texture blurred by a Gaussian of variance ``2^(l - 1)`` level-0
texels^2, stored as cubic B-spline coefficients, so that one Cubic read of the Image
Texture node *is* that Gaussian-blurred texture (the cardinal spline of its samples).
Level ``l`` is sampled every ``2^(l // 2)`` texels: its deviation is 1 sample at odd
levels and 0.71 at even ones (level 2 every 2 texels: measured as exact as every texel
on test 2, for a quarter of its texels; docs/math.md section 8). ``node_filter`` blends
the two levels around the variance a footprint needs (docs/math.md, "The node path");
``node_atlas`` packs them into one file.
"""

import math

import numpy as np

from . import threads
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
    return 2 ** (level // 2)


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


#: Values per block of rows a convolution works on: small enough to stay in cache.
_BLOCK_VALUES = 1 << 18


def _row_blocks(height, width, extra=0):
    """(first, end) row ranges of about ``_BLOCK_VALUES`` values, covering 0 .. height;
    at least ``extra`` rows each (the rows a block reads beside it)."""
    rows = max(1, extra, _BLOCK_VALUES // width)
    return [(y, min(y + rows, height)) for y in range(0, height, rows)]


def _in_blocks(work, blocks):
    """``work(first, end)`` for every block, on the pool's threads when there are several;
    the results in block order."""
    if len(blocks) < 4:
        return [work(*block) for block in blocks]
    return list(threads.pool().map(lambda block: work(*block), blocks))


def _extended(values, first, end, reach, axis, wrap):
    """Rows ``first`` .. ``end`` of a 2-D ``values``, extended per ``wrap`` by ``reach``
    samples on each side along ``axis`` (0: rows ``first - reach`` .. ``end + reach``;
    1: columns); Clip's samples beyond the edge are 0."""
    size = values.shape[axis]
    if axis == 0:
        index = wrap_index(np.arange(first - reach, end + reach), size, wrap)
        rows = np.take(values, np.maximum(index, 0), axis=0)
        if wrap == "clip":
            rows[index < 0] = 0.0
        return rows
    index = wrap_index(np.arange(-reach, size + reach), size, wrap)
    rows = np.empty((end - first, size + 2 * reach), dtype=values.dtype)
    rows[:, reach:reach + size] = values[first:end]
    for side in (slice(0, reach), slice(reach + size, None)):
        rows[:, side] = np.take(values[first:end], np.maximum(index[side], 0), axis=1)
        if wrap == "clip":
            rows[:, side][:, index[side] < 0] = 0.0
    return rows


def _taps_into(out, extended, taps, axis):
    """``out`` = the sum over taps of weight x ``extended`` shifted by the tap's offset
    along ``axis``, added in tap order from 0 (each weight in the values' precision).
    Along x the rows are taken as one run of values (the sums that straddle two rows
    are dropped): a whole contiguous array is several times faster to multiply than
    the same values as a slice of every row."""
    offsets, weights = taps
    reach = int(np.abs(offsets).max())
    kind = extended.dtype.type
    if axis == 1:
        extended = np.ascontiguousarray(extended)
        rows, padded = extended.shape
        values = extended.reshape(-1)
        size = values.size - 2 * reach
        total = np.zeros(rows * padded, dtype=out.dtype)
        product = np.empty(size, dtype=out.dtype)
        for offset, weight in zip(offsets, weights):
            start = reach + int(offset)
            np.multiply(values[start:start + size], kind(weight), out=product)
            total[:size] += product
        out[...] = total.reshape(rows, padded)[:, :out.shape[1]]
        return out
    size = out.shape[0]
    product = np.empty_like(out)
    out[...] = 0.0
    for offset, weight in zip(offsets, weights):
        start = reach + int(offset)
        np.multiply(extended[start:start + size], kind(weight), out=product)
        out += product
    return out


def _convolve(values, taps, axis, wrap):
    """A 2-D ``values`` convolved along ``axis`` with (offsets, weights), extended per
    ``wrap``: block by block of rows, on the pool's threads."""
    out = np.empty_like(values)
    reach = int(np.abs(taps[0]).max())
    height, width = values.shape

    def work(first, end):
        _taps_into(out[first:end], _extended(values, first, end, reach, axis, wrap), taps, axis)

    _in_blocks(work, _row_blocks(height, width + 2 * reach, 2 * reach if axis == 0 else 0))
    return out


def _prefiltered_blocks(samples, wrap, finish):
    """``finish(block)`` of each (first row, rows) block of the B-spline coefficients of a
    2-D ``samples`` (the prefilter along x, then y), top first, computed on the pool's
    threads a few blocks ahead: the rows along x are computed with the rows around each
    block, so that no whole-level intermediate is held."""
    taps = _prefilter_taps()
    reach = int(np.abs(taps[0]).max())
    height, width = samples.shape

    def work(block):
        first, end = block
        rows = _extended(samples, first, end, reach, 0, wrap)
        along_x = _taps_into(np.empty_like(rows), _extended(rows, 0, rows.shape[0], reach, 1,
                                                            wrap), taps, 1)
        return finish((first, _taps_into(np.empty((end - first, width), dtype=samples.dtype),
                                         along_x, taps, 0)))

    yield from threads.in_order(work, _row_blocks(height, width + 2 * reach, 2 * reach))


def _resample(values, new_size, axis, wrap):
    """Sample ``values`` at the centres of ``new_size`` equal cells of the same extent
    (linear interpolation, float64; pairs are averaged when the size halves exactly):
    block by block of rows, on the pool's threads."""
    size = values.shape[axis]
    if new_size == size:
        return values
    centres = (np.arange(new_size) + 0.5) * (size / new_size) - 0.5
    base = np.floor(centres).astype(np.int64)
    frac = centres - base
    taps = [(wrap_index(base + k, size, wrap), weight) for k, weight in enumerate((1.0 - frac,
                                                                                   frac))]
    shape = list(values.shape)
    shape[axis] = new_size
    out = np.empty(shape, dtype=np.float64)

    def pick(block, index, axis):
        """``block`` at ``index`` along ``axis``: a strided view when the indices step
        evenly (a size halved exactly: every other sample), a gathered copy otherwise."""
        step = int(index[1] - index[0]) if index.size > 1 else 1
        if index.min() >= 0 and step > 0 and np.array_equal(
                index, index[0] + step * np.arange(index.size)):
            chosen = slice(int(index[0]), int(index[-1]) + 1, step)
            return block[chosen] if axis == 0 else block[:, chosen]
        picked = np.take(block, np.maximum(index, 0), axis=axis)
        if index.min() < 0:  # Clip's samples beyond the edge
            picked *= (index >= 0)[:, None] if axis == 0 else index >= 0
        return picked

    def work(first, end):
        rows = out[first:end]
        for k, (index, weight) in enumerate(taps):
            if axis == 0:
                index, weight = index[first:end], weight[first:end, None]
                picked = pick(values, index, 0)
            else:
                picked = pick(values[first:end], index, 1)
            if k == 0:
                np.multiply(weight, picked, out=rows)
            else:
                rows += np.multiply(weight, picked)

    _in_blocks(work, _row_blocks(shape[0], shape[1]))
    return out


def _resample_variance(size, new_size):
    """Variance (in old samples^2) that ``_resample`` adds: t (1 - t) averaged."""
    if new_size == size:
        return 0.0
    frac = np.mod((np.arange(new_size) + 0.5) * (size / new_size) - 0.5, 1.0)
    return float(np.mean(frac * (1.0 - frac)))


def channel_levels(samples, wrap, report=None, finish=None):
    """Yield (level, blocks) of one channel's levels (a 2-D float32 ``samples``: level
    0's texels, which level 0 holds itself), finest first: the blocks are
    ``finish(level, (first row, B-spline coefficients))`` (default: the block itself),
    made on the pool's threads a few blocks ahead of the one taken; each level's blocks
    must be taken before the next level is asked for. Only the samples of the level in
    hand are held whole (and, while a level is made, the next one's)."""
    finish = finish or (lambda level, block: block)
    height, width = samples.shape
    sizes = level_sizes(width, height)
    yield 0, threads.in_order(lambda block: finish(0, (block[0], samples[block[0]:block[1]])),
                              _row_blocks(height, width))
    have = 0.0  # Gaussian variance the samples carry, level-0 texels^2
    for level, (w, h) in enumerate(sizes[1:], start=1):
        # Blur on the previous grid, leaving room for what resampling adds.
        for axis, old, new in ((1, samples.shape[1], w), (0, samples.shape[0], h)):
            old_step = (width if axis == 1 else height) / old
            need = (level_variance(level) - have) / (old_step * old_step)
            need -= _resample_variance(old, new)
            if need > 1e-12:
                samples = _convolve(samples, _gaussian_taps(need), axis, wrap)
            samples = _resample(samples, new, axis, wrap)
        have = level_variance(level)
        yield level, _prefiltered_blocks(samples, wrap, lambda block, level=level:
                                         finish(level, block))
        if report:
            report(level, len(sizes))


def bake_levels(pixels, wrap, report=None):
    """The node path's levels of an (H, W, C) float texture, float32, finest first: the
    texels (level 0), then B-spline coefficients of the texture blurred by Gaussians of
    variance ``level_variance(l)``.

    Channel by channel and level by level (``channel_levels``), so the peak beyond the
    levels is a few copies of one channel.
    """
    check_wrap(wrap)
    pixels = np.asarray(pixels)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    height, width, channels = pixels.shape
    sizes = level_sizes(width, height)
    levels = [np.zeros((h, w, channels), dtype=np.float32) for w, h in sizes]
    for c in range(channels):
        plane = np.ascontiguousarray(pixels[:, :, c], dtype=np.float32)
        progress = report and (lambda level, count, c=c: report(c * count + level + 1,
                                                                channels * count))
        for level, blocks in channel_levels(plane, wrap, progress):
            for first, rows in blocks:
                levels[level][first:first + rows.shape[0], :, c] = rows
    return levels
