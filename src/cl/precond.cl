/* precond.cl: the Laplace preconditioner's transforms on the device (the maths and the
 * reference: src/host/gen/precond.h; host side src/host/cl/precond_cl.c). One work-item per
 * chain: each does its chain's banded triangular solve, O(n kd), in index order.
 *
 * L: J factors in LAPACK's lower band storage (ldab = kd + 1), factor j at L + j ldab n,
 * entry (i, c) at [(i - c) + c ldab]; centre: J x n; cc: C centre indices; chain-major
 * vectors [c n + i]. */

/* x (OUT) = centre_j + L_j^-T z: back substitution, i = n - 1 .. 0. */
__kernel void gpdm_precond_to_x(int C, int n, int kd, __global const REAL *L,
                                __global const REAL *centre, __global const int *cc,
                                __global const REAL *z, __global REAL *x)
{
    const int c = (int)get_global_id(0);
    if (c >= C) return;
    const int ldab = kd + 1, j = cc[c];
    __global const REAL *ab = L + (size_t)j * ldab * n;
    __global const REAL *zc = z + (size_t)c * n;
    __global REAL *xc = x + (size_t)c * n;
    for (int i = n - 1; i >= 0; i--) {
        REAL s = zc[i];
        const int dmax = kd < n - 1 - i ? kd : n - 1 - i;
        for (int d = 1; d <= dmax; d++) s -= ab[d + (size_t)i * ldab] * xc[i + d];
        xc[i] = s / ab[(size_t)i * ldab];
    }
    __global const REAL *ce = centre + (size_t)j * n;
    for (int i = 0; i < n; i++) xc[i] += ce[i];
}

/* g (IN/OUT) = L_j^-1 g: forward substitution, i = 0 .. n - 1. */
__kernel void gpdm_precond_grad(int C, int n, int kd, __global const REAL *L,
                                __global const int *cc, __global REAL *g)
{
    const int c = (int)get_global_id(0);
    if (c >= C) return;
    const int ldab = kd + 1;
    __global const REAL *ab = L + (size_t)cc[c] * ldab * n;
    __global REAL *gc = g + (size_t)c * n;
    for (int i = 0; i < n; i++) {
        REAL s = gc[i];
        const int dmax = kd < i ? kd : i;
        for (int d = 1; d <= dmax; d++) s -= ab[d + (size_t)(i - d) * ldab] * gc[i - d];
        gc[i] = s / ab[(size_t)i * ldab];
    }
}
