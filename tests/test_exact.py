# SPDX-License-Identifier: GPL-3.0-or-later
"""The exact filter is the project's oracle, so it is checked against independent routes:
scipy and quadrature for the bivariate normal CDF, closed forms, and a brute-force
supersampled integral (the acceptance line: NMSE <= 1e-6 on real textures)."""

import numpy as np
import pytest
from footprints import random_footprints, real_textures
from scipy import integrate
from scipy.special import ndtr
from scipy.stats import multivariate_normal

from ewa_texture_filter.core.exact import (
    MAX_CORNERS,
    bvn_cdf,
    bvn_rectangle,
    exact_filter,
    gaussian_cell_weights,
    supersampled_filter,
)
from ewa_texture_filter.core.metrics import nmse
from ewa_texture_filter.core.wrap import WRAPS

#: Samples per axis of the supersampled cross-check: NMSE ~1.3e-7..2.5e-7 here, 4x margin.
SUPERSAMPLES = 256


@pytest.fixture(scope="module")
def stacked():
    """The three real textures as the channels of one texture: one weight pass serves all three."""
    textures = real_textures()
    return list(textures), np.concatenate(list(textures.values()), axis=2)


def test_bvn_cdf_matches_scipy():
    rng = np.random.default_rng(1)
    rhos = np.concatenate([rng.uniform(-1, 1, 60), [0.0, 0.99, -0.99, 0.3, -0.75, 0.925, -0.925, 0.999999]])
    for rho in rhos:
        hk = rng.normal(0.0, 2.5, size=(25, 2))
        expected = multivariate_normal(mean=[0, 0], cov=[[1, rho], [rho, 1]]).cdf(hk)
        np.testing.assert_allclose(bvn_cdf(hk[:, 0], hk[:, 1], rho), expected, rtol=0, atol=1e-7)


@pytest.mark.parametrize("rho", [-0.9999, -0.95, -0.8, -0.5, -0.1, 0.2, 0.6, 0.9, 0.93, 0.999])
def test_bvn_cdf_matches_quadrature(rho):
    """Conditioning on X: F = int_{-inf}^h phi(x) Phi((k - rho x) / sqrt(1 - rho^2)) dx."""
    rng = np.random.default_rng(int(1000 * (rho + 2)))
    s = np.sqrt((1 - rho) * (1 + rho))
    for h, k in rng.normal(0.0, 2.0, size=(8, 2)):
        integrand = lambda x: np.exp(-0.5 * x * x) / np.sqrt(2 * np.pi) * ndtr((k - rho * x) / s)  # noqa: E731
        expected = integrate.quad(integrand, -np.inf, h, epsabs=1e-15, epsrel=1e-13, limit=200)[0]
        assert abs(bvn_cdf(h, k, rho) - expected) < 2e-14


def test_bvn_cdf_closed_forms():
    rng = np.random.default_rng(2)
    h, k = rng.normal(0.0, 3.0, size=(2, 2000))
    h[:3], k[:3] = [np.inf, -np.inf, 1.0], [0.5, 2.0, np.inf]
    np.testing.assert_allclose(bvn_cdf(h, k, 0.0), ndtr(h) * ndtr(k), rtol=0, atol=1e-15)
    np.testing.assert_allclose(bvn_cdf(h, k, 1.0), ndtr(np.minimum(h, k)), rtol=0, atol=1e-15)
    np.testing.assert_allclose(bvn_cdf(h, k, -1.0), np.maximum(0.0, ndtr(h) + ndtr(k) - 1), rtol=0, atol=1e-15)


def test_bvn_rectangle_partitions_the_plane():
    edges = np.array([-np.inf, -1.3, 0.2, 0.9, np.inf])
    lo = np.stack(np.meshgrid(edges[:-1], edges[:-1]), -1).reshape(-1, 2)
    hi = np.stack(np.meshgrid(edges[1:], edges[1:]), -1).reshape(-1, 2)
    for rho in (-1.0, -0.97, -0.4, 0.0, 0.5, 0.95, 1.0):
        p = bvn_rectangle(lo, hi, rho)
        assert abs(p.sum() - 1.0) < 1e-14
    # rho = 0: the product of the 1D probabilities.
    np.testing.assert_allclose(
        bvn_rectangle(lo, hi, 0.0), np.prod(ndtr(hi) - ndtr(lo), axis=1), rtol=0, atol=1e-15
    )


