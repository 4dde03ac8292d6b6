# SPDX-License-Identifier: GPL-3.0-or-later
"""Before each render: make sure what the EWA nodes read exists and that they know the
render (pixel filter, samples, Blender version: ``render_settings``).

A file without EWA groups costs one pass over ``bpy.data.node_groups`` and nothing
else. With EWA nodes in the render, the shading system follows the preset's path (OSL on
for the OSL script, given back for the node path) and missing or stale
assets are baked (the cache makes an unchanged scene cost one hash per texture); if
that fails the render is stopped in background mode — a render farm job then fails
with the reason instead of writing frames with black textures. Between renders the
nodes follow the scene's settings and its rendered viewport, and image sequences the
frame; before a save they hold the final render's values, which a machine without the
add-on renders with.
"""

import sys

import bpy
from bpy.app.handlers import persistent

from . import api, bake, nodes, preferences, render_settings, scan
from .node_path import camera
from .core import cache
from .texture_pass import lifecycle

#: The last failure, for callers that drive renders themselves (the command line).
last_failure = None
#: True from render_pre to render_post or render_cancel: the nodes hold the final
#: render's values, which scene edits during the render must not change.
_rendering = False


def _fail(message):
    global last_failure
    last_failure = message
    print(f"EWA Texture Filter: cannot render: {message}", file=sys.stderr, flush=True)
    if bpy.app.background and bpy.app.binary_path:
        raise SystemExit(1)  # Blender's own executable: stop the job with the reason
    raise RuntimeError(message)


#: (scene pointer, frame) that ``render_init`` prepared: its ``render_pre`` has nothing
#: left to do (a still render fires both, an animation ``render_init`` once).
_prepared = None


@persistent
def prepare_job(scene, depsgraph=None):
    """``render_init``: the first frame prepared before Blender copies the render settings
    (the texture pass switches compositing on, which ``render_pre`` would be too late for)."""
    global _prepared
    ensure_assets(scene, depsgraph)
    _prepared = (scene.as_pointer(), scene.frame_current)


@persistent
def prepare_frame(scene, depsgraph=None):
    """``render_pre``: each frame prepared, but the one ``render_init`` did."""
    global _prepared
    if _prepared == (scene.as_pointer(), scene.frame_current):
        _prepared = None
        return
    ensure_assets(scene, depsgraph)


def ensure_assets(scene, depsgraph=None):
    global last_failure, _rendering
    last_failure = None
    if not nodes.any_ewa_trees() or not scan.ewa_trees(scene):
        return
    _rendering = True
    _sync(scene, viewport=False, shading=True, decision=lifecycle.job_decision(scene))
    for warning in api.render_warnings(scene):
        print(f"EWA Texture Filter: warning: {warning}", file=sys.stderr, flush=True)
    if preferences.get().auto_bake:
        try:
            baked = api.bake_scene(scene, report=None)
        except api.EWAError as error:
            _fail(str(error))
        for warning in baked.warnings:
            print(f"EWA Texture Filter: warning: {warning}", file=sys.stderr, flush=True)
    else:
        missing = bake.missing_assets(scene)
        if missing:
            _fail(f"{len(missing)} EWA texture(s) not baked ({missing[0].name}); bake them "
                  "(Shader Editor > sidebar > EWA > Bake) or enable Bake Before Render")
    _begin_texture_pass(scene)


def _begin_texture_pass(scene):
    """The texture pass set up for the render where it runs (after the bake: it filters
    baked textures), with the nodes synced for it; a job's later frames follow its first."""
    try:
        decision = render_settings.sync(scene, viewport=False,
                                        decision=lifecycle.job_decision(scene))
        lifecycle.begin(scene, decision)
    except Exception as error:  # the render goes on as Blender's own
        lifecycle.end(scene)
        print(f"EWA Texture Filter: warning: texture pass: {error}", file=sys.stderr, flush=True)


def _sync(scene, viewport, shading=False, decision=None):
    """``shading``: also the shading system the path needs (before a render, and when the
    user edits the settings; not at load or save, which keep the file as it is).
    ``decision``: the texture pass's, where a render job took one."""
    try:
        if shading:
            api.apply_shading_system(scene)
        render_settings.sync(scene, viewport, decision=decision)
        if not _rendering:
            lifecycle.lock_interface(scene, render_settings.resolve(scene))
    except Exception as error:  # a handler must not raise; the bake reports the fault
        print(f"EWA Texture Filter: warning: {error}", file=sys.stderr, flush=True)


