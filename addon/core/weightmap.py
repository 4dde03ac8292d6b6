# SPDX-License-Identifier: GPL-3.0-or-later
"""Weight maps: a kernel baked into a table that a lookup reads instead of evaluating it.

Three layouts from the paper (docs/math.md, eq. 6):

- ``2d``: N x N texels over the square [-1, 1]^2 of normalised kernel coordinates;
  any kernel.
- ``quarter``: N x N texels over [0, 1]^2, read at (|x|, |y|); kernels symmetric
  in both axes. Its texel centres are exactly the positive quadrant's centres of a
  2N x 2N map, so it equals that map at a quarter of the memory.
- ``1d``: N texels read at the radius; radial kernels only. ``indexing="r"`` reads
  at r = |x| (texel centres, like the other layouts); ``indexing="r2"`` reads at
  r^2 with nodes at both ends of [0, 1], which skips the square root and keeps the
  kernel's peak (Heckbert's and pbrt's tables do the same).

Every layout is a regular grid of nodes ``origin + k * step`` per axis; a lookup
clamps to the outer nodes and interpolates linearly or takes the nearest node, the
same arithmetic as a bilinear or closest ``texture()`` fetch at
``(index + 0.5) / N``.
"""

import os
from dataclasses import dataclass

import numpy as np

from . import exr, kernels

LAYOUTS = ("2d", "quarter", "1d")
INDEXINGS = ("r", "r2")
#: Indexing of a 1d map when none is asked for.
DEFAULT_INDEXING = "r2"
KIND = "weight-map"
MAX_SIZE = 8192


@dataclass(frozen=True)
class WeightMap:
    """Baked weights and how to index them."""

    values: np.ndarray
    layout: str
    indexing: str | None
    kernel: dict

    @property
    def size(self):
        return self.values.shape[-1]

    @property
    def nbytes(self):
        return self.values.nbytes

    def nodes(self):
        """(origin, step) of the node grid along each axis."""
        return node_grid(self.layout, self.indexing, self.size)

    def lookup(self, x, y, interp="linear"):
        """Weight at normalised kernel coordinates (x, y); zero outside |x|, |y| <= 1."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        origin, step = self.nodes()
        if self.layout == "2d":
            a, b = x, y
        elif self.layout == "quarter":
            a, b = np.abs(x), np.abs(y)
        else:
            r2 = x * x + y * y
            a = r2 if self.indexing == "r2" else np.sqrt(r2)
            b = None
        inside = (np.abs(x) <= 1.0) & (np.abs(y) <= 1.0)
        if self.layout == "1d":
            inside &= a <= 1.0
            w = _interp1(self.values, (a - origin) / step, interp)
        else:
            w = _interp2(self.values, (a - origin) / step, (b - origin) / step, interp)
        return np.where(inside, w, 0.0)


def node_grid(layout, indexing, size):
    """Node origin and spacing of a layout's grid (docstring of this module)."""
    if layout == "2d":
        return -1.0 + 1.0 / size, 2.0 / size
    if layout == "quarter":
        return 0.5 / size, 1.0 / size
    if indexing == "r2":
        return 0.0, 1.0 / (size - 1)
    return 0.5 / size, 1.0 / size


def _interp1(table, f, interp):
    n = table.shape[0]
    f = np.clip(f, 0.0, n - 1)
    if interp == "nearest":
        return table[np.rint(f).astype(np.int64)]
    i = np.minimum(np.floor(f).astype(np.int64), n - 2) if n > 1 else np.zeros(f.shape, np.int64)
    t = f - i
    return table[i] * (1.0 - t) + table[np.minimum(i + 1, n - 1)] * t


def _interp2(table, fx, fy, interp):
    n = table.shape[0]
    fx = np.clip(fx, 0.0, n - 1)
    fy = np.clip(fy, 0.0, n - 1)
    if interp == "nearest":
        return table[np.rint(fy).astype(np.int64), np.rint(fx).astype(np.int64)]
    ix = np.minimum(np.floor(fx).astype(np.int64), n - 2)
    iy = np.minimum(np.floor(fy).astype(np.int64), n - 2)
    tx, ty = fx - ix, fy - iy
    top = table[iy, ix] * (1 - tx) + table[iy, ix + 1] * tx
    bottom = table[iy + 1, ix] * (1 - tx) + table[iy + 1, ix + 1] * tx
    return top * (1 - ty) + bottom * ty


