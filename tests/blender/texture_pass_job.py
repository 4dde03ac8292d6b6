# SPDX-License-Identifier: GPL-3.0-or-later
"""Renders of a converted scene with the texture pass, as a user renders:
``python texture_pass_job.py CASE ARGS.json`` (the add-on as ``addon_case`` imports it:
the repository's, or the extension zip of ``EWA_EXTENSION_ZIP``).

The scene: a plane at a grazing angle under a perspective camera (its far edge and
sides are silhouettes against the film's transparency), an Emission or a Principled
material of one image, a sun and a grey world. Images are written as EXR files into
the working folder; one line ``CASE-RESULT {json}`` tells the test what was found.
"""

import json
import math
import os
import sys

import bpy

import addon_case
from addon_case import api

texture_pass = addon_case.importlib.import_module(".core.texture_pass",
                                                  addon_case.ewa_texture_filter.__name__)
pass_policy = addon_case.importlib.import_module(".texture_pass.policy",
                                                 addon_case.ewa_texture_filter.__name__)
pass_materials = addon_case.importlib.import_module(".texture_pass.materials",
                                                    addon_case.ewa_texture_filter.__name__)
render_settings = addon_case.importlib.import_module(".render_settings",
                                                     addon_case.ewa_texture_filter.__name__)


def build(args):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args["spp"]
    scene.cycles.seed = 3
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = args.get("denoise", False)
    scene.cycles.denoising_use_gpu = False
    scene.cycles.max_bounces = 2
    scene.render.resolution_x = scene.render.resolution_y = args["res"]
    scene.render.film_transparent = True
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.location = (0.0, -6.0, 1.0)
    camera.rotation_euler = (math.radians(80.0), 0.0, 0.0)
    bpy.ops.mesh.primitive_plane_add(size=8.0)
    plane = bpy.context.active_object
    for loop in plane.data.uv_layers.active.data:
        loop.uv = (loop.uv[0] * 6.0, loop.uv[1] * 6.0)
    material = addon_case.new_material("ground")
    tree = material.node_tree
    out = tree.nodes.new("ShaderNodeOutputMaterial")
    image = tree.nodes.new("ShaderNodeTexImage")
    image.image = bpy.data.images.load(args["texture"])
    if args.get("principled"):
        shader = tree.nodes.new("ShaderNodeBsdfPrincipled")
        tree.links.new(image.outputs["Color"], shader.inputs["Base Color"])
        shader.inputs["Roughness"].default_value = 0.6
    else:
        shader = tree.nodes.new("ShaderNodeEmission")
        tree.links.new(image.outputs["Color"], shader.inputs["Color"])
    tree.links.new(shader.outputs[0], out.inputs["Surface"])
    plane.data.materials.append(material)
    if args.get("bystander"):  # an unconverted object in front of the ground
        bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.0, -2.0, 0.6))
        grey = bpy.data.materials.new("bystander")
        grey.use_nodes = True
        bpy.context.active_object.data.materials.append(grey)
    world = bpy.data.worlds.new("grey")
    if world.node_tree is None:
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.3, 0.3, 0.3, 1.0)
    scene.world = world
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40.0), 0.0, math.radians(30.0))
    scene.collection.objects.link(sun)
    if args.get("user_compositor"):
        _user_compositor(scene)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(os.getcwd(), "scene.blend"))
    return scene


def _compositor_tree(scene):
    if "compositing_node_group" in bpy.types.Scene.bl_rna.properties:
        if scene.compositing_node_group is None:
            tree = bpy.data.node_groups.new("user compositor", "CompositorNodeTree")
            tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
            scene.compositing_node_group = tree
        return scene.compositing_node_group
    scene.use_nodes = True
    return scene.node_tree


def _user_compositor(scene):
    """The user's compositing: the render's image halved, channel by channel."""
    tree = _compositor_tree(scene)
    tree.nodes.clear()
    layers = tree.nodes.new("CompositorNodeRLayers")
    layers.name = "user layers"
    split = tree.nodes.new("CompositorNodeSeparateColor")
    join = tree.nodes.new("CompositorNodeCombineColor")
    join.name = "user join"
    math_type = "ShaderNodeMath" if "compositing_node_group" in \
        bpy.types.Scene.bl_rna.properties else "CompositorNodeMath"
    tree.links.new(layers.outputs["Image"], split.inputs[0])
    for channel in ("Red", "Green", "Blue"):
        half = tree.nodes.new(math_type)
        half.operation = "MULTIPLY"
        half.inputs[1].default_value = 0.5
        tree.links.new(split.outputs[channel], half.inputs[0])
        tree.links.new(half.outputs[0], join.inputs[channel])
    tree.links.new(split.outputs["Alpha"], join.inputs["Alpha"])
    if "compositing_node_group" in bpy.types.Scene.bl_rna.properties:
        output = tree.nodes.new("NodeGroupOutput")
        tree.links.new(join.outputs[0], output.inputs[0])
    else:
        output = tree.nodes.new("CompositorNodeComposite")
        tree.links.new(join.outputs[0], output.inputs["Image"])


