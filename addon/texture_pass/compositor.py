# SPDX-License-Identifier: GPL-3.0-or-later
"""The texture pass in the scene's compositor: the two layers' passes into the
combination (``core.texture_pass``'s expressions as Math nodes, one node group), the
denoiser where the render denoises, and the corrected image wherever the beauty's
Image went.

A scene without a compositor gets one for the render (Render Layers to the output);
one with the user's nodes keeps them: each link from the beauty's Render Layers Image
is moved to the corrected image, so whatever the user composites (glare, a colour
grade, a file output) takes the corrected render. ``remove`` takes the added nodes
out and moves the links back; the tree the render made is removed with its record
(``RECORD_PROP``).

Blender's versions differ here: 4.2 keeps the tree in ``scene.node_tree`` (behind
``scene.use_nodes``), writes through a Composite node and has compositor-only Math
nodes (``CompositorNodeMath``), names the light passes' sockets DiffCol/DiffDir/...,
and sets the Denoise node by properties; 5.0 keeps a node group in
``scene.compositing_node_group`` written through its Group Output, shares the shader
editor's Math node, names the sockets Diffuse Color/Direct/..., and sets the Denoise
node by menu sockets.
"""

import hashlib
import inspect
import json

import bpy

from ..core import netlist
from ..core import texture_pass as tp
from ..node_path import trees

#: Marks the nodes added to the user's compositor.
MARK = "ewa_texture_pass"
RECORD_PROP = "ewa_texture_pass_compositor"
GROUP_NAME = "EWA Texture Pass"
#: Cycles' pass names (as the combination's inputs name them) -> Render Layers sockets
#: on 4.2 and on 5.0+.
SOCKETS = {"Image": ("Image", "Image"), "DiffCol": ("DiffCol", "Diffuse Color"),
           "DiffDir": ("DiffDir", "Diffuse Direct"), "DiffInd": ("DiffInd", "Diffuse Indirect"),
           "Emit": ("Emit", "Emission")}


def _is_group_tree():
    """Whether this Blender keeps the compositor as a node group (5.0 on)."""
    return "compositing_node_group" in bpy.types.Scene.bl_rna.properties


def _math_type():
    return "ShaderNodeMath" if _is_group_tree() else "CompositorNodeMath"


def _socket_name(name):
    pair = SOCKETS.get(name)
    return name if pair is None else pair[1 if _is_group_tree() else 0]


def combination_group(denoised):
    """The node group of the combination (built once per session, as ``node_path``'s
    templates are; a second render reuses it)."""
    source = inspect.getsource(tp) + inspect.getsource(netlist)
    key = f"texture pass {int(denoised)} {hashlib.sha1(source.encode()).hexdigest()[:12]}"
    found = next((g for g in bpy.data.node_groups if g.get(trees.KEY_PROP) == key), None)
    if found is not None:
        return found
    specs = netlist.lower(tp.combination(denoised), tp.inputs(denoised))
    group = trees.build(specs, GROUP_NAME, key, tree_type="CompositorNodeTree",
                        node_types={"ShaderNodeMath": _math_type()})
    return group


def install(scene, beauty, pass_layer, denoise=None):
    """Put the combination in front of the scene's compositing; ``denoise``: the Cycles
    settings to denoise the corrected image with ({prefilter, quality, input_passes}),
    or None."""
    tree, made = _tree(scene)
    record = {"made": made, "use_compositing": scene.render.use_compositing, "moved": []}
    scene.render.use_compositing = True
    source = _beauty_node(tree, beauty)
    record["source"] = source.name if source is not None else None
    if source is None:
        source = _add(tree, "CompositorNodeRLayers", "beauty", (-900.0, 0.0))
        source.layer = beauty.name
    texture_pass = _add(tree, "CompositorNodeRLayers", "pass", (-900.0, -500.0))
    texture_pass.layer = pass_layer.name
    group = _add(tree, "CompositorNodeGroup", "combination", (-300.0, 0.0))
    group.node_tree = combination_group(denoise is not None)
    _feed(tree, source, texture_pass, group, denoise is not None)
    if denoise is None:
        result = _combined(tree, group, "Image", source.outputs["Alpha"], "image")
    else:
        result = _denoise(tree, source, group, denoise)
    targets = [link.to_socket for link in source.outputs["Image"].links
               if not link.to_node.get(MARK)]
    for target in targets:
        record["moved"].append([target.node.name, target.identifier])
        tree.links.new(result, target)
    if not targets:
        tree.links.new(result, _output(tree))
    scene[RECORD_PROP] = json.dumps(record)


