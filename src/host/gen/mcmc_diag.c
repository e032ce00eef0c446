/* mcmc_diag: R-hat and ESS after Vehtari et al. (2021), Stan 2.35's formulas. */
#include "gen/mcmc_diag.h"

#include <limits.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* ---- inverse normal CDF ------------------------------------------------------------------ */

static double inv_lower(double p) /* 0 < p <= 1/2 */
{
    static const double a[6] = {-3.969683028665376e+01, 2.209460984245205e+02,
                                -2.759285104469687e+02, 1.383577518672690e+02,
                                -3.066479806614716e+01, 2.506628277459239e+00};
    static const double b[5] = {-5.447609879822406e+01, 1.615858368580409e+02,
                                -1.556989798598866e+02, 6.680131188771972e+01,
                                -1.328068155288572e+01};
    static const double c[6] = {-7.784894002430293e-03, -3.223964580411365e-01,
                                -2.400758277161838e+00, -2.549732539343734e+00,
                                4.374664141464968e+00,  2.938163982698783e+00};
    static const double d[4] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                                3.754408661907416e+00};
    double x;
    if (p < 0.02425) {
        double q = sqrt(-2.0 * log(p));
        x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
            ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1.0);
    } else {
        double q = p - 0.5, r = q * q;
        x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
            (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1.0);
    }
    /* one Halley step on F(x) = Phi(x) - p, Phi(x) = erfc(-x / sqrt 2) / 2 (no cancellation
     * for x <= 0); skipped where exp(x^2 / 2) would overflow */
    double h = 0.5 * x * x;
    if (h < 700.0) {
        double e = 0.5 * erfc(-x / sqrt(2.0)) - p;
        double u = e * 2.5066282746310002 * exp(h); /* sqrt(2 pi) */
        x = x - u / (1.0 + 0.5 * x * u);
    }
    return x;
}

double gpdm_mcmc_inv_normal_cdf(double p)
{
    if (!(p >= 0.0 && p <= 1.0)) return NAN;
    if (p == 0.0) return -INFINITY;
    if (p == 1.0) return INFINITY;
    if (p > 0.5) return -inv_lower(1.0 - p);
    return inv_lower(p);
}

/* ---- helpers ------------------------------------------------------------------------------ */

