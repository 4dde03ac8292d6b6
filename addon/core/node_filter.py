# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path's filter, written once: the expressions (``core.expr``) that both the
node graph (``addon/node_path``, lowered to Cycles' own nodes, so it runs on every
Cycles device) and its NumPy mirror (``filter_lookups``, ``plan``) come from. It
filters with a few *probes* rather than a texel walk (docs/math.md, "The node path"):

- **Levels** (``gaussian_pyramid``, packed by ``node_atlas``): level 0 is the texture's
  own texels, whose Cubic read is their cubic B-spline (variance 1/3 texel^2); level
  ``l >= 1`` holds the texture blurred by a Gaussian of variance ``2^(l - 1)`` level-0
  texels^2, stored as B-spline coefficients, so that one Cubic read *is* that Gaussian.
- **Footprint** (``footprint_rows``): d(u, v) per pixel from two Bump nodes and the
  camera; the pixel kernel's covariance in texture space is ``v_k J J^T`` plus the
  reconstruction's variance (the converted node's Closest, Linear or Cubic look). Its
  eigenvalues are the major and minor variances, its major eigenvector the probe line.
- **Read blur** ``b``: the minor variance, raised where the probes would stand
  further apart than ``PROBE_SPACING`` read deviations (no ripple, no aliasing: the
  result blurs along the minor axis instead), met by blending the two levels around it.
- **Probes**: K points along the major axis, evenly spaced over +-``PROBE_SPAN``
  deviations of the kernel's marginal along the pixel direction that maps to the
  major axis, weighted by that marginal (``Probes``), spread so that their variance
  plus ``b`` is the major variance.
- **Magnified**: where the footprint's area (the geometric mean of ``b`` and the major
  variance) is below level 0's variance (1/3), the converted node's own read at the
  centre is blended in (its look); between 1/3 and 1 the probes blend the texels'
  B-spline with level 1 (docs/math.md section 8, measured there).
