# SPDX-License-Identifier: GPL-3.0-or-later
"""docs/benchmarks.md from a run's results: tables, figures and conclusion sentences
computed from the numbers (nothing in the text is typed by hand), and the claims the
quick mode checks."""

import datetime
import json
import os

import numpy as np

from . import plots, scenes
from .measure import UNSCALED
from .methods import BASELINE, PRESET_ORDER, WEIGHT_SOURCES
from .renders_report import ratio_text, restored, seconds_text
from .tables import sci, table
PRODUCTION, FAST, REFERENCE = "EWA Production", "EWA Fast", "EWA Reference"
#: The baseline in a sentence.
BASELINE_TEXT = "the Image Texture node with OSL shading"
#: Claims: Production at least this many times closer than the baseline.
CLAIM_FACTOR = 30.0
#: Stress counts that must all be zero.
STRESS_COUNTS = ("non_finite", "out_of_range", "magenta", "over_budget")


def times(value):
    return "—" if value is None else f"{value:.3g}×" if value < 100 else f"{value:.0f}×"


def _table(header, rows):
    return table(header, rows) + "\n"


def _nmse(results, scene, method, texture, band="all"):
    return results["accuracy"][scene]["methods"][method]["textures"][texture]["bands"][band]


# -- claims -----------------------------------------------------------------------------

def broken_claims(results):
    """The claims that do not hold, as sentences (empty when all hold).

    On each claim scene and every texture: EWA Production's NMSE is at least
    CLAIM_FACTOR times below the baseline's, and Reference <= Production <= Fast; every
    stress count is zero.
    """
    broken = []
    for scene in _claim_scenes(results):
        for texture in _textures(results, scene):
            production = _nmse(results, scene, PRODUCTION, texture)
            baseline = _nmse(results, scene, BASELINE, texture)
            fast = _nmse(results, scene, FAST, texture)
            reference = _nmse(results, scene, REFERENCE, texture)
            if not production * CLAIM_FACTOR < baseline:
                broken.append(f"{scene}/{texture}: Production NMSE {production:.2e} is not "
                              f"{CLAIM_FACTOR:g}x below {BASELINE}'s {baseline:.2e}")
            if not reference <= production <= fast:
                broken.append(f"{scene}/{texture}: NMSE Reference {reference:.2e}, Production "
                              f"{production:.2e}, Fast {fast:.2e} are not in that order")
    for case, counts in results["stress"]["shader"]["cases"].items():
        for count in STRESS_COUNTS:
            if counts[count]:
                broken.append(f"shader stress {case}: {counts[count]} pixels {count}")
    numpy_counts = results["stress"]["numpy"]
    if numpy_counts:
        for name, value in numpy_counts["counts"].items():
            if value:
                broken.append(f"NumPy stress: {value} footprints {name}")
    return broken


def _claim_scenes(results):
    return [s for s in results["config"]["claim_scenes"] if s in results["accuracy"]]


def _textures(results, scene):
    first = next(iter(results["accuracy"][scene]["methods"].values()))
    return list(first["textures"])


# -- figures ----------------------------------------------------------------------------

def figures(results, images, work):
    """Write every figure; returns {what: file name}."""
    names = {}
    for scene, found in results["accuracy"].items():
        name = f"bench-{scene}.png"
        plots.error_time(os.path.join(images, name), scene, found["methods"])
        names[("error", scene)] = name
        crop = found["crop"]
        arrays = np.load(os.path.join(work, crop["file"]))
        panels = {}
        for key in arrays.files:
            method, texture = key.split("|")
            panels.setdefault(method, {})[texture] = arrays[key]
        textures = list(next(iter(panels.values())))
        name = f"bench-crops-{scene}.png"
        plots.crops(os.path.join(images, name), panels, textures,
                    f"{scene}: the {crop['size']} x {crop['size']} pixels where "
                    f"{BASELINE} errs most (top-left row {crop['row']}, column {crop['col']})")
        names[("crops", scene)] = name
    name = "bench-flicker.png"
    temporal = results["temporal"]["methods"]
    plots.flicker(os.path.join(images, name), temporal, list(next(iter(temporal.values()))))
    names["flicker"] = name
    return names


