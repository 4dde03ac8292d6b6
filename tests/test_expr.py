# SPDX-License-Identifier: GPL-3.0-or-later
"""The expression layer the node filter is written in (core.expr, core.netlist): Cycles'
semantics per operation, what building folds and what lowering fuses, and the node
filter's netlists evaluated node by node against its expressions (milliseconds)."""

import itertools

import numpy as np
import pytest

from ewa_texture_filter.core import (expr as E, jitter, kernels, netlist, node_filter,
                                     reconstruction, synthetic)
from ewa_texture_filter.core.gaussian_pyramid import bake_levels
from ewa_texture_filter.core.node_atlas import build_atlas

BH = kernels.blackman_harris(1.5)


def evaluate(out, **inputs):
    n = len(next(iter(inputs.values())))
    return E.evaluate([out], E.Env(n, inputs=inputs))[0]


def test_operations_have_cycles_semantics():
    x = E.inp("x", E.FLOAT)
    a = np.array([-3.0, -0.5, 0.0, 0.5, 3.0])
    assert np.array_equal(evaluate(E.math("DIVIDE", x, 0.0), x=a), np.zeros(5))  # safe divide
    assert np.allclose(evaluate(E.math("WRAP", x, 1.0, -1.0), x=a), [-1.0, -0.5, 0.0, 0.5, -1.0])
    assert np.allclose(evaluate(E.math("PINGPONG", x, 1.0), x=a), [1.0, 0.5, 0.0, 0.5, 1.0])
    assert np.array_equal(evaluate(E.math("LOGARITHM", x, 2.0), x=a)[:3], np.zeros(3))
    assert np.array_equal(evaluate(E.math("POWER", x, 0.5), x=a)[:2], np.zeros(2))  # safe pow
    assert np.array_equal(evaluate(E.math("SQRT", x), x=a)[:2], np.zeros(2))
    assert evaluate(E.math("ARCTAN2", x, 0.0), x=np.zeros(1))[0] == 0.0
    assert np.array_equal(evaluate(E.maximum(x, -1.0), x=np.array([np.nan])), [-1.0])  # fmaxf
    v = E.inp("v", E.VECTOR)
    zero = np.zeros((1, 3))
    assert np.array_equal(evaluate(E.vmath("NORMALIZE", v), v=zero), zero)
    assert np.allclose(evaluate(E.mix(x, 0.0, 10.0), x=np.array([-1.0, 0.25, 2.0])),
                       [0.0, 2.5, 10.0])  # the factor is clamped


def test_building_folds_constants_and_exact_identities_and_shares_work():
    x, v = E.inp("x", E.FLOAT), E.inp("v", E.VECTOR)
    assert (x * 1.0) is x and (1.0 * x) is x and (x + 0.0) is x and (x - 0.0) is x
    assert (x * 0.0).constant == 0.0 and (v * 0.0).constant == (0.0, 0.0, 0.0)
    assert (E.const(2.0) * 3.0 + 1.0).constant == 7.0
    assert E.combine(1.0, 2.0).constant == (1.0, 2.0, 0.0)
    assert E.madd(x, 1.0, 2.0) is x + 2.0 and E.madd(x, 0.0, x * 2.0) is x * 2.0
    assert (x * 2.0 + 1.0) is (x * 2.0 + 1.0)  # interned: one expression, one node
    assert E.component(E.combine(x, 2.0), 0) is x
    # gates and detached values are never folded
    assert E.gate(1.0, x).op == "gate" and E.detach(x).op == "detach"
    assert E.gate(2.0, 3.0).constant == 2.0  # nothing to wait for