def _cov(J, sigma=0.5):
    J = np.asarray(J, dtype=np.float64)
    return sigma**2 * J @ J.T


@pytest.mark.parametrize(
    "t0, J",
    [
        ((10.3, 20.7), np.eye(2)),
        ((0.0, 0.0), [[3.0, 1.0], [-2.0, 0.5]]),
        ((5.5, -3.2), [[40.0, 0.0], [0.0, 0.005]]),  # 8000:1, axis-aligned
        ((7.1, 7.9), [[30.0, 0.03], [29.9, -0.03]]),  # ~1000:1, diagonal
        ((1.25, 2.5), [[2.0, 4.0], [1.0, 2.0]]),  # rank 1
        ((3.7, 4.2), [[0.0, 0.0], [0.0, 0.0]]),  # a point
    ],
)
def test_cell_weights_sum_to_one(t0, J):
    _, _, w = gaussian_cell_weights(t0, _cov(J))
    assert abs(w.sum() - 1.0) < 1e-12
    assert w.min() > -1e-15


def test_point_footprint_is_one_cell():
    i0, j0, w = gaussian_cell_weights((3.7, 4.2), np.zeros((2, 2)))
    r, c = np.unravel_index(np.argmax(w), w.shape)
    assert (i0 + c, j0 + r) == (3, 4)
    assert w[r, c] == 1.0 and np.count_nonzero(w) == 1


def test_axis_aligned_weights_are_products_of_1d_differences():
    t0, sx, sy = np.array([12.37, -4.81]), 2.3, 0.41
    i0, j0, w = gaussian_cell_weights(t0, np.diag([sx**2, sy**2]))
    ex = np.diff(ndtr((np.arange(i0, i0 + w.shape[1] + 1) - t0[0]) / sx))
    ey = np.diff(ndtr((np.arange(j0, j0 + w.shape[0] + 1) - t0[1]) / sy))
    np.testing.assert_allclose(w, np.outer(ey, ex), rtol=0, atol=1e-13)


def test_acceptance_exact_matches_supersampled_on_real_textures(stacked):
    names, texture = stacked
    t0, J = random_footprints(np.random.default_rng(0), 1000, texture.shape[1], texture.shape[0])
    exact = exact_filter(texture, t0, J)
    brute = supersampled_filter(texture, t0, J, n=SUPERSAMPLES)
    errors = {name: nmse(exact[:, c], brute[:, c]) for c, name in enumerate(names)}
    print(f"exact vs supersampled n={SUPERSAMPLES}, NMSE per texture:", errors)
    assert all(e <= 1e-6 for e in errors.values()), errors


@pytest.mark.parametrize("wrap", ["repeat", "mirror"])
def test_grid_and_fourier_evaluations_agree(stacked, wrap):
    # Fourier series grow with the period and with thinness: a small crop, minor sigmas >= 0.5 texel.
    texture = stacked[1][:64, :96]
    t0, J = random_footprints(np.random.default_rng(3), 400, 96, 64)
    wide = np.linalg.svd(J, compute_uv=False)[:, 1] >= 1.0
    t0, J = t0[wide][:150], J[wide][:150]
    grid = exact_filter(texture, t0, J, wrap=wrap, method="grid")
    fourier = exact_filter(texture, t0, J, wrap=wrap, method="fourier")
    np.testing.assert_allclose(fourier, grid, rtol=0, atol=1e-12)


_PAD_MODE = {"repeat": "wrap", "extend": "edge", "clip": "constant", "mirror": "symmetric"}


