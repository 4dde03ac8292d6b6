# SPDX-License-Identifier: GPL-3.0-or-later
"""Time to quality as a user renders: BENCHMARK.md tests 2 and 5 in one process.

Test 2: three scenes (grazing plane, tilted plane, tunnel) with two textures (scikit-image's
brick, a zone plate), an emission shader, Cycles CPU with its default pixel filter
(Blackman-Harris 1.5) and jittered samples. Methods: the Image Texture node (Closest, Linear,
Cubic with SVM; Linear with OSL shading; Linear with Blender 5.2's texture cache and
auto-generated .tx mipmaps, rendered by a bpy 5.2 process, ``--bpy52``, beside SVM Linear
there, its time carried over as its ratio to that SVM Linear) and the material converted
through the public API (``api.convert_scene`` with a preset, ``api.bake_scene``, a plain
render). For each sample count: NMSE over the covered pixels against a point-sampled (SVM
Closest) reference of another seed, and the wall time of ``bpy.ops.render.render`` alone
(median of the repeats, after a warm-up render that compiles the shaders; a converted
scene's at the timed sample count, since the add-on builds its material for it). Then the
time each method needs to reach NMSE 1e-3 and 1e-4 and, for each preset, the ratio to the
best built-in, and the plateau check: the preset's NMSE over SVM Linear's at 64 and 256
spp (target <= 1.2).

Test 5: the grazing plane lit by a sun and a grey world, a Principled BSDF reading its
inputs from textures (``LIT_MATERIALS``: "pbr" with base colour, roughness, metallic and a
normal map, "bump" with a Bump height), 4 bounces, adaptive sampling on, denoiser off and
on (OpenImageDenoise, CPU). Render time and NMSE per method, the time relative to SVM
Linear's, each band's mean over the reference's (issue 16: the bias shading non-linear in
its inputs leaves), and each built-in's NMSE at the time the preset takes (interpolated in
log-log, or extrapolated with NMSE proportional to 1/time).

    python -m ewa_texture_filter bench renders --quick          # well under 3 minutes
    python -m ewa_texture_filter bench renders --json out.json  # the whole run
    python -m ewa_texture_filter bench renders --res 96 --spp 1,4,16,64 --ref-spp 1024 \\
        --scenes grazing --textures brick --repeats 1 --no-lit
    python -m ewa_texture_filter bench renders --from-json out.json --markdown doc/user.md

``--from-json`` re-prints the tables of an earlier ``--json`` without rendering, so the
document (``--markdown``: the tables, plots of NMSE against time from ``--plots`` and the
acceptance checks against BENCHMARK's targets) can be remade from the numbers alone.

Tables go to stdout, progress to stderr. References and textures are cached under
``$TMPDIR/bench_user_render``; delete it after changing how they are made.
"""

import argparse
import io
import json
import math
import os
import shlex
import statistics
import sys
import tempfile
import time
from typing import NamedTuple

import numpy as np

CACHE = os.path.join(tempfile.gettempdir(), "bench_user_render")
TEST_SEED, REFERENCE_SEED = 0, 12345
THRESHOLDS = (1e-3, 1e-4)
PLATEAU_SPP, PLATEAU_TARGET = (64, 256), 1.2
#: the grazing brick plane at 1 spp; the lit scene's render time over SVM Linear's at 64 spp
ONE_SPP_TARGET, LIT_SPP, LIT_TIME_TARGET = 5e-5, 64, 1.25
#: issue 16: the lit scene's band means within this of the reference's, at these spp
BIAS_TARGET, BIAS_SPP = 0.005, (64, 256)
PIXEL_FILTER = "Blackman-Harris 1.5"
#: how tables and the JSON name the denoiser setting
DENOISE_KEY = {False: "off", True: "on"}
#: how the JSON names the denoiser keys of the results, back to the tables' booleans
DENOISE_JSON = {f"denoiser {text}": denoise for denoise, text in DENOISE_KEY.items()}
#: alpha above which a reference pixel counts as covered by the geometry
COVERED_ALPHA = 0.999
#: one colour per method in every plot: the presets strong, the built-ins muted
COLOURS = {"SVM Closest": "#a3a3a3", "SVM Linear": "#8c9fb8", "SVM Cubic": "#b9ad85",
           "OSL Linear": "#c29a9a", "5.2 texture cache": "#7fa87f",
           "EWA Production": "#1346d1", "EWA Fast": "#e0157f",
           "EWA default": "#6a1b9a", "EWA Paper": "#00897b", "EWA Reference": "#e65100"}
#: presets COLOURS does not name take these, in the order --presets gave them
SPARE_COLOURS = ("#2e7d32", "#c62828", "#283593", "#f9a825")

#: scene name -> (geometry, camera location, camera rotation XYZ in degrees)
SCENES = {
    "grazing": ("plane", (0.0, -10.5, 1.2), (84.0, 0.0, 0.0)),
    "tilted": ("plane", (2.0, -9.0, 2.0), (76.0, 8.0, 14.0)),
    "tunnel": ("tunnel", (0.0, 0.5, 0.0), (90.0, 0.0, 0.0)),
}
TEXTURES = ("brick", "zoneplate")

#: Test 5's materials: name -> what the Principled BSDF reads from textures.
LIT_MATERIALS = {
    "pbr": "brick base colour, gravel roughness, a metallic mask and the brick's normal map "
           "(Normal Map node)",
    "bump": "brick base colour, gravel roughness and the brick as a Bump height",
}

DEFAULTS = {"res": 128, "spp": "1,4,16,64,256", "ref_spp": 4096, "repeats": 3,
            "scenes": "grazing,tilted,tunnel", "textures": "brick,zoneplate",
            "lit_spp": "1,16,64,256", "lit_materials": ",".join(LIT_MATERIALS)}
QUICK = {"res": 48, "spp": "1,4,16", "ref_spp": 256, "repeats": 1,
         "scenes": "grazing", "textures": "brick", "lit_spp": "1,16", "lit_materials": "pbr"}

_START = time.perf_counter()


class Method(NamedTuple):
    """One way of filtering: Blender's Image Texture node, or the node converted to EWA."""
    label: str
    interpolation: str = "Linear"
    osl: bool = False
    preset: str | None = None  # the EWA preset ("default": the add-on's); None: Blender's node
    #: measured in a process of this other bpy (``--bpy52``), its time carried over as its
    #: ratio to SVM Linear's measured in that process
    other_bpy: str | None = None

    @property
    def is_ewa(self):
        return self.preset is not None


BUILT_INS = (Method("SVM Closest", "Closest"), Method("SVM Linear", "Linear"),
             Method("SVM Cubic", "Cubic"), Method("OSL Linear", "Linear", osl=True))
