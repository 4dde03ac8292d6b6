# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake what a scene's EWA nodes need and point them at it.

The work is done by ``core.cache`` (content-hash keyed, so an unchanged scene bakes
nothing) on the path the preset chooses (``bake_paths``: what each path bakes and how
its groups are bound); this module does the scene's part: which textures, Blender's
view of each image — file or packed data, colour space, alpha mode, a sequence's
frame, a UDIM image's tiles and which of them the scene's UVs reach — progress and
the report.
"""

import dataclasses
import os
import re
import tempfile

import bpy
import numpy as np

from . import bake_paths, nodes, preferences, render_settings, scan
from .core import encoded_texels, exr, frames, probe, source_image, udim

#: Blender's alpha modes -> how ``core.source_image`` reads the file's alpha. Channel-packed
#: alpha is data: read as is, never multiplied into the colour.
ALPHA_MODES = {"STRAIGHT": "straight", "PREMUL": "premultiplied",
               "CHANNEL_PACKED": "premultiplied", "NONE": "none"}
DEFAULT_FOLDER = "//ewa_textures"


class BakeError(Exception):
    """Something the scene needs could not be baked; the message is one line."""


@dataclasses.dataclass
class BakeReport:
    baked: list = dataclasses.field(default_factory=list)  #: asset paths written now
    cached: list = dataclasses.field(default_factory=list)  #: asset paths already there
    failed: list = dataclasses.field(default_factory=list)  #: (image name, message)
    notes: list = dataclasses.field(default_factory=list)  #: what the user should know
    warnings: list = dataclasses.field(default_factory=list)  #: what changed the texels
    folder: str = ""


def asset_folder(context=None):
    """(folder as the shader should see it, absolute folder) for baked files.

    ``//ewa_textures`` beside a saved .blend, so the file and its folder move together;
    the preferences' cache folder when one is set or the .blend is unsaved.
    """
    chosen = preferences.get(context).cache_folder.strip()
    if not chosen:
        if bpy.data.filepath:
            chosen = DEFAULT_FOLDER
        else:
            chosen = os.path.join(tempfile.gettempdir(), "ewa_texture_filter")
    if chosen.startswith("//") and not bpy.data.filepath:
        chosen = os.path.join(tempfile.gettempdir(), "ewa_texture_filter")
    return chosen, os.path.normpath(bpy.path.abspath(chosen))


def blender_colour_config():
    """Blender's own OCIO config, so every colour-space name Blender offers resolves."""
    path = os.path.join(bpy.utils.resource_path("LOCAL"), "datafiles", "colormanagement",
                        "config.ocio")
    return path if os.path.isfile(path) else None


def _write_packed(folder, name, data):
    """Packed bytes as a file under ``folder/packed`` (rewritten only when they differ)."""
    path = os.path.join(folder, "packed", name)
    os.makedirs(os.path.dirname(path), exist_ok=True)
    if not (os.path.isfile(path) and os.path.getsize(path) == len(data)
            and open(path, "rb").read() == data):
        with exr.replacing(path, "bytes") as temporary, open(temporary, "wb") as handle:
            handle.write(data)
    return path


def _packed_name(image, filepath):
    """Stem and extension for an image's packed bytes written out."""
    stem = bpy.path.clean_name(os.path.splitext(os.path.basename(filepath or image.name))[0])
    return stem, os.path.splitext(filepath)[1] or (".exr" if image.is_float else ".png")


def in_memory(image):
    """True for an image whose pixels Blender holds but no file does: generated, or
    painted and not saved (a UDIM image's tiles are not read from memory)."""
    return image.source == "GENERATED" or (image.source == "FILE" and image.is_dirty)


