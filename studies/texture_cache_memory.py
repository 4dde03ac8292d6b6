# SPDX-License-Identifier: GPL-3.0-or-later
"""Blender 5.2's texture cache against the add-on's atlas: memory, time and disk (issue 26).

A plane with one 2048² 8-bit sRGB RGB PNG (``bench.memory_command.make_source``'s
astronaut tiled + noise) under an emission shader, rendered at 128² by Cycles (CPU) from two
views (face-on, orthographic: 16 texels a pixel; grazing: ``bench memory``'s camera) at 1 and 16
spp, each render in its own bpy 5.2 process (so that its memory is its own), per arm:

- ``plain, cache off`` / ``plain, cache on`` / ``plain, cache + auto .tx``: the
  unconverted scene with 5.2's texture cache off, on as 5.2 ships it (no .tx file exists),
  and on with auto-generated mipmaps (the .tx files made by a first render, as a user's
  first F12 makes them; that render's seconds are printed with the files);
- ``EWA, ...``: the same three for the scene converted with the add-on (default preset,
  ``api.convert_scene`` + ``api.bake_scene``, then a plain render; in 5.2 the add-on
  bakes its tiled, mip-mapped form, which ``EWA, cache on`` streams);
- ``EWA, atlas tiled`` / ``EWA, atlas .tx``: cache on, the atlas image pointed (after the
  add-on's ``render_init``) at a tiled 64², one-level copy of the baked atlas EXR, and at
  OIIO's ``make_texture`` of it (tiled 64², mip-mapped, box, zip);
- ``EWA, atlas .tx poisoned``: that .tx with every mip level but 0 magenta: a render
  equal to the ``.tx`` one shows that the cache reads level 0 of the atlas only.

Each family of arms (plain, plain + auto .tx, EWA, EWA + auto .tx) has a folder of its
own with its own copy of the source and its own bake, so that the .tx files a cache arm
finds are its own family's: a .tx once made is used with auto-generate off too.

Columns: Cycles' peak device memory (render_stats "Mem:"); the render call's peak RSS
above the process's RSS before it (``renders_measure.peak_memory``), minus the same for
the untextured scene (emission constant, the same view, spp and cache setting); the
render call's wall seconds (a cold process: image loading included; noisy, one render);
the max abs difference and NMSE (``core.metrics.nmse``) of the render against the same
scene's cache-off render at the same view and spp. A second table lists the files on disk.
Every process's raw numbers go to ``results.json`` in the work folder.

Rerun (the driver needs NumPy, OpenImageIO and scikit-image, as this project's .venv has;
the bpy 5.2 processes get the add-on and the OpenEXR module the extension bundles for
Python 3.13 as ``bench memory``'s do: ``memory_command.bpy52_environment``)::

    .venv/bin/python studies/texture_cache_memory.py --bpy52 .venv-bpy52/bin/python \\
        [--res 128] [--size 2048] [--keep FOLDER]

About 3 minutes on 2 cores.
"""

import argparse
import json
import os
import subprocess
import tempfile

import numpy as np

from ewa_texture_filter.bench.memory_command import bpy52_environment, make_source
from ewa_texture_filter.core import exr
from ewa_texture_filter.core.metrics import nmse

