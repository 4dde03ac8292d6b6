# SPDX-License-Identifier: GPL-3.0-or-later
"""Where presets are found: the shipped folder, the user's folder, then each library
folder in its listed order (``sources``), scanned into a ``Catalogue`` of every preset
file (``scan``) from which a name resolves (``find``, ``load_all``).

A name is the preset of the first folder holding its file; a later file of the same name
is listed as shadowed, never hidden, and one with a shipped name is refused (shipped
names cannot be shadowed). A folder that is missing, unreadable or does not answer in
time (a share that is down) is skipped and named in the scan's faults: folders other
than the shipped one are read in threads, and one that outlives its time limit is
skipped at once by later scans until it answers.
"""

import os
import threading
import time
from dataclasses import dataclass, replace

from .preset_files import MAX_NAME_LENGTH, NAME_PUNCTUATION, SUFFIX, Preset, file_name, load
from .preset_schema import PresetError

SHIPPED, USER = "Shipped", "User"
#: How long a scan waits for a folder other than the shipped one (a network share).
FOLDER_TIME_LIMIT_S = 2.0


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
    if len(name) > MAX_NAME_LENGTH or not all(ch.isalnum() or ch in NAME_PUNCTUATION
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
                item = Found(source, path, replace(loaded, source=source.label,
                                                   shipped=source.kind == "shipped"),
                             None, claims.get(entry))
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
