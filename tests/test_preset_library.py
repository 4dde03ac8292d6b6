# SPDX-License-Identifier: GPL-3.0-or-later
"""Preset libraries: names resolve shipped, user, then each library in order, clashes are
listed, dead folders are skipped once and cheaply; import refuses every bad file and
writes nothing, export and import round-trip exactly; old formats load, newer ones not."""

import os
import re
import threading
import time

import pytest

from ewa_texture_filter.core import preset_discovery, preset_files, preset_library, preset_schema
from test_presets import FORMAT_2_SHIPPED, GOOD, MALFORMED

#: The shipped Production preset of format 1, before kernel_source and sample_scale.
FORMAT_1_PRODUCTION = '''format = 1
name = "Old Production"
description = "The shader's defaults: Gaussian pixel (sigma 0.5 px, cut off at 3 sigma)"

[filter]
sigma = 0.5
cutoff = 3.0
min_minor_sigma = 1.0
max_anisotropy = 16.0
texel_budget = 1024
max_subsamples = 8
fold = "blocks"
weight_source = "analytic"
'''


def library(name, folder, read_only=False):
    return preset_discovery.Source(name, str(folder), "library", read_only)


@pytest.fixture
def studio(tmp_path):
    """A user folder and two libraries (Studio read-only), with names found twice."""
    user, first, second = tmp_path / "user", tmp_path / "studio", tmp_path / "show"
    preset_library.save({"cutoff": 3.5}, "Hero Closeup", user)
    preset_library.save({"cutoff": 2.0, "kernel_source": "gaussian"}, "Hero Closeup", first)
    preset_library.save({"texel_budget": 4096}, "Ground at 4K", first)
    preset_library.save({"fold": "pairs"}, "Ground at 4K", second)
    preset_library.save({"max_anisotropy": 8.0}, "Show Look", second)
    return preset_discovery.sources(user, [library("Studio", first, read_only=True),
                                  library("Show", second)])


# -- formats ---------------------------------------------------------------------------------

def test_a_format_1_preset_reads_as_it_was_meant(tmp_path):
    """Format 1 predates kernel_source: its kernel was the Gaussian pixel model. The old
    shipped Production is today's Gaussian Pixel preset, not today's Production."""
    path = tmp_path / "old_production.toml"
    path.write_text(FORMAT_1_PRODUCTION, encoding="utf-8")
    preset = preset_files.load(path)
    assert preset.format == 1
    assert preset.settings == preset_discovery.find("Gaussian Pixel").settings
    assert preset.settings != preset_discovery.find("Production").settings


def test_a_format_1_weight_map_of_a_named_kernel_still_loads(tmp_path):
    path = tmp_path / "old_map.toml"
    path.write_text('format = 1\nname = "Old Map"\n[filter]\nweight_source = "map"\n'
                    '[weight_map]\nkernel = "paper"\nlayout = "1d"\n', encoding="utf-8")
    settings = preset_files.load(path).settings
    assert (settings["kernel_source"], settings["map_kernel"]) == ("gaussian", "paper")
    # the same file in a later format means the scene's filter, which a named kernel
    # contradicts: format 2 (all in [filter]) and today's (weight_source in [osl])
    old = path.read_text()
    for text in (old.replace("format = 1", "format = 2"),
                 old.replace("format = 1", f"format = {preset_files.FORMAT}")
                 .replace("[filter]", "[osl]")):
        path.write_text(text)
        with pytest.raises(preset_schema.PresetError, match="apply to kernel_source 'gaussian'"):
            preset_files.load(path)


def test_format_1_fields_it_names_win_over_its_defaults(tmp_path):
    path = tmp_path / "named.toml"
    path.write_text('format = 1\nname = "Named"\n[filter]\nkernel_source = "pixel_filter"\n'
                    'sample_scale = 0.5\n', encoding="utf-8")
    settings = preset_files.load(path).settings
    assert (settings["kernel_source"], settings["sample_scale"]) == ("pixel_filter", 0.5)


def test_presets_are_written_in_the_current_format(tmp_path):
    path = preset_library.save({}, "New", tmp_path)
    assert f"\nformat = {preset_files.FORMAT}\n" in open(path, encoding="utf-8").read()
    assert preset_files.load(path).format == preset_files.FORMAT == 3
    for preset in preset_discovery.load_all().values():
        assert preset.format == preset_files.FORMAT, preset.path


