# SPDX-License-Identifier: MIT
"""Operators: make a crowd (gpdm learn + gpdm crowd in the background, then the glTF import),
cancel it, check the gpdm executable, pick a BVH file.

GPDM_OT_crowd_run from the UI (or with a window) is modal: a window-manager timer polls the
run every 0.2 s, so Blender stays usable while gpdm works; with wait=True, or in background
mode (blender -b, where there is no event loop), it polls the same run in a blocking loop.
Either way the same step() updates Scene.gpdm_crowd.progress / status and finishes the run.
One run at a time (ACTIVE)."""

import hashlib
import os
import re
import shutil
import tempfile
import time

import bpy
from bpy.props import BoolProperty, StringProperty
from bpy_extras.io_utils import ImportHelper

from . import runner, scene_import, settings

# The share of the progress bar that the gpdm commands take; the glTF import is the rest.
PROCESS_SHARE = 95.0


class ActiveRun:
    """The run in progress: the gpdm commands and what the import needs afterwards."""

    def __init__(self, run, name, run_dir, crowd_dir, model, learned):
        self.run = run
        self.name = name
        self.run_dir = run_dir
        self.crowd_dir = crowd_dir
        self.model = model
        self.learned = learned


ACTIVE = None


def _safe_name(text):
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "crowd"


def output_base(props):
    if props.output_dir:
        return bpy.path.abspath(props.output_dir)
    if bpy.data.filepath:
        return bpy.path.abspath("//gpdm_crowd")
    return os.path.join(tempfile.gettempdir(), "gpdm_crowd")


def _new_run_dir(base, name):
    os.makedirs(base, exist_ok=True)
    k = 1
    while True:
        cand = name if k == 1 else "%s_%d" % (name, k)
        path = os.path.join(base, cand)
        try:
            os.mkdir(path)
            return cand, path
        except FileExistsError:
            k += 1


def _model_key(bvh, learn_args):
    h = hashlib.sha256()
    with open(bvh, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    h.update("\0".join(learn_args).encode())
    return h.hexdigest()[:16]


def prepare(context):
    """Checks the settings, exports the armature's action when that is the source, and
    returns an ActiveRun ready to poll. Raises ValueError / RuntimeError (one line)."""
    props = context.scene.gpdm_crowd
    props.progress = 0.0
    props.status = "starting"
    pref = settings.preferences(context).gpdm_path
    gpdm, err = runner.find_gpdm(bpy.path.abspath(pref) if pref else "")
    if err:
        raise ValueError(err)
    learn_extra = runner.split_extra(props.learn_extra)
    crowd_extra = runner.split_extra(props.crowd_extra)

    if props.source == 'BVH':
        src = bpy.path.abspath(props.bvh_path)
        if not props.bvh_path or not os.path.isfile(src):
            raise ValueError("no BVH file '%s' (pick one in the gpdm panel)" % props.bvh_path)
        stem = os.path.splitext(os.path.basename(src))[0]
    elif props.source == 'ACTION':
        obj = context.active_object
        action, _, _ = scene_import.action_source(obj)
        stem = action.name
    else:
        src = bpy.path.abspath(props.model_path)
        if not props.model_path or not os.path.isfile(src):
            raise ValueError("no model file '%s'" % props.model_path)
        stem = os.path.splitext(os.path.basename(src))[0]

    base = output_base(props)
    name, run_dir = _new_run_dir(base, "%s_n%d_s%d" % (_safe_name(stem), props.agents, props.seed))
    if props.source == 'ACTION':
        src = os.path.join(run_dir, "source.bvh")
        props.status = "exporting '%s' to BVH" % obj.name
        try:
            scene_import.export_action_bvh(context, obj, src)
        except Exception:
            shutil.rmtree(run_dir, ignore_errors=True)
            raise

    steps = []
    learned = False
    if props.source == 'MODEL':
        model = src
    else:
        sub = props.subsample or runner.auto_subsample(runner.bvh_frame_time(src))
        learn_args = ["iters=%d" % props.learn_iters, "subsample=%d" % sub] + learn_extra
        model = os.path.join(base, "models", "%s_%s.gpdm" % (_safe_name(stem), _model_key(src, learn_args)))
        if not (props.reuse_model and os.path.isfile(model)):
            os.makedirs(os.path.dirname(model), exist_ok=True)
            steps.append(runner.learn_step(gpdm, src, model, props.learn_iters, sub,
                                           props.backend, learn_extra))
            learned = True
    crowd_dir = os.path.join(run_dir, "crowd")
    steps.append(runner.crowd_step(
        gpdm, model, crowd_dir, props.agents, frames=props.frames, variety=props.variety,
        layout=props.layout, spacing=props.spacing, phase_jitter=props.phase_jitter,
        seed=props.seed, warmup=props.warmup, iters=props.hmc_iters, pool=props.pool,
        backend=props.backend,
        previews=props.previews, extrapolate=props.extrapolate, extra=crowd_extra))
    run = runner.GpdmRun(steps, os.path.join(run_dir, "gpdm.log"))
    props.last_run_dir = run_dir
    return ActiveRun(run, name, run_dir, crowd_dir, model, learned)


def step(context):
    """Polls the active run once and shows where it is. Returns None while it is still
    going, else (report level, message, imported) once it has ended: imported is True when
    the crowd is in the scene, False when gpdm failed or was cancelled or the import failed."""
    global ACTIVE
    a = ACTIVE
    props = context.scene.gpdm_crowd
    still = a.run.poll()
    props.progress = PROCESS_SHARE * a.run.fraction
    props.status = a.run.status
    if still:
        return None
    ACTIVE = None
    if a.learned and a.run.state != 'DONE' and a.run.step_name == "learn":
        # Stopped while learning: a failed learn leaves its last good state in MODEL, a
        # cancelled one a checkpoint; neither is a model to reuse.
        for path in (a.model, a.model + ".ckpt"):
            if os.path.isfile(path):
                os.remove(path)
    if a.run.state == 'CANCELLED':
        props.status = "cancelled"
        return 'WARNING', "gpdm crowd: cancelled", False
    if a.run.state == 'FAILED':
        props.status = "failed: " + a.run.error
        return 'ERROR', a.run.error, False
    props.status = "importing the crowd"
    try:
        coll, info = scene_import.import_crowd(context, a.crowd_dir, a.name)
    except (RuntimeError, ValueError) as e:
        props.status = "failed: %s" % e
        return 'ERROR', str(e), False
    coll["gpdm_model"] = a.model
    coll["gpdm_learned"] = int(a.learned)   # 1: learned in this run, 0: reused
    props.progress = 100.0
    fps = context.scene.render.fps
    msg = ("%d agents, %d frames at %d fps, in collection '%s' (%s)"
           % (info["agent_count"], info["frames"], fps, coll.name, a.run_dir))
    props.status = "done: %d agents x %d frames in '%s'" % (info["agent_count"], info["frames"], coll.name)
    if a.run.warnings:
        return 'WARNING', "crowd made with a warning: %s" % a.run.warnings[-1], True
    return 'INFO', "gpdm crowd: " + msg, True


def _redraw(context, every_area=False):
    """The panel (3D Views) while running; every area (outliner, timeline) at the end."""
    for window in context.window_manager.windows:
        for area in window.screen.areas:
            if every_area or area.type == 'VIEW_3D':
                area.tag_redraw()


class GPDM_OT_crowd_run(bpy.types.Operator):
    """Learn a GPDM of the source motion and add a crowd of agents that move like it"""
    bl_idname = "gpdm.crowd_run"
    bl_label = "Make Crowd"
    bl_options = {'REGISTER'}

    wait: BoolProperty(name="Wait", default=False, options={'SKIP_SAVE'},
                       description="Block until gpdm is done (scripts, background mode)")

    _timer = None

    @classmethod
    def poll(cls, context):
        return ACTIVE is None

    def execute(self, context):
        global ACTIVE
        try:
            ACTIVE = prepare(context)
        except (ValueError, RuntimeError, OSError) as e:
            context.scene.gpdm_crowd.status = "failed: %s" % e
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        if self.wait or context.window is None:
            result = None
            while result is None:
                result = step(context)
                if result is None:
                    time.sleep(0.05)
            return self._report(result)
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.2, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0, 100)
        return {'RUNNING_MODAL'}

    def modal(self, context, event):
        if event.type != 'TIMER':   # any timer tick polls: a poll costs next to nothing
            return {'PASS_THROUGH'}
        result = step(context)
        context.window_manager.progress_update(context.scene.gpdm_crowd.progress)
        _redraw(context)
        if result is None:
            return {'PASS_THROUGH'}
        self._end(context)
        if result[2]:
            bpy.ops.ed.undo_push(message="gpdm crowd")
        return self._report(result)

    def cancel(self, context):
        # Blender ends the modal operator (a file is loaded, the window closes): stop gpdm too.
        global ACTIVE
        if ACTIVE is not None:
            ACTIVE.run.cancel()
            ACTIVE.run.wait()
            ACTIVE = None
        self._end(context)

    def _end(self, context):
        wm = context.window_manager
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
            self._timer = None
        wm.progress_end()
        _redraw(context, every_area=True)

    def _report(self, result):
        level, msg, imported = result
        self.report({level}, msg)
        return {'FINISHED'} if imported else {'CANCELLED'}


