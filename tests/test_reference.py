# SPDX-License-Identifier: GPL-3.0-or-later
"""The reference filter: shader-mirroring mode against the exact footprint integral,
and weight sources against analytic weights."""

import numpy as np
import pytest
from footprints import random_footprints, real_textures

from ewa_texture_filter.core import (box_pyramid, constants, exact, kernels, reference, synthetic,
                                     weightmap)
from ewa_texture_filter.core import footprint as fp
from ewa_texture_filter.core.metrics import nmse
from ewa_texture_filter.core.wrap import WRAPS

TEXTURES = real_textures()
GAUSS = kernels.gaussian()


@pytest.mark.parametrize("name", sorted(TEXTURES))
def test_mirror_mode_is_within_1e_4_of_the_exact_integral(name):
    texture = TEXTURES[name]
    t0, J = random_footprints(np.random.default_rng(7), 1000, texture.shape[1], texture.shape[0])
    truth = exact.exact_filter(texture, t0, J, sigma_px=constants.DEFAULT_SIGMA_PX)
    levels = box_pyramid.build_levels(texture.astype(np.float32))
    mirrored, stats = reference.mirror_filter(levels, t0, J, GAUSS, return_stats=True)
    assert nmse(mirrored, truth) <= 1e-4
    # the footprints really exercise levels, sub-sampled cells and clamps
    assert stats["level"].max() >= 3 and (stats["subsamples"] > 1).mean() > 0.2


@pytest.mark.parametrize("kind", ["closest", "linear", "cubic"])
def test_grazing_plane_matches_the_exact_reference_in_every_band(kind):
    texture = TEXTURES["brick"]
    view = synthetic.plane_view((256, 256), (texture.shape[1], texture.shape[0]))
    columns = np.zeros_like(view.covered)
    # every sixth column (24th for the slower smooth oracle): all bands, in a fraction
    columns[:, ::6 if kind == "closest" else 24] = True
    mask = view.covered & columns
    truth = exact.exact_filter(texture, view.t0[mask], view.J[mask], reconstruction=kind)
    levels = box_pyramid.build_levels(texture.astype(np.float32))
    mirrored = reference.mirror_filter(levels, view.t0[mask], view.J[mask], GAUSS,
                                       settings=fp.FilterSettings(reconstruction=kind))
    point = texture[np.floor(view.t0[mask][:, 1]).astype(int) % 512,
                    np.floor(view.t0[mask][:, 0]).astype(int) % 512]
    for band in synthetic.bands(view).values():
        inside = band[mask]
        assert inside.sum() >= 100
        assert nmse(mirrored[inside], truth[inside]) <= 1e-4
        assert nmse(point[inside], truth[inside]) > 100 * nmse(mirrored[inside], truth[inside])


def test_default_weight_source_matches_analytic_weights_within_1e_7():
    texture = TEXTURES["grass"]
    levels = reference.Pyramid(box_pyramid.build_levels(texture.astype(np.float32)))
    view = synthetic.plane_view((96, 96), (512, 512), pitch_deg=75, yaw_deg=30, roll_deg=15)
    t0, J = view.t0[view.covered], view.J[view.covered]
    table = weightmap.bake(GAUSS, "1d", constants.DEFAULT_TABLE_SIZE)
    analytic = reference.mirror_filter(levels, t0, J, GAUSS)
    tabled = reference.mirror_filter(levels, t0, J, GAUSS, weights=table, interp="linear")
    assert len(t0) > 2000
    assert nmse(tabled, analytic) <= 1e-7
    coarse = weightmap.bake(GAUSS, "1d", 8)  # the test can fail: a crude table does
    assert nmse(reference.mirror_filter(levels, t0, J, GAUSS, weights=coarse), analytic) > 1e-7


