/* backend_sparse_cl: the OpenCL form of the sparse (inducing-point) objective, backends
 * "sparse-cl" (DTC) and "sparse-fitc-cl" (FITC) of backend.h. Same theta, L, gradient, index
 * sets and jitter rules as gpdm_sparse_eval (model/gpdm_sparse.h, docs/sparse.md, whose
 * symbols this file uses), with every O(n m^2), O(n m d) and O(n m q) step on the device and
 * the m x m algebra on the host. Per GP (the pose GP: n = N, d = D, inputs X; the dynamics
 * GP: n = N_d pairs, d = q, inputs U = [x_{t-1}; x_{t-2}]) and evaluation:
 *
 *   host    the inputs A = [X or U, 1] (a ones column) and the inducing rows Zc = A[I or J]
 *           (O(n q)), FITC's kd; uploaded
 *   device  K_nm, K_mm (kern_rbf.cl; the dynamics GP's linear + RBF and its RBF part R,
 *           sparse.cl); K_mm read back                                              wait 1
 *   host    Lm = chol(K_mm + floor) with gpdm_linalg_chol's escalation; Lm, Lm^T up
 *   device  Vt = K_nm Lm^-T (row-wise forward substitution, sparse.cl), Lambda and
 *           S1 = Lambda^-1 Vt, A' - I = Vt^T S1 and S1^T T (gemm.cl); read back     wait 2
 *   host    Lambda checked, chol(A'), ln|Sigma|, Z = A'^-1 S1^T T; with the gradient A'^-1,
 *           H W = Z diag(w^2); up
 *   device  B = Lambda^-1 T - S1 Z, c_k = t_k . B_k (objective.cl's column dots); with the
 *           gradient F = dL/dK_nm as gpdm_sparse.c's gp_grad forms it (FITC: P = S1 R^-T R^-1
 *           by two row solves, g, the diag(g) terms, Vt^T diag(g) Vt), F Lm^-1 (row-wise back
 *           substitution), e = F .* R and the contraction products e [Zc 1], e^T [A 1] (and
 *           the linear part's F Zc, F^T A); read back                                wait 3
 *   host    the terms; Gm = dL/dK_mm (m x m), K_mm's contraction, the O(n q) ends of K_nm's
 *           (docs/sparse.md 3: -beta (rs_i a_i - (e Z)_i) etc. from the products' ones
 *           columns), the split of dL/dU onto X, the start priors, W terms, hyperparameters.
 * The two GPs run stage by stage side by side, so an evaluation waits three times.
 *
 * Why row-wise substitution for Vt and F Lm^-1, not Lm^-1 on the host and a GEMM: it is the
 * reference's own method (dtrsm), so both paths make roundoff of the same kind and size, and
 * that matters here - K_mm reaches condition numbers of 1e12 on learned models
 * (docs/sparse.md 5) and an explicit inverse's error grows with them; it also spares an
 * O(m^3) inversion on the host. The products go through gemm.cl (its CPU kernels v8 and
 * v8tn, or the tiled gpdm_gemm_batched): cl_gemm.c's packed p8 helper would need every left
 * operand (S1, B, e, F: made on the device each evaluation) packed first.
 *
 * FORMS. On a CPU device (PoCL) the CPU form: sparse.cl's row kernels on double8 row blocks
 * (SP_W 8), gemm.cl's gpdm_gemm_v8 / gpdm_gemm_v8tn; on any other device the work-group
 * form: one row per work-item (SP_W 1), gpdm_gemm_batched. Env GPDM_CL_OBJ_FORM=cpu|wg forces
 * either, as for the exact backend (backend_cl.c). Same results up to roundoff.
 *
 * Set-up once (create): context and queue, four programs (sparse.cl, gemm.cl, kern_rbf.cl,
 * objective.cl) and their kernels, every device buffer and host array, Y uploaded. An
 * evaluation creates nothing. Borrowing as backend_cl.c: Y, sizes and sequences must not
 * change; lambda, W mode, masks, a, b, w, kappa^2 may. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "cl/cl_gemm.h"
#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_linalg.h"
#include "model/backend_impl.h"
#include "model/gpdm_sparse.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

/* gemm.cl's launch shapes (its defaults, passed as defines as well); objective.cl's column
 * dots' work-group; 1-D and 2-D global sizes are rounded up to these. */
#define SPC_GEMM_TS  16
#define SPC_GEMM_WPT 4
#define SPC_V8_NB    8
#define SPC_TN_R     4
#define SPC_TN_C     4
#define SPC_P8_NB    6
#define SPC_RED_WG   64
#define SPC_ROUND1   64
#define SPC_ROUND2   8
enum { SPC_FORM_WG = 0, SPC_FORM_CPU = 1 };

static const double LN_2PI = 1.8378770664093454835606594728112;

typedef gpdm_obj_hyp hyp;

/* One GP: sizes, the per-evaluation constants, and its device buffers d* with their host
 * mirrors (the same names without d; NULL where the host never sees it). */
typedef struct sgp {
    int n, m, d, din;  /* points, inducing points, target columns, input dimensions */
    int split;         /* 1: linear + RBF kernel, its RBF part kept apart (dynamics GP) */
    const int *zrow;   /* the m inducing rows among the n (iy or jx) */
    int on;            /* evaluated this time */
    double h1, h2, h3; /* kernel amplitude, inverse width, linear weight (b1, b2, 0 / a1..a3) */
    double s, c, dd;   /* noise, term weight, ln|Sigma| multiplier */
    double jitter, ldet, trG;
    /* n x (din + 1), m x (din + 1): the inputs and inducing inputs with a ones column */
    cl_mem dA, dZc;
    double *A, *Zc;
    cl_mem dT, dkd, dw, dKnm, dRnm, dKmm, dRmm, dLm, dLmT, dVt, dS1, dS1p, dF, dlam, dAp, dAi, dR,
        dRT, dZ, dHWt, dB, dg, dEZ, dEtA, dFZ, dFtA, dVgV, dres;
    double *T, *kd, *w, *Kmm, *Rmm, *Lm, *LmT, *Ap, *ApT, *Ai, *Gm, *Z, *HWt, *lam, *g, *EZ, *EtA,
        *FZ, *FtA, *VgV, *res, *B;
} sgp;

typedef struct spcl {
    gpdm_cl_ctx ctx;
    int N, D, q, S, Nd, M, fitc, form;
    double jitter_rel;
    int *ints; /* one block: starts (S), iy (m_Y), jx (m_X), pair_t (N_d) */
    const int *starts, *pair_t;
    char gdefines[160], sdefines[64];
    cl_kernel k_kern, k_trsm, k_lambda, k_rdiv, k_fitc_g, k_fitc_f, k_mul, k_coldot;
    cl_kernel k_v8, k_tn, k_p8, k_bg;    /* gemm.cl: the CPU form's three, the wg form's one */
    sgp gp[2];                           /* the pose GP, the dynamics GP (n = 0 when N_d = 0) */
    double *hmem, *wv, *wact, *dU, *scr; /* dU: N_d x 2q, dL/dU; scr: max m scratch */
    int nbuf;
    size_t bytes;
} spcl;

/* ---- enqueueing ------------------------------------------------------------------------- */

typedef struct karg {
    size_t size;
    const void *p;
} karg;
#define KA(v) ((karg){sizeof(v), &(v)})

/* Sets k's na arguments and enqueues it over global (rounded up to multiples of round, each
 * dimension; nothing when one is 0), local size local (NULL: the runtime's). */
