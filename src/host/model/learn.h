/* learn: the learning driver. Motions -> pose data (pose.h) -> PCA initialisation of X
 * (pca.h) -> scaled conjugate gradients (opt.h) over an objective backend (backend.h), with
 * the closed-form W update, failure handling, a progress callback and a stopping rule.
 * Owner: learn. Knows nothing of OpenCL: the backend is picked by name ("ref" | "cl"), or
 * with "auto" (the default) by size and device: cl when N >= GPDM_LEARN_AUTO_CL_MIN_N frames
 * and an OpenCL GPU (any device but a CPU) with fp64 opens, else ref (no device: ref, not an
 * error); the result's backend field says which ran and why. Measured with bench_objective
 * on PoCL's CPU device (2 cores, bench/README.md "Objective evaluation"): the reference on
 * two threads (settings.threads) is faster than cl there at every N (bench/report at
 * 816fa3a: N 316: 5.8 vs 10.3 ms, N 1000: 60 vs 115 ms; cl's own CPU form factors K_Y and
 * K_X on two threads as well, and its kernels, which walk every pair where the reference
 * walks half, do not beat OpenBLAS + scalar C on the rest), so a CPU device gets ref. The
 * GPU threshold is a guess (no GPU was measured): below a few hundred frames the launches
 * and waits of an evaluation cost more than a device saves.
 * Threads: settings.threads 2 runs the ref backend's K_X side on a second thread
 * (gpdm_objective.h THREADS: bit-identical results; the backend field then ends
 * ", 2 threads"); other backends ignore it.
 *
 * THE RUN (gpdm_learn_run), on a model filled by gpdm_learn_init:
 *   W mode. settings.use_w = 0: W off (w = 1, the paper's model). Otherwise, with
 *   settings.w_every = 0 (the default): ln w is in the gradient
 *   (GPDM_OBJ_W_LEARN) and SCG runs once. With w_every = k > 0: the objective runs in
 *   GPDM_OBJ_W_FIXED mode and SCG runs in chunks of k iterations; after each chunk W gets
 *   the closed-form update w_k^2 = N / ((Y^T K_Y^-1 Y)_kk + 1/kappa^2) (the minimiser over W with
 * the rest held), which is kept only if L at the new W is finite and not larger. SCG restarts after
 * each update (its conjugate directions were built for the old W), as in Wang's reference code.
 * Measured on 07_01 (docs/model-format.md, "Learning"), the gradient form reaches a much lower L in
 * the same iterations: each SCG restart spends its first iterations re-growing the scale parameter
 * on this stiff objective, so it is the default. In both W modes b1 is held (at settings.b0[0],
 * normally 1): scaling b1 by c^2, b3 by 1/c^2 and W by c leaves L unchanged, so b1 would only
 * drift. lambda = 0 holds all of a (its gradient is only the 1/a prior's, which has no minimum).
 *   Sparse objective. settings.inducing = M > 0 (gpdm_learn_init records M >= N as 0: the
 *   exact objective): the run evaluates the sparse L of gpdm_sparse.h - DTC, FITC with
 *   settings.sparse "fitc" - through the backend "sparse" / "sparse-fitc" (settings.backend
 *   "ref"), its OpenCL form "sparse-cl" / "sparse-fitc-cl" ("cl"), or, with "auto", the one of
 *   the two that the rule above picks for the exact objective's ref and cl; objective_init,
 *   the curve's RMS (the sparse predictive mean's) and the closed-form W update use the
 *   reference workspace, so no step of the run forms an N x N matrix.
 *   Settings with 0 < M < 2q + 1 are GPDM_ERR_INVALID.
 *   Optimiser. settings.optimizer "scg" (opt.h gpdm_opt_scg, at most 2 evaluations an
 *   iteration) or "lbfgs" (gpdm_opt_lbfgs: one line search an iteration, usually 1 evaluation;
 *   the resume hooks' beta_init applies to SCG only). Plateau rule (settings.plateau_k = K > 0,
 *   plateau_tol = TOL): after every iteration, stop ("converged-plateau") when L at the
 *   current point is less than TOL * max(1, |L|) below L K iterations earlier (cumulative
 *   iterations, across W-update chunks; counted from the start of this call).
 *   Stopping rule, checked after every chunk: |dL/dtheta|_inf <= gtol ("converged-grad");
 *   the decrease of L over the chunk (W update included) or over one accepted SCG step is
 *   below ftol * max(1, |L|) ("converged-f"); the SCG step became negligible
 *   ("converged-x"); max_iter SCG iterations in all ("max-iter"); cancelled by the progress
 *   callback ("cancelled"); or max_fail evaluations in a row failed ("eval-failed").
 *   Failures. A failed evaluation (K not PD even after the objective's jitter escalation,
 *   any non-finite value) is a rejected step inside SCG; the best (lowest L) point ever
 *   evaluated is what the model keeps, so no failure leaves a NaN model. The largest jitter
 *   any successful evaluation needed is recorded in the model and the result.
 *   Learning curve (gpdm_model.h LEARNING CURVE, m->curve): a fresh run clears it and adds
 *   row 0 (the start: L, |g|_inf, reconstruction RMS); every iteration adds a row (L and
 *   |g|_inf as reported to progress, the RMS at the best point, recomputed only when that
 *   point changed); a kept closed-form W update rewrites the row of its iteration; at the end
 *   the last row becomes the saved state (objective, gnorm_inf). A resumed run keeps the
 *   loaded rows up to m->iterations and appends (a model without a curve starts one there).
 *   A degenerate X re-initialised from PCA (below) starts a fresh curve.
 *   The progress callback is called once per SCG iteration with the cumulative iteration
 *   number, L and |g|_inf at the current (best) point and the trial step; a non-zero return
 *   cancels the run, which returns GPDM_ERR_CANCELLED with the model at its best state
 *   (usable and savable).
 *
 * Ownership: gpdm_learn_init fills an OUT model (freed first: it must be zeroed or valid);
 * gpdm_learn_load fills an OUT skeleton and an array of motions the caller releases with
 * gpdm_learn_motions_free. Errors: GPDM_ERR_INVALID for impossible settings (q < 1, q > D,
 * subsample < 1, lambda < 0 or NaN, iterations < 0, bad tolerances, non-positive a/b),
 * GPDM_ERR_MISMATCH for motions whose skeletons share no pose vector, the loaders' and the
 * backend's codes otherwise; the message is one line, "FILE:LINE: ..." for bad input files. */
