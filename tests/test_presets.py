# SPDX-License-Identifier: GPL-3.0-or-later
"""Presets are data: the shipped ones load and mean what they say; malformed or hostile
files are refused with the file and the fault named; saving is atomic and round-trips."""

import math
import os
import re
import sys
import tomllib

import numpy as np
import pytest

from ewa_texture_filter.core import (box_pyramid, constants, exact, filter_spec, kernels,
                                     preset_discovery, preset_files, preset_library,
                                     preset_schema, reference, shader)
from ewa_texture_filter.core import osl_header, weightmap
from ewa_texture_filter.core.metrics import nmse

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender"))
import scenes  # noqa: E402
from footprints import real_textures  # noqa: E402

SHIPPED = ("Fast", "Production", "Reference", "Paper", "Gaussian Pixel")


def shader_parameters():
    """name -> (default value, metadata text) of the shader's inputs, defaults resolved
    through the generated constants header."""
    defines = dict(re.findall(r"#define (EWA_\w+) (\S+)\n", osl_header.text()))
    source = shader.source()
    body = source[source.index("shader ewa_texture("):source.index("output color Color")]
    params = {}
    for kind, name, default, meta in re.findall(
            r"(int|float|string|point) (\w+) = ([^\[]+?) \[\[(.*?)\]\]", body, re.S):
        value = defines.get(default, default)
        params[name] = (int(value) if kind == "int" else float(value) if kind == "float" else
                        value, meta)
    return params


def bound(meta, which):
    found = re.search(rf"(?:int|float) {which} = ([\d.]+)", meta)
    return float(found.group(1)) if found else None


# -- shipped presets -------------------------------------------------------------------

def test_every_shipped_preset_loads_and_feeds_the_shader():
    found = preset_discovery.load_all()
    assert set(SHIPPED) <= set(found)
    names = shader_parameters()
    for name, preset in found.items():
        assert preset.shipped and os.path.basename(preset.path) == preset_files.file_name(name)
        assert preset.description
        for pixel_filter in filter_spec.PIXEL_FILTERS:
            inputs = inputs_of(preset.settings, filter_spec.PixelFilter(pixel_filter, 1.5))
            assert set(inputs) <= set(names), name
        assert preset_discovery.find(name).settings == preset.settings


def inputs_of(settings, pixel_filter=filter_spec.DEFAULT_PIXEL_FILTER, samples=1):
    return filter_spec.resolve(settings, pixel_filter, samples).shader_inputs()


def test_the_gaussian_pixel_model_is_the_shader_defaults():
    """The shader's defaults are the Gaussian pixel model (test 1's unit test of the math);
    Production with a Gaussian pixel filter of width 2 (sigma 0.5 px) is the same filter."""
    defaults = {name: value for name, (value, _) in shader_parameters().items()}
    for inputs in (inputs_of(preset_discovery.find("Gaussian Pixel").settings),
                   inputs_of(preset_discovery.find("Production").settings,
                             filter_spec.PixelFilter("GAUSSIAN", 2.0))):
        for name, value in inputs.items():
            assert value == pytest.approx(defaults[name], rel=1e-9, abs=0), name
    assert preset_discovery.find("Production").settings == preset_schema.validate({})


def test_the_kernel_follows_the_scenes_pixel_filter():
    production = preset_discovery.find("Production").settings
    bh = inputs_of(production, filter_spec.PixelFilter("BLACKMAN_HARRIS", 2.0))
    assert (bh["kernel"], bh["radius"]) == (constants.KERNEL_BLACKMAN_HARRIS, 2.0)
    assert bh["kernel_sigma"] == pytest.approx(
        math.sqrt(kernels.blackman_harris(2.0).second_moment_px2()), rel=1e-12)
    box = inputs_of(production, filter_spec.PixelFilter("BOX", 1.0))
    assert (box["kernel"], box["radius"]) == (constants.KERNEL_BOX, 0.5)
    gaussian = inputs_of(production, filter_spec.PixelFilter("GAUSSIAN", 1.0))
    assert (gaussian["kernel"], gaussian["radius"]) == (constants.KERNEL_GAUSSIAN, 0.25 * 3.0)
    # the Gaussian pixel model ignores the scene's filter
    model = inputs_of(preset_discovery.find("Gaussian Pixel").settings, filter_spec.PixelFilter("BOX", 1.0))
    assert (model["kernel"], model["radius"]) == (constants.KERNEL_GAUSSIAN, 1.5)


