# SPDX-License-Identifier: GPL-3.0-or-later
"""One preset file: reading it (TOML through ``tomllib``, never run) and writing it.

A preset library must be safe to share, so a preset is only ever *parsed* and validated
field by field against ``preset_schema.FIELDS``; nothing in it is executed, imported or
evaluated, and a file that is not plain TOML (Python code, binary junk) is refused with a
message naming the file and the fault.

File format (``format = 3``): each field in the table of the path that reads it
(``preset_schema``'s docstring says which and why)::

    format = 3
    name = "Fast"
    description = "..."

    [filter]            # both paths; any field of any table may be left out: it takes its default
    path = "nodes"      # "nodes" | "osl"
    kernel_source = "pixel_filter"   # "pixel_filter" (the scene's) | "gaussian" (sigma, cutoff)
    sample_scale = 0.0  # 0: automatic from the sample count
    sigma = 0.5
    cutoff = 2.5
    max_anisotropy = 16.0

    [nodes]             # the node path only
    node_probes = 12

    [osl]               # the OSL script only
    min_minor_sigma = 0.5
    texel_budget = 1024
    max_subsamples = 8
    fold = "blocks"     # "pairs" | "blocks"
    weight_source = "analytic"   # "analytic" | "table" | "map"

    [weight_map]        # only, and required, when weight_source = "map"
    kernel = "gaussian" # kernel_source "gaussian" only: with "pixel_filter" the map holds
    params = {}         # the scene's filter; sigma_px / cutoff come from [filter]
    layout = "2d"       # "1d" | "2d" | "quarter"
    indexing = "r2"     # 1d only: "r2" | "r"
    size = 256

A field in another table than its own is refused, naming the table it belongs in.

A preset named ``name`` lives in the file ``file_name(name)`` (lower case, spaces as
underscores), so a name finds its file without reading any other file.

Format versions: 3 is written; 1 and 2 are read as they always were. Both hold every
field but the weight map's under [filter] (and need that table). Format-1 files were
written before ``kernel_source`` existed, when the kernel was always the Gaussian pixel
model of their ``sigma`` and ``cutoff``, so a format-1 file that does not name a kernel
source reads as ``"gaussian"`` (``FORMAT_1_DEFAULTS``); what else it leaves out takes
today's default. A newer format is refused: its fields may mean what this version
cannot know.
"""

import os
import stat
import tempfile
import tomllib
from dataclasses import dataclass

from .preset_schema import DEFAULTS, FIELDS, SECTIONS, PresetError, validate

#: Version of the preset file format this module writes; it reads 1 to FORMAT.
FORMAT = 3
#: The first format whose fields sit in their path's table (``SECTIONS``), not all in [filter].
SECTIONED_FORMAT = 3
#: What a format-1 file meant by leaving a field out (it predates the field).
FORMAT_1_DEFAULTS = {"kernel_source": "gaussian", "path": "osl"}
SUFFIX = ".toml"
#: Larger files are refused unread: presets are a dozen lines.
MAX_FILE_BYTES = 64 * 1024
MAX_NAME_LENGTH = 64
MAX_DESCRIPTION_LENGTH = 1000
#: What a preset's or a library's name may hold besides letters and digits.
NAME_PUNCTUATION = frozenset(" _-.()+")


@dataclass(frozen=True)
class Preset:
    """A loaded preset: validated, complete ``settings`` and where they came from
    (``source``: the label of the folder a scan found it in, "" for a file read alone;
    ``shipped``: that folder is the shipped one)."""

    name: str
    description: str
    settings: dict
    path: str
    shipped: bool = False
    source: str = ""
    format: int = FORMAT


# -- names -------------------------------------------------------------------------------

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
    bad = [ch for ch in name if not (ch.isalnum() or ch in NAME_PUNCTUATION)]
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


# -- reading -------------------------------------------------------------------------------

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


def _tables(version):
    """Table name -> {key: Field} of a preset file of format ``version``: from
    ``SECTIONED_FORMAT`` on, each field's own section; before it, all but the weight map's
    under [filter]."""
    result = {section: {} for section in
              (SECTIONS if version >= SECTIONED_FORMAT else ("filter", "weight_map"))}
    for field in FIELDS:
        result[field.section if field.section in result else "filter"][field.key] = field
    return result


def _check_version(document):
    if "format" not in document:
        raise PresetError("missing 'format'")
    version = document["format"]
    if isinstance(version, bool) or not isinstance(version, int):
        raise PresetError(f"format must be an integer, got {version!r}")
    if version > FORMAT:
        raise PresetError(f"format {version} is newer than this version of EWA Texture Filter "
                          f"reads (formats 1 to {FORMAT}): update the add-on to use it")
    if version < 1:
        raise PresetError(f"format {version} is not a preset format (1 to {FORMAT})")
    return version


def _from_document(document, path, check_file_name=True):
    version = _check_version(document)
    known = _tables(version)
    unknown = [key for key in document if key not in ("format", "name", "description", *known)]
    if unknown:
        listed = [f"[{table}]" for table in known]
        raise PresetError(f"unknown key {unknown[0]!r} (a preset holds format, name, "
                          f"description, {', '.join(listed[:-1])} and {listed[-1]})")
    for key in ("name", "filter") if version < SECTIONED_FORMAT else ("name",):
        if key not in document:
            raise PresetError(f"missing {key!r}")
    name = check_name(document["name"])
    description = _check_description(document.get("description", ""))
    expected = file_name(name)
    if check_file_name and os.path.basename(path) != expected:
        raise PresetError(f"holds the preset {name!r}, whose file name is {expected}")
    settings = dict(FORMAT_1_DEFAULTS) if version == 1 else {}
    for table, fields in known.items():
        values = document.get(table)
        if values is None:
            continue
        if not isinstance(values, dict):
            raise PresetError(f"{table} must be a table ([{table}])")
        for key, value in values.items():
            if key not in fields:
                raise PresetError(_misplaced(key, table, known))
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
    return Preset(name, description, settings, path, format=version)


def _misplaced(key, table, known):
    """Why ``key`` may not stand in [``table``]: it belongs in another table, or nowhere."""
    owners = [other for other, fields in known.items() if key in fields]
    if owners:
        return f"{key!r} belongs in [{owners[0]}], not [{table}]"
    return f"unknown key {key!r} in [{table}]"


# -- writing -------------------------------------------------------------------------------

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


def _to_toml(settings, name, description):
    """The text of a preset file (format ``FORMAT``) of validated ``settings``: one flat
    table per section, written here (tomllib only reads). [weight_map] only when the
    weights come from a map, and in it only the keys its layout and kernel source use."""
    lines = ["# EWA Texture Filter preset: data only, read as TOML and never run.",
             f"format = {FORMAT}", f"name = {toml_value(check_name(name))}",
             f"description = {toml_value(description)}"]
    for section in SECTIONS:
        if section == "weight_map" and settings["weight_source"] != "map":
            continue
        lines += ["", f"[{section}]"]
        lines += [f"{field.key} = {toml_value(settings[field.name])}" for field in FIELDS
                  if field.section == section
                  and (field.name != "map_indexing" or settings["map_layout"] == "1d")
                  and (field.name not in ("map_kernel", "map_params")
                       or settings["kernel_source"] == "gaussian")]
    return "\n".join(lines) + "\n"


def toml_value(value):
    """A TOML literal of a string, number or flat table of them."""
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