static int enqueue(spcl *s, cl_kernel k, const karg *a, int na, cl_uint dim, const size_t *global,
                   size_t round, const size_t *local, gpdm_err *err)
{
    int status = GPDM_OK;
    size_t g[3];
    for (cl_uint i = 0; i < dim; i++) {
        if (global[i] == 0) return GPDM_OK;
        g[i] = (global[i] + round - 1) / round * round;
    }
    for (int i = 0; i < na; i++)
        GPDM_CL_TRY(clSetKernelArg(k, (cl_uint)i, a[i].size, a[i].p));
    GPDM_CL_TRY(clEnqueueNDRangeKernel(s->ctx.queue, k, dim, NULL, g, local, 0, NULL, NULL));
fail:
    return status;
}

/* A non-blocking transfer of count doubles between host h and device buffer d: up (write)
 * or back (read). */
static int xfer(spcl *s, cl_mem d, double *h, size_t count, int up, gpdm_err *err)
{
    int status = GPDM_OK;
    const size_t bytes = count * sizeof *h;
    cl_command_queue Q = s->ctx.queue;
    if (count)
        GPDM_CL_TRY(up ? clEnqueueWriteBuffer(Q, d, CL_FALSE, 0, bytes, h, 0, NULL, NULL)
                       : clEnqueueReadBuffer(Q, d, CL_FALSE, 0, bytes, h, 0, NULL, NULL));
fail:
    return status;
}
#define put(s, d, h, n, err) xfer((s), (d), (h), (n), 1, (err))
#define get(s, d, h, n, err) xfer((s), (d), (h), (n), 0, (err))

static int finish(spcl *s, gpdm_err *err)
{
    int status = GPDM_OK;
    GPDM_CL_TRY(clFinish(s->ctx.queue));
fail:
    return status;
}

/* One product C = alpha op(A) B + beta C (C in place), column-major: op(A) = A (M x K) or
 * A^T (ta: A stored K x M); B K x N; lower: only C's lower triangle (ta products only).
 * Apk: A (ta 0) also in gemm.cl's packed panels, or NULL: the CPU form then runs
 * gpdm_gemm_p8 (cl_gemm.h), the fastest of its products on PoCL. */
typedef struct mm {
    int ta, M, N, K;
    double alpha;
    cl_mem A;
    int lda;
    cl_mem B;
    int ldb;
    double beta;
    cl_mem C;
    int ldc, lower;
    cl_mem Apk;
} mm;

static int mm_run(spcl *s, const mm *p, gpdm_err *err)
{
    const cl_int M = p->M, N = p->N, K = p->K, lda = p->lda, ldb = p->ldb, ldc = p->ldc, ta = p->ta,
                 lower = p->lower, zero = 0;
    const cl_long z = 0;
    const cl_double alpha = p->alpha, beta = p->beta;
    if (s->form == SPC_FORM_WG) { /* gpdm_gemm_batched, one batch */
        const karg a[] = {KA(M),    KA(N),    KA(K),    KA(alpha), KA(p->A), KA(lda),
                          KA(z),    KA(ta),   KA(zero), KA(p->B),  KA(ldb),  KA(z),
                          KA(beta), KA(p->C), KA(ldc),  KA(z),     KA(lower)};
        const size_t ts = SPC_GEMM_TS, rts = SPC_GEMM_TS / SPC_GEMM_WPT;
        const size_t local[3] = {ts, rts, 1};
        const size_t global[3] = {((size_t)M + ts - 1) / ts * ts, ((size_t)N + ts - 1) / ts * rts,
                                  1};
        return enqueue(s, s->k_bg, a, 17, 3, global, 1, local, err);
    }
    if (p->Apk && !p->ta) {
        const gpdm_cl_p8 d = {.M = p->M,
                              .N = p->N,
                              .K = p->K,
                              .alpha = p->alpha,
                              .A = p->Apk,
                              .B = p->B,
                              .ldb = p->ldb,
                              .beta = p->beta,
                              .C = p->C,
                              .ldc = p->ldc,
                              .nb = 1};
        return gpdm_cl_gemm_p8(s->ctx.queue, s->k_p8, SPC_P8_NB, &d, NULL, err);
    }
    if (p->ta) { /* gpdm_gemm_v8tn: C = alpha A^T B + beta C */
        const karg a[] = {KA(M),   KA(N), KA(K),    KA(alpha), KA(p->A), KA(lda), KA(z), KA(p->B),
                          KA(ldb), KA(z), KA(beta), KA(p->C),  KA(p->C), KA(ldc), KA(z), KA(lower)};
        const size_t global[3] = {((size_t)M + SPC_TN_R - 1) / SPC_TN_R,
                                  ((size_t)N + SPC_TN_C - 1) / SPC_TN_C, 1};
        return enqueue(s, s->k_tn, a, 16, 3, global, 1, NULL, err);
    }
    const karg a[] = {KA(M),    KA(N),   KA(K), KA(alpha), KA(p->A), KA(lda), KA(z), KA(zero),
                      KA(p->B), KA(ldb), KA(z), KA(beta),  KA(p->C), KA(ldc), KA(z)};
    const size_t global[3] = {((size_t)M + 7) / 8, ((size_t)N + SPC_V8_NB - 1) / SPC_V8_NB, 1};
    return enqueue(s, s->k_v8, a, 15, 3, global, 1, NULL, err);
}

/* out[off + k] = t_k . b_k over n rows for k < ncols (objective.cl gpdm_obj_coldot: one
 * work-group per column, a fixed tree). */
static int coldot(spcl *s, int n, int ncols, cl_mem T, cl_mem B, cl_mem out, int off, gpdm_err *err)
{
    const cl_int cn = n, one = 1, coff = off;
    const karg a[] = {KA(cn), KA(T), KA(cn), KA(B), KA(cn), KA(one), KA(out), KA(coff)};
    const size_t global = (size_t)ncols * SPC_RED_WG, local = SPC_RED_WG;
    return enqueue(s, s->k_coldot, a, 8, 1, &global, 1, &local, err);
}

/* Work-items of a row kernel over n rows (row blocks of 8 in the CPU form). */
static size_t row_items(const spcl *s, int n)
{
    return s->form == SPC_FORM_CPU ? ((size_t)n + 7) / 8 : (size_t)n;
}

/* Y = X C^-1 row by row (sparse.cl gpdm_sparse_trsm_rows): back 0 with C = L^T (upper), back
 * 1 with C = L (lower). X and Y: g's n x m layout. */
static int trsm_rows(spcl *s, const sgp *g, cl_mem C, int back, cl_mem X, cl_mem Y, gpdm_err *err)
{
    const cl_int n = g->n, m = g->m, cb = back;
    const karg a[] = {KA(n), KA(m), KA(C), KA(cb), KA(X), KA(Y)};
    const size_t global = row_items(s, g->n);
    return enqueue(s, s->k_trsm, a, 6, 1, &global, SPC_ROUND1, NULL, err);
}

/* ---- errors ------------------------------------------------------------------------------ */

/* Re-records err's message as "sparse objective (cl): WHAT: message". */
static int prefix_err(gpdm_err *err, int st, const char *what)
{
    return gpdm_err_prefix(err, st, "sparse objective (cl): %s", what);
}

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* ---- stage 1: inputs and kernel matrices ------------------------------------------------ */

/* g's host inputs from X (theta's N x q): A = [X, 1] for the pose GP; for the dynamics GP
 * A = [x_{t-1}, x_{t-2}, 1] and T = x_t per pair; Zc = A's inducing rows; FITC's kd (b1;
 * a1 + a3 |u_i|^2). */
