# SPDX-License-Identifier: GPL-3.0-or-later
"""The NumPy EWA filter that the OSL shader is tested against.

``mirror_filter`` does what the shader does, lookup by lookup: the plan from
``footprint.plan`` (level, clamps, compensation), the exact texel row spans of the
support ellipse, weights at texel centres (or sub-sampled over texel cells when
the kernel is finer than a texel), wrapping done on texel indices, and a
normalised weighted sum. ``exact_filter`` (from ``exact``) is the ground truth it
is measured against: the footprint integral of the box-reconstructed level-0
texture under the untruncated Gaussian pixel.
"""

import numpy as np

from . import footprint, reconstruction
from .wrap import check as check_wrap
from .wrap import wrap_index

#: Footprint-texel pairs evaluated at once; bounds memory at a few hundred MB.
_CHUNK_PAIRS = 2_000_000


class Pyramid:
    """Mip levels flattened into one array, for gathers across levels at once."""

    def __init__(self, levels):
        if not levels:
            raise ValueError("a pyramid needs at least one level")
        channels = levels[0].shape[2]
        sizes = footprint.level_sizes(levels[0].shape[1], levels[0].shape[0])
        if len(levels) != len(sizes):
            raise ValueError(f"expected {len(sizes)} levels for a {sizes[0][0]} x {sizes[0][1]} "
                             f"texture, got {len(levels)}")
        for level, (w, h) in zip(levels, sizes):
            if level.shape != (h, w, channels):
                raise ValueError(f"level of shape {level.shape} where {(h, w, channels)} belongs")
        self.width, self.height, self.channels = sizes[0][0], sizes[0][1], channels
        self.sizes = np.array(sizes, dtype=np.int64)
        flat = [np.asarray(level, dtype=np.float64).reshape(-1, channels) for level in levels]
        self.offsets = np.cumsum([0] + [f.shape[0] for f in flat])[:-1]
        self.texels = np.concatenate(flat + [np.zeros((1, channels))])
        self.zero = self.texels.shape[0] - 1

    def gather(self, level, i, j, wrap):
        """Texel values at integer indices of ``level`` (arrays), wrapped."""
        w, h = self.sizes[level, 0], self.sizes[level, 1]
        iw, jw = wrap_index(i, w, wrap), wrap_index(j, h, wrap)
        flat = np.where((iw < 0) | (jw < 0), self.zero, self.offsets[level] + jw * w + iw)
        return self.texels[flat]


