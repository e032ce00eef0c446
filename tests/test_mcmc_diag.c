/* test_mcmc_diag: R-hat and ESS against Stan's own test vectors (shared/data/mcmc:
 * bern1..4.csv, expected values and tolerances from its README), the inverse normal CDF
 * against erfc to 1e-12, and properties on synthetic chains (AR(1) with known
 * autocorrelation time, shifted chains, degenerate input). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_rng.h"
#include "gen/mcmc_diag.h"
#include "test_util.h"

#define NCH  4
#define MAXD 1000

/* Reads column `col` (by name) of a Stan CSV, skipping '#' lines. Returns draws read. */
static int read_column(const char *path, const char *col, double *out, int cap)
{
    size_t len;
    char *text = test_read_file(path, &len);
    if (!text) return -1;
    int idx = -1, n = 0;
    char *save = NULL;
    for (char *line = strtok_r(text, "\n", &save); line; line = strtok_r(NULL, "\n", &save)) {
        size_t l = strlen(line);
        if (l && line[l - 1] == '\r') line[--l] = '\0';
        if (line[0] == '#' || l == 0) continue;
        char *fs = NULL;
        int k = 0;
        if (idx < 0) { /* header */
            for (char *f = strtok_r(line, ",", &fs); f; f = strtok_r(NULL, ",", &fs), k++)
                if (strcmp(f, col) == 0) idx = k;
            if (idx < 0) break;
            continue;
        }
        for (char *f = strtok_r(line, ",", &fs); f; f = strtok_r(NULL, ",", &fs), k++)
            if (k == idx && n < cap) {
                char *end;
                out[n++] = strtod(f, &end);
                if (*end) n = -1000000; /* junk: make the count check fail */
            }
    }
    free(text);
    return n;
}

static void test_stan_vectors(void)
{
    static const char *files[NCH] = {"mcmc/bern1.csv", "mcmc/bern2.csv", "mcmc/bern3.csv",
                                     "mcmc/bern4.csv"};
    static const struct {
        const char *col;
        double rhat_basic, rhat, ess_basic, ess_bulk, ess_tail, rhat_bulk, rhat_tail;
    } want[2] = {
        {"lp__", 1.00035489482, 1.00073, 1335.41366787, 1512.7684, 1591.9707, 1.0004457, 1.0007301},
        {"theta", 1.00721797217, 1.006789, 1377.5030282, 1407.5124, 1291.7131, 1.0067897,
         1.0005796},
    };
    double *x = malloc(sizeof(double) * NCH * MAXD);
    if (!x) {
        CHECK(0, "out of memory");
        return;
    }
    for (int q = 0; q < 2; q++) {
        int ok = 1;
        for (int c = 0; c < NCH; c++) {
            int n = read_column(test_data(files[c]), want[q].col, x + (size_t)c * MAXD, MAXD);
            ok &=
                CHECK(n == MAXD, "%s: %s: read %d draws, want %d", files[c], want[q].col, n, MAXD);
        }
        if (!ok) continue;
        gpdm_mcmc_diag d;
        gpdm_err err = {0};
        int st = gpdm_mcmc_diag_compute(x, NCH, MAXD, &d, &err);
        if (!CHECK(st == GPDM_OK, "diag %s: %s", want[q].col, err.msg)) continue;
        char w[64];
        printf("%s: rhat_basic %.12f rhat %.7f (bulk %.7f tail %.7f) ess_basic %.8f bulk %.5f "
               "tail %.5f mean %.5f mcse %.5f\n",
               want[q].col, d.rhat_basic, d.rhat, d.rhat_bulk, d.rhat_tail, d.ess_basic, d.ess_bulk,
               d.ess_tail, d.mean, d.mcse_mean);
        snprintf(w, sizeof w, "%s split R-hat", want[q].col);
        CHECK_CLOSE(d.rhat_basic, want[q].rhat_basic, 0, 1e-10, w);
        snprintf(w, sizeof w, "%s rank R-hat (max)", want[q].col);
        CHECK_CLOSE(d.rhat, want[q].rhat, 0, 1e-5, w);
        snprintf(w, sizeof w, "%s bulk R-hat", want[q].col);
        CHECK_CLOSE(d.rhat_bulk, want[q].rhat_bulk, 0, 1e-6, w);
        snprintf(w, sizeof w, "%s tail R-hat", want[q].col);
        CHECK_CLOSE(d.rhat_tail, want[q].rhat_tail, 0, 1e-6, w);
        snprintf(w, sizeof w, "%s ESS basic", want[q].col);
        CHECK_CLOSE(d.ess_basic, want[q].ess_basic, 0, 1e-8, w);
        snprintf(w, sizeof w, "%s bulk ESS", want[q].col);
        CHECK_CLOSE(d.ess_bulk, want[q].ess_bulk, 0, 1e-4, w);
        snprintf(w, sizeof w, "%s tail ESS", want[q].col);
        CHECK_CLOSE(d.ess_tail, want[q].ess_tail, 0, 1e-4, w);
        /* the individual entry points agree with the summary */
        double a, b;
        gpdm_mcmc_ess_basic(x, NCH, MAXD, 0, &a, NULL);
        CHECK(a == d.ess_basic, "gpdm_mcmc_ess_basic == summary");
        gpdm_mcmc_rhat_rank(x, NCH, MAXD, &a, &b, NULL);
        CHECK(a == d.rhat_bulk && b == d.rhat_tail, "gpdm_mcmc_rhat_rank == summary");
    }
    free(x);
}

