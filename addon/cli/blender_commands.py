# SPDX-License-Identifier: GPL-3.0-or-later
"""The command-line commands that run Blender: ``render``, ``bake``, ``info``, ``demo``.

Each registers the add-on in this process (``blender.addon_registered``), opens the
.blend, works, and unregisters; ``run`` stops at once on Ctrl-C, leaving no file
half-written (``atomic``).
"""

import json
import os
import re
import time

from .atomic import stop_at_once_on_interrupt
from .blender import (addon_registered, bake, blender_message, check_outputs, check_textures,
                      image_file, image_texture_nodes, open_blend, prepare_scene, render_frame,
                      write_frame)
from .console import blender_output_hidden, progress_bar, say
from .errors import CliError
from .image_formats import IMAGE_FORMATS


def _baked_line(report):
    return (f"baked {len(report.baked)} file(s), {len(report.cached)} already cached"
            + (f", in {report.folder}" if report.folder else ""))


# -- render --------------------------------------------------------------------------

def frame_numbers(scene, frames):
    if frames is None:
        return [scene.frame_current]
    if frames == "all":
        return list(range(scene.frame_start, scene.frame_end + 1, max(scene.frame_step, 1)))
    first, last = frames
    return list(range(first, last + 1))


def _numbered(name, frame):
    """Every run of '#' in ``name`` -> the frame number, zero-padded to the run's length."""
    return re.sub(r"#+", lambda run: f"{frame:0{len(run.group())}d}", name)


def output_plan(output, blend_path, scene, frames):
    """[(frame, file)], and the file format to write (None: the scene's own).

    The rules are ``arguments.RENDER_OUTPUT_HELP``'s.
    """
    extension = os.path.splitext(output)[1].lower()
    folder = (output.endswith(("/", os.sep)) or os.path.isdir(output)
              or extension not in IMAGE_FORMATS)
    if folder:
        if scene.render.is_movie_format:
            file_format, suffix = "PNG", ".png"
        else:
            file_format, suffix = None, scene.render.file_extension
        stem = os.path.splitext(os.path.basename(blend_path))[0]
        return [(frame, os.path.join(output, f"{stem}_{frame:04d}{suffix}")) for frame in frames], file_format
    if "#" not in os.path.basename(output):
        if len(frames) > 1:
            raise CliError(f"{output} names one file but {len(frames)} frames are asked: put "
                           "'#' in the name for the frame number (e.g. frame_####.png) or "
                           "give a folder")
        return [(frames[0], output)], IMAGE_FORMATS[extension]
    directory, name = os.path.split(output)
    return ([(frame, os.path.join(directory, _numbered(name, frame))) for frame in frames],
            IMAGE_FORMATS[extension])


def use_file_format(scene, file_format):
    """Write ``file_format`` with its usual settings (in memory; the .blend is not saved)."""
    settings = scene.render.image_settings
    if hasattr(settings, "media_type") and settings.media_type != "IMAGE":
        settings.media_type = "IMAGE"
    if settings.file_format == file_format:
        return
    settings.file_format = file_format
    if file_format == "OPEN_EXR":
        settings.color_depth = "32"
    elif file_format in ("PNG", "TIFF"):
        settings.color_depth = "8"


def set_samples(scene, samples):
    if scene.render.engine == "CYCLES":
        scene.cycles.samples = samples
    elif hasattr(scene, "eevee"):
        scene.eevee.taa_render_samples = samples
    else:
        raise CliError(f"--samples: the render engine {scene.render.engine} has no samples setting")


def run_render(args):
    with addon_registered():
        with blender_output_hidden(args.verbose):
            scene = open_blend(args.scene)
        check_textures(scene)
        frames = frame_numbers(scene, args.frames)
        if not frames:
            raise CliError(f"{args.scene}: the scene's frame range is empty")
        plan, file_format = output_plan(args.output, args.scene, scene, frames)
        check_outputs([path for _, path in plan], args.scene)
        converted = prepare_scene(scene, args.convert, args.preset, args.library)
        if args.convert:
            say(f"converted {len(converted)} Image Texture node(s) to EWA nodes")
        report = bake(scene, args.verbose)
        if report.folder:
            say(_baked_line(report))
        if args.samples is not None:
            set_samples(scene, args.samples)
        if file_format is not None:
            use_file_format(scene, file_format)
        started = time.perf_counter()
        with progress_bar("rendering") as bar:
            for done, (frame, path) in enumerate(plan):
                bar(done / len(plan), f"frame {frame}")
                scene.frame_set(frame)
                render_frame(scene, args.verbose)
                write_frame(scene, path)
                bar.close()
                say(f"wrote {path}")
        say(f"rendered {len(plan)} frame(s) in {time.perf_counter() - started:.1f} s")


