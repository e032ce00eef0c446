/* hmc_cl: the OpenCL HMC driver (host side of src/cl/hmc.cl) and the Gaussian provider. */
#include "cl/hmc_cl.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_rng.h"
#include "gen/hmc_adapt.h"

_Static_assert(sizeof(int) == sizeof(cl_int), "Lc is written to the device as int");

/* Work-group size of the per-chain kernels: env GPDM_HMC_WG (1..1024) if set, else 64
 * halved while half of it still covers n; never above what the kernels and the device
 * allow. */
static int pick_wg(gpdm_cl_ctx *ctx, const cl_kernel *ks, int nk, int n, size_t *wg, gpdm_err *err)
{
    int status = GPDM_OK;
    size_t lim = ctx->info.max_wg_size ? ctx->info.max_wg_size : 1;
    for (int i = 0; i < nk; i++) {
        size_t kwg = 0;
        GPDM_CL_TRY(clGetKernelWorkGroupInfo(ks[i], ctx->info.id, CL_KERNEL_WORK_GROUP_SIZE,
                                             sizeof kwg, &kwg, NULL));
        if (kwg < lim) lim = kwg;
    }
    const char *env = getenv("GPDM_HMC_WG");
    size_t w = 64;
    if (env && *env) {
        char *end = NULL;
        long v = strtol(env, &end, 10);
        if (!end || *end || v < 1 || v > 1024)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "GPDM_HMC_WG='%s': want 1..1024", env);
        w = (size_t)v;
    } else {
        while (w > 1 && w / 2 >= (size_t)n)
            w /= 2;
    }
    if (w > lim) w = lim;
    if (w < 1) w = 1;
    *wg = w;
fail:
    return status;
}

/* ---- the Gaussian target -------------------------------------------------------------- */

int gpdm_hmc_gauss_energy(void *inst, int C, const double *x, double *E, double *grad)
{
    const gpdm_hmc_gauss *g = inst;
    const int n = g->n;
    for (int c = 0; c < C; c++) {
        const double *xc = x + (size_t)c * n;
        double *gc = grad + (size_t)c * n;
        for (int i = 0; i < n; i++) {
            double v;
            if (g->dense) {
                const double *Pi = g->P + (size_t)i * n;
                v = 0;
                for (int j = 0; j < n; j++)
                    v += Pi[j] * (xc[j] - g->mu[j]);
            } else {
                v = g->P[i] * (xc[i] - g->mu[i]);
            }
            gc[i] = v;
        }
        double s = 0;
        for (int i = 0; i < n; i++)
            s += (xc[i] - g->mu[i]) * gc[i];
        E[c] = xc[0] > g->wall ? INFINITY : 0.5 * s;
    }
    return 0;
}

typedef struct gauss_state {
    cl_kernel k;
    cl_mem mu, P;
    size_t wg;
} gauss_state;

static void gauss_free(gpdm_cl_energy *e)
{
    gauss_state *s = e->state;
    if (!s) return;
    if (s->k) clReleaseKernel(s->k);
    if (s->mu) clReleaseMemObject(s->mu);
    if (s->P) clReleaseMemObject(s->P);
    free(s);
    e->state = NULL;
}

static int gauss_enqueue(gpdm_cl_energy *e, cl_mem x, cl_mem E, cl_mem grad, gpdm_err *err)
{
    int status = GPDM_OK;
    gauss_state *s = e->state;
    GPDM_CL_TRY(clSetKernelArg(s->k, 5, sizeof x, &x));
    GPDM_CL_TRY(clSetKernelArg(s->k, 6, sizeof E, &E));
    GPDM_CL_TRY(clSetKernelArg(s->k, 7, sizeof grad, &grad));
    const size_t global = (size_t)e->C * s->wg;
    GPDM_CL_TRY(
        clEnqueueNDRangeKernel(e->ctx->queue, s->k, 1, NULL, &global, &s->wg, 0, NULL, NULL));
fail:
    return status;
}

