/* gen_cl: OpenCL GPDM trajectory energy provider (see gen_cl.h; kernels in
 * src/cl/gen_energy.cl, the big product in src/cl/gemm.cl). */
#include "cl/gen_cl.h"

#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/cl_gemm.h"
#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_linalg.h"

#define GCL_WG 64
#define GCL_GEMM_TS 16
#define GCL_GEMM_WPT 4
#define GCL_MAX_EV 32

enum {
    GS_UPLOAD, GS_GATHER, GS_ROWS, GS_GEMM, GS_KSS, GS_SPROD, GS_CHOL, GS_INV, GS_HPROD,
    GS_MARKOV, GS_CONTRACT, GS_ASSEMBLE
};
static const char *const gs_name[GPDM_GEN_CL_STAGES] = {
    "upload x / read back", "gather u^",        "rows K_*, R",        "gemm V = L^-1 K_*, P = L^-T V",
    "K_** build",           "S = K_** - V^T V", "chol S, Beta, E",  "L^-1, G",
    "H = -2 P G",           "markov S_tt, Beta", "contract dE/du^",   "assemble E, grad"};

typedef struct gcl {
    gpdm_cl_ctx *ctx;
    gpdm_dyn_mode mode;
    int Nd, q, T, C, np, n, CM;
    double a[4];
    int wg, gts, gwpt, v8, v8nb, p8, p8nb, Pn, tnr, tnc, tnw; /* Pn: 8-row panels of N_d */
    char defines[160], gdefines[160];
    cl_kernel k_gather, k_rows, k_kss, k_bgemm, k_v8, k_p8, k_v8tn, k_chol, k_trinv, k_ginv, k_markov,
        k_contract, k_assemble, k_rows8, k_contract8, k_chol8, k_kss8, k_ginv8;
    cl_mem dU, dA, dUp, dAp, dVt, dKq, dLinv, dLinvT, dLinvP, dLinvTP, dstarts, dUh, dfail, dB1, dKr, dB2, dR, dBt, dS, dW, dEp, dgd, ddU;
    cl_mem dx, dE, dgrad; /* for gpdm_gen_cl_energy_eval */
    /* profiling */
    int prof;
    double ms[GPDM_GEN_CL_STAGES];
    long cnt[GPDM_GEN_CL_STAGES], evals;
    cl_event ev[GCL_MAX_EV];
    int evst[GCL_MAX_EV], nev;
} gcl;

static size_t round_up(size_t v, size_t m) { return (v + m - 1) / m * m; }

static cl_event *evp(gcl *s, int stage)
{
    return gpdm_cl_event_slot(s->prof, s->ev, s->evst, &s->nev, GCL_MAX_EV, stage);
}

static void release_events(gcl *s) { gpdm_cl_events_release(s->ev, &s->nev); }

static void collect_events(gcl *s) { gpdm_cl_events_collect(s->ev, s->evst, &s->nev, s->ms, s->cnt); }

/* ---- enqueue ------------------------------------------------------------------------------ */
#define ARG(k, i, v) GPDM_CL_TRY(clSetKernelArg((k), (i), sizeof(v), &(v)))

static int launch(gcl *s, cl_kernel k, cl_uint dim, const size_t *global, const size_t *local,
                  int stage, gpdm_err *err)
{
    int status = GPDM_OK;
    for (cl_uint d = 0; d < dim; d++)
        if (global[d] == 0) return GPDM_OK;
    GPDM_CL_TRY(clEnqueueNDRangeKernel(s->ctx->queue, k, dim, NULL, global, local, 0, NULL,
                                       evp(s, stage)));
fail:
    return status;
}

/* Batched C_b = alpha op(A_b) B_b + beta C_b for b < nb (gen_bgemm). */
static int bgemm(gcl *s, int stage, int M, int N, int K, double alpha, cl_mem A, int lda,
                 long sa, int transa, int tri, cl_mem B, int ldb, long sb, double beta, cl_mem C, int ldc,
                 long sc, int lower, int nb, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_kernel k = s->k_bgemm;
    const cl_int cM = M, cN = N, cK = K, clda = lda, cta = transa, ctri = tri, cldb = ldb,
                 cldc = ldc, clo = lower;
    const cl_long csa = sa, csb = sb, csc = sc;
    const cl_double ca = alpha, cb = beta;
    ARG(k, 0, cM);
    ARG(k, 1, cN);
    ARG(k, 2, cK);
    ARG(k, 3, ca);
    ARG(k, 4, A);
    ARG(k, 5, clda);
    ARG(k, 6, csa);
    ARG(k, 7, cta);
    ARG(k, 8, ctri);
    ARG(k, 9, B);
    ARG(k, 10, cldb);
    ARG(k, 11, csb);
    ARG(k, 12, cb);
    ARG(k, 13, C);
    ARG(k, 14, cldc);
    ARG(k, 15, csc);
    ARG(k, 16, clo);
    {
        const size_t ts = (size_t)s->gts, rts = ts / (size_t)s->gwpt;
        const size_t local[3] = {ts, rts, 1};
        const size_t global[3] = {round_up((size_t)M, ts), round_up((size_t)N, ts) / ts * rts,
                                  (size_t)nb};
        status = launch(s, k, 3, global, local, stage, err);
    }
fail:
    return status;
}

/* C_b = alpha A_b B_b + beta C_b (A not transposed, tri as gemm.cl) for b < nb: the CPU
 * kernel gpdm_gemm_v8 when selected, else the tiled gpdm_gemm_batched. AT: A^T stored
 * (for the tiled kernel's transa form when tri == 2 and A is L^-T; NULL: A itself). */
