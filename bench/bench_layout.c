/* bench_layout: which data layout an OpenCL device runs the per-chain operations of the HMC
 * energy fastest in (issue 7: "design the kernels for a GPU as well as for PoCL"), measured
 * side by side in one run. Kernels: bench/cl/layout_study.cl (used by nothing else; built with -DGPDM_BENCH_LAYOUT=ON).
 *
 *   bench_layout [--C 64,256,1024] [--np 118] [--nd 314] [--q 3] [--reps 5] [--warmup 1]
 *                [--ops chol,rows] [--lws 0] [--wg 64] [--device SPEC] [--csv]
 *                [--no-dgemm] [--seed 1]
 *
 * Operations, at the production sizes (np = T - 2 = 118 new pairs per chain, C chains,
 * N_d = 314 training pairs of 07_01, q = 3):
 *   chol  Cholesky of C SPD np x np matrices S_c, B_c = S_c^-1 R_c (q right-hand sides),
 *         ld_c = ln|S_c| and E_c = q/2 ld_c + 1/2 sum R_c .* B_c (gen_chol/gen_chol_v8).
 *         S_c = a1 exp(-a2/2 |u_i - u_j|^2) + 0.05 delta_ij over the chain's np points
 *         (a1 = a2 = 1; the noise keeps cond(S_c) moderate so the check below is about the
 *         kernels, not the conditioning). Restored from a pristine copy before every
 *         repeat (not timed: the factorisation is in place).
 *   rows  RBF kernel rows for the C np new points u_cm (2q dims) against the N_d training
 *         inputs: k_i = a1 exp(-a2/2 |u_cm - U_i|^2), written out (N_d x C np), and its
 *         product with an N_d x q matrix A (gen_rows/gen_rows_v8 without the linear term).
 * Data: training latents are three sinusoids per coordinate (bench_energy's synthetic
 * 07_01-sized model), U_i = [x_{i+1}; x_i]; chain c follows the training path from frame
 * 7c plus noise 0.02; A and R uniform in [-1, 1]. Timings do not depend on the values.
 *
 * Layouts (layout_study.cl's header gives the exact indexing):
 *   (1)  il8   interleaved: double8 across 8 chains (one work-item per 8 chains; for rows
 *              per 8 chains x column m), data stored [.., chain % 8] contiguous
 *   (2)  v8    one work-item per chain (chol) or column (rows), double8 over the data
 *              dimension: the production CPU kernels gen_chol_v8 / gen_rows_v8 (packed
 *              8-row panels of U and A)
 *   (3)  pc1   plain scalar, one work-item per chain/column, per-chain data (whatever
 *              the compiler vectorises by itself, across work-items or along loops)
 *   (3i) il1   plain scalar, one work-item per chain (chain x column), on the interleaved
 *              data: consecutive work-items touch consecutive addresses, the layout that
 *              implicit vectorisation across work-items would need
 *   (4)  wg    chol only: one work-group of --wg work-items per chain with barriers (the
 *              gen_chol form GPUs run)
 * Producers and consumers of these arrays use the per-chain layouts, so the interleaved
 * layouts also get the conversion cost: "transpose in" (chol: S, R; rows: the points u)
 * and "transpose out" (chol: L, B; rows: K, A-product) by ls_to_il/ls_from_il (8 x 8
 * blocks), and "(1) + transposes" is (1) plus both.
 *
 * Timing: --warmup untimed rounds (the first also builds each kernel for its work-group
 * size), then --reps timed rounds; a round runs every layout and transpose once, in turn
 * (round robin, so that a change of the machine's load hits all of them alike). One run is
 * a CLOCK_MONOTONIC wall time of enqueue + clFinish of its kernels alone; median and IQR
 * over the rounds. The results are checked on one more, untimed, run of each. --lws: the
 * local size of the kernels without barriers (0 = NULL, the runtime chooses, as gen_cl.c
 * does; (1)'s grid has only C/8 work-items, so a large --lws can leave cores idle).
 * FLOPs, nominal and the same for every layout (sqrt, log, exp and divisions count 1):
 *   chol: C (np^3/3 + np^2/2 + np/6 + 2 q np^2 + np + 2 np q)
 *         (dpotrf + dpotrs with q columns + the logs + the trace)
 *   rows: C np N_d (8 q + 3) (6q for |u - U_i|^2, 3 for the scale, exp and a1, 2q for A)
 * "vs (2)" = median time of (2) / median time of the row: > 1 is faster than production.
 * The ceiling is cblas_dgemm 1024^3 (OpenBLAS, its default threads) in the same run.
 *
 * Check: every layout's result against a host reference (LAPACKE dpotrf/dpotrs per chain for
 * chol, plain C for rows): "max rel diff" = the largest over chains and outputs (chol: L's
 * lower triangle, B, ld, E; rows: K, the A-product) of max |got - ref| / max |ref| within
 * the chain's block; the transposes are checked to be exact copies. A difference above
 * 1e-10 (or a non-finite one) is reported and makes the exit status 3; errors exit 1,
 * usage 2. With --csv, stdout carries CSV only (the table goes to stderr). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <lapacke.h>

#include "bench_util.h"
#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_io.h"
#include "core/gpdm_linalg.h"

#define LS_MAXC 16
#define LS_TOL 1e-10
#define LS_MAXREPS 1000

typedef struct ls_opts {
    int Cs[LS_MAXC], nC, np, nd, q, reps, warm, lws, wg, csv, dgemm, do_chol, do_rows;
    unsigned long long seed;
    const char *device;
} ls_opts;

/* One kernel launch: its own kernel object (arguments set once), sizes. l[0] == 0: local
 * size NULL. */
typedef struct ls_launch {
    cl_kernel k;
    cl_uint dim;
    size_t g[2], l[2];
} ls_launch;

/* One measured row of the table. */
typedef struct ls_row {
    const char *id, *layout, *kernel; /* id: the CSV's layout column (no commas) */
    gpdm_bench_stats st;
    double flop, bytes, diff;
} ls_row;

