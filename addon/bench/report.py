# SPDX-License-Identifier: GPL-3.0-or-later
"""docs/benchmarks.md from a run's results: tables, figures and conclusion sentences
computed from the numbers (nothing in the text is typed by hand), and the claims the
quick mode checks."""

import datetime
import math
import os

import numpy as np

from . import plots, scenes
from .measure import UNSCALED
from .methods import BASELINE, PRESET_ORDER, WEIGHT_SOURCES

BANDS = ("near-horizon", "middle", "near")
PRODUCTION, FAST, REFERENCE = "EWA Production", "EWA Fast", "EWA Reference"
#: The baseline in a sentence.
BASELINE_TEXT = "the Image Texture node with OSL shading"
#: Claims: Production at least this many times closer than the baseline.
CLAIM_FACTOR = 30.0
#: Why a test-2 ladder stopped, in words.
STOPPED = {"reached": "reached", "plateau": "converged below it", "too slow": "stopped: too slow",
           "ladder ends": "the last step"}
#: Stress counts that must all be zero.
STRESS_COUNTS = ("non_finite", "out_of_range", "magenta", "over_budget")


def sci(value):
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    return f"{value:.2e}"


def times(value):
    return "—" if value is None else f"{value:.3g}×" if value < 100 else f"{value:.0f}×"


def _table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(cell) for cell in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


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
    quality = results["quality"]
    threshold = results["config"]["quality_threshold_db"]
    for scene, found in results["accuracy"].items():
        name = f"bench-{scene}.png"
        ladders = quality[scene]["methods"] if scene in quality else None
        plots.error_time(os.path.join(images, name), scene, found["methods"], ladders, threshold)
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
    text = markdown(results, names)
    path = os.path.join(output, "benchmarks.md")
    with open(path + ".tmp", "w", encoding="utf-8") as handle:
        handle.write(text)
    os.replace(path + ".tmp", path)


# -- text -------------------------------------------------------------------------------

def markdown(results, names):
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
        "project's measurement protocol (BENCHMARK.md, tests 1–4). The sentences under "
        "*Conclusions* are computed from the tables. Absolute seconds belong to this "
        "machine; the ratios and errors are what carry over.\n",
        _machine(results),
        ("**Quick mode**: frames of a few thousand pixels, so the timings are dominated by "
         "what every render pays once; only the accuracy ordering is checked. The "
         "committed docs/benchmarks.md comes from `--full`.\n" if config["mode"] == "quick"
         else ""),
        "## Conclusions\n",
        _conclusions(results),
        _claims(results),
        _methods_section(results),
        _accuracy(results, names),
        _quality(results),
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


def _conclusions(results):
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
    lines += _quality_conclusions(results)
    lines += _weight_conclusions(results)
    lines += _temporal_conclusions(results)
    lines.append(_stress_conclusion(results))
    return "\n".join(lines) + "\n"


def _per_pixel(results, name, reach):
    """CPU microseconds per pixel to reach the threshold in a frame large enough for the
    fixed cost per render not to count: spp x (a camera ray's cost + the method's
    per-lookup cost), both from test 4. None when not reached or not costed."""
    cost = results["cost"]
    row = cost["methods"].get(name)
    if reach is None or row is None:
        return None
    ray = row["cpu"]["ray_ns"]
    return reach[0] * (ray + max(row["cpu"]["ns_per_lookup"], 0.0)) / 1e3


def _reach(ladder, key="reaches"):
    """(spp, seconds) at which every photo reached the threshold, or None."""
    reaches = ladder[key].values()
    if any(r is None for r in reaches):
        return None
    spp = max(r["spp"] for r in reaches)
    return spp, ladder["seconds"][ladder["spp"].index(spp)]


def _best(ladder):
    worst = [min(values) for values in zip(*ladder["psnr"].values())]
    k = int(np.argmax(worst))
    return worst[k], ladder["spp"][k]


def _quality_conclusions(results):
    lines = []
    config = results["config"]
    threshold, low = config["quality_threshold_db"], config["quality_low_db"]

    def reached(name, found):
        ladder = found["methods"][name]
        high, lower = _reach(ladder), _reach(ladder, "reaches_low")
        best, _ = _best(ladder)
        if high:
            per_pixel = _per_pixel(results, name, high)
            return (f"reaches {threshold:g} dB at {high[0]} spp in {high[1]:.2f} CPU s"
                    + ("" if per_pixel is None else f" ({per_pixel:.1f} µs per pixel without "
                                                    f"fixed costs)"))
        missed = (f"by {max(ladder['spp'])} spp (best {best:.1f} dB, "
                  f"{STOPPED[ladder['stopped']]})")
        if lower:
            return (f"reaches {low:g} dB at {lower[0]} spp in {lower[1]:.2f} CPU s but not "
                    f"{threshold:g} dB {missed}")
        return f"reaches neither {low:g} nor {threshold:g} dB {missed}"

    for scene, found in results["quality"].items():
        parts = [f"EWA Production {reached(PRODUCTION, found)}"]
        parts += [f"{name} {reached(name, found)}" for name in found["methods"]
                  if not name.startswith("EWA")]
        lines.append(f"- **{scene}**, test 2 (PSNR of the worst photograph against a "
                     f"{found['reference_spp']}-spp reference): " + "; ".join(parts) + ".")
    return lines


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
                     + f" on the zone plate than with test 2's policy (σ scaled by 1/√spp), "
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
        text += "; the NumPy stress (scripts/stress.py) was not run"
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
        rows.append([f"EWA {name}", f"the EWA shader with the shipped preset presets/"
                                    f"{name.lower()}.toml"])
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
                                       for b in BANDS])
        header = ["method"] + [f"{t}, {b}" for t in ("brick", "zone plate") if t in textures
                               for b in BANDS]
        out.append("NMSE by band\n\n" + _table(header, band_rows))
        out.append(f"![{scene}: run time against error]"
                   f"(images/{names[('error', scene)]})\n\n"
                   f"![{scene}: crops of the hardest region](images/{names[('crops', scene)]})\n")
    return "\n".join(out)


