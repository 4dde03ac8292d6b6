# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path: its NumPy math, and renders of it as a user makes them (public API,
Cycles' default pixel filter, OSL off) against that math, Blender's node and a machine
without the add-on."""

import json
import os
import subprocess
import sys
import tomllib

import numpy as np
import pytest
import skimage.data
from PIL import Image

from conftest import bpy42_python, bpy52_python
from footprints import random_footprints, real_textures, srgb_to_linear
from ewa_texture_filter.core import (constants, exr, gaussian_pyramid, kernels, node_atlas,
                                     node_filter, reconstruction, source_image, synthetic, udim)
from ewa_texture_filter.core import expr, netlist
from ewa_texture_filter.core.metrics import nmse

JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender", "node_path_job.py")
GRAPH_JOB = os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender", "graph_job.py")
BH = kernels.blackman_harris(1.5)
#: The default preset's probe count, as the renders below get it.
with open(os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "presets",
                       "production.toml"), "rb") as _handle:
    PROBES = tomllib.load(_handle)["nodes"]["node_probes"]

#: Blender shader nodes Cycles' Blender sync turns into Cycles nodes, every one compiled
#: for SVM, which is what CUDA, HIP, Metal and oneAPI run (intern/cycles/blender/shader.cpp,
#: add_node, 4.2 to 5.1; the Script node is OSL's only). Plus what the sync flattens.
SVM_NODES = {
    "ShaderNodeAddShader", "ShaderNodeAmbientOcclusion", "ShaderNodeAttribute",
    "ShaderNodeBackground", "ShaderNodeBevel", "ShaderNodeBlackbody", "ShaderNodeBrightContrast",
    "ShaderNodeBsdfAnisotropic", "ShaderNodeBsdfDiffuse", "ShaderNodeBsdfGlass",
    "ShaderNodeBsdfHair", "ShaderNodeBsdfHairPrincipled", "ShaderNodeBsdfPrincipled",
    "ShaderNodeBsdfRefraction", "ShaderNodeBsdfToon", "ShaderNodeBsdfTranslucent",
    "ShaderNodeBsdfTransparent", "ShaderNodeBump", "ShaderNodeCameraData", "ShaderNodeClamp",
    "ShaderNodeCombineColor", "ShaderNodeCombineXYZ", "ShaderNodeDisplacement",
    "ShaderNodeEmission", "ShaderNodeFloatCurve", "ShaderNodeFresnel", "ShaderNodeGamma",
    "ShaderNodeHairInfo", "ShaderNodeHoldout", "ShaderNodeHueSaturation", "ShaderNodeInvert",
    "ShaderNodeLayerWeight", "ShaderNodeLightFalloff", "ShaderNodeLightPath",
    "ShaderNodeMapRange", "ShaderNodeMapping", "ShaderNodeMath", "ShaderNodeMix",
    "ShaderNodeMixRGB", "ShaderNodeMixShader", "ShaderNodeNewGeometry", "ShaderNodeNormal",
    "ShaderNodeNormalMap", "ShaderNodeObjectInfo", "ShaderNodeParticleInfo",
    "ShaderNodeRGB", "ShaderNodeRGBCurve", "ShaderNodeRGBToBW", "ShaderNodeSeparateColor",
    "ShaderNodeSeparateXYZ", "ShaderNodeSubsurfaceScattering", "ShaderNodeTangent",
    "ShaderNodeTexBrick", "ShaderNodeTexChecker", "ShaderNodeTexCoord",
    "ShaderNodeTexEnvironment", "ShaderNodeTexGradient", "ShaderNodeTexImage",
    "ShaderNodeTexMagic", "ShaderNodeTexNoise", "ShaderNodeTexSky", "ShaderNodeTexVoronoi",
    "ShaderNodeTexWave", "ShaderNodeTexWhiteNoise", "ShaderNodeUVMap", "ShaderNodeValToRGB",
    "ShaderNodeValue", "ShaderNodeVectorCurve", "ShaderNodeVectorDisplacement",
    "ShaderNodeVectorMath", "ShaderNodeVectorRotate", "ShaderNodeVectorTransform",
    "ShaderNodeVertexColor", "ShaderNodeVolumeAbsorption", "ShaderNodeVolumePrincipled",
    "ShaderNodeVolumeScatter", "ShaderNodeWavelength", "ShaderNodeWireframe",
    "ShaderNodeOutputMaterial", "ShaderNodeGroup", "NodeGroupInput", "NodeGroupOutput",
    "NodeReroute",
}
#: Nodes Cycles skips on every device; the path uses one to pick Blender's node in EEVEE.
SKIPPED_BY_CYCLES = {"ShaderNodeShaderToRGB"}


# -- the math --------------------------------------------------------------------------

def test_levels_carry_the_gaussian_variance_they_claim_and_keep_the_mean():
    texture = real_textures()["gravel"].astype(np.float32)
    levels = gaussian_pyramid.bake_levels(texture, "repeat")
    atlas, table = node_atlas.build_atlas(levels, "repeat")
    W, H = texture.shape[1], texture.shape[0]
    # an impulse: the Cubic read of each level is the Gaussian of its variance
    impulse = np.zeros((64, 64, 1), dtype=np.float32)
    impulse[32, 32] = 1.0
    spikes = gaussian_pyramid.bake_levels(impulse, "repeat")
    s_atlas, s_table = node_atlas.build_atlas(spikes, "repeat")
    for level in range(0, 7):  # level 0: the texels, whose B-spline has variance 1/3
        rect = np.repeat(s_table[level:level + 1].astype(np.float64), 4096, axis=0)
        x = np.linspace(0, 64, 4096, endpoint=False)
        pos = np.stack([x * rect[0, 2] / 64, np.full_like(x, (32.5) * rect[0, 3] / 64)], axis=-1)
        atlas_h, atlas_w = s_atlas.shape[:2]  # the level's texels in the atlas, as UV
        uv = np.stack([(rect[:, 0] + pos[:, 0]) / atlas_w, 1 - (rect[:, 1] + pos[:, 1]) / atlas_h], 1)
        profile = reconstruction.read_image(s_atlas, uv, "cubic", "extend")[0][:, 0]
        mean = np.sum(profile * x) / profile.sum()
        variance = np.sum(profile * (x - mean) ** 2) / profile.sum()
        assert variance == pytest.approx(gaussian_pyramid.level_variance(level), rel=0.04)
    for level, (x, y, w, h) in enumerate(table.astype(int)):
        assert atlas[y:y + h, x:x + w].mean() == pytest.approx(texture.mean(), rel=2e-3)
    assert len(table) == len(gaussian_pyramid.level_sizes(W, H))


def test_level_blend_matches_the_read_variance_and_probes_the_major_variance():
    probes = node_filter.probes(BH, 24)
    assert sum(probes.weights) == pytest.approx(1.0)
    t0, J = random_footprints(np.random.default_rng(1), 2000, 512, 512, max_anisotropy=16)
    kv = BH.second_moment_px2()
    foot = node_filter.plan(J, kv, 1 / 6, probes, 19)
    low = gaussian_pyramid.level_variance(foot.level)
    high = gaussian_pyramid.level_variance(foot.level + 1)
    mixed = (1 - foot.level_blend) * low + foot.level_blend * high
    covered = foot.read_variance >= gaussian_pyramid.SOURCE_VARIANCE
    assert 0.05 < np.mean(foot.read_variance < 1.0) < 0.95  # both kinds of pair are tried
    assert np.allclose(mixed[covered], foot.read_variance[covered], rtol=1e-9)
    finer = ~covered  # finer than the texels: level 0 alone, blended with the node's read
    assert finer.any()
    assert np.all(foot.level[finer] == 0) and np.all(foot.level_blend[finer] == 0)
    lam1 = np.linalg.eigvalsh(J @ np.swapaxes(J, 1, 2))[:, 1]
    major_var = kv * lam1 + 1 / 6
    # the node's read is blended in by the footprint's area, sqrt(b V1), not b alone
    m, area = foot.magnified_blend, np.sqrt(foot.read_variance * major_var)
    assert np.allclose(m, np.clip((area - 1 / 6) / (1 / 3 - 1 / 6), 0.0, 1.0))
    assert np.all(m[covered] == 1.0) and 0.1 < np.mean(m[finer] == 1.0) < 0.9
    spread = np.dot(probes.weights, np.square(probes.positions))
    probe_var = np.sum(foot.major ** 2, axis=1) * spread
    floor = np.maximum(foot.read_variance, gaussian_pyramid.SOURCE_VARIANCE)
    spread_out = major_var > floor
    assert spread_out.mean() > 0.5
    assert np.allclose((probe_var + floor)[spread_out],
                       major_var[spread_out], rtol=1e-6)
    assert np.all(probe_var[~spread_out] == 0.0)


def _pixel_integral(source, t0, J, n=96):
    """The Blackman-Harris pixel's integral of ``source`` over linearised footprints
    (a dense midpoint quadrature): what a converged render of the node shows."""
    grid = (np.arange(n) + 0.5) / n * 2 - 1
    gx, gy = np.meshgrid(grid, grid)
    weights = BH.evaluate(gx, gy).ravel()
    offsets = np.stack([gx.ravel(), gy.ravel()], -1) * BH.radius_px
    keep = weights > 0
    weights, offsets = weights[keep] / weights[keep].sum(), offsets[keep]
    truth = 0.0
    for w, q in zip(weights, offsets):
        truth = truth + w * source(t0 + np.einsum("nij,j->ni", J, q))
    return truth


def _mirror(texture, t0, J, source):
    levels = gaussian_pyramid.bake_levels(texture.astype(np.float32), "repeat")
    atlas, table = node_atlas.build_atlas(levels, "repeat", dtype=np.float16)
    return node_filter.filter_lookups(atlas, table, texture.shape[1::-1], t0, J,
                                      BH.second_moment_px2(), reconstruction.variance("linear"),
                                      node_filter.probes(BH, PROBES), source=source)


def test_grazing_plane_mirror_is_within_6e_5_of_the_blackman_harris_integral():
    """1 spp as a user renders it is the pixel filter's integral of the node's look: the
    mirror's probes (the default preset's count) against a dense quadrature of the
    Blackman-Harris pixel. Measured 5.7e-5 with 20 probes, 3.3e-5 with 24 (docs/math.md
    §8: the horizon band needs the probes; the default trades it for time)."""
    texture = real_textures()["brick"]
    view = synthetic.plane_view((128, 128), (512, 512))
    mask = view.covered.copy()
    mask[:, 1::4] = mask[:, 2::4] = mask[:, 3::4] = False
    t0, J = view.t0[mask], view.J[mask]
    source = node_filter.source_read(texture, "repeat", "linear")
    truth = _pixel_integral(source, t0, J)
    got = _mirror(texture, t0, J, source)
    assert nmse(got, truth) <= 6e-5
    point = source(t0)  # the node at the pixel centre: what SVM renders at 1 spp
    assert nmse(point, truth) > 100 * nmse(got, truth)


def test_footprints_of_a_texel_or_two_are_the_pixels_blur_not_the_nodes_point_read():
    """The grazing plane at 512^2: its near band sees a texel or two per pixel, between
    the texels' B-spline (level 0) and level 1. Measured: NMSE 4e-5 (2.1e-3 when that
    band blended the node's centre read with level 1, docs/math.md section 8)."""
    texture = real_textures()["brick"]
    view = synthetic.plane_view((512, 512), (512, 512))
    near = synthetic.bands(view)["near"]
    pixels = np.argwhere(near)[np.random.default_rng(3).choice(int(near.sum()), 1500,
                                                                replace=False)]
    t0, J = view.t0[tuple(pixels.T)], view.J[tuple(pixels.T)]
    source = node_filter.source_read(texture, "repeat", "linear")
    truth = _pixel_integral(source, t0, J, n=64)
    foot = node_filter.plan(J, BH.second_moment_px2(), 1 / 6, node_filter.probes(BH, 24), 19)
    assert np.mean(foot.read_variance < 1.0) > 0.5  # the band this test is about
    assert nmse(_mirror(texture, t0, J, source), truth) <= 1e-4


