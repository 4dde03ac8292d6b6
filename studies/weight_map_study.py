# SPDX-License-Identifier: GPL-3.0-or-later
"""Reproduce the 2017 weight-map paper: how far does a baked weight map move the image?

Produced docs/weight-maps.md, the whole document. Rerun:
``python studies/weight_map_study.py --write docs/weight-maps.md``.

The paper (Romanyuk & Dudnyk) reads Gaussian weights from a precomputed map instead of
computing them and reports NMSE 7.08e-4 between the two images. This study measures
the same quantity for every layout this project bakes (2d, quarter, 1d indexed by r
and by r^2), sizes 16..1024, nearest and linear lookup, on real textures (brick,
grass, gravel) under the exact per-pixel footprints of two analytic plane scenes, so
the default weight source is chosen from numbers rather than taken on trust.

NMSE = sum((I - R)^2) / sum(R^2) over covered pixels, R filtered with analytic
weights (``weights=None``), I with the map; the filter is ``reference.mirror_filter``
(the shader's arithmetic). The mirror filter treats channels independently, so the
three textures are stacked as the channels of one pyramid: one filter call per
source and scene gives the three per-texture images at a third of the cost.

Run: ``python studies/weight_map_study.py`` (Markdown on stdout, progress on stderr);
``--write docs/weight-maps.md`` writes the document; ``--quick`` is a smoke run.
"""

import argparse
import os
import platform
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ewa_texture_filter.core import (box_pyramid, constants, kernels, reference, synthetic,
                                     weightmap)
from ewa_texture_filter.core.metrics import nmse

# the real textures live with the tests (pytest imports them the same way)
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from footprints import real_textures  # noqa: E402

SIZES = (16, 32, 64, 128, 256, 512, 1024)
QUICK_SIZES = (16, 256)
PAPER_SIZES = (64, 256)
QUICK_PAPER_SIZES = (256,)
#: (layout, indexing) of every weight source; labels as in the tables.
SOURCES = {"2d": ("2d", None), "quarter": ("quarter", None),
           "1d r": ("1d", "r"), "1d r2": ("1d", "r2")}
LOOKUPS = ("nearest", "linear")
DEFAULT_SOURCE = ("1d r2", "linear", constants.DEFAULT_TABLE_SIZE)
PAPER_NMSE = 7.08e-4
TARGET_NMSE = 1e-7
IMAGE_SIZE = (128, 128)
TEXTURE_SIZE = (512, 512)
SCENES = {
    "grazing": {},
    "rotated": {"pitch_deg": 70.0, "yaw_deg": 35.0, "roll_deg": 20.0},
}
COMMAND = "python studies/weight_map_study.py --write docs/weight-maps.md"


def bake_size(label, size):
    """Texels per axis to bake: a quarter map of N/2 holds the quadrant of a 2d map of N."""
    return size // 2 if label == "quarter" else size


def bake(kernel, label, size):
    layout, indexing = SOURCES[label]
    return weightmap.bake(kernel, layout, bake_size(label, size), indexing)


@dataclass
class Study:
    """Results for one kernel: NMSE (scenes x textures) and seconds (per scene) by source."""

    kernel: kernels.Kernel
    sizes: tuple
    nmse: dict  #: (label, lookup, size) -> array (scenes, textures)
    seconds: dict  #: (label, lookup, size) or "analytic" -> array (scenes,)

    def worst(self, label, lookup, size):
        return float(self.nmse[label, lookup, size].max())

    def time_ratio(self, label, lookup, size):
        """NumPy time of the map source over analytic, mean over scenes."""
        return float(np.mean(self.seconds[label, lookup, size] / self.seconds["analytic"]))


def filter_timed(pyramid, view, kernel, weights, interp):
    start = time.perf_counter()
    image = reference.mirror_filter(pyramid, view.t0[view.covered], view.J[view.covered],
                                    kernel, weights=weights, interp=interp)
    return image, time.perf_counter() - start


