# SPDX-License-Identifier: GPL-3.0-or-later
"""Baked assets cached by content: each distinct texture or weight map is baked once.

An asset's key is a SHA-256 over everything that changes its baked bytes -- for a
texture the source file's *content* (never its path, so a folder moved with its .blend,
or opened on a render-farm node, still finds its assets), colour space, alpha mode,
wrap, OCIO config, format version, gutter, pixel type and compression. The file is
``<stem>-<first 16 hex digits of the key>.exr`` and carries the whole key in its
``ewa:meta``. "Cached" means a complete file of that name whose header says the same
key (``exr.read_meta``: the header and chunk table only, no pixel decoded); anything
else under the name -- a truncated copy, a foreign or older file -- is baked over.
A UDIM image's baked tiles share one atlas, keyed by each tile's number and content,
with its tile table beside it (``<name>-tiles.exr``, same key).

Bakes are atomic (temporary file + rename, ``exr.write``; an atlas and its table
together, ``exr.Batch``) and serialised per asset (``asset_lock``): a second process
wanting the same asset waits, then finds the first one's file. Each bake first removes
what killed bakes left in its folder (``asset_lock.clean_leftovers``).
"""

import contextlib
import hashlib
import json
import os
import re
import time
from dataclasses import dataclass

from . import (asset_lock, constants, exr, gaussian_pyramid, kernels, node_atlas, osl_atlas,
               source_image, weightmap)
from .wrap import check as check_wrap

#: Pixel type and compression of cached atlases (both are part of the key).
ATLAS_DTYPE = "half"
ATLAS_COMPRESSION = osl_atlas.DEFAULT_COMPRESSION
#: Compression ``weightmap.save`` uses (part of a weight map's key).
WEIGHT_MAP_COMPRESSION = "zip"
#: Metadata entry holding the key.
KEY_FIELD = "cache_key"

_UNSAFE = re.compile(r"[^A-Za-z0-9._-]+")
#: A UDIM atlas's tile table is named after it with this ending.
TABLE_SUFFIX = "-tiles.exr"


class CacheError(ValueError):
    """An asset that cannot be found, baked or stored; the message names the path."""


@dataclass(frozen=True)
class Asset:
    """A baked file: where it is, its metadata, whether this call baked it, and how long
    the call took (seconds)."""

    path: str
    meta: dict
    baked: bool
    seconds: float


def _digest(fields):
    return hashlib.sha256(json.dumps(fields, sort_keys=True).encode()).hexdigest()


#: Digests and cached files' metadata by path, each with the file's identity when read
#: (``_identity``): every render looks its assets up, and re-reading them cost 5 ms a
#: render on a four-texture material (a file rewritten changes its identity).
_remembered = {"hash": {}, "meta": {}}
_REMEMBERED_LIMIT = 4096
#: A file modified this recently is not remembered: file times tick in milliseconds, so a
#: rewrite of the same size within one tick would look unchanged (git's "racy" entries).
_SETTLED_SECONDS = 2.0


def _identity(path):
    """What changes when a file is rewritten or replaced: size, mtime (ns), inode; None
    when it cannot be read."""
    try:
        stat = os.stat(path)
    except OSError:
        return None
    return stat.st_size, stat.st_mtime_ns, stat.st_ino, stat.st_dev


def _remember(kind, path, identity, value):
    if identity is not None and time.time_ns() - identity[1] > _SETTLED_SECONDS * 1e9:
        memo = _remembered[kind]
        if len(memo) >= _REMEMBERED_LIMIT:
            memo.clear()
        memo[path] = (identity, value)
    return value


def _recalled(kind, path, identity):
    entry = _remembered[kind].get(path)
    return entry[1] if entry is not None and identity is not None and entry[0] == identity \
        else None


