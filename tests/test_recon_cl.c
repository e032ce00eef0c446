/* test_recon_cl: reconstruction on the OpenCL device (recon_cl.c, recon.cl) against the
 * scalar reference (recon.c) on seeded random models and query batches of awkward sizes
 * (N, P, D not multiples of the GEMM tile 16 or of the work-group size 64; P = C*T for
 * several chain counts), with a canary: the caller's Y has ldy > P, and the rows P..ldy-1
 * of every column and a tail after the last column must stay untouched.
 * Metric: per element |got - ref| <= 1e-10 * max(|ref|, max|ref| over the quantity) (mixed
 * abs/rel, the house tolerance), for the poses and for sigma^2 separately.
 * Exit 77 when there is no OpenCL device. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/cl_util.h"
#include "gen/recon.h"
#include "test_util.h"

#define CANARY -12345.678

static double max_abs(const double *v, size_t n, size_t stride, size_t rows)
{
    double m = 0;
    for (size_t i = 0; i < n; i++)
        for (size_t r = 0; r < rows; r++) m = fmax(m, fabs(v[r + i * stride]));
    return m;
}

/* One case: random model (N, q, D), P random points near the training latents. */
static void run_case(gpdm_cl_ctx *ctx, int N, int q, int D, int P, uint64_t seed, double *worst_y,
                     double *worst_s)
{
    uint64_t st = seed;
    double *X = malloc((size_t)N * q * sizeof *X), *Y = malloc((size_t)N * D * sizeof *Y);
    double *mean = malloc((size_t)D * sizeof *mean), *Xp = malloc((size_t)P * q * sizeof *Xp);
    for (int i = 0; i < N * q; i++) X[i] = 1.5 * test_urand(&st);
    for (int i = 0; i < N * D; i++) Y[i] = 20 * test_urand(&st);
    for (int j = 0; j < D; j++) mean[j] = 100 * test_urand(&st);
    for (int p = 0; p < P; p++)
        for (int k = 0; k < q; k++) {
            int i = (int)((test_urand(&st) + 1) * 0.5 * N) % N;
            Xp[(size_t)p * q + k] = X[i + (size_t)k * N] + 0.3 * test_urand(&st);
        }
    const double b[3] = {1.0 + 0.5 * test_urand(&st), 2.0 + test_urand(&st), 50.0};
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_recon r;
    int rc = gpdm_recon_init_data(&r, X, N, q, Y, D, b, mean, NULL, &err);
    if (!CHECK(rc == 0, "N %d: init: %s", N, err.msg)) goto out0;
    const int ldy = P + 3;
    const size_t ny = (size_t)ldy * D + 8;
    double *Yr = malloc((size_t)P * D * sizeof *Yr), *sr = malloc((size_t)P * sizeof *sr);
    double *Yc = malloc(ny * sizeof *Yc), *sc = malloc(((size_t)P + 8) * sizeof *sc);
    for (size_t i = 0; i < ny; i++) Yc[i] = CANARY;
    for (int i = 0; i < P + 8; i++) sc[i] = CANARY;
    rc = gpdm_recon_eval(&r, Xp, P, Yr, P, sr, &err);
    CHECK(rc == 0, "ref eval: %s", err.msg);
    gpdm_recon_cl *rcl = NULL;
    rc = gpdm_recon_cl_create(ctx, &r, P + 5, &rcl, &err);
    if (!CHECK(rc == 0, "cl create: %s", err.msg)) goto out1;
    rc = gpdm_recon_cl_eval(rcl, Xp, P, Yc, ldy, sc, &err);
    if (!CHECK(rc == 0, "cl eval: %s", err.msg)) goto out2;
    {
        const double sy = max_abs(Yr, (size_t)D, (size_t)P, (size_t)P);
        const double ss = max_abs(sr, 1, (size_t)P, (size_t)P);
        int bad = 0, canary_bad = 0;
        double wy = 0, ws = 0;
        for (int j = 0; j < D; j++) {
            for (int p = 0; p < P; p++) {
                const double ref = Yr[p + (size_t)j * P], got = Yc[p + (size_t)j * ldy];
                const double e = fabs(got - ref) / fmax(fabs(ref), sy);
                wy = fmax(wy, e);
                if (!(e <= 1e-10) && bad++ < 3)
                    printf("  Y[%d,%d]: ref %.17g got %.17g abs %.3g rel %.3g\n", p, j, ref, got,
                           fabs(got - ref), e);
            }
            for (int p = P; p < ldy; p++) canary_bad += Yc[p + (size_t)j * ldy] != CANARY;
        }
        for (size_t i = (size_t)ldy * D; i < ny; i++) canary_bad += Yc[i] != CANARY;
        for (int p = 0; p < P; p++) {
            const double e = fabs(sc[p] - sr[p]) / fmax(fabs(sr[p]), ss);
            ws = fmax(ws, e);
            if (!(e <= 1e-10) && bad++ < 6)
                printf("  sigma2[%d]: ref %.17g got %.17g rel %.3g\n", p, sr[p], sc[p], e);
            if (!(sr[p] >= 1.0 / b[2])) bad++;
        }
        for (int i = P; i < P + 8; i++) canary_bad += sc[i] != CANARY;
        CHECK(wy <= 1e-10 && ws <= 1e-10, "N %d q %d D %d P %d: worst rel Y %.3g, sigma2 %.3g", N,
              q, D, P, wy, ws);
        CHECK(bad == 0, "N %d D %d P %d: %d bad elements", N, D, P, bad);
        CHECK(canary_bad == 0, "N %d D %d P %d: canary overwritten (%d)", N, D, P, canary_bad);
        *worst_y = fmax(*worst_y, wy);
        *worst_s = fmax(*worst_s, ws);
    }
    /* a second call with fewer points reuses the buffers (nothing allocated per call) */
    if (P > 1) {
        const int P2 = P / 2;
        rc = gpdm_recon_cl_eval(rcl, Xp, P2, Yc, P2, sc, &err);
        int same = rc == 0;
        for (int j = 0; j < D && same; j++)
            for (int p = 0; p < P2; p++)
                same &= fabs(Yc[p + (size_t)j * P2] - Yr[p + (size_t)j * P]) <=
                        1e-10 * fmax(1, fabs(Yr[p + (size_t)j * P]));
        CHECK(same, "N %d P %d: second call with %d points agrees", N, P, P2);
    }
out2:
    gpdm_recon_cl_free(&rcl);
    gpdm_recon_cl_free(&rcl); /* idempotent */
out1:
    free(Yr);
    free(sr);
    free(Yc);
    free(sc);
    gpdm_recon_free(&r);
out0:
    free(X);
    free(Y);
    free(mean);
    free(Xp);
}

