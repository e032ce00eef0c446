/* mcmc_diag: convergence and efficiency diagnostics for M chains x N draws of one scalar
 * quantity: split R-hat, rank-normalised split R-hat (bulk, tail, max), and effective
 * sample sizes (basic, bulk, tail), after Vehtari, Gelman, Simpson, Carpenter and Buerkner
 * (2021), "Rank-normalization, folding, and localization: an improved R-hat for assessing
 * convergence of MCMC", Bayesian Analysis 16(2), following Stan 2.35's implementation
 * (stan/analyze/mcmc: ess.hpp, rhat.hpp, split_chains.hpp, rank_normalization.hpp,
 * split_rank_normalized_{rhat,ess}.hpp) so that the numbers agree with Stan's to rounding
 * (test_mcmc_diag checks Stan's own test vectors).
 *
 * Layout: x[(size_t)m * N + i] is draw i of chain m (chain-major, each chain contiguous).
 * All arrays belong to the caller. Each function allocates its own workspace (O(M N)),
 * frees it before returning, and keeps no pointer.
 *
 * Definitions (S = number of draws in all, after splitting where stated):
 * - split: each chain becomes two, its first floor(N/2) draws and the next floor(N/2)
 *   (for odd N the last draw is dropped, as Stan's split_chains does).
 * - R-hat (of a chain set): sqrt(((N-1)/N W + B/N) / W), W = mean within-chain sample
 *   variance, B = N x sample variance of the chain means.
 * - rank normalisation: pooled ranks r (ties get their average rank), z = Phi^-1((r - 3/8) /
 *   (S + 1/4)).
 * - ESS (of a chain set): S / tau with tau from the chains' autocovariances (biased, 1/N
 *   normalisation, computed directly: the sums the FFT would give, only for the lags that
 *   the truncation reaches), Geyer's initial positive sequence made monotone, the
 *   antithetic correction and the floor tau >= 1 / log10(S) (Stan's ess.hpp).
 * - rhat_basic = R-hat of the split chains; rhat_bulk = R-hat of the rank-normalised split
 *   chains; rhat_tail = the same after folding, |x - median| (median: quantile type 7 of
 *   all split draws); rhat = max(bulk, tail).
 * - ess_basic = ESS of the chains as they are (not split); ess_mean = ESS of the split
 *   chains (what MCSE of the mean uses, as in the posterior R package); ess_bulk = ESS of
 *   the rank-normalised split chains; ess_tail = min of the ESS of the indicators
 *   I(x <= q05) and I(x >= q95) on the split chains (type-7 quantiles of all split draws).
 * - mcse_mean = sd / sqrt(ess_mean), sd = sample sd of all M N draws.
 *
 * Degenerate input: a non-finite draw, or a chain (after splitting, where splitting is
 * involved) whose draws are all equal, makes the affected values NaN (as Stan returns NaN);
 * the functions still return GPDM_OK. Fewer than 4 draws per (split) chain gives NaN for
 * the ESS values. Bad arguments (NULL, M < 1, N < 2, M N > INT_MAX) return GPDM_ERR_INVALID. */
#ifndef GPDM_MCMC_DIAG_H
#define GPDM_MCMC_DIAG_H

#include "core/gpdm_status.h"

typedef struct gpdm_mcmc_diag {
    double rhat_basic;                 /* split R-hat */
    double rhat_bulk, rhat_tail, rhat; /* rank-normalised split R-hat; rhat = max */
    double ess_basic;                  /* chains not split */
    double ess_mean;                   /* split chains, not rank-normalised */
    double ess_bulk, ess_tail;
    double mean, sd, mcse_mean; /* over all M N draws */
} gpdm_mcmc_diag;

/* Everything above for one quantity. */
int gpdm_mcmc_diag_compute(const double *x, int M, int N, gpdm_mcmc_diag *out /* OUT */,
                           gpdm_err *err);

/* The pieces. split: 0 = chains as given, 1 = split first. */
int gpdm_mcmc_rhat_basic(const double *x, int M, int N, double *out /* OUT */, gpdm_err *err);
int gpdm_mcmc_rhat_rank(const double *x, int M, int N, double *bulk /* OUT */,
                        double *tail /* OUT */, gpdm_err *err);
int gpdm_mcmc_ess_basic(const double *x, int M, int N, int split, double *out /* OUT */,
                        gpdm_err *err);
int gpdm_mcmc_ess_bulk_tail(const double *x, int M, int N, double *bulk /* OUT */,
                            double *tail /* OUT */, gpdm_err *err);

/* Inverse of the standard normal CDF: Acklam's rational approximation (relative error
 * 1.15e-9) refined by one Halley step on erfc, relative error ~1e-15 for p in
 * [1e-300, 1 - 1e-16] (below 1e-300 the refinement may be skipped: ~1e-9). p = 0 -> -inf,
 * p = 1 -> +inf, p outside [0, 1] or NaN -> NaN. Exactly antisymmetric:
 * inv(p) = -inv(1 - p) for p > 1/2 (1 - p is exact there). */
double gpdm_mcmc_inv_normal_cdf(double p);

/* Type-7 quantile (R's default, Stan's math::quantile) of x[0..n-1], p in [0, 1]; sorts a
 * copy. NaN if n < 1 or allocation fails. */
double gpdm_mcmc_quantile(const double *x, int n, double p);

#endif
