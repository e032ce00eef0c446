/* test_gen_energy_cl: the OpenCL trajectory energy provider (gen_cl.h) against the scalar
 * reference gpdm_dyn_energy_batch (gen_dyn.h), both forms (joint, markov).
 *
 * Models: seeded smooth random latents (a sum of sinusoids per coordinate, as
 * test_gen_energy.c), N = 20..80, 1 and 2 sequences, q = 1, 2, 3, two hyperparameter sets.
 * Batches: C in {1, 7, 256} and T in {3, 4, 7, 37, 120} (T = 120 and 37 with few chains,
 * C = 256 with T = 4 or 7); trajectories are the mean prediction from training frames plus
 * seeded noise, a different start and noise level per chain. None of the sizes is a
 * multiple of the work-group sizes (64, 16).
 *
 * Tolerances (fp64): |E_cl - E_ref| <= 1e-10 |E_ref| per chain; every gradient component
 * |g_cl - g_ref| <= 1e-10 (|g_ref| + max_k |g_ref,k|), the max over the chain's components.
 * The worst errors are printed.
 * Failures: a chain with huge x (1e160: the linear kernel overflows, S is not finite) or a
 * NaN gets E = +Inf and a zero gradient, the reference fails the same chain, and every other
 * chain's E and gradient are bit-identical to the evaluation without the bad chain.
 * Determinism: evaluating twice gives bit-identical results.
 * No per-evaluation allocation / blocking: this test interposes clCreateBuffer,
 * clCreateSubBuffer, clCreateProgramWithSource, clBuildProgram, clCreateKernel,
 * clCreateUserEvent, clFinish and clWaitForEvents (its definitions win over libOpenCL's for
 * the statically linked library; the real ones come from dlsym(RTLD_NEXT)) and checks that
 * enqueue (called directly on device buffers, the HMC driver's way) creates nothing, waits
 * for nothing and requests no event; eval creates nothing either.
 * Bad arguments are refused. Exit 77 (skip) without an OpenCL fp64 device. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <CL/cl.h>

#include "cl/cl_util.h"
#include "cl/gen_cl.h"
#include "gen/gen_dyn.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

/* ---- counting interposers -------------------------------------------------------------- */
static long n_create, n_wait, n_event;
#define REAL_FN(type, name) ((type)dlsym(RTLD_NEXT, name))

typedef cl_mem (*create_buffer_fn)(cl_context, cl_mem_flags, size_t, void *, cl_int *);
cl_mem CL_API_CALL clCreateBuffer(cl_context c, cl_mem_flags f, size_t n, void *h, cl_int *e)
{
    static create_buffer_fn real;
    if (!real) real = REAL_FN(create_buffer_fn, "clCreateBuffer");
    n_create++;
    return real(c, f, n, h, e);
}

typedef cl_mem (*create_sub_fn)(cl_mem, cl_mem_flags, cl_buffer_create_type, const void *,
                                cl_int *);
cl_mem CL_API_CALL clCreateSubBuffer(cl_mem m, cl_mem_flags f, cl_buffer_create_type t,
                                     const void *i, cl_int *e)
{
    static create_sub_fn real;
    if (!real) real = REAL_FN(create_sub_fn, "clCreateSubBuffer");
    n_create++;
    return real(m, f, t, i, e);
}

typedef cl_program (*create_prog_fn)(cl_context, cl_uint, const char **, const size_t *,
                                     cl_int *);
cl_program CL_API_CALL clCreateProgramWithSource(cl_context c, cl_uint n, const char **s,
                                                 const size_t *l, cl_int *e)
{
    static create_prog_fn real;
    if (!real) real = REAL_FN(create_prog_fn, "clCreateProgramWithSource");
    n_create++;
    return real(c, n, s, l, e);
}

typedef cl_int (*build_fn)(cl_program, cl_uint, const cl_device_id *, const char *,
                           void(CL_CALLBACK *)(cl_program, void *), void *);
cl_int CL_API_CALL clBuildProgram(cl_program p, cl_uint n, const cl_device_id *d, const char *o,
                                  void(CL_CALLBACK *cb)(cl_program, void *), void *u)
{
    static build_fn real;
    if (!real) real = REAL_FN(build_fn, "clBuildProgram");
    n_create++;
    return real(p, n, d, o, cb, u);
}

