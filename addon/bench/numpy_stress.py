# SPDX-License-Identifier: GPL-3.0-or-later
"""The bench's numerical stress of the NumPy path: random footprints through
``footprint.plan`` and ``reference.mirror_filter``, counting what must never happen.

Every lookup is checked for a non-finite result, a result outside the texture's
[min, max] per channel (0 is the minimum for "clip", whose outside is transparent
black), a lookup that weighted more texels than its budget, and a lookup batch that
raised. Footprint families, from the ordinary to the absurd:

- realistic: |J| from 0.5 to 40 texels per pixel, anisotropy up to 8;
- grazing: anisotropy 16 to 10^9 (clamped by widening the minor axis);
- magnified: major axis 10^-12 to 0.5 texel (sub-sampled cells);
- minified: 40 to 10^12 texels (coarse levels, coarsest past the budget);
- extreme entries: each entry +-10^-320 .. 10^308, or 0, -0, NaN, +-Inf, denormals;
- degenerate: zero, rank-1, one-column, one-entry and nearly singular matrices;
- far or bad centres: realistic J at centres up to 10^9 texels away, on texel
  borders, or NaN / Inf (centres past 2^31 texels are outside what the shader's
  32-bit int texel indices can address).

Each family meets every texture (noise RGB, a real grey photograph, a 1 x 61
premultiplied RGBA strip, a single texel), every weight source (analytic Gaussian,
the default 1d table, a quarter map, the Fast setting, the paper's kernel as a 2d
map, a box) and every wrap mode.

``python -m ewa_texture_filter.bench.numpy_stress LOOKUPS`` prints the counts of at least
LOOKUPS footprints as one JSON line: ``bench`` runs it (``measure.numpy_stress``) in a
process of its own, whose spawned worker pool re-imports the main module, which must not
be the command line that started the bench; docs/benchmarks.md, "Numerical stress",
reports it.
"""

import itertools
import json
import math
import multiprocessing
import os
import sys
import time
import warnings

import numpy as np

from ..core import box_pyramid, constants, kernels, reference, weightmap
from ..core import footprint as fp
from ..core.wrap import WRAPS

FAMILIES = ("realistic", "grazing", "magnified", "minified", "extreme entries", "degenerate",
            "far or bad centres")
COUNTS = ("non-finite", "out-of-range", "over-budget", "errors")


def _log_uniform(rng, low, high, n):
    return np.exp(rng.uniform(np.log(low), np.log(high), n))


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def _compose(rng, s1, s2):
    """R(a) diag(s1, s2) R(b), each matrix's rows flipped at random (mirrored UVs)."""
    n = s1.shape[0]
    diag = np.zeros((n, 2, 2))
    diag[:, 0, 0], diag[:, 1, 1] = s1, s2
    flips = rng.choice([-1.0, 1.0], size=(n, 2, 1))
    return flips * (_rotation(rng.uniform(0, 2 * np.pi, n)) @ diag
                    @ _rotation(rng.uniform(0, 2 * np.pi, n)))


def _axes(rng, n, major, anisotropy):
    s1 = _log_uniform(rng, *major, n)
    return _compose(rng, s1, s1 / _log_uniform(rng, *anisotropy, n))


SPECIALS = np.array([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, -5e-324, 1e-310, 1.0,
                     1.7e308])


def _extreme_entries(rng, n):
    with np.errstate(over="ignore", under="ignore"):
        J = (rng.choice([-1.0, 1.0], (n, 2, 2)) * rng.uniform(1.0, 10.0, (n, 2, 2))
             * 10.0 ** rng.uniform(-320, 308, (n, 2, 2)))
    special = rng.random((n, 2, 2)) < 0.25
    J[special] = rng.choice(SPECIALS, special.sum())
    return J


def _degenerate(rng, n):
    kind = rng.integers(0, 5, n)
    u = rng.choice([-1.0, 1.0], (n, 2)) * 10.0 ** rng.uniform(-20, 20, (n, 2))
    v = rng.choice([-1.0, 1.0], (n, 2)) * 10.0 ** rng.uniform(-20, 20, (n, 2))
    J = u[:, :, None] * v[:, None, :]  # rank 1
    J[kind == 0] = 0.0
    J[kind == 2, :, 1] = 0.0  # one column
    one = kind == 3
    J[one] = 0.0
    J[one, rng.integers(0, 2, one.sum()), rng.integers(0, 2, one.sum())] = u[one, 0]
    near = kind == 4  # columns parallel to within 10^-16 .. 10^-3
    eps = 10.0 ** rng.uniform(-16, -3, near.sum())
    J[near, :, 0] = u[near]
    J[near, :, 1] = u[near] * (1.0 + eps[:, None])
    return J


def footprints(family, rng, n, width, height):
    """(t0, J) for n lookups of one family on a width x height texture."""
    t0 = rng.uniform([-2.0 * width, -2.0 * height], [3.0 * width, 3.0 * height], (n, 2))
    if family == "realistic":
        return t0, _axes(rng, n, (0.5, 40.0), (1.0, 8.0))
    if family == "grazing":
        return t0, _axes(rng, n, (1.0, 1e6), (16.0, 1e9))
    if family == "magnified":
        return t0, _axes(rng, n, (1e-12, 0.5), (1.0, 1e4))
    if family == "minified":
        return t0, _axes(rng, n, (40.0, 1e12), (1.0, 100.0))
    if family == "extreme entries":
        return t0, _extreme_entries(rng, n)
    if family == "degenerate":
        return t0, _degenerate(rng, n)
    kind = rng.integers(0, 3, (n, 2))
    far = rng.choice([-1.0, 1.0], (n, 2)) * _log_uniform(rng, 1e3, 1e9, 2 * n).reshape(n, 2)
    borders = rng.integers(-3, 4, (n, 2)) * np.array([width, height]) + rng.choice(
        [0.0, 0.5, 1.0], (n, 2))
    t0 = np.where(kind == 0, far, np.where(kind == 1, borders, t0))
    bad = rng.random((n, 2)) < 0.2
    t0[bad] = rng.choice([np.nan, np.inf, -np.inf], bad.sum())
    return t0, _axes(rng, n, (0.5, 40.0), (1.0, 8.0))


