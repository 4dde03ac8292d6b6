# SPDX-License-Identifier: GPL-3.0-or-later
"""The asset cache: what is cached and what is baked again, keys, cleaning, locks.

Bad input the cache meets (missing, empty, truncated and foreign files, a read-only
folder, two processes baking at once) is in test_bad_input.py.
"""

import errno
import hashlib
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import OpenEXR
import pytest
from PIL import Image

from ewa_texture_filter.core import (asset_lock, box_pyramid, cache, constants, exr, kernels,
                                     osl_atlas, source_image, weightmap)

SPEC = {"kernel": "gaussian", "params": {"sigma_px": 0.5, "cutoff": 3.0}, "layout": "1d",
        "size": 256, "indexing": "r2"}


def write_png(path, seed, shape=(32, 48, 3)):
    image = np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)
    Image.fromarray(image).save(path)
    return str(path)


def listing(folder):
    return sorted(os.listdir(folder))


def identity(path):
    """What changes when a file is written again (atomic writes make a new inode)."""
    stat = os.stat(path)
    return stat.st_ino, stat.st_mtime_ns, stat.st_size


# --- cached or baked ----------------------------------------------------------

def test_unchanged_textures_bake_nothing_and_a_changed_one_bakes_alone(tmp_path):
    sources, folder = tmp_path / "src", tmp_path / "cache"
    sources.mkdir()
    a, b = write_png(sources / "a.png", 1), write_png(sources / "b.png", 2)
    first = [cache.ensure_atlas(path, folder, "repeat") for path in (a, b)]
    assert [asset.baked for asset in first] == [True, True]
    before = {asset.path: identity(asset.path) for asset in first}

    fractions = []
    second = [cache.ensure_atlas(path, folder, "repeat", progress=fractions.append)
              for path in (a, b)]
    assert [asset.baked for asset in second] == [False, False]
    assert [asset.path for asset in second] == [asset.path for asset in first]
    assert [asset.meta for asset in second] == [asset.meta for asset in first]
    assert fractions == [1.0, 1.0]  # a hit completes the caller's progress bar
    assert {path: identity(path) for path in before} == before

    write_png(sources / "a.png", 3)  # same name, new pixels
    third = [cache.ensure_atlas(path, folder, "repeat") for path in (a, b)]
    assert [asset.baked for asset in third] == [True, False]
    assert third[0].path != first[0].path and third[1].path == first[1].path
    assert identity(third[1].path) == before[third[1].path]
    levels, meta = osl_atlas.read_mip(third[0].path)
    assert meta["source_hash"] == hashlib.sha256(open(a, "rb").read()).hexdigest()
    expected = box_pyramid.build_levels(source_image.load_texture(a).pixels)
    np.testing.assert_array_equal(levels[0], expected[0].astype(np.float16).astype(np.float32))
    assert os.path.basename(third[0].path).startswith("a-")
    assert listing(folder) == sorted(os.path.basename(p) for p in
                                     (first[0].path, first[1].path, third[0].path))


def test_a_settled_file_is_hashed_once_and_again_when_rewritten(tmp_path, monkeypatch):
    """Every render looks its assets up: a file's digest is remembered with the file's
    size, time and inode, and a rewrite (or a file modified in the last two seconds,
    whose time may not have ticked yet) is read again."""
    path = tmp_path / "texture.bin"
    path.write_bytes(b"a" * 64)
    old = time.time() - 60
    os.utime(path, (old, old))
    reads = []
    digest = hashlib.file_digest
    monkeypatch.setattr(hashlib, "file_digest", lambda *a: reads.append(1) or digest(*a))
    first = cache._file_hash(str(path), "texture")
    assert cache._file_hash(str(path), "texture") == first and len(reads) == 1
    path.write_bytes(b"b" * 64)  # same size, modified now
    fresh = hashlib.sha256(b"b" * 64).hexdigest()
    assert cache._file_hash(str(path), "texture") == fresh
    assert cache._file_hash(str(path), "texture") == fresh and len(reads) == 3


def test_the_stored_key_is_the_texture_key_and_names_the_file(tmp_path):
    source = write_png(tmp_path / "brick wall (v2).png", 4)
    asset = cache.ensure_atlas(source, tmp_path / "cache", "mirror", colorspace="sRGB")
    key = cache.texture_key(source, "sRGB", None, "mirror")
    assert asset.meta[cache.KEY_FIELD] == key == exr.read_meta(asset.path)[cache.KEY_FIELD]
    assert os.path.basename(asset.path) == f"brick_wall_v2-{key[:16]}.exr"
    assert (asset.meta["wrap"], asset.meta["kind"]) == ("mirror", osl_atlas.KIND)


