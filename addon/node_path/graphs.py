# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path's graphs for a group: its texture's filter tree and the jitter tree.

Both are written once, in core (``node_filter.graph``, ``jitter.graph``), lowered to
nodes once per shape per session (``trees.template``) and copied: a filter tree per
texture (its atlas images and size bound to the copy), the jitter tree shared by every
data texture of one pixel filter (it only moves the coordinate; the group's own Image
Texture node reads there). A copy carries what it was made from (``trees.KEY_PROP``),
so a group reuses its tree until the shape or the baked files change.
"""

import functools
import hashlib
import inspect

import bpy

from .. import nodes
from ..core import cycles_math, expr, jitter, netlist, node_filter, reconstruction
from . import binding, trees

#: Group sockets shown as colours (expressions know vectors only).
SOCKET_TYPES = {"Source Color": "NodeSocketColor", "Color": "NodeSocketColor"}


@functools.lru_cache(maxsize=1)
def description_digest():
    """A digest of the code the graphs are written in: a tree made by another version
    of the add-on (a saved file's) is not reused when the description changed."""
    modules = (cycles_math, expr, netlist, node_filter, jitter)
    source = "".join(inspect.getsource(module) for module in modules)
    return hashlib.sha1(source.encode()).hexdigest()[:12]


#: This session's probe patterns and ramps, by kernel (their marginals are numerical
#: integrals: a fraction of a second each).
_MADE = {}


def kernel_key(kernel):
    """A kernel as text: its name and parameters."""
    return " ".join([kernel.name] + [f"{k}={v:.6g}" for k, v in sorted(kernel.params.items())])


def probes(kernel, count):
    """``node_filter.probes`` of a kernel, made once per session."""
    key = ("probes", kernel_key(kernel), count)
    if key not in _MADE:
        _MADE[key] = node_filter.probes(kernel, count)
    return _MADE[key]


def ramp(kernel):
    """``jitter.offset_ramp`` of a kernel, made once per session."""
    key = ("ramp", kernel_key(kernel))
    if key not in _MADE:
        _MADE[key] = jitter.offset_ramp(kernel)
    return _MADE[key]


def recon_variance(tree):
    """The variance of the look of the group's converted node (its interpolation)."""
    return reconstruction.variance(nodes.INTERPOLATIONS[nodes.bound_interpolation(tree)])


def shape(tree, spec, count):
    """The filter shape a render of ``spec`` needs for the group ``tree`` (bound)."""
    alpha = bool(tree.get(binding.ALPHA_PROP, 0))
    return node_filter.Shape(probes(spec.kernel, count), tree[binding.WRAP_PROP],
                             recon_variance(tree),
                             float(spec.settings["max_anisotropy"]), alpha,
                             alpha and bool(tree.get("ewa_straight_alpha", 0)),
                             bool(binding.tiles(tree)))


def _shape_key(shape_):
    return "filter " + hashlib.sha1(
        f"{description_digest()} {shape_!r}".encode()).hexdigest()[:16]


def filter_tree(tree, spec, count, current=None):
    """The group's filter tree for a render of ``spec`` with ``count`` probes: ``current``
    (the tree it has) when made from this shape and these files, else a new copy of the
    shape's template bound to them (the replaced copy, if nothing else uses it, goes)."""
    shape_ = shape(tree, spec, count)
    key = _shape_key(shape_)
    files = binding.bound_files(tree)
    made_from = f"{key} {' '.join(files)}"
    if current is not None and current.get(trees.KEY_PROP) == made_from:
        return current
    name = f".EWA filter {tree.name}"
    for kept in bpy.data.node_groups:  # this session's copy, unused since a render beyond 1 spp
        if kept.users == 0 and kept.get(trees.KEY_PROP) == made_from and \
                kept.name.startswith(name):
            return kept
    template = trees.template(key, lambda: netlist.lower(node_filter.graph(shape_),
                                                      node_filter.INPUTS),
                              f"filter {count} probes {shape_.wrap}", SOCKET_TYPES)
    tiles = binding.tiles(tree)
    images = {node_filter.ATLAS_SLOT: binding.load_image(tree[binding.ATLAS_PROP],
                                                         f".EWA atlas {tree.name}", tiles),
              node_filter.TABLE_SLOT: binding.load_image(tree[binding.TABLE_PROP],
                                                         f".EWA levels {tree.name}")}
    width, height = tree[binding.SIZE_PROP]
    atlas_width, atlas_height = tree[binding.ATLAS_SIZE_PROP]
    values = {"EWA Width": float(width), "EWA Height": float(height),
              "EWA Atlas Width": float(atlas_width), "EWA Atlas Height": float(atlas_height),
              "EWA Levels": float(tree[binding.LEVELS_PROP])}
    made = trees.copy(template, name, images, values)
    made[trees.KEY_PROP] = made_from
    made["ewa_probes"] = count
    if current is not None and current.users <= 1 and current.get(trees.KEY_PROP):
        bpy.data.node_groups.remove(current)
    return made


def probe_count(filter_tree_):
    """How many probes a filter tree runs (what it was made with)."""
    return int(filter_tree_.get("ewa_probes", 0))


def jitter_key(kernel):
    """What a jitter tree is built from, as its users read it (``status``, tests)."""
    return f"jitter {kernel_key(kernel)}"


def jitter_tree(kernel):
    """The jitter tree of ``kernel``, shared by every data texture (made once per session
    and file; a saved file keeps it with the groups that use it)."""
    key = f"{jitter_key(kernel)} {description_digest()}"
    for tree in bpy.data.node_groups:
        if tree.get(trees.KEY_PROP) == key and not tree.name.startswith(".EWA template"):
            return tree
    positions, offsets = ramp(kernel)
    specs = netlist.lower(jitter.graph((tuple(positions), tuple(offsets))), jitter.INPUTS)
    return trees.build(specs, f".EWA jitter {kernel.name}", key)