def textures():
    """name -> float32 texture (H x W x C) in the ranges real textures have."""
    import skimage.data

    noise = np.random.default_rng(0).uniform(0.1, 0.9, (37, 64, 3))
    photo = (skimage.data.brick() / 255.0) ** 2.2
    strip = np.random.default_rng(1).uniform(0.0, 1.0, (1, 61, 4))
    strip[..., :3] *= strip[..., 3:]  # premultiplied, as the atlas stores it
    return {"noise 37x64 RGB": noise, "brick 512^2 grey": photo[:, :, None],
            "strip 1x61 RGBA": strip, "texel 1x1 RGB": np.array([[[0.25, 0.5, 0.75]]])}


def sources():
    """name -> (kernel, weight map or None, settings)."""
    gauss = kernels.gaussian()
    fast_kernel = kernels.gaussian(cutoff=constants.FAST_CUTOFF_SIGMAS)
    production = fp.FilterSettings()
    fast = fp.FilterSettings(min_minor_sigma_texels=constants.FAST_MIN_MINOR_SIGMA_TEXELS)
    return {
        "gaussian, analytic": (gauss, None, production),
        "gaussian, 1d table": (gauss, weightmap.bake(gauss, "1d", constants.DEFAULT_TABLE_SIZE),
                               production),
        "gaussian, quarter map, fold 1": (gauss, weightmap.bake(gauss, "quarter", 64),
                                          fp.FilterSettings(fold=1)),
        "Fast": (fast_kernel, weightmap.bake(fast_kernel, "1d", constants.DEFAULT_TABLE_SIZE),
                 fast),
        "paper, 2d map": (kernels.paper(), weightmap.bake(kernels.paper(), "2d", 64), production),
        "box, analytic": (kernels.box(), None, production),
    }


_STATE = {}


def _setup():
    warnings.simplefilter("ignore", RuntimeWarning)  # overflow in deliberately absurd inputs
    _STATE["textures"] = {}
    for name, texture in textures().items():
        texture = texture.astype(np.float32)  # the range of what is stored
        _STATE["textures"][name] = (reference.Pyramid(box_pyramid.build_levels(texture)),
                                    texture.min(axis=(0, 1)).astype(np.float64),
                                    texture.max(axis=(0, 1)).astype(np.float64))
    _STATE["sources"] = sources()


def run_task(task):
    """Counts for one batch: (family, texture, source, wrap, n, seed) -> (family, counts)."""
    family, texture, source, wrap, n, seed = task
    pyramid, low, high = _STATE["textures"][texture]
    kernel, table, settings = _STATE["sources"][source]
    rng = np.random.default_rng(seed)
    t0, J = footprints(family, rng, n, pyramid.width, pyramid.height)
    counts = dict.fromkeys(COUNTS, 0)
    excursion = 0.0
    try:
        out, stats = reference.mirror_filter(pyramid, t0, J, kernel, weights=table, wrap=wrap,
                                             settings=settings, return_stats=True)
    except Exception as error:  # counted, and named, never hidden
        counts["errors"] = n
        return family, counts, excursion, f"{family} / {texture} / {source} / {wrap}: {error!r}"
    finite = np.isfinite(out).all(axis=1)
    counts["non-finite"] = int((~finite).sum())
    floor = np.zeros_like(low) if wrap == "clip" else low
    below = np.where(finite[:, None], floor - out, 0.0)
    above = np.where(finite[:, None], out - high, 0.0)
    counts["out-of-range"] = int(((below > 1e-12) | (above > 1e-12)).any(axis=1).sum())
    excursion = float(max(below.max(), above.max(), 0.0))
    # the budget bounds the disc that holds the support: reach^2 times it for square kernels
    counts["over-budget"] = int((stats["texels"] > settings.texel_budget * kernel.reach**2).sum())
    return family, counts, excursion, None


def count(lookups):
    """The counts of at least ``lookups`` footprints, every family x texture x weight source
    x wrap mode alike, over a pool of one process per CPU."""
    combinations = list(itertools.product(FAMILIES, textures(), sources(), WRAPS))
    per_task = math.ceil(lookups / len(combinations))
    tasks = [combo + (per_task, k) for k, combo in enumerate(combinations)]
    started = time.perf_counter()
    with multiprocessing.get_context("spawn").Pool(os.cpu_count() or 1,
                                                   initializer=_setup) as pool:
        outcomes = pool.map(run_task, tasks, chunksize=1)
    counts = dict.fromkeys(COUNTS, 0)
    families = {family: dict.fromkeys(COUNTS, 0) for family in FAMILIES}
    worst, failures = 0.0, []
    for family, found, excursion, failure in outcomes:
        for name in COUNTS:
            counts[name] += found[name]
            families[family][name] += found[name]
        worst = max(worst, excursion)
        if failure:
            failures.append(failure)
    return {"footprints": per_task * len(tasks), "counts": counts, "families": families,
            "per_family": per_task * len(tasks) // len(FAMILIES),
            "largest_excursion": worst, "failures": failures[:10],
            "seconds": time.perf_counter() - started,
            "combinations": [len(FAMILIES), len(textures()), len(sources()), len(WRAPS)]}


def main():
    print("STRESS-COUNTS " + json.dumps(count(int(sys.argv[1]))), flush=True)


if __name__ == "__main__":
    main()
