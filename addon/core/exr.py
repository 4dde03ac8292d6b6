# SPDX-License-Identifier: GPL-3.0-or-later
"""EXR reading and writing with project metadata, atomically.

Every file this project writes carries a JSON metadata block under the header
attribute ``ewa:meta`` (kind, format version, parameters, content hash). Writes go
to a temporary file beside the target and are renamed into place, so a failed or
interrupted write never leaves a half-written file under the final name.
"""

import hashlib
import json
import os
import tempfile

import numpy as np
import OpenEXR

from . import constants

META_KEY = "ewa:meta"

_COMPRESSION = {
    "none": OpenEXR.NO_COMPRESSION,
    "zip": OpenEXR.ZIP_COMPRESSION,
    "zips": OpenEXR.ZIPS_COMPRESSION,
    "piz": OpenEXR.PIZ_COMPRESSION,
    "rle": OpenEXR.RLE_COMPRESSION,
}


class ExrError(ValueError):
    """A file that is not a readable, valid EXR of the expected kind."""


def content_hash(array):
    """SHA-256 of an array's shape, dtype and bytes: identifies baked content."""
    array = np.ascontiguousarray(array)
    digest = hashlib.sha256()
    digest.update(repr((array.shape, array.dtype.str)).encode())
    digest.update(memoryview(array).cast("B"))
    return digest.hexdigest()


def write(path, pixels, meta, compression="zip"):
    """Write ``pixels`` (H x W or H x W x C, float16/float32) with ``meta`` atomically.

    Channels are named Y, RGB or RGBA by count. ``meta`` must be JSON-serialisable;
    the format version and the pixel content hash are added to it.
    """
    pixels = np.ascontiguousarray(pixels)
    if pixels.dtype not in (np.float16, np.float32):
        raise ValueError(f"EXR pixels must be float16 or float32, got {pixels.dtype}")
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[2] not in (1, 3, 4) or min(pixels.shape[:2]) < 1:
        raise ValueError(f"cannot store an array of shape {pixels.shape} as an EXR image")
    names = {1: "Y", 3: "RGB", 4: "RGBA"}[pixels.shape[2]]
    channels = {names: pixels[:, :, 0] if names == "Y" else pixels}
    full_meta = dict(meta, format_version=constants.FORMAT_VERSION,
                     content_hash=content_hash(pixels))
    header = {
        "compression": _COMPRESSION[compression],
        "type": OpenEXR.scanlineimage,
        META_KEY: json.dumps(full_meta, sort_keys=True),
    }
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    os.makedirs(folder, exist_ok=True)
    handle, temporary = tempfile.mkstemp(prefix=".tmp-", suffix=".exr", dir=folder)
    os.close(handle)
    try:
        OpenEXR.File(header, channels).write(temporary)
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise
    return full_meta


def read(path, kind=None):
    """Read pixels (H x W x C, as stored) and metadata; refuse what is not ours.

    Raises ExrError naming the file and what is wrong: unreadable, no metadata,
    another kind, another format version, or pixels that do not match their hash.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ExrError(f"{path}: no such file")
    try:
        exr = OpenEXR.File(path)
        header = exr.header()
        channels = exr.channels()
    except Exception as error:  # OpenEXR raises a bare RuntimeError or others
        raise ExrError(f"{path}: not a readable EXR file ({error})") from None
    raw = header.get(META_KEY)
    if raw is None:
        raise ExrError(f"{path}: missing '{META_KEY}' metadata: not written by EWA Texture Filter")
    try:
        meta = json.loads(raw)
    except (TypeError, ValueError):
        raise ExrError(f"{path}: '{META_KEY}' metadata is not valid JSON") from None
    if not isinstance(meta, dict):
        raise ExrError(f"{path}: '{META_KEY}' metadata is not a JSON object")
    version = meta.get("format_version")
    if version != constants.FORMAT_VERSION:
        raise ExrError(f"{path}: format version {version!r} is not supported "
                       f"(this build reads version {constants.FORMAT_VERSION})")
    if kind is not None and meta.get("kind") != kind:
        raise ExrError(f"{path}: holds {meta.get('kind')!r} data, expected {kind!r}")
    if len(channels) != 1:
        raise ExrError(f"{path}: expected one channel group, found {sorted(channels)}")
    pixels = next(iter(channels.values())).pixels
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if content_hash(pixels) != meta.get("content_hash"):
        raise ExrError(f"{path}: pixels do not match their content hash (file changed or corrupt)")
    return pixels, meta
