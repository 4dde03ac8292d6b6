# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench denoised``' scenes (BENCHMARK test 6), after the texture-pass prototype of
NOTES.md: a textured ground under a chrome ball, a sun and a gradient sky, 4 bounces,
Cycles' default pixel filter (Blackman-Harris 1.5), adaptive sampling off; and the same
camera's mask scenes (coverage, the sun's light with and without the ball's shadow).

Grounds: "gravel" (scikit-image's gravel as the base colour, sRGB, with its roughness the
same photo, Non-Color), "gravel-constant" (roughness a constant 0.5), "marks" (scikit-image's
page, dark print on light paper, tinted, as the colour; the grass photo as the roughness;
a lower camera, so more of the ground lies towards the horizon, and a lower sun) and
"marks-constant". The sky is a gradient of two Background shaders mixed by the ray's
height, which renders the same on Blender 4.2, 5.0 and 5.2 (the Sky Texture's Nishita model
of 4.2 is gone from 5.0, whose single- and multiple-scattering models 4.2 lacks). Measured
at 64² and 64 spp: each scene's mean within 0.05 % across the three, 4.2's and 5.2's
renders equal to 3e-7 in NMSE, 5.0's differing from both by its sampling noise alone.
"""

import math
from typing import NamedTuple

import numpy as np

from .scenes import PLANE, UserMethod, add_camera, apply_method, image_node, new_material, new_scene

#: The mask scenes' colours: the ground emits red, the ball green (world black).
GROUND_CHANNEL, BALL_CHANNEL = 0, 1


class Ground(NamedTuple):
    """One test-6 scene: the ground's textures (roughness None: a constant), and its view:
    the camera, the ball and the sun (the scenes of one view share their masks)."""
    about: str
    colour: str
    roughness: str | None
    view: str
    camera: dict
    ball: tuple  # (x, y, radius): the ball rests on the ground
    sun: tuple  # (azimuth, elevation) in degrees: where the light comes from


GRAVEL_VIEW = {"view": "gravel", "ball": (-0.3, -4.2, 0.5), "sun": (-170.0, 35.0),
               "camera": {"location": [0.0, -9.0, 2.2], "rotation_deg": [76.0, 0.0, 0.0]}}
MARKS_VIEW = {"view": "marks", "ball": (-0.3, -6.4, 0.3), "sun": (-120.0, 22.0),
              "camera": {"location": [0.0, -9.5, 0.9], "rotation_deg": [84.0, 0.0, 0.0]}}
GROUNDS = {
    "gravel": Ground("gravel base colour (sRGB), the same photo as its roughness (Non-Color)",
                     "gravel", "gravel", **GRAVEL_VIEW),
    "gravel-constant": Ground("gravel base colour (sRGB), roughness a constant 0.5",
                              "gravel", None, **GRAVEL_VIEW),
    "marks": Ground("dark print on light paper (scikit-image's page, tinted) as the base "
                    "colour, the grass photo as the roughness; a lower camera and sun",
                    "marks", "grass", **MARKS_VIEW),
    "marks-constant": Ground("the marks' base colour, roughness a constant 0.5; a lower "
                             "camera and sun", "marks", None, **MARKS_VIEW),
}
CONSTANT_ROUGHNESS = 0.5
#: The chrome ball's Principled BSDF.
CHROME = {"Base Color": (0.9, 0.9, 0.9, 1.0), "Metallic": 1.0, "Roughness": 0.05}
SUN_STRENGTH, SUN_ANGLE_DEG = 3.0, 0.5
#: The sky's colour at the horizon and at the zenith (linear), mixed by the ray's height.
SKY_HORIZON, SKY_ZENITH = (0.55, 0.62, 0.72), (0.12, 0.25, 0.6)
BOUNCES = 4
#: What the page's print is tinted to: light paper, dark brown ink.
PAPER, INK = (0.92, 0.86, 0.74), (0.12, 0.07, 0.05)


def converted_method(preset, pass_up_to=None):
    """The converted arm: the ground's Image Texture nodes converted with ``preset``
    (with ``pass_up_to``, its *Pass Up To* set to that many samples in the scene)."""
    if pass_up_to is None:
        return UserMethod(f"EWA {preset}", preset=preset)
    return UserMethod(f"EWA {preset}, pass up to {pass_up_to}", preset=preset,
                      settings=(("texture_pass_max_samples", pass_up_to),))


def marks_texture():
    """scikit-image's page (dark print on light paper, 191 x 384) twice over, one copy
    upside down, as a 382 x 384 RGB image tinted paper to ink (8-bit sRGB); the photo's
    uneven lighting divided out (its 8-texel blur), so the paper is light everywhere."""
    import skimage.data
    import skimage.filters
    page = skimage.data.page().astype(np.float64) / 255.0
    page = np.vstack([page, page[::-1, ::-1]])
    page = page / np.maximum(skimage.filters.gaussian(page, 8.0, mode="wrap"), 1e-3)
    lightness = np.clip((page - np.percentile(page, 1)) / (np.percentile(page, 90)
                                                          - np.percentile(page, 1)), 0, 1)
    tint = np.array(INK) + lightness[..., None] * (np.array(PAPER) - np.array(INK))
    return np.round(tint * 255).astype(np.uint8)


def ground_textures():
    """Test 6's texture files name -> make (``scenes.make_textures`` writes them)."""
    import skimage.data
    return {"gravel": skimage.data.gravel, "grass": skimage.data.grass, "marks": marks_texture}


