# SPDX-License-Identifier: GPL-3.0-or-later
"""Footprint math: conic, SVD, clamps, levels, row spans, the rebuilt Jacobian."""

import math

import numpy as np
import pytest

from ewa_texture_filter.core import footprint as fp
from ewa_texture_filter.core import kernels

GAUSS = kernels.gaussian()


def random_jacobians(n, seed=0, scale=10.0):
    return np.random.default_rng(seed).normal(size=(n, 2, 2)) * scale


def test_conic_bounds_the_image_of_the_unit_circle():
    J = random_jacobians(50)
    a, b, c, f = fp.conic(J)
    angles = np.linspace(0, 2 * math.pi, 7)
    for k in range(len(J)):
        u, v = J[k] @ np.stack([np.cos(angles), np.sin(angles)])
        assert np.allclose(a[k] * u * u + b[k] * u * v + c[k] * v * v, f[k], rtol=1e-10)
        assert f[k] == pytest.approx(np.linalg.det(J[k]) ** 2)


def test_svd2_matches_numpy_and_recomposes():
    J = random_jacobians(1000)
    s1, s2, phi, theta = fp.svd2(J)
    expected = np.linalg.svd(J, compute_uv=False)
    assert np.allclose(s1, expected[:, 0]) and np.allclose(np.abs(s2), expected[:, 1])
    assert np.allclose(np.sign(s2), np.sign(np.linalg.det(J)))
    assert np.allclose(fp.compose(s1, s2, phi, theta), J)


def test_svd2_survives_extreme_scales():
    J = np.array([[[1e30, 0.0], [0.0, 1e-30]], [[3e-300, 1e-300], [0.0, 2e-300]]])
    s1, s2, _, _ = fp.svd2(J)
    assert s1[0] == pytest.approx(1e30) and abs(s2[0]) == pytest.approx(1e-30)
    assert np.all(np.isfinite(s1)) and s1[1] > 0


def test_anisotropy_is_clamped_by_widening_the_minor_axis():
    J = np.array([[[64.0, 0.0], [0.0, 1.0]]])
    plan = fp.plan(J, GAUSS, 4096, 4096, fp.FilterSettings(max_anisotropy=8.0))
    assert plan.major[0] == pytest.approx(64.0)
    assert plan.minor[0] == pytest.approx(8.0)
    assert plan.clamped[0] and plan.anisotropy[0] == pytest.approx(8.0)


def test_level_is_the_coarsest_keeping_the_minor_sigma_above_the_threshold():
    sigma = math.sqrt(GAUSS.second_moment_px2())
    for minor in (0.5, 3.0, 17.0, 200.0):
        J = np.array([[[minor, 0.0], [0.0, minor]]])
        plan = fp.plan(J, GAUSS, 8192, 8192, fp.FilterSettings(texel_budget=10**9))
        level = int(plan.level[0])
        assert minor * sigma / 2**level >= 1.0 or level == 0
        assert minor * sigma / 2 ** (level + 1) < 1.0


def test_texel_budget_moves_to_coarser_levels():
    J = np.array([[[40.0, 0.0], [0.0, 40.0]]])
    wide = fp.plan(J, GAUSS, 4096, 4096, fp.FilterSettings(texel_budget=10**6))
    tight = fp.plan(J, GAUSS, 4096, 4096, fp.FilterSettings(texel_budget=16))
    assert tight.level[0] > wide.level[0]
    assert tight.texel_bound[0] <= 16


def random_ellipses(seed, count, scale, spread):
    """(centre, support matrix P = E E^T) pairs of random size, shape and rotation."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        e = rng.normal(size=(2, 2)) * rng.uniform(*scale)
        yield rng.uniform(-spread, spread, 2), e @ e.T


def test_row_spans_hold_exactly_the_texel_centres_inside_the_ellipse():
    for center, support in random_ellipses(4, 200, (0.3, 6), 3):
        rows, first, last = fp.row_spans(center, support)
        inside = set()
        for j, i0, i1 in zip(rows, first, last):
            inside.update((i, j) for i in range(i0, i1 + 1))
        grid = np.arange(-20, 20)
        gx, gy = np.meshgrid(grid, grid)
        d = np.stack([gx.ravel() + 0.5 - center[0], gy.ravel() + 0.5 - center[1]])
        q = np.einsum("in,ij,jn->n", d, np.linalg.inv(support), d)
        truth = {(int(i), int(j)) for i, j, qq in zip(gx.ravel(), gy.ravel(), q) if qq <= 1 - 1e-9}
        edge = {(int(i), int(j)) for i, j, qq in zip(gx.ravel(), gy.ravel(), q) if abs(qq - 1) <= 1e-9}
        assert truth <= inside <= truth | edge


def test_lattice_bound_holds():
    for center, support in random_ellipses(8, 300, (0.1, 20), 5):
        assert fp.texel_count(center, support) <= fp._lattice_bound(support[None])[0]


def perspective_camera(fov=0.8, size=256):
    """World -> raster for a camera at the origin looking down -z (a pinhole)."""
    f = size / (2 * math.tan(fov / 2))
    return np.array([[f, 0, -size / 2, 0], [0, -f, -size / 2, 0], [0, 0, -1, 0], [0, 0, 0, 1]],
                    dtype=np.float64)


def test_rebuilt_jacobian_matches_the_projective_derivative_and_finite_rays():
    """A tilted plane z = -d + y tan(tilt), UV = world xy; Cycles-style compact differentials."""
    M = perspective_camera()
    rng = np.random.default_rng(1)
    for _ in range(50):
        P = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), -rng.uniform(2, 10)])
        normal = np.array([0.0, math.sin(1.2), math.cos(1.2)])
        t1 = np.cross(normal, [1.0, 0.0, 0.0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(normal, t1)
        angle = rng.uniform(0, 2 * math.pi)
        radius = 0.01
        d1 = radius * (math.cos(angle) * t1 + math.sin(angle) * t2)
        d2 = radius * (-math.sin(angle) * t1 + math.cos(angle) * t2)
        uv = lambda p: p[..., :2]  # noqa: E731 (UV is the world xy of the plane)
        J = fp.screen_jacobian(P, d1, d2, uv(d1), uv(d2), M, (512, 512))
        exact = fp.projective_jacobian(P, d1, d2, uv(d1), uv(d2), M, (512, 512))
        assert np.abs(J - exact).max() <= 1e-3 * np.abs(exact).max()
        # finite check: move a small step in raster space, intersect the plane
        homog = M[:3, :3] @ P
        raster = homog[:2] / homog[2]
        for axis in range(2):
            target = raster.copy()
            target[axis] += 1e-3
            direction = np.linalg.inv(M[:3, :3]) @ np.array([target[0], target[1], 1.0])
            hit = direction * np.dot(normal, P) / np.dot(normal, direction)
            moved = (hit[:2] - P[:2]) * np.array([512, -512]) / 1e-3
            assert np.allclose(moved, exact[:, axis], rtol=1e-3, atol=1e-3 * np.abs(exact).max())
