# SPDX-License-Identifier: GPL-3.0-or-later
"""The two paths a baked texture takes into a render, behind one interface.

- ``OslPath``: the OSL script reads a mip atlas (a UDIM image's: one atlas and its tile
  table) and the scene's weight map, named in the Script node's inputs.
- ``NodePath``: Cycles' own nodes read a node atlas and its level table (a UDIM image's:
  an atlas per tile), named in tree properties (``node_path.binding``).

Each answers the same questions: ``cache_key`` and ``bake`` (a texture's asset from the
cache), ``shared_bakes`` and ``scene_inputs`` (what every texture's binding shares),
``bind`` (the texture's groups pointed at its asset, or at none), ``files`` (what a
group is bound to read), ``baked_asset`` (the complete asset it is bound to, which a
render-farm node given the .blend and its bake folder but not the sources reuses),
``missing``, ``status`` (both from ``node_path.policy.status``) and ``summary``.
``chosen`` picks one from the preset's ``path``; ``bake`` does the scene's part (which
textures, their sources, progress, the report).
"""

import dataclasses
import functools
import os

import bpy

from . import nodes, render_settings
from .core import cache, constants, exr, node_atlas
from .node_path import binding, policy

#: What a node whose texture failed to bake reads on the OSL path: no such file, which
#: Cycles renders pink, as it does any missing texture, rather than a plausible black.
MISSING_ATLAS = "//ewa_textures/bake failed: {name}.exr"
#: The colour space whose images Cycles keeps encoded and interpolates encoded
#: (ImageMetaData::detect_colorspace), so its reconstructions blend encoded values.
SRGB = "sRGB"


def blended_encoded(image, space):
    """Whether Cycles blends ``image``'s texels sRGB-encoded, read as ``space``: every
    sRGB file it reads itself (8-, 16-bit or float: measured, SVM and OSL alike), and an
    sRGB byte buffer Blender hands it (generated, painted or packed images); Blender's
    float buffers (a packed 16-bit PNG or EXR, a generated float image: measured) are
    linear already."""
    if space != SRGB:
        return False
    reads_file = (image.source in ("FILE", "TILED") and image.packed_file is None
                  and not image.is_dirty)
    return reads_file or not image.is_float


@dataclasses.dataclass(frozen=True)
class Folder:
    """Where a bake writes (``path``, absolute) and how the shader names it (``shown``:
    under ``//`` beside a saved .blend, so the file and its folder move together)."""

    shown: str
    path: str

    def shader_path(self, path):
        """``path`` as a group names it: under ``//`` when the folder is."""
        if self.shown.startswith("//"):
            return (self.shown.rstrip("/") + "/"
                    + os.path.relpath(path, self.path).replace(os.sep, "/"))
        return path


@dataclasses.dataclass
class Texture:
    """One bake: a texture's source (a file; a UDIM image's ((tile, file), ...)), what it
    is read with (colour space, alpha mode, wrap, OCIO config), its name in the report,
    the EWA groups that show it and the reconstruction their node blends its texels
    with still sRGB-encoded (``bake.encoded_blend``; the levels follow it)."""

    name: str
    source: object
    space: str
    alpha: str
    wrap: str
    config: object
    members: list
    encoded_blend: object = None

    @property
    def tiles(self):
        """{tile: file} of a UDIM image's tiles, else None."""
        return dict(self.source) if isinstance(self.source, tuple) else None

    @property
    def source_files(self):
        tiles = self.tiles
        return list(tiles.values()) if tiles else [self.source]


class Unfiltered(Exception):
    """The path leaves a texture to Blender's own read: ``note`` for the report,
    ``reason`` for the sidebar ("" when the group's status tells it by itself)."""

    def __init__(self, note, reason=""):
        super().__init__(note)
        self.note = note
        self.reason = reason


def _udim_stem(name):
    """Baked file names of a UDIM image: its file name without the token and extension."""
    stem = os.path.splitext(name.replace("<UDIM>", "").replace("<UVTILE>", ""))[0]
    return stem.strip("._-") or "udim"


def _ensure(ensure_tiles, ensure_atlas, texture, folder, progress):
    """The cached asset of ``texture``: ``ensure_tiles`` for a UDIM image's tiles, else
    ``ensure_atlas`` of its file (a path's two cache functions)."""
    if texture.tiles:
        return ensure_tiles(texture.tiles, folder, texture.wrap, colorspace=texture.space,
                            alpha=texture.alpha, ocio_config=texture.config, progress=progress,
                            stem=_udim_stem(texture.name), encoded_blend=texture.encoded_blend)
    return ensure_atlas(texture.source, folder, texture.wrap, colorspace=texture.space,
                        alpha=texture.alpha, ocio_config=texture.config, progress=progress,
                        encoded_blend=texture.encoded_blend)