typedef cl_kernel (*create_kernel_fn)(cl_program, const char *, cl_int *);
cl_kernel CL_API_CALL clCreateKernel(cl_program p, const char *name, cl_int *e)
{
    static create_kernel_fn real;
    if (!real) real = REAL_FN(create_kernel_fn, "clCreateKernel");
    n_create++;
    return real(p, name, e);
}

typedef cl_event (*user_event_fn)(cl_context, cl_int *);
cl_event CL_API_CALL clCreateUserEvent(cl_context c, cl_int *e)
{
    static user_event_fn real;
    if (!real) real = REAL_FN(user_event_fn, "clCreateUserEvent");
    n_create++;
    return real(c, e);
}

typedef cl_int (*finish_fn)(cl_command_queue);
cl_int CL_API_CALL clFinish(cl_command_queue q)
{
    static finish_fn real;
    if (!real) real = REAL_FN(finish_fn, "clFinish");
    n_wait++;
    return real(q);
}

typedef cl_int (*wait_fn)(cl_uint, const cl_event *);
cl_int CL_API_CALL clWaitForEvents(cl_uint n, const cl_event *l)
{
    static wait_fn real;
    if (!real) real = REAL_FN(wait_fn, "clWaitForEvents");
    n_wait++;
    return real(n, l);
}

typedef cl_int (*ndrange_fn)(cl_command_queue, cl_kernel, cl_uint, const size_t *,
                             const size_t *, const size_t *, cl_uint, const cl_event *,
                             cl_event *);
cl_int CL_API_CALL clEnqueueNDRangeKernel(cl_command_queue q, cl_kernel k, cl_uint dim,
                                          const size_t *off, const size_t *g, const size_t *l,
                                          cl_uint ne, const cl_event *w, cl_event *ev)
{
    static ndrange_fn real;
    if (!real) real = REAL_FN(ndrange_fn, "clEnqueueNDRangeKernel");
    if (ev) n_event++;
    return real(q, k, dim, off, g, l, ne, w, ev);
}

/* ---- models and trajectories --------------------------------------------------------- */
static void smooth_latents(double *X, int N, int q, const int *starts, int S, uint64_t *rs)
{
    for (int s = 0; s < S; s++) {
        int end = s + 1 < S ? starts[s + 1] : N;
        for (int d = 0; d < q; d++) {
            double amp[3], om[3], ph[3];
            for (int j = 0; j < 3; j++) {
                amp[j] = (0.3 + 0.5 * fabs(test_urand(rs))) / (j + 1);
                om[j] = (j + 1) * (0.25 + 0.1 * test_urand(rs));
                ph[j] = 3.0 * test_urand(rs);
            }
            for (int t = starts[s]; t < end; t++) {
                double v = 0.005 * test_urand(rs);
                for (int j = 0; j < 3; j++) v += amp[j] * sin(om[j] * (t - starts[s]) + ph[j]);
                X[IDX(t, d, N)] = v;
            }
        }
    }
}

typedef struct model {
    int N, q, S, starts[2];
    double *X;
    gpdm_dyn d;
} model;

static int model_make(model *m, int N, int q, int S, const double a[4], uint64_t *rs)
{
    memset(m, 0, sizeof *m);
    m->N = N, m->q = q, m->S = S;
    m->starts[1] = N / 2 + 1;
    m->X = malloc((size_t)N * q * sizeof *m->X);
    smooth_latents(m->X, N, q, m->starts, S, rs);
    gpdm_err err = {0};
    int st = gpdm_dyn_init(&m->d, m->X, N, q, N, m->starts, S, a, &err);
    CHECK(st == GPDM_OK, "dyn init N=%d q=%d S=%d: %s", N, q, S, err.msg);
    return st;
}

static void model_free(model *m)
{
    gpdm_dyn_free(&m->d);
    free(m->X);
    memset(m, 0, sizeof *m);
}

/* C trajectories (C x T x q): the mean prediction from training frames f0, f0 + 1 (f0
 * varies per chain) plus noise; starts (C x 2 x q) and x (C x (T-2) q) extracted. */
