# SPDX-License-Identifier: GPL-3.0-or-later
"""The OSL path's atlas: its mip levels (``box_pyramid``) baked into one EXR.

The shader fetches texel centres with plain bilinear ``texture()`` calls and does
wrapping itself (docs/mip-layout.md explains why: Blender 5.2 ignores texture()
options and OptiX wants one constant file name per call). So every level lives in a
single file, at a place the shader can compute from the level-0 size and the gutter
alone, and each level is framed by a gutter filled per wrap mode so that bilinear
fetches at the level's edges read what the wrap mode says.

Conventions: arrays are float32 H x W x C (C = 1, 3 or 4), row 0 = the file's top
row; texel (i, j) (column i, row j) has its centre at (i + 0.5, j + 0.5).
"""

import contextlib
import os

import numpy as np
import OpenEXR

from . import constants, encoded_texels, exr, udim
from .atlas import Layout, fill_gutter, pack_levels, place_level, tile_numbers, with_extra
from .box_pyramid import LevelBuilder
from .footprint import level_sizes
from .source_image import SourceImage, TextureError
from .wrap import WRAPS
from .wrap import check as check_wrap

#: Metadata kind of a baked atlas.
KIND = "mip-atlas"
#: Metadata kinds of a UDIM image's atlas (every baked tile's atlas in one file) and
#: of its tile table (where each tile's atlas stands in it).
TILES_KIND = "udim-atlas"
TABLE_KIND = "udim-table"
#: Default atlas compression; chosen by measurement (docs/mip-layout.md).
DEFAULT_COMPRESSION = "zips"


def atlas_layout(width, height, gutter=constants.ATLAS_GUTTER):
    """The atlas placement, computable by the shader from W, H and the gutter g alone.

    Level 0's texel (0, 0) is at atlas pixel (g, g). Levels L >= 1 stand in a column
    to its right, top to bottom: x = W + 3g, y_1 = g, y_(L+1) = y_L + H_L + 2g. The
    atlas is W + W_1 + 4g wide and max(H + 2g, sum over L >= 1 of (H_L + 2g)) high
    (a 1 x 1 texture keeps an unused column, so the formula has no special case).
    """
    if width < 1 or height < 1 or gutter < 0:
        raise ValueError(f"bad atlas size {width} x {height} with gutter {gutter}")
    g = gutter
    rects = [(g, g, width, height)]
    x, y = width + 3 * g, g
    sizes = level_sizes(width, height)
    for w, h in sizes[1:]:
        rects.append((x, y, w, h))
        y += h + 2 * g
    atlas_width = width + (width + 1) // 2 + 4 * g
    atlas_height = max(height + 2 * g, y - g)
    return Layout(atlas_width, atlas_height, g, tuple(rects))


def build_atlas(levels, wrap, gutter=constants.ATLAS_GUTTER, dtype=np.float32):
    """The H_a x W_a x C atlas of ``levels`` with gutters per ``wrap``; unused area 0."""
    height, width = levels[0].shape[:2]
    return pack_levels(levels, atlas_layout(width, height, gutter), wrap, dtype)


def _check_bake(wrap, dtype):
    check_wrap(wrap)
    if dtype not in ("half", "float"):
        raise ValueError(f"dtype {dtype!r} is not 'half' or 'float'")
    if OpenEXR.global_thread_count() == 0:  # OpenEXR's default: compress on one thread
        OpenEXR.set_global_thread_count(os.cpu_count() or 1)


def _new_atlas(path, shape, dtype):
    try:
        return np.zeros(shape, dtype=np.float16 if dtype == "half" else np.float32)
    except MemoryError:
        raise TextureError(f"{path}: its {shape[1]} x {shape[0]} atlas needs more memory than "
                           f"this machine has") from None


def _promote(rows, channels):
    """Rows of 1 or 3 channels as ``channels`` (grey copied to RGB, opaque alpha added):
    the tiles of one UDIM atlas share its channel count."""
    have = rows.shape[2]
    if have == channels:
        return rows
    colour = np.repeat(rows, 3, axis=2) if have == 1 else rows
    if channels == 3:
        return colour
    return np.concatenate([colour, np.ones(rows.shape[:2] + (1,), dtype=rows.dtype)], axis=2)


