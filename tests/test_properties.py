# SPDX-License-Identifier: GPL-3.0-or-later
"""Property tests: any Jacobian at all gives a finite, in-budget, in-range lookup.

Hypothesis draws batches of 1000 Jacobians (120 batches: 1.2e5 Jacobians) with
entries from +-1e-30 to +-1e30, exact zeros, NaN, +-Inf, denormals, and the
structured cases rank 1 and negative determinant.
"""

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ewa_texture_filter.core import footprint as fp
from ewa_texture_filter.core import kernels, reference
from ewa_texture_filter.core.wrap import WRAPS

BATCH = 1000
EXAMPLES = 120
SETTINGS = fp.FilterSettings(texel_budget=256)

special = st.sampled_from([0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, -5e-324, 1e-310, 1.0])
magnitude = st.builds(lambda sign, exponent, mantissa: sign * mantissa * 10.0 ** exponent,
                      st.sampled_from([-1.0, 1.0]), st.integers(-30, 30),
                      st.floats(1.0, 9.999))
entry = st.one_of(magnitude, magnitude, magnitude, special)


@st.composite
def jacobian_batches(draw):
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    drawn = np.array(draw(st.lists(entry, min_size=64, max_size=64)))
    J = rng.choice(drawn, size=(BATCH, 2, 2))
    kind = rng.integers(0, 4, BATCH)
    u, v = rng.choice(drawn, size=(2, BATCH, 2))
    with np.errstate(invalid="ignore", over="ignore"):
        rank1 = u[:, :, None] * v[:, None, :]
    J[kind == 1] = np.nan_to_num(rank1[kind == 1], nan=0.0)
    J[kind == 2, :, 0] *= -1.0  # mirrored UVs: negative determinant
    return J


TEXTURE = np.random.default_rng(0).uniform(0.1, 0.9, (37, 64, 3)).astype(np.float32)
LEVELS = None


def levels():
    global LEVELS
    if LEVELS is None:
        from ewa_texture_filter.core import box_pyramid
        LEVELS = reference.Pyramid(box_pyramid.build_levels(TEXTURE))
    return LEVELS


@settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(jacobian_batches(), st.sampled_from(["gaussian", "paper", "box", "blackman_harris"]),
       st.sampled_from(WRAPS))
def test_any_jacobian_gives_a_finite_lookup_within_budget_and_range(J, kernel_name, wrap):
    kernel = kernels.make(kernel_name)
    pyramid = levels()
    plan = fp.plan(J, kernel, pyramid.width, pyramid.height, SETTINGS)
    for name in ("to_kernel", "support", "texel_bound", "major", "minor", "anisotropy"):
        assert np.all(np.isfinite(getattr(plan, name))), name
    assert np.all(plan.anisotropy <= SETTINGS.max_anisotropy * (1 + 1e-9))
    assert np.all((plan.level >= 0) & (plan.level < len(pyramid.sizes)))
    budgeted = ~plan.coarsest
    # the budget bounds the disc that holds the support: reach^2 times it for square kernels
    budget = SETTINGS.texel_budget * kernel.reach**2
    assert np.all(plan.texel_bound[budgeted] <= budget)

    t0 = np.random.default_rng(1).uniform(-100, 100, (BATCH, 2))
    out, stats = reference.mirror_filter(pyramid, t0, J, kernel, wrap=wrap,
                                         settings=SETTINGS, return_stats=True)
    assert np.all(np.isfinite(out))
    assert np.all(stats["texels"] <= budget)
    # in float64: a float32 bound would swallow the 1e-12 of rounding allowed
    low = 0.0 if wrap == "clip" else TEXTURE.min(axis=(0, 1)).astype(np.float64)
    assert np.all(out >= low - 1e-12)
    assert np.all(out <= TEXTURE.max(axis=(0, 1)).astype(np.float64) + 1e-12)
