# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path's atlas: its Gaussian levels (``gaussian_pyramid``) in one EXR, and a
level table beside it saying where each level is, which the node graph reads.

A UDIM image's tiles become one atlas file each, named by Blender's tile token, under
one level table: Cycles' Image Texture node picks a tile's file by the tile the graph
adds to its atlas coordinates, so the tiles share one layout.
"""

import os

import numpy as np

from . import constants, encoded_texels, exr, source_image
from .atlas import Layout, pack_levels, tile_numbers, with_extra, wrap_indices
from .gaussian_pyramid import channel_levels, level_sizes
from .wrap import check as check_wrap

#: EXR ``kind`` of the node path's atlas and of its level table.
KIND = "node-atlas"
TABLE_KIND = "node-table"
#: How a node atlas file is written, by form: its compression, and whether it is tiled.
#: ``scanline``, uncompressed: Cycles before 5.2 reads an Image Texture node's whole file at
#: every render session (each F12 render, each frame of an animation), so a compressed
#: atlas would be decoded again each time: a 2048² photo's atlas reads in 92 ms
#: uncompressed against 343 ms as zip, for 1.6x the bytes (docs/mip-layout.md).
#: ``tiled``: 64² tiles, mip-mapped (the levels below 0 zeros, never read:
#: ``exr.write_mipmapped``), zip: Blender 5.2's texture cache streams the tiles the probes
#: touch instead of loading the file (docs/addon.md, "Disk and memory"). The OSL path's
#: atlas stays zips: OIIO's texture system reads only the blocks its lookups need.
FILE_FORMS = {"scanline": "none", "tiled": "zip"}


def check_file_form(file_form):
    if file_form not in FILE_FORMS:
        raise ValueError(f"unknown node atlas file form {file_form!r}; choose one of "
                         f"{', '.join(FILE_FORMS)}")


def atlas_layout(width, height, gutter=constants.ATLAS_GUTTER):
    """Levels 0 and 1 (full size) side by side, then the coarser levels left to right in
    shelves as wide as those two, a shelf as tall as its first level: about 2 W x 1.5 H
    pixels for 2.67 W x H of levels (every level framed by its gutter)."""
    sizes = level_sizes(width, height)
    g = gutter
    shelf_width = sum(w + 2 * g for w, _ in sizes[:2])
    rects, x, y, shelf_height = [], 0, 0, 0
    for w, h in sizes:
        if x and x + w + 2 * g > shelf_width:  # the shelf is full: start the next one
            x, y, shelf_height = 0, y + shelf_height, 0
        rects.append((x + g, y + g, w, h))
        x += w + 2 * g
        shelf_height = max(shelf_height, h + 2 * g)
    atlas_width = max(shelf_width, max(rx + w + g for rx, _, w, _ in rects))
    return Layout(int(atlas_width), int(y + shelf_height), g, tuple(rects))


def level_table(layout):
    """The level table of ``layout`` (N, 4): x, y, W_l, H_l of each level, float32, what the
    graph reads."""
    return np.array(layout.rects, dtype=np.float32)


def build_atlas(levels, wrap, gutter=constants.ATLAS_GUTTER, dtype=np.float32):
    """The atlas array of ``levels`` with gutters filled per ``wrap``; the level table
    (N, 4): x, y, W_l, H_l of each level (float32, what the graph reads)."""
    height, width = levels[0].shape[:2]
    layout = atlas_layout(width, height, gutter)
    return pack_levels(levels, layout, wrap, dtype), level_table(layout)


def table_path(atlas_path):
    """Where a node atlas's level table is: beside it, named after it."""
    return os.path.splitext(os.fspath(atlas_path))[0] + "-levels.exr"


def _half_rows(rows):
    """Rows as float16, clamped to what a float16 atlas holds (beyond it a value would
    become an infinity, which poisons every footprint it touches: a texel above 65504, or
    the B-spline coefficients of bright texels); and how many values were clamped."""
    limit = float(np.finfo(np.float16).max)
    rows = np.asarray(rows, dtype=np.float32)  # a level's precision (float64: one rounding)
    if rows.max() <= limit and rows.min() >= -limit:  # the common case, in two reductions
        return rows.astype(np.float16), 0
    beyond = np.abs(rows) > limit
    clamped = int(np.count_nonzero(beyond))
    if clamped:
        rows = np.clip(rows, -limit, limit)
    return rows.astype(np.float16), clamped


