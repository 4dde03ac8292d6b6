# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench srgb``: does the converted material at one sample converge to what its own
Image Texture node converges to, for 8-bit sRGB textures?

Cycles keeps an 8-bit sRGB image encoded and decodes after its interpolation, so what
Blender's node converges to is the blend of *encoded* texels, decoded: darker than the
blend of decoded ones wherever neighbours differ. A plane seen straight down by an
orthographic camera (``--res``², Blackman-Harris 1.5, emission, no bounces), its UVs
tiled so that a pixel spans ``--scales`` texels; each texture kind as sRGB, as Non-Color
(the same file) and as its decoded texels in a float EXR (``SPACES``). Per case: NMSE of
the converted material at 1 spp and of Blender's node at 1 spp, both against Blender's
node (``--interpolation``) at ``--ref-spp`` (another seed), and the converted render's
mean against the reference's (docs/math.md §8, "What the levels are built from").

    python -m ewa_texture_filter bench srgb [--res 48] [--ref-spp 1024] [--kinds ...]
        [--scales ...] [--interpolation Linear] [--preset NAME] [--json PATH]
"""

import argparse
import json
import os
import sys
import tempfile

import numpy as np

from .progress import progress
from .tables import table

#: Texture kinds: high contrast (random colours, black text on white) and a photograph.
KINDS = ("random", "text", "brick")
#: Texels per pixel: magnified, near 1:1, minified.
SCALES = (0.5, 1.5, 4.0)
#: How the case reads its texture: the 8-bit file as sRGB, the same file as Non-Color
#: (the issue's control), and its decoded texels as a float EXR, Linear (the filter's own
#: error on the very values the sRGB file holds: its floor).
SPACES = ("sRGB", "Non-Color", "Linear float")


def texture(kind):
    """The kind's 8-bit RGB texels (H x W x 3 uint8, top row first)."""
    rng = np.random.default_rng(27)
    if kind == "random":
        return rng.integers(0, 256, size=(32, 32, 3), dtype=np.uint8)
    if kind == "text":
        from PIL import Image, ImageDraw
        image = Image.new("RGB", (64, 64), (255, 255, 255))
        draw = ImageDraw.Draw(image)
        for row, line in enumerate(("EWA tex", "filter", "sRGB 27", "levels", "Hamburg")):
            draw.text((2, 1 + 12 * row), line, fill=(0, 0, 0))
        return np.asarray(image, dtype=np.uint8)
    if kind == "brick":
        from skimage import data
        grey = data.brick()[:128, :128]
        return np.ascontiguousarray(np.repeat(grey[:, :, None], 3, axis=2))
    raise ValueError(f"unknown texture kind {kind!r}; choose from {', '.join(KINDS)}")


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="python -m ewa_texture_filter bench srgb",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--res", type=int, default=48, help="image side in pixels (48)")
    parser.add_argument("--ref-spp", type=int, default=1024,
                        help="samples of the reference, Blender's node (1024)")
    parser.add_argument("--kinds", default=",".join(KINDS),
                        help=f"comma list of {','.join(KINDS)} (all)")
    parser.add_argument("--scales", default=",".join(str(s) for s in SCALES),
                        help="comma list of texels per pixel (0.5,1.5,4)")
    parser.add_argument("--preset", default=None, help="EWA preset (the add-on's default)")
    parser.add_argument("--interpolation", default="Linear", choices=("Closest", "Linear", "Cubic"),
                        help="the Image Texture node's, converted and reference alike (Linear)")
    parser.add_argument("--json", metavar="PATH", help="write every number to PATH")
    args = parser.parse_args(argv)
    args.kinds = [kind.strip() for kind in args.kinds.split(",") if kind.strip()]
    for kind in args.kinds:
        if kind not in KINDS:
            parser.error(f"unknown kind {kind!r}; choose from {', '.join(KINDS)}")
    try:
        args.scales = [float(scale) for scale in args.scales.split(",")]
    except ValueError:
        parser.error(f"--scales: not a comma list of numbers: {args.scales!r}")
    if args.res < 4 or args.ref_spp < 1 or min(args.scales) <= 0:
        parser.error("--res needs 4 or more, --ref-spp 1 or more, --scales positive numbers")
    return args


