# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench switch``: what an artist waits for while the node path's graphs are made and
switched, in one Blender (bpy) process.

A Principled material with ``--textures`` converted textures (base colour, roughness,
metallic, a normal map, specular, coat, sheen, emission: each set to colour by hand, so
that all of them filter at one sample), the grazing plane at ``--res``. Measured:

- the session's first graph: building the filter's template (``trees.template``) and a
  copy per texture (``trees.copy``: bound images and values), and the nodes of each;
- renders at 1, 16, then 1 spp (each the median of ``--repeats`` plain render calls
  after one untimed), converted against unconverted: the first 1-spp render after
  baking builds the template and the copies, the 16-spp one switches every group to
  Blender's read, the last one back to the filter (its copies reused);
- the switch alone: ``render_settings.sync`` of the scene at 16 and at 1 spp.

    python -m ewa_texture_filter bench switch [--res 32] [--textures 8] [--repeats 3]
"""

import argparse
import os
import statistics
import sys
import tempfile
import time

from .progress import progress
from .tables import table

#: What the textures feed, in order (a Normal Map for "Normal").
INPUTS = ("Base Color", "Roughness", "Metallic", "Normal", "Specular IOR Level",
          "Coat Weight", "Sheen Weight", "Emission Color")


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m ewa_texture_filter bench switch",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--res", type=int, default=32, help="image side in pixels (32)")
    parser.add_argument("--textures", type=int, default=8, choices=range(1, len(INPUTS) + 1),
                        metavar="N", help=f"converted textures, 1 to {len(INPUTS)} (8)")
    parser.add_argument("--repeats", type=int, default=3, help="timed renders per point (3)")
    return parser.parse_args(argv)


def texture_files(folder, count):
    """``count`` distinct images (scikit-image photographs, cropped and turned)."""
    import numpy as np
    import skimage.data
    from PIL import Image
    paths = []
    for k, name in enumerate(("brick", "grass", "gravel") * 3):
        if len(paths) == count:
            break
        pixels = np.rot90(getattr(skimage.data, name)(), k % 4)[: 256 + 32 * k, : 320 - 16 * k]
        paths.append(os.path.join(folder, f"tex{k}.png"))
        Image.fromarray(np.ascontiguousarray(pixels)).save(paths[-1])
    return paths


def build(res, spp, textures):
    """The grazing plane with the Principled material of ``textures``; returns the scene."""
    from . import scenes
    scene = scenes.new_scene(res, spp, 0)
    scene.cycles.max_bounces = 0
    tree = scenes.new_material(scenes.add_geometry(scene, "grazing"))
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs[0], output.inputs["Surface"])
    for path, name in zip(textures, INPUTS):
        image = scenes.image_node(tree, path, "Linear")
        if name == "Normal":
            normal_map = tree.nodes.new("ShaderNodeNormalMap")
            tree.links.new(image.outputs["Color"], normal_map.inputs["Color"])
            tree.links.new(normal_map.outputs["Normal"], bsdf.inputs["Normal"])
        else:
            tree.links.new(image.outputs["Color"], bsdf.inputs[name])
    return scene


def render_times(scene, folder, samples, repeats):
    """{spp: median render seconds} of plain ``bpy.ops.render.render`` calls, one untimed
    before each point, in the order of ``samples``; and the first (untimed) call's
    seconds per point."""
    import bpy
    scene.render.filepath = os.path.join(folder, "render.exr")
    medians, firsts = [], []
    for spp in samples:
        scene.cycles.samples = spp
        start = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        firsts.append(time.perf_counter() - start)
        timed = []
        for _ in range(repeats):
            start = time.perf_counter()
            bpy.ops.render.render(write_still=True)
            timed.append(time.perf_counter() - start)
        medians.append(statistics.median(timed))
    return medians, firsts


def measure(args, folder):
    from .. import api, nodes, preferences, render_settings
    from ..core import netlist, node_filter
    from ..node_path import graphs, trees
    samples = (1, 16, 1)
    textures = texture_files(folder, args.textures)
    progress("unconverted")
    plain, plain_first = render_times(build(args.res, 1, textures), folder, samples, args.repeats)
    progress("converted: convert and bake")
    preferences.get().cache_folder = os.path.join(folder, "baked")  # nothing cached yet
    scene = build(args.res, 16, textures)  # baked at 16 spp: no graph made yet
    start = time.perf_counter()
    api.convert_scene(scene, report=lambda *a: None)
    import bpy
    for group in bpy.data.node_groups:
        if nodes.is_ewa_tree(group):
            group.ewa_usage_mode = "colour"
    api.bake_scene(scene, report=lambda *a: None)
    bake_seconds = time.perf_counter() - start
    progress("converted: renders")
    converted, converted_first = render_times(scene, folder, samples, args.repeats)
    # the graph alone: a template as the first render built it, and a copy
    spec = render_settings.resolve(scene)
    group = next(g for g in bpy.data.node_groups if nodes.is_ewa_tree(g))
    shape = graphs.shape(group, spec, spec.settings["node_probes"])
    start = time.perf_counter()
    specs = netlist.lower(node_filter.graph(shape), node_filter.INPUTS)
    lower_seconds = time.perf_counter() - start
    start = time.perf_counter()
    template = trees.build(specs, ".EWA bench template", "bench", graphs.SOCKET_TYPES)
    build_seconds = time.perf_counter() - start
    images = {n.get(trees.SLOT_PROP): n.image for n in
              graphs.filter_tree(group, spec, spec.settings["node_probes"]).nodes
              if n.get(trees.SLOT_PROP)}
    start = time.perf_counter()
    copy = trees.copy(template, ".EWA bench copy", images, {"EWA Width": 100.0})
    copy_seconds = time.perf_counter() - start
    switches = {}
    for spp in (16, 1, 16, 1):
        scene.cycles.samples = spp
        start = time.perf_counter()
        render_settings.sync(scene)
        switches.setdefault(spp, []).append(time.perf_counter() - start)
    bpy.data.node_groups.remove(copy)
    bpy.data.node_groups.remove(template)
    return {"res": args.res, "textures": args.textures, "repeats": args.repeats,
            "samples": samples, "plain": plain, "plain_first": plain_first,
            "converted": converted, "converted_first": converted_first,
            "bake_seconds": bake_seconds, "lower_seconds": lower_seconds,
            "build_seconds": build_seconds, "copy_seconds": copy_seconds,
            "nodes": len(template_nodes(specs)), "switch_to_blender": min(switches[16]),
            "switch_to_filter": min(switches[1])}


def template_nodes(specs):
    return [spec for spec in specs if spec.type not in ("NodeGroupInput", "NodeGroupOutput")]


def report(result, out):
    import bpy
    samples = result["samples"]
    rows = []
    for label, key in (("unconverted", "plain"), ("converted", "converted")):
        firsts, medians = result[f"{key}_first"], result[key]
        rows.append([label] + [f"{first:.3f} / {median:.3f}"
                               for first, median in zip(firsts, medians)] +
                    [f"{sum(firsts):.3f} / {sum(medians):.3f}"])
    extra_first = sum(result["converted_first"]) - sum(result["plain_first"])
    extra = sum(result["converted"]) - sum(result["plain"])
    rows.append(["converted - unconverted"] + [
        f"{c - p:+.3f} / {cm - pm:+.3f}" for c, p, cm, pm in zip(
            result["converted_first"], result["plain_first"], result["converted"],
            result["plain"])] + [f"{extra_first:+.3f} / {extra:+.3f}"])
    header = ["material"] + [f"{spp} spp s (first / median)" for spp in samples] + ["together"]
    out.write(f"bpy {bpy.app.version_string}, {os.cpu_count()} CPUs; {result['textures']} "
              f"converted textures, {result['res']}², median of {result['repeats']} renders "
              "after the first\n\n")
    out.write(table(header, rows) + "\n\n")
    out.write(table(["step", "seconds"], [
        ["convert and bake (atlases baked now)", f"{result['bake_seconds']:.2f}"],
        ["the filter's expressions lowered to a netlist", f"{result['lower_seconds']:.3f}"],
        [f"its template built ({result['nodes']} nodes)", f"{result['build_seconds']:.3f}"],
        ["a copy for one texture (images and values bound)", f"{result['copy_seconds']:.4f}"],
        ["every group switched to Blender's read (16 spp)",
         f"{result['switch_to_blender']:.4f}"],
        ["every group switched back to the filter (1 spp)", f"{result['switch_to_filter']:.4f}"],
    ]) + "\n")


def main(argv):
    args = parse_args(argv)
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    from .. import register
    register()
    with tempfile.TemporaryDirectory(prefix="ewa-switch-") as folder:
        result = measure(args, folder)
    report(result, sys.stdout)
    return 0
