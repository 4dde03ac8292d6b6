# SPDX-License-Identifier: GPL-3.0-or-later
"""Make sure Blender's own OpenImageIO is the one imported, where Blender has one.

Blender 5.x ships OpenImageIO (with PyOpenColorIO and oslquery) for its OSL Script
node; a different build imported first — such as the wheel this extension carries
for Blender 4.x, which ships none — breaks every Script node's sockets
(../shared/NOTES.md). The bpy module keeps the bundled modules off ``sys.path`` until
``expose_bundled_modules()``; Blender's executable puts the extensions' site-packages
(our wheels) ahead of its own. So import Blender's OpenImageIO explicitly, first.
"""

import os
import sys

import bpy


def _bundled_site_packages():
    lib = os.path.join(bpy.utils.resource_path("LOCAL"), "python", "lib")
    version = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    for folder in (os.path.join(lib, version, "site-packages"),  # Linux, macOS
                   os.path.join(lib, "site-packages")):  # Windows
        if os.path.isdir(os.path.join(folder, "OpenImageIO")):
            return folder
    return None


def expose():
    expose_modules = getattr(bpy.utils, "expose_bundled_modules", None)
    if expose_modules is not None:
        expose_modules()
    folder = _bundled_site_packages()
    if folder is None or "OpenImageIO" in sys.modules:
        return  # Blender 4.x (the wheel is the only build), or already decided
    sys.path.insert(0, folder)
    try:
        import OpenImageIO  # noqa: F401  (Blender's own build, before any wheel's)
    finally:
        sys.path.remove(folder)
