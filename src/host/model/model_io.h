/* model_io: saving and loading a learned GPDM (gpdm_model.h) as a versioned text file.
 * Owner: learn. Full description with an example: docs/model-format.md.
 *
 * FORMAT (version GPDM_MODEL_VERSION = 1). C locale, one item per line, LF line ends:
 *   gpdm-model 1                      magic + version: always the first line
 *   # ...                             comment lines (and empty lines) are skipped
 *   KEY VALUE...                      the keys listed below, each exactly once, any order
 *   pose_codec 1 ... pose.end         the pose codec block (pose.h "Codec text"), once
 *   NAME ROWS COLS                    a matrix header, then ROWS lines of COLS numbers
 *   end                               the last line
 * Numbers are printed "%.17g", so save -> load -> save is byte-identical and every double
 * round-trips exactly. Strings are the rest of the line after the single space that follows
 * the key (may be empty; may hold spaces; never a line break).
 *
 * Keys (type):
 *   skeleton PATH, skeleton_abs PATH        skeleton file as given / absolute at learn time
 *                                           (for BVH training data: the first BVH)
 *   motions M (int >= 0), then M lines      motion PATH (training files, in order; the
 *                                           motion lines come after "motions")
 *   N, D, q, S (int)                        frames, pose dim, latent dim, sequences
 *   lambda (double >= 0)
 *   w_mode off|closed-form|gradient         GPDM_OBJ_W_OFF / W_FIXED / W_LEARN
 *   kappa2 (double > 0)                     W prior variance
 *   fix_a F F F F, fix_b F F F (0|1)        held hyperparameters (as the objective uses them)
 *   a A1 A2 A3 A4, b B1 B2 B3 (double > 0)
 *   objective, objective_init, gnorm_inf (double)
 *   iterations (int >= 0), stop_reason WORD
 *   jitter_y, jitter_x (double >= 0)       largest jitter learning needed
 *   learn.q, learn.dofs, learn.subsample, learn.lambda, learn.w (0|1), learn.w_every,
 *   learn.fix_a, learn.fix_b, learn.a0, learn.b0, learn.iters, learn.gtol, learn.ftol,
 *   learn.backend, learn.device, learn.seed (unsigned 64-bit), learn.fps
 *                                           the settings of the run (gpdm_learn_settings)
 * Matrices (each exactly once):
 *   starts 1 S+1   sequence starts (integers), 0 .. N
 *   W 1 D          per-dimension scales
 *   X N q          latent trajectory, row i = frame i
 *   Y N D          training poses, mean-subtracted (the mean is the codec's pose.col MEAN)
 *   curve K 4      OPTIONAL: the learning curve (gpdm_model.h LEARNING CURVE): rows
 *                  iteration L |g|_inf rms, iteration whole, increasing, <= iterations;
 *                  |g| >= 0, rms >= 0 or -1 (unknown); absent = no curve (older files)
 *
 * LOADING REJECTS, each with "MODEL:LINE: what is wrong" (GPDM_ERR_PARSE): a wrong magic,
 * a version newer than GPDM_MODEL_VERSION (or not a number), an unknown key, a duplicated
 * key or matrix, a missing key or matrix (reported at the "end" line), a matrix whose shape
 * does not match N, D, q, S (at its header line), a row with too few or too many numbers,
 * a malformed or non-finite number, values out of range (negative sizes, a <= 0, ...),
 * inconsistent data (sequence starts, codec columns != D), text after "end", and a truncated
 * file (no "end": reported at the last line). Files that cannot be read: GPDM_ERR_IO.
 *
 * SAVING goes through gpdm_afile (temp file + rename): the target is never half written.
 * The model must pass gpdm_model_check; strings must not hold line breaks. */
#ifndef GPDM_MODEL_IO_H
#define GPDM_MODEL_IO_H

#include <stdio.h>

#include "model/gpdm_model.h"

#define GPDM_MODEL_MAGIC   "gpdm-model"
#define GPDM_MODEL_VERSION 1

/* Writes the model text to fp (no atomicity: gpdm_model_io_save uses it). */
int gpdm_model_io_write(FILE *fp, const gpdm_model *m, gpdm_err *err);
/* Saves atomically to path. */
int gpdm_model_io_save(const char *path, const gpdm_model *m, gpdm_err *err);
/* Loads path into m (OUT; freed first, so zeroed or valid; left freed on failure). */
int gpdm_model_io_load(const char *path, gpdm_model *m /* OUT */, gpdm_err *err);

#endif
