/* hmc: the reference batched Hamiltonian Monte Carlo driver (spec section 3.4). C chains of
 * dimension n move together: every leapfrog step calls the energy callback ONCE for all
 * chains, so a batched OpenCL energy can stand in for the scalar one, and every random draw
 * goes through gpdm_rng with (seed, chain, iteration, purpose, index), so an OpenCL port
 * can reproduce a run exactly. Pure C; no OpenCL here.
 *
 * Target: p(x) ~ exp(-E(x) / tau). Hamiltonian H(x, p) = E(x) / tau + sum_i p_i^2 m_i / 2
 * with m = the inverse mass diagonal ("inv_mass", per chain and dimension; 1 when not
 * adapted or given), momentum p_i = z_i / sqrt(m_i), z ~ N(0, 1).
 *
 * One transition (iteration t, chain c; draws named by (purpose, index) with iteration t):
 *   1. L_c = uniform integer in [Lmin, Lmax], Lmin = max(1, round(L (1 - L_jitter))),
 *      Lmax = max(Lmin, round(L (1 + L_jitter))), from uniform 0 of JITTER_STEPS;
 *      eps_c = eps (1 + eps_jitter (2 u - 1)) with u = uniform 1 of JITTER_STEPS. Jitter is
 *      drawn independently of the state, so detailed balance holds for each (L_c, eps_c).
 *   2. z_i = normal i of MOMENTUM, p_i = z_i / sqrt(m_i); H0 = E/tau + K(p).
 *   3. L_c leapfrog steps: p -= eps_c/2 grad/tau; x += eps_c m p; [energy callback];
 *      p -= eps_c/2 grad/tau. Steps run for all chains together up to max_c L_c; a chain
 *      past its L_c (or diverged) is frozen and the callback's values for it are ignored.
 *   4. After each step: if E or a gradient entry is non-finite, or H - H0 > max_delta_H
 *      (default 1000), the trajectory is DIVERGENT: it stops, is rejected (acceptance
 *      statistic 0) and counted for that chain; its position in the callback's input goes
 *      back to the chain's current (finite) point, so the callback never sees a non-finite
 *      or divergent position twice.
 *   5. At step L_c: a = min(1, exp(H0 - H1)) (0 if H1 non-finite); accept iff u < a, with
 *      u = uniform 0 of ACCEPT. Rejection keeps x, E and grad (no re-evaluation).
 *
 * Warm-up (iterations 0 .. n_warmup-1), then frozen for the n_iter sampling iterations:
 * - step size by dual averaging (Hoffman & Gelman 2014, section 3.2.1, Algorithm 5:
 *   gamma 0.05, t0 10, kappa 0.75, mu = log(10 eps_start)) toward target_accept (0.8).
 *   The adapted quantity is the acceptance statistic a: with per_chain = 0 ONE eps shared
 *   by all chains, adapted from the MEAN of a over the chains (so its value, and with it
 *   every chain's path, depends on the set of chains); with per_chain = 1 each chain
 *   adapts its own eps from its own a (then chain c's run is independent of C). At the end
 *   of warm-up eps = exp(log_eps_bar).
 * - step-size search (Stan's init_stepsize, batched): from the current eps, one leapfrog
 *   step with fresh momentum (MOMENTUM-like normals of GPDM_RNG_SUB(EPS_INIT, attempt));
 *   double eps while the acceptance probability exp(H0 - H1) stays above 0.8, else halve
 *   it while below (shared mode: the mean over chains of min(1, exp(H0 - H1)); per-chain:
 *   each chain's own), at most 100 attempts. Run before iteration 0 when eps_search = 1
 *   and after every mass-matrix update (which also restarts dual averaging).
 * - diagonal mass matrix (adapt_mass = 1), Stan's windowed scheme: buffers of 75 (initial)
 *   and 50 (terminal) iterations, slow windows of 25, 50, 100, ... (the last stretched to
 *   the terminal buffer; for n_warmup < 150: 15% / 75% / 10%; none below 20). At the end
 *   of each window inv_mass = the variance of the window's positions, regularised as
 *   (k / (k + 5)) var + 1e-3 (5 / (k + 5)), k = draws used: pooled over all chains
 *   (shared) or per chain (per_chain = 1).
 *
 * Layouts: chain c's position is x[c * n + i]; E[c]; grad like x. Kept draws: draw k of
 * chain c at draws[(c * K + k) * n + i], energies[c * K + k] (E, not E / tau), K = n_iter.
 *
 * Allocation and ownership: gpdm_hmc_init allocates everything (state, work, results,
 * kept draws); gpdm_hmc_step and gpdm_hmc_run allocate nothing. The energy callback gets
 * pointers into the driver's buffers: it must not keep them. gpdm_hmc_free releases all.
 *
 * Return values: gpdm_status. GPDM_ERR_INVALID (bad options or shapes), GPDM_ERR_NOMEM,
 * GPDM_ERR_NUMERIC (non-finite energy at the start, step-size search out of range),
 * GPDM_ERR_CANCELLED (progress returned non-zero; results hold what was done), or the
 * callback's own non-zero return (passed through, message "energy callback failed"). */
