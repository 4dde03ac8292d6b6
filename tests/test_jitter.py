# SPDX-License-Identifier: GPL-3.0-or-later
"""core.jitter: the draws of the jittered data read (issue 16), without Blender."""

import numpy as np
import pytest

from ewa_texture_filter.core import jitter, kernels

KERNELS = {"blackman-harris 1.5": kernels.blackman_harris(1.5),
           "gaussian 1.5": kernels.gaussian(sigma_px=1.5 / 4.0),
           "box 1": kernels.box(1.0)}


def axis_moments(kernel, power):
    """E[|x|^power] of the kernel's marginal on one axis, units of its radius."""
    x = np.linspace(-1.0, 1.0, 4001)
    weights = kernel.evaluate(x[:, None], x[None, :]).sum(axis=1)
    return float(np.sum(weights * np.abs(x) ** power) / np.sum(weights))


@pytest.mark.parametrize("name", sorted(KERNELS))
def test_the_ramp_fits_a_color_ramp_and_its_draws_have_the_kernels_spread(name):
    kernel = KERNELS[name]
    positions, offsets = jitter.offset_ramp(kernel)
    assert len(positions) <= jitter.RAMP_STOPS
    assert positions[0] == 0.0 and positions[-1] == 1.0 and np.all(np.diff(positions) > 0)
    assert offsets[0] == 0.0 and np.all(np.diff(offsets) > 0) and offsets[-1] <= 1.0
    variance = axis_moments(kernel, 2)
    assert jitter.second_moment((positions, offsets)) == pytest.approx(variance, rel=1e-3)
    draws = jitter.offsets(np.random.default_rng(7).random(1_000_000), (positions, offsets))
    assert abs(draws.mean()) < 3 * draws.std() / 1e3  # symmetric
    assert np.mean(draws ** 2) == pytest.approx(variance, rel=5e-3)
    assert np.mean(draws ** 4) == pytest.approx(axis_moments(kernel, 4), rel=2e-2)


def test_jittered_reads_average_the_shading_as_the_pixel_filter_does():
    """The NumPy model of the graph: a texture shaded non-linearly (a ridge field to the
    4th power), read at the centre moved by J d, d two draws through the ramp: the mean
    of many such reads is the Blackman-Harris average of the shading (quadrature),
    within 3 standard errors, where the centre's shading is far off."""
    kernel = KERNELS["blackman-harris 1.5"]
    ramp = jitter.offset_ramp(kernel)
    J = np.array([[3.1, 0.7], [-0.4, 9.5]])  # texels per pixel, anisotropic

    def shading(x, y):
        return (0.5 + 0.45 * np.sin(0.9 * x + 0.2 * y) * np.cos(0.35 * y)) ** 4

    rng = np.random.default_rng(11)
    count = 400_000
    d = kernel.radius_px * jitter.offsets(rng.random((2, count)), ramp)
    reads = shading(*(J @ d))
    mean, error = reads.mean(), reads.std(ddof=1) / np.sqrt(count)
    steps = 601
    a = np.linspace(-kernel.radius_px, kernel.radius_px, steps)
    px, py = np.meshgrid(a, a)
    weights = kernel.evaluate(px / kernel.radius_px, py / kernel.radius_px)
    exact = float(np.sum(weights * shading(J[0, 0] * px + J[0, 1] * py,
                                           J[1, 0] * px + J[1, 1] * py)) / weights.sum())
    assert abs(mean - exact) < 3 * error, (mean, exact, error)
    assert abs(shading(0.0, 0.0) - exact) > 50 * error
