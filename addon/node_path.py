# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path: the EWA filter built from Cycles' own shader nodes (no OSL), so it runs
wherever Cycles runs, CPU and every GPU backend. ``core.node_filter`` is its NumPy
mirror and holds the math (docs/math.md, "The node path").

Inside an EWA group tree the path is a set of nodes marked ``ewa_node_path``, rebuilt
whole when what they are built from changes (probe count, texture, wrap): SVM has no
loops, so the probes are unrolled. What changes per render without a rebuild (the
kernel's variance, the camera) sits in Value nodes the add-on writes before each
render (``write_render_values``); a .blend keeps the last written, so it renders on a
machine without the add-on.

Graph, per shading point:
1. UV gradients: two Bump nodes with the U and V of the group's Vector as heights
   give the world-space surface gradients of u and v (NOTES: the ray cone cancels).
2. dP per pixel from the camera (Vector Transform camera -> world of the origin and
   the right and up axes): ``(depth / f_px) (R - V (R.N) / (V.N))`` for perspective,
   ``px (R - F (R.N) / (F.N))`` for orthographic cameras; J = gradients . dP.
3. The footprint arithmetic of ``node_filter.plan``: eigen-decomposition of J J^T, the
   read blur, two level-table reads (Closest) giving the levels' rects, the level blend.
4. K probes, each two Cubic reads of the atlas (level l and l + 1; level 0 the texels), weighted.
5. Blended with the converted node's own read (the group's fallback Image Texture
   node) where the footprint is finer than the texels' B-spline: its look when magnified.

