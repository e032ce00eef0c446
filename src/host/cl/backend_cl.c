/* backend_cl: the OpenCL objective backend ("cl", backend.h). Same L and gradient as the
 * reference (gpdm_objective.h: theta layout, clamping, jitter policy, W modes, lambda = 0),
 * with the O(N^2) and O(N^2 D) work on the device and the Cholesky on the host:
 *
 *   device  K_Y (kern_rbf.cl) and K_X (kern_linrbf.cl: gather u_t = [x_{t-1}; x_{t-2}],
 *           linear + RBF build), read back
 *   host    LAPACKE dpotrf with the reference's jitter escalation (gpdm_linalg_chol),
 *           ln|K| from the factor, K^-1 (gpdm_linalg_chol_inverse_lower, the upper
 *           triangle filled), uploaded
 *   device  B_Y = K_Y^-1 Y and B_X = K_X^-1 X_out (gemm.cl), diag(Y^T B_Y) and
 *           sum(X_out .* B_X) (column reductions); with the gradient also
 *           G_Y = D/2 K_Y^-1 - 1/2 B_Y W^2 B_Y^T, G_X = lambda (q/2 K_X^-1 - 1/2 B_X B_X^T)
 *           (gemm.cl), the contractions of G with the kernel derivatives (dL/dX from K_Y,
 *           dL/dU from K_X, per-row partial sums for the hyperparameters), two-stage
 *           deterministic reductions (no atomics), the final dL/dX with the split of dL/dU
 *           onto x_{t-1}, x_{t-2}, the direct lambda K_X^-1 X_out term and the start priors
 *   host    the scalar terms (log-dets, traces, priors, W terms, constants) and the
 *           hyperparameter and W gradient entries, in the reference's order.
 *
 * Set-up once (create): context + in-order queue on the selected device, four programs
 * (kern_rbf.cl, gemm.cl, objective.cl, kern_linrbf.cl; built once, kernels cached), every
 * device buffer sized from (N, D, q, S), Y uploaded once (packed to ld N), the pair tables.
 * Per evaluation: no buffer, program or kernel is created; arguments are set and commands
 * enqueued; the host blocks three times: for K_Y, for K_X (waited on by event, so the host
 * factors K_Y while the device builds K_X, and factors K_X while the device runs the Y-side
 * products), and for the final results (one read of dL/dX and the reduced scalars).
 * On a CPU device (PoCL) that overlap is switched off - host LAPACKE threads and the
 * device's threads would fight over the same cores (measured: the K_X factorisation took
 * 4x longer overlapped) - so the host waits for the device to be idle before each
 * factorisation. Env GPDM_CL_OVERLAP=0 / 1 forces either way.
 *
 * FORMS. The above is the work-group form ("wg": kernels written for a GPU's work-groups,
 * local-memory GEMM tiles). A CPU device (PoCL) gets the CPU form ("cpu", objective_cpu.cl;
 * env GPDM_CL_OBJ_FORM=wg|cpu forces either on any device), the same L and gradient by the
 * same formulas in another order of work:
 *   device  K_Y and K_X built by REAL8 row blocks, both read back, one wait
 *   host    both factorisations and inverses at once, K_X's on a second thread (the device
 *           is idle meanwhile, so the two cores are the host's), K^-1 up
 *   device  S = W Y^T K_Y^-1 (D x N; gemm.cl's gpdm_gemm_v8tn, vectors over k) with Y W
 *           made on the host; w_k^2 diag(Y^T K_Y^-1 Y)_k as sum_i (Y W)_ik S_ki; G_Y =
 *           D/2 K_Y^-1 - 1/2 S^T S in place over K_Y^-1 (S^T packed, gemm_p8); B_X =
 *           K_X^-1 X_out (v8tn); the contractions by
 *           row blocks, G_X formed inside the X-side one (no N_d x N_d product or buffer);
 *           reductions one work-item per column; the same dL/dX assembly
 *   host    the same scalar terms.
 * Every buffer carries 8 doubles of zeroed slack (the row blocks' last lanes read past the
 * end; never stored).
 *
 * Borrowing: Y is read at create only (the problem must not change Y, N, D, q or the
 * sequences afterwards); lambda, W mode, masks, a, b, w, kappa^2 may change between
 * evaluations, as for the reference workspace. */
#include "cl/backend_cl.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "model/backend_impl.h"
#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_linalg.h"

/* Work-group sizes; passed to the programs as -D defines (the kernels' defaults match). */
#define CLB_GEMM_TS 16
#define CLB_GEMM_WPT 4
#define CLB_ROW_WG 64
#define CLB_RED_WG 64
/* The CPU form: columns per work-item of the K builds (objective_cpu.cl OBJ_NB; its OBJ_Q is
 * the problem's q), gpdm_gemm_v8tn's block and vector width. */
#define CLB_OBJ_NB 4
#define CLB_TN_R 4
#define CLB_TN_C 4
#define CLB_TN_W 8
#define CLB_P8_NB 6
enum { CLB_FORM_WG = 0, CLB_FORM_CPU = 1 };
static const char *const form_name[2] = {"wg", "cpu"};
#define CLB_BUILD_WG0 16
#define CLB_BUILD_WG1 8
/* The GEMM tile can be tuned without a rebuild: env GPDM_CL_GEMM="TS:WPT" (TS in 8..64, a
 * power of two; WPT divides TS), e.g. GPDM_CL_GEMM=32:8. */

static const double LN_2PI = 1.8378770664093454835606594728112;

/* ---- profiling stages -------------------------------------------------------------------- */
enum {
    ST_UPLOAD, ST_BUILD_KY, ST_BUILD_KX, ST_READ_K, ST_HOST_Y, ST_HOST_X, ST_UPLOAD_KINV,
    ST_GEMM_BY, ST_GEMM_GY, ST_CONTRACT_Y, ST_GEMM_BX, ST_GEMM_GX, ST_CONTRACT_X, ST_REDUCE,
    ST_ASSEMBLE, ST_READ_RES, ST_WALL, ST_N
};
static const char *const stage_name[ST_N] = {
    "upload X, w",         "build K_Y",          "build K_X (gather+build)", "read K_Y, K_X",
    "host chol+inv K_Y",   "host chol+inv K_X",  "upload K^-1",              "gemm K_Y^-1 Y",
    "gemm G_Y",            "contract G_Y",       "gemm K_X^-1 X_out",        "gemm G_X",
    "contract G_X",        "reductions",         "assemble dL/dX",           "read results",
    "whole evaluation"};
static const int stage_dev[ST_N] = {1, 1, 1, 1, 0, 0, 1, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0};
#define MAX_EV 40

typedef struct clb {
    gpdm_cl_ctx ctx;
    int N, D, q, S, Nd;
    int gemm_ts, gemm_wpt;
    int serialize; /* CPU device: no host/device overlap (they would share the cores) */
    int form;      /* CLB_FORM_WG or CLB_FORM_CPU (see FORMS above) */
    char defines[192], cdefines[224]; /* cdefines: objective_cpu.cl's (defines + OBJ_Q) */
    cl_kernel k_rbf, k_gemm, k_cy, k_coldot, k_asm, k_gather, k_xbuild, k_cx;
    cl_kernel k_rbf8, k_xbuild8, k_cy8, k_cx8, k_sdot, k_tn, k_p8, k_pack; /* the CPU form's */
    size_t l_build[2], l_row_rbf, l_rows; /* local sizes (build 2-D, 1-D row kernels) */
    /* device buffers */
    cl_mem dX, dY, dKy, dKyi, dBy, dGy, dw2, dgXy, dPy;
    cl_mem dpt, dpof, drole;
    cl_mem dU, dXo, dKx, dRx, dKxi, dGx, dBx, ddU, dPx;
    cl_mem dres;
    cl_mem dYw, dSp; /* CPU form: Y W (N x D), uploaded per evaluation; S^T packed */
    int nbuf;
    size_t bytes;
    /* host buffers (one block) */
    double *hmem, *hKy, *hKx, *hscr, *hscr2, *hres, *hw2, *hwv, *hwact;
    double *hY, *hYw; /* CPU form: Y packed to ld N (copied at create), Y W */
    int cy_weighted;  /* results at r_cy hold w_k^2 (Y^T K_Y^-1 Y)_kk (CPU form), not the bare diagonal */
    size_t r_cy, r_trx, r_sy, r_sx, r_n; /* offsets into the results vector (after dL/dX) */
    /* profiling */
    int prof;
    double ms[ST_N];
    long cnt[ST_N], evals;
    cl_event ev[MAX_EV];
    int evst[MAX_EV], nev;
} clb;

static double now_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return 1e3 * (double)ts.tv_sec + 1e-6 * (double)ts.tv_nsec;
}

/* Event slot for a command of `stage` when profiling, else NULL. */
static cl_event *evp(clb *s, int stage)
{
    return gpdm_cl_event_slot(s->prof, s->ev, s->evst, &s->nev, MAX_EV, stage);
}

static void release_events(clb *s) { gpdm_cl_events_release(s->ev, &s->nev); }

static void collect_events(clb *s) { gpdm_cl_events_collect(s->ev, s->evst, &s->nev, s->ms, s->cnt); }

/* ---- hyperparameters, exactly as the reference resolves them (gpdm_obj_resolve) --------- */
typedef gpdm_obj_hyp hyp;

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static size_t round_up(size_t v, size_t m) { return (v + m - 1) / m * m; }

/* Re-records the linalg message as "objective (cl): WHAT: message". */
static int prefix_err(gpdm_err *err, int st, const char *what)
{
    return gpdm_err_prefix(err, st, "objective (cl): %s", what);
}

/* ---- enqueue helpers --------------------------------------------------------------------- */
#define ARG(k, i, v) GPDM_CL_TRY(clSetKernelArg((k), (i), sizeof(v), &(v)))

