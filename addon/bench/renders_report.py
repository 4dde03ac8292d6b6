# SPDX-License-Identifier: GPL-3.0-or-later
"""What ``bench renders`` writes from its numbers: the JSON (``jsonable``, read back by
``restored``), the tables it prints as it measures (and again from ``--from-json``), and the
page ``--markdown`` writes (how it was measured, every table, each followed by its plot,
and the acceptance checks against BENCHMARK's targets)."""

import argparse
import io
import os
import shlex

from .config import PIXEL_FILTER, PLATEAU_SPP, THRESHOLDS
from .metrics import DENOISE_KEY, denoise_settings_of, result_of
from .progress import progress
from .scenes import BAND_NAMES, SVM_LINEAR, TEXTURE_CACHE, USER_BUILT_INS, user_methods
from .tables import table

#: BENCHMARK's targets: the plateau (preset NMSE over SVM Linear's at PLATEAU_SPP)
PLATEAU_TARGET = 1.2
#: the grazing brick plane at 1 spp; the lit scene's render time over SVM Linear's at 64 spp
ONE_SPP_TARGET, LIT_SPP, LIT_TIME_TARGET = 5e-5, 64, 1.25
#: issue 16: the lit scene's band means within this of the reference's, at these spp
BIAS_TARGET, BIAS_SPP = 0.005, (64, 256)
#: how the JSON names the denoiser keys of the results, back to the tables' booleans
DENOISE_JSON = {f"denoiser {text}": denoise for denoise, text in DENOISE_KEY.items()}


# -- the JSON ---------------------------------------------------------------------------

def jsonable(value):
    """Results with their spp and denoiser keys as strings, for JSON."""
    if isinstance(value, dict):
        return {(f"denoiser {DENOISE_KEY[key]}" if isinstance(key, bool) else str(key)):
                jsonable(item) for key, item in value.items()}
    return value


def restored(value):
    """The report as the tables read it: the inverse of `jsonable`, spp keys as numbers and
    denoiser keys as booleans again."""
    if isinstance(value, dict):
        return {DENOISE_JSON.get(key, int(key) if key.isdigit() else key): restored(item)
                for key, item in value.items()}
    return value


def config_of(report):
    """The run's settings (runs before test 5 had materials name none: the ones measured)."""
    return argparse.Namespace(**{"lit_materials": list(report.get("lit", {})),
                                 **report["config"]})


def report_methods(report):
    """The methods a report holds (5.2's texture cache when a bpy 5.2 measured it)."""
    cache = any(TEXTURE_CACHE.label in case["results"] for case in report.get("test2", {}).values())
    return user_methods(config_of(report).presets, texture_cache=cache)


def header_line(report):
    seeds = report.get("seeds")
    seeds_text = (f"seeds: tests {seeds['tests']}, references {seeds['references']}" if seeds
                  else "seeds not recorded")
    return f"bpy {report['bpy']}, {report['cpus']} CPUs; {seeds_text}"


def print_report(out, report):
    """Every table of a run, as the run printed them while it measured."""
    args = config_of(report)
    methods = report_methods(report)
    print(header_line(report), file=out)
    for key, case in report.get("test2", {}).items():
        print_test2_case(out, args, key, case, methods)
    for material, lit in report.get("lit", {}).items():
        print_lit_case(out, args, material, lit, methods)


# -- the tables ------------------------------------------------------------------------

def seconds_text(reached):
    if reached["seconds"] is None:
        return reached["how"]
    return f"{'≤' if reached['how'] == 'at most' else ''}{reached['seconds']:.3f}"


def ratio_text(ratio, reached):
    if ratio["ratio"] is None:
        return "—" if reached["seconds"] is None else "no built-in does"
    return f"{ratio['bound']}{ratio['ratio']:.2f}×"


