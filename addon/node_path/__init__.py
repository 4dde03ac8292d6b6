# SPDX-License-Identifier: GPL-3.0-or-later
"""The node path: the EWA filter built from Cycles' own shader nodes (no OSL), so it runs
wherever Cycles runs, CPU and every GPU backend. Its math is written once in core
(``core.node_filter``, ``core.jitter``, as ``core.expr`` expressions), from which come
both the node graphs and the NumPy mirror the renders are tested against.

Rooms:
- ``trees``: node trees made from netlists, templates copied per texture, trees read back;
- ``graphs``: a group's filter tree (its texture's copy) and the shared jitter tree;
- ``wiring``: which read reaches an EWA group's outputs, switched by relinking;
- ``binding``: the tree properties naming the baked atlas and level table;
- ``policy``: per render, which read each group renders and the values it writes;
- ``schedule``: which textures of a material filter, and in what order.
"""