static void usage(FILE *fp)
{
    fprintf(fp,
            "usage: bench_layout [--C 64,256,1024] [--np 118] [--nd 314] [--q 3] [--reps 5]\n"
            "                    [--warmup 1] [--ops chol,rows] [--lws 0] [--wg 64]\n"
            "                    [--device SPEC] [--csv] [--no-dgemm] [--seed 1]\n"
            "  --C LIST     chain counts, each a multiple of 8 (default 64,256,1024)\n"
            "  --np N       new pairs per chain, T - 2 (default 118)\n"
            "  --nd N       training pairs N_d (default 314)\n"
            "  --q N        latent dimension, 1..8 (default 3)\n"
            "  --reps N     timed repeats per layout, 1..%d (default 5)\n"
            "  --warmup N   untimed repeats before them (default 1)\n"
            "  --ops LIST   chol (Cholesky + solve + log-det), rows (RBF rows x A); default both\n"
            "  --lws N      local size of the kernels without barriers, 0 = the runtime's\n"
            "               choice (default 0)\n"
            "  --wg N       work-group size of layout (4), a power of two (default 64)\n"
            "  --device S   OpenCL device (as gpdm --device; default GPDM_DEVICE, else the\n"
            "               first fp64 GPU, else the first fp64 CPU)\n"
            "  --csv        CSV on stdout, the table on stderr\n"
            "  --no-dgemm   skip the cblas_dgemm ceiling\n"
            "  --seed N     data seed (default 1)\n"
            "Exit status: 0 ok, 1 error, 2 usage, 3 a layout's result differs from the host\n"
            "reference by more than %.0e.\n",
            LS_MAXREPS, LS_TOL);
}

/* ---- host data and references ------------------------------------------------------------ */

typedef struct ls_data {
    int C, np, nd, q, N;
    double *U, *A;   /* nd x 2q, nd x q column-major */
    double *Up, *Ap; /* packed 8-row panels */
    double *Uh;      /* C np x 2q, point cm contiguous */
    double *Xc;      /* per chain np + 2 frames x q: the chain paths */
} ls_data;

static void data_free(ls_data *d)
{
    free(d->U), free(d->A), free(d->Up), free(d->Ap), free(d->Uh), free(d->Xc);
    memset(d, 0, sizeof *d);
}

static int data_init(ls_data *d, int C, int np, int nd, int q, unsigned long long seed)
{
    memset(d, 0, sizeof *d);
    d->C = C, d->np = np, d->nd = nd, d->q = q, d->N = nd + 2;
    const int N = d->N, q2 = 2 * q;
    const size_t P = ((size_t)nd + 7) / 8, CM = (size_t)C * np;
    double *X = malloc((size_t)N * q * sizeof *X);
    d->U = malloc((size_t)nd * q2 * sizeof *d->U);
    d->A = malloc((size_t)nd * q * sizeof *d->A);
    d->Up = malloc(P * 8 * q2 * sizeof *d->Up);
    d->Ap = malloc(P * 8 * q * sizeof *d->Ap);
    d->Uh = malloc(CM * q2 * sizeof *d->Uh);
    d->Xc = malloc((size_t)C * (np + 2) * q * sizeof *d->Xc);
    if (!X || !d->U || !d->A || !d->Up || !d->Ap || !d->Uh || !d->Xc) {
        free(X);
        data_free(d);
        return -1;
    }
    gpdm_bench_walk_latents(X, N, q, &seed); /* bench_energy's synthetic latents */
    for (int i = 0; i < nd; i++)
        for (int k = 0; k < q; k++) {
            d->U[i + (size_t)k * nd] = X[i + 1 + (size_t)k * N];
            d->U[i + (size_t)(q + k) * nd] = X[i + (size_t)k * N];
        }
    for (size_t i = 0; i < (size_t)nd * q; i++) d->A[i] = gpdm_bench_urand(&seed);
    gpdm_linalg_pack8(d->U, nd, q2, nd, 0, d->Up);
    gpdm_linalg_pack8(d->A, nd, q, nd, 0, d->Ap);
    for (int c = 0; c < C; c++) {
        const int f0 = (7 * c) % N;
        double *xc = d->Xc + (size_t)c * (np + 2) * q;
        for (int t = 0; t < np + 2; t++)
            for (int k = 0; k < q; k++)
                xc[t * q + k] = X[(f0 + t) % N + (size_t)k * N] + 0.02 * gpdm_bench_urand(&seed);
        for (int m = 0; m < np; m++) {
            double *u = d->Uh + ((size_t)c * np + m) * q2;
            for (int k = 0; k < q; k++) u[k] = xc[(m + 1) * q + k], u[q + k] = xc[m * q + k];
        }
    }
    free(X);
    return 0;
}

/* Per chain [c][e] (e < En) -> interleaved [c / 8][e 8 + c % 8], and back (host). */
static void host_to_il(size_t En, int C, const double *src, double *dst)
{
    for (int c = 0; c < C; c++)
        for (size_t e = 0; e < En; e++)
            dst[((size_t)(c / 8) * En + e) * 8 + c % 8] = src[(size_t)c * En + e];
}

static void host_from_il(size_t En, int C, const double *src, double *dst)
{
    for (int c = 0; c < C; c++)
        for (size_t e = 0; e < En; e++)
            dst[(size_t)c * En + e] = src[((size_t)(c / 8) * En + e) * 8 + c % 8];
}

/* 1 when pc is exactly host_from_il(En, C, il). */
static int il_same(size_t En, int C, const double *il, const double *pc)
{
    for (int c = 0; c < C; c++)
        for (size_t e = 0; e < En; e++)
            if (memcmp(&pc[(size_t)c * En + e], &il[((size_t)(c / 8) * En + e) * 8 + c % 8],
                       sizeof *pc))
                return 0;
    return 1;
}

/* max over the C blocks of n elements (stride n; lower triangle only when tri = np) of
 * max |got - ref| / max |ref|; INFINITY when got is not finite. */
static double rel_diff(int C, size_t n, int tri, const double *got, const double *ref)
{
    double worst = 0.0;
    for (int c = 0; c < C; c++) {
        double dm = 0.0, rm = 0.0;
        const double *g = got + (size_t)c * n, *r = ref + (size_t)c * n;
        for (size_t i = 0; i < n; i++) {
            if (tri && (int)(i % (size_t)tri) < (int)(i / (size_t)tri)) continue; /* upper */
            if (!isfinite(g[i])) return INFINITY;
            const double dd = fabs(g[i] - r[i]);
            if (dd > dm) dm = dd;
            if (fabs(r[i]) > rm) rm = fabs(r[i]);
        }
        const double rd = rm > 0 ? dm / rm : dm;
        if (rd > worst) worst = rd;
    }
    return worst;
}

