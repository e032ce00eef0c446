/* backend_ref: the scalar reference backend - gpdm_obj_eval over its workspace (one thread,
 * or two with gpdm_obj_backend_set_threads: gpdm_objective.h THREADS). */
#include <stdio.h>
#include <stdlib.h>

#include "model/backend_impl.h"

static int ref_eval(gpdm_obj_backend *b, const double *theta, double *f, double *grad,
                    gpdm_err *err)
{
    gpdm_obj_work *w = b->state;
    int rc = gpdm_obj_eval(b->p, theta, f, grad, w, err);
    b->jitter_y = w->jitter_y;
    b->jitter_x = w->jitter_x;
    return rc;
}

static void ref_free(gpdm_obj_backend *b)
{
    gpdm_obj_work *w = b->state;
    if (w) gpdm_obj_work_free(w);
    free(w);
    b->state = NULL;
}

static void ref_describe(gpdm_obj_backend *b, int threads)
{
    snprintf(b->describe, sizeof b->describe, "reference (scalar C + LAPACKE, fp64%s)",
             threads > 1 ? "; K_X side on a 2nd thread" : "");
}

int gpdm_obj_backend_ref_set_threads(gpdm_obj_backend *b, int n)
{
    int t = gpdm_obj_work_set_threads(b->state, n);
    ref_describe(b, t);
    return t;
}

static const gpdm_obj_backend_i ref_iface = {"ref", ref_eval, ref_free};

int gpdm_obj_backend_ref_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, gpdm_err *err)
{
    (void)opts;
    gpdm_obj_work *w = calloc(1, sizeof *w);
    if (!w) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for a workspace");
    b->iface = &ref_iface;
    b->state = w;
    ref_describe(b, 1);
    return gpdm_obj_work_init(w, b->p, err);
}
