/* gpdm_sparse: the SPARSE (inducing-point) form of the GPDM negative log posterior L and its
 * full gradient, for learning on thousands of frames: the reference implementation (scalar
 * C over LAPACKE/CBLAS). Derivation, cost and measured error: docs/sparse.md.
 *
 * APPROXIMATION. Both GPs of gpdm_objective.h - the pose GP (K_Y, RBF + 1/b3 noise, inputs
 * the N latent points x_i) and the dynamics GP (K_X, RBF + linear + 1/a4 noise, inputs the
 * N_d pairs u_t = [x_{t-1}; x_{t-2}]) - have their noise-free kernel matrix K_f replaced by
 * the Nystrom form Q = K_nm K_mm^-1 K_mn over m inducing inputs, the noise kept on the
 * diagonal:
 *   DTC  (deterministic training conditional, projected process; Lawrence 2007, GPy's
 *        sparse GP-LVM):  Sigma = Q + s I
 *   FITC (fully independent training conditional): Sigma = Q + diag(K_f - Q) + s I
 * (s = 1/b3 for Y, 1/a4 for X). L is the exact objective's with K_Y, K_X replaced by
 * Sigma_Y, Sigma_X: D/2 ln|Sigma_Y| + 1/2 tr(Sigma_Y^-1 Y W^2 Y^T) and
 * lambda (q/2 ln|Sigma_X| + 1/2 tr(Sigma_X^-1 X_out X_out^T)), computed by the Woodbury
 * identity and the matrix-determinant lemma in O(n m^2 + n m d); no n x n matrix is ever
 * formed. Everything else of L - the W terms, the start priors, the hyperpriors, the
 * constants, lambda = 0, the W modes, clamping, held hyperparameters - is exactly
 * gpdm_objective.h's, so theta, its layout (gpdm_obj_layout_get), gpdm_obj_pack/unpack and
 * gpdm_obj_terms are shared with the exact objective.
 *
 * TIED INDUCING INPUTS. The inducing inputs are not parameters: Z_Y = the rows I of X and
 * Z_X = the rows J of U (the pair inputs), I and J index sets chosen once from the problem -
 * evenly spaced in time or spread over the poses (gpdm_sparse_place_sets: both depend on Y and
 * the sequences only, never on theta) - so the gradient with respect to X flows through both
 * arguments of K_nm and through K_mm. m_Y = min(M, N), m_X = min(M, N_d). With M >= N every point is an
 * inducing point, Q = K_f and L, gradient equal the exact ones (to roundoff, and to the
 * jitter below).
 *
 * JITTER. K_mm gets jitter_rel * mean(diag K_mm) on its diagonal always (the floor; default
 * GPDM_SPARSE_JITTER_REL = 1e-12, the first step of gpdm_linalg_chol's escalation), and when
 * Cholesky still refuses it, gpdm_linalg_chol's escalation on top (1e-12, 1e-11, ... up to
 * 1e-4 of the mean diagonal). As in the exact objective the jitter is treated as a constant
 * by the gradient; jitter_y / jitter_x report the escalation beyond the floor (0 when the
 * floor sufficed, as the exact objective reports 0 when no jitter was needed).
 * At M = N the jitter e changes Q + s I by at most e in every direction: the floor must stay
 * far below the noise s, and the learned dynamics noise 1/a4 reaches the clamp 1e-6
 * (docs/sparse.md, "Jitter", measures 1e-10 and 1e-8 against it).
 * OWNERSHIP. As gpdm_objective.h: the problem is borrowed; gpdm_sparse_work owns every buffer
 * (allocated once in gpdm_sparse_work_init, freed by the idempotent gpdm_sparse_work_free);
 * evaluation never allocates. A work struct is bound to the problem's sizes and sequences
 * and to M and the kind; lambda, W mode, fixed masks, a, b, w, kappa^2 may change between
 * calls. Not thread-safe per work struct. Errors: GPDM_ERR_INVALID (bad options, work does
 * not match), GPDM_ERR_NUMERIC (non-finite input, K_mm not PD after jitter, non-finite
 * result), GPDM_ERR_NOMEM; the message is one line starting "sparse objective:". */
#ifndef GPDM_SPARSE_H
#define GPDM_SPARSE_H

#include <stddef.h>

#include "core/gpdm_status.h"
#include "model/gpdm_model.h"
#include "model/gpdm_objective.h"

/* Default jitter floor on K_mm, relative to its mean diagonal (docs/sparse.md, "Jitter"). */
#define GPDM_SPARSE_JITTER_REL 1e-12

