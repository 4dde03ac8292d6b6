# SPDX-License-Identifier: GPL-3.0-or-later
"""Filter presets: small TOML data files naming a set of filter settings.

A preset library must be safe to share, so a preset is only ever *parsed*
(``tomllib``) and validated field by field against ``FIELDS``; nothing in it is
executed, imported or evaluated, and a file that is not plain TOML (Python code,
binary junk) is refused with a message naming the file and the fault. ``FIELDS`` is
the single schema: validation here and the Blender properties (addon/properties.py)
are both built from it.

File format (``format = 2``)::

    format = 2
    name = "Fast"
    description = "..."

    [filter]            # any field below may be left out: it takes its default
    kernel_source = "pixel_filter"   # "pixel_filter" (the scene's) | "gaussian" (sigma, cutoff)
    sample_scale = 0.0  # 0: automatic from the sample count
    sigma = 0.5
    cutoff = 2.5
    fold = "blocks"     # "pairs" | "blocks"
    weight_source = "analytic"   # "analytic" | "table" | "map"

    [weight_map]        # only, and required, when weight_source = "map"
    kernel = "gaussian" # kernel_source "gaussian" only: with "pixel_filter" the map holds
    params = {}         # the scene's filter; sigma_px / cutoff come from [filter]
    layout = "2d"       # "1d" | "2d" | "quarter"
    indexing = "r2"     # 1d only: "r2" | "r"
    size = 256

The kernel, its shader inputs and its weight map are resolved with the scene's pixel
filter and sample count by ``filter_spec.resolve``.

A preset named ``name`` lives in the file ``file_name(name)`` (lower case, spaces as
underscores), so a name finds its file without reading any other file.

Format versions: 2 is written. 1 is read too: format-1 files were written before
``kernel_source`` existed, when the kernel was always the Gaussian pixel model of their
``sigma`` and ``cutoff``, so a format-1 file that does not name a kernel source reads as
``"gaussian"`` (``FORMAT_1_DEFAULTS``); what else it leaves out takes today's default.
A newer format is refused: its fields may mean what this version cannot know.

Where presets are found (``sources``, ``scan``, ``find``): the shipped folder, the
user's folder, then each library folder in its listed order. A name is the preset of
the first folder holding its file; a later file of the same name is listed as
shadowed, never hidden, and one with a shipped name is refused (shipped names cannot
be shadowed). A folder that is missing, unreadable or does not answer in time (a share
that is down) is skipped and named in the scan's faults.
"""

import math
import os
import re
import stat
import tempfile
import threading
import time
import tomllib
from dataclasses import dataclass, replace

from . import constants, kernels

#: Version of the preset file format this module writes; it reads 1 to FORMAT.
FORMAT = 2
#: What a format-1 file meant by leaving a field out (it predates the field).
FORMAT_1_DEFAULTS = {"kernel_source": "gaussian", "path": "osl"}
SUFFIX = ".toml"
#: Larger files are refused unread: presets are a dozen lines.
MAX_FILE_BYTES = 64 * 1024
MAX_NAME_LENGTH = 64
MAX_DESCRIPTION_LENGTH = 1000
#: Largest weight map, texels per axis (as ``weightmap.MAX_SIZE``, which this module
#: cannot import: it pulls in the EXR writer, absent from Blender's Python).
MAX_MAP_SIZE = 8192
#: [filter] fold names -> the shader's fold input.
FOLD_CODES = {"pairs": 1, "blocks": 2}
_NAME_PUNCTUATION = set(" _-.()+")
_TOP_KEYS = ("format", "name", "description", "filter", "weight_map")
_PARAM_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class PresetError(ValueError):
    """A preset file or settings value that cannot be used; the message says which and why."""


