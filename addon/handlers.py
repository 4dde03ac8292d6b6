# SPDX-License-Identifier: GPL-3.0-or-later
"""Before each render: make sure what the EWA nodes read exists.

A file without EWA groups costs one pass over ``bpy.data.node_groups`` and nothing
else. With EWA nodes in the render, OSL shading is switched on and missing or stale
assets are baked (the cache makes an unchanged scene cost one hash per texture); if
that fails the render is stopped in background mode — a render farm job then fails
with the reason instead of writing frames with black textures.
"""

import sys

import bpy
from bpy.app.handlers import persistent

from . import api, bake, nodes, preferences, scan

#: The last failure, for callers that drive renders themselves (the command line).
last_failure = None


def _fail(message):
    global last_failure
    last_failure = message
    print(f"EWA Texture Filter: cannot render: {message}", file=sys.stderr, flush=True)
    if bpy.app.background and bpy.app.binary_path:
        raise SystemExit(1)  # Blender's own executable: stop the job with the reason
    raise RuntimeError(message)


@persistent
def ensure_assets(scene, depsgraph=None):
    global last_failure
    last_failure = None
    if not nodes.any_ewa_trees() or not scan.ewa_trees(scene):
        return
    api.enable_osl(scene)
    for warning in api.render_warnings(scene):
        print(f"EWA Texture Filter: warning: {warning}", file=sys.stderr, flush=True)
    if preferences.get().auto_bake:
        try:
            api.bake_scene(scene, report=None)
        except api.EWAError as error:
            _fail(str(error))
    else:
        missing = bake.missing_assets(scene)
        if missing:
            _fail(f"{len(missing)} EWA texture(s) not baked ({missing[0].name}); bake them "
                  "(Shader Editor > sidebar > EWA > Bake) or enable Bake Before Render")


def register():
    bpy.app.handlers.render_pre.append(ensure_assets)


def unregister():
    if ensure_assets in bpy.app.handlers.render_pre:
        bpy.app.handlers.render_pre.remove(ensure_assets)
