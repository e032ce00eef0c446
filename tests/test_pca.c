/* test_pca: PCA initialisation on synthetic data with a known 3-D structure plus noise:
 * subspace recovery (principal angles), unit variance, zero mean, uncorrelated columns,
 * variance order, the sign convention, bit-for-bit reproducibility (also across ldy and a
 * mean offset), variances against the eigenvalues of the sample covariance (computed
 * independently with dsyev), rank-deficient fill, and clean errors. */
#include "model/pca.h"
#include "core/gpdm_status.h"
#include "test_util.h"

#include <float.h>
#include <lapacke.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define PI 3.14159265358979323846

static double gauss(uint64_t *st)
{
    double u1 = 0.5 * (test_urand(st) + 1.0), u2 = 0.5 * (test_urand(st) + 1.0);
    if (u1 < 1e-300) u1 = 1e-300;
    return sqrt(-2 * log(u1)) * cos(2 * PI * u2);
}

/* Orthonormalise the k columns of A (m x k, ld m) in place, modified Gram-Schmidt x2. */
static void orthonormalise(double *A, int m, int k)
{
    for (int round = 0; round < 2; round++)
        for (int j = 0; j < k; j++) {
            double *a = A + (size_t)j * m;
            for (int p = 0; p < j; p++) {
                const double *b = A + (size_t)p * m;
                double s = 0;
                for (int i = 0; i < m; i++) s += a[i] * b[i];
                for (int i = 0; i < m; i++) a[i] -= s * b[i];
            }
            double nn = 0;
            for (int i = 0; i < m; i++) nn += a[i] * a[i];
            nn = sqrt(nn);
            for (int i = 0; i < m; i++) a[i] /= nn;
        }
}

/* Largest principal angle (degrees) between span(A) and span(B), both m x k. */
static double max_principal_angle(const double *A, const double *B, int m, int k)
{
    double *QA = malloc((size_t)m * k * sizeof *QA), *QB = malloc((size_t)m * k * sizeof *QB);
    double M[9], s[3], sup[3];
    memcpy(QA, A, (size_t)m * k * sizeof *QA);
    memcpy(QB, B, (size_t)m * k * sizeof *QB);
    orthonormalise(QA, m, k);
    orthonormalise(QB, m, k);
    for (int a = 0; a < k; a++)
        for (int b = 0; b < k; b++) {
            double t = 0;
            for (int i = 0; i < m; i++) t += QA[i + (size_t)a * m] * QB[i + (size_t)b * m];
            M[a + b * k] = t;
        }
    LAPACKE_dgesvd(LAPACK_COL_MAJOR, 'N', 'N', k, k, M, k, s, NULL, 1, NULL, 1, sup);
    free(QA);
    free(QB);
    double c = fmin(1.0, s[k - 1]);
    return acos(c) * 180 / PI;
}

/* Synthetic pose data: Y = Z B^T + offsets + noise, Z = N x 3 with std (5, 3, 1.5),
 * B = D x 3 orthonormal, noise std 0.05. Y is N x D with leading dimension ldy. Z is
 * and B (D x 3) are returned for the subspace comparisons. */
static void make_data(int N, int D, int ldy, double *Y, double *Z, double *B, uint64_t seed)
{
    uint64_t st = seed;
    for (int i = 0; i < D * 3; i++) B[i] = test_urand(&st);
    orthonormalise(B, D, 3);
    const double sd[3] = {5, 3, 1.5};
    for (int c = 0; c < 3; c++)
        for (int i = 0; i < N; i++) Z[i + (size_t)c * N] = sd[c] * gauss(&st);
    for (int j = 0; j < D; j++) {
        double off = 10 * test_urand(&st);
        for (int i = 0; i < N; i++) {
            double v = off + 0.05 * gauss(&st);
            for (int c = 0; c < 3; c++) v += Z[i + (size_t)c * N] * B[j + (size_t)c * D];
            Y[i + (size_t)j * ldy] = v;
        }
        for (int i = N; i < ldy; i++) Y[i + (size_t)j * ldy] = NAN; /* padding must not be read */
    }
}

static void col_stats(const double *x, int N, double *mean, double *var)
{
    double m = 0, v = 0;
    for (int i = 0; i < N; i++) m += x[i];
    m /= N;
    for (int i = 0; i < N; i++) v += (x[i] - m) * (x[i] - m);
    *mean = m;
    *var = v / (N - 1);
}

