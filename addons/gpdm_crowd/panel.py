# SPDX-License-Identifier: MIT
"""The panel: 3D View > Sidebar (N) > gpdm. Source, crowd settings, the Make Crowd button;
while gpdm runs, a progress bar, its status line and Cancel. Advanced settings (learning,
sampling, files) in a closed sub-panel."""

import textwrap

import bpy

from . import operators, scene_import


def wrapped_label(layout, context, text, icon):
    """A long line (a status, gpdm's error) over several labels that fit the sidebar."""
    width = context.region.width if context.region else 300
    chars = max(16, int(width / (7.0 * context.preferences.view.ui_scale)) - 4)
    for k, line in enumerate(textwrap.wrap(text, chars) or [""]):
        layout.label(text=line, icon=icon if k == 0 else 'BLANK1')


class GPDM_PT_crowd(bpy.types.Panel):
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "gpdm"
    bl_label = "gpdm crowd"

    def draw(self, context):
        props = context.scene.gpdm_crowd
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False

        col = layout.column()
        col.prop(props, "source")
        if props.source == 'BVH':
            row = col.row(align=True)
            row.prop(props, "bvh_path", text="BVH")
            row.operator("gpdm.pick_bvh", text="", icon='FILEBROWSER')
        elif props.source == 'ACTION':
            try:
                action, first, last = scene_import.action_source(context.active_object)
                col.label(text="%s: %s, frames %d-%d" % (context.active_object.name, action.name,
                                                          first, last), icon='ARMATURE_DATA')
            except ValueError as e:
                col.label(text=str(e), icon='ERROR')
        else:
            col.prop(props, "model_path", text="Model")

        col = layout.column()
        col.prop(props, "agents")
        col.prop(props, "frames")
        col.prop(props, "variety")
        col.prop(props, "layout")
        col.prop(props, "spacing")
        col.prop(props, "phase_jitter")
        col.prop(props, "seed")

        layout.separator()
        if operators.ACTIVE is not None:
            row = layout.row()
            row.enabled = False
            row.prop(props, "progress", text="", slider=True)
            wrapped_label(layout, context, props.status, 'TIME')
            layout.operator("gpdm.crowd_cancel", icon='CANCEL')
        else:
            layout.operator("gpdm.crowd_run", icon='COMMUNITY')
            if props.status:
                icon = 'ERROR' if props.status.startswith("failed") else 'INFO'
                wrapped_label(layout, context, props.status, icon)


class GPDM_PT_crowd_advanced(bpy.types.Panel):
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "gpdm"
    bl_label = "Advanced"
    bl_parent_id = "GPDM_PT_crowd"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        props = context.scene.gpdm_crowd
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        col = layout.column(heading="Learning")
        col.prop(props, "learn_iters", text="Iterations")
        col.prop(props, "subsample")
        col.prop(props, "reuse_model")
        col = layout.column(heading="Sampling")
        col.prop(props, "warmup")
        col.prop(props, "hmc_iters")
        col.prop(props, "pool")
        col.prop(props, "backend")
        col.prop(props, "extrapolate")
        col = layout.column(heading="Files")
        col.prop(props, "previews")
        col.prop(props, "output_dir", text="Folder")
        col.prop(props, "learn_extra", text="Learn flags")
        col.prop(props, "crowd_extra", text="Crowd flags")
        if props.last_run_dir:
            wrapped_label(col, context, "last run: " + props.last_run_dir, 'FILE_FOLDER')


classes = (GPDM_PT_crowd, GPDM_PT_crowd_advanced)
