# SPDX-License-Identifier: GPL-3.0-or-later
"""Memory and disk of the baked files, per path (issue 15's acceptance: an 8192² RGBA
texture bakes and renders within 16 GB of RAM).

Produced docs/addon.md's table in "Disk and memory". Rerun:
``.venv/bin/python studies/bake_memory.py`` (8192², about 3 minutes on 2 cores).

Writes a size x size 8-bit RGBA PNG (scikit-image's astronaut tiled, plus noise, alpha a
gradient), then, each in its own process so that its peak resident memory is its own:

- the node path's bake (``cache.ensure_node_atlas``: levels + level table), and the OSL
  path's (``cache.ensure_atlas``: the mip atlas), with their files' sizes against the
  PNG's and against the raw RGBA8 texels;
- a render through the public API of a plane with that texture (64², 1 sample; the
  process converts, bakes into its own folder and renders): the default preset (node
  path) and Reference (OSL script).

Prints one table; peak RSS from ``getrusage`` of each process.

    .venv/bin/python studies/bake_memory.py [--size 8192] [--skip-render]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

BAKE = r"""
import json, os, resource, sys, time
from ewa_texture_filter.core import cache, node_atlas
kind, source, folder = sys.argv[1:4]
start = time.perf_counter()
ensure = cache.ensure_node_atlas if kind == "nodes" else cache.ensure_atlas
asset = ensure(source, folder, "repeat")
seconds = time.perf_counter() - start
files = [asset.path] + ([node_atlas.table_path(asset.path)] if kind == "nodes" else [])
print("RESULT " + json.dumps({"seconds": seconds, "bytes": sum(os.path.getsize(f) for f in files),
                               "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}))
"""

RENDER = r"""
import json, math, os, resource, sys, time
import bpy
preset, source, out = sys.argv[1:4]
import ewa_texture_filter
ewa_texture_filter.register()
from ewa_texture_filter import api
bpy.ops.wm.read_homefile(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = 1
scene.render.resolution_x = scene.render.resolution_y = 64
camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
scene.collection.objects.link(camera)
scene.camera = camera
camera.location = (0.0, -10.5, 1.2)
camera.rotation_euler = (math.radians(84), 0.0, 0.0)
bpy.ops.mesh.primitive_plane_add(size=20)
plane = bpy.context.active_object
material = bpy.data.materials.new("m")
material.use_nodes = True
tree = material.node_tree
tree.nodes.clear()
output = tree.nodes.new("ShaderNodeOutputMaterial")
emission = tree.nodes.new("ShaderNodeEmission")
texture = tree.nodes.new("ShaderNodeTexImage")
texture.image = bpy.data.images.load(source)
tree.links.new(texture.outputs["Color"], emission.inputs["Color"])
tree.links.new(emission.outputs[0], output.inputs["Surface"])
plane.data.materials.append(material)
api.convert_scene(scene, preset=None if preset == "default" else preset, report=None)
api.bake_scene(scene, report=None)
scene.render.filepath = out
start = time.perf_counter()
bpy.ops.render.render(write_still=True)
print("RESULT " + json.dumps({"seconds": time.perf_counter() - start,
                               "path": scene.ewa_texture_filter.path,
                               "peak_gb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20}))
"""


def make_source(path, size, alpha=True):
    """A size x size RGBA PNG (RGB without ``alpha``): real content plus noise (so that it
    does not compress to nothing) and an alpha gradient."""
    import OpenImageIO as oiio
    import skimage.data
    base = skimage.data.astronaut()
    reps = -(-size // base.shape[0])
    rgb = np.tile(base, (reps, reps, 1))[:size, :size]
    noise = np.random.default_rng(0).integers(-12, 13, rgb.shape, dtype=np.int16)
    pixels = np.clip(rgb.astype(np.int16) + noise, 0, 255).astype(np.uint8)
    if alpha:
        gradient = np.broadcast_to(np.linspace(40, 255, size, dtype=np.float32)[None, :, None],
                                   (size, size, 1)).astype(np.uint8)
        pixels = np.concatenate([pixels, gradient], axis=2)
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(size, size, pixels.shape[2], oiio.UINT8))
    out.write_image(pixels)
    out.close()


def run(code, *args):
    done = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
    line = next((l for l in done.stdout.splitlines() if l.startswith("RESULT ")), None)
    if done.returncode != 0 or line is None:
        raise SystemExit(f"failed (exit {done.returncode}):\n{done.stderr[-3000:]}")
    return json.loads(line[len("RESULT "):])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=8192)
    parser.add_argument("--skip-render", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as folder:
        source = os.path.join(folder, "source.png")
        make_source(source, args.size)
        png, raw = os.path.getsize(source), args.size * args.size * 4
        print(f"source: {args.size}² RGBA 8-bit PNG, {png / 1e6:.0f} MB "
              f"({raw / 1e6:.0f} MB of raw texels)")
        print(f"{'step':<34} {'s':>7} {'peak RSS GB':>12} {'files MB':>9} {'× PNG':>6} {'× raw':>6}")
        for kind, label in (("nodes", "bake, node path (Fast, Production)"),
                            ("osl", "bake, OSL path (Reference)")):
            result = run(BAKE, kind, source, os.path.join(folder, "ewa_textures"))
            print(f"{label:<34} {result['seconds']:>7.1f} {result['peak_gb']:>12.2f} "
                  f"{result['bytes'] / 1e6:>9.0f} {result['bytes'] / png:>6.2f} "
                  f"{result['bytes'] / raw:>6.2f}")
        if args.skip_render:
            return
        for preset, label in (("default", "render 64², node path"), ("Reference", "render 64², OSL path")):
            result = run(RENDER, preset, source, os.path.join(folder, f"{preset}.png"))
            print(f"{label:<34} {result['seconds']:>7.1f} {result['peak_gb']:>12.2f}")


if __name__ == "__main__":
    main()
