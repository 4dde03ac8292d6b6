# SPDX-License-Identifier: GPL-3.0-or-later
"""BENCHMARK.md's tests 1, 3 and 4, temporal stability and numerical stress, each
returning plain data (JSON-serialisable) for the report (test 2 is ``bench renders``').

Every render is Cycles on the CPU with the OSL shading system where the method needs
it, an emission shader and no bounces; every error is measured against the exact
Gaussian-pixel integral of the analytic scene (``core.exact`` on ``core.synthetic``
footprints, which equal the rendered ones).
"""

import hashlib
import os
import statistics
from dataclasses import replace

import numpy as np

from ..core import exact, filter_spec, osl_atlas
from ..core.metrics import nmse
from . import methods, metrics, scenes
from .errors import BenchError
from .methods import BASELINE, BUILTIN, CONSTANTS

#: The temporal test's Production with its pixel sigma not scaled for the samples.
UNSCALED = "EWA Production, σ not scaled"
#: Textures shown in the crops of the hardest region.
CROP_TEXTURES = ("brick", "zone plate")


class Context:
    """What the tests share: folders, the renderer, baked textures, exact references."""

    def __init__(self, config, work, renderer, log):
        self.config = config
        self.work = work
        self.renderer = renderer
        self.log = log
        self.textures = {}
        self._stack = None

    def texture(self, set_name):
        """{"image", "atlas", "width", "height"} of a texture set, baked once."""
        if set_name not in self.textures:
            self.textures[set_name] = self.bake(set_name, scenes.texture_set_pixels(set_name))
        return self.textures[set_name]

    def bake(self, name, pixels):
        """A texture's linear EXR and mip atlas, named by their pixels' hash (reused
        when a work folder holds them)."""
        folder = os.path.join(self.work, "textures")
        os.makedirs(folder, exist_ok=True)
        digest = hashlib.sha256(np.ascontiguousarray(pixels).tobytes()).hexdigest()[:12]
        image = os.path.join(folder, f"{name}-{digest}.exr")
        atlas = os.path.join(folder, f"{name}-{digest}-mip.exr")
        if not os.path.exists(atlas):
            scenes.write_exr(image, pixels)
            osl_atlas.bake_mip(image, atlas, "repeat", dtype="float")
        return {"image": image, "atlas": atlas, "width": pixels.shape[1],
                "height": pixels.shape[0]}

    def exact(self, plane_view, mask, label):
        """The exact Gaussian-pixel integral (sigma 0.5 px) of every texture at the
        ``mask`` pixels, H x W x textures (zero elsewhere); cached in the work folder."""
        if self._stack is None:
            self._stack = scenes.texture_stack()
        digest = hashlib.sha256(np.ascontiguousarray(plane_view.t0[mask]).tobytes()
                                + np.ascontiguousarray(plane_view.J[mask]).tobytes()
                                + self._stack.tobytes()).hexdigest()[:20]
        path = os.path.join(self.work, "exact", f"{digest}.npy")
        if os.path.exists(path):
            return np.load(path)
        self.log(f"  exact integral: {label}, {int(mask.sum())} pixels")
        truth = np.zeros(mask.shape + (self._stack.shape[2],))
        truth[mask] = exact.exact_filter(self._stack, plane_view.t0[mask], plane_view.J[mask])
        os.makedirs(os.path.dirname(path), exist_ok=True)
        np.save(path + ".tmp.npy", truth)
        os.replace(path + ".tmp.npy", path)
        return truth


def channel(texture):
    """(texture set, channel in its render, channel in the exact stack) of a texture."""
    for set_name, names in scenes.TEXTURE_SETS.items():
        if texture in names:
            return set_name, names.index(texture), scenes.TEXTURES.index(texture)
    raise KeyError(f"unknown texture {texture!r}")


def all_methods():
    return BUILTIN + methods.ewa_presets()


def _method_job(ctx, scene, method, set_name, **keys):
    """A render job of ``method`` on ``scene`` with a texture set. EWA methods are
    resolved for the job's pixel filter and samples as the add-on does, except on
    centre-ray frames (filter width 0.01: tests 1, 3, 4), which measure the Gaussian
    pixel model the exact integral computes."""
    job = dict(scenes.geometry(scene), **dict({"outputs": ["Color"]}, **keys))
    width = job.get("filter_width", 0.01)
    pixel_filter = None if width <= 0.01 else filter_spec.PixelFilter(
        job.get("filter", "GAUSSIAN"), width)
    job.update(methods.job_material(method, ctx.texture(set_name), ctx.work, pixel_filter,
                                    job.get("samples", 1)))
    return job


# -- test 1 and test 3 ------------------------------------------------------------------

