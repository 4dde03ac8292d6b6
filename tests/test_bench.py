# SPDX-License-Identifier: GPL-3.0-or-later
"""``python -m ewa_texture_filter bench``: its measures, its claim checks, and the quick
mode end to end (Blender in subprocesses, a few minutes on 2 cores)."""

import copy
import glob
import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from ewa_texture_filter.bench import (config, denoised_report, methods, metrics, plots,
                                      renders_report, report, scenes)
from ewa_texture_filter.core import filter_spec
from ewa_texture_filter.core.metrics import nmse

DOCS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs")


def test_nmse_and_psnr_over_the_mask_only():
    truth = np.full((4, 4), 0.5)
    image = truth.copy()
    image[0, 0] = 10.0  # outside the mask: must not count
    image[3, 3] = 0.6
    mask = np.zeros((4, 4), bool)
    mask[2:, 2:] = True
    assert nmse(image, truth, mask) == pytest.approx(0.1**2 / (4 * 0.25))
    assert metrics.psnr(image, truth, mask) == pytest.approx(10 * math.log10(1 / (0.01 / 4)))
    assert metrics.psnr(truth, truth, mask) == math.inf


def test_nmse_is_normalised_by_its_second_argument_the_reference():
    reference = np.array([[1.0, 2.0], [2.0, 9.0]], dtype=np.float32)
    image = np.array([[1.0, 2.0], [3.0, 0.0]], dtype=np.float32)
    mask = np.array([[True, True], [True, False]])
    assert nmse(image, reference, mask) == pytest.approx(1 / 9)
    assert nmse(reference, image, mask) == pytest.approx(1 / 14)
    assert nmse(image, reference) == pytest.approx(82 / 90)  # no mask: every pixel
    assert isinstance(nmse(image, reference), float)


def test_flicker_ignores_a_constant_bias_and_sees_alternation():
    rng = np.random.default_rng(0)
    truths = rng.uniform(0.2, 0.8, (6, 8, 8))
    mask = np.ones((8, 8), bool)
    assert metrics.flicker(truths + 0.1, truths, mask) == pytest.approx(0.0, abs=1e-12)
    shimmer = truths + 0.05 * (-1.0) ** np.arange(6)[:, None, None]
    assert metrics.flicker(shimmer, truths, mask) == pytest.approx(0.1)
    with pytest.raises(ValueError, match="two or more frames"):
        metrics.flicker(truths[:1], truths[:1], mask)


def test_hardest_window_finds_the_planted_error_inside_the_mask():
    error = np.zeros((40, 40))
    error[20:26, 5:11] = 1.0
    error[0:6, 0:6] = 5.0  # larger, but outside the mask
    mask = np.ones((40, 40), bool)
    mask[:8, :8] = False
    assert metrics.hardest_window(error, mask, 6) == (20, 5)
    with pytest.raises(ValueError, match="no 30 x 30 window"):
        metrics.hardest_window(error, np.eye(40, dtype=bool), 30)


def test_first_reaching_and_the_sample_policy():
    assert metrics.first_reaching([1, 2, 4], [30.0, 39.9, 40.0], 40.0) == 4
    assert metrics.first_reaching([1, 2, 4], [30.0, 31.0, 32.0], 40.0) is None
    production = next(m for m in methods.ewa_presets() if m.name == "EWA Production")
    texture = {"image": "t.exr", "atlas": "t-mip.exr", "width": 8, "height": 8}
    # centre-ray frames measure the Gaussian pixel model; test 2 renders as the add-on does
    centre = methods.job_material(production, texture, ".")["shader"]
    assert (centre["kernel"], centre["radius"], centre["kernel_scale"]) == (0, 1.5, 1.0)
    user = methods.job_material(production, texture, ".",
                                filter_spec.PixelFilter("BLACKMAN_HARRIS", 1.5), 64)["shader"]
    assert (user["kernel"], user["radius"], user["kernel_scale"]) == (2, 1.5, 0.25)


