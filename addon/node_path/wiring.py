# SPDX-License-Identifier: GPL-3.0-or-later
"""The EWA group's wiring: which read reaches its outputs, switched by relinking.

An EWA group tree (``nodes.new_group``) holds the OSL Script node, Blender's own
Image Texture node of the image (the *fallback*) and the Mix nodes that pick the
Script where OSL runs. The node path adds a group node at most:

- **filter**: ``EWA Filter``, whose tree is the texture's filter graph (``graphs``),
  fed the group's Vector and Sequence and the fallback's read (its look where the
  footprint is finer than the texels);
- **pass**: the filter in the texture pass's view layer and the fallback in every other
  (a Mix whose factor is the View Layer attribute ``core.texture_pass.LAYER_PROP``,
  which Cycles folds per layer: ``addon/texture_pass``);
- **jitter**: ``EWA Jitter``, whose tree moves the coordinate to where a jittered
  sample would land; the fallback (node path) or the Script node (OSL path) reads there;
- **blender**: the fallback straight to the outputs (no group node);
- **osl**: the OSL Mix nodes to the outputs (no group node).

A group node not in use is removed, not left unlinked: Blender copies every tree a
render reaches, so an idle 300-node graph would cost each render ~1 ms. Switching is
a few links in a small tree. In EEVEE the fallback's read is taken (``_engine_mix``).
"""

from .. import nodes

FILTER_NODE, JITTER_NODE = "EWA Filter", "EWA Jitter"
#: Nodes of earlier add-on versions' node path, built inside the group: removed.
LEGACY_MARK = "ewa_node_path"
#: Marks the switching nodes the wiring adds (kept: a few nodes, no cost at render).
SWITCH_MARK = "ewa_switch"
STATES = ("filter", "pass", "jitter", "blender", "osl")
#: The Mix nodes of the pass state, by output.
PASS_MIX, PASS_ATTRIBUTE = "EWA Pass {}", "EWA Pass Layer"


def state(tree):
    """Which of ``STATES`` the group is wired for (what its outputs read)."""
    if FILTER_NODE in tree.nodes:
        return "pass" if PASS_MIX.format("Color") in tree.nodes else "filter"
    if JITTER_NODE in tree.nodes:
        return "jitter"
    out = _group_output(tree)
    color = out.inputs["Color"]
    if color.is_linked and color.links[0].from_node.name == "EWA or Fallback Color":
        return "osl"
    return "blender"


def show_filter(tree, filter_tree):
    """Wire the group to ``filter_tree`` (a texture's filter graph, ``graphs``)."""
    _drop_pass(tree)
    node, fallback = _filter_node(tree, filter_tree)
    _outputs(tree, _engine_mix(tree, "Color", node.outputs["Color"], fallback.outputs["Color"]),
             _engine_mix(tree, "Alpha", node.outputs["Alpha"], fallback.outputs["Alpha"]))


def _filter_node(tree, filter_tree):
    """The group node of ``filter_tree``, fed; and the fallback, reading at the Vector."""
    _remove_legacy(tree)
    _drop(tree, JITTER_NODE)
    nodes.add_sequence_input(tree)  # groups made before it get it here
    group_in, fallback = _group_input(tree), tree.nodes[nodes.FALLBACK_NODE_NAME]
    node = _group_node(tree, FILTER_NODE, filter_tree)
    _link(tree, group_in.outputs["Vector"], node.inputs["Vector"])
    _link(tree, group_in.outputs[nodes.SEQUENCE_INPUT], node.inputs["Sequence"])
    _link(tree, fallback.outputs["Color"], node.inputs["Source Color"])
    _link(tree, fallback.outputs["Alpha"], node.inputs["Source Alpha"])
    _reads_at(tree, group_in.outputs["Vector"])
    return node, fallback


def show_pass(tree, filter_tree):
    """Wire the group to ``filter_tree`` in the texture pass's view layer and to the
    fallback in every other layer (the render's own)."""
    node, fallback = _filter_node(tree, filter_tree)
    layer = _pass_attribute(tree)
    picked = [_pass_mix(tree, name, layer, fallback.outputs[name], node.outputs[name])
              for name in ("Color", "Alpha")]
    _outputs(tree, _engine_mix(tree, "Color", picked[0], fallback.outputs["Color"]),
             _engine_mix(tree, "Alpha", picked[1], fallback.outputs["Alpha"]))


