# SPDX-License-Identifier: GPL-3.0-or-later
"""Denoised renders at the sample counts people use: BENCHMARK.md test 6 in one process.

A textured ground under a chrome ball, sun and sky, 4 bounces, Cycles' default pixel filter,
adaptive sampling off (``denoised_scenes``): Blender's Image Texture node (Linear, SVM)
against the same scene converted through the public API (``api.convert_scene`` with a
preset, ``api.bake_scene``), each rendered by a plain ``render(write_still=True)`` and read
back from its file, at every sample count with Cycles' denoiser (OpenImageDenoise) off and
on. NMSE against many samples of Blender's node (denoiser off, another seed) over the frame,
BENCHMARK's bands, the interior of the ground, the ball's silhouettes, its shadow and its
reflection (``denoised_masks``); render times; the converted scene's NMSE over Blender's
at equal samples and at equal time; each band's mean over the reference's.

    python -m ewa_texture_filter bench denoised --quick           # well under a minute
    python -m ewa_texture_filter bench denoised --json docs/user-renders-denoised.json \\
        --markdown docs/user-renders-denoised.md                   # the whole run
    python -m ewa_texture_filter bench denoised --res 512 --spp 1,16,64 --scenes gravel
    python -m ewa_texture_filter bench denoised --from-json out.json --markdown page.md
    python -m ewa_texture_filter bench denoised --spp 64,256 --pass-up-to 256  # past the cap

Tables go to stdout, progress to stderr. References, masks and textures are cached under
``$TMPDIR/bench_user_render`` (with ``bench renders``'); delete it after changing how they
are made.
"""

import argparse

from . import plots
from .config import DENOISED_DEFAULTS, DENOISED_QUICK
from .denoised_measure import measure
from .denoised_report import print_report, write_markdown
from .denoised_scenes import GROUNDS
from .renders_command import add_output_options, parsed, run


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m ewa_texture_filter bench denoised",
                                     description=__doc__.splitlines()[0])
    defaults = DENOISED_DEFAULTS
    parser.add_argument("--res", type=int,
                        help=f"image side in pixels ({defaults['res']}; 512 for the cost)")
    parser.add_argument("--spp", help=f"sample counts ({defaults['spp']})")
    parser.add_argument("--ref-spp", type=int, help="samples of the references and the mask "
                                                     f"renders ({defaults['ref_spp']})")
    parser.add_argument("--repeats", type=int,
                        help=f"timed renders per point, after a warm-up ({defaults['repeats']})")
    parser.add_argument("--scenes", help=f"comma list of {','.join(GROUNDS)} ({defaults['scenes']})")
    parser.add_argument("--preset", help="the preset the converted arm converts with "
                                         f"({defaults['preset']}, the add-on's default)")
    parser.add_argument("--pass-up-to", type=int, metavar="SPP",
                        help="the converted scene's Pass Up To (the preset's, 64, if not "
                             "given): the texture pass measured beyond where it stops")
    add_output_options(parser, "write the tables and plots as a page")
    parser.add_argument("--quick", action="store_true",
                        help="res 24, spp 1,4, ref 16, 1 repeat, the gravel scene")
    args = parsed(parser, argv, DENOISED_DEFAULTS, DENOISED_QUICK)
    try:
        args.spp = sorted({int(spp) for spp in args.spp.split(",")})
    except ValueError:
        parser.error(f"--spp: not a comma list of whole numbers: {args.spp!r}")
    if args.pass_up_to is not None and args.pass_up_to < 2:
        parser.error("--pass-up-to: 2 samples or more")
    if args.spp[0] < 1 or args.ref_spp < 1 or args.res < 8 or args.repeats < 1:
        parser.error("--spp and --ref-spp need 1 sample or more, --res 8 pixels or more, "
                     "--repeats 1 or more")
    args.scenes = [name for name in args.scenes.split(",") if name]
    if not args.scenes:
        parser.error("--scenes: name one scene or more")
    for name in args.scenes:
        if name not in GROUNDS:
            parser.error(f"unknown scene {name!r} (choose from {', '.join(GROUNDS)})")
    return args


def main(argv):
    return run(parse_args(argv), measure, print_report, plots.denoised_plots, write_markdown,
               "user-renders-denoised")
