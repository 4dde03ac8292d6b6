# SPDX-License-Identifier: GPL-3.0-or-later
"""Q7: do Cycles' light passes add up to Combined, and what is the Denoising Albedo?

The lit scene (sun + sky, 4 bounces, textured Principled ground, metallic ball) plus a glass
ball, an Emission-only ball, a subsurface ball and a volume cube, 128², 16 spp; every light
pass and the denoising data on. Masks come from AOVs the ground and the emitter write (1 where
every sample of the pixel hit them: a COLOR AOV's alpha is the share of samples that wrote
it). Run with the default indirect clamp (10) and with clamping off.

    .venv/bin/python studies/texture_pass_facts/q7_light_passes.py
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

RES = 128
SPP = 16
TERMS = [("DiffCol", ("DiffDir", "DiffInd")), ("GlossCol", ("GlossDir", "GlossInd")),
         ("TransCol", ("TransDir", "TransInd")), ("SubsurfaceCol", ("SubsurfaceDir", "SubsurfaceInd"))]
ADDED = ["Emit", "Env", "VolumeDir", "VolumeInd"]


def render_all(outdir):
    import bpy

    clamps = None
    for clamp in (True, False):
        scene = common.lit_scene(RES, SPP, glass=True, emitter=True, volume=True, sss=True)
        clamps = clamps or [scene.cycles.sample_clamp_direct, scene.cycles.sample_clamp_indirect]
        scene.cycles.sample_clamp_direct = 0.0
        scene.cycles.sample_clamp_indirect = 10.0 if clamp else 0.0  # 10: the factory default
        scene.render.use_compositing = False
        common.set_output(scene, "OPEN_EXR_MULTILAYER")
        layer = scene.view_layers[0]
        common.enable_light_passes(layer)
        layer.cycles.denoising_store_passes = True
        for mat_name, aov in (("ground", "is_ground"), ("emitter", "is_emitter")):
            tree = bpy.data.materials[mat_name].node_tree
            node = tree.nodes.new("ShaderNodeOutputAOV")
            node.aov_name = aov
            node.inputs["Color"].default_value = (1, 1, 1, 1)
            common.add_aov(layer, aov, "COLOR")
        common.render(scene, os.path.join(outdir, f"passes_clamp{int(clamp)}.exr"))
    common.emit(dict(clamp_defaults=clamps))


def main():
    import numpy as np

    outdir = "/tmp/tpf/q7"
    for ver in common.PYTHONS:
        vdir = os.path.join(outdir, ver)
        os.makedirs(vdir, exist_ok=True)
        result, _, _ = common.run(ver, __file__, vdir)
        for clamp in (True, False):
            img = common.read_exr(os.path.join(vdir, f"passes_clamp{int(clamp)}.exr"))
            layer = next(k.split(".")[0] for k in img if k.endswith(".Combined"))
            long_to_short = dict(common.PASS_SOCKETS_42)
            long_to_short.update({"Volume Direct": "VolumeDir", "Volume Indirect": "VolumeInd"})
            p = {long_to_short.get(k.split(".", 1)[1], k.split(".", 1)[1]): v[..., :3].astype(np.float64)
                 for k, v in img.items() if k.startswith(layer + ".")}
            if clamp:
                print(f"\n== bpy {ver}: passes in the file {sorted(k.split('.', 1)[1] for k in img if k.startswith(layer + '.'))};"
                      f" the empty file's clamps (direct, indirect) {result['clamp_defaults']}")
            missing = [n for c, (d, i) in TERMS for n in (c, d, i) if n not in p] + [a for a in ADDED if a not in p]
            for n in missing:
                p[n] = np.zeros_like(p["Combined"])
            if clamp and missing:
                print(f"   passes switched on but not written (taken as 0): {missing}")
            combined = p["Combined"]
            rebuilt = sum(p[c] * (p[d] + p[i]) for c, (d, i) in TERMS) + sum(p[a] for a in ADDED)
            diff = np.abs(rebuilt - combined)
            rel = diff / np.maximum(np.abs(combined), 1e-6)
            print(f"-- sample_clamp_indirect {'10' if clamp else '0 (off)'}: Combined vs sum Col*(Dir+Ind) + Emit + Env + Volume: "
                  f"max|d| {diff.max():.3g}, max rel {rel.max():.3g} (at value {combined.reshape(-1)[rel.argmax()]:.3g}), "
                  f"NMSE {common.nmse(rebuilt, combined):.3g}, pixels exact {np.mean(np.all(diff == 0, -1)):.3f}, "
                  f"within 1e-5 rel {np.mean(np.all(rel <= 1e-5, -1)):.3f}")
            for c, (d, i) in TERMS:
                print(f"   {c}: mean {p[c].mean():.4f}  {d}+{i} mean {(p[d] + p[i]).mean():.4f}")
            for a in ADDED:
                print(f"   {a}: mean {p[a].mean():.4f}")
            if not clamp:
                continue
            ground = img[f"{layer}.is_ground"][..., 3] == 1.0
            emitter = img[f"{layer}.is_emitter"][..., 3] == 1.0
            albedo = p["Denoising Albedo"]
            dg = p["DiffCol"] + p["GlossCol"]
            for name, ref in (("DiffCol", p["DiffCol"]), ("DiffCol+GlossCol", dg),
                              ("DiffCol+GlossCol+TransCol+SubsurfaceCol",
                               dg + p["TransCol"] + p["SubsurfaceCol"])):
                r = albedo[ground] / np.maximum(ref[ground], 1e-6)
                print(f"   ground ({int(ground.sum())} px fully covered): Denoising Albedo / {name}: "
                      f"median {np.median(r):.4f}, p5 {np.percentile(r, 5):.4f}, p95 {np.percentile(r, 95):.4f}, "
                      f"max|albedo - {name}| {np.abs(albedo[ground] - ref[ground]).max():.3g}")
            print(f"   emitter ({int(emitter.sum())} px, Emission colour (1, 0.4, 0.1) x 4): Denoising Albedo "
                  f"mean {np.array2string(albedo[emitter].mean(0), precision=4)}, max {albedo[emitter].max():.3g}; "
                  f"Emit mean {np.array2string(p['Emit'][emitter].mean(0), precision=3)}; "
                  f"DiffCol {p['DiffCol'][emitter].max():.3g}")


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1])
    else:
        main()
