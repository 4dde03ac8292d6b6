# SPDX-License-Identifier: GPL-3.0-or-later
"""The package's import graph, read from its source with ``ast``, not from a running
import, so that the imports inside functions (the lazy ones: the command line's,
Blender's) count too.

A node is a module; ``from . import x`` is an edge to the submodule ``x`` when there
is one (else to the package), ``from .m import name`` an edge to ``m``, ``import
ewa_texture_filter.m`` an edge to ``m``. An import by a computed name
(``importlib.import_module``) would not be seen: the package has none.
"""

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SOURCE = os.path.join(ROOT, "addon")
PACKAGE = "ewa_texture_filter"


def package_modules(source=SOURCE, package=PACKAGE):
    """{dotted module name: file} for every module under ``source``."""
    modules = {}
    for folder, subfolders, files in os.walk(source):
        subfolders[:] = sorted(name for name in subfolders
                               if os.path.isfile(os.path.join(folder, name, "__init__.py")))
        parts = [package] + os.path.relpath(folder, source).split(os.sep)
        parts = [part for part in parts if part != "."]
        for name in sorted(files):
            if name.endswith(".py"):
                stem = name[:-len(".py")]
                modules[".".join(parts if stem == "__init__" else parts + [stem])] = (
                    os.path.join(folder, name))
    return modules


def _imported(module, is_package, node, modules):
    """The package's modules one import statement (anywhere in ``module``) names."""
    if isinstance(node, ast.Import):
        bases = [alias.name for alias in node.names]
        names = []
    else:
        if node.level:
            parts = module.split(".")
            anchor = parts if is_package else parts[:-1]
            anchor = anchor[:len(anchor) - (node.level - 1)]
            base = ".".join(anchor + ([node.module] if node.module else []))
        else:
            base = node.module or ""
        bases, names = [base], [alias.name for alias in node.names]
    found = set()
    for base in bases:
        while base and base not in modules:  # `import a.b.c` of an attribute: its module
            base = base.rpartition(".")[0]
        if not base:
            continue
        submodules = [f"{base}.{name}" for name in names if f"{base}.{name}" in modules]
        found.update(submodules)
        if len(submodules) < len(names) or not names:
            found.add(base)
    return found


def import_graph(modules):
    """{module: set of the package's modules it imports}, self-imports left out."""
    graph = {}
    for module, path in modules.items():
        with open(path, encoding="utf-8") as handle:
            tree = ast.parse(handle.read(), filename=path)
        is_package = os.path.basename(path) == "__init__.py"
        edges = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                edges |= _imported(module, is_package, node, modules)
        graph[module] = edges - {module}
    return graph


def find_cycle(graph):
    """One circle of imports as [a, b, ..., a], or None."""
    state = {}  # module -> "open" while on the path, "done" once all it reaches is clear
    path = []

    def visit(module):
        state[module] = "open"
        path.append(module)
        for target in sorted(graph.get(module, ())):
            if state.get(target) == "open":
                return path[path.index(target):] + [target]
            if target not in state:
                cycle = visit(target)
                if cycle:
                    return cycle
        path.pop()
        state[module] = "done"
        return None

    for module in sorted(graph):
        if module not in state:
            cycle = visit(module)
            if cycle:
                return cycle
    return None
