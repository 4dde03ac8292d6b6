# SPDX-License-Identifier: GPL-3.0-or-later
"""Q1: does a view layer whose `samples` is 1, in a scene at 16 spp, put its one sample
on the pixel centre exactly as a scene rendered at `cycles.samples = 1` does?

A plane fills an orthographic camera; its Emission and a COLOR AOV 'win' are the Texture
Coordinate's Window output, i.e. where the sample landed. Each case renders a multilayer
EXR (compositing off); the driver compares the 1-spp layer with a 1-spp scene bit for bit
and measures the offset from (i + 0.5) / W.

    .venv/bin/python studies/texture_pass_facts/q1_layer_samples.py
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

RES = (64, 48)
FILTERS = [("BLACKMAN_HARRIS", 1.5), ("GAUSSIAN", 1.5), ("BOX", 1.0)]
SEEDS = [(0, False), (7, False), (0, True)]  # (seed, use_animated_seed); frame 3


def cases():
    """(name, settings) for every render of one version."""
    out = []
    for ftype, fwidth in FILTERS:
        for seed, animated in SEEDS:
            base = dict(ftype=ftype, fwidth=fwidth, seed=seed, animated=animated)
            tag = f"{ftype[:2]}_s{seed}{'a' if animated else ''}"
            out.append((f"scene1_{tag}", dict(base, scene_samples=1, layer_samples=None)))
            out.append((f"layer1_{tag}", dict(base, scene_samples=16, layer_samples=1)))
    bh = dict(ftype="BLACKMAN_HARRIS", fwidth=1.5, seed=0, animated=False)
    out.append(("layer1_adaptive", dict(bh, scene_samples=16, layer_samples=1, adaptive=True)))
    out.append(("scene1_adaptive", dict(bh, scene_samples=1, layer_samples=None, adaptive=True)))
    for mode in ("USE", "BOUNDED", "IGNORE"):
        out.append((f"layer1_{mode}", dict(bh, scene_samples=16, layer_samples=1, use_layer_samples=mode)))
    out.append(("layer1_persistent", dict(bh, scene_samples=16, layer_samples=1, persistent=True)))
    out.append(("layer1_main_override", dict(bh, scene_samples=16, layer_samples=None, main_samples=1)))
    out.append(("layer1_offset3", dict(bh, scene_samples=16, layer_samples=1, sample_offset=3)))
    out.append(("layer1_subset0", dict(bh, scene_samples=16, layer_samples=1, subset=True)))
    out.append(("layer1_subset3", dict(bh, scene_samples=16, layer_samples=1, subset=True, sample_offset=3)))
    out.append(("layer4", dict(bh, scene_samples=16, layer_samples=4)))
    return out


def render_all(outdir):
    import bpy

    results = {}
    for name, c in cases():
        scene = common.cycles_scene(RES, samples=c["scene_samples"], filter_type=c["ftype"],
                                    filter_width=c["fwidth"], seed=c["seed"])
        scene.cycles.use_animated_seed = c["animated"]
        scene.frame_set(3)
        if c.get("adaptive"):
            scene.cycles.use_adaptive_sampling = True
        scene.render.use_persistent_data = c.get("persistent", False)
        scene.cycles.sample_offset = c.get("sample_offset", 0)
        if hasattr(scene.cycles, "use_sample_subset"):  # 5.0+: sample_offset needs it
            scene.cycles.use_sample_subset = c.get("subset", False)
        if "use_layer_samples" in c:
            scene.cycles.use_layer_samples = c["use_layer_samples"]
        scene.render.use_compositing = False
        common.set_output(scene, "OPEN_EXR_MULTILAYER")
        common.camera(scene, location=(0, 0, 5), kind="ORTHO", ortho_scale=2.0)
        mat, tree, em = common.emission_material("window")
        coords = tree.nodes.new("ShaderNodeTexCoord")
        tree.links.new(coords.outputs["Window"], em.inputs["Color"])
        common.aov_output(tree, "win", color_socket=coords.outputs["Window"])
        common.plane(scene, mat, size=8.0)
        main = scene.view_layers[0]
        main.name = "main"
        main.samples = c.get("main_samples", 0)
        common.add_aov(main, "win", "COLOR")
        if c["layer_samples"] is not None:
            layer = common.add_view_layer(scene, "pass", samples=c["layer_samples"])
            common.add_aov(layer, "win", "COLOR")
        common.render(scene, os.path.join(outdir, name + ".exr"))
        results[name] = [layer.name for layer in scene.view_layers]
    common.emit(results)


def main():
    import numpy as np

    outdir = "/tmp/tpf/q1"
    os.makedirs(outdir, exist_ok=True)
    w, h = RES
    centre_x = (np.arange(w) + 0.5) / w
    centre_y = ((np.arange(h) + 0.5) / h)[::-1]  # EXR row 0 is the top, Window y grows up
    for ver in common.PYTHONS:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        common.run(ver, __file__, vdir)
        images = {name: common.read_exr(os.path.join(vdir, name + ".exr")) for name, _ in cases()}
        rows = []

        def centre_offset(win):
            dx = (win[..., 0] - centre_x[None, :]) * w
            dy = (win[..., 1] - centre_y[:, None]) * h
            return dx, dy

        for name, c in cases():
            img = images[name]
            layer = "pass" if c["layer_samples"] is not None else "main"
            win = img[f"{layer}.win"]
            comb = img[f"{layer}.Combined"]
            ref_name = None
            if name.startswith("layer1_"):
                tag = name[len("layer1_"):]
                ref_name = f"scene1_{tag}" if f"scene1_{tag}" in images else \
                    "scene1_BL_s0"
            same = ""
            if ref_name:
                ref = images[ref_name]["main.win"]
                same = "bit-identical" if np.array_equal(win, ref) else \
                    f"differs ({int((win != ref).any(-1).sum())} px)"
                same += f" vs {ref_name}"
            dx, dy = centre_offset(win)
            rows.append([name, layer, f"{dx.mean():+.3e}", f"{dy.mean():+.3e}",
                         f"{np.abs(dx).max():.2e}", f"{np.abs(dy).max():.2e}",
                         "win==emit" if np.array_equal(win[..., :3], comb[..., :3]) else "win!=emit", same])
        print(f"\n== bpy {ver}: sample - pixel centre in pixels (x right, y up), layer read")
        common.print_table(rows, ["case", "layer", "mean dx", "mean dy", "max |dx|", "max |dy|",
                                  "aov vs combined", "1-spp layer vs 1-spp scene"])
        for ftype, _ in FILTERS:
            tags = [f"{ftype[:2]}_s{seed}{'a' if animated else ''}" for seed, animated in SEEDS]
            first = images["scene1_" + tags[0]]["main.win"]
            same = all(np.array_equal(first, images["scene1_" + t]["main.win"]) for t in tags[1:])
            print(f"{ftype}: 1-spp renders with seeds {tags} identical: {same}")


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1])
    else:
        main()
