/* mocap_bvh: reads and writes Biovision BVH motion files into / from the gpdm_skel and
 * gpdm_motion model (mocap_skel.h). Owner: bvh.
 *
 * Read. HIERARCHY, one ROOT name { OFFSET x y z  CHANNELS n <names>  JOINT ... End Site
 * { OFFSET x y z } }, then MOTION, "Frames: N", "Frame Time: t" and N frame lines.
 *   - Hierarchy and header are parsed as whitespace-separated tokens (spaces, tabs, any
 *     mix of LF / CRLF / CR line ends, tokens split over lines in any way); keywords are
 *     matched case-insensitively ("End Site", "End site"); "Frames:N" is accepted too.
 *   - Channel names: Xposition Yposition Zposition Xrotation Yrotation Zrotation, any
 *     subset (each at most once, so at most 6), any order, on any joint. CHANNELS may be
 *     missing or "CHANNELS 0" (a joint without channels). OFFSET and CHANNELS must come
 *     before the joint's children. Joint names are one token without braces or control
 *     characters (UTF-8 is fine), at most 63 bytes.
 *   - Frames are lines: each non-blank line after "Frame Time" holds exactly one frame of
 *     skel->nchan finite numbers (a frame split over lines is reported as "too few
 *     values"). Blank lines are skipped.
 *   - The skeleton built: kind GPDM_SKEL_BVH, joints in file (depth-first) order, C =
 *     identity, offset = OFFSET (root: rest position; FK adds the root position channels),
 *     channels in file order with chan_first = running count (the frame column order of
 *     the file). An End Site becomes a joint "<parent>_end" (is_end = 1, no channels; a
 *     second End Site under the same joint gets "<parent>_end2", ...). name = file name
 *     without folder and extension, source = path, length_unit = 1, angles_in_degrees = 1.
 *   - Motion: nframes = N (0 allowed), nchan = skel nchan, frame_time = t (> 0), values as
 *     in the file (degrees, file units).
 *   - Only one ROOT per file is supported (a second one is an error).
 * Errors: GPDM_ERR_IO (cannot read), GPDM_ERR_PARSE with err->msg one line
 * "PATH:LINE: what is wrong" (missing or extra braces, unknown keyword, bad channel name,
 * CHANNELS count not matching the names, > 6 channels, too few / too many values in a
 * frame, fewer or more frame lines than "Frames:" says, non-numeric, NaN or Inf, Frame Time
 * <= 0, duplicate joint names, no joints, empty or binary file), GPDM_ERR_NOMEM.
 * On entry *skel_out and *m_out are overwritten (not freed). On failure both are left
 * zeroed; on success the caller frees them with gpdm_skel_free / gpdm_motion_free.
 *
 * Write. Text a tool like Blender opens: HIERARCHY, ROOT / JOINT / End Site blocks with
 * tab indents, OFFSET, "CHANNELS n names" with the skeleton's own channels and order (a
 * non-end joint without channels gets "CHANNELS 0"), MOTION, "Frames: N", "Frame Time: t"
 * (%.8g when that reads back to the same double, else the exact form below: 1/120 s is
 * written 0.0083333333333333332 so that it reads back bit-exactly), one line per frame, LF line
 * ends. Every number (offsets and values) is written with the fewest of 15/16/17
 * significant digits that reads back to the identical double, so write -> read is
 * bit-exact. Joints are written by walking the tree (children in index order); frame
 * columns follow the order in which channels are written. End-site joints (is_end) become
 * "End Site" blocks: their names are not stored in BVH and come back as "<parent>_end".
 * The write is atomic (gpdm_afile): on any failure the target is left as it was.
 * Refused (nothing written): a skeleton of kind GPDM_SKEL_ASF (GPDM_ERR_INVALID: convert
 * it with gpdm_convert_to_bvh first), a motion whose nchan differs (GPDM_ERR_MISMATCH),
 * a non-finite value, offset or frame time <= 0 (GPDM_ERR_NUMERIC), and skeletons BVH
 * cannot express (GPDM_ERR_INVALID: no joints, more than one root, parent not before the
 * child, names empty / with white space / too long, end sites with channels or children). */
#ifndef GPDM_MOCAP_BVH_H
#define GPDM_MOCAP_BVH_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

int gpdm_bvh_read(const char *path, gpdm_skel *skel_out /* OUT */, gpdm_motion *m_out /* OUT */,
                  gpdm_err *err);
int gpdm_bvh_write(const char *path, const gpdm_skel *skel, const gpdm_motion *m, gpdm_err *err);

#endif
