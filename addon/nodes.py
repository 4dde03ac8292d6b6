# SPDX-License-Identifier: GPL-3.0-or-later
"""The "EWA Image Texture" node group: an OSL Script node behind artist-facing sockets.

Beside the Script node the group holds Blender's own Image Texture node of the same
image ("EWA Fallback"); two Mix nodes take the Script node's result where OSL runs and
the fallback's everywhere else (EEVEE, Cycles with SVM, GPUs without OSL): a link from
a Script node acts as absent where OSL does not run, so the Mix factor, linked from the
Script's ``osl_active`` output (1) and 0 by default, selects in the graph itself,
with no handler and no add-on needed.

Each group node gets its own group tree (like a single-user datablock), because the
texture it filters is a property of the tree: the Script node inside reads one baked
atlas, and shader groups have no string sockets to pass a file name through. The
tree carries the binding as plain ID properties (``ewa_image``, ``ewa_extension``,
``ewa_straight_alpha``), so a .blend opened without the add-on still has everything
Cycles needs: the shader is an internal text, the atlas path a ``//`` path.
"""

import struct

import bpy

from .core import constants, shader

GROUP_NAME = "EWA Image Texture"
SCRIPT_NODE_NAME = "EWA Script"
FALLBACK_NODE_NAME = "EWA Fallback"
TEXT_NAME = shader.SHADER_NAME
#: ID property marking our group trees; its value is the binding's format version.
MARKER = "ewa_texture_filter"
EXTENSIONS = ("REPEAT", "EXTEND", "CLIP", "MIRROR")
#: The Image Texture node's settings that pick an image sequence's frame; the fallback
#: node keeps those of the converted node (it shows them, the bake reads them there).
FRAME_SETTINGS = ("frame_start", "frame_duration", "frame_offset", "use_cyclic",
                  "use_auto_refresh")
#: What a group without a fallback node (an earlier add-on's) reads a sequence with.
DEFAULT_FRAMES = {"frame_start": 1, "frame_duration": 1, "frame_offset": 0, "use_cyclic": False,
                  "use_auto_refresh": False}


class ShaderCompileError(RuntimeError):
    """Cycles could not build the Script node's sockets from the shader."""


def shader_text():
    """The internal text holding the shader, created or refreshed from this add-on's source.

    A Script node keeps the bytecode compiled from its text, so when the text changes
    (a file made with another version of the add-on) every EWA Script node is rebuilt.
    """
    source = shader.source()
    text = bpy.data.texts.get(TEXT_NAME)
    if text is None:
        text = bpy.data.texts.new(TEXT_NAME)
        text.write(source)
    elif text.as_string() != source:
        text.clear()
        text.write(source)
        for tree in bpy.data.node_groups:
            if MARKER in tree.keys() and SCRIPT_NODE_NAME in tree.nodes:
                compile_script(tree.nodes[SCRIPT_NODE_NAME])
    return text


def compile_script(script):
    """Build the Script node's sockets from its text (works headless, NOTES.md)."""
    from cycles import osl

    messages = []
    osl.update_script_node(script, lambda kind, message: messages.append(message))
    if not script.outputs:
        raise ShaderCompileError(f"{TEXT_NAME} did not compile: {'; '.join(messages) or 'no sockets'}")


def is_ewa_tree(tree):
    return tree is not None and tree.bl_idname == "ShaderNodeTree" and MARKER in tree.keys()


def is_ewa_node(node):
    return node.bl_idname == "ShaderNodeGroup" and is_ewa_tree(node.node_tree)


def any_ewa_trees():
    """Cheap test used by the render handler: does this file hold any EWA group at all?"""
    return any(MARKER in tree.keys() for tree in bpy.data.node_groups)


def script_node(tree):
    node = tree.nodes.get(SCRIPT_NODE_NAME)
    if node is None or node.bl_idname != "ShaderNodeScript":
        raise ShaderCompileError(f"node group {tree.name!r} has no {SCRIPT_NODE_NAME!r} node")
    return node


def _new_socket(tree, name, in_out, socket_type, description):
    socket = tree.interface.new_socket(name, in_out=in_out, socket_type=socket_type)
    socket.description = description
    return socket


#: The group input through which the node path filters one texture of a material after
#: another (``node_path.schedule.sequence_tree``).
SEQUENCE_INPUT = "Sequence"


