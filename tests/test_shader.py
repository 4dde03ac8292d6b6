# SPDX-License-Identifier: GPL-3.0-or-later
"""The OSL shader rendered by Cycles (bpy, headless) against the NumPy reference."""

import dataclasses
import os
import re
import sys

import numpy as np
import OpenImageIO as oiio
import pytest
from skimage import data

from ewa_texture_filter.core import footprint as fp
from ewa_texture_filter.core import (constants, exact, filter_spec, kernels, osl_atlas,
                                     preset_discovery, probe, reference, shader, udim, weightmap)
from ewa_texture_filter.core.metrics import nmse

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "blender"))
import jobs  # noqa: E402
from conftest import bpy42_python, bpy52_python  # noqa: E402
import scenes  # noqa: E402

OUTPUTS = ["Color", "footprint_x", "footprint_y", "center", "texels", "level", "fetches"]


def render(job, folder):
    jobs.run(job, folder)
    return {name: jobs.image(folder, name) for name in job["outputs"]}


WRAP_CODES = {"repeat": 0, "extend": 1, "clip": 2, "mirror": 3}


def brick_atlas(folder, wrap):
    png = str(folder / "brick.png")
    buf = oiio.ImageBuf(oiio.ImageSpec(512, 512, 1, oiio.UINT8))
    buf.set_pixels(oiio.ROI(), data.brick()[:, :, None])
    assert buf.write(png)
    atlas = str(folder / f"brick-{wrap}.exr")
    osl_atlas.bake_mip(png, atlas, wrap, dtype="float")
    return atlas, osl_atlas.read_mip(atlas)[0]


def footprints(images):
    mask = images["texels"][:, :, 0] > 0
    J = np.empty((int(mask.sum()), 2, 2))
    J[:, :, 0] = images["footprint_x"][mask][:, :2]
    J[:, :, 1] = images["footprint_y"][mask][:, :2]
    return mask, images["center"][mask][:, :2], J


@pytest.mark.parametrize("fold", [1, 2])
@pytest.mark.parametrize("wrap", sorted(WRAP_CODES))
def test_rendered_plane_matches_the_reference_fed_the_same_footprints(tmp_path, wrap, fold):
    atlas, levels = brick_atlas(tmp_path, wrap)
    # the plane's UVs run from -1.5 to 2.5: every wrap mode's seams are in view
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 4, "uv_offset": -1.5},
           "shader": {"atlas": atlas, "width": 512, "height": 512, "wrap": WRAP_CODES[wrap],
                      "fold": fold},
           "outputs": OUTPUTS}
    images = render(job, tmp_path)
    mask, t0, J = footprints(images)
    expected, stats = reference.mirror_filter(levels, t0, J, kernels.gaussian(), wrap=wrap,
                                              settings=fp.FilterSettings(fold=fold),
                                              return_stats=True)
    got = images["Color"][mask][:, :1]
    assert mask.sum() > 1500
    assert stats["level"].max() >= 2 and stats["anisotropy"].max() > 4
    assert nmse(got, expected) <= 1e-6
    assert np.abs(got - expected).max() <= 2e-3
    assert np.array_equal(images["level"][mask][:, 0], stats["level"])
    # neighbours share bilinear fetches: about 1/2 (pairs) or 1/4 (blocks) a fetch per texel
    ratio = images["fetches"][mask][:, 0].sum() / images["texels"][mask][:, 0].sum()
    assert ratio < (0.6 if fold == 1 else 0.4)


