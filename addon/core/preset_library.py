# SPDX-License-Identifier: GPL-3.0-or-later
"""Preset folders as a user and a studio manage them: the list of library folders,
saving and removing user presets, importing and exporting preset files, checking a whole
folder, and what every name resolves to as plain data.

Pure Python, no bpy: the add-on (menu, preferences, ``api``) and the ``presets`` command
line read the same files, so they agree on every preset and its source. Where presets
are looked up, and in which order, is ``preset_discovery``; one file's format is
``preset_files``.

The library list is a TOML data file, ``libraries.toml``, beside the user presets in
Blender's user config folder (``<config>/ewa_texture_filter/``); the add-on's preferences
edit it, the command line reads it without Blender::

    format = 1
    [[library]]
    name = "Studio"
    folder = "/mnt/share/ewa_presets"
    read_only = true      # never import into it, whatever the file system allows
"""

import os
import re
import sys
import tomllib

from . import preset_discovery, preset_files
from .preset_schema import PresetError

#: Inside Blender's user config folder: the user presets and the library list.
CONFIG_SUBFOLDER = "ewa_texture_filter"
USER_PRESETS = "presets"
LIBRARIES_FILE = "libraries.toml"
LIBRARIES_FORMAT = 1
#: ``presets check`` is for a studio's CI: a slow share may take its time.
CHECK_TIME_LIMIT_S = 30.0
_LIBRARY_KEYS = ("name", "folder", "read_only")


def user_folder(config_folder):
    """The user presets of Blender's user config folder ``config_folder``."""
    return os.path.join(config_folder, CONFIG_SUBFOLDER, USER_PRESETS)


def libraries_file(config_folder):
    return os.path.join(config_folder, CONFIG_SUBFOLDER, LIBRARIES_FILE)


def blender_config_folder(environ=None, platform=None):
    """Blender's user config folder found as Blender finds it, without Blender: the
    BLENDER_USER_CONFIG or BLENDER_USER_RESOURCES variables, else the platform's folder of
    the newest Blender version that holds EWA data (else the newest); None if none.

    Blender itself knows its version; a command line without it can only take the newest.
    """
    environ = os.environ if environ is None else environ
    platform = sys.platform if platform is None else platform
    if environ.get("BLENDER_USER_CONFIG"):
        return environ["BLENDER_USER_CONFIG"]
    if environ.get("BLENDER_USER_RESOURCES"):
        return os.path.join(environ["BLENDER_USER_RESOURCES"], "config")
    home = environ.get("HOME") or os.path.expanduser("~")
    if platform == "win32":
        base = os.path.join(environ.get("APPDATA", ""), "Blender Foundation", "Blender")
    elif platform == "darwin":
        base = os.path.join(home, "Library", "Application Support", "Blender")
    else:
        base = os.path.join(environ.get("XDG_CONFIG_HOME") or os.path.join(home, ".config"),
                            "blender")
    try:
        versions = [name for name in os.listdir(base) if re.fullmatch(r"\d+\.\d+", name)]
    except OSError:
        return None
    versions.sort(key=lambda name: tuple(map(int, name.split("."))), reverse=True)
    folders = [os.path.join(base, version, "config") for version in versions]
    with_ours = [folder for folder in folders
                 if os.path.isdir(os.path.join(folder, CONFIG_SUBFOLDER))]
    return (with_ours or folders or [None])[0]


# -- the library list ----------------------------------------------------------------------

def read_libraries(path):
    """The libraries listed in ``path`` as ``preset_discovery.Source``s; () if there is no
    such file; PresetError("<path>: <fault>") for one that is not a valid list."""
    path = os.fspath(path)
    if not os.path.exists(path):
        return ()
    try:
        with open(path, "rb") as handle:
            data = handle.read(preset_files.MAX_FILE_BYTES + 1)
        if len(data) > preset_files.MAX_FILE_BYTES:
            raise PresetError(f"more than {preset_files.MAX_FILE_BYTES} bytes")
        document = tomllib.loads(data.decode("utf-8-sig"))
        return _libraries_from(document)
    except OSError as error:
        raise PresetError(f"{path}: cannot read ({error.strerror or error})") from None
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as error:
        raise PresetError(f"{path}: not a TOML library list ({error})") from None
    except PresetError as error:
        raise PresetError(f"{path}: {error}") from None


def _libraries_from(document):
    unknown = sorted(set(document) - {"format", "library"})
    if unknown:
        raise PresetError(f"unknown key {unknown[0]!r} (a library list holds format and "
                          f"[[library]] tables)")
    version = document.get("format")
    if version != LIBRARIES_FORMAT or isinstance(version, bool):
        raise PresetError(f"format must be {LIBRARIES_FORMAT}, got {version!r}")
    tables = document.get("library", [])
    if not isinstance(tables, list) or not all(isinstance(table, dict) for table in tables):
        raise PresetError("library must be a list of [[library]] tables")
    libraries = []
    for number, table in enumerate(tables, 1):
        try:
            libraries.append(_library_from(table))
        except PresetError as error:
            raise PresetError(f"library {number}: {error}") from None
    preset_discovery.sources(None, libraries)  # unique names
    return tuple(libraries)


