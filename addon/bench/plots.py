# SPDX-License-Identifier: GPL-3.0-or-later
"""The reports' figures (matplotlib, headless), each written atomically as a PNG: those of
docs/benchmarks.md, and ``bench renders``' and ``bench denoised``' NMSE against render time."""

import os

import numpy as np

from .config import PIXEL_FILTER, THRESHOLDS
from .denoised_masks import REGION_NAMES
from .denoised_scenes import converted_method
from .metrics import denoise_settings_of, ladder
from .progress import progress
from .renders_report import config_of, report_methods
from .scenes import SVM_LINEAR

#: One colour and marker per method, in the order the report lists them.
STYLE = {
    "Image Texture, Closest, SVM": ("#9e9e9e", "s"),
    "Image Texture, Linear, SVM": ("#6d4c41", "s"),
    "Image Texture, Cubic, SVM": ("#ff8f00", "s"),
    "Image Texture, OSL shading": ("#d32f2f", "D"),
    "OSL texture() defaults": ("#ad1457", "D"),
    "EWA Fast": ("#64b5f6", "o"),
    "EWA Production": ("#1565c0", "o"),
    "EWA Paper": ("#00897b", "o"),
    "EWA Reference": ("#283593", "o"),
    "EWA Production, σ not scaled": ("#7e57c2", "P"),
}
#: Short labels for the crops' columns.
SHORT = {"Image Texture, Closest, SVM": "SVM\nClosest",
         "Image Texture, Linear, SVM": "SVM\nLinear",
         "Image Texture, Cubic, SVM": "SVM\nCubic",
         "Image Texture, OSL shading": "Image Texture\nOSL",
         "OSL texture() defaults": "OSL\ntexture()",
         "exact integral": "exact\nintegral"}
TEXTURE_MARKERS = {"brick": "o", "grass": "^", "gravel": "v", "zone plate": "*"}
#: ``bench renders``: one colour per method in every plot, the presets strong, the
#: built-ins muted.
LADDER_COLOURS = {"SVM Closest": "#a3a3a3", "SVM Linear": "#8c9fb8", "SVM Cubic": "#b9ad85",
                  "OSL Linear": "#c29a9a", "5.2 texture cache": "#7fa87f",
                  "EWA Production": "#1346d1", "EWA Fast": "#e0157f",
                  "EWA default": "#6a1b9a", "EWA Paper": "#00897b", "EWA Reference": "#e65100"}
#: presets LADDER_COLOURS does not name take these, in the order --presets gave them
SPARE_COLOURS = ("#2e7d32", "#c62828", "#283593", "#f9a825")


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        from .errors import BenchError

        raise BenchError("the figures need matplotlib (pip install -e '.[test]')") from None

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(figure, path):
    os.makedirs(os.path.dirname(path), exist_ok=True)
    temporary = path + ".tmp.png"
    figure.savefig(temporary, dpi=110, bbox_inches="tight", format="png")
    os.replace(temporary, path)


def _style(name):
    return STYLE.get(name, ("#000000", "x"))


