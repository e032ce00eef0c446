/* gpdm_objective: the REFERENCE (scalar double, LAPACKE) GPDM negative log posterior L and
 * its full gradient, exactly as docs/gpdm-spec.md section 2 defines them, plus the
 * closed-form W update and a per-term breakdown of L.
 *
 *   L = D/2 ln|K_Y| + 1/2 tr(K_Y^-1 Y W^2 Y^T) - N ln|W| + sum_k w_k^2/(2 kappa^2)
 *     + lambda ( q/2 ln|K_X| + 1/2 tr(K_X^-1 X_out X_out^T)
 *                + sum_seq (1/2 |x_1|^2 + 1/2 |x_2 - x_1|^2) )
 *     + sum_j ln a_j + sum_j ln b_j
 *     + (N D/2 + lambda (N_d q/2 + S q)) ln(2 pi) - D ln 2 + D/2 ln(2 pi kappa^2)
 *
 *   k_Y(x, x') = b1 exp(-b2/2 |x - x'|^2) + delta/b3
 *   k_X(u, u') = a1 exp(-a2/2 |u - u'|^2) + a3 u.u' + delta/a4,  u_t = [x_{t-1}; x_{t-2}]
 *
 * LAYOUT. Every matrix is column-major with a leading dimension: Y is N x D with element
 * (i, k) at Y[i + k*ldy]; X is N x q at X[i + d*N] (inside theta, ld = N).
 *
 * SEQUENCES. S sequences; starts[s] is the 0-based first frame of sequence s; starts[0] = 0,
 * strictly increasing, the last sequence ends at N. RULE: every sequence must have at least
 * 2 frames (a 1-frame sequence has no x_2 for the start prior and is refused with
 * GPDM_ERR_INVALID). A 2-frame sequence is allowed and has no dynamics pair. Hence
 * N_d = N - 2S exactly; frame t is a dynamics output iff it is the 3rd or later frame of its
 * sequence. N_d = 0 is allowed (K_X is then empty: ln|K_X| = 0, no trace term; only the start
 * priors remain in the dynamics term). Pairs are ordered by frame.
 *
 * W MODES. GPDM_OBJ_W_LEARN: ln w_k are in theta, and b1 is held fixed (at problem->b[0],
 * normally 1) whatever fix_b says, to remove the b1 c^2, b3 / c^2, w c redundancy.
 * GPDM_OBJ_W_FIXED: w is held at problem->w (the optimiser may update it with
 * gpdm_obj_w_update between runs, as the reference code does every 10 iterations); all W terms
 * of L (-N ln|W|, the prior and its constants) are included. GPDM_OBJ_W_OFF: w_k = 1 and the
 * W terms of L (-N ln|W|, sum w^2/(2 kappa^2), -D ln 2 + D/2 ln(2 pi kappa^2)) are left out:
 * the paper's model exactly.
 *
 * PARAMETER VECTOR theta (length gpdm_obj_nparams):
 *   [ X (N*q, column-major) ; ln a_j for each j = 1..4 not held ; ln b_j for each j = 1..3
 *     not held ; ln w_1 .. ln w_D (only in GPDM_OBJ_W_LEARN) ]
 * A held hyperparameter takes its value from problem->a / problem->b. Use gpdm_obj_layout for
 * the offsets, gpdm_obj_pack / gpdm_obj_unpack to convert.
 *
 * CLAMPING. Every hyperparameter (a_j, b_j, w_k) is clamped to [GPDM_OBJ_HYP_MIN,
 * GPDM_OBJ_HYP_MAX] = [1e-6, 1e6] before use, and ALL of L (kernels, the ln a / ln b
 * hyperprior sums, the W terms) is evaluated at the clamped value. So L is flat in ln h
 * outside [ln 1e-6, ln 1e6] and the gradient component is exactly 0 there: gradient and value
 * stay consistent (and L stays bounded below in that direction: an unclamped 1/a prior would
 * let an unused hyperparameter slide to -inf). Inside the range nothing changes.
 *
 * lambda >= 0: 1 = GPDM, D/q = balanced GPDM, 0 = plain GP-LVM (K_X is then not even built;
 * the a-gradient is then just the hyperprior's +1, so an optimiser should hold a fixed).
 *
 * JITTER. A K that Cholesky refuses is retried with jitter (gpdm_linalg_chol, up to 1e-4 of
 * its mean diagonal); the jitter used is reported in the work struct / terms, and L, gradient
 * are those of K + jitter*I (the gradient formulas are unchanged, jitter is a constant).
 * Still not PD, or any non-finite input / result: GPDM_ERR_NUMERIC. NaN is never returned.
 *
 * OWNERSHIP. gpdm_obj_problem only borrows Y, starts and w: the caller keeps them alive and
 * unchanged while evaluating (w may be changed between calls in GPDM_OBJ_W_FIXED mode).
 * gpdm_obj_work owns its buffers (one allocation in gpdm_obj_work_init, released by the
 * idempotent gpdm_obj_work_free); evaluation never allocates. A work struct is bound to the
 * sizes (N, D, q, sequences) of the problem it was initialised for; lambda, W mode, fixed
 * masks, a, b, w, kappa^2 may change between calls. Not thread-safe per work struct.
 *
 * THREADS. One evaluation has two independent halves: the reconstruction side (K_Y, its
 * factor and inverse, the products and the contraction) and the dynamics side (the pairs,
 * K_X, its factor and inverse, the contraction; only when lambda > 0). With
 * gpdm_obj_work_set_threads(w, 2) the dynamics side runs on a second thread: a worker the
 * call starts (gpdm_obj_work_free or set_threads(w, 1) ends it) and each evaluation wakes;
 * an evaluation takes the job back and runs it itself when the worker has not started it by
 * the time the reconstruction side is done (a busy machine), so it never waits for a
 * thread that got no CPU. The result - L, every gradient component, the terms, the
 * jitter, the status and the error message - is BIT-IDENTICAL to one thread's: each side
 * has its own buffers, Cholesky scratch, jitter field and error record, and the dynamics
 * side's dL/dX is added into the gradient after the reconstruction side's, in one fixed
 * order, on the calling thread. When both sides fail the reconstruction side's error is the
 * one reported, as on one thread. The two threads call OpenBLAS / LAPACKE at once: that is
 * safe with the pthreads (or OpenMP) OpenBLAS, at one BLAS thread per caller as `gpdm` runs
 * it (OPENBLAS_NUM_THREADS). lambda = 0, and fewer than 40 dynamics pairs (where the
 * hand-off costs what it saves), evaluate on the calling thread only. The two sides are
 * about equal in cost (measured at N 64-316, D 46, q 3: within 5 %); on 2 idle cores an
 * evaluation takes 0.52-0.63x the time of one thread's from N 48 to 500. */