def sun_rotation(azimuth_deg, elevation_deg):
    """The sun's Euler rotation so that its light comes from ``azimuth`` (degrees from +X
    towards +Y) at ``elevation`` above the horizon (a sun shines along its -Z)."""
    from mathutils import Vector
    azimuth, elevation = math.radians(azimuth_deg), math.radians(elevation_deg)
    towards = Vector((math.cos(azimuth) * math.cos(elevation),
                      math.sin(azimuth) * math.cos(elevation), math.sin(elevation)))
    return towards.to_track_quat("Z", "Y").to_euler()


def add_sky(scene):
    """The gradient sky: the horizon's colour below, the zenith's straight up."""
    import bpy
    world = bpy.data.worlds.new("sky")
    scene.world = world
    if world.node_tree is None:  # Blender 4.x; 5.0 creates the tree already
        world.use_nodes = True
    tree = world.node_tree
    tree.nodes.clear()
    coordinates = tree.nodes.new("ShaderNodeTexCoord")
    separate = tree.nodes.new("ShaderNodeSeparateXYZ")
    tree.links.new(coordinates.outputs["Generated"], separate.inputs["Vector"])
    clamp = tree.nodes.new("ShaderNodeClamp")
    tree.links.new(separate.outputs["Z"], clamp.inputs["Value"])
    mix = tree.nodes.new("ShaderNodeMixShader")
    tree.links.new(clamp.outputs["Result"], mix.inputs["Fac"])
    for slot, colour in ((1, SKY_HORIZON), (2, SKY_ZENITH)):
        background = tree.nodes.new("ShaderNodeBackground")
        background.inputs["Color"].default_value = (*colour, 1.0)
        tree.links.new(background.outputs["Background"], mix.inputs[slot])
    output = tree.nodes.new("ShaderNodeOutputWorld")
    tree.links.new(mix.outputs["Shader"], output.inputs["Surface"])


def add_black_world(scene):
    import bpy
    world = bpy.data.worlds.new("black")
    scene.world = world
    if world.node_tree is None:  # Blender 4.x; 5.0 creates the tree already
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.0


def add_sun(scene, ground, receivers):
    """The sun, lighting ``receivers`` (objects) alone (light linking, Blender 4.0 on): the
    chrome ball is left out, or the mirror image of the sun's 0.5-degree disc (up to 800 in
    a pixel at 16 spp) would outweigh the rest of the frame in every NMSE. The ball still
    casts its shadow, and the ground it mirrors is still sunlit."""
    import bpy
    light = bpy.data.lights.new("sun", "SUN")
    light.energy = SUN_STRENGTH
    light.angle = math.radians(SUN_ANGLE_DEG)
    sun = bpy.data.objects.new("sun", light)
    scene.collection.objects.link(sun)
    sun.rotation_euler = sun_rotation(*ground.sun)
    lit = bpy.data.collections.new("sunlit")
    for obj in receivers:
        lit.objects.link(obj)
    sun.light_linking.receiver_collection = lit


