# SPDX-License-Identifier: GPL-3.0-or-later
"""Bad input (issue 5): a clear one-line error naming the file and the fault, or a
correct result; nothing is left half-written and nothing cached is corrupted.

Every case goes through the cache (``cache.ensure_atlas``), the path the add-on takes,
and lists the folders afterwards.
"""

import contextlib
import json
import os
import shutil
import struct
import subprocess
import sys
import tempfile
import time
import zlib

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import pytest
from footprints import random_footprints
from PIL import Image

from ewa_texture_filter.core import (box_pyramid, cache, constants, exact, exr, kernels, osl_atlas,
                                     reference, source_image, weightmap)
from ewa_texture_filter.core.footprint import level_sizes
from ewa_texture_filter.core.wrap import WRAPS

SPEC = {"kernel": "gaussian", "layout": "2d", "size": 64}


def listing(folder):
    return sorted(os.listdir(folder))


def write_png(path, image):
    Image.fromarray(np.asarray(image, dtype=np.uint8)).save(path)
    return path


def png_claiming(path, width, height):
    """A valid 2 x 2 PNG whose header (CRC fixed) claims another size."""
    write_png(path, np.zeros((2, 2, 3)))
    data = bytearray(path.read_bytes())
    ihdr = 8 + 4  # signature, then the IHDR chunk's length field
    data[ihdr + 4:ihdr + 12] = struct.pack(">II", width, height)
    data[ihdr + 17:ihdr + 21] = struct.pack(">I", zlib.crc32(bytes(data[ihdr:ihdr + 17])))
    path.write_bytes(bytes(data))


