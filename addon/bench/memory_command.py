# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench memory``: what a converted texture costs in files, bake time and render
memory, against Blender's own node and OpenImageIO's maketx on the same source.

Per source kind (8-bit grey, RGB and RGBA PNGs, a 16-bit RGB PNG, half and float RGB
EXRs; photograph-like content: ``make_source``) and size, each arm in a process of its
own (``memory_job``), side by side in one run: maketx's time; the bake's time, peak
resident memory and files, for the add-on's default preset (the node path) and Reference
(the OSL path); a 1-spp render's peak device memory (Cycles' status line) above the
same scene untextured, for Blender's node and each preset. The texels' bytes in Cycles'
memory are what Cycles holds for the unconverted image (``cycles_texel_bytes``).

    python -m ewa_texture_filter bench memory [--size 2048] [--big 8192] [--kinds ...]
        [--repeats 1] [--bpy52 PYTHON] [--json PATH] [--markdown PATH]
        [--update-doc docs/addon.md]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from . import machine
from .memory_job import RESULT
from .progress import progress
from .tables import table

#: Source kinds: (channels, file type, OpenImageIO pixel type name).
KINDS = {"grey8": (1, "png", "uint8"), "rgb8": (3, "png", "uint8"), "rgba8": (4, "png", "uint8"),
         "rgb16": (3, "png", "uint16"), "rgbhalf": (3, "exr", "half"),
         "rgbfloat": (3, "exr", "float")}
#: Bytes per channel Cycles keeps a texel of each pixel type in (8-bit as bytes, 16-bit
#: as unsigned shorts, half and float as they are).
CHANNEL_BYTES = {"uint8": 1, "uint16": 2, "half": 2, "float": 4}
#: The presets compared: the add-on's default (the node path) and the OSL path's.
PRESETS = (("default", None), ("Reference", "Reference"))
#: Where ``--update-doc`` writes the report in a document.
DOC_BEGIN, DOC_END = "<!-- bench memory: begin -->", "<!-- bench memory: end -->"


def cycles_texel_bytes(kind, size):
    """Bytes Cycles holds for the unconverted image: one channel as it is, two to four
    padded to four (``ImageManager``: byte, ushort, half and float images, 1 or 4 channels)."""
    channels, _, pixel = KINDS[kind]
    return size * size * (1 if channels == 1 else 4) * CHANNEL_BYTES[pixel]


def make_source(path, kind, size):
    """A ``size``² source of ``kind``: scikit-image's astronaut tiled plus noise (so that
    it does not compress to nothing), alpha a gradient; float kinds hold the 8-bit
    content decoded to scene linear."""
    import OpenImageIO as oiio
    import skimage.data

    from ..core import reconstruction
    channels, _, pixel = KINDS[kind]
    base = skimage.data.astronaut()
    reps = -(-size // base.shape[0])
    rgb = np.tile(base, (reps, reps, 1))[:size, :size].astype(np.float32)
    rgb += np.random.default_rng(0).integers(-12, 13, rgb.shape)
    rgb = np.clip(rgb, 0, 255) / 255.0
    if channels == 1:
        pixels = rgb @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)[:, None]
    elif channels == 4:
        alpha = np.broadcast_to(np.linspace(0.15, 1.0, size, dtype=np.float32)[None, :, None],
                                (size, size, 1))
        pixels = np.concatenate([rgb, alpha], axis=2)
    else:
        pixels = rgb
    if pixel in ("half", "float"):
        pixels = reconstruction.srgb_decode(pixels).astype(np.float32)
    elif pixel == "uint16":
        pixels = np.round(pixels * 65535).astype(np.uint16)
    else:
        pixels = np.round(pixels * 255).astype(np.uint8)
    spec = oiio.ImageSpec(size, size, channels, getattr(oiio, pixel.upper()))
    out = oiio.ImageOutput.create(path)
    if out is None or not out.open(path, spec) or not out.write_image(np.ascontiguousarray(pixels)):
        raise RuntimeError(f"{path}: cannot write ({oiio.geterror()})")
    out.close()