def _file_hash(path, what):
    identity = _identity(path)
    known = _recalled("hash", path, identity)
    if known is not None:
        return known
    try:
        with open(path, "rb") as handle:
            return _remember("hash", path, identity,
                             hashlib.file_digest(handle, "sha256").hexdigest())
    except FileNotFoundError:
        raise CacheError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise CacheError(f"{path}: {what} is a folder, not a file") from None
    except OSError as error:
        raise CacheError(f"{path}: cannot read the {what} ({error.strerror})") from None


def _ocio_identity(ocio_config):
    """What identifies the colour configuration: the given config file's content; with
    none given, the file $OCIO names (OIIO reads it then), or OIIO's built-in config
    (which OIIO also falls back to when $OCIO's file cannot be read)."""
    if ocio_config:
        return "sha256:" + _file_hash(os.path.abspath(os.fspath(ocio_config)), "OCIO config")
    environment = os.environ.get("OCIO")
    if environment and os.path.isfile(environment):
        return "sha256:" + _file_hash(os.path.abspath(environment), "OCIO config")
    return "oiio-builtin"


def _check_settings(wrap, alpha):
    check_wrap(wrap)
    if alpha is not None and alpha not in source_image.ALPHA_MODES:
        raise ValueError(f"alpha mode {alpha!r} is not one of {source_image.ALPHA_MODES}")


def texture_key(source_path, colorspace, alpha, wrap, ocio_config=None, encoded_blend=None):
    """SHA-256 (hex) of everything that decides a texture's baked atlas bytes."""
    _check_settings(wrap, alpha)
    source_path = os.path.abspath(os.fspath(source_path))
    return _texture_key(_file_hash(source_path, "texture file"), colorspace, alpha, wrap,
                        ocio_config, encoded_blend)


def _atlas_fields(colorspace, alpha, wrap, ocio_config, compression, encoded_blend):
    """What every atlas's content depends on besides its source pixels; the encoded
    blend (``osl_atlas.bake_mip``) only where there is one, so others keep their keys."""
    fields = {"colorspace": colorspace, "alpha": alpha, "wrap": wrap,
              "ocio": _ocio_identity(ocio_config), "format_version": constants.FORMAT_VERSION,
              "gutter": constants.ATLAS_GUTTER, "dtype": ATLAS_DTYPE, "compression": compression,
              "non_finite": source_image.NON_FINITE_TEXELS}
    if encoded_blend:
        fields["encoded_blend"] = encoded_blend
    return fields


def _texture_key(source_hash, colorspace, alpha, wrap, ocio_config, encoded_blend):
    return _digest({"kind": osl_atlas.KIND, "source_sha256": source_hash,
                    **_atlas_fields(colorspace, alpha, wrap, ocio_config, ATLAS_COMPRESSION,
                                    encoded_blend)})


def _asset_name(stem, key):
    stem = _UNSAFE.sub("_", stem).strip("._") or "texture"
    return f"{stem[:64]}-{key[:16]}.exr"


def ensure_atlas(source_path, folder, wrap, colorspace=None, alpha=None, ocio_config=None,
                 progress=None, encoded_blend=None):
    """The cached mip atlas of a texture, baked into ``folder`` first if need be.

    Arguments as ``osl_atlas.bake_mip``; ``progress(fraction)`` is passed to the bake (a cache
    hit reports 1.0) and may raise to cancel it, leaving nothing behind. A read-only
    folder serves what it holds. Raises CacheError (folder, lock, missing source) or
    source_image.TextureError (a file that is not a usable image), one line naming the path.
    """
    started = time.perf_counter()
    source_path = os.path.abspath(os.fspath(source_path))
    _check_settings(wrap, alpha)
    source_hash = _file_hash(source_path, "texture file")
    key = _texture_key(source_hash, colorspace, alpha, wrap, ocio_config, encoded_blend)
    stem = os.path.splitext(os.path.basename(source_path))[0]

    def bake(target):
        meta = osl_atlas.bake_mip(source_path, target, wrap, colorspace=colorspace,
                                  dtype=ATLAS_DTYPE, compression=ATLAS_COMPRESSION, alpha=alpha,
                                  ocio_config=ocio_config, progress=progress,
                                  extra_meta={KEY_FIELD: key}, encoded_blend=encoded_blend)
        if meta["source_hash"] != source_hash:
            _remove(target)
            raise CacheError(f"{source_path}: the file changed while it was being baked; "
                             "bake again")
        return meta

    return _ensure(folder, _asset_name(stem, key), osl_atlas.KIND, key, bake, progress, started)