/* C = alpha A diag(s) op(B) + beta Cin; A is M x K, see gemm.cl. s == NULL: no scaling. */
static int gemm(clb *s, int stage, int M, int N, int K, double alpha, cl_mem A, int lda,
                cl_mem B, int ldb, int transb, cl_mem sv, double beta, cl_mem Cin, int ldci,
                cl_mem C, int ldc, gpdm_err *err)
{
    int status = GPDM_OK;
    if (M == 0 || N == 0) return GPDM_OK;
    cl_kernel k = s->k_gemm;
    const cl_int cM = M, cN = N, cK = K, clda = lda, cldb = ldb, ctb = transb, cus = sv != NULL,
                 cldci = ldci, cldc = ldc;
    const cl_double ca = alpha, cb = beta;
    cl_mem svv = sv ? sv : A, cin = Cin ? Cin : C;
    ARG(k, 0, cM);
    ARG(k, 1, cN);
    ARG(k, 2, cK);
    ARG(k, 3, ca);
    ARG(k, 4, A);
    ARG(k, 5, clda);
    ARG(k, 6, B);
    ARG(k, 7, cldb);
    ARG(k, 8, ctb);
    ARG(k, 9, svv);
    ARG(k, 10, cus);
    ARG(k, 11, cb);
    ARG(k, 12, cin);
    ARG(k, 13, cldci);
    ARG(k, 14, C);
    ARG(k, 15, cldc);
    const size_t ts = (size_t)s->gemm_ts, wpt = (size_t)s->gemm_wpt;
    const size_t local[2] = {ts, ts / wpt};
    const size_t global[2] = {round_up((size_t)M, ts), round_up((size_t)N, ts) / wpt};
    GPDM_CL_TRY(clEnqueueNDRangeKernel(s->ctx.queue, k, 2, NULL, global, local, 0, NULL,
                                       evp(s, stage)));
fail:
    return status;
}

/* out[off + c] = sum_i A[i,c] (* B[i,c]) for c < ncols, i < n. */
static int coldot(clb *s, int n, int ncols, cl_mem A, int lda, cl_mem B, int ldb, cl_mem out,
                  size_t off, gpdm_err *err)
{
    int status = GPDM_OK;
    if (ncols == 0) return GPDM_OK;
    cl_kernel k = s->k_coldot;
    const cl_int cn = n, clda = lda, cldb = ldb, cub = B != NULL, coff = (cl_int)off;
    cl_mem bb = B ? B : A;
    ARG(k, 0, cn);
    ARG(k, 1, A);
    ARG(k, 2, clda);
    ARG(k, 3, bb);
    ARG(k, 4, cldb);
    ARG(k, 5, cub);
    ARG(k, 6, out);
    ARG(k, 7, coff);
    const size_t local = CLB_RED_WG, global = (size_t)ncols * CLB_RED_WG;
    GPDM_CL_TRY(clEnqueueNDRangeKernel(s->ctx.queue, k, 1, NULL, &global, &local, 0, NULL,
                                       evp(s, ST_REDUCE)));
fail:
    return status;
}

static int launch1(clb *s, cl_kernel k, size_t n, size_t local, int stage, gpdm_err *err)
{
    int status = GPDM_OK;
    if (n == 0) return GPDM_OK;
    const size_t global = round_up(n, local);
    GPDM_CL_TRY(clEnqueueNDRangeKernel(s->ctx.queue, k, 1, NULL, &global, &local, 0, NULL,
                                       evp(s, stage)));
fail:
    return status;
}

static int launch2(clb *s, cl_kernel k, size_t n, size_t m, int stage, gpdm_err *err)
{
    int status = GPDM_OK;
    if (n == 0 || m == 0) return GPDM_OK;
    const size_t global[2] = {round_up(n, s->l_build[0]), round_up(m, s->l_build[1])};
    GPDM_CL_TRY(clEnqueueNDRangeKernel(s->ctx.queue, k, 2, NULL, global, s->l_build, 0, NULL,
                                       evp(s, stage)));
fail:
    return status;
}

static int write_buf(clb *s, cl_mem m, size_t bytes, const void *src, int stage, gpdm_err *err)
{
    int status = GPDM_OK;
    if (bytes == 0) return GPDM_OK;
    GPDM_CL_TRY(clEnqueueWriteBuffer(s->ctx.queue, m, CL_FALSE, 0, bytes, src, 0, NULL,
                                     evp(s, stage)));
fail:
    return status;
}

/* ---- evaluation -------------------------------------------------------------------------- */
/* The checks before an evaluation: the problem, its sizes against the backend's, theta given
 * and finite. lay: theta's layout (OUT). */
static int eval_check(const clb *s, const gpdm_obj_problem *p, const double *theta,
                      gpdm_obj_layout *lay, gpdm_err *err)
{
    int status = gpdm_obj_problem_check(p, err);
    if (status) return status;
    if (p->N != s->N || p->D != s->D || p->q != s->q || p->S != s->S)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "objective (cl): backend was not built for this problem's sizes");
    if (!theta)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective (cl): no parameter vector");
    gpdm_obj_layout_get(p, lay);
    if (!all_finite(theta, lay->n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "objective (cl): non-finite parameter");
    return GPDM_OK;
}

/* K_Y = RBF(X, X) + I / b3 (kern_rbf.cl) from dX into dKy. */
static int enqueue_build_ky(clb *s, const hyp *h, gpdm_err *err)
{
    int status = GPDM_OK;
    const int N = s->N, q = s->q;
    const size_t szN = (size_t)N;
    cl_kernel k = s->k_rbf;
    const cl_int cn = N, cq = q, cld = N;
    const cl_double b1 = h->b[0], b2 = h->b[1], noise = 1.0 / h->b[2];
    ARG(k, 0, cn);
    ARG(k, 1, cn);
    ARG(k, 2, cq);
    ARG(k, 3, s->dX);
    ARG(k, 4, cld);
    ARG(k, 5, s->dX);
    ARG(k, 6, cld);
    ARG(k, 7, b1);
    ARG(k, 8, b2);
    ARG(k, 9, noise);
    ARG(k, 10, s->dKy);
    ARG(k, 11, cld);
    status = launch2(s, k, szN, szN, ST_BUILD_KY, err);
fail:
    return status;
}

/* U = [x_{t-1}; x_{t-2}] and X_out gathered from dX by the pair table (dU, dXo), then
 * K_X = linear + RBF(U, U) + I / a4 into dKx and its RBF part into dRx (kern_linrbf.cl). */
static int enqueue_build_kx(clb *s, const hyp *h, gpdm_err *err)
{
    int status = GPDM_OK;
    const int N = s->N, Nd = s->Nd, q = s->q, q2 = 2 * q;
    const size_t szNd = (size_t)Nd, szq = (size_t)q;
    cl_kernel k = s->k_gather;
    const cl_int cn = N, cnd = Nd, cq = q, cq2 = q2;
    ARG(k, 0, cn);
    ARG(k, 1, cnd);
    ARG(k, 2, cq);
    ARG(k, 3, s->dX);
    ARG(k, 4, s->dpt);
    ARG(k, 5, s->dU);
    ARG(k, 6, s->dXo);
    if ((status = launch1(s, k, szNd * szq, s->l_rows, ST_BUILD_KX, err))) goto fail;
    k = s->k_xbuild;
    const cl_double a1 = h->a[0], a2 = h->a[1], a3 = h->a[2], noise = 1.0 / h->a[3];
    ARG(k, 0, cnd);
    ARG(k, 1, cq2);
    ARG(k, 2, s->dU);
    ARG(k, 3, a1);
    ARG(k, 4, a2);
    ARG(k, 5, a3);
    ARG(k, 6, noise);
    ARG(k, 7, s->dKx);
    ARG(k, 8, s->dRx);
    status = launch2(s, k, szNd, szNd, ST_BUILD_KX, err);
fail:
    return status;
}

/* Stage 1: X (theta's first N q values) up, K_Y and (xk) K_X built, their reads into hKy,
 * hKx enqueued with events, the queue flushed. *ev_ky_out, *ev_kx_out: the reads' events,
 * NULL where not enqueued; set on failure too, for the caller to release. */
static int enqueue_builds(clb *s, const double *theta, const hyp *h, int xk, cl_event *ev_ky_out,
                          cl_event *ev_kx_out, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue Q = s->ctx.queue;
    cl_event ev_ky = NULL, ev_kx = NULL;
    const size_t szN = (size_t)s->N, szNd = (size_t)s->Nd, szq = (size_t)s->q;
    const size_t dsz = sizeof(double);
    status = write_buf(s, s->dX, szN * szq * dsz, theta, ST_UPLOAD, err);
    if (status) goto fail;
    if ((status = enqueue_build_ky(s, h, err))) goto fail;
    GPDM_CL_TRY(clEnqueueReadBuffer(Q, s->dKy, CL_FALSE, 0, szN * szN * dsz, s->hKy, 0, NULL,
                                    &ev_ky));
    if (xk) {
        if ((status = enqueue_build_kx(s, h, err))) goto fail;
        GPDM_CL_TRY(clEnqueueReadBuffer(Q, s->dKx, CL_FALSE, 0, szNd * szNd * dsz, s->hKx, 0,
                                        NULL, &ev_kx));
    }
    GPDM_CL_TRY(clFlush(Q));
fail:
    *ev_ky_out = ev_ky;
    *ev_kx_out = ev_kx;
    return status;
}

/* K^-1 in place of its factor (n x n, ld n), both triangles (the device reads it whole): the
 * blocked inverse of the lower triangle and a copy into the upper, not dpotri (whose dtrtri
 * is unblocked in OpenBLAS below a few hundred rows). */
static int host_inverse(int n, double *K, gpdm_err *err)
{
    int status = gpdm_linalg_chol_inverse_lower(n, K, n, K, n, err);
    if (!status) gpdm_linalg_sym_fill_upper(n, K, n);
    return status;
}

