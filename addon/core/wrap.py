# SPDX-License-Identifier: GPL-3.0-or-later
"""Wrap modes, as Blender's image extension modes, applied to integer texel indices."""

import numpy as np

#: repeat; extend (clamp to edge); clip (transparent black outside); mirror (period 2 x size).
WRAPS = ("repeat", "extend", "clip", "mirror")


def check(wrap):
    """Refuse an unknown wrap mode with the list of valid ones."""
    if wrap not in WRAPS:
        raise ValueError(f"unknown wrap mode {wrap!r}; choose one of {', '.join(WRAPS)}")


def wrap_index(index, size, wrap):
    """Texel index after wrapping; -1 marks a CLIP texel outside (its value is 0)."""
    check(wrap)
    if wrap == "repeat":
        return np.mod(index, size)
    if wrap == "extend":
        return np.clip(index, 0, size - 1)
    if wrap == "mirror":
        m = np.mod(index, 2 * size)
        return np.where(m < size, m, 2 * size - 1 - m)
    return np.where((index >= 0) & (index < size), index, -1)
