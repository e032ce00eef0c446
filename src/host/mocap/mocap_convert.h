/* mocap_convert: turns a motion on any skeleton (ASF kind with pre-rotations C, or BVH kind)
 * into a BVH-kind skeleton + motion whose forward kinematics gives the same world joint
 * positions in every frame; and the Z-Y-X Euler decomposition it rests on. Owner: bvh.
 *
 * ASF source (kind GPDM_SKEL_ASF). Joint j of the output is joint j of the source: same
 * name, parent, is_end, and offset * scale (the source offsets are already in the
 * parent's rest frame, which is world-aligned, so they carry over unchanged; the root
 * offset is the ASF root position and becomes the BVH root OFFSET). Channels:
 *   root:                           Xposition Yposition Zposition Zrotation Yrotation Xrotation
 *   other joint with translation:   Xposition Yposition Zposition Zrotation Yrotation Xrotation
 *   every other non-end joint:      Zrotation Yrotation Xrotation
 *   end sites (is_end):             none (written as End Site)
 * Joints without channels in the ASF (CMU lhipjoint, rhipjoint) get the three rotation
 * channels too, always 0: many BVH readers (simple importers, some game tools) expect a
 * CHANNELS line with rotations on every JOINT, and 3 zero columns cost nothing.
 * Per frame, the output rotation of joint j is R = Rz Ry Rx = L_j, the source local
 * rotation C M C^T (gpdm_skel_joint_local), decomposed by gpdm_euler_zyx_from_mat with
 * the joint's previous frame as the reference, so angles are continuous over time (no
 * +-180/360 flips, smooth through gimbal lock). Translations (root, or any joint's
 * translation channels) are copied times scale. FK of the output equals FK of the source
 * times scale to rounding (~1e-13 relative).
 *
 * BVH source (kind GPDM_SKEL_BVH): a copy of skeleton and motion with offsets and
 * position channels multiplied by scale (rotations and channel order unchanged).
 *
 * The output skeleton has kind GPDM_SKEL_BVH, C = identity, length_unit 1, the source's
 * name and source path; the motion has the source frame count and frame time.
 *
 * Errors: GPDM_ERR_INVALID (scale not finite and > 0, empty skeleton, parent not before
 * child, end site with channels), GPDM_ERR_MISMATCH (motion nchan differs from the
 * skeleton's), GPDM_ERR_NUMERIC (non-finite value in the motion), GPDM_ERR_NOMEM.
 * *bvh_out and *m_out are overwritten (not freed) on entry, zeroed on failure; on success
 * the caller frees them with gpdm_skel_free / gpdm_motion_free. */
#ifndef GPDM_MOCAP_CONVERT_H
#define GPDM_MOCAP_CONVERT_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

int gpdm_convert_to_bvh(const gpdm_skel *src, const gpdm_motion *m, double scale,
                        gpdm_skel *bvh_out /* OUT */, gpdm_motion *m_out /* OUT */,
                        gpdm_err *err);

/* Euler angles (degrees) deg = (z, y, x) with R = Rz(z) Ry(y) Rx(x), the rotation of BVH
 * channels "Zrotation Yrotation Xrotation" (= gpdm_euler_to_mat("ZYX", deg, 0, R)).
 * R must be a rotation matrix (3x3 row-major, column vectors). Of the equivalent angle
 * triples (two branches, y and 180 - y, each angle + k*360, and in gimbal lock |y| = 90 a
 * whole family with only z - x or z + x fixed) it returns the one closest (least squares)
 * to prev_deg, or to (0, 0, 0) when prev_deg is NULL. Reconstruction error is at the
 * rounding level (~1e-15) everywhere, gimbal lock included. */
void gpdm_euler_zyx_from_mat(const double R[9], const double prev_deg[3] /* may be NULL */,
                             double deg_out[3] /* OUT */);

#endif
