# SPDX-License-Identifier: GPL-3.0-or-later
"""The orientation probe: a 1 x 2 EXR whose top row is 1 and bottom row 0.

OSL ``texture()`` counts rows from the top of the file in Blender up to 5.1
(OpenImageIO) and from the bottom in 5.2 (Cycles' own image manager). The shader
reads the probe once per lookup and flips its row coordinates to match, so a baked
scene renders the same in every version, with or without the add-on installed.
"""

import os

import numpy as np

from . import exr

PROBE_NAME = "ewa_orientation.exr"
KIND = "orientation_probe"


def ensure_probe(folder):
    """The probe's path in ``folder``, written (atomically) if it is not there yet."""
    path = os.path.join(os.fspath(folder), PROBE_NAME)
    try:
        pixels, meta = exr.read(path, kind=KIND)
        if pixels.shape[:2] == (2, 1) and pixels[0, 0, 0] == 1 and pixels[1, 0, 0] == 0:
            return path
    except (exr.ExrError, OSError):
        pass  # missing or not ours: write it
    exr.write(path, np.array([[1.0], [0.0]], dtype=np.float32), {"kind": KIND})
    return path
