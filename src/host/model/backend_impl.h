/* backend_impl: internal vtable behind gpdm_obj_backend (backend.h). Each backend file
 * (backend_ref.c, backend_cl.c) defines a create function that fills the vtable and its
 * private state. Not part of the public API. */
#ifndef GPDM_BACKEND_IMPL_H
#define GPDM_BACKEND_IMPL_H

#include "model/backend.h"

typedef struct gpdm_obj_backend_i {
    const char *name;
    int (*eval)(gpdm_obj_backend *b, const double *theta, double *f, double *grad, gpdm_err *err);
    void (*free_state)(gpdm_obj_backend *b);
} gpdm_obj_backend_i;

struct gpdm_obj_backend {
    const gpdm_obj_backend_i *iface;
    const gpdm_obj_problem *p;  /* borrowed */
    char describe[256];
    double jitter_y, jitter_x;  /* of the last evaluation */
    int cpu_device;             /* cl: 1 when its OpenCL device is a CPU (set by create) */
    void *state;                /* backend-private, released by free_state */
};

/* Fill b->iface, b->state, b->describe. b->p is set before the call. */
int gpdm_obj_backend_ref_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, gpdm_err *err);
int gpdm_obj_backend_cl_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, gpdm_err *err);
/* backend_ref.c: gpdm_obj_backend_set_threads for "ref". */
int gpdm_obj_backend_ref_set_threads(gpdm_obj_backend *b, int n);
/* backend_ref.c: gpdm_obj_backend_solved_y for "ref". */
const double *gpdm_obj_backend_ref_solved_y(const gpdm_obj_backend *b, const double *theta,
                                            int *ld, double *jitter_y);
/* backend_sparse.c: fitc 0 = "sparse" (DTC), 1 = "sparse-fitc". */
int gpdm_obj_backend_sparse_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, int fitc,
                                   gpdm_err *err);
/* cl/backend_sparse_cl.c: fitc 0 = "sparse-cl" (DTC), 1 = "sparse-fitc-cl". */
int gpdm_obj_backend_sparse_cl_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, int fitc,
                                      gpdm_err *err);

#endif
