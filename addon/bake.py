# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake what a scene's EWA nodes need (mip atlases, weight maps) and point them at it.

The work is done by ``core.cache`` (content-hash keyed, so an unchanged scene bakes
nothing); this module only translates Blender's view of an image — file or packed
data, colour space, alpha mode — and writes the results into the Script nodes.
"""

import dataclasses
import os
import tempfile

import bpy

from . import nodes, preferences, render_settings, scan
from .core import cache, constants, exr, probe

#: Blender's alpha modes -> how ``core.mip`` reads the file's alpha. Channel-packed
#: alpha is data: read as is, never multiplied into the colour.
ALPHA_MODES = {"STRAIGHT": "straight", "PREMUL": "premultiplied",
               "CHANNEL_PACKED": "premultiplied", "NONE": "none"}
DEFAULT_FOLDER = "//ewa_textures"
#: What a node whose texture failed to bake reads: no such file, which Cycles renders
#: pink, as it does any missing texture, rather than a plausible black.
MISSING_ATLAS = "//ewa_textures/bake failed: {name}.exr"


class BakeError(Exception):
    """Something the scene needs could not be baked; the message is one line."""


@dataclasses.dataclass
class BakeReport:
    baked: list = dataclasses.field(default_factory=list)  #: asset paths written now
    cached: list = dataclasses.field(default_factory=list)  #: asset paths already there
    failed: list = dataclasses.field(default_factory=list)  #: (image name, message)
    notes: list = dataclasses.field(default_factory=list)  #: what the user should know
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


#: The colour space whose integer images Cycles keeps encoded and interpolates encoded
#: (ImageMetaData::detect_colorspace), so magnified reconstructions blend encoded values.
SRGB = "sRGB"


def blender_colour_config():
    """Blender's own OCIO config, so every colour-space name Blender offers resolves."""
    path = os.path.join(bpy.utils.resource_path("LOCAL"), "datafiles", "colormanagement",
                        "config.ocio")
    return path if os.path.isfile(path) else None


def image_source(image, folder):
    """A file holding the image's pixels: its own file, or its packed bytes written out."""
    if image.packed_file is not None:
        data = image.packed_file.data
        stem = bpy.path.clean_name(os.path.splitext(os.path.basename(image.filepath or image.name))[0])
        extension = os.path.splitext(image.filepath)[1] or (".exr" if image.is_float else ".png")
        path = os.path.join(folder, "packed", f"{stem}{extension}")
        os.makedirs(os.path.dirname(path), exist_ok=True)
        if not (os.path.isfile(path) and os.path.getsize(path) == len(data)
                and open(path, "rb").read() == data):
            temporary = path + ".tmp"
            with open(temporary, "wb") as handle:
                handle.write(data)
            os.replace(temporary, path)
        return path
    path = bpy.path.abspath(image.filepath, library=image.library)
    if not path:
        raise BakeError(f"image {image.name!r} has no file")
    return os.path.normpath(path)


def _shader_path(path, shown_folder, folder):
    """``path`` as the Script node should name it: under ``//`` when the folder is."""
    if shown_folder.startswith("//"):
        return shown_folder.rstrip("/") + "/" + os.path.relpath(path, folder).replace(os.sep, "/")
    return path


def _texture_jobs(groups, folder):
    """Group trees by (source file, colour space, alpha, wrap): one bake each."""
    jobs, failed = {}, []
    config = blender_colour_config()
    for group in groups:
        image = nodes.bound_image(group)
        if image is None:
            failed.append((group.name, f"node group {group.name!r} has no image"))
            continue
        try:
            source = image_source(image, folder)
        except (BakeError, OSError) as error:
            failed.append((image.name, str(error)))
            continue
        space = "Non-Color" if image.colorspace_settings.is_data else image.colorspace_settings.name
        key = (source, space, ALPHA_MODES.get(image.alpha_mode, "straight"),
               nodes.bound_extension(group).lower())
        jobs.setdefault(key, []).append(group)
    return jobs, failed, config


