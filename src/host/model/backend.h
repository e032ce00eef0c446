/* backend: the one interface over the two ways of evaluating the GPDM objective L and its
 * gradient - the scalar reference ("ref": plain C over LAPACKE, the ground truth) and the
 * OpenCL path ("cl": kernel-matrix builds, products, G assembly and contractions as
 * kernels; Cholesky factorisations on the host through LAPACKE). Tests and benchmarks swap
 * them by name; the learning driver does not know which one it has.
 *
 * The backend borrows the problem (and the arrays it points to) for its whole life.
 * Ownership: gpdm_obj_backend_create allocates *out; gpdm_obj_backend_free releases it and
 * NULLs the caller's pointer (idempotent). */
#ifndef GPDM_BACKEND_H
#define GPDM_BACKEND_H

#include "model/gpdm_objective.h"

typedef struct gpdm_obj_backend gpdm_obj_backend;

typedef struct gpdm_backend_opts {
    const char *device;  /* OpenCL device spec (cl_util syntax) or NULL: GPDM_DEVICE / default */
    int verbose;         /* 1: the backend may log set-up facts (device, build) to stderr */
    int inducing;        /* the sparse backends: inducing points per GP, M >= 1
                            (model/gpdm_sparse.h); ignored by the others */
    int inducing_place;  /* the sparse backends: how they are placed (gpdm_sparse_place;
                            0 = evenly spaced) */
} gpdm_backend_opts;

/* name: "ref", "cl", or "sparse" / "sparse-fitc" (the DTC / FITC inducing-point
 * approximation of L, model/gpdm_sparse.h, with opts->inducing points), or "sparse-cl" /
 * "sparse-fitc-cl" (the same sparse L and gradient on the OpenCL device,
 * cl/backend_sparse_cl.c; opts->device as for "cl"). Everything the
 * evaluation needs (workspaces, device buffers, compiled kernels) is set up here, once; eval
 * allocates nothing. */
int gpdm_obj_backend_create(const char *name, const gpdm_obj_problem *p,
                            const gpdm_backend_opts *opts /* may be NULL */,
                            gpdm_obj_backend **out /* OUT */, gpdm_err *err);
/* L and (unless grad is NULL) dL/dtheta at theta, theta laid out as gpdm_obj_layout_get
 * says. Same statuses as gpdm_obj_eval. */
int gpdm_obj_backend_eval(gpdm_obj_backend *b, const double *theta, double *f /* OUT */,
                          double *grad /* OUT, may be NULL */, gpdm_err *err);
/* "ref", "cl", "sparse", "sparse-fitc", "sparse-cl" or "sparse-fitc-cl"; and a one-line
 * description (the device for the OpenCL ones). */
const char *gpdm_obj_backend_name(const gpdm_obj_backend *b);
const char *gpdm_obj_backend_describe(const gpdm_obj_backend *b);
/* Jitter added to K_Y and K_X in the last evaluation (0 when none was needed). */
void gpdm_obj_backend_jitter(const gpdm_obj_backend *b, double *jy, double *jx);
/* Host threads per evaluation: "ref" runs the dynamics side on a second thread at n >= 2
 * (gpdm_objective.h THREADS: bit-identical results, 1-2 threads meaningful); n <= 1, and
 * every other backend, one. Returns the count in effect (1 or 2). Any time between
 * evaluations. */
int gpdm_obj_backend_set_threads(gpdm_obj_backend *b, int n);
/* K_Y^-1 Y (N x D, leading dimension *ld; K_Y with the jitter *jitter_y its factorisation
 * needed) as the last evaluation computed it, when that evaluation succeeded at exactly theta
 * (bitwise) and the backend keeps it ("ref"); NULL otherwise (the other backends, a failed
 * evaluation, another point): then compute it. Valid until the next evaluation. ld, jitter_y
 * may be NULL. The learning curve's RMS reads it (gpdm_model_recon_rms_solved). */
const double *gpdm_obj_backend_solved_y(const gpdm_obj_backend *b, const double *theta,
                                        int *ld /* OUT */, double *jitter_y /* OUT */);
/* 1 when b is "cl" or a sparse OpenCL backend on a CPU OpenCL device (PoCL), else 0: what
 * the "auto" choice of learn.h needs to know. */
int gpdm_obj_backend_cpu_device(const gpdm_obj_backend *b);
void gpdm_obj_backend_free(gpdm_obj_backend **b);

#endif