def _bake_into(source, atlas, layout, wrap, channels, report, encoded_blend=None):
    """Stream ``source``'s level 0 into ``atlas`` (an array or a view of a part of one)
    at ``layout``, build its levels from the strips, place them with their gutters;
    returns how many values the atlas could not hold (clamped). ``report(fraction)``
    hears how far level 0 is. With ``encoded_blend`` the coarser levels are built from
    ``encoded_texels`` of level 0 (the shader blends level 0's texels encoded itself)."""
    # Values beyond what the atlas holds (half range: e.g. a premultiplied file whose
    # colour exceeds its alpha) would become infinities there, and poison every
    # footprint they touch; the source's NaN and inf texels arrive as zero already
    # (``source_image.finite_texels``).
    limit = float(np.finfo(np.float16).max) if atlas.dtype == np.float16 else 1e30
    builder = LevelBuilder(source.width, source.height, channels)
    x, y, width, height = layout.rects[0]
    clamped = 0
    for first_row, rows in source.strips():
        rows = _promote(rows, channels)
        bad = np.abs(rows) > limit
        if bad.any():
            clamped += int(bad.sum())
            rows = np.clip(rows, -limit, limit)
        atlas[y + first_row:y + first_row + rows.shape[0], x:x + width] = rows
        if not encoded_blend:
            builder.add(first_row, rows)
        report((first_row + rows.shape[0]) / height)
    if encoded_blend:
        for first_row, rows in encoded_texels.strips(atlas[y:y + height, x:x + width],
                                                     encoded_blend, wrap):
            builder.add(first_row, rows)
    fill_gutter(atlas, layout.rects[0], wrap, layout.gutter)
    for level, rect in zip(builder.finish(), layout.rects[1:]):
        place_level(atlas, level, rect, wrap, layout.gutter)
    return clamped


def bake_mip(path, out_path, wrap, colorspace=None, dtype="half",
             compression=DEFAULT_COMPRESSION, alpha=None, ocio_config=None,
             gutter=constants.ATLAS_GUTTER, progress=None, extra_meta=None, encoded_blend=None):
    """Bake the mip atlas of the image at ``path`` into ``out_path`` (atomic write).

    ``dtype`` is "half" or "float"; ``progress`` (optional) is called with the
    fraction done, 0 to 1 (an exception raised by it stops the bake, and nothing is
    written). ``extra_meta`` adds JSON-serialisable entries to the metadata (the cache
    stores its key there); it may not override the bake's own. Returns the metadata
    written. Nothing is written when the source cannot be read (TextureError).
    ``encoded_blend`` ("linear", "cubic" or None): the reconstruction Cycles' node blends
    the file's sRGB-encoded texels with, which the levels below level 0 then integrate
    (``encoded_texels``; level 0 stays the decoded texels, which the shader blends
    encoded where it magnifies).

    Level 0 streams from the file into the atlas in strips of rows; the working
    memory beyond the atlas is level 1 and below in float32 (a third of level 0's
    float32 size; twice that as float64 sums for odd sizes) plus a few strips.
    """
    _check_bake(wrap, dtype)
    report = progress or (lambda fraction: None)
    report(0.0)
    with SourceImage(path, colorspace, ocio_config, alpha) as source:
        layout = atlas_layout(source.width, source.height, gutter)
        meta = with_extra({
            "kind": KIND,
            "width": source.width,
            "height": source.height,
            "channels": source.channels,
            "levels": len(layout.rects),
            "gutter": gutter,
            "wrap": wrap,
            "colorspace": source.colorspace,
            "alpha": "premultiplied" if source.channels == 4 else "none",
            "source_alpha": source.alpha,
            "source": source.path,
            "source_hash": source.source_hash,
            "level_rects": [list(rect) for rect in layout.rects],
            "encoded_blend": encoded_blend or "",
        }, extra_meta)
        atlas = _new_atlas(source.path, (layout.height, layout.width, source.channels), dtype)
        clamped = _bake_into(source, atlas, layout, wrap, source.channels,
                             lambda fraction: report(0.6 * fraction), encoded_blend)
    report(0.7)
    meta.update(clamped_values=clamped, non_finite_texels=source.non_finite_texels)
    written = exr.write(out_path, atlas, meta, compression=compression)
    report(1.0)
    return written


def bake_tiles(tiles, out_path, table_path, wrap, colorspace=None, dtype="half",
               compression=DEFAULT_COMPRESSION, alpha=None, ocio_config=None,
               gutter=constants.ATLAS_GUTTER, progress=None, extra_meta=None, encoded_blend=None):
    """Bake the UDIM tiles ``tiles`` ({tile number: image path}) into one atlas EXR at
    ``out_path`` and their tile table at ``table_path``; returns the atlas metadata.

    Each tile's atlas is what ``bake_mip`` makes of its file (``atlas_layout``); they
    stand side by side as ``udim.pack`` places them, and the table (float32, written with
    it: both or neither) says where each one is and its level-0 size. Tiles share one
    channel count: the largest (grey becomes RGB, RGB gains an opaque alpha beside RGBA
    tiles). The other arguments are ``bake_mip``'s; ``extra_meta`` goes into both files.
    """
    _check_bake(wrap, dtype)
    numbers = tile_numbers(tiles)
    report = progress or (lambda fraction: None)
    report(0.0)
    with contextlib.ExitStack() as stack:
        sources = {number: stack.enter_context(SourceImage(tiles[number], colorspace,
                                                           ocio_config, alpha))
                   for number in numbers}
        counts = {source.channels for source in sources.values()}
        channels = 4 if 4 in counts else 3 if 3 in counts else 1
        layouts = {number: atlas_layout(source.width, source.height, gutter)
                   for number, source in sources.items()}
        positions, (width, height) = udim.pack({number: (layout.width, layout.height)
                                                for number, layout in layouts.items()})
        atlas = _new_atlas(out_path, (height, width, channels), dtype)
        entries, described = {}, []
        for k, number in enumerate(numbers):
            source, layout, (x, y) = sources[number], layouts[number], positions[number]
            view = atlas[y:y + layout.height, x:x + layout.width]
            clamped = _bake_into(source, view, layout, wrap, channels,
                                 lambda fraction, k=k: report(0.7 * (k + fraction) / len(numbers)),
                                 encoded_blend)
            entries[number] = (x, y, source.width, source.height)
            described.append({"number": number, "x": x, "y": y, "width": source.width,
                              "height": source.height, "levels": len(layout.rects),
                              "channels": source.channels, "colorspace": source.colorspace,
                              "source_alpha": source.alpha, "source": source.path,
                              "source_hash": source.source_hash, "clamped_values": clamped,
                              "non_finite_texels": source.non_finite_texels})
    report(0.75)
    with exr.Batch() as batch:  # the table and the atlas, or neither
        table = batch.write(table_path, udim.table_pixels(entries),
                            with_extra({"kind": TABLE_KIND, "atlas": os.path.basename(out_path)},
                                       extra_meta), compression="zip")
        meta = with_extra({
            "kind": TILES_KIND,
            "width": width,
            "height": height,
            "channels": channels,
            "gutter": gutter,
            "wrap": wrap,
            "alpha": "premultiplied" if channels == 4 else "none",
            "tiles": described,
            "table": os.path.basename(table_path),
            "table_hash": table["content_hash"],
            "encoded_blend": encoded_blend or "",
        }, extra_meta)
        written = batch.write(out_path, atlas, meta, compression=compression)
    report(1.0)
    return written


