# SPDX-License-Identifier: GPL-3.0-or-later
"""Per render: which read each EWA group renders on the node path, and the values the
render tells its graph.

- A colour texture at **one sample per pixel** is filtered: Cycles puts the single
  sample on the pixel centre, so the pixel filter's integral of the texture is the
  pixel's value and nothing else integrates it (docs/math.md, "The node path").
- Beyond one sample, the converted node's own read: the jittered samples integrate
  the pixel themselves (measured there).
- A **data** texture at one sample reads where a jittered sample would land
  (``core.jitter``), on either path; beyond, where each sample lands.

Switching between them is relinking the group (``wiring``); the graphs are copies of
templates (``graphs``). What changes per render without a new graph (the kernel's
variance, the camera, the seed) sits in Value nodes written before each render; a
.blend keeps the last written, so it renders on a machine without the add-on.
"""

from .. import nodes
from . import binding, camera, graphs, schedule, trees, wiring

def probe_count(spec):
    """Probes per lookup for a render of ``spec``: the preset's at one sample per pixel,
    where Cycles' single sample sits on the pixel centre and the filter is the pixel's
    value; none beyond (the converted node's own read, which the jittered samples
    integrate: docs/math.md, "The node path", measured there)."""
    return spec.settings["node_probes"] if spec.samples == 1 else 0


def probe_counts(scene, spec, groups):
    """{tree pointer: probes} for a render of ``spec`` of the candidate ``groups`` (colour
    textures on the node path): the preset's count at most, as many as the footprints
    the camera sees on each need (``camera``); none beyond one sample."""
    cap = probe_count(spec)
    if camera.no_footprint(scene):  # the filter would return the node's read, at its cost
        return {}
    filtered = [tree for tree in groups if cap and binding.files_exist(tree)]
    if not filtered:
        return {}
    return camera.probe_counts(
        scene, filtered, kernel_variance(spec), graphs.recon_variance,
        lambda count: graphs.probes(spec.kernel, count), cap, spec.settings["max_anisotropy"])


def kernel_variance(spec):
    """The kernel's per-axis variance in pixels^2 of a render of ``spec``, its share per
    sample applied."""
    sigma = spec.shader_inputs()["kernel_sigma"]  # cached per kernel, not re-integrated
    return sigma * sigma * spec.scale * spec.scale


def jittered(spec, own_read):
    """Whether a group whose ``schedule.own_read_reason`` is ``own_read`` reads jittered in
    a render of ``spec``: a data texture at one sample, not in a height."""
    return own_read == schedule.DATA_READ and spec.samples == 1


def apply(tree, spec, scene, own_read=None, probes=0, texture_pass=None):
    """Wire the group for a render of ``spec``: filtered with ``probes`` (``probe_counts``)
    where it has a baked atlas and ``own_read`` (``schedule.own_read_reason``) says nothing
    against it, read jittered where a data texture renders at one sample, else Blender's
    read; then the render's values. ``texture_pass``: (1-spp spec, probes) where the
    render runs the texture pass: Blender's read in the render's layer, the filter of
    that spec in the pass's (``wiring.show_pass``)."""
    camera_now = camera.values(scene)
    if jittered(spec, own_read):
        jitter = graphs.jitter_tree(spec.kernel)
        wiring.show_jitter(tree, jitter, osl=spec.settings["path"] == "osl")
        trees.write_values(jitter, dict(camera_now, **jitter_values(scene, spec, camera_now)))
        return
    if texture_pass and not own_read and binding.files_exist(tree):
        pass_spec, count = texture_pass
        current = wiring.group_tree(tree, wiring.FILTER_NODE)
        filter_tree = graphs.filter_tree(tree, pass_spec, count, current)
        wiring.show_pass(tree, filter_tree)
        trees.write_values(filter_tree,
                           dict(camera_now, **{"EWA Kernel Variance": kernel_variance(pass_spec)}))
    elif probes and not own_read and binding.files_exist(tree):
        current = wiring.group_tree(tree, wiring.FILTER_NODE)
        filter_tree = graphs.filter_tree(tree, spec, probes, current)
        wiring.show_filter(tree, filter_tree)
        trees.write_values(filter_tree,
                           dict(camera_now, **{"EWA Kernel Variance": kernel_variance(spec)}))
    else:
        wiring.show_blender(tree)


