# SPDX-License-Identifier: GPL-3.0-or-later
"""Faults a hostile but realistic user meets (issue 27), each kept tested: what a float
source's NaN and infinite texels do to the bakes and the renders of both paths, a render
told to write over a file the scene reads, a full disk and a killed bake, and what
``info`` says under a panoramic camera. The classes that held before (unreadable sources,
read-only folders, damaged atlases, concurrent bakes) are tests/test_bad_input.py's,
``render``'s one-line failures tests/test_cli_blender.py's.
"""

import errno
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import pytest

import blender_case
from conftest import bpy42_python, bpy52_python
from ewa_texture_filter.core import asset_lock, cache, exr, node_atlas, osl_atlas, source_image
from test_cli_blender import (cli, digest, made_scene, one_line_error, project,  # noqa: F401
                              succeeded)

JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender", "fault_job.py")


def run_job(case, args, folder, python=None, extension_zip=None):
    return blender_case.run_case(JOB, case, args, folder, python, extension_zip)


def listing(folder):
    return sorted(os.listdir(folder))


def read(path):
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT).astype(np.float64)


def write_float(path, pixels, kind=oiio.FLOAT):
    height, width, channels = pixels.shape
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height, channels, kind))
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(pixels, dtype=np.float32))
    assert buf.write(str(path)), buf.geterror()
    return str(path)


def hostile_texels(channels=3, seed=7):
    """A 32^2 float texture in [0.05, 1] with NaN, +inf and -inf texels (one channel, or
    all of them; +inf beside -inf) and a block of negative ones; returns (pixels, the
    non-finite texels)."""
    pixels = np.random.default_rng(seed).uniform(0.05, 1.0, (32, 32, channels)).astype(np.float32)
    if channels == 4:
        pixels[..., 3] = 1.0
    pixels[3, 4] = np.nan
    pixels[10, 11, 1] = np.inf
    pixels[20, 5, 2] = -np.inf
    pixels[25, 25, :3] = [np.inf, np.nan, -np.inf]
    pixels[14, 16:18, 0] = [np.inf, -np.inf]  # Blender's Linear read between them: NaN
    pixels[5:9, 20:23] = -0.5
    return pixels, [(3, 4), (10, 11), (20, 5), (25, 25), (14, 16), (14, 17)]


# --- non-finite texels ---------------------------------------------------------

def test_a_non_finite_texel_reads_as_transparent_black_and_is_counted():
    rows = np.ones((2, 3, 4), dtype=np.float32)
    rows[0, 0, 0], rows[0, 2, 3], rows[1, 1, 1] = np.nan, np.inf, -np.inf
    rows[1, 2] = -5.0  # negative and finite: kept
    out, count = source_image.finite_texels(rows.copy())
    assert count == 3
    expected = np.ones((2, 3, 4))
    expected[0, 0] = expected[0, 2] = expected[1, 1] = 0.0
    expected[1, 2] = -5.0
    assert np.array_equal(out, expected)
    assert source_image.finite_texels(np.ones((1, 1, 1), np.float32))[1] == 0


@pytest.mark.parametrize("channels, kind", [(3, oiio.FLOAT), (4, oiio.FLOAT), (3, oiio.HALF)])
def test_both_paths_bake_finite_atlases_with_the_texels_zeroed(tmp_path, channels, kind):
    pixels, bad = hostile_texels(channels)
    source = write_float(tmp_path / "hostile.exr", pixels, kind)
    folder = tmp_path / "cache"
    osl = cache.ensure_atlas(source, folder, "repeat")
    nodes = cache.ensure_node_atlas(source, folder, "repeat")
    assert osl.meta["non_finite_texels"] == nodes.meta["non_finite_texels"] == len(bad)
    levels, _ = osl_atlas.read_mip(osl.path)
    atlas, _ = exr.read(nodes.path, kind=node_atlas.KIND)
    assert all(np.isfinite(level).all() for level in levels) and np.isfinite(atlas).all()
    g = 2  # the gutter: level 0's texel (0, 0) at atlas pixel (g, g) in both layouts
    for row, column in bad:
        assert (levels[0][row, column] == 0.0).all()
        assert (atlas[g + row, g + column] == 0.0).all()
    finite = np.isfinite(pixels).all(axis=2)
    assert np.array_equal(levels[0][finite], pixels[finite].astype(np.float16))
    # a box average never exceeds the finite texels' range
    top = pixels[finite].max()
    assert all(level.max() <= top * (1 + 1e-3) for level in levels)