#ifndef GPDM_LEARN_H
#define GPDM_LEARN_H

#include "model/gpdm_model.h"
#include "mocap/mocap_skel.h"

#define GPDM_LEARN_AUTO_CL_MIN_N 200 /* "auto" backend: cl from this many frames on */

typedef struct gpdm_learn_report {
    int iteration;             /* cumulative SCG iteration, 1, 2, ... */
    double f;                  /* L at the current (best) point */
    double gnorm_inf;          /* |dL/dtheta|_inf there */
    double step_inf;           /* |alpha d|_inf of this iteration's trial step */
    int accepted;              /* the trial step was accepted */
    int w_updates;             /* closed-form W updates done so far */
    double jitter_y, jitter_x; /* largest jitter so far */
    double beta;               /* SCG scale parameter after this iteration */
    int n_eval, n_failed;      /* evaluations / failed ones so far in this run */
} gpdm_learn_report;

/* Non-zero return cancels the run. */
typedef int (*gpdm_learn_progress)(void *ctx, const gpdm_learn_report *r);

typedef struct gpdm_learn_result {
    int status; /* gpdm_opt_status of the stop */
    int iterations, n_eval, n_failed, w_updates;
    double f_init, f_final, gnorm_inf;
    double jitter_y, jitter_x;
    double seconds; /* wall time of the optimisation */
    double beta;    /* SCG scale parameter at the end (0 when SCG did not run) */
    char last_fail[512]; /* message of the last failed evaluation ("" = none), cut */
    int x_reinit;        /* 1: X was degenerate (all points equal) at the start of the run and
                            was re-initialised from PCA of Y (learning would never leave it) */
    char backend[96];    /* the objective backend that ran ("ref", "cl", a sparse one), with
                            the reason when settings.backend is "auto" */
} gpdm_learn_result;