static int nn_gemm(gcl *s, int stage, int M, int N, int K, double alpha, cl_mem A, cl_mem AT,
                   int lda, long sa, int tri, cl_mem B, int ldb, long sb, double beta, cl_mem C,
                   int ldc, long sc, int nb, gpdm_err *err)
{
    int status = GPDM_OK;
    if (!s->v8) {
        if (AT) return bgemm(s, stage, M, N, K, alpha, AT, lda, sa, 1, tri, B, ldb, sb, beta,
                             C, ldc, sc, 0, nb, err);
        return bgemm(s, stage, M, N, K, alpha, A, lda, sa, 0, tri, B, ldb, sb, beta, C, ldc, sc,
                     0, nb, err);
    }
    cl_kernel k = s->k_v8;
    const cl_int cM = M, cN = N, cK = K, clda = lda, ctri = tri, cldb = ldb, cldc = ldc;
    const cl_long csa = sa, csb = sb, csc = sc;
    const cl_double ca = alpha, cb = beta;
    ARG(k, 0, cM);
    ARG(k, 1, cN);
    ARG(k, 2, cK);
    ARG(k, 3, ca);
    ARG(k, 4, A);
    ARG(k, 5, clda);
    ARG(k, 6, csa);
    ARG(k, 7, ctri);
    ARG(k, 8, B);
    ARG(k, 9, cldb);
    ARG(k, 10, csb);
    ARG(k, 11, cb);
    ARG(k, 12, C);
    ARG(k, 13, cldc);
    ARG(k, 14, csc);
    {
        const size_t gi = ((size_t)M + 7) / 8, nbv = (size_t)s->v8nb;
        const size_t global[3] = {gi, ((size_t)N + nbv - 1) / nbv, (size_t)nb};
        status = launch(s, k, 3, global, NULL, stage, err);
    }
fail:
    return status;
}

/* C_b = alpha A_b B_b + beta C_b for b < nb with A_b packed in 8-row panels (gpdm_gemm_p8,
 * cl_gemm.h; sa its batch stride): C column-major (ldc, sc; lower: the lower triangle only),
 * or packed in batches of pn columns when pn > 0; Ct (tpn > 0): C^T packed too. */
static int p8_gemm(gcl *s, int stage, int M, int N, int K, double alpha, cl_mem Ap, long sa,
                   int tri, cl_mem B, int ldb, long sb, double beta, cl_mem C, int ldc, long sc,
                   int pn, int lower, cl_mem Ct, int tpn, int nb, gpdm_err *err)
{
    const gpdm_cl_p8 p = {M,  N,  K,  alpha, Ap, sa,    tri, B,  ldb, sb,
                          beta, C, ldc, sc, pn, lower, Ct, tpn, nb};
    return gpdm_cl_gemm_p8(s->ctx->queue, s->k_p8, s->p8nb, &p, evp(s, stage), err);
}

/* u^ = [x_{t-1}; x_{t-2}] of every chain's frame from x and the starts into dUh; dfail set
 * for a chain with a non-finite x (gen_gather). */
static int enqueue_gather(gcl *s, cl_mem x, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cC = s->C, cnp = s->np;
    const size_t C = (size_t)s->C;
    cl_kernel k = s->k_gather;
    ARG(k, 0, cC);
    ARG(k, 1, cnp);
    ARG(k, 2, x);
    ARG(k, 3, s->dstarts);
    ARG(k, 4, s->dUh);
    ARG(k, 5, s->dfail);
    {
        const size_t l = 64, g = round_up(C, l);
        status = launch(s, k, 1, &g, &l, GS_GATHER, err);
    }
fail:
    return status;
}

/* K_* into dB1, its RBF part into dKr, R = x^ - K_*^T A into dR (gen_rows): one work-group
 * per column, or on a CPU one work-item per column (over the packed training data). */
static int enqueue_rows(gcl *s, cl_mem x, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cnp = s->np, cnd = s->Nd, cCM = s->CM;
    const cl_double a1 = s->a[0], a3 = s->a[2], ha2 = 0.5 * s->a[1];
    const size_t wg = (size_t)s->wg, CM = (size_t)s->CM;
    const cl_mem dUx = s->v8 ? s->dUp : s->dU, dAx = s->v8 ? s->dAp : s->dA;
    cl_kernel k = s->v8 ? s->k_rows8 : s->k_rows;
    ARG(k, 0, cnd);
    ARG(k, 1, cnp);
    ARG(k, 2, dUx);
    ARG(k, 3, dAx);
    ARG(k, 4, s->dUh);
    ARG(k, 5, x);
    ARG(k, 6, s->dfail);
    ARG(k, 7, a1);
    ARG(k, 8, ha2);
    ARG(k, 9, a3);
    ARG(k, 10, s->dB1);
    ARG(k, 11, s->dKr);
    ARG(k, 12, s->dR);
    if (s->v8) {
        ARG(k, 13, cCM);
        status = launch(s, k, 1, &CM, NULL, GS_ROWS, err);
    } else {
        const size_t g = CM * wg;
        status = launch(s, k, 1, &g, &wg, GS_ROWS, err);
    }
fail:
    return status;
}

/* V = L^-1 K_* (dB1) for every chain at once (L^-1 lower: half the k-tiles) into dB2; on the
 * packed path in the joint form V^T packed per chain too (dVt), the A of S = K_** - V^T V. */
static int enqueue_v(gcl *s, int joint, gpdm_err *err)
{
    if (s->p8)
        return p8_gemm(s, GS_GEMM, s->Nd, s->CM, s->Nd, 1.0, s->dLinvP, 0, 1, s->dB1, s->Nd, 0, 0.0,
                       s->dB2, s->Nd, 0, 0, 0, s->dVt, joint ? s->np : 0, 1, err);
    return nn_gemm(s, GS_GEMM, s->Nd, s->CM, s->Nd, 1.0, s->dLinv, NULL, s->Nd, 0, 1, s->dB1, s->Nd,
                   0, 0.0, s->dB2, s->Nd, 0, 1, err);
}

/* Joint: the lower triangle of K_** per chain into dS (gen_kss; on a CPU also both triangles
 * of its RBF part into dKq, for gen_contract_v8). */
