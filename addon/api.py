# SPDX-License-Identifier: GPL-3.0-or-later
"""Public Python API for scripts and pipelines (inside Blender or the ``bpy`` module).

    from ewa_texture_filter import api          # bl_ext.user_default.ewa_texture_filter
    api.convert_scene(bpy.context.scene, preset="Production")
    api.bake_scene(bpy.context.scene)
    bpy.ops.render.render(write_still=True)
    api.revert_scene(bpy.context.scene)
    api.list_presets()                          # every preset, its source and path

Every function works headless; failures raise EWAError with a one-line message. The
preset functions look names up as the menu and ``presets list`` do (shipped, the user's,
the preferences' libraries, then any ``libraries`` given as (name, folder) pairs).
"""

import os

import bpy

from . import (bake, bake_paths, convert, nodes, preferences, preset_ui, properties,
               render_settings, scan, usage)
from .core import cache, node_atlas, osl_atlas, preset_discovery, preset_library, preset_schema
from .node_path import schedule
from .texture_pass import policy as pass_policy

#: Scene ID property remembering the shading system before EWA switched OSL on.
PREVIOUS_OSL = "ewa_previous_shading_system"


class EWAError(Exception):
    """A one-line reason why an EWA operation could not be done."""


def _say(report, message):
    if report is not None:
        report(message)


def render_warnings(scene):
    """Why the scene's EWA nodes would not render as intended (engine, device)."""
    if scene.render.engine != "CYCLES":
        return [f"render engine is {scene.render.engine}: showing Blender's filtering here; "
                "EWA is active in Cycles"]
    if scene.cycles.device == "GPU" and uses_osl(scene):
        device = bpy.context.preferences.addons["cycles"].preferences.compute_device_type
        if device != "OPTIX":
            return [f"Cycles renders on the GPU with {device}: showing Blender's filtering "
                    "here; EWA is active on the CPU or OptiX (OSL)"]
    return []


def uses_osl(scene):
    """True when the scene's preset runs the filter in the OSL script (Reference)."""
    return scene.ewa_texture_filter.path == "osl"


def path_summary(scene):
    """The sidebar's lines on the path the scene's EWA nodes take, and why."""
    return list(bake_paths.PATHS["osl" if uses_osl(scene) else "nodes"].summary)


def texture_pass_status(scene, viewport=False):
    """One line on the texture pass for a render of ``scene`` (the final render's, or
    with ``viewport`` the rendered viewport's): whether it runs and why."""
    spec = render_settings.resolve(scene, viewport)
    decision = pass_policy.decide(scene, spec, scan.ewa_trees(scene), viewport)
    return f"Texture pass {decision.why}"


def apply_shading_system(scene):
    """OSL shading on, the previous setting remembered for revert, while the preset runs
    the OSL script; the node path needs no OSL, so choosing it gives back what EWA
    switched on (a user's own OSL setting is never touched)."""
    if not uses_osl(scene):
        if PREVIOUS_OSL in scene.keys():
            scene.cycles.shading_system = bool(scene[PREVIOUS_OSL])
            del scene[PREVIOUS_OSL]
        return
    if scene.render.engine == "CYCLES" and not scene.cycles.shading_system:
        scene[PREVIOUS_OSL] = 0
        scene.cycles.shading_system = True


def use_path(scene, path):
    """Run the scene's EWA nodes on ``path``: "nodes" (Cycles' own nodes, every device,
    OSL off) or "osl" (the exact script), as the sidebar's Path field does; the shading
    system and the groups follow at once."""
    choices = [choice[0] for choice in preset_schema.FIELD_BY_NAME["path"].choices]
    if path not in choices:
        raise EWAError(f"unknown path {path!r}: one of {', '.join(choices)}")
    scene.ewa_texture_filter.path = path
    apply_shading_system(scene)
    render_settings.sync(scene)


