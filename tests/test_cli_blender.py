# SPDX-License-Identifier: GPL-3.0-or-later
"""The Blender commands of the command line (render, bake, info, demo), each run as
``python -m ewa_texture_filter ...`` in its own process: outputs, one-line errors,
exit codes, nothing half-written, and a .blend that moves with its folder."""

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import OpenImageIO as oiio
import pytest
from skimage import data

#: Builds the test scene in a bpy process: ``python -c SCENE_SCRIPT TEXTURE BLEND``.
#: BENCHMARK's grazing plane (64^2, 2 samples), an emissive material whose Image
#: Texture reads TEXTURE through a relative path, and a camera that moves between
#: frames 1 and 2; saved to BLEND.
SCENE_SCRIPT = r"""
import math, sys
import bpy

texture, blend = sys.argv[1], sys.argv[2]
bpy.ops.wm.read_homefile(use_empty=True)
scene = bpy.context.scene
scene.render.engine = "CYCLES"
scene.cycles.device = "CPU"
scene.cycles.samples = 2
scene.cycles.use_denoising = False
scene.cycles.seed = 0
scene.render.resolution_x = scene.render.resolution_y = 64
scene.render.resolution_percentage = 100
scene.view_settings.view_transform = "Standard"
scene.frame_start, scene.frame_end, scene.frame_current = 1, 2, 1
mesh = bpy.data.meshes.new("plane")
mesh.from_pydata([(-10, -10, 0), (10, -10, 0), (10, 10, 0), (-10, 10, 0)], [], [(0, 1, 2, 3)])
uv = mesh.uv_layers.new(name="UVMap")
for loop, (u, v) in zip(uv.data, ((0, 0), (8, 0), (8, 8), (0, 8))):
    loop.uv = (u, v)
plane = bpy.data.objects.new("plane", mesh)
scene.collection.objects.link(plane)
camera = bpy.data.objects.new("camera", bpy.data.cameras.new("camera"))
scene.collection.objects.link(camera)
scene.camera = camera
camera.rotation_euler = (math.radians(84.0), 0.0, 0.0)
camera.location = (0.0, -10.5, 1.2)
camera.keyframe_insert("location", frame=1)
camera.location = (0.5, -10.0, 1.2)
camera.keyframe_insert("location", frame=2)
material = bpy.data.materials.new("brick")
if material.node_tree is None:
    material.use_nodes = True
tree = material.node_tree
tree.nodes.clear()
image = tree.nodes.new("ShaderNodeTexImage")
image.image = bpy.data.images.load(texture)
emission = tree.nodes.new("ShaderNodeEmission")
output = tree.nodes.new("ShaderNodeOutputMaterial")
tree.links.new(image.outputs["Color"], emission.inputs["Color"])
tree.links.new(emission.outputs[0], output.inputs[0])
mesh.materials.append(material)
bpy.ops.wm.save_as_mainfile(filepath=blend, relative_remap=True)
print("IMAGE-PATH", image.image.filepath)
"""

#: Renders a .blend with a bpy that has never heard of the add-on:
#: ``python -c PLAIN_RENDER BLEND OUT.exr``.
PLAIN_RENDER = r"""
import sys
import bpy

bpy.ops.wm.open_mainfile(filepath=sys.argv[1], load_ui=False)
scene = bpy.context.scene
assert not any(name.startswith("ewa") for name in dir(bpy.ops)), "the add-on is registered"
scene.render.image_settings.file_format = "OPEN_EXR"
scene.render.image_settings.color_depth = "32"
scene.render.filepath = sys.argv[2]
bpy.ops.render.render(write_still=True)
"""


def cli(*args, cwd=None, env=None):
    return subprocess.run([sys.executable, "-m", "ewa_texture_filter", *map(str, args)],
                          capture_output=True, text=True, cwd=cwd, env=env)


def succeeded(result):
    assert result.returncode == 0, f"{result.stdout[-2000:]}\n{result.stderr[-3000:]}"
    return result