def _complete(paths):
    """``paths[0]`` when every one of ``paths`` is a complete EXR on disk, else None."""
    try:
        for path in paths:
            if not path or not os.path.isfile(path):
                return None
            exr.read_meta(path)
    except exr.ExrError:
        return None
    return paths[0]


def _absolute(path):
    return os.path.normpath(bpy.path.abspath(path))


def _is_sequence(group):
    image = nodes.bound_image(group)
    return image is not None and image.source == "SEQUENCE"


class OslPath:
    """The OSL script's: the exact texel walk, with OSL on (Cycles on the CPU or OptiX)."""

    name = "osl"
    summary = ("OSL script: the exact texel walk", "OSL shading on: Cycles on the CPU or OptiX")

    def cache_key(self, source, space, alpha, wrap, config, encoded_blend=None):
        """The cache key of a texture's mip atlas (``source`` a file, or a UDIM image's
        {tile: file})."""
        if isinstance(source, dict):
            return cache.tiles_key(source, space, alpha, wrap, config, encoded_blend)
        return cache.texture_key(source, space, alpha, wrap, config, encoded_blend)

    def shared_bakes(self, spec):
        """What every texture's Script node shares, by the progress step baking it:
        {name: ensure(folder) -> Asset}; the weight map when ``spec`` weighs from one."""
        weights = spec.weight_map_spec()
        if weights is None:
            return {}
        return {"weight map": functools.partial(cache.ensure_weight_map, spec=weights)}

    def scene_inputs(self, scene, spec, folder, probe, shared):
        """The Script-node inputs every texture of the bake gets: the render's, the
        orientation ``probe``, the camera's projection and the weight map (``shared``:
        the assets of ``shared_bakes``)."""
        camera = scene.camera
        inputs = dict(render_settings.render_inputs(spec),
                      orientation_probe=folder.shader_path(probe),
                      projective_camera=int(camera is None or camera.type != "CAMERA"
                                            or camera.data.type != "PANO"))
        if "weight map" in shared:
            inputs["weight_map"] = folder.shader_path(shared["weight map"].path)
        return inputs

    def bake(self, texture, folder, progress):
        """The texture's mip atlas (a UDIM image's: atlas and tile table) from the cache."""
        return _ensure(cache.ensure_tiles, cache.ensure_atlas, texture, folder.path, progress)

    def bind(self, texture, asset, folder, inputs, reason=""):
        """Write ``asset`` and ``inputs`` into the texture's Script nodes; with no asset (the
        bake failed), a file that is not there, which Cycles renders pink. (The OSL path
        filters every texture it bakes: ``reason`` is the node path's.)"""
        if asset is None:
            for group in texture.members:
                nodes.set_inputs(group, {"atlas": MISSING_ATLAS.format(name=texture.name),
                                         "tiles": ""})
            return
        meta = asset.meta
        values = dict(inputs, atlas=folder.shader_path(asset.path),
                      has_alpha=int(meta["channels"] == 4),
                      wrap=constants.WRAP_CODES[texture.wrap])
        if texture.tiles:  # each tile's size is in the table
            values.update(tiles=folder.shader_path(cache.table_path(asset.path)),
                          atlas_width=meta["width"], atlas_height=meta["height"],
                          width=1, height=1)
        else:
            values.update(tiles="", atlas_width=0, atlas_height=0, width=meta["width"],
                          height=meta["height"])
        for group in texture.members:
            image = nodes.bound_image(group)
            nodes.set_inputs(group, dict(
                values, straight_alpha=int(group.get("ewa_straight_alpha", 0)),
                srgb_encoded=int(image is not None and blended_encoded(image, texture.space)),
                interpolation=nodes.interpolation_code(group)))

    def files(self, group):
        """Absolute paths of the atlas, tile table and weight map the Script node names
        (the atlas first)."""
        values = nodes.input_values(group, ("atlas", "tiles", "weight_map"))
        return [_absolute(value) for value in values.values() if value]

    def baked_asset(self, group):
        """The absolute path of the complete atlas the group reads (with its complete tile
        table, for a UDIM image), or None."""
        values = nodes.input_values(group, ("atlas", "tiles"))
        return _complete([_absolute(values["atlas"]) if values["atlas"] else ""]
                         + ([_absolute(values["tiles"])] if values["tiles"] else []))

    def missing(self, group):
        """True when the atlas, tile table or weight map the group reads is not on disk."""
        values = nodes.input_values(group, ("atlas", "tiles", "weight_source", "weight_map"))
        wanted = [values["atlas"]] + ([values["tiles"]] if values["tiles"] else [])
        if values["weight_source"] == constants.SOURCE_MAP:
            wanted.append(values["weight_map"])
        return any(not path or not os.path.isfile(bpy.path.abspath(path)) for path in wanted)

    def status(self, group, spec, cached=None, own_read=None, scene=None):
        """One line for the sidebar and ``info`` (``policy.status``'s OSL lines: the script
        reads its atlas whether or not it is ``cached``, under any camera)."""
        return policy.status(group, spec, own_read=own_read)


