/* test_hmc_cl: the OpenCL HMC driver (hmc_cl.h) against the reference driver (hmc.h) on
 * the Gaussian target E = 1/2 (x - mu)^T P (x - mu) (device provider and host callback of
 * hmc_cl.h), plus the "//@requires" source assembly of cl_program.h it relies on.
 * - exactness: C = 1, 7, 256 (n = 13, 354: not multiples of the work-group size), shared
 *   and per-chain adaptation, step-size search, dual averaging, mass windows, jitter,
 *   tau != 1, a given inverse mass: per iteration the same accept decisions, the same
 *   per-chain acceptance statistics and step sizes, and positions equal to 1e-9
 *   relative (max |a - b| / max(|b|, 1e-6)); also kept draws, energies, divergences,
 *   masses and energy-call counts at the end
 * - sample means, variances and a covariance over 256 chains within 4 Monte Carlo
 *   standard errors (MCSE from mcmc_diag's ESS), R-hat < 1.05 (as test_hmc)
 * - device leapfrog = host leapfrog; reversibility (L forward, negate p, L back: start
 *   within 1e-10)
 * - divergences (E = +INF beyond a wall; and H - H0 > max_delta_H) counted as the host
 *   counts them, never a NaN or walled position
 * - chain c's run does not depend on C (fixed step; per-chain adaptation) nor on the
 *   work-group size (GPDM_HMC_WG = 1, 2, 5, default)
 * - errors: bad options, NULL provider, non-finite start, a failing provider, step after
 *   the end, cancellation
 * - informal throughput: leapfrog steps/s for C = 256, n = 354 (diagonal and dense P)
 * Exit 77 (skip) when there is no OpenCL device or it lacks fp64. */
#include <lapacke.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_rng.h"
#include "gen/hmc.h"
#include "cl/hmc_cl.h"
#include "gen/mcmc_diag.h"
#include "test_util.h"

static gpdm_cl_ctx ctx;

/* ---- targets ------------------------------------------------------------------------------ */

typedef struct target {
    int n;
    double *mu, *P, *S; /* S = covariance (dense), P = S^-1 row-major (or diagonal) */
    gpdm_hmc_gauss g;
} target;

/* S = D R D with R_ij = rho^|i-j|, sd_i from 0.5 to 2 (dense) or P diagonal 1/sd^2. */
static int target_make(target *t, int n, int dense, double rho, uint64_t seed)
{
    memset(t, 0, sizeof *t);
    t->n = n;
    t->mu = malloc(sizeof(double) * n);
    t->S = malloc(sizeof(double) * n * n);
    t->P = malloc(sizeof(double) * (dense ? (size_t)n * n : (size_t)n));
    if (!t->mu || !t->S || !t->P) return GPDM_ERR_NOMEM;
    uint64_t s = seed;
    double *sd = malloc(sizeof(double) * n);
    if (!sd) return GPDM_ERR_NOMEM;
    for (int i = 0; i < n; i++) {
        t->mu[i] = 2 * test_urand(&s);
        sd[i] = 1.25 + 0.75 * test_urand(&s);
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            t->S[(size_t)i * n + j] = (dense || i == j) ? sd[i] * sd[j] * pow(rho, abs(i - j)) : 0;
    if (dense) {
        memcpy(t->P, t->S, sizeof(double) * n * n);
        lapack_int info = LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'L', n, t->P, n);
        if (info == 0) info = LAPACKE_dpotri(LAPACK_COL_MAJOR, 'L', n, t->P, n);
        if (info != 0) {
            free(sd);
            return GPDM_ERR_NUMERIC;
        }
        for (int j = 0; j < n; j++) /* lower (column-major) to full symmetric */
            for (int i = 0; i < j; i++)
                t->P[(size_t)j * n + i] = t->P[(size_t)i * n + j];
    } else {
        for (int i = 0; i < n; i++)
            t->P[i] = 1 / (sd[i] * sd[i]);
    }
    free(sd);
    t->g.n = n;
    t->g.mu = t->mu;
    t->g.P = t->P;
    t->g.dense = dense;
    t->g.wall = INFINITY;
    return GPDM_OK;
}

static void target_free(target *t)
{
    free(t->mu);
    free(t->P);
    free(t->S);
    memset(t, 0, sizeof *t);
}

static double max_rel(const double *a, const double *b, size_t n)
{
    double m = 0;
    for (size_t i = 0; i < n; i++) {
        double d = fabs(a[i] - b[i]) / fmax(fabs(b[i]), 1e-6);
        if (!(d <= m)) m = d; /* NaN wins */
    }
    return m;
}

static double *start_points(uint64_t seed, int C, const target *t, double scale)
{
    double *x0 = malloc(sizeof(double) * C * t->n);
    if (x0) gpdm_hmc_perturb(seed, C, t->n, t->mu, scale, NULL, x0);
    return x0;
}

/* ---- exactness against gpdm_hmc ------------------------------------------------------------ */

