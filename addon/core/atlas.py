# SPDX-License-Identifier: GPL-3.0-or-later
"""What both paths' atlases share: every level of a texture in one array, each framed by
a gutter filled per wrap mode; the bake's metadata; the tile numbers of a UDIM set.

A bilinear or cubic read near a level's edge takes texels of the gutter, which hold
what the wrap mode puts beyond the edge: the reader wraps the position into the level,
never each texel of a read (docs/mip-layout.md). Each path places its levels where its
reader finds them: the OSL shader computes a level's rect from the level-0 size and the
gutter (``osl_atlas``), the node graph reads it from a level table (``node_atlas``).
"""

from dataclasses import dataclass

import numpy as np

from . import udim
from .wrap import check as check_wrap
from .wrap import wrap_index


@dataclass(frozen=True)
class Layout:
    """Where each level sits in an atlas: rects (x, y, w, h) in atlas pixels, level 0
    first, each with ``gutter`` free pixels around it."""

    width: int
    height: int
    gutter: int
    rects: tuple


def wrap_indices(n, gutter, wrap):
    """Source texel for each of the positions -gutter .. n + gutter - 1 (-1: zero)."""
    return wrap_index(np.arange(-gutter, n + gutter), n, wrap)


def fill_gutter(atlas, rect, wrap, gutter):
    """Fill the gutter around the level at ``rect`` from the level's own atlas texels."""
    g = gutter
    if g == 0 or wrap == "clip":
        return  # the atlas is zero-initialised: clip's gutter is already transparent black
    x, y, w, h = rect
    level = atlas[y:y + h, x:x + w]
    ix, iy = wrap_indices(w, g, wrap), wrap_indices(h, g, wrap)
    atlas[y - g:y, x - g:x + w + g] = level[iy[:g]][:, ix]
    atlas[y + h:y + h + g, x - g:x + w + g] = level[iy[g + h:]][:, ix]
    atlas[y:y + h, x - g:x] = level[:, ix[:g]]
    atlas[y:y + h, x + w:x + w + g] = level[:, ix[g + w:]]


def place_level(atlas, level, rect, wrap, gutter):
    """Copy a level into the atlas at ``rect`` and fill its gutter per wrap mode."""
    x, y, w, h = rect
    atlas[y:y + h, x:x + w] = level
    fill_gutter(atlas, rect, wrap, gutter)


def pack_levels(levels, layout, wrap, dtype):
    """The H_a x W_a x C atlas of ``levels`` placed at ``layout`` with gutters per
    ``wrap``; unused area 0."""
    check_wrap(wrap)
    height, width, channels = levels[0].shape
    if len(levels) != len(layout.rects):
        raise ValueError(f"{len(levels)} levels given, a {width} x {height} texture has "
                         f"{len(layout.rects)}")
    atlas = np.zeros((layout.height, layout.width, channels), dtype=dtype)
    for level, rect in zip(levels, layout.rects):
        if level.shape != (rect[3], rect[2], channels):
            raise ValueError(f"level of shape {level.shape} does not fit rect {rect}")
        place_level(atlas, level, rect, wrap, layout.gutter)
    return atlas


def with_extra(meta, extra_meta):
    """A bake's metadata with ``extra_meta`` (the cache's key) added, which may not
    override the bake's own entries."""
    clash = sorted(set(extra_meta or ()) & set(meta))
    if clash:
        raise ValueError(f"extra metadata may not override {', '.join(clash)}")
    return dict(meta, **(extra_meta or {}))


def tile_numbers(tiles):
    """The tile numbers of a UDIM set ({tile number: image path}) in order; refuses an
    empty set and what is not a UDIM tile number."""
    if not tiles:
        raise ValueError("a UDIM atlas needs at least one tile")
    numbers = sorted(tiles)
    for number in numbers:
        udim.check_number(number)
    return numbers