#ifndef GPDM_OBJECTIVE_H
#define GPDM_OBJECTIVE_H

#include <stddef.h>

#include "core/gpdm_status.h"

#define GPDM_OBJ_HYP_MIN 1e-6
#define GPDM_OBJ_HYP_MAX 1e6
#define GPDM_OBJ_KAPPA2_DEFAULT 1e6

typedef enum gpdm_obj_wmode {
    GPDM_OBJ_W_OFF = 0, /* w_k = 1, no W terms */
    GPDM_OBJ_W_FIXED,   /* w = problem->w held, W terms included */
    GPDM_OBJ_W_LEARN    /* ln w in theta, b1 held */
} gpdm_obj_wmode;

typedef struct gpdm_obj_problem {
    const double *Y;   /* N x D, column-major, ld ldy, columns already mean-subtracted */
    int ldy;           /* >= N */
    int N, D, q;       /* frames, pose dimension, latent dimension (all >= 1) */
    int S;             /* number of sequences (>= 1) */
    const int *starts; /* S start frames (see SEQUENCES above) */
    double lambda;     /* dynamics weight, >= 0 */
    gpdm_obj_wmode w_mode;
    unsigned fix_a;    /* bit j set: a_{j+1} held at a[j] (0xF: all of a held) */
    unsigned fix_b;    /* bit j set: b_{j+1} held at b[j] (bit 0 implied by W_LEARN) */
    double a[4];       /* values of held a_j (all > 0) */
    double b[3];       /* values of held b_j (all > 0) */
    const double *w;   /* D values for GPDM_OBJ_W_FIXED (NULL = all ones); unused otherwise */
    double kappa2;     /* W prior variance; <= 0 means GPDM_OBJ_KAPPA2_DEFAULT */
} gpdm_obj_problem;

/* Defaults of the reference code: lambda 1, W learned, nothing else held, b = (1, 1, e),
 * a = (0.1, 1, 0.9, e), kappa^2 = 1e6. Y, ldy, sizes and sequences are zeroed: fill them. */
void gpdm_obj_problem_defaults(gpdm_obj_problem *p);
/* Checks sizes, sequences (rule above), lambda, held values. GPDM_ERR_INVALID if bad. */
int gpdm_obj_problem_check(const gpdm_obj_problem *p, gpdm_err *err);