/* Loads n motions: AMC files with the ASF at skel_path (loaded once; NULL: the first motion's
 * SUBJECT.asf), or BVH files (each carries its skeleton; all must share the first one's pose
 * vector - joint names, hierarchy and channels - else GPDM_ERR_MISMATCH naming the files; a
 * BVH with other offsets is mapped onto the first, as gpdm_learn_load_each). AMC and BVH
 * cannot be mixed. fps > 0
 * sets the frame rate of AMC motions (AMC stores none), and of BVH ones too when
 * fps_bvh_too is 1. *motions_out: n gpdm_motion (OUT; free with gpdm_learn_motions_free). */
int gpdm_learn_load(const char *skel_path, const char *const *motion_paths, int n, double fps,
                    int fps_bvh_too, gpdm_skel *skel /* OUT */, gpdm_motion **motions_out /* OUT */,
                    gpdm_err *err);
/* MOTIONS OF SEVERAL SKELETONS (mocap_retarget.h): as gpdm_learn_load, but AMC motion i is
 * on the ASF skel_paths[i] (skel_paths NULL, or an entry NULL: SUBJECT.asf beside
 * SUBJECT_TRIAL.amc), and every motion - AMC on another ASF, or BVH with other offsets - is
 * mapped onto the FIRST motion's skeleton, the one returned in *skel (gpdm_retarget_motion:
 * joint angles as they are, translations times the ratio of the hip heights, into
 * scale[i] when scale is not NULL: n entries, 1 for motion 0 and for motions on its
 * skeleton). An ASF file named twice is read once. GPDM_ERR_MISMATCH, one line naming both
 * motions (and their ASF files), when a motion's skeleton does not share the first one's
 * pose vector ("B.amc on 10x.asf: not the skeleton of A.amc on 07.asf (joint 3 is ...)")
 * or when its frame rate differs ("B.bvh: 60 fps, not the 120 fps of A.bvh"). */
int gpdm_learn_load_each(const char *const *skel_paths, const char *const *motion_paths, int n,
                         double fps, int fps_bvh_too, gpdm_skel *skel /* OUT */,
                         gpdm_motion **motions_out /* OUT */, double *scale /* OUT, may be NULL */,
                         gpdm_err *err);
void gpdm_learn_motions_free(gpdm_motion **motions, int n);

/* Resolves a lambda spec: "balanced" (D/q), or a number >= 0 ("1" = GPDM, "0" = GP-LVM). */
int gpdm_learn_lambda_parse(const char *spec, int D, int q, double *lambda /* OUT */,
                            gpdm_err *err);
/* Checks the settings that do not depend on the data. */
int gpdm_learn_settings_check(const gpdm_learn_settings *s, gpdm_err *err);

/* Builds the model from the motions: pose codec and Y (settings.dofs, subsample), sequence
 * starts, lambda, W mode, held hyperparameters, initial a, b, w = 1, X from PCA, and
 * objective_init = L there (evaluated with the reference objective). Paths are not set
 * (gpdm_learn_files does it). */
int gpdm_learn_init(gpdm_model *m /* OUT */, const gpdm_skel *s, const gpdm_motion *const *motions,
                    int n, const gpdm_learn_settings *set, gpdm_err *err);

/* Optimises m in place (see THE RUN). res may be NULL, progress may be NULL. Returns GPDM_OK
 * when a stopping rule ended the run, GPDM_ERR_CANCELLED when cancelled (m still valid),
 * GPDM_ERR_NUMERIC when the start point cannot be evaluated, backend errors otherwise. */
int gpdm_learn_run(gpdm_model *m, gpdm_learn_progress progress, void *ctx,
                   gpdm_learn_result *res /* OUT */, gpdm_err *err);