def test_node_atlas_clamps_what_half_floats_cannot_hold(tmp_path):
    pixels = np.full((16, 16, 3), 0.5, dtype=np.float32)
    pixels[4, 4] = 1e6  # beyond half range: inf in a float16 atlas, and its B-spline too
    source = write_float(tmp_path / "bright.exr", pixels)
    asset = cache.ensure_node_atlas(source, tmp_path / "cache", "repeat")
    atlas, _ = exr.read(asset.path, kind=node_atlas.KIND)
    assert np.isfinite(atlas).all() and asset.meta["clamped_values"] >= 3
    assert (atlas[2 + 4, 2 + 4] == np.float16(65504)).all()


@pytest.fixture(params=["5.0", "4.2", "5.2"])
def blender(request):
    """The repository's add-on on bpy 5.0, the built extension on 4.2 and 5.2 (their
    compositors differ in how Math nodes meet a NaN)."""
    if request.param == "5.0":
        return {}
    python = {"4.2": bpy42_python, "5.2": bpy52_python}[request.param]()
    return {"python": python, "extension_zip": request.getfixturevalue("package")}


def test_renders_of_non_finite_texels_stay_finite_and_below_blenders_read(tmp_path, blender):
    """The rule of docs/addon.md ("Non-finite texels") as renders show it: both paths at
    1, 16 and 64 spp (the node path's texture pass from 2 on) have no NaN or inf and no
    pixel above the largest Blender's own read gives at any of them; the bake says once,
    naming the file, how many texels it zeroed."""
    pixels, bad = hostile_texels()
    texture = write_float(tmp_path / "hostile.exr", pixels)
    found = run_job("non_finite", {"res": 24, "texture": texture, "spps": [1, 16, 64]},
                    tmp_path, **blender)
    blender = {spp: read(path)[..., :3] for spp, path in found["blender"].items()}
    assert all(np.isfinite(image).all() for image in blender.values())  # the film's doing
    ceiling = max(image.max() for image in blender.values())
    assert 0.5 < ceiling <= 1.0
    for path in ("nodes", "osl"):
        warnings = [line for line in found["said"][path] if line.startswith("warning: ")]
        assert warnings == [f"warning: {texture}: {len(bad)} texel(s) hold NaN or infinite "
                            "values; baked as transparent black (0), as Blender's read shows "
                            "NaN texels"], found["said"][path]
        for spp, image_path in found[path].items():
            image = read(image_path)[..., :3]
            assert np.isfinite(image).all(), (path, spp, int((~np.isfinite(image)).sum()))
            assert image.max() <= ceiling, (path, spp, image.max(), ceiling)
            assert image.max() > 0.3  # the plane is there, filtered
    for name in listing(found["folder"]):
        if name.endswith(".exr") and not name.startswith("."):
            assert np.isfinite(exr.read(os.path.join(found["folder"], name))[0]).all(), name


# --- a full disk ------------------------------------------------------------------

def full_disk_on(monkeypatch, calls):
    """The ``calls``-th file a bake writes (1 first; OpenEXR's writer's, or a streamed
    atlas's, which is whole when it is finished) fails with ENOSPC, having written part
    of its file, as a full disk does."""
    real_write, real_finish, seen = OpenEXR.File.write, exr.StreamedImage.finish, []

    def write(self, path):
        seen.append(path)
        if len(seen) == calls:
            with open(path, "wb") as handle:
                handle.write(b"v/1\x01partial")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_write(self, path)

    def finish(self, meta):
        seen.append(self._path)
        if len(seen) == calls:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real_finish(self, meta)
    monkeypatch.setattr(OpenEXR.File, "write", write)
    monkeypatch.setattr(exr.StreamedImage, "finish", finish)
    return seen


def udim_tiles(folder):
    folder.mkdir(exist_ok=True)
    return {number: write_float(folder / f"wall.{number}.exr",
                                np.full((8, 8, 3), 0.25 * k, dtype=np.float32))
            for k, number in enumerate((1001, 1002), start=1)}