def bpy52_environment(folder):
    """The environment of a bpy 5.2 process that runs this checkout's add-on: the package
    (a link to it, and to its OSL folder) and OpenEXR's module from the wheel the extension bundles for Python
    3.13 (``tools/build_extension.py``'s cache in build/wheels, filled on first use)."""
    import importlib.util
    import zipfile
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    spec = importlib.util.spec_from_file_location(
        "build_extension", os.path.join(root, "tools", "build_extension.py"))
    build = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(build)
    pins = build.pinned_versions(os.path.join(root, "pyproject.toml"))
    wheels = build.fetch_wheels(build.host_platform(), pins, os.path.join(root, "build", "wheels"))
    packages = os.path.join(folder, "bpy52-packages")
    os.makedirs(packages, exist_ok=True)
    for name, target in (("ewa_texture_filter", "addon"), ("osl", "osl")):  # the script beside
        link = os.path.join(packages, name)
        if not os.path.lexists(link):  # a folder kept from an earlier run has them
            os.symlink(os.path.join(root, target), link)
    for wheel in wheels:
        if f"{os.sep}py3.13{os.sep}" in wheel:
            with zipfile.ZipFile(wheel) as archive:
                archive.extractall(packages)
    return dict(os.environ, PYTHONPATH=packages)


def run_job(job, folder, python=None, env=None):
    """One ``memory_job`` arm in a process of its own (``python``, default this one): its
    result."""
    path = os.path.join(folder, f"job-{time.monotonic_ns()}.json")
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(job, handle)
    done = subprocess.run([python or sys.executable, "-m", "ewa_texture_filter.bench.memory_job",
                           path], capture_output=True, text=True, env=env)
    line = next((l for l in done.stdout.splitlines() if l.startswith(RESULT)), None)
    if done.returncode != 0 or line is None:
        raise RuntimeError(f"bench memory: the {job['arm']} arm failed (exit "
                           f"{done.returncode}):\n{done.stdout[-1500:]}\n{done.stderr[-2500:]}")
    return json.loads(line[len(RESULT):])


def _job(arm, tag, folder, source="", res=0, preset=None):
    """A ``memory_job`` of ``arm`` whose files are named by ``tag`` in ``folder``."""
    return {"arm": arm, "preset": preset, "source": source, "res": res,
            "folder": os.path.join(folder, tag),
            "render_path": os.path.join(folder, f"{tag}.exr")}


def measure_case(kind, size, res, repeats, folder, bpy52=None):
    """{arm: result} for one source: maketx and each preset's bake ``repeats`` times (their
    times' medians), each arm's render once, and Blender's node's render; with ``bpy52``
    ((python, environment)), the default preset's and Blender's node's in bpy 5.2 too
    (its texture cache as 5.2 leaves it)."""
    _, suffix, _ = KINDS[kind]
    source = os.path.join(folder, f"{kind}-{size}.{suffix}")
    make_source(source, kind, size)
    arms = {}
    for label, preset in (("maketx", None),) + PRESETS:
        runs = []
        for k in range(repeats if label in ("maketx", "default") else 1):
            progress(f"{kind} {size}²: {label}" + (f" ({k + 1}/{repeats})" if repeats > 1 else ""))
            arm = "maketx" if label == "maketx" else "converted"
            runs.append(run_job(_job(arm, f"{kind}-{size}-{label}-{k}", folder, source, res,
                                     preset), folder))
        first = dict(runs[0])
        for field in ("bake_seconds", "bake_scene_seconds"):
            if field in first:
                first[field] = float(np.median([run[field] for run in runs]))
        first["bake_runs"] = [run["bake_seconds"] for run in runs]
        arms[label] = first
    progress(f"{kind} {size}²: Blender's node")
    arms["node"] = run_job(_job("unconverted", f"{kind}-{size}-node", folder, source, res),
                           folder)
    if bpy52:
        for label, arm in (("maketx 5.2", "maketx"), ("default 5.2", "converted"),
                           ("node 5.2", "unconverted")):
            progress(f"{kind} {size}²: {label}")
            arms[label] = run_job(_job(arm, f"{kind}-{size}-{label}", folder, source, res),
                                  folder, *bpy52)
    arms["source_bytes"] = os.path.getsize(source)
    arms["cycles_texel_bytes"] = cycles_texel_bytes(kind, size)
    return arms


def measure(cases, res, repeats, bpy52_python=None):
    """{"untextured": result, "cases": [{kind, size, arms}]} (and "untextured 5.2" with
    ``bpy52_python``), every arm in its own process."""
    with tempfile.TemporaryDirectory(prefix="ewa-bench-memory-") as folder:
        bpy52 = (bpy52_python, bpy52_environment(folder)) if bpy52_python else None
        results = {}
        for label, runner in (("untextured", ()), ("untextured 5.2", bpy52)):
            if runner is None:
                continue
            progress(label)
            results[label] = run_job(_job("untextured", label, folder, res=res), folder,
                                     *runner)
        results["cases"] = [{"kind": kind, "size": size,
                             "arms": measure_case(kind, size, res, repeats, folder, bpy52)}
                            for kind, size in cases]
    return results


def _mb(value):
    return "—" if value is None else f"{value / 1e6:.1f}"