SCENE = r"""
import json, math, os, sys
import bpy
folder, source, kind = sys.argv[1:4]
bpy.utils.expose_bundled_modules()
import ewa_texture_filter
ewa_texture_filter.register()
from ewa_texture_filter import api
bpy.ops.wm.read_homefile(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.use_denoising = False
scene.view_settings.view_transform = "Standard"
scene.render.image_settings.file_format = "OPEN_EXR"
scene.render.image_settings.color_depth = "32"
face = bpy.data.objects.new("face", bpy.data.cameras.new("face"))
face.data.type = "ORTHO"
face.data.ortho_scale = 20.0
face.location = (0.0, 0.0, 10.0)
grazing = bpy.data.objects.new("grazing", bpy.data.cameras.new("grazing"))
grazing.location = (0.0, -10.5, 1.2)
grazing.rotation_euler = (math.radians(84), 0.0, 0.0)
for camera in (face, grazing):
    scene.collection.objects.link(camera)
scene.camera = face
bpy.ops.mesh.primitive_plane_add(size=20)
plane = bpy.context.active_object
material = bpy.data.materials.new("m")
tree = material.node_tree
tree.nodes.clear()
output = tree.nodes.new("ShaderNodeOutputMaterial")
emission = tree.nodes.new("ShaderNodeEmission")
tree.links.new(emission.outputs[0], output.inputs["Surface"])
if kind == "untextured":
    emission.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1.0)
else:
    texture = tree.nodes.new("ShaderNodeTexImage")
    texture.image = bpy.data.images.load(source)
    tree.links.new(texture.outputs["Color"], emission.inputs["Color"])
plane.data.materials.append(material)
blend = os.path.join(folder, kind + ".blend")
bpy.ops.wm.save_as_mainfile(filepath=blend, relative_remap=True)
atlas = None
if kind == "converted":
    api.convert_scene(scene, report=None)
    api.bake_scene(scene, report=None)
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    textures = os.path.join(folder, "ewa_textures")
    atlas = next(os.path.join(textures, name) for name in sorted(os.listdir(textures))
                 if "-nodes-" in name and not name.endswith("-levels.exr"))
print("RESULT " + json.dumps({"blend": blend, "atlas": atlas}))
"""

RENDER = r"""
import json, os, resource, sys, time
import bpy
job = json.loads(sys.argv[1])
bpy.utils.expose_bundled_modules()
import ewa_texture_filter
ewa_texture_filter.register()
from ewa_texture_filter.bench.renders_measure import peak_memory
bpy.ops.wm.open_mainfile(filepath=job["blend"])
scene = bpy.context.scene
scene.camera = bpy.data.objects[job["camera"]]
scene.cycles.samples = job["spp"]
scene.render.resolution_x = scene.render.resolution_y = job["res"]
scene.render.use_texture_cache = job["cache"]
scene.render.use_auto_generate_texture_cache = job["auto"]
read = []

@bpy.app.handlers.persistent
def point_atlas(scene, depsgraph=None):
    # after the add-on's render_init (registered first) bound its atlas image
    for image in bpy.data.images:
        if image.name.startswith(".EWA atlas") and image.users:
            if job["atlas"]:
                image.filepath = job["atlas"]
            read.append(bpy.path.abspath(image.filepath))
bpy.app.handlers.render_init.append(point_atlas)
scene.render.filepath = job["out"]

def render():
    start = time.perf_counter()
    bpy.ops.render.render(write_still=True)
    return time.perf_counter() - start

seconds, device_mb, window_mb = peak_memory(render)
print("RESULT " + json.dumps({
    "seconds": seconds, "device_mb": device_mb, "window_mb": window_mb,
    "peak_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    "atlas_read": read,
    "bpy": bpy.app.version_string}))
"""

VIEWS = ("face", "grazing")
#: The folders of arms, and the scenes each holds (the textured one last).
FAMILIES = {"plain": ("untextured", "textured"), "plain_tx": ("textured",),
            "ewa": ("converted",), "ewa_tx": ("converted",)}
SPPS = (1, 16)
POISON = (1.0, 0.0, 1.0)


def run(python, env, code, *args):
    done = subprocess.run([python, "-c", code, *args], capture_output=True, text=True, env=env)
    line = next((l for l in done.stdout.splitlines() if l.startswith("RESULT ")), None)
    if done.returncode != 0 or line is None:
        raise SystemExit(f"a bpy 5.2 process failed (exit {done.returncode}):\n"
                         f"{done.stdout[-1500:]}\n{done.stderr[-3000:]}")
    return json.loads(line[len("RESULT "):])


def load(path):
    import OpenImageIO as oiio
    return oiio.ImageBuf(path).get_pixels(oiio.FLOAT).astype(np.float64)[..., :3]


def tiled_copy(atlas, out):
    """The atlas as a tiled (64², one level) half-float EXR."""
    import OpenImageIO as oiio
    buf = oiio.ImageBuf(atlas)
    buf.set_write_tiles(64, 64)
    buf.set_write_format(oiio.HALF)
    if not buf.write(out):
        raise SystemExit(f"{out}: {buf.geterror()}")


