/* backend: dispatch by name over the objective backends (backend_impl.h). */
#include "model/backend_impl.h"

#include <stdlib.h>
#include <string.h>

int gpdm_obj_backend_create(const char *name, const gpdm_obj_problem *p,
                            const gpdm_backend_opts *opts, gpdm_obj_backend **out, gpdm_err *err)
{
    *out = NULL;
    int rc = gpdm_obj_problem_check(p, err);
    if (rc) return rc;
    gpdm_obj_backend *b = calloc(1, sizeof *b);
    if (!b) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for a backend");
    b->p = p;
    if (!name || !strcmp(name, "ref"))
        rc = gpdm_obj_backend_ref_create(b, opts, err);
    else if (!strcmp(name, "cl"))
        rc = gpdm_obj_backend_cl_create(b, opts, err);
    else if (!strcmp(name, "sparse") || !strcmp(name, "sparse-fitc"))
        rc = gpdm_obj_backend_sparse_create(b, opts, name[6] == '-', err);
    else if (!strcmp(name, "sparse-cl") || !strcmp(name, "sparse-fitc-cl"))
        rc = gpdm_obj_backend_sparse_cl_create(b, opts, !strcmp(name, "sparse-fitc-cl"), err);
    else
        rc = gpdm_err_set(err, GPDM_ERR_INVALID,
                          "unknown backend '%s' (ref, cl, sparse, sparse-fitc, sparse-cl or "
                          "sparse-fitc-cl)",
                          name);
    if (rc) {
        gpdm_obj_backend_free(&b);
        return rc;
    }
    *out = b;
    return GPDM_OK;
}

int gpdm_obj_backend_eval(gpdm_obj_backend *b, const double *theta, double *f, double *grad,
                          gpdm_err *err)
{
    return b->iface->eval(b, theta, f, grad, err);
}

const char *gpdm_obj_backend_name(const gpdm_obj_backend *b) { return b->iface->name; }
const char *gpdm_obj_backend_describe(const gpdm_obj_backend *b) { return b->describe; }

void gpdm_obj_backend_jitter(const gpdm_obj_backend *b, double *jy, double *jx)
{
    if (jy) *jy = b->jitter_y;
    if (jx) *jx = b->jitter_x;
}

int gpdm_obj_backend_set_threads(gpdm_obj_backend *b, int n)
{
    if (b && b->iface && !strcmp(b->iface->name, "ref"))
        return gpdm_obj_backend_ref_set_threads(b, n);
    return 1;
}

const double *gpdm_obj_backend_solved_y(const gpdm_obj_backend *b, const double *theta, int *ld,
                                        double *jitter_y)
{
    if (b && b->iface && !strcmp(b->iface->name, "ref"))
        return gpdm_obj_backend_ref_solved_y(b, theta, ld, jitter_y);
    return NULL;
}

int gpdm_obj_backend_cpu_device(const gpdm_obj_backend *b) { return b ? b->cpu_device : 0; }

void gpdm_obj_backend_free(gpdm_obj_backend **bp)
{
    if (!bp || !*bp) return;
    gpdm_obj_backend *b = *bp;
    if (b->iface && b->iface->free_state) b->iface->free_state(b);
    free(b);
    *bp = NULL;
}
