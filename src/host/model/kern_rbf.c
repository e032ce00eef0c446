/* kern_rbf: scalar C reference of the RBF kernel matrix (spec section 2, K_Y). */
#include "model/kern_rbf.h"

#include <math.h>
#include <stddef.h>

int gpdm_kern_rbf_check_args(const char *what, const double *X, int n, const double *Z, int m,
                             int q, const double b[3], const double *K, int ldk, gpdm_err *err)
{
    if (n < 0 || m < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: negative size (n %d, m %d)", what, n, m);
    if (q < 1) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: latent dimension q = %d < 1", what, q);
    if (ldk < (n > 1 ? n : 1))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: ldk %d < n %d", what, ldk, n);
    if (!b) return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: no hyperparameters", what);
    for (int k = 0; k < 3; k++)
        if (!isfinite(b[k]) || !(b[k] > 0))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: hyperparameter b%d = %g must be finite and > 0", what, k + 1,
                                b[k]);
    if (n > 0 && m > 0 && (!X || !Z || !K))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: NULL matrix", what);
    return GPDM_OK;
}

/* Squared distance between point i of A (ld lda) and point j of B (ld ldb). The same
 * order of operations as kern_rbf.cl. */
static double sqdist(const double *A, int lda, int i, const double *B, int ldb, int j, int q)
{
    double r2 = 0.0;
    for (int d = 0; d < q; d++) {
        double t = A[i + (size_t)d * lda] - B[j + (size_t)d * ldb];
        r2 += t * t;
    }
    return r2;
}

int gpdm_kern_rbf_compute(const double *X, int n, int q, const double b[3], double *K, int ldk,
                          gpdm_err *err)
{
    int st = gpdm_kern_rbf_check_args("gpdm_kern_rbf_compute", X, n, X, n, q, b, K, ldk, err);
    if (st != GPDM_OK) return st;
    const double b1 = b[0], b2 = b[1], noise = 1.0 / b[2];
    for (int j = 0; j < n; j++) {
        for (int i = j; i < n; i++) {
            double v = b1 * exp(-0.5 * b2 * sqdist(X, n, i, X, n, j, q));
            if (i == j) v += noise;
            K[i + (size_t)j * ldk] = v;
            K[j + (size_t)i * ldk] = v;
        }
    }
    return GPDM_OK;
}

int gpdm_kern_rbf_cross(const double *X, int n, const double *Z, int m, int q, const double b[3],
                        double *K, int ldk, gpdm_err *err)
{
    int st = gpdm_kern_rbf_check_args("gpdm_kern_rbf_cross", X, n, Z, m, q, b, K, ldk, err);
    if (st != GPDM_OK) return st;
    const double b1 = b[0], b2 = b[1];
    for (int j = 0; j < m; j++)
        for (int i = 0; i < n; i++)
            K[i + (size_t)j * ldk] = b1 * exp(-0.5 * b2 * sqdist(X, n, i, Z, m, j, q));
    return GPDM_OK;
}
