/* hmc_adapt: the host-side pieces of one HMC iteration that do not touch a trajectory,
 * shared by the reference driver (hmc.c) and the OpenCL driver (hmc_cl.c) so that both run
 * the very same adaptation code: the per-chain jitter draws, the step-size search
 * decisions, dual averaging, Stan's mass-matrix window schedule and the Welford /
 * regularised-variance update, the warm-up sequencing around them, and the result
 * summary. hmc.h states the maths; this module only moves it out of hmc.c (its results
 * are bit-for-bit those of the code it replaced). Owned by the OpenCL HMC driver's author.
 *
 * Everything works on a gpdm_hmc (hmc.h) and only reads or writes the fields named per
 * function; a driver that keeps its trajectory elsewhere (hmc_cl.c keeps it on the
 * device) still holds its adaptation state in a gpdm_hmc. The trajectory-dependent steps
 * (adding a draw to the Welford sums, the variance update that reads those sums, the
 * step-size search's leapfrog steps) are reached through gpdm_hmc_hooks, so each driver
 * supplies its own way of doing them. No allocation here. */
#ifndef GPDM_HMC_ADAPT_H
#define GPDM_HMC_ADAPT_H

#include <stdint.h>

#include "gen/hmc.h"

/* Step-size search attempts at most (hmc.h). */
#define GPDM_HMC_SEARCH_ATTEMPTS 100

/* ---- jitter ------------------------------------------------------------------------------
 * h->Lc[c] and h->epsc[c] of iteration it for every chain from JITTER_STEPS (hmc.h step 1,
 * from h->eps). Returns max_c Lc. */
int gpdm_hmc_jitter(gpdm_hmc *h, uint32_t it);

/* ---- step-size search (Stan's init_stepsize, batched) ------------------------------------
 * A driver runs, for attempt = 0 .. GPDM_HMC_SEARCH_ATTEMPTS - 1 after one
 * gpdm_hmc_search_reset:
 *     if (!gpdm_hmc_search_begin(h)) stop;       sets h->active[c] = chain c still searching
 *     for each active chain: one leapfrog step of size h->eps[c] from h->x with momentum
 *         MOMENTUM-like normals of GPDM_RNG_SUB(GPDM_RNG_EPS_INIT, attempt), and
 *         h->astat[c] = H0 - H1 (-INFINITY when E, grad or H1 is not finite)
 *     gpdm_hmc_search_decide(h, attempt, err)   doubles / halves h->eps, marks chains done */
void gpdm_hmc_search_reset(gpdm_hmc *h);
int gpdm_hmc_search_begin(gpdm_hmc *h);
/* GPDM_ERR_NUMERIC when a step size leaves [1e-300, 1e7]. */
int gpdm_hmc_search_decide(gpdm_hmc *h, int attempt, gpdm_err *err);

/* ---- dual averaging (Hoffman & Gelman Algorithm 5) ----------------------------------------
 * restart: da_mu = log(10 eps), the rest 0, for each group (1 or C). learn: one update of
 * group g from acceptance statistic stat, sets h->eps[g]. */
void gpdm_hmc_da_restart(gpdm_hmc *h);
void gpdm_hmc_da_learn(gpdm_hmc *h, int g, double stat);

/* ---- Stan's windowed mass adaptation -------------------------------------------------------
 * setup from opts.n_warmup; in: this warm-up iteration's draw goes into the window; end:
 * the window closes at this iteration; next: the next window's end. */
void gpdm_hmc_window_setup(gpdm_hmc *h);
int gpdm_hmc_window_in(const gpdm_hmc *h);
int gpdm_hmc_window_end(const gpdm_hmc *h);
void gpdm_hmc_window_next(gpdm_hmc *h);

/* Welford: w_count++, then h->x (C x n) into w_mean / w_m2. */
void gpdm_hmc_welford_add(gpdm_hmc *h);
/* inv_mass (h->minv) from w_mean / w_m2 / w_count (pooled or per chain, regularised), then
 * the window sums are cleared (w_count = 0). With w_count < 2 minv is kept. */
void gpdm_hmc_mass_update(gpdm_hmc *h);

/* ---- the warm-up sequence ------------------------------------------------------------------
 * The driver-specific steps: welford must do what gpdm_hmc_welford_add does with the
 * chains' current positions; mass must leave h->minv as gpdm_hmc_mass_update does (and
 * clear the window); search must run the whole step-size search for iteration it
 * (protocol above). Each returns GPDM_OK or a status with err filled. */
typedef struct gpdm_hmc_hooks {
    void *inst;
    int (*welford)(void *inst, gpdm_hmc *h, gpdm_err *err);
    int (*mass)(void *inst, gpdm_hmc *h, gpdm_err *err);
    int (*search)(void *inst, gpdm_hmc *h, uint32_t it, gpdm_err *err);
} gpdm_hmc_hooks;

/* Before iteration 0: the step-size search (when opts.eps_search) and the dual-averaging
 * start. */
int gpdm_hmc_adapt_start(gpdm_hmc *h, const gpdm_hmc_hooks *k, gpdm_err *err);

/* After warm-up iteration it (< n_warmup), whose acceptance statistics are in h->astat and
 * their mean over chains is mean_a: first a copy of h->astat into h->warm_astat, then dual
 * averaging, the mass window (Welford, update, new search, restart), and at the last warm-up
 * iteration eps = exp(log_eps_bar). */
int gpdm_hmc_adapt_warmup(gpdm_hmc *h, int it, double mean_a, const gpdm_hmc_hooks *k,
                          gpdm_err *err);

/* Acceptance statistics (C values) of the iteration just done (h->iter - 1), for progress
 * callbacks: during warm-up the copy gpdm_hmc_adapt_warmup saved before adaptation (its
 * step-size search reuses h->astat), after it h->astat itself. NULL before iteration 0. */
const double *gpdm_hmc_iter_accept(const gpdm_hmc *h);

/* ---- results --------------------------------------------------------------------------------
 * h->res from h->accepted, h->astat_sum, h->res.divergences, h->eps, h->minv and h->iter
 * (iterations done, warm-up included). */
void gpdm_hmc_finish_results(gpdm_hmc *h);

#endif