def _tile_files(tiles):
    """({tile number: absolute path}, {tile number: its file's SHA-256}) of a UDIM image's
    tiles ({tile number: image path})."""
    tiles = {number: os.path.abspath(os.fspath(path)) for number, path in tiles.items()}
    return tiles, {number: _file_hash(path, f"tile {number}'s file")
                   for number, path in tiles.items()}


def tiles_key(tiles, colorspace, alpha, wrap, ocio_config=None, encoded_blend=None):
    """SHA-256 (hex) of everything that decides a UDIM atlas's bytes: each tile's
    number and file content, and the texture settings."""
    _check_settings(wrap, alpha)
    return _tiles_key(_tile_files(tiles)[1], colorspace, alpha, wrap, ocio_config, encoded_blend)


def _tiles_key(hashes, colorspace, alpha, wrap, ocio_config, encoded_blend):
    return _digest({
        "kind": osl_atlas.TILES_KIND,
        "tiles": sorted([int(number), digest] for number, digest in hashes.items()),
        "table": [constants.UDIM_COLUMNS, constants.UDIM_ROWS, constants.UDIM_BLOCK],
        **_atlas_fields(colorspace, alpha, wrap, ocio_config, ATLAS_COMPRESSION, encoded_blend)})


def node_atlas_key(source_path, colorspace, alpha, wrap, ocio_config=None, encoded_blend=None,
                   file_form="scanline"):
    """SHA-256 (hex) of everything that decides a texture's node-path atlas."""
    _check_settings(wrap, alpha)
    return _node_key(_file_hash(os.path.abspath(os.fspath(source_path)), "texture file"),
                     colorspace, alpha, wrap, ocio_config, encoded_blend, file_form)


def _node_fields(colorspace, alpha, wrap, ocio_config, encoded_blend, file_form):
    node_atlas.check_file_form(file_form)
    return {"spacing": constants.NODE_PROBE_SPACING, "file_form": file_form,
            "level_variances": [gaussian_pyramid.SOURCE_VARIANCE,
                                gaussian_pyramid.GAUSSIAN_VARIANCE],
            "level_steps": [gaussian_pyramid.level_step(level) for level in range(6)],
            **_atlas_fields(colorspace, alpha, wrap, ocio_config,
                            node_atlas.FILE_FORMS[file_form], encoded_blend)}


def _node_key(source_hash, colorspace, alpha, wrap, ocio_config, encoded_blend, file_form):
    return _digest({"kind": node_atlas.KIND, "source_sha256": source_hash,
                    **_node_fields(colorspace, alpha, wrap, ocio_config, encoded_blend,
                                   file_form)})


def ensure_node_atlas(source_path, folder, wrap, colorspace=None, alpha=None, ocio_config=None,
                      progress=None, encoded_blend=None, file_form="scanline"):
    """The cached node-path atlas of a texture and its level table
    (``node_atlas.table_path``), baked into ``folder`` first if need be; as
    ``ensure_atlas``, ``encoded_blend`` and ``file_form`` as ``node_atlas.bake_atlas``."""
    started = time.perf_counter()
    source_path = os.path.abspath(os.fspath(source_path))
    _check_settings(wrap, alpha)
    source_hash = _file_hash(source_path, "texture file")
    key = _node_key(source_hash, colorspace, alpha, wrap, ocio_config, encoded_blend, file_form)
    stem = os.path.splitext(os.path.basename(source_path))[0] + "-nodes"

    def bake(target):
        meta = node_atlas.bake_atlas(source_path, target, wrap, colorspace=colorspace,
                                     alpha=alpha, ocio_config=ocio_config,
                                     file_form=file_form, progress=progress,
                                     extra_meta={KEY_FIELD: key}, encoded_blend=encoded_blend)
        if _file_hash(source_path, "texture file") != source_hash:
            _remove(target)
            _remove(node_atlas.table_path(target))
            raise CacheError(f"{source_path}: the file changed while it was being baked; "
                             "bake again")
        return meta

    def table_matches(target, meta):
        table = _cached_meta(node_atlas.table_path(target), node_atlas.TABLE_KIND, key)
        return table is not None and table.get("content_hash") == meta.get("table_hash")

    return _ensure(folder, _asset_name(stem, key), node_atlas.KIND, key, bake, progress,
                   started, table_matches)


