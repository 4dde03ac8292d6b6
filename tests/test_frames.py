# SPDX-License-Identifier: GPL-3.0-or-later
"""Image sequences: the frame Blender's Image Texture node shows, and its file."""

import os

import pytest

from ewa_texture_filter.core import frames

#: (start, frames, offset, cyclic) -> the file numbers at scene frames -3 .. 9, as
#: Cycles rendered them (Blender 5.0.1, a sequence of files 1 .. 5 in five colours: each
#: frame rendered the file named here, and magenta where it names 0, which is missing).
RENDERED = {
    (1, 5, 0, False): [0, 0, 0, 0, 1, 2, 3, 4, 5, 5, 5, 5, 5],
    (3, 3, 0, False): [0, 0, 0, 0, 0, 0, 1, 2, 3, 3, 3, 3, 3],
    (3, 3, 1, True): [2, 3, 4, 2, 3, 4, 2, 3, 4, 2, 3, 4, 2],
    (-2, 3, -1, True): [2, 0, 1, 2, 0, 1, 2, 0, 1, 2, 0, 1, 2],
    (1, 3, 2, False): [2, 2, 2, 2, 3, 4, 5, 5, 5, 5, 5, 5, 5],
    (3, 5, -1, True): [4, 0, 1, 2, 3, 4, 0, 1, 2, 3, 4, 0, 1],
}


@pytest.mark.parametrize("settings", sorted(RENDERED))
def test_the_frame_shown_is_the_one_blender_renders(settings):
    assert [frames.image_frame(f, *settings) for f in range(-3, 10)] == RENDERED[settings]


def test_no_frames_show_frame_zero():
    assert frames.image_frame(7, 1, 0, 3, True) == 0


def test_a_frame_file_replaces_the_last_digits_before_the_extension():
    folder = os.path.join("renders", "v3")
    assert frames.frame_path(os.path.join(folder, "shot_v2_0001.png"), 12) == \
        os.path.join(folder, "shot_v2_0012.png")
    assert frames.frame_path("shot_v2_0001.png", 12345) == "shot_v2_12345.png"  # wider
    assert frames.frame_path("shot7.exr", 3) == "shot3.exr"
    assert frames.frame_path("shot_001.png", -4) == "shot_000.png"  # no negative files
    assert frames.frame_path("plate.tif", 5) == "plate5.tif"  # no digits: appended
    assert frames.frame_path("plate.tif", 0) == "plate.tif"
    assert frames.frame_path("take2/plate_01.a.png", 3) == "take2/plate_03.a.png"  # last dot
