# SPDX-License-Identifier: GPL-3.0-or-later
"""The package's modules import each other one way only: no circle (``import_graph``
reads the imports, those inside functions included)."""

from import_graph import PACKAGE, find_cycle, import_graph, package_modules


def test_the_reader_sees_lazy_relative_and_absolute_imports(tmp_path):
    """The reader itself: a circle made only of imports inside functions, one of them
    absolute and one through ``from . import``, is found."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "__init__.py").write_text("")
    (tmp_path / "a.py").write_text("def f():\n    from .sub import b\n")
    (tmp_path / "sub" / "__init__.py").write_text("")
    (tmp_path / "sub" / "b.py").write_text("def g():\n    import pkg.sub.c\n")
    (tmp_path / "sub" / "c.py").write_text("from .. import a\nfrom ..a import f\n")
    graph = import_graph(package_modules(str(tmp_path), "pkg"))
    assert graph["pkg.a"] == {"pkg.sub.b"} and graph["pkg.sub.b"] == {"pkg.sub.c"}
    assert graph["pkg.sub.c"] == {"pkg.a"}
    assert find_cycle(graph) == ["pkg.a", "pkg.sub.b", "pkg.sub.c", "pkg.a"]


def test_the_package_imports_without_a_circle():
    graph = import_graph(package_modules())
    assert len(graph) > 30 and graph[f"{PACKAGE}.core.weightmap"], "the reader found no modules"
    cycle = find_cycle(graph)
    assert cycle is None, "import circle: " + " -> ".join(cycle)


#: The most lines a module of the package may have: a room a newcomer can hold in mind.
MAX_MODULE_LINES = 600


def test_no_module_is_longer_than_a_room():
    modules = package_modules()
    assert len(modules) > 30, "the reader found no modules"
    long = {}
    for name, path in modules.items():
        with open(path, encoding="utf-8") as source:
            lines = sum(1 for _ in source)
        if lines > MAX_MODULE_LINES:
            long[name] = lines
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"
