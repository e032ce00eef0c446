/* test_kern_rbf_cl: the OpenCL RBF kernel matrix (cl_kern_rbf.h) against the scalar C
 * reference (kern_rbf.h), plus the program machinery (cache, GPDM_CL_DIR, build failures).
 *
 * Tolerance, per element: |cl - ref| <= atol + rtol * |ref| with rtol = 64 * q * DBL_EPSILON
 * (q terms feed the squared distance, then one exp) and atol = rtol * max |ref| over the
 * matrix. Exact (bitwise) checks: symmetry of K(X, X), and canaries in the padding rows
 * (ldk > n) and in a tail after the last column, which must be untouched.
 * Exit 77 (skip) when there is no OpenCL device or it lacks fp64. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cl/cl_kern_rbf.h"
#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "cl/gpdm_cl_sources.h"
#include "model/kern_rbf.h"
#include "test_util.h"

#define CANARY_TAIL 37
static const uint64_t CANARY = 0x7ff4c0ffee15deadull; /* a signalling-NaN bit pattern */

static void fill_canary(double *p, size_t n)
{
    for (size_t i = 0; i < n; i++) memcpy(&p[i], &CANARY, sizeof CANARY);
}

static int is_canary(const double *p)
{
    uint64_t v;
    memcpy(&v, p, sizeof v);
    return v == CANARY;
}

/* Compares the n x m block of K (ld ldk, canaries around it) with ref (dense, ld n).
 * Returns the number of failing elements; prints the first few. */
