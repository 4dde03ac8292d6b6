# SPDX-License-Identifier: GPL-3.0-or-later
"""The preset menu, its operators (apply, save, remove, import, export, refresh) and the
preferences' library list.

Blender's own preset system (``AddPresetBase``, ``.py`` presets) runs preset files as
Python, which a shared preset library must never do; these operators read and write
the TOML data files of ``core.preset_files`` instead. Their logic lives in plain functions
taking the scene and plain values, so that it runs headless and in tests.

A menu is drawn often and a library may sit on a share that is down, so the menu draws
from a cached scan (``catalogue``): rescanned when the sources change, after this
add-on writes a preset, on Refresh, and at most every ``CACHE_SECONDS`` by itself. A
scan waits ``MENU_TIME_LIMIT_S`` for a silent folder once; while that read is pending,
later scans skip the folder at once. Each fault is printed once per session.
"""

import os
import sys
import time
from dataclasses import replace

import bpy
from bpy_extras.io_utils import ExportHelper, ImportHelper

from . import properties
from .core import preset_discovery, preset_files, preset_library, preset_schema

CACHE_SECONDS = 30.0
MENU_TIME_LIMIT_S = 0.2

_cache = {"sources": None, "catalogue": None, "made": 0.0}
_reported = set()


def catalogue(refresh=False):
    """The presets of this Blender's sources (``properties.preset_sources``), scanned
    when needed (see the module's text); its faults include a bad library list."""
    sources, faults = properties.preset_sources()
    stale = time.monotonic() - _cache["made"] > CACHE_SECONDS
    if refresh or stale or _cache["sources"] != sources:
        scanned = preset_discovery.scan(sources, MENU_TIME_LIMIT_S)
        scanned = replace(scanned, faults=tuple(faults) + scanned.faults)
        _cache.update(sources=sources, catalogue=scanned, made=time.monotonic())
        report_once(scanned.faults)
    return _cache["catalogue"]


def forget_scan():
    """The next ``catalogue`` rescans (after a preset or the library list was written)."""
    _cache["made"] = float("-inf")


def report_once(faults):
    """Print each fault the first time it is met, on the console."""
    for fault in faults:
        if fault not in _reported:
            _reported.add(fault)
            print(f"EWA Texture Filter: warning: {fault}", file=sys.stderr)


# -- what the operators do ------------------------------------------------------------------

def apply_named_preset(scene, name):
    """Apply the preset ``name`` resolves to; PresetError leaves the scene unchanged."""
    return properties.apply_preset(scene, properties.find_preset(name))


def save_user_preset(scene, name):
    """Save the scene's settings as the user preset ``name``; returns the file's path."""
    path = preset_library.save(properties.settings_dict(scene), name,
                               properties.user_presets_folder())
    forget_scan()
    scene.ewa_texture_filter.preset = name
    scene.ewa_texture_filter[properties.PRESET_SOURCE] = preset_discovery.USER
    return path


def remove_user_preset(scene, name):
    """Delete the user preset ``name``; the scene forgets it was the last one applied."""
    preset_library.remove(name, properties.user_presets_folder())
    forget_scan()
    group = scene.ewa_texture_filter
    users = (None, "", preset_discovery.USER)  # a scene from before sources were recorded
    if group.preset == name and properties.applied_source(scene) in users:
        group.preset = ""
        group[properties.PRESET_SOURCE] = ""


def import_preset_file(path, destination, replace_existing=False):
    """Import the preset file ``path`` into the source labelled ``destination`` (User or
    a library); returns the written path."""
    sources, _faults = properties.preset_sources()
    target = next((source for source in sources if source.label == destination), None)
    if target is None:
        raise preset_schema.PresetError(f"no preset folder named {destination!r}")
    written = preset_library.import_preset(path, target, replace=replace_existing)
    forget_scan()
    return written


def export_scene_settings(scene, path, name, description=""):
    """Write the scene's settings to the preset file ``path``; returns it."""
    return preset_library.export_preset(properties.settings_dict(scene), path, name, description)


def add_library(name, folder, read_only=False):
    preset_library.add_library(preset_library.libraries_file(properties.config_folder()),
                               name, folder, read_only)
    forget_scan()


def remove_library(name):
    preset_library.remove_library(preset_library.libraries_file(properties.config_folder()),
                                  name)
    forget_scan()


def import_destinations():
    """Labels of the sources a preset may be imported into: User and writable libraries."""
    sources, _faults = properties.preset_sources()
    return [source.label for source in sources if source.kind != "shipped"
            and preset_library.writable(source) is None]


# -- operators ------------------------------------------------------------------------------

class _Reporting:
    """Run one of the functions above, reporting a PresetError instead of raising it."""

    def run(self, action, done):
        try:
            result = action()
        except preset_schema.PresetError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        self.report({"INFO"}, done.format(name=getattr(self, "name", ""), result=result))
        return {"FINISHED"}