def make_bad_sources(folder):
    """Each unusable source with the error type and the fault its message must name."""
    valid = write_png(folder / "valid.png", np.random.default_rng(1).integers(0, 256, (64, 64, 3)))
    data = valid.read_bytes()
    (folder / "truncated.png").write_bytes(data[:len(data) // 2])
    (folder / "signature-only.png").write_bytes(data[:8] + b"\0" * 200)
    exr.write(folder / "valid.exr", np.ones((64, 64, 3), np.float32), {"kind": "test"})
    data = (folder / "valid.exr").read_bytes()
    (folder / "truncated.exr").write_bytes(data[:len(data) // 2])
    (folder / "empty.png").write_bytes(b"")
    (folder / "text.png").write_text("this is not a picture\n")
    (folder / "notes.xyz").write_text("a format no one reads\n")
    (folder / "folder.png").mkdir()
    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    OpenEXR.File(header, {name: np.ones((4, 4), np.float32) for name in "RGBAZ"}).write(
        str(folder / "five.exr"))
    png_claiming(folder / "giant.png", 100_000, 100_000)
    for name in ("valid.png", "valid.exr"):
        os.unlink(folder / name)
    return {
        "missing.png": (cache.CacheError, "texture file not found"),
        "folder.png": (cache.CacheError, "texture file is a folder, not a file"),
        "empty.png": (source_image.TextureError, "file is empty (0 bytes)"),
        "text.png": (source_image.TextureError, "cannot read image (Not a PNG file)"),
        "signature-only.png": (source_image.TextureError, "cannot read image"),
        "truncated.png": (source_image.TextureError, "cannot read image"),
        "truncated.exr": (source_image.TextureError, "cannot read image"),
        "notes.xyz": (source_image.TextureError,
                      "cannot read image (OpenImageIO could not find a format reader"),
        "five.exr": (source_image.TextureError, "5 channels; textures need 1 to 4"),
        # OIIO's own check:
        "giant.png": (source_image.TextureError, "Image claimed to be 100000x100000"),
    }


def test_unusable_sources_are_refused_in_one_line_and_leave_nothing(tmp_path):
    sources, folder = tmp_path / "src", tmp_path / "cache"
    sources.mkdir()
    cases = make_bad_sources(sources)
    before = listing(sources)
    for name, (error, fault) in cases.items():
        with pytest.raises(error) as caught:
            cache.ensure_atlas(sources / name, folder, "repeat")
        message = str(caught.value)
        assert message.startswith(f"{sources / name}: ") and fault in message, message
        assert "\n" not in message
        assert not folder.exists() or listing(folder) == [], name
    assert listing(sources) == before


# --- baked files damaged after the bake -----------------------------------------

def bake(kind, folder):
    if kind == "atlas":
        image = np.random.default_rng(2).integers(0, 256, (40, 50, 3))
        source = write_png(folder.parent / "t.png", image)
        return (lambda: cache.ensure_atlas(source, folder, "repeat")), osl_atlas.read_mip
    return (lambda: cache.ensure_weight_map(folder, SPEC)), weightmap.load


@pytest.mark.parametrize("kind", ["atlas", "weight map"])
@pytest.mark.parametrize("damage, fault", [("truncated", "file is truncated"),
                                           ("zero bytes", "not a readable EXR file")])
def test_a_damaged_baked_file_is_refused_on_read_and_baked_again(tmp_path, kind, damage, fault):
    folder = tmp_path / "cache"
    ensure, read = bake(kind, folder)
    asset = ensure()
    good = open(asset.path, "rb").read()
    open(asset.path, "wb").write(good[:len(good) // 2] if damage == "truncated" else b"")
    with pytest.raises(exr.ExrError) as caught:
        read(asset.path)
    assert str(caught.value).startswith(f"{asset.path}: ") and fault in str(caught.value)
    again = ensure()
    assert again.baked and again.path == asset.path
    assert open(asset.path, "rb").read() == good
    read(asset.path)
    assert listing(folder) == [os.path.basename(asset.path)]


def test_an_asset_name_taken_by_a_folder_is_reported_and_leaves_no_temporary(tmp_path):
    source = write_png(tmp_path / "t.png", np.zeros((4, 4, 3)))
    folder = tmp_path / "cache"
    name = os.path.basename(cache.ensure_atlas(source, folder, "repeat").path)
    os.unlink(folder / name)
    (folder / name).mkdir()
    with pytest.raises(cache.CacheError) as caught:
        cache.ensure_atlas(source, folder, "repeat")
    assert str(caught.value) == f"{folder / name}: cannot write the baked file (Is a directory)"
    assert listing(folder) == [name] and listing(folder / name) == []


# --- the cache folder ----------------------------------------------------------

def _writable(folder):
    try:
        handle, path = tempfile.mkstemp(dir=folder)
    except OSError:
        return False
    os.close(handle)
    os.unlink(path)
    return True


@contextlib.contextmanager
def read_only(folder):
    """Make ``folder`` unwritable for this process. chmod is enough for a normal user;
    root ignores it, so then the folder is made immutable (chattr +i, which binds root
    too); when neither works here the test is skipped, saying so."""
    os.chmod(folder, 0o555)
    immutable = False
    try:
        if _writable(folder) and shutil.which("chattr"):
            immutable = subprocess.run(["chattr", "+i", str(folder)],
                                       capture_output=True).returncode == 0
        if _writable(folder):
            pytest.skip("cannot make a folder read-only: running as root (chmod is ignored) "
                        "and chattr +i is unavailable or not permitted on this file system")
        yield
    finally:
        if immutable:
            subprocess.run(["chattr", "-i", str(folder)], check=True)
        os.chmod(folder, 0o755)


def test_a_read_only_cache_folder_serves_its_assets_and_refuses_to_bake(tmp_path):
    folder = tmp_path / "cache"
    cached = write_png(tmp_path / "cached.png", np.full((8, 8, 3), 200))
    other = write_png(tmp_path / "other.png", np.full((8, 8, 3), 100))
    asset = cache.ensure_atlas(cached, folder, "repeat")
    with read_only(folder):
        again = cache.ensure_atlas(cached, folder, "repeat")
        assert not again.baked and again.path == asset.path
        for attempt in (lambda: cache.ensure_atlas(other, folder, "repeat"),
                        lambda: cache.ensure_weight_map(folder, SPEC)):
            with pytest.raises(cache.CacheError) as caught:
                attempt()
            message = str(caught.value)
            assert message.startswith(f"{folder}: cannot write in the cache folder ("), message
            assert "Permission denied" in message or "Operation not permitted" in message
        assert listing(folder) == [os.path.basename(asset.path)]
    osl_atlas.read_mip(asset.path)


def test_a_cache_folder_that_is_a_file_or_lies_under_one_is_refused(tmp_path):
    source = write_png(tmp_path / "t.png", np.zeros((4, 4, 3)))
    blocker = tmp_path / "blocker"
    blocker.write_text("a file where the cache folder should be")
    with pytest.raises(cache.CacheError) as caught:
        cache.ensure_atlas(source, blocker, "repeat")
    assert str(caught.value) == f"{blocker}: the cache folder is a file, not a folder"
    with pytest.raises(cache.CacheError) as caught:
        cache.ensure_atlas(source, blocker / "cache", "repeat")
    assert str(caught.value) == (f"{blocker / 'cache'}: cannot create the cache folder "
                                 "(Not a directory)")
    assert blocker.read_text() == "a file where the cache folder should be"
    assert listing(tmp_path) == ["blocker", "t.png"]


BAKER = """
import json, os, sys, time
from ewa_texture_filter.core import cache
source, folder, ready, go = sys.argv[1:5]
open(ready, "w").close()
while not os.path.exists(go):
    time.sleep(0.002)
asset = cache.ensure_atlas(source, folder, "repeat")
print(json.dumps({"baked": asset.baked, "path": asset.path, "key": asset.meta["cache_key"]}))
"""


def test_two_processes_baking_the_same_texture_at_once_make_one_correct_file(tmp_path):
    image = np.random.default_rng(3).integers(0, 256, (1024, 1024, 3))
    source = write_png(tmp_path / "t.png", image)
    folder = tmp_path / "cache"
    go = tmp_path / "go"
    processes = [subprocess.Popen([sys.executable, "-c", BAKER, source, str(folder),
                                   str(tmp_path / f"ready{n}"), str(go)],
                                  stdout=subprocess.PIPE, text=True) for n in range(2)]
    try:
        deadline = time.monotonic() + 120
        while not all((tmp_path / f"ready{n}").exists() for n in range(2)):
            assert time.monotonic() < deadline and all(p.poll() is None for p in processes)
            time.sleep(0.01)
        go.touch()  # both start together; the bake takes far longer than the start skew
        results = [json.loads(p.communicate(timeout=120)[0]) for p in processes]
    finally:
        for process in processes:
            if process.poll() is None:
                process.kill()
                process.wait()
    assert sorted(result["baked"] for result in results) == [False, True]
    assert results[0]["path"] == results[1]["path"] and results[0]["key"] == results[1]["key"]
    levels, meta = osl_atlas.read_mip(results[0]["path"])  # complete, pixels match their hash
    assert meta["cache_key"] == cache.texture_key(source, None, None, "repeat")
    assert listing(folder) == [os.path.basename(results[0]["path"])]


# --- tiny and thin textures: correct results -------------------------------------

PAD_MODES = {"repeat": "wrap", "extend": "edge", "clip": "constant", "mirror": "symmetric"}


def cell_averages(level0, w, h):
    """Exact area averages on a w x h grid, brute force on a common refinement."""
    height, width = level0.shape[:2]
    nx, ny = np.lcm(width, w), np.lcm(height, h)
    fine = np.repeat(np.repeat(level0, ny // height, 0), nx // width, 1)
    return fine.reshape(h, ny // h, w, nx // w, -1).mean(axis=(1, 3))


@pytest.mark.parametrize("shape", [(1, 1), (1, 13), (13, 1), (1, 256), (256, 1)])
@pytest.mark.parametrize("wrap", WRAPS)
def test_tiny_and_thin_textures_bake_and_filter_correctly(tmp_path, shape, wrap):
    image = np.random.default_rng(sum(shape)).integers(0, 256, shape + (3,))
    source = write_png(tmp_path / "thin.png", image)
    asset = cache.ensure_atlas(source, tmp_path / "cache", wrap, colorspace="Non-Color")
    levels, meta = osl_atlas.read_mip(asset.path)
    atlas, _ = exr.read(asset.path)
    level0 = (image / 255.0).astype(np.float16).astype(np.float64)  # as stored (half)
    g = meta["gutter"]
    for level, (x, y, w, h) in zip(levels, osl_atlas.level_rects(meta)):
        np.testing.assert_allclose(level, cell_averages(image / 255.0, w, h), atol=5e-4)
        framed = np.pad(level, ((g, g), (g, g), (0, 0)), mode=PAD_MODES[wrap])
        np.testing.assert_array_equal(atlas[y - g:y + h + g, x - g:x + w + g], framed)

    height, width = shape
    t0, J = random_footprints(np.random.default_rng(4), 600, width, height)
    filtered = reference.mirror_filter(levels, t0, J, kernels.gaussian(), wrap=wrap)
    assert np.all(np.isfinite(filtered))
    low = 0.0 if wrap == "clip" else level0.min(axis=(0, 1))
    assert np.all((filtered >= low - 1e-6) & (filtered <= level0.max(axis=(0, 1)) + 1e-6))
    if shape == (1, 1):
        if wrap != "clip":  # one texel everywhere: every lookup is that texel
            np.testing.assert_allclose(filtered, np.broadcast_to(level0[0, 0], filtered.shape),
                                       atol=1e-6)
        return
    # Against the exact integral, for footprints up to a quarter of the long side: beyond
    # that, mip levels blend a texture's interior into its edge, which "extend" repeats
    # outward, for any texture shape (13 x 13 as much as 1 x 13).
    fits = np.linalg.svd(J, compute_uv=False)[:, 0] <= max(shape) / 4
    assert fits.sum() >= 50
    truth = exact.exact_filter(level0, t0[fits], J[fits], sigma_px=constants.DEFAULT_SIGMA_PX,
                               wrap=wrap)
    # White noise is the hardest texture there is: on a 256^2 one the filter's squared
    # error is 4e-4 to 5.5e-4 of the variance (per wrap mode); thin ones, all border,
    # measure 2.4e-4 to 1.5e-3. Twice that would be a fault.
    error = ((filtered[fits] - truth) ** 2).mean() / level0.var()
    assert error < 3e-3, error


# --- a 16384^2 texture ------------------------------------------------------------

HUGE = """
import json, os, resource, sys
import numpy as np, OpenImageIO as oiio
from ewa_texture_filter.core import cache
size, source, folder = int(sys.argv[1]), sys.argv[2], sys.argv[3]
# Grey 8-bit, code (7x + 3y) mod 256: every code equally often. An uncompressed TIFF,
# written in strips, is quick to make and small to hold.
spec = oiio.ImageSpec(size, size, 1, oiio.UINT8)
spec.attribute("compression", "none")
out = oiio.ImageOutput.create(source)
out.open(source, spec)
x = np.arange(size)
for y0 in range(0, size, 1024):
    y = np.arange(y0, min(y0 + 1024, size))
    codes = ((7 * x + 3 * y[:, None]) % 256).astype(np.uint8)
    out.write_scanlines(y0, y0 + len(y), 0, codes[:, :, None])
out.close()
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
asset = cache.ensure_atlas(source, folder, "repeat")
peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
os.unlink(source)
print(json.dumps({"before": before, "peak": peak, "path": asset.path, "baked": asset.baked}))
"""


def test_a_16384_texture_bakes_correctly_within_a_memory_bound(tmp_path):
    size = 16384
    folder = tmp_path / "cache"
    run = subprocess.run([sys.executable, "-c", HUGE, str(size), str(tmp_path / "huge.tif"),
                          str(folder)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    result = json.loads(run.stdout)
    meta = exr.read_meta(result["path"])
    assert result["baked"]
    assert (meta["width"], meta["height"], meta["channels"], meta["levels"]) == (size, size, 1, 15)
    assert listing(folder) == [os.path.basename(result["path"])] and listing(tmp_path) == ["cache"]

    # The bound, from the sizes: the half-float atlas, levels 1 and down as float32
    # (built before they are placed), and a few float32 strips in flight. Reading the
    # whole texture first, as the bake once did, holds up to 3 float copies of it (12
    # bytes per texel and channel) and fails it.
    layout = osl_atlas.atlas_layout(size, size)
    atlas_bytes = layout.width * layout.height * 2
    level_bytes = sum(w * h * 4 for w, h in level_sizes(size, size)[1:])
    bound = atlas_bytes + level_bytes + 8 * box_pyramid.STRIP_BYTES
    assert result["peak"] - result["before"] <= bound, (result, bound)

    # Content: texels of level 0 and the 1 x 1 level's mean, read row by row from the file.
    codes = np.arange(256)[None, :, None].repeat(3, axis=2)
    linear = source_image.load_texture(write_png(tmp_path / "ramp.png", codes)).pixels[0, :, 0]
    linear = linear.astype(np.float64)
    image = oiio.ImageInput.open(result["path"])
    try:
        def row(y):
            return image.read_scanlines(0, 0, y, y + 1, 0, 0, 1, oiio.FLOAT).reshape(-1)
        g = meta["gutter"]
        for y in (0, 1, 5000, size - 1):
            x = np.arange(size)
            np.testing.assert_allclose(row(g + y)[g:g + size], linear[(7 * x + 3 * y) % 256],
                                       rtol=1e-3, atol=1e-6)
        x1, y1 = meta["level_rects"][-1][:2]
        assert row(y1)[x1] == pytest.approx(linear.mean(), rel=1e-3)
    finally:
        image.close()
    os.unlink(result["path"])


def test_values_the_atlas_cannot_hold_are_clamped_and_counted(tmp_path):
    """A float texture with NaN, inf and values beyond half range bakes a finite atlas
    (one bad texel would poison every footprint touching it) and says how many: the
    NaN and inf texels read as transparent black (``source_image.finite_texels``), the
    finite values beyond half range are clamped to it."""
    pixels = np.full((8, 8, 3), 0.5, dtype=np.float32)
    pixels[0, 0] = np.nan
    pixels[1, 1] = np.inf
    pixels[2, 2] = 1e6
    source = tmp_path / "hdr.exr"
    buf = oiio.ImageBuf(oiio.ImageSpec(8, 8, 3, oiio.FLOAT))
    buf.set_pixels(oiio.ROI(), pixels)
    assert buf.write(str(source))
    meta = osl_atlas.bake_mip(str(source), str(tmp_path / "atlas.exr"), "repeat")
    levels, _ = osl_atlas.read_mip(str(tmp_path / "atlas.exr"))
    assert all(np.isfinite(level).all() for level in levels)
    assert meta["clamped_values"] == 3 and meta["non_finite_texels"] == 2
    assert (levels[0][0, 0] == 0.0).all() and (levels[0][1, 1] == 0.0).all()
    assert (levels[0][2, 2] == np.float16(65504)).all()