/* Offsets into theta. ia[j] / ib[j] / iw = index of ln a_{j+1} / ln b_{j+1} / ln w_1 in theta,
 * -1 where held (iw = -1 unless W_LEARN). */
typedef struct gpdm_obj_layout {
    size_t n;          /* length of theta */
    size_t nx;         /* N*q: X occupies theta[0 .. nx-1] */
    int ia[4], ib[3];
    long iw;
} gpdm_obj_layout;

void gpdm_obj_layout_get(const gpdm_obj_problem *p, gpdm_obj_layout *lay /* OUT */);
size_t gpdm_obj_nparams(const gpdm_obj_problem *p);

/* theta (OUT, gpdm_obj_nparams long) from X (N x q, ld ldx) and the hyperparameters.
 * a, b: 4 and 3 values; only the entries that are in theta are read. w: D values, read only
 * in W_LEARN (NULL = ones). All read values must be finite and > 0 (GPDM_ERR_INVALID). */
int gpdm_obj_pack(const gpdm_obj_problem *p, const double *X, int ldx, const double a[4],
                  const double b[3], const double *w, double *theta /* OUT */, gpdm_err *err);
/* The reverse, with held entries taken from the problem and every hyperparameter clamped
 * as the objective uses it. Any OUT pointer may be NULL. X: N x q, ld N. w: D values (the
 * W_FIXED values, ones in W_OFF). */
void gpdm_obj_unpack(const gpdm_obj_problem *p, const double *theta, double *X /* OUT */,
                     double a[4] /* OUT */, double b[3] /* OUT */, double *w /* OUT */);

/* The hyperparameters as every form of L uses them (the reference, the sparse objective,
 * the OpenCL backend): a_j, b_j and w_k from theta (exp, clamped as CLAMPING says) or, where
 * held, from the problem (clamped); act_* / wact = 1 where d/d ln h is live (in theta and
 * not clamped), else 0. wv, wact: D values each (OUT; w = 1 in W_OFF). */
typedef struct gpdm_obj_hyp {
    double a[4], b[3];
    double act_a[4], act_b[3];
} gpdm_obj_hyp;
void gpdm_obj_resolve(const gpdm_obj_problem *p, const gpdm_obj_layout *lay, const double *theta,
                      gpdm_obj_hyp *h /* OUT */, double *wv /* OUT */, double *wact /* OUT */);

/* Workspace. Fields after the buffers are diagnostics of the last evaluation. */
typedef struct gpdm_obj_work {
    int N, D, q, S, Nd;     /* sizes it was built for */
    int *pair_t;            /* Nd: output frame t of each dynamics pair */
    double *mem;            /* one block holding every buffer below */
    double *Ky, *Gy, *Ry;   /* N x N: factor of K_Y, inverse then dL/dK_Y then the gradient
                             * contraction's matrix, RBF part (Gy, Ry: lower triangle and
                             * diagonal only) */
    double *By, *BWy, *cy;  /* N x D: K_Y^-1 Y, K_Y^-1 Y W; D: diag(Y^T K_Y^-1 Y) */
    double *Kx, *Gx, *Rx;   /* Nd x Nd, same roles for K_X */
    double *U, *Xo, *Bx;    /* Nd x 2q inputs, Nd x q outputs, K_X^-1 X_out */
    double *dU;             /* Nd x 2q */
    double *wv, *wact;      /* D: w in use (clamped), 1/0 = ln w_k free and not clamped */
    double *scratch;        /* max(N, Nd): K_Y's Cholesky scratch */
    double *scratch_x;      /* Nd: K_X's Cholesky scratch (the dynamics side's own) */
    int threads;            /* 1 (gpdm_obj_work_init's default) or 2: see THREADS */
    void *worker;           /* threads 2: the second thread (internal) */
    double jitter_y, jitter_x; /* jitter added to K_Y, K_X in the last evaluation */
} gpdm_obj_work;

/* Number of doubles gpdm_obj_work_init allocates for this problem (size query). */
size_t gpdm_obj_work_size(const gpdm_obj_problem *p);
/* Checks the problem and allocates the workspace. On failure *w is left freed. */
int gpdm_obj_work_init(gpdm_obj_work *w, const gpdm_obj_problem *p, gpdm_err *err);
/* Idempotent; accepts a zeroed or partly built struct. */
void gpdm_obj_work_free(gpdm_obj_work *w);
/* Threads of the evaluations with w (see THREADS): n <= 1 one (the default; ends the worker),
 * n >= 2 two (starts it; one when it cannot be started). Returns the count now in effect (1
 * or 2). Any time between evaluations, after gpdm_obj_work_init. */
