# SPDX-License-Identifier: GPL-3.0-or-later
"""The texels the levels are built from when Cycles blends a texture encoded.

Cycles keeps an sRGB integer image encoded and decodes *after* its Linear or Cubic
interpolation (ImageMetaData::detect_colorspace, svm_image_texture), so the image its
node shows is ``decode(blend(encoded texels))``: wherever neighbours differ, darker than
the blend of the decoded texels the levels would otherwise average (sRGB's decode is
convex). ``node_texels`` returns linear texels that carry, per cell, the mass, first
and second moments of (the node's image minus the decoded texels' blend), integrated by
Gauss-Legendre quadrature on each half of the cell (the blends are smooth between texel
centres): every level built from them integrates to what the node converges to. A
texture without differences between neighbours is unchanged, and only sources Cycles
blends encoded take this (docs/math.md §8, "What the levels are built from").
"""

import numpy as np

from . import constants, reconstruction, threads
from .wrap import wrap_index

#: Gauss-Legendre points per half cell (offsets from the texel centre, in texels):
#: 2 per half, 4 per axis, 16 per texel; exact for cubics on each half.
_HALF = 0.25 / np.sqrt(3.0)
OFFSETS = (-0.25 - _HALF, -0.25 + _HALF, 0.25 - _HALF, 0.25 + _HALF)

#: The reconstructions that blend texels (Closest reads one: decoding it is the texel).
BLENDING = ("linear", "cubic")


#: Texels a padded axis carries beyond each end: the Cubic read's reach, and one more.
PAD = reconstruction.REACH["cubic"] + 1


def _padded(values, axis, wrap, pad=PAD):
    """``values`` with ``pad`` texels more at each end of ``axis``, wrapped per ``wrap``
    (Clip: transparent black), so that every blend tap is a slice."""
    size = values.shape[axis]
    index = wrap_index(np.arange(-pad, size + pad), size, wrap)
    padded = np.take(values, np.maximum(index, 0), axis=axis)
    if wrap == "clip":
        shape = [1] * values.ndim
        shape[axis] = index.size
        padded *= (index >= 0).reshape(shape)
    return padded


def _blend_padded(padded, offset, kind, axis, pad=PAD):
    """The ``kind`` reconstruction along ``axis`` at each texel centre + ``offset`` texels
    of an array carrying ``pad`` texels beyond each end of ``axis`` (``_padded``'s). Along
    x the rows are taken as one run of values (the blends that straddle two rows are
    dropped): several times faster than a slice of every row."""
    first, weights = reconstruction.weights(np.array([0.5 + offset]), kind)
    if axis == 1:
        rows, line = padded.shape
        values = np.ascontiguousarray(padded).reshape(-1)
    else:
        values = padded
    size = values.shape[0] - 2 * pad
    out = None
    for k, weight in enumerate(weights[0]):
        start = pad + int(first[0]) + k
        tap = np.float32(weight) * values[start:start + size]
        out = tap if out is None else np.add(out, tap, out=out)
    if axis == 1:  # texel (y, x) is the blend at y * line + x of the run
        out = np.lib.stride_tricks.as_strided(out, (rows, line - 2 * pad),
                                              (line * out.itemsize, out.itemsize))
        return np.ascontiguousarray(out)
    return out


def _blend_axis(values, offset, kind, axis, wrap):
    """The ``kind`` reconstruction of ``values`` along ``axis`` at each texel centre +
    ``offset`` texels (wrapped per ``wrap``; Clip reads transparent black outside)."""
    return _blend_padded(_padded(values, axis, wrap), offset, kind, axis)


def _decode(encoded):
    """Cycles' color_srgb_to_linear, float32 (``reconstruction.srgb_decode``, each step
    in place)."""
    # max(encoded, 0), skipped where nothing is below 0 (nor NaN): the curve above the
    # threshold reads -0 as 0 alike, the line below it is given max(-0, 0) = 0 itself.
    clipped = encoded if np.min(encoded) >= 0 else np.maximum(encoded, np.float32(0.0))
    curve = np.add(clipped, constants.SRGB_OFFSET)
    curve /= constants.SRGB_SCALE
    np.power(curve, constants.SRGB_GAMMA, out=curve)
    low = np.flatnonzero(clipped < constants.SRGB_ENCODED_THRESHOLD)
    if low.size:  # few texels: by index, much faster than masked over the whole array
        values = np.maximum(clipped.reshape(-1)[low], np.float32(0.0))
        curve.reshape(-1)[low] = values / constants.SRGB_SLOPE
    return curve


