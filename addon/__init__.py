# SPDX-License-Identifier: GPL-3.0-or-later
"""EWA Texture Filter: elliptical weighted-average texture filtering for Cycles.

``core`` is pure Python + NumPy and never imports bpy; the Blender glue around it
(operators, node group, panels) lives beside it and imports bpy only inside
Blender. ``python -m ewa_texture_filter`` is the command line (``cli``).
"""
