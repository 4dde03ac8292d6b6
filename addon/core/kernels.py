# SPDX-License-Identifier: GPL-3.0-or-later
"""Filter kernels of the pixel model, defined on normalised footprint coordinates.

A kernel is a function of the screen-space offset ``q`` (pixels) from the pixel
centre. It is written on normalised coordinates ``x = q / radius_px`` so that its
support fits the square [-1, 1]^2 that a weight map covers (docs/math.md, eq. 6).
Its *symmetry* decides which weight-map layouts can represent it exactly:

- ``RADIAL``: depends on |x| only -> 2D, quarter and 1D maps.
- ``BIAXIAL``: even in x and in y separately -> 2D and quarter maps.
- ``GENERAL``: anything else -> 2D map only.
"""

import enum
import json
import math
from dataclasses import dataclass, field

import numpy as np

from . import constants


#: ``Kernel.second_moment_px2`` per kernel (its ``describe()``: name, size, parameters).
_SECOND_MOMENTS = {}


class Symmetry(enum.Enum):
    RADIAL = "radial"
    BIAXIAL = "biaxial"
    GENERAL = "general"

    def allows(self, layout):
        """True when a weight map of ``layout`` represents this symmetry exactly."""
        allowed = {
            Symmetry.RADIAL: {"2d", "quarter", "1d"},
            Symmetry.BIAXIAL: {"2d", "quarter"},
            Symmetry.GENERAL: {"2d"},
        }
        return layout in allowed[self]


