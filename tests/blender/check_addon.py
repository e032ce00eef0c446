# Headless checks of the Blender add-on (addons/gpdm_crowd), run by tests/cli_blender_addon.sh:
#   blender -b --factory-startup --python-exit-code 1 --python tests/blender/check_addon.py -- \
#       --zip ADDON.zip --gpdm GPDM --bvh CLIP.bvh --work DIR --version X.Y.Z
# BLENDER_USER_SCRIPTS / BLENDER_USER_CONFIG must point into a temporary folder (the add-on
# is installed there, never under ~). Checks, each printed "ok: ..." or "FAIL: ...", then
# "N passed, M failed" (the shell test requires that line):
#   1. install from the zip + enable; bl_info; the panel's draw code (every property,
#      operator and icon it names exists) for each source, idle and running;
#   2. the gpdm path preference and Check gpdm (good and bad path);
#   3. a crowd from a BVH file (3 agents, small learn/HMC settings, Make Crowd with wait=True):
#      progress 100 %, a new collection named after the run holding the agents (N armatures,
#      each with its action: scene.gltf has one skin per agent), scene fps and frame range
#      from crowd.json, the imported keys ending on the last frame; a second seed reuses the
#      model;
#   4. the runner alone on learn + crowd: progress rises monotonically through many values to
#      1, with learning and sampling status lines; cancel stops a long learn (no model);
#   5. the operator pumped like its modal timer, then the Cancel operator: nothing imported;
#   6. errors: a bad gpdm path, a corrupt BVH, a crowd setting gpdm refuses, a missing BVH,
#      no armature: an error report with gpdm's one line, status "failed", nothing imported;
#   7. the active armature's action (the clip imported with Blender's BVH importer): the
#      exported BVH is y up and its forward kinematics match the clip (and a turned armature
#      gives the turned clip), then a crowd from it with -T 40 and the line layout.
import builtins
import contextlib
import json
import math
import os
import re
import subprocess
import sys
import time

import bpy
from mathutils import Matrix

argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
opt = {}
for i in range(0, len(argv) - 1, 2):
    opt[argv[i].lstrip("-")] = argv[i + 1]
for key in ("zip", "gpdm", "bvh", "work", "version"):
    if key not in opt:
        print("blender: check_addon.py needs --%s" % key)
        sys.exit(2)
WORK = opt["work"]
T_START = time.time()

passed = failed = 0


def check(cond, what):
    global passed, failed
    if cond:
        passed += 1
        print("ok: " + what)
    else:
        failed += 1
        print("FAIL: " + what)
    return cond


def section(title):
    print("blender: %s (at %.1f s)" % (title, time.time() - T_START))


def run_op(op, **kw):
    """(result set, None) or (None, error text) of an operator call."""
    try:
        return op(**kw), None
    except RuntimeError as e:
        return None, str(e)


@contextlib.contextmanager
def open_without_U():
    """Blender 3.4's BVH importer opens with mode 'rU', which Python 3.11 refuses."""
    real = builtins.open

    def patched(file, mode="r", *a, **k):
        return real(file, mode.replace("U", "") if isinstance(mode, str) else mode, *a, **k)
    builtins.open = patched
    try:
        yield
    finally:
        builtins.open = real


def snapshot():
    return set(bpy.data.objects), set(bpy.data.collections)


# ---- 1. install, bl_info, panel --------------------------------------------------------
section("1. install, bl_info, panel")
user_scripts = os.environ.get("BLENDER_USER_SCRIPTS", "")
check(user_scripts.startswith(WORK) or user_scripts.startswith(os.path.dirname(WORK)),
      "BLENDER_USER_SCRIPTS is a temporary folder (%s)" % user_scripts)
r, err = run_op(bpy.ops.preferences.addon_install, overwrite=True, filepath=opt["zip"])
check(r == {'FINISHED'}, "addon_install from %s (%s)" % (opt["zip"], err or r))
r, err = run_op(bpy.ops.preferences.addon_enable, module="gpdm_crowd")
check(r == {'FINISHED'}, "addon_enable gpdm_crowd (%s)" % (err or r))
import gpdm_crowd  # noqa: E402
from gpdm_crowd import bvh_axes, operators, panel, runner, scene_import  # noqa: E402
check(os.path.realpath(gpdm_crowd.__file__).startswith(os.path.realpath(user_scripts)),
      "the add-on runs from the installed copy (%s)" % gpdm_crowd.__file__)
