# SPDX-License-Identifier: GPL-3.0-or-later
"""What the bake tells an EWA group of its node-path files: tree properties naming the
baked atlas and level table (``//`` paths as Blender stores them) and what they hold,
and the images Cycles reads them through. A .blend keeps them: a machine without the
add-on renders the graph as last built."""

import os

import bpy

from ..core import node_atlas

#: Tree properties binding the node path's baked files (set by the bake).
ATLAS_PROP, TABLE_PROP, SIZE_PROP, LEVELS_PROP = ("ewa_node_atlas", "ewa_node_table",
                                                  "ewa_node_size", "ewa_node_levels")
WRAP_PROP, ALPHA_PROP, ATLAS_SIZE_PROP = "ewa_node_wrap", "ewa_node_alpha", "ewa_node_atlas_size"
#: A UDIM atlas set's tile numbers; why the bake left the texture to Blender's read.
TILES_PROP, UNBOUND_PROP = "ewa_node_tiles", "ewa_node_unbound"
_LISTS = (SIZE_PROP, TILES_PROP, ATLAS_SIZE_PROP)
_ALL = (ATLAS_PROP, TABLE_PROP, SIZE_PROP, LEVELS_PROP, WRAP_PROP, ALPHA_PROP, ATLAS_SIZE_PROP,
        TILES_PROP, UNBOUND_PROP)


def bind_atlas(tree, atlas_path, table_path, meta, tiles=()):
    """Point the tree's node path at a baked atlas (``meta``: its metadata, or a UDIM
    set's table's); ``tiles``: the tile numbers of a UDIM atlas set (``atlas_path`` its
    template). Unchanged bindings are left alone (no tree update)."""
    values = {ATLAS_PROP: atlas_path, TABLE_PROP: table_path,
              SIZE_PROP: [meta["width"], meta["height"]], LEVELS_PROP: meta["levels"],
              WRAP_PROP: meta["wrap"], ALPHA_PROP: int(meta["channels"] == 4),
              ATLAS_SIZE_PROP: [meta["atlas_width"], meta["atlas_height"]]}
    if tiles:
        values[TILES_PROP] = sorted(int(number) for number in tiles)
    current = {key: (list(tree[key]) if key in _LISTS else tree[key])
               for key in values if key in tree.keys()}
    tree.pop(UNBOUND_PROP, None)
    if current != values or (TILES_PROP in tree.keys()) != bool(tiles):
        unbind(tree)
        for key, value in values.items():
            tree[key] = value


def unbind(tree, reason=""):
    """Leave the tree to Blender's read; ``reason``, if given, is what the sidebar says."""
    for key in _ALL:
        tree.pop(key, None)
    if reason:
        tree[UNBOUND_PROP] = reason


def is_bound(tree):
    return bool(tree.get(ATLAS_PROP))


def bound_files(tree):
    """Absolute paths of the atlas (each tile's, for a UDIM atlas set) and the level table
    the tree is bound to ("" if unbound)."""
    atlas, table = (os.path.normpath(bpy.path.abspath(tree[key])) if tree.get(key) else ""
                    for key in (ATLAS_PROP, TABLE_PROP))
    tiles = list(tree.get(TILES_PROP, ())) if atlas else ()
    atlases = [node_atlas.tile_atlas_path(atlas, number) for number in tiles] if tiles else [atlas]
    return atlases + [table]


def files_exist(tree):
    """True when the tree is bound to an atlas and a level table that are on disk."""
    return all(path and os.path.isfile(path) for path in bound_files(tree))


def tiles(tree):
    return list(tree.get(TILES_PROP, ()))


def load_image(path, name, tile_numbers=()):
    """The atlas or level table as an image datablock that Cycles reads raw: float, data
    (no colour conversion), channels as stored (no alpha association). ``tile_numbers``:
    of a UDIM atlas set (``path`` holds the tile token); loaded from its first tile's
    file, Blender finds the others, and the Image Texture node reads the tile of each
    coordinate."""
    image = next((i for i in bpy.data.images if i.filepath == path), None)
    if image is None and tile_numbers:
        image = bpy.data.images.load(node_atlas.tile_atlas_path(path, min(tile_numbers)))
        image.source = "TILED"
        image.filepath = path
    elif image is None:
        image = bpy.data.images.load(path, check_existing=True)
    image.name = name
    image.colorspace_settings.is_data = True
    image.alpha_mode = "CHANNEL_PACKED"
    return image