def accuracy(ctx):
    """Test 1: every method at 1 spp through pixel centres against the exact integral,
    per band and texture; the photo set's renders are timed (median of the repeats)."""
    config = ctx.config
    res = config.accuracy_resolution
    found = {}
    for scene in config.accuracy_scenes:
        ctx.log(f"test 1: {scene}")
        view = scenes.view(scene, res)
        masks = scenes.bands(view, res)
        truth = ctx.exact(view, masks["all"], f"{scene} {res}^2")
        labelled = {}
        for method in all_methods():
            for set_name in config.texture_sets:
                repeats = config.accuracy_repeats if set_name == "photos" else 1
                labelled[(method.name, set_name)] = _method_job(
                    ctx, scene, method, set_name, resolution=res, samples=1,
                    filter_width=0.01, repeats=repeats)
        rendered = ctx.renderer.render(labelled, f"test 1 {scene}")
        frames = {}
        rows = {}
        for method in all_methods():
            row = {"seconds": rendered[(method.name, "photos")].seconds(), "textures": {}}
            for set_name in config.texture_sets:
                image = rendered[(method.name, set_name)].image()
                for texture in scenes.TEXTURE_SETS[set_name]:
                    _, c, t = channel(texture)
                    got, want = image[:, :, c], truth[:, :, t]
                    frames[(method.name, texture)] = got
                    row["textures"][texture] = {
                        "bands": {band: nmse(got, want, mask)
                                  for band, mask in masks.items()},
                        "psnr": metrics.psnr(got, want, masks["all"]),
                        "ssim": metrics.ssim(got, want, masks["all"]),
                    }
            rows[method.name] = row
        found[scene] = {"methods": rows, "pixels": int(masks["all"].sum()),
                        "crop": _crops(ctx, scene, frames, truth, masks["all"])}
    return found


def _crops(ctx, scene, frames, truth, mask):
    """Crops of the window where the baseline's error is largest, saved for the report
    (``crops-<scene>.npz`` in the work folder: one array per method and texture)."""
    error = sum((frames[(BASELINE, texture)] - truth[:, :, channel(texture)[2]]) ** 2
                for texture in CROP_TEXTURES)
    size = ctx.config.crop_size
    row, col = metrics.hardest_window(error, mask, size)
    window = (slice(row, row + size), slice(col, col + size))
    arrays = {f"exact integral|{t}": truth[:, :, channel(t)[2]][window] for t in CROP_TEXTURES}
    for method in all_methods():
        arrays.update({f"{method.name}|{t}": frames[(method.name, t)][window]
                       for t in CROP_TEXTURES})
    name = f"crops-{scene}.npz"
    np.savez_compressed(os.path.join(ctx.work, name), **arrays)
    return {"row": row, "col": col, "size": size, "file": name}


def weight_sources(ctx):
    """Test 3: Production's frame with each weight source against analytic weights
    (and the exact integral), photo set, all pixels."""
    config = ctx.config
    res = config.accuracy_resolution
    sources = methods.weight_source_methods()
    found = {}
    for scene in config.weight_scenes:
        ctx.log(f"test 3: {scene}")
        view = scenes.view(scene, res)
        mask = scenes.bands(view, res)["all"]
        truth = ctx.exact(view, mask, f"{scene} {res}^2")
        labelled = {m.name: _method_job(ctx, scene, m, "photos", resolution=res, samples=1,
                                        filter_width=0.01)
                    for m in sources}
        rendered = ctx.renderer.render(labelled, f"test 3 {scene}")
        analytic = rendered[sources[0].name].image()
        rows = {}
        for method in sources:
            image = rendered[method.name].image()
            rows[method.name] = {
                texture: {"vs_analytic": nmse(image[:, :, c], analytic[:, :, c], mask),
                          "vs_exact": nmse(image[:, :, c], truth[:, :, t], mask)}
                for texture in scenes.TEXTURE_SETS["photos"]
                for _, c, t in [channel(texture)]}
        found[scene] = rows
    return found


# -- test 4 -----------------------------------------------------------------------------