static int enqueue_kss(gcl *s, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cC = s->C, cnp = s->np;
    const cl_double a1 = s->a[0], a2 = s->a[1], a3 = s->a[2], noise = 1.0 / s->a[3];
    const size_t C = (size_t)s->C, np = (size_t)s->np;
    cl_kernel k = s->v8 ? s->k_kss8 : s->k_kss;
    ARG(k, 0, cC);
    ARG(k, 1, cnp);
    ARG(k, 2, s->dUh);
    ARG(k, 3, a1);
    ARG(k, 4, a2);
    ARG(k, 5, a3);
    ARG(k, 6, noise);
    ARG(k, 7, s->dS);
    if (s->v8) ARG(k, 8, s->dKq);
    if (s->v8) {
        const size_t global[2] = {np, C};
        status = launch(s, k, 2, global, NULL, GS_KSS, err);
    } else {
        const size_t local[2] = {64, 1}, global[2] = {round_up(np * np, 64), C};
        status = launch(s, k, 2, global, local, GS_KSS, err);
    }
fail:
    return status;
}

/* S -= V^T V per chain (V in dB2, S in dS), lower triangle, by gpdm_gemm_v8tn (v8 path). */
static int enqueue_sprod_v8tn(gcl *s, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cnp = s->np, cnd = s->Nd;
    const size_t C = (size_t)s->C, np = (size_t)s->np, Nd = (size_t)s->Nd;
    cl_kernel k = s->k_v8tn;
    const cl_int cldv = s->Nd, cc1 = 1;
    const cl_long sv = (cl_long)(Nd * np), ss = (cl_long)(np * np);
    const cl_double m1 = -1.0, p1 = 1.0;
    ARG(k, 0, cnp);
    ARG(k, 1, cnp);
    ARG(k, 2, cnd);
    ARG(k, 3, m1);
    ARG(k, 4, s->dB2);
    ARG(k, 5, cldv);
    ARG(k, 6, sv);
    ARG(k, 7, s->dB2);
    ARG(k, 8, cldv);
    ARG(k, 9, sv);
    ARG(k, 10, p1);
    ARG(k, 11, s->dS);
    ARG(k, 12, s->dS);
    ARG(k, 13, cnp);
    ARG(k, 14, ss);
    ARG(k, 15, cc1);
    const size_t global[3] = {(np + s->tnr - 1) / s->tnr, (np + s->tnc - 1) / s->tnc, C};
    status = launch(s, k, 3, global, NULL, GS_SPROD, err);
fail:
    return status;
}

/* Joint: S = K_** - V^T V per chain (dS), lower triangle: packed (V^T in dVt), v8tn or
 * tiled. */
static int enqueue_sprod(gcl *s, gpdm_err *err)
{
    const size_t np = (size_t)s->np, Nd = (size_t)s->Nd;
    if (s->p8) {
        const size_t Pc = (np + 7) / 8;
        return p8_gemm(s, GS_SPROD, s->np, s->np, s->Nd, -1.0, s->dVt, (long)(Pc * 8 * Nd), 0,
                       s->dB2, s->Nd, (long)(Nd * np), 1.0, s->dS, s->np, (long)(np * np), 0, 1,
                       NULL, 0, s->C, err);
    }
    if (s->v8) return enqueue_sprod_v8tn(s, err);
    return bgemm(s, GS_SPROD, s->np, s->np, s->Nd, -1.0, s->dB2, s->Nd, (long)(Nd * np), 1, 0,
                 s->dB2, s->Nd, (long)(Nd * np), 1.0, s->dS, s->np, (long)(np * np), 1, s->C, err);
}

/* Markov: per column S_mm = k(u, u) - |V[:, m]|^2 (V in dB2), the pair's energy term into
 * dEp, Beta = R / S_mm into dBt, diag(G) into dgd (gen_markov). */
static int enqueue_markov(gcl *s, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cnp = s->np, cnd = s->Nd;
    const cl_double a1 = s->a[0], a3 = s->a[2], noise = 1.0 / s->a[3];
    const size_t wg = (size_t)s->wg, CM = (size_t)s->CM;
    cl_kernel k = s->k_markov;
    ARG(k, 0, cnd);
    ARG(k, 1, cnp);
    ARG(k, 2, s->dB2);
    ARG(k, 3, s->dUh);
    ARG(k, 4, s->dR);
    ARG(k, 5, a1);
    ARG(k, 6, a3);
    ARG(k, 7, noise);
    ARG(k, 8, s->dBt);
    ARG(k, 9, s->dgd);
    ARG(k, 10, s->dEp);
    {
        const size_t g = CM * wg;
        status = launch(s, k, 1, &g, &wg, GS_MARKOV, err);
    }
fail:
    return status;
}

/* P = L^-T V = K_X^-1 K_* (op(A) = (L^-1)^T upper; V in dB2) into dB1; on the packed path P
 * is written packed per chain in the joint form, as the A of H = -2 P G. */
static int enqueue_p(gcl *s, int joint, gpdm_err *err)
{
    if (s->p8)
        return p8_gemm(s, GS_GEMM, s->Nd, s->CM, s->Nd, 1.0, s->dLinvTP, 0, 2, s->dB2, s->Nd, 0,
                       0.0, s->dB1, s->Nd, 0, joint ? s->np : 0, 0, NULL, 0, 1, err);
    return nn_gemm(s, GS_GEMM, s->Nd, s->CM, s->Nd, 1.0, s->dLinvT, s->dLinv, s->Nd, 0, 2, s->dB2,
                   s->Nd, 0, 0.0, s->dB1, s->Nd, 0, 1, err);
}

/* Joint: the Cholesky factor of S in place per chain (dS), Beta = S^-1 R into dBt, the
 * energy terms into dEp; dfail set where S is not positive definite (gen_chol). */