#ifndef GPDM_HMC_H
#define GPDM_HMC_H

#include <stdint.h>

#include "core/gpdm_status.h"

/* Batched energy: for the C positions x (C x n), write E[c] and grad (C x n, dE/dx).
 * Non-finite E or grad values are allowed (a divergence for that chain); a non-zero
 * return aborts the run. Values for one chain must not depend on the other chains. */
typedef int (*gpdm_hmc_energy)(void *inst, int C, const double *x, double *E /* OUT C */,
                               double *grad /* OUT C x n */);

typedef struct gpdm_hmc_report {
    int iteration;          /* 0-based; warm-up iterations first */
    int warmup;             /* 1 during warm-up */
    double mean_accept;     /* this iteration's acceptance statistic, mean over chains */
    double eps;             /* step size used: mean over chains of eps_c (jittered) */
    long divergences;       /* divergent transitions this iteration, all chains */
    long total_divergences; /* since the start, warm-up included */
} gpdm_hmc_report;

/* Called after every iteration; non-zero cancels (GPDM_ERR_CANCELLED). */
typedef int (*gpdm_hmc_progress)(void *inst, const gpdm_hmc_report *r);

typedef struct gpdm_hmc_opts {
    uint64_t seed;                    /* default 1 */
    int n_warmup;                     /* default 500 */
    int n_iter;                       /* sampling iterations, all kept; default 500 */
    int L;                            /* leapfrog steps; default 32 */
    double L_jitter;                  /* in [0, 1); default 0.2 */
    double eps_jitter;                /* in [0, 1); default 0 */
    double eps0;                      /* start step size (> 0); default 1 (Stan's) */
    int eps_search;                   /* 1: step-size search before iteration 0; default 1 */
    int adapt_eps;                    /* 1: dual averaging during warm-up; default 1 */
    int adapt_mass;                   /* 1: windowed diagonal mass matrix; default 0 */
    int per_chain;                    /* 0: shared eps (and mass); 1: per chain; default 0 */
    double target_accept;             /* default 0.8 */
    double da_gamma, da_t0, da_kappa; /* default 0.05, 10, 0.75 */
    double tau;                       /* temperature (> 0); default 1 */
    double max_delta_H;               /* divergence threshold on H - H0; default 1000 */
    const double *inv_mass;     /* NULL: 1; else n values (> 0) used for every chain (copied) */
    int keep_draws;             /* 1: store the C x n_iter x n draws and energies; default 1 */
    gpdm_hmc_progress progress; /* NULL: none */
    void *progress_inst;
} gpdm_hmc_opts;

void gpdm_hmc_opts_init(gpdm_hmc_opts *o /* OUT */);

