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
from .atlas import Layout, pack_levels, tile_numbers, with_extra
from .gaussian_pyramid import bake_levels, level_sizes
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


def build_atlas(levels, wrap, gutter=constants.ATLAS_GUTTER, dtype=np.float32):
    """The atlas array of ``levels`` with gutters filled per ``wrap``; the level table
    (N, 4): x, y, W_l, H_l of each level (float32, what the graph reads)."""
    height, width = levels[0].shape[:2]
    layout = atlas_layout(width, height, gutter)
    return pack_levels(levels, layout, wrap, dtype), np.array(layout.rects, dtype=np.float32)


def table_path(atlas_path):
    """Where a node atlas's level table is: beside it, named after it."""
    return os.path.splitext(os.fspath(atlas_path))[0] + "-levels.exr"


def _half_range(levels):
    """Clamp the levels to what a float16 atlas holds (beyond it a value would become an
    infinity, which poisons every footprint it touches: a texel above 65504, or the
    B-spline coefficients of bright texels); returns how many values were clamped."""
    limit = float(np.finfo(np.float16).max)
    clamped = 0
    for level in levels:
        beyond = np.abs(level) > limit
        if beyond.any():
            clamped += int(np.count_nonzero(beyond))
            np.clip(level, -limit, limit, out=level)
    return clamped


def _atlas_of(path, wrap, colorspace, alpha, ocio_config, encoded_blend, report):
    """(atlas float16, level table, its metadata) of the image at ``path``; levels of
    ``encoded_texels.node_texels`` when Cycles blends it encoded (``encoded_blend``: the
    node's reconstruction)."""
    texture = source_image.load_texture(path, colorspace=colorspace, ocio_config=ocio_config,
                                        alpha=alpha)
    pixels = texture.pixels
    if encoded_blend:
        pixels = encoded_texels.node_texels(pixels, encoded_blend, wrap)
    height, width, channels = pixels.shape
    levels = bake_levels(pixels, wrap, report=report)
    del pixels
    clamped = _half_range(levels)
    atlas, table = build_atlas(levels, wrap, dtype=np.float16)
    meta = {"kind": KIND, "width": width, "height": height, "channels": channels,
            "levels": len(table), "gutter": constants.ATLAS_GUTTER, "wrap": wrap,
            "atlas_width": atlas.shape[1], "atlas_height": atlas.shape[0],
            "source": os.fspath(path), "clamped_values": clamped,
            "non_finite_texels": texture.non_finite_texels, "encoded_blend": encoded_blend or ""}
    return atlas, table, meta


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
    atlas, table, meta = _atlas_of(path, wrap, colorspace, alpha, ocio_config, encoded_blend,
                                   lambda done, total: report(0.8 * done / total))
    with exr.Batch() as batch:  # both files or neither
        table_meta = batch.write(table_path(out_path), table[None, :, :],
                                 with_extra({"kind": TABLE_KIND}, extra_meta), compression="none")
        meta["table_hash"] = table_meta["content_hash"]
        report(0.9)
        written = batch.write(out_path, atlas, with_extra(dict(meta, file_form=file_form),
                                                          extra_meta),
                              compression=FILE_FORMS[file_form], tiled=file_form == "tiled")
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
    table, described = None, []
    with exr.Batch() as batch:  # every tile's atlas and the table, or none of them
        for k, number in enumerate(numbers):
            atlas, table, meta = _atlas_of(
                tiles[number], wrap, colorspace, alpha, ocio_config, encoded_blend,
                lambda done, total, k=k: report(0.95 * (k + done / total) / len(numbers)))
            batch.write(tile_atlas_path(template, number), atlas,
                        with_extra(dict(meta, tile=number, file_form=file_form), extra_meta),
                        compression=FILE_FORMS[file_form], tiled=file_form == "tiled")
            described.append({"number": number, "channels": meta["channels"],
                              "source": meta["source"],
                              "non_finite_texels": meta["non_finite_texels"]})
            del atlas
        width, height = sizes[numbers[0]]
        layout = atlas_layout(width, height)
        written = batch.write(out_table, table[None, :, :], with_extra({
            "kind": TABLE_KIND, "width": width, "height": height,
            "channels": max(tile["channels"] for tile in described), "levels": len(table),
            "wrap": wrap, "atlas_width": layout.width, "atlas_height": layout.height,
            "tiles": described}, extra_meta), compression="none")
    report(1.0)
    return written
