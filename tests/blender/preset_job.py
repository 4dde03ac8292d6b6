# SPDX-License-Identifier: GPL-3.0-or-later
"""Drive the preset menu's operators headless with bpy; record what happened as JSON.

Run as ``python preset_job.py OUT.json`` with ``BLENDER_USER_RESOURCES`` set to an
empty folder (one Blender per process). Registers only ``properties`` and
``preset_ui``, as the add-on's register() does (classes, then the module's extras),
goes through apply / save / apply / remove with ``bpy.ops``, tries refused names and
a hostile user file, records what the menu and the panel header draw (on a recording
stand-in: background mode has no UI), then unregisters and re-registers three times.
The test (tests/test_preset_ui.py) asserts on the record.
"""

import json
import os
import sys
import traceback
import types

import bpy

from ewa_texture_filter import preset_ui, properties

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
    entries, faults = preset_ui.menu_entries(folder)
    record["menu"] = {"shipped": [p.name for p in entries if p.shipped],
                      "user": [p.name for p in entries if not p.shipped], "faults": faults}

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
    record["menu_with_hostile"] = preset_ui.menu_entries(folder)[1]
    group.preset = "Fast"
    record["menu_drawn"] = drawn(menu)
    record["unknown_icons"] = unknown_icons(record["header_shipped"], record["header_user"],
                                            record["menu_drawn_user"], record["menu_drawn"])

    record["apply_paper"] = call(ops.preset_apply, name="Paper")
    record["after_paper"] = state()
    record["paper_params_text"] = group.map_params

    unregister()
    record["after_unregister"] = leftovers()
    cycles = []
    for _ in range(3):
        register()
        registered = leftovers()
        unregister()
        cycles.append({"registered": registered, "left": leftovers()})
    record["cycles"] = cycles


if __name__ == "__main__":
    main(sys.argv[1])
