# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path's filter: what the SVM node graph computes, in NumPy.

The node path (``addon/node_path.py`` builds it from Cycles' own nodes, so it runs on
every Cycles device) filters with a few *probes* rather than a texel walk
(docs/math.md, "The node path"):

- **Levels**: level 0 is the texture's own texels, whose Cubic read is their cubic
  B-spline (variance 1/3 texel^2: Blender's Cubic look, the Linear look blurred a little);
  level ``l >= 1`` holds the texture blurred by a Gaussian of variance ``2^(l - 1)``
  level-0 texels^2 (``level_sizes``, ``bake_levels``), stored as cubic B-spline
  coefficients, so that one Cubic read of the Image Texture node *is* that
  Gaussian-blurred texture (the cardinal spline of its samples). Level ``l >= 1`` is
  sampled every ``2^((l - 1) // 2)`` texels: its deviation stays 1 to 1.4 samples.
- **Footprint**: the pixel kernel's covariance in texture space is ``v_k J J^T``
  (``v_k`` its per-axis variance in pixels^2, equal in every direction for the
  square-symmetric filters Cycles has), plus the reconstruction's variance (the
  converted node's Closest, Linear or Cubic look). Its eigenvalues are the major and
  minor variances, its major eigenvector the probe line.
- **Read blur** ``b``: the minor variance, raised where the probes would stand
  further apart than ``PROBE_SPACING`` read deviations (no ripple, no aliasing:
  the result blurs along the minor axis instead). It is met by blending the two
  levels around it, weights matching the variance.
- **Probes**: K points along the major axis, evenly spaced over +-``PROBE_SPAN``
  deviations of the kernel's marginal along the pixel direction that maps to the
  major axis, weighted by that marginal (the separable Blackman-Harris differs along
  an axis and along a diagonal: the weights blend the two by sin^2(2 alpha)),
  spread so that their variance plus ``b`` is the major variance.
- **Magnified**: where the footprint's mean variance (the geometric mean of ``b`` and
  the major variance: its area) is below level 0's variance (1/3), the source node's
  own read at the centre (the look of the node it converted) is blended in; between 1/3
  and 1 the probes blend the texels' B-spline with level 1, so a footprint of a texel
  or two is the kernel's blur of the texels along both axes, not the node's point read.
  Driving the blend by ``b`` alone blended the point read into footprints magnified
  across but several texels long, which it does not blur along their length
  (docs/math.md §8, measured there).

``filter_lookups`` mirrors the graph lookup by lookup; tests compare renders with it.
"""

import contextlib
import math
import os
from dataclasses import dataclass

import numpy as np

from . import constants, reconstruction
from .wrap import check as check_wrap
from .wrap import wrap_index

#: Level 0 holds the texels themselves: their Cubic read (the cubic B-spline) has this
#: variance, level-0 texels^2.
SOURCE_VARIANCE = 4.0 / 12.0
#: Level 1's Gaussian variance, level-0 texels^2; level l >= 1 has 2^(l - 1) times it.
GAUSSIAN_VARIANCE = 1.0
#: The probes stand at most this many read deviations apart along the major axis.
PROBE_SPACING = constants.NODE_PROBE_SPACING
#: The probes cover +- this many deviations of the kernel's marginal.
PROBE_SPAN = constants.NODE_PROBE_SPAN
#: Taps of the truncated inverse B-spline filter on each side (0.268^10 = 1.9e-6).
_PREFILTER_REACH = 10


def level_step(level):
    """Level-0 texels per sample of ``level`` (before rounding sizes up)."""
    return 1 if level == 0 else 2 ** ((level - 1) // 2)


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


@dataclass(frozen=True)
class Layout:
    """Where each level sits in the node path's atlas: rects (x, y, w, h) in atlas pixels."""

    width: int
    height: int
    gutter: int
    rects: tuple


def atlas_layout(width, height, gutter=constants.ATLAS_GUTTER):
    """The three full-size levels in two rows (0 and 1, then 2 below 0), the coarser
    levels in pairs side by side below level 1, one pair per row: about 2 W x 2 H pixels
    (every level framed by its gutter)."""
    sizes = level_sizes(width, height)
    g = gutter
    (w0, h0), rest = sizes[0], sizes[1:]
    rects = [(g, g, w0, h0)]
    if rest:
        rects.append((w0 + 3 * g, g) + rest[0])
    if len(rest) > 1:
        rects.append((g, h0 + 3 * g) + rest[1])
    x0, y = w0 + 3 * g, max(h0, rest[0][1] if rest else 0) + 3 * g
    for pair in range(3, len(sizes), 2):
        x, row_height = x0, 0
        for w, h in sizes[pair:pair + 2]:
            rects.append((x, y, w, h))
            x += w + 2 * g
            row_height = max(row_height, h)
        y += row_height + 2 * g
    atlas_width = max(x + w for x, _, w, _ in rects) + g
    atlas_height = max(y + h for _, y, _, h in rects) + g
    return Layout(int(atlas_width), int(atlas_height), g, tuple(rects))


def build_atlas(levels, wrap, gutter=constants.ATLAS_GUTTER, dtype=np.float32):
    """The atlas array of ``levels`` with gutters filled per ``wrap``; the level table
    (N, 4): x, y, W_l, H_l of each level (float32, what the graph reads)."""
    from .mip import _frame  # the box atlas' gutter rule, shared
    height, width, channels = levels[0].shape
    layout = atlas_layout(width, height, gutter)
    atlas = np.zeros((layout.height, layout.width, channels), dtype=dtype)
    for level, (x, y, w, h) in zip(levels, layout.rects):
        atlas[y:y + h, x:x + w] = level
        _frame(atlas, (x, y, w, h), wrap, gutter)
    table = np.array(layout.rects, dtype=np.float32)
    return atlas, table


@dataclass(frozen=True)
class Probes:
    """K probe positions (in deviations of the kernel's marginal) and their weights
    along an axis and along a diagonal of the pixel."""

    positions: tuple
    axis_weights: tuple
    diagonal_weights: tuple

    @property
    def count(self):
        return len(self.positions)


def _marginal(kernel, positions, angle):
    """The kernel's marginal along the unit pixel direction at ``angle``, at ``positions``
    given in its own deviations (numerical line integrals; normalised to sum 1)."""
    sigma = math.sqrt(kernel.second_moment_px2())
    reach = kernel.reach * kernel.radius_px
    across = np.linspace(-reach, reach, 801)
    a = np.asarray(positions)[:, None] * sigma
    c, s = math.cos(angle), math.sin(angle)
    x, y = a * c - across * s, a * s + across * c
    w = kernel.evaluate(x / kernel.radius_px, y / kernel.radius_px).sum(axis=1)
    return w / w.sum()


def probes(kernel, count):
    """The probe pattern of ``count`` probes for ``kernel`` (midpoints over +-PROBE_SPAN)."""
    if count < 1:
        raise ValueError(f"probe count must be at least 1, got {count}")
    if count == 1:
        return Probes((0.0,), (1.0,), (1.0,))
    u = PROBE_SPAN * (2.0 * (np.arange(count) + 0.5) / count - 1.0)
    return Probes(tuple(u), tuple(_marginal(kernel, u, 0.0)),
                  tuple(_marginal(kernel, u, math.pi / 4.0)))


@dataclass(frozen=True)
class Footprints:
    """Per lookup: read variance, levels and blend, probe line and weights' blend."""

    read_variance: np.ndarray
    level: np.ndarray
    level_blend: np.ndarray
    magnified_blend: np.ndarray
    major: np.ndarray  # (N, 2) probe step per deviation, level-0 texels
    diagonal: np.ndarray  # sin^2(2 alpha) of the pixel direction of the major axis


def plan(J, kernel_variance, recon_variance, probes_, top_level,
         max_anisotropy=constants.DEFAULT_MAX_ANISOTROPY):
    """The graph's footprint arithmetic for N lookups: ``J`` (N, 2, 2) level-0 texels per
    pixel, ``kernel_variance`` the kernel's per-axis variance in pixels^2."""
    J = np.nan_to_num(np.asarray(J, dtype=np.float64), nan=0.0, posinf=constants.MAX_AXIS_TEXELS,
                      neginf=-constants.MAX_AXIS_TEXELS)
    J = np.clip(J, -constants.MAX_AXIS_TEXELS, constants.MAX_AXIS_TEXELS)
    a = J[:, 0, 0] ** 2 + J[:, 0, 1] ** 2
    c = J[:, 1, 0] ** 2 + J[:, 1, 1] ** 2
    b = J[:, 0, 0] * J[:, 1, 0] + J[:, 0, 1] * J[:, 1, 1]
    half_sum, half_diff = 0.5 * (a + c), 0.5 * (a - c)
    root = np.sqrt(half_diff * half_diff + b * b)
    lam1, lam2 = half_sum + root, np.maximum(half_sum - root, 0.0)
    # Major eigenvector at half the angle of (a - c, 2b): one atan2, as the graph does.
    angle = 0.5 * np.arctan2(2.0 * b, a - c)
    e1 = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    major_var = kernel_variance * lam1 + recon_variance
    minor_var = kernel_variance * lam2 + recon_variance
    minor_var = np.maximum(minor_var, major_var / (max_anisotropy * max_anisotropy))
    # Probe spread per unit of the pattern's own variance, and the no-ripple floor on b.
    K = probes_.count
    u = np.asarray(probes_.positions)
    spread = float(np.dot(probes_.axis_weights, u * u)) if K > 1 else 0.0
    if K > 1:
        gap = (u[1] - u[0]) ** 2 / (spread * PROBE_SPACING ** 2)
        floor = major_var * gap / (1.0 + gap)
    else:
        floor = major_var
    read_var = np.maximum(minor_var, floor)
    level, blend = level_blend(read_var, top_level)
    magnified = magnified_blend(np.sqrt(read_var * major_var), recon_variance)
    probe_var = np.maximum(major_var - np.maximum(read_var, SOURCE_VARIANCE), 0.0)
    step = np.sqrt(probe_var / spread) if K > 1 else np.zeros_like(probe_var)
    # The pixel direction that maps to the major axis: J^T e1, its angle to the pixel axes.
    pix = np.einsum("nij,ni->nj", J, e1)
    sin2 = 2.0 * pix[:, 0] * pix[:, 1] / np.maximum(pix[:, 0] ** 2 + pix[:, 1] ** 2, 1e-30)
    return Footprints(read_var, level, blend, magnified, e1 * step[:, None], sin2 * sin2)


def level_blend(read_var, top_level):
    """The level pair (l, l + 1) around the read variance and the blend between them
    whose mixture's variance is ``read_var``; as the graph computes it. Below 1 the pair
    is the texels (1/3) and level 1; from 1 on the Gaussian levels, 2^(l - 1) apart."""
    read_var = np.asarray(read_var, dtype=np.float64)
    gaussian = (read_var > GAUSSIAN_VARIANCE).astype(np.float64)
    octave = np.floor(np.log2(np.maximum(read_var / GAUSSIAN_VARIANCE, 1.0)))
    level = np.minimum(octave + gaussian, top_level - 1)
    low_gaussian = GAUSSIAN_VARIANCE * 2.0 ** (level - 1.0)
    low = gaussian * (low_gaussian - SOURCE_VARIANCE) + SOURCE_VARIANCE
    width = gaussian * (low_gaussian - (GAUSSIAN_VARIANCE - SOURCE_VARIANCE)) + \
        (GAUSSIAN_VARIANCE - SOURCE_VARIANCE)
    return level.astype(np.int64), np.clip((read_var - low) / width, 0.0, 1.0)


def magnified_blend(read_var, recon_variance):
    """The share of the filtered result at a footprint of mean variance ``read_var``;
    the rest is the source node's read at the centre (where the footprint is finer than
    the texels' B-spline). A Cubic source *is* the texels' B-spline: always 1."""
    read_var = np.asarray(read_var, dtype=np.float64)
    if recon_variance >= SOURCE_VARIANCE:
        return np.ones_like(read_var)
    return np.clip((read_var - recon_variance) / (SOURCE_VARIANCE - recon_variance), 0.0, 1.0)


def cubic_read(atlas, rect, position):
    """Cycles' Cubic read of the atlas at level-texel ``position`` (N, 2) of the level at
    ``rect`` (x, y, w, h; the caller wraps the position into the level)."""
    x0, y0 = rect[:, 0], rect[:, 1]
    (fx, wx), (fy, wy) = (reconstruction.weights(position[:, k], "cubic") for k in (0, 1))
    out = np.zeros((position.shape[0], atlas.shape[2]))
    h, w = atlas.shape[:2]
    for j in range(4):
        for i in range(4):
            ix = np.clip(fx + i + x0.astype(np.int64), 0, w - 1)
            iy = np.clip(fy + j + y0.astype(np.int64), 0, h - 1)
            out += (wx[:, i] * wy[:, j])[:, None] * atlas[iy, ix]
    return out


def wrap_position(position, size, wrap):
    """A level-texel position moved into the level per ``wrap`` (what the graph's
    Wrap, Ping-Pong and Clamp nodes do); Clip keeps it, the caller zeroes outside."""
    if wrap == "repeat":
        return position - size * np.floor(position / size)
    if wrap == "mirror":
        period = 2.0 * size
        m = position - period * np.floor(position / period)
        return np.where(m < size, m, period - m)
    if wrap == "extend":
        return np.clip(position, 0.0, size)
    return np.clip(position, -1.0, size + 1.0)


def filter_lookups(atlas, table, size, p0, J, kernel_variance, recon_variance, probes_,
                   wrap="repeat", source=None, max_anisotropy=constants.DEFAULT_MAX_ANISOTROPY):
    """The node graph's result for N lookups at level-0 texel positions ``p0`` (N, 2),
    x right, y down the rows; ``size`` (W, H); ``source(p0)`` the converted node's own
    read there (N, C) for the magnified blend, or None for the level-0 read alone."""
    p0 = np.asarray(p0, dtype=np.float64)
    foot = plan(J, kernel_variance, recon_variance, probes_, len(table) - 1, max_anisotropy)
    atlas = np.asarray(atlas, dtype=np.float64)
    W, H = size
    sums = [np.zeros((p0.shape[0], atlas.shape[2])) for _ in range(2)]
    w_axis, w_diag = np.asarray(probes_.axis_weights), np.asarray(probes_.diagonal_weights)
    for k, u in enumerate(probes_.positions):
        weight = w_axis[k] + foot.diagonal * (w_diag[k] - w_axis[k])
        position = p0 + u * foot.major
        for side in (0, 1):
            rect = table[foot.level + side].astype(np.float64)
            scaled = position * (rect[:, 2:4] / np.array([W, H]))
            wrapped = np.stack([wrap_position(scaled[:, a], rect[:, 2 + a], wrap)
                                for a in (0, 1)], axis=-1)
            value = cubic_read(atlas, rect, wrapped)
            if wrap == "clip":
                inside = np.all((scaled >= -1.0) & (scaled <= rect[:, 2:4] + 1.0), axis=1)
                value = value * inside[:, None]
            sums[side] += weight[:, None] * value
    blend = foot.level_blend[:, None]
    filtered = (1.0 - blend) * sums[0] + blend * sums[1]
    if source is None:
        return filtered
    m = foot.magnified_blend[:, None]
    return (1.0 - m) * source(p0) + m * filtered


def source_read(texture, wrap, interpolation):
    """The converted node's own read of an (H, W, C) texture at level-0 texel positions:
    what Blender's Image Texture node returns there (for ``filter_lookups``' source)."""
    texture = np.asarray(texture, dtype=np.float64)
    height, width = texture.shape[:2]
    zero = np.zeros(texture.shape[2])

    def read(p):
        (fx, wx), (fy, wy) = (reconstruction.weights(p[:, k], interpolation) for k in (0, 1))
        out = np.zeros((p.shape[0], texture.shape[2]))
        for b in range(wy.shape[-1]):
            for a in range(wx.shape[-1]):
                i, j = wrap_index(fx + a, width, wrap), wrap_index(fy + b, height, wrap)
                texels = np.where(((i < 0) | (j < 0))[:, None], zero,
                                  texture[np.maximum(j, 0), np.maximum(i, 0)])
                out += (wx[:, a] * wy[:, b])[:, None] * texels
        return out

    return read


#: EXR ``kind`` of the node path's atlas and of its level table.
KIND = "node-atlas"
TABLE_KIND = "node-table"
#: The node atlases' compression: none. Cycles reads an Image Texture node's whole file at
#: every render session (no texture cache), so a compressed atlas is decoded again for
#: each F12 render and each frame of an animation: a 2048² photo's atlas reads in 95 ms
#: uncompressed against 324 ms as zips, for 2.2x the bytes (docs/mip-layout.md). The OSL
#: path's atlas stays zips: OIIO's texture system reads only the blocks its lookups need.
ATLAS_COMPRESSION = "none"


def table_path(atlas_path):
    """Where a node atlas's level table is: beside it, named after it."""
    return os.path.splitext(os.fspath(atlas_path))[0] + "-levels.exr"


def _atlas_of(path, wrap, colorspace, alpha, ocio_config, report):
    """(atlas float16, level table, (width, height, channels)) of the image at ``path``."""
    from . import mip
    texture = mip.load_texture(path, colorspace=colorspace, ocio_config=ocio_config, alpha=alpha)
    pixels = texture.pixels
    height, width, channels = pixels.shape
    levels = bake_levels(pixels, wrap, report=report)
    del pixels, texture
    atlas, table = build_atlas(levels, wrap, dtype=np.float16)
    return atlas, table, (width, height, channels)


def bake_atlas(path, out_path, wrap, colorspace=None, alpha=None, ocio_config=None,
               compression=ATLAS_COMPRESSION, progress=None, extra_meta=None):
    """Bake the node path's atlas of the image at ``path`` into ``out_path`` and its level
    table beside it (``table_path``), both written atomically, the table first. Returns
    the atlas metadata. The source is read as ``mip.load_texture`` reads it (scene
    linear, premultiplied alpha)."""
    from . import exr
    check_wrap(wrap)
    report = progress or (lambda fraction: None)
    report(0.0)
    atlas, table, (width, height, channels) = _atlas_of(
        path, wrap, colorspace, alpha, ocio_config, lambda done, total: report(0.8 * done / total))
    meta = dict(extra_meta or {}, kind=KIND, width=width, height=height, channels=channels,
                levels=len(table), gutter=constants.ATLAS_GUTTER, wrap=wrap,
                atlas_width=atlas.shape[1], atlas_height=atlas.shape[0],
                source=os.fspath(path))
    table_meta = exr.write(table_path(out_path), table[None, :, :],
                           dict(extra_meta or {}, kind=TABLE_KIND), compression="none")
    meta["table_hash"] = table_meta["content_hash"]
    report(0.9)
    written = exr.write(out_path, atlas, meta, compression=compression)
    report(1.0)
    return written


#: The tile token of a UDIM atlas set's file names, as Blender spells it.
TILE_TOKEN = "<UDIM>"


class TileSizeError(ValueError):
    """UDIM tiles of different sizes: the node path reads every tile with one layout."""


def tile_atlas_path(template, number):
    """The atlas file of tile ``number`` in a set named by ``template`` (``TILE_TOKEN``)."""
    return template.replace(TILE_TOKEN, str(int(number)))


def bake_tile_atlases(tiles, template, out_table, wrap, colorspace=None, alpha=None,
                      ocio_config=None, compression=ATLAS_COMPRESSION, progress=None,
                      extra_meta=None):
    """Bake the node-path atlas of each UDIM tile ({tile number: image path}) into
    ``tile_atlas_path(template, number)``, and their one level table into ``out_table``
    (written last, its metadata naming every tile). Cycles picks a tile's file where the
    graph adds the tile's column and row to its atlas coordinates, so the tiles must share
    one layout: one size (``TileSizeError`` otherwise, before anything is written); a tile
    that fails to bake takes the tiles written before it away. Returns the table's
    metadata, which carries what the graph is built from (size, levels, wrap, channels:
    the largest)."""
    from . import exr, mip, udim
    check_wrap(wrap)
    if not tiles:
        raise ValueError("a UDIM atlas set needs at least one tile")
    if TILE_TOKEN not in os.fspath(template):
        raise ValueError(f"{template}: a tile atlas template needs the {TILE_TOKEN} token")
    numbers = sorted(tiles)
    for number in numbers:
        udim.check_number(number)
    sizes = {number: mip.image_size(tiles[number]) for number in numbers}
    for number in numbers:
        if sizes[number] != sizes[numbers[0]]:
            raise TileSizeError(
                f"UDIM tile {number} is {sizes[number][0]} x {sizes[number][1]} and tile "
                f"{numbers[0]} {sizes[numbers[0]][0]} x {sizes[numbers[0]][1]}: the node path "
                "needs tiles of one size")
    report = progress or (lambda fraction: None)
    report(0.0)
    first, described = None, []
    try:
        for k, number in enumerate(numbers):
            atlas, table, size = _atlas_of(
                tiles[number], wrap, colorspace, alpha, ocio_config,
                lambda done, total, k=k: report(0.95 * (k + done / total) / len(numbers)))
            first = first or (table, size)
            exr.write(tile_atlas_path(template, number), atlas,
                      dict(extra_meta or {}, kind=KIND, width=size[0], height=size[1],
                           channels=size[2], levels=len(table), gutter=constants.ATLAS_GUTTER,
                           wrap=wrap, atlas_width=atlas.shape[1], atlas_height=atlas.shape[0],
                           source=os.fspath(tiles[number]), tile=number),
                      compression=compression)
            described.append({"number": number, "channels": size[2],
                              "source": os.fspath(tiles[number])})
            del atlas
    except BaseException:
        for tile in described:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tile_atlas_path(template, tile["number"]))
        raise
    table, (width, height, _) = first
    layout = atlas_layout(width, height)
    written = exr.write(out_table, table[None, :, :], dict(
        extra_meta or {}, kind=TABLE_KIND, width=width, height=height,
        channels=max(tile["channels"] for tile in described), levels=len(table),
        wrap=wrap, atlas_width=layout.width, atlas_height=layout.height, tiles=described),
        compression="none")
    report(1.0)
    return written
