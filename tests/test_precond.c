/* test_precond: the Laplace preconditioner of the sampler (gen/precond.h).
 * - the finite-difference band: on Gaussians E = 1/2 (x - mu)^T P (x - mu) with P banded
 *   over frames (coupling within GPDM_PRECOND_FRAMES frames, random entries), q = 1..4 and
 *   F = 1..9 and 40 free frames, tau 1 and 2.5, several centres per batch and batches of
 *   1..3 centres: L L^T = P / tau within 1e-7 relative (central differences of a linear
 *   gradient are exact but for rounding), delta = 0; the factor of a centre equals, bit for
 *   bit, the one built for it alone (batch position does not matter)
 * - window >= frames - 1 (the joint energy's dense Hessian): L L^T = P on dense P, q 1..3,
 *   F 1..9, kd = n - 1 and n groups
 * - an indefinite band gets the smallest delta that works (> 0, and L L^T = P + delta I);
 *   a band with no positive diagonal, a non-finite energy at a difference point, a failing
 *   callback and bad arguments give one-line errors
 * - transforms: to_z(to_x(z)) = z and rows_to_x / rows_to_z = the one-chain forms; the
 *   wrapped energy's gradient equals central differences of E(x(z)) on a non-quadratic
 *   energy (quartic term), and its E is E(x(z))
 * - HMC with the wrapper on an ill-conditioned banded Gaussian (condition number 1e6: a
 *   smoothness prior over frames, the shape of the GPDM's trajectory posterior): the sample
 *   mean and variance of the softest and the stiffest eigen-directions within 4 Monte Carlo
 *   standard errors of the known values, R-hat < 1.05, and the softest direction's ESS more
 *   than 10x plain HMC's in the same number of iterations. */
#include <lapacke.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/hmc_cl.h"
#include "gen/hmc.h"
#include "gen/mcmc_diag.h"
#include "gen/precond.h"
#include "test_util.h"

/* P (n x n row-major, symmetric): banded over frames of q with random couplings, made
 * diagonally dominant (shift > 0) or not. */
static double *band_matrix(int F, int q, double shift, uint64_t seed)
{
    const int n = F * q;
    double *P = calloc((size_t)n * n, sizeof *P);
    uint64_t s = seed;
    for (int i = 0; i < n; i++)
        for (int j = 0; j <= i; j++) {
            if (i / q - j / q > GPDM_PRECOND_FRAMES) continue;
            const double v = i == j ? 0 : test_urand(&s);
            P[i * n + j] = P[j * n + i] = v;
        }
    for (int i = 0; i < n; i++) {
        double r = 0;
        for (int j = 0; j < n; j++) r += fabs(P[i * n + j]);
        P[i * n + i] = r + shift;
    }
    return P;
}

/* max |(L L^T)_ij - A_ij| / max |A| over the band, A = P / tau + delta I */
static double factor_err(const gpdm_precond *p, int j, const double *P, double tau)
{
    const int n = p->n, ld = p->ldab;
    const double *ab = p->L + (size_t)j * ld * n;
    double amax = 0, emax = 0;
    for (int r = 0; r < n; r++)
        for (int c = 0; c <= r; c++) {
            double v = 0;
            for (int k = 0; k <= c; k++) {
                if (r - k > p->kd || c - k > p->kd) continue;
                v += ab[(r - k) + k * ld] * ab[(c - k) + k * ld];
            }
            const double a = P[r * n + c] / tau + (r == c ? p->delta[j] : 0);
            if (fabs(a) > amax) amax = fabs(a);
            if (fabs(v - a) > emax) emax = fabs(v - a);
        }
    return emax / amax;
}