static double max_of(double a, double b) /* NaN wins */
{
    return isnan(a) || isnan(b) ? NAN : a > b ? a : b;
}

/* ---- OpenCL helpers ------------------------------------------------------------------------ */

#define ARG(k, i, v) GPDM_CL_TRY(clSetKernelArg((k), (i), sizeof(v), &(v)))

static int mkbuf(gpdm_cl_ctx *ctx, cl_mem *m, size_t bytes, const void *host, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int rc;
    *m = NULL;
    if (bytes > ctx->info.max_alloc)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "bench_layout: a buffer of %zu bytes exceeds the device's allocation "
                            "limit (%llu bytes); use fewer chains",
                            bytes, (unsigned long long)ctx->info.max_alloc);
    cl_mem_flags fl = CL_MEM_READ_WRITE | (host ? CL_MEM_COPY_HOST_PTR : 0);
    GPDM_CL_TRY_PAR(*m = clCreateBuffer(ctx->context, fl, bytes ? bytes : 8, (void *)host, &rc),
                    rc);
fail:
    return status;
}

static void relbufs(cl_mem *b, int n)
{
    for (int i = 0; i < n; i++)
        if (b[i]) clReleaseMemObject(b[i]), b[i] = NULL;
}

static int readbuf(gpdm_cl_ctx *ctx, cl_mem m, size_t bytes, void *host, gpdm_err *err)
{
    int status = GPDM_OK;
    GPDM_CL_TRY(clEnqueueReadBuffer(ctx->queue, m, CL_TRUE, 0, bytes, host, 0, NULL, NULL));
fail:
    return status;
}

/* Fills a buffer of doubles with NaN, so that a kernel that leaves an output unwritten
 * fails the check. */
static int fill_nan(gpdm_cl_ctx *ctx, cl_mem m, size_t bytes, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_double v = NAN;
    GPDM_CL_TRY(clEnqueueFillBuffer(ctx->queue, m, &v, sizeof v, 0, bytes, 0, NULL, NULL));
    GPDM_CL_TRY(clFinish(ctx->queue));
fail:
    return status;
}

static int launch_new(cl_program prog, const char *name, ls_launch *L, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int rc;
    memset(L, 0, sizeof *L);
    GPDM_CL_TRY_PAR(L->k = clCreateKernel(prog, name, &rc), rc);
fail:
    return status;
}

static void launch_free(ls_launch *L, int n)
{
    for (int i = 0; i < n; i++)
        if (L[i].k) clReleaseKernel(L[i].k), L[i].k = NULL;
}

/* 1-D sizes: global n (rounded up to lws when lws > 0). */
static void launch_1d(ls_launch *L, size_t n, size_t lws)
{
    L->dim = 1;
    L->g[0] = lws ? (n + lws - 1) / lws * lws : n;
    L->l[0] = lws;
}

/* One timed unit: up to two launches, and (untimed, before each run) a copy of rbytes from
 * rsrc to rdst when rsrc is not NULL (the in-place factorisation's pristine input). */
typedef struct ls_case {
    ls_launch L[2];
    int nl;
    cl_mem rsrc, rdst;
    size_t rbytes;
} ls_case;

static void cases_free(ls_case *cs, int n)
{
    for (int i = 0; i < n; i++) launch_free(cs[i].L, 2);
}

/* One run of c: *t its wall time (enqueue + clFinish of the launches). */
static int case_run(gpdm_cl_ctx *ctx, const ls_case *c, double *t, gpdm_err *err)
{
    int status = GPDM_OK;
    if (c->rsrc) {
        GPDM_CL_TRY(clEnqueueCopyBuffer(ctx->queue, c->rsrc, c->rdst, 0, 0, c->rbytes, 0, NULL,
                                        NULL));
        GPDM_CL_TRY(clFinish(ctx->queue));
    }
    const double t0 = gpdm_bench_now();
    for (int i = 0; i < c->nl; i++)
        GPDM_CL_TRY(clEnqueueNDRangeKernel(ctx->queue, c->L[i].k, c->L[i].dim, NULL, c->L[i].g,
                                           c->L[i].l[0] ? c->L[i].l : NULL, 0, NULL, NULL));
    GPDM_CL_TRY(clFinish(ctx->queue));
    *t = gpdm_bench_now() - t0;
fail:
    return status;
}

/* warm + reps rounds; each round runs every case once, in order (round robin, so that a
 * change of the machine's load affects all layouts alike). st[i] gets case i's statistics
 * over the timed rounds. */
static int cases_time(gpdm_cl_ctx *ctx, const ls_case *cs, int n, int warm, int reps,
                      gpdm_bench_stats *st, gpdm_err *err)
{
    int status = GPDM_OK;
    double *smp = malloc((size_t)n * reps * sizeof *smp), t;
    if (!smp) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    for (int r = 0; r < warm + reps; r++)
        for (int i = 0; i < n; i++) {
            if ((status = case_run(ctx, &cs[i], &t, err))) goto fail;
            if (r >= warm) smp[(size_t)i * reps + r - warm] = t;
        }
    for (int i = 0; i < n; i++) gpdm_bench_stats_compute(smp + (size_t)i * reps, reps, &st[i]);
fail:
    free(smp);
    return status;
}

/* A transpose launch (ls_to_il / ls_from_il) of C = 8 G chains of En elements. */
static int xpose_new(cl_program prog, const char *name, cl_int En, cl_int G, cl_mem src,
                     cl_mem dst, ls_launch *L, gpdm_err *err)
{
    int status = launch_new(prog, name, L, err);
    if (status) return status;
    GPDM_CL_TRY(clSetKernelArg(L->k, 0, sizeof En, &En));
    GPDM_CL_TRY(clSetKernelArg(L->k, 1, sizeof G, &G));
    GPDM_CL_TRY(clSetKernelArg(L->k, 2, sizeof src, &src));
    GPDM_CL_TRY(clSetKernelArg(L->k, 3, sizeof dst, &dst));
    L->dim = 2;
    L->g[0] = ((size_t)En + 7) / 8;
    L->g[1] = (size_t)G;
fail:
    return status;
}

