# SPDX-License-Identifier: GPL-3.0-or-later
"""What a preset is: its fields, their defaults, bounds and choices, the combinations the
shader can honour, and the kernel parameters derived from other fields.

Settings are a flat {field name: value} mapping everywhere in Python; ``FIELDS`` is the
single schema: validation here, the preset file's tables (``preset_files``) and the
Blender properties (addon/properties.py) are all built from it. Nothing here touches a
file or a folder; the kernel, its shader inputs and its weight map are resolved with the
scene's pixel filter and sample count by ``filter_spec.resolve``.

Each field's ``section`` is the table of a preset file (format 3) that holds it, chosen
by which of the two paths reads it (``path``):

- ``[filter]``, both paths: ``path`` picks one of them; ``kernel_source``, ``sigma`` and
  ``cutoff`` make the kernel (``filter_spec.resolve``), which the OSL script weighs
  texels with and the node path's probes sample (``node_filter.probes``), so they are
  not the script's alone; ``sample_scale`` shrinks that kernel per sample on both;
  ``max_anisotropy`` clamps the footprint in the script and in the node graph.
- ``[nodes]``, the node path only: ``node_probes`` (``node_path.probe_count``),
  ``texture_pass`` (whether renders of more than one sample take the converted colour
  textures from the exact one-sample texture pass: ``addon/texture_pass``) and
  ``texture_pass_max_samples`` (the most samples it runs at).
- ``[osl]``, the OSL script only: ``min_minor_sigma`` (its mip level), ``texel_budget``,
  ``max_subsamples``, ``fold`` and ``weight_source`` are shader inputs the node graph never
  reads; the bake makes a weight map for the script only.
- ``[weight_map]``, the script's weight map (``map_*`` fields, keyed without the prefix),
  read with ``weight_source = "map"`` only. With ``kernel_source = "gaussian"`` its
  ``kernel`` and ``params`` name the kernel itself, which both paths then follow.
"""

import math
import re
from dataclasses import dataclass

from . import constants, kernels