def test_footprints_magnified_across_but_long_are_blurred_along_their_length():
    """Where a footprint is finer than the texels' B-spline across (``b`` < 1/3) but a few
    texels long, the node's centre read blended in must not cost the blur along its
    length: the blend follows the footprint's area (sqrt(b V1)). bench renders' zone plate
    (sRGB-decoded, every frequency up to Nyquist) on the grazing plane at 512^2, those
    footprints: measured 3.6e-4 against the Blackman-Harris integral of the Linear look
    (9.7e-3 when the blend followed b alone, docs/math.md section 8)."""
    size = 512
    offsets = np.arange(size) - (size - 1) / 2
    plate = np.round((0.5 + 0.4 * np.cos(np.pi / (np.sqrt(2.0) * size)
                                         * (offsets[None, :] ** 2 + offsets[:, None] ** 2)))
                     * 65535) / 65535
    texture = srgb_to_linear(plate)[:, :, None]
    view = synthetic.plane_view((512, 512), (size, size))
    t0, J = view.t0[view.covered], view.J[view.covered]
    foot = node_filter.plan(J, BH.second_moment_px2(), 1 / 6, node_filter.probes(BH, PROBES), 19)
    lengths = np.sqrt(np.linalg.eigvalsh(np.einsum("nij,nkj->nik", J, J))[:, 1])
    chosen = np.flatnonzero((foot.read_variance < 1 / 3) & (lengths > 1.5))
    chosen = np.random.default_rng(5).choice(chosen, 1500, replace=False)
    t0, J = t0[chosen], J[chosen]
    source = node_filter.source_read(texture, "repeat", "linear")
    truth = _pixel_integral(source, t0, J, n=64)
    assert nmse(_mirror(texture, t0, J, source), truth) <= 6e-4