static void test_band(void)
{
    int cases = 0, bad = 0;
    for (int q = 1; q <= 4; q++)
        for (int F = 1; F <= 40; F = F < 9 ? F + 1 : 41)
            for (int t = 0; t < 2; t++) {
                const double tau = t ? 2.5 : 1;
                const int n = F * q, J = 3;
                double *P = band_matrix(F, q, 0.5, 11 + q * 100 + F);
                double *mu = malloc(sizeof(double) * n), *cen = malloc(sizeof(double) * J * n);
                uint64_t s = 5;
                for (int i = 0; i < n; i++) mu[i] = test_urand(&s);
                for (int i = 0; i < J * n; i++) cen[i] = 3 * test_urand(&s);
                gpdm_hmc_gauss g = {n, mu, P, 1, INFINITY};
                for (int B = 1; B <= 3; B++) {
                    gpdm_precond p, one;
                    gpdm_err err;
                    int rc = gpdm_precond_build(&p, J, n, q, GPDM_PRECOND_FRAMES, cen, tau, gpdm_hmc_gauss_energy, &g, B, &err);
                    cases++;
                    if (!CHECK(rc == 0, "build q %d F %d B %d: %s", q, F, B, rc ? err.msg : "")) {
                        bad++;
                        continue;
                    }
                    CHECK(p.kd == ((GPDM_PRECOND_FRAMES + 1) * q - 1 < n - 1 ? (GPDM_PRECOND_FRAMES + 1) * q - 1 : n - 1),
                          "kd %d q %d n %d", p.kd, q, n);
                    for (int j = 0; j < J; j++) {
                        const double e = factor_err(&p, j, P, tau);
                        if (!CHECK(e < 1e-7 && p.delta[j] == 0, "q %d F %d tau %g centre %d: L L^T err %.3g delta %g", q, F, tau, j, e, p.delta[j]))
                            bad++;
                    }
                    /* centre 2 alone: the same factor bit for bit */
                    rc = gpdm_precond_build(&one, 1, n, q, GPDM_PRECOND_FRAMES, cen + 2 * n, tau, gpdm_hmc_gauss_energy, &g, 1, &err);
                    CHECK(rc == 0 && !memcmp(one.L, p.L + (size_t)2 * p.ldab * n, sizeof(double) * p.ldab * n),
                          "q %d F %d B %d: centre 2's factor depends on the batch", q, F, B);
                    gpdm_precond_free(&one);
                    gpdm_precond_free(&p);
                }
                free(P);
                free(mu);
                free(cen);
            }
    printf("band: %d builds, %d bad\n", cases, bad);
}

/* window >= F - 1: the dense Hessian (the joint energy's), each variable its own group */
static void test_dense(void)
{
    int bad = 0, cases = 0;
    for (int q = 1; q <= 3; q++)
        for (int F = 1; F <= 9; F++) {
            const int n = F * q;
            double *P = calloc((size_t)n * n, sizeof *P), *mu = calloc(n, sizeof(double));
            uint64_t s = 17 + F;
            for (int i = 0; i < n; i++)
                for (int j = 0; j < i; j++) P[i * n + j] = P[j * n + i] = test_urand(&s);
            for (int i = 0; i < n; i++) {
                double r = 0;
                for (int j = 0; j < n; j++) r += fabs(P[i * n + j]);
                P[i * n + i] = r + 1;
            }
            gpdm_hmc_gauss g = {n, mu, P, 1, INFINITY};
            gpdm_precond p;
            gpdm_err err;
            gpdm_err_clear(&err);
            const int rc = gpdm_precond_build(&p, 1, n, q, 1000, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err);
            cases++;
            if (!CHECK(rc == 0 && p.kd == n - 1 && p.window == F - 1 && gpdm_precond_groups(q, 1000, F) == n,
                       "dense q %d F %d: rc %d kd %d window %d", q, F, rc, rc ? -1 : p.kd, rc ? -1 : p.window))
                bad++;
            else if (!CHECK(factor_err(&p, 0, P, 1) < 1e-7, "dense q %d F %d: err %.3g", q, F, factor_err(&p, 0, P, 1)))
                bad++;
            if (!rc) gpdm_precond_free(&p);
            free(P), free(mu);
        }
    printf("dense: %d builds, %d bad\n", cases, bad);
}

