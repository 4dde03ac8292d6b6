# SPDX-License-Identifier: GPL-3.0-or-later
"""A node-path render as a user makes it, in its own Blender process.

    python node_path_job.py job.json

The job: BENCHMARK's grazing brick plane (``res``², Blackman-Harris 1.5, ``spp``
samples), its Image Texture node (Linear) converted and baked through the public API
with the preset's Path set to the node path. Writes ``nodes.exr`` (the render), ``svm.exr`` (the same scene
unconverted), ``noaddon.exr`` (the saved .blend rendered after the add-on is
unregistered) and ``result.json``: the node types the material's output reaches
(through groups), the group's baked atlas and probe count, the render seconds and the
shading system. ``textures`` > 1 feeds that many converted textures (each its own
image) into one Principled BSDF and renders each alone too (``alone_<k>.exr``).
"""

import json
import math
import os
import sys
import time

import bpy

if hasattr(bpy.utils, "expose_bundled_modules"):
    bpy.utils.expose_bundled_modules()

import importlib  # noqa: E402


def scene(job, texture_paths):
    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    sc.render.engine = "CYCLES"
    sc.cycles.device = "CPU"
    sc.cycles.samples = job["spp"]
    sc.cycles.use_denoising = False
    sc.cycles.use_adaptive_sampling = False
    sc.cycles.max_bounces = 0
    sc.cycles.seed = 3
    sc.render.resolution_x = sc.render.resolution_y = job["res"]
    sc.render.film_transparent = True
    sc.view_settings.view_transform = "Standard"
    sc.render.image_settings.file_format = "OPEN_EXR"
    sc.render.image_settings.color_depth = "32"
    cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
    sc.collection.objects.link(cam)
    sc.camera = cam
    cam.location = (0.0, -10.5, 1.2)
    cam.rotation_euler = (math.radians(84), 0.0, 0.0)
    bpy.ops.mesh.primitive_plane_add(size=20)
    obj = bpy.context.active_object
    for loop in obj.data.uv_layers.active.data:
        loop.uv = (loop.uv[0] * 8, loop.uv[1] * 8)
    mat = bpy.data.materials.new("m")
    if mat.node_tree is None:
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    emission = nt.nodes.new("ShaderNodeEmission")
    nt.links.new(emission.outputs[0], out.inputs["Surface"])
    images = []
    for path in texture_paths:
        node = nt.nodes.new("ShaderNodeTexImage")
        node.image = bpy.data.images.load(path)
        node.interpolation = "Linear"
        images.append(node)
    if len(images) == 1:
        nt.links.new(images[0].outputs["Color"], emission.inputs["Color"])
    else:  # every texture feeds the emission through a chain of adds
        total = images[0].outputs["Color"]
        for node in images[1:]:
            add = nt.nodes.new("ShaderNodeMix")
            add.data_type = "RGBA"
            add.blend_type = "ADD"
            add.inputs["Factor"].default_value = 1.0
            nt.links.new(total, add.inputs["A"])
            nt.links.new(node.outputs["Color"], add.inputs["B"])
            total = add.outputs["Result"]
        nt.links.new(total, emission.inputs["Color"])
    obj.data.materials.append(mat)
    return sc, mat


def reached_types(tree, socket_nodes):
    """bl_idnames of every node the material output reaches, looking inside groups."""
    seen, kinds, stack = set(), set(), list(socket_nodes)
    while stack:
        node, owner = stack.pop()
        if (owner.name, node.name) in seen:
            continue
        seen.add((owner.name, node.name))
        kinds.add(node.bl_idname)
        if node.bl_idname == "ShaderNodeGroup" and node.node_tree is not None:
            inner = node.node_tree
            stack.extend((n, inner) for n in inner.nodes if n.bl_idname == "NodeGroupOutput")
        if node.bl_idname == "NodeGroupInput":
            continue  # its sources are the group node's inputs, already followed
        for socket in node.inputs:
            for link in socket.links:
                stack.append((link.from_node, owner))
    return sorted(kinds)


def render(sc, path):
    sc.render.filepath = path
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - start


def main():
    with open(sys.argv[1], encoding="utf-8") as handle:
        job = json.load(handle)
    folder = job["out_dir"]
    if os.environ.get("EWA_EXTENSION_ZIP"):  # the add-on as users install it (4.2, 5.2)
        bpy.ops.extensions.package_install_files(filepath=os.environ["EWA_EXTENSION_ZIP"],
                                                 repo="user_default", enable_on_install=True)
        ewa_texture_filter = importlib.import_module("bl_ext.user_default.ewa_texture_filter")
    else:
        ewa_texture_filter = importlib.import_module("ewa_texture_filter")
        ewa_texture_filter.register()
    api = importlib.import_module(".api", ewa_texture_filter.__name__)
    node_path = importlib.import_module(".node_path", ewa_texture_filter.__name__)
    quiet = lambda *args: None
    textures = job["textures"]
    result = {"version": list(bpy.app.version)}
    sc, mat = scene(job, textures)
    render(sc, os.path.join(folder, "svm.exr"))
    api.convert_scene(sc, report=quiet)
    sc.ewa_texture_filter.path = "nodes"  # the preset field a user picks in the sidebar
    sc.cycles.shading_system = False  # convert switched OSL on for the default (OSL) preset
    api.bake_scene(sc, report=quiet)
    output = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial")
    render(sc, os.path.join(folder, "nodes.exr"))  # warm-up
    result["seconds"] = render(sc, os.path.join(folder, "nodes.exr"))
    result["types"] = reached_types(mat.node_tree, [(output, mat.node_tree)])
    result["osl"] = bool(sc.cycles.shading_system)
    groups = [n.node_tree for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup"]
    result["groups"] = [{"atlas": bpy.path.abspath(g[node_path.ATLAS_PROP]),
                         "probes": g.get(node_path.BUILT_PROP), "nodes": len(g.nodes)}
                        for g in groups]
    if len(textures) > 1:  # each texture alone: the others' groups bypassed
        links = mat.node_tree.links
        for k, group_node in enumerate(n for n in mat.node_tree.nodes
                                       if n.bl_idname == "ShaderNodeGroup"):
            emission = next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeEmission")
            saved = emission.inputs["Color"].links[0].from_socket
            links.new(group_node.outputs["Color"], emission.inputs["Color"])
            render(sc, os.path.join(folder, f"alone_{k}.exr"))
            links.new(saved, emission.inputs["Color"])
    blend = os.path.join(folder, "scene.blend")
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    if os.environ.get("EWA_EXTENSION_ZIP"):
        bpy.ops.preferences.addon_disable(module=ewa_texture_filter.__name__)
    else:
        ewa_texture_filter.unregister()
    bpy.ops.wm.open_mainfile(filepath=blend)
    sc = bpy.context.scene
    render(sc, os.path.join(folder, "noaddon.exr"))
    with open(os.path.join(folder, "result.json"), "w", encoding="utf-8") as handle:
        json.dump(result, handle)


if __name__ == "__main__":
    main()
