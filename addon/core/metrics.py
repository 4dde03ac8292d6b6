# SPDX-License-Identifier: GPL-3.0-or-later
"""The one error measure every comparison of the project reports, NMSE: the demo, the
benchmark, the studies and the tests all import it from here (the core, because the
demo ships in the extension zip and the benchmark does not)."""

import numpy as np


def nmse(image, reference, mask=None):
    """Normalised mean squared error, sum (image - reference)^2 / sum reference^2, over the
    pixels of the boolean ``mask`` (every element when None), in float64. Not symmetric:
    the reference normalises, so it comes second."""
    image, reference = np.asarray(image), np.asarray(reference)
    if mask is not None:
        image, reference = image[mask], reference[mask]
    image, reference = image.astype(np.float64), reference.astype(np.float64)
    return float(((image - reference) ** 2).sum() / (reference ** 2).sum())