static void make_batch(const model *m, int C, int T, uint64_t *rs, double *Xh, double *starts,
                       double *x)
{
    const int q = m->q;
    const size_t tq = (size_t)T * q, n = (size_t)(T - 2) * q;
    for (int c = 0; c < C; c++) {
        int f0 = (3 + 5 * c) % (m->N / 2 - 2);
        double x1[3], x2[3];
        for (int k = 0; k < q; k++)
            x1[k] = m->X[IDX(f0, k, m->N)], x2[k] = m->X[IDX(f0 + 1, k, m->N)];
        double *Xc = Xh + c * tq;
        gpdm_dyn_mean(&m->d, x1, x2, T, Xc, NULL, NULL, NULL);
        double sc = 0.01 + 0.1 * (c % 5) / 4.0;
        for (size_t i = 2 * (size_t)q; i < tq; i++) Xc[i] += sc * test_urand(rs);
        memcpy(starts + c * 2 * q, Xc, 2 * (size_t)q * sizeof *Xc);
        memcpy(x + c * n, Xc + 2 * q, n * sizeof *Xc);
    }
}

static const char *mode_name(gpdm_dyn_mode m) { return m == GPDM_DYN_JOINT ? "joint" : "markov"; }

static double worst_E, worst_g;

/* Compares one provider evaluation against the reference; returns 1 if all chains pass. */
static int compare(const char *what, int C, int T, int q, const double *Eref,
                   const double *gref /* C x T x q */, const double *E, const double *g)
{
    const size_t tq = (size_t)T * q, n = (size_t)(T - 2) * q;
    double we = 0.0, wg = 0.0;
    int ok = 1;
    for (int c = 0; c < C; c++) {
        if (isinf(Eref[c])) {
            ok &= isinf(E[c]) != 0;
            continue;
        }
        double e = fabs(E[c] - Eref[c]) / fmax(1.0, fabs(Eref[c]));
        we = fmax(we, e);
        ok &= e <= 1e-10;
        const double *gr = gref + c * tq + 2 * q;
        double gmax = 0.0;
        for (size_t i = 0; i < n; i++) gmax = fmax(gmax, fabs(gr[i]));
        for (size_t i = 0; i < n; i++) {
            double d = fabs(g[c * n + i] - gr[i]) / (fabs(gr[i]) + gmax);
            if (!(d <= 1e-10)) {
                if (ok) printf("  %s: chain %d comp %zu: ref %.17g got %.17g\n", what, c, i,
                               gr[i], g[c * n + i]);
                ok = 0;
            }
            wg = fmax(wg, d);
        }
    }
    worst_E = fmax(worst_E, we);
    worst_g = fmax(worst_g, wg);
    printf("%-44s E rel %.2e  grad %.2e\n", what, we, wg);
    return ok;
}

typedef struct bcase {
    int C, T;
} bcase;

static void run_model(gpdm_cl_ctx *ctx, const model *m, const bcase *cases, int ncases,
                      uint64_t *rs)
{
    const int q = m->q;
    for (int ci = 0; ci < ncases; ci++) {
        const int C = cases[ci].C, T = cases[ci].T;
        const size_t tq = (size_t)T * q, n = (size_t)(T - 2) * q;
        double *Xh = malloc(C * tq * sizeof *Xh), *st = malloc(C * 2 * q * sizeof *st);
        double *x = malloc(C * n * sizeof *x), *gref = malloc(C * tq * sizeof *gref);
        double *Eref = malloc(C * sizeof *Eref), *E = malloc(C * sizeof *E);
        double *g = malloc(C * n * sizeof *g), *g2 = malloc(C * n * sizeof *g2);
        double *E2 = malloc(C * sizeof *E2);
        make_batch(m, C, T, rs, Xh, st, x);
        gpdm_dyn_work w;
        gpdm_err err = {0};
        CHECK(gpdm_dyn_work_init(&w, &m->d, T, C, &err) == GPDM_OK, "work: %s", err.msg);
        for (int mo = 0; mo < 2; mo++) {
            gpdm_dyn_mode mode = mo ? GPDM_DYN_MARKOV : GPDM_DYN_JOINT;
            char what[128];
            snprintf(what, sizeof what, "N=%d q=%d S=%d C=%d T=%d %s", m->N, q, m->S, C, T,
                     mode_name(mode));
            int rst = gpdm_dyn_energy_batch(&m->d, mode, Xh, C, T, Eref, gref, &w, &err);
            CHECK(rst == GPDM_OK, "%s: reference: %s", what, err.msg);
            gpdm_cl_energy p;
            int cst = gpdm_gen_cl_energy_create(ctx, &m->d, T, C, mode, st, &p, &err);
            if (!CHECK(cst == GPDM_OK, "%s: create: %s", what, err.msg)) continue;
            CHECK(p.C == C && p.n == (int)n && p.flops_per_eval > 0, "%s: sizes", what);
            int est = gpdm_gen_cl_energy_eval(&p, x, E, g, &err);
            CHECK(est == GPDM_OK, "%s: eval: %s", what, err.msg);
            CHECK(compare(what, C, T, q, Eref, gref, E, g), "%s: matches the reference", what);
            long c0 = n_create;
            est = gpdm_gen_cl_energy_eval(&p, x, E2, g2, &err);
            CHECK(est == GPDM_OK && !memcmp(E, E2, C * sizeof *E) &&
                      !memcmp(g, g2, C * n * sizeof *g),
                  "%s: second evaluation bit-identical", what);
            CHECK(n_create == c0, "%s: eval created %ld CL objects", what, n_create - c0);
            gpdm_cl_energy_free(&p);
            gpdm_cl_energy_free(&p); /* idempotent */
        }
        gpdm_dyn_work_free(&w);
        free(Xh), free(st), free(x), free(gref), free(Eref), free(E), free(g), free(g2),
            free(E2);
    }
}