class GPDM_OT_crowd_cancel(bpy.types.Operator):
    """Stop the running gpdm command (nothing is imported)"""
    bl_idname = "gpdm.crowd_cancel"
    bl_label = "Cancel"

    @classmethod
    def poll(cls, context):
        return ACTIVE is not None

    def execute(self, context):
        ACTIVE.run.cancel()
        context.scene.gpdm_crowd.status = "cancelling"
        return {'FINISHED'}


class GPDM_OT_check_gpdm(bpy.types.Operator):
    """Run 'gpdm --version' with the configured executable"""
    bl_idname = "gpdm.check_gpdm"
    bl_label = "Check gpdm"

    def execute(self, context):
        pref = settings.preferences(context).gpdm_path
        gpdm, err = runner.find_gpdm(bpy.path.abspath(pref) if pref else "")
        if err:
            self.report({'ERROR'}, err)
            return {'CANCELLED'}
        try:
            version = runner.gpdm_version(gpdm)
        except RuntimeError as e:
            self.report({'ERROR'}, str(e))
            return {'CANCELLED'}
        self.report({'INFO'}, "%s (%s)" % (version, gpdm))
        return {'FINISHED'}


class GPDM_OT_pick_bvh(bpy.types.Operator, ImportHelper):
    """Choose the BVH clip the crowd learns from"""
    bl_idname = "gpdm.pick_bvh"
    bl_label = "Choose BVH"

    filename_ext = ".bvh"
    filter_glob: StringProperty(default="*.bvh", options={'HIDDEN'})

    def execute(self, context):
        props = context.scene.gpdm_crowd
        props.bvh_path = self.filepath
        props.source = 'BVH'
        return {'FINISHED'}


classes = (GPDM_OT_crowd_run, GPDM_OT_crowd_cancel, GPDM_OT_check_gpdm, GPDM_OT_pick_bvh)


def stop_active():
    """On unregister: no gpdm left running behind a removed add-on."""
    global ACTIVE
    if ACTIVE is not None:
        ACTIVE.run.cancel()
        ACTIVE.run.wait()
        ACTIVE = None
