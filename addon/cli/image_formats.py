# SPDX-License-Identifier: GPL-3.0-or-later
"""The image files ``render -o`` can write, a leaf module: the argument parser refuses
other extensions before Blender starts, and the render writes the format named here."""

#: Image files ``render -o`` can write, by extension (Blender's format names).
IMAGE_FORMATS = {".png": "PNG", ".exr": "OPEN_EXR", ".jpg": "JPEG", ".jpeg": "JPEG",
                 ".tif": "TIFF", ".tiff": "TIFF"}