/* A chain with huge x and one with a NaN fail alone; direct enqueue neither allocates nor
 * waits. */
static void test_failures(gpdm_cl_ctx *ctx, const model *m, uint64_t *rs)
{
    const int q = m->q, C = 7, T = 9;
    const size_t tq = (size_t)T * q, n = (size_t)(T - 2) * q;
    double Xh[7 * 9 * 3], st[7 * 2 * 3], x[7 * 7 * 3], gref[7 * 9 * 3], Eref[7], E[7], E0[7];
    double g[7 * 7 * 3], g0[7 * 7 * 3];
    make_batch(m, C, T, rs, Xh, st, x);
    gpdm_dyn_work w;
    gpdm_err err = {0};
    CHECK(gpdm_dyn_work_init(&w, &m->d, T, C, &err) == GPDM_OK, "work");
    for (int mo = 0; mo < 2; mo++) {
        gpdm_dyn_mode mode = mo ? GPDM_DYN_MARKOV : GPDM_DYN_JOINT;
        gpdm_cl_energy p;
        if (!CHECK(gpdm_gen_cl_energy_create(ctx, &m->d, T, C, mode, st, &p, &err) == GPDM_OK,
                   "create: %s", err.msg))
            continue;
        double xb[7 * 7 * 3];
        memcpy(xb, x, sizeof xb);
        CHECK(gpdm_gen_cl_energy_eval(&p, xb, E0, g0, &err) == GPDM_OK, "clean eval: %s",
              err.msg);
        /* chain 2: huge frame (the linear kernel term overflows), chain 5: a NaN */
        for (int k = 0; k < q; k++) xb[2 * n + 3 * q + k] = 1e160, Xh[2 * tq + 5 * q + k] = 1e160;
        xb[5 * n + 1] = NAN;
        Xh[5 * tq + 2 * q + 1] = NAN;
        gpdm_err e2 = {0};
        int rst = gpdm_dyn_energy_batch(&m->d, mode, Xh, C, T, Eref, gref, &w, NULL);
        int st2 = gpdm_gen_cl_energy_eval(&p, xb, E, g, &e2);
        CHECK(rst == GPDM_ERR_NUMERIC && isinf(Eref[2]) && isinf(Eref[5]),
              "%s: the reference fails chains 2 and 5", mode_name(mode));
        CHECK(st2 == GPDM_ERR_NUMERIC && isinf(E[2]) && E[2] > 0 && isinf(E[5]) && E[5] > 0,
              "%s: huge and NaN chains get +Inf (%s)", mode_name(mode), e2.msg);
        int zero = 1, same = 1;
        for (size_t i = 0; i < n; i++) zero &= g[2 * n + i] == 0.0 && g[5 * n + i] == 0.0;
        for (int c = 0; c < C; c++) {
            if (c == 2 || c == 5) continue;
            same &= E[c] == E0[c] && !memcmp(g + c * n, g0 + c * n, n * sizeof *g);
        }
        CHECK(zero, "%s: failed chains have a zero gradient", mode_name(mode));
        CHECK(same, "%s: the other chains are bit-identical to the clean evaluation",
              mode_name(mode));
        CHECK(compare(mode ? "failing chains, markov" : "failing chains, joint", C, T, q, Eref,
                      gref, E, g),
              "%s: failing batch matches the reference", mode_name(mode));

        /* direct enqueue on device buffers: no creation, no wait, no event */
        cl_int rc;
        cl_mem dx = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR,
                                   sizeof x, x, &rc);
        cl_mem dE = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE, sizeof E, NULL, &rc);
        cl_mem dg = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE, sizeof g, NULL, &rc);
        long c0 = n_create, w0 = n_wait, v0 = n_event;
        int ok = 1;
        for (int it = 0; it < 3; it++) ok &= p.enqueue(&p, dx, dE, dg, &err) == GPDM_OK;
        CHECK(ok, "enqueue: %s", err.msg);
        CHECK(n_create == c0 && n_wait == w0 && n_event == v0,
              "%s: enqueue created %ld objects, waited %ld times, asked %ld events",
              mode_name(mode), n_create - c0, n_wait - w0, n_event - v0);
        clEnqueueReadBuffer(ctx->queue, dE, CL_TRUE, 0, sizeof E, E, 0, NULL, NULL);
        clEnqueueReadBuffer(ctx->queue, dg, CL_TRUE, 0, sizeof g, g, 0, NULL, NULL);
        CHECK(!memcmp(E, E0, sizeof E) && !memcmp(g, g0, sizeof g),
              "%s: direct enqueue = eval, bit for bit", mode_name(mode));
        clReleaseMemObject(dx);
        clReleaseMemObject(dE);
        clReleaseMemObject(dg);
        gpdm_cl_energy_free(&p);
    }
    gpdm_dyn_work_free(&w);
}