def test_a_moved_texture_keeps_its_key_and_finds_its_atlas(tmp_path):
    """Keys hash content, not paths: a project folder moved to a farm node still hits."""
    project = tmp_path / "project"
    project.mkdir()
    source = write_png(project / "wood.png", 5)
    asset = cache.ensure_atlas(source, project / "cache", "repeat")
    moved = tmp_path / "farm" / "project"
    moved.parent.mkdir()
    os.rename(project, moved)
    again = cache.ensure_atlas(moved / "wood.png", moved / "cache", "repeat")
    assert not again.baked
    assert os.path.basename(again.path) == os.path.basename(asset.path)


# --- keys ---------------------------------------------------------------------

def test_the_key_changes_with_every_setting_that_changes_the_bytes(tmp_path, monkeypatch):
    monkeypatch.delenv("OCIO", raising=False)
    source = write_png(tmp_path / "t.png", 6)
    config_a, config_b = tmp_path / "a.ocio", tmp_path / "b.ocio"
    config_a.write_text("ocio_profile_version: 2\n# a\n")
    config_b.write_text("ocio_profile_version: 2\n# b\n")
    base = {"colorspace": None, "alpha": None, "wrap": "repeat", "ocio_config": None}

    def key(**changes):
        settings = dict(base, **changes)
        return cache.texture_key(source, settings["colorspace"], settings["alpha"],
                                 settings["wrap"], settings["ocio_config"])

    keys = {"base": key()}
    for name, value in [("colorspace", "sRGB"), ("colorspace", "Non-Color"),
                        ("alpha", "straight"), ("alpha", "none"), ("wrap", "clip"),
                        ("wrap", "mirror"), ("ocio_config", config_a), ("ocio_config", config_b)]:
        keys[f"{name}={value}"] = key(**{name: value})
    monkeypatch.setenv("OCIO", str(config_a))
    keys["$OCIO"] = key()
    assert keys["$OCIO"] == keys[f"ocio_config={config_a}"]  # OIIO reads $OCIO's file then
    monkeypatch.delenv("OCIO")
    for module, name, value in [(constants, "FORMAT_VERSION", constants.FORMAT_VERSION + 1),
                                (constants, "ATLAS_GUTTER", constants.ATLAS_GUTTER + 1),
                                (cache, "ATLAS_DTYPE", "float"),
                                (cache, "ATLAS_COMPRESSION", "zip")]:
        with monkeypatch.context() as patch:
            patch.setattr(module, name, value)
            keys[name] = key()
    assert key() == keys["base"]
    del keys["$OCIO"]
    assert len(set(keys.values())) == len(keys), keys

    copy = tmp_path / "elsewhere" / "other name.png"
    copy.parent.mkdir()
    copy.write_bytes(open(source, "rb").read())
    assert cache.texture_key(copy, None, None, "repeat") == keys["base"]
    write_png(source, 7)
    assert key() != keys["base"]


def test_node_atlas_file_forms_hold_the_same_texels_under_their_own_keys(tmp_path):
    """Cycles before 5.2 decodes a node atlas whole at every render: the scanline form is
    uncompressed; 5.2's texture cache streams a tiled, mip-mapped file: the tiled form is
    that, zip-compressed (the mip atlas, read by OIIO's texture system in blocks, stays
    zips). Both hold the same level 0, each under its own key."""
    source = write_png(tmp_path / "t.png", 9)
    node = cache.ensure_node_atlas(source, tmp_path / "cache", "repeat")
    tiled = cache.ensure_node_atlas(source, tmp_path / "cache", "repeat", file_form="tiled")
    osl = cache.ensure_atlas(source, tmp_path / "cache", "repeat")
    headers = {path: OpenEXR.File(path, header_only=True).header()
               for path in (node.path, tiled.path, osl.path)}
    assert {path: header["compression"] for path, header in headers.items()} == {
        node.path: OpenEXR.NO_COMPRESSION, tiled.path: OpenEXR.ZIP_COMPRESSION,
        osl.path: OpenEXR.ZIPS_COMPRESSION}
    assert headers[node.path]["type"] == OpenEXR.scanlineimage
    assert headers[tiled.path]["type"] == OpenEXR.tiledimage
    assert headers[tiled.path]["tiles"].mode == OpenEXR.MIPMAP_LEVELS
    assert node.meta[cache.KEY_FIELD] == cache.node_atlas_key(source, None, None, "repeat")
    assert tiled.meta[cache.KEY_FIELD] == cache.node_atlas_key(source, None, None, "repeat",
                                                              file_form="tiled")
    assert node.meta[cache.KEY_FIELD] != tiled.meta[cache.KEY_FIELD]
    assert (node.meta["file_form"], tiled.meta["file_form"]) == ("scanline", "tiled")
    assert np.array_equal(exr.read(node.path)[0], exr.read(tiled.path)[0])
    with pytest.raises(ValueError, match="unknown node atlas file form 'zip'"):
        cache.node_atlas_key(source, None, None, "repeat", file_form="zip")


