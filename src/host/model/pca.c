/* pca: PCA initialisation of latent X (see pca.h for the definition and conventions). */
#include "model/pca.h"

#include <float.h>
#include <lapacke.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static uint64_t splitmix64(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

/* Centred copy of Y into A (N x D, ld N). */
static void centre_copy(const double *Y, int N, int D, int ldy, double *A)
{
    for (int j = 0; j < D; j++) {
        const double *y = Y + (size_t)j * ldy;
        double *a = A + (size_t)j * N;
        double m = 0;
        for (int i = 0; i < N; i++) m += y[i];
        m /= N;
        double c = 0; /* second pass corrects the rounding of the mean */
        for (int i = 0; i < N; i++) c += y[i] - m;
        m += c / N;
        for (int i = 0; i < N; i++) a[i] = y[i] - m;
    }
}

/* Centre column x (length N) and scale it to sample standard deviation sd. Returns its
 * norm after centring (before scaling). */
static double centre_scale(double *x, int N, double sd)
{
    double m = 0;
    for (int i = 0; i < N; i++) m += x[i];
    m /= N;
    double ss = 0;
    for (int i = 0; i < N; i++) {
        x[i] -= m;
        ss += x[i] * x[i];
    }
    double nrm = sqrt(ss);
    if (nrm > 0) {
        double f = sd * sqrt((double)(N - 1)) / nrm;
        for (int i = 0; i < N; i++) x[i] *= f;
    }
    return nrm;
}

int gpdm_pca_init(const double *Y, int N, int D, int ldy, int q, double *X, double *var,
                  gpdm_err *err)
{
    if (!Y || !X)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pca: NULL Y or X");
    if (N < 2)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "pca: needs at least 2 frames (got %d): one frame has no variance", N);
    if (D < 1 || q < 1 || ldy < N)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pca: bad shape N=%d D=%d ldy=%d q=%d", N,
                            D, ldy, q);
    for (int j = 0; j < D; j++)
        for (int i = 0; i < N; i++)
            if (!isfinite(Y[i + (size_t)j * ldy]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                    "pca: non-finite value at frame %d, channel %d", i, j);

    int k = N < D ? N : D;
    int rc = GPDM_OK;
    double *A = malloc((size_t)N * D * sizeof *A);
    double *U = malloc((size_t)N * k * sizeof *U);
    double *VT = malloc((size_t)k * D * sizeof *VT);
    double *S = malloc((size_t)k * sizeof *S);
    double *superb = malloc((size_t)k * sizeof *superb);
    if (!A || !U || !VT || !S || !superb) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "pca: out of memory (N=%d D=%d)", N, D);
        goto fail;
    }

    centre_copy(Y, N, D, ldy, A);
    lapack_int info = LAPACKE_dgesdd(LAPACK_COL_MAJOR, 'S', N, D, A, N, S, U, N, VT, k);
    if (info > 0) { /* divide and conquer did not converge: QR-iteration SVD instead */
        centre_copy(Y, N, D, ldy, A);
        info = LAPACKE_dgesvd(LAPACK_COL_MAJOR, 'S', 'S', N, D, A, N, S, U, N, VT, k, superb);
    }
    if (info != 0) {
        rc = gpdm_err_set(err, GPDM_ERR_NUMERIC, "pca: SVD failed (LAPACK info %d)", (int)info);
        goto fail;
    }
    if (!(S[0] > 0) || !isfinite(S[0])) {
        rc = gpdm_err_set(err, GPDM_ERR_NUMERIC,
                          "pca: the data has zero variance (all %d frames identical)", N);
        goto fail;
    }

    double tol = (double)(N > D ? N : D) * DBL_EPSILON * S[0];
    double sq = sqrt((double)(N - 1));
    for (int c = 0; c < q; c++) {
        double *x = X + (size_t)c * N;
        double s = c < k ? S[c] : 0.0;
        if (var) var[c] = s * s / (N - 1);
        if (s > tol) {
            /* sign: largest-|.| loading positive (first one on a tie) */
            int jmax = 0;
            double vmax = -1;
            for (int j = 0; j < D; j++) {
                double v = fabs(VT[c + (size_t)j * k]);
                if (v > vmax) {
                    vmax = v;
                    jmax = j;
                }
            }
            double sg = VT[c + (size_t)jmax * k] < 0 ? -1.0 : 1.0;
            for (int i = 0; i < N; i++) x[i] = sg * sq * U[i + (size_t)c * N];
            centre_scale(x, N, 1.0);
        } else {
            /* rank-deficient component: small deterministic random column (see pca.h) */
            uint64_t st = GPDM_PCA_FILL_SEED + (uint64_t)c;
            for (int i = 0; i < N; i++)
                x[i] = (double)(splitmix64(&st) >> 11) * 0x1.0p-53 - 0.5;
            double n0 = centre_scale(x, N, 1.0);
            if (c < N - 1 && n0 > 0) {
                /* two rounds of Gram-Schmidt against the earlier (centred) columns */
                for (int round = 0; round < 2; round++)
                    for (int p = 0; p < c; p++) {
                        const double *xp = X + (size_t)p * N;
                        double num = 0, den = 0;
                        for (int i = 0; i < N; i++) {
                            num += xp[i] * x[i];
                            den += xp[i] * xp[i];
                        }
                        if (den > 0)
                            for (int i = 0; i < N; i++) x[i] -= num / den * xp[i];
                    }
            }
            centre_scale(x, N, GPDM_PCA_FILL_STD);
        }
    }

fail:
    free(A);
    free(U);
    free(VT);
    free(S);
    free(superb);
    return rc;
}
