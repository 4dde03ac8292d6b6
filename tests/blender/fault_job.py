# SPDX-License-Identifier: GPL-3.0-or-later
"""Faults met as a user meets them, in a bpy process: ``python fault_job.py CASE ARGS.json``
(the add-on as ``addon_case`` imports it: the repository's, or the extension zip of
``EWA_EXTENSION_ZIP``). Scenes are
``texture_pass_job.build``'s grazing plane, written into the working folder; one line
``CASE-RESULT {json}`` tells the test what was found."""

import json
import sys

import bpy

import addon_case
import texture_pass_job
from addon_case import api

render_settings = addon_case.importlib.import_module(".render_settings",
                                                     addon_case.ewa_texture_filter.__name__)
wiring = addon_case.importlib.import_module(".node_path.wiring",
                                            addon_case.ewa_texture_filter.__name__)


def render(scene, name, spp):
    return texture_pass_job.render(scene, name, spp)


def case_non_finite(args):
    """The plane of a float texture with NaN and infinite texels, rendered with Blender's
    read, then converted on the node path and on the OSL path, at each of ``spps``; the
    bake's report lines (the warnings among them)."""
    scene = texture_pass_job.build(dict(args, spp=1))
    found = {"blender": {}, "nodes": {}, "osl": {}, "said": {}}
    for spp in args["spps"]:
        found["blender"][spp] = render(scene, f"blender-{spp}", spp)
    api.convert_scene(scene, report=None)
    for path in ("nodes", "osl"):
        api.use_path(scene, path)
        said = found["said"][path] = []
        api.bake_scene(scene, report=said.append)
        for spp in args["spps"]:
            found[path][spp] = render(scene, f"{path}-{spp}", spp)
    found["folder"] = api.scene_info(scene)["folder"]
    return found


def case_status(args):
    """``info``'s and the sidebar's line for the converted plane under each camera
    ``args["cameras"]`` names (a camera data type, a panorama type after a colon)."""
    scene = texture_pass_job.build(dict(args, spp=1))
    api.convert_scene(scene, report=None)
    api.bake_scene(scene, report=None)
    found = {}
    camera = scene.camera.data
    for name in args["cameras"]:
        kind, _, panorama = name.partition(":")
        camera.type = kind
        if panorama:
            if hasattr(camera, "panorama_type"):
                camera.panorama_type = panorama
            else:
                camera.cycles.panorama_type = panorama
        bpy.context.view_layer.update()
        found[name] = [texture["path"] for texture in api.scene_info(scene)["textures"]]
        render_settings.sync(scene)  # as before a render
        found[f"{name} wired"] = [wiring.state(group) for group in addon_case.scan.ewa_trees(scene)]
        scene.cycles.samples = 16
        found[f"{name} at 16 spp"] = api.texture_pass_status(scene)
        scene.cycles.samples = 1
    return found


CASES = {name[5:]: fn for name, fn in globals().items() if name.startswith("case_")}


def main():
    case = sys.argv[1]
    with open(sys.argv[2], encoding="utf-8") as handle:
        args = json.load(handle)
    if not addon_case.INSTALLED:  # the extension zip's is enabled by its install
        addon_case.ewa_texture_filter.register()
    result = CASES[case](args)
    print("CASE-RESULT " + json.dumps(result))


if __name__ == "__main__":
    main()
