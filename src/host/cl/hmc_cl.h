/* hmc_cl: the OpenCL HMC driver: hmc.h's batched transition for C chains at once, with the
 * per-chain state (position, energy, gradient, momentum, trajectory, inverse mass) kept on
 * the device and the whole leapfrog trajectory enqueued with no host round trip; the
 * energy comes from a device-side provider (cl_energy.h: the GPDM energy of gen_cl.h, or
 * the Gaussian test target below). It reproduces the reference driver (hmc.c) exactly:
 * same options, same Philox draws (philox.clh = gpdm_rng.h bit for bit), same operation
 * order in every update (src/cl/hmc.cl), and the very same host code for everything that
 * is not a trajectory (hmc_adapt.h: jitter, step-size search decisions, dual averaging,
 * mass windows, results). Given bit-identical energies (the Gaussian below is), a run
 * matches gpdm_hmc_* to the last bit; the one place the two can part is an accept
 * decision u < min(1, exp(H0 - H1)), taken on the device with the device's exp (which may
 * differ from the host's in the last few ulp: a flip needs u within those ulp of the
 * acceptance probability, chance ~1e-15 per transition). The acceptance statistic that
 * adaptation uses is computed on the host from H0 - H1 with the host's exp, as hmc.c.
 *
 * One iteration (gpdm_hmc_cl_step): the host computes the jitter (L_c, eps_c: C values,
 * written with the per-chain step size), then enqueues
 *     gpdm_hmc_begin                   momentum, H0, trajectory start (all chains)
 *     max_c L_c times:  gpdm_hmc_kick_drift, provider->enqueue(xp, Ep, gp),
 *                       gpdm_hmc_kick_check  (half kick, divergence, freeze at L_c,
 *                                             accept and state update at step L_c)
 * and reads back one 3 C array (H0 - H1, accepted, divergent per chain): the
 * only synchronisation in the iteration. Warm-up adaptation then runs on the host
 * (hmc_adapt.h) with the device doing the Welford sums of the mass window
 * (gpdm_hmc_welford); at a window's end the sums are read (2 C n values), the new inverse
 * mass written back, and the step-size search runs as kernels with one C-value read per
 * attempt. Kept draws (opts.keep_draws) are read straight into res.draws / res.energies
 * each sampling iteration (C n + C values, queued before the per-iteration read, so they
 * add no synchronisation); with keep_draws = 0 nothing is kept and there is no device
 * buffer of C x K x n either way.
 *
 * State: h->host is a gpdm_hmc (hmc.h) made by gpdm_hmc_init, which holds the options,
 * the adaptation state and the results: read results in h->host.res exactly as for the
 * reference (gpdm_hmc_result). Its x / E / grad are the device state as of the last
 * gpdm_hmc_cl_read_state (gpdm_hmc_run reads them at its end: the final positions); its
 * trajectory work buffers are not used. opts.progress is called as by gpdm_hmc_run.
 *
 * Work-group size of the per-chain kernels (one work-group per chain): 64, halved while
 * half still covers n, capped by the device; env GPDM_HMC_WG=W (1..1024) overrides it,
 * read at init (results do not depend on it: the tests check W = 1, 2, 5 and the default).
 *
 * Allocation and ownership: gpdm_hmc_cl_init creates every device buffer and kernel
 * (about 8 C n + 10 C doubles on the device) and the host state; step, run and leapfrog
 * allocate nothing. The provider is borrowed (it and its ctx must outlive h); the kernels
 * are h's own (not the ctx's cache), so several drivers can share a ctx. Not thread-safe.
 *
 * Return values: as hmc.h (GPDM_ERR_INVALID, GPDM_ERR_NOMEM, GPDM_ERR_NUMERIC,
 * GPDM_ERR_CANCELLED), plus the provider's statuses, CL codes and GPDM_ERR_CL_BUILD /
 * GPDM_ERR_UNSUPPORTED (no fp64) from building src/cl/hmc.cl. */
#ifndef GPDM_HMC_CL_H
#define GPDM_HMC_CL_H

#include <CL/cl.h>

#include "cl/cl_energy.h"
#include "core/gpdm_status.h"
#include "gen/hmc.h"

struct gpdm_cl_ctx;