def bake(kernel, layout, size, indexing=None):
    """Tabulate ``kernel`` in ``layout`` with ``size`` texels per axis.

    Refuses layouts the kernel's symmetry does not allow (a quarter map of a
    rotated elliptical pixel would silently mirror it).
    """
    if layout not in LAYOUTS:
        raise ValueError(f"unknown layout {layout!r}; choose one of {', '.join(LAYOUTS)}")
    if layout == "1d":
        indexing = indexing or DEFAULT_INDEXING
        if indexing not in INDEXINGS:
            raise ValueError(f"unknown 1d indexing {indexing!r}; choose 'r' or 'r2'")
    elif indexing is not None:
        raise ValueError(f"indexing applies to the 1d layout only, not {layout!r}")
    if not (isinstance(size, int) and 2 <= size <= MAX_SIZE):
        raise ValueError(f"size must be an integer from 2 to {MAX_SIZE}, got {size!r}")
    if not kernel.symmetry.allows(layout):
        raise ValueError(f"kernel {kernel.name!r} is {kernel.symmetry.value}: a {layout!r} "
                         f"map cannot represent it (use "
                         f"{'2d' if kernel.symmetry is kernels.Symmetry.GENERAL else 'quarter or 2d'})")
    origin, step = node_grid(layout, indexing, size)
    axis = origin + step * np.arange(size)
    if layout == "1d":
        r = np.sqrt(axis) if indexing == "r2" else axis
        values = kernel.evaluate(r, np.zeros_like(r))
    else:
        gx, gy = np.meshgrid(axis, axis, indexing="xy")
        values = kernel.evaluate(gx, gy)
    return WeightMap(values.astype(np.float32), layout, indexing, kernel.describe())


def save(weight_map, path, extra_meta=None):
    """Write a weight map EXR (float32, single channel) with its metadata, atomically.

    ``extra_meta`` adds entries to the metadata (the cache stores its key there); it
    may not override the map's own.
    """
    pixels = weight_map.values if weight_map.layout != "1d" else weight_map.values[None, :]
    meta = {"kind": KIND, "layout": weight_map.layout, "indexing": weight_map.indexing,
            "size": weight_map.size, "kernel": weight_map.kernel}
    clash = sorted(set(extra_meta or ()) & set(meta))
    if clash:
        raise ValueError(f"extra metadata may not override {', '.join(clash)}")
    return exr.write(path, pixels.astype(np.float32), dict(meta, **(extra_meta or {})))


def load(path):
    """Read a weight map back, refusing files whose metadata is missing or inconsistent."""
    pixels, meta = exr.read(path, kind=KIND)
    name = os.fspath(path)
    layout, indexing, size = meta.get("layout"), meta.get("indexing"), meta.get("size")
    kernel_meta = meta.get("kernel")
    if layout not in LAYOUTS:
        raise exr.ExrError(f"{name}: unknown layout {layout!r}")
    if layout == "1d" and indexing not in INDEXINGS:
        raise exr.ExrError(f"{name}: 1d map with unknown indexing {indexing!r}")
    if layout != "1d" and indexing is not None:
        raise exr.ExrError(f"{name}: indexing {indexing!r} given for a {layout} map")
    if not isinstance(kernel_meta, dict) or "kernel" not in kernel_meta:
        raise exr.ExrError(f"{name}: missing kernel description")
    try:
        symmetry = kernels.Symmetry(kernel_meta.get("symmetry"))
    except ValueError:
        raise exr.ExrError(f"{name}: unknown kernel symmetry {kernel_meta.get('symmetry')!r}") from None
    if not symmetry.allows(layout):
        raise exr.ExrError(f"{name}: a {layout} map cannot hold the {symmetry.value} "
                           f"kernel {kernel_meta['kernel']!r}")
    expected = (1, size) if layout == "1d" else (size, size)
    if not isinstance(size, int) or pixels.shape[:2] != expected or pixels.shape[2] != 1:
        raise exr.ExrError(f"{name}: pixels of shape {pixels.shape[:2]} do not match "
                           f"a {layout} map of size {size!r}")
    values = pixels[:, :, 0].astype(np.float32)
    if layout == "1d":
        values = values[0]
    if not np.all(np.isfinite(values)):
        raise exr.ExrError(f"{name}: weights contain NaN or Inf")
    return WeightMap(values, layout, indexing, kernel_meta)


def describe_nodes(layout, indexing, size):
    """Human-readable node placement, for docs and CLI output."""
    origin, step = node_grid(layout, indexing, size)
    last = origin + step * (size - 1)
    axis = {"2d": "x, y", "quarter": "|x|, |y|"}.get(layout, "r^2" if indexing == "r2" else "r")
    return f"{size} nodes per axis over {axis} from {origin:.6g} to {last:.6g} (step {step:.6g})"