int gpdm_hmc_cl_gauss_create(gpdm_cl_ctx *ctx, int C, const gpdm_hmc_gauss *g, gpdm_cl_energy *out,
                             gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    cl_program prog = NULL;
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_cl_gauss_create: NULL out");
    memset(out, 0, sizeof *out);
    if (!ctx || !ctx->context || !g || !g->mu || !g->P || C < 1 || g->n < 1 ||
        (double)C * g->n > 1e9)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gpdm_hmc_cl_gauss_create: bad arguments (ctx, C >= 1, n >= 1, "
                            "mu, P)");
    const int n = g->n;
    const size_t psz = (g->dense ? (size_t)n * n : (size_t)n) * sizeof(double);
    if (psz > ctx->info.max_alloc)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gpdm_hmc_cl_gauss_create: P (%zu bytes) over the device's "
                            "allocation limit",
                            psz);
    gauss_state *s = calloc(1, sizeof *s);
    if (!s) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    out->C = C;
    out->n = n;
    out->ctx = ctx;
    out->enqueue = gauss_enqueue;
    out->free_state = gauss_free;
    out->state = s;
    out->flops_per_eval = (double)C * (g->dense ? 2.0 * n * n + 3.0 * n : 5.0 * n);
    status = gpdm_cl_program_get(ctx, "hmc.cl", NULL, &prog, err);
    if (status != GPDM_OK) goto fail;
    GPDM_CL_TRY_PAR(s->k = clCreateKernel(prog, "gpdm_hmc_gauss", &clrc), clrc);
    status = pick_wg(ctx, &s->k, 1, n, &s->wg, err);
    if (status != GPDM_OK) goto fail;
    GPDM_CL_TRY_PAR(s->mu = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                           (size_t)n * sizeof(double), (void *)g->mu, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(s->P = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                          psz, (void *)g->P, &clrc),
                    clrc);
    const cl_int cn = n, cd = g->dense ? 1 : 0;
    const cl_double wall = g->wall;
    GPDM_CL_TRY(clSetKernelArg(s->k, 0, sizeof cn, &cn));
    GPDM_CL_TRY(clSetKernelArg(s->k, 1, sizeof cd, &cd));
    GPDM_CL_TRY(clSetKernelArg(s->k, 2, sizeof wall, &wall));
    GPDM_CL_TRY(clSetKernelArg(s->k, 3, sizeof s->mu, &s->mu));
    GPDM_CL_TRY(clSetKernelArg(s->k, 4, sizeof s->P, &s->P));
    return GPDM_OK;
fail:
    gpdm_cl_energy_free(out);
    memset(out, 0, sizeof *out);
    return status;
}

/* ---- device set-up ---------------------------------------------------------------------- */

#define ARG(k, i, v) GPDM_CL_TRY(clSetKernelArg((k), (i), sizeof(v), &(v)))

static int make_buffer(gpdm_hmc_cl *h, cl_mem *b, size_t bytes, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    GPDM_CL_TRY_PAR(*b = clCreateBuffer(h->ctx->context, CL_MEM_READ_WRITE, bytes, NULL, &clrc),
                    clrc);
fail:
    return status;
}