def _srgb(linear):
    """Linear values as sRGB-encoded 0..1 for display."""
    x = np.clip(linear, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def crops(path, panels, textures, title):
    """A grid of crops: one row per texture, one column per panel ({name: {texture: HxW}})."""
    plt = _pyplot()
    names = list(panels)
    figure, axes = plt.subplots(len(textures), len(names), squeeze=False,
                                figsize=(1.45 * len(names), 1.65 * len(textures)))
    for r, texture in enumerate(textures):
        for c, name in enumerate(names):
            axis = axes[r][c]
            axis.imshow(_srgb(panels[name][texture]), cmap="gray", vmin=0, vmax=1,
                        interpolation="nearest")
            axis.set_xticks([])
            axis.set_yticks([])
            if r == 0:
                axis.set_title(SHORT.get(name, name.replace("EWA ", "EWA\n")), fontsize=7)
            if c == 0:
                axis.set_ylabel(texture, fontsize=8)
    figure.suptitle(title, fontsize=8, y=1.0 + 0.12 / len(textures))
    _save(figure, path)
    plt.close(figure)


def error_time(path, scene, accuracy_rows):
    """Run time against error for one scene: test 1's NMSE (every texture) against the
    1-spp render time (test 2's ladders are ``bench renders``' figures)."""
    plt = _pyplot()
    figure, left = plt.subplots(figsize=(6.2, 4.4))
    for name, row in accuracy_rows.items():
        colour, _ = _style(name)
        for texture, values in row["textures"].items():
            left.scatter(row["seconds"], values["bands"]["all"], color=colour,
                         marker=TEXTURE_MARKERS.get(texture, "x"), s=28,
                         label=name if texture == "brick" else None)
    left.set_xscale("log")
    left.set_yscale("log")
    left.set_xlabel("render CPU seconds, 1 spp (median)")
    left.set_ylabel("NMSE against the exact integral")
    left.set_title(f"{scene}: test 1 (markers: brick o, grass ^, gravel v, zone plate *)",
                   fontsize=9)
    left.grid(True, which="both", alpha=0.3)
    left.legend(fontsize=7, loc="best")
    _save(figure, path)
    plt.close(figure)


def flicker(path, rows, textures):
    """Bars of the frame-to-frame flicker per method, one bar per texture."""
    plt = _pyplot()
    names = list(rows)
    figure, axis = plt.subplots(figsize=(8.5, 3.8))
    width = 0.8 / len(textures)
    for k, texture in enumerate(textures):
        values = [rows[name][texture]["flicker"] for name in names]
        axis.bar(np.arange(len(names)) + (k - (len(textures) - 1) / 2) * width, values, width,
                 label=texture)
    axis.set_yscale("log")
    axis.set_xticks(np.arange(len(names)))
    axis.set_xticklabels([n.replace(", ", ",\n").replace("EWA ", "EWA\n") for n in names],
                         fontsize=7)
    axis.set_ylabel("flicker (RMS change of the error per frame)")
    axis.grid(True, axis="y", which="both", alpha=0.3)
    axis.legend(fontsize=7)
    _save(figure, path)
    plt.close(figure)


# -- bench renders: NMSE against render time ----------------------------------------------

def colour_of(method, presets):
    """The method's colour, the same in every plot of every run."""
    if method.label in LADDER_COLOURS:
        return LADDER_COLOURS[method.label]
    unnamed = [preset for preset in presets if f"EWA {preset}" not in LADDER_COLOURS]
    return SPARE_COLOURS[unnamed.index(method.preset) % len(SPARE_COLOURS)]


def plot_ladder(axis, points, spps, colour, **style):
    """One method's (seconds, NMSE) points as a line with markers, each labelled with its spp."""
    seconds, errors = zip(*points)
    axis.plot(seconds, errors, color=colour, markersize=4, linewidth=1.3, **style)
    for spp, x, y in zip(spps, seconds, errors):
        axis.annotate(str(spp), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6,
                      color=colour)


def ladder_axes(axis, title, repeats):
    """Log axes (seconds labelled plainly at 1, 2, 5 x 10^n, which stay legible over a
    narrow range too) and the title."""
    from matplotlib import ticker
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.xaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.xaxis.set_major_formatter(ticker.FuncFormatter(lambda seconds, _: f"{seconds:g}"))
    axis.xaxis.set_minor_formatter(ticker.NullFormatter())
    axis.set_xlabel(f"render seconds (median of {repeats})")
    axis.set_ylabel("NMSE")
    axis.set_title(title, fontsize=9)
    axis.grid(True, which="major", linewidth=0.4, alpha=0.5)


def finish_ladder_plot(plt, figure, axis, title, args, path):
    """``ladder_axes``, the legend, then the PNG."""
    ladder_axes(axis, title, args.repeats)
    axis.legend(fontsize=7)
    _save(figure, path)
    plt.close(figure)


def plot_test2(plt, path, args, key, case, methods):
    scene_name, texture_name = key.split("/")
    figure, axis = plt.subplots(figsize=(7, 4.5))
    for method in methods:
        plot_ladder(axis, ladder(case["results"], method.label, args.spp), args.spp,
                    colour_of(method, args.presets), marker="o" if method.is_ewa else "s",
                    label=method.label)
    for threshold in THRESHOLDS:
        axis.axhline(threshold, color="black", linestyle="--", linewidth=0.8)
    finish_ladder_plot(plt, figure, axis, f"Test 2, {scene_name}, {texture_name}: {args.res}², "
                       f"{PIXEL_FILTER}, reference {args.ref_spp} spp", args, path)


def plot_denoise_ladders(axis, results, methods, spps, settings, presets, region=None):
    """Each method's ladder, denoiser off solid, on dashed; the legend names the methods
    once, by their solid line, and the two line styles."""
    for method in methods:
        for denoise in settings:
            plot_ladder(axis, ladder(results, method.label, spps, denoise, region), spps,
                        colour_of(method, presets), marker="o" if method.is_ewa else "s",
                        linestyle="--" if denoise else "-",
                        label="_" if denoise else method.label)
    if True in settings:
        axis.plot([], [], color="black", linestyle="-", label="denoiser off")
        axis.plot([], [], color="black", linestyle="--", label="denoiser on (OIDN)")


def plot_lit(plt, path, args, material, lit, methods):
    figure, axis = plt.subplots(figsize=(7, 4.5))
    plot_denoise_ladders(axis, lit["results"], methods, args.lit_spp,
                         denoise_settings_of(lit["denoiser_available"]), args.presets)
    finish_ladder_plot(plt, figure, axis, f"Test 5, lit grazing plane, {material}: {args.res}², "
                       f"{PIXEL_FILTER}, "
                       f"4 bounces, adaptive sampling, reference {args.ref_spp} spp", args, path)


def ladder_plot_paths(report, directory, prefix):
    """{key: PNG path} of a ``bench renders`` report's plots: one per test-2 scene and
    texture, one per lit material ("lit/<material>") if test 5 ran. ``prefix`` starts the
    file names (the page's name: several pages share one images folder)."""
    paths = {key: os.path.join(directory, f"{prefix}-{key.replace('/', '-')}.png")
             for key in report.get("test2", {})}
    paths.update({f"lit/{material}": os.path.join(directory, f"{prefix}-{material}.png")
                  for material in report.get("lit", {})})
    return paths


def ladder_plots(report, directory, prefix="user-render"):
    """Draw a ``bench renders`` report's plots (``ladder_plot_paths``); returns the paths."""
    plt = _pyplot()
    os.makedirs(directory, exist_ok=True)
    args = config_of(report)
    methods = report_methods(report)
    paths = ladder_plot_paths(report, directory, prefix)
    for key, case in report.get("test2", {}).items():
        plot_test2(plt, paths[key], args, key, case, methods)
    for material, lit in report.get("lit", {}).items():
        plot_lit(plt, paths[f"lit/{material}"], args, material, lit,
                 [method for method in methods if method.label in lit["results"]])
    progress(f"{len(paths)} plots in {directory}")
    return paths


# -- bench denoised: NMSE against render time per region ---------------------------------

def denoised_plot_paths(report, directory, prefix):
    """{scene: PNG path} of a ``bench denoised`` report's plots, one per scene."""
    return {name: os.path.join(directory, f"{prefix}-{name}.png") for name in report["scenes"]}


def denoised_plots(report, directory, prefix):
    """One figure per scene: a panel per region, NMSE against render time for Blender's
    node and the converted scene, denoiser off and on; returns ``denoised_plot_paths``."""
    plt = _pyplot()
    args = config_of(report)
    methods = [SVM_LINEAR, converted_method(args.preset)]
    settings = denoise_settings_of(report["denoiser_available"])
    paths = denoised_plot_paths(report, directory, prefix)
    columns = 4
    rows = -(-len(REGION_NAMES) // columns)
    for name, case in report["scenes"].items():
        figure, axes = plt.subplots(rows, columns, figsize=(3.3 * columns, 2.9 * rows),
                                    squeeze=False)
        for axis, region in zip(axes.flat, REGION_NAMES):
            if case["pixels"][region] == 0:
                axis.set_axis_off()
                axis.set_title(f"{region}: no pixels", fontsize=9)
                continue
            plot_denoise_ladders(axis, case["results"], methods, args.spp, settings,
                                 [args.preset], region)
            ladder_axes(axis, f"{region} ({case['pixels'][region]} px)", args.repeats)
        for axis in list(axes.flat)[len(REGION_NAMES):]:
            axis.set_axis_off()
        handles, labels = axes.flat[0].get_legend_handles_labels()
        figure.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=8,
                      bbox_to_anchor=(0.5, -0.02))
        figure.suptitle(f"Test 6, {name}: {args.res}², {PIXEL_FILTER}, reference "
                        f"{args.ref_spp} spp", fontsize=10)
        figure.tight_layout(rect=(0, 0.04, 1, 0.97))
        _save(figure, paths[name])
        plt.close(figure)
    progress(f"{len(paths)} plots in {directory}")
    return paths