/* Host: K (n x n, ld n, read back) factored with the reference's jitter escalation (jitter:
 * OUT), ldet = ln|K| (OUT) from the factor, then K^-1 in place; timed into `stage`.
 * what ("K_Y", "K_X") prefixes a factorisation failure. */
static int host_factor_inverse(clb *s, int n, double *K, const char *what, int stage,
                               double *jitter, double *ldet, gpdm_err *err)
{
    const double t0 = now_ms();
    int status = gpdm_linalg_chol(n, K, n, GPDM_LINALG_JITTER_MAX_REL, s->hscr, jitter, err);
    if (status) return prefix_err(err, status, what);
    *ldet = gpdm_linalg_chol_logdet(n, K, n);
    if ((status = host_inverse(n, K, err))) return status;
    if (s->prof) {
        s->ms[stage] += now_ms() - t0;
        s->cnt[stage]++;
    }
    return GPDM_OK;
}

/* G_Y contracted with K_Y's derivatives (objective.cl): dL/dX from K_Y into dgXy, per-row
 * partial sums for b1, b2, b3 into dPy. */
static int enqueue_contract_y(clb *s, const hyp *h, gpdm_err *err)
{
    int status = GPDM_OK;
    const int N = s->N, q = s->q;
    cl_kernel k = s->k_cy;
    const cl_int cn = N, cq = q;
    const cl_double b1 = h->b[0], b2 = h->b[1];
    ARG(k, 0, cn);
    ARG(k, 1, cq);
    ARG(k, 2, s->dX);
    ARG(k, 3, s->dKy);
    ARG(k, 4, s->dGy);
    ARG(k, 5, b1);
    ARG(k, 6, b2);
    ARG(k, 7, s->dgXy);
    ARG(k, 8, s->dPy);
    status = launch1(s, k, (size_t)N, s->l_row_rbf, ST_CONTRACT_Y, err);
fail:
    return status;
}

/* Stage 2, device (K_Y^-1 in hKy): K_Y^-1 up, B_Y = K_Y^-1 Y, diag(Y^T B_Y) into the
 * results; with the gradient also W^2 up, G_Y = D/2 K_Y^-1 - 1/2 B_Y W^2 B_Y^T, its
 * contraction and the partials' sums; the queue flushed. */
static int enqueue_y_side(clb *s, const hyp *h, int with_grad, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue Q = s->ctx.queue;
    const int N = s->N, D = s->D;
    const size_t szN = (size_t)N, dsz = sizeof(double);
    if ((status = write_buf(s, s->dKyi, szN * szN * dsz, s->hKy, ST_UPLOAD_KINV, err)))
        goto fail;
    if ((status = gemm(s, ST_GEMM_BY, N, D, N, 1.0, s->dKyi, N, s->dY, N, 0, NULL, 0.0, NULL, N,
                       s->dBy, N, err)))
        goto fail;
    if ((status = coldot(s, N, D, s->dY, N, s->dBy, N, s->dres, s->r_cy, err))) goto fail;
    if (with_grad) {
        if ((status = write_buf(s, s->dw2, (size_t)D * dsz, s->hw2, ST_UPLOAD, err))) goto fail;
        if ((status = gemm(s, ST_GEMM_GY, N, N, D, -0.5, s->dBy, N, s->dBy, N, 1, s->dw2,
                           0.5 * D, s->dKyi, N, s->dGy, N, err)))
            goto fail;
        if ((status = enqueue_contract_y(s, h, err))) goto fail;
        if ((status = coldot(s, N, 3, s->dPy, N, NULL, N, s->dres, s->r_sy, err))) goto fail;
    }
    GPDM_CL_TRY(clFlush(Q));
fail:
    return status;
}

/* G_X contracted with K_X's derivatives (kern_linrbf.cl): dL/dU into ddU, per-row partial
 * sums for a1 .. a4 into dPx. */
static int enqueue_contract_x(clb *s, const hyp *h, gpdm_err *err)
{
    int status = GPDM_OK;
    const int Nd = s->Nd, q2 = 2 * s->q;
    cl_kernel k = s->k_cx;
    const cl_int cnd = Nd, cq2 = q2;
    const cl_double a2 = h->a[1], a3 = h->a[2];
    ARG(k, 0, cnd);
    ARG(k, 1, cq2);
    ARG(k, 2, s->dU);
    ARG(k, 3, s->dGx);
    ARG(k, 4, s->dRx);
    ARG(k, 5, a2);
    ARG(k, 6, a3);
    ARG(k, 7, s->ddU);
    ARG(k, 8, s->dPx);
    status = launch1(s, k, (size_t)Nd, s->l_rows, ST_CONTRACT_X, err);
fail:
    return status;
}

/* Stage 3, device (K_X^-1 in hKx): K_X^-1 up, B_X = K_X^-1 X_out, sum(X_out .* B_X) into the
 * results; with the gradient also G_X = lambda (q/2 K_X^-1 - 1/2 B_X B_X^T), its
 * contraction and the partials' sums. */
static int enqueue_x_side(clb *s, const hyp *h, double lambda, int with_grad, gpdm_err *err)
{
    int status = GPDM_OK;
    const int Nd = s->Nd, q = s->q;
    const size_t szNd = (size_t)Nd, dsz = sizeof(double);
    if ((status = write_buf(s, s->dKxi, szNd * szNd * dsz, s->hKx, ST_UPLOAD_KINV, err)))
        return status;
    if ((status = gemm(s, ST_GEMM_BX, Nd, q, Nd, 1.0, s->dKxi, Nd, s->dXo, Nd, 0, NULL, 0.0, NULL,
                       Nd, s->dBx, Nd, err)))
        return status;
    if ((status = coldot(s, Nd, q, s->dXo, Nd, s->dBx, Nd, s->dres, s->r_trx, err))) return status;
    if (!with_grad) return GPDM_OK;
    if ((status = gemm(s, ST_GEMM_GX, Nd, Nd, q, -0.5 * lambda, s->dBx, Nd, s->dBx, Nd, 1, NULL,
                       0.5 * q * lambda, s->dKxi, Nd, s->dGx, Nd, err)))
        return status;
    if ((status = enqueue_contract_x(s, h, err))) return status;
    return coldot(s, Nd, 4, s->dPx, Nd, NULL, Nd, s->dres, s->r_sx, err);
}

/* The final dL/dX into the results (objective.cl): dL/dX from K_Y, the split of dL/dU onto
 * x_{t-1}, x_{t-2}, the direct lambda K_X^-1 X_out term and the start priors (dyn). */
static int enqueue_assemble(clb *s, double lambda, int dyn, gpdm_err *err)
{
    int status = GPDM_OK;
    const int N = s->N, q = s->q, Nd = s->Nd;
    cl_kernel k = s->k_asm;
    const cl_int cn = N, cq = q, cnd = Nd, cdyn = dyn; /* pof is all -1 when Nd = 0 */
    const cl_double cl = lambda;
    ARG(k, 0, cn);
    ARG(k, 1, cq);
    ARG(k, 2, cnd);
    ARG(k, 3, cdyn);
    ARG(k, 4, cl);
    ARG(k, 5, s->dX);
    ARG(k, 6, s->dgXy);
    ARG(k, 7, s->ddU);
    ARG(k, 8, s->dBx);
    ARG(k, 9, s->dpof);
    ARG(k, 10, s->drole);
    ARG(k, 11, s->dres);
    status = launch1(s, k, (size_t)N * (size_t)q, s->l_rows, ST_ASSEMBLE, err);
fail:
    return status;
}

/* Stage 4: one blocking read into hres: dL/dX and the scalars (only the scalars without a
 * gradient). */
static int read_results(clb *s, int with_grad, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue Q = s->ctx.queue;
    const size_t dsz = sizeof(double);
    const size_t off = with_grad ? 0 : s->r_cy;
    GPDM_CL_TRY(clEnqueueReadBuffer(Q, s->dres, CL_TRUE, off * dsz, (s->r_n - off) * dsz,
                                    s->hres + off, 0, NULL, evp(s, ST_READ_RES)));
fail:
    return status;
}

/* Profiling: the device time of the two K reads (their own events, NULL if absent) into
 * ST_READ_K, then every other command's into its stage. */
static void profile_collect(clb *s, cl_event ev_ky, cl_event ev_kx)
{
    const cl_event pe[2] = {ev_ky, ev_kx};
    for (int i = 0; i < 2; i++) {
        cl_ulong a = 0, z = 0;
        if (pe[i] &&
            clGetEventProfilingInfo(pe[i], CL_PROFILING_COMMAND_START, sizeof a, &a, NULL) ==
                CL_SUCCESS &&
            clGetEventProfilingInfo(pe[i], CL_PROFILING_COMMAND_END, sizeof z, &z, NULL) ==
                CL_SUCCESS &&
            z >= a) {
            s->ms[ST_READ_K] += 1e-6 * (double)(z - a);
            s->cnt[ST_READ_K]++;
        }
    }
    collect_events(s);
}

/* w_k^2 (Y^T K_Y^-1 Y)_kk from the read-back results (the CPU form reads it weighted). */
static double wcy(const clb *s, int k)
{
    const double c = s->hres[s->r_cy + (size_t)k];
    return s->cy_weighted ? c : s->hwv[k] * s->hwv[k] * c;
}

/* The K_Y terms of L from ldet_y = ln|K_Y| and the read-back diag(Y^T B_Y); with the
 * gradient (grad != NULL) grad zeroed, dL/dX copied in and the b entries set. */
