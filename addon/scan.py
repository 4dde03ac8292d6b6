# SPDX-License-Identifier: GPL-3.0-or-later
"""What a render of the scene actually uses: materials, EWA nodes and their textures.

Only objects that render (not hidden for render, in a collection that is neither
excluded nor hidden for render in some rendered view layer) count, with their
collection instances; the world counts too. Everything else in the file — unused
materials, other scenes — is neither baked nor checked.
"""

import numpy as np

from . import nodes
from .core import udim

#: Object types that carry material slots.
SHADED_TYPES = {"MESH", "CURVE", "CURVES", "SURFACE", "META", "FONT", "VOLUME", "POINTCLOUD"}
#: Modifiers that deform, smooth, split or drop faces but keep each face's UVs within
#: the UV box of the face it came from: the tiles a mesh's own faces reach are the ones
#: the render reads. Any other (UV Project, UV Warp, Array and Mirror UV offsets,
#: geometry nodes, Boolean, data transfer, caches ...) may put UVs elsewhere.
UV_KEEPING_MODIFIERS = frozenset({
    "ARMATURE", "BEVEL", "BUILD", "CAST", "CLOTH", "COLLISION", "CORRECTIVE_SMOOTH", "CURVE",
    "DECIMATE", "DISPLACE", "EDGE_SPLIT", "HOOK", "LAPLACIANDEFORM", "LAPLACIANSMOOTH",
    "LATTICE", "MASK", "MESH_DEFORM", "MULTIRES", "NORMAL_EDIT", "SHRINKWRAP", "SIMPLE_DEFORM",
    "SMOOTH", "SOFT_BODY", "SOLIDIFY", "SUBSURF", "SURFACE_DEFORM", "TRIANGULATE",
    "VERTEX_WEIGHT_EDIT", "VERTEX_WEIGHT_MIX", "VERTEX_WEIGHT_PROXIMITY", "WARP", "WAVE",
    "WEIGHTED_NORMAL", "WELD"})


def _rendered_collections(layer_collection, out):
    if layer_collection.exclude or layer_collection.collection.hide_render:
        return
    out.add(layer_collection.collection.as_pointer())
    for child in layer_collection.children:
        _rendered_collections(child, out)


def rendered_objects(scene):
    """Objects that a render of ``scene`` shows, instanced collections included."""
    collections = set()
    for layer in scene.view_layers:
        if layer.use:
            _rendered_collections(layer.layer_collection, collections)
    seen, found = set(), []

    def visit(obj, via_instance):
        if obj.as_pointer() in seen or obj.hide_render:
            return
        if not via_instance and not any(c.as_pointer() in collections for c in obj.users_collection):
            return
        seen.add(obj.as_pointer())
        found.append(obj)
        if obj.instance_type == "COLLECTION" and obj.instance_collection is not None:
            for child in obj.instance_collection.all_objects:
                visit(child, True)

    for obj in scene.objects:
        visit(obj, False)
    return found


def rendered_materials(scene):
    """Materials on rendered objects (object and data slots), each once, in order."""
    materials, seen = [], set()
    for obj in rendered_objects(scene):
        if obj.type not in SHADED_TYPES:
            continue
        for slot in obj.material_slots:
            material = slot.material
            if material is not None and material.as_pointer() not in seen:
                seen.add(material.as_pointer())
                materials.append(material)
    return materials


def ewa_nodes_in(tree, seen=None):
    """EWA group nodes inside ``tree`` and the user groups it contains, each tree once."""
    seen = set() if seen is None else seen
    if tree is None or tree.as_pointer() in seen:
        return []
    seen.add(tree.as_pointer())
    found = []
    for node in tree.nodes:
        if node.bl_idname != "ShaderNodeGroup" or node.mute:
            continue
        if nodes.is_ewa_node(node):
            found.append(node)
        else:
            found.extend(ewa_nodes_in(node.node_tree, seen))
    return found


def shader_trees(scene):
    """Node trees of the rendered materials and of the world."""
    trees = [m.node_tree for m in rendered_materials(scene) if m.node_tree is not None]
    if scene.world is not None and scene.world.node_tree is not None:
        trees.append(scene.world.node_tree)
    return trees


