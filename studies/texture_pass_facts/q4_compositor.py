# SPDX-License-Identifier: GPL-3.0-or-later
"""Q4: the compositor on 4.2, 5.0 and 5.2, as the add-on would drive it from Python.

1. Render Layers outputs (names, enabled) for a layer with light, denoising and AOV passes.
2. Per-channel colour ops (multiply/divide/add/subtract, clamp), float Math divide by zero,
   Set Alpha, Switch, on AOV values written by a 1-spp layer, checked numerically.
3. RL(main).Image x 0.5 + RL(pass).tex through the version's output node, written by
   bpy.ops.render.render(write_still=True) as OPEN_EXR, PNG and OPEN_EXR_MULTILAYER, with
   use_compositing on and off; what each file holds.
4. 5.2: scene.render.compositor_device defaults to 'GPU'; does a GPU-less background process
   still composite?

    .venv/bin/python studies/texture_pass_facts/q4_compositor.py
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

RES = (24, 16)
A = (0.5, 2.0, 0.0, 1.0)  # a Color socket clamps its default to >= 0
B = (0.25, 0.0, 0.5, 1.0)
COLOR_OPS = ["MULTIPLY", "DIVIDE", "ADD", "SUBTRACT"]


def base_scene(main_spp=16):
    """Main layer at main_spp, 'pass' layer at 1 spp; a plane whose Emission is the
    Window coordinate and whose AOVs are tex = Generated, a = A, b = B, k = 0.75."""
    scene = common.cycles_scene(RES, samples=main_spp)
    common.camera(scene, kind="ORTHO", ortho_scale=2.0)
    mat, tree, em = common.emission_material("probe")
    coords = tree.nodes.new("ShaderNodeTexCoord")
    tree.links.new(coords.outputs["Window"], em.inputs["Color"])
    common.aov_output(tree, "tex", color_socket=coords.outputs["Generated"])
    for name, value in (("a", A), ("b", B)):
        node = tree.nodes.new("ShaderNodeOutputAOV")
        node.aov_name = name
        node.inputs["Color"].default_value = value
    node = tree.nodes.new("ShaderNodeOutputAOV")
    node.aov_name = "k"
    node.inputs["Value"].default_value = 0.75
    common.plane(scene, mat, size=1.5)  # leaves a background border
    main = scene.view_layers[0]
    main.name = "main"
    layer = common.add_view_layer(scene, "pass", samples=1)
    for name, kind in (("tex", "COLOR"), ("a", "COLOR"), ("b", "COLOR"), ("k", "VALUE")):
        common.add_aov(layer, name, kind)
    return scene, main, layer


def socket_listing():
    scene, main, layer = base_scene()
    for vl in (main, layer):
        for flag in ("use_pass_diffuse_color", "use_pass_diffuse_direct", "use_pass_diffuse_indirect",
                     "use_pass_glossy_color", "use_pass_emit", "use_pass_environment", "use_pass_normal"):
            setattr(vl, flag, True)
        vl.cycles.denoising_store_passes = True
    tree, out = common.compositor(scene)
    early = common.render_layers(tree, scene, "pass")  # created before a pass is switched on
    layer.use_pass_transmission_color = True
    common.add_aov(layer, "late", "VALUE")
    late = common.render_layers(tree, scene, "pass")
    listing = {
        "pass (created after)": [(s.name, s.identifier, s.enabled, s.bl_idname) for s in late.outputs],
        "pass (created before TransCol/AOV 'late')": [(s.name, s.enabled) for s in early.outputs],
        "output node": [out.bl_idname] + [(s.name, s.identifier, s.bl_idname) for s in out.inputs],
    }
    return listing


def rl_socket(node, name):
    """An enabled Render Layers output by name (4.2/5.0 keep disabled duplicates)."""
    for s in node.outputs:
        if s.name == name and s.enabled:
            return s
    raise KeyError(f"{name} not among {[s.name for s in node.outputs if s.enabled]}")


def separate(tree, socket):
    node = tree.nodes.new("CompositorNodeSeparateColor")
    tree.links.new(socket, node.inputs[0])
    return node


def combine(tree, r, g, b, a=None):
    node = tree.nodes.new("CompositorNodeCombineColor")
    for i, s in enumerate((r, g, b, a)):
        if s is not None:
            tree.links.new(s, node.inputs[i])
    return node.outputs[0]


def render_op_cases(outdir):
    """One render per op; the composite (OPEN_EXR, RGBA) holds the op's result."""
    cases = []
    for op in COLOR_OPS:
        for clamp in (False, True):
            cases.append((f"mix_{op}_{int(clamp)}", op, clamp))
    cases += [("math_divide_by_zero", "MATH_DIV0", False), ("math_divide_clamp", "MATH_DIV", True),
              ("set_alpha_apply", "SETALPHA_APPLY", False), ("set_alpha_replace", "SETALPHA_REPLACE", False),
              ("switch_off", "SWITCH0", False), ("switch_on", "SWITCH1", False), ("value_aov", "VALUE", False)]
    for name, op, clamp in cases:
        scene, main, layer = base_scene(main_spp=1)
        scene.render.image_settings.color_mode = "RGBA"
        tree, out = common.compositor(scene)
        rl = common.render_layers(tree, scene, "pass")
        a, b = rl_socket(rl, "a"), rl_socket(rl, "b")
        if op in COLOR_OPS:
            _, result = common.mix_color(tree, op, a, b, clamp=clamp)
        elif op.startswith("MATH"):
            sa, sb = separate(tree, a), separate(tree, b)
            _, r = common.math_node(tree, "DIVIDE", sa.outputs[0], sb.outputs[0], clamp=clamp)  # 0.5/0.25
            _, g = common.math_node(tree, "DIVIDE", sa.outputs[1], sb.outputs[1], clamp=clamp)  # 2/0
            _, bl = common.math_node(tree, "DIVIDE", sa.outputs[2], sb.outputs[2], clamp=clamp)  # -1/0.5
            result = combine(tree, r, g, bl)
        elif op.startswith("SETALPHA"):
            node = tree.nodes.new("CompositorNodeSetAlpha")
            mode = "APPLY" if op.endswith("APPLY") else "REPLACE_ALPHA"
            if common.version() >= (5, 0):
                node.inputs["Type"].default_value = "Apply Mask" if mode == "APPLY" else "Replace Alpha"
            else:
                node.mode = mode
            tree.links.new(a, node.inputs["Image"])
            tree.links.new(rl_socket(rl, "k"), node.inputs["Alpha"])
            result = node.outputs[0]
        elif op.startswith("SWITCH"):
            node = tree.nodes.new("CompositorNodeSwitch")
            on = op.endswith("1")
            if common.version() >= (5, 0):
                node.inputs["Switch"].default_value = on
            else:
                node.check = on
            tree.links.new(a, node.inputs["Off"])
            tree.links.new(b, node.inputs["On"])
            result = node.outputs[0]
        else:
            result = rl_socket(rl, "k")
        tree.links.new(result, out.inputs[0])
        common.render(scene, os.path.join(outdir, f"op_{name}.exr"))
    return [c[0] for c in cases]