def one_line_error(result, code=1):
    assert result.returncode == code, f"{result.stdout[-2000:]}\n{result.stderr[-3000:]}"
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    return lines[0]


def pixels(path):
    buf = oiio.ImageBuf(str(path))
    assert not buf.has_error, buf.geterror()
    return buf.get_pixels(oiio.FLOAT)


def digest(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture(scope="module")
def made_scene(tmp_path_factory):
    """A folder holding scene.blend and textures/brick.png (a 128^2 crop of the brick)."""
    folder = tmp_path_factory.mktemp("made") / "project"
    (folder / "textures").mkdir(parents=True)
    texture = folder / "textures" / "brick.png"
    crop = np.ascontiguousarray(data.brick()[:128, :128, None])
    buf = oiio.ImageBuf(oiio.ImageSpec(128, 128, 1, oiio.UINT8))
    buf.set_pixels(oiio.ROI(), crop)
    assert buf.write(str(texture)), buf.geterror()
    result = subprocess.run([sys.executable, "-c", SCENE_SCRIPT, str(texture),
                             str(folder / "scene.blend")], capture_output=True, text=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "IMAGE-PATH //textures/brick.png" in result.stdout
    return folder


@pytest.fixture
def project(made_scene, tmp_path):
    """A fresh copy of the made scene's folder (bakes write beside the .blend)."""
    copy = tmp_path / "project"
    shutil.copytree(made_scene, copy)
    return copy


def test_render_converts_bakes_and_writes_each_frame(project, tmp_path):
    blend = project / "scene.blend"
    before = digest(blend)
    out = tmp_path / "frames"
    result = succeeded(cli("render", blend, "--convert", "--samples", 1, "--frames", "1-2",
                           "-o", out / "f_###.exr"))
    assert sorted(os.listdir(out)) == ["f_001.exr", "f_002.exr"]
    first, second = pixels(out / "f_001.exr"), pixels(out / "f_002.exr")
    assert first.shape == (64, 64, 4)
    assert not np.array_equal(first, second)  # the camera moved: each frame was rendered
    assert "baked 1 file(s)" in result.stdout
    assert os.listdir(project / "ewa_textures")  # the atlas went beside the .blend
    assert digest(blend) == before and not (project / "scene.blend1").exists()

    plain = tmp_path / "plain.exr"
    succeeded(cli("render", blend, "--samples", 1, "-o", plain))
    rendered = pixels(plain)
    # the same texture, filtered two ways: close on the whole, different in detail
    assert abs(rendered[:, :, :3].mean() - first[:, :, :3].mean()) < 0.1 * rendered[:, :, :3].mean()
    assert not np.allclose(rendered, first, atol=1e-3)


def test_render_into_a_folder_uses_the_scene_name_format_and_range(project, tmp_path):
    out = tmp_path / "renders"
    result = succeeded(cli("render", project / "scene.blend", "--convert", "--samples", 1,
                           "--frames", "all", "-o", f"{out}{os.sep}"))
    assert sorted(os.listdir(out)) == ["scene_0001.png", "scene_0002.png"]  # no temporary left
    assert pixels(out / "scene_0001.png").shape[:2] == (64, 64)
    assert "baked 1 file(s)" in result.stdout


def test_an_interrupted_render_stops_at_once_and_leaves_no_file(project, tmp_path):
    out = tmp_path / "frames"
    # thousands of EWA samples: the first frame takes far longer than the test waits
    render = subprocess.Popen([sys.executable, "-m", "ewa_texture_filter", "render",
                               str(project / "scene.blend"), "--convert", "--samples", "4096",
                               "--frames", "1-2", "-o", str(out / "f_#.png")],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in render.stdout:
            if line.startswith("baked "):
                break
        render.send_signal(signal.SIGINT)
        _, stderr = render.communicate(timeout=120)
    finally:
        render.kill()
    assert render.returncode == 130
    assert stderr.strip().splitlines() == ["error: interrupted"]
    assert not out.exists() or os.listdir(out) == []


@pytest.fixture
def broken(project, tmp_path):
    """Inputs that must fail: a missing .blend, a file that is not one, a scene whose
    texture file is gone."""
    not_blend = tmp_path / "notes.blend"
    not_blend.write_text("just text\n")
    lost = tmp_path / "lost"
    shutil.copytree(project, lost)
    (lost / "textures" / "brick.png").unlink()
    return {"good": project / "scene.blend", "missing": tmp_path / "absent.blend",
            "not_blend": not_blend, "lost": lost / "scene.blend"}


@pytest.mark.parametrize("args, code, message", [
    (["render", "{missing}", "-o", "{out}/f.png"], 1, "absent.blend: no such file"),
    (["render", "{not_blend}", "-o", "{out}/f.png"], 1, "notes.blend: not a .blend file"),
    (["render", "{lost}", "--convert", "-o", "{out}/f.png"], 1, "brick.png"),
    (["render", "{lost}", "-o", "{out}/f.png"], 1, "brick.png: no such file"),
    (["render", "{good}", "--frames", "1-2", "-o", "{out}/f.png"], 1, "2 frames"),
    (["render", "{good}", "--convert", "--preset", "No Such Preset", "-o", "{out}/f.png"], 1,
     "No Such Preset"),
    (["render", "{good}", "--frames", "two", "-o", "{out}/f.png"], 2, "frames must be"),
    (["render", "{good}", "--samples", "0", "-o", "{out}/f.png"], 2, "samples must be"),
    (["render", "{good}", "-o", "{out}/f.bmp"], 2, "unknown image extension"),
    (["render", "{good}"], 2, "required: -o/--output"),
    (["bake", "{missing}"], 1, "absent.blend: no such file"),
    (["bake", "{lost}", "--convert"], 1, "brick.png"),
    (["info", "{not_blend}"], 1, "not a .blend file"),
])
def test_failures_are_one_line_and_write_nothing(broken, tmp_path, args, code, message):
    out = tmp_path / "out"
    out.mkdir()
    lost_blend = broken["lost"].read_bytes()
    line = one_line_error(cli(*[a.format(out=out, **broken) for a in args]), code)
    assert message in line
    assert os.listdir(out) == []
    assert broken["lost"].read_bytes() == lost_blend


def test_info_lists_what_a_bake_would_bake_and_what_is_cached(project):
    blend = project / "scene.blend"
    plain = succeeded(cli("info", blend)).stdout
    assert "no EWA nodes" in plain
    assert "--convert would convert: 1" in plain and "brick.png" in plain

    before = json.loads(succeeded(cli("info", blend, "--convert", "--json")).stdout)
    assert [(t["image"], t["cached"]) for t in before["textures"]] == [("brick.png", False)]
    assert before["textures"][0]["source"] == str(project / "textures" / "brick.png")
    assert "to bake:" in succeeded(cli("info", blend, "--convert")).stdout
    assert not (project / "ewa_textures").exists() or not os.listdir(project / "ewa_textures")

    fast = json.loads(succeeded(cli("info", blend, "--convert", "--preset", "Fast", "--json")).stdout)
    assert fast["settings"]["min_minor_sigma"] == 0.5 and before["settings"]["min_minor_sigma"] == 1.0

    succeeded(cli("bake", blend, "--convert"))
    after = json.loads(succeeded(cli("info", blend, "--convert", "--json")).stdout)
    assert [(t["image"], t["cached"]) for t in after["textures"]] == [("brick.png", True)]
    assert os.path.isfile(after["textures"][0]["atlas"])
    # which path the texture renders on, and why (the default preset: the node path)
    assert after["textures"][0]["path"].startswith(("Node path", "Blender's read: at"))
    text = succeeded(cli("info", blend, "--convert")).stdout
    assert "renders: " in text
    # what shading does with it (issue 16): the scene's texture feeds one input
    feeds = after["textures"][0]["usage"]
    assert len(feeds["feeds"]) == 1 and not feeds["set_by_hand"]
    assert f"    use: {feeds['class']} ({feeds['feeds'][0]})" in text


def test_bake_saves_only_when_asked_and_only_what_changed(project):
    blend = project / "scene.blend"
    before = digest(blend)
    dry = succeeded(cli("bake", blend, "--convert"))
    assert "baked 1 file(s)" in dry.stdout and "not saved" in dry.stdout
    assert digest(blend) == before

    saved = succeeded(cli("bake", blend, "--convert", "--save"))
    assert "baked 0 file(s), 1 already cached" in saved.stdout and "saved" in saved.stdout
    assert digest(blend) != before

    again = succeeded(cli("bake", blend, "--save"))
    assert "nothing to save" in again.stdout
    info = json.loads(succeeded(cli("info", blend, "--json")).stdout)
    assert info["ewa_nodes"] == 1 and info["textures"][0]["cached"]


def plain_render(blend, output, cwd):
    """``blend`` rendered by a Blender without the add-on (a plain F12 with the file written)."""
    result = subprocess.run([sys.executable, "-c", PLAIN_RENDER, str(blend), str(output)],
                            capture_output=True, text=True, cwd=cwd)
    assert result.returncode == 0, result.stderr[-3000:]
    return pixels(output)


def test_a_moved_blend_renders_the_same_and_without_the_add_on_as_blender(project, tmp_path):
    blender = plain_render(project / "scene.blend", tmp_path / "blender.exr", tmp_path)
    succeeded(cli("bake", project / "scene.blend", "--convert", "--save"))
    here = tmp_path / "here.exr"
    succeeded(cli("render", project / "scene.blend", "-o", here))

    elsewhere = tmp_path / "farm" / "job"
    elsewhere.parent.mkdir()
    shutil.move(str(project), str(elsewhere))
    assert not project.exists()
    there = tmp_path / "there.exr"
    moved = succeeded(cli("render", elsewhere / "scene.blend", "-o", there))
    assert "baked 0 file(s)" in moved.stdout  # the atlas is found where the .blend says
    assert np.array_equal(pixels(here), pixels(there))

    # the converted file, opened where the add-on is not installed, renders Blender's image
    # (with the add-on, a render of more than one sample takes the texture pass's colour)
    without = plain_render(elsewhere / "scene.blend", tmp_path / "without.exr", tmp_path)
    assert np.abs(without - blender).max() < 1e-6


def test_the_blender_commands_need_bpy_and_the_others_do_not(tmp_path):
    block = ("import sys\n"
             "class Block:\n"
             "    def find_spec(self, name, path=None, target=None):\n"
             "        if name == 'bpy' or name.startswith('bpy.'):\n"
             "            raise ImportError('no bpy here')\n"
             "sys.meta_path.insert(0, Block())\n"
             "from ewa_texture_filter import cli\n"
             "assert not {'OpenImageIO', 'OpenEXR'} & set(sys.modules), 'imported before bpy'\n"
             "sys.exit(cli.main(sys.argv[1:]))\n")
    weights = tmp_path / "w.exr"
    succeeded(subprocess.run([sys.executable, "-c", block, "bake-weights", "-o", str(weights)],
                             capture_output=True, text=True))
    assert weights.is_file()
    result = subprocess.run([sys.executable, "-c", block, "info", str(tmp_path / "x.blend")],
                            capture_output=True, text=True)
    assert "needs Blender" in one_line_error(result)


def test_demo_writes_its_pictures_and_the_error_table(tmp_path):
    out = tmp_path / "demo"
    result = succeeded(cli("demo", "--resolution", 48, "-o", out))
    for name in ("blender-svm.png", "blender-osl.png", "ewa.png", "reference.png",
                 "side_by_side.png", "details.png", "errors.md", "demo.blend", "brick.exr"):
        assert (out / name).is_file(), name
    assert pixels(out / "ewa.png").shape[:2] == (48, 48)
    assert pixels(out / "side_by_side.png").shape[1] > 2 * 48
    details = pixels(out / "details.png")  # 4 columns of crops and false-colour error maps
    assert details.shape[2] == 3 and details.shape[1] > 4 * 48
    assert np.ptp(details.astype(float), axis=2).max() > 0.5  # colour, not grey
    table = (out / "errors.md").read_text()
    assert table in result.stdout
    rows = {line.split(" | ")[0].strip("| "): line.strip("| ").split(" | ")[1:]
            for line in table.splitlines() if line.startswith("| ") and "---" not in line}
    svm, osl = rows["Image Texture, Linear, SVM"], rows["Image Texture, Linear, OSL shading"]
    ewa = rows["EWA Image Texture (Production)"]
    close = rows["Image Texture, Linear, SVM, as close as EWA (near-horizon)"]
    assert ewa[0] == "1"
    for built_in in (svm, osl):  # equal time: no slower than EWA, or one sample already is
        assert float(built_in[1]) <= float(ewa[1]) or built_in[0] == "1", table
    # Near the horizon (the first band). At 48^2 measured: EWA 1.3e-4, SVM Linear
    # 1.8e-4 at equal time (EWA's render has a fixed cost that a small frame does
    # not amortise: no margin to assert), OSL 4.2e-3 (OpenImageIO's filter plateaus,
    # whatever the samples); SVM Linear needs 512 samples to be as close as EWA.
    assert float(ewa[2]) < float(osl[2]) / 10
    assert not close[0].isdigit() or int(close[0]) >= 128, table
    assert not [name for name in os.listdir(out) if ".tmp" in name]


def test_library_presets_on_the_command_line_and_a_farm_node_without_them(project, tmp_path):
    """``--preset`` finds a library's preset (from the config's library list, or
    ``--library``); once baked into the .blend with it, a farm node that has no library
    renders the file exactly as a render that applied the preset itself."""
    from ewa_texture_filter.core import preset_discovery, preset_library

    share = tmp_path / "share"
    preset_library.save({"kernel_source": "gaussian", "sigma": 0.8, "min_minor_sigma": 0.5},
                 "Ground at 4K", share)
    config = tmp_path / "artist-config"
    preset_library.add_library(preset_library.libraries_file(config), "Studio", str(share),
                               read_only=True)
    artist = dict(os.environ, BLENDER_USER_CONFIG=str(config))
    farm = dict(os.environ, BLENDER_USER_CONFIG=str(tmp_path / "farm-config"))
    blend = project / "scene.blend"
    expected = preset_discovery.find("Ground at 4K", None, [preset_discovery.Source("Studio", str(share),
                                                                  "library")]).settings
    info = json.loads(succeeded(cli("info", blend, "--convert", "--preset", "Ground at 4K",
                                    "--json", env=artist)).stdout)
    assert info["settings"] == expected

    missing = one_line_error(cli("render", blend, "--convert", "--preset", "Ground at 4K",
                                 "-o", tmp_path / "never.png", env=farm))
    assert "no preset named 'Ground at 4K'" in missing and not (tmp_path / "never.png").exists()
    with_library, default = tmp_path / "with_library.exr", tmp_path / "default.exr"
    succeeded(cli("render", blend, "--convert", "--preset", "Ground at 4K", "--library",
                  f"Studio={share}", "--samples", 1, "-o", with_library, env=farm))
    succeeded(cli("render", blend, "--convert", "--samples", 1, "-o", default, env=farm))
    assert not np.allclose(pixels(with_library), pixels(default), atol=1e-3)  # the preset shows

    saved = succeeded(cli("bake", blend, "--convert", "--preset", "Ground at 4K", "--save",
                          env=artist))
    assert "saved" in saved.stdout
    on_farm = tmp_path / "on_farm.exr"
    succeeded(cli("render", blend, "--samples", 1, "-o", on_farm, env=farm))
    assert np.array_equal(pixels(on_farm), pixels(with_library))
    farm_info = json.loads(succeeded(cli("info", blend, "--json", env=farm)).stdout)
    assert farm_info["settings"] == expected