def use_osl(tree):
    """The OSL script's wiring (the group as ``nodes.new_group`` makes it)."""
    if wiring.state(tree) != "osl":
        wiring.show_osl(tree)


def built(tree):
    """What the group renders now, as a word for tests and ``info``: the filter's probe
    count, the jitter tree's kernel (``graphs.jitter_key``), or 0 for Blender's read."""
    current = wiring.state(tree)
    if current == "filter":
        return graphs.probe_count(wiring.group_tree(tree, wiring.FILTER_NODE))
    if current == "jitter":
        return wiring.group_tree(tree, wiring.JITTER_NODE).get(trees.KEY_PROP, "").rsplit(
            " ", 1)[0]
    return 0


def status(tree, spec, baked=None, own_read=None, scene=None):
    """Which path the group renders on for ``spec``, and why: one line for the sidebar
    and ``info``. ``baked``: whether its atlas is in the cache, when known (a render
    binds a cached atlas itself); by default, whether the group is bound to one.
    ``own_read``: why it renders Blender's read at every sample count
    (``schedule.own_read_reason``). ``scene``: the render's, whose camera may give no
    footprint (``camera.no_footprint``)."""
    if jittered(spec, own_read):
        return schedule.JITTER_READ
    if spec.settings["path"] == "osl":
        if own_read in schedule.DATA_READS:
            return f"OSL script, {own_read} (OSL on, CPU or OptiX)"
        return "OSL script (exact texel walk; OSL on, CPU or OptiX)"
    if own_read:
        return f"Blender's read: {own_read}"
    image = nodes.bound_image(tree)
    if image is not None and image.source == "SEQUENCE":
        return "Blender's read: image sequences are filtered on the OSL path only"
    if tree.get(binding.UNBOUND_PROP):
        return f"Blender's read: {tree[binding.UNBOUND_PROP]}"
    if baked is None:
        if not binding.is_bound(tree):
            return "Blender's read until baked"
        if not binding.files_exist(tree):
            return "Blender's read: the baked files are missing (bake again)"
    elif not baked:
        return "Blender's read until baked"
    unfiltered = camera.no_footprint(scene) if scene is not None else None
    if unfiltered:
        return f"Blender's read: {unfiltered}"
    count = probe_count(spec)
    if wiring.state(tree) == "pass":
        return (f"Texture pass: the node path, {built(tree)} probes, in a 1-spp layer; "
                f"Blender's read in the {spec.samples}-spp render")
    if not count:
        return f"Blender's read: at {spec.samples} spp the samples integrate the pixel"
    built_count = built(tree)
    if wiring.state(tree) == "filter" and built_count < count:
        return (f"Node path, {built_count} of {count} probes (1 spp: the footprints the "
                "camera sees need no more)")
    return f"Node path, {count} probes (1 spp)"


def jitter_values(scene, spec, camera_values):
    """The jitter graph's Value nodes for a render of ``spec``: the seed (one more
    per frame when Cycles animates its seed) and the kernel's radius in pixels (0 where
    the camera gives no footprint: the read at the centre)."""
    cycles = getattr(scene, "cycles", None)
    seed = float(cycles.seed % 65536) if cycles is not None else 0.0  # exact in float32
    if cycles is not None and cycles.use_animated_seed:
        seed += float(scene.frame_current % 256) * 65536.0
    radius = spec.kernel.radius_px * spec.scale * camera_values["EWA Footprint"]
    return {"EWA Seed": seed, "EWA Sample Radius": radius}