def test_zone_plate_sweeps_up_to_the_nyquist_limit():
    plate = scenes.float_zone_plate(512)
    assert plate.shape == (512, 512) and plate.min() >= 0.0 and plate.max() <= 1.0
    assert plate[256, 256] == pytest.approx(1.0, abs=1e-3)
    # the local frequency |x| / 512 cycles per texel: flat at the centre, about half a
    # cycle per texel (the Nyquist limit) along the edges
    assert np.abs(np.diff(plate[256, 250:262])).max() < 0.01
    edge = plate[256, :32].astype(np.float64)
    spectrum = np.abs(np.fft.rfft(edge - edge.mean()))
    assert np.fft.rfftfreq(32)[np.argmax(spectrum)] > 0.4
    assert np.array_equal(plate, plate[::-1, ::-1])


def _results(production=1e-5, baseline=1e-2, fast=1e-4, reference=1e-7, stress=0):
    """The parts of a run's results the claim check reads."""
    rows = {name: {"textures": {t: {"bands": {"all": value}} for t in ("brick", "zone plate")}}
            for name, value in ((report.PRODUCTION, production), (report.BASELINE, baseline),
                                (report.FAST, fast), (report.REFERENCE, reference))}
    counts = {"pixels": 100, **{name: 0 for name in report.STRESS_COUNTS}}
    counts["non_finite"] = stress
    return {"config": config.QUICK.as_dict(),
            "accuracy": {scene: {"methods": copy.deepcopy(rows)}
                         for scene in ("grazing", "tunnel")},
            "stress": {"shader": {"cases": {"uv scale 1e6": counts}}, "numpy": None}}


def test_claims_hold_on_good_results_and_break_on_each_fault():
    assert report.broken_claims(_results()) == []
    weak = report.broken_claims(_results(production=1e-3, fast=5e-3))
    assert len(weak) == 4 and all("is not 30x below" in line for line in weak)
    disordered = report.broken_claims(_results(fast=1e-6))
    assert len(disordered) == 4 and all("not in that order" in line for line in disordered)
    assert report.broken_claims(_results(stress=3)) == [
        "shader stress uv scale 1e6: 3 pixels non_finite"]
    numpy_bad = _results()
    numpy_bad["stress"]["numpy"] = {"counts": {"non-finite": 0, "errors": 7}}
    assert report.broken_claims(numpy_bad) == ["NumPy stress: 7 footprints errors"]


