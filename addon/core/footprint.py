# SPDX-License-Identifier: GPL-3.0-or-later
"""Footprint math: from a screen-space Jacobian to what one filtered lookup does.

Everything is vectorised over N lookups and written so the OSL shader can follow
it line by line in float32: scaled closed-form 2x2 SVD, no division by det J,
no squares of unscaled entries. Equations are numbered as in docs/math.md.

Conventions: texel coordinates p = (x, y) = (u W, (1 - v) H); texel (i, j) has
its centre at (i + 0.5, j + 0.5). A Jacobian J (..., 2, 2) holds dp/dx in column
0 and dp/dy in column 1, in level-0 texels per screen pixel (eq. 1).
"""

import math
from dataclasses import dataclass

import numpy as np

from . import constants, reconstruction


@dataclass(frozen=True)
class FilterSettings:
    """The knobs of one lookup; defaults come from ``constants`` (shared with OSL)."""

    max_anisotropy: float = constants.DEFAULT_MAX_ANISOTROPY
    min_minor_sigma_texels: float = constants.DEFAULT_MIN_MINOR_SIGMA_TEXELS
    texel_budget: int = constants.DEFAULT_TEXEL_BUDGET
    max_subsamples: int = constants.MAX_SUBSAMPLES
    #: 1: horizontal texel pairs share one bilinear fetch (exact); 2: each aligned
    #: 2 x 2 block is one bilinear fetch placed at the block's weighted centre
    #: (keeps the block's weight and first moments, drops its xy cross moment).
    fold: int = constants.DEFAULT_FOLD
    #: One of many samples (docs/math.md, "Samples"): a kernel whose major deviation is
    #: below this many level-0 texels reads the texel under the centre (0: never).
    point_below: float = 0.0
    #: How the texture is read between texel centres, as the converted node interpolated:
    #: "closest", "linear" or "cubic" (docs/math.md, "Magnification").
    reconstruction: str = "closest"
    #: Magnified smooth reconstructions blend the texels' sRGB-encoded values and decode
    #: the blend, as Cycles does for the 8-bit sRGB images it keeps encoded.
    srgb_encoded: bool = False

    def __post_init__(self):
        reconstruction.check(self.reconstruction)
        if not (math.isfinite(self.max_anisotropy) and self.max_anisotropy >= 1.0):
            raise ValueError(f"max_anisotropy must be >= 1, got {self.max_anisotropy!r}")
        if not (math.isfinite(self.min_minor_sigma_texels) and self.min_minor_sigma_texels > 0):
            raise ValueError("min_minor_sigma_texels must be positive, "
                             f"got {self.min_minor_sigma_texels!r}")
        if not (isinstance(self.texel_budget, int) and self.texel_budget >= 4):
            raise ValueError(f"texel_budget must be an integer >= 4, got {self.texel_budget!r}")
        if self.fold not in (1, 2):
            raise ValueError(f"fold must be 1 or 2, got {self.fold!r}")
        if not (isinstance(self.max_subsamples, int) and self.max_subsamples >= 1):
            raise ValueError(f"max_subsamples must be a positive integer, got {self.max_subsamples!r}")


def conic(J):
    """Heckbert's conic (eq. 2): A U^2 + B U V + C V^2 = F bounds the unit-pixel ellipse.

    F = (Ux Vy - Uy Vx)^2 = det(J)^2 (the paper prints a '+': erratum 1).
    """
    J = np.asarray(J, dtype=np.float64)
    ux, uy, vx, vy = J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1]
    a = vx * vx + vy * vy
    b = -2.0 * (ux * vx + uy * vy)
    c = ux * ux + uy * uy
    f = (ux * vy - uy * vx) ** 2
    return a, b, c, f


def sanitize(J):
    """Replace what no footprint can use (eq. 7): NaN -> 0 (point lookup), +-Inf -> huge.

    NaN derivatives mean "unknown": the honest answer is the texel under the
    centre. Infinite ones mean "everything": the coarsest level answers.
    """
    J = np.array(J, dtype=np.float64, copy=True)
    J[np.isnan(J)] = 0.0
    np.clip(J, -constants.MAX_AXIS_TEXELS, constants.MAX_AXIS_TEXELS, out=J)
    return J


