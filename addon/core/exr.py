# SPDX-License-Identifier: GPL-3.0-or-later
"""EXR reading and writing with project metadata, atomically.

Every file this project writes carries a JSON metadata block under the header
attribute ``ewa:meta`` (kind, format version, parameters, content hash). Writes go
to a temporary file beside the target and are renamed into place, so a failed or
interrupted write never leaves a half-written file under the final name.
"""

import contextlib
import hashlib
import json
import os
import struct
import tempfile

import numpy as np
import OpenEXR

from . import constants, threads

META_KEY = "ewa:meta"
#: What stands between a temporary file's target and its writer's pid (``temporary_prefix``).
TEMPORARY_MARK = ".tmp-"

#: EXR channel names by channel count (Y, RGB, RGBA: what Cycles reads as grey, colour,
#: colour and alpha).
_CHANNEL_NAMES = {1: "Y", 3: "RGB", 4: "RGBA"}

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
    with Batch() as batch:
        return batch.write(path, pixels, meta, compression)


class Batch:
    """Files written together: each to a temporary file beside it, all renamed into place
    when the ``with`` block ends well (in the order written), none when anything in it
    fails (the temporary files are removed). A bake of an atlas and its table thus
    leaves both files or neither: a full disk while the second is written leaves no
    stray first one."""

    def __init__(self):
        self._pending = []  # (temporary, path) in the order written

    def write(self, path, pixels, meta, compression="zip"):
        """``write``'s arguments; returns the metadata written. The file is in place once
        the batch ends."""
        pixels = np.ascontiguousarray(pixels)
        if pixels.dtype not in (np.float16, np.float32):
            raise ValueError(f"EXR pixels must be float16 or float32, got {pixels.dtype}")
        if pixels.ndim == 2:
            pixels = pixels[:, :, None]
        if pixels.ndim != 3 or pixels.shape[2] not in (1, 3, 4) or min(pixels.shape[:2]) < 1:
            raise ValueError(f"cannot store an array of shape {pixels.shape} as an EXR image")
        names = _CHANNEL_NAMES[pixels.shape[2]]
        channels = {names: pixels[:, :, 0] if names == "Y" else pixels}
        full_meta = dict(meta, format_version=constants.FORMAT_VERSION,
                         content_hash=content_hash(pixels))
        header = {
            "compression": _COMPRESSION[compression],
            "type": OpenEXR.scanlineimage,
            META_KEY: json.dumps(full_meta, sort_keys=True),
        }
        handle, temporary = self._temporary(path)
        os.close(handle)
        OpenEXR.File(header, channels).write(temporary)
        return full_meta

    def stream(self, path, width, height, channels, meta, tiled_compression=None):
        """A ``StreamedImage`` at ``path`` (a temporary file until the batch ends): an
        uncompressed half-float image written in pieces, for an atlas too large to hold
        whole; ``meta`` as the one ``finish`` will write, but for a few numbers. With
        ``tiled_compression``, ``finish`` makes it a tiled, mip-mapped file of that
        compression (``write_mipmapped``)."""
        handle, temporary = self._temporary(path)
        return StreamedImage(handle, width, height, channels, meta, temporary,
                             tiled_compression)

    def _temporary(self, path):
        """(open handle, name) of a new temporary file for ``path``, beside it, renamed into
        place when the batch ends well; readable as baked files are shared (render farms:
        mkstemp makes it private, 0600)."""
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        os.makedirs(folder, exist_ok=True)
        handle, temporary = tempfile.mkstemp(prefix=temporary_prefix(path), suffix=".exr",
                                             dir=folder)
        self._pending.append((temporary, path))
        os.chmod(temporary, 0o666 & ~_umask())
        return handle, temporary

    def __enter__(self):
        return self

    def __exit__(self, kind, error, traceback):
        placed = []
        try:
            if kind is None:
                for temporary, path in self._pending:
                    os.replace(temporary, path)
                    placed.append(path)
        except BaseException:
            for path in placed:  # all or none: a rename that failed takes the others back
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(path)
            raise
        finally:
            for temporary, _ in self._pending:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(temporary)
        return False


#: Tile side of the tiled files (``write_mipmapped``): what Blender 5.2's texture cache reads.
TILE = 64


