/* test_linalg: Cholesky / solve / inverse / logdet on seeded random SPD matrices,
 * N = 1..200, tolerance c * N * eps (scaled by the size of the quantities); jitter
 * escalation on a singular matrix; refusal of NaN and indefinite matrices. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_linalg.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

/* A = M M^T / n + I (eigenvalues in [1, ~5]): SPD and well conditioned. ld = lda. */
static void make_spd(int n, double *a, int lda, uint64_t *rng)
{
    double *m = malloc((size_t)n * n * sizeof *m);
    for (size_t i = 0; i < (size_t)n * n; i++) m[i] = test_urand(rng);
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) {
            double s = 0.0;
            for (int k = 0; k < n; k++) s += m[IDX(i, k, n)] * m[IDX(j, k, n)];
            a[IDX(i, j, lda)] = s / n + (i == j ? 1.0 : 0.0);
        }
    free(m);
}

/* ln|A| by Gaussian elimination with partial pivoting (independent of LAPACK). */
static double naive_logdet(int n, const double *a, int lda)
{
    double *m = malloc((size_t)n * n * sizeof *m);
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) m[IDX(i, j, n)] = a[IDX(i, j, lda)];
    double ld = 0.0;
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(m[IDX(i, k, n)]) > fabs(m[IDX(p, k, n)])) p = i;
        if (p != k)
            for (int j = 0; j < n; j++) {
                double t = m[IDX(k, j, n)];
                m[IDX(k, j, n)] = m[IDX(p, j, n)];
                m[IDX(p, j, n)] = t;
            }
        double piv = m[IDX(k, k, n)];
        ld += log(fabs(piv));
        for (int i = k + 1; i < n; i++) {
            double f = m[IDX(i, k, n)] / piv;
            for (int j = k; j < n; j++) m[IDX(i, j, n)] -= f * m[IDX(k, j, n)];
        }
    }
    free(m);
    return ld;
}