@pytest.mark.parametrize("wrap", ["repeat", "extend", "clip", "mirror"])
def test_a_million_random_footprints_give_finite_bounded_values(wrap):
    texture = real_textures()["grass"][:128, :96].astype(np.float32)
    levels = gaussian_pyramid.bake_levels(texture, wrap)
    atlas, table = node_atlas.build_atlas(levels, wrap, dtype=np.float16)
    rng = np.random.default_rng(7)
    n = 250_000  # four wraps: a million footprints
    t0 = rng.uniform(-1e9, 1e9, (n, 2)) * (rng.uniform(size=(n, 1)) < 0.1) + \
        rng.uniform(-300, 300, (n, 2))
    J = rng.standard_normal((n, 2, 2)) * np.exp(rng.uniform(-20, 25, (n, 1, 1)))
    J[rng.uniform(size=n) < 0.02] = np.nan
    J[rng.uniform(size=n) < 0.02] = np.inf
    J[rng.uniform(size=n) < 0.02, 1] = 0.0  # rank one
    got = node_filter.filter_lookups(atlas, table, (96, 128), t0, J, BH.second_moment_px2(),
                                     1 / 6, node_filter.probes(BH, 12), wrap=wrap)
    assert np.all(np.isfinite(got))
    lo, hi = texture.min(), texture.max()
    # cubic coefficients ring a little; the mean of the texture bounds nothing finer
    assert got.min() >= lo - 0.1 * (hi - lo) and got.max() <= hi + 0.1 * (hi - lo)


def test_node_atlas_bakes_once_into_the_cache(tmp_path):
    from ewa_texture_filter.core import cache
    path = tmp_path / "brick.png"
    Image.fromarray(skimage.data.brick()).save(path)
    first = cache.ensure_node_atlas(path, tmp_path / "out", "repeat")
    again = cache.ensure_node_atlas(path, tmp_path / "out", "repeat")
    assert first.baked and not again.baked and first.path == again.path
    atlas, meta = exr.read(first.path, kind=node_atlas.KIND)
    table, _ = exr.read(node_atlas.table_path(first.path), kind=node_atlas.TABLE_KIND)
    assert table.shape == (1, meta["levels"], 4)
    assert atlas.shape[:2] == (meta["atlas_height"], meta["atlas_width"])
    size = os.path.getsize(first.path) + os.path.getsize(node_atlas.table_path(first.path))
    raw = 512 * 512  # the 8-bit grey source's pixels
    assert size < 12 * raw  # half-float levels, 3x the texels, zip-compressed


@pytest.mark.parametrize("row_by_row", [False, True])
@pytest.mark.parametrize("channels, size, wrap, blend", [
    (3, (45, 31), "repeat", "linear"), (4, (20, 33), "mirror", "cubic"),
    (1, (17, 9), "clip", None), (2, (1, 1), "extend", "linear")])
