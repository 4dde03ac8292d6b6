# SPDX-License-Identifier: GPL-3.0-or-later
"""What each EWA texture feeds: colour that shading uses linearly, or data it does not.

A pixel integrates the *shading* over its footprint. Where the shading is linear in a
texture (base colour, emission, alpha, a Mix Shader factor, an AOV) the average of the
texture over the footprint shades as the average of the shading: the filter as it is.
Where it is not (roughness, a normal map, a bump height, a displacement, a texture's
coordinates) the filtered texture is not what the pixel converges to (issue 16; Pharr,
Wronski, Salvi & Fajardo 2024, "Filtering after shading with stochastic texture
filtering").

``classify`` follows the links from an EWA node's outputs to the inputs that consume
them, through reroutes, muted nodes, user groups (in and out), Separate/Combine, Math,
Vector Math, Map Range, Mix, Invert and RGB to BW, which pass a texture on linearly when
their other inputs are constants, and Color Ramp, curves, Gamma, Hue/Saturation, Clamp
and the non-affine Math operations, which do not (what follows them is data). An input
it does not know counts as data: filtering a data texture stochastically converges for
any use, filtering it as colour only for linear ones.
"""

from dataclasses import dataclass

from . import nodes

COLOUR, DATA = "colour", "data"
#: The sidebar's override on the group tree (``ShaderNodeTree.ewa_usage``).
AUTO = "auto"
OVERRIDE_PROP = "ewa_usage"

#: Shader inputs the closure is linear in (by socket name, on any shader node). Cycles'
#: Principled BSDF mixes its metal lobe by *Metallic* as it mixes transmission and coat
#: by their weights; filtered at 1 spp, a metallic mask's pixels are the filter's average
#: of the shading (lit pbr scene, 16 seeds: NMSE 9.0e-2 read per sample, 4.1e-2
#: filtered, band means alike: docs/addon.md, "What a texture feeds").
_LINEAR_SHADER_INPUTS = {
    "Base Color", "Color", "Emission Color", "Emission Strength", "Strength", "Alpha",
    "Subsurface Weight", "Transmission Weight", "Coat Weight", "Coat Tint", "Sheen Weight",
    "Sheen Tint", "Specular Tint", "Metallic", "Fac", "Weight",
}
#: Nodes whose inputs are all non-linear uses, whatever the socket.
_DATA_CONSUMERS = {
    "ShaderNodeNormalMap", "ShaderNodeBump", "ShaderNodeDisplacement",
    "ShaderNodeVectorDisplacement", "ShaderNodeMapping", "ShaderNodeTangent",
}
#: Outputs, by node and input: linear (an AOV, a light's or the world's emission).
_LINEAR_OUTPUTS = {
    ("ShaderNodeOutputAOV", "Color"), ("ShaderNodeOutputAOV", "Value"),
    ("ShaderNodeOutputMaterial", "Surface"), ("ShaderNodeOutputMaterial", "Volume"),
    ("ShaderNodeOutputWorld", "Surface"), ("ShaderNodeOutputWorld", "Volume"),
    ("ShaderNodeOutputLight", "Surface"),
}
#: Nodes that pass a texture on unchanged in kind (linear in each input).
_LINEAR_PASS = {"NodeReroute", "ShaderNodeSeparateXYZ", "ShaderNodeCombineXYZ",
                "ShaderNodeSeparateRGB", "ShaderNodeCombineRGB", "ShaderNodeRGBToBW"}
#: Nodes after which a texture is data (non-linear in their input).
_NONLINEAR_PASS = {"ShaderNodeValToRGB", "ShaderNodeRGBCurve", "ShaderNodeFloatCurve",
                   "ShaderNodeVectorCurve", "ShaderNodeGamma", "ShaderNodeHueSaturation",
                   "ShaderNodeClamp", "ShaderNodeBrightContrast"}
#: Math operations affine in the texture when the other operand is a constant; for the
#: ones not symmetric, the inputs (by index) the texture may enter.
_AFFINE_MATH = {"ADD": (0, 1), "SUBTRACT": (0, 1), "MULTIPLY": (0, 1), "DIVIDE": (0,),
                "MULTIPLY_ADD": (0, 1, 2)}
_AFFINE_VECTOR_MATH = {"ADD": (0, 1), "SUBTRACT": (0, 1), "MULTIPLY": (0, 1), "DIVIDE": (0,),
                       "SCALE": (0, 3), "MULTIPLY_ADD": (0, 1, 2)}
