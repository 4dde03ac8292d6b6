# SPDX-License-Identifier: GPL-3.0-or-later
"""Renders whose per-pixel mean the test compares with the exact filter of the shading.

    python shading_mean_job.py job.json

A plane seen straight down by an orthographic camera (``res``², Blackman-Harris 1.5),
its UVs tiled ``uv_tiles`` times over the frame, an Image Texture (Non-Color, Linear)
shaded non-linearly: Math POWER ``exponent`` into an Emission. Converted and baked
through the public API with ``preset`` (None: the default). Writes ``seed_<k>.exr`` (``spp``
samples, seed k, for k < ``seeds``), ``filtered.exr`` (the texture set to *colour* by
hand, 1 spp: the filtered value, then shaded) and ``result.json`` (the group's path at
``spp``). With ``frames``, instead of the seeds: ``frame_<f>.exr`` for frames 1 ..
``frames``, seed 0 animated (Cycles' "Animated Seed", as a user renders an animation).
"""

import importlib
import json
import os
import sys

import bpy
import job_scene

if hasattr(bpy.utils, "expose_bundled_modules"):
    bpy.utils.expose_bundled_modules()


def build(job):
    scene = job_scene.cycles_scene(job["res"])
    scene.cycles.use_adaptive_sampling = False
    scene.render.film_transparent = True
    job_scene.camera(scene, (0.0, 0.0, 5.0), "ORTHO", ortho_scale=2.0)  # the 2 x 2 plane fills it
    bpy.ops.mesh.primitive_plane_add(size=2)
    plane = bpy.context.active_object
    for loop in plane.data.uv_layers.active.data:
        loop.uv = (loop.uv[0] * job["uv_tiles"], loop.uv[1] * job["uv_tiles"])
    material = job_scene.empty_material("shaded")
    tree = material.node_tree
    image = tree.nodes.new("ShaderNodeTexImage")
    image.image = bpy.data.images.load(job["texture"])
    image.image.colorspace_settings.name = "Non-Color"
    image.interpolation = "Linear"
    power = tree.nodes.new("ShaderNodeMath")
    power.operation = "POWER"
    power.inputs[1].default_value = job["exponent"]
    emission = tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(image.outputs["Color"], power.inputs[0])
    tree.links.new(power.outputs[0], emission.inputs["Color"])
    tree.links.new(emission.outputs[0], output.inputs["Surface"])
    plane.data.materials.append(material)
    return scene


def main():
    with open(sys.argv[1], encoding="utf-8") as handle:
        job = json.load(handle)
    folder = job["out_dir"]
    addon = importlib.import_module("ewa_texture_filter")
    addon.register()
    api = importlib.import_module(".api", addon.__name__)
    scene = build(job)
    api.convert_scene(scene, preset=job.get("preset"), report=None)
    api.bake_scene(scene, report=None)
    scene.cycles.samples = job["spp"]
    info = api.scene_info(scene)["textures"][0]
    if job.get("frames"):
        scene.cycles.seed = 0
        scene.cycles.use_animated_seed = True
        for frame in range(1, job["frames"] + 1):
            scene.frame_set(frame)
            scene.render.filepath = os.path.join(folder, f"frame_{frame}.exr")
            bpy.ops.render.render(write_still=True)
    for seed in range(job["seeds"]):
        scene.cycles.seed = seed
        scene.render.filepath = os.path.join(folder, f"seed_{seed}.exr")
        bpy.ops.render.render(write_still=True)
    group = next(g for g in bpy.data.node_groups if g.name == info["group"])
    group.ewa_usage_mode = "colour"
    scene.cycles.samples = 1
    scene.render.filepath = os.path.join(folder, "filtered.exr")
    bpy.ops.render.render(write_still=True)
    result = {"path": info["path"], "usage": info["usage"],
              "filtered_path": api.scene_info(scene)["textures"][0]["path"]}
    with open(os.path.join(folder, "result.json"), "w", encoding="utf-8") as handle:
        json.dump(result, handle)


if __name__ == "__main__":
    main()
