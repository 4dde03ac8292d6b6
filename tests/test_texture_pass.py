# SPDX-License-Identifier: GPL-3.0-or-later
"""The texture pass as a user renders (tests/blender/texture_pass_job.py): a plain render
call of more than one sample writes, where one converted surface alone covers a pixel,
the exact one-sample colour; everywhere else, and with the pass off, Blender's own; and
leaves the scene's view layers, passes and compositor as they were. On 5.0 (the
repository's add-on), 4.2 and 5.2 (the built extension)."""

import os
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest

import blender_case
from conftest import bpy42_python, bpy52_python
from ewa_texture_filter.core.metrics import nmse
from test_addon import write_png

JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender", "texture_pass_job.py")


def run(case, args, folder, python=None, extension_zip=None):
    return blender_case.run_case(JOB, case, args, folder, python, extension_zip)


def read(path):
    return oiio.ImageBuf(path).get_pixels(oiio.FLOAT).astype(np.float64)


@pytest.fixture(params=["5.0", "4.2", "5.2"])
def blender(request):
    if request.param == "5.0":
        return {}
    python = {"4.2": bpy42_python, "5.2": bpy52_python}[request.param]()
    return {"python": python, "extension_zip": request.getfixturevalue("package")}


def test_an_unlit_render_takes_the_exact_colour_where_one_surface_covers(tmp_path, blender):
    texture = write_png(tmp_path / "texture.png", 3)
    found = run("renders", {"res": 48, "spp": 8, "texture": texture, "motion_blur": True,
                            "animation": True}, tmp_path, **blender)
    assert found["why"].startswith("on:"), found["why"]
    one, passes, off = (read(found[k]) for k in ("one", "passes", "off"))
    covered = off[..., 3] > 1.0 - 1e-6
    edges = (off[..., 3] > 0.0) & ~covered
    assert covered.sum() > 300 and edges.sum() > 20
    # emission: the corrected colour is the pass's, which is the 1-spp render's
    inside = covered & (one[..., 3] > 1.0 - 1e-6)
    assert np.allclose(passes[inside][:, :3], one[inside][:, :3], rtol=1e-5, atol=1e-6)
    assert nmse(off[inside][:, :3], one[inside][:, :3]) > 1e-3  # 8 spp is far from it
    # silhouettes and alpha: the render's own
    assert np.array_equal(passes[edges], off[edges])
    assert np.array_equal(passes[..., 3], off[..., 3])
    # an animation's frames alike (its layers kept from the first frame to the last)
    for frame in found["frames"]:
        assert np.allclose(read(frame)[inside][:, :3], one[inside][:, :3], rtol=1e-5, atol=1e-6)
    assert found["after_animation"] == found["before"]
    # the scene as it was: layers, passes, AOVs, compositor; the materials keep their nodes
    assert found["after"] == found["before"]
    assert found["installed"] == ["ground"]
    assert found["off_why"] == "off: the preset's Texture Pass field"
    # above the preset's Pass Up To, Blender's own read (its samples finer than the pass)
    assert found["capped_why"].startswith("off above 7 spp"), found["capped_why"]
    assert np.array_equal(read(found["capped"]), off)
    assert found["blurred_why"].startswith("off: motion blur")


def test_the_users_compositor_takes_the_corrected_image(tmp_path):
    texture = write_png(tmp_path / "texture.png", 4)
    found = run("renders", {"res": 40, "spp": 6, "texture": texture, "user_compositor": True},
                tmp_path)
    one, passes, off = (read(found[k]) for k in ("one", "passes", "off"))
    inside = (off[..., 3] > 1.0 - 1e-6) & (one[..., 3] > 1.0 - 1e-6)
    # the user's nodes halve the image, the texture pass's and Blender's alike
    assert np.allclose(passes[inside][:, :3], one[inside][:, :3], rtol=1e-5, atol=1e-6)
    assert found["after"] == found["before"]
    assert len(found["before"]["compositor"]["links"]) == 9  # the user's own, back


def test_a_saved_file_renders_blenders_read_without_the_addon(tmp_path):
    texture = write_png(tmp_path / "texture.png", 5)
    found = run("renders", {"res": 32, "spp": 6, "texture": texture}, tmp_path)
    without = run("without_addon", {"spp": 6}, tmp_path)
    assert np.array_equal(read(without["image"]), read(found["off"]))
    assert list(without["state"]["layers"]) == ["ViewLayer"]


def test_a_lit_ground_with_the_denoiser_is_corrected_then_denoised(tmp_path, blender):
    texture = write_png(tmp_path / "texture.png", 6)
    found = run("renders", {"res": 48, "spp": 8, "texture": texture, "principled": True,
                            "denoise": True, "bystander": True}, tmp_path, **blender)
    assert found["why"].startswith("on:")
    one, passes, off = (read(found[k]) for k in ("one", "passes", "off"))
    assert np.isfinite(passes).all()
    inside = (off[..., 3] > 1.0 - 1e-6)
    # denoised both: the corrected image differs from Blender's where the colour does
    assert nmse(passes[inside][:, :3], off[inside][:, :3]) > 1e-5
    # where no converted surface reaches (the unconverted cube): Blender's own denoised
    # image, whatever the denoiser made of the corrected ground around it
    same = inside & np.all(passes == off, axis=-1)
    assert same.sum() > 60, same.sum()
    assert found["after"] == found["before"]


def test_the_interface_is_locked_while_renders_may_run_the_pass(tmp_path):
    texture = write_png(tmp_path / "texture.png", 7)
    found = run("lock", {"res": 16, "spp": 1, "texture": texture}, tmp_path)
    assert found["seen"] == [False, True, True, False]


#: A script's loop of new scenes (a benchmark's): each the same plane and camera, made
#: after ``read_homefile``, so that scenes and objects may come back at the same addresses
#: and names; the pass's frame share is asked of each.
NEW_SCENES = r"""
import bpy
from ewa_texture_filter.node_path import camera

for _ in range(40):
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    mesh = bpy.data.meshes.new("plane")
    mesh.from_pydata([(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], [], [(0, 1, 2, 3)])
    plane = bpy.data.objects.new("plane", mesh)
    scene.collection.objects.link(plane)
    plane.data.materials.append(bpy.data.materials.new("ground"))
    eye = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
    scene.collection.objects.link(eye)
    scene.camera = eye
    eye.location = (0, 0, 3)
    print("share", camera.share(scene, [plane.data.materials[0]]))
"""


def test_the_frame_share_is_cast_again_for_a_new_scene_of_the_same_names():
    """The camera's cast is kept per scene while nothing it saw moved; a scene made anew
    (same names, maybe the same addresses) is cast again, never answered from the dead
    one's objects (a benchmark's 23rd scene raised ReferenceError before)."""
    result = subprocess.run([sys.executable, "-c", NEW_SCENES], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-2000:]
    shares = [line for line in result.stdout.splitlines() if line.startswith("share")]
    assert shares == ["share 0.9375"] * 40
