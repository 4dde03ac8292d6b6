# SPDX-License-Identifier: GPL-3.0-or-later
"""Render lookup_decisions.osl for footprints given as face attributes of a grid.

    python decisions_job.py job.json

A grid of ``count`` x ``count`` faces over [-1, 1]^2 (face f at row f // count from the
top, column f % count) seen straight down by an orthographic camera at ``count * side``
pixels square, one sample: each face covers ``side`` x ``side`` pixels. Its inputs are
float face attributes (``attributes``: name -> path of a .npy of count^2 float32 values),
which the shader reads with getattribute(): bit for bit on every Blender, where a
texture() read interpolates on 5.2 (each is requested by an Attribute node, without
which Cycles exports no attribute to a Script node). ``shader_file`` is the shader's
source, ``parameters`` its other inputs; writes ``decisions.exr`` into ``out_dir``.
"""

import json
import os
import sys

import bpy
import job_scene
import numpy as np

if hasattr(bpy.utils, "expose_bundled_modules"):
    bpy.utils.expose_bundled_modules()


def grid(count):
    """The faces, top row first, each with a float attribute per input."""
    verts = [(-1.0 + 2.0 * i / count, 1.0 - 2.0 * j / count, 0.0)
             for j in range(count + 1) for i in range(count + 1)]
    row = count + 1
    faces = [(j * row + i, (j + 1) * row + i, (j + 1) * row + i + 1, j * row + i + 1)
             for j in range(count) for i in range(count)]
    mesh = bpy.data.meshes.new("footprints")
    mesh.from_pydata(verts, [], faces)
    obj = bpy.data.objects.new("footprints", mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def build(job):
    scene = job_scene.cycles_scene(job["count"] * job["side"], osl=True, filter_width=0.01)
    job_scene.camera(scene, (0.0, 0.0, 1.0), "ORTHO", ortho_scale=2.0)

    obj = grid(job["count"])
    mat = job_scene.empty_material("decisions")
    tree = mat.node_tree
    with open(job["shader_file"], encoding="utf-8") as handle:
        script = job_scene.script_node(tree, "lookup_decisions.osl", handle.read())
    for name, value in job["parameters"].items():
        script.inputs[name].default_value = value
    requests = None
    for name, path in job["attributes"].items():
        values = np.load(path).astype(np.float32)
        obj.data.attributes.new(name, "FLOAT", "FACE").data.foreach_set("value", values)
        node = tree.nodes.new("ShaderNodeAttribute")
        node.attribute_type = "GEOMETRY"
        node.attribute_name = name
        if requests is None:
            requests = node.outputs["Fac"]
            continue
        add = tree.nodes.new("ShaderNodeMath")
        tree.links.new(requests, add.inputs[0])
        tree.links.new(node.outputs["Fac"], add.inputs[1])
        requests = add.outputs[0]
    tree.links.new(requests, script.inputs["requests"])
    emission = tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(script.outputs["Color"], emission.inputs["Color"])
    tree.links.new(emission.outputs[0], output.inputs[0])
    obj.data.materials.append(mat)
    scene.render.filepath = os.path.join(job["out_dir"], "decisions.exr")


def main():
    with open(sys.argv[1], encoding="utf-8") as handle:
        job = json.load(handle)
    build(job)
    bpy.ops.render.render(write_still=True)


if __name__ == "__main__":
    main()