def test_quarter_map_filters_exactly_like_the_2d_map():
    texture = TEXTURES["gravel"]
    levels = reference.Pyramid(box_pyramid.build_levels(texture.astype(np.float32)))
    t0, J = random_footprints(np.random.default_rng(3), 500, 512, 512)
    full = reference.mirror_filter(levels, t0, J, GAUSS, weights=weightmap.bake(GAUSS, "2d", 128))
    quarter = reference.mirror_filter(levels, t0, J, GAUSS,
                                      weights=weightmap.bake(GAUSS, "quarter", 64))
    assert np.abs(full - quarter).max() <= 1e-6


@pytest.mark.parametrize("wrap", WRAPS)
def test_wrap_modes_match_the_exact_integral_across_edges(wrap):
    texture = TEXTURES["brick"][:64, :96]
    rng = np.random.default_rng(11)
    t0 = np.stack([rng.choice([-3.0, 1.0, 94.0, 99.0], 300) + rng.uniform(-2, 2, 300),
                   rng.uniform(-4, 68, 300)], axis=1)
    J = fp.compose(rng.uniform(2, 8, 300), rng.uniform(2, 3, 300), rng.uniform(0, 6, 300),
                   rng.uniform(0, 6, 300))
    truth = exact.exact_filter(texture, t0, J, wrap=wrap)
    mirrored = reference.mirror_filter(box_pyramid.build_levels(texture.astype(np.float32)), t0, J,
                                       GAUSS, wrap=wrap)
    assert nmse(mirrored, truth) <= 1e-4


def test_huge_footprints_answer_with_the_texture_mean():
    texture = TEXTURES["grass"]
    J = np.array([[[1e7, 0.0], [0.0, 1e7]]])
    out, stats = reference.mirror_filter(box_pyramid.build_levels(texture.astype(np.float32)),
                                         np.array([[10.0, 20.0]]), J, GAUSS, return_stats=True)
    assert stats["coarsest"][0] and stats["texels"][0] == 1
    assert out[0, 0] == pytest.approx(texture.mean(), rel=1e-5)


def test_zero_and_nan_derivatives_read_the_texel_under_the_centre():
    texture = TEXTURES["brick"]
    levels = box_pyramid.build_levels(texture.astype(np.float32))
    t0 = np.array([[100.5, 200.5], [7.5, 9.5]])
    J = np.array([np.zeros((2, 2)), np.full((2, 2), np.nan)])
    out = reference.mirror_filter(levels, t0, J, GAUSS)
    assert out[:, 0] == pytest.approx([texture[200, 100, 0], texture[9, 7, 0]], rel=1e-6)


def test_point_samples_of_many_sample_renders_average_to_the_exact_integral():
    """One of many samples whose kernel is finer than half a texel reads the texel under
    it (filter_spec, footprint point_below). Over a pixel's jittered samples — raster
    offsets drawn from Cycles' Gaussian pixel filter, sigma 0.5 px — the mean of those
    lookups must be the exact pixel integral: 10^4 magnified footprints, 64 samples each,
    mean error within 3 standard errors of zero."""
    from ewa_texture_filter.core import filter_spec

    texture = TEXTURES["brick"]
    rng = np.random.default_rng(11)
    n, samples = 10_000, 64
    t0 = rng.uniform(0, 512, (n, 2))
    angle = rng.uniform(0, np.pi, n)
    scale = rng.uniform(0.05, 0.3, (n, 2))  # texels per pixel: magnified
    rotation = np.stack([np.stack([np.cos(angle), -np.sin(angle)], -1),
                         np.stack([np.sin(angle), np.cos(angle)], -1)], -2)
    J = rotation * scale[:, None, :]
    spec = filter_spec.resolve({}, filter_spec.PixelFilter("GAUSSIAN", 2.0), samples)
    levels = box_pyramid.build_levels(texture.astype(np.float32))
    offsets = rng.normal(0.0, 0.5, (samples, n, 2))  # the pixel filter's raster offsets
    positions = (t0[None] + np.einsum("nij,snj->sni", J, offsets)).reshape(-1, 2)
    values, stats = reference.mirror_filter(levels, positions, np.tile(J, (samples, 1, 1)),
                                            spec.sample_kernel, settings=spec.filter_settings(),
                                            return_stats=True)
    assert stats["texels"].max() == 1  # every lookup is one texel: the point path
    per_pixel = values[:, 0].reshape(samples, n)
    truth = exact.exact_filter(texture, t0, J, sigma_px=0.5)[:, 0]
    error = per_pixel.mean(axis=0) - truth
    standard_error = np.sqrt((per_pixel.var(axis=0, ddof=1) / samples).sum()) / n
    assert abs(error.mean()) <= 3 * standard_error
    # and per pixel: the spread of the errors is the samples' own noise
    assert np.std(error) <= 1.2 * np.sqrt(per_pixel.var(axis=0, ddof=1).mean() / samples)