class _PresetFile(_Reporting):
    """A file browser that shows preset files."""

    filename_ext = preset_files.SUFFIX
    filter_glob: bpy.props.StringProperty(default="*" + preset_files.SUFFIX, options={"HIDDEN"})


class _PresetOperator(_Reporting):
    name: bpy.props.StringProperty(name="Name", description="Preset name")


class EWA_OT_preset_apply(_PresetOperator, bpy.types.Operator):
    """Set the scene's EWA filter settings from a preset"""

    bl_idname = "ewa_texture_filter.preset_apply"
    bl_label = "Apply EWA Preset"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def description(cls, context, properties_):
        try:
            found = catalogue().resolve(properties_.name)
        except preset_schema.PresetError as error:
            return str(error)
        if found is None:
            return f"no preset named {properties_.name!r}"
        return found.fault or f"{found.preset.description} ({found.source.label}: {found.path})"

    def execute(self, context):
        return self.run(lambda: apply_named_preset(context.scene, self.name),
                        "Applied preset {name!r}")


class EWA_OT_preset_add(_PresetOperator, bpy.types.Operator):
    """Save the scene's EWA filter settings as a user preset"""

    bl_idname = "ewa_texture_filter.preset_add"
    bl_label = "Save EWA Preset"
    bl_options = {"REGISTER"}

    def invoke(self, context, event):
        return context.window_manager.invoke_props_dialog(self)

    def execute(self, context):
        return self.run(lambda: save_user_preset(context.scene, self.name),
                        "Saved preset {name!r}")


class EWA_OT_preset_remove(_PresetOperator, bpy.types.Operator):
    """Delete a user preset (shipped and library presets stay)"""

    bl_idname = "ewa_texture_filter.preset_remove"
    bl_label = "Remove EWA Preset"
    bl_options = {"REGISTER"}

    def invoke(self, context, event):
        return context.window_manager.invoke_confirm(self, event)

    def execute(self, context):
        return self.run(lambda: remove_user_preset(context.scene, self.name),
                        "Removed preset {name!r}")


#: Blender keeps no reference to dynamic enum items: the last list is held here.
_destination_items = []


def _destinations(self, context):
    _destination_items[:] = [(label, label, f"Import into {label}")
                             for label in import_destinations()]
    return _destination_items


class EWA_OT_preset_import(_PresetFile, ImportHelper, bpy.types.Operator):
    """Copy a preset file into your presets or a writable library (checked, never run)"""

    bl_idname = "ewa_texture_filter.preset_import"
    bl_label = "Import EWA Preset"
    bl_options = {"REGISTER"}

    destination: bpy.props.EnumProperty(name="Into", items=_destinations,
                                        description="Where the preset is written")
    replace_existing: bpy.props.BoolProperty(
        name="Replace Existing", default=False,
        description="Overwrite a preset of the same name in the destination")

    def execute(self, context):
        return self.run(lambda: import_preset_file(self.filepath, self.destination,
                                                   self.replace_existing),
                        "Imported {result}")


class EWA_OT_preset_export(_PresetFile, ExportHelper, bpy.types.Operator):
    """Write the scene's EWA filter settings to a preset file of your choosing"""

    bl_idname = "ewa_texture_filter.preset_export"
    bl_label = "Export EWA Settings"
    bl_options = {"REGISTER"}

    name: bpy.props.StringProperty(name="Preset Name", default="My Look",
                                   description="The name the preset file gives the settings")
    preset_description: bpy.props.StringProperty(name="Description", default="")

    def execute(self, context):
        return self.run(lambda: export_scene_settings(context.scene, self.filepath, self.name,
                                                      self.preset_description),
                        "Exported {result}")


class EWA_OT_preset_refresh(bpy.types.Operator):
    """Scan the preset folders again (a library that was down may be back)"""

    bl_idname = "ewa_texture_filter.preset_refresh"
    bl_label = "Refresh EWA Presets"
    bl_options = {"REGISTER"}

    def execute(self, context):
        found = catalogue(refresh=True)
        self.report({"INFO"}, f"{len(found.winners())} presets, {len(found.faults)} fault(s)")
        return {"FINISHED"}


class EWA_OT_preset_library_add(_Reporting, bpy.types.Operator):
    """Add a folder of presets (a studio share, read-only is fine) to the preset libraries"""

    bl_idname = "ewa_texture_filter.preset_library_add"
    bl_label = "Add Preset Library"
    bl_options = {"REGISTER"}

    name: bpy.props.StringProperty(name="Name", description="The library's name in the menu")
    directory: bpy.props.StringProperty(name="Folder", subtype="DIR_PATH")
    read_only: bpy.props.BoolProperty(name="Read-Only", default=False,
                                      description="Never import presets into this library")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        name = self.name or os.path.basename(os.path.normpath(self.directory))
        return self.run(lambda: add_library(name, self.directory, self.read_only),
                        f"Added preset library {name!r}")