static void test_indefinite_and_errors(void)
{
    const int F = 6, q = 2, n = F * q;
    double *P = band_matrix(F, q, 0.5, 3), *mu = calloc(n, sizeof(double));
    { /* shift to a smallest eigenvalue of -0.01: indefinite, mildly */
        double *A = malloc(sizeof(double) * n * n), ev[12];
        memcpy(A, P, sizeof(double) * n * n);
        LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'N', 'U', n, A, n, ev);
        for (int i = 0; i < n; i++) P[i * n + i] -= ev[0] + 0.01;
        free(A);
    }
    gpdm_hmc_gauss g = {n, mu, P, 1, INFINITY};
    gpdm_precond p;
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_precond_build(&p, 1, n, q, GPDM_PRECOND_FRAMES, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err);
    CHECK(rc == 0 && p.delta[0] > 0, "indefinite: rc %d delta %g", rc, rc ? 0 : p.delta[0]);
    if (!rc) {
        CHECK(factor_err(&p, 0, P, 1) < 1e-7, "indefinite: L L^T = P + delta I (err %.3g)", factor_err(&p, 0, P, 1));
        /* the smallest of the ladder: a tenth of it fails */
        double *ab = malloc(sizeof(double) * p.ldab * n);
        for (int c = 0; c < n; c++)
            for (int d = 0; d <= p.kd; d++)
                ab[d + c * p.ldab] = c + d < n && (c + d) / q - c / q <= GPDM_PRECOND_FRAMES ? P[(c + d) * n + c] + (d == 0 ? p.delta[0] / 10 : 0) : 0;
        CHECK(LAPACKE_dpbtrf(LAPACK_COL_MAJOR, 'L', n, p.kd, ab, p.ldab) != 0, "a tenth of delta %g also works", p.delta[0]);
        free(ab);
        gpdm_precond_free(&p);
    }
    for (int i = 0; i < n * n; i++) P[i] = -fabs(P[i]);
    gpdm_err_clear(&err);
    rc = gpdm_precond_build(&p, 1, n, q, GPDM_PRECOND_FRAMES, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err);
    CHECK(rc == GPDM_ERR_NUMERIC && strstr(err.msg, "no positive diagonal") && !strchr(err.msg, '\n'), "negative: rc %d '%s'", rc, err.msg);
    free(P);
    P = band_matrix(F, q, 0.5, 3);
    g.P = P;
    g.wall = 0.5 * 1e-4; /* E = +inf beyond x_0 > wall: the + step of the first group crosses it */
    gpdm_err_clear(&err);
    rc = gpdm_precond_build(&p, 1, n, q, GPDM_PRECOND_FRAMES, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err);
    CHECK(rc == GPDM_ERR_NUMERIC && strstr(err.msg, "non-finite energy") && strstr(err.msg, "centre 0"), "wall: rc %d '%s'", rc, err.msg);
    CHECK(gpdm_precond_build(&p, 0, n, q, GPDM_PRECOND_FRAMES, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err) == GPDM_ERR_INVALID, "J 0");
    CHECK(gpdm_precond_build(&p, 1, n + 1, q, GPDM_PRECOND_FRAMES, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err) == GPDM_ERR_INVALID, "n not a multiple of q");
    CHECK(gpdm_precond_build(&p, 1, n, q, GPDM_PRECOND_FRAMES, mu, 0, gpdm_hmc_gauss_energy, &g, 1, &err) == GPDM_ERR_INVALID, "tau 0");
    CHECK(gpdm_precond_build(&p, 1, n, q, GPDM_PRECOND_FRAMES, mu, 1, NULL, &g, 1, &err) == GPDM_ERR_INVALID, "no callback");
    CHECK(gpdm_precond_build(&p, 1, n, q, -1, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err) == GPDM_ERR_INVALID, "window -1");
    free(P);
    free(mu);
}

/* E = 1/2 (x - mu)^T P (x - mu) + 1/4 sum (x_i - mu_i)^4 */
typedef struct quartic {
    gpdm_hmc_gauss g;
} quartic;

