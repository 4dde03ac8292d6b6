# SPDX-License-Identifier: GPL-3.0-or-later
"""What a render tells the filter: the scene's pixel filter, its sample count and the
Blender that renders, written into the EWA Script nodes before each render.

The values live in the .blend (Script-node inputs), so a file opened without the
add-on renders with what was last written: the final render's values, which
``save_pre`` restores before every save. With the add-on, handlers keep them right:
``render_pre`` for F12, animations and the command line, ``depsgraph_update_post``
when the scene's samples or pixel filter change or a Cycles rendered viewport (its own
sample count) is open.
"""

import bpy

from . import nodes, properties, scan, usage
from .core import constants, filter_spec, preset_schema
from .node_path import policy, schedule
from .texture_pass import policy as pass_policy

#: A viewport set to render without limit ("0 samples") refines for ever: its samples
#: are counted as this many.
UNLIMITED_SAMPLES = 4096


def pixel_filter(scene):
    """The scene's Cycles pixel filter (Blackman-Harris 1.5 px unless the user changed it)."""
    cycles = getattr(scene, "cycles", None)
    if cycles is None:
        return filter_spec.DEFAULT_PIXEL_FILTER
    return filter_spec.PixelFilter(cycles.pixel_filter_type, float(cycles.filter_width))


def samples(scene, viewport=False):
    """Samples per pixel of the scene's final render (adaptive sampling's maximum), or of
    its rendered viewport."""
    cycles = getattr(scene, "cycles", None)
    if cycles is None:
        return 1
    count = cycles.preview_samples if viewport else cycles.samples
    return count if count > 0 else UNLIMITED_SAMPLES


def row_order():
    """How this Blender's OSL ``texture()`` counts rows (docs/shader.md): 5.2 from the bottom."""
    return constants.ROWS_BOTTOM_UP if bpy.app.version >= (5, 2, 0) else constants.ROWS_TOP_DOWN


def resolve(scene, viewport=False):
    """The scene's FilterSpec for its final render (or its rendered viewport)."""
    return filter_spec.resolve(properties.settings_dict(scene), pixel_filter(scene),
                               samples(scene, viewport))


def describe(spec):
    """One line for the panel: the kernel the render will use and its share per sample."""
    kernel = spec.kernel
    if spec.settings["kernel_source"] == "gaussian":
        name = f"Gaussian pixel model, sigma {spec.settings['sigma']:g} px"
    else:
        name = (f"{spec.pixel_filter.type.replace('_', '-').title()} "
                f"{spec.pixel_filter.width:g} px (the scene's pixel filter)")
    return (f"Kernel: {name}; radius {kernel.radius_px:.3g} px, x{spec.scale:.3g} per sample "
            f"at {spec.samples} spp")


def render_inputs(spec):
    """The Script-node inputs that depend on the render rather than on the baked texture:
    the FilterSpec's and this Blender's row order."""
    return dict(spec.shader_inputs(), row_order=row_order())


def viewport_renders(context=None):
    """True while a 3D view shows Cycles' rendered viewport."""
    window_manager = (context or bpy.context).window_manager
    if window_manager is None:
        return False
    for window in window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D" and area.spaces.active.shading.type == "RENDERED":
                return True
    return False


def signature(scene):
    """Everything ``resolve`` reads from the scene, as a tuple to compare cheaply."""
    cycles = getattr(scene, "cycles", None)
    group = scene.ewa_texture_filter
    render = () if cycles is None else (cycles.samples, cycles.preview_samples,
                                        cycles.pixel_filter_type, cycles.filter_width)
    return render + tuple(getattr(group, field.name) for field in preset_schema.FIELDS)


def sync(scene, viewport=False, decision=None):
    """Write the render-dependent inputs into every EWA node the scene renders (a data
    texture's Script node gets the point read's kernel scale) and give each group the
    path its use asks for; only inputs that change are touched, so a second call costs
    no depsgraph update. Returns the texture pass's ``Decision`` for the render (None
    without EWA nodes): where it runs, the colour textures are filtered in its 1-spp
    layer (``texture_pass``). ``decision``: the one to follow instead (an animation's
    frames follow the one its first frame took: ``texture_pass.lifecycle``)."""
    trees = scan.ewa_trees(scene)
    if not trees:
        return None
    spec = resolve(scene, viewport)
    inputs = render_inputs(spec)
    node_mode = spec.settings["path"] == "nodes"
    holders = scan.trees_holding_ewa_nodes(scene)
    copied = schedule.copied_groups(holders)
    usages = usage.scene_usages(scene)
    point = dict(inputs, kernel_scale=constants.POINT_KERNEL_SCALE)
    reasons = {tree.as_pointer(): schedule.own_read_reason(tree, copied, usages)
               for tree in trees}
    filtered = [tree for tree in trees if node_mode and not reasons[tree.as_pointer()]]
    probes = policy.probe_counts(scene, spec, filtered)
    if decision is None:
        decision = pass_policy.decide(scene, spec, trees, viewport)
    pass_spec = pass_probes = None
    if decision.runs:
        pass_spec = filter_spec.resolve(properties.settings_dict(scene), pixel_filter(scene), 1)
        pass_probes = policy.probe_counts(scene, pass_spec, filtered)
    for tree in trees:
        reason = reasons[tree.as_pointer()]
        nodes.set_inputs(tree, point if reason in schedule.DATA_READS else inputs)
        fallback = tree.nodes.get(nodes.FALLBACK_NODE_NAME)
        if fallback is not None and (node_mode or policy.jittered(spec, reason)):
            pass_count = pass_probes.get(tree.as_pointer(), 0) if pass_probes else 0
            policy.apply(tree, spec, scene, own_read=reason,
                         probes=probes.get(tree.as_pointer(), 0),
                         texture_pass=(pass_spec, pass_count) if pass_count else None)
        else:
            policy.use_osl(tree)
    for tree in holders if node_mode else ():
        schedule.sequence_tree(tree, lambda node: nodes.is_ewa_node(node) and not node.mute)
    return decision
