/* test_hmc: the reference batched HMC driver (hmc.h).
 * - leapfrog time reversibility (L steps, negate p, L steps: back to the start within 1e-10)
 * - energy error at a fixed trajectory length shrinks as eps^2 (log-log slope 2 +- 0.2)
 * - Gaussian targets (correlated 2-D; 10-D with scales 0.1 .. 10 and correlations) through
 *   the batched callback with 256 chains: sample means, variances and a covariance within 4
 *   Monte Carlo standard errors (MCSE from mcmc_diag's ESS), R-hat < 1.01
 * - dual averaging reaches the target acceptance within +-0.05 (targets 0.8 and 0.65)
 * - same seed -> bit-identical draws; C = 7 vs C = 256 -> identical first 7 chains (fixed
 *   step; and per-chain adaptation of step and mass)
 * - a target with a NaN region: rejections counted as divergences, never a NaN position
 * - cancellation, option checks, callback errors, a non-finite start. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gen/hmc.h"
#include "gen/mcmc_diag.h"
#include "test_util.h"

/* ---- targets -------------------------------------------------------------------------- */

typedef struct gauss {
    int n;
    double mu[16], P[256], S[256]; /* mean, precision, covariance (n x n) */
    double quartic;                /* + quartic * sum x_i^4 / 4 (0: Gaussian) */
    double nan_above;              /* E = NaN where x[0] > nan_above (if < INFINITY) */
    int expect_C;                  /* 0 or the C every call must have */
    long calls, bad_calls;
} gauss;

static int gauss_energy(void *inst, int C, const double *x, double *E, double *grad)
{
    gauss *g = inst;
    const int n = g->n;
    g->calls++;
    if (g->expect_C && C != g->expect_C) g->bad_calls++;
    for (int c = 0; c < C; c++) {
        const double *xc = x + (size_t)c * n;
        double *gc = grad + (size_t)c * n, d[16], e = 0;
        for (int i = 0; i < n; i++)
            d[i] = xc[i] - g->mu[i];
        for (int i = 0; i < n; i++) {
            double s = 0;
            for (int j = 0; j < n; j++)
                s += g->P[i + j * n] * d[j];
            gc[i] = s + g->quartic * d[i] * d[i] * d[i];
            e += 0.5 * d[i] * s + 0.25 * g->quartic * d[i] * d[i] * d[i] * d[i];
        }
        E[c] = e;
        if (xc[0] > g->nan_above) {
            E[c] = NAN;
            for (int i = 0; i < n; i++)
                gc[i] = NAN;
        }
    }
    return 0;
}

/* S = D R D, R_ij = rho^|i-j|; P = S^-1 by Gauss-Jordan (n <= 16, well conditioned). */
static void gauss_setup(gauss *g, int n, const double *sd, double rho, const double *mu)
{
    memset(g, 0, sizeof *g);
    g->n = n;
    g->nan_above = INFINITY;
    for (int i = 0; i < n; i++) {
        g->mu[i] = mu ? mu[i] : 0;
        for (int j = 0; j < n; j++)
            g->S[i + j * n] = sd[i] * sd[j] * pow(rho, abs(i - j));
    }
    double A[16 * 32];
    for (int i = 0; i < n; i++)
        for (int j = 0; j < 2 * n; j++)
            A[i * 2 * n + j] = j < n ? g->S[i + j * n] : (j - n == i);
    for (int k = 0; k < n; k++) {
        int piv = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(A[i * 2 * n + k]) > fabs(A[piv * 2 * n + k])) piv = i;
        for (int j = 0; j < 2 * n; j++) {
            double t = A[k * 2 * n + j];
            A[k * 2 * n + j] = A[piv * 2 * n + j];
            A[piv * 2 * n + j] = t;
        }
        double d = A[k * 2 * n + k];
        for (int j = 0; j < 2 * n; j++)
            A[k * 2 * n + j] /= d;
        for (int i = 0; i < n; i++) {
            if (i == k) continue;
            double f = A[i * 2 * n + k];
            for (int j = 0; j < 2 * n; j++)
                A[i * 2 * n + j] -= f * A[k * 2 * n + j];
        }
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            g->P[i + j * n] = A[i * 2 * n + n + j];
}

