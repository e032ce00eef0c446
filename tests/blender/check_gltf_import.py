# Imports a crowd's scene.gltf into Blender and checks what Blender made of it. Run headless:
#
#   blender -b --factory-startup --python-exit-code 1 \
#       --python tests/blender/check_gltf_import.py -- CROWD_DIR [--agent K] [--tol M]
#
# CROWD_DIR is the output folder of `gpdm crowd` (crowd.json, scene.gltf, agents/*.bvh).
# The expectations come from crowd.json and the agents' BVH files, not from the glTF:
#   - one Armature object per agent (named as crowd.json's "node"), one bone per BVH joint
#     and End Site, and one action per armature, active after the import (all agents move);
#   - one skinned mesh per agent: a mesh object parented to its armature, with an Armature
#     modifier on it, a vertex group per bone and every vertex in exactly one group at 1.0;
#   - the scene's fps = crowd.json's fps, frame range 0 .. frames - 1, and every action's key
#     range the same;
#   - agent K's bone heads in the rest pose = forward kinematics (FK) of its BVH at the bind
#     pose (every rotation 0, the root where frame 0 puts it), and at the first, middle and
#     last frame = FK of its BVH at that frame, each within --tol metres (default 1e-5, 10
#     micrometres: the glTF holds floats and Blender computes in floats, about 1e-6 m on a
#     crowd a few metres across);
#   - agent K's evaluated (deformed) mesh at those frames = its rest vertices moved rigidly
#     with their bone, the bone's motion again from FK of the BVH.
# Coordinates: the glTF is y-up, Blender z-up; the importer maps glTF (x, y, z) to Blender
# (x, -z, y), so Blender (x, y, z) is glTF (x, z, -y). Units are metres in both.
#
# How the scene is imported (what an import script must do with Blender 3.4; see
# src/host/crowd/scene_gltf.h): its importer puts a key at frame t * scene.render.fps and
# sets neither the fps nor the frame range, so the fps is set from the glTF's
# scenes[0].extras.fps before importing, and the range from extras.frames after.
# Debian's Blender 3.4 importer uses numpy.bool, gone since numpy 1.24: restored here.
#
# Prints one "ok"/"FAIL" line per check, a line of counts and the import time, then
# "N passed, N failed". Exits 1 on any failure or error (with --python-exit-code 1 an
# uncaught exception exits 1 too).
import json
import math
import os
import sys
import time


def parse_args(argv):
    import argparse

    p = argparse.ArgumentParser(prog="check_gltf_import.py")
    p.add_argument("crowd_dir")
    p.add_argument("--agent", type=int, default=0, help="agent whose FK is checked")
    p.add_argument("--tol", type=float, default=1e-5, help="metres")
    return p.parse_args(argv)


# ---- BVH forward kinematics (the reference), glTF/BVH axes ------------------------------
def rot(axis, deg):
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return {"X": [[1, 0, 0], [0, c, -s], [0, s, c]], "Y": [[c, 0, s], [0, 1, 0], [-s, 0, c]],
            "Z": [[c, -s, 0], [s, c, 0], [0, 0, 1]]}[axis]