/* Eigenvalues of the sample covariance of Y, descending (independent path: dsyev). */
static void cov_eigs(const double *Y, int N, int D, int ldy, double *ev)
{
    double *C = calloc((size_t)D * D, sizeof *C), *mu = calloc((size_t)D, sizeof *mu);
    for (int j = 0; j < D; j++) {
        for (int i = 0; i < N; i++) mu[j] += Y[i + (size_t)j * ldy];
        mu[j] /= N;
    }
    for (int a = 0; a < D; a++)
        for (int b = 0; b <= a; b++) {
            double s = 0;
            for (int i = 0; i < N; i++)
                s += (Y[i + (size_t)a * ldy] - mu[a]) * (Y[i + (size_t)b * ldy] - mu[b]);
            C[a + (size_t)b * D] = C[b + (size_t)a * D] = s / (N - 1);
        }
    double *w = malloc((size_t)D * sizeof *w);
    LAPACKE_dsyev(LAPACK_COL_MAJOR, 'N', 'L', D, C, D, w);
    for (int j = 0; j < D; j++) ev[j] = w[D - 1 - j];
    free(w);
    free(C);
    free(mu);
}

static void test_structure(void)
{
    const int N = 300, D = 17, ldy = 311, q = 3;
    double *Y = malloc((size_t)ldy * D * sizeof *Y), *Z = malloc((size_t)N * 3 * sizeof *Z);
    double *X = malloc((size_t)N * q * sizeof *X), var[3], B[17 * 3], L[17 * 3];
    make_data(N, D, ldy, Y, Z, B, 42);
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_pca_init(Y, N, D, ldy, q, X, var, &err);
    CHECK(rc == GPDM_OK, "pca: %s %s", gpdm_strerror(rc), err.msg);

    /* subspace: span(X) vs span(centred Z) */
    double *Zc = malloc((size_t)N * 3 * sizeof *Zc);
    for (int c = 0; c < 3; c++) {
        double m, v;
        col_stats(Z + (size_t)c * N, N, &m, &v);
        for (int i = 0; i < N; i++) Zc[i + (size_t)c * N] = Z[i + (size_t)c * N] - m;
    }
    /* In score space the noise sets a floor: each score column carries the noise projected
     * on its loading (std 0.05) next to a latent of std >= 1.5, so angle ~ atan(0.05/1.5)
     * = 1.9 deg. In loading space (R^D) the error averages over N frames and is far
     * smaller: L = Yc^T X spans the estimated principal directions, B the true ones. */
    double ang = max_principal_angle(X, Zc, N, 3);
    for (int c = 0; c < 3; c++)
        for (int j = 0; j < D; j++) {
            double m = 0, l = 0;
            for (int i = 0; i < N; i++) m += Y[i + (size_t)j * ldy];
            m /= N;
            for (int i = 0; i < N; i++) l += (Y[i + (size_t)j * ldy] - m) * X[i + (size_t)c * N];
            L[j + c * D] = l;
        }
    double angl = max_principal_angle(L, B, D, 3);
    printf("largest principal angle, scores vs true latents: %.4f deg (noise floor ~%.2f deg); "
           "loadings vs true directions: %.4f deg\n",
           ang, atan(0.05 / 1.5) * 180 / PI, angl);
    CHECK(ang < 2 * atan(0.05 / 1.5) * 180 / PI, "score subspace angle %.3f deg", ang);
    /* eigenvector perturbation ~ noise sqrt(D) / (latent std sqrt(N)) = 0.45 deg; allow 3x */
    double lbound = 3 * 0.05 * sqrt((double)D) / (1.5 * sqrt((double)N)) * 180 / PI;
    CHECK(angl < lbound, "loading subspace angle %.3f deg > %.3f", angl, lbound);

    /* unit variance, zero mean, uncorrelated */
    for (int c = 0; c < q; c++) {
        double m, v;
        col_stats(X + (size_t)c * N, N, &m, &v);
        CHECK(fabs(m) < 1e-13, "column %d mean %.3g", c, m);
        CHECK_CLOSE(v, 1.0, 1e-12, 0, "column variance");
        for (int c2 = 0; c2 < c; c2++) {
            double s = 0;
            for (int i = 0; i < N; i++) s += X[i + (size_t)c * N] * X[i + (size_t)c2 * N];
            CHECK(fabs(s / (N - 1)) < 1e-12, "columns %d,%d correlation %.3g", c, c2, s / (N - 1));
        }
    }
    /* order and values: var = eigenvalues of the sample covariance */
    double ev[17];
    cov_eigs(Y, N, D, ldy, ev);
    printf("var: %.6f %.6f %.6f (true latent var 25, 9, 2.25; noise 0.0025)\n", var[0], var[1],
           var[2]);
    CHECK(var[0] > var[1] && var[1] > var[2], "components not ordered by variance");
    for (int c = 0; c < q; c++) CHECK_CLOSE(var[c], ev[c], 1e-10, 1e-12 * ev[0], "var vs dsyev eig");

    /* all D components: the full spectrum matches too (noise eigenvalues ~0.0025) */
    {
        double *Xa = malloc((size_t)N * D * sizeof *Xa), va[17];
        rc = gpdm_pca_init(Y, N, D, ldy, D, Xa, va, NULL);
        CHECK(rc == GPDM_OK, "q = D");
        for (int c = 0; c < D; c++)
            CHECK_CLOSE(va[c], ev[c], 1e-9, 1e-12 * ev[0], "full spectrum var vs dsyev eig");
        for (int c = 1; c < D; c++) CHECK(va[c] <= va[c - 1], "full spectrum order at %d", c);
        CHECK(memcmp(Xa, X, (size_t)N * q * sizeof *X) == 0,
              "first q columns depend on q (q=3 vs q=D)");
        free(Xa);
    }

    /* sign convention: loadings are prop. to Yc^T X[:,c]; the largest |.| one is positive */
    for (int c = 0; c < q; c++) {
        double best = -1, bestv = 0;
        for (int j = 0; j < D; j++) {
            double m = 0, l = 0;
            for (int i = 0; i < N; i++) m += Y[i + (size_t)j * ldy];
            m /= N;
            for (int i = 0; i < N; i++) l += (Y[i + (size_t)j * ldy] - m) * X[i + (size_t)c * N];
            if (fabs(l) > best) {
                best = fabs(l);
                bestv = l;
            }
        }
        CHECK(bestv > 0, "component %d: largest loading %.3g is negative", c, bestv);
    }

    /* reproducible bit for bit: again; with another ldy; input with different offsets gives
     * the same X up to rounding (the means are removed inside) */
    double *X2 = malloc((size_t)N * q * sizeof *X2), var2[3];
    rc = gpdm_pca_init(Y, N, D, ldy, q, X2, var2, NULL);
    CHECK(rc == GPDM_OK && memcmp(X, X2, (size_t)N * q * sizeof *X) == 0 &&
              memcmp(var, var2, sizeof var) == 0,
          "second call differs");
    double *Yp = malloc((size_t)N * D * sizeof *Yp);
    for (int j = 0; j < D; j++) memcpy(Yp + (size_t)j * N, Y + (size_t)j * ldy, (size_t)N * sizeof *Yp);
    rc = gpdm_pca_init(Yp, N, D, N, q, X2, var2, NULL);
    CHECK(rc == GPDM_OK && memcmp(X, X2, (size_t)N * q * sizeof *X) == 0,
          "ldy = N gives different bits than ldy = %d", ldy);
    for (int j = 0; j < D; j++)
        for (int i = 0; i < N; i++) Yp[i + (size_t)j * N] += 100.0 * (j + 1);
    rc = gpdm_pca_init(Yp, N, D, N, q, X2, var2, NULL);
    double md = 0;
    for (int i = 0; i < N * q; i++) md = fmax(md, fabs(X[i] - X2[i]));
    CHECK(rc == GPDM_OK && md < 1e-9, "offset input: max diff %.3g", md);

    free(Yp);
    free(X2);
    free(Zc);
    free(X);
    free(Y);
    free(Z);
}

