# SPDX-License-Identifier: GPL-3.0-or-later
"""EWA Texture Filter: elliptical weighted-average texture filtering for Cycles.

``core`` is pure Python + NumPy and never imports bpy; the Blender glue around it
(operators, node group, panels) lives beside it and imports bpy only inside
Blender, from ``register()``. ``python -m ewa_texture_filter`` is the command line
(``cli``); ``api`` is the scripting interface.
"""


def _modules():
    """The Blender modules, in registration order; each has ``CLASSES`` and may have
    ``register()``/``unregister()`` for what is not a class (properties, menus, handlers).
    Imported here, not at the top, because they import bpy: the core and the command
    line import this package outside Blender."""
    from . import handlers, operators, panels, preferences, preset_ui, properties

    return [properties, preferences, preset_ui, operators, panels, handlers]


def register():
    from . import bundled

    bundled.expose()  # before anything imports OpenImageIO
    import bpy

    for module in _modules():
        for cls in getattr(module, "CLASSES", ()):
            bpy.utils.register_class(cls)
        if hasattr(module, "register"):
            module.register()


def unregister():
    import bpy

    for module in reversed(_modules()):
        if hasattr(module, "unregister"):
            module.unregister()
        for cls in reversed(getattr(module, "CLASSES", ())):
            bpy.utils.unregister_class(cls)