def test_quick_mode_end_to_end(tmp_path):
    """The CI run: exit 0, the report with every section and figure, the accuracy
    ordering the report claims, and a report rewritten from results.json alone."""
    out, work = tmp_path / "out", tmp_path / "work"
    command = [sys.executable, "-m", "ewa_texture_filter", "bench", "--quick", "-o", str(out),
               "--work", str(work)]
    result = subprocess.run(command, capture_output=True, text=True, cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    text = (out / "benchmarks.md").read_text(encoding="utf-8")
    for heading in ("## Machine", "## Conclusions", "## Test 1: filter accuracy",
                    "## Test 2: time to quality", "## Test 3: weight-source fidelity",
                    "## Test 4: cost", "## Temporal stability", "## Numerical stress"):
        assert heading in text, heading
    assert "**All hold in this run.**" in text
    for scene in config.QUICK.accuracy_scenes:
        for name in (f"bench-{scene}.png", f"bench-crops-{scene}.png"):
            assert (out / "images" / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            assert f"(images/{name})" in text
    results = json.loads((work / "results.json").read_text(encoding="utf-8"))
    for scene in config.QUICK.claim_scenes:
        for texture in scenes.TEXTURES:
            errors = {name: report._nmse(results, scene, name, texture)
                      for name in (report.PRODUCTION, report.BASELINE, report.FAST,
                                   report.REFERENCE)}
            assert errors[report.PRODUCTION] * 30 < errors[report.BASELINE], (scene, texture,
                                                                              errors)
            assert errors[report.REFERENCE] <= errors[report.PRODUCTION] <= errors[report.FAST]
    assert all(counts[c] == 0 for counts in results["stress"]["shader"]["cases"].values()
               for c in report.STRESS_COUNTS)
    os.remove(out / "benchmarks.md")
    again = subprocess.run(command + ["--report-only"], capture_output=True, text=True,
                           cwd=tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    assert (out / "benchmarks.md").read_text(encoding="utf-8") == text


def test_report_only_without_a_work_folder_is_one_clear_error(tmp_path):
    result = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "bench",
                             "--report-only", "-o", str(tmp_path)],
                            capture_output=True, text=True)
    assert result.returncode == 1
    assert result.stderr.strip() == ("error: --report-only needs --work, the folder of an "
                                     "earlier run")
    assert not (tmp_path / "benchmarks.md").exists()


def test_bench_renders_rewrites_its_report_from_the_numbers_alone(tmp_path):
    """``bench renders --from-json``: the committed run's tables, plots and acceptance
    checks again, without rendering (5.2's texture cache among the built-ins)."""
    import subprocess
    import sys
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    document = tmp_path / "user.md"
    done = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "bench", "renders",
                           "--from-json", os.path.join(root, "docs", "user-renders.json"),
                           "--markdown", str(document)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "| 5.2 texture cache |" in done.stdout
    text = document.read_text(encoding="utf-8")
    assert "## Acceptance" in text and "bench renders" in text
    with open(os.path.join(root, "docs", "user-renders.json"), encoding="utf-8") as handle:
        report = json.load(handle)
    plots = len(report["test2"]) + len(report.get("lit", {}))
    # named after the page: the 128², 512² and lit pages share docs/images
    assert len(list((tmp_path / "images").glob("user-*.png"))) == plots >= 6
    assert "(images/user-grazing-brick.png)" in text


def _renders_case(best, ours):
    """A ``bench renders`` test-2 case: the best built-in's and Production's (seconds,
    how) at both thresholds, as ``summarise_test2`` stores them."""
    summary = {"time_to": {"EWA Production": {}}, "best_built_in": {},
               "ratio_to_best": {"EWA Production": {}}}
    for key in ("1e-03", "1e-04"):
        summary["time_to"]["EWA Production"][key] = {"seconds": ours[0], "how": ours[1]}
        summary["best_built_in"][key] = {"method": "SVM Linear" if best[0] else None,
                                         "seconds": best[0], "how": best[1]}
        summary["ratio_to_best"]["EWA Production"][key] = metrics.ratio_to(ours, best)
    spp = {1: {False: {"nmse": 2e-5}}}
    return {"summary": summary, "results": {"EWA Production": {"spp": spp},
                                            "SVM Linear": {"spp": {1: {False: {"nmse": 0.2}}}}}}


def test_test2_is_the_renders_bench_summarised_beside_the_report(tmp_path):
    """benchmarks.md's test 2 comes from the ``bench renders`` JSON beside it: the best
    built-in's time, Production's and their ratio per case, and a conclusion that counts
    the cases no built-in reaches; without the JSON it says how to make it."""
    found = {"config": {"res": 128, "spp": [1, 4], "ref_spp": 4096, "repeats": 3}, "bpy": "5.0.1",
             "machine": {"load_average_start": 0.5},
             "test2": {"grazing/brick": _renders_case((0.2, "interpolated"), (0.1, "at most")),
                       "grazing/zoneplate": _renders_case((None, "not reached"),
                                                          (0.1, "at most"))}}
    (tmp_path / "user-renders.json").write_text(json.dumps(renders_report.jsonable(found)),
                                               encoding="utf-8")
    renders = report.load_renders(str(tmp_path))
    text = report._test2(renders)
    assert "| grazing, brick | 0.200 (SVM Linear) | ≤0.100 | ≤0.50× |" in text
    assert "| grazing, zoneplate | none reaches it | ≤0.100 | no built-in does |" in text
    assert "[user-renders.md](user-renders.md)" in text
    (line,) = report._test2_conclusions(renders)
    assert "at 0.50× the best built-in's time where a built-in reaches it (1 of 2 cases), " \
           "reached by it alone in 1 more" in line
    assert "bench renders --json" in report._test2(report.load_renders(str(tmp_path / "none")))


@pytest.mark.parametrize("run", sorted(os.path.basename(path)[:-len(".json")] for path in
                                       glob.glob(os.path.join(DOCS, "user-renders*.json"))))
def test_committed_renders_pages_are_what_their_json_makes(tmp_path, run):
    """docs/user-renders*.md is ``bench renders --from-json`` of the JSON beside it (``bench
    denoised``' for user-renders-denoised), byte for byte (the plots' links named as
    ``--markdown`` names them; the plots are not drawn)."""
    with open(os.path.join(DOCS, f"{run}.json"), encoding="utf-8") as handle:
        found = renders_report.restored(json.load(handle))
    page = tmp_path / f"{run}.md"
    if run == "user-renders-denoised":
        denoised_report.write_markdown(str(page), found, plots.denoised_plot_paths(
            found, str(tmp_path / "images"), run))
    else:
        renders_report.write_markdown(str(page), found, plots.ladder_plot_paths(
            found, str(tmp_path / "images"), run))
    with open(os.path.join(DOCS, f"{run}.md"), encoding="utf-8") as handle:
        assert page.read_text(encoding="utf-8") == handle.read()


def test_committed_benchmarks_page_summarises_the_committed_renders_runs():
    """docs/benchmarks.md's test 2 and its conclusions are what the JSON beside it makes."""
    renders = report.load_renders(DOCS)
    assert len(renders) == len(report.RENDERS_RUNS)
    with open(os.path.join(DOCS, "benchmarks.md"), encoding="utf-8") as handle:
        committed = handle.read()
    assert report._test2(renders) in committed
    for line in report._test2_conclusions(renders):
        assert line in committed


#: What ``texture_cache_job.py`` imports of the package, in a bpy 5.2 process whose
#: environment may hold bpy and NumPy alone.
BLOCK_ALL_BUT_NUMPY = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("bpy", "OpenEXR", "OpenImageIO", "skimage", "matplotlib",
                                  "scipy"):
            raise ImportError(f"{name} is unavailable in this test")
sys.meta_path.insert(0, Block())
from ewa_texture_filter.bench import config, progress, renders_measure, scenes
print("ok")
"""


def test_what_the_texture_cache_job_imports_needs_only_numpy():
    """The bpy 5.2 process of ``bench renders --bpy52`` imports the scenes and the render
    loop and nothing that needs a package bpy 5.2 lacks (bpy itself comes later, lazily)."""
    result = subprocess.run([sys.executable, "-c", BLOCK_ALL_BUT_NUMPY], capture_output=True,
                            text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"


def test_cycles_status_lines_give_their_memory_in_megabytes():
    """``bench``'s memory column reads Cycles' status line (``render_stats``), whatever the
    unit it prints, and nothing from a line without one."""
    from ewa_texture_filter.bench.renders_measure import megabytes
    assert megabytes("Mem: 2M | Sample 1/2") == 2.0
    assert megabytes("Remaining: 00:01.00 | Mem: 12.5M | Sample 3/16") == 12.5
    assert megabytes("Mem: 1.25G | Finished") == 1250.0
    assert megabytes("Mem: 512K | Finished") == 0.512
    assert megabytes("Finished") is None


def test_test2_regions_are_the_frame_and_the_partly_covered_pixels():
    from ewa_texture_filter.bench.renders_measure import test2_regions
    reference = np.zeros((2, 3, 4))
    reference[..., 3] = [[1.0, 0.5, 0.0], [0.9995, 0.0005, 1.0]]
    regions = test2_regions(reference)
    assert regions["frame"].all() and regions["frame"].shape == (2, 3)
    assert regions["silhouettes"].tolist() == [[False, True, False], [False, False, False]]
    reference[..., 3] = 1.0  # a frame the surface fills has no silhouettes to measure
    assert list(test2_regions(reference)) == ["frame"]