def test_sample_scale_follows_the_samples_and_its_override():
    production = preset_discovery.find("Production").settings
    scales = [inputs_of(production, samples=n)["kernel_scale"] for n in (1, 4, 64, 256, 100000)]
    # spp ** (-1/3) (measured best on the grazing plane, docs/math.md "Samples"), floor 1/16
    assert scales == pytest.approx([1.0, 0.629961, 0.25, 0.157490, 0.0625], rel=1e-5)
    fixed = inputs_of(dict(production, sample_scale=0.3), samples=64)
    assert fixed["kernel_scale"] == pytest.approx(0.3)
    with pytest.raises(ValueError, match="positive integer"):
        filter_spec.sample_scale(0)


def test_fast_is_the_benchmarks_fast_setting():
    gaussian = filter_spec.PixelFilter("GAUSSIAN", 2.0)
    fast = inputs_of(preset_discovery.find("Fast").settings, gaussian)
    production = inputs_of(preset_discovery.find("Production").settings, gaussian)
    expected = dict(production, **scenes.SETTINGS["Fast"])
    assert fast == pytest.approx(expected, rel=1e-12)
    assert fast["cutoff"] == constants.FAST_CUTOFF_SIGMAS
    assert fast["min_minor_sigma"] == constants.FAST_MIN_MINOR_SIGMA_TEXELS


def test_reference_is_exact_and_slow():
    settings = preset_discovery.find("Reference").settings
    assert settings["fold"] == "pairs" and settings["weight_source"] == "analytic"
    assert 2.0 <= settings["min_minor_sigma"] <= 4.0 and settings["cutoff"] == 4.0
    assert settings["max_anisotropy"] == 64.0
    assert settings["texel_budget"] > preset_discovery.find("Production").settings["texel_budget"]


def test_paper_is_the_seed_papers_2d_gaussian_weight_map():
    settings = preset_discovery.find("Paper").settings
    resolved = filter_spec.resolve(settings, filter_spec.PixelFilter("BOX", 1.0))
    spec = resolved.weight_map_spec()
    assert spec == {"kernel": "gaussian", "params": {"sigma_px": 0.5, "cutoff": 3.0},
                    "layout": "2d", "size": 256, "indexing": None}
    inputs = resolved.shader_inputs()
    assert inputs["weight_source"] == constants.SOURCE_MAP
    assert inputs["weight_layout"] == constants.LAYOUT_2D and inputs["weight_map_size"] == 256
    # what the cache bakes from the spec is the map the paper describes
    baked = weightmap.bake(kernels.make(spec["kernel"], **spec["params"]), spec["layout"],
                           spec["size"], spec["indexing"])
    assert baked.values.shape == (256, 256)


def test_reference_is_closer_to_the_exact_integral_than_production():
    """The grazing benchmark scene (128^2, every other row and column, brick) through the
    NumPy filter the shader mirrors, per band, against the exact Gaussian-pixel integral."""
    texture = real_textures()["brick"]
    view, bands, _ = scenes.scene_view("grazing", 128, (texture.shape[1], texture.shape[0]))
    mask = np.zeros_like(view.covered)
    mask[::2, ::2] = scenes.interior(view.covered)[::2, ::2]
    truth = exact.exact_filter(texture, view.t0[mask], view.J[mask])[:, 0]
    pyramid = reference.Pyramid(box_pyramid.build_levels(texture.astype(np.float32)))
    errors = {}
    for name in ("Production", "Reference"):
        resolved = filter_spec.resolve(dict(preset_discovery.find(name).settings, kernel_source="gaussian"))
        image = np.zeros(mask.shape)
        image[mask] = reference.mirror_filter(pyramid, view.t0[mask], view.J[mask],
                                              resolved.sample_kernel,
                                              settings=resolved.filter_settings())[:, 0]
        errors[name] = []
        for band in bands.values():
            inside = band[mask]
            assert inside.sum() > 300
            errors[name].append(nmse(image[mask][inside], truth[inside]))
    for production, ref in zip(errors["Production"], errors["Reference"]):
        assert ref * 5 <= production, errors


# -- schema against the shader ---------------------------------------------------------------