def _atlas_rows(block, width, wrap, gutter):
    """(first row, float16 rows with the gutter columns they fill per ``wrap``, clamped
    values) of one (first row, rows) block of a level ``width`` samples wide: the
    interior cast once, the gutter columns copied from it (a fancy index of every column
    would cost more than the cast)."""
    first, rows = block
    rows, clamped = _half_rows(rows)
    if not gutter or wrap == "clip":
        return first, rows, clamped
    padded = np.empty((rows.shape[0], width + 2 * gutter), dtype=np.float16)
    padded[:, gutter:gutter + width] = rows
    columns = wrap_indices(width, gutter, wrap)
    for side in (slice(0, gutter), slice(gutter + width, None)):
        padded[:, side] = rows[:, columns[side]]
    return first, padded, clamped


def _write_level_rows(image, channel, rect, first, rows, wrap, gutter):
    """Put rows first .. of a level at ``rect`` of the atlas (``_atlas_rows``: with their
    gutter columns), with the gutter rows they fill per ``wrap`` (Clip's gutter stays 0)."""
    x, y, w, h = rect
    if gutter and wrap != "clip":
        image.write(channel, x - gutter, y + first, rows)
        for k, source in enumerate(wrap_indices(h, gutter, wrap)):
            if first <= source < first + rows.shape[0] and not 0 <= k - gutter < h:
                image.write(channel, x - gutter, y - gutter + k, rows[source - first][None])
    else:
        image.write(channel, x, y + first, rows)


def _stream_atlas(batch, out_path, path, wrap, colorspace, alpha, ocio_config, encoded_blend,
                  meta, extra_meta, report, file_form, on_layout=None):
    """Bake the atlas of the image at ``path`` into ``out_path`` of ``batch``, level by
    level and channel by channel (``gaussian_pyramid.channel_levels``): the float32
    texels of level 0, one channel at a time, are the only whole-texture arrays held
    beyond the level in hand, and the atlas is never whole (``exr.StreamedImage``).
    ``encoded_blend``: levels of ``encoded_texels`` node texels. Returns the metadata
    written: the bake's, ``meta``, what ``on_layout(layout)`` returns (called once the
    source is read) and ``extra_meta`` (which may not override the others); the file in
    ``file_form`` (``FILE_FORMS``)."""
    with source_image.SourceImage(path, colorspace, ocio_config, alpha) as source:
        width, height, channels = source.width, source.height, source.channels
        layout = atlas_layout(width, height)
        # Strips a node-texel strip tall: its work starts as soon as the first is read.
        texels = source.strips(encoded_texels.strip_height(width))
        if encoded_blend in encoded_texels.BLENDING:
            texels = encoded_texels.streamed_strips(texels, height, width, encoded_blend, wrap)
        planes = [np.empty((height, width), dtype=np.float32) for _ in range(channels)]
        for first, rows in texels:
            for c in range(channels):
                planes[c][first:first + rows.shape[0]] = rows[:, :, c]
            report(0.2 * min(first + rows.shape[0], height) / height)
    meta = with_extra(dict(meta, kind=KIND, width=width, height=height, channels=channels,
                           levels=len(layout.rects), gutter=layout.gutter, wrap=wrap,
                           atlas_width=layout.width, atlas_height=layout.height,
                           source=os.fspath(path), clamped_values=0,
                           non_finite_texels=source.non_finite_texels,
                           encoded_blend=encoded_blend or "", file_form=file_form,
                           **(on_layout(layout) if on_layout else {})), extra_meta)
    image = batch.stream(out_path, layout.width, layout.height, channels, meta,
                         tiled_compression=FILE_FORMS[file_form] if file_form == "tiled" else None)
    clamped = 0
    for c in range(channels):
        levels = channel_levels(
            planes.pop(0), wrap,
            lambda level, count, c=c: report(0.2 + 0.7 * (c * count + level + 1)
                                             / (channels * count)),
            lambda level, block: _atlas_rows(block, layout.rects[level][2], wrap, layout.gutter))
        for level, blocks in levels:
            rect = layout.rects[level]
            for first, rows, beyond in blocks:
                clamped += beyond
                _write_level_rows(image, c, rect, first, rows, wrap, layout.gutter)
            del rows  # the level's samples may go before the next level's are made
    return image.finish(dict(meta, clamped_values=clamped))