def write(results, output, work):
    """Write ``output``/benchmarks.md and its figures in ``output``/images."""
    images = os.path.join(output, "images")
    os.makedirs(images, exist_ok=True)
    names = figures(results, images, work)
    text = markdown(results, names, load_renders(output))
    path = os.path.join(output, "benchmarks.md")
    with open(path + ".tmp", "w", encoding="utf-8") as handle:
        handle.write(text)
    os.replace(path + ".tmp", path)


# -- text -------------------------------------------------------------------------------

def markdown(results, names, renders=()):
    config = results["config"]
    command = ("python -m ewa_texture_filter bench --full -o docs/" if config["mode"] == "full"
               else "python -m ewa_texture_filter bench --quick")
    parts = [
        "<!-- SPDX-License-Identifier: GPL-3.0-or-later -->\n",
        f"<!-- Generated by `{command}`: edit addon/bench/, not this file. -->\n",
        "# Benchmarks\n",
        f"Every number and figure here comes from one run of `{command}` "
        f"({results['seconds'] / 60:.0f} min, {datetime.date.today().isoformat()}), all methods "
        "side by side on the same scenes in one process tree, following the "
        "project's measurement protocol (BENCHMARK.md, tests 1, 3 and 4; test 2 is "
        "summarised from the `bench renders` runs beside this file). The sentences under "
        "*Conclusions* are computed from the tables. Absolute seconds belong to this "
        "machine; the ratios and errors are what carry over.\n",
        _machine(results),
        ("**Quick mode**: frames of a few thousand pixels, so the timings are dominated by "
         "what every render pays once; only the accuracy ordering is checked. The "
         "committed docs/benchmarks.md comes from `--full`.\n" if config["mode"] == "quick"
         else ""),
        "## Conclusions\n",
        _conclusions(results, renders),
        _claims(results),
        _methods_section(results),
        _accuracy(results, names),
        _test2(renders),
        _weights(results),
        _cost(results),
        _temporal(results, names),
        _stress(results),
        _phases(results),
    ]
    return "\n".join(parts)


def _machine(results):
    m = results["machine"]
    load = " / ".join("—" if v is None else f"{v:.1f}"
                      for v in (m["load_average_start"], m.get("load_average_end")))
    return ("## Machine\n\n" + _table(
        ["CPU", "cores", "system", "bpy (Cycles)", "Python", "NumPy", "load average, start / end"],
        [[m["cpu"], m["cores"], m["system"], m.get("bpy") or "—", m["python"], m["numpy"],
          load]])
        + "\nThe load average counts other processes sharing the cores: with it above the "
          "core count, every render is slower by about that factor, so compare ratios.\n")


def _weight_cost(results, name):
    """Test 4's ratio of a weight source (analytic weights are Production's)."""
    return _cost_ratio(results, PRODUCTION if name.endswith("analytic") else name)


def _cost_ratio(results, method):
    row = results["cost"]["methods"].get(method)
    return None if row is None else row["ratio"]