def print_test2(out, name, title, results, summary, methods, spps):
    print(f"\n### {title}\n", file=out)
    header = ["method"] + [f"{spp} spp {what}" for spp in spps for what in ("NMSE", "s")]
    rows = [[method.label] + [text for spp in spps for text in (
        f"{result_of(results, method.label, spp)['nmse']:.2e}",
        f"{result_of(results, method.label, spp)['seconds']:.3f}")] for method in methods]
    print(table(header, rows), file=out)
    print(f"\nTime to quality, {name} (≤: met at {spps[0]} spp already, whose time bounds it)\n",
          file=out)
    header = ["method"] + [text for threshold in THRESHOLDS for text in (
        f"s to NMSE {threshold:.0e}", "× best built-in")]
    rows = []
    for method in methods:
        row = [method.label]
        for threshold in THRESHOLDS:
            key = f"{threshold:.0e}"
            reached = summary["time_to"][method.label][key]
            row += [seconds_text(reached), ratio_text(summary["ratio_to_best"][method.label][key],
                                                      reached) if method.is_ewa else ""]
        rows.append(row)
    best_row = ["best built-in"]
    for threshold in THRESHOLDS:
        best = summary["best_built_in"][f"{threshold:.0e}"]
        best_row += [f"{seconds_text(best)} ({best['method']})" if best["method"]
                     else "not reached", ""]
    rows.append(best_row)
    print(table(header, rows), file=out)
    print_test2_regions(out, results, methods, spps)
    parts = []
    for label, by_spp in summary["plateau"].items():
        for spp, ratio in by_spp.items():
            verdict = "ok" if ratio <= PLATEAU_TARGET else "FAIL"
            parts.append(f"{label} at {spp} spp {ratio:.2f} {verdict}")
    if parts:
        print("\nPlateau (preset NMSE / SVM Linear NMSE at equal spp, target ≤ "
              f"{PLATEAU_TARGET}): " + "; ".join(parts), file=out)


def print_test2_regions(out, results, methods, spps):
    """NMSE over the whole frame and over the silhouettes, each method's and each preset's
    over SVM Linear's at equal samples (where the run measured them)."""
    measured = [method for method in methods
                if "regions" in result_of(results, method.label, spps[0])]
    if not measured:
        return
    names = list(result_of(results, measured[0].label, spps[0])["regions"])
    print(f"\nNMSE over the {' and over the '.join(names)} (partly covered pixels); "
          "× SVM Linear: at equal samples\n", file=out)
    header = ["method"] + [f"{spp} spp {name}" for spp in spps for name in names]
    rows = []
    linear = SVM_LINEAR.label if any(m.label == SVM_LINEAR.label for m in measured) else None
    for method in measured:
        regions = [result_of(results, method.label, spp)["regions"] for spp in spps]
        rows.append([method.label] + [f"{by_region[name]:.2e}" for by_region in regions
                                      for name in names])
        if method.is_ewa and linear:
            theirs = [result_of(results, linear, spp)["regions"] for spp in spps]
            rows.append([f"{method.label} × SVM Linear"] + [
                f"{mine[name] / base[name]:.2f}" for mine, base in zip(regions, theirs)
                for name in names])
    print(table(header, rows), file=out)


def reference_label(args):
    """Test 2's reference method as the tables name it (runs before ``--reference``:
    SVM Closest)."""
    return {"linear": "SVM Linear", "closest": "SVM Closest"}[getattr(args, "reference",
                                                                      "closest")]


def test2_title(args, scene_name, texture_name, covered_pixels):
    return (f"Test 2, {scene_name}, {texture_name}: {args.res}², {PIXEL_FILTER}, NMSE vs "
            f"{args.ref_spp}-spp {reference_label(args)} ({covered_pixels} covered pixels), "
            "render s "
            f"(median of {args.repeats})")


def print_test2_case(out, args, key, case, methods):
    """The tables of one scene and texture (key "scene/texture") of the report."""
    scene_name, texture_name = key.split("/")
    print_test2(out, f"{scene_name}, {texture_name}",
                test2_title(args, scene_name, texture_name, case["covered_pixels"]),
                case["results"], case["summary"], methods, args.spp)


