# SPDX-License-Identifier: GPL-3.0-or-later
"""What one OSL texture() call costs in Cycles: N fetches per lookup, timed.

Produced the cost of one ``texture()`` call in docs/shader.md, "Cost: BENCHMARK test 4"
(64 fetches per lookup against one, closest and bilinear). Rerun:
``python studies/bench_fetch.py``.

A shader reads N texel centres of the brick atlas around the lookup (zero
derivatives, closest or bilinear) on the grazing plane; the slope of render time
over N is the cost of one call, the number every shader design here is judged by.

    python studies/bench_fetch.py [--resolution 512] [--spp 4] [--repeats 3]
"""

import argparse
import os
import statistics
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                "tests", "blender"))
import jobs  # noqa: E402
from scenes import PLANE, SCENES, linear_exr  # noqa: E402

from ewa_texture_filter.core import osl_atlas, synthetic  # noqa: E402

LOOP = """
shader ewa_texture(string atlas = "", int width = 1, int height = 1,
                   point uv = point(u, v, 0), output color Color = 0)
{{
    float x = uv[0] - floor(uv[0]), y = 1.0 - (uv[1] - floor(uv[1]));
    color sum = 0;
    for (int k = 0; k < {n}; ++k) {{
        float s = (2 + floor(x * (width - 8)) + (k % 8) + 0.5) / {aw};
        float t = (2 + floor(y * (height - 8)) + (k / 8) + 0.5) / {ah};
        sum += (color)texture(atlas, s, t, 0, 0, 0, 0, "interp", "{interp}");
    }}
    Color = sum / {n};
}}
"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--resolution", type=int, default=512)
    parser.add_argument("--spp", type=int, default=4)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as work:
        atlas = os.path.join(work, "brick-mip.exr")
        osl_atlas.bake_mip(linear_exr(work, "brick"), atlas, "repeat", dtype="float")
        layout = osl_atlas.atlas_layout(512, 512)
        aw, ah = layout.width, layout.height
        lookups = None
        rows = []
        for interp in ("closest", "linear"):
            times = {}
            for n in (1, 16, 64):
                path = os.path.join(work, f"loop-{interp}-{n}.osl")
                with open(path, "w", encoding="utf-8") as handle:
                    handle.write(LOOP.format(n=n, aw=aw, ah=ah, interp=interp))
                job = {"resolution": args.resolution, "camera": SCENES["grazing"], "plane": PLANE,
                       "samples": args.spp, "outputs": ["Color"] * args.repeats,
                       "material": {"kind": "ewa"}, "shader_file": path,
                       "shader": {"atlas": atlas, "width": 512, "height": 512}}
                times[n] = statistics.median(jobs.run(job, os.path.join(work, f"{interp}{n}")))
                print(f"{interp} x {n}: {times[n]:.3f} s", file=sys.stderr)
            if lookups is None:
                camera = SCENES["grazing"]
                view = synthetic.plane_view((args.resolution, args.resolution), (512, 512),
                                            camera=camera["location"],
                                            pitch_deg=camera["rotation_deg"][0])
                lookups = int(view.covered.sum()) * args.spp
            per_call = (times[64] - times[1]) / (63 * lookups) * 1e9
            rows.append((interp, times, per_call))
    print(f"Grazing plane, {args.resolution}^2 x {args.spp} spp ({lookups} lookups), "
          f"median of {args.repeats}\n")
    print("| interpolation | 1 fetch s | 16 fetches s | 64 fetches s | ns per call |")
    print("|---|---|---|---|---|")
    for interp, times, per_call in rows:
        print(f"| {interp} | {times[1]:.3f} | {times[16]:.3f} | {times[64]:.3f} | {per_call:.0f} |")


if __name__ == "__main__":
    main()