@pytest.mark.parametrize("wrap", WRAPS)
def test_wrap_modes_match_an_explicitly_padded_texture(stacked, wrap):
    """Each mode equals filtering numpy's padded texture, well inside the padding."""
    _, texture = stacked
    texture = texture[:64, :96]
    rng = np.random.default_rng(4)
    corners = np.array([[0, 0], [96, 0], [0, 64], [96, 64], [48, 0], [0, 32]], dtype=float)
    t0 = corners[rng.integers(0, 6, 40)] + rng.uniform(-3, 3, (40, 2))
    _, J = random_footprints(rng, 40, 96, 64, max_anisotropy=4)
    J *= 0.15  # minor sigma <= 3 texels: the 8.5-sigma box stays inside a 40-texel pad
    pad = 40
    padded = np.pad(texture, ((pad, pad), (pad, pad), (0, 0)), mode=_PAD_MODE[wrap])
    got = exact_filter(texture, t0, J, wrap=wrap)
    expected = exact_filter(padded, t0 + pad, J, wrap="clip")
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-13)
    brute = supersampled_filter(texture, t0, J, wrap=wrap, n=512)
    assert nmse(got, brute) < 1e-6


def test_wrap_modes_differ_at_the_edge(stacked):
    _, texture = stacked
    t0, J = np.array([[0.4, 300.0]]), np.array([[[6.0, 1.0], [-1.0, 4.0]]])
    values = [exact_filter(texture, t0, J, wrap=w)[0, 0] for w in WRAPS]
    assert len(set(np.round(values, 9))) == 4


@pytest.mark.parametrize("wrap", ["repeat", "extend", "mirror"])
def test_constant_texture_gives_the_constant(wrap):
    texture = np.full((40, 56, 2), 0.37)
    rng = np.random.default_rng(5)
    t0, J = random_footprints(rng, 60, 56, 40)
    J = np.concatenate([J, 300.0 * J[:5], np.zeros((3, 2, 2)), [[[3.0, 6.0], [1.0, 2.0]]]])
    t0 = np.concatenate([t0, t0[:9]])
    np.testing.assert_allclose(exact_filter(texture, t0, J, wrap=wrap), 0.37, rtol=1e-12, atol=0)


def test_huge_footprint_on_repeat_is_the_texture_mean(stacked):
    """A 1e4-texel footprint covers the 512^2 texture ~20 times: the folded Gaussian is uniform."""
    _, texture = stacked
    J = np.array([[[1180.0, 300.0], [-200.0, 1150.0]]])
    got = exact_filter(texture, [[17.3, 400.2]], J)
    np.testing.assert_allclose(got[0], texture.mean(axis=(0, 1)), rtol=1e-12)


def test_degenerate_jacobians(stacked):
    _, texture = stacked
    t0 = np.array([[10.3, 20.7], [100.5, 7.25], [55.1, 480.9], [3.2, 2.2]])
    J = np.array(
        [
            np.zeros((2, 2)),  # a point: the texel under t0
            [[12.0, 6.0], [4.0, 2.0]],  # rank 1, oblique
            [[0.0, 0.0], [30.0, -7.0]],  # rank 1, along v only
            [[0.7, 0.3], [0.0, 0.0]],  # rank 1, along u only
        ]
    )
    got = exact_filter(texture, t0, J)
    np.testing.assert_array_equal(got[0], texture[20, 10])
    # Two independent exact routes for a line: crossings along it, and the grid at |rho| = 1.
    np.testing.assert_allclose(got, exact_filter(texture, t0, J, method="grid"), rtol=0, atol=1e-13)
    assert nmse(got, supersampled_filter(texture, t0, J, n=1024)) < 1e-8


def test_non_finite_input_raises(stacked):
    _, texture = stacked
    t0, J = np.array([[1.0, 2.0]]), np.eye(2)[None]
    bad = texture.copy()
    bad[3, 4, 0] = np.nan
    for args in ((bad, t0, J), (texture, [[np.nan, 2.0]], J), (texture, t0, np.full((1, 2, 2), np.inf))):
        with pytest.raises(ValueError, match="NaN or Inf"):
            exact_filter(*args)


def test_too_large_footprint_raises_with_its_size():
    texture = np.zeros((8, 8, 1))
    J = np.array([[[0.8, -0.6], [0.6, 0.8]]]) @ np.array([[[3e4, 0.0], [0.0, 3e-5]]])
    with pytest.raises(ValueError, match=rf"corner grid .*MAX_CORNERS={MAX_CORNERS}"):
        exact_filter(texture, [[1.0, 1.0]], J, method="grid")


