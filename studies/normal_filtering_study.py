# SPDX-License-Identifier: GPL-3.0-or-later
"""Study (issue 16): data textures at one sample per pixel, read or filtered.

Produced docs/addon.md's table "Data at one sample, read or filtered" (4 seeds; the
jittered and the metallic rows over 16). Rerun:

    .venv/bin/python studies/normal_filtering_study.py --seeds 4 --res 128
    .venv/bin/python studies/normal_filtering_study.py --seeds 16 --variants "jittered,filtered metallic"

Test 5's lit pbr material (brick base colour, gravel roughness, a metallic mask, the
brick's normal map), converted with Production, rendered at 1 spp with each way of
treating its data textures at one sample:

- *jittered*: as shipped, each read where a jittered sample would land (core.jitter);
- *filtered normals*: the normal map set to colour by hand (filtered by the node path);
- *+ Toksvig*: filtered normals, and the length ``L`` the filtered normal lost turned
  into roughness, ``alpha'^2 = alpha^2 + (1 - L) / L`` (``alpha`` = roughness^2);
- *filtered metallic* (Cycles' Principled BSDF mixes its metal lobe linearly), alone and
  with filtered normals + Toksvig;
- *all filtered*: normal map, roughness and metallic set to colour; *+ Toksvig* again.

NMSE and band means against the bench's cached 4096-spp reference (``bench renders``
renders it if missing), each the mean over ``--seeds`` seeds, denoiser off and on;
render seconds the median of 3. Prints one table.
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np

#: Variant -> the data textures set to colour (filtered at 1 spp), and whether the
#: filtered normal's lost length becomes roughness.
VARIANTS = {"jittered": ((), False), "filtered normals": (("normal",), False),
            "filtered normals + Toksvig": (("normal",), True),
            "filtered metallic": (("metallic",), False),
            "filtered metallic and normals + Toksvig": (("metallic", "normal"), True),
            "all filtered": (("normal", "roughness", "metallic"), False),
            "all filtered + Toksvig": (("normal", "roughness", "metallic"), True)}


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--res", type=int, default=128)
    parser.add_argument("--ref-spp", type=int, default=4096)
    parser.add_argument("--variants", default=",".join(("SVM Linear",) + tuple(VARIANTS)),
                        help="comma list of the variants to render (all)")
    return parser.parse_args(argv)


def groups_by_use(api, bpy, scene):
    """{"normal" | "roughness" | "metallic" | "base": group tree} from what each feeds."""
    found = {}
    for entry in api.scene_info(scene)["textures"]:
        feeds = " ".join(entry["usage"]["feeds"])
        key = ("normal" if "Normal Map" in feeds else "roughness" if "Roughness" in feeds
               else "metallic" if "Metallic" in feeds else "base")
        found[key] = bpy.data.node_groups[entry["group"]]
    return found


def add_toksvig(tree, normal_group, roughness_group):
    """Roughness from the filtered normal's length: Principled Roughness <- (r^4 + (1 -
    L) / L)^(1/4), L = |2 c - 1| of the normal map's filtered colour c."""
    node_of = {n.node_tree: n for n in tree.nodes if n.bl_idname == "ShaderNodeGroup"}
    bsdf = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled")
    normal = tree.nodes.new("ShaderNodeVectorMath")
    normal.operation = "MULTIPLY_ADD"
    tree.links.new(node_of[normal_group].outputs["Color"], normal.inputs[0])
    normal.inputs[1].default_value = (2.0, 2.0, 2.0)
    normal.inputs[2].default_value = (-1.0, -1.0, -1.0)
    length = tree.nodes.new("ShaderNodeVectorMath")
    length.operation = "LENGTH"
    tree.links.new(normal.outputs["Vector"], length.inputs[0])

    def math(op, a, b=None):
        node = tree.nodes.new("ShaderNodeMath")
        node.operation = op
        for socket, value in zip(node.inputs, (a, b)):
            if value is None:
                continue
            if isinstance(value, float):
                socket.default_value = value
            else:
                tree.links.new(value, socket)
        return node.outputs[0]

    lost = math("DIVIDE", math("SUBTRACT", 1.0, length.outputs["Value"]),
                math("MAXIMUM", length.outputs["Value"], 1e-4))
    alpha2 = math("POWER", node_of[roughness_group].outputs["Color"], 4.0)
    rough = math("POWER", math("MINIMUM", math("ADD", alpha2, math("MAXIMUM", lost, 0.0)), 1.0), 0.25)
    tree.links.new(rough, bsdf.inputs["Roughness"])


