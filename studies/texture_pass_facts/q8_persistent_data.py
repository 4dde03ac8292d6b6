# SPDX-License-Identifier: GPL-3.0-or-later
"""Is render.use_persistent_data (which saves the second layer's re-sync, q8_layer_sync.py)
safe for a texture-pass layer whose AOVs and passes differ from the main layer's?

One render per process (a crash is reported, not fatal): a plane writing AOVs tex =
(0.2, 0.4, 0.6) and other = (0.9, 0.9, 0.9), its Principled emission the View Layer attribute
ewa_texture_pass (0.25 in 'main', 0.75 in 'pass') or, in the 'no attribute' cases, constant;
layer 'main' declares the AOVs listed in the case, layer 'pass' (1 spp) declares 'tex' (and,
where said, a Diffuse Color pass the main layer lacks).

    .venv/bin/python studies/texture_pass_facts/q8_persistent_data.py
"""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

CASES = {  # name: (main layer's AOVs, pass layer adds Diffuse Color, material has the attribute)
    "main none": ([], False, True),
    "main tex": (["tex"], False, True),
    "main other,tex": (["other", "tex"], False, True),
    "main tex,other": (["tex", "other"], False, True),
    "main tex; pass adds DiffCol": (["tex"], True, True),
    "no attribute, main none": ([], False, False),
    "no attribute, main other,tex": (["other", "tex"], False, False),
}


def build_case(persistent, name):
    main_aovs, pass_diffcol, with_attribute = CASES[name]
    scene = common.cycles_scene((16, 16), samples=2)
    scene.render.use_persistent_data = persistent
    scene.render.use_compositing = False
    common.set_output(scene, "OPEN_EXR_MULTILAYER")
    common.camera(scene, kind="ORTHO")
    mat, tree, bsdf = common.principled("probe", (0.5, 0.5, 0.5, 1))
    common.aov_output(tree, "tex").inputs["Color"].default_value = (0.2, 0.4, 0.6, 1)
    common.aov_output(tree, "other").inputs["Color"].default_value = (0.9, 0.9, 0.9, 1)
    bsdf.inputs["Emission Strength"].default_value = 1.0
    if with_attribute:
        attr = common.view_layer_attribute(tree, "ewa_texture_pass")
        tree.links.new(attr.outputs["Color"], bsdf.inputs["Emission Color"])
    else:
        bsdf.inputs["Emission Color"].default_value = (0.25, 0.25, 0.25, 1)
    common.plane(scene, mat, size=8.0)
    main = scene.view_layers[0]
    main.name = "main"
    main["ewa_texture_pass"] = 0.25
    for aov in main_aovs:
        common.add_aov(main, aov, "COLOR")
    layer = common.add_view_layer(scene, "pass", samples=1)
    layer["ewa_texture_pass"] = 0.75
    common.add_aov(layer, "tex", "COLOR")
    layer.use_pass_diffuse_color = pass_diffcol
    return scene


def render_case(path, persistent, name, sequence):
    """sequence 'fresh': one render; 'after_render': a render of the same scene first (a second
    F12 in one session); 'after_other_file': a render of another file first (read_homefile
    between, as a test suite or a file switch does); 'after_other_file_not_persistent': the
    same with that first render not persistent."""
    import bpy

    if sequence in ("after_other_file", "after_other_file_not_persistent"):
        build_case(persistent and sequence == "after_other_file", "main tex,other")
        bpy.ops.render.render()
    scene = build_case(persistent, name)
    if sequence == "after_render":
        bpy.ops.render.render()
    common.render(scene, path)
    common.emit({})


def main():
    import subprocess

    for ver in common.PYTHONS:
        vdir = f"/tmp/tpf/q8_persistent/{ver}"
        os.makedirs(vdir, exist_ok=True)
        print(f"\n== bpy {ver}: pass layer's AOV tex (expected 0.2 0.4 0.6 1), Diffuse Color, Combined mean")
        for persistent, sequence in ((False, "fresh"), (True, "fresh"), (True, "after_render"),
                                     (True, "after_other_file"), (False, "after_other_file"),
                                     (True, "after_other_file_not_persistent")):
            for i, name in enumerate(CASES):
                path = os.path.join(vdir, f"case{i}_{int(persistent)}_{sequence}.exr")
                if os.path.exists(path):
                    os.remove(path)
                done = subprocess.run([common.PYTHONS[ver], __file__, "--render", path, str(int(persistent)),
                                       name, sequence], capture_output=True, text=True)
                label = f"persistent {persistent}, {sequence}, {name}"
                if done.returncode != 0 or not os.path.exists(path):
                    print(f"  {label}: CRASH (exit {done.returncode}) "
                          f"{(done.stderr.strip().splitlines() or [''])[-1][:120]}")
                    continue
                img = common.read_exr(path)
                tex = img["pass.tex"][8, 8]
                diff = img.get("pass.DiffCol", img.get("pass.Diffuse Color"))
                cells = [f"tex {' '.join(f'{v:.2f}' for v in tex)}",
                         f"main.tex {' '.join(f'{v:.2f}' for v in img['main.tex'][8, 8])}" if "main.tex" in img else "",
                         f"pass DiffCol {diff[8, 8, :3].round(2).tolist()}" if diff is not None else "",
                         f"Combined main/pass {img['main.Combined'][..., 0].mean():.3f}/{img['pass.Combined'][..., 0].mean():.3f}"]
                print(f"  {label}: " + "; ".join(c for c in cells if c))


if __name__ == "__main__":
    if "--render" in sys.argv:
        i = sys.argv.index("--render")
        render_case(sys.argv[i + 1], sys.argv[i + 2] == "1", sys.argv[i + 3], sys.argv[i + 4])
    else:
        main()
