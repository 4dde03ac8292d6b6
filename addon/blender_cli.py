# SPDX-License-Identifier: GPL-3.0-or-later
"""The command-line commands that run Blender: ``render``, ``bake``, ``info``, ``demo``.

``cli.main`` calls ``start()`` before anything else is imported, because Blender 5.x
must expose its own OpenImageIO before a pip build is loaded (NOTES.md). Each command
registers the add-on in this process (``ewa_texture_filter.register()``), opens the
.blend, works, and unregisters. Blender prints its own reports and render progress on
the process's stdout and stderr; they are kept in a log and dropped unless
``--verbose``, so that the output is ours and a failure is exactly one line.
"""

import contextlib
import ctypes
import json
import os
import re
import signal
import sys
import tempfile
import threading
import time

from .cli import IMAGE_FORMATS, CliError

#: The first bytes of a .blend: plain, gzip-compressed (before 3.0) or zstd (3.0+).
BLEND_MAGICS = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


def start():
    """Import bpy and expose Blender's bundled modules, before OpenImageIO is imported."""
    try:
        import bpy
    except ImportError as error:
        raise CliError(f"this command needs Blender as a Python module (pip install "
                       f"bpy; see the README): {error}") from None
    from . import bundled

    bundled.expose()
    return bpy


# -- console -------------------------------------------------------------------------

class Progress:
    """A progress bar on stderr, drawn only on a terminal (logs and pipes get none).

    It keeps the stderr it was made with, so it still draws while Blender's output
    is hidden (``blender_output_hidden``)."""

    WIDTH = 28

    def __init__(self, label):
        self.label = label
        self.stream = sys.stderr
        self.visible = self.stream.isatty()
        self.drawn = False

    def __call__(self, fraction, text=""):
        if not self.visible:
            return
        fraction = min(max(float(fraction), 0.0), 1.0)
        filled = round(self.WIDTH * fraction)
        bar = "#" * filled + "-" * (self.WIDTH - filled)
        self.stream.write(f"\r{self.label} [{bar}] {fraction:4.0%} {text[:32]:<32}")
        self.stream.flush()
        self.drawn = True

    def close(self):
        if self.drawn:
            self.stream.write("\r" + " " * (len(self.label) + self.WIDTH + 42) + "\r")
            self.stream.flush()
            self.drawn = False


@contextlib.contextmanager
def progress_bar(label):
    bar = Progress(label)
    try:
        yield bar
    finally:
        bar.close()