def cost(ctx):
    """Test 4 on the grazing plane. Per-lookup cost = the slope of render time over
    lookups between 1 and ``cost_spp`` samples, less the slope of the constant-colour
    shader on the same shading system (the rays' own cost): the difference cancels each
    render's fixed cost (scene sync, the OSL shader's optimisation), reported apart.
    CPU and wall-clock time, medians of the interleaved repeats; ratios from CPU time,
    which other work on shared cores does not inflate. Fetches and texels per lookup
    from the shader's debug outputs at 1 spp."""
    config = ctx.config
    res = config.cost_resolution
    ctx.log(f"test 4: grazing {res}^2, {config.cost_repeats} repeats")
    view = scenes.view("grazing", res)
    pixels = int(view.covered.sum())
    timed = tuple(CONSTANTS.values()) + all_methods() + methods.weight_source_methods()[1:]
    labelled = {}

    def high(m):
        """Samples of the second render: enough for a cheap method's slope to stand out."""
        return config.cost_spp if m.is_ewa else config.cost_spp_builtin

    for m in timed:
        for samples in (1, high(m)):
            labelled[(m.name, samples)] = _method_job(ctx, "grazing", m, "photos", resolution=res,
                                                      samples=samples, repeats=config.cost_repeats)
        if m.is_ewa:
            labelled[(m.name, "debug")] = _method_job(
                ctx, "grazing", m, "photos", resolution=res, samples=1, filter_width=0.01,
                outputs=["fetches", "texels"])
    rendered = ctx.renderer.render(labelled, "test 4")

    def slope(m, clock):
        return (rendered[(m.name, high(m))].seconds(clock=clock)
                - rendered[(m.name, 1)].seconds(clock=clock)) / (pixels * (high(m) - 1))

    def spread(m, clock):
        """How far the repeats scatter, per lookup: the resolution of the slope."""
        k = 1 if clock == "cpu" else 0
        ranges = [max(t[k] for t in rendered[(m.name, n)].times["Color"])
                  - min(t[k] for t in rendered[(m.name, n)].times["Color"]) for n in (1, high(m))]
        return sum(ranges) / (pixels * (high(m) - 1))

    def rays(m, clock):
        """The per-sample cost of the constant colour on the method's shading system."""
        return slope(CONSTANTS[m.uses_osl], clock)

    baseline = next(m for m in BUILTIN if m.name == BASELINE)
    baseline_cost = slope(baseline, "cpu") - rays(baseline, "cpu")
    mask = scenes.interior(view.covered)
    rows = {}
    for m in timed:
        row = {"spp": high(m), "texels_mean": m.texels, "texels_p99": m.texels,
               "fetches_mean": None, "fetches_p99": None}
        for clock in ("cpu", "wall"):
            row[clock] = {
                "seconds_1spp": rendered[(m.name, 1)].seconds(clock=clock),
                "seconds": rendered[(m.name, high(m))].seconds(clock=clock),
                "fixed_seconds": (rendered[(m.name, 1)].seconds(clock=clock)
                                  - slope(m, clock) * pixels),
                "ns_per_lookup": (slope(m, clock) - rays(m, clock)) * 1e9,
                "ns_noise": (spread(m, clock) + spread(CONSTANTS[m.uses_osl], clock)) * 1e9,
                "ray_ns": rays(m, clock) * 1e9}
        row["ratio"] = (slope(m, "cpu") - rays(m, "cpu")) / baseline_cost
        row["times"] = {"1": rendered[(m.name, 1)].times["Color"],
                        str(high(m)): rendered[(m.name, high(m))].times["Color"]}
        if m.is_ewa:
            debug = rendered[(m.name, "debug")]
            fetches = debug.image("fetches")[:, :, 0][mask]
            texels = debug.image("texels")[:, :, 0][mask]
            row.update(fetches_mean=float(fetches.mean()),
                       fetches_p99=float(np.percentile(fetches, 99)),
                       texels_mean=float(texels.mean()),
                       texels_p99=float(np.percentile(texels, 99)))
        rows[m.name] = row
    return {"resolution": res, "pixels": pixels, "repeats": config.cost_repeats, "methods": rows}


# -- temporal stability -----------------------------------------------------------------

def temporal(ctx):
    """The grazing plane's camera dolly at ``dolly_spp`` with a Gaussian pixel filter of
    width 2 (sigma 0.5 px, the exact reference's): flicker (metrics.flicker) and mean
    NMSE per method and texture, against the exact integral of every frame."""
    config = ctx.config
    res, frames = config.dolly_resolution, config.dolly_frames
    ctx.log(f"temporal: {frames} frames, {res}^2 x {config.dolly_spp} spp")
    path = scenes.dolly_path(frames)
    views = [scenes.view("grazing", res, location) for location in path]
    mask = np.logical_and.reduce([scenes.bands(v, res)["all"] for v in views])
    truths = [ctx.exact(v, mask, f"dolly frame {k}") for k, v in enumerate(views)]
    # Production also with the whole pixel per sample (sample scale 1)
    shown = [(m.name, m) for m in all_methods()]
    production = next(m for m in all_methods() if m.name == "EWA Production")
    shown.append((UNSCALED, replace(production, settings=dict(production.settings,
                                                              sample_scale=1.0))))
    labelled = {(name, s): _method_job(ctx, "grazing", m, s, resolution=res,
                                       samples=config.dolly_spp, filter_width=2.0, seed=0,
                                       camera_path=path)
                for name, m in shown for s in config.texture_sets}
    rendered = ctx.renderer.render(labelled, "temporal")
    rows = {}
    for name, _ in shown:
        rows[name] = {}
        for texture in scenes.TEXTURES:
            set_name, c, t = channel(texture)
            if set_name not in config.texture_sets:
                continue
            got = [rendered[(name, set_name)].image(frame=k)[:, :, c] for k in range(frames)]
            want = [truth[:, :, t] for truth in truths]
            rows[name][texture] = {
                "flicker": metrics.flicker(got, want, mask),
                "nmse": statistics.mean(nmse(g, w, mask) for g, w in zip(got, want)),
            }
    return {"frames": frames, "resolution": res, "spp": config.dolly_spp,
            "distance": scenes.DOLLY_DISTANCE, "pixels": int(mask.sum()), "methods": rows}


