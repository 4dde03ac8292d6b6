# SPDX-License-Identifier: GPL-3.0-or-later
"""Command line: ``python -m ewa_texture_filter COMMAND ...``.

Every command either finishes its output or leaves none (writes are atomic), and
a failure prints one line to stderr and exits non-zero (2 for bad usage).
"""

import argparse
import ast
import os
import sys

from .core import constants, kernels, weightmap
from .core.wrap import WRAPS


class CliError(Exception):
    """A failure worth one line to the user."""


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


def _bake_weights(args):
    kernel = kernels.make(args.kernel, **dict(args.param))
    table = weightmap.bake(kernel, args.layout, args.size, indexing=args.indexing)
    meta = weightmap.save(table, args.output)
    print(f"wrote {args.output}: {args.layout} map of {kernel.name} "
          f"({weightmap.describe_nodes(args.layout, table.indexing, args.size)}), "
          f"{table.nbytes} bytes, hash {meta['content_hash'][:12]}")


def _bake_mip(args):
    from .core import mip

    def progress(fraction):
        print(f"\rbaking {args.texture}: {fraction:4.0%}", end="", file=sys.stderr, flush=True)

    meta = mip.bake_mip(args.texture, args.output, args.wrap, colorspace=args.colorspace,
                        progress=progress)
    print(file=sys.stderr)
    print(f"wrote {args.output}: {meta['width']} x {meta['height']}, {meta['levels']} levels, "
          f"{meta['wrap']}, from {meta['colorspace']}")


def _demo(args):
    from . import demo
    demo.run(args.output, image_size=args.resolution)


def _gen_osl_header(args):
    text = constants.osl_header()
    if args.check:
        try:
            with open(args.output, encoding="utf-8") as handle:
                current = handle.read()
        except OSError as error:
            raise CliError(f"{args.output}: {error.strerror}") from None
        if current != text:
            raise CliError(f"{args.output} is out of date: run "
                           "`python -m ewa_texture_filter gen-osl-header`")
        print(f"{args.output} is up to date")
        return
    temporary = args.output + ".tmp"
    with open(temporary, "w", encoding="utf-8") as handle:
        handle.write(text)
    os.replace(temporary, args.output)
    print(f"wrote {args.output}")


def parser():
    top = argparse.ArgumentParser(prog="python -m ewa_texture_filter",
                                  description="EWA Texture Filter tools")
    commands = top.add_subparsers(dest="command", required=True)

    bake = commands.add_parser("bake-weights", help="bake a kernel into a weight-map EXR")
    bake.add_argument("--kernel", default="gaussian", choices=sorted(kernels.KERNELS))
    bake.add_argument("--layout", default="1d", choices=weightmap.LAYOUTS)
    bake.add_argument("--size", type=_size, default=constants.DEFAULT_TABLE_SIZE)
    bake.add_argument("--indexing", choices=weightmap.INDEXINGS,
                      help="1d maps only: read at r or at r^2 (default r2)")
    bake.add_argument("--param", type=_param, action="append", default=[],
                      metavar="NAME=VALUE", help="kernel parameter, e.g. sigma_px=0.5")
    bake.add_argument("-o", "--output", type=_output_path, required=True, metavar="FILE.exr")
    bake.set_defaults(run=_bake_weights)

    mip = commands.add_parser("bake-mip", help="bake a texture's mip atlas EXR")
    mip.add_argument("texture")
    mip.add_argument("--wrap", default="repeat", choices=WRAPS)
    mip.add_argument("--colorspace", help="source colour space (default: sRGB for 8/16-bit "
                                          "files, linear for float files)")
    mip.add_argument("-o", "--output", type=_output_path, required=True, metavar="FILE.exr")
    mip.set_defaults(run=_bake_mip)

    demo = commands.add_parser("demo", help="bake the default maps and compare filters "
                                            "on the embedded scene and texture")
    demo.add_argument("-o", "--output", type=_output_path, default="out/demo", metavar="DIR")
    demo.add_argument("--resolution", type=int, default=256, metavar="PIXELS")
    demo.set_defaults(run=_demo)

    header = commands.add_parser("gen-osl-header", help="write osl/ewa_constants.h from "
                                                        "the shared constants")
    header.add_argument("-o", "--output", type=_output_path,
                        default=os.path.join("osl", "ewa_constants.h"))
    header.add_argument("--check", action="store_true", help="only check it is up to date")
    header.set_defaults(run=_gen_osl_header)
    return top


def main(argv=None):
    args = parser().parse_args(argv)
    try:
        args.run(args)
    except (CliError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0
