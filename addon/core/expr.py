# SPDX-License-Identifier: GPL-3.0-or-later
"""Shader expressions: arithmetic written once, for NumPy and for Cycles' shader nodes.

The node path's filter is a fixed graph of Cycles nodes (SVM has no loops). It is
written once, as expressions (``node_filter``), and two backends consume them:

- ``evaluate`` runs them in NumPy over N shading points with Cycles' semantics per
  operation (safe divide, ``fmaxf``, ``wrapf`` ...): the mirror the renders are tested
  against;
- ``lower`` turns them into a *netlist* of Blender shader nodes (plain data), which
  ``addon/node_graph.py`` makes into a node tree: constants folded, ``x * 1`` and
  ``x + 0`` dropped and multiply-adds fused, so the tree has as few nodes as the
  arithmetic needs (every node costs at each shading point and at each render's sync).
  ``run_netlist`` evaluates a netlist, or a tree read back from Blender, with the same
  per-operation semantics: a built graph can be checked against the expressions in
  milliseconds.

An expression is immutable and interned: the same operation on the same arguments is
one ``Expr``, so shared work is written once and emitted once. ``gate(x, after)`` is x
computed after ``after``: a run-time zero (``after * 0 + x``) that neither backend
folds, which orders the graph for Cycles' SVM compiler (docs/math.md, "The SVM stack").
"""

import weakref
from dataclasses import dataclass, field

import numpy as np

FLOAT, VECTOR = "float", "vector"
#: The kind of a node with several outputs (``node``): its outputs are ``out(node, key)``.
NODE = "node"

# -- Cycles' semantics, per operation (util/math_base.h, kernel/svm/math_util.h) ---------


def _safe_divide(a, b):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(b != 0.0, a / np.where(b != 0.0, b, 1.0), 0.0)


def _safe_power(a, b):
    with np.errstate(all="ignore"):
        bad = (a < 0.0) & (b != np.trunc(b))
        return np.where(bad, 0.0, np.power(np.where(bad, 1.0, a), b))


def _safe_log(a, b):
    with np.errstate(all="ignore"):
        ok = (a > 0.0) & (b > 0.0)
        return np.where(ok, _safe_divide(np.log(np.where(ok, a, 1.0)),
                                         np.log(np.where(ok, b, 2.0))), 0.0)


def _wrapf(value, high, low):
    span = high - low
    with np.errstate(all="ignore"):
        wrapped = value - span * np.floor(_safe_divide(value - low, span))
    return np.where(span != 0.0, wrapped, low)


def _pingpong(a, b):
    with np.errstate(all="ignore"):
        t = _safe_divide(a - b, b * 2.0)
        return np.where(b != 0.0, np.abs((t - np.floor(t)) * b * 2.0 - b), 0.0)


def _sign(a):
    return np.sign(a)  # 0 at 0, as compatible_signf


def _atan2(y, x):
    return np.where((x == 0.0) & (y == 0.0), 0.0, np.arctan2(y, x))


def _trunc(a):
    return np.where(a >= 0.0, np.floor(a), np.ceil(a))


MATH = {
    "ADD": lambda a, b, c: a + b,
    "SUBTRACT": lambda a, b, c: a - b,
    "MULTIPLY": lambda a, b, c: a * b,
    "DIVIDE": lambda a, b, c: _safe_divide(a, b),
    "MULTIPLY_ADD": lambda a, b, c: a * b + c,
    "POWER": lambda a, b, c: _safe_power(a, b),
    "LOGARITHM": lambda a, b, c: _safe_log(a, b),
    "SQRT": lambda a, b, c: np.sqrt(np.maximum(a, 0.0)),
    "ABSOLUTE": lambda a, b, c: np.abs(a),
    "MINIMUM": lambda a, b, c: np.fmin(a, b),
    "MAXIMUM": lambda a, b, c: np.fmax(a, b),
    "LESS_THAN": lambda a, b, c: (a < b).astype(np.float64),
    "GREATER_THAN": lambda a, b, c: (a > b).astype(np.float64),
    "FLOOR": lambda a, b, c: np.floor(a),
    "CEIL": lambda a, b, c: np.ceil(a),
    "TRUNC": lambda a, b, c: _trunc(a),
    "FRACT": lambda a, b, c: a - np.floor(a),
    "SINE": lambda a, b, c: np.sin(a),
    "COSINE": lambda a, b, c: np.cos(a),
    "ARCTAN2": lambda a, b, c: _atan2(a, b),
    "SIGN": lambda a, b, c: _sign(a),
    "PINGPONG": lambda a, b, c: _pingpong(a, b),
    "WRAP": lambda a, b, c: _wrapf(a, b, c),
}