static void gp_inputs(const spcl *s, sgp *g, const double *X)
{
    const int n = g->n, m = g->m, din = g->din, q = s->q, N = s->N;
    if (!g->split) {
        memcpy(g->A, X, (size_t)n * (size_t)q * sizeof *X);
    } else {
        for (int p = 0; p < n; p++) { /* columns d < q from x_{t-1}, q .. 2q - 1 from x_{t-2} */
            const int t = s->pair_t[p];
            for (int d = 0; d < 2 * q; d++)
                g->A[IDX(p, d, n)] = X[IDX(t - 1 - d / q, d % q, N)];
            for (int d = 0; d < q; d++)
                g->T[IDX(p, d, n)] = X[IDX(t, d, N)];
        }
    }
    for (int i = 0; i < n; i++)
        g->A[IDX(i, din, n)] = 1.0;
    for (int k = 0; k <= din; k++)
        for (int j = 0; j < m; j++)
            g->Zc[IDX(j, k, m)] = g->A[IDX(g->zrow[j], k, n)];
    if (!s->fitc) return;
    for (int i = 0; i < n; i++) {
        double uu = 0;
        for (int d = 0; g->split && d < din; d++)
            uu += g->A[IDX(i, d, n)] * g->A[IDX(i, d, n)];
        g->kd[i] = g->split ? g->h1 + g->h3 * uu : g->h1;
    }
}

/* The noise-free kernel between nr rows of R (ld ldr) and Zc into K (and its RBF part KR for
 * the dynamics GP), ld ldk (sparse.cl gpdm_sparse_kern). */
static int gp_kernel(spcl *s, const sgp *g, int nr, cl_mem R, int ldr, cl_mem K, cl_mem KR, int ldk,
                     gpdm_err *err)
{
    const cl_int cn = nr, cm = g->m, cdin = g->din, cldr = ldr, cldz = g->m, split = g->split,
                 cldk = ldk;
    const cl_double h1 = g->h1, h2 = g->h2, h3 = g->h3;
    const karg a[] = {KA(cn), KA(cm), KA(cdin), KA(R),     KA(cldr), KA(g->dZc), KA(cldz),
                      KA(h1), KA(h2), KA(h3),   KA(split), KA(K),    KA(KR),     KA(cldk)};
    const size_t global[2] = {row_items(s, nr), (size_t)g->m};
    return enqueue(s, s->k_kern, a, 14, 2, global, SPC_ROUND2, NULL, err);
}

/* Uploads g's inputs, builds K_nm and K_mm (with their RBF parts), reads K_mm back. */
static int gp_build(spcl *s, sgp *g, gpdm_err *err)
{
    const size_t n = (size_t)g->n, m = (size_t)g->m, a = (size_t)g->din + 1;
    int st;
    if ((st = put(s, g->dA, g->A, n * a, err)) || (st = put(s, g->dZc, g->Zc, m * a, err)) ||
        (g->split && (st = put(s, g->dT, g->T, n * (size_t)g->d, err))) ||
        (s->fitc && (st = put(s, g->dkd, g->kd, n, err))) ||
        (!g->split && (st = put(s, g->dw, g->w, (size_t)g->d, err))) ||
        (st = gp_kernel(s, g, g->n, g->dA, g->n, g->dKnm, g->dRnm, g->n, err)) ||
        (st = gp_kernel(s, g, g->m, g->dZc, g->m, g->dKmm, g->dRmm, g->m, err)) ||
        (st = get(s, g->dKmm, g->Kmm, m * m, err)))
        return st;
    return g->split ? get(s, g->dRmm, g->Rmm, m * m, err) : GPDM_OK;
}

/* ---- stage 2: the factor of K_mm, the projection ---------------------------------------- */

/* The lower triangle of L (m x m) transposed into LT's upper triangle, zeros below. */
static void transpose_lower(int m, const double *L, double *LT)
{
    for (int j = 0; j < m; j++)
        for (int i = 0; i < m; i++)
            LT[IDX(i, j, m)] = i <= j ? L[IDX(j, i, m)] : 0.0;
}

/* Host: Lm = chol(K_mm + floor I), gpdm_linalg_chol's escalation on top (g->jitter: the
 * escalation only); Lm and Lm^T up. */
static int gp_factor_kmm(spcl *s, sgp *g, const char *what, gpdm_err *err)
{
    const int m = g->m;
    memcpy(g->Lm, g->Kmm, (size_t)m * (size_t)m * sizeof *g->Lm);
    gpdm_linalg_sym_fill_upper(m, g->Lm, m); /* exactly symmetric for the jitter retries */
    double mean = 0;
    for (int j = 0; j < m; j++)
        mean += g->Kmm[IDX(j, j, m)];
    mean /= m;
    for (int j = 0; j < m; j++)
        g->Lm[IDX(j, j, m)] += s->jitter_rel * mean;
    int st = gpdm_linalg_chol(m, g->Lm, m, GPDM_LINALG_JITTER_MAX_REL, s->scr, &g->jitter, err);
    if (st) return prefix_err(err, st, what);
    transpose_lower(m, g->Lm, g->LmT);
    const size_t mm2 = (size_t)m * (size_t)m;
    if ((st = put(s, g->dLm, g->Lm, mm2, err))) return st;
    return put(s, g->dLmT, g->LmT, mm2, err);
}

/* Device: Vt = K_nm Lm^-T, Lambda, S1 = Lambda^-1 Vt, A' - I = Vt^T S1 (lower) into Ap and
 * S1^T T into Z; Lambda, Ap, Z read back. */
static int gp_project(spcl *s, sgp *g, gpdm_err *err)
{
    const cl_int n = g->n, m = g->m, fitc = s->fitc, pack = g->dS1p != NULL;
    const cl_double noise = g->s;
    const karg a[] = {KA(n),      KA(m),       KA(noise),  KA(fitc), KA(g->dkd),
                      KA(g->dVt), KA(g->dlam), KA(g->dS1), KA(pack), KA(g->dS1p)};
    const size_t rows = row_items(s, g->n);
    const mm ap = {1,      g->m, g->m, g->n,   1.0,  g->dVt, g->n,
                   g->dS1, g->n, 0.0,  g->dAp, g->m, 1,      NULL};
    const mm z0 = {1, g->m, g->d, g->n, 1.0, g->dS1, g->n, g->dT, g->n, 0.0, g->dZ, g->m, 0, NULL};
    const size_t mm2 = (size_t)m * (size_t)m;
    int st;
    if ((st = trsm_rows(s, g, g->dLmT, 0, g->dKnm, g->dVt, err)) ||
        (st = enqueue(s, s->k_lambda, a, 10, 1, &rows, SPC_ROUND1, NULL, err)) ||
        (st = mm_run(s, &ap, err)) || (st = mm_run(s, &z0, err)) ||
        (st = get(s, g->dlam, g->lam, (size_t)n, err)) || (st = get(s, g->dAp, g->Ap, mm2, err)))
        return st;
    return get(s, g->dZ, g->Z, (size_t)m * (size_t)g->d, err);
}

/* ---- stage 3: the factor of A', the solve, the gradient's device part ------------------- */

/* Host: Lambda checked, ln|Sigma| = sum ln lam_i + ln|A'| (A' factored in Ap), Z = A'^-1 S1^T T
 * up; with the gradient A'^-1 into Ai, H W^T = (Z diag(w^2))^T into HWt, and A'^-1 (DTC) or
 * A''s factor R and R^T (FITC, for P = S1 A'^-1 by two solves) up. */
