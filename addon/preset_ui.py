# SPDX-License-Identifier: GPL-3.0-or-later
"""The preset menu and its apply / save / remove operators.

Blender's own preset system (``AddPresetBase``, ``.py`` presets) runs preset files as
Python, which a shared preset library must never do; these operators read and write
the TOML data files of ``core.presets`` instead. Their logic lives in plain functions
taking ``(scene, name, folder)`` so that it runs headless and in tests.
"""

import bpy

from . import properties
from .core import presets


def apply_named_preset(scene, name, folder):
    """Apply the shipped or user preset ``name``; PresetError leaves the scene unchanged."""
    return properties.apply_preset(scene, presets.find(name, folder))


def save_user_preset(scene, name, folder):
    """Save the scene's settings as the user preset ``name``; returns the file's path."""
    path = presets.save(properties.settings_dict(scene), name, folder)
    scene.ewa_texture_filter.preset = name
    return path


def remove_user_preset(scene, name, folder):
    """Delete the user preset ``name``; the scene forgets it was the last one applied."""
    presets.remove(name, folder)
    if scene.ewa_texture_filter.preset == name:
        scene.ewa_texture_filter.preset = ""


def menu_entries(folder):
    """(presets, faults): what the menu lists, and one line per file it refused."""
    faults = []
    found = presets.load_all(folder, errors=faults)
    return list(found.values()), faults


class _PresetOperator:
    """What the three operators share: a preset name, and running one of the functions
    above on it with the user folder, reporting a PresetError instead of raising it."""

    name: bpy.props.StringProperty(name="Name", description="Preset name")

    def run(self, context, action, done):
        try:
            action(context.scene, self.name, properties.user_presets_folder())
        except presets.PresetError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.report({"INFO"}, done.format(name=self.name))
        return {"FINISHED"}


class EWA_OT_preset_apply(_PresetOperator, bpy.types.Operator):
    """Set the scene's EWA filter settings from a preset"""

    bl_idname = "ewa_texture_filter.preset_apply"
    bl_label = "Apply EWA Preset"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def description(cls, context, properties_):
        try:
            return presets.find(properties_.name, properties.user_presets_folder()).description
        except presets.PresetError as error:
            return str(error)

    def execute(self, context):
        return self.run(context, apply_named_preset, "Applied preset {name!r}")


class EWA_OT_preset_add(_PresetOperator, bpy.types.Operator):
    """Save the scene's EWA filter settings as a user preset"""

    bl_idname = "ewa_texture_filter.preset_add"
    bl_label = "Save EWA Preset"
    bl_options = {"REGISTER"}

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        return self.run(context, save_user_preset, "Saved preset {name!r}")


class EWA_OT_preset_remove(_PresetOperator, bpy.types.Operator):
    """Delete a user preset (shipped presets stay)"""

    bl_idname = "ewa_texture_filter.preset_remove"
    bl_label = "Remove EWA Preset"
    bl_options = {"REGISTER"}

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        return self.run(context, remove_user_preset, "Removed preset {name!r}")


class EWA_MT_presets(bpy.types.Menu):
    """Shipped presets, then the user's; refused files are listed with their fault"""

    bl_label = "EWA Presets"

    def draw(self, context):
        layout = self.layout
        found, faults = menu_entries(properties.user_presets_folder())
        current = context.scene.ewa_texture_filter.preset
        for shipped in (True, False):
            group = [preset for preset in found if preset.shipped == shipped]
            if group and not shipped:
                layout.separator()
            for preset in group:
                layout.operator(EWA_OT_preset_apply.bl_idname, text=preset.name,
                                icon="CHECKMARK" if preset.name == current else "NONE"
                                ).name = preset.name
        if faults:
            layout.separator()
            for fault in faults:
                layout.label(text=fault, icon="ERROR")


def draw_preset_header(layout, context):
    """The preset row for a panel: the menu, save (+) and remove (-) the current one."""
    current = context.scene.ewa_texture_filter.preset
    try:
        user_preset = bool(current) and not presets.is_shipped(current)
    except presets.PresetError:
        user_preset = False
    row = layout.row(align=True)
    row.menu(EWA_MT_presets.__name__, text=current or EWA_MT_presets.bl_label)
    # saving over a user preset is offered; a shipped name would be refused
    row.operator(EWA_OT_preset_add.bl_idname, text="", icon="ADD").name = (
        current if user_preset else "")
    removable = row.row(align=True)
    removable.enabled = user_preset
    removable.operator(EWA_OT_preset_remove.bl_idname, text="", icon="REMOVE").name = current


CLASSES = (EWA_OT_preset_apply, EWA_OT_preset_add, EWA_OT_preset_remove, EWA_MT_presets)
