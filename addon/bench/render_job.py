# SPDX-License-Identifier: GPL-3.0-or-later
"""Render a batch of benchmark jobs headless with bpy: ``python render_job.py BATCH.json``.

Runs in its own process (one Blender per process) and imports nothing of the
project: Blender's Python may have none of its packages, so the EWA shader's source
comes as a file. Each job rebuilds its scene from an empty file, so jobs in one
batch are independent; render times are Cycles' own (the render call alone, not the
process start-up nor writing the image).

BATCH keys: ``out_dir``; ``shader_file``; ``jobs``, a list of jobs with keys: ``name``
(the output folder under out_dir); ``resolution``; ``camera`` {location, rotation_deg,
type, ortho_scale}; ``plane`` {size, uv_tiles, uv_offset} or ``tunnel`` {radius,
length, segments, tiles_u, tiles_v}; ``material`` {kind: ewa | image | osl_texture |
constant, image, interpolation, osl (the shading system of image and constant)};
``shader`` (EWA inputs by name); ``outputs``
(socket names); ``samples``; ``filter`` (GAUSSIAN | BLACKMAN_HARRIS, default
GAUSSIAN); ``filter_width``; ``seed``; ``repeats`` (renders per output, each timed);
``camera_path`` (a list of camera locations: one frame each, ``<output>-<frame>.exr``,
with Cycles' persistent data, as for an animation: the same pixels, half the time);
``bake`` {size} (bake the first output instead of rendering; ``<output>.npy``).
Repeats are interleaved (every job once, then every job again). Prints ``BENCH-BPY
<version>`` and, at the end, ``BENCH-TIMES {name: {output: [[wall s, CPU s], ...]}}``.
"""

import json
import math
import os
import sys
import time

import bpy

if hasattr(bpy.utils, "expose_bundled_modules"):
    bpy.utils.expose_bundled_modules()

#: OSL ``texture()`` with default options (OIIO's own filter); only the wrap is set,
#: to repeat the tiled UVs as the other methods do.
OSL_TEXTURE = """
shader osl_texture(string image = "", point uv = point(u, v, 0), output color Color = 0)
{
    Color = texture(image, uv[0], 1.0 - uv[1], "wrap", "periodic");
}
"""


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


def sphere(settings):
    """A smooth UV sphere (64 x 32) with Blender's UVs tiled ``uv_tiles`` (around, pole to
    pole)."""
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32,
                                         radius=settings.get("radius", 1.0))
    obj = bpy.context.active_object
    for face in obj.data.polygons:
        face.use_smooth = True
    tiles_u, tiles_v = settings.get("uv_tiles", (1.0, 1.0))
    for loop in obj.data.uv_layers.active.data:
        loop.uv = (loop.uv[0] * tiles_u, loop.uv[1] * tiles_v)
    return obj


def plane(settings):
    bpy.ops.mesh.primitive_plane_add(size=settings.get("size", 2.0))
    obj = bpy.context.active_object
    tiles, offset = settings.get("uv_tiles", 1.0), settings.get("uv_offset", 0.0)
    for loop in obj.data.uv_layers.active.data:
        loop.uv = (loop.uv[0] * tiles + offset, loop.uv[1] * tiles + offset)
    return obj


def script_node(tree, text_source):
    text = bpy.data.texts.new("shader.osl")
    text.write(text_source)
    script = tree.nodes.new("ShaderNodeScript")
    script.mode = "INTERNAL"
    script.script = text
    from cycles import osl

    messages = []
    osl.update_script_node(script, lambda kind, message: messages.append(message))
    if not script.outputs:
        raise RuntimeError(f"shader did not compile: {messages}")
    return script


