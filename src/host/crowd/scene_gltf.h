/* scene_gltf: writes several animated, skinned characters into one glTF 2.0 scene (Khronos
 * glTF 2.0 specification), the crowd's combined scene file. Owner: crowd.
 *
 * WHY glTF 2.0. BVH holds one skeleton per file (a multi-character BVH is not standard), FBX
 * is proprietary and COLLADA is heavy and unevenly supported; glTF 2.0 is an open ISO/IEC
 * standard (12113:2022) with a JSON structure that Blender (File > Import > glTF 2.0),
 * three.js, Godot, Unity/Unreal importers and every web viewer open in one go, with any
 * number of skinned characters and their animation in one file.
 *
 * WHAT IS WRITTEN (gpdm_gltf_write_scene(path, ...)): PATH (JSON, .gltf) and its binary
 * buffer beside it (PATH with the extension replaced by .bin, referred to by its file
 * name), both atomically (the .bin first). Units metres, y up (glTF's own axes): give
 * skeletons in metres (gpdm_convert_to_bvh with scale = metres per unit). Per agent NAME,
 * with J joints, J + 2 consecutive nodes:
 *   - a group node NAME (identity transform) whose one child is the root joint; importers
 *     make it the character: Blender's importer turns it into the Armature object NAME
 *     (the deepest common ancestor of the skin's joints that is not a joint), three.js into
 *     a Group holding the Bones;
 *   - J joint nodes "NAME:JOINT" in the skeleton's order (parents before children),
 *     translation = the joint's offset + its translation channels (the root: offset + its
 *     position), rotation = the joint's local rotation L_j (mocap_skel.h) as a unit
 *     quaternion (x, y, z, w), both at frame 0 - so glTF's world = parent * T * R is exactly
 *     the skeleton's forward kinematics (gpdm_skel_fk). Names are unique in the file: three.js
 *     binds animation tracks by node name;
 *   - a body node "NAME:body", a scene root (a skinned mesh's own transform is ignored by
 *     the specification, so it has none), with mesh = skin = the agent's index. Blender
 *     re-parents it under the Armature object with an Armature modifier and one vertex group
 *     per joint.
 * The skin of agent i: joints = its J joint nodes in skeleton order (parents precede
 * children), skeleton = its root joint, inverseBindMatrices = the inverse world matrices of
 * its joints in the BIND POSE: the skeleton's rest pose (every rotation channel 0, so every
 * L_j = I for a BVH skeleton) standing where the agent stands at frame 0 (translation channels
 * of frame 0, so a root at the agent's start position). That rest pose is the T/A pose of the
 * agent's own BVH file, which a TA retargeting an agent wants as the rest (Blender's importer
 * reconstructs its edit bones from these matrices); placing it at the agent's start keeps the
 * rest poses apart and on the floor (the BVH rest has the hips at y = 0, the legs below).
 * The body mesh: per bone (a joint k with a non-zero offset, from its parent p to k) one
 * octahedral limb in the bind pose, base at p, widest (opts.bone_width metres, at most half
 * the bone's length) a fifth of the way along, tip at k; its 6 vertices weighted 1.0 to joint
 * p (JOINTS_0 = (p, 0, 0, 0) UNSIGNED_BYTE, or UNSIGNED_SHORT past 256 joints; WEIGHTS_0 =
 * (1, 0, 0, 0) FLOAT: one influence of the four three.js and Blender read). No NORMAL: the
 * specification has viewers compute flat normals, which is how an octahedron should look. A
 * skeleton without any bone gets one marker limb (2 bone widths up from the root), and so does
 * a bone that translation channels shrink to nothing in the bind pose. One material per agent
 * (baseColorFactor = its colour). Agents on the same skeleton (the same gpdm_skel pointer)
 * share the JOINTS_0, WEIGHTS_0 and index accessors; POSITION and the inverse bind matrices
 * are per agent (they stand apart).
 *
 * ANIMATION LAYOUT: ONE animation "crowd" for the whole scene, with, per agent, a translation
 * channel for the root (and for any other joint whose translation channels move) and a
 * rotation channel for every joint whose rotation changes, LINEAR samplers at the motion's
 * frame times t_f = f * frame_time (one time accessor shared by all agents with the same
 * frame count and frame time). Quaternion signs are kept continuous from frame to frame (q
 * and -q are the same rotation; interpolation takes the short way). Why one and not one per
 * agent: Blender 3.4's importer makes one action per animated object and animation, named
 * "ANIMATION_OBJECT" (here "crowd_agent_003", holding all of that armature's bones), stashes
 * each in an NLA track named after the animation and then makes only the FIRST animation's
 * actions active; with one animation per agent only agent 0 would move after import, the
 * others' actions left in muted NLA tracks (checked on 3.4.1). With one animation every
 * armature plays, and a TA still gets one action per agent to retarget. three.js likewise
 * plays the whole crowd from one AnimationClip.
 *
 * FRAME RATE AND RANGE. glTF has no frame rate; it is written in scenes[0].extras:
 *   {"fps": 1 / frame_time of the first agent, "frame_time": seconds, "frames": the longest
 *    agent's frame count, "animation": "crowd"}
 * (three.js copies it to scene.userData, Blender's importer to custom properties of the
 * Blender scene). Frame f lies at time f * frame_time. Blender 3.4's importer sets neither the
 * scene's fps nor its frame range: it puts a key at frame t * scene.render.fps (whatever fps
 * the scene has) and leaves frame_start/frame_end alone (io_scene_gltf2/blender/imp/
 * gltf2_blender_animation_node.py). So an import script sets scene.render.fps = fps
 * (fps_base 1) BEFORE bpy.ops.import_scene.gltf, then frame_start = 0 and frame_end =
 * frames - 1: Blender frame f is then the motion's frame f (tests/blender/
 * check_gltf_import.py does it and checks the result). The root-level "extras" keep
 * {"units": "m", "up": "+y", "agents": n}.
 *
 * Accessors are FLOAT (rotations, translations, times, positions, weights, matrices),
 * UNSIGNED_BYTE/SHORT (joint indices) or UNSIGNED_SHORT/INT (triangle indices), each with
 * exact min/max of the stored values, each in its own bufferView (no byteStride, tightly
 * packed), every bufferView starting on a 4-byte boundary.
 *
 * Errors: GPDM_ERR_INVALID (no agents, skeleton not BVH kind, joints not parent-first,
 * motion/skeleton channel mismatch; a joint name with characters that need escaping is fine -
 * JSON escapes it), GPDM_ERR_NUMERIC (non-finite value), GPDM_ERR_IO, GPDM_ERR_NOMEM. */