def state(scene):
    """What the texture pass must leave as it found: view layers, their passes and AOVs,
    the compositor and its links."""
    layers = {layer.name: {"use": layer.use, "aovs": [a.name for a in layer.aovs],
                           "passes": [p for p in dir(layer) if p.startswith("use_pass_")
                                      and getattr(layer, p)],
                           "denoising": [layer.cycles.use_denoising,
                                         layer.cycles.denoising_store_passes],
                           "props": sorted(layer.keys())}
              for layer in scene.view_layers}
    if "compositing_node_group" in bpy.types.Scene.bl_rna.properties:
        tree = scene.compositing_node_group
        compositor = {"group": tree.name if tree is not None else None}
    else:
        tree = scene.node_tree if scene.use_nodes else None
        compositor = {"use_nodes": scene.use_nodes}
    if tree is not None:
        compositor["nodes"] = sorted(n.name for n in tree.nodes)
        compositor["links"] = sorted((l.from_node.name, l.from_socket.identifier,
                                      l.to_node.name, l.to_socket.identifier)
                                     for l in tree.links)
    return {"layers": layers, "compositor": compositor,
            "use_compositing": scene.render.use_compositing,
            "scene_props": sorted(k for k in scene.keys() if k.startswith("ewa_texture_pass"))}


def render(scene, name, spp):
    scene.cycles.samples = spp
    scene.render.filepath = os.path.join(os.getcwd(), f"{name}.exr")
    bpy.ops.render.render(write_still=True)
    return scene.render.filepath


def case_renders(args):
    """The scene rendered at 1 spp, at ``spp`` with the pass, and at ``spp`` with the
    pass off (the preset's field); the state before and after each render."""
    scene = build(args)
    api.convert_scene(scene, report=None)
    api.bake_scene(scene, report=None)
    before = state(scene)
    found = {"one": render(scene, "one", 1)}
    scene.cycles.samples = args["spp"]
    decision = render_settings.sync(scene)
    found["why"] = decision.why
    found["passes"] = render(scene, "passes", args["spp"])
    found["after"] = state(scene)
    if args.get("animation"):  # two frames: the job keeps its layers until the last
        scene.frame_start, scene.frame_end = 1, 2
        scene.render.filepath = os.path.join(os.getcwd(), "frame_")
        bpy.ops.render.render(animation=True)
        found["frames"] = [os.path.join(os.getcwd(), f"frame_{f:04d}.exr") for f in (1, 2)]
        found["after_animation"] = state(scene)
    found["before"] = before
    found["installed"] = [m.name for m in bpy.data.materials if pass_materials.installed(m)]
    scene.ewa_texture_filter.texture_pass = "off"
    found["off"] = render(scene, "off", args["spp"])
    found["off_why"] = render_settings.sync(scene).why
    scene.ewa_texture_filter.texture_pass = "auto"
    scene.ewa_texture_filter.texture_pass_max_samples = args["spp"] - 1
    found["capped_why"] = render_settings.sync(scene).why
    found["capped"] = render(scene, "capped", args["spp"])
    scene.ewa_texture_filter.texture_pass_max_samples = args["spp"]
    if args.get("motion_blur"):
        scene.render.use_motion_blur = True
        found["blurred_why"] = render_settings.sync(scene).why
        found["blurred"] = render(scene, "blurred", args["spp"])
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(os.getcwd(), "scene.blend"))
    return found


def case_lock(args):
    """Lock Interface held on while renders may run the pass, the user's value back after."""
    lifecycle = addon_case.importlib.import_module(".texture_pass.lifecycle",
                                                   addon_case.ewa_texture_filter.__name__)
    scene = build(args)
    api.convert_scene(scene, report=None)
    seen = []
    for samples in (1, 16, 16, 1):
        scene.cycles.samples = samples
        lifecycle.lock_interface(scene, render_settings.resolve(scene), interface=True)
        seen.append(scene.render.use_lock_interface)
    return {"seen": seen}


def case_without_addon(args):
    """The saved file rendered by a Blender without the add-on."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(os.getcwd(), "scene.blend"))
    scene = bpy.context.scene
    return {"image": render(scene, "without", args["spp"]), "state": state(scene)}


CASES = {name[5:]: fn for name, fn in globals().items() if name.startswith("case_")}


def main():
    case = sys.argv[1]
    with open(sys.argv[2], encoding="utf-8") as handle:
        args = json.load(handle)
    register = case != "without_addon" and not addon_case.INSTALLED
    if register:
        addon_case.ewa_texture_filter.register()
    result = CASES[case](args)
    print("CASE-RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()
