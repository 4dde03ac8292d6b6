# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared test inputs: real textures in linear light and realistic random footprints.

Imported as ``from footprints import ...``: pytest's default "prepend" import mode
puts this directory on sys.path, so no package or conftest is needed.
"""

import numpy as np
import skimage.data


def srgb_to_linear(v):
    """The exact sRGB decoding curve (IEC 61966-2-1) for values in [0, 1]."""
    v = np.asarray(v, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def real_textures():
    """brick, grass and gravel from scikit-image (512 x 512 grey), as linear H x W x 1 float64."""
    return {
        name: srgb_to_linear(getattr(skimage.data, name)() / 255.0)[:, :, None]
        for name in ("brick", "grass", "gravel")
    }


def _rotation(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def random_footprints(rng, n, width, height, max_anisotropy=8):
    """(t0, J) for n footprints: J = R(a) diag(s1, s2) R(b) with random sign flips.

    Centres are uniform over the texture; s1 is log-uniform in [0.5, 40] texels per
    pixel and s1 / s2 log-uniform in [1, max_anisotropy]; flipping a row mirrors the
    UVs, so determinants of both signs occur.
    """
    t0 = rng.uniform([0.0, 0.0], [width, height], size=(n, 2))
    s1 = np.exp(rng.uniform(np.log(0.5), np.log(40.0), n))
    s2 = s1 / np.exp(rng.uniform(0.0, np.log(max_anisotropy), n))
    diag = np.zeros((n, 2, 2))
    diag[:, 0, 0], diag[:, 1, 1] = s1, s2
    flips = rng.choice([-1.0, 1.0], size=(n, 2, 1))
    J = flips * (_rotation(rng.uniform(0, 2 * np.pi, n)) @ diag @ _rotation(rng.uniform(0, 2 * np.pi, n)))
    return t0, J