#: Renders as the add-on resolves them: (pixel filter, width, samples, settings changes,
#: UV tiles of the plane: 0.5 magnifies the near half).
RENDERS = {
    "Blackman-Harris 1.5, 1 spp": ("BLACKMAN_HARRIS", 1.5, 1, {}, 4),
    "Blackman-Harris 1.5, 64 spp": ("BLACKMAN_HARRIS", 1.5, 64, {}, 4),
    "Blackman-Harris 1.5, 256 spp, magnified": ("BLACKMAN_HARRIS", 1.5, 256, {}, 0.5),
    "Blackman-Harris 1.5, 4 spp, pairs": ("BLACKMAN_HARRIS", 1.5, 4, {"fold": "pairs"}, 4),
    "Box 1, 1 spp": ("BOX", 1.0, 1, {}, 4),
    "Gaussian 1.5, 16 spp": ("GAUSSIAN", 1.5, 16, {}, 4),
    "Blackman-Harris 2, quarter map": ("BLACKMAN_HARRIS", 2.0, 1,
                                       {"weight_source": "map", "map_layout": "quarter",
                                        "map_size": 128}, 4),
}


@pytest.mark.parametrize("name", sorted(RENDERS))
def test_the_scenes_pixel_filter_and_samples_match_the_reference(tmp_path, name):
    """The kernel of the scene's pixel filter (separable: the square's disc is walked) and
    one of many samples (scaled kernel, its budget, point samples finer than a texel),
    resolved once by filter_spec for both the shader and the NumPy reference."""
    kind, width, samples, changes, tiles = RENDERS[name]
    settings = dict(preset_discovery.find("Production").settings, **changes)
    spec = filter_spec.resolve(settings, filter_spec.PixelFilter(kind, width), samples)
    atlas, levels = brick_atlas(tmp_path, "repeat")
    inputs = dict(spec.shader_inputs(), atlas=atlas, width=512, height=512)
    weights = None
    if spec.weight_map_spec() is not None:
        map_spec = spec.weight_map_spec()
        weights = weightmap.bake(kernels.make(map_spec["kernel"], **map_spec["params"]),
                                 map_spec["layout"], map_spec["size"])
        inputs["weight_map"] = str(tmp_path / "weights.exr")
        weightmap.save(weights, inputs["weight_map"])
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": tiles}, "shader": inputs, "outputs": OUTPUTS}
    images = render(job, tmp_path)
    mask, t0, J = footprints(images)
    expected, stats = reference.mirror_filter(levels, t0, J, spec.sample_kernel, weights=weights,
                                              settings=spec.filter_settings(), return_stats=True)
    got = images["Color"][mask][:, :1]
    assert mask.sum() > 1500
    assert nmse(got, expected) <= 1e-6, name
    assert np.abs(got - expected).max() <= 2e-3
    assert np.array_equal(images["level"][mask][:, 0], stats["level"])
    # magnified, one of many samples reads the texel under it with one fetch
    point = (images["fetches"][mask][:, 0] == 1) & (images["texels"][mask][:, 0] == 1)
    assert (0.3 < point.mean() < 0.99) if tiles < 1 else point.mean() < 0.01


#: Magnified renders of smooth reconstructions: (interpolation, samples, fold, sRGB-encoded
#: blending as Cycles does for 8-bit sRGB images).
SMOOTH_RENDERS = {"Linear, 1 spp": ("linear", 1, "blocks", False),
                  "Cubic, 1 spp": ("cubic", 1, "blocks", False),
                  "Linear, 1 spp, pairs": ("linear", 1, "pairs", False),
                  "Linear, 256 spp": ("linear", 256, "blocks", False),
                  "Cubic, 256 spp": ("cubic", 256, "blocks", False),
                  "Linear, 1 spp, sRGB": ("linear", 1, "blocks", True),
                  "Cubic, 256 spp, sRGB": ("cubic", 256, "blocks", True)}


