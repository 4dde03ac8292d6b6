# SPDX-License-Identifier: GPL-3.0-or-later
"""Q5: denoising per view layer, and the compositor's Denoise node against Cycles' own.

A. Which passes each layer writes for every combination of scene.cycles.use_denoising,
   view_layer.cycles.use_denoising and view_layer.cycles.denoising_store_passes.
B. The lit scene at 16 spp: Cycles' denoised Combined against the compositor Denoise node
   fed that render's Noisy Image + Denoising Albedo + Denoising Normal (OIDN, same prefilter,
   HDR, quality High), NMSE between them and against a 1024-spp reference (5.0, 192²).
C. Time: render() with the Denoise node against a pass-through compositor, and with Cycles'
   denoiser against without, at 192² and 512² (median of repeats).

    .venv/bin/python studies/texture_pass_facts/q5_denoising.py
"""

import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

PRESENCE = [(s, l, p) for s in (True, False) for l in (True, False) for p in (True, False)]
PREFILTER_NAMES = {"ACCURATE": "Accurate", "FAST": "Fast", "NONE": "None"}
SCENE_DENOISE_PROPS = ["use_denoising", "denoiser", "denoising_prefilter", "denoising_quality",
                       "denoising_input_passes", "denoising_use_gpu", "use_preview_denoising",
                       "preview_denoiser"]


def render_presence(outdir):
    for scene_on, layer_on, store in PRESENCE:
        scene = common.lit_scene(32, 4, denoise=scene_on)
        scene.render.use_compositing = False
        common.set_output(scene, "OPEN_EXR_MULTILAYER")
        main = scene.view_layers[0]
        main.name = "main"
        main.cycles.use_denoising = layer_on
        main.cycles.denoising_store_passes = store
        common.add_view_layer(scene, "pass", samples=1)  # defaults
        common.render(scene, os.path.join(outdir, f"presence_{int(scene_on)}{int(layer_on)}{int(store)}.exr"))


def denoise_node(tree, image, albedo, normal, prefilter):
    node = tree.nodes.new("CompositorNodeDenoise")
    if common.version() >= (5, 0):
        node.inputs["HDR"].default_value = True
        node.inputs["Prefilter"].default_value = PREFILTER_NAMES[prefilter]
        node.inputs["Quality"].default_value = "High"
    else:
        node.use_hdr = True
        node.prefilter = prefilter
    tree.links.new(image, node.inputs["Image"])
    tree.links.new(albedo, node.inputs["Albedo"])
    tree.links.new(normal, node.inputs["Normal"])
    return node.outputs[0]


def rl_socket(node, name):
    return next(s for s in node.outputs if s.name == name and s.enabled)


def configured(res, spp, cycles_denoise, compositor, prefilter="ACCURATE"):
    scene = common.lit_scene(res, spp, denoise=cycles_denoise)
    cy = scene.cycles
    cy.denoiser = "OPENIMAGEDENOISE"
    cy.denoising_prefilter = prefilter
    cy.denoising_quality = "HIGH"
    cy.denoising_input_passes = "RGB_ALBEDO_NORMAL"
    cy.denoising_use_gpu = False
    if common.version() >= (5, 0):
        scene.render.compositor_device = "CPU"
        scene.render.compositor_denoise_device = "CPU"
        scene.render.compositor_denoise_final_quality = "HIGH"
    layer = scene.view_layers[0]
    layer.cycles.denoising_store_passes = True
    tree, out = common.compositor(scene)
    rl = common.render_layers(tree, scene, layer.name)
    image = rl_socket(rl, "Noisy Image" if cycles_denoise else "Image")
    if compositor == "denoise":
        result = denoise_node(tree, image, rl_socket(rl, "Denoising Albedo"),
                              rl_socket(rl, "Denoising Normal"), prefilter)
    else:
        result = image
    tree.links.new(result, out.inputs[0])
    return scene


def render_comparison(outdir, res, prefilter):
    scene = configured(res, 16, True, "denoise", prefilter)
    common.set_output(scene, "OPEN_EXR_MULTILAYER")
    common.render(scene, os.path.join(outdir, f"compare_{res}_{prefilter}.exr"))


def render_reference(outdir, res, spp):
    scene = common.lit_scene(res, spp)
    common.render(scene, os.path.join(outdir, f"reference_{res}_{spp}.exr"))


