# SPDX-License-Identifier: GPL-3.0-or-later
"""UDIM tiles in the core: which tile a UV reads, which tiles UV boxes reach, the one
atlas holding every baked tile, its tile table, and the cache around them."""

import os

import numpy as np
import OpenEXR
import pytest
from PIL import Image

from ewa_texture_filter.core import cache, exr, osl_atlas, source_image, udim


def write_png(path, seed, shape):
    image = np.random.default_rng(seed).integers(0, 256, shape, dtype=np.uint8)
    Image.fromarray(image).save(path)
    return str(path)


def raw_atlas(path):
    return next(iter(OpenEXR.File(str(path)).channels().values())).pixels


# --- which tile ---------------------------------------------------------------

def test_a_uv_reads_the_tile_cycles_picks_by_truncation():
    uv = [[0.25, 0.5], [-0.5, 0.2], [0.3, -0.9], [1.0, 0.0], [9.99, 99.5],
          [-1.0, 0.5], [10.0, 0.5], [0.5, -1.0], [np.nan, 0.5]]
    numbers, local = udim.tile_of(uv)
    assert numbers.tolist() == [1001, 1001, 1001, 1002, 2000, 0, 0, 0, 0]
    # within its tile a point keeps its offset, negative ones too (the extension mode's)
    np.testing.assert_allclose(local[:5], [[0.25, 0.5], [-0.5, 0.2], [0.3, -0.9], [0, 0],
                                           [0.99, 0.5]], atol=1e-12)


def test_reached_tiles_are_those_a_face_bounding_box_touches_without_its_far_edges():
    boxes = {  # face UV box -> tiles its points read
        ((0.0, 0.0), (1.0, 1.0)): {1001},  # a whole tile, edges on the next ones
        ((1.0, 0.0), (2.0, 1.0)): {1002},
        ((0.5, 0.5), (1.5, 1.5)): {1001, 1002, 1011, 1012},  # straddles four tiles
        ((-0.5, -0.5), (0.5, 0.5)): {1001},  # (-1, 0) truncates to the first column
        ((-3.0, 0.2), (-1.0, 0.4)): set(),  # left of every tile
        ((9.5, 0.2), (12.0, 0.4)): {1010},  # the tenth column is the last
        ((2.0, 3.0), (2.0, 3.0)): {1033},  # a point on a corner reads the tile it starts
        ((0.2, 98.5), (0.3, 140.0)): {1981, 1991},  # beyond row 99 nothing
    }
    for (lo, hi), tiles in boxes.items():
        assert udim.reached([lo], [hi]) == tiles, (lo, hi)
    los, his = zip(*boxes)
    assert udim.reached(los, his) == set().union(*boxes.values())
    assert udim.reached([(np.nan, 0.0)], [(0.5, 0.5)]) == set()


def test_tile_paths_follow_blenders_tokens():
    assert udim.tile_path("/t/skin.<UDIM>.png", 1012) == "/t/skin.1012.png"
    assert udim.tile_path("/t/skin_<UVTILE>.exr", 1012) == "/t/skin_u2_v2.exr"
    with pytest.raises(ValueError, match="needs a <UDIM> or <UVTILE> token"):
        udim.tile_path("/t/skin.1001.png", 1001)
    for bad in (1000, 2001, 1001.0, True):
        with pytest.raises(ValueError, match="not a UDIM tile number"):
            udim.grid(bad)


def test_shelves_hold_every_tile_without_overlap():
    sizes = {1001: (30, 20), 1002: (10, 40), 1003: (25, 5), 1011: (7, 7), 1099: (1, 1)}
    positions, (width, height) = udim.pack(sizes)
    taken = np.zeros((height, width), dtype=int)
    for number, (x, y) in positions.items():
        w, h = sizes[number]
        taken[y:y + h, x:x + w] += 1
    assert taken.max() == 1 and taken.sum() == sum(w * h for w, h in sizes.values())
    assert positions[1001] == (0, 0) and positions[1002] == (30, 0)  # shelves of ceil(sqrt(5))


def test_the_tile_table_reads_back_and_holds_what_float32_holds_exactly():
    entries = {1001: (0, 0, 4096, 4096), 1012: (16383, 8196, 4095, 16385), 2000: (1, 2, 3, 4)}
    pixels = udim.table_pixels(entries)
    assert pixels.shape == (300, 30, 4) and pixels.dtype == np.float32
    assert udim.read_table(pixels) == entries
    assert (pixels[3:6, 3:6] == (16383, 8196, 4095, 16385)).all()  # tile 1012: a 3 x 3 block
    with pytest.raises(ValueError, match="exactly"):
        udim.table_pixels({1001: (1 << 24, 0, 4, 4)})
    with pytest.raises(ValueError, match="exactly"):
        udim.table_pixels({1001: (0, 0, 0, 4)})
    pixels[4, 4, 0] += 1
    with pytest.raises(ValueError, match="unequal texels"):
        udim.read_table(pixels)


