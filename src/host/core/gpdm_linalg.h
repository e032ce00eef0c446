/* gpdm_linalg: thin wrappers over LAPACKE/CBLAS (OpenBLAS) for symmetric positive definite
 * matrices: Cholesky with jitter escalation, solve, inverse, log-determinant.
 *
 * Layout: every matrix is column-major with a leading dimension ld >= n (element (i, j) at
 * a[i + j*ld]), exactly as LAPACKE_dpotrf(LAPACK_COL_MAJOR, 'L', ...) expects. The factor is
 * the LOWER triangle L with A = L L^T. Nothing here allocates: the caller owns every buffer
 * (the jitter retry needs an n-double scratch that the caller passes in).
 *
 * Errors: GPDM_ERR_INVALID for bad sizes / NULL pointers, GPDM_ERR_NUMERIC for a non-finite
 * entry or a matrix that stays non-positive-definite after the largest allowed jitter. */
#ifndef GPDM_LINALG_H
#define GPDM_LINALG_H

#include "core/gpdm_status.h"

/* Default jitter escalation: tries 0, then 1e-12, 1e-11, ... (relative to the mean of the
 * diagonal) up to GPDM_LINALG_JITTER_MAX_REL. */
#define GPDM_LINALG_JITTER_MIN_REL 1e-12
#define GPDM_LINALG_JITTER_MAX_REL 1e-4

/* Cholesky factor of the symmetric matrix a (n x n, ld lda), in place.
 *
 * Input: a holds the FULL symmetric matrix (both triangles). Output: the lower triangle and
 * diagonal hold L; the strict upper triangle still holds the original matrix (that copy is
 * what lets a failed attempt be restored and retried).
 *
 * If dpotrf fails, the matrix is restored and retried with jitter * I added to the diagonal,
 * jitter = m * 1e-12, m * 1e-11, ... up to m * max_rel, where m = mean of the diagonal. Pass
 * max_rel = 0 for no jitter at all, or GPDM_LINALG_JITTER_MAX_REL for the default. The
 * factor returned is then the factor of a + jitter * I.
 *
 * scratch: n doubles (caller-owned), used to save the diagonal. May be NULL only when
 * max_rel == 0. jitter_used (OUT, may be NULL): the absolute jitter added (0 if none).
 * A non-finite entry in the lower triangle, or a non-positive mean diagonal, is refused
 * (GPDM_ERR_NUMERIC) without any attempt. n == 0 is allowed (nothing to do). */
int gpdm_linalg_chol(int n, double *a, int lda, double max_rel, double *scratch,
                     double *jitter_used /* OUT */, gpdm_err *err);

/* Solves A X = B in place for nrhs right-hand sides, given the lower factor l of A
 * (from gpdm_linalg_chol). b is n x nrhs, ld ldb; on return it holds X. */
int gpdm_linalg_chol_solve(int n, int nrhs, const double *l, int ldl, double *b, int ldb,
                           gpdm_err *err);

/* A^-1 from the lower factor l: writes the FULL symmetric inverse (both triangles) into
 * inv (n x n, ld ldinv; caller-owned, must not overlap l unless inv == l and ldinv == ldl,
 * in which case the factor is replaced by the inverse). */
int gpdm_linalg_chol_inverse(int n, const double *l, int ldl, double *inv /* OUT */,
                             int ldinv, gpdm_err *err);

/* The same inverse's LOWER triangle (with the diagonal) only; the strict upper triangle of
 * inv is left as it was. Recursive blocked triangular inverse (level-3 dtrmm) then dlauum
 * instead of dpotri: equal to gpdm_linalg_chol_inverse to rounding, 0.5x its time at n 130
 * and 0.65x at 316 (OpenBLAS 0.3.21, Zen). Same statuses. */
int gpdm_linalg_chol_inverse_lower(int n, const double *l, int ldl, double *inv /* OUT */,
                                   int ldinv, gpdm_err *err);

/* ln|A| = 2 sum_i ln L_ii from the lower factor. */
double gpdm_linalg_chol_logdet(int n, const double *l, int ldl);

/* Copies the lower triangle of a (n x n, ld lda) into its upper triangle. */
void gpdm_linalg_sym_fill_upper(int n, double *a, int lda);

/* L^-1 of the lower triangular l (n x n, ld ldl: only the lower triangle read) into inv
 * (n x n, ld n, caller-owned, not overlapping l): the lower triangle of the inverse, zeros
 * above. GPDM_ERR_NUMERIC (message naming `what`) when dtrtri fails or a value is not
 * finite. For the OpenCL paths that apply L^-1 as one product (gen_cl, recon_cl). */
int gpdm_linalg_tri_inverse_lower(int n, const double *l, int ldl, double *inv /* OUT */,
                                  const char *what, gpdm_err *err);

/* The m x k matrix op(a) (a column-major with ld lda; trans != 0: op(a) = a^T, a being
 * k x m) in the packed panel form of gemm.cl's gpdm_gemm_p8 and gen_energy.cl's *_v8
 * kernels: panels of 8 rows, each k-major, rows past m zero:
 *   out[(i / 8 * k + kk) * 8 + i % 8] = op(a)(i, kk)        (8 ceil(m/8) k values) */
void gpdm_linalg_pack8(const double *a, int m, int k, int lda, int trans, double *out /* OUT */);

#endif