#ifndef GPDM_SCENE_GLTF_H
#define GPDM_SCENE_GLTF_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

typedef struct gpdm_gltf_agent {
    const gpdm_skel *skel;     /* BVH kind (C = identity), metres (borrowed) */
    const gpdm_motion *motion; /* on skel (borrowed) */
    const char *name;          /* group node name, unique in the scene (borrowed) */
    double rgb[3];             /* body colour, 0..1 (linear baseColorFactor) */
} gpdm_gltf_agent;

typedef struct gpdm_gltf_opts {
    double bone_width;     /* limb width in metres (default 0.04) */
    const char *generator; /* asset.generator (default "gpdm crowd") */
} gpdm_gltf_opts;
void gpdm_gltf_opts_init(gpdm_gltf_opts *o /* OUT */);

int gpdm_gltf_write_scene(const char *path, const gpdm_gltf_agent *agents, int n,
                          const gpdm_gltf_opts *o, gpdm_err *err);

/* Unit quaternion (x, y, z, w) of a rotation matrix (3x3 row-major, column vectors), w >= 0
 * unless prev (may be NULL) is given: then the sign closest to prev. */
void gpdm_gltf_quat_from_mat(const double R[9], const double *prev, double q[4] /* OUT */);

/* The bind pose of an agent (see above): frame with every rotation channel of frame0 set to
 * 0 and its translation channels kept; out has s->nchan values. */
void gpdm_gltf_bind_frame(const gpdm_skel *s, const double *frame0, double *out /* OUT */);

#endif