def _ratio(value, base):
    return f"{value / base:.2f}" if base > 0 else "—"


def report(results, args, seconds):
    """The Markdown report: files and bake against maketx, render memory against Blender's."""
    info = results["machine"]
    base = results["untextured"]["device_mb"]
    lines = [
        f"Measured by `python -m ewa_texture_filter bench memory` (bpy {results['bpy']}, "
        f"{info['cpu']}, {info['cores']} cores; {seconds / 60:.1f} min; command: "
        f"`{results['command']}`), each arm in a process of its own, side by side in one run. "
        "Sources: scikit-image's astronaut tiled plus noise (alpha a gradient), as 8-bit PNGs "
        "(grey, RGB, RGBA), a 16-bit RGB PNG and half and float RGB EXRs (the same content "
        "in scene linear). *Cycles' texels*: the bytes Cycles holds for the unconverted image "
        "(one channel as it is, two to four padded to four; byte, ushort, half, float). "
        "*Files*: what the bake writes (the node path's atlas and level table; the OSL "
        "path's mip atlas); maketx: OpenImageIO's `make_texture` of the same file (tiled, "
        "mip-mapped, sRGB files to scene linear), its .tx's size beside its time. Bake "
        "time: the texture's bake (the cache's, within the public API's `bake_scene` in "
        "Blender; convert first, not counted), median of "
        f"{args.repeats} for the default preset and maketx, and beside it all of "
        "`bake_scene` (what an artist waits for: also the node graphs and the camera's "
        "rays); peak: the process's peak resident memory while it baked (GB, and above "
        "what it held before). "
        f"*Render*: one {args.res}² 1-spp render of test 2's grazing plane (its UVs "
        "tiled 8 times) with the texture on an emission shader, "
        "Cycles' peak device memory above the same scene untextured "
        f"({base:.1f} MB), and its ratio to Blender's node's; beside it the process's peak "
        "resident memory during the render above the untextured scene's (MB: Blender's "
        "render result and, for the OSL path, whose textures OpenImageIO's texture cache "
        "reads outside Cycles' device memory, its cache).", ""]
    rows = []
    for case in results["cases"]:
        arms, texels = case["arms"], case["arms"]["cycles_texel_bytes"]
        maketx = arms["maketx"]
        rows.append([case["kind"], f"{case['size']}²", _mb(texels), "maketx",
                     _mb(maketx["bytes"]), f"{maketx['bytes'] / texels:.2f}",
                     f"{maketx['bake_seconds']:.2f}", "1.00", "",
                     f"{maketx['bake_peak_rss_mb'] / 1e3:.2f} (+{maketx['bake_peak_mb'] / 1e3:.2f})"])
        for label, _ in PRESETS:
            arm = arms[label]
            rows.append([case["kind"], f"{case['size']}²", _mb(texels),
                         f"{label} ({arm['path']})", _mb(arm["bytes"]),
                         f"{arm['bytes'] / texels:.2f}", f"{arm['bake_seconds']:.2f}",
                         f"{arm['bake_seconds'] / maketx['bake_seconds']:.2f}",
                         f"{arm['bake_scene_seconds']:.2f}",
                         f"{arm['bake_peak_rss_mb'] / 1e3:.2f} (+{arm['bake_peak_mb'] / 1e3:.2f})"])
    lines += [table(["source", "size", "Cycles' texels MB", "bake", "files MB", "× texels",
                     "bake s", "× maketx", "bake_scene s", "peak GB"], rows), ""]
    rows = []
    process_base = results["untextured"]["render_process_mb"]
    for case in results["cases"]:
        arms = case["arms"]
        device = {label: arms[label]["device_mb"] - base for label in ("node", "default")}
        process = {label: arms[label]["render_process_mb"] - process_base
                   for label in ("node", "default", "Reference")}
        rows.append([case["kind"], f"{case['size']}²", f"{device['node']:.1f}",
                     f"{device['default']:.1f}", _ratio(device["default"], device["node"]),
                     f"{process['node']:.0f}", f"{process['default']:.0f}",
                     _ratio(process["default"], process["node"]), f"{process['Reference']:.0f}",
                     _ratio(process["Reference"], process["node"])])
    lines += [table(["source", "size", "device MB, Blender's node", "default", "× node",
                     "process MB, Blender's node", "default", "× node", "Reference", "× node"],
                    rows)]
    if "untextured 5.2" in results:
        lines += ["", _bpy52_table(results)]
    return "\n".join(lines) + "\n"


