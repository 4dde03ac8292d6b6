# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark scenes: camera and geometry for render jobs, and the same scene's
analytic footprints and bands from ``core.synthetic``."""

import math
import os

import numpy as np
import OpenImageIO as oiio
from skimage import data

from ewa_texture_filter.core import constants, kernels, synthetic
from ewa_texture_filter.core.synthetic import interior  # noqa: F401  (for the tests and scripts)

SCENES = {
    "grazing": {"location": [0.0, -10.5, 1.2], "rotation_deg": [84.0, 0.0, 0.0]},
    "tilted": {"location": [2.0, -9.0, 2.0], "rotation_deg": [76.0, 8.0, 14.0]},
    "tunnel": {"location": [0.0, 0.5, 0.0], "rotation_deg": [90.0, 0.0, 0.0]},
    "udim": {"location": [0.5, -4.5, 1.5], "rotation_deg": [72.0, 0.0, 10.0]},  # a 4 x 4 plane
}
PLANE = {"size": 20.0, "uv_tiles": 8.0}
#: EWA shader inputs of each setting (Production is the shader's defaults).
SETTINGS = {
    "Production": {},
    "Fast": {"min_minor_sigma": constants.FAST_MIN_MINOR_SIGMA_TEXELS,
             "cutoff": constants.FAST_CUTOFF_SIGMAS,
             "radius": constants.DEFAULT_SIGMA_PX * constants.FAST_CUTOFF_SIGMAS,
             "kernel_sigma": math.sqrt(kernels.gaussian(
                 cutoff=constants.FAST_CUTOFF_SIGMAS).second_moment_px2())},
}


def scene_view(scene, res, texture_size):
    """The analytic footprints of a scene and its bands, and the render-job geometry."""
    camera = SCENES[scene]
    if scene == "tunnel":
        view = synthetic.tunnel_view((res, res), texture_size)
        return view, synthetic.bands(view), {"camera": camera, "tunnel": {}}
    pitch, roll, yaw = camera["rotation_deg"]
    view = synthetic.plane_view((res, res), texture_size, camera=camera["location"],
                                pitch_deg=pitch, yaw_deg=yaw, roll_deg=roll)
    return view, synthetic.bands(view), {"camera": camera, "plane": PLANE}


def uv_view(scene, res, tiles, size):
    """A scene's camera over a ``size`` x ``size`` plane whose UVs span ``tiles`` UDIM
    tiles each way: footprints in UV units (t0 = (u, 1 - v), J per pixel), and the
    render-job geometry."""
    camera = SCENES[scene]
    pitch, roll, yaw = camera["rotation_deg"]
    view = synthetic.plane_view((res, res), (1, 1), camera=camera["location"], pitch_deg=pitch,
                                yaw_deg=yaw, roll_deg=roll, plane_half=size / 2.0, tiles=tiles)
    return view, {"camera": camera, "plane": {"size": size, "uv_tiles": tiles}}


TEXTURES = {"brick": data.brick, "grass": data.grass}


def _linear(encoded):
    encoded = encoded.astype(np.float32) / 255.0
    return np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4)


def _write_float(path, pixels):
    pixels = pixels if pixels.ndim == 3 else pixels[:, :, None]
    buf = oiio.ImageBuf(oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], oiio.FLOAT))
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(pixels, dtype=np.float32))
    assert buf.write(path), buf.geterror()
    return path


def udim_exrs(folder):
    """A UDIM set as linear float EXRs ``udim.<tile>.exr``: tiles of different sizes and
    channel counts, 1012 left out (what the image lacks renders magenta)."""
    tiles = {1001: data.brick(), 1002: data.astronaut()[::2, ::2][:192], 1011: data.grass()[:128, :320]}
    return {number: _write_float(os.path.join(folder, f"udim.{number}.exr"), _linear(pixels))
            for number, pixels in tiles.items()}


def linear_exr(folder, name):
    """The texture as a linear float EXR (the Image node and the atlas read the same values)."""
    encoded = TEXTURES[name]().astype(np.float32) / 255.0
    linear = np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4)
    path = os.path.join(folder, f"{name}.exr")
    buf = oiio.ImageBuf(oiio.ImageSpec(linear.shape[1], linear.shape[0], 1, oiio.FLOAT))
    buf.set_pixels(oiio.ROI(), linear[:, :, None].astype(np.float32))
    buf.write(path)
    return path