def svd2(J):
    """Closed-form SVD of 2x2 matrices: J = R(phi) diag(s1, s2) R(theta), s1 >= |s2|.

    Entries are scaled by their largest magnitude first, so no intermediate
    square overflows or vanishes in float32 (eq. 8). Returns s1 >= 0, s2 signed
    (negative for mirrored UVs), phi (angle of the major axis in texel space)
    and theta.
    """
    J = np.asarray(J, dtype=np.float64)
    scale = np.max(np.abs(J.reshape(J.shape[:-2] + (4,))), axis=-1)
    safe = np.where(scale > 0.0, scale, 1.0)
    m = J / safe[..., None, None]
    e = 0.5 * (m[..., 0, 0] + m[..., 1, 1])
    f = 0.5 * (m[..., 0, 0] - m[..., 1, 1])
    g = 0.5 * (m[..., 1, 0] + m[..., 0, 1])
    h = 0.5 * (m[..., 1, 0] - m[..., 0, 1])
    q = np.hypot(e, h)
    r = np.hypot(f, g)
    a1 = np.arctan2(g, f)
    a2 = np.arctan2(h, e)
    s1 = (q + r) * scale
    s2 = (q - r) * scale
    return s1, s2, 0.5 * (a2 + a1), 0.5 * (a2 - a1)


def compose(s1, s2, phi, theta):
    """Inverse of ``svd2``: R(phi) diag(s1, s2) R(theta)."""
    cp, sp, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    out = np.empty(np.shape(s1) + (2, 2))
    out[..., 0, 0] = cp * s1 * ct - sp * s2 * st
    out[..., 0, 1] = -cp * s1 * st - sp * s2 * ct
    out[..., 1, 0] = sp * s1 * ct + cp * s2 * st
    out[..., 1, 1] = -sp * s1 * st + cp * s2 * ct
    return out


