# SPDX-License-Identifier: GPL-3.0-or-later
"""The texture pass's combination (core.texture_pass): what it corrects, where it leaves
the render alone, and that the compositor's netlist computes what NumPy does."""

import numpy as np
import pytest

from ewa_texture_filter.core import expr, netlist
from ewa_texture_filter.core import texture_pass as tp

SHAPE = (6, 5)


def _surface(cover=1.0, ids=0.3, square=None):
    cover, ids = np.broadcast_to(cover, SHAPE), np.broadcast_to(ids, SHAPE)
    square = ids * ids if square is None else np.broadcast_to(square, SHAPE)
    return np.stack([cover, ids, square], -1).astype(np.float64)


def _layers(rng, weight=0.6, light=2.0, emission_strength=0.0, dark=False):
    """A beauty and a pass over one surface of constant diffuse ``weight``: the beauty's
    colour read noisy, the pass's exact."""
    exact = rng.uniform(0.05, 0.9, SHAPE + (3,))
    read = np.clip(exact + rng.normal(0.0, 0.1, exact.shape), 0.02, None)
    if dark:
        read[0, 0] = 0.0
    zero = np.zeros_like(exact)
    emission = read if emission_strength else zero
    beauty = {"DiffCol": weight * read, "DiffDir": np.full_like(exact, 0.75 * light),
              "DiffInd": np.full_like(exact, 0.25 * light), "Emit": emission_strength * emission,
              tp.AOV_DIFFUSE: read, tp.AOV_EMISSION: emission, tp.AOV_SURFACE: _surface(),
              "Denoising Albedo": weight * read}
    beauty["Image"] = beauty["DiffCol"] * light + beauty["Emit"] + 0.01  # + glossy, say
    texture_pass = {tp.AOV_DIFFUSE: exact, tp.AOV_EMISSION: exact if emission_strength else zero,
                    tp.AOV_SURFACE: _surface()}
    return exact, beauty, texture_pass


def test_a_constant_weight_takes_the_exact_colour():
    exact, beauty, texture_pass = _layers(np.random.default_rng(1))
    result = tp.combine(beauty, texture_pass)
    assert np.allclose(result["Image"], 0.6 * exact * 2.0 + 0.01, atol=1e-12)
    assert result["Mask"].min() == 1.0
    guided = tp.combine(beauty, texture_pass, denoised=True)
    assert np.allclose(guided["Albedo"], 0.6 * exact, atol=1e-12)  # the denoiser's guide
    assert np.allclose(guided["Noisy"] + guided["Emission"], result["Image"], atol=1e-12)


def test_the_denoiser_never_sees_the_exact_emission():
    """Emission corrected is noise-free: it goes round the denoiser (out of its image and
    of its albedo guide, where Cycles counts it) and is added after."""
    exact, beauty, texture_pass = _layers(np.random.default_rng(8), weight=0.0, light=0.0,
                                          emission_strength=2.0)
    beauty["Denoising Albedo"] = beauty["Emit"]  # a pure emitter's albedo in Cycles
    guided = tp.combine(beauty, texture_pass, denoised=True)
    assert np.allclose(guided["Emission"], 2.0 * exact, atol=1e-12)
    assert np.allclose(guided["Noisy"], 0.01, atol=1e-12)  # what is not the emission
    assert np.allclose(guided["Albedo"], 0.0, atol=1e-12)


def test_emission_takes_the_exact_colour_times_its_strength():
    exact, beauty, texture_pass = _layers(np.random.default_rng(2), weight=0.0, light=0.0,
                                          emission_strength=3.0)
    result = tp.combine(beauty, texture_pass)
    assert np.allclose(result["Image"], 3.0 * exact + 0.01, atol=1e-12)


def test_nothing_changes_where_the_beauty_read_the_exact_colour():
    exact, beauty, texture_pass = _layers(np.random.default_rng(3))
    beauty[tp.AOV_DIFFUSE] = exact
    beauty["DiffCol"] = 0.6 * exact
    assert np.array_equal(tp.combine(beauty, texture_pass)["Image"], beauty["Image"])


@pytest.mark.parametrize("where", ["silhouette", "two surfaces", "another surface at the centre",
                                   "seen through a transparent one"])
def test_pixels_not_one_surface_alone_keep_the_render(where):
    exact, beauty, texture_pass = _layers(np.random.default_rng(4))
    if where == "silhouette":
        beauty[tp.AOV_SURFACE] = _surface(cover=0.75, ids=0.75 * 0.3, square=0.75 * 0.09)
    elif where == "two surfaces":  # half the samples on id 0.3, half on 0.5
        beauty[tp.AOV_SURFACE] = _surface(ids=0.4, square=(0.09 + 0.25) / 2)
    elif where == "seen through a transparent one":  # AOVs add up along the chain
        beauty[tp.AOV_SURFACE] = _surface(cover=2.0, ids=0.6, square=0.18)
    else:
        texture_pass[tp.AOV_SURFACE] = _surface(ids=0.7)
    result = tp.combine(beauty, texture_pass)
    assert result["Mask"].max() == 0.0
    assert np.array_equal(result["Image"], beauty["Image"])


def test_a_black_read_is_not_divided_by():
    exact, beauty, texture_pass = _layers(np.random.default_rng(5), dark=True)
    result = tp.combine(beauty, texture_pass)
    assert np.isfinite(result["Image"]).all()
    # the weight measured against DARK: the correction is at most the exact colour's
    assert np.all(result["Image"][0, 0] <= exact[0, 0] * 2.0 + 0.01 + 1e-12)
    assert np.all(result["Image"] >= 0.0)


def test_the_diffuse_weight_is_at_most_one():
    exact, beauty, texture_pass = _layers(np.random.default_rng(6))
    beauty["DiffCol"] = 5.0 * beauty[tp.AOV_DIFFUSE]  # not a diffuse weight: clamped to 1
    result = tp.combine(beauty, texture_pass)
    expected = beauty["Image"] + (exact - beauty[tp.AOV_DIFFUSE]) * 2.0
    assert np.allclose(result["Image"], expected, atol=1e-12)


@pytest.mark.parametrize("denoised", [False, True])
def test_the_compositor_netlist_computes_the_expressions(denoised):
    """What the add-on builds in the compositor (the lowered netlist) is the NumPy mirror."""
    rng = np.random.default_rng(7)
    n = 500
    inputs = {name: rng.uniform(-0.1, 1.2, n) for name, _ in tp.inputs(denoised)}
    inputs[tp.SURFACE_COVER] = rng.choice([1.0, 0.9999999, 0.5, 2.0], n)
    inputs[tp.SURFACE_ID2] = inputs[tp.SURFACE_ID] ** 2 + rng.choice([0.0, 1e-3], n)
    inputs[tp.PASS_SURFACE_ID] = inputs[tp.SURFACE_ID] + rng.choice([0.0, 1e-2], n)
    outputs = tp.combination(denoised)
    env = expr.Env(n, inputs=inputs)
    expected = dict(zip(outputs, expr.evaluate(list(outputs.values()), env)))
    got = netlist.run_netlist(netlist.lower(outputs, tp.inputs(denoised)), env)
    assert set(got) == set(expected)
    for name in expected:
        assert np.array_equal(got[name], expected[name]), name
    mask = expr.evaluate([tp.one_surface()], env)[0]
    assert 0 < mask.sum() < n  # both sides of the mask are exercised


def test_surface_ids_differ_per_object_and_material():
    ids = {tp.surface_id(r, k) for r in (0.0, 0.25, 0.9) for k in range(4)}
    assert len(ids) == 12 and all(0.0 <= i < 1.0 for i in ids)