@pytest.mark.parametrize("name", sorted(SMOOTH_RENDERS))
def test_magnified_smooth_reconstructions_match_the_reference(tmp_path, name):
    """Linear and Cubic as the converted node read them: splats at one sample per pixel,
    the reconstruction at the centre for one of many samples, moment-matched weights far
    off (the plane runs from 8 pixels per texel to minification)."""
    kind, samples, fold, encoded = SMOOTH_RENDERS[name]
    settings = dict(preset_discovery.find("Production").settings, fold=fold)
    spec = filter_spec.resolve(settings, filter_spec.PixelFilter("BLACKMAN_HARRIS", 1.5), samples)
    atlas, levels = brick_atlas(tmp_path, "repeat")
    inputs = dict(spec.shader_inputs(), atlas=atlas, width=512, height=512,
                  interpolation=constants.RECON_CODES[kind], srgb_encoded=int(encoded))
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 0.25}, "shader": inputs, "outputs": OUTPUTS}
    images = render(job, tmp_path)
    mask, t0, J = footprints(images)
    settings = dataclasses.replace(spec.filter_settings(), reconstruction=kind,
                                   srgb_encoded=encoded)
    expected, stats = reference.mirror_filter(levels, t0, J, spec.sample_kernel,
                                              settings=settings, return_stats=True)
    got = images["Color"][mask][:, :1]
    assert mask.sum() > 1500
    assert nmse(got, expected) <= 1e-6, name
    assert np.abs(got - expected).max() <= 2e-3
    assert np.array_equal(images["level"][mask][:, 0], stats["level"])
    texels = images["texels"][mask][:, 0]
    if samples == 1:  # magnified pixels splat over several texels
        splat = fp.plan(J, spec.sample_kernel, 512, 512, settings).splat
        assert 0.2 < splat.mean() < 0.95
        assert (texels[splat] >= 4).all()
        # float32 may zero a weight at the support's edge that float64 keeps
        assert np.mean(texels[splat] == stats["texels"][splat]) > 0.95
    else:  # one fetch (Linear) or four (Cubic) at the centre
        point = texels == 1
        assert 0.2 < point.mean() < 0.99


@pytest.mark.parametrize("option", ["periodic", "black"])
def test_no_fetch_depends_on_the_renderers_wrap_option(tmp_path, option):
    """Blender 5.2 and OptiX ignore texture() options: switching every fetch's wrap
    option must not change the frame, since all fetches stay inside the atlas."""
    atlas, _ = brick_atlas(tmp_path, "repeat")
    source = shader.source()
    calls = re.findall(r"\btexture\((?:atlas|map|orientation_probe|tiles),", source)
    assert len(calls) == source.count('"wrap", "clamp"') == 5  # every fetch says clamp
    variant = tmp_path / "variant.osl"
    variant.write_text(source.replace('"wrap", "clamp"', f'"wrap", "{option}"'))
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 4, "uv_offset": -1.5},
           "shader": {"atlas": atlas, "width": 512, "height": 512, "fold": 2,
                      "orientation_probe": probe.ensure_probe(tmp_path)},
           "outputs": ["Color"]}
    base = render(job, tmp_path / "base")["Color"]
    switched = render(dict(job, shader_file=str(variant)), tmp_path / "switched")["Color"]
    assert base[:, :, 0].max() > 0.1
    assert np.abs(base - switched).max() <= 1e-6


STRESS = {
    "uv scale 1e-6": {"plane": {"size": 4, "uv_tiles": 1e-6}},
    "uv scale 1e6": {"plane": {"size": 4, "uv_tiles": 1e6}},
    "uv scale 1e9": {"plane": {"size": 4, "uv_tiles": 1e9}},  # texel indices beyond int range
    "uv offset 1e7": {"plane": {"size": 4, "uv_tiles": 4, "uv_offset": 1e7}},
    "plane at 89.9 degrees": {"camera": {"location": [0, -2.0, 0.004], "rotation_deg": [89.9, 0, 0]}},
    "mirrored uvs": {"plane": {"size": 4, "uv_tiles": -4}},
    "zero-area uv faces": {"plane": {"size": 4, "uv_tiles": 0.0, "uv_offset": 0.3}},
    "orthographic camera": {"camera": {"location": [0, -2.2, 2], "rotation_deg": [50, 0, 20],
                                       "type": "ORTHO", "ortho_scale": 4}},
    "bake pass": {"bake": {"size": 48}, "plane": {"size": 2, "uv_tiles": 2}},
}