typedef struct cmp_stats {
    double x_rel, astat_rel, eps_rel;
    long decisions, decision_diff, bit_equal, values;
    int first_x, first_astat, first_eps; /* first iteration not bit-identical (-1: none) */
} cmp_stats;

/* Runs reference and device side by side, comparing after every iteration. */
static void compare_run(const char *name, int C, const target *t, const gpdm_hmc_opts *o,
                        const double *x0_in /* NULL: perturbed around mu */)
{
    gpdm_err err = {0};
    gpdm_hmc ref;
    gpdm_hmc_cl dev;
    gpdm_cl_energy prov;
    const int n = t->n;
    const size_t cn = (size_t)C * n;
    double *x0 = start_points(o->seed + 99, C, t, 1.0), *prev = malloc(sizeof(double) * cn);
    if (x0 && x0_in) memcpy(x0, x0_in, sizeof(double) * cn);
    if (!CHECK(x0 && prev, "alloc")) return;
    int st = gpdm_hmc_init(&ref, C, n, o, gpdm_hmc_gauss_energy, (void *)&t->g, x0, &err);
    if (!CHECK(st == GPDM_OK, "%s: host init: %s", name, err.msg)) return;
    st = gpdm_hmc_cl_gauss_create(&ctx, C, &t->g, &prov, &err);
    if (!CHECK(st == GPDM_OK, "%s: gauss provider: %s", name, err.msg)) return;
    st = gpdm_hmc_cl_init(&dev, &prov, o, x0, &err);
    if (!CHECK(st == GPDM_OK, "%s: device init: %s", name, err.msg)) return;
    CHECK(max_rel(dev.host.E, ref.E, C) == 0 && max_rel(dev.host.grad, ref.grad, cn) == 0,
          "%s: energy and gradient at x0 bit-identical host vs device", name);
    cmp_stats s = {0};
    s.first_x = s.first_astat = s.first_eps = -1;
    const int total = o->n_warmup + o->n_iter;
    int ok = 1;
    for (int it = 0; it < total && ok; it++) {
        gpdm_hmc_report rr, rd;
        memcpy(prev, ref.x, sizeof(double) * cn);
        int a = gpdm_hmc_step(&ref, &rr, &err);
        int b = a == GPDM_OK ? gpdm_hmc_cl_step(&dev, &rd, &err) : a;
        if (b == GPDM_OK) b = gpdm_hmc_cl_read_state(&dev, &err);
        if (!CHECK(a == GPDM_OK && b == GPDM_OK, "%s: iteration %d: %s", name, it, err.msg)) {
            ok = 0;
            break;
        }
        double xr = max_rel(dev.host.x, ref.x, cn);
        double ar = max_rel(dev.host.astat, ref.astat, C);
        double er = max_rel(dev.host.eps, ref.eps, C);
        if (xr > s.x_rel) s.x_rel = xr;
        if (ar > s.astat_rel) s.astat_rel = ar;
        if (er > s.eps_rel) s.eps_rel = er;
        if (s.first_x < 0 && memcmp(dev.host.x, ref.x, sizeof(double) * cn)) s.first_x = it;
        if (s.first_astat < 0 && memcmp(dev.host.astat, ref.astat, sizeof(double) * C))
            s.first_astat = it;
        if (s.first_eps < 0 && memcmp(dev.host.eps, ref.eps, sizeof(double) * C)) s.first_eps = it;
        for (int c = 0; c < C; c++) {
            int host_acc =
                memcmp(prev + (size_t)c * n, ref.x + (size_t)c * n, sizeof(double) * n) != 0;
            int dev_acc = dev.out_h[C + c] != 0;
            s.decisions++;
            s.decision_diff += host_acc != dev_acc;
        }
        for (size_t j = 0; j < cn; j++)
            s.bit_equal += memcmp(&dev.host.x[j], &ref.x[j], sizeof(double)) == 0;
        s.values += (long)cn;
        if (rr.divergences != rd.divergences || rr.total_divergences != rd.total_divergences ||
            fabs(rr.mean_accept - rd.mean_accept) > 1e-9 || fabs(rr.eps - rd.eps) > 1e-9 * rr.eps)
            ok = CHECK(0,
                       "%s: iteration %d: reports differ (div %ld/%ld, accept %.17g/%.17g, "
                       "eps %.17g/%.17g)",
                       name, it, rr.divergences, rd.divergences, rr.mean_accept, rd.mean_accept,
                       rr.eps, rd.eps);
        if (!(xr <= 1e-9))
            ok = CHECK(0, "%s: iteration %d: positions differ by %.3g", name, it, xr);
    }
    CHECK(s.decision_diff == 0, "%s: %ld accept decisions, %ld differ", name, s.decisions,
          s.decision_diff);
    CHECK(s.x_rel <= 1e-9 && s.astat_rel <= 1e-9 && s.eps_rel <= 1e-9,
          "%s: positions (%.3g), acceptance statistics (%.3g), step sizes (%.3g) within 1e-9", name,
          s.x_rel, s.astat_rel, s.eps_rel);
    const gpdm_hmc_result *rr = &ref.res, *rd = gpdm_hmc_cl_result(&dev);
    if (ok && rr->draws) {
        CHECK(max_rel(rd->draws, rr->draws, cn * o->n_iter) <= 1e-9 &&
                  max_rel(rd->energies, rr->energies, (size_t)C * o->n_iter) <= 1e-9,
              "%s: kept draws and energies within 1e-9", name);
    }
    int same_div = 1;
    for (int c = 0; c < C; c++)
        same_div &= rr->divergences[c] == rd->divergences[c] &&
                    rr->warmup_divergences[c] == rd->warmup_divergences[c] &&
                    rr->accept_rate[c] == rd->accept_rate[c];
    CHECK(same_div && rr->energy_calls == rd->energy_calls && rr->iterations_done == total &&
              rd->iterations_done == total,
          "%s: divergences, accept rates, energy calls (%ld, %ld) equal", name, rr->energy_calls,
          rd->energy_calls);
    CHECK(max_rel(rd->inv_mass, rr->inv_mass, cn) <= 1e-9 &&
              max_rel(rd->eps_chain, rr->eps_chain, C) <= 1e-9,
          "%s: final inverse masses and step sizes within 1e-9", name);
    printf("%-34s C %3d n %3d wg %2zu: %d it, %ld decisions, max rel x %.2g astat %.2g eps %.2g, "
           "%.1f%% of positions bit-identical (first difference: x %d, astat %d, eps %d), "
           "accept %.3f, eps %.4g, div %ld\n",
           name, C, n, dev.wg, total, s.decisions, s.x_rel, s.astat_rel, s.eps_rel,
           100.0 * s.bit_equal / (s.values ? s.values : 1), s.first_x, s.first_astat, s.first_eps,
           rr->mean_accept, rr->eps, rr->total_divergences);
    gpdm_hmc_cl_free(&dev);
    gpdm_hmc_cl_free(&dev); /* idempotent */
    gpdm_cl_energy_free(&prov);
    gpdm_hmc_free(&ref);
    free(x0);
    free(prev);
}