typedef struct gpdm_hmc_cl {
    gpdm_hmc host;           /* options, adaptation state, results (res), last read state */
    gpdm_cl_energy *energy;  /* borrowed */
    struct gpdm_cl_ctx *ctx; /* energy->ctx, borrowed */
    size_t wg;               /* work-group size of the per-chain kernels */
    cl_kernel k_begin, k_kick_drift, k_kick_check, k_welford; /* owned */
    cl_mem x, E, grad;                                        /* current state */
    cl_mem xp, Ep, gp, p; /* trajectory: the provider's input and output, momentum */
    cl_mem minv, eps, Lc, H0, active, out, w_mean, w_m2;
    double *out_h;       /* 3 C: the per-iteration read */
    cl_int *act_h;       /* C: active flags written for a search attempt */
    long leapfrog_steps; /* steps enqueued (each for all C chains), searches included */
    gpdm_err cb_err;     /* init-time evaluation's error */
} gpdm_hmc_cl;

/* C and n are energy->C, energy->n; opts and x0 (C x n) as for gpdm_hmc_init (options
 * copied and checked, energy evaluated at x0 on the device: GPDM_ERR_NUMERIC if a chain's
 * E or gradient is not finite there). h is zeroed first; on failure it is left freed. */
int gpdm_hmc_cl_init(gpdm_hmc_cl *h, gpdm_cl_energy *energy, const gpdm_hmc_opts *opts,
                     const double *x0, gpdm_err *err);
void gpdm_hmc_cl_free(gpdm_hmc_cl *h); /* idempotent */

/* One iteration, as gpdm_hmc_step (warm-up adaptation, kept draw, *rep if not NULL). */
int gpdm_hmc_cl_step(gpdm_hmc_cl *h, gpdm_hmc_report *rep /* OUT, may be NULL */, gpdm_err *err);

/* All remaining iterations with opts.progress after each, as gpdm_hmc_run; then the final
 * state is read (h->host.x / E / grad), also when cancelled. Results in h->host.res. */
int gpdm_hmc_cl_run(gpdm_hmc_cl *h, gpdm_err *err);

/* Reads the device state into h->host.x (C x n), h->host.E (C), h->host.grad (C x n). */
int gpdm_hmc_cl_read_state(gpdm_hmc_cl *h, gpdm_err *err);

/* The results (h->host.res). */
const gpdm_hmc_result *gpdm_hmc_cl_result(const gpdm_hmc_cl *h);

/* As gpdm_hmc_leapfrog, on the device: L plain leapfrog steps of size eps[c] with the
 * provider, tau and the current inverse mass, on the caller's host arrays x, p (C x n,
 * in/out), E (C), grad (C x n) (in: at x; out: at the new x). No randomness, jitter or
 * checks; uses (and overwrites) the trajectory buffers, not the chains' state. For tests. */
int gpdm_hmc_cl_leapfrog(gpdm_hmc_cl *h, int L, const double *eps, double *x, double *p, double *E,
                         double *grad, gpdm_err *err);

/* ---- the Gaussian test target ------------------------------------------------------------
 * E(x) = 1/2 (x - mu)^T P (x - mu), grad = P (x - mu), with P symmetric (not checked) and
 * given either dense (row-major n x n, dense = 1; row i of the product summed in index
 * order) or as its diagonal (n values, dense = 0); E = +INFINITY where x_0 > wall (pass
 * INFINITY for none: a region for divergence tests). E is 0.5 sum_i d_i grad_i in index
 * order. The device provider (src/cl/hmc.cl gpdm_hmc_gauss, one work-group per chain) and
 * the host callback compute exactly the same operations, so they agree bit for bit when
 * the device rounds as IEEE says (no FMA). */
typedef struct gpdm_hmc_gauss {
    int n;
    const double *mu; /* n (borrowed) */
    const double *P;  /* n x n or n (borrowed) */
    int dense;
    double wall;
} gpdm_hmc_gauss;

/* The host callback (gpdm_hmc_energy) with inst = a gpdm_hmc_gauss. */
int gpdm_hmc_gauss_energy(void *inst, int C, const double *x, double *E /* OUT C */,
                          double *grad /* OUT C x n */);

/* The device provider for C chains of g->n (mu and P copied to the device). On failure
 * *out is left freed. Free with gpdm_cl_energy_free. */
int gpdm_hmc_cl_gauss_create(struct gpdm_cl_ctx *ctx, int C, const gpdm_hmc_gauss *g,
                             gpdm_cl_energy *out, gpdm_err *err);

#endif