def build(job, shader_source):
    """The job's scene; returns (scene, node tree, source node, emission node)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.shading_system = True
    scene.cycles.samples = job.get("samples", 1)
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = False
    scene.cycles.pixel_filter_type = job.get("filter", "GAUSSIAN")
    scene.cycles.filter_width = job.get("filter_width", 0.01)
    scene.cycles.max_bounces = 0
    scene.cycles.seed = job.get("seed", 0)
    scene.render.resolution_x = scene.render.resolution_y = job.get("resolution", 64)
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"

    mesh = tunnel(**job["tunnel"]) if "tunnel" in job else plane(job.get("plane", {}))

    camera_job = job.get("camera", {})
    cam = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    cam.location = camera_job.get("location", (0.0, 0.0, 3.0))
    cam.rotation_euler = [math.radians(a) for a in camera_job.get("rotation_deg", (0, 0, 0))]
    cam.data.type = camera_job.get("type", "PERSP")
    cam.data.ortho_scale = camera_job.get("ortho_scale", 6.0)

    mat = bpy.data.materials.new("material")
    if mat.node_tree is None:
        mat.use_nodes = True
    tree = mat.node_tree
    tree.nodes.clear()
    coords = tree.nodes.new("ShaderNodeTexCoord")
    emission = tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(emission.outputs[0], output.inputs[0])
    mesh.data.materials.append(mat)
    material = job.get("material", {"kind": "ewa"})
    kind = material["kind"]
    if kind == "ewa":
        source = script_node(tree, shader_source)
        for name, value in job.get("shader", {}).items():
            source.inputs[name].default_value = value
        tree.links.new(coords.outputs["UV"], source.inputs["uv"])
    elif kind == "image":
        scene.cycles.shading_system = material.get("osl", False)
        source = tree.nodes.new("ShaderNodeTexImage")
        source.image = bpy.data.images.load(material["image"])
        source.interpolation = material.get("interpolation", "Linear")
        source.extension = "REPEAT"
        tree.links.new(coords.outputs["UV"], source.inputs["Vector"])
    elif kind == "osl_texture":
        source = script_node(tree, OSL_TEXTURE)
        source.inputs["image"].default_value = material["image"]
        tree.links.new(coords.outputs["UV"], source.inputs["uv"])
    elif kind == "constant":
        scene.cycles.shading_system = material.get("osl", True)
        source = tree.nodes.new("ShaderNodeRGB")
        source.outputs[0].default_value = (0.5, 0.5, 0.5, 1.0)
    else:
        raise ValueError(f"job {job['name']}: unknown material kind {kind!r}")
    return scene, tree, source, emission


def connect(tree, source, emission, output):
    for link in list(emission.inputs["Color"].links):
        tree.links.remove(link)
    tree.links.new(source.outputs[output], emission.inputs["Color"])


def render(scene, path):
    """Render one frame and save it; returns [wall, CPU] seconds of the render call
    alone (CPU: every thread of this process, which other processes sharing the cores
    do not inflate)."""
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.render.render()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    bpy.data.images["Render Result"].save_render(filepath=path, scene=scene)
    return [wall, cpu]


def bake(job, scene, tree, source, emission, folder):
    """Bake the emission of the first output into a float image (derivatives then
    describe bake texels, not camera pixels); saves its raw values as ``<output>.npy``."""
    import numpy as np

    size = job["bake"]["size"]
    output = job["outputs"][0]
    connect(tree, source, emission, output)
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
    wall, cpu = time.perf_counter(), time.process_time()
    bpy.ops.object.bake(type="EMIT")
    seconds = [time.perf_counter() - wall, time.process_time() - cpu]
    # the raw baked values, top row first (saving the image would colour-manage them)
    pixels = np.array(image.pixels[:], dtype=np.float32).reshape(size, size, 4)[::-1]
    np.save(os.path.join(folder, f"{output}.npy"), pixels)
    return {output: [seconds]}


def run(job, shader_source, out_dir):
    """Build the job's scene and render each output once (each frame of a camera path)."""
    folder = os.path.join(out_dir, job["name"])
    os.makedirs(folder, exist_ok=True)
    scene, tree, source, emission = build(job, shader_source)
    if "bake" in job:
        return bake(job, scene, tree, source, emission, folder)
    times = {}
    for output in job["outputs"]:
        connect(tree, source, emission, output)
        if "camera_path" in job:
            scene.render.use_persistent_data = True
            times[output] = []
            for frame, location in enumerate(job["camera_path"]):
                scene.camera.location = location
                times[output].append(render(scene, os.path.join(folder, f"{output}-{frame}.exr")))
        else:
            times[output] = [render(scene, os.path.join(folder, f"{output}.exr"))]
    return times


def main():
    with open(sys.argv[1], encoding="utf-8") as handle:
        batch = json.load(handle)
    print(f"BENCH-BPY {bpy.app.version_string}", flush=True)
    shader_source = ""
    if batch.get("shader_file"):
        with open(batch["shader_file"], encoding="utf-8") as handle:
            shader_source = handle.read()
    # repeats are interleaved, one round of every job at a time: a change in what else
    # runs on the machine then touches every method alike
    times = {}
    for round_index in range(max(job.get("repeats", 1) for job in batch["jobs"])):
        for job in batch["jobs"]:
            if round_index < job.get("repeats", 1):
                for output, measured in run(job, shader_source, batch["out_dir"]).items():
                    times.setdefault(job["name"], {}).setdefault(output, []).extend(measured)
    print("BENCH-TIMES " + json.dumps(times), flush=True)


if __name__ == "__main__":
    main()