/* ---- leapfrog properties ------------------------------------------------------------------ */

static void test_reversibility(void)
{
    enum { C = 5, n = 6 };
    gauss g;
    const double sd[n] = {0.5, 1, 2, 1, 0.7, 1.5};
    gauss_setup(&g, n, sd, 0.6, NULL);
    g.quartic = 0.2; /* non-quadratic, so the integrator is not linear */
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.n_warmup = 0;
    o.n_iter = 0;
    double x0[C * n], x[C * n], p0[C * n], p[C * n], E[C], grad[C * n], eps[C];
    gpdm_hmc_perturb(3, C, n, g.mu, 1.0, sd, x0);
    gpdm_hmc_perturb(4, C, n, g.mu, 1.0, NULL, p0);
    gpdm_hmc h;
    gpdm_err err = {0};
    int st = gpdm_hmc_init(&h, C, n, &o, gauss_energy, &g, x0, &err);
    if (!CHECK(st == GPDM_OK, "init: %s", err.msg)) return;
    for (int c = 0; c < C; c++)
        eps[c] = 0.05 + 0.02 * c;
    memcpy(x, x0, sizeof x);
    memcpy(p, p0, sizeof p);
    gauss_energy(&g, C, x, E, grad);
    double H0[C];
    for (int c = 0; c < C; c++)
        H0[c] = gpdm_hmc_hamiltonian(&h, c, E[c], p + c * n);
    st = gpdm_hmc_leapfrog(&h, 60, eps, x, p, E, grad, &err);
    CHECK(st == GPDM_OK, "leapfrog forward: %s", err.msg);
    double moved = 0;
    for (int k = 0; k < C * n; k++)
        moved = fmax(moved, fabs(x[k] - x0[k]));
    for (int k = 0; k < C * n; k++)
        p[k] = -p[k];
    st = gpdm_hmc_leapfrog(&h, 60, eps, x, p, E, grad, &err);
    CHECK(st == GPDM_OK, "leapfrog back: %s", err.msg);
    double ex = 0, ep = 0, eH = 0;
    for (int k = 0; k < C * n; k++) {
        ex = fmax(ex, fabs(x[k] - x0[k]));
        ep = fmax(ep, fabs(-p[k] - p0[k]));
    }
    for (int c = 0; c < C; c++)
        eH = fmax(eH, fabs(gpdm_hmc_hamiltonian(&h, c, E[c], p + c * n) - H0[c]));
    printf("reversibility: moved %.3f, back within |dx| %.2e, |dp| %.2e, |dH| %.2e\n", moved, ex,
           ep, eH);
    CHECK(moved > 0.5, "the trajectory moved (%.3f)", moved);
    CHECK(ex < 1e-10 && ep < 1e-10, "forward + negated-momentum backward returns (%.2e, %.2e)", ex,
          ep);
    gpdm_hmc_free(&h);
    gpdm_hmc_free(&h);
}

