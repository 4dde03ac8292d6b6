# SPDX-License-Identifier: GPL-3.0-or-later
"""What the OSL shader decides per lookup, against the core, on 10^4 random footprints.

``tests/blender/lookup_decisions.osl`` is compiled after the functions of
``osl/ewa_texture.osl`` (its constants inlined) and calls what the filter runs —
``plan_lookup``, ``support_rows``, ``row_span``, ``row_start``, ``forward_weight``,
``cell_weight``, ``splat_cells``, the level layout, wrapping, the reconstruction taps,
``kernel_weight`` and the sRGB curve — for inputs given as float face attributes of a grid,
one face per footprint, read bit for bit (``tests/blender/decisions_job.py``). One
orthographic Cycles render at one sample per pixel shows each footprint's values in its
face's block of pixels, on bpy 5.0, 4.2 and 5.2. The same float32 inputs, and the
FilterSpec that resolved the shader's settings, go through ``footprint.plan`` and its peers
here: random Jacobians over 1e-3 .. 1e4 texels per pixel, anisotropies to 1e3, any rotation
and handedness, rank one, zero, isotropic, axis-aligned powers of two, huge, infinite, NaN;
40 filter specs (the shipped presets, then random settings, pixel filters, sample counts and
interpolations); texture sizes from 1 x 1 to 16384 x 5.

Tolerances, OSL's float32 against NumPy's float64 (``EPS`` = 2^-23), each stated where it
is asserted: continuous quantities within the float32 rounding of the operations between
inputs and output on the quantity's natural scale, with OSL's approximate atan2, exp and
pow (``ATAN2``, ``EXP``); continuous values of the walk and the weights recomputed by the
core from the shader's own plan values, so that each allowance is that of its own formula.
Integer choices (level, flags, sub-samples, budget, the walk's rows, spans and texel count,
splat cells) equal the core's, except where the core itself chooses otherwise for the same
footprint with J scaled by 1 -+ its float32 allowance (``bound_tolerance``) or its centre
moved by the float32 rounding of its coordinates: such a choice sits within rounding of
its threshold. Those are counted; their share is bounded (``BORDERLINE_SHARE``; measured:
1 plan in 10^4, 0.8 % of walks, 0.1 % of splats).
"""

import copy
import dataclasses
import json
import math
import os
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

from ewa_texture_filter.core import footprint as fp
from ewa_texture_filter.core import (atlas, constants, filter_spec, kernels, osl_atlas,
                                     preset_discovery, probe, reconstruction, reference, shader,
                                     weightmap)
from ewa_texture_filter.core.wrap import WRAPS, wrap_index

from conftest import bpy42_python, bpy52_python

HERE = os.path.dirname(os.path.abspath(__file__))
SHADER = os.path.join(HERE, "blender", "lookup_decisions.osl")
JOB = os.path.join(HERE, "blender", "decisions_job.py")
#: Footprints per side of the grid (N^2 footprints) and pixels per side of a footprint's
#: block in the frame (SIDE^2 pixels of 3 values each).
N, SIDE = 100, 6
EPS = float(np.finfo(np.float32).eps)
#: OSL's atan2 in Cycles is a fast approximation (OpenImageIO's): within 77 EPS (9.2e-6 rad)
#: absolute, measured on bpy 4.2 and 5.0; its exp and pow within 117 EPS relative, sin and
#: cos within 3 EPS absolute; sqrt, hypot and division are exactly rounded.
ATAN2 = 100 * EPS
EXP = 150 * EPS
#: At most this share of choices may sit within rounding of their thresholds: of all
#: footprints for the plan, of the walked ones for the walk, of the splats for their cells.
BORDERLINE_SHARE = 0.02
#: The values of a footprint's block, in the order lookup_decisions.osl records them.
FIELDS = (
    "fi", "fj", "face",
    "s1", "s2", "phi", "theta", "handed", "major", "minor", "ksigma", "kradius", "reach",
    "quality", "top", "first_level", "point", "budget", "level", "fine",
    "smooth", "subsamples", "coarsest", "lw", "lh", "minor_w", "su", "sv", "sp",
    "sr", "st", "bound", "k00", "k01", "k10", "k11",
    "walked", "rows_first", "rows_last", "texels", "row_m", "first_a", "last_a", "first_m",
    "last_m", "first_b", "last_b", "col_m", "cell_centre", "cell_edge", "ahead_centre",
    "ahead_last",
    "i0", "i1", "j0", "j1",
    "level_count", "layout_w", "layout_h", "origin_x", "origin_y", "atlas_w", "atlas_h",
    "wrapped", "paired", "pair_p", "reversed", "linear_base", "linear_w0", "linear_w1",
    "cubic_base", "cubic_w0", "cubic_w1", "cubic_w2", "cubic_w3",
    "w_gaussian", "w_table", "w_box", "w_blackman_harris", "w_map_1d_r2", "w_map_1d_r",
    "w_map_2d", "w_map_quarter", "srgb_encoded", "srgb_decoded", "count",
)
#: The weight maps the kernel-weight check reads: (kernel, layout, size, indexing).
MAPS = {"map_1d_r2": (kernels.gaussian(), "1d", 256, "r2"),
        "map_1d_r": (kernels.gaussian(), "1d", 256, "r"),
        "map_2d": (kernels.elliptical_gaussian(), "2d", 64, None),
        "map_quarter": (kernels.blackman_harris(), "quarter", 32, None)}


# --- inputs -------------------------------------------------------------------------

