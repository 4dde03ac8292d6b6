# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive the preset menu's operators headless with bpy; record what happened as JSON.

Run as ``python preset_job.py OUT.json`` with ``BLENDER_USER_RESOURCES`` set to an
empty folder (one Blender per process). Registers only ``properties`` and
``preset_ui``, as the add-on's register() does (classes, then the module's extras),
goes through apply / save / apply / remove with ``bpy.ops``, tries refused names and
a hostile user file, records what the menu and the panel header draw (on a recording
stand-in: background mode has no UI), then adds preset libraries (two, one read-only,
and a missing one), imports, exports and lists presets through the operators and
``api``, then unregisters and re-registers three times. The test
(tests/test_preset_ui.py) asserts on the record.
"""

import json
import os
import sys
import time
import traceback
import types

import importlib

import bpy

if os.environ.get("EWA_EXTENSION_ZIP"):
    # Blender 4.2 has none of the core's packages but through the zip's wheels: install
    # the extension as users do, then unregister it and register the two modules below
    bpy.ops.extensions.package_install_files(filepath=os.environ["EWA_EXTENSION_ZIP"],
                                             repo="user_default", enable_on_install=True)
    PACKAGE = importlib.import_module("bl_ext.user_default.ewa_texture_filter")
    PACKAGE.unregister()
else:
    PACKAGE = importlib.import_module("ewa_texture_filter")
api, preset_ui, properties, preset_library, preset_schema = (
    importlib.import_module(f"{PACKAGE.__name__}.{name}")
    for name in ("api", "preset_ui", "properties", "core.preset_library", "core.preset_schema"))

MODULES = (properties, preset_ui)
HOSTILE = 'import os\nos.system("touch {marker}")\n'


def register():
    for module in MODULES:
        for cls in module.CLASSES:
            bpy.utils.register_class(cls)
        if hasattr(module, "register"):
            module.register()


def unregister():
    for module in reversed(MODULES):
        if hasattr(module, "unregister"):
            module.unregister()
        for cls in reversed(module.CLASSES):
            bpy.utils.unregister_class(cls)


def leftovers():
    """What of ours is still registered: classes, operators, the scene property."""
    found = [cls.__name__ for module in MODULES for cls in module.CLASSES if cls.is_registered]
    found += [f"bpy.ops.ewa_texture_filter.{name}" for name in dir(bpy.ops.ewa_texture_filter)]
    if hasattr(bpy.types.Scene, "ewa_texture_filter"):
        found.append("Scene.ewa_texture_filter")
    return found


class FakeLayout:
    """Records what a draw function asks of its UILayout (background mode has no UI)."""

    def __init__(self, calls):
        self.calls = calls

    def __setattr__(self, name, value):
        if name == "calls":
            object.__setattr__(self, name, value)
        else:
            self.calls.append(["set", name, value])

    def row(self, align=False):
        return FakeLayout(self.calls)

    def box(self):
        return FakeLayout(self.calls)

    def menu(self, menu, text=""):
        self.calls.append(["menu", menu, text])

    def operator(self, idname, text="", icon="NONE"):
        props = types.SimpleNamespace()
        self.calls.append(["operator", idname, text, icon, props])
        return props

    def label(self, text="", icon="NONE"):
        self.calls.append(["label", text, icon])

    def separator(self):
        self.calls.append(["separator"])


def drawn(draw):
    """The layout calls of ``draw(layout)``, operator properties as dicts."""
    calls = []
    draw(FakeLayout(calls))
    return [[vars(item) if isinstance(item, types.SimpleNamespace) else item for item in call]
            for call in calls]


def header(layout):
    preset_ui.draw_preset_header(layout, bpy.context)


def menu(layout):
    preset_ui.EWA_MT_presets.draw(types.SimpleNamespace(layout=layout), bpy.context)


def unknown_icons(*drawings):
    icons = bpy.types.UILayout.bl_rna.functions["operator"].parameters["icon"].enum_items.keys()
    used = {call[3] for drawing in drawings for call in drawing if call[0] == "operator"}
    used |= {call[2] for drawing in drawings for call in drawing if call[0] == "label"}
    return sorted(used - set(icons))


def call(operator, **kwargs):
    """Run an operator; its result set, or the error it reported."""
    try:
        return {"result": sorted(operator(**kwargs))}
    except RuntimeError as error:
        return {"error": str(error)}


def main(out_path):
    record = {"version": list(bpy.app.version)}
    try:
        run(record)
    except Exception:
        record["crash"] = traceback.format_exc()
    with open(out_path, "w", encoding="utf-8") as handle:
        json.dump(record, handle, indent=1)


def run(record):
    register()
    record["registered"] = leftovers()
    scene = bpy.context.scene
    group = scene.ewa_texture_filter
    ops = bpy.ops.ewa_texture_filter
    folder = properties.user_presets_folder()
    record["folder"] = folder

    def state():
        return {"settings": properties.settings_dict(scene), "preset": group.preset,
                "files": sorted(os.listdir(folder)) if os.path.isdir(folder) else []}

    record["initial"] = state()
    record["apply_fast"] = call(ops.preset_apply, name="Fast")
    record["after_fast"] = state()
    record["header_shipped"] = drawn(header)
    group.min_minor_sigma = 0.7
    group.texel_budget = 2048
    group.fold = "pairs"
    record["edited"] = state()
    record["add_user"] = call(ops.preset_add, name="My Grazing")
    record["after_add"] = state()
    record["header_user"] = drawn(header)
    record["menu_drawn_user"] = drawn(menu)
    with open(os.path.join(folder, "my_grazing.toml"), encoding="utf-8") as handle:
        record["saved_text"] = handle.read()
    record["apply_production"] = call(ops.preset_apply, name="Production")
    record["after_production"] = state()
    record["apply_user"] = call(ops.preset_apply, name="My Grazing")
    record["after_user"] = state()
    entries = preset_ui.catalogue().found
    record["menu"] = {"shipped": [item.preset.name for item in entries if item.preset.shipped],
                      "user": [item.preset.name for item in entries if not item.preset.shipped],
                      "faults": list(preset_ui.catalogue().faults)}

    before = state()
    record["refused"] = {
        "add_shipped": call(ops.preset_add, name="Fast"),
        "add_path": call(ops.preset_add, name="../escape"),
        "remove_shipped": call(ops.preset_remove, name="Production"),
        "apply_missing": call(ops.preset_apply, name="No Such Preset"),
    }
    record["after_refused"] = state()
    record["unchanged_after_refused"] = record["after_refused"] == before

    record["remove_user"] = call(ops.preset_remove, name="My Grazing")
    record["after_remove"] = state()

    marker = os.path.join(os.path.dirname(folder), "hostile-ran")
    with open(os.path.join(folder, "evil.toml"), "w", encoding="utf-8") as handle:
        handle.write(HOSTILE.format(marker=marker))
    before = state()
    record["apply_hostile"] = call(ops.preset_apply, name="evil")
    record["after_hostile"] = state()
    record["unchanged_after_hostile"] = record["after_hostile"] == before
    record["hostile_ran"] = os.path.exists(marker)
    record["menu_with_hostile"] = list(preset_ui.catalogue().faults)
    group.preset = "Fast"
    record["menu_drawn"] = drawn(menu)

    record["apply_paper"] = call(ops.preset_apply, name="Paper")
    record["after_paper"] = state()
    record["paper_params_text"] = group.map_params
    os.remove(os.path.join(folder, "evil.toml"))
    libraries(record, scene, folder)
    record["unknown_icons"] = unknown_icons(
        record["header_shipped"], record["header_user"], record["menu_drawn_user"],
        record["menu_drawn"], record["libraries"]["menu_drawn"],
        record["libraries"]["menu_after_apply"], record["libraries"]["preferences_drawn"])

    unregister()
    record["after_unregister"] = leftovers()
    cycles = []
    for _ in range(3):
        register()
        registered = leftovers()
        unregister()
        cycles.append({"registered": registered, "left": leftovers()})
    record["cycles"] = cycles


def libraries(record, scene, folder):
    """Two libraries (Studio read-only) and a missing one beside the user folder: what the
    menu, the preferences and ``api`` show, apply, import, export, a dead folder."""
    ops = bpy.ops.ewa_texture_filter
    base = os.path.dirname(os.path.dirname(folder))
    studio, show = os.path.join(base, "studio"), os.path.join(base, "show")
    preset_library.save({"cutoff": 3.5}, "Hero Closeup", folder)
    preset_library.save({"cutoff": 2.0, "kernel_source": "gaussian"}, "Hero Closeup", studio)
    preset_library.save({"texel_budget": 4096}, "Ground at 4K", studio)
    preset_library.save({"fold": "pairs"}, "Ground at 4K", show)
    done = {"add_studio": call(ops.preset_library_add, name="Studio", directory=studio,
                               read_only=True),
            "add_show": call(ops.preset_library_add, name="Show", directory=show),
            "add_gone": call(ops.preset_library_add, name="Gone",
                             directory=os.path.join(base, "gone")),
            "add_twice": call(ops.preset_library_add, name="show", directory=show)}
    done["config_folder"] = properties.config_folder()
    done["config_found_without_blender"] = preset_library.blender_config_folder()
    started = time.perf_counter()
    done["menu_drawn"] = drawn(menu)
    done["menu_drawn_again"] = drawn(menu)  # from the cache: the dead folder costs nothing
    done["menu_seconds"] = time.perf_counter() - started
    done["preferences_drawn"] = drawn(preset_ui.draw_libraries)
    done["api_list"] = api.list_presets()
    done["api_show"] = api.show_preset("Ground at 4K")
    done["apply_studio"] = call(ops.preset_apply, name="Ground at 4K")
    done["after_apply"] = {"preset": scene.ewa_texture_filter.preset,
                           "source": properties.applied_source(scene),
                           "settings": properties.settings_dict(scene)}
    done["menu_after_apply"] = drawn(menu)
    done["destinations"] = preset_ui.import_destinations()

    exported = os.path.join(base, "mail", "hero_shot.toml")
    scene.ewa_texture_filter.cutoff = 2.25
    scene.ewa_texture_filter.sample_scale = 0.1
    done["export"] = call(ops.preset_export, filepath=exported, name="Hero Shot",
                          preset_description="for the hero")
    done["exported_settings"] = properties.settings_dict(scene)
    done["import"] = call(ops.preset_import, filepath=exported, destination="Show")
    done["import_again"] = call(ops.preset_import, filepath=exported, destination="Show")
    try:
        preset_ui.import_preset_file(exported, "Studio")
    except preset_schema.PresetError as error:
        done["import_read_only"] = str(error)
    bad = os.path.join(base, "mail", "bad.toml")
    with open(bad, "w", encoding="utf-8") as handle:
        handle.write('format = 2\nname = "Bad"\n[filter]\ncutoff = 99.0\n')
    before = sorted(os.listdir(show)), sorted(os.listdir(folder))
    done["import_bad"] = call(ops.preset_import, filepath=bad, destination="User")
    done["import_bad_wrote_nothing"] = before == (sorted(os.listdir(show)),
                                                  sorted(os.listdir(folder)))
    done["apply_imported"] = call(ops.preset_apply, name="Hero Shot")
    done["imported_settings"] = properties.settings_dict(scene)
    done["imported_source"] = properties.applied_source(scene)
    done["api_export"] = api.export_preset(scene, os.path.join(base, "mail", "api.toml"),
                                           "Api Look")
    done["api_import"] = api.import_preset(done["api_export"], into="User")
    done["api_check"] = api.check_preset_folder(os.path.dirname(bad))
    try:
        api.import_preset(bad)
    except api.EWAError as error:
        done["api_import_bad"] = str(error)
    done["remove_gone"] = call(ops.preset_library_remove, name="Gone")
    done["api_list_after_remove"] = api.list_presets()
    record["libraries"] = done


if __name__ == "__main__":
    main(sys.argv[1])