def make_tx(atlas, out):
    """OIIO's make_texture of the atlas: tiled 64², mip-mapped (box-filtered), half."""
    import OpenImageIO as oiio
    config = oiio.ImageSpec()
    config.tile_width = config.tile_height = 64
    config.attribute("maketx:filtername", "box")
    config.attribute("maketx:fixnan", "none")
    config.format = oiio.HALF
    if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, atlas, out, config):
        raise SystemExit(f"{out}: {oiio.geterror()}")


def poisoned_tx(tx, out):
    """``tx`` with every mip level but 0 filled with magenta: reads above level 0 show."""
    import OpenImageIO as oiio
    source = oiio.ImageInput.open(tx)
    writer = oiio.ImageOutput.create(out)
    level = 0
    while source.seek_subimage(0, level):
        spec = source.spec()
        pixels = source.read_image(0, 0, 0, spec.nchannels, oiio.HALF)
        if level:
            pixels = np.empty_like(pixels)
            pixels[...] = np.array(POISON + (1.0,) * (spec.nchannels - 3), np.float16)
        if not writer.open(out, spec, "create" if level == 0 else "appendmiplevel"):
            raise SystemExit(f"{out}: {writer.geterror()}")
        writer.write_image(pixels)
        level += 1
    writer.close()
    source.close()
    return level


def tx_files(folder):
    """(path, bytes) of every .tx under ``folder``."""
    return sorted((os.path.join(top, name), os.path.getsize(os.path.join(top, name)))
                  for top, _, names in os.walk(folder) for name in names if name.endswith(".tx"))


def megabytes(count):
    return f"{count / 1e6:.1f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bpy52", default=os.environ.get("EWA_BPY52_PYTHON"),
                        help="a Python with bpy 5.2 (default: $EWA_BPY52_PYTHON)")
    parser.add_argument("--res", type=int, default=128)
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--keep", help="work in this folder (kept) instead of a temporary one")
    args = parser.parse_args()
    if not args.bpy52 or not os.path.isfile(args.bpy52):
        parser.error("--bpy52 (or $EWA_BPY52_PYTHON) must name a Python with bpy 5.2")
    if args.keep:
        os.makedirs(args.keep, exist_ok=True)
        folder = args.keep
        study(args, folder)
    else:
        with tempfile.TemporaryDirectory() as folder:
            study(args, folder)


