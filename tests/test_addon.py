# SPDX-License-Identifier: GPL-3.0-or-later
"""The add-on in Blender 5.0.1 (and 4.2 where said): convert and revert, bake and its
cache, the render handler. Each case runs in its own bpy process (tests/blender/addon_case.py)."""

import os

import numpy as np
import OpenImageIO as oiio
import pytest
import skimage.data

import blender_case
from conftest import bpy42_python, bpy52_python
from ewa_texture_filter.core import exact, frames, osl_atlas, source_image
from ewa_texture_filter.core.metrics import nmse

CASE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender", "addon_case.py")


@pytest.fixture(params=["5.0", "4.2", "5.2"])
def blender(request):
    """Keyword arguments of run_case for each Blender: 5.0.1 runs the repository's add-on,
    4.2 LTS and 5.2 LTS the built extension (their Pythons have none of the core's packages)."""
    if request.param == "5.0":
        return {}
    python = {"4.2": bpy42_python, "5.2": bpy52_python}[request.param]()
    return {"python": python, "extension_zip": request.getfixturevalue("package")}


def run_case(case, args, folder, python=None, extension_zip=None):
    """Run ``case`` of the add-on job (``tests/blender/addon_case.py``) in a fresh bpy."""
    return blender_case.run_case(CASE, case, args, folder, python, extension_zip)