@pytest.mark.parametrize("panorama", ["EQUIRECTANGULAR", "FISHEYE_EQUISOLID"])
def test_panoramic_cameras_take_the_ray_cone_and_beat_the_image_node(tmp_path, panorama):
    """The raster transform does not describe a panoramic camera: with projective_camera
    off (the add-on sets it from the scene camera) camera rays take the ray cone."""
    source = scenes.linear_exr(str(tmp_path), "brick")
    atlas = str(tmp_path / "brick-mip.exr")
    osl_atlas.bake_mip(source, atlas, "repeat", dtype="float")
    base = {"resolution": 64, "plane": {"size": 20, "uv_tiles": 8},
            "camera": {"location": [0, -3, 1.0], "rotation_deg": [75, 0, 0], "type": "PANO",
                       "panorama": panorama}}
    ewa = render(dict(base, shader={"atlas": atlas, "width": 512, "height": 512,
                                    "projective_camera": 0}, outputs=["Color", "anisotropy"]),
                 tmp_path / "ewa")
    node = render(dict(base, material={"kind": "image", "image": source, "interpolation": "Linear",
                                       "osl": True}, outputs=["Color"]), tmp_path / "node")
    truth = render(dict(base, material={"kind": "image", "image": source,
                                        "interpolation": "Closest"}, outputs=["Color"],
                        samples=512, filter_width=2.0), tmp_path / "truth")
    mask = truth["Color"][:, :, 0] > 0
    errors = {name: nmse(image["Color"][:, :, 0], truth["Color"][:, :, 0], mask)
              for name, image in (("ewa", ewa), ("node", node))}
    assert np.isfinite(ewa["Color"]).all() and ewa["anisotropy"][:, :, 0].max() > 4
    assert errors["ewa"] < 0.75 * errors["node"], errors


@pytest.mark.parametrize("case", sorted(STRESS))
def test_stress_scenes_give_finite_plausible_pixels(tmp_path, case):
    png = str(tmp_path / "lifted.png")
    lifted = (data.brick() * 0.8 + 25).astype(np.uint8)  # every texel well above black
    buf = oiio.ImageBuf(oiio.ImageSpec(512, 512, 1, oiio.UINT8))
    buf.set_pixels(oiio.ROI(), lifted[:, :, None])
    assert buf.write(png)
    atlas = str(tmp_path / "lifted.exr")
    osl_atlas.bake_mip(png, atlas, "repeat", dtype="float")
    levels, _ = osl_atlas.read_mip(atlas)
    job = {"resolution": 48, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 4},
           "shader": {"atlas": atlas, "width": 512, "height": 512},
           "outputs": ["Color", "texels"]}
    job.update(STRESS[case])
    if "bake" in job:
        job["outputs"] = ["Color"]  # a bake writes the one output it bakes
    images = render(job, tmp_path)
    color = images["Color"][:, :, :3]
    covered = np.ones(color.shape[:2], bool) if case == "bake pass" else images["texels"][:, :, 0] > 0
    assert covered.sum() > 100
    assert np.isfinite(color).all()
    magenta = (color[:, :, 0] > 0.9) & (color[:, :, 1] < 0.1) & (color[:, :, 2] > 0.9)
    assert not magenta.any()
    low, high = levels[0].min(), levels[0].max()
    assert color[covered].min() >= low - 1e-4 and color[covered].max() <= high + 1e-4
    if case == "bake pass":  # baked texels follow the texture, not one flat value
        assert color[:, :, 0].std() > 0.01
    if case in ("uv scale 1e6", "uv scale 1e9"):  # the footprint covers the texture many times
        assert color[covered][:, 0] == pytest.approx(levels[0].mean(), abs=1e-4)