def trees_holding_ewa_nodes(scene):
    """The rendered shader trees (and user groups inside them) that hold EWA group nodes
    themselves, each once."""
    found, seen = [], set()

    def visit(tree):
        if tree is None or tree.as_pointer() in seen:
            return
        seen.add(tree.as_pointer())
        holds = False
        for node in tree.nodes:
            if node.bl_idname != "ShaderNodeGroup" or node.mute:
                continue
            if nodes.is_ewa_node(node):
                holds = True
            else:
                visit(node.node_tree)
        if holds:
            found.append(tree)

    for tree in shader_trees(scene):
        visit(tree)
    return found


def ewa_trees(scene):
    """The EWA group trees a render of ``scene`` uses, each once."""
    seen, groups, found = set(), set(), []
    for tree in shader_trees(scene):
        for node in ewa_nodes_in(tree, seen):
            if node.node_tree.as_pointer() not in groups:
                groups.add(node.node_tree.as_pointer())
                found.append(node.node_tree)
    return found


def vector_source(node):
    """The UV map an EWA node reads ("" for the active render map), or None when its
    Vector is something else (a Mapping node, a group input, another coordinate)."""
    links = node.inputs["Vector"].links
    if not links:
        return ""  # an unlinked Image Texture reads the active UV map
    link = links[0]
    while link.from_node.bl_idname == "NodeReroute":
        if not link.from_node.inputs[0].links:
            return ""
        link = link.from_node.inputs[0].links[0]
    source = link.from_node
    if source.bl_idname == "ShaderNodeUVMap" and not source.from_instancer:
        return source.uv_map
    if (source.bl_idname == "ShaderNodeTexCoord" and link.from_socket.identifier == "UV"
            and not source.from_instancer):
        return ""
    return None


def _face_tiles(obj, slot, uv_map):
    """The tiles the faces of ``obj``'s mesh in material slot ``slot`` reach through
    ``uv_map``, or None when the render may read others (modifiers, no such UV map)."""
    if obj.type != "MESH" or any(m.show_render and m.type not in UV_KEEPING_MODIFIERS
                                 for m in obj.modifiers):
        return None
    mesh = obj.data
    layer = (mesh.uv_layers.get(uv_map) if uv_map
             else next((layer for layer in mesh.uv_layers if layer.active_render), None))
    if layer is None or not mesh.polygons:
        return None if layer is None else set()
    uv = np.empty(2 * len(mesh.loops), dtype=np.float32)
    layer.data.foreach_get("uv", uv)
    starts = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("loop_start", starts)
    slots = np.empty(len(mesh.polygons), dtype=np.int64)
    mesh.polygons.foreach_get("material_index", slots)
    order = np.argsort(starts, kind="stable")  # reduceat needs ascending face starts
    uv = uv.reshape(-1, 2).astype(np.float64)
    lo, hi = np.minimum.reduceat(uv, starts[order]), np.maximum.reduceat(uv, starts[order])
    # a face whose index is beyond the slots takes the last one
    mine = np.minimum(slots[order], len(obj.material_slots) - 1) == slot
    return udim.reached(lo[mine], hi[mine])


def tile_reach(scene):
    """The UDIM tiles a render of ``scene`` reads through each EWA group tree, by the
    tree's pointer: every tile the UV boxes of the faces using it touch
    (``core.udim.reached``), or None where that cannot be known (the node's vector is
    not a plain UV map, the material is on a world, a non-mesh object or a mesh whose
    modifiers may move UVs)."""
    reach = {}

    def add(node, tiles):
        key = node.node_tree.as_pointer()
        if key not in reach or reach[key] is not None:
            reach[key] = None if tiles is None else (reach.get(key) or set()) | tiles

    for obj in rendered_objects(scene):
        if obj.type not in SHADED_TYPES:
            continue
        for slot, material_slot in enumerate(obj.material_slots):
            material = material_slot.material
            if material is None or material.node_tree is None:
                continue
            for node in ewa_nodes_in(material.node_tree):
                uv_map = vector_source(node)
                add(node, None if uv_map is None else _face_tiles(obj, slot, uv_map))
    if scene.world is not None and scene.world.node_tree is not None:
        for node in ewa_nodes_in(scene.world.node_tree):
            add(node, None)
    return reach