def run(kernel, sizes, pyramid, views):
    nmse_by, seconds_by = {}, {}
    for s, (scene, view) in enumerate(views.items()):
        print(f"{kernel.name}: {scene} ({int(view.covered.sum())} px)", file=sys.stderr, flush=True)
        ref, elapsed = filter_timed(pyramid, view, kernel, None, "linear")
        seconds_by.setdefault("analytic", np.zeros(len(views)))[s] = elapsed
        for label in SOURCES:
            for size in sizes:
                table = bake(kernel, label, size)
                for lookup in LOOKUPS:
                    image, elapsed = filter_timed(pyramid, view, kernel, table, lookup)
                    key = (label, lookup, size)
                    nmse_by.setdefault(key, np.zeros((len(views), ref.shape[1])))[s] = [
                        nmse(image[:, c], ref[:, c]) for c in range(ref.shape[1])]  # per texture
                    seconds_by.setdefault(key, np.zeros(len(views)))[s] = elapsed
    return Study(kernel, tuple(sizes), nmse_by, seconds_by)


def table(header, rows):
    align = ["---" if not cell[0].isdigit() else "---:" for cell in header]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(align) + "|"]
    lines += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def nmse_table(study):
    rows = [[label, lookup] + [f"{study.worst(label, lookup, n):.2e}" for n in study.sizes]
            for label in SOURCES for lookup in LOOKUPS]
    return table(["source", "lookup"] + [str(n) for n in study.sizes], rows)


def memory_table(kernel, sizes):
    rows = [[label] + [str(bake(kernel, label, n).nbytes) for n in sizes] for label in SOURCES]
    return table(["source"] + [str(n) for n in sizes], rows)


def breakdown_table(study, names, scenes):
    label, lookup, size = DEFAULT_SOURCE
    picks = [(label, lookup, size), ("2d", "linear", size)]
    header = ["texture", "scene"] + [f"{p[0]} {p[2]} {p[1]}" for p in picks]
    rows = [[name, scene] + [f"{study.nmse[p][s, t]:.2e}" for p in picks]
            for t, name in enumerate(names) for s, scene in enumerate(scenes)]
    return table(header, rows)


def timing_table(study):
    rows = [[label, lookup] + [f"{study.time_ratio(label, lookup, n):.2f}" for n in study.sizes]
            for label in SOURCES for lookup in LOOKUPS]
    return table(["source", "lookup"] + [str(n) for n in study.sizes], rows)


def smallest_reaching(study, label, lookup="linear"):
    return next((n for n in study.sizes if study.worst(label, lookup, n) <= TARGET_NMSE), None)


def conclusions(gauss, paper):
    """Sentences whose every number is read from the results."""
    label, lookup, size = DEFAULT_SOURCE
    lines = []
    for source in SOURCES:
        n = smallest_reaching(gauss, source)
        if n is None:
            best = gauss.worst(source, "linear", gauss.sizes[-1])
            lines.append(f"- **{source}**, linear: does not reach NMSE <= {TARGET_NMSE:.0e} up to "
                         f"{gauss.sizes[-1]} (worst case {best:.2e} at {gauss.sizes[-1]}).")
        else:
            nbytes = bake(gauss.kernel, source, n).nbytes
            lines.append(f"- **{source}**, linear: NMSE <= {TARGET_NMSE:.0e} from size **{n}** on "
                         f"({nbytes} bytes; worst case {gauss.worst(source, 'linear', n):.2e}).")
    out = ["Smallest size at which each layout with linear lookup keeps the worst-case "
           f"NMSE (Gaussian kernel, all textures and scenes) at or below {TARGET_NMSE:.0e}:", "",
           *lines, ""]

    d = gauss.nmse[label, lookup, size]
    d_worst = float(d.max())
    two_d = gauss.worst("2d", "linear", size)
    out.append(f"The default source ({label}, {size} entries, {lookup}) has a worst-case NMSE of "
               f"**{d_worst:.2e}** (per texture and scene {d.min():.2e} .. {d_worst:.2e}), "
               f"{PAPER_NMSE / d_worst:.1e} times below the paper's {PAPER_NMSE:.2e}; "
               f"the 2d map of the same size with linear lookup reaches {two_d:.2e} "
               f"({PAPER_NMSE / two_d:.1e} times below the paper) at "
               f"{bake(gauss.kernel, '2d', size).nbytes // bake(gauss.kernel, label, size).nbytes} "
               "times the memory.")
    nearest_factor = {s: gauss.worst(s, "nearest", size) / gauss.worst(s, "linear", size)
                      for s in SOURCES}
    out.append(f"At size {size} nearest lookup is worse than linear by a factor of "
               + ", ".join(f"{f:.0f} ({s})" for s, f in nearest_factor.items()) + ".")
    worst_key = max(gauss.nmse, key=lambda k: gauss.nmse[k].max())
    worst = gauss.worst(*worst_key)
    verdict = (f"every source tested stays below the paper's {PAPER_NMSE:.2e}, by a factor of "
               f"{PAPER_NMSE / worst:.0f} or more" if worst < PAPER_NMSE
               else f"not every source tested stays below the paper's {PAPER_NMSE:.2e}")
    out.append(f"The worst of all tested Gaussian sources ({worst_key[0]}, {worst_key[2]}, "
               f"{worst_key[1]}) reaches {worst:.2e}: {verdict}.")
    rel = max(float(np.max(np.abs(gauss.nmse["quarter", lk, n] - gauss.nmse["2d", lk, n])
                           / gauss.nmse["2d", lk, n])) for lk in LOOKUPS for n in gauss.sizes)
    out.append(f"A quarter map of N/2 and a 2d map of N give the same image: their NMSE differ by at "
               f"most {rel:.1e} (relative) over all sizes, lookups, textures and scenes.")
    out.append(f"For the paper's approximation kernel the default layout ({label}, {size}, "
               f"{lookup}) reaches {paper.worst(label, lookup, size):.2e}, the 2d map "
               f"{paper.worst('2d', 'linear', size):.2e}.")
    ratios = [gauss.time_ratio(s, lk, n) for s in SOURCES for lk in LOOKUPS for n in gauss.sizes]
    out.append(f"NumPy timing (not shader cost): the default source takes "
               f"{gauss.time_ratio(label, lookup, size):.2f} x the analytic filter's time; all map "
               f"sources lie within {min(ratios):.2f} .. {max(ratios):.2f} x. Span set-up and gathers "
               "dominate the reference filter's time, so these ratios say little about a shader; "
               "the Cycles measurement decides that.")
    return "\n".join(out)


