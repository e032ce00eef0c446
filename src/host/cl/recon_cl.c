/* recon_cl: reconstruction on an OpenCL device (recon.h "OpenCL"; kernels kern_rbf.cl,
 * gemm.cl, recon.cl). Per call: upload the points (transposed to P x q column-major on the
 * host, into a staging buffer made at create), then one of two forms:
 *   GPU form (work-items over points, coalesced): the P x N cross-kernel block, one GEMM
 *   Kt (P x N) * B (N x D) for all points, the mean added, sigma^2 by forward substitution,
 *   one read of Y (rectangular, into the caller's ld) and of sigma2;
 *   CPU form (a CPU device; PoCL vectorises explicit vector types, not those loops): the
 *   transposed block KtT (N x P, a column per point, double8 over training points), Y^T =
 *   B^T KtT and V = L^-1 KtT through gpdm_gemm_p8 (B^T and L^-1 packed at create),
 *   sigma^2 = kxx - |V[:, p]|^2, Y^T read back and transposed, with the mean, on the host.
 * Env GPDM_RECON_CL=v8 | tiled overrides the choice (tests run both on PoCL). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/cl_gemm.h"
#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "core/gpdm_linalg.h"
#include "gen/recon.h"

#define RC_GEMM_TS  16
#define RC_GEMM_WPT 4
#define RC_P8_NB    6
#define RC_DEFINES  "GEMM_TS=16 GEMM_WPT=4 GEMM_P8_NB=6"
#define RC_WG       64

struct gpdm_recon_cl {
    gpdm_cl_ctx *ctx;
    const gpdm_recon *r;
    int Pmax;
    int v8; /* the CPU form */
    cl_kernel k_rbf, k_gemm, k_mean, k_s2;  /* owned by the ctx's cache */
    cl_kernel k_rows8, k_p8, k_s28;         /* CPU form */
    cl_mem dX, dL, dB, dmean, dZ, dKt, dY, ds2;
    cl_mem dXp, dBtp, dLinvp, dV;           /* CPU form: packed X, B^T, L^-1; V = L^-1 KtT */
    size_t l_rbf[2], l_1d;
    double *Zh; /* Pmax x q host staging */
    double *Yt; /* CPU form: D x Pmax host staging */
};

static size_t round_up(size_t v, size_t m) { return (v + m - 1) / m * m; }

static int kernel_wg(gpdm_cl_ctx *ctx, cl_kernel k, size_t *out, gpdm_err *err)
{
    int status = GPDM_OK;
    size_t kwg = 0;
    GPDM_CL_TRY(clGetKernelWorkGroupInfo(k, ctx->info.id, CL_KERNEL_WORK_GROUP_SIZE, sizeof kwg,
                                         &kwg, NULL));
    if (kwg > ctx->info.max_wg_size) kwg = ctx->info.max_wg_size;
    *out = kwg;
fail:
    return status;
}

void gpdm_recon_cl_free(gpdm_recon_cl **rcp)
{
    if (!rcp || !*rcp) return;
    gpdm_recon_cl *rc = *rcp;
    cl_mem *bufs[] = {&rc->dX,  &rc->dL,   &rc->dB,    &rc->dmean, &rc->dZ, &rc->dKt,
                      &rc->dY,  &rc->ds2,  &rc->dXp,   &rc->dBtp,  &rc->dLinvp, &rc->dV};
    for (size_t i = 0; i < sizeof bufs / sizeof bufs[0]; i++)
        if (*bufs[i]) {
            clReleaseMemObject(*bufs[i]);
            *bufs[i] = NULL;
        }
    free(rc->Zh);
    free(rc->Yt);
    free(rc);
    *rcp = NULL;
}

static int mkbuf(gpdm_cl_ctx *ctx, cl_mem *m, size_t bytes, const double *host, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    const cl_mem_flags fl = host ? CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR : CL_MEM_READ_WRITE;
    GPDM_CL_TRY_PAR(*m = clCreateBuffer(ctx->context, fl, bytes, (void *)host, &clrc), clrc);
fail:
    return status;
}