def test_bad_key_arguments_are_refused(tmp_path):
    source = write_png(tmp_path / "t.png", 8)
    with pytest.raises(ValueError, match="wrap"):
        cache.texture_key(source, None, None, "tile")
    with pytest.raises(ValueError, match="alpha mode"):
        cache.texture_key(source, None, "sometimes", "repeat")
    with pytest.raises(cache.CacheError, match=r"missing\.ocio: OCIO config not found"):
        cache.texture_key(source, None, None, "repeat", tmp_path / "missing.ocio")


def test_weight_map_keys_follow_the_spec_and_defaults(tmp_path):
    key = cache.weight_map_key(SPEC)[0]
    implicit = {"kernel": "gaussian", "layout": "1d", "size": 256}  # defaults filled in
    assert cache.weight_map_key(implicit)[0] == key
    for change in [{"size": 128}, {"indexing": "r"}, {"params": {"sigma_px": 0.6}},
                   {"kernel": "paper", "params": {}}, {"layout": "quarter", "indexing": None}]:
        assert cache.weight_map_key(dict(SPEC, **change))[0] != key, change
    with pytest.raises(ValueError, match="kernel, layout and size"):
        cache.weight_map_key({"kernel": "gaussian"})
    with pytest.raises(ValueError, match="unknown kernel"):
        cache.weight_map_key(dict(SPEC, kernel="wobble"))


# --- weight maps --------------------------------------------------------------

def test_weight_maps_are_cached_by_spec(tmp_path):
    first = cache.ensure_weight_map(tmp_path, SPEC)
    again = cache.ensure_weight_map(tmp_path, {"kernel": "gaussian", "layout": "1d", "size": 256})
    quarter = cache.ensure_weight_map(tmp_path, {"kernel": "box", "layout": "quarter", "size": 64})
    assert (first.baked, again.baked, quarter.baked) == (True, False, True)
    assert again.path == first.path
    assert os.path.basename(first.path).startswith("weights-gaussian-1d-r2-256-")
    table = weightmap.load(first.path)
    np.testing.assert_array_equal(table.values,
                                  weightmap.bake(kernels.gaussian(), "1d", 256).values)
    assert weightmap.load(quarter.path).layout == "quarter"
    assert listing(tmp_path) == sorted(os.path.basename(a.path) for a in (first, quarter))


def test_a_weight_map_spec_the_kernel_cannot_take_writes_nothing(tmp_path):
    with pytest.raises(ValueError, match="cannot represent"):
        cache.ensure_weight_map(tmp_path, {"kernel": "box", "layout": "1d", "size": 64})
    with pytest.raises(ValueError, match="size must be"):
        cache.ensure_weight_map(tmp_path, dict(SPEC, size=1))
    assert listing(tmp_path) == []


# --- wrong files under the right name -----------------------------------------

def foreign_exr(path):
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {"RGB": np.ones((4, 4, 3), np.float32)}).write(str(path))


@pytest.mark.parametrize("damage", ["truncated", "appended", "garbage", "empty", "foreign",
                                    "other key", "weight map"])