def level_rects(meta):
    """The (x, y, w, h) atlas rect of each level, recomputed from the metadata."""
    return atlas_layout(meta["width"], meta["height"], meta["gutter"]).rects


def read_mip(path):
    """Levels (float32 arrays, level 0 first) and metadata of a baked atlas.

    Raises exr.ExrError naming the file and what is wrong: not ours, another kind or
    version, corrupt pixels, or a layout that does not match the size it claims.
    """
    path = os.fspath(path)
    atlas, meta = exr.read(path, kind=KIND)
    for key in ("width", "height", "channels", "levels", "gutter"):
        value = meta.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < (0 if key == "gutter" else 1):
            raise exr.ExrError(f"{path}: metadata {key!r} = {value!r} is not a valid count")
    if meta.get("wrap") not in WRAPS:
        raise exr.ExrError(f"{path}: metadata wrap {meta.get('wrap')!r} is not one of {WRAPS}")
    layout = atlas_layout(meta["width"], meta["height"], meta["gutter"])
    if meta["levels"] != len(layout.rects) or meta.get("level_rects") != [list(r) for r in layout.rects]:
        raise exr.ExrError(f"{path}: level rects in the metadata do not match the layout "
                           f"of a {meta['width']} x {meta['height']} texture")
    expected = (layout.height, layout.width, meta["channels"])
    if atlas.shape != expected:
        raise exr.ExrError(f"{path}: atlas is {atlas.shape}, the layout needs {expected}")
    levels = [atlas[y:y + h, x:x + w].astype(np.float32) for x, y, w, h in layout.rects]
    return levels, meta


def read_tile_table(path):
    """{tile number: (x, y, width, height)} of a baked tile table, and its metadata."""
    path = os.fspath(path)
    pixels, meta = exr.read(path, kind=TABLE_KIND)
    try:
        return udim.read_table(pixels), meta
    except ValueError as error:
        raise exr.ExrError(f"{path}: {error}") from None


def read_tiles(path):
    """Levels of every tile of a baked UDIM atlas ({tile number: levels, level 0
    first}) and its metadata. The tile table beside it must be the one baked with it
    and agree with the metadata; raises exr.ExrError naming the file and the fault."""
    path = os.fspath(path)
    atlas, meta = exr.read(path, kind=TILES_KIND)
    table_path = os.path.join(os.path.dirname(path), str(meta.get("table")))
    entries, table_meta = read_tile_table(table_path)
    if table_meta.get("content_hash") != meta.get("table_hash"):
        raise exr.ExrError(f"{path}: its tile table {table_path} was baked with another atlas")
    tiles = {}
    for tile in meta.get("tiles") or []:
        number = tile.get("number")
        layout = atlas_layout(tile["width"], tile["height"], meta["gutter"])
        if entries.get(number) != (tile["x"], tile["y"], tile["width"], tile["height"]):
            raise exr.ExrError(f"{path}: tile {number} is not where the tile table says")
        view = atlas[tile["y"]:tile["y"] + layout.height, tile["x"]:tile["x"] + layout.width]
        if view.shape[:2] != (layout.height, layout.width):
            raise exr.ExrError(f"{path}: tile {number}'s atlas reaches beyond the file")
        tiles[number] = [view[y:y + h, x:x + w].astype(np.float32) for x, y, w, h in layout.rects]
    if set(tiles) != set(entries):
        raise exr.ExrError(f"{path}: the tile table lists tiles {sorted(entries)}, the atlas "
                           f"{sorted(tiles)}")
    return tiles, meta
