# SPDX-License-Identifier: GPL-3.0-or-later
"""Q6(b): what a render_pre (or render_init) handler may still change for the render that
is starting: bpy.ops.render.render(write_still=True) in background mode (which runs
RE_RenderFrame on the calling thread, as F12's job does on its worker thread).

Base scene: a 16x12 Emission plane (the Window coordinate), the material writing AOV tex =
Generated; layer 'main' at 4 spp; the compositor's output = RL(main).Image; written as
OPEN_EXR_MULTILAYER (every layer's passes + Composite). Each case changes one thing in a
handler; the driver reads what was rendered, composited and written.

    .venv/bin/python studies/texture_pass_facts/q6_render_pre.py
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

RES = (16, 12)
TEX2 = (0.3, 0.6, 0.9, 1.0)


def base():
    scene = common.cycles_scene(RES, samples=4)
    common.set_output(scene, "OPEN_EXR_MULTILAYER")
    common.camera(scene, kind="ORTHO", ortho_scale=2.0)
    mat, tree, em = common.emission_material("probe")
    coords = tree.nodes.new("ShaderNodeTexCoord")
    tree.links.new(coords.outputs["Window"], em.inputs["Color"])
    common.aov_output(tree, "tex", color_socket=coords.outputs["Generated"])
    common.plane(scene, mat, size=8.0)
    main = scene.view_layers[0]
    main.name = "main"
    ctree, out = common.compositor(scene)
    rl = common.render_layers(ctree, scene, "main")
    ctree.links.new(rl.outputs["Image"], out.inputs[0])
    return scene, mat


def ctx(scene):
    import bpy

    return dict(scene=scene, mat=bpy.data.materials["probe"], ctree=comp_tree(scene))


def comp_tree(scene):
    return scene.compositing_node_group if common.version() >= (5, 0) else scene.node_tree


def output_node(tree):
    return next(n for n in tree.nodes if n.bl_idname in ("NodeGroupOutput", "CompositorNodeComposite"))


def rl_node(tree, layer):
    return next(n for n in tree.nodes if n.bl_idname == "CompositorNodeRLayers" and n.layer == layer)


def add_pass_layer(scene):
    layer = common.add_view_layer(scene, "pass", samples=1)
    common.add_aov(layer, "tex", "COLOR")
    return layer


def insert_half(tree, muted=False):
    out = output_node(tree)
    source = out.inputs[0].links[0].from_socket
    node, result = common.mix_color(tree, "MULTIPLY", source, (0.5, 0.5, 0.5, 1.0))
    node.name = "half"
    node.mute = muted
    tree.links.new(result, out.inputs[0])
    return node


def value_scaled(tree, value):
    out = output_node(tree)
    source = out.inputs[0].links[0].from_socket
    v = tree.nodes.new("CompositorNodeValue" if common.version() < (5, 0) else "ShaderNodeValue")
    v.name = "scale"
    v.outputs[0].default_value = value
    node, result = common.mix_color(tree, "MULTIPLY", source, (1, 1, 1, 1))
    inputs = [s for s in node.inputs if s.bl_idname == "NodeSocketColor" and s.enabled]
    tree.links.new(v.outputs[0], inputs[1])
    tree.links.new(result, out.inputs[0])


def pass_to_output(scene, tree):
    rl = common.render_layers(tree, scene, "pass")
    tree.links.new(rl.outputs["tex"], output_node(tree).inputs[0])


# name: (setup, change), each a function of the ctx dict; the change runs in the handler.
CASES = {
    "add_layer": (None, lambda c: add_pass_layer(c["scene"])),
    "add_aov": (None, lambda c: common.add_aov(c["scene"].view_layers["main"], "tex", "COLOR")),
    "add_aov_node": (lambda c: common.add_aov(c["scene"].view_layers["main"], "tex2", "COLOR"),
                     lambda c: setattr(common.aov_output(c["mat"].node_tree, "tex2").inputs["Color"],
                                       "default_value", TEX2)),
    "add_comp_node": (None, lambda c: insert_half(c["ctree"])),
    "add_layer_and_comp": (None, lambda c: (add_pass_layer(c["scene"]), pass_to_output(c["scene"], c["ctree"]))),
    "use_on": (lambda c: setattr(add_pass_layer(c["scene"]), "use", False),
               lambda c: setattr(c["scene"].view_layers["pass"], "use", True)),
    "use_off": (lambda c: add_pass_layer(c["scene"]),
                lambda c: setattr(c["scene"].view_layers["pass"], "use", False)),
    "unmute": (lambda c: insert_half(c["ctree"], muted=True),
               lambda c: setattr(c["ctree"].nodes["half"], "mute", False)),
    "value": (lambda c: value_scaled(c["ctree"], 1.0),
              lambda c: setattr(c["ctree"].nodes["scale"].outputs[0], "default_value", 0.25)),
    "relink": (lambda c: common.add_aov(c["scene"].view_layers["main"], "tex", "COLOR"),
               lambda c: c["ctree"].links.new(rl_node(c["ctree"], "main").outputs["tex"],
                                              output_node(c["ctree"]).inputs[0])),
    "layer_samples": (lambda c: setattr(add_pass_layer(c["scene"]), "samples", 16),
                      lambda c: setattr(c["scene"].view_layers["pass"], "samples", 2)),
    "scene_samples": (None, lambda c: setattr(c["scene"].cycles, "samples", 2)),
    "resolution": (None, lambda c: setattr(c["scene"].render, "resolution_x", 8)),
    "use_compositing_on": (lambda c: setattr(c["scene"].render, "use_compositing", False),
                           lambda c: setattr(c["scene"].render, "use_compositing", True)),
    "file_format": (None, lambda c: common.set_output(c["scene"], "OPEN_EXR")),
}


def render_case(outdir, name, handler):
    import bpy

    scene, _ = base()
    setup, change = CASES[name]
    if setup:
        setup(ctx(scene))
    calls = []

    def on_event(scene_arg, *args):
        calls.append(handler)
        change(ctx(bpy.context.scene))

    def restore(scene_arg, *args):
        calls.append("render_post")
        if "pass" in scene.view_layers and name.startswith("add_layer"):
            scene.view_layers.remove(scene.view_layers["pass"])

    getattr(bpy.app.handlers, handler).append(on_event)
    bpy.app.handlers.render_post.append(restore)
    path = os.path.join(outdir, f"{name}_{handler}.exr")
    try:
        with common.StatsRecorder() as stats:
            common.render(scene, path)
    finally:
        getattr(bpy.app.handlers, handler).remove(on_event)
        bpy.app.handlers.render_post.remove(restore)
    written = [p for p in os.listdir(outdir) if p.startswith(f"{name}_{handler}")]
    return dict(calls=calls, samples=[layer["samples"] for layer in stats.layers()],
                layers_after=[vl.name for vl in scene.view_layers], written=written)


def render_all(outdir):
    results = {}
    for handler in ("render_pre", "render_init"):
        for name in CASES:
            results[f"{name}_{handler}"] = render_case(outdir, name, handler)
    common.emit(results)


def main():
    import numpy as np

    outdir = "/tmp/tpf/q6"
    for ver in common.PYTHONS:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        for f in os.listdir(vdir):
            os.remove(os.path.join(vdir, f))
        result, _, _ = common.run(ver, __file__, vdir)
        print(f"\n== bpy {ver}: change made in the handler -> what the starting render did")
        rows = []
        for key, info in result.items():
            name, handler = key.rsplit("_render_", 1)
            path = os.path.join(vdir, key + ".exr")
            img = common.read_exr(path) if os.path.exists(path) else {}
            layers = [f"{layer}[{','.join(sorted(k.split('.', 1)[1] for k in img if k.split('.')[0] == layer))}]"
                      for layer in sorted({k.split(".")[0] for k in img if k})]
            comp = img.get("Composite.Combined")
            verdict = ""
            main_comb = img.get("main.Combined")
            if comp is not None and main_comb is not None:
                c, m = comp[..., :3], main_comb[..., :3]
                if np.array_equal(c, m):
                    verdict = "composite = main.Image"
                elif np.allclose(c, 0.5 * m, atol=1e-6):
                    verdict = "composite = 0.5 main.Image"
                elif np.allclose(c, 0.25 * m, atol=1e-6):
                    verdict = "composite = 0.25 main.Image"
                elif "pass.tex" in img and np.array_equal(c, img["pass.tex"][..., :3]):
                    verdict = "composite = pass.tex"
                elif "main.tex" in img and np.array_equal(c, img["main.tex"][..., :3]):
                    verdict = "composite = main.tex"
                else:
                    verdict = f"composite other (mean {c.mean():.3g}, main {m.mean():.3g})"
            elif "" in img:
                verdict = "plain EXR (no layers)"
            extra = ""
            if name == "add_aov_node" and "main.tex2" in img:
                extra = f" main.tex2 = {np.array2string(img['main.tex2'][6, 8], precision=3)}"
            shape = next(iter(img.values())).shape[:2] if img else None
            rows.append([name, "render_" + handler, ",".join(info["calls"]), " ".join(layers) or "-",
                         verdict + extra, str(info["samples"]), str(shape), ",".join(info["written"]),
                         ",".join(info["layers_after"])])
        common.print_table(rows, ["case", "handler", "handlers fired", "layers[passes] in file", "composite",
                                  "samples per layer", "file HxW", "files written", "layers after"])


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1])
    else:
        main()
