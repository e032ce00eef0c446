# SPDX-License-Identifier: MIT
"""A BVH file re-expressed in other axes, for gpdm (which reads BVH as y up).

Blender's BVH exporter (bpy.ops.export_anim.bvh) writes the armature in armature space, and
that is Blender's z-up space for an armature built in Blender or brought in by Blender's own
BVH importer (it bakes its y-up-to-z-up turn into the bones). gpdm, like the BVH convention,
takes +y as up. rewrite() applies a fixed rotation R to the whole file:

    every OFFSET o and every position channel p   ->  R o, R p
    every joint rotation Q (from its Euler channels) ->  R Q R^T, in the joint's own order

which is the same motion seen in the rotated frame: with F the forward kinematics of the file,
the new file's joint positions are R F (exact up to float32 rounding in mathutils).
Position channels: Blender's exporter writes them absolute (a joint's channel holds its
whole offset from the parent, the root's its whole position, and the root's OFFSET is its rest
head besides), gpdm adds them to the OFFSET (mocap_skel.c gpdm_skel_fk). The new file says the
same in both readings: the root's OFFSET is 0 and its channels its position; a non-root joint
keeps position channels, as the change from its OFFSET, only when they ever differ from it
(the exporter writes 6 channels for every bone that is not connected to its parent, so a clip
imported from a 3-channel BVH comes back with 40-odd constant ones, all dropped here).

Only the layout the exporter writes is accepted: per joint 0 or 3 position channels and 0 or
3 rotation channels; anything else raises ValueError. Uses mathutils (Blender's math module).
"""

import math

from mathutils import Euler, Matrix, Vector

# Blender (z up, -y forward) -> glTF/BVH convention (y up, +z forward): (x, y, z) -> (x, z, -y).
BLENDER_TO_YUP = Matrix(((1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, -1.0, 0.0)))

POS_NAMES = ("Xposition", "Yposition", "Zposition")
ROT_NAMES = ("Xrotation", "Yrotation", "Zrotation")


class Joint:
    def __init__(self, name, parent, kind):
        self.name = name
        self.parent = parent          # index into the joint list, -1 for a root
        self.kind = kind              # 'ROOT', 'JOINT' or 'End'
        self.offset = Vector((0.0, 0.0, 0.0))
        self.channels = []
        self.first = 0                # column of its first channel in a motion line


class Bvh:
    def __init__(self):
        self.joints = []
        self.frame_time = 0.0
        self.frames = []              # list of lists of floats, one per frame


def parse(text):
    """A Bvh from the text of a BVH file (ValueError with the line on a format error)."""
    lines = text.splitlines()
    b = Bvh()
    stack = []
    i = 0
    col = 0

    def fail(msg):
        raise ValueError("BVH line %d: %s" % (i + 1, msg))

    while i < len(lines) and not lines[i].strip():
        i += 1
    if i >= len(lines) or lines[i].strip() != "HIERARCHY":
        fail("expected HIERARCHY")
    i += 1
    while i < len(lines):
        tok = lines[i].split()
        if not tok:
            i += 1
            continue
        head = tok[0]
        if head in ("ROOT", "JOINT"):
            if len(tok) < 2:
                fail("%s without a name" % head)
            b.joints.append(Joint(" ".join(tok[1:]), stack[-1] if stack else -1, head))
        elif head == "End":
            b.joints.append(Joint(b.joints[stack[-1]].name + "_end" if stack else "end",
                                  stack[-1] if stack else -1, "End"))
        elif head == "{":
            if not b.joints:
                fail("'{' before a joint")
            stack.append(len(b.joints) - 1)
        elif head == "}":
            if not stack:
                fail("unbalanced '}'")
            stack.pop()
        elif head == "OFFSET":
            try:
                b.joints[stack[-1]].offset = Vector([float(v) for v in tok[1:4]])
            except (ValueError, IndexError):
                fail("bad OFFSET")
        elif head == "CHANNELS":
            j = b.joints[stack[-1]]
            j.channels = tok[2:]
            if len(j.channels) != int(tok[1]):
                fail("CHANNELS count does not match")
            j.first = col
            col += len(j.channels)
            pos = [c for c in j.channels if c in POS_NAMES]
            rot = [c for c in j.channels if c in ROT_NAMES]
            if len(pos) not in (0, 3) or len(rot) not in (0, 3) or len(pos) + len(rot) != len(j.channels):
                fail("unsupported channel layout for joint '%s': %s" % (j.name, " ".join(j.channels)))
        elif head == "MOTION":
            i += 1
            break
        else:
            fail("unexpected '%s'" % head)
        i += 1
    if stack:
        fail("unclosed joint")
    n = None
    while i < len(lines):
        s = lines[i].strip()
        i += 1
        if s.lower().startswith("frames:"):
            n = int(s.split(":", 1)[1])
        elif s.lower().startswith("frame time:"):
            b.frame_time = float(s.split(":", 1)[1])
            break
    if n is None or b.frame_time <= 0:
        fail("no Frames / Frame Time")
    for line in lines[i:]:
        if line.strip():
            vals = [float(v) for v in line.split()]
            if len(vals) != col:
                raise ValueError("BVH motion line has %d values, the hierarchy %d" % (len(vals), col))
            b.frames.append(vals)
    if len(b.frames) != n:
        raise ValueError("BVH says %d frames, has %d" % (n, len(b.frames)))
    return b


