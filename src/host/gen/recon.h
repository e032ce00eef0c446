/* recon: reconstruction of poses from latent points (spec section 3, step 5; paper eqs.
 * 13-15), the scalar REFERENCE (double, CBLAS/LAPACKE) and its OpenCL version
 * (recon_cl.c, src/cl/recon.cl), which is tested against it (tests/test_recon_cl.c).
 * Owner: sample. The formulas below are the exact form; the sparse form (gen_pred.h) runs
 * them over inducing frames (PREDICTOR FORMS).
 *
 *   y^(x)       = mean + B^T k_Y(x),    B = K_Y^-1 Y          (D values)
 *   sigma_Y^2(x) = k_Y(x, x) - k_Y(x)^T K_Y^-1 k_Y(x)        (one value per point)
 *
 * k_Y(x) is the vector of b1 exp(-b2/2 |x - x_i|^2) over the N training latents (the
 * cross kernel: no noise term), K_Y the training kernel matrix WITH its noise 1/b3 on the
 * diagonal. CONVENTION for the variance: k_Y(x, x) = b1 + 1/b3, i.e. x is treated as a new
 * point carrying its own observation noise, so sigma_Y^2 is the predictive variance of a
 * new noisy pose and never falls below 1/b3 (in exact arithmetic it lies in
 * [1/b3, b1 + 1/b3]); at a training latent it is about 2/b3 for well-separated points. It is
 * the variance in the model's unscaled units: the model with per-dimension scales W puts
 * variance sigma_Y^2 / w_k^2 on pose column k (W cancels in the mean, not in the variance).
 * The summaries of gpdm sample report sigma_Y^2 itself.
 *
 * Hyperparameters b are clamped to [GPDM_OBJ_HYP_MIN, GPDM_OBJ_HYP_MAX] and K_Y is factorised
 * with the objective's jitter escalation (gpdm_linalg_chol), exactly as
 * gpdm_model_reconstruct does, so the mean equals that function's result plus the pose mean
 * (to rounding). The factor L (K_Y + jitter I = L L^T) is what sigma^2 uses:
 * sigma^2 = k_Y(x, x) - |L^-1 k_Y(x)|^2, with k_Y(x, x) = b1 + 1/b3 (a jitter, if one was
 * needed, sits only in the training matrix). A result that rounding pushed below 1/b3 is
 * clamped to 1/b3.
 *
 * LAYOUTS.
 * - Query points are FRAME-MAJOR as gen_dyn's trajectories: coordinate k of point p at
 *   Xp[p*q + k] (a batch of C trajectories of T frames is P = C*T points, p = c*T + t).
 * - Poses out: Y is P x D COLUMN-MAJOR with leading dimension ldy >= P, pose column j of
 *   point p at Y[p + j*ldy], mean ADDED (the codec's column means), ready for
 *   gpdm_pose_decode: chain c's T x D block is Y + c*T with the same ldy.
 * - sigma2 (may be NULL): P values.
 * - Inside gpdm_recon: X N x q (ld N), L N x N lower (ld N; strict upper triangle holds
 *   K_Y), B N x D (ld N), mean and w D values.
 *
 * OWNERSHIP. gpdm_recon copies what it needs from the model (the model may be freed
 * after init); it is read-only after init, so threads may evaluate concurrently.
 * gpdm_recon_eval allocates its own bounded workspace (chunks of GPDM_RECON_CHUNK points)
 * and frees it before returning. The device version (gpdm_recon_cl) borrows the ctx and
 * the gpdm_recon it was made from (keep both alive), allocates its device buffers once at
 * create for up to Pmax points, and allocates nothing per call. Every _free is idempotent
 * and accepts a zeroed struct.
 *
 * Errors: GPDM_ERR_INVALID (bad arguments), GPDM_ERR_NUMERIC (K_Y not PD after jitter, a
 * non-finite query point or result: nothing non-finite is returned), GPDM_ERR_NOMEM, CL
 * codes from the device. */
#ifndef GPDM_RECON_H
#define GPDM_RECON_H

#include "model/gpdm_model.h"
#include "core/gpdm_status.h"

#define GPDM_RECON_CHUNK 4096

