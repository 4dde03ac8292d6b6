# SPDX-License-Identifier: GPL-3.0-or-later
"""Bake speed acceptance: our mip atlas bake against OIIO's make_texture, side by side.

Produced docs/mip-layout.md's table in "Bake speed". Rerun:
``python studies/bench_bake.py --size 2048`` and
``python studies/bench_bake.py --size 4096 --repeats 1 --compressions zips,none``.

Makes a 4096 x 4096 8-bit sRGB RGB PNG (skimage's astronaut upscaled, plus noise so
that it does not compress to nothing), then times, in this one process, the median of
``--repeats`` runs of:

- ``ImageBufAlgo.make_texture(MakeTxTexture, png, out.exr, config)``: reads the PNG,
  converts sRGB -> Linear Rec.709 (``maketx:incolorspace``/``outcolorspace``), builds
  a box-filtered mip pyramid, writes a tiled (64 x 64) half EXR with the given
  compression; all OIIO defaults otherwise (it also hashes the pixels, as we do).
- ``osl_atlas.bake_mip(png, out.exr, "repeat", dtype="half", compression=c)``: reads the PNG
  with OIIO, converts sRGB -> Linear Rec.709 with OIIO, exact area-average levels in
  NumPy, the gutter atlas, a scanline half EXR written by OpenEXR (file hash and pixel
  content hash included).

Acceptance: our time at most 1.5 x make_texture's. Run:
``python studies/bench_bake.py [--size 4096] [--compressions zip,zips,none]``.
"""

import argparse
import os
import tempfile

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import skimage.data

from timing import median_time

from ewa_texture_filter.core import osl_atlas


def make_source(path, size):
    """Write a size x size 8-bit RGB PNG with real image content plus noise."""
    base = skimage.data.astronaut()
    reps = -(-size // base.shape[0])
    image = np.repeat(np.repeat(base, reps, axis=0), reps, axis=1)[:size, :size]
    noise = np.random.default_rng(0).integers(-12, 13, image.shape, dtype=np.int16)
    image = np.clip(image.astype(np.int16) + noise, 0, 255).astype(np.uint8)
    out = oiio.ImageOutput.create(path)
    out.open(path, oiio.ImageSpec(size, size, 3, oiio.UINT8))
    out.write_image(image)
    out.close()


def make_texture(src, dst, compression):
    """OIIO's make_texture with settings comparable to our bake."""
    config = oiio.ImageSpec()
    config.set_format(oiio.HALF)
    config.attribute("compression", compression)
    config.attribute("maketx:incolorspace", "sRGB Encoded Rec.709 (sRGB)")
    config.attribute("maketx:outcolorspace", "Linear Rec.709 (sRGB)")
    config.attribute("maketx:filtername", "box")
    if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, src, dst, config):
        raise RuntimeError(oiio.geterror())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=4096)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--compressions", default="zip,zips,none")
    args = parser.parse_args()
    threads = os.cpu_count()
    OpenEXR.set_global_thread_count(threads)
    with tempfile.TemporaryDirectory() as folder:
        src = os.path.join(folder, "source.png")
        make_source(src, args.size)
        print(f"source: {args.size} x {args.size} RGB 8-bit PNG, "
              f"{os.path.getsize(src) / 1e6:.1f} MB; {threads} threads "
              f"(OIIO and OpenEXR); median of {args.repeats}")
        print(f"{'compression':<12} {'make_texture s':>14} {'MB':>7} "
              f"{'bake_mip s':>11} {'MB':>7} {'ratio':>6}")
        for compression in args.compressions.split(","):
            theirs = os.path.join(folder, f"maketx-{compression}.exr")
            ours = os.path.join(folder, f"mip-{compression}.exr")
            t_theirs = median_time(lambda: make_texture(src, theirs, compression), args.repeats)
            t_ours = median_time(
                lambda: osl_atlas.bake_mip(src, ours, "repeat", dtype="half",
                                           compression=compression),
                args.repeats)
            print(f"{compression:<12} {t_theirs:>14.3f} {os.path.getsize(theirs) / 1e6:>7.1f} "
                  f"{t_ours:>11.3f} {os.path.getsize(ours) / 1e6:>7.1f} "
                  f"{t_ours / t_theirs:>6.2f}")


if __name__ == "__main__":
    main()
