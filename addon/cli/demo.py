# SPDX-License-Identifier: GPL-3.0-or-later
"""The README's main job: Blender's own texture filtering against EWA, in Cycles,
measured as a user renders.

Scene: BENCHMARK.md's grazing plane (a 20 x 20 plane with its UVs tiled 8 times, the
camera 1.2 above it, pitched 84 degrees), built in code; texture: scikit-image's brick
photograph (installed with scikit-image, no download), written as a linear float EXR
so that every method reads the same values. Cycles renders it with the settings a user
leaves alone: its default pixel filter (Blackman-Harris, 1.5 px), jittered samples,
no denoising, no adaptive sampling. What a pixel should be is then the scene's own
texture — its Image Texture node reads it Linear — integrated by that filter, so the
reference is that node (Linear, SVM) at ``REFERENCE_SPP`` samples, with another seed
than the measured renders; the EWA node reconstructs as the node it converted did.

The EWA node — after ``api.convert_scene`` and ``api.bake_scene``, exactly what an
artist's scene goes through — renders at one sample, where its kernel (the scene's own
pixel filter, set by the add-on's render handler) already integrates the pixel. Blender's
own filtering (the Image Texture node, Linear, with SVM and with OSL shading, where
OpenImageIO filters) gets the same render time: 1, 2, 4, ... samples, shown at the most
whose render is no slower than EWA's. SVM also climbs on, to ``REACH_SPP``, to find the
samples it needs to be as close to the reference as EWA. Every method renders once
before it is timed (shader compile, image load), and only the render call is timed.

Runs inside a bpy process with the add-on registered (``blender_commands.run_demo``).
Writes into the output folder: one PNG per method and the reference, a labelled
side-by-side picture, the denoised pair at ``DENOISED_SPP`` samples (denoised.png), the
error table (errors.md), brick.exr, and demo.blend with its
``ewa_textures/`` (the converted scene: open it in Blender to see the node).
"""

import os
import shutil
import tempfile
import time
from typing import NamedTuple

import blf
import bpy
import imbuf
import numpy as np
import OpenImageIO as oiio

from .. import api
from ..core import synthetic
from ..core.metrics import nmse
from .atomic import replacing
from .blender import render_frame, write_frame
from .console import blender_output_hidden, progress_bar, say
from .errors import CliError

#: BENCHMARK's grazing plane; the same numbers as tests/blender/scenes.py and the
#: defaults of ``core.synthetic.plane_view``.
CAMERA_LOCATION = (0.0, -10.5, 1.2)
CAMERA_ROTATION_DEG = (84.0, 0.0, 0.0)
PLANE_SIZE = 20.0
UV_TILES = 8.0
PRESET = "Production"
#: Seeds of the measured renders and of the reference (independent noise).
SEED, REFERENCE_SEED = 0, 1
REFERENCE_SPP = 4096
#: The equal-time ladders stop here even if EWA is slower still.
MAX_SPP = 4096
#: How far SVM climbs to be as close to the reference as EWA in REACH_BAND (at 256^2 it
#: gets there at 256 samples; the bound keeps the demo under a minute and a half if not).
REACH_SPP = 1024
REACH_BAND = "near-horizon"
#: The samples of the denoised pair: Blender's node and EWA (whose render above one
#: sample takes its colour from the exact one-sample texture pass), Cycles' denoiser on.
DENOISED_SPP = 16
#: (file stem, caption) of the renders, in the order of the table and the picture.
METHODS = (("blender-svm", "Image Texture, Linear, SVM"),
           ("blender-osl", "Image Texture, Linear, OSL shading"),
           ("ewa", f"EWA Image Texture ({PRESET})"))
REFERENCE = ("reference", "reference: Image Texture, Linear, SVM")


class Render(NamedTuple):
    """One measured render: samples per pixel, seconds of the render call, pixels."""

    spp: int
    seconds: float
    pixels: np.ndarray
    errors: dict  #: band -> NMSE against the reference (None for an empty band)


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
    """The grazing plane with an emissive Image Texture material, lit by nothing else;
    Cycles' pixel filter and sampling pattern stay at their defaults."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.engine = "CYCLES"
    cycles = scene.cycles
    cycles.device = "CPU"
    cycles.shading_system = False
    cycles.samples = 1
    cycles.use_adaptive_sampling = False
    cycles.use_denoising = False
    cycles.max_bounces = 0
    cycles.seed = SEED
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


def image_node(scene):
    """The plane's Image Texture node."""
    return next(node for node in scene.objects["plane"].data.materials[0].node_tree.nodes
                if node.bl_idname == "ShaderNodeTexImage")