typedef enum gpdm_sparse_kind {
    GPDM_SPARSE_DTC = 0, /* Sigma = Q + s I */
    GPDM_SPARSE_FITC     /* Sigma = Q + diag(K_f - Q) + s I */
} gpdm_sparse_kind;

typedef enum gpdm_sparse_place {
    GPDM_SPARSE_PLACE_EVEN = 0, /* evenly spaced in time (gpdm_sparse_index_sets) */
    GPDM_SPARSE_PLACE_SPREAD    /* farthest-point over the poses (gpdm_sparse_place_sets) */
} gpdm_sparse_place;

typedef struct gpdm_sparse_opts {
    int M;                   /* inducing points per GP, >= 1 (capped at N and N_d) */
    gpdm_sparse_kind kind;   /* DTC (default) or FITC */
    gpdm_sparse_place place; /* how I and J are chosen (default GPDM_SPARSE_PLACE_EVEN) */
    double jitter_rel;     /* floor on K_mm, relative to its mean diagonal, in [0, 1e-2];
                            * < 0 means GPDM_SPARSE_JITTER_REL */
} gpdm_sparse_opts;

/* M inducing points, DTC, evenly spaced, the default jitter floor. */
void gpdm_sparse_opts_init(gpdm_sparse_opts *o /* OUT */, int M);
/* GPDM_ERR_INVALID (with a message) for M < 1, an unknown kind or placement, a jitter floor
 * out of range. */
int gpdm_sparse_opts_check(const gpdm_sparse_opts *o, gpdm_err *err);
/* "dtc" / "fitc"; parse returns 1 and sets *k on those two words, else 0. */
const char *gpdm_sparse_kind_name(gpdm_sparse_kind k);
int gpdm_sparse_kind_parse(const char *s, gpdm_sparse_kind *k /* OUT */);
/* "even" / "spread"; parse as for the kind. */
const char *gpdm_sparse_place_name(gpdm_sparse_place pl);
int gpdm_sparse_place_parse(const char *s, gpdm_sparse_place *pl /* OUT */);

/* The inducing sets for M over problem p (sequences checked by the caller): iy = I (OUT, m_Y =
 * min(M, N) frame indices) and jx = J (OUT, m_X = min(M, N_d) dynamics-pair indices, pairs ordered
 * by frame as in gpdm_objective.h), both strictly increasing. Each sequence s gets a share
 * proportional to its length (largest remainder; frames n_s for I, pairs n_s - 2 for J), placed
 * evenly inside it: start_s + floor((2j + 1) n_s / (2 m_s)), j = 0 .. m_s - 1; a sequence
 * may get none when M is smaller than S. Deterministic. Either array may be NULL. */
void gpdm_sparse_index_sets(const gpdm_obj_problem *p, int M, int *iy /* OUT */, int *jx /* OUT */);

/* The inducing sets for M over problem p by placement pl, same sizes and order as
 * gpdm_sparse_index_sets. EVEN: gpdm_sparse_index_sets. SPREAD (docs/sparse.md section 12):
 * deterministic farthest-point (max-min distance) selection over the training poses, so rare
 * poses get points and repeated cycles few. I over the frames, distance |y_i - y_j| (the rows
 * of p->Y as the objective's trace term weights them at the start, W = 1); J over the pairs,
 * distance |[y_{t-1}; y_{t-2}] - [y_{t'-1}; y_{t'-2}]| (the pair inputs in pose space). Seeds:
 * the first frame (first pair) of every sequence that has one when m >= S, else of sequence 0
 * only; then repeatedly the point farthest from those chosen (ties: the lowest index); the set
 * is returned sorted. A function of Y and the sequences alone, never of X: the learning's
 * start, every evaluation, --resume and the sampling predictors (gen/gen_pred.c) get the same
 * sets. m >= n gives every point. O(n m D). GPDM_ERR_NOMEM (scratch of n doubles) or
 * GPDM_ERR_INVALID (unknown placement), without a message. Either array may be NULL. */
int gpdm_sparse_place_sets(const gpdm_obj_problem *p, int M, gpdm_sparse_place pl,
                           int *iy /* OUT */, int *jx /* OUT */);

/* One GP's state (internal; the fields are documented in gpdm_sparse.c). */
typedef struct gpdm_sparse_gp {
    int n, m, d, din;
    double *Knm, *Rnm, *Kmm, *Rmm, *Lm, *Vt, *S1, *F, *Ap, *Gm;
    double *lam, *kd, *g, *B, *Bw, *Z, *H;
    double *Zc, *EZ, *EtX, *rs, *cs;
    double jitter, ldet;
} gpdm_sparse_gp;

