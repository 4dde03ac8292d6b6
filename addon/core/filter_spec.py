# SPDX-License-Identifier: GPL-3.0-or-later
"""One filter, resolved once: a preset's settings, the scene's pixel filter and its
sample count become the kernel, the shader's inputs, the weight map to bake and the
NumPy reference's settings.

Everything downstream (the bake, the render handler, the benchmarks, the tests) asks a
``FilterSpec`` rather than rebuilding the kernel from the settings dict.

The kernel follows the render (docs/math.md, section 4): with ``kernel_source =
"pixel_filter"`` it is the scene's own pixel filter (Cycles' Blackman-Harris, Gaussian or
box of the scene's width), so that one sample through the pixel centre already returns
the pixel's integral; ``"gaussian"`` is the Gaussian pixel model of the 2017 paper
(sigma and cut-off from the settings). At N samples per pixel every sample's kernel is
that kernel scaled by ``sample_scale(N)``: the samples integrate the pixel filter
themselves, and a whole-pixel kernel per sample would blur twice ("Samples").
"""

import functools
import math
from dataclasses import dataclass, replace

from . import constants, footprint, kernels, preset_schema

#: Cycles' pixel filters by Blender's names (``scene.cycles.pixel_filter_type``).
PIXEL_FILTERS = ("BLACKMAN_HARRIS", "GAUSSIAN", "BOX")
#: Codes of the shader's kernel input for the analytic kernels.
KERNEL_CODES = {"gaussian": constants.KERNEL_GAUSSIAN, "box": constants.KERNEL_BOX,
                "blackman_harris": constants.KERNEL_BLACKMAN_HARRIS}


@dataclass(frozen=True)
class PixelFilter:
    """The render's pixel filter: Blender's type name and width in pixels."""

    type: str = "BLACKMAN_HARRIS"
    width: float = 1.5

    def __post_init__(self):
        if self.type not in PIXEL_FILTERS:
            raise preset_schema.PresetError(f"pixel filter {self.type!r} is not one of "
                                            f"{', '.join(PIXEL_FILTERS)}")
        if not (math.isfinite(self.width) and self.width > 0):
            raise preset_schema.PresetError(f"pixel filter width must be positive, "
                                            f"got {self.width!r}")

    def kernel(self, cutoff):
        """The filter as a kernel; Cycles' Gaussian of width w has sigma w / 4."""
        if self.type == "GAUSSIAN":
            return kernels.gaussian(sigma_px=self.width / 4.0, cutoff=cutoff)
        if self.type == "BOX":
            return kernels.box(width_px=self.width)
        return kernels.blackman_harris(width_px=self.width)


#: Cycles' default: Blackman-Harris, 1.5 px.
DEFAULT_PIXEL_FILTER = PixelFilter()


def sample_scale(samples, override=0.0):
    """Each sample's kernel relative to the pixel's at ``samples`` per pixel.

    1 at one sample (Cycles puts it on the pixel centre, so the whole kernel is the
    pixel's integral), then max(SAMPLE_SCALE_MIN, samples ** -SAMPLE_SCALE_EXPONENT):
    the spacing of N stratified samples (pbrt-v4's rule). ``override`` > 0 wins.
    """
    if override > 0.0:
        return float(override)
    if not (isinstance(samples, int) and samples >= 1):
        raise ValueError(f"samples must be a positive integer, got {samples!r}")
    return max(constants.SAMPLE_SCALE_MIN, samples ** -constants.SAMPLE_SCALE_EXPONENT)