def test_fields_have_the_shaders_ranges():
    params = shader_parameters()
    for field in preset_schema.FIELDS:
        if field.kind not in ("float", "int") or field.name not in params:
            continue
        meta = params[field.name][1]
        for which, ours in (("min", field.min), ("max", field.max)):
            theirs = bound(meta, which)
            if theirs is not None:
                assert ours == theirs, (field.name, which)
    assert preset_schema.FIELD_BY_NAME["map_size"].min == bound(params["weight_map_size"][1], "min")
    assert preset_schema.MAX_MAP_SIZE == weightmap.MAX_SIZE


def test_fold_codes_are_the_shaders_options():
    options = re.search(r'options = "([^"]+)"', shader_parameters()["fold"][1]).group(1)
    codes = sorted(int(option.split(":")[1]) for option in options.split("|"))
    assert sorted(preset_schema.FOLD_CODES.values()) == codes
    assert preset_schema.FIELD_BY_NAME["fold"].identifiers() == tuple(preset_schema.FOLD_CODES)


def test_map_kernels_get_their_own_radius_reach_and_deviation():
    """The shader's radius and its level choice (kernel_sigma) must be the baked kernel's,
    not the default Gaussian's, and its kernel code must give the kernel's reach."""
    cases = [("gaussian", {}, "2d"), ("paper", {}, "1d"), ("box", {}, "quarter"),
             ("tent", {}, "quarter"), ("mitchell", {}, "2d"), ("lanczos", {}, "quarter"),
             ("blackman_harris", {"width_px": 1.25}, "quarter"),
             ("elliptical_gaussian", {"sigma_x_px": 0.7, "sigma_y_px": 0.4, "angle_deg": 30.0},
              "2d")]
    assert sorted(name for name, _, _ in cases) == sorted(preset_schema.SHADER_KERNELS)
    for name, params, layout in cases:
        settings = dict(kernel_source="gaussian", weight_source="map", map_kernel=name,
                        map_params=params, map_layout=layout, sigma=0.6, cutoff=3.5)
        resolved = filter_spec.resolve(settings)
        inputs, spec = resolved.shader_inputs(), resolved.weight_map_spec()
        kernel = kernels.make(spec["kernel"], **spec["params"])
        assert inputs["radius"] == pytest.approx(kernel.radius_px, rel=1e-12)
        assert inputs["kernel_sigma"] == pytest.approx(math.sqrt(kernel.second_moment_px2()),
                                                       rel=1e-12)
        assert (inputs["kernel"] == constants.KERNEL_GAUSSIAN) == (kernel.reach == 1.0), name
    gaussian = inputs_of(dict(kernel_source="gaussian", weight_source="map",
                              map_kernel="gaussian", map_layout="2d", sigma=0.6, cutoff=3.5))
    assert gaussian["radius"] == pytest.approx(0.6 * 3.5) and gaussian["cutoff"] == 3.5


def test_the_scenes_filter_in_a_weight_map_is_a_quarter_map():
    """With kernel_source 'pixel_filter' the map holds the scene's filter: Blackman-Harris
    and box fill the square (a quarter map), the Gaussian is radial (1D allowed)."""
    settings = dict(weight_source="map", map_layout="1d", map_size=64)
    bh = filter_spec.resolve(settings).weight_map_spec()
    assert bh == {"kernel": "blackman_harris", "params": {"width_px": 1.5},
                  "layout": "quarter", "size": 64, "indexing": None}
    gauss = filter_spec.resolve(settings, filter_spec.PixelFilter("GAUSSIAN", 2.0))
    assert gauss.weight_map_spec()["layout"] == "1d"


def test_analytic_kernel_sigma_follows_sigma_and_cutoff():
    resolved = filter_spec.resolve({"kernel_source": "gaussian", "sigma": 0.8, "cutoff": 2.0})
    expected = math.sqrt(kernels.gaussian(sigma_px=0.8, cutoff=2.0).second_moment_px2())
    assert resolved.shader_inputs()["kernel_sigma"] == pytest.approx(expected, rel=1e-12)
    assert resolved.weight_map_spec() is None