# -- numerical stress -------------------------------------------------------------------

def shader_stress(ctx):
    """tests/test_shader.py's stress scenes with Production's settings on a texture whose
    every texel is well above black: per case, pixels that are not finite, outside the
    texture's range, magenta (Cycles' error colour), or weighted more texels than the
    budget."""
    config = ctx.config
    ctx.log("stress: shader scenes")
    lifted = 0.1 + 0.8 * scenes.texture_pixels("brick")
    texture = ctx.bake("lifted-brick", lifted)
    low, high = float(lifted.min()), float(lifted.max())
    production = next(m for m in methods.ewa_presets() if m.name == "EWA Production")
    budget = production.settings["texel_budget"]
    labelled = {}
    for case, changes in scenes.STRESS.items():
        job = dict(scenes.STRESS_BASE, resolution=config.stress_resolution,
                   outputs=["Color"] if "bake" in changes else ["Color", "texels"], **changes)
        job.update(methods.job_material(production, texture, ctx.work))
        labelled[case] = job
    rendered = ctx.renderer.render(labelled, "stress scenes")
    rows = {}
    for case, changes in scenes.STRESS.items():
        color = rendered[case].image("Color")[:, :, :3]
        if "bake" in changes:
            covered = np.ones(color.shape[:2], bool)
            over = 0
        else:
            texels = rendered[case].image("texels")[:, :, 0]
            covered = texels > 0
            over = int((texels[covered] > budget).sum())
        values = color[covered]
        finite = np.isfinite(values).all(axis=1)
        outside = ((values < low - 1e-4) | (values > high + 1e-4)).any(axis=1) & finite
        magenta = (values[:, 0] > 0.9) & (values[:, 1] < 0.1) & (values[:, 2] > 0.9)
        rows[case] = {"pixels": int(covered.sum()), "non_finite": int((~finite).sum()),
                      "out_of_range": int(outside.sum()), "magenta": int(magenta.sum()),
                      "over_budget": over}
    return {"resolution": config.stress_resolution, "budget": budget, "cases": rows}


def stress(ctx):
    """Numerical stress: random footprints through the NumPy path (``numpy_stress``) and
    the shader's stress scenes."""
    return {"numpy": numpy_stress(ctx), "shader": shader_stress(ctx)}


#: The NumPy stress, run as a module of its own process.
NUMPY_STRESS = "ewa_texture_filter.bench.numpy_stress"


def numpy_stress(ctx):
    """``numpy_stress``'s counts for ``stress_footprints`` random footprints, cached in the
    work folder by the count and the module's source. Run in its own process: its worker
    pool re-imports the main module, which must not be this command."""
    import json
    import subprocess
    import sys

    module = os.path.join(os.path.dirname(os.path.abspath(__file__)), "numpy_stress.py")
    digest = hashlib.sha256(str(ctx.config.stress_footprints).encode())
    with open(module, "rb") as handle:
        digest.update(handle.read())
    cached = os.path.join(ctx.work, f"numpy-stress-{digest.hexdigest()[:16]}.json")
    if os.path.exists(cached):
        with open(cached, encoding="utf-8") as handle:
            return json.load(handle)
    ctx.log(f"stress: {ctx.config.stress_footprints} random footprints (NumPy, {NUMPY_STRESS})")
    result = subprocess.run([sys.executable, "-m", NUMPY_STRESS,
                             str(ctx.config.stress_footprints)], capture_output=True, text=True)
    if result.returncode != 0 or "STRESS-COUNTS " not in result.stdout:
        raise BenchError(f"NumPy stress ({NUMPY_STRESS}) failed (exit {result.returncode}): "
                         f"{result.stderr[-2000:]}")
    counts = json.loads(result.stdout.split("STRESS-COUNTS ")[1].splitlines()[0])
    with open(cached + ".tmp", "w", encoding="utf-8") as handle:
        json.dump(counts, handle)
    os.replace(cached + ".tmp", cached)
    return counts
