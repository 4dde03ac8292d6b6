# SPDX-License-Identifier: GPL-3.0-or-later
"""Image sequences: which file an Image Texture node shows at a scene frame, as Blender
picks it (``BKE_image_user_frame_get`` for the frame number, ``BLI_path_sequence_decode``
and ``_encode`` for the file name), so that each frame bakes the file Blender reads."""

import os
import re

_DIGITS = re.compile(r"\d+")


def _c_remainder(a, b):
    """C's ``a % b``: the sign of ``a``."""
    return a - b * int(a / b)


def image_frame(scene_frame, frame_start, frame_duration, frame_offset, cyclic):
    """The frame number of the sequence shown at ``scene_frame``: the node's Start Frame
    shows the first of its Frames, Offset shifts the numbers, Cyclic repeats them, and
    outside the range (not cyclic) the first or last one stays."""
    length = frame_duration
    if length <= 0:
        return 0
    frame = scene_frame - frame_start + 1
    if cyclic:
        frame = _c_remainder(frame, length)
        if frame < 0:
            frame += length
        if frame == 0:
            frame = length
    return min(max(frame, 0), length) + frame_offset


def frame_path(path, number):
    """The file of frame ``number`` of a sequence whose first file is ``path``: the
    last run of digits in the file name before its extension, replaced by the number
    zero-padded to that run's width (negative numbers read frame 0); a name without
    digits gets the number before its extension."""
    folder, name = os.path.split(os.fspath(path))
    stem, extension = os.path.splitext(name)
    runs = list(_DIGITS.finditer(stem))
    width = len(runs[-1].group()) if runs else 0
    head, tail = (stem[:runs[-1].start()], stem[runs[-1].end():]) if runs else (stem, "")
    number = max(0, number)
    digits = f"{number:0{width}d}" if width or number else ""  # C's %.0d prints no 0
    return os.path.join(folder, f"{head}{digits}{tail}{extension}")