REFERENCE_METHOD, SVM_LINEAR, OSL_NODE = BUILT_INS[0], BUILT_INS[1], BUILT_INS[3]
#: Blender 5.2's texture cache with auto-generated mipmaps (.tx), the Image Texture node
#: Linear: mip level from ray differentials. Test 2 only.
TEXTURE_CACHE = Method("5.2 texture cache", "Linear", other_bpy="5.2")


def methods_of(presets, texture_cache=False):
    """The methods of a run, in the order of its tables: the built-ins (with 5.2's texture
    cache when a bpy 5.2 measures it), then the presets."""
    return (list(BUILT_INS) + ([TEXTURE_CACHE] if texture_cache else [])
            + [Method(f"EWA {preset}", preset=preset) for preset in presets])


class ConversionFailed(Exception):
    """The add-on could not convert or bake a scene: the benchmark stops with the reason."""


def progress(message):
    print(f"[{time.perf_counter() - _START:7.1f} s] {message}", file=sys.stderr, flush=True)


# --- textures ----------------------------------------------------------------------------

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


def zone_plate(size=512):
    """cos(k r^2) in [0.1, 0.9]; its local frequency k r / pi reaches half a cycle per texel
    at the corners, so the texture itself holds every frequency up to Nyquist unaliased."""
    offsets = np.arange(size) - (size - 1) / 2
    r2 = offsets[None, :] ** 2 + offsets[:, None] ** 2
    k = math.pi / (math.sqrt(2.0) * size)
    values = 0.5 + 0.4 * np.cos(k * r2)
    return np.round(values * 65535).astype(np.uint16)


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


def make_textures():
    """The texture files, written once into the cache: name -> path."""
    import skimage.data
    os.makedirs(CACHE, exist_ok=True)
    brick = skimage.data.brick()
    sources = {"brick": lambda: brick, "zoneplate": zone_plate,
               "gravel": skimage.data.gravel, "brick_normal": lambda: normal_map(brick),
               "metal": lambda: metal_mask(skimage.data.grass())}
    paths = {}
    for name, make in sources.items():
        paths[name] = os.path.join(CACHE, f"{name}.png")
        if not os.path.exists(paths[name]):
            write_png(paths[name], make())
    return paths


# --- scenes ------------------------------------------------------------------------------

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


def add_camera(scene, location, rotation_deg):
    import bpy
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.location = location
    camera.rotation_euler = [math.radians(angle) for angle in rotation_deg]


def add_plane():
    """BENCHMARK's 20 x 20 plane with its UVs tiled 8 times."""
    import bpy
    bpy.ops.mesh.primitive_plane_add(size=20)
    plane = bpy.context.active_object
    for loop in plane.data.uv_layers.active.data:
        loop.uv = (loop.uv[0] * 8, loop.uv[1] * 8)
    return plane


def add_geometry(scene, scene_name):
    geometry, location, rotation = SCENES[scene_name]
    add_camera(scene, location, rotation)
    if geometry == "plane":
        return add_plane()
    from ewa_texture_filter.bench.render_job import tunnel  # the benchmark's own tunnel

    return tunnel()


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


