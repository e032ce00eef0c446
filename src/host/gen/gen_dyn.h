/* gen_dyn: the REFERENCE (scalar double, CBLAS/LAPACKE) dynamics predictor of a learned GPDM
 * and the energy E of new latent trajectories with its gradient, exactly as
 * docs/gpdm-spec.md section 3 defines them; mean prediction and trajectory optimisation.
 * The HMC reference and the OpenCL kernels are tested against this module. The formulas
 * below are the exact form; the sparse form (gen_pred.h) runs them over inducing pairs
 * (PREDICTOR FORMS).
 *
 *   k_X(u, u') = a1 exp(-a2/2 |u - u'|^2) + a3 u.u' + delta/a4,  u_t = [x_{t-1}; x_{t-2}]
 *   mu(u)      = A^T k_X(u),  A = K_X^-1 X_out                         (spec eqs. 10-11)
 *   sigma^2(u) = k_X(u, u) - k_X(u)^T K_X^-1 k_X(u),  k_X(u, u) = a1 + a3 |u|^2 + 1/a4
 *
 * A new trajectory X^ = (x^_1 .. x^_T) has fixed starts x^_1, x^_2 and M = T - 2 dynamics
 * pairs (u^_t, x^_t), t = 3..T. With K_* = [k_X(u_i, u^_t)] (N_d x M, no noise: the noise
 * sits on the diagonal of the joint matrix by index), K_** = [k_X(u^_s, u^_t)] (M x M, 1/a4
 * on its diagonal), S = K_** - K_*^T K_X^-1 K_* and R = X^_out - K_*^T A (row t: x^_t -
 * mu(u^_t)):
 *
 *   GPDM_DYN_JOINT  (default)  E = q/2 ln|S| + 1/2 tr(S^-1 R R^T)
 *   GPDM_DYN_MARKOV            E = sum_t [ q/2 ln S_tt + |R_t|^2 / (2 S_tt) ],  S_tt = sigma^2(u^_t)
 *
 * E is the joint dynamics energy of [training; new] minus the terms that do not depend on
 * X^ (q/2 ln|K_X| + 1/2 tr(K_X^-1 X_out X_out^T), the start priors, ln 2pi constants), so
 * differences E(X^1) - E(X^2) equal those of Wang's reference code.
 *
 * GRADIENT (both forms). With Beta = dE/dR and G = dE/dS (symmetric):
 *   joint:  Beta = S^-1 R,  G = q/2 S^-1 - 1/2 Beta Beta^T
 *   markov: Beta_t = R_t / S_tt,  G = diag(q/(2 S_tt) - |R_t|^2 / (2 S_tt^2))
 * and P = K_X^-1 K_*:  dE/dK_** = G,  dE/dK_* = H = -2 P G - A Beta^T,  dE/dX^_out = Beta.
 * Then dE/du^_m = sum_i H_im dk(u^_m, u_i)/du^_m + sum_{s != m} 2 G_sm dk(u^_m, u^_s)/du^_m
 * + G_mm 2 a3 u^_m with dk(u, v)/du = -a2 (u - v) k_rbf(u, v) + a3 v, and each u^_m is split
 * back onto x^_{t-1} (first q entries) and x^_{t-2} (last q). This equals the spec's
 * dE/dK_all = q/2 K_all^-1 - 1/2 K_all^-1 Z Z^T K_all^-1 restricted to the new blocks.
 *
 * LAYOUTS.
 * - Training latents X: N x q column-major with leading dimension ldx (as the objective:
 *   coordinate d of frame i at X[i + d*ldx]).
 * - Inside gpdm_dyn (column-major, ld N_d): X_in N_d x 2q (U[i + d*N_d], d < q: x_{t-1},
 *   d >= q: x_{t-2}), X_out N_d x q, L N_d x N_d (lower Cholesky factor of K_X + jitter I;
 *   the strict upper triangle holds K_X), A N_d x q. Pairs are ordered by frame, per
 *   sequence, exactly as gpdm_objective.c builds them, and K_X is built by the same loop, so
 *   L and A are bit-identical to the objective's at the same X and a.
 * - NEW trajectories are FRAME-MAJOR: coordinate k of frame t (0-based, t = 0..T-1) of
 *   chain c is Xh[(c*T + t)*q + k], i.e. each trajectory is a q x T column-major block and
 *   a batch is C such blocks back to back ([c][t][k]). The gradient has the same layout.
 *   Frames 0 and 1 are the fixed starts; the free variables of chain c are the contiguous
 *   (T-2)*q values at Xh + (c*T + 2)*q, which is what an optimiser or the HMC moves. The
 *   OpenCL kernels use this layout too.
 *
 * JITTER / FAILURES. K_X is factorised once, with the objective's jitter escalation
 * (gpdm_linalg_chol, GPDM_LINALG_JITTER_MAX_REL); the predictor, S and A all use K_X +
 * jitter I (reported in gpdm_dyn.jitter). S gets NO jitter (a jitter that switched on and
 * off between HMC steps would make E discontinuous): an S that Cholesky refuses, a
 * non-positive S_tt in markov mode, a non-finite trajectory or a non-finite result make
 * that chain fail (GPDM_ERR_NUMERIC). NaN is never returned.
 *
 * OWNERSHIP. gpdm_dyn copies what it needs (X is not kept) and owns its buffers; it is
 * read-only after gpdm_dyn_init, so any number of threads may evaluate with it, each with
 * its own gpdm_dyn_work (gpdm_dyn_predict/_mean with scratch == NULL use the dyn's own
 * scratch and are then not thread-safe). gpdm_dyn_work owns one allocation made by
 * gpdm_dyn_work_init; evaluation never allocates. Every _free is idempotent and accepts a
 * zeroed or partly built struct. All other arrays belong to the caller. */