def _library_from(table):
    unknown = sorted(set(table) - set(_LIBRARY_KEYS))
    if unknown:
        raise PresetError(f"unknown key {unknown[0]!r} (name, folder, read_only)")
    name = preset_discovery.check_library_name(table.get("name"))
    folder = table.get("folder")
    if not isinstance(folder, str) or not folder.strip():
        raise PresetError(f"{name}: folder must be a path, got {folder!r}")
    read_only = table.get("read_only", False)
    if not isinstance(read_only, bool):
        raise PresetError(f"{name}: read_only must be true or false, got {read_only!r}")
    return preset_discovery.Source(name, os.path.expanduser(folder), "library", read_only)


def write_libraries(path, libraries):
    """Write the list (``preset_discovery.Source``s of kind "library") to ``path``,
    atomically."""
    preset_discovery.sources(None, libraries)
    lines = ["# EWA Texture Filter preset libraries: data only, read as TOML and never run.",
             f"format = {LIBRARIES_FORMAT}"]
    for library in libraries:
        lines += ["", "[[library]]", f"name = {preset_files.toml_value(library.label)}",
                  f"folder = {preset_files.toml_value(library.folder)}",
                  f"read_only = {'true' if library.read_only else 'false'}"]
    text = "\n".join(lines) + "\n"
    if _libraries_from(tomllib.loads(text)) != tuple(libraries):
        raise PresetError(f"{path}: the library list does not read back as written")
    preset_files.write_text(path, text)
    return path


def add_library(path, name, folder, read_only=False):
    """Append a library to the list in ``path``; returns the new list."""
    folder = os.path.expanduser(folder.strip()) if isinstance(folder, str) else folder
    if not folder:
        raise PresetError(f"library {name!r}: no folder given")
    libraries = read_libraries(path)
    libraries += (preset_discovery.Source(preset_discovery.check_library_name(name),
                                          os.path.abspath(folder), "library", read_only),)
    write_libraries(path, libraries)
    return libraries


def remove_library(path, name):
    """Take the library ``name`` off the list in ``path`` (its folder is left alone)."""
    libraries = read_libraries(path)
    kept = tuple(library for library in libraries if library.label != name)
    if kept == libraries:
        raise PresetError(f"{path}: no library named {name!r}")
    write_libraries(path, kept)
    return kept


def configured_sources(config_folder, extra_libraries=()):
    """(sources, faults): shipped, the user folder of ``config_folder`` and its libraries
    (then ``extra_libraries``), in resolution order. A library list that cannot be read
    is a fault, not a failure: the shipped and user presets stay usable."""
    faults, libraries, user = [], (), None
    if config_folder is not None:
        user = user_folder(config_folder)
        try:
            libraries = read_libraries(libraries_file(config_folder))
        except PresetError as error:
            faults.append(f"{error}; its libraries are skipped")
    return preset_discovery.sources(user, tuple(libraries) + tuple(extra_libraries)), faults


# -- user presets -----------------------------------------------------------------------------

def save(settings, name, folder, description=""):
    """Write ``settings`` as the user preset ``name`` in ``folder``, atomically; returns
    the path."""
    if preset_discovery.is_shipped(name):
        raise PresetError(f"{name!r} is a shipped preset; save under another name")
    return preset_files.write(settings, name,
                              os.path.join(os.fspath(folder), preset_files.file_name(name)),
                              description)


def remove(name, folder):
    """Delete the user preset ``name`` from ``folder``; shipped presets stay."""
    if preset_discovery.is_shipped(name):
        raise PresetError(f"{name!r} is a shipped preset and cannot be removed")
    path = os.path.join(os.fspath(folder), preset_files.file_name(name))
    if not os.path.isfile(path):
        raise PresetError(f"{path}: no such user preset")
    try:
        os.remove(path)
    except OSError as error:
        raise PresetError(f"{path}: cannot remove ({error.strerror or error})") from None


# -- import, export, check -------------------------------------------------------------------

def writable(source):
    """None if presets may be imported into ``source``, else why not."""
    if source.kind == "shipped":
        return "the shipped presets are part of the add-on"
    if source.read_only:
        return f"library {source.label!r} is listed as read-only"
    if source.kind == "library" and not os.path.isdir(source.folder):
        return f"{source.folder}: library {source.label!r}: no such folder"
    if os.path.isdir(source.folder) and not os.access(source.folder, os.W_OK):
        return f"{source.folder}: not writable"
    return None


