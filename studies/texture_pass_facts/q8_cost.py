# SPDX-License-Identifier: GPL-3.0-or-later
"""Q8: what a 1-spp second view layer costs a lit render, and what the passes cost.

The lit scene (sun + sky, 4 bounces, textured ground, metallic ball) at 192² and 512², 16 and
64 spp, adaptive sampling and denoiser off. Layer configurations:
  single      - the main layer alone;
  pass_same   - plus a layer 'EWA Texture Pass' at samples = 1 with the same materials;
  pass_black  - plus that layer, every material's surface behind a Mix Shader whose factor is
                the View Layer attribute ewa_texture_pass (0 in main, 1 in the pass layer) and
                whose second shader is a black Emission: the pass layer shades camera rays only;
  pass_black_persistent - the same with render.use_persistent_data (Cycles keeps its session,
                images and sky from one view layer to the next).
Passes: 'none' (Combined only) or 'full' on both layers (Diffuse Color/Direct/Indirect,
Emission, denoising data, 3 AOVs written by every material).
Each configuration runs in its own process (peak RSS per configuration), renders once to
warm up (kernel loading) and then `repeats` times; times are render() wall and per-layer
segments of the render_stats lines.

    .venv/bin/python studies/texture_pass_facts/q8_cost.py [--versions 5.0,4.2] [--repeats 2] [--spp 16]
"""

import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

PASS_LAYER = "EWA Texture Pass"
CONFIGS = [(res, spp, layers, passes) for res in (192, 512) for spp in (16, 64)
           for passes in ("none", "full")
           for layers in ("single", "pass_same", "pass_black", "pass_black_persistent")]


def gate_materials(scene):
    """Every material's surface behind Mix(attribute, surface, black Emission)."""
    import bpy

    for mat in bpy.data.materials:
        tree = mat.node_tree
        out = next(n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial")
        if not out.inputs["Surface"].links:
            continue
        surface = out.inputs["Surface"].links[0].from_socket
        attr = common.view_layer_attribute(tree, "ewa_texture_pass")
        black = tree.nodes.new("ShaderNodeEmission")
        black.inputs["Color"].default_value = (0, 0, 0, 1)
        mix = tree.nodes.new("ShaderNodeMixShader")
        tree.links.new(attr.outputs["Fac"], mix.inputs["Fac"])
        tree.links.new(surface, mix.inputs[1])
        tree.links.new(black.outputs[0], mix.inputs[2])
        tree.links.new(mix.outputs[0], out.inputs["Surface"])


def add_aov_writers(scene):
    import bpy

    for mat in bpy.data.materials:
        tree = mat.node_tree
        bsdf = next((n for n in tree.nodes if n.bl_idname == "ShaderNodeBsdfPrincipled"), None)
        colour = common.aov_output(tree, "tex")
        if bsdf is not None and bsdf.inputs["Base Color"].links:
            tree.links.new(bsdf.inputs["Base Color"].links[0].from_socket, colour.inputs["Color"])
        common.aov_output(tree, "cov").inputs["Color"].default_value = (1, 1, 1, 1)
        common.aov_output(tree, "k").inputs["Value"].default_value = 0.5


def full_passes(layer):
    for flag in ("use_pass_diffuse_color", "use_pass_diffuse_direct", "use_pass_diffuse_indirect",
                 "use_pass_emit"):
        setattr(layer, flag, True)
    layer.cycles.denoising_store_passes = True
    for name, kind in (("tex", "COLOR"), ("cov", "COLOR"), ("k", "VALUE")):
        common.add_aov(layer, name, kind)


def build(res, spp, layers, passes):
    scene = common.lit_scene(res, spp)
    scene.render.use_compositing = False
    common.set_output(scene, "OPEN_EXR_MULTILAYER")
    main = scene.view_layers[0]
    main["ewa_texture_pass"] = 0
    if passes == "full":
        add_aov_writers(scene)
    if layers != "single":
        layer = common.add_view_layer(scene, PASS_LAYER, samples=1)
        layer["ewa_texture_pass"] = 1
        layer.cycles.use_denoising = False
    if layers.startswith("pass_black"):
        gate_materials(scene)
    scene.render.use_persistent_data = layers.endswith("persistent")
    if passes == "full":
        for vl in scene.view_layers:
            full_passes(vl)
    return scene


def render_one(outdir, res, spp, layers, passes, repeats):
    runs = []
    for rep in range(repeats + 1):
        scene = build(res, spp, layers, passes)
        with common.StatsRecorder() as stats:
            wall = common.render(scene, os.path.join(outdir, f"cost_{res}_{spp}_{layers}_{passes}.exr"))
        runs.append(dict(wall=wall, layers=stats.layers()))
    common.emit(dict(runs=runs[1:], cold=runs[0], max_rss_mb=common.max_rss_mb()))


def main():
    args = sys.argv[1:]
    versions = args[args.index("--versions") + 1].split(",") if "--versions" in args else ["5.0"]
    repeats = int(args[args.index("--repeats") + 1]) if "--repeats" in args else 2
    spps = [int(x) for x in args[args.index("--spp") + 1].split(",")] if "--spp" in args else [16, 64]
    configs = [c for c in CONFIGS if c[1] in spps]
    outdir = "/tmp/tpf/q8"
    for ver in versions:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        results = {}
        for res, spp, layers, passes in configs:
            result, _, _ = common.run(ver, __file__, vdir, res, spp, layers, passes, repeats)
            results[(res, spp, layers, passes)] = result
        print(f"\n== bpy {ver}: render() wall s (median of {repeats}, after a warm-up render) and ratio "
              "to 'single'; pass-layer segment s; memory: Cycles' largest 'Mem' of the main / pass layer "
              "(MB), process peak RSS (MB)")
        rows = []
        for res, spp, layers, passes in configs:
            r = results[(res, spp, layers, passes)]
            base = statistics.median(x["wall"] for x in results[(res, spp, "single", passes)]["runs"])
            wall = statistics.median(x["wall"] for x in r["runs"])
            seg = lambda i, key: statistics.median(x["layers"][i][key] for x in r["runs"])  # noqa: E731
            nlayers = len(r["runs"][0]["layers"])
            mem = "/".join(f"{r['runs'][0]['layers'][i]['cycles_mem']:.1f}" for i in range(nlayers))
            peak_blender = r["runs"][0]["layers"][-1]["blender_peak"]
            rows.append([res, spp, passes, layers, f"{wall:.3f}", f"{wall / base:.3f}",
                         f"{seg(0, 'total'):.3f}", f"{seg(1, 'total'):.3f}" if nlayers > 1 else "-",
                         f"{seg(1, 'sync'):.3f}" if nlayers > 1 else "-", mem,
                         f"{peak_blender:.1f}" if peak_blender else "-", f"{r['max_rss_mb']:.0f}",
                         f"{r['cold']['wall']:.2f}"])
        common.print_table(rows, ["res", "spp", "passes", "layers", "wall", "x single", "main seg",
                                  "pass seg", "pass sync", "Cycles Mem main/pass", "Blender peak",
                                  "peak RSS", "cold wall"])


if __name__ == "__main__":
    if "--render" in sys.argv:
        i = sys.argv.index("--render")
        outdir, res, spp, layers, passes, repeats = sys.argv[i + 1:i + 7]
        render_one(outdir, int(res), int(spp), layers, passes, int(repeats))
    else:
        main()
