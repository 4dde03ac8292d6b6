# SPDX-License-Identifier: GPL-3.0-or-later
"""The README's main job: Blender's own texture filtering against EWA, in Cycles.

Scene: BENCHMARK.md's grazing plane (a 20 x 20 plane with its UVs tiled 8 times, the
camera 1.2 above it, pitched 84 degrees), built in code; texture: scikit-image's brick
photograph (installed with scikit-image, no download), written as a linear float EXR
so that every method reads the same values. Cycles renders it at one sample per pixel
through the pixel centres (as BENCHMARK does): with the Image Texture node (Linear,
SVM), the same node with OSL shading (OpenImageIO's filter), and — after
``api.convert_scene`` and ``api.bake_scene``, exactly what an artist's scene goes
through — with the EWA node. The reference is the exact Gaussian-pixel integral of the
same analytic scene (``core.synthetic`` footprints, ``core.exact``).

Runs inside a bpy process with the add-on registered (``blender_cli.run_demo``).
Writes into the output folder: one PNG per method and the reference, a labelled
side-by-side picture, the error table (errors.md), brick.exr, and demo.blend with its
``ewa_textures/`` (the converted scene: open it in Blender to see the node).
"""

import os
import shutil
import tempfile
import time

import blf
import bpy
import imbuf
import numpy as np
import OpenImageIO as oiio

from . import api
from .blender_cli import (blender_output_hidden, progress_bar, render_frame, replacing, say,
                          write_frame)
from .cli import CliError
from .core import constants, exact, synthetic

#: BENCHMARK's grazing plane; the same numbers as tests/blender/scenes.py and the
#: defaults of ``core.synthetic.plane_view``.
CAMERA_LOCATION = (0.0, -10.5, 1.2)
CAMERA_ROTATION_DEG = (84.0, 0.0, 0.0)
PLANE_SIZE = 20.0
UV_TILES = 8.0
PRESET = "Production"
#: (file stem, caption) of the renders, in the order of the table and the picture.
METHODS = (("blender-svm", "Image Texture, Linear, SVM"),
           ("blender-osl", "Image Texture, Linear, OSL shading"),
           ("ewa", f"EWA Image Texture ({PRESET})"))
REFERENCE = ("exact", "exact Gaussian pixel")


def brick_texture(path):
    """scikit-image's brick photograph, decoded from sRGB, as a one-channel float EXR."""
    from skimage import data

    encoded = data.brick().astype(np.float64) / 255.0
    linear = np.where(encoded <= 0.04045, encoded / 12.92,
                      ((encoded + 0.055) / 1.055) ** 2.4).astype(np.float32)
    buf = oiio.ImageBuf(oiio.ImageSpec(linear.shape[1], linear.shape[0], 1, oiio.FLOAT))
    buf.set_pixels(oiio.ROI(), linear[:, :, None])
    _write_atomically(buf, path)
    return linear


def _write_atomically(buf, path):
    with replacing(path) as temporary:
        if not buf.write(temporary):
            raise OSError(f"{path}: {buf.geterror()}")