static void terms_y(const clb *s, const gpdm_obj_layout *lay, const hyp *h, double ldet_y,
                    double *grad, gpdm_obj_terms *t)
{
    const int D = s->D;
    const size_t szN = (size_t)s->N, szq = (size_t)s->q, dsz = sizeof(double);
    const double *sy = s->hres + s->r_sy;
    t->y_logdet = 0.5 * D * ldet_y;
    double tr = 0.0;
    for (int k = 0; k < D; k++)
        tr += wcy(s, k);
    t->y_trace = 0.5 * tr;
    if (grad) {
        memset(grad, 0, lay->n * sizeof *grad);
        memcpy(grad, s->hres, szN * szq * dsz);
        const double b2 = h->b[1];
        const double gb[3] = {sy[0] + 1.0, -0.5 * b2 * sy[1] + 1.0, -sy[2] / h->b[2] + 1.0};
        for (int j = 0; j < 3; j++)
            if (lay->ib[j] >= 0) grad[lay->ib[j]] = h->act_b[j] * gb[j];
    }
}

/* The dynamics terms of L (lambda > 0) from ldet_x = ln|K_X| and the read-back
 * sum(X_out .* B_X), and the start priors from theta's X; with the gradient the a entries. */
static void terms_x(const clb *s, const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                    const double *theta, const hyp *h, double ldet_x, double *grad,
                    gpdm_obj_terms *t)
{
    const int q = s->q, xk = s->Nd > 0;
    const double lambda = p->lambda;
    const double *sx = s->hres + s->r_sx;
    double trx = 0.0;
    if (xk)
        for (int d = 0; d < q; d++)
            trx += s->hres[s->r_trx + (size_t)d];
    t->x_logdet = lambda * 0.5 * q * ldet_x;
    t->x_trace = lambda * 0.5 * trx;
    double ga[4] = {1.0, 1.0, 1.0, 1.0};
    if (grad && xk) {
        ga[0] = sx[0] + 1.0;
        ga[1] = -0.5 * h->a[1] * sx[1] + 1.0;
        ga[2] = h->a[2] * sx[2] + 1.0;
        ga[3] = -sx[3] / h->a[3] + 1.0;
    }
    if (grad)
        for (int j = 0; j < 4; j++)
            if (lay->ia[j] >= 0) grad[lay->ia[j]] = h->act_a[j] * ga[j];
    t->x_start = lambda * gpdm_obj_start_prior(p, theta, NULL); /* its gradient: on the device */
}

/* Stage 5, host: the terms of L (t, OUT) from the read-back results and the log-dets, and
 * (grad != NULL) the hyperparameter and W gradient entries after dL/dX, in the reference's
 * order. */
static void eval_terms(const clb *s, const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                       const double *theta, const hyp *h, double ldet_y, double ldet_x,
                       double *grad, gpdm_obj_terms *t)
{
    const int N = s->N, D = s->D, q = s->q, S = s->S, Nd = s->Nd;
    const double lambda = p->lambda;
    memset(t, 0, sizeof *t);
    terms_y(s, lay, h, ldet_y, grad, t);
    if (lambda > 0.0) {
        terms_x(s, p, lay, theta, h, ldet_x, grad, t);
    } else if (grad) {
        for (int j = 0; j < 4; j++)
            if (lay->ia[j] >= 0) grad[lay->ia[j]] = h->act_a[j];
    }
    t->constant = (0.5 * N * D + lambda * (0.5 * Nd * q + (double)S * q)) * LN_2PI;
    if (p->w_mode != GPDM_OBJ_W_OFF)
        gpdm_obj_w_terms(p, lay, s->hwv, s->hwact, s->hres + s->r_cy, s->cy_weighted, grad, t);
    for (int j = 0; j < 4; j++)
        t->hyp_a += log(h->a[j]);
    for (int j = 0; j < 3; j++)
        t->hyp_b += log(h->b[j]);
    t->total = t->y_logdet + t->y_trace + t->w_logdet + t->w_prior + t->x_logdet + t->x_trace +
               t->x_start + t->hyp_a + t->hyp_b + t->constant;
}

/* The end of an evaluation in either form: the scalar terms and hyperparameter gradients
 * (eval_terms), the wall time when profiling, the finiteness checks, *f. */
static int finish_eval(clb *s, const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                       const double *theta, const hyp *h, double ldet_y, double ldet_x,
                       double t_start, double *f, double *grad, gpdm_err *err)
{
    gpdm_obj_terms t;
    eval_terms(s, p, lay, theta, h, ldet_y, ldet_x, grad, &t);
    if (s->prof) {
        s->ms[ST_WALL] += now_ms() - t_start;
        s->cnt[ST_WALL]++;
        s->evals++;
    }
    if (!isfinite(t.total))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "objective (cl): L is not finite");
    if (grad && !all_finite(grad, lay->n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "objective (cl): gradient is not finite");
    if (f) *f = t.total;
    return GPDM_OK;
}

/* The evaluation in the order of the header comment: device builds, host factorisations
 * overlapped (or not, s->serialize) with the device's products, one read, host terms. */
static int cl_eval(gpdm_obj_backend *b, const double *theta, double *f, double *grad, gpdm_err *err)
{
    clb *s = b->state;
    const gpdm_obj_problem *p = b->p;
    gpdm_obj_layout lay;
    int status = eval_check(s, p, theta, &lay, err);
    if (status) return status;

    const double t_start = now_ms();
    const int D = s->D, Nd = s->Nd;
    const double lambda = p->lambda;
    const int dyn = lambda > 0.0, xk = dyn && Nd > 0;
    cl_command_queue Q = s->ctx.queue;
    cl_event ev_ky = NULL, ev_kx = NULL;
    hyp h;
    gpdm_obj_resolve(p, &lay, theta, &h, s->hwv, s->hwact);
    for (int k = 0; k < D; k++)
        s->hw2[k] = s->hwv[k] * s->hwv[k];
    b->jitter_y = b->jitter_x = 0.0;
    double jy = 0.0, jx = 0.0, ldet_y = 0.0, ldet_x = 0.0;

    /* 1. X up, K_Y and K_X built and read back (events on the two reads) */
    if ((status = enqueue_builds(s, theta, &h, xk, &ev_ky, &ev_kx, err))) goto fail;

    /* 2. K_Y factor on the host (while the device builds K_X), K_Y^-1 up, Y-side products */
    GPDM_CL_TRY(clWaitForEvents(1, s->serialize && ev_kx ? &ev_kx : &ev_ky));
    if ((status = host_factor_inverse(s, s->N, s->hKy, "K_Y", ST_HOST_Y, &jy, &ldet_y, err)))
        goto fail;
    if ((status = enqueue_y_side(s, &h, grad != NULL, err))) goto fail;

    /* 3. K_X factor on the host (while the device runs the Y side), X-side products */
    if (xk) {
        if (s->serialize)
            GPDM_CL_TRY(clFinish(Q));
        else
            GPDM_CL_TRY(clWaitForEvents(1, &ev_kx));
        if ((status = host_factor_inverse(s, Nd, s->hKx, "K_X", ST_HOST_X, &jx, &ldet_x, err)))
            goto fail;
        if ((status = enqueue_x_side(s, &h, lambda, grad != NULL, err))) goto fail;
    }
    if (grad && (status = enqueue_assemble(s, lambda, dyn, err))) goto fail;

    /* 4. one blocking read: dL/dX and the scalars (or only the scalars without a gradient) */
    if ((status = read_results(s, grad != NULL, err))) goto fail;
    if (s->prof) profile_collect(s, ev_ky, ev_kx);
    if (ev_ky) clReleaseEvent(ev_ky);
    if (ev_kx) clReleaseEvent(ev_kx);
    ev_ky = ev_kx = NULL;
    b->jitter_y = jy;
    b->jitter_x = jx;

    /* 5. the scalar terms and hyperparameter gradients, in the reference's order */
    return finish_eval(s, p, &lay, theta, &h, ldet_y, ldet_x, t_start, f, grad, err);
fail:
    /* let every queued command finish before the caller reuses theta or frees anything */
    if (Q) clFinish(Q);
    if (ev_ky) clReleaseEvent(ev_ky);
    if (ev_kx) clReleaseEvent(ev_kx);
    release_events(s);
    return status;
}

/* ---- the CPU form (FORMS above; objective_cpu.cl) ---------------------------------------- */
static size_t ceil_div(size_t v, size_t m) { return (v + m - 1) / m; }

/* A launch of a CPU-form kernel: any local size works, the runtime picks it. */
static int launch_any(clb *s, cl_kernel k, cl_uint dim, const size_t *global, int stage,
                      gpdm_err *err)
{
    int status = GPDM_OK;
    for (cl_uint d = 0; d < dim; d++)
        if (global[d] == 0) return GPDM_OK;
    GPDM_CL_TRY(clEnqueueNDRangeKernel(s->ctx.queue, k, dim, NULL,
                                       global, NULL, 0, NULL, evp(s, stage)));
fail:
    return status;
}

/* C = alpha A^T B + beta Cin (gemm.cl gpdm_gemm_v8tn, one batch): A is K x M (ld lda), B is
 * K x N (ld ldb), C and Cin M x N (ld ldc; Cin may be NULL when beta is 0). */
static int tn(clb *s, int stage, int M, int N, int K, double alpha, cl_mem A, int lda, cl_mem B,
              int ldb, double beta, cl_mem Cin, cl_mem C, int ldc, gpdm_err *err)
{
    int status = GPDM_OK;
    if (M == 0 || N == 0) return GPDM_OK;
    cl_kernel k = s->k_tn;
    const cl_int cM = M, cN = N, cK = K, clda = lda, cldb = ldb, cldc = ldc, lower = 0;
    const cl_long zero = 0;
    const cl_double ca = alpha, cb = beta;
    cl_mem cin = Cin ? Cin : C;
    ARG(k, 0, cM);
    ARG(k, 1, cN);
    ARG(k, 2, cK);
    ARG(k, 3, ca);
    ARG(k, 4, A);
    ARG(k, 5, clda);
    ARG(k, 6, zero);
    ARG(k, 7, B);
    ARG(k, 8, cldb);
    ARG(k, 9, zero);
    ARG(k, 10, cb);
    ARG(k, 11, cin);
    ARG(k, 12, C);
    ARG(k, 13, cldc);
    ARG(k, 14, zero);
    ARG(k, 15, lower);
    const size_t global[3] = {ceil_div((size_t)M, CLB_TN_R), ceil_div((size_t)N, CLB_TN_C), 1};
    status = launch_any(s, k, 3, global, stage, err);
fail:
    return status;
}

