# SPDX-License-Identifier: GPL-3.0-or-later
"""The benchmark's scenes and textures: render-job geometry and, for the same scene,
the analytic footprints of ``core.synthetic`` that the exact reference integrates; and
the same scenes built in this Blender as a user builds them, for ``bench renders``.

The plane scenes are those of tests/blender/scenes.py (BENCHMARK.md's grazing plane,
a rotated tilted plane) plus a magnified close-up of the same plane; the tunnel is
``synthetic.tunnel_view``'s. The three photographs (scikit-image's brick, grass and
gravel, sRGB-decoded to linear) are packed into one RGB texture: every filter here is
linear and per channel with a footprint that depends on geometry only, so one render
filters all three exactly as three renders would. ``bench renders`` reads each texture
from a PNG file of its own, as a user's material does, with each ``UserMethod``.

What ``bench renders`` builds here needs nothing but NumPy and bpy: a bpy 5.2 process
whose environment holds nothing else builds its scenes (``texture_cache_job.py``).
"""

import math
import os
import tempfile
import time
from typing import NamedTuple

import numpy as np

from ..core import synthetic
from ..core.synthetic import interior  # noqa: F401  (scenes.interior for the measures)
from .errors import ConversionFailed
from .progress import progress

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
    "sphere": {"camera": {"location": [0.0, -3.2, 0.0], "rotation_deg": [90.0, 0.0, 0.0]},
               "about": "a unit sphere filling most of the frame, its UVs tiled 4 x 2 (square "
                        "texels): near-isotropic in the middle, grazing at the rim"},
    "plane45": {"camera": {"location": [0.0, -4.5, 4.5], "rotation_deg": [45.0, 0.0, 0.0]},
                "about": "the plane seen at 45 degrees, filling the frame (anisotropy 1 to 2.5)"},
}
#: The sphere's UV tiling: around (u) and from pole to pole (v), square texels.
SPHERE = {"radius": 1.0, "uv_tiles": (4.0, 2.0)}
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


def float_zone_plate(size=512):
    """Tests 1, 3, 4 and the dolly's zone plate, float texels 0.5 + 0.5 cos(pi r^2 / size):
    its local frequency rises from 0 at the centre to the Nyquist limit (half a cycle per
    texel) at the edges' middles. Not ``png_zone_plate``: docs/benchmarks.md's numbers
    were measured with this one, the ``bench renders`` pages' with that."""
    centres = np.arange(size) + 0.5 - size / 2.0
    r2 = centres[None, :] ** 2 + centres[:, None] ** 2
    return (0.5 + 0.5 * np.cos(math.pi * r2 / size)).astype(np.float32)


def _photo(name):
    from skimage import data

    encoded = getattr(data, name)().astype(np.float32) / 255.0
    return np.where(encoded <= 0.04045, encoded / 12.92, ((encoded + 0.055) / 1.055) ** 2.4)


def texture_pixels(name):
    """One texture's linear values, H x W float32 (512 x 512)."""
    return float_zone_plate() if name == "zone plate" else _photo(name).astype(np.float32)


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


# -- bench renders: the scenes built in this Blender, as a user builds them ---------------

#: ``bench renders``' references and textures, kept between runs (delete the folder after
#: changing how they are made).
CACHE = os.path.join(tempfile.gettempdir(), "bench_user_render")
#: The scenes ``bench renders`` measures (test 5 lights the grazing plane).
USER_SCENES = ("grazing", "tilted", "tunnel", "sphere", "plane45")
#: Test 2's textures, each a PNG file: scikit-image's brick, a zone plate.
USER_TEXTURES = ("brick", "zoneplate")
#: Test 5's materials: name -> what the Principled BSDF reads from textures.
LIT_MATERIALS = {
    "pbr": "brick base colour, gravel roughness, a metallic mask and the brick's normal map "
           "(Normal Map node)",
    "bump": "brick base colour, gravel roughness and the brick as a Bump height",
}
#: The Bump node's distance: the brick's 0..1 heights span this much, in scene units
#: (a tile is 2.5 units wide).
BUMP_DISTANCE = 0.02
#: BENCHMARK's bands below the horizon, nearest the horizon first.
BAND_NAMES = ("near-horizon", "middle", "near")


