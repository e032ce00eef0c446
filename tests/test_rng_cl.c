/* test_rng_cl: src/cl/philox.clh on the OpenCL device against gpdm_rng on the host, built
 * through the program registry (program "philox.clh" with -D GPDM_PHILOX_TEST_KERNELS).
 * Integers and uniforms must be identical; normals, and the portable log and sin/cos on
 * edge inputs, must be bit-identical too (the device code avoids the device libm and
 * switches FP contraction off; a difference here means a compiler fused or reassociated
 * something). The test prints the largest difference in ulps if there is one.
 * Exit 77 (skip) when there is no OpenCL device or it lacks fp64. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_rng.h"
#include "test_util.h"

static double ulp_diff(double a, double b)
{
    if (a == b) return 0;
    double u = nextafter(fabs(b), INFINITY) - fabs(b);
    return fabs(a - b) / u;
}

/* Runs gpdm_philox_test for chains chain0 .. chain0 + nch - 1, blocks 0 .. nb - 1, and
 * compares with the host. */
static int run_draws(gpdm_cl_ctx *ctx, uint64_t seed, uint32_t chain0, int nch, uint32_t it,
                     uint32_t purpose, int nb, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    cl_kernel k = NULL;
    cl_mem bw = NULL, bu = NULL, bn = NULL;
    const size_t rows = (size_t)nch * nb;
    uint32_t *w = malloc(rows * 4 * sizeof *w);
    double *u = malloc(rows * 2 * sizeof *u), *z = malloc(rows * 2 * sizeof *z);
    if (!w || !u || !z) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
        goto fail;
    }
    status = gpdm_cl_kernel_get(ctx, "philox.clh", "GPDM_PHILOX_TEST_KERNELS", "gpdm_philox_test",
                                &k, err);
    if (status != GPDM_OK) goto fail;
    GPDM_CL_TRY_PAR(bw = clCreateBuffer(ctx->context, CL_MEM_WRITE_ONLY, rows * 16, NULL, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(bu = clCreateBuffer(ctx->context, CL_MEM_WRITE_ONLY, rows * 16, NULL, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(bn = clCreateBuffer(ctx->context, CL_MEM_WRITE_ONLY, rows * 16, NULL, &clrc),
                    clrc);
    const cl_ulong cs = seed;
    const cl_uint cc = chain0, ci = it, cp = purpose, cnb = (cl_uint)nb;
    GPDM_CL_TRY(clSetKernelArg(k, 0, sizeof cs, &cs));
    GPDM_CL_TRY(clSetKernelArg(k, 1, sizeof cc, &cc));
    GPDM_CL_TRY(clSetKernelArg(k, 2, sizeof ci, &ci));
    GPDM_CL_TRY(clSetKernelArg(k, 3, sizeof cp, &cp));
    GPDM_CL_TRY(clSetKernelArg(k, 4, sizeof cnb, &cnb));
    GPDM_CL_TRY(clSetKernelArg(k, 5, sizeof bw, &bw));
    GPDM_CL_TRY(clSetKernelArg(k, 6, sizeof bu, &bu));
    GPDM_CL_TRY(clSetKernelArg(k, 7, sizeof bn, &bn));
    const size_t global[2] = {(size_t)nb, (size_t)nch};
    GPDM_CL_TRY(clEnqueueNDRangeKernel(ctx->queue, k, 2, NULL, global, NULL, 0, NULL, NULL));
    GPDM_CL_TRY(clEnqueueReadBuffer(ctx->queue, bw, CL_TRUE, 0, rows * 16, w, 0, NULL, NULL));
    GPDM_CL_TRY(clEnqueueReadBuffer(ctx->queue, bu, CL_TRUE, 0, rows * 16, u, 0, NULL, NULL));
    GPDM_CL_TRY(clEnqueueReadBuffer(ctx->queue, bn, CL_TRUE, 0, rows * 16, z, 0, NULL, NULL));

    long wbad = 0, ubad = 0, zbad = 0;
    double zworst = 0;
    for (int c = 0; c < nch; c++) {
        gpdm_rng r = gpdm_rng_make(seed, chain0 + (uint32_t)c);
        for (int b = 0; b < nb; b++) {
            size_t row = (size_t)c * nb + b;
            uint32_t hw[4];
            gpdm_rng_block(r, it, purpose, (uint32_t)b, hw);
            if (memcmp(hw, w + 4 * row, sizeof hw) != 0) {
                if (wbad < 3)
                    fprintf(stderr, "  words chain %u block %d: host %08x.. device %08x..\n",
                            chain0 + c, b, hw[0], w[4 * row]);
                wbad++;
            }
            for (int h = 0; h < 2; h++) {
                uint32_t kk = 2 * (uint32_t)b + (uint32_t)h;
                double hu = gpdm_rng_uniform(r, it, purpose, kk);
                double hz = gpdm_rng_normal(r, it, purpose, kk);
                if (memcmp(&hu, &u[2 * row + h], sizeof hu) != 0) ubad++;
                if (memcmp(&hz, &z[2 * row + h], sizeof hz) != 0) {
                    double d = ulp_diff(z[2 * row + h], hz);
                    if (zbad < 3)
                        fprintf(stderr,
                                "  normal chain %u k %u: host %.17g device %.17g (%.2f ulp)\n",
                                chain0 + c, kk, hz, z[2 * row + h], d);
                    if (d > zworst) zworst = d;
                    zbad++;
                }
            }
        }
    }
    CHECK(wbad == 0, "seed %#llx chains %u+%d it %u purpose %#x: %ld of %zu blocks differ",
          (unsigned long long)seed, chain0, nch, it, purpose, wbad, rows);
    CHECK(ubad == 0, "seed %#llx: %ld of %zu uniforms differ", (unsigned long long)seed, ubad,
          2 * rows);
    CHECK(zbad == 0, "seed %#llx: %ld of %zu normals differ (max %.2f ulp)",
          (unsigned long long)seed, zbad, 2 * rows, zworst);
fail:
    if (bw) clReleaseMemObject(bw);
    if (bu) clReleaseMemObject(bu);
    if (bn) clReleaseMemObject(bn);
    free(w);
    free(u);
    free(z);
    return status;
}

/* The portable log and sin/cos on the device, at the reductions' edges and at random u. */
static int run_math(gpdm_cl_ctx *ctx, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    cl_kernel k = NULL;
    cl_mem bu = NULL, bo = NULL;
    enum { NE = 24, NR = 5000, N = 2 * NE + NR };
    static const double edge[NE] = {0x1p-53,
                                    1 - 0x1p-53,
                                    0.125,
                                    0.375,
                                    0.625,
                                    0.875,
                                    0.25,
                                    0.5,
                                    0.75,
                                    0.70710678118654746,
                                    0.70710678118654757,
                                    0.5 + 0x1p-53,
                                    0.5 - 0x1p-54,
                                    1e-300,
                                    3e-5,
                                    0.999999,
                                    0.125 + 0x1p-53,
                                    0.125 - 0x1p-55,
                                    1.0,
                                    0x1p-30,
                                    1e-10,
                                    0.1,
                                    0.3,
                                    0.9};
    double *u = malloc(N * sizeof *u), *o = malloc(3 * N * sizeof *o);
    if (!u || !o) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
        goto fail;
    }
    for (int i = 0; i < NE; i++) {
        u[i] = edge[i];
        u[NE + i] = nextafter(edge[i], 0.0);
    }
    gpdm_rng r = gpdm_rng_make(31337, 0);
    for (int i = 0; i < NR; i++)
        u[2 * NE + i] = gpdm_rng_uniform(r, 0, GPDM_RNG_TEST, (uint32_t)i);
    status = gpdm_cl_kernel_get(ctx, "philox.clh", "GPDM_PHILOX_TEST_KERNELS",
                                "gpdm_philox_test_math", &k, err);
    if (status != GPDM_OK) goto fail;
    GPDM_CL_TRY_PAR(bu = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                        N * sizeof *u, u, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(
        bo = clCreateBuffer(ctx->context, CL_MEM_WRITE_ONLY, 3 * N * sizeof *o, NULL, &clrc), clrc);
    const cl_uint cn = N;
    GPDM_CL_TRY(clSetKernelArg(k, 0, sizeof cn, &cn));
    GPDM_CL_TRY(clSetKernelArg(k, 1, sizeof bu, &bu));
    GPDM_CL_TRY(clSetKernelArg(k, 2, sizeof bo, &bo));
    const size_t global = N;
    GPDM_CL_TRY(clEnqueueNDRangeKernel(ctx->queue, k, 1, NULL, &global, NULL, 0, NULL, NULL));
    GPDM_CL_TRY(
        clEnqueueReadBuffer(ctx->queue, bo, CL_TRUE, 0, 3 * N * sizeof *o, o, 0, NULL, NULL));
    int bad = 0;
    double worst = 0;
    for (int i = 0; i < N; i++) {
        double h[3], s, c;
        h[0] = gpdm_rng_log(u[i]);
        gpdm_rng_sincos2pi(u[i], &s, &c);
        h[1] = s;
        h[2] = c;
        for (int j = 0; j < 3; j++)
            if (memcmp(&h[j], &o[3 * i + j], sizeof h[j]) != 0) {
                double d = ulp_diff(o[3 * i + j], h[j]);
                if (bad < 5)
                    fprintf(stderr, "  %s(u = %.17g): host %.17g device %.17g (%.2f ulp)\n",
                            j == 0   ? "log"
                            : j == 1 ? "sin2pi"
                                     : "cos2pi",
                            u[i], h[j], o[3 * i + j], d);
                if (d > worst) worst = d;
                bad++;
            }
    }
    CHECK(bad == 0,
          "portable log/sin/cos: %d of %d device values differ from the host (max %.2f ulp)", bad,
          3 * N, worst);
fail:
    if (bu) clReleaseMemObject(bu);
    if (bo) clReleaseMemObject(bo);
    free(u);
    free(o);
    return status;
}

int main(void)
{
    gpdm_cl_ctx ctx = {0};
    const int open_rc = test_cl_open(&ctx);
    if (open_rc >= 0) return open_rc;
    gpdm_err err = {0};
    int st = GPDM_OK;
    static const struct {
        uint64_t seed;
        uint32_t chain0;
        int nch;
        uint32_t it, purpose;
        int nb;
    } cases[] = {
        {0, 0, 3, 0, 0, 1},
        {42, 0, 7, 0, GPDM_RNG_MOMENTUM, 1031},
        {0xfedcba9876543210ull, 0xfffffff0u, 16, 0xffffffffu, GPDM_RNG_ACCEPT, 97},
        {0x0123456789abcdefull, 250, 6, 123456, GPDM_RNG_SUB(GPDM_RNG_EPS_INIT, 7), 4099},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0] && st == GPDM_OK; i++) {
        gpdm_err_clear(&err);
        st = run_draws(&ctx, cases[i].seed, cases[i].chain0, cases[i].nch, cases[i].it,
                       cases[i].purpose, cases[i].nb, &err);
        if (st == GPDM_ERR_UNSUPPORTED) {
            printf("SKIP: %s\n", err.msg);
            gpdm_cl_ctx_free(&ctx);
            return 77;
        }
        CHECK(st == GPDM_OK, "draw case %zu: %s: %s", i, gpdm_strerror(st), err.msg);
    }
    if (st == GPDM_OK) {
        gpdm_err_clear(&err);
        st = run_math(&ctx, &err);
        CHECK(st == GPDM_OK, "math kernel: %s: %s", gpdm_strerror(st), err.msg);
    }
    CHECK(ctx.nprograms == 1 && ctx.nkernels == 2, "one program, two kernels cached (%d, %d)",
          ctx.nprograms, ctx.nkernels);
    gpdm_cl_ctx_free(&ctx);
    return test_summary();
}