static int compare(const char *what, const double *K, int ldk, const double *ref, int n, int m,
                   int q)
{
    double maxref = 0;
    for (size_t k = 0; k < (size_t)n * m; k++)
        if (fabs(ref[k]) > maxref) maxref = fabs(ref[k]);
    const double rtol = 64.0 * q * DBL_EPSILON, atol = rtol * maxref;
    int bad = 0;
    double worst = 0;
    for (int j = 0; j < m; j++)
        for (int i = 0; i < n; i++) {
            double r = ref[i + (size_t)j * n], g = K[i + (size_t)j * ldk];
            double e = fabs(g - r);
            if (!(e <= atol + rtol * fabs(r))) {
                if (bad < 5)
                    fprintf(stderr,
                            "  %s: (%d,%d) reference %.17g got %.17g abs err %.3g rel err %.3g\n",
                            what, i, j, r, g, e, r != 0 ? e / fabs(r) : e);
                bad++;
            } else if (r != 0 && e / fabs(r) > worst) {
                worst = e / fabs(r);
            }
        }
    CHECK(bad == 0, "%s: %d of %d elements outside atol %.3g + rtol %.3g * |ref|", what, bad,
          n * m, atol, rtol);
    int pad = 0, tail = 0;
    for (int j = 0; j < m; j++)
        for (int i = n; i < ldk; i++) pad += !is_canary(&K[i + (size_t)j * ldk]);
    for (size_t k = (size_t)ldk * m; k < (size_t)ldk * m + CANARY_TAIL; k++)
        tail += !is_canary(&K[k]);
    CHECK(pad == 0, "%s: %d padding elements (rows n..ldk-1) overwritten", what, pad);
    CHECK(tail == 0, "%s: %d canary elements after the output overwritten", what, tail);
    return bad;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

/* Random hyperparameters and inputs: b1 in [0.5, 2], b2 in [0.2, 3], b3 in [1, 200];
 * X spread so that exp(-b2/2 r^2) covers values from ~1 down to tiny. */
static void random_case(uint64_t *rng, double *X, int n, int q, double b[3])
{
    b[0] = 1.25 + 0.75 * test_urand(rng);
    b[1] = 1.6 + 1.4 * test_urand(rng);
    b[2] = 100.5 + 99.5 * test_urand(rng);
    for (int k = 0; k < n * q; k++) X[k] = 1.5 * test_urand(rng);
}

static void test_compute(gpdm_cl_ctx *ctx)
{
    static const int Ns[] = {1, 2, 3, 5, 7, 16, 93, 316, 317};
    uint64_t rng = 42;
    int cases = 0;
    for (size_t a = 0; a < sizeof Ns / sizeof Ns[0]; a++)
        for (int q = 1; q <= 3; q++) {
            const int n = Ns[a], ldk = (cases % 2) ? n + 3 : n;
            double b[3];
            double *X = malloc(sizeof(double) * (size_t)n * q);
            double *ref = malloc(sizeof(double) * (size_t)n * n);
            const size_t klen = (size_t)ldk * n + CANARY_TAIL;
            double *K = malloc(sizeof(double) * klen);
            if (!X || !ref || !K) {
                CHECK(0, "out of memory");
                exit(1);
            }
            random_case(&rng, X, n, q, b);
            fill_canary(K, klen);
            gpdm_err err = {0};
            int st = gpdm_kern_rbf_compute(X, n, q, b, ref, n, &err);
            CHECK(st == GPDM_OK, "reference n=%d q=%d: %s", n, q, err.msg);
            st = gpdm_cl_kern_rbf_compute(ctx, X, n, q, b, K, ldk, &err);
            if (st == GPDM_ERR_UNSUPPORTED) {
                printf("SKIP: %s\n", err.msg);
                exit(77);
            }
            char what[96];
            snprintf(what, sizeof what, "K(X,X) n=%d q=%d ldk=%d", n, q, ldk);
            if (!CHECK(st == GPDM_OK, "%s: %s (%s)", what, gpdm_strerror(st), err.msg)) {
                free(X), free(ref), free(K);
                continue;
            }
            compare(what, K, ldk, ref, n, n, q);
            /* properties: exact symmetry, diagonal = b1 + 1/b3, off-diagonal in [0, b1] */
            int asym = 0, diag = 0, range = 0;
            for (int j = 0; j < n; j++)
                for (int i = 0; i < n; i++) {
                    double v = K[i + (size_t)j * ldk];
                    if (memcmp(&K[i + (size_t)j * ldk], &K[j + (size_t)i * ldk], sizeof v))
                        asym++;
                    if (i == j && fabs(v - (b[0] + 1.0 / b[2])) > 4 * DBL_EPSILON * v) diag++;
                    if (i != j && !(v >= 0 && v <= b[0])) range++;
                }
            CHECK(asym == 0, "%s: %d elements not exactly symmetric", what, asym);
            CHECK(diag == 0, "%s: %d diagonal elements differ from b1 + 1/b3", what, diag);
            CHECK(range == 0, "%s: %d off-diagonal elements outside [0, b1]", what, range);
            free(X), free(ref), free(K);
            cases++;
        }
    printf("K(X,X): %d cases compared (N in {1,2,3,5,7,16,93,316,317}, q in {1,2,3})\n", cases);
}

static void test_cross(gpdm_cl_ctx *ctx)
{
    static const int sizes[][3] = {{1, 1, 1}, {93, 7, 2}, {1, 316, 3}, {317, 16, 3}, {5, 93, 1}};
    uint64_t rng = 7;
    for (size_t c = 0; c < sizeof sizes / sizeof sizes[0]; c++) {
        const int n = sizes[c][0], m = sizes[c][1], q = sizes[c][2], ldk = n + (int)c;
        double b[3];
        double *X = malloc(sizeof(double) * (size_t)n * q);
        double *Z = malloc(sizeof(double) * (size_t)m * q);
        double *ref = malloc(sizeof(double) * (size_t)n * m);
        const size_t klen = (size_t)ldk * m + CANARY_TAIL;
        double *K = malloc(sizeof(double) * klen);
        if (!X || !Z || !ref || !K) exit(1);
        random_case(&rng, X, n, q, b);
        for (int k = 0; k < m * q; k++) Z[k] = 1.5 * test_urand(&rng);
        if (m >= 1 && n >= 1) /* a coincident pair off the diagonal: no noise term there */
            for (int d = 0; d < q; d++) Z[(m - 1) + (size_t)d * m] = X[0 + (size_t)d * n];
        fill_canary(K, klen);
        gpdm_err err = {0};
        int st = gpdm_kern_rbf_cross(X, n, Z, m, q, b, ref, n, &err);
        CHECK(st == GPDM_OK, "reference cross: %s", err.msg);
        CHECK(fabs(ref[(size_t)(m - 1) * n] - b[0]) <= 2 * DBL_EPSILON * b[0],
              "reference cross: coincident points give b1 without noise");
        st = gpdm_cl_kern_rbf_cross(ctx, X, n, Z, m, q, b, K, ldk, &err);
        char what[96];
        snprintf(what, sizeof what, "K(X,Z) n=%d m=%d q=%d ldk=%d", n, m, q, ldk);
        if (CHECK(st == GPDM_OK, "%s: %s", what, err.msg)) compare(what, K, ldk, ref, n, m, q);
        free(X), free(Z), free(ref), free(K);
    }
}

static void test_bad_args(gpdm_cl_ctx *ctx)
{
    double X[6] = {0, 1, 2, 3, 4, 5}, K[9 + CANARY_TAIL];
    fill_canary(K, 9 + CANARY_TAIL);
    const double bad_b[3] = {1, 1, 0}, b[3] = {1, 1, 10}, nan_b[3] = {NAN, 1, 1};
    gpdm_err err = {0};
    CHECK(gpdm_cl_kern_rbf_compute(ctx, X, 3, 2, bad_b, K, 3, &err) == GPDM_ERR_INVALID,
          "b3 = 0 is rejected");
    gpdm_err_clear(&err);
    CHECK(gpdm_cl_kern_rbf_compute(ctx, X, 3, 2, nan_b, K, 3, &err) == GPDM_ERR_INVALID,
          "b1 = NaN is rejected");
    gpdm_err_clear(&err);
    CHECK(gpdm_cl_kern_rbf_compute(ctx, X, 3, 2, b, K, 2, &err) == GPDM_ERR_INVALID &&
              strstr(err.msg, "ldk"),
          "ldk < n is rejected (%s)", err.msg);
    gpdm_err_clear(&err);
    CHECK(gpdm_cl_kern_rbf_compute(ctx, X, 3, 0, b, K, 3, &err) == GPDM_ERR_INVALID,
          "q = 0 is rejected");
    gpdm_err_clear(&err);
    CHECK(gpdm_cl_kern_rbf_compute(ctx, X, 0, 2, b, K, 1, &err) == GPDM_OK, "n = 0 is a no-op");
    int touched = 0;
    for (int k = 0; k < 9 + CANARY_TAIL; k++) touched += !is_canary(&K[k]);
    CHECK(touched == 0, "rejected calls leave K untouched (%d changed)", touched);
}

static void timing(gpdm_cl_ctx *ctx)
{
    enum { N = 316, Q = 3, REPS = 15 };
    uint64_t rng = 316;
    double b[3], *X = malloc(sizeof(double) * N * Q), *K = malloc(sizeof(double) * N * N);
    double t[REPS];
    if (!X || !K) exit(1);
    random_case(&rng, X, N, Q, b);
    gpdm_err err = {0};
    int ok = gpdm_cl_kern_rbf_compute(ctx, X, N, Q, b, K, N, &err) == GPDM_OK; /* warm-up */
    for (int r = 0; r < REPS && ok; r++) {
        double t0 = now_s();
        ok = gpdm_cl_kern_rbf_compute(ctx, X, N, Q, b, K, N, &err) == GPDM_OK;
        t[r] = now_s() - t0;
    }
    CHECK(ok, "timing runs: %s", err.msg);
    if (ok) {
        qsort(t, REPS, sizeof t[0], cmp_double);
        printf("timing: gpdm_cl_kern_rbf_compute N=%d q=%d on '%s': min %.3f ms, median %.3f ms "
               "(upload + kernel + read back, %d runs)\n",
               N, Q, ctx->info.name, 1e3 * t[0], 1e3 * t[REPS / 2], REPS);
    }
    free(X), free(K);
}

static const char *embedded(const char *name)
{
    for (size_t i = 0; i < gpdm_cl_sources_count; i++)
        if (!strcmp(gpdm_cl_sources[i].name, name)) return gpdm_cl_sources[i].text;
    return NULL;
}

/* GPDM_CL_DIR: a folder with good copies works; a syntax error gives GPDM_ERR_CL_BUILD with
 * the log; a missing file gives GPDM_ERR_IO. */
static void test_cl_dir(void)
{
    char dir[256], path[512];
    snprintf(dir, sizeof dir, "%s", test_tmpdir());
    const char *common = embedded("common.clh"), *rbf = embedded("kern_rbf.cl");
    if (!CHECK(common && rbf, "embedded table has common.clh and kern_rbf.cl")) return;
    snprintf(path, sizeof path, "%s/common.clh", dir);
    CHECK(test_write_file(path, common, strlen(common)) == 0, "write %s", path);
    snprintf(path, sizeof path, "%s/kern_rbf.cl", dir);
    CHECK(test_write_file(path, rbf, strlen(rbf)) == 0, "write %s", path);
    setenv("GPDM_CL_DIR", dir, 1);

    const double X[4] = {0.1, -0.3, 0.7, 0.2}, b[3] = {1.5, 0.8, 20};
    double K[4 + CANARY_TAIL], ref[4];
    gpdm_err err = {0};
    gpdm_cl_ctx ctx = {0};
    if (!CHECK(gpdm_cl_ctx_init(&ctx, NULL, &err) == GPDM_OK, "ctx init: %s", err.msg)) return;
    fill_canary(K, 4 + CANARY_TAIL);
    int st = gpdm_cl_kern_rbf_compute(&ctx, X, 2, 2, b, K, 2, &err);
    CHECK(st == GPDM_OK, "GPDM_CL_DIR with good sources builds: %s", err.msg);
    gpdm_kern_rbf_compute(X, 2, 2, b, ref, 2, NULL);
    if (st == GPDM_OK) compare("GPDM_CL_DIR good", K, 2, ref, 2, 2, 2);
    gpdm_cl_ctx_free(&ctx);

    /* broken kernel: syntax error on line 3 of kern_rbf.cl */
    const char *broken = "/* broken on purpose */\n__kernel void gpdm_kern_rbf(__global double *K)\n"
                         "{ K[0] = 1.0 +* ; this is not OpenCL C }\n";
    CHECK(test_write_file(path, broken, strlen(broken)) == 0, "write broken %s", path);
    setenv("GPDM_CL_DUMP", dir, 1);
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_cl_ctx_init(&ctx, NULL, &err) == GPDM_OK, "ctx init: %s", err.msg)) return;
    fill_canary(K, 4 + CANARY_TAIL);
    st = gpdm_cl_kern_rbf_compute(&ctx, X, 2, 2, b, K, 2, &err);
    CHECK(st == GPDM_ERR_CL_BUILD && err.code == GPDM_ERR_CL_BUILD,
          "broken kernel gives GPDM_ERR_CL_BUILD (got %d %s)", st, gpdm_strerror(st));
    const char *first = "clBuildProgram (kern_rbf.cl, options '-cl-std=CL1.2'): "
                        "CL_BUILD_PROGRAM_FAILURE (-11)\n";
    CHECK(!strncmp(err.msg, first, strlen(first)), "first line of the message: %.200s", err.msg);
    CHECK(strstr(err.msg, "build log") && strstr(err.msg, "error"),
          "message carries the build log with an error in it");
    CHECK(strstr(err.msg, "kern_rbf.cl:3:") != NULL,
          "log names kern_rbf.cl line 3 (the #line mapping): %s", err.msg);
    const char *src_line = strstr(err.msg, "\nsource: ");
    if (CHECK(src_line != NULL, "message names the GPDM_CL_DUMP file")) {
        char dumped[1024];
        snprintf(dumped, sizeof dumped, "%s", src_line + 9);
        char *nl = strchr(dumped, '\n');
        if (nl) *nl = '\0';
        size_t dlen = 0, slen = 0;
        char *d = test_read_file(dumped, &dlen), *s = NULL;
        gpdm_err e2 = {0};
        CHECK(gpdm_cl_program_source("kern_rbf.cl", NULL, &s, &slen, &e2) == GPDM_OK,
              "program source: %s", e2.msg);
        CHECK(d && s && dlen == slen && !memcmp(d, s, slen),
              "dump %s holds the exact source (%zu vs %zu bytes)", dumped, dlen, slen);
        CHECK(s && strstr(s, "#define GPDM_REAL_DOUBLE 1\n") && strstr(s, "+* ;"),
              "assembled source = preamble + common.clh + the broken file");
        free(d);
        free(s);
    }
    int touched = 0;
    for (int k = 0; k < 4 + CANARY_TAIL; k++) touched += !is_canary(&K[k]);
    CHECK(touched == 0, "failed build leaves K untouched");
    printf("broken-kernel message (first 3 lines):\n");
    const char *p = err.msg;
    for (int l = 0; l < 3 && p && *p; l++) {
        const char *e = strchr(p, '\n');
        printf("  | %.*s\n", e ? (int)(e - p) : (int)strlen(p), p);
        p = e ? e + 1 : NULL;
    }
    /* a second call fails the same way, without a crash */
    gpdm_err_clear(&err);
    CHECK(gpdm_cl_kern_rbf_compute(&ctx, X, 2, 2, b, K, 2, &err) == GPDM_ERR_CL_BUILD,
          "second call fails the same way");
    gpdm_cl_ctx_free(&ctx);
    unsetenv("GPDM_CL_DUMP");

    /* a folder without the file */
    remove(path);
    gpdm_err_clear(&err);
    if (CHECK(gpdm_cl_ctx_init(&ctx, NULL, &err) == GPDM_OK, "ctx init: %s", err.msg)) {
        st = gpdm_cl_kern_rbf_compute(&ctx, X, 2, 2, b, K, 2, &err);
        CHECK(st == GPDM_ERR_IO && strstr(err.msg, "kern_rbf.cl"),
              "missing file in GPDM_CL_DIR: GPDM_ERR_IO naming it (%s)", err.msg);
    }
    gpdm_cl_ctx_free(&ctx);
    unsetenv("GPDM_CL_DIR");
}

