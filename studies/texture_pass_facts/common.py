# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared by the texture-pass fact studies. Two halves: the driver half (no bpy) runs a
study's render half under each Blender version in its own process and reads the EXRs it
wrote with the OpenEXR module of this worktree's venv; the Blender half (imported only
inside bpy processes) builds small Cycles scenes and the compositor for every version."""

import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
WORKTREE = os.path.dirname(os.path.dirname(HERE))
PYTHONS = {
    "4.2": os.environ.get("EWA_BPY42_PYTHON", os.path.join(WORKTREE, ".venv-bpy42", "bin", "python")),
    "5.0": os.path.join(WORKTREE, ".venv", "bin", "python"),
    "5.2": os.environ.get("EWA_BPY52_PYTHON", os.path.join(WORKTREE, ".venv-bpy52", "bin", "python")),
}
RESULT_MARK = "@@RESULT@@"


# --------------------------------------------------------------------------- driver half
def run(version, script, *args, timeout=3600):
    """Run ``script --render <args>`` under Blender ``version``; return (result, stdout).
    ``result`` is the JSON the script printed after RESULT_MARK (None if it printed none)."""
    command = [PYTHONS[version], script, "--render", *map(str, args)]
    started = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout)
    wall = time.perf_counter() - started
    if done.returncode != 0:
        sys.stderr.write(done.stdout[-4000:] + done.stderr[-4000:])
        raise RuntimeError(f"{version} {script} {args}: exit {done.returncode}")
    result = None
    for line in done.stdout.splitlines():
        if line.startswith(RESULT_MARK):
            result = json.loads(line[len(RESULT_MARK):])
    return result, done.stdout, wall


def read_exr(path):
    """Every layer.pass of a (multilayer or plain) EXR as float32 arrays (H, W, C), row 0
    at the top; keys 'Layer.Pass' (plain EXR: '')."""
    import numpy as np
    import OpenEXR

    order = {c: i for i, c in enumerate("RGBAXYZWUV")}
    groups = {}
    for part in OpenEXR.File(path, separate_channels=True).parts:
        for name, channel in part.channels.items():
            prefix, _, last = name.rpartition(".")
            groups.setdefault(prefix, []).append((order.get(last, 99), last, channel.pixels))
    return {prefix: np.stack([p.astype(np.float32) for _, _, p in sorted(items, key=lambda t: t[:2])],
                             axis=-1)
            for prefix, items in groups.items()}


def nmse(image, reference, mask=None):
    import numpy as np

    diff = (image - reference) ** 2
    ref = reference ** 2
    if mask is not None:
        diff, ref = diff[mask], ref[mask]
    return float(diff.sum() / ref.sum())


def print_table(rows, header):
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    for row in [header] + rows:
        print("  ".join(str(x).ljust(w) for x, w in zip(row, widths)))


# --------------------------------------------------------------------------- Blender half
def emit(result):
    """Hand the study's numbers back to the driver."""
    print(RESULT_MARK + json.dumps(result), flush=True)


class StatsRecorder:
    """Timestamps of the render's status lines (bpy.app.handlers.render_stats), split into
    one segment per view layer at each 'Finished': how long each layer took to sync (to
    its 'Sample 0/N') and to sample, and the largest memory figures printed. 4.2's lines
    carry Blender's 'Mem:..(Peak ..)' and Cycles' 'Mem:..M, Peak:..M'; 5.x's only Cycles'
    'Mem: NM'."""

    def __init__(self):
        self.lines = []

    def __call__(self, *args):
        self.lines.append((time.perf_counter(), str(args[0]) if args else ""))

    def __enter__(self):
        import bpy

        bpy.app.handlers.render_stats.append(self)
        self.lines = []
        self.started = time.perf_counter()
        return self

    def __exit__(self, *exc):
        import bpy

        bpy.app.handlers.render_stats.remove(self)

    def layers(self):
        import re

        segments, current = [], []
        for t, text in self.lines:
            current.append((t, text))
            if text.rstrip().endswith("Finished"):
                segments.append(current)
                current = []
        out = []
        previous_end = self.started
        for seg in segments:
            sample0 = next((t for t, x in seg if re.search(r"Sample 0/", x)), seg[0][0])
            end = seg[-1][0]
            cycles_mem = [float(m) for _, x in seg
                          for m in re.findall(r"Mem:([\d.]+)M, Peak", x) + re.findall(r"Mem: ([\d.]+)M", x)]
            cycles_peak = [float(m) for _, x in seg for m in re.findall(r"Peak:([\d.]+)M", x)]
            blender_peak = [float(m) for _, x in seg for m in re.findall(r"\(Peak ([\d.]+)M\)", x)]
            samples = re.findall(r"Sample (\d+)/(\d+)", " ".join(x for _, x in seg))
            out.append(dict(start=previous_end - self.started, sync=sample0 - previous_end,
                            sampling=end - sample0, total=end - previous_end,
                            samples=int(samples[-1][1]) if samples else None,
                            cycles_mem=max(cycles_mem) if cycles_mem else None,
                            cycles_peak=max(cycles_peak) if cycles_peak else None,
                            blender_peak=max(blender_peak) if blender_peak else None))
            previous_end = end
        return out