static int quartic_energy(void *inst, int C, const double *x, double *E, double *grad)
{
    quartic *qt = inst;
    gpdm_hmc_gauss_energy(&qt->g, C, x, E, grad);
    const int n = qt->g.n;
    for (int c = 0; c < C; c++)
        for (int i = 0; i < n; i++) {
            const double d = x[c * n + i] - qt->g.mu[i];
            E[c] += 0.25 * d * d * d * d;
            grad[c * n + i] += d * d * d;
        }
    return 0;
}

static int failing_energy(void *inst, int C, const double *x, double *E, double *grad)
{
    (void)inst, (void)C, (void)x, (void)E, (void)grad;
    return GPDM_ERR_IO;
}

static void test_transforms(void)
{
    const int F = 7, q = 3, n = F * q, J = 2, C = 5;
    double *P = band_matrix(F, q, 2, 21), *mu = malloc(sizeof(double) * n);
    double *cen = malloc(sizeof(double) * J * n);
    uint64_t s = 9;
    for (int i = 0; i < n; i++) mu[i] = 0.3 * test_urand(&s);
    for (int i = 0; i < J * n; i++) cen[i] = mu[i % n] + 0.1 * test_urand(&s);
    quartic qt = {{n, mu, P, 1, INFINITY}};
    gpdm_precond p;
    gpdm_err err;
    gpdm_err_clear(&err);
    CHECK(gpdm_precond_build(&p, J, n, q, GPDM_PRECOND_FRAMES, cen, 1.5, failing_energy, NULL, 1, &err) == GPDM_ERR_IO &&
              strstr(err.msg, "energy callback failed"),
          "failing callback: '%s'", err.msg);
    if (!CHECK(gpdm_precond_build(&p, J, n, q, GPDM_PRECOND_FRAMES, cen, 1.5, quartic_energy, &qt, 2, &err) == 0, "build: %s", err.msg))
        return;
    const int cc[5] = {1, 0, 1, 1, 0};
    double *z = malloc(sizeof(double) * C * n), *x = malloc(sizeof(double) * C * n);
    double *z2 = malloc(sizeof(double) * C * n), *rows = malloc(sizeof(double) * C * n);
    for (int i = 0; i < C * n; i++) z[i] = test_urand(&s);
    double rt = 0;
    for (int c = 0; c < C; c++) {
        gpdm_precond_to_x(&p, cc[c], z + c * n, x + c * n);
        gpdm_precond_to_z(&p, cc[c], x + c * n, z2 + c * n);
        for (int i = 0; i < n; i++) rt = fmax(rt, fabs(z2[c * n + i] - z[c * n + i]));
    }
    CHECK(rt < 1e-10, "to_z(to_x(z)) = z: max err %.3g", rt);
    memcpy(rows, z, sizeof(double) * C * n);
    gpdm_precond_rows_to_x(&p, cc, C, 1, rows);
    CHECK(!memcmp(rows, x, sizeof(double) * C * n), "rows_to_x = to_x");
    gpdm_precond_rows_to_z(&p, cc, C, rows);
    double r2 = 0;
    for (int i = 0; i < C * n; i++) r2 = fmax(r2, fabs(rows[i] - z2[i]));
    CHECK(r2 == 0, "rows_to_z = to_z (%.3g)", r2);
    /* the wrapper: E(x(z)) and its gradient by central differences in z */
    gpdm_precond_energy w;
    CHECK(gpdm_precond_energy_init(&w, &p, C, cc, quartic_energy, &qt, &err) == 0, "wrapper init");
    double E[5], Ex[5], *g = malloc(sizeof(double) * C * n), *gx = malloc(sizeof(double) * C * n);
    gpdm_precond_energy_cb(&w, C, z, E, g);
    quartic_energy(&qt, C, x, Ex, gx);
    for (int c = 0; c < C; c++) CHECK_CLOSE(E[c], Ex[c], 1e-14, 1e-14, "wrapped E");
    double gerr = 0, gmax = 0;
    for (int c = 0; c < C; c++)
        for (int i = 0; i < n; i += 4) {
            double zp[64 * 4], Ep, Em, tmpg[64 * 4], xx[64 * 4];
            const double h = 1e-5;
            memcpy(zp, z + c * n, sizeof(double) * n);
            zp[i] += h;
            gpdm_precond_to_x(&p, cc[c], zp, xx);
            quartic_energy(&qt, 1, xx, &Ep, tmpg);
            zp[i] -= 2 * h;
            gpdm_precond_to_x(&p, cc[c], zp, xx);
            quartic_energy(&qt, 1, xx, &Em, tmpg);
            const double fd = (Ep - Em) / (2 * h);
            gerr = fmax(gerr, fabs(fd - g[c * n + i]));
            gmax = fmax(gmax, fabs(g[c * n + i]));
        }
    CHECK(gerr < 1e-6 * (1 + gmax), "wrapped gradient vs finite differences: err %.3g (|g| %.3g)", gerr, gmax);
    const int badcc[5] = {0, 0, 2, 0, 0};
    gpdm_precond_energy w2;
    gpdm_err_clear(&err);
    CHECK(gpdm_precond_energy_init(&w2, &p, C, badcc, quartic_energy, &qt, &err) == GPDM_ERR_INVALID &&
              strstr(err.msg, "chain 2"),
          "centre out of range: '%s'", err.msg);
    gpdm_precond_energy_free(&w);
    gpdm_precond_energy_free(&w);
    gpdm_precond_free(&p);
    gpdm_precond_free(&p);
    free(P), free(mu), free(cen), free(z), free(x), free(z2), free(rows), free(g), free(gx);
}

