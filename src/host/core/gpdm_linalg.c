/* gpdm_linalg: Cholesky (with jitter escalation), solve, inverse and log-determinant over
 * LAPACKE (column-major, lower factor). See gpdm_linalg.h for the contracts.
 * The LAPACKE_*_work entry points are used: column-major needs no transposition buffer, and
 * they skip LAPACKE's own NaN scan of the whole matrix (gpdm_linalg_chol does its own check
 * of the input; solve and inverse take a factor that passed it). */
#include "core/gpdm_linalg.h"

#include <math.h>
#include <stddef.h>

#include <cblas.h>
#include <lapacke.h>

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

void gpdm_linalg_sym_fill_upper(int n, double *a, int lda)
{
    for (int j = 1; j < n; j++)
        for (int i = 0; i < j; i++) a[IDX(i, j, lda)] = a[IDX(j, i, lda)];
}

/* Restores the lower triangle from the (untouched) strict upper triangle and the saved
 * diagonal, then adds jitter to the diagonal. */
static void restore_lower(int n, double *a, int lda, const double *diag, double jitter)
{
    for (int j = 0; j < n; j++) {
        a[IDX(j, j, lda)] = diag[j] + jitter;
        for (int i = j + 1; i < n; i++) a[IDX(i, j, lda)] = a[IDX(j, i, lda)];
    }
}

int gpdm_linalg_chol(int n, double *a, int lda, double max_rel, double *scratch,
                     double *jitter_used, gpdm_err *err)
{
    if (jitter_used) *jitter_used = 0.0;
    if (n < 0 || lda < (n > 1 ? n : 1) || (n > 0 && !a))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_linalg_chol: bad size n=%d lda=%d",
                            n, lda);
    if (n == 0) return GPDM_OK;
    if (!(max_rel >= 0.0) || (max_rel > 0.0 && !scratch))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gpdm_linalg_chol: jitter needs a scratch array of n doubles");
    double dsum = 0.0;
    for (int j = 0; j < n; j++) {
        for (int i = j; i < n; i++)
            if (!isfinite(a[IDX(i, j, lda)]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                    "Cholesky: non-finite matrix entry (%d,%d) of %dx%d", i, j,
                                    n, n);
        dsum += a[IDX(j, j, lda)];
        if (scratch) scratch[j] = a[IDX(j, j, lda)];
    }
    double m = dsum / n;
    if (!(m > 0.0) || !isfinite(m))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                            "Cholesky: mean diagonal %g of %dx%d matrix is not positive", m, n,
                            n);
    double jitter = 0.0, rel = GPDM_LINALG_JITTER_MIN_REL;
    for (;;) {
        lapack_int info = LAPACKE_dpotrf_work(LAPACK_COL_MAJOR, 'L', n, a, lda);
        if (info == 0) {
            if (jitter_used) *jitter_used = jitter;
            return GPDM_OK;
        }
        if (info < 0)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "LAPACKE_dpotrf: argument %d invalid",
                                (int)-info);
        if (max_rel <= 0.0 || rel > max_rel * (1.0 + 1e-9)) {
            if (max_rel > 0.0) restore_lower(n, a, lda, scratch, 0.0);
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "Cholesky: %dx%d matrix not positive definite (leading minor "
                                "%d) even with jitter %g",
                                n, n, (int)info, jitter);
        }
        jitter = rel * m;
        rel *= 10.0;
        restore_lower(n, a, lda, scratch, jitter);
    }
}

int gpdm_linalg_chol_solve(int n, int nrhs, const double *l, int ldl, double *b, int ldb,
                           gpdm_err *err)
{
    if (n < 0 || nrhs < 0 || ldl < (n > 1 ? n : 1) || ldb < (n > 1 ? n : 1))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_linalg_chol_solve: bad size");
    if (n == 0 || nrhs == 0) return GPDM_OK;
    lapack_int info = LAPACKE_dpotrs_work(LAPACK_COL_MAJOR, 'L', n, nrhs, l, ldl, b, ldb);
    if (info != 0)
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "LAPACKE_dpotrs: info %d", (int)info);
    return GPDM_OK;
}

/* In-place inverse of the lower triangle of a (n x n, ld lda), recursively (dpotri's dtrtri
 * in OpenBLAS is unblocked below a few hundred rows, a dtrmv per column: this form takes
 * 0.4x its time at n 130, 0.5x at 316): with
 * L = [A 0; B C], L^-1 = [A^-1 0; -C^-1 B A^-1  C^-1], the off-diagonal block by two level-3
 * dtrmm, the diagonal blocks of at most TRI_LEAF rows by dtrtri. Returns dtrtri's info (> 0:
 * a zero diagonal entry, the row counted from the top of a). */