def memory_source(image, folder, write=True):
    """A file holding the pixels Blender has in memory for ``image``, and the alpha mode
    to read it with: a byte image as an 8-bit PNG (so it bakes as the image saved would),
    a float one as a float32 EXR, an alpha of ones left out. The name carries a hash of
    the pixels: unchanged pixels are written once, changed ones make a new file (and a
    new bake); the image's older files are removed. With ``write`` False only the path
    is worked out."""
    width, height = image.size
    channels = image.channels
    if width < 1 or height < 1 or channels < 1:
        raise BakeError(f"image {image.name!r} has no pixels")
    pixels = np.empty(width * height * channels, dtype=np.float32)
    image.pixels.foreach_get(pixels)
    pixels = pixels.reshape(height, width, channels)[::-1]  # Blender's rows start at the bottom
    if channels == 4 and (pixels[:, :, 3] == 1.0).all():
        pixels = pixels[:, :, :3]  # opaque: RGB, as Blender saves such an image
    if not image.is_float:  # byte buffers: codes / 255, straight alpha, as an 8-bit file
        pixels = np.round(pixels * 255.0).astype(np.uint8)
        alpha = ALPHA_MODES.get(image.alpha_mode, "straight")
    else:  # Cycles takes a float buffer's colour as it is (associated)
        alpha = "none" if image.alpha_mode == "NONE" else "premultiplied"
    stem = bpy.path.clean_name(image.name)
    extension = ".exr" if image.is_float else ".png"
    name = f"{stem}-{exr.content_hash(pixels)[:16]}{extension}"
    path = os.path.join(folder, "memory", name)
    if write and not os.path.isfile(path):
        os.makedirs(os.path.dirname(path), exist_ok=True)
        source_image.save_pixels(path, pixels)
        older = re.compile(re.escape(stem) + r"-[0-9a-f]{16}\.(png|exr)")
        for entry in os.scandir(os.path.dirname(path)):
            if entry.name != name and older.fullmatch(entry.name):
                os.unlink(entry.path)
    return path, alpha


def image_source(image, folder):
    """A file holding the image's pixels: its own file, or its packed bytes written out."""
    if image.packed_file is not None:
        stem, extension = _packed_name(image, image.filepath)
        return _write_packed(folder, f"{stem}{extension}", image.packed_file.data)
    path = bpy.path.abspath(image.filepath, library=image.library)
    if not path:
        raise BakeError(f"image {image.name!r} has no file")
    return os.path.normpath(path)


def is_udim(image):
    return image is not None and image.source == "TILED"


def is_sequence(image):
    return image is not None and image.source == "SEQUENCE"


def frame_source(image, group, scene_frame):
    """The file of an image sequence that ``group`` shows at ``scene_frame``: the frame
    Blender's node picks with the group's frame settings (``nodes.frame_settings``)."""
    settings = nodes.frame_settings(group)
    number = frames.image_frame(scene_frame, settings["frame_start"], settings["frame_duration"],
                                settings["frame_offset"], settings["use_cyclic"])
    first = bpy.path.abspath(image.filepath, library=image.library)
    if not first:
        raise BakeError(f"image {image.name!r} has no file")
    return os.path.normpath(frames.frame_path(first, number))


def tile_numbers(image, reached):
    """The tiles of a UDIM image a render reads: those the UVs reach (``scan.tile_reach``;
    all of them when that is unknown). When the UVs reach none, its first tile, so the
    node still has files to read (it reads none of them: every point is magenta)."""
    have = sorted(tile.number for tile in image.tiles)
    wanted = have if reached is None else [number for number in have if number in reached]
    return wanted or have[:1]


def tile_sources(image, folder, numbers):
    """{tile: file} holding the pixels of tiles ``numbers`` of a UDIM image: its own
    tile files (``<UDIM>`` or ``<UVTILE>`` in its path), or its packed tiles written out."""
    if image.packed_file is not None:
        packed = {entry.tile_number: entry for entry in image.packed_files}
        sources = {}
        for number in numbers:
            if number not in packed:
                raise BakeError(f"image {image.name!r}: tile {number} is not packed")
            stem, extension = _packed_name(image, packed[number].filepath)
            name = f"{stem}{extension}" if str(number) in stem else f"{stem}.{number}{extension}"
            sources[number] = _write_packed(folder, name, packed[number].packed_file.data)
        return sources
    template = bpy.path.abspath(image.filepath, library=image.library)
    try:
        return {number: os.path.normpath(udim.tile_path(template, number)) for number in numbers}
    except ValueError as error:
        raise BakeError(f"image {image.name!r}: {error}") from None


def texture_settings(image, group):
    """(colour space, alpha mode, wrap, encoded blend) the bake reads ``image`` with for
    ``group``; the last is ``encoded_blend``'s."""
    space = "Non-Color" if image.colorspace_settings.is_data else image.colorspace_settings.name
    alpha = ALPHA_MODES.get(image.alpha_mode, "straight")
    return space, alpha, nodes.bound_extension(group).lower(), encoded_blend(image, group, space)