/* The row "(1) + transposes": medians (and minima) of rows il, in, out added. */
static void sum_row(ls_row *t, const ls_row *il, const ls_row *in, const ls_row *out)
{
    *t = *il;
    t->id = "il8+xpose", t->layout = "(1) + transposes in and out", t->kernel = "-";
    t->st.median = il->st.median + in->st.median + out->st.median;
    t->st.min = il->st.min + in->st.min + out->st.min;
    t->st.q1 = t->st.q3 = t->st.iqr = NAN;
    t->diff = -1;
}

/* ---- output -------------------------------------------------------------------------------- */

static void print_rows(FILE *out, int csv, const char *op, const ls_data *d, const ls_row *rows,
                       int n, int ref, double peak)
{
    const double tref = rows[ref].st.median;
    fprintf(out, "%-40s %-12s %10s %9s %11s %8s %7s %12s\n", "layout", "kernel", "median ms",
            "IQR ms", "GFLOP/s", "of peak", "vs (2)", "max rel diff");
    for (int i = 0; i < n; i++) {
        const ls_row *r = &rows[i];
        const double md = r->st.median, g = r->flop > 0 ? 1e-9 * r->flop / md : NAN;
        char gs[32], ps[32], ds[32];
        if (r->flop > 0) {
            snprintf(gs, sizeof gs, "%9.2f", g);
            if (isfinite(peak))
                snprintf(ps, sizeof ps, "%7.1f%%", 100.0 * g / peak);
            else
                snprintf(ps, sizeof ps, "%s", "-");
        } else if (r->bytes > 0) {
            snprintf(gs, sizeof gs, "%6.2f GB/s", 1e-9 * r->bytes / md);
            snprintf(ps, sizeof ps, "%s", "");
        } else {
            snprintf(gs, sizeof gs, "%s", "");
            snprintf(ps, sizeof ps, "%s", "");
        }
        if (r->diff >= 0)
            snprintf(ds, sizeof ds, "%12.2e%s", r->diff, !(r->diff <= LS_TOL) ? " FAIL" : "");
        else
            snprintf(ds, sizeof ds, "%s", "");
        char vs[32] = "-";
        if (r->flop > 0) snprintf(vs, sizeof vs, "%.2f", tref / md);
        fprintf(out, "%-40s %-12s %10.3f %9.3f %11s %8s %7s %s\n", r->layout, r->kernel,
                1e3 * md, 1e3 * r->st.iqr, gs, ps, vs, ds);
        if (csv)
            gpdm_bench_csv_row(stdout,
                               "%s,%d,%d,%d,%d,%s,%s,%d,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,"
                               "%.4f,%.3f,%.5f,%.4f,%.3g",
                               op, d->C, d->np, d->nd, d->q, r->id, r->kernel, r->st.n,
                               1e3 * r->st.min, 1e3 * md, 1e3 * r->st.q1, 1e3 * r->st.q3,
                               1e3 * r->st.iqr, 1e-6 * r->flop, r->flop > 0 ? g : 0.0,
                               r->bytes > 0 ? 1e-9 * r->bytes / md : 0.0, peak,
                               r->flop > 0 ? g / peak : 0.0, r->flop > 0 ? tref / md : 0.0,
                               r->diff);
    }
    if (csv) fflush(stdout);
}

/* ---- (a) Cholesky + solve + log-det --------------------------------------------------------- */