#: Largest weight map, texels per axis (as ``weightmap.MAX_SIZE``, which this module
#: cannot import: it pulls in the EXR writer, absent from Blender's Python).
MAX_MAP_SIZE = 8192
#: Fold names -> the shader's fold input.
FOLD_CODES = {"pairs": 1, "blocks": 2}
#: A preset file's tables of settings (format 3), in the order they are written.
SECTIONS = ("filter", "nodes", "osl", "weight_map")
_PARAM_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class PresetError(ValueError):
    """A preset file or settings value that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class Field:
    """One filter setting: its type, default, range or choices, UI text and file table.

    ``kind`` is "float", "int", "enum" (``choices`` = (identifier, label,
    description) triples) or "params" (a table of kernel parameters). ``section`` is one
    of ``SECTIONS`` (the module's docstring says why each field sits where it does);
    fields of [weight_map] are named ``map_*`` and keyed there without the prefix.
    """

    name: str
    kind: str
    default: object
    min: float | None = None
    max: float | None = None
    choices: tuple = ()
    label: str = ""
    description: str = ""
    section: str = "filter"

    @property
    def key(self):
        """The field's key inside its preset table."""
        return self.name[len("map_"):] if self.section == "weight_map" else self.name

    def identifiers(self):
        return tuple(choice[0] for choice in self.choices)


#: Kernels a weight map may hold: every one (the shader walks the disc that holds the
#: kernel's support, the square's for kernels that fill it).
SHADER_KERNELS = tuple(kernels.KERNELS)
#: Kernel parameters that are [filter] fields, not [weight_map] params: one pixel
#: model, one place to set it.
DERIVED_PARAMS = {"gaussian": {"sigma_px": "sigma", "cutoff": "cutoff"},
                  "paper": {"sigma_px": "sigma"},
                  "elliptical_gaussian": {"cutoff": "cutoff"}}

FIELDS = (
    Field("path", "enum", "nodes",
          choices=(("nodes", "Node Path",
                    "Built from Cycles' own nodes: runs on every Cycles device (CPU and GPUs) "
                    "with OSL off; Gaussian levels and probes along the footprint"),
                   ("osl", "OSL Script",
                    "The exact texel walk in an OSL script: Cycles on the CPU (or OptiX) with "
                    "Open Shading Language on")),
          label="Path", description="How the filter runs: Cycles' own nodes, or the exact OSL script"),
    Field("node_probes", "int", 20, 1, 64, label="Probes",
          description="Node path: probes along the footprint's major axis at 1 sample per pixel "
                      "(more: sharper at grazing angles, slower)", section="nodes"),
    Field("texture_pass", "enum", "auto",
          choices=(("auto", "Auto",
                    "Renders of more than one sample also render the converted colour "
                    "textures exactly at one sample and take them from there, where the "
                    "scene allows it"),
                   ("off", "Off", "Renders of more than one sample read Blender's own")),
          label="Texture Pass",
          description="Node path: bring the exact one-sample colour textures into renders "
                      "of more samples (a second, one-sample view layer and the compositor)",
          section="nodes"),
    Field("texture_pass_max_samples", "int", 64, 2, 1 << 24, label="Pass Up To",
          description="Node path: the most samples a render takes the texture pass at; "
                      "beyond, Blender's own samples are finer than the pass's exact colour "
                      "(docs/user-renders-denoised.md)", section="nodes"),
    Field("kernel_source", "enum", "pixel_filter",
          choices=(("pixel_filter", "Scene's Pixel Filter",
                    "The render's own pixel filter (Blackman-Harris, Gaussian or Box, and its "
                    "width): one sample per pixel is then the pixel's exact integral"),
                   ("gaussian", "Gaussian Pixel Model",
                    "The 2017 paper's Gaussian pixel of Pixel Sigma, cut off at Cut-off "
                    "sigmas, whatever the scene's filter")),
          label="Kernel", description="Which kernel weights the texels under a pixel"),
    Field("sample_scale", "float", 0.0, 0.0, 1.0, label="Sample Scale",
          description="Each sample's kernel relative to the pixel's: 0 = automatic from the "
                      "sample count (1 at one sample per pixel, smaller as samples rise)"),
    Field("sigma", "float", constants.DEFAULT_SIGMA_PX, 0.01, 8.0, label="Pixel Sigma",
          description="Sigma of the Gaussian pixel model in screen pixels (Cycles' Gaussian "
                      "filter width / 4)"),
    Field("cutoff", "float", constants.DEFAULT_CUTOFF_SIGMAS, 1.0, 8.0, label="Cut-off",
          description="Kernel support radius in sigmas: longer is closer to the whole "
                      "Gaussian and weights more texels"),
    Field("min_minor_sigma", "float", constants.DEFAULT_MIN_MINOR_SIGMA_TEXELS, 0.25, 4.0,
          label="Quality",
          description="Texels the kernel's minor sigma spans on the chosen mip level: "
                      "higher is finer and slower", section="osl"),
    Field("max_anisotropy", "float", constants.DEFAULT_MAX_ANISOTROPY, 1.0, 64.0,
          label="Max Anisotropy",
          description="Longest over shortest footprint axis honoured; beyond it the short "
                      "axis is widened (blur, never alias)"),
    Field("texel_budget", "int", constants.DEFAULT_TEXEL_BUDGET, 4, 1 << 20,
          label="Texel Budget",
          description="Texels one lookup may weight at most; coarser mip levels beyond it",
          section="osl"),
    Field("max_subsamples", "int", constants.MAX_SUBSAMPLES, 1, 16, label="Cell Sub-samples",
          description="Sub-samples per axis per texel for kernels finer than a texel",
          section="osl"),
    Field("fold", "enum", "pairs" if constants.DEFAULT_FOLD == 1 else "blocks",
          choices=(("pairs", "Pairs (exact)", "Two texels of a row per bilinear fetch: exact"),
                   ("blocks", "2x2 Blocks",
                    "Four texels per bilinear fetch: a third fewer fetches, within 1e-6 NMSE")),
          label="Fetch Folding", description="How many texels one bilinear fetch weights",
          section="osl"),
    Field("weight_source", "enum", "analytic",
          choices=(("analytic", "Analytic", "Evaluate the Gaussian per texel"),
                   ("table", "Table in Shader",
                    "The default Gaussian's 1D table compiled into the shader (cut-off 3 only)"),
                   ("map", "Weight Map File", "A kernel baked into a weight-map EXR")),
          label="Weights", description="Where the kernel weights come from", section="osl"),
    Field("map_kernel", "enum", "gaussian",
          choices=tuple((name, name.replace("_", " ").title(), f"kernels.{name}")
                        for name in SHADER_KERNELS),
          label="Map Kernel", description="Kernel baked into the weight map", section="weight_map"),
    Field("map_params", "params", {}, label="Kernel Parameters",
          description="The kernel's own parameters as name = value, comma separated "
                      "(sigma_px and cutoff are Pixel Sigma and Cut-off)", section="weight_map"),
    Field("map_layout", "enum", "1d",
          choices=(("1d", "1D", "Radial kernels: one row read at the radius"),
                   ("2d", "2D", "Any kernel: the square [-1, 1]^2"),
                   ("quarter", "Quarter", "Kernels even in both axes: [0, 1]^2")),
          label="Map Layout", description="How the weight map covers the kernel",
          section="weight_map"),
    Field("map_indexing", "enum", "r2",
          choices=(("r2", "r^2", "Read at the squared radius (no square root)"),
                   ("r", "r", "Read at the radius")),
          label="Map Indexing", description="What a 1D map is indexed by", section="weight_map"),
    Field("map_size", "int", constants.DEFAULT_TABLE_SIZE, 2, MAX_MAP_SIZE, label="Map Size",
          description="Weight-map texels per axis", section="weight_map"),
)
FIELD_BY_NAME = {field.name: field for field in FIELDS}
DEFAULTS = {field.name: field.default for field in FIELDS}


def validate(settings):
    """Complete, typed settings (missing fields take their defaults), or PresetError.

    Refuses unknown fields, wrong types, values out of range and combinations the
    shader cannot honour.
    """
    if not isinstance(settings, dict):
        raise PresetError(f"settings must be a table, got {type(settings).__name__}")
    unknown = sorted(set(settings) - set(FIELD_BY_NAME))
    if unknown:
        raise PresetError(f"unknown setting {unknown[0]!r}")
    result = {name: _check_value(FIELD_BY_NAME[name], settings.get(name, default))
              for name, default in DEFAULTS.items()}
    if result["weight_source"] == "table" and result["cutoff"] != constants.DEFAULT_CUTOFF_SIGMAS:
        raise PresetError(f"weight_source 'table' is the Gaussian cut off at "
                          f"{constants.DEFAULT_CUTOFF_SIGMAS:g} sigmas compiled into the shader; "
                          f"cutoff {result['cutoff']:g} needs 'analytic' or 'map'")
    if result["kernel_source"] == "pixel_filter":
        # the scene's filter is the kernel: a map holds it, not [weight_map]'s kernel
        result.update(map_kernel=DEFAULTS["map_kernel"], map_params=DEFAULTS["map_params"])
    elif result["weight_source"] == "map":
        map_kernel(result)
    return result


def _check_value(field, value):
    where = f"{field.section}.{field.key}" if field.section == "weight_map" else field.name
    if field.kind == "params":
        return _check_params(where, value)
    if field.kind == "enum":
        if not isinstance(value, str) or value not in field.identifiers():
            choices = ", ".join(map(repr, field.identifiers()))
            raise PresetError(f"{where} must be one of {choices}, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise PresetError(f"{where} must be a{'n integer' if field.kind == 'int' else ' number'}, "
                          f"got {type(value).__name__} {value!r}")
    if field.kind == "int" and not isinstance(value, int):
        raise PresetError(f"{where} must be an integer, got {value!r}")
    if not math.isfinite(value):
        raise PresetError(f"{where} must be finite, got {value!r}")
    if not field.min <= value <= field.max:
        raise PresetError(f"{where} = {value!r} is out of range {field.min!r} .. {field.max!r}")
    return int(value) if field.kind == "int" else float(value)


def _check_params(where, params):
    if not isinstance(params, dict):
        raise PresetError(f"{where} must be a table of name = number, got {params!r}")
    checked = {}
    for name, value in params.items():
        if not (isinstance(name, str) and _PARAM_NAME.match(name)):
            raise PresetError(f"{where}: {name!r} is not a parameter name")
        if (isinstance(value, bool) or not isinstance(value, (int, float))
                or not math.isfinite(value)):
            raise PresetError(f"{where}.{name} must be a finite number, got {value!r}")
        checked[name] = value
    return checked


def map_kernel(settings):
    """The kernel a weight map of the Gaussian pixel model's settings holds (``kernel_source``
    "gaussian"; with "pixel_filter" the map holds the scene's filter, see filter_spec)."""
    name, layout = settings["map_kernel"], settings["map_layout"]
    result = kernels.make(name, **_full_params(settings))
    if not result.symmetry.allows(layout):
        raise PresetError(f"weight_map.layout {layout!r} cannot hold the {result.symmetry.value} "
                          f"kernel {name!r}")
    return result


def _full_params(settings):
    """[weight_map] params plus the ones [filter] sets; checks them by building the kernel."""
    name, params = settings["map_kernel"], settings["map_params"]
    derived = DERIVED_PARAMS.get(name, {})
    for param, source in derived.items():
        if param in params:
            raise PresetError(f"weight_map.params.{param} is set by [filter] {source}; "
                              f"remove it from params")
    full = dict(params, **{param: settings[source] for param, source in derived.items()})
    try:
        kernels.make(name, **full)
    except ValueError as error:
        raise PresetError(f"weight_map: {error}") from None
    return full


def format_params(params):
    """Kernel parameters as the one-line text the Blender property holds."""
    return ", ".join(f"{name} = {value!r}" for name, value in params.items())


def parse_params(text):
    """Inverse of ``format_params``; numbers only, read with int()/float(), never evaluated."""
    params = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        name, equals, value = (part.strip() for part in item.partition("="))
        if not equals or not _PARAM_NAME.match(name):
            raise PresetError(f"kernel parameters: {item!r} is not name = number")
        try:
            params[name] = int(value) if re.fullmatch(r"[+-]?\d+", value) else float(value)
        except ValueError:
            raise PresetError(f"kernel parameters: {value!r} is not a number") from None
    return _check_params("kernel parameters", params)