def _drop_pass(tree):
    for name in (PASS_ATTRIBUTE, PASS_MIX.format("Color"), PASS_MIX.format("Alpha")):
        _drop(tree, name)


def _pass_attribute(tree):
    """The View Layer attribute that is 1 in the texture pass's layer only."""
    from ..core import texture_pass

    attribute = tree.nodes.get(PASS_ATTRIBUTE)
    if attribute is None:
        attribute = tree.nodes.new("ShaderNodeAttribute")
        attribute.name = attribute.label = PASS_ATTRIBUTE
        attribute[SWITCH_MARK] = 1
        attribute.location = (120.0, 620.0)
        attribute.hide = True
    attribute.attribute_type = "VIEW_LAYER"
    attribute.attribute_name = texture_pass.LAYER_PROP
    return attribute.outputs["Fac"]


def _pass_mix(tree, name, factor, beauty, texture_pass):
    """A Mix of ``beauty`` (factor 0) and ``texture_pass`` (1) for output ``name``."""
    data_type, suffix = _MIX[name]
    mix = tree.nodes.get(PASS_MIX.format(name))
    if mix is None:
        mix = tree.nodes.new("ShaderNodeMix")
        mix.name = mix.label = PASS_MIX.format(name)
        mix.data_type = data_type
        mix[SWITCH_MARK] = 1
        mix.location = (420.0, 560.0 - 120.0 * list(_MIX).index(name))
        mix.hide = True
    _link(tree, factor, nodes._socket(mix.inputs, "Factor_Float"))
    _link(tree, beauty, nodes._socket(mix.inputs, f"A_{suffix}"))
    _link(tree, texture_pass, nodes._socket(mix.inputs, f"B_{suffix}"))
    return nodes._socket(mix.outputs, f"Result_{suffix}")


def show_jitter(tree, jitter_tree, osl=False):
    """Wire the group to read where a jittered sample lands (``jitter_tree``, shared by
    every group of one kernel): the fallback there in Cycles (at the centre in EEVEE),
    or with ``osl`` the Script node there."""
    _remove_legacy(tree)
    _drop(tree, FILTER_NODE)
    _drop_pass(tree)
    group_in, fallback = _group_input(tree), tree.nodes[nodes.FALLBACK_NODE_NAME]
    node = _group_node(tree, JITTER_NODE, jitter_tree)
    _link(tree, group_in.outputs["Vector"], node.inputs["Vector"])
    moved = node.outputs["Vector"]
    script = tree.nodes.get(nodes.SCRIPT_NODE_NAME)
    if osl and script is not None:
        _link(tree, moved, script.inputs["uv"])
        _link(tree, group_in.outputs["Vector"], fallback.inputs["Vector"])
        _outputs(tree, *_osl_outputs(tree))
    else:
        _link(tree, _engine_mix(tree, "Vector", moved, group_in.outputs["Vector"]),
              fallback.inputs["Vector"])
        if script is not None:
            _link(tree, group_in.outputs["Vector"], script.inputs["uv"])
        _outputs(tree, fallback.outputs["Color"], fallback.outputs["Alpha"])


def show_blender(tree):
    """Wire the group to the fallback: Blender's own read, as unconverted."""
    _remove_legacy(tree)
    _drop(tree, FILTER_NODE)
    _drop(tree, JITTER_NODE)
    _drop_pass(tree)
    fallback = tree.nodes[nodes.FALLBACK_NODE_NAME]
    _reads_at(tree, _group_input(tree).outputs["Vector"])
    _outputs(tree, fallback.outputs["Color"], fallback.outputs["Alpha"])


def show_osl(tree):
    """Wire the group to the OSL script (the group as ``nodes.new_group`` makes it)."""
    _remove_legacy(tree)
    _drop(tree, FILTER_NODE)
    _drop(tree, JITTER_NODE)
    _drop_pass(tree)
    _reads_at(tree, _group_input(tree).outputs["Vector"])
    _outputs(tree, *_osl_outputs(tree))


def group_tree(tree, name):
    """The tree of the group's ``FILTER_NODE`` or ``JITTER_NODE``, or None."""
    node = tree.nodes.get(name)
    return node.node_tree if node is not None else None


