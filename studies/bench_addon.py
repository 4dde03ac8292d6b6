# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on's own costs, as issue 4 states them.

Cited by README.md's table of studies; no document quotes its numbers (it checks
issue 4's targets, and exits 1 when the unchanged bake's is missed). Rerun:
``.venv/bin/python studies/bench_addon.py``.


1. render time of a scene without EWA nodes with the add-on registered and not
   (the render_pre handler must cost nothing measurable), median of 3 renders each,
   twice over in alternation to show the noise;
2. a first bake of a scene's textures, a second unchanged bake (target: at most 5 %
   of the first), and a bake after one image changed (re-bakes exactly that one).

    python studies/bench_addon.py [--textures 4] [--size 2048] [--samples 256]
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
    parser.add_argument("--samples", type=int, default=256, help="samples of the overhead renders")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        textures = [write_png(os.path.join(folder, f"tex{k}.png"), k, (args.size, args.size))
                    for k in range(args.textures)]
        materials = [{"image_path": path} for path in textures]
        print(f"| scene without EWA nodes, {args.textures} quads, {args.samples} spp "
              "| median render s (3) | min | max |")
        print("|---|---|---|---|")
        handler_us = float("nan")
        for registered in (False, True, False, True):
            result = run_case("overhead", {"materials": materials, "out": folder,
                                           "register": registered, "samples": args.samples},
                              folder)
            label = "add-on registered" if registered else "add-on not registered"
            seconds = result["seconds"]
            print(f"| {label} | {statistics.median(seconds):.3f} | {min(seconds):.3f} "
                  f"| {max(seconds):.3f} |")
            handler_us = result.get("handler_us", handler_us)
        print(f"\nThe render_pre handler alone, in that scene: {handler_us:.1f} us per render.")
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
