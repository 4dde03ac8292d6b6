# SPDX-License-Identifier: GPL-3.0-or-later
"""Time to quality as a user renders: BENCHMARK.md tests 2 and 5 in one process.

Test 2: three scenes (grazing plane, tilted plane, tunnel) with two textures (scikit-image's
brick, a zone plate), an emission shader, Cycles CPU with its default pixel filter
(Blackman-Harris 1.5) and jittered samples. Methods: the Image Texture node (Closest, Linear,
Cubic with SVM; Linear with OSL shading; Linear with Blender 5.2's texture cache and
auto-generated .tx mipmaps, rendered by a bpy 5.2 process, ``--bpy52``, beside SVM Linear
there, its time carried over as its ratio to that SVM Linear) and the material converted
through the public API (``api.convert_scene`` with a preset, ``api.bake_scene``, a plain
render). For each sample count: NMSE over the covered pixels against a point-sampled (SVM
Closest) reference of another seed, and the wall time of ``bpy.ops.render.render`` alone
(median of the repeats, after a warm-up render that compiles the shaders; a converted
scene's at the timed sample count, since the add-on builds its material for it). Then the
time each method needs to reach NMSE 1e-3 and 1e-4 and, for each preset, the ratio to the
best built-in, and the plateau check: the preset's NMSE over SVM Linear's at 64 and 256
spp (target <= 1.2).

Test 5: the grazing plane lit by a sun and a grey world, a Principled BSDF reading its
inputs from textures (``LIT_MATERIALS``: "pbr" with base colour, roughness, metallic and a
normal map, "bump" with a Bump height), 4 bounces, adaptive sampling on, denoiser off and
on (OpenImageDenoise, CPU). Render time and NMSE per method, the time relative to SVM
Linear's, each band's mean over the reference's (issue 16: the bias shading non-linear in
its inputs leaves), and each built-in's NMSE at the time the preset takes (interpolated in
log-log, or extrapolated with NMSE proportional to 1/time).

    python -m ewa_texture_filter bench renders --quick          # well under 3 minutes
    python -m ewa_texture_filter bench renders --json out.json  # the whole run
    python -m ewa_texture_filter bench renders --res 96 --spp 1,4,16,64 --ref-spp 1024 \\
        --scenes grazing --textures brick --repeats 1 --no-lit
    python -m ewa_texture_filter bench renders --from-json out.json --markdown doc/user.md

``--from-json`` re-prints the tables of an earlier ``--json`` without rendering, so the
document (``--markdown``: the tables, plots of NMSE against time from ``--plots`` and the
acceptance checks against BENCHMARK's targets) can be remade from the numbers alone.

Tables go to stdout, progress to stderr. References and textures are cached under
``$TMPDIR/bench_user_render``; delete it after changing how they are made.

This module is the command line; the scenes are built by ``scenes``, measured by
``renders_measure`` (5.2's texture cache by ``texture_cache_job.py`` in a bpy 5.2 process),
summarised by ``metrics``, printed and written by ``renders_report``, plotted by ``plots``.
"""

import argparse
import json
import os
import sys

from . import plots, renders_report
from .config import RENDERS_DEFAULTS, RENDERS_QUICK
from .renders_measure import measure
from .scenes import LIT_MATERIALS, USER_SCENES, USER_TEXTURES

