# SPDX-License-Identifier: GPL-3.0-or-later
"""Source images as textures: any file OpenImageIO reads, as scene-linear float32 with
alpha premultiplied, whole (``load_texture``) or in strips of rows (``SourceImage``,
which the OSL path's bake streams into its atlas); ``save_pixels`` for images that exist
only in memory.

Conventions: arrays are float32 H x W x C (C = 1, 3 or 4), row 0 = the file's top
row; texel (i, j) (column i, row j) has its centre at (i + 0.5, j + 0.5).
"""

import hashlib
import os
from dataclasses import dataclass

import numpy as np
import OpenImageIO as oiio

from . import exr
from .box_pyramid import strip_rows

#: Ways to read a file's alpha channel; ``None`` lets the file say.
ALPHA_MODES = ("straight", "premultiplied", "none")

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
#: What a texel holding a NaN or an infinity reads as (``finite_texels``); part of the
#: cache key, so atlases baked under another rule are baked again.
NON_FINITE_TEXELS = "transparent black"


class TextureError(ValueError):
    """A source image that cannot be used as a texture; the message names the file."""


def finite_texels(rows):
    """``rows`` (float32 n x W x C, as read: scene linear, alpha premultiplied) with every
    texel that holds a NaN or an infinity in any channel made transparent black (all its
    channels 0), and how many texels that was.

    One such texel would otherwise spread over every footprint and level touching it
    (NaN and inf survive any weighted sum). Zero is Cycles' own answer for a float file's
    NaN texel (its loader zeroes the texel), and its film zeroes an infinite channel, so
    no filtered pixel exceeds what Blender's read shows (docs/addon.md, "Non-finite
    texels"). Changes ``rows`` in place.
    """
    finite = np.isfinite(rows)
    if finite.all():  # the common case: one reduction over the whole strip, not per texel
        return rows, 0
    bad = ~finite.all(axis=2)
    count = int(np.count_nonzero(bad))
    if count:
        rows[bad] = 0.0
    return rows, count


@dataclass(frozen=True)
class Texture:
    """A texture ready for filtering: scene-linear, alpha premultiplied when present."""

    pixels: np.ndarray  #: float32 H x W x C, C in (1, 3, 4)
    path: str  #: the source file, absolute
    source_hash: str  #: SHA-256 of the source file's bytes
    colorspace: str  #: colour space the file was read as ("Raw": not converted)
    alpha: str  #: how the file's alpha was read: straight, premultiplied or none
    source_channels: int  #: channel count stored in the file
    non_finite_texels: int = 0  #: texels read as transparent black (``finite_texels``)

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


class SourceImage:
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
        self.non_finite_texels = 0  #: read so far as transparent black (``finite_texels``)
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

    def strips(self, rows=None):
        """Yield (first row, float32 rows x W x C) over the whole image, top first, ``rows``
        rows at a time (default: ``box_pyramid.strip_rows``)."""
        spec = self._spec
        step = rows or strip_rows(self.width, max(self.channels, self.source_channels))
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
            if native:  # each channel's codes looked up (``take``: faster than indexing)
                codes, rows = rows, np.empty(rows.shape[:2] + (self.channels,), dtype=np.float32)
                for k in range(self.channels):
                    rows[:, :, k] = self._table[k].take(codes[:, :, k])
            elif self._conversion is not None:
                rows = self._convert(rows)
            if self.channels == 4 and self.alpha == "straight":
                rows[:, :, :3] *= rows[:, :, 3:4]
            rows, bad = finite_texels(np.ascontiguousarray(rows, dtype=np.float32))
            self.non_finite_texels += bad
            yield y0, rows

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
    with exr.replacing(path, kind[pixels.dtype][1]) as temporary:
        if not buf.write(temporary):
            raise TextureError(f"{path}: cannot write ({_one_line(buf.geterror())})")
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
    RGBA. A texel holding a NaN or an infinity reads as transparent black
    (``finite_texels``; ``Texture.non_finite_texels`` counts them). Raises TextureError
    naming the file for anything that cannot be read.
    """
    with SourceImage(path, colorspace, ocio_config, alpha) as source:
        pixels = np.empty((source.height, source.width, source.channels), dtype=np.float32)
        for y0, rows in source.strips():
            pixels[y0:y0 + rows.shape[0]] = rows
    return Texture(pixels=pixels, path=source.path, source_hash=source.source_hash,
                   colorspace=source.colorspace, alpha=source.alpha,
                   source_channels=source.source_channels,
                   non_finite_texels=source.non_finite_texels)
