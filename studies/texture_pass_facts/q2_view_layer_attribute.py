# SPDX-License-Identifier: GPL-3.0-or-later
"""Q2: an Attribute node of type VIEW_LAYER per view layer: what each layer reads (lookup
order view layer -> scene -> world, property types, RNA paths, absent), and whether Cycles
folds it to a constant per layer (a 400-node branch behind a Mix at factor 0 costs nothing).

Part A renders 8x8 planes whose AOVs carry the attribute's Color, Fac and Alpha outputs in two
layers ('main', 'pass'). Part B times each layer of one render (render_stats timestamps) with
the heavy branch behind a colour Mix or a Mix Shader whose factor is the attribute.

    .venv/bin/python studies/texture_pass_facts/q2_view_layer_attribute.py [--quick]
"""

import os
import statistics
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

NAMES = ["ewa_texture_pass", "arr3", "arr4", "flag", "count", "text", "samples",
         "render.resolution_x", "cycles.samples", "missing"]

# (case, {target: {name: value}}) with target 'main', 'pass', 'scene', 'world'
LOOKUP_CASES = [
    ("per_layer", {"main": {"ewa_texture_pass": 0.25}, "pass": {"ewa_texture_pass": 0.75}}),
    ("order_all", {"main": {"ewa_texture_pass": 0.1}, "scene": {"ewa_texture_pass": 0.2},
                   "world": {"ewa_texture_pass": 0.3}}),
    ("order_world", {"main": {"ewa_texture_pass": 0.1}, "world": {"ewa_texture_pass": 0.3}}),
    ("order_none", {"main": {"ewa_texture_pass": 0.1}}),
    ("types", {"main": {"arr3": [0.1, 0.2, 0.6], "arr4": [0.1, 0.2, 0.6, 0.4], "flag": True,
                        "count": 3, "text": "on"},
               "scene": {"text": 0.6}}),
]


def attribute_probe_material(names):
    mat, tree, out = common.material("probe")
    em = tree.nodes.new("ShaderNodeEmission")
    tree.links.new(em.outputs[0], out.inputs["Surface"])
    for i, name in enumerate(names):
        attr = common.view_layer_attribute(tree, name)
        common.aov_output(tree, f"c{i}", color_socket=attr.outputs["Color"])
        common.aov_output(tree, f"f{i}", value_socket=attr.outputs["Fac"])
        common.aov_output(tree, f"a{i}", value_socket=attr.outputs["Alpha"])
        if name == "ewa_texture_pass":
            tree.links.new(attr.outputs["Color"], em.inputs["Color"])
    return mat


def add_probe_aovs(layer, names):
    for i in range(len(names)):
        common.add_aov(layer, f"c{i}", "COLOR")
        common.add_aov(layer, f"f{i}", "VALUE")
        common.add_aov(layer, f"a{i}", "VALUE")


def render_lookup(outdir):
    import bpy

    for case, props in LOOKUP_CASES:
        scene = common.cycles_scene((8, 8), samples=16)
        scene.render.use_compositing = False
        common.set_output(scene, "OPEN_EXR_MULTILAYER")
        scene.world = bpy.data.worlds.new("world")
        common.camera(scene, kind="ORTHO")
        common.plane(scene, attribute_probe_material(NAMES), size=8.0)
        main = scene.view_layers[0]
        main.name = "main"
        layer = common.add_view_layer(scene, "pass", samples=1)
        for vl in (main, layer):
            add_probe_aovs(vl, NAMES)
        targets = {"main": main, "pass": layer, "scene": scene, "world": scene.world}
        for target, values in props.items():
            for name, value in values.items():
                targets[target][name] = value
        common.render(scene, os.path.join(outdir, f"lookup_{case}.exr"))


def heavy_chain(tree, start, steps):
    """2 * steps Math nodes on a run-time value (not foldable)."""
    value = start
    for i in range(steps):
        mad = tree.nodes.new("ShaderNodeMath")
        mad.operation = "MULTIPLY_ADD"
        tree.links.new(value, mad.inputs[0])
        mad.inputs[1].default_value = 1.3 + 0.001 * i
        mad.inputs[2].default_value = 0.7
        sine = tree.nodes.new("ShaderNodeMath")
        sine.operation = "SINE"
        tree.links.new(mad.outputs[0], sine.inputs[0])
        value = sine.outputs[0]
    return value


def gated_material(gate, steps):
    """Emission whose colour (gate 'mix') or shader (gate 'shader') is chosen by the view
    layer attribute: factor 0 -> constant grey, 1 -> the heavy branch; gate 'none': the grey
    alone (no branch); gate 'heavy': the branch alone."""
    mat, tree, out = common.material("gated")
    coords = tree.nodes.new("ShaderNodeTexCoord")
    sep = tree.nodes.new("ShaderNodeSeparateXYZ")
    tree.links.new(coords.outputs["Generated"], sep.inputs[0])
    heavy = heavy_chain(tree, sep.outputs[0], steps) if gate != "none" else None
    attr = common.view_layer_attribute(tree, "ewa_texture_pass")
    em = tree.nodes.new("ShaderNodeEmission")
    if gate == "mix":
        mix = tree.nodes.new("ShaderNodeMix")
        mix.data_type = "RGBA"
        tree.links.new(attr.outputs["Fac"], common.by_id(mix.inputs, "Factor_Float"))
        common.by_id(mix.inputs, "A_Color").default_value = (0.5, 0.5, 0.5, 1)
        tree.links.new(heavy, common.by_id(mix.inputs, "B_Color"))
        tree.links.new(common.by_id(mix.outputs, "Result_Color"), em.inputs["Color"])
        tree.links.new(em.outputs[0], out.inputs["Surface"])
    elif gate == "shader":
        grey = tree.nodes.new("ShaderNodeEmission")
        grey.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1)
        tree.links.new(heavy, em.inputs["Color"])
        mix = tree.nodes.new("ShaderNodeMixShader")
        tree.links.new(attr.outputs["Fac"], mix.inputs["Fac"])
        tree.links.new(grey.outputs[0], mix.inputs[1])
        tree.links.new(em.outputs[0], mix.inputs[2])
        tree.links.new(mix.outputs[0], out.inputs["Surface"])
    elif gate == "heavy":
        tree.links.new(heavy, em.inputs["Color"])
        tree.links.new(em.outputs[0], out.inputs["Surface"])
    else:
        em.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1)
        tree.links.new(em.outputs[0], out.inputs["Surface"])
    return mat, len(tree.nodes)


