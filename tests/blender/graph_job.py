# SPDX-License-Identifier: GPL-3.0-or-later
"""Node filter trees built in Blender and read back, in their own Blender process.

    python graph_job.py job.json

For each shape of the job (probes, wrap, alpha, straight, tiled) the add-on lowers the
node filter (``core.node_filter.graph``) and builds its tree as it does for a render
(``node_path.trees.build``); the tree is then read back node by node
(``node_path.trees.read``) and written to ``result.json`` as netlists, which the test
evaluates in NumPy against the expressions. Also the time each build took.
"""

import importlib
import json
import os
import sys
import time

import bpy


def main():
    with open(sys.argv[1], encoding="utf-8") as handle:
        job = json.load(handle)
    if os.environ.get("EWA_EXTENSION_ZIP"):  # the add-on as users install it (4.2, 5.2)
        bpy.ops.extensions.package_install_files(filepath=os.environ["EWA_EXTENSION_ZIP"],
                                                 repo="user_default", enable_on_install=True)
        package = "bl_ext.user_default.ewa_texture_filter"
    else:
        package = "ewa_texture_filter"
        importlib.import_module(package).register()
    kernels = importlib.import_module(f"{package}.core.kernels")
    netlist = importlib.import_module(f"{package}.core.netlist")
    node_filter = importlib.import_module(f"{package}.core.node_filter")
    trees = importlib.import_module(f"{package}.node_path.trees")
    graphs = importlib.import_module(f"{package}.node_path.graphs")
    kernel = kernels.blackman_harris(1.5)
    out = []
    for case in job["shapes"]:
        shape = node_filter.Shape(node_filter.probes(kernel, case["count"]), case["wrap"],
                                  case["recon"], alpha=case["alpha"], straight=case["straight"],
                                  tiled=case["tiled"])
        specs = netlist.lower(node_filter.graph(shape), node_filter.INPUTS)
        start = time.perf_counter()
        tree = trees.build(specs, "graph", "key", graphs.SOCKET_TYPES)
        seconds = time.perf_counter() - start
        start = time.perf_counter()
        copy = trees.copy(tree, "copy")
        copy_seconds = time.perf_counter() - start
        out.append({"case": case, "nodes": len(tree.nodes), "lowered": len(specs),
                    "seconds": seconds,
                    "copy_seconds": copy_seconds, "read": [_spec(s) for s in trees.read(copy)]})
    with open(os.path.join(job["out_dir"], "result.json"), "w", encoding="utf-8") as handle:
        json.dump(out, handle)


def _spec(spec):
    """A NodeSpec as JSON: inputs as [socket, value] pairs (sockets are ints or names)."""
    def value(source):
        if hasattr(source, "node"):
            return {"node": source.node, "key": source.key}
        return list(source) if isinstance(source, tuple) else source
    return {"name": spec.name, "type": spec.type, "props": spec.props,
            "inputs": [[socket, value(source)] for socket, source in spec.inputs.items()]}


if __name__ == "__main__":
    main()