def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def random_jacobians(rng, n):
    """J over a wide range of scales (1e-3 .. 1e4 texels per pixel), anisotropies
    (1 .. 1e3), rotations and handedness, and degenerate ones: rank one, zero, exactly
    isotropic, axis-aligned powers of two, huge, infinite and NaN entries."""
    kind = rng.choice(8, size=n, p=[0.55, 0.1, 0.02, 0.08, 0.08, 0.07, 0.05, 0.05])
    s1 = 10.0 ** rng.uniform(-3, 4, n)
    s2 = s1 / 10.0 ** rng.uniform(0, 3, n)
    diag = np.zeros((n, 2, 2))
    diag[:, 0, 0], diag[:, 1, 1] = s1, s2 * rng.choice([-1.0, 1.0], n)
    J = _rotation(rng.uniform(-np.pi, np.pi, n)) @ diag @ _rotation(rng.uniform(-np.pi, np.pi, n))
    one = kind == 1  # rank one
    u, v = rng.normal(size=(2, n, 2))
    J[one] = (u[:, :, None] * v[:, None, :] * 10.0 ** rng.uniform(-3, 4, n)[:, None, None])[one]
    J[kind == 2] = 0.0
    iso = kind == 3  # exactly isotropic: s R(a)
    J[iso] = (s1[:, None, None] * _rotation(rng.uniform(-np.pi, np.pi, n)))[iso]
    aligned = kind == 4  # diag(+-2^a, +-2^b): levels and spans on their thresholds
    powers = 2.0 ** rng.integers(-8, 12, size=(n, 2)) * rng.choice([-1.0, 1.0], size=(n, 2))
    J[aligned] = 0.0
    J[aligned, 0, 0], J[aligned, 1, 1] = powers[aligned, 0], powers[aligned, 1]
    huge = kind == 5
    J[huge] = (rng.normal(size=(n, 2, 2)) * 10.0 ** rng.uniform(6, 30, (n, 1, 1)))[huge]
    odd = kind == 6  # some entries infinite
    J[odd] = np.where(rng.random((n, 2, 2)) < 0.3, np.inf * rng.choice([-1, 1], (n, 2, 2)), J)[odd]
    unknown = kind == 7  # some entries NaN
    J[unknown] = np.where(rng.random((n, 2, 2)) < 0.3, np.nan, J)[unknown]
    return J.astype(np.float32)


#: Texture sizes: square, odd, thin and single texels.
SIZES = ((1, 1), (1, 1000), (777, 1), (2, 3), (512, 512), (513, 257), (1024, 4096),
         (4095, 2049), (8192, 8192), (300, 7000), (16384, 5), (64, 64))


def random_specs(rng, count):
    """FilterSpecs as the add-on resolves them: the shipped presets, then random settings,
    pixel filters, sample counts and interpolations."""
    specs = []
    names = ("Production", "Fast", "Gaussian Pixel", "Paper", "Reference")
    for k in range(count):
        settings = dict(preset_discovery.find(names[k % len(names)]).settings)
        pixel_filter = filter_spec.PixelFilter()
        samples = 1
        if k >= len(names):
            settings.update(
                cutoff=float(rng.uniform(1, 8)), min_minor_sigma=float(rng.uniform(0.25, 4)),
                max_anisotropy=float(2.0 ** rng.uniform(0, 6)),
                texel_budget=int(2.0 ** rng.uniform(2, 13)),
                max_subsamples=int(rng.integers(1, 17)), sigma=float(rng.uniform(0.05, 2)),
                kernel_source=str(rng.choice(["pixel_filter", "gaussian"])),
                weight_source=str(rng.choice(["analytic", "table", "map"])),
                map_kernel=str(rng.choice(["gaussian", "paper", "box", "blackman_harris"])),
                map_layout="quarter",
                sample_scale=float(rng.choice([0.0, rng.uniform(0.001, 1.0)])))
            if settings["weight_source"] == "table":  # the compiled table is 3 sigmas'
                settings["cutoff"] = constants.DEFAULT_CUTOFF_SIGMAS
            pixel_filter = filter_spec.PixelFilter(str(rng.choice(filter_spec.PIXEL_FILTERS)),
                                                   float(rng.uniform(0.5, 3.0)))
            samples = int(rng.choice([1, 1, 1, 2, 4, 16, 64, 256, 4096]))
        spec = filter_spec.resolve(settings, pixel_filter, samples)
        specs.append((spec, str(rng.choice(list(constants.RECON_CODES)))))
    return specs


def make_inputs(rng):
    """Everything both sides read: per footprint its J, centre, texture size and spec;
    independent random arguments for the layout, wrap, tap, weight and sRGB checks."""
    n = N * N
    specs = random_specs(rng, 40)
    config = rng.integers(0, len(specs), n)
    size = np.array(SIZES)[rng.integers(0, len(SIZES), n)]
    t0 = (rng.random((n, 2)) * size).astype(np.float32)
    layout_size = np.stack([rng.integers(1, 20000, n), rng.integers(1, 20000, n)], axis=1)
    powers = rng.random(n) < 0.2
    layout_size[powers] = 2 ** rng.integers(0, 15, (n, 2))[powers]
    counts = np.array([len(fp.level_sizes(*s)) for s in layout_size])
    wrap_size = np.maximum(1, (10.0 ** rng.uniform(0, 3.7, n)).astype(np.int64))
    cutoffs = np.array([1.0, 1.5, 2.5, 3.0, 4.0, 6.0, 8.0])
    return {
        "J": random_jacobians(rng, n), "t0": t0, "size": size, "config": config, "specs": specs,
        "layout": np.stack([layout_size[:, 0], layout_size[:, 1],
                            (rng.random(n) * counts).astype(np.int64),
                            rng.integers(0, 4, n)], axis=1),
        "wrap": np.stack([rng.integers(-3 * wrap_size, 3 * wrap_size + 1), wrap_size,
                          rng.integers(0, len(WRAPS), n)], axis=1),
        "position": rng.uniform(-50, 50, n).astype(np.float32),
        "point": rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32),
        "cutoff": cutoffs[rng.integers(0, len(cutoffs), n)].astype(np.float32),
        "srgb": rng.uniform(-0.05, 1.2, n).astype(np.float32),
    }