static int bench_chol(gpdm_cl_ctx *ctx, cl_program prog, const ls_opts *o, const ls_data *d,
                      double peak, FILE *out, double *worst, gpdm_err *err)
{
    int status = GPDM_OK;
    const int C = d->C, np = d->np, q = d->q, G = C / 8;
    const size_t nS = (size_t)np * np, nB = (size_t)np * q;
    const size_t bS = nS * C * sizeof(double), bB = nB * C * sizeof(double);
    const size_t bC = (size_t)C * sizeof(double);
    double *S0 = calloc(1, bS), *S0i = malloc(bS), *Lr = malloc(bS), *Rh = calloc(1, bB),
           *Rhi = malloc(bB), *Br = malloc(bB), *ldr = malloc(bC), *Er = malloc(bC);
    double *got = malloc(bS), *goti = malloc(bS), *gB = malloc(bB), *gBi = malloc(bB),
           *gld = malloc(bC), *gE = malloc(bC), *tmp = malloc(nB * sizeof(double));
    cl_mem b[10] = {NULL};
    ls_case cases[7];
    ls_row rows[9];
    int nr = 0;
    memset(cases, 0, sizeof cases);
    if (!S0 || !S0i || !Lr || !Rh || !Rhi || !Br || !ldr || !Er || !got || !goti || !gB ||
        !gBi || !gld || !gE || !tmp) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "bench_layout: out of memory (chol, C %d)", C);
        goto fail;
    }
    /* S_c = RBF Gram matrix of the chain's points + 0.05 I, R uniform */
    unsigned long long s = o->seed + 17;
    for (int c = 0; c < C; c++) {
        double *Sc = S0 + (size_t)c * nS;
        const double *u = d->Uh + (size_t)c * np * 2 * q;
        for (int j = 0; j < np; j++)
            for (int i = 0; i < np; i++) {
                double r2 = 0.0;
                for (int k = 0; k < 2 * q; k++) {
                    const double df = u[(size_t)i * 2 * q + k] - u[(size_t)j * 2 * q + k];
                    r2 += df * df;
                }
                Sc[i + (size_t)j * np] = exp(-0.5 * r2) + (i == j ? 0.05 : 0.0);
            }
    }
    for (size_t i = 0; i < nB * C; i++) Rh[i] = gpdm_bench_urand(&s);
    host_to_il(nS, C, S0, S0i);
    host_to_il(nB, C, Rh, Rhi);
    /* reference: LAPACKE per chain (B column-major np x q in tmp) */
    memcpy(Lr, S0, bS);
    for (int c = 0; c < C; c++) {
        double *Lc = Lr + (size_t)c * nS;
        const double *Rc = Rh + (size_t)c * nB;
        double *Bc = Br + (size_t)c * nB;
        if (LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'L', np, Lc, np) != 0) {
            status = gpdm_err_set(err, GPDM_ERR_NUMERIC, "bench_layout: dpotrf failed, chain %d",
                                  c);
            goto fail;
        }
        double ld = 0.0, tr = 0.0;
        for (int j = 0; j < np; j++) ld += 2.0 * log(Lc[j + (size_t)j * np]);
        for (int i = 0; i < np; i++)
            for (int k = 0; k < q; k++) tmp[i + (size_t)k * np] = Rc[i * q + k];
        LAPACKE_dpotrs(LAPACK_COL_MAJOR, 'L', np, q, Lc, np, tmp, np);
        for (int i = 0; i < np; i++)
            for (int k = 0; k < q; k++) Bc[i * q + k] = tmp[i + (size_t)k * np];
        for (size_t i = 0; i < nB; i++) tr += Rc[i] * Bc[i];
        ldr[c] = ld;
        Er[c] = 0.5 * q * ld + 0.5 * tr;
    }
    /* device buffers: pristine and work S (per chain, interleaved), R, B (both), ld, E */
    cl_mem *dS0 = &b[0], *dS = &b[1], *dS0i = &b[2], *dSi = &b[3], *dR = &b[4], *dRi = &b[5],
           *dB = &b[6], *dBi = &b[7], *dld = &b[8], *dE = &b[9];
    if ((status = mkbuf(ctx, dS0, bS, S0, err)) || (status = mkbuf(ctx, dS, bS, S0, err)) ||
        (status = mkbuf(ctx, dS0i, bS, S0i, err)) || (status = mkbuf(ctx, dSi, bS, S0i, err)) ||
        (status = mkbuf(ctx, dR, bB, Rh, err)) || (status = mkbuf(ctx, dRi, bB, Rhi, err)) ||
        (status = mkbuf(ctx, dB, bB, NULL, err)) || (status = mkbuf(ctx, dBi, bB, NULL, err)) ||
        (status = mkbuf(ctx, dld, bC, NULL, err)) || (status = mkbuf(ctx, dE, bC, NULL, err)))
        goto fail;
    const double flop =
        (double)C * (np * (double)np * np / 3.0 + np * (double)np / 2.0 + np / 6.0 +
                     2.0 * q * np * (double)np + np + 2.0 * np * q);
    const cl_int cnp = np, cC = C, cG = G;
    static const struct {
        const char *id, *layout, *kernel;
        int il, wg;
    } lay[] = {{"il8", "(1) interleaved double8 x 8 chains", "ls_chol_il8", 1, 0},
               {"v8", "(2) per chain, double8 data (prod)", "ls_chol_v8", 0, 0},
               {"pc1", "(3) per chain, scalar", "ls_chol_pc1", 0, 0},
               {"il1", "(3i) per chain, scalar, interleaved", "ls_chol_il1", 1, 0},
               {"wg", "(4) work-group per chain, barriers", "ls_chol_wg", 0, 1}};
    enum { NL = sizeof lay / sizeof lay[0], XIN = NL, XOUT = NL + 1, NCASE = NL + 2 };
    for (int li = 0; li < NL; li++) {
        ls_case *cs = &cases[li];
        ls_launch *k = &cs->L[0];
        if ((status = launch_new(prog, lay[li].kernel, k, err))) goto fail;
        cl_mem S = lay[li].il ? *dSi : *dS, R = lay[li].il ? *dRi : *dR;
        cl_mem B = lay[li].il ? *dBi : *dB;
        cs->nl = 1;
        cs->rsrc = lay[li].il ? *dS0i : *dS0, cs->rdst = S, cs->rbytes = bS;
        ARG(k->k, 0, cnp);
        if (lay[li].wg) {
            ARG(k->k, 1, S);
            ARG(k->k, 2, R);
            ARG(k->k, 3, B);
            ARG(k->k, 4, *dld);
            ARG(k->k, 5, *dE);
            GPDM_CL_TRY(clSetKernelArg(k->k, 6, (size_t)np * sizeof(double), NULL));
            k->dim = 1;
            k->g[0] = (size_t)C * o->wg;
            k->l[0] = (size_t)o->wg;
        } else {
            if (li == 0)
                ARG(k->k, 1, cG);
            else
                ARG(k->k, 1, cC);
            ARG(k->k, 2, S);
            ARG(k->k, 3, R);
            ARG(k->k, 4, B);
            ARG(k->k, 5, *dld);
            ARG(k->k, 6, *dE);
            launch_1d(k, li == 0 ? (size_t)G : (size_t)C, (size_t)o->lws);
        }
    }
    /* conversions: S, R -> interleaved (into the work buffers: the layouts restore S from
     * the pristine copy, and R's copy is the same values); L, B -> per chain */
    ls_launch *xi = cases[XIN].L, *xo = cases[XOUT].L;
    const cl_int eS = (cl_int)nS, eB = (cl_int)nB;
    if ((status = xpose_new(prog, "ls_to_il", eS, cG, *dS0, *dSi, &xi[0], err)) ||
        (status = xpose_new(prog, "ls_to_il", eB, cG, *dR, *dRi, &xi[1], err)) ||
        (status = xpose_new(prog, "ls_from_il", eS, cG, *dSi, *dS, &xo[0], err)) ||
        (status = xpose_new(prog, "ls_from_il", eB, cG, *dBi, *dB, &xo[1], err)))
        goto fail;
    cases[XIN].nl = cases[XOUT].nl = 2;
    gpdm_bench_stats st[NCASE];
    if ((status = cases_time(ctx, cases, NCASE, o->warm, o->reps, st, err))) goto fail;
    /* checks: one more run of each layout on NaN-filled outputs */
    double t;
    for (int li = 0; li < NL; li++) {
        const int il = lay[li].il;
        cl_mem S = il ? *dSi : *dS, B = il ? *dBi : *dB;
        if ((status = fill_nan(ctx, B, bB, err)) || (status = fill_nan(ctx, *dld, bC, err)) ||
            (status = fill_nan(ctx, *dE, bC, err)) ||
            (status = case_run(ctx, &cases[li], &t, err)) ||
            (status = readbuf(ctx, S, bS, il ? goti : got, err)) ||
            (status = readbuf(ctx, B, bB, il ? gBi : gB, err)) ||
            (status = readbuf(ctx, *dld, bC, gld, err)) ||
            (status = readbuf(ctx, *dE, bC, gE, err)))
            goto fail;
        if (il) {
            host_from_il(nS, C, goti, got);
            host_from_il(nB, C, gBi, gB);
        }
        ls_row *r = &rows[nr++];
        r->id = lay[li].id, r->layout = lay[li].layout, r->kernel = lay[li].kernel;
        r->st = st[li], r->flop = flop, r->bytes = 0;
        r->diff = max_of(max_of(rel_diff(C, nS, np, got, Lr), rel_diff(C, nB, 0, gB, Br)),
                         max_of(rel_diff(C, 1, 0, gld, ldr), rel_diff(C, 1, 0, gE, Er)));
        *worst = max_of(*worst, r->diff);
    }
    /* gBi holds (3i)'s B (interleaved), which dBi still has */
    ls_row *r = &rows[nr++];
    r->id = "xpose_in", r->layout = "    transpose in  (S, R -> il)", r->kernel = "ls_to_il";
    r->st = st[XIN], r->flop = 0, r->bytes = 2.0 * (double)(bS + bB);
    if ((status = case_run(ctx, &cases[XIN], &t, err)) ||
        (status = readbuf(ctx, *dSi, bS, goti, err)) || (status = readbuf(ctx, *dRi, bB, gB, err)))
        goto fail;
    r->diff = memcmp(goti, S0i, bS) || memcmp(gB, Rhi, bB) ? INFINITY : 0.0;
    *worst = max_of(*worst, r->diff);
    r = &rows[nr++];
    r->id = "xpose_out", r->layout = "    transpose out (L, B -> per chain)";
    r->kernel = "ls_from_il", r->st = st[XOUT], r->flop = 0, r->bytes = 2.0 * (double)(bS + bB);
    if ((status = case_run(ctx, &cases[XOUT], &t, err)) ||
        (status = readbuf(ctx, *dS, bS, got, err)) || (status = readbuf(ctx, *dB, bB, gB, err)))
        goto fail;
    r->diff = memcmp(got, S0, bS) || !il_same(nB, C, gBi, gB) ? INFINITY : 0.0;
    *worst = max_of(*worst, r->diff);
    sum_row(&rows[nr], &rows[0], &rows[nr - 2], &rows[nr - 1]);
    nr++;
    fprintf(out,
            "\n== (a) Cholesky + solve (q = %d) + log-det: C = %d SPD %d x %d matrices, %.4g "
            "GFLOP\n",
            q, C, np, np, 1e-9 * flop);
    print_rows(out, o->csv, "chol", d, rows, nr, 1, peak);
