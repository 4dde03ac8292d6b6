# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark's scenes and textures: render-job geometry and, for the same scene,
the analytic footprints of ``core.synthetic`` that the exact reference integrates.

The plane scenes are those of tests/blender/scenes.py (BENCHMARK.md's grazing plane,
a rotated tilted plane) plus a magnified close-up of the same plane; the tunnel is
``synthetic.tunnel_view``'s. The three photographs (scikit-image's brick, grass and
gravel, sRGB-decoded to linear) are packed into one RGB texture: every filter here is
linear and per channel with a footprint that depends on geometry only, so one render
filters all three exactly as three renders would.
"""

import math
import os

import numpy as np

from ..core import synthetic
from ..core.synthetic import interior  # noqa: F401  (scenes.interior for the measures)

#: Textures' level-0 size (all 512 x 512).
TEXTURE_SIZE = (512, 512)
PLANE = {"size": 20.0, "uv_tiles": 8.0}
#: name: camera (Blender location and XYZ Euler degrees) and what the scene shows.
SCENES = {
    "grazing": {"camera": {"location": [0.0, -10.5, 1.2], "rotation_deg": [84.0, 0.0, 0.0]},
                "about": "BENCHMARK.md's plane seen at a grazing angle (anisotropy 16 and more)"},
    "tilted": {"camera": {"location": [2.0, -9.0, 2.0], "rotation_deg": [76.0, 8.0, 14.0]},
               "about": "the plane from a rotated, rolled camera (skewed footprints)"},
    "tunnel": {"camera": {"location": [0.0, 0.5, 0.0], "rotation_deg": [90.0, 0.0, 0.0]},
               "about": "inside a 256-facet tunnel (anisotropy in every direction)"},
    "closeup": {"camera": {"location": [0.3, -0.6, 0.45], "rotation_deg": [35.0, 0.0, 10.0]},
                "about": "the plane close to the camera: magnified, 0.2-0.7 texels per pixel"},
}
#: Texture sets rendered together (one render each): name -> the textures, one per channel.
TEXTURE_SETS = {"photos": ("brick", "grass", "gravel"), "zoneplate": ("zone plate",)}
TEXTURES = tuple(name for names in TEXTURE_SETS.values() for name in names)
#: The grazing plane's camera dollies forward this far over the animation (scene units).
DOLLY_DISTANCE = 1.2

#: Shader stress scenes (tests/test_shader.py's STRESS): render-job changes to the
#: base job below; each must give finite values inside the texture's range.
STRESS_BASE = {"camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
               "plane": {"size": 4, "uv_tiles": 4}}
STRESS = {
    "uv scale 1e-6": {"plane": {"size": 4, "uv_tiles": 1e-6}},
    "uv scale 1e6": {"plane": {"size": 4, "uv_tiles": 1e6}},
    "uv scale 1e9": {"plane": {"size": 4, "uv_tiles": 1e9}},  # texel indices beyond int range
    "uv offset 1e7": {"plane": {"size": 4, "uv_tiles": 4, "uv_offset": 1e7}},
    "plane at 89.9 degrees": {"camera": {"location": [0, -2.0, 0.004],
                                         "rotation_deg": [89.9, 0, 0]}},
    "mirrored uvs": {"plane": {"size": 4, "uv_tiles": -4}},
    "zero-area uv faces": {"plane": {"size": 4, "uv_tiles": 0.0, "uv_offset": 0.3}},
    "orthographic camera": {"camera": {"location": [0, -2.2, 2], "rotation_deg": [50, 0, 20],
                                       "type": "ORTHO", "ortho_scale": 4}},
    "bake pass": {"bake": {"size": 48}, "plane": {"size": 2, "uv_tiles": 2}},
}


def view(scene, res, camera_location=None):
    """Analytic footprints (``synthetic.PlaneView``) of ``scene`` at ``res`` x ``res``;
    ``camera_location`` moves the camera (the dolly)."""
    camera = SCENES[scene]["camera"]
    if scene == "tunnel":
        return synthetic.tunnel_view((res, res), TEXTURE_SIZE)
    pitch, roll, yaw = camera["rotation_deg"]
    return synthetic.plane_view((res, res), TEXTURE_SIZE,
                                camera=camera_location or camera["location"],
                                pitch_deg=pitch, yaw_deg=yaw, roll_deg=roll)


def geometry(scene):
    """The render job's camera and geometry keys for ``scene``."""
    camera = SCENES[scene]["camera"]
    if scene == "tunnel":
        return {"camera": camera, "tunnel": {}}
    return {"camera": camera, "plane": PLANE}


def dolly_path(frames):
    """Camera locations of the grazing plane's dolly: straight ahead, evenly spaced."""
    x, y, z = SCENES["grazing"]["camera"]["location"]
    return [[x, y + DOLLY_DISTANCE * k / max(frames - 1, 1), z] for k in range(frames)]


def bands(plane_view, res):
    """BENCHMARK.md's bands (at 256^2: 4-20, 20-60 and over 60 pixels beyond the
    horizon line), scaled to ``res``, plus "all" (everything 4 pixels beyond it);
    edges and the horizon line are left out of every band."""
    scale = res / 256.0
    edges = (4, 4 + round(16 * scale), 4 + round(56 * scale))
    masks = synthetic.bands(plane_view, edges)
    inner = synthetic.interior(plane_view.covered)
    masks = {name: mask & inner for name, mask in masks.items()}
    masks["all"] = inner & (plane_view.rows_below_horizon >= edges[0])
    return masks


def zone_plate(size=512):
    """A zone plate, 0.5 + 0.5 cos(pi r^2 / size): its local frequency rises from 0 at
    the centre to the Nyquist limit (half a cycle per texel) at the edges' middles."""
    centres = np.arange(size) + 0.5 - size / 2.0
    r2 = centres[None, :] ** 2 + centres[:, None] ** 2
    return (0.5 + 0.5 * np.cos(math.pi * r2 / size)).astype(np.float32)


def _photo(name):
    from skimage import data

    encoded = getattr(data, name)().astype(np.float32) / 255.0
    return np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4)


def texture_pixels(name):
    """One texture's linear values, H x W float32 (512 x 512)."""
    return zone_plate() if name == "zone plate" else _photo(name).astype(np.float32)


def texture_stack():
    """Every texture as one H x W x C array, channels in ``TEXTURES`` order (what the
    exact reference integrates in one pass)."""
    return np.dstack([texture_pixels(name) for name in TEXTURES]).astype(np.float64)


def texture_set_pixels(set_name):
    """The set's textures as one H x W x channels float32 array."""
    return np.dstack([texture_pixels(name) for name in TEXTURE_SETS[set_name]])


def write_exr(path, pixels):
    """A linear float EXR of H x W x C ``pixels``, written atomically."""
    import OpenImageIO as oiio

    pixels = np.ascontiguousarray(pixels.reshape(pixels.shape[0], pixels.shape[1], -1),
                                  dtype=np.float32)
    spec = oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2], oiio.FLOAT)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), pixels)
    temporary = path + ".tmp.exr"
    if not buf.write(temporary):
        raise OSError(f"{path}: cannot write ({buf.geterror()})")
    os.replace(temporary, path)
