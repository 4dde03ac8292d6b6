# SPDX-License-Identifier: GPL-3.0-or-later
"""Error measures of BENCHMARK.md over a mask of pixels beside NMSE (``core.metrics``),
and ``bench renders``' measures of a method's ladder of sample counts: the time it takes to
reach an NMSE, its NMSE at a given time (NumPy only)."""

import math

import numpy as np

from .config import PLATEAU_SPP, THRESHOLDS
from .scenes import SVM_LINEAR, USER_BUILT_INS

#: PSNR peak: every texture here is linear in [0, 1].
PEAK = 1.0
#: How tables and the JSON name the denoiser setting.
DENOISE_KEY = {False: "off", True: "on"}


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


# -- bench renders: a method's ladder of sample counts ------------------------------------
# results: {label: {"spp": {spp: {denoise: {"nmse", "seconds", ...}}}, ...}}, as measured.

def denoise_settings_of(denoiser_available):
    return (False, True) if denoiser_available else (False,)


def result_of(results, label, spp, denoise=False):
    return results[label]["spp"][spp][denoise]


def ladder(results, label, spps, denoise=False, region=None, clock="seconds"):
    """The method's (seconds, nmse) points along the spp ladder (with ``region``, results
    whose "nmse" is {region: nmse}: that region's; ``clock``, the result's key of the
    seconds)."""
    points = []
    for spp in spps:
        result = result_of(results, label, spp, denoise)
        error = result["nmse"] if region is None else result["nmse"][region]
        points.append((result[clock], error))
    return points


def band_bias(image, reference, bands):
    """Each band's ({name: mask}) mean over the reference's, less 1 (RGB)."""
    return {name: float(image[..., :3][band].mean() / reference[..., :3][band].mean() - 1.0)
            for name, band in bands.items()}


def time_to(points, threshold):
    """Seconds to reach the NMSE threshold along the spp ladder [(seconds, nmse), ...]:
    log NMSE interpolated linearly in log time between the points around its first
    crossing. Returns (seconds, how) with how "interpolated", "at most" (met at the first
    point already: its time bounds it) or "not reached" (seconds None)."""
    for index, (seconds, error) in enumerate(points):
        if error <= threshold:
            if index == 0:
                return seconds, "at most"
            before_s, before_e = points[index - 1]
            fraction = math.log(threshold / before_e) / math.log(error / before_e)
            return before_s * (seconds / before_s) ** fraction, "interpolated"
    return None, "not reached"


def nmse_at(points, seconds, labels):
    """A method's NMSE at a given time, from its ladder [(seconds, nmse), ...] (labels: the
    ladder's spp): log-log interpolation between the points around it, or, outside the
    ladder, NMSE proportional to 1/time from the nearest end. Returns (nmse, how)."""
    if seconds <= points[0][0]:
        return points[0][1] * points[0][0] / seconds, f"extrapolated 1/t below {labels[0]} spp"
    for (s0, e0), (s1, e1), l0, l1 in zip(points, points[1:], labels, labels[1:]):
        if min(s0, s1) <= seconds <= max(s0, s1) and s0 != s1:
            fraction = math.log(seconds / s0) / math.log(s1 / s0)
            return e0 * (e1 / e0) ** fraction, f"interpolated {l0}-{l1} spp"
    return points[-1][1] * points[-1][0] / seconds, f"extrapolated 1/t above {labels[-1]} spp"


def ratio_to(ewa, best):
    """EWA's time to a threshold over the best built-in's, and the bound that makes it
    ("≤", "≥", "~" when either time is only an "at most"); None if either never got there."""
    (ewa_s, ewa_how), (best_s, best_how) = ewa, best
    if ewa_s is None or best_s is None:
        return {"ratio": None, "bound": ""}
    bound = {(True, False): "≤", (False, True): "≥", (True, True): "~"}.get(
        (ewa_how == "at most", best_how == "at most"), "")
    return {"ratio": ewa_s / best_s, "bound": bound}