/* ---- resuming, snapshots, fault injection (owner: resume; used by cli_learn and learn_ckpt)
 * gpdm_learn_run_hooked is gpdm_learn_run with these extras (hooks NULL or zeroed: the same
 * run, bit for bit):
 *   resume = 1: m is a saved state (a checkpoint, learn_ckpt.h, or a finished model) and
 *     m->iterations of its settings.max_iter iterations are done: the count continues from
 *     there and the cap stays settings.max_iter in all. SCG cannot restore its internal
 *     state (search direction, curvature), so the run continues from the BEST state so far
 *     (the one the model holds) with a fresh SCG search direction; beta_init > 0 starts the
 *     scale parameter where the interrupted run left it (report.beta) instead of at 1. With
 *     the closed-form W mode the resumed run's first chunk is a full w_every iterations.
 *     w_updates continues that count. objective_init is kept (L at the PCA start).
 *   snapshot_every = k > 0: after every iteration whose cumulative number is a multiple of
 *     k, m is brought to the best state so far (X, a, b, w, objective and gnorm_inf of that
 *     point, iterations = the report's, stop_reason "running", jitter so far) and snapshot is
 *     called with it (for checkpoints). m must not be changed by the callback; a non-zero
 *     return cancels the run like progress.
 *   eval_filter (fault injection, for tests): called after every evaluation with the
 *     backend's status rc and its f, g (g may be NULL); it may change f and g; its return
 *     value is the evaluation's status (non-zero = failed, a rejected step).
 * Every evaluation that fails or gives a non-finite f or gradient is recorded in
 * result.last_fail (the backend's message, or "non-finite objective or gradient").
 * Both run functions: a degenerate latent trajectory at the start (all points equal, e.g. a
 * collapsed or hand-made model) is re-initialised from PCA of Y (result.x_reinit = 1): at
 * X = 0 the X-gradient is exactly 0 and learning would stay there, collapsing into a model
 * that generates nothing; GPDM_ERR_NUMERIC when PCA cannot spread it either. Settings with
 * an initial a or b outside the objective's clamps [1e-6, 1e6] are GPDM_ERR_INVALID (L is
 * flat there: such a start could never move). */
typedef int (*gpdm_learn_snapshot)(void *ctx, const gpdm_model *m, const gpdm_learn_report *r);
typedef int (*gpdm_learn_eval_filter)(void *ctx, const double *theta, int n, double *f,
                                      double *g, int rc);
typedef struct gpdm_learn_hooks {
    int resume;
    double beta_init;
    int w_updates;
    int snapshot_every;
    gpdm_learn_snapshot snapshot;
    void *snapshot_ctx;
    gpdm_learn_eval_filter eval_filter;
    void *filter_ctx;
} gpdm_learn_hooks;

int gpdm_learn_run_hooked(gpdm_model *m, const gpdm_learn_hooks *hooks /* may be NULL */,
                          gpdm_learn_progress progress, void *ctx,
                          gpdm_learn_result *res /* OUT */, gpdm_err *err);

/* Everything: load, init (recording the skeleton and motion paths, absolute skeleton path),
 * run. The model is filled on GPDM_OK and GPDM_ERR_CANCELLED; freed otherwise. */
int gpdm_learn_files(const char *skel_path, const char *const *motion_paths, int n,
                     const gpdm_learn_settings *set, int fps_given, gpdm_learn_progress progress,
                     void *ctx, gpdm_model *m /* OUT */, gpdm_learn_result *res /* OUT */,
                     gpdm_err *err);
/* As gpdm_learn_files, the run with hooks (see gpdm_learn_run_hooked; resume makes no sense
 * here: hooks->resume must be 0). */
int gpdm_learn_files_hooked(const char *skel_path, const char *const *motion_paths, int n,
                            const gpdm_learn_settings *set, int fps_given,
                            const gpdm_learn_hooks *hooks, gpdm_learn_progress progress,
                            void *ctx, gpdm_model *m /* OUT */, gpdm_learn_result *res /* OUT */,
                            gpdm_err *err);
/* As gpdm_learn_files_hooked on motions of several skeletons (gpdm_learn_load_each: AMC
 * motion i on skel_paths[i]); the model's skeleton is the first motion's (m->skel_path);
 * scale (may be NULL) gets each motion's translation scale. */
int gpdm_learn_files_each(const char *const *skel_paths, const char *const *motion_paths, int n,
                          const gpdm_learn_settings *set, int fps_given,
                          const gpdm_learn_hooks *hooks, gpdm_learn_progress progress,
                          void *ctx, gpdm_model *m /* OUT */, gpdm_learn_result *res /* OUT */,
                          double *scale /* OUT, may be NULL */, gpdm_err *err);

#endif