def add_sequence_input(tree):
    """The Sequence input (groups made before it get it when first synced)."""
    if any(item.item_type == "SOCKET" and item.in_out == "INPUT" and item.name == SEQUENCE_INPUT
           for item in tree.interface.items_tree):
        return
    socket = _new_socket(tree, SEQUENCE_INPUT, "INPUT", "NodeSocketFloat",
                         "Set by the add-on: the material's previous EWA texture, so that the "
                         "node path filters one texture at a time (Cycles' SVM stack)")
    socket.hide_value = True


def new_group():
    """A fresh group tree: Vector in; Color and Alpha out; the Script node between."""
    tree = bpy.data.node_groups.new(GROUP_NAME, "ShaderNodeTree")
    tree[MARKER] = 1
    vector = _new_socket(tree, "Vector", "INPUT", "NodeSocketVector",
                         "Texture coordinates (UV); connect a UV Map or Texture Coordinate node")
    vector.hide_value = True
    add_sequence_input(tree)
    _new_socket(tree, "Color", "OUTPUT", "NodeSocketColor", "EWA-filtered colour")
    _new_socket(tree, "Alpha", "OUTPUT", "NodeSocketFloat", "EWA-filtered alpha")
    group_in = tree.nodes.new("NodeGroupInput")
    group_out = tree.nodes.new("NodeGroupOutput")
    script = tree.nodes.new("ShaderNodeScript")
    script.name = script.label = SCRIPT_NODE_NAME
    script.mode = "INTERNAL"
    script.script = shader_text()
    compile_script(script)
    fallback = tree.nodes.new("ShaderNodeTexImage")
    fallback.name = fallback.label = FALLBACK_NODE_NAME
    group_in.location, script.location, group_out.location = (-300, 0), (0, 0), (500, 0)
    fallback.location = (0, -420)
    script.width = 220
    tree.links.new(group_in.outputs["Vector"], script.inputs["uv"])
    tree.links.new(group_in.outputs["Vector"], fallback.inputs["Vector"])
    for k, (name, kind) in enumerate((("Color", "RGBA"), ("Alpha", "FLOAT"))):
        mix = tree.nodes.new("ShaderNodeMix")
        mix.name = mix.label = f"EWA or Fallback {name}"
        mix.data_type = kind
        mix.location = (300, -120 * k)
        suffix = "Color" if kind == "RGBA" else "Float"
        factor = _socket(mix.inputs, "Factor_Float")
        factor.default_value = 0.0  # where OSL does not run: the fallback
        tree.links.new(script.outputs["osl_active"], factor)
        tree.links.new(script.outputs[name], _socket(mix.inputs, f"B_{suffix}"))
        if name == "Color":
            tree.links.new(fallback.outputs["Color"], _socket(mix.inputs, "A_Color"))
        else:
            _socket(mix.inputs, "A_Float").default_value = 1.0
        tree.links.new(_socket(mix.outputs, f"Result_{suffix}"), group_out.inputs[name])
    tree["ewa_extension"] = "REPEAT"
    tree["ewa_straight_alpha"] = 0
    return tree


def _socket(sockets, identifier):
    """A node socket by identifier (Mix nodes have one A, B and Result per data type)."""
    return next(socket for socket in sockets if socket.identifier == identifier)


def bind(tree, image, extension="REPEAT", straight_alpha=False, interpolation="Linear",
         alpha_used=False):
    """Say which image the group filters, how it extends beyond [0, 1], and how the
    converted node interpolated and whether its Alpha was used (the fallback's look)."""
    if extension not in EXTENSIONS:
        raise ValueError(f"extension {extension!r} is not one of {EXTENSIONS}")
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation {interpolation!r} is not one of {tuple(INTERPOLATIONS)}")
    if image is None:
        tree.pop("ewa_image", None)
    else:
        tree["ewa_image"] = image
    tree["ewa_extension"] = extension
    tree["ewa_straight_alpha"] = int(bool(straight_alpha))
    tree["ewa_interpolation"] = interpolation
    tree["ewa_alpha_used"] = int(bool(alpha_used))
    set_inputs(tree, {"interpolation": interpolation_code(tree)})
    sync_fallback(tree)


