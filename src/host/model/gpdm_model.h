/* gpdm_model: a learned GPDM - everything generation needs (skeleton reference, pose codec,
 * latent trajectory X, hyperparameters a, b, W, lambda, sequences, training Y) plus how it
 * was learned (settings, final objective, iterations), so a model file reproduces its run.
 * Owner: learn. Saved and loaded by model_io.h; filled by learn.h.
 *
 * LAYOUT. Column-major, leading dimension N, as LAPACKE_*(LAPACK_COL_MAJOR, ...) takes:
 *   Y  N x D, Y[i + k*N]: training pose i, feature column k, MEAN-SUBTRACTED (the mean is
 *      codec.col_mean[k]; the codec also holds the column -> skeleton channel map).
 *   X  N x q, X[i + d*N]: latent coordinate d of training frame i.
 *   w  D values (all 1 when w_mode is GPDM_OBJ_W_OFF).
 *   starts  S + 1 values: sequence s covers rows starts[s] .. starts[s+1]-1, starts[0] = 0,
 *      starts[S] = N (the gpdm_pose_data convention; the objective reads the first S).
 * Hyperparameters a[4], b[3] are the values in use (held ones included), all in
 * [GPDM_OBJ_HYP_MIN, GPDM_OBJ_HYP_MAX].
 *
 * LEARNING CURVE (optional). curve holds curve_n rows of GPDM_MODEL_CURVE_COLS doubles,
 * ROW-MAJOR (row r at curve[r * GPDM_MODEL_CURVE_COLS]): iteration (cumulative, strictly
 * increasing), L after that iteration, |dL/dtheta|_inf there, and the reconstruction RMS
 * (gpdm_model_recon_rms, degrees; -1 when it could not be computed). Row 0 of a run that
 * started from PCA is iteration 0 (L = objective_init); learn.h says how rows are added.
 * curve_n = 0 (curve NULL): no curve (a model file written before the curve existed).
 *
 * OWNERSHIP. gpdm_model owns every array and the codec; gpdm_model_free releases them, is
 * idempotent, accepts a zeroed struct and leaves it zeroed. gpdm_model_alloc frees first.
 * gpdm_model_problem fills an objective problem that BORROWS the model's Y, starts and w:
 * keep the model alive and unchanged while the problem is used. */
#ifndef GPDM_MODEL_H
#define GPDM_MODEL_H

#include "model/gpdm_objective.h"
#include "core/gpdm_status.h"
#include "mocap/pose.h"

#define GPDM_MODEL_PATH_MAX   4096
#define GPDM_MODEL_CURVE_COLS 4 /* iteration, L, |g|_inf, reconstruction RMS (see LEARNING CURVE)  \
                                 */
#define GPDM_MODEL_STR_MAX 256

/* Learning defaults (see gpdm_learn_settings_init and docs/model-format.md). */
#define GPDM_LEARN_ITERS   1000
#define GPDM_LEARN_GTOL    1e-3
#define GPDM_LEARN_FTOL    1e-9
#define GPDM_LEARN_W_EVERY 0
/* optimiser and plateau rule (learn.h). The plateau rule is off by default; the values
 * measured as useful on 07_01 / 10_03 (about 1300-2800 L-BFGS iterations, 12-21 s) are the
 * _SUGGESTED ones. */
#define GPDM_LEARN_OPTIMIZER             "scg"
#define GPDM_LEARN_PLATEAU_K             0
#define GPDM_LEARN_PLATEAU_TOL           0.0
#define GPDM_LEARN_PLATEAU_K_SUGGESTED   50
#define GPDM_LEARN_PLATEAU_TOL_SUGGESTED 1e-3
/* the sparse objective's placement of its inducing points (gpdm_sparse.h; spread: measured
 * better L and reconstruction than even on one-action and many-action sets, docs/sparse.md
 * section 12). A model learned with the exact objective records "even". */
#define GPDM_LEARN_INDUCING_PLACE "spread"

/* How learning is set up: recorded in the model for reproducibility. Strings hold what the
 * user gave (empty = the default). */
