# SPDX-License-Identifier: GPL-3.0-or-later
"""How far the shader-mirroring filter is from the exact integral, per setting.

Produced docs/math.md's settings table in "7. The exact mode" (the first table printed)
and docs/shader.md's NumPy table in "Fast and Production" (the second). Rerun:
``python studies/mirror_study.py``.

Prints NMSE against ``exact.exact_filter`` on 1000 random realistic footprints per
real texture (the footprints of tests/test_reference.py) for the cut-off, the
level threshold s_min and the sub-sample cap, one varied at a time from the
defaults, with the mean texels per lookup (what the shader pays); then the
Production and Fast settings per band on the analytic benchmark scenes (the shader
equals this filter within NMSE 1e-6, tests/test_shader.py).

    python studies/mirror_study.py
"""

import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "blender"))
from footprints import random_footprints, real_textures  # noqa: E402
from scenes import SCENES, interior, scene_view  # noqa: E402

from ewa_texture_filter.core import box_pyramid, constants, exact, kernels, reference  # noqa: E402
from ewa_texture_filter.core import footprint as fp  # noqa: E402
from ewa_texture_filter.core.metrics import nmse  # noqa: E402


def main():
    cases = [("defaults", {}, {})]
    cases += [(f"cutoff {c}", {"cutoff": c}, {}) for c in (2.5, 4.0, 5.0)]
    cases += [(f"s_min {s}", {}, {"min_minor_sigma_texels": s}) for s in (0.5, 0.7, 1.5)]
    cases += [(f"max_subsamples {m}", {}, {"max_subsamples": m}) for m in (4, 16)]
    data = []
    for name, texture in real_textures().items():
        t0, J = random_footprints(np.random.default_rng(7), 1000, texture.shape[1],
                                  texture.shape[0])
        truth = exact.exact_filter(texture, t0, J, sigma_px=constants.DEFAULT_SIGMA_PX)
        data.append((name, t0, J, truth, reference.Pyramid(box_pyramid.build_levels(
            texture.astype(np.float32)))))
    print("| setting | " + " | ".join(d[0] for d in data) + " | mean texels |")
    print("|---|" + "---|" * (len(data) + 1))
    for label, kernel_args, settings_args in cases:
        kernel = kernels.gaussian(**kernel_args)
        settings = fp.FilterSettings(**settings_args)
        cells, texels = [], []
        for _, t0, J, truth, pyramid in data:
            out, stats = reference.mirror_filter(pyramid, t0, J, kernel, settings=settings,
                                                 return_stats=True)
            cells.append(f"{nmse(out, truth):.2e}")
            texels.append(stats["texels"].mean())
        print(f"| {label} | " + " | ".join(cells) + f" | {np.mean(texels):.0f} |")
    settings_table(real_textures())


def settings_table(textures, res=128):
    """Production and Fast per band on the benchmark scenes, against the exact integral."""
    presets = {
        "Production": (kernels.gaussian(), fp.FilterSettings()),
        "Fast": (kernels.gaussian(cutoff=constants.FAST_CUTOFF_SIGMAS),
                 fp.FilterSettings(min_minor_sigma_texels=constants.FAST_MIN_MINOR_SIGMA_TEXELS)),
    }
    print(f"\n| scene | texture | setting | near-horizon | middle | near | mean texels |  ({res}^2)")
    print("|---|---|---|---|---|---|---|")
    for scene in SCENES:
        for name in ("brick", "grass"):
            texture = textures[name]
            view, bands, _ = scene_view(scene, res, (texture.shape[1], texture.shape[0]))
            mask = interior(view.covered)
            truth = np.zeros(mask.shape)
            truth[mask] = exact.exact_filter(texture, view.t0[mask], view.J[mask])[:, 0]
            pyramid = reference.Pyramid(box_pyramid.build_levels(texture.astype(np.float32)))
            for label, (kernel, settings) in presets.items():
                image = np.zeros(mask.shape)
                values, stats = reference.mirror_filter(pyramid, view.t0[mask], view.J[mask],
                                                        kernel, settings=settings,
                                                        return_stats=True)
                image[mask] = values[:, 0]
                errors = [nmse(image, truth, b & mask) for b in bands.values()]
                print(f"| {scene} | {name} | {label} | " + " | ".join(f"{e:.2e}" for e in errors)
                      + f" | {stats['texels'].mean():.0f} |")


if __name__ == "__main__":
    main()
