# SPDX-License-Identifier: GPL-3.0-or-later
"""The preset menu's operators in a real (headless) Blender: user presets round-trip,
refused names and a hostile user file change nothing, unregistering leaves nothing.

Each Blender runs ``tests/blender/preset_job.py`` in its own process with an empty
``BLENDER_USER_RESOURCES``; the assertions are here, on the job's record.
"""

import json
import os
import subprocess
import sys

import pytest

from ewa_texture_filter.core import presets

HERE = os.path.dirname(os.path.abspath(__file__))
JOB = os.path.join(HERE, "blender", "preset_job.py")
ADDON = os.path.join(os.path.dirname(HERE), "addon")
EDITED = {"cutoff": 2.5, "min_minor_sigma": 0.7, "texel_budget": 2048, "fold": "pairs"}


def run_job(tmp_path, python, package_path=None):
    """Run the job; ``package_path`` puts ``ewa_texture_filter`` on the path of a Python
    where it is not installed (bpy 4.2's venv has nothing but bpy and numpy)."""
    user = tmp_path / "user"
    user.mkdir()
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(user))
    if package_path:
        env["PYTHONPATH"] = os.pathsep.join(filter(None, [package_path, env.get("PYTHONPATH")]))
    out = tmp_path / "record.json"
    result = subprocess.run([python, JOB, str(out)], capture_output=True, text=True, env=env,
                            cwd=tmp_path)
    assert result.returncode == 0, result.stderr[-3000:]
    record = json.loads(out.read_text(encoding="utf-8"))
    assert "crash" not in record, record["crash"]
    return record, user


def check_record(record, user):
    folder = record["folder"]
    assert folder.startswith(str(user))
    production = presets.find("Production").settings
    fast = presets.find("Fast").settings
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
    assert record["menu"] == {"shipped": sorted(presets.load_all()), "user": ["My Grazing"],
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

    assert record["after_paper"]["settings"] == presets.find("Paper").settings
    assert record["paper_params_text"] == ""

    assert len(record["registered"]) == 9 and "Scene.ewa_texture_filter" in record["registered"]
    assert record["after_unregister"] == []
    assert record["cycles"] == [{"registered": record["registered"], "left": []}] * 3


def apply_entry(name, current):
    return ["operator", "ewa_texture_filter.preset_apply", name,
            "CHECKMARK" if name == current else "NONE", {"name": name}]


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
    shipped = sorted(presets.load_all())
    assert record["menu_drawn_user"] == (
        [apply_entry(name, "My Grazing") for name in shipped] + [["separator"]]
        + [apply_entry("My Grazing", "My Grazing")])
    *entries, separator, fault = record["menu_drawn"]
    assert entries == [apply_entry(name, "Fast") for name in shipped]
    assert separator == ["separator"]
    assert fault[0] == "label" and fault[2] == "ERROR"
    assert fault[1].startswith(f"{hostile}: not valid TOML")
    assert record["unknown_icons"] == []


def test_preset_operators_in_blender_5_0(tmp_path):
    check_record(*run_job(tmp_path, sys.executable))


def test_preset_operators_in_blender_4_2(tmp_path):
    python42 = os.environ.get("EWA_BPY42_PYTHON")
    if not python42:
        pytest.skip("EWA_BPY42_PYTHON is not set (`make test` sets it)")
    package_path = tmp_path / "package"
    package_path.mkdir()
    os.symlink(ADDON, package_path / "ewa_texture_filter")
    record, user = run_job(tmp_path, python42, str(package_path))
    assert record["version"][:2] == [4, 2]
    check_record(record, user)
