# SPDX-License-Identifier: GPL-3.0-or-later
"""What a render of the scene actually uses: materials, EWA nodes and their textures.

Only objects that render (not hidden for render, in a collection that is neither
excluded nor hidden for render in some rendered view layer) count, with their
collection instances; the world counts too. Everything else in the file — unused
materials, other scenes — is neither baked nor checked.
"""

from . import nodes

#: Object types that carry material slots.
SHADED_TYPES = {"MESH", "CURVE", "CURVES", "SURFACE", "META", "FONT", "VOLUME", "POINTCLOUD"}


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


def ewa_trees(scene):
    """The EWA group trees a render of ``scene`` uses, each once."""
    seen, groups, found = set(), set(), []
    for tree in shader_trees(scene):
        for node in ewa_nodes_in(tree, seen):
            if node.node_tree.as_pointer() not in groups:
                groups.add(node.node_tree.as_pointer())
                found.append(node.node_tree)
    return found