bi = gpdm_crowd.bl_info
check(bi["blender"] == (3, 4, 0) and bi["category"] == "Animation",
      "bl_info: blender %s, category %s" % (bi["blender"], bi["category"]))
check(".".join(map(str, bi["version"])) == opt["version"],
      "bl_info version %s = the project's %s" % (bi["version"], opt["version"]))
check(panel.GPDM_PT_crowd.bl_category == "gpdm" and panel.GPDM_PT_crowd.bl_space_type == 'VIEW_3D'
      and panel.GPDM_PT_crowd.bl_region_type == 'UI', "panel in the 3D View sidebar, tab gpdm")
check(all(hasattr(bpy.types, c.__name__) for c in panel.classes + operators.classes),
      "panels and operators registered")

ICONS = set(bpy.types.UILayout.bl_rna.functions["label"].parameters["icon"].enum_items.keys())


class FakeLayout:
    """Stands in for UILayout in background mode: records what draw() asks for and checks
    that every property, operator and icon exists."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = self.use_property_decorate = self.enabled = True

    def _icon(self, kw):
        if "icon" in kw and kw["icon"] not in ICONS:
            self.log.append("bad icon %s" % kw["icon"])

    def column(self, **kw):
        return self

    row = box = column

    def separator(self, **kw):
        pass

    def prop(self, data, name, **kw):
        self._icon(kw)
        if name not in data.bl_rna.properties:
            self.log.append("no property %s" % name)
        self.log.append("prop " + name)

    def operator(self, idname, **kw):
        self._icon(kw)
        mod, op = idname.split(".")
        if not hasattr(getattr(bpy.ops, mod), op) or getattr(getattr(bpy.ops, mod), op).idname() == "":
            self.log.append("no operator %s" % idname)
        self.log.append("operator " + idname)

    def label(self, text="", **kw):
        self._icon(kw)
        self.log.append("label " + text)


def draw_panel(cls):
    log = []
    fake = type("P", (), {})()
    fake.layout = FakeLayout(log)
    cls.draw(fake, bpy.context)
    return log


props = bpy.context.scene.gpdm_crowd
for src in ('BVH', 'ACTION', 'MODEL'):
    props.source = src
    log = draw_panel(panel.GPDM_PT_crowd) + draw_panel(panel.GPDM_PT_crowd_advanced)
    bad = [l for l in log if l.startswith(("no ", "bad "))]
    check(not bad and "operator gpdm.crowd_run" in log,
          "panel draws for source %s (%d items%s)" % (src, len(log), "; " + ", ".join(bad) if bad else ""))
props.source = 'BVH'
operators.ACTIVE = operators.ActiveRun(runner.GpdmRun([]), "x", WORK, WORK, "", False)
log = draw_panel(panel.GPDM_PT_crowd)
operators.ACTIVE = None
check("operator gpdm.crowd_cancel" in log and "prop progress" in log and "operator gpdm.crowd_run" not in log,
      "while running the panel shows progress and Cancel instead of Make Crowd")

# ---- 2. preference, Check gpdm ---------------------------------------------------------
section("2. preference, Check gpdm")
prefs = bpy.context.preferences.addons["gpdm_crowd"].preferences
prefs.gpdm_path = os.path.join(WORK, "no-such-dir", "gpdm")
r, err = run_op(bpy.ops.gpdm.check_gpdm)
check(r is None and err and "cannot run gpdm" in err, "Check gpdm on a bad path: %s" % (err or r).strip())
saved_env = {k: os.environ.get(k) for k in ("GPDM_BIN", "PATH")}
prefs.gpdm_path = ""
os.environ["GPDM_BIN"] = opt["gpdm"]
r, err = run_op(bpy.ops.gpdm.check_gpdm)
check(r == {'FINISHED'}, "empty preference: Check gpdm uses GPDM_BIN (%s)" % (err or r))
del os.environ["GPDM_BIN"]
os.environ["PATH"] = os.path.join(WORK, "empty-path")
r, err = run_op(bpy.ops.gpdm.check_gpdm)
check(r is None and "no gpdm executable" in (err or ""),
      "no preference, no GPDM_BIN, no gpdm on PATH: %s" % (err or r).strip())
for k, v in saved_env.items():
    if v is None:
        os.environ.pop(k, None)
    else:
        os.environ[k] = v
prefs.gpdm_path = opt["gpdm"]
r, err = run_op(bpy.ops.gpdm.check_gpdm)
check(r == {'FINISHED'}, "Check gpdm on $GPDM (%s)" % (err or r))

# ---- 3. a crowd from a BVH file ---------------------------------------------------------
section("3. a crowd from a BVH file")
RUNS = os.path.join(WORK, "runs")
N = 3


def small(p, **over):
    p.agents, p.subsample, p.learn_iters, p.warmup, p.hmc_iters = N, 8, 30, 10, 5
    p.frames, p.layout, p.seed, p.output_dir, p.previews = 0, 'grid', 1, RUNS, False
    p.learn_extra = p.crowd_extra = ""
    for k, v in over.items():
        setattr(p, k, v)


def gltf_skins(crowd_dir):
    with open(os.path.join(crowd_dir, "scene.gltf"), encoding="utf-8") as f:
        return len(json.load(f).get("skins", []))


def check_crowd(coll, n, frames_expected, what):
    """The imported crowd in coll against its crowd.json."""
    crowd_dir = coll["gpdm_crowd_dir"]
    with open(os.path.join(crowd_dir, "crowd.json"), encoding="utf-8") as f:
        m = json.load(f)
    objs = list(coll.all_objects)
    skins = gltf_skins(crowd_dir)
    arms = [o for o in objs if o.type == 'ARMATURE']
    acted = [o for o in arms if o.animation_data and o.animation_data.action]
    check(len(arms) == n and skins == n and len(acted) == n,
          "%s: %d armatures, %d with an action (scene.gltf has %d skins), want %d"
          % (what, len(arms), len(acted), skins, n))
    check(m["agent_count"] == n and len(m["agents"]) == n, "%s: crowd.json has %d agents" % (what, m["agent_count"]))
    sc = bpy.context.scene
    fps = round(1.0 / m["frame_time"])
    check(sc.render.fps == fps and sc.render.fps_base == 1.0,
          "%s: scene fps %d / %g = the crowd's %g" % (what, sc.render.fps, sc.render.fps_base, m["fps"]))
    check(m["frames"] == frames_expected and sc.frame_start == 0 and sc.frame_end == m["frames"] - 1,
          "%s: frame range %d..%d for %d frames (want %d)" % (what, sc.frame_start, sc.frame_end,
                                                              m["frames"], frames_expected))
    ends = []
    for o in objs:
        ad = o.animation_data
        if ad and ad.action:
            ends.append(ad.action.frame_range[1])
    check(ends and all(abs(e - sc.frame_end) < 0.01 for e in ends),
          "%s: %d animated objects, their keys end on frame %s" % (what, len(ends),
                                                                  sorted(set(round(e, 3) for e in ends))[:3]))
    sc.frame_set(0)
    roots = [a.matrix_world @ a.pose.bones[0].head for a in arms if a.pose and a.pose.bones]
    closest = min([(p - q).length for i, p in enumerate(roots) for q in roots[i + 1:]] or [0.0])
    check(len(roots) == n and closest >= 0.9 * m["placement"]["min_distance_m"],
          "%s: agents stand apart at frame 0 (closest roots %.2f m, minimum %.2f m)"
          % (what, closest, m["placement"]["min_distance_m"]))
    check(all(set(o.users_collection) == {coll} for o in objs),
          "%s: every imported object is in collection '%s' only" % (what, coll.name))
    return m


with open(opt["bvh"], encoding="utf-8") as f:
    text = f.read()
orig = bvh_axes.parse(text)
# gpdm crowd's default for a clip that is not cyclic: the clip's frames at --subsample 8, less
# a leading rest pose gpdm learn leaves out (mocap.h LEAD REST; bvh/10_01.bvh: 4 frames), as
# gpdm info counts it on the same file
_info = json.loads(subprocess.run([opt["gpdm"], "info", "--json", opt["bvh"]], check=True,
                                  capture_output=True, text=True).stdout)
LEAD = _info.get("lead_rest_frames", 0)
CLIP_FRAMES = (len(orig.frames) - LEAD + 7) // 8

small(props, source='BVH', bvh_path=opt["bvh"])
t0 = time.time()
r, err = run_op(bpy.ops.gpdm.crowd_run, wait=True)
check(r == {'FINISHED'}, "Make Crowd from %s: %s (%.1f s)" % (opt["bvh"], err or r, time.time() - t0))
check(props.progress == 100.0 and props.status.startswith("done"),
      "progress %.0f %%, status '%s'" % (props.progress, props.status))
stem = os.path.splitext(os.path.basename(opt["bvh"]))[0]
coll1 = bpy.data.collections.get("%s_n%d_s1" % (stem, N))
check(coll1 is not None and coll1.name in bpy.context.scene.collection.children,
      "collection %s_n%d_s1 in the scene" % (stem, N))
if coll1 is not None:
    check_crowd(coll1, N, CLIP_FRAMES, "BVH run")
    check(coll1.get("gpdm_learned") == 1, "BVH run: learned a model")
    with open(os.path.join(props.last_run_dir, "gpdm.log"), encoding="utf-8") as f:
        log = f.read()
    check(" learn -m " in log and "--iters 30" in log and "--subsample 8" in log and " crowd " in log
          and "-n 3" in log and "--no-previews" in log, "gpdm.log has the learn and crowd commands")

# same clip, new seed: the model is reused, the first crowd stays
props.seed = 2
r, err = run_op(bpy.ops.gpdm.crowd_run, wait=True)
coll2 = bpy.data.collections.get("%s_n%d_s2" % (stem, N))
check(r == {'FINISHED'} and coll2 is not None and coll2.get("gpdm_learned") == 0
      and coll2["gpdm_model"] == (coll1 or {}).get("gpdm_model"),
      "second seed: reused model %s (%s)" % (coll2 and coll2.get("gpdm_model"), err or r))
check(coll1 is not None and len(coll1.all_objects) > 0 and coll2 is not None
      and not set(coll1.all_objects) & set(coll2.all_objects), "the first crowd is left as it was")

# ---- 4. the runner alone: progress, cancel ----------------------------------------------
section("4. the runner alone: progress, cancel")
gpdm = opt["gpdm"]
rdir = os.path.join(WORK, "runner")
os.makedirs(rdir, exist_ok=True)
seen = []
run = runner.GpdmRun([runner.learn_step(gpdm, opt["bvh"], os.path.join(rdir, "m.gpdm"), 40, 8),
                      runner.crowd_step(gpdm, os.path.join(rdir, "m.gpdm"), os.path.join(rdir, "c"), 2,
                                        warmup=8, iters=6, pool=0),
                      runner.crowd_step(gpdm, os.path.join(rdir, "m.gpdm"), os.path.join(rdir, "cp"), 2,
                                        warmup=8, iters=6, pool=2)],
                     os.path.join(rdir, "log"))
state = run.wait(interval=0.01, timeout=300, on_poll=lambda r: seen.append((r.fraction, r.status)))
fr = [f for f, _ in seen]
mid = sorted(set(f for f in fr if 0 < f < 1))
check(state == 'DONE' and fr[-1] == 1.0, "runner: learn + crowd done (%s, %s)" % (state, run.error))
check(all(b >= a for a, b in zip(fr, fr[1:])), "runner: progress never goes back")
check(len(mid) >= 10, "runner: %d distinct progress values between 0 and 1" % len(mid))
learn_top = max([f for f, st in seen if st.startswith("learning")] or [0.0])
check(0.25 <= learn_top <= 0.5, "runner: learning moves the bar to %.2f of its half" % learn_top)
statuses = set(s for _, s in seen)
check(any(re.match(r"learning \d+/40  L -?[0-9.e+]+$", s) for s in statuses),
      "runner: learning status lines (iteration, objective)")
check(any(re.match(r"warm-up \d/8  accept [0-9.]+", s) for s in statuses)
      and any(re.match(r"sampling 6/6  accept [0-9.]+", s) for s in statuses),
      "runner: sampling status lines (warm-up, iteration, acceptance)")
# the pooled warm-up (gpdm crowd's default): 2 pilots, 8 warm-up + 2 sampling iterations
check(any(re.match(r"pooled warm-up \d+/10  accept [0-9.]+", s) for s in statuses),
      "runner: pooled warm-up status lines")

run = runner.GpdmRun([runner.learn_step(gpdm, opt["bvh"], os.path.join(rdir, "long.gpdm"), 100000, 2)],
                     os.path.join(rdir, "long.log"), kill_after=60)
t0 = time.time()
while run.poll() and run.fraction == 0 and time.time() - t0 < 120:
    time.sleep(0.01)
run.cancel()
state = run.wait(interval=0.01)
with open(os.path.join(rdir, "long.log"), encoding="utf-8") as f:
    long_log = f.read()
check(state == 'CANCELLED' and run._proc is None and not os.path.exists(os.path.join(rdir, "long.gpdm"))
      and "[gpdm learn exit status 143]" in long_log,
      "runner: cancel stops a long learn by SIGTERM (gpdm exits 143) after %.1f s (%s), no model written"
      % (time.time() - t0, state))

# ---- 5. the operator pumped like its modal timer, then Cancel ----------------------------
section("5. the operator pumped like its modal timer, then Cancel")
small(props, source='BVH', bvh_path=opt["bvh"], learn_iters=100000, subsample=2, seed=5)
before_objs, before_colls = snapshot()
operators.ACTIVE = operators.prepare(bpy.context)
pumped_model = operators.ACTIVE.model
result = None
t0 = time.time()
while result is None and props.progress == 0 and time.time() - t0 < 120:
    result = operators.step(bpy.context)
    time.sleep(0.01)
check(result is None and props.progress > 0 and props.status.startswith("learning"),
      "pumped run: progress %.2f %%, status '%s'" % (props.progress, props.status))
r, err = run_op(bpy.ops.gpdm.crowd_run, wait=True)
check(r is None or r == {'CANCELLED'}, "Make Crowd is refused while a run is active (%s)" % (err or r))
r, err = run_op(bpy.ops.gpdm.crowd_cancel)
check(r == {'FINISHED'}, "Cancel operator (%s)" % (err or r))
while result is None:
    result = operators.step(bpy.context)
    time.sleep(0.01)
check(result[0] == 'WARNING' and "cancelled" in result[1] and not result[2] and operators.ACTIVE is None
      and props.status == "cancelled", "cancelled run: %s, status '%s'" % (result, props.status))
check(snapshot() == (before_objs, before_colls), "cancelled run imported nothing")
check(not os.path.exists(pumped_model) and not os.path.exists(pumped_model + ".ckpt"),
      "cancelled learn: no model and no checkpoint left in models/")

# ---- 6. errors ----------------------------------------------------------------------------
section("6. errors")
bad_bvh = os.path.join(WORK, "corrupt.bvh")
with open(bad_bvh, "w", encoding="utf-8") as f:
    f.write(text[:len(text.split("MOTION")[0]) // 2])


def expect_error(what, needle, **over):
    small(props, **over)
    before = snapshot()
    r, err = run_op(bpy.ops.gpdm.crowd_run, wait=True)
    msg = (err or "").strip().replace("Error: ", "", 1)
    check(r is None and needle in msg and props.status.startswith("failed"),
          "%s: error report '%s'" % (what, msg or r))
    check(snapshot() == before and operators.ACTIVE is None, "%s: nothing imported" % what)


prefs.gpdm_path = os.path.join(WORK, "no-such-dir", "gpdm")
expect_error("bad gpdm path", "cannot run gpdm at", source='BVH', bvh_path=opt["bvh"], seed=7)
prefs.gpdm_path = opt["gpdm"]
expect_error("corrupt BVH", "gpdm: %s:" % bad_bvh, source='BVH', bvh_path=bad_bvh, seed=8)
expect_error("frames gpdm refuses", "gpdm: crowd:", source='BVH', bvh_path=opt["bvh"], frames=100000, seed=9)
expect_error("missing BVH", "no BVH file", source='BVH', bvh_path=os.path.join(WORK, "nothing.bvh"))
bpy.context.view_layer.objects.active = None
expect_error("no armature", "not an armature", source='ACTION')

# ---- 7. the active armature's action -------------------------------------------------------
section("7. the active armature's action")
sc = bpy.context.scene
sc.render.fps = int(round(1.0 / orig.frame_time))
with open_without_U():
    r, err = run_op(bpy.ops.import_anim.bvh, filepath=opt["bvh"])
arm = bpy.context.view_layer.objects.active
check(r == {'FINISHED'} and arm is not None and arm.type == 'ARMATURE',
      "Blender's BVH importer (with open 'rU' patched) gave armature %s" % (arm and arm.name))
exp_path = os.path.join(WORK, "exported.bvh")


def fk_error(b, R, frames):
    worst = 0.0
    for k in frames:
        for p, q in zip(bvh_axes.positions(orig, k), bvh_axes.positions(b, k)):
            worst = max(worst, (R @ p - q).length)
    return worst


if arm is not None:
    nframes, ft = scene_import.export_action_bvh(bpy.context, arm, exp_path)
    with open(exp_path, encoding="utf-8") as f:
        ex = bvh_axes.parse(f.read())
    height = max(p.y for p in bvh_axes.positions(orig, 0)) - min(p.y for p in bvh_axes.positions(orig, 0))
    check(nframes == len(orig.frames) and abs(ft - orig.frame_time) < 1e-8,
          "exported the action's %d frames at %.9f s (clip: %d at %.9f)" % (nframes, ft, len(orig.frames),
                                                                            orig.frame_time))
    check([j.name for j in ex.joints] == [j.name for j in orig.joints], "exported joints = the clip's")
    pos_ch = [j.name for j in ex.joints if any(c.endswith("position") for c in j.channels)]
    check(pos_ch == [orig.joints[0].name], "only the root keeps position channels (%s)" % pos_ch)
    e = fk_error(ex, Matrix.Identity(3), (0, len(orig.frames) // 2, len(orig.frames) - 1))
    check(e < 1e-5 * height + 1e-4, "exported BVH is y up: joints within %.2g of the clip's (height %.3g)"
          % (e, height))
    arm.rotation_euler = (0.0, 0.0, math.pi / 2)
    bpy.context.view_layer.update()
    scene_import.export_action_bvh(bpy.context, arm, exp_path)
    with open(exp_path, encoding="utf-8") as f:
        ex = bvh_axes.parse(f.read())
    # 90 degrees about Blender's z (up) is 90 degrees about the BVH's y.
    e = fk_error(ex, Matrix.Rotation(math.pi / 2, 3, 'Y'), (0, len(orig.frames) - 1))
    check(e < 1e-5 * height + 1e-4, "a turned armature exports the turned clip (within %.2g)" % e)
    arm.rotation_euler = (0.0, 0.0, 0.0)
    bpy.context.view_layer.update()

    small(props, source='ACTION', frames=40, layout='line', seed=3)
    bpy.context.view_layer.objects.active = arm
    r, err = run_op(bpy.ops.gpdm.crowd_run, wait=True)
    action = arm.animation_data.action.name
    coll3 = bpy.data.collections.get("%s_n%d_s3" % (action, N))
    check(r == {'FINISHED'} and coll3 is not None and props.progress == 100.0,
          "Make Crowd from the active armature's action '%s' (%s)" % (action, err or r))
    if coll3 is not None:
        m3 = check_crowd(coll3, N, 40, "action run")
        check(m3["placement"]["layout"] == "line", "action run: layout %s" % m3["placement"]["layout"])
        check(os.path.isfile(os.path.join(props.last_run_dir, "source.bvh")),
              "action run: source.bvh kept in the run folder")
        check(arm.name in bpy.data.objects and coll3 not in arm.users_collection,
              "the source armature stays where it was")

print("blender: checks took %.1f s" % (time.time() - T_START))
print("%d passed, %d failed" % (passed, failed))
sys.exit(1 if failed else 0)