def write_mipmapped(path, width, height, channels, bands, meta_json, compression):
    """A tiled (``TILE``²), mip-mapped float16 EXR at ``path`` of level 0 ``bands``
    ((first row, rows H x W x C float16) in order, ``TILE`` rows each but the last),
    ``meta_json`` its ``META_KEY`` attribute; the levels below 0 are zeros. Blender 5.2's
    texture cache streams only such a file in tiles (a scanline or an unmipped tiled one
    it loads whole), and a read without derivatives, which every atlas read of the node
    path is, takes level 0: the zeros are never read, and compress to nothing
    (docs/addon.md, "Disk and memory")."""
    import OpenImageIO as oiio
    out = oiio.ImageOutput.create(path)
    if out is None:
        raise ExrError(f"{path}: OpenImageIO cannot write EXR files ({oiio.geterror()})")

    def open_level(w, h, mode):
        spec = oiio.ImageSpec(w, h, channels, oiio.HALF)
        spec.tile_width = spec.tile_height = TILE
        spec.attribute("compression", compression)
        spec.attribute("textureformat", "Plain Texture")  # OpenImageIO: mip-mapped
        spec.attribute(META_KEY, meta_json)
        if not out.open(path, spec, mode):
            raise OSError(f"{path}: cannot write ({out.geterror()})")

    try:
        open_level(width, height, "create")
        for first, rows in bands:
            if not out.write_tiles(0, width, first, first + rows.shape[0], 0, 1, rows):
                raise OSError(f"{path}: cannot write ({out.geterror()})")
        w, h = width, height
        while (w, h) != (1, 1):
            w, h = max(1, w // 2), max(1, h // 2)
            open_level(w, h, "appendmiplevel")
            if not out.write_image(np.zeros((h, w, channels), dtype=np.float16)):
                raise OSError(f"{path}: cannot write ({out.geterror()})")
    finally:
        out.close()


#: Bytes left in a streamed image's header for the metadata to grow by before ``finish``.
_META_SLACK = 256
#: A streamed image of up to this many bytes is assembled in memory and written whole by
#: ``finish``: a write per channel row into a fresh file costs about 10 us (the file's
#: pages allocated a write at a time), 0.2 s for a 2048² RGB atlas's rows. A larger image
#: goes to its file row by row, never whole in memory.
_ASSEMBLED_BYTES = 128 << 20


class StreamedImage:
    """An uncompressed scanline EXR of float16 pixels written piece by piece, as
    ``Batch.write`` writes the same pixels uncompressed (``content_hash`` over them in
    array order, the same attributes), without holding them: each scanline's channel rows
    stand apart in the file (OpenEXR's layout: the line offset table, then per line its
    y, its byte count and each channel's row, channels by name), so any rectangle of one
    channel is written where it belongs. The first line starts a little beyond the
    header (``_META_SLACK``), so that the metadata can still change; what is not written
    reads 0. A small image is assembled in memory instead (``_ASSEMBLED_BYTES``)."""

    def __init__(self, handle, width, height, channels, meta, path, tiled_compression=None):
        self._handle, self.width, self.height = handle, width, height
        self._path, self._tiled_compression = path, tiled_compression
        self._names = _CHANNEL_NAMES[channels]
        self._order = sorted(self._names)
        self._row_bytes = 2 * width
        self._line_bytes = 8 + channels * self._row_bytes
        estimate = _half_header(width, height, self._order, dict(meta, content_hash="0" * 64))
        self._first_line = len(estimate) + 8 * height + _META_SLACK
        self._lines = None  # the lines as in the file, when assembled in memory
        if height * self._line_bytes <= _ASSEMBLED_BYTES:
            self._lines = np.zeros((height, self._line_bytes), dtype=np.uint8)
            heads = self._lines[:, :8].view("<i4")
            heads[:, 0], heads[:, 1] = np.arange(height), channels * self._row_bytes
            return
        os.ftruncate(handle, self._first_line + height * self._line_bytes)
        line = struct.pack("<i", channels * self._row_bytes)
        for y in range(height):
            os.pwrite(handle, struct.pack("<i", y) + line, self._line(y))

    def _line(self, y):
        return self._first_line + y * self._line_bytes

    def write(self, channel, x, y, rows):
        """Put ``rows`` (float16, n x w) of channel ``channel`` (0 .. C - 1, as in the
        array: R, G, B, A) at columns x .. x + w - 1 of lines y .. y + n - 1."""
        rows = np.ascontiguousarray(rows, dtype=np.float16)
        start = 8 + self._order.index(self._names[channel]) * self._row_bytes + 2 * x
        if self._lines is not None:
            count, width = rows.shape
            self._lines[y:y + count, start:start + 2 * width].view(np.float16)[...] = rows
            return
        for k, row in enumerate(rows):
            os.pwrite(self._handle, row, self._line(y + k) + start)

    def _bands(self, step):
        """(first row, rows (n x W x C float16, channels as in the array)) of what was
        written, ``step`` rows at a time, top first: read and interleaved on the pool's
        threads, a few bands ahead of the one taken."""
        channels = len(self._order)
        order = [self._order.index(name) for name in self._names]

        def band(y):
            count = min(step, self.height - y)
            if self._lines is not None:
                lines = self._lines[y:y + count]
            else:
                lines = np.frombuffer(os.pread(self._handle, count * self._line_bytes,
                                               self._line(y)),
                                      dtype=np.uint8).reshape(count, self._line_bytes)
            planes = lines[:, 8:].view(np.float16).reshape(count, channels, self.width)
            rows = np.empty((count, self.width, channels), dtype=np.float16)
            for k, stored in enumerate(order):
                rows[:, :, k] = planes[:, stored]
            return y, rows

        return threads.in_order(band, range(0, self.height, step))

    def finish(self, meta):
        """Write the header with ``meta`` and the content hash of what was written (and,
        with a tiled compression, make the file a tiled one of the same pixels); returns
        the metadata written. The file is closed."""
        shape = (self.height, self.width, len(self._order))
        digest = hashlib.sha256(repr((shape, np.dtype(np.float16).str)).encode())
        for _, rows in self._bands(max(1, (4 << 20) // self._line_bytes)):
            digest.update(rows)
        full_meta = dict(meta, format_version=constants.FORMAT_VERSION,
                         content_hash=digest.hexdigest())
        try:
            if self._tiled_compression is not None:
                self._retile(json.dumps(full_meta, sort_keys=True))
            else:
                self._write_header(full_meta)
                if self._lines is not None:
                    _write_all(self._handle, memoryview(self._lines).cast("B"),
                               self._first_line)
        finally:
            self._lines = None
            os.close(self._handle)
        return full_meta

    def _write_header(self, meta):
        header = _half_header(self.width, self.height, self._order, meta)
        if len(header) + 8 * self.height > self._first_line:
            raise ValueError("the metadata outgrew the room left for it in the header")
        offsets = np.arange(self.height, dtype="<u8") * self._line_bytes + self._first_line
        os.pwrite(self._handle, header + offsets.tobytes(), 0)

    def _retile(self, meta_json):
        """The written pixels as a tiled, mip-mapped file in this one's place, read back
        ``TILE`` rows at a time (so the image is never whole)."""
        with replacing(self._path, "tiled.exr") as tiled:
            write_mipmapped(tiled, self.width, self.height, len(self._order), self._bands(TILE),
                            meta_json, self._tiled_compression)
            os.chmod(tiled, 0o666 & ~_umask())


def _write_all(handle, data, offset):
    """``data`` written at ``offset`` of the file ``handle``, however many writes it takes."""
    while data:
        written = os.pwrite(handle, data, offset)
        data, offset = data[written:], offset + written


def _half_header(width, height, names, meta):
    """The header OpenEXR writes for an uncompressed float16 scanline image with channels
    ``names`` (sorted) and ``meta`` (``Batch.write``'s attributes, in its order)."""
    def attribute(name, kind, value):
        return name.encode() + b"\0" + kind.encode() + b"\0" + struct.pack("<i", len(value)) + value

    half, window = 1, struct.pack("<4i", 0, 0, width - 1, height - 1)
    channels = b"".join(name.encode() + b"\0" + struct.pack("<iB3xii", half, 0, 1, 1)
                        for name in names) + b"\0"
    return _MAGIC + struct.pack("<I", 2) + b"".join([
        attribute("channels", "chlist", channels),
        attribute("compression", "compression", b"\0"),
        attribute("dataWindow", "box2i", window),
        attribute("displayWindow", "box2i", window),
        attribute(META_KEY, "string", json.dumps(meta, sort_keys=True).encode()),
        attribute("lineOrder", "lineOrder", b"\0"),
        attribute("pixelAspectRatio", "float", struct.pack("<f", 1.0)),
        attribute("screenWindowCenter", "v2f", struct.pack("<2f", 0.0, 0.0)),
        attribute("screenWindowWidth", "float", struct.pack("<f", 1.0)),
        attribute("type", "string", b"scanlineimage"),
    ]) + b"\0"


def _umask():
    """The process's umask (only readable by setting it)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def temporary_prefix(path):
    """Name start of the temporary files written for ``path``: hidden, naming the target
    and the writing process, so that a cleaner can tell a killed writer's leftover from a
    running bake's file (``asset_lock.clean_leftovers``)."""
    return f".{os.path.basename(os.fspath(path))}{TEMPORARY_MARK}{os.getpid()}-"


@contextlib.contextmanager
def replacing(path, suffix):
    """Yield a temporary name beside ``path`` (``temporary_prefix``, then ``suffix``:
    the extension a writer may need); on success it becomes ``path``, on failure it is
    removed. A killed writer's file is what ``asset_lock.clean_leftovers`` removes."""
    path = os.fspath(path)
    temporary = os.path.join(os.path.dirname(path), temporary_prefix(path) + suffix)
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)


def read(path, kind=None):
    """Read pixels (H x W x C, as stored) and metadata; refuse what is not ours.

    Raises ExrError naming the file and what is wrong: unreadable or truncated, no
    metadata, another kind, another format version, or pixels that do not match their
    hash.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ExrError(f"{path}: no such file")
    meta = read_meta(path)  # names a truncated file as such, before OpenEXR reads it
    version = meta.get("format_version")
    if version != constants.FORMAT_VERSION:
        raise ExrError(f"{path}: format version {version!r} is not supported "
                       f"(this build reads version {constants.FORMAT_VERSION})")
    if kind is not None and meta.get("kind") != kind:
        raise ExrError(f"{path}: holds {meta.get('kind')!r} data, expected {kind!r}")
    try:
        channels = OpenEXR.File(path).channels()
    except Exception as error:  # OpenEXR raises a bare RuntimeError or others
        raise ExrError(f"{path}: not a readable EXR file ({error})") from None
    if len(channels) != 1:
        raise ExrError(f"{path}: expected one channel group, found {sorted(channels)}")
    pixels = next(iter(channels.values())).pixels
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if content_hash(pixels) != meta.get("content_hash"):
        raise ExrError(f"{path}: pixels do not match their content hash (file changed or corrupt)")
    return pixels, meta


#: Magic number and version flags of the EXR format (openexr.com, "OpenEXR File Layout").
_MAGIC = b"\x76\x2f\x31\x01"
_FLAG_TILED, _FLAG_DEEP, _FLAG_MULTIPART = 0x200, 0x800, 0x1000
#: Scanlines per chunk of each compression code: NONE, RLE, ZIPS, ZIP, PIZ, PXR24, B44,
#: B44A, DWAA, DWAB.
_LINES_PER_CHUNK = (1, 1, 1, 16, 32, 16, 32, 32, 32, 256)
#: A header this project writes is a few kB; a longer one is not ours.
_MAX_HEADER_BYTES = 1 << 20


def read_meta(path, check_complete=True):
    """The ``ewa:meta`` dictionary of an EXR from its header alone: no pixel is decoded.

    With ``check_complete`` the file must also be whole: its chunk offset table points
    inside the file and the last chunk ends exactly at its end, so a truncated copy or
    one with bytes appended is refused. (A flipped byte inside a chunk is not seen here;
    ``read`` finds it through the content hash.) Format version and kind are not
    checked: callers decide what they accept. Raises ExrError naming the file and fault.
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as handle:
            size = os.fstat(handle.fileno()).st_size
            attributes, header_end = _read_header(path, handle)
            if check_complete:
                _check_chunks(path, handle, attributes, header_end, size)
    except OSError as error:
        raise ExrError(f"{path}: cannot read ({error.strerror})") from None
    raw = attributes.get(META_KEY)
    if raw is None:
        raise ExrError(f"{path}: missing '{META_KEY}' metadata: not written by EWA Texture Filter")
    try:
        meta = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError):
        raise ExrError(f"{path}: '{META_KEY}' metadata is not valid JSON") from None
    if not isinstance(meta, dict):
        raise ExrError(f"{path}: '{META_KEY}' metadata is not a JSON object")
    return meta


def _read_header(path, handle):
    """Attributes (name -> raw value bytes) of a single-part scanline or tiled EXR, and
    where the header ends. Reads 64 kB, more only for a longer header."""
    start = handle.read(8)
    if len(start) < 8 or start[:4] != _MAGIC:
        raise ExrError(f"{path}: not a readable EXR file (no EXR magic number)")
    flags = struct.unpack("<I", start[4:])[0]
    if flags & (_FLAG_DEEP | _FLAG_MULTIPART):
        raise ExrError(f"{path}: a deep or multi-part EXR, not one this project writes")
    data = handle.read(1 << 16)
    while True:
        parsed = _parse_attributes(data)
        if parsed is not None:
            return parsed[0], 8 + parsed[1]
        more = handle.read(len(data)) if len(data) < _MAX_HEADER_BYTES else b""
        if not more:
            raise ExrError(f"{path}: EXR header is truncated or corrupt")
        data += more


def _parse_attributes(data):
    """(attributes, header length) from the bytes after the version field, or None
    when ``data`` ends before the header does."""
    attributes, position = {}, 0
    while True:
        end = data.find(b"\0", position)
        if end < 0:
            return None
        name = data[position:end]
        if not name:
            return attributes, end + 1
        kind_end = data.find(b"\0", end + 1)
        if kind_end < 0 or kind_end + 5 > len(data):
            return None
        length = struct.unpack_from("<i", data, kind_end + 1)[0]
        position = kind_end + 5 + max(length, 0)
        if position > len(data):
            return None
        attributes[name.decode("latin-1")] = data[kind_end + 5:position]


def _check_chunks(path, handle, attributes, header_end, size):
    """Refuse a file whose chunks (after the header's line offset table) do not end
    exactly where the file does."""
    try:
        compression = attributes["compression"][0]
        x_min, y_min, x_max, y_max = struct.unpack("<4i", attributes["dataWindow"])
        lines = _LINES_PER_CHUNK[compression]
    except (KeyError, IndexError, struct.error):
        raise ExrError(f"{path}: EXR header lacks a usable compression or data window") from None
    if "tiles" in attributes:
        chunks, header = _tile_count(path, attributes["tiles"], x_max - x_min + 1,
                                     y_max - y_min + 1), 20
    else:
        chunks, header = -(-(y_max - y_min + 1) // lines), 8
    handle.seek(header_end)
    table = handle.read(8 * chunks)
    if chunks < 1 or len(table) < 8 * chunks:
        raise ExrError(f"{path}: file is truncated (chunk table incomplete)")
    offsets = struct.unpack(f"<{chunks}Q", table)
    last = max(offsets)
    if min(offsets) < header_end + 8 * chunks or last + header > size:
        raise ExrError(f"{path}: file is truncated or corrupt (chunk offsets beyond its end)")
    handle.seek(last + header - 4)
    length = struct.unpack("<i", handle.read(4))[0]
    if last + header + length != size:
        raise ExrError(f"{path}: file is truncated or has extra bytes (its last chunk ends "
                       f"at byte {last + header + length}, the file has {size})")


def _tile_count(path, tiles, width, height):
    """Tiles over every level of a tiled file (its ``tiles`` attribute: tile size, level
    and rounding mode): one level, or the mip levels down to 1 x 1."""
    try:
        tile_x, tile_y, mode = struct.unpack("<IIB", tiles)
    except struct.error:
        raise ExrError(f"{path}: EXR header has a malformed tile description") from None
    level_mode, round_up = mode & 0x0F, bool(mode >> 4)
    if level_mode not in (0, 1) or tile_x < 1 or tile_y < 1:
        raise ExrError(f"{path}: a ripmapped or oddly tiled EXR, not one this project writes")
    shrink = (lambda n, k: max(1, -(-n // (1 << k)))) if round_up else \
        (lambda n, k: max(1, n >> k))
    levels = 1
    if level_mode == 1:
        top = max(width, height)
        levels = (top - 1).bit_length() + 1 if round_up else top.bit_length()
    return sum(-(-shrink(width, k) // tile_x) * -(-shrink(height, k) // tile_y)
               for k in range(levels))
