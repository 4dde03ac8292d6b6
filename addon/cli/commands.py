# SPDX-License-Identifier: GPL-3.0-or-later
"""The commands that need no Blender (``bake-weights``, ``bake-mip``, ``gen-osl-header``,
``bench``, ``presets``), and the door to those that do.

Each imports what it needs when it runs: ``main`` imports this module before Blender
starts, and most core modules load OpenEXR or OpenImageIO.
"""

import json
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
    from ..core import osl_atlas

    def progress(fraction):
        print(f"\rbaking {args.texture}: {fraction:4.0%}", end="", file=sys.stderr, flush=True)

    meta = osl_atlas.bake_mip(args.texture, args.output, args.wrap, colorspace=args.colorspace,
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


def _needs_checkout(error):
    """The zip leaves the benchmark out: say so in one line (re-raise anything else)."""
    if error.name != f"{__package__.rpartition('.')[0]}.bench":
        raise error  # the benchmark is there but misses one of its own imports
    raise CliError("bench runs from a source checkout only (`make setup`, or `pip install "
                   "-e .` in the repository): the extension zip leaves the benchmark "
                   "out") from None


def bench(args):
    try:
        from ..bench import run
    except ModuleNotFoundError as error:
        _needs_checkout(error)
    run(args.mode, args.output, work=args.work, report_only=args.report_only,
        log=lambda line: print(line, file=sys.stderr, flush=True))


def bench_renders(argv):
    """``bench renders ARGS``: tests 2 and 5 as a user renders (``bench.renders_command``, its
    own options: ``bench renders --help``); returns the exit code."""
    try:
        from ..bench import renders
    except ModuleNotFoundError as error:
        _needs_checkout(error)
    return renders(argv)


def bench_denoised(argv):
    """``bench denoised ARGS``: test 6, denoised renders (``bench.denoised_command``, its own
    options: ``bench denoised --help``); returns the exit code."""
    try:
        from ..bench import denoised
    except ModuleNotFoundError as error:
        _needs_checkout(error)
    return denoised(argv)


def bench_switch(argv):
    """``bench switch ARGS``: what an artist waits for while the node path's graphs are made
    and switched (``bench.switch``, its own options); returns the exit code."""
    try:
        from ..bench import switch
    except ModuleNotFoundError as error:
        _needs_checkout(error)
    return switch(argv)


def bench_srgb(argv):
    """``bench srgb ARGS``: whether the converted material at 1 spp converges where its
    node does for 8-bit sRGB textures (``bench.srgb``, its own options); returns the exit
    code."""
    try:
        from ..bench import srgb
    except ModuleNotFoundError as error:
        _needs_checkout(error)
    return srgb(argv)


def bench_memory(argv):
    """``bench memory ARGS``: files, bake time and render memory of converted textures
    against Blender's node and maketx (``bench.memory``, its own options); returns the exit
    code."""
    try:
        from ..bench import memory
    except ModuleNotFoundError as error:
        _needs_checkout(error)
    return memory(argv)


# -- presets ----------------------------------------------------------------------------

def _preset_sources(args):
    """The sources ``presets list`` and ``show`` search; the library list's fault, if
    any, is printed once as a warning."""
    from ..core import preset_discovery, preset_library, preset_schema

    config = args.config or preset_library.blender_config_folder()
    extra = tuple(preset_discovery.Source(name, os.path.abspath(folder), "library")
                  for name, folder in args.library)
    try:
        sources, faults = preset_library.configured_sources(config, extra)
    except preset_schema.PresetError as error:
        raise CliError(str(error)) from None
    if config is None:
        faults.insert(0, "no Blender user config folder found (set BLENDER_USER_CONFIG or "
                         "pass --config): the user presets and the library list are skipped")
    return sources, faults


def _warn(faults):
    for fault in dict.fromkeys(faults):
        print(f"warning: {fault}", file=sys.stderr)


def presets_list(args):
    from ..core import preset_library

    sources, faults = _preset_sources(args)
    listing = preset_library.listing(sources, faults)
    _warn(listing["faults"])
    if args.json:
        print(json.dumps(listing, indent=2))
        return
    for source in listing["sources"]:
        items = [record for record in listing["presets"] if record["source"] == source["label"]
                 and record["state"] != "refused"]
        print(f"{source['label']}: {source['folder']}"
              + (" (read-only)" if source["read_only"] and source["kind"] != "shipped" else ""))
        for record in items:
            state = (f"  [shadowed by {record['shadowed_by']}]" if record["shadowed_by"]
                     else "")
            print(f"  {record['name']:<24} {record['path']}{state}")


def presets_show(args):
    from ..core import preset_library, preset_schema

    sources, faults = _preset_sources(args)
    try:
        shown = preset_library.show(sources, args.name)
    except preset_schema.PresetError as error:
        _warn(faults)
        raise CliError(str(error)) from None
    if args.json:
        print(json.dumps(shown, indent=2))
        return
    print(f"{shown['name']} ({shown['source']}, format {shown['format']}): {shown['path']}")
    if shown["description"]:
        print(f"  {shown['description']}")
    for name, value in shown["settings"].items():
        print(f"  {name} = {value!r}")
    for other in shown["others"]:
        print(f"shadows {other['source']}: {other['path']}"
              + (f" ({other['fault']})" if other["fault"] else ""))


def presets_check(args):
    from ..core import preset_library

    found, faults = preset_library.check_folder(args.folder)
    for fault in faults:
        print(fault, file=sys.stderr)
    if faults:
        raise CliError(f"{args.folder}: {len(faults)} fault(s); {len(found)} preset(s) load")
    print(f"{args.folder}: {len(found)} preset(s), all load")