def node_tiles_key(tiles, colorspace, alpha, wrap, ocio_config=None, encoded_blend=None,
                   file_form="scanline"):
    """SHA-256 (hex) of everything that decides a UDIM image's node-path atlases."""
    _check_settings(wrap, alpha)
    return _node_tiles_key(_tile_files(tiles)[1], colorspace, alpha, wrap, ocio_config,
                           encoded_blend, file_form)


def _node_tiles_key(hashes, colorspace, alpha, wrap, ocio_config, encoded_blend, file_form):
    return _digest({"kind": node_atlas.TABLE_KIND,
                    "tiles": sorted([int(number), digest] for number, digest in hashes.items()),
                    **_node_fields(colorspace, alpha, wrap, ocio_config, encoded_blend,
                                   file_form)})


def ensure_node_tiles(tiles, folder, wrap, colorspace=None, alpha=None, ocio_config=None,
                      progress=None, stem=None, encoded_blend=None, file_form="scanline"):
    """The cached node-path atlases of a UDIM image's tiles ({tile number: image path})
    and their level table, baked into ``folder`` first if need be
    (``node_atlas.bake_tile_atlases``). The Asset is the table: its meta holds what the
    graph needs and ``node_tiles_template(asset.path)`` names the tiles' files. Cached
    when the table and every tile's atlas are complete and hold the key."""
    started = time.perf_counter()
    _check_settings(wrap, alpha)
    if not tiles:
        raise ValueError("a UDIM atlas needs at least one tile")
    tiles, hashes = _tile_files(tiles)
    key = _node_tiles_key(hashes, colorspace, alpha, wrap, ocio_config, encoded_blend,
                          file_form)
    stem = (stem or os.path.splitext(os.path.basename(tiles[min(tiles)]))[0]) + "-nodes"

    def bake(target):
        meta = node_atlas.bake_tile_atlases(
            tiles, node_tiles_template(target), target, wrap, colorspace=colorspace,
            alpha=alpha, ocio_config=ocio_config, file_form=file_form,
            progress=progress, extra_meta={KEY_FIELD: key}, encoded_blend=encoded_blend)
        changed = [n for n, path in tiles.items() if _file_hash(path, "tile file") != hashes[n]]
        if changed:
            _remove(target)
            raise CacheError(f"{tiles[changed[0]]}: the file changed while it was being baked; "
                             "bake again")
        return meta

    def tiles_complete(target, meta):
        template = node_tiles_template(target)
        return all(_cached_meta(node_atlas.tile_atlas_path(template, number), node_atlas.KIND,
                                key) is not None for number in tiles)

    return _ensure(folder, _asset_name(stem, key)[:-len(".exr")] + "-levels.exr",
                   node_atlas.TABLE_KIND, key, bake, progress, started, tiles_complete)


def node_tiles_template(table):
    """The tiles' atlas files of a cached UDIM level table: ``<stem>.<UDIM>.exr``."""
    table = os.fspath(table)
    return table[:-len("-levels.exr")] + "." + node_atlas.TILE_TOKEN + ".exr"


def table_path(atlas_path):
    """Where the tile table of a cached UDIM atlas is: beside it, named after it."""
    return os.path.splitext(os.fspath(atlas_path))[0] + TABLE_SUFFIX