"""

import math
from dataclasses import dataclass

import numpy as np

from . import constants, reconstruction
from . import expr as E
from .gaussian_pyramid import GAUSSIAN_VARIANCE, SOURCE_VARIANCE

#: The probes stand at most this many read deviations apart along the major axis.
PROBE_SPACING = constants.NODE_PROBE_SPACING
#: The probes cover +- this many deviations of the kernel's marginal.
PROBE_SPAN = constants.NODE_PROBE_SPAN


@dataclass(frozen=True)
class Probes:
    """K probe positions (in deviations of the kernel's marginal) and their weights: the
    mean of the marginal along a pixel axis and along a diagonal. The separable
    Blackman-Harris differs between the two by up to 2 % of a weight; blending them per
    pixel by the major axis' direction measured no better against the pixel's integral
    (grazing, tilted plane and tunnel, 128²: within 1 %, the mean better on two of three)
    and cost two nodes a probe."""

    positions: tuple
    weights: tuple

    @property
    def count(self):
        return len(self.positions)


def _marginal(kernel, positions, angle):
    """The kernel's marginal along the unit pixel direction at ``angle``, at ``positions``
    given in its own deviations (numerical line integrals; normalised to sum 1)."""
    sigma = math.sqrt(kernel.second_moment_px2())
    reach = kernel.reach * kernel.radius_px
    across = np.linspace(-reach, reach, 801)
    a = np.asarray(positions)[:, None] * sigma
    c, s = math.cos(angle), math.sin(angle)
    x, y = a * c - across * s, a * s + across * c
    w = kernel.evaluate(x / kernel.radius_px, y / kernel.radius_px).sum(axis=1)
    return w / w.sum()


def probes(kernel, count):
    """The probe pattern of ``count`` probes for ``kernel`` (midpoints over +-PROBE_SPAN)."""
    if count < 1:
        raise ValueError(f"probe count must be at least 1, got {count}")
    if count == 1:
        return Probes((0.0,), (1.0,))
    u = PROBE_SPAN * (2.0 * (np.arange(count) + 0.5) / count - 1.0)
    weights = 0.5 * (_marginal(kernel, u, 0.0) + _marginal(kernel, u, math.pi / 4.0))
    return Probes(tuple(u), tuple(weights / weights.sum()))


# -- the filter, written once (core.expr): the graph and its NumPy mirror ------------------

#: Group sockets of the filter graph: the texture coordinate, the previous texture's
#: result the filter waits for (``node_path.sequence_tree``), the converted node's own
#: read (its look where the footprint is finer than the texels), and the rows of the
#: footprint (d(u, v) per pixel: ``footprint_rows``).
INPUTS = (("Vector", E.VECTOR), ("Sequence", E.FLOAT), ("Source Color", E.VECTOR),
          ("Source Alpha", E.FLOAT))
OUTPUTS = ("Color", "Alpha")
#: Value nodes written before each render (name -> what a saved file keeps).
RENDER_VALUES = {
    "EWA Kernel Variance": 0.1726,  # the kernel's per-axis variance x scale^2, px^2
    "EWA Focal Pixels": 1000.0,  # f / sensor x the fitted resolution (perspective)
    "EWA Pixel Size": 0.01,  # world units per pixel (orthographic)
    "EWA Perspective": 1.0,  # 1 perspective, 0 orthographic
    "EWA Footprint": 1.0,  # 0: no footprint (panoramic cameras): the node's read
}
#: Value nodes of one texture (its baked atlas), written when a graph is made for it.
TEXTURE_VALUES = {"EWA Width": 512.0, "EWA Height": 512.0, "EWA Atlas Width": 1036.0,
                  "EWA Atlas Height": 1040.0, "EWA Levels": 19.0}
#: The images a filter graph reads: the atlas (Cubic reads) and its level table (Closest).
ATLAS_SLOT, TABLE_SLOT = "atlas", "table"
#: Bump distance: keeps d |grad u| within 1e-3 .. 1e3 for UV densities of 1e-3 .. 1e3 per unit.
BUMP_DISTANCE = 1.0


@dataclass(frozen=True)
class Shape:
    """What a filter graph is built from: one graph (a template) per shape, copied per
    texture (whose size and atlas are Values and images, not part of the shape)."""

    probes: Probes
    wrap: str = "repeat"
    recon_variance: float = 1.0 / 6.0  # the converted node's look (Linear)
    max_anisotropy: float = constants.DEFAULT_MAX_ANISOTROPY
    alpha: bool = False  # the atlas has an alpha channel the group outputs
    straight: bool = False  # the converted node gave straight (unassociated) colour
    tiled: bool = False  # a UDIM atlas set: the graph filters the tile under the centre


def _values(names):
    return {name: E.value(name, default) for name, default in names.items()}


def footprint_rows(uv):
    """d(u, v) per pixel at the shading point, as two rows (du/dx, du/dy, 0) and
    (dv/dx, dv/dy, 0): the world-space gradients of u and v from two Bump nodes whose
    heights are u and v (the ray cone cancels for a height linear over the triangle:
    NOTES), dotted with dP per pixel from the camera: ``(depth / f_px) (R - V (R.N)/(V.N))``
    for perspective, ``px (R - F (R.N)/(F.N))`` for orthographic cameras (both tangent
    to the surface, so the gradient's normal part drops out of the dot products)."""
    values = _values(RENDER_VALUES)
    geometry = E.node("ShaderNodeNewGeometry")
    position = E.out(geometry, "Position", E.VECTOR)
    normal = E.out(geometry, "Normal", E.VECTOR)

    def to_world(vector, kind):
        transform = E.node("ShaderNodeVectorTransform", {"Vector": vector}, vector_type=kind,
                           convert_from="CAMERA", convert_to="WORLD")
        return E.out(transform, "Vector", E.VECTOR)

    origin = to_world((0.0, 0.0, 0.0), "POINT")
    right, up = to_world((1.0, 0.0, 0.0), "VECTOR"), to_world((0.0, 1.0, 0.0), "VECTOR")
    forward = E.vmath("NORMALIZE", to_world((0.0, 0.0, -1.0), "VECTOR"))
    view = position - origin
    perspective = values["EWA Perspective"]
    ray = E.mix(perspective, forward, view)
    per_pixel = E.mix(perspective, values["EWA Pixel Size"],
                      E.dot(view, forward) / values["EWA Focal Pixels"])
    ray_n = E.dot(ray, normal)
    dp = [(axis - ray * (E.dot(axis, normal) / ray_n)) * per_pixel for axis in (right, up)]
    rows = []
    for k in (0, 1):
        bump = E.node("ShaderNodeBump", {"Height": E.component(uv, k), "Normal": normal,
                                         "Strength": 1.0, "Distance": BUMP_DISTANCE})
        bumped = E.out(bump, "Normal", E.VECTOR)
        # g = -(N_b - (N_b.N) N) / (d (N_b.N)); g.dP = -(N_b.dP) / (d (N_b.N)) as N.dP = 0
        scale = E.math("DIVIDE", -1.0 / BUMP_DISTANCE, E.dot(bumped, normal))
        rows.append(E.combine(E.dot(bumped, dp[0]), E.dot(bumped, dp[1])) * scale)
    return rows


def _plan(shape, ju, jv):
    """The footprint arithmetic (docs/math.md §8) from J's rows in level-0 texels per
    pixel: {name: expression} of the read variance and its level pair and blend, the
    magnified blend and the probe step (texels per deviation of the pattern) along the
    major axis."""
    values = _values(RENDER_VALUES)
    kv, r = values["EWA Kernel Variance"], shape.recon_variance
    a, c, b = E.dot(ju, ju), E.dot(jv, jv), E.dot(ju, jv)
    half_sum, half_diff = (a + c) * 0.5, (a - c) * 0.5
    root = E.sqrt(half_diff * half_diff + b * b)
    major_var = E.madd(kv, half_sum + root, r)
    minor_var = E.maximum(E.madd(kv, E.maximum(half_sum - root, 0.0), r),
                          major_var * (1.0 / (shape.max_anisotropy * shape.max_anisotropy)))
    # Major eigenvector at half the angle of (a - c, 2b).
    angle = E.math("ARCTAN2", b * 2.0, a - c) * 0.5
    e1 = E.combine(E.math("COSINE", angle), E.math("SINE", angle))
    probes_ = shape.probes
    u = np.asarray(probes_.positions)
    if probes_.count > 1:
        spread = float(np.dot(probes_.weights, u * u))
        gap = (u[1] - u[0]) ** 2 / (spread * PROBE_SPACING ** 2)
        read_var = E.maximum(minor_var, major_var * (gap / (1.0 + gap)))
    else:
        read_var = major_var
    # Levels around the read variance: below 1 the texels (1/3) and level 1, from 1 on
    # the Gaussian levels l and l + 1, 2^(l - 1) apart; the blend matches the variance.
    gaussian = E.math("GREATER_THAN", read_var, GAUSSIAN_VARIANCE)
    octave = E.math("FLOOR", E.math("LOGARITHM", E.maximum(read_var / GAUSSIAN_VARIANCE, 1.0),
                                    2.0))
    top = E.value("EWA Levels", TEXTURE_VALUES["EWA Levels"])
    level = E.minimum(octave + gaussian, top - 2.0)
    low_gaussian = E.math("POWER", 2.0, level - 1.0) * GAUSSIAN_VARIANCE
    low = E.madd(gaussian, low_gaussian - SOURCE_VARIANCE, SOURCE_VARIANCE)
    gap_01 = GAUSSIAN_VARIANCE - SOURCE_VARIANCE
    width = E.madd(gaussian, low_gaussian - gap_01, gap_01)
    blend = E.math("DIVIDE", read_var - low, width, clamp=True)
    footprint_on = values["EWA Footprint"]
    if r < SOURCE_VARIANCE:  # a Cubic source is the texels' B-spline: no blend
        area = E.sqrt(read_var * major_var)
        magnified = E.math("DIVIDE", area - r, SOURCE_VARIANCE - r, clamp=True) * footprint_on
    else:
        magnified = footprint_on
    plan = {"read_variance": read_var, "level": level, "level_blend": blend,
            "magnified_blend": magnified, "major_variance": major_var}
    if probes_.count > 1:
        probe_var = E.maximum(major_var - E.maximum(read_var, SOURCE_VARIANCE), 0.0)
        plan["major"] = e1 * E.sqrt(probe_var / spread)
    return plan


def _texel_rows(row_u, row_v, sequence):
    """J's rows in level-0 texels (x = u W, y = (1 - v) H), clamped to +-MAX_AXIS_TEXELS
    (NaN to its negative): the plan after them waits for ``sequence``."""
    width = E.gate(E.value("EWA Width", TEXTURE_VALUES["EWA Width"]), sequence)
    height = E.gate(E.value("EWA Height", TEXTURE_VALUES["EWA Height"]), sequence)
    limit = constants.MAX_AXIS_TEXELS
    clamp = lambda row: E.minimum(E.maximum(row, (-limit,) * 3), (limit,) * 3)
    return clamp(row_u * width), clamp(row_v * -height)


def _level_places(level, tile):
    """Where levels l and l + 1 stand in the atlas, in atlas UV: per level its corner
    ``at`` (the level's texel (0, 0) corner, v up) and ``extent`` (its size, v negative),
    read from the level table (x, y, W_l, H_l per texel; Closest). Made of Math nodes:
    an Image Texture node leaves its outputs' derivatives unset where Blender 5.2
    differentiates the graph (an atlas read through its texture cache), and Math nodes
    carry none, so the atlas reads' mip level stays 0 (the probes' running sum passes a
    Mix node, which carries none either)."""
    values = _values(TEXTURE_VALUES)
    levels = values["EWA Levels"]
    across, down = 1.0 / values["EWA Atlas Width"], 1.0 / values["EWA Atlas Height"]
    places = []
    for side in (0, 1):
        index = level + (side + 0.5)
        rect, height = E.image(TABLE_SLOT, E.combine(index / levels, 0.5), "Closest")
        x, y, width = (E.component(rect, k) for k in (0, 1, 2))
        at = E.combine(x * across, E.madd(y, -down, 1.0))
        if tile is not None:
            at = at + tile
        places.append({"at": at, "extent": E.combine(width * across, height * -down),
                       "size": E.combine(E.detach(width), E.detach(height)),
                       "inverse": E.combine(across, -down)})
    return places


def _tile(uv):
    """The UV within the tile Cycles' node reads at ``uv`` (column (int)u, row (int)v,
    truncated toward zero: ``udim.tile_of``), and the offset that, added to atlas UV in
    [0, 1], makes the node read that tile's file. A negative column or row moves one
    further down, so that the node's truncation finds no tile there either (magenta, as
    Blender's node shows at u <= -1)."""
    local, offset = [], []
    for k in (0, 1):
        part = E.component(uv, k)
        index = E.math("TRUNC", part)
        local.append(part - index)
        offset.append(index - E.math("LESS_THAN", index, -0.5))
    return E.combine(local[0], local[1]), E.combine(offset[0], offset[1])


def _texture_position(uv, wrap, sequence):
    """q = (u, 1 - v), wrapped once first where the wrap is periodic (float precision at
    large UVs), made of Math nodes (``expr.detach``): the atlas reads' coordinates carry
    no derivatives, so Blender 5.2's texture cache reads the atlas's texels as baked.
    Computed after ``sequence``, as all of the filter after the footprint."""
    u, v = E.gate(E.component(uv, 0), sequence), 1.0 - E.gate(E.component(uv, 1), sequence)
    if wrap == "repeat":
        u, v = E.math("FRACT", u), E.math("FRACT", v)
    elif wrap == "mirror":
        u, v = E.math("WRAP", u, 2.0, 0.0), E.math("WRAP", v, 2.0, 0.0)
    else:
        u = E.detach(u)
    return E.combine(u, v)


def _wrapped(position, wrap):
    """A texture position q = (u, 1 - v) moved into [0, 1]^2 per ``wrap`` (every level
    spans the same q): Repeat its fraction, Extend clamped, Mirror folded; Clip (per
    level) is ``_clipped``."""
    if wrap == "repeat":
        return E.vmath("FRACTION", position)
    if wrap == "extend":
        return E.minimum(E.maximum(position, (0.0, 0.0, 0.0)), (1.0, 1.0, 1.0))
    if wrap == "mirror":
        folded = E.vmath("FRACTION", E.madd(position, (0.5, 0.5, 0.5), (-0.5, -0.5, -0.5)))
        return E.vmath("ABSOLUTE", E.madd(folded, (2.0, 2.0, 2.0), (-1.0, -1.0, -1.0)))
    return position


def _clipped(position, place):
    """Clip: atlas UV of the position in the level's texels held to one texel beyond its
    edge (the zero gutter lies beyond), and 1 where that did not move it, else 0."""
    texels = position * place["size"]
    held = E.minimum(E.maximum(texels, (-1.0, -1.0, 0.0)), place["size"] + (1.0, 1.0, 0.0))
    inside = E.math("LESS_THAN", E.vmath("DISTANCE", held, texels), 1e-6)
    return E.madd(held, place["inverse"], place["at"]), inside


def lookup(shape, uv, row_u, row_v, source_color, source_alpha, sequence=0.0,
           magnify=True):
    """The filtered (Color, Alpha) at texture coordinate ``uv`` with footprint rows
    ``row_u``, ``row_v`` (``footprint_rows``): K probes along the major axis, each two
    Cubic reads of the atlas (levels l and l + 1, weighted by the level blend and the
    probe's weight), blended with the converted node's own read ``source_*`` where the
    footprint is finer than the texels' B-spline (``magnify``). Probe k's coordinate waits for probe
    k - 1's sum (a gate): nothing of a probe is computed ahead or left waiting on
    Cycles' SVM stack, whichever order Cycles schedules in."""
    ju, jv = _texel_rows(row_u, row_v, sequence)
    plan = _plan(shape, ju, jv)
    tile = None
    if shape.tiled:
        uv, tile = _tile(uv)
    start = _texture_position(uv, shape.wrap, sequence)
    places = _level_places(plan["level"], tile)
    values = _values(TEXTURE_VALUES)
    probes_ = shape.probes
    if probes_.count > 1:
        step = plan["major"] * E.combine(1.0 / values["EWA Width"], 1.0 / values["EWA Height"])
    # One running sum (and one of alpha) over the probes: each probe's two reads mixed
    # by the level blend, weighted; the next probe waits for it (a gate), so Cycles keeps
    # one probe's values on its stack at a time under either scheduler.
    total = alpha_total = None
    blend = plan["level_blend"]
    for u_k, weight in zip(probes_.positions, probes_.weights):
        position = start
        if probes_.count > 1:
            stride = (u_k,) * 3 if total is None else E.gate((u_k,) * 3, total)
            position = E.madd(step, stride, start)
        wrapped = _wrapped(position, shape.wrap)
        reads = []
        for place in places:
            inside = None
            if shape.wrap == "clip":
                coords, inside = _clipped(position, place)
            else:
                coords = E.madd(wrapped, place["extent"], place["at"])
            color, alpha = E.image(ATLAS_SLOT, coords, "Cubic")
            if inside is not None:
                color, alpha = color * inside, alpha * inside
            reads.append((color, alpha))
        color = E.mix(blend, reads[0][0], reads[1][0])
        total = color * ((weight,) * 3) if total is None else E.madd(color, (weight,) * 3, total)
        if shape.alpha:
            alpha = E.mix(blend, reads[0][1], reads[1][1])
            alpha_total = alpha * weight if alpha_total is None else \
                E.madd(alpha, weight, alpha_total)
    color = total
    alpha = alpha_total if shape.alpha else source_alpha
    if shape.alpha and shape.straight:  # the atlas is premultiplied; the node gave straight
        color = color / E.maximum(alpha, 1e-8)
    if not magnify:
        return color, alpha
    if shape.alpha:
        alpha = E.mix(plan["magnified_blend"], source_alpha, alpha)
    return E.mix(plan["magnified_blend"], source_color, color), alpha


def graph(shape):
    """The filter graph of ``shape``: {group output: expression} over ``INPUTS``."""
    uv = E.inp("Vector", E.VECTOR)
    row_u, row_v = footprint_rows(uv)
    color, alpha = lookup(shape, uv, row_u, row_v, E.inp("Source Color", E.VECTOR),
                          E.inp("Source Alpha", E.FLOAT), E.inp("Sequence", E.FLOAT))
    return {"Color": color, "Alpha": alpha}


# -- the mirror: the same expressions in NumPy ---------------------------------------------

@dataclass(frozen=True)
class Footprints:
    """Per lookup: read variance, levels and blend, magnified blend, probe line."""

    read_variance: np.ndarray
    level: np.ndarray
    level_blend: np.ndarray
    magnified_blend: np.ndarray
    major: np.ndarray  # (N, 2) probe step per deviation, level-0 texels


def _rows_env(J, size, kernel_variance, levels, extra=None):
    """The inputs that feed J (N, 2, 2; level-0 texels per pixel, x right, y down) to
    ``_texel_rows`` for a ``size`` (W, H) texture: its rows per unit of u and of v."""
    J = np.asarray(J, dtype=np.float64)
    W, H = size
    zero = np.zeros(J.shape[0])
    inputs = {"row_u": np.stack([J[:, 0, 0] / W, J[:, 0, 1] / W, zero], -1),
              "row_v": np.stack([-J[:, 1, 0] / H, -J[:, 1, 1] / H, zero], -1)}
    values = {"EWA Kernel Variance": kernel_variance, "EWA Width": W, "EWA Height": H,
              "EWA Levels": levels}
    env = E.Env(J.shape[0], inputs=dict(inputs, **(extra or {})), values=values)
    return env


def plan(J, kernel_variance, recon_variance, probes_, top_level,
         max_anisotropy=constants.DEFAULT_MAX_ANISOTROPY, size=(1.0, 1.0)):
    """The graph's footprint arithmetic for N lookups, evaluated: ``J`` (N, 2, 2)
    level-0 texels per pixel, ``kernel_variance`` the kernel's per-axis variance in
    pixels^2, ``top_level`` the last level's index (the table holds top_level + 1)."""
    shape = Shape(probes_, recon_variance=recon_variance, max_anisotropy=max_anisotropy)
    env = _rows_env(J, size, kernel_variance, top_level + 1)
    ju, jv = _texel_rows(E.inp("row_u", E.VECTOR), E.inp("row_v", E.VECTOR), 0.0)
    exprs = _plan(shape, ju, jv)
    names = [n for n in ("read_variance", "level", "level_blend", "magnified_blend", "major")
             if n in exprs]
    with np.errstate(all="ignore"):
        got = dict(zip(names, E.evaluate([exprs[n] for n in names], env)))
    n = env.n
    major = got.get("major", np.zeros((n, 3)))[:, :2]
    return Footprints(got["read_variance"], got["level"].astype(np.int64), got["level_blend"],
                      got["magnified_blend"], major)


#: Probe counts a scene's graphs are made with (each its own template), up to the preset's.
PROBE_COUNTS = (1, 2, 4, 8, 12, 16, 20, 24, 32)
#: Fewer probes serve a footprint as the preset's do when they stand at most this many
#: read deviations apart along its major axis (or no further apart than the preset's):
#: beyond, the sum of the probes' Gaussians is a lumpy copy of the kernel's marginal.
#: Measured on the plane at 45 degrees (192², the NumPy mirror against the pixel's
#: integral): 8 probes at most 1.38 apart equal 20; 4, up to 2.7 apart, were 13 % worse.
SERVED_SPACING = 1.4
#: The share of a scene's footprints allowed to be served by fewer probes than they need.
UNSERVED_SHARE = 0.01


def _spacing(J, kernel_variance, recon_variance, probes_, max_anisotropy):
    """Per footprint, how many read deviations apart ``probes_`` (two or more) stand
    along its major axis (0 where they all stand at the centre)."""
    foot = plan(J, kernel_variance, recon_variance, probes_, 64, max_anisotropy)
    step = (probes_.positions[1] - probes_.positions[0]) * np.linalg.norm(foot.major, axis=1)
    return step / np.sqrt(np.maximum(foot.read_variance, 1e-30))


def scene_probe_count(J, kernel_variance, recon_variance, probes_of, cap,
                      max_anisotropy=constants.DEFAULT_MAX_ANISOTROPY):
    """The fewest probes (of ``PROBE_COUNTS``, at most ``cap``) that serve all but
    ``UNSERVED_SHARE`` of the footprints ``J`` (N, 2, 2; level-0 texels per pixel) a
    render's camera sees as ``cap`` probes would (``SERVED_SPACING``): near-isotropic and
    magnified footprints need one or a few, the probes are for elongated ones (one
    serves a footprint whose probes would all stand at its centre). ``probes_of(count)``
    gives a ``Probes``."""
    J = np.asarray(J, dtype=np.float64).reshape(-1, 2, 2)
    if J.shape[0] == 0:
        return 1
    if cap < 2:
        return cap
    args = (kernel_variance, recon_variance)
    at_cap = _spacing(J, *args, probes_of(cap), max_anisotropy)
    limit = np.maximum(at_cap * (1.0 + 1e-6), SERVED_SPACING)
    for count in (c for c in PROBE_COUNTS if c < cap):
        spacing = np.where(at_cap > 0.0, np.inf, 0.0) if count == 1 else \
            _spacing(J, *args, probes_of(count), max_anisotropy)
        if np.mean(spacing > limit) <= UNSERVED_SHARE:
            return count
    return cap


def filter_lookups(atlas, table, size, p0, J, kernel_variance, recon_variance, probes_,
                   wrap="repeat", source=None, max_anisotropy=constants.DEFAULT_MAX_ANISOTROPY,
                   straight=False):
    """The graph's result for N lookups at level-0 texel positions ``p0`` (N, 2),
    x right, y down the rows; ``size`` (W, H); ``source(p0)`` the converted node's own
    read there (N, C) for the magnified blend, or None for the filter alone. ``J`` as
    ``plan``'s; ``table`` the level table as baked. Returns (N, C), C the atlas's
    channels (the fourth: alpha)."""
    p0 = np.asarray(p0, dtype=np.float64)
    W, H = size
    atlas = np.asarray(atlas)
    channels = atlas.shape[2] if atlas.ndim == 3 else 1
    table = np.asarray(table, dtype=np.float64).reshape(1, -1, 4)
    n = p0.shape[0]
    uv = np.stack([p0[:, 0] / W, 1.0 - p0[:, 1] / H, np.zeros(n)], -1)
    source_color, source_alpha = np.zeros((n, 3)), np.ones(n)
    if source is not None:
        read = np.asarray(source(p0), dtype=np.float64)
        source_color = read[:, :3] if read.shape[1] >= 3 else np.repeat(read[:, :1], 3, 1)
        source_alpha = read[:, 3] if read.shape[1] > 3 else source_alpha
    env = _rows_env(J, size, kernel_variance, table.shape[1],
                    {"Vector": uv, "Source Color": source_color, "Source Alpha": source_alpha})
    env.values.update({"EWA Atlas Width": atlas.shape[1], "EWA Atlas Height": atlas.shape[0]})
    env.images = {ATLAS_SLOT: _reader(atlas), TABLE_SLOT: _reader(table)}
    shape = Shape(probes_, wrap, recon_variance, max_anisotropy, channels == 4, straight)
    color, alpha = lookup(shape, E.inp("Vector", E.VECTOR), E.inp("row_u", E.VECTOR),
                          E.inp("row_v", E.VECTOR), E.inp("Source Color", E.VECTOR),
                          E.inp("Source Alpha", E.FLOAT), magnify=source is not None)
    with np.errstate(all="ignore"):
        color, alpha = E.evaluate([color, alpha], env)
    if channels == 4:
        return np.concatenate([color, alpha[:, None]], axis=1)
    return color[:, :channels]


def _reader(pixels):
    """An ``expr.Env`` image reader of ``pixels`` (Cycles' read, ``reconstruction``)."""
    return lambda coords, interpolation, extension: reconstruction.read_image(
        pixels, coords, interpolation.lower(), extension.lower())


def source_read(texture, wrap, interpolation):
    """The converted node's own read of an (H, W, C) texture at level-0 texel positions:
    what Blender's Image Texture node returns there (for ``filter_lookups``' source)."""
    texture = np.asarray(texture, dtype=np.float64)
    height, width = texture.shape[:2]

    def read(p):
        uv = np.stack([p[:, 0] / width, 1.0 - p[:, 1] / height], axis=-1)
        color, alpha = reconstruction.read_image(texture, uv, interpolation, wrap)
        return color[:, :texture.shape[2]] if texture.shape[2] < 3 else \
            (np.concatenate([color, alpha[:, None]], 1) if texture.shape[2] == 4 else color)

    return read