def _flush_c_streams():
    """Blender also writes with C stdio: flush its buffers before the descriptors move."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextlib.contextmanager
def blender_output_hidden(verbose=False):
    """Send what Blender prints — its C output on file descriptors 1 and 2, and its
    operator reports through ``sys.stdout`` — to a log that is dropped."""
    if verbose:
        yield
        return
    streams = (sys.stdout, sys.stderr)
    for stream in streams:
        stream.flush()
    _flush_c_streams()
    saved = [(fd, os.dup(fd)) for fd in (1, 2)]
    with tempfile.TemporaryFile() as log, open(log.fileno(), "w", closefd=False,
                                               errors="backslashreplace") as text:
        for fd, _ in saved:
            os.dup2(log.fileno(), fd)
        sys.stdout = sys.stderr = text
        try:
            yield
        finally:
            text.flush()
            _flush_c_streams()
            sys.stdout, sys.stderr = streams
            for fd, copy in saved:
                os.dup2(copy, fd)
                os.close(copy)


def say(message):
    print(message, flush=True)


# -- atomic files and interruption ---------------------------------------------------

#: Temporary files being written now: an interruption removes them before exiting.
_being_written = set()


@contextlib.contextmanager
def replacing(path):
    """Yield a temporary name beside ``path``; on success it becomes ``path`` (one
    rename), on failure or interruption it is removed: ``path`` is never half-written."""
    directory, name = os.path.split(os.path.abspath(path))
    stem, extension = os.path.splitext(name)
    temporary = os.path.join(directory, f".{stem}.{os.getpid()}.tmp{extension}")
    _being_written.add(temporary)
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        _being_written.discard(temporary)
        if os.path.exists(temporary):
            os.remove(temporary)


#: Exit statuses of the signals that stop a command (128 + the signal's number).
STOP_SIGNALS = {signal.SIGINT: 130, signal.SIGTERM: 143}


@contextlib.contextmanager
def stop_at_once_on_interrupt():
    """Ctrl-C (or a farm manager's SIGTERM) ends the command at once.

    A render is one long C call: Python's own handler would run only after it, and
    Cycles' Python swallows the KeyboardInterrupt, so the render went on to the last
    frame. Here the signal wakes a thread (``signal.set_wakeup_fd`` writes from C at
    once), which removes the temporary files being written and ends the process:
    finished frames stay, and no file is left half-written.
    """
    wake_read, wake_write = os.pipe()
    os.set_blocking(wake_write, False)
    console = os.dup(2)  # stderr may be sent to Blender's log when the signal comes
    previous = {number: signal.signal(number, lambda *_: None) for number in STOP_SIGNALS}
    previous_fd = signal.set_wakeup_fd(wake_write, warn_on_full_buffer=False)

    def watch():
        received = os.read(wake_read, 1)
        if not received:
            return  # the command ended: the pipe was closed
        for temporary in list(_being_written):
            with contextlib.suppress(OSError):
                os.remove(temporary)
        os.write(console, (b"\n" if os.isatty(console) else b"") + b"error: interrupted\n")
        os._exit(STOP_SIGNALS.get(received[0], 130))

    watcher = threading.Thread(target=watch, name="interrupt watcher", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        signal.set_wakeup_fd(previous_fd)
        for number, handler in previous.items():
            signal.signal(number, handler)
        os.close(wake_write)
        watcher.join()
        os.close(wake_read)
        os.close(console)


# -- session -------------------------------------------------------------------------

@contextlib.contextmanager
def addon_registered():
    """The add-on registered in this process for the duration of one command."""
    import ewa_texture_filter

    ewa_texture_filter.register()
    try:
        yield
    finally:
        ewa_texture_filter.unregister()


def _blender_message(error):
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
        raise CliError(f"{path}: {_blender_message(error)}") from None
    return bpy.context.scene


def prepare_scene(scene, convert, preset, report=say):
    """Apply ``--preset`` and ``--convert`` (in memory); returns the converted nodes."""
    from . import api

    try:
        if convert:
            return api.convert_scene(scene, preset=preset, report=report)
        if preset is not None:
            api.use_preset(scene, preset)
    except api.EWAError as error:
        raise CliError(str(error)) from None
    return []


def _image_trees(tree, seen):
    """``tree`` and the user node groups inside it, not the EWA groups, each once."""
    from . import nodes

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
    from . import scan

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


def bake(scene, verbose):
    """``api.bake_scene`` with a progress bar; one line for any failure."""
    from . import api

    with progress_bar("baking") as bar, blender_output_hidden(verbose):
        try:
            return api.bake_scene(scene, progress=bar, report=None)
        except api.EWAError as error:
            raise CliError(str(error)) from None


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

    The rules are ``cli.RENDER_OUTPUT_HELP``'s.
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


def write_frame(scene, path):
    """Save the render result to ``path`` through a temporary file in the same folder."""
    import bpy

    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    with replacing(path) as temporary:
        try:
            bpy.data.images["Render Result"].save_render(filepath=temporary, scene=scene)
        except RuntimeError as error:
            raise CliError(f"{path}: {_blender_message(error)}") from None
        if not os.path.isfile(temporary):
            raise CliError(f"{path}: Blender wrote no image")


def render_frame(scene, verbose):
    """Render the current frame; a render the add-on's handler stopped is an error."""
    import bpy

    from . import handlers

    with blender_output_hidden(verbose):
        try:
            result = bpy.ops.render.render(write_still=False, scene=scene.name)
        except RuntimeError as error:
            raise CliError(f"render failed: {_blender_message(error)}") from None
    if handlers.last_failure:
        raise CliError(f"render failed: {handlers.last_failure}")
    if "FINISHED" not in result:
        raise CliError("render failed: Blender cancelled it")


def run_render(args):
    with addon_registered():
        with blender_output_hidden(args.verbose):
            scene = open_blend(args.scene)
        check_textures(scene)
        frames = frame_numbers(scene, args.frames)
        if not frames:
            raise CliError(f"{args.scene}: the scene's frame range is empty")
        plan, file_format = output_plan(args.output, args.scene, scene, frames)
        converted = prepare_scene(scene, args.convert, args.preset)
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
    nodes = tuple(
        (node.name, node.bl_idname, node.mute,
         tuple((socket.identifier, _plain(getattr(socket, "default_value", None)))
               for socket in node.inputs if not socket.is_linked),
         tuple(sorted((k, repr(node[k])) for k in node.keys())))
        for node in tree.nodes)
    links = tuple(sorted((link.from_node.name, link.from_socket.identifier,
                          link.to_node.name, link.to_socket.identifier) for link in tree.links))
    return nodes, links, tuple(sorted((k, repr(tree[k])) for k in tree.keys()))


def node_state(scene):
    """Everything a bake, convert or preset can change that the .blend stores: the node
    trees of materials and node groups, the scene's EWA settings and shading system."""
    import bpy

    from . import properties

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
            raise CliError(f"{path}: cannot save: {_blender_message(error)}") from None


def run_bake(args):
    with addon_registered():
        with blender_output_hidden(args.verbose):
            scene = open_blend(args.scene)
        before = node_state(scene)
        converted = prepare_scene(scene, args.convert, args.preset)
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
    from . import convert

    return [{"where": where, "node": node.name,
             "image": node.image.name if node.image else None,
             "file": image_file(node.image), "skipped": convert.why_not_convertible(node)}
            for where, node in image_texture_nodes(scene)]


def scene_report(args):
    from . import api

    with blender_output_hidden(args.verbose):
        scene = open_blend(args.scene)
    image_nodes = convertible_nodes(scene)
    prepare_scene(scene, args.convert, args.preset, report=None)  # info lists what it keeps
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