@dataclass(frozen=True)
class Field:
    """One filter setting: its type, default, range or choices, and UI text.

    ``kind`` is "float", "int", "enum" (``choices`` = (identifier, label,
    description) triples) or "params" (a table of kernel parameters). Fields named
    ``map_*`` live in a preset's [weight_map] table under the name without the
    prefix; the others in [filter].
    """

    name: str
    kind: str
    default: object
    min: float | None = None
    max: float | None = None
    choices: tuple = ()
    label: str = ""
    description: str = ""

    @property
    def section(self):
        return "weight_map" if self.name.startswith("map_") else "filter"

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
                      "(more: sharper at grazing angles, slower)"),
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
                      "higher is finer and slower"),
    Field("max_anisotropy", "float", constants.DEFAULT_MAX_ANISOTROPY, 1.0, 64.0,
          label="Max Anisotropy",
          description="Longest over shortest footprint axis honoured; beyond it the short "
                      "axis is widened (blur, never alias)"),
    Field("texel_budget", "int", constants.DEFAULT_TEXEL_BUDGET, 4, 1 << 20,
          label="Texel Budget",
          description="Texels one lookup may weight at most; coarser mip levels beyond it"),
    Field("max_subsamples", "int", constants.MAX_SUBSAMPLES, 1, 16, label="Cell Sub-samples",
          description="Sub-samples per axis per texel for kernels finer than a texel"),
    Field("fold", "enum", "pairs" if constants.DEFAULT_FOLD == 1 else "blocks",
          choices=(("pairs", "Pairs (exact)", "Two texels of a row per bilinear fetch: exact"),
                   ("blocks", "2x2 Blocks",
                    "Four texels per bilinear fetch: a third fewer fetches, within 1e-6 NMSE")),
          label="Fetch Folding", description="How many texels one bilinear fetch weights"),
    Field("weight_source", "enum", "analytic",
          choices=(("analytic", "Analytic", "Evaluate the Gaussian per texel"),
                   ("table", "Table in Shader",
                    "The default Gaussian's 1D table compiled into the shader (cut-off 3 only)"),
                   ("map", "Weight Map File", "A kernel baked into a weight-map EXR")),
          label="Weights", description="Where the kernel weights come from"),
    Field("map_kernel", "enum", "gaussian",
          choices=tuple((name, name.replace("_", " ").title(), f"kernels.{name}")
                        for name in SHADER_KERNELS),
          label="Map Kernel", description="Kernel baked into the weight map"),
    Field("map_params", "params", {}, label="Kernel Parameters",
          description="The kernel's own parameters as name = value, comma separated "
                      "(sigma_px and cutoff are Pixel Sigma and Cut-off)"),
    Field("map_layout", "enum", "1d",
          choices=(("1d", "1D", "Radial kernels: one row read at the radius"),
                   ("2d", "2D", "Any kernel: the square [-1, 1]^2"),
                   ("quarter", "Quarter", "Kernels even in both axes: [0, 1]^2")),
          label="Map Layout", description="How the weight map covers the kernel"),
    Field("map_indexing", "enum", "r2",
          choices=(("r2", "r^2", "Read at the squared radius (no square root)"),
                   ("r", "r", "Read at the radius")),
          label="Map Indexing", description="What a 1D map is indexed by"),
    Field("map_size", "int", constants.DEFAULT_TABLE_SIZE, 2, MAX_MAP_SIZE, label="Map Size",
          description="Weight-map texels per axis"),
)
FIELD_BY_NAME = {field.name: field for field in FIELDS}
DEFAULTS = {field.name: field.default for field in FIELDS}


@dataclass(frozen=True)
class Preset:
    """A loaded preset: validated, complete ``settings`` and where they came from
    (``source``: the label of the folder a scan found it in, "" for a file read alone)."""

    name: str
    description: str
    settings: dict
    path: str
    shipped: bool
    source: str = ""
    format: int = FORMAT


# -- settings -------------------------------------------------------------------------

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


# -- names and folders ------------------------------------------------------------------

def check_name(name):
    """The name itself, or PresetError: names become file names, so no paths in them."""
    if not isinstance(name, str):
        raise PresetError(f"a preset name must be text, got {name!r}")
    if "/" in name or "\\" in name or (os.altsep and os.altsep in name):
        raise PresetError(f"preset name {name!r} contains a path separator")
    if not name or name != name.strip():
        raise PresetError(f"preset name {name!r} is empty or has leading or trailing spaces")
    if len(name) > MAX_NAME_LENGTH:
        raise PresetError(f"preset name is {len(name)} characters long; at most {MAX_NAME_LENGTH}")
    bad = [ch for ch in name if not (ch.isalnum() or ch in _NAME_PUNCTUATION)]
    if bad or name.startswith("."):
        raise PresetError(f"preset name {name!r} may hold letters, digits, spaces and "
                          f"_-.()+ only, not starting with '.'")
    return name