# -- resolution order, clashes ---------------------------------------------------------------

def test_names_resolve_shipped_then_user_then_libraries_in_order(studio):
    catalogue = preset_discovery.scan(studio)
    winners = catalogue.winners()
    assert winners["Hero Closeup"].source == "User" and winners["Hero Closeup"].settings[
        "cutoff"] == 3.5
    assert winners["Ground at 4K"].source == "Studio"
    assert winners["Show Look"].source == "Show" and winners["Fast"].source == "Shipped"
    shadowed = {(item.source.label, item.preset.name): item.shadowed_by.label
                for item in catalogue.found if item.shadowed_by}
    assert shadowed == {("Studio", "Hero Closeup"): "User", ("Show", "Ground at 4K"): "Studio"}
    for name, preset in winners.items():
        assert preset_discovery.find_in(studio, name) == preset
    assert catalogue.faults == ()


def test_a_shipped_name_cannot_be_shadowed(studio, tmp_path):
    with open(os.path.join(preset_discovery.shipped_folder(), "fast.toml"), encoding="utf-8") as handle:
        (tmp_path / "show" / "fast.toml").write_text(handle.read(), encoding="utf-8")
    catalogue = preset_discovery.scan(studio)
    assert catalogue.winners()["Fast"].source == "Shipped"
    assert catalogue.faults == (
        f"{tmp_path / 'show' / 'fast.toml'}: the name 'Fast' belongs to a shipped preset",)


def test_a_refused_file_blocks_its_name_rather_than_falling_through(studio, tmp_path):
    bad = tmp_path / "user" / "ground_at_4k.toml"
    bad.write_text("import os\n", encoding="utf-8")
    with pytest.raises(preset_schema.PresetError, match=re.escape(f"{bad}: not valid TOML")):
        preset_discovery.find_in(studio, "Ground at 4K")
    catalogue = preset_discovery.scan(studio)
    assert "Ground at 4K" not in catalogue.winners()
    records = [r for r in preset_library.records(catalogue) if r["name"] == "ground_at_4k"
               or r["name"] == "Ground at 4K"]
    assert [(r["source"], r["state"], r["shadowed_by"]) for r in records] == [
        ("User", "refused", None), ("Studio", "shadowed", "User"), ("Show", "shadowed", "User")]


def test_library_names_are_checked_and_unique(tmp_path):
    for name, fault in (("User", "taken by the User presets"), ("shipped", "taken"),
                        ("", "without leading"), ("a/b", "may hold"), (" x", "without")):
        with pytest.raises(preset_schema.PresetError, match=re.escape(fault)):
            preset_discovery.sources(None, [library(name, tmp_path)])
    with pytest.raises(preset_schema.PresetError, match="two libraries are named 'studio'"):
        preset_discovery.sources(None, [library("Studio", tmp_path), library("studio", tmp_path)])


# -- missing, unreadable and slow folders ----------------------------------------------------

def test_a_missing_or_unusable_library_is_skipped_with_one_fault(studio, tmp_path):
    (tmp_path / "plain_file").write_text("not a folder")
    sources = studio + (library("Gone", tmp_path / "gone"),
                        library("File", tmp_path / "plain_file"))
    catalogue = preset_discovery.scan(sources)
    assert catalogue.winners() == preset_discovery.scan(studio).winners()
    assert catalogue.faults == (
        f"{tmp_path / 'gone'}: library 'Gone': no such folder; skipped",
        f"{tmp_path / 'plain_file'}: library 'File': not a folder; skipped")
    with pytest.raises(preset_schema.PresetError, match="no preset named 'Nothing'.*Gone.*skipped"):
        preset_discovery.find_in(sources, "Nothing")
    # a user folder that does not exist yet is no fault: it holds no presets
    assert preset_discovery.scan(preset_discovery.sources(tmp_path / "no_user")).faults == ()


