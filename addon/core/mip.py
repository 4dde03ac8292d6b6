# SPDX-License-Identifier: GPL-3.0-or-later
"""Mip data for the OSL shader: exact area-average levels baked into one atlas EXR.

The shader fetches texel centres with plain bilinear ``texture()`` calls and does
wrapping itself (docs/mip-layout.md explains why: Blender 5.2 ignores texture()
options and OptiX wants one constant file name per call). So every level lives in a
single file, at a place the shader can compute from the level-0 size and the gutter
alone, and each level is framed by a gutter filled per wrap mode so that bilinear
fetches at the level's edges read what the wrap mode says.

Conventions: arrays are float32 H x W x C (C = 1, 3 or 4), row 0 = the file's top
row; texel (i, j) (column i, row j) has its centre at (i + 0.5, j + 0.5).
"""

import contextlib
import hashlib
import os
from dataclasses import dataclass

import numpy as np
import OpenEXR
import OpenImageIO as oiio

from . import constants, exr, udim
from .atlas import Layout, fill_gutter, pack_levels, place_level, tile_numbers, with_extra
from .footprint import level_sizes
from .wrap import WRAPS
from .wrap import check as check_wrap

#: Ways to read a file's alpha channel; ``None`` lets the file say.
ALPHA_MODES = ("straight", "premultiplied", "none")
#: Metadata kind of a baked atlas.
KIND = "mip-atlas"
#: Metadata kinds of a UDIM image's atlas (every baked tile's atlas in one file) and
#: of its tile table (where each tile's atlas stands in it).
TILES_KIND = "udim-atlas"
TABLE_KIND = "udim-table"
#: Default atlas compression; chosen by measurement (docs/mip-layout.md).
DEFAULT_COMPRESSION = "zips"

#: OIIO's built-in OCIO config names for Blender's colour-space names.
_BUILTIN_LINEAR = "Linear Rec.709 (sRGB)"
_BUILTIN_SRGB = "sRGB Encoded Rec.709 (sRGB)"
_ALIASES = {
    "srgb": _BUILTIN_SRGB,
    "linear": _BUILTIN_LINEAR,
    "linear rec.709": _BUILTIN_LINEAR,
    "non-color": "Raw",
    "raw": "Raw",
}
_FLOAT_TYPES = (oiio.FLOAT, oiio.HALF, oiio.DOUBLE)
#: Bytes of float32 pixels read, converted and reduced at a time (see ``strip_rows``).
STRIP_BYTES = 16 << 20


class TextureError(ValueError):
    """A source image that cannot be used as a texture; the message names the file."""


@dataclass(frozen=True)
class Texture:
    """A texture ready for filtering: scene-linear, alpha premultiplied when present."""

    pixels: np.ndarray  #: float32 H x W x C, C in (1, 3, 4)
    path: str  #: the source file, absolute
    source_hash: str  #: SHA-256 of the source file's bytes
    colorspace: str  #: colour space the file was read as ("Raw": not converted)
    alpha: str  #: how the file's alpha was read: straight, premultiplied or none
    source_channels: int  #: channel count stored in the file

    @property
    def height(self):
        return self.pixels.shape[0]

    @property
    def width(self):
        return self.pixels.shape[1]

    @property
    def channels(self):
        return self.pixels.shape[2]


def _file_hash(path):
    with open(path, "rb") as handle:
        return hashlib.file_digest(handle, "sha256").hexdigest()


def _color_config(path, ocio_config):
    if not ocio_config:
        return oiio.ColorConfig("")
    config = oiio.ColorConfig(os.fspath(ocio_config))
    error = config.geterror()
    if error or not os.path.isfile(ocio_config):
        raise TextureError(f"{path}: OCIO config {os.fspath(ocio_config)!r} cannot be used "
                           f"({error or 'no such file'})")
    return config


def _resolve_colorspace(path, name, config, builtin):
    """The config's name for ``name`` (Blender's names accepted), or TextureError."""
    if config.getColorSpaceIndex(name) >= 0:
        return config.resolve(name)
    alias = _ALIASES.get(name.lower())
    if alias is not None and config.getColorSpaceIndex(alias) >= 0:
        return config.resolve(alias)
    known = ", ".join(config.getColorSpaceNames())
    config_name = "OIIO's built-in OCIO config" if builtin else "the OCIO config"
    raise TextureError(f"{path}: unknown colour space {name!r} in {config_name} "
                       f"(known: {known})")


