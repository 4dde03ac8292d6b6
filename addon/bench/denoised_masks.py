# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench denoised``' regions of the frame, from renders of the same camera
(``denoised_scenes``: the coverage, the sun's light with and without the ball's shadow),
NumPy only:

- interior: pixels every sample of which hits the ground (its coverage 1 within 1e-6): the
  ground's texture alone makes them;
- silhouettes: pixels partly ball, partly ground;
- shadow: interior pixels the ball keeps some of the sun from;
- reflection: pixels the ball alone covers (the ground they show is a mirror's secondary
  hit);
- BENCHMARK's bands below the horizon (``scenes.plane_bands``), over the interior;
- frame: every pixel.
"""

import numpy as np

from .denoised_scenes import BALL_CHANNEL, GROUND_CHANNEL
from .scenes import BAND_NAMES, plane_bands

#: A coverage this close to 1 is every sample.
FULL = 1.0 - 1e-6
#: A ground pixel whose sunlight the ball lowers by more than this share is in its shadow
#: (the two sunlight renders share their seed: elsewhere they agree to float rounding).
SHADOWED = 1e-3
#: The regions in the order the tables list them.
REGION_NAMES = ("frame",) + BAND_NAMES + ("interior", "silhouettes", "shadow", "reflection")


def regions(coverage, sunlit, unshadowed, res):
    """{name: boolean H x W mask} from the coverage render (H x W x channels: the ground's
    share of the samples in ``GROUND_CHANNEL``, the ball's in ``BALL_CHANNEL``) and the
    sun's light on the ground with and without the ball's shadow (H x W)."""
    ground, ball = coverage[..., GROUND_CHANNEL], coverage[..., BALL_CHANNEL]
    interior = ground >= FULL
    masks = {"frame": np.ones(ground.shape, bool)}
    bands = plane_bands(ground + ball >= FULL, res)
    masks.update({name: band & interior for name, band in bands.items()})
    masks["interior"] = interior
    masks["silhouettes"] = (ground > 0.0) & (ball > 0.0)
    masks["shadow"] = interior & (sunlit < (1.0 - SHADOWED) * unshadowed)
    masks["reflection"] = ball >= FULL
    return masks


def counts(masks):
    """Each region's pixel count (the report's "pixels" row)."""
    return {name: int(mask.sum()) for name, mask in masks.items()}
