/* test_precond_cl: the Laplace preconditioner's device kernels (src/cl/precond.cl via
 * cl/precond_cl.h) against the host transforms (gen/precond.h).
 * - gpdm_precond_to_x and gpdm_precond_grad on awkward sizes: q 1..4, free frames 1, 2, 3, 7,
 *   40 (so kd is capped at n - 1 on the small ones), J 1..3 centres, C 1, 5, 67 and 130 chains
 *   (not multiples of the 64-chain launch): within 1e-12 of max(1, |value|) in every entry
 * - the wrapping provider (gpdm_precond_cl_create) over the dense Gaussian provider of
 *   hmc_cl.h: E and dE/dz equal the host wrapper over gpdm_hmc_gauss_energy within 1e-12
 *   relative, C 1 and 67
 * - a perturbed factor makes the comparison fail (the check can fail)
 * - errors: a chain centre out of range, an inner provider of another n, NULL arguments
 * Exit 77 (skip) when there is no OpenCL device or it lacks fp64. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/hmc_cl.h"
#include "cl/precond_cl.h"
#include "gen/precond.h"
#include "test_util.h"

static gpdm_cl_ctx ctx;

/* symmetric banded positive definite P (row-major n x n) over frames of q */
static double *band_spd(int F, int q, uint64_t seed)
{
    const int n = F * q;
    double *P = calloc((size_t)n * n, sizeof *P);
    uint64_t s = seed;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < i; j++)
            if (i / q - j / q <= GPDM_PRECOND_FRAMES) P[i * n + j] = P[j * n + i] = test_urand(&s);
    for (int i = 0; i < n; i++) {
        double r = 0;
        for (int j = 0; j < n; j++) r += fabs(P[i * n + j]);
        P[i * n + i] = r + 0.5;
    }
    return P;
}

static double max_rel(const double *a, const double *b, size_t m)
{
    double e = 0;
    for (size_t i = 0; i < m; i++) e = fmax(e, fabs(a[i] - b[i]) / fmax(1, fabs(b[i])));
    return e;
}

static void test_kernels(void)
{
    static const int Fs[5] = {1, 2, 3, 7, 40}, Cs[4] = {1, 5, 67, 130};
    int cases = 0, bad = 0;
    for (int q = 1; q <= 4; q++)
        for (int fi = 0; fi < 5; fi++)
            for (int J = 1; J <= 3; J++) {
                const int F = Fs[fi], n = F * q;
                double *P = band_spd(F, q, 100 * q + F), *mu = calloc(n, sizeof(double));
                double *cen = malloc(sizeof(double) * J * n);
                uint64_t s = 3 + J;
                for (int i = 0; i < J * n; i++) cen[i] = 2 * test_urand(&s);
                gpdm_hmc_gauss g = {n, mu, P, 1, INFINITY};
                gpdm_precond p;
                gpdm_err err = {0};
                if (!CHECK(gpdm_precond_build(&p, J, n, q, GPDM_PRECOND_FRAMES, cen, 1.3, gpdm_hmc_gauss_energy, &g, 2, &err) == 0,
                           "build: %s", err.msg))
                    continue;
                for (int ci = 0; ci < 4; ci++) {
                    const int C = Cs[ci];
                    int *cc = malloc(sizeof(int) * C);
                    double *z = malloc(sizeof(double) * C * n), *x = malloc(sizeof(double) * C * n);
                    double *xr = malloc(sizeof(double) * C * n), *gd = malloc(sizeof(double) * C * n);
                    double *gr = malloc(sizeof(double) * C * n);
                    for (int c = 0; c < C; c++) cc[c] = (c * 7 + 1) % J;
                    for (int i = 0; i < C * n; i++) z[i] = 3 * test_urand(&s), gd[i] = 5 * test_urand(&s);
                    memcpy(gr, gd, sizeof(double) * C * n);
                    for (int c = 0; c < C; c++) {
                        gpdm_precond_to_x(&p, cc[c], z + c * n, xr + c * n);
                        gpdm_precond_grad_to_z(&p, cc[c], gr + c * n);
                    }
                    int rc = gpdm_precond_cl_apply(&ctx, &p, cc, C, z, x, gd, &err);
                    const double ex = rc ? INFINITY : max_rel(x, xr, (size_t)C * n);
                    const double eg = rc ? INFINITY : max_rel(gd, gr, (size_t)C * n);
                    cases++;
                    if (!CHECK(ex < 1e-12 && eg < 1e-12, "q %d F %d J %d C %d: to_x err %.3g, grad err %.3g %s", q, F, J, C,
                               ex, eg, rc ? err.msg : ""))
                        bad++;
                    free(cc), free(z), free(x), free(xr), free(gd), free(gr);
                }
                gpdm_precond_free(&p);
                free(P), free(mu), free(cen);
            }
    printf("kernels: %d cases, %d bad\n", cases, bad);
}

/* The wrapper over the device Gaussian vs the host wrapper; perturb != 0 changes the device's
 * copy of one factor entry (the comparison must then fail). Returns the max relative error. */
