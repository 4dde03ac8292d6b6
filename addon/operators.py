# SPDX-License-Identifier: GPL-3.0-or-later
"""Operators: thin wrappers over ``nodes``, ``convert``, ``bake`` and ``api`` (where the
logic is, testable headless), with undo, reports and a cancellable bake."""

import os

import bpy

from . import api, bake, bake_paths, convert, nodes, scan, usage
from .core import cache

SCOPES = (
    ("SELECTED", "Selected", "Selected nodes of the node tree being edited"),
    ("MATERIAL", "Material", "Every node of the node tree being edited"),
    ("SCENE", "Scene", "Every material the scene renders"),
)


def _edited_tree(context):
    space = context.space_data
    if space is None or space.type != "NODE_EDITOR" or space.tree_type != "ShaderNodeTree":
        return None
    return space.edit_tree


class EWA_OT_add_texture(bpy.types.Operator):
    """Add an EWA Image Texture node (elliptical weighted-average filtering, Cycles OSL)"""
    bl_idname = "ewa_texture_filter.add_texture"
    bl_label = "EWA Image Texture"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _edited_tree(context) is not None

    def invoke(self, context, event):
        space = context.space_data
        space.cursor_location_from_region(event.mouse_region_x, event.mouse_region_y)
        result = self.execute(context)
        if "FINISHED" in result:
            bpy.ops.node.translate_attach_remove_on_cancel("INVOKE_DEFAULT")
        return result

    def execute(self, context):
        tree = _edited_tree(context)
        for node in tree.nodes:
            node.select = False
        node = nodes.add_ewa_node(tree, location=tuple(context.space_data.cursor_location))
        node.select = True
        tree.nodes.active = node
        api.prepare_scene(context.scene, report=lambda m: self.report({"WARNING"}, m))
        return {"FINISHED"}


class _ScopedOperator:
    scope: bpy.props.EnumProperty(name="Scope", items=SCOPES, default="SELECTED")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def _trees(self, context):
        if self.scope == "SCENE":
            return None
        tree = _edited_tree(context)
        if tree is None:
            material = getattr(context, "material", None)
            tree = material.node_tree if material is not None else None
        return tree


class EWA_OT_convert(_ScopedOperator, bpy.types.Operator):
    """Replace Image Texture nodes by EWA nodes, keeping links, image, colour space,
    alpha mode and extension (box, sphere and tube projections are skipped)"""
    bl_idname = "ewa_texture_filter.convert"
    bl_label = "Convert to EWA"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        skipped = []
        if self.scope == "SCENE":
            made = api.convert_scene(context.scene, report=skipped.append)
        else:
            tree = self._trees(context)
            if tree is None:
                self.report({"ERROR"}, "no shader node tree to convert")
                return {"CANCELLED"}
            made = convert.convert_tree(tree, only_selected=self.scope == "SELECTED",
                                        report=skipped.append)
            if made:
                api.prepare_scene(context.scene, report=skipped.append)
        for message in skipped:
            self.report({"WARNING"}, message)
        for warning in api.render_warnings(context.scene) if made else ():
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"converted {len(made)} Image Texture node(s) to EWA")
        return {"FINISHED"} if made else {"CANCELLED"}


class EWA_OT_revert(_ScopedOperator, bpy.types.Operator):
    """Turn EWA nodes back into the Image Texture nodes they replaced"""
    bl_idname = "ewa_texture_filter.revert"
    bl_label = "Revert to Image Texture"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        if self.scope == "SCENE":
            count = api.revert_scene(context.scene, report=None)
        else:
            tree = self._trees(context)
            if tree is None:
                self.report({"ERROR"}, "no shader node tree to revert")
                return {"CANCELLED"}
            count = convert.revert_tree(tree, only_selected=self.scope == "SELECTED")
        self.report({"INFO"}, f"reverted {count} EWA node(s)")
        return {"FINISHED"} if count else {"CANCELLED"}


class EWA_OT_bake(bpy.types.Operator):
    """Bake the mip atlases and weight maps the scene's EWA nodes need (unchanged
    textures come from the cache); Esc cancels between textures"""
    bl_idname = "ewa_texture_filter.bake"
    bl_label = "Bake EWA Textures"
    bl_options = {"REGISTER"}

    _timer = None
    _steps = None
    _report = None

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def execute(self, context):
        try:
            result = api.bake_scene(context.scene, report=None)
        except api.EWAError as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        for warning in result.warnings:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, f"baked {len(result.baked)}, cached {len(result.cached)} file(s)")
        return {"FINISHED"}

    def invoke(self, context, event):
        self._report = bake.BakeReport()
        self._steps = bake.bake_steps(context.scene, self._report, context)
        wm = context.window_manager
        wm.progress_begin(0, 1)
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)

    def modal(self, context, event):
        if event.type == "ESC":
            self._finish(context)
            self.report({"WARNING"}, f"bake cancelled after {len(self._report.baked)} file(s)")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            done, total, name = next(self._steps)
        except StopIteration:
            self._finish(context)
            for image, message in self._report.failed:
                self.report({"ERROR"}, f"{image}: {message}")
            for warning in self._report.warnings:
                self.report({"WARNING"}, warning)
            self.report({"INFO"}, f"baked {len(self._report.baked)}, cached "
                                  f"{len(self._report.cached)} file(s) in {self._report.folder}")
            return {"FINISHED"} if not self._report.failed else {"CANCELLED"}
        except (bake.BakeError, cache.CacheError) as error:
            self._finish(context)
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        context.window_manager.progress_update(done / max(total, 1))
        context.workspace.status_text_set(f"EWA bake {done + 1}/{total}: {name} (Esc to cancel)")
        return {"RUNNING_MODAL"}