# -- bake ----------------------------------------------------------------------------

def _plain(value):
    """A socket value as something comparable (vectors and colours become tuples)."""
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    try:
        return tuple(round(float(v), 9) for v in value)
    except TypeError:
        return repr(value)


def _tree_state(tree):
    """A tree's nodes (by name: a node taken out and put back is no change), links and
    properties."""
    nodes = tuple(sorted(
        (node.name, node.bl_idname, node.mute,
         tuple((socket.identifier, _plain(getattr(socket, "default_value", None)))
               for socket in node.inputs if not socket.is_linked),
         tuple(sorted((k, repr(node[k])) for k in node.keys())))
        for node in tree.nodes))
    links = tuple(sorted((link.from_node.name, link.from_socket.identifier,
                          link.to_node.name, link.to_socket.identifier) for link in tree.links))
    return nodes, links, tuple(sorted((k, repr(tree[k])) for k in tree.keys()))


def node_state(scene):
    """Everything a bake, convert or preset can change that the .blend stores: the node
    trees of materials and node groups, the scene's EWA settings and shading system."""
    import bpy

    from .. import properties

    trees = {f"material {m.name}": _tree_state(m.node_tree)
             for m in bpy.data.materials if m.node_tree is not None}
    trees.update({f"node group {g.name}": _tree_state(g) for g in bpy.data.node_groups})
    settings = json.dumps(properties.settings_dict(scene), sort_keys=True, default=str)
    osl = scene.cycles.shading_system if scene.render.engine == "CYCLES" else None
    return trees, settings, osl


def _changes(before, after):
    """What differs between two ``node_state``s, in words."""
    trees_before, settings_before, osl_before = before
    trees_after, settings_after, osl_after = after
    names = sorted(name for name in set(trees_before) | set(trees_after)
                   if trees_before.get(name) != trees_after.get(name))
    changes = names[:3] + ([f"{len(names) - 3} more node tree(s)"] if len(names) > 3 else [])
    if settings_before != settings_after:
        changes.append("the EWA settings")
    if osl_before != osl_after:
        changes.append("the shading system")
    return changes


def save_blend(path, verbose):
    import bpy

    with blender_output_hidden(verbose):
        try:
            bpy.ops.wm.save_mainfile(filepath=os.path.abspath(path))
        except RuntimeError as error:
            raise CliError(f"{path}: cannot save: {blender_message(error)}") from None


def stored_state(path, verbose):
    """Open ``path``; returns its scene and its ``node_state`` as the file stores it, taken
    before the add-on's load handler syncs the nodes to this machine (a group whose baked
    files are missing is rewired to Blender's read, which the bake undoes: comparing with
    the synced state would call an unchanged file changed)."""
    import bpy

    stored = []

    @bpy.app.handlers.persistent  # else the load drops it before it runs
    def remember(*_args):
        stored.append(node_state(bpy.context.scene))

    bpy.app.handlers.load_post.insert(0, remember)
    try:
        with blender_output_hidden(verbose):
            scene = open_blend(path)
    finally:
        if remember in bpy.app.handlers.load_post:
            bpy.app.handlers.load_post.remove(remember)
    return scene, stored[0] if stored else node_state(scene)