def encoded_blend(image, group, space):
    """The reconstruction ("linear", "cubic") with which Cycles blends ``image``'s texels
    still sRGB-encoded for ``group``'s node, or None (it blends linear values, or reads
    one texel: Closest). Cycles keeps every sRGB image encoded and decodes after the
    blend (``bake_paths.blended_encoded``)."""
    if not bake_paths.blended_encoded(image, space):
        return None
    kind = nodes.INTERPOLATIONS[nodes.bound_interpolation(group)]
    return kind if kind in encoded_texels.BLENDING else None


def _textures(groups, folder, reach, scene_frame):
    """Group trees by what they read: (source, colour space, alpha, wrap, encoded blend),
    one bake each
    (a ``bake_paths.Texture``). A single image's source is its file (a sequence's: the
    file of ``scene_frame``); a UDIM image's the tuple of (tile, file) pairs of the tiles
    any of its groups reads (``reach``: ``scan.tile_reach``). Returns the textures, the
    failures and notes for the user."""
    jobs, failed, udims, notes = {}, [], {}, []
    config = blender_colour_config()
    for group in groups:
        image = nodes.bound_image(group)
        if image is None:
            failed.append((group.name, f"node group {group.name!r} has no image"))
            continue
        settings = texture_settings(image, group)
        if is_udim(image) and image.is_dirty:
            failed.append((image.name, f"image {image.name!r}: UDIM tiles painted and not "
                                       "saved; save the image (Image > Save) to bake them"))
            continue
        if is_udim(image):  # the tiles every group of the image reads (None: all)
            entry = udims.setdefault((image.as_pointer(), settings), [set(), []])
            tiles = reach.get(group.as_pointer())
            entry[0] = None if tiles is None or entry[0] is None else entry[0] | tiles
            entry[1].append(group)
            continue
        try:
            if in_memory(image):
                source, alpha = memory_source(image, folder)
                settings = (settings[0], alpha) + settings[2:]
            elif is_sequence(image):
                source = frame_source(image, group, scene_frame)
            else:
                source = image_source(image, folder)
        except (BakeError, OSError, source_image.TextureError) as error:
            failed.append((image.name, str(error)))
            continue
        jobs.setdefault((source,) + settings, []).append(group)
    for (_, settings), (reached, members) in udims.items():
        image = nodes.bound_image(members[0])
        try:
            numbers = tile_numbers(image, reached)
            sources = tile_sources(image, folder, numbers)
        except (BakeError, OSError) as error:
            failed.append((image.name, str(error)))
            continue
        jobs.setdefault((tuple(sorted(sources.items())),) + settings, []).extend(members)
        notes.append(_udim_note(image, reached, numbers))
    textures = []
    for (source, space, alpha, wrap, blend), members in jobs.items():
        name = os.path.basename(udim_template(members[0]) if isinstance(source, tuple)
                                else source)
        textures.append(bake_paths.Texture(name, source, space, alpha, wrap, config, members,
                                           blend))
    return textures, failed, notes


def _udim_note(image, reached, numbers):
    """What the user should know of a UDIM image: the tiles it reads, and tiles the UVs
    reach that it lacks (magenta in a render, as in Blender's own node)."""
    have = {tile.number for tile in image.tiles}
    listed = ", ".join(map(str, numbers))
    if reached is None:
        note = f"{image.name}: all {len(have)} tile(s) read (the UVs that reach them are not known)"
    elif not reached & have:
        note = f"{image.name}: the UVs reach none of its tiles (tile {listed} baked to have a file)"
    else:
        note = f"{image.name}: tile(s) {listed} of {len(have)} read (the UVs reach no others)"
    lacking = sorted((reached or set()) - have)
    if lacking:
        note += f"; tile(s) {', '.join(map(str, lacking))} reached but not in the image: magenta"
    return note