def _magnified(rng, n, width, height):
    """1/16 .. 1 texel per pixel, anisotropy up to 3, any rotation."""
    scale = np.exp(rng.uniform(np.log(1 / 16), 0.0, n))
    a, b = rng.uniform(0, np.pi, (2, n))
    rot = lambda t: np.stack([np.stack([np.cos(t), -np.sin(t)], -1),
                              np.stack([np.sin(t), np.cos(t)], -1)], -2)
    axes = np.stack([scale, scale / rng.uniform(1, 3, n)], -1)
    return rng.uniform(0, [width, height], (n, 2)), rot(a) @ (axes[:, :, None] * rot(b)), scale


@pytest.mark.parametrize("kind", ["linear", "cubic"])
def test_smooth_reconstructions_match_the_exact_integral_magnified_and_minified(kind):
    texture = TEXTURES["brick"]
    levels = reference.Pyramid(box_pyramid.build_levels(texture.astype(np.float32)))
    settings = fp.FilterSettings(reconstruction=kind)
    rng = np.random.default_rng(17)
    t0, J, scale = _magnified(rng, 600, 512, 512)
    truth = exact.exact_filter(texture, t0, J, reconstruction=kind)
    mirrored, stats = reference.mirror_filter(levels, t0, J, GAUSS, settings=settings,
                                              return_stats=True)
    near = scale >= 1 / 8
    assert nmse(mirrored[near], truth[near]) <= 1e-5
    assert nmse(mirrored, truth) <= 1e-4
    # the magnified lookups splat (several texels each), and cells would be wrong there
    assert stats["texels"][near].mean() >= 4
    cells = reference.mirror_filter(levels, t0, J, GAUSS)
    assert nmse(cells[near], truth[near]) > 100 * nmse(mirrored[near], truth[near])
    # minified bands: as accurate as the cells against their own integral
    t0, J = random_footprints(np.random.default_rng(7), 600, 512, 512)
    truth = exact.exact_filter(texture, t0, J, reconstruction=kind)
    assert nmse(reference.mirror_filter(levels, t0, J, GAUSS, settings=settings), truth) <= 1e-4


def test_one_of_many_samples_reads_the_reconstruction_at_its_centre():
    texture = TEXTURES["grass"][:32, :32]
    levels = reference.Pyramid(box_pyramid.build_levels(texture.astype(np.float32)))
    rng = np.random.default_rng(2)
    t0 = rng.uniform(-4, 36, (200, 2))
    J = np.tile(np.eye(2) * 0.01, (200, 1, 1))
    for kind in ("closest", "linear", "cubic"):
        settings = fp.FilterSettings(reconstruction=kind, point_below=0.5)
        got, stats = reference.mirror_filter(levels, t0, J, GAUSS, settings=settings,
                                             return_stats=True)
        assert (stats["texels"] == 1).all()
        exact_point = exact.exact_filter(texture, t0, J * 1e-6, reconstruction=kind)
        assert np.abs(got - exact_point).max() <= 1e-6
