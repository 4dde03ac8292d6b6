# SPDX-License-Identifier: GPL-3.0-or-later
"""Whether a render runs the texture pass, and why: one decision for the render, the
group wiring and the sidebar.

It runs for final renders of more than one sample on the node path, where converted
colour textures feed the diffuse or emission colour of materials the camera sees
(``materials.target``) over at least ``MIN_SHARE`` of the frame, and where nothing in
the render breaks its premise that a pixel's first hits are one surface seen at one
time from one point: motion blur, depth of field and the sequencer turn it off, and a
render of several view layers (whose composite the add-on cannot know) too. The preset's
*Texture Pass* field (a scene setting like every field) turns it off by hand.
"""

from dataclasses import dataclass, field

from .. import scan
from ..core import texture_pass as tp
from ..node_path import camera
from . import materials

#: The least share of the frame the corrected materials must cover for the pass to run
#: (below it the second render costs more than it corrects).
MIN_SHARE = 0.01


@dataclass
class Decision:
    """``runs``: whether the render runs the pass; ``why``: one line for the sidebar and
    ``info``; ``targets``: the materials it corrects (``materials.Target``);
    ``skipped``: [(material name, why)] of the converted ones it does not."""

    runs: bool
    why: str
    targets: list = field(default_factory=list)
    skipped: list = field(default_factory=list)


def rendered_layers(scene):
    """The view layers a render of ``scene`` renders, the pass's own not counted."""
    layers = [layer for layer in scene.view_layers if layer.use and layer.name != tp.PASS_LAYER]
    return layers[:1] if scene.render.use_single_layer else layers


def _premise_broken(scene):
    """Why the render's first hits are not one surface per sample position, or None."""
    if scene.render.engine != "CYCLES":
        return "Cycles renders only"
    if scene.render.use_motion_blur:
        return "motion blur is on (the pass has one time, the samples many)"
    camera_object = scene.camera
    unfiltered = camera.no_footprint(scene)
    if unfiltered:
        return f"{unfiltered} (the node path filters nothing: no pass to take)"
    if camera_object is not None and camera_object.type == "CAMERA" and \
            camera_object.data.dof.use_dof:
        return "depth of field is on (the pass sees from one point, the samples from many)"
    cycles = scene.cycles
    if getattr(cycles, "use_layer_samples", "USE") == "IGNORE":
        return "the scene ignores view layers' samples (the pass's layer needs its one)"
    subset = getattr(cycles, "use_sample_subset", None)
    if cycles.sample_offset > 0 and subset in (None, True):
        return "samples start at an offset (the pass needs the first, the pixel centre)"
    editor = scene.sequence_editor
    strips = getattr(editor, "strips_all", None) if editor is not None else None
    if strips is None and editor is not None:
        strips = getattr(editor, "sequences_all", ())
    if scene.render.use_sequencer and strips and len(strips):
        return "the sequencer makes the image"
    if len(rendered_layers(scene)) != 1:
        return "more than one view layer renders (the pass corrects a render of one)"
    return None


def settings_rule_out(spec):
    """Why the render settings of ``spec`` alone (path, preset fields, samples) leave the
    pass out, or None: what the scene holds decides the rest."""
    if spec.settings["path"] != "nodes":
        return "off: the node path only (this preset takes the OSL script)"
    if spec.settings["texture_pass"] == "off":
        return "off: the preset's Texture Pass field"
    if spec.samples <= 1:
        return "not needed at 1 spp: the render is exact itself"
    most = spec.settings["texture_pass_max_samples"]
    if spec.samples > most:
        return (f"off above {most} spp (the preset's Pass Up To): Blender's own samples "
                "are finer there")
    return None


def decide(scene, spec, groups, viewport=False):
    """The ``Decision`` for a render of ``spec`` (``render_settings.resolve``) of
    ``scene`` whose EWA group trees are ``groups``."""
    if viewport:
        return Decision(False, "off in the viewport (it cannot run a second render): final renders only")
    ruled_out = settings_rule_out(spec)
    if ruled_out:
        return Decision(False, ruled_out)
    broken = _premise_broken(scene)
    if broken:
        return Decision(False, f"off: {broken}")
    colour = materials.colour_groups(scene, groups)
    targets, skipped = [], []
    for material in scan.rendered_materials(scene):
        if not any(node.node_tree.as_pointer() in colour
                   for node in scan.ewa_nodes_in(material.node_tree)):
            continue
        found = materials.target(material, colour)
        if isinstance(found, str):
            skipped.append((material.name, found))
        else:
            targets.append(found)
    if not targets:
        why = skipped[0][1] if skipped else "no converted colour texture"
        return Decision(False, f"off: {why}", skipped=skipped)
    share = camera.share(scene, [t.material for t in targets])
    if share is not None and share < MIN_SHARE:
        return Decision(False, f"off: the corrected materials cover {100 * share:.1f} % of "
                               "the frame", targets, skipped)
    covered = "" if share is None else f", {100 * share:.0f} % of the frame"
    return Decision(True, f"on: {len(targets)} material(s){covered}, a 1-spp layer beside "
                          f"the {spec.samples}-spp render", targets, skipped)