static int cmp_double(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double quantile_sorted(const double *s, int n, double p)
{
    double index = (n - 1) * p;
    int lo = (int)floor(index), hi = (int)ceil(index);
    double h = index - lo;
    return (1 - h) * s[lo] + h * s[hi];
}

double gpdm_mcmc_quantile(const double *x, int n, double p)
{
    if (!x || n < 1 || !(p >= 0 && p <= 1)) return NAN;
    double *s = malloc(sizeof(double) * (size_t)n);
    if (!s) return NAN;
    memcpy(s, x, sizeof(double) * (size_t)n);
    qsort(s, (size_t)n, sizeof(double), cmp_double);
    double q = quantile_sorted(s, n, p);
    free(s);
    return q;
}

static int check_args(const char *what, const double *x, int M, int N, gpdm_err *err)
{
    if (!x || M < 1 || N < 2)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: need x != NULL, M >= 1, N >= 2 (M %d, N %d)", what, M, N);
    if ((size_t)M * (size_t)N > (size_t)INT_MAX)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: more than INT_MAX draws", what);
    return GPDM_OK;
}

/* 1 if every draw is finite and no chain (M chains of N) is constant. */
static int finite_and_varies(const double *x, int M, int N)
{
    for (int m = 0; m < M; m++) {
        const double *c = x + (size_t)m * N;
        int varies = 0;
        for (int i = 0; i < N; i++) {
            if (!isfinite(c[i])) return 0;
            if (c[i] != c[0]) varies = 1;
        }
        if (!varies) return 0;
    }
    return 1;
}

/* The 2M split chains of N/2 (floor) into y (2M x h, chain-major). Returns h. */
static int split_into(const double *x, int M, int N, double *y)
{
    int h = N / 2;
    for (int m = 0; m < M; m++) {
        memcpy(y + (size_t)(2 * m) * h, x + (size_t)m * N, sizeof(double) * (size_t)h);
        memcpy(y + (size_t)(2 * m + 1) * h, x + (size_t)m * N + h, sizeof(double) * (size_t)h);
    }
    return h;
}

/* Stan's rhat.hpp on M chains of N. */
static double rhat_core(const double *x, int M, int N)
{
    double mean_of_means = 0, W = 0, B = 0;
    for (int m = 0; m < M; m++) {
        const double *c = x + (size_t)m * N;
        double s = 0;
        for (int i = 0; i < N; i++)
            s += c[i];
        mean_of_means += s / N;
    }
    mean_of_means /= M;
    for (int m = 0; m < M; m++) {
        const double *c = x + (size_t)m * N;
        double s = 0, ss = 0;
        for (int i = 0; i < N; i++)
            s += c[i];
        double mu = s / N;
        for (int i = 0; i < N; i++)
            ss += (c[i] - mu) * (c[i] - mu);
        W += ss / (N - 1.0);
        B += (mu - mean_of_means) * (mu - mean_of_means);
    }
    B = N * B / (M - 1.0);
    W /= M;
    return sqrt((B / W + N - 1) / N);
}

/* Lag-t autocovariance (1/N normalisation) of a centred chain d. */
static double acov_lag(const double *d, int N, int t)
{
    double s = 0;
    for (int i = 0; i + t < N; i++)
        s += d[i] * d[i + t];
    return s / N;
}

/* Stan's ess.hpp (stan-dev/stan 9048555) on M chains of N. work: M N + N doubles. */
static double ess_core(const double *x, int M, int N, double *work)
{
    if (N < 4) return NAN;
    double *d = work;                   /* centred chains */
    double *rho = work + (size_t)M * N; /* N */
    double W = 0, mean_all = 0, var_means = 0;
    for (int m = 0; m < M; m++) {
        const double *c = x + (size_t)m * N;
        double s = 0;
        for (int i = 0; i < N; i++)
            s += c[i];
        mean_all += s / N;
    }
    mean_all /= M;
    for (int m = 0; m < M; m++) {
        const double *c = x + (size_t)m * N;
        double *dm = d + (size_t)m * N;
        double s = 0;
        for (int i = 0; i < N; i++)
            s += c[i];
        double mu = s / N;
        for (int i = 0; i < N; i++)
            dm[i] = c[i] - mu;
        W += acov_lag(dm, N, 0) * N / (N - 1.0);
        var_means += (mu - mean_all) * (mu - mean_all);
    }
    W /= M;
    double var_plus = W * (N - 1.0) / N;
    if (M > 1) var_plus += var_means / (M - 1.0);
    if (!isfinite(var_plus) || var_plus <= 0) return NAN;

#define MEAN_ACOV(lag, out)                                                                        \
    do {                                                                                           \
        double s_ = 0;                                                                             \
        for (int m_ = 0; m_ < M; m_++)                                                             \
            s_ += acov_lag(d + (size_t)m_ * N, N, (lag));                                          \
        (out) = s_ / M;                                                                            \
    } while (0)

    for (int i = 0; i < N; i++)
        rho[i] = 0;
    double rho_even = 1.0, rho_odd, a;
    rho[0] = rho_even;
    MEAN_ACOV(1, a);
    rho_odd = 1 - (W - a) / var_plus;
    rho[1] = rho_odd;
    int t = 1;
    while (t < N - 4 && rho_even + rho_odd > 0 && !isnan(rho_even + rho_odd)) {
        MEAN_ACOV(t + 1, a);
        rho_even = 1 - (W - a) / var_plus;
        MEAN_ACOV(t + 2, a);
        rho_odd = 1 - (W - a) / var_plus;
        if (rho_even + rho_odd >= 0) {
            rho[t + 1] = rho_even;
            rho[t + 2] = rho_odd;
        }
        /* initial positive sequence -> initial monotone sequence */
        if (rho[t + 1] + rho[t + 2] > rho[t - 1] + rho[t]) {
            rho[t + 1] = (rho[t - 1] + rho[t]) / 2;
            rho[t + 2] = rho[t + 1];
        }
        t += 2;
    }
#undef MEAN_ACOV
    int max_t = t;
    if (rho_even > 0) rho[max_t + 1] = rho_even; /* antithetic case, Vehtari et al. p. 8 */
    double S = (double)M * N;
    double sum = 0;
    for (int i = 0; i < max_t; i++)
        sum += rho[i];
    double tau = -1 + 2 * sum + rho[max_t + 1];
    double floor_tau = 1 / log10(S);
    if (tau < floor_tau) tau = floor_tau;
    return S / tau;
}

typedef struct pair_di {
    double v;
    size_t i;
} pair_di;

static int cmp_pair(const void *a, const void *b)
{
    const pair_di *x = a, *y = b;
    if (x->v < y->v) return -1;
    if (x->v > y->v) return 1;
    return (x->i > y->i) - (x->i < y->i);
}

/* Rank normalisation of S values in place (rank_normalization.hpp). */
static int rank_normalise(double *y, size_t S)
{
    pair_di *p = malloc(sizeof *p * S);
    if (!p) return GPDM_ERR_NOMEM;
    for (size_t i = 0; i < S; i++)
        p[i].v = y[i], p[i].i = i;
    qsort(p, S, sizeof *p, cmp_pair);
    for (size_t i = 0; i < S;) {
        size_t j = i + 1;
        double sum_ranks = (double)j;
        size_t count = 1;
        while (j < S && p[j].v == p[i].v) {
            sum_ranks += (double)(j + 1);
            j++;
            count++;
        }
        double avg = sum_ranks / (double)count;
        double z = gpdm_mcmc_inv_normal_cdf((avg - 0.375) / ((double)S + 0.25));
        for (size_t k = i; k < j; k++)
            y[p[k].i] = z;
        i = j;
    }
    free(p);
    return GPDM_OK;
}

/* ---- public ------------------------------------------------------------------------------ */

int gpdm_mcmc_rhat_basic(const double *x, int M, int N, double *out, gpdm_err *err)
{
    int st = check_args("gpdm_mcmc_rhat_basic", x, M, N, err);
    if (st != GPDM_OK) return st;
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_mcmc_rhat_basic: NULL out");
    double *y = malloc(sizeof(double) * (size_t)M * N);
    if (!y) return gpdm_err_set(err, GPDM_ERR_NOMEM, "gpdm_mcmc_rhat_basic: out of memory");
    int h = split_into(x, M, N, y);
    *out = finite_and_varies(y, 2 * M, h) ? rhat_core(y, 2 * M, h) : NAN;
    free(y);
    return GPDM_OK;
}

int gpdm_mcmc_rhat_rank(const double *x, int M, int N, double *bulk, double *tail, gpdm_err *err)
{
    int st = check_args("gpdm_mcmc_rhat_rank", x, M, N, err);
    if (st != GPDM_OK) return st;
    if (!bulk || !tail) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_mcmc_rhat_rank: NULL out");
    *bulk = *tail = NAN;
    const size_t S = (size_t)M * (N / 2) * 2;
    double *y = malloc(sizeof(double) * S), *z = malloc(sizeof(double) * S);
    if (!y || !z) {
        free(y), free(z);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "gpdm_mcmc_rhat_rank: out of memory");
    }
    int h = split_into(x, M, N, y);
    if (finite_and_varies(y, 2 * M, h)) {
        memcpy(z, y, sizeof(double) * S);
        st = rank_normalise(z, S);
        if (st == GPDM_OK) {
            *bulk = rhat_core(z, 2 * M, h);
            double med = gpdm_mcmc_quantile(y, (int)S, 0.5);
            for (size_t i = 0; i < S; i++)
                z[i] = fabs(y[i] - med);
            st = rank_normalise(z, S);
        }
        if (st == GPDM_OK) *tail = rhat_core(z, 2 * M, h);
    }
    free(y);
    free(z);
    if (st != GPDM_OK) return gpdm_err_set(err, st, "gpdm_mcmc_rhat_rank: out of memory");
    return GPDM_OK;
}