def mul(A, B):
    return [[sum(A[i][k] * B[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


def app(A, v):
    return [sum(A[i][k] * v[k] for k in range(3)) for i in range(3)]


def read_bvh(path):
    """joints (depth-first, End Sites included: name None) and frame rows"""
    tok = open(path).read().split()
    joints, stack, k = [], [], 1
    while tok[k] != "MOTION":
        t = tok[k]
        if t in ("ROOT", "JOINT"):
            joints.append({"name": tok[k + 1], "parent": stack[-1] if stack else -1, "ch": []})
            k += 2
        elif t == "End":
            joints.append({"name": None, "parent": stack[-1], "ch": []})
            k += 2
        elif t == "{":
            stack.append(len(joints) - 1)
            k += 1
        elif t == "}":
            stack.pop()
            k += 1
        elif t == "OFFSET":
            joints[-1]["off"] = [float(x) for x in tok[k + 1:k + 4]]
            k += 4
        elif t == "CHANNELS":
            n = int(tok[k + 1])
            joints[-1]["ch"] = tok[k + 2:k + 2 + n]
            k += 2 + n
        else:
            raise ValueError("%s: unexpected token %r" % (path, t))
    nf, ft = int(tok[k + 2]), float(tok[k + 5])
    nch = sum(len(j["ch"]) for j in joints)
    vals = [float(x) for x in tok[k + 6:]]
    if len(vals) != nf * nch:
        raise ValueError("%s: %d values, expected %d" % (path, len(vals), nf * nch))
    return joints, [vals[f * nch:(f + 1) * nch] for f in range(nf)], ft


def bvh_fk(joints, row, rest=False):
    """world positions and rotations of every joint for one frame row; rest: every rotation
    channel read as 0 (the bind pose)"""
    P, Q, c = [], [], 0
    for j in joints:
        R, tr = [[1, 0, 0], [0, 1, 0], [0, 0, 1]], [0.0, 0.0, 0.0]
        for ch in j["ch"]:
            if ch.endswith("position"):
                tr["XYZ".index(ch[0])] = row[c]
            elif not rest:
                R = mul(R, rot(ch[0], row[c]))
            c += 1
        v = [j["off"][i] + tr[i] for i in range(3)]
        if j["parent"] < 0:
            P.append(v)
            Q.append(R)
        else:
            pp, pq = P[j["parent"]], Q[j["parent"]]
            o = app(pq, v)
            P.append([pp[i] + o[i] for i in range(3)])
            Q.append(mul(pq, R))
    return P, Q


def to_gltf(v):
    """Blender (z up) -> glTF (y up)"""
    return [v[0], v[2], -v[1]]


class Checks:
    def __init__(self):
        self.passed = self.failed = 0

    def __call__(self, cond, what):
        if cond:
            self.passed += 1
            print("ok: " + what)
        else:
            self.failed += 1
            print("FAIL: " + what)
        return cond


# ---- the import -------------------------------------------------------------------------
def import_crowd(bpy, gltf_path):
    """imports the scene as an import script should: fps before, frame range after; returns
    (extras, seconds the import took)"""
    import numpy

    if "bool" not in vars(numpy):
        numpy.bool = bool  # Blender 3.4's importer still uses it; numpy >= 1.24 dropped it
    g = json.load(open(gltf_path))
    ex = g["scenes"][g.get("scene", 0)]["extras"]
    sc = bpy.context.scene
    sc.render.fps = int(round(ex["fps"]))
    sc.render.fps_base = 1.0
    sc.frame_start = 0
    t0 = time.time()
    bpy.ops.import_scene.gltf(filepath=gltf_path)
    dt = time.time() - t0
    # keys sit at t * fps: frames 0 .. frames - 1 when fps is a whole number, else the last key
    sc.frame_end = int(math.ceil((ex["frames"] - 1) * ex["frame_time"] * sc.render.fps - 1e-6))
    return ex, dt


def check_structure(bpy, crowd, bvh_joints, ok):
    sc = bpy.context.scene
    objs = list(sc.objects)
    arms = {o.name: o for o in objs if o.type == "ARMATURE"}
    names = [a["node"] for a in crowd["agents"]]
    ok(sorted(arms) == sorted(names),
       "%d armatures, named as the agents (%d)" % (len(arms), len(names)))
    nb = len(bvh_joints)
    ok(all(len(a.data.bones) == nb for a in arms.values()), "every armature has %d bones" % nb)
    skinned = []
    for o in objs:
        if o.type != "MESH":
            continue
        mods = [m for m in o.modifiers if m.type == "ARMATURE"]
        arm = o.parent
        if arm and arm.type == "ARMATURE" and len(mods) == 1 and mods[0].object == arm:
            skinned.append(o)
    ok(len(skinned) == len(names) and sorted(o.parent.name for o in skinned) == sorted(names),
       "%d skinned meshes, one per armature, each with an Armature modifier" % len(skinned))
    ok(len(objs) == 2 * len(names),
       "%d objects in all (an armature and a mesh per agent)" % len(objs))
    wbad = 0
    for o in skinned:
        bones = set(b.name for b in o.parent.data.bones)
        if not set(vg.name for vg in o.vertex_groups) <= bones:
            wbad += 1
        for v in o.data.vertices:
            if len(v.groups) != 1 or abs(v.groups[0].weight - 1) > 1e-6:
                wbad += 1
    ok(wbad == 0, "vertex groups are bones, every vertex in one group at weight 1 (%d bad)" % wbad)
    acts = list(bpy.data.actions)
    active = [a for a in arms.values() if a.animation_data and a.animation_data.action]
    ok(len(acts) == len(names) and len(active) == len(names),
       "%d actions, %d armatures with an active action (want %d each)" %
       (len(acts), len(active), len(names)))
    return arms, skinned


def check_time(bpy, crowd, bvh_ft, arms, ok):
    sc = bpy.context.scene
    T, fps = crowd["frames"], crowd["fps"]
    rate = sc.render.fps / sc.render.fps_base
    ok(abs(rate - fps) < 1e-6 * fps and abs(rate * bvh_ft - 1) < 1e-6,
       "scene fps %g = crowd fps %g = 1 / BVH frame time" % (rate, fps))
    ok(sc.frame_start == 0 and sc.frame_end == T - 1,
       "frame range %d..%d = 0..%d" % (sc.frame_start, sc.frame_end, T - 1))
    bad = [a.name for a in arms.values() if a.animation_data and a.animation_data.action and
           tuple(round(x, 6) for x in a.animation_data.action.frame_range) != (0, T - 1)]
    ok(not bad, "every action's keys span frames 0..%d (%s)" % (T - 1, ", ".join(bad[:3])))


def bone_names(gltf, agent_node):
    """Blender bone names of an agent in skeleton order: its skin's joint node names"""
    for sk in gltf["skins"]:
        if sk["name"] == agent_node:
            return [gltf["nodes"][j]["name"] for j in sk["joints"]]
    raise ValueError("no skin for " + agent_node)


def check_fk(bpy, arm, mesh, bones, bvh, tol, ok):
    joints, rows, _ = bvh
    sc = bpy.context.scene
    named = [(b, j["name"]) for b, j in zip(bones, joints) if j["name"]]
    ok(len(bones) == len(joints) and all(b.endswith(":" + n) for b, n in named),
       "%s: bones in BVH order (%d)" % (arm.name, len(bones)))
    M = arm.matrix_world
    P0, _ = bvh_fk(joints, rows[0], rest=True)
    err = max(abs(to_gltf(M @ arm.data.bones[b].head_local)[i] - P0[k][i])
              for k, b in enumerate(bones) for i in range(3))
    ok(err < tol, "%s: rest pose = BVH bind pose FK (max error %.2e m)" % (arm.name, err))
    # the rest vertices (glTF axes) and their bone
    gi = {vg.index: vg.name for vg in mesh.vertex_groups}
    bk = {b: k for k, b in enumerate(bones)}
    rest = [(to_gltf(mesh.matrix_world @ v.co), bk[gi[v.groups[0].group]])
            for v in mesh.data.vertices]
    T = len(rows)
    for f in (0, T // 2, T - 1):
        sc.frame_set(f)
        P, Q = bvh_fk(joints, rows[f])
        err = max(abs(to_gltf(M @ arm.pose.bones[b].head)[i] - P[k][i])
                  for k, b in enumerate(bones) for i in range(3))
        ok(err < tol, "%s frame %d: bone heads = BVH FK (max error %.2e m)" % (arm.name, f, err))
        dg = bpy.context.evaluated_depsgraph_get()
        ev = mesh.evaluated_get(dg)
        me = ev.to_mesh()
        verr, nv = 0.0, len(me.vertices)
        for (v0, k), v in zip(rest, me.vertices):
            want = [a + b for a, b in zip(app(Q[k], [v0[i] - P0[k][i] for i in range(3)]), P[k])]
            got = to_gltf(ev.matrix_world @ v.co)
            verr = max(verr, max(abs(got[i] - want[i]) for i in range(3)))
        ev.to_mesh_clear()
        ok(nv == len(rest) and verr < tol,
           "%s frame %d: %d deformed vertices = rigid with their bone (max error %.2e m)" %
           (mesh.name, f, nv, verr))


def main(argv):
    import bpy

    a = parse_args(argv)
    ok = Checks()
    crowd = json.load(open(os.path.join(a.crowd_dir, "crowd.json")))
    gltf_path = os.path.join(a.crowd_dir, crowd["scene"])
    gltf = json.load(open(gltf_path))
    ag = crowd["agents"][a.agent]
    bvh = read_bvh(os.path.join(a.crowd_dir, ag["file"]))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    _, dt = import_crowd(bpy, gltf_path)
    arms, skinned = check_structure(bpy, crowd, bvh[0], ok)
    print("blender: %d objects, %d armatures, %d meshes, %d actions; import %.2f s" %
          (len(bpy.context.scene.objects), len(arms), len(bpy.data.meshes),
           len(bpy.data.actions), dt))
    check_time(bpy, crowd, bvh[2], arms, ok)
    arm = arms.get(ag["node"])
    mesh = [o for o in skinned if o.parent == arm]
    if ok(arm is not None and len(mesh) == 1,
          "agent %d (%s) has an armature and a mesh" % (a.agent, ag["node"])):
        check_fk(bpy, arm, mesh[0], bone_names(gltf, ag["node"]), bvh, a.tol, ok)
    print("%d passed, %d failed" % (ok.passed, ok.failed))
    return 1 if ok.failed else 0


if __name__ == "__main__":
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    try:
        rc = main(argv)
    except Exception as e:  # noqa: BLE001 - any error is a failed check
        import traceback

        traceback.print_exc()
        print("FAIL: %s: %s" % (type(e).__name__, e))
        rc = 1
    sys.stdout.flush()
    sys.exit(rc)