def _conclusions(results, renders):
    lines = []
    accuracy = results["accuracy"]
    for scene, found in accuracy.items():
        textures = _textures(results, scene)
        for method in (PRODUCTION, FAST):
            ratios = [_nmse(results, scene, BASELINE, t) / _nmse(results, scene, method, t)
                      for t in textures]
            cost = _cost_ratio(results, method)
            lines.append(
                f"- **{scene}**: {method} is {min(ratios):.0f}–{max(ratios):.0f}× closer to the "
                f"exact integral than {BASELINE_TEXT} (NMSE over the frame, "
                f"{len(textures)} textures; brick {sci(_nmse(results, scene, method, 'brick'))} "
                f"against {sci(_nmse(results, scene, BASELINE, 'brick'))})"
                + (f", at {cost:.0f}× its per-lookup cost (test 4)." if cost else "."))
    production_cost = _cost_ratio(results, PRODUCTION)
    fast_cost = _cost_ratio(results, FAST)
    if production_cost is not None:
        verdict = "is met" if production_cost <= 4.0 else "is **not** met"
        lines.append(
            f"- Cost: the target \"at most 4× the per-lookup cost of {BASELINE_TEXT}\" "
            f"{verdict}: Production costs {production_cost:.0f}×, Fast {fast_cost:.0f}× "
            f"(grazing plane, test 4). The cost is the count of OSL `texture()` calls per "
            f"lookup (docs/shader.md, \"Cost\").")
    lines += _test2_conclusions(renders)
    lines += _weight_conclusions(results)
    lines += _temporal_conclusions(results)
    lines.append(_stress_conclusion(results))
    return "\n".join(lines) + "\n"


def _weight_conclusions(results):
    weights = results["weights"]
    if not weights:
        return []
    worst = max(v["vs_analytic"] for rows in weights.values()
                for name, row in rows.items() if not name.endswith("analytic")
                for v in row.values())
    costs = {name: _weight_cost(results, name) for name in next(iter(weights.values()))}
    analytic = _cost_ratio(results, PRODUCTION)
    maps = [c / analytic for n, c in costs.items() if "map" in n and c is not None]
    table = costs.get("EWA weights: table in shader")
    text = (f"- Test 3: every weight source gives Production's frame within NMSE {worst:.1e} "
            f"of analytic weights")
    if maps and table is not None:
        text += (f"; the table compiled into the shader costs {table / analytic:.2f}× analytic "
                 f"weights, weight maps read with `texture()` {min(maps):.1f}–{max(maps):.1f}× "
                 f"(on a CPU shading language a fetch costs more than the arithmetic it "
                 f"replaces)")
    return [text + "."]


def _temporal_conclusions(results):
    rows = results["temporal"]["methods"]
    lines = []
    for texture in ("zone plate", "brick"):
        if texture not in rows[PRODUCTION]:
            continue
        ours = rows[PRODUCTION][texture]["flicker"]
        theirs = rows[BASELINE][texture]["flicker"]
        best_builtin = min((row[texture]["flicker"], name) for name, row in rows.items()
                           if not name.startswith("EWA"))
        lines.append(f"- Animation ({results['temporal']['frames']}-frame dolly, {texture}): "
                     f"EWA Production flickers "
                     + (f"{theirs / ours:.2f}× less" if theirs >= ours
                        else f"{ours / theirs:.2f}× more")
                     + f" than {BASELINE_TEXT} "
                     f"(RMS change of the error per frame {ours:.2e} against "
                     f"{theirs:.2e}); the steadiest built-in method is {best_builtin[1]} "
                     f"({best_builtin[0]:.2e}).")
    unscaled = rows.get(UNSCALED)
    if unscaled and "zone plate" in unscaled:
        ratio = rows[PRODUCTION]["zone plate"]["flicker"] / unscaled["zone plate"]["flicker"]
        whole = np.mean([v["nmse"] for v in unscaled.values()])
        scaled = np.mean([v["nmse"] for v in rows[PRODUCTION].values()])
        lines.append(f"- At {results['temporal']['spp']} spp, EWA Production with the whole "
                     f"pixel σ per sample (blurring twice) flickers "
                     + (f"{ratio:.2f}× less" if ratio >= 1 else f"{1 / ratio:.2f}× more")
                     + " on the zone plate than with the OSL path's sample policy (σ scaled "
                     "per sample, math.md §4 \"Samples\"), "
                     f"at a mean NMSE of {sci(whole)} against {sci(scaled)}"
                     + (": at few samples the pixel filter's noise weighs more than the extra "
                        "blur." if ratio >= 1 and whole <= scaled else "."))
    return lines


