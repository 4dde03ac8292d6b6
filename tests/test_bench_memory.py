# SPDX-License-Identifier: GPL-3.0-or-later
"""``bench memory``'s own parts: the sources it makes, the bytes it counts Cycles' texels
at, its command line and the document block it rewrites (the measuring arms are
processes of Blender; the command's run is the benchmark itself)."""

import OpenImageIO as oiio
import pytest

from ewa_texture_filter.bench import memory_command as memory


@pytest.mark.parametrize("kind", sorted(memory.KINDS))
def test_a_source_has_its_kinds_channels_and_pixel_type(tmp_path, kind):
    channels, suffix, pixel = memory.KINDS[kind]
    path = str(tmp_path / f"source.{suffix}")
    memory.make_source(path, kind, 40)
    spec = oiio.ImageInput.open(path).spec()
    assert (spec.width, spec.height, spec.nchannels) == (40, 40, channels)
    assert spec.format == getattr(oiio, pixel.upper())
    pixels = oiio.ImageBuf(path).get_pixels(oiio.FLOAT)
    assert pixels.std() > 0.01  # content, not a flat image that compresses to nothing


def test_cycles_texel_bytes_pad_two_to_four_channels_to_four():
    assert memory.cycles_texel_bytes("grey8", 10) == 100
    assert memory.cycles_texel_bytes("rgb8", 10) == 400
    assert memory.cycles_texel_bytes("rgba8", 10) == 400
    assert memory.cycles_texel_bytes("rgb16", 10) == 800
    assert memory.cycles_texel_bytes("rgbhalf", 10) == 800
    assert memory.cycles_texel_bytes("rgbfloat", 10) == 1600


def test_update_doc_replaces_only_its_block(tmp_path):
    doc = tmp_path / "doc.md"
    doc.write_text(f"before\n{memory.DOC_BEGIN}\nold table\n{memory.DOC_END}\nafter\n")
    memory.update_doc(str(doc), "new table\n")
    assert doc.read_text() == f"before\n{memory.DOC_BEGIN}\nnew table\n{memory.DOC_END}\nafter\n"
    bare = tmp_path / "bare.md"
    bare.write_text("no block\n")
    with pytest.raises(SystemExit, match="no <!-- bench memory"):
        memory.update_doc(str(bare), "x")
    assert bare.read_text() == "no block\n"


def test_an_unknown_kind_is_refused_by_name(capsys):
    with pytest.raises(SystemExit):
        memory.parse_args(["--kinds", "rgb8,cmyk8"])
    assert "unknown source kind(s) cmyk8" in capsys.readouterr().err