static int enqueue_chol(gcl *s, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cC = s->C, cnp = s->np;
    const size_t wg = (size_t)s->wg, C = (size_t)s->C, np = (size_t)s->np;
    cl_kernel k;
    if (s->v8) { /* one work-item per chain */
        k = s->k_chol8;
        ARG(k, 0, cnp);
        ARG(k, 1, cC);
        ARG(k, 2, s->dS);
        ARG(k, 3, s->dR);
        ARG(k, 4, s->dfail);
        ARG(k, 5, s->dBt);
        ARG(k, 6, s->dEp);
        ARG(k, 7, s->dW);
        status = launch(s, k, 1, &C, NULL, GS_CHOL, err);
    } else { /* one work-group per chain */
        k = s->k_chol;
        ARG(k, 0, cnp);
        ARG(k, 1, s->dS);
        ARG(k, 2, s->dR);
        ARG(k, 3, s->dfail);
        ARG(k, 4, s->dBt);
        ARG(k, 5, s->dEp);
        GPDM_CL_TRY(clSetKernelArg(k, 6, np * sizeof(cl_double), NULL));
        const size_t g = C * wg;
        status = launch(s, k, 1, &g, &wg, GS_CHOL, err);
    }
fail:
    return status;
}

/* Joint: W = L^-1 of S's factor into dW (gen_trinv), then G = q/2 S^-1 - 1/2 Beta Beta^T
 * into dS (gen_ginv). */
static int enqueue_ginv(gcl *s, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cC = s->C, cnp = s->np;
    const size_t C = (size_t)s->C, np = (size_t)s->np;
    cl_kernel k = s->k_trinv;
    ARG(k, 0, cC);
    ARG(k, 1, cnp);
    ARG(k, 2, s->dS);
    ARG(k, 3, s->dfail);
    ARG(k, 4, s->dW);
    {
        const size_t local[2] = {16, 1}, global[2] = {round_up(np, 16), C};
        if ((status = launch(s, k, 2, global, local, GS_INV, err))) goto fail;
    }
    k = s->v8 ? s->k_ginv8 : s->k_ginv;
    ARG(k, 0, cC);
    ARG(k, 1, cnp);
    ARG(k, 2, s->dW);
    ARG(k, 3, s->dBt);
    ARG(k, 4, s->dfail);
    ARG(k, 5, s->dS);
    if (s->v8) {
        const size_t global[2] = {np, C};
        status = launch(s, k, 2, global, NULL, GS_INV, err);
    } else {
        const size_t local[2] = {64, 1}, global[2] = {round_up(np * np, 64), C};
        status = launch(s, k, 2, global, local, GS_INV, err);
    }
fail:
    return status;
}

/* Joint: H = -2 P G per chain (P in dB1, G in dS) into dB2. */
static int enqueue_hprod(gcl *s, gpdm_err *err)
{
    const size_t np = (size_t)s->np, Nd = (size_t)s->Nd;
    if (s->p8)
        return p8_gemm(s, GS_HPROD, s->Nd, s->np, s->np, -2.0, s->dB1,
                       (long)((size_t)s->Pn * 8 * np), 0, s->dS, s->np, (long)(np * np), 0.0,
                       s->dB2, s->Nd, (long)(Nd * np), 0, 0, NULL, 0, s->C, err);
    return nn_gemm(s, GS_HPROD, s->Nd, s->np, s->np, -2.0, s->dB1, NULL, s->Nd, (long)(Nd * np), 0,
                   s->dS, s->np, (long)(np * np), 0.0, s->dB2, s->Nd, (long)(Nd * np), s->C, err);
}

/* dE/du^ into ddU (gen_contract): from H (dB2) and G (dS) in the joint form, P (dB1) and
 * the diagonal G (dgd) in the markov form, with K_rbf, Beta and the training data. */
static int enqueue_contract(gcl *s, int joint, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cnp = s->np, cnd = s->Nd, cjoint = joint, cCM = s->CM;
    const cl_double a1 = s->a[0], a2 = s->a[1], a3 = s->a[2];
    const size_t wg = (size_t)s->wg, CM = (size_t)s->CM;
    const cl_mem dUx = s->v8 ? s->dUp : s->dU, dAx = s->v8 ? s->dAp : s->dA;
    cl_mem hp = joint ? s->dB2 : s->dB1, gg = joint ? s->dS : s->dgd;
    cl_kernel k = s->v8 ? s->k_contract8 : s->k_contract;
    ARG(k, 0, cnd);
    ARG(k, 1, cnp);
    ARG(k, 2, cjoint);
    ARG(k, 3, dUx);
    ARG(k, 4, dAx);
    ARG(k, 5, s->dKr);
    ARG(k, 6, hp);
    ARG(k, 7, s->dBt);
    ARG(k, 8, gg);
    ARG(k, 9, s->dUh);
    ARG(k, 10, s->dfail);
    ARG(k, 11, a1);
    ARG(k, 12, a2);
    ARG(k, 13, a3);
    ARG(k, 14, s->ddU);
    if (s->v8) {
        ARG(k, 15, cCM);
        ARG(k, 16, s->dKq); /* unused in the markov form */
        status = launch(s, k, 1, &CM, NULL, GS_CONTRACT, err);
    } else {
        const size_t g = CM * wg;
        status = launch(s, k, 1, &g, &wg, GS_CONTRACT, err);
    }
fail:
    return status;
}

/* E (C) and grad (C n) from the per-frame energies, Beta and dE/du^ (gen_assemble). */
static int enqueue_assemble(gcl *s, cl_mem E, cl_mem grad, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_int cnp = s->np;
    const size_t wg = (size_t)s->wg, C = (size_t)s->C;
    cl_kernel k = s->k_assemble;
    ARG(k, 0, cnp);
    ARG(k, 1, s->dEp);
    ARG(k, 2, s->dfail);
    ARG(k, 3, s->dBt);
    ARG(k, 4, s->ddU);
    ARG(k, 5, E);
    ARG(k, 6, grad);
    {
        const size_t g = C * wg;
        status = launch(s, k, 1, &g, &wg, GS_ASSEMBLE, err);
    }
fail:
    return status;
}

