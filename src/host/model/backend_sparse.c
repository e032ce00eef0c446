/* backend_sparse: the sparse (inducing-point) objective behind the backend interface -
 * gpdm_sparse_eval (model/gpdm_sparse.h) over its workspace. Names: "sparse" (DTC) and
 * "sparse-fitc" (FITC); opts->inducing = M >= 1 inducing points per GP is required. Scalar C
 * + LAPACKE/CBLAS on the host (no OpenCL form yet). The jitter it reports is the one on the
 * two K_mm matrices. */
#include <stdio.h>
#include <stdlib.h>

#include "model/backend_impl.h"
#include "model/gpdm_sparse.h"

static int sparse_eval(gpdm_obj_backend *b, const double *theta, double *f, double *grad,
                       gpdm_err *err)
{
    gpdm_sparse_work *w = b->state;
    int rc = gpdm_sparse_eval(b->p, theta, f, grad, w, err);
    b->jitter_y = w->jitter_y;
    b->jitter_x = w->jitter_x;
    return rc;
}

static void sparse_free(gpdm_obj_backend *b)
{
    gpdm_sparse_work *w = b->state;
    if (w) gpdm_sparse_work_free(w);
    free(w);
    b->state = NULL;
}

static const gpdm_obj_backend_i dtc_iface = {"sparse", sparse_eval, sparse_free};
static const gpdm_obj_backend_i fitc_iface = {"sparse-fitc", sparse_eval, sparse_free};

int gpdm_obj_backend_sparse_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, int fitc,
                                   gpdm_err *err)
{
    const int M = opts ? opts->inducing : 0;
    if (M < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sparse backend: needs the number of inducing points (opts.inducing "
                            "= %d, must be >= 1)",
                            M);
    gpdm_sparse_opts so;
    gpdm_sparse_opts_init(&so, M);
    so.kind = fitc ? GPDM_SPARSE_FITC : GPDM_SPARSE_DTC;
    so.place = (gpdm_sparse_place)opts->inducing_place;
    gpdm_sparse_work *w = calloc(1, sizeof *w);
    if (!w) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for a workspace");
    b->iface = fitc ? &fitc_iface : &dtc_iface;
    b->state = w;
    int rc = gpdm_sparse_work_init(w, b->p, &so, err);
    if (rc) return rc;
    snprintf(b->describe, sizeof b->describe,
             "sparse %s (M = %d inducing points: %d of %d frames, %d of %d pairs; scalar C + "
             "LAPACKE, fp64)",
             fitc ? "FITC" : "DTC", M, w->my, w->N, w->mx, w->Nd);
    return GPDM_OK;
}