def test_the_streamed_atlas_is_the_atlas_of_the_levels_in_memory(tmp_path, monkeypatch, channels,
                                                                  size, wrap, blend, row_by_row):
    """bake_atlas writes level by level and channel by channel into its file (assembled in
    memory when small, or written row by row where it belongs, as a large one is); the
    atlas is bit for bit build_atlas of bake_levels of the whole texture (its node
    texels), with the clamped count and the content hash of the whole array."""
    from ewa_texture_filter.core import encoded_texels, source_image
    if row_by_row:
        monkeypatch.setattr(exr, "_ASSEMBLED_BYTES", 0)
    codes = np.random.default_rng(channels).integers(0, 256, size + (channels,), dtype=np.uint8)
    codes[0, 0, :] = 255
    path = source_image.save_pixels(str(tmp_path / "t.png"), codes)
    meta = node_atlas.bake_atlas(path, tmp_path / "a.exr", wrap, encoded_blend=blend)
    atlas, read_meta = exr.read(tmp_path / "a.exr", kind=node_atlas.KIND)
    texels = source_image.load_texture(path).pixels
    if blend:
        texels = encoded_texels.node_texels(texels, blend, wrap)
    levels = gaussian_pyramid.bake_levels(texels, wrap)
    clamped = sum(int(np.count_nonzero(np.abs(level) > 65504)) for level in levels)
    expected, table = node_atlas.build_atlas(
        [np.clip(level, -65504, 65504) for level in levels], wrap, dtype=np.float16)
    assert atlas.dtype == np.float16 and atlas.tobytes() == expected.tobytes()
    assert meta == read_meta and meta["clamped_values"] == clamped
    assert meta["content_hash"] == exr.content_hash(expected)
    levels_table, _ = exr.read(node_atlas.table_path(tmp_path / "a.exr"))
    assert np.array_equal(levels_table[0], table)


# -- renders -----------------------------------------------------------------------------

def run_job(folder, textures, res=64, spp=1, python=None, extension_zip=None, **options):
    folder.mkdir(parents=True, exist_ok=True)
    job = {"out_dir": str(folder), "textures": [str(t) for t in textures], "res": res, "spp": spp,
           **options}
    path = folder / "job.json"
    path.write_text(json.dumps(job))
    env = dict(os.environ)
    if extension_zip is not None:
        env.update(EWA_EXTENSION_ZIP=extension_zip,
                   BLENDER_USER_RESOURCES=str(folder / "user-resources"))
    result = subprocess.run([python or sys.executable, JOB, str(path)], capture_output=True,
                            text=True, cwd=folder, env=env)
    assert result.returncode == 0, f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return json.loads((folder / "result.json").read_text())


def read(folder, name):
    import OpenImageIO as oiio
    return oiio.ImageBuf(str(folder / f"{name}.exr")).get_pixels(oiio.FLOAT)


@pytest.fixture(params=["5.0", "4.2", "5.2", "5.2 .tx"])
def blender(request):
    """run_job's keyword arguments per Blender: 5.0.1 runs the repository's add-on, 4.2
    LTS and 5.2 LTS the built extension; 5.2 with its texture cache as it comes (on,
    streaming the tiled atlas the add-on bakes there), and with it auto-generating
    mipmapped .tx files for every file image (the atlases must still be read as baked)."""
    if request.param == "5.0":
        return {}
    python = bpy42_python() if request.param == "4.2" else bpy52_python()
    return {"python": python, "extension_zip": request.getfixturevalue("package"),
            "auto_texture_cache": request.param == "5.2 .tx"}


def cached_by_5_2(result):
    """Whether the job's Blender read its images through 5.2's texture cache (on there)."""
    return tuple(result["version"][:2]) >= (5, 2)


@pytest.fixture(scope="module")
def brick(tmp_path_factory):
    path = tmp_path_factory.mktemp("tex") / "brick.png"
    Image.fromarray(skimage.data.brick()).save(path)
    return path


def test_render_matches_the_mirror_runs_without_osl_and_without_the_add_on(tmp_path, brick,
                                                                           blender):
    result = run_job(tmp_path, [brick], res=96, **blender)
    assert result["path"] == "nodes" and not result["osl"]  # the default preset's path
    assert set(result["types"]) <= SVM_NODES | SKIPPED_BY_CYCLES, \
        set(result["types"]) - SVM_NODES - SKIPPED_BY_CYCLES
    assert "ShaderNodeScript" not in result["types"] and "ShaderNodeBump" in result["types"]
    assert result["groups"][0]["probes"] == PROBES
    render, svm = read(tmp_path, "nodes"), read(tmp_path, "svm")
    covered = render[:, :, 3] > 0.999
    assert np.isfinite(render).all() and render[:, :, :3].min() >= 0.0
    # the mirror fed the same footprints (the plane's exact Jacobian)
    texture = source_image.load_texture(str(brick)).pixels
    atlas, meta = exr.read(result["groups"][0]["atlas"], kind=node_atlas.KIND)
    assert meta["file_form"] == ("tiled" if cached_by_5_2(result) else "scanline")
    table, _ = exr.read(node_atlas.table_path(result["groups"][0]["atlas"]))
    view = synthetic.plane_view((96, 96), (512, 512))
    inside = covered & view.covered
    mirror = node_filter.filter_lookups(
        atlas, table[0], (512, 512), view.t0[inside], view.J[inside], BH.second_moment_px2(),
        reconstruction.variance("linear"), node_filter.probes(BH, PROBES),
        source=node_filter.source_read(texture, "repeat", "linear"))
    assert nmse(render[:, :, :1][inside], mirror) <= 1e-6
    assert nmse(svm[:, :, :1][inside], mirror) > 1e-2  # Blender's node at 1 spp is far off
    if cached_by_5_2(result):
        # 5.2's cache is not repeatable: one file rendered twice without the add-on
        # differs by up to 8.5e-6 (the converted node's own read of its .tx, measured)
        assert nmse(read(tmp_path, "noaddon"), render) <= 1e-10
    else:
        assert np.array_equal(read(tmp_path, "noaddon"), render)