def summarise_test2(results, methods, spps):
    """Time to each threshold, the best built-in's, each preset's ratio, the plateau."""
    built_in_labels = [method.label for method in methods if not method.is_ewa]
    summary = {"time_to": {}, "best_built_in": {}, "ratio_to_best": {}, "plateau": {}}
    for threshold in THRESHOLDS:
        key = f"{threshold:.0e}"
        reached = {method.label: time_to(ladder(results, method.label, spps), threshold)
                   for method in methods}
        for label, (seconds, how) in reached.items():
            summary["time_to"].setdefault(label, {})[key] = {"seconds": seconds, "how": how}
        best_label = min((label for label in built_in_labels if reached[label][0] is not None),
                         key=lambda label: reached[label][0], default=None)
        best = reached[best_label] if best_label else (None, "not reached")
        summary["best_built_in"][key] = {"method": best_label, "seconds": best[0], "how": best[1]}
        for method in methods:
            if method.is_ewa:
                summary["ratio_to_best"].setdefault(method.label, {})[key] = ratio_to(
                    reached[method.label], best)
    plateau_spps = [spp for spp in PLATEAU_SPP if spp in spps] or [max(spps)]
    for method in methods:
        if method.is_ewa:
            for spp in plateau_spps:
                summary["plateau"].setdefault(method.label, {})[spp] = (
                    result_of(results, method.label, spp)["nmse"]
                    / result_of(results, SVM_LINEAR.label, spp)["nmse"])
    return summary


def summarise_lit(results, methods, spps, denoise_settings):
    """Each method's time at each spp over SVM Linear's, and each built-in's NMSE at the
    time each preset takes at each spp."""
    ratios = {method.label: {spp: {
        DENOISE_KEY[d]: result_of(results, method.label, spp, d)["seconds"]
        / result_of(results, SVM_LINEAR.label, spp, d)["seconds"] for d in denoise_settings}
        for spp in spps} for method in methods}
    equal_time = {}
    for method in (m for m in methods if m.is_ewa):
        for spp in spps:
            for d in denoise_settings:
                mine = result_of(results, method.label, spp, d)
                entry = {"seconds": mine["seconds"], "nmse": mine["nmse"], "built_ins": {}}
                for built_in in USER_BUILT_INS:
                    value, how = nmse_at(ladder(results, built_in.label, spps, d),
                                         mine["seconds"], spps)
                    entry["built_ins"][built_in.label] = {"nmse": value, "how": how}
                equal_time.setdefault(method.label, {}).setdefault(spp, {})[DENOISE_KEY[d]] = entry
    return {"time_ratio_to_svm_linear": ratios, "nmse_at_equal_time": equal_time}


#: Test 6's comparisons at equal time, each on its clock (a result's key): the render call's
#: wall seconds, and its CPU seconds (this process's threads), which other work sharing the
#: cores inflates least.
EQUAL_TIME_CLOCKS = {"equal_time": "seconds", "equal_cpu_time": "cpu_seconds"}


def summarise_denoised(results, blender, converted, spps, denoise_settings, regions):
    """Test 6: the converted scene's NMSE over Blender's, per region, spp and denoiser
    setting, at equal samples and at equal time on each of ``EQUAL_TIME_CLOCKS`` (Blender's
    NMSE at the converted render's time, from Blender's ladder: ``nmse_at``); None where a
    region has no pixels. Returns {"equal_samples": {region: {spp: {denoise: ratio}}},
    kind: {region: {spp: {denoise: {"ratio", "blender_nmse", "how"}}}} for each clock}."""
    summary = {"equal_samples": {}, **{kind: {} for kind in EQUAL_TIME_CLOCKS}}
    for region in regions:
        for denoise in denoise_settings:
            theirs = [error for _, error in ladder(results, blender, spps, denoise, region)]
            empty = None in theirs
            for spp, their_error in zip(spps, theirs):
                mine = result_of(results, converted, spp, denoise)
                summary["equal_samples"].setdefault(region, {}).setdefault(spp, {})[denoise] = (
                    None if empty else mine["nmse"][region] / their_error)
                for kind, clock in EQUAL_TIME_CLOCKS.items():
                    entry = {"ratio": None, "blender_nmse": None, "how": "no pixels"}
                    if not empty:
                        value, how = nmse_at(ladder(results, blender, spps, denoise, region,
                                                    clock), mine[clock], spps)
                        entry = {"ratio": mine["nmse"][region] / value, "blender_nmse": value,
                                 "how": how}
                    summary[kind].setdefault(region, {}).setdefault(spp, {})[denoise] = entry
    return summary