def mirror_filter(levels, t0, J, kernel, weights=None, wrap="repeat",
                  settings=footprint.FilterSettings(), interp="linear", return_stats=False):
    """Filter N lookups exactly as the shader does; returns (N, C) float64.

    ``levels``: mip levels (``box_pyramid.build_levels`` or read back from an atlas);
    ``t0`` (N, 2) texel coordinates; ``J`` (N, 2, 2) texels per pixel;
    ``weights``: a ``WeightMap`` or None for analytic kernel evaluation.
    With ``return_stats`` also returns a dict of per-lookup level, texel count and
    anisotropy (the shader's debug outputs).
    """
    check_wrap(wrap)
    pyramid = levels if isinstance(levels, Pyramid) else Pyramid(levels)
    t0 = np.asarray(t0, dtype=np.float64).reshape(-1, 2)
    J = np.asarray(J, dtype=np.float64).reshape(-1, 2, 2)
    if t0.shape[0] != J.shape[0]:
        raise ValueError(f"{t0.shape[0]} centres but {J.shape[0]} Jacobians")
    t0 = np.where(np.isfinite(t0), t0, 0.0)
    plan = footprint.plan(J, kernel, pyramid.width, pyramid.height, settings)
    weigh = kernel.evaluate if weights is None else (lambda x, y: weights.lookup(x, y, interp))

    n = t0.shape[0]
    out = np.zeros((n, pyramid.channels))
    totals = np.zeros(n)
    counts = np.zeros(n, dtype=np.int64)
    center = t0 / plan.texel_scale

    no_span = (np.array([], dtype=np.int64),) * 3 + (0,)
    skip = plan.coarsest | plan.point | plan.splat
    spans = [no_span if skip[k] else _spans(center, plan.support, k) for k in range(n)]
    per_lookup = np.array([s[3] * plan.subsamples[k] ** 2 for k, s in enumerate(spans)])
    start = 0
    while start < n:
        stop = start + 1
        total = per_lookup[start]
        while stop < n and total + per_lookup[stop] <= _CHUNK_PAIRS:
            total += per_lookup[stop]
            stop += 1
        _accumulate(range(start, stop), spans, plan, t0, pyramid, wrap, weigh, out, totals,
                    counts, settings.fold)
        start = stop
    encoded = np.zeros(n, dtype=bool)  # splats whose mean is of encoded colour
    for k in np.flatnonzero(plan.splat):
        out[k], totals[k], counts[k], encoded[k] = _splat(
            t0[k], plan.support[k], plan.to_kernel[k], int(plan.subsamples[k]), pyramid, wrap,
            weigh, settings)

    weighted = totals != 0.0
    out[weighted] /= totals[weighted, None]
    encoded &= weighted
    out[encoded] = _decode_colour(out[encoded])
    # No weighted texel (none inside the ellipse, or all weights zero) reads the texel
    # under the centre; so do the coarsest level's single texel for huge footprints.
    # One of many samples (footprint.Plan.point) reads the reconstruction at its centre.
    coarse = plan.coarsest
    point = plan.point
    alone = (~weighted | coarse) & ~point
    if point.any():
        out[point] = reconstruct(pyramid, 0, t0[point], wrap, settings.reconstruction,
                                 settings.srgb_encoded)
    if alone.any():
        level = np.where(coarse, len(pyramid.sizes) - 1, plan.level)[alone]
        cells = np.floor(center[alone]).astype(np.int64)
        out[alone] = pyramid.gather(level, cells[:, 0], cells[:, 1], wrap)
    counts[counts == 0] = 1
    if return_stats:
        return out, {"level": plan.level, "texels": counts, "anisotropy": plan.anisotropy,
                     "subsamples": plan.subsamples, "coarsest": coarse}
    return out


def reconstruct(pyramid, level, position, wrap, kind, srgb_encoded=False):
    """The texture of ``level`` read at level-texel positions (N, 2) as the node would
    (``srgb_encoded``: colour blended as encoded values, the blend decoded)."""
    (fx, wx), (fy, wy) = (reconstruction.weights(position[:, a], kind) for a in (0, 1))
    n = wx.shape[-1]
    encode = srgb_encoded and kind != "closest"
    out = np.zeros((position.shape[0], pyramid.channels))
    for b in range(n):
        for a in range(n):
            texels = pyramid.gather(level, fx + a, fy + b, wrap)
            if encode:
                texels = _encode_colour(texels)
            out += (wx[:, a] * wy[:, b])[:, None] * texels
    return _decode_colour(out) if encode else out


def _encode_colour(values):
    """sRGB-encode the colour channels (alpha, a fourth channel, stays linear)."""
    out = values.copy()
    out[..., :3] = reconstruction.srgb_encode(values[..., :3])
    return out


def _decode_colour(values):
    out = values.copy()
    out[..., :3] = reconstruction.srgb_decode(values[..., :3])
    return out


