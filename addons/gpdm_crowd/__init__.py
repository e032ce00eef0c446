# SPDX-License-Identifier: MIT
"""gpdm crowd for Blender: a crowd of agents that move like one motion clip.

The add-on runs the gpdm program (gpdm-crowd, a C11 + OpenCL tool: `gpdm learn` learns a
Gaussian process dynamical model of the clip, `gpdm crowd` samples one new motion per agent
and places them) in the background and imports the crowd's glTF scene. User documentation:
docs/blender.md of gpdm-crowd.

    runner.py        the gpdm commands as background processes, their progress (no bpy)
    bvh_axes.py      a BVH re-expressed y up (Blender's exporter writes z up)
    scene_import.py  the armature's action out as BVH; the crowd's scene.gltf in
    settings.py      add-on preference (gpdm path), Scene.gpdm_crowd settings and state
    operators.py     Make Crowd (modal, or blocking with wait=True), Cancel, Check gpdm
    panel.py         3D View > Sidebar > gpdm
"""

bl_info = {
    "name": "gpdm crowd",
    "author": "gpdm-crowd",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "3D View > Sidebar > gpdm",
    "description": "Learn a GPDM of a motion clip with gpdm and add a crowd of agents that "
                   "move like it, each differently",
    "category": "Animation",
}

if "bpy" in locals():
    import importlib
    for _m in (runner, bvh_axes, scene_import, settings, operators, panel):  # noqa: F821
        importlib.reload(_m)

import bpy

from . import bvh_axes, operators, panel, runner, scene_import, settings

_classes = settings.classes + operators.classes + panel.classes


def register():
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.gpdm_crowd = bpy.props.PointerProperty(type=settings.GpdmCrowdSettings)


def unregister():
    operators.stop_active()
    del bpy.types.Scene.gpdm_crowd
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