def atlas_file_form():
    """The node atlas's file form for this Blender (``node_atlas.FILE_FORMS``): tiled and
    mip-mapped from 5.2 on, whose texture cache (on by default) then streams the tiles the
    probes read; before, uncompressed scanlines, which Cycles loads whole fastest."""
    return "tiled" if bpy.app.version >= (5, 2, 0) else "scanline"


class NodePath:
    """The node path's: Cycles' own nodes, on every device, OSL off."""

    name = "nodes"
    summary = ("Node path: Cycles' own nodes, OSL off, every device",
               "Probes at 1 spp; beyond, Blender's read (the samples filter)")

    def cache_key(self, source, space, alpha, wrap, config, encoded_blend=None):
        """The cache key of a texture's node atlas (``source`` a file, or a UDIM image's
        {tile: file}), in this Blender's file form."""
        if isinstance(source, dict):
            return cache.node_tiles_key(source, space, alpha, wrap, config, encoded_blend,
                                        atlas_file_form())
        return cache.node_atlas_key(source, space, alpha, wrap, config, encoded_blend,
                                    atlas_file_form())

    def shared_bakes(self, spec):
        """Nothing: the node path weighs its probes itself."""
        return {}

    def scene_inputs(self, scene, spec, folder, probe, shared):
        """Nothing: the render's values reach the graphs per render (``policy.apply``)."""
        return {}

    def bake(self, texture, folder, progress):
        """The texture's node atlas and level table (a UDIM image's: one atlas per tile)
        from the cache. Image sequences, and UDIM tiles of different sizes, raise
        Unfiltered: a .blend opened without the add-on would show one frame's atlas on
        every frame (Blender's node reads each frame's file), and the graph reads every
        tile with one layout."""
        if _is_sequence(texture.members[0]):
            raise Unfiltered(f"{texture.name}: image sequences are filtered by the OSL path "
                             "only (the Reference preset); the node path shows Blender's own read")
        try:
            form = atlas_file_form()
            return _ensure(functools.partial(cache.ensure_node_tiles, file_form=form),
                           functools.partial(cache.ensure_node_atlas, file_form=form),
                           texture, folder.path, progress)
        except node_atlas.TileSizeError as error:
            raise Unfiltered(f"{texture.name}: {error}; the node path shows Blender's own read "
                             "(the Reference preset's OSL path filters them)",
                             reason="UDIM tiles of different sizes (the OSL path filters them)"
                             ) from None

    def bind(self, texture, asset, folder, inputs, reason=""):
        """Point the texture's groups at ``asset``; with none, leave them to Blender's read
        (``reason``: what the sidebar says why)."""
        if asset is None:
            for group in texture.members:
                binding.unbind(group, reason=reason)
            return
        if texture.tiles:
            atlas, table = cache.node_tiles_template(asset.path), asset.path
        else:
            atlas, table = asset.path, node_atlas.table_path(asset.path)
        for group in texture.members:
            binding.bind_atlas(group, folder.shader_path(atlas), folder.shader_path(table),
                               asset.meta, texture.tiles or ())

    def files(self, group):
        """Absolute paths of the atlases (each tile's, for a UDIM atlas set) and the level
        table the group is bound to (the atlases first)."""
        return [path for path in binding.bound_files(group) if path]

    def baked_asset(self, group):
        """The absolute path of the complete atlas the group is bound to (with its level
        table), or None."""
        return _complete(binding.bound_files(group))

    def missing(self, group):
        """True when the group should read baked files that are not on disk (a group left
        to Blender's own read misses nothing)."""
        if _is_sequence(group) or group.get(binding.UNBOUND_PROP):
            return False
        return not binding.files_exist(group)

    def status(self, group, spec, cached=None, own_read=None, scene=None):
        """One line for the sidebar and ``info`` (``policy.status``); ``cached``: whether
        the group's atlas is in the cache, when known (a render binds it itself);
        ``scene``: the render's (its camera)."""
        return policy.status(group, spec, baked=cached, own_read=own_read, scene=scene)


#: The paths by the preset's ``path`` value.
PATHS = {OslPath.name: OslPath(), NodePath.name: NodePath()}


def chosen(spec):
    """The path a render of ``spec`` (a FilterSpec) takes: its preset's ``path``."""
    return PATHS[spec.settings["path"]]