/* Y of exact rank 2 (plus offsets), D = 6, q = 4: columns 2 and 3 are the small fill. */
static void test_rank_deficient(void)
{
    const int N = 40, D = 6, q = 4;
    double Y[40 * 6], X[40 * 4], var[4], X2[40 * 4];
    uint64_t st = 7;
    double a[6], b[6];
    for (int j = 0; j < D; j++) {
        a[j] = test_urand(&st);
        b[j] = test_urand(&st);
    }
    for (int i = 0; i < N; i++) {
        double s = 3 * test_urand(&st), t = test_urand(&st);
        for (int j = 0; j < D; j++) Y[i + j * N] = 2.0 + s * a[j] + t * b[j];
    }
    int rc = gpdm_pca_init(Y, N, D, N, q, X, var, NULL);
    CHECK(rc == GPDM_OK, "rank 2: rc %d", rc);
    double thr = pow((N > D ? N : D) * DBL_EPSILON, 2) * var[0];
    printf("rank 2, q=4: var %.3g %.3g %.3g %.3g (fill threshold %.3g)\n", var[0], var[1],
           var[2], var[3], thr);
    CHECK(var[1] > thr && var[2] <= thr && var[3] <= thr, "fill marking by var");
    for (int c = 0; c < q; c++) {
        double m, v;
        col_stats(X + c * N, N, &m, &v);
        CHECK(fabs(m) < 1e-13, "rank 2: column %d mean %.3g", c, m);
        double want = c < 2 ? 1.0 : GPDM_PCA_FILL_STD * GPDM_PCA_FILL_STD;
        CHECK_CLOSE(v, want, 1e-12, 0, "rank 2: column variance");
        for (int c2 = 0; c2 < c; c2++) {
            double s = 0;
            for (int i = 0; i < N; i++) s += X[i + c * N] * X[i + c2 * N];
            CHECK(fabs(s) < 1e-12, "rank 2: columns %d,%d not orthogonal (%.3g)", c, c2, s);
        }
    }
    rc = gpdm_pca_init(Y, N, D, N, q, X2, NULL, NULL);
    CHECK(rc == GPDM_OK && memcmp(X, X2, sizeof X) == 0, "rank 2: not reproducible");

    /* q > D and q > N - 1: still defined, finite, var 0 beyond min(N, D) */
    double Ys[3 * 2] = {1, 2, 4, 0, 1, 1}, Xs[3 * 5], vs[5];
    rc = gpdm_pca_init(Ys, 3, 2, 3, 5, Xs, vs, NULL);
    CHECK(rc == GPDM_OK, "q=5 > D=2, N=3: rc %d", rc);
    int fin = 1;
    for (int i = 0; i < 15; i++) fin &= isfinite(Xs[i]) != 0;
    CHECK(fin && vs[2] == 0 && vs[3] == 0 && vs[4] == 0 && vs[1] > 0, "q > D: var %g %g %g",
          vs[2], vs[3], vs[4]);
    /* N = 2: one component, x = (+-1/sqrt 2, -+1/sqrt 2) */
    double Y2[2 * 3] = {0, 1, 5, 3, -1, -1}, X2b[2];
    rc = gpdm_pca_init(Y2, 2, 3, 2, 1, X2b, NULL, NULL);
    CHECK(rc == GPDM_OK && fabs(fabs(X2b[0]) - sqrt(0.5)) < 1e-15 && X2b[0] == -X2b[1],
          "N = 2: %g %g", X2b[0], X2b[1]);
}