/* ---- HMC on an ill-conditioned banded Gaussian ------------------------------------------- */

/* P = k D^T D + e I, D the second difference over frames (each coordinate): the smoothness
 * prior whose soft directions are slow, smooth trajectories. */
static double *smooth_prior(int F, int q, double k, double e)
{
    const int n = F * q;
    double *P = calloc((size_t)n * n, sizeof *P);
    for (int t = 0; t < F; t++)
        for (int a = 0; a < 3; a++)
            for (int b = 0; b < 3; b++) {
                static const double w[3] = {1, -2, 1};
                const int fa = t - a, fb = t - b;
                if (fa < 0 || fb < 0) continue;
                for (int d = 0; d < q; d++) P[(fa * q + d) * n + fb * q + d] += k * w[a] * w[b];
            }
    for (int i = 0; i < n; i++) P[i * n + i] += e;
    return P;
}

static void run_hmc(const gpdm_hmc_gauss *g, const gpdm_precond *p, const int *cc, int C, int iters,
                    const double *v, double *proj /* OUT C x iters */)
{
    const int n = g->n;
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.seed = 7;
    o.n_warmup = 100;
    o.n_iter = iters;
    o.L = 10;
    o.eps0 = p ? 1 : 1e-2;
    o.adapt_mass = 1;
    double *x0 = calloc((size_t)C * n, sizeof *x0);
    gpdm_hmc h;
    gpdm_precond_energy w;
    gpdm_err err;
    int rc;
    if (p) {
        gpdm_precond_energy_init(&w, p, C, cc, gpdm_hmc_gauss_energy, (void *)g, &err);
        rc = gpdm_hmc_init(&h, C, n, &o, gpdm_precond_energy_cb, &w, x0, &err);
    } else {
        rc = gpdm_hmc_init(&h, C, n, &o, gpdm_hmc_gauss_energy, (void *)g, x0, &err);
    }
    if (!rc) rc = gpdm_hmc_run(&h, &err);
    CHECK(rc == 0, "hmc (%s): %s", p ? "precond" : "plain", rc ? err.msg : "");
    if (!rc) {
        double *d = h.res.draws;
        if (p) gpdm_precond_rows_to_x(p, cc, C, iters, d);
        for (int c = 0; c < C; c++)
            for (int k = 0; k < iters; k++) {
                double s = 0;
                for (int i = 0; i < n; i++) s += v[i] * (d[((size_t)c * iters + k) * n + i] - g->mu[i]);
                proj[c * iters + k] = s;
            }
    }
    gpdm_hmc_free(&h);
    if (p) gpdm_precond_energy_free(&w);
    free(x0);
}