class EWA_OT_preset_library_remove(_Reporting, bpy.types.Operator):
    """Take a library off the list (its folder and presets stay)"""

    bl_idname = "ewa_texture_filter.preset_library_remove"
    bl_label = "Remove Preset Library"
    bl_options = {"REGISTER"}

    name: bpy.props.StringProperty(name="Name")

    def execute(self, context):
        return self.run(lambda: remove_library(self.name), "Removed preset library {name!r}")


# -- drawing --------------------------------------------------------------------------------

def _heading(source):
    if source.kind == "shipped":
        return preset_discovery.SHIPPED
    return f"{source.label} ({source.folder})" + (" read-only" if source.read_only else "")


class EWA_MT_presets(bpy.types.Menu):
    """Presets by source (Shipped, User, each library); a name found twice shows both,
    the later one as shadowed; refused files and skipped folders are listed last"""

    bl_label = "EWA Presets"

    def draw(self, context):
        layout = self.layout
        found = catalogue()
        scene = context.scene
        current, current_source = scene.ewa_texture_filter.preset, properties.applied_source(scene)
        for number, source in enumerate(found.sources):
            items = [item for item in found.found if item.source == source and item.preset]
            if not items:
                continue
            if number:
                layout.separator()
            layout.label(text=_heading(source))
            for item in items:
                name = item.preset.name
                if item.shadowed_by is not None:
                    layout.label(text=f"{name} (shadowed by {item.shadowed_by.label})",
                                 icon="INFO")
                    continue
                used = name == current and current_source in (None, "", source.label)
                layout.operator(EWA_OT_preset_apply.bl_idname, text=name,
                                icon="CHECKMARK" if used else "NONE").name = name
        if found.faults:
            layout.separator()
            for fault in found.faults:
                layout.label(text=fault, icon="ERROR")
        layout.separator()
        layout.operator(EWA_OT_preset_import.bl_idname, text="Import Preset...", icon="IMPORT")
        layout.operator(EWA_OT_preset_export.bl_idname, text="Export Settings...",
                        icon="EXPORT")
        layout.operator(EWA_OT_preset_refresh.bl_idname, text="Refresh", icon="FILE_REFRESH")


def draw_preset_header(layout, context):
    """The preset row for a panel: the menu, save (+) and remove (-) the current one."""
    scene = context.scene
    current, source = scene.ewa_texture_filter.preset, properties.applied_source(scene)
    try:
        user_preset = bool(current) and (source == preset_discovery.USER if source
                                         else not preset_discovery.is_shipped(current))
    except preset_schema.PresetError:
        user_preset = False
    row = layout.row(align=True)
    row.menu(EWA_MT_presets.__name__, text=current or EWA_MT_presets.bl_label)
    # saving over a user preset is offered; a shipped name would be refused
    row.operator(EWA_OT_preset_add.bl_idname, text="", icon="ADD").name = (
        current if user_preset else "")
    removable = row.row(align=True)
    removable.enabled = user_preset
    removable.operator(EWA_OT_preset_remove.bl_idname, text="", icon="REMOVE").name = current


def draw_libraries(layout):
    """The preferences' preset folders: the user's, then each library with its state."""
    found = catalogue()
    box = layout.box()
    box.label(text="Preset Libraries (searched in this order; shipped names come first)")
    counts = {}
    for item in found.found:
        if item.preset is not None:
            counts[item.source.label] = counts.get(item.source.label, 0) + 1
    for source in found.sources[1:]:
        row = box.row()
        fault = next((f for f in found.faults if f.startswith(f"{source.folder}: ")), None)
        row.label(text=f"{source.label}: {source.folder}",
                  icon="ERROR" if fault else "FILE_FOLDER")
        row.label(text=("skipped" if fault else f"{counts.get(source.label, 0)} presets")
                  + (", read-only" if source.read_only else ""))
        if source.kind == "library":
            row.operator(EWA_OT_preset_library_remove.bl_idname, text="",
                         icon="X").name = source.label
    box.operator(EWA_OT_preset_library_add.bl_idname, icon="ADD")
    box.label(text=f"List: {preset_library.libraries_file(properties.config_folder())}")


CLASSES = (EWA_OT_preset_apply, EWA_OT_preset_add, EWA_OT_preset_remove,
           EWA_OT_preset_import, EWA_OT_preset_export, EWA_OT_preset_refresh,
           EWA_OT_preset_library_add, EWA_OT_preset_library_remove, EWA_MT_presets)
