/* pca: PCA initialisation of the latent coordinates X from the pose matrix Y (spec section 2:
 * "X = the first q principal-component scores of Y, scaled to unit variance per component").
 *
 * Layout: column-major with a leading dimension, as LAPACKE_*(LAPACK_COL_MAJOR, ...):
 *   Y is N x D (frame i, channel j at Y[i + j*ldy], ldy >= N), read only;
 *   X is N x q (frame i, component k at X[i + k*N]), written by gpdm_pca_init.
 * Ownership: the caller owns Y, X and var; nothing is kept after the call. Scratch memory
 * (a centred copy of Y and its SVD factors, about N*D + N*min(N,D) + D*min(N,D) doubles) is
 * allocated and freed inside.
 *
 * Definition. Yc = Y minus its column means (computed here: Y need NOT be centred already).
 * Yc = U S V^T (thin SVD, LAPACKE_dgesdd; dgesvd as a fallback if dgesdd does not converge).
 * Component k: loadings V[:,k], score column Yc V[:,k] = s_k U[:,k], and the variance
 * var[k] = s_k^2 / (N-1), i.e. the k-th eigenvalue of the sample covariance
 * Yc^T Yc / (N-1). X[:,k] is the score column scaled to zero mean and unit sample variance
 * (1/(N-1) normalisation): X[:,k] = sqrt(N-1) U[:,k], re-centred and re-normalised so both
 * properties hold to rounding. Components come in decreasing var.
 *
 * Why the SVD of Yc and not the eigenvectors of Yc^T Yc (dsyevr): forming Yc^T Yc squares
 * the condition number, so components with s_k / s_1 below ~1e-8 drown in rounding there,
 * while the SVD resolves them down to ~1e-16. Mocap poses mix degrees and length units and
 * keep nearly-constant channels, so small components are real. The cost is the same order
 * (dgesdd reduces an N x D matrix with N >> D by a QR first: O(N D^2)).
 *
 * Sign convention: in each loading vector V[:,k], the entry of largest magnitude (the first
 * such entry on an exact tie) is made positive; the score column follows. Together with the
 * deterministic LAPACK/BLAS call sequence, the same Y gives the same X bit for bit (in one
 * build on one machine; a different BLAS can differ in the last bits).
 *
 * Rank deficiency (q > rank of Yc, which is at most min(N-1, D)): a component whose
 * singular value is at most max(N, D) * DBL_EPSILON * s_1 carries only rounding noise; it
 * is NOT scaled up to unit variance. Its X column is instead filled with deterministic
 * pseudo-random values (splitmix64, seed GPDM_PCA_FILL_SEED + k), centred, orthogonalised
 * against the previous columns where the dimension allows, with sample standard deviation
 * GPDM_PCA_FILL_STD. Reason: an all-zero (or constant) latent column is a stationary point
 * of the GPDM objective (every kernel gradient in it is proportional to x_ik - x_jk = 0),
 * so the optimiser could never use that dimension; small random values break the symmetry
 * without pretending to be structure. var[k] reports the data's true eigenvalue for such a
 * column (rounding-level or 0), so var[k] <= (max(N,D) * DBL_EPSILON)^2 * var[0] marks
 * exactly the filled columns; gpdm_pca_init still returns GPDM_OK.
 *
 * Errors (gpdm_status, message in err): GPDM_ERR_INVALID for NULL pointers, N < 2 (one frame
 * has no variance), D < 1, q < 1, ldy < N; GPDM_ERR_NUMERIC for a non-finite entry of Y
 * (message names frame and channel), for Y with zero variance (all frames identical), or
 * when the SVD fails; GPDM_ERR_NOMEM. On error X and var are left unspecified. */
#ifndef GPDM_PCA_H
#define GPDM_PCA_H

#include "core/gpdm_status.h"

#define GPDM_PCA_FILL_STD 1e-2
#define GPDM_PCA_FILL_SEED 0x5CA1AB1E5EEDULL

/* X (OUT, N x q, ld N): unit-variance PCA scores; var (OUT, q values, may be NULL): the
 * sample-covariance eigenvalue of each component. */
int gpdm_pca_init(const double *Y, int N, int D, int ldy, int q, double *X, double *var,
                  gpdm_err *err);

#endif