#ifndef GPDM_GEN_DYN_H
#define GPDM_GEN_DYN_H

#include <stddef.h>

#include "core/gpdm_status.h"
#include "model/opt.h"

typedef enum gpdm_dyn_mode {
    GPDM_DYN_JOINT = 0, /* q/2 ln|S| + 1/2 tr(S^-1 R R^T), the spec's E (default) */
    GPDM_DYN_MARKOV     /* diagonal of S only: the paper's step-by-step eqs. 10-12 */
} gpdm_dyn_mode;

/* The precomputed predictor. Fields are read-only for users. Every energy and prediction
 * reads only (U, L, A, a): the PREDICTOR FORMS below differ in how those are made. */
typedef struct gpdm_dyn {
    int N, q, S, Nd;     /* training frames, latent dim, sequences (0, 0 for a predictor
                            from gpdm_dyn_init_predictor), predictor points: the N_d
                            dynamics pairs, or the inducing pairs of the sparse form */
    int inducing;        /* 0: the exact form; m > 0: made by gpdm_dyn_init_predictor, Nd = m */
    double a[4];         /* hyperparameters in use (clamped to [1e-6, 1e6]) */
    double jitter;       /* absolute jitter added to K_X's diagonal (0 if none); sparse form:
                            what its builder passed (gen_pred.h: K_mm's floor + escalation) */
    double *mem;         /* one allocation holding every buffer below */
    double *U;           /* N_d x 2q inputs */
    double *Xo;          /* N_d x q outputs (exact form; NULL otherwise) */
    double *L;           /* N_d x N_d lower factor of K_X + jitter I (exact form: the strict
                            upper triangle holds K_X; otherwise zeros) */
    double *A;           /* N_d x q, (K_X + jitter I)^-1 X_out */
    double *scratch;     /* 2 N_d, used by predict / mean when the caller passes none */
} gpdm_dyn;

/* Builds the predictor from trained latents X (N x q, ld ldx >= N), S sequences starting at
 * starts[] (starts[0] = 0, strictly increasing, every sequence >= 2 frames: the objective's
 * rule) and hyperparameters a[4] (finite and > 0, then clamped as the objective does).
 * At least one dynamics pair is required (N_d = N - 2S >= 1). GPDM_ERR_INVALID for bad
 * arguments, GPDM_ERR_NUMERIC for non-finite X or K_X not PD after jitter, GPDM_ERR_NOMEM.
 * On failure *d is left freed. */
int gpdm_dyn_init(gpdm_dyn *d, const double *X, int N, int q, int ldx, const int *starts,
                  int S, const double a[4], gpdm_err *err);