_LINEAR_BLENDS = {"MIX", "ADD", "SUBTRACT", "MULTIPLY"}


@dataclass(frozen=True)
class Usage:
    """An EWA texture's class (``COLOUR`` or ``DATA``), what it was found to feed, as
    "Node: Input" texts, and whether the class is the user's override."""

    kind: str
    uses: tuple
    overridden: bool = False

    def describe(self):
        what = ", ".join(self.uses[:3]) + (", ..." if len(self.uses) > 3 else "")
        told = " (set by hand)" if self.overridden else ""
        return f"{self.kind}{told}: {what}" if what else f"{self.kind}{told}: feeds nothing"


def _input_index(node, socket):
    return next(i for i, s in enumerate(node.inputs) if s == socket)


def _others_linked(node, socket, indices=None):
    """True when an input other than ``socket`` (among ``indices``, all if None, enabled
    ones only) is linked: the node then combines the texture with something varying."""
    for i, other in enumerate(node.inputs):
        if other == socket or not other.enabled or (indices is not None and i not in indices):
            continue
        if other.is_linked:
            return True
    return False


def _pass(node, socket):
    """How ``node`` passes on what reaches its input ``socket``: "linear", "nonlinear",
    or None when the node consumes it."""
    kind = node.bl_idname
    if kind in _LINEAR_PASS:
        return "linear"
    if kind in _NONLINEAR_PASS:
        return "nonlinear"
    if kind in ("ShaderNodeSeparateColor", "ShaderNodeCombineColor"):
        return "linear" if node.mode == "RGB" else "nonlinear"
    if kind == "ShaderNodeMath":
        index = _input_index(node, socket)
        affine = index in _AFFINE_MATH.get(node.operation, ())
        if node.operation in ("MULTIPLY", "DIVIDE"):
            affine = affine and not _others_linked(node, socket)
        if node.operation == "MULTIPLY_ADD" and index < 2:
            affine = affine and not _others_linked(node, socket, (0, 1))
        return "linear" if affine and not node.use_clamp else "nonlinear"
    if kind == "ShaderNodeVectorMath":
        index = _input_index(node, socket)
        affine = index in _AFFINE_VECTOR_MATH.get(node.operation, ())
        if node.operation in ("MULTIPLY", "DIVIDE", "SCALE"):
            affine = affine and not _others_linked(node, socket)
        if node.operation == "MULTIPLY_ADD" and index < 2:
            affine = affine and not _others_linked(node, socket, (0, 1))
        return "linear" if affine else "nonlinear"
    if kind == "ShaderNodeMapRange":
        affine = node.interpolation_type == "LINEAR" and not node.clamp
        is_value = socket.name in ("Value", "Vector")
        return "linear" if affine and is_value and not _others_linked(node, socket) else "nonlinear"
    if kind in ("ShaderNodeMix", "ShaderNodeMixRGB"):
        is_factor = lambda s: s.name == "Fac" or s.identifier.startswith("Factor")
        factors = [s for s in node.inputs if s.enabled and is_factor(s)]
        clamps = getattr(node, "clamp_result", False) or getattr(node, "use_clamp", False)
        blend = getattr(node, "blend_type", "MIX")
        if is_factor(socket):  # (1 - f) A + f B is affine in f when A and B are constant
            linear = blend == "MIX" and not _others_linked(node, socket)
        else:  # affine in a colour when the factor (and, to multiply, the other) is constant
            linear = (blend in _LINEAR_BLENDS and not any(f.is_linked for f in factors)
                      and (blend != "MULTIPLY" or not _others_linked(node, socket)))
        return "linear" if linear and not clamps else "nonlinear"
    if kind == "ShaderNodeInvert":
        return "linear" if socket.name == "Color" and not _others_linked(node, socket) \
            else "nonlinear"
    return None


def _consumes(node, socket):
    """The class of the use when ``node`` consumes ``socket``: COLOUR or DATA."""
    kind = node.bl_idname
    if (kind, socket.name) in _LINEAR_OUTPUTS:
        return COLOUR
    if kind in _DATA_CONSUMERS or kind.startswith("ShaderNodeOutput"):
        return DATA
    if kind.startswith("ShaderNodeTex") or nodes.is_ewa_node(node):
        return DATA  # a texture's coordinates or its parameters
    if kind == "ShaderNodeMixShader" or kind == "ShaderNodeAddShader":
        return COLOUR
    if any(out.type == "SHADER" for out in node.outputs):
        return COLOUR if socket.name in _LINEAR_SHADER_INPUTS else DATA
    return DATA  # not known: data is the safe side


