# SPDX-License-Identifier: GPL-3.0-or-later
"""The command line's parser: every sub-command, its arguments and their checks.

A bad argument is refused here, before Blender starts or any file is touched; each
sub-command's ``run`` is in ``commands``.
"""

import argparse
import ast
import os
import re

from ..core import constants, kernels
from ..core.wrap import WRAPS
from . import commands
from .image_formats import IMAGE_FORMATS

#: Commands that need Blender: ``main`` starts it before parsing (``commands.in_blender``).
BLENDER_COMMANDS = ("render", "bake", "info", "demo")


class Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (``error: ...``) and exit status 2."""

    def error(self, message):
        command = self.prog.split()[-1]
        where = "" if command == "ewa_texture_filter" else f"{command}: "
        self.exit(2, f"error: {where}{message} (see --help)\n")


def _param(text):
    name, sep, value = text.partition("=")
    if not sep or not name.isidentifier():
        raise argparse.ArgumentTypeError(f"expected NAME=VALUE, got {text!r}")
    try:
        parsed = ast.literal_eval(value)
    except (ValueError, SyntaxError):
        raise argparse.ArgumentTypeError(f"{name}: {value!r} is not a number") from None
    if not isinstance(parsed, (int, float)) or isinstance(parsed, bool):
        raise argparse.ArgumentTypeError(f"{name}: {value!r} is not a number")
    return name, parsed


def _size(text):
    from ..core import weightmap

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be an integer, got {text!r}") from None
    if not 2 <= value <= weightmap.MAX_SIZE:
        raise argparse.ArgumentTypeError(f"size must be from 2 to {weightmap.MAX_SIZE}, got {value}")
    return value


def _output_path(text):
    if not text.strip():
        raise argparse.ArgumentTypeError("the output path is empty")
    return text


def _counted(minimum, maximum, what):
    """An argparse type: an integer from ``minimum`` to ``maximum``."""
    def parse(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{what} must be an integer, got {text!r}") from None
        if not minimum <= value <= maximum:
            raise argparse.ArgumentTypeError(f"{what} must be from {minimum} to {maximum}, "
                                             f"got {value}")
        return value
    return parse


def _frames(text):
    """``A-B`` (inclusive), ``N``, or ``all`` (the scene's frame range) -> (A, B) or "all"."""
    if text == "all":
        return text
    match = re.fullmatch(r"(\d+)(?:-(\d+))?", text.strip())
    if match is None:
        raise argparse.ArgumentTypeError(f"frames must be A-B, N or all, got {text!r}")
    first = int(match.group(1))
    last = int(match.group(2)) if match.group(2) is not None else first
    if last < first:
        raise argparse.ArgumentTypeError(f"frames {text!r}: the last frame is before the first")
    return first, last


def _render_output(text):
    """``-o`` of ``render``: a file, a file pattern with ``#`` or a folder (see --help)."""
    text = _output_path(text)
    extension = os.path.splitext(text.rstrip("/" + os.sep))[1].lower()
    if text.endswith(("/", os.sep)) or os.path.isdir(text):
        if "#" in text:
            raise argparse.ArgumentTypeError(f"{text}: '#' belongs in a file name, not a folder")
        return text
    if extension and extension not in IMAGE_FORMATS:
        raise argparse.ArgumentTypeError(
            f"{text}: unknown image extension {extension!r} (use one of "
            f"{', '.join(sorted(IMAGE_FORMATS))}, or a folder)")
    if "#" in os.path.dirname(text):
        raise argparse.ArgumentTypeError(f"{text}: '#' belongs in the file name, not a folder")
    return text


RENDER_OUTPUT_HELP = """\
where the frames go. A file (frame.png) takes one frame; put '#' in its name for
the frame number, zero-padded to as many digits as there are '#' (out/f_####.exr),
to render several. The extension picks the format: .png (8-bit), .exr (32-bit
float), .jpg, .tif. A folder (an existing one, or a path ending in '/' or without
an extension) gets SCENE_####.EXT in the scene's own output format (PNG if that is
a movie format). Each frame is written to a temporary file and renamed, so an
interrupted render leaves no half-written frame; folders are made when the first
frame is written."""


def _library(text):
    """``--library NAME=FOLDER`` -> (name, folder); the name is checked as the list's are."""
    from ..core import preset_discovery, preset_schema

    name, sep, folder = text.partition("=")
    if not sep or not folder.strip():
        raise argparse.ArgumentTypeError(f"expected NAME=FOLDER, got {text!r}")
    try:
        preset_discovery.check_library_name(name)
    except preset_schema.PresetError as error:
        raise argparse.ArgumentTypeError(str(error)) from None
    return name, folder


LIBRARY_HELP = ("a preset library folder, searched after the shipped and user presets and "
                "the libraries of the add-on's preferences (repeat for several, searched "
                "in order)")


def _add_library_argument(command):
    command.add_argument("--library", type=_library, action="append", default=[],
                         metavar="NAME=FOLDER", help=LIBRARY_HELP)


def _add_scene_arguments(command, convert_help):
    command.add_argument("scene", metavar="SCENE.blend", help="the .blend file")
    command.add_argument("--convert", action="store_true", help=convert_help)
    command.add_argument("--preset", metavar="NAME",
                         help="apply this EWA preset first (shipped, the user's or a "
                              "library's: `presets list` shows them)")
    _add_library_argument(command)
    command.add_argument("-v", "--verbose", action="store_true",
                         help="show Blender's own messages")


def _add_blender_commands(subcommands):
    render = subcommands.add_parser(
        "render", help="render a .blend in the background (never saves it)",
        description="Render SCENE.blend with Cycles in the background: optionally convert "
                    "its Image Texture nodes to EWA nodes, bake what the EWA nodes need "
                    "(cached files are reused), then render each frame. The .blend itself "
                    "is never saved.")
    _add_scene_arguments(render, "replace every flat Image Texture node by an EWA node "
                                 "first (in memory only)")
    render.add_argument("--samples", type=_counted(1, 1 << 24, "samples"), metavar="N",
                        help="samples per pixel (default: the scene's)")
    render.add_argument("--frames", type=_frames, metavar="A-B",
                        help="frames A to B inclusive, N, or 'all' for the scene's range "
                             "(default: the scene's current frame)")
    render.add_argument("-o", "--output", type=_render_output, required=True, metavar="OUT",
                        help=RENDER_OUTPUT_HELP)

    bake = subcommands.add_parser(
        "bake", help="bake the mip atlases and weight maps a .blend's EWA nodes need",
        description="Bake what the EWA nodes of SCENE.blend need into its bake folder "
                    "(//ewa_textures beside the .blend); unchanged textures are found in "
                    "the cache. The baked files are found again from the EWA nodes' "
                    "settings, so the .blend needs saving only when the bake (or "
                    "--convert, --preset) changed those: without --save the command says "
                    "whether it would.")
    _add_scene_arguments(bake, "replace every flat Image Texture node by an EWA node first")
    bake.add_argument("--save", action="store_true",
                      help="save the .blend if its EWA nodes changed (Blender keeps the "
                           "previous version as SCENE.blend1)")

    info = subcommands.add_parser(
        "info", help="what a bake of a .blend would bake, and what is already cached",
        description="List the EWA nodes of SCENE.blend, the textures a bake would bake "
                    "and which of them are cached, the Image Texture nodes --convert "
                    "would convert, and the EWA settings. Changes nothing.")
    _add_scene_arguments(info, "show the scene as `render --convert` would see it")
    info.add_argument("--json", action="store_true", help="print JSON, for scripts")

    demo = subcommands.add_parser(
        "demo", help="render the embedded scene with Blender's filtering and with EWA, "
                     "at equal render time, against a many-sample reference",
        description="The README's main job: BENCHMARK's grazing plane with scikit-image's "
                    "brick photograph, rendered by Cycles as a user renders (its default "
                    "pixel filter, Blackman-Harris 1.5 px): the EWA node (after convert and "
                    "bake) at 1 sample, the Image Texture node (SVM, and OSL = OpenImageIO's "
                    "filter) at the most samples that render no slower, each compared per "
                    "band with the Image Texture node (Closest) at 4096 samples; writes the "
                    "pictures, a side-by-side picture, demo.blend and the error table.")
    demo.add_argument("-o", "--output", type=_output_path, default="out/demo", metavar="DIR")
    demo.add_argument("--resolution", type=_counted(16, 4096, "resolution"), default=256,
                      metavar="PIXELS", help="square image size (default 256)")
    demo.add_argument("--update-docs", action="store_true",
                      help="also copy the side-by-side picture to docs/images/demo.png of "
                           "this checkout")
    demo.add_argument("-v", "--verbose", action="store_true",
                      help="show Blender's own messages")
    for command in (render, bake, info, demo):
        command.set_defaults(run=commands.in_blender)


PRESETS_DESCRIPTION = """\
The presets every EWA command sees, read as TOML data without Blender: the shipped
ones, the user's (in Blender's user config folder) and each library folder (the
add-on's preferences keep their list in ewa_texture_filter/libraries.toml there;
--library adds more). A name is the preset of the first of these holding its file;
later files of the same name are listed as shadowed."""


def _add_presets_command(subcommands):
    command = subcommands.add_parser("presets", help="list, show and check EWA presets "
                                                     "and preset libraries (no Blender needed)",
                                     description=PRESETS_DESCRIPTION)
    actions = command.add_subparsers(dest="action", required=True)
    listing = actions.add_parser("list", help="every preset with its source and path")
    show = actions.add_parser("show", help="the preset a name resolves to, and its settings")
    show.add_argument("name", metavar="NAME")
    for action in (listing, show):
        action.add_argument("--json", action="store_true", help="print JSON, for scripts")
        action.add_argument("--config", metavar="DIR",
                            help="Blender's user config folder (default: found as Blender "
                                 "finds it, the newest version's)")
        _add_library_argument(action)
    check = actions.add_parser("check", help="validate every preset file of a library "
                                             "folder (for a studio's CI): exits 1 naming "
                                             "each bad file")
    check.add_argument("folder", metavar="FOLDER")
    listing.set_defaults(run=commands.presets_list)
    show.set_defaults(run=commands.presets_show)
    check.set_defaults(run=commands.presets_check)


def parser():
    from ..core import weightmap

    top = Parser(prog="python -m ewa_texture_filter", description="EWA Texture Filter tools")
    subcommands = top.add_subparsers(dest="command", required=True)
    _add_blender_commands(subcommands)
    _add_presets_command(subcommands)

    bake = subcommands.add_parser("bake-weights", help="bake a kernel into a weight-map EXR")
    bake.add_argument("--kernel", default="gaussian", choices=sorted(kernels.KERNELS))
    bake.add_argument("--layout", default="1d", choices=weightmap.LAYOUTS)
    bake.add_argument("--size", type=_size, default=constants.DEFAULT_TABLE_SIZE)
    bake.add_argument("--indexing", choices=weightmap.INDEXINGS,
                      help="1d maps only: read at r or at r^2 (default r2)")
    bake.add_argument("--param", type=_param, action="append", default=[],
                      metavar="NAME=VALUE", help="kernel parameter, e.g. sigma_px=0.5")
    bake.add_argument("-o", "--output", type=_output_path, required=True, metavar="FILE.exr")
    bake.set_defaults(run=commands.bake_weights)

    mip = subcommands.add_parser("bake-mip", help="bake a texture's mip atlas EXR")
    mip.add_argument("texture")
    mip.add_argument("--wrap", default="repeat", choices=WRAPS)
    mip.add_argument("--colorspace", help="source colour space (default: sRGB for 8/16-bit "
                                          "files, linear for float files)")
    mip.add_argument("-o", "--output", type=_output_path, required=True, metavar="FILE.exr")
    mip.set_defaults(run=commands.bake_mip)

    header = subcommands.add_parser("gen-osl-header", help="write osl/ewa_constants.h from "
                                                           "the shared constants")
    header.add_argument("-o", "--output", type=_output_path,
                        default=os.path.join("osl", "ewa_constants.h"))
    header.add_argument("--check", action="store_true", help="only check it is up to date")
    header.set_defaults(run=commands.gen_osl_header)

    bench = subcommands.add_parser(
        "bench", help="benchmark every method against the exact reference (docs/benchmarks.md)",
        description="BENCHMARK.md's tests 1-4, temporal stability and numerical stress for "
                    "Blender's Image Texture node and the EWA shader (every preset and weight "
                    "source), rendered by Cycles in Blender subprocesses; writes "
                    "DIR/benchmarks.md and DIR/images/bench-*.png. Exits non-zero when the "
                    "accuracy ordering the report claims no longer holds. `bench renders "
                    "[--help]` measures as a user renders instead (tests 2 and 5 through the "
                    "public API, every built-in including Blender 5.2's texture cache; "
                    "docs/user-renders.md); `bench denoised [--help]` is test 6, denoised "
                    "renders at the sample counts people use "
                    "(docs/user-renders-denoised.md); `bench switch [--help]` times what an artist "
                    "waits for while the node path's graphs are made and switched "
                    "(docs/addon.md); `bench srgb [--help]` checks that 8-bit sRGB textures "
                    "converge where their node does (docs/math.md §8); `bench memory [--help]` measures "
                    "files, bake time and render memory against Blender's node and maketx "
                    "(docs/addon.md, \"Disk and memory\"). Runs from a source checkout only: the extension "
                    "zip leaves the benchmark out.")
    size = bench.add_mutually_exclusive_group()
    size.add_argument("--quick", dest="mode", action="store_const", const="quick",
                      help="tiny renders, a few minutes (CI; the default)")
    size.add_argument("--full", dest="mode", action="store_const", const="full",
                      help="the sizes of docs/benchmarks.md (about half an hour)")
    bench.add_argument("-o", "--output", type=_output_path, default="out/bench", metavar="DIR",
                       help="where benchmarks.md and images/ go (default out/bench)")
    bench.add_argument("--work", metavar="DIR",
                       help="keep renders, exact references and results.json here and reuse "
                            "them (default: a temporary folder)")
    bench.add_argument("--report-only", action="store_true",
                       help="rewrite the report from --work's results.json, measuring nothing")
    bench.set_defaults(run=commands.bench, mode="quick")
    return top