def render_linear(scene, folder, name, verbose):
    """Render the scene; its scene-linear pixels (the first channel: the texture is grey)
    and the seconds of the render call alone."""
    path = os.path.join(folder, f"{name}.exr")
    started = time.perf_counter()
    render_frame(scene, verbose)
    seconds = time.perf_counter() - started
    write_frame(scene, path)
    pixels = oiio.ImageBuf(path).get_pixels(oiio.FLOAT)
    return pixels[:, :, 0].astype(np.float64), seconds


def reference_render(scene, folder, verbose):
    """The scene's texture integrated by its pixel filter: its own Image Texture node
    (Linear) at REFERENCE_SPP samples with the reference's seed."""
    scene.cycles.samples, scene.cycles.seed = REFERENCE_SPP, REFERENCE_SEED
    pixels, _ = render_linear(scene, folder, "reference", verbose)
    scene.cycles.samples, scene.cycles.seed = 1, SEED
    return pixels


def climb(scene, folder, stem, verbose, measure, enough):
    """Render at 1, 2, 4, ... samples (after a warm-up render at one) until ``enough``
    of the latest Render, or ``MAX_SPP``; returns the Renders."""
    scene.cycles.samples = 1
    render_linear(scene, folder, f"{stem}-warm-up", verbose)
    renders, spp = [], 1
    while True:
        scene.cycles.samples = spp
        pixels, seconds = render_linear(scene, folder, f"{stem}-{spp}", verbose)
        renders.append(Render(spp, seconds, pixels, measure(pixels)))
        if enough(renders[-1]) or spp >= MAX_SPP:
            return renders
        spp *= 2


def denoised(scene, folder, stem, verbose, measure):
    """A Render at ``DENOISED_SPP`` samples with Cycles' denoiser (OIDN) on, after a
    warm-up render; the scene's samples and denoiser are put back."""
    cycles = scene.cycles
    cycles.samples, cycles.use_denoising, cycles.denoiser = DENOISED_SPP, True, "OPENIMAGEDENOISE"
    cycles.denoising_use_gpu = False
    render_linear(scene, folder, f"{stem}-warm-up", verbose)
    pixels, seconds = render_linear(scene, folder, stem, verbose)
    cycles.samples, cycles.use_denoising = 1, False
    return Render(DENOISED_SPP, seconds, pixels, measure(pixels))


def equal_time(renders, seconds):
    """The render at the most samples that took no longer than ``seconds`` (the first
    render if none did)."""
    within = [render for render in renders if render.seconds <= seconds]
    return max(within, key=lambda render: render.spp) if within else renders[0]


def as_close(render, target):
    """True when ``render`` is as close to the reference as ``target`` in REACH_BAND."""
    return render.errors[REACH_BAND] <= target.errors[REACH_BAND]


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