def run_bake(args):
    with addon_registered():
        scene, before = stored_state(args.scene, args.verbose)
        converted = prepare_scene(scene, args.convert, args.preset, args.library)
        if args.convert:
            say(f"converted {len(converted)} Image Texture node(s) to EWA nodes")
        report = bake(scene, args.verbose)
        if not report.folder:
            say(f"{args.scene}: no EWA nodes to bake for"
                + ("" if args.convert else " (--convert makes them from Image Texture nodes)"))
        else:
            say(_baked_line(report))
        changes = _changes(before, node_state(scene))
        if not changes:
            say(f"{args.scene} is up to date: nothing to save")
        elif args.save:
            save_blend(args.scene, args.verbose)
            say(f"saved {args.scene} ({', '.join(changes)} changed)")
        else:
            say(f"{args.scene} not saved: {', '.join(changes)} changed; run again with --save "
                "to keep that in the .blend")


# -- info ----------------------------------------------------------------------------

def convertible_nodes(scene):
    """What ``--convert`` would do with each Image Texture node that renders."""
    from .. import convert

    return [{"where": where, "node": node.name,
             "image": node.image.name if node.image else None,
             "file": image_file(node.image), "skipped": convert.why_not_convertible(node)}
            for where, node in image_texture_nodes(scene)]


def scene_report(args):
    from .. import api

    with blender_output_hidden(args.verbose):
        scene = open_blend(args.scene)
    image_nodes = convertible_nodes(scene)
    prepare_scene(scene, args.convert, args.preset, args.library, report=None)  # info lists what it keeps
    info = api.scene_info(scene)
    return dict(info, file=os.path.abspath(args.scene), scene=scene.name,
                engine=scene.render.engine, converted_in_memory=bool(args.convert),
                image_texture_nodes=image_nodes)


def _describe(info):
    lines = [f"{info['file']}, scene {info['scene']!r} ({info['engine']})"]
    textures = info["textures"]
    if textures:
        lines.append(f"{info['ewa_nodes']} EWA node(s); bake folder {info['shown_folder']}"
                     + (f" ({info['folder']})" if info["shown_folder"] != info["folder"] else ""))
        groups = {"cached": [t for t in textures if t["cached"]],
                  "to bake": [t for t in textures if not t["cached"] and not t["problem"]],
                  "cannot bake": [t for t in textures if t["problem"]]}
        for title, entries in groups.items():
            if entries:
                lines.append(f"{title}:")
            for t in entries:
                where = t["atlas"] if t["cached"] else t["problem"] or t["source"]
                lines.append(f"  {t['image'] or '(no image)'} [{t['group']}, "
                             f"{t['extension'].lower()}]: {where}")
                if t.get("path"):
                    lines.append(f"    renders: {t['path']}")
                if t.get("note"):
                    lines.append(f"    note: {t['note']}")
                if t.get("usage"):
                    u = t["usage"]
                    lines.append(f"    use: {u['class']}{' (set by hand)' if u['set_by_hand'] else ''}"
                                 f" ({', '.join(u['feeds']) or 'feeds nothing'})")
    else:
        lines.append("no EWA nodes")
    convertible = [n for n in info["image_texture_nodes"] if not n["skipped"]]
    kept = [n for n in info["image_texture_nodes"] if n["skipped"]]
    if convertible:
        lines.append(f"Image Texture nodes --convert would convert: {len(convertible)}")
        lines.extend(f"  {n['where']}/{n['node']}: {n['image']}" for n in convertible)
    if kept:
        lines.append(f"Image Texture nodes --convert would keep: {len(kept)}")
        lines.extend(f"  {n['where']}/{n['node']}: {n['skipped']}" for n in kept)
    settings = info.get("settings") or {}
    if settings:
        lines.append("EWA settings: " + ", ".join(f"{k}={v}" for k, v in settings.items()))
    if info.get("texture_pass"):
        lines.append(info["texture_pass"])
    lines.extend(f"warning: {w}" for w in info.get("warnings", []))
    return "\n".join(lines)


def run_info(args):
    with addon_registered():
        info = scene_report(args)
    if args.json:
        print(json.dumps(info, indent=2, sort_keys=True, default=str))
    else:
        print(_describe(info))


# -- demo ----------------------------------------------------------------------------

def run_demo(args):
    from . import demo

    with addon_registered():
        demo.run(args.output, resolution=args.resolution, update_docs=args.update_docs,
                 verbose=args.verbose)


COMMANDS = {"render": run_render, "bake": run_bake, "info": run_info, "demo": run_demo}


def run(args):
    with stop_at_once_on_interrupt():
        COMMANDS[args.command](args)