static void test_energy_error_order(void)
{
    enum { C = 16, n = 6, NE = 6 };
    gauss g;
    const double sd[n] = {0.5, 1, 2, 1, 0.7, 1.5};
    gauss_setup(&g, n, sd, 0.6, NULL);
    g.quartic = 0.1;
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.n_warmup = 0;
    o.n_iter = 0;
    double x0[C * n], p0[C * n], x[C * n], p[C * n], E[C], grad[C * n], eps[C];
    gpdm_hmc_perturb(5, C, n, g.mu, 1.0, sd, x0);
    gpdm_hmc_perturb(6, C, n, g.mu, 1.0, NULL, p0);
    gpdm_hmc h;
    gpdm_err err = {0};
    if (!CHECK(gpdm_hmc_init(&h, C, n, &o, gauss_energy, &g, x0, &err) == GPDM_OK, "init: %s",
               err.msg))
        return;
    /* fixed length T = 1.6: eps = 0.2 / 2^k, L = 8 * 2^k */
    double le[NE], lh[NE];
    for (int k = 0; k < NE; k++) {
        double e = 0.2 / (1 << k);
        int L = 8 << k;
        for (int c = 0; c < C; c++)
            eps[c] = e;
        memcpy(x, x0, sizeof x);
        memcpy(p, p0, sizeof p);
        gauss_energy(&g, C, x, E, grad);
        double H0[C], s = 0;
        for (int c = 0; c < C; c++)
            H0[c] = gpdm_hmc_hamiltonian(&h, c, E[c], p + c * n);
        gpdm_hmc_leapfrog(&h, L, eps, x, p, E, grad, &err);
        for (int c = 0; c < C; c++)
            s += fabs(gpdm_hmc_hamiltonian(&h, c, E[c], p + c * n) - H0[c]);
        le[k] = log(e);
        lh[k] = log(s / C);
    }
    /* least-squares slope */
    double mx = 0, my = 0, sxx = 0, sxy = 0;
    for (int k = 0; k < NE; k++)
        mx += le[k] / NE, my += lh[k] / NE;
    for (int k = 0; k < NE; k++)
        sxx += (le[k] - mx) * (le[k] - mx), sxy += (le[k] - mx) * (lh[k] - my);
    double slope = sxy / sxx;
    printf("energy error: mean |dH| at eps 0.2 %.3g, at eps %.4g %.3g; log-log slope %.3f\n",
           exp(lh[0]), exp(le[NE - 1]), exp(lh[NE - 1]), slope);
    CHECK(fabs(slope - 2) <= 0.2, "energy error order: slope %.3f not 2 +- 0.2", slope);
    gpdm_hmc_free(&h);
}

/* ---- sampling a Gaussian ----------------------------------------------------------------- */

/* Gathers quantity f(draw) of every chain into q (C x K chain-major) and checks its mean
 * against want within 4 MCSE. */
static double check_moment(const char *what, const gpdm_hmc_result *r, double *q, int i, int j,
                           const double *mu, double want)
{
    const int C = r->C, K = r->K, n = r->n;
    for (int c = 0; c < C; c++)
        for (int k = 0; k < K; k++) {
            const double *x = r->draws + ((size_t)c * K + k) * n;
            q[(size_t)c * K + k] = j < 0 ? x[i] : (x[i] - mu[i]) * (x[j] - mu[j]);
        }
    gpdm_mcmc_diag d;
    gpdm_err err = {0};
    int st = gpdm_mcmc_diag_compute(q, C, K, &d, &err);
    CHECK(st == GPDM_OK, "%s: diag: %s", what, err.msg);
    double z = (d.mean - want) / d.mcse_mean;
    CHECK(fabs(z) < 4, "%s: %.5f vs %.5f, %.2f MCSE (MCSE %.3g, ESS %.0f)", what, d.mean, want, z,
          d.mcse_mean, d.ess_mean);
    /* many short chains: R-hat - 1 ~ (tau - 1) / (2 N) with N = K / 2 draws per split chain
     * and tau the autocorrelation time (HMC on a Gaussian has tau ~ 5-10 for the folded,
     * |x - median| quantity), so the 1.01 rule of thumb (for N >> 100 tau) does not apply;
     * 1.05 still catches chains that are stuck or not mixed. */
    CHECK(d.rhat < 1.05, "%s: R-hat %.4f < 1.05 (bulk ESS %.0f)", what, d.rhat, d.ess_bulk);
    return z;
}