TIMING_CASES = [("none", None, None, False), ("heavy", None, None, False),
                ("mix", 0, 0, False), ("mix", 1, 1, False), ("mix", 0, 1, False), ("mix", 1, 0, False),
                ("shader", 0, 0, False), ("shader", 1, 1, False), ("shader", 0, 1, False),
                ("shader", 1, 0, False),
                # render.use_persistent_data keeps Cycles' session from one layer to the next
                ("mix", 0, 1, True), ("mix", 1, 0, True), ("shader", 0, 1, True)]


def render_timing(outdir, repeats, res, spp, steps):
    results = []
    for rep in range(repeats):
        for gate, f_main, f_pass, persistent in TIMING_CASES:
            scene = common.cycles_scene((res, res), samples=spp)
            scene.render.use_persistent_data = persistent
            scene.render.use_compositing = False
            common.set_output(scene, "OPEN_EXR_MULTILAYER")
            common.camera(scene, kind="ORTHO")
            mat, nodes = gated_material(gate, steps)
            common.plane(scene, mat, size=8.0)
            main = scene.view_layers[0]
            main.name = "main"
            layer = common.add_view_layer(scene, "pass", samples=spp)
            if f_main is not None:
                main["ewa_texture_pass"] = f_main
                layer["ewa_texture_pass"] = f_pass
            with common.StatsRecorder() as stats:
                path = os.path.join(outdir, f"time_{gate}_{f_main}{f_pass}_{int(persistent)}.exr")
                wall = common.render(scene, path)
            layers = stats.layers()
            results.append(dict(rep=rep, gate=gate, f_main=f_main, f_pass=f_pass, persistent=persistent,
                                nodes=nodes, wall=wall, layers=layers, path=path))
    return results


def render_all(outdir, quick):
    render_lookup(outdir)
    timing = render_timing(outdir, 1 if quick else 3, 128, 16, 200)
    common.emit(dict(timing=timing))


def main():
    import numpy as np

    quick = "--quick" in sys.argv
    outdir = "/tmp/tpf/q2"
    for ver in common.PYTHONS:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        args = [vdir] + (["--quick"] if quick else [])
        result, _, _ = common.run(ver, __file__, *args)
        print(f"\n== bpy {ver}: what each layer reads (Color rgb / Fac / Alpha), per attribute name")
        rows = []
        for case, props in LOOKUP_CASES:
            img = common.read_exr(os.path.join(vdir, f"lookup_{case}.exr"))
            for i, name in enumerate(NAMES):
                if case != "types" and name != "ewa_texture_pass":
                    continue
                if case == "types" and name == "ewa_texture_pass":
                    continue
                cells = []
                for layer in ("main", "pass"):
                    c = img[f"{layer}.c{i}"][0, 0, :3]
                    f = img[f"{layer}.f{i}"][0, 0, 0]
                    a = img[f"{layer}.a{i}"][0, 0, 0]
                    flat = all(np.ptp(img[f"{layer}.{k}{i}"], axis=(0, 1)).max() == 0 for k in "cfa")
                    cells.append(f"({c[0]:.3g},{c[1]:.3g},{c[2]:.3g}) {f:.3g} {a:.3g}"
                                 + ("" if flat else " NOT FLAT"))
                rows.append([case, name, *cells])
        common.print_table(rows, ["case", "attribute", "main: rgb fac alpha", "pass: rgb fac alpha"])
        print(f"\n== bpy {ver}: per-layer time (s) of one render, 128², 16 spp both layers, "
              "median of repeats; 'sampling' = from 'Sample 0/16' to 'Finished'")
        rows = []
        for gate, f_main, f_pass, persistent in TIMING_CASES:
            runs = [r for r in result["timing"]
                    if (r["gate"], r["f_main"], r["f_pass"], r["persistent"]) == (gate, f_main, f_pass, persistent)]
            img = common.read_exr(runs[0]["path"])
            means = "/".join(f"{img[k][..., 0].mean():.3f}" for k in sorted(img) if k.endswith(".Combined"))
            med = lambda key, i: statistics.median(r["layers"][i][key] for r in runs)  # noqa: E731
            rows.append([gate, "-" if f_main is None else f"{f_main}/{f_pass}", "yes" if persistent else "",
                         means, runs[0]["nodes"],
                         f"{med('sync', 0):.3f}", f"{med('sampling', 0):.3f}",
                         f"{med('sync', 1):.3f}", f"{med('sampling', 1):.3f}",
                         f"{statistics.median(r['wall'] for r in runs):.3f}"])
        common.print_table(rows, ["gate", "factor main/pass", "persistent", "mean R main/pass", "nodes",
                                  "main sync", "main sampling",
                                  "pass sync", "pass sampling", "render() wall"])


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1], "--quick" in sys.argv)
    else:
        main()