# --- one atlas for the tiles --------------------------------------------------

def tiles_on_disk(folder):
    return {1001: write_png(folder / "t.1001.png", 1, (40, 30, 3)),  # RGB, odd sizes
            1002: write_png(folder / "t.1002.png", 2, (17, 64, 3)),
            1013: write_png(folder / "t.1013.png", 3, (8, 8, 3))}


@pytest.mark.parametrize("wrap", ["repeat", "mirror", "clip", "extend"])
def test_each_tile_in_the_udim_atlas_is_its_own_atlas_where_the_table_says(tmp_path, wrap):
    tiles = tiles_on_disk(tmp_path)
    meta = osl_atlas.bake_tiles(tiles, tmp_path / "u.exr", tmp_path / "u-tiles.exr", wrap)
    entries, _ = osl_atlas.read_tile_table(tmp_path / "u-tiles.exr")
    assert sorted(entries) == [1001, 1002, 1013] and meta["channels"] == 3
    atlas = raw_atlas(tmp_path / "u.exr")
    assert atlas.shape == (meta["height"], meta["width"], 3)
    for number, path in tiles.items():
        osl_atlas.bake_mip(path, tmp_path / f"{number}.exr", wrap)
        alone = raw_atlas(tmp_path / f"{number}.exr")
        x, y, width, height = entries[number]
        assert (width, height) == Image.open(path).size
        # byte for byte: levels, gutters and the unused area
        assert np.array_equal(atlas[y:y + alone.shape[0], x:x + alone.shape[1]], alone)
    levels, _ = osl_atlas.read_tiles(tmp_path / "u.exr")
    assert levels[1002][0].shape == (17, 64, 3) and len(levels[1002]) == 7


def test_tiles_of_fewer_channels_take_the_atlas_channel_count(tmp_path):
    grey = write_png(tmp_path / "g.png", 4, (16, 16))
    rgba = write_png(tmp_path / "a.png", 5, (16, 16, 4))
    osl_atlas.bake_tiles({1001: grey, 1002: rgba}, tmp_path / "u.exr", tmp_path / "u-tiles.exr",
                         "repeat", dtype="float")
    levels, meta = osl_atlas.read_tiles(tmp_path / "u.exr")
    assert meta["channels"] == 4 and meta["alpha"] == "premultiplied"
    osl_atlas.bake_mip(grey, tmp_path / "g.exr", "repeat", dtype="float")
    alone, _ = osl_atlas.read_mip(tmp_path / "g.exr")
    for promoted, level in zip(levels[1001], alone):
        assert np.array_equal(promoted[..., :3], np.repeat(level, 3, axis=2))
        assert (promoted[..., 3] == 1.0).all()


def test_a_table_from_another_bake_is_refused(tmp_path):
    tiles = tiles_on_disk(tmp_path)
    osl_atlas.bake_tiles(tiles, tmp_path / "u.exr", tmp_path / "u-tiles.exr", "repeat")
    osl_atlas.bake_tiles({1001: tiles[1001]}, tmp_path / "v.exr", tmp_path / "v-tiles.exr",
                         "repeat")
    os.replace(tmp_path / "v-tiles.exr", tmp_path / "u-tiles.exr")
    with pytest.raises(exr.ExrError, match="baked with another atlas"):
        osl_atlas.read_tiles(tmp_path / "u.exr")


def test_bad_tiles_are_refused_before_anything_is_written(tmp_path):
    with pytest.raises(ValueError, match="at least one tile"):
        osl_atlas.bake_tiles({}, tmp_path / "u.exr", tmp_path / "t.exr", "repeat")
    with pytest.raises(ValueError, match="tile 999: not a UDIM tile number"):
        osl_atlas.bake_tiles({999: "x.png"}, tmp_path / "u.exr", tmp_path / "t.exr", "repeat")
    with pytest.raises(source_image.TextureError, match="missing.png: no such file"):
        osl_atlas.bake_tiles({1001: str(tmp_path / "missing.png")}, tmp_path / "u.exr",
                             tmp_path / "t.exr", "repeat")
    assert os.listdir(tmp_path) == []


# --- cached -------------------------------------------------------------------