def _osl_outputs(tree):
    """The (Color, Alpha) of the group's Script node, or of Blender's node where OSL is
    off (the mixes ``nodes.new_group`` makes)."""
    return (nodes._socket(tree.nodes["EWA or Fallback Color"].outputs, "Result_Color"),
            nodes._socket(tree.nodes["EWA or Fallback Alpha"].outputs, "Result_Float"))


def _reads_at(tree, vector):
    """The Script node and the fallback read at ``vector``."""
    fallback = tree.nodes[nodes.FALLBACK_NODE_NAME]
    _link(tree, vector, fallback.inputs["Vector"])
    script = tree.nodes.get(nodes.SCRIPT_NODE_NAME)
    if script is not None and "uv" in script.inputs:
        _link(tree, vector, script.inputs["uv"])


def _outputs(tree, color, alpha):
    out = _group_output(tree)
    _link(tree, color, out.inputs["Color"])
    _link(tree, alpha, out.inputs["Alpha"])


def _link(tree, source, target):
    """Link ``source`` to ``target`` unless that link is already there (a needless
    relink updates the tree, and Cycles re-syncs its shaders)."""
    if not (target.is_linked and target.links[0].from_socket == source):
        tree.links.new(source, target)


def _group_node(tree, name, node_tree):
    node = tree.nodes.get(name)
    if node is None:
        node = tree.nodes.new("ShaderNodeGroup")
        node.name = node.label = name
        node[SWITCH_MARK] = 1
        node.location = (300.0, 300.0)
    if node.node_tree != node_tree:
        node.node_tree = node_tree
    return node


def _drop(tree, name):
    node = tree.nodes.get(name)
    if node is not None:
        tree.nodes.remove(node)


def _remove_legacy(tree):
    for node in [n for n in tree.nodes if n.get(LEGACY_MARK)]:
        tree.nodes.remove(node)


#: A Mix node's sockets by data type.
_MIX = {"Color": ("RGBA", "Color"), "Alpha": ("FLOAT", "Float"), "Vector": ("VECTOR", "Vector")}


def _engine_mix(tree, name, cycles, eevee):
    """``cycles`` in Cycles, ``eevee`` in EEVEE: the Mix factor is linked from a Shader
    to RGB node, which Cycles skips (the factor's own 0 is used) and EEVEE evaluates to 1."""
    data_type, suffix = _MIX[name]
    mix = tree.nodes.get(f"EWA Engine {name}")
    if mix is None:
        mix = tree.nodes.new("ShaderNodeMix")
        mix.name = mix.label = f"EWA Engine {name}"
        mix.data_type = data_type
        mix[SWITCH_MARK] = 1
        mix.location = (520.0, 300.0 - 120.0 * len(_MIX) + 120.0 * list(_MIX).index(name))
        factor = nodes._socket(mix.inputs, "Factor_Float")
        factor.default_value = 0.0  # what Cycles uses: the link is absent there
        tree.links.new(_engine_switch(tree).outputs["Alpha"], factor)
    _link(tree, cycles, nodes._socket(mix.inputs, f"A_{suffix}"))
    _link(tree, eevee, nodes._socket(mix.inputs, f"B_{suffix}"))
    return nodes._socket(mix.outputs, f"Result_{suffix}")


def _engine_switch(tree):
    """The Shader to RGB node of an emission (1 in EEVEE, skipped by Cycles)."""
    switch = tree.nodes.get("EWA Engine Switch")
    if switch is None:
        emission = tree.nodes.new("ShaderNodeEmission")
        emission.name = emission.label = "EWA Engine Emission"
        emission.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
        switch = tree.nodes.new("ShaderNodeShaderToRGB")
        switch.name = switch.label = "EWA Engine Switch"
        for node, x in ((emission, 120.0), (switch, 320.0)):
            node[SWITCH_MARK] = 1
            node.location = (x, 500.0)
            node.hide = True
        tree.links.new(emission.outputs[0], switch.inputs[0])
    return switch


def _group_input(tree):
    return next(node for node in tree.nodes if node.bl_idname == "NodeGroupInput")


def _group_output(tree):
    return next(node for node in tree.nodes if node.bl_idname == "NodeGroupOutput")