@pytest.mark.parametrize("settings, fault", [
    ({"weight_source": "table", "cutoff": 2.5}, "compiled into the shader"),
    ({"kernel_source": "gaussian", "weight_source": "map", "map_kernel": "box",
      "map_layout": "1d"}, "cannot hold the biaxial kernel"),
    ({"kernel_source": "gaussian", "weight_source": "map", "map_kernel": "elliptical_gaussian",
      "map_layout": "1d"}, "cannot hold the general kernel"),
    ({"kernel_source": "gaussian", "weight_source": "map", "map_params": {"sigma_px": 0.4}},
     "set by [filter] sigma"),
    ({"kernel_source": "gaussian", "weight_source": "map", "map_kernel": "blackman_harris",
      "map_params": {"lobes": 2}, "map_layout": "quarter"}, "bad parameters"),
    ({"kernel_source": "gaussian", "weight_source": "map", "map_kernel": "blackman_harris",
      "map_params": {"width_px": -1}, "map_layout": "quarter"}, "positive"),
    ({"kernel_source": "scene"}, "kernel_source must be one of"),
    ({"sample_scale": 1.5}, "out of range"),
    ({"colour": 1}, "unknown setting 'colour'"),
    ({"fold": 2}, "fold must be one of 'pairs', 'blocks'"),
    ({"texel_budget": 3}, "out of range"),
])
def test_combinations_the_shader_cannot_honour_are_refused(settings, fault):
    with pytest.raises(preset_schema.PresetError, match=re.escape(fault)):
        preset_schema.validate(settings)


def test_table_is_accepted_with_its_own_cutoff():
    inputs = inputs_of({"weight_source": "table"}, filter_spec.PixelFilter("GAUSSIAN", 1.0))
    assert inputs["weight_source"] == constants.SOURCE_TABLE and inputs["cutoff"] == 3.0
    # the table holds the Gaussian: Blackman-Harris is weighted by its closed form
    assert inputs_of({"weight_source": "table"})["weight_source"] == constants.SOURCE_ANALYTIC


# -- malformed and hostile files ----------------------------------------------------------------

GOOD = f'format = {preset_files.FORMAT}\nname = "Bad"\n\n[filter]\nsigma = 0.5\n'
#: GOOD and the OSL script's table, which the lines added after it go into.
OSL = GOOD + "[osl]\n"
MALFORMED = {
    "bad toml": (f'format = {preset_files.FORMAT}\nname = "Bad"\n[filter\nsigma = 0.5\n',
                 "not valid TOML"),
    "python code": ('import os\nos.system("touch {marker}")\n', "never run"),
    "python def": ('def evil():\n    pass\nevil()\n', "not valid TOML"),
    "unknown key": (GOOD + "colour = 1\n", "unknown key 'colour' in [filter]"),
    "unknown table": (GOOD + "[extra]\nx = 1\n", "unknown key 'extra'"),
    "wrong type": (GOOD.replace("0.5", '"0.5"'), "sigma must be a number, got str"),
    "float for int": (OSL + "texel_budget = 10.5\n", "texel_budget must be an integer"),
    "bool for int": (OSL + "max_subsamples = true\n", "max_subsamples must be an integer"),
    "out of range": (GOOD + "cutoff = 9.0\n", "cutoff = 9.0 is out of range 1.0 .. 8.0"),
    "not finite": (GOOD.replace("0.5", "nan"), "sigma must be finite"),
    "bad enum": (OSL + 'weight_source = "exec"\n', "weight_source must be one of"),
    "newer version": (GOOD.replace(f"format = {preset_files.FORMAT}",
                                   f"format = {preset_files.FORMAT + 1}"),
                      f"format {preset_files.FORMAT + 1} is newer than this version of EWA Texture "
                      f"Filter reads (formats 1 to {preset_files.FORMAT}): update the add-on"),
    "version zero": (GOOD.replace(f"format = {preset_files.FORMAT}", "format = 0"),
                     "format 0 is not a preset format"),
    "no version": (GOOD.replace(f"format = {preset_files.FORMAT}\n", ""), "missing 'format'"),
    "path in name": (GOOD.replace('"Bad"', '"../Bad"'), "path separator"),
    "odd name": (GOOD.replace('"Bad"', '"Bad;rm"'), "letters, digits"),
    "name not file": (GOOD.replace('"Bad"', '"Other"'), "whose file name is other.toml"),
    "map without table": (OSL + 'weight_source = "map"\n', "needs a [weight_map] table"),
    "table without map": (GOOD + '[weight_map]\nsize = 64\n', "weight_source is 'analytic'"),
    "indexing on 2d": (OSL + 'weight_source = "map"\n[weight_map]\nlayout = "2d"\n'
                       'indexing = "r"\n', "indexing applies to the 1d layout only"),
    "param code": (GOOD + 'kernel_source = "gaussian"\n[osl]\nweight_source = "map"\n'
                   '[weight_map]\nkernel = "paper"\nparams = { sigma = "__import__(\'os\')" }\n',
                   "must be a finite number"),
    "kernel with the scene's filter": (OSL + 'weight_source = "map"\n[weight_map]\n'
                                       'kernel = "paper"\n', "apply to kernel_source 'gaussian'"),
    "wrong table": (GOOD + "node_probes = 12\n", "'node_probes' belongs in [nodes], not [filter]"),
}


