# SPDX-License-Identifier: GPL-3.0-or-later
"""The commands that need no Blender (``bake-weights``, ``bake-mip``, ``gen-osl-header``,
``bench``), and the door to those that do.

Each imports what it needs when it runs: ``main`` imports this module before Blender
starts, and most core modules load OpenEXR or OpenImageIO.
"""

import os
import sys

from .errors import CliError


def bake_weights(args):
    from ..core import kernels, weightmap

    kernel = kernels.make(args.kernel, **dict(args.param))
    table = weightmap.bake(kernel, args.layout, args.size, indexing=args.indexing)
    meta = weightmap.save(table, args.output)
    print(f"wrote {args.output}: {args.layout} map of {kernel.name} "
          f"({weightmap.describe_nodes(args.layout, table.indexing, args.size)}), "
          f"{table.nbytes} bytes, hash {meta['content_hash'][:12]}")


def bake_mip(args):
    from ..core import mip

    def progress(fraction):
        print(f"\rbaking {args.texture}: {fraction:4.0%}", end="", file=sys.stderr, flush=True)

    meta = mip.bake_mip(args.texture, args.output, args.wrap, colorspace=args.colorspace,
                        progress=progress)
    print(file=sys.stderr)
    print(f"wrote {args.output}: {meta['width']} x {meta['height']}, {meta['levels']} levels, "
          f"{meta['wrap']}, from {meta['colorspace']}")


def in_blender(args):
    """``render``, ``bake``, ``info``, ``demo``: run in this process's Blender, which
    ``main`` has started."""
    from . import blender_commands

    blender_commands.run(args)


def gen_osl_header(args):
    from ..core import osl_header

    text = osl_header.text()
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


def bench(args):
    """The benchmark lives in a source checkout only: the extension zip leaves it out."""
    try:
        from ..bench import run
    except ModuleNotFoundError as error:
        if error.name != f"{__package__.rpartition('.')[0]}.bench":
            raise  # the benchmark is there but misses one of its own imports
        raise CliError("bench runs from a source checkout only (`make setup`, or `pip install "
                       "-e .` in the repository): the extension zip leaves the benchmark "
                       "out") from None

    run(args.mode, args.output, work=args.work, report_only=args.report_only,
        log=lambda line: print(line, file=sys.stderr, flush=True))