class _SourceImage:
    """An open source image, read as scene-linear float32 strips of rows, top first.

    Reading strip by strip keeps one strip of float pixels in flight instead of the
    whole image two or three times over (OIIO buffer, converted copy, NumPy copy):
    a 16384^2 RGB bake needs the atlas and level 1, not 12 bytes per texel channel.
    Use as a context manager; ``load_texture`` documents the conversions.
    """

    def __init__(self, path, colorspace=None, ocio_config=None, alpha=None):
        path = os.path.abspath(os.fspath(path))
        if alpha is not None and alpha not in ALPHA_MODES:
            raise TextureError(f"{path}: alpha mode {alpha!r} is not one of {ALPHA_MODES}")
        if not os.path.isfile(path):
            raise TextureError(f"{path}: no such file")
        if os.path.getsize(path) == 0:
            raise TextureError(f"{path}: file is empty (0 bytes)")
        self.path = path
        self.source_hash = _file_hash(path)
        hint = oiio.ImageSpec()
        hint.attribute("oiio:UnassociatedAlpha", 1)
        self._input = oiio.ImageInput.open(path, hint)
        if self._input is None:
            raise TextureError(f"{path}: cannot read image ({_one_line(oiio.geterror())})")
        try:
            self._configure(colorspace, ocio_config, alpha)
        except BaseException:
            self.close()
            raise

    def _configure(self, colorspace, ocio_config, alpha):
        path, spec = self.path, self._input.spec()
        self._spec = spec
        self.width, self.height = spec.width, spec.height
        if spec.deep or spec.depth > 1:
            raise TextureError(f"{path}: deep or volume images are not textures")
        channels = spec.nchannels
        if channels < 1 or channels > 4:
            raise TextureError(f"{path}: {channels} channels; textures need 1 to 4")
        self.source_channels = channels
        if channels not in (2, 4):
            mode = "none"
        elif alpha is not None:
            mode = alpha
        else:
            mode = "straight" if spec.get_int_attribute("oiio:UnassociatedAlpha", 0) else "premultiplied"
        self.alpha = mode
        self._select = None
        if channels == 2:
            self._select = [0] if mode == "none" else [0, 0, 0, 1]
        elif channels == 4 and mode == "none":
            self._select = [0, 1, 2]
        self.channels = len(self._select) if self._select else channels

        config = _color_config(path, ocio_config)
        if colorspace is None:
            colorspace = "Linear" if spec.format.basetype in _FLOAT_TYPES else "sRGB"
        source = _resolve_colorspace(path, colorspace, config, not ocio_config)
        target = (config.resolve(_BUILTIN_LINEAR) if not ocio_config
                  else config.getColorSpaceNameByRole("scene_linear") or source)
        is_data = source == config.getColorSpaceNameByRole("data") or source in ("Raw", "Non-Color")
        self.colorspace = source
        self._conversion = None
        if not is_data and not config.equivalent(source, target):
            self._conversion = (source, target, os.fspath(ocio_config) if ocio_config else "")
        self._table = self._code_table()

    def _code_table(self):
        """The converted value of every code of an 8/16-bit file, per channel, when the
        conversion treats each channel on its own; None otherwise.

        Looking codes up gives the very floats the conversion would (the table is that
        conversion, applied to OIIO's own float of each code), at a small part of its
        cost: OIIO converts 1-channel images pixel by pixel, a 16384^2 grey map in about
        a minute. Channel independence is checked on probes that pair every code with
        other codes in the other channels; a conversion mixing channels (another gamut)
        or un-premultiplying by alpha fails it and is applied to the pixels instead.
        """
        basetype = self._spec.format.basetype
        if (self._conversion is None or self.alpha == "premultiplied"
                or basetype not in (oiio.UINT8, oiio.UINT16)):
            return None
        count = 256 if basetype == oiio.UINT8 else 65536
        codes = np.arange(count)
        channels = range(self.channels)
        probes = [np.stack([codes] * self.channels, axis=1)]
        probes += [np.stack([np.roll(codes, shift * k) for k in channels], axis=1)
                   for shift in (1, count // 3 + 7)]

        def convert(probe):
            buf = oiio.ImageBuf(oiio.ImageSpec(count, 1, self.channels, basetype))
            stored = probe.astype(np.uint8 if count == 256 else np.uint16)
            buf.set_pixels(oiio.ROI.All, stored[None])
            return self._convert(buf.get_pixels(oiio.FLOAT).reshape(1, count, self.channels))[0]

        table = convert(probes[0])
        for probe in probes[1:]:
            if not np.array_equal(convert(probe), table[probe, list(channels)]):
                return None
        return np.ascontiguousarray(table.T)

    def strips(self):
        """Yield (first row, float32 rows x W x C) over the whole image, top first."""
        spec, step = self._spec, strip_rows(self.width, max(self.channels, self.source_channels))
        native = self._table is not None
        for y0 in range(0, self.height, step):
            y1 = min(y0 + step, self.height)
            rows = self._input.read_scanlines(0, 0, spec.y + y0, spec.y + y1, spec.z, 0,
                                              self.source_channels,
                                              spec.format if native else oiio.FLOAT)
            if rows is None or self._input.has_error:
                message = _one_line(self._input.geterror()) or "unknown error"
                raise TextureError(f"{self.path}: cannot read image ({message})")
            rows = rows.reshape(y1 - y0, self.width, self.source_channels)
            if self._select is not None:
                rows = rows[:, :, self._select]
            if native:
                rows = np.stack([self._table[k][rows[:, :, k]] for k in range(self.channels)],
                                axis=-1)
            elif self._conversion is not None:
                rows = self._convert(rows)
            if self.channels == 4 and self.alpha == "straight":
                rows[:, :, :3] *= rows[:, :, 3:4]
            yield y0, np.ascontiguousarray(rows, dtype=np.float32)

    def _convert(self, rows):
        """Colour-convert one strip with OCIO inside OIIO (a fresh buffer carries no
        unassociated flag, so "premultiplied" input is un-premultiplied around it)."""
        source, target, config = self._conversion
        buf = oiio.ImageBuf(oiio.ImageSpec(rows.shape[1], rows.shape[0], self.channels, oiio.FLOAT))
        buf.set_pixels(oiio.ROI.All, np.ascontiguousarray(rows))
        if not oiio.ImageBufAlgo.colorconvert(buf, buf, source, target,
                                              unpremult=self.alpha == "premultiplied",
                                              colorconfig=config) or buf.has_error:
            raise TextureError(f"{self.path}: colour conversion {source!r} -> {target!r} failed "
                               f"({_one_line(buf.geterror())})")
        return buf.get_pixels(oiio.FLOAT).reshape(rows.shape)

    def close(self):
        if self._input is not None:
            self._input.close()
            self._input = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _one_line(message):
    return message.strip().replace("\n", "; ")


def strip_rows(width, channels):
    """Rows per strip: about ``STRIP_BYTES`` of float32, and even, so that 2 x 2
    halving never splits a pair of rows between strips."""
    rows = STRIP_BYTES // (4 * width * channels)
    return max(2, rows - rows % 2)


def save_pixels(path, pixels):
    """Write pixels (H x W x C, top row first) as a plain image file, atomically: uint8
    as a PNG (so its bake reads the same codes a saved 8-bit image gives), float32 as an
    EXR. For pixels that exist only in memory (a generated or painted image)."""
    pixels = np.ascontiguousarray(pixels)
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 2, 3, 4) or min(pixels.shape[:2]) < 1:
        raise ValueError(f"cannot store pixels of shape {pixels.shape} as an image")
    kind = {np.dtype(np.uint8): (oiio.UINT8, ".png"), np.dtype(np.float32): (oiio.FLOAT, ".exr")}
    if pixels.dtype not in kind or not os.fspath(path).endswith(kind[pixels.dtype][1]):
        raise ValueError(f"{path}: uint8 pixels go to a .png, float32 ones to an .exr")
    height, width, channels = pixels.shape
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height, channels, kind[pixels.dtype][0]))
    buf.set_pixels(oiio.ROI.All, pixels)
    temporary = f"{os.fspath(path)}.tmp{kind[pixels.dtype][1]}"
    try:
        if not buf.write(temporary):
            raise TextureError(f"{path}: cannot write ({_one_line(buf.geterror())})")
        os.replace(temporary, path)
    finally:
        if os.path.exists(temporary):
            os.unlink(temporary)
    return os.fspath(path)


