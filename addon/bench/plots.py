# SPDX-License-Identifier: GPL-3.0-or-later
"""The report's figures (matplotlib, headless), each written atomically as a PNG."""

import os

import numpy as np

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