/* The CPU form's kernels, packed operands (L^-1 by dtrtri: V = L^-1 KtT is then one product,
 * as gen_cl does for the dynamics), V and the host staging of Y^T. */
static int create_v8(gpdm_recon_cl *rc, gpdm_err *err)
{
    int status = GPDM_OK;
    gpdm_cl_ctx *ctx = rc->ctx;
    const gpdm_recon *r = rc->r;
    const size_t N = (size_t)r->N, D = (size_t)r->D, q = (size_t)r->q, P = (size_t)rc->Pmax;
    const size_t N8 = (N + 7) / 8 * 8, D8 = (D + 7) / 8 * 8, ds = sizeof(double);
    double *tmp = NULL;
    if ((status = gpdm_cl_kernel_get(ctx, "recon.cl", NULL, "gpdm_recon_rows_v8", &rc->k_rows8,
                                     err)) ||
        (status = gpdm_cl_kernel_get(ctx, "recon.cl", NULL, "gpdm_recon_sigma2_v8", &rc->k_s28,
                                     err)) ||
        (status = gpdm_cl_kernel_get(ctx, "gemm.cl", RC_DEFINES, "gpdm_gemm_p8", &rc->k_p8, err)))
        return status;
    rc->Yt = malloc(D * P * ds);
    tmp = malloc((N * N + N8 * N + D8 * N + N8 * q) * ds);
    if (!rc->Yt || !tmp) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "recon (cl): out of memory (%d points)",
                              rc->Pmax);
        goto fail;
    }
    double *linv = tmp, *lp = linv + N * N, *bp = lp + N8 * N, *xp = bp + D8 * N;
    if ((status = gpdm_linalg_tri_inverse_lower(r->N, r->L, r->N, linv, "recon (cl): K_Y", err)))
        goto fail;
    gpdm_linalg_pack8(linv, r->N, r->N, r->N, 0, lp);
    gpdm_linalg_pack8(r->B, r->D, r->N, r->N, 1, bp);
    gpdm_linalg_pack8(r->X, r->N, r->q, r->N, 0, xp);
    if ((status = mkbuf(ctx, &rc->dLinvp, N8 * N * ds, lp, err)) ||
        (status = mkbuf(ctx, &rc->dBtp, D8 * N * ds, bp, err)) ||
        (status = mkbuf(ctx, &rc->dXp, N8 * q * ds, xp, err)) ||
        (status = mkbuf(ctx, &rc->dV, N * P * ds, NULL, err)))
        goto fail;
fail:
    free(tmp);
    return status;
}

#define ARG(k, i, v) GPDM_CL_TRY(clSetKernelArg((k), (i), sizeof(v), &(v)))

/* C = A B with A packed (gpdm_gemm_p8, dense, one batch): M x N, K inner; C ld M. */
static int p8(gpdm_recon_cl *rc, int M, int N, int K, cl_mem A, int tri, cl_mem B, cl_mem C,
              gpdm_err *err)
{
    const gpdm_cl_p8 p = {.M = M, .N = N, .K = K, .alpha = 1.0, .A = A, .tri = tri, .B = B,
                          .ldb = K, .C = C, .ldc = M, .nb = 1};
    return gpdm_cl_gemm_p8(rc->ctx->queue, rc->k_p8, RC_P8_NB, &p, NULL, err);
}

