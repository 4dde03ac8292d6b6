# SPDX-License-Identifier: GPL-3.0-or-later
"""What every test job's scene starts from: an empty file set to render one light-free
Cycles image on the CPU into a float EXR, and the pieces most jobs add to it."""

import bpy


def cycles_scene(res, samples=1, osl=False, filter_width=None):
    """The empty scene at ``res`` x ``res`` pixels, no bounces, no denoiser; a Gaussian
    pixel filter of ``filter_width`` pixels when given (0.01: each pixel's centre)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.shading_system = osl
    scene.cycles.samples = samples
    scene.cycles.use_denoising = False
    scene.cycles.max_bounces = 0
    if filter_width is not None:
        scene.cycles.pixel_filter_type = "GAUSSIAN"
        scene.cycles.filter_width = filter_width
    scene.render.resolution_x = scene.render.resolution_y = res
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    return scene


def camera(scene, location, kind="PERSP", ortho_scale=6.0):
    """The scene's camera at ``location``, looking down -Z until rotated."""
    obj = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(obj)
    scene.camera = obj
    obj.location = location
    obj.data.type = kind
    obj.data.ortho_scale = ortho_scale
    return obj


def empty_material(name):
    """A new material whose node tree holds nothing yet."""
    material = bpy.data.materials.new(name)
    if material.node_tree is None:
        material.use_nodes = True
    material.node_tree.nodes.clear()
    return material


def script_node(tree, name, source):
    """An internal Script node running OSL ``source``, compiled now so a bad shader
    fails the job with the compiler's messages rather than rendering pink."""
    text = bpy.data.texts.new(name)
    text.write(source)
    script = tree.nodes.new("ShaderNodeScript")
    script.mode = "INTERNAL"
    script.script = text
    from cycles import osl

    messages = []
    osl.update_script_node(script, lambda kind, message: messages.append(message))
    if not script.outputs:
        raise RuntimeError(f"{name} did not compile: {messages}")
    return script