#: The Bump node's distance: the brick's 0..1 heights span this much, in scene units
#: (a tile is 2.5 units wide).
BUMP_DISTANCE = 0.02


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
    would (the add-on then switches OSL on by itself)."""
    scene.cycles.shading_system = method.osl
    if not method.is_ewa:
        return None
    from ewa_texture_filter import api

    def say(message):
        progress(f"  add-on: {message}")

    start = time.perf_counter()
    try:
        converted = api.convert_scene(scene, preset=None if method.preset == "default"
                                      else method.preset, report=say)
        if not converted:
            raise ConversionFailed("convert_scene converted no node")
        api.bake_scene(scene, report=say)
    except api.EWAError as error:
        raise ConversionFailed(str(error)) from None
    return time.perf_counter() - start


def build_test2(scene_name, texture, method, res, spp, seed):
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


def check_conversion(args, textures, methods):
    """Convert and bake a tiny version of every scene material with each preset first, so
    an add-on that cannot convert stops the run in seconds rather than after the
    references; the bakes it makes are cached for the real runs."""
    for method in (m for m in methods if m.is_ewa):
        progress(f"checking that {method.label} converts and bakes")
        if not args.lit_only:
            for texture_name in args.textures:
                build_test2("grazing", textures[texture_name], method, 8, 1, TEST_SEED)
        if not args.no_lit:
            for material in args.lit_materials:
                build_lit(textures, method, 8, 1, TEST_SEED, adaptive=True, material=material)


# --- rendering and measuring -------------------------------------------------------------

def render(scene, path):
    """Render and save the frame; returns (wall, CPU) seconds of the render call alone
    (CPU time, summed over this process's threads, is less disturbed by other processes)."""
    import bpy
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    bpy.data.images["Render Result"].save_render(filepath=path, scene=scene)
    return wall, cpu


def load(path):
    import OpenImageIO as oiio
    return oiio.ImageBuf(path).get_pixels(oiio.FLOAT).astype(np.float64)


def warm_up(scene, path, denoise, same_samples=False):
    """One render of the same scene before the timed ones: it compiles the shaders and
    loads the images (and the denoiser) that every later render reuses. At 1 spp, cheap,
    unless ``same_samples``: the add-on builds a material for the sample count it
    renders at (the node path's probes at 1 spp, the node's read beyond), so a converted
    scene warms up at its own count, or its first timed render would rebuild it."""
    samples, denoising = scene.cycles.samples, scene.cycles.use_denoising
    scene.cycles.samples, scene.cycles.use_denoising = (samples if same_samples else 1), denoise
    render(scene, path)
    scene.cycles.samples, scene.cycles.use_denoising = samples, denoising


def timed(scene, path, repeats, reference, mask, bands=None):
    """NMSE and timings of `repeats` renders (the same seed renders the same image), and
    with ``bands`` ({name: mask}) each band's mean over the reference's, less 1."""
    times = [render(scene, path) for _ in range(repeats)]
    walls = [wall for wall, _ in times]
    image = load(path)
    result = {"nmse": nmse(reference, image, mask), "seconds": statistics.median(walls),
              "wall": walls, "cpu": [cpu for _, cpu in times]}
    if bands:
        result["bias"] = {name: float(image[..., :3][band].mean()
                                      / reference[..., :3][band].mean() - 1.0)
                          for name, band in bands.items()}
    return result


PLANE_BAND_NAMES = ("near-horizon", "middle", "near")


def plane_bands(mask, res):
    """BENCHMARK's bands below the horizon (rows 4-20, 20-60, beyond 60 at 256², scaled to
    ``res``) of the covered pixels ``mask``: the horizon is each column's first covered row."""
    rows = np.arange(mask.shape[0])[:, None]
    first = np.where(mask.any(axis=0), mask.argmax(axis=0), mask.shape[0])[None, :]
    below = np.where(mask, rows - first, -1) * (256.0 / res)
    return {PLANE_BAND_NAMES[0]: mask & (below >= 4) & (below < 20),
            PLANE_BAND_NAMES[1]: mask & (below >= 20) & (below < 60),
            PLANE_BAND_NAMES[2]: mask & (below >= 60)}


def nmse(reference, image, mask):
    """Sum of squared RGB differences over the sum of the squared reference, covered pixels."""
    ref, img = reference[..., :3][mask], image[..., :3][mask]
    return float(np.sum((img - ref) ** 2) / np.sum(ref ** 2))


def cached_render(name, build):
    """A reference render from the cache, rendered (and cached) if missing."""
    path = os.path.join(CACHE, f"{name}.exr")
    if not os.path.exists(path):
        progress(f"reference {name}")
        partial = os.path.join(CACHE, f"{name}.partial.exr")
        render(build(), partial)
        os.replace(partial, path)
    return load(path)


def test2_reference(scene_name, texture_name, textures, res, spp):
    """Point-sampled (SVM Closest) at many samples, another seed than the test renders."""
    return cached_render(
        f"ref_{scene_name}_{texture_name}_{res}_{spp}",
        lambda: build_test2(scene_name, textures[texture_name], REFERENCE_METHOD, res, spp,
                            REFERENCE_SEED)[0])


# --- analysis ----------------------------------------------------------------------------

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


def seconds_text(reached):
    if reached["seconds"] is None:
        return reached["how"]
    return f"{'≤' if reached['how'] == 'at most' else ''}{reached['seconds']:.3f}"


def ratio_text(ratio, reached):
    if ratio["ratio"] is None:
        return "—" if reached["seconds"] is None else "no built-in does"
    return f"{ratio['bound']}{ratio['ratio']:.2f}×"


def table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


# --- running -----------------------------------------------------------------------------

def run_case(methods, spps, repeats, build, reference, mask, workdir, tag, warm_denoise=False,
             denoise_settings=(False,), bands=None):
    """Every method at every spp: build the scene as a user would (the spp set before
    converting), warm up, time the renders.
    Returns {label: {"spp": {spp: {denoise: result}}, "convert_seconds": {spp: s}}}."""
    results = {}
    for method in (m for m in methods if m.other_bpy is None):
        entry = results.setdefault(method.label, {"spp": {}, "convert_seconds": {}})
        for spp in spps:
            progress(f"{tag}: {method.label}, {spp} spp")
            scene, convert_seconds = build(method, spp)
            if convert_seconds is not None:
                entry["convert_seconds"][spp] = convert_seconds
            path = os.path.join(workdir, "frame.exr")
            warm_up(scene, path, warm_denoise, same_samples=method.is_ewa)
            by_denoise = entry["spp"].setdefault(spp, {})
            for denoise in denoise_settings:
                scene.cycles.use_denoising = denoise
                by_denoise[denoise] = timed(scene, path, repeats, reference, mask, bands)
    return results


def result_of(results, label, spp, denoise=False):
    return results[label]["spp"][spp][denoise]


def ladder(results, label, spps, denoise=False):
    """The method's (seconds, nmse) points along the spp ladder."""
    return [(result_of(results, label, spp, denoise)["seconds"],
             result_of(results, label, spp, denoise)["nmse"]) for spp in spps]


# --- test 2 ------------------------------------------------------------------------------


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


def print_test2(out, name, title, results, summary, methods, spps):
    print(f"\n### {title}\n", file=out)
    header = ["method"] + [f"{spp} spp {what}" for spp in spps for what in ("NMSE", "s")]
    rows = [[method.label] + [text for spp in spps for text in (
        f"{result_of(results, method.label, spp)['nmse']:.2e}",
        f"{result_of(results, method.label, spp)['seconds']:.3f}")] for method in methods]
    print(table(header, rows), file=out)
    print(f"\nTime to quality, {name} (≤: met at {spps[0]} spp already, whose time bounds it)\n",
          file=out)
    header = ["method"] + [text for threshold in THRESHOLDS for text in (
        f"s to NMSE {threshold:.0e}", "× best built-in")]
    rows = []
    for method in methods:
        row = [method.label]
        for threshold in THRESHOLDS:
            key = f"{threshold:.0e}"
            reached = summary["time_to"][method.label][key]
            row += [seconds_text(reached), ratio_text(summary["ratio_to_best"][method.label][key],
                                                      reached) if method.is_ewa else ""]
        rows.append(row)
    best_row = ["best built-in"]
    for threshold in THRESHOLDS:
        best = summary["best_built_in"][f"{threshold:.0e}"]
        best_row += [f"{seconds_text(best)} ({best['method']})" if best["method"]
                     else "not reached", ""]
    rows.append(best_row)
    print(table(header, rows), file=out)
    parts = []
    for label, by_spp in summary["plateau"].items():
        for spp, ratio in by_spp.items():
            verdict = "ok" if ratio <= PLATEAU_TARGET else "FAIL"
            parts.append(f"{label} at {spp} spp {ratio:.2f} {verdict}")
    if parts:
        print("\nPlateau (preset NMSE / SVM Linear NMSE at equal spp, target ≤ "
              f"{PLATEAU_TARGET}): " + "; ".join(parts), file=out)


def test2_title(args, scene_name, texture_name, covered_pixels):
    return (f"Test 2, {scene_name}, {texture_name}: {args.res}², {PIXEL_FILTER}, NMSE vs "
            f"{args.ref_spp}-spp SVM Closest ({covered_pixels} covered pixels), render s "
            f"(median of {args.repeats})")


def print_test2_case(out, args, key, case, methods):
    """The tables of one scene and texture (key "scene/texture") of the report."""
    scene_name, texture_name = key.split("/")
    print_test2(out, f"{scene_name}, {texture_name}",
                test2_title(args, scene_name, texture_name, case["covered_pixels"]),
                case["results"], case["summary"], methods, args.spp)


def run_test2(args, textures, methods, workdir, out):
    """Test 2 for every scene and texture asked for: one table each, as it is measured."""
    report = {}
    for scene_name in args.scenes:
        for texture_name in args.textures:
            tag = f"test 2 {scene_name}/{texture_name}"
            reference = test2_reference(scene_name, texture_name, textures, args.res, args.ref_spp)
            mask = reference[..., 3] > COVERED_ALPHA

            def build(method, spp, scene_name=scene_name, texture_name=texture_name):
                return build_test2(scene_name, textures[texture_name], method, args.res, spp,
                                   TEST_SEED)

            results = run_case(methods, args.spp, args.repeats, build, reference, mask,
                               workdir, tag)
            if TEXTURE_CACHE in methods:
                results[TEXTURE_CACHE.label] = texture_cache_results(
                    args, scene_name, texture_name, textures, results, tag)
            key = f"{scene_name}/{texture_name}"
            case = {"covered_pixels": int(mask.sum()), "results": results,
                    "summary": summarise_test2(results, methods, args.spp)}
            print_test2_case(out, args, key, case, methods)
            out.flush()
            report[key] = jsonable(case)
    return report


def texture_cache_results(args, scene_name, texture_name, textures, results, tag):
    """5.2's texture cache on one test-2 case, rendered by a bpy 5.2 process (``--bpy52``)
    beside SVM Linear there: its NMSE as measured, its seconds as its ratio to that SVM
    Linear times SVM Linear's seconds here (so one machine's clock and one Blender's
    overheads set every time of the table)."""
    import subprocess
    progress(f"{tag}: {TEXTURE_CACHE.label} (bpy 5.2 process)")
    reference = os.path.join(
        CACHE, f"ref_{scene_name}_{texture_name}_{args.res}_{args.ref_spp}.exr")
    job = {"scene": scene_name, "texture": textures[texture_name], "res": args.res,
           "spp": args.spp, "repeats": args.repeats, "reference": reference}
    done = subprocess.run([args.bpy52, os.path.abspath(__file__), "--texture-cache-job",
                           json.dumps(job)], stdout=subprocess.PIPE, text=True)
    if done.returncode != 0:
        raise ConversionFailed(f"the bpy 5.2 process ({args.bpy52}) failed: exit {done.returncode}")
    measured = json.loads(done.stdout.strip().splitlines()[-1])
    entry = {"spp": {}, "convert_seconds": {}, "bpy": measured["bpy"]}
    for spp in args.spp:
        there = measured["spp"][str(spp)]
        here = result_of(results, SVM_LINEAR.label, spp)["seconds"]
        ratio = there["cache"]["seconds"] / there["svm_linear"]["seconds"]
        entry["spp"][spp] = {False: {"nmse": there["cache"]["nmse"], "seconds": ratio * here,
                                     "ratio_to_svm_linear": ratio,
                                     "measured_there": there}}
    return entry


def texture_cache_job(job):
    """In a bpy 5.2 process: SVM Linear without the cache, then the cache with .tx files
    generated (by the warm-up render, as Blender makes them on a user's first render),
    at every spp. Prints one JSON line."""
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    if bpy.app.version < (5, 2, 0):
        raise SystemExit(f"--texture-cache-job needs bpy 5.2, this is {bpy.app.version_string}")
    try:  # the tunnel is the benchmark's own: the source checkout's package, by its name
        import ewa_texture_filter  # noqa: F401
    except ImportError:
        packages = tempfile.mkdtemp(prefix="ewa-bench-")
        os.symlink(PACKAGE, os.path.join(packages, "ewa_texture_filter"))
        sys.path.insert(0, packages)
    reference = load(job["reference"])
    mask = reference[..., 3] > COVERED_ALPHA
    out = {"bpy": bpy.app.version_string, "spp": {}}
    with tempfile.TemporaryDirectory() as workdir:
        path = os.path.join(workdir, "frame.exr")
        for spp in job["spp"]:
            entry = out["spp"][str(spp)] = {}
            for name, cache in (("svm_linear", False), ("cache", True)):
                progress(f"  bpy {bpy.app.version_string}: {name}, {spp} spp")
                scene = build_test2(job["scene"], job["texture"], SVM_LINEAR, job["res"], spp,
                                    TEST_SEED)[0]
                scene.render.use_texture_cache = cache
                scene.render.use_auto_generate_texture_cache = cache
                warm_up(scene, path, False)
                entry[name] = timed(scene, path, job["repeats"], reference, mask)
    print(json.dumps(out), flush=True)


# --- test 5 ------------------------------------------------------------------------------

def denoiser_available():
    import _cycles
    return bool(getattr(_cycles, "with_openimagedenoise", False))


def run_lit(args, textures, methods, workdir, out, material):
    """Test 5 with ``material``: every method at the lit spp, denoiser off and on, against a
    reference with adaptive sampling and the denoiser off."""
    denoise = denoiser_available()
    if not denoise:
        progress("OpenImageDenoise is not in this build: test 5 runs with the denoiser off only")
    denoise_settings = denoise_settings_of(denoise)
    reference = cached_render(
        f"ref_lit_{material}_{args.res}_{args.ref_spp}",
        lambda: build_lit(textures, REFERENCE_METHOD, args.res, args.ref_spp, REFERENCE_SEED,
                          adaptive=False, material=material, reference=True)[0])
    # the plane covers the same pixels as in test 2's grazing scene, whose film is transparent
    mask = test2_reference("grazing", "brick", textures, args.res,
                           args.ref_spp)[..., 3] > COVERED_ALPHA

    def build(method, spp):
        return build_lit(textures, method, args.res, spp, TEST_SEED, adaptive=True,
                         material=material)

    results = run_case(methods, args.lit_spp, args.repeats, build, reference, mask, workdir,
                       f"test 5 lit {material}", warm_denoise=denoise, denoise_settings=denoise_settings,
                       bands=plane_bands(mask, args.res))
    lit = {"denoiser_available": denoise, "plane_pixels": int(mask.sum()), "results": results,
           "about": LIT_MATERIALS[material],
           **summarise_lit(results, methods, args.lit_spp, denoise_settings)}
    print_lit_case(out, args, material, lit, methods)
    return jsonable(lit)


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
                for built_in in BUILT_INS:
                    value, how = nmse_at(ladder(results, built_in.label, spps, d),
                                         mine["seconds"], spps)
                    entry["built_ins"][built_in.label] = {"nmse": value, "how": how}
                equal_time.setdefault(method.label, {}).setdefault(spp, {})[DENOISE_KEY[d]] = entry
    return {"time_ratio_to_svm_linear": ratios, "nmse_at_equal_time": equal_time}


def lit_title(args, material, plane_pixels):
    return (f"Test 5, lit grazing plane, {material} material: {args.res}², 4 bounces, "
            "adaptive sampling on, NMSE vs "
            f"{args.ref_spp}-spp SVM Closest (a Bump height Linear; adaptive and denoiser "
            f"off), {plane_pixels} plane "
            f"pixels, render s (median of {args.repeats})")


def denoise_settings_of(denoiser_available):
    return (False, True) if denoiser_available else (False,)


def print_lit_case(out, args, material, lit, methods):
    """Test 5's tables for ``material`` from its part of the report."""
    methods = [method for method in methods if method.label in lit["results"]]
    print_lit(out, lit_title(args, material, lit["plane_pixels"]), lit.get("about"),
              lit["results"], lit["time_ratio_to_svm_linear"], lit["nmse_at_equal_time"],
              methods, args.lit_spp, denoise_settings_of(lit["denoiser_available"]))


def print_lit(out, title, about, results, ratios, equal_time, methods, spps, denoise_settings):
    print(f"\n### {title}\n", file=out)
    if about:
        print(f"The Principled BSDF reads {about}.\n", file=out)
    if denoise_settings == (False,):
        print("OpenImageDenoise is not available in this bpy: no denoised columns.\n", file=out)
    suffix = {False: "", True: " OIDN"}
    header = ["method"] + [f"{spp} spp{suffix[d]} {what}" for spp in spps
                           for d in denoise_settings for what in ("s", "NMSE", "× SVM Linear")]
    rows = []
    for method in methods:
        row = [method.label]
        for spp in spps:
            for d in denoise_settings:
                result = result_of(results, method.label, spp, d)
                row += [f"{result['seconds']:.3f}", f"{result['nmse']:.2e}",
                        f"{ratios[method.label][spp][DENOISE_KEY[d]]:.2f}"]
        rows.append(row)
    print(table(header, rows), file=out)
    names = list(result_of(results, methods[0].label, spps[0], False)["bias"])
    print("\nMean of each band below the horizon over the reference's, less 1 (denoiser "
          "off; BENCHMARK's bands; issue 16's target within ±0.5 % at 64 and 256 spp)\n",
          file=out)
    header = ["method"] + [f"{spp} spp {name}" for spp in spps for name in names]
    rows = [[m.label] + [f"{result_of(results, m.label, spp, False)['bias'][name]:+.2%}"
                         for spp in spps for name in names] for m in methods]
    print(table(header, rows), file=out)
    if not equal_time:
        return
    print("\nNMSE at equal time: each built-in's NMSE at the time T the preset takes at each "
          "spp (log-log between its spp points; outside them NMSE ∝ 1/time from the "
          "nearest)\n", file=out)
    rows = []
    for label, by_spp in equal_time.items():
        for spp, by_denoise in by_spp.items():
            for d in denoise_settings:
                entry = by_denoise[DENOISE_KEY[d]]
                rows.append([label, str(spp), DENOISE_KEY[d], f"{entry['seconds']:.3f}",
                             f"{entry['nmse']:.2e}"]
                            + [f"{entry['built_ins'][m.label]['nmse']:.2e} "
                               f"({entry['built_ins'][m.label]['how']})" for m in BUILT_INS])
    print(table(["preset", "spp", "denoiser", "T (s)", "its NMSE"]
                + [f"{m.label} at T" for m in BUILT_INS], rows), file=out)
    out.flush()


# --- the report: tables again, plots, markdown -------------------------------------------

def restored(value):
    """The report as the tables read it: the inverse of `jsonable`, spp keys as numbers and
    denoiser keys as booleans again."""
    if isinstance(value, dict):
        return {DENOISE_JSON.get(key, int(key) if key.isdigit() else key): restored(item)
                for key, item in value.items()}
    return value


def config_of(report):
    """The run's settings (runs before test 5 had materials name none: the ones measured)."""
    return argparse.Namespace(**{"lit_materials": list(report.get("lit", {})),
                                 **report["config"]})


def report_methods(report):
    """The methods a report holds (5.2's texture cache when a bpy 5.2 measured it)."""
    cache = any(TEXTURE_CACHE.label in case["results"] for case in report.get("test2", {}).values())
    return methods_of(config_of(report).presets, texture_cache=cache)


def header_line(report):
    seeds = report.get("seeds")
    seeds_text = (f"seeds: tests {seeds['tests']}, references {seeds['references']}" if seeds
                  else "seeds not recorded")
    return f"bpy {report['bpy']}, {report['cpus']} CPUs; {seeds_text}"


def print_report(out, report):
    """Every table of a run, as the run printed them while it measured."""
    args = config_of(report)
    methods = report_methods(report)
    print(header_line(report), file=out)
    for key, case in report.get("test2", {}).items():
        print_test2_case(out, args, key, case, methods)
    for material, lit in report.get("lit", {}).items():
        print_lit_case(out, args, material, lit, methods)


def colour_of(method, presets):
    """The method's colour, the same in every plot of every run."""
    if method.label in COLOURS:
        return COLOURS[method.label]
    unnamed = [preset for preset in presets if f"EWA {preset}" not in COLOURS]
    return SPARE_COLOURS[unnamed.index(method.preset) % len(SPARE_COLOURS)]


def plot_ladder(axis, points, spps, colour, **style):
    """One method's (seconds, NMSE) points as a line with markers, each labelled with its spp."""
    seconds, errors = zip(*points)
    axis.plot(seconds, errors, color=colour, markersize=4, linewidth=1.3, **style)
    for spp, x, y in zip(spps, seconds, errors):
        axis.annotate(str(spp), (x, y), xytext=(3, 3), textcoords="offset points", fontsize=6,
                      color=colour)


def finish_plot(plt, figure, axis, title, args, path):
    """Log axes (seconds labelled plainly at 1, 2, 5 x 10^n, which stay legible over a
    narrow range too), title and legend, then the PNG, written atomically like the textures."""
    from matplotlib import ticker
    axis.set_xscale("log")
    axis.set_yscale("log")
    axis.xaxis.set_major_locator(ticker.LogLocator(subs=(1.0, 2.0, 5.0)))
    axis.xaxis.set_major_formatter(ticker.FuncFormatter(lambda seconds, _: f"{seconds:g}"))
    axis.xaxis.set_minor_formatter(ticker.NullFormatter())
    axis.set_xlabel(f"render seconds (median of {args.repeats})")
    axis.set_ylabel("NMSE")
    axis.set_title(title, fontsize=9)
    axis.grid(True, which="major", linewidth=0.4, alpha=0.5)
    axis.legend(fontsize=7)
    partial = f"{path}.partial.png"
    figure.savefig(partial, dpi=110, bbox_inches="tight", format="png")
    plt.close(figure)
    os.replace(partial, path)


def plot_test2(plt, path, args, key, case, methods):
    scene_name, texture_name = key.split("/")
    figure, axis = plt.subplots(figsize=(7, 4.5))
    for method in methods:
        plot_ladder(axis, ladder(case["results"], method.label, args.spp), args.spp,
                    colour_of(method, args.presets), marker="o" if method.is_ewa else "s",
                    label=method.label)
    for threshold in THRESHOLDS:
        axis.axhline(threshold, color="black", linestyle="--", linewidth=0.8)
    finish_plot(plt, figure, axis, f"Test 2, {scene_name}, {texture_name}: {args.res}², "
                f"{PIXEL_FILTER}, reference {args.ref_spp} spp", args, path)


def plot_lit(plt, path, args, material, lit, methods):
    """Denoiser off solid, on dashed; the legend names the methods once, by their solid line."""
    figure, axis = plt.subplots(figsize=(7, 4.5))
    settings = denoise_settings_of(lit["denoiser_available"])
    for method in methods:
        for denoise in settings:
            plot_ladder(axis, ladder(lit["results"], method.label, args.lit_spp, denoise),
                        args.lit_spp, colour_of(method, args.presets),
                        marker="o" if method.is_ewa else "s", linestyle="--" if denoise else "-",
                        label="_" if denoise else method.label)
    if True in settings:
        axis.plot([], [], color="black", linestyle="-", label="denoiser off")
        axis.plot([], [], color="black", linestyle="--", label="denoiser on (OIDN)")
    finish_plot(plt, figure, axis, f"Test 5, lit grazing plane, {material}: {args.res}², "
                f"{PIXEL_FILTER}, "
                f"4 bounces, adaptive sampling, reference {args.ref_spp} spp", args, path)


def write_plots(report, directory, prefix="user-render"):
    """One PNG per test-2 scene and texture, one per lit material if test 5 ran:
    {key: path}, "lit/<material>" the lit scenes' keys. ``prefix`` starts the file names
    (the page's name: several pages share one images folder)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    os.makedirs(directory, exist_ok=True)
    args = config_of(report)
    methods = report_methods(report)
    paths = {}
    for key, case in report.get("test2", {}).items():
        paths[key] = os.path.join(directory, f"{prefix}-{key.replace('/', '-')}.png")
        plot_test2(plt, paths[key], args, key, case, methods)
    for material, lit in report.get("lit", {}).items():
        key = f"lit/{material}"
        paths[key] = os.path.join(directory, f"{prefix}-{material}.png")
        plot_lit(plt, paths[key], args, material, lit,
                 [method for method in methods if method.label in lit["results"]])
    progress(f"{len(paths)} plots in {directory}")
    return paths


def cache_text(report):
    """How 5.2's texture cache was measured, if it was."""
    bpys = {case["results"][TEXTURE_CACHE.label]["bpy"] for case in report.get("test2", {}).values()
            if TEXTURE_CACHE.label in case["results"]}
    if not bpys:
        return "Blender 5.2's texture cache: not measured (no bpy 5.2 given). "
    return (f"{TEXTURE_CACHE.label}: the Image Texture node (Linear) with the scene's texture "
            f"cache and auto-generated .tx mipmaps, rendered by a bpy {', '.join(sorted(bpys))} "
            "process beside SVM Linear (cache off) there; its NMSE as measured, its time that "
            "SVM Linear's time here times its ratio to SVM Linear's there. ")


def measured_text(report):
    """How the run measured, from its own settings."""
    args = config_of(report)
    seeds = report.get("seeds")
    machine = report.get("machine")
    if machine:
        load = machine["load_average_start"]
        machine_text = (f"{machine['cpu']}, {machine['cores']} CPUs, {machine['system']}"
                        + (f", load average {load:.2f} at the start" if load is not None else ""))
    else:
        machine_text = f"{report['cpus']} CPUs (the JSON records no more of the machine)"
    argv = report.get("argv")
    lit = (f"test 5 ({', '.join(report['lit'])}) at {', '.join(map(str, args.lit_spp))} spp"
           if report.get("lit") else "test 5 not measured")
    return (
        f"Measured in one Blender (bpy {report['bpy']}) process by "
        f"`python -m ewa_texture_filter bench renders`: Cycles on the CPU, {args.res}² pixels, "
        "Cycles' "
        f"default pixel filter ({PIXEL_FILTER}) and jittered samples; "
        + (f"test 2 at {', '.join(map(str, args.spp))} spp" if "test2" in report
           else "test 2 not measured")
        + f", {lit}. " + cache_text(report)
        + f"The EWA presets ({', '.join(args.presets)}) convert and bake the "
        "material through the add-on's public API (`convert_scene`, `bake_scene`), then a plain "
        f"render. NMSE is over the covered pixels against a {args.ref_spp}-spp point-sampled "
        "(SVM Closest) reference of "
        + (f"seed {seeds['references']} (test renders: seed {seeds['tests']})" if seeds
           else "another seed than the test renders (seeds not recorded)")
        + "; render time is the wall time of `bpy.ops.render.render` alone, the median of "
        f"{args.repeats} timed render{'s' if args.repeats > 1 else ''} after a warm-up render"
        + (" (BENCHMARK asks for at least 3)" if args.repeats < 3 else "")
        + f". Machine: {machine_text}; the whole run took {report['seconds'] / 60:.1f} min. "
        + (f"Command: `{shlex.join(argv)}`." if argv
           else "Command: not recorded (the JSON predates `--json` storing it).")
    )


def verdict(met):
    return "met" if met else "not met"


def checks(title, header, rows):
    """A heading with how many of the measured rows' checks (the last column) are met, and
    the table."""
    verdicts = [row[-1] for row in rows if row[-1] != "not measured"]
    met = sum(text.startswith("met") for text in verdicts)
    return [f"\n### {title}: met in {met} of {len(verdicts)}\n", table(header, rows)]


def plateau_checks(test2, presets):
    rows = []
    for key, case in test2.items():
        for label in presets:
            for spp in PLATEAU_SPP:
                ratio = case["summary"]["plateau"].get(label, {}).get(spp)
                rows.append([key.replace("/", ", "), label, str(spp)] + (
                    ["—", "not measured"] if ratio is None
                    else [f"{ratio:.2f}", verdict(ratio <= PLATEAU_TARGET)]))
    return checks(f"(a) Plateau: preset NMSE over SVM Linear's at equal spp, target ≤ "
                  f"{PLATEAU_TARGET}", ["scene, texture", "preset", "spp", "ratio", "verdict"],
                  rows)


def time_checks(test2, presets, spps):
    """The fastest preset to each threshold against the fastest built-in."""
    rows = []
    for key, case in test2.items():
        summary = case["summary"]
        for threshold in THRESHOLDS:
            name = f"{threshold:.0e}"
            best = summary["best_built_in"][name]
            reached = {label: summary["time_to"][label][name] for label in presets}
            fastest = min((label for label in presets if reached[label]["seconds"] is not None),
                          key=lambda label: reached[label]["seconds"], default=None)
            built_in = f"{seconds_text(best)} ({best['method']})" if best["method"] else "none"
            if fastest is None:
                rows.append([key.replace("/", ", "), name, "none", built_in, "—",
                             f"not met: no preset reaches it by {spps[-1]} spp"
                             + ("" if best["method"] else " (nor does any built-in)")])
                continue
            ratio = summary["ratio_to_best"][fastest][name]
            if ratio["ratio"] is None:
                outcome = f"met: no built-in reaches it by {spps[-1]} spp"
            elif ratio["ratio"] < 1:
                outcome = "met, " + ("under half" if ratio["ratio"] <= 0.5 else "not under half")
            else:
                outcome = "not met"
            rows.append([key.replace("/", ", "), name,
                         f"{seconds_text(reached[fastest])} ({fastest})", built_in,
                         ratio_text(ratio, reached[fastest]), outcome])
    return checks("(b) Time to NMSE, fastest preset against fastest built-in, target below "
                  "(ideally half)", ["scene, texture", "NMSE", "preset s", "built-in s",
                                     "ratio", "verdict"], rows)


def one_spp_checks(test2, presets, spps):
    case = test2.get("grazing/brick")
    title = f"(c) Grazing brick plane at 1 spp, target NMSE ≤ {ONE_SPP_TARGET:.0e}"
    if case is None or 1 not in spps:
        return [f"\n### {title}: not measured (the run has no grazing brick 1-spp render)"]
    rows = []
    for label in presets:
        error = result_of(case["results"], label, 1)["nmse"]
        rows.append([label, f"{error:.2e}", verdict(error <= ONE_SPP_TARGET)])
    return checks(title, ["preset", "1-spp NMSE", "verdict"], rows)


def lit_checks(material, lit, presets, lit_spps):
    """Issue 15's render time and issue 16's bias and NMSE targets for one lit material."""
    name = f"Lit scene, {material}"
    if lit is None:
        return [f"\n### (d)-(f) {name}: not measured"]
    settings = denoise_settings_of(lit["denoiser_available"])
    results = lit["results"]
    lines = []
    rows = []
    if LIT_SPP in lit_spps:
        for label in presets:
            for denoise in settings:
                mine = result_of(results, label, LIT_SPP, denoise)["seconds"]
                svm = result_of(results, SVM_LINEAR.label, LIT_SPP, denoise)["seconds"]
                ratio = lit["time_ratio_to_svm_linear"][label][LIT_SPP][DENOISE_KEY[denoise]]
                rows.append([label, DENOISE_KEY[denoise], f"{mine:.3f}", f"{svm:.3f}",
                             f"{ratio:.2f}×", verdict(ratio <= LIT_TIME_TARGET)])
        lines += checks(f"(d) {name}, {LIT_SPP}-spp render time over SVM Linear's, target ≤ "
                        f"{LIT_TIME_TARGET}", ["preset", "denoiser", "preset s", "SVM Linear s",
                                               "ratio", "verdict"], rows)
    else:
        lines.append(f"\n### (d) {name}, {LIT_SPP}-spp render time: not measured")
    rows = []
    for label in presets:
        for spp in lit_spps:
            for denoise in settings:
                mine = result_of(results, label, spp, denoise)["nmse"]
                svm = result_of(results, SVM_LINEAR.label, spp, denoise)["nmse"]
                entry = lit["nmse_at_equal_time"][label][spp][DENOISE_KEY[denoise]]
                at_t = entry["built_ins"][SVM_LINEAR.label]
                rows.append([label, str(spp), DENOISE_KEY[denoise], f"{mine:.2e}", f"{svm:.2e}",
                             f"{at_t['nmse']:.2e} ({at_t['how']})",
                             verdict(mine <= svm and mine <= at_t["nmse"])])
    lines += checks(f"(e) {name}, NMSE at equal samples and at equal time against SVM "
                    "Linear's, target ≤ both", ["preset", "spp", "denoiser", "preset NMSE",
                                                "SVM Linear, same spp", "SVM Linear at its time",
                                                "verdict"], rows)
    rows = []
    for label in presets:
        for spp in (spp for spp in lit_spps if spp in BIAS_SPP):
            bias = result_of(results, label, spp, False)["bias"]
            worst = max(bias.values(), key=abs)
            rows.append([label, str(spp), " / ".join(f"{value:+.2%}" for value in bias.values()),
                         verdict(abs(worst) <= BIAS_TARGET)])
    lines += checks(f"(f) {name}, every band's mean within ±{BIAS_TARGET:.1%} of the "
                    f"reference's (denoiser off)", ["preset", "spp", "bands (" + " / ".join(
                        PLANE_BAND_NAMES) + ")", "verdict"], rows)
    return lines


def acceptance(report):
    """BENCHMARK's targets for these tests, each met or not, from the report's numbers."""
    args = config_of(report)
    presets = [method.label for method in methods_of(args.presets) if method.is_ewa]
    lines = ["\n## Acceptance\n",
             "Computed from the tables above. A time marked ≤ is the render time of the "
             f"ladder's first rung ({args.spp[0]} spp), which meets the threshold already; "
             "no render takes fewer samples, so the verdicts take it as the time."]
    test2 = report.get("test2")
    if test2:
        lines += plateau_checks(test2, presets)
        lines += time_checks(test2, presets, args.spp)
        lines += one_spp_checks(test2, presets, args.spp)
    else:
        lines.append("\n### (a)-(c) Test 2: not measured")
    for material in args.lit_materials:
        lines += lit_checks(material, report.get("lit", {}).get(material), presets, args.lit_spp)
    return lines


def write_markdown(path, report, plots):
    """The whole document: how it was measured, every table (each test-2 case and the lit
    scene followed by its plot, linked relative to the document), the acceptance checks."""
    args = config_of(report)
    methods = report_methods(report)
    folder = os.path.dirname(os.path.abspath(path))

    def image(key, text):
        return f"\n![{text}]({os.path.relpath(plots[key], folder).replace(os.sep, '/')})"

    out = io.StringIO()
    print("# Renders as a user renders (BENCHMARK tests 2 and 5)\n", file=out)
    print(measured_text(report), file=out)
    print("\n## Test 2: time to quality", file=out)
    for key, case in report.get("test2", {}).items():
        print_test2_case(out, args, key, case, methods)
        print(image(key, f"NMSE against render time, {key.replace('/', ', ')}"), file=out)
    if "test2" not in report:
        print("\nNot measured in this run.", file=out)
    print("\n## Test 5: lit scene", file=out)
    for material, lit in report.get("lit", {}).items():
        print_lit_case(out, args, material, lit, methods)
        print(image(f"lit/{material}", f"NMSE against render time, lit scene, {material}"),
              file=out)
    if not report.get("lit"):
        print("\nNot measured in this run" + (" (`--no-lit`)." if args.no_lit else "."),
              file=out)
    print("\n".join(acceptance(report)), file=out)
    os.makedirs(folder, exist_ok=True)
    partial = f"{path}.partial"
    with open(partial, "w", encoding="utf-8") as handle:
        handle.write(out.getvalue())
    os.replace(partial, path)
    progress(f"wrote {path}")


# --- main --------------------------------------------------------------------------------

def jsonable(value):
    """Results with their spp and denoiser keys as strings, for JSON."""
    if isinstance(value, dict):
        return {(f"denoiser {DENOISE_KEY[key]}" if isinstance(key, bool) else str(key)):
                jsonable(item) for key, item in value.items()}
    return value


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m ewa_texture_filter bench renders",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--res", type=int, help="image side in pixels (128)")
    parser.add_argument("--spp", help="test 2 sample counts (1,4,16,64,256)")
    parser.add_argument("--ref-spp", type=int, help="samples of the references (4096)")
    parser.add_argument("--repeats", type=int, help="timed renders per point, after a warm-up (3)")
    parser.add_argument("--scenes", help="comma list of grazing,tilted,tunnel (all)")
    parser.add_argument("--textures", help="comma list of brick,zoneplate (both)")
    parser.add_argument("--presets", default="Production,Fast",
                        help="EWA presets to convert with; 'default' is the add-on's default")
    parser.add_argument("--lit-spp", help="test 5 sample counts (1,16,64,256)")
    parser.add_argument("--lit-materials",
                        help=f"test 5 materials, comma list of {','.join(LIT_MATERIALS)} (all)")
    lit = parser.add_mutually_exclusive_group()
    lit.add_argument("--no-lit", action="store_true", help="skip test 5")
    lit.add_argument("--lit-only", action="store_true", help="run test 5 alone")
    parser.add_argument("--json", metavar="PATH", help="write every number to PATH")
    parser.add_argument("--from-json", metavar="PATH",
                        help="render nothing: print the tables of an earlier --json from PATH")
    parser.add_argument("--plots", metavar="DIR",
                        help="write the plots there (with --markdown: its folder's images/)")
    parser.add_argument("--markdown", metavar="PATH",
                        help="write the tables, plots and acceptance checks as a document")
    parser.add_argument("--bpy52", metavar="PYTHON", default=default_bpy52(),
                        help="a Python with bpy 5.2, to measure its texture cache (default: "
                             "$EWA_BPY52_PYTHON, else .venv-bpy52/bin/python if there; "
                             "'' to skip)")
    parser.add_argument("--quick", action="store_true",
                        help="res 48, spp 1,4,16, ref 256, 1 repeat, grazing brick, lit pbr at 1,16 spp")
    if "--quick" in argv:
        parser.set_defaults(**QUICK)
    else:
        parser.set_defaults(**DEFAULTS)
    args = parser.parse_args(argv)
    if args.from_json and args.json:
        parser.error("--from-json renders nothing, so there is nothing for --json to write")
    if args.markdown and not args.plots:
        args.plots = os.path.join(os.path.dirname(os.path.abspath(args.markdown)), "images")
    args.spp = sorted(int(spp) for spp in args.spp.split(","))
    args.lit_spp = sorted(int(spp) for spp in args.lit_spp.split(","))
    args.scenes = [name for name in args.scenes.split(",") if name]
    args.lit_materials = [name for name in args.lit_materials.split(",") if name]
    for name in args.lit_materials:
        if name not in LIT_MATERIALS:
            parser.error(f"unknown lit material {name!r} (choose from {', '.join(LIT_MATERIALS)})")
    args.textures = [name for name in args.textures.split(",") if name]
    args.presets = [name for name in args.presets.split(",") if name]
    for name in args.scenes:
        if name not in SCENES:
            parser.error(f"unknown scene {name!r} (choose from {', '.join(SCENES)})")
    for name in args.textures:
        if name not in TEXTURES:
            parser.error(f"unknown texture {name!r} (choose from {', '.join(TEXTURES)})")
    return args