def _check_description(description):
    if not isinstance(description, str) or len(description) > MAX_DESCRIPTION_LENGTH:
        raise PresetError(f"description must be text of at most {MAX_DESCRIPTION_LENGTH} "
                          f"characters")
    try:
        description.encode("utf-8")
    except UnicodeEncodeError:
        raise PresetError("description holds characters UTF-8 cannot encode") from None
    return description


def file_name(name):
    """File name of the preset called ``name``."""
    return check_name(name).lower().replace(" ", "_") + SUFFIX


def shipped_folder():
    """``presets/`` inside the package (installed extension) or beside it (repository)."""
    here = os.path.dirname(os.path.dirname(os.path.realpath(__file__)))
    for candidate in (os.path.join(here, "presets"),
                      os.path.join(os.path.dirname(here), "presets")):
        if os.path.isfile(os.path.join(candidate, "production" + SUFFIX)):
            return candidate
    raise PresetError(f"the shipped presets (presets/production{SUFFIX}) are not beside {here}")


def is_shipped(name):
    """True when ``name`` is (the file name of) a shipped preset."""
    return os.path.isfile(os.path.join(shipped_folder(), file_name(name)))


# -- files ------------------------------------------------------------------------------

def load(path):
    """Read and validate one preset file of a folder; PresetError("<path>: <fault>") if
    unusable, also when the file's name is not its preset's ``file_name``."""
    return _load(path, check_file_name=True)


def read(path):
    """``load`` for a file outside the preset folders (one to import): any file name."""
    return _load(path, check_file_name=False)


def _load(path, check_file_name):
    path = os.fspath(path)
    try:
        text = _read_text(path)
        try:
            document = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise PresetError(f"not valid TOML ({error}); a preset is data and is never run")
        preset = _from_document(document, path, check_file_name)
    except PresetError as error:
        raise PresetError(f"{path}: {error}") from None
    return preset


def _read_text(path):
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise PresetError("not a regular file")
        if info.st_size > MAX_FILE_BYTES:
            raise PresetError(f"{info.st_size} bytes; a preset is at most {MAX_FILE_BYTES}")
        with open(path, "rb") as handle:
            data = handle.read(MAX_FILE_BYTES + 1)
    except OSError as error:
        raise PresetError(f"cannot read ({error.strerror or error})") from None
    if len(data) > MAX_FILE_BYTES:
        raise PresetError(f"more than {MAX_FILE_BYTES} bytes")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise PresetError(f"not UTF-8 text (byte 0x{data[error.start]:02x} at offset "
                          f"{error.start})") from None


def _from_document(document, path, check_file_name=True):
    unknown = [key for key in document if key not in _TOP_KEYS]
    if unknown:
        raise PresetError(f"unknown key {unknown[0]!r} (a preset holds format, name, "
                          f"description, [filter] and [weight_map])")
    for key in ("format", "name", "filter"):
        if key not in document:
            raise PresetError(f"missing {key!r}")
    version = document["format"]
    if isinstance(version, bool) or not isinstance(version, int):
        raise PresetError(f"format must be an integer, got {version!r}")
    if version > FORMAT:
        raise PresetError(f"format {version} is newer than this version of EWA Texture Filter "
                          f"reads (formats 1 to {FORMAT}): update the add-on to use it")
    if version < 1:
        raise PresetError(f"format {version} is not a preset format (1 to {FORMAT})")
    name = check_name(document["name"])
    description = _check_description(document.get("description", ""))
    expected = file_name(name)
    if check_file_name and os.path.basename(path) != expected:
        raise PresetError(f"holds the preset {name!r}, whose file name is {expected}")
    settings = dict(FORMAT_1_DEFAULTS) if version == 1 else {}
    for section in ("filter", "weight_map"):
        table = document.get(section)
        if table is None:
            continue
        if not isinstance(table, dict):
            raise PresetError(f"{section} must be a table ([{section}])")
        fields = {field.key: field for field in FIELDS if field.section == section}
        for key, value in table.items():
            if key not in fields:
                raise PresetError(f"unknown key {key!r} in [{section}]")
            settings[fields[key].name] = value
    source = settings.get("weight_source", DEFAULTS["weight_source"])
    if source == "map" and "weight_map" not in document:
        raise PresetError("weight_source 'map' needs a [weight_map] table")
    if source != "map" and "weight_map" in document:
        raise PresetError(f"[weight_map] is given but weight_source is {source!r}, not 'map'")
    if "map_indexing" in settings and settings.get("map_layout", DEFAULTS["map_layout"]) != "1d":
        raise PresetError("weight_map.indexing applies to the 1d layout only")
    if (settings.get("kernel_source", DEFAULTS["kernel_source"]) == "pixel_filter"
            and ("map_kernel" in settings or "map_params" in settings)):
        raise PresetError("weight_map.kernel and .params apply to kernel_source 'gaussian'; with "
                          "'pixel_filter' the map holds the scene's pixel filter")
    settings = validate(settings)
    return Preset(name, description, settings, path, _in_shipped_folder(path), format=version)