static void test_hmc(void)
{
    const int F = 30, q = 2, n = F * q, C = 16, K = 200;
    double *P = smooth_prior(F, q, 1e4, 1e-2), *mu = malloc(sizeof(double) * n);
    for (int i = 0; i < n; i++) mu[i] = 0.1 * (i % 7);
    /* eigen-directions: softest and stiffest */
    double *A = malloc(sizeof(double) * n * n), *ev = malloc(sizeof(double) * n);
    memcpy(A, P, sizeof(double) * n * n);
    LAPACKE_dsyev(LAPACK_ROW_MAJOR, 'V', 'U', n, A, n, ev); /* columns of A: eigenvectors */
    printf("hmc target: n %d, eigenvalues %.3g .. %.3g (condition %.3g)\n", n, ev[0], ev[n - 1], ev[n - 1] / ev[0]);
    double *vs = malloc(sizeof(double) * n), *vh = malloc(sizeof(double) * n);
    for (int i = 0; i < n; i++) vs[i] = A[i * n + 0], vh[i] = A[i * n + n - 1];
    gpdm_hmc_gauss g = {n, mu, P, 1, INFINITY};
    gpdm_precond p;
    gpdm_err err;
    CHECK(gpdm_precond_build(&p, 1, n, q, GPDM_PRECOND_FRAMES, mu, 1, gpdm_hmc_gauss_energy, &g, 1, &err) == 0, "build");
    int *cc = calloc(C, sizeof(int));
    double *ps = malloc(sizeof(double) * C * K), *ph = malloc(sizeof(double) * C * K);
    double *ps0 = malloc(sizeof(double) * C * K);
    run_hmc(&g, &p, cc, C, K, vs, ps);
    run_hmc(&g, &p, cc, C, K, vh, ph);
    run_hmc(&g, NULL, cc, C, K, vs, ps0);
    const double *pr[2] = {ps, ph};
    const double var[2] = {1 / ev[0], 1 / ev[n - 1]};
    for (int t = 0; t < 2; t++) {
        gpdm_mcmc_diag dg;
        gpdm_mcmc_diag_compute(pr[t], C, K, &dg, &err);
        double m = 0, m2 = 0;
        for (int i = 0; i < C * K; i++) m += pr[t][i];
        m /= C * K;
        for (int i = 0; i < C * K; i++) m2 += (pr[t][i] - m) * (pr[t][i] - m);
        m2 /= C * K - 1;
        const double se_m = sqrt(var[t] / dg.ess_mean), se_v = var[t] * sqrt(2 / dg.ess_mean);
        CHECK(fabs(m) < 4 * se_m, "%s direction: mean %.4g, 4 MCSE %.4g", t ? "stiff" : "soft", m, 4 * se_m);
        CHECK(fabs(m2 - var[t]) < 4 * se_v, "%s direction: variance %.4g vs %.4g (4 MCSE %.3g)", t ? "stiff" : "soft", m2, var[t], 4 * se_v);
        CHECK(dg.rhat < 1.05, "%s direction: R-hat %.3f", t ? "stiff" : "soft", dg.rhat);
        printf("precond, %s direction: ESS %.0f of %d draws, R-hat %.3f\n", t ? "stiff" : "soft", dg.ess_bulk, C * K, dg.rhat);
    }
    gpdm_mcmc_diag d1, d0;
    gpdm_mcmc_diag_compute(ps, C, K, &d1, &err);
    gpdm_mcmc_diag_compute(ps0, C, K, &d0, &err);
    printf("soft direction ESS: plain %.1f, preconditioned %.1f\n", d0.ess_bulk, d1.ess_bulk);
    CHECK(d1.ess_bulk > 10 * d0.ess_bulk, "soft direction ESS: preconditioned %.1f vs plain %.1f", d1.ess_bulk, d0.ess_bulk);
    gpdm_precond_free(&p);
    free(P), free(mu), free(A), free(ev), free(vs), free(vh), free(cc), free(ps), free(ph), free(ps0);
}

int main(void)
{
    test_band();
    test_dense();
    test_indefinite_and_errors();
    test_transforms();
    test_hmc();
    return test_summary();
}