def as_format_2(text):
    """A MALFORMED file as format 2 wrote it: every field but the weight map's in [filter]
    (the [osl] lines above follow [filter] directly, so dropping the header moves them)."""
    return text.replace(f"format = {preset_files.FORMAT}", "format = 2").replace("[osl]\n", "")


#: The same faults in format-2 files, which must be refused as they always were; there a
#: node or OSL field in [filter] is in its place, and [osl] is no table.
MALFORMED_FORMAT_2 = dict(
    {case: (as_format_2(text), fault) for case, (text, fault) in MALFORMED.items()
     if case != "wrong table"},
    **{"format-3 table": ('format = 2\nname = "Bad"\n[filter]\n[osl]\nfold = "pairs"\n',
                          "unknown key 'osl' (a preset holds format, name, description, "
                          "[filter] and [weight_map])")})


@pytest.mark.parametrize("case", sorted(MALFORMED))
def test_malformed_files_are_refused_naming_file_and_fault(tmp_path, case):
    check_refused(tmp_path, *MALFORMED[case])


@pytest.mark.parametrize("case", sorted(MALFORMED_FORMAT_2))
def test_malformed_format_2_files_are_refused_as_before(tmp_path, case):
    check_refused(tmp_path, *MALFORMED_FORMAT_2[case])


def check_refused(tmp_path, text, fault):
    marker = tmp_path / "ran"
    path = tmp_path / "bad.toml"
    path.write_text(text.replace("{marker}", str(marker)), encoding="utf-8")
    before = sorted(os.listdir(tmp_path))
    with pytest.raises(preset_schema.PresetError) as caught:
        preset_files.load(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: ") and fault in message, message
    assert "\n" not in message
    assert sorted(os.listdir(tmp_path)) == before and not marker.exists()


def test_too_big_non_utf8_and_special_files_are_refused_unparsed(tmp_path):
    big = tmp_path / "big.toml"
    big.write_text(GOOD.replace("Bad", "Big") + "#" * preset_files.MAX_FILE_BYTES, encoding="utf-8")
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b'format = 1\nname = "Bin"\n\xff\xfe')
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)  # opening it would block: it must be refused before any read
    for path, fault in ((big, f"a preset is at most {preset_files.MAX_FILE_BYTES}"),
                        (binary, "not UTF-8 text (byte 0xff at offset 24)"),
                        (fifo, "not a regular file"), (tmp_path / "none.toml", "cannot read")):
        expected = re.escape(f"{path}: ") + ".*" + re.escape(fault)
        with pytest.raises(preset_schema.PresetError, match=expected):
            preset_files.load(path)