class UserMethod(NamedTuple):
    """How a ``bench renders`` scene reads its textures: Blender's Image Texture node, or
    the node converted to EWA (``apply_method``)."""
    label: str
    interpolation: str = "Linear"
    osl: bool = False
    preset: str | None = None  # the EWA preset ("default": the add-on's); None: Blender's node
    #: measured in a process of this other bpy (``--bpy52``), its time carried over as its
    #: ratio to SVM Linear's measured in that process
    other_bpy: str | None = None
    #: ((field, value), ...): the preset's fields changed in the scene's settings after
    #: converting, as a user sets them in the sidebar
    settings: tuple = ()

    @property
    def is_ewa(self):
        return self.preset is not None


USER_BUILT_INS = (UserMethod("SVM Closest", "Closest"), UserMethod("SVM Linear", "Linear"),
                  UserMethod("SVM Cubic", "Cubic"), UserMethod("OSL Linear", "Linear", osl=True))
#: The references' method (point-sampled) and the built-in the ratios are taken to.
USER_REFERENCE, SVM_LINEAR = USER_BUILT_INS[0], USER_BUILT_INS[1]
#: Blender 5.2's texture cache with auto-generated mipmaps (.tx), the Image Texture node
#: Linear: mip level from ray differentials. Test 2 only.
TEXTURE_CACHE = UserMethod("5.2 texture cache", "Linear", other_bpy="5.2")


def user_methods(presets, texture_cache=False):
    """The methods of a ``bench renders`` run, in the order of its tables: the built-ins
    (with 5.2's texture cache when a bpy 5.2 measures it), then the presets."""
    return (list(USER_BUILT_INS) + ([TEXTURE_CACHE] if texture_cache else [])
            + [UserMethod(f"EWA {preset}", preset=preset) for preset in presets])


def plane_bands(mask, res):
    """BENCHMARK's bands below the horizon (rows 4-20, 20-60, beyond 60 at 256², scaled to
    ``res``) of the covered pixels ``mask``: the horizon is each column's first covered row."""
    rows = np.arange(mask.shape[0])[:, None]
    first = np.where(mask.any(axis=0), mask.argmax(axis=0), mask.shape[0])[None, :]
    below = np.where(mask, rows - first, -1) * (256.0 / res)
    return {BAND_NAMES[0]: mask & (below >= 4) & (below < 20),
            BAND_NAMES[1]: mask & (below >= 20) & (below < 60),
            BAND_NAMES[2]: mask & (below >= 60)}


def png_zone_plate(size=512):
    """``bench renders``' zone plate, 16-bit PNG texels cos(k r^2) in [0.1, 0.9]: its local
    frequency k r / pi reaches half a cycle per texel at the corners, so the texture itself
    holds every frequency up to Nyquist unaliased. Not ``float_zone_plate``: the
    ``bench renders`` pages (docs/user-renders*.md) were measured with this one,
    docs/benchmarks.md's tests 1, 3 and 4 with that."""
    offsets = np.arange(size) - (size - 1) / 2
    r2 = offsets[None, :] ** 2 + offsets[:, None] ** 2
    k = math.pi / (math.sqrt(2.0) * size)
    values = 0.5 + 0.4 * np.cos(k * r2)
    return np.round(values * 65535).astype(np.uint16)


def write_png(path, pixels):
    """Write an 8- or 16-bit PNG atomically (a concurrent run never reads half a file)."""
    import OpenImageIO as oiio
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    depth = oiio.UINT16 if pixels.dtype == np.uint16 else oiio.UINT8
    partial = f"{path}.partial.png"
    output = oiio.ImageOutput.create(partial)
    output.open(partial, oiio.ImageSpec(pixels.shape[1], pixels.shape[0], channels, depth))
    output.write_image(np.ascontiguousarray(pixels))
    output.close()
    os.replace(partial, path)


