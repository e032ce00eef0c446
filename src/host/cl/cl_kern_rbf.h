/* cl_kern_rbf: the RBF kernel matrix K_Y (spec section 2) on an OpenCL device
 * (src/cl/kern_rbf.cl). Same definition, layout and argument rules as the scalar
 * reference in kern_rbf.h, which it is tested against (tests/test_kern_rbf_cl.c):
 *
 *   K[i + j*ldk] = b1 * exp(-b2/2 * |x_i - x_j|^2) + (i == j) / b3
 *
 * X is n x q column-major dense (coordinate d of point i at X[i + d*n]); K is column-major
 * with leading dimension ldk >= n, allocated by the caller; only rows 0..n-1 of each of the
 * n (or m) columns are written. fp64 on the device (REAL = double); a device without
 * cl_khr_fp64 is refused (GPDM_ERR_UNSUPPORTED).
 *
 * Cost per call: the kernel was built once (cached in ctx); device buffers are the ctx's
 * scratch slots 0..2 (grown on demand, kept); the call uploads X (and Z), runs one 2-D
 * NDRange and reads K back; it returns when K is on the host. Not thread-safe per ctx. */
#ifndef GPDM_CL_KERN_RBF_H
#define GPDM_CL_KERN_RBF_H

#include "core/gpdm_status.h"

typedef struct gpdm_cl_ctx gpdm_cl_ctx; /* cl_util.h */

/* K_Y (n x n) with the noise term, exactly symmetric. */
int gpdm_cl_kern_rbf_compute(gpdm_cl_ctx *ctx, const double *X, int n, int q, const double b[3],
                             double *K, int ldk, gpdm_err *err);

/* Cross-kernel (n x m) between X (n x q) and Z (m x q), no noise term. */
int gpdm_cl_kern_rbf_cross(gpdm_cl_ctx *ctx, const double *X, int n, const double *Z, int m,
                           int q, const double b[3], double *K, int ldk, gpdm_err *err);

#endif