static void test_args(gpdm_cl_ctx *ctx, const model *m)
{
    double st[2 * 3 * 2] = {0};
    gpdm_cl_energy p;
    gpdm_err err = {0};
    CHECK(gpdm_gen_cl_energy_create(ctx, &m->d, 2, 1, GPDM_DYN_JOINT, st, &p, &err) ==
              GPDM_ERR_INVALID && p.state == NULL,
          "T = 2 refused");
    CHECK(gpdm_gen_cl_energy_create(ctx, &m->d, 5, 0, GPDM_DYN_JOINT, st, &p, NULL) ==
              GPDM_ERR_INVALID,
          "C = 0 refused");
    CHECK(gpdm_gen_cl_energy_create(ctx, &m->d, 5, 1, (gpdm_dyn_mode)9, st, &p, NULL) ==
              GPDM_ERR_INVALID,
          "bad mode refused");
    CHECK(gpdm_gen_cl_energy_create(ctx, NULL, 5, 1, GPDM_DYN_JOINT, st, &p, NULL) ==
              GPDM_ERR_INVALID,
          "NULL dyn refused");
    st[1] = INFINITY;
    CHECK(gpdm_gen_cl_energy_create(ctx, &m->d, 5, 1, GPDM_DYN_JOINT, st, &p, NULL) ==
              GPDM_ERR_NUMERIC,
          "non-finite start refused");
    setenv("GPDM_GEN_WG", "48", 1);
    st[1] = 0.0;
    CHECK(gpdm_gen_cl_energy_create(ctx, &m->d, 5, 1, GPDM_DYN_JOINT, st, &p, &err) ==
              GPDM_ERR_INVALID,
          "GPDM_GEN_WG=48 refused");
    unsetenv("GPDM_GEN_WG");
    CHECK(gpdm_gen_cl_energy_eval(NULL, st, st, NULL, NULL) == GPDM_ERR_INVALID,
          "eval of NULL provider refused");
}

/* Other work-group sizes, tiles and product kernels (tiled / double8 / packed double8 with
 * 1, 7 and 16 columns per work-item: T = 23 leaves partial column blocks) give the same
 * results (to rounding: the reductions' trees change with the group size). */