def _channel(c):
    return {"R": "Red", "G": "Green", "B": "Blue"}[c]


def _feed(tree, source, texture_pass, group, denoised):
    """Each colour the combination reads, split into channels, to the group's inputs."""
    wanted = {}
    for name, _ in tp.inputs(denoised):
        layer, pass_name, channel = tp._parse(name)
        wanted.setdefault((layer, pass_name), []).append((channel, name))
    for index, ((layer, pass_name), channels) in enumerate(sorted(wanted.items())):
        node = source if layer == "beauty" else texture_pass
        split = _add(tree, "CompositorNodeSeparateColor", f"split {layer} {pass_name}",
                     (-600.0, -60.0 * index))
        tree.links.new(node.outputs[_socket_name(pass_name)], split.inputs[0])
        for channel, name in channels:
            tree.links.new(split.outputs[_channel(channel)], group.inputs[name])


def _combined(tree, group, prefix, alpha, role, height=0.0):
    """The group's ``prefix`` R, G, B outputs as one colour (with ``alpha``, if any)."""
    node = _add(tree, "CompositorNodeCombineColor", role, (-100.0, height))
    for c in tp.CHANNELS:
        tree.links.new(group.outputs[f"{prefix} {c}"], node.inputs[_channel(c)])
    if alpha is not None:
        tree.links.new(alpha, node.inputs["Alpha"])
    return node.outputs[0]


def _denoiser(tree, role, image, albedo, normal, denoise, height):
    """A Denoise node of ``image`` with Cycles' settings (``denoise``) and the guides it
    asks for; returns its output split into channels."""
    node = _add(tree, "CompositorNodeDenoise", role, (100.0, height))
    tree.links.new(image, node.inputs["Image"])
    if denoise["input_passes"] != "RGB":
        tree.links.new(albedo, node.inputs["Albedo"])
    if denoise["input_passes"] == "RGB_ALBEDO_NORMAL":
        tree.links.new(normal, node.inputs["Normal"])
    prefilter, quality = denoise["prefilter"], denoise["quality"]
    if hasattr(node, "prefilter"):  # 4.2: properties
        node.use_hdr, node.prefilter = True, prefilter
    else:  # 5.0 on: menu sockets, by their labels
        node.inputs["HDR"].default_value = True
        node.inputs["Prefilter"].default_value = prefilter.title()
        if quality:
            node.inputs["Quality"].default_value = quality.title()
    split = _add(tree, "CompositorNodeSeparateColor", f"{role} split", (300.0, height))
    tree.links.new(node.outputs["Image"], split.inputs[0])
    return split


def _math(tree, operation, role, a, b, c=None):
    node = _add(tree, _math_type(), role, (450.0, 0.0))
    node.operation = operation
    for socket, value in zip(node.inputs, (a, b, c)):
        if value is not None:
            tree.links.new(value, socket)
    return node.outputs[0]


