# SPDX-License-Identifier: GPL-3.0-or-later
"""A data texture's read at one sample per pixel: one jittered sample of the pixel filter.

Shading is not linear in a data texture (roughness, a normal map), so the
pixel must average the *shading*, not shade the filtered value. At N samples Cycles
jitters each sample over the pixel filter and the converted node's own read where it
lands averages the shading. At one sample Cycles puts the sample on the pixel centre
(``../shared/NOTES.md``): the read is the texel under the centre in every frame, a fixed
pattern (moiré on fine data) that no number of frames averages away. So at one sample
the node path reads the data texture where a jittered sample would have landed: the
centre moved by ``J d`` (``J`` the footprint's UV per pixel), ``d`` drawn from the
pixel filter with a per-pixel, per-frame random number (White Noise of the position and
of the render's seed). Its mean over frames is the filter's average of the shading
(stochastic filtering after shading: Pharr, Wronski, Salvi & Fajardo 2024), at the
cost of one read and the footprint (docs/math.md, "Data at one sample").

Cycles samples its pixel filter separably, one axis at a time, so ``d`` is two
independent draws from the filter's marginal. Each is made as a Color Ramp makes it:
the random ``r`` folded to ``|2r - 1|``, through the inverse CDF of ``|x|`` as a
piecewise-linear ramp of ``RAMP_STOPS`` stops, signed by ``2r - 1``. Between stops the
draw is uniform, so each stop interval carries exactly the kernel's probability mass
there; ``offset_ramp`` places the stops so that no interval is wide in either the
probability or the offset, then scales the offsets so that the draws' variance is the
kernel's (uniform within an interval, they would be 0.2-0.3 % wider: a filter's second
moment is what a smooth texture's mean depends on first).
"""

import numpy as np

from . import expr as E
from . import node_filter

#: A Color Ramp holds at most this many elements (Blender's MAXCOLORBAND).
RAMP_STOPS = 32
_GRID = 2049


def _marginal(kernel):
    """The kernel's marginal density of ``|x|`` on a grid over [0, 1] (units of its
    radius), and the grid."""
    x = np.linspace(0.0, 1.0, _GRID)
    across = np.linspace(-1.0, 1.0, 401)
    density = kernel.evaluate(x[:, None], across[None, :]).sum(axis=1)
    return x, np.maximum(density, 0.0)


def offset_ramp(kernel):
    """The Color Ramp's (positions, offsets): the inverse CDF of ``|x|`` under
    ``kernel``'s marginal, offsets in units of ``kernel.radius_px``. Positions are
    where the mean of the CDF and ``|x|`` is evenly spaced (probability and offset both
    finely split); the first stop is (0, 0), the last (1, near the support's edge)."""
    x, density = _marginal(kernel)
    steps = 0.5 * (density[1:] + density[:-1]) * np.diff(x)
    cdf = np.concatenate([[0.0], np.cumsum(steps)])
    if cdf[-1] <= 0.0:
        raise ValueError(f"kernel {kernel.name!r} has no mass on its axis")
    cdf /= cdf[-1]
    support = x[np.nonzero(density > 0.0)[0][-1]] if density[-1] == 0.0 else 1.0
    blend = np.minimum(0.5 * (cdf + x / support), 1.0)  # rising: cdf and x both rise
    targets = np.linspace(0.0, 1.0, RAMP_STOPS)
    offsets = np.interp(targets, blend, x)
    positions = np.interp(offsets, x, cdf)
    positions[0], positions[-1] = 0.0, 1.0
    offsets[0], offsets[-1] = 0.0, support
    keep = np.concatenate([[True], np.diff(positions) > 1e-6])  # a ramp's positions rise
    ramp = positions[keep], offsets[keep]
    mass = 0.5 * (density[1:] * x[1:] ** 2 + density[:-1] * x[:-1] ** 2) * np.diff(x)
    variance = mass.sum() / np.sum(steps)
    # within the support, and within a ramp's [0, 1] (its alpha is clamped there)
    return ramp[0], np.minimum(ramp[1] * np.sqrt(variance / second_moment(ramp)), 1.0)


def offsets(randoms, ramp):
    """Pixel offsets (units of the kernel's radius) of uniform ``randoms`` in [0, 1)
    through ``ramp`` (``offset_ramp``), as the graph makes them."""
    folded = 2.0 * np.asarray(randoms, dtype=np.float64) - 1.0
    positions, values = ramp
    return np.sign(folded) * np.interp(np.abs(folded), positions, values)


def second_moment(ramp):
    """The variance of the ramp's draws (units of the radius squared): exact for its
    piecewise-uniform density."""
    positions, values = ramp
    mass = np.diff(positions)
    low, high = values[:-1], values[1:]
    return float(np.sum(mass * (low * low + low * high + high * high) / 3.0))


#: The jitter graph's group input (the texture coordinate) and its Value nodes, written
#: before each render.
INPUTS = (("Vector", E.VECTOR),)
VALUES = {
    "EWA Seed": 0.0,  # differs per render seed and, with an animated seed, per frame
    "EWA Sample Radius": 1.5,  # the pixel filter's radius in pixels; 0: no footprint
}


def graph(ramp):
    """The coordinate a jittered sample of the pixel filter would have read: the centre
    moved by the footprint's UV per pixel times two draws through the Color Ramp
    ``ramp`` ((positions, offsets) tuples, ``offset_ramp``), the randoms White Noise of
    the position and the render's seed. {group output: expression} over ``INPUTS``."""
    uv = E.inp("Vector", E.VECTOR)
    row_u, row_v = node_filter.footprint_rows(uv)
    seed = E.value("EWA Seed", VALUES["EWA Seed"])
    radius = E.value("EWA Sample Radius", VALUES["EWA Sample Radius"])
    position = E.out(E.node("ShaderNodeNewGeometry"), "Position", E.VECTOR)
    noise = E.node("ShaderNodeTexWhiteNoise", {"Vector": position, "W": seed},
                   noise_dimensions="4D")
    randoms = E.out(noise, "Color", E.VECTOR)
    draws = []
    for k in (0, 1):
        folded = E.madd(E.component(randoms, k), 2.0, -1.0)
        inverse_cdf = E.node("ShaderNodeValToRGB", {"Fac": E.math("ABSOLUTE", folded)},
                             ramp=ramp)
        signed = E.math("SIGN", folded) * E.out(inverse_cdf, "Alpha", E.FLOAT)
        draws.append(signed * radius)
    offset = E.combine(draws[0], draws[1])
    return {"Vector": uv + E.combine(E.dot(row_u, offset), E.dot(row_v, offset))}
