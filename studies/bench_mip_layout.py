# SPDX-License-Identifier: GPL-3.0-or-later
"""Which mip storage layout: one atlas EXR, one EXR per level, or a multi-part EXR?

Produced docs/mip-layout.md's table in "Measured". Rerun:
``python studies/bench_mip_layout.py --size 2048``.

For one texture's levels (``box_pyramid.build_levels``) this times, per layout and
compression: writing (OpenEXR, half, all threads), reading every level back
(OpenEXR), the bytes on disk, and OIIO TextureSystem point lookups (bilinear, zero
derivatives, as the shader fetches) at random texel centres of random levels,
checking that each lookup returns the stored texel. Prints a table for
docs/mip-layout.md. Run: ``python studies/bench_mip_layout.py [--size 2048]``.
"""

import argparse
import os
import tempfile
import time

import numpy as np
import OpenEXR
import OpenImageIO as oiio
import skimage.data

from timing import median_time

from ewa_texture_filter.core import box_pyramid, osl_atlas
from ewa_texture_filter.core.exr import _COMPRESSION


def make_levels(size):
    """Levels of a size x size linear RGB texture with image content and noise."""
    base = skimage.data.astronaut().astype(np.float32) / 255.0
    reps = -(-size // base.shape[0])
    image = np.repeat(np.repeat(base, reps, axis=0), reps, axis=1)[:size, :size]
    image = image ** 2.2 + np.random.default_rng(0).normal(0, 0.02, image.shape).astype(np.float32)
    return box_pyramid.build_levels(np.ascontiguousarray(image, dtype=np.float32))


def header(compression):
    return {"compression": _COMPRESSION[compression], "type": OpenEXR.scanlineimage}


def channels(array):
    return {"RGB": np.ascontiguousarray(array, dtype=np.float16)}


class Atlas:
    name = "atlas (1 file)"

    def __init__(self, folder, levels):
        self.path = os.path.join(folder, "atlas.exr")
        self.layout = osl_atlas.atlas_layout(levels[0].shape[1], levels[0].shape[0])
        self.atlas = osl_atlas.build_atlas(levels, "repeat", dtype=np.float16)

    def write(self, compression):
        OpenEXR.File(header(compression), channels(self.atlas)).write(self.path)

    def read(self):
        pixels = OpenEXR.File(self.path).channels()["RGB"].pixels
        return [pixels[y:y + h, x:x + w] for x, y, w, h in self.layout.rects]

    def size(self):
        return os.path.getsize(self.path)

    def lookup(self, ts, opt, level, i, j):
        x, y = self.layout.rects[level][:2]
        s = (x + i + 0.5) / self.layout.width
        t = (y + j + 0.5) / self.layout.height
        return ts.texture(self.path, opt, s, t, 0, 0, 0, 0, 3)


class Separate:
    name = "one file per level"

    def __init__(self, folder, levels):
        self.levels = levels
        self.paths = [os.path.join(folder, f"level{n}.exr") for n in range(len(levels))]

    def write(self, compression):
        for level, path in zip(self.levels, self.paths):
            OpenEXR.File(header(compression), channels(level)).write(path)

    def read(self):
        return [OpenEXR.File(path).channels()["RGB"].pixels for path in self.paths]

    def size(self):
        return sum(os.path.getsize(path) for path in self.paths)

    def lookup(self, ts, opt, level, i, j):
        h, w = self.levels[level].shape[:2]
        return ts.texture(self.paths[level], opt, (i + 0.5) / w, (j + 0.5) / h, 0, 0, 0, 0, 3)


class MultiPart:
    name = "multi-part EXR"

    def __init__(self, folder, levels):
        self.levels = levels
        self.path = os.path.join(folder, "multipart.exr")

    def write(self, compression):
        h, w = self.levels[0].shape[:2]
        window = (np.array([0, 0], np.int32), np.array([w - 1, h - 1], np.int32))
        parts = [OpenEXR.Part(dict(header(compression), displayWindow=window),
                              channels(level), f"level{n}")
                 for n, level in enumerate(self.levels)]
        OpenEXR.File(parts).write(self.path)

    def read(self):
        return [part.channels["RGB"].pixels for part in OpenEXR.File(self.path).parts]

    def size(self):
        return os.path.getsize(self.path)

    def lookup(self, ts, opt, level, i, j):
        # Parts must share one display window, and OIIO's s, t span the display
        # window: a smaller part is addressed in level-0 units.
        h, w = self.levels[0].shape[:2]
        opt.subimage = level
        return ts.texture(self.path, opt, (i + 0.5) / w, (j + 0.5) / h, 0, 0, 0, 0, 3)


def lookup_cost(layout, levels, count):
    """Seconds per TextureSystem lookup, cold (fresh cache) and warm, and the largest error."""
    ts = oiio.TextureSystem(shared=False)
    ts.attribute("automip", 0)
    opt = oiio.TextureOpt()
    opt.interpmode = oiio.InterpMode.Bilinear
    rng = np.random.default_rng(1)
    picks = rng.integers(0, len(levels), count)
    points = [(n, rng.integers(0, levels[n].shape[1]), rng.integers(0, levels[n].shape[0]))
              for n in picks]
    error = 0.0
    costs = []
    for _ in ("cold", "warm"):
        start = time.perf_counter()
        for n, i, j in points:
            value = layout.lookup(ts, opt, int(n), int(i), int(j))
            error = max(error, float(np.abs(np.asarray(value) - levels[n][j, i]).max()))
        costs.append((time.perf_counter() - start) / count)
    oiio.TextureSystem.destroy(ts)
    return costs, error


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--lookups", type=int, default=20000)
    parser.add_argument("--compressions", default="none,zip,zips,piz,rle")
    args = parser.parse_args()
    OpenEXR.set_global_thread_count(os.cpu_count())
    levels = make_levels(args.size)
    half_levels = [level.astype(np.float16).astype(np.float32) for level in levels]
    print(f"{args.size} x {args.size} RGB half, {len(levels)} levels; {os.cpu_count()} threads; "
          f"median of {args.repeats}; {args.lookups} TextureSystem lookups")
    print(f"{'layout':<20} {'compr.':<6} {'write s':>8} {'read s':>7} {'MB':>7} "
          f"{'files':>5} {'cold us':>8} {'warm us':>8} {'max err':>8}")
    with tempfile.TemporaryDirectory() as folder:
        for compression in args.compressions.split(","):
            for kind in (Atlas, Separate, MultiPart):
                layout = kind(folder, levels)
                write = median_time(lambda: layout.write(compression), args.repeats)
                read = median_time(layout.read, args.repeats)
                for got, want in zip(layout.read(), half_levels):
                    assert np.array_equal(got.astype(np.float32), want), "round trip differs"
                files = 1 if kind is not Separate else len(levels)
                (cold, warm), error = lookup_cost(layout, half_levels, args.lookups)
                print(f"{kind.name:<20} {compression:<6} {write:>8.3f} {read:>7.3f} "
                      f"{layout.size() / 1e6:>7.2f} {files:>5} {cold * 1e6:>8.2f} {warm * 1e6:>8.2f} "
                      f"{error:>8.1e}")


if __name__ == "__main__":
    main()