def _dot(a, b):
    return np.sum(a * b, axis=-1)


def _normalize(a):
    length = np.sqrt(_dot(a, a))[..., None]
    return np.where(length != 0.0, a / np.where(length != 0.0, length, 1.0), a)


VECTOR_MATH = {
    "ADD": lambda a, b, c, s: a + b,
    "SUBTRACT": lambda a, b, c, s: a - b,
    "MULTIPLY": lambda a, b, c, s: a * b,
    "DIVIDE": lambda a, b, c, s: _safe_divide(a, b),
    "MULTIPLY_ADD": lambda a, b, c, s: a * b + c,
    "SCALE": lambda a, b, c, s: a * s[..., None],
    "DOT_PRODUCT": lambda a, b, c, s: _dot(a, b),
    "LENGTH": lambda a, b, c, s: np.sqrt(_dot(a, a)),
    "DISTANCE": lambda a, b, c, s: np.sqrt(_dot(a - b, a - b)),
    "NORMALIZE": lambda a, b, c, s: _normalize(a),
    "MINIMUM": lambda a, b, c, s: np.fmin(a, b),
    "MAXIMUM": lambda a, b, c, s: np.fmax(a, b),
    "WRAP": lambda a, b, c, s: _wrapf(a, b, c),
    "FRACTION": lambda a, b, c, s: a - np.floor(a),
    "ABSOLUTE": lambda a, b, c, s: np.abs(a),
    "FLOOR": lambda a, b, c, s: np.floor(a),
    "SINE": lambda a, b, c, s: np.sin(a),
    "COSINE": lambda a, b, c, s: np.cos(a),
}
#: Vector Math operations whose result is a float (the node's Value output).
VECTOR_TO_FLOAT = ("DOT_PRODUCT", "LENGTH", "DISTANCE")


def mix_values(factor, a, b):
    """The Mix node (factor clamped to [0, 1], as the node does by default)."""
    t = np.clip(factor, 0.0, 1.0)
    if np.ndim(a) > np.ndim(t) or np.ndim(b) > np.ndim(t):
        t = np.asarray(t)[..., None]
    return a * (1.0 - t) + b * t


# -- expressions --------------------------------------------------------------------------

_INTERNED = weakref.WeakValueDictionary()


class Expr:
    """One value of the graph: ``op`` applied to ``args`` (expressions), with ``attrs``
    (a tuple of (name, value) pairs: the operation, a constant's value, a node's
    settings). Made only through the functions of this module, which intern it."""

    __slots__ = ("op", "args", "attrs", "kind", "__weakref__")

    def __init__(self, op, args, attrs, kind):
        self.op, self.args, self.attrs, self.kind = op, args, attrs, kind

    def attr(self, name, default=None):
        return dict(self.attrs).get(name, default)

    @property
    def constant(self):
        """The value of a constant expression (a float or a 3-tuple), else None."""
        return self.attr("value") if self.op == "const" else None

    def __repr__(self):
        return f"Expr({self.op}, {self.kind}, {dict(self.attrs)}, {len(self.args)} args)"

    # arithmetic by the kinds of the operands: floats with floats, vectors with vectors,
    # and a vector scaled by a float
    def __add__(self, other):
        return add(self, other)

    def __radd__(self, other):
        return add(other, self)

    def __sub__(self, other):
        return sub(self, other)

    def __rsub__(self, other):
        return sub(other, self)

    def __mul__(self, other):
        return mul(self, other)

    def __rmul__(self, other):
        return mul(other, self)

    def __truediv__(self, other):
        return div(self, other)

    def __rtruediv__(self, other):
        return div(other, self)

    def __neg__(self):
        return mul(self, -1.0)