static void test_inv_normal(void)
{
    double worst = 0, worst_p = 0;
    int nonmono = 0, asym = 0;
    double prev = -INFINITY;
    /* log grid 1e-300 .. 0.5 and its mirror */
    for (int k = 0; k <= 3000; k++) {
        double p = pow(10.0, -300.0 + k * (300.0 - log10(2.0)) / 3000.0);
        if (p > 0.5) p = 0.5;
        double x = gpdm_mcmc_inv_normal_cdf(p);
        double phi = 0.5 * erfc(-x / sqrt(2.0));
        double e = fabs(phi - p) / p;
        if (e > worst) worst = e, worst_p = p;
        if (!(x > prev)) nonmono++;
        prev = x;
        double q = 1.0 - p; /* rounded; 1 - q is exact */
        if (q < 1.0 && gpdm_mcmc_inv_normal_cdf(q) != -gpdm_mcmc_inv_normal_cdf(1.0 - q)) asym++;
    }
    /* uniform p in (0, 1), both halves, relative residual of the smaller tail */
    gpdm_rng r = gpdm_rng_make(7, 0);
    for (int k = 0; k < 100000; k++) {
        double p = gpdm_rng_uniform(r, 0, GPDM_RNG_TEST, (uint32_t)k);
        double x = gpdm_mcmc_inv_normal_cdf(p);
        double tail = p <= 0.5 ? p : 1.0 - p;
        double phi = 0.5 * erfc(fabs(x) / sqrt(2.0));
        double e = fabs(phi - tail) / tail;
        if ((p < 0.5) != (x < 0) && p != 0.5) e = INFINITY;
        if (e > worst) worst = e, worst_p = p;
    }
    printf("inv_normal_cdf: max relative residual |Phi(x) - p| / p = %.3g (at p = %.3g)\n", worst,
           worst_p);
    CHECK(worst <= 1e-12, "inverse normal CDF residual %.3g > 1e-12 at p = %.3g", worst, worst_p);
    CHECK(nonmono == 0, "inverse normal CDF not increasing at %d grid points", nonmono);
    CHECK(asym == 0, "inv(q) != -inv(1 - q) at %d points", asym);
    CHECK_CLOSE(gpdm_mcmc_inv_normal_cdf(0.975), 1.959963984540054, 1e-15, 0, "inv(0.975)");
    CHECK_CLOSE(gpdm_mcmc_inv_normal_cdf(1e-10), -6.361340902404056, 1e-14, 0, "inv(1e-10)");
    CHECK(gpdm_mcmc_inv_normal_cdf(0.5) == 0, "inv(0.5) = 0");
    CHECK(isinf(gpdm_mcmc_inv_normal_cdf(0.0)) && gpdm_mcmc_inv_normal_cdf(0.0) < 0,
          "inv(0) = -inf");
    CHECK(isinf(gpdm_mcmc_inv_normal_cdf(1.0)) && gpdm_mcmc_inv_normal_cdf(1.0) > 0,
          "inv(1) = +inf");
    CHECK(isnan(gpdm_mcmc_inv_normal_cdf(-0.1)) && isnan(gpdm_mcmc_inv_normal_cdf(1.5)) &&
              isnan(gpdm_mcmc_inv_normal_cdf(NAN)),
          "inv outside [0, 1] is NaN");
}