BAKES = {
    "node atlas": lambda source, tiles, folder: cache.ensure_node_atlas(source, folder, "repeat"),
    "node tiles": lambda source, tiles, folder: cache.ensure_node_tiles(tiles, folder, "repeat"),
    "osl tiles": lambda source, tiles, folder: cache.ensure_tiles(tiles, folder, "repeat"),
}


@pytest.mark.parametrize("kind, calls", [("node atlas", 2), ("node tiles", 2), ("node tiles", 3),
                                         ("osl tiles", 2)])
def test_a_full_disk_leaves_no_file_of_the_bake_and_the_next_bake_is_whole(tmp_path, monkeypatch,
                                                                         kind, calls):
    """The second (or third) file of a bake fails: the files written before it go too (a
    level table without its atlas was left before), and the message is one line."""
    source = write_float(tmp_path / "plain.exr", np.full((8, 8, 3), 0.5, dtype=np.float32))
    tiles = udim_tiles(tmp_path / "tiles")
    folder = tmp_path / "cache"
    seen = full_disk_on(monkeypatch, calls)
    with pytest.raises(cache.CacheError) as caught:
        BAKES[kind](source, tiles, folder)
    assert len(seen) == calls
    message = str(caught.value)
    assert "\n" not in message and message.endswith("(No space left on device)"), message
    assert listing(folder) == []
    monkeypatch.undo()
    asset = BAKES[kind](source, tiles, folder)
    assert asset.baked and not BAKES[kind](source, tiles, folder).baked
    assert not [name for name in listing(folder) if name.startswith(".")]


def test_a_tiled_atlas_that_cannot_be_written_leaves_no_file(tmp_path, monkeypatch):
    """The tiled form is made from the streamed scanlines once they are whole; a disk that
    fills then leaves neither file (nor the level table), and the next bake is whole."""
    source = write_float(tmp_path / "plain.exr", np.full((8, 8, 3), 0.5, dtype=np.float32))
    folder = tmp_path / "cache"

    def failing(path, *args):
        with open(path, "wb") as handle:
            handle.write(b"v/1\x01partial")
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(exr, "write_mipmapped", failing)
    with pytest.raises(cache.CacheError) as caught:
        cache.ensure_node_atlas(source, folder, "repeat", file_form="tiled")
    message = str(caught.value)
    assert "\n" not in message and message.endswith("(No space left on device)"), message
    assert listing(folder) == []
    monkeypatch.undo()
    asset = cache.ensure_node_atlas(source, folder, "repeat", file_form="tiled")
    assert asset.baked and asset.meta["file_form"] == "tiled"
    assert not [name for name in listing(folder) if name.startswith(".")]


# --- a killed bake ------------------------------------------------------------------

#: A bake that stops for good as its atlas's file is finished (the level table's temporary
#: file written, the atlas's streamed), where the test kills it: ``python -c KILLED SOURCE FOLDER
#: READY``.
KILLED = r"""
import os, sys, time
from ewa_texture_filter.core import cache, exr

source, folder, ready = sys.argv[1:4]
def finish(self, meta):
    open(ready, "w").close()
    time.sleep(600)
exr.StreamedImage.finish = finish
cache.ensure_node_atlas(source, folder, "repeat")
"""


def killed_bake(source, folder, ready):
    process = subprocess.Popen([sys.executable, "-c", KILLED, source, str(folder), str(ready)])
    try:
        deadline = time.monotonic() + 120
        while not os.path.exists(ready):
            assert process.poll() is None and time.monotonic() < deadline, "the bake did not start"
            time.sleep(0.02)
    finally:
        process.send_signal(signal.SIGKILL)
        process.wait()