def lit_title(args, material, plane_pixels):
    return (f"Test 5, lit grazing plane, {material} material: {args.res}², 4 bounces, "
            "adaptive sampling on, NMSE vs "
            f"{args.ref_spp}-spp SVM Closest (a Bump height Linear; adaptive and denoiser "
            f"off), {plane_pixels} plane "
            f"pixels, render s (median of {args.repeats})")


def print_lit_case(out, args, material, lit, methods):
    """Test 5's tables for ``material`` from its part of the report."""
    methods = [method for method in methods if method.label in lit["results"]]
    print_lit(out, lit_title(args, material, lit["plane_pixels"]), lit.get("about"),
              lit["results"], lit["time_ratio_to_svm_linear"], lit["nmse_at_equal_time"],
              methods, args.lit_spp, denoise_settings_of(lit["denoiser_available"]))


def print_lit(out, title, about, results, ratios, equal_time, methods, spps, denoise_settings):
    print(f"\n### {title}\n", file=out)
    if about:
        print(f"The Principled BSDF reads {about}.\n", file=out)
    if denoise_settings == (False,):
        print("OpenImageDenoise is not available in this bpy: no denoised columns.\n", file=out)
    suffix = {False: "", True: " OIDN"}
    header = ["method"] + [f"{spp} spp{suffix[d]} {what}" for spp in spps
                           for d in denoise_settings for what in ("s", "NMSE", "× SVM Linear")]
    rows = []
    for method in methods:
        row = [method.label]
        for spp in spps:
            for d in denoise_settings:
                result = result_of(results, method.label, spp, d)
                row += [f"{result['seconds']:.3f}", f"{result['nmse']:.2e}",
                        f"{ratios[method.label][spp][DENOISE_KEY[d]]:.2f}"]
        rows.append(row)
    print(table(header, rows), file=out)
    names = list(result_of(results, methods[0].label, spps[0], False)["bias"])
    print("\nMean of each band below the horizon over the reference's, less 1 (denoiser "
          "off; BENCHMARK's bands; issue 16's target within ±0.5 % at 64 and 256 spp)\n",
          file=out)
    header = ["method"] + [f"{spp} spp {name}" for spp in spps for name in names]
    rows = [[m.label] + [f"{result_of(results, m.label, spp, False)['bias'][name]:+.2%}"
                         for spp in spps for name in names] for m in methods]
    print(table(header, rows), file=out)
    if not equal_time:
        return
    print("\nNMSE at equal time: each built-in's NMSE at the time T the preset takes at each "
          "spp (log-log between its spp points; outside them NMSE ∝ 1/time from the "
          "nearest)\n", file=out)
    rows = []
    for label, by_spp in equal_time.items():
        for spp, by_denoise in by_spp.items():
            for d in denoise_settings:
                entry = by_denoise[DENOISE_KEY[d]]
                rows.append([label, str(spp), DENOISE_KEY[d], f"{entry['seconds']:.3f}",
                             f"{entry['nmse']:.2e}"]
                            + [f"{entry['built_ins'][m.label]['nmse']:.2e} "
                               f"({entry['built_ins'][m.label]['how']})" for m in USER_BUILT_INS])
    print(table(["preset", "spp", "denoiser", "T (s)", "its NMSE"]
                + [f"{m.label} at T" for m in USER_BUILT_INS], rows), file=out)
    out.flush()


# -- the page and its acceptance checks -------------------------------------------------