def attributes(inputs):
    """The shader's inputs per footprint as the face attributes it reads (float32)."""
    per_spec = []
    for spec, interpolation in inputs["specs"]:
        values = spec.shader_inputs()
        source = values["weight_source"]
        per_spec.append(dict(
            kernel=values["kernel"], radius=values["radius"], cutoff=values["cutoff"],
            kernel_sigma=values["kernel_sigma"], kernel_scale=values["kernel_scale"],
            max_anisotropy=values["max_anisotropy"], min_minor_sigma=values["min_minor_sigma"],
            texel_budget=values["texel_budget"], max_subsamples=values["max_subsamples"],
            interpolation=constants.RECON_CODES[interpolation],
            # a weight map's kernel is what its code names: the walk's weights read it analytic
            weight_source=source if source != constants.SOURCE_MAP else constants.SOURCE_ANALYTIC))
    out = {name: np.array([spec[name] for spec in per_spec])[inputs["config"]]
           for name in per_spec[0]}
    J, t0 = inputs["J"], inputs["t0"]
    out.update(face=np.arange(N * N), j00=J[:, 0, 0], j01=J[:, 0, 1], j10=J[:, 1, 0],
               j11=J[:, 1, 1], t0x=t0[:, 0], t0y=t0[:, 1], width=inputs["size"][:, 0],
               height=inputs["size"][:, 1])
    out.update(zip(("layout_width", "layout_height", "layout_level", "gutter"), inputs["layout"].T))
    out.update(zip(("index", "wrap_size", "wrap_mode"), inputs["wrap"].T))
    out.update(position=inputs["position"], x=inputs["point"][:, 0], y=inputs["point"][:, 1],
               srgb=inputs["srgb"], point_cutoff=inputs["cutoff"])
    return {f"ewa_{name}": np.asarray(value, dtype=np.float32) for name, value in out.items()}


# --- the shader's side ----------------------------------------------------------------

def decisions_source():
    """ewa_texture.osl's functions (its constants inlined) followed by the test shader."""
    source = shader.source()
    functions = source[:source.index("\nshader ewa_texture(")]
    with open(SHADER, encoding="utf-8") as handle:
        return functions + "\n" + handle.read()


def render_decisions(folder, inputs, python=None):
    """Render the decisions of every footprint with the bpy of ``python`` (default: this
    one); returns {field: (N^2,) float32}."""
    os.makedirs(folder, exist_ok=True)
    parameters = {"count": N, "side": SIDE, "orientation_probe": probe.ensure_probe(folder)}
    for name, (kernel, layout, size, indexing) in MAPS.items():
        path = os.path.join(folder, f"{name}.exr")
        weightmap.save(weightmap.bake(kernel, layout, size, indexing), path)
        parameters[name] = path
    parameters.update(size_1d=MAPS["map_1d_r2"][2], size_2d=MAPS["map_2d"][2],
                      size_quarter=MAPS["map_quarter"][2])
    paths = {}
    for name, values in attributes(inputs).items():
        paths[name] = os.path.join(folder, f"{name}.npy")
        np.save(paths[name], values)
    source = os.path.join(folder, "lookup_decisions.osl")
    with open(source, "w", encoding="utf-8") as handle:
        handle.write(decisions_source())
    job = {"count": N, "side": SIDE, "shader_file": source, "parameters": parameters,
           "attributes": paths, "out_dir": folder}
    path = os.path.join(folder, "job.json")
    with open(path, "w", encoding="utf-8") as handle:
        json.dump(job, handle)
    result = subprocess.run([python or sys.executable, JOB, path], capture_output=True, text=True)
    assert result.returncode == 0, f"render failed:\n{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    frame = oiio.ImageBuf(os.path.join(folder, "decisions.exr")).get_pixels(oiio.FLOAT)[:, :, :3]
    blocks = frame.reshape(N, SIDE, N, SIDE, 3).transpose(0, 2, 1, 3, 4).reshape(N * N, -1)
    return {name: blocks[:, k] for k, name in enumerate(FIELDS)}


# --- the core's side ------------------------------------------------------------------

def _moment_once(kernel):
    """The kernel with its second moment computed once (footprint.plan asks for it on each
    call, an 801^2 quadrature; the test makes about a thousand calls)."""
    moment = kernel.second_moment_px2()
    cached = copy.copy(kernel)
    object.__setattr__(cached, "second_moment_px2", lambda: moment)
    return cached


def core_groups(inputs):
    """(indices, spec's sample kernel, FilterSettings, width, height) per group of
    footprints that share a spec and a texture size."""
    groups = []
    size_index = np.unique(inputs["size"], axis=0, return_inverse=True)[1].ravel()
    for c, (spec, interpolation) in enumerate(inputs["specs"]):
        kernel = _moment_once(spec.sample_kernel)
        settings = dataclasses.replace(spec.filter_settings(), reconstruction=interpolation)
        for s in np.unique(size_index[inputs["config"] == c]):
            indices = np.flatnonzero((inputs["config"] == c) & (size_index == s))
            width, height = (int(v) for v in inputs["size"][indices[0]])
            groups.append((indices, kernel, settings, width, height))
    return groups


def core_plans(groups, J, **settings_change):
    """footprint.plan's fields for every footprint (``settings_change`` replaces settings)."""
    out = {}
    for indices, kernel, settings, width, height in groups:
        plan = fp.plan(J[indices], kernel, width, height,
                       dataclasses.replace(settings, **settings_change))
        for name, value in vars(plan).items():
            out.setdefault(name, np.zeros((len(J),) + value.shape[1:], dtype=value.dtype))
            out[name][indices] = value
    return out


