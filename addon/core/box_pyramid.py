# SPDX-License-Identifier: GPL-3.0-or-later
"""The OSL path's mip levels: exact area averages of the box-reconstructed texture, down
to 1 x 1, built from level 0 in strips of rows so that it is never needed whole.

Conventions: arrays are float32 H x W x C (C = 1, 3 or 4), row 0 = the file's top
row; texel (i, j) (column i, row j) has its centre at (i + 0.5, j + 0.5).
"""

import numpy as np

from .footprint import level_sizes

#: Bytes of float32 pixels read, converted and reduced at a time (see ``strip_rows``).
STRIP_BYTES = 16 << 20


def strip_rows(width, channels):
    """Rows per strip of level 0 (``source_image.SourceImage`` reads in them,
    ``LevelBuilder`` takes them): about ``STRIP_BYTES`` of float32, and even, so that
    2 x 2 halving never splits a pair of rows between strips."""
    rows = STRIP_BYTES // (4 * width * channels)
    return max(2, rows - rows % 2)


def _halve(level):
    """Exact area average when each axis has an even size or size 1 (cells nest).

    Pairs are added with plain slices: NumPy's multi-axis mean is ~5x slower here.
    """
    h, w, c = level.shape
    scale = 1.0
    if h > 1:
        pairs = level.reshape(h // 2, 2, w, c)
        level = pairs[:, 0] + pairs[:, 1]
        scale *= 0.5
    if w > 1:
        pairs = level.reshape(level.shape[0], w // 2, 2, c)
        level = pairs[:, :, 0] + pairs[:, :, 1]
        scale *= 0.5
    level *= np.float32(scale)
    return level


def _prefix(values, axis):
    """Integrals of the box reconstruction up to each texel boundary (float64)."""
    prefix = np.cumsum(values, axis=axis, dtype=np.float64)
    zero = np.zeros_like(prefix.take([0], axis=axis))
    return np.concatenate([zero, prefix], axis=axis)


def _area_reduce(values, prefix, n_out, axis):
    """Exact area average of box-reconstructed ``values`` along ``axis`` into n_out cells.

    Cell boundary b = i * n / n_out (in source texels) is split exactly in integers,
    k = floor(b) (at most n - 1) and f = b - k, so its integral is P[k] + f * v[k].
    """
    n = values.shape[axis]
    if n == n_out:
        return values
    i = np.arange(n_out + 1, dtype=np.int64)
    k = np.minimum(i * n // n_out, n - 1)
    f = (i * n - k * n_out) / n_out
    shape = [1, 1, 1]
    shape[axis] = n_out + 1
    integral = prefix.take(k, axis=axis) + f.reshape(shape) * values.take(k, axis=axis)
    return np.diff(integral, axis=axis) * (n_out / n)


def _nests(previous, size):
    """True when each cell of a level is a union of whole cells of the previous one:
    both sizes halve exactly or stay 1."""
    (pw, ph), (w, h) = previous, size
    return (pw == 1 or pw == 2 * w) and (ph == 1 or ph == 2 * h)


def _row_shares(first, count, height, h):
    """The cells of an h-row level that level-0 rows first .. first + count - 1 fall in.

    In units of 1 / h of a source row, row j spans [j h, (j + 1) h] and cell i spans
    [i H, (i + 1) H] (H = ``height``), so a row's share of a cell is an exact integer;
    a cell is at least one row tall, so a row lies in at most two cells. Returns
    (cells, weights), both (count, 2): the cell of each row and the next one, with
    weights share / H (the cell's average); the second weight is 0 when the row lies
    in one cell.
    """
    j = np.arange(first, first + count, dtype=np.int64)
    i = j * h // height
    inside = np.minimum((j + 1) * h, (i + 1) * height) - j * h
    cells = np.stack([i, np.minimum(i + 1, h - 1)], axis=1)
    return cells, np.stack([inside, h - inside], axis=1) / height


class LevelBuilder:
    """Levels 1 and up of a texture whose level 0 arrives in strips of rows, top first.

    Level 0 is never needed whole: level 1 is built strip by strip (2 x 2 means, or
    exact area sums), and so is every level whose cells do not nest in the previous
    level's (those come from level 0 directly, as float64 sums of column-reduced
    rows); the nesting levels follow from level 1 at the end. A row's contributions
    are added in row order whatever the strips, so the result does not depend on
    how level 0 was cut.
    """

    def __init__(self, width, height, channels):
        self.sizes = level_sizes(width, height)
        self.width, self.height = width, height
        self._first = None
        self._sums = {}
        for number, (previous, (w, h)) in enumerate(zip(self.sizes, self.sizes[1:]), start=1):
            if not _nests(previous, (w, h)):
                self._sums[number] = np.zeros((h, w, channels), dtype=np.float64)
            elif number == 1:
                self._first = np.empty((h, w, channels), dtype=np.float32)

    def add(self, first_row, rows):
        """Take level-0 rows ``first_row`` .. (float32, n x W x C); strips must come in
        order, each but the last an even number of rows."""
        if self._first is not None:
            start = first_row // 2 if self.height > 1 else 0
            halved = _halve(rows)
            self._first[start:start + halved.shape[0]] = halved
        prefix = None
        for number, sums in self._sums.items():
            w, h = self.sizes[number]
            if w != self.width and prefix is None:
                prefix = _prefix(rows, axis=1)
            columns = _area_reduce(rows, prefix, w, axis=1)
            cells, weights = _row_shares(first_row, rows.shape[0], self.height, h)
            share = weights.ravel() > 0.0
            parts = (columns[:, None] * weights[:, :, None, None]).reshape((-1,) + sums.shape[1:])
            np.add.at(sums, cells.ravel()[share], parts[share])

    def finish(self):
        """Levels 1 .. 1 x 1 as float32 arrays (the builder is spent afterwards)."""
        levels = []
        for number in range(1, len(self.sizes)):
            if number in self._sums:
                levels.append(self._sums.pop(number).astype(np.float32))
            elif number == 1:
                levels.append(self._first)
                self._first = None
            else:
                levels.append(_halve(levels[-1]))
        return levels


def build_levels(pixels):
    """All mip levels of ``pixels`` (H x W x C float32), level 0 first, down to 1 x 1.

    Each level-L texel is the exact average of the box-reconstructed level 0 over its
    cell [i / W_L, (i + 1) / W_L] x [j / H_L, (j + 1) / H_L]; cells tile [0, 1]^2, so
    the values do not depend on the wrap mode. While sizes halve exactly (even or 1)
    a level is the 2 x 2 mean of the one before (cells nest); otherwise it is summed
    from level 0 with the fractional coverage of border texels taken exactly (column
    prefix sums per row, integer row shares). ``osl_atlas.bake_mip`` computes the same
    levels from strips of the file without holding level 0.
    """
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    height, width, channels = pixels.shape
    builder = LevelBuilder(width, height, channels)
    step = strip_rows(width, channels)
    for first_row in range(0, height, step):
        builder.add(first_row, pixels[first_row:first_row + step])
    return [pixels] + builder.finish()
