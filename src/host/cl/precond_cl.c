/* precond_cl: the Laplace preconditioner as a wrapping device energy provider (precond_cl.h). */
#include "cl/precond_cl.h"

#include <stdlib.h>
#include <string.h>

#include "cl/cl_program.h"

typedef struct precond_cl {
    gpdm_cl_energy *inner;
    cl_mem L, centre, cc, x; /* factors, centres, C centre indices, C x n positions */
    int kd;
} precond_cl;

static void precond_cl_free(gpdm_cl_energy *e)
{
    precond_cl *s = e->state;
    if (!s) return;
    cl_mem *m[4] = {&s->L, &s->centre, &s->cc, &s->x};
    for (int i = 0; i < 4; i++)
        if (*m[i]) clReleaseMemObject(*m[i]);
    free(s);
    e->state = NULL;
}

/* global size: C rounded up to a multiple of 64 (the kernels check c < C) */
static size_t chains_global(int C) { return ((size_t)C + 63) / 64 * 64; }

/* Enqueues kernel `name` of precond.cl over the chains with arguments (C, n, kd, bufs...). */
static int launch(gpdm_cl_ctx *ctx, const char *name, int C, int n, int kd, const cl_mem *bufs,
                  int nbufs, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_kernel k;
    status = gpdm_cl_kernel_get(ctx, "precond.cl", NULL, name, &k, err);
    if (status) return status;
    const cl_int ints[3] = {C, n, kd};
    for (int i = 0; i < 3; i++) GPDM_CL_TRY(clSetKernelArg(k, (cl_uint)i, sizeof ints[i], &ints[i]));
    for (int i = 0; i < nbufs; i++)
        GPDM_CL_TRY(clSetKernelArg(k, (cl_uint)(3 + i), sizeof bufs[i], &bufs[i]));
    const size_t global = chains_global(C);
    GPDM_CL_TRY(clEnqueueNDRangeKernel(ctx->queue, k, 1, NULL, &global, NULL, 0, NULL, NULL));
fail:
    return status;
}

/* x = centre + L^-T z (gpdm_precond_to_x) */
static int enqueue_to_x(gpdm_cl_ctx *ctx, int C, int n, int kd, cl_mem L, cl_mem centre, cl_mem cc,
                        cl_mem z, cl_mem x, gpdm_err *err)
{
    const cl_mem b[5] = {L, centre, cc, z, x};
    return launch(ctx, "gpdm_precond_to_x", C, n, kd, b, 5, err);
}

/* g = L^-1 g in place (gpdm_precond_grad) */
static int enqueue_grad(gpdm_cl_ctx *ctx, int C, int n, int kd, cl_mem L, cl_mem cc, cl_mem g,
                        gpdm_err *err)
{
    const cl_mem b[3] = {L, cc, g};
    return launch(ctx, "gpdm_precond_grad", C, n, kd, b, 3, err);
}

static int precond_cl_enqueue(gpdm_cl_energy *e, cl_mem z, cl_mem E, cl_mem grad, gpdm_err *err)
{
    precond_cl *s = e->state;
    int status = enqueue_to_x(e->ctx, e->C, e->n, s->kd, s->L, s->centre, s->cc, z, s->x, err);
    if (!status) status = s->inner->enqueue(s->inner, s->x, E, grad, err);
    if (!status) status = enqueue_grad(e->ctx, e->C, e->n, s->kd, s->L, s->cc, grad, err);
    return status;
}

/* Device copies of p's factors and centres and of chain_centre (C values, checked). */
static int upload(gpdm_cl_ctx *ctx, const gpdm_precond *p, const int *chain_centre, int C,
                  cl_mem *L, cl_mem *centre, cl_mem *cc, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    for (int c = 0; c < C; c++)
        if (chain_centre[c] < 0 || chain_centre[c] >= p->J)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "preconditioner: chain %d has no centre (%d of %d)", c,
                                chain_centre[c], p->J);
    const cl_mem_flags f = CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR;
    GPDM_CL_TRY_PAR(*L = clCreateBuffer(ctx->context, f, sizeof(double) * (size_t)p->J * p->ldab * p->n,
                                        p->L, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(*centre = clCreateBuffer(ctx->context, f, sizeof(double) * (size_t)p->J * p->n,
                                             p->centre, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(*cc = clCreateBuffer(ctx->context, f, sizeof(cl_int) * (size_t)C,
                                         (void *)chain_centre, &clrc),
                    clrc);
fail:
    return status;
}

int gpdm_precond_cl_create(gpdm_cl_energy *inner, const gpdm_precond *p, const int *chain_centre,
                           gpdm_cl_energy *out, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_precond_cl_create: NULL out");
    memset(out, 0, sizeof *out);
    if (!inner || !inner->enqueue || !inner->ctx || !p || !p->J || inner->n != p->n || !chain_centre)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gpdm_precond_cl_create: bad arguments (inner provider of n = "
                            "the preconditioner's, chain centres)");
    precond_cl *s = calloc(1, sizeof *s);
    if (!s) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    *out = (gpdm_cl_energy){inner->C, inner->n, inner->ctx, precond_cl_enqueue, precond_cl_free, s,
                            inner->flops_per_eval + 4.0 * inner->C * p->n * (p->kd + 1)};
    s->inner = inner;
    s->kd = p->kd;
    gpdm_cl_ctx *ctx = inner->ctx;
    status = upload(ctx, p, chain_centre, inner->C, &s->L, &s->centre, &s->cc, err);
    if (status) goto fail;
    GPDM_CL_TRY_PAR(s->x = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE,
                                          sizeof(double) * (size_t)inner->C * p->n, NULL, &clrc),
                    clrc);
    return GPDM_OK;
fail:
    gpdm_cl_energy_free(out);
    memset(out, 0, sizeof *out);
    return status;
}

int gpdm_precond_cl_apply(gpdm_cl_ctx *ctx, const gpdm_precond *p, const int *chain_centre, int C,
                          const double *z, double *x, double *g, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    cl_mem L = NULL, centre = NULL, cc = NULL, bz = NULL, bx = NULL, bg = NULL;
    const size_t bytes = sizeof(double) * (size_t)C * p->n;
    status = upload(ctx, p, chain_centre, C, &L, &centre, &cc, err);
    if (status) goto fail;
    GPDM_CL_TRY_PAR(bz = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, bytes,
                                        (void *)z, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(bx = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE, bytes, NULL, &clrc), clrc);
    GPDM_CL_TRY_PAR(bg = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE | CL_MEM_COPY_HOST_PTR, bytes,
                                        g, &clrc),
                    clrc);
    status = enqueue_to_x(ctx, C, p->n, p->kd, L, centre, cc, bz, bx, err);
    if (!status) status = enqueue_grad(ctx, C, p->n, p->kd, L, cc, bg, err);
    if (status) goto fail;
    GPDM_CL_TRY(clEnqueueReadBuffer(ctx->queue, bx, CL_TRUE, 0, bytes, x, 0, NULL, NULL));
    GPDM_CL_TRY(clEnqueueReadBuffer(ctx->queue, bg, CL_TRUE, 0, bytes, g, 0, NULL, NULL));
fail:
    if (L) clReleaseMemObject(L);
    if (centre) clReleaseMemObject(centre);
    if (cc) clReleaseMemObject(cc);
    if (bz) clReleaseMemObject(bz);
    if (bx) clReleaseMemObject(bx);
    if (bg) clReleaseMemObject(bg);
    return status;
}