def _stress_conclusion(results):
    shader = results["stress"]["shader"]["cases"]
    total = sum(counts[c] for counts in shader.values() for c in STRESS_COUNTS)
    text = (f"- Stress: {len(shader)} shader stress scenes give {total} non-finite, "
            f"out-of-range, magenta or over-budget pixels")
    numpy_counts = results["stress"]["numpy"]
    if numpy_counts:
        text += (f"; {numpy_counts['footprints']:,} random footprints through the NumPy path "
                 f"give {sum(numpy_counts['counts'].values())} bad results")
    else:
        text += "; the NumPy stress (`bench.numpy_stress`) was not run"
    return text + "."


def _claims(results):
    broken = broken_claims(results)
    scenes_text = ", ".join(_claim_scenes(results))
    lines = ["## Claims checked by every run (CI runs `bench --quick`)\n",
             f"On {scenes_text}, for every texture: EWA Production's NMSE is at least "
             f"{CLAIM_FACTOR:g}× below that of {BASELINE_TEXT}, and EWA Reference ≤ "
             f"Production ≤ Fast; every stress count below is zero. The command exits "
             f"non-zero when one of these fails. Timings are reported, never checked.\n",
             "**All hold in this run.**\n" if not broken else
             "**Broken in this run:**\n\n" + "\n".join(f"- {b}" for b in broken) + "\n"]
    return "\n".join(lines)


def _methods_section(results):
    rows = [
        ["Image Texture, Closest / Linear / Cubic, SVM", "Blender's Image Texture node, SVM "
         "shading: no mip-maps, 1 / 4 / 16 texels (Cubic is a B-spline)"],
        [BASELINE, "the same node with the OSL shading system: a file image goes through "
         "OpenImageIO's anisotropic mip-map filter (the baseline of every ratio)"],
        ["OSL texture() defaults", "an OSL script calling `texture()` with default options "
         "(periodic wrap only): OpenImageIO's filter on Cycles' differentials"],
    ]
    for name in PRESET_ORDER:
        rows.append([f"EWA {name}", f"the OSL script with the shipped preset presets/"
                                    f"{name.lower()}.toml (its OSL fields; the node path, "
                                    f"Fast's and Production's default, is test 2's)"])
    rows.append(["EWA weights: …", "Production's settings with each weight source "
                 f"({', '.join(WEIGHT_SOURCES)}), test 3"])
    scene_rows = [[name, info["about"]] for name, info in scenes.SCENES.items()]
    return ("## Methods, scenes, textures\n\n" + _table(["method", "what"], rows) + "\n"
            + _table(["scene", "what"], scene_rows)
            + "\nTextures: scikit-image's brick, grass and gravel photographs (512², sRGB "
              "decoded to linear), tiled, and a synthetic zone plate 0.5 + 0.5 cos(π r² / 512) "
              "whose frequency reaches the Nyquist limit at the texture's edges. The three "
              "photographs are the three channels of one texture: every method is linear per "
              "channel with a footprint that depends on geometry only, so one render filters "
              "them as three would. Cycles CPU, emission shader, no bounces, no denoising, "
              "fixed seed.\n")