static void test_synthetic(void)
{
    enum { M = 8, N = 2000 };
    double *x = malloc(sizeof(double) * M * N);
    if (!x) {
        CHECK(0, "out of memory");
        return;
    }
    /* AR(1), phi = 0.5: tau = (1 + phi) / (1 - phi) = 3 */
    const double phi = 0.5;
    for (int m = 0; m < M; m++) {
        gpdm_rng r = gpdm_rng_make(11, (uint32_t)m);
        double v = gpdm_rng_normal(r, 0, GPDM_RNG_TEST, 0) / sqrt(1 - phi * phi);
        for (int i = 0; i < N; i++) {
            v = phi * v + gpdm_rng_normal(r, 1, GPDM_RNG_TEST, (uint32_t)i);
            x[(size_t)m * N + i] = v;
        }
    }
    gpdm_mcmc_diag d;
    gpdm_err err = {0};
    int st = gpdm_mcmc_diag_compute(x, M, N, &d, &err);
    CHECK(st == GPDM_OK, "AR(1): %s", err.msg);
    printf("AR(1) phi 0.5: ess_basic %.1f bulk %.1f tail %.1f (expect ~%d), rhat %.4f\n",
           d.ess_basic, d.ess_bulk, d.ess_tail, M * N / 3, d.rhat);
    CHECK(fabs(d.ess_basic / (M * N / 3.0) - 1) < 0.15, "AR(1) ESS %.1f vs S/3 = %.1f", d.ess_basic,
          M * N / 3.0);
    CHECK(fabs(d.ess_bulk / (M * N / 3.0) - 1) < 0.15, "AR(1) bulk ESS %.1f", d.ess_bulk);
    CHECK(d.rhat < 1.01 && d.rhat_basic < 1.01, "AR(1) R-hat %.4f / %.4f < 1.01", d.rhat,
          d.rhat_basic);
    /* antithetic chain: ESS above S (the log10 floor caps it) */
    for (int m = 0; m < M; m++) {
        gpdm_rng r = gpdm_rng_make(12, (uint32_t)m);
        double v = 0;
        for (int i = 0; i < N; i++) {
            v = -0.5 * v + gpdm_rng_normal(r, 1, GPDM_RNG_TEST, (uint32_t)i);
            x[(size_t)m * N + i] = v;
        }
    }
    double e;
    gpdm_mcmc_ess_basic(x, M, N, 0, &e, NULL);
    CHECK(e > M * N && e <= M * N * log10((double)M * N) + 1e-6,
          "antithetic AR(1): ESS %.1f in (S, S log10 S]", e);
    /* one chain shifted: R-hat flags it */
    for (int i = 0; i < N; i++)
        x[i] += 2.0;
    gpdm_mcmc_diag_compute(x, M, N, &d, NULL);
    CHECK(d.rhat_basic > 1.05 && d.rhat > 1.05, "shifted chain: R-hat %.3f / %.3f > 1.05",
          d.rhat_basic, d.rhat);
    /* a trend inside every chain: split R-hat sees it even with one chain */
    for (int i = 0; i < N; i++)
        x[i] = (double)i / N + 0.01 * sin(i);
    double rb;
    gpdm_mcmc_rhat_basic(x, 1, N, &rb, NULL);
    CHECK(rb > 1.5, "one trending chain: split R-hat %.3f > 1.5", rb);
    /* degenerate inputs */
    for (int i = 0; i < N; i++)
        x[i] = 1.0;
    gpdm_mcmc_diag_compute(x, M, N, &d, NULL);
    CHECK(isnan(d.rhat_basic) && isnan(d.ess_basic) && isnan(d.ess_bulk) && isnan(d.rhat),
          "a constant chain gives NaN");
    x[5] = NAN;
    gpdm_mcmc_diag_compute(x, M, N, &d, NULL);
    CHECK(isnan(d.rhat_basic) && isnan(d.ess_basic), "a NaN draw gives NaN");
    CHECK(gpdm_mcmc_diag_compute(x, 0, N, &d, NULL) == GPDM_ERR_INVALID &&
              gpdm_mcmc_diag_compute(x, M, 1, &d, NULL) == GPDM_ERR_INVALID &&
              gpdm_mcmc_diag_compute(NULL, M, N, &d, NULL) == GPDM_ERR_INVALID,
          "bad arguments are GPDM_ERR_INVALID");
    double few[6] = {1, 2, 3, 4, 5, 7};
    gpdm_mcmc_ess_bulk_tail(few, 1, 6, &e, &rb, NULL);
    CHECK(isnan(e) && isnan(rb), "fewer than 4 draws per split chain: ESS NaN");
    CHECK_CLOSE(gpdm_mcmc_quantile(few, 6, 0.5), 3.5, 0, 1e-15, "median type 7");
    CHECK_CLOSE(gpdm_mcmc_quantile(few, 6, 0.05), 1.25, 0, 1e-15, "q05 type 7");
    free(x);
}

int main(void)
{
    test_require_data();
    test_inv_normal();
    test_synthetic();
    test_stan_vectors();
    return test_summary();
}