def cache_text(report):
    """How 5.2's texture cache was measured, if it was."""
    bpys = {case["results"][TEXTURE_CACHE.label]["bpy"] for case in report.get("test2", {}).values()
            if TEXTURE_CACHE.label in case["results"]}
    if not bpys:
        return "Blender 5.2's texture cache: not measured (no bpy 5.2 given). "
    return (f"{TEXTURE_CACHE.label}: the Image Texture node (Linear) with the scene's texture "
            f"cache and auto-generated .tx mipmaps, rendered by a bpy {', '.join(sorted(bpys))} "
            "process beside SVM Linear (cache off) there; its NMSE as measured, its time that "
            "SVM Linear's time here times its ratio to SVM Linear's there. ")


def machine_text(report):
    """The machine a run measured on, as its JSON records it."""
    machine = report.get("machine")
    if not machine:
        return f"{report['cpus']} CPUs (the JSON records no more of the machine)"
    load = machine["load_average_start"]
    return (f"{machine['cpu']}, {machine['cores']} CPUs, {machine['system']}"
            + (f", load average {load:.2f} at the start" if load is not None else ""))


def command_text(report):
    argv = report.get("argv")
    return (f"Command: `{shlex.join(argv)}`." if argv
            else "Command: not recorded (the JSON predates `--json` storing it).")


def measured_text(report):
    """How the run measured, from its own settings."""
    args = config_of(report)
    seeds = report.get("seeds")
    lit = (f"test 5 ({', '.join(report['lit'])}) at {', '.join(map(str, args.lit_spp))} spp"
           if report.get("lit") else "test 5 not measured")
    return (
        f"Measured in one Blender (bpy {report['bpy']}) process by "
        f"`python -m ewa_texture_filter bench renders`: Cycles on the CPU, {args.res}² pixels, "
        "Cycles' "
        f"default pixel filter ({PIXEL_FILTER}) and jittered samples; "
        + (f"test 2 at {', '.join(map(str, args.spp))} spp" if "test2" in report
           else "test 2 not measured")
        + f", {lit}. " + cache_text(report)
        + f"The EWA presets ({', '.join(args.presets)}) convert and bake the "
        "material through the add-on's public API (`convert_scene`, `bake_scene`), then a plain "
        f"render. NMSE is over the covered pixels against a {args.ref_spp}-spp "
        + ("point-sampled (SVM Closest) reference" if reference_label(args) == "SVM Closest"
           else "reference of the node's own look (SVM Linear: what the converted Linear node "
                "converges to, 8-bit sRGB texels blended encoded; test 5's stays point-sampled)")
        + " of "
        + (f"seed {seeds['references']} (test renders: seed {seeds['tests']})" if seeds
           else "another seed than the test renders (seeds not recorded)")
        + "; render time is the wall time of `bpy.ops.render.render` alone, the median of "
        f"{args.repeats} timed render{'s' if args.repeats > 1 else ''} after a warm-up render"
        + (" (BENCHMARK asks for at least 3)" if args.repeats < 3 else "")
        + f". Machine: {machine_text(report)}; the whole run took {report['seconds'] / 60:.1f} "
        "min. " + command_text(report)
    )


def verdict(met):
    return "met" if met else "not met"


def checks(title, header, rows):
    """A heading with how many of the measured rows' checks (the last column) are met, and
    the table."""
    verdicts = [row[-1] for row in rows if row[-1] != "not measured"]
    met = sum(text.startswith("met") for text in verdicts)
    return [f"\n### {title}: met in {met} of {len(verdicts)}\n", table(header, rows)]


def plateau_checks(test2, presets):
    rows = []
    for key, case in test2.items():
        for label in presets:
            for spp in PLATEAU_SPP:
                ratio = case["summary"]["plateau"].get(label, {}).get(spp)
                rows.append([key.replace("/", ", "), label, str(spp)] + (
                    ["—", "not measured"] if ratio is None
                    else [f"{ratio:.2f}", verdict(ratio <= PLATEAU_TARGET)]))
    return checks(f"(a) Plateau: preset NMSE over SVM Linear's at equal spp, target ≤ "
                  f"{PLATEAU_TARGET}", ["scene, texture", "preset", "spp", "ratio", "verdict"],
                  rows)


