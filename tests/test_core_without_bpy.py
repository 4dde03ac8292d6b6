# SPDX-License-Identifier: GPL-3.0-or-later
"""The core must import and work where bpy cannot be imported at all."""

import subprocess
import sys

BLOCK_BPY = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name == "bpy" or name.startswith("bpy.") or name in ("mathutils", "bmesh"):
            raise ImportError("bpy is unavailable in this test")
sys.meta_path.insert(0, Block())
import importlib, pkgutil
import ewa_texture_filter.core as core
for info in pkgutil.iter_modules(core.__path__):
    importlib.import_module("ewa_texture_filter.core." + info.name)
from ewa_texture_filter.core import kernels, weightmap
assert weightmap.bake(kernels.gaussian(), "1d", 16).values[0] == 1.0
assert not any(m == "bpy" or m.startswith("bpy.") for m in sys.modules)
print("ok")
"""


def test_every_core_module_imports_without_bpy():
    result = subprocess.run([sys.executable, "-c", BLOCK_BPY], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "ok"