def _accuracy(results, names):
    config = results["config"]
    res = config["accuracy_resolution"]
    out = [f"## Test 1: filter accuracy\n\n"
           f"{res}² px, 1 spp, Cycles' Gaussian pixel filter of width 0.01 (rays through the "
           f"pixel centres); the EWA shader's own Gaussian pixel (σ = 0.5 px); the reference "
           f"is the exact integral of the point-sampled texture over a Gaussian pixel of "
           f"σ = 0.5 px (Cycles' Gaussian filter of width 2) on the analytic scene "
           f"(`core.exact`), whose footprints equal the rendered ones (docs/shader.md). "
           f"Pixels on geometric edges and within 4 px of the horizon line are left out. "
           f"Bands: 4–{4 + round(16 * res / 256)}, {4 + round(16 * res / 256)}–"
           f"{4 + round(56 * res / 256)} and over {4 + round(56 * res / 256)} px beyond the "
           f"horizon line (the tunnel's far rim; the close-up has no horizon: rows from the "
           f"top). Render time: the Blender process's CPU seconds (test 4 says why), median of "
           f"{config['accuracy_repeats']} renders of the photographs' texture at 1 spp, each "
           f"with its fixed cost.\n"]
    for scene, found in results["accuracy"].items():
        textures = _textures(results, scene)
        rows = []
        for name, row in found["methods"].items():
            values = row["textures"]
            rows.append([name] + [sci(values[t]["bands"]["all"]) for t in textures]
                        + [f"{np.mean([values[t]['psnr'] for t in textures]):.1f}",
                           f"{np.mean([values[t]['ssim'] for t in textures]):.4f}",
                           f"{row['seconds']:.2f}"])
        out.append(f"### {scene}: {scenes.SCENES[scene]['about']}\n\n"
                   f"NMSE against the exact integral over the frame ({found['pixels']} px), "
                   f"mean PSNR and SSIM over the textures\n\n"
                   + _table(["method"] + textures + ["PSNR dB", "SSIM", "render CPU s"], rows))
        band_rows = []
        for name, row in found["methods"].items():
            band_rows.append([name] + [sci(row["textures"][t]["bands"][b])
                                       for t in ("brick", "zone plate") if t in textures
                                       for b in scenes.BAND_NAMES])
        header = ["method"] + [f"{t}, {b}" for t in ("brick", "zone plate") if t in textures
                               for b in scenes.BAND_NAMES]
        out.append("NMSE by band\n\n" + _table(header, band_rows))
        out.append(f"![{scene}: run time against error]"
                   f"(images/{names[('error', scene)]})\n\n"
                   f"![{scene}: crops of the hardest region](images/{names[('crops', scene)]})\n")
    return "\n".join(out)


#: The ``bench renders`` runs whose test 2 this report summarises: their JSON beside the
#: report (docs/), and the page each wrote.
RENDERS_RUNS = (("user-renders.json", "user-renders.md"),
                ("user-renders-512.json", "user-renders-512.md"),
                ("user-renders-192.json", "user-renders-192.md"))
#: The preset test 2 judges and the thresholds it times.
TEST2_PRESET, TEST2_THRESHOLDS = "EWA Production", ("1e-03", "1e-04")


def load_renders(folder):
    """[(page, report)] of the ``bench renders`` runs in ``folder`` that measured test 2."""
    runs = []
    for name, page in RENDERS_RUNS:
        path = os.path.join(folder, name)
        if os.path.isfile(path):
            with open(path, encoding="utf-8") as handle:
                found = restored(json.load(handle))
            if found.get("test2"):
                runs.append((page, found))
    return runs


def _test2_cells(case, threshold):
    """The best built-in's time (and name), the preset's, its ratio, at a threshold."""
    summary = case["summary"]
    best = summary["best_built_in"][threshold]
    reached = summary["time_to"][TEST2_PRESET][threshold]
    best_text = (f"{best['seconds']:.3f} ({best['method']})" if best["seconds"] is not None
                 else "none reaches it")
    return [best_text, seconds_text(reached),
            ratio_text(summary["ratio_to_best"][TEST2_PRESET][threshold], reached)]


def _test2_reference_text(renders):
    """What the runs' test-2 reference is (runs before ``--reference``: point-sampled)."""
    texts = {"closest": "a point-sampled (SVM Closest) reference", "linear": "a reference "
             "of the node's own look (SVM Linear: what the converted Linear node converges to)"}
    kinds = sorted({found["config"].get("reference", "closest") for _, found in renders})
    return " or ".join(texts[kind] for kind in kinds) or texts["closest"]


