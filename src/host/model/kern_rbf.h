/* kern_rbf: the RBF kernel of the pose mapping (spec section 2, K_Y), scalar C reference.
 *
 *   k_Y(x, x') = b1 * exp(-b2/2 * |x - x'|^2) + delta(x, x') / b3
 *
 * This is the ground truth the OpenCL version (cl_kern_rbf.h) is tested against.
 *
 * Layout (column-major throughout, as LAPACKE_dpotrf(LAPACK_COL_MAJOR, ...) expects):
 *   X  n x q, dense (leading dimension n): coordinate d of point i is X[i + d*n].
 *   Z  m x q, dense (leading dimension m), likewise.
 *   K  column-major with leading dimension ldk >= n: K(i, j) is K[i + j*ldk]. Only rows
 *      0..n-1 of each column are written; rows n..ldk-1 and anything after the last
 *      column are left untouched. The caller allocates K (at least ldk*(cols-1) + n
 *      doubles) and frees it.
 * The noise term delta/b3 is added where the row and column index are equal (i == j),
 * i.e. for the training set against itself, not where two different points coincide.
 *
 * Hyperparameters b = {b1, b2, b3} must be finite and > 0 (GPDM_ERR_INVALID otherwise);
 * they are used as given (no clamping here). */
#ifndef GPDM_KERN_RBF_H
#define GPDM_KERN_RBF_H

#include "core/gpdm_status.h"

/* K_Y (n x n) = [k_Y(x_i, x_j)], noise on the diagonal. Exactly symmetric. n >= 0
 * (n = 0 does nothing), q >= 1, ldk >= max(1, n). */
int gpdm_kern_rbf_compute(const double *X, int n, int q, const double b[3], double *K, int ldk,
                          gpdm_err *err);

/* Cross-kernel (n x m) between two different input sets: K[i + j*ldk] =
 * b1 * exp(-b2/2 * |x_i - z_j|^2), no noise term (b[2] is checked but not used). n, m >= 0,
 * q >= 1, ldk >= max(1, n). */
int gpdm_kern_rbf_cross(const double *X, int n, const double *Z, int m, int q, const double b[3],
                        double *K, int ldk, gpdm_err *err);

/* Shared argument check of both functions (and their OpenCL versions): GPDM_OK or
 * GPDM_ERR_INVALID with a message naming what is wrong. what names the caller. */
int gpdm_kern_rbf_check_args(const char *what, const double *X, int n, const double *Z, int m,
                             int q, const double b[3], const double *K, int ldk, gpdm_err *err);

#endif
