# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench denoised`` (BENCHMARK test 6): its regions from known arrays and from a tiny run's
mask renders (checked against the scene's geometry), its ratios from known numbers, and the
quick run end to end (24², 1 and 4 spp, a few seconds of Blender in a subprocess). The
committed page against its JSON: tests/test_bench.py, with ``bench renders``' pages."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from ewa_texture_filter.bench import (denoised_masks, denoised_measure, denoised_report,
                                      metrics, renders_measure, renders_report)
from ewa_texture_filter.bench.denoised_scenes import BALL_CHANNEL, GROUND_CHANNEL, GROUNDS

#: Blender's default camera: 50 mm lens on a 36 mm sensor (the width of a square frame).
FOCAL_OVER_SENSOR = 50.0 / 36.0


def coverage_of(ground, ball):
    coverage = np.zeros(ground.shape + (4,))
    coverage[..., GROUND_CHANNEL], coverage[..., BALL_CHANNEL] = ground, ball
    return coverage


def test_regions_from_known_coverage_and_sunlight():
    """A column of sky, a ball pixel, a pixel the ball and the ground share, one the ground
    shares with the sky, shadowed and sunlit ground; each lands in its region alone."""
    ground = np.array([[0.0, 0.0, 0.25, 0.5], [1.0, 1.0, 1.0, 1.0 - 1e-7]])
    ball = np.array([[0.0, 1.0, 0.75, 0.0], [0.0, 0.0, 0.0, 0.0]])
    sunlit = np.array([[0.0, 0.0, 0.0, 0.0], [2.0, 1.0, 1.999, 2.0]])
    unshadowed = np.full(ground.shape, 2.0)
    masks = denoised_masks.regions(coverage_of(ground, ball), sunlit, unshadowed, res=256)
    assert masks["interior"].tolist() == [[False] * 4, [True] * 4]
    assert masks["reflection"].tolist() == [[False, True, False, False], [False] * 4]
    assert masks["silhouettes"].tolist() == [[False, False, True, False], [False] * 4]
    # a 0.05 % dimmer pixel is rounding, a halved one is in the shadow
    assert masks["shadow"].tolist() == [[False] * 4, [False, True, False, False]]
    assert masks["frame"].all() and set(masks) == set(denoised_masks.REGION_NAMES)
    assert denoised_masks.counts(masks)["interior"] == 4


def _results(blender, converted):
    """Two arms' results over spp 1 and 4, denoiser off: {spp: (seconds, frame NMSE)}, the
    CPU seconds twice the wall seconds (two cores busy)."""
    def arm(points):
        return {"spp": {spp: {False: {"seconds": seconds, "cpu_seconds": 2 * seconds,
                                      "nmse": {"frame": error, "shadow": None}}}
                        for spp, (seconds, error) in points.items()}}
    return {"SVM Linear": arm(blender), "EWA Production": arm(converted)}


def test_ratios_at_equal_samples_and_at_equal_time_from_known_numbers():
    results = _results({1: (0.1, 1e-2), 4: (0.4, 1e-3)}, {1: (0.2, 4e-3), 4: (0.8, 5e-4)})
    summary = metrics.summarise_denoised(results, "SVM Linear", "EWA Production", [1, 4],
                                         (False,), ("frame", "shadow"))
    assert summary["equal_samples"]["frame"][1][False] == pytest.approx(0.4)
    assert summary["equal_samples"]["frame"][4][False] == pytest.approx(0.5)
    # 0.2 s is halfway from 0.1 to 0.4 s in log time: Blender's NMSE there is 10^-2.5
    at_time = summary["equal_time"]["frame"][1][False]
    assert at_time["blender_nmse"] == pytest.approx(10 ** -2.5)
    assert at_time["ratio"] == pytest.approx(4e-3 / 10 ** -2.5)
    assert at_time["how"] == "interpolated 1-4 spp"
    # both arms' clocks scaled alike: the same comparison
    assert summary["equal_cpu_time"]["frame"][1][False] == pytest.approx(at_time)
    # beyond Blender's ladder, NMSE ∝ 1/time from its last point: 1e-3 * 0.4 / 0.8
    beyond = summary["equal_time"]["frame"][4][False]
    assert beyond["ratio"] == pytest.approx(5e-4 / 5e-4) and beyond["how"].startswith("extra")
    assert denoised_report.equal_time_text(beyond) == "1.00" + denoised_report.EXTRAPOLATED
    # a region without pixels has no ratio, and says so
    assert summary["equal_samples"]["shadow"][1][False] is None
    assert summary["equal_time"]["shadow"][4][False]["how"] == "no pixels"


def pixel_of(camera, point, res):
    """(column, row) of a world point in the camera's square frame, rows from the top."""
    alpha, beta, gamma = (math.radians(angle) for angle in camera["rotation_deg"])
    rx = np.array([[1, 0, 0], [0, math.cos(alpha), -math.sin(alpha)],
                   [0, math.sin(alpha), math.cos(alpha)]])
    ry = np.array([[math.cos(beta), 0, math.sin(beta)], [0, 1, 0],
                   [-math.sin(beta), 0, math.cos(beta)]])
    rz = np.array([[math.cos(gamma), -math.sin(gamma), 0],
                   [math.sin(gamma), math.cos(gamma), 0], [0, 0, 1]])
    rotation = rz @ ry @ rx  # Blender's XYZ Euler
    x, y, z = rotation.T @ (np.asarray(point) - np.asarray(camera["location"]))
    scale = FOCAL_OVER_SENSOR * res / -z
    return res / 2 + x * scale, res / 2 - y * scale, rotation


