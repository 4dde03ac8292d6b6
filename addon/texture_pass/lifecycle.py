# SPDX-License-Identifier: GPL-3.0-or-later
"""A render with the texture pass, from its start to its end: ``begin`` before the render
(``render_pre``, once the nodes are synced and the assets baked), ``end`` after it
(``render_post``, ``render_cancel``, and at load for a render that never ended).

Outside a render the scene is as the user left it: its view layers, passes and
compositor are changed for the render only. The materials keep the pass's nodes
(``materials``: they cost nothing in any other layer, and Blender's read renders
without the add-on), which ``api.revert_scene`` removes with the conversion.
"""

from . import compositor, layers, materials, policy


def begin(scene, decision):
    """Set the render of ``scene`` up for the texture pass where ``decision`` (a
    ``policy.Decision``) says it runs; returns whether it does."""
    end(scene)  # what an interrupted render left
    if decision is None or not decision.runs:
        return False
    for index, target in enumerate(decision.targets):
        materials.install(target, index)
    beauty = policy.rendered_layers(scene)[0]
    denoise = denoise_settings(scene, beauty)
    pass_layer = layers.prepare(scene, beauty, denoised=denoise is not None)
    compositor.install(scene, beauty, pass_layer, denoise)
    return True


def end(scene):
    """Put the scene's compositor and view layers back (a no-op where nothing is set up)."""
    compositor.remove(scene)
    layers.restore(scene)


def denoise_settings(scene, beauty):
    """How the render denoises (Cycles' settings, for the compositor's denoiser), or None
    where it does not."""
    cycles = scene.cycles
    if not (cycles.use_denoising and beauty.cycles.use_denoising):
        return None
    return {"prefilter": cycles.denoising_prefilter, "input_passes": cycles.denoising_input_passes,
            "quality": getattr(cycles, "denoising_quality", "")}


def forget(material):
    """Take the pass's nodes out of ``material`` (the material is reverted)."""
    materials.remove(material)