def _group_users(tree):
    """Group nodes (in any node tree) whose group is ``tree``, with the tree they sit in."""
    import bpy
    trees = [m.node_tree for m in bpy.data.materials if m.node_tree is not None]
    trees += [w.node_tree for w in bpy.data.worlds if w.node_tree is not None]
    trees += [g for g in bpy.data.node_groups if g.bl_idname == "ShaderNodeTree"]
    trees += [light.node_tree for light in bpy.data.lights if light.node_tree is not None]
    return [(node, holder) for holder in trees for node in holder.nodes
            if node.bl_idname == "ShaderNodeGroup" and node.node_tree == tree]


def uses_of(ewa_node, tree):
    """{(use text, class)} of one EWA node in ``tree`` (the tree holding it): every input
    its outputs reach."""
    found = set()
    # work items: (output socket, the tree it is in, group nodes entered, the first node
    # on the way that is not linear in it, "" if none)
    work = [(out, tree, (), "") for out in ewa_node.outputs if out.is_linked]
    seen = set()
    while work:
        socket, where, entered, bent = work.pop()
        key = (socket.as_pointer(), entered, bent)
        if key in seen:
            continue
        seen.add(key)
        for link in socket.links:
            if not link.is_valid or link.is_muted:
                continue
            node, target = link.to_node, link.to_socket
            if nodes.is_ewa_node(node) and target.name == nodes.SEQUENCE_INPUT:
                continue  # the add-on's own scheduling link (node_path.schedule.sequence_tree)
            if node.mute:  # a muted node passes its input on to the outputs it links it to
                work += [(il.to_socket, where, entered, bent) for il in node.internal_links
                         if il.from_socket == target]
                continue
            if node.bl_idname == "ShaderNodeGroup" and not nodes.is_ewa_node(node) \
                    and node.node_tree is not None:
                for inner in node.node_tree.nodes:
                    if inner.bl_idname == "NodeGroupInput":
                        work += [(s, node.node_tree, entered + (node.as_pointer(),), bent)
                                 for s in inner.outputs if s.identifier == target.identifier]
                continue
            if node.bl_idname == "NodeGroupOutput":
                if entered:
                    outer = entered[-1]
                    users = [(n, h) for n, h in _group_users(where) if n.as_pointer() == outer]
                else:  # the EWA node inside a group: every place the group is used
                    users = _group_users(where)
                for group_node, holder in users:
                    work += [(s, holder, entered[:-1], bent) for s in group_node.outputs
                             if s.identifier == target.identifier]
                continue
            passing = _pass(node, target)
            if passing is not None:
                bends = passing == "nonlinear" and not bent
                work += [(out, where, entered, (node.label or node.name) if bends else bent)
                         for out in node.outputs if out.enabled]
                continue
            kind = _consumes(node, target)
            text = f"{node.label or node.name}: {target.name}"
            text += f" (after {bent})" if bent else ""
            found.add((text, DATA if bent else kind))
    return found


def classify(group, ewa_nodes):
    """The Usage of an EWA group tree from ``ewa_nodes``, every EWA node using it: DATA
    when any use is; the tree's override (the sidebar's) wins."""
    found = set()
    for node in ewa_nodes:
        found |= uses_of(node, node.id_data)
    kind = DATA if any(kind == DATA for _, kind in found) else COLOUR
    uses = tuple(sorted(text for text, _ in found))
    override = group.get(OVERRIDE_PROP, AUTO)
    if override in (COLOUR, DATA):
        return Usage(override, uses, overridden=True)
    return Usage(kind, uses)


def scene_usages(scene):
    """{group tree pointer: Usage} of every EWA group a render of ``scene`` uses."""
    from . import scan
    by_group, seen = {}, set()
    for tree in scan.shader_trees(scene):
        for node in scan.ewa_nodes_in(tree, seen):
            by_group.setdefault(node.node_tree.as_pointer(), (node.node_tree, []))[1].append(node)
    return {pointer: classify(group, members) for pointer, (group, members) in by_group.items()}