def add_ground_and_ball(scene, ground):
    """The camera, BENCHMARK's 20 x 20 plane (UVs tiled 8 times) and a smooth ball resting
    on it; returns (plane, ball)."""
    import bpy
    from . import render_job
    add_camera(scene, ground.camera)
    plane = render_job.plane(PLANE)
    x, y, radius = ground.ball
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=radius,
                                         location=(x, y, radius))
    ball = bpy.context.active_object
    for face in ball.data.polygons:
        face.use_smooth = True
    return plane, ball


def principled(obj, inputs):
    """A Principled BSDF material on ``obj`` with constant ``inputs``; returns (tree, BSDF)."""
    tree = new_material(obj)
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(bsdf.outputs["BSDF"], output.inputs["Surface"])
    for name, value in inputs.items():
        bsdf.inputs[name].default_value = value
    return tree, bsdf


def ground_material(plane, ground, textures, interpolation):
    tree, bsdf = principled(plane, {"Roughness": CONSTANT_ROUGHNESS})
    colour = image_node(tree, textures[ground.colour], interpolation)
    tree.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
    if ground.roughness is not None:
        roughness = image_node(tree, textures[ground.roughness], interpolation, non_color=True)
        tree.links.new(roughness.outputs["Color"], bsdf.inputs["Roughness"])


def base_scene(res, spp, seed, bounces):
    scene = new_scene(res, spp, seed)
    scene.cycles.max_bounces = bounces
    return scene


def build_ground(name, textures, method, res, spp, seed):
    """The test scene as a user builds it: the ground's textures read by ``method``'s
    Image Texture nodes (converted and baked through the public API for a preset), the
    chrome ball, sun and sky, OIDN chosen as the denoiser (switched on per render, its
    guides and prefilter as Cycles leaves them). Returns (scene, convert seconds)."""
    ground = GROUNDS[name]
    scene = base_scene(res, spp, seed, BOUNCES)
    scene.cycles.denoiser = "OPENIMAGEDENOISE"
    scene.cycles.denoising_use_gpu = False
    add_sky(scene)
    plane, ball = add_ground_and_ball(scene, ground)
    add_sun(scene, ground, receivers=[plane])
    ground_material(plane, ground, textures, method.interpolation)
    principled(ball, CHROME)
    return scene, apply_method(scene, method)


def emission(obj, colour):
    tree = new_material(obj)
    node = tree.nodes.new("ShaderNodeEmission")
    node.inputs["Color"].default_value = (*colour, 1.0)
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(node.outputs["Emission"], output.inputs["Surface"])


def build_coverage(name, res, spp, seed):
    """The same camera's coverage: the ground emits red, the ball green, the world is black,
    no bounces; each pixel's red is the share of its samples that hit the ground first, its
    green the ball's (through the scene's own pixel filter)."""
    scene = base_scene(res, spp, seed, 0)
    add_black_world(scene)
    plane, ball = add_ground_and_ball(scene, GROUNDS[name])
    channels = np.eye(3)
    emission(plane, channels[GROUND_CHANNEL])
    emission(ball, channels[BALL_CHANNEL])
    return scene


def build_sunlight(name, res, spp, seed, shadow):
    """The sun's direct light on a white diffuse ground (world black, no bounces), the ball
    black and casting its shadow or not (``shadow``): the two renders differ only where the
    ball shades the ground."""
    ground = GROUNDS[name]
    scene = base_scene(res, spp, seed, 0)
    add_black_world(scene)
    plane, ball = add_ground_and_ball(scene, ground)
    add_sun(scene, ground, receivers=[plane])
    principled(plane, {"Base Color": (1.0, 1.0, 1.0, 1.0), "Roughness": 1.0,
                       "Specular IOR Level": 0.0})
    emission(ball, (0.0, 0.0, 0.0))
    ball.visible_shadow = shadow
    return scene
