# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's own costs, as issue 4 states them:

1. render time of a scene without EWA nodes with the add-on registered and not
   (the render_pre handler must cost nothing measurable), median of 3 renders each;
2. a first bake of a scene's textures, a second unchanged bake (target: at most 5 %
   of the first), and a bake after one image changed (re-bakes exactly that one).

    python scripts/bench_addon.py [--textures 4] [--size 2048]
"""

import argparse
import os
import statistics
import sys
import tempfile

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests"))
from test_addon import run_case, write_png  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--textures", type=int, default=4)
    parser.add_argument("--size", type=int, default=2048, help="texture side in pixels")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        textures = [write_png(os.path.join(folder, f"tex{k}.png"), k, (args.size, args.size))
                    for k in range(args.textures)]
        materials = [{"image_path": path} for path in textures]
        print("| scene without EWA nodes, 4 quads, 1 spp | median render s (3) |")
        print("|---|---|")
        for registered in (False, True):
            result = run_case("overhead", {"materials": materials, "out": folder,
                                           "register": registered}, folder)
            label = "add-on registered" if registered else "add-on not registered"
            print(f"| {label} | {statistics.median(result['seconds']):.3f} |")
        replacement = write_png(os.path.join(folder, "replacement.png"), 99, (args.size, args.size))
        result = run_case("bake_twice", {"materials": materials, "replacement": replacement},
                          folder)
        first, second, third = result["timings"]
        print()
        print(f"| bake of {args.textures} textures of {args.size}^2 | s | x first | baked | cached |")
        print("|---|---|---|---|---|")
        for label, seconds, report in zip(("first", "second, unchanged", "after one image changed"),
                                           result["timings"], result["reports"]):
            print(f"| {label} | {seconds:.3f} | {seconds / first:.3f} | {len(report['baked'])} "
                  f"| {len(report['cached'])} |")
        if second > 0.05 * first:
            print(f"second bake took {second / first:.1%} of the first (target: at most 5 %)")
            return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
