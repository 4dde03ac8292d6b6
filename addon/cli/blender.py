# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender in this process, as the Blender commands and the demo use it: start it,
register the add-on, open a .blend, prepare, bake and render its scene.

``cli.main`` calls ``start()`` before anything else is imported, because Blender 5.x
must expose its own OpenImageIO before a pip build is loaded (NOTES.md). bpy and the
add-on's Blender modules are imported inside the functions, after ``start()``.
"""

import contextlib
import os
import re
import sys

from .atomic import replacing
from .console import blender_output_hidden, progress_bar, say
from .errors import CliError

#: The first bytes of a .blend: plain, gzip-compressed (before 3.0) or zstd (3.0+).
BLEND_MAGICS = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


def start():
    """Import bpy and expose Blender's bundled modules, before OpenImageIO is imported."""
    try:
        import bpy
    except ImportError as error:
        raise CliError(f"this command needs Blender as a Python module (pip install "
                       f"bpy; see the README): {error}") from None
    from .. import bundled

    bundled.expose()
    return bpy


@contextlib.contextmanager
def addon_registered():
    """The add-on registered in this process for the duration of one command."""
    from .. import register, unregister

    register()
    try:
        yield
    finally:
        unregister()


def blender_message(error):
    """Blender's operator error ("Error: ...\\n") as one line without the prefix."""
    text = str(error).strip().splitlines()[0] if str(error).strip() else repr(error)
    return re.sub(r"^(Error|RuntimeError):\s*", "", text)


def open_blend(path):
    """Open ``path`` (scripts in it are not run); returns its active scene."""
    import bpy

    if not os.path.exists(path):
        raise CliError(f"{path}: no such file")
    if os.path.isdir(path):
        raise CliError(f"{path}: is a folder, not a .blend file")
    try:
        with open(path, "rb") as handle:
            head = handle.read(8)
    except OSError as error:
        raise CliError(f"{path}: {error.strerror}") from None
    if not head.startswith(BLEND_MAGICS):
        raise CliError(f"{path}: not a .blend file")
    try:
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False,
                                 use_scripts=False)
    except RuntimeError as error:
        raise CliError(f"{path}: {blender_message(error)}") from None
    return bpy.context.scene


def prepare_scene(scene, convert, preset, libraries=(), report=say):
    """Apply ``--preset`` (looked up in ``--library`` folders too) and ``--convert`` (in
    memory); returns the converted nodes."""
    from .. import api

    try:
        if preset is not None:
            api.use_preset(scene, preset, libraries)
        if convert:
            return api.convert_scene(scene, report=report)
    except api.EWAError as error:
        raise CliError(str(error)) from None
    return []


def _image_trees(tree, seen):
    """``tree`` and the user node groups inside it, not the EWA groups, each once."""
    from .. import nodes

    if tree is None or tree.as_pointer() in seen or nodes.is_ewa_tree(tree):
        return
    seen.add(tree.as_pointer())
    yield tree
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeGroup" and not node.mute:
            yield from _image_trees(node.node_tree, seen)


def image_texture_nodes(scene):
    """(where, node) for every Image Texture node that renders (not muted, an output
    linked); ``where`` names the material or world and the groups it sits in."""
    from .. import scan

    owners = [(material.name, material.node_tree) for material in scan.rendered_materials(scene)]
    if scene.world is not None:
        owners.append((f"world {scene.world.name}", scene.world.node_tree))
    seen, found = set(), []
    for owner, tree in owners:
        for sub in _image_trees(tree, seen):
            where = owner if sub == tree else f"{owner} > {sub.name}"
            for node in sub.nodes:
                if (node.bl_idname == "ShaderNodeTexImage" and not node.mute
                        and any(output.is_linked for output in node.outputs)):
                    found.append((where, node))
    return found


def image_file(image):
    """The absolute file an image reads, or None when it reads no file (packed, generated)."""
    import bpy

    if image is None or image.packed_file is not None or image.source not in ("FILE", "SEQUENCE",
                                                                               "MOVIE", "TILED"):
        return None
    return os.path.normpath(bpy.path.abspath(image.filepath, library=image.library))


def check_textures(scene):
    """Stop before any work when an Image Texture node that renders has lost its file
    (Cycles would render it pink): one line naming the image and the file."""
    for _where, node in image_texture_nodes(scene):
        image = node.image
        path = image_file(image)
        if path is None or image.source in ("SEQUENCE", "TILED"):
            continue
        if not os.path.isfile(path):
            raise CliError(f"texture {image.name!r}: {path}: no such file")