def test_a_damaged_or_foreign_file_under_the_atlas_name_is_baked_over(tmp_path, damage):
    source = write_png(tmp_path / "t.png", 9)
    folder = tmp_path / "cache"
    good = cache.ensure_atlas(source, folder, "repeat")
    data = open(good.path, "rb").read()
    if damage == "truncated":
        open(good.path, "wb").write(data[:len(data) - 100])
    elif damage == "appended":
        open(good.path, "ab").write(b"\0" * 10)
    elif damage == "garbage":
        open(good.path, "wb").write(os.urandom(len(data)))
    elif damage == "empty":
        open(good.path, "wb").close()
    elif damage == "foreign":
        foreign_exr(good.path)
    elif damage == "other key":
        other = cache.ensure_atlas(source, tmp_path / "other", "clip")
        os.replace(other.path, good.path)
    else:
        os.replace(cache.ensure_weight_map(tmp_path / "other", SPEC).path, good.path)
    assert cache._cached_meta(good.path, osl_atlas.KIND, good.meta[cache.KEY_FIELD]) is None
    again = cache.ensure_atlas(source, folder, "repeat")
    assert again.baked and again.path == good.path
    assert open(good.path, "rb").read() == data  # the same bytes as the first bake
    osl_atlas.read_mip(good.path)  # pixels match their content hash
    assert listing(folder) == [os.path.basename(good.path)]


# --- list and clean -----------------------------------------------------------