class EWA_OT_clean_cache(bpy.types.Operator):
    """Delete baked files in the bake folder that no EWA node of this file uses"""
    bl_idname = "ewa_texture_filter.clean_cache"
    bl_label = "Clean Bake Folder"
    bl_options = {"REGISTER"}

    def execute(self, context):
        _, folder = bake.asset_folder(context)
        if not os.path.isdir(folder):
            self.report({"INFO"}, f"{folder}: nothing baked yet")
            return {"CANCELLED"}
        keep = set()  # what either path bound: a tree keeps both bindings across a switch
        for tree in bpy.data.node_groups:
            if nodes.is_ewa_tree(tree):
                for bake_path in bake_paths.PATHS.values():
                    keep.update(bake_path.files(tree))
        removed = cache.clean(folder, keep=keep)
        self.report({"INFO"}, f"removed {len(removed)} unused file(s) from {folder}")
        return {"FINISHED"}


def _image_changed(tree, context):
    nodes.sync_fallback(tree)
    image = tree.ewa_image
    for node in (n for m in bpy.data.materials if m.node_tree for n in m.node_tree.nodes):
        if node.bl_idname == "ShaderNodeGroup" and node.node_tree == tree and image is not None:
            node.label = f"EWA {image.name}"


def _get_extension(tree):
    return nodes.EXTENSIONS.index(nodes.bound_extension(tree))


def _set_extension(tree, value):
    tree["ewa_extension"] = nodes.EXTENSIONS[value]
    nodes.sync_fallback(tree)


def _get_interpolation(tree):
    return list(nodes.INTERPOLATIONS).index(nodes.bound_interpolation(tree))


def _set_interpolation(tree, value):
    tree["ewa_interpolation"] = list(nodes.INTERPOLATIONS)[value]
    nodes.set_inputs(tree, {"interpolation": nodes.interpolation_code(tree)})
    nodes.sync_fallback(tree)


def _get_usage(tree):
    modes = [mode for mode, _, _ in USAGE_MODES]
    value = tree.get(usage.OVERRIDE_PROP, usage.AUTO)
    return modes.index(value) if value in modes else 0  # a stray value reads as automatic


def _set_usage(tree, value):
    tree[usage.OVERRIDE_PROP] = USAGE_MODES[value][0]


USAGE_MODES = [
    (usage.AUTO, "Automatic", "From what the texture feeds: data when any use of it is "
     "not linear in it (roughness, normal, bump, displacement, coordinates)"),
    (usage.COLOUR, "Colour", "Shading is linear in this texture: filter it as colour"),
    (usage.DATA, "Data", "Shading is not linear in this texture (roughness, normals, "
     "heights)"),
]


def draw_add_menu(menu, context):
    menu.layout.operator(EWA_OT_add_texture.bl_idname, text="EWA Image Texture",
                         icon="TEXTURE")


CLASSES = (EWA_OT_add_texture, EWA_OT_convert, EWA_OT_revert, EWA_OT_bake, EWA_OT_clean_cache)


def register():
    # The group tree's binding, shown in the sidebar; stored under the same ID property
    # names nodes.bind writes, so files keep it without the add-on.
    bpy.types.ShaderNodeTree.ewa_image = bpy.props.PointerProperty(
        type=bpy.types.Image, name="Image", description="Image the EWA node filters",
        update=_image_changed)
    bpy.types.ShaderNodeTree.ewa_extension_mode = bpy.props.EnumProperty(
        name="Extension", items=[(e, e.title(), f"{e.title()} outside [0, 1]") for e in nodes.EXTENSIONS],
        get=_get_extension, set=_set_extension)
    bpy.types.ShaderNodeTree.ewa_interpolation_mode = bpy.props.EnumProperty(
        name="Interpolation",
        items=[(name, name, f"Between texel centres the texture reads as {kind}, as the Image "
                "Texture node's " + name) for name, kind in nodes.INTERPOLATIONS.items()],
        get=_get_interpolation, set=_set_interpolation)
    bpy.types.ShaderNodeTree.ewa_usage_mode = bpy.props.EnumProperty(
        name="Use", items=USAGE_MODES, get=_get_usage, set=_set_usage,
        description="Whether shading uses this texture linearly (colour) or not (data)")
    bpy.types.NODE_MT_category_shader_texture.append(draw_add_menu)


def unregister():
    bpy.types.NODE_MT_category_shader_texture.remove(draw_add_menu)
    del bpy.types.ShaderNodeTree.ewa_usage_mode
    del bpy.types.ShaderNodeTree.ewa_interpolation_mode
    del bpy.types.ShaderNodeTree.ewa_extension_mode
    del bpy.types.ShaderNodeTree.ewa_image