def test_texture_seen_in_a_flat_mirror_matches_the_direct_view(tmp_path):
    """Reflected rays take the ray-cone footprint (eq. 17): a ceiling seen in a mirror
    from height 0.4 is the same picture as a floor seen directly from height 1.2."""
    atlas, _ = brick_atlas(tmp_path, "repeat")
    direct = {"resolution": 96, "camera": {"location": [0, -10.5, 1.2], "rotation_deg": [84, 0, 0]},
              "plane": {"size": 20, "uv_tiles": 8},
              "shader": {"atlas": atlas, "width": 512, "height": 512}, "outputs": ["Color", "level"]}
    mirrored = dict(direct, camera={"location": [0, -10.5, 0.4], "rotation_deg": [84, 0, 0]},
                    mirror={"height": 0.8})
    a, b = render(direct, tmp_path / "direct"), render(mirrored, tmp_path / "mirrored")
    covered = a["level"][:, :, 0] >= 0
    covered &= a["Color"][:, :, 0] > 0
    rows = np.flatnonzero(covered.any(axis=1))
    covered[: rows[0] + 4] = False  # leave out the horizon line
    assert covered.sum() > 3000 and a["level"][covered].max() >= 3
    x, y = a["Color"][covered][:, 0], b["Color"][covered][:, 0]
    assert nmse(y, x) <= 1e-3


def assert_alike(other, current):
    """Two Blenders' renders of one scene agree: nearly every value within 1e-5 and none
    beyond 5e-4. Each Blender's OSL compiles the script with its own LLVM for this CPU:
    5.0 and 5.2 on an Intel Xeon host differed by at most 1.3e-4, in 18 of 16384 values
    above 1e-5, the median 0 (on AMD EPYC hosts within 1e-4)."""
    difference = np.abs(other - current)
    assert difference.max() <= 5e-4, difference.max()
    assert np.mean(difference > 1e-5) <= 0.005, np.mean(difference > 1e-5)


@pytest.mark.parametrize("version", ["4.2", "5.2"])
def test_other_blenders_render_what_5_0_renders(tmp_path, version):
    """The same scene built in code renders the same on 4.2 LTS (Script node compiled in
    C++), 5.0 (compiled through the bundled oslquery) and 5.2 LTS (texture() through
    Cycles' own image manager, rows counted from the bottom: the orientation probe)."""
    python = {"4.2": bpy42_python, "5.2": bpy52_python}[version]()
    atlas, _ = brick_atlas(tmp_path, "mirror")
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 4, "uv_offset": -1.5},
           "shader": {"atlas": atlas, "width": 512, "height": 512, "wrap": 3, "fold": 2,
                      "orientation_probe": probe.ensure_probe(tmp_path)},
           "outputs": ["Color", "level"]}
    jobs.run(job, tmp_path / "other", python=python)
    current = render(job, tmp_path / "v50")
    other = {name: jobs.image(tmp_path / "other", name) for name in job["outputs"]}
    assert other["level"][:, :, 0].max() >= 2
    assert_alike(other["Color"], current["Color"])


@pytest.mark.parametrize("scene", ["grazing", "tunnel"])
def test_filter_accuracy_against_the_exact_gaussian_pixel(tmp_path, scene):
    """BENCHMARK test 1 on a small frame: EWA within NMSE 1e-4 of the exact integral in
    every band, and at least 30x closer than the Image Texture node with OSL shading."""
    source = scenes.linear_exr(str(tmp_path), "brick")
    atlas = str(tmp_path / "brick-mip.exr")
    osl_atlas.bake_mip(source, atlas, "repeat", dtype="float")
    levels, _ = osl_atlas.read_mip(atlas)
    view, bands, geometry = scenes.scene_view(scene, 128, (512, 512))
    mask = scenes.interior(view.covered)
    truth = np.zeros(mask.shape)
    truth[mask] = exact.exact_filter(levels[0].astype(np.float64), view.t0[mask], view.J[mask])[:, 0]
    ewa = render(dict(geometry, resolution=128, material={"kind": "ewa"}, outputs=["Color"],
                      shader={"atlas": atlas, "width": 512, "height": 512}), tmp_path / "ewa")
    builtin = render(dict(geometry, resolution=128, outputs=["Color"], material={
        "kind": "image", "image": source, "interpolation": "Linear", "osl": True}), tmp_path / "oiio")
    for name, band in bands.items():
        inside = band & mask
        assert inside.sum() > 300, name
        ref = truth[inside]
        ours = nmse(ewa["Color"][:, :, 0][inside], ref)
        theirs = nmse(builtin["Color"][:, :, 0][inside], ref)
        assert ours <= 1e-4, (name, ours)
        assert theirs >= 30 * ours, (name, ours, theirs)


