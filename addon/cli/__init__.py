# SPDX-License-Identifier: GPL-3.0-or-later
"""Command line: ``python -m ewa_texture_filter COMMAND ...``.

Every command either finishes its output or leaves none (writes are atomic), and
a failure prints one line to stderr and exits non-zero (2 for bad usage).

``render``, ``bake``, ``info`` and ``demo`` run Blender (the ``bpy`` module);
``bpy`` is imported for them only, and before anything imports OpenImageIO or
OpenEXR (Blender 5.x must expose its own OpenImageIO first, NOTES.md): so the
modules ``main`` imports at the top import only NumPy-level core modules, and
``main`` starts Blender before it builds the parser.

Modules: ``arguments`` (the parser), ``commands`` (those without Blender),
``blender_commands`` (those with it) with ``blender`` (Blender in this process),
``demo``, ``console`` and ``atomic`` (output and files), and the leaves both sides
read, ``errors`` and ``image_formats``.
"""

import sys

from .arguments import BLENDER_COMMANDS, parser
from .errors import CliError


def _command_name(argv):
    """The sub-command in ``argv`` (the first word that is not an option), or None."""
    return next((word for word in argv if not word.startswith("-")), None)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        if argv[:2] == ["bench", "renders"]:  # its own options (``bench.renders_command``)
            from .commands import bench_renders

            return bench_renders(argv[2:])
        if argv[:2] == ["bench", "denoised"]:  # its own options (``bench.denoised_command``)
            from .commands import bench_denoised

            return bench_denoised(argv[2:])
        if argv[:2] == ["bench", "switch"]:  # its own options (``bench.switch``)
            from .commands import bench_switch

            return bench_switch(argv[2:])
        if argv[:2] == ["bench", "srgb"]:  # its own options (``bench.srgb``)
            from .commands import bench_srgb

            return bench_srgb(argv[2:])
        if argv[:2] == ["bench", "memory"]:  # its own options (``bench.memory``)
            from .commands import bench_memory

            return bench_memory(argv[2:])
        if _command_name(argv) in BLENDER_COMMANDS:
            from . import blender

            blender.start()  # bpy first: it must expose its OpenImageIO (NOTES.md)
        args = parser().parse_args(argv)
        args.run(args)
    except (CliError, ValueError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    return 0
