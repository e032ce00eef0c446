/* mocap_amc: reads and writes Acclaim AMC motion files against an ASF skeleton
 * (gpdm_skel of kind GPDM_SKEL_ASF, from gpdm_asf_read). Owner: asf.
 *
 * Format read: optional '#' comment lines, :FULLY-SPECIFIED, :DEGREES or :RADIANS (radians
 * are converted: motion data is always held in degrees; translations are never scaled),
 * then frames: a line holding only the frame number (integers, consecutive, starting at
 * any value), then one line per bone "name v1 v2 ..." carrying exactly that joint's
 * channel count of finite numbers. Every joint with channels appears exactly once per
 * frame, in any order. Lines may end in LF or CRLF.
 * Row f of the motion holds frame f (0-based, in file order); joint j's k-th value goes to
 * column joint.chan_first + k. frame_time = 1/120 s (the CMU rate; AMC does not store it).
 *
 * Format written: "#!OML:ASF <skel->source>", ":FULLY-SPECIFIED", ":DEGREES", then frames
 * 1..N, bones in skeleton joint order (joints without channels skipped), values "%.17g"
 * so that they read back bit-exactly. The write is atomic (gpdm_afile): on any failure the
 * target is left as it was.
 *
 * Errors: GPDM_ERR_IO, GPDM_ERR_PARSE (err->msg "PATH:LINE: what is wrong", one line),
 * GPDM_ERR_MISMATCH (the AMC does not fit the skeleton, e.g. "PATH:LINE: bone 'x' is not
 * in skeleton SKEL.asf"; or, on write, a motion whose nchan differs from the skeleton's),
 * GPDM_ERR_NUMERIC (write of a non-finite value), GPDM_ERR_INVALID, GPDM_ERR_NOMEM.
 * On read failure *out is freed and zeroed; on success the caller frees it with
 * gpdm_motion_free. */
#ifndef GPDM_MOCAP_AMC_H
#define GPDM_MOCAP_AMC_H

#include "core/gpdm_status.h"
#include "mocap/mocap_skel.h"

int gpdm_amc_read(const char *path, const gpdm_skel *skel, gpdm_motion *out /* OUT */,
                  gpdm_err *err);
int gpdm_amc_write(const char *path, const gpdm_skel *skel, const gpdm_motion *m,
                   gpdm_err *err);

#endif