def max_rss_mb():
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def version():
    import bpy

    return bpy.app.version[:2]


def cycles_scene(res, samples=1, bounces=0, denoise=False, filter_type="BLACKMAN_HARRIS",
                 filter_width=1.5, seed=0):
    """The empty file set to render one Cycles CPU image, adaptive sampling off, into a
    float EXR at ``res`` = (width, height)."""
    import bpy

    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = samples
    scene.cycles.use_adaptive_sampling = False
    scene.cycles.use_denoising = denoise
    scene.cycles.max_bounces = bounces
    scene.cycles.pixel_filter_type = filter_type
    scene.cycles.filter_width = filter_width
    scene.cycles.seed = seed
    scene.render.resolution_x, scene.render.resolution_y = res
    scene.render.resolution_percentage = 100
    scene.render.threads_mode = "FIXED"
    scene.render.threads = 2
    scene.view_settings.view_transform = "Standard"
    set_output(scene, "OPEN_EXR")
    return scene


def set_output(scene, file_format):
    settings = scene.render.image_settings
    if file_format == "OPEN_EXR_MULTILAYER" and version() >= (5, 0):
        settings.media_type = "MULTI_LAYER_IMAGE"
    elif version() >= (5, 0):
        settings.media_type = "IMAGE"
    settings.file_format = file_format
    if file_format.startswith("OPEN_EXR"):
        settings.color_depth = "32"
        settings.exr_codec = "ZIP"
    else:
        settings.color_depth = "16"


def render(scene, path):
    import bpy

    scene.render.filepath = path
    started = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - started


def camera(scene, location=(0, 0, 5), rotation=(0, 0, 0), kind="PERSP", ortho_scale=2.0, lens=50):
    import bpy

    obj = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(obj)
    scene.camera = obj
    obj.location = location
    obj.rotation_euler = rotation
    obj.data.type = kind
    obj.data.ortho_scale = ortho_scale
    obj.data.lens = lens
    return obj


def material(name):
    """A new material with an empty node tree and its Material Output."""
    import bpy

    mat = bpy.data.materials.new(name)
    if mat.node_tree is None:
        mat.use_nodes = True
    mat.node_tree.nodes.clear()
    out = mat.node_tree.nodes.new("ShaderNodeOutputMaterial")
    return mat, mat.node_tree, out


def emission_material(name, color=(1, 1, 1, 1), strength=1.0):
    mat, tree, out = material(name)
    em = tree.nodes.new("ShaderNodeEmission")
    em.inputs["Color"].default_value = color
    em.inputs["Strength"].default_value = strength
    tree.links.new(em.outputs[0], out.inputs["Surface"])
    return mat, tree, em