def build(path, space, texels_per_pixel, width, res, spp, seed, interpolation="Linear"):
    """A plane beyond the edges of an orthographic ``res``² frame, its image ``path`` read as
    ``space``, tiled so that a pixel spans ``texels_per_pixel`` texels of a ``width``-wide
    texture; returns the scene."""
    import bpy

    from . import scenes
    scene = scenes.new_scene(res, spp, seed)
    scene.cycles.max_bounces = 0
    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.location = (0.0, 0.0, 5.0)
    camera.data.type = "ORTHO"
    camera.data.ortho_scale = 2.0
    mesh = bpy.data.meshes.new("plane")
    # twice the frame: no pixel's filter reaches past the plane's edge
    mesh.from_pydata([(-2, -2, 0), (2, -2, 0), (2, 2, 0), (-2, 2, 0)], [], [(0, 1, 2, 3)])
    tiles = 2.0 * texels_per_pixel * res / width
    layer = mesh.uv_layers.new()
    for loop, (u, v) in zip(layer.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = (u * tiles, v * tiles)
    plane = bpy.data.objects.new("plane", mesh)
    scene.collection.objects.link(plane)
    tree = scenes.new_material(plane)
    image = scenes.image_node(tree, path, interpolation, non_color=space == "Non-Color")
    if space == "Linear float":
        image.image.colorspace_settings.name = "Linear Rec.709"
    emission = tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(image.outputs["Color"], emission.inputs["Color"])
    tree.links.new(emission.outputs["Emission"], output.inputs["Surface"])
    return scene


def render(scene, path):
    import bpy

    from .renders_measure import load
    scene.render.filepath = path
    bpy.ops.render.render(write_still=True)
    return load(path)[:, :, :3]


def measure_case(folder, kind, space, texels_per_pixel, res, ref_spp, preset=None,
                 interpolation="Linear"):
    """{nmse, node_nmse, mean_ratio, min, reference_min} of one case (``measure``)."""
    from .. import api
    from ..core.metrics import nmse
    from ..core.source_image import load_texture, save_pixels
    pixels = texture(kind)
    path = os.path.join(folder, f"{kind}.png")
    if not os.path.exists(path):
        save_pixels(path, pixels)
    if space == "Linear float":
        path = os.path.join(folder, f"{kind}-decoded.exr")
        if not os.path.exists(path):
            save_pixels(path, load_texture(os.path.join(folder, f"{kind}.png")).pixels)
    width = pixels.shape[1]
    tag = f"{kind}-{space}-{texels_per_pixel:g}-{interpolation}"
    args = (path, space, texels_per_pixel, width, res)
    reference = render(build(*args, ref_spp, 1, interpolation),
                       os.path.join(folder, f"{tag}-ref.exr"))
    node = render(build(*args, 1, 0, interpolation), os.path.join(folder, f"{tag}-node.exr"))
    scene = build(*args, 1, 0, interpolation)
    api.convert_scene(scene, preset=preset, report=lambda *a: None)
    api.bake_scene(scene, report=lambda *a: None)
    converted = render(scene, os.path.join(folder, f"{tag}-ewa.exr"))
    return {"nmse": nmse(converted, reference), "node_nmse": nmse(node, reference),
            "mean_ratio": float(converted.mean() / reference.mean()),
            "min": float(converted.min()), "reference_min": float(reference.min())}


def measure(kinds, scales, res, ref_spp, preset=None, folder=None, interpolation="Linear"):
    """{(kind, scale, space): case} over every case; the add-on registered, its cache in a
    folder of its own."""
    from .. import preferences
    with tempfile.TemporaryDirectory(prefix="ewa-srgb-") as temporary:
        folder = folder or temporary
        preferences.get().cache_folder = os.path.join(folder, "baked")
        results = {}
        for kind in kinds:
            for scale in scales:
                for space in SPACES:
                    progress(f"{kind}, {scale:g} texels per pixel, {space}")
                    results[kind, scale, space] = measure_case(
                        folder, kind, space, scale, res, ref_spp, preset, interpolation)
        return results


def report(results, args, out):
    import bpy
    out.write(f"bpy {bpy.app.version_string}; {args.res}², Blackman-Harris 1.5, emission; "
              f"NMSE against Blender's node ({args.interpolation}) at {args.ref_spp} spp, "
              "another seed\n\n")
    rows = []
    for kind in args.kinds:
        for scale in args.scales:
            srgb, data, floor = (results[kind, scale, space] for space in SPACES)
            rows.append([kind, f"{scale:g}", f"{srgb['nmse']:.2e}", f"{data['nmse']:.2e}",
                         f"{srgb['nmse'] / data['nmse']:.2f}", f"{floor['nmse']:.2e}",
                         f"{srgb['nmse'] / floor['nmse']:.2f}",
                         f"{100 * (srgb['mean_ratio'] - 1):+.2f} %",
                         f"{100 * (data['mean_ratio'] - 1):+.2f} %",
                         f"{srgb['node_nmse']:.2e}"])
    out.write(table(["texture", "texels/px", "EWA 1 spp, sRGB", "EWA, Non-Color",
                     "sRGB / Non-Color", "EWA, decoded float", "sRGB / float",
                     "mean, sRGB", "mean, Non-Color", "node 1 spp, sRGB"], rows) + "\n")


def main(argv):
    args = parse_args(argv)
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    from .. import register
    register()
    results = measure(args.kinds, args.scales, args.res, args.ref_spp, args.preset,
                      interpolation=args.interpolation)
    report(results, args, sys.stdout)
    if args.json:
        rows = [dict(kind=kind, texels_per_pixel=scale, space=space,
                     interpolation=args.interpolation, **case)
                for (kind, scale, space), case in results.items()]
        with open(args.json + ".partial", "w", encoding="utf-8") as handle:
            json.dump({"res": args.res, "ref_spp": args.ref_spp, "bpy": bpy.app.version_string,
                       "cases": rows}, handle, indent=1)
        os.replace(args.json + ".partial", args.json)
    return 0