def test_lowering_fuses_single_use_products_and_emits_gates():
    x, y = E.inp("x", E.FLOAT), E.inp("y", E.FLOAT)
    fused = netlist.lower({"out": x * y + 1.0})
    maths = [s for s in fused if s.type == "ShaderNodeMath"]
    assert [s.props["operation"] for s in maths] == ["MULTIPLY_ADD"]
    product = x * y
    shared = netlist.lower({"a": product + 1.0, "b": product * 3.0})  # two uses: kept
    assert sorted(s.props["operation"] for s in shared if s.type == "ShaderNodeMath") == \
        ["ADD", "MULTIPLY", "MULTIPLY"]
    gated = netlist.lower({"out": E.gate(5.0, x) + E.detach(y)})
    ops = [s.props["operation"] for s in gated if s.type == "ShaderNodeMath"]
    assert ops.count("MULTIPLY_ADD") == 2  # x * 0 + 5 and y * 1 + 0, both kept
    env = E.Env(3, inputs={"x": np.array([1.0, 2.0, 3.0]), "y": np.array([4.0, 5.0, 6.0])})
    assert np.array_equal(netlist.run_netlist(gated, env)["out"], [9.0, 10.0, 11.0])


# -- the node filter, lowered, against its expressions -----------------------------------

def _atlas(wrap, channels=1, size=(40, 24)):
    rng = np.random.default_rng(3)
    texture = rng.uniform(0.0, 1.0, (size[1], size[0], channels)).astype(np.float32)
    if channels == 4:
        texture[..., :3] *= texture[..., 3:]  # premultiplied, as baked
    atlas, table = build_atlas(bake_levels(texture, wrap), wrap, dtype=np.float16)
    return texture, atlas.astype(np.float64), table


