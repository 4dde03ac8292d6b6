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
image) into one Principled BSDF (base colour, roughness, metallic, a Normal Map, ...)
and writes each texture's colour to an AOV ``tex<k>`` (``aov.exr``, multilayer); then
renders each texture alone in a material of its own (``alone_<k>.exr``). ``auto_texture_cache`` (Blender 5.2): the scene's texture cache
with auto-generated mipmaps on, as a user may tick it. Stress keys: ``uv_scale`` and
``uv_offset`` (the plane's UVs, 8 and 0), ``camera`` (location, rotation_deg, type,
ortho_scale), ``bake`` (an emission bake of that size, ``bake.exr``); ``udim``: the texture
is tile 1001 of a UDIM image whose other tiles lie beside it; ``file_form``: the node
atlas's file form (``node_atlas.FILE_FORMS``) instead of this Blender's.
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
    camera = job.get("camera", {})
    cam.location = camera.get("location", (0.0, -10.5, 1.2))
    cam.rotation_euler = [math.radians(a) for a in camera.get("rotation_deg", (84, 0, 0))]
    cam.data.type = camera.get("type", "PERSP")
    cam.data.ortho_scale = camera.get("ortho_scale", 6.0)
    bpy.ops.mesh.primitive_plane_add(size=20)
    obj = bpy.context.active_object
    scale, offset = job.get("uv_scale", 8.0), job.get("uv_offset", 0.0)
    for loop in obj.data.uv_layers.active.data:
        loop.uv = (loop.uv[0] * scale + offset, loop.uv[1] * scale + offset)
    mat = bpy.data.materials.new("m")
    if mat.node_tree is None:
        mat.use_nodes = True
    nt = mat.node_tree
    nt.nodes.clear()
    out = nt.nodes.new("ShaderNodeOutputMaterial")
    images = []
    for path in texture_paths:
        node = nt.nodes.new("ShaderNodeTexImage")
        node.image = bpy.data.images.load(path)
        if job.get("udim"):  # the file of tile 1001: Blender finds the others
            node.image.source = "TILED"
        node.interpolation = "Linear"
        node.extension = job.get("extension", "REPEAT")
        images.append(node)
    if len(images) == 1:
        emission = nt.nodes.new("ShaderNodeEmission")
        nt.links.new(emission.outputs[0], out.inputs["Surface"])
        nt.links.new(images[0].outputs["Color"], emission.inputs["Color"])
    elif job.get("surface") == "emission_sum":  # a study: the textures added, emitted
        emission = nt.nodes.new("ShaderNodeEmission")
        nt.links.new(emission.outputs[0], out.inputs["Surface"])
        total = images[0].outputs["Color"]
        for node in images[1:]:
            add = nt.nodes.new("ShaderNodeVectorMath")
            nt.links.new(total, add.inputs[0])
            nt.links.new(node.outputs["Color"], add.inputs[1])
            total = add.outputs[0]
        nt.links.new(total, emission.inputs["Color"])
    else:
        principled(nt, out, images, bump=job.get("normal") == "bump")
    if len(images) > 1:
        for k, node in enumerate(images):
            sc.view_layers[0].aovs.add().name = f"tex{k}"
            aov = nt.nodes.new("ShaderNodeOutputAOV")
            aov.aov_name = f"tex{k}"
            nt.links.new(node.outputs["Color"], aov.inputs["Color"])
    obj.data.materials.append(mat)
    return sc, mat


#: What the textures feed in the Principled material, in order (a Normal Map for "Normal").
PRINCIPLED_INPUTS = ("Base Color", "Roughness", "Metallic", "Normal", "Specular IOR Level",
                     "Coat Weight", "Sheen Weight", "Emission Color")


def principled(nt, out, images, bump=False):
    """``bump``: the "Normal" texture feeds a Bump node's height, not a Normal Map."""
    bsdf = nt.nodes.new("ShaderNodeBsdfPrincipled")
    nt.links.new(bsdf.outputs[0], out.inputs["Surface"])
    if "Emission Strength" in bsdf.inputs:
        bsdf.inputs["Emission Strength"].default_value = 1.0
    for node, name in zip(images, PRINCIPLED_INPUTS):
        if name == "Normal" and bump:
            bump_node = nt.nodes.new("ShaderNodeBump")
            nt.links.new(node.outputs["Color"], bump_node.inputs["Height"])
            nt.links.new(bump_node.outputs["Normal"], bsdf.inputs["Normal"])
        elif name == "Normal":
            normal_map = nt.nodes.new("ShaderNodeNormalMap")
            nt.links.new(node.outputs["Color"], normal_map.inputs["Color"])
            nt.links.new(normal_map.outputs["Normal"], bsdf.inputs["Normal"])
        else:
            nt.links.new(node.outputs["Color"], bsdf.inputs[name])


def reached_types(tree, socket_nodes):
    """bl_idnames of every node the material output reaches, looking inside groups."""
    seen, kinds, stack = set(), set(), list(socket_nodes)
    sources = {}  # per tree: {node name: the nodes linked into its inputs}, read once

    def linked_into(node, owner):
        key = owner.as_pointer()
        if key not in sources:  # ``socket.links`` scans every link of the tree per call
            sources[key] = {}
            for link in owner.links:
                sources[key].setdefault(link.to_node.name, []).append(link.from_node)
        return sources[key].get(node.name, ())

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
        stack.extend((source, owner) for source in linked_into(node, owner))
    return sorted(kinds)