def _magnified_footprints(rng, n, width, height):
    """Footprints of 1/16 .. 1 texel per pixel, anisotropy up to 3, any rotation and centre."""
    scale = np.exp(rng.uniform(np.log(1 / 16), 0.0, n))
    angle = rng.uniform(0, np.pi, (n, 2))
    rotation = lambda a: np.stack([np.stack([np.cos(a), -np.sin(a)], -1),
                                   np.stack([np.sin(a), np.cos(a)], -1)], -2)
    axes = np.stack([scale, scale / rng.uniform(1, 3, n)], -1)
    J = rotation(angle[:, 0]) @ (axes[:, :, None] * rotation(angle[:, 1]))
    return rng.uniform([-2, -2], [width + 2, height + 2], (n, 2)), J


def _sampled_reconstruction(texture, x, y, kind, wrap):
    """The node's reading of the texture at points: Cycles' bilinear or cubic B-spline weights."""
    from ewa_texture_filter.core.wrap import wrap_index
    h, w = texture.shape[:2]
    tx, ty = x - 0.5, y - 0.5
    ix, iy = np.floor(tx).astype(int), np.floor(ty).astype(int)
    fx, fy = tx - ix, ty - iy
    if kind == "linear":
        taps = lambda t: [(0, 1 - t), (1, t)]
    else:  # Cycles' SET_CUBIC_SPLINE_WEIGHTS
        taps = lambda t: [(-1, (((-t / 6 + 0.5) * t - 0.5) * t + 1 / 6)),
                          (0, (0.5 * t - 1) * t * t + 2 / 3),
                          (1, ((-0.5 * t + 0.5) * t + 0.5) * t + 1 / 6), (2, t**3 / 6)]
    value = 0.0
    for oy, wy in taps(fy):
        rows = wrap_index(iy + oy, h, wrap)
        for ox, wx in taps(fx):
            cols = wrap_index(ix + ox, w, wrap)
            texel = np.where((rows >= 0) & (cols >= 0), texture[rows, cols, 0], 0.0)
            value = value + wx * wy * texel
    return value


@pytest.mark.parametrize("kind", ["linear", "cubic"])
@pytest.mark.parametrize("wrap", WRAPS)
def test_smooth_reconstructions_match_a_dense_integral_of_the_nodes_reading(kind, wrap):
    texture = np.random.default_rng(5).random((9, 7, 1))
    rng = np.random.default_rng(6)
    t0, J = _magnified_footprints(rng, 12, 7, 9)
    J[:3] *= 8.0  # and a few minified ones
    truth = exact_filter(texture, t0, J, sigma_px=0.5, wrap=wrap, reconstruction=kind)[:, 0]
    q = np.linspace(-6, 6, 801)
    weight = np.outer(np.exp(-0.5 * q**2), np.exp(-0.5 * q**2))
    for f in range(len(t0)):
        x = t0[f, 0] + 0.5 * (J[f, 0, 0] * q[None, :] + J[f, 0, 1] * q[:, None])
        y = t0[f, 1] + 0.5 * (J[f, 1, 0] * q[None, :] + J[f, 1, 1] * q[:, None])
        dense = (weight * _sampled_reconstruction(texture, x, y, kind, wrap)).sum() / weight.sum()
        assert dense == pytest.approx(truth[f], abs=2e-6)
    closest = exact_filter(texture, t0, J, sigma_px=0.5, wrap=wrap)[:, 0]
    assert np.abs(closest - truth).max() > 0.05  # the reconstruction is not the cells'


@pytest.mark.parametrize("kind", ["linear", "cubic"])
@pytest.mark.parametrize("wrap", WRAPS)
def test_smooth_reconstructions_agree_between_panels_and_fourier(kind, wrap):
    texture = np.random.default_rng(8).random((12, 10, 2))
    t0, J = _magnified_footprints(np.random.default_rng(9), 40, 10, 12)
    J *= 2.0  # 1/8 texel per pixel and up: the padded series stays below its term limit
    J[:10] *= 4.0
    panels = exact_filter(texture, t0, J, wrap=wrap, method="grid", reconstruction=kind)
    fourier = exact_filter(texture, t0, J, wrap=wrap, method="fourier", reconstruction=kind)
    assert np.abs(panels - fourier).max() <= 1e-10