@pytest.mark.parametrize("version", ["5.0", "4.2"])
def test_an_atlas_baked_tiled_as_on_5_2_renders_the_same_before_5_2(tmp_path, brick, version,
                                                                   request):
    """A .blend baked on 5.2 (tiled, mip-mapped, zip atlases) rendered by 4.2 or 5.0, which
    load the file whole: the pixels of their own uncompressed scanline atlas (4.2 to float
    rounding: 12 of 9216 values 1.3e-7 apart, measured)."""
    blender = {} if version == "5.0" else {"python": bpy42_python(),
                                           "extension_zip": request.getfixturevalue("package")}
    renders = {}
    for form in ("scanline", "tiled"):
        result = run_job(tmp_path / form, [brick], res=48, file_form=form, **blender)
        assert exr.read_meta(result["groups"][0]["atlas"])["file_form"] == form
        renders[form] = read(tmp_path / form, "nodes")
    assert renders["tiled"][:, :, 3].mean() > 0.3  # the plane is in the frame
    assert np.abs(renders["scanline"] - renders["tiled"]).max() <= 1e-6


def test_the_camera_decides_the_probe_count_and_the_render_matches_the_mirror(tmp_path, brick):
    """The plane seen at 45 degrees: the rays the add-on casts find footprints no more
    elongated than 2.5, its graph runs 8 of the preset's 20 probes (the sidebar says so),
    and the render is the mirror's with 8 probes."""
    camera = {"location": [0.0, -4.5, 4.5], "rotation_deg": [45.0, 0.0, 0.0]}
    result = run_job(tmp_path, [brick], res=64, camera=camera)
    assert result["groups"][0]["probes"] == 8
    assert result["status"] == [f"Node path, 8 of {PROBES} probes (1 spp: the footprints the "
                                "camera sees need no more)"]
    render = read(tmp_path, "nodes")
    texture = source_image.load_texture(str(brick)).pixels
    atlas, _ = exr.read(result["groups"][0]["atlas"], kind=node_atlas.KIND)
    table, _ = exr.read(node_atlas.table_path(result["groups"][0]["atlas"]))
    view = synthetic.plane_view((64, 64), (512, 512), camera=(0.0, -4.5, 4.5), pitch_deg=45.0)
    inside = (render[:, :, 3] > 0.999) & view.covered
    mirror = node_filter.filter_lookups(
        atlas, table[0], (512, 512), view.t0[inside], view.J[inside], BH.second_moment_px2(),
        reconstruction.variance("linear"), node_filter.probes(BH, 8),
        source=node_filter.source_read(texture, "repeat", "linear"))
    assert inside.mean() > 0.9
    assert nmse(render[:, :, :1][inside], mirror) <= 1e-6


@pytest.mark.parametrize("extension", ["EXTEND", "CLIP", "MIRROR"])
def test_render_matches_the_mirror_in_every_extension_mode(tmp_path, brick, extension):
    """The plane's UVs from -0.5 to 1.5: the texture and what each mode makes outside it
    (Extend and Repeat wrap in atlas coordinates, Clip and Mirror in the level's texels)."""
    result = run_job(tmp_path, [brick], res=64, uv_scale=2.0, uv_offset=-0.5,
                     extension=extension)
    render = read(tmp_path, "nodes")
    covered = render[:, :, 3] > 0.999
    texture = source_image.load_texture(str(brick)).pixels
    atlas, meta = exr.read(result["groups"][0]["atlas"], kind=node_atlas.KIND)
    table, _ = exr.read(node_atlas.table_path(result["groups"][0]["atlas"]))
    view = synthetic.plane_view((64, 64), (512, 512), tiles=2.0)
    inside = covered & view.covered
    t0 = view.t0[inside] + np.array([-0.5 * 512, 0.5 * 512])  # u + offset, (1 - v - offset)
    wrap = extension.lower()
    mirror = node_filter.filter_lookups(
        atlas, table[0], (512, 512), t0, view.J[inside], BH.second_moment_px2(),
        reconstruction.variance("linear"), node_filter.probes(BH, PROBES), wrap=wrap,
        source=node_filter.source_read(texture, wrap, "linear"))
    assert inside.mean() > 0.3
    assert nmse(render[:, :, :1][inside], mirror) <= 1e-6


#: Filter shapes a built tree is checked for: the default, each other wrap branch, alpha
#: and straight alpha, a UDIM set, the Cubic look (no magnified blend).
GRAPH_SHAPES = [
    {"count": PROBES, "wrap": "repeat", "recon": 1 / 6, "alpha": False, "straight": False,
     "tiled": False},
    {"count": 2, "wrap": "clip", "recon": 1 / 6, "alpha": True, "straight": True, "tiled": False},
    {"count": 3, "wrap": "mirror", "recon": 1 / 3, "alpha": False, "straight": False,
     "tiled": True},
    {"count": 12, "wrap": "extend", "recon": 1 / 12, "alpha": True, "straight": False,
     "tiled": False},
]