/* The CPU form of one call (see the top): Y (ld ldy, mean added) and sigma2 (may be NULL). */
static int eval_v8(gpdm_recon_cl *rc, int P, double *Y, int ldy, double *sigma2, gpdm_err *err)
{
    int status = GPDM_OK;
    const gpdm_recon *r = rc->r;
    const int N = r->N, D = r->D, q = r->q;
    cl_command_queue qu = rc->ctx->queue;
    {
        cl_kernel k = rc->k_rows8;
        const cl_int cP = P, cN = N, cq = q;
        const cl_double b1 = r->b[0], b2 = r->b[1];
        ARG(k, 0, cP);
        ARG(k, 1, cN);
        ARG(k, 2, cq);
        ARG(k, 3, rc->dZ);
        ARG(k, 4, rc->dXp);
        ARG(k, 5, b1);
        ARG(k, 6, b2);
        ARG(k, 7, rc->dKt);
        const size_t global = (size_t)P;
        GPDM_CL_TRY(clEnqueueNDRangeKernel(qu, k, 1, NULL, &global, NULL, 0, NULL, NULL));
    }
    if ((status = p8(rc, D, P, N, rc->dBtp, 0, rc->dKt, rc->dY, err))) goto fail;
    if (sigma2) {
        if ((status = p8(rc, N, P, N, rc->dLinvp, 1, rc->dKt, rc->dV, err))) goto fail;
        cl_kernel k = rc->k_s28;
        const cl_int cP = P, cN = N;
        const cl_double kxx = r->kxx, fl = 1.0 / r->b[2];
        ARG(k, 0, cP);
        ARG(k, 1, cN);
        ARG(k, 2, rc->dV);
        ARG(k, 3, kxx);
        ARG(k, 4, fl);
        ARG(k, 5, rc->ds2);
        const size_t global = (size_t)P;
        GPDM_CL_TRY(clEnqueueNDRangeKernel(qu, k, 1, NULL, &global, NULL, 0, NULL, NULL));
        GPDM_CL_TRY(clEnqueueReadBuffer(qu, rc->ds2, CL_FALSE, 0, (size_t)P * sizeof(double),
                                        sigma2, 0, NULL, NULL));
    }
    GPDM_CL_TRY(clEnqueueReadBuffer(qu, rc->dY, CL_TRUE, 0, (size_t)D * P * sizeof(double), rc->Yt,
                                    0, NULL, NULL));
    for (int j = 0; j < D; j++)
        for (int p = 0; p < P; p++)
            Y[p + (size_t)j * ldy] = rc->Yt[j + (size_t)p * D] + r->mean[j];
fail:
    return status;
}