static void base_opts(gpdm_hmc_opts *o)
{
    gpdm_hmc_opts_init(o);
    o->seed = 0x5eed0000beefull; /* both halves of the seed in use */
    o->n_warmup = 30;            /* windows: 4 + 23 (mass update at 26, new search) + 3 */
    o->n_iter = 10;
    o->L = 8;
    o->L_jitter = 0.3;
    o->eps_jitter = 0.1;
    o->adapt_mass = 1;
}

static void test_exact(void)
{
    target t13, t354, t40;
    if (!CHECK(target_make(&t13, 13, 1, 0.4, 1) == GPDM_OK &&
                   target_make(&t354, 354, 1, 0.4, 2) == GPDM_OK &&
                   target_make(&t40, 40, 0, 0, 3) == GPDM_OK,
               "targets"))
        return;
    gpdm_hmc_opts o;
    base_opts(&o);
    compare_run("shared adaptation", 1, &t13, &o, NULL);
    compare_run("shared adaptation", 7, &t13, &o, NULL);
    compare_run("shared adaptation", 256, &t13, &o, NULL);
    o.per_chain = 1;
    compare_run("per-chain adaptation", 7, &t13, &o, NULL);
    compare_run("per-chain adaptation", 256, &t13, &o, NULL);
    base_opts(&o);
    o.tau = 2.5;
    double im[40];
    for (int i = 0; i < 40; i++)
        im[i] = 0.5 + 0.05 * i;
    o.inv_mass = im;
    o.adapt_mass = 0;
    o.n_warmup = 15;
    o.n_iter = 10;
    compare_run("tau 2.5, given inv_mass, diagonal", 7, &t40, &o, NULL);
    base_opts(&o);
    o.n_warmup = 20; /* windows 3 + 15 + 2 */
    o.n_iter = 5;
    o.L = 6;
    compare_run("shared adaptation", 7, &t354, &o, NULL);
    target_free(&t13);
    target_free(&t354);
    target_free(&t40);
}

/* ---- moments ------------------------------------------------------------------------------- */

static double check_moment(const char *what, const double *q, int C, int K, double truth)
{
    gpdm_mcmc_diag d;
    gpdm_err err = {0};
    if (!CHECK(gpdm_mcmc_diag_compute(q, C, K, &d, &err) == GPDM_OK, "diag %s: %s", what, err.msg))
        return INFINITY;
    double z = (d.mean - truth) / d.mcse_mean;
    /* R-hat < 1.05, not 1.01: with many short chains R-hat - 1 ~ (tau - 1) / K (test_hmc.c
     * explains); 1.05 still catches stuck or unmixed chains */
    CHECK(fabs(z) < 4 && d.rhat < 1.05,
          "%s: mean %.4f truth %.4f mcse %.4f (z %.2f), ess %.0f, "
          "rhat %.4f",
          what, d.mean, truth, d.mcse_mean, z, d.ess_mean, d.rhat);
    return z;
}