def plane(scene, mat=None, size=2.0, location=(0, 0, 0), rotation=(0, 0, 0), name="plane"):
    import bpy

    mesh = bpy.data.meshes.new(name)
    h = size / 2
    mesh.from_pydata([(-h, -h, 0), (h, -h, 0), (h, h, 0), (-h, h, 0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, co in zip(uv.data, [(0, 0), (1, 0), (1, 1), (0, 1)]):
        loop.uv = co
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    obj.rotation_euler = rotation
    scene.collection.objects.link(obj)
    if mat is not None:
        mesh.materials.append(mat)
    return obj


def sphere(scene, mat=None, radius=1.0, location=(0, 0, 0), segments=48, rings=24, name="ball"):
    import bmesh
    import bpy

    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_uvsphere(bm, u_segments=segments, v_segments=rings, radius=radius)
    bm.to_mesh(mesh)
    bm.free()
    for poly in mesh.polygons:
        poly.use_smooth = True
    obj = bpy.data.objects.new(name, mesh)
    obj.location = location
    scene.collection.objects.link(obj)
    if mat is not None:
        mesh.materials.append(mat)
    return obj


def add_view_layer(scene, name, samples=0):
    layer = scene.view_layers.new(name)
    layer.samples = samples
    return layer


def add_aov(layer, name, kind="COLOR"):
    aov = layer.aovs.add()
    aov.name = name
    aov.type = kind
    return aov


def aov_output(tree, name, color_socket=None, value_socket=None):
    node = tree.nodes.new("ShaderNodeOutputAOV")
    node.aov_name = name
    if color_socket is not None:
        tree.links.new(color_socket, node.inputs["Color"])
    if value_socket is not None:
        tree.links.new(value_socket, node.inputs["Value"])
    return node


def by_id(sockets, identifier):
    """A socket by identifier (4.2's `inputs[key]` matches names only, and ShaderNodeMix
    has three inputs named 'A')."""
    return next(s for s in sockets if s.identifier == identifier)


def view_layer_attribute(tree, name):
    node = tree.nodes.new("ShaderNodeAttribute")
    node.attribute_type = "VIEW_LAYER"
    node.attribute_name = name
    return node


# Compositor: 4.2 has scene.node_tree (scene.use_nodes) with a Composite node; 5.0 and
# later a node group assigned to scene.compositing_node_group whose Group Output's first
# colour socket is the render.
def compositor(scene):
    """The scene's compositor tree, emptied, and its output node with an 'Image' input."""
    import bpy

    if version() >= (5, 0):
        tree = bpy.data.node_groups.new("Compositor", "CompositorNodeTree")
        scene.compositing_node_group = tree
        tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        tree.nodes.clear()
        out = tree.nodes.new("NodeGroupOutput")
    else:
        scene.use_nodes = True
        tree = scene.node_tree
        tree.nodes.clear()
        out = tree.nodes.new("CompositorNodeComposite")
    return tree, out


def render_layers(tree, scene, layer_name):
    node = tree.nodes.new("CompositorNodeRLayers")
    node.scene = scene
    node.layer = layer_name
    return node


# Light-pass names (Render Layers outputs and EXR passes): 5.0+ long -> 4.2 short.
PASS_SOCKETS_42 = {"Diffuse Color": "DiffCol", "Diffuse Direct": "DiffDir",
                   "Diffuse Indirect": "DiffInd", "Glossy Color": "GlossCol",
                   "Glossy Direct": "GlossDir", "Glossy Indirect": "GlossInd",
                   "Transmission Color": "TransCol", "Transmission Direct": "TransDir",
                   "Transmission Indirect": "TransInd", "Emission": "Emit", "Environment": "Env"}


def math_node(tree, operation, a=None, b=None, clamp=False):
    node = tree.nodes.new("CompositorNodeMath" if version() < (5, 0) else "ShaderNodeMath")
    node.operation = operation
    node.use_clamp = clamp
    for socket, value in ((node.inputs[0], a), (node.inputs[1], b)):
        if value is None:
            continue
        if isinstance(value, (int, float)):
            socket.default_value = value
        else:
            tree.links.new(value, socket)
    return node, node.outputs[0]


def mix_color(tree, blend_type, a, b, factor=1.0, clamp=False):
    """Per-channel colour op: 4.2 CompositorNodeMixRGB, 5.0+ ShaderNodeMix (RGBA)."""
    if version() < (5, 0):
        node = tree.nodes.new("CompositorNodeMixRGB")
        node.blend_type = blend_type
        node.use_clamp = clamp
        fac, in_a, in_b, out = node.inputs[0], node.inputs[1], node.inputs[2], node.outputs[0]
    else:
        node = tree.nodes.new("ShaderNodeMix")
        node.data_type = "RGBA"
        node.blend_type = blend_type
        node.clamp_result = clamp
        fac, in_a, in_b, out = (by_id(node.inputs, "Factor_Float"), by_id(node.inputs, "A_Color"),
                                by_id(node.inputs, "B_Color"), by_id(node.outputs, "Result_Color"))
    fac.default_value = factor
    for socket, value in ((in_a, a), (in_b, b)):
        if isinstance(value, (tuple, list)):
            socket.default_value = value
        else:
            tree.links.new(value, socket)
    return node, out


def principled(name, base_color=(0.8, 0.8, 0.8, 1), metallic=0.0, roughness=0.5, transmission=0.0):
    mat, tree, out = material(name)
    bsdf = tree.nodes.new("ShaderNodeBsdfPrincipled")
    bsdf.inputs["Base Color"].default_value = base_color
    bsdf.inputs["Metallic"].default_value = metallic
    bsdf.inputs["Roughness"].default_value = roughness
    bsdf.inputs["Transmission Weight"].default_value = transmission
    tree.links.new(bsdf.outputs[0], out.inputs["Surface"])
    return mat, tree, bsdf


def textured_ground_material():
    """Principled ground whose Base Color is a checker of two noise-tinted colours
    (a texture with edges and fine detail) and whose Roughness is a second noise."""
    mat, tree, bsdf = principled("ground")
    coords = tree.nodes.new("ShaderNodeTexCoord")
    noise = tree.nodes.new("ShaderNodeTexNoise")
    noise.inputs["Scale"].default_value = 12.0
    tree.links.new(coords.outputs["Generated"], noise.inputs["Vector"])
    checker = tree.nodes.new("ShaderNodeTexChecker")
    checker.inputs["Scale"].default_value = 16.0
    tree.links.new(coords.outputs["Generated"], checker.inputs["Vector"])
    tree.links.new(noise.outputs["Color"], checker.inputs["Color1"])
    checker.inputs["Color2"].default_value = (0.08, 0.1, 0.3, 1)
    tree.links.new(checker.outputs["Color"], bsdf.inputs["Base Color"])
    rough = tree.nodes.new("ShaderNodeTexNoise")
    rough.inputs["Scale"].default_value = 30.0
    tree.links.new(coords.outputs["Generated"], rough.inputs["Vector"])
    tree.links.new(rough.outputs["Fac"], bsdf.inputs["Roughness"])
    return mat, tree, bsdf


def lit_scene(res, samples, glass=False, emitter=False, volume=False, sss=False, denoise=False):
    """Test 5's kind of scene: sun + sky, 4 bounces, a textured Principled ground and a
    metallic ball under a perspective camera; optionally a glass ball, an emitting ball
    (Emission-only material) and a volume cube."""
    import math

    import bpy

    scene = cycles_scene((res, res), samples=samples, bounces=4, denoise=denoise)
    world = bpy.data.worlds.new("sky")
    scene.world = world
    if world.node_tree is None:
        world.use_nodes = True
    wt = world.node_tree
    wt.nodes.clear()
    sky = wt.nodes.new("ShaderNodeTexSky")
    bg = wt.nodes.new("ShaderNodeBackground")
    bg.inputs["Strength"].default_value = 0.08
    out = wt.nodes.new("ShaderNodeOutputWorld")
    wt.links.new(sky.outputs[0], bg.inputs["Color"])
    wt.links.new(bg.outputs[0], out.inputs["Surface"])
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.energy = 1.2
    sun.data.angle = math.radians(2.0)
    sun.rotation_euler = (math.radians(50), 0, math.radians(30))
    scene.collection.objects.link(sun)
    cam = camera(scene, location=(0, -7, 3.2))
    direction = (0 - 0, 0 - -7, 0.7 - 3.2)
    cam.rotation_euler = (math.atan2(math.hypot(direction[0], direction[1]), -direction[2]), 0, 0)
    ground, _, _ = textured_ground_material()
    g = plane(scene, ground, size=24.0, name="ground")
    g.data.update()
    metal, _, _ = principled("metal", (0.9, 0.75, 0.5, 1), metallic=1.0, roughness=0.15)
    sphere(scene, metal, radius=1.0, location=(-0.4, 0, 1.0), name="metal_ball")
    if glass:
        mat, _, _ = principled("glass", (1, 1, 1, 1), roughness=0.0, transmission=1.0)
        sphere(scene, mat, radius=0.6, location=(1.6, -1.0, 0.6), name="glass_ball")
    if emitter:
        mat, _, _ = emission_material("emitter", (1.0, 0.4, 0.1, 1), strength=4.0)
        sphere(scene, mat, radius=0.35, location=(-2.2, -1.2, 0.35), name="emitter_ball")
    if sss:
        mat, _, bsdf = principled("skin", (0.8, 0.5, 0.4, 1), roughness=0.4)
        bsdf.inputs["Subsurface Weight"].default_value = 1.0
        sphere(scene, mat, radius=0.45, location=(0.9, -2.2, 0.45), name="sss_ball")
    if volume:
        mat, tree, out = material("fog")
        vol = tree.nodes.new("ShaderNodeVolumePrincipled")
        vol.inputs["Density"].default_value = 0.6
        tree.links.new(vol.outputs[0], out.inputs["Volume"])
        box = bpy.data.meshes.new("fog")
        s = 0.7
        verts = [(x, y, z) for x in (-s, s) for y in (-s, s) for z in (0, 2 * s)]
        faces = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
        box.from_pydata(verts, [], faces)
        box.materials.append(mat)
        obj = bpy.data.objects.new("fog", box)
        obj.location = (1.4, 3.0, 0)
        scene.collection.objects.link(obj)
        scene.cycles.volume_bounces = 1
    return scene


LIGHT_PASS_FLAGS = ["use_pass_diffuse_color", "use_pass_diffuse_direct", "use_pass_diffuse_indirect",
                    "use_pass_glossy_color", "use_pass_glossy_direct", "use_pass_glossy_indirect",
                    "use_pass_transmission_color", "use_pass_transmission_direct",
                    "use_pass_transmission_indirect", "use_pass_subsurface_color",
                    "use_pass_subsurface_direct", "use_pass_subsurface_indirect", "use_pass_emit",
                    "use_pass_environment"]


def enable_light_passes(layer, volume=True):
    for flag in LIGHT_PASS_FLAGS:
        setattr(layer, flag, True)
    if volume:
        layer.cycles.use_pass_volume_direct = True
        layer.cycles.use_pass_volume_indirect = True
