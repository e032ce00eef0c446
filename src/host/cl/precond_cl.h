/* precond_cl: the Laplace preconditioner (gen/precond.h) as a device energy provider
 * (cl_energy.h): it wraps another provider of the same C and n so that the OpenCL HMC
 * driver (hmc_cl.h) runs on z. Each enqueue: gpdm_precond_to_x (x = x*_c + L_c^-T z into its
 * own buffer), the inner provider at x, gpdm_precond_grad (grad = L_c^-1 grad, in place);
 * E passes through. Kernels src/cl/precond.cl, equal to precond.c's transforms within
 * 1e-12 relative (tests/test_precond_cl.c). The factors, centres and chain_centre are copied
 * to the device at create; the inner provider stays the caller's (not freed here). */
#ifndef GPDM_PRECOND_CL_H
#define GPDM_PRECOND_CL_H

#include "cl/cl_energy.h"
#include "cl/cl_util.h"
#include "gen/precond.h"

int gpdm_precond_cl_create(gpdm_cl_energy *inner, const gpdm_precond *p, const int *chain_centre,
                           gpdm_cl_energy *out /* OUT */, gpdm_err *err);

/* The two transforms alone, for the tests: x = to_x(z) (C x n) and g = L^-1 g in place, on
 * host arrays through device buffers. */
int gpdm_precond_cl_apply(gpdm_cl_ctx *ctx, const gpdm_precond *p, const int *chain_centre, int C,
                          const double *z, double *x /* OUT */, double *g /* IN/OUT */,
                          gpdm_err *err);

#endif