int gpdm_recon_cl_create(gpdm_cl_ctx *ctx, const gpdm_recon *r, int Pmax, gpdm_recon_cl **out,
                         gpdm_err *err)
{
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "recon (cl): no output");
    *out = NULL;
    if (!ctx || !ctx->context || !r || !r->mem || Pmax < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "recon (cl): bad arguments (Pmax %d)", Pmax);
    int status = GPDM_OK;
    cl_int clrc;
    gpdm_recon_cl *rc = calloc(1, sizeof *rc);
    if (!rc) return gpdm_err_set(err, GPDM_ERR_NOMEM, "recon (cl): out of memory");
    rc->ctx = ctx;
    rc->r = r;
    rc->Pmax = Pmax;
    const size_t N = (size_t)r->N, D = (size_t)r->D, q = (size_t)r->q, P = (size_t)Pmax;
    const size_t ds = sizeof(double);
    rc->Zh = malloc(P * q * ds);
    if (!rc->Zh) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "recon (cl): out of memory (%d points)", Pmax);
        goto fail;
    }
    rc->v8 = (ctx->info.type & CL_DEVICE_TYPE_CPU) != 0;
    {
        const char *v = getenv("GPDM_RECON_CL");
        if (v && *v) {
            if (!strcmp(v, "v8")) {
                rc->v8 = 1;
            } else if (!strcmp(v, "tiled")) {
                rc->v8 = 0;
            } else {
                status = gpdm_err_set(err, GPDM_ERR_INVALID, "GPDM_RECON_CL='%s': want v8 or tiled",
                                      v);
                goto fail;
            }
        }
    }
    if ((status = gpdm_cl_kernel_get(ctx, "kern_rbf.cl", NULL, "gpdm_kern_rbf", &rc->k_rbf, err)) ||
        (status = gpdm_cl_kernel_get(ctx, "gemm.cl", RC_DEFINES, "gpdm_gemm", &rc->k_gemm, err)) ||
        (status = gpdm_cl_kernel_get(ctx, "recon.cl", NULL, "gpdm_recon_add_mean", &rc->k_mean,
                                     err)) ||
        (status = gpdm_cl_kernel_get(ctx, "recon.cl", NULL, "gpdm_recon_sigma2", &rc->k_s2, err)))
        goto fail;
    {
        size_t w_rbf = 0, w_gemm = 0, w_mean = 0, w_s2 = 0;
        if ((status = kernel_wg(ctx, rc->k_rbf, &w_rbf, err)) ||
            (status = kernel_wg(ctx, rc->k_gemm, &w_gemm, err)) ||
            (status = kernel_wg(ctx, rc->k_mean, &w_mean, err)) ||
            (status = kernel_wg(ctx, rc->k_s2, &w_s2, err)))
            goto fail;
        if (w_gemm < (size_t)(RC_GEMM_TS * RC_GEMM_TS / RC_GEMM_WPT)) {
            status = gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                                  "recon (cl): device allows %zu work-items for gpdm_gemm, need %d",
                                  w_gemm, RC_GEMM_TS * RC_GEMM_TS / RC_GEMM_WPT);
            goto fail;
        }
        rc->l_rbf[0] = 32;
        rc->l_rbf[1] = 8;
        while (rc->l_rbf[1] > 1 && rc->l_rbf[0] * rc->l_rbf[1] > w_rbf) rc->l_rbf[1] /= 2;
        while (rc->l_rbf[0] > 1 && rc->l_rbf[0] * rc->l_rbf[1] > w_rbf) rc->l_rbf[0] /= 2;
        size_t w1 = w_mean < w_s2 ? w_mean : w_s2;
        rc->l_1d = RC_WG;
        while (rc->l_1d > 1 && rc->l_1d > w1) rc->l_1d /= 2;
    }
    GPDM_CL_TRY_PAR(rc->dX = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                            N * q * ds, r->X, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(rc->dL = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                            N * N * ds, r->L, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(rc->dB = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR,
                                            N * D * ds, r->B, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(rc->dmean = clCreateBuffer(ctx->context,
                                               CL_MEM_READ_ONLY | CL_MEM_COPY_HOST_PTR, D * ds,
                                               r->mean, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(rc->dZ = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY, P * q * ds, NULL, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(rc->dKt = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE, P * N * ds, NULL,
                                             &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(rc->dY = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE, P * D * ds, NULL, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(rc->ds2 = clCreateBuffer(ctx->context, CL_MEM_WRITE_ONLY, P * ds, NULL, &clrc),
                    clrc);
    if (rc->v8 && (status = create_v8(rc, err))) goto fail;
    *out = rc;
    return GPDM_OK;
fail:
    gpdm_recon_cl_free(&rc);
    return status;
}

/* The P frame-major points Xp, checked finite, transposed into rc->Zh (P x q). */
static int stage_points(gpdm_recon_cl *rc, const double *Xp, int P, gpdm_err *err)
{
    const int q = rc->r->q;
    for (int p = 0; p < P; p++)
        for (int k = 0; k < q; k++) {
            const double v = Xp[(size_t)p * q + k];
            if (!isfinite(v))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon (cl): latent point %d is not finite",
                                    p);
            rc->Zh[p + (size_t)k * P] = v;
        }
    return GPDM_OK;
}

/* GPU form: Kt (P x N) = k_Y(points, training) into dKt: kern_rbf with X = points (dZ),
 * Z = training (dX). */
static int enqueue_kt(gpdm_recon_cl *rc, int P, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue qu = rc->ctx->queue;
    const gpdm_recon *r = rc->r;
    const int N = r->N, q = r->q;
    cl_kernel k = rc->k_rbf;
    const cl_int cn = P, cm = N, cq = q, cldx = P, cldz = N, cldk = P;
    const cl_double b1 = r->b[0], b2 = r->b[1], noise = 0.0;
    ARG(k, 0, cn);
    ARG(k, 1, cm);
    ARG(k, 2, cq);
    ARG(k, 3, rc->dZ);
    ARG(k, 4, cldx);
    ARG(k, 5, rc->dX);
    ARG(k, 6, cldz);
    ARG(k, 7, b1);
    ARG(k, 8, b2);
    ARG(k, 9, noise);
    ARG(k, 10, rc->dKt);
    ARG(k, 11, cldk);
    const size_t global[2] = {round_up((size_t)P, rc->l_rbf[0]), round_up((size_t)N, rc->l_rbf[1])};
    GPDM_CL_TRY(clEnqueueNDRangeKernel(qu, k, 2, NULL, global, rc->l_rbf, 0, NULL, NULL));
fail:
    return status;
}

/* GPU form: Y (P x D, dY) = Kt B: gemm.cl with M = P, N = D, K = N. */
static int enqueue_product(gpdm_recon_cl *rc, int P, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue qu = rc->ctx->queue;
    const int N = rc->r->N, D = rc->r->D;
    cl_kernel k = rc->k_gemm;
    const cl_int cM = P, cN = D, cK = N, clda = P, cldb = N, ctb = 0, cus = 0, cldci = P, cldc = P;
    const cl_double ca = 1.0, cb = 0.0;
    ARG(k, 0, cM);
    ARG(k, 1, cN);
    ARG(k, 2, cK);
    ARG(k, 3, ca);
    ARG(k, 4, rc->dKt);
    ARG(k, 5, clda);
    ARG(k, 6, rc->dB);
    ARG(k, 7, cldb);
    ARG(k, 8, ctb);
    ARG(k, 9, rc->dKt); /* s: unused (use_s 0) */
    ARG(k, 10, cus);
    ARG(k, 11, cb);
    ARG(k, 12, rc->dY); /* Cin: unused (beta 0) */
    ARG(k, 13, cldci);
    ARG(k, 14, rc->dY);
    ARG(k, 15, cldc);
    const size_t ts = RC_GEMM_TS, wpt = RC_GEMM_WPT;
    const size_t local[2] = {ts, ts / wpt};
    const size_t global[2] = {round_up((size_t)P, ts), round_up((size_t)D, ts) / wpt};
    GPDM_CL_TRY(clEnqueueNDRangeKernel(qu, k, 2, NULL, global, local, 0, NULL, NULL));
fail:
    return status;
}

/* GPU form: the pose mean (dmean) added to Y (dY, P x D). */
static int enqueue_add_mean(gpdm_recon_cl *rc, int P, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue qu = rc->ctx->queue;
    const int D = rc->r->D;
    cl_kernel k = rc->k_mean;
    const cl_int cP = P, cD = D;
    ARG(k, 0, cP);
    ARG(k, 1, cD);
    ARG(k, 2, rc->dmean);
    ARG(k, 3, rc->dY);
    const size_t local[2] = {rc->l_1d, 1};
    const size_t global[2] = {round_up((size_t)P, rc->l_1d), (size_t)D};
    GPDM_CL_TRY(clEnqueueNDRangeKernel(qu, k, 2, NULL, global, local, 0, NULL, NULL));
fail:
    return status;
}

/* GPU form: sigma^2 of the P points into ds2, by forward substitution with L (dL) on Kt. */
static int enqueue_sigma2(gpdm_recon_cl *rc, int P, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue qu = rc->ctx->queue;
    const gpdm_recon *r = rc->r;
    const int N = r->N;
    cl_kernel k = rc->k_s2;
    const cl_int cP = P, cN = N;
    const cl_double kxx = r->kxx, fl = 1.0 / r->b[2];
    ARG(k, 0, cP);
    ARG(k, 1, cN);
    ARG(k, 2, rc->dL);
    ARG(k, 3, rc->dKt);
    ARG(k, 4, kxx);
    ARG(k, 5, fl);
    ARG(k, 6, rc->ds2);
    const size_t global = round_up((size_t)P, rc->l_1d);
    GPDM_CL_TRY(clEnqueueNDRangeKernel(qu, k, 1, NULL, &global, &rc->l_1d, 0, NULL, NULL));
fail:
    return status;
}

/* The GPU form (points in dZ): Kt, Y = Kt B plus the mean, sigma^2 (sigma2 != NULL), then
 * the reads of Y (rectangular, into the caller's ld ldy) and sigma2, not waited for. */
static int eval_gpu(gpdm_recon_cl *rc, int P, double *Y, int ldy, double *sigma2, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_command_queue qu = rc->ctx->queue;
    const int D = rc->r->D;
    const size_t ds = sizeof(double);
    if ((status = enqueue_kt(rc, P, err)) || (status = enqueue_product(rc, P, err)) ||
        (status = enqueue_add_mean(rc, P, err)))
        goto fail;
    if (sigma2 && (status = enqueue_sigma2(rc, P, err))) goto fail;
    {
        const size_t origin[3] = {0, 0, 0};
        const size_t region[3] = {(size_t)P * ds, (size_t)D, 1};
        GPDM_CL_TRY(clEnqueueReadBufferRect(qu, rc->dY, CL_FALSE, origin, origin, region,
                                            (size_t)P * ds, 0, (size_t)ldy * ds, 0, Y, 0, NULL,
                                            NULL));
    }
    if (sigma2)
        GPDM_CL_TRY(clEnqueueReadBuffer(qu, rc->ds2, CL_FALSE, 0, (size_t)P * ds, sigma2, 0, NULL,
                                        NULL));
fail:
    return status;
}

/* The results read back: every pose value and (sigma2 != NULL) sigma^2 finite. */
static int check_results(const gpdm_recon_cl *rc, int P, const double *Y, int ldy,
                         const double *sigma2, gpdm_err *err)
{
    const int D = rc->r->D;
    for (int j = 0; j < D; j++)
        for (int p = 0; p < P; p++)
            if (!isfinite(Y[p + (size_t)j * ldy]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon (cl): pose of point %d is not finite",
                                    p);
    if (sigma2)
        for (int p = 0; p < P; p++)
            if (!isfinite(sigma2[p]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                    "recon (cl): sigma^2 of point %d is not finite", p);
    return GPDM_OK;
}

int gpdm_recon_cl_eval(gpdm_recon_cl *rc, const double *Xp, int P, double *Y, int ldy,
                       double *sigma2, gpdm_err *err)
{
    if (!rc || !Xp || !Y || P < 1 || P > rc->Pmax || ldy < P)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "recon (cl): bad arguments (P %d of %d, ldy %d)",
                            P, rc ? rc->Pmax : 0, ldy);
    int status = GPDM_OK;
    const int q = rc->r->q;
    const size_t ds = sizeof(double);
    if ((status = stage_points(rc, Xp, P, err))) return status;
    cl_command_queue qu = rc->ctx->queue;
    GPDM_CL_TRY(
        clEnqueueWriteBuffer(qu, rc->dZ, CL_FALSE, 0, (size_t)P * q * ds, rc->Zh, 0, NULL, NULL));
    if (rc->v8)
        status = eval_v8(rc, P, Y, ldy, sigma2, err);
    else
        status = eval_gpu(rc, P, Y, ldy, sigma2, err);
    if (status) goto fail;
    GPDM_CL_TRY(clFinish(qu));
    return check_results(rc, P, Y, ldy, sigma2, err);
fail:
    if (qu) clFinish(qu);
    return status;
}