def bake_steps(scene, report, context=None, texture_progress=None, groups=None):
    """Bake the scene's needs one asset at a time: yields (assets done, assets in all,
    name of the next) so a modal operator can show progress and stop between assets;
    ``texture_progress(fraction)`` hears how far the current texture is. ``groups``
    limits it to some of the scene's EWA group trees (default: all).

    Failures are collected in ``report`` (a BakeReport); the other textures still bake.
    """
    groups = scan.ewa_trees(scene) if groups is None else groups
    if not groups:
        return
    nodes.shader_text()  # a file converted by an older add-on gets this one's inputs
    folder = bake_paths.Folder(*asset_folder(context))
    report.folder = folder.path
    try:
        os.makedirs(folder.path, exist_ok=True)
    except OSError as error:
        raise BakeError(f"{folder.path}: cannot create the bake folder ({error.strerror})"
                        ) from None
    resolved = render_settings.resolve(scene)
    path = bake_paths.chosen(resolved)
    shared_bakes = path.shared_bakes(resolved)
    udims = any(is_udim(nodes.bound_image(group)) for group in groups)
    reach = scan.tile_reach(scene) if udims else {}  # a pass over the meshes' UVs
    textures, report.failed, notes = _textures(groups, folder.path, reach, scene.frame_current)
    report.notes.extend(notes)
    orientation_probe = probe.ensure_probe(folder.path)
    total = len(textures) + len(shared_bakes)
    done = 0
    shared = {}
    for name, ensure in shared_bakes.items():
        yield done, total, name
        asset = shared[name] = ensure(folder.path)
        (report.baked if asset.baked else report.cached).append(asset.path)
        done += 1
    inputs = path.scene_inputs(scene, resolved, folder, orientation_probe, shared)
    for texture in textures:
        yield done, total, texture.name
        if not all(os.path.isfile(file) for file in texture.source_files):
            baked = [path.baked_asset(group) for group in texture.members]
            if all(baked):  # a render-farm node given the .blend and its baked folder
                report.cached.extend(sorted(set(baked)))
                report.notes.append(f"{texture.name}: source missing, using the atlas baked "
                                    "before")
                done += 1
                continue
        try:
            asset = path.bake(texture, folder, texture_progress)
        except bake_paths.Unfiltered as unfiltered:
            report.notes.append(unfiltered.note)
            path.bind(texture, None, folder, inputs, reason=unfiltered.reason)
        except Exception as error:  # any failure of one texture is that texture's report
            report.failed.append((texture.name, str(error).splitlines()[0] if str(error)
                                  else repr(error)))
            path.bind(texture, None, folder, inputs)
        else:
            (report.baked if asset.baked else report.cached).append(asset.path)
            if asset.baked:
                report.warnings.extend(non_finite_warnings(asset.meta))
            path.bind(texture, asset, folder, inputs)
        done += 1
    # the per-texture inputs (a data texture's point read) and the node paths the bake bound
    render_settings.sync(scene)
    yield done, total, "done"


def non_finite_warnings(meta):
    """One line per source file of a bake (a UDIM image's: per tile) whose NaN or infinite
    texels were baked as transparent black (``core.source_image.finite_texels``)."""
    return [f"{entry['source']}: {entry['non_finite_texels']} texel(s) hold NaN or infinite "
            "values; baked as transparent black (0), as Blender's read shows NaN texels"
            for entry in meta.get("tiles") or [meta] if entry.get("non_finite_texels")]


def bake_scene(scene, context=None, progress=None, groups=None):
    """Bake everything the EWA nodes that render in ``scene`` need (or ``groups`` of
    them) and set their inputs; ``progress(fraction, text)`` hears how far it is.
    Returns a BakeReport."""
    report = BakeReport()
    current = {"done": 0, "total": 1, "name": ""}

    def texture_progress(fraction):
        if progress is not None:
            progress((current["done"] + fraction) / current["total"], current["name"])

    for done, total, name in bake_steps(scene, report, context, texture_progress, groups):
        current.update(done=done, total=total, name=name)
        texture_progress(0.0)
    return report


def udim_template(group):
    """The path of the group's UDIM image, its tile token left in (``tex.<UDIM>.png``)."""
    image = nodes.bound_image(group)
    return image.filepath or image.name


def missing_assets(scene):
    """EWA group trees whose atlas (tile table, weight map) is not on disk: what a render
    would miss."""
    path = bake_paths.chosen(render_settings.resolve(scene))
    return [group for group in scan.ewa_trees(scene) if path.missing(group)]