static void test_random_spd(void)
{
    static const int extra[] = {31, 50, 64, 93, 128, 144, 200};
    int sizes[40], ns = 0;
    for (int n = 1; n <= 20; n++) sizes[ns++] = n;
    for (size_t i = 0; i < sizeof extra / sizeof *extra; i++) sizes[ns++] = extra[i];
    uint64_t rng = 42;
    double worst[4] = {0, 0, 0, 0}; /* factor, solve, inverse, logdet: err / (N eps) */
    for (int si = 0; si < ns; si++) {
        int n = sizes[si], lda = n + 3; /* ld > n on purpose */
        size_t sz = (size_t)lda * n;
        double *a = malloc(sz * sizeof *a), *a0 = malloc(sz * sizeof *a);
        double *inv = malloc(sz * sizeof *a), *b = malloc((size_t)lda * 3 * sizeof *b);
        double *x = malloc((size_t)lda * 3 * sizeof *b), *scr = malloc((size_t)n * sizeof *scr);
        memset(a, 0, sz * sizeof *a);
        make_spd(n, a, lda, &rng);
        memcpy(a0, a, sz * sizeof *a);
        double amax = 0.0;
        for (size_t i = 0; i < sz; i++) amax = fmax(amax, fabs(a0[i]));
        double jit = -1.0;
        gpdm_err err = {0};
        int st = gpdm_linalg_chol(n, a, lda, GPDM_LINALG_JITTER_MAX_REL, scr, &jit, &err);
        CHECK(st == 0 && jit == 0.0, "chol n=%d: status %d jitter %g %s", n, st, jit, err.msg);
        double tol = 8.0 * n * DBL_EPSILON;
        /* L L^T == A (lower triangle), upper triangle untouched */
        double e = 0.0;
        int upper_ok = 1;
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                if (i < j) {
                    if (a[IDX(i, j, lda)] != a0[IDX(i, j, lda)]) upper_ok = 0;
                    continue;
                }
                double s = 0.0;
                for (int k = 0; k <= j; k++) s += a[IDX(i, k, lda)] * a[IDX(j, k, lda)];
                e = fmax(e, fabs(s - a0[IDX(i, j, lda)]) / amax);
            }
        worst[0] = fmax(worst[0], e / (n * DBL_EPSILON));
        CHECK(e <= tol, "chol n=%d: |LL^T - A| / max|A| = %.3g > %.3g", n, e, tol);
        CHECK(upper_ok, "chol n=%d: strict upper triangle was modified", n);
        /* solve with 3 right-hand sides: backward error |A x - b| / (|A| |x| + |b|) */
        for (int k = 0; k < 3; k++)
            for (int i = 0; i < n; i++) b[IDX(i, k, lda)] = x[IDX(i, k, lda)] = test_urand(&rng);
        st = gpdm_linalg_chol_solve(n, 3, a, lda, x, lda, &err);
        CHECK(st == 0, "solve n=%d: status %d", n, st);
        e = 0.0;
        for (int k = 0; k < 3; k++) {
            double xm = 0.0;
            for (int i = 0; i < n; i++) xm = fmax(xm, fabs(x[IDX(i, k, lda)]));
            for (int i = 0; i < n; i++) {
                double s = 0.0;
                for (int j = 0; j < n; j++) s += a0[IDX(i, j, lda)] * x[IDX(j, k, lda)];
                e = fmax(e, fabs(s - b[IDX(i, k, lda)]) / (n * amax * xm + 1.0));
            }
        }
        worst[1] = fmax(worst[1], e / (n * DBL_EPSILON));
        CHECK(e <= tol, "solve n=%d: backward error %.3g > %.3g", n, e, tol);
        /* inverse: both triangles, exactly symmetric, A * inv == I */
        memset(inv, 0, sz * sizeof *inv);
        st = gpdm_linalg_chol_inverse(n, a, lda, inv, lda, &err);
        CHECK(st == 0, "inverse n=%d: status %d", n, st);
        e = 0.0;
        int sym = 1;
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                if (inv[IDX(i, j, lda)] != inv[IDX(j, i, lda)]) sym = 0;
                double s = 0.0;
                for (int k = 0; k < n; k++) s += a0[IDX(i, k, lda)] * inv[IDX(k, j, lda)];
                e = fmax(e, fabs(s - (i == j ? 1.0 : 0.0)));
            }
        /* cond(A) <= ~5 and |A| ~ <= 5: allow a factor 8 more */
        worst[2] = fmax(worst[2], e / (n * DBL_EPSILON));
        CHECK(e <= 8.0 * tol, "inverse n=%d: |A inv - I| = %.3g > %.3g", n, e, 8.0 * tol);
        CHECK(sym, "inverse n=%d: not exactly symmetric", n);
        /* logdet against Gaussian elimination */
        double l1 = gpdm_linalg_chol_logdet(n, a, lda), l2 = naive_logdet(n, a0, lda);
        e = fabs(l1 - l2) / fmax(1.0, fabs(l2));
        worst[3] = fmax(worst[3], e / (n * DBL_EPSILON));
        CHECK(e <= tol, "logdet n=%d: %.17g vs %.17g", n, l1, l2);
        free(a); free(a0); free(inv); free(b); free(x); free(scr);
    }
    printf("random SPD N=1..200: worst error / (N eps): factor %.3g, solve %.3g, inverse "
           "%.3g, logdet %.3g (limits 8, 8, 64, 8)\n",
           worst[0], worst[1], worst[2], worst[3]);
}