def test_a_library_that_does_not_answer_costs_one_wait(studio, tmp_path, monkeypatch):
    """A share that hangs: the first scan waits its time limit, later ones skip it at once
    while that read is pending, and once it answers it is listed again."""
    hung = str(tmp_path / "show")
    release = threading.Event()
    read = preset_discovery._read_folder

    def hanging(folder):
        if folder == hung:
            release.wait(10)
        return read(folder)

    monkeypatch.setattr(preset_discovery, "_read_folder", hanging)
    started = time.monotonic()
    first = preset_discovery.scan(studio, time_limit=0.2)
    waited = time.monotonic() - started
    assert 0.2 <= waited < 1.0
    assert first.faults == (f"{hung}: library 'Show': not answering within 0.2 s; skipped",)
    assert "Show Look" not in first.winners() and "Ground at 4K" in first.winners()
    started = time.monotonic()
    second = preset_discovery.scan(studio, time_limit=0.2)
    assert time.monotonic() - started < 0.1
    assert second.faults == first.faults  # the same words: a menu reports it once
    release.set()
    for _ in range(100):
        if hung not in preset_discovery._pending_reads:
            break
        time.sleep(0.01)
    assert preset_discovery.scan(studio).winners()["Show Look"].source == "Show"


# -- the library list ---------------------------------------------------------------------

def test_the_library_list_round_trips(tmp_path):
    path = tmp_path / "libraries.toml"
    assert preset_library.read_libraries(path) == ()
    preset_library.add_library(path, "Studio", str(tmp_path / "a"), read_only=True)
    preset_library.add_library(path, "Show (2026)", str(tmp_path / 'b "quoted"'))
    assert preset_library.read_libraries(path) == (
        library("Studio", tmp_path / "a", read_only=True),
        library("Show (2026)", tmp_path / 'b "quoted"'))
    assert preset_library.remove_library(path, "Studio") == (
        library("Show (2026)", tmp_path / 'b "quoted"'),)
    with pytest.raises(preset_schema.PresetError, match="no library named 'Studio'"):
        preset_library.remove_library(path, "Studio")
    with pytest.raises(preset_schema.PresetError, match="two libraries are named"):
        preset_library.add_library(path, "show (2026)", str(tmp_path))
    assert len(preset_library.read_libraries(path)) == 1


@pytest.mark.parametrize("text, fault", [
    ("format = 1\n[[library]]\nname = 'A'\n", "library 1: A: folder must be a path"),
    ("format = 1\n[[library]]\nname = 'User'\nfolder = '/x'\n", "library 1: library name"),
    ("format = 1\n[[library]]\nname = 'A'\nfolder = '/x'\nscript = 'rm'\n",
     "library 1: unknown key 'script'"),
    ("format = 1\n[[library]]\nname = 'A'\nfolder = '/x'\nread_only = 1\n",
     "read_only must be true or false"),
    ("format = 2\n", "format must be 1, got 2"),
    ("import os\n", "not a TOML library list"),
    ("format = 1\nlibrary = 3\n", "library must be a list of [[library]] tables"),
])
def test_a_bad_library_list_is_refused_naming_the_file(tmp_path, text, fault):
    path = tmp_path / "libraries.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(preset_schema.PresetError) as caught:
        preset_library.read_libraries(path)
    assert str(caught.value).startswith(f"{path}: ") and fault in str(caught.value)
    # the menu still opens: the list is a fault, shipped and user presets stay
    config = tmp_path / "config"
    (config / "ewa_texture_filter").mkdir(parents=True)
    os.replace(path, preset_library.libraries_file(config))
    sources, faults = preset_library.configured_sources(config)
    assert [source.kind for source in sources] == ["shipped", "user"]
    assert len(faults) == 1 and faults[0].endswith("its libraries are skipped")


def test_blender_config_folder_is_found_as_blender_finds_it(tmp_path):
    find = preset_library.blender_config_folder
    assert find({"BLENDER_USER_CONFIG": "/c", "BLENDER_USER_RESOURCES": "/r"}) == "/c"
    assert find({"BLENDER_USER_RESOURCES": "/r"}) == os.path.join("/r", "config")
    home = tmp_path / "home"
    assert find({"HOME": str(home)}, "linux") is None
    for version in ("4.2", "5.0", "10.1"):
        (home / ".config" / "blender" / version / "config").mkdir(parents=True)
    assert find({"HOME": str(home)}, "linux") == str(home / ".config/blender/10.1/config")
    (home / ".config/blender/4.2/config/ewa_texture_filter").mkdir()
    assert find({"HOME": str(home)}, "linux") == str(home / ".config/blender/4.2/config")
    (tmp_path / "xdg" / "blender" / "5.0").mkdir(parents=True)
    assert find({"HOME": str(home), "XDG_CONFIG_HOME": str(tmp_path / "xdg")}, "linux") == str(
        tmp_path / "xdg/blender/5.0/config")
    (home / "Library/Application Support/Blender/4.5").mkdir(parents=True)
    assert find({"HOME": str(home)}, "darwin") == str(
        home / "Library/Application Support/Blender/4.5/config")


