/* backend_ref: the scalar reference backend - gpdm_obj_eval over its workspace (one thread,
 * or two with gpdm_obj_backend_set_threads: gpdm_objective.h THREADS). It also remembers the
 * point of its last successful evaluation, so that the K_Y^-1 Y left in the workspace can be
 * handed out for that point (gpdm_obj_backend_solved_y). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model/backend_impl.h"

typedef struct ref_state {
    gpdm_obj_work w;
    double *last;   /* theta of the last successful evaluation (n values; room for the
                       longest theta of the problem's sizes: the masks and W mode may
                       change between evaluations) */
    size_t n;
    int last_ok;    /* 1: w holds that evaluation's state */
} ref_state;

static int ref_eval(gpdm_obj_backend *b, const double *theta, double *f, double *grad,
                    gpdm_err *err)
{
    ref_state *s = b->state;
    gpdm_obj_work *w = &s->w;
    s->last_ok = 0;
    int rc = gpdm_obj_eval(b->p, theta, f, grad, w, err);
    b->jitter_y = w->jitter_y;
    b->jitter_x = w->jitter_x;
    if (rc == GPDM_OK && s->last) {
        s->n = gpdm_obj_nparams(b->p);
        memcpy(s->last, theta, s->n * sizeof *s->last);
        s->last_ok = 1;
    }
    return rc;
}

static void ref_free(gpdm_obj_backend *b)
{
    ref_state *s = b->state;
    if (s) {
        gpdm_obj_work_free(&s->w);
        free(s->last);
    }
    free(s);
    b->state = NULL;
}

static void ref_describe(gpdm_obj_backend *b, int threads)
{
    snprintf(b->describe, sizeof b->describe, "reference (scalar C + LAPACKE, fp64%s)",
             threads > 1 ? "; K_X side on a 2nd thread" : "");
}

int gpdm_obj_backend_ref_set_threads(gpdm_obj_backend *b, int n)
{
    ref_state *s = b->state;
    int t = gpdm_obj_work_set_threads(&s->w, n);
    ref_describe(b, t);
    return t;
}

const double *gpdm_obj_backend_ref_solved_y(const gpdm_obj_backend *b, const double *theta,
                                            int *ld, double *jitter_y)
{
    const ref_state *s = b->state;
    if (!s || !s->last_ok || !theta || s->n != gpdm_obj_nparams(b->p) ||
        memcmp(s->last, theta, s->n * sizeof *theta))
        return NULL;
    if (ld) *ld = s->w.N;
    if (jitter_y) *jitter_y = s->w.jitter_y;
    return s->w.By;
}

static const gpdm_obj_backend_i ref_iface = {"ref", ref_eval, ref_free};

int gpdm_obj_backend_ref_create(gpdm_obj_backend *b, const gpdm_backend_opts *opts, gpdm_err *err)
{
    (void)opts;
    ref_state *s = calloc(1, sizeof *s);
    if (!s) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for a workspace");
    b->iface = &ref_iface;
    b->state = s;
    ref_describe(b, 1);
    const size_t cap = (size_t)b->p->N * (size_t)b->p->q + 7 + (size_t)b->p->D;
    s->last = malloc(cap * sizeof *s->last);
    if (!s->last) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory for a workspace");
    return gpdm_obj_work_init(&s->w, b->p, err);
}