typedef struct gpdm_recon {
    int N, D, q;   /* predictor points (the training frames, or the inducing frames), sizes */
    int inducing;  /* 0: the exact form; m > 0: made by gpdm_recon_init_predictor (N = m) */
    double b[3];   /* clamped hyperparameters */
    double kxx;    /* k_Y(x, x) = b1 + 1/b3 */
    double jitter; /* absolute jitter added to K_Y's diagonal (0 if none); sparse form:
                      what its builder passed */
    double *mem;   /* one allocation holding the arrays below */
    double *X;     /* N x q training latents */
    double *L;     /* N x N lower factor of K_Y + jitter I */
    double *B;     /* N x D, (K_Y + jitter I)^-1 Y */
    double *mean;  /* D pose column means */
    double *w;     /* D per-dimension scales of the model */
} gpdm_recon;

/* Precomputes K_Y's factor and B from the model (gpdm_model_check must pass). On failure
 * r is left freed. */
int gpdm_recon_init(gpdm_recon *r, const gpdm_model *m, gpdm_err *err);
/* The same from raw arrays: X N x q and Y N x D (column-major, ld N; Y mean-subtracted),
 * b[3] finite and > 0, mean and w D values each (NULL: 0 and 1). For tests and tools. */
int gpdm_recon_init_data(gpdm_recon *r, const double *X, int N, int q, const double *Y, int D,
                         const double b[3], const double *mean, const double *w, gpdm_err *err);
/* PREDICTOR FORMS (as gen_dyn.h's): evaluation reads only (X, L, B) - y^(x) = mean +
 * B^T k_Y(x), sigma^2 = kxx - |L^-1 k_Y(x)|^2 - over the N predictor points. The inits
 * above make the exact form; this one takes them precomputed: n points X (n x q), the lower
 * factor L (n x n, only the lower triangle read, positive diagonal) and weights B (n x D),
 * column-major with ld n, copied; b, mean, w as gpdm_recon_init_data; jitter recorded.
 * gen_pred.h's sparse form passes the m inducing frames, L L^T = (K_mm^-1 - Sigma_m)^-1 and
 * B = Sigma_m K_mn Lambda^-1 Y (docs/sparse.md, "Sampling from a sparse model"). Sets
 * r->inducing = n. On failure r is left freed. */
int gpdm_recon_init_predictor(gpdm_recon *r, const double *X, int n, int q, const double *L,
                              const double *B, int D, const double b[3], const double *mean,
                              const double *w, double jitter, gpdm_err *err);
void gpdm_recon_free(gpdm_recon *r);

/* Poses Y (OUT, P x D, ld ldy >= P, mean added) and sigma2 (OUT, P, may be NULL) of the P
 * frame-major points Xp. P >= 1. */
int gpdm_recon_eval(const gpdm_recon *r, const double *Xp, int P, double *Y /* OUT */, int ldy,
                    double *sigma2 /* OUT */, gpdm_err *err);

/* ---- OpenCL ------------------------------------------------------------------------------
 * The same on a device (recon_cl.c): one upload of X, L, B, mean at create; per call one
 * upload of the P points, the P x N cross-kernel block (kern_rbf.cl), ONE GEMM of it with B
 * over all P points (gemm.cl, tiled, exact for P, N, D not multiples of the tile), the mean
 * added, and sigma^2 by a forward substitution with L per point (recon.cl), then one read of
 * Y and sigma2 (the GPU form). On a CPU device the CPU form instead (recon_cl.c's header:
 * the transposed block, packed products, sigma^2 through L^-1; GPDM_RECON_CL=v8|tiled picks
 * one). Sizes: P <= Pmax given at create. */
typedef struct gpdm_cl_ctx gpdm_cl_ctx; /* cl_util.h */
typedef struct gpdm_recon_cl gpdm_recon_cl;

int gpdm_recon_cl_create(gpdm_cl_ctx *ctx, const gpdm_recon *r, int Pmax,
                         gpdm_recon_cl **out /* OUT */, gpdm_err *err);
int gpdm_recon_cl_eval(gpdm_recon_cl *rc, const double *Xp, int P, double *Y /* OUT */, int ldy,
                       double *sigma2 /* OUT */, gpdm_err *err);
/* Releases the device buffers and the struct; NULLs *rc. Idempotent. */
void gpdm_recon_cl_free(gpdm_recon_cl **rc);

#endif