def test_list_assets_reports_our_files_only(tmp_path):
    source = write_png(tmp_path / "t.png", 10)
    folder = tmp_path / "cache"
    atlas = cache.ensure_atlas(source, folder, "extend")
    table = cache.ensure_weight_map(folder, SPEC)
    foreign_exr(folder / "foreign.exr")
    osl_atlas.bake_mip(source, folder / "by-hand.exr", "repeat")  # ours, not the cache's
    data = open(atlas.path, "rb").read()
    open(folder / "half.exr", "wb").write(data[:len(data) // 2])
    (folder / "notes.txt").write_text("keep me")
    found = {entry["name"]: entry for entry in cache.list_assets(folder)}
    assert sorted(found) == sorted([os.path.basename(atlas.path), os.path.basename(table.path),
                                    "by-hand.exr", "half.exr"])
    assert found[os.path.basename(atlas.path)]["key"] == atlas.meta[cache.KEY_FIELD]
    assert found["by-hand.exr"]["key"] is None and found["by-hand.exr"]["kind"] == osl_atlas.KIND
    assert not found["half.exr"]["complete"]
    assert found[os.path.basename(table.path)]["kind"] == weightmap.KIND
    assert found[os.path.basename(table.path)]["bytes"] == os.path.getsize(table.path)
    assert cache.list_assets(tmp_path / "absent") == []


def test_clean_removes_only_the_caches_files_and_spares_what_is_kept_or_busy(tmp_path):
    source = write_png(tmp_path / "t.png", 11)
    folder = tmp_path / "cache"
    atlas = cache.ensure_atlas(source, folder, "repeat")
    old = cache.ensure_atlas(source, folder, "clip")
    table = cache.ensure_weight_map(folder, SPEC)
    foreign_exr(folder / "foreign.exr")
    osl_atlas.bake_mip(source, folder / "by-hand.exr", "repeat")  # ours, but not the cache's
    (folder / "notes.txt").write_text("keep me")
    (folder / "sub").mkdir()
    nested = cache.ensure_weight_map(folder / "sub", SPEC)
    busy_name = os.path.basename(atlas.path)
    leftovers = [folder / f".{os.path.basename(old.path)}.tmp-k1ll3d.exr",  # killed bake
                 folder / f".{os.path.basename(old.path)}.lock"]  # its lock, not held
    busy = folder / f".{busy_name}.tmp-runn1ng.exr"
    for path in leftovers + [busy]:
        path.write_bytes(b"partial")
    with asset_lock.locked(atlas.path):  # a bake of this asset is running
        removed = cache.clean(folder, keep=[table, "foreign.exr"])
    assert sorted(removed) == sorted([atlas.path, old.path] + [str(p) for p in leftovers])
    assert listing(folder) == sorted(["foreign.exr", "by-hand.exr", "notes.txt", "sub",
                                      busy.name, os.path.basename(table.path)])
    assert os.path.exists(nested.path)
    assert cache.clean(folder, keep=[table.path]) == [str(busy)]  # no longer busy
    assert listing(folder) == sorted(["foreign.exr", "by-hand.exr", "notes.txt", "sub",
                                      os.path.basename(table.path)])
    assert cache.clean(tmp_path / "absent") == []


# --- cancel, change during a bake, locks --------------------------------------

def test_a_cancelled_bake_leaves_nothing(tmp_path):
    source = write_png(tmp_path / "t.png", 12)
    folder = tmp_path / "cache"

    def cancel(fraction):
        if fraction >= 0.7:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        cache.ensure_atlas(source, folder, "repeat", progress=cancel)
    assert listing(folder) == []
    assert cache.ensure_atlas(source, folder, "repeat").baked


def test_a_texture_changed_during_its_bake_is_not_cached_under_the_old_key(tmp_path):
    source = write_png(tmp_path / "t.png", 13)
    folder = tmp_path / "cache"

    def edit(fraction):
        if fraction == 0.0:
            write_png(source, 14)  # an artist saves over it as the bake starts
    with pytest.raises(cache.CacheError,
                       match=r"t\.png: the file changed while it was being baked"):
        cache.ensure_atlas(source, folder, "repeat", progress=edit)
    assert listing(folder) == []


def test_a_file_system_without_locks_still_bakes(tmp_path, monkeypatch):
    """Some network file systems refuse locks: atomic writes alone then keep files whole."""
    def refuse(handle, operation):
        raise OSError(errno.ENOLCK, "No locks available")
    monkeypatch.setattr(asset_lock.fcntl, "flock", refuse)
    source = write_png(tmp_path / "t.png", 17)
    asset = cache.ensure_atlas(source, tmp_path / "cache", "repeat")
    assert asset.baked and not cache.ensure_atlas(source, tmp_path / "cache", "repeat").baked
    assert listing(tmp_path / "cache") == [os.path.basename(asset.path)]


HOLDER = """
import os, sys, time
from ewa_texture_filter.core import cache
source, folder, holding, release = sys.argv[1:5]
def hold(fraction):
    if fraction == 0.0:
        open(holding, "w").close()
        while not os.path.exists(release):
            time.sleep(0.01)
cache.ensure_atlas(source, folder, "repeat", progress=hold)
"""

WAITER = """
import json, sys
from ewa_texture_filter.core import cache
print("started", flush=True)
asset = cache.ensure_atlas(sys.argv[1], sys.argv[2], "repeat")
print(json.dumps({"baked": asset.baked, "path": asset.path}))
"""


def start_holder(source, folder, holding, release):
    """A process that takes the asset's lock and stays inside its bake until released."""
    process = subprocess.Popen([sys.executable, "-c", HOLDER, source, str(folder),
                                str(holding), str(release)])
    deadline = time.monotonic() + 60
    while not os.path.exists(holding):
        assert process.poll() is None and time.monotonic() < deadline, "holder did not start"
        time.sleep(0.02)
    return process


def test_a_held_lock_makes_others_wait_and_a_killed_holder_releases_it(tmp_path, monkeypatch):
    source = write_png(tmp_path / "t.png", 15)
    folder = tmp_path / "cache"
    holder = start_holder(source, folder, tmp_path / "holding", tmp_path / "never")
    try:
        monkeypatch.setattr(asset_lock, "LOCK_TIMEOUT_SECONDS", 0.5)
        with pytest.raises(cache.CacheError, match=r"another process has been baking it for "
                                                   r"over 0\.5 s \(lock .*\.lock\)"):
            cache.ensure_atlas(source, folder, "repeat")
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert len([name for name in listing(folder) if name.endswith(".lock")]) == 1
    asset = cache.ensure_atlas(source, folder, "repeat")  # the killed holder's file is no obstacle
    assert asset.baked
    osl_atlas.read_mip(asset.path)
    assert listing(folder) == [os.path.basename(asset.path)]


def test_a_waiting_process_takes_the_first_ones_result(tmp_path):
    """A second caller arriving during a bake waits on the lock, then finds the file."""
    source = write_png(tmp_path / "t.png", 16)
    folder = tmp_path / "cache"
    release = tmp_path / "release"
    holder = start_holder(source, folder, tmp_path / "holding", release)
    waiter = subprocess.Popen([sys.executable, "-c", WAITER, source, str(folder)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert waiter.stdout.readline().strip() == "started"
        time.sleep(0.5)  # time to find no file and reach the lock
        assert waiter.poll() is None  # it cannot finish while the holder bakes
        release.touch()
        assert holder.wait(60) == 0
        result = json.loads(waiter.communicate(timeout=60)[0])
    finally:
        for process in (holder, waiter):
            if process.poll() is None:
                process.kill()
                process.wait()
    assert result["baked"] is False  # had it not waited, it would have baked too
    assert listing(folder) == [os.path.basename(result["path"])]
    osl_atlas.read_mip(result["path"])