typedef struct gpdm_sparse_work {
    int N, D, q, S, Nd, M, my, mx; /* sizes it was built for; m_Y, m_X inducing points */
    gpdm_sparse_kind kind;
    double jitter_rel;         /* the floor in use */
    int *starts;               /* S: copy of the problem's sequence starts */
    int *iy, *jx;              /* m_Y frames, m_X pair indices (gpdm_sparse_place_sets) */
    int *pair_t;               /* N_d: output frame of each dynamics pair */
    int *cols;                 /* D: scratch for gpdm_sparse_model_rms */
    double *mem;               /* one block holding every buffer below and in y, x */
    gpdm_sparse_gp y, x;       /* the pose GP (n = N, d = D) and the dynamics GP */
    double *U, *dU, *Xo;       /* N_d x 2q inputs, their gradient, N_d x q outputs */
    double *cy, *wv, *wact;    /* D: y_k^T Sigma_Y^-1 y_k; w in use; ln w_k live */
    double *scratch;           /* max(N, m) */
    double *theta;             /* gpdm_obj_nparams: scratch for gpdm_sparse_model_rms */
    double jitter_y, jitter_x; /* escalated jitter on K_mm of Y, X in the last evaluation
                                * (beyond the floor; 0: none) */
} gpdm_sparse_work;

/* Number of doubles gpdm_sparse_work_init allocates (0 for impossible sizes). */
size_t gpdm_sparse_work_size(const gpdm_obj_problem *p, const gpdm_sparse_opts *o);
/* Checks problem and options, allocates the workspace, fixes iy and jx. On failure *w is left
 * freed. */
int gpdm_sparse_work_init(gpdm_sparse_work *w, const gpdm_obj_problem *p, const gpdm_sparse_opts *o,
                          gpdm_err *err);
void gpdm_sparse_work_free(gpdm_sparse_work *w);

/* The sparse L at theta into *f; its full gradient into grad (gpdm_obj_nparams long) unless
 * NULL. Statuses as gpdm_obj_eval. */
int gpdm_sparse_eval(const gpdm_obj_problem *p, const double *theta, double *f /* OUT */,
                     double *grad /* OUT, may be NULL */, gpdm_sparse_work *w, gpdm_err *err);
/* Every term of the sparse L (y_logdet, y_trace, x_logdet, x_trace with Sigma in place of
 * K; the others as the exact objective). total = gpdm_sparse_eval's f. Afterwards w->y and
 * (lambda > 0) w->x hold each GP's factor state of gpdm_sparse.c's table - Lm, Ap (the factor
 * of A'), Z, lam - and w->U the pairs: what gen/gen_pred.c builds the sampling predictors of
 * (docs/sparse.md section 10). */
int gpdm_sparse_terms_eval(const gpdm_obj_problem *p, const double *theta,
                           gpdm_obj_terms *t /* OUT */, gpdm_sparse_work *w, gpdm_err *err);
/* Closed-form W with Sigma_Y in place of K_Y: w_k^2 = N / (y_k^T Sigma_Y^-1 y_k + 1/kappa^2). */
int gpdm_sparse_w_update(const gpdm_obj_problem *p, const double *theta, double *w_out /* OUT */,
                         gpdm_sparse_work *w, gpdm_err *err);

/* Every term of the sparse L at model m's state (as gpdm_model_terms, with its own workspace:
 * O(N m) memory, never N x N). */
int gpdm_sparse_model_terms(const gpdm_model *m, const gpdm_sparse_opts *o,
                            gpdm_obj_terms *t /* OUT */, gpdm_err *err);

/* Reconstruction RMS of model m (as gpdm_model_recon_rms: over all frames and the angle
 * columns, all columns when there are none) of the sparse predictive mean at the training
 * inputs, mu = Q Sigma_Y^-1 Y, i.e. RMS of the residual Y - mu = (Sigma_Y - Q) Sigma_Y^-1 Y
 * (s Sigma_Y^-1 Y for DTC). O(N m^2): what `gpdm learn --inducing` records in the learning
 * curve. w must have been built for m's problem. */
int gpdm_sparse_model_rms(const gpdm_model *m, gpdm_sparse_work *w, double *rms /* OUT */,
                          gpdm_err *err);

#endif
