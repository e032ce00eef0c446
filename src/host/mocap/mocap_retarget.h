/* mocap_retarget: motions of several skeletons in one pose vector. A GPDM of several clips
 * (learn.h) encodes every clip with ONE codec (pose.h) on ONE skeleton, the first motion's
 * (the model's skeleton); a clip recorded on another skeleton is first mapped onto it here.
 * Owner: retarget.
 *
 * WHEN TWO SKELETONS SHARE A POSE VECTOR (gpdm_retarget_check): a joint-angle channel means
 * the same rotation on both, so that copying it moves the same bone the same way. That needs
 *   - the same kind (ASF or BVH: rotation channels compose in opposite orders, and an ASF
 *     joint has its axis pre-rotation C, a BVH joint none),
 *   - the same joints: count, names (exact), order, parents, end sites,
 *   - the same channels per joint, in the same order,
 *   - the same pre-rotations C (ASF `axis`, every entry within GPDM_RETARGET_AXIS_TOL).
 * Bone lengths and rest directions (offsets), the root's rest position and the units may
 * differ: that is what differs between the CMU subjects (07.asf, 10.asf, 16.asf, 124.asf
 * share names, DOFs and axes to 1e-14 and differ in bone lengths and directions).
 *
 * THE MAPPING (gpdm_retarget_motion) of a motion on skeleton `clip` onto skeleton `model`:
 *   - every rotation channel is copied as it is: the same joint angles, so the pose is the
 *     clip's pose with the model's bones;
 *   - every translation channel (the root's; BVH joints with position channels too) is
 *     multiplied by s = h_model / h_clip, the ratio of the HIP HEIGHTS: h = the height of the
 *     root above the skeleton's lowest joint in the rest pose (all channels 0; y up), in
 *     file units. With the same joint angles every point of a leg moves relative to the root
 *     in proportion to the leg's size, so the root's path must scale the same way for a
 *     planted foot to stay planted: unscaled, a subject-10 walk on subject 7's shorter legs
 *     (hip heights 16.68 and 15.74 units, 0.94 and 0.89 m: s = 0.944) would make strides
 *     6 % longer than the legs reach, and the feet slide. The ratio is taken in file units,
 *     so it also converts units (a clip in inches onto a model in centimetres). When either
 *     hip height is not positive (a rest pose that does not stand on y), s is the ratio of
 *     the skeletons' sizes (the summed lengths of the joint offsets, root excluded), and 1
 *     when that is not positive either.
 *   - frame count and frame time are kept.
 * A clip on the model's own skeleton (or on one with the same offsets, within 1e-6
 * relative) gets s = 1 exactly and an exact copy.
 *
 * Errors: GPDM_ERR_MISMATCH (the skeletons do not share a pose vector: err->msg says what
 * differs, e.g. "joint 3 is 'ltibia', not 'lfemur'"; callers prefix the file names),
 * GPDM_ERR_INVALID (motion channels differ from its skeleton's), GPDM_ERR_NUMERIC
 * (non-finite motion value), GPDM_ERR_NOMEM. Ownership: *out is overwritten on entry (not
 * freed), zeroed on failure; the caller frees it with gpdm_motion_free. */
#ifndef GPDM_MOCAP_RETARGET_H
#define GPDM_MOCAP_RETARGET_H

#include <stddef.h>

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

#define GPDM_RETARGET_AXIS_TOL   1e-9 /* largest difference of a pre-rotation entry */
#define GPDM_RETARGET_OFFSET_TOL 1e-6 /* relative: offsets this close are the same skeleton */

/* 1 when a motion on `clip` can be written in the pose vector of `model` (see WHEN); else 0
 * and, when why is not NULL, one phrase into why (size n) saying the first difference. */
int gpdm_retarget_check(const gpdm_skel *model, const gpdm_skel *clip, char *why, size_t n);
/* 1 when the skeletons also have the same offsets (bone lengths and directions, the root's
 * rest position) within GPDM_RETARGET_OFFSET_TOL relative; assumes gpdm_retarget_check. */
int gpdm_retarget_same_shape(const gpdm_skel *model, const gpdm_skel *clip);
/* Hip height h of s (THE MAPPING), file units; 0 for an empty skeleton. */
double gpdm_retarget_hip_height(const gpdm_skel *s);
/* Sum of the lengths of the joint offsets, root excluded (file units). */
double gpdm_retarget_size(const gpdm_skel *s);
/* The translation scale s of THE MAPPING from `clip` to `model` (1 for the same shape). */
double gpdm_retarget_scale(const gpdm_skel *model, const gpdm_skel *clip);
/* Motion m on `clip` mapped onto `model` (THE MAPPING) into *out (OUT); *scale_out (may be
 * NULL) gets s. */
int gpdm_retarget_motion(const gpdm_skel *model, const gpdm_skel *clip, const gpdm_motion *m,
                         gpdm_motion *out /* OUT */, double *scale_out /* OUT, may be NULL */,
                         gpdm_err *err);

#endif