static void test_errors(gpdm_cl_ctx *ctx)
{
    double X[6] = {0, 1, 2, 0, 1, 0}, Y[3] = {1, -1, 0}, b[3] = {1, 1, 100};
    gpdm_recon r;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_recon_init_data(&r, X, 3, 2, Y, 1, b, NULL, NULL, &err) == 0, "small init"))
        return;
    gpdm_recon_cl *rc = NULL;
    CHECK(gpdm_recon_cl_create(ctx, &r, 0, &rc, &err) == GPDM_ERR_INVALID && !rc, "Pmax 0 refused");
    CHECK(gpdm_recon_cl_create(ctx, &r, 4, &rc, &err) == 0, "create");
    double xp[10] = {0, 0, 1, 1, 2, 2, 3, 3, 4, 4}, y[5], s[5];
    gpdm_err_clear(&err);
    CHECK(gpdm_recon_cl_eval(rc, xp, 5, y, 5, s, &err) == GPDM_ERR_INVALID, "P > Pmax refused");
    xp[3] = NAN;
    gpdm_err_clear(&err);
    CHECK(gpdm_recon_cl_eval(rc, xp, 4, y, 4, s, &err) == GPDM_ERR_NUMERIC, "NaN point refused: %s",
          err.msg);
    xp[3] = 1;
    CHECK(gpdm_recon_cl_eval(rc, xp, 4, y, 4, NULL, &err) == 0, "no sigma2 requested");
    gpdm_recon_cl_free(&rc);
    gpdm_recon_free(&r);
}

int main(void)
{
    gpdm_cl_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_cl_ctx_init(&ctx, NULL, &err);
    if (rc) {
        printf("SKIP: no OpenCL device: %s\n", err.msg);
        return 77;
    }
    if (!ctx.info.fp64) {
        printf("SKIP: device %s has no fp64\n", ctx.info.name);
        gpdm_cl_ctx_free(&ctx);
        return 77;
    }
    printf("device: %s (%s)\n", ctx.info.name, ctx.platform_name);
    static const struct {
        int N, q, D, P;
    } cases[] = {
        {1, 1, 1, 1},     {7, 2, 5, 7},     {93, 3, 46, 93},  {79, 3, 46, 7 * 120},
        {79, 3, 46, 13 * 118 + 1}, {50, 2, 17, 65}, {33, 3, 1, 1000}, {93, 1, 46, 63},
    };
    /* both forms on whatever device this is: v8 (the CPU form: packed operands, p8 products)
     * and tiled (the GPU form) */
    static const char *const forms[] = {"v8", "tiled"};
    for (int f = 0; f < 2; f++) {
        setenv("GPDM_RECON_CL", forms[f], 1);
        double wy = 0, ws = 0;
        for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
            run_case(&ctx, cases[i].N, cases[i].q, cases[i].D, cases[i].P, 42 + i, &wy, &ws);
        printf("reconstruction cl (%s form) vs ref: worst rel Y %.3g, sigma2 %.3g over %zu "
               "cases\n",
               forms[f], wy, ws, sizeof cases / sizeof cases[0]);
        test_errors(&ctx);
    }
    setenv("GPDM_RECON_CL", "wide", 1);
    {
        gpdm_recon r;
        double X[4] = {0, 1, 2, 3}, Y[4] = {0, 1, -1, 0}, b[3] = {1, 1, 100};
        gpdm_recon_cl *rc = NULL;
        CHECK(gpdm_recon_init_data(&r, X, 4, 1, Y, 1, b, NULL, NULL, &err) == GPDM_OK, "init");
        CHECK(gpdm_recon_cl_create(&ctx, &r, 4, &rc, &err) == GPDM_ERR_INVALID && !rc &&
                  strstr(err.msg, "GPDM_RECON_CL"),
              "GPDM_RECON_CL=wide refused: %s", err.msg);
        gpdm_recon_free(&r);
    }
    unsetenv("GPDM_RECON_CL");
    gpdm_cl_ctx_free(&ctx);
    return test_summary();
}
