# SPDX-License-Identifier: GPL-3.0-or-later
"""Pure Python + NumPy core of the EWA Texture Filter: no bpy import anywhere below.

Modules: ``constants`` (numbers shared with the OSL shader), ``kernels``,
``weightmap``, ``footprint``, ``mip``, ``reference``, ``exr``.
"""
