# SPDX-License-Identifier: GPL-3.0-or-later
"""Render a textured plane (or tunnel) headless with bpy; one EXR per requested output.

Run as ``python render_plane.py JOB.json`` in its own process (one Blender per
process). The scene is built in code, so it reads the same on Blender 4.2 and 5.x.
JOB keys: resolution; camera {location, rotation_deg, type, ortho_scale, panorama}; plane {size,
uv_tiles, uv_offset}; tunnel {radius, length, segments, tiles_u, tiles_v}; mirror
{height}; material {kind: ewa | image | osl_texture | constant, image, interpolation,
osl, extension, udim}; shader {atlas, width, height, ...EWA inputs}; shader_file (the EWA
shader's source, filled in by jobs.run); outputs [socket names]; bake {size} (bake
instead of render); samples; filter_width; seed; out_dir. Prints one line
``RENDER-TIMES [[output, seconds], ...]``.
"""

import json
import math
import os
import sys
import time

import bpy
import job_scene

if hasattr(bpy.utils, "expose_bundled_modules"):
    bpy.utils.expose_bundled_modules()


def tunnel(radius=1.0, length=40.0, segments=256, tiles_u=4.0, tiles_v=20.0):
    """The faceted tunnel of ``core.synthetic.tunnel_view``, with the same UVs."""
    step = 2.0 * math.pi / segments
    ring = [(radius * math.cos(k * step), radius * math.sin(k * step)) for k in range(segments)]
    verts = [(x, 0.0, z) for x, z in ring] + [(x, length, z) for x, z in ring]
    faces = [(k, (k + 1) % segments, segments + (k + 1) % segments, segments + k)
             for k in range(segments)]
    mesh = bpy.data.meshes.new("tunnel")
    mesh.from_pydata(verts, [], faces)
    uv = mesh.uv_layers.new(name="UVMap")
    for face in mesh.polygons:
        k = face.index
        corners = [(k, 0.0), (k + 1, 0.0), (k + 1, 1.0), (k, 1.0)]
        for loop_index, (col, row) in zip(face.loop_indices, corners):
            uv.data[loop_index].uv = (col / segments * tiles_u, row * tiles_v)
    obj = bpy.data.objects.new("tunnel", mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def build(job):
    scene = job_scene.cycles_scene(job.get("resolution", 64), samples=job.get("samples", 1),
                                   osl=True, filter_width=job.get("filter_width", 0.01))
    scene.cycles.seed = job.get("seed", 0)

    plane_job = job.get("plane", {})
    if "tunnel" in job:
        plane = tunnel(**job["tunnel"])
    else:
        bpy.ops.mesh.primitive_plane_add(size=plane_job.get("size", 2.0))
        plane = bpy.context.active_object
    tiles = plane_job.get("uv_tiles", 1.0)
    offset = plane_job.get("uv_offset", 0.0)
    if "tunnel" not in job:
        for loop in plane.data.uv_layers.active.data:
            loop.uv = (loop.uv[0] * tiles + offset, loop.uv[1] * tiles + offset)

    mirror_job = job.get("mirror")
    if mirror_job:
        # the textured plane becomes a ceiling at `height`, seen in a mirror at z = 0
        plane.location.z = mirror_job["height"]
        bpy.ops.mesh.primitive_plane_add(size=plane_job.get("size", 2.0))
        mirror = bpy.context.active_object
        glass = job_scene.empty_material("mirror")
        glossy = glass.node_tree.nodes.new("ShaderNodeBsdfGlossy")
        glossy.inputs["Roughness"].default_value = 0.0
        glossy.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        out = glass.node_tree.nodes.new("ShaderNodeOutputMaterial")
        glass.node_tree.links.new(glossy.outputs[0], out.inputs[0])
        mirror.data.materials.append(glass)
        scene.cycles.max_bounces = scene.cycles.glossy_bounces = 1

    camera_job = job.get("camera", {})
    cam = job_scene.camera(scene, camera_job.get("location", (0.0, 0.0, 3.0)),
                           camera_job.get("type", "PERSP"), camera_job.get("ortho_scale", 6.0))
    cam.rotation_euler = [math.radians(a) for a in camera_job.get("rotation_deg", (0, 0, 0))]
    if "panorama" in camera_job:  # 4.x keeps the panorama type in Cycles' camera settings
        owner = cam.data if hasattr(cam.data, "panorama_type") else cam.data.cycles
        owner.panorama_type = camera_job["panorama"]

    mat = job_scene.empty_material("material")
    tree = mat.node_tree
    coords = tree.nodes.new("ShaderNodeTexCoord")
    emission = tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(emission.outputs[0], output.inputs[0])
    plane.data.materials.append(mat)
    material = job.get("material", {"kind": "ewa"})
    if material["kind"] == "ewa":
        source = ewa_node(tree, job.get("shader", {}), job["shader_file"])
        tree.links.new(coords.outputs["UV"], source.inputs["uv"])
    elif material["kind"] == "image":
        scene.cycles.shading_system = material.get("osl", False)
        source = tree.nodes.new("ShaderNodeTexImage")
        source.image = bpy.data.images.load(material["image"])
        if material.get("udim"):  # the file of tile 1001: Blender finds the others
            source.image.source = "TILED"
        source.interpolation = material.get("interpolation", "Linear")
        source.extension = material.get("extension", "REPEAT")
        tree.links.new(coords.outputs["UV"], source.inputs["Vector"])
    elif material["kind"] == "osl_texture":
        source = job_scene.script_node(tree, "osl_texture.osl", OSL_TEXTURE)
        source.inputs["atlas"].default_value = material["image"]
        tree.links.new(coords.outputs["UV"], source.inputs["uv"])
    else:
        source = tree.nodes.new("ShaderNodeRGB")
        source.outputs[0].default_value = (0.5, 0.5, 0.5, 1.0)
    return scene, tree, source, emission


#: OSL texture() with default options (OIIO's own filter), for comparison; only the
#: wrap is set, to repeat the tiled UVs as the other methods do.
OSL_TEXTURE = """
shader osl_texture(string atlas = "", point uv = point(u, v, 0), output color Color = 0)
{
    Color = texture(atlas, uv[0], 1.0 - uv[1], "wrap", "periodic");
}
"""


def ewa_node(tree, inputs, shader_file):
    """The EWA Script node compiled from ``shader_file`` (``jobs.run`` writes the
    shader's source there, so Blender's Python needs none of the core's packages)."""
    with open(shader_file, encoding="utf-8") as handle:
        script = job_scene.script_node(tree, "ewa_texture.osl", handle.read())
    for name, value in inputs.items():
        script.inputs[name].default_value = value
    return script


def bake(job, scene, tree, source, emission):
    """Bake the emission of the first output into a float image (derivatives then
    describe bake texels, not camera pixels) and save its values as ``<output>.npy``."""
    import numpy as np

    size = job["bake"]["size"]
    tree.links.new(source.outputs[job["outputs"][0]], emission.inputs["Color"])
    image = bpy.data.images.new("bake", size, size, float_buffer=True)
    target = tree.nodes.new("ShaderNodeTexImage")
    target.image = image
    for node in tree.nodes:
        node.select = False
    target.select = True
    tree.nodes.active = target
    mesh = next(o for o in scene.objects if o.type == "MESH")
    bpy.context.view_layer.objects.active = mesh
    mesh.select_set(True)
    start = time.perf_counter()
    bpy.ops.object.bake(type="EMIT")
    seconds = time.perf_counter() - start
    # the raw baked values, top row first (saving the image would colour-manage them)
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(size, size, 4)[::-1]
    np.save(os.path.join(job["out_dir"], f"{job['outputs'][0]}.npy"), pixels)
    return [[job["outputs"][0], seconds]]


def main():
    with open(sys.argv[1], encoding="utf-8") as handle:
        job = json.load(handle)
    scene, tree, source, emission = build(job)
    if "bake" in job:
        print("RENDER-TIMES " + json.dumps(bake(job, scene, tree, source, emission)))
        return
    times = []
    for name in job["outputs"]:
        for link in list(emission.inputs["Color"].links):
            tree.links.remove(link)
        tree.links.new(source.outputs[name], emission.inputs["Color"])
        scene.render.filepath = os.path.join(job["out_dir"], f"{name}.exr")
        start = time.perf_counter()
        bpy.ops.render.render(write_still=True)
        times.append([name, time.perf_counter() - start])
    print("RENDER-TIMES " + json.dumps(times))


if __name__ == "__main__":
    main()