/* The evaluation's launches, in the order of the mathematics (the stages above). */
static int gcl_enqueue(gpdm_cl_energy *self, cl_mem x, cl_mem E, cl_mem grad, gpdm_err *err)
{
    int status = GPDM_OK;
    if (!self || !self->state)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_cl: provider not initialised");
    gcl *s = self->state;
    if (!x || !E || !grad) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_cl: NULL device buffer");
    const int joint = s->mode == GPDM_DYN_JOINT;
    if ((status = enqueue_gather(s, x, err)) || (status = enqueue_rows(s, x, err)) ||
        (status = enqueue_v(s, joint, err)))
        goto fail;
    if (joint) {
        if ((status = enqueue_kss(s, err)) || (status = enqueue_sprod(s, err))) goto fail;
    } else if ((status = enqueue_markov(s, err))) {
        goto fail;
    }
    if ((status = enqueue_p(s, joint, err))) goto fail;
    if (joint && ((status = enqueue_chol(s, err)) || (status = enqueue_ginv(s, err)) ||
                  (status = enqueue_hprod(s, err))))
        goto fail;
    if ((status = enqueue_contract(s, joint, err)) || (status = enqueue_assemble(s, E, grad, err)))
        goto fail;
    GPDM_CL_TRY(clFlush(s->ctx->queue));
fail:
    return status;
}

/* ---- eval (host convenience) ---------------------------------------------------------------- */
int gpdm_gen_cl_energy_eval(gpdm_cl_energy *e, const double *x, double *E, double *grad,
                            gpdm_err *err)
{
    int status = GPDM_OK;
    if (!e || !e->state || !x || !E)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_cl: NULL argument or provider");
    gcl *s = e->state;
    const size_t xs = (size_t)s->C * (size_t)s->n * sizeof(double);
    cl_command_queue Q = s->ctx->queue;
    if (s->nev) release_events(s);
    GPDM_CL_TRY(clEnqueueWriteBuffer(Q, s->dx, CL_FALSE, 0, xs, x, 0, NULL, evp(s, GS_UPLOAD)));
    if ((status = gcl_enqueue(e, s->dx, s->dE, s->dgrad, err))) goto fail;
    GPDM_CL_TRY(clEnqueueReadBuffer(Q, s->dE, CL_FALSE, 0, (size_t)s->C * sizeof(double), E, 0,
                                    NULL, evp(s, GS_UPLOAD)));
    if (grad)
        GPDM_CL_TRY(clEnqueueReadBuffer(Q, s->dgrad, CL_FALSE, 0, xs, grad, 0, NULL,
                                        evp(s, GS_UPLOAD)));
    GPDM_CL_TRY(clFinish(Q));
    if (s->prof) {
        collect_events(s);
        s->evals++;
    }
    for (int c = 0; c < s->C; c++)
        if (!isfinite(E[c])) {
            status = gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                  "gen_cl: chain %d: %s", c,
                                  s->mode == GPDM_DYN_JOINT
                                      ? "S is not positive definite or the trajectory is "
                                        "not finite"
                                      : "a predictive variance is not > 0 or the trajectory "
                                        "is not finite");
            break;
        }
    return status;
fail:
    clFinish(Q);
    release_events(s);
    return status;
}

/* ---- profiling -------------------------------------------------------------------------- */
void gpdm_gen_cl_energy_profile(gpdm_cl_energy *e, int on)
{
    if (!e || !e->state) return;
    gcl *s = e->state;
    release_events(s);
    s->prof = on != 0;
    memset(s->ms, 0, sizeof s->ms);
    memset(s->cnt, 0, sizeof s->cnt);
    s->evals = 0;
}

long gpdm_gen_cl_energy_stages(const gpdm_cl_energy *e, gpdm_gen_cl_stage *out)
{
    if (!e || !e->state || !out) return 0;
    const gcl *s = e->state;
    for (int i = 0; i < GPDM_GEN_CL_STAGES; i++) {
        out[i].name = gs_name[i];
        out[i].ms = s->ms[i];
        out[i].count = s->cnt[i];
    }
    return s->evals;
}

const char *gpdm_gen_cl_energy_config(const gpdm_cl_energy *e)
{
    static char buf[400];
    if (!e || !e->state) return "";
    const gcl *s = e->state;
    snprintf(buf, sizeof buf, "%s | %s", s->defines, s->gdefines);
    return buf;
}

double gpdm_gen_cl_flops(int Nd, int q, int T, int C, gpdm_dyn_mode mode)
{
    const double nd = Nd, Q = 2.0 * q, qq = q, M = T > 2 ? T - 2 : 0, c = C, CM = c * M;
    double f = nd * CM * (5 * Q + 2 * qq + 4) + 2 * nd * nd * CM;
    if (mode == GPDM_DYN_JOINT) {
        f += c * M * M * (5 * Q + 4) / 2 + nd * CM * (M + 1);
        f += c * M * M * M / 3 + 2 * c * M * M * qq + c * M * M * M / 3 +
             c * (M * M * M / 3 + M * M * qq);
        f += 2 * nd * c * M * M + c * M * M * (4 * Q + 6);
    } else {
        f += 2 * nd * CM + 6 * CM * qq;
    }
    f += nd * CM * (4 * Q + 2 * qq + 3) + 2 * CM * qq;
    return f;
}

/* ---- create / free ---------------------------------------------------------------------- */
static void gcl_free_state(gpdm_cl_energy *self)
{
    if (!self || !self->state) return;
    gcl *s = self->state;
    release_events(s);
    cl_mem *bufs[] = {&s->dU,  &s->dA, &s->dUp, &s->dAp, &s->dVt, &s->dKq, &s->dLinv, &s->dLinvT, &s->dLinvP, &s->dLinvTP, &s->dstarts, &s->dUh, &s->dfail, &s->dB1,
                      &s->dKr, &s->dB2, &s->dR,    &s->dBt,     &s->dS,  &s->dW,    &s->dEp,
                      &s->dgd, &s->ddU, &s->dx,   &s->dE,      &s->dgrad};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; i++)
        if (*bufs[i]) {
            clReleaseMemObject(*bufs[i]);
            *bufs[i] = NULL;
        }
    free(s); /* kernels and programs belong to the ctx */
    self->state = NULL;
}