static int gp_factor_a(spcl *s, sgp *g, int grad, const char *what, gpdm_err *err)
{
    const int n = g->n, m = g->m, d = g->d;
    const size_t mm2 = (size_t)m * (size_t)m;
    double sl = 0;
    int i = 0;
    while (i < n && g->lam[i] > 0 && isfinite(g->lam[i]))
        sl += log(g->lam[i++]);
    if (i < n)
        return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                            "sparse objective (cl): %s: noise diagonal %g at point %d is not > 0",
                            what, g->lam[i], i + 1);
    for (int j = 0; j < m; j++)
        g->Ap[IDX(j, j, m)] += 1.0;
    gpdm_linalg_sym_fill_upper(m, g->Ap, m);
    int st = gpdm_linalg_chol(m, g->Ap, m, 0.0, NULL, NULL, err);
    if (st || (st = gpdm_linalg_chol_solve(m, d, g->Ap, m, g->Z, m, err)))
        return prefix_err(err, st, what);
    g->ldet = sl + gpdm_linalg_chol_logdet(m, g->Ap, m);
    if ((st = put(s, g->dZ, g->Z, (size_t)m * (size_t)d, err)) || !grad) return st;
    if ((st = gpdm_linalg_chol_inverse(m, g->Ap, m, g->Ai, m, err)))
        return prefix_err(err, st, what);
    for (int k = 0; k < d; k++)
        for (int j = 0; j < m; j++)
            g->HWt[IDX(k, j, d)] = g->Z[IDX(j, k, m)] * g->w[k] * g->w[k];
    if ((st = put(s, g->dHWt, g->HWt, (size_t)d * (size_t)m, err))) return st;
    if (!s->fitc) return put(s, g->dAi, g->Ai, mm2, err);
    transpose_lower(m, g->Ap, g->ApT);
    if ((st = put(s, g->dR, g->Ap, mm2, err))) return st;
    return put(s, g->dRT, g->ApT, mm2, err);
}

/* Device, before Lm^-1: F = c dd P - c Bw H^T - 2 diag(g) Vt with P = S1 A'^-1 = S1 R^-T R^-1,
 * g = dL/dLambda (read back) and Vt^T diag(g) Vt into VgV (read back) - FITC; or
 * F = c dd S1 A'^-1 - c Bw H^T (DTC). Bw H^T = B (H W)^T. */
static int gp_f(spcl *s, sgp *g, gpdm_err *err)
{
    const int n = g->n, m = g->m, d = g->d;
    const mm bh = {0,     n, m, d,   -g->c, g->dB, n, g->dHWt, d, s->fitc ? g->c * g->dd : 1.0,
                   g->dF, n, 0, NULL};
    int st;
    if (!s->fitc) {
        const mm sa = {0, n, m, m, g->c * g->dd, g->dS1, n, g->dAi, m, 0.0, g->dF, n, 0, g->dS1p};
        if ((st = mm_run(s, &sa, err))) return st;
        return mm_run(s, &bh, err);
    }
    const cl_int cn = n, cm = m, cd = d;
    const cl_double c = g->c, hdd = 0.5 * g->dd;
    const karg ag[] = {KA(cn),    KA(cm),     KA(cd),    KA(c),     KA(hdd),  KA(g->dlam),
                       KA(g->dF), KA(g->dS1), KA(g->dB), KA(g->dw), KA(g->dg)};
    const karg af[] = {KA(cn), KA(cm), KA(g->dg), KA(g->dVt), KA(g->dF), KA(g->dS1)};
    const size_t rows = row_items(s, n), elems = (size_t)n * (size_t)m;
    const mm vgv = {1, m, m, n, 1.0, g->dVt, n, g->dS1, n, 0.0, g->dVgV, m, 0, NULL};
    if ((st = trsm_rows(s, g, g->dRT, 0, g->dS1, g->dF, err)) ||
        (st = trsm_rows(s, g, g->dR, 1, g->dF, g->dF, err)) ||
        (st = enqueue(s, s->k_fitc_g, ag, 11, 1, &rows, SPC_ROUND1, NULL, err)) ||
        (st = mm_run(s, &bh, err)) ||
        (st = enqueue(s, s->k_fitc_f, af, 6, 1, &elems, SPC_ROUND1, NULL, err)) ||
        (st = mm_run(s, &vgv, err)) || (st = get(s, g->dg, g->g, (size_t)n, err)))
        return st;
    return get(s, g->dVgV, g->VgV, (size_t)m * (size_t)m, err);
}

/* Device, F = dL/dK_nm done (F Lm^-1): e = F .* R (R: K_nm's RBF part; into F for the pose GP,
 * S1 for the dynamics GP, whose F the linear part still needs) and the contraction products
 * EZ = e [Zc 1], EtA = e^T [A 1] (and F Zc, F^T A for the linear part, with B), read back. */
static int gp_contract(spcl *s, sgp *g, gpdm_err *err)
{
    const int n = g->n, m = g->m, din = g->din, a = din + 1;
    const cl_mem e = g->split ? g->dS1 : g->dF;
    const cl_long len = (cl_long)n * m;
    const karg am[] = {KA(len), KA(g->dF), KA(g->dRnm), KA(e)};
    const size_t elems = (size_t)len;
    const mm ez = {0, n, a, m, 1.0, e, n, g->dZc, m, 0.0, g->dEZ, n, 0, NULL};
    const mm eta = {1, m, a, n, 1.0, e, n, g->dA, n, 0.0, g->dEtA, m, 0, NULL};
    const mm fz = {0, n, din, m, 1.0, g->dF, n, g->dZc, m, 0.0, g->dFZ, n, 0, NULL};
    const mm fta = {1, m, din, n, 1.0, g->dF, n, g->dA, n, 0.0, g->dFtA, m, 0, NULL};
    int st;
    if ((st = trsm_rows(s, g, g->dLm, 1, g->dF, g->dF, err)) ||
        (st = enqueue(s, s->k_mul, am, 4, 1, &elems, SPC_ROUND1, NULL, err)) ||
        (st = mm_run(s, &ez, err)) || (st = mm_run(s, &eta, err)) ||
        (st = get(s, g->dEZ, g->EZ, (size_t)n * a, err)) ||
        (st = get(s, g->dEtA, g->EtA, (size_t)m * a, err)))
        return st;
    if (!g->split) return GPDM_OK;
    if ((st = mm_run(s, &fz, err)) || (st = mm_run(s, &fta, err)) ||
        (st = get(s, g->dFZ, g->FZ, (size_t)n * din, err)) ||
        (st = get(s, g->dFtA, g->FtA, (size_t)m * din, err)))
        return st;
    return get(s, g->dB, g->B, (size_t)n * g->d, err);
}

/* Device: B = Lambda^-1 T - S1 Z, c_k = t_k . B_k into res[0 .. d); with the gradient also
 * |B_k|^2 into res[d .. 2d) (DTC's trace), F and the contraction (gp_f, gp_contract). */
static int gp_solve(spcl *s, sgp *g, int grad, gpdm_err *err)
{
    const cl_int n = g->n, d = g->d;
    const karg a[] = {KA(n), KA(d), KA(g->dT), KA(n), KA(g->dlam), KA(g->dB)};
    const size_t elems = (size_t)n * (size_t)d;
    const mm sz = {0,     g->n, g->d, g->m,  -1.0, g->dS1, g->n,
                   g->dZ, g->m, 1.0,  g->dB, g->n, 0,      g->dS1p};
    int st;
    if ((st = enqueue(s, s->k_rdiv, a, 6, 1, &elems, SPC_ROUND1, NULL, err)) ||
        (st = mm_run(s, &sz, err)) || (st = coldot(s, g->n, g->d, g->dT, g->dB, g->dres, 0, err)))
        return st;
    if (grad && ((!s->fitc && (st = coldot(s, g->n, g->d, g->dB, g->dB, g->dres, g->d, err))) ||
                 (st = gp_f(s, g, err)) || (st = gp_contract(s, g, err))))
        return st;
    return get(s, g->dres, g->res, (size_t)(grad ? 2 : 1) * (size_t)g->d, err);
}

/* ---- the host's end: dL/dK_mm, the contractions' ends, the terms ------------------------ */

