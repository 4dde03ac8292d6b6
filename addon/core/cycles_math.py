# SPDX-License-Identifier: GPL-3.0-or-later
"""Cycles' shader operations in NumPy, operation by operation as Cycles computes them
(util/math_base.h, kernel/svm/math_util.h: safe divide, ``fmaxf``, ``wrapf`` ...), over
arrays of shading points: (N,) floats, (N, 3) vectors. ``expr`` evaluates expressions
with them and ``netlist`` evaluates node graphs with them, so both agree by construction.
"""

import numpy as np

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