static int parse_tile(const char *name, int *ts, int *wpt, gpdm_err *err)
{
    const char *v = getenv(name);
    if (!v || !*v) return GPDM_OK;
    int a = 0, b = 0;
    char extra;
    if (sscanf(v, "%d:%d%c", &a, &b, &extra) != 2 || a < 4 || a > 64 || (a & (a - 1)) ||
        b < 1 || a % b)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s='%s': want TS:WPT with TS a power of two in 4..64 and WPT "
                            "dividing TS",
                            name, v);
    *ts = a;
    *wpt = b;
    return GPDM_OK;
}

static int mkbuf(gcl *s, cl_mem *m, size_t bytes, const void *host, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int rc;
    if (bytes == 0) bytes = sizeof(double);
    if (bytes > s->ctx->info.max_alloc)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gen_cl: a buffer of %zu bytes exceeds the device's allocation "
                            "limit (%llu bytes); use fewer chains",
                            bytes, (unsigned long long)s->ctx->info.max_alloc);
    cl_mem_flags fl = CL_MEM_READ_WRITE | (host ? CL_MEM_COPY_HOST_PTR : 0);
    GPDM_CL_TRY_PAR(*m = clCreateBuffer(s->ctx->context, fl, bytes, (void *)host, &rc), rc);
fail:
    return status;
}

/* The arguments of gpdm_gen_cl_energy_create (out checked by the caller). */
static int check_create_args(const struct gpdm_cl_ctx *ctx, const gpdm_dyn *dyn, int T, int C,
                             gpdm_dyn_mode mode, const double *starts, gpdm_err *err)
{
    if (!ctx || !ctx->context || !dyn || !dyn->mem || !starts)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_cl: NULL argument or uninitialised "
                                                   "context / predictor");
    if (mode != GPDM_DYN_JOINT && mode != GPDM_DYN_MARKOV)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_cl: bad energy mode %d", (int)mode);
    if (T < 3 || C < 1 || (size_t)C * (size_t)(T - 2) > (size_t)INT_MAX ||
        (size_t)C * (size_t)(T - 2) * (size_t)dyn->q > (size_t)INT_MAX || dyn->q > 64)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gen_cl: bad sizes T=%d (>= 3) C=%d (>= 1) q=%d (<= 64)", T, C,
                            dyn->q);
    const int q = dyn->q;
    for (size_t i = 0; i < (size_t)C * 2 * (size_t)q; i++)
        if (!isfinite(starts[i]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "gen_cl: start state of chain %zu is not finite",
                                i / (2 * (size_t)q));
    return GPDM_OK;
}

/* s->wg: GCL_WG, or env GPDM_GEN_WG (a power of two in 1..1024). */
static int parse_wg(gcl *s, gpdm_err *err)
{
    s->wg = GCL_WG;
    const char *v = getenv("GPDM_GEN_WG");
    if (v && *v) {
        char *end = NULL;
        long w = strtol(v, &end, 10);
        if (!end || *end || w < 1 || w > 1024 || (w & (w - 1)))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "GPDM_GEN_WG='%s': want a power of two in 1..1024", v);
        s->wg = (int)w;
    }
    return GPDM_OK;
}

/* The S = K_** - V^T V blocks of gpdm_gemm_v8tn (s->tnr, s->tnc, s->tnw): 4x4x8, or env
 * GPDM_GEN_TN=RxCxW (4x2x4, 3x3x4, 2x4x4 measured no faster). */
static int parse_tn(gcl *s, gpdm_err *err)
{
    s->tnr = 4, s->tnc = 4, s->tnw = 8;
    const char *v = getenv("GPDM_GEN_TN");
    int r = 0, c = 0, w = 0;
    char extra;
    if (v && *v) {
        if (sscanf(v, "%dx%dx%d%c", &r, &c, &w, &extra) != 3 || r < 1 || r > 8 || c < 1 || c > 8 ||
            (w != 4 && w != 8))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "GPDM_GEN_TN='%s': want RxCxW, R and C in 1..8, W 4 or 8", v);
        s->tnr = r, s->tnc = c, s->tnw = w;
    }
    return GPDM_OK;
}

/* Env GPDM_GEN_GEMM=p8 | p8xNB | v8 | v8x16 | tiled over the device's default in s->v8,
 * s->p8 (and the block widths s->p8nb, s->v8nb). */
static int parse_gemm_kind(gcl *s, gpdm_err *err)
{
    const char *v = getenv("GPDM_GEN_GEMM");
    int nbv = 0;
    char extra;
    if (!v || !*v) return GPDM_OK;
    if (!strcmp(v, "p8")) {
        s->v8 = s->p8 = 1;
    } else if (sscanf(v, "p8x%d%c", &nbv, &extra) == 1 && nbv >= 1 && nbv <= 16) {
        s->v8 = s->p8 = 1;
        s->p8nb = nbv;
    } else if (!strcmp(v, "v8") || !strcmp(v, "v8x16")) {
        s->v8 = 1;
        s->p8 = 0;
        s->v8nb = v[2] ? 16 : 8;
    } else if (!strcmp(v, "tiled")) {
        s->v8 = s->p8 = 0;
    } else {
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "GPDM_GEN_GEMM='%s': want p8, p8xNB (NB 1..16), v8, v8x16 or tiled", v);
    }
    return GPDM_OK;
}

/* Work-group sizes, GEMM tile and the dense products' kernels (s->wg, gts, gwpt, v8, p8,
 * v8nb, p8nb, Pn, tn*) from the device and the env overrides, checked against the device's
 * maximum work-group size. */