def build_scene(texture_path, resolution):
    """The grazing plane with an emissive Image Texture material, lit by nothing else."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.shading_system = False
    cycles.samples = 1
    cycles.use_denoising = False
    cycles.pixel_filter_type = "GAUSSIAN"
    cycles.filter_width = 0.01  # the ray through the pixel centre: EWA filters the pixel
    cycles.max_bounces = 0
    cycles.seed = 0
    scene.render.resolution_x = scene.render.resolution_y = resolution
    scene.render.resolution_percentage = 100
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"

    half = PLANE_SIZE / 2.0
    mesh = bpy.data.meshes.new("plane")
    mesh.from_pydata([(-half, -half, 0.0), (half, -half, 0.0), (half, half, 0.0),
                      (-half, half, 0.0)], [], [(0, 1, 2, 3)])
    uv = mesh.uv_layers.new(name="UVMap")
    for loop, corner in zip(uv.data, ((0, 0), (1, 0), (1, 1), (0, 1))):
        loop.uv = (corner[0] * UV_TILES, corner[1] * UV_TILES)
    plane = bpy.data.objects.new("plane", mesh)
    scene.collection.objects.link(plane)

    camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(camera)
    scene.camera = camera
    camera.location = CAMERA_LOCATION
    camera.rotation_euler = [np.radians(angle) for angle in CAMERA_ROTATION_DEG]

    material = bpy.data.materials.new("brick")
    if material.node_tree is None:
        material.use_nodes = True
    tree = material.node_tree
    tree.nodes.clear()
    coords = tree.nodes.new("ShaderNodeTexCoord")
    image = tree.nodes.new("ShaderNodeTexImage")
    image.image = bpy.data.images.load(texture_path)
    image.interpolation = "Linear"
    image.extension = "REPEAT"
    emission = tree.nodes.new("ShaderNodeEmission")
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(coords.outputs["UV"], image.inputs["Vector"])
    tree.links.new(image.outputs["Color"], emission.inputs["Color"])
    tree.links.new(emission.outputs[0], output.inputs[0])
    coords.location, image.location = (-500, 0), (-300, 0)
    emission.location, output.location = (0, 0), (200, 0)
    mesh.materials.append(material)
    return scene


def render_linear(scene, folder, name, verbose):
    """Render the scene; its scene-linear pixels (the first channel: the texture is grey)."""
    path = os.path.join(folder, f"{name}.exr")
    started = time.perf_counter()
    render_frame(scene, verbose)
    seconds = time.perf_counter() - started
    write_frame(scene, path)
    pixels = oiio.ImageBuf(path).get_pixels(oiio.FLOAT)
    return pixels[:, :, 0].astype(np.float64), seconds


def exact_reference(texture, view, progress, chunks=16):
    """The exact Gaussian-pixel integral at every covered pixel (0 elsewhere)."""
    covered = view.covered
    t0, J = view.t0[covered], view.J[covered]
    values = np.zeros(len(t0))
    bounds = np.linspace(0, len(t0), chunks + 1).astype(int)
    for k, (lo, hi) in enumerate(zip(bounds[:-1], bounds[1:])):
        progress(k / chunks, "exact reference")
        values[lo:hi] = exact.exact_filter(texture[:, :, None], t0[lo:hi], J[lo:hi],
                                           sigma_px=constants.DEFAULT_SIGMA_PX)[:, 0]
    image = np.zeros(covered.shape)
    image[covered] = values
    return image


def nmse(image, reference, mask):
    if not mask.any():
        return None
    return float(((image - reference)[mask] ** 2).sum() / (reference[mask] ** 2).sum())


def srgb(linear):
    """Scene-linear values -> sRGB-encoded display values in [0, 1]."""
    linear = np.clip(linear, 0.0, None)
    encoded = np.where(linear <= 0.0031308, 12.92 * linear,
                       1.055 * np.power(np.maximum(linear, 0.0031308), 1 / 2.4) - 0.055)
    return np.clip(encoded, 0.0, 1.0)


def save_png(path, display):
    """Display values (H x W grey, or H x W x C) -> 8-bit PNG, written atomically."""
    pixels = np.rint(np.clip(display, 0.0, 1.0) * 255.0).astype(np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    buf = oiio.ImageBuf(oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2],
                                       oiio.UINT8))
    buf.set_pixels(oiio.ROI(), pixels)
    _write_atomically(buf, path)


def caption(text, width, height=28):
    """``text`` in Blender's own UI font, as coverage in [0, 1] (OpenImageIO in Blender
    is built without FreeType, so Blender's font drawing writes the captions)."""
    buffer = imbuf.new((width, height))
    font = 0  # Blender's default font
    with blf.bind_imbuf(font, buffer):
        blf.size(font, 15)
        blf.color(font, 1.0, 1.0, 1.0, 1.0)
        blf.position(font, 8, 9, 0)
        blf.draw_buffer(font, text)
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "caption.png")
        imbuf.write(buffer, filepath=path)
        return oiio.ImageBuf(path).get_pixels(oiio.FLOAT)[:, :, 3]