/* Gm = dL/dK_mm = -Lm^-T (c dd/2 (I - A'^-1) - c/2 H H^T [- Vt^T diag(g) Vt]) Lm^-1 with
 * H H^T = Z (H W)^T (docs/sparse.md 3), and g->trG = dL/ds: sum g_i (FITC), or
 * c (dd/2 (n - m + tr A'^-1) / s - 1/2 |Bw|_F^2) (DTC). */
static void gp_gm(const spcl *s, sgp *g)
{
    const int n = g->n, m = g->m, d = g->d;
    const double h = 0.5 * g->c * g->dd;
    double tra = 0;
    for (size_t k = 0; k < (size_t)m * (size_t)m; k++)
        g->Gm[k] = -h * g->Ai[k];
    for (int j = 0; j < m; j++) {
        g->Gm[IDX(j, j, m)] += h;
        tra += g->Ai[IDX(j, j, m)];
    }
    cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, m, m, d, -0.5 * g->c, g->Z, m, g->HWt, d,
                1.0, g->Gm, m);
    g->trG = 0;
    if (s->fitc) {
        for (size_t k = 0; k < (size_t)m * (size_t)m; k++)
            g->Gm[k] -= g->VgV[k];
        for (int i = 0; i < n; i++)
            g->trG += g->g[i];
    } else {
        double bw2 = 0;
        for (int k = 0; k < d; k++)
            bw2 += g->w[k] * g->w[k] * g->res[d + k];
        g->trG = g->c * (0.5 * g->dd * ((double)(n - m) + tra) / g->s - 0.5 * bw2);
    }
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasLower, CblasTrans, CblasNonUnit, m, m, -1.0, g->Lm,
                m, g->Gm, m);
    cblas_dtrsm(CblasColMajor, CblasRight, CblasLower, CblasNoTrans, CblasNonUnit, m, m, 1.0, g->Lm,
                m, g->Gm, m);
}

/* K_nm's contraction from the device's products: with rs, cs the row and column sums of e
 * (the ones columns of EZ, EtA) and a_i, z_j the inputs,
 *   dL/da_i += -beta (rs_i a_i - EZ_i) [+ a3 (F Zc)_i],  dL/dz_j += beta (EtA_j - cs_j z_j)
 *   [+ a3 (F^T A)_j]   (rows i and zrow[j] of tgt, ld ldt; [...]: the linear part, split)
 * and into sum: sum e, sum e r^2 = sum_i rs_i |a_i|^2 + sum_j cs_j |z_j|^2 - 2 sum_i a_i . EZ_i,
 * sum_i a_i . (F Zc)_i. */
static void knm_finish(const sgp *g, double beta, double a3, double *tgt, int ldt, double sum[3])
{
    const int n = g->n, m = g->m, din = g->din;
    const double *rs = g->EZ + (size_t)n * din, *cs = g->EtA + (size_t)m * din;
    for (int j = 0; j < m; j++) {
        double zz = 0;
        for (int k = 0; k < din; k++)
            zz += g->Zc[IDX(j, k, m)] * g->Zc[IDX(j, k, m)];
        sum[0] += cs[j];
        sum[1] += cs[j] * zz;
    }
    for (int k = 0; k < din; k++) {
        const double *a = g->A + IDX(0, k, n), *ez = g->EZ + IDX(0, k, n);
        double *t = tgt + IDX(0, k, ldt);
        for (int i = 0; i < n; i++) {
            sum[1] += rs[i] * a[i] * a[i] - 2.0 * a[i] * ez[i];
            t[i] += -beta * (rs[i] * a[i] - ez[i]);
            if (g->split) {
                t[i] += a3 * g->FZ[IDX(i, k, n)];
                sum[2] += a[i] * g->FZ[IDX(i, k, n)];
            }
        }
        for (int j = 0; j < m; j++) {
            double v = beta * (g->EtA[IDX(j, k, m)] - cs[j] * g->Zc[IDX(j, k, m)]);
            if (g->split) v += a3 * g->FtA[IDX(j, k, m)];
            tgt[IDX(g->zrow[j], k, ldt)] += v;
        }
    }
}

/* K_mm's contraction, pair by pair (its inputs nearly coincide where K_mm is ill-conditioned,
 * so the differences are taken directly, as the reference does): with e = Gm .* R_mm,
 * dL/dz_i and dL/dz_j get -+beta e (z_i - z_j) (+ a3 Gm_ij z_j, z_i: the linear part) in rows
 * zrow[i], zrow[j] of tgt; sum as knm_finish's. */
static void kmm_contract(const sgp *g, double beta, double a3, double *tgt, int ldt, double sum[3])
{
    const int m = g->m, din = g->din;
    const double *Z = g->Zc;
    for (int j = 0; j < m; j++)
        for (int i = 0; i < m; i++) {
            const double gk = g->Gm[IDX(i, j, m)], e = gk * g->Rmm[IDX(i, j, m)];
            double r2 = 0, dot = 0;
            for (int k = 0; k < din; k++) {
                const double zi = Z[IDX(i, k, m)], zj = Z[IDX(j, k, m)];
                r2 += (zi - zj) * (zi - zj);
                dot += zi * zj;
            }
            sum[0] += e;
            sum[1] += e * r2;
            sum[2] += gk * dot;
            for (int k = 0; k < din; k++) {
                const double zi = Z[IDX(i, k, m)], zj = Z[IDX(j, k, m)];
                const double rb = -beta * e * (zi - zj);
                tgt[IDX(g->zrow[i], k, ldt)] += rb + a3 * gk * zj;
                tgt[IDX(g->zrow[j], k, ldt)] += a3 * gk * zi - rb;
            }
        }
}

/* The pose GP's gradient: dL/dX into grad's first N q entries, dL/d ln b at lay->ib. */
static void y_grad(const spcl *s, const gpdm_obj_layout *lay, const hyp *h, double *grad)
{
    const sgp *g = &s->gp[0];
    double sum[3] = {0, 0, 0};
    knm_finish(g, h->b[1], 0.0, grad, s->N, sum);
    kmm_contract(g, h->b[1], 0.0, grad, s->N, sum);
    if (s->fitc) sum[0] += h->b[0] * g->trG; /* kd = b1 */
    const double gb[3] = {sum[0] + 1.0, -0.5 * h->b[1] * sum[1] + 1.0, -g->trG / h->b[2] + 1.0};
    for (int j = 0; j < 3; j++)
        if (lay->ib[j] >= 0) grad[lay->ib[j]] = h->act_b[j] * gb[j];
}

/* The dynamics GP's gradient: dL/dU (s->dU) split onto x_{t-1}, x_{t-2}, plus lambda
 * Sigma_X^-1 X_out onto x_t, into gX; dL/d ln a (before the activity factors) into ga. */
static void x_grad(spcl *s, double lambda, const hyp *h, double *gX, double ga[4])
{
    const sgp *g = &s->gp[1];
    const int n = g->n, q = s->q, N = s->N;
    double sum[3] = {0, 0, 0}, sg = 0, sgu = 0;
    memset(s->dU, 0, (size_t)n * 2 * (size_t)q * sizeof *s->dU);
    knm_finish(g, h->a[1], h->a[2], s->dU, n, sum);
    kmm_contract(g, h->a[1], h->a[2], s->dU, n, sum);
    for (int i = 0; s->fitc && i < n; i++) { /* kd_i = a1 + a3 |u_i|^2 */
        double uu = 0;
        for (int k = 0; k < 2 * q; k++) {
            const double u = g->A[IDX(i, k, n)];
            uu += u * u;
            s->dU[IDX(i, k, n)] += 2.0 * h->a[2] * g->g[i] * u;
        }
        sg += g->g[i];
        sgu += g->g[i] * uu;
    }
    ga[0] = sum[0] + h->a[0] * sg + 1.0;
    ga[1] = -0.5 * h->a[1] * sum[1] + 1.0;
    ga[2] = h->a[2] * (sum[2] + sgu) + 1.0;
    ga[3] = -g->trG / h->a[3] + 1.0;
    for (int p = 0; p < n; p++) {
        const int t = s->pair_t[p];
        for (int d = 0; d < q; d++) {
            gX[IDX(t - 1, d, N)] += s->dU[IDX(p, d, n)];
            gX[IDX(t - 2, d, N)] += s->dU[IDX(p, q + d, n)];
            gX[IDX(t, d, N)] += lambda * g->B[IDX(p, d, n)];
        }
    }
}