def walk_choices(t0, texel_scale, support, walked, rows=None):
    """The texel walk of each footprint as the core defines it: its rows' continuous bounds,
    the texels in all spans, the centre's row and the spans of the first, the centre's and
    the last row (continuous), the span's column under the centre. ``rows`` (row0, row_m,
    row1) instead of the footprint's own."""
    center = t0 / texel_scale
    rows_first, rows_last = fp.support_rows(center[:, 1], support[:, 1, 1])
    row0, row1 = np.ceil(rows_first), np.floor(rows_last)
    has_rows = walked & (row0 <= row1)
    row_m = np.where(has_rows, np.clip(np.floor(center[:, 1]), row0, row1), 0)
    texels = np.zeros(len(t0))
    for k in np.flatnonzero(walked):
        texels[k] = fp.texel_count(center[k], support[k])
    out = dict(rows_first=rows_first, rows_last=rows_last, texels=texels, row_m=row_m,
               has_rows=has_rows)
    for key, row in zip("amb", rows or (row0, row_m, row1)):
        out[f"first_{key}"], out[f"last_{key}"] = fp.row_span(center, support, row)
    c0, c1 = np.ceil(out["first_m"]), np.floor(out["last_m"])
    out["has_span"] = has_rows & (c0 <= c1)
    out["col_m"] = np.where(out["has_span"], np.clip(np.floor(center[:, 0]), c0, c1), 0)
    out["c0"], out["c1"] = c0, c1
    return out


def span_tolerance(center, support, row):
    """Float32 rounding of row_span's bounds for given inputs: the sums at the centre's
    magnitude, and the half-width's square root of a product whose factors lose EPS
    times their terms (p - r^2/t cancels for thin ellipses, 1 - dy^2/t at tangent rows)."""
    p, r, t = support[:, 0, 0], support[:, 0, 1], np.maximum(support[:, 1, 1], 1e-300)
    cx, cy = center[:, 0], center[:, 1]
    dy = row + 0.5 - cy
    a, b = np.maximum(p - r * r / t, 0.0), np.maximum(1.0 - dy * dy / t, 0.0)
    half, shift = np.sqrt(a * b), np.abs(r / t * dy)
    d_dy = 2 * EPS * (np.abs(cy) + np.abs(row) + 1)
    d_ab = 4 * EPS * p * b + a * (4 * EPS + 2 * np.abs(dy) * d_dy / t)
    d_half = np.minimum(d_ab / np.maximum(2 * half, 1e-300), np.sqrt(d_ab))
    return 4 * EPS * (np.abs(cx) + shift + half + 1) + np.abs(r / t) * d_dy + d_half


def _weigh(code, source, cutoff):
    """The core's kernel at normalised coordinates for a shader kernel code and source."""
    if source == constants.SOURCE_TABLE:
        return weightmap.bake(kernels.gaussian(), "1d", constants.DEFAULT_TABLE_SIZE).lookup
    if code == constants.KERNEL_BOX:
        return kernels.box().evaluate
    if code == constants.KERNEL_BLACKMAN_HARRIS:
        return kernels.blackman_harris().evaluate
    return kernels.gaussian(cutoff=cutoff).evaluate


def _near_edge(code, margin):
    """1 where a kernel-coordinate point is within ``margin`` of the kernel's support edge
    (radial: |r| = 1; square: |x| or |y| = 1), where its weight jumps."""
    def near(x, y):
        if code == constants.KERNEL_GAUSSIAN:
            return (np.abs(np.hypot(x, y) - 1.0) < margin).astype(np.float64)
        near_x, near_y = (np.abs(np.abs(a) - 1.0) < margin for a in (x, y))
        return (near_x | near_y).astype(np.float64)
    return near


def _gradient(code, cutoff):
    """A bound on |grad w| of a kernel in normalised coordinates (its weights in [0, 1])."""
    if code == constants.KERNEL_BOX:
        return 0.0
    if code == constants.KERNEL_BLACKMAN_HARRIS:  # |f'| <= pi (a1 + 4 a2 + 9 a3) per axis
        return math.sqrt(2) * math.pi * (constants.BH_A1 + 4 * constants.BH_A2 + 9 * constants.BH_A3)
    return math.exp(-0.5) * max(cutoff, constants.DEFAULT_CUTOFF_SIGMAS)  # c^2 r exp(-c^2 r^2 / 2)


def weights_on_shader_plan(inputs, got):
    """The walk's weights as the core computes them (reference.cell_weights) for the texels
    and plan values the shader recorded, with each one's float32 allowance and whether a
    sub-sample lies within it of the kernel's edge."""
    n = N * N
    t0 = inputs["t0"].astype(np.float64)
    given = {name: value.astype(np.float64) for name, value in attributes(inputs).items()}
    code, cutoff = given["ewa_kernel"], given["ewa_cutoff"]
    source, sub = given["ewa_weight_source"], got["subsamples"].astype(np.int64)
    scale = np.stack([got["su"], got["sv"]], axis=1).astype(np.float64)
    K = np.stack([np.stack([got["k00"], got["k01"]], -1),
                  np.stack([got["k10"], got["k11"]], -1)], -2).astype(np.float64)
    row = got["row_m"].astype(np.float64)
    c0, c1 = np.ceil(got["first_m"]), np.floor(got["last_m"])
    rows = np.ceil(got["rows_first"]) <= np.floor(got["rows_last"])
    has = (got["walked"] == 1) & rows & (c0 <= c1)
    # kernel coordinates carry the rounding of texel offsets at the centre's magnitude
    # (px = (i + 0.5) su - t0x); the kernel matrix is the shader's own here
    offsets = np.abs(t0).max(axis=1) + (np.abs(row) + np.abs(c0) + np.abs(c1) + 2) * scale.max(axis=1)
    margin = np.abs(K).sum(axis=2).max(axis=1) * 4 * EPS * offsets + 8 * EPS
    out = {name: np.zeros(n) for name in ("cell_centre", "cell_edge", "ahead_centre", "ahead_last",
                                          "edge", "gradient")}
    keys = np.stack([code, source, cutoff, sub], axis=1)
    for key in np.unique(keys[has], axis=0):
        sel = has & np.all(keys == key, axis=1)
        weigh, near = _weigh(key[0], key[1], key[2]), _near_edge(key[0], margin[sel, None])
        gaussian = kernels.gaussian(cutoff=key[2]).evaluate
        near_gaussian = _near_edge(constants.KERNEL_GAUSSIAN, margin[sel, None])

        def at(col, count, function, sel=sel):
            return reference.cell_weights(col[sel], row[sel], t0[sel], scale[sel], K[sel], count,
                                          function)
        out["cell_centre"][sel] = at(got["col_m"], int(key[3]), weigh)
        out["cell_edge"][sel] = at(c0, int(key[3]), weigh)
        out["ahead_centre"][sel] = at(got["col_m"], 1, gaussian)
        out["ahead_last"][sel] = at(c1, 1, gaussian)
        out["edge"][sel] = (at(got["col_m"], int(key[3]), near) + at(c0, int(key[3]), near)
                            + at(got["col_m"], 1, near_gaussian) + at(c1, 1, near_gaussian))
        out["gradient"][sel] = _gradient(key[0], key[2])
    out.update(has=has, margin=margin, steps=np.where(has, c1 - c0, 0),
               steps_centre=np.where(has, got["col_m"] - c0, 0), cutoff=cutoff)
    return out


