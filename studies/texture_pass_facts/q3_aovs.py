# SPDX-License-Identifier: GPL-3.0-or-later
"""Q3: where Cycles writes AOVs (ShaderNodeOutputAOV into view_layer.aovs) and what a pixel
holds: camera-ray first hit only? through Glass, Transparent, semi-transparent, a mirror?
what where nothing writes (other materials, background, a world that writes)? Are AOVs the
mean over the pixel's samples, so that mean(k^2) - mean(k)^2 == 0 marks pixels whose
samples all hit one surface?

Render 1 ('strips'): an orthographic camera looks down at a ground that writes id = 1; in
vertical strips something sits above it (see STRIPS). Render 2 ('edges'): two emissive
planes writing id = 1 and id = 2 (and id^2) meeting on a slanted edge over the background,
16 spp, Blackman-Harris 1.5.

    .venv/bin/python studies/texture_pass_facts/q3_aovs.py
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

RES = 64
SPP = 16
STRIPS = ["ground", "glass above", "transparent above", "50% transparent id3 above",
          "70% transparent id3 above", "mirror above (sees id2 plane)", "non-writing material",
          "background"]


def writer(name, ids, shader=None, alpha=None):
    """A material writing VALUE AOVs id = k, id2 = k^2 and COLOR col = (k, 0, 0); its
    surface an Emission (default), Glass, Transparent, a Mix of Transparent and Emission
    whose transparent share is 1 - alpha, or a mirror."""
    mat, tree, out = common.material(name)
    if ids is not None:
        k = float(ids)
        for aov, value in (("id", k), ("id2", k * k)):
            node = tree.nodes.new("ShaderNodeOutputAOV")
            node.aov_name = aov
            node.inputs["Value"].default_value = value
        node = tree.nodes.new("ShaderNodeOutputAOV")
        node.aov_name = "col"
        node.inputs["Color"].default_value = (k, 0, 0, 1)
    if shader == "glass":
        bsdf = tree.nodes.new("ShaderNodeBsdfGlass")
        bsdf.inputs["Roughness"].default_value = 0.0
    elif shader == "transparent":
        bsdf = tree.nodes.new("ShaderNodeBsdfTransparent")
    elif shader == "mirror":
        try:
            bsdf = tree.nodes.new("ShaderNodeBsdfGlossy")
        except RuntimeError:  # merged into the Anisotropic node's id in 4.0
            bsdf = tree.nodes.new("ShaderNodeBsdfAnisotropic")
        bsdf.inputs["Roughness"].default_value = 0.0
    elif shader == "diffuse":
        bsdf = tree.nodes.new("ShaderNodeBsdfDiffuse")
    else:
        bsdf = tree.nodes.new("ShaderNodeEmission")
        bsdf.inputs["Strength"].default_value = 1.0
    if alpha is not None:
        mix = tree.nodes.new("ShaderNodeMixShader")
        mix.inputs["Fac"].default_value = alpha
        trans = tree.nodes.new("ShaderNodeBsdfTransparent")
        tree.links.new(trans.outputs[0], mix.inputs[1])
        tree.links.new(bsdf.outputs[0], mix.inputs[2])
        bsdf = mix
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    return mat


def strip_plane(scene, mat, x0, x1, z, name):
    obj = common.plane(scene, mat, size=1.0, location=((x0 + x1) / 2, 0, z), name=name)
    obj.scale = (x1 - x0, 8.0, 1.0)
    return obj


def add_aovs(scene):
    layer = scene.view_layers[0]
    common.add_aov(layer, "id", "VALUE")
    common.add_aov(layer, "id2", "VALUE")
    common.add_aov(layer, "col", "COLOR")
    return layer


def world_writing(scene, value):
    import bpy

    world = bpy.data.worlds.new("world")
    scene.world = world
    if world.node_tree is None:
        world.use_nodes = True
    tree = world.node_tree
    tree.nodes.clear()
    out = tree.nodes.new("ShaderNodeOutputWorld")
    bg = tree.nodes.new("ShaderNodeBackground")
    bg.inputs["Color"].default_value = (0, 0, 0, 1)
    tree.links.new(bg.outputs[0], out.inputs["Surface"])
    if value is not None:
        node = tree.nodes.new("ShaderNodeOutputAOV")
        node.aov_name = "id"
        node.inputs["Value"].default_value = value


def render_strips(outdir, world_value, threshold=0.5):
    scene = common.cycles_scene((RES, RES), samples=SPP, bounces=4)
    scene.cycles.transparent_max_bounces = 8
    scene.render.use_compositing = False
    common.set_output(scene, "OPEN_EXR_MULTILAYER")
    world_writing(scene, world_value)
    common.camera(scene, location=(0, 0, 5), kind="ORTHO", ortho_scale=8.0)
    add_aovs(scene).pass_alpha_threshold = threshold
    strip_plane(scene, writer("ground", 1), -4, 2, 0, "ground")
    strip_plane(scene, writer("glass", None, "glass"), -3, -2, 1, "glass")
    strip_plane(scene, writer("transparent", None, "transparent"), -2, -1, 1, "transparent")
    strip_plane(scene, writer("half", 3, alpha=0.5), -1, 0, 1, "half")
    strip_plane(scene, writer("thirty", 3, alpha=0.3), 0, 1, 1, "thirty")
    strip_plane(scene, writer("mirror", None, "mirror"), 1, 2, 1, "mirror")
    strip_plane(scene, writer("sky_id2", 2), -4, 4, 10, "sky")  # behind the camera, seen in the mirror
    strip_plane(scene, writer("plain", None, "diffuse"), 2, 3, 0, "plain")
    common.render(scene, os.path.join(outdir, f"strips_world{world_value}_t{threshold}.exr"))


def render_edges(outdir, ids):
    import math

    scene = common.cycles_scene((RES, RES), samples=SPP)
    scene.render.use_compositing = False
    common.set_output(scene, "OPEN_EXR_MULTILAYER")
    common.camera(scene, location=(0, 0, 5), kind="ORTHO", ortho_scale=8.0)
    add_aovs(scene)
    tilt = (0, 0, math.radians(12))
    common.plane(scene, writer("a", ids[0]), size=6.0, location=(-3, 0, 0), rotation=tilt, name="a")
    common.plane(scene, writer("b", ids[1]), size=6.0, location=(3, 0, 0), rotation=tilt, name="b")
    common.render(scene, os.path.join(outdir, f"edges_{ids[0]}_{ids[1]}.exr"))


def render_all(outdir):
    render_strips(outdir, None)
    render_strips(outdir, 5.0)
    render_strips(outdir, None, 0.0)
    render_strips(outdir, None, 0.8)
    render_edges(outdir, (1, 2))
    render_edges(outdir, (0.3, 0.7))
    common.emit({})


def main():
    import numpy as np

    outdir = "/tmp/tpf/q3"
    strip_px = RES // 8
    for ver in common.PYTHONS:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        common.run(ver, __file__, vdir)
        for world_value, threshold in ((None, 0.5), (5.0, 0.5), (None, 0.0), (None, 0.8)):
            img = common.read_exr(os.path.join(vdir, f"strips_world{world_value}_t{threshold}.exr"))
            if world_value is None and threshold == 0.5:
                print(f"\n== bpy {ver}: strips, AOVs at the strip's centre pixels (mean over the strip's"
                      " central columns); channels of 'col':", img["ViewLayer.col"].shape[-1],
                      "; passes:", sorted(img))
            rows = []
            for s, label in enumerate(STRIPS):
                cols = slice(s * strip_px + 2, (s + 1) * strip_px - 2)
                part = {k: img[f"ViewLayer.{k}"][8:-8, cols] for k in ("id", "id2", "col", "Combined")}
                rows.append([label, f"{part['id'][..., 0].mean():.4g}", f"{part['id2'][..., 0].mean():.4g}",
                             " ".join(f"{v:.3g}" for v in part["col"].reshape(-1, part["col"].shape[-1]).mean(0)),
                             " ".join(f"{v:.3g}" for v in part["Combined"].reshape(-1, 4).mean(0))])
            print(f"-- world writes id = {world_value}; view_layer.pass_alpha_threshold = {threshold}")
            common.print_table(rows, ["strip", "id", "id2", "col (rgba)", "Combined (rgba)"])
        print(f"\n== bpy {ver}: edges between two writing surfaces and the background, {SPP} spp BH 1.5")
        for ids in ((1, 2), (0.3, 0.7)):
            img = common.read_exr(os.path.join(vdir, f"edges_{ids[0]}_{ids[1]}.exr"))
            k = img["ViewLayer.id"][..., 0].astype(np.float64)
            k2 = img["ViewLayer.id2"][..., 0].astype(np.float64)
            cov = img["ViewLayer.col"][..., 3] if img["ViewLayer.col"].shape[-1] == 4 else None
            comb = img["ViewLayer.Combined"]
            var = k2 - k * k
            inside_a = np.isclose(k, ids[0], rtol=0, atol=0) & (var == 0)
            inside_b = (k == np.float32(ids[1])) & (var == 0)
            mixed = var > 1e-6
            print(f"ids {ids}: pixels var==0 exactly: {int((var == 0).sum())}, |var|<=1e-6: "
                  f"{int((np.abs(var) <= 1e-6).sum())}, var>1e-6: {int(mixed.sum())} of {var.size}; "
                  f"min var {var.min():.3g}; k==id_a&var0 {int(inside_a.sum())}, k==id_b&var0 {int(inside_b.sum())}; "
                  f"pixels with var==0 whose k is not one id or 0: "
                  f"{int(((var == 0) & ~np.isin(k, [0, np.float32(ids[0]), np.float32(ids[1])])).sum())}")
            if cov is not None:
                print(f"   col alpha (share of samples that wrote col) vs Combined red (coverage of the "
                      f"white emitters): max |diff| {np.abs(cov - comb[..., 0]).max():.3g}; "
                      f"col.r == id: {np.array_equal(img['ViewLayer.col'][..., 0], img['ViewLayer.id'][..., 0])}")


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1])
    else:
        main()