void gpdm_dyn_free(gpdm_dyn *d);

/* PREDICTOR FORMS. The energy, its gradient and the predictions only use n predictor inputs
 * U, a lower factor L and weights A:  mu(u) = A^T k(u),  sigma^2(u) = k(u, u) -
 * |L^-1 k(u)|^2, S = K_** - (L^-1 K_*)^T (L^-1 K_*), with k(u) the kernel column of u
 * against U. gpdm_dyn_init makes the paper's exact form (U the N_d training pairs,
 * L L^T = K_X + jitter I, A = K_X^-1 X_out); gen_pred.h's sparse form passes the m
 * inducing pairs, L L^T = (K_mm^-1 - Sigma_m)^-1 and A = Sigma_m K_mn Lambda^-1 X_out
 * (docs/sparse.md, "Sampling from a sparse model") here. U: n x 2q, L: n x n (only its
 * lower triangle is read; positive diagonal), A: n x q, all column-major with ld n and
 * copied; a[4] as for gpdm_dyn_init; jitter is recorded in d->jitter. Sets d->inducing = n.
 * GPDM_ERR_INVALID (bad sizes, NULL), GPDM_ERR_NUMERIC (a non-finite value, a factor
 * diagonal <= 0), GPDM_ERR_NOMEM; on failure *d is left freed. */
int gpdm_dyn_init_predictor(gpdm_dyn *d, const double *U, int n, int q, const double *L,
                            const double *A, const double a[4], double jitter, gpdm_err *err);
/* dst (OUT) = an independent copy of src (its own buffers: for threads that call
 * gpdm_dyn_predict / _mean without scratch). On failure *dst is left zeroed. */
int gpdm_dyn_copy(gpdm_dyn *dst, const gpdm_dyn *src, gpdm_err *err);

/* One step: mu (OUT, q values) and sigma2 (OUT, may be NULL) for the input u (2q values,
 * [x_{t-1}; x_{t-2}]). scratch: 2 N_d doubles or NULL (the dyn's own). GPDM_ERR_NUMERIC for a
 * non-finite u or result, or a sigma^2 that rounding made <= 0 (in exact arithmetic it is
 * >= 1/a4); such a value is never returned. */
int gpdm_dyn_predict(const gpdm_dyn *d, const double *u, double *mu /* OUT */,
                     double *sigma2 /* OUT */, double *scratch, gpdm_err *err);

/* Mean prediction of T >= 1 frames from x1, x2 (q values each): Xh (OUT, frame-major q x T)
 * gets x1, x2 and x^_t = mu(u^_t), t = 3..T (T = 1: x1 only; T = 2: x1, x2). sigma2 (OUT,
 * T values, may be NULL): sigma^2(u^_t) of each predicted frame, 0 for the starts.
 * scratch: 2 N_d doubles or NULL. */
int gpdm_dyn_mean(const gpdm_dyn *d, const double *x1, const double *x2, int T,
                  double *Xh /* OUT */, double *sigma2 /* OUT */, double *scratch,
                  gpdm_err *err);

/* Workspace for energy evaluations of up to C trajectories of exactly T frames. The fields
 * after the buffers describe the last evaluation (for tests and diagnostics): for chain c,
 * R + c*M*q is R (M x q column-major, ld M), Sd + c*M the diagonal of S (sigma^2(u^_t)),
 * chain_status[c] its status. */
typedef struct gpdm_dyn_work {
    int T, C, M, Nd, q;  /* sizes it was built for (M = max(T - 2, 0)) */
    double *mem;
    double *Uh;          /* C x (2q x M, ld 2q): new inputs per chain, u^ of pair m contiguous */
    double *Kr;          /* N_d x C M: RBF part of K_* (column c*M + m); with a gradient,
                            overwritten by dE/dK_* .* K_rbf */
    double *Ks;          /* N_d x C M: K_*, then L^-1 K_*, then P = K_X^-1 K_* */
    double *Sm;          /* C x (M x M): K_**, S, its factor, then G = dE/dS (joint);
                            only the diagonal of K_** (markov) */
    double *R, *B;       /* C x (M x q): residual R, Beta = dE/dR */
    double *Sd;          /* C x M: diag(S) */
    double *H;           /* N_d x M: dE/dK_* of one chain */
    double *dU;          /* 2q x M (ld 2q): dE/du^ of one chain */
    double *tmp;         /* 2q x M + M: column sums; markov diag(G) at tmp + 2q M */
    int *chain_status;   /* C: gpdm_status of each chain in the last evaluation */
} gpdm_dyn_work;