def image_size(path):
    """(width, height) of the image at ``path`` from its header (no pixels read)."""
    path = os.path.abspath(os.fspath(path))
    image = oiio.ImageInput.open(path) if os.path.isfile(path) else None
    if image is None:
        why = _one_line(oiio.geterror()) or "no such file"
        raise TextureError(f"{path}: cannot read image ({why})")
    try:
        return image.spec().width, image.spec().height
    finally:
        image.close()


def load_texture(path, colorspace=None, ocio_config=None, alpha=None):
    """Read any image OpenImageIO reads, as a scene-linear float32 texture.

    ``colorspace`` names the file's colour space in the OCIO config (OIIO's built-in
    one unless ``ocio_config`` gives a path); Blender's names "sRGB", "Linear",
    "Linear Rec.709", "Non-Color" are accepted too. ``None`` means: integer files
    (8/16-bit PNG, JPEG, TIFF) are sRGB, float files (EXR, HDR) are already linear.
    Pixels are converted to Linear Rec.709 (the built-in config) or to the given
    config's ``scene_linear`` role; "Raw"/"Non-Color" data is not converted.

    ``alpha`` says how to read the file's alpha: "straight" (colour not multiplied
    by alpha, as in PNG), "premultiplied" (as in EXR), "none" (drop the alpha
    channel); ``None`` takes what the file declares. The file is read unassociated
    (OIIO's ``oiio:UnassociatedAlpha`` hint: OIIO would otherwise premultiply
    sRGB-encoded 8-bit values before the colour conversion), converted, and then
    premultiplied in linear, which is what area averaging needs. Grey + alpha becomes
    RGBA. Raises TextureError naming the file for anything that cannot be read.
    """
    with _SourceImage(path, colorspace, ocio_config, alpha) as source:
        pixels = np.empty((source.height, source.width, source.channels), dtype=np.float32)
        for y0, rows in source.strips():
            pixels[y0:y0 + rows.shape[0]] = rows
    return Texture(pixels=pixels, path=source.path, source_hash=source.source_hash,
                   colorspace=source.colorspace, alpha=source.alpha,
                   source_channels=source.source_channels)