def _same(path, other):
    """True when two paths name one file (a link or another spelling of it too)."""
    if os.path.normcase(os.path.realpath(path)) == os.path.normcase(os.path.realpath(other)):
        return True
    try:
        return os.path.samefile(path, other)
    except OSError:
        return False


def _reads(image, path):
    """True when ``image`` reads the file ``path`` (a sequence any of its frames, a UDIM
    image any of its tiles)."""
    import bpy

    from ..core import frames, udim

    if image.packed_file is not None or image.source not in ("FILE", "SEQUENCE", "TILED"):
        return False
    own = os.path.normpath(bpy.path.abspath(image.filepath, library=image.library))
    if image.source == "TILED":
        try:
            return any(_same(udim.tile_path(own, tile.number), path) for tile in image.tiles)
        except ValueError:
            return _same(own, path)
    if image.source == "SEQUENCE":
        digits = re.findall(r"\d+", os.path.splitext(os.path.basename(path))[0])
        if digits and _same(frames.frame_path(own, int(digits[-1])), path):
            return True
    return _same(own, path)


def read_by_scene(path, blend_path):
    """Why the open .blend's render reads ``path`` (one phrase), or None: the .blend
    itself, a library it links, an image it holds, a file in its bake folder."""
    import bpy

    from .. import bake as bake_module

    if _same(blend_path, path):
        return "it is the .blend being rendered"
    for library in bpy.data.libraries:
        if _same(bpy.path.abspath(library.filepath), path):
            return f"the .blend links library {library.name!r} from it"
    folder = bake_module.asset_folder()[1]  # first: the add-on's own images read it too
    inside = os.path.relpath(os.path.realpath(path), os.path.realpath(folder))
    if os.path.isfile(path) and not inside.startswith(os.pardir):
        return f"it is in the bake folder {folder}, which holds the baked atlases"
    for image in bpy.data.images:
        if _reads(image, path):
            return f"it is image {image.name!r}'s file"
    return None


def check_outputs(paths, blend_path):
    """Stop before any work when a render's output cannot be written, or would overwrite
    a file the scene reads: one line naming the file and why."""
    for path in paths:
        path = os.path.abspath(path)
        why = read_by_scene(path, blend_path)
        if why:
            raise CliError(f"{path}: the render reads this file ({why}); write it elsewhere")
        if os.path.isdir(path):
            raise CliError(f"{path}: is a folder, not a file to write")
        parent = os.path.dirname(path)
        while not os.path.exists(parent):
            parent = os.path.dirname(parent)
        if not os.path.isdir(parent):
            raise CliError(f"{path}: cannot write: {parent} is a file, not a folder")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise CliError(f"{path}: cannot write in {parent} (permission denied)")


def bake(scene, verbose):
    """``api.bake_scene`` with a progress bar; one line for any failure, one warning line
    on stderr for each source whose texels the bake changed."""
    from .. import api

    with progress_bar("baking") as bar, blender_output_hidden(verbose):
        try:
            report = api.bake_scene(scene, progress=bar, report=None)
        except api.EWAError as error:
            raise CliError(str(error)) from None
    for warning in report.warnings:
        print(f"warning: {warning}", file=sys.stderr, flush=True)
    return report


def write_frame(scene, path):
    """Save the render result to ``path`` through a temporary file in the same folder."""
    import bpy

    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as error:
        raise CliError(f"{path}: cannot create the folder {folder} ({error.strerror})") from None
    with replacing(path) as temporary:
        try:
            bpy.data.images["Render Result"].save_render(filepath=temporary, scene=scene)
        except RuntimeError as error:
            raise CliError(f"{path}: {blender_message(error)}") from None
        if not os.path.isfile(temporary):
            raise CliError(f"{path}: Blender wrote no image")


def render_frame(scene, verbose):
    """Render the current frame; a render the add-on's handler stopped is an error."""
    import bpy

    from .. import handlers

    with blender_output_hidden(verbose):
        try:
            result = bpy.ops.render.render(write_still=False, scene=scene.name)
        except RuntimeError as error:
            raise CliError(f"render failed: {blender_message(error)}") from None
    if handlers.last_failure:
        raise CliError(f"render failed: {handlers.last_failure}")
    if "FINISHED" not in result:
        raise CliError("render failed: Blender cancelled it")
