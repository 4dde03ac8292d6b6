# SPDX-License-Identifier: GPL-3.0-or-later
"""A render with the texture pass, from its start to its end: ``begin`` before each frame
(``render_init`` and ``render_pre``, once the nodes are synced and the assets baked),
``end`` after the last (``render_complete``, ``render_cancel``, and at load for a render
that never ended).

A render job's view layers stay as its first frame set them until it completes: an
animation that removed a layer between frames crashed Blender 5.2. So the job keeps
the decision of its first frame too (``job_decision``): each frame's nodes follow it.

Outside a render the scene is as the user left it: its view layers, passes and
compositor are changed for the render only. The materials keep the pass's nodes
(``materials``: they cost nothing in any other layer, and Blender's read renders
without the add-on), which reverting the material's last EWA node removes
(``convert.revert_tree``).
"""

import bpy

from .. import scan
from . import compositor, layers, materials, policy

#: The scene property keeping the user's Lock Interface while the add-on holds it on.
LOCK_PROP = "ewa_texture_pass_unlocked"
#: The scene property keeping the user's Persistent Data during a render job.
PERSISTENT_PROP = "ewa_texture_pass_persistent"


#: The decision of each scene's render job in progress, by scene pointer.
_JOBS = {}


def job_decision(scene):
    """The decision the render job of ``scene`` in progress took, or None."""
    return _JOBS.get(scene.as_pointer())


def begin(scene, decision):
    """Set the render of ``scene`` up for the texture pass where ``decision`` (a
    ``policy.Decision``) says it runs; returns whether it does. Within a job, the
    layers and the compositor set up for its first frame are kept."""
    if job_decision(scene) is None:
        end(scene)  # what an interrupted render left
        _JOBS[scene.as_pointer()] = decision
    if decision is None or not decision.runs:
        return False
    for index, target in enumerate(decision.targets):
        materials.install(target, index)
    if compositor.RECORD_PROP in scene.keys():
        return True
    beauty = policy.rendered_layers(scene)[0]
    denoise = denoise_settings(scene, beauty)
    pass_layer = layers.prepare(scene, beauty, denoised=denoise is not None)
    compositor.install(scene, beauty, pass_layer, denoise)
    _keep_session(scene)
    return True


def _keep_session(scene):
    """Persistent Data on for the job where it is safe: without it Cycles re-creates its
    session for every view layer, and the pass's layer re-loads every image and
    re-computes the sky (0.3-0.4 s of a 192² render; with it 2-7 ms: facts measured).
    Cycles 4.2 and 5.0 keep a material compiled for the first layer's AOVs unless it has
    a View Layer attribute (the corrected materials do), and gave zeros, wrong values
    or a crash for others that write AOVs: where such a shader renders, it stays off."""
    if scene.render.use_persistent_data or not _session_safe(scene):
        return
    scene[PERSISTENT_PROP] = 0
    scene.render.use_persistent_data = True


def _session_safe(scene):
    """Whether every shader of the scene that writes AOVs also reads a View Layer
    attribute (on 5.2 every shader is re-synced per layer: always)."""
    if bpy.app.version >= (5, 2, 0):
        return True
    trees = [m.node_tree for m in scan.rendered_materials(scene) if m.node_tree is not None]
    if scene.world is not None and scene.world.node_tree is not None:
        trees.append(scene.world.node_tree)
    return all(_reads_layer(tree) or not _writes_aov(tree) for tree in trees)


def _nodes_in(tree, seen=None):
    seen = set() if seen is None else seen
    if tree is None or tree.as_pointer() in seen:
        return
    seen.add(tree.as_pointer())
    for node in tree.nodes:
        yield node
        if node.bl_idname == "ShaderNodeGroup":
            yield from _nodes_in(node.node_tree, seen)


def _writes_aov(tree):
    return any(node.bl_idname == "ShaderNodeOutputAOV" for node in _nodes_in(tree))


def _reads_layer(tree):
    return any(node.bl_idname == "ShaderNodeAttribute" and node.attribute_type == "VIEW_LAYER"
               for node in _nodes_in(tree))


def end(scene):
    """Put the scene's compositor and view layers back (a no-op where nothing is set up);
    the job is over."""
    _JOBS.pop(scene.as_pointer(), None)
    compositor.remove(scene)
    layers.restore(scene)
    if PERSISTENT_PROP in scene.keys():
        del scene[PERSISTENT_PROP]
        scene.render.use_persistent_data = False  # frees the kept session


def denoise_settings(scene, beauty):
    """How the render denoises (Cycles' settings, for the compositor's denoiser), or None
    where it does not."""
    cycles = scene.cycles
    if not (cycles.use_denoising and beauty.cycles.use_denoising):
        return None
    return {"prefilter": cycles.denoising_prefilter, "input_passes": cycles.denoising_input_passes,
            "quality": getattr(cycles, "denoising_quality", "")}


def lock_interface(scene, spec, interface=None):
    """Hold *Render ▸ Lock Interface* on while the scene's final renders may run the
    texture pass (``spec``: their ``FilterSpec``), the user's setting given back after.
    F12 runs render handlers on the render thread while the interface may still edit
    the scene, and the pass adds a view layer and compositor nodes there; Blender's
    documentation asks for the interface to be locked when handlers change data during
    a render. Background renders have no interface (``interface`` says whether there
    is one; by default, whether Blender runs one): nothing is changed there."""
    if not (not bpy.app.background if interface is None else interface):
        return
    wanted = policy.settings_rule_out(spec) is None
    render = scene.render
    if wanted and LOCK_PROP not in scene.keys():
        scene[LOCK_PROP] = int(render.use_lock_interface)
        render.use_lock_interface = True
    elif not wanted and LOCK_PROP in scene.keys():
        render.use_lock_interface = bool(scene[LOCK_PROP])
        del scene[LOCK_PROP]