@pytest.mark.parametrize("next_bake", ["the same texture", "another texture"])
def test_the_next_bake_removes_what_a_killed_bake_left(tmp_path, next_bake):
    source = write_float(tmp_path / "a.exr", np.full((64, 64, 3), 0.5, dtype=np.float32))
    other = write_float(tmp_path / "b.exr", np.full((16, 16, 3), 0.25, dtype=np.float32))
    folder = tmp_path / "cache"
    killed_bake(source, folder, tmp_path / "ready")
    left = listing(folder)
    assert len([n for n in left if exr.TEMPORARY_MARK in n]) == 2  # the table's, the atlas's
    assert any(n.endswith(".lock") for n in left)
    asset = cache.ensure_node_atlas(source if next_bake == "the same texture" else other,
                                    folder, "repeat")
    assert asset.baked
    assert listing(folder) == sorted([os.path.basename(asset.path),
                                      os.path.basename(node_atlas.table_path(asset.path))])


#: Holds an asset's lock with a temporary file of its level table beside it, as a running
#: bake does, until RELEASE exists: ``python -c BAKING TARGET HOLDING RELEASE``.
BAKING = r"""
import os, sys, time
from ewa_texture_filter.core import asset_lock, exr

target, holding, release = sys.argv[1:4]
with asset_lock.locked(target):
    table = target[:-len(".exr")] + "-levels.exr"
    temporary = os.path.join(os.path.dirname(table), exr.temporary_prefix(table) + "x.exr")
    open(temporary, "wb").write(b"partial")
    open(holding, "w").close()
    while not os.path.exists(release):
        time.sleep(0.02)
    os.unlink(temporary)
"""


def test_a_running_bakes_files_are_not_taken_for_leftovers(tmp_path):
    """Another process's bake, writing its level table under its atlas's lock, keeps its
    temporary file while this process bakes in the same folder."""
    folder = tmp_path / "cache"
    folder.mkdir()
    holding, release = tmp_path / "holding", tmp_path / "release"
    process = subprocess.Popen([sys.executable, "-c", BAKING, str(folder / "busy-nodes.exr"),
                                str(holding), str(release)])
    try:
        deadline = time.monotonic() + 60
        while not holding.exists():
            assert process.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        busy = [n for n in listing(folder) if exr.TEMPORARY_MARK in n]
        assert len(busy) == 1 and f"{exr.TEMPORARY_MARK}{process.pid}-" in busy[0]
        other = write_float(tmp_path / "b.exr", np.full((8, 8, 3), 0.25, dtype=np.float32))
        assert cache.ensure_node_atlas(other, folder, "repeat").baked
        assert asset_lock.clean_leftovers(folder) == []
        assert busy[0] in listing(folder)
    finally:
        release.touch()
        process.wait(60)
    assert not [n for n in listing(folder) if n.startswith(".")]


def test_a_killed_writers_packed_and_memory_files_are_removed_by_the_next_bake(tmp_path):
    """An image's packed bytes and the pixels of an image in memory are written under
    ``packed/`` and ``memory/`` without a lock: a temporary file there whose writer is gone
    is removed by the next bake of the folder; a running writer's (this process's) stays."""
    folder = tmp_path / "cache"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    left = []
    for name in asset_lock.UNLOCKED_SUBFOLDERS:
        (folder / name).mkdir(parents=True)
        target = folder / name / "photo.png"
        left.append(folder / name / (exr.temporary_prefix(target).replace(
            f"-{os.getpid()}-", f"-{dead.pid}-") + ".png"))
        left[-1].write_bytes(b"half a file")
    running = folder / "memory" / (exr.temporary_prefix(folder / "memory" / "paint.png") + ".png")
    running.write_bytes(b"being written")
    source = write_float(tmp_path / "a.exr", np.full((16, 16, 3), 0.5, dtype=np.float32))
    assert cache.ensure_node_atlas(source, folder, "repeat").baked
    assert not any(path.exists() for path in left)
    assert running.exists()


# --- render -o onto what the scene reads ------------------------------------------