def build_main_composite(scene):
    """RL(main).Image * 0.5 + RL(pass).tex into the output node."""
    tree, out = common.compositor(scene)
    rl_main = common.render_layers(tree, scene, "main")
    rl_pass = common.render_layers(tree, scene, "pass")
    _, half = common.mix_color(tree, "MULTIPLY", rl_socket(rl_main, "Image"), (0.5, 0.5, 0.5, 1.0))
    _, total = common.mix_color(tree, "ADD", half, rl_socket(rl_pass, "tex"))
    tree.links.new(total, out.inputs[0])


def render_main_composites(outdir):
    written = {}
    for device in ([None, "CPU"] if common.version() >= (5, 2) else [None]):
        for use_compositing in (True, False):
            for fmt in ("OPEN_EXR", "PNG", "OPEN_EXR_MULTILAYER"):
                scene, main, layer = base_scene()
                if device:
                    scene.render.compositor_device = device
                build_main_composite(scene)
                scene.render.use_compositing = use_compositing
                common.set_output(scene, fmt)
                scene.render.image_settings.color_mode = "RGBA"
                ext = ".png" if fmt == "PNG" else ".exr"
                name = f"main_{fmt}_comp{int(use_compositing)}_{device or 'default'}"
                common.render(scene, os.path.join(outdir, name + ext))
                written[name] = dict(ext=ext, device=scene.render.compositor_device)
    return written


