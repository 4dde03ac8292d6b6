# SPDX-License-Identifier: GPL-3.0-or-later
"""The command line: outputs, one-line errors, exit codes, nothing half-written."""

import json
import os
import re
import subprocess
import sys

import pytest

from ewa_texture_filter.core import constants, osl_header, weightmap

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "ewa_texture_filter", *args],
                          capture_output=True, text=True, cwd=cwd)


@pytest.mark.parametrize("layout, kernel, size", [("1d", "gaussian", 256), ("quarter", "box", 32),
                                                  ("2d", "elliptical_gaussian", 48)])
def test_bake_weights_writes_a_valid_map(tmp_path, layout, kernel, size):
    out = tmp_path / "w.exr"
    result = run("bake-weights", "--kernel", kernel, "--layout", layout, "--size", str(size),
                 "-o", str(out))
    assert result.returncode == 0, result.stderr
    table = weightmap.load(out)
    assert (table.layout, table.size, table.kernel["kernel"]) == (layout, size, kernel)


def test_kernel_parameters_reach_the_map(tmp_path):
    out = tmp_path / "w.exr"
    result = run("bake-weights", "--param", "sigma_px=0.75", "--param", "cutoff=4", "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert weightmap.load(out).kernel["sigma_px"] == 0.75


@pytest.mark.parametrize("args, code, message", [
    (["--kernel", "box", "--layout", "1d"], 1, "biaxial"),
    (["--size", "1"], 2, "size must be"),
    (["--kernel", "nope"], 2, "invalid choice"),
    (["--param", "sigma_px=__import__('os')"], 2, "not a number"),
    (["--param", "sigma_px=-1"], 1, "sigma_px must be a positive"),
    (["--param", "bogus=1"], 1, "bad parameters"),
    (["-o", " "], 2, "output path is empty"),
])
def test_bad_arguments_fail_in_one_line_and_write_nothing(tmp_path, args, code, message):
    out = tmp_path / "w.exr"
    result = run("bake-weights", *args, "-o", str(out))
    assert result.returncode == code
    assert message in result.stderr
    if code == 1:
        assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_bake_mip_of_a_missing_texture_is_one_line(tmp_path):
    result = run("bake-mip", str(tmp_path / "absent.png"), "-o", str(tmp_path / "m.exr"))
    assert result.returncode == 1
    assert "absent.png" in result.stderr and len(result.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_osl_header_is_generated_from_the_constants():
    path = os.path.join(ROOT, "osl", "ewa_constants.h")
    with open(path, encoding="utf-8") as handle:
        assert handle.read() == osl_header.text()
    assert f"#define EWA_DEFAULT_TABLE_SIZE {constants.DEFAULT_TABLE_SIZE}" in osl_header.text()
    result = run("gen-osl-header", "--check", "-o", path)
    assert result.returncode == 0, result.stderr


def test_header_check_reports_a_stale_file(tmp_path):
    stale = tmp_path / "h.h"
    stale.write_text("#define EWA_DEFAULT_TABLE_SIZE 1\n")
    result = run("gen-osl-header", "--check", "-o", str(stale))
    assert result.returncode == 1 and "out of date" in result.stderr


# -- presets -------------------------------------------------------------------------------

def preset_config(tmp_path):
    """A Blender config folder with user presets and a library list of two libraries (Studio
    read-only) and a missing one; names found twice."""
    from ewa_texture_filter.core import preset_library

    config = tmp_path / "config"
    user = preset_library.user_folder(config)
    preset_library.save({"cutoff": 3.5}, "Hero Closeup", user)
    preset_library.save({"cutoff": 2.0}, "Hero Closeup", tmp_path / "studio")
    preset_library.save({"texel_budget": 4096}, "Ground at 4K", tmp_path / "studio")
    preset_library.save({"fold": "pairs"}, "Ground at 4K", tmp_path / "show")
    listed = preset_library.libraries_file(config)
    preset_library.add_library(listed, "Studio", str(tmp_path / "studio"), read_only=True)
    preset_library.add_library(listed, "Show", str(tmp_path / "show"))
    return config


def test_presets_list_shows_every_preset_with_source_and_path(tmp_path):
    from ewa_texture_filter.core import preset_library

    config = preset_config(tmp_path)
    result = run("presets", "list", "--json", "--config", str(config))
    assert result.returncode == 0 and result.stderr == "", result.stderr
    listed = json.loads(result.stdout)
    assert listed == preset_library.listing(preset_library.configured_sources(config)[0])
    rows = [(r["source"], r["name"], r["state"], r["shadowed_by"]) for r in listed["presets"]
            if r["source"] != "Shipped"]
    assert rows == [("User", "Hero Closeup", "active", None),
                    ("Studio", "Ground at 4K", "active", None),
                    ("Studio", "Hero Closeup", "shadowed", "User"),
                    ("Show", "Ground at 4K", "shadowed", "Studio")]
    text = run("presets", "list", "--config", str(config)).stdout
    assert f"Studio: {tmp_path / 'studio'} (read-only)\n" in text
    assert re.search(r"  Hero Closeup +\S+studio/hero_closeup\.toml  \[shadowed by User\]\n",
                     text)
    # BLENDER_USER_CONFIG finds the same folder, as it does for Blender
    env = dict(os.environ, BLENDER_USER_CONFIG=str(config))
    found = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "presets", "list",
                            "--json"], capture_output=True, text=True, env=env)
    assert json.loads(found.stdout) == listed