def _in_shipped_folder(path):
    try:
        return os.path.samefile(os.path.dirname(os.path.abspath(path)), shipped_folder())
    except (OSError, PresetError):
        return False


# -- folders: where a name is found ------------------------------------------------------

SHIPPED, USER = "Shipped", "User"
#: How long a scan waits for a folder other than the shipped one (a network share).
FOLDER_TIME_LIMIT_S = 2.0


@dataclass(frozen=True)
class Source:
    """A folder presets are found in: ``label`` is "Shipped", "User" or the library's
    name, ``kind`` "shipped", "user" or "library"."""

    label: str
    folder: str
    kind: str
    read_only: bool = False


def check_library_name(name):
    """A library's name, or PresetError: it labels the library's presets everywhere."""
    if not isinstance(name, str) or not name.strip() or name != name.strip():
        raise PresetError(f"a library name must be text without leading or trailing spaces, "
                          f"got {name!r}")
    if len(name) > MAX_NAME_LENGTH or not all(ch.isalnum() or ch in _NAME_PUNCTUATION
                                              for ch in name):
        raise PresetError(f"library name {name!r} may hold at most {MAX_NAME_LENGTH} letters, "
                          f"digits, spaces and _-.()+")
    if name.casefold() in (SHIPPED.casefold(), USER.casefold()):
        raise PresetError(f"library name {name!r} is taken by the {name.title()} presets")
    return name


def sources(user_dir=None, libraries=()):
    """The folders a name is looked up in, in resolution order: shipped, the user's (if
    given), then ``libraries`` (Sources of kind "library") in their order."""
    result = [Source(SHIPPED, shipped_folder(), "shipped", read_only=True)]
    if user_dir is not None:
        result.append(Source(USER, os.fspath(user_dir), "user"))
    labels = set()
    for library in libraries:
        check_library_name(library.label)
        if library.label.casefold() in labels:
            raise PresetError(f"two libraries are named {library.label!r}")
        labels.add(library.label.casefold())
        result.append(library)
    return tuple(result)


@dataclass(frozen=True)
class Found:
    """One preset file of a scan: its preset or its fault ("<path>: <fault>"), and the
    earlier source whose file of the same name wins over it (None: this one wins)."""

    source: Source
    path: str
    preset: Preset | None
    fault: str | None
    shadowed_by: Source | None = None


@dataclass(frozen=True)
class Catalogue:
    """Every preset file of some sources, in resolution order, and the faults met:
    refused files and skipped folders."""

    sources: tuple
    found: tuple
    faults: tuple

    def winners(self):
        """name -> Preset for every usable preset a name resolves to."""
        return {item.preset.name: item.preset for item in self.found
                if item.preset is not None and item.shadowed_by is None}

    def resolve(self, name):
        """The Found that ``name`` resolves to: the first claim on its file name."""
        entry = file_name(name)
        for item in self.found:
            if os.path.basename(item.path) == entry and item.shadowed_by is None:
                return item
        return None

    def preset(self, name):
        """The Preset ``name`` resolves to, or PresetError: its file's fault, or that no
        source holds it (naming the folders looked in and those skipped)."""
        found = self.resolve(name)
        if found is None:
            looked = [f"{source.label} ({source.folder})" for source in self.sources[1:]]
            skipped = [fault for fault in self.faults if fault.endswith("; skipped")]
            raise PresetError(f"no preset named {name!r} (file {file_name(name)})"
                              + (f"; looked in {', '.join(looked)}" if looked else "")
                              + (f"; {'; '.join(skipped)}" if skipped else ""))
        if found.fault is not None:
            raise PresetError(found.fault)
        return found.preset


