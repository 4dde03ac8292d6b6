# SPDX-License-Identifier: GPL-3.0-or-later
"""The scene's filter settings as Blender properties, generated from ``preset_schema.FIELDS``.

One schema drives the panel, the presets and the shader inputs, so a setting cannot
exist in one place and be missing or differently bounded in another. Register
``CLASSES`` first, then call ``register()`` (it adds ``Scene.ewa_texture_filter``).
"""

import struct

import bpy

from .core import preset_discovery, preset_library, preset_schema

#: ID property of the settings group: the source ("Shipped", "User" or a library's
#: name) of the preset last applied, so the menu can say which one the scene uses.
PRESET_SOURCE = "preset_source"


def _property(field):
    common = {"name": field.label, "description": field.description}
    if field.kind == "float":
        return bpy.props.FloatProperty(default=field.default, min=field.min, max=field.max,
                                       precision=3, **common)
    if field.kind == "int":
        return bpy.props.IntProperty(default=field.default, min=field.min, max=field.max, **common)
    if field.kind == "enum":
        return bpy.props.EnumProperty(items=field.choices, default=field.default, **common)
    return bpy.props.StringProperty(default=preset_schema.format_params(field.default), **common)


EWA_PG_settings = type("EWA_PG_settings", (bpy.types.PropertyGroup,), {
    "__module__": __name__,
    "__doc__": "EWA texture filter settings of the scene (see core/preset_schema.py, FIELDS)",
    "__annotations__": dict(
        {field.name: _property(field) for field in preset_schema.FIELDS},
        preset=bpy.props.StringProperty(name="Preset",
                                        description="Name of the preset last applied"),
    ),
})

CLASSES = (EWA_PG_settings,)


def register():
    bpy.types.Scene.ewa_texture_filter = bpy.props.PointerProperty(type=EWA_PG_settings)


def unregister():
    del bpy.types.Scene.ewa_texture_filter


def config_folder():
    """Blender's user config folder (BLENDER_USER_CONFIG / BLENDER_USER_RESOURCES honoured)."""
    return bpy.utils.user_resource("CONFIG")


def user_presets_folder():
    """Where user presets live: ``ewa_texture_filter/presets`` in the user config folder."""
    return preset_library.user_folder(config_folder())


def preset_sources(extra_libraries=()):
    """(sources, faults): where this Blender looks a preset name up, in order (shipped,
    the user's, the library list's, then ``extra_libraries``), and why a list was skipped."""
    return preset_library.configured_sources(config_folder(), extra_libraries)


def find_preset(name, extra_libraries=()):
    """The preset ``name`` resolves to among ``preset_sources``; PresetError if none."""
    return preset_discovery.find_in(preset_sources(extra_libraries)[0], name)


def applied_source(scene):
    """The source of the preset last applied to ``scene``; None for a scene from before
    sources were recorded."""
    return scene.ewa_texture_filter.get(PRESET_SOURCE)


def _shortest_float32(value):
    """The shortest decimal that is the same float32: Blender stores floats in single
    precision, and 0.3 should be saved as 0.3, not 0.30000001192092896."""
    single = struct.unpack("f", struct.pack("f", value))[0]
    for digits in range(1, 10):
        candidate = float(f"{single:.{digits}g}")
        if struct.unpack("f", struct.pack("f", candidate))[0] == single:
            return candidate
    return single


def settings_dict(scene):
    """The scene's settings, validated (PresetError names the faulty setting)."""
    group = scene.ewa_texture_filter
    raw = {}
    for field in preset_schema.FIELDS:
        value = getattr(group, field.name)
        if field.kind == "float":
            value = _shortest_float32(value)
        elif field.kind == "params":
            value = preset_schema.parse_params(value)
        raw[field.name] = value
    return preset_schema.validate(raw)


def apply_preset(scene, preset):
    """Set every setting of the scene from ``preset`` (a ``preset_files.Preset`` or a name,
    looked up as ``find_preset`` does); all or nothing."""
    if isinstance(preset, str):
        preset = find_preset(preset)
    settings = preset_schema.validate(preset.settings)
    group = scene.ewa_texture_filter
    for field in preset_schema.FIELDS:
        value = settings[field.name]
        if field.kind == "params":
            value = preset_schema.format_params(value)
        setattr(group, field.name, value)
    group.preset = preset.name
    group[PRESET_SOURCE] = preset.source
    return preset
