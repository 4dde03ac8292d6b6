# SPDX-License-Identifier: GPL-3.0-or-later
"""Node graphs as plain data: the netlist ``lower`` makes of expressions (``expr``), which
``addon/node_path/trees.py`` makes into a Blender node tree and reads back, and
``run_netlist``, which evaluates a netlist in NumPy node by node as Cycles computes it.

Lowering folds nothing the expressions did not fold (they fold constants and exact
identities as they are built) but fuses a product with a single use into the sum it
feeds (one Multiply Add node), gives each separated vector one Separate XYZ node,
and lowers a float linked into a vector socket as the link (Cycles converts it).
"""

from dataclasses import dataclass

import numpy as np

from .cycles_math import MATH, VECTOR_MATH, VECTOR_TO_FLOAT, mix_values
from .expr import FLOAT, VECTOR, Env, broadcast, topological, const, run_node

@dataclass
class NodeSpec:
    """One node of a netlist: a Blender shader node by ``type`` (bl_idname), its
    ``props`` and its ``inputs`` ({socket: Link or constant}; a socket is an input's
    index for Math, Vector Math and Combine XYZ, whose inputs share names, else its
    identifier). The group's interface is the ``NodeGroupInput`` node's outputs and the
    ``NodeGroupOutput`` node's inputs, by name."""

    name: str
    type: str
    props: dict
    inputs: dict


@dataclass(frozen=True)
class Link:
    """An input linked from output ``key`` (index or identifier) of node ``node``."""

    node: str
    key: object


#: The socket an operation's arguments go to, per op.
_MATH_SOCKETS = (0, 1, 2)
_VECTOR_SOCKETS = (0, 1, 2, 3)  # Vector, Vector_001, Vector_002, Scale
_MIX_SOCKETS = {FLOAT: ("Factor_Float", "A_Float", "B_Float"),
                VECTOR: ("Factor_Float", "A_Vector", "B_Vector")}
_MIX_OUTPUT = {FLOAT: "Result_Float", VECTOR: "Result_Vector"}
#: Vector Math: which operands each operation reads (unread sockets are left default).
_VECTOR_OPERANDS = {"SCALE": (0, 3), "MULTIPLY_ADD": (0, 1, 2), "WRAP": (0, 1, 2),
                    "NORMALIZE": (0,), "LENGTH": (0,), "FRACTION": (0,), "ABSOLUTE": (0,),
                    "FLOOR": (0,), "SINE": (0,), "COSINE": (0,)}
_MATH_OPERANDS = {"MULTIPLY_ADD": 3, "WRAP": 3, "SQRT": 1, "ABSOLUTE": 1, "FLOOR": 1,
                  "CEIL": 1, "TRUNC": 1, "FRACT": 1, "SINE": 1, "COSINE": 1, "SIGN": 1}


def lower(outputs, inputs=()):
    """The netlist of ``outputs`` ({group output name: expression}) in topological
    order: Math and Vector Math nodes, a Separate XYZ per separated vector, the other
    nodes as given; multiply then add fused into one Multiply Add where the product
    has no other use. ``inputs``: (name, kind) of every group input, in order (those
    the outputs do not use too)."""
    names = list(outputs)
    exprs = [const(outputs[name]) for name in names]
    order = topological(exprs)
    uses = {}
    for expr in order:
        for a in expr.args:
            uses[id(a)] = uses.get(id(a), 0) + 1
    for expr in exprs:
        uses[id(expr)] = uses.get(id(expr), 0) + 1
    lowering = _Lowering(uses)
    declared = list(inputs)
    for expr in order:
        if expr.op == "input" and (expr.attr("name"), expr.kind) not in declared:
            declared.append((expr.attr("name"), expr.kind))
    lowering.specs.append(NodeSpec("Group Input", "NodeGroupInput",
                                   {"sockets": tuple(declared)}, {}))
    for expr in order:
        lowering.emit(expr)
    result = NodeSpec("Group Output", "NodeGroupOutput",
                      {"sockets": tuple((name, e.kind) for name, e in zip(names, exprs))},
                      {name: lowering.source(e) for name, e in zip(names, exprs)})
    specs = [s for s in lowering.specs if s.name in lowering.used or s.type == "NodeGroupInput"]
    return specs + [result]


