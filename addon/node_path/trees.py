# SPDX-License-Identifier: GPL-3.0-or-later
"""Node trees from ``core.netlist`` netlists, templates copied per texture, and trees read
back into netlists.

Every Python node operation costs in proportion to the tree it edits (Blender updates
the whole tree after each), so building a 300-node graph node by node takes a large
fraction of a second. A graph is therefore built once per *shape* (``template``), kept
for the session as an unused tree (not saved, not rendered), and copied per texture:
``tree.copy()`` is a single operation, and binding a copy's images and values touches
a few dozen sockets.
"""

import bpy

from ..core import expr, netlist
from ..nodes import as_float32

#: Marks the add-on's generated trees; its value is what the tree was made from (a key).
KEY_PROP = "ewa_graph_key"
#: An Image Texture node's slot (``expr.image``), bound per copy (``bind``).
SLOT_PROP = "ewa_slot"
#: Group sockets typed other than by their expression kind.
SOCKET_TYPES = {expr.FLOAT: "NodeSocketFloat", expr.VECTOR: "NodeSocketVector"}
#: Node settings a netlist carries, per node type (besides inputs).
_SETTINGS = {
    "ShaderNodeMath": ("operation", "use_clamp"),
    "ShaderNodeVectorMath": ("operation",),
    "ShaderNodeMix": ("data_type",),
    "ShaderNodeTexImage": ("interpolation", "extension"),
    "ShaderNodeVectorTransform": ("vector_type", "convert_from", "convert_to"),
    "ShaderNodeTexWhiteNoise": ("noise_dimensions",),
}
_COLUMN = 14  # nodes per column of the layout