def test_code_in_a_string_stays_text(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "inert.toml"
    code = f"__import__('os').system('touch {marker}')"
    path.write_text(f'format = 2\nname = "Inert"\ndescription = "{code}"\n[filter]\n',
                    encoding="utf-8")
    preset = preset_files.load(path)
    assert preset.description == code and not marker.exists()
    assert preset.settings == preset_schema.validate({}) and not preset.shipped


def test_a_bad_user_file_is_listed_as_a_fault_and_the_rest_still_load(tmp_path):
    preset_library.save({"cutoff": 3.5}, "Mine", tmp_path)
    (tmp_path / "evil.toml").write_text('import os\n', encoding="utf-8")
    with open(os.path.join(preset_discovery.shipped_folder(), "fast.toml"), encoding="utf-8") as handle:
        (tmp_path / "fast.toml").write_text(handle.read(), encoding="utf-8")
    faults = []
    found = preset_discovery.load_all(tmp_path, errors=faults)
    assert set(found) == set(preset_discovery.load_all()) | {"Mine"}
    assert not found["Mine"].shipped and found["Fast"].shipped
    assert len(faults) == 2
    assert faults[0].startswith(f"{tmp_path / 'evil.toml'}: not valid TOML")
    assert faults[1] == f"{tmp_path / 'fast.toml'}: the name 'Fast' belongs to a shipped preset"
    with pytest.raises(preset_schema.PresetError, match="evil.toml: not valid TOML"):
        preset_discovery.load_all(tmp_path)
    with pytest.raises(preset_schema.PresetError, match="evil.toml: not valid TOML"):
        preset_discovery.find("evil", tmp_path)
    with pytest.raises(preset_schema.PresetError, match="no preset named 'Nothing'"):
        preset_discovery.find("Nothing", tmp_path)


# -- tables and format versions -----------------------------------------------------------------

#: The shipped presets as format 2 wrote them (every field but the weight map's in
#: [filter]), copied unchanged from presets/ before it moved to format 3.
FORMAT_2_SHIPPED = os.path.join(os.path.dirname(os.path.abspath(__file__)), "presets_format_2")


def test_the_shipped_presets_of_format_2_read_as_their_format_3_files():
    shipped = preset_discovery.load_all()
    by_file = {preset_files.file_name(name): preset for name, preset in shipped.items()}
    entries = sorted(os.listdir(FORMAT_2_SHIPPED))
    assert len(entries) == len(SHIPPED) and set(entries) <= set(by_file)
    for entry in entries:
        path = os.path.join(FORMAT_2_SHIPPED, entry)
        with open(path, "rb") as handle:
            document = tomllib.load(handle)
        assert document["format"] == 2 and set(document) <= {"format", "name", "description",
                                                             "filter", "weight_map"}
        old, new = preset_files.load(path), by_file[entry]
        assert (old.format, new.format) == (2, preset_files.FORMAT) and new.format == 3
        assert (old.name, old.description, old.settings) == (new.name, new.description,
                                                             new.settings), entry


@pytest.mark.parametrize("weight_map", [
    {"map_kernel": "paper", "map_layout": "1d", "map_indexing": "r", "map_size": 128},
    {"map_kernel": "blackman_harris", "map_params": {"width_px": 1.25}, "map_layout": "quarter",
     "map_size": 64}])
def test_every_field_is_written_in_its_table_and_reads_back(tmp_path, weight_map):
    """Every field off its default, a weight map's too: the file puts each in its section's
    table ([filter], [nodes], [osl], [weight_map]) and reads back the same flat settings."""
    settings = preset_schema.validate(dict({
        "path": "osl", "node_probes": 7, "texture_pass": "off", "texture_pass_max_samples": 16,
        "kernel_source": "gaussian",
        "sample_scale": 0.25,
        "sigma": 0.3, "cutoff": 2.75, "min_minor_sigma": 1.5, "max_anisotropy": 24.0,
        "texel_budget": 4096, "max_subsamples": 4, "fold": "pairs", "weight_source": "map"},
        **weight_map))
    assert all(settings[name] != default for name, default in preset_schema.DEFAULTS.items()
               if not name.startswith("map_"))
    path = preset_library.save(settings, "Every Table", tmp_path)
    with open(path, "rb") as handle:
        document = tomllib.load(handle)
    assert [key for key in document if isinstance(document[key], dict)] == list(
        preset_schema.SECTIONS)
    written = [field for field in preset_schema.FIELDS
               if field.name != "map_indexing" or settings["map_layout"] == "1d"]
    for field in written:
        assert document[field.section][field.key] == settings[field.name], field.name
    assert sum(len(document[section]) for section in preset_schema.SECTIONS) == len(written)
    preset = preset_files.load(path)
    assert (preset.format, preset.settings) == (preset_files.FORMAT, settings)


def test_a_field_in_another_table_is_refused_naming_its_own(tmp_path):
    path = tmp_path / "bad.toml"
    for field in preset_schema.FIELDS:
        wrong = "filter" if field.section == "osl" else "osl"
        value = preset_files.toml_value(field.default)
        path.write_text(f'format = {preset_files.FORMAT}\nname = "Bad"\n\n[{wrong}]\n'
                        f"{field.key} = {value}\n", encoding="utf-8")
        with pytest.raises(preset_schema.PresetError) as caught:
            preset_files.load(path)
        assert str(caught.value) == (f"{path}: {field.key!r} belongs in [{field.section}], "
                                     f"not [{wrong}]"), field.name
    # format 2 had every field but the weight map's in [filter]: there they are in place
    path.write_text('format = 2\nname = "Bad"\n[filter]\nnode_probes = 12\nfold = "pairs"\n',
                    encoding="utf-8")
    assert preset_files.load(path).settings == preset_schema.validate({"node_probes": 12,
                                                                      "fold": "pairs"})


# -- saving, round trip, removing ------------------------------------------------------------

def test_save_then_load_round_trips(tmp_path):
    settings = preset_schema.validate({
        "sigma": 0.3, "cutoff": 2.75, "min_minor_sigma": 1.5, "max_anisotropy": 24.0,
        "texel_budget": 4096, "max_subsamples": 4, "fold": "pairs", "weight_source": "map",
        "kernel_source": "gaussian", "sample_scale": 0.25, "map_kernel": "paper",
        "map_layout": "1d", "map_indexing": "r", "map_size": 128})
    description = 'Quotes " and \\ backslashes,\nnew lines, tabs\t and ünïcödé'
    path = preset_library.save(settings, "My Grazing (v2)", tmp_path, description=description)
    assert os.path.basename(path) == "my_grazing_(v2).toml"
    assert sorted(os.listdir(tmp_path)) == ["my_grazing_(v2).toml"]
    preset = preset_files.load(path)
    assert (preset.name, preset.description, preset.settings) == (
        "My Grazing (v2)", description, settings)
    assert preset_discovery.find("My Grazing (v2)", tmp_path).settings == settings
    # saving again replaces the file
    preset_library.save(dict(settings, texel_budget=64), "My Grazing (v2)", tmp_path)
    assert preset_files.load(path).settings["texel_budget"] == 64


def test_refused_saves_write_nothing(tmp_path):
    path = preset_library.save({}, "Kept", tmp_path)
    original = open(path, "rb").read()
    for settings, name, fault in (({}, "Fast", "shipped preset"),
                                  ({}, "a/b", "path separator"),
                                  ({}, "", "empty"),
                                  ({"cutoff": 0.5}, "Kept", "out of range"),
                                  ({"weight_source": "table", "cutoff": 2.0}, "Kept", "table")):
        with pytest.raises(preset_schema.PresetError, match=re.escape(fault)):
            preset_library.save(settings, name, tmp_path)
    assert sorted(os.listdir(tmp_path)) == ["kept.toml"]
    assert open(path, "rb").read() == original


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    path = preset_library.save({"cutoff": 3.5}, "Kept", tmp_path)
    original = open(path, "rb").read()

    def refuse(*args):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(preset_schema.PresetError, match=r"kept\.toml: cannot write \(No space left"):
        preset_library.save({"cutoff": 2.0}, "Kept", tmp_path)
    assert sorted(os.listdir(tmp_path)) == ["kept.toml"]
    assert open(path, "rb").read() == original


def test_remove_deletes_user_presets_only(tmp_path):
    path = preset_library.save({}, "Gone", tmp_path)
    preset_library.remove("Gone", tmp_path)
    assert not os.path.exists(path)
    with pytest.raises(preset_schema.PresetError, match="no such user preset"):
        preset_library.remove("Gone", tmp_path)
    with pytest.raises(preset_schema.PresetError, match="shipped preset and cannot be removed"):
        preset_library.remove("Production", preset_discovery.shipped_folder())
    assert os.path.isfile(os.path.join(preset_discovery.shipped_folder(), "production.toml"))
    with pytest.raises(preset_schema.PresetError, match="path separator"):
        preset_library.remove("../production", tmp_path)


def test_kernel_parameters_text_round_trips_and_is_never_evaluated():
    params = {"sigma_x_px": 0.7, "sigma_y_px": 0.25, "angle_deg": 30}
    assert preset_schema.parse_params(preset_schema.format_params(params)) == params
    assert preset_schema.parse_params("") == {}
    for text, fault in (("x = __import__('os')", "is not a number"), ("x", "not name = number"),
                        ("1x = 2", "not name = number"), ("x = inf", "finite")):
        with pytest.raises(preset_schema.PresetError, match=re.escape(fault)):
            preset_schema.parse_params(text)