def _read_netlist(entries):
    """The netlist ``graph_job`` read back from a Blender tree, as ``core.netlist`` data."""
    specs = []
    for entry in entries:
        inputs = {}
        for socket, value in entry["inputs"]:
            if isinstance(value, dict):
                value = netlist.Link(value["node"], value["key"])
            inputs[socket] = tuple(value) if isinstance(value, list) else value
        props = dict(entry["props"])
        for key in ("sockets", "ramp"):
            if key in props:
                props[key] = tuple(tuple(item) for item in props[key])
        specs.append(netlist.NodeSpec(entry["name"], entry["type"], props, inputs))
    return specs


def test_a_built_tree_computes_the_filters_expressions(tmp_path, blender):
    """The filter's tree as the add-on builds it in Blender (and copies it per texture),
    read back node by node and evaluated as Cycles evaluates each node, gives what the
    expressions give (the mirror): on the grazing plane's footprints (its Geometry, Bump
    and camera nodes modelled), random atlases, every branch of the graph."""
    from test_expr import _atlas, _plane_model
    folder = tmp_path / "graph"
    folder.mkdir()
    (folder / "job.json").write_text(json.dumps({"out_dir": str(folder), "shapes": GRAPH_SHAPES}))
    env = dict(os.environ)
    if blender.get("extension_zip"):
        env.update(EWA_EXTENSION_ZIP=blender["extension_zip"],
                   BLENDER_USER_RESOURCES=str(folder / "user-resources"))
    done = subprocess.run([blender.get("python") or sys.executable, GRAPH_JOB,
                           str(folder / "job.json")], capture_output=True, text=True, env=env)
    assert done.returncode == 0, done.stderr[-3000:]
    results = json.loads((folder / "result.json").read_text())
    for case, result in zip(GRAPH_SHAPES, results):
        texture, atlas, table = _atlas(case["wrap"], 4 if case["alpha"] else 1)
        points, _, _ = _plane_model((24, 24))
        rng = np.random.default_rng(1)
        points.inputs.update({"Sequence": 0.0, "Source Color": rng.uniform(0, 1, (points.n, 3)),
                              "Source Alpha": rng.uniform(0, 1, points.n)})
        points.values.update({"EWA Kernel Variance": BH.second_moment_px2(),
                              "EWA Width": texture.shape[1], "EWA Height": texture.shape[0],
                              "EWA Atlas Width": atlas.shape[1],
                              "EWA Atlas Height": atlas.shape[0], "EWA Levels": len(table)})
        read = lambda pixels: (lambda c, i, e: reconstruction.read_image(pixels, c, i.lower(),
                                                                           e.lower()))
        points.images = {node_filter.ATLAS_SLOT: read(atlas),
                         node_filter.TABLE_SLOT: read(table.reshape(1, -1, 4))}
        shape = node_filter.Shape(node_filter.probes(BH, case["count"]), case["wrap"],
                                  case["recon"], alpha=case["alpha"], straight=case["straight"],
                                  tiled=case["tiled"])
        outputs = node_filter.graph(shape)
        want = dict(zip(outputs, expr.evaluate(list(outputs.values()), points)))
        got = netlist.run_netlist(_read_netlist(result["read"]), points)
        assert result["nodes"] == result["lowered"], case  # one node per netlist entry
        for name in node_filter.OUTPUTS:
            assert np.all(np.isfinite(want[name]))
            # the tree's constants are float32, as Blender keeps socket values
            assert np.allclose(got[name], want[name], rtol=1e-6, atol=1e-7), (case, name)


def _udim_case(tmp_path, extension="REPEAT", **blender):
    """Tiles 1001, 1002 and 1011 (1012 missing) under the grazing plane (UVs 0 to 2),
    rendered on the node path: each tile's pixels against the mirror fed that tile's atlas,
    the missing tile's, the render; returns the render and the job's result."""
    brick = skimage.data.brick()
    images = {1001: brick, 1002: 255 - brick, 1011: np.ascontiguousarray(brick[::-1, ::-1])}
    folder = tmp_path / "tex"
    folder.mkdir()
    for number, pixels in images.items():
        Image.fromarray(pixels).save(folder / f"wall.{number}.png")
    result = run_job(tmp_path / "run", [folder / "wall.1001.png"], res=64, uv_scale=2.0,
                     udim=True, extension=extension, **blender)
    assert not result["osl"] and result["status"] == [f"Node path, {PROBES} probes (1 spp)"]
    group = result["groups"][0]
    assert group["tiles"] == [1001, 1002, 1011] and "<UDIM>" in group["atlas"]
    assert set(result["types"]) <= SVM_NODES | SKIPPED_BY_CYCLES
    render = read(tmp_path / "run", "nodes")
    table, _ = exr.read(group["table"], kind=node_atlas.TABLE_KIND)
    view = synthetic.plane_view((64, 64), (512, 512), tiles=2.0)
    covered = (render[:, :, 3] > 0.999) & view.covered
    uv = np.stack([view.t0[..., 0], 512.0 - view.t0[..., 1]], axis=-1)[covered] / 512.0
    numbers, local = udim.tile_of(uv)
    t0 = np.stack([local[:, 0], 1.0 - local[:, 1]], axis=1) * 512.0
    away = np.abs(uv - np.round(uv)).min(axis=1) > 1e-3  # the centre's tile is certain
    got = render[:, :, :3][covered]
    wrap = extension.lower()
    for number in images:
        sel = (numbers == number) & away
        atlas, _ = exr.read(node_atlas.tile_atlas_path(group["atlas"], number),
                            kind=node_atlas.KIND)
        texture = source_image.load_texture(str(folder / f"wall.{number}.png")).pixels
        mirror = node_filter.filter_lookups(
            atlas, table[0], (512, 512), t0[sel], view.J[covered][sel], BH.second_moment_px2(),
            reconstruction.variance("linear"), node_filter.probes(BH, PROBES), wrap=wrap,
            source=node_filter.source_read(texture, wrap, "linear"))
        assert sel.sum() > 150, (number, sel.sum())
        assert nmse(got[sel][:, :1], mirror) <= 1e-6, (number, nmse(got[sel][:, :1], mirror))
    missing = (numbers == 1012) & away
    assert missing.sum() > 150
    if extension == "CLIP":  # probes past the tile's edge read nothing, magenta or not
        assert np.all(got[missing][:, 1] == 0.0) and got[missing][:, 0].min() > 0.5
        assert np.abs(got[missing][:, 0] - got[missing][:, 2]).max() <= 1e-5
    else:
        assert np.abs(got[missing] - (1.0, 0.0, 1.0)).max() <= 1e-5
    return render, result