class Core:
    """The core's plan of every footprint, and what decides which choices are borderline:
    the plans of J scaled by 1 -+ tau, tau the footprint's float32 allowance on its
    threshold quantities (the lattice bound's: ``bound_tolerance``)."""

    PLAN_CHOICES = ("level", "fine", "subsamples", "point", "coarsest", "splat")

    def __init__(self, inputs):
        self.inputs = inputs
        self.groups = core_groups(inputs)
        self.J = inputs["J"].astype(np.float64)
        self.t0 = inputs["t0"].astype(np.float64)
        self.plan = core_plans(self.groups, self.J)
        self.tau = bound_tolerance(self.plan["anisotropy"])
        scales = [(1.0 + sign * self.tau)[:, None, None] for sign in (-1.0, 1.0)]
        self.scaled = [core_plans(self.groups, self.J * scale) for scale in scales]
        # the level of the minor axis alone (eq. 10): no budget to raise it
        self.first_levels = [core_plans(self.groups, self.J * scale, texel_budget=1 << 40)["level"]
                             for scale in [1.0] + scales]
        s1, s2, phi, theta = fp.svd2(fp.sanitize(self.J))
        self.mirrored = core_plans(self.groups, fp.compose(s1, -s2, phi, theta))
        self.fixed = {name: np.zeros(len(self.J)) for name in
                      ("ksigma", "kradius", "reach", "quality", "top", "budget", "lw", "lh",
                       "smooth")}
        for indices, kernel, settings, width, height in self.groups:
            sizes = np.array(fp.level_sizes(width, height))
            values = {"ksigma": math.sqrt(kernel.second_moment_px2()), "kradius": kernel.radius_px,
                      "reach": kernel.reach, "quality": settings.min_minor_sigma_texels,
                      "top": len(sizes) - 1, "budget": fp.lookup_budget(settings, kernel),
                      "smooth": settings.reconstruction != "closest"}
            for name, value in values.items():
                self.fixed[name][indices] = value
            self.fixed["lw"][indices], self.fixed["lh"][indices] = sizes[self.plan["level"][indices]].T

    def same_plan(self, plan, indices):
        return np.all([plan[name][indices] == self.plan[name][indices]
                       for name in self.PLAN_CHOICES], axis=0)

    def plan_span(self, name):
        """min and max of a plan choice over J and its scaled copies."""
        values = np.stack([p[name] for p in [self.plan] + self.scaled]).astype(np.float64)
        return values.min(axis=0), values.max(axis=0)

    def perturbed(self, indices, choose):
        """min and max of ``choose(t0, plan)`` (a dict of arrays over ``indices``) over the
        scaled plans that make the same plan choices and the centre moved by its float32
        rounding along each axis."""
        results = []
        for plan in [self.plan] + self.scaled:
            same = self.same_plan(plan, indices)
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    shift = 4 * EPS * (np.abs(self.t0[indices]) + plan["texel_scale"][indices])
                    t0 = self.t0[indices] + shift * (dx, dy)
                    chosen = choose(t0, {k: v[indices] for k, v in plan.items()})
                    results.append({k: np.where(same, v, np.nan) for k, v in chosen.items()})
        return {k: (np.nanmin([r[k] for r in results], axis=0),
                    np.nanmax([r[k] for r in results], axis=0)) for k in results[0]}


def bound_tolerance(anisotropy):
    """Relative float32 allowance of the lattice bound (eq. 13) and of the other threshold
    quantities (minor sigma, splat extents): the support's (2 ATAN2, from the SVD's angles)
    and det P's cancellation, EPS times the squared anisotropy."""
    return 2 * ATAN2 + 4 * EPS * anisotropy**2


def _explained(got, expected, span):
    """Where a choice differs from the core's, whether the core makes it too within the
    perturbations: (differs, explained)."""
    low, high = span
    differs = got != expected
    return differs, differs & (got >= low) & (got <= high)


@pytest.fixture(scope="module", params=["5.0", "4.2", "5.2"])
def blender(request):
    """The Blender whose OSL runs the test shader: this venv's, 4.2 LTS and 5.2 LTS."""
    return {"5.0": lambda: None, "4.2": bpy42_python, "5.2": bpy52_python}[request.param]()


@pytest.fixture(scope="module")
def inputs():
    return make_inputs(np.random.default_rng(20260))


@pytest.fixture(scope="module")
def core(inputs):
    return Core(inputs)


@pytest.fixture(scope="module")
def got(inputs, blender, tmp_path_factory):
    values = render_decisions(str(tmp_path_factory.mktemp("decisions")), inputs, blender)
    return {name: value.astype(np.float64) for name, value in values.items()}