def report(gauss, paper, names, views, run_seconds, for_doc):
    scenes = list(views)
    coverage = ", ".join(
        f"**{s}** `plane_view({IMAGE_SIZE}, {TEXTURE_SIZE}"
        + "".join(f", {k}={v:g}" for k, v in SCENES[s].items())
        + f")` ({int(v.covered.sum())} of {v.covered.size} pixels covered, "
        f"{100 * v.covered.mean():.0f} %)" for s, v in views.items())
    sizes_note = ("Columns are sizes N. The quarter map in column N is baked at N/2 x N/2: "
                  "its texel centres are the positive quadrant's centres of the 2d map of N, "
                  "so it is the same map at a quarter of the memory.")
    parts = [
        f"Textures: {', '.join(names)} (512 x 512, linear); scenes: {coverage}; "
        f"NMSE worst case over the {len(names) * len(scenes)} texture-scene pairs.", "",
        f"### Gaussian kernel (`kernels.gaussian()`, sigma {gauss.kernel.params['sigma_px']} px, "
        f"cut off at {gauss.kernel.params['cutoff']} sigma): worst-case NMSE", "",
        sizes_note, "", nmse_table(gauss), "",
        "### Paper approximation kernel (`kernels.paper()`, (1 - r^2)^8): worst-case NMSE", "",
        nmse_table(paper), "",
    ]
    parts += [f"### Per texture and scene (Gaussian, size {DEFAULT_SOURCE[2]}, linear)", "",
              breakdown_table(gauss, names, scenes), ""]
    parts += ["### Memory (bytes, float32)", "", memory_table(gauss.kernel, gauss.sizes), "",
              "### NumPy timing of `reference.mirror_filter` (not shader cost)", "",
              f"Time with the map over time with analytic weights, mean over the {len(scenes)} scenes; "
              "analytic: " + ", ".join(f"{s} {t:.2f} s" for s, t in zip(scenes, gauss.seconds["analytic"]))
              + f" for {len(names)} textures at once. Shader cost is measured in Cycles, not here.", "",
              timing_table(gauss), "",
              "### Conclusions", "", conclusions(gauss, paper), ""]
    body = "\n".join(parts)
    if not for_doc:
        return body
    machine = (f"{os.cpu_count()} cores, Python {platform.python_version()}, NumPy {np.__version__}; "
               f"the study took {run_seconds:.0f} s")
    label, lookup, size = DEFAULT_SOURCE
    default = (f"{SOURCES[label][0]} map, {SOURCES[label][1]} indexing, {size} entries, {lookup} "
               f"lookup** ({bake(gauss.kernel, label, size).nbytes} bytes); its measured worst-case "
               f"NMSE is **{gauss.worst(label, lookup, size):.2e}**")
    return DOC.format(command=COMMAND, machine=machine, nodes=node_list(), paper=PAPER_NMSE,
                      size=size, body=body, default=default)