#define TRI_LEAF 16
static lapack_int tri_inverse_rec(int n, double *a, int lda)
{
    if (n <= TRI_LEAF) return LAPACKE_dtrtri_work(LAPACK_COL_MAJOR, 'L', 'N', n, a, lda);
    const int n1 = n / 2, n2 = n - n1;
    double *a11 = a, *a21 = a + n1, *a22 = a + IDX(n1, n1, lda);
    lapack_int info = tri_inverse_rec(n1, a11, lda);
    if (info) return info;
    info = tri_inverse_rec(n2, a22, lda);
    if (info) return info + n1;
    cblas_dtrmm(CblasColMajor, CblasRight, CblasLower, CblasNoTrans, CblasNonUnit, n2, n1, -1.0,
                a11, lda, a21, lda);
    cblas_dtrmm(CblasColMajor, CblasLeft, CblasLower, CblasNoTrans, CblasNonUnit, n2, n1, 1.0,
                a22, lda, a21, lda);
    return 0;
}

/* The two inverses: blocked 0 = dpotri, 1 = tri_inverse_rec + dlauum (the lower triangle
 * only unless full). */
static int chol_inverse(int n, const double *l, int ldl, double *inv, int ldinv, int blocked,
                        int full, gpdm_err *err)
{
    if (n < 0 || ldl < (n > 1 ? n : 1) || ldinv < (n > 1 ? n : 1))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_linalg_chol_inverse: bad size");
    if (inv == l && ldinv != ldl)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "gpdm_linalg_chol_inverse: in place needs ldinv == ldl");
    if (n == 0) return GPDM_OK;
    if (inv != l)
        for (int j = 0; j < n; j++)
            for (int i = j; i < n; i++) inv[IDX(i, j, ldinv)] = l[IDX(i, j, ldl)];
    lapack_int info;
    if (blocked) {
        info = tri_inverse_rec(n, inv, ldinv);
        if (info == 0) info = LAPACKE_dlauum_work(LAPACK_COL_MAJOR, 'L', n, inv, ldinv);
    } else {
        info = LAPACKE_dpotri_work(LAPACK_COL_MAJOR, 'L', n, inv, ldinv);
    }
    if (info != 0)
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "LAPACKE_dpotri: info %d", (int)info);
    if (full) gpdm_linalg_sym_fill_upper(n, inv, ldinv);
    return GPDM_OK;
}

int gpdm_linalg_chol_inverse(int n, const double *l, int ldl, double *inv, int ldinv,
                             gpdm_err *err)
{
    return chol_inverse(n, l, ldl, inv, ldinv, 0, 1, err);
}

int gpdm_linalg_chol_inverse_lower(int n, const double *l, int ldl, double *inv, int ldinv,
                                   gpdm_err *err)
{
    return chol_inverse(n, l, ldl, inv, ldinv, 1, 0, err);
}

double gpdm_linalg_chol_logdet(int n, const double *l, int ldl)
{
    double s = 0.0;
    for (int i = 0; i < n; i++) s += log(l[IDX(i, i, ldl)]);
    return 2.0 * s;
}

int gpdm_linalg_tri_inverse_lower(int n, const double *l, int ldl, double *inv, const char *what,
                                  gpdm_err *err)
{
    if (n < 0 || !l || !inv || ldl < (n > 1 ? n : 1))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: bad triangular inverse arguments", what);
    const size_t N = (size_t)n;
    for (size_t j = 0; j < N; j++)
        for (size_t i = 0; i < N; i++) inv[i + j * N] = i >= j ? l[i + j * (size_t)ldl] : 0.0;
    if (n == 0) return GPDM_OK;
    const lapack_int info = LAPACKE_dtrtri(LAPACK_COL_MAJOR, 'L', 'N', n, inv, n);
    if (info != 0)
        return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                            "%s: the factor cannot be inverted (dtrtri info %d)", what, (int)info);
    for (size_t i = 0; i < N * N; i++)
        if (!isfinite(inv[i]))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC, "%s: L^-1 is not finite", what);
    return GPDM_OK;
}

void gpdm_linalg_pack8(const double *a, int m, int k, int lda, int trans, double *out)
{
    const size_t P = ((size_t)m + 7) / 8, K = (size_t)k, ld = (size_t)lda;
    for (size_t p = 0; p < P; p++)
        for (size_t kk = 0; kk < K; kk++)
            for (size_t r = 0; r < 8; r++) {
                const size_t i = 8 * p + r;
                double v = 0.0;
                if (i < (size_t)m) v = trans ? a[kk + i * ld] : a[i + kk * ld];
                out[(p * K + kk) * 8 + r] = v;
            }
}