def prepare_scene(scene, report=None):
    """What a scene needs once it has EWA nodes: the preferences' default preset if the
    scene has none yet, and the shading system its path needs."""
    if not scene.ewa_texture_filter.preset:
        name = preferences.get().default_preset
        try:
            use_preset(scene, name)
        except EWAError as error:
            _say(report, f"warning: default preset {name!r} not applied: {error}")
    apply_shading_system(scene)


def _libraries(pairs):
    """(name, folder) pairs as library sources, searched after the configured ones."""
    return tuple(preset_discovery.Source(name, os.path.abspath(folder), "library")
                 for name, folder in pairs)


def _presets_call(action, *args, **kwargs):
    try:
        return action(*args, **kwargs)
    except preset_schema.PresetError as error:
        raise EWAError(str(error)) from None


def use_preset(scene, name, libraries=()):
    """Make the preset ``name`` resolves to the scene's settings."""
    preset = _presets_call(properties.find_preset, name, _libraries(libraries))
    properties.apply_preset(scene, preset)


def list_presets(libraries=()):
    """Every preset file of every source, as ``presets list --json`` prints it:
    ``{"sources": [...], "presets": [{"name", "source", "path", "state", ...}],
    "faults": [...]}`` (state "active", "shadowed" or "refused")."""
    def listing():
        sources, faults = properties.preset_sources(_libraries(libraries))
        return preset_library.listing(sources, faults)
    return _presets_call(listing)


def show_preset(name, libraries=()):
    """The preset ``name`` resolves to: its record (as ``list_presets``) and settings."""
    def show():
        sources, _faults = properties.preset_sources(_libraries(libraries))
        return preset_library.show(sources, name)
    return _presets_call(show)


def import_preset(path, into=preset_discovery.USER, replace=False):
    """Copy a preset file into the user folder or the writable library named ``into``
    (checked as data, never run); returns the written path."""
    return _presets_call(preset_ui.import_preset_file, path, into, replace)


def export_preset(scene, path, name, description=""):
    """Write the scene's settings to the preset file ``path`` as ``name``; returns it."""
    return _presets_call(preset_ui.export_scene_settings, scene, path, name, description)


def check_preset_folder(folder):
    """The faults of every preset file in ``folder`` ([] when all load), as ``presets
    check`` finds them."""
    return _presets_call(preset_library.check_folder, folder)[1]


def convert_scene(scene, preset=None, report=print):
    """Replace every flat Image Texture node of the rendered materials by an EWA node.

    Returns ``[(material name, EWA node name), ...]``; nodes that cannot be converted
    (box/sphere/tube projection, movies, sequences, no image) are reported and kept.
    """
    if preset is not None:
        use_preset(scene, preset)
    converted = []
    for material in scan.rendered_materials(scene):
        if material.node_tree is None:
            continue
        for node in convert.convert_tree(material.node_tree,
                                         report=lambda m, n=material.name: _say(report, f"{n}: {m}")):
            converted.append((material.name, node.name))
    if converted:
        prepare_scene(scene, report)
        for warning in render_warnings(scene):
            _say(report, f"warning: {warning}")
    return converted


def revert_scene(scene, report=print):
    """Turn every EWA node of the rendered materials back into an Image Texture node;
    restores the shading system once no EWA node is left. Returns how many."""
    count = sum(convert.revert_tree(material.node_tree)
                for material in scan.rendered_materials(scene) if material.node_tree is not None)
    if not scan.ewa_trees(scene) and PREVIOUS_OSL in scene.keys():
        scene.cycles.shading_system = bool(scene[PREVIOUS_OSL])
        del scene[PREVIOUS_OSL]
    _say(report, f"reverted {count} EWA node(s)")
    return count