# -- import and export -------------------------------------------------------------------------

def listing(folder):
    return {path.name: path.read_bytes() for path in sorted(folder.iterdir())}


@pytest.mark.parametrize("case", sorted(set(MALFORMED) - {"name not file"}))
def test_import_refuses_every_bad_file_and_writes_nothing(tmp_path, case):
    marker = tmp_path / "ran"
    text, fault = MALFORMED[case]
    source = tmp_path / "mailed.toml"
    source.write_text(text.replace("{marker}", str(marker)), encoding="utf-8")
    user = tmp_path / "user"
    preset_library.save({"cutoff": 3.5}, "Bad", user)  # the name the bad files give
    before = listing(user)
    with pytest.raises(preset_schema.PresetError) as caught:
        preset_library.import_preset(source, preset_discovery.Source("User", str(user), "user"),
                                     replace=True)
    message = str(caught.value)
    assert message.startswith(f"{source}: ") and fault in message and "\n" not in message
    assert listing(user) == before and not marker.exists()


def test_import_takes_any_file_name_and_writes_the_names_file(tmp_path):
    """The one bad-input class import accepts on purpose: a mailed file that was renamed
    ("name not file") is written under its preset's own file name."""
    text, _fault = MALFORMED["name not file"]
    source = tmp_path / "Other (1).toml"
    source.write_text(text, encoding="utf-8")
    user = tmp_path / "user"
    written = preset_library.import_preset(source, preset_discovery.Source("User", str(user), "user"))
    assert written == str(user / "other.toml") and preset_files.load(written).name == "Other"


def test_import_refuses_shipped_names_existing_files_and_read_only_libraries(tmp_path):
    user, share = tmp_path / "user", tmp_path / "share"
    share.mkdir()
    mine = tmp_path / "mine.toml"
    mine.write_text(GOOD.replace('"Bad"', '"Mine"'), encoding="utf-8")
    fast = os.path.join(preset_discovery.shipped_folder(), "fast.toml")
    target = preset_discovery.Source("User", str(user), "user")
    with pytest.raises(preset_schema.PresetError, match="'Fast' belongs to a shipped preset"):
        preset_library.import_preset(fast, target)
    with pytest.raises(preset_schema.PresetError, match="cannot import into Studio: library 'Studio' is listed as read-only"):
        preset_library.import_preset(mine, library("Studio", share, read_only=True))
    with pytest.raises(preset_schema.PresetError, match="no such folder"):
        preset_library.import_preset(mine, library("Gone", tmp_path / "gone"))
    assert not user.exists() and list(share.iterdir()) == []
    first = preset_library.import_preset(mine, target)
    preset_library.save({"cutoff": 2.0}, "Mine", user)
    with pytest.raises(preset_schema.PresetError, match="already there; import with replace"):
        preset_library.import_preset(mine, target)
    assert preset_files.load(first).settings["cutoff"] == 2.0
    preset_library.import_preset(mine, target, replace=True)
    assert preset_files.load(first).settings == preset_schema.validate({"sigma": 0.5})
    assert preset_library.import_preset(mine, library("Show", share)) == str(share / "mine.toml")