def time_checks(test2, presets, spps):
    """The fastest preset to each threshold against the fastest built-in."""
    rows = []
    for key, case in test2.items():
        summary = case["summary"]
        for threshold in THRESHOLDS:
            name = f"{threshold:.0e}"
            best = summary["best_built_in"][name]
            reached = {label: summary["time_to"][label][name] for label in presets}
            fastest = min((label for label in presets if reached[label]["seconds"] is not None),
                          key=lambda label: reached[label]["seconds"], default=None)
            built_in = f"{seconds_text(best)} ({best['method']})" if best["method"] else "none"
            if fastest is None:
                rows.append([key.replace("/", ", "), name, "none", built_in, "—",
                             f"not met: no preset reaches it by {spps[-1]} spp"
                             + ("" if best["method"] else " (nor does any built-in)")])
                continue
            ratio = summary["ratio_to_best"][fastest][name]
            if ratio["ratio"] is None:
                outcome = f"met: no built-in reaches it by {spps[-1]} spp"
            elif ratio["ratio"] < 1:
                outcome = "met, " + ("under half" if ratio["ratio"] <= 0.5 else "not under half")
            else:
                outcome = "not met"
            rows.append([key.replace("/", ", "), name,
                         f"{seconds_text(reached[fastest])} ({fastest})", built_in,
                         ratio_text(ratio, reached[fastest]), outcome])
    return checks("(b) Time to NMSE, fastest preset against fastest built-in, target below "
                  "(ideally half)", ["scene, texture", "NMSE", "preset s", "built-in s",
                                     "ratio", "verdict"], rows)


def one_spp_checks(test2, presets, spps):
    case = test2.get("grazing/brick")
    title = f"(c) Grazing brick plane at 1 spp, target NMSE ≤ {ONE_SPP_TARGET:.0e}"
    if case is None or 1 not in spps:
        return [f"\n### {title}: not measured (the run has no grazing brick 1-spp render)"]
    rows = []
    for label in presets:
        error = result_of(case["results"], label, 1)["nmse"]
        rows.append([label, f"{error:.2e}", verdict(error <= ONE_SPP_TARGET)])
    return checks(title, ["preset", "1-spp NMSE", "verdict"], rows)


def lit_checks(material, lit, presets, lit_spps):
    """Issue 15's render time and issue 16's bias and NMSE targets for one lit material."""
    name = f"Lit scene, {material}"
    if lit is None:
        return [f"\n### (d)-(f) {name}: not measured"]
    settings = denoise_settings_of(lit["denoiser_available"])
    results = lit["results"]
    lines = []
    rows = []
    if LIT_SPP in lit_spps:
        for label in presets:
            for denoise in settings:
                mine = result_of(results, label, LIT_SPP, denoise)["seconds"]
                svm = result_of(results, SVM_LINEAR.label, LIT_SPP, denoise)["seconds"]
                ratio = lit["time_ratio_to_svm_linear"][label][LIT_SPP][DENOISE_KEY[denoise]]
                rows.append([label, DENOISE_KEY[denoise], f"{mine:.3f}", f"{svm:.3f}",
                             f"{ratio:.2f}×", verdict(ratio <= LIT_TIME_TARGET)])
        lines += checks(f"(d) {name}, {LIT_SPP}-spp render time over SVM Linear's, target ≤ "
                        f"{LIT_TIME_TARGET}", ["preset", "denoiser", "preset s", "SVM Linear s",
                                               "ratio", "verdict"], rows)
    else:
        lines.append(f"\n### (d) {name}, {LIT_SPP}-spp render time: not measured")
    rows = []
    for label in presets:
        for spp in lit_spps:
            for denoise in settings:
                mine = result_of(results, label, spp, denoise)["nmse"]
                svm = result_of(results, SVM_LINEAR.label, spp, denoise)["nmse"]
                entry = lit["nmse_at_equal_time"][label][spp][DENOISE_KEY[denoise]]
                at_t = entry["built_ins"][SVM_LINEAR.label]
                rows.append([label, str(spp), DENOISE_KEY[denoise], f"{mine:.2e}", f"{svm:.2e}",
                             f"{at_t['nmse']:.2e} ({at_t['how']})",
                             verdict(mine <= svm and mine <= at_t["nmse"])])
    lines += checks(f"(e) {name}, NMSE at equal samples and at equal time against SVM "
                    "Linear's, target ≤ both", ["preset", "spp", "denoiser", "preset NMSE",
                                                "SVM Linear, same spp", "SVM Linear at its time",
                                                "verdict"], rows)
    rows = []
    for label in presets:
        for spp in (spp for spp in lit_spps if spp in BIAS_SPP):
            bias = result_of(results, label, spp, False)["bias"]
            worst = max(bias.values(), key=abs)
            rows.append([label, str(spp), " / ".join(f"{value:+.2%}" for value in bias.values()),
                         verdict(abs(worst) <= BIAS_TARGET)])
    lines += checks(f"(f) {name}, every band's mean within ±{BIAS_TARGET:.1%} of the "
                    f"reference's (denoiser off)", ["preset", "spp", "bands (" + " / ".join(
                        BAND_NAMES) + ")", "verdict"], rows)
    return lines