def ensure_tiles(tiles, folder, wrap, colorspace=None, alpha=None, ocio_config=None,
                 progress=None, stem=None, encoded_blend=None):
    """The cached atlas of a UDIM image's tiles ({tile number: image path}) and its tile
    table (``table_path``), baked into ``folder`` first if need be (``osl_atlas.bake_tiles``).

    As ``ensure_atlas``; the asset is cached when both files are complete, hold the key
    and the atlas names the table's content. ``stem`` starts the file names (default:
    the first tile's file name).
    """
    started = time.perf_counter()
    _check_settings(wrap, alpha)
    if not tiles:
        raise ValueError("a UDIM atlas needs at least one tile")
    tiles, hashes = _tile_files(tiles)
    key = _tiles_key(hashes, colorspace, alpha, wrap, ocio_config, encoded_blend)
    stem = stem or os.path.splitext(os.path.basename(tiles[min(tiles)]))[0]

    def bake(target):
        meta = osl_atlas.bake_tiles(tiles, target, table_path(target), wrap, colorspace=colorspace,
                                    dtype=ATLAS_DTYPE, compression=ATLAS_COMPRESSION, alpha=alpha,
                                    ocio_config=ocio_config, progress=progress,
                                    extra_meta={KEY_FIELD: key}, encoded_blend=encoded_blend)
        changed = [tile["number"] for tile in meta["tiles"]
                   if tile["source_hash"] != hashes[tile["number"]]]
        if changed:
            _remove(target)
            _remove(table_path(target))
            raise CacheError(f"{tiles[changed[0]]}: the file changed while it was being baked; "
                             "bake again")
        return meta

    def table_matches(target, meta):
        table = _cached_meta(table_path(target), osl_atlas.TABLE_KIND, key)
        return table is not None and table.get("content_hash") == meta.get("table_hash")

    return _ensure(folder, _asset_name(stem, key), osl_atlas.TILES_KIND, key, bake, progress,
                   started, table_matches)


def weight_map_key(spec):
    """SHA-256 (hex) of a weight map spec's baked bytes, and the spec made complete:
    (key, kernel, layout, size, indexing)."""
    if not isinstance(spec, dict) or not {"kernel", "layout", "size"} <= set(spec):
        raise ValueError(f"a weight map spec needs kernel, layout and size, got {spec!r}")
    params = spec.get("params") or {}
    if not isinstance(params, dict):
        raise ValueError(f"weight map params must be a mapping, got {params!r}")
    kernel = kernels.make(spec["kernel"], **params)
    layout, size, indexing = spec["layout"], spec["size"], spec.get("indexing")
    if layout == "1d" and indexing is None:
        indexing = weightmap.DEFAULT_INDEXING
    key = _digest({
        "kind": weightmap.KIND,
        "kernel": kernel.describe(),
        "layout": layout,
        "size": size,
        "indexing": indexing,
        "format_version": constants.FORMAT_VERSION,
        "compression": WEIGHT_MAP_COMPRESSION,
    })
    return key, kernel, layout, size, indexing


def ensure_weight_map(folder, spec, progress=None):
    """The cached weight map of ``spec`` (kernel, params, layout, size, indexing, as
    ``FilterSpec.weight_map_spec`` gives it), baked into ``folder`` first if need be."""
    started = time.perf_counter()
    key, kernel, layout, size, indexing = weight_map_key(spec)
    name = f"weights-{kernel.name}-{layout}{'-' + indexing if indexing else ''}-{size}"

    def bake(target):
        report = progress or (lambda fraction: None)
        report(0.0)
        meta = weightmap.save(weightmap.bake(kernel, layout, size, indexing), target,
                              extra_meta={KEY_FIELD: key})
        report(1.0)
        return meta

    return _ensure(folder, _asset_name(name, key), weightmap.KIND, key, bake, progress, started)


