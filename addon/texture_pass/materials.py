# SPDX-License-Identifier: GPL-3.0-or-later
"""What a converted material adds for the texture pass: three AOV outputs and a switch
that makes its surface shade nothing in the pass's view layer.

A material takes part where its Material Output's surface is one Principled BSDF,
Diffuse BSDF or Emission shader whose diffuse or emission colour an EWA colour texture
feeds (through any nodes of the material's tree) and which is opaque (a Principled
Alpha that is 1 and unlinked). Its nodes (``MARK``) write:

- ``EWA Diffuse``: what feeds the diffuse colour (Principled Base Color, Diffuse Color);
- ``EWA Emission``: what feeds the emission colour (Emission Color, or the Emission
  shader's Color), black where the shader has none;
- ``EWA Surface``: (1, s, s²), s its ``core.texture_pass.surface_id`` (object random,
  material index).

A Mix Shader between the shader and the output takes a View Layer attribute
(``LAYER_PROP``) as its factor: 0 in every layer but the pass, where the surface is a
Holdout (no light is sampled, no ray continues) and the AOVs are all that is left to
compute. Not an empty input, nor a black Emission: Cycles then takes the surface for a
constant emission and never runs the graph that feeds the AOVs with the filter (the
pass then held Blender's read: measured). Cycles folds the attribute as a constant per layer, so in
the beauty the switch and its second branch cost nothing (NOTES, "a per-scene switch").
The nodes stay after a render (a later render reuses the compiled material; Blender's
read renders without the add-on); ``remove`` takes them out.
"""

from dataclasses import dataclass

from .. import nodes, usage
from ..core import texture_pass as tp

#: Marks the nodes this module adds to a material.
MARK = "ewa_texture_pass"
#: Shader nodes whose colour the pass corrects: bl_idname -> (diffuse input, emission input).
SHADERS = {"ShaderNodeBsdfPrincipled": ("Base Color", "Emission Color"),
           "ShaderNodeBsdfDiffuse": ("Color", None),
           "ShaderNodeEmission": (None, "Color")}
#: Why a material with converted colour textures takes no part, for the sidebar.
NOT_ONE_SHADER = "its surface is not one Principled BSDF, Diffuse BSDF or Emission"
NOT_OPAQUE = "its Principled Alpha is not 1"
NO_COLOUR = "no converted colour texture feeds its diffuse or emission colour"


@dataclass(frozen=True)
class Target:
    """A material's shader and the inputs whose colour the pass corrects (None: none)."""

    material: object
    shader: object
    diffuse: object
    emission: object


def surface_output(tree):
    """The Material Output node Cycles renders (active, for all engines or Cycles)."""
    outputs = [n for n in tree.nodes if n.bl_idname == "ShaderNodeOutputMaterial"
               and n.target in ("ALL", "CYCLES")]
    active = [n for n in outputs if n.is_active_output]
    return (active or outputs or [None])[0]


def _surface_shader(tree):
    """The shader linked into the output's Surface, looking through the pass switch."""
    output = surface_output(tree)
    if output is None or not output.inputs["Surface"].is_linked:
        return None
    shader = output.inputs["Surface"].links[0].from_node
    if shader.get(MARK) and shader.bl_idname == "ShaderNodeMixShader":
        links = shader.inputs[1].links
        shader = links[0].from_node if links else None
    return shader


def _fed_by_colour_texture(socket, colour_groups):
    """Whether an EWA group of ``colour_groups`` (tree pointers) is upstream of ``socket``
    in its tree."""
    stack, seen = [link.from_node for link in socket.links if not link.is_muted], set()
    while stack:
        node = stack.pop()
        if node.name in seen:
            continue
        seen.add(node.name)
        if nodes.is_ewa_node(node) and not node.mute and \
                node.node_tree.as_pointer() in colour_groups:
            return True
        for other in node.inputs:
            stack += [link.from_node for link in other.links if not link.is_muted]
    return False


def target(material, colour_groups):
    """The material's ``Target``, or the reason it has none (a string)."""
    tree = material.node_tree
    shader = _surface_shader(tree) if tree is not None else None
    if shader is None or shader.bl_idname not in SHADERS:
        return NOT_ONE_SHADER
    alpha = shader.inputs.get("Alpha")
    if alpha is not None and (alpha.is_linked or alpha.default_value < 1.0):
        return NOT_OPAQUE
    diffuse, emission = (shader.inputs[name] if name else None for name in SHADERS[shader.bl_idname])
    fed = [s for s in (diffuse, emission) if s is not None and
           _fed_by_colour_texture(s, colour_groups)]
    if not fed:
        return NO_COLOUR
    return Target(material, shader, diffuse, emission)


def colour_groups(scene, groups):
    """Pointers of the EWA group trees among ``groups`` that are colour (``usage``)."""
    usages = usage.scene_usages(scene)
    return {tree.as_pointer() for tree in groups
            if usages.get(tree.as_pointer()) is not None
            and usages[tree.as_pointer()].kind == usage.COLOUR}


