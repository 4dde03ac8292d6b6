# SPDX-License-Identifier: GPL-3.0-or-later
"""Q8 (why the second layer costs what it costs): Cycles re-creates its session for every
view layer unless render.use_persistent_data is on, so each layer syncs the scene again,
reloads every image and rebuilds the sky. Times each layer's sync (its status lines up to
'Sample 0/N') and lists the slowest sync steps, for a plane textured with a 4096² PNG and for
the lit scene's sky, with and without persistent data.

    .venv/bin/python studies/texture_pass_facts/q8_layer_sync.py
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

IMAGE = "/tmp/tpf/q8_sync/noise_4096.png"


def ensure_image():
    import bpy
    import numpy as np

    if os.path.exists(IMAGE):
        return
    os.makedirs(os.path.dirname(IMAGE), exist_ok=True)
    img = bpy.data.images.new("noise", 4096, 4096, alpha=False)
    img.pixels.foreach_set(np.random.default_rng(0).random(4096 * 4096 * 4, dtype=np.float32))
    img.filepath_raw = IMAGE
    img.file_format = "PNG"
    img.save()


def image_scene():
    import bpy

    scene = common.cycles_scene((192, 192), samples=16)
    common.camera(scene, kind="ORTHO", ortho_scale=2.0)
    mat, tree, em = common.emission_material("textured")
    tex = tree.nodes.new("ShaderNodeTexImage")
    tex.image = bpy.data.images.load(IMAGE)
    tree.links.new(tex.outputs["Color"], em.inputs["Color"])
    common.plane(scene, mat, size=2.0)
    return scene


def slow_steps(stats, threshold=0.02):
    steps, previous_t, previous_text = [], stats.started, ""
    for t, text in stats.lines:
        if t - previous_t > threshold and "Sample" not in previous_text:
            steps.append(f"{previous_text.split('|')[-1].strip()} {t - previous_t:.3f}s")
        previous_t, previous_text = t, text
    return steps


def render_all(outdir):
    ensure_image()
    out = {}
    for kind in ("image", "sky"):
        for persistent in (False, True):
            for rep in range(2):  # the first render of a process also loads kernels
                scene = image_scene() if kind == "image" else common.lit_scene(192, 16)
                common.add_view_layer(scene, "EWA Texture Pass", samples=1)
                scene.render.use_persistent_data = persistent
                with common.StatsRecorder() as stats:
                    common.render(scene, os.path.join(outdir, f"{kind}_{int(persistent)}.exr"))
            out[f"{kind}, persistent {persistent}"] = dict(
                layers=[(round(x["sync"], 3), round(x["sampling"], 3)) for x in stats.layers()],
                slow=slow_steps(stats))
    common.emit(out)


def main():
    for ver in ("4.2", "5.0", "5.2"):
        vdir = f"/tmp/tpf/q8_sync/{ver}"
        os.makedirs(vdir, exist_ok=True)
        result, _, _ = common.run(ver, __file__, vdir)
        print(f"\n== bpy {ver}: per layer (sync s, sampling s) main / pass; sync steps > 20 ms")
        for key, r in result.items():
            print(f"  {key}: {r['layers']}; {r['slow']}")


if __name__ == "__main__":
    if "--render" in sys.argv:
        render_all(sys.argv[sys.argv.index("--render") + 1])
    else:
        main()