def acceptance(report):
    """BENCHMARK's targets for these tests, each met or not, from the report's numbers."""
    args = config_of(report)
    presets = [method.label for method in user_methods(args.presets) if method.is_ewa]
    lines = ["\n## Acceptance\n",
             "Computed from the tables above. A time marked ≤ is the render time of the "
             f"ladder's first rung ({args.spp[0]} spp), which meets the threshold already; "
             "no render takes fewer samples, so the verdicts take it as the time."]
    test2 = report.get("test2")
    if test2:
        lines += plateau_checks(test2, presets)
        lines += time_checks(test2, presets, args.spp)
        lines += one_spp_checks(test2, presets, args.spp)
    else:
        lines.append("\n### (a)-(c) Test 2: not measured")
    for material in args.lit_materials:
        lines += lit_checks(material, report.get("lit", {}).get(material), presets, args.lit_spp)
    return lines


def write_markdown(path, report, plots):
    """The whole document: how it was measured, every table (each test-2 case and the lit
    scene followed by its plot, linked relative to the document), the acceptance checks."""
    args = config_of(report)
    methods = report_methods(report)
    folder = os.path.dirname(os.path.abspath(path))

    def image(key, text):
        return f"\n![{text}]({os.path.relpath(plots[key], folder).replace(os.sep, '/')})"

    out = io.StringIO()
    print("# Renders as a user renders (BENCHMARK tests 2 and 5)\n", file=out)
    print(measured_text(report), file=out)
    print("\n## Test 2: time to quality", file=out)
    for key, case in report.get("test2", {}).items():
        print_test2_case(out, args, key, case, methods)
        print(image(key, f"NMSE against render time, {key.replace('/', ', ')}"), file=out)
    if "test2" not in report:
        print("\nNot measured in this run.", file=out)
    print("\n## Test 5: lit scene", file=out)
    for material, lit in report.get("lit", {}).items():
        print_lit_case(out, args, material, lit, methods)
        print(image(f"lit/{material}", f"NMSE against render time, lit scene, {material}"),
              file=out)
    if not report.get("lit"):
        print("\nNot measured in this run" + (" (`--no-lit`)." if args.no_lit else "."),
              file=out)
    print("\n".join(acceptance(report)), file=out)
    write_page(path, out.getvalue())


def write_page(path, text):
    """Write a page atomically (its folder made if missing): a failed run leaves the last one."""
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    partial = f"{path}.partial"
    with open(partial, "w", encoding="utf-8") as handle:
        handle.write(text)
    os.replace(partial, path)
    progress(f"wrote {path}")