/* Every term of L into t (the two GPs' from their log-determinants and the column dots; the
 * rest as gpdm_objective.h's) and, with grad, the whole gradient. */
static void sum_terms(spcl *s, const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                      const double *theta, const hyp *h, double *grad, gpdm_obj_terms *t)
{
    const sgp *gy = &s->gp[0], *gx = &s->gp[1];
    const int q = s->q, Nd = s->Nd;
    const double lambda = p->lambda;
    memset(t, 0, sizeof *t);
    t->Nd = Nd;
    double ty = 0, tx = 0;
    for (int k = 0; k < s->D; k++)
        ty += s->wv[k] * s->wv[k] * gy->res[k];
    t->y_logdet = 0.5 * s->D * gy->ldet;
    t->y_trace = 0.5 * ty;
    if (grad) {
        memset(grad, 0, lay->n * sizeof *grad);
        y_grad(s, lay, h, grad);
    }
    double ga[4] = {1.0, 1.0, 1.0, 1.0};
    if (gx->on) {
        for (int k = 0; k < q; k++)
            tx += gx->res[k];
        t->x_logdet = lambda * 0.5 * q * gx->ldet;
        t->x_trace = lambda * 0.5 * tx;
        if (grad) x_grad(s, lambda, h, grad, ga);
    }
    if (lambda > 0.0) t->x_start = lambda * gpdm_obj_start_prior(p, theta, grad);
    for (int j = 0; grad && j < 4; j++)
        if (lay->ia[j] >= 0) grad[lay->ia[j]] = h->act_a[j] * (lambda > 0.0 ? ga[j] : 1.0);
    t->constant = (0.5 * s->N * s->D + lambda * (0.5 * Nd * q + (double)s->S * q)) * LN_2PI;
    if (p->w_mode != GPDM_OBJ_W_OFF) gpdm_obj_w_terms(p, lay, s->wv, s->wact, gy->res, 0, grad, t);
    for (int j = 0; j < 4; j++)
        t->hyp_a += log(h->a[j]);
    for (int j = 0; j < 3; j++)
        t->hyp_b += log(h->b[j]);
    t->jitter_y = gy->jitter;
    t->jitter_x = gx->on ? gx->jitter : 0.0;
    t->total = t->y_logdet + t->y_trace + t->w_logdet + t->w_prior + t->x_logdet + t->x_trace +
               t->x_start + t->hyp_a + t->hyp_b + t->constant;
}

/* ---- evaluation ------------------------------------------------------------------------- */

/* The problem (its sizes and sequences the backend's), theta given and finite; lay (OUT). */
static int eval_check(const spcl *s, const gpdm_obj_problem *p, const double *theta,
                      gpdm_obj_layout *lay, gpdm_err *err)
{
    int st = gpdm_obj_problem_check(p, err);
    if (st) return st;
    const int same = p->N == s->N && p->D == s->D && p->q == s->q && p->S == s->S &&
                     !memcmp(p->starts, s->starts, (size_t)s->S * sizeof *s->starts);
    if (!same)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sparse objective (cl): backend was not built for this problem's "
                            "sizes and sequences");
    if (theta) gpdm_obj_layout_get(p, lay);
    if (!theta || !all_finite(theta, lay->n))
        return gpdm_err_set(err, theta ? GPDM_ERR_NUMERIC : GPDM_ERR_INVALID,
                            "sparse objective (cl): %s",
                            theta ? "non-finite parameter" : "no parameter vector");
    return GPDM_OK;
}

/* The hyperparameters at theta (h, OUT; w and its mask into s), the per-evaluation
 * constants of both GPs and their host inputs. */
static void eval_setup(spcl *s, const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                       const double *theta, hyp *h)
{
    sgp *gy = &s->gp[0], *gx = &s->gp[1];
    gpdm_obj_resolve(p, lay, theta, h, s->wv, s->wact);
    gy->on = 1;
    gy->h1 = h->b[0], gy->h2 = h->b[1], gy->h3 = 0.0;
    gy->s = 1.0 / h->b[2], gy->c = 1.0, gy->dd = s->D;
    memcpy(gy->w, s->wv, (size_t)s->D * sizeof *gy->w);
    gx->on = p->lambda > 0.0 && s->Nd > 0;
    gx->h1 = h->a[0], gx->h2 = h->a[1], gx->h3 = h->a[2];
    gx->s = 1.0 / h->a[3], gx->c = p->lambda, gx->dd = s->q;
    gy->jitter = gx->jitter = 0.0;
    for (int k = 0; k < 2; k++)
        if (s->gp[k].on) gp_inputs(s, &s->gp[k], theta);
}

static const char *const gp_what[2] = {"K_mm of Y", "K_mm of X"};

/* The three device stages with their host steps between (the header's order). */
static int eval_stages(spcl *s, int grad, gpdm_err *err)
{
    int st = GPDM_OK;
    for (int k = 0; k < 2 && !st; k++)
        if (s->gp[k].on) st = gp_build(s, &s->gp[k], err);
    if (st || (st = finish(s, err))) return st;
    for (int k = 0; k < 2 && !st; k++)
        if (s->gp[k].on) st = gp_factor_kmm(s, &s->gp[k], gp_what[k], err);
    for (int k = 0; k < 2 && !st; k++)
        if (s->gp[k].on) st = gp_project(s, &s->gp[k], err);
    if (st || (st = finish(s, err))) return st;
    for (int k = 0; k < 2 && !st; k++)
        if (s->gp[k].on) st = gp_factor_a(s, &s->gp[k], grad, gp_what[k], err);
    for (int k = 0; k < 2 && !st; k++)
        if (s->gp[k].on) st = gp_solve(s, &s->gp[k], grad, err);
    if (st || (st = finish(s, err))) return st;
    for (int k = 0; k < 2 && grad; k++)
        if (s->gp[k].on) gp_gm(s, &s->gp[k]);
    return GPDM_OK;
}