static int configure(gcl *s, const struct gpdm_cl_ctx *ctx, gpdm_err *err)
{
    int status;
    s->gts = GCL_GEMM_TS;
    s->gwpt = GCL_GEMM_WPT;
    if ((status = parse_wg(s, err))) return status;
    if ((status = parse_tile("GPDM_CL_GEMM", &s->gts, &s->gwpt, err))) return status;
    /* dense products: on a CPU device double8 register blocks over a packed A (p8, the
     * default) or over A as stored (v8, v8x16), local-memory tiles elsewhere (tiled) */
    s->v8 = (ctx->info.type & CL_DEVICE_TYPE_CPU) != 0;
    s->p8 = s->v8;
    s->v8nb = 16; /* 8 x 16 blocks: 1.35x faster than 8 x 8 on PoCL (bench_energy) */
    s->p8nb = 6;  /* 8 x 6: 12 of AVX2's 16 registers hold the block (bench_energy) */
    s->Pn = (s->Nd + 7) / 8;
    if ((status = parse_tn(s, err)) || (status = parse_gemm_kind(s, err))) return status;
    if ((size_t)s->wg > ctx->info.max_wg_size ||
        (size_t)(s->gts * s->gts / s->gwpt) > ctx->info.max_wg_size)
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                            "gen_cl: work-group sizes (%d, %d) exceed the device's maximum "
                            "%zu",
                            s->wg, s->gts * s->gts / s->gwpt, ctx->info.max_wg_size);
    return GPDM_OK;
}

/* s->defines, s->gdefines from the configuration, and every kernel (gen_energy.cl, gemm.cl;
 * built once per ctx) into s->k_*. */
static int get_kernels(gcl *s, struct gpdm_cl_ctx *ctx, gpdm_err *err)
{
    int status;
    snprintf(s->defines, sizeof s->defines, "GEN_Q=%d GEN_WG=%d", s->q, s->wg);
    snprintf(s->gdefines, sizeof s->gdefines,
             "GEMM_TS=%d GEMM_WPT=%d GEMM_V8_NB=%d GEMM_P8_NB=%d GEMM_TN_R=%d GEMM_TN_C=%d "
             "GEMM_TN_W=%d",
             s->gts, s->gwpt, s->v8nb, s->p8nb, s->tnr, s->tnc, s->tnw);
    struct {
        const char *name;
        cl_kernel *k;
    } ks[] = {{"gen_gather", &s->k_gather},
              {"gen_rows", &s->k_rows},
              {"gen_kss", &s->k_kss},
              {"gen_chol", &s->k_chol},
              {"gen_trinv", &s->k_trinv},
              {"gen_ginv", &s->k_ginv},
              {"gen_markov", &s->k_markov},
              {"gen_contract", &s->k_contract},
              {"gen_assemble", &s->k_assemble},
              {"gen_rows_v8", &s->k_rows8},
              {"gen_contract_v8", &s->k_contract8},
              {"gen_chol_v8", &s->k_chol8},
              {"gen_kss_v8", &s->k_kss8},
              {"gen_ginv_v8", &s->k_ginv8}};
    for (size_t i = 0; i < sizeof ks / sizeof ks[0]; i++)
        if ((status =
                 gpdm_cl_kernel_get(ctx, "gen_energy.cl", s->defines, ks[i].name, ks[i].k, err)))
            return status;
    if ((status = gpdm_cl_kernel_get(ctx, "gemm.cl", s->gdefines, "gpdm_gemm_batched", &s->k_bgemm,
                                     err)) ||
        (status = gpdm_cl_kernel_get(ctx, "gemm.cl", s->gdefines, "gpdm_gemm_v8", &s->k_v8, err)) ||
        (status = gpdm_cl_kernel_get(ctx, "gemm.cl", s->gdefines, "gpdm_gemm_p8", &s->k_p8, err)) ||
        (status =
             gpdm_cl_kernel_get(ctx, "gemm.cl", s->gdefines, "gpdm_gemm_v8tn", &s->k_v8tn, err)))
        return status;
    return GPDM_OK;
}

/* The training data as the device wants it, in one host block (*out, OUT; the caller frees
 * it): L^-1 from the predictor's factor (of K_X + jitter I, as the reference; zeros above),
 * its transpose, both packed in 8-row panels (Np = 8 Pn rows), then U and A packed:
 *   [L^-1: Nd Nd][L^-T: Nd Nd][L^-1 packed: Np Nd][L^-T packed: Np Nd][U: Np 2q][A: Np q] */
static int host_tables(const gcl *s, const gpdm_dyn *dyn, double **out, gpdm_err *err)
{
    const int q = s->q;
    const size_t Nd = (size_t)s->Nd, dsz = sizeof(double);
    const size_t Np = (size_t)s->Pn * 8; /* N_d rounded up to whole panels */
    const size_t qq = (size_t)q;
    double *linv = calloc(2 * Nd * Nd + 2 * Np * Nd + Np * 3 * qq, dsz);
    *out = linv;
    if (!linv) return gpdm_err_set(err, GPDM_ERR_NOMEM, "gen_cl: out of memory (L^-1)");
    int status = gpdm_linalg_tri_inverse_lower(s->Nd, dyn->L, s->Nd, linv, "gen_cl: K_X", err);
    if (status) return status;
    for (size_t j = 0; j < Nd; j++)
        for (size_t i = 0; i < Nd; i++) linv[Nd * Nd + j + i * Nd] = linv[i + j * Nd];
    gpdm_linalg_pack8(linv, s->Nd, s->Nd, s->Nd, 0, linv + 2 * Nd * Nd);
    gpdm_linalg_pack8(linv, s->Nd, s->Nd, s->Nd, 1, linv + 2 * Nd * Nd + Np * Nd);
    double *Upk = linv + 2 * Nd * Nd + 2 * Np * Nd, *Apk = Upk + Np * 2 * qq;
    gpdm_linalg_pack8(dyn->U, s->Nd, 2 * q, s->Nd, 0, Upk);
    gpdm_linalg_pack8(dyn->A, s->Nd, q, s->Nd, 0, Apk);
    return GPDM_OK;
}

