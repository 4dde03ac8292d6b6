# SPDX-License-Identifier: GPL-3.0-or-later
"""Shader expressions: arithmetic written once, for NumPy and for Cycles' shader nodes.

The node path's filter is a fixed graph of Cycles nodes (SVM has no loops). It is
written once, as expressions (``node_filter``), and two backends consume them:

- ``evaluate`` runs them in NumPy over N shading points with Cycles' semantics per
  operation (safe divide, ``fmaxf``, ``wrapf`` ...): the mirror the renders are tested
  against;
- ``netlist.lower`` turns them into a *netlist* of Blender shader nodes (plain data),
  which ``addon/node_path/trees.py`` makes into a node tree: constants folded, ``x * 1``
  and ``x + 0`` dropped (here, as they are built) and multiply-adds fused (there), so
  the tree has as few nodes as the arithmetic needs (every node costs at each shading
  point and at each render's sync). ``netlist.run_netlist`` evaluates a netlist, or a
  tree read back from Blender, with the same per-operation semantics
  (``cycles_math``): a built graph is checked against the expressions in milliseconds.

An expression is immutable and interned: the same operation on the same arguments is
one ``Expr``, so shared work is written once and emitted once. ``gate(x, after)`` is x
computed after ``after``: a run-time zero (``after * 0 + x``) that neither backend
folds, which orders the graph for Cycles' SVM compiler (docs/math.md, "The SVM stack").
"""

import weakref
from dataclasses import dataclass, field

import numpy as np

from .cycles_math import MATH, VECTOR_MATH, VECTOR_TO_FLOAT, mix_values

FLOAT, VECTOR = "float", "vector"
#: The kind of a node with several outputs (``node``): its outputs are ``out(node, key)``.
NODE = "node"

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


def broadcast(value, kind, n):
    """``value`` as the (N,) or (N, 3) array of ``kind``."""
    array = np.asarray(value, dtype=np.float64)
    shape = (n, 3) if kind == VECTOR else (n,)
    return np.broadcast_to(array, shape)


def evaluate(outputs, env):
    """The arrays of ``outputs`` (expressions) over ``env``'s N points, Cycles'
    semantics per operation, float64."""
    memo = {}
    for expr in topological(outputs):
        memo[id(expr)] = _evaluate_one(expr, [memo[id(a)] for a in expr.args], env)
    return [memo[id(expr)] for expr in outputs]


def _evaluate_one(expr, args, env):
    op, n = expr.op, env.n
    if op == "const":
        return broadcast(expr.constant, expr.kind, n)
    if op == "input":
        return broadcast(env.inputs[expr.attr("name")], expr.kind, n)
    if op == "value":
        return broadcast(env.values.get(expr.attr("name"), expr.attr("default")), FLOAT, n)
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


def topological(outputs):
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
