# SPDX-License-Identifier: GPL-3.0-or-later
"""What the node group's fallback (Blender's Image Texture behind two Mix nodes, shown
where OSL does not run) costs a Cycles OSL render: the same converted scene rendered with
the groups as built and with the fallback bypassed, alternating, median of the rounds.

No document cites it or quotes its numbers: it checks that docs/addon.md's "EWA
Fallback" costs an OSL render at most 5 %. Rerun: ``.venv/bin/python studies/bench_fallback.py``.

    python studies/bench_fallback.py [--textures 4] [--samples 64] [--rounds 5]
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
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        materials = [{"image_path": write_png(os.path.join(folder, f"tex{k}.png"), k, (512, 512))}
                     for k in range(args.textures)]
        seconds = run_case("fallback_cost", {"materials": materials, "out": folder,
                                             "samples": args.samples, "rounds": args.rounds},
                           folder)
    print(f"| {args.textures} converted quads, {64 * args.textures} x 64, {args.samples} spp, "
          f"OSL | median render s ({args.rounds}) | min | max |")
    print("|---|---|---|---|")
    for label, times in seconds.items():
        print(f"| {label} | {statistics.median(times):.3f} | {min(times):.3f} | {max(times):.3f} |")
    ratio = statistics.median(seconds["with fallback"]) / statistics.median(seconds["bypassed"])
    print(f"\nwith the fallback / bypassed: {ratio:.3f} (target: at most 1.05)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