def _test2(renders):
    out = ["## Test 2: time to quality\n\n"
           "Measured as a user renders by `python -m ewa_texture_filter bench renders` "
           "(`addon/bench/renders_command.py`), the one benchmark of renders: each scene converted "
           "and baked through the public API with each preset on its own path, Cycles' default "
           "pixel filter (Blackman–Harris 1.5) and jittered samples, against every built-in "
           "(SVM Closest, Linear, Cubic, the node with OSL, Blender 5.2's texture cache with "
           "auto-generated mipmaps), NMSE against " + _test2_reference_text(renders)
           + " of many samples. This "
           "section is generated from the runs' JSON files beside it; their pages hold every "
           "ladder, the other presets and the lit scenes of test 5 "
           "([user-renders-lit.md](user-renders-lit.md)). Seconds: time until the NMSE "
           "reaches the threshold (interpolated between spp; ≤: reached at 1 spp already, "
           "whose time bounds it); × is the preset's time over the best built-in's.\n"]
    if not renders:
        out.append("Not in this folder: `bench renders --json <folder>/user-renders.json` "
                   "writes the run this section reads.\n")
        return "\n".join(out)
    for page, found in renders:
        config = found["config"]
        rows = []
        for key, case in found["test2"].items():
            first = case["results"][TEST2_PRESET]["spp"][1][False]["nmse"]
            svm = case["results"]["SVM Linear"]["spp"][1][False]["nmse"]
            rows.append([key.replace("/", ", ")]
                        + [cell for threshold in TEST2_THRESHOLDS
                           for cell in _test2_cells(case, threshold)]
                        + [sci(first), sci(svm)])
        header = ["scene, texture"]
        for threshold in TEST2_THRESHOLDS:
            number = f"{float(threshold):.0e}"
            header += [f"best built-in to {number} (s)", f"{TEST2_PRESET} to {number} (s)", "×"]
        header += [f"{TEST2_PRESET} 1 spp NMSE", "SVM Linear 1 spp NMSE"]
        machine = found.get("machine", {})
        out.append(f"### {config['res']}², {', '.join(map(str, config['spp']))} spp "
                   f"([{page}]({page}))\n\n"
                   f"Reference {config['ref_spp']} spp; median of {config['repeats']} renders "
                   f"per point; bpy {found.get('bpy', '?')}"
                   f", load average {machine.get('load_average_start', float('nan')):.1f} at "
                   f"the start of that run.\n\n" + _table(header, rows))
    return "\n".join(out)


def _test2_conclusions(renders):
    lines = []
    for _, found in renders:
        ratios = {threshold: [] for threshold in TEST2_THRESHOLDS}
        alone = {threshold: 0 for threshold in TEST2_THRESHOLDS}
        for case in found["test2"].values():
            summary = case["summary"]
            for threshold in TEST2_THRESHOLDS:
                ratio = summary["ratio_to_best"][TEST2_PRESET][threshold]["ratio"]
                if ratio is not None:
                    ratios[threshold].append(ratio)
                elif summary["time_to"][TEST2_PRESET][threshold]["seconds"] is not None:
                    alone[threshold] += 1
        cases = len(found["test2"])
        parts = []
        for threshold in TEST2_THRESHOLDS:
            found_ratios = ratios[threshold]
            if found_ratios:
                spread = (f"{min(found_ratios):.2f}" if len(found_ratios) == 1
                          else f"{min(found_ratios):.2f}–{max(found_ratios):.2f}")
                text = (f"NMSE {float(threshold):.0e}: {TEST2_PRESET} at "
                        f"{spread}× the best built-in's "
                        f"time where a built-in reaches it ({len(found_ratios)} of {cases} "
                        f"cases), reached by it alone in {alone[threshold]} more")
            else:
                text = (f"NMSE {float(threshold):.0e}: no built-in reaches it, {TEST2_PRESET} "
                        f"does in {alone[threshold]} of {cases} cases")
            parts.append(text)
        lines.append(f"- Test 2, {found['config']['res']}² as a user renders "
                     "(`bench renders`): " + "; ".join(parts) + ".")
    return lines