def normal_map(height, strength=4.0):
    """A tangent-space normal map of a height field (0..255), periodic like the tiled
    texture; rows run down the image while V runs up, hence the sign of the V slope."""
    h = height.astype(np.float64) / 255.0
    slope_u = (np.roll(h, -1, axis=1) - np.roll(h, 1, axis=1)) / 2.0
    slope_v = -(np.roll(h, -1, axis=0) - np.roll(h, 1, axis=0)) / 2.0
    normal = np.stack([-strength * slope_u, -strength * slope_v, np.ones_like(h)], axis=-1)
    normal /= np.linalg.norm(normal, axis=-1, keepdims=True)
    return np.round((normal * 0.5 + 0.5) * 255).astype(np.uint8)


def metal_mask(image, share=0.3):
    """A metallic map as asset libraries ship them: 1 where metal, 0 elsewhere (the
    brightest ``share`` of ``image``), so metallic flips between two lobes per texel."""
    return np.where(image >= np.quantile(image, 1.0 - share), 255, 0).astype(np.uint8)


def make_textures(extra=None):
    """``bench renders``' texture files and ``extra`` ones ({name: make}), written once
    into the cache: name -> path."""
    import skimage.data
    os.makedirs(CACHE, exist_ok=True)
    brick = skimage.data.brick()
    sources = {"brick": lambda: brick, "zoneplate": png_zone_plate,
               "gravel": skimage.data.gravel, "brick_normal": lambda: normal_map(brick),
               "metal": lambda: metal_mask(skimage.data.grass()), **(extra or {})}
    paths = {}
    for name, make in sources.items():
        paths[name] = os.path.join(CACHE, f"{name}.png")
        if not os.path.exists(paths[name]):
            write_png(paths[name], make())
    return paths


def new_scene(res, spp, seed):
    """An empty Cycles CPU scene with the settings every render here shares; the pixel
    filter is left at Cycles' default (Blackman-Harris 1.5), as a user leaves it."""
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = spp
    scene.cycles.seed = seed
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.render.resolution_x = scene.render.resolution_y = res
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    return scene


def add_camera(scene, camera):
    """The camera of ``SCENES`` ({location, rotation_deg}) as the scene's."""
    import bpy
    obj = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(obj)
    scene.camera = obj
    obj.location = camera["location"]
    obj.rotation_euler = [math.radians(angle) for angle in camera["rotation_deg"]]


def add_geometry(scene, scene_name):
    """The scene's camera and its mesh, the render jobs' own (``render_job``): BENCHMARK's
    20 x 20 plane with its UVs tiled 8 times, the tunnel, or the sphere."""
    from . import render_job

    add_camera(scene, SCENES[scene_name]["camera"])
    if scene_name == "tunnel":
        return render_job.tunnel()
    if scene_name == "sphere":
        return render_job.sphere(SPHERE)
    return render_job.plane(PLANE)


def new_material(obj):
    import bpy
    material = bpy.data.materials.new("material")
    if material.node_tree is None:  # Blender 4.x; 5.0 creates the tree already
        material.use_nodes = True
    material.node_tree.nodes.clear()
    obj.data.materials.append(material)
    return material.node_tree


def image_node(tree, path, interpolation, non_color=False):
    import bpy
    node = tree.nodes.new("ShaderNodeTexImage")
    node.image = bpy.data.images.load(path)
    if non_color:
        node.image.colorspace_settings.name = "Non-Color"
    node.interpolation = interpolation
    return node


def emission_material(obj, texture, interpolation):
    """Image Texture -> Emission: the texture's own values reach the pixels."""
    tree = new_material(obj)
    image = image_node(tree, texture, interpolation)
    emission = tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(image.outputs["Color"], emission.inputs["Color"])
    tree.links.new(emission.outputs["Emission"], output.inputs["Surface"])