def build(specs, name, key, socket_types=None, tree_type="ShaderNodeTree", node_types=None):
    """A new group tree holding the netlist ``specs`` (``netlist.lower``), marked with
    ``key``. ``socket_types``: {group socket name: bpy socket type} where a socket is
    not typed by its kind (a Color). ``tree_type`` and ``node_types`` ({netlist type:
    bl_idname}) build it in another editor (the compositor's Math nodes)."""
    tree = bpy.data.node_groups.new(name, tree_type)
    tree[KEY_PROP] = key
    made = {}
    for index, spec in enumerate(specs):
        made[spec.name] = node = _new_node(tree, spec, socket_types or {}, node_types or {})
        node.location = (200.0 * (index // _COLUMN), -60.0 * (index % _COLUMN))
    types = {spec.name: spec.type for spec in specs}
    for spec in specs:
        node = made[spec.name]
        for socket_key, source in spec.inputs.items():
            socket = _socket(node.inputs, socket_key, spec.type)
            if isinstance(source, netlist.Link):
                tree.links.new(_socket(made[source.node].outputs, source.key,
                                       types[source.node]), socket)
            else:
                _set_default(socket, source)
    return tree


def _new_node(tree, spec, socket_types, node_types):
    if spec.type in ("NodeGroupInput", "NodeGroupOutput"):
        in_out = "INPUT" if spec.type == "NodeGroupInput" else "OUTPUT"
        for socket_name, kind in spec.props["sockets"]:
            tree.interface.new_socket(socket_name, in_out=in_out,
                                      socket_type=socket_types.get(socket_name,
                                                                   SOCKET_TYPES[kind]))
    node = tree.nodes.new(node_types.get(spec.type, spec.type))
    node.name = spec.name
    node.hide = spec.type not in ("NodeGroupInput", "NodeGroupOutput")
    for setting in _SETTINGS.get(spec.type, ()):
        if setting in spec.props:
            setattr(node, setting, spec.props[setting])
    if spec.type == "ShaderNodeValue":
        node.label = spec.props["label"]
        node.outputs[0].default_value = spec.props["default"]
    elif spec.type == "ShaderNodeTexImage":
        node[SLOT_PROP] = node.label = spec.props["image"]
    elif spec.type == "ShaderNodeValToRGB":
        _set_ramp(node.color_ramp, spec.props["ramp"])
    return node


def _socket(sockets, key, bl_idname):
    """A socket by index (Math, Vector Math, Combine and Separate XYZ: their sockets
    share names), else by identifier (or by name for group sockets)."""
    if isinstance(key, int):
        return sockets[key]
    for socket in sockets:
        if socket.identifier == key or (bl_idname.startswith("NodeGroup") and socket.name == key):
            return socket
    raise KeyError(f"{bl_idname} has no socket {key!r}")


def _set_default(socket, value):
    if isinstance(value, tuple):
        current = socket.default_value
        socket.default_value = value[:len(current)] + (1.0,) * (len(current) - len(value))
    else:
        socket.default_value = value


def _set_ramp(color_ramp, ramp):
    """Make ``color_ramp`` the piecewise-linear ``ramp`` (positions, values), its value
    in the alpha (a float output, no colour conversion) and the RGB."""
    positions, values = ramp
    color_ramp.interpolation = "LINEAR"
    elements = color_ramp.elements
    while len(elements) > 2:
        elements.remove(elements[-1])
    elements[0].position, elements[-1].position = 0.0, 1.0
    for position in positions[1:-1]:
        elements.new(float(position))
    for element, level in zip(elements, values):
        element.color = (float(level),) * 4


# -- templates ---------------------------------------------------------------------------------

def template(key, make_specs, name, socket_types=None):
    """The session's template tree for ``key``, built from ``make_specs()`` the first
    time (and again if it was removed). Templates have no users: never rendered, never
    saved."""
    for tree in bpy.data.node_groups:
        if tree.get(KEY_PROP) == key and tree.users == 0 and tree.name.startswith(".EWA template"):
            return tree
    tree = build(make_specs(), f".EWA template {name}", key, socket_types)
    tree.use_fake_user = False
    return tree


def copy(template_tree, name, images=None, values=None):
    """A copy of a template for one texture: its image slots bound to ``images``
    ({slot: bpy image}) and its Value nodes set (``write_values``)."""
    tree = template_tree.copy()
    tree.name = name
    for node in tree.nodes:
        slot = node.get(SLOT_PROP)
        if slot is not None and images and slot in images:
            node.image = images[slot]
    write_values(tree, values or {})
    return tree


def write_values(tree, values):
    """Set a generated tree's Value nodes by label, touching only those that change (a
    write of an unchanged value still updates the tree and Cycles re-syncs it)."""
    if not values:
        return
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeValue" and node.label in values:
            wanted = values[node.label]
            if node.outputs[0].default_value != as_float32(wanted):
                node.outputs[0].default_value = wanted


# -- reading a tree back --------------------------------------------------------------------

def read(tree):
    """The netlist of a group tree as Cycles will compute it (every node, in topological
    order), for ``netlist.run_netlist``: what the built graph really is."""
    specs, edges = {}, {}
    for node in tree.nodes:
        props, inputs = _read_props(node), {}
        for index, socket in enumerate(node.inputs):
            key = index if node.bl_idname in _BY_INDEX else (
                socket.name if node.bl_idname == "NodeGroupOutput" else socket.identifier)
            if socket.is_linked:
                link = socket.links[0]
                source = link.from_node
                out_key = _output_key(source, link.from_socket)
                inputs[key] = netlist.Link(source.name, out_key)
                edges.setdefault(node.name, set()).add(source.name)
            elif hasattr(socket, "default_value") and socket.enabled:
                value = socket.default_value
                inputs[key] = tuple(value)[:3] if hasattr(value, "__len__") else float(value)
        specs[node.name] = netlist.NodeSpec(node.name, node.bl_idname, props, inputs)
    order, done = [], set()

    def visit(name):
        if name in done:
            return
        done.add(name)
        for before in sorted(edges.get(name, ())):
            visit(before)
        order.append(specs[name])

    for name in sorted(specs, key=lambda n: specs[n].type != "NodeGroupInput"):
        visit(name)
    return order


_BY_INDEX = ("ShaderNodeMath", "ShaderNodeVectorMath", "ShaderNodeCombineXYZ",
             "ShaderNodeSeparateXYZ")


def _output_key(node, socket):
    if node.bl_idname == "NodeGroupInput":
        return socket.name
    if node.bl_idname in _BY_INDEX or node.bl_idname == "ShaderNodeValue":
        return list(node.outputs).index(socket)
    return socket.identifier


def _read_props(node):
    props = {setting: getattr(node, setting) for setting in _SETTINGS.get(node.bl_idname, ())}
    if node.bl_idname == "ShaderNodeValue":
        props.update(label=node.label, default=node.outputs[0].default_value)
    elif node.bl_idname == "ShaderNodeTexImage":
        props["image"] = node.get(SLOT_PROP, node.image.name if node.image else "")
    elif node.bl_idname == "ShaderNodeValToRGB":
        elements = node.color_ramp.elements
        props["ramp"] = (tuple(e.position for e in elements), tuple(e.color[3] for e in elements))
    elif node.bl_idname in ("NodeGroupInput", "NodeGroupOutput"):
        in_out = "INPUT" if node.bl_idname == "NodeGroupInput" else "OUTPUT"
        props["sockets"] = tuple(
            (item.name, expr.FLOAT if item.socket_type == "NodeSocketFloat" else expr.VECTOR)
            for item in node.id_data.interface.items_tree
            if item.item_type == "SOCKET" and item.in_out == in_out)
    return props