/* Number of doubles gpdm_dyn_work_init allocates for (T, C) (size query; plus C ints for
 * chain_status); 0 if T < 1 or C < 1. Dominant part: 2 N_d C (T-2). init refuses
 * C (T-2) > INT_MAX (BLAS dimensions). */
size_t gpdm_dyn_work_size(const gpdm_dyn *d, int T, int C);
int gpdm_dyn_work_init(gpdm_dyn_work *w, const gpdm_dyn *d, int T, int C, gpdm_err *err);
void gpdm_dyn_work_free(gpdm_dyn_work *w);

/* E of one trajectory Xh (frame-major q x T, T >= 1; frames 0, 1 fixed) into *E (OUT) and
 * dE/dXh into grad (OUT, T*q values, same layout, may be NULL): frames 0 and 1 of grad are
 * 0 (they are not variables). T <= 2: E = 0. w: built for this d and T (any C >= 1).
 * Returns GPDM_OK, GPDM_ERR_INVALID (bad arguments / workspace) or GPDM_ERR_NUMERIC. */
int gpdm_dyn_energy(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *Xh, int T,
                    double *E /* OUT */, double *grad /* OUT */, gpdm_dyn_work *w,
                    gpdm_err *err);

/* The same for C chains at once: Xh and grad are C x T x q ([c][t][k], see LAYOUTS), E has
 * C values. The N_d x N_d by N_d x C(T-2) solve K_X^-1 K_* is done for all chains together
 * (two dtrsm over the whole batch). A failing chain does not spoil the others: its E[c] is
 * +Inf, its grad block is 0, w->chain_status[c] says why, and the call returns
 * GPDM_ERR_NUMERIC (err names the first failed chain) while every chain with a finite E[c]
 * is valid. GPDM_ERR_INVALID (nothing valid) for bad arguments, C > w->C or T != w->T. */
int gpdm_dyn_energy_batch(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *Xh, int C,
                          int T, double *E /* OUT */, double *grad /* OUT */,
                          gpdm_dyn_work *w, gpdm_err *err);

/* Trajectory optimisation (spec section 3.3): minimises E (mode) over x^_3..x^_T with SCG
 * (opt.h; params NULL = gpdm_opt_params_init defaults) starting from the mean prediction
 * from x1, x2. Xh (OUT, frame-major q x T) gets the best trajectory found, also when SCG
 * stops on failures (then its status is returned: GPDM_ERR_NUMERIC / _CANCELLED). T <= 2:
 * no variables, Xh = the starts. Allocates its workspaces once per call. Note: near the
 * optimum, E's own resolution (eps |E|) limits how far |g| falls, typically 1e-6..1e-7 of
 * |g| at the mean; with the default ftol the f-rule stops a little earlier. */
typedef struct gpdm_dyn_opt_info {
    double E_start;      /* E at the mean prediction */
    double E_end;        /* E at the returned trajectory (<= E_start) */
    double gnorm_inf;    /* |dE/dx|_inf there */
    gpdm_opt_result opt; /* the optimiser's record */
} gpdm_dyn_opt_info;

int gpdm_dyn_optimise(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *x1,
                      const double *x2, int T, const gpdm_opt_params *params,
                      double *Xh /* OUT */, gpdm_dyn_opt_info *info /* OUT, may be NULL */,
                      gpdm_err *err);
/* The same from a given start trajectory: Xh (IN/OUT, frame-major T x q, finite) holds the
 * start - x1, x2 in its first two frames, which stay - and gets the best trajectory found;
 * info->E_start is E at the given start. */
int gpdm_dyn_optimise_from(const gpdm_dyn *d, gpdm_dyn_mode mode, int T,
                           const gpdm_opt_params *params, double *Xh /* IN/OUT */,
                           gpdm_dyn_opt_info *info /* OUT, may be NULL */, gpdm_err *err);

#endif