class _Lowering:
    """State of one ``lower``: the specs made, and where each expression's value is."""

    def __init__(self, uses):
        self.uses = uses
        self.specs = []
        self.at = {}  # id(expr) -> Link or constant
        self.used = set()
        self.separates = {}

    def source(self, expr):
        if expr.op == "const":
            return expr.constant
        where = self.at[id(expr)]
        if isinstance(where, Link):
            self.used.add(where.node)
        return where

    def new(self, bl_idname, props, inputs):
        spec = NodeSpec(f"n{len(self.specs)}", bl_idname, props,
                        {socket: self.source(e) for socket, e in inputs.items()})
        self.specs.append(spec)
        return spec.name

    def fused(self, expr):
        """(a, b, c) when ``expr`` adds a single-use product to something: a * b + c."""
        if expr.attr("operation") != "ADD":
            return None
        for product, other in ((expr.args[0], expr.args[1]), (expr.args[1], expr.args[0])):
            if product.op == expr.op and product.attr("operation") == "MULTIPLY" and \
                    not product.attr("clamp") and self.uses.get(id(product)) == 1:
                return product.args[0], product.args[1], other
        return None

    def emit(self, expr):
        op = expr.op
        if op == "const":
            self.at[id(expr)] = expr.constant
        elif op == "input":
            self.at[id(expr)] = Link("Group Input", expr.attr("name"))
        elif op == "value":
            name = self.new("ShaderNodeValue", {"label": expr.attr("name"),
                                                "default": expr.attr("default")}, {})
            self.at[id(expr)] = Link(name, 0)
        elif op in ("math", "vmath"):
            self.emit_math(expr)
        elif op == "combine":
            self.at[id(expr)] = Link(self.new("ShaderNodeCombineXYZ", {}, dict(
                zip((0, 1, 2), expr.args))), 0)
        elif op == "component":
            vector = expr.args[0]
            if id(vector) not in self.separates:
                self.separates[id(vector)] = self.new("ShaderNodeSeparateXYZ", {},
                                                      {0: vector})
            self.at[id(expr)] = Link(self.separates[id(vector)], expr.attr("index"))
        elif op == "splat":
            self.at[id(expr)] = self.at[id(expr.args[0])]  # the link converts
        elif op == "mix":
            kind = expr.kind
            name = self.new("ShaderNodeMix", {"data_type": kind.upper()},
                            dict(zip(_MIX_SOCKETS[kind], expr.args)))
            self.at[id(expr)] = Link(name, _MIX_OUTPUT[kind])
        elif op == "gate":
            x, after = expr.args
            zero = 0.0 if x.kind == FLOAT else (0.0, 0.0, 0.0)
            bl_idname = "ShaderNodeMath" if x.kind == FLOAT else "ShaderNodeVectorMath"
            name = self.new(bl_idname, {"operation": "MULTIPLY_ADD"},
                            {0: after, 1: const(zero), 2: x})
            self.at[id(expr)] = Link(name, 0)
        elif op == "detach":
            name = self.new("ShaderNodeMath", {"operation": "MULTIPLY_ADD", "use_clamp": False},
                            {0: expr.args[0], 1: const(1.0), 2: const(0.0)})
            self.at[id(expr)] = Link(name, 0)
        elif op == "node":
            props = {k: v for k, v in expr.attrs if k not in ("type", "sockets")}
            self.at[id(expr)] = self.new(expr.attr("type"), props,
                                         dict(zip(expr.attr("sockets"), expr.args)))
        elif op == "out":
            self.at[id(expr)] = Link(self.at[id(expr.args[0])], expr.attr("key"))
        else:
            raise ValueError(f"cannot lower {expr!r}")

    def emit_math(self, expr):
        operation, args = expr.attr("operation"), expr.args
        fused = self.fused(expr)
        if fused is not None:  # (a, b, c), and a Vector Math node's unread Scale
            operation, args = "MULTIPLY_ADD", fused + args[3:]
        if expr.op == "math":
            count = _MATH_OPERANDS.get(operation, 2)
            name = self.new("ShaderNodeMath", {"operation": operation,
                                               "use_clamp": expr.attr("clamp")},
                            dict(zip(_MATH_SOCKETS[:count], args[:count])))
        else:
            sockets = _VECTOR_OPERANDS.get(operation, (0, 1))
            name = self.new("ShaderNodeVectorMath", {"operation": operation},
                            {s: args[s] for s in sockets})
        output = 1 if expr.op == "vmath" and operation in VECTOR_TO_FLOAT else 0
        self.at[id(expr)] = Link(name, output)


