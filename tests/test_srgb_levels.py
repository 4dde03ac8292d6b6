# SPDX-License-Identifier: GPL-3.0-or-later
"""An 8-bit sRGB texture's converted material at one sample converges where its own node
does (``bench srgb``, small): Cycles blends the texels encoded, and the node path's levels
must integrate that blend, not the decoded texels' (20 % brighter on random colours)."""

import json
import subprocess
import sys

import pytest


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    out = tmp_path_factory.mktemp("srgb") / "srgb.json"
    done = subprocess.run([sys.executable, "-m", "ewa_texture_filter", "bench", "srgb",
                           "--res", "24", "--ref-spp", "256", "--kinds", "random",
                           "--scales", "1.5,4", "--json", str(out)],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    return {(case["texels_per_pixel"], case["space"]): case
            for case in json.loads(out.read_text())["cases"]}


@pytest.mark.parametrize("scale", [1.5, 4.0], ids=["near 1:1", "minified"])
def test_srgb_texture_converges_where_its_node_does(cases, scale):
    """Within 2x the NMSE of the same values as a linear float texture (the filter's own
    error; 1.4x measured, the decoded texels' levels were 15x and 250x it) and within
    0.5 % of the node's mean (it was +21 %)."""
    srgb, floor = cases[scale, "sRGB"], cases[scale, "Linear float"]
    assert abs(srgb["mean_ratio"] - 1.0) < 0.005
    assert srgb["nmse"] < 2.0 * floor["nmse"]
    assert abs(cases[scale, "Non-Color"]["mean_ratio"] - 1.0) < 0.005
