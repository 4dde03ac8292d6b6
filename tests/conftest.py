# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures: the bpy 4.2 LTS interpreter and the extension zip built once per session."""

import os
import subprocess
import sys

import pytest
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MANIFEST = os.path.join(ROOT, "blender_manifest.toml")


def bpy42_python():
    """The 4.2 LTS interpreter: EWA_BPY42_PYTHON, as for the shader tests, or the Makefile's venv."""
    path = os.environ.get("EWA_BPY42_PYTHON") or os.path.join(ROOT, ".venv-bpy42", "bin", "python")
    if not os.path.isfile(path):
        pytest.fail(f"no bpy 4.2 interpreter at {path}: run `make test` or set EWA_BPY42_PYTHON")
    return path


def bpy52_python():
    """The bpy 5.2 LTS interpreter (Python 3.13): EWA_BPY52_PYTHON, which `make test` sets
    where the machine has a Python 3.13; the test is skipped where it has none."""
    path = os.environ.get("EWA_BPY52_PYTHON")
    if not path:
        pytest.skip("no bpy 5.2 (needs Python 3.13; `make test` sets EWA_BPY52_PYTHON where it finds one)")
    if not os.path.isfile(path):
        pytest.fail(f"EWA_BPY52_PYTHON={path} does not exist")
    return path


@pytest.fixture(scope="session")
def package(tmp_path_factory):
    """The zip, built once per session (per worker) with the shared wheel cache in build/."""
    folder = tmp_path_factory.mktemp("extension")
    result = subprocess.run(
        [sys.executable, os.path.join(ROOT, "tools", "build_extension.py"),
         "--dist", str(folder / "dist"), "--work", str(folder / "work"),
         "--wheel-cache", os.path.join(ROOT, "build", "wheels")],
        capture_output=True, text=True)
    assert result.returncode == 0, f"build failed:\n{result.stdout}\n{result.stderr}"
    with open(MANIFEST, "rb") as handle:
        manifest = tomllib.load(handle)
    path = folder / "dist" / f"{manifest['id']}-{manifest['version']}.zip"
    assert path.is_file(), f"build wrote no {path.name}:\n{result.stdout}"
    return str(path)