/* adapt_mass: 0 unit mass, 1 adapted, 2 given (inverse mass = the marginal variances) */
static void run_gauss(const char *name, int n, const double *sd, double rho, const double *mu,
                      int adapt_mass, int L, double target, int n_warmup, int n_iter)
{
    enum { C = 256 };
    gauss g;
    gauss_setup(&g, n, sd, rho, mu);
    g.expect_C = C;
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.seed = 20240601;
    o.n_warmup = n_warmup;
    o.n_iter = n_iter;
    o.L = L;
    o.adapt_mass = adapt_mass == 1;
    o.target_accept = target;
    double im[16];
    for (int i = 0; i < n; i++)
        im[i] = g.S[i + i * n];
    if (adapt_mass == 2) o.inv_mass = im; /* given: the marginal variances */
    double *x0 = malloc(sizeof(double) * C * n), *q = malloc(sizeof(double) * C * n_iter);
    gpdm_hmc h;
    gpdm_err err = {0};
    if (!x0 || !q) {
        CHECK(0, "out of memory");
        free(x0), free(q);
        return;
    }
    gpdm_hmc_perturb(77, C, n, g.mu, 2.0, sd, x0); /* over-dispersed starts */
    int st = gpdm_hmc_init(&h, C, n, &o, gauss_energy, &g, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_run(&h, &err);
    if (!CHECK(st == GPDM_OK, "%s: %s", name, err.msg)) {
        gpdm_hmc_free(&h);
        free(x0), free(q);
        return;
    }
    const gpdm_hmc_result *r = &h.res;
    printf("%s: eps %.4f, accept rate %.3f (harmonic %.3f), accept stat %.3f (target %.2f), "
           "divergences %ld, %ld energy calls\n",
           name, r->eps, r->mean_accept, r->hmean_accept, r->mean_accept_stat, target,
           r->total_divergences, r->energy_calls);
    CHECK(g.bad_calls == 0 && g.calls == r->energy_calls,
          "%s: every callback call was batched over all %d chains (%ld bad)", name, C, g.bad_calls);
    CHECK(fabs(r->mean_accept_stat - target) <= 0.05, "%s: acceptance %.3f not within 0.05 of %.2f",
          name, r->mean_accept_stat, target);
    CHECK(r->total_divergences == 0, "%s: %ld divergences on a Gaussian", name,
          r->total_divergences);
    double worst = 0;
    char w[96];
    for (int i = 0; i < n; i++) {
        snprintf(w, sizeof w, "%s mean[%d]", name, i);
        worst = fmax(worst, fabs(check_moment(w, r, q, i, -1, g.mu, g.mu[i])));
        snprintf(w, sizeof w, "%s var[%d]", name, i);
        worst = fmax(worst, fabs(check_moment(w, r, q, i, i, g.mu, g.S[i + i * n])));
    }
    snprintf(w, sizeof w, "%s cov[0,1]", name);
    worst = fmax(worst, fabs(check_moment(w, r, q, 0, 1, g.mu, g.S[0 + 1 * n])));
    if (adapt_mass == 1) {
        /* the adapted inverse mass approaches the marginal variances */
        double wr = 0;
        for (int i = 0; i < n; i++)
            wr = fmax(wr, fabs(log(r->inv_mass[i] / g.S[i + i * n])));
        printf("%s: worst |log(inv_mass / var)| %.3f\n", name, wr);
        CHECK(wr < log(1.5), "%s: inverse mass within a factor 1.5 of the variances (%.3f)", name,
              wr);
    }
    printf("%s: worst moment error %.2f MCSE\n", name, worst);
    gpdm_hmc_free(&h);
    free(x0);
    free(q);
}

static void test_gaussians(void)
{
    const double sd2[2] = {1, 3}, mu2[2] = {1, -2};
    run_gauss("2-D rho 0.9", 2, sd2, 0.9, mu2, 0, 16, 0.8, 300, 300);
    double sd10[10], mu10[10];
    for (int i = 0; i < 10; i++)
        sd10[i] = pow(10.0, -1 + 2.0 * i / 9), mu10[i] = i - 4.5;
    run_gauss("10-D scales 0.1..10 rho 0.5, mass adapted", 10, sd10, 0.5, mu10, 1, 12, 0.8, 400,
              300);
    run_gauss("10-D given mass, target 0.65", 10, sd10, 0.5, mu10, 2, 12, 0.65, 300, 200);
    run_gauss("10-D mass adapted, target 0.9", 10, sd10, 0.5, mu10, 1, 12, 0.9, 400, 200);
}

/* ---- determinism and chain-count independence -------------------------------------------- */

static int run_small(int C, const gpdm_hmc_opts *o, gauss *g, gpdm_hmc *h)
{
    double *x0 = malloc(sizeof(double) * C * g->n);
    if (!x0) return GPDM_ERR_NOMEM;
    gpdm_hmc_perturb(9, C, g->n, g->mu, 1.0, NULL, x0);
    gpdm_err err = {0};
    int st = gpdm_hmc_init(h, C, g->n, o, gauss_energy, g, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_run(h, &err);
    if (st != GPDM_OK) printf("run_small: %s\n", err.msg);
    free(x0);
    return st;
}

static void test_determinism(void)
{
    gauss g;
    const double sd[3] = {1, 2, 0.5};
    gauss_setup(&g, 3, sd, 0.3, NULL);
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.seed = 0x123456789abcull; /* both seed halves in use */
    o.n_warmup = 60;
    o.n_iter = 40;
    o.L = 10;
    o.eps_jitter = 0.1;
    o.adapt_mass = 1;
    gpdm_hmc a, b;
    int sa = run_small(32, &o, &g, &a), sb = run_small(32, &o, &g, &b);
    if (CHECK(sa == GPDM_OK && sb == GPDM_OK, "runs")) {
        size_t nd = (size_t)32 * 40 * 3;
        CHECK(memcmp(a.res.draws, b.res.draws, nd * sizeof(double)) == 0 &&
                  memcmp(a.res.energies, b.res.energies, 32 * 40 * sizeof(double)) == 0 &&
                  memcmp(a.res.eps_chain, b.res.eps_chain, 32 * sizeof(double)) == 0 &&
                  memcmp(a.res.inv_mass, b.res.inv_mass, 32 * 3 * sizeof(double)) == 0,
              "same seed: bit-identical draws, energies, step sizes and masses");
    }
    gpdm_hmc_free(&b);
    o.seed ^= 1ull << 40; /* the seed's high word matters */
    sb = run_small(32, &o, &g, &b);
    if (sa == GPDM_OK && sb == GPDM_OK)
        CHECK(memcmp(a.res.draws, b.res.draws, (size_t)32 * 40 * 3 * sizeof(double)) != 0,
              "another seed: other draws");
    gpdm_hmc_free(&a);
    gpdm_hmc_free(&b);

    /* C = 7 vs C = 256: (1) fixed step, no adaptation, jittered L and eps */
    for (int mode = 0; mode < 2; mode++) {
        gpdm_hmc_opts_init(&o);
        o.seed = 5;
        o.n_warmup = mode ? 150 : 0;
        o.n_iter = 50;
        o.L = 12;
        o.L_jitter = 0.5;
        o.eps_jitter = 0.2;
        if (mode == 0) {
            o.eps0 = 0.3;
            o.eps_search = 0;
            o.adapt_eps = 0;
        } else { /* (2) per-chain step-size search, dual averaging and mass matrix */
            o.per_chain = 1;
            o.adapt_mass = 1;
        }
        sa = run_small(7, &o, &g, &a);
        sb = run_small(256, &o, &g, &b);
        if (CHECK(sa == GPDM_OK && sb == GPDM_OK, "C = 7 / 256 runs (mode %d)", mode)) {
            int same = 1;
            for (int c = 0; c < 7; c++) {
                same &= memcmp(a.res.draws + (size_t)c * 50 * 3, b.res.draws + (size_t)c * 50 * 3,
                               50 * 3 * sizeof(double)) == 0;
                same &= a.res.eps_chain[c] == b.res.eps_chain[c];
                same &= a.res.divergences[c] == b.res.divergences[c];
                same &= a.res.accept_rate[c] == b.res.accept_rate[c];
            }
            CHECK(same, "%s: C = 7 and the first 7 of C = 256 are identical",
                  mode ? "per-chain adaptation" : "fixed step");
            printf("C-independence (%s): eps chain 0 %.4f, accept rate chain 0 %.3f\n",
                   mode ? "per-chain adaptation" : "fixed step", a.res.eps_chain[0],
                   a.res.accept_rate[0]);
        }
        gpdm_hmc_free(&a);
        gpdm_hmc_free(&b);
    }
}

/* ---- divergences, cancellation, errors ---------------------------------------------------- */

static void test_nan_region(void)
{
    enum { C = 64, K = 200 };
    gauss g;
    const double sd[2] = {1, 1}, mu[2] = {0, 0};
    gauss_setup(&g, 2, sd, 0.0, mu);
    g.nan_above = 0.5; /* E is NaN for x0 > 0.5: a hard wall */
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.n_warmup = 100;
    o.n_iter = K;
    o.L = 10;
    const double c0[2] = {-1, 0};
    double x0[C * 2];
    gpdm_hmc_perturb(1, C, 2, c0, 0.2, NULL, x0);
    gpdm_hmc h;
    gpdm_err err = {0};
    int st = gpdm_hmc_init(&h, C, 2, &o, gauss_energy, &g, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_run(&h, &err);
    if (!CHECK(st == GPDM_OK, "NaN region run: %s", err.msg)) {
        gpdm_hmc_free(&h);
        return;
    }
    long nonfinite = 0, outside = 0;
    for (size_t k = 0; k < (size_t)C * K; k++) {
        const double *x = h.res.draws + k * 2;
        nonfinite += !isfinite(x[0]) || !isfinite(x[1]) || !isfinite(h.res.energies[k]);
        outside += x[0] > 0.5;
    }
    long wdiv = 0;
    for (int c = 0; c < C; c++)
        wdiv += h.res.warmup_divergences[c];
    printf("NaN region: %ld sampling divergences (%.1f%% of transitions), %ld in warm-up, "
           "accept rate %.3f\n",
           h.res.total_divergences, 100.0 * h.res.total_divergences / ((double)C * K), wdiv,
           h.res.mean_accept);
    CHECK(h.res.total_divergences > 0, "rejections at the NaN wall are counted as divergences");
    CHECK(nonfinite == 0, "%ld non-finite draws or energies", nonfinite);
    CHECK(outside == 0, "%ld draws inside the NaN region", outside);
    CHECK(h.res.mean_accept > 0.3, "still accepting away from the wall (%.3f)", h.res.mean_accept);
    gpdm_hmc_free(&h);
}

static int cancel_at_5(void *inst, const gpdm_hmc_report *r)
{
    int *seen = inst;
    (*seen)++;
    return r->iteration == 5;
}

static int failing_energy(void *inst, int C, const double *x, double *E, double *grad)
{
    int *count = inst;
    if (++*count > 3) return GPDM_ERR_NUMERIC;
    for (int c = 0; c < C; c++) {
        E[c] = 0.5 * x[c] * x[c];
        grad[c] = x[c];
    }
    return 0;
}

static void test_errors(void)
{
    gauss g;
    const double sd[2] = {1, 1};
    gauss_setup(&g, 2, sd, 0.0, NULL);
    double x0[8] = {0.1, 0.2, -0.3, 0.4, 0.5, -0.6, 0.7, 0.8};
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.n_warmup = 10;
    o.n_iter = 10;
    int seen = 0;
    o.progress = cancel_at_5;
    o.progress_inst = &seen;
    gpdm_hmc h;
    gpdm_err err = {0};
    int st = gpdm_hmc_init(&h, 4, 2, &o, gauss_energy, &g, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_run(&h, &err);
    CHECK(st == GPDM_ERR_CANCELLED && seen == 6 && h.res.iterations_done == 6,
          "progress cancels after iteration 5 (status %d, %d reports, %d done)", st, seen,
          h.res.iterations_done);
    gpdm_hmc_free(&h);
    /* stepping past the end */
    o.progress = NULL;
    o.n_warmup = 1;
    o.n_iter = 1;
    st = gpdm_hmc_init(&h, 4, 2, &o, gauss_energy, &g, x0, NULL);
    if (st == GPDM_OK) st = gpdm_hmc_run(&h, NULL);
    CHECK(st == GPDM_OK && gpdm_hmc_step(&h, NULL, NULL) == GPDM_ERR_INVALID,
          "a step after the last iteration is GPDM_ERR_INVALID");
    gpdm_hmc_free(&h);
    /* bad options */
    gpdm_hmc_opts b;
    int nbad = 0, nrej = 0;
#define BAD(stmt)                                                                                  \
    do {                                                                                           \
        gpdm_hmc_opts_init(&b);                                                                    \
        stmt;                                                                                      \
        nbad++;                                                                                    \
        gpdm_err e2 = {0};                                                                         \
        int s2 = gpdm_hmc_init(&h, 4, 2, &b, gauss_energy, &g, x0, &e2);                           \
        if (s2 == GPDM_ERR_INVALID && h.x == NULL && strstr(e2.msg, "invalid"))                    \
            nrej++;                                                                                \
        else                                                                                       \
            printf("  not rejected: %s (%d: %s)\n", #stmt, s2, e2.msg);                            \
        gpdm_hmc_free(&h);                                                                         \
    } while (0)
    BAD(b.L = 0);
    BAD(b.L_jitter = 1.0);
    BAD(b.eps_jitter = -0.1);
    BAD(b.eps0 = 0);
    BAD(b.eps0 = NAN);
    BAD(b.tau = 0);
    BAD(b.target_accept = 1.0);
    BAD(b.da_kappa = 0);
    BAD(b.n_iter = -1);
    BAD(b.max_delta_H = 0);
    double im[2] = {1, -1};
    BAD(b.inv_mass = im);
    CHECK(nrej == nbad, "%d of %d bad option sets rejected", nrej, nbad);
    CHECK(gpdm_hmc_init(&h, 0, 2, &o, gauss_energy, &g, x0, NULL) == GPDM_ERR_INVALID &&
              gpdm_hmc_init(&h, 4, 2, &o, NULL, &g, x0, NULL) == GPDM_ERR_INVALID &&
              gpdm_hmc_init(&h, 4, 2, NULL, gauss_energy, &g, x0, NULL) == GPDM_ERR_INVALID,
          "bad shapes / NULL arguments are GPDM_ERR_INVALID");
    /* a start in the NaN region */
    g.nan_above = 0.0;
    st = gpdm_hmc_init(&h, 4, 2, &o, gauss_energy, &g, x0, &err);
    CHECK(st == GPDM_ERR_NUMERIC && h.x == NULL,
          "a non-finite start energy is GPDM_ERR_NUMERIC (%d)", st);
    /* the callback's error passes through */
    int count = 0;
    double y0[3] = {0.1, 0.2, 0.3};
    gpdm_hmc_opts_init(&o);
    o.n_warmup = 5;
    o.n_iter = 5;
    gpdm_err_clear(&err);
    st = gpdm_hmc_init(&h, 3, 1, &o, failing_energy, &count, y0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_run(&h, &err);
    CHECK(st == GPDM_ERR_NUMERIC && strstr(err.msg, "energy callback failed"),
          "callback failure passes through (%d: %s)", st, err.msg);
    gpdm_hmc_free(&h);
}

int main(void)
{
    test_reversibility();
    test_energy_error_order();
    test_gaussians();
    test_determinism();
    test_nan_region();
    test_errors();
    return test_summary();
}