/* Kernels, buffers and the arguments that never change. */
static int device_setup(gpdm_hmc_cl *h, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    cl_program prog = NULL;
    gpdm_cl_ctx *ctx = h->ctx;
    const gpdm_hmc_opts *o = &h->host.opts;
    const int C = h->host.C, n = h->host.n;
    const size_t cn = (size_t)C * n * sizeof(double), c8 = (size_t)C * sizeof(double);
    const size_t c4 = (size_t)C * sizeof(cl_int);
    if (cn > ctx->info.max_alloc)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "hmc_cl: %d chains x %d (%zu bytes a buffer) over the device's "
                            "allocation limit",
                            C, n, cn);
    h->out_h = calloc((size_t)3 * C, sizeof *h->out_h);
    h->act_h = calloc((size_t)C, sizeof *h->act_h);
    if (!h->out_h || !h->act_h) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    status = gpdm_cl_program_get(ctx, "hmc.cl", NULL, &prog, err);
    if (status != GPDM_OK) goto fail;
    GPDM_CL_TRY_PAR(h->k_begin = clCreateKernel(prog, "gpdm_hmc_begin", &clrc), clrc);
    GPDM_CL_TRY_PAR(h->k_kick_drift = clCreateKernel(prog, "gpdm_hmc_kick_drift", &clrc), clrc);
    GPDM_CL_TRY_PAR(h->k_kick_check = clCreateKernel(prog, "gpdm_hmc_kick_check", &clrc), clrc);
    GPDM_CL_TRY_PAR(h->k_welford = clCreateKernel(prog, "gpdm_hmc_welford", &clrc), clrc);
    const cl_kernel per_chain[3] = {h->k_begin, h->k_kick_drift, h->k_kick_check};
    status = pick_wg(ctx, per_chain, 3, n, &h->wg, err);
    if (status != GPDM_OK) goto fail;
    cl_mem *vec[] = {&h->x, &h->grad, &h->xp, &h->gp, &h->p, &h->minv, &h->w_mean, &h->w_m2};
    for (size_t i = 0; i < sizeof vec / sizeof vec[0] && status == GPDM_OK; i++)
        status = make_buffer(h, vec[i], cn, err);
    cl_mem *sc[] = {&h->E, &h->Ep, &h->eps, &h->H0};
    for (size_t i = 0; i < sizeof sc / sizeof sc[0] && status == GPDM_OK; i++)
        status = make_buffer(h, sc[i], c8, err);
    if (status == GPDM_OK) status = make_buffer(h, &h->Lc, c4, err);
    if (status == GPDM_OK) status = make_buffer(h, &h->active, c4, err);
    if (status == GPDM_OK) status = make_buffer(h, &h->out, 3 * c8, err);
    if (status != GPDM_OK) goto fail;

    const cl_int cn_ = n, cC = C, ctot = C * n;
    const cl_ulong seed = o->seed;
    const cl_double tau = o->tau, maxdH = o->max_delta_H;
    cl_kernel k = h->k_begin;
    ARG(k, 0, cn_);
    ARG(k, 1, cC);
    ARG(k, 2, seed);
    ARG(k, 6, tau);
    ARG(k, 7, h->x);
    ARG(k, 8, h->E);
    ARG(k, 9, h->grad);
    ARG(k, 10, h->minv);
    ARG(k, 11, h->xp);
    ARG(k, 12, h->Ep);
    ARG(k, 13, h->gp);
    ARG(k, 14, h->p);
    ARG(k, 15, h->H0);
    ARG(k, 16, h->active);
    ARG(k, 17, h->out);
    k = h->k_kick_drift;
    ARG(k, 0, cn_);
    ARG(k, 1, tau);
    ARG(k, 2, h->active);
    ARG(k, 3, h->eps);
    ARG(k, 4, h->minv);
    ARG(k, 5, h->gp);
    ARG(k, 6, h->p);
    ARG(k, 7, h->xp);
    k = h->k_kick_check;
    ARG(k, 0, cn_);
    ARG(k, 1, cC);
    ARG(k, 4, seed);
    ARG(k, 6, tau);
    ARG(k, 7, maxdH);
    ARG(k, 8, h->active);
    ARG(k, 9, h->Lc);
    ARG(k, 10, h->eps);
    ARG(k, 11, h->minv);
    ARG(k, 12, h->H0);
    ARG(k, 13, h->p);
    ARG(k, 14, h->xp);
    ARG(k, 15, h->Ep);
    ARG(k, 16, h->gp);
    ARG(k, 17, h->x);
    ARG(k, 18, h->E);
    ARG(k, 19, h->grad);
    ARG(k, 20, h->out);
    k = h->k_welford;
    ARG(k, 0, ctot);
    ARG(k, 2, h->x);
    ARG(k, 3, h->w_mean);
    ARG(k, 4, h->w_m2);
fail:
    return status;
}

/* ---- enqueue helpers ------------------------------------------------------------------- */

static int run_per_chain(gpdm_hmc_cl *h, cl_kernel k, gpdm_err *err)
{
    int status = GPDM_OK;
    const size_t global = (size_t)h->host.C * h->wg;
    GPDM_CL_TRY(clEnqueueNDRangeKernel(h->ctx->queue, k, 1, NULL, &global, &h->wg, 0, NULL, NULL));
fail:
    return status;
}

static int enq_begin(gpdm_hmc_cl *h, uint32_t it, uint32_t purpose, int all, gpdm_err *err)
{
    int status = GPDM_OK;
    const cl_uint cit = it, cp = purpose;
    const cl_int ca = all;
    ARG(h->k_begin, 3, cit);
    ARG(h->k_begin, 4, cp);
    ARG(h->k_begin, 5, ca);
    status = run_per_chain(h, h->k_begin, err);
fail:
    return status;
}