@persistent
def render_done(scene, depsgraph=None):
    """After a render: back to the viewport's values if a rendered viewport is open."""
    global _rendering
    _rendering = False
    if nodes.any_ewa_trees() and render_settings.viewport_renders():
        _sync(scene, viewport=True)


@persistent
def job_done(scene, depsgraph=None):
    """After the last frame of a render job (or its cancel): the texture pass's layers
    and compositor go."""
    global _prepared
    _prepared = None
    lifecycle.end(scene)
    render_done(scene, depsgraph)


#: What the nodes were last synced with, per scene: depsgraph updates come with every
#: edit (a transform drag sends one per redraw), and most change nothing of it.
_synced = {}


@persistent
def follow_scene(scene, depsgraph=None):
    """Scene edits (samples, pixel filter, settings) reach the nodes; the rendered
    viewport gets its own sample count."""
    if _rendering or not nodes.any_ewa_trees():
        return
    if depsgraph is not None and any(isinstance(update.id, bpy.types.Mesh)
                                     for update in depsgraph.updates):
        camera.forget()  # a mesh changed: so may the footprints the camera sees
    viewport = render_settings.viewport_renders()
    signature = (viewport, len(bpy.data.node_groups), render_settings.signature(scene))
    if _synced.get(scene.as_pointer()) != signature:
        _synced[scene.as_pointer()] = signature
        _sync(scene, viewport, shading=True)


@persistent
def follow_frame(scene, depsgraph=None):
    """A new frame outside a render (the timeline, the rendered viewport): image
    sequences read the frame's file, baked now if it is not yet (a render does the same
    in ensure_assets)."""
    if _rendering or not nodes.any_ewa_trees():
        return
    sequences = [group for group in scan.ewa_trees(scene)
                 if bake.is_sequence(nodes.bound_image(group))]
    if not sequences or not preferences.get().auto_bake:
        return
    try:
        report = bake.bake_scene(scene, groups=sequences)
    except (bake.BakeError, cache.CacheError) as error:
        report = bake.BakeReport(failed=[("", str(error))])
    for image, message in report.failed:
        print(f"EWA Texture Filter: warning: {image}: {message}", file=sys.stderr, flush=True)


#: Render settings Blender changes without a depsgraph update (no depsgraph_update_post):
#: the message bus tells of those while the UI runs.
WATCHED = ("samples", "preview_samples", "pixel_filter_type", "filter_width")
_OWNER = object()


def _watched_changed():
    follow_scene(bpy.context.scene)


def _subscribe():
    bpy.msgbus.clear_by_owner(_OWNER)
    settings = getattr(bpy.types, "CyclesRenderSettings", None)
    if settings is None:
        return
    for name in WATCHED:
        bpy.msgbus.subscribe_rna(key=(settings, name), owner=_OWNER, args=(),
                                 notify=_watched_changed)


@persistent
def after_load(*_args):
    """A file opened: subscriptions are per file, and its nodes follow this Blender."""
    _synced.clear()
    _subscribe()
    for scene in bpy.data.scenes:
        lifecycle.end(scene)  # a texture pass's render that never ended
    if nodes.any_ewa_trees():
        for scene in bpy.data.scenes:
            _sync(scene, viewport=False)


@persistent
def before_save(*_args):
    """A saved file holds the final render's values (for machines without the add-on)."""
    _synced.clear()
    if nodes.any_ewa_trees():
        for scene in bpy.data.scenes:
            _sync(scene, viewport=False)


HANDLERS = (("render_init", prepare_job), ("render_pre", prepare_frame),
            ("render_post", render_done), ("render_complete", job_done),
            ("render_cancel", job_done), ("depsgraph_update_post", follow_scene),
            ("frame_change_post", follow_frame), ("save_pre", before_save),
            ("load_post", after_load))


def register():
    for kind, handler in HANDLERS:
        getattr(bpy.app.handlers, kind).append(handler)
    _subscribe()


def unregister():
    bpy.msgbus.clear_by_owner(_OWNER)
    for kind, handler in HANDLERS:
        handlers = getattr(bpy.app.handlers, kind)
        if handler in handlers:
            handlers.remove(handler)
