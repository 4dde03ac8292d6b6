# SPDX-License-Identifier: GPL-3.0-or-later
"""Q4: which nodes a compositor tree accepts on 4.2, 5.0 and 5.2, with their sockets
(name, identifier, type) and properties: every bpy.types Node subclass that
`tree.nodes.new` accepts in the version's compositor tree. Prints the nodes the texture pass
needs and which exist where; the full inventory goes to /tmp/tpf/q4_nodes/<version>.json.

    .venv/bin/python studies/texture_pass_facts/q4_node_inventory.py
"""

import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import common  # noqa: E402

SHOWN = ["CompositorNodeRLayers", "CompositorNodeComposite", "NodeGroupOutput", "CompositorNodeViewer",
         "CompositorNodeMixRGB", "ShaderNodeMix", "CompositorNodeMath", "ShaderNodeMath",
         "CompositorNodeSetAlpha", "CompositorNodeSeparateColor", "CompositorNodeCombineColor",
         "CompositorNodeSwitch", "CompositorNodeDenoise", "CompositorNodeValue", "ShaderNodeValue",
         "CompositorNodeRGB", "ShaderNodeClamp", "CompositorNodeOutputFile"]


def inventory(path):
    import bpy

    scene = bpy.context.scene
    if common.version() >= (5, 0):
        tree = bpy.data.node_groups.new("Compositor", "CompositorNodeTree")
        scene.compositing_node_group = tree
    else:
        scene.use_nodes = True
        tree = scene.node_tree
    base = {p.identifier for p in bpy.types.Node.bl_rna.properties}
    out = {}
    for name in dir(bpy.types):
        cls = getattr(bpy.types, name)
        if not (isinstance(cls, type) and issubclass(cls, bpy.types.Node)):
            continue
        try:
            node = tree.nodes.new(name)
        except RuntimeError:
            continue
        props = {}
        for p in node.bl_rna.properties:
            if p.identifier in base:
                continue
            props[p.identifier] = ([i.identifier for i in p.enum_items] + [f"={getattr(node, p.identifier)}"]
                                   if p.type == "ENUM" else p.type)
        out[name] = dict(label=node.bl_label,
                         inputs=[(s.name, s.identifier, s.bl_idname) for s in node.inputs],
                         outputs=[(s.name, s.identifier, s.bl_idname) for s in node.outputs],
                         props=props)
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    common.emit({})


def main():
    outdir = "/tmp/tpf/q4_nodes"
    os.makedirs(outdir, exist_ok=True)
    found = {}
    for ver in common.PYTHONS:
        path = os.path.join(outdir, f"{ver}.json")
        common.run(ver, __file__, path)
        with open(path) as f:
            found[ver] = json.load(f)
    for name in SHOWN:
        print(f"\n== {name}: " + ", ".join(f"{v} {'yes' if name in found[v] else 'no'}" for v in found))
        for ver, nodes in found.items():
            if name in nodes:
                n = nodes[name]
                print(f"  {ver}: in {[s[1] for s in n['inputs']]} out {[s[1] for s in n['outputs']]} props {n['props']}")


if __name__ == "__main__":
    if "--render" in sys.argv:
        inventory(sys.argv[sys.argv.index("--render") + 1])
    else:
        main()
