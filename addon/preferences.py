# SPDX-License-Identifier: GPL-3.0-or-later
"""Add-on preferences: where baked files go, the preset new scenes start from, whether
a render bakes what is missing by itself, and the preset libraries.

The library list is not kept here but in ``libraries.toml`` in Blender's user config
folder (``core.preset_library``), which the command line reads without Blender: the
preferences show and edit that file, so the menu and ``presets list`` see one list.
"""

import bpy

from . import preset_ui

#: The add-on's package: "ewa_texture_filter" from the command line,
#: "bl_ext.<repository>.ewa_texture_filter" when installed as an extension.
PACKAGE = __package__
#: The shipped preset a scene starts from (presets/production.toml).
DEFAULT_PRESET = "Production"


class EWA_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE

    cache_folder: bpy.props.StringProperty(
        name="Bake Folder", subtype="DIR_PATH", default="",
        description="Where mip atlases and weight maps are written. Empty: '//ewa_textures' "
                    "beside the .blend (portable), or a temporary folder for unsaved files")
    default_preset: bpy.props.StringProperty(
        name="Default Preset", default=DEFAULT_PRESET,
        description="Preset applied when a scene gets its first EWA node")
    auto_bake: bpy.props.BoolProperty(
        name="Bake Before Render", default=True,
        description="Before each render, bake what the scene's EWA nodes are missing "
                    "(unchanged textures are found in the cache)")

    def draw(self, context):
        layout = self.layout
        layout.prop(self, "cache_folder")
        layout.prop(self, "default_preset")
        layout.prop(self, "auto_bake")
        preset_ui.draw_libraries(layout)


class _Defaults:
    """The preferences' defaults, for a session that registered the add-on by hand
    (the command line), where Blender keeps no preferences for it."""
    cache_folder = ""
    default_preset = DEFAULT_PRESET
    auto_bake = True


def get(context=None):
    context = context or bpy.context
    addon = context.preferences.addons.get(PACKAGE)
    return addon.preferences if addon is not None and addon.preferences is not None else _Defaults


CLASSES = (EWA_AP_preferences,)