static int spcl_eval(gpdm_obj_backend *b, const double *theta, double *f, double *grad,
                     gpdm_err *err)
{
    spcl *s = b->state;
    gpdm_obj_layout lay;
    hyp h;
    int st = eval_check(s, b->p, theta, &lay, err);
    if (st) return st;
    eval_setup(s, b->p, &lay, theta, &h);
    b->jitter_y = b->jitter_x = 0.0;
    if ((st = eval_stages(s, grad != NULL, err))) {
        clFinish(s->ctx.queue); /* nothing may still read or write host memory */
        return st;
    }
    gpdm_obj_terms t;
    sum_terms(s, b->p, &lay, theta, &h, grad, &t);
    b->jitter_y = t.jitter_y;
    b->jitter_x = t.jitter_x;
    if (!isfinite(t.total))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sparse objective (cl): L is not finite");
    if (grad && !all_finite(grad, lay.n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sparse objective (cl): gradient is not finite");
    if (f) *f = t.total;
    return GPDM_OK;
}

/* ---- set-up and teardown ---------------------------------------------------------------- */

/* One buffer of a GP: a device buffer, its host mirror, or both, of count doubles (0: none). */
typedef struct bufspec {
    cl_mem *dev;
    double **host;
    size_t count;
} bufspec;
#define SPC_MAX_BUFS 40

/* g's buffers (sizes set; n > 0) into t; returns how many. FITC's and DTC's own, and the
 * dynamics GP's (split) RBF parts and linear-part products, only where used. */
static int gp_bufspecs(sgp *g, int fitc, int packed, bufspec *t)
{
    const size_t n = (size_t)g->n, m = (size_t)g->m, d = (size_t)g->d, din = (size_t)g->din;
    const size_t a = din + 1, nm = n * m, m2 = m * m, sp = (size_t)g->split;
    const size_t fi = (size_t)fitc;
    const bufspec all[] = {{&g->dA, &g->A, n * a},
                           {&g->dZc, &g->Zc, m * a},
                           {&g->dT, &g->T, n * d},
                           {&g->dkd, &g->kd, fi * n},
                           {&g->dw, &g->w, d},
                           {&g->dKnm, NULL, nm},
                           {&g->dRnm, NULL, sp * nm},
                           {&g->dKmm, &g->Kmm, m2},
                           {&g->dRmm, &g->Rmm, sp * m2},
                           {&g->dLm, &g->Lm, m2},
                           {&g->dLmT, &g->LmT, m2},
                           {&g->dVt, NULL, nm},
                           {&g->dS1, NULL, nm},
                           {&g->dS1p, NULL, (size_t)packed * (n + 7) / 8 * 8 * m},
                           {&g->dF, NULL, nm},
                           {&g->dlam, &g->lam, n},
                           {&g->dAp, &g->Ap, m2},
                           {&g->dAi, &g->Ai, m2},
                           {&g->dR, NULL, fi * m2},
                           {&g->dRT, &g->ApT, fi * m2},
                           {&g->dZ, &g->Z, m * d},
                           {&g->dHWt, &g->HWt, d * m},
                           {&g->dB, &g->B, n * d},
                           {&g->dg, &g->g, fi * n},
                           {&g->dEZ, &g->EZ, n * a},
                           {&g->dEtA, &g->EtA, m * a},
                           {&g->dFZ, &g->FZ, sp * n * din},
                           {&g->dFtA, &g->FtA, sp * m * din},
                           {&g->dVgV, &g->VgV, fi * m2},
                           {&g->dres, &g->res, 2 * d},
                           {NULL, &g->Gm, m2}};
    const int nb = (int)(sizeof all / sizeof all[0]);
    memcpy(t, all, sizeof all);
    return nb;
}

/* Creates the device buffer of t (count doubles), counted into s->nbuf, s->bytes. */
static int mkbuf(spcl *s, const bufspec *t, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int rc;
    GPDM_CL_TRY_PAR(*t->dev = clCreateBuffer(s->ctx.context, CL_MEM_READ_WRITE,
                                             t->count * sizeof(double), NULL, &rc),
                    rc);
    s->nbuf++;
    s->bytes += t->count * sizeof(double);
fail:
    return status;
}

/* Every GP's device buffers; the host mirrors carved from one block (s->hmem, zeroed) after
 * the shared arrays w, w's mask, dL/dU and the scratch. The pose GP's kernel has no separate
 * RBF part: its R_nm, R_mm are K_nm, K_mm. */
static int create_buffers(spcl *s, gpdm_err *err)
{
    bufspec t[2][SPC_MAX_BUFS];
    int nt[2] = {0, 0}, st;
    size_t nh = 2 * (size_t)s->D + 2 * (size_t)s->q * (size_t)s->Nd + (size_t)s->M, big = 0;
    for (int k = 0; k < 2; k++) {
        nt[k] = s->gp[k].n ? gp_bufspecs(&s->gp[k], s->fitc, s->form == SPC_FORM_CPU, t[k]) : 0;
        for (int i = 0; i < nt[k]; i++) {
            nh += t[k][i].host ? t[k][i].count : 0;
            if (t[k][i].dev && t[k][i].count > big) big = t[k][i].count;
        }
    }
    if (s->ctx.info.max_alloc && big * sizeof(double) > s->ctx.info.max_alloc)
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                            "sparse objective (cl): a buffer of %.1f MiB is more than the "
                            "device's largest allocation (%.1f MiB)",
                            (double)(big * sizeof(double)) / 1048576.0,
                            (double)s->ctx.info.max_alloc / 1048576.0);
    for (int k = 0; k < 2; k++)
        for (int i = 0; i < nt[k]; i++)
            if (t[k][i].dev && t[k][i].count && (st = mkbuf(s, &t[k][i], err))) return st;
    if (!(s->hmem = calloc(nh, sizeof *s->hmem)))
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "sparse objective (cl): out of memory (N=%d)",
                            s->N);
    double *h = s->hmem;
    s->wv = h, h += s->D;
    s->wact = h, h += s->D;
    s->dU = h, h += 2 * (size_t)s->q * (size_t)s->Nd;
    s->scr = h, h += s->M;
    for (int k = 0; k < 2; k++)
        for (int i = 0; i < nt[k]; i++)
            if (t[k][i].host && t[k][i].count) {
                *t[k][i].host = h;
                h += t[k][i].count;
            }
    sgp *gy = &s->gp[0];
    gy->dRnm = gy->dKnm, gy->dRmm = gy->dKmm, gy->Rmm = gy->Kmm;
    return GPDM_OK;
}

static void spcl_free(gpdm_obj_backend *b)
{
    spcl *s = b->state;
    if (!s) return;
    for (int k = 0; k < 2; k++) {
        bufspec t[SPC_MAX_BUFS];
        sgp *g = &s->gp[k];
        if (!g->split) g->dRnm = g->dRmm = NULL; /* aliases of K_nm, K_mm */
        const int nt = g->n ? gp_bufspecs(g, s->fitc, s->form == SPC_FORM_CPU, t) : 0;
        for (int i = 0; i < nt; i++)
            if (t[i].dev && *t[i].dev) {
                clReleaseMemObject(*t[i].dev);
                *t[i].dev = NULL;
            }
    }
    gpdm_cl_ctx_free(&s->ctx); /* kernels and programs belong to the ctx */
    free(s->hmem);
    free(s->ints);
    free(s);
    b->state = NULL;
}

/* The kernels with a required work-group size (the column dots; the work-group form's GEMM):
 * GPDM_ERR_UNSUPPORTED where the device allows less. */
static int check_wg(spcl *s, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_kernel k[2] = {s->k_coldot, s->k_bg};
    const size_t need[2] = {SPC_RED_WG, SPC_GEMM_TS * SPC_GEMM_TS / SPC_GEMM_WPT};
    for (int i = 0; i < (s->form == SPC_FORM_WG ? 2 : 1); i++) {
        size_t kwg = 0;
        GPDM_CL_TRY(clGetKernelWorkGroupInfo(k[i], s->ctx.info.id, CL_KERNEL_WORK_GROUP_SIZE,
                                             sizeof kwg, &kwg, NULL));
        if (kwg < need[i] || s->ctx.info.max_wg_size < need[i])
            return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                                "sparse objective (cl): '%s' runs work-groups of %zu, a kernel "
                                "needs %zu",
                                s->ctx.info.name, kwg, need[i]);
    }
fail:
    return status;
}