def _key(value):
    return ("e", id(value)) if isinstance(value, Expr) else ("c", value)


def _make(op, args, attrs, kind):
    attrs = tuple(sorted(attrs.items())) if isinstance(attrs, dict) else tuple(attrs)
    key = (op, kind, attrs, tuple(_key(a) for a in args))
    found = _INTERNED.get(key)
    if found is None:
        found = Expr(op, tuple(args), attrs, kind)
        _INTERNED[key] = found
    return found


def const(value):
    """A constant: a float, or a vector given as 2 or 3 numbers (z defaults to 0)."""
    if isinstance(value, Expr):
        return value
    if np.ndim(value) == 1:
        values = tuple(float(v) for v in value)
        if len(values) == 2:
            values += (0.0,)
        if len(values) != 3:
            raise ValueError(f"a vector constant has 2 or 3 components, not {len(values)}")
        return _make("const", (), {"value": values}, VECTOR)
    return _make("const", (), {"value": float(value)}, FLOAT)


def _is(expr, number):
    """Whether ``expr`` is the constant ``number`` (in every component)."""
    value = expr.constant
    if value is None:
        return False
    return all(v == number for v in value) if isinstance(value, tuple) else value == number


def inp(name, kind):
    """An input of the graph (a group input socket): given as an array to ``evaluate``."""
    return _make("input", (), {"name": name}, kind)


def value(name, default):
    """A Value node the add-on writes (per render or per texture): ``evaluate`` takes
    it from its ``values`` by name, else ``default`` (what a saved file keeps)."""
    return _make("value", (), {"name": name, "default": float(default)}, FLOAT)


def _folded(op, args, attrs, kind):
    """The expression, or its constant when every argument is one."""
    expr = _make(op, args, attrs, kind)
    if args and all(a.op == "const" for a in args):
        result = evaluate([expr], Env(1))[0][0]
        return const(tuple(result) if kind == VECTOR else float(result))
    return expr


def math(op, a, b=0.0, c=0.0, clamp=False):
    """A Math node; ``clamp`` clamps the result to [0, 1] (the node's Clamp)."""
    if op not in MATH:
        raise ValueError(f"unknown Math operation {op!r}")
    a, b, c = const(a), const(b), const(c)
    for operand in (a, b, c):
        if operand.kind != FLOAT:
            raise TypeError(f"Math {op} takes floats, got a {operand.kind}")
    if not clamp:
        simpler = _simplified(op, a, b, c, 0.0, 1.0)
        if simpler is not None:
            return simpler
    return _folded("math", (a, b, c), {"operation": op, "clamp": bool(clamp)}, FLOAT)


def vmath(op, a, b=(0.0, 0.0, 0.0), c=(0.0, 0.0, 0.0), scale=1.0):
    """A Vector Math node (``scale`` is its Scale input, used by SCALE)."""
    if op not in VECTOR_MATH:
        raise ValueError(f"unknown Vector Math operation {op!r}")
    a, b, c, scale = const(a), const(b), const(c), const(scale)
    if (a.kind, b.kind, c.kind, scale.kind) != (VECTOR, VECTOR, VECTOR, FLOAT):
        raise TypeError(f"Vector Math {op} takes vectors (and a float scale)")
    if op == "SCALE":
        if _is(scale, 1.0):
            return a
        if _is(scale, 0.0) or _is(a, 0.0):
            return const((0.0, 0.0, 0.0))
    else:
        simpler = _simplified(op, a, b, c, (0.0, 0.0, 0.0), (1.0, 1.0, 1.0))
        if simpler is not None:
            return simpler
    kind = FLOAT if op in VECTOR_TO_FLOAT else VECTOR
    if op != "SCALE":
        scale = const(1.0)
    return _folded("vmath", (a, b, c, scale), {"operation": op}, kind)