def install(found, index):
    """Add (or refresh) the pass's nodes in the material of ``found`` (a ``Target``);
    ``index``: the material's index among the scene's targets (its surface id)."""
    tree = found.material.node_tree
    added = {n.get(MARK): n for n in tree.nodes if n.get(MARK)}
    output = surface_output(tree)

    def node(role, bl_idname, location):
        existing = added.get(role)
        if existing is not None and existing.bl_idname == bl_idname:
            return existing
        made = tree.nodes.new(bl_idname)
        made[MARK] = role
        made.name = made.label = f"EWA Pass {role}"
        made.location = (output.location.x + location[0], output.location.y + location[1])
        made.hide = True
        return made

    for role, socket in (("diffuse", found.diffuse), ("emission", found.emission)):
        aov = node(role, "ShaderNodeOutputAOV", (0.0, -160.0 - 40.0 * len(role)))
        aov.aov_name = tp.AOV_DIFFUSE if role == "diffuse" else tp.AOV_EMISSION
        _feed(tree, aov.inputs["Color"], socket)
    _install_surface(tree, node, index)
    _install_switch(tree, node, output, found.shader)


def _feed(tree, target, socket):
    """``target`` takes what ``socket`` takes: its link's source, or its value."""
    if socket is not None and socket.is_linked:
        source = socket.links[0].from_socket
        if not (target.is_linked and target.links[0].from_socket == source):
            tree.links.new(source, target)
        return
    for link in list(target.links):
        tree.links.remove(link)
    value = tuple(socket.default_value) if socket is not None else (0.0, 0.0, 0.0, 1.0)
    target.default_value = value


def _install_surface(tree, node, index):
    """EWA Surface = (1, s, s²), s = fract(object random + index * golden fraction)."""
    info = node("object", "ShaderNodeObjectInfo", (-600.0, -300.0))
    spread = node("spread", "ShaderNodeMath", (-400.0, -300.0))
    spread.operation = "MULTIPLY_ADD"
    spread.inputs[1].default_value = 1.0
    spread.inputs[2].default_value = tp.surface_id(0.0, index)
    fract = node("fract", "ShaderNodeMath", (-300.0, -300.0))
    fract.operation = "FRACT"
    square = node("square", "ShaderNodeMath", (-200.0, -300.0))
    square.operation = "MULTIPLY"
    combine = node("combine", "ShaderNodeCombineColor", (-100.0, -300.0))
    combine.mode = "RGB"
    combine.inputs[0].default_value = 1.0
    aov = node("surface", "ShaderNodeOutputAOV", (0.0, -300.0))
    aov.aov_name = tp.AOV_SURFACE
    for source, target in ((info.outputs["Random"], spread.inputs[0]),
                           (spread.outputs[0], fract.inputs[0]),
                           (fract.outputs[0], square.inputs[0]),
                           (fract.outputs[0], square.inputs[1]),
                           (fract.outputs[0], combine.inputs[1]),
                           (square.outputs[0], combine.inputs[2]),
                           (combine.outputs[0], aov.inputs["Color"])):
        if not (target.is_linked and target.links[0].from_socket == source):
            tree.links.new(source, target)


def _install_switch(tree, node, output, shader):
    """Output <- Mix Shader(View Layer attribute; the shader, a Holdout)."""
    attribute = node("attribute", "ShaderNodeAttribute", (-200.0, 120.0))
    attribute.attribute_type = "VIEW_LAYER"
    attribute.attribute_name = tp.LAYER_PROP
    holdout = node("holdout", "ShaderNodeHoldout", (-200.0, 40.0))
    switch = node("switch", "ShaderNodeMixShader", (-100.0, 80.0))
    surface = output.inputs["Surface"]
    for source, target in ((attribute.outputs["Fac"], switch.inputs[0]),
                           (shader.outputs[0], switch.inputs[1]),
                           (holdout.outputs[0], switch.inputs[2]),
                           (switch.outputs[0], surface)):
        if not (target.is_linked and target.links[0].from_socket == source):
            tree.links.new(source, target)


def remove(tree):
    """Take the pass's nodes out of a material's ``tree``, its shader linked to the
    output again."""
    switch = next((n for n in tree.nodes if n.get(MARK) == "switch"), None)
    if switch is not None and switch.inputs[1].is_linked:
        shader_socket = switch.inputs[1].links[0].from_socket
        for link in list(switch.outputs[0].links):
            tree.links.new(shader_socket, link.to_socket)
    for added in [n for n in tree.nodes if n.get(MARK)]:
        tree.nodes.remove(added)


def installed(material):
    """Whether ``material`` holds the pass's nodes."""
    tree = material.node_tree
    return tree is not None and any(n.get(MARK) for n in tree.nodes)