@pytest.mark.parametrize("target", ["the source texture", "the .blend", "a baked atlas"])
def test_render_onto_a_file_the_scene_reads_fails_before_any_work(project, target):
    blend = project / "scene.blend"
    if target == "a baked atlas":
        succeeded(cli("bake", blend, "--convert", "--save"))
        atlases = [n for n in listing(project / "ewa_textures") if n.endswith("-levels.exr")]
        output, why = project / "ewa_textures" / atlases[0], "in the bake folder"
    elif target == "the .blend":  # a .blend is opened by its bytes, whatever its name
        blend = project / "shot.exr"
        shutil.copy(project / "scene.blend", blend)
        output, why = blend, "it is the .blend being rendered"
    else:
        output, why = project / "textures" / "brick.png", "it is image 'brick.png''s file"
    before = {path: digest(path) for path in project.rglob("*") if path.is_file()}
    result = cli("render", blend, "--convert", "-o", output)
    line = one_line_error(result)
    assert line.startswith(f"error: {output}: the render reads this file (") and why in line, line
    assert "write it elsewhere" in line
    after = {path: digest(path) for path in project.rglob("*") if path.is_file()}
    assert after == before  # nothing written, nothing converted or baked
    assert "converted" not in result.stdout and "baked" not in result.stdout


def test_render_into_a_path_under_a_file_fails_before_any_work(project):
    blend = project / "scene.blend"
    for output in (project / "textures" / "brick.png" / "out.png",
                   project / "textures" / "brick.png" / "frames" / "f_####.png"):
        line = one_line_error(cli("render", blend, "--convert", "-o", output))
        frame = str(output).replace("####", "0001")  # the scene's frame 1
        assert line == (f"error: {frame}: cannot write: {project / 'textures' / 'brick.png'} "
                        "is a file, not a folder"), line
    assert not (project / "ewa_textures").exists()  # checked before the bake


# --- what info says ---------------------------------------------------------------

def test_info_and_the_pass_say_blenders_read_under_a_panoramic_camera(tmp_path):
    texture = write_float(tmp_path / "plain.exr", np.full((16, 16, 3), 0.5, dtype=np.float32))
    found = run_job("status", {"res": 24, "texture": texture,
                               "cameras": ["PERSP", "PANO:EQUIRECTANGULAR",
                                           "PANO:FISHEYE_EQUISOLID", "ORTHO"]}, tmp_path)
    for name in ("PERSP", "ORTHO"):
        assert found[name][0].startswith("Node path, "), found
        assert found[f"{name} wired"] == ["filter"], found
        assert found[f"{name} at 16 spp"].startswith("Texture pass on:"), found
    for name in ("PANO:EQUIRECTANGULAR", "PANO:FISHEYE_EQUISOLID"):
        assert found[name] == ["Blender's read: a panoramic camera gives no footprint"], found
        assert found[f"{name} wired"] == ["blender"], found  # what it says, at its cost
        assert found[f"{name} at 16 spp"] == (
            "Texture pass off: a panoramic camera gives no footprint (the node path filters "
            "nothing: no pass to take)"), found


def test_a_rebake_after_the_bake_folder_is_deleted_needs_no_save(project):
    blend = project / "scene.blend"
    succeeded(cli("bake", blend, "--convert", "--save"))
    saved = digest(blend)
    shutil.rmtree(project / "ewa_textures")
    result = succeeded(cli("bake", blend))
    assert result.stdout.splitlines()[-1] == f"{blend} is up to date: nothing to save"
    assert digest(blend) == saved and (project / "ewa_textures").is_dir()


def test_info_says_what_a_render_does_when_the_source_is_missing(project):
    """A lost source with no bake: the render's bake fails, which ``info`` says; a lost
    source beside its bake (a render-farm node): the render reads the atlas baked before."""
    blend = project / "scene.blend"
    texture = project / "textures" / "brick.png"
    moved = project / "brick.png"
    os.replace(texture, moved)
    info = json.loads(succeeded(cli("info", blend, "--convert", "--json")).stdout)
    entry = info["textures"][0]
    assert entry["problem"].endswith("texture file not found") and not entry["cached"]
    assert entry["path"] == "Blender's read, or none: its bake fails (a background render stops)"
    os.replace(moved, texture)
    succeeded(cli("bake", blend, "--convert", "--save"))
    os.unlink(texture)
    info = json.loads(succeeded(cli("info", blend, "--json")).stdout)
    entry = info["textures"][0]
    assert entry["problem"] is None and entry["cached"], entry
    assert entry["note"] == "source missing, using the atlas baked before"
    assert entry["path"].startswith(("Node path, ", "Texture pass: the node path")), entry["path"]
    text = succeeded(cli("info", blend)).stdout
    assert "    note: source missing, using the atlas baked before" in text
