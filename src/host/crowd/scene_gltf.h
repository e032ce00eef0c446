/* scene_gltf: writes several animated skeletons into one glTF 2.0 scene (Khronos glTF 2.0
 * specification), the crowd's combined scene file. Owner: crowd.
 *
 * WHY glTF 2.0. BVH holds one skeleton per file (a multi-character BVH is not standard), FBX
 * is proprietary and COLLADA is heavy and unevenly supported; glTF 2.0 is an open ISO/IEC
 * standard (12113:2022) with a JSON structure that Blender (File > Import > glTF 2.0),
 * three.js, Godot, Unity/Unreal importers and every web viewer open in one go, with any
 * number of node hierarchies and animations in one file.
 *
 * WHAT IS WRITTEN (gpdm_gltf_write_scene(path, ...)): PATH (JSON, .gltf) and its binary
 * buffer beside it (PATH with the extension replaced by .bin, referred to by its file
 * name), both atomically (the .bin first). Units metres, y up (glTF's own axes): give
 * skeletons in metres (gpdm_convert_to_bvh with scale = metres per unit).
 *   - one scene "crowd" whose root nodes are one group node per agent (its name), holding
 *     the agent's joint hierarchy: node "NAME:JOINT" per joint, translation = the joint's
 *     offset (the root: offset + its translation channels), rotation = the joint's local
 *     rotation L_j (mocap_skel.h) as a unit quaternion (x, y, z, w) - so glTF's
 *     world = parent * T * R gives exactly the skeleton's forward kinematics;
 *   - no skin: a "skin-free" skeleton. So that it shows up in any viewer, every bone
 *     (joint -> child) gets a static child node "NAME:JOINT.bone" of its parent joint with a
 *     thin octahedral bone mesh (opts.bone_width metres wide, the bone's length long), one
 *     mesh per agent sharing one vertex/index buffer, with the agent's colour (opts.bones 0:
 *     none);
 *   - ONE animation "crowd" with, per agent, a translation channel for the root and a
 *     rotation channel for every joint whose rotation changes, LINEAR samplers at the
 *     motion's frame times t_f = f * frame_time (one time accessor shared by all agents with
 *     the same frame count and frame time). Quaternion signs are kept continuous from frame
 *     to frame (q and -q are the same rotation; interpolation takes the short way).
 * Accessors are FLOAT (rotations, translations, times, positions) or UNSIGNED_SHORT
 * (indices), each with exact min/max of the stored values; bufferViews are 4-byte aligned.
 *
 * Errors: GPDM_ERR_INVALID (no agents, skeleton not BVH kind, motion/skeleton channel
 * mismatch, a joint name with characters that need escaping is fine - JSON escapes it),
 * GPDM_ERR_NUMERIC (non-finite value), GPDM_ERR_IO, GPDM_ERR_NOMEM. */
#ifndef GPDM_SCENE_GLTF_H
#define GPDM_SCENE_GLTF_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

typedef struct gpdm_gltf_agent {
    const gpdm_skel *skel;     /* BVH kind (C = identity), metres (borrowed) */
    const gpdm_motion *motion; /* on skel (borrowed) */
    const char *name;          /* group node name, unique in the scene (borrowed) */
    double rgb[3];             /* bone colour, 0..1 (linear baseColorFactor) */
} gpdm_gltf_agent;

typedef struct gpdm_gltf_opts {
    int bones;             /* 1 (default): bone meshes */
    double bone_width;     /* metres (default 0.04) */
    const char *generator; /* asset.generator (default "gpdm crowd") */
} gpdm_gltf_opts;
void gpdm_gltf_opts_init(gpdm_gltf_opts *o /* OUT */);

int gpdm_gltf_write_scene(const char *path, const gpdm_gltf_agent *agents, int n,
                          const gpdm_gltf_opts *o, gpdm_err *err);

/* Unit quaternion (x, y, z, w) of a rotation matrix (3x3 row-major, column vectors), w >= 0
 * unless prev (may be NULL) is given: then the sign closest to prev. */
void gpdm_gltf_quat_from_mat(const double R[9], const double *prev, double q[4] /* OUT */);

#endif