def import_preset(path, destination, replace=False):
    """Copy the preset file ``path`` into ``destination`` (the user Source or a writable
    library), under its name's file name; returns the written path.

    The file is validated as every preset is (read as data, never run); a bad one is
    refused with "<file>: <fault>" and nothing is written. Its file name may be any
    (a mailed file gets renamed); a format-1 file is written in today's format.
    """
    refusal = writable(destination)
    if refusal is not None:
        raise PresetError(f"cannot import into {destination.label}: {refusal}")
    preset = preset_files.read(path)
    if preset_discovery.is_shipped(preset.name):
        raise PresetError(f"{os.fspath(path)}: the name {preset.name!r} belongs to a shipped "
                          f"preset; change its name = line to import it")
    target = os.path.join(destination.folder, preset_files.file_name(preset.name))
    if os.path.exists(target) and not replace:
        raise PresetError(f"{target}: a preset named {preset.name!r} is already there; "
                          f"import with replace to overwrite it")
    return preset_files.write(preset.settings, preset.name, target, preset.description)


def export_preset(settings, path, name, description=""):
    """Write ``settings`` to the ``.toml`` file ``path`` as the preset ``name``, to mail
    or import elsewhere; returns the path."""
    path = os.fspath(path)
    if not path.endswith(preset_files.SUFFIX):
        raise PresetError(f"{path}: a preset file's name ends in {preset_files.SUFFIX}")
    if preset_discovery.is_shipped(name):
        raise PresetError(f"{name!r} is a shipped preset; export under another name")
    return preset_files.write(settings, name, path, description)


def check_folder(folder, time_limit=CHECK_TIME_LIMIT_S):
    """(presets, faults) of every preset file in ``folder``, checked as a library: each
    must load, and none may take a shipped preset's name. A folder that cannot be read
    is one fault."""
    folder = os.fspath(folder)
    if _same_folder(folder, preset_discovery.shipped_folder()):
        checked = preset_discovery.Source(preset_discovery.SHIPPED, folder, "shipped")
        catalogue = preset_discovery.scan([checked], time_limit)
    else:
        checked = preset_discovery.Source("Checked", folder, "library")
        catalogue = preset_discovery.scan(preset_discovery.sources(None, [checked]),
                                          time_limit)
    mine = [item for item in catalogue.found if item.source == checked]
    of_files = {item.fault for item in catalogue.found if item.fault}
    faults = [fault for fault in catalogue.faults if fault not in of_files]  # the folder's
    faults += [item.fault for item in mine if item.fault]
    return [item.preset for item in mine if item.preset is not None], faults


def _same_folder(first, second):
    try:
        return os.path.samefile(first, second)
    except OSError:
        return False


# -- listing ---------------------------------------------------------------------------------

def records(catalogue):
    """Every preset file of a ``preset_discovery.Catalogue`` as plain data (``presets list
    --json``, ``api.list_presets``, the menu): in resolution order, each with its source,
    its path and its state: "active" (the name resolves to it), "shadowed" (an earlier source's
    file of that name wins) or "refused" (it does not load; ``fault`` says why)."""
    result = []
    for item in catalogue.found:
        preset = item.preset
        name = preset.name if preset else _name_in_path(item.path)
        state = ("refused" if preset is None else "shadowed" if item.shadowed_by else "active")
        result.append({"name": name, "source": item.source.label, "kind": item.source.kind,
                       "path": item.path, "state": state,
                       "shadowed_by": item.shadowed_by.label if item.shadowed_by else None,
                       "description": preset.description if preset else None,
                       "format": preset.format if preset else None,
                       "fault": item.fault})
    return result


def _name_in_path(path):
    """A refused file's best name: its file name without the suffix."""
    return os.path.basename(path)[:-len(preset_files.SUFFIX)]


def listing(folder_sources, faults=(), time_limit=preset_discovery.FOLDER_TIME_LIMIT_S):
    """What ``presets list --json`` prints and ``api.list_presets`` returns: the sources,
    every preset file (``records``) and every fault (``faults`` first: a skipped list)."""
    catalogue = preset_discovery.scan(folder_sources, time_limit)
    return {"sources": source_records(catalogue), "presets": records(catalogue),
            "faults": list(faults) + list(catalogue.faults)}


def show(folder_sources, name, time_limit=preset_discovery.FOLDER_TIME_LIMIT_S):
    """The preset ``name`` resolves to as its record plus ``settings``, and ``others``:
    the records of the files of that name it shadows. PresetError as
    ``preset_discovery.find``."""
    catalogue = preset_discovery.scan(folder_sources, time_limit)
    preset = catalogue.preset(name)
    entry = preset_files.file_name(name)
    same = [record for record in records(catalogue)
            if os.path.basename(record["path"]) == entry]
    return dict(same[0], settings=preset.settings, others=same[1:])


def source_records(catalogue):
    """The sources of a catalogue, in resolution order, as plain data."""
    return [{"label": source.label, "kind": source.kind, "folder": source.folder,
             "read_only": source.read_only or source.kind == "shipped"}
            for source in catalogue.sources]