def _lookup_env(atlas, table, texture, n=400, seed=0):
    """Random lookups over the texture and beyond, footprints from magnified to anisotropy
    far beyond the clamp, rotated either way."""
    rng = np.random.default_rng(seed)
    height, width = texture.shape[:2]
    uv = np.concatenate([rng.uniform(-1.5, 2.5, (n, 2)), np.zeros((n, 1))], axis=1)
    scale = np.exp(rng.uniform(-4.0, 3.0, (n, 1)))
    rows = rng.standard_normal((n, 2, 2)) * scale[:, :, None] / np.array([width, height])[:, None]
    rows[: n // 8, 1] = rows[: n // 8, 0] * 1e-4  # nearly rank one
    zero = np.zeros((n, 1))
    env = E.Env(n, inputs={"Vector": uv, "row_u": np.concatenate([rows[:, 0], zero], 1),
                           "row_v": np.concatenate([rows[:, 1], zero], 1),
                           "Source Color": rng.uniform(0, 1, (n, 3)),
                           "Source Alpha": rng.uniform(0, 1, n), "Sequence": zero[:, 0]},
                values={"EWA Kernel Variance": BH.second_moment_px2(), "EWA Width": width,
                        "EWA Height": height, "EWA Atlas Width": atlas.shape[1],
                        "EWA Atlas Height": atlas.shape[0], "EWA Levels": len(table)})
    reader = lambda pixels: (lambda c, i, e: reconstruction.read_image(pixels, c, i.lower(),
                                                                         e.lower()))
    env.images = {node_filter.ATLAS_SLOT: reader(atlas),
                  node_filter.TABLE_SLOT: reader(table.reshape(1, -1, 4))}
    return env


SHAPES = [dict(wrap=w, count=k) for w, k in itertools.product(
    ("repeat", "extend", "clip", "mirror"), (1, 2, 12))] + [
    dict(wrap="repeat", count=20, alpha=True, straight=True),
    dict(wrap="repeat", count=20, recon="cubic"), dict(wrap="mirror", count=20, alpha=True),
    dict(wrap="repeat", count=4, tiled=True)]


@pytest.mark.parametrize("case", SHAPES, ids=lambda c: "-".join(f"{k}={v}" for k, v in c.items()))
def test_the_lowered_filter_computes_its_expressions(case):
    """Every node of the netlist (what the tree is built from) evaluated as Cycles
    evaluates it gives what the expressions give: fusing, sharing and gating change
    nothing of the arithmetic."""
    alpha = case.get("alpha", False)
    texture, atlas, table = _atlas(case["wrap"], 4 if alpha else 1)
    shape = node_filter.Shape(node_filter.probes(BH, case["count"]), case["wrap"],
                              reconstruction.variance(case.get("recon", "linear")),
                              alpha=alpha, straight=case.get("straight", False),
                              tiled=case.get("tiled", False))
    rows = (E.inp("row_u", E.VECTOR), E.inp("row_v", E.VECTOR))
    color, alpha_out = node_filter.lookup(
        shape, E.inp("Vector", E.VECTOR), *rows, E.inp("Source Color", E.VECTOR),
        E.inp("Source Alpha", E.FLOAT), E.inp("Sequence", E.FLOAT))
    env = _lookup_env(atlas, table, texture)
    with np.errstate(all="ignore"):
        want = E.evaluate([color, alpha_out], env)
        got = netlist.run_netlist(netlist.lower({"Color": color, "Alpha": alpha_out}), env)
    assert np.all(np.isfinite(want[0]))
    assert np.allclose(got["Color"], want[0], rtol=1e-12, atol=1e-12)
    assert np.allclose(got["Alpha"], want[1], rtol=1e-12, atol=1e-12)


def _differentiable_sources(specs, read):
    """The derivative sources (the group's inputs, Image Texture nodes) that reach
    ``read``'s coordinate through nodes that all carry derivatives (``DIFFERENTIATED``)."""
    by_name = {spec.name: spec for spec in specs}
    found, seen = set(), set()
    stack = [link.node for link in read.inputs.values() if isinstance(link, netlist.Link)]
    while stack:
        name = stack.pop()
        if name in seen:
            continue
        seen.add(name)
        spec = by_name[name]
        if spec.type in ("NodeGroupInput", "ShaderNodeTexImage"):
            found.add(name)
        elif spec.type in DIFFERENTIATED:
            stack.extend(link.node for link in spec.inputs.values()
                         if isinstance(link, netlist.Link))
    return found


#: The nodes Blender 5.2's SVM differentiates (Cycles 081e26a2e, "Support automatic
#: differentiation of shader nodes in SVM"; those the filter uses); any other node
#: carries no derivatives (Cycles zeroes them, d9fa28014).
DIFFERENTIATED = {"ShaderNodeVectorMath", "ShaderNodeCombineXYZ", "ShaderNodeSeparateXYZ",
                  "ShaderNodeTexImage", "ShaderNodeBump", "ShaderNodeNewGeometry",
                  "NodeGroupInput"}


@pytest.mark.parametrize("wrap", ["repeat", "extend", "clip", "mirror"])
def test_atlas_coordinates_carry_no_derivatives(wrap):
    """Blender 5.2's texture cache picks an image's mip level from the coordinate's
    derivatives (an auto-generated .tx of the atlas), and an Image Texture node leaves
    its outputs' derivatives unset (measured: a probe's second read took a random level).
    Every path from the texture coordinate, or from any Image Texture output, to an
    atlas or table read passes a node that carries no derivatives (Math, Mix), so those
    reads take the texels as baked."""
    shape = node_filter.Shape(node_filter.probes(BH, 4), wrap)
    specs = netlist.lower(node_filter.graph(shape), node_filter.INPUTS)
    reads = [s for s in specs if s.type == "ShaderNodeTexImage"]
    assert len(reads) == 2 + 2 * 4
    for read in reads:
        assert not _differentiable_sources(specs, read), read.props["image"]


def _plane_nodes(view, px_count):
    """NumPy models of the footprint's Geometry, Bump and Vector Transform nodes on the
    plane z = 0 of ``synthetic.plane_view`` (tiles 8 over 20 units)."""
    forward, right, up = synthetic._camera_axes(84.0, 0.0, 0.0)
    origin = np.array([0.0, -10.5, 1.2])
    transforms = {(0.0, 0.0, 0.0): origin, (1.0, 0.0, 0.0): right, (0.0, 1.0, 0.0): up,
                  (0.0, 0.0, -1.0): forward}

    def vector_transform(props, inputs, n):
        key = tuple(float(c) for c in np.asarray(inputs["Vector"]).reshape(-1, 3)[0])
        return {"Vector": np.broadcast_to(transforms[key], (n, 3))}

    def bump(props, inputs, n):
        # the height is u or v (x 8 / 20 per unit of x or y): its world gradient
        height = np.asarray(inputs["Height"])
        axis = 0 if np.allclose(height, view["uv"][:, 0]) else 1
        gradient = np.zeros((n, 3))
        gradient[:, axis] = 8.0 / 20.0
        bent = np.array([0.0, 0.0, 1.0]) - np.asarray(inputs["Distance"]).reshape(-1, 1) * gradient
        return {"Normal": bent / np.linalg.norm(bent, axis=1, keepdims=True)}

    geometry = lambda props, inputs, n: {"Position": view["P"], "Normal": np.tile([0, 0, 1.0], (n, 1))}
    return {"ShaderNodeNewGeometry": geometry, "ShaderNodeBump": bump,
            "ShaderNodeVectorTransform": vector_transform}


def test_the_footprint_rows_are_the_planes_jacobian():
    """``footprint_rows`` (Bump gradients dotted with dP per pixel from the camera) on
    the grazing plane, its nodes modelled, against ``synthetic.plane_view``'s exact J."""
    env, J, tex = _plane_model()
    row_u, row_v = E.evaluate(node_filter.footprint_rows(E.inp("Vector", E.VECTOR)), env)
    # texels: x = u W, y = (1 - v) H; the graph's pixel y runs up, the view's rows down
    want_u = J[:, 0] * np.array([1.0, -1.0]) / tex[0]
    want_v = -J[:, 1] * np.array([1.0, -1.0]) / tex[1]
    assert np.allclose(row_u[:, :2], want_u, rtol=1e-6, atol=1e-9 * np.abs(want_u).max())
    assert np.allclose(row_v[:, :2], want_v, rtol=1e-6, atol=1e-9 * np.abs(want_v).max())


def _plane_model(size=(64, 64), tex=(512, 512)):
    """The grazing plane's covered pixels: UV, world position, exact J, node models."""
    view = synthetic.plane_view(size, tex)
    t0, J = view.t0[view.covered], view.J[view.covered]
    u, v = t0[:, 0] / tex[0], 1.0 - t0[:, 1] / tex[1]
    n = len(u)
    model = {"uv": np.stack([u, v, np.zeros(n)], 1),
             "P": np.stack([u * 20.0 / 8.0 - 10.0, v * 20.0 / 8.0 - 10.0, np.zeros(n)], 1)}
    env = E.Env(n, inputs={"Vector": model["uv"]}, nodes=_plane_nodes(model, n),
                values={"EWA Focal Pixels": 50.0 / 36.0 * size[0]})
    return env, J, tex


def test_the_jitter_graph_moves_the_read_by_the_footprint_times_the_ramps_draws():
    """The data read at one sample: the coordinate moved by the footprint's rows times
    two draws of the ramp (``jitter.offsets``, the NumPy model of the draws), times the
    sample radius; the lowered netlist computes the same."""
    ramp = jitter.offset_ramp(BH)
    outputs = jitter.graph((tuple(ramp[0]), tuple(ramp[1])))
    env, _, _ = _plane_model((32, 32))
    randoms = np.random.default_rng(2).uniform(0, 1, (env.n, 3))
    env.nodes["ShaderNodeTexWhiteNoise"] = lambda props, inputs, n: {"Color": randoms}
    env.values["EWA Sample Radius"] = 1.5
    moved = E.evaluate([outputs["Vector"]], env)[0]
    row_u, row_v = E.evaluate(node_filter.footprint_rows(E.inp("Vector", E.VECTOR)), env)
    draws = np.concatenate([jitter.offsets(randoms[:, :2], ramp) * 1.5, np.zeros((env.n, 1))], 1)
    want = env.inputs["Vector"] + np.stack([np.sum(row_u * draws, 1), np.sum(row_v * draws, 1),
                                            np.zeros(env.n)], 1)
    assert np.allclose(moved, want, rtol=1e-12, atol=1e-15)
    assert np.abs(moved - env.inputs["Vector"]).max() > 1e-3  # it does move
    got = netlist.run_netlist(netlist.lower(outputs, jitter.INPUTS), env)["Vector"]
    assert np.allclose(got, moved, rtol=1e-12, atol=1e-15)