typedef struct gpdm_learn_settings {
    int q;                           /* latent dimension (default 3) */
    char dofs[GPDM_MODEL_STR_MAX];   /* DOF set spec, pose.h syntax (default "default") */
    int subsample;                   /* keep every k-th frame (default 1) */
    int keep_first;                  /* 1: learn a leading rest pose too; 0 (default): leave
                                        it out (mocap.h LEAD REST) */
    char lambda_spec[64];            /* "balanced" (D/q, default), "1", "0" or a number */
    int use_w;                       /* 1: per-dimension scales W learned (default), 0: off */
    int w_every;                     /* 0 (default): ln w in the gradient; k > 0: W by the
                                      * closed-form update every k iterations (see learn.h) */
    unsigned fix_a, fix_b;           /* bit j: a_{j+1} / b_{j+1} held (lambda 0 holds all a) */
    double a0[4], b0[3];             /* initial (and held) values, spec defaults */
    int max_iter;                    /* iteration cap (default GPDM_LEARN_ITERS) */
    double gtol;                     /* stop when |dL/dtheta|_inf <= gtol */
    double ftol;                     /* stop when L changes by < ftol * max(1, |L|) */
    char backend[16];                /* "auto" (default; learn.h GPDM_LEARN_AUTO_CL_MIN_N), "ref"
                                      * or "cl" */
    char device[GPDM_MODEL_STR_MAX]; /* OpenCL device spec ("" = default) */
    unsigned long long seed;         /* recorded; PCA fill uses its own fixed seeds (pca.h) */
    double fps;                      /* AMC frame rate (default 120) */
    char optimizer[16];              /* "scg" or "lbfgs" (default GPDM_LEARN_OPTIMIZER) */
    int plateau_k;                   /* plateau rule: stop when L fell by less than */
    double plateau_tol;              /* plateau_tol * max(1,|L|) over the last plateau_k
                                      * iterations; plateau_k = 0: off (learn.h) */
    int inducing;                    /* sparse objective (gpdm_sparse.h): M inducing points per
                                      * GP; 0 = the exact objective (default; learn.h) */
    char sparse[8];                  /* with inducing > 0: "dtc" (default) or "fitc" */
    char inducing_place[8];          /* how the inducing points are chosen: "even" or "spread"
                                      * (default GPDM_LEARN_INDUCING_PLACE; gpdm_sparse.h) */
    int threads;                     /* host threads per evaluation of the "ref" backend:
                                      * 0 or 1 one (default), 2 the dynamics side on a second
                                      * (gpdm_objective.h THREADS). Not in the model file: the
                                      * results are bit-identical at any count */
} gpdm_learn_settings;

void gpdm_learn_settings_init(gpdm_learn_settings *s /* OUT */);

typedef struct gpdm_model {
    /* skeleton reference and training inputs */
    char skel_path[GPDM_MODEL_PATH_MAX];    /* ASF (or the first BVH) as given */
    char skel_abspath[GPDM_MODEL_PATH_MAX]; /* its absolute path at learning time */
    int nmotion;
    char (*motion_path)[GPDM_MODEL_PATH_MAX]; /* nmotion training files as given (owned) */
    gpdm_pose_codec codec;                    /* motions <-> pose vectors (owned) */
    /* sizes */
    int N, D, q, S;
    int *starts; /* S + 1 (owned) */
    /* model */
    double lambda;
    gpdm_obj_wmode w_mode; /* W_OFF, or W_FIXED (closed-form), W_LEARN */
    unsigned fix_a, fix_b; /* held hyperparameters, as the objective uses them */
    double kappa2;         /* W prior variance */
    double a[4], b[3];
    double *w; /* D (owned) */
    double *X; /* N x q (owned) */
    double *Y; /* N x D (owned) */
    /* how it was learned */
    gpdm_learn_settings settings;
    double objective;      /* final L */
    double objective_init; /* L at the PCA start */
    double gnorm_inf;      /* |g|_inf at the end */
    int iterations;
    int lead_rest;             /* leading rest-pose frames left out, all sequences (LEAD REST) */
    char stop_reason[32];      /* gpdm_opt_strstatus names */
    double jitter_y, jitter_x; /* largest jitter any accepted evaluation used */
    /* learning curve (see LEARNING CURVE; owned; may be empty) */
    int curve_n, curve_cap;
    double *curve;
} gpdm_model;