def test_export_then_import_gives_identical_settings(tmp_path):
    settings = preset_schema.validate({
        "kernel_source": "gaussian", "sample_scale": 0.1, "sigma": 0.3, "cutoff": 2.7,
        "min_minor_sigma": 1.3, "max_anisotropy": 24.0, "texel_budget": 4096,
        "max_subsamples": 4, "fold": "pairs", "weight_source": "map",
        "map_kernel": "elliptical_gaussian",
        "map_params": {"sigma_x_px": 0.7, "sigma_y_px": 0.25, "angle_deg": 30},
        "map_layout": "2d", "map_size": 128})
    description = 'A "look"\nfor the\thero shot: ünïcödé'
    path = preset_library.export_preset(settings, tmp_path / "out" / "hero.toml", "Hero Shot",
                                        description)
    user = tmp_path / "user"
    imported = preset_files.load(preset_library.import_preset(
        path, preset_discovery.Source("User", str(user), "user")))
    assert (imported.name, imported.description, imported.settings) == (
        "Hero Shot", description, settings)
    assert preset_discovery.find("Hero Shot", user).settings == settings
    with pytest.raises(preset_schema.PresetError, match="export under another name"):
        preset_library.export_preset(settings, tmp_path / "p.toml", "Production")
    with pytest.raises(preset_schema.PresetError, match="a preset file's name ends in .toml"):
        preset_library.export_preset(settings, tmp_path / "p.txt", "Mine")
    assert sorted(os.listdir(tmp_path)) == ["out", "user"]


def test_a_format_1_file_imports_in_todays_format(tmp_path):
    source = tmp_path / "old.toml"
    source.write_text(FORMAT_1_PRODUCTION, encoding="utf-8")
    written = preset_library.import_preset(source, preset_discovery.Source("User", str(tmp_path / "u"),
                                                                  "user"))
    assert preset_files.load(written).format == preset_files.FORMAT
    assert preset_files.load(written).settings == preset_files.load(source.rename(
        tmp_path / "old_production.toml")).settings


# -- checking a folder, listing ----------------------------------------------------------------

def test_check_folder_names_each_bad_file(tmp_path):
    preset_library.save({}, "Good One", tmp_path)
    preset_library.save({"cutoff": 4.0}, "Good Two", tmp_path)
    assert ([p.name for p in preset_library.check_folder(tmp_path)[0]],
            preset_library.check_folder(tmp_path)[1]) == (["Good One", "Good Two"], [])
    (tmp_path / "bad.toml").write_text(GOOD.replace("0.5", "nan"), encoding="utf-8")
    found, faults = preset_library.check_folder(tmp_path)
    assert len(found) == 2 and faults == [f"{tmp_path / 'bad.toml'}: sigma must be finite, got nan"]
    assert preset_library.check_folder(tmp_path / "gone")[1] == [
        f"{tmp_path / 'gone'}: library 'Checked': no such folder; skipped"]
    found, faults = preset_library.check_folder(preset_discovery.shipped_folder())
    assert len(found) == len(preset_discovery.load_all()) and faults == []


def test_records_list_every_file_with_source_path_and_state(studio, tmp_path):
    listed = preset_library.listing(studio + (library("Gone", tmp_path / "gone"),))
    rows = {(r["source"], r["name"]): (r["state"], r["shadowed_by"], r["path"])
            for r in listed["presets"]}
    assert rows[("Studio", "Hero Closeup")] == ("shadowed", "User",
                                                str(tmp_path / "studio" / "hero_closeup.toml"))
    assert rows[("User", "Hero Closeup")][:2] == ("active", None)
    assert [s["label"] for s in listed["sources"]] == ["Shipped", "User", "Studio", "Show",
                                                       "Gone"]
    assert [s["read_only"] for s in listed["sources"]] == [True, False, True, False, False]
    assert listed["faults"] == [f"{tmp_path / 'gone'}: library 'Gone': no such folder; skipped"]
    shown = preset_library.show(studio, "Hero Closeup")
    assert shown["source"] == "User" and shown["settings"]["cutoff"] == 3.5
    assert [other["source"] for other in shown["others"]] == ["Studio"]


def test_a_format_2_file_imports_in_todays_format(tmp_path):
    """The shipped Reference as format 2 wrote it, renamed: imported, it is written in
    today's tables and means what the shipped Reference means."""
    with open(os.path.join(FORMAT_2_SHIPPED, "reference.toml"), encoding="utf-8") as handle:
        text = handle.read().replace('name = "Reference"', 'name = "Old Reference"')
    source = tmp_path / "old.toml"
    source.write_text(text, encoding="utf-8")
    written = preset_library.import_preset(source, preset_discovery.Source(
        "User", str(tmp_path / "u"), "user"))
    assert "\n[osl]\nmin_minor_sigma = 2.0\n" in open(written, encoding="utf-8").read()
    assert preset_files.read(source).format == 2
    assert preset_files.load(written).format == preset_files.FORMAT
    assert preset_files.load(written).settings == preset_discovery.find("Reference").settings