int gpdm_mcmc_ess_basic(const double *x, int M, int N, int split, double *out, gpdm_err *err)
{
    int st = check_args("gpdm_mcmc_ess_basic", x, M, N, err);
    if (st != GPDM_OK) return st;
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_mcmc_ess_basic: NULL out");
    const size_t S = (size_t)M * N;
    double *y = split ? malloc(sizeof(double) * S) : NULL;
    double *w = malloc(sizeof(double) * (S + (size_t)N));
    if ((split && !y) || !w) {
        free(y), free(w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "gpdm_mcmc_ess_basic: out of memory");
    }
    if (split) {
        int h = split_into(x, M, N, y);
        *out = finite_and_varies(y, 2 * M, h) ? ess_core(y, 2 * M, h, w) : NAN;
    } else {
        *out = finite_and_varies(x, M, N) ? ess_core(x, M, N, w) : NAN;
    }
    free(y);
    free(w);
    return GPDM_OK;
}

int gpdm_mcmc_ess_bulk_tail(const double *x, int M, int N, double *bulk, double *tail,
                            gpdm_err *err)
{
    int st = check_args("gpdm_mcmc_ess_bulk_tail", x, M, N, err);
    if (st != GPDM_OK) return st;
    if (!bulk || !tail)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_mcmc_ess_bulk_tail: NULL out");
    *bulk = *tail = NAN;
    const int h = N / 2;
    const size_t S = (size_t)M * h * 2;
    double *y = malloc(sizeof(double) * S), *z = malloc(sizeof(double) * S);
    double *w = malloc(sizeof(double) * (S + (size_t)h + 1));
    if (!y || !z || !w) {
        free(y), free(z), free(w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "gpdm_mcmc_ess_bulk_tail: out of memory");
    }
    split_into(x, M, N, y);
    if (finite_and_varies(y, 2 * M, h) && h >= 4) {
        memcpy(z, y, sizeof(double) * S);
        st = rank_normalise(z, S);
        if (st == GPDM_OK) {
            *bulk = ess_core(z, 2 * M, h, w);
            double q05 = gpdm_mcmc_quantile(y, (int)S, 0.05);
            double q95 = gpdm_mcmc_quantile(y, (int)S, 0.95);
            for (size_t i = 0; i < S; i++)
                z[i] = y[i] <= q05 ? 1.0 : 0.0;
            double e05 = ess_core(z, 2 * M, h, w);
            for (size_t i = 0; i < S; i++)
                z[i] = y[i] >= q95 ? 1.0 : 0.0;
            double e95 = ess_core(z, 2 * M, h, w);
            *tail = isnan(e05) ? e95 : isnan(e95) ? e05 : (e05 < e95 ? e05 : e95);
        }
    }
    free(y);
    free(z);
    free(w);
    if (st != GPDM_OK) return gpdm_err_set(err, st, "gpdm_mcmc_ess_bulk_tail: out of memory");
    return GPDM_OK;
}