def node_list():
    lines = []
    for label in SOURCES:
        layout, indexing = SOURCES[label]
        n = bake_size(label, DEFAULT_SOURCE[2])
        lines.append(f"- `{label}` at {n}: {weightmap.describe_nodes(layout, indexing, n)}")
    return "\n".join(lines)


DOC = """<!-- SPDX-License-Identifier: GPL-3.0-or-later -->
# Weight maps: how much does a baked kernel change the image?

*Generated by `studies/weight_map_study.py`; do not edit by hand. Regenerate with
`{command}` ({machine}).*

## What a weight map is

The EWA filter weights every texel inside a pixel's footprint ellipse by the pixel
model's kernel. Romanyuk and Dudnyk (2017) precompute that kernel into a texture, the
**weight map**, and read the weight instead of evaluating the Gaussian per texel. A
texel's offset from the footprint centre is mapped through the inverse of the
footprint Jacobian (not the paper's division by |U||V|, which is exact only for
orthogonal derivative vectors) into normalised kernel coordinates (x, y), where the
footprint ellipse is the unit disc, and the map is read there. The map is a function
table, so any kernel costs the same lookup.

## Layouts and indexings

- **2d**: N x N texels over [-1, 1]^2, read at (x, y); holds any kernel.
- **quarter**: N x N texels over [0, 1]^2, read at (|x|, |y|); kernels even in both
  axes. Its texel centres are the positive quadrant's centres of a 2N x 2N 2d map, so
  it is that map at a quarter of the memory.
- **1d**: N entries for radial kernels. `r` indexing reads at r = sqrt(x^2 + y^2) with
  nodes at texel centres, as the other layouts; `r2` indexing reads at r^2 with nodes
  at both ends of [0, 1]: it needs no square root and keeps the kernel's peak at
  r = 0 and its edge at r = 1 exactly (Heckbert's EWA table and pbrt's do the same).

Node placement (`weightmap.describe_nodes`), for the maps equivalent to a 2d map of {size}:

{nodes}

Every lookup clamps to the outer nodes and interpolates linearly or takes the nearest
node, as a bilinear or closest `texture()` fetch does; outside |x|, |y| <= 1 (and, for
1d maps, outside the unit disc) the weight is 0.

## Method

Each image is filtered with `reference.mirror_filter` (the shader's arithmetic)
twice: with analytic weights (`weights=None`), giving R, and with a weight map,
giving I. NMSE = sum((I - R)^2) / sum(R^2) over covered pixels, per texture and scene;
the tables show the worst case. The paper reports {paper:.2e} for the same comparison
(weight-map image against computed-weight image) in its own setting.

{body}
The default weight source is the **{default}.
"""


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--write", metavar="PATH", help="write the Markdown document to PATH")
    parser.add_argument("--quick", action="store_true",
                        help=f"smoke run: sizes {QUICK_SIZES}, paper kernel at {QUICK_PAPER_SIZES}")
    args = parser.parse_args()
    if args.quick and args.write:
        parser.error("--quick is a smoke run; the document is written from the full study only")

    start = time.perf_counter()
    textures = real_textures()
    names = list(textures)
    stacked = np.concatenate([textures[n] for n in names], axis=2).astype(np.float32)
    pyramid = reference.Pyramid(box_pyramid.build_levels(stacked))
    views = {name: synthetic.plane_view(IMAGE_SIZE, TEXTURE_SIZE, **angles)
             for name, angles in SCENES.items()}
    gauss = run(kernels.gaussian(), QUICK_SIZES if args.quick else SIZES, pyramid, views)
    paper = run(kernels.paper(), QUICK_PAPER_SIZES if args.quick else PAPER_SIZES, pyramid, views)
    run_seconds = time.perf_counter() - start

    print(report(gauss, paper, names, views, run_seconds, for_doc=False))
    print(f"\n(run time {run_seconds:.0f} s)")
    if args.write:
        Path(args.write).write_text(report(gauss, paper, names, views, run_seconds, for_doc=True))
        print(f"wrote {args.write}", file=sys.stderr)


if __name__ == "__main__":
    main()