def scan(folder_sources, time_limit=FOLDER_TIME_LIMIT_S):
    """Load every preset file of ``folder_sources`` (see ``sources``) into a Catalogue.

    Nothing raises: a refused file and a folder that is missing, unreadable or silent
    for ``time_limit`` seconds become faults (a missing user folder is no fault: it
    holds no presets yet). Folders other than the shipped one are read in threads.
    """
    folder_sources = tuple(folder_sources)
    listed = _read_folders([source.folder for source in folder_sources
                            if source.kind != "shipped"], time_limit)
    found, faults, claims, shipped = [], [], {}, set()
    for source in folder_sources:
        if source.kind == "shipped":
            files = _read_folder(source.folder)
        else:
            files = listed[source.folder]
        if isinstance(files, PresetError) or (files is None and source.kind == "library"):
            where = "the user folder" if source.kind == "user" else f"library {source.label!r}"
            fault = files or PresetError("no such folder")
            faults.append(f"{source.folder}: {where}: {fault}; skipped")
            continue
        for entry, path, loaded in files or ():
            if isinstance(loaded, PresetError):
                item = Found(source, path, None, str(loaded), claims.get(entry))
            elif source.kind != "shipped" and entry in shipped:
                item = Found(source, path, None,
                             f"{path}: the name {loaded.name!r} belongs to a shipped preset")
                found.append(item)
                faults.append(item.fault)
                continue
            else:
                item = Found(source, path, replace(loaded, source=source.label), None,
                             claims.get(entry))
            if source.kind == "shipped":
                shipped.add(entry)
            claims.setdefault(entry, source)
            found.append(item)
            if item.fault is not None:
                faults.append(item.fault)
    return Catalogue(folder_sources, tuple(found), tuple(faults))


def _read_folder(folder):
    """[(file name, path, Preset or PresetError)] of the preset files in ``folder``, None
    if there is no such folder, or PresetError if it cannot be listed."""
    if not os.path.isdir(folder):
        return PresetError("not a folder") if os.path.exists(folder) else None
    try:
        entries = sorted(os.listdir(folder))
    except OSError as error:
        return PresetError(f"cannot list ({error.strerror or error})")
    files = []
    for entry in entries:
        if entry.endswith(SUFFIX) and not entry.startswith("."):
            path = os.path.join(folder, entry)
            try:
                files.append((entry, path, load(path)))
            except PresetError as error:
                files.append((entry, path, error))
    return files


#: folder -> thread of a read that outlived its scan's time limit: later scans skip the
#: folder at once until it returns, so a hung share costs one wait.
_pending_reads = {}
_pending_lock = threading.Lock()


def _read_folders(folders, time_limit):
    """folder -> ``_read_folder``'s answer, or PresetError for one that did not answer
    within ``time_limit`` (all folders are read at once, so the wait is one limit)."""
    answers, started = {}, []
    for folder in dict.fromkeys(folders):
        with _pending_lock:
            pending = _pending_reads.get(folder)
        if pending is not None:  # the same words as when it first timed out: reported once
            answers[folder] = PresetError(f"not answering within {time_limit:g} s")
            continue
        box = {}
        thread = threading.Thread(target=_read_into, args=(folder, box), daemon=True,
                                  name=f"EWA presets: {folder}")
        thread.start()
        started.append((folder, thread, box))
    deadline = time.monotonic() + time_limit
    for folder, thread, box in started:
        thread.join(max(0.0, deadline - time.monotonic()))
        with _pending_lock:
            if "answer" in box:
                answers[folder] = box["answer"]
            else:
                _pending_reads[folder] = thread
                answers[folder] = PresetError(f"not answering within {time_limit:g} s")
    return answers


def _read_into(folder, box):
    try:
        answer = _read_folder(folder)
    except Exception as error:  # a thread must hand back every failure
        answer = PresetError(f"cannot read ({error})")
    with _pending_lock:
        box["answer"] = answer
        _pending_reads.pop(folder, None)


def load_all(user_dir=None, errors=None):
    """name -> Preset of every name the shipped and user folders resolve.

    A file or folder that cannot be used raises PresetError, unless ``errors`` is a
    list: then its message is appended and it is skipped (a menu must still open).
    """
    catalogue = scan(sources(user_dir))
    if catalogue.faults and errors is None:
        raise PresetError(catalogue.faults[0])
    if errors is not None:
        errors.extend(catalogue.faults)
    return catalogue.winners()