void gpdm_model_init(gpdm_model *m);
void gpdm_model_free(gpdm_model *m);
/* Allocates starts, w (set to 1), X, Y (zeroed), motion_path for these sizes. */
int gpdm_model_alloc(gpdm_model *m, int N, int D, int q, int S, int nmotion, gpdm_err *err);

/* Appends one learning-curve row (iteration, f, gnorm_inf, rms), growing the array.
 * GPDM_ERR_NOMEM. gpdm_model_curve_clear drops all rows (keeps nothing allocated). */
int gpdm_model_curve_push(gpdm_model *m, double iteration, double f, double gnorm_inf, double rms,
                          gpdm_err *err);
void gpdm_model_curve_clear(gpdm_model *m);

/* Objective problem over the model (borrows m->Y, m->starts, m->w; see OWNERSHIP). */
void gpdm_model_problem(const gpdm_model *m, gpdm_obj_problem *p /* OUT */);
/* theta (OUT, gpdm_obj_nparams(p) long) of the model's X, a, b, w for problem p. */
int gpdm_model_theta(const gpdm_model *m, const gpdm_obj_problem *p, double *theta /* OUT */,
                     gpdm_err *err);
/* Copies a theta back into the model (X, free hyperparameters, w in W_LEARN). */
void gpdm_model_set_theta(gpdm_model *m, const gpdm_obj_problem *p, const double *theta);
/* Every term of L at the model's state (reference evaluation). */
int gpdm_model_terms(const gpdm_model *m, gpdm_obj_terms *t /* OUT */, gpdm_err *err);

/* Mean reconstruction mu_Y(x) = K_Y(x, X) K_Y^-1 Y for T latent points Xq (T x q, ld T),
 * NOT including the pose mean (add codec.col_mean for poses). The cross-kernel has no
 * noise term (x treated as new points). Yq: T x D, ld T (OUT). */
int gpdm_model_reconstruct(const gpdm_model *m, const double *Xq, int T, double *Yq /* OUT */,
                           gpdm_err *err);

/* Reconstruction RMS of the training poses at the model's X and b: the RMS over all N
 * frames and the ANGLE columns (root orientation and joint angles, degrees; all columns
 * when there are none) of Y - mu_Y(X), mu_Y as gpdm_model_reconstruct. Computed without the
 * cross-kernel product: with K_Y = K + (1/b3 + j) I (j: the jitter the factorisation needed),
 * Y - K K_Y^-1 Y = (1/b3 + j) K_Y^-1 Y, so one Cholesky and one solve. work: NULL (allocated
 * here) or gpdm_model_recon_rms_work_size(m) doubles. */
size_t gpdm_model_recon_rms_work_size(const gpdm_model *m);
int gpdm_model_recon_rms(const gpdm_model *m, double *work, double *rms /* OUT */, gpdm_err *err);
/* The same RMS from a K_Y^-1 Y already at hand (By: N x D, ld ldb, of K_Y = K + (1/b3 +
 * jitter) I at the model's X and b, e.g. an evaluation's, gpdm_obj_backend_solved_y): no
 * factorisation. Equal to gpdm_model_recon_rms to rounding (the same sum, column by column). */
int gpdm_model_recon_rms_solved(const gpdm_model *m, const double *By, int ldb, double jitter,
                                double *rms /* OUT */, gpdm_err *err);

/* Structural consistency (sizes, sequences, finite positive hyperparameters, codec D, every
 * value finite). GPDM_ERR_INVALID with a message. */
int gpdm_model_check(const gpdm_model *m, gpdm_err *err);

const char *gpdm_model_wmode_name(gpdm_obj_wmode w);

#endif
