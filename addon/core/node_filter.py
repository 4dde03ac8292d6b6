# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path's filter: what the SVM node graph computes, in NumPy.

The node path (``addon/node_path.py`` builds it from Cycles' own nodes, so it runs on
every Cycles device) filters with a few *probes* rather than a texel walk
(docs/math.md, "The node path"):

- **Levels**: level 0 is the texture's own texels, whose Cubic read is their cubic
  B-spline (variance 1/3 texel^2: Blender's Cubic look, the Linear look blurred a little);
  level ``l >= 1`` holds the texture blurred by a Gaussian of variance ``2^(l - 1)``
  level-0 texels^2 (``gaussian_pyramid``), stored as cubic B-spline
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

import math
from dataclasses import dataclass

import numpy as np

from . import constants, reconstruction
from .gaussian_pyramid import GAUSSIAN_VARIANCE, SOURCE_VARIANCE
from .wrap import wrap_index

#: The probes stand at most this many read deviations apart along the major axis.
PROBE_SPACING = constants.NODE_PROBE_SPACING
#: The probes cover +- this many deviations of the kernel's marginal.
PROBE_SPAN = constants.NODE_PROBE_SPAN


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