def bake_steps(scene, report, context=None, texture_progress=None):
    """Bake the scene's needs one asset at a time: yields (assets done, assets in all,
    name of the next) so a modal operator can show progress and stop between assets;
    ``texture_progress(fraction)`` hears how far the current texture is.

    Failures are collected in ``report`` (a BakeReport); the other textures still bake.
    """
    groups = scan.ewa_trees(scene)
    if not groups:
        return
    shown_folder, folder = asset_folder(context)
    report.folder = folder
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as error:
        raise BakeError(f"{folder}: cannot create the bake folder ({error.strerror})") from None
    resolved = render_settings.resolve(scene)
    inputs = render_settings.render_inputs(resolved)
    spec = resolved.weight_map_spec()
    jobs, report.failed, config = _texture_jobs(groups, folder)
    total = len(jobs) + (spec is not None)
    done = 0
    inputs = dict(inputs, orientation_probe=_shader_path(probe.ensure_probe(folder), shown_folder,
                                                         folder),
                  projective_camera=int(scene.camera is None or scene.camera.type != "CAMERA"
                                        or scene.camera.data.type != "PANO"))
    if spec is not None:
        yield done, total, "weight map"
        asset = cache.ensure_weight_map(folder, spec)
        (report.baked if asset.baked else report.cached).append(asset.path)
        inputs = dict(inputs, weight_map=_shader_path(asset.path, shown_folder, folder))
        done += 1
    for (source, space, alpha, wrap), members in jobs.items():
        name = os.path.basename(source)
        yield done, total, name
        if not os.path.isfile(source) and all(_baked_atlas(group) for group in members):
            # a render-farm node given the .blend and its baked folder, not the sources
            report.cached.extend(sorted({_baked_atlas(group) for group in members}))
            report.notes.append(f"{name}: source missing, using the atlas baked before")
            done += 1
            continue
        try:
            asset = cache.ensure_atlas(source, folder, wrap, colorspace=space, alpha=alpha,
                                       ocio_config=config, progress=texture_progress)
        except Exception as error:  # any failure of one texture is that texture's report
            report.failed.append((name, str(error).splitlines()[0] if str(error) else repr(error)))
            for group in members:  # a file that is not there renders pink in Cycles
                nodes.set_inputs(group, {"atlas": MISSING_ATLAS.format(name=name)})
            done += 1
            continue
        (report.baked if asset.baked else report.cached).append(asset.path)
        atlas = _shader_path(asset.path, shown_folder, folder)
        for group in members:
            image = nodes.bound_image(group)
            nodes.set_inputs(group, dict(
                inputs, atlas=atlas, width=asset.meta["width"], height=asset.meta["height"],
                srgb_encoded=int(space == SRGB and image is not None and not image.is_float),
                has_alpha=int(asset.meta["channels"] == 4), wrap=constants.WRAP_CODES[wrap],
                straight_alpha=int(group.get("ewa_straight_alpha", 0)),
                interpolation=nodes.interpolation_code(group)))
        done += 1
    yield done, total, "done"


def bake_scene(scene, context=None, progress=None):
    """Bake everything the EWA nodes that render in ``scene`` need and set their inputs;
    ``progress(fraction, text)`` hears how far it is. Returns a BakeReport."""
    report = BakeReport()
    current = {"done": 0, "total": 1, "name": ""}

    def texture_progress(fraction):
        if progress is not None:
            progress((current["done"] + fraction) / current["total"], current["name"])

    for done, total, name in bake_steps(scene, report, context, texture_progress):
        current.update(done=done, total=total, name=name)
        texture_progress(0.0)
    return report


def _baked_atlas(group):
    """The absolute path of the complete atlas the group reads, or None."""
    atlas = nodes.input_values(group, ("atlas",))["atlas"]
    path = os.path.normpath(bpy.path.abspath(atlas)) if atlas else ""
    if not path or not os.path.isfile(path):
        return None
    try:
        exr.read_meta(path)
    except exr.ExrError:
        return None
    return path


def missing_assets(scene):
    """EWA group trees whose atlas (or weight map) is not on disk: what a render would miss."""
    missing = []
    for group in scan.ewa_trees(scene):
        values = nodes.input_values(group, ("atlas", "weight_source", "weight_map"))
        wanted = [values["atlas"]]
        if values["weight_source"] == constants.SOURCE_MAP:
            wanted.append(values["weight_map"])
        if any(not path or not os.path.isfile(bpy.path.abspath(path)) for path in wanted):
            missing.append(group)
    return missing