def lit_material(obj, textures, interpolation, material="pbr", height_interpolation=None):
    """A Principled BSDF reading ``LIT_MATERIALS[material]``: base colour sRGB, the data
    textures Non-Color, every texture read with ``interpolation`` but a Bump height, read
    with ``height_interpolation`` when given."""
    tree = new_material(obj)
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    base = image_node(tree, textures["brick"], interpolation)
    roughness = image_node(tree, textures["gravel"], interpolation, non_color=True)
    tree.links.new(base.outputs["Color"], bsdf.inputs["Base Color"])
    tree.links.new(roughness.outputs["Color"], bsdf.inputs["Roughness"])
    if material == "pbr":
        metallic = image_node(tree, textures["metal"], interpolation, non_color=True)
        tree.links.new(metallic.outputs["Color"], bsdf.inputs["Metallic"])
        normals = image_node(tree, textures["brick_normal"], interpolation, non_color=True)
        normal_map_node = tree.nodes.new("ShaderNodeNormalMap")
        tree.links.new(normals.outputs["Color"], normal_map_node.inputs["Color"])
        tree.links.new(normal_map_node.outputs["Normal"], bsdf.inputs["Normal"])
    elif material == "bump":
        height = image_node(tree, textures["brick"], height_interpolation or interpolation,
                            non_color=True)
        bump = tree.nodes.new("ShaderNodeBump")
        bump.inputs["Distance"].default_value = BUMP_DISTANCE
        tree.links.new(height.outputs["Color"], bump.inputs["Height"])
        tree.links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
    else:
        raise ValueError(f"unknown lit material {material!r}")
    tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])


def add_lights(scene):
    """A sun (strength 3, 0.5 degree wide) and a grey world."""
    import bpy
    world = bpy.data.worlds.new("world")
    scene.world = world
    if world.node_tree is None:
        world.use_nodes = True
    background = world.node_tree.nodes["Background"]
    background.inputs["Color"].default_value = (0.3, 0.3, 0.3, 1.0)
    background.inputs["Strength"].default_value = 1.0
    light = bpy.data.lights.new("sun", "SUN")
    light.energy = 3.0
    light.angle = math.radians(0.5)
    sun = bpy.data.objects.new("sun", light)
    scene.collection.objects.link(sun)
    sun.rotation_euler = [math.radians(angle) for angle in (50.0, 0.0, 30.0)]


def apply_method(scene, method):
    """Pick the shading system, or convert and bake through the public API as a user
    would (the add-on then switches OSL on by itself); returns the seconds converting
    and baking took (None for Blender's node)."""
    scene.cycles.shading_system = method.osl
    if not method.is_ewa:
        return None
    from .. import api

    def say(message):
        progress(f"  add-on: {message}")

    start = time.perf_counter()
    try:
        converted = api.convert_scene(scene, preset=None if method.preset == "default"
                                      else method.preset, report=say)
        if not converted:
            raise ConversionFailed("convert_scene converted no node")
        for name, value in method.settings:
            setattr(scene.ewa_texture_filter, name, value)
        api.bake_scene(scene, report=say)
    except api.EWAError as error:
        raise ConversionFailed(str(error)) from None
    return time.perf_counter() - start


def build_test2(scene_name, texture, method, res, spp, seed):
    """Test 2's scene: the texture file on an emission shader, no bounces, transparent film
    (its alpha says which pixels the geometry covers). Returns (scene, convert seconds)."""
    scene = new_scene(res, spp, seed)
    scene.render.film_transparent = True
    scene.cycles.max_bounces = 0
    emission_material(add_geometry(scene, scene_name), texture, method.interpolation)
    return scene, apply_method(scene, method)


def build_lit(textures, method, res, spp, seed, adaptive, material="pbr", reference=False):
    """Test 5's scene with ``material``; the denoiser is chosen here and switched on per
    render. The ``reference`` point-samples every texture (SVM Closest) but a Bump height,
    which it reads Linear as the tested materials do: the Bump differentiates its height,
    and a Closest height has no slope between texels."""
    scene = new_scene(res, spp, seed)
    scene.cycles.use_adaptive_sampling = adaptive  # Cycles' default threshold, min samples
    scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.cycles.denoising_use_gpu = False
    scene.cycles.max_bounces = 4
    add_lights(scene)
    lit_material(add_geometry(scene, "grazing"), textures, method.interpolation, material,
                 height_interpolation="Linear" if reference else None)
    return scene, apply_method(scene, method)