/* kick_drift, the provider, kick_check(mode, step, it): one leapfrog step of all chains. */
static int enq_step(gpdm_hmc_cl *h, int mode, int step, uint32_t it, gpdm_err *err)
{
    int status = run_per_chain(h, h->k_kick_drift, err);
    if (status != GPDM_OK) return status;
    status = h->energy->enqueue(h->energy, h->xp, h->Ep, h->gp, err);
    h->host.res.energy_calls++;
    if (status != GPDM_OK) return status;
    const cl_int cm = mode, cs = step;
    const cl_uint cit = it;
    ARG(h->k_kick_check, 2, cm);
    ARG(h->k_kick_check, 3, cs);
    ARG(h->k_kick_check, 5, cit);
    status = run_per_chain(h, h->k_kick_check, err);
    h->leapfrog_steps++;
fail:
    return status;
}

static int write_buf(gpdm_hmc_cl *h, cl_mem b, size_t bytes, const void *src, gpdm_err *err)
{
    int status = GPDM_OK;
    GPDM_CL_TRY(clEnqueueWriteBuffer(h->ctx->queue, b, CL_FALSE, 0, bytes, src, 0, NULL, NULL));
fail:
    return status;
}

static int read_buf(gpdm_hmc_cl *h, cl_mem b, size_t bytes, void *dst, cl_bool block, gpdm_err *err)
{
    int status = GPDM_OK;
    GPDM_CL_TRY(clEnqueueReadBuffer(h->ctx->queue, b, block, 0, bytes, dst, 0, NULL, NULL));
fail:
    return status;
}

/* On a failure the queue may still hold transfers from host memory: let them finish. */
static int drain(gpdm_hmc_cl *h, int status)
{
    if (status != GPDM_OK && h->ctx && h->ctx->queue) clFinish(h->ctx->queue);
    return status;
}

/* ---- hooks for hmc_adapt's warm-up sequence --------------------------------------------- */

/* Step-size search (protocol in hmc_adapt.h): one attempt = begin for the searching chains,
 * one leapfrog step, one read of the C values H0 - H1. Host arrays written without
 * blocking (active flags, eps) are only changed again after the blocking read. */
static int hook_search(void *inst, gpdm_hmc *m, uint32_t it, gpdm_err *err)
{
    gpdm_hmc_cl *h = inst;
    const int C = m->C;
    int status = GPDM_OK;
    gpdm_hmc_search_reset(m);
    for (int attempt = 0; attempt < GPDM_HMC_SEARCH_ATTEMPTS; attempt++) {
        if (!gpdm_hmc_search_begin(m)) break;
        for (int c = 0; c < C; c++)
            h->act_h[c] = m->active[c];
        status = write_buf(h, h->active, (size_t)C * sizeof(cl_int), h->act_h, err);
        if (status == GPDM_OK)
            status = write_buf(h, h->eps, (size_t)C * sizeof(double), m->eps, err);
        if (status == GPDM_OK)
            status = enq_begin(h, it, GPDM_RNG_SUB(GPDM_RNG_EPS_INIT, attempt), 0, err);
        if (status == GPDM_OK) status = enq_step(h, 1, 1, it, err);
        if (status == GPDM_OK)
            status = read_buf(h, h->out, (size_t)C * sizeof(double), h->out_h, CL_TRUE, err);
        if (status != GPDM_OK) return drain(h, status);
        for (int c = 0; c < C; c++)
            if (m->active[c]) m->astat[c] = h->out_h[c];
        status = gpdm_hmc_search_decide(m, attempt, err);
        if (status != GPDM_OK) return status;
    }
    return GPDM_OK;
}

static int hook_welford(void *inst, gpdm_hmc *m, gpdm_err *err)
{
    gpdm_hmc_cl *h = inst;
    int status = GPDM_OK;
    m->w_count++;
    const cl_double k = m->w_count;
    const size_t global = (size_t)m->C * m->n;
    ARG(h->k_welford, 1, k);
    GPDM_CL_TRY(
        clEnqueueNDRangeKernel(h->ctx->queue, h->k_welford, 1, NULL, &global, NULL, 0, NULL, NULL));
fail:
    return status;
}

/* The window's sums come from the device; the update is the host's; minv and the cleared
 * sums go back (written without blocking: unchanged until the next blocking read). */