def test_udim_tiles_render_as_the_mirror_of_the_tile_under_each_point(tmp_path, blender):
    """Issue 15: a UDIM image on the node path. Each pixel filters the tile Cycles' node
    reads at its centre, in that tile's texels and extension mode, as the mirror fed that
    tile's atlas; where the image has no tile, magenta as Blender's node. Runs without OSL
    and renders the same without the add-on (5.2: through its texture cache, with and without
    .tx files auto-made)."""
    render, result = _udim_case(tmp_path, **blender)
    if cached_by_5_2(result):
        assert nmse(read(tmp_path / "run", "noaddon"), render) <= 1e-10
    else:
        assert np.array_equal(read(tmp_path / "run", "noaddon"), render)


def test_udim_tiles_clip_within_their_tile(tmp_path):
    """Clip (and Mirror) wrap in the level's texels, the graph's other branch than Repeat's
    and Extend's (``test_render_matches_the_mirror_in_every_extension_mode``): each tile on
    its own, as Blender's node does. A missing tile's magenta dims where the footprint
    reaches past the tile's edge, as a texture's texels would."""
    _udim_case(tmp_path, "CLIP")


def test_udim_tiles_of_different_sizes_keep_blenders_read_and_say_why(tmp_path):
    """The graph reads every tile with one layout: a set of tiles of different sizes keeps
    the converted node's read (the render is Blender's), the sidebar says why, and the
    bake leaves no atlas behind."""
    brick = skimage.data.brick()
    folder = tmp_path / "tex"
    folder.mkdir()
    Image.fromarray(brick).save(folder / "uneven.1001.png")
    Image.fromarray(brick[:256, :256]).save(folder / "uneven.1002.png")
    result = run_job(tmp_path / "run", [folder / "uneven.1001.png"], res=48, uv_scale=2.0,
                     udim=True)
    assert result["groups"] == []
    assert result["status"] == [
        "Blender's read: UDIM tiles of different sizes (the OSL path filters them)"]
    assert np.array_equal(read(tmp_path / "run", "nodes"), read(tmp_path / "run", "svm"))
    assert not any(name.startswith("uneven-nodes") for name in os.listdir(result["folder"]))


def read_aovs(path, count):
    import OpenImageIO as oiio
    channels = {}
    for part in range(oiio.ImageBuf(str(path)).nsubimages):  # one EXR part per pass
        buf = oiio.ImageBuf(str(path), part, 0)
        pixels = buf.get_pixels(oiio.FLOAT)
        for index, name in enumerate(buf.spec().channelnames):
            channels[name] = pixels[:, :, index]
    return [np.stack([channels[f"ViewLayer.tex{k}.{c}"] for c in "RGB"], axis=2)
            for k in range(count)]


def test_eight_textures_in_one_principled_material_fit_the_svm_stack(tmp_path, blender):
    """Issue 15: a Principled material with 8 converted textures (base colour, roughness,
    metallic, a Normal Map, ...) compiles in SVM (a graph over the 255-float stack renders
    empty) and each texture renders as it does alone: the add-on sequences the groups.
    Every texture is set to *colour* by hand (data takes Blender's read), so all 8 filter."""
    textures = []
    for k, name in enumerate(["brick", "grass", "gravel"] * 3):
        if len(textures) == 8:
            break
        pixels = getattr(skimage.data, name)()
        pixels = np.rot90(pixels, k % 4)[: 256 + 32 * k, : 320 - 16 * k]  # 8 distinct images
        path = tmp_path / f"tex{k}.png"
        Image.fromarray(np.ascontiguousarray(pixels)).save(path)
        textures.append(path)
    result = run_job(tmp_path / "job", textures, res=48, usage="colour", **blender)
    assert not result["osl"] and all(g["probes"] == PROBES for g in result["groups"])
    # one group waits for another: all but the first are sequenced
    assert sorted(result["sequence"]) == [False] + [True] * 7
    aovs = read_aovs(tmp_path / "job" / "aov.exr", 8)
    for k in range(8):
        alone = read(tmp_path / "job", f"alone_{k}")[:, :, :3]
        covered = alone.max(axis=2) > 0.0
        assert covered.mean() > 0.3, k
        assert aovs[k][covered].mean() > 0.05, f"texture {k} renders empty in the material"
        assert nmse(aovs[k][covered], alone[covered]) <= 1e-6, k


