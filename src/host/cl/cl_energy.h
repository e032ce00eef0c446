/* cl_energy: the device-side energy interface that the OpenCL HMC driver (hmc_cl.h) runs
 * on. A provider evaluates E and dE/dx for C chains of dimension n at positions held in
 * device memory, enqueuing its kernels on the context's queue without waiting for them, so
 * a whole leapfrog trajectory runs with no host round trip. Two providers exist: the GPDM
 * trajectory energy (gen_cl.h, spec section 3) and a Gaussian test target (hmc_cl.h) whose
 * known moments check the HMC kernels.
 *
 * Layout: chain-major, x[c * n + i], grad the same, E[c]; the same as hmc.h's callback.
 * A chain whose energy cannot be computed (e.g. its Schur complement is not positive
 * definite) gets E = +INFINITY (a divergence for HMC), never a NaN position. */
#ifndef GPDM_CL_ENERGY_H
#define GPDM_CL_ENERGY_H

#include <CL/cl.h>

#include "core/gpdm_status.h"

struct gpdm_cl_ctx;

typedef struct gpdm_cl_energy gpdm_cl_energy;
struct gpdm_cl_energy {
    int C, n;                 /* chains, dimension of one chain */
    struct gpdm_cl_ctx *ctx;  /* borrowed */
    /* Enqueue the evaluation at x (C*n doubles) into E (C) and grad (C*n). In-order
     * queue: no events needed. Returns 0 or a status (err filled). */
    int (*enqueue)(gpdm_cl_energy *self, cl_mem x, cl_mem E, cl_mem grad, gpdm_err *err);
    void (*free_state)(gpdm_cl_energy *self);
    void *state;
    double flops_per_eval;    /* analytic FLOP count of one enqueue (for benchmarks), 0 if unknown */
};

/* Releases the provider's state (idempotent); does not free the struct itself. */
static inline void gpdm_cl_energy_free(gpdm_cl_energy *e)
{
    if (e && e->free_state) e->free_state(e);
    if (e) {
        e->free_state = NULL;
        e->state = NULL;
    }
}

#endif
