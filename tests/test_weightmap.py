# SPDX-License-Identifier: GPL-3.0-or-later
"""Weight maps: baking, lookups, the layout rules, and refusing bad files."""

import json
import os

import numpy as np
import OpenEXR
import pytest

from ewa_texture_filter.core import constants, exr, kernels, weightmap

GAUSS = kernels.gaussian()


def sample_points(n=200_000, seed=5):
    return np.random.default_rng(seed).uniform(-1, 1, (2, n))


def test_default_1d_table_tracks_analytic_weights():
    table = weightmap.bake(GAUSS, "1d", constants.DEFAULT_TABLE_SIZE)
    x, y = sample_points()
    inside = x * x + y * y <= 1.0
    error = table.lookup(x, y) - GAUSS.evaluate(x, y)
    assert np.abs(error[inside]).max() < 1e-4
    assert table.values[0] == 1.0  # r^2 nodes include the peak


def test_quarter_map_equals_2d_map_at_a_quarter_of_the_memory():
    full = weightmap.bake(GAUSS, "2d", 256)
    quarter = weightmap.bake(GAUSS, "quarter", 128)
    x, y = sample_points()
    for interp in ("linear", "nearest"):
        assert np.abs(full.lookup(x, y, interp) - quarter.lookup(x, y, interp)).max() <= 1e-6
    assert quarter.nbytes * 4 == full.nbytes


def test_1d_r_and_r2_indexing_agree_with_the_kernel():
    x, y = sample_points(50_000)
    inside = x * x + y * y <= 1
    for indexing in ("r", "r2"):
        table = weightmap.bake(GAUSS, "1d", 1024, indexing=indexing)
        # r: clamped beyond the last texel centre, a first-order error of slope x step / 2
        assert np.abs(table.lookup(x, y) - GAUSS.evaluate(x, y))[inside].max() < 6e-5


@pytest.mark.parametrize("kernel, layout", [(kernels.box(), "1d"), (kernels.tent(), "1d"),
                                            (kernels.elliptical_gaussian(), "quarter"),
                                            (kernels.elliptical_gaussian(), "1d")])
def test_layouts_the_symmetry_forbids_are_refused(kernel, layout):
    with pytest.raises(ValueError, match=kernel.symmetry.value):
        weightmap.bake(kernel, layout, 64)


def test_general_kernel_needs_and_gets_a_2d_map():
    k = kernels.elliptical_gaussian()
    table = weightmap.bake(k, "2d", 512)
    x, y = sample_points(20_000)
    mask = (np.abs(x) < 0.9) & (np.abs(y) < 0.9)
    err = np.abs(table.lookup(x, y) - k.evaluate(x, y))[mask]
    assert np.median(err) < 1e-4


@pytest.mark.parametrize("layout, size", [("2d", 64), ("quarter", 32), ("1d", 256)])
def test_save_load_round_trip(tmp_path, layout, size):
    table = weightmap.bake(GAUSS, layout, size)
    path = tmp_path / "w.exr"
    weightmap.save(table, path)
    back = weightmap.load(path)
    assert np.array_equal(back.values, table.values)
    assert (back.layout, back.indexing, back.kernel) == (table.layout, table.indexing, table.kernel)


def _write_raw(path, pixels, meta):
    header = {"compression": OpenEXR.NO_COMPRESSION, "type": OpenEXR.scanlineimage}
    if meta is not None:
        header[exr.META_KEY] = meta if isinstance(meta, str) else json.dumps(meta)
    OpenEXR.File(header, {"Y": pixels}).write(str(path))


def _good_meta(table):
    pixels = table.values[None, :] if table.layout == "1d" else table.values
    return {"kind": "weight-map", "layout": table.layout, "indexing": table.indexing,
            "size": table.size, "kernel": table.kernel, "format_version": constants.FORMAT_VERSION,
            "content_hash": exr.content_hash(pixels[:, :, None].astype(np.float32))}, pixels


@pytest.mark.parametrize("change, message", [
    (None, "missing 'ewa:meta'"),
    ({"format_version": 99}, "format version 99"),
    ({"kind": "mip-atlas"}, "expected 'weight-map'"),
    ({"layout": "hex"}, "unknown layout"),
    ({"layout": "quarter", "indexing": None}, "do not match"),
    ({"kernel": {"kernel": "box", "symmetry": "biaxial"}}, "cannot hold"),
    ({"indexing": "r3"}, "unknown indexing"),
    ({"size": 512}, "do not match"),
    ({"content_hash": "0" * 64}, "content hash"),
    ("not json", "not valid JSON"),
])
def test_bad_metadata_is_refused_naming_file_and_fault(tmp_path, change, message):
    table = weightmap.bake(GAUSS, "1d", 64)
    meta, pixels = _good_meta(table)
    if change is None:
        meta = None
    elif isinstance(change, str):
        meta = change
    else:
        meta.update(change)
    path = tmp_path / "bad.exr"
    _write_raw(path, pixels.astype(np.float32), meta)
    with pytest.raises(exr.ExrError, match=message) as info:
        weightmap.load(path)
    assert str(path) in str(info.value)


def test_non_exr_and_missing_files_are_refused(tmp_path):
    junk = tmp_path / "junk.exr"
    junk.write_bytes(b"this is not an exr")
    with pytest.raises(exr.ExrError, match="not a readable EXR"):
        weightmap.load(junk)
    with pytest.raises(exr.ExrError, match="no such file"):
        weightmap.load(tmp_path / "absent.exr")


def test_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    def explode(*args, **kwargs):
        raise OSError("disk full")
    monkeypatch.setattr(OpenEXR.File, "write", explode)
    with pytest.raises(OSError):
        weightmap.save(weightmap.bake(GAUSS, "1d", 64), tmp_path / "w.exr")
    assert list(tmp_path.iterdir()) == []


def test_written_files_are_readable_by_others_as_the_umask_allows(tmp_path):
    """Baked files are shared (a render farm's nodes read them): not mkstemp's 0600."""
    path = tmp_path / "shared.exr"
    weightmap.save(weightmap.bake(kernels.gaussian(), "1d", 16), path)
    mask = os.umask(0o022)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