@dataclass(frozen=True)
class Kernel:
    """A pixel-model kernel: its profile on normalised coordinates and its size.

    ``radius_px`` is the half-width of the support square in screen pixels;
    ``reach`` is the radius of the disc (in normalised units) that holds the
    support: 1 for radial kernels, sqrt(2) for kernels on the whole square.
    """

    name: str
    symmetry: Symmetry
    radius_px: float
    reach: float
    params: dict = field(default_factory=dict)
    _profile: object = field(default=None, repr=False, compare=False)

    def evaluate(self, x, y):
        """Weight at normalised coordinates (x, y); zero outside the support."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        return self._profile(x, y)

    def evaluate_r2(self, r2):
        """Weight of a radial kernel at squared normalised radius ``r2``."""
        if self.symmetry is not Symmetry.RADIAL:
            raise ValueError(f"kernel {self.name!r} is {self.symmetry.value}, not radial")
        r2 = np.asarray(r2, dtype=np.float64)
        return self._profile(np.sqrt(np.maximum(r2, 0.0)), np.zeros_like(r2))

    def second_moment_px2(self):
        """Per-axis variance of the normalised kernel, in pixels^2 (mean of both axes).

        The mip level's box reconstruction adds variance; docs/math.md ("Variance
        compensation") subtracts it from the footprint using this number. Integrated once
        per kernel and parameters (a 801² grid: 40 ms, asked for by every probe pattern).
        """
        key = json.dumps(self.describe(), sort_keys=True)
        if key not in _SECOND_MOMENTS:
            _SECOND_MOMENTS[key] = self._integrated_second_moment()
        return _SECOND_MOMENTS[key]

    def _integrated_second_moment(self):
        n = 801
        x = np.linspace(-1.0, 1.0, n)
        gx, gy = np.meshgrid(x, x, indexing="xy")
        w = self.evaluate(gx, gy)
        total = w.sum()
        if total == 0.0:
            raise ValueError(f"kernel {self.name!r} integrates to zero")
        var = 0.5 * ((w * gx * gx).sum() + (w * gy * gy).sum()) / total
        return float(var) * self.radius_px**2

    def describe(self):
        """Name and parameters as JSON-friendly metadata."""
        return {"kernel": self.name, "symmetry": self.symmetry.value,
                "radius_px": self.radius_px, **self.params}


def _radial(fn):
    def profile(x, y):
        r2 = x * x + y * y
        return np.where(r2 <= 1.0, fn(r2), 0.0)
    return profile


def _square(fn_1d):
    def profile(x, y):
        inside = (np.abs(x) <= 1.0) & (np.abs(y) <= 1.0)
        return np.where(inside, fn_1d(np.abs(x)) * fn_1d(np.abs(y)), 0.0)
    return profile


def gaussian(sigma_px=constants.DEFAULT_SIGMA_PX, cutoff=constants.DEFAULT_CUTOFF_SIGMAS):
    """The Gaussian pixel model: exp(-|q|^2 / (2 sigma^2)), cut off at ``cutoff`` sigmas.

    The paper's pixel ("base diameter 1 px, volume 1") is this kernel with its
    base -- the cut-off disc -- of radius 0.5 px, i.e. sigma = 0.5 / cutoff;
    the volume is 1 after normalisation by the sum of weights.
    """
    _positive("sigma_px", sigma_px)
    _positive("cutoff", cutoff)
    c2 = cutoff * cutoff
    return Kernel("gaussian", Symmetry.RADIAL, sigma_px * cutoff, 1.0,
                  {"sigma_px": sigma_px, "cutoff": cutoff},
                  _radial(lambda r2: np.exp(-0.5 * c2 * r2)))


def paper(sigma_px=constants.DEFAULT_SIGMA_PX):
    """The paper's approximation (1 - 1/2 [q])^8, sign corrected, q in sigma units.

    [q] is the Gaussian's quadratic form U'^2/s1^2 + V'^2/s2^2; the weight reaches
    zero at q = 2, so the support radius is sqrt(2) sigma.
    """
    _positive("sigma_px", sigma_px)
    return Kernel("paper", Symmetry.RADIAL, sigma_px * math.sqrt(2.0), 1.0,
                  {"sigma_px": sigma_px},
                  _radial(lambda r2: (1.0 - r2) ** 8))


def box(width_px=1.0):
    """A square pixel of side ``width_px``: constant weight over it."""
    _positive("width_px", width_px)
    return Kernel("box", Symmetry.BIAXIAL, 0.5 * width_px, math.sqrt(2.0),
                  {"width_px": width_px}, _square(lambda a: np.ones_like(a)))


def tent(radius_px=1.0):
    """Separable tent (bilinear pyramid) reaching zero at ``radius_px``."""
    _positive("radius_px", radius_px)
    return Kernel("tent", Symmetry.BIAXIAL, radius_px, math.sqrt(2.0),
                  {"radius_px": radius_px}, _square(lambda a: 1.0 - a))


def blackman_harris(width_px=1.5):
    """Cycles' Blackman-Harris pixel filter of width ``width_px``: separable, f(x) f(y),
    each axis the window over [-width_px, width_px] (Cycles samples the two axes
    independently, intern/cycles/kernel/camera/camera.h)."""
    _positive("width_px", width_px)
    a0, a1, a2, a3 = (constants.BH_A0, constants.BH_A1, constants.BH_A2, constants.BH_A3)

    def window(a):
        p = math.pi * (a + 1.0)
        return a0 - a1 * np.cos(p) + a2 * np.cos(2.0 * p) - a3 * np.cos(3.0 * p)

    return Kernel("blackman_harris", Symmetry.BIAXIAL, width_px, math.sqrt(2.0),
                  {"width_px": width_px}, _square(window))


def mitchell(b=1.0 / 3.0, c=1.0 / 3.0, radius_px=2.0):
    """Separable Mitchell-Netravali cubic (B, C) on [-radius_px, radius_px]."""
    _positive("radius_px", radius_px)

    def cubic(a):
        t = 2.0 * a  # the cubic is defined on [0, 2]
        near = ((12 - 9 * b - 6 * c) * t**3 + (-18 + 12 * b + 6 * c) * t**2 + (6 - 2 * b)) / 6
        far = ((-b - 6 * c) * t**3 + (6 * b + 30 * c) * t**2 + (-12 * b - 48 * c) * t
               + (8 * b + 24 * c)) / 6
        return np.where(t < 1.0, near, far)

    return Kernel("mitchell", Symmetry.BIAXIAL, radius_px, math.sqrt(2.0),
                  {"b": b, "c": c, "radius_px": radius_px}, _square(cubic))


def lanczos(lobes=2):
    """Separable Lanczos window sinc(x) sinc(x / lobes), radius ``lobes`` pixels."""
    if not (isinstance(lobes, int) and lobes >= 1):
        raise ValueError(f"lanczos lobes must be a positive integer, got {lobes!r}")

    def window(a):
        t = a * lobes
        return np.sinc(t) * np.sinc(t / lobes)

    return Kernel("lanczos", Symmetry.BIAXIAL, float(lobes), math.sqrt(2.0),
                  {"lobes": lobes}, _square(window))


def elliptical_gaussian(sigma_x_px=0.6, sigma_y_px=0.4, angle_deg=30.0, cutoff=3.0):
    """A Gaussian pixel that is itself elliptical and rotated (e.g. anamorphic).

    Biaxial when the angle is a multiple of 90 degrees, general otherwise; it is
    the kernel that needs a full 2D map.
    """
    _positive("sigma_x_px", sigma_x_px)
    _positive("sigma_y_px", sigma_y_px)
    _positive("cutoff", cutoff)
    radius = cutoff * max(sigma_x_px, sigma_y_px)
    cos_a, sin_a = math.cos(math.radians(angle_deg)), math.sin(math.radians(angle_deg))
    sx, sy = sigma_x_px / radius, sigma_y_px / radius
    symmetry = Symmetry.BIAXIAL if math.isclose(math.sin(2 * math.radians(angle_deg)), 0.0,
                                                abs_tol=1e-12) else Symmetry.GENERAL

    def profile(x, y):
        xr = cos_a * x + sin_a * y
        yr = -sin_a * x + cos_a * y
        q = (xr / sx) ** 2 + (yr / sy) ** 2
        return np.where((q <= cutoff * cutoff) & (x * x + y * y <= 1.0), np.exp(-0.5 * q), 0.0)

    return Kernel("elliptical_gaussian", symmetry, radius, 1.0,
                  {"sigma_x_px": sigma_x_px, "sigma_y_px": sigma_y_px,
                   "angle_deg": angle_deg, "cutoff": cutoff}, profile)


KERNELS = {
    "gaussian": gaussian,
    "paper": paper,
    "box": box,
    "tent": tent,
    "blackman_harris": blackman_harris,
    "mitchell": mitchell,
    "lanczos": lanczos,
    "elliptical_gaussian": elliptical_gaussian,
}


def make(name, **params):
    """Build a kernel by name; unknown names and parameters are clear errors."""
    try:
        factory = KERNELS[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; choose one of {', '.join(KERNELS)}") from None
    try:
        return factory(**params)
    except TypeError as error:
        raise ValueError(f"bad parameters for kernel {name!r}: {error}") from None


def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be a positive finite number, got {value!r}")