fail:
    cases_free(cases, 7);
    relbufs(b, 10);
    free(S0), free(S0i), free(Lr), free(Rh), free(Rhi), free(Br), free(ldr), free(Er);
    free(got), free(goti), free(gB), free(gBi), free(gld), free(gE), free(tmp);
    return status;
}

/* ---- (b) RBF kernel rows x A ---------------------------------------------------------------- */

static int bench_rows(gpdm_cl_ctx *ctx, cl_program prog, const ls_opts *o, const ls_data *d,
                      double peak, FILE *out, double *worst, gpdm_err *err)
{
    int status = GPDM_OK;
    const int C = d->C, np = d->np, nd = d->nd, q = d->q, q2 = 2 * q, G = C / 8;
    const size_t CM = (size_t)C * np, P = ((size_t)nd + 7) / 8;
    const size_t eK = (size_t)np * nd, eR = (size_t)np * q, eU = (size_t)np * q2;
    const size_t bK = eK * C * sizeof(double), bR = eR * C * sizeof(double);
    const size_t bU = eU * C * sizeof(double);
    double *Kr = malloc(bK), *Rr = malloc(bR), *Uhi = malloc(bU), *gK = malloc(bK),
           *gKi = malloc(bK), *gR = malloc(bR), *gRi = malloc(bR), *gU = malloc(bU);
    cl_mem b[11] = {NULL};
    ls_case cases[6];
    ls_row rows[8];
    int nr = 0;
    memset(cases, 0, sizeof cases);
    if (!Kr || !Rr || !Uhi || !gK || !gKi || !gR || !gRi || !gU) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "bench_layout: out of memory (rows, C %d)", C);
        goto fail;
    }
    const double a1 = 1.0, a2 = 1.0, ha2 = 0.5 * a2;
    for (size_t cm = 0; cm < CM; cm++) { /* reference, plain C */
        const double *u = d->Uh + cm * q2;
        double acc[8] = {0};
        for (int i = 0; i < nd; i++) {
            double r2 = 0.0;
            for (int k = 0; k < q2; k++) {
                const double df = d->U[i + (size_t)k * nd] - u[k];
                r2 += df * df;
            }
            const double kv = a1 * exp(-ha2 * r2);
            Kr[cm * nd + i] = kv;
            for (int k = 0; k < q; k++) acc[k] += kv * d->A[i + (size_t)k * nd];
        }
        for (int k = 0; k < q; k++) Rr[cm * q + k] = acc[k];
    }
    host_to_il(eU, C, d->Uh, Uhi);
    cl_mem *dU = &b[0], *dA = &b[1], *dUp = &b[2], *dAp = &b[3], *dUh = &b[4], *dUhi = &b[5],
           *dK = &b[6], *dKi = &b[7], *dR = &b[8], *dRi = &b[9];
    if ((status = mkbuf(ctx, dU, (size_t)nd * q2 * sizeof(double), d->U, err)) ||
        (status = mkbuf(ctx, dA, (size_t)nd * q * sizeof(double), d->A, err)) ||
        (status = mkbuf(ctx, dUp, P * 8 * q2 * sizeof(double), d->Up, err)) ||
        (status = mkbuf(ctx, dAp, P * 8 * q * sizeof(double), d->Ap, err)) ||
        (status = mkbuf(ctx, dUh, bU, d->Uh, err)) || (status = mkbuf(ctx, dUhi, bU, Uhi, err)) ||
        (status = mkbuf(ctx, dK, bK, NULL, err)) || (status = mkbuf(ctx, dKi, bK, NULL, err)) ||
        (status = mkbuf(ctx, dR, bR, NULL, err)) || (status = mkbuf(ctx, dRi, bR, NULL, err)))
        goto fail;
    const double flop = (double)CM * nd * (8.0 * q + 3.0);
    const cl_int cnd = nd, cCM = (cl_int)CM, cGM = G * np, cG = G;
    static const struct {
        const char *id, *layout, *kernel;
        int il, packed;
    } lay[] = {{"il8", "(1) interleaved double8 x 8 chains", "ls_rows_il8", 1, 0},
               {"v8", "(2) per column, double8 data (prod)", "ls_rows_v8", 0, 1},
               {"pc1", "(3) per column, scalar", "ls_rows_pc1", 0, 0},
               {"il1", "(3i) per column, scalar, interleaved", "ls_rows_il1", 1, 0}};
    enum { NL = sizeof lay / sizeof lay[0], XIN = NL, XOUT = NL + 1, NCASE = NL + 2 };
    for (int li = 0; li < NL; li++) {
        ls_launch *k = &cases[li].L[0];
        if ((status = launch_new(prog, lay[li].kernel, k, err))) goto fail;
        cases[li].nl = 1;
        const int il = lay[li].il;
        cl_mem K = il ? *dKi : *dK, R = il ? *dRi : *dR, Uh = il ? *dUhi : *dUh;
        cl_mem Ux = lay[li].packed ? *dUp : *dU, Ax = lay[li].packed ? *dAp : *dA;
        ARG(k->k, 0, cnd);
        if (il)
            ARG(k->k, 1, cGM);
        else
            ARG(k->k, 1, cCM);
        ARG(k->k, 2, Ux);
        ARG(k->k, 3, Ax);
        ARG(k->k, 4, Uh);
        ARG(k->k, 5, a1);
        ARG(k->k, 6, ha2);
        ARG(k->k, 7, K);
        ARG(k->k, 8, R);
        launch_1d(k, li == 0 ? (size_t)cGM : CM, (size_t)o->lws);
    }
    /* conversions: u -> interleaved (the same values into the layouts' input); K and the
     * A-product -> per column (into (2)/(3)'s outputs) */
    ls_launch *xi = cases[XIN].L, *xo = cases[XOUT].L;
    if ((status = xpose_new(prog, "ls_to_il", (cl_int)eU, cG, *dUh, *dUhi, &xi[0], err)) ||
        (status = xpose_new(prog, "ls_from_il", (cl_int)eK, cG, *dKi, *dK, &xo[0], err)) ||
        (status = xpose_new(prog, "ls_from_il", (cl_int)eR, cG, *dRi, *dR, &xo[1], err)))
        goto fail;
    cases[XIN].nl = 1;
    cases[XOUT].nl = 2;
    gpdm_bench_stats st[NCASE];
    if ((status = cases_time(ctx, cases, NCASE, o->warm, o->reps, st, err))) goto fail;
    double t;
    for (int li = 0; li < NL; li++) {
        const int il = lay[li].il;
        cl_mem K = il ? *dKi : *dK, R = il ? *dRi : *dR;
        if ((status = fill_nan(ctx, K, bK, err)) || (status = fill_nan(ctx, R, bR, err)) ||
            (status = case_run(ctx, &cases[li], &t, err)) ||
            (status = readbuf(ctx, K, bK, il ? gKi : gK, err)) ||
            (status = readbuf(ctx, R, bR, il ? gRi : gR, err)))
            goto fail;
        if (il) {
            host_from_il(eK, C, gKi, gK);
            host_from_il(eR, C, gRi, gR);
        }
        ls_row *r = &rows[nr++];
        r->id = lay[li].id, r->layout = lay[li].layout, r->kernel = lay[li].kernel;
        r->st = st[li], r->flop = flop, r->bytes = 0;
        r->diff = max_of(rel_diff(C, eK, 0, gK, Kr), rel_diff(C, eR, 0, gR, Rr));
        *worst = max_of(*worst, r->diff);
    }
    /* gKi, gRi hold (3i)'s results (interleaved), which dKi, dRi still have */
    ls_row *r = &rows[nr++];
    r->id = "xpose_in", r->layout = "    transpose in  (u -> il)", r->kernel = "ls_to_il";
    r->st = st[XIN], r->flop = 0, r->bytes = 2.0 * (double)bU;
    if ((status = case_run(ctx, &cases[XIN], &t, err)) ||
        (status = readbuf(ctx, *dUhi, bU, gU, err)))
        goto fail;
    r->diff = memcmp(gU, Uhi, bU) ? INFINITY : 0.0;
    *worst = max_of(*worst, r->diff);
    r = &rows[nr++];
    r->id = "xpose_out", r->layout = "    transpose out (K, KA -> per column)";
    r->kernel = "ls_from_il", r->st = st[XOUT], r->flop = 0, r->bytes = 2.0 * (double)(bK + bR);
    if ((status = case_run(ctx, &cases[XOUT], &t, err)) ||
        (status = readbuf(ctx, *dK, bK, gK, err)) || (status = readbuf(ctx, *dR, bR, gR, err)))
        goto fail;
    r->diff = !il_same(eK, C, gKi, gK) || !il_same(eR, C, gRi, gR) ? INFINITY : 0.0;
    *worst = max_of(*worst, r->diff);
    sum_row(&rows[nr], &rows[0], &rows[nr - 2], &rows[nr - 1]);
    nr++;
    fprintf(out,
            "\n== (b) RBF rows x A: C np = %d x %d = %zu points x N_d = %d training pairs "
            "(2q = %d), %.4g GFLOP\n",
            C, np, CM, nd, q2, 1e-9 * flop);
    print_rows(out, o->csv, "rows", d, rows, nr, 1, peak);