def main(argv):
    args = parse_args(argv)
    import bpy
    bpy.utils.expose_bundled_modules()
    import ewa_texture_filter
    from ewa_texture_filter import api
    from ewa_texture_filter.bench import renders_measure, scenes
    from ewa_texture_filter.bench.config import COVERED_ALPHA, TEST_SEED
    from ewa_texture_filter.core.metrics import nmse
    ewa_texture_filter.register()
    textures = scenes.make_textures()
    reference = renders_measure.lit_reference("pbr", textures, args.res, args.ref_spp)
    mask = renders_measure.test2_reference("grazing", "brick", textures, args.res,
                                           args.ref_spp)[..., 3] > COVERED_ALPHA
    bands = scenes.plane_bands(mask, args.res)
    production = next(m for m in scenes.user_methods(["Production"]) if m.is_ewa)
    svm_linear = scenes.SVM_LINEAR
    workdir = os.path.join(scenes.CACHE, "normal_study")
    os.makedirs(workdir, exist_ok=True)
    path = os.path.join(workdir, "frame.exr")
    rows = []
    for variant in args.variants.split(","):
        method = svm_linear if variant == "SVM Linear" else production
        scene, _ = scenes.build_lit(textures, method, args.res, 1, TEST_SEED, adaptive=True,
                                    material="pbr")
        colour, toksvig = VARIANTS.get(variant, ((), False))
        if colour:
            groups = groups_by_use(api, bpy, scene)
            for key in colour:
                groups[key].ewa_usage_mode = "colour"
            if toksvig:
                add_toksvig(scene.objects["Plane"].active_material.node_tree,
                            groups["normal"], groups["roughness"])
        result = {"variant": variant, "spread": []}
        for denoise in (False, True):
            scene.cycles.use_denoising = denoise
            errors, means = [], []
            for seed in range(args.seeds):
                scene.cycles.seed = TEST_SEED + seed
                renders_measure.render(scene, path)
                image = renders_measure.load(path)
                errors.append(nmse(image[..., :3], reference[..., :3], mask))
                means.append([image[..., :3][band].mean() / reference[..., :3][band].mean() - 1.0
                              for band in bands.values()])
            result[denoise] = (float(np.mean(errors)), np.mean(means, axis=0))
            result["spread"].append(np.std(means, axis=0, ddof=1) / np.sqrt(len(means)))
        scene.cycles.use_denoising = False
        scene.cycles.seed = TEST_SEED
        seconds = []
        for _ in range(3):
            start = time.perf_counter()
            bpy.ops.render.render()
            seconds.append(time.perf_counter() - start)
        result["seconds"] = statistics.median(seconds)
        rows.append(result)
        print(f"done: {variant}", file=sys.stderr)
    print(f"Lit pbr material, {args.res}², 1 spp, Blackman-Harris 1.5; NMSE and band means "
          f"(near-horizon/middle/near) against the {args.ref_spp}-spp reference, mean of "
          f"{args.seeds} seeds; seconds: median of 3 renders, denoiser off\n")
    print("| variant | s | NMSE | bands | OIDN NMSE | OIDN bands | bands' standard error |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        cells = [r["variant"], f"{r['seconds']:.3f}"]
        for denoise in (False, True):
            error, band = r[denoise]
            cells += [f"{error:.2e}", " / ".join(f"{100 * b:+.2f} %" for b in band)]
        cells.append(" / ".join(f"{100 * e:.2f}" for e in r["spread"][0]))
        print("| " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main(sys.argv[1:])