static int hook_mass(void *inst, gpdm_hmc *m, gpdm_err *err)
{
    gpdm_hmc_cl *h = inst;
    const size_t cn = (size_t)m->C * m->n * sizeof(double);
    int status = read_buf(h, h->w_mean, cn, m->w_mean, CL_FALSE, err);
    if (status == GPDM_OK) status = read_buf(h, h->w_m2, cn, m->w_m2, CL_TRUE, err);
    if (status != GPDM_OK) return drain(h, status);
    gpdm_hmc_mass_update(m);
    status = write_buf(h, h->minv, cn, m->minv, err);
    if (status == GPDM_OK) status = write_buf(h, h->w_mean, cn, m->w_mean, err);
    if (status == GPDM_OK) status = write_buf(h, h->w_m2, cn, m->w_m2, err);
    return drain(h, status);
}

/* ---- init / free ------------------------------------------------------------------------ */

/* gpdm_hmc_init's energy evaluation at x0: sets the device up on the way. */
static int init_energy(void *inst, int C, const double *x, double *E, double *grad)
{
    gpdm_hmc_cl *h = inst;
    gpdm_err *err = &h->cb_err;
    const size_t cn = (size_t)C * h->host.n * sizeof(double);
    int status = device_setup(h, err);
    if (status == GPDM_OK) status = write_buf(h, h->x, cn, x, err);
    if (status == GPDM_OK) status = write_buf(h, h->xp, cn, x, err);
    if (status == GPDM_OK) status = h->energy->enqueue(h->energy, h->xp, h->Ep, h->gp, err);
    if (status == GPDM_OK)
        status = read_buf(h, h->Ep, (size_t)C * sizeof(double), E, CL_FALSE, err);
    if (status == GPDM_OK) status = read_buf(h, h->gp, cn, grad, CL_TRUE, err);
    if (status != GPDM_OK && !h->cb_err.code) h->cb_err.code = status;
    return drain(h, status);
}

void gpdm_hmc_cl_free(gpdm_hmc_cl *h)
{
    if (!h) return;
    cl_kernel ks[] = {h->k_begin, h->k_kick_drift, h->k_kick_check, h->k_welford};
    for (size_t i = 0; i < sizeof ks / sizeof ks[0]; i++)
        if (ks[i]) clReleaseKernel(ks[i]);
    cl_mem bs[] = {h->x,   h->E,  h->grad, h->xp,     h->Ep,  h->gp,     h->p,   h->minv,
                   h->eps, h->Lc, h->H0,   h->active, h->out, h->w_mean, h->w_m2};
    for (size_t i = 0; i < sizeof bs / sizeof bs[0]; i++)
        if (bs[i]) clReleaseMemObject(bs[i]);
    free(h->out_h);
    free(h->act_h);
    gpdm_hmc_free(&h->host);
    memset(h, 0, sizeof *h);
}

int gpdm_hmc_cl_init(gpdm_hmc_cl *h, gpdm_cl_energy *energy, const gpdm_hmc_opts *opts,
                     const double *x0, gpdm_err *err)
{
    if (!h) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_cl_init: NULL h");
    memset(h, 0, sizeof *h);
    if (!energy || !energy->enqueue || !energy->ctx || !energy->ctx->context || !energy->ctx->queue)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gpdm_hmc_cl_init: NULL or unset energy provider (or its ctx)");
    h->energy = energy;
    h->ctx = energy->ctx;
    int st = gpdm_hmc_init(&h->host, energy->C, energy->n, opts, init_energy, h, x0, err);
    if (st != GPDM_OK) {
        if (h->cb_err.code && err) {
            err->code = h->cb_err.code;
            memcpy(err->msg, h->cb_err.msg, sizeof err->msg);
        }
        gpdm_hmc_cl_free(h);
        return st;
    }
    gpdm_hmc *m = &h->host;
    const size_t cn = (size_t)m->C * m->n * sizeof(double);
    int status = GPDM_OK;
    status = write_buf(h, h->E, (size_t)m->C * sizeof(double), m->E, err);
    if (status == GPDM_OK) status = write_buf(h, h->grad, cn, m->grad, err);
    if (status == GPDM_OK) status = write_buf(h, h->minv, cn, m->minv, err);
    if (status == GPDM_OK) status = write_buf(h, h->w_mean, cn, m->w_mean, err);
    if (status == GPDM_OK) status = write_buf(h, h->w_m2, cn, m->w_m2, err);
    if (status == GPDM_OK) GPDM_CL_TRY(clFinish(h->ctx->queue));
    if (status == GPDM_OK) return GPDM_OK;
fail:
    drain(h, status);
    gpdm_hmc_cl_free(h);
    return status;
}

