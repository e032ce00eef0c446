/* mocap_asf: reads an Acclaim ASF skeleton file into the gpdm_skel model (mocap_skel.h).
 * Owner: asf.
 *
 * Sections understood: :version :name :units (mass, length, angle deg|rad) :documentation
 * :root (order, axis, position, orientation) :bonedata (begin ... end blocks: id, name,
 * direction, length, axis A B C ORDER, dof, limits) :hierarchy (begin, "parent child ...",
 * end). Lines may end in LF or CRLF; '#' starts a comment line.
 *
 * The skeleton built (kind GPDM_SKEL_ASF), in depth-first order of the hierarchy with
 * children in the order listed:
 *   joint 0 "root": channels in the :root `order` (TX TY TZ RX RY RZ for CMU),
 *     offset = root position, C = rotation of the root orientation in the root axis order.
 *   one joint per bone, at the bone's start: offset = parent bone's direction * length
 *     (zero for children of the root), C = gpdm_euler_to_mat(axis order, axis angles, 1),
 *     channels = its dof in file order; asf_id, dir, length, axis_deg, axis_order, limits
 *     filled from the file (a limit written "inf" / "-inf", Acclaim's "unbounded", is
 *     stored as +/-HUGE_VAL; NaN, other infinities and overflowing numbers are errors).
 *     dir is the file's direction, normalised only when its length is off 1 by > 1e-3.
 *     The root's orientation and axis order are in joint 0's axis_deg / axis_order.
 *   a bone without children gets one more joint "<bone>_end" (is_end = 1, no channels,
 *     offset = its direction * length).
 * length_unit = :units length (default 1); angles_in_degrees = 1 for "deg" (default), 0
 * for "rad"; axis angles, root orientation and rotation limits are converted to degrees.
 * source = path.
 *
 * Not supported: the "l" (bone length) dof, rejected with GPDM_ERR_UNSUPPORTED.
 *
 * Errors: GPDM_ERR_IO (cannot read), GPDM_ERR_PARSE (malformed; err->msg is one line
 * "PATH:LINE: what is wrong"), GPDM_ERR_UNSUPPORTED, GPDM_ERR_NOMEM. On failure *out is
 * freed and zeroed. On success the caller frees *out with gpdm_skel_free. */
#ifndef GPDM_MOCAP_ASF_H
#define GPDM_MOCAP_ASF_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

int gpdm_asf_read(const char *path, gpdm_skel *out /* OUT */, gpdm_err *err);

#endif
