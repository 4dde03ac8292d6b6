# SPDX-License-Identifier: GPL-3.0-or-later
"""What ``bench denoised`` writes from its numbers: the tables it prints as it measures (and
again from ``--from-json``) and the page ``--markdown`` writes (how it was measured, what
the converted arm does today, a summary, each scene's tables followed by its plot). The
JSON is ``renders_report``'s (``jsonable``, ``restored``)."""

import io
import os

from .config import PIXEL_FILTER
from .denoised_masks import REGION_NAMES
from .denoised_scenes import BOUNCES
from .metrics import DENOISE_KEY, EQUAL_TIME_CLOCKS, denoise_settings_of, result_of
from .renders_report import command_text, config_of, header_line, machine_text, write_page
from .scenes import BAND_NAMES, SVM_LINEAR
from .tables import sci, table

#: The regions whose ratios the page's summary shows.
SUMMARY_REGIONS = ("frame", "interior")
#: Marks an equal-time ratio whose Blender NMSE is extrapolated beyond its ladder.
EXTRAPOLATED = "†"
#: How the tables name each comparison of the summary.
KIND_TEXT = {"equal_samples": "equal samples", "equal_time": "equal time",
             "equal_cpu_time": "equal CPU time"}


def labels_of(case):
    """(Blender's label, the converted arm's) in a scene's results."""
    converted = next(label for label in case["results"] if label != SVM_LINEAR.label)
    return SVM_LINEAR.label, converted


def ratio_text(ratio):
    return "—" if ratio is None else f"{ratio:.2f}"


def equal_time_text(entry):
    if entry["ratio"] is None:
        return "—"
    return f"{entry['ratio']:.2f}{EXTRAPOLATED if entry['how'].startswith('extrapolated') else ''}"


def megabytes_text(mb):
    """Cycles' peak device memory as the table shows it ("" where not measured)."""
    return "" if mb is None else f"{mb:.0f}"


def print_case(out, args, name, case, settings):
    """One scene's tables: NMSE and time per method, spp and denoiser setting; the
    converted/Blender ratios at equal samples and at equal time; each band's bias."""
    blender, converted = labels_of(case)
    results, summary = case["results"], case["summary"]
    pixels = ", ".join(f"{region} {case['pixels'][region]}" for region in REGION_NAMES)
    print(f"\n### {name}\n\n{case['about']}. {args.res}², {PIXEL_FILTER}, {BOUNCES} bounces, "
          "adaptive sampling off; MB: the most device memory Cycles reported (its status "
          "line's Mem, every view layer's); +RSS MB: the process's peak resident memory "
          "during the timed renders above what it held before them (the render result, "
          "compositor and add-on besides); "
          f"NMSE against {args.ref_spp} spp of {blender} (denoiser off, "
          f"another seed); render s the median of {args.repeats}. Pixels per region: "
          f"{pixels}.\n", file=out)
    rows = []
    for denoise in settings:
        for label in (blender, converted):
            for spp in args.spp:
                result = result_of(results, label, spp, denoise)
                rows.append([label, str(spp), DENOISE_KEY[denoise], f"{result['seconds']:.3f}",
                             f"{result['cpu_seconds']:.3f}",
                             megabytes_text(result.get("memory_mb")),
                             megabytes_text(result.get("process_peak_mb"))]
                            + [sci(result["nmse"][region]) for region in REGION_NAMES])
    print(table(["method", "spp", "denoiser", "s", "CPU s", "MB", "+RSS MB"]
                + list(REGION_NAMES), rows),
          file=out)
    print(f"\n{converted} over {blender}, at equal samples (NMSE ratio; \"s\" and \"CPU s\": "
          "the render times' ratios) and at equal time, wall or CPU (its NMSE over Blender's "
          "at its render time, log-log between Blender's spp points; "
          f"{EXTRAPOLATED}: outside them, NMSE ∝ 1/time from the nearest):\n", file=out)
    rows = []
    for denoise in settings:
        for spp in args.spp:
            mine, theirs = (result_of(results, label, spp, denoise)
                            for label in (converted, blender))
            rows.append(["equal samples", str(spp), DENOISE_KEY[denoise],
                         f"{mine['seconds'] / theirs['seconds']:.2f}",
                         f"{mine['cpu_seconds'] / theirs['cpu_seconds']:.2f}"]
                        + [ratio_text(summary["equal_samples"][region][spp][denoise])
                           for region in REGION_NAMES])
    for kind in EQUAL_TIME_CLOCKS:
        for denoise in settings:
            for spp in args.spp:
                rows.append([KIND_TEXT[kind], str(spp), DENOISE_KEY[denoise], "", ""]
                            + [equal_time_text(summary[kind][region][spp][denoise])
                               for region in REGION_NAMES])
    print(table(["ratio", "spp", "denoiser", "s", "CPU s"] + list(REGION_NAMES), rows),
          file=out)
    print("\nMean of each band below the horizon (interior pixels) over the reference's, "
          "less 1:\n", file=out)
    rows = [[label, str(spp)] + [f"{result_of(results, label, spp, d)['bias'][band]:+.2%}"
                                 if band in result_of(results, label, spp, d)["bias"] else "—"
                                 for d in settings for band in BAND_NAMES]
            for label in (blender, converted) for spp in args.spp]
    print(table(["method", "spp"] + [f"{band}, denoiser {DENOISE_KEY[d]}" for d in settings
                                     for band in BAND_NAMES], rows), file=out)