def _within(name, got, expected, tolerance, where):
    error = np.abs(got - expected)
    bad = where & ~(error <= tolerance)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        allowed = np.broadcast_to(tolerance, got.shape)[k]
        pytest.fail(f"{name}: {int(bad.sum())} of {int(where.sum())} beyond tolerance, e.g. "
                    f"#{k}: {got[k]!r} vs {expected[k]!r} (tolerance {allowed:.3g})")


def test_each_block_shows_its_footprint(got):
    """Block (i, j) of the frame shows face i + N j, and every value the shader records."""
    index = np.arange(N * N)
    assert np.array_equal(got["fi"], index % N) and np.array_equal(got["fj"], index // N)
    assert np.array_equal(got["face"], index)
    assert np.all(got["count"] == len(FIELDS))


def _shader_plan(got):
    """The shader's plan choices by footprint.Plan's names."""
    return {"level": got["level"], "fine": got["fine"], "subsamples": got["subsamples"],
            "point": got["point"], "coarsest": got["coarsest"],
            "splat": got["fine"] * got["smooth"] * (1 - got["point"])}


def _same_plan(core, got):
    shader = _shader_plan(got)
    return np.all([shader[name] == core.plan[name] for name in Core.PLAN_CHOICES], axis=0)


def test_svd_and_clamps(core, got):
    """The SVD (eq. 8) and the clamps (eq. 9): singular values within the rounding of the
    scaled entries (4 EPS of the largest); the angles within OSL's atan2 error plus their
    conditioning (EPS over the radii of (f, g) and (e, h)), modulo pi; J recomposed from
    them within twice the angle error; the kernel's numbers within float32 rounding."""
    J = fp.sanitize(core.J)
    scale = np.abs(J).reshape(-1, 4).max(axis=1)
    s1, s2, phi, theta = fp.svd2(J)
    everywhere = np.ones(len(J), bool)
    _within("s1", got["s1"], s1, 4 * EPS * scale, everywhere)
    _within("s2", got["s2"], s2, 4 * EPS * scale, everywhere)
    recomposed = fp.compose(got["s1"], got["s2"], got["phi"], got["theta"])
    error = np.abs(recomposed - J).reshape(-1, 4).max(axis=1)
    _within("recomposed J", error, 0.0, (2 * ATAN2 + 8 * EPS) * scale, everywhere)
    with np.errstate(divide="ignore", invalid="ignore"):
        # 2 EPS over the radii r = (s1 - s2) / 2 and q = (s1 + s2) / 2 of the scaled entries
        radii = 4 * EPS * scale / (s1 - s2) + 4 * EPS * scale / (s1 + s2)
        conditioning = np.where(np.isfinite(radii), radii, np.inf)
    for name, value in (("phi", phi), ("theta", theta)):
        turned = (got[name] - value + np.pi / 2) % np.pi - np.pi / 2
        _within(name, turned, 0.0, ATAN2 + conditioning, everywhere)
    # handedness: a singular value within rounding of zero (rank one) has either sign
    flipped = got["handed"] != np.where(s2 < 0, -1.0, 1.0)
    assert np.all(np.abs(s2[flipped]) <= 2 * EPS * scale[flipped]) and flipped.mean() < 0.1
    plan = core.plan
    _within("major", got["major"], plan["major"], 4 * EPS * plan["major"], everywhere)
    # the core's minor is the one its weights use: floored for cells finer than a texel,
    # which the shader keeps as minor_w (no reconstruction variance is added there)
    minor = np.where(got["fine"] == 1, got["minor_w"], got["minor"])
    _within("minor", minor, plan["minor"], 4 * EPS * plan["major"], got["fine"] == plan["fine"])
    for name in ("ksigma", "kradius", "reach", "quality"):
        _within(name, got[name], core.fixed[name], 2 * EPS * core.fixed[name], everywhere)


def test_levels_budgets_and_flags(core, got):
    """The plan's choices — level (eq. 10, 13), cells finer than a texel, sub-samples, one
    of many samples' point read, the coarsest level's one texel, splat — equal the core's,
    except where the core itself chooses otherwise for J scaled by its float32 allowance;
    the budget, the level count and the level's size equal exactly."""
    shader = _shader_plan(got)
    borderline = np.zeros(len(core.J), bool)
    for name in Core.PLAN_CHOICES:
        differs, explained = _explained(shader[name], core.plan[name], core.plan_span(name))
        assert np.array_equal(differs, explained), (
            f"{name}: footprints {np.flatnonzero(differs & ~explained)[:10]} differ from the "
            f"core beyond float32 rounding")
        borderline |= differs
    walk = ~core.plan["point"].astype(bool)
    levels = np.stack(core.first_levels).astype(np.float64)
    differs, explained = _explained(got["first_level"], levels[0], (levels.min(0), levels.max(0)))
    assert np.array_equal(differs & walk, explained & walk), np.flatnonzero(differs & ~explained & walk)
    borderline |= differs & walk
    assert borderline.mean() <= BORDERLINE_SHARE, borderline.sum()
    for name in ("budget", "top", "smooth"):
        assert np.array_equal(got[name], core.fixed[name]), name
    same = got["level"] == core.plan["level"]
    for name in ("lw", "lh"):
        assert np.array_equal(got[name][same], core.fixed[name][same]), name


def test_support_bound_and_kernel_matrix(core, got):
    """The support P on the level (eq. 12) within twice OSL's atan2 error (its angle) of
    P's scale in level-0 texels, the lattice bound (eq. 13) within ``bound_tolerance``, the
    texel scales within rounding, and the kernel matrix J_w^-1 / R (eq. 4') within twice the
    angle error of its largest entry — for the handedness the shader chose."""
    plan = core.plan
    same = _same_plan(core, got)
    scale = plan["texel_scale"]
    for k, name in enumerate(("su", "sv")):
        _within(name, got[name], scale[:, k], EPS * scale[:, k], same)
    extent = plan["support"][:, 0, 0] * scale[:, 0] ** 2 + plan["support"][:, 1, 1] * scale[:, 1] ** 2
    for name, (a, b) in (("sp", (0, 0)), ("sr", (0, 1)), ("st", (1, 1))):
        _within(name, got[name], plan["support"][:, a, b],
                (2 * ATAN2 + 16 * EPS) * extent / (scale[:, a] * scale[:, b]), same)
    _within("bound", got["bound"], plan["texel_bound"],
            bound_tolerance(plan["anisotropy"]) * plan["texel_bound"], same)
    flipped = (got["handed"] == -1) != (fp.svd2(fp.sanitize(core.J))[1] < 0)
    to_kernel = np.where(flipped[:, None, None], core.mirrored["to_kernel"], plan["to_kernel"])
    largest = np.abs(to_kernel).reshape(-1, 4).max(axis=1)
    walks = same & ~plan["point"]
    for a in (0, 1):
        for b in (0, 1):
            _within(f"k{a}{b}", got[f"k{a}{b}"], to_kernel[:, a, b],
                    (2 * ATAN2 + 16 * EPS) * largest, walks)


def test_the_walk_rows_spans_and_texel_count(inputs, core, got):
    """The texel walk (eq. 12). Its rows' and spans' bounds, recomputed by the core from the
    shader's own plan values, within float32 rounding of the formula (``span_tolerance``);
    its choices — first and last rows, texels in all spans, the centre's row and span, the
    column under the centre — equal those of the core's own plan, except where the core
    chooses otherwise within its float32 allowance (J scaled, the centre moved)."""
    t0 = core.t0
    same = _same_plan(core, got)
    walked = (got["walked"] == 1) & same
    support = np.stack([np.stack([got["sp"], got["sr"]], -1),
                        np.stack([got["sr"], got["st"]], -1)], -2)
    scale = np.stack([got["su"], got["sv"]], axis=1)
    row0, row1 = np.ceil(got["rows_first"]), np.floor(got["rows_last"])
    rows = walked & (row0 <= row1)
    mine = walk_choices(t0, scale, support, walked, rows=(row0, got["row_m"], row1))
    center = t0 / scale
    half = np.sqrt(np.maximum(got["st"], 0.0))
    for name in ("rows_first", "rows_last"):
        _within(name, got[name], mine[name], 4 * EPS * (np.abs(center[:, 1]) + half + 1), walked)
    for key, row in zip("amb", (row0, got["row_m"], row1)):
        tolerance = span_tolerance(center, support, row)
        for name in (f"first_{key}", f"last_{key}"):
            _within(name, got[name], mine[name], tolerance, rows)

    plan = core.plan
    theirs = walk_choices(t0, plan["texel_scale"], plan["support"], walked)
    choices = {"row0": row0, "row1": row1, "texels": got["texels"], "row_m": got["row_m"],
               "c0": np.ceil(got["first_m"]), "c1": np.floor(got["last_m"]), "col_m": got["col_m"]}
    expected = dict(theirs, row0=np.ceil(theirs["rows_first"]), row1=np.floor(theirs["rows_last"]))
    differs = np.zeros(len(t0), bool)
    for name, value in choices.items():
        where = walked if name in ("row0", "row1", "texels") else walked & theirs["has_rows"]
        differs |= where & (value != np.where(where, expected[name], value))
    suspects = np.flatnonzero(differs)

    def choose(t0, plan):
        chosen = walk_choices(t0, plan["texel_scale"], plan["support"], np.ones(len(t0), bool))
        return dict(chosen, row0=np.ceil(chosen["rows_first"]), row1=np.floor(chosen["rows_last"]))
    span = core.perturbed(suspects, choose)
    for name, value in choices.items():
        low, high = span[name]
        unexplained = (value[suspects] != expected[name][suspects]) & ~(
            (value[suspects] >= low) & (value[suspects] <= high))
        assert not unexplained.any(), f"{name}: footprints {suspects[unexplained][:10]}"
    assert walked.mean() > 0.25 and rows.mean() > 0.2
    assert len(suspects) <= BORDERLINE_SHARE * walked.sum(), len(suspects)


def test_cell_and_forward_weights(inputs, got):
    """Weights on the centre's row (eq. 4'): cell_weight at the texel under the centre and at
    the span's first texel (sub-sampled cells included), and the forward differences of
    eq. 16 carried from the span's first texel, against the core's weights of the same
    texels and plan values (reference.cell_weights). Allowances: OSL's exp (EXP), the
    kernel's gradient times the rounding of the texel offsets at the centre's magnitude
    (``margin``); the forward differences compound exp's error once per step and the
    float32 rounding of g ~ 1 once per pair of steps (n^2 EPS; measured about n^2 EPS / 4,
    3 % after 1100 texels of a row, which only budgets far above Production's reach). Points within the margin
    of the kernel's edge, where weights jump, are left out."""
    w = weights_on_shader_plan(inputs, got)
    checked = w["has"] & (w["edge"] == 0)
    for name in ("cell_centre", "cell_edge"):
        _within(name, got[name], w[name], EXP + w["gradient"] * w["margin"], checked)
    # per step, exp's error and the offsets' rounding in the exponent -c^2 r^2 / 2 (r^2
    # moves by at most 3 margins for |x| <= 1.5)
    per_step = EXP + 2 * w["cutoff"] ** 2 * w["margin"]
    for name, steps in (("ahead_centre", w["steps_centre"]), ("ahead_last", w["steps"])):
        _within(name, got[name], w[name], (steps + 1) * per_step + steps**2 * EPS, checked)
    # the span's first texel lies next to the support's edge by construction
    assert checked.sum() > 2000 and (w["has"] & ~checked).sum() < 0.1 * w["has"].sum()


def test_splat_cells(core, got):
    """A splat's level-0 cells (docs/math.md, "Magnification") equal the core's
    (footprint.splat_cells), except within float32 rounding of a cell border."""
    same = _same_plan(core, got) & core.plan["splat"]
    lo, hi = fp.splat_cells(core.t0, core.plan["support"])
    choices = {"i0": lo[:, 0], "j0": lo[:, 1], "i1": hi[:, 0], "j1": hi[:, 1]}
    differs = np.zeros(len(core.t0), bool)
    for name, value in choices.items():
        differs |= same & (got[name] != value)
    suspects = np.flatnonzero(differs)

    def choose(t0, plan):
        lo, hi = fp.splat_cells(t0, plan["support"])
        return {"i0": lo[:, 0], "j0": lo[:, 1], "i1": hi[:, 0], "j1": hi[:, 1]}
    span = core.perturbed(suspects, choose)
    for name in choices:
        low, high = span[name]
        value = got[name][suspects]
        assert np.all((value == choices[name][suspects]) | ((value >= low) & (value <= high))), name
    assert same.sum() > 300 and len(suspects) <= BORDERLINE_SHARE * same.sum()


def test_level_layout_wrapping_and_reconstruction_taps(inputs, got):
    """Exact: level counts, sizes and atlas origins and the atlas size for random texture
    sizes, levels and gutters (osl_atlas.atlas_layout, docs/mip-layout.md); wrapped texel indices
    (wrap.wrap_index); the atlas pair of texels i, i + 1 that one bilinear fetch reads
    (eq. 15), checked against the gutter osl_atlas.build_atlas fills; the first texel of the
    Linear and Cubic taps. Tap weights within the rounding of the position (4 EPS of it)."""
    expected = {name: np.zeros(N * N) for name in
                ("level_count", "layout_w", "layout_h", "origin_x", "origin_y", "atlas_w", "atlas_h")}
    for k, (width, height, level, gutter) in enumerate(inputs["layout"]):
        layout = osl_atlas.atlas_layout(int(width), int(height), int(gutter))
        x, y, w, h = layout.rects[level]
        for name, value in zip(expected, (len(layout.rects), w, h, x, y, layout.width, layout.height)):
            expected[name][k] = value
    for name, value in expected.items():
        assert np.array_equal(got[name], value), name
    index, size, mode = inputs["wrap"].T
    g = constants.ATLAS_GUTTER
    for m, wrap in enumerate(WRAPS):
        sel = mode == m
        wrapped = wrap_index(index[sel], size[sel], wrap)
        assert np.array_equal(got["wrapped"][sel], wrapped), wrap
        following = wrap_index(index[sel] + 1, size[sel], wrap)
        paired = got["paired"][sel] == 1
        assert np.all(paired | ((wrapped == -1) & (following == -1))), wrap
        for k in np.flatnonzero(paired):
            source = atlas.wrap_indices(int(size[sel][k]), g, wrap)  # atlas column -> texel
            p = int(got["pair_p"][sel][k]) + g
            assert 0 <= p and p + 1 < len(source), (wrap, k)
            pair = (source[p + 1], source[p]) if got["reversed"][sel][k] else (source[p], source[p + 1])
            assert pair == (wrapped[k], following[k]), (wrap, int(index[sel][k]), int(size[sel][k]))
    position = inputs["position"].astype(np.float64)
    for kind, taps in (("linear", 2), ("cubic", 4)):
        base, weights = reconstruction.weights(position, kind)
        assert np.array_equal(got[f"{kind}_base"], base), kind
        for a in range(taps):
            _within(f"{kind}_w{a}", got[f"{kind}_w{a}"], weights[:, a],
                    4 * EPS * (np.abs(position) + 1), np.ones(N * N, bool))


def test_kernel_weights_and_the_srgb_curve(inputs, got):
    """kernel_weight at random kernel coordinates for each kernel and weight source against
    the core's kernels and weight maps (the table compiled into the shader is the generated
    EWA_GAUSSIAN_TABLE: weightmap.bake of the default Gaussian), away from the support's
    edge; srgb_encode and srgb_decode against reconstruction's. Allowances: OSL's exp and pow
    (EXP relative), its cos (3 EPS) through the Blackman-Harris polynomial, the bilinear
    texture() reads of the weight maps (16 EPS)."""
    x, y = inputs["point"].astype(np.float64).T
    cutoff = inputs["cutoff"].astype(np.float64)
    r = np.hypot(x, y)
    radial = np.abs(r - 1) > 4 * EPS
    square = (np.abs(np.abs(x) - 1) > 4 * EPS) & (np.abs(np.abs(y) - 1) > 4 * EPS)
    gaussian = np.zeros(N * N)
    for c in np.unique(cutoff):
        gaussian[cutoff == c] = kernels.gaussian(cutoff=c).evaluate(x[cutoff == c], y[cutoff == c])
    slope = np.exp(-0.5) * cutoff  # |dw/dr| of the cut-off Gaussian, at most
    _within("w_gaussian", got["w_gaussian"], gaussian, EXP * gaussian + 8 * EPS * slope, radial)
    table = weightmap.bake(kernels.gaussian(), "1d", constants.DEFAULT_TABLE_SIZE)
    _within("w_table", got["w_table"], table.lookup(x, y), 16 * EPS, radial)
    _within("w_box", got["w_box"], kernels.box().evaluate(x, y), 0.0, square)
    _within("w_blackman_harris", got["w_blackman_harris"], kernels.blackman_harris().evaluate(x, y),
            16 * EPS, square)
    for name, (kernel, layout, size, indexing) in MAPS.items():
        expected = weightmap.bake(kernel, layout, size, indexing).lookup(x, y)
        _within(f"w_{name}", got[f"w_{name}"], expected, 16 * EPS, radial & square)
    value = inputs["srgb"].astype(np.float64)
    for name, curve in (("srgb_encoded", reconstruction.srgb_encode),
                        ("srgb_decoded", reconstruction.srgb_decode)):
        expected = curve(value)
        _within(name, got[name], expected, EXP * np.abs(expected) + 4 * EPS, np.ones(N * N, bool))
    assert radial.mean() > 0.99 and square.mean() > 0.99