def bake_scene(scene, progress=None, report=print):
    """Bake the mip atlases and weight maps the scene's EWA nodes need (cached ones are
    reused) and point the nodes at them. Raises EWAError if any texture failed."""
    try:
        result = bake.bake_scene(scene, progress=progress)
    except (bake.BakeError, cache.CacheError, preset_schema.PresetError) as error:
        raise EWAError(str(error)) from None
    if result.failed:
        name, message = result.failed[0]
        more = f" (and {len(result.failed) - 1} more)" if len(result.failed) > 1 else ""
        raise EWAError(f"cannot bake {name}: {message}{more}")
    for note in result.notes:
        _say(report, note)
    for warning in result.warnings:
        _say(report, f"warning: {warning}")
    _say(report, f"baked {len(result.baked)}, cached {len(result.cached)} file(s) in {result.folder}")
    return result


def scene_info(scene):
    """What a bake of ``scene`` would do: its EWA textures and whether each is cached."""
    shown, folder = bake.asset_folder()
    cached = {asset["key"]: asset["path"] for asset in cache.list_assets(folder)
              if asset["key"] and asset["complete"]
              and asset["kind"] not in (osl_atlas.TABLE_KIND, node_atlas.TABLE_KIND)
              } if os.path.isdir(folder) else {}
    spec = render_settings.resolve(scene)
    path = bake_paths.chosen(spec)
    textures = []
    config = bake.blender_colour_config()
    reach = scan.tile_reach(scene)
    usages = usage.scene_usages(scene)
    copied = schedule.copied_groups(scan.trees_holding_ewa_nodes(scene))
    for group in scan.ewa_trees(scene):
        image = nodes.bound_image(group)
        entry = {"group": group.name, "image": image.name if image else None,
                 "extension": nodes.bound_extension(group),
                 "interpolation": nodes.bound_interpolation(group), "source": None,
                 "cached": False, "atlas": None, "problem": None}
        if image is None:
            entry["problem"] = "no image"
        else:
            try:
                space, alpha, wrap, blend = bake.texture_settings(image, group)
                key = None
                if bake.is_udim(image):
                    numbers = bake.tile_numbers(image, reach.get(group.as_pointer()))
                    entry["tiles"] = numbers
                    if image.packed_file is None:
                        entry["source"] = bake.udim_template(group)
                        key = path.cache_key(bake.tile_sources(image, folder, numbers), space,
                                             alpha, wrap, config, blend)
                elif bake.in_memory(image):  # baked from its pixels: cached if written
                    source, alpha = bake.memory_source(image, folder, write=False)
                    if os.path.isfile(source):
                        key = path.cache_key(source, space, alpha, wrap, config, blend)
                elif image.packed_file is None:
                    entry["source"] = (
                        bake.frame_source(image, group, scene.frame_current)
                        if bake.is_sequence(image) else bake.image_source(image, folder))
                    key = path.cache_key(entry["source"], space, alpha, wrap, config, blend)
                if key is not None:
                    entry["atlas"] = cached.get(key)
                    entry["cached"] = entry["atlas"] is not None
            except Exception as error:  # reported per texture, as a bake would
                entry["problem"] = str(error).splitlines()[0]
                baked = path.baked_asset(group)
                if baked and entry["source"] and not os.path.isfile(entry["source"]):
                    # a render-farm node given the .blend and its bake folder: as the bake
                    entry.update(problem=None, cached=True, atlas=baked,
                                 note="source missing, using the atlas baked before")
        entry["path"] = path.status(group, spec, cached=entry["cached"],
                                    own_read=schedule.own_read_reason(group, copied, usages),
                                    scene=scene)
        if entry["problem"] and preferences.get().auto_bake:
            entry["path"] = "Blender's read, or none: its bake fails (a background render stops)"
        found = usages[group.as_pointer()]
        entry["usage"] = {"class": found.kind, "set_by_hand": found.overridden,
                          "feeds": list(found.uses)}
        textures.append(entry)
    return {"folder": folder, "shown_folder": shown, "ewa_nodes": len(textures),
            "textures": textures, "settings": properties.settings_dict(scene),
            "warnings": render_warnings(scene) if textures else [],
            "texture_pass": texture_pass_status(scene) if textures else None}
