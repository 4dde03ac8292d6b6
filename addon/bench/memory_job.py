# SPDX-License-Identifier: GPL-3.0-or-later
"""One arm of ``bench memory`` in a process of its own, so that its peak memory is its own:
``python -m ewa_texture_filter.bench.memory_job JOB`` (JOB: JSON with the arm, the
source, the render size and a bake folder). Prints one ``MEMORY-RESULT`` JSON line.

Arms: ``maketx`` (OpenImageIO's make_texture of the source: the tiled, mip-mapped .tx a
texture cache reads), ``untextured`` (the plane's emission a constant), ``unconverted``
(Blender's Image Texture node, Linear), ``converted`` (the same scene converted with the
job's preset through the public API, baked, then rendered). Every arm but ``maketx``
renders the plane once at 1 spp; the bake and the render each report their wall time and
the process's peak resident memory while they ran (the bake: ``bake_scene``'s time and the
texture's bake within it), the render also Cycles' peak device memory (its status line).
"""

import json
import os
import sys
import time

RESULT = "MEMORY-RESULT "


def _scene(source, res, textured):
    """Test 2's grazing plane (``bench.scenes``) with the texture on an emission shader,
    or its emission a constant; 1 spp, no bounces: what Cycles holds is the texture, the
    plane and the film."""
    from .scenes import add_geometry, emission_material, new_material, new_scene
    scene = new_scene(res, 1, 0)
    scene.cycles.max_bounces = 0
    plane = add_geometry(scene, "grazing")
    if textured:
        emission_material(plane, source, "Linear")
    else:
        tree = new_material(plane)
        emission = tree.nodes.new("ShaderNodeEmission")
        emission.inputs["Color"].default_value = (0.5, 0.5, 0.5, 1.0)
        output = tree.nodes.new("ShaderNodeOutputMaterial")
        tree.links.new(emission.outputs["Emission"], output.inputs["Surface"])
    return scene


def _maketx(source, folder):
    """OpenImageIO's make_texture of ``source`` (8/16-bit files sRGB -> scene linear, as
    Blender's own conversion reads them; float files as they are), every other setting
    its default: (seconds, bytes of the .tx)."""
    import OpenImageIO as oiio
    config = oiio.ImageSpec()
    if not source.endswith(".exr"):
        config.attribute("maketx:incolorspace", "sRGB")
        config.attribute("maketx:outcolorspace", "Linear Rec.709 (sRGB)")
    target = os.path.join(folder, os.path.splitext(os.path.basename(source))[0] + ".tx")
    start = time.perf_counter()
    if not oiio.ImageBufAlgo.make_texture(oiio.MakeTxTexture, source, target, config):
        raise RuntimeError(f"make_texture {source}: {oiio.geterror()}")
    return time.perf_counter() - start, os.path.getsize(target)


def _timed_texture_bakes():
    """The assets the cache's texture bakes return from now on (their ``seconds``: the
    texture's bake alone, without what else ``bake_scene`` does: the graphs, the camera's
    rays), recorded as they return."""
    from ..core import cache
    assets = []
    for name in ("ensure_node_atlas", "ensure_node_tiles", "ensure_atlas", "ensure_tiles"):
        def timed(*args, _bake=getattr(cache, name), **kwargs):
            asset = _bake(*args, **kwargs)
            assets.append(asset)
            return asset
        setattr(cache, name, timed)
    return assets


def _files(folder):
    """{name: bytes} of the files a bake left in ``folder`` (its locks aside)."""
    found = {}
    for root, _, names in os.walk(folder):
        for name in names:
            if not name.endswith(".lock"):
                path = os.path.join(root, name)
                found[os.path.relpath(path, folder)] = os.path.getsize(path)
    return found


def run(job):
    import bpy
    if hasattr(bpy.utils, "expose_bundled_modules"):
        bpy.utils.expose_bundled_modules()
    from .renders_measure import process_status_mb, peak_memory, render
    arm, source, folder = job["arm"], job["source"], job["folder"]
    os.makedirs(folder, exist_ok=True)
    if arm == "maketx":
        (seconds, size), _, above = peak_memory(lambda: _maketx(source, folder))
        return {"bake_seconds": seconds, "bytes": size, "bake_peak_mb": above,
                "bake_peak_rss_mb": process_status_mb("VmHWM")}
    from .. import api, preferences, register
    register()
    preferences.get().cache_folder = folder
    scene = _scene(source, job["res"], arm != "untextured")
    out = {}
    if arm == "converted":
        quiet = lambda *args: None
        api.convert_scene(scene, preset=job.get("preset"), report=quiet)
        textures = _timed_texture_bakes()
        start = time.perf_counter()
        _, _, above = peak_memory(lambda: api.bake_scene(scene, report=quiet))
        out.update(bake_scene_seconds=time.perf_counter() - start,
                   bake_seconds=sum(asset.seconds for asset in textures), bake_peak_mb=above,
                   bake_peak_rss_mb=process_status_mb("VmHWM"),
                   path=scene.ewa_texture_filter.path, files=_files(folder))
        out["bytes"] = sum(out["files"].values())
    (seconds, _), device_mb, process_mb = peak_memory(
        lambda: render(scene, job["render_path"]))
    out.update(render_seconds=seconds, device_mb=device_mb, render_process_mb=process_mb,
               bpy=bpy.app.version_string,
               texture_cache=getattr(scene.render, "use_texture_cache", None))
    return out


def main(argv):
    with open(argv[0], encoding="utf-8") as handle:
        job = json.load(handle)
    print(RESULT + json.dumps(run(job)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