static void test_errors(void)
{
    double Y[12] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12}, X[12];
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_pca_init(Y, 1, 3, 1, 2, X, NULL, &err);
    printf("N = 1: %s: %s\n", gpdm_strerror(rc), err.msg);
    CHECK(rc == GPDM_ERR_INVALID && strstr(err.msg, "2 frames"), "N = 1: rc %d", rc);
    CHECK(gpdm_pca_init(Y, 4, 3, 3, 2, X, NULL, NULL) == GPDM_ERR_INVALID, "ldy < N accepted");
    CHECK(gpdm_pca_init(Y, 4, 3, 4, 0, X, NULL, NULL) == GPDM_ERR_INVALID, "q = 0 accepted");
    CHECK(gpdm_pca_init(NULL, 4, 3, 4, 1, X, NULL, NULL) == GPDM_ERR_INVALID, "NULL Y accepted");
    Y[6] = NAN;
    gpdm_err_clear(&err);
    rc = gpdm_pca_init(Y, 4, 3, 4, 2, X, NULL, &err);
    printf("NaN: %s: %s\n", gpdm_strerror(rc), err.msg);
    CHECK(rc == GPDM_ERR_NUMERIC && strstr(err.msg, "frame 2, channel 1"), "NaN in Y: rc %d", rc);
    double C[8] = {3, 3, 3, 3, -1, -1, -1, -1};
    gpdm_err_clear(&err);
    rc = gpdm_pca_init(C, 4, 2, 4, 1, X, NULL, &err);
    printf("constant: %s: %s\n", gpdm_strerror(rc), err.msg);
    CHECK(rc == GPDM_ERR_NUMERIC, "constant Y: rc %d", rc);
}

int main(void)
{
    test_structure();
    test_rank_deficient();
    test_errors();
    return test_summary();
}