static void test_tiles(gpdm_cl_ctx *ctx, const model *m, uint64_t *rs)
{
    const int q = m->q, C = 3, T = 23;
    const size_t n = (size_t)(T - 2) * q, tq = (size_t)T * q;
    double *Xh = malloc(C * tq * sizeof *Xh), *st = malloc(C * 2 * q * sizeof *st);
    double *x = malloc(C * n * sizeof *x), *gref = malloc(C * tq * sizeof *gref);
    double Eref[3], E[3], *g = malloc(C * n * sizeof *g);
    make_batch(m, C, T, rs, Xh, st, x);
    gpdm_dyn_work w;
    gpdm_dyn_work_init(&w, &m->d, T, C, NULL);
    gpdm_dyn_energy_batch(&m->d, GPDM_DYN_JOINT, Xh, C, T, Eref, gref, &w, NULL);
    static const char *const cfg[][3] = {{"16", "8:2", "tiled"},  {"128", "32:8", "v8x16"},
                                         {"1", "16:4", "tiled"},  {"64", "16:16", "tiled"},
                                         {"32", "16:4", "v8"},    {"64", "16:4", "p8x1"},
                                         {"16", "16:4", "p8x7"},  {"64", "16:4", "p8x16"}};
    for (size_t i = 0; i < sizeof cfg / sizeof cfg[0]; i++) {
        setenv("GPDM_GEN_WG", cfg[i][0], 1);
        setenv("GPDM_GEN_GEMM", cfg[i][2], 1);
        setenv("GPDM_CL_GEMM", cfg[i][1], 1);
        gpdm_cl_energy p;
        gpdm_err err = {0};
        char what[96];
        snprintf(what, sizeof what, "WG=%s GEMM=%s %s joint", cfg[i][0], cfg[i][1],
                 cfg[i][2]);
        if (CHECK(gpdm_gen_cl_energy_create(ctx, &m->d, T, C, GPDM_DYN_JOINT, st, &p, &err) ==
                      GPDM_OK,
                  "%s: %s", what, err.msg)) {
            CHECK(gpdm_gen_cl_energy_eval(&p, x, E, g, &err) == GPDM_OK, "%s eval", what);
            CHECK(compare(what, C, T, q, Eref, gref, E, g), "%s matches", what);
        }
        gpdm_cl_energy_free(&p);
    }
    unsetenv("GPDM_GEN_WG");
    unsetenv("GPDM_CL_GEMM");
    unsetenv("GPDM_GEN_GEMM");
    gpdm_dyn_work_free(&w);
    free(Xh), free(st), free(x), free(gref), free(g);
}

int main(void)
{
    gpdm_cl_ctx ctx = {0};
    gpdm_err err = {0};
    int st = gpdm_cl_ctx_init(&ctx, NULL, &err);
    if (st) {
        printf("SKIP: no OpenCL device: %s\n", err.msg);
        return 77;
    }
    if (!ctx.info.fp64) {
        printf("SKIP: device %s has no fp64\n", ctx.info.name);
        gpdm_cl_ctx_free(&ctx);
        return 77;
    }
    printf("device: %s (%s)\n", ctx.info.name, ctx.platform_name);
    static const double hyp[2][4] = {{1.0, 1.0, 0.2, 100.0}, {0.7, 3.0, 0.05, 2000.0}};
    static const bcase cases[3][4] = {
        {{1, 3}, {7, 4}, {1, 120}, {256, 4}},
        {{7, 7}, {2, 37}, {1, 4}, {256, 7}},
        {{1, 37}, {7, 3}, {2, 120}, {1, 7}},
    };
    uint64_t rs = 20240611;
    model keep = {0};
    for (int qi = 0; qi < 3; qi++)
        for (int S = 1; S <= 2; S++) {
            int q = qi + 1, N = 20 + 19 * qi + 11 * S; /* 31 .. 80 */
            model m;
            if (model_make(&m, N, q, S, hyp[(qi + S) % 2], &rs)) {
                model_free(&m);
                continue;
            }
            run_model(&ctx, &m, cases[(qi + S) % 3], 4, &rs);
            if (q == 3 && S == 2)
                keep = m;
            else
                model_free(&m);
        }
    printf("worst over all batches: E rel %.2e, grad (|ref| + max|ref|)-relative %.2e\n",
           worst_E, worst_g);
    if (keep.X) {
        test_failures(&ctx, &keep, &rs);
        test_args(&ctx, &keep);
        test_tiles(&ctx, &keep, &rs);
        model_free(&keep);
    }
    gpdm_cl_ctx_free(&ctx);
    return test_summary();
}
