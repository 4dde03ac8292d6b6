# SPDX-License-Identifier: GPL-3.0-or-later
"""The README's main job: bake the defaults and compare filters on the embedded scene.

Scene: BENCHMARK.md's grazing plane, computed analytically (``core.synthetic``);
texture: scikit-image's brick photograph (shipped inside the package, no download).
Writes the default weight maps, the texture's mip atlas, three renders (point
sampling, EWA as the shader does it, the exact Gaussian-pixel reference), a
labelled side-by-side picture and the error table.
"""

import os
import time

import numpy as np
import OpenImageIO as oiio

from .core import constants, exact, kernels, mip, reference, synthetic, weightmap


def _save_png(path, linear):
    """Scene-linear grey or RGB array -> 8-bit sRGB PNG (atomically)."""
    encoded = np.where(linear <= 0.0031308, 12.92 * linear,
                       1.055 * np.power(np.clip(linear, 0.0031308, None), 1 / 2.4) - 0.055)
    pixels = np.clip(np.rint(encoded * 255.0), 0, 255).astype(np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    buf = oiio.ImageBuf(oiio.ImageSpec(pixels.shape[1], pixels.shape[0], pixels.shape[2],
                                       oiio.UINT8))
    buf.set_pixels(oiio.ROI(), pixels)
    temporary = path + ".tmp.png"
    if not buf.write(temporary):
        raise OSError(f"{path}: {buf.geterror()}")
    os.replace(temporary, path)


def _nmse(image, ref, mask):
    return float(((image - ref)[mask] ** 2).sum() / (ref[mask] ** 2).sum())


def _labelled_strip(images, labels, scale=2):
    """Images side by side, each upscaled ``scale`` times, with a caption bar."""
    tiles = []
    for image, label in zip(images, labels):
        big = np.repeat(np.repeat(image, scale, axis=0), scale, axis=1)
        bar = np.zeros((28, big.shape[1]))
        buf = oiio.ImageBuf(oiio.ImageSpec(bar.shape[1], bar.shape[0], 1, oiio.FLOAT))
        oiio.ImageBufAlgo.render_text(buf, 6, 20, label, 16, "", [1.0])
        tiles.append(np.vstack([buf.get_pixels(oiio.FLOAT)[:, :, 0], big]))
        tiles.append(np.full((tiles[-1].shape[0], 4), 0.02))
    return np.hstack(tiles[:-1])


def run(output_dir, image_size=256):
    os.makedirs(output_dir, exist_ok=True)
    started = time.perf_counter()
    kernel = kernels.gaussian()
    maps = {}
    for layout, size in (("1d", constants.DEFAULT_TABLE_SIZE), ("quarter", 128), ("2d", 256)):
        table = weightmap.bake(kernel, layout, size)
        path = os.path.join(output_dir, f"weights-gaussian-{layout}.exr")
        weightmap.save(table, path)
        maps[layout] = weightmap.load(path)
        print(f"baked {path}")

    from skimage import data
    source = os.path.join(output_dir, "brick.png")
    _save_png_u8(source, data.brick())
    atlas = os.path.join(output_dir, "brick-mip.exr")
    mip.bake_mip(source, atlas, "repeat", dtype="float")
    levels, meta = mip.read_mip(atlas)
    print(f"baked {atlas}: {meta['levels']} levels")

    view = synthetic.plane_view((image_size, image_size), (meta["width"], meta["height"]))
    mask = view.covered
    t0, J = view.t0[mask], view.J[mask]
    texture = levels[0].astype(np.float64)

    def paint(values):
        image = np.zeros(mask.shape)
        image[mask] = values[:, 0]
        return image

    cells = np.floor(t0).astype(np.int64)
    point = paint(texture[np.mod(cells[:, 1], meta["height"]), np.mod(cells[:, 0], meta["width"])])
    tick = time.perf_counter()
    ewa = paint(reference.mirror_filter(levels, t0, J, kernel, weights=maps["1d"]))
    ewa_seconds = time.perf_counter() - tick
    truth = paint(exact.exact_filter(texture, t0, J, sigma_px=constants.DEFAULT_SIGMA_PX))

    for name, image in (("point", point), ("ewa", ewa), ("reference", truth)):
        _save_png(os.path.join(output_dir, f"{name}.png"), image)
    strip = _labelled_strip([point, ewa, truth],
                            ["point sampled", "EWA (shader path)", "exact Gaussian pixel"])
    _save_png(os.path.join(output_dir, "side_by_side.png"), strip)

    print(f"\nNMSE against the exact Gaussian-pixel reference ({image_size}^2, "
          f"brick 512^2 tiled 8x, grazing plane):")
    print(f"| method | {' | '.join(synthetic.bands(view))} |")
    print("|---|" + "---|" * len(synthetic.bands(view)))
    for name, image in (("point sampling", point), ("EWA, 1D table", ewa)):
        errors = [f"{_nmse(image, truth, band):.2e}" for band in synthetic.bands(view).values()]
        print(f"| {name} | {' | '.join(errors)} |")
    print(f"\nEWA filtered {mask.sum()} lookups in {ewa_seconds:.1f} s (NumPy); "
          f"all done in {time.perf_counter() - started:.1f} s")
    print(f"pictures: {os.path.join(output_dir, 'side_by_side.png')}")


def _save_png_u8(path, pixels):
    buf = oiio.ImageBuf(oiio.ImageSpec(pixels.shape[1], pixels.shape[0], 1, oiio.UINT8))
    buf.set_pixels(oiio.ROI(), pixels[:, :, None])
    if not buf.write(path):
        raise OSError(f"{path}: {buf.geterror()}")