def _weights(results):
    out = ["## Test 3: weight-source fidelity\n\n"
           "Production's settings with each weight source, test 1's frame; NMSE against the "
           "frame with analytic weights (the paper reports 7.08e-4 for its weight map) and "
           "against the exact integral; cost from test 4.\n"]
    for scene, rows in results["weights"].items():
        textures = list(next(iter(rows.values())))
        table = []
        for name, row in rows.items():
            table.append([name] + [sci(row[t]["vs_analytic"]) for t in textures]
                         + [sci(row["brick"]["vs_exact"]), times(_weight_cost(results, name))])
        out.append(f"### {scene}\n\n" + _table(
            ["weights"] + [f"vs analytic, {t}" for t in textures]
            + ["vs exact, brick", f"cost × {BASELINE}"], table))
    return "\n".join(out)


def _cost(results):
    cost = results["cost"]

    def number(value, digits=1):
        return "—" if value is None else f"{value:.{digits}f}"

    rows = []
    for name, row in cost["methods"].items():
        cpu, wall = row["cpu"], row["wall"]
        resolved = cpu["ns_per_lookup"] > cpu["ns_noise"]
        rows.append([name, f"{cpu['seconds_1spp']:.3f}", f"{cpu['seconds']:.3f} ({row['spp']})",
                     f"{cpu['fixed_seconds']:.2f}",
                     f"{cpu['ns_per_lookup']:.0f} ± {cpu['ns_noise']:.0f}",
                     f"{wall['ns_per_lookup']:.0f}",
                     "—" if name.startswith("constant colour") else
                     times(row["ratio"]) if resolved else "below the noise",
                     number(row["texels_mean"]), number(row["texels_p99"]),
                     number(row["fetches_mean"]), number(row["fetches_p99"])])
    return (f"## Test 4: cost\n\nGrazing plane, photographs' texture, {cost['resolution']}² px "
            f"({cost['pixels']} px on the plane), median of {cost['repeats']} interleaved renders "
            f"at 1 spp and at N spp. Per-lookup cost = the render time's slope over lookups "
            f"between the two, less the slope of the constant-colour shader on the same shading "
            f"system (the rays' own cost, which OSL shading raises); "
            f"the slope leaves out what a render pays once whatever its samples (scene sync, "
            f"the OSL shader's optimisation), shown as *fixed*. Times are the Blender "
            f"process's CPU seconds (both cores: about twice the wall-clock time of an idle "
            f"machine), which other processes sharing the cores do not inflate; the ratios "
            f"come from them, and the wall-clock cost per lookup is shown beside. ± is how "
            f"far the repeats scatter, per lookup: a cost below it is not resolved (the SVM "
            f"lookups cost less than the noise of a camera ray's). Texels and "
            f"`texture()` fetches per lookup: the EWA shader's debug outputs at 1 spp (mean, "
            f"99th percentile); Blender's SVM methods by design (OpenImageIO's filter cannot "
            f"be instrumented from a shader).\n\n"
            + _table(["method", "CPU s, 1 spp", "CPU s, N spp (N)", "fixed CPU s",
                      "CPU ns per lookup", "wall ns per lookup", f"× {BASELINE}",
                      "texels mean", "texels p99", "fetches mean", "fetches p99"], rows))