#: The package's folder (``addon/``) and the source checkout holding it.
PACKAGE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHECKOUT = os.path.dirname(PACKAGE)


def default_bpy52():
    here = os.path.join(CHECKOUT, ".venv-bpy52", "bin", "python")
    return os.environ.get("EWA_BPY52_PYTHON") or (here if os.path.exists(here) else "")


def tables_stream():
    """A stream on the original stdout for the tables alone: from here on, whatever Blender's
    own code writes to stdout (Cycles' log lines) goes to stderr with the progress."""
    sys.stdout.flush()
    tables = os.fdopen(os.dup(1), "w", encoding="utf-8", buffering=1)
    os.dup2(2, 1)
    return tables


def measure(args, out):
    """Render and measure everything asked for, each table printed to `out` once measured.
    Returns the report --json writes, None if the add-on could not convert a material."""
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()  # before anything imports OpenImageIO
    import ewa_texture_filter
    from ewa_texture_filter.bench import machine
    ewa_texture_filter.register()
    textures = make_textures()
    methods = methods_of(args.presets, texture_cache=bool(args.bpy52) and not args.lit_only)
    report = {"config": {key: value for key, value in vars(args).items()
                         if key not in ("json", "from_json", "plots", "markdown")},
              "bpy": bpy.app.version_string, "cpus": os.cpu_count(),
              "machine": machine.describe(), "seeds": {"tests": TEST_SEED,
                                                       "references": REFERENCE_SEED},
              "argv": sys.orig_argv}
    print(header_line(report), file=out)
    try:
        check_conversion(args, textures, methods)
        with tempfile.TemporaryDirectory() as workdir:
            if not args.lit_only:
                report["test2"] = run_test2(args, textures, methods, workdir, out)
            if not args.no_lit:
                report["lit"] = {material: run_lit(
                    args, textures, [m for m in methods if m.other_bpy is None], workdir, out,
                    material) for material in args.lit_materials}
    except ConversionFailed as error:
        print(f"error: {error}", file=sys.stderr)
        return None
    report["seconds"] = time.perf_counter() - _START
    progress("done")
    return report


def main(argv):
    if argv[:1] == ["--texture-cache-job"]:
        texture_cache_job(json.loads(argv[1]))
        return 0
    args = parse_args(argv)
    if args.from_json:
        with open(args.from_json, encoding="utf-8") as handle:
            report = restored(json.load(handle))
        print_report(sys.stdout, report)
    else:
        report = measure(args, tables_stream())
        if report is None:
            return 1
        if args.json:
            with open(args.json, "w", encoding="utf-8") as handle:
                json.dump(report, handle, indent=1)
        report = restored(report)
    if args.plots:
        prefix = (os.path.splitext(os.path.basename(args.markdown))[0] if args.markdown
                  else "user-render")
        plots = write_plots(report, args.plots, prefix)
        if args.markdown:
            write_markdown(args.markdown, report, plots)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