/* out[off + k] = sum_i A[i ai + k ak] (* B[i bi + k bk]) for k < ncols (gpdm_obj_sdot). */
static int sdot(clb *s, int n, int ncols, cl_mem A, int ai, int ak, cl_mem B, int bi, int bk,
                size_t off, gpdm_err *err)
{
    int status = GPDM_OK;
    if (ncols == 0) return GPDM_OK;
    cl_kernel k = s->k_sdot;
    const cl_int cn = n, cnc = ncols, cai = ai, cak = ak, cbi = bi, cbk = bk, cub = B != NULL,
                 coff = (cl_int)off;
    cl_mem bb = B ? B : A;
    ARG(k, 0, cn);
    ARG(k, 1, cnc);
    ARG(k, 2, A);
    ARG(k, 3, cai);
    ARG(k, 4, cak);
    ARG(k, 5, bb);
    ARG(k, 6, cbi);
    ARG(k, 7, cbk);
    ARG(k, 8, cub);
    ARG(k, 9, s->dres);
    ARG(k, 10, coff);
    const size_t global = (size_t)ncols;
    status = launch_any(s, k, 1, &global, ST_REDUCE, err);
fail:
    return status;
}

/* Stage 1 of the CPU form: X and Y W up, the RBF part of K_Y into dKy (and, xk, U, X_out, K_X
 * without its noise and K_X's RBF part) built by row blocks, both read into hKy, hKx, where
 * the noise is added to the diagonals; returns after the device is idle. */
static int cpu_builds(clb *s, const double *theta, const hyp *h, int xk, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue Q = s->ctx.queue;
    const int N = s->N, Nd = s->Nd, q = s->q;
    const size_t szN = (size_t)N, szNd = (size_t)Nd, dsz = sizeof(double);
    if ((status = write_buf(s, s->dX, szN * (size_t)q * dsz, theta, ST_UPLOAD, err)) ||
        (status = write_buf(s, s->dYw, szN * (size_t)s->D * dsz, s->hYw, ST_UPLOAD, err)))
        goto fail;
    cl_kernel k = s->k_rbf8;
    const cl_int cn = N, cq = q, cnd = Nd;
    const cl_double b1 = h->b[0], b2 = h->b[1];
    ARG(k, 0, cn);
    ARG(k, 1, s->dX);
    ARG(k, 2, b1);
    ARG(k, 3, b2);
    ARG(k, 4, s->dKy);
    const size_t gy[2] = {ceil_div(szN, 8), ceil_div(szN, CLB_OBJ_NB)};
    if ((status = launch_any(s, k, 2, gy, ST_BUILD_KY, err))) goto fail;
    GPDM_CL_TRY(clEnqueueReadBuffer(Q, s->dKy, CL_FALSE, 0, szN * szN * dsz, s->hKy, 0, NULL,
                                    evp(s, ST_READ_K)));
    if (xk) {
        k = s->k_gather;
        ARG(k, 0, cn);
        ARG(k, 1, cnd);
        ARG(k, 2, cq);
        ARG(k, 3, s->dX);
        ARG(k, 4, s->dpt);
        ARG(k, 5, s->dU);
        ARG(k, 6, s->dXo);
        const size_t gg = szNd * (size_t)q;
        if ((status = launch_any(s, k, 1, &gg, ST_BUILD_KX, err))) goto fail;
        k = s->k_xbuild8;
        const cl_double a1 = h->a[0], a2 = h->a[1], a3 = h->a[2];
        ARG(k, 0, cnd);
        ARG(k, 1, s->dU);
        ARG(k, 2, a1);
        ARG(k, 3, a2);
        ARG(k, 4, a3);
        ARG(k, 5, s->dKx);
        ARG(k, 6, s->dRx);
        const size_t gx[2] = {ceil_div(szNd, 8), ceil_div(szNd, CLB_OBJ_NB)};
        if ((status = launch_any(s, k, 2, gx, ST_BUILD_KX, err))) goto fail;
        GPDM_CL_TRY(clEnqueueReadBuffer(Q, s->dKx, CL_FALSE, 0, szNd * szNd * dsz, s->hKx, 0,
                                        NULL, evp(s, ST_READ_K)));
    }
    GPDM_CL_TRY(clFinish(Q));
    /* the noise on the diagonals, as the reference's builds add it */
    const double ny = 1.0 / h->b[2], nx = 1.0 / h->a[3];
    for (size_t i = 0; i < szN; i++) s->hKy[i * (szN + 1)] += ny;
    if (xk)
        for (size_t i = 0; i < szNd; i++) s->hKx[i * (szNd + 1)] += nx;
fail:
    return status;
}

/* One host factorisation + inverse (host_factor_inverse's work) for a thread. */
typedef struct factor_job {
    clb *s;
    int n, stage, status;
    double *K, *scratch;
    const char *what;
    double jitter, ldet, ms;
    gpdm_err err;
} factor_job;

static void factor_run(factor_job *j)
{
    const double t0 = now_ms();
    j->status = gpdm_linalg_chol(j->n, j->K, j->n, GPDM_LINALG_JITTER_MAX_REL, j->scratch,
                                 &j->jitter, &j->err);
    if (j->status) {
        j->status = prefix_err(&j->err, j->status, j->what);
        return;
    }
    j->ldet = gpdm_linalg_chol_logdet(j->n, j->K, j->n);
    j->status = host_inverse(j->n, j->K, &j->err);
    j->ms = now_ms() - t0;
}

static void *factor_thread(void *arg)
{
    factor_run(arg);
    return NULL;
}

/* Stage 2 of the CPU form: K_Y and (xk) K_X factored and inverted in place at once, K_X's on
 * a second thread (run in turn if the thread cannot start). */
static int cpu_factor(clb *s, int xk, double *jy, double *ldy, double *jx, double *ldx,
                      gpdm_err *err)
{
    factor_job jobs[2] = {{s, s->N, ST_HOST_Y, 0, s->hKy, s->hscr, "K_Y", 0, 0, 0, {0}},
                          {s, s->Nd, ST_HOST_X, 0, s->hKx, s->hscr2, "K_X", 0, 0, 0, {0}}};
    pthread_t th;
    int threaded = xk && pthread_create(&th, NULL, factor_thread, &jobs[1]) == 0;
    factor_run(&jobs[0]);
    if (threaded)
        pthread_join(th, NULL);
    else if (xk)
        factor_run(&jobs[1]);
    for (int i = 0; i < 1 + xk; i++) {
        if (jobs[i].status) {
            if (err) *err = jobs[i].err;
            return jobs[i].status;
        }
        if (s->prof) {
            s->ms[jobs[i].stage] += jobs[i].ms;
            s->cnt[jobs[i].stage]++;
        }
    }
    *jy = jobs[0].jitter;
    *ldy = jobs[0].ldet;
    *jx = jobs[1].jitter;
    *ldx = jobs[1].ldet;
    return GPDM_OK;
}

/* G = alpha A B + beta G in place (gemm.cl gpdm_gemm_p8, one batch): A M x K packed in panels
 * of 8 rows, B K x N (ld ldb), G M x N (ld ldg). */
static int p8(clb *s, int stage, int M, int N, int K, double alpha, cl_mem Ap, cl_mem B,
              int ldb, double beta, cl_mem G, int ldg, gpdm_err *err)
{
    int status = GPDM_OK;
    if (M == 0 || N == 0) return GPDM_OK;
    cl_kernel k = s->k_p8;
    const cl_int cM = M, cN = N, cK = K, cldb = ldb, cldg = ldg, zi = 0;
    const cl_long zl = 0;
    const cl_double ca = alpha, cb = beta;
    ARG(k, 0, cM);
    ARG(k, 1, cN);
    ARG(k, 2, cK);
    ARG(k, 3, ca);
    ARG(k, 4, Ap);
    ARG(k, 5, zl);
    ARG(k, 6, zi);
    ARG(k, 7, B);
    ARG(k, 8, cldb);
    ARG(k, 9, zl);
    ARG(k, 10, cb);
    ARG(k, 11, G);
    ARG(k, 12, cldg);
    ARG(k, 13, zl);
    ARG(k, 14, zi);
    ARG(k, 15, zi);
    ARG(k, 16, G); /* Ct: unused (tpn 0) */
    ARG(k, 17, zi);
    const size_t global[3] = {ceil_div((size_t)M, 8), ceil_div((size_t)N, CLB_P8_NB), 1};
    status = launch_any(s, k, 3, global, stage, err);
fail:
    return status;
}

/* Stage 3 of the CPU form, Y side (K_Y^-1 in hKy, uploaded into dGy): S = W Y^T K_Y^-1 into
 * dBy (D x N), w_k^2 diag(Y^T K_Y^-1 Y) into the results; with the gradient S^T packed and
 * G_Y = D/2 K_Y^-1 - 1/2 S^T S in place over K_Y^-1 (gemm_p8: vectors over rows, no
 * horizontal sums for the short k = D), its contraction and the partials' column sums. */