def _temporal(results, names):
    temporal = results["temporal"]
    textures = list(next(iter(temporal["methods"].values())))
    rows = []
    for name, row in temporal["methods"].items():
        rows.append([name] + [sci(row[t]["flicker"]) for t in textures]
                    + [sci(np.mean([row[t]["nmse"] for t in textures]))])
    return (f"## Temporal stability\n\nThe grazing plane's camera dollies "
            f"{temporal['distance']:g} units forward over {temporal['frames']} frames, "
            f"{temporal['resolution']}² px × {temporal['spp']} spp, Cycles' Gaussian pixel "
            f"filter of width 2 (σ = 0.5 px, the exact reference's), the same seed every frame. "
            f"The EWA presets scale their pixel σ per sample (math.md §4, \"Samples\"); "
            f"*{UNSCALED}* keeps "
            f"the whole σ = 0.5 px per sample (the pixel filter and the texture filter then "
            f"blur twice). Flicker = RMS, over "
            f"{temporal['pixels']} px and the frame pairs, of the change of the error from "
            f"one frame to the next, (I[t+1] − I[t]) − (R[t+1] − R[t]) with R the exact "
            f"integral of each frame: what the true picture does not do, which artists see "
            f"as shimmer. Lower is steadier.\n\n"
            + _table(["method"] + [f"flicker, {t}" for t in textures] + ["mean NMSE"], rows)
            + f"\n![flicker per method](images/{names['flicker']})\n")


def _stress(results):
    stress = results["stress"]
    out = ["## Numerical stress\n"]
    numpy_counts = stress["numpy"]
    if numpy_counts:
        names = list(numpy_counts["counts"])
        rows = [[family, f"{numpy_counts['per_family']:,}"] + [counts[n] for n in names]
                for family, counts in numpy_counts["families"].items()]
        rows.append(["**total**", f"{numpy_counts['footprints']:,}"]
                    + [numpy_counts["counts"][n] for n in names])
        families, textures, sources, wraps = numpy_counts["combinations"]
        out.append(f"{numpy_counts['footprints']:,} random footprints through the NumPy path "
                   f"(`footprint.plan` and `reference.mirror_filter`, the shader's mirror; "
                   f"`bench.numpy_stress`'s {families} footprint families × {textures} "
                   f"textures × {sources} weight sources × {wraps} wrap modes, "
                   f"{numpy_counts['seconds']:.0f} s). Largest step outside the texture's "
                   f"range: {numpy_counts['largest_excursion']:.1e}.\n\n"
                   + _table(["footprint family", "lookups"] + names, rows)
                   + "".join(f"\n- error: {failure}" for failure in numpy_counts["failures"]))
    else:
        out.append("The NumPy stress (`bench.numpy_stress`) was not part of this run.\n")
    shader = stress["shader"]
    rows = [[case] + [counts["pixels"]] + [counts[c] for c in STRESS_COUNTS]
            for case, counts in shader["cases"].items()]
    out.append(f"The shader's stress scenes (tests/test_shader.py), {shader['resolution']}² px, "
               f"Production settings, a texture whose every texel is well above black: pixels "
               f"that are not finite, outside the texture's range, magenta (Cycles' error "
               f"colour), or weighted more texels than the budget ({shader['budget']}).\n\n"
               + _table(["case", "pixels", "non-finite", "out of range", "magenta",
                         "over budget"], rows))
    return "\n".join(out)


def _phases(results):
    rows = [[name, f"{seconds:.0f}"] for name, seconds in results["phases"].items()]
    return ("## Reproduce\n\n```sh\npython -m ewa_texture_filter bench --full -o docs/   "
            "# this file and docs/images/bench-*.png\npython -m ewa_texture_filter bench "
            "--quick -o out/bench  # CI: minutes, checks the claims\n"
            "# test 2 first (the --full report reads its JSON), e.g. the 128² run:\n"
            "python -m ewa_texture_filter bench renders --res 128 --repeats 3 --no-lit \\\n"
            "    --json docs/user-renders.json --markdown docs/user-renders.md "
            "--plots docs/images\n```\n\n"
            "Seconds per phase of this run:\n\n" + _table(["phase", "s"], rows))