def bake_atlas(path, out_path, wrap, colorspace=None, alpha=None, ocio_config=None,
               file_form="scanline", progress=None, extra_meta=None, encoded_blend=None):
    """Bake the node path's atlas of the image at ``path`` into ``out_path`` and its level
    table beside it (``table_path``), written together (``exr.Batch``: both or neither).
    Returns the atlas metadata. The source is read as ``source_image.load_texture`` reads
    it (scene linear, premultiplied alpha); ``encoded_blend`` ("linear", "cubic" or None):
    the reconstruction Cycles' node blends the file's sRGB-encoded texels with, which the
    levels then integrate (``encoded_texels``); ``file_form`` one of ``FILE_FORMS``."""
    check_wrap(wrap)
    check_file_form(file_form)
    report = progress or (lambda fraction: None)
    report(0.0)
    with exr.Batch() as batch:  # both files or neither
        def write_table(layout):
            table = level_table(layout)[None, :, :]
            written = batch.write(table_path(out_path), table,
                                  with_extra({"kind": TABLE_KIND}, extra_meta), compression="none")
            return {"table_hash": written["content_hash"]}

        written = _stream_atlas(batch, out_path, path, wrap, colorspace, alpha, ocio_config,
                                encoded_blend, {}, extra_meta, report, file_form, write_table)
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
                      ocio_config=None, file_form="scanline", progress=None,
                      extra_meta=None, encoded_blend=None):
    """Bake the node-path atlas of each UDIM tile ({tile number: image path}) into
    ``tile_atlas_path(template, number)``, and their one level table into ``out_table``
    (written last, its metadata naming every tile). Cycles picks a tile's file where the
    graph adds the tile's column and row to its atlas coordinates, so the tiles must share
    one layout: one size (``TileSizeError`` otherwise, before anything is written); the
    files are written together (``exr.Batch``): a tile that fails to bake leaves none.
    Returns the table's metadata, which carries what the graph is built from (size,
    levels, wrap, channels: the largest). ``encoded_blend`` and ``file_form`` as for
    ``bake_atlas``."""
    check_wrap(wrap)
    check_file_form(file_form)
    numbers = tile_numbers(tiles)
    if TILE_TOKEN not in os.fspath(template):
        raise ValueError(f"{template}: a tile atlas template needs the {TILE_TOKEN} token")
    sizes = {number: source_image.image_size(tiles[number]) for number in numbers}
    for number in numbers:
        if sizes[number] != sizes[numbers[0]]:
            raise TileSizeError(
                f"UDIM tile {number} is {sizes[number][0]} x {sizes[number][1]} and tile "
                f"{numbers[0]} {sizes[numbers[0]][0]} x {sizes[numbers[0]][1]}: the node path "
                "needs tiles of one size")
    report = progress or (lambda fraction: None)
    report(0.0)
    described = []
    with exr.Batch() as batch:  # every tile's atlas and the table, or none of them
        for k, number in enumerate(numbers):
            meta = _stream_atlas(
                batch, tile_atlas_path(template, number), tiles[number], wrap, colorspace,
                alpha, ocio_config, encoded_blend, {"tile": number}, extra_meta,
                lambda fraction, k=k: report(0.95 * (k + fraction) / len(numbers)), file_form)
            described.append({"number": number, "channels": meta["channels"],
                              "source": meta["source"],
                              "non_finite_texels": meta["non_finite_texels"]})
        width, height = sizes[numbers[0]]
        layout = atlas_layout(width, height)
        table = level_table(layout)
        written = batch.write(out_table, table[None, :, :], with_extra({
            "kind": TABLE_KIND, "width": width, "height": height,
            "channels": max(tile["channels"] for tile in described), "levels": len(table),
            "wrap": wrap, "atlas_width": layout.width, "atlas_height": layout.height,
            "tiles": described}, extra_meta), compression="none")
    report(1.0)
    return written