def test_a_missing_library_is_one_warning_and_the_list_still_answers(tmp_path):
    config = preset_config(tmp_path)
    plain = json.loads(run("presets", "list", "--json", "--config", str(config)).stdout)
    result = run("presets", "list", "--json", "--config", str(config),
                 "--library", f"Gone={tmp_path / 'gone'}")
    assert result.returncode == 0
    assert result.stderr.splitlines() == [
        f"warning: {tmp_path / 'gone'}: library 'Gone': no such folder; skipped"]
    listed = json.loads(result.stdout)
    assert listed["presets"] == plain["presets"]
    assert [s["label"] for s in listed["sources"]][-1] == "Gone"


def test_presets_show_resolves_a_library_name(tmp_path):
    config = preset_config(tmp_path)
    result = run("presets", "show", "Ground at 4K", "--config", str(config))
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0] == f"Ground at 4K (Studio, format 3): {tmp_path / 'studio' / 'ground_at_4k.toml'}"
    assert "  texel_budget = 4096" in lines
    assert lines[-1] == f"shadows Show: {tmp_path / 'show' / 'ground_at_4k.toml'}"
    shown = json.loads(run("presets", "show", "Hero Closeup", "--json", "--config",
                           str(config)).stdout)
    assert (shown["source"], shown["settings"]["cutoff"]) == ("User", 3.5)
    missing = run("presets", "show", "Nothing", "--config", str(config))
    assert missing.returncode == 1 and len(missing.stderr.splitlines()) == 1
    assert missing.stderr.startswith("error: no preset named 'Nothing'")
    bad = run("presets", "show", "Fast", "--library", "User=/x")
    assert bad.returncode == 2 and "library name 'User' is taken" in bad.stderr


def test_presets_check_fails_on_one_bad_file_and_names_it(tmp_path):
    from ewa_texture_filter.core import preset_library

    preset_library.save({}, "Good", tmp_path)
    good = run("presets", "check", str(tmp_path))
    assert good.returncode == 0 and good.stdout == f"{tmp_path}: 1 preset(s), all load\n"
    bad = tmp_path / "broken.toml"
    bad.write_text('format = 2\nname = "Broken"\n[filter]\ncutoff = 99.0\n', encoding="utf-8")
    result = run("presets", "check", str(tmp_path))
    assert result.returncode == 1
    assert result.stderr.splitlines() == [
        f"{bad}: cutoff = 99.0 is out of range 1.0 .. 8.0",
        f"error: {tmp_path}: 1 fault(s); 1 preset(s) load"]
    assert run("presets", "check", str(tmp_path / "gone")).returncode == 1