def bake_emission(sc, mat, size, path):
    image = bpy.data.images.new("bake", size, size, float_buffer=True)
    target = mat.node_tree.nodes.new("ShaderNodeTexImage")
    target.image = image
    mat.node_tree.nodes.active = target
    obj = next(o for o in sc.objects if o.type == "MESH")
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    bpy.ops.object.bake(type="EMIT")
    image.filepath_raw = path
    image.file_format = "OPEN_EXR"
    image.save()
    mat.node_tree.nodes.remove(target)


def multilayer(sc, on):
    """Multilayer EXR output (5.0 names it a media type, 4.2 a file format)."""
    settings = sc.render.image_settings
    if hasattr(settings, "media_type"):
        settings.media_type = "MULTI_LAYER_IMAGE" if on else "IMAGE"
        settings.file_format = "OPEN_EXR_MULTILAYER" if on else "OPEN_EXR"
    else:
        settings.file_format = "OPEN_EXR_MULTILAYER" if on else "OPEN_EXR"
    settings.color_depth = "32"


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
    binding = importlib.import_module(".node_path.binding", ewa_texture_filter.__name__)
    policy = importlib.import_module(".node_path.policy", ewa_texture_filter.__name__)
    if job.get("file_form"):  # bake the atlas in the file form another Blender bakes
        bake_paths = importlib.import_module(".bake_paths", ewa_texture_filter.__name__)
        bake_paths.atlas_file_form = lambda: job["file_form"]
    quiet = lambda *args: None
    textures = job["textures"]
    result = {"version": list(bpy.app.version)}
    sc, mat = scene(job, textures)
    if job.get("auto_texture_cache"):  # Blender 5.2: every file image gets a mipmapped .tx
        sc.render.use_texture_cache = sc.render.use_auto_generate_texture_cache = True
    render(sc, os.path.join(folder, "svm.exr"))
    api.convert_scene(sc, report=quiet)
    result["path"] = sc.ewa_texture_filter.path  # the default preset's
    if job.get("probes"):
        sc.ewa_texture_filter.node_probes = job["probes"]
    if job.get("usage"):  # the sidebar's Use override on every EWA group
        nodes_module = importlib.import_module(".nodes", ewa_texture_filter.__name__)
        for group in bpy.data.node_groups:
            if nodes_module.is_ewa_tree(group):
                group.ewa_usage_mode = job["usage"]
    api.bake_scene(sc, report=quiet)
    result["paths"] = {t["group"]: t["path"] for t in api.scene_info(sc)["textures"]}
    outputs = [n for n in mat.node_tree.nodes
               if n.bl_idname in ("ShaderNodeOutputMaterial", "ShaderNodeOutputAOV")]
    if len(textures) > 1:
        multilayer(sc, True)
        render(sc, os.path.join(folder, "aov.exr"))
        multilayer(sc, False)
    render(sc, os.path.join(folder, "nodes.exr"))  # warm-up
    result["seconds"] = render(sc, os.path.join(folder, "nodes.exr"))
    if job.get("bake"):  # Cycles' bake of the emission: no camera rays
        bake_emission(sc, mat, job["bake"], os.path.join(folder, "bake.exr"))
    result["types"] = reached_types(mat.node_tree, [(n, mat.node_tree) for n in outputs])
    result["osl"] = bool(sc.cycles.shading_system)
    groups = [n.node_tree for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeGroup"]
    result["groups"] = [{"name": g.name, "atlas": bpy.path.abspath(g[binding.ATLAS_PROP]),
                         "table": bpy.path.abspath(g[binding.TABLE_PROP]),
                         "tiles": binding.tiles(g), "probes": policy.built(g),
                         "nodes": len(g.nodes)}
                        for g in groups if binding.is_bound(g)]
    info = api.scene_info(sc)
    result["status"], result["folder"] = [t["path"] for t in info["textures"]], info["folder"]
    # texture k's group (the AOV tex<k> it feeds)
    result["group_names"] = [
        next(n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeOutputAOV"
             and n.aov_name == f"tex{k}"
             ).inputs["Color"].links[0].from_node.node_tree.name
        for k in range(len(textures))] if len(textures) > 1 else []
    if len(textures) > 1:  # each texture alone, in a material of its own (emission)
        result["sequence"] = [n.inputs["Sequence"].is_linked for n in mat.node_tree.nodes
                              if n.bl_idname == "ShaderNodeGroup"]
        blend = os.path.join(folder, "multi.blend")
        bpy.ops.wm.save_as_mainfile(filepath=blend)
        for k in range(len(textures)):
            bpy.ops.wm.open_mainfile(filepath=blend)
            sc = bpy.context.scene
            nt = bpy.data.materials["m"].node_tree
            groups = [n for n in nt.nodes if n.bl_idname == "ShaderNodeGroup"]
            keep = next(n for n in groups if n.node_tree.name == result["group_names"][k])
            for node in list(nt.nodes):
                if node.bl_idname not in ("ShaderNodeOutputMaterial", "ShaderNodeUVMap") \
                        and node != keep:
                    nt.nodes.remove(node)
            emission = nt.nodes.new("ShaderNodeEmission")
            nt.links.new(keep.outputs["Color"], emission.inputs["Color"])
            output = next(n for n in nt.nodes if n.bl_idname == "ShaderNodeOutputMaterial")
            nt.links.new(emission.outputs[0], output.inputs["Surface"])
            render(sc, os.path.join(folder, f"alone_{k}.exr"))
        bpy.ops.wm.open_mainfile(filepath=blend)
        sc = bpy.context.scene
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