static void test_jitter_and_refusals(void)
{
    gpdm_err err = {0};
    /* rank-1 (exactly singular) 6x6 matrix v v^T: needs jitter */
    enum { n = 6 };
    double a[n * n], a0[n * n], scr[n], v[n];
    /* small integers: v v^T is exact, so the Schur complements are exactly 0 */
    static const double vi[n] = {1, 2, 3, 1, 2, 1};
    for (int i = 0; i < n; i++) v[i] = vi[i];
    for (int j = 0; j < n; j++)
        for (int i = 0; i < n; i++) a[IDX(i, j, n)] = a0[IDX(i, j, n)] = v[i] * v[j];
    double jit = -1.0;
    int st = gpdm_linalg_chol(n, a, n, 0.0, NULL, &jit, &err);
    CHECK(st == GPDM_ERR_NUMERIC, "singular without jitter: status %d", st);
    memcpy(a, a0, sizeof a);
    gpdm_err_clear(&err);
    st = gpdm_linalg_chol(n, a, n, GPDM_LINALG_JITTER_MAX_REL, scr, &jit, &err);
    double mdiag = 0.0;
    for (int i = 0; i < n; i++) mdiag += a0[IDX(i, i, n)] / n;
    CHECK(st == 0, "singular with jitter: status %d %s", st, err.msg);
    CHECK(jit > 0.0 && jit <= GPDM_LINALG_JITTER_MAX_REL * mdiag * 1.000001,
          "singular: jitter reported %g (mean diag %g)", jit, mdiag);
    printf("rank-1 6x6 (mean diag %.3g): jitter used %.3g (%.0e relative)\n", mdiag, jit,
           jit / mdiag);
    /* the factor is that of a0 + jit I */
    double e = 0.0;
    for (int j = 0; j < n; j++)
        for (int i = j; i < n; i++) {
            double s = 0.0;
            for (int k = 0; k <= j; k++) s += a[IDX(i, k, n)] * a[IDX(j, k, n)];
            e = fmax(e, fabs(s - a0[IDX(i, j, n)] - (i == j ? jit : 0.0)));
        }
    CHECK(e <= 64 * n * DBL_EPSILON * mdiag, "jittered factor: |LL^T - (A+jI)| = %.3g", e);
    /* the jitter must be the smallest step that works: the step before fails */
    if (jit > GPDM_LINALG_JITTER_MIN_REL * mdiag * 1.5) {
        memcpy(a, a0, sizeof a);
        for (int i = 0; i < n; i++) a[IDX(i, i, n)] += jit / 10.0;
        CHECK(gpdm_linalg_chol(n, a, n, 0.0, NULL, NULL, NULL) == GPDM_ERR_NUMERIC,
              "jitter %g / 10 already works: escalation skipped a step", jit);
    }

    /* NaN anywhere in the lower triangle is refused, with no attempt */
    memcpy(a, a0, sizeof a);
    a[IDX(3, 1, n)] = NAN;
    gpdm_err_clear(&err);
    st = gpdm_linalg_chol(n, a, n, GPDM_LINALG_JITTER_MAX_REL, scr, &jit, &err);
    CHECK(st == GPDM_ERR_NUMERIC && err.msg[0], "NaN matrix: status %d", st);
    CHECK(isnan(a[IDX(3, 1, n)]) && a[IDX(0, 0, n)] == a0[0], "NaN matrix: modified");
    a[IDX(3, 1, n)] = a0[IDX(3, 1, n)];
    a[IDX(2, 2, n)] = INFINITY;
    CHECK(gpdm_linalg_chol(n, a, n, GPDM_LINALG_JITTER_MAX_REL, scr, &jit, NULL) ==
              GPDM_ERR_NUMERIC, "Inf matrix accepted");

    /* indefinite: diag(2, -1) fails after the whole escalation; the matrix is restored */
    double b[4] = {2.0, 0.5, 0.5, -1.0}, scr2[2];
    gpdm_err_clear(&err);
    st = gpdm_linalg_chol(2, b, 2, GPDM_LINALG_JITTER_MAX_REL, scr2, &jit, &err);
    CHECK(st == GPDM_ERR_NUMERIC, "indefinite: status %d", st);
    CHECK(b[0] == 2.0 && b[1] == 0.5 && b[3] == -1.0, "indefinite: matrix not restored");
    printf("indefinite 2x2: %s\n", err.msg);
    /* non-positive diagonal mean */
    double c[1] = {-1.0};
    CHECK(gpdm_linalg_chol(1, c, 1, GPDM_LINALG_JITTER_MAX_REL, scr2, &jit, NULL) ==
              GPDM_ERR_NUMERIC, "negative 1x1 accepted");
    /* bad arguments */
    CHECK(gpdm_linalg_chol(3, a, 2, 0.0, NULL, NULL, NULL) == GPDM_ERR_INVALID, "lda < n");
    CHECK(gpdm_linalg_chol(3, a, 3, 1e-4, NULL, NULL, NULL) == GPDM_ERR_INVALID,
          "jitter without scratch");
    CHECK(gpdm_linalg_chol(0, NULL, 1, 0.0, NULL, &jit, NULL) == 0 && jit == 0.0, "n = 0");
    /* in-place inverse */
    double d[4] = {4.0, 2.0, 2.0, 3.0}, d0[4] = {4.0, 2.0, 2.0, 3.0};
    CHECK(gpdm_linalg_chol(2, d, 2, 0.0, NULL, NULL, NULL) == 0, "2x2 chol");
    CHECK(gpdm_linalg_chol_inverse(2, d, 2, d, 2, NULL) == 0, "in-place inverse");
    double det = d0[0] * d0[3] - d0[1] * d0[2];
    CHECK_CLOSE(d[0], d0[3] / det, 1e-15, 0, "inv00");
    CHECK_CLOSE(d[1], -d0[1] / det, 1e-15, 0, "inv10");
    CHECK_CLOSE(d[2], -d0[1] / det, 1e-15, 0, "inv01");
    CHECK_CLOSE(d[3], d0[0] / det, 1e-15, 0, "inv11");
    CHECK(gpdm_linalg_chol_inverse(2, d, 2, d, 3, NULL) == GPDM_ERR_INVALID,
          "in-place inverse with different ld accepted");
}