/* Every device buffer: the training data (dyn's U, A and the host_tables block linv), the
 * starts, the work buffers sized for the mode and products, and eval's x, E, grad. */
static int create_buffers(gcl *s, const gpdm_dyn *dyn, const double *starts, const double *linv,
                          gpdm_err *err)
{
    int status;
    const int joint = s->mode == GPDM_DYN_JOINT;
    const size_t C = (size_t)s->C, Nd = (size_t)s->Nd, np = (size_t)s->np, CM = (size_t)s->CM;
    const size_t dsz = sizeof(double), Np = (size_t)s->Pn * 8, qq = (size_t)s->q;
    const double *Upk = linv + 2 * Nd * Nd + 2 * Np * Nd, *Apk = Upk + Np * 2 * qq;
    if ((status = mkbuf(s, &s->dU, Nd * 2 * qq * dsz, dyn->U, err)) ||
        (status = mkbuf(s, &s->dA, Nd * qq * dsz, dyn->A, err)) ||
        (status = mkbuf(s, &s->dUp, Np * 2 * qq * dsz, Upk, err)) ||
        (status = mkbuf(s, &s->dAp, Np * qq * dsz, Apk, err)) ||
        (status = mkbuf(s, &s->dLinv, Nd * Nd * dsz, linv, err)) ||
        (status = mkbuf(s, &s->dLinvT, Nd * Nd * dsz, linv + Nd * Nd, err)) ||
        (status = mkbuf(s, &s->dLinvP, s->p8 ? Np * Nd * dsz : 0, s->p8 ? linv + 2 * Nd * Nd : NULL,
                        err)) ||
        (status = mkbuf(s, &s->dLinvTP, s->p8 ? Np * Nd * dsz : 0,
                        s->p8 ? linv + 2 * Nd * Nd + Np * Nd : NULL, err)) ||
        (status = mkbuf(s, &s->dstarts, C * 2 * qq * dsz, starts, err)) ||
        (status = mkbuf(s, &s->dUh, CM * 2 * qq * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dfail, C * sizeof(cl_int), NULL, err)) ||
        (status = mkbuf(s, &s->dB1, (s->p8 ? Np : Nd) * CM * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dKr, Nd * CM * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dB2, Nd * CM * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dKq, s->v8 && joint ? C * np * np * dsz : 0, NULL, err)) ||
        (status = mkbuf(s, &s->dVt, s->p8 && joint ? C * ((np + 7) / 8) * 8 * Nd * dsz : 0, NULL,
                        err)) ||
        (status = mkbuf(s, &s->dR, CM * qq * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dBt, CM * qq * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dS, joint ? C * np * np * dsz : 0, NULL, err)) ||
        (status = mkbuf(s, &s->dW, joint ? C * np * np * dsz : 0, NULL, err)) ||
        (status = mkbuf(s, &s->dEp, CM * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dgd, joint ? 0 : CM * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->ddU, CM * 2 * qq * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dx, C * (size_t)s->n * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dE, C * dsz, NULL, err)) ||
        (status = mkbuf(s, &s->dgrad, C * (size_t)s->n * dsz, NULL, err)))
        return status;
    return GPDM_OK;
}

/* Packed joint path: V^T's buffer zeroed once (the lanes of its last panels past np are
 * read, never written); blocking. */
static int zero_vt(gcl *s, struct gpdm_cl_ctx *ctx, gpdm_err *err)
{
    int status = GPDM_OK;
    const size_t C = (size_t)s->C, Nd = (size_t)s->Nd, np = (size_t)s->np, dsz = sizeof(double);
    const cl_double zero = 0.0;
    GPDM_CL_TRY(clEnqueueFillBuffer(ctx->queue, s->dVt, &zero, sizeof zero, 0,
                                    (size_t)C * ((np + 7) / 8) * 8 * Nd * dsz, 0, NULL, NULL));
    GPDM_CL_TRY(clFinish(ctx->queue));
fail:
    return status;
}

int gpdm_gen_cl_energy_create(struct gpdm_cl_ctx *ctx, const gpdm_dyn *dyn, int T, int C,
                              gpdm_dyn_mode mode, const double *starts, gpdm_cl_energy *out,
                              gpdm_err *err)
{
    int status = GPDM_OK;
    double *linv = NULL;
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gen_cl: no provider struct");
    memset(out, 0, sizeof *out);
    if ((status = check_create_args(ctx, dyn, T, C, mode, starts, err))) return status;
    const int q = dyn->q;
    gcl *s = calloc(1, sizeof *s);
    if (!s) return gpdm_err_set(err, GPDM_ERR_NOMEM, "gen_cl: out of memory");
    out->state = s;
    out->free_state = gcl_free_state;
    out->enqueue = gcl_enqueue;
    out->ctx = ctx;
    s->ctx = ctx;
    s->mode = mode;
    s->Nd = dyn->Nd;
    s->q = q;
    s->T = T;
    s->C = C;
    s->np = T - 2;
    s->n = (T - 2) * q;
    s->CM = C * (T - 2);
    memcpy(s->a, dyn->a, sizeof s->a);
    out->C = C;
    out->n = s->n;
    out->flops_per_eval = gpdm_gen_cl_flops(s->Nd, q, T, C, mode);
    if ((status = configure(s, ctx, err)) || (status = get_kernels(s, ctx, err)) ||
        (status = host_tables(s, dyn, &linv, err)) ||
        (status = create_buffers(s, dyn, starts, linv, err)))
        goto fail;
    if (s->p8 && mode == GPDM_DYN_JOINT && (status = zero_vt(s, ctx, err))) goto fail;
    free(linv);
    return GPDM_OK;
fail:
    free(linv);
    gpdm_cl_energy_free(out);
    memset(out, 0, sizeof *out);
    return status;
}