/* A device without cl_khr_fp64 is refused before any compilation (simulated on a fresh ctx
 * by clearing the flag the ctx recorded). */
static void test_no_fp64(void)
{
    gpdm_cl_ctx ctx = {0};
    gpdm_err err = {0};
    if (!CHECK(gpdm_cl_ctx_init(&ctx, NULL, &err) == GPDM_OK, "ctx init: %s", err.msg)) return;
    ctx.info.fp64 = 0;
    const double X[2] = {0, 1}, b[3] = {1, 1, 1};
    double K[4];
    int st = gpdm_cl_kern_rbf_compute(&ctx, X, 2, 1, b, K, 2, &err);
    CHECK(st == GPDM_ERR_UNSUPPORTED && strstr(err.msg, "cl_khr_fp64") && ctx.nprograms == 0,
          "no fp64: GPDM_ERR_UNSUPPORTED before building (%s)", err.msg);
    gpdm_cl_ctx_free(&ctx);
}

int main(void)
{
    gpdm_cl_ctx ctx = {0};
    const int open_rc = test_cl_open(&ctx);
    if (open_rc >= 0) return open_rc;
    double t0 = now_s();
    test_compute(&ctx);
    printf("(first build + all K(X,X) cases: %.2f s)\n", now_s() - t0);
    test_cross(&ctx);
    CHECK(ctx.nprograms == 1 && ctx.nkernels == 1,
          "one program and one kernel cached after all calls (%d, %d)", ctx.nprograms,
          ctx.nkernels);
    test_bad_args(&ctx);
    timing(&ctx);
    gpdm_cl_ctx_free(&ctx);
    gpdm_cl_ctx_free(&ctx); /* idempotent */
    test_no_fp64();
    test_cl_dir();
    return test_summary();
}
