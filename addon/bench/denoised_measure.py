# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench denoised``' measurements, in this Blender: for each test-6 scene, its regions
(``denoised_masks``, from mask renders cached like the references), its reference (the
node's own look, SVM Linear, at many samples, denoiser off, another seed), then Blender's
node and the converted scene at every sample count, denoiser off and on, each a plain
``render(write_still=True)`` timed after a warm-up and read back from the file it wrote."""

import os
import statistics
import sys
import tempfile

from ..core.metrics import nmse
from . import machine
from .config import REFERENCE_SEED, TEST_SEED
from .denoised_masks import REGION_NAMES, counts, regions
from .denoised_report import print_case
from .denoised_scenes import (GROUNDS, build_coverage, build_ground, build_sunlight,
                              converted_method, ground_textures)
from .errors import BenchError, ConversionFailed
from .metrics import band_bias, denoise_settings_of, summarise_denoised
from .progress import elapsed, progress
from .renders_measure import (cached_render, denoiser_available, load, render_still, run_case,
                              time_renders)
from .renders_report import header_line, jsonable
from .scenes import BAND_NAMES, SVM_LINEAR, make_textures


def scene_masks(name, res, spp):
    """The scene's regions at ``res``, from its view's mask renders at ``spp`` (cached:
    the scenes of one view share them)."""
    view = GROUNDS[name].view

    def cached(kind, build):
        return cached_render(f"denoised_{kind}_{view}_{res}_{spp}", build)

    coverage = cached("coverage", lambda: build_coverage(name, res, spp, REFERENCE_SEED))
    sunlit = cached("sunlit", lambda: build_sunlight(name, res, spp, REFERENCE_SEED, True))
    unshadowed = cached("unshadowed",
                        lambda: build_sunlight(name, res, spp, REFERENCE_SEED, False))
    return regions(coverage, sunlit[..., 0], unshadowed[..., 0], res)


def reference(name, textures, res, spp):
    """The node's own look (Image Texture, Linear, SVM) at ``spp``, denoiser off, the
    references' seed."""
    return cached_render(f"denoised_ref_{name}_{res}_{spp}", lambda: build_ground(
        name, textures, SVM_LINEAR, res, spp, REFERENCE_SEED)[0])


def region_errors(image, truth, masks):
    """NMSE (RGB) over each region; None for a region without pixels."""
    return {region: nmse(image[..., :3], truth[..., :3], masks[region])
            if masks[region].any() else None for region in REGION_NAMES}


def measured_regions(repeats, truth, masks):
    """``run_case``'s measure: the renders timed (wall and CPU seconds, the medians of
    ``repeats``), the last one's file read back, its NMSE over every region and each band's
    mean over the reference's, less 1."""
    bands = {name: masks[name] for name in BAND_NAMES if masks[name].any()}

    def measured(scene, path):
        if os.path.exists(path):
            os.remove(path)  # the frame read back is these renders', never an earlier one's
        result = time_renders(scene, path, repeats, render_still)
        if not os.path.exists(path):
            raise BenchError(f"render(write_still=True) wrote no {path}")
        image = load(path)
        return {"nmse": region_errors(image, truth, masks), **result,
                "cpu_seconds": statistics.median(result["cpu"]),
                "bias": band_bias(image, truth, bands)}
    return measured


def run_scene(args, name, textures, methods, settings, workdir, out):
    tag = f"test 6 {name}"
    progress(f"{tag}: masks and reference")
    masks = scene_masks(name, args.res, args.ref_spp)
    truth = reference(name, textures, args.res, args.ref_spp)
    results = run_case(methods, args.spp,
                       lambda method, spp: build_ground(name, textures, method, args.res, spp,
                                                        TEST_SEED),
                       measured_regions(args.repeats, truth, masks), workdir, tag,
                       warm_denoise=True in settings, denoise_settings=settings,
                       render_call=render_still)
    case = {"about": GROUNDS[name].about, "pixels": counts(masks), "results": results,
            "summary": summarise_denoised(results, SVM_LINEAR.label, methods[1].label,
                                          args.spp, settings, REGION_NAMES)}
    print_case(out, args, name, case, settings)
    out.flush()
    return jsonable(case)


def measure(args, out):
    """Render and measure every scene asked for, each one's tables printed to ``out`` once
    measured. Returns the report --json writes, None if the add-on could not convert."""
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()  # before anything imports OpenImageIO
    from .. import register
    register()
    textures = make_textures(ground_textures())
    methods = [SVM_LINEAR, converted_method(args.preset, args.pass_up_to)]
    denoise = denoiser_available()
    if not denoise:
        progress("OpenImageDenoise is not in this build: the denoiser off only")
    settings = denoise_settings_of(denoise)
    report = {"config": {key: value for key, value in vars(args).items()
                         if key not in ("json", "from_json", "plots", "markdown")},
              "bpy": bpy.app.version_string, "cpus": os.cpu_count(),
              "machine": machine.describe(), "denoiser_available": denoise,
              "seeds": {"tests": TEST_SEED, "references": REFERENCE_SEED},
              "argv": sys.orig_argv, "scenes": {}}
    print(header_line(report), file=out)
    try:
        for name in args.scenes:  # stop in seconds, not after the references, if it fails
            progress(f"checking that {methods[1].label} converts and bakes {name}")
            build_ground(name, textures, methods[1], 8, 1, TEST_SEED)
        with tempfile.TemporaryDirectory() as workdir:
            for name in args.scenes:
                report["scenes"][name] = run_scene(args, name, textures, methods, settings,
                                                   workdir, out)
    except ConversionFailed as error:
        print(f"error: {error}", file=sys.stderr)
        return None
    report["machine"]["load_average_end"] = machine.load_average()
    report["seconds"] = elapsed()
    progress("done")
    return report