def render_timing(outdir, res, repeats):
    times = {}
    for rep in range(repeats):
        for name, cycles_denoise, comp in (("plain", False, "pass"), ("denoise_node", False, "denoise"),
                                           ("cycles_denoiser", True, "pass")):
            scene = configured(res, 16, cycles_denoise, comp)
            times.setdefault(name, []).append(common.render(scene, os.path.join(outdir, f"time_{res}_{name}.exr")))
    return times


def render_all(outdir, with_reference):
    import bpy

    render_presence(outdir)
    for prefilter in ("ACCURATE", "FAST", "NONE"):
        render_comparison(outdir, 192, prefilter)
    render_comparison(outdir, 512, "ACCURATE")
    if with_reference:
        render_reference(outdir, 192, 1024)
    timing = {res: render_timing(outdir, res, 3) for res in (192, 512)}
    cy = bpy.context.scene.cycles
    props = {k: (getattr(cy, k), [i.identifier for i in cy.bl_rna.properties[k].enum_items]
                 if cy.bl_rna.properties[k].type == "ENUM" else None)
             for k in SCENE_DENOISE_PROPS if k in cy.bl_rna.properties}
    common.emit(dict(timing=timing, props=props))


def main():
    import numpy as np

    outdir = "/tmp/tpf/q5"
    for ver in common.PYTHONS:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        with_reference = ver == "5.0"
        result, _, _ = common.run(ver, __file__, vdir, *(["--reference"] if with_reference else []))
        print(f"\n== bpy {ver}: scene.cycles denoising properties (value, items): {result['props']}")
        print("-- passes written (scene use_denoising / main layer use_denoising / main store_passes);"
              " 'pass' layer left at its defaults")
        for s, l, p in PRESENCE:
            img = common.read_exr(os.path.join(vdir, f"presence_{int(s)}{int(l)}{int(p)}.exr"))
            per = {layer: sorted(k.split(".", 1)[1] for k in img if k.startswith(layer + "."))
                   for layer in ("main", "pass")}
            print(f"  {int(s)}/{int(l)}/{int(p)}: main {per['main']}; pass {per['pass']}")
        ref = None
        if with_reference:
            ref = common.read_exr(os.path.join(vdir, "reference_192_1024.exr"))[""][..., :3]
        print("-- Denoise node (Noisy Image + Denoising Albedo + Denoising Normal, HDR) vs Cycles' denoised Combined, 16 spp")
        for res, prefilter in ((192, "ACCURATE"), (192, "FAST"), (192, "NONE"), (512, "ACCURATE")):
            img = common.read_exr(os.path.join(vdir, f"compare_{res}_{prefilter}.exr"))
            layer = [k.split(".")[0] for k in img if k.endswith(".Noisy Image")][0]
            cycles_dn = img[f"{layer}.Combined"][..., :3]
            node_dn = img["Composite.Combined"][..., :3]
            noisy = img[f"{layer}.Noisy Image"][..., :3]
            line = (f"  {res}² {prefilter}: NMSE(node, cycles) {common.nmse(node_dn, cycles_dn):.2e}; "
                    f"max|d| {np.abs(node_dn - cycles_dn).max():.3g}; identical {np.array_equal(node_dn, cycles_dn)}")
            if ref is not None and res == 192:
                # The sun's highlight on the metal ball (values ~900) dominates a plain NMSE:
                # compare displayable values, clipped to [0, 1].
                clip = lambda a: np.clip(a, 0, 1)  # noqa: E731
                line += (f"; vs 1024-spp reference, clipped to [0,1]: noisy {common.nmse(clip(noisy), clip(ref)):.2e}, "
                         f"cycles {common.nmse(clip(cycles_dn), clip(ref)):.2e}, node {common.nmse(clip(node_dn), clip(ref)):.2e}")
            print(line)
        print("-- render() wall time, s (median of 3): plain / + Denoise node / + Cycles' denoiser; differences")
        for res, t in result["timing"].items():
            m = {k: statistics.median(v) for k, v in t.items()}
            print(f"  {res}²: plain {m['plain']:.3f}, denoise node {m['denoise_node']:.3f} "
                  f"(+{m['denoise_node'] - m['plain']:.3f}), cycles denoiser {m['cycles_denoiser']:.3f} "
                  f"(+{m['cycles_denoiser'] - m['plain']:.3f}); all: { {k: [round(x, 3) for x in v] for k, v in t.items()} }")


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1], "--reference" in sys.argv)
    else:
        main()
