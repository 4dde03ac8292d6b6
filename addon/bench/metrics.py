# SPDX-License-Identifier: GPL-3.0-or-later
"""Error measures of BENCHMARK.md, over a mask of pixels (NumPy only)."""

import math

import numpy as np

#: PSNR peak: every texture here is linear in [0, 1].
PEAK = 1.0


def nmse(image, truth, mask):
    """Sum (I - R)^2 / sum R^2 over ``mask`` (the paper's figure)."""
    difference = (image[mask] - truth[mask]).astype(np.float64)
    return float((difference**2).sum() / (truth[mask].astype(np.float64) ** 2).sum())


def psnr(image, truth, mask, peak=PEAK):
    mse = float(((image[mask] - truth[mask]).astype(np.float64) ** 2).mean())
    return math.inf if mse == 0 else 10.0 * math.log10(peak * peak / mse)


def ssim(image, truth, mask):
    """Mean structural similarity over ``mask`` (the SSIM map of the whole frame)."""
    from skimage.metrics import structural_similarity

    _, full = structural_similarity(image.astype(np.float64), truth.astype(np.float64),
                                    data_range=PEAK, full=True)
    return float(full[mask].mean())


def first_reaching(samples, values, threshold):
    """The first of ``samples`` whose value is at least ``threshold``, or None."""
    return next((s for s, v in zip(samples, values) if v >= threshold), None)


def flicker(frames, truths, mask):
    """Frame-to-frame flicker: RMS over ``mask`` and consecutive frame pairs of the
    change of the error, (I[t+1] - I[t]) - (R[t+1] - R[t]); zero when a method's
    frames change exactly as the true picture does, whatever its constant bias."""
    frames = np.asarray(frames, dtype=np.float64)
    truths = np.asarray(truths, dtype=np.float64)
    if len(frames) < 2 or frames.shape != truths.shape:
        raise ValueError(f"flicker needs two or more frames matching the references, got "
                         f"{frames.shape} and {truths.shape}")
    change = np.diff(frames - truths, axis=0)
    return float(np.sqrt((change[:, mask] ** 2).mean()))


def hardest_window(error, mask, size):
    """Top-left (row, col) of the ``size`` x ``size`` window inside ``mask`` holding the
    most squared error (only windows whose pixels are all in the mask)."""
    height, width = error.shape
    if size > min(height, width):
        raise ValueError(f"window {size} is larger than the {height} x {width} image")

    def window_sums(values):
        padded = np.zeros((height + 1, width + 1))
        padded[1:, 1:] = np.cumsum(np.cumsum(values, axis=0), axis=1)
        return (padded[size:, size:] - padded[:-size, size:] - padded[size:, :-size]
                + padded[:-size, :-size])

    energy = window_sums(np.where(mask, error, 0.0))
    inside = window_sums(mask.astype(np.float64)) >= size * size - 0.5
    if not inside.any():
        raise ValueError(f"no {size} x {size} window lies inside the mask")
    energy = np.where(inside, energy, -np.inf)
    row, col = np.unravel_index(int(np.argmax(energy)), energy.shape)
    return int(row), int(col)