#: The source checkout holding the package (``addon/``).
CHECKOUT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m ewa_texture_filter bench renders",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--res", type=int, help="image side in pixels (128)")
    parser.add_argument("--spp", help="test 2 sample counts (1,4,16,64,256)")
    parser.add_argument("--ref-spp", type=int, help="samples of the references (4096)")
    parser.add_argument("--reference", choices=("linear", "closest"), default="linear",
                        help="test 2's reference: the node's own look (linear, SVM Linear: "
                             "what the converted Linear node converges to) or the texture "
                             "point-sampled (closest, SVM Closest)")
    parser.add_argument("--repeats", type=int, help="timed renders per point, after a warm-up (3)")
    parser.add_argument("--scenes", help="comma list of grazing,tilted,tunnel,sphere,plane45 "
                                         "(grazing,tilted,tunnel)")
    parser.add_argument("--textures", help="comma list of brick,zoneplate (both)")
    parser.add_argument("--presets", default="Production,Fast",
                        help="EWA presets to convert with; 'default' is the add-on's default")
    parser.add_argument("--lit-spp", help="test 5 sample counts (1,16,64,256)")
    parser.add_argument("--lit-materials",
                        help=f"test 5 materials, comma list of {','.join(LIT_MATERIALS)} (all)")
    lit = parser.add_mutually_exclusive_group()
    lit.add_argument("--no-lit", action="store_true", help="skip test 5")
    lit.add_argument("--lit-only", action="store_true", help="run test 5 alone")
    add_output_options(parser, "write the tables, plots and acceptance checks as a document")
    parser.add_argument("--bpy52", metavar="PYTHON", default=default_bpy52(),
                        help="a Python with bpy 5.2, to measure its texture cache (default: "
                             "$EWA_BPY52_PYTHON, else .venv-bpy52/bin/python if there; "
                             "'' to skip)")
    parser.add_argument("--quick", action="store_true",
                        help="res 48, spp 1,4,16, ref 256, 1 repeat, grazing brick, lit pbr at 1,16 spp")
    args = parsed(parser, argv, RENDERS_DEFAULTS, RENDERS_QUICK)
    args.spp = sorted(int(spp) for spp in args.spp.split(","))
    args.lit_spp = sorted(int(spp) for spp in args.lit_spp.split(","))
    args.scenes = [name for name in args.scenes.split(",") if name]
    args.lit_materials = [name for name in args.lit_materials.split(",") if name]
    for name in args.lit_materials:
        if name not in LIT_MATERIALS:
            parser.error(f"unknown lit material {name!r} (choose from {', '.join(LIT_MATERIALS)})")
    args.textures = [name for name in args.textures.split(",") if name]
    args.presets = [name for name in args.presets.split(",") if name]
    for name in args.scenes:
        if name not in USER_SCENES:
            parser.error(f"unknown scene {name!r} (choose from {', '.join(USER_SCENES)})")
    for name in args.textures:
        if name not in USER_TEXTURES:
            parser.error(f"unknown texture {name!r} (choose from {', '.join(USER_TEXTURES)})")
    return args


def add_output_options(parser, markdown_help):
    """What a measuring bench command writes (``run``): --json, --from-json, --plots and
    --markdown."""
    parser.add_argument("--json", metavar="PATH", help="write every number to PATH")
    parser.add_argument("--from-json", metavar="PATH",
                        help="render nothing: print the tables of an earlier --json from PATH")
    parser.add_argument("--plots", metavar="DIR",
                        help="write the plots there (with --markdown: its folder's images/)")
    parser.add_argument("--markdown", metavar="PATH", help=markdown_help)


def parsed(parser, argv, defaults, quick):
    """``argv`` parsed with ``defaults`` (``quick``'s over them with --quick); the output
    options checked, the plots beside the page (its folder's images/) unless --plots."""
    parser.set_defaults(**defaults)
    if "--quick" in argv:
        parser.set_defaults(**quick)
    args = parser.parse_args(argv)
    if args.from_json and args.json:
        parser.error("--from-json renders nothing, so there is nothing for --json to write")
    if args.markdown and not args.plots:
        args.plots = os.path.join(os.path.dirname(os.path.abspath(args.markdown)), "images")
    return args


def default_bpy52():
    here = os.path.join(CHECKOUT, ".venv-bpy52", "bin", "python")
    return os.environ.get("EWA_BPY52_PYTHON") or (here if os.path.exists(here) else "")


def tables_stream():
    """A stream on the original stdout for the tables alone: from here on, whatever Blender's
    own code writes to stdout (Cycles' log lines) goes to stderr with the progress."""
    sys.stdout.flush()
    tables = os.fdopen(os.dup(1), "w", encoding="utf-8", buffering=1)
    os.dup2(2, 1)
    return tables


def run(args, measure, print_report, draw_plots, write_markdown, prefix):
    """A bench command that measures into a report (``bench renders``, ``bench denoised``):
    measure (or read ``--from-json`` and print its tables again), write ``--json``, then the
    plots (``draw_plots(report, folder, prefix)``, the page's name as the prefix with
    ``--markdown``) and the page. Returns the exit code."""
    if args.from_json:
        with open(args.from_json, encoding="utf-8") as handle:
            report = renders_report.restored(json.load(handle))
        print_report(sys.stdout, report)
    else:
        report = measure(args, tables_stream())
        if report is None:
            return 1
        if args.json:
            partial = f"{args.json}.partial"
            with open(partial, "w", encoding="utf-8") as handle:
                json.dump(report, handle, indent=1)
            os.replace(partial, args.json)
        report = renders_report.restored(report)
    if args.plots:
        if args.markdown:
            prefix = os.path.splitext(os.path.basename(args.markdown))[0]
        paths = draw_plots(report, args.plots, prefix)
        if args.markdown:
            write_markdown(args.markdown, report, paths)
    return 0


def main(argv):
    return run(parse_args(argv), measure, renders_report.print_report, plots.ladder_plots,
               renders_report.write_markdown, "user-render")