def _simplified(op, a, b, c, zero, one):
    """Exact identities Cycles' constant folder applies too: x + 0, x - 0, x * 1, x / 1,
    x * 0, and multiply-adds with a 1, a 0 or a zero addend."""
    if op == "ADD":
        return b if _is(a, 0.0) else a if _is(b, 0.0) else None
    if op == "SUBTRACT":
        return a if _is(b, 0.0) else None
    if op == "MULTIPLY":
        if _is(a, 1.0) or _is(b, 1.0):
            return b if _is(a, 1.0) else a
        return const(zero) if _is(a, 0.0) or _is(b, 0.0) else None
    if op == "DIVIDE":
        return a if _is(b, 1.0) else None
    if op == "MULTIPLY_ADD":
        if _is(a, 0.0) or _is(b, 0.0):
            return c
        if _is(a, 1.0) or _is(b, 1.0):
            return add(b if _is(a, 1.0) else a, c)
        if _is(c, 0.0):
            return mul(a, b)
    return None


def add(a, b):
    a, b = const(a), const(b)
    return math("ADD", a, b) if a.kind == FLOAT else vmath("ADD", a, b)


def sub(a, b):
    a, b = const(a), const(b)
    return math("SUBTRACT", a, b) if a.kind == FLOAT else vmath("SUBTRACT", a, b)


def mul(a, b):
    """Floats multiply, vectors multiply per component, a vector and a float scale."""
    a, b = const(a), const(b)
    if a.kind == b.kind:
        return math("MULTIPLY", a, b) if a.kind == FLOAT else vmath("MULTIPLY", a, b)
    vector, scalar = (a, b) if a.kind == VECTOR else (b, a)
    return vmath("SCALE", vector, scale=scalar)


def div(a, b):
    a, b = const(a), const(b)
    if a.kind == VECTOR and b.kind == FLOAT:
        return vmath("SCALE", a, scale=math("DIVIDE", 1.0, b))
    return math("DIVIDE", a, b) if a.kind == FLOAT else vmath("DIVIDE", a, b)


def madd(a, b, c):
    """a * b + c in one node (Math or Vector Math Multiply Add)."""
    a, b, c = const(a), const(b), const(c)
    return math("MULTIPLY_ADD", a, b, c) if a.kind == FLOAT else vmath("MULTIPLY_ADD", a, b, c)


def maximum(a, b):
    a, b = const(a), const(b)
    return math("MAXIMUM", a, b) if a.kind == FLOAT else vmath("MAXIMUM", a, b)


def minimum(a, b):
    a, b = const(a), const(b)
    return math("MINIMUM", a, b) if a.kind == FLOAT else vmath("MINIMUM", a, b)


def sqrt(a):
    return math("SQRT", a)


def dot(a, b):
    return vmath("DOT_PRODUCT", a, b)


def combine(x, y, z=0.0):
    """A vector of three floats (Combine XYZ)."""
    x, y, z = const(x), const(y), const(z)
    if {x.kind, y.kind, z.kind} != {FLOAT}:
        raise TypeError("Combine XYZ takes floats")
    return _folded("combine", (x, y, z), {}, VECTOR)


def component(vector, index):
    """Component ``index`` (0, 1, 2) of a vector (one Separate XYZ node per vector)."""
    vector = const(vector)
    if vector.kind != VECTOR:
        raise TypeError("component() takes a vector")
    if vector.op == "combine":
        return vector.args[index]
    return _folded("component", (vector,), {"index": int(index)}, FLOAT)


def splat(scalar):
    """(s, s, s): a float linked into a vector socket (Cycles converts it: one operation)."""
    scalar = const(scalar)
    if scalar.kind != FLOAT:
        raise TypeError("splat() takes a float")
    return _folded("splat", (scalar,), {}, VECTOR)


def mix(factor, a, b):
    """The Mix node, float or vector, its factor clamped to [0, 1]."""
    factor, a, b = const(factor), const(a), const(b)
    if factor.kind != FLOAT or a.kind != b.kind:
        raise TypeError("mix() takes a float factor and two values of one kind")
    if _is(factor, 0.0):
        return a
    if _is(factor, 1.0):
        return b
    return _folded("mix", (factor, a, b), {}, a.kind)