def _halve(level):
    """Exact area average when each axis has an even size or size 1 (cells nest).

    Pairs are added with plain slices: NumPy's multi-axis mean is ~5x slower here.
    """
    h, w, c = level.shape
    scale = 1.0
    if h > 1:
        pairs = level.reshape(h // 2, 2, w, c)
        level = pairs[:, 0] + pairs[:, 1]
        scale *= 0.5
    if w > 1:
        pairs = level.reshape(level.shape[0], w // 2, 2, c)
        level = pairs[:, :, 0] + pairs[:, :, 1]
        scale *= 0.5
    level *= np.float32(scale)
    return level


def _prefix(values, axis):
    """Integrals of the box reconstruction up to each texel boundary (float64)."""
    prefix = np.cumsum(values, axis=axis, dtype=np.float64)
    zero = np.zeros_like(prefix.take([0], axis=axis))
    return np.concatenate([zero, prefix], axis=axis)


def _area_reduce(values, prefix, n_out, axis):
    """Exact area average of box-reconstructed ``values`` along ``axis`` into n_out cells.

    Cell boundary b = i * n / n_out (in source texels) is split exactly in integers,
    k = floor(b) (at most n - 1) and f = b - k, so its integral is P[k] + f * v[k].
    """
    n = values.shape[axis]
    if n == n_out:
        return values
    i = np.arange(n_out + 1, dtype=np.int64)
    k = np.minimum(i * n // n_out, n - 1)
    f = (i * n - k * n_out) / n_out
    shape = [1, 1, 1]
    shape[axis] = n_out + 1
    integral = prefix.take(k, axis=axis) + f.reshape(shape) * values.take(k, axis=axis)
    return np.diff(integral, axis=axis) * (n_out / n)


def _nests(previous, size):
    """True when each cell of a level is a union of whole cells of the previous one:
    both sizes halve exactly or stay 1."""
    (pw, ph), (w, h) = previous, size
    return (pw == 1 or pw == 2 * w) and (ph == 1 or ph == 2 * h)


def _row_shares(first, count, height, h):
    """The cells of an h-row level that level-0 rows first .. first + count - 1 fall in.

    In units of 1 / h of a source row, row j spans [j h, (j + 1) h] and cell i spans
    [i H, (i + 1) H] (H = ``height``), so a row's share of a cell is an exact integer;
    a cell is at least one row tall, so a row lies in at most two cells. Returns
    (cells, weights), both (count, 2): the cell of each row and the next one, with
    weights share / H (the cell's average); the second weight is 0 when the row lies
    in one cell.
    """
    j = np.arange(first, first + count, dtype=np.int64)
    i = j * h // height
    inside = np.minimum((j + 1) * h, (i + 1) * height) - j * h
    cells = np.stack([i, np.minimum(i + 1, h - 1)], axis=1)
    return cells, np.stack([inside, h - inside], axis=1) / height


class _LevelBuilder:
    """Levels 1 and up of a texture whose level 0 arrives in strips of rows, top first.

    Level 0 is never needed whole: level 1 is built strip by strip (2 x 2 means, or
    exact area sums), and so is every level whose cells do not nest in the previous
    level's (those come from level 0 directly, as float64 sums of column-reduced
    rows); the nesting levels follow from level 1 at the end. A row's contributions
    are added in row order whatever the strips, so the result does not depend on
    how level 0 was cut.
    """

    def __init__(self, width, height, channels):
        self.sizes = level_sizes(width, height)
        self.width, self.height = width, height
        self._first = None
        self._sums = {}
        for number, (previous, (w, h)) in enumerate(zip(self.sizes, self.sizes[1:]), start=1):
            if not _nests(previous, (w, h)):
                self._sums[number] = np.zeros((h, w, channels), dtype=np.float64)
            elif number == 1:
                self._first = np.empty((h, w, channels), dtype=np.float32)

    def add(self, first_row, rows):
        """Take level-0 rows ``first_row`` .. (float32, n x W x C); strips must come in
        order, each but the last an even number of rows."""
        if self._first is not None:
            start = first_row // 2 if self.height > 1 else 0
            halved = _halve(rows)
            self._first[start:start + halved.shape[0]] = halved
        prefix = None
        for number, sums in self._sums.items():
            w, h = self.sizes[number]
            if w != self.width and prefix is None:
                prefix = _prefix(rows, axis=1)
            columns = _area_reduce(rows, prefix, w, axis=1)
            cells, weights = _row_shares(first_row, rows.shape[0], self.height, h)
            share = weights.ravel() > 0.0
            parts = (columns[:, None] * weights[:, :, None, None]).reshape((-1,) + sums.shape[1:])
            np.add.at(sums, cells.ravel()[share], parts[share])

    def finish(self):
        """Levels 1 .. 1 x 1 as float32 arrays (the builder is spent afterwards)."""
        levels = []
        for number in range(1, len(self.sizes)):
            if number in self._sums:
                levels.append(self._sums.pop(number).astype(np.float32))
            elif number == 1:
                levels.append(self._first)
                self._first = None
            else:
                levels.append(_halve(levels[-1]))
        return levels


def build_levels(pixels):
    """All mip levels of ``pixels`` (H x W x C float32), level 0 first, down to 1 x 1.

    Each level-L texel is the exact average of the box-reconstructed level 0 over its
    cell [i / W_L, (i + 1) / W_L] x [j / H_L, (j + 1) / H_L]; cells tile [0, 1]^2, so
    the values do not depend on the wrap mode. While sizes halve exactly (even or 1)
    a level is the 2 x 2 mean of the one before (cells nest); otherwise it is summed
    from level 0 with the fractional coverage of border texels taken exactly (column
    prefix sums per row, integer row shares). ``bake_mip`` computes the same levels
    from strips of the file without holding level 0.
    """
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    height, width, channels = pixels.shape
    builder = _LevelBuilder(width, height, channels)
    step = strip_rows(width, channels)
    for first_row in range(0, height, step):
        builder.add(first_row, pixels[first_row:first_row + step])
    return [pixels] + builder.finish()


def atlas_layout(width, height, gutter=constants.ATLAS_GUTTER):
    """The atlas placement, computable by the shader from W, H and the gutter g alone.

    Level 0's texel (0, 0) is at atlas pixel (g, g). Levels L >= 1 stand in a column
    to its right, top to bottom: x = W + 3g, y_1 = g, y_(L+1) = y_L + H_L + 2g. The
    atlas is W + W_1 + 4g wide and max(H + 2g, sum over L >= 1 of (H_L + 2g)) high
    (a 1 x 1 texture keeps an unused column, so the formula has no special case).
    """
    if width < 1 or height < 1 or gutter < 0:
        raise ValueError(f"bad atlas size {width} x {height} with gutter {gutter}")
    g = gutter
    rects = [(g, g, width, height)]
    x, y = width + 3 * g, g
    sizes = level_sizes(width, height)
    for w, h in sizes[1:]:
        rects.append((x, y, w, h))
        y += h + 2 * g
    atlas_width = width + (width + 1) // 2 + 4 * g
    atlas_height = max(height + 2 * g, y - g)
    return Layout(atlas_width, atlas_height, g, tuple(rects))


def build_atlas(levels, wrap, gutter=constants.ATLAS_GUTTER, dtype=np.float32):
    """The H_a x W_a x C atlas of ``levels`` with gutters per ``wrap``; unused area 0."""
    height, width = levels[0].shape[:2]
    return pack_levels(levels, atlas_layout(width, height, gutter), wrap, dtype)


def _check_bake(wrap, dtype):
    check_wrap(wrap)
    if dtype not in ("half", "float"):
        raise ValueError(f"dtype {dtype!r} is not 'half' or 'float'")
    if OpenEXR.global_thread_count() == 0:  # OpenEXR's default: compress on one thread
        OpenEXR.set_global_thread_count(os.cpu_count() or 1)


def _new_atlas(path, shape, dtype):
    try:
        return np.zeros(shape, dtype=np.float16 if dtype == "half" else np.float32)
    except MemoryError:
        raise TextureError(f"{path}: its {shape[1]} x {shape[0]} atlas needs more memory than "
                           f"this machine has") from None


def _promote(rows, channels):
    """Rows of 1 or 3 channels as ``channels`` (grey copied to RGB, opaque alpha added):
    the tiles of one UDIM atlas share its channel count."""
    have = rows.shape[2]
    if have == channels:
        return rows
    colour = np.repeat(rows, 3, axis=2) if have == 1 else rows
    if channels == 3:
        return colour
    return np.concatenate([colour, np.ones(rows.shape[:2] + (1,), dtype=rows.dtype)], axis=2)


def _bake_into(source, atlas, layout, wrap, channels, report):
    """Stream ``source``'s level 0 into ``atlas`` (an array or a view of a part of one)
    at ``layout``, build its levels from the strips, place them with their gutters;
    returns how many values the atlas could not hold (clamped). ``report(fraction)``
    hears how far level 0 is."""
    # What the atlas cannot hold (NaN, inf, beyond half range, e.g. a premultiplied
    # file whose colour exceeds its alpha) would poison every footprint it touches.
    limit = float(np.finfo(np.float16).max) if atlas.dtype == np.float16 else 1e30
    builder = _LevelBuilder(source.width, source.height, channels)
    x, y, width, height = layout.rects[0]
    clamped = 0
    for first_row, rows in source.strips():
        rows = _promote(rows, channels)
        bad = ~(np.abs(rows) <= limit)
        if bad.any():
            clamped += int(bad.sum())
            rows = np.clip(np.nan_to_num(rows, nan=0.0), -limit, limit)
        atlas[y + first_row:y + first_row + rows.shape[0], x:x + width] = rows
        builder.add(first_row, rows)
        report((first_row + rows.shape[0]) / height)
    fill_gutter(atlas, layout.rects[0], wrap, layout.gutter)
    for level, rect in zip(builder.finish(), layout.rects[1:]):
        place_level(atlas, level, rect, wrap, layout.gutter)
    return clamped


def bake_mip(path, out_path, wrap, colorspace=None, dtype="half",
             compression=DEFAULT_COMPRESSION, alpha=None, ocio_config=None,
             gutter=constants.ATLAS_GUTTER, progress=None, extra_meta=None):
    """Bake the mip atlas of the image at ``path`` into ``out_path`` (atomic write).

    ``dtype`` is "half" or "float"; ``progress`` (optional) is called with the
    fraction done, 0 to 1 (an exception raised by it stops the bake, and nothing is
    written). ``extra_meta`` adds JSON-serialisable entries to the metadata (the cache
    stores its key there); it may not override the bake's own. Returns the metadata
    written. Nothing is written when the source cannot be read (TextureError).

    Level 0 streams from the file into the atlas in strips of rows; the working
    memory beyond the atlas is level 1 and below in float32 (a third of level 0's
    float32 size; twice that as float64 sums for odd sizes) plus a few strips.
    """
    _check_bake(wrap, dtype)
    report = progress or (lambda fraction: None)
    report(0.0)
    with _SourceImage(path, colorspace, ocio_config, alpha) as source:
        layout = atlas_layout(source.width, source.height, gutter)
        meta = with_extra({
            "kind": KIND,
            "width": source.width,
            "height": source.height,
            "channels": source.channels,
            "levels": len(layout.rects),
            "gutter": gutter,
            "wrap": wrap,
            "colorspace": source.colorspace,
            "alpha": "premultiplied" if source.channels == 4 else "none",
            "source_alpha": source.alpha,
            "source": source.path,
            "source_hash": source.source_hash,
            "level_rects": [list(rect) for rect in layout.rects],
        }, extra_meta)
        atlas = _new_atlas(source.path, (layout.height, layout.width, source.channels), dtype)
        clamped = _bake_into(source, atlas, layout, wrap, source.channels,
                             lambda fraction: report(0.6 * fraction))
    report(0.7)
    meta["clamped_values"] = clamped
    written = exr.write(out_path, atlas, meta, compression=compression)
    report(1.0)
    return written


def bake_tiles(tiles, out_path, table_path, wrap, colorspace=None, dtype="half",
               compression=DEFAULT_COMPRESSION, alpha=None, ocio_config=None,
               gutter=constants.ATLAS_GUTTER, progress=None, extra_meta=None):
    """Bake the UDIM tiles ``tiles`` ({tile number: image path}) into one atlas EXR at
    ``out_path`` and their tile table at ``table_path``; returns the atlas metadata.

    Each tile's atlas is what ``bake_mip`` makes of its file (``atlas_layout``); they
    stand side by side as ``udim.pack`` places them, and the table (float32, written
    first) says where each one is and its level-0 size. Tiles share one channel count:
    the largest (grey becomes RGB, RGB gains an opaque alpha beside RGBA tiles). The
    other arguments are ``bake_mip``'s; ``extra_meta`` goes into both files.
    """
    _check_bake(wrap, dtype)
    numbers = tile_numbers(tiles)
    report = progress or (lambda fraction: None)
    report(0.0)
    with contextlib.ExitStack() as stack:
        sources = {number: stack.enter_context(_SourceImage(tiles[number], colorspace,
                                                            ocio_config, alpha))
                   for number in numbers}
        counts = {source.channels for source in sources.values()}
        channels = 4 if 4 in counts else 3 if 3 in counts else 1
        layouts = {number: atlas_layout(source.width, source.height, gutter)
                   for number, source in sources.items()}
        positions, (width, height) = udim.pack({number: (layout.width, layout.height)
                                                for number, layout in layouts.items()})
        atlas = _new_atlas(out_path, (height, width, channels), dtype)
        entries, described = {}, []
        for k, number in enumerate(numbers):
            source, layout, (x, y) = sources[number], layouts[number], positions[number]
            view = atlas[y:y + layout.height, x:x + layout.width]
            clamped = _bake_into(source, view, layout, wrap, channels,
                                 lambda fraction, k=k: report(0.7 * (k + fraction) / len(numbers)))
            entries[number] = (x, y, source.width, source.height)
            described.append({"number": number, "x": x, "y": y, "width": source.width,
                              "height": source.height, "levels": len(layout.rects),
                              "channels": source.channels, "colorspace": source.colorspace,
                              "source_alpha": source.alpha, "source": source.path,
                              "source_hash": source.source_hash, "clamped_values": clamped})
    report(0.75)
    table = exr.write(table_path, udim.table_pixels(entries),
                      with_extra({"kind": TABLE_KIND, "atlas": os.path.basename(out_path)},
                                     extra_meta), compression="zip")
    meta = with_extra({
        "kind": TILES_KIND,
        "width": width,
        "height": height,
        "channels": channels,
        "gutter": gutter,
        "wrap": wrap,
        "alpha": "premultiplied" if channels == 4 else "none",
        "tiles": described,
        "table": os.path.basename(table_path),
        "table_hash": table["content_hash"],
    }, extra_meta)
    written = exr.write(out_path, atlas, meta, compression=compression)
    report(1.0)
    return written


def level_rects(meta):
    """The (x, y, w, h) atlas rect of each level, recomputed from the metadata."""
    return atlas_layout(meta["width"], meta["height"], meta["gutter"]).rects


def read_mip(path):
    """Levels (float32 arrays, level 0 first) and metadata of a baked atlas.

    Raises exr.ExrError naming the file and what is wrong: not ours, another kind or
    version, corrupt pixels, or a layout that does not match the size it claims.
    """
    path = os.fspath(path)
    atlas, meta = exr.read(path, kind=KIND)
    for key in ("width", "height", "channels", "levels", "gutter"):
        value = meta.get(key)
        if not isinstance(value, int) or isinstance(value, bool) or value < (0 if key == "gutter" else 1):
            raise exr.ExrError(f"{path}: metadata {key!r} = {value!r} is not a valid count")
    if meta.get("wrap") not in WRAPS:
        raise exr.ExrError(f"{path}: metadata wrap {meta.get('wrap')!r} is not one of {WRAPS}")
    layout = atlas_layout(meta["width"], meta["height"], meta["gutter"])
    if meta["levels"] != len(layout.rects) or meta.get("level_rects") != [list(r) for r in layout.rects]:
        raise exr.ExrError(f"{path}: level rects in the metadata do not match the layout "
                           f"of a {meta['width']} x {meta['height']} texture")
    expected = (layout.height, layout.width, meta["channels"])
    if atlas.shape != expected:
        raise exr.ExrError(f"{path}: atlas is {atlas.shape}, the layout needs {expected}")
    levels = [atlas[y:y + h, x:x + w].astype(np.float32) for x, y, w, h in layout.rects]
    return levels, meta


def read_tile_table(path):
    """{tile number: (x, y, width, height)} of a baked tile table, and its metadata."""
    path = os.fspath(path)
    pixels, meta = exr.read(path, kind=TABLE_KIND)
    try:
        return udim.read_table(pixels), meta
    except ValueError as error:
        raise exr.ExrError(f"{path}: {error}") from None


def read_tiles(path):
    """Levels of every tile of a baked UDIM atlas ({tile number: levels, level 0
    first}) and its metadata. The tile table beside it must be the one baked with it
    and agree with the metadata; raises exr.ExrError naming the file and the fault."""
    path = os.fspath(path)
    atlas, meta = exr.read(path, kind=TILES_KIND)
    table_path = os.path.join(os.path.dirname(path), str(meta.get("table")))
    entries, table_meta = read_tile_table(table_path)
    if table_meta.get("content_hash") != meta.get("table_hash"):
        raise exr.ExrError(f"{path}: its tile table {table_path} was baked with another atlas")
    tiles = {}
    for tile in meta.get("tiles") or []:
        number = tile.get("number")
        layout = atlas_layout(tile["width"], tile["height"], meta["gutter"])
        if entries.get(number) != (tile["x"], tile["y"], tile["width"], tile["height"]):
            raise exr.ExrError(f"{path}: tile {number} is not where the tile table says")
        view = atlas[tile["y"]:tile["y"] + layout.height, tile["x"]:tile["x"] + layout.width]
        if view.shape[:2] != (layout.height, layout.width):
            raise exr.ExrError(f"{path}: tile {number}'s atlas reaches beyond the file")
        tiles[number] = [view[y:y + h, x:x + w].astype(np.float32) for x, y, w, h in layout.rects]
    if set(tiles) != set(entries):
        raise exr.ExrError(f"{path}: the tile table lists tiles {sorted(entries)}, the atlas "
                           f"{sorted(tiles)}")
    return tiles, meta