def node_texels(pixels, kind, wrap):
    """Linear texels (H, W, C float32; alpha premultiplied when C = 4, as
    ``source_image`` reads them) whose ``kind`` blend has the cell means of Cycles'
    encoded blend of the same texels, decoded. The source must be one Cycles blends
    encoded (sRGB): ``pixels`` are its decoded texels, encoded again here (the sRGB
    curve is exact both ways to float32). Alpha is not encoded and keeps its texels;
    with it, as Cycles reads an RGBA image, colour is blended premultiplied in encoded
    space and unpremultiplied before the decode."""
    reconstruction.check(kind)
    pixels = np.asarray(pixels, dtype=np.float32)
    if kind not in BLENDING:
        return pixels
    out = np.empty_like(pixels)
    for y0, rows in strips(pixels, kind, wrap):
        out[y0:y0 + rows.shape[0]] = rows
    return out


def strip_height(width):
    """Rows per strip of ``strips`` and ``streamed_strips``: even (what
    ``box_pyramid.LevelBuilder`` takes)."""
    return max(2, (STRIP_TEXELS // width) & ~1)


def strips(pixels, kind, wrap):
    """``node_texels`` of ``pixels`` (any float array, e.g. a half atlas's level 0) as
    (first row, float32 rows) strips, each but the last an even number of rows (what
    ``box_pyramid.LevelBuilder`` takes), top first: the peak is a few strips, not a
    float32 copy of the texture."""
    height, width = pixels.shape[:2]
    step = strip_height(width)
    rows = ((y0, pixels[y0:y0 + step]) for y0 in range(0, height, step))
    yield from streamed_strips(rows, height, width, kind, wrap)


def streamed_strips(texels, height, width, kind, wrap):
    """``node_texels`` of a height x width texture whose texels arrive as (first row,
    rows) strips, top first (``source_image.SourceImage.strips``), as ``strips`` cuts
    them; a strip whose wrapped neighbours come later (Repeat's top rows read the bottom
    ones) is yielded last. Holds a few strips, and the rows that later strips read
    beyond the texture's edges."""
    reconstruction.check(kind)
    step = strip_height(width)
    spans = [(y0, min(y0 + step, height)) for y0 in range(0, height, step)]
    needs = [wrap_index(np.arange(y0 - HALO, y1 + HALO), height, wrap) for y0, y1 in spans]
    late = [index.max() >= min(y1 + HALO, height) for index, (_, y1) in zip(needs, spans)]
    kept_rows = set()
    for index, (y0, y1), deferred in zip(needs, spans, late):
        inside = (index >= y0 - HALO) & (index < y1 + HALO)
        kept_rows.update(int(i) for i in index[(index >= 0) & (~inside | deferred)])
    kept, window, window_first = {}, None, 0

    def block(index):
        rows = np.zeros((index.size, width, window.shape[2]), dtype=np.float32)
        for k, i in enumerate(index):
            if i >= 0:
                rows[k] = kept[i] if i in kept else window[i - window_first]
        return rows

    def arrived():  # (first row, rows with their halo) of each strip, once its rows are in
        nonlocal window, window_first
        done = 0
        for first, rows in texels:
            rows = np.asarray(rows, dtype=np.float32)
            for i in range(first, first + rows.shape[0]):
                if i in kept_rows:
                    kept[i] = rows[i - first].copy()
            window = rows if window is None else np.concatenate([window, rows])
            received = first + rows.shape[0]
            while done < len(spans) and (received == height or spans[done][1] + HALO <= received):
                if not late[done]:
                    yield spans[done][0], block(needs[done])
                done += 1
                drop = (spans[done][0] - HALO if done < len(spans) else received) - window_first
                if drop > 0:
                    window, window_first = window[drop:], window_first + drop
        for (y0, _), index, is_late in zip(spans, needs, late):
            if is_late:
                yield y0, block(index)

    yield from threads.in_order(lambda item: _finished(item, kind, wrap), arrived())


def _finished(item, kind, wrap):
    """(first row, node texels) of one (first row, block of rows with their halo)."""
    y0, rows = item
    inside = rows[HALO:rows.shape[0] - HALO]
    if kind in BLENDING:
        inside = inside + _shift(rows, kind, wrap)
    return y0, np.ascontiguousarray(inside)


#: Texels per strip, and the rows read beyond it on each side: the Cubic read's reach,
#: and one more for the moments' stencils.
STRIP_TEXELS = 1 << 18
HALO = reconstruction.REACH["cubic"] + 1


def _shift(block, kind, wrap):
    """What ``node_texels`` adds to the colour of a strip of rows (its first and last
    ``HALO`` rows only read): per cell, the difference between the node's read and the
    linear blend, as a mass on the texel and its neighbours with the difference's
    mean, first and second moments (less the reconstruction's variance, which the
    levels add again). Returns the strip's own rows."""
    height, width, channels = block.shape
    colours = 3 if channels >= 3 else channels
    alpha = np.ascontiguousarray(block[:, :, 3]) if channels == 4 else None
    # The moments are needed on the strip's rows and one more each side (the spread's
    # stencil); their blends along y read the halo's rows (the wrapped texels) beyond.
    skip = HALO - 1
    span = height - 2 * skip
    weight = np.float32(1.0 / len(OFFSETS))  # per axis
    blended_alpha = None
    if alpha is not None:
        alpha_pad = _padded(alpha, 1, wrap)
        blended_alpha = []
        for fx in OFFSETS:
            alpha_x = _blend_padded(alpha_pad, fx, kind, 1)
            blended_alpha.append([_with_positive(_blend_padded(alpha_x, fy, kind, 0, skip))
                                  for fy in OFFSETS])
    shift = np.zeros((height - 2 * HALO, width, channels), dtype=np.float32)
    variance = reconstruction.variance(kind)
    product = np.empty((span, width), dtype=np.float32)

    def add(total, scale, values):
        np.multiply(values, scale, out=product)
        total += product

    for c in range(colours):
        linear = np.ascontiguousarray(block[:, :, c])  # a channel of the interleaved texels
        if alpha is None:
            encoded = reconstruction.srgb_encode(linear).astype(np.float32)
        else:  # Cycles' texels: encoded straight colour times alpha
            straight = _divide_where_positive(linear, _with_positive(alpha))
            encoded = reconstruction.srgb_encode(straight).astype(np.float32) * alpha
        m = {key: np.zeros((span, width), dtype=np.float32)
             for key in ("0", "x", "y", "xx", "yy", "xy")}
        encoded_pad, linear_pad = _padded(encoded, 1, wrap), _padded(linear, 1, wrap)
        for i, fx in enumerate(OFFSETS):
            encoded_x = _blend_padded(encoded_pad, fx, kind, 1)
            linear_x = _blend_padded(linear_pad, fx, kind, 1)
            along = [np.zeros((span, width), dtype=np.float32) for _ in range(3)]
            for j, fy in enumerate(OFFSETS):
                blend = _blend_padded(encoded_x, fy, kind, 0, skip)
                if alpha is None:
                    node = _decode(blend)
                else:
                    a = blended_alpha[i][j]
                    node = _decode(_divide_where_positive(blend, a, out=blend))
                    node *= a[0]
                node -= _blend_padded(linear_x, fy, kind, 0, skip)
                node *= weight * weight
                along[0] += node
                add(along[1], np.float32(fy), node)
                add(along[2], np.float32(fy * fy), node)
            fx = np.float32(fx)
            m["0"] += along[0]
            add(m["x"], fx, along[0])
            add(m["xx"], fx * fx, along[0])
            m["y"] += along[1]
            add(m["xy"], fx, along[1])
            m["yy"] += along[2]
        shift[:, :, c] = m["0"][1:-1] + _spread(m["x"], m["y"], m["xx"] - variance * m["0"],
                                                m["yy"] - variance * m["0"], m["xy"], wrap)
    return shift


def _with_positive(alpha):
    """(alpha, whether every value is positive): what ``_divide_where_positive`` takes."""
    return alpha, bool(np.all(alpha > 0))


def _divide_where_positive(values, alpha, out=None):
    """``values`` / alpha where alpha > 0, 0 where alpha <= 0 (``alpha`` as
    ``_with_positive`` pairs it): a masked divide only where some alpha is not positive,
    as it is many times slower than a plain one."""
    alpha, positive = alpha
    if positive:
        return np.divide(values, alpha, out=out)
    if out is None:
        out = np.zeros_like(values)
    np.divide(values, alpha, out=out, where=alpha > 0)
    out[alpha <= 0] = 0.0
    return out


def _spread(mx, my, sxx, syy, mxy, wrap):
    """Masses on the texel grid (zero sum) with first moments ``mx``, ``my``, second
    moments ``sxx``, ``syy`` and cross moment ``mxy`` about each texel: the central
    differences of a point mass's derivatives; on the rows but the first and last (the
    stencil reads the rows beside them)."""
    rows, width = mx.shape[0] - 2, mx.shape[1]

    def at(padded, dy, dx):  # values[j + dy, i + dx] moved onto texel (j, i)
        return padded[1 + dy:1 + dy + rows, 1 + dx:1 + dx + width]

    mx, my, sxx, syy, mxy = (_padded(values, 1, wrap, 1) for values in (mx, my, sxx, syy, mxy))
    out = 0.5 * (at(mx, 0, -1) - at(mx, 0, 1)) + 0.5 * (at(my, -1, 0) - at(my, 1, 0))
    out += 0.5 * (at(sxx, 0, -1) + at(sxx, 0, 1)) - at(sxx, 0, 0)
    out += 0.5 * (at(syy, -1, 0) + at(syy, 1, 0)) - at(syy, 0, 0)
    out += 0.25 * (at(mxy, -1, -1) + at(mxy, 1, 1) - at(mxy, -1, 1) - at(mxy, 1, -1))
    return out