SOURCES = {  # name: (weight_source, layout code, core layout, indexing, size)
    "table in shader": (1, 0, "1d", "r2", 256),
    "1d map, r^2": (2, 0, "1d", "r2", 256),
    "1d map, r": (2, 1, "1d", "r", 256),
    "2d map": (2, 2, "2d", None, 256),
    "quarter map": (2, 3, "quarter", None, 128),
}


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_weight_sources_match_analytic_weights_and_the_reference(tmp_path, name):
    source, code, layout, indexing, size = SOURCES[name]
    atlas, levels = brick_atlas(tmp_path, "repeat")
    table = weightmap.bake(kernels.gaussian(), layout, size, indexing=indexing)
    path = str(tmp_path / "weights.exr")
    weightmap.save(table, path)
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 4},
           "shader": {"atlas": atlas, "width": 512, "height": 512}, "outputs": OUTPUTS}
    analytic = render(job, tmp_path / "analytic")
    mapped = render(dict(job, shader=dict(job["shader"], weight_source=source, weight_map=path,
                                          weight_layout=code, weight_map_size=size)),
                    tmp_path / "mapped")
    mask, t0, J = footprints(mapped)
    a, b = analytic["Color"][mask][:, 0], mapped["Color"][mask][:, 0]
    assert nmse(b, a) <= 1e-6
    expected = reference.mirror_filter(levels, t0, J, kernels.gaussian(), weights=table)[:, 0]
    assert nmse(b, expected) <= 1e-6


@pytest.mark.parametrize("wrap", ["repeat", "clip"])
def test_alpha_of_an_opaque_texture_is_its_coverage(tmp_path, wrap):
    """Without an alpha channel the texture is opaque: alpha 1, except what clip leaves
    outside — the reference filter of a texture of ones says how much."""
    atlas, levels = brick_atlas(tmp_path, wrap)
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 2, "uv_offset": -0.5},
           "shader": {"atlas": atlas, "width": 512, "height": 512, "wrap": WRAP_CODES[wrap]},
           "outputs": OUTPUTS + ["Alpha"]}
    images = render(job, tmp_path)
    mask, t0, J = footprints(images)
    ones = [np.ones_like(level) for level in levels]
    expected = reference.mirror_filter(ones, t0, J, kernels.gaussian(), wrap=wrap)[:, 0]
    alpha = images["Alpha"][mask][:, 0]
    assert np.abs(alpha - expected).max() <= 2e-3
    if wrap == "clip":
        assert (alpha < 0.01).sum() > 100 and (alpha > 0.99).sum() > 100


