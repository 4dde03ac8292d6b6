# SPDX-License-Identifier: GPL-3.0-or-later
"""Which textures of a material take the node path, and in what order they filter.

A data texture (roughness, a normal map) renders Blender's read, shading not being
linear in it; a texture that feeds a Bump height or a displacement too, because
Cycles evaluates that height three times to differentiate it and the footprint's own
Bump nodes lose their gradients inside the copies. The textures that filter are
chained through their Sequence inputs, so that Cycles' SVM compiler filters one
texture after another and a material with many textures stays inside its 255-float
stack (docs/math.md, "The SVM stack").
"""

from .. import nodes, usage


#: Inputs whose upstream Cycles copies (a Bump's height is evaluated three times, at the
#: shading point and a fraction of a pixel beside it, to differentiate it).
_COPIED_INPUTS = {("ShaderNodeBump", "Height"), ("ShaderNodeDisplacement", "Height"),
                  ("ShaderNodeVectorDisplacement", "Vector"),
                  ("ShaderNodeOutputMaterial", "Displacement")}


def _downstream(tree):
    """{node name: [(target node, target socket)]} of ``tree``'s links, read once
    (``socket.links`` scans every link of the tree each time it is asked)."""
    found = {}
    for link in tree.links:
        found.setdefault(link.from_node.name, []).append((link.to_node, link.to_socket))
    return found


def _feeds_copied_input(node, downstream):
    """Whether ``node``'s outputs reach an input of ``_COPIED_INPUTS`` in its tree (not
    through the add-on's own Sequence links). ``downstream``: the tree's ``_downstream``."""
    stack, seen = [node], set()
    while stack:
        current = stack.pop()
        if current.name in seen:
            continue
        seen.add(current.name)
        for target, socket in downstream.get(current.name, ()):
            if (target.bl_idname, socket.identifier) in _COPIED_INPUTS:
                return True
            if socket.name == nodes.SEQUENCE_INPUT and nodes.is_ewa_node(target):
                continue
            stack.append(target)
    return False


#: ``own_read_reason``'s answers: a data texture (the OSL script reads it the same way;
#: at one sample both paths read it jittered, ``JITTER_READ``), a data texture in a
#: height Cycles copies (never jittered: inside the copies the footprint has no
#: gradients), and a colour texture in such a height (the node path only).
DATA_READ = "data (shading is not linear in it): each sample reads it where it lands"
DATA_HEIGHT_READ = ("data in a Bump height or a displacement (shading is not linear in "
                    "it): each sample reads it where it lands")
DATA_READS = (DATA_READ, DATA_HEIGHT_READ)
JITTER_READ = ("Blender's read where a jittered sample lands: data (shading is not linear "
               "in it), 1 spp")
COPIED_READ = ("it feeds a Bump height or a displacement, which Cycles differentiates from "
               "three reads of it")


def own_read_reason(group, copied, usages):
    """Why ``group`` renders Blender's read on the node path at every sample count, or
    None. ``copied``: ``copied_groups``; ``usages``: ``usage.scene_usages``. Data: shading
    is not linear in it, so the average of the filtered value would not be the average of
    the shading; read where each sample lands, the samples average the shading itself
    (docs/addon.md, "What a texture feeds": the filtered roughness darkened a lit ground)."""
    found = usages.get(group.as_pointer())
    is_copied = group.as_pointer() in copied
    if found is not None and found.kind == usage.DATA:
        return DATA_HEIGHT_READ if is_copied else DATA_READ
    if is_copied:
        return COPIED_READ
    return None


def copied_groups(holders):
    """Pointers of the EWA group trees that some EWA node in ``holders`` (node trees)
    feeds into a copied input. Such a group renders Blender's read: inside a Bump's
    height the footprint's own Bump nodes lose their gradients (measured: the group then
    rendered exactly Blender's read at ten times its cost), and Cycles merges the
    identical footprints of the material's other textures with it, which lost theirs too."""
    found = set()
    for holder in holders:
        downstream = _downstream(holder)
        found |= {node.node_tree.as_pointer() for node in holder.nodes
                  if nodes.is_ewa_node(node) and _feeds_copied_input(node, downstream)}
    return found


def _upstream_count(node, memo):
    """How many nodes feed ``node`` other than through Sequence inputs (an upstream node
    always has fewer: a topological key of the graph without the sequence's own links,
    so linking in that order never makes a cycle)."""
    if node.name not in memo:
        seen, stack = set(), [node]
        while stack:
            current = stack.pop()
            for socket in current.inputs:
                if socket.name == nodes.SEQUENCE_INPUT and current.bl_idname == "ShaderNodeGroup":
                    continue
                for link in socket.links:
                    if link.from_node.name not in seen:
                        seen.add(link.from_node.name)
                        stack.append(link.from_node)
        memo[node.name] = len(seen)
    return memo[node.name]


def sequence_tree(tree, is_ewa_node):
    """Link each EWA group of ``tree`` (on the node path) to the previous one's Color
    through its Sequence input, in the graph's order: Cycles' SVM compiler then filters
    one texture after another and a material with many textures stays inside its
    255-float stack (docs/math.md, "The SVM stack"). Only links that differ are made, so
    a second call changes nothing. Returns the groups in sequence."""
    members = [n for n in tree.nodes if is_ewa_node(n) and nodes.SEQUENCE_INPUT in n.inputs]
    downstream = _downstream(tree)
    chain = [n for n in members if not _feeds_copied_input(n, downstream)]
    for node in members:
        if node not in chain:
            for link in list(node.inputs[nodes.SEQUENCE_INPUT].links):
                tree.links.remove(link)
    memo = {}
    chain.sort(key=lambda n: (_upstream_count(n, memo), n.name))
    if chain:
        for link in list(chain[0].inputs[nodes.SEQUENCE_INPUT].links):
            tree.links.remove(link)
    for previous, node in zip(chain, chain[1:]):
        socket = node.inputs[nodes.SEQUENCE_INPUT]
        source = previous.outputs["Color"]
        if not (len(socket.links) == 1 and socket.links[0].from_socket == source):
            tree.links.new(source, socket)
    return chain