def find(name, user_dir=None, libraries=(), time_limit=FOLDER_TIME_LIMIT_S):
    """The preset called ``name``: the first of the shipped, user and library folders
    holding its file. A refused file raises its fault: it never falls through to a
    later folder's preset of the same name."""
    return find_in(sources(user_dir, libraries), name, time_limit)


def find_in(folder_sources, name, time_limit=FOLDER_TIME_LIMIT_S):
    """``find`` among ``folder_sources`` (``sources``' answer)."""
    return scan(folder_sources, time_limit).preset(name)


# -- writing ------------------------------------------------------------------------------

def save(settings, name, folder, description=""):
    """Write ``settings`` as the user preset ``name`` in ``folder``, atomically; returns the path."""
    if is_shipped(name):
        raise PresetError(f"{name!r} is a shipped preset; save under another name")
    return write(settings, name, os.path.join(os.fspath(folder), file_name(name)), description)


def write(settings, name, path, description=""):
    """Write ``settings`` as preset ``name`` to the file ``path`` (through a temporary
    file and a rename: never half-written); returns the path.

    The text is parsed back and compared before it replaces anything, so a file this
    writes always loads to the same settings.
    """
    _check_description(description)
    settings = validate(settings)
    path = os.fspath(path)
    text = _to_toml(settings, name, description)
    if _from_document(tomllib.loads(text), path, check_file_name=False).settings != settings:
        raise PresetError(f"{path}: the settings do not read back as written")
    return write_text(path, text)


def write_text(path, text):
    """Replace ``path`` by ``text`` through a temporary file in its folder and a rename."""
    folder = os.path.dirname(os.path.abspath(path))
    try:
        os.makedirs(folder, exist_ok=True)
        handle = tempfile.NamedTemporaryFile("w", encoding="utf-8", dir=folder, prefix=".",
                                             suffix=".tmp", delete=False)
        try:
            with handle:
                handle.write(text)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(handle.name, path)
        except BaseException:
            os.unlink(handle.name)
            raise
    except OSError as error:
        raise PresetError(f"{path}: cannot write ({error.strerror or error})") from None
    return path


def remove(name, folder):
    """Delete the user preset ``name`` from ``folder``; shipped presets stay."""
    if is_shipped(name):
        raise PresetError(f"{name!r} is a shipped preset and cannot be removed")
    path = os.path.join(os.fspath(folder), file_name(name))
    if not os.path.isfile(path):
        raise PresetError(f"{path}: no such user preset")
    try:
        os.remove(path)
    except OSError as error:
        raise PresetError(f"{path}: cannot remove ({error.strerror or error})") from None


def _to_toml(settings, name, description):
    """The preset file's text: flat tables, written here (tomllib only reads)."""
    lines = ["# EWA Texture Filter preset: data only, read as TOML and never run.",
             f"format = {FORMAT}", f"name = {toml_value(check_name(name))}",
             f"description = {toml_value(description)}", "", "[filter]"]
    lines += [f"{field.key} = {toml_value(settings[field.name])}"
              for field in FIELDS if field.section == "filter"]
    if settings["weight_source"] == "map":
        lines += ["", "[weight_map]"]
        lines += [f"{field.key} = {toml_value(settings[field.name])}" for field in FIELDS
                  if field.section == "weight_map"
                  and (field.name != "map_indexing" or settings["map_layout"] == "1d")
                  and (field.name not in ("map_kernel", "map_params")
                       or settings["kernel_source"] == "gaussian")]
    return "\n".join(lines) + "\n"


def toml_value(value):
    if isinstance(value, str):
        escaped = []
        for ch in value:
            if ch in '"\\':
                escaped.append("\\" + ch)
            elif ord(ch) < 0x20 or ord(ch) == 0x7F:
                escaped.append(f"\\u{ord(ch):04x}")
            else:
                escaped.append(ch)
        return '"' + "".join(escaped) + '"'
    if isinstance(value, dict):
        return "{" + ", ".join(f"{key} = {toml_value(item)}" for key, item in value.items()) + "}"
    if isinstance(value, float):
        return repr(value)
    return str(value)