def _bpy52_table(results):
    """The same renders in bpy 5.2, whose texture cache streams the default preset's
    tiled atlas: its files, and device and process memory above 5.2's untextured scene."""
    base = results["untextured 5.2"]
    rows = []
    for case in results["cases"]:
        arms = case["arms"]
        node, ewa, maketx = arms["node 5.2"], arms["default 5.2"], arms["maketx 5.2"]
        device = [arm["device_mb"] - base["device_mb"] for arm in (node, ewa)]
        process = [arm["render_process_mb"] - base["render_process_mb"] for arm in (node, ewa)]
        rows.append([case["kind"], f"{case['size']}²", _mb(ewa["bytes"]),
                     f"{ewa['bytes'] / arms['cycles_texel_bytes']:.2f}",
                     f"{ewa['bake_seconds']:.2f}",
                     f"{ewa['bake_seconds'] / maketx['bake_seconds']:.2f}",
                     f"{device[0]:.1f}", f"{device[1]:.1f}",
                     _ratio(device[1], device[0]), f"{process[0]:.0f}", f"{process[1]:.0f}",
                     _ratio(process[1], process[0])])
    return (f"bpy {base['bpy']}, texture cache {'on' if base['texture_cache'] else 'off'} "
            "(as 5.2 leaves it), auto-generated mipmaps off: the default preset bakes the "
            "tiled form there, whose tiles the cache streams\n\n" +
            table(["source", "size", "files MB", "× texels", "bake s", "× maketx (5.2's)",
                   "device MB, Blender's node", "default", "× node",
                   "process MB, Blender's node", "default", "× node"], rows))


def update_doc(path, text):
    """Replace what stands between ``DOC_BEGIN`` and ``DOC_END`` in ``path`` with ``text``."""
    with open(path, encoding="utf-8") as handle:
        doc = handle.read()
    start, end = doc.find(DOC_BEGIN), doc.find(DOC_END)
    if start < 0 or end < start:
        raise SystemExit(f"error: {path} has no {DOC_BEGIN} ... {DOC_END} block")
    doc = doc[:start + len(DOC_BEGIN)] + "\n" + text + doc[end:]
    with open(path + ".partial", "w", encoding="utf-8") as handle:
        handle.write(doc)
    os.replace(path + ".partial", path)


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m ewa_texture_filter bench memory",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=2048, help="source side (2048)")
    parser.add_argument("--kinds", default=",".join(KINDS),
                        help=f"comma list of {','.join(KINDS)} (all)")
    parser.add_argument("--big", type=int, default=0,
                        help="also measure --big-kinds at this side (e.g. 8192; 0: not)")
    parser.add_argument("--big-kinds", default="rgb8,rgba8", help="(rgb8,rgba8)")
    parser.add_argument("--res", type=int, default=128, help="render side (128)")
    parser.add_argument("--repeats", type=int, default=1,
                        help="bakes of the default preset and maketx timed per source (1)")
    parser.add_argument("--bpy52", metavar="PYTHON", default=os.environ.get("EWA_BPY52_PYTHON"),
                        help="a Python with bpy 5.2: also render there, with its texture "
                             "cache (default: $EWA_BPY52_PYTHON; '' not to)")
    parser.add_argument("--json", metavar="PATH", help="write every number to PATH")
    parser.add_argument("--markdown", metavar="PATH", help="write the report to PATH")
    parser.add_argument("--update-doc", metavar="PATH",
                        help=f"write the report between {DOC_BEGIN} and {DOC_END} in PATH")
    args = parser.parse_args(argv)
    for option in ("kinds", "big_kinds"):
        names = [name for name in getattr(args, option).split(",") if name]
        unknown = sorted(set(names) - set(KINDS))
        if unknown:
            parser.error(f"unknown source kind(s) {', '.join(unknown)}; choose from "
                         f"{', '.join(KINDS)}")
        setattr(args, option, names)
    if args.size < 1 or args.res < 1 or args.repeats < 1:
        parser.error("--size, --res and --repeats must be positive")
    return args


def main(argv):
    args = parse_args(argv)
    import bpy
    started = time.perf_counter()
    cases = [(kind, args.size) for kind in args.kinds]
    cases += [(kind, args.big) for kind in args.big_kinds] if args.big else []
    results = measure(cases, args.res, args.repeats, args.bpy52 or None)
    results.update(bpy=bpy.app.version_string, machine=machine.describe(),
                   command="python -m ewa_texture_filter bench memory " + " ".join(argv))
    text = report(results, args, time.perf_counter() - started)
    sys.stdout.write(text)
    for path, content in ((args.json, json.dumps(results, indent=1)), (args.markdown, text)):
        if path:
            with open(path + ".partial", "w", encoding="utf-8") as handle:
                handle.write(content)
            os.replace(path + ".partial", path)
    if args.update_doc:
        update_doc(args.update_doc, text)
    return 0