static int cpu_y_side(clb *s, const hyp *h, int with_grad, gpdm_err *err)
{
    int status = GPDM_OK;
    const int N = s->N, D = s->D;
    const size_t szN = (size_t)N, dsz = sizeof(double);
    if ((status = write_buf(s, s->dGy, szN * szN * dsz, s->hKy, ST_UPLOAD_KINV, err)) ||
        (status = tn(s, ST_GEMM_BY, D, N, N, 1.0, s->dYw, N, s->dGy, N, 0.0, NULL, s->dBy, D,
                     err)) ||
        (status = sdot(s, N, D, s->dYw, 1, N, s->dBy, D, 1, s->r_cy, err)))
        return status;
    if (!with_grad) return GPDM_OK;
    cl_kernel k = s->k_pack;
    const cl_int cn = N, cd = D;
    ARG(k, 0, cn);
    ARG(k, 1, cd);
    ARG(k, 2, s->dBy);
    ARG(k, 3, s->dSp);
    const size_t gp[2] = {(size_t)D, ceil_div(szN, 8)};
    if ((status = launch_any(s, k, 2, gp, ST_GEMM_GY, err)) ||
        (status = p8(s, ST_GEMM_GY, N, N, D, -0.5, s->dSp, s->dBy, D, 0.5 * D, s->dGy, N, err)))
        return status;
    k = s->k_cy8;
    const cl_double b2 = h->b[1];
    ARG(k, 0, cn);
    ARG(k, 1, s->dX);
    ARG(k, 2, s->dKy);
    ARG(k, 3, s->dGy);
    ARG(k, 4, b2);
    ARG(k, 5, s->dgXy);
    ARG(k, 6, s->dPy);
    const size_t g = ceil_div(szN, 8);
    if ((status = launch_any(s, k, 1, &g, ST_CONTRACT_Y, err))) goto fail;
    status = sdot(s, N, 3, s->dPy, 1, N, NULL, 0, 0, s->r_sy, err);
fail:
    return status;
}

/* Stage 3 of the CPU form, X side (K_X^-1 in hKx): B_X = K_X^-1 X_out, sum(X_out .* B_X) into
 * the results; with the gradient the contraction with G_X formed inside it and the partials'
 * column sums. */
static int cpu_x_side(clb *s, const hyp *h, double lambda, int with_grad, gpdm_err *err)
{
    int status = GPDM_OK;
    const int Nd = s->Nd, q = s->q;
    const size_t szNd = (size_t)Nd, dsz = sizeof(double);
    if ((status = write_buf(s, s->dKxi, szNd * szNd * dsz, s->hKx, ST_UPLOAD_KINV, err)) ||
        (status = tn(s, ST_GEMM_BX, Nd, q, Nd, 1.0, s->dKxi, Nd, s->dXo, Nd, 0.0, NULL, s->dBx,
                     Nd, err)) ||
        (status = sdot(s, Nd, q, s->dXo, 1, Nd, s->dBx, 1, Nd, s->r_trx, err)))
        return status;
    if (!with_grad) return GPDM_OK;
    cl_kernel k = s->k_cx8;
    const cl_int cnd = Nd;
    const cl_double c1 = 0.5 * q * lambda, c2 = -0.5 * lambda, a2 = h->a[1], a3 = h->a[2];
    ARG(k, 0, cnd);
    ARG(k, 1, s->dU);
    ARG(k, 2, s->dKxi);
    ARG(k, 3, s->dRx);
    ARG(k, 4, s->dBx);
    ARG(k, 5, c1);
    ARG(k, 6, c2);
    ARG(k, 7, a2);
    ARG(k, 8, a3);
    ARG(k, 9, s->ddU);
    ARG(k, 10, s->dPx);
    const size_t g = ceil_div(szNd, 8);
    if ((status = launch_any(s, k, 1, &g, ST_CONTRACT_X, err))) goto fail;
    status = sdot(s, Nd, 4, s->dPx, 1, Nd, NULL, 0, 0, s->r_sx, err);
fail:
    return status;
}

/* The evaluation of the CPU form, in the order of FORMS above. */
static int cl_eval_cpu(gpdm_obj_backend *b, const double *theta, double *f, double *grad,
                       gpdm_err *err)
{
    clb *s = b->state;
    const gpdm_obj_problem *p = b->p;
    gpdm_obj_layout lay;
    int status = eval_check(s, p, theta, &lay, err);
    if (status) return status;
    const double t_start = now_ms();
    const int N = s->N, D = s->D, Nd = s->Nd;
    const double lambda = p->lambda;
    const int dyn = lambda > 0.0, xk = dyn && Nd > 0;
    hyp h;
    gpdm_obj_resolve(p, &lay, theta, &h, s->hwv, s->hwact);
    for (int k = 0; k < D; k++) {
        const double wk = s->hwv[k];
        const double *y = s->hY + (size_t)k * (size_t)N;
        double *yw = s->hYw + (size_t)k * (size_t)N;
        for (int i = 0; i < N; i++) yw[i] = wk * y[i];
    }
    b->jitter_y = b->jitter_x = 0.0;
    double jy = 0.0, jx = 0.0, ldet_y = 0.0, ldet_x = 0.0;
    if ((status = cpu_builds(s, theta, &h, xk, err)) ||
        (status = cpu_factor(s, xk, &jy, &ldet_y, &jx, &ldet_x, err)) ||
        (status = cpu_y_side(s, &h, grad != NULL, err)) ||
        (xk && (status = cpu_x_side(s, &h, lambda, grad != NULL, err))) ||
        (grad && (status = enqueue_assemble(s, lambda, dyn, err))) ||
        (status = read_results(s, grad != NULL, err)))
        goto fail;
    if (s->prof) collect_events(s);
    b->jitter_y = jy;
    b->jitter_x = jx;
    return finish_eval(s, p, &lay, theta, &h, ldet_y, ldet_x, t_start, f, grad, err);
fail:
    clFinish(s->ctx.queue);
    release_events(s);
    return status;
}

/* ---- set-up and teardown ----------------------------------------------------------------- */
static void cl_free(gpdm_obj_backend *b)
{
    clb *s = b->state;
    if (!s) return;
    release_events(s);
    cl_mem *all[] = {&s->dX,  &s->dY,  &s->dKy,  &s->dKyi, &s->dBy,  &s->dGy, &s->dw2,
                     &s->dgXy, &s->dPy, &s->dpt,  &s->dpof, &s->drole, &s->dU, &s->dXo,
                     &s->dKx, &s->dRx, &s->dKxi, &s->dGx,  &s->dBx,  &s->ddU, &s->dPx,
                     &s->dres, &s->dYw, &s->dSp};
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
        if (*all[i]) {
            clReleaseMemObject(*all[i]);
            *all[i] = NULL;
        }
    gpdm_cl_ctx_free(&s->ctx); /* kernels and programs belong to the ctx */
    free(s->hmem);
    free(s);
    b->state = NULL;
}

static int cl_eval_form(gpdm_obj_backend *b, const double *theta, double *f, double *grad,
                        gpdm_err *err)
{
    const clb *s = b->state;
    return s->form == CLB_FORM_CPU ? cl_eval_cpu(b, theta, f, grad, err)
                                   : cl_eval(b, theta, f, grad, err);
}

static const gpdm_obj_backend_i cl_iface = {"cl", cl_eval_form, cl_free};

/* A device buffer of at least one double (so that empty K_X buffers are still valid
 * kernel arguments), refused early when it exceeds the device's largest allocation. */
static int mkbuf(clb *s, cl_mem *out, size_t bytes, cl_mem_flags flags, const char *what,
                 gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    if (bytes < sizeof(double)) bytes = sizeof(double);
    if (s->form == CLB_FORM_CPU) /* the row blocks' slack, whole doubles (for the fill) */
        bytes = round_up(bytes, sizeof(double)) + 8 * sizeof(double);
    if (s->ctx.info.max_alloc && bytes > s->ctx.info.max_alloc)
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                            "objective (cl): %s needs %.1f MiB, more than the device's largest "
                            "allocation (%.1f MiB)",
                            what, (double)bytes / 1048576.0,
                            (double)s->ctx.info.max_alloc / 1048576.0);
    GPDM_CL_TRY_PAR(*out = clCreateBuffer(s->ctx.context, flags, bytes, NULL, &clrc), clrc);
    if (s->form == CLB_FORM_CPU) { /* slack read by lanes that are never stored: zeroed */
        const cl_double zero = 0.0;
        GPDM_CL_TRY(clEnqueueFillBuffer(s->ctx.queue, *out, &zero, sizeof zero, 0, bytes, 0,
                                        NULL, NULL));
    }
    s->nbuf++;
    s->bytes += bytes;
fail:
    return status;
}

/* Largest power of two <= want that the kernel and device accept. */
static int local_1d(clb *s, cl_kernel k, size_t want, size_t *out, gpdm_err *err)
{
    int status = GPDM_OK;
    size_t kwg = 0;
    GPDM_CL_TRY(clGetKernelWorkGroupInfo(k, s->ctx.info.id, CL_KERNEL_WORK_GROUP_SIZE,
                                         sizeof kwg, &kwg, NULL));
    if (kwg > s->ctx.info.max_wg_size) kwg = s->ctx.info.max_wg_size;
    *out = want;
    while (*out > 1 && *out > kwg) *out /= 2;
fail:
    return status;
}

/* Kernels with local memory need their exact work-group size. */
static int require_wg(clb *s, cl_kernel k, const char *name, size_t need, gpdm_err *err)
{
    int status = GPDM_OK;
    size_t kwg = 0;
    GPDM_CL_TRY(clGetKernelWorkGroupInfo(k, s->ctx.info.id, CL_KERNEL_WORK_GROUP_SIZE,
                                         sizeof kwg, &kwg, NULL));
    if (kwg < need || s->ctx.info.max_wg_size < need)
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                            "objective (cl): kernel %s needs work-groups of %zu on '%s', which "
                            "allows %zu",
                            name, need, s->ctx.info.name, kwg);
fail:
    return status;
}

/* The GEMM tile (s->gemm_ts, s->gemm_wpt): the defaults, or env GPDM_CL_GEMM="TS:WPT". */
static int parse_gemm_tile(clb *s, gpdm_err *err)
{
    s->gemm_ts = CLB_GEMM_TS;
    s->gemm_wpt = CLB_GEMM_WPT;
    const char *tune = getenv("GPDM_CL_GEMM");
    if (!tune || !*tune) return GPDM_OK;
    int ts = 0, wpt = 0;
    char extra;
    if (sscanf(tune, "%d:%d%c", &ts, &wpt, &extra) != 2 || ts < 8 || ts > 64 || (ts & (ts - 1)) ||
        wpt < 1 || ts % wpt)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "GPDM_CL_GEMM='%s': want TS:WPT with TS a power of two in "
                            "8..64 and WPT dividing TS",
                            tune);
    s->gemm_ts = ts;
    s->gemm_wpt = wpt;
    return GPDM_OK;
}