def gate(x, after):
    """``x``, computed after ``after``: ``after * 0 + x``, a Multiply Add that is never
    folded (Cycles folds ``x * 0`` but not a multiply-add by zero). A float gated on a
    vector waits for its first component."""
    x, after = const(x), const(after)
    if after.op == "const":
        return x
    if x.kind == FLOAT and after.kind == VECTOR:
        after = component(after, 0)
    elif x.kind == VECTOR and after.kind == FLOAT:
        after = splat(after)
    return _make("gate", (x, after), {}, x.kind)


def detach(x):
    """``x`` through a Math node, which carries no derivatives: from Blender 5.2 SVM
    differentiates Vector Math, Combine and Separate XYZ and Image Texture nodes
    automatically, and its texture cache picks an image's mip level from the
    coordinate's derivatives; a graph that must read an image's texels as stored
    (an atlas) computes their coordinates from detached values. Never folded."""
    x = const(x)
    if x.kind != FLOAT:
        raise TypeError("detach() takes a float")
    if x.op == "const":
        return x
    return _make("detach", (x,), {}, FLOAT)


def node(bl_idname, inputs=None, **props):
    """A node of another type (an Image Texture, a Bump, ...), its outputs ``out(...)``.
    ``inputs``: {socket identifier: expression or constant}; ``props``: its settings,
    plain values (an image is named by a slot the builder binds)."""
    inputs = inputs or {}
    names = tuple(sorted(inputs))
    args = tuple(const(inputs[name]) for name in names)
    return _make("node", args, dict(props, type=bl_idname, sockets=names), NODE)


def out(node_expr, key, kind):
    """Output ``key`` (a socket identifier) of a ``node``, of ``kind``."""
    if node_expr.kind != NODE:
        raise TypeError("out() takes a node()")
    return _make("out", (node_expr,), {"key": key}, kind)


def image(slot, coords, interpolation, extension="EXTEND"):
    """An Image Texture node reading the image bound to ``slot`` at ``coords`` (UV):
    its (Color, Alpha)."""
    read = node("ShaderNodeTexImage", {"Vector": coords}, image=slot,
                interpolation=interpolation, extension=extension)
    return out(read, "Color", VECTOR), out(read, "Alpha", FLOAT)


# -- NumPy ---------------------------------------------------------------------------------

@dataclass
class Env:
    """What ``evaluate`` needs for N shading points: the graph's ``inputs`` (name ->
    (N,) or (N, 3) array), ``values`` by name, ``images`` (slot -> reader(coords,
    interpolation, extension) -> (color, alpha)) and ``nodes`` (node type -> function
    (props, {socket: array}, n) -> {output key: array}) for the other node types."""

    n: int
    inputs: dict = field(default_factory=dict)
    values: dict = field(default_factory=dict)
    images: dict = field(default_factory=dict)
    nodes: dict = field(default_factory=dict)


def _broadcast(value, kind, n):
    array = np.asarray(value, dtype=np.float64)
    shape = (n, 3) if kind == VECTOR else (n,)
    return np.broadcast_to(array, shape)


def evaluate(outputs, env):
    """The arrays of ``outputs`` (expressions) over ``env``'s N points, Cycles'
    semantics per operation, float64."""
    memo = {}
    for expr in _topological(outputs):
        memo[id(expr)] = _evaluate_one(expr, [memo[id(a)] for a in expr.args], env)
    return [memo[id(expr)] for expr in outputs]