def test_rgba_texture_filters_colour_and_alpha_like_the_reference(tmp_path):
    rgba = np.dstack([data.astronaut(), (data.brick()[:, :, None] // 2 + 64)]).astype(np.uint8)
    png = str(tmp_path / "rgba.png")
    buf = oiio.ImageBuf(oiio.ImageSpec(512, 512, 4, oiio.UINT8))
    buf.set_pixels(oiio.ROI(), rgba)
    assert buf.write(png)
    atlas = str(tmp_path / "rgba.exr")
    osl_atlas.bake_mip(png, atlas, "repeat", dtype="float")
    levels, meta = osl_atlas.read_mip(atlas)
    assert meta["channels"] == 4
    job = {"resolution": 64, "camera": {"location": [0, -2.2, 0.6], "rotation_deg": [78, 0, 20]},
           "plane": {"size": 4, "uv_tiles": 4},
           "shader": {"atlas": atlas, "width": 512, "height": 512, "has_alpha": 1},
           "outputs": OUTPUTS + ["Alpha"]}
    images = render(job, tmp_path)
    mask, t0, J = footprints(images)
    expected = reference.mirror_filter(levels, t0, J, kernels.gaussian())
    got = np.concatenate([images["Color"][mask][:, :3], images["Alpha"][mask][:, :1]], axis=1)
    assert nmse(got, expected) <= 1e-6
    assert expected[:, 3].std() > 0.01  # alpha really varies


@pytest.mark.parametrize("scene", ["grazing", "tilted", "tunnel"])
def test_rebuilt_footprints_equal_the_analytic_scene(tmp_path, scene):
    """The shader's screen-space Jacobian (eq. 14) is the true one: it equals the
    analytic Jacobian of the same scene, which the exact reference integrates."""
    atlas, _ = brick_atlas(tmp_path, "repeat")
    view, _, geometry = scenes.scene_view(scene, 96, (512, 512))
    images = render(dict(geometry, resolution=96, outputs=["center", "footprint_x", "footprint_y"],
                         shader={"atlas": atlas, "width": 512, "height": 512}), tmp_path)
    mask = scenes.interior(view.covered)
    J = np.stack([images["footprint_x"][..., :2], images["footprint_y"][..., :2]], axis=-1)[mask]
    scale = np.abs(view.J[mask]).max(axis=(1, 2))
    relative = np.abs(J - view.J[mask]).max(axis=(1, 2)) / scale
    assert mask.sum() > 2000
    assert np.median(relative) < 1e-4
    # planes: float32 rounding only; the faceted tunnel: 1 % of pixels differ by ~1e-2
    assert np.percentile(relative, 99) < (2e-2 if scene == "tunnel" else 5e-4)
    # the shader shifts centres by whole texture periods (repeat): compare modulo 512
    offset = images["center"][..., :2][mask] - view.t0[mask]
    assert np.abs(offset - 512.0 * np.round(offset / 512.0)).max() < 0.1


# --- UDIM tiles ---------------------------------------------------------------

def udim_scene(folder, wrap, res, outputs):
    """A plane with its UVs over tiles 1001-1012 (1012 missing), seen at an angle, the
    tiles baked into one atlas: (job, levels per tile, view in UV units)."""
    tiles = scenes.udim_exrs(str(folder))
    atlas, table = str(folder / "udim-mip.exr"), str(folder / "udim-tiles.exr")
    meta = osl_atlas.bake_tiles(tiles, atlas, table, wrap, dtype="float")
    levels, _ = osl_atlas.read_tiles(atlas)
    view, geometry = scenes.uv_view("udim", res, 2, 4.0)
    job = dict(geometry, resolution=res, outputs=outputs, shader={
        "atlas": atlas, "tiles": table, "atlas_width": meta["width"],
        "atlas_height": meta["height"], "wrap": WRAP_CODES[wrap]})
    return job, levels, view


def per_tile(view, mask, levels):
    """Per pixel of ``mask``: the tile it reads, and its centre and Jacobian in that
    tile's texels."""
    uv = np.stack([view.t0[..., 0], 1.0 - view.t0[..., 1]], axis=-1)[mask]
    numbers, local = udim.tile_of(uv)
    size = np.array([levels[n][0].shape[1::-1] if n in levels else (1, 1) for n in numbers],
                    dtype=np.float64)
    t0 = np.stack([local[:, 0], 1.0 - local[:, 1]], axis=1) * size
    return numbers, uv, t0, view.J[mask] * size[:, :, None]


def magenta(pixels):
    return np.all(pixels[:, :3] == (1.0, 0.0, 1.0), axis=1)


@pytest.mark.parametrize("wrap", ["repeat", "clip"])
def test_udim_tiles_render_as_the_reference_of_the_tile_under_each_point(tmp_path, wrap):
    """Each point filters the tile Cycles' node picks, in that tile's own texels and
    extension mode (the shader's footprints fed to the NumPy mirror of that tile);
    where the image has no tile, magenta as Blender's node."""
    job, levels, view = udim_scene(tmp_path, wrap, 96, OUTPUTS)
    images = render(job, tmp_path)
    mask = scenes.interior(view.covered)
    numbers, uv, _, _ = per_tile(view, mask, levels)
    away = np.abs(uv - np.round(uv)).min(axis=1) > 1e-3  # the tile is certain here
    color = images["Color"][mask]
    counts = {n: int(((numbers == n) & away).sum()) for n in (1001, 1002, 1011, 1012)}
    assert min(counts.values()) > 300, counts
    assert magenta(color[(numbers == 1012) & away]).all()
    assert not magenta(color[(numbers != 1012) & away]).any()
    center = images["center"][mask][:, :2]
    J = np.stack([images["footprint_x"][mask][:, :2], images["footprint_y"][mask][:, :2]], axis=-1)
    for number in (1001, 1002, 1011):
        sel = (numbers == number) & away
        expected, stats = reference.mirror_filter(levels[number], center[sel], J[sel],
                                                  kernels.gaussian(), wrap=wrap, return_stats=True)
        got = color[sel][:, :3]
        assert nmse(got, expected) <= 1e-6, number
        assert np.abs(got - expected).max() <= 2e-3, number
        assert np.array_equal(images["level"][mask][sel][:, 0], stats["level"]), number
        assert stats["level"].max() >= 1, number  # coarser levels of each tile are read
    assert images["level"][mask][:, 0].max() >= 2


def test_udim_filter_accuracy_against_the_exact_per_tile_integral(tmp_path):
    """Issue 10's acceptance, in the shader: within NMSE 1e-4 of the exact integral of
    the tile under each pixel, on every tile and next to the seams, where the Image
    Texture node (Cycles SVM, one tile per point as here) is further off."""
    job, levels, view = udim_scene(tmp_path, "repeat", 128, ["Color"])
    ewa = render(dict(job, material={"kind": "ewa"}), tmp_path / "ewa")["Color"]
    node = render(dict(job, material={"kind": "image", "image": str(tmp_path / "udim.1001.exr"),
                                      "interpolation": "Linear", "udim": True}),
                  tmp_path / "node")["Color"]
    mask = scenes.interior(view.covered)
    numbers, uv, t0, J = per_tile(view, mask, levels)
    truth = np.zeros((int(mask.sum()), 3))
    for number in (1001, 1002, 1011):
        sel = numbers == number
        truth[sel] = exact.exact_filter(levels[number][0].astype(np.float64), t0[sel], J[sel])
    truth[numbers == 1012] = (1.0, 0.0, 1.0)
    ours, theirs = ewa[mask][:, :3], node[mask][:, :3]
    # near a seam: the pixel's footprint (3 sigma) reaches across u = 1 or v = 1
    reach = 1.5 * np.abs(view.J[mask]).sum(axis=2).max(axis=1)
    seam = (np.abs(uv - 1.0) < reach[:, None]).any(axis=1)

    for number in (1001, 1002, 1011):
        sel = numbers == number
        assert nmse(ours, truth, sel) <= 1e-4, (number, nmse(ours, truth, sel))
    assert nmse(ours, truth) <= 1e-4
    assert seam.sum() > 200 and nmse(ours, truth, seam) <= 1e-4, nmse(ours, truth, seam)
    assert nmse(theirs, truth, seam) > 10 * nmse(ours, truth, seam), (
        nmse(ours, truth, seam), nmse(theirs, truth, seam))
    assert np.array_equal(magenta(ours), numbers == 1012)


@pytest.mark.parametrize("version", ["4.2", "5.2"])
def test_udim_tiles_render_the_same_on_other_blenders(tmp_path, version):
    """The tile table is read as the atlas is: rows from the top on 4.2, from the bottom
    on 5.2 (the orientation probe)."""
    python = {"4.2": bpy42_python, "5.2": bpy52_python}[version]()
    job, _, _ = udim_scene(tmp_path, "mirror", 64, ["Color"])
    job["shader"]["orientation_probe"] = probe.ensure_probe(tmp_path)
    jobs.run(job, tmp_path / "other", python=python)
    current = render(job, tmp_path / "v50")["Color"]
    other = jobs.image(tmp_path / "other", "Color")
    assert magenta(current.reshape(-1, 4)).sum() > 100
    assert_alike(other, current)