/* Context and in-order queue on the selected device (opts->device, may be NULL) into s->ctx;
 * s->serialize: no host/device overlap on a CPU device, or as env GPDM_CL_OVERLAP says. */
static int open_device(gpdm_obj_backend *b, clb *s, const gpdm_backend_opts *opts,
                       gpdm_err *err)
{
    int status = gpdm_cl_ctx_init(&s->ctx, opts ? opts->device : NULL, err);
    if (status) return status;
    s->serialize = (s->ctx.info.type & CL_DEVICE_TYPE_CPU) != 0;
    const char *ov = getenv("GPDM_CL_OVERLAP");
    if (ov && (!strcmp(ov, "0") || !strcmp(ov, "1"))) s->serialize = ov[0] == '0';
    s->form = (s->ctx.info.type & CL_DEVICE_TYPE_CPU) ? CLB_FORM_CPU : CLB_FORM_WG;
    b->cpu_device = (s->ctx.info.type & CL_DEVICE_TYPE_CPU) != 0;
    const char *fm = getenv("GPDM_CL_OBJ_FORM");
    if (fm && *fm) {
        if (!strcmp(fm, "cpu"))
            s->form = CLB_FORM_CPU;
        else if (!strcmp(fm, "wg"))
            s->form = CLB_FORM_WG;
        else
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "GPDM_CL_OBJ_FORM='%s': want 'cpu' or 'wg'", fm);
    }
    s->cy_weighted = s->form == CLB_FORM_CPU;
    return GPDM_OK;
}

/* The eight kernels (four programs, built with s->defines once per ctx) into s->k_*, and the
 * exact work-group sizes that the local-memory kernels need, checked. */
static int get_kernels_cpu(clb *s, gpdm_err *err);

static int get_kernels(clb *s, gpdm_err *err)
{
    int status;
    gpdm_cl_ctx *c = &s->ctx;
    if (s->form == CLB_FORM_CPU) return get_kernels_cpu(s, err);
    if ((status = gpdm_cl_kernel_get(c, "kern_rbf.cl", NULL, "gpdm_kern_rbf", &s->k_rbf, err)) ||
        (status = gpdm_cl_kernel_get(c, "gemm.cl", s->defines, "gpdm_gemm", &s->k_gemm, err)) ||
        (status = gpdm_cl_kernel_get(c, "objective.cl", s->defines, "gpdm_obj_contract_y",
                                     &s->k_cy, err)) ||
        (status = gpdm_cl_kernel_get(c, "objective.cl", s->defines, "gpdm_obj_coldot",
                                     &s->k_coldot, err)) ||
        (status = gpdm_cl_kernel_get(c, "objective.cl", s->defines, "gpdm_obj_assemble_gx",
                                     &s->k_asm, err)) ||
        (status = gpdm_cl_kernel_get(c, "kern_linrbf.cl", s->defines, "gpdm_linrbf_gather",
                                     &s->k_gather, err)) ||
        (status = gpdm_cl_kernel_get(c, "kern_linrbf.cl", s->defines, "gpdm_linrbf_build",
                                     &s->k_xbuild, err)) ||
        (status = gpdm_cl_kernel_get(c, "kern_linrbf.cl", s->defines, "gpdm_linrbf_contract",
                                     &s->k_cx, err)))
        return status;
    if ((status = require_wg(s, s->k_gemm, "gpdm_gemm",
                             (size_t)(s->gemm_ts * s->gemm_ts / s->gemm_wpt), err)) ||
        (status = require_wg(s, s->k_coldot, "gpdm_obj_coldot", CLB_RED_WG, err)))
        return status;
    return GPDM_OK;
}

/* The CPU form's kernels: its own program, gemm.cl's v8tn product, the gather and the
 * dL/dX assembly of the work-group form (their shapes suit both). */
static int get_kernels_cpu(clb *s, gpdm_err *err)
{
    int status;
    gpdm_cl_ctx *c = &s->ctx;
    const char *oc = "objective_cpu.cl";
    if ((status = gpdm_cl_kernel_get(c, "gemm.cl", s->defines, "gpdm_gemm_v8tn", &s->k_tn,
                                     err)) ||
        (status = gpdm_cl_kernel_get(c, "gemm.cl", s->defines, "gpdm_gemm_p8", &s->k_p8, err)) ||
        (status = gpdm_cl_kernel_get(c, oc, s->cdefines, "gpdm_obj_pack_st", &s->k_pack, err)) ||
        (status = gpdm_cl_kernel_get(c, oc, s->cdefines, "gpdm_obj_rbf_v8", &s->k_rbf8, err)) ||
        (status = gpdm_cl_kernel_get(c, oc, s->cdefines, "gpdm_obj_linrbf_v8", &s->k_xbuild8,
                                     err)) ||
        (status = gpdm_cl_kernel_get(c, oc, s->cdefines, "gpdm_obj_contract_y_v8", &s->k_cy8,
                                     err)) ||
        (status = gpdm_cl_kernel_get(c, oc, s->cdefines, "gpdm_obj_contract_x_v8", &s->k_cx8,
                                     err)) ||
        (status = gpdm_cl_kernel_get(c, oc, s->cdefines, "gpdm_obj_sdot", &s->k_sdot, err)) ||
        (status = gpdm_cl_kernel_get(c, "objective.cl", s->defines, "gpdm_obj_assemble_gx",
                                     &s->k_asm, err)) ||
        (status = gpdm_cl_kernel_get(c, "kern_linrbf.cl", s->defines, "gpdm_linrbf_gather",
                                     &s->k_gather, err)))
        return status;
    return GPDM_OK;
}

/* Local sizes that the kernels and device accept: s->l_build (2-D builds), s->l_row_rbf
 * (contract_y), s->l_rows (gather, contract_x, assemble; only this one in the CPU form). */
static int choose_local_sizes(clb *s, gpdm_err *err)
{
    int status;
    if (s->form == CLB_FORM_CPU) return local_1d(s, s->k_asm, CLB_ROW_WG, &s->l_rows, err);
    /* 2-D builds: BUILD_WG0 x BUILD_WG1, halved (columns first) to fit both kernels */
    size_t w0 = 0, w1 = 0, lim = 0;
    if ((status = local_1d(s, s->k_rbf, CLB_BUILD_WG0 * CLB_BUILD_WG1, &w0, err)) ||
        (status = local_1d(s, s->k_xbuild, CLB_BUILD_WG0 * CLB_BUILD_WG1, &w1, err)))
        return status;
    lim = w0 < w1 ? w0 : w1;
    s->l_build[0] = CLB_BUILD_WG0;
    s->l_build[1] = CLB_BUILD_WG1;
    while (s->l_build[1] > 1 && s->l_build[0] * s->l_build[1] > lim)
        s->l_build[1] /= 2;
    while (s->l_build[0] > 1 && s->l_build[0] * s->l_build[1] > lim)
        s->l_build[0] /= 2;
    size_t l1 = 0, l2 = 0, l3 = 0; /* set by local_1d; initialised for -O3 -Wmaybe-uninitialized */
    if ((status = local_1d(s, s->k_cy, CLB_ROW_WG, &s->l_row_rbf, err)) ||
        (status = local_1d(s, s->k_gather, CLB_ROW_WG, &l1, err)) ||
        (status = local_1d(s, s->k_cx, CLB_ROW_WG, &l2, err)) ||
        (status = local_1d(s, s->k_asm, CLB_ROW_WG, &l3, err)))
        return status;
    s->l_rows = l1 < l2 ? l1 : l2;
    if (l3 < s->l_rows) s->l_rows = l3;
    return GPDM_OK;
}

/* The host block s->hmem, zeroed: K_Y, K_X (factor, then inverse, in place), scratch, the
 * results (after dL/dX at the offsets s->r_*), W^2, w, w's active mask; in the CPU form also
 * Y (ld N), Y W and K_X's scratch. */
static int alloc_host(clb *s, gpdm_err *err)
{
    const size_t N = (size_t)s->N, D = (size_t)s->D, q = (size_t)s->q, Nd = (size_t)s->Nd;
    const size_t dsz = sizeof(double);
    s->r_cy = N * q;
    s->r_trx = s->r_cy + D;
    s->r_sy = s->r_trx + q;
    s->r_sx = s->r_sy + 3;
    s->r_n = s->r_sx + 4;
    const size_t ncpu = s->form == CLB_FORM_CPU ? 2 * N * D + Nd : 0; /* hY, hYw, hscr2 */
    const size_t nh = N * N + Nd * Nd + (N > Nd ? N : Nd) + s->r_n + 3 * D + ncpu;
    s->hmem = malloc(nh * dsz);
    if (!s->hmem)
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "objective (cl): out of memory (N=%zu)", N);
    memset(s->hmem, 0, nh * dsz);
    double *m = s->hmem;
    s->hKy = m; m += N * N;
    s->hKx = m; m += Nd * Nd;
    s->hscr = m; m += N > Nd ? N : Nd;
    s->hres = m; m += s->r_n;
    s->hw2 = m; m += D;
    s->hwv = m; m += D;
    s->hwact = m; m += D;
    if (ncpu) {
        s->hY = m; m += N * D;
        s->hYw = m; m += N * D;
        s->hscr2 = m;
    }
    return GPDM_OK;
}

/* Every device buffer, sized from N, D, q, N_d and the results' length (counted into
 * s->nbuf, s->bytes). */