/* ---- one iteration ---------------------------------------------------------------------- */

static int transition(gpdm_hmc_cl *h, uint32_t it, int warm, double *mean_a, long *ndiv,
                      gpdm_err *err)
{
    gpdm_hmc *m = &h->host;
    const int C = m->C, n = m->n, K = m->opts.n_iter;
    const int steps = gpdm_hmc_jitter(m, it);
    int status = write_buf(h, h->eps, (size_t)C * sizeof(double), m->epsc, err);
    if (status == GPDM_OK) status = write_buf(h, h->Lc, (size_t)C * sizeof(cl_int), m->Lc, err);
    if (status == GPDM_OK) status = enq_begin(h, it, GPDM_RNG_MOMENTUM, 1, err);
    for (int s = 1; s <= steps && status == GPDM_OK; s++)
        status = enq_step(h, 0, s, it, err);
    if (status == GPDM_OK && !warm && m->res.draws) { /* kept draw k: rect reads into place */
        const size_t k = (size_t)it - (size_t)m->opts.n_warmup;
        const size_t zero[3] = {0, 0, 0};
        const size_t ho[3] = {k * n * sizeof(double), 0, 0}, hr[3] = {n * sizeof(double), C, 1};
        const size_t eo[3] = {k * sizeof(double), 0, 0}, er[3] = {sizeof(double), C, 1};
        GPDM_CL_TRY(clEnqueueReadBufferRect(h->ctx->queue, h->x, CL_FALSE, zero, ho, hr,
                                            n * sizeof(double), 0, (size_t)K * n * sizeof(double),
                                            0, m->res.draws, 0, NULL, NULL));
        GPDM_CL_TRY(clEnqueueReadBufferRect(h->ctx->queue, h->E, CL_FALSE, zero, eo, er,
                                            sizeof(double), 0, (size_t)K * sizeof(double), 0,
                                            m->res.energies, 0, NULL, NULL));
    }
    if (status == GPDM_OK)
        status = read_buf(h, h->out, (size_t)3 * C * sizeof(double), h->out_h, CL_TRUE, err);
    if (status != GPDM_OK) goto fail;
    long div = 0;
    double sum = 0;
    for (int c = 0; c < C; c++) {
        const int acc = h->out_h[C + c] != 0, dv = h->out_h[2 * C + c] != 0;
        const double dH = h->out_h[c]; /* hmc.c: a = dH >= 0 ? 1 : exp(dH), 0 if divergent */
        m->astat[c] = dv ? 0 : dH >= 0 ? 1.0 : exp(dH);
        if (dv) {
            div++;
            if (warm)
                m->res.warmup_divergences[c]++;
            else
                m->res.divergences[c]++;
        }
        if (!warm) m->accepted[c] += acc;
        sum += m->astat[c];
    }
    *mean_a = sum / C;
    *ndiv = div;
    return GPDM_OK;
fail:
    return drain(h, status);
}

int gpdm_hmc_cl_step(gpdm_hmc_cl *h, gpdm_hmc_report *rep, gpdm_err *err)
{
    if (!h || !h->host.x || !h->k_begin)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_cl_step: not initialised");
    gpdm_hmc *m = &h->host;
    const gpdm_hmc_opts *o = &m->opts;
    const int C = m->C, nw = o->n_warmup;
    if (m->iter >= nw + o->n_iter)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_cl_step: all %d iterations done",
                            nw + o->n_iter);
    const gpdm_hmc_hooks hooks = {h, hook_welford, hook_mass, hook_search};
    const int it = m->iter, warm = it < nw;
    int st;
    if (it == 0) {
        st = gpdm_hmc_adapt_start(m, &hooks, err);
        if (st != GPDM_OK) return st;
    }
    double mean_a = 0;
    long ndiv = 0;
    st = transition(h, (uint32_t)it, warm, &mean_a, &ndiv, err);
    if (st != GPDM_OK) return st;
    double eps_mean = 0;
    for (int c = 0; c < C; c++)
        eps_mean += m->epsc[c];
    eps_mean /= C;
    if (warm) {
        st = gpdm_hmc_adapt_warmup(m, it, mean_a, &hooks, err);
        if (st != GPDM_OK) return st;
    } else {
        for (int c = 0; c < C; c++)
            m->astat_sum[c] += m->astat[c];
    }
    m->iter++;
    gpdm_hmc_finish_results(m);
    if (rep) {
        rep->iteration = it;
        rep->warmup = warm;
        rep->mean_accept = mean_a;
        rep->eps = eps_mean;
        rep->divergences = ndiv;
        long tot = 0;
        for (int c = 0; c < C; c++)
            tot += m->res.divergences[c] + m->res.warmup_divergences[c];
        rep->total_divergences = tot;
    }
    return GPDM_OK;
}

