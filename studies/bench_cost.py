# SPDX-License-Identifier: GPL-3.0-or-later
"""BENCHMARK.md test 4 (cost): per-lookup cost and fetches per lookup, side by side.

Produced docs/shader.md's table in "Cost: BENCHMARK test 4" (the OSL script's cost; the
``bench`` command's test 4, docs/benchmarks.md, is the one CI runs). Rerun:
``python studies/bench_cost.py --weight-sources``.

Renders the grazing plane at ``--resolution`` x ``--spp`` with a constant-colour
shader (the baseline), the Image Texture node (SVM and OSL shading), and the EWA
shader at several quality settings; each render time is Cycles' own (bpy's
render call, not process start-up), the median of ``--repeats``. Per-lookup cost =
(time - constant time) / shading points. Fetches per lookup come from the shader's
``fetches`` output rendered at 1 spp.

    python studies/bench_cost.py [--resolution 512] [--spp 4] [--repeats 3] [--weight-sources]
"""

import argparse
import os
import statistics
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from bench_filter_accuracy import jobs  # noqa: E402
import scenes  # noqa: E402
from scenes import PLANE, SCENES, interior, linear_exr  # noqa: E402

from ewa_texture_filter.core import kernels, osl_atlas, synthetic, weightmap  # noqa: E402

#: Weight maps read with texture() (name: layout, indexing, size, shader layout code).
WEIGHT_MAPS = {
    "1d map r^2 (256)": ("1d", "r2", 256, 0),
    "1d map r (256)": ("1d", "r", 256, 1),
    "2d map (256)": ("2d", None, 256, 2),
    "quarter map (128)": ("quarter", None, 128, 3),
}
SETTINGS = {
    "EWA Production": scenes.SETTINGS["Production"],
    "EWA Production, pairs only": {"fold": 1},
    "EWA Fast": scenes.SETTINGS["Fast"],
}


def render_time(job, folder, repeats):
    return jobs.run(dict(job, outputs=job["outputs"] * repeats), folder)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--spp", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--weight-sources", action="store_true",
                        help="also time every weight source at the default settings")
    args = parser.parse_args()
    camera = SCENES["grazing"]
    pitch, roll, yaw = camera["rotation_deg"]
    with tempfile.TemporaryDirectory() as work:
        source = linear_exr(work, "brick")
        atlas = os.path.join(work, "brick-mip.exr")
        osl_atlas.bake_mip(source, atlas, "repeat", dtype="float")
        view = synthetic.plane_view((args.resolution, args.resolution), (512, 512),
                                    camera=camera["location"], pitch_deg=pitch, yaw_deg=yaw,
                                    roll_deg=roll)
        lookups = int(view.covered.sum()) * args.spp
        base = {"resolution": args.resolution, "camera": camera, "samples": args.spp,
                "plane": PLANE, "outputs": ["Color"]}
        methods = {
            "constant colour": dict(base, material={"kind": "constant"}),
            "Image Texture, Linear, SVM": dict(base, material={
                "kind": "image", "image": source, "interpolation": "Linear"}),
            "Image Texture, OSL shading": dict(base, material={
                "kind": "image", "image": source, "interpolation": "Linear", "osl": True}),
        }
        shader = {"atlas": atlas, "width": 512, "height": 512}
        for name, extra in SETTINGS.items():
            methods[name] = dict(base, material={"kind": "ewa"}, shader=dict(shader, **extra))
        if args.weight_sources:
            for name, (layout, indexing, size, code) in WEIGHT_MAPS.items():
                path = os.path.join(work, f"weights-{code}.exr")
                weightmap.save(weightmap.bake(kernels.gaussian(), layout, size, indexing=indexing),
                               path)
                methods[f"EWA default, weights: {name}"] = dict(
                    base, material={"kind": "ewa"}, shader=dict(
                        shader, weight_source=2, weight_map=path, weight_layout=code,
                        weight_map_size=size))
            methods["EWA default, weights: table in shader"] = dict(
                base, material={"kind": "ewa"}, shader=dict(shader, weight_source=1))
        times = {}
        for index, (name, job) in enumerate(methods.items()):
            times[name] = statistics.median(render_time(job, os.path.join(work, str(index)),
                                                        args.repeats))
            print(f"{name}: {times[name]:.3f} s", file=sys.stderr)
        fetch_stats = {}
        for index, (name, extra) in enumerate(SETTINGS.items()):
            job = dict(base, samples=1, filter_width=0.01, material={"kind": "ewa"},
                       shader=dict(shader, **extra), outputs=["fetches", "texels"])
            folder = os.path.join(work, f"f{index}")
            render_time(job, folder, 1)
            mask = interior(view.covered)
            fetched = jobs.image(folder, "fetches")[:, :, 0][mask]
            texels = jobs.image(folder, "texels")[:, :, 0][mask]
            fetch_stats[name] = (fetched.mean(), np.percentile(fetched, 99), texels.mean())
    constant = times["constant colour"]
    builtin = times["Image Texture, OSL shading"] - constant
    print(f"Grazing plane, brick 512^2 tiled 8x, {args.resolution}^2 x {args.spp} spp "
          f"({lookups} lookups), Cycles CPU on {os.cpu_count()} cores, median of {args.repeats}\n")
    print("| method | render s | ns per lookup | x OSL Image Texture | fetches mean | p99 | texels mean |")
    print("|---|---|---|---|---|---|---|")
    for name, seconds in times.items():
        per = (seconds - constant) / lookups * 1e9
        ratio = (seconds - constant) / builtin if name != "constant colour" else float("nan")
        stats = fetch_stats.get(name)
        cells = " | ".join(f"{v:.1f}" for v in stats) if stats else "— | — | —"
        print(f"| {name} | {seconds:.3f} | {per:.0f} | {ratio:.2f} | {cells} |")


if __name__ == "__main__":
    main()