def _ensure(folder, name, kind, key, bake, progress, started, complete=None):
    """The shared cache protocol: look, lock, look again, bake. ``complete(target,
    meta)`` checks what else a cached asset needs (a UDIM atlas: its tile table)."""
    folder = os.path.abspath(os.fspath(folder))
    target = os.path.join(folder, name)
    report = progress or (lambda fraction: None)

    def cached():
        meta = _cached_meta(target, kind, key)
        return meta if meta is not None and (complete is None or complete(target, meta)) else None

    meta = cached()
    if meta is None:
        _make_folder(folder)
        try:
            with asset_lock.locked(target):
                meta = cached()  # another process may have baked it
                if meta is None:
                    with contextlib.suppress(OSError):  # a killed bake's files go first
                        asset_lock.clean_leftovers(folder)
                    try:
                        meta = bake(target)
                    except OSError as error:
                        raise CacheError(f"{target}: cannot write the baked file "
                                         f"({error.strerror or error})") from None
                    return Asset(target, meta, True, time.perf_counter() - started)
        except asset_lock.LockError as error:
            raise CacheError(str(error)) from None
    report(1.0)
    return Asset(target, meta, False, time.perf_counter() - started)


def _cached_meta(path, kind, key):
    """The metadata of a complete file at ``path`` holding ``kind`` under ``key``, or None."""
    identity = _identity(path)
    meta = _recalled("meta", path, identity)
    if meta is None:
        try:
            meta = _remember("meta", path, identity, exr.read_meta(path))
        except exr.ExrError:
            return None
    if meta.get(KEY_FIELD) != key or meta.get("kind") != kind:
        return None
    return meta


def _make_folder(folder):
    if os.path.exists(folder) and not os.path.isdir(folder):
        raise CacheError(f"{folder}: the cache folder is a file, not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as error:
        raise CacheError(f"{folder}: cannot create the cache folder ({error.strerror})") from None


def _remove(path):
    with contextlib.suppress(FileNotFoundError):
        os.unlink(path)


def list_assets(folder):
    """Every file of this project in ``folder`` (top level, by its ``ewa:meta``), by name.

    Each entry: path, name, kind, key (None for files not written by the cache), bytes,
    complete (False for a truncated copy) and the whole meta.
    """
    folder = os.path.abspath(os.fspath(folder))
    if not os.path.isdir(folder):
        return []
    assets = []
    for entry in sorted(os.scandir(folder), key=lambda e: e.name):
        if entry.name.startswith(".") or not entry.name.endswith(".exr") or not entry.is_file():
            continue
        try:
            meta, complete = exr.read_meta(entry.path), True
        except exr.ExrError:
            try:
                meta, complete = exr.read_meta(entry.path, check_complete=False), False
            except exr.ExrError:
                continue
        if "kind" not in meta or "format_version" not in meta:
            continue
        assets.append({"path": entry.path, "name": entry.name, "kind": meta["kind"],
                       "key": meta.get(KEY_FIELD), "bytes": entry.stat().st_size,
                       "complete": complete, "meta": meta})
    return assets


def clean(folder, keep=()):
    """Remove the cache's files from ``folder`` except ``keep`` (paths, absolute or
    relative to the folder, or Assets); returns the paths removed.

    Only files the cache wrote are touched: EXRs whose ``ewa:meta`` holds a cache key,
    and the lock and temporary files of a bake no process is running. Anything else in
    the folder stays, this project's other files (a hand-made ``bake-mip``, the
    orientation probe) too.
    """
    folder = os.path.abspath(os.fspath(folder))
    kept = {os.path.normcase(os.path.abspath(os.path.join(
        folder, os.fspath(item.path if isinstance(item, Asset) else item)))) for item in keep}
    removed = []
    for asset in list_assets(folder):
        if asset["key"] is not None and os.path.normcase(asset["path"]) not in kept:
            _remove(asset["path"])
            removed.append(asset["path"])
    if os.path.isdir(folder):
        removed += asset_lock.clean_leftovers(folder)
    return removed