def write_png(path, seed, size=(64, 64), alpha=False):
    """A small, busy 8-bit texture (noise over a checker) so filtering shows."""
    rng = np.random.default_rng(seed)
    h, w = size
    y, x = np.mgrid[0:h, 0:w]
    checker = ((x // 8 + y // 8) % 2)[:, :, None] * 0.5 + 0.25
    channels = 4 if alpha else 3
    pixels = np.clip(checker + 0.2 * rng.standard_normal((h, w, channels)), 0, 1)
    if alpha:
        pixels[:, :, 3] = np.where(x < w // 2, 1.0, 0.5)
    buf = oiio.ImageBuf(oiio.ImageSpec(w, h, channels, oiio.UINT8))
    buf.set_pixels(oiio.ROI(), (pixels * 255).round().astype(np.uint8))
    assert buf.write(str(path)), buf.geterror()
    return str(path)


def gallery(tmp_path):
    """Five materials covering what conversion must keep, and one it must skip."""
    textures = [write_png(tmp_path / f"tex{k}.png", k, alpha=k == 2) for k in range(5)]
    return [
        {"image_path": textures[0], "extension": "REPEAT", "interpolation": "Closest"},
        {"image_path": textures[1], "extension": "MIRROR", "mapping": True},
        {"image_path": textures[2], "extension": "CLIP", "alpha_linked": True, "framed": True},
        {"image_path": textures[3], "extension": "EXTEND", "interpolation": "Cubic", "nested": True},
        {"image_path": textures[4], "projection": "BOX"},
    ]


def test_convert_then_revert_gives_back_the_original_graph(tmp_path, blender):
    result = run_case("roundtrip", {"materials": gallery(tmp_path)}, tmp_path, **blender)
    assert [m for m, _ in result["converted"]] == ["mat0", "mat1", "mat2", "mat3"]
    assert any("mat4" in m and "box projection" in m for m in result["messages"])
    assert len(result["groups"]) == 4
    assert result["preset"] == "Production"  # the preferences' default, for a first conversion
    assert result["path"] == "nodes" and result["osl"] is False  # the node path needs no OSL
    # choosing the OSL script switches OSL on; the node path gives it back
    assert result["switched"] == [True, False, True]
    assert result["changed_by_convert"]
    assert result["reverted"] == 4
    assert result["before"] == result["after"]
    assert result["ewa_groups_left"] == []
    assert result["osl_after_revert"] is False  # the home file renders with SVM


def read_exr(path):
    return oiio.ImageBuf(str(path)).get_pixels(oiio.FLOAT)


def test_converted_multi_material_scene_renders_without_pink_or_black(tmp_path, blender):
    materials = gallery(tmp_path)[:4] + [{
        "image_path": write_png(tmp_path / "base.png", 7),
        "roughness_path": write_png(tmp_path / "rough.png", 8)}]
    run_case("render", {"materials": materials, "out": str(tmp_path), "samples": 16}, tmp_path,
             **blender)
    image, ewa = read_exr(tmp_path / "image.exr"), read_exr(tmp_path / "ewa.exr")
    assert np.isfinite(ewa).all()
    magenta = (ewa[..., 0] > 0.8) & (ewa[..., 1] < 0.2) & (ewa[..., 2] > 0.8)
    assert not magenta.any()
    for k in range(len(materials)):  # each quad: same mean colour as the built-in filter's
        quad = (slice(12, 52), slice(64 * k + 12, 64 * k + 52))
        mean_image = image[quad][..., :3].mean(axis=(0, 1))
        mean_ewa = ewa[quad][..., :3].mean(axis=(0, 1))
        assert mean_ewa.min() > 0.05, f"material {k} renders black"
        np.testing.assert_allclose(mean_ewa, mean_image, atol=0.06, err_msg=f"material {k}")


def test_second_bake_bakes_nothing_and_a_changed_image_rebakes_only_itself(tmp_path, blender):
    materials = gallery(tmp_path)[:3]
    replacement = write_png(tmp_path / "replacement.png", 99)
    result = run_case("bake_twice", {"materials": materials, "replacement": replacement}, tmp_path,
                      **blender)
    first, second, third = result["reports"]
    assert len(first["baked"]) == 3 and first["cached"] == []
    assert second["baked"] == [] and sorted(second["cached"]) == sorted(first["baked"])
    assert len(third["baked"]) == 1 and "tex0" in os.path.basename(third["baked"][0])
    assert len(third["cached"]) == 2


def test_render_handler_bakes_what_is_missing_and_leaves_osl_off(tmp_path, blender):
    materials = gallery(tmp_path)[:2]
    result = run_case("handler", {"materials": materials, "out": str(tmp_path)}, tmp_path,
                      **blender)
    assert result["before"] == ["", ""]
    assert all(path.endswith(".exr") for path in result["after"])
    assert result["osl"] is False  # the default (node) path
    ewa = read_exr(tmp_path / "ewa.exr")
    assert ewa[..., :3].mean() > 0.1


def test_render_handler_switches_osl_on_for_the_osl_path(tmp_path):
    materials = gallery(tmp_path)[:2]
    result = run_case("handler", {"materials": materials, "out": str(tmp_path), "path": "osl"},
                      tmp_path)
    assert result["before"] == ["", ""]
    assert all(path.endswith(".exr") for path in result["after"])
    assert result["osl"]
    assert read_exr(tmp_path / "ewa.exr")[..., :3].mean() > 0.1


def test_every_render_tells_the_nodes_its_pixel_filter_and_samples(tmp_path, blender):
    result = run_case("render_values", {"materials": gallery(tmp_path)[:2], "out": str(tmp_path)},
                      tmp_path, **blender)
    seen = result["seen"]
    bh, box, gaussian = 2, 1, 0
    expected = {  # (kernel, radius, kernel scale)
        "1 spp": (bh, 1.5, 1.0), "64 spp": (bh, 1.5, 0.25), "box": (box, 0.5, 0.25),
        "override": (box, 0.5, 0.5), "edited": (box, 0.5, 1 / 3), "animation": (box, 0.5, 16 ** (-1 / 3)),
        "saved": (box, 0.5, 4 ** (-1 / 3))}
    for label, (kernel, radius, scale) in expected.items():
        values = seen[label]
        assert values["kernel"] == [kernel, kernel], label
        assert values["radius"] == pytest.approx([radius, radius]), label
        assert values["kernel_scale"] == pytest.approx([scale, scale], rel=1e-6), label
    rows_from_bottom = 1 if tuple(result["version"][:2]) >= (5, 2) else 0
    assert all(values["row_order"] == [rows_from_bottom] * 2 for values in seen.values())
    assert gaussian not in seen["1 spp"]["kernel"]


def test_where_osl_does_not_run_the_group_shows_blenders_own_node(tmp_path):
    """OSL path: EEVEE, and Cycles with SVM in a file opened without the add-on, render a
    converted scene as the unconverted one; with OSL the EWA path renders (it differs)."""
    materials = gallery(tmp_path)[:4]
    result = run_case("fallback", {"materials": materials, "out": str(tmp_path), "path": "osl"},
                      tmp_path)
    assert result["groups"] == 4
    assert result["svm"] <= 1e-6 and result["eevee"] <= 1e-6, result
    assert result["osl"] > 1e-5, result


def test_the_node_path_renders_without_the_add_on_and_eevee_keeps_blenders_node(tmp_path):
    """Node path (the default): Cycles SVM renders the filter (it differs from Blender's
    node), the same from a file opened without the add-on; EEVEE shows Blender's node
    (the Shader to RGB selector)."""
    materials = gallery(tmp_path)[:4]
    result = run_case("fallback", {"materials": materials, "out": str(tmp_path)}, tmp_path)
    assert result["groups"] == 4
    assert result["eevee"] <= 1e-6, result
    assert result["without_add_on"] <= 1e-6, result
    assert result["svm"] > 1e-5, result


def test_magnified_textures_look_as_the_converted_nodes_interpolation(tmp_path, blender):
    """8 pixels per texel, 256 spp: a converted Linear, Cubic or Closest node renders as
    that node did (the filter reconstructs as it interpolated; an 8-bit sRGB PNG, whose
    texels Cycles blends encoded), not as any other interpolation."""
    image = write_png(tmp_path / "small.png", 4, size=(8, 8))
    kinds = ["Closest", "Linear", "Cubic"]
    result = run_case("magnified", {"image_path": image, "interpolations": kinds, "path": "osl",
                                    "samples": 256, "out": str(tmp_path)}, tmp_path, **blender)
    for kind in kinds:
        assert result[kind]["osl"]
        assert result[kind]["nmse"][kind] <= 1e-4, result
        for other in kinds:
            if other != kind:
                assert result[kind]["nmse"][other] > 30 * result[kind]["nmse"][kind], result


def test_bake_names_a_missing_texture_file(tmp_path):
    materials = gallery(tmp_path)[:2]
    result = run_case("missing", {"materials": materials}, tmp_path)
    assert result["bake_error"] is not None
    assert "tex0.png" in result["bake_error"]
    assert "\n" not in result["bake_error"]


def test_operators_run_headless_on_a_scene(tmp_path):
    result = run_case("operators", {"materials": gallery(tmp_path)[:2]}, tmp_path)
    assert result["convert"] == ["FINISHED"] and result["groups"] == 2
    assert result["bake"] == ["FINISHED"]
    assert all(path.endswith(".exr") for path in result["atlases"])
    assert result["clean"] == ["FINISHED"]
    assert result["kept"] == [True] * 4  # the node path's atlases and level tables stay
    assert result["revert"] == ["FINISHED"] and result["groups_after"] == 0


def test_sidebar_panel_and_add_menu_draw(tmp_path):
    result = run_case("ui", {"materials": gallery(tmp_path)[:1]}, tmp_path)
    operators = [call[1][0] for call in result["calls"] if call[0] == "operator"]
    for idname in ("ewa_texture_filter.add_texture", "ewa_texture_filter.convert",
                   "ewa_texture_filter.revert", "ewa_texture_filter.bake",
                   "ewa_texture_filter.clean_cache"):
        assert idname in operators
    props = [call[1][1] for call in result["calls"] if call[0] == "prop"]
    assert "ewa_extension_mode" in props and "ewa_interpolation_mode" in props
    assert props.count("map_kernel") == 1  # weight-map fields only when weights come from a map
    labels = [call[2].get("text", "") for call in result["calls"] if call[0] == "label"]
    # the gallery renders at 1 spp: the texture pass has nothing to do, and says so
    assert "Texture pass not needed at 1 spp: the render is exact itself" in labels
    assert result["in_menu"]


def test_the_node_path_sequences_a_materials_textures_in_graph_order_without_a_cycle(tmp_path):
    """tex1's colour warps tex2's UVs: tex2 must follow tex1 (never the reverse, a
    cycle), and a second sync leaves every link as it was."""
    result = run_case("sequence_chain", {"materials": gallery(tmp_path)[:3]}, tmp_path)
    follows = result["follows"]
    assert sorted(follows) == ["tex0.png", "tex1.png", "tex2.png"]
    assert list(follows.values()).count(None) == 1  # one chain
    order, current = [], next(name for name, previous in follows.items() if previous is None)
    while current is not None:
        order.append(current)
        current = next((name for name, previous in follows.items() if previous == current), None)
    assert len(order) == 3 and order.index("tex1.png") < order.index("tex2.png"), follows
    assert result["invalid"] == [] and result["same_after_sync"]


def test_a_bake_without_the_source_files_keeps_the_baked_atlases(tmp_path):
    result = run_case("source_gone", {"materials": gallery(tmp_path)[:2]}, tmp_path)
    assert len(result["first"]) == 2
    assert result["second_baked"] == [] and sorted(result["second_cached"]) == sorted(result["first"])
    assert sum("source missing" in note for note in result["notes"]) == 2


def udim_set(tmp_path):
    """A UDIM image of four tiles of different sizes (1001 1002 1011 1012) on disk,
    photographs as textures are."""
    crops = {1001: skimage.data.astronaut()[::4, ::4], 1002: skimage.data.coffee()[100:196, 200:360],
             1011: skimage.data.rocket()[:64, :64], 1012: skimage.data.chelsea()[:32, :48]}
    paths = {}
    for number, pixels in crops.items():
        paths[number] = str(tmp_path / f"skin.{number}.png")
        buf = oiio.ImageBuf(oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 3, oiio.UINT8))
        buf.set_pixels(oiio.ROI(), np.ascontiguousarray(pixels))
        assert buf.write(paths[number]), buf.geterror()
    return paths


#: Quads of the UDIM scene: tiles 1001 and 1002 of the image, and 1003, which it lacks.
QUAD_TILES = [(0, 0), (1, 0), (2, 0)]


def udim_truth(tiles, shape):
    """The exact integral of the tile under each pixel of the UDIM scene (Gaussian pixel,
    sigma 0.5, 1 spp: the pixel centre), and the pixels well inside each quad."""
    h, w = shape
    py, px = np.mgrid[0:h, 0:w] + 0.5
    pixel = 2.0 * len(QUAD_TILES) / w  # world units per pixel (orthographic camera)
    x, y = px * pixel - 1.0, (h / 2 - py) * pixel
    quad = np.floor((x + 1.0) / 2.0).astype(int)
    inside = (np.abs(x - 2.0 * quad) < 0.9 - 1.5 * pixel) & (np.abs(y) < 0.9 - 1.5 * pixel)
    truth = np.zeros((h, w, 3))
    quads = {}
    for k, (column, row) in enumerate(QUAD_TILES):
        sel = inside & (quad == k)
        quads[k] = sel
        number = 1001 + column + 10 * row
        if number not in tiles:
            truth[sel] = (1.0, 0.0, 1.0)
            continue
        texture = source_image.load_texture(tiles[number]).pixels.astype(np.float64)
        th, tw = texture.shape[:2]
        u = 0.05 + (x[sel] - (2.0 * k - 0.9)) / 1.8 * 0.9  # the quad's UVs, within its tile
        v = 0.05 + (y[sel] + 0.9) / 1.8 * 0.9
        t0 = np.stack([u * tw, (1.0 - v) * th], axis=1)
        J = np.tile(np.diag([0.5 * pixel * tw, 0.5 * pixel * th]), (int(sel.sum()), 1, 1))
        truth[sel] = exact.exact_filter(texture, t0, J)
    return truth, quads


def check_udim_render(result, tiles, out):
    assert result["converted"] == [["udim", result["converted"][0][1]]]
    entries, _ = osl_atlas.read_tile_table(result["tiles"])
    assert sorted(entries) == [1001, 1002]  # of four tiles, the two the UVs reach
    levels, meta = osl_atlas.read_tiles(result["atlas"])
    assert [meta["width"], meta["height"]] == result["atlas_size"]
    assert levels[1002][0].shape[:2] == (96, 160)
    assert any("tile(s) 1001, 1002 of 4 read" in note and "1003 reached but not in the image"
               in note for note in result["notes"]), result["notes"]
    ewa = read_exr(out / "osl-ewa.exr")[..., :3].astype(np.float64)
    truth, quads = udim_truth(tiles, ewa.shape[:2])
    errors = {k: nmse(ewa, truth, quads[k]) for k in (0, 1)}
    assert all(error <= 1e-4 for error in errors.values()), errors
    assert np.array_equal(ewa[quads[2]], truth[quads[2]])  # magenta, as Blender's node
    return errors


def test_udim_asset_converts_bakes_the_tiles_it_uses_renders_exactly_and_falls_back(tmp_path):
    """Issue 10's acceptance: a UDIM image of 4 tiles, 2 of them used (and a third the UVs
    reach but the image lacks) converts, bakes those 2 tiles' atlases, renders within
    NMSE 1e-4 of the exact per-tile integral, and shows Blender's own node in EEVEE and
    in Cycles SVM (within 1e-6)."""
    tiles = udim_set(tmp_path)
    result = run_case("udim", {"image_path": tiles[1001], "quad_tiles": QUAD_TILES,
                               "out": str(tmp_path), "fallback": True, "path": "osl"}, tmp_path)
    check_udim_render(result, tiles, tmp_path)
    assert result["svm"] <= 1e-6 and result["eevee"] <= 1e-6, result
    assert result["osl"] > 1e-5, result  # with OSL the EWA result, not the fallback


@pytest.mark.parametrize("version", ["4.2", "5.2"])
def test_udim_asset_renders_exactly_on_other_blenders(tmp_path, version, request):
    python = {"4.2": bpy42_python, "5.2": bpy52_python}[version]()
    tiles = udim_set(tmp_path)
    result = run_case("udim", {"image_path": tiles[1001], "quad_tiles": QUAD_TILES,
                               "out": str(tmp_path), "path": "osl"}, tmp_path, python=python,
                      extension_zip=request.getfixturevalue("package"))
    check_udim_render(result, tiles, tmp_path)


def test_the_scan_finds_the_tiles_each_material_reads_and_says_when_it_cannot(tmp_path):
    result = run_case("reach", {"image_path": udim_set(tmp_path)[1001]}, tmp_path)
    assert result["reach"] == {
        "by slot": [1001],  # the other slot's faces, in tile 1005, use another material
        "straddling": [1001, 1002, 1011, 1012],
        "second map": [1003],  # the UV Map node's map, two tiles to the right
        "mapped": None,  # a Mapping node may send the UVs anywhere: every tile is baked
        "warped": None,  # so may a UV Warp modifier
        "subdivided": [1022],  # subdivision keeps UVs inside their faces' boxes
    }


def test_a_packed_udim_asset_bakes_from_the_blend(tmp_path):
    tiles = udim_set(tmp_path)
    sources = {number: open(path, "rb").read() for number, path in tiles.items()}
    result = run_case("udim", {"image_path": tiles[1001], "quad_tiles": QUAD_TILES,
                               "out": str(tmp_path), "pack": True, "path": "osl"}, tmp_path)
    assert not os.path.exists(tiles[1001])
    for number, path in tiles.items():  # the truth reads the tiles' own bytes again
        with open(path, "wb") as handle:
            handle.write(sources[number])
    check_udim_render(result, tiles, tmp_path)


def test_generated_and_painted_images_bake_from_memory_and_again_when_painted(tmp_path):
    """Generated images and painted, unsaved ones are baked from Blender's pixels: the
    same picture as Blender's node renders, re-baked when painted (by a bake and by the
    render handler), and a painted image once saved bakes to the very same atlas."""
    materials = gallery(tmp_path)[:3]
    result = run_case("memory", {"materials": materials, "out": str(tmp_path),
                                 "byte_color": [0.8, 0.4, 0.2, 1.0],
                                 "float_color": [0.3, 0.6, 0.9, 1.0]}, tmp_path)
    assert result["converted"] == ["mat0", "mat1", "mat2"] and result["messages"] == []
    bakes = {entry["label"]: entry for entry in result["bakes"]}
    assert bakes["first"]["baked"] == 3
    assert bakes["again"]["baked"] == 0 and bakes["again"]["cached"] == 3
    first, painted = bakes["first"]["atlases"], bakes["painted"]["atlases"]
    assert result["dirty"] and bakes["painted"]["baked"] == 2
    assert painted["byte"] != first["byte"] and painted["float"] == first["float"]
    assert painted["tex2.png"] != first["tex2.png"]
    saved = bakes["saved and reloaded"]["atlases"]
    assert result["byte_source"] == "FILE"
    assert saved["byte"][1] == painted["byte"][1]  # the file's pixels: the same atlas
    assert saved["tex2.png"] == first["tex2.png"]  # reloaded: the file's atlas, cached
    assert bakes["render"]["atlases"]["float"] != first["float"]
    # one pixel file per image baked from memory: the latest pixels of each
    assert [name.split("-")[0] for name in result["memory"]] == ["byte", "float", "tex2_png"]
    node, ewa = read_exr(tmp_path / "node.exr"), read_exr(tmp_path / "ewa.exr")
    for k in (0, 1):  # flat colours: EWA gives Blender's node's value
        quad = (slice(12, 52), slice(64 * k + 12, 64 * k + 52))
        np.testing.assert_allclose(ewa[quad][..., :3], node[quad][..., :3], rtol=1e-3)


def test_an_image_sequence_reads_the_frame_blender_shows_baked_per_frame(tmp_path):
    """Start frame 2, 3 frames, offset 1, cyclic: each frame reads the file Blender's node
    reads, in an animation render and at a frame change in between (baked when first
    needed, then cached); without OSL the group shows Blender's node at that frame."""
    colours = {n: (0.1 + 0.2 * n, 0.9 - 0.2 * n, 0.5) for n in range(1, 6)}
    for n, rgb in colours.items():
        buf = oiio.ImageBuf(oiio.ImageSpec(16, 16, 3, oiio.UINT8))
        oiio.ImageBufAlgo.fill(buf, rgb)
        assert buf.write(str(tmp_path / f"shot_{n:03d}.png"))
    materials = [{"image_path": str(tmp_path / "shot_001.png")}]
    settings = {"frame_start": 2, "frame_duration": 3, "frame_offset": 1, "use_cyclic": True}
    result = run_case("sequence", {"materials": materials, "out": str(tmp_path), "last": 6,
                                   "frames": settings, "path": "osl"}, tmp_path)
    shown = {}
    for frame in range(1, 7):  # the files Blender's node reads: 4 2 3 4 2 3
        key = str(frame)
        number = frames.image_frame(frame, 2, 3, 1, True)
        shown[frame] = number
        np.testing.assert_allclose(result["ewa"][key], result["node"][key], rtol=2e-3)
        np.testing.assert_allclose(result["svm"][key], result["node"][key], rtol=1e-6)
    assert [shown[f] for f in range(1, 7)] == [4, 2, 3, 4, 2, 3]
    assert len({tuple(np.round(result["node"][str(f)], 3)) for f in (1, 2, 3)}) == 3
    for frame, number in shown.items():  # one atlas per file: frames showing it share it
        assert os.path.basename(result["atlas"][str(frame)]).startswith(f"shot_{number:03d}-")


def test_a_file_converted_by_an_older_add_on_bakes_with_this_shader(tmp_path):
    result = run_case("old_shader", {"materials": gallery(tmp_path)[:1]}, tmp_path)
    assert not result["before"] and result["after"] and len(result["baked"]) == 1


def test_textures_are_classified_by_what_shading_does_with_them(tmp_path):
    """Issue 16: colour that shading uses linearly, data it does not, on 30 setups."""
    result = run_case("usage", {}, str(tmp_path))
    setups = result["setups"]
    assert len(setups) >= 20
    wrong = {name: got for name, got in setups.items() if got["class"] != got["expected"]}
    assert not wrong, wrong
    assert setups["base colour and roughness"]["uses"] == [
        "Principled BSDF: Base Color", "Principled BSDF: Roughness"]
    assert setups["nothing"]["uses"] == []
    assert setups["colour ramp to base colour"]["uses"] == [
        "Principled BSDF: Base Color (after Color Ramp)"]
    assert result["inside"] == ["data", ["Principled BSDF: Roughness"]]
    assert result["info"] == [{"class": "data", "set_by_hand": False,
                               "feeds": ["Principled BSDF: Roughness"]}]
    assert result["overridden"][:2] == ["colour", True]
    assert "set by hand" in result["overridden"][2]
    assert result["back"] == "data"
    # the add-on's own Sequence link between two textures is not a use
    assert result["sequenced"] == [["colour", "data"], 2, 1]
