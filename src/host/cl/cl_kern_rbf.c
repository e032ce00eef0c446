/* cl_kern_rbf: host side of src/cl/kern_rbf.cl. */
#include "cl/cl_kern_rbf.h"

#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "model/kern_rbf.h"

/* Work-group shape for the 2-D NDRange: 32 rows x 8 columns, halved (columns first) until
 * it fits the kernel's and the device's limits. */
static int pick_local(gpdm_cl_ctx *ctx, cl_kernel k, size_t local[2], gpdm_err *err)
{
    int status = GPDM_OK;
    size_t kwg = 0, items[3] = {1, 1, 1};
    GPDM_CL_TRY(clGetKernelWorkGroupInfo(k, ctx->info.id, CL_KERNEL_WORK_GROUP_SIZE, sizeof kwg,
                                         &kwg, NULL));
    GPDM_CL_TRY(clGetDeviceInfo(ctx->info.id, CL_DEVICE_MAX_WORK_ITEM_SIZES, sizeof items, items,
                                NULL));
    if (kwg > ctx->info.max_wg_size) kwg = ctx->info.max_wg_size;
    local[0] = 32;
    local[1] = 8;
    while (local[1] > 1 && (local[0] * local[1] > kwg || local[1] > items[1])) local[1] /= 2;
    while (local[0] > 1 && (local[0] * local[1] > kwg || local[0] > items[0])) local[0] /= 2;
fail:
    return status;
}

static size_t round_up(size_t v, size_t m) { return (v + m - 1) / m * m; }

/* Z == NULL: K(X, X) with noise 1/b3; else the cross-kernel with m rows of Z. */
static int run(gpdm_cl_ctx *ctx, const char *what, const double *X, int n, const double *Z,
               int m, int q, const double b[3], double *K, int ldk, gpdm_err *err)
{
    int status = gpdm_kern_rbf_check_args(what, X, n, Z ? Z : X, m, q, b, K, ldk, err);
    if (status != GPDM_OK) return status;
    if (!ctx || !ctx->context)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: OpenCL context not initialised", what);
    if (n == 0 || m == 0) return GPDM_OK;

    cl_kernel k = NULL;
    cl_mem bx = NULL, bz = NULL, bk = NULL;
    size_t local[2], global[2];
    const size_t sx = (size_t)n * q * sizeof(double), sz = (size_t)m * q * sizeof(double);
    const size_t sk = (size_t)n * m * sizeof(double);
    status = gpdm_cl_kernel_get(ctx, "kern_rbf.cl", NULL, "gpdm_kern_rbf", &k, err);
    if (status != GPDM_OK) goto fail;
    status = pick_local(ctx, k, local, err);
    if (status != GPDM_OK) goto fail;
    status = gpdm_cl_ctx_scratch(ctx, 0, sx, &bx, err);
    if (status == GPDM_OK && Z) status = gpdm_cl_ctx_scratch(ctx, 1, sz, &bz, err);
    if (status == GPDM_OK) status = gpdm_cl_ctx_scratch(ctx, 2, sk, &bk, err);
    if (status != GPDM_OK) goto fail;
    if (!Z) bz = bx;

    GPDM_CL_TRY(clEnqueueWriteBuffer(ctx->queue, bx, CL_FALSE, 0, sx, X, 0, NULL, NULL));
    if (Z) GPDM_CL_TRY(clEnqueueWriteBuffer(ctx->queue, bz, CL_FALSE, 0, sz, Z, 0, NULL, NULL));

    const cl_int cn = n, cm = m, cq = q, cldx = n, cldz = m, cldk = n; /* K dense on device */
    const cl_double b1 = b[0], b2 = b[1], noise = Z ? 0.0 : 1.0 / b[2];
    GPDM_CL_TRY(clSetKernelArg(k, 0, sizeof cn, &cn));
    GPDM_CL_TRY(clSetKernelArg(k, 1, sizeof cm, &cm));
    GPDM_CL_TRY(clSetKernelArg(k, 2, sizeof cq, &cq));
    GPDM_CL_TRY(clSetKernelArg(k, 3, sizeof bx, &bx));
    GPDM_CL_TRY(clSetKernelArg(k, 4, sizeof cldx, &cldx));
    GPDM_CL_TRY(clSetKernelArg(k, 5, sizeof bz, &bz));
    GPDM_CL_TRY(clSetKernelArg(k, 6, sizeof cldz, &cldz));
    GPDM_CL_TRY(clSetKernelArg(k, 7, sizeof b1, &b1));
    GPDM_CL_TRY(clSetKernelArg(k, 8, sizeof b2, &b2));
    GPDM_CL_TRY(clSetKernelArg(k, 9, sizeof noise, &noise));
    GPDM_CL_TRY(clSetKernelArg(k, 10, sizeof bk, &bk));
    GPDM_CL_TRY(clSetKernelArg(k, 11, sizeof cldk, &cldk));
    global[0] = round_up((size_t)n, local[0]);
    global[1] = round_up((size_t)m, local[1]);
    GPDM_CL_TRY(clEnqueueNDRangeKernel(ctx->queue, k, 2, NULL, global, local, 0, NULL, NULL));
    if (ldk == n) {
        GPDM_CL_TRY(clEnqueueReadBuffer(ctx->queue, bk, CL_TRUE, 0, sk, K, 0, NULL, NULL));
    } else {
        const size_t origin[3] = {0, 0, 0};
        const size_t region[3] = {(size_t)n * sizeof(double), (size_t)m, 1};
        GPDM_CL_TRY(clEnqueueReadBufferRect(ctx->queue, bk, CL_TRUE, origin, origin, region,
                                            (size_t)n * sizeof(double), 0,
                                            (size_t)ldk * sizeof(double), 0, K, 0, NULL, NULL));
    }
    return GPDM_OK;
fail:
    /* the queue may still hold our writes; let them finish before the caller frees X/Z */
    if (ctx->queue) clFinish(ctx->queue);
    return status;
}

int gpdm_cl_kern_rbf_compute(gpdm_cl_ctx *ctx, const double *X, int n, int q, const double b[3],
                             double *K, int ldk, gpdm_err *err)
{
    return run(ctx, "gpdm_cl_kern_rbf_compute", X, n, NULL, n, q, b, K, ldk, err);
}

int gpdm_cl_kern_rbf_cross(gpdm_cl_ctx *ctx, const double *X, int n, const double *Z, int m,
                           int q, const double b[3], double *K, int ldk, gpdm_err *err)
{
    if (!Z && n > 0 && m > 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_cl_kern_rbf_cross: NULL matrix");
    return run(ctx, "gpdm_cl_kern_rbf_cross", X, n, Z, m, q, b, K, ldk, err);
}