def _evaluate_one(expr, args, env):
    op, n = expr.op, env.n
    if op == "const":
        return _broadcast(expr.constant, expr.kind, n)
    if op == "input":
        return _broadcast(env.inputs[expr.attr("name")], expr.kind, n)
    if op == "value":
        return _broadcast(env.values.get(expr.attr("name"), expr.attr("default")), FLOAT, n)
    if op == "math":
        result = MATH[expr.attr("operation")](*args)
        return np.clip(result, 0.0, 1.0) if expr.attr("clamp") else result
    if op == "vmath":
        return VECTOR_MATH[expr.attr("operation")](*args)
    if op == "combine":
        return np.stack(args, axis=-1)
    if op == "component":
        return args[0][..., expr.attr("index")]
    if op == "splat":
        return np.repeat(args[0][..., None], 3, axis=-1)
    if op == "mix":
        return mix_values(*args)
    if op == "gate":
        x, after = args
        return x + (after * 0.0 if x.ndim == after.ndim else after[..., None] * 0.0)
    if op == "detach":
        return args[0]
    if op == "node":
        inputs = dict(zip(expr.attr("sockets"), args))
        return run_node(expr.attr("type"), dict(expr.attrs), inputs, env)
    if op == "out":
        return args[0][expr.attr("key")]
    raise ValueError(f"cannot evaluate {expr!r}")


def run_node(bl_idname, props, inputs, env):
    """{output key: array} of a node of another type: an Image Texture through
    ``env.images``, a Color Ramp from its ``ramp`` (positions, values), the rest
    through ``env.nodes``."""
    if bl_idname == "ShaderNodeTexImage":
        color, alpha = env.images[props["image"]](inputs["Vector"], props["interpolation"],
                                                  props["extension"])
        return {"Color": color, "Alpha": alpha}
    if bl_idname == "ShaderNodeValToRGB":
        positions, values = props["ramp"]
        level = np.interp(np.clip(inputs["Fac"], 0.0, 1.0), positions, values)
        return {"Alpha": level, "Color": np.repeat(level[..., None], 3, axis=-1)}
    if bl_idname not in env.nodes:
        raise KeyError(f"no NumPy model of {bl_idname} in this Env")
    return env.nodes[bl_idname](props, inputs, env.n)


def _topological(outputs):
    """Every expression the outputs depend on, arguments before users."""
    order, seen, stack = [], set(), [(expr, False) for expr in reversed(outputs)]
    while stack:
        expr, expanded = stack.pop()
        if expanded:
            order.append(expr)
            continue
        if id(expr) in seen:
            continue
        seen.add(id(expr))
        stack.append((expr, True))
        stack.extend((a, False) for a in reversed(expr.args) if id(a) not in seen)
    return order


# -- nodes ---------------------------------------------------------------------------------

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
    order = _topological(exprs)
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
                    outputs[spec.name, name] = _broadcast(env.inputs[name], kind, env.n)
            continue
        read = {socket: _read(source, outputs) for socket, source in spec.inputs.items()}
        if spec.type == "NodeGroupOutput":
            return {name: _as_kind(read[name], kind, env.n)
                    for name, kind in spec.props["sockets"] if name in read}
        for key, array in _run_spec(spec, read, env).items():
            outputs[spec.name, key] = array
    raise ValueError("the netlist has no Group Output node")


def _read(source, outputs):
    if isinstance(source, Link):
        return outputs[source.node, source.key]
    return np.asarray(source, dtype=np.float64)


def _as_kind(array, kind, n):
    """An array linked into a socket of ``kind``, converted as Cycles converts: a float
    into a vector is (f, f, f); a vector into a float is its components' mean."""
    array = np.asarray(array, dtype=np.float64)
    if kind == VECTOR:
        if array.ndim == 0 or (array.ndim == 1 and array.shape != (3,)):
            array = np.repeat(np.broadcast_to(array, (n,))[:, None], 3, axis=1)
        return np.broadcast_to(array, (n, 3))
    if array.ndim == 2 or array.shape == (3,):
        array = np.mean(np.broadcast_to(array, (n, 3)), axis=-1)
    return np.broadcast_to(array, (n,))


#: Default values of unlinked sockets a netlist leaves out, per node type.
_DEFAULTS = {"ShaderNodeMath": (0.5, 0.5, 0.5), "ShaderNodeVectorMath": ((0, 0, 0),) * 3 + (1.0,)}


def _run_spec(spec, read, env):
    props, n = spec.props, env.n
    if spec.type == "ShaderNodeValue":
        return {0: _broadcast(env.values.get(props["label"], props["default"]), FLOAT, n)}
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
    inputs = {socket: np.asarray(array, dtype=np.float64) for socket, array in read.items()}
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