/* gpdm_linalg_tri_inverse_lower (L inv = I, zeros above, refusals) and gpdm_linalg_pack8
 * (every element where gemm.cl's p8 kernel reads it, both transposes, zero tails). */
static void test_tri_inverse_and_pack(void)
{
    uint64_t rng = 99;
    gpdm_err err = {0};
    for (int n = 1; n <= 19; n += 6) {
        const int ld = n + 3;
        double *a = calloc((size_t)ld * n, sizeof *a), *inv = calloc((size_t)n * n, sizeof *inv);
        double *w = calloc((size_t)n, sizeof *w);
        make_spd(n, a, ld, &rng);
        CHECK(gpdm_linalg_chol(n, a, ld, 0, w, NULL, &err) == GPDM_OK, "chol n %d", n);
        CHECK(gpdm_linalg_tri_inverse_lower(n, a, ld, inv, "t", &err) == GPDM_OK, "inverse n %d",
              n);
        double worst = 0;
        int upper_zero = 1;
        for (int j = 0; j < n; j++)
            for (int i = 0; i < n; i++) {
                double v = 0; /* (L inv)(i, j) */
                for (int k = j; k <= i; k++) v += a[i + (size_t)k * ld] * inv[k + (size_t)j * n];
                if (i >= j) worst = fmax(worst, fabs(v - (i == j)));
                else upper_zero &= inv[i + (size_t)j * n] == 0.0;
            }
        CHECK(worst < 1e-12 && upper_zero, "L L^-1 = I, n %d: worst %.3g", n, worst);
        /* pack: op(a) m x k from the n x n block of a (ld ld), both transposes */
        const int m = n, k = n, P = (m + 7) / 8;
        double *pk = malloc((size_t)P * 8 * k * sizeof *pk);
        for (int tr = 0; tr < 2; tr++) {
            gpdm_linalg_pack8(a, m, k, ld, tr, pk);
            int ok = 1;
            for (int i = 0; i < 8 * P; i++)
                for (int kk = 0; kk < k; kk++) {
                    const double want = i >= m ? 0.0 : tr ? a[kk + (size_t)i * ld] : a[i + (size_t)kk * ld];
                    ok &= pk[((size_t)(i / 8) * k + kk) * 8 + i % 8] == want;
                }
            CHECK(ok, "pack8 n %d trans %d", n, tr);
        }
        free(pk);
        a[0] = 0.0; /* a zero pivot: singular */
        CHECK(gpdm_linalg_tri_inverse_lower(n, a, ld, inv, "what", &err) == GPDM_ERR_NUMERIC &&
                  strstr(err.msg, "what: "),
              "singular factor refused, n %d: %s", n, err.msg);
        free(a), free(inv), free(w);
    }
}

int main(void)
{
    test_random_spd();
    test_jitter_and_refusals();
    test_tri_inverse_and_pack();
    return test_summary();
}