fail:
    cases_free(cases, 6);
    relbufs(b, 11);
    free(Kr), free(Rr), free(Uhi), free(gK), free(gKi), free(gR), free(gRi), free(gU);
    return status;
}

/* ---- main ---------------------------------------------------------------------------------- */

static void loadavg(FILE *out, const char *when)
{
    char buf[128] = "?";
    FILE *f = fopen("/proc/loadavg", "r");
    if (f) {
        if (!fgets(buf, sizeof buf, f)) snprintf(buf, sizeof buf, "?");
        fclose(f);
    }
    buf[strcspn(buf, "\n")] = '\0';
    fprintf(out, "# load average %s: %s\n", when, buf);
}

static int parse_args(int argc, char **argv, ls_opts *o)
{
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        long lv;
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            usage(stdout);
            exit(0);
        } else if (!strcmp(a, "--csv")) {
            o->csv = 1;
        } else if (!strcmp(a, "--no-dgemm")) {
            o->dgemm = 0;
        } else if (!strcmp(a, "--device") && v) {
            o->device = v, i++;
        } else if (!strcmp(a, "--C") && v) {
            char buf[256], *save = NULL;
            snprintf(buf, sizeof buf, "%s", v);
            o->nC = 0;
            for (char *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
                if (o->nC >= LS_MAXC || !gpdm_parse_int(t, &lv) || lv < 8 || lv % 8 ||
                    lv > 65536)
                    return -1;
                o->Cs[o->nC++] = (int)lv;
            }
            if (o->nC < 1) return -1;
            i++;
        } else if (!strcmp(a, "--ops") && v) {
            char buf[64], *save = NULL;
            snprintf(buf, sizeof buf, "%s", v);
            o->do_chol = o->do_rows = 0;
            for (char *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
                if (!strcmp(t, "chol")) o->do_chol = 1;
                else if (!strcmp(t, "rows")) o->do_rows = 1;
                else return -1;
            }
            i++;
        } else if ((!strcmp(a, "--np") || !strcmp(a, "--nd") || !strcmp(a, "--q") ||
                    !strcmp(a, "--reps") || !strcmp(a, "--warmup") || !strcmp(a, "--lws") ||
                    !strcmp(a, "--wg") || !strcmp(a, "--seed")) &&
                   v) {
            if (!gpdm_parse_int(v, &lv) || lv < 0 || lv > 100000) return -1;
            if (!strcmp(a, "--np")) o->np = (int)lv;
            else if (!strcmp(a, "--nd")) o->nd = (int)lv;
            else if (!strcmp(a, "--q")) o->q = (int)lv;
            else if (!strcmp(a, "--reps")) o->reps = (int)lv;
            else if (!strcmp(a, "--warmup")) o->warm = (int)lv;
            else if (!strcmp(a, "--lws")) o->lws = (int)lv;
            else if (!strcmp(a, "--wg")) o->wg = (int)lv;
            else o->seed = (unsigned long long)lv;
            i++;
        } else {
            return -1;
        }
    }
    if (o->np < 2 || o->nd < 1 || o->q < 1 || o->q > 8 || o->reps < 1 ||
        o->reps > LS_MAXREPS || o->wg < 1 || (o->wg & (o->wg - 1)) || o->lws > 4096 ||
        (!o->do_chol && !o->do_rows))
        return -1;
    return 0;
}

