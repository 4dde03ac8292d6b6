# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench renders``' measurements, in this Blender: every method at every sample count
of tests 2 and 5, each render timed after a warm-up, its NMSE over the covered pixels
against a reference of another seed (rendered once, then cached); 5.2's texture cache
measured by a bpy 5.2 process (``texture_cache_job.py``)."""

import json
import os
import re
import statistics
import sys
import tempfile
import time

import numpy as np

from ..core.metrics import nmse
from . import machine
from .config import COVERED_ALPHA, REFERENCE_SEED, TEST_SEED
from .errors import ConversionFailed
from .metrics import band_bias, denoise_settings_of, result_of, summarise_lit, summarise_test2
from .progress import elapsed, progress
from .renders_report import header_line, jsonable, print_lit_case, print_test2_case
from .scenes import (CACHE, LIT_MATERIALS, SVM_LINEAR, TEXTURE_CACHE, USER_REFERENCE,
                     build_lit, build_test2, make_textures, plane_bands, user_methods)

#: The script a bpy 5.2 process runs for 5.2's texture cache.
TEXTURE_CACHE_JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)),
                                 "texture_cache_job.py")


def render(scene, path):
    """Render and save the frame; returns (wall, CPU) seconds of the render call alone
    (CPU time, summed over this process's threads, is less disturbed by other processes)."""
    import bpy
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    bpy.data.images["Render Result"].save_render(filepath=path, scene=scene)
    return wall, cpu


def render_still(scene, path):
    """A plain F12 with the file written, as a user renders: ``render(write_still=True)``
    writes what the render makes (the compositor's result where the scene composites) to
    ``path``; returns (wall, CPU) seconds of the call, whatever runs inside it counted."""
    import bpy
    scene.render.filepath = path
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - wall, time.process_time() - cpu


def load(path):
    import OpenImageIO as oiio
    return oiio.ImageBuf(path).get_pixels(oiio.FLOAT).astype(np.float64)


def warm_up(scene, path, denoise, same_samples=False, render_call=render):
    """One render of the same scene before the timed ones: it compiles the shaders and
    loads the images (and the denoiser) that every later render reuses. At 1 spp, cheap,
    unless ``same_samples``: the add-on builds a material for the sample count it
    renders at (the node path's probes at 1 spp, the node's read beyond), so a converted
    scene warms up at its own count, or its first timed render would rebuild it."""
    samples, denoising = scene.cycles.samples, scene.cycles.use_denoising
    scene.cycles.samples, scene.cycles.use_denoising = (samples if same_samples else 1), denoise
    render_call(scene, path)
    scene.cycles.samples, scene.cycles.use_denoising = samples, denoising


def megabytes(stats):
    """The device memory in a Cycles status line ("Mem: 12.34M | Sample 3/16"), in MB;
    None where the line has none."""
    found = re.search(r"Mem:\s*([0-9.]+)([KMGT])", stats)
    if found is None:
        return None
    return float(found.group(1)) * {"K": 1e-3, "M": 1.0, "G": 1e3, "T": 1e6}[found.group(2)]


def process_status_mb(field):
    """A /proc/self/status field (VmRSS, VmHWM) in MB; None off Linux."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _reset_peak_rss():
    """Start the process's peak resident memory (VmHWM) again from what it holds now
    (Linux: /proc/self/clear_refs); False where it cannot."""
    try:
        with open("/proc/self/clear_refs", "w") as refs:
            refs.write("5")
        return True
    except OSError:
        return False


def peak_memory(call):
    """(``call()``'s result, the most device memory Cycles reported during it in MB, the
    process's peak resident memory during it above what it held before, in MB or None):
    Cycles' is the render's textures, geometry and film as it holds them, every view
    layer's; the process's adds Blender's render result, compositor and the add-on."""
    import bpy
    seen = []
    before = process_status_mb("VmRSS") if _reset_peak_rss() else None

    def record(stats, *_):
        mb = megabytes(str(stats))
        if mb is not None:
            seen.append(mb)
    bpy.app.handlers.render_stats.append(record)
    try:
        result = call()
    finally:
        bpy.app.handlers.render_stats.remove(record)
    peak = process_status_mb("VmHWM") if before is not None else None
    return result, max(seen, default=None), (None if peak is None else peak - before)


def time_renders(scene, path, repeats, render_call=render):
    """``repeats`` renders of the scene (the same seed renders the same image) into
    ``path``: the median wall seconds, every render's wall and CPU seconds, the most
    device memory Cycles reported and the process's peak above its memory before (MB)."""
    times, memory, process = peak_memory(
        lambda: [render_call(scene, path) for _ in range(repeats)])
    walls = [wall for wall, _ in times]
    return {"seconds": statistics.median(walls), "wall": walls, "cpu": [cpu for _, cpu in times],
            "memory_mb": memory, "process_peak_mb": process}


def timed(scene, path, repeats, reference, mask, bands=None, regions=None):
    """NMSE (RGB, over ``mask``) and timings of `repeats` renders; with ``bands``
    ({name: mask}) each band's mean over the reference's, less 1; with ``regions``
    ({name: mask}) the NMSE over each."""
    timing = time_renders(scene, path, repeats)
    image = load(path)
    result = {"nmse": nmse(image[..., :3], reference[..., :3], mask), **timing}
    if bands:
        result["bias"] = band_bias(image, reference, bands)
    if regions:
        result["regions"] = {name: nmse(image[..., :3], reference[..., :3], region)
                             for name, region in regions.items()}
    return result


def test2_regions(reference):
    """Test 2's regions besides the covered pixels: the whole frame, and the silhouettes
    (pixels the surface covers in part: its edges against the transparent film), where the
    frame has any."""
    alpha = reference[..., 3]
    silhouettes = (alpha > 1.0 - COVERED_ALPHA) & (alpha <= COVERED_ALPHA)
    regions = {"frame": np.ones(alpha.shape, dtype=bool)}
    if silhouettes.any():
        regions["silhouettes"] = silhouettes
    return regions


def reference_path(name):
    """Where the cache keeps the reference render ``name``."""
    return os.path.join(CACHE, f"{name}.exr")


def cached_render(name, build):
    """A reference render from the cache, rendered (and cached) if missing."""
    path = reference_path(name)
    if not os.path.exists(path):
        progress(f"reference {name}")
        partial = os.path.join(CACHE, f"{name}.partial.exr")
        render(build(), partial)
        os.replace(partial, path)
    return load(path)


#: Test 2's references: what each point-samples or interpolates, and the method making it.
TEST2_REFERENCES = {"linear": SVM_LINEAR, "closest": USER_REFERENCE}


def test2_reference_name(scene_name, texture_name, res, spp, kind="closest"):
    prefix = "ref" if kind == "closest" else f"ref_{kind}"
    return f"{prefix}_{scene_name}_{texture_name}_{res}_{spp}"


def test2_reference(scene_name, texture_name, textures, res, spp, kind="closest"):
    """Test 2's reference at many samples, another seed than the test renders: the
    texture point-sampled (``kind`` "closest", SVM Closest: BENCHMARK's) or the node's own
    look ("linear", SVM Linear: what a converted Linear node converges to, 8-bit sRGB
    texels blended encoded included)."""
    return cached_render(
        test2_reference_name(scene_name, texture_name, res, spp, kind),
        lambda: build_test2(scene_name, textures[texture_name], TEST2_REFERENCES[kind], res,
                            spp, REFERENCE_SEED)[0])


def lit_reference(material, textures, res, spp):
    """Test 5's reference: point-sampled at many samples, adaptive sampling and the
    denoiser off, another seed than the test renders."""
    return cached_render(
        f"ref_lit_{material}_{res}_{spp}",
        lambda: build_lit(textures, USER_REFERENCE, res, spp, REFERENCE_SEED,
                          adaptive=False, material=material, reference=True)[0])


def check_conversion(args, textures, methods):
    """Convert and bake a tiny version of every scene material with each preset first, so
    an add-on that cannot convert stops the run in seconds rather than after the
    references; the bakes it makes are cached for the real runs."""
    for method in (m for m in methods if m.is_ewa):
        progress(f"checking that {method.label} converts and bakes")
        if not args.lit_only:
            for texture_name in args.textures:
                build_test2("grazing", textures[texture_name], method, 8, 1, TEST_SEED)
        if not args.no_lit:
            for material in args.lit_materials:
                build_lit(textures, method, 8, 1, TEST_SEED, adaptive=True, material=material)


def run_case(methods, spps, build, measured, workdir, tag, warm_denoise=False,
             denoise_settings=(False,), render_call=render):
    """Every method at every spp, one spp at a time for all methods (on a shared machine
    a change of load then falls between spp, not between methods): build the scene as a
    user would (the spp set before converting), warm up, then ``measured(scene, path)``
    for each denoiser setting (its renders into ``path`` timed, their errors taken).
    Returns {label: {"spp": {spp: {denoise: result}}, "convert_seconds": {spp: s}}}."""
    results = {}
    for spp in spps:
        for method in (m for m in methods if m.other_bpy is None):
            entry = results.setdefault(method.label, {"spp": {}, "convert_seconds": {}})
            progress(f"{tag}: {method.label}, {spp} spp")
            scene, convert_seconds = build(method, spp)
            if convert_seconds is not None:
                entry["convert_seconds"][spp] = convert_seconds
            path = os.path.join(workdir, "frame.exr")
            warm_up(scene, path, warm_denoise, same_samples=method.is_ewa,
                    render_call=render_call)
            by_denoise = entry["spp"].setdefault(spp, {})
            for denoise in denoise_settings:
                scene.cycles.use_denoising = denoise
                by_denoise[denoise] = measured(scene, path)
    return results


def run_test2(args, textures, methods, workdir, out):
    """Test 2 for every scene and texture asked for: one table each, as it is measured."""
    report = {}
    for scene_name in args.scenes:
        for texture_name in args.textures:
            tag = f"test 2 {scene_name}/{texture_name}"
            reference = test2_reference(scene_name, texture_name, textures, args.res,
                                        args.ref_spp, args.reference)
            mask = reference[..., 3] > COVERED_ALPHA

            def build(method, spp, scene_name=scene_name, texture_name=texture_name):
                return build_test2(scene_name, textures[texture_name], method, args.res, spp,
                                   TEST_SEED)

            regions = test2_regions(reference)
            results = run_case(methods, args.spp, build,
                               lambda scene, path, reference=reference, mask=mask,
                               regions=regions: timed(scene, path, args.repeats, reference,
                                                      mask, regions=regions),
                               workdir, tag)
            if TEXTURE_CACHE in methods:
                results[TEXTURE_CACHE.label] = texture_cache_results(
                    args, scene_name, texture_name, textures, results, tag)
            key = f"{scene_name}/{texture_name}"
            case = {"covered_pixels": int(mask.sum()),
                    "region_pixels": {name: int(region.sum()) for name, region in regions.items()},
                    "results": results,
                    "summary": summarise_test2(results, methods, args.spp)}
            print_test2_case(out, args, key, case, methods)
            out.flush()
            report[key] = jsonable(case)
    return report


def texture_cache_results(args, scene_name, texture_name, textures, results, tag):
    """5.2's texture cache on one test-2 case, rendered by a bpy 5.2 process (``--bpy52``)
    beside SVM Linear there: its NMSE as measured, its seconds as its ratio to that SVM
    Linear times SVM Linear's seconds here (so one machine's clock and one Blender's
    overheads set every time of the table)."""
    import subprocess
    progress(f"{tag}: {TEXTURE_CACHE.label} (bpy 5.2 process)")
    reference = reference_path(test2_reference_name(scene_name, texture_name, args.res,
                                                    args.ref_spp, args.reference))
    job = {"scene": scene_name, "texture": textures[texture_name], "res": args.res,
           "spp": args.spp, "repeats": args.repeats, "reference": reference}
    done = subprocess.run([args.bpy52, TEXTURE_CACHE_JOB, json.dumps(job)],
                          stdout=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise ConversionFailed(f"the bpy 5.2 process ({args.bpy52}) failed: exit {done.returncode}")
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    entry = {"spp": {}, "convert_seconds": {}, "bpy": measured["bpy"]}
    for spp in args.spp:
        there = measured["spp"][str(spp)]
        here = result_of(results, SVM_LINEAR.label, spp)["seconds"]
        ratio = there["cache"]["seconds"] / there["svm_linear"]["seconds"]
        entry["spp"][spp] = {False: {"nmse": there["cache"]["nmse"], "seconds": ratio * here,
                                     "ratio_to_svm_linear": ratio,
                                     "measured_there": there}}
    return entry


def denoiser_available():
    import _cycles
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def run_lit(args, textures, methods, workdir, out, material):
    """Test 5 with ``material``: every method at the lit spp, denoiser off and on, against a
    reference with adaptive sampling and the denoiser off."""
    denoise = denoiser_available()
    if not denoise:
        progress("OpenImageDenoise is not in this build: test 5 runs with the denoiser off only")
    denoise_settings = denoise_settings_of(denoise)
    reference = lit_reference(material, textures, args.res, args.ref_spp)
    # the plane covers the same pixels as in test 2's grazing scene, whose film is transparent
    mask = test2_reference("grazing", "brick", textures, args.res,
                           args.ref_spp)[..., 3] > COVERED_ALPHA

    def build(method, spp):
        return build_lit(textures, method, args.res, spp, TEST_SEED, adaptive=True,
                         material=material)

    bands = plane_bands(mask, args.res)
    results = run_case(methods, args.lit_spp, build,
                       lambda scene, path: timed(scene, path, args.repeats, reference, mask, bands),
                       workdir, f"test 5 lit {material}", warm_denoise=denoise,
                       denoise_settings=denoise_settings)
    lit = {"denoiser_available": denoise, "plane_pixels": int(mask.sum()), "results": results,
           "about": LIT_MATERIALS[material],
           **summarise_lit(results, methods, args.lit_spp, denoise_settings)}
    print_lit_case(out, args, material, lit, methods)
    return jsonable(lit)


def measure(args, out):
    """Render and measure everything asked for, each table printed to `out` once measured.
    Returns the report --json writes, None if the add-on could not convert a material."""
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()  # before anything imports OpenImageIO
    from .. import register
    register()
    textures = make_textures()
    methods = user_methods(args.presets, texture_cache=bool(args.bpy52) and not args.lit_only)
    report = {"config": {key: value for key, value in vars(args).items()
                         if key not in ("json", "from_json", "plots", "markdown")},
              "bpy": bpy.app.version_string, "cpus": os.cpu_count(),
              "machine": machine.describe(), "seeds": {"tests": TEST_SEED,
                                                       "references": REFERENCE_SEED},
              "argv": sys.orig_argv}
    print(header_line(report), file=out)
    try:
        check_conversion(args, textures, methods)
        with tempfile.TemporaryDirectory() as workdir:
            if not args.lit_only:
                report["test2"] = run_test2(args, textures, methods, workdir, out)
            if not args.no_lit:
                report["lit"] = {material: run_lit(
                    args, textures, [m for m in methods if m.other_bpy is None], workdir, out,
                    material) for material in args.lit_materials}
    except ConversionFailed as error:
        print(f"error: {error}", file=sys.stderr)
        return None
    report["seconds"] = elapsed()
    progress("done")
    return report