def print_report(out, report):
    """Every table of a run, as the run printed them while it measured."""
    args = config_of(report)
    print(header_line(report), file=out)
    for name, case in report["scenes"].items():
        print_case(out, args, name, case, denoise_settings_of(report["denoiser_available"]))


def summary(report):
    """The page's headline: per scene and denoiser setting, the ratios over the frame and
    the interior at every spp, at equal samples and at equal time."""
    args = config_of(report)
    rows = []
    for name, case in report["scenes"].items():
        for denoise in denoise_settings_of(report["denoiser_available"]):
            for kind in KIND_TEXT:
                text = ratio_text if kind == "equal_samples" else equal_time_text
                rows.append([name, DENOISE_KEY[denoise], KIND_TEXT[kind]] + [
                    " / ".join(text(case["summary"][kind][region][spp][denoise])
                               for region in SUMMARY_REGIONS) for spp in args.spp])
    return table(["scene", "denoiser", "ratio"] + [f"{spp} spp" for spp in args.spp], rows)


def measured_text(report):
    """How the run measured, from its own settings."""
    args = config_of(report)
    seeds = report["seeds"]
    return (
        f"Measured in one Blender (bpy {report['bpy']}) process by `python -m "
        f"ewa_texture_filter bench denoised`: Cycles on the CPU, {args.res}² pixels, Cycles' "
        f"default pixel filter ({PIXEL_FILTER}), {BOUNCES} bounces, adaptive sampling off, "
        f"{', '.join(map(str, args.spp))} spp, each with the denoiser off and on "
        "(OpenImageDenoise on the CPU, its albedo and normal guides and prefilter as Cycles "
        f"leaves them). Two arms: Blender's own node ({SVM_LINEAR.label}: the Image Texture "
        f"node, Linear, SVM) and the same scene converted with the {args.preset} preset "
        "through the public API (`api.convert_scene`, `api.bake_scene`). Every render is a "
        "plain `bpy.ops.render.render(write_still=True)`, its frame read back from the file "
        "it wrote; its time is that call's wall time (whatever the add-on does inside it "
        f"counted), the median of {args.repeats} after a warm-up render"
        + (" (BENCHMARK asks for at least 3)" if args.repeats < 3 else "")
        + ", and beside it the CPU time of the process's threads in that call (other work "
        "sharing the cores inflates it least, but it counts a phase both cores run twice, so "
        "it weighs serial work, such as the add-on's Python, at half its share of the wall "
        "time on an idle 2-core machine); each spp is measured for both arms before the next. "
        f"The reference: {args.ref_spp} spp of Blender's node (the look the converted "
        f"node keeps), denoiser off, seed {seeds['references']} (test renders: seed "
        f"{seeds['tests']}). NMSE over RGB. Regions, from renders of the same camera at "
        f"{args.ref_spp} spp (`bench.denoised_masks`): *interior*, pixels every sample of "
        "which hits the ground; *silhouettes*, partly ball and partly ground; *shadow*, "
        "interior pixels the ball keeps some sunlight from; *reflection*, pixels the ball "
        "alone covers (the ground they show is the mirror's secondary hit); BENCHMARK's "
        "bands below the horizon over the interior; *frame*, every pixel. The sun lights the "
        "ground alone (light linking): its mirror image in the ball would outweigh the rest "
        f"of the frame. Machine: {machine_text(report)}; the whole run took "
        f"{report['seconds'] / 60:.1f} min. " + command_text(report))


def converted_text(args):
    """What the page says the converted arm renders at each sample count."""
    up_to = getattr(args, "pass_up_to", None)
    cap = (f"its Pass Up To set to {up_to} spp for this run" if up_to is not None
           else "up to the preset's Pass Up To, 64 spp")
    return (
        "What the converted arm renders: at 1 spp the node path's filter (probes along each "
        "pixel's footprint, the scene's pixel filter as the kernel); from 2 spp, "
        f"{cap}, the render with its texture pass (a 1-spp view layer of the converted "
        "colour textures, combined in the compositor with the render's own light passes "
        "where the ground alone covers a pixel, then denoised: docs/math.md §9), its "
        "time counted in the render call; above that, Blender's own read (ratios 1).")


def write_markdown(path, report, plots):
    """The whole page, each scene's tables followed by its plot (linked relative to it)."""
    args = config_of(report)
    folder = os.path.dirname(os.path.abspath(path))
    out = io.StringIO()
    print("# Denoised renders at the sample counts people use (BENCHMARK test 6)\n", file=out)
    print(measured_text(report), file=out)
    print(f"\n{converted_text(args)}", file=out)
    print("\n## Summary\n\nThe converted scene's NMSE over Blender's node's, frame / interior "
          f"({EXTRAPOLATED}: Blender's NMSE extrapolated beyond its ladder):\n", file=out)
    print(summary(report), file=out)
    print("\n## Scenes", file=out)
    for name, case in report["scenes"].items():
        print_case(out, args, name, case, denoise_settings_of(report["denoiser_available"]))
        link = os.path.relpath(plots[name], folder).replace(os.sep, "/")
        print(f"\n![NMSE against render time per region, {name}]({link})", file=out)
    write_page(path, out.getvalue())