def render_all(outdir):
    listing = socket_listing()
    ops = render_op_cases(outdir)
    written = render_main_composites(outdir)
    common.emit(dict(listing=listing, ops=ops, written=written))


def expected_op(name):
    import numpy as np

    a, b = np.array(A), np.array(B)
    with np.errstate(divide="ignore", invalid="ignore"):
        table = {"MULTIPLY": a * b, "ADD": a + b, "SUBTRACT": a - b,
                 "DIVIDE": np.where(b != 0, a / np.where(b == 0, 1, b), a)}
    return table, a, b


def srgb_decode(v):
    import numpy as np

    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def main():
    import numpy as np
    import OpenImageIO as oiio

    outdir = "/tmp/tpf/q4"
    for ver in common.PYTHONS:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        result, _, _ = common.run(ver, __file__, vdir)
        print(f"\n== bpy {ver}: Render Layers outputs of 'pass' (name, identifier, enabled, type)")
        for key, items in result["listing"].items():
            print(f"  {key}: {items}")
        print(f"-- ops on a = {A}, b = {B} (pass layer AOVs, k = 0.75): composite RGBA at the centre")
        for name in result["ops"]:
            px = common.read_exr(os.path.join(vdir, f"op_{name}.exr"))[""][RES[1] // 2, RES[0] // 2]
            border = common.read_exr(os.path.join(vdir, f"op_{name}.exr"))[""][0, 0]
            print(f"  {name:22s} {np.array2string(px, precision=4)}   (background pixel {np.array2string(border, precision=3)})")
        print("-- RL(main).Image x 0.5 + RL(pass).tex written by render(write_still=True)")
        layers_file = common.read_exr(os.path.join(vdir, "main_OPEN_EXR_MULTILAYER_comp0_default.exr"))
        expected = layers_file["main.Combined"][..., :3] * 0.5 + layers_file["pass.tex"][..., :3]
        for name, info in result["written"].items():
            path = os.path.join(vdir, name + info["ext"])
            if info["ext"] == ".png":
                buf = oiio.ImageBuf(path)
                spec = buf.spec()
                img = buf.get_pixels(oiio.FLOAT)
                desc = f"PNG {spec.nchannels} ch {spec.format}"
                rgb = srgb_decode(img[..., :3].astype(np.float64))
                cmp = {"composite": np.clip(expected, 0, 1), "main.Combined": np.clip(layers_file["main.Combined"][..., :3], 0, 1),
                       "pass.Combined": np.clip(layers_file["pass.Combined"][..., :3], 0, 1)}
                verdict = ", ".join(f"vs {k} max|d| {np.abs(rgb - v).max():.2e}" for k, v in cmp.items())
            else:
                img = common.read_exr(path)
                desc = "EXR layers " + str(sorted(img))
                if "" in img:
                    rgb = img[""][..., :3]
                    cmp = {"composite": expected, "main.Combined": layers_file["main.Combined"][..., :3],
                           "pass.Combined": layers_file["pass.Combined"][..., :3]}
                    verdict = ", ".join(f"vs {k} max|d| {np.abs(rgb - v).max():.2e}" for k, v in cmp.items())
                else:
                    comp = [k for k in img if k.startswith("Composite")]
                    verdict = (f"{comp[0]} vs composite max|d| {np.abs(img[comp[0]][..., :3] - expected).max():.2e}"
                               if comp else "no Composite layer")
            print(f"  {name} (compositor_device {info['device']}): {desc}; {verdict}")


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1])
    else:
        main()