static double wrapper_err(int C, double perturb)
{
    const int F = 9, q = 3, n = F * q, J = 2;
    double *P = band_spd(F, q, 77), *mu = malloc(sizeof(double) * n), *cen = malloc(sizeof(double) * J * n);
    uint64_t s = 41;
    for (int i = 0; i < n; i++) mu[i] = test_urand(&s);
    for (int i = 0; i < J * n; i++) cen[i] = mu[i % n] + 0.2 * test_urand(&s);
    gpdm_hmc_gauss g = {n, mu, P, 1, INFINITY};
    gpdm_precond p;
    gpdm_err err = {0};
    double worst = INFINITY;
    if (gpdm_precond_build(&p, J, n, q, GPDM_PRECOND_FRAMES, cen, 1, gpdm_hmc_gauss_energy, &g, 1, &err)) return worst;
    int *cc = malloc(sizeof(int) * C);
    for (int c = 0; c < C; c++) cc[c] = c % J;
    double *z = malloc(sizeof(double) * C * n), *E = malloc(sizeof(double) * C);
    double *G = malloc(sizeof(double) * C * n), *Eh = malloc(sizeof(double) * C);
    double *Gh = malloc(sizeof(double) * C * n);
    for (int i = 0; i < C * n; i++) z[i] = test_urand(&s);
    gpdm_precond_energy w;
    gpdm_precond_energy_init(&w, &p, C, cc, gpdm_hmc_gauss_energy, &g, &err);
    gpdm_precond_energy_cb(&w, C, z, Eh, Gh);
    gpdm_precond_energy_free(&w);
    p.L[1] += perturb;
    gpdm_cl_energy inner, outer;
    memset(&outer, 0, sizeof outer);
    int rc = gpdm_hmc_cl_gauss_create(&ctx, C, &g, &inner, &err);
    if (!rc) rc = gpdm_precond_cl_create(&inner, &p, cc, &outer, &err);
    cl_int clrc;
    cl_mem bz = NULL, bE = NULL, bG = NULL;
    if (!rc) {
        bz = clCreateBuffer(ctx.context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, sizeof(double) * C * n, z, &clrc);
        bE = clCreateBuffer(ctx.context, CL_MEM_READ_WRITE, sizeof(double) * C, NULL, &clrc);
        bG = clCreateBuffer(ctx.context, CL_MEM_READ_WRITE, sizeof(double) * C * n, NULL, &clrc);
        rc = outer.enqueue(&outer, bz, bE, bG, &err);
        if (!rc) rc = clEnqueueReadBuffer(ctx.queue, bE, CL_TRUE, 0, sizeof(double) * C, E, 0, NULL, NULL);
        if (!rc) rc = clEnqueueReadBuffer(ctx.queue, bG, CL_TRUE, 0, sizeof(double) * C * n, G, 0, NULL, NULL);
    }
    CHECK(rc == 0, "device wrapper, C %d: rc %d %s", C, rc, err.msg);
    if (!rc) worst = fmax(max_rel(E, Eh, C), max_rel(G, Gh, (size_t)C * n));
    if (bz) clReleaseMemObject(bz);
    if (bE) clReleaseMemObject(bE);
    if (bG) clReleaseMemObject(bG);
    gpdm_cl_energy_free(&outer);
    gpdm_cl_energy_free(&inner);
    gpdm_precond_free(&p);
    free(P), free(mu), free(cen), free(cc), free(z), free(E), free(G), free(Eh), free(Gh);
    return worst;
}

static void test_wrapper(void)
{
    for (int C = 1; C <= 67; C += 66) {
        const double e = wrapper_err(C, 0);
        CHECK(e < 1e-12, "wrapper C %d: E and dE/dz within %.3g", C, e);
        printf("wrapper C %d: max rel err %.3g\n", C, e);
    }
    const double e = wrapper_err(5, 1e-6);
    CHECK(e > 1e-9, "a perturbed factor must show (err %.3g)", e);
}

static void test_errors(void)
{
    const int F = 4, q = 2, n = F * q;
    double *P = band_spd(F, q, 5), *mu = calloc(n, sizeof(double));
    gpdm_hmc_gauss g = {n, mu, P, 1, INFINITY}, g2 = {n - 1, mu, P, 1, INFINITY};
    gpdm_precond p;
    gpdm_err err = {0};
    if (gpdm_precond_build(&p, 1, n, q, GPDM_PRECOND_FRAMES, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err)) return;
    gpdm_cl_energy inner, inner2, outer;
    const int cc[3] = {0, 1, 0};
    CHECK(gpdm_hmc_cl_gauss_create(&ctx, 3, &g, &inner, &err) == 0, "gauss provider");
    gpdm_err_clear(&err);
    CHECK(gpdm_precond_cl_create(&inner, &p, cc, &outer, &err) == GPDM_ERR_INVALID && strstr(err.msg, "chain 1"),
          "centre out of range: '%s'", err.msg);
    CHECK(outer.state == NULL, "nothing left after a failed create");
    CHECK(gpdm_hmc_cl_gauss_create(&ctx, 3, &g2, &inner2, &err) == 0, "gauss provider n - 1");
    const int ok[3] = {0, 0, 0};
    gpdm_err_clear(&err);
    CHECK(gpdm_precond_cl_create(&inner2, &p, ok, &outer, &err) == GPDM_ERR_INVALID, "inner of another n");
    gpdm_err_clear(&err);
    CHECK(gpdm_precond_cl_create(NULL, &p, ok, &outer, &err) == GPDM_ERR_INVALID, "NULL inner");
    CHECK(gpdm_precond_cl_create(&inner, &p, ok, NULL, &err) == GPDM_ERR_INVALID, "NULL out");
    gpdm_cl_energy_free(&inner);
    gpdm_cl_energy_free(&inner2);
    gpdm_precond_free(&p);
    free(P), free(mu);
}

int main(void)
{
    const int open_rc = test_cl_open(&ctx);
    if (open_rc >= 0) return open_rc;
    test_kernels();
    test_wrapper();
    test_errors();
    gpdm_cl_ctx_free(&ctx);
    return test_summary();
}