def study(args, folder):
    env = bpy52_environment(folder)
    # each family of arms in a folder of its own, with its own copy of the source (and its
    # own bake): the .tx files a cache arm finds are the ones its own family made
    blends, sources, atlases = {}, {}, {}
    for family, kinds in FAMILIES.items():
        sub = os.path.join(folder, family)
        os.makedirs(sub, exist_ok=True)
        sources[family] = os.path.join(sub, "source.png")
        if not os.path.isfile(sources[family]):
            make_source(sources[family], "rgb8", args.size)
        for kind in kinds:
            made = run(args.bpy52, env, SCENE, sub, sources[family], kind)
            blends[(family, kind)] = made["blend"]
            atlases[family] = made["atlas"] or atlases.get(family)
    atlas = atlases["ewa"]
    variants = os.path.join(folder, "ewa", "atlas_variants")
    os.makedirs(variants, exist_ok=True)
    tiled, tx, poisoned = (os.path.join(variants, name) for name in
                           ("atlas_tiled.exr", "atlas_make_texture.exr", "atlas_poisoned.exr"))
    tiled_copy(atlas, tiled)
    make_tx(atlas, tx)
    levels = poisoned_tx(tx, poisoned)

    # (label, family, cache, auto .tx, atlas file or None)
    arms = [("plain, cache off", "plain", False, False, None),
            ("plain, cache on", "plain", True, False, None),
            ("plain, cache + auto .tx", "plain_tx", True, True, None),
            ("EWA, cache off", "ewa", False, False, None),
            ("EWA, cache on", "ewa", True, False, None),
            ("EWA, cache + auto .tx", "ewa_tx", True, True, None),
            ("EWA, atlas tiled", "ewa", True, False, tiled),
            ("EWA, atlas .tx", "ewa", True, False, tx),
            ("EWA, atlas .tx poisoned", "ewa", True, False, poisoned)]
    renders = os.path.join(folder, "renders")
    os.makedirs(renders, exist_ok=True)

    def render(family, kind, view, spp, cache, auto, atlas_file, name):
        job = {"blend": blends[(family, kind)], "camera": view, "spp": spp, "res": args.res,
               "cache": cache, "auto": auto, "atlas": atlas_file,
               "out": os.path.join(renders, f"{name}-{view}-{spp}.exr")}
        result = run(args.bpy52, env, RENDER, json.dumps(job))
        result.update(job)
        raw.append(result)
        return result

    raw = []
    # first renders with auto-generated mipmaps: they write the .tx files
    made_by_first = {}
    for family in ("plain_tx", "ewa_tx"):
        kind = FAMILIES[family][-1]
        seconds = render(family, kind, "face", 1, True, True, None, f"first-{family}")["seconds"]
        made_by_first[family] = (seconds, tx_files(os.path.join(folder, family)))
    baseline = {(view, spp, cache): render("plain", "untextured", view, spp, cache, False, None,
                                           f"untextured-{int(cache)}")
                for view in VIEWS for spp in SPPS for cache in (False, True)}
    rows, bpy_version, atlas_reads = [], None, {}
    for view in VIEWS:
        for spp in SPPS:
            references = {}
            for label, family, cache, auto, atlas_file in arms:
                kind = FAMILIES[family][-1]
                result = render(family, kind, view, spp, cache, auto, atlas_file,
                                label.replace(", ", "-").replace(" ", "_").replace("+", ""))
                bpy_version = result["bpy"]
                base = baseline[(view, spp, cache)]
                image = load(result["out"])
                reference = references.setdefault(kind, image)  # the cache-off arm comes first
                if kind == "converted":
                    atlas_reads[(label, view, spp)] = (atlas_file, result["atlas_read"])
                rows.append((view, spp, label, result["device_mb"],
                             result["window_mb"] - base["window_mb"], result["seconds"],
                             f"{np.abs(image - reference).max():.2g}",
                             f"{nmse(image, reference):.2g}"))
    with open(os.path.join(folder, "results.json"), "w") as handle:
        json.dump(raw, handle, indent=1)

    print(f"bpy {bpy_version}, Cycles CPU, {args.res}², one {args.size}² 8-bit sRGB RGB PNG; "
          "one process per render")
    print()
    print("| view | spp | arm | Cycles Mem MB | render's peak RSS above untextured's MB "
          "| render s | max abs vs cache off | NMSE vs cache off |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for view, spp, label, device, rss, seconds, biggest, error in rows:
        print(f"| {view} | {spp} | {label} | {device:.1f} | {rss:.0f} | {seconds:.2f} "
              f"| {biggest} | {error} |")
    print()
    print("| files | MB |")
    print("|---|---:|")
    print(f"| source PNG | {megabytes(os.path.getsize(sources['plain']))} |")
    table = atlas[:-len(".exr")] + "-levels.exr"
    form = exr.read_meta(atlas)["file_form"]
    print(f"| EWA atlas + level table (the add-on's {form} form, half) "
          f"| {megabytes(os.path.getsize(atlas) + os.path.getsize(table))} |")
    for family, (seconds, files) in made_by_first.items():
        for path, size in files:
            print(f"| auto .tx: {os.path.basename(path).split('.0-')[0]}.tx, made by a first "
                  f"render of {seconds:.1f} s ({family}) | {megabytes(size)} |")
    print(f"| atlas tiled copy | {megabytes(os.path.getsize(tiled))} |")
    print(f"| atlas make_texture .tx ({levels} levels) | {megabytes(os.path.getsize(tx))} |")
    print()
    for (label, view, spp), (wanted, bound) in atlas_reads.items():
        if len(bound) != 1 or (wanted and bound != [wanted]):
            print(f"note: {label}, {view}, {spp} spp: the atlas images bound: {bound}")


if __name__ == "__main__":
    main()