def side_by_side(tiles, captions, rows, columns=2, gap=4):
    """Display-space images in a grid: the given ``rows`` of each (the plane, not the
    sky), enlarged (nearest pixel, so aliasing shows) to about 512 pixels, captioned."""
    scale = max(1, 512 // tiles[0].shape[1])
    cells = []
    for tile, text in zip(tiles, captions):
        big = np.repeat(np.repeat(tile[rows], scale, axis=0), scale, axis=1)
        cells.append(np.vstack([caption(text, big.shape[1]) * 0.95, big]))
    height, width = cells[0].shape
    lines = -(-len(cells) // columns)
    grid = np.full((lines * height + (lines - 1) * gap, columns * width + (columns - 1) * gap), 0.12)
    for k, cell in enumerate(cells):
        row, column = divmod(k, columns)
        grid[row * (height + gap):row * (height + gap) + height,
             column * (width + gap):column * (width + gap) + width] = cell
    return grid


def error_table(rows, bands, resolution):
    """The Markdown table the demo prints and writes."""
    lines = [f"NMSE against the exact Gaussian-pixel integral: grazing plane, {resolution}^2, "
             "1 sample per pixel, brick 512^2 tiled 8x; bands are pixels 4-20, 20-60 and "
             "over 60 rows below the horizon", "",
             "| method | " + " | ".join(bands) + " | render s |",
             "|---|" + "---|" * (len(bands) + 1)]
    for name, errors, seconds in rows:
        cells = " | ".join("—" if errors[b] is None else f"{errors[b]:.2e}" for b in bands)
        lines.append(f"| {name} | {cells} | {seconds:.2f} |")
    return "\n".join(lines) + "\n"


def docs_image_path():
    """docs/images/demo.png of the checkout this package lives in."""
    folder = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          "docs", "images")
    if not os.path.isdir(folder):
        raise CliError(f"--update-docs: {folder} does not exist (it works in a checkout)")
    return os.path.join(folder, "demo.png")


def _copy_atomically(source, destination):
    with replacing(destination) as temporary:
        shutil.copyfile(source, temporary)


def _save_blend(path, verbose):
    with blender_output_hidden(verbose):
        try:
            bpy.ops.wm.save_as_mainfile(filepath=path, relative_remap=True)
        except RuntimeError as error:
            raise CliError(f"{path}: cannot save: {str(error).strip()}") from None


def run(output_dir, resolution=256, update_docs=False, verbose=False):
    docs_image = docs_image_path() if update_docs else None
    started = time.perf_counter()
    output_dir = os.path.abspath(output_dir)
    os.makedirs(output_dir, exist_ok=True)
    bpy.context.preferences.filepaths.save_version = 0  # no demo.blend1 beside demo.blend
    blend = os.path.join(output_dir, "demo.blend")
    renders, rows = {}, []
    with tempfile.TemporaryDirectory() as work, progress_bar("demo") as bar:
        bar(0.0, "scene")
        texture = brick_texture(os.path.join(output_dir, "brick.exr"))
        scene = build_scene(os.path.join(output_dir, "brick.exr"), resolution)
        _save_blend(blend, verbose)  # bakes then go to //ewa_textures beside it

        bar(0.05, "Image Texture, SVM")
        renders["blender-svm"], seconds_svm = render_linear(scene, work, "svm", verbose)
        scene.cycles.shading_system = True
        bar(0.1, "Image Texture, OSL")
        renders["blender-osl"], seconds_osl = render_linear(scene, work, "osl", verbose)
        scene.cycles.shading_system = False  # convert switches it on, and remembers

        bar(0.15, "convert")
        try:
            converted = api.convert_scene(scene, preset=PRESET, report=None)
            if not converted:
                raise CliError("the demo scene's Image Texture node was not converted")
            report = api.bake_scene(scene, progress=lambda f, text: bar(0.2 + 0.1 * f, f"bake {text}"),
                                    report=None)
        except api.EWAError as error:
            raise CliError(str(error)) from None
        bar(0.3, "EWA")
        renders["ewa"], seconds_ewa = render_linear(scene, work, "ewa", verbose)
        _save_blend(blend, verbose)

        view = synthetic.plane_view((resolution, resolution), texture.shape[::-1],
                                    camera=CAMERA_LOCATION, pitch_deg=CAMERA_ROTATION_DEG[0],
                                    roll_deg=CAMERA_ROTATION_DEG[1], yaw_deg=CAMERA_ROTATION_DEG[2],
                                    plane_half=PLANE_SIZE / 2.0, tiles=UV_TILES)
        truth = exact_reference(texture.astype(np.float64), view,
                                lambda f, text: bar(0.35 + 0.6 * f, text))
        bar(0.95, "pictures")

    bands = synthetic.bands(view)
    inner = synthetic.interior(view.covered)
    for (stem, name), seconds in zip(METHODS, (seconds_svm, seconds_osl, seconds_ewa)):
        rows.append((name, {band: nmse(renders[stem], truth, mask & inner)
                            for band, mask in bands.items()}, seconds))
    pictures = [srgb(renders[stem]) for stem, _ in METHODS] + [srgb(truth)]
    for (stem, _), picture in zip(METHODS + (REFERENCE,), pictures):
        save_png(os.path.join(output_dir, f"{stem}.png"), picture)
    combined = os.path.join(output_dir, "side_by_side.png")
    plane_rows = np.flatnonzero(view.covered.any(axis=1))
    shown = slice(max(plane_rows[0] - 4, 0), plane_rows[-1] + 1) if len(plane_rows) else slice(None)
    save_png(combined, side_by_side(pictures, [name for _, name in METHODS + (REFERENCE,)], shown))
    table = error_table(rows, list(bands), resolution)
    with replacing(os.path.join(output_dir, "errors.md")) as temporary:
        with open(temporary, "w", encoding="utf-8") as handle:
            handle.write(table)
    if docs_image is not None:
        _copy_atomically(combined, docs_image)

    say(f"converted {len(converted)} Image Texture node(s); {len(report.baked)} file(s) baked, "
        f"{len(report.cached)} cached in {report.folder}")
    say("")
    say(table)
    say(f"pictures: {combined}" + (f" (and {docs_image})" if docs_image else ""))
    say(f"scene: {blend}; all done in {time.perf_counter() - started:.1f} s")
