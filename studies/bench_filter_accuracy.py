# SPDX-License-Identifier: GPL-3.0-or-later
"""BENCHMARK.md test 1 (filter accuracy) rendered by Cycles, every method side by side.

Produced docs/shader.md's tables in "Accuracy: BENCHMARK test 1" and the Fast table of
"Fast and Production" (the OSL script's accuracy; the ``bench`` command's test 1,
docs/benchmarks.md, is the one CI runs). Rerun:
``python studies/bench_filter_accuracy.py --resolution 256 --reference-spp 1024``
(``--setting Fast`` for the Fast table).

For each scene and real texture: the EWA shader (1 spp, rays through pixel centres),
the Image Texture node (Linear, SVM), the Image Texture node with OSL shading (OIIO's
filter), OSL ``texture()`` with default options, and a supersampled Cycles reference
(Image Texture Closest, Gaussian pixel filter of width 2, ``--reference-spp``) — all
compared per band with the exact Gaussian-pixel integral of the same analytic scene
(``core.exact`` on ``core.synthetic`` footprints, which match the rendered ones; the
Cycles reference's own error shows how far sampling noise reaches).

    python studies/bench_filter_accuracy.py [--resolution 256] [--reference-spp 1024]
"""

import argparse
import os
import sys
import tempfile

import numpy as np

from ewa_texture_filter.core import exact, osl_atlas
from ewa_texture_filter.core.metrics import nmse

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "tests", "blender"))
import jobs  # noqa: E402
from scenes import SCENES, SETTINGS, TEXTURES, interior, linear_exr, scene_view  # noqa: E402

def render(job, folder):
    seconds = jobs.run(job, folder)
    return jobs.image(folder, job["outputs"][0])[:, :, 0].astype(np.float64), seconds[0]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=256)
    parser.add_argument("--reference-spp", type=int, default=1024)
    parser.add_argument("--scenes", default=",".join(SCENES))
    parser.add_argument("--textures", default=",".join(TEXTURES))
    parser.add_argument("--setting", default="Production", choices=sorted(SETTINGS),
                        help="the EWA shader's setting")
    args = parser.parse_args()
    res = args.resolution
    rows = []
    with tempfile.TemporaryDirectory() as work:
        for texture in args.textures.split(","):
            source = linear_exr(work, texture)
            atlas = os.path.join(work, f"{texture}-mip.exr")
            osl_atlas.bake_mip(source, atlas, "repeat", dtype="float")
            levels, meta = osl_atlas.read_mip(atlas)
            for scene in args.scenes.split(","):
                view, bands, geometry = scene_view(scene, res, (meta["width"], meta["height"]))
                mask = interior(view.covered)
                truth = np.zeros((res, res))
                truth[mask] = exact.exact_filter(levels[0].astype(np.float64), view.t0[mask],
                                                 view.J[mask])[:, 0]
                base = dict(geometry, resolution=res)
                methods = {
                    f"EWA {args.setting}": dict(base, material={"kind": "ewa"}, outputs=["Color"],
                                              shader=dict(SETTINGS[args.setting],
                                                          atlas=atlas, width=meta["width"],
                                                          height=meta["height"])),
                    "Image Texture, Linear, SVM": dict(
                        base, material={"kind": "image", "image": source,
                                        "interpolation": "Linear"}, outputs=["Color"]),
                    "Image Texture, OSL shading": dict(
                        base, material={"kind": "image", "image": source,
                                        "interpolation": "Linear", "osl": True},
                        outputs=["Color"]),
                    "OSL texture() defaults": dict(
                        base, material={"kind": "osl_texture", "image": source},
                        outputs=["Color"]),
                    f"Cycles reference ({args.reference_spp} spp)": dict(
                        base, material={"kind": "image", "image": source,
                                        "interpolation": "Closest"}, outputs=["Color"],
                        samples=args.reference_spp, filter_width=2.0),
                }
                for name, job in methods.items():
                    image, seconds = render(job, os.path.join(work, f"{texture}-{scene}-{len(rows)}"))
                    errors = {band: nmse(image, truth, m & mask) for band, m in bands.items()}
                    rows.append((scene, texture, name, errors, seconds))
                    print(f"{scene} {texture} {name}: {errors} {seconds:.2f} s", file=sys.stderr)
    bands = ["near-horizon", "middle", "near"]
    print("Bands: pixels 4-20, 20-60 and over 60 beyond the horizon line (the plane's far "
          "edge; the tunnel's far rim, by distance from its centre).\n")
    print(f"NMSE against the exact Gaussian-pixel integral, {res}^2, interior pixels per band\n")
    print("| scene | texture | method | " + " | ".join(bands) + " | render s |")
    print("|---|---|---|" + "---|" * (len(bands) + 1))
    for scene, texture, name, errors, seconds in rows:
        cells = " | ".join(f"{errors[b]:.2e}" for b in bands)
        print(f"| {scene} | {texture} | {name} | {cells} | {seconds:.2f} |")


if __name__ == "__main__":
    main()