@dataclass(frozen=True)
class FilterSpec:
    """A resolved filter. ``kernel`` is the pixel's kernel (one sample per pixel),
    ``sample_kernel`` what one of ``samples`` samples integrates."""

    settings: dict
    pixel_filter: PixelFilter
    samples: int
    kernel: kernels.Kernel
    scale: float
    weight_source: str

    @property
    def sample_kernel(self):
        return replace(self.kernel, radius_px=self.kernel.radius_px * self.scale)

    @property
    def kernel_code(self):
        if self.weight_source == "map":  # the map holds the shape; the code only its reach
            return constants.KERNEL_GAUSSIAN if self.kernel.reach == 1.0 else constants.KERNEL_BOX
        return KERNEL_CODES[self.kernel.name]

    def weight_map_spec(self):
        """What to bake for the weight map (``cache.ensure_weight_map``), or None."""
        if self.weight_source != "map":
            return None
        layout = self.settings["map_layout"]
        if not self.kernel.symmetry.allows(layout):
            layout = "quarter"  # a square-symmetric pixel filter: the paper's quarter map
        return {"kernel": self.kernel.name, "params": dict(self.kernel.params),
                "layout": layout, "size": self.settings["map_size"],
                "indexing": self.settings["map_indexing"] if layout == "1d" else None}

    def shader_inputs(self):
        """Script-node input name -> value (the bake adds the atlas, its size, wrap,
        alpha and the weight-map file)."""
        settings = self.settings
        spec = self.weight_map_spec()
        layout = constants.LAYOUT_1D_R2 if spec is None else constants.LAYOUT_CODES[
            (spec["layout"], spec["indexing"])]
        return {
            "kernel": self.kernel_code,
            "radius": self.kernel.radius_px,
            "cutoff": settings["cutoff"],
            "kernel_sigma": _kernel_sigma(self.kernel.name,
                                          tuple(sorted(self.kernel.params.items()))),
            "kernel_scale": self.scale,
            "max_anisotropy": settings["max_anisotropy"],
            "min_minor_sigma": settings["min_minor_sigma"],
            "texel_budget": settings["texel_budget"],
            "max_subsamples": settings["max_subsamples"],
            "fold": preset_schema.FOLD_CODES[settings["fold"]],
            "weight_source": constants.SOURCE_CODES[self.weight_source],
            "weight_layout": layout,
            "weight_map_size": settings["map_size"] if spec else constants.DEFAULT_TABLE_SIZE,
        }

    def filter_settings(self):
        """The settings as ``footprint.FilterSettings`` for the NumPy reference filter, with
        what the shader makes of one of many samples (its quality, budget and point samples)."""
        settings = self.settings
        many = self.scale < 1.0
        quality = settings["min_minor_sigma"]
        return footprint.FilterSettings(
            max_anisotropy=settings["max_anisotropy"],
            min_minor_sigma_texels=(max(constants.MIN_SAMPLE_QUALITY, quality * self.scale)
                                    if many else quality),
            texel_budget=sample_budget(settings["texel_budget"], self.scale),
            max_subsamples=settings["max_subsamples"],
            fold=preset_schema.FOLD_CODES[settings["fold"]],
            point_below=0.5 * quality if many else 0.0)


def sample_budget(texel_budget, scale):
    """Texels one sample may weight: the whole budget at one sample per pixel, its share
    of the kernel's area (scale squared) for one of many, at least MIN_SAMPLE_TEXEL_BUDGET
    (the shader computes the same)."""
    if scale >= 1.0:
        return texel_budget
    return max(constants.MIN_SAMPLE_TEXEL_BUDGET, int(texel_budget * scale * scale))


@functools.lru_cache(maxsize=64)
def _kernel_sigma(name, params):
    return math.sqrt(kernels.make(name, **dict(params)).second_moment_px2())


def resolve(settings, pixel_filter=DEFAULT_PIXEL_FILTER, samples=1):
    """The FilterSpec of preset ``settings`` for a render with ``pixel_filter`` at
    ``samples`` per pixel; PresetError for settings that cannot be used."""
    settings = preset_schema.validate(settings)
    source = settings["weight_source"]
    if settings["kernel_source"] == "gaussian":
        kernel = preset_schema.map_kernel(settings) if source == "map" else kernels.gaussian(
            sigma_px=settings["sigma"], cutoff=settings["cutoff"])
    else:
        kernel = pixel_filter.kernel(settings["cutoff"])
    if source == "table" and (kernel.name != "gaussian"
                              or kernel.params["cutoff"] != constants.DEFAULT_CUTOFF_SIGMAS):
        source = "analytic"  # the compiled table is the 3-sigma Gaussian's; others: closed forms
    return FilterSpec(settings=settings, pixel_filter=pixel_filter, samples=samples,
                      kernel=kernel, scale=sample_scale(samples, settings["sample_scale"]),
                      weight_source=source)