def sync_fallback(tree):
    """Make the fallback Image Texture node show what the group is bound to: image,
    extension, interpolation, and its Alpha used exactly when the converted node's was
    (Blender's node decides from that whether to unassociate its colour)."""
    fallback = tree.nodes.get(FALLBACK_NODE_NAME)
    if fallback is None:  # a group made by an earlier version of the add-on
        return
    image = bound_image(tree)
    if fallback.image != image:
        fallback.image = image
    if fallback.extension != bound_extension(tree):
        fallback.extension = bound_extension(tree)
    interpolation = bound_interpolation(tree)
    if fallback.interpolation != interpolation:
        fallback.interpolation = interpolation
    mix = tree.nodes.get("EWA or Fallback Alpha")
    alpha_in = _socket(mix.inputs, "A_Float")
    if bool(tree.get("ewa_alpha_used", 0)) != alpha_in.is_linked:
        if alpha_in.is_linked:
            tree.links.remove(alpha_in.links[0])
        else:
            tree.links.new(fallback.outputs["Alpha"], alpha_in)


def set_frames(tree, image_user):
    """Take an image user's frame settings (Start Frame, Frames, Offset, Cyclic, Auto
    Refresh of an image sequence) into the group's fallback node."""
    fallback = tree.nodes.get(FALLBACK_NODE_NAME)
    if fallback is not None:
        for name in FRAME_SETTINGS:
            setattr(fallback.image_user, name, getattr(image_user, name))


def frame_settings(tree):
    """The group's frame settings for an image sequence, by ``FRAME_SETTINGS`` name."""
    fallback = tree.nodes.get(FALLBACK_NODE_NAME)
    if fallback is None:
        return dict(DEFAULT_FRAMES)
    return {name: getattr(fallback.image_user, name) for name in FRAME_SETTINGS}


def bound_image(tree):
    image = tree.get("ewa_image")
    return image if isinstance(image, bpy.types.Image) else None


#: The Image Texture node's interpolations, and how the filter reconstructs each between
#: texel centres (docs/math.md, "Magnification"; Smart reads as Cubic in Cycles).
INTERPOLATIONS = {"Closest": "closest", "Linear": "linear", "Cubic": "cubic", "Smart": "cubic"}


def bound_interpolation(tree):
    interpolation = tree.get("ewa_interpolation", "Linear")
    return interpolation if interpolation in INTERPOLATIONS else "Linear"


def interpolation_code(tree):
    """The Script node's ``interpolation`` input for the tree's bound interpolation."""
    return constants.RECON_CODES[INTERPOLATIONS[bound_interpolation(tree)]]


def bound_extension(tree):
    extension = tree.get("ewa_extension", "REPEAT")
    return extension if extension in EXTENSIONS else "REPEAT"


def as_float32(value):
    """``value`` as the float32 a socket holds: compare with this, or a write of an
    unchanged value still updates the tree (and Cycles re-syncs its shaders)."""
    return struct.unpack("f", struct.pack("f", value))[0]


def set_inputs(tree, values):
    """Set Script-node inputs by name, touching only those that change (no needless
    depsgraph updates); unknown names are a programming error."""
    script = script_node(tree)
    for name, value in values.items():
        socket = script.inputs.get(name)
        if socket is None:
            raise KeyError(f"the EWA shader has no input {name!r}")
        current = socket.default_value
        if isinstance(value, float):
            if current != as_float32(value):
                socket.default_value = value
        elif isinstance(value, str) or not hasattr(current, "__len__"):
            if current != value:
                socket.default_value = value
        elif tuple(current) != tuple(value):
            socket.default_value = value


def input_values(tree, names):
    script = script_node(tree)
    return {name: script.inputs[name].default_value for name in names}


def add_ewa_node(node_tree, image=None, location=(0.0, 0.0), extension="REPEAT"):
    """Add an EWA group node (with a UV Map node feeding it) to ``node_tree``."""
    group = new_group()
    bind(group, image, extension)
    node = node_tree.nodes.new("ShaderNodeGroup")
    node.node_tree = group
    node.location = location
    node.width = 240
    if image is not None:
        node.label = f"EWA {image.name}"
    uv = node_tree.nodes.new("ShaderNodeUVMap")
    uv.location = (location[0] - 200, location[1] - 40)
    node_tree.links.new(uv.outputs["UV"], node.inputs["Vector"])
    return node