def ground_points(camera, rotation, rows, cols, res):
    """Where the rays through the pixel centres (rows, cols) meet the ground (z = 0)."""
    x = (cols + 0.5 - res / 2) / (FOCAL_OVER_SENSOR * res)
    y = (res / 2 - rows - 0.5) / (FOCAL_OVER_SENSOR * res)
    directions = (rotation @ np.stack([x, y, -np.ones_like(x)])).T
    origin = np.asarray(camera["location"])
    distance = -origin[2] / directions[:, 2]
    return origin[:2] + distance[:, None] * directions[:, :2]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """``bench denoised --quick`` with its own cache and bake folder (TMPDIR): the JSON, the
    page, the tables it printed, and the cache folder holding its mask renders."""
    folder = tmp_path_factory.mktemp("denoised")
    command = [sys.executable, "-m", "ewa_texture_filter", "bench", "denoised", "--quick",
               "--json", str(folder / "run.json"), "--markdown", str(folder / "run.md")]
    done = subprocess.run(command, capture_output=True, text=True,
                          env=dict(os.environ, TMPDIR=str(folder)))
    assert done.returncode == 0, done.stderr[-3000:]
    return folder, done.stdout


def test_quick_run_masks_match_the_scene(quick_run, monkeypatch):
    """The masks of the quick run's renders: interior, silhouettes and the rest partition the
    frame; the reflection is the ball's pixels, centred where the camera sees the ball; the
    shadow lies on the ground, inside the ellipse the sun casts the ball's outline into."""
    folder, _ = quick_run
    monkeypatch.setattr(renders_measure, "CACHE", str(folder / "bench_user_render"))
    report = json.loads((folder / "run.json").read_text(encoding="utf-8"))
    res, spp = report["config"]["res"], report["config"]["ref_spp"]
    ground = GROUNDS["gravel"]
    masks = denoised_measure.scene_masks("gravel", res, spp)  # cached: nothing renders
    assert denoised_masks.counts(masks) == report["scenes"]["gravel"]["pixels"]
    interior, silhouettes = masks["interior"], masks["silhouettes"]
    rest = ~(interior | silhouettes)
    assert not (interior & silhouettes).any()
    assert interior.sum() + silhouettes.sum() + rest.sum() == res * res
    assert interior.sum() > res * res / 3 and silhouettes.any() and rest.any()
    coverage = renders_measure.load(renders_measure.reference_path(
        f"denoised_coverage_{ground.view}_{res}_{spp}"))
    ball = coverage[..., BALL_CHANNEL]
    assert (masks["reflection"] == (ball >= denoised_masks.FULL)).all()
    assert masks["reflection"].sum() >= 4 and not (masks["reflection"] & interior).any()
    x, y, radius = ground.ball
    column, row, rotation = pixel_of(ground.camera, (x, y, radius), res)
    rows, cols = np.indices(ball.shape)
    centroid = ((cols + 0.5) * ball).sum() / ball.sum(), ((rows + 0.5) * ball).sum() / ball.sum()
    assert centroid == pytest.approx((column, row), abs=0.5)
    shadow = masks["shadow"]
    assert shadow.sum() >= 4 and not (shadow & ~interior).any()
    points = ground_points(ground.camera, rotation, *np.nonzero(shadow), res)
    azimuth, elevation = (math.radians(angle) for angle in ground.sun)
    away = -np.array([math.cos(azimuth), math.sin(azimuth)])  # where the light goes
    centre = np.array([x, y]) + radius / math.tan(elevation) * away
    along = (points - centre) @ away
    across = (points - centre) @ np.array([-away[1], away[0]])
    inside = (along / (radius / math.sin(elevation))) ** 2 + (across / radius) ** 2
    # a pixel's footprint reaches a pixel and a half around its centre: the ellipse doubled
    assert inside.max() <= 4.0, inside.max()
    assert np.linalg.norm(points.mean(axis=0) - centre) < radius


def test_quick_run_reports_what_it_measured(quick_run, tmp_path):
    """The tables it printed, the JSON's ratios from its own NMSE, and the page again from
    the JSON alone (--from-json), byte for byte, with its plot."""
    folder, printed = quick_run
    report = renders_report.restored(json.loads((folder / "run.json").read_text("utf-8")))
    case = report["scenes"]["gravel"]
    for spp in (1, 4):
        for denoise in (False, True):
            mine, theirs = (case["results"][label]["spp"][spp][denoise]["nmse"]["interior"]
                            for label in ("EWA Production", "SVM Linear"))
            assert case["summary"]["equal_samples"]["interior"][spp][denoise] == \
                pytest.approx(mine / theirs)
    assert "| SVM Linear | 4 | on |" in printed and "| equal time | 4 | on |" in printed
    page = (folder / "run.md").read_text(encoding="utf-8")
    assert "## Summary" in page and "(images/run-gravel.png)" in page
    assert (folder / "images" / "run-gravel.png").read_bytes()[:4] == b"\x89PNG"
    again = tmp_path / "run.md"
    done = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "bench", "denoised",
                           "--from-json", str(folder / "run.json"), "--markdown", str(again)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    assert again.read_text(encoding="utf-8") == page


def test_bad_options_are_one_clear_error():
    done = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "bench", "denoised",
                           "--scenes", "gravel,moon"], capture_output=True, text=True)
    assert done.returncode == 2 and "unknown scene 'moon'" in done.stderr
    done = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "bench", "denoised",
                           "--spp", "1,x"], capture_output=True, text=True)
    assert done.returncode == 2 and "--spp: not a comma list" in done.stderr