int main(int argc, char **argv)
{
    ls_opts o = {.Cs = {64, 256, 1024}, .nC = 3, .np = 118, .nd = 314, .q = 3, .reps = 5,
                 .warm = 1, .lws = 0, .wg = 64, .csv = 0, .dgemm = 1, .do_chol = 1,
                 .do_rows = 1, .seed = 1, .device = NULL};
    if (parse_args(argc, argv, &o)) {
        usage(stderr);
        return 2;
    }
    FILE *out = o.csv ? stderr : stdout;
    gpdm_err err = {0};
    gpdm_cl_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    if (gpdm_cl_ctx_init(&ctx, o.device, &err)) {
        fprintf(stderr, "bench_layout: %s\n", err.msg);
        return 1;
    }
    char defines[64];
    snprintf(defines, sizeof defines, "LS_Q=%d LS_WG=%d", o.q, o.wg);
    cl_program prog = NULL;
    if (gpdm_cl_program_get(&ctx, "layout_study.cl", defines, &prog, &err)) {
        fprintf(stderr, "bench_layout: %s\n", err.msg);
        gpdm_cl_ctx_free(&ctx);
        return 1;
    }
    gpdm_bench_banner(out, NULL);
    fprintf(out, "# device: %s (%s; %s), %u compute units\n", ctx.info.name, ctx.platform_name,
            ctx.info.version, ctx.info.compute_units);
    loadavg(out, "before");
    const double peak = o.dgemm ? gpdm_bench_dgemm_gflops(1024, 3) : NAN;
    fprintf(out, "# ceiling: cblas_dgemm 1024^3 = %.2f GFLOP/s (best of 3)\n", peak);
    fprintf(out, "# np %d, N_d %d, q %d; %d warm-up + %d timed repeats; local size %s; "
                 "work-group (4) %d\n",
            o.np, o.nd, o.q, o.warm, o.reps, o.lws ? "--lws" : "NULL (runtime)", o.wg);
    if (o.lws) fprintf(out, "# --lws %d\n", o.lws);
    if (o.csv) {
        static const char *const cols[] = {
            "op",     "C",         "np",    "nd",    "q",     "layout", "kernel",
            "reps",   "min_ms",    "median_ms",     "q1_ms", "q3_ms",  "iqr_ms",
            "mflop",  "gflops",    "gbytes_per_s",  "dgemm_gflops", "frac_peak",
            "speed_vs_v8", "max_rel_diff"};
        gpdm_bench_csv_header(stdout, cols, (int)(sizeof cols / sizeof cols[0]));
    }
    int status = 0;
    double worst = 0.0;
    for (int ci = 0; ci < o.nC && !status; ci++) {
        ls_data d;
        if (data_init(&d, o.Cs[ci], o.np, o.nd, o.q, o.seed)) {
            fprintf(stderr, "bench_layout: out of memory (C %d)\n", o.Cs[ci]);
            status = 1;
            break;
        }
        if (o.do_chol && bench_chol(&ctx, prog, &o, &d, peak, out, &worst, &err)) {
            fprintf(stderr, "bench_layout: chol, C %d: %s\n", d.C, err.msg);
            status = 1;
        }
        if (!status && o.do_rows && bench_rows(&ctx, prog, &o, &d, peak, out, &worst, &err)) {
            fprintf(stderr, "bench_layout: rows, C %d: %s\n", d.C, err.msg);
            status = 1;
        }
        data_free(&d);
    }
    loadavg(out, "after");
    gpdm_cl_ctx_free(&ctx);
    if (!status && !(worst <= LS_TOL)) {
        fprintf(stderr, "bench_layout: a layout's result differs from the host reference by "
                        "%.3g (> %.0e)\n",
                worst, LS_TOL);
        status = 3;
    }
    return status;
}