typedef struct gpdm_hmc_result {
    int C, n, K;         /* K = n_iter */
    int iterations_done; /* warm-up included */
    double *accept_rate; /* C: accepted fraction over the sampling iterations done */
    double *accept_stat; /* C: mean acceptance statistic over them */
    double mean_accept;  /* mean over chains of accept_rate */
    double hmean_accept; /* harmonic mean over chains of accept_rate (0 if any is 0) */
    double mean_accept_stat;
    long *divergences;        /* C: sampling iterations */
    long *warmup_divergences; /* C */
    long total_divergences;   /* sampling, all chains */
    double eps;               /* final step size (per_chain: mean over chains) */
    double *eps_chain;        /* C: final step size of each chain */
    double *inv_mass;         /* C x n: final inverse mass diagonal */
    double *draws;            /* C x K x n, or NULL (keep_draws = 0) */
    double *energies;         /* C x K, or NULL */
    long energy_calls;        /* callback invocations (each for all C chains) */
} gpdm_hmc_result;

typedef struct gpdm_hmc {
    int C, n;
    gpdm_hmc_opts opts;
    gpdm_hmc_energy energy;
    void *inst;
    int iter;                          /* next iteration */
    double *x, *E, *grad;              /* current state */
    double *xp, *Ep, *gp;              /* trajectory (the callback's input and output) */
    double *p;                         /* momentum, C x n */
    double *minv;                      /* C x n inverse mass */
    double *eps;                       /* C: current base step size */
    double *epsc;                      /* C: this transition's (jittered) step */
    double *H0, *astat;                /* C */
    double *warm_astat;                /* C: acceptance statistics of the last warm-up
                                          iteration, saved before the step-size search can
                                          reuse astat (gpdm_hmc_iter_accept) */
    int *Lc;                           /* C */
    int *sdir;                         /* C: step-size search direction */
    unsigned char *active;             /* C */
    unsigned char *sdone;              /* C: step-size search finished */
    double *da_mu, *da_hbar, *da_lbar; /* dual averaging per group (1 or C) */
    int *da_m;
    double *w_mean, *w_m2; /* Welford per chain, C x n */
    int w_count;
    int win_next, win_size, win_counter; /* Stan's window schedule */
    int win_init, win_term;
    long *accepted;    /* C, sampling */
    double *astat_sum; /* C, sampling */
    gpdm_hmc_result res;
} gpdm_hmc;

/* Allocates for C chains of dimension n, copies the options (and opts->inv_mass) and
 * x0 (C x n), and evaluates the energy at x0 (GPDM_ERR_NUMERIC if any chain's E or grad is
 * not finite there). h is zeroed first; on failure it is left freed. */
int gpdm_hmc_init(gpdm_hmc *h, int C, int n, const gpdm_hmc_opts *opts, gpdm_hmc_energy energy,
                  void *inst, const double *x0, gpdm_err *err);
void gpdm_hmc_free(gpdm_hmc *h); /* idempotent */

/* One iteration (warm-up adaptation included while h->iter < n_warmup); keeps the draw
 * when sampling. GPDM_ERR_INVALID after n_warmup + n_iter iterations. Fills *rep if not
 * NULL. */
int gpdm_hmc_step(gpdm_hmc *h, gpdm_hmc_report *rep /* OUT, may be NULL */, gpdm_err *err);

/* All remaining iterations, calling opts.progress after each. Results in h->res. */
int gpdm_hmc_run(gpdm_hmc *h, gpdm_err *err);

/* L plain leapfrog steps of size eps[c] (C values) with h's energy, tau and inverse mass,
 * on the caller's x, p (C x n, in/out), E, grad (in: at x; out: at the new x). No
 * randomness, jitter or divergence checks; uses h's work buffers (x, p, E and grad must
 * not be h's own). For tests and for checking a device port step by step. */
int gpdm_hmc_leapfrog(gpdm_hmc *h, int L, const double *eps, double *x, double *p, double *E,
                      double *grad, gpdm_err *err);

/* H = E / tau + p^T diag(inv_mass of chain c) p / 2 for chain c. */
double gpdm_hmc_hamiltonian(const gpdm_hmc *h, int c, double E, const double *p);

/* Start points around a centre: x0[c n + i] = centre[i] + scale * (dim_scale ? dim_scale[i]
 * : 1) * z, z = normal i of (seed, chain c, iteration 0, INIT_PERTURB). */
void gpdm_hmc_perturb(uint64_t seed, int C, int n, const double *centre, double scale,
                      const double *dim_scale, double *x0 /* OUT C x n */);

#endif