def level_sizes(width, height):
    """Sizes of all mip levels, level 0 first, down to 1 x 1 (ceil halving)."""
    if width < 1 or height < 1:
        raise ValueError(f"texture size must be at least 1 x 1, got {width} x {height}")
    sizes = [(int(width), int(height))]
    while sizes[-1] != (1, 1):
        w, h = sizes[-1]
        sizes.append(((w + 1) // 2, (h + 1) // 2))
    return sizes


@dataclass
class Plan:
    """Everything one batch of lookups needs; arrays of length N (matrices N x 2 x 2).

    ``to_kernel`` maps a texel offset (level-0 texels) to normalised kernel
    coordinates; ``support`` is the matrix P = E E^T of the support ellipse in
    level-L texel units (eq. 12), whose rows give the exact texel spans. ``point``
    lookups read the reconstruction at the centre on ``level`` (one of many samples).
    ``splat`` lookups (magnified, smooth reconstruction) spread sub-sampled kernel
    weights over the texels of their reconstruction (docs/math.md, "Magnification").
    ``fine`` lookups weight level 0 finer than its texels: sub-sampled cells or a splat.
    """

    level: np.ndarray
    subsamples: np.ndarray
    major: np.ndarray
    minor: np.ndarray
    anisotropy: np.ndarray
    clamped: np.ndarray
    to_kernel: np.ndarray
    support: np.ndarray
    texel_scale: np.ndarray
    texel_bound: np.ndarray
    coarsest: np.ndarray
    point: np.ndarray
    splat: np.ndarray
    fine: np.ndarray


def splat_box(extent, kind):
    """Texels per axis a splat may weight, for the support's half extents (any centre)."""
    return np.floor(2.0 * extent) + 2 + 2 * reconstruction.REACH[kind]


def splat_cells(center, support):
    """The level-0 cells a splat weights: the bounding box of the support ellipse around
    ``center``, as (first, last) (..., 2) integer arrays of (column, row), inclusive."""
    center = np.asarray(center, dtype=np.float64)
    extent = np.sqrt(np.maximum(np.stack([support[..., 0, 0], support[..., 1, 1]], axis=-1), 0.0))
    return np.floor(center - extent).astype(np.int64), np.floor(center + extent).astype(np.int64)


def lookup_budget(settings, kernel):
    """Texels one lookup may weight (eq. 13): the settings' budget counts the disc that
    holds the support, reach^2 times the unit disc's for kernels filling the square."""
    return int(settings.texel_budget * kernel.reach**2)


def plan(J, kernel, width, height, settings=FilterSettings()):
    """Level, clamps, compensated kernel matrix and support ellipse for each lookup.

    Steps (docs/math.md, "From the Jacobian to a lookup"): SVD (eq. 8); clamp the
    axes to [MIN_AXIS, MAX_AXIS] and the anisotropy by widening the minor axis
    (eq. 9); the level from the minor sigma (eq. 10) and the texel budget
    (eq. 13); Sheppard's correction for the box reconstruction (eq. 11), or
    sub-sampled cell weights when the kernel is finer than a level-0 texel.
    """
    J = sanitize(J)
    sizes = np.array(level_sizes(width, height), dtype=np.float64)
    top = len(sizes) - 1
    s1, s2, phi, theta = svd2(J)
    sign = np.where(s2 < 0.0, -1.0, 1.0)
    major = np.clip(s1, constants.MIN_AXIS_TEXELS, constants.MAX_AXIS_TEXELS)
    raw_minor = np.abs(s2)
    minor = np.clip(np.maximum(raw_minor, major / settings.max_anisotropy),
                    constants.MIN_AXIS_TEXELS, major)
    clamped = minor > raw_minor * (1.0 + 1e-12)

    sigma_k = math.sqrt(kernel.second_moment_px2())
    minor_sigma = minor * sigma_k
    s_min = settings.min_minor_sigma_texels
    with np.errstate(divide="ignore"):
        level = np.floor(np.log2(np.maximum(minor_sigma / s_min, 1e-300)))
    level = np.clip(level, 0, top).astype(np.int64)
    point = major * sigma_k < settings.point_below
    level = np.where(point, 0, level)

    reach_px = kernel.radius_px * kernel.reach

    def bound(lv, maj, mnr, grow):
        scale_u = width / sizes[lv, 0]
        scale_v = height / sizes[lv, 1]
        e = compose(maj * reach_px + grow, mnr * reach_px + grow, phi, theta)
        e[..., 0, :] /= scale_u[..., None]
        e[..., 1, :] /= scale_v[..., None]
        p = e @ np.swapaxes(e, -1, -2)
        return _lattice_bound(p), p, np.stack([scale_u, scale_v], axis=-1)

    floor_minor = s_min / settings.max_subsamples / sigma_k
    smooth = settings.reconstruction != "closest"
    recon_var = reconstruction.variance(settings.reconstruction)

    def weighted_axes(lv):
        """Axes the weights use on level ``lv``: sub-sampled cells below s_min on
        level 0 (minor floored; for cells the support grows by half a cell diagonal,
        smooth reconstructions splat while their texels fit RECON_MAX_TEXELS),
        otherwise Sheppard's correction (eq. 11): weights read at texel centres carry
        the reconstruction's variance per axis themselves (docs/math.md)."""
        fine = (lv == 0) & (minor_sigma < s_min)
        mnr = np.where(fine, np.minimum(np.maximum(minor, floor_minor), major), minor)
        if smooth:
            e = compose(major * reach_px, mnr * reach_px, phi, theta)
            extent = np.sqrt(np.sum(e * e, axis=-1))
            box = splat_box(extent, settings.reconstruction)
            fine = fine & (box[..., 0] * box[..., 1] <= constants.RECON_MAX_TEXELS)
            mnr = np.where(fine, mnr, minor)
        box_var = np.where(fine, 0.0, recon_var) / sigma_k**2
        return (fine, np.sqrt(major**2 + box_var), np.sqrt(mnr**2 + box_var), mnr,
                np.where(fine & ~smooth, math.sqrt(0.5), 0.0))

    budget = lookup_budget(settings, kernel)
    for _ in range(top + 1):
        _, major_w, minor_w, _, grow = weighted_axes(level)
        count, _, _ = bound(level, major_w, minor_w, grow)
        over = (count > budget) & (level < top) & ~point
        if not over.any():
            break
        level = level + over

    fine, major_w, minor_w, minor, grow = weighted_axes(level)
    subsamples = np.where(
        fine, np.minimum(settings.max_subsamples, np.ceil(s_min / np.maximum(minor_sigma, 1e-300))),
        1).astype(np.int64)
    clamped = clamped | (fine & (minor > raw_minor * (1.0 + 1e-12)))
    jw = compose(major_w, sign * minor_w, phi, theta)
    to_kernel = _inverse2(jw) / kernel.radius_px

    count, support, texel_scale = bound(level, major_w, minor_w, grow)
    coarsest = (level == top) & (count > budget) & ~point
    return Plan(level=level, subsamples=subsamples, major=major, minor=minor,
                anisotropy=major / minor, clamped=clamped, to_kernel=to_kernel,
                support=support, texel_scale=texel_scale, texel_bound=count,
                coarsest=coarsest, point=point, splat=fine & smooth & ~point, fine=fine)


def _inverse2(m):
    det = m[..., 0, 0] * m[..., 1, 1] - m[..., 0, 1] * m[..., 1, 0]
    inv = np.empty_like(m)
    inv[..., 0, 0] = m[..., 1, 1] / det
    inv[..., 0, 1] = -m[..., 0, 1] / det
    inv[..., 1, 0] = -m[..., 1, 0] / det
    inv[..., 1, 1] = m[..., 0, 0] / det
    return inv


def _lattice_bound(p):
    """Upper bound on texel centres inside the ellipse d^T P^-1 d <= 1 (eq. 13).

    Nosarzewska: a convex set of area A and perimeter L holds at most
    A + L/2 + 1 lattice points; the perimeter is bounded by pi sqrt(2(a^2+b^2)).
    """
    tr = p[..., 0, 0] + p[..., 1, 1]
    det = np.maximum(p[..., 0, 0] * p[..., 1, 1] - p[..., 0, 1] ** 2, 0.0)
    area = math.pi * np.sqrt(det)
    perimeter = math.pi * np.sqrt(2.0 * np.maximum(tr, 0.0))
    return area + 0.5 * perimeter + 1.0


def support_rows(cy, t):
    """The texel rows ceil(first) .. floor(last) of an ellipse (eq. 12) whose support
    matrix has P[1, 1] = ``t``, around row coordinate ``cy`` (level texels): (first, last)."""
    half_y = np.sqrt(np.maximum(t, 0.0))
    return cy - half_y - 0.5, cy + half_y - 0.5


def row_span(center, support, rows):
    """The texel columns ceil(first) .. floor(last) of texel row(s) ``rows`` of an ellipse
    (eq. 12): P = [[p, r], [r, t]] centred on ``center`` holds, at y from the centre,
    x in (r/t) y +- sqrt((p - r^2/t)(1 - y^2/t)). Broadcasts over lookups: (first, last)."""
    p, r, t = support[..., 0, 0], support[..., 0, 1], support[..., 1, 1]
    cx, cy = center[..., 0], center[..., 1]
    t_safe = np.maximum(t, 1e-300)
    dy = rows + 0.5 - cy
    shift = r / t_safe * dy
    width = np.sqrt(np.maximum(p - r * r / t_safe, 0.0) * np.maximum(1.0 - dy * dy / t_safe, 0.0))
    return cx + shift - width - 0.5, cx + shift + width - 0.5


def row_spans(center, support):
    """Exact texel rows and column ranges of an ellipse (eq. 12), one footprint.

    ``center`` is in level texel coordinates, ``support`` the ellipse matrix P.
    Returns arrays (rows, first, last) of texel indices (inclusive; may be
    outside the level, wrapping is the caller's).
    """
    center = np.asarray(center, dtype=np.float64)
    first_row, last_row = support_rows(center[1], support[1, 1])
    rows = np.arange(math.ceil(first_row), math.floor(last_row) + 1)
    first, last = row_span(center, support, rows)
    return rows, np.ceil(first).astype(np.int64), np.floor(last).astype(np.int64)


def texel_count(center, support):
    """Number of texel centres inside one footprint's support ellipse."""
    _, first, last = row_spans(center, support)
    return int(np.maximum(last - first + 1, 0).sum())


def screen_jacobian(P, dPdx, dPdy, duvdx, duvdy, world_to_raster, texture_size):
    """True screen-space Jacobian from Cycles' compact differentials (eq. 14).

    Cycles hands OSL two orthogonal tangent vectors ``dPdx``, ``dPdy`` of the
    ray-cone radius (not the screen axes) and the UV change along them. Their
    raster images D = d(raster)/d(t1, t2), obtained by central differences of
    the projective world -> raster map, give d(uv)/d(raster) = G D^-1. The
    result is converted to texels (x = u W, y = (1 - v) H).
    Shapes: P, dPdx, dPdy (..., 3); duvdx, duvdy (..., 2); world_to_raster 4x4.
    """
    P, dPdx, dPdy = (np.asarray(a, dtype=np.float64) for a in (P, dPdx, dPdy))
    M = np.asarray(world_to_raster, dtype=np.float64)

    def project(points):
        homog = points @ M[:3, :3].T + M[:3, 3]
        return homog[..., :2] / homog[..., 2:3]

    d1 = 0.5 * (project(P + dPdx) - project(P - dPdx))
    d2 = 0.5 * (project(P + dPdy) - project(P - dPdy))
    D = np.stack([d1, d2], axis=-1)
    G = np.stack([np.asarray(duvdx, dtype=np.float64), np.asarray(duvdy, dtype=np.float64)],
                 axis=-1)
    J_uv = G @ _inverse2(D)
    width, height = texture_size
    to_texels = np.array([[width, 0.0], [0.0, -height]])
    return to_texels @ J_uv


def projective_jacobian(P, dPdx, dPdy, duvdx, duvdy, world_to_raster, texture_size):
    """``screen_jacobian`` with the analytic derivative of the projection (a test oracle)."""
    P, dPdx, dPdy = (np.asarray(a, dtype=np.float64) for a in (P, dPdx, dPdy))
    M = np.asarray(world_to_raster, dtype=np.float64)
    homog = P @ M[:3, :3].T + M[:3, 3]
    w = homog[..., 2:3]
    raster = homog[..., :2] / w

    def derivative(direction):
        dh = direction @ M[:3, :3].T
        return (dh[..., :2] - raster * dh[..., 2:3]) / w

    D = np.stack([derivative(dPdx), derivative(dPdy)], axis=-1)
    G = np.stack([np.asarray(duvdx, dtype=np.float64), np.asarray(duvdy, dtype=np.float64)],
                 axis=-1)
    width, height = texture_size
    return np.array([[width, 0.0], [0.0, -height]]) @ (G @ _inverse2(D))