/* The kernels of the form (programs built once per ctx). */
static int get_kernels(spcl *s, gpdm_err *err)
{
    gpdm_cl_ctx *c = &s->ctx;
    const char *sp = "sparse.cl", *sd = s->sdefines, *gd = s->gdefines;
    struct {
        const char *file, *defines, *name;
        cl_kernel *k;
    } const ks[] = {
        {sp, sd, "gpdm_sparse_kern", &s->k_kern},
        {sp, sd, "gpdm_sparse_trsm_rows", &s->k_trsm},
        {sp, sd, "gpdm_sparse_lambda", &s->k_lambda},
        {sp, sd, "gpdm_sparse_rdiv", &s->k_rdiv},
        {sp, sd, "gpdm_sparse_fitc_g", &s->k_fitc_g},
        {sp, sd, "gpdm_sparse_fitc_f", &s->k_fitc_f},
        {sp, sd, "gpdm_sparse_mul", &s->k_mul},
        {"objective.cl", "RED_WG=64", "gpdm_obj_coldot", &s->k_coldot},
        {"gemm.cl", gd, s->form == SPC_FORM_CPU ? "gpdm_gemm_v8" : "gpdm_gemm_batched",
         s->form == SPC_FORM_CPU ? &s->k_v8 : &s->k_bg},
        {"gemm.cl", gd, "gpdm_gemm_v8tn", &s->k_tn},
        {"gemm.cl", gd, "gpdm_gemm_p8", &s->k_p8},
    };
    const int nk = (int)(sizeof ks / sizeof ks[0]) - (s->form == SPC_FORM_CPU ? 0 : 2);
    int st;
    for (int i = 0; i < nk; i++)
        if ((st = gpdm_cl_kernel_get(c, ks[i].file, ks[i].defines, ks[i].name, ks[i].k, err)))
            return st;
    return check_wg(s, err);
}

/* Context and queue on the device opts names; the form from its type or GPDM_CL_OBJ_FORM. */
static int open_device(gpdm_obj_backend *b, spcl *s, const gpdm_backend_opts *opts, gpdm_err *err)
{
    int st = gpdm_cl_ctx_init(&s->ctx, opts ? opts->device : NULL, err);
    if (st) return st;
    b->cpu_device = (s->ctx.info.type & CL_DEVICE_TYPE_CPU) != 0;
    s->form = b->cpu_device ? SPC_FORM_CPU : SPC_FORM_WG;
    const char *fm = getenv("GPDM_CL_OBJ_FORM");
    if (fm && *fm) {
        if (strcmp(fm, "cpu") && strcmp(fm, "wg"))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "GPDM_CL_OBJ_FORM='%s': want 'cpu' or 'wg'",
                                fm);
        s->form = fm[0] == 'c' ? SPC_FORM_CPU : SPC_FORM_WG;
    }
    snprintf(s->sdefines, sizeof s->sdefines, "SP_W=%d SP_JB=4", s->form == SPC_FORM_CPU ? 8 : 1);
    snprintf(s->gdefines, sizeof s->gdefines,
             "GEMM_TS=%d GEMM_WPT=%d GEMM_V8_NB=%d GEMM_TN_R=%d GEMM_TN_C=%d GEMM_TN_W=8 "
             "GEMM_P8_NB=%d",
             SPC_GEMM_TS, SPC_GEMM_WPT, SPC_V8_NB, SPC_TN_R, SPC_TN_C, SPC_P8_NB);
    return GPDM_OK;
}

/* Sizes, sequences, index sets and pair table of problem p into s and its two GPs. */
static int set_sizes(spcl *s, const gpdm_obj_problem *p, int M, gpdm_sparse_place pl,
                     gpdm_err *err)
{
    s->N = p->N, s->D = p->D, s->q = p->q, s->S = p->S, s->Nd = p->N - 2 * p->S;
    const int my = M < s->N ? M : s->N, mx = M < s->Nd ? M : s->Nd;
    s->M = my > mx ? my : mx;
    if (!(s->ints = malloc(((size_t)s->S + (size_t)my + (size_t)mx + (size_t)s->Nd) * sizeof(int))))
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "sparse objective (cl): out of memory");
    int *starts = s->ints, *iy = starts + s->S, *jx = iy + my, *pt = jx + mx;
    memcpy(starts, p->starts, (size_t)s->S * sizeof *starts);
    if (gpdm_sparse_place_sets(p, M, pl, iy, mx > 0 ? jx : NULL))
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "sparse objective (cl): out of memory");
    int np = 0;
    for (int q = 0; q < s->S; q++) {
        const int end = q + 1 < s->S ? starts[q + 1] : s->N;
        for (int t = starts[q] + 2; t < end; t++)
            pt[np++] = t;
    }
    s->starts = starts, s->pair_t = pt;
    s->gp[0] = (sgp){.n = s->N, .m = my, .d = s->D, .din = s->q, .zrow = iy};
    if (s->Nd > 0)
        s->gp[1] = (sgp){.n = s->Nd, .m = mx, .d = s->q, .din = 2 * s->q, .split = 1, .zrow = jx};
    return GPDM_OK;
}

/* Y packed to ld N into the pose GP's T (and up, blocking); the dynamics GP's weights (ones). */
static int upload_constants(spcl *s, const gpdm_obj_problem *p, gpdm_err *err)
{
    int status = GPDM_OK;
    sgp *gy = &s->gp[0], *gx = &s->gp[1];
    const size_t N = (size_t)s->N;
    for (int k = 0; k < s->D; k++)
        memcpy(gy->T + k * N, p->Y + (size_t)k * (size_t)p->ldy, N * sizeof *gy->T);
    if ((status = put(s, gy->dT, gy->T, N * (size_t)s->D, err))) return status;
    if (gx->n) {
        for (int k = 0; k < s->q; k++)
            gx->w[k] = 1.0;
        if ((status = put(s, gx->dw, gx->w, (size_t)s->q, err))) return status;
    }
    GPDM_CL_TRY(clFinish(s->ctx.queue));
fail:
    return status;
}

static const gpdm_obj_backend_i dtc_iface = {"sparse-cl", spcl_eval, spcl_free};
static const gpdm_obj_backend_i fitc_iface = {"sparse-fitc-cl", spcl_eval, spcl_free};

int gpdm_obj_backend_sparse_cl_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, int fitc,
                                      gpdm_err *err)
{
    gpdm_sparse_opts so;
    gpdm_sparse_opts_init(&so, opts ? opts->inducing : 0);
    so.kind = fitc ? GPDM_SPARSE_FITC : GPDM_SPARSE_DTC;
    if (opts) so.place = (gpdm_sparse_place)opts->inducing_place;
    int st = gpdm_sparse_opts_check(&so, err); /* M >= 1: opts.inducing is required */
    if (st) return st;
    const int M = so.M;
    spcl *s = calloc(1, sizeof *s);
    if (!s) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for the sparse cl backend");
    b->iface = fitc ? &fitc_iface : &dtc_iface;
    b->state = s; /* from here on a failure is released by gpdm_obj_backend_free -> spcl_free */
    s->fitc = fitc;
    s->jitter_rel = so.jitter_rel < 0 ? GPDM_SPARSE_JITTER_REL : so.jitter_rel;
    if ((st = set_sizes(s, b->p, M, so.place, err)) || (st = open_device(b, s, opts, err)) ||
        (st = get_kernels(s, err)) || (st = create_buffers(s, err)) ||
        (st = upload_constants(s, b->p, err)))
        return st;
    snprintf(b->describe, sizeof b->describe,
             "sparse %s (M = %d: %d of %d frames, %d of %d pairs) on OpenCL %.48s (%.32s), fp64; "
             "%s form; %d buffers, %.1f MiB; m x m by host LAPACKE",
             fitc ? "FITC" : "DTC", M, s->gp[0].m, s->N, s->gp[1].m, s->Nd, s->ctx.info.name,
             s->ctx.platform_name, s->form == SPC_FORM_CPU ? "cpu" : "wg", s->nbuf,
             (double)s->bytes / 1048576.0);
    if (opts && opts->verbose) fprintf(stderr, "gpdm: objective backend: %s\n", b->describe);
    return GPDM_OK;
}