#: Where time to quality is measured as users render (both paths, every preset, every
#: built-in including Blender 5.2's texture cache, 128² and 512²): ``bench renders``.
RENDERS_NOTE = (
    "The measurement of record for time to quality is `python -m ewa_texture_filter bench "
    "renders` (`addon/bench/user_render.py`): the scenes converted through the public API "
    "with each preset on its own path, every built-in including Blender 5.2's texture "
    "cache, NMSE against 4096-spp references, at 128² and 512², and the lit scenes of test 5 "
    "([user-renders.md](user-renders.md), [user-renders-512.md](user-renders-512.md), "
    "[user-renders-lit.md](user-renders-lit.md)). The section below is this run's OSL-shader "
    "measurement in PSNR, kept for the shader's own sample policy.")


def _quality(results):
    config = results["config"]
    threshold = config["quality_threshold_db"]
    out = [f"## Test 2: time to quality\n\n{RENDERS_NOTE}\n\n"
           f"{config['quality_resolution']}² px with Cycles' default pixel filter "
           f"(Blackman–Harris, width 1.5); reference: the Image Texture node, Closest, "
           f"point-sampled, at the spp below (two halves with different seeds: their "
           f"difference measures the reference's own noise). Every method at "
           f"{', '.join(map(str, config['quality_spp']))} spp until all three photographs "
           f"reach {threshold:g} dB PSNR over the frame (edges and horizon left out as in "
           f"test 1; peak 1, linear values; the tables give the worst photograph), stop "
           f"improving (less than "
           f"0.25 dB per doubling from 8 spp: converged to a biased image) or the next render "
           f"would exceed {config['quality_max_seconds']:g} s. Time: the Blender process's CPU "
           f"seconds, median of {config['accuracy_repeats']} interleaved renders, each with "
           f"its fixed cost (scene sync, OSL optimisation), which weighs in a frame this "
           f"small; *µs per pixel without fixed costs* = spp × (a camera ray's cost + the "
           f"method's per-lookup cost), both from test 4's grazing frame: what the time per "
           f"pixel becomes in a frame large enough for the fixed cost not to count. "
           f"**The EWA presets render as the add-on resolves them** (`core.filter_spec`): "
           f"the kernel is the scene's pixel filter (Blackman–Harris 1.5 px), scaled per "
           f"sample by max(1/16, spp^(−1/3)) (math.md, \"Samples\"); Blender's methods run "
           f"unchanged.\n"]
    for scene, found in results["quality"].items():
        ladders = found["methods"]
        rows = []
        for name, ladder in ladders.items():
            cells = [name]
            for key in ("reaches", "reaches_low"):
                reach = _reach(ladder, key)
                base = _reach(ladders[BASELINE], key)
                cells.append(f"{reach[0]} spp, {reach[1]:.2f} s" if reach else "not reached")
                if key == "reaches":
                    per_pixel = _per_pixel(results, name, reach)
                    cells.append("—" if per_pixel is None else f"{per_pixel:.1f}")
                cells.append(times(reach[1] / base[1]) if reach and base else "—")
            best, best_spp = _best(ladder)
            first = min(values[0] for values in ladder["psnr"].values())
            rows.append(cells + [f"{first:.1f}", f"{best:.1f} ({best_spp} spp)",
                                 STOPPED[ladder["stopped"]]])
        low = config["quality_low_db"]
        out.append(f"### {scene}\n\nReference: {found['reference_spp']} spp, its own noise "
                   f"at {found['reference_noise_db']:.1f} dB PSNR; {found['covered_pixels']} "
                   f"pixels on the geometry.\n\n"
                   + _table(["method", f"to {threshold:g} dB (CPU s)", "CPU µs per pixel "
                             "without fixed costs", f"× {BASELINE}", f"to {low:g} dB (CPU s)",
                             f"× {BASELINE}", "PSNR at 1 spp", "best PSNR", "ladder"], rows))
    return "\n".join(out)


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
            f"The EWA presets scale their pixel σ by test 2's policy; *{UNSCALED}* keeps "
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
                   f"scripts/stress.py's {families} footprint families × {textures} textures × "
                   f"{sources} weight sources × {wraps} wrap modes, "
                   f"{numpy_counts['seconds']:.0f} s). Largest step outside the texture's "
                   f"range: {numpy_counts['largest_excursion']:.1e}.\n\n"
                   + _table(["footprint family", "lookups"] + names, rows)
                   + "".join(f"\n- error: {failure}" for failure in numpy_counts["failures"]))
    else:
        out.append("The NumPy stress (scripts/stress.py) was not part of this run.\n")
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
            "--quick -o out/bench  # CI: minutes, checks the claims\n```\n\n"
            "Seconds per phase of this run:\n\n" + _table(["phase", "s"], rows))