def test_data_and_bump_heights_take_blenders_read_and_the_colour_keeps_the_path(tmp_path):
    """Base colour, roughness, metallic and a Bump height: the base colour and the
    metallic (the Principled BSDF mixes its metal lobe by it) filter, the roughness is
    data (read where each sample lands, so the samples average the shading; at 1 spp
    where a jittered sample would land, from nodes every Cycles device compiles). The Bump
    also shows why a height never takes the path: Cycles evaluates it three times, the
    footprint's own Bump nodes inside lose their gradients, and Cycles merges the
    material's identical footprints, so even a colour texture set by hand rendered
    Blender's read. With every texture set to colour by hand, the three others filter and
    render as they do alone; the height still takes Blender's read."""
    textures = []
    for k, name in enumerate(["brick", "grass", "gravel", "brick"]):
        pixels = np.rot90(getattr(skimage.data, name)(), k)[: 256 + 32 * k, : 320 - 16 * k]
        textures.append(tmp_path / f"tex{k}.png")
        Image.fromarray(np.ascontiguousarray(pixels)).save(textures[-1])
    auto = run_job(tmp_path / "auto", textures, res=48, normal="bump")
    names = auto["group_names"]
    probes = {g["name"]: g["probes"] for g in auto["groups"]}
    jittered = "jitter blackman_harris width_px=1.5"
    assert [probes[name] for name in names] == [PROBES, jittered, PROBES, 0]
    assert auto["paths"][names[1]].startswith("Blender's read where a jittered sample lands")
    assert auto["paths"][names[2]].startswith("Node path")
    assert auto["paths"][names[3]].startswith("Blender's read: data in a Bump height")
    assert not auto["osl"]
    used = set(auto["types"]) - {"ShaderNodeOutputAOV"}  # the job's own outputs, per texture
    assert used <= SVM_NODES | SKIPPED_BY_CYCLES, used - SVM_NODES - SKIPPED_BY_CYCLES
    by_hand = run_job(tmp_path / "colour", textures, res=48, normal="bump", usage="colour")
    names = by_hand["group_names"]
    probes = {g["name"]: g["probes"] for g in by_hand["groups"]}
    assert [probes[name] for name in names] == [PROBES, PROBES, PROBES, 0]
    assert by_hand["paths"][names[3]].startswith("Blender's read: it feeds a Bump height")
    aovs = read_aovs(tmp_path / "colour" / "aov.exr", 4)
    for k in range(3):
        alone = read(tmp_path / "colour", f"alone_{k}")[:, :, :3]
        covered = alone.max(axis=2) > 0.0
        assert covered.mean() > 0.3, k
        assert nmse(aovs[k][covered], alone[covered]) <= 1e-6, k


#: The stress scenes of the OSL path (addon/bench/scenes.py STRESS) as node-path jobs.
STRESS = {
    "uv scale 1e9": {"uv_scale": 1e9},
    "uv offset 1e7": {"uv_offset": 1e7},
    "zero-area uv faces": {"uv_scale": 0.0, "uv_offset": 0.3},
    "mirrored uvs": {"uv_scale": -8.0},
    "plane at 89.9 degrees": {"camera": {"location": [0, -8.0, 0.004], "rotation_deg": [89.9, 0, 0]}},
    "silhouette": {"camera": {"location": [0, -10.5, 0.0], "rotation_deg": [90, 0, 0]}},
    "orthographic camera": {"camera": {"location": [0, -6, 5], "rotation_deg": [50, 0, 20],
                                       "type": "ORTHO", "ortho_scale": 4}},
    "bake pass": {"bake": 48},
}


@pytest.mark.parametrize("case", sorted(STRESS))
def test_stress_scenes_render_finite_non_negative_values(tmp_path, brick, case):
    run_job(tmp_path, [brick], res=32, **STRESS[case])
    images = [read(tmp_path, "nodes")] + ([read(tmp_path, "bake")] if "bake" in STRESS[case] else [])
    for image in images:
        assert np.isfinite(image).all(), case
        assert image.min() >= 0.0, case
        assert image[..., :3].max() <= 1.0 + 1e-4, case  # brick's range: nothing overshoots


def test_a_scenes_probe_count_follows_the_footprints_it_reaches():
    """Near-isotropic footprints need few probes, elongated ones the preset's: the plane
    at 45 degrees (anisotropy up to 2.5) takes 8 of 20, as accurate as 20 against the
    pixel's integral (the mirror); the grazing plane, the tilted one and the tunnel keep
    20; magnified footprints take one."""
    kv = BH.second_moment_px2()
    probes_of = lambda count: node_filter.probes(BH, count)
    views = {"plane45": synthetic.plane_view((96, 96), (512, 512), camera=(0.0, -4.5, 4.5),
                                             pitch_deg=45),
             "grazing": synthetic.plane_view((96, 96), (512, 512)),
             "tunnel": synthetic.tunnel_view((96, 96), (512, 512))}
    counts = {name: node_filter.scene_probe_count(view.J[view.covered], kv, 1 / 6, probes_of,
                                                  PROBES) for name, view in views.items()}
    assert counts == {"plane45": 8, "grazing": PROBES, "tunnel": PROBES}
    magnified = np.tile(np.eye(2) * 0.3, (100, 1, 1))  # 0.3 texels per pixel
    assert node_filter.scene_probe_count(magnified, kv, 1 / 6, probes_of, PROBES) == 1
    # the 45-degree plane's footprints: 8 probes as accurate as the preset's 20
    texture = real_textures()["brick"]
    view = views["plane45"]
    t0, J = view.t0[view.covered][::5], view.J[view.covered][::5]
    source = node_filter.source_read(texture, "repeat", "linear")
    levels = gaussian_pyramid.bake_levels(texture.astype(np.float32), "repeat")
    atlas, table = node_atlas.build_atlas(levels, "repeat", dtype=np.float16)
    truth = _pixel_integral(source, t0, J, n=48)
    error = {count: nmse(node_filter.filter_lookups(atlas, table, (512, 512), t0, J, kv, 1 / 6,
                                                    probes_of(count), source=source), truth)
             for count in (4, 8, PROBES)}
    assert error[8] <= 1.02 * error[PROBES] and error[4] > 1.05 * error[PROBES]
