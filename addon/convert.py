# SPDX-License-Identifier: GPL-3.0-or-later
"""Convert Image Texture nodes to EWA nodes and back, keeping the graph intact.

Converting keeps the original Image Texture node in the tree, collapsed, muted and
unlinked (Cycles drops unlinked nodes), and moves its links to the EWA node. Reverting
moves them back and restores the node's state, so convert-then-revert gives back the
same nodes, links and settings without having to copy every property of the node.
"""

import json

import bpy

from . import nodes
from .texture_pass import materials as pass_materials

#: ID properties on the EWA group node that record what the conversion changed.
ORIGINAL = "ewa_original"
ORIGINAL_STATE = "ewa_original_state"
ADDED_UV = "ewa_added_uv"
#: Image sources the filter can bake (a UDIM image bakes the tiles the UVs reach, a
#: generated one its pixels in memory, a sequence the frame rendered; a movie is not
#: read frame by frame).
BAKEABLE_SOURCES = ("FILE", "GENERATED", "TILED", "SEQUENCE")


def _state(node):
    return {"location": list(node.location), "hide": node.hide, "mute": node.mute}


def _restore(node, state):
    node.location = state["location"]
    node.hide = state["hide"]
    node.mute = state["mute"]


def why_not_convertible(node):
    """None when ``node`` can become an EWA node, else the reason (for the report)."""
    if node.bl_idname != "ShaderNodeTexImage":
        return "not an Image Texture node"
    if node.image is None:
        return "no image"
    if node.projection != "FLAT":
        return f"{node.projection.lower()} projection (EWA filters flat UV mapping only)"
    if node.image.source not in BAKEABLE_SOURCES:
        return f"image source {node.image.source.lower()} is not a single image"
    return None


def straight_alpha_wanted(node):
    """Cycles' Image Texture node unassociates colour when its Alpha output is used,
    unless the image is data or channel-packed: the EWA node does the same."""
    image = node.image
    return (node.outputs["Alpha"].is_linked
            and image.alpha_mode not in ("CHANNEL_PACKED", "NONE")
            and not image.colorspace_settings.is_data)


def convert_node(tree, image_node):
    """Replace ``image_node`` by an EWA node in ``tree``; returns the EWA node."""
    group = nodes.new_group()
    nodes.bind(group, image_node.image, image_node.extension, straight_alpha_wanted(image_node),
               image_node.interpolation, image_node.outputs["Alpha"].is_linked)
    nodes.set_frames(group, image_node.image_user)
    ewa = tree.nodes.new("ShaderNodeGroup")
    ewa.node_tree = group
    ewa.parent = image_node.parent
    ewa.location = image_node.location
    ewa.width = max(image_node.width, 240)
    ewa.label = f"EWA {image_node.image.name}"
    ewa[ORIGINAL] = image_node.name
    ewa[ORIGINAL_STATE] = json.dumps(_state(image_node))
    ewa[ADDED_UV] = ""
    for name in ("Color", "Alpha"):
        for link in list(image_node.outputs[name].links):  # a new link to an input replaces the old
            tree.links.new(ewa.outputs[name], link.to_socket)
    vector_links = list(image_node.inputs["Vector"].links)
    if vector_links:
        tree.links.new(vector_links[0].from_socket, ewa.inputs["Vector"])
        tree.links.remove(vector_links[0])
    else:  # an unlinked Image Texture reads the active UV map: so does the EWA node
        uv = tree.nodes.new("ShaderNodeUVMap")
        uv.parent = image_node.parent
        uv.location = (image_node.location[0] - 200, image_node.location[1] - 40)
        uv.hide = True
        tree.links.new(uv.outputs["UV"], ewa.inputs["Vector"])
        ewa[ADDED_UV] = uv.name
    image_node.hide = True
    image_node.mute = True
    image_node.location = (image_node.location[0], image_node.location[1] - 60)
    return ewa


def revert_node(tree, ewa):
    """Put back what ``convert_node`` replaced (or a plain Image Texture node for an EWA
    node added from the menu); returns the Image Texture node."""
    group = ewa.node_tree
    original = tree.nodes.get(ewa.get(ORIGINAL, ""))
    if original is not None and original.bl_idname == "ShaderNodeTexImage":
        _restore(original, json.loads(ewa[ORIGINAL_STATE]))
    else:
        original = tree.nodes.new("ShaderNodeTexImage")
        original.parent = ewa.parent
        original.location = ewa.location
        original.image = nodes.bound_image(group)
        original.extension = nodes.bound_extension(group)
        original.interpolation = nodes.bound_interpolation(group)
    for name in ("Color", "Alpha"):
        for link in list(ewa.outputs[name].links):
            tree.links.new(original.outputs[name], link.to_socket)
    added_uv = tree.nodes.get(ewa.get(ADDED_UV, "")) if ewa.get(ADDED_UV) else None
    for link in list(ewa.inputs["Vector"].links):
        if added_uv is None or link.from_node != added_uv:
            tree.links.new(link.from_socket, original.inputs["Vector"])
    tree.nodes.remove(ewa)
    if added_uv is not None and not any(link.is_valid for out in added_uv.outputs for link in out.links):
        tree.nodes.remove(added_uv)
    if group is not None and group.users == 0:
        bpy.data.node_groups.remove(group)
    return original


def _trees(tree, seen):
    """``tree`` and the user node groups inside it (not ours), each once."""
    if tree is None or tree.as_pointer() in seen or nodes.is_ewa_tree(tree):
        return
    seen.add(tree.as_pointer())
    yield tree
    for node in tree.nodes:
        if node.bl_idname == "ShaderNodeGroup":
            yield from _trees(node.node_tree, seen)


def convert_tree(tree, only_selected=False, report=None):
    """Convert every convertible Image Texture node in ``tree`` and the groups it uses.

    Returns the EWA nodes made; nodes that cannot be converted are reported (via
    ``report(message)``) and left as they are.
    """
    made = []
    for sub in _trees(tree, set()):
        for node in list(sub.nodes):
            if node.bl_idname != "ShaderNodeTexImage" or node.mute:
                continue
            if only_selected and (sub != tree or not node.select):
                continue
            reason = why_not_convertible(node)
            if reason is not None:
                if report:
                    where = node.name if sub == tree else f"{sub.name}/{node.name}"
                    report(f"skipped {where}: {reason}")
                continue
            made.append(convert_node(sub, node))
    return made


def revert_tree(tree, only_selected=False):
    """Revert every EWA node in ``tree`` and the groups it uses; returns how many. With
    the last one, the texture pass's nodes leave the tree too."""
    count = 0
    for sub in list(_trees(tree, set())):
        for node in list(sub.nodes):
            if nodes.is_ewa_node(node) and not (only_selected and (sub != tree or not node.select)):
                revert_node(sub, node)
                count += 1
    if not any(nodes.is_ewa_node(node) for sub in _trees(tree, set()) for node in sub.nodes):
        pass_materials.remove(tree)
    return count