int gpdm_mcmc_diag_compute(const double *x, int M, int N, gpdm_mcmc_diag *out, gpdm_err *err)
{
    int st = check_args("gpdm_mcmc_diag_compute", x, M, N, err);
    if (st != GPDM_OK) return st;
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_mcmc_diag_compute: NULL out");
    gpdm_mcmc_diag d;
    st = gpdm_mcmc_rhat_basic(x, M, N, &d.rhat_basic, err);
    if (st == GPDM_OK) st = gpdm_mcmc_rhat_rank(x, M, N, &d.rhat_bulk, &d.rhat_tail, err);
    if (st == GPDM_OK) st = gpdm_mcmc_ess_basic(x, M, N, 0, &d.ess_basic, err);
    if (st == GPDM_OK) st = gpdm_mcmc_ess_basic(x, M, N, 1, &d.ess_mean, err);
    if (st == GPDM_OK) st = gpdm_mcmc_ess_bulk_tail(x, M, N, &d.ess_bulk, &d.ess_tail, err);
    if (st != GPDM_OK) return st;
    d.rhat = isnan(d.rhat_bulk) || isnan(d.rhat_tail)
                 ? NAN
                 : (d.rhat_bulk > d.rhat_tail ? d.rhat_bulk : d.rhat_tail);
    const size_t S = (size_t)M * N;
    double s = 0, ss = 0;
    for (size_t i = 0; i < S; i++)
        s += x[i];
    d.mean = s / (double)S;
    for (size_t i = 0; i < S; i++)
        ss += (x[i] - d.mean) * (x[i] - d.mean);
    d.sd = sqrt(ss / ((double)S - 1));
    d.mcse_mean = d.sd / sqrt(d.ess_mean);
    *out = d;
    return GPDM_OK;
}