def _rot_order(channels):
    """'ZXY' for Zrotation Xrotation Yrotation (matrix Rz Rx Ry)."""
    return "".join(c[0] for c in channels if c in ROT_NAMES)


def joint_rotation(j, vals):
    """The joint's rotation matrix from a frame's values (degrees, the BVH channel order)."""
    order = _rot_order(j.channels)
    if not order:
        return Matrix.Identity(3)
    ang = {c[0]: math.radians(vals[j.first + k]) for k, c in enumerate(j.channels) if c in ROT_NAMES}
    # mathutils' Euler order names the axis applied first: BVH's Z X Y is Euler order 'YXZ'.
    return Euler((ang["X"], ang["Y"], ang["Z"]), order[::-1]).to_matrix()


def joint_position(j, vals):
    if not any(c in POS_NAMES for c in j.channels):
        return None
    p = {c[0]: vals[j.first + k] for k, c in enumerate(j.channels) if c in POS_NAMES}
    return Vector((p["X"], p["Y"], p["Z"]))


def rewrite(b, R, drop_tol=1e-5):
    """A new Bvh: b seen in axes rotated by R (3x3), constant non-root translations dropped.
    drop_tol is relative to the skeleton's largest offset."""
    R = Matrix(R).to_3x3()
    Rt = R.transposed()
    scale = max([1e-9] + [abs(v) for j in b.joints for v in j.offset])
    keep_pos = []
    for j in b.joints:
        has_pos = any(c in POS_NAMES for c in j.channels)
        if has_pos and j.parent >= 0:
            has_pos = any((joint_position(j, f) - j.offset).length > drop_tol * scale for f in b.frames)
        keep_pos.append(has_pos)
    out = Bvh()
    out.frame_time = b.frame_time
    col = 0
    for j, kp in zip(b.joints, keep_pos):
        n = Joint(j.name, j.parent, j.kind)
        n.offset = Vector((0.0, 0.0, 0.0)) if (kp and j.parent < 0) else R @ j.offset
        rot = [c for c in j.channels if c in ROT_NAMES]
        n.channels = (list(POS_NAMES) if kp else []) + rot
        n.first = col
        col += len(n.channels)
        out.joints.append(n)
    prev = [None] * len(b.joints)
    for f in b.frames:
        row = []
        for k, (j, kp) in enumerate(zip(b.joints, keep_pos)):
            if kp:
                p = joint_position(j, f)
                row.extend(R @ (p if j.parent < 0 else p - j.offset))
            order = _rot_order(j.channels)
            if order:
                q = R @ joint_rotation(j, f) @ Rt
                # compatible with the previous frame's angles: no 360-degree jumps
                e = q.to_euler(order[::-1], prev[k]) if prev[k] else q.to_euler(order[::-1])
                prev[k] = e
                row.extend(math.degrees(getattr(e, c.lower())) for c in order)
        out.frames.append(row)
    return out


def to_text(b):
    """The BVH text of b (tabs, %.6f like Blender's exporter; the frame time in full)."""
    kids = {}
    for k, j in enumerate(b.joints):
        kids.setdefault(j.parent, []).append(k)
    out = ["HIERARCHY"]

    def emit(k, depth):
        j = b.joints[k]
        ind = "\t" * depth
        out.append(ind + ("End Site" if j.kind == "End" else "%s %s" % (j.kind, j.name)))
        out.append(ind + "{")
        out.append(ind + "\tOFFSET %.6f %.6f %.6f" % tuple(j.offset))
        if j.kind != "End":
            out.append(ind + "\tCHANNELS %d%s" % (len(j.channels), "".join(" " + c for c in j.channels)))
        for c in kids.get(k, []):
            emit(c, depth + 1)
        out.append(ind + "}")

    for r in kids.get(-1, []):
        emit(r, 0)
    out.append("MOTION")
    out.append("Frames: %d" % len(b.frames))
    out.append("Frame Time: %.10g" % b.frame_time)
    for f in b.frames:
        out.append(" ".join("%.6f" % v for v in f))
    return "\n".join(out) + "\n"


def positions(b, frame):
    """World positions of every joint (End Sites included) at a frame, read as gpdm reads a
    BVH (a position channel adds to the OFFSET): forward kinematics, for checks and tests.
    Returns a list of Vectors in joint order."""
    world_r = [None] * len(b.joints)
    world_p = [None] * len(b.joints)
    vals = b.frames[frame]
    for k, j in enumerate(b.joints):
        t = joint_position(j, vals)
        local = j.offset + t if t is not None else j.offset
        if j.parent < 0:
            world_p[k] = local
            world_r[k] = joint_rotation(j, vals)
        else:
            pr = world_r[j.parent]
            world_p[k] = world_p[j.parent] + pr @ local
            world_r[k] = pr @ joint_rotation(j, vals)
    return world_p