def _splat(t0, support, to_kernel, sub, pyramid, wrap, weigh, settings):
    """One magnified lookup of a smooth reconstruction (docs/math.md, "Magnification").

    Kernel weights at sub x sub points per level-0 cell of the support's bounding box,
    each spread over the texels its reconstruction reads; then the texels' weighted
    sum, fetched in pairs (fold 1) or folded 2 x 2 blocks (fold 2), as the shader does;
    for an sRGB-encoded image and a kernel within 2 x 2 cells, where the node's encoded
    blend is the look, the sum of the encoded texels, each read alone.
    Returns (weighted sum, total weight, texels weighted, whether the sum is encoded).
    """
    lo, hi = footprint.splat_cells(t0, support)
    offsets, _ = cell_rule(sub)
    px = (np.arange(lo[0], hi[0] + 1)[:, None] + offsets).ravel()
    py = (np.arange(lo[1], hi[1] + 1)[:, None] + offsets).ravel()
    gx, gy = np.meshgrid(px, py, indexing="xy")
    dx, dy = gx - t0[0], gy - t0[1]
    k = weigh(to_kernel[0, 0] * dx + to_kernel[0, 1] * dy, to_kernel[1, 0] * dx + to_kernel[1, 1] * dy)
    (fx, wx), (fy, wy) = (reconstruction.weights(g, settings.reconstruction) for g in (gx, gy))
    reach = reconstruction.REACH[settings.reconstruction]
    box0 = lo - reach
    shape = (hi[1] - lo[1] + 1 + 2 * reach, hi[0] - lo[0] + 1 + 2 * reach)
    texel_weight = np.zeros(shape)
    n = wx.shape[-1]
    for b in range(n):
        for a in range(n):
            np.add.at(texel_weight, (fy + b - box0[1], fx + a - box0[0]), k * wx[..., a] * wy[..., b])
    rows, cols = np.nonzero(texel_weight != 0.0)
    weight = texel_weight[rows, cols]
    col, row = cols + box0[0], rows + box0[1]
    total = weight.sum()
    if total == 0.0:
        return np.zeros(pyramid.channels), 0.0, 0, False
    level = np.zeros(col.size, dtype=np.int64)
    if settings.srgb_encoded and np.all(hi - lo <= 1):
        texels = _encode_colour(pyramid.gather(level, col, row, wrap))
        return weight @ texels, total, col.size, True
    if settings.fold == 2:
        _, weight, values = _fold_blocks(np.zeros(col.size, dtype=np.int64), col, row, weight,
                                         level, pyramid, wrap)
    else:
        values = pyramid.gather(level, col, row, wrap)
    return weight @ values, total, col.size, False


def cell_rule(sub):
    """Sub-sample offsets in [0, 1] and their weights for integrating over one texel cell."""
    return (np.arange(sub) + 0.5) / sub, np.full(sub, 1.0 / sub)


def cell_weights(col, row, t0, texel_scale, to_kernel, sub, weigh):
    """Kernel weights of texels (col, row) of a level (arrays of M): each the mean of
    ``weigh`` at sub x sub points over the texel's cell (one at its centre for sub = 1).
    ``t0`` (M, 2) level-0 centres, ``texel_scale`` (M, 2) level-0 texels per level texel,
    ``to_kernel`` (M, 2, 2) footprint.Plan's kernel matrices (eq. 4')."""
    offsets, rule = cell_rule(sub)
    ox, oy = np.meshgrid(offsets, offsets, indexing="xy")
    rule2 = np.outer(rule, rule).ravel()
    px = (col[:, None] + ox.ravel()[None, :]) * texel_scale[:, 0, None] - t0[:, 0, None]
    py = (row[:, None] + oy.ravel()[None, :]) * texel_scale[:, 1, None] - t0[:, 1, None]
    x = to_kernel[:, 0, 0, None] * px + to_kernel[:, 0, 1, None] * py
    y = to_kernel[:, 1, 0, None] * px + to_kernel[:, 1, 1, None] * py
    return weigh(x, y) @ rule2


def _spans(center, support, k):
    rows, first, last = footprint.row_spans(center[k], support[k])
    lengths = np.maximum(last - first + 1, 0)
    return rows, first, lengths, int(lengths.sum())


