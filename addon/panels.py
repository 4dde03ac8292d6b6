# SPDX-License-Identifier: GPL-3.0-or-later
"""The Shader Editor sidebar's "EWA" tab: preset and settings, the active EWA node's
image, the operators, and what stands between the scene and a correct render."""

import bpy

from . import api, bake, bake_paths, nodes, preset_ui, render_settings, scan, usage
from .core import preset_schema
from .node_path import schedule
from .operators import EWA_OT_add_texture, EWA_OT_bake, EWA_OT_clean_cache, EWA_OT_convert, EWA_OT_revert


class EWA_PT_texture_filter(bpy.types.Panel):
    bl_label = "EWA Texture Filter"
    bl_space_type = "NODE_EDITOR"
    bl_region_type = "UI"
    bl_category = "EWA"

    @classmethod
    def poll(cls, context):
        return getattr(context.space_data, "tree_type", None) == "ShaderNodeTree"

    def draw(self, context):
        layout = self.layout
        scene = context.scene
        warnings = api.render_warnings(scene) if scan.ewa_trees(scene) else ()
        for warning in warnings:
            layout.box().label(text=warning, icon="INFO")
        if scan.ewa_trees(scene) and not warnings:
            for line in api.path_summary(scene):
                layout.label(text=line, icon="CHECKMARK")

        preset_ui.draw_preset_header(layout, context)
        settings = scene.ewa_texture_filter
        column = layout.column(align=True)
        uses_map = settings.weight_source == "map"
        for prop in settings.bl_rna.properties:
            name = prop.identifier
            if name in ("rna_type", "name", "preset"):
                continue
            if name.startswith("map_") and not uses_map:
                continue  # weight-map fields matter only when weights come from a map
            if name == "map_indexing" and settings.map_layout != "1d":
                continue
            if name == "sigma" and settings.kernel_source != "gaussian":
                continue  # the scene's pixel filter brings its own size
            column.prop(settings, name)
        try:
            layout.label(text=render_settings.describe(render_settings.resolve(scene)),
                         icon="INFO")
            layout.label(text=api.texture_pass_status(scene), icon="RENDERLAYERS")
            if render_settings.viewport_renders():
                layout.label(text=api.texture_pass_status(scene, viewport=True), icon="VIEW3D")
        except preset_schema.PresetError as error:
            layout.label(text=str(error), icon="ERROR")

        node = context.active_node
        if node is not None and nodes.is_ewa_node(node):
            box = layout.box()
            box.label(text="Active EWA node", icon="NODE")
            box.template_ID(node.node_tree, "ewa_image", open="image.open")
            box.prop(node.node_tree, "ewa_extension_mode")
            box.prop(node.node_tree, "ewa_interpolation_mode")
            box.prop(node.node_tree, "ewa_usage_mode")
            found = usage.classify(node.node_tree, [node])
            box.label(text=f"Use: {found.describe()}")
            try:
                copied = schedule.copied_groups(scan.trees_holding_ewa_nodes(scene))
                own = schedule.own_read_reason(node.node_tree, copied,
                                                {node.node_tree.as_pointer(): found})
                spec = render_settings.resolve(scene)
                box.label(text=bake_paths.chosen(spec).status(node.node_tree, spec,
                                                              own_read=own, scene=scene))
            except preset_schema.PresetError:
                pass  # the settings' error is shown above

        layout.operator(EWA_OT_add_texture.bl_idname, icon="ADD")
        row = layout.row(align=True)
        row.operator(EWA_OT_convert.bl_idname, text="Convert Selected").scope = "SELECTED"
        row.operator(EWA_OT_convert.bl_idname, text="Convert Scene").scope = "SCENE"
        row = layout.row(align=True)
        row.operator(EWA_OT_revert.bl_idname, text="Revert Selected").scope = "SELECTED"
        row.operator(EWA_OT_revert.bl_idname, text="Revert Scene").scope = "SCENE"

        groups = scan.ewa_trees(scene)
        missing = bake.missing_assets(scene)
        layout.label(text=f"{len(groups)} EWA texture(s) render, {len(missing)} not baked",
                     icon="CHECKMARK" if not missing else "INFO")
        row = layout.row(align=True)
        row.operator(EWA_OT_bake.bl_idname, icon="RENDER_STILL")
        row.operator(EWA_OT_clean_cache.bl_idname, icon="TRASH")
        layout.label(text=f"Folder: {bake.asset_folder(context)[0]}")


CLASSES = (EWA_PT_texture_filter,)