def _denoise(tree, source, group, denoise):
    """The corrected image through the compositor's denoiser as Cycles' settings say (its
    albedo guide corrected with the colour, its normal the beauty's), the exact emission
    added after it, channel by channel; where the combination corrects nothing (neither
    the colour nor a converted emission), Blender's own image denoised (a second denoiser
    of the render's image and guides)."""
    normal = source.outputs["Denoising Normal"]
    ours = _denoiser(tree, "denoise", _combined(tree, group, "Noisy", source.outputs["Alpha"],
                                                "noisy"),
                     _combined(tree, group, "Albedo", None, "albedo", -200.0), normal, denoise,
                     0.0)
    blenders = _denoiser(tree, "denoise beauty", source.outputs["Image"],
                         source.outputs[_socket_name("Denoising Albedo")], normal, denoise,
                         -400.0)
    corrected = group.outputs[tp.CORRECTED]
    image = _add(tree, "CompositorNodeCombineColor", "image", (650.0, 0.0))
    for c in tp.CHANNELS:
        channel = _channel(c)
        with_emission = _math(tree, "ADD", f"add emission {c}", ours.outputs[channel],
                              group.outputs[f"Emission {c}"])
        change = _math(tree, "SUBTRACT", f"change {c}", with_emission, blenders.outputs[channel])
        tree.links.new(_math(tree, "MULTIPLY_ADD", f"where corrected {c}", change, corrected,
                             blenders.outputs[channel]), image.inputs[channel])
    tree.links.new(ours.outputs["Alpha"], image.inputs["Alpha"])
    return image.outputs[0]


def _tree(scene):
    """The scene's compositor tree, made for the render if it has none; (tree, what was
    made: "" nothing, "group" a node group, "nodes" 4.2's use_nodes)."""
    if _is_group_tree():
        tree = scene.compositing_node_group
        if tree is not None:
            return tree, ""
        tree = bpy.data.node_groups.new(GROUP_NAME + " Compositor", "CompositorNodeTree")
        tree.interface.new_socket("Image", in_out="OUTPUT", socket_type="NodeSocketColor")
        scene.compositing_node_group = tree
        return tree, "group"
    made = "" if scene.use_nodes else "nodes"
    scene.use_nodes = True
    return scene.node_tree, made


def _output(tree):
    """Where the composited image is written: 5.0's Group Output, 4.2's Composite."""
    if _is_group_tree():
        node = next((n for n in tree.nodes if n.bl_idname == "NodeGroupOutput"), None)
        if node is None:
            node = _add(tree, "NodeGroupOutput", "output", (400.0, 0.0))
        return node.inputs[0]
    node = next((n for n in tree.nodes if n.bl_idname == "CompositorNodeComposite"), None)
    if node is None:
        node = _add(tree, "CompositorNodeComposite", "output", (400.0, 0.0))
    return node.inputs["Image"]


def _beauty_node(tree, beauty):
    """The user's Render Layers node of ``beauty`` in this scene, if any."""
    for node in tree.nodes:
        if node.bl_idname == "CompositorNodeRLayers" and not node.get(MARK) and \
                not node.mute and node.layer == beauty.name and node.scene in (None, beauty.id_data):
            return node
    return None


def _add(tree, bl_idname, role, location):
    node = tree.nodes.new(bl_idname)
    node[MARK] = role
    node.name = node.label = f"EWA Pass {role}"
    node.location = location
    return node


def remove(scene):
    """Take the combination out of the compositor, the user's links back on the beauty's
    Image; a tree made for the render goes (a no-op when ``install`` did not run)."""
    text = scene.get(RECORD_PROP)
    if text is None:
        return
    del scene[RECORD_PROP]
    record = json.loads(text)
    tree = scene.compositing_node_group if _is_group_tree() else scene.node_tree
    scene.render.use_compositing = record["use_compositing"]
    if tree is None:
        return
    if record["made"] == "group":
        scene.compositing_node_group = None
        bpy.data.node_groups.remove(tree)
        return
    source = tree.nodes.get(record["source"]) if record["source"] else None
    for added in [n for n in tree.nodes if n.get(MARK)]:
        tree.nodes.remove(added)
    if source is not None:
        for node_name, identifier in record["moved"]:
            node = tree.nodes.get(node_name)
            target = next((s for s in node.inputs if s.identifier == identifier), None) \
                if node is not None else None
            if target is not None:
                tree.links.new(source.outputs["Image"], target)
    if record["made"] == "nodes":
        scene.use_nodes = False
