# SPDX-License-Identifier: GPL-3.0-or-later
"""UDIM tiles: the tile a UV reads, the tiles UV boxes reach, where each tile's atlas
stands in the one file holding them, and the tile table the shader reads to find it
(docs/mip-layout.md, "UDIM tiles").

A point reads the tile Cycles' Image Texture node reads (``svm_node_tex_image``): tile
column (int)u and row (int)v, truncated toward zero, so UVs in (-1, 0) still read the
first column (through the node's extension mode, in that tile's own UV); columns below
0 or from 10 on, rows below 0, and tiles the image lacks read magenta
(``constants.MISSING_*``).
"""

import math

import numpy as np

from . import constants

COLUMNS, ROWS, BLOCK = constants.UDIM_COLUMNS, constants.UDIM_ROWS, constants.UDIM_BLOCK
FIRST = 1001
LAST = FIRST + COLUMNS * ROWS - 1
#: Table entries are float32 texels: integers up to this are exact.
_EXACT_LIMIT = 1 << 24


def check_number(number):
    """Refuse what is not a UDIM tile number (1001 .. 2000)."""
    if (isinstance(number, bool) or not isinstance(number, (int, np.integer))
            or not FIRST <= number <= LAST):
        raise ValueError(f"tile {number!r}: not a UDIM tile number ({FIRST} .. {LAST})")


def grid(number):
    """(column, row) of a tile: 1001 is (0, 0), 1012 is (1, 1)."""
    check_number(number)
    return (number - FIRST) % COLUMNS, (number - FIRST) // COLUMNS


def tile_path(template, number):
    """The file of one tile of a UDIM image whose path holds Blender's ``<UDIM>`` (1001)
    or ``<UVTILE>`` (u1_v1) token."""
    column, row = grid(number)
    if "<UDIM>" not in template and "<UVTILE>" not in template:
        raise ValueError(f"{template}: a UDIM image path needs a <UDIM> or <UVTILE> token")
    return template.replace("<UDIM>", str(number)).replace("<UVTILE>", f"u{column + 1}_v{row + 1}")


def tile_of(uv):
    """The tile each UV reads (0 where none) and the UV within that tile: (N,) int64 and
    (N, 2) float64, for UVs of shape (N, 2)."""
    uv = np.asarray(uv, dtype=np.float64)
    index = np.trunc(uv)
    valid = ((index[..., 0] >= 0) & (index[..., 0] < COLUMNS)
             & (index[..., 1] >= 0) & (index[..., 1] < ROWS))
    numbers = np.where(valid, FIRST + index[..., 0] + COLUMNS * index[..., 1], 0)
    return numbers.astype(np.int64), uv - np.where(valid[..., None], index, 0.0)


def _spans(lo, hi, count):
    """First and last tile index along one axis that holds a point of [lo, hi], or
    first > last: under truncation, index k >= 1 holds [k, k + 1) and index 0 holds
    (-1, 1)."""
    first = np.where(lo < 1, 0.0, np.floor(lo))
    last = np.maximum(np.where(hi <= 1, 0.0, np.ceil(hi) - 1), first)  # a point: trunc(lo)
    last = np.where(hi <= -1, -1.0, np.minimum(last, count - 1))
    return first.astype(np.int64), last.astype(np.int64)


def reached(lo, hi):
    """The tiles that points of the UV boxes [lo, hi] read (``tile_of``): every tile a
    face's UV bounding box touches, its far edges left out (a face ending on u = 1 does
    not reach the tile right of it). ``lo`` and ``hi`` are (N, 2); returns a set."""
    lo = np.asarray(lo, dtype=np.float64).reshape(-1, 2)
    hi = np.asarray(hi, dtype=np.float64).reshape(-1, 2)
    finite = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1)
    u0, u1 = _spans(lo[finite, 0], hi[finite, 0], COLUMNS)
    v0, v1 = _spans(lo[finite, 1], hi[finite, 1], ROWS)
    tiles = set()
    for a, b, c, d in np.unique(np.stack([u0, u1, v0, v1], axis=1), axis=0):
        for row in range(c, d + 1):
            tiles.update(FIRST + column + COLUMNS * row for column in range(a, b + 1))
    return tiles


def pack(sizes):
    """Where each tile's atlas stands in the file holding them all: shelves of
    ceil(sqrt(n)) atlases in tile order, left to right, top to bottom. ``sizes`` maps
    tile numbers to atlas (width, height); returns ({number: (x, y)}, (width, height))."""
    if not sizes:
        raise ValueError("a UDIM atlas needs at least one tile")
    numbers = sorted(sizes)
    for number in numbers:
        check_number(number)
    per_shelf = math.ceil(math.sqrt(len(numbers)))
    positions, y, width = {}, 0, 0
    for start in range(0, len(numbers), per_shelf):
        shelf = numbers[start:start + per_shelf]
        x = 0
        for number in shelf:
            positions[number] = (x, y)
            x += sizes[number][0]
        width = max(width, x)
        y += max(sizes[number][1] for number in shelf)
    return positions, (width, y)


def table_pixels(entries):
    """The tile table (float32, ROWS·BLOCK x COLUMNS·BLOCK x 4): for each tile the
    (x, y, width, height) of its atlas origin in the file and its level-0 size, as a
    block of equal texels at the tile's (column, row); zero where the image has no tile."""
    pixels = np.zeros((ROWS * BLOCK, COLUMNS * BLOCK, 4), dtype=np.float32)
    for number, entry in entries.items():
        column, row = grid(number)
        x, y, width, height = (int(value) for value in entry)
        if min(x, y) < 0 or min(width, height) < 1 or max(x, y, width, height) >= _EXACT_LIMIT:
            raise ValueError(f"tile {number}: entry {entry!r} is not an origin and a size "
                             f"a float32 table holds exactly")
        block = (slice(row * BLOCK, (row + 1) * BLOCK), slice(column * BLOCK, (column + 1) * BLOCK))
        pixels[block] = (x, y, width, height)
    return pixels


def read_table(pixels):
    """{number: (x, y, width, height)} of a tile table; raises ValueError for one that
    ``table_pixels`` did not make (wrong shape, a block of unequal texels)."""
    pixels = np.asarray(pixels)
    if pixels.shape != (ROWS * BLOCK, COLUMNS * BLOCK, 4):
        raise ValueError(f"a tile table is {ROWS * BLOCK} x {COLUMNS * BLOCK} x 4, "
                         f"not {pixels.shape}")
    blocks = pixels.reshape(ROWS, BLOCK, COLUMNS, BLOCK, 4).transpose(0, 2, 1, 3, 4)
    blocks = blocks.reshape(ROWS, COLUMNS, BLOCK * BLOCK, 4)
    if not (blocks == blocks[:, :, :1]).all():
        raise ValueError("a tile table block holds unequal texels")
    entries = {}
    for row, column in zip(*np.nonzero(blocks[:, :, 0, 2] > 0)):
        entries[int(FIRST + column + COLUMNS * row)] = tuple(int(v) for v in blocks[row, column, 0])
    return entries