A data texture at one sample per pixel takes ``build_jitter`` instead: the node's own
read moved to where a jittered sample of the pixel filter would have landed
(``core.jitter``; docs/math.md, "Data at one sample").
"""

import math
import os

import bpy

from . import nodes, usage
from .core import constants, gaussian_pyramid, jitter, node_atlas, node_filter, reconstruction

MARK = "ewa_node_path"
#: Value nodes the add-on writes before each render (name -> default).
RENDER_VALUES = {
    "EWA Kernel Variance": 0.1726,  # the kernel's per-axis variance x scale^2, px^2
    "EWA Focal Pixels": 1000.0,  # f / sensor x the fitted resolution (perspective)
    "EWA Pixel Size": 0.01,  # world units per pixel (orthographic)
    "EWA Perspective": 1.0,  # 1 perspective, 0 orthographic
    "EWA Footprint": 1.0,  # 0: no footprint (panoramic cameras): the node's read
}
#: Bump distance: keeps d |grad u| within 1e-3 .. 1e3 for UV densities of 1e-3 .. 1e3 per unit.
BUMP_DISTANCE = 1.0


class _Graph:
    """Node-making shorthands for one tree; every node made is marked as the path's."""

    def __init__(self, tree, x0=-2400, y0=-900):
        self.tree = tree
        self.column = x0
        self.y0 = y0
        self.count = 0

    def node(self, kind, **props):
        node = self.tree.nodes.new(kind)
        node[MARK] = 1
        for key, value in props.items():
            setattr(node, key, value)
        node.location = (self.column + 180 * (self.count // 12), self.y0 - 40 * (self.count % 12))
        node.hide = True
        self.count += 1
        return node

    def link(self, source, target):
        if isinstance(source, (int, float)):
            target.default_value = source
        elif isinstance(source, tuple):
            target.default_value = source if len(target.default_value) == len(source) \
                else source + (0.0,) * (len(target.default_value) - len(source))
        else:
            self.tree.links.new(source, target)

    def math(self, op, a, b=0.0, c=0.0, clamp=False):
        node = self.node("ShaderNodeMath", operation=op, use_clamp=clamp)
        for socket, value in zip(node.inputs, (a, b, c)):
            self.link(value, socket)
        return node.outputs[0]

    def vec(self, op, a, b=(0.0, 0.0, 0.0), c=(0.0, 0.0, 0.0), scale=None):
        node = self.node("ShaderNodeVectorMath", operation=op)
        self.link(a, node.inputs[0])
        self.link(b, node.inputs[1])
        self.link(c, node.inputs[2])
        if scale is not None:
            self.link(scale, node.inputs["Scale"])
        out = node.outputs["Value"] if op in ("DOT_PRODUCT", "LENGTH", "DISTANCE") \
            else node.outputs["Vector"]
        return out

    def combine(self, x, y, z=0.0):
        node = self.node("ShaderNodeCombineXYZ")
        for socket, value in zip(node.inputs, (x, y, z)):
            self.link(value, socket)
        return node.outputs[0]

    def separate(self, vector):
        node = self.node("ShaderNodeSeparateXYZ")
        self.link(vector, node.inputs[0])
        return node.outputs

    def value(self, name, default):
        node = self.node("ShaderNodeValue")
        node.name = node.label = name
        node.outputs[0].default_value = default
        return node.outputs[0]

    def mix(self, kind, factor, a, b):
        node = self.node("ShaderNodeMix", data_type=kind)
        suffix = {"RGBA": "Color", "FLOAT": "Float", "VECTOR": "Vector"}[kind]
        sockets = {s.identifier: s for s in node.inputs}
        self.link(factor, sockets["Factor_Float"])
        self.link(a, sockets[f"A_{suffix}"])
        self.link(b, sockets[f"B_{suffix}"])
        return next(s for s in node.outputs if s.identifier == f"Result_{suffix}")


def clear(tree):
    """Remove the node path from ``tree`` (links go with the nodes); the Script node reads
    the group's Vector again where the jittered read had moved it (``build_jitter``)."""
    for node in [n for n in tree.nodes if n.get(MARK)]:
        tree.nodes.remove(node)
    script = tree.nodes.get(nodes.SCRIPT_NODE_NAME)
    if script is not None and "uv" in script.inputs and not script.inputs["uv"].is_linked:
        tree.links.new(_group_input(tree).outputs["Vector"], script.inputs["uv"])


def load_image(path, name, tiles=()):
    """The atlas or level table as an image datablock that Cycles reads raw: float, data
    (no colour conversion), channels as stored (no alpha association). ``tiles``: the
    tile numbers of a UDIM atlas set (``path`` holds the tile token); loaded from its
    first tile's file, Blender finds the others, and the Image Texture node reads the
    tile of each coordinate."""
    image = next((i for i in bpy.data.images if i.filepath == path), None)
    if image is None and tiles:
        image = bpy.data.images.load(node_atlas.tile_atlas_path(path, min(tiles)))
        image.source = "TILED"
        image.filepath = path
    elif image is None:
        image = bpy.data.images.load(path, check_existing=True)
    image.name = name
    image.colorspace_settings.is_data = True
    image.alpha_mode = "CHANNEL_PACKED"
    return image


def footprint(g, uv):
    """Sockets of J's rows in level-0 texels per pixel, as two vectors (J00, J01, 0) and
    (J10, J11, 0), before the texture's size is applied (per unit of u and of v)."""
    uv_parts = g.separate(uv)
    geometry = g.node("ShaderNodeNewGeometry")
    normal = geometry.outputs["Normal"]
    gradients = []
    for height in (uv_parts[0], uv_parts[1]):
        bump = g.node("ShaderNodeBump")
        g.link(1.0, bump.inputs["Strength"])
        g.link(BUMP_DISTANCE, bump.inputs["Distance"])
        g.link(height, bump.inputs["Height"])
        g.link(normal, bump.inputs["Normal"])
        nb = bump.outputs["Normal"]
        along = g.vec("DOT_PRODUCT", nb, normal)
        tangential = g.vec("SUBTRACT", nb, g.vec("SCALE", normal, scale=along))
        # g = -(N_b - (N_b.N) N) / (d (N_b.N))
        gradients.append(g.vec("SCALE", tangential,
                               scale=g.math("DIVIDE", -1.0 / BUMP_DISTANCE, along)))
    values = {name: g.value(name, default) for name, default in RENDER_VALUES.items()}
    to_world = {}
    for key, kind, vector in (("origin", "POINT", (0.0, 0.0, 0.0)), ("right", "VECTOR", (1.0, 0.0, 0.0)),
                              ("up", "VECTOR", (0.0, 1.0, 0.0)), ("forward", "VECTOR", (0.0, 0.0, -1.0))):
        node = g.node("ShaderNodeVectorTransform", vector_type=kind, convert_from="CAMERA",
                      convert_to="WORLD")
        g.link(vector, node.inputs[0])
        to_world[key] = node.outputs[0]
    position = geometry.outputs["Position"]
    view = g.vec("SUBTRACT", position, to_world["origin"])
    forward = g.vec("NORMALIZE", to_world["forward"])
    depth = g.vec("DOT_PRODUCT", view, forward)
    ray = g.mix("VECTOR", values["EWA Perspective"], forward, view)
    per_pixel = g.mix("FLOAT", values["EWA Perspective"], values["EWA Pixel Size"],
                      g.math("DIVIDE", depth, values["EWA Focal Pixels"]))
    ray_n = g.vec("DOT_PRODUCT", ray, normal)
    dp = []
    for axis in (to_world["right"], to_world["up"]):
        axis_n = g.vec("DOT_PRODUCT", axis, normal)
        slide = g.vec("SCALE", ray, scale=g.math("DIVIDE", axis_n, ray_n))
        dp.append(g.vec("SCALE", g.vec("SUBTRACT", axis, slide), scale=per_pixel))
    rows = []
    for grad in gradients:
        rows.append(g.combine(g.vec("DOT_PRODUCT", grad, dp[0]), g.vec("DOT_PRODUCT", grad, dp[1])))
    return rows, values


def build(tree, uv, source_color, source_alpha, atlas, table, size, levels, wrap, probes,
          recon_variance, max_anisotropy=constants.DEFAULT_MAX_ANISOTROPY, alpha=False,
          straight=False, sequence=None, tiled=False):
    """Build the node path into ``tree``; returns its (Color, Alpha) sockets.

    ``uv``: the texture coordinate socket; ``source_color/alpha``: the converted node's own
    read (the magnified blend); ``atlas``/``table``: images (``load_image``); ``size``
    (W, H) of level 0; ``levels`` how many the table holds; ``probes`` a
    ``node_filter.Probes``; ``sequence``: a socket whose value everything after the
    footprint waits for (the previous texture's result, ``sequence_tree``). ``tiled``:
    ``atlas`` is a UDIM atlas set whose tiles are all ``size``; each shading point filters
    the tile Cycles' node reads at its centre, in that tile's UV, as the OSL path does.
    """
    clear(tree)
    g = _Graph(tree)
    W, H = size
    atlas_w, atlas_h = atlas.size
    rows, values = footprint(g, uv)
    # A run-time zero (x - x is not folded): what follows the footprint's Bump nodes waits
    # for ``sequence``; the Bump heights stay free of it (Cycles copies a Bump's upstream).
    waits = 0.0 if sequence is None else g.math("SUBTRACT", sequence, sequence)
    # Rows in texels: x = u W, y = (1 - v) H, so the v row carries -H.
    offset = (0.0, 0.0, 0.0) if sequence is None else waits
    ju = g.vec("MULTIPLY_ADD", rows[0], (float(W),) * 3, offset)
    jv = g.vec("MULTIPLY_ADD", rows[1], (-float(H),) * 3, offset)
    kv = values["EWA Kernel Variance"]
    a = g.vec("DOT_PRODUCT", ju, ju)
    c = g.vec("DOT_PRODUCT", jv, jv)
    b = g.vec("DOT_PRODUCT", ju, jv)
    half_sum = g.math("MULTIPLY", g.math("ADD", a, c), 0.5)
    half_diff = g.math("MULTIPLY", g.math("SUBTRACT", a, c), 0.5)
    root = g.math("SQRT", g.math("ADD", g.math("MULTIPLY", half_diff, half_diff),
                                 g.math("MULTIPLY", b, b)))
    lam1 = g.math("ADD", half_sum, root)
    lam2 = g.math("MAXIMUM", g.math("SUBTRACT", half_sum, root), 0.0)
    angle = g.math("MULTIPLY", g.math("ARCTAN2", g.math("MULTIPLY", b, 2.0),
                                      g.math("SUBTRACT", a, c)), 0.5)
    e1 = g.combine(g.math("COSINE", angle), g.math("SINE", angle))
    major_var = g.math("MULTIPLY_ADD", kv, lam1, recon_variance)
    minor_var = g.math("MAXIMUM", g.math("MULTIPLY_ADD", kv, lam2, recon_variance),
                       g.math("MULTIPLY", major_var, 1.0 / (max_anisotropy * max_anisotropy)))
    u = probes.positions
    K = probes.count
    spread = sum(w * p * p for w, p in zip(probes.axis_weights, u)) if K > 1 else 0.0
    if K > 1:
        gap = (u[1] - u[0]) ** 2 / (spread * node_filter.PROBE_SPACING ** 2)
        floor = g.math("MULTIPLY", major_var, gap / (1.0 + gap))
    else:
        floor = major_var
    read_var = g.math("MAXIMUM", minor_var, floor)
    # Levels around b (node_filter.level_blend): below 1 the texels and level 1, from 1 on
    # the Gaussian levels l and l + 1, 2^(l - 1) apart.
    gauss_var, source_var = gaussian_pyramid.GAUSSIAN_VARIANCE, gaussian_pyramid.SOURCE_VARIANCE
    gaussian = g.math("GREATER_THAN", read_var, gauss_var)
    octave = g.math("FLOOR", g.math("LOGARITHM", g.math(
        "MAXIMUM", g.math("DIVIDE", read_var, gauss_var), 1.0), 2.0))
    level = g.math("MINIMUM", g.math("ADD", octave, gaussian), float(levels - 2))
    low_gaussian = g.math("MULTIPLY", g.math("POWER", 2.0, g.math("SUBTRACT", level, 1.0)),
                          gauss_var)
    low = g.math("MULTIPLY_ADD", gaussian, g.math("SUBTRACT", low_gaussian, source_var),
                 source_var)
    width = g.math("MULTIPLY_ADD", gaussian, g.math(
        "SUBTRACT", low_gaussian, gauss_var - source_var), gauss_var - source_var)
    blend = g.math("DIVIDE", g.math("SUBTRACT", read_var, low), width, clamp=True)
    if recon_variance < source_var:  # a Cubic source is the texels' B-spline: no blend
        mean_var = g.math("SQRT", g.math("MULTIPLY", read_var, major_var))  # the area's
        magnified = g.math("DIVIDE", g.math("SUBTRACT", mean_var, recon_variance),
                           source_var - recon_variance, clamp=True)
        magnified = g.math("MULTIPLY", magnified, values["EWA Footprint"])
    else:
        magnified = values["EWA Footprint"]
    if K > 1:
        probe_var = g.math("MAXIMUM", g.math("SUBTRACT", major_var, g.math(
            "MAXIMUM", read_var, gaussian_pyramid.SOURCE_VARIANCE)), 0.0)
        step = g.math("SQRT", g.math("DIVIDE", probe_var, spread))
        major = g.vec("SCALE", e1, scale=step)
        # sin^2(2 alpha) of the pixel direction J^T e1 (the weights' blend)
        e1_parts = g.separate(e1)
        px = g.math("MULTIPLY_ADD", g.separate(ju)[0], e1_parts[0],
                    g.math("MULTIPLY", g.separate(jv)[0], e1_parts[1]))
        py = g.math("MULTIPLY_ADD", g.separate(ju)[1], e1_parts[0],
                    g.math("MULTIPLY", g.separate(jv)[1], e1_parts[1]))
        sin2 = g.math("DIVIDE", g.math("MULTIPLY", g.math("MULTIPLY", px, py), 2.0),
                      g.math("MAXIMUM", g.math("MULTIPLY_ADD", px, px, g.math("MULTIPLY", py, py)),
                             1e-30))
        diagonal = g.math("MULTIPLY", sin2, sin2)
    uv_parts = g.separate(uv)
    tile = None
    if tiled:
        uv_parts, tile = _tile(g, uv_parts)
    p0 = g.combine(g.math("MULTIPLY_ADD", uv_parts[0], float(W), waits),
                   g.math("MULTIPLY", g.math("SUBTRACT", 1.0, uv_parts[1]), float(H)))
    # The two levels' rects from the table (Closest reads of texel l and l + 1).
    in_atlas = wrap in ("repeat", "extend")  # wrapped in atlas coordinates (fewer nodes)
    texel_uv = (1.0 / atlas_w, -1.0 / atlas_h, 0.0)
    sides = []
    for side in (0, 1):
        index = g.math("ADD", level, side + 0.5)
        read = g.node("ShaderNodeTexImage", image=table, interpolation="Closest",
                      extension="EXTEND")
        g.link(g.combine(g.math("DIVIDE", index, float(levels)), 0.5), read.inputs["Vector"])
        rect = read.outputs["Color"]  # x, y, W_l
        height = read.outputs["Alpha"]  # H_l
        rect_parts = g.separate(rect)
        level_size = g.combine(rect_parts[2], height, 1.0)
        scale = g.vec("DIVIDE", level_size, (float(W), float(H), 1.0))
        offset = g.combine(g.math("DIVIDE", rect_parts[0], float(atlas_w)),
                           g.math("SUBTRACT", 1.0, g.math("DIVIDE", rect_parts[1], float(atlas_h))))
        if tile is not None:  # the tile's column and row pick its file (_tile)
            offset = g.vec("ADD", offset, tile)
        if not in_atlas:
            sides.append({"scale": scale, "size": level_size, "offset": offset})
            continue
        # Level-0 texels to atlas coordinates, and the level's rect there (y runs down the
        # rows, so its far edge is below its offset): a probe is then one Multiply Add and
        # one Wrap (or two clamps) away from its read.
        to_atlas = g.vec("MULTIPLY", scale, texel_uv)
        far = g.vec("MULTIPLY_ADD", level_size, texel_uv, offset)
        entry = {"origin": g.vec("MULTIPLY_ADD", p0, to_atlas, offset), "near": offset,
                 "far": far}
        if wrap == "extend":  # the clamp's bounds, each axis's smaller and larger
            near, far_parts = g.separate(offset), g.separate(far)
            entry["low"] = g.combine(near[0], far_parts[1])
            entry["high"] = g.combine(far_parts[0], near[1])
        if K > 1:
            entry["major"] = g.vec("MULTIPLY", major, to_atlas)
        sides.append(entry)
    # One running sum over probes and both levels (each read weighted by its probe's weight
    # times its level's share of the blend), and every value of probe k (position, weight)
    # waits for probe k - 1's sum through a run-time zero: nothing of a probe is computed
    # ahead or left waiting on the stack, whichever order Cycles schedules in (sweeps up
    # to 5.1; from 5.2 Sethi-Ullman numbers, which stop at shared values, docs/math.md §8).
    shares = (g.math("SUBTRACT", 1.0, blend), blend)
    total = alpha_total = previous = None
    for k in range(K):
        zero = None if previous is None else g.vec("SUBTRACT", previous, previous)
        weight = step_k = None
        if K > 1:
            step_k = (u[k],) * 3 if zero is None else g.vec("ADD", zero, (u[k],) * 3)
            base = probes.axis_weights[k] if zero is None else \
                g.math("ADD", zero, probes.axis_weights[k])  # the vector zero read as a float
            weight = g.math("MULTIPLY_ADD", diagonal,
                            probes.diagonal_weights[k] - probes.axis_weights[k], base)
        if not in_atlas:  # the probe's position in level-0 texels, for both levels
            origin = p0 if zero is None else g.vec("ADD", p0, zero)
            at = origin if K == 1 else g.vec("MULTIPLY_ADD", major, step_k, origin)
        for entry, share in zip(sides, shares):
            if in_atlas:
                if K > 1:
                    position = g.vec("MULTIPLY_ADD", entry["major"], step_k, entry["origin"])
                else:
                    position = entry["origin"] if zero is None else \
                        g.vec("ADD", entry["origin"], zero)
                if wrap == "repeat":
                    coords = g.vec("WRAP", position, entry["far"], entry["near"])
                else:
                    coords = g.vec("MINIMUM", g.vec("MAXIMUM", position, entry["low"]),
                                   entry["high"])
            else:
                scaled = g.vec("MULTIPLY", at, entry["scale"])
                wrapped = _wrap(g, scaled, entry["size"], wrap)
                coords = g.vec("MULTIPLY_ADD", wrapped, texel_uv, entry["offset"])
            read = g.node("ShaderNodeTexImage", image=atlas, interpolation="Cubic",
                          extension="EXTEND")
            g.link(coords, read.inputs["Vector"])
            color = read.outputs["Color"]
            if wrap == "clip":
                color = g.vec("SCALE", color, scale=_inside(g, scaled, entry["size"]))
            if weight is not None:
                share = g.math("MULTIPLY", weight, share)
            total = g.vec("SCALE", color, scale=share) if total is None else \
                g.vec("MULTIPLY_ADD", color, share, total)
            if alpha:
                a_read = read.outputs["Alpha"]
                alpha_total = g.math("MULTIPLY", a_read, share) if alpha_total is None \
                    else g.math("MULTIPLY_ADD", a_read, share, alpha_total)
        previous = g.vec("ADD", total, alpha_total) if alpha else total
    color = total
    if alpha:
        a_out = alpha_total
        if straight:  # the atlas holds premultiplied colour; the node gave straight colour
            color = g.vec("DIVIDE", color, g.combine(*(g.math("MAXIMUM", a_out, 1e-8),) * 3))
        a_out = g.mix("FLOAT", magnified, source_alpha, a_out)
    else:
        a_out = source_alpha
    color = g.mix("VECTOR", magnified, source_color, color)
    return color, a_out


#: Value nodes of the jittered data read (``build_jitter``), written before each render.
JITTER_VALUES = {
    "EWA Seed": 0.0,  # differs per render seed and, with an animated seed, per frame
    "EWA Sample Radius": 1.5,  # the pixel filter's radius in pixels; 0: no footprint
}


def build_jitter(tree, uv, fallback, ramp, script=None):
    """The data read at one sample (``core.jitter``): the converted node's own read
    (a copy of ``fallback``) where a jittered sample of the pixel filter would have
    landed, the centre moved by the footprint's UV per pixel times two draws through
    the Color Ramp ``ramp`` (``jitter.offset_ramp``). Returns its (Color, Alpha).
    With ``script`` (the OSL path) the group's Script node reads there instead, as it
    reads data (a point: under OSL the Image Texture node filters by the derivatives,
    and a random offset's are not the pixel's); its outputs are then the group's."""
    clear(tree)
    g = _Graph(tree)
    rows, _ = footprint(g, uv)
    values = {name: g.value(name, default) for name, default in JITTER_VALUES.items()}
    noise = g.node("ShaderNodeTexWhiteNoise", noise_dimensions="4D")
    g.link(g.node("ShaderNodeNewGeometry").outputs["Position"], noise.inputs["Vector"])
    g.link(values["EWA Seed"], noise.inputs["W"])
    randoms = g.separate(noise.outputs["Color"])
    draws = []
    for random in randoms[:2]:
        folded = g.math("MULTIPLY_ADD", random, 2.0, -1.0)
        inverse_cdf = g.node("ShaderNodeValToRGB")
        _set_ramp(inverse_cdf.color_ramp, ramp)
        g.link(g.math("ABSOLUTE", folded), inverse_cdf.inputs["Fac"])
        signed = g.math("MULTIPLY", g.math("SIGN", folded), inverse_cdf.outputs["Alpha"])
        draws.append(g.math("MULTIPLY", signed, values["EWA Sample Radius"]))
    offset = g.combine(*draws)
    moved = g.vec("ADD", uv, g.combine(g.vec("DOT_PRODUCT", rows[0], offset),
                                       g.vec("DOT_PRODUCT", rows[1], offset)))
    if script is not None:
        g.link(moved, script.inputs["uv"])
        return _osl_outputs(tree)
    read = g.node("ShaderNodeTexImage", image=fallback.image, interpolation=fallback.interpolation,
                  extension=fallback.extension, projection=fallback.projection)
    for key in ("frame_duration", "frame_start", "frame_offset", "use_cyclic",
                "use_auto_refresh", "tile"):  # an image sequence's frame, a UDIM's tile
        setattr(read.image_user, key, getattr(fallback.image_user, key))
    g.link(moved, read.inputs["Vector"])
    return read.outputs["Color"], read.outputs["Alpha"]


def _set_ramp(color_ramp, ramp):
    """Make ``color_ramp`` the piecewise-linear ``ramp``, its value in the alpha (a float
    output, no colour conversion) and the RGB."""
    positions, offsets = ramp
    color_ramp.interpolation = "LINEAR"
    elements = color_ramp.elements
    while len(elements) > 2:
        elements.remove(elements[-1])
    elements[0].position, elements[-1].position = 0.0, 1.0
    for position in positions[1:-1]:
        elements.new(float(position))
    for element, value in zip(elements, offsets):
        element.color = (float(value),) * 4


def _tile(g, uv_parts):
    """The UV within the tile Cycles' Image Texture node reads at ``uv_parts`` (column
    (int)u, row (int)v, truncated toward zero: ``udim.tile_of``), and the offset that,
    added to atlas coordinates in [0, 1], makes the node read that tile's atlas file. A
    negative column or row moves one further down, so that the node's truncation finds no
    tile there either (magenta, as Blender's node shows at u <= -1)."""
    local, offset = [], []
    for part in uv_parts[:2]:
        index = g.math("TRUNC", part)
        local.append(g.math("SUBTRACT", part, index))
        offset.append(g.math("SUBTRACT", index, g.math("LESS_THAN", index, -0.5)))
    return local + [uv_parts[2]], g.combine(*offset)


def _wrap(g, position, size, wrap):
    """Level-texel position moved into the level as ``node_filter.wrap_position``."""
    if wrap == "repeat":
        return g.vec("WRAP", position, size, (0.0, 0.0, 0.0))
    if wrap == "extend":
        return g.vec("MINIMUM", g.vec("MAXIMUM", position, (0.0, 0.0, 0.0)), size)
    if wrap == "clip":
        return g.vec("MINIMUM", g.vec("MAXIMUM", position, (-1.0, -1.0, 0.0)),
                     g.vec("ADD", size, (1.0, 1.0, 0.0)))
    parts, limits = g.separate(position), g.separate(size)
    return g.combine(g.math("PINGPONG", parts[0], limits[0]), g.math("PINGPONG", parts[1], limits[1]))


def _inside(g, position, size):
    """1 where a Clip position lies within [-1, size + 1] on both axes, else 0."""
    parts, limits = g.separate(position), g.separate(size)
    inside = 1.0
    for axis in (0, 1):
        low = g.math("GREATER_THAN", parts[axis], -1.0 - 1e-6)
        high = g.math("LESS_THAN", parts[axis], g.math("ADD", limits[axis], 1.0 + 1e-6))
        both = g.math("MULTIPLY", low, high)
        inside = both if inside == 1.0 else g.math("MULTIPLY", inside, both)
    return inside


def camera_values(scene):
    """The Value nodes' camera entries for ``scene``'s render camera."""
    camera = scene.camera
    render = scene.render
    width = render.resolution_x * render.resolution_percentage / 100.0
    height = render.resolution_y * render.resolution_percentage / 100.0
    values = {"EWA Footprint": 1.0, "EWA Perspective": 1.0, "EWA Focal Pixels": 1000.0,
              "EWA Pixel Size": 0.01}
    if camera is None or camera.type != "CAMERA":
        values["EWA Footprint"] = 0.0
        return values
    data = camera.data
    aspect_x, aspect_y = render.pixel_aspect_x, render.pixel_aspect_y
    fit = data.sensor_fit
    if fit == "AUTO":
        fit = "HORIZONTAL" if width * aspect_x >= height * aspect_y else "VERTICAL"
    if fit == "HORIZONTAL":
        fitted, sensor = width, data.sensor_width
    else:
        fitted, sensor = height, (data.sensor_height if data.sensor_fit == "VERTICAL"
                                  else data.sensor_width)
    if data.type == "PERSP":
        values["EWA Focal Pixels"] = data.lens / sensor * fitted
    elif data.type == "ORTHO":
        values["EWA Perspective"] = 0.0
        values["EWA Pixel Size"] = data.ortho_scale / fitted
    else:
        values["EWA Footprint"] = 0.0
    return values


def write_values(tree, values):
    """Set the path's Value nodes by name, touching only those that change."""
    for name, value in values.items():
        node = tree.nodes.get(name)
        if node is not None and node.get(MARK) and \
                node.outputs[0].default_value != nodes.as_float32(value):
            node.outputs[0].default_value = value


# -- the group's wiring and the per-render policy ------------------------------------------

#: Tree properties binding the node path's baked files (set by the bake).
ATLAS_PROP, TABLE_PROP, SIZE_PROP, LEVELS_PROP = ("ewa_node_atlas", "ewa_node_table",
                                                  "ewa_node_size", "ewa_node_levels")
WRAP_PROP, ALPHA_PROP, BUILT_PROP = "ewa_node_wrap", "ewa_node_alpha", "ewa_node_probes"
#: A UDIM atlas set's tile numbers; why the bake left the texture to Blender's read.
TILES_PROP, UNBOUND_PROP = "ewa_node_tiles", "ewa_node_unbound"


def probe_count(spec):
    """Probes per lookup for a render of ``spec``: the preset's at one sample per pixel,
    where Cycles' single sample sits on the pixel centre and the filter is the pixel's
    value; none beyond (the converted node's own read, which the jittered samples
    integrate: docs/math.md, "The node path", measured there)."""
    return spec.settings["node_probes"] if spec.samples == 1 else 0


def status(tree, spec, baked=None, own_read=None):
    """Which path the group renders on for ``spec``, and why: one line for the sidebar
    and ``info``. ``baked``: whether its atlas is in the cache, when known (a render
    binds a cached atlas itself); by default, whether the group is bound to one.
    ``own_read``: why it renders Blender's read at every sample count (``own_read_reason``)."""
    if jittered(spec, own_read):
        return JITTER_READ
    if spec.settings["path"] == "osl":
        if own_read in DATA_READS:
            return f"OSL script, {own_read} (OSL on, CPU or OptiX)"
        return "OSL script (exact texel walk; OSL on, CPU or OptiX)"
    if own_read:
        return f"Blender's read: {own_read}"
    image = nodes.bound_image(tree)
    if image is not None and image.source == "SEQUENCE":
        return "Blender's read: image sequences are filtered on the OSL path only"
    if tree.get(UNBOUND_PROP):
        return f"Blender's read: {tree[UNBOUND_PROP]}"
    if baked is None:
        if not tree.get(ATLAS_PROP):
            return "Blender's read until baked"
        if not files_exist(tree):
            return "Blender's read: the baked files are missing (bake again)"
    elif not baked:
        return "Blender's read until baked"
    count = probe_count(spec)
    if not count:
        return f"Blender's read: at {spec.samples} spp the samples integrate the pixel"
    return f"Node path, {count} probes (1 spp)"


def bind_atlas(tree, atlas_path, table_path, meta, tiles=()):
    """Point the tree's node path at a baked atlas (``//`` paths as Blender stores them);
    ``tiles``: the tile numbers of a UDIM atlas set (``atlas_path`` its template)."""
    values = {ATLAS_PROP: atlas_path, TABLE_PROP: table_path,
              SIZE_PROP: [meta["width"], meta["height"]], LEVELS_PROP: meta["levels"],
              WRAP_PROP: meta["wrap"], ALPHA_PROP: int(meta["channels"] == 4)}
    if tiles:
        values[TILES_PROP] = sorted(int(number) for number in tiles)
    current = {key: (list(tree[key]) if key in (SIZE_PROP, TILES_PROP) else tree[key])
               for key in values if key in tree.keys()}
    tree.pop(UNBOUND_PROP, None)
    if current != values or (TILES_PROP in tree.keys()) != bool(tiles):
        unbind(tree)
        for key, value in values.items():
            tree[key] = value  # rebuilt at the next apply (BUILT_PROP is gone)


def unbind(tree, reason=""):
    """Leave the tree to Blender's read; ``reason``, if given, is what the sidebar says."""
    for key in (ATLAS_PROP, TABLE_PROP, SIZE_PROP, LEVELS_PROP, WRAP_PROP, ALPHA_PROP, BUILT_PROP,
                TILES_PROP, UNBOUND_PROP):
        tree.pop(key, None)
    if reason:
        tree[UNBOUND_PROP] = reason


def _group_output(tree):
    return next(node for node in tree.nodes if node.bl_idname == "NodeGroupOutput")


def _wire(tree, color, alpha):
    out = _group_output(tree)
    tree.links.new(color, out.inputs["Color"])
    tree.links.new(alpha, out.inputs["Alpha"])


def use_osl(tree):
    """The OSL script's wiring (the group as ``nodes.new_group`` makes it)."""
    if not any(n.get(MARK) for n in tree.nodes) and BUILT_PROP not in tree.keys():
        return
    clear(tree)
    tree.pop(BUILT_PROP, None)
    _wire(tree, *_osl_outputs(tree))


def _osl_outputs(tree):
    """The (Color, Alpha) of the group's Script node, or of Blender's node where OSL is off
    (the mixes ``nodes.new_group`` makes)."""
    return (nodes._socket(tree.nodes["EWA or Fallback Color"].outputs, "Result_Color"),
            nodes._socket(tree.nodes["EWA or Fallback Alpha"].outputs, "Result_Float"))


def _wire_cycles_or_eevee(tree, fallback, color, alpha):
    """Wire ``color``/``alpha`` to the group's outputs in Cycles, ``fallback``'s (the
    converted node's) in EEVEE (``_engine_select``)."""
    g = _Graph(tree, x0=600, y0=-700)
    _wire(tree, _engine_select(g, fallback.outputs["Color"], color, "RGBA"),
          _engine_select(g, fallback.outputs["Alpha"], alpha, "FLOAT"))


def _engine_select(g, fallback, result, kind):
    """``result`` in Cycles, ``fallback`` in EEVEE: the factor is linked from a Shader to
    RGB node, which Cycles skips (the factor's own 0 is used) and EEVEE evaluates to 1."""
    emission = g.node("ShaderNodeEmission")
    g.link((1.0, 1.0, 1.0, 1.0), emission.inputs["Color"])
    to_rgb = g.node("ShaderNodeShaderToRGB")
    g.link(emission.outputs[0], to_rgb.inputs[0])
    mixed = g.mix(kind, to_rgb.outputs["Alpha"], result, fallback)
    factor = next(s for s in mixed.node.inputs if s.identifier == "Factor_Float")
    factor.default_value = 0.0  # what Cycles uses: the link is absent there
    return mixed


def apply(tree, spec, scene, fallback, own_read=None):
    """Make the tree's node path what a render of ``spec`` needs: rebuilt when its probe
    count changes, the converted node's own read where it has no probes or no atlas, or
    where ``own_read`` (``own_read_reason``) says so; a data texture at one sample reads
    where a jittered sample would land (``build_jitter``, on either path: no baked file
    needed); then the per-render values. ``fallback`` is the group's Image Texture node."""
    if jittered(spec, own_read):
        script = tree.nodes.get(nodes.SCRIPT_NODE_NAME) if spec.settings["path"] == "osl" \
            else None
        shape = _jitter_key(spec.kernel)
        key = shape + (" osl" if script is not None else "")
        if tree.get(BUILT_PROP) != key or not any(n.get(MARK) for n in tree.nodes):
            if shape not in _RAMPS:
                _RAMPS[shape] = jitter.offset_ramp(spec.kernel)
            color, alpha = build_jitter(tree, _group_input(tree).outputs["Vector"], fallback,
                                        _RAMPS[shape], script)
            if script is None:
                _wire_cycles_or_eevee(tree, fallback, color, alpha)
            else:  # the Script node's outputs select Blender's node in EEVEE already
                _wire(tree, color, alpha)
            tree[BUILT_PROP] = key
        camera = camera_values(scene)
        write_values(tree, dict(camera, **jitter_values(scene, spec, camera)))
        return
    count = 0 if own_read else probe_count(spec)
    if count and files_exist(tree):
        if tree.get(BUILT_PROP) != count or not any(n.get(MARK) for n in tree.nodes):
            _build_bound(tree, spec, fallback, count)
            tree[BUILT_PROP] = count
        sigma = spec.shader_inputs()["kernel_sigma"]  # cached per kernel, not re-integrated
        variance = sigma * sigma * spec.scale * spec.scale
        write_values(tree, dict(camera_values(scene), **{"EWA Kernel Variance": variance}))
    elif tree.get(BUILT_PROP) != 0 or any(n.get(MARK) for n in tree.nodes):
        clear(tree)
        _wire(tree, fallback.outputs["Color"], fallback.outputs["Alpha"])
        tree[BUILT_PROP] = 0


#: Ramps made this session, by ``_jitter_key`` (a ramp takes a fraction of a second).
_RAMPS = {}


def _jitter_key(kernel):
    """What the jittered read's ramp is built from, as the tree stores it."""
    return "jitter " + " ".join([kernel.name] + [f"{k}={v:.6g}" for k, v in
                                                 sorted(kernel.params.items())])


def jitter_values(scene, spec, camera):
    """The jittered read's Value nodes for a render of ``spec``: the seed (one more
    per frame when Cycles animates its seed) and the kernel's radius in pixels (0 where
    the camera gives no footprint: the read at the centre)."""
    cycles = getattr(scene, "cycles", None)
    seed = float(cycles.seed % 65536) if cycles is not None else 0.0  # exact in float32
    if cycles is not None and cycles.use_animated_seed:
        seed += float(scene.frame_current % 256) * 65536.0
    radius = spec.kernel.radius_px * spec.scale * camera["EWA Footprint"]
    return {"EWA Seed": seed, "EWA Sample Radius": radius}


def _group_input(tree):
    return next(node for node in tree.nodes if node.bl_idname == "NodeGroupInput")


def bound_files(tree):
    """Absolute paths of the atlas (each tile's, for a UDIM atlas set) and the level table
    the tree is bound to ("" if unbound)."""
    atlas, table = (os.path.normpath(bpy.path.abspath(tree[key])) if tree.get(key) else ""
                    for key in (ATLAS_PROP, TABLE_PROP))
    tiles = list(tree.get(TILES_PROP, ())) if atlas else ()
    atlases = [node_atlas.tile_atlas_path(atlas, number) for number in tiles] if tiles else [atlas]
    return atlases + [table]


def files_exist(tree):
    """True when the tree is bound to an atlas and a level table that are on disk."""
    return all(path and os.path.isfile(path) for path in bound_files(tree))


def _build_bound(tree, spec, fallback, count):
    nodes.add_sequence_input(tree)
    group_in = _group_input(tree)
    tiles = list(tree.get(TILES_PROP, ()))
    atlas = load_image(tree[ATLAS_PROP], f".EWA atlas {tree.name}", tiles)
    table = load_image(tree[TABLE_PROP], f".EWA levels {tree.name}")
    interpolation = nodes.INTERPOLATIONS[nodes.bound_interpolation(tree)]
    alpha = bool(tree.get(ALPHA_PROP, 0))
    color, alpha_out = build(tree, group_in.outputs["Vector"], fallback.outputs["Color"],
                             fallback.outputs["Alpha"], atlas, table, tuple(tree[SIZE_PROP]),
                             int(tree[LEVELS_PROP]), tree[WRAP_PROP],
                             node_filter.probes(spec.kernel, count),
                             reconstruction.variance(interpolation),
                             spec.settings["max_anisotropy"], alpha=alpha,
                             straight=alpha and bool(tree.get("ewa_straight_alpha", 0)),
                             sequence=group_in.outputs[nodes.SEQUENCE_INPUT], tiled=bool(tiles))
    _wire_cycles_or_eevee(tree, fallback, color, alpha_out)


# -- one texture after another in a material ------------------------------------------------

#: Inputs whose upstream Cycles copies (a Bump's height is evaluated three times, at the
#: shading point and a fraction of a pixel beside it, to differentiate it).
_COPIED_INPUTS = {("ShaderNodeBump", "Height"), ("ShaderNodeDisplacement", "Height"),
                  ("ShaderNodeVectorDisplacement", "Vector"),
                  ("ShaderNodeOutputMaterial", "Displacement")}


def _downstream(tree):
    """{node name: [(target node, target socket)]} of ``tree``'s links, read once
    (``socket.links`` scans every link of the tree each time it is asked)."""
    found = {}
    for link in tree.links:
        found.setdefault(link.from_node.name, []).append((link.to_node, link.to_socket))
    return found


def _feeds_copied_input(node, downstream):
    """Whether ``node``'s outputs reach an input of ``_COPIED_INPUTS`` in its tree (not
    through the add-on's own Sequence links). ``downstream``: the tree's ``_downstream``."""
    stack, seen = [node], set()
    while stack:
        current = stack.pop()
        if current.name in seen:
            continue
        seen.add(current.name)
        for target, socket in downstream.get(current.name, ()):
            if (target.bl_idname, socket.identifier) in _COPIED_INPUTS:
                return True
            if socket.name == nodes.SEQUENCE_INPUT and nodes.is_ewa_node(target):
                continue
            stack.append(target)
    return False


#: ``own_read_reason``'s answers: a data texture (the OSL script reads it the same way;
#: at one sample both paths read it jittered, ``JITTER_READ``), a data texture in a
#: height Cycles copies (never jittered: inside the copies the footprint has no
#: gradients), and a colour texture in such a height (the node path only).
DATA_READ = "data (shading is not linear in it): each sample reads it where it lands"
DATA_HEIGHT_READ = ("data in a Bump height or a displacement (shading is not linear in "
                    "it): each sample reads it where it lands")
DATA_READS = (DATA_READ, DATA_HEIGHT_READ)
JITTER_READ = ("Blender's read where a jittered sample lands: data (shading is not linear "
               "in it), 1 spp")
COPIED_READ = ("it feeds a Bump height or a displacement, which Cycles differentiates from "
               "three reads of it")


def jittered(spec, own_read):
    """Whether a group whose ``own_read_reason`` is ``own_read`` reads jittered in a
    render of ``spec`` (``build_jitter``): a data texture at one sample, not in a height."""
    return own_read == DATA_READ and spec.samples == 1


def own_read_reason(group, copied, usages):
    """Why ``group`` renders Blender's read on the node path at every sample count, or
    None. ``copied``: ``copied_groups``; ``usages``: ``usage.scene_usages``. Data: shading
    is not linear in it, so the average of the filtered value would not be the average of
    the shading; read where each sample lands, the samples average the shading itself
    (docs/addon.md, "What a texture feeds": the filtered roughness darkened a lit ground)."""
    found = usages.get(group.as_pointer())
    is_copied = group.as_pointer() in copied
    if found is not None and found.kind == usage.DATA:
        return DATA_HEIGHT_READ if is_copied else DATA_READ
    if is_copied:
        return COPIED_READ
    return None


def copied_groups(holders):
    """Pointers of the EWA group trees that some EWA node in ``holders`` (node trees)
    feeds into a copied input. Such a group renders Blender's read: inside a Bump's
    height the footprint's own Bump nodes lose their gradients (measured: the group then
    rendered exactly Blender's read at ten times its cost), and Cycles merges the
    identical footprints of the material's other textures with it, which lost theirs too."""
    found = set()
    for holder in holders:
        downstream = _downstream(holder)
        found |= {node.node_tree.as_pointer() for node in holder.nodes
                  if nodes.is_ewa_node(node) and _feeds_copied_input(node, downstream)}
    return found


def _upstream_count(node, memo):
    """How many nodes feed ``node`` other than through Sequence inputs (an upstream node
    always has fewer: a topological key of the graph without the sequence's own links,
    so linking in that order never makes a cycle)."""
    if node.name not in memo:
        seen, stack = set(), [node]
        while stack:
            current = stack.pop()
            for socket in current.inputs:
                if socket.name == nodes.SEQUENCE_INPUT and current.bl_idname == "ShaderNodeGroup":
                    continue
                for link in socket.links:
                    if link.from_node.name not in seen:
                        seen.add(link.from_node.name)
                        stack.append(link.from_node)
        memo[node.name] = len(seen)
    return memo[node.name]


def sequence_tree(tree, is_ewa_node):
    """Link each EWA group of ``tree`` (on the node path) to the previous one's Color
    through its Sequence input, in the graph's order: Cycles' SVM compiler then filters
    one texture after another and a material with many textures stays inside its
    255-float stack (docs/math.md, "The SVM stack"). Only links that differ are made, so
    a second call changes nothing. Returns the groups in sequence."""
    members = [n for n in tree.nodes if is_ewa_node(n) and nodes.SEQUENCE_INPUT in n.inputs]
    downstream = _downstream(tree)
    chain = [n for n in members if not _feeds_copied_input(n, downstream)]
    for node in members:
        if node not in chain:
            for link in list(node.inputs[nodes.SEQUENCE_INPUT].links):
                tree.links.remove(link)
    memo = {}
    chain.sort(key=lambda n: (_upstream_count(n, memo), n.name))
    if chain:
        for link in list(chain[0].inputs[nodes.SEQUENCE_INPUT].links):
            tree.links.remove(link)
    for previous, node in zip(chain, chain[1:]):
        socket = node.inputs[nodes.SEQUENCE_INPUT]
        source = previous.outputs["Color"]
        if not (len(socket.links) == 1 and socket.links[0].from_socket == source):
            tree.links.new(source, socket)
    return chain