def side_by_side(tiles, captions, rows, columns=2, gap=4, columns_shown=slice(None), width=512):
    """Display-space images (grey H x W or colour H x W x 3) in a grid: the given ``rows``
    and ``columns_shown`` of each (the plane, not the sky), enlarged (nearest pixel, so
    aliasing shows) to about ``width`` pixels, captioned."""
    tiles = [np.repeat(t[:, :, None], 3, axis=2) if t.ndim == 2 else t for t in tiles]
    colour = any(t.shape[2] == 3 and not (np.ptp(t, axis=2) == 0).all() for t in tiles)
    scale = max(1, width // tiles[0][rows, columns_shown].shape[1])
    cells = []
    for tile, text in zip(tiles, captions):
        big = np.repeat(np.repeat(tile[rows, columns_shown], scale, axis=0), scale, axis=1)
        label = np.repeat(caption(text, big.shape[1])[:, :, None] * 0.95, 3, axis=2)
        cells.append(np.vstack([label, big]))
    height, width = cells[0].shape[:2]
    lines = -(-len(cells) // columns)
    grid = np.full((lines * height + (lines - 1) * gap, columns * width + (columns - 1) * gap, 3),
                   0.12)
    for k, cell in enumerate(cells):
        row, column = divmod(k, columns)
        grid[row * (height + gap):row * (height + gap) + height,
             column * (width + gap):column * (width + gap) + width] = cell
    return grid if colour else grid[:, :, 0]


#: The false-colour ramp of the error maps (black, purple, red, orange, pale yellow) and
#: the relative errors its ends stand for (log scale).
ERROR_RAMP = np.array([(0.0, 0.0, 0.02), (0.35, 0.05, 0.45), (0.85, 0.2, 0.2),
                       (1.0, 0.65, 0.1), (1.0, 1.0, 0.85)])
ERROR_RANGE = (1e-3, 1.0)


def error_map(image, reference, mask):
    """|image - reference| per pixel over the reference's mean on the plane, in false
    colour on a log scale (ERROR_RANGE); the sky black."""
    scale = max(float(reference[mask].mean()), 1e-12) if mask.any() else 1.0
    error = np.abs(image - reference) / scale
    low, high = np.log10(ERROR_RANGE[0]), np.log10(ERROR_RANGE[1])
    colour = _ramp(np.clip((np.log10(np.maximum(error, 1e-30)) - low) / (high - low), 0.0, 1.0))
    colour[~mask] = 0.0
    return colour


def _ramp(t):
    """ERROR_RAMP's colour at ``t`` in [0, 1] (any shape; a colour axis appended)."""
    position = t * (len(ERROR_RAMP) - 1)
    index = np.minimum(position.astype(int), len(ERROR_RAMP) - 2)
    fraction = (position - index)[..., None]
    return ERROR_RAMP[index] * (1.0 - fraction) + ERROR_RAMP[index + 1] * fraction


def error_legend(height, width):
    """The ramp of ``error_map`` from left (ERROR_RANGE[0]) to right (ERROR_RANGE[1])."""
    row = _ramp(np.linspace(0.0, 1.0, width))
    return np.broadcast_to(row[None], (height, width, 3)).copy()


def detail_picture(equal_time_renders, one_spp_renders, truth, view, plane_rows):
    """Near the horizon, magnified: each method at equal render time and at one sample
    each, beside the reference, with false-colour maps of each one's error."""
    resolution = truth.shape[0]
    top = plane_rows[0] if len(plane_rows) else 0
    rows = slice(top, min(top + max(resolution // 8, 8), resolution))
    columns = slice(resolution // 4, resolution * 3 // 4)
    tiles, captions = [], []
    legend = error_legend(truth.shape[0], truth.shape[1])
    for label, renders in (("equal time", equal_time_renders), ("1 spp each", one_spp_renders)):
        for stem, name in METHODS:
            render = renders[stem]
            tiles.append(srgb(render.pixels))
            captions.append(f"{name.replace('Image Texture, ', '')}: {render.spp} spp ({label})")
        tiles.append(srgb(truth))
        captions.append(f"reference, {REFERENCE_SPP} spp")
        for stem, name in METHODS:
            tiles.append(error_map(renders[stem].pixels, truth, view.covered))
            captions.append(f"error, {renders[stem].spp} spp")
        tiles.append(legend)
        captions.append(f"error / mean: {ERROR_RANGE[0]:g} .. {ERROR_RANGE[1]:g} (log)")
    return side_by_side(tiles, captions, rows, columns=4, columns_shown=columns, width=384)


def error_table(rows, bands, resolution):
    """The Markdown table the demo prints and writes; ``rows`` are (method, spp or a
    note, seconds, NMSE by band)."""
    lines = [f"Grazing plane, {resolution}^2, Cycles CPU with its default pixel filter "
             "(Blackman-Harris 1.5 px); NMSE against the Image Texture node (Linear, SVM) at "
             f"{REFERENCE_SPP} samples, another seed; Blender's filtering at equal render "
             "time: the most samples (1, 2, 4, ...) whose render is no slower than EWA's one; "
             "render s: the render call alone, after a warm-up render; brick 512^2 tiled 8x; "
             "bands are pixels 4-20, 20-60 and over 60 rows below the horizon", "",
             "| method | spp | render s | " + " | ".join(bands) + " |",
             "|---|---|---|" + "---|" * len(bands)]
    for name, spp, seconds, errors in rows:
        cells = " | ".join("—" if errors[b] is None else f"{errors[b]:.2e}" for b in bands)
        lines.append(f"| {name} | {spp} | {seconds:.2f} | {cells} |")
    return "\n".join(lines) + "\n"


def docs_image_path():
    """docs/images/demo.png of the checkout this package lives in (addon/cli/demo.py)."""
    checkout = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    folder = os.path.join(checkout, "docs", "images")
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
    with tempfile.TemporaryDirectory() as work, progress_bar("demo") as bar:
        bar(0.0, "scene")
        texture = brick_texture(os.path.join(output_dir, "brick.exr"))
        scene = build_scene(os.path.join(output_dir, "brick.exr"), resolution)
        _save_blend(blend, verbose)  # bakes then go to //ewa_textures beside it
        view = synthetic.plane_view((resolution, resolution), texture.shape[::-1],
                                    camera=CAMERA_LOCATION, pitch_deg=CAMERA_ROTATION_DEG[0],
                                    roll_deg=CAMERA_ROTATION_DEG[1], yaw_deg=CAMERA_ROTATION_DEG[2],
                                    plane_half=PLANE_SIZE / 2.0, tiles=UV_TILES)
        inner = synthetic.interior(view.covered)
        bands = {band: mask & inner for band, mask in synthetic.bands(view).items()}

        bar(0.02, f"reference, {REFERENCE_SPP} spp")
        truth = reference_render(scene, work, verbose)

        def measure(pixels):
            return {band: nmse(pixels, truth, mask) if mask.any() else None
                    for band, mask in bands.items()}

        bar(0.4, "convert")
        try:
            converted = api.convert_scene(scene, preset=PRESET, report=None)
            if not converted:
                raise CliError("the demo scene's Image Texture node was not converted")
            report = api.bake_scene(scene, progress=lambda f, text: bar(0.4 + 0.1 * f, f"bake {text}"),
                                    report=None)
        except api.EWAError as error:
            raise CliError(str(error)) from None
        bar(0.5, "EWA, 1 spp")
        ewa, = climb(scene, work, "ewa", verbose, measure, lambda render: True)
        bar(0.52, f"EWA, {DENOISED_SPP} spp, denoised")
        ewa_denoised = denoised(scene, work, "ewa-denoised", verbose, measure)
        _save_blend(blend, verbose)
        api.revert_scene(scene, report=None)  # Blender's own node again, SVM
        bar(0.53, f"Image Texture, {DENOISED_SPP} spp, denoised")
        svm_denoised = denoised(scene, work, "svm-denoised", verbose, measure)

        bar(0.55, "Image Texture, SVM")
        svm = climb(scene, work, "svm", verbose, measure,
                    lambda render: render.seconds > ewa.seconds
                    and (as_close(render, ewa) or render.spp >= REACH_SPP))
        scene.cycles.shading_system = True
        bar(0.9, "Image Texture, OSL")
        osl = climb(scene, work, "osl", verbose, measure,
                    lambda render: render.seconds > ewa.seconds)
        bar(0.95, "pictures")

    picked = {"blender-svm": equal_time(svm, ewa.seconds),
              "blender-osl": equal_time(osl, ewa.seconds), "ewa": ewa}
    rows = [(name, picked[stem].spp, picked[stem].seconds, picked[stem].errors)
            for stem, name in METHODS]
    close = next((render for render in svm if as_close(render, ewa)), None)
    rows.append((f"{METHODS[0][1]}, as close as EWA ({REACH_BAND})",
                 close.spp if close else f"not reached by {svm[-1].spp}",
                 (close or svm[-1]).seconds, (close or svm[-1]).errors))
    rows += [(f"{METHODS[0][1]}, denoised", DENOISED_SPP, svm_denoised.seconds,
              svm_denoised.errors),
             (f"{METHODS[2][1]}, denoised (texture pass)", DENOISED_SPP, ewa_denoised.seconds,
              ewa_denoised.errors)]
    pictures = [srgb(picked[stem].pixels) for stem, _ in METHODS] + [srgb(truth)]
    captions = [f"{name} — {picked[stem].spp} spp, {picked[stem].seconds:.2f} s"
                for stem, name in METHODS] + [f"{REFERENCE[1]} — {REFERENCE_SPP} spp"]
    for (stem, _), picture in zip(METHODS + (REFERENCE,), pictures):
        save_png(os.path.join(output_dir, f"{stem}.png"), picture)
    combined = os.path.join(output_dir, "side_by_side.png")
    plane_rows = np.flatnonzero(view.covered.any(axis=1))
    shown = slice(max(plane_rows[0] - 4, 0), plane_rows[-1] + 1) if len(plane_rows) else slice(None)
    save_png(combined, side_by_side(pictures, captions, shown))
    pair = os.path.join(output_dir, "denoised.png")
    save_png(pair, side_by_side(
        [srgb(svm_denoised.pixels), srgb(ewa_denoised.pixels)],
        [f"{METHODS[0][1]} — {DENOISED_SPP} spp, denoised, {svm_denoised.seconds:.2f} s",
         f"EWA ({PRESET}) — {DENOISED_SPP} spp, denoised, {ewa_denoised.seconds:.2f} s"], shown))
    details = os.path.join(output_dir, "details.png")
    save_png(details, detail_picture(picked, {"blender-svm": svm[0], "blender-osl": osl[0],
                                              "ewa": ewa}, truth, view, plane_rows))
    table = error_table(rows, list(bands), resolution)
    with replacing(os.path.join(output_dir, "errors.md")) as temporary:
        with open(temporary, "w", encoding="utf-8") as handle:
            handle.write(table)
    if docs_image is not None:
        _copy_atomically(combined, docs_image)
        _copy_atomically(details, os.path.join(os.path.dirname(docs_image), "demo-details.png"))
        _copy_atomically(pair, os.path.join(os.path.dirname(docs_image), "demo-denoised.png"))

    say(f"converted {len(converted)} Image Texture node(s); {len(report.baked)} file(s) baked, "
        f"{len(report.cached)} cached in {report.folder}")
    say("")
    say(table)
    say(f"pictures: {combined}, {details}, {pair}" + (f" (and in {os.path.dirname(docs_image)})"
                                                  if docs_image else ""))
    say(f"scene: {blend}; all done in {time.perf_counter() - started:.1f} s")
