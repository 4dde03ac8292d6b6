# SPDX-License-Identifier: GPL-3.0-or-later
"""Kernels: shapes, supports and symmetries are what the docs say."""

import math

import numpy as np
import pytest

from ewa_texture_filter.core import kernels
from ewa_texture_filter.core.kernels import Symmetry

ALL = [kernels.make(name) for name in kernels.KERNELS]


@pytest.mark.parametrize("kernel", ALL, ids=lambda k: k.name)
def test_peak_is_at_centre_and_zero_outside_support(kernel):
    x, y = np.random.default_rng(2).uniform(-1, 1, (2, 4000))
    assert kernel.evaluate(0.0, 0.0) >= kernel.evaluate(x, y).max() > 0.0
    outside = kernel.reach * 1.0001
    for angle in np.linspace(0, 2 * math.pi, 17):
        assert kernel.evaluate(outside * math.cos(angle), outside * math.sin(angle)) == 0.0


@pytest.mark.parametrize("kernel", ALL, ids=lambda k: k.name)
def test_symmetry_is_honest(kernel):
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-1, 1, (2, 4000))
    w = kernel.evaluate(x, y)
    mirrored = np.allclose(kernel.evaluate(-x, y), w) and np.allclose(kernel.evaluate(x, -y), w)
    angle = rng.uniform(0, 2 * math.pi, x.shape)
    r = np.hypot(x, y)
    rotated = np.allclose(kernel.evaluate(r * np.cos(angle), r * np.sin(angle)), w)
    assert mirrored == (kernel.symmetry in (Symmetry.RADIAL, Symmetry.BIAXIAL))
    assert rotated == (kernel.symmetry is Symmetry.RADIAL)


def test_gaussian_is_exp_of_sigma_units():
    k = kernels.gaussian(sigma_px=0.5, cutoff=3.0)
    assert k.radius_px == pytest.approx(1.5)
    q = 0.4  # pixels
    assert k.evaluate(q / k.radius_px, 0.0) == pytest.approx(math.exp(-q * q / (2 * 0.25)))


def test_gaussian_second_moment_approaches_sigma_squared_as_cutoff_grows():
    assert kernels.gaussian(0.5, cutoff=6.0).second_moment_px2() == pytest.approx(0.25, rel=1e-3)
    assert kernels.gaussian(0.5, cutoff=3.0).second_moment_px2() < 0.25


def test_paper_kernel_vanishes_at_q_equal_two():
    k = kernels.paper(sigma_px=1.0)
    q_sigma = math.sqrt(2.0) * 0.999  # radius in sigmas, just inside q = 2
    assert 0 < k.evaluate(q_sigma / k.radius_px * 1.0, 0.0) < 1e-20
    assert k.evaluate(0.5 / k.radius_px, 0.0) == pytest.approx((1 - 0.25 / 2) ** 8)


def test_elliptical_gaussian_symmetry_follows_angle():
    assert kernels.elliptical_gaussian(angle_deg=90.0).symmetry is Symmetry.BIAXIAL
    assert kernels.elliptical_gaussian(angle_deg=30.0).symmetry is Symmetry.GENERAL


@pytest.mark.parametrize("name, params", [("gaussian", {"sigma_px": 0}), ("box", {"width_px": -1}),
                                          ("gaussian", {"cutoff": float("nan")}),
                                          ("lanczos", {"lobes": 1.5}), ("gaussian", {"radius": 2}),
                                          ("nope", {})])
def test_bad_parameters_are_clear_errors(name, params):
    with pytest.raises(ValueError):
        kernels.make(name, **params)