static int create_buffers(clb *s, gpdm_err *err)
{
    int status;
    const size_t N = (size_t)s->N, D = (size_t)s->D, q = (size_t)s->q, Nd = (size_t)s->Nd;
    const size_t dsz = sizeof(double);
    const cl_mem_flags RW = CL_MEM_READ_WRITE, RO = CL_MEM_READ_ONLY;
    const int cpu = s->form == CLB_FORM_CPU; /* no G_X (formed in its contraction); Y W */
    if ((status = mkbuf(s, &s->dX, N * q * dsz, RO, "X", err)) ||
        (status = mkbuf(s, &s->dY, N * D * dsz, RO, "Y", err)) ||
        (status = mkbuf(s, &s->dKy, N * N * dsz, RW, "K_Y", err)) ||
        (status = mkbuf(s, &s->dKyi, cpu ? 0 : N * N * dsz, RO, "K_Y^-1", err)) ||
        (status = mkbuf(s, &s->dBy, N * D * dsz, RW, "K_Y^-1 Y", err)) ||
        (status = mkbuf(s, &s->dGy, N * N * dsz, RW, "G_Y", err)) ||
        (status = mkbuf(s, &s->dw2, D * dsz, RO, "W^2", err)) ||
        (status = mkbuf(s, &s->dgXy, N * q * dsz, RW, "dL/dX (K_Y)", err)) ||
        (status = mkbuf(s, &s->dPy, N * 3 * dsz, RW, "partials Y", err)) ||
        (status = mkbuf(s, &s->dpt, Nd * sizeof(cl_int), RO, "pair table", err)) ||
        (status = mkbuf(s, &s->dpof, N * sizeof(cl_int), RO, "pair-of-frame table", err)) ||
        (status = mkbuf(s, &s->drole, N * sizeof(cl_int), RO, "start-frame table", err)) ||
        (status = mkbuf(s, &s->dU, Nd * 2 * q * dsz, RW, "U", err)) ||
        (status = mkbuf(s, &s->dXo, Nd * q * dsz, RW, "X_out", err)) ||
        (status = mkbuf(s, &s->dKx, Nd * Nd * dsz, RW, "K_X", err)) ||
        (status = mkbuf(s, &s->dRx, Nd * Nd * dsz, RW, "K_X (RBF part)", err)) ||
        (status = mkbuf(s, &s->dKxi, Nd * Nd * dsz, RO, "K_X^-1", err)) ||
        (status = mkbuf(s, &s->dGx, cpu ? 0 : Nd * Nd * dsz, RW, "G_X", err)) ||
        (status = mkbuf(s, &s->dYw, cpu ? N * D * dsz : 0, RO, "Y W", err)) ||
        (status = mkbuf(s, &s->dSp, cpu ? (N + 7) / 8 * 8 * D * dsz : 0, RW, "S^T packed",
                        err)) ||
        (status = mkbuf(s, &s->dBx, Nd * q * dsz, RW, "K_X^-1 X_out", err)) ||
        (status = mkbuf(s, &s->ddU, Nd * 2 * q * dsz, RW, "dL/dU", err)) ||
        (status = mkbuf(s, &s->dPx, Nd * 4 * dsz, RW, "partials X", err)) ||
        (status = mkbuf(s, &s->dres, s->r_n * dsz, RW, "results", err)))
        return status;
    return GPDM_OK;
}

/* The pair tables of the problem's sequences (OUT): pt (N_d) the frame t of each dynamics
 * pair, pof (N) the pair of each frame (-1 for the two start frames of a sequence), role (N)
 * 1 and 2 for a sequence's first and second frame, else 0. */
static void pair_tables(const gpdm_obj_problem *p, int *pt, int *pof, int *role)
{
    int np = 0;
    for (size_t i = 0; i < (size_t)p->N; i++)
        pof[i] = -1, role[i] = 0;
    for (int sq = 0; sq < p->S; sq++) {
        const int end = sq + 1 < p->S ? p->starts[sq + 1] : p->N;
        role[p->starts[sq]] = 1;
        role[p->starts[sq] + 1] = 2;
        for (int t = p->starts[sq] + 2; t < end; t++) {
            pof[t] = np;
            pt[np++] = t;
        }
    }
}

/* Y packed to ld N into dY and the pair tables into dpt, dpof, drole; blocking writes. */
static int upload_constants(clb *s, const gpdm_obj_problem *p, gpdm_err *err)
{
    int status = GPDM_OK;
    gpdm_cl_ctx *c = &s->ctx;
    const size_t N = (size_t)s->N, D = (size_t)s->D, Nd = (size_t)s->Nd;
    const size_t dsz = sizeof(double);
    double *ytmp = malloc(N * D * dsz);
    int *itmp = malloc((Nd + 2 * N) * sizeof(int));
    if (!ytmp || !itmp) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "objective (cl): out of memory (N=%zu)", N);
        goto fail;
    }
    for (size_t k = 0; k < D; k++)
        memcpy(ytmp + k * N, p->Y + k * (size_t)p->ldy, N * dsz);
    if (s->hY) memcpy(s->hY, ytmp, N * D * dsz);
    int *pt = itmp, *pof = itmp + Nd, *role = pof + N;
    pair_tables(p, pt, pof, role);
    GPDM_CL_TRY(clEnqueueWriteBuffer(c->queue, s->dY, CL_TRUE, 0, N * D * dsz, ytmp, 0, NULL,
                                     NULL));
    if (Nd)
        GPDM_CL_TRY(clEnqueueWriteBuffer(c->queue, s->dpt, CL_TRUE, 0, Nd * sizeof(cl_int), pt,
                                         0, NULL, NULL));
    GPDM_CL_TRY(clEnqueueWriteBuffer(c->queue, s->dpof, CL_TRUE, 0, N * sizeof(cl_int), pof, 0,
                                     NULL, NULL));
    GPDM_CL_TRY(clEnqueueWriteBuffer(c->queue, s->drole, CL_TRUE, 0, N * sizeof(cl_int), role, 0,
                                     NULL, NULL));
fail:
    free(ytmp);
    free(itmp);
    return status;
}

int gpdm_obj_backend_cl_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, gpdm_err *err)
{
    int status = GPDM_OK;
    const gpdm_obj_problem *p = b->p;
    clb *s = calloc(1, sizeof *s);
    if (!s) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for the cl backend");
    b->iface = &cl_iface;
    b->state = s; /* from here on, a failure is cleaned up by cl_free via the caller */
    s->N = p->N;
    s->D = p->D;
    s->q = p->q;
    s->S = p->S;
    s->Nd = p->N - 2 * p->S;
    if ((status = parse_gemm_tile(s, err))) return status;
    snprintf(s->defines, sizeof s->defines,
             "GEMM_TS=%d GEMM_WPT=%d ROW_WG=%d RED_WG=%d GEMM_TN_R=%d GEMM_TN_C=%d "
             "GEMM_TN_W=%d GEMM_P8_NB=%d",
             s->gemm_ts, s->gemm_wpt, CLB_ROW_WG, CLB_RED_WG, CLB_TN_R, CLB_TN_C, CLB_TN_W,
             CLB_P8_NB);
    snprintf(s->cdefines, sizeof s->cdefines, "%s OBJ_NB=%d OBJ_Q=%d", s->defines, CLB_OBJ_NB,
             s->q);
    if ((status = open_device(b, s, opts, err)) || (status = get_kernels(s, err)) ||
        (status = choose_local_sizes(s, err)) || (status = alloc_host(s, err)) ||
        (status = create_buffers(s, err)) || (status = upload_constants(s, p, err)))
        return status; /* b->state is released by gpdm_obj_backend_free -> cl_free */
    const gpdm_cl_ctx *c = &s->ctx;
    snprintf(b->describe, sizeof b->describe,
             "OpenCL %.96s (%.64s), fp64; %s form; %d device buffers, %.1f MiB; gemm tile "
             "%d:%d; K^-1 via host LAPACKE",
             c->info.name, c->platform_name, form_name[s->form], s->nbuf,
             (double)s->bytes / 1048576.0, s->gemm_ts, s->gemm_wpt);
    if (opts && opts->verbose) fprintf(stderr, "gpdm: objective backend: %s\n", b->describe);
    return GPDM_OK;
}

/* ---- extras (backend_cl.h) --------------------------------------------------------------- */
static clb *state_of(const gpdm_obj_backend *b, gpdm_err *err)
{
    if (!b || !b->iface || b->iface != &cl_iface || !b->state) {
        gpdm_err_set(err, GPDM_ERR_INVALID, "not an OpenCL (cl) objective backend");
        return NULL;
    }
    return b->state;
}

int gpdm_obj_backend_cl_profile(gpdm_obj_backend *b, int enable, gpdm_err *err)
{
    clb *s = state_of(b, err);
    if (!s) return GPDM_ERR_INVALID;
    s->prof = enable ? 1 : 0;
    if (enable) {
        memset(s->ms, 0, sizeof s->ms);
        memset(s->cnt, 0, sizeof s->cnt);
        s->evals = 0;
    }
    return GPDM_OK;
}

int gpdm_obj_backend_cl_profile_get(const gpdm_obj_backend *b, gpdm_cl_obj_profile *out,
                                    gpdm_err *err)
{
    clb *s = state_of(b, err);
    if (!s) return GPDM_ERR_INVALID;
    memset(out, 0, sizeof *out);
    out->nstages = ST_N;
    for (int i = 0; i < ST_N; i++) {
        out->stage[i] = stage_name[i];
        out->on_device[i] = stage_dev[i];
        out->ms[i] = s->ms[i];
        out->count[i] = s->cnt[i];
    }
    out->evals = s->evals;
    return GPDM_OK;
}

int gpdm_obj_backend_cl_buffers(const gpdm_obj_backend *b, int *count, size_t *bytes,
                                gpdm_err *err)
{
    clb *s = state_of(b, err);
    if (!s) return GPDM_ERR_INVALID;
    if (count) *count = s->nbuf;
    if (bytes) *bytes = s->bytes;
    return GPDM_OK;
}
