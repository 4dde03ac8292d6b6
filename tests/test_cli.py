# SPDX-License-Identifier: GPL-3.0-or-later
"""The command line: outputs, one-line errors, exit codes, nothing half-written."""

import os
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