def run_netlist(specs, env):
    """{group output name: array} of a netlist (``lower``'s, or a tree read back from
    Blender) over ``env``: each node as Cycles computes it, float64."""
    outputs = {}
    for spec in specs:
        if spec.type == "NodeGroupInput":
            for name, kind in spec.props["sockets"]:
                if name in env.inputs:
                    outputs[spec.name, name] = broadcast(env.inputs[name], kind, env.n)
            continue
        read = {socket: _read(source, outputs) for socket, source in spec.inputs.items()}
        if spec.type == "NodeGroupOutput":
            return {name: _as_kind(read[name], kind, env.n)
                    for name, kind in spec.props["sockets"] if name in read}
        for key, array in _run_spec(spec, read, env).items():
            outputs[spec.name, key] = array
    raise ValueError("the netlist has no Group Output node")


def _read(source, outputs):
    """A socket's value: the linked output's array ((N,) or (N, 3)), or its constant as
    given (a float or a 3-tuple)."""
    if isinstance(source, Link):
        return outputs[source.node, source.key]
    return source


def _as_kind(value, kind, n):
    """A socket's value as an array of ``kind``, converted as Cycles converts: a float
    into a vector is (f, f, f); a vector into a float is its components' mean."""
    if isinstance(value, (tuple, list)):
        value = np.broadcast_to(np.asarray(value, dtype=np.float64), (n, 3))
    array = np.asarray(value, dtype=np.float64)
    if array.ndim == 0:
        array = np.broadcast_to(array, (n,))
    if kind == VECTOR:
        return array if array.ndim == 2 else np.repeat(array[:, None], 3, axis=1)
    return array if array.ndim == 1 else np.mean(array, axis=-1)


#: Default values of unlinked sockets a netlist leaves out, per node type.
_DEFAULTS = {"ShaderNodeMath": (0.5, 0.5, 0.5), "ShaderNodeVectorMath": ((0, 0, 0),) * 3 + (1.0,)}


def _run_spec(spec, read, env):
    props, n = spec.props, env.n
    if spec.type == "ShaderNodeValue":
        return {0: broadcast(env.values.get(props["label"], props["default"]), FLOAT, n)}
    if spec.type == "ShaderNodeMath":
        a, b, c = (_as_kind(read.get(i, _DEFAULTS["ShaderNodeMath"][i]), FLOAT, n)
                   for i in _MATH_SOCKETS)
        result = MATH[props["operation"]](a, b, c)
        return {0: np.clip(result, 0.0, 1.0) if props.get("use_clamp") else result}
    if spec.type == "ShaderNodeVectorMath":
        a, b, c = (_as_kind(read.get(i, _DEFAULTS["ShaderNodeVectorMath"][i]), VECTOR, n)
                   for i in (0, 1, 2))
        s = _as_kind(read.get(3, 1.0), FLOAT, n)
        result = VECTOR_MATH[props["operation"]](a, b, c, s)
        return {1 if props["operation"] in VECTOR_TO_FLOAT else 0: result}
    if spec.type == "ShaderNodeCombineXYZ":
        return {0: np.stack([_as_kind(read.get(i, 0.0), FLOAT, n) for i in (0, 1, 2)], -1)}
    if spec.type == "ShaderNodeSeparateXYZ":
        vector = _as_kind(read.get(0, (0.0, 0.0, 0.0)), VECTOR, n)
        return {i: vector[:, i] for i in (0, 1, 2)}
    if spec.type == "ShaderNodeMix":
        kind = props["data_type"].lower()
        factor, a, b = (_as_kind(read.get(s, 0.5), k, n) for s, k in
                        zip(_MIX_SOCKETS[kind], (FLOAT, kind, kind)))
        return {_MIX_OUTPUT[kind]: mix_values(factor, a, b)}
    inputs = {socket: (_as_kind(value, VECTOR, n) if isinstance(value, tuple)
                       else np.asarray(value, dtype=np.float64)) for socket, value in read.items()}
    if spec.type == "ShaderNodeTexImage":
        inputs["Vector"] = _as_kind(inputs["Vector"], VECTOR, n)
    return run_node(spec.type, props, inputs, env)


def node_counts(specs):
    """{bl_idname: count} of a netlist, group sockets left out."""
    counts = {}
    for spec in specs:
        if spec.type not in ("NodeGroupInput", "NodeGroupOutput"):
            counts[spec.type] = counts.get(spec.type, 0) + 1
    return counts
