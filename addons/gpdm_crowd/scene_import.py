# SPDX-License-Identifier: MIT
"""Blender side of a run: the source armature's action out as BVH, the crowd's glTF in.

export_action_bvh(): the active armature's action, over the action's own frame range, through
Blender's BVH exporter, then re-expressed y up for gpdm (bvh_axes.py says why and how).

import_crowd(): DIR/scene.gltf into a new collection, with the scene's frame rate set from
DIR/crowd.json before the import (Blender's glTF importer turns seconds into frames at
scene.render.fps) and its frame range set to the crowd's frames after it.
"""

import json
import os
import warnings

import bpy

from . import bvh_axes


def numpy_bool_compat():
    """Blender 3.4's glTF importer uses numpy.bool, which numpy 1.24 removed (Debian 12 has
    numpy 1.24 with Blender 3.4.1): put the alias back (it was the builtin bool)."""
    import numpy
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if not hasattr(numpy, "bool"):
            numpy.bool = bool


def action_source(obj):
    """(action, first frame, last frame) of an armature object, or raises ValueError."""
    if obj is None or obj.type != 'ARMATURE':
        raise ValueError("the active object is not an armature (select one with an action)")
    ad = obj.animation_data
    if ad is None or ad.action is None:
        raise ValueError("armature '%s' has no action" % obj.name)
    a, b = ad.action.frame_range
    first, last = int(round(a)), int(round(b))
    if last - first + 1 < 3:
        raise ValueError("action '%s' has %d frame(s); gpdm needs at least 3"
                         % (ad.action.name, last - first + 1))
    return ad.action, first, last


def export_action_bvh(context, obj, path):
    """Writes obj's action (its frame range, at the scene's frame rate) to path as a y-up BVH.
    Returns (frames, frame_time). Raises ValueError / RuntimeError with a one-line reason."""
    action, first, last = action_source(obj)
    raw = path + ".blender.bvh"
    src = context.scene
    # The exporter calls scene.frame_set() for every frame, which evaluates the whole scene:
    # with a crowd already there that is several times slower. A scratch scene holding only
    # the armature gives the same file (checked byte for byte) at the cost of the armature.
    tmp = bpy.data.scenes.new("gpdm_crowd_export")
    try:
        tmp.collection.objects.link(obj)
        tmp.render.fps, tmp.render.fps_base = src.render.fps, src.render.fps_base
        tmp.frame_start, tmp.frame_end = first, last
        # The exporter only writes files (mode "w"); the 'rU' open that breaks on Python 3.11
        # is in Blender's BVH importer, not here.
        with context.temp_override(scene=tmp, view_layer=tmp.view_layers[0], active_object=obj,
                                   object=obj, selected_objects=[obj]):
            r = bpy.ops.export_anim.bvh(filepath=raw, check_existing=False, frame_start=first,
                                        frame_end=last, global_scale=1.0, rotate_mode='NATIVE',
                                        root_transform_only=False)
    finally:
        bpy.data.scenes.remove(tmp)
        src.frame_set(src.frame_current)
    if 'FINISHED' not in r:
        raise RuntimeError("Blender's BVH exporter failed on '%s'" % obj.name)
    with open(raw, "r", encoding="utf-8") as f:
        b = bvh_axes.parse(f.read())
    # Armature space -> world (the object's rotation) -> y up.
    R = bvh_axes.BLENDER_TO_YUP @ obj.matrix_world.to_3x3().normalized()
    out = bvh_axes.rewrite(b, R)
    # the exporter rounds the frame time to 6 digits (1/120 s -> 0.008333, 120.005 fps)
    out.frame_time = src.render.fps_base / src.render.fps
    part = path + ".tmp"
    with open(part, "w", encoding="utf-8", newline="\n") as f:
        f.write(bvh_axes.to_text(out))
    os.replace(part, path)
    os.remove(raw)
    return len(out.frames), out.frame_time


def read_manifest(crowd_dir):
    """crowd.json's facts the import needs, or raises ValueError."""
    path = os.path.join(crowd_dir, "crowd.json")
    try:
        with open(path, "r", encoding="utf-8") as f:
            m = json.load(f)
        frames, frame_time = int(m["frames"]), float(m["frame_time"])
        scene = os.path.join(crowd_dir, m.get("scene", "scene.gltf"))
        agents = [a.get("node", "agent_%03d" % a["id"]) for a in m["agents"]]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError("cannot read %s: %s" % (path, e)) from None
    if frames < 1 or frame_time <= 0:
        raise ValueError("%s: frames %d, frame_time %g" % (path, frames, frame_time))
    return {"frames": frames, "frame_time": frame_time, "scene": scene, "agents": agents,
            "agent_count": int(m.get("agent_count", len(agents)))}


def _layer_collection(root, coll):
    if root.collection == coll:
        return root
    for child in root.children:
        found = _layer_collection(child, coll)
        if found:
            return found
    return None


def _set_active_collection(view_layer, coll):
    lc = _layer_collection(view_layer.layer_collection, coll)
    if lc is not None:
        view_layer.active_layer_collection = lc


def import_crowd(context, crowd_dir, name):
    """Imports crowd_dir's scene into a new collection `name` (Blender may add .001). Sets
    the scene's fps and frame range. Returns (collection, manifest facts). On failure raises
    RuntimeError and leaves nothing behind."""
    info = read_manifest(crowd_dir)
    if not os.path.isfile(info["scene"]):
        raise RuntimeError("the crowd has no scene file %s" % info["scene"])
    numpy_bool_compat()
    scene = context.scene
    fps = max(1, int(round(1.0 / info["frame_time"])))
    old_fps = (scene.render.fps, scene.render.fps_base)
    scene.render.fps, scene.render.fps_base = fps, 1.0
    coll = bpy.data.collections.new(name)
    scene.collection.children.link(coll)
    view_layer = context.view_layer
    prev_coll = view_layer.active_layer_collection.collection
    view_layer.active_layer_collection = _layer_collection(view_layer.layer_collection, coll)
    kinds = ("objects", "meshes", "armatures", "actions", "materials")
    before = {k: set(getattr(bpy.data, k)) for k in kinds}
    try:
        r = bpy.ops.import_scene.gltf(filepath=info["scene"])
        if 'FINISHED' not in r:
            raise RuntimeError("Blender's glTF importer gave up on %s" % info["scene"])
    except Exception as e:
        _set_active_collection(view_layer, prev_coll)
        for k in kinds:   # objects first: they use the rest
            store = getattr(bpy.data, k)
            for block in set(store) - before[k]:
                store.remove(block)
        bpy.data.collections.remove(coll)
        scene.render.fps, scene.render.fps_base = old_fps
        lines = str(e).strip().splitlines()
        raise RuntimeError("import of %s failed: %s"
                           % (info["scene"], lines[-1] if lines else type(e).__name__)) from None
    _set_active_collection(view_layer, prev_coll)
    for ob in set(bpy.data.objects) - before["objects"]:
        if coll not in ob.users_collection:
            coll.objects.link(ob)
            for other in list(ob.users_collection):
                if other != coll:
                    other.objects.unlink(ob)
    # glTF time 0 is frame 0; the last frame of the crowd is (frames - 1) * frame_time.
    scene.frame_start = 0
    scene.frame_end = int(round((info["frames"] - 1) * info["frame_time"] * fps))
    scene.frame_set(0)
    coll["gpdm_crowd_dir"] = crowd_dir
    coll["gpdm_agents"] = info["agent_count"]
    coll["gpdm_frames"] = info["frames"]
    coll["gpdm_frame_time"] = info["frame_time"]
    return coll, info
