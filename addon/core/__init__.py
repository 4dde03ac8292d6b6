# SPDX-License-Identifier: GPL-3.0-or-later
"""Pure Python + NumPy core of the EWA Texture Filter: no bpy import anywhere below.

Modules: ``constants`` (numbers shared with the OSL shader, which ``osl_header``
writes out for it), ``kernels``, ``weightmap``, ``footprint``, ``reconstruction`` (the
Image Texture node's interpolations), ``source_image`` (source images read as
textures), ``box_pyramid`` and ``osl_atlas`` (the OSL path's mip levels and their
file), ``node_filter`` (the node path's filter), ``gaussian_pyramid`` and
``node_atlas`` (its levels and their files), ``atlas`` (what both paths' atlases
share), ``exr``, ``wrap``, ``reference`` and ``exact`` (the filter the shader mirrors
and its ground truth: test oracles, which the extension zip leaves out), ``synthetic``
(analytic test scenes), ``shader`` (the OSL source as Cycles compiles it), ``udim``
(UDIM tiles and their table), ``frames`` (which file of an image sequence a frame
shows), ``metrics`` (NMSE, the error every comparison reports).

``source_image`` imports OpenImageIO (so ``osl_atlas``, ``node_atlas`` and ``cache``
do): inside Blender 5.x call ``bpy.utils.expose_bundled_modules()`` first, so that
Blender's own build is the one imported (a pip build imported first breaks Script-node
sockets; ../shared/NOTES.md). The tests never import bpy in the process that imports
the core: Blender runs in subprocesses (tests/blender/).
"""