int gpdm_hmc_cl_read_state(gpdm_hmc_cl *h, gpdm_err *err)
{
    if (!h || !h->host.x || !h->k_begin)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_cl_read_state: not initialised");
    gpdm_hmc *m = &h->host;
    const size_t cn = (size_t)m->C * m->n * sizeof(double);
    int status = read_buf(h, h->x, cn, m->x, CL_FALSE, err);
    if (status == GPDM_OK) status = read_buf(h, h->grad, cn, m->grad, CL_FALSE, err);
    if (status == GPDM_OK)
        status = read_buf(h, h->E, (size_t)m->C * sizeof(double), m->E, CL_TRUE, err);
    return drain(h, status);
}

int gpdm_hmc_cl_run(gpdm_hmc_cl *h, gpdm_err *err)
{
    if (!h || !h->host.x || !h->k_begin)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_cl_run: not initialised");
    const gpdm_hmc_opts *o = &h->host.opts;
    const int total = o->n_warmup + o->n_iter;
    int st = GPDM_OK;
    while (st == GPDM_OK && h->host.iter < total) {
        gpdm_hmc_report rep;
        st = gpdm_hmc_cl_step(h, &rep, err);
        if (st == GPDM_OK && o->progress && o->progress(o->progress_inst, &rep) != 0)
            st = gpdm_err_set(err, GPDM_ERR_CANCELLED, "hmc: cancelled at iteration %d",
                              rep.iteration);
    }
    if (st == GPDM_OK || st == GPDM_ERR_CANCELLED) {
        int rs = gpdm_hmc_cl_read_state(h, err);
        if (st == GPDM_OK) st = rs;
    }
    return st;
}

const gpdm_hmc_result *gpdm_hmc_cl_result(const gpdm_hmc_cl *h)
{
    return h ? &h->host.res : NULL;
}

int gpdm_hmc_cl_leapfrog(gpdm_hmc_cl *h, int L, const double *eps, double *x, double *p, double *E,
                         double *grad, gpdm_err *err)
{
    if (!h || !h->host.x || !h->k_begin || L < 0 || !eps || !x || !p || !E || !grad)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_hmc_cl_leapfrog: bad arguments");
    gpdm_hmc *m = &h->host;
    const int C = m->C;
    const size_t cn = (size_t)C * m->n * sizeof(double), c8 = (size_t)C * sizeof(double);
    for (int c = 0; c < C; c++)
        h->act_h[c] = 1;
    int status = write_buf(h, h->xp, cn, x, err);
    if (status == GPDM_OK) status = write_buf(h, h->p, cn, p, err);
    if (status == GPDM_OK) status = write_buf(h, h->gp, cn, grad, err);
    if (status == GPDM_OK) status = write_buf(h, h->Ep, c8, E, err);
    if (status == GPDM_OK) status = write_buf(h, h->eps, c8, eps, err);
    if (status == GPDM_OK)
        status = write_buf(h, h->active, (size_t)C * sizeof(cl_int), h->act_h, err);
    for (int s = 0; s < L && status == GPDM_OK; s++)
        status = enq_step(h, 2, s + 1, 0, err);
    if (status == GPDM_OK) status = read_buf(h, h->xp, cn, x, CL_FALSE, err);
    if (status == GPDM_OK) status = read_buf(h, h->p, cn, p, CL_FALSE, err);
    if (status == GPDM_OK) status = read_buf(h, h->gp, cn, grad, CL_FALSE, err);
    if (status == GPDM_OK) status = read_buf(h, h->Ep, c8, E, CL_TRUE, err);
    return drain(h, status);
}