int gpdm_obj_work_set_threads(gpdm_obj_work *w, int n);

/* L at theta into *f (OUT); the full gradient dL/dtheta into grad (OUT, gpdm_obj_nparams
 * long) unless grad is NULL. Returns GPDM_OK, GPDM_ERR_INVALID (work does not match problem,
 * bad problem) or GPDM_ERR_NUMERIC (non-finite theta, K not PD after jitter, non-finite
 * result); *f and grad are unspecified unless GPDM_OK. */
int gpdm_obj_eval(const gpdm_obj_problem *p, const double *theta, double *f /* OUT */,
                  double *grad /* OUT, may be NULL */, gpdm_obj_work *work, gpdm_err *err);

/* K_X of the dynamics GP (spec section 2) over the Nd inputs U (Nd x q2, column-major,
 * leading dimension Nd) with a = {a1, a2, a3, a4}: K[i + j Nd] = a1 exp(-a2/2 |u_i - u_j|^2)
 * + a3 u_i.u_j + delta_ij / a4, both triangles. R (Nd x Nd) receives the RBF part in its
 * lower triangle, or is NULL and col (Nd doubles) is the scratch. The one construction of
 * K_X: the objective and the generation's predictor (gen_dyn.c) both build through it, so
 * the two are equal bit for bit. */
void gpdm_obj_kx_build(int Nd, int q2, const double *U, const double a[4], double *K,
                       double *R /* OUT, may be NULL */, double *col);

/* Every term of L separately (for `gpdm info`). total = the sum = gpdm_obj_eval's f. */
typedef struct gpdm_obj_terms {
    double y_logdet;   /* D/2 ln|K_Y| */
    double y_trace;    /* 1/2 tr(K_Y^-1 Y W^2 Y^T) */
    double w_logdet;   /* -N ln|W| (0 in W_OFF) */
    double w_prior;    /* sum_k w_k^2 / (2 kappa^2) (0 in W_OFF) */
    double x_logdet;   /* lambda q/2 ln|K_X| */
    double x_trace;    /* lambda/2 tr(K_X^-1 X_out X_out^T) */
    double x_start;    /* lambda sum_seq (1/2 |x_1|^2 + 1/2 |x_2 - x_1|^2) */
    double hyp_a;      /* sum_j ln a_j (not multiplied by lambda) */
    double hyp_b;      /* sum_j ln b_j */
    double constant;   /* (N D/2 + lambda (N_d q/2 + S q)) ln 2pi [- D ln 2 + D/2 ln(2pi kappa^2)] */
    double total;
    double jitter_y, jitter_x;
    int Nd;
} gpdm_obj_terms;

int gpdm_obj_terms_eval(const gpdm_obj_problem *p, const double *theta,
                        gpdm_obj_terms *t /* OUT */, gpdm_obj_work *work, gpdm_err *err);

/* The W terms of L (call only when w_mode != W_OFF): w_logdet, w_prior into t and their
 * constants added to t->constant; with grad, dL/d ln w_k at grad[lay->iw + k]. wv, wact as
 * gpdm_obj_resolve gives them; cy: D values, (Y^T Sigma^-1 Y)_kk, or w_k^2 times that when
 * cy_weighted (the OpenCL CPU form reads it so). Shared by every form of L. */
void gpdm_obj_w_terms(const gpdm_obj_problem *p, const gpdm_obj_layout *lay, const double *wv,
                      const double *wact, const double *cy, int cy_weighted, double *grad,
                      gpdm_obj_terms *t);
/* The start priors sum_seq (1/2 |x_1|^2 + 1/2 |x_2 - x_1|^2) at X (N x q, ld N), before the
 * lambda factor; with gX (N x q), adds their lambda-weighted gradient into it. */
double gpdm_obj_start_prior(const gpdm_obj_problem *p, const double *X, double *gX);

/* Closed-form W for the X and b in theta: w_k^2 = N / ((Y^T K_Y^-1 Y)_kk + 1/kappa^2), the
 * minimiser of L over W with everything else held. w_out: D values (OUT). Works in any W mode
 * (W itself does not enter K_Y). */
int gpdm_obj_w_update(const gpdm_obj_problem *p, const double *theta, double *w_out /* OUT */,
                      gpdm_obj_work *work, gpdm_err *err);

#endif
