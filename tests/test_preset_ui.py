# SPDX-License-Identifier: GPL-3.0-or-later
"""The preset menu's operators in a real (headless) Blender: user presets round-trip,
refused names and a hostile user file change nothing, unregistering leaves nothing;
with two preset libraries (one read-only) and a missing one, the menu, ``api`` and
``presets list`` agree on every preset and its source, the clash is shown, the missing
folder is one warning; import refuses a bad file, export then import is exact.

Each Blender runs ``tests/blender/preset_job.py`` in its own process with an empty
``BLENDER_USER_RESOURCES``; the assertions are here, on the job's record.
"""

import json
import os
import subprocess
import sys

import pytest

from ewa_texture_filter.core import preset_discovery

HERE = os.path.dirname(os.path.abspath(__file__))
JOB = os.path.join(HERE, "blender", "preset_job.py")
EDITED = {"cutoff": 2.5, "min_minor_sigma": 0.7, "texel_budget": 2048, "fold": "pairs"}


def run_job(tmp_path, python, extension_zip=None):
    """Run the job; with ``extension_zip`` it installs the add-on from it (bpy 4.2's venv
    has nothing but bpy and numpy: the zip's wheels bring the rest)."""
    user = tmp_path / "user"
    user.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    if extension_zip:
        env["EWA_EXTENSION_ZIP"] = extension_zip
    out = tmp_path / "record.json"
    result = subprocess.run([python, JOB, str(out)], capture_output=True, text=True, env=env,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    record = json.loads(out.read_text(encoding="utf-8"))
    assert "crash" not in record, record["crash"]
    record["stderr"] = result.stderr
    return record, user


def check_record(record, user):
    folder = record["folder"]
    assert folder.startswith(str(user))
    production = preset_discovery.find("Production").settings
    fast = preset_discovery.find("Fast").settings
    mine = dict(fast, **EDITED)
    assert record["initial"]["settings"] == production and record["initial"]["files"] == []

    assert record["apply_fast"] == {"result": ["FINISHED"]}
    assert record["after_fast"]["settings"] == fast and record["after_fast"]["preset"] == "Fast"
    assert record["edited"]["settings"] == mine

    assert record["add_user"] == {"result": ["FINISHED"]}
    assert record["after_add"]["files"] == ["my_grazing.toml"]
    assert record["after_add"]["preset"] == "My Grazing"
    assert "min_minor_sigma = 0.7\n" in record["saved_text"]  # float32 saved as typed
    assert record["after_production"]["settings"] == production
    assert record["apply_user"] == {"result": ["FINISHED"]}
    assert record["after_user"]["settings"] == mine
    assert record["after_user"]["preset"] == "My Grazing"
    assert record["menu"] == {"shipped": sorted(preset_discovery.load_all()), "user": ["My Grazing"],
                              "faults": []}

    refused = record["refused"]
    assert refused["add_shipped"]["error"].startswith("Error: 'Fast' is a shipped preset")
    assert "'../escape' contains a path separator" in refused["add_path"]["error"]
    assert "'Production' is a shipped preset and cannot" in refused["remove_shipped"]["error"]
    assert "no preset named 'No Such Preset'" in refused["apply_missing"]["error"]
    assert record["unchanged_after_refused"]
    assert record["after_refused"]["files"] == ["my_grazing.toml"]

    assert record["remove_user"] == {"result": ["FINISHED"]}
    assert record["after_remove"]["files"] == [] and record["after_remove"]["preset"] == ""

    hostile = os.path.join(folder, "evil.toml")
    assert record["apply_hostile"]["error"].startswith(f"Error: {hostile}: not valid TOML")
    assert "never run" in record["apply_hostile"]["error"]
    assert record["unchanged_after_hostile"] and not record["hostile_ran"]
    assert len(record["menu_with_hostile"]) == 1
    assert record["menu_with_hostile"][0].startswith(f"{hostile}: not valid TOML")

    check_drawing(record, hostile)

    assert record["after_paper"]["settings"] == preset_discovery.find("Paper").settings
    assert record["paper_params_text"] == ""

    check_libraries(record, user)

    assert len(record["registered"]) == 19 and "Scene.ewa_texture_filter" in record["registered"]
    assert record["after_unregister"] == []
    assert record["cycles"] == [{"registered": record["registered"], "left": []}] * 3


def apply_entry(name, current):
    return ["operator", "ewa_texture_filter.preset_apply", name,
            "CHECKMARK" if name == current else "NONE", {"name": name}]


MENU_TAIL = [["separator"],
             ["operator", "ewa_texture_filter.preset_import", "Import Preset...", "IMPORT", {}],
             ["operator", "ewa_texture_filter.preset_export", "Export Settings...", "EXPORT", {}],
             ["operator", "ewa_texture_filter.preset_refresh", "Refresh", "FILE_REFRESH", {}]]


def check_drawing(record, hostile):
    """The header offers save and remove for a user preset, save under a new name for a
    shipped one; the menu lists shipped, then user presets, then refused files."""
    add, remove = "ewa_texture_filter.preset_add", "ewa_texture_filter.preset_remove"
    assert record["header_shipped"] == [
        ["menu", "EWA_MT_presets", "Fast"], ["operator", add, "", "ADD", {"name": ""}],
        ["set", "enabled", False], ["operator", remove, "", "REMOVE", {"name": "Fast"}]]
    assert record["header_user"] == [
        ["menu", "EWA_MT_presets", "My Grazing"],
        ["operator", add, "", "ADD", {"name": "My Grazing"}],
        ["set", "enabled", True], ["operator", remove, "", "REMOVE", {"name": "My Grazing"}]]
    shipped = sorted(preset_discovery.load_all())
    user_heading = ["label", f"User ({record['folder']})", "NONE"]
    assert record["menu_drawn_user"] == (
        [["label", "Shipped", "NONE"]] + [apply_entry(name, "My Grazing") for name in shipped]
        + [["separator"], user_heading, apply_entry("My Grazing", "My Grazing")] + MENU_TAIL)
    heading, *entries, separator, fault = record["menu_drawn"][:-len(MENU_TAIL)]
    assert record["menu_drawn"][-len(MENU_TAIL):] == MENU_TAIL
    assert heading == ["label", "Shipped", "NONE"]
    assert entries == [apply_entry(name, "Fast") for name in shipped]
    assert separator == ["separator"]
    assert fault[0] == "label" and fault[2] == "ERROR"
    assert fault[1].startswith(f"{hostile}: not valid TOML")
    assert record["unknown_icons"] == []


def menu_rows(drawing):
    """(source, name, state) of every preset a drawn menu lists, and its fault lines."""
    rows, faults, source = [], [], None
    for call in drawing[:-len(MENU_TAIL)]:
        if call[0] == "label" and call[2] == "NONE":
            source = call[1].split(" (")[0]
        elif call[0] == "label" and call[2] == "INFO":
            rows.append((source, call[1].rsplit(" (shadowed by ", 1)[0], "shadowed"))
        elif call[0] == "label" and call[2] == "ERROR":
            faults.append(call[1])
        elif call[0] == "operator":
            rows.append((source, call[2], "active"))
    return rows, faults


def listed_rows(listing):
    return [(r["source"], r["name"], r["state"]) for r in listing["presets"]
            if r["state"] != "refused"]


def check_libraries(record, user):
    done = record["libraries"]
    config = done["config_folder"]
    assert config == str(user / "config") == done["config_found_without_blender"]
    assert [done[key] for key in ("add_studio", "add_show", "add_gone")] == [
        {"result": ["FINISHED"]}] * 3
    assert "two libraries are named 'show'" in done["add_twice"]["error"]
    base = os.path.join(config, "")
    gone = f"{base}gone: library 'Gone': no such folder; skipped"

    # the menu, api and the command line agree on every preset and its source
    rows, faults = menu_rows(done["menu_drawn"])
    assert rows == listed_rows(done["api_list"])
    assert [row for row in rows if row[0] != "Shipped"] == [
        ("User", "Hero Closeup", "active"), ("Studio", "Ground at 4K", "active"),
        ("Studio", "Hero Closeup", "shadowed"), ("Show", "Ground at 4K", "shadowed")]
    assert faults == done["api_list"]["faults"] == [gone]
    assert done["menu_drawn_again"] == done["menu_drawn"]
    assert ["label", "Hero Closeup (shadowed by User)", "INFO"] in done["menu_drawn"]
    assert ["label", f"Studio ({base}studio) read-only", "NONE"] in done["menu_drawn"]
    cli = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "presets", "list",
                          "--json", "--config", config], capture_output=True, text=True)
    listed, in_blender = json.loads(cli.stdout), done["api_list_after_remove"]
    # the same but for the shipped folder, which is the installed extension's in 4.2
    assert [item for item in listed["presets"] if item["source"] != "Shipped"] == [
        item for item in in_blender["presets"] if item["source"] != "Shipped"]
    assert (listed["sources"][1:], listed["faults"]) == (in_blender["sources"][1:],
                                                         in_blender["faults"])
    assert listed_rows(listed) == listed_rows(in_blender)
    assert cli.stderr == ""  # Gone was taken off the list
    # the missing library: reported once, though drawn, listed and scanned several times
    assert record["stderr"].count("no such folder") == 1
    assert f"EWA Texture Filter: warning: {gone}\n" in record["stderr"]
    prefs = done["preferences_drawn"]
    assert ["label", f"Gone: {base}gone", "ERROR"] in prefs and ["label", "skipped", "NONE"] in prefs
    assert ["label", "2 presets, read-only", "NONE"] in prefs

    # which preset the scene uses, and where from
    assert done["api_show"]["source"] == "Studio" and done["api_show"]["settings"][
        "texel_budget"] == 4096
    assert done["apply_studio"] == {"result": ["FINISHED"]}
    assert (done["after_apply"]["preset"], done["after_apply"]["source"]) == ("Ground at 4K",
                                                                              "Studio")
    marked = [call for call in done["menu_after_apply"] if call[:1] == ["operator"]
              and call[3] == "CHECKMARK"]
    assert marked == [apply_entry("Ground at 4K", "Ground at 4K")]
    assert menu_rows(done["menu_after_apply"])[0] == rows

    # import and export
    assert done["destinations"] == ["User", "Show"]  # Studio is read-only, Gone missing
    assert done["export"] == done["import"] == done["apply_imported"] == {"result": ["FINISHED"]}
    assert done["imported_settings"] == done["exported_settings"]
    assert done["exported_settings"]["sample_scale"] == 0.1 and done["imported_source"] == "Show"
    assert "already there; import with replace" in done["import_again"]["error"]
    assert done["import_read_only"] == ("cannot import into Studio: library 'Studio' is "
                                        "listed as read-only")
    bad = f"{base}mail{os.sep}bad.toml: cutoff = 99.0 is out of range 1.0 .. 8.0"
    assert done["import_bad"]["error"] == f"Error: {bad}\n"
    assert done["import_bad_wrote_nothing"] and done["api_import_bad"] == bad
    assert done["api_import"] == os.path.join(record["folder"], "api_look.toml")
    assert done["api_check"] == [
        f"{base}mail{os.sep}api.toml: holds the preset 'Api Look', whose file name is "
        f"api_look.toml", bad]


def test_preset_operators_in_blender_5_0(tmp_path):
    check_record(*run_job(tmp_path, sys.executable))


def test_preset_operators_in_blender_4_2(tmp_path, package):
    python42 = os.environ.get("EWA_BPY42_PYTHON")
    if not python42:
        pytest.skip("EWA_BPY42_PYTHON is not set (`make test` sets it)")
    record, user = run_job(tmp_path, python42, package)
    assert record["version"][:2] == [4, 2]
    check_record(record, user)