static void test_moments(void)
{
    target t;
    if (!CHECK(target_make(&t, 5, 1, 0.6, 11) == GPDM_OK, "target")) return;
    const int C = 256, n = 5, K = 200;
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.seed = 2024;
    o.n_warmup = 200;
    o.n_iter = K;
    o.L = 12;
    o.adapt_mass = 1;
    gpdm_err err = {0};
    gpdm_cl_energy prov;
    gpdm_hmc_cl dev;
    double *x0 = start_points(7, C, &t, 2.0), *q = malloc(sizeof(double) * C * K);
    int st = gpdm_hmc_cl_gauss_create(&ctx, C, &t.g, &prov, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_init(&dev, &prov, &o, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_run(&dev, &err);
    if (CHECK(st == GPDM_OK && q, "moments run: %s", err.msg)) {
        const gpdm_hmc_result *r = gpdm_hmc_cl_result(&dev);
        double zmax = 0;
        char what[64];
        for (int i = 0; i < n; i++) {
            for (int c = 0; c < C; c++)
                for (int k = 0; k < K; k++)
                    q[(size_t)c * K + k] = r->draws[((size_t)c * K + k) * n + i];
            snprintf(what, sizeof what, "mean x%d", i);
            zmax = fmax(zmax, fabs(check_moment(what, q, C, K, t.mu[i])));
            for (int c = 0; c < C; c++)
                for (int k = 0; k < K; k++) {
                    double d = r->draws[((size_t)c * K + k) * n + i] - t.mu[i];
                    q[(size_t)c * K + k] = d * d;
                }
            snprintf(what, sizeof what, "var x%d", i);
            zmax = fmax(zmax, fabs(check_moment(what, q, C, K, t.S[(size_t)i * n + i])));
        }
        for (int c = 0; c < C; c++)
            for (int k = 0; k < K; k++) {
                const double *x = r->draws + ((size_t)c * K + k) * n;
                q[(size_t)c * K + k] = (x[0] - t.mu[0]) * (x[1] - t.mu[1]);
            }
        zmax = fmax(zmax, fabs(check_moment("cov x0 x1", q, C, K, t.S[1])));
        int finite = 1;
        for (size_t j = 0; j < (size_t)C * K * n; j++)
            finite &= isfinite(r->draws[j]);
        CHECK(finite, "all draws finite");
        printf("moments (C 256, n 5, 200 draws each): 11 moments, max |z| %.2f, accept %.3f, "
               "eps %.3f, %ld leapfrog steps\n",
               zmax, r->mean_accept, r->eps, dev.leapfrog_steps);
        for (int c = 0; c < C; c++)
            q[c] = dev.host.x[(size_t)c * n + n - 1];
        CHECK(memcmp(dev.host.x + (size_t)(C - 1) * n, r->draws + ((size_t)(C - 1) * K + K - 1) * n,
                     sizeof(double) * n) == 0,
              "final positions (read at the end of run) = the last kept draw");
    }
    gpdm_hmc_cl_free(&dev);
    gpdm_cl_energy_free(&prov);
    free(x0);
    free(q);
    target_free(&t);
}

/* ---- leapfrog ------------------------------------------------------------------------------ */

static void test_leapfrog(void)
{
    target t;
    if (!CHECK(target_make(&t, 13, 1, 0.5, 21) == GPDM_OK, "target")) return;
    const int C = 7, n = 13, L = 25;
    const size_t cn = (size_t)C * n;
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    double im[13];
    for (int i = 0; i < n; i++)
        im[i] = 0.7 + 0.1 * i;
    o.inv_mass = im;
    o.tau = 1.5;
    gpdm_err err = {0};
    gpdm_cl_energy prov;
    gpdm_hmc_cl dev;
    gpdm_hmc ref;
    double *x0 = start_points(3, C, &t, 1.0);
    double x[7 * 13], p[7 * 13], p0[7 * 13], E[7], g[7 * 13], eps[7];
    double hx[7 * 13], hp[7 * 13], hE[7], hg[7 * 13];
    int st = gpdm_hmc_cl_gauss_create(&ctx, C, &t.g, &prov, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_init(&dev, &prov, &o, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_init(&ref, C, n, &o, gpdm_hmc_gauss_energy, &t.g, x0, &err);
    if (!CHECK(st == GPDM_OK, "leapfrog set-up: %s", err.msg)) return;
    for (int c = 0; c < C; c++) {
        gpdm_rng_normals(gpdm_rng_make(77, (uint32_t)c), 0, GPDM_RNG_TEST, 0, n, p0 + c * n);
        eps[c] = 0.05 + 0.02 * c;
    }
    memcpy(x, x0, sizeof x);
    memcpy(p, p0, sizeof p);
    gpdm_hmc_gauss_energy(&t.g, C, x, E, g);
    memcpy(hx, x, sizeof x);
    memcpy(hp, p, sizeof p);
    memcpy(hE, E, sizeof E);
    memcpy(hg, g, sizeof g);
    st = gpdm_hmc_cl_leapfrog(&dev, L, eps, x, p, E, g, &err);
    if (st == GPDM_OK) st = gpdm_hmc_leapfrog(&ref, L, eps, hx, hp, hE, hg, &err);
    if (!CHECK(st == GPDM_OK, "leapfrog: %s", err.msg)) return;
    double dx = max_rel(x, hx, cn), dp = max_rel(p, hp, cn);
    CHECK(dx <= 1e-12 && dp <= 1e-12 && max_rel(E, hE, C) <= 1e-12 && max_rel(g, hg, cn) <= 1e-12,
          "device leapfrog = host leapfrog (x %.2g, p %.2g; bit-identical: %s)", dx, dp,
          !memcmp(x, hx, sizeof x) && !memcmp(p, hp, sizeof p) ? "yes" : "no");
    double moved = 0;
    for (size_t j = 0; j < cn; j++)
        moved = fmax(moved, fabs(x[j] - x0[j]));
    for (size_t j = 0; j < cn; j++)
        p[j] = -p[j];
    st = gpdm_hmc_cl_leapfrog(&dev, L, eps, x, p, E, g, &err);
    if (CHECK(st == GPDM_OK, "leapfrog back: %s", err.msg)) {
        double ex = 0, ep = 0;
        for (size_t j = 0; j < cn; j++) {
            ex = fmax(ex, fabs(x[j] - x0[j]));
            ep = fmax(ep, fabs(-p[j] - p0[j]));
        }
        CHECK(moved > 0.1 && ex < 1e-10 && ep < 1e-10,
              "reversibility: moved %.3f, back within %.2g (x) %.2g (p)", moved, ex, ep);
        printf("leapfrog: device = host to %.2g; %d steps forward (moved %.3f) and back: %.2g\n",
               fmax(dx, dp), L, moved, ex);
    }
    gpdm_hmc_free(&ref);
    gpdm_hmc_cl_free(&dev);
    gpdm_cl_energy_free(&prov);
    free(x0);
    target_free(&t);
}

/* ---- divergences ----------------------------------------------------------------------------- */

static void test_divergences(void)
{
    target t;
    if (!CHECK(target_make(&t, 5, 1, 0.3, 31) == GPDM_OK, "target")) return;
    const int C = 64, n = 5;
    const double sd0 = sqrt(t.S[0]);
    t.g.wall = t.mu[0] + 0.5 * sd0;
    double *x0 = start_points(5, C, &t, 0.5);
    for (int c = 0; c < C; c++)
        x0[(size_t)c * n] = t.mu[0] - fabs(x0[(size_t)c * n] - t.mu[0]); /* below the wall */
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.seed = 8;
    o.n_warmup = 40;
    o.n_iter = 40;
    o.L = 10;
    compare_run("E = +INF beyond a wall", C, &t, &o, x0);
    gpdm_err err = {0};
    gpdm_cl_energy prov;
    gpdm_hmc_cl dev;
    int st = gpdm_hmc_cl_gauss_create(&ctx, C, &t.g, &prov, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_init(&dev, &prov, &o, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_run(&dev, &err);
    if (CHECK(st == GPDM_OK, "wall run: %s", err.msg)) {
        const gpdm_hmc_result *r = gpdm_hmc_cl_result(&dev);
        long wd = 0;
        for (int c = 0; c < C; c++)
            wd += r->warmup_divergences[c];
        int finite = 1, inside = 1;
        for (size_t j = 0; j < (size_t)C * o.n_iter; j++) {
            finite &= isfinite(r->energies[j]);
            for (int i = 0; i < n; i++)
                finite &= isfinite(r->draws[j * n + i]);
            inside &= r->draws[j * n] <= t.g.wall;
        }
        CHECK(r->total_divergences > 0 && wd > 0 && finite && inside,
              "wall: %ld sampling + %ld warm-up divergences, draws finite (%d) and inside (%d)",
              r->total_divergences, wd, finite, inside);
        printf("wall: %ld sampling divergences (%.1f%% of transitions), %ld in warm-up, accept "
               "rate %.3f\n",
               r->total_divergences, 100.0 * r->total_divergences / (C * o.n_iter), wd,
               r->mean_accept);
    }
    gpdm_hmc_cl_free(&dev);
    gpdm_cl_energy_free(&prov);
    /* divergence by the energy error: a fixed step far too large, small max_delta_H */
    t.g.wall = INFINITY;
    gpdm_hmc_opts_init(&o);
    o.seed = 9;
    o.n_warmup = 0;
    o.n_iter = 25;
    o.eps0 = 0.8;
    o.eps_search = 0;
    o.adapt_eps = 0;
    o.L = 6;
    o.max_delta_H = 0.5;
    compare_run("fixed eps 0.8, max_delta_H 0.5", 16, &t, &o, NULL);
    free(x0);
    target_free(&t);
}

/* ---- independence of C and of the work-group size ---------------------------------------------
 */

static int dev_run(int C, const target *t, const gpdm_hmc_opts *o, gpdm_hmc_cl *dev,
                   gpdm_cl_energy *prov)
{
    gpdm_err err = {0};
    double *x0 = start_points(17, C, t, 1.0);
    int st = x0 ? gpdm_hmc_cl_gauss_create(&ctx, C, &t->g, prov, &err) : GPDM_ERR_NOMEM;
    if (st == GPDM_OK) st = gpdm_hmc_cl_init(dev, prov, o, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_run(dev, &err);
    if (st != GPDM_OK) printf("dev_run: %s\n", err.msg);
    free(x0);
    return st;
}

static int same_chains(const gpdm_hmc_cl *a, const gpdm_hmc_cl *b, int nc)
{
    const gpdm_hmc_result *ra = &a->host.res, *rb = &b->host.res;
    const size_t per = (size_t)ra->K * ra->n;
    int same = 1;
    for (int c = 0; c < nc; c++) {
        same &= !memcmp(ra->draws + c * per, rb->draws + c * per, per * sizeof(double));
        same &= ra->eps_chain[c] == rb->eps_chain[c] && ra->divergences[c] == rb->divergences[c];
        same &= !memcmp(a->host.x + (size_t)c * ra->n, b->host.x + (size_t)c * ra->n,
                        ra->n * sizeof(double));
    }
    return same;
}

static void test_independence(void)
{
    target t;
    if (!CHECK(target_make(&t, 13, 1, 0.4, 41) == GPDM_OK, "target")) return;
    gpdm_hmc_opts o;
    for (int mode = 0; mode < 2; mode++) {
        gpdm_hmc_opts_init(&o);
        o.seed = 5;
        o.n_warmup = mode ? 60 : 0;
        o.n_iter = 20;
        o.L = 10;
        o.L_jitter = 0.5;
        o.eps_jitter = 0.2;
        if (mode == 0) {
            o.eps0 = 0.3;
            o.eps_search = 0;
            o.adapt_eps = 0;
        } else {
            o.per_chain = 1;
            o.adapt_mass = 1;
        }
        gpdm_hmc_cl a, b;
        gpdm_cl_energy pa, pb;
        int sa = dev_run(7, &t, &o, &a, &pa), sb = dev_run(256, &t, &o, &b, &pb);
        if (CHECK(sa == GPDM_OK && sb == GPDM_OK, "C = 7 / 256 runs"))
            CHECK(same_chains(&a, &b, 7), "%s: C = 7 and the first 7 of C = 256 bit-identical",
                  mode ? "per-chain adaptation" : "fixed step");
        gpdm_hmc_cl_free(&b);
        gpdm_cl_energy_free(&pb);
        if (mode == 1) { /* work-group sizes 1, 2 and 5 against the default */
            static const char *wgs[] = {"1", "2", "5"};
            for (int w = 0; w < 3; w++) {
                setenv("GPDM_HMC_WG", wgs[w], 1);
                sb = dev_run(7, &t, &o, &b, &pb);
                unsetenv("GPDM_HMC_WG");
                if (CHECK(sb == GPDM_OK, "wg %s run", wgs[w]))
                    CHECK(b.wg == (size_t)atoi(wgs[w]) && same_chains(&a, &b, 7),
                          "work-group size %zu gives the same run as %zu", b.wg, a.wg);
                gpdm_hmc_cl_free(&b);
                gpdm_cl_energy_free(&pb);
            }
        }
        gpdm_hmc_cl_free(&a);
        gpdm_cl_energy_free(&pa);
    }
    target_free(&t);
}

/* ---- errors --------------------------------------------------------------------------------- */

static int failing_enqueue(gpdm_cl_energy *e, cl_mem x, cl_mem E, cl_mem grad, gpdm_err *err)
{
    (void)x, (void)E, (void)grad;
    long *calls = e->state;
    if (++*calls > 3)
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "test provider: failing on purpose");
    gpdm_cl_energy *real = e + 1; /* the wrapper is prov[0], the real one prov[1] */
    return real->enqueue(real, x, E, grad, err);
}

static int stop_at_4(void *inst, const gpdm_hmc_report *r)
{
    int *calls = inst;
    ++*calls;
    return r->iteration == 4;
}

static void test_errors(void)
{
    target t;
    if (!CHECK(target_make(&t, 6, 0, 0, 51) == GPDM_OK, "target")) return;
    const int C = 3;
    gpdm_err err = {0};
    gpdm_cl_energy prov[2]; /* [0] wrapper, [1] the real provider (failing_enqueue) */
    gpdm_hmc_cl dev;
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.n_warmup = 5;
    o.n_iter = 5;
    double *x0 = start_points(1, C, &t, 1.0);
    int st = gpdm_hmc_cl_gauss_create(&ctx, C, &t.g, &prov[1], &err);
    if (!CHECK(st == GPDM_OK, "provider: %s", err.msg)) return;
    CHECK(gpdm_hmc_cl_init(&dev, NULL, &o, x0, &err) == GPDM_ERR_INVALID && dev.host.x == NULL,
          "NULL provider refused");
    o.L = 0;
    gpdm_err_clear(&err);
    CHECK(gpdm_hmc_cl_init(&dev, &prov[1], &o, x0, &err) == GPDM_ERR_INVALID &&
              strstr(err.msg, "L") && dev.k_begin == NULL,
          "bad options refused, nothing left allocated: %s", err.msg);
    o.L = 5;
    double bad0 = x0[0];
    x0[0] = NAN;
    gpdm_err_clear(&err);
    CHECK(gpdm_hmc_cl_init(&dev, &prov[1], &o, x0, &err) == GPDM_ERR_NUMERIC,
          "non-finite start refused: %s", err.msg);
    x0[0] = bad0;
    gpdm_hmc_cl_free(&dev);
    CHECK(gpdm_hmc_cl_step(&dev, NULL, &err) == GPDM_ERR_INVALID &&
              gpdm_hmc_cl_run(&dev, &err) == GPDM_ERR_INVALID,
          "step / run on a freed driver refused");

    /* a provider that fails on its 4th call: the status comes through */
    long calls = 0;
    prov[0] = prov[1];
    prov[0].enqueue = failing_enqueue;
    prov[0].free_state = NULL;
    prov[0].state = &calls;
    o.eps_search = 0;
    gpdm_err_clear(&err);
    st = gpdm_hmc_cl_init(&dev, &prov[0], &o, x0, &err);
    if (CHECK(st == GPDM_OK, "init with the failing provider: %s", err.msg)) {
        gpdm_err_clear(&err);
        st = gpdm_hmc_cl_run(&dev, &err);
        CHECK(st == GPDM_ERR_NUMERIC && strstr(err.msg, "on purpose"),
              "provider failure passed through: %d %s", st, err.msg);
    }
    gpdm_hmc_cl_free(&dev);

    /* cancellation, and the end of the run */
    int pcalls = 0;
    o.progress = stop_at_4;
    o.progress_inst = &pcalls;
    gpdm_err_clear(&err);
    st = gpdm_hmc_cl_init(&dev, &prov[1], &o, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_run(&dev, &err);
    CHECK(st == GPDM_ERR_CANCELLED && pcalls == 5 && dev.host.res.iterations_done == 5,
          "cancelled after iteration 4 (%d calls, %d done)", pcalls, dev.host.res.iterations_done);
    o.progress = NULL;
    gpdm_hmc_cl_free(&dev);
    gpdm_err_clear(&err);
    st = gpdm_hmc_cl_init(&dev, &prov[1], &o, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_run(&dev, &err);
    CHECK(st == GPDM_OK && gpdm_hmc_cl_step(&dev, NULL, &err) == GPDM_ERR_INVALID,
          "step after the last iteration refused");
    gpdm_hmc_cl_free(&dev);
    gpdm_cl_energy_free(&prov[1]);
    gpdm_cl_energy_free(&prov[1]);
    free(x0);
    target_free(&t);
}

/* ---- source assembly: //@requires ------------------------------------------------------------ */

static void test_requires(void)
{
    unsetenv("GPDM_CL_DIR");
    gpdm_err err = {0};
    char *src = NULL;
    int st = gpdm_cl_program_source("hmc.cl", NULL, &src, NULL, &err);
    if (CHECK(st == GPDM_OK && src, "hmc.cl source: %s", err.msg)) {
        const char *c = strstr(src, "#line 1 \"common.clh\"\n"),
                   *p = strstr(src, "#line 1 \"philox.clh\"\n"),
                   *h = strstr(src, "#line 1 \"hmc.cl\"\n");
        CHECK(c && p && h && c < p && p < h && strstr(p, "gpdm_philox4x32_10") < h,
              "hmc.cl: common.clh, then philox.clh (required), then hmc.cl");
    }
    free(src);
    src = NULL;
    char dir[256], path[512];
    snprintf(dir, sizeof dir, "%s", test_tmpdir());
    static const struct {
        const char *name, *text;
    } files[] = {
        {"common.clh", "/* C */\n"},
        {"a.clh", "/* A */"},
        {"b.clh", "/* B */\n"},
        {"k.cl", "//@requires b.clh a.clh\n/* K */\n//@requires a.clh common.clh b.clh\n"},
        {"self.cl", "//@requires self.cl\n"},
        {"bad.cl", "//@requiresa.clh\n"},
        {"missing.cl", "//@requires nothere.clh\n"},
        {"slash.cl", "//@requires ../a.clh\n"},
        {"plain.cl", "// @requires a.clh (not a directive: a space after //)\n"},
    };
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, files[i].name);
        test_write_file(path, files[i].text, strlen(files[i].text));
    }
    setenv("GPDM_CL_DIR", dir, 1);
    st = gpdm_cl_program_source("k.cl", NULL, &src, NULL, &err);
    CHECK(st == GPDM_OK && src &&
              strstr(src, "#line 1 \"common.clh\"\n/* C */\n#line 1 \"b.clh\"\n/* B */\n"
                          "#line 1 \"a.clh\"\n/* A */\n#line 1 \"k.cl\"\n//@requires b.clh") &&
              !strstr(strstr(src, "/* A */") + 1, "/* A */"),
          "requires: order of first appearance, each once, common.clh not repeated: %s",
          src ? src : err.msg);
    free(src);
    src = NULL;
    static const struct {
        const char *file;
        int code;
    } bad[] = {{"self.cl", GPDM_ERR_INVALID},
               {"bad.cl", GPDM_ERR_INVALID},
               {"missing.cl", GPDM_ERR_IO},
               {"slash.cl", GPDM_ERR_INVALID}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        gpdm_err_clear(&err);
        st = gpdm_cl_program_source(bad[i].file, NULL, &src, NULL, &err);
        CHECK(st == bad[i].code && !src, "%s refused (%d): %s", bad[i].file, st, err.msg);
        free(src);
        src = NULL;
    }
    gpdm_err_clear(&err);
    st = gpdm_cl_program_source("plain.cl", NULL, &src, NULL, &err);
    CHECK(st == GPDM_OK && src && !strstr(src, "/* A */"), "'// @requires' is only a comment");
    free(src);
    unsetenv("GPDM_CL_DIR");
}

/* ---- throughput (informal) --------------------------------------------------------------------
 */

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void bench(int dense)
{
    const int C = 256, n = 354;
    target t;
    if (!CHECK(target_make(&t, n, dense, 0.4, 61) == GPDM_OK, "bench target")) return;
    const char *env = getenv("GPDM_HMC_CL_BENCH");
    const int iters = env && atoi(env) > 0 ? atoi(env) : (dense ? 1 : 4);
    gpdm_hmc_opts o;
    gpdm_hmc_opts_init(&o);
    o.n_warmup = 0;
    o.n_iter = iters + 1;
    o.L = dense ? 5 : 20;
    o.L_jitter = 0;
    o.eps_search = 0;
    o.adapt_eps = 0;
    o.eps0 = 0.1;
    o.keep_draws = 0;
    gpdm_err err = {0};
    gpdm_cl_energy prov;
    gpdm_hmc_cl dev;
    double *x0 = start_points(1, C, &t, 1.0);
    int st = gpdm_hmc_cl_gauss_create(&ctx, C, &t.g, &prov, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_init(&dev, &prov, &o, x0, &err);
    if (st == GPDM_OK) st = gpdm_hmc_cl_step(&dev, NULL, &err); /* warm */
    if (CHECK(st == GPDM_OK, "bench set-up: %s", err.msg)) {
        long s0 = dev.leapfrog_steps;
        double t0 = now();
        for (int i = 0; i < iters && st == GPDM_OK; i++)
            st = gpdm_hmc_cl_step(&dev, NULL, &err);
        double dt = now() - t0;
        long steps = dev.leapfrog_steps - s0;
        CHECK(st == GPDM_OK, "bench: %s", err.msg);
        printf("throughput (%s P, C %d, n %d, %s): %ld leapfrog steps in %.3f s = %.1f steps/s "
               "(%.0f chain-steps/s, %.2f GFLOP/s in the energy)\n",
               dense ? "dense" : "diagonal", C, n, ctx.info.name, steps, dt, steps / dt,
               steps * C / dt, steps * prov.flops_per_eval / dt * 1e-9);
    }
    gpdm_hmc_cl_free(&dev);
    gpdm_cl_energy_free(&prov);
    free(x0);
    target_free(&t);
}

static void timed(const char *name, void (*f)(void))
{
    const char *only = getenv("GPDM_TEST_ONLY");
    if (only && *only && !strstr(only, name)) return;
    double t0 = now();
    f();
    printf("[%s: %.2f s]\n", name, now() - t0);
}

static void bench_diag(void)
{
    bench(0);
}
static void bench_dense(void)
{
    bench(1);
}

int main(void)
{
    setvbuf(stdout, NULL, _IONBF, 0);
    unsetenv("GPDM_HMC_WG");
    test_requires();
    const int open_rc = test_cl_open(&ctx);
    if (open_rc >= 0) return open_rc;
    timed("exact", test_exact);
    timed("leapfrog", test_leapfrog);
    timed("moments", test_moments);
    timed("divergences", test_divergences);
    timed("independence", test_independence);
    timed("errors", test_errors);
    timed("bench_diag", bench_diag);
    timed("bench_dense", bench_dense);
    gpdm_cl_ctx_free(&ctx);
    return test_summary();
}