def test_cached_tiles_bake_once_and_again_when_a_tile_or_the_table_changes(tmp_path):
    tiles = tiles_on_disk(tmp_path)
    folder = tmp_path / "cache"
    first = cache.ensure_tiles(tiles, folder, "repeat", stem="t")
    assert first.baked and os.path.isfile(cache.table_path(first.path))
    assert os.path.basename(cache.table_path(first.path)) == os.path.basename(first.path)[:-4] + "-tiles.exr"
    again = cache.ensure_tiles(tiles, folder, "repeat", stem="t")
    assert not again.baked and again.path == first.path
    fewer = cache.ensure_tiles({1001: tiles[1001]}, folder, "repeat", stem="t")  # other tiles reached
    assert fewer.baked and fewer.path != first.path
    os.remove(cache.table_path(first.path))
    assert cache.ensure_tiles(tiles, folder, "repeat", stem="t").baked
    write_png(tiles[1002], 9, (17, 64, 3))
    changed = cache.ensure_tiles(tiles, folder, "repeat", stem="t")
    assert changed.baked and changed.path != first.path
    kept = [changed.path, cache.table_path(changed.path)]
    removed = cache.clean(folder, keep=kept)
    assert sorted(os.listdir(folder)) == sorted(os.path.basename(p) for p in kept)
    assert len(removed) == 4  # the first and the one-tile asset, each atlas and table
    with pytest.raises(cache.CacheError, match="tile 1001's file not found"):
        cache.ensure_tiles({1001: str(tmp_path / "gone.png")}, folder, "repeat")


# --- the node path's tile atlases ----------------------------------------------

def test_node_tiles_are_each_tiles_node_atlas_under_one_level_table(tmp_path):
    from ewa_texture_filter.core import node_atlas
    tiles = {n: write_png(tmp_path / f"t.{n}.png", n, (48, 40, 3)) for n in (1001, 1002, 1011)}
    asset = cache.ensure_node_tiles(tiles, tmp_path / "out", "repeat", stem="t")
    assert asset.baked and asset.meta["kind"] == node_atlas.TABLE_KIND
    template = cache.node_tiles_template(asset.path)
    assert node_atlas.TILE_TOKEN in template
    table, _ = exr.read(asset.path, kind=node_atlas.TABLE_KIND)
    for number, path in tiles.items():  # byte for byte the atlas of the tile alone
        alone = cache.ensure_node_atlas(path, tmp_path / f"alone{number}", "repeat")
        ours, meta = exr.read(node_atlas.tile_atlas_path(template, number),
                              kind=node_atlas.KIND)
        theirs, _ = exr.read(alone.path, kind=node_atlas.KIND)
        assert np.array_equal(ours, theirs) and meta["tile"] == number
        assert np.array_equal(table, exr.read(node_atlas.table_path(alone.path))[0])
    assert (asset.meta["width"], asset.meta["height"], asset.meta["channels"]) == (40, 48, 3)
    assert not cache.ensure_node_tiles(tiles, tmp_path / "out", "repeat", stem="t").baked
    os.remove(node_atlas.tile_atlas_path(template, 1002))  # a tile lost: baked again
    again = cache.ensure_node_tiles(tiles, tmp_path / "out", "repeat", stem="t")
    assert again.baked and again.path == asset.path
    write_png(tiles[1011], 7, (48, 40, 3))  # a tile changed: a new key, new files
    changed = cache.ensure_node_tiles(tiles, tmp_path / "out", "repeat", stem="t")
    assert changed.baked and changed.path != asset.path


def test_node_tiles_of_different_sizes_are_refused_before_anything_is_written(tmp_path):
    from ewa_texture_filter.core import node_atlas
    tiles = {1001: write_png(tmp_path / "t.1001.png", 1, (48, 40, 3)),
             1002: write_png(tmp_path / "t.1002.png", 2, (32, 40, 3))}
    with pytest.raises(node_atlas.TileSizeError, match="tile 1002 is 40 x 32"):
        cache.ensure_node_tiles(tiles, tmp_path / "out", "repeat", stem="t")
    assert [name for name in os.listdir(tmp_path / "out") if not name.startswith(".")] == []


def test_a_node_tile_that_fails_to_bake_leaves_no_tile_atlas_behind(tmp_path):
    """Tile 1002's file is cut short: its header reads (the sizes agree), its pixels do
    not. The bake fails naming it, and tile 1001's atlas, written first, goes too."""
    tiles = {n: write_png(tmp_path / f"t.{n}.png", n, (48, 40, 3)) for n in (1001, 1002)}
    data = open(tiles[1002], "rb").read()
    with open(tiles[1002], "wb") as handle:
        handle.write(data[:len(data) // 2])
    with pytest.raises(Exception, match="t.1002.png"):
        cache.ensure_node_tiles(tiles, tmp_path / "out", "repeat", stem="t")
    assert [name for name in os.listdir(tmp_path / "out") if not name.startswith(".")] == []