def _fold_blocks(owner, col, row, weight, level, pyramid, wrap):
    """2 x 2 folding (eq. 15'): each aligned block becomes one bilinear fetch at its
    weighted centre, i.e. weights W (1 - fx | fx)(1 - fy | fy) on its four texels."""
    bx, by = np.floor_divide(col, 2), np.floor_divide(row, 2)
    if owner.size == 0:
        return owner, weight, np.zeros((0, pyramid.channels))
    # block keys relative to each lookup's own first block: one footprint spans at most
    # the budget, while lookups of one chunk may lie ~1e9 texels apart (int64 overflow)
    owners, slot = np.unique(owner, return_inverse=True)
    bx0 = np.full(owners.size, np.iinfo(np.int64).max)
    by0 = bx0.copy()
    np.minimum.at(bx0, slot, bx)
    np.minimum.at(by0, slot, by)
    rbx, rby = bx - bx0[slot], by - by0[slot]
    nbx, nby = int(rbx.max()) + 1, int(rby.max()) + 1
    keys, inverse = np.unique((slot * nby + rby) * nbx + rbx, return_inverse=True)
    key_slot = keys // (nbx * nby)
    blocks = np.stack([owners[key_slot], keys % nbx + bx0[key_slot],
                       (keys // nbx) % nby + by0[key_slot]], axis=1)
    total = np.bincount(inverse, weights=weight)
    keep = total > 0.0
    safe = np.where(keep, total, 1.0)
    fx = np.bincount(inverse, weights=weight * (col & 1)) / safe
    fy = np.bincount(inverse, weights=weight * (row & 1)) / safe
    blocks, total, fx, fy = blocks[keep], total[keep], fx[keep], fy[keep]
    block_level = np.zeros(len(keep), dtype=np.int64)
    block_level[inverse] = level
    block_level = block_level[keep]
    owners, weights, values = [], [], []
    for dx, dy in ((0, 0), (1, 0), (0, 1), (1, 1)):
        share = (fx if dx else 1.0 - fx) * (fy if dy else 1.0 - fy)
        owners.append(blocks[:, 0])
        weights.append(total * share)
        values.append(pyramid.gather(block_level, 2 * blocks[:, 1] + dx, 2 * blocks[:, 2] + dy, wrap))
    return np.concatenate(owners), np.concatenate(weights), np.concatenate(values)


def _accumulate(indices, spans, plan, t0, pyramid, wrap, weigh, out, totals, counts, fold):
    """Weighted sums and weight totals for a chunk of lookups, all texel pairs at once."""
    owner, col, row = [], [], []
    for k in indices:
        if plan.coarsest[k]:
            continue
        rows, first, lengths, total = spans[k]
        if total == 0:
            continue
        r = np.repeat(rows, lengths)
        starts = np.repeat(first - np.cumsum(lengths) + lengths, lengths)
        c = starts + np.arange(total)
        owner.append(np.full(total, k))
        col.append(c)
        row.append(r)
    if not owner:
        return
    owner = np.concatenate(owner)
    col = np.concatenate(col)
    row = np.concatenate(row)
    level = plan.level[owner]
    values = pyramid.gather(level, col, row, wrap)
    scale = plan.texel_scale[owner]
    m = plan.subsamples[owner]
    weight = np.zeros(owner.shape[0])
    for sub in np.unique(m):
        sel = m == sub
        weight[sel] = cell_weights(col[sel], row[sel], t0[owner[sel]], scale[sel],
                                   plan.to_kernel[owner[sel]], sub, weigh)
    n = out.shape[0]
    totals += np.bincount(owner, weights=weight, minlength=n)
    counts += np.bincount(owner, minlength=n)
    if fold == 2:  # cells sub-sampled below a texel keep exact pairs: their weights are sharp
        blocked = m == 1
        folded = _fold_blocks(owner[blocked], col[blocked], row[blocked], weight[blocked],
                              level[blocked], pyramid, wrap)
        owner, weight, values = (np.concatenate([part[~blocked], extra]) for part, extra
                                 in zip((owner, weight, values), folded))
    for ch in range(out.shape[1]):
        out[:, ch] += np.bincount(owner, weights=weight * values[:, ch], minlength=n)
