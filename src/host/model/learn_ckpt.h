/* learn_ckpt: learning checkpoints - what `gpdm learn` saves periodically and on Ctrl-C so
 * that `gpdm learn --resume` can continue the run. Owner: resume.
 *
 * A CHECKPOINT IS A MODEL FILE (model_io.h) holding the best state so far (X, a, b, W, its
 * objective, iterations done, stop_reason "running" for a periodic checkpoint or
 * "cancelled" after an interrupt), followed, after the model's "end" line, by a block of
 * comment lines that model readers skip:
 *   # gpdm-checkpoint 1        magic + version
 *   # ckpt.iterations K        iterations done (must equal the model's 'iterations')
 *   # ckpt.n_eval E            evaluations so far (all runs of this learning)
 *   # ckpt.n_failed F          failed evaluations so far
 *   # ckpt.w_updates U         closed-form W updates so far
 *   # ckpt.beta B              SCG scale parameter at the checkpoint (0 = unknown)
 *   # ckpt.seconds S           optimisation wall time so far
 *   # ckpt.output PATH         the model file the run writes when it ends (may be empty)
 *   # ckpt.end
 * Each key exactly once, in any order; numbers as in the model ("%.17g", finite). So a
 * checkpoint also works wherever a model does (gpdm info, gpdm sample).
 *
 * RESUMING (learn.h, gpdm_learn_run_hooked with resume = 1): SCG's internal state (search
 * direction, curvature estimate) is not saved, so resume continues from the best state so
 * far, with a fresh SCG search direction (steepest descent), its scale parameter started at
 * ckpt.beta; the iteration count continues from ckpt.iterations and the cap stays the
 * model's learn.iters in all. A resumed run is therefore not bit-identical to an
 * uninterrupted one (same iteration count, nearby L); a run is deterministic given where
 * it was interrupted.
 *
 * Loading also accepts a plain model file (no block): present = 0, the counters 0, beta 0,
 * iterations = the model's; learning then continues from that model.
 * Errors: the model reader's, and for the block "FILE:LINE: what is wrong"
 * (GPDM_ERR_PARSE): a bad or newer magic, unknown or repeated key, bad number, missing key
 * or missing "# ckpt.end" (reported at the last line), iterations differing from the
 * model's, non-comment text after "end" (the model reader reports it). Saving goes through
 * gpdm_afile (temp + rename): a checkpoint is never half written. */
#ifndef GPDM_LEARN_CKPT_H
#define GPDM_LEARN_CKPT_H

#include <stdio.h>

#include "model/gpdm_model.h"

#define GPDM_CKPT_MAGIC   "gpdm-checkpoint"
#define GPDM_CKPT_VERSION 1
#define GPDM_CKPT_EVERY   100 /* default --checkpoint-every (iterations) */
#define GPDM_CKPT_SECS    10 /* default --checkpoint-secs: seconds at least between periodic
                                checkpoints (and from the start to the first) */

typedef struct gpdm_learn_ckpt {
    int present; /* loading: 1 when the file had the checkpoint block */
    int iterations;
    int n_eval, n_failed, w_updates;
    double beta;
    double seconds;
    char output[GPDM_MODEL_PATH_MAX];
} gpdm_learn_ckpt;

void gpdm_learn_ckpt_init(gpdm_learn_ckpt *c /* OUT */);

/* Writes the model text and the block (c->iterations is replaced by m->iterations). */
int gpdm_learn_ckpt_write(FILE *fp, const gpdm_model *m, const gpdm_learn_ckpt *c,
                          gpdm_err *err);
/* Saves atomically to path. */
int gpdm_learn_ckpt_save(const char *path, const gpdm_model *m, const gpdm_learn_ckpt *c,
                         gpdm_err *err);
/* Loads path into m (OUT, as gpdm_model_io_load) and c (OUT). */
int gpdm_learn_ckpt_load(const char *path, gpdm_model *m /* OUT */, gpdm_learn_ckpt *c /* OUT */,
                         gpdm_err *err);

/* "MODEL.ckpt": the default checkpoint beside the model. 0 when it does not fit in n. */
int gpdm_learn_ckpt_default_path(const char *model_path, char *out /* OUT */, size_t n);

#endif
