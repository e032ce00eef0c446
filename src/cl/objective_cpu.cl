/* objective_cpu.cl: the CPU forms of the objective's kernels (backend_cl.c, form "cpu"; the
 * work-group forms are kern_rbf.cl, kern_linrbf.cl, objective.cl, gemm.cl's gpdm_gemm).
 *
 * Why a second form: PoCL on a CPU turns explicit vector types into SIMD code, but not its
 * loop over work-items around an inner loop over j, so the work-group forms (one work-item
 * per row, a scalar loop over the columns) ran at 5-19 % of the dgemm rate. Here every
 * work-item owns 8 consecutive rows i0 .. i0 + 7 as one REAL8 and walks the columns j with
 * vector loads of a column segment (column-major: rows are contiguous) and scalar
 * broadcasts of row j's values - the register-block idea of gemm.cl's gpdm_gemm_v8/p8. The
 * products of the objective use gemm.cl's gpdm_gemm_v8tn.
 *
 * PADDING: a work-item of the last row block reads whole REAL8 segments, so lanes past row n
 * read the next column (or, in the last column, past the matrix): the host allocates every
 * buffer these kernels read with at least 8 doubles of zeroed slack. Those lanes are never
 * stored. Every sum runs over j in index order per row: deterministic, and independent of
 * the launch shape (1-D or 2-D global sizes >= the block counts; any local size; no local
 * memory, no barriers, no atomics). */
#ifndef GPDM_REAL_FLOAT
#define REAL8 double8
#else
#define REAL8 float8
#endif
/* columns per work-item in the kernel-matrix builds */
#ifndef OBJ_NB
#define OBJ_NB 4
#endif
/* the latent dimension q: the host builds this program for its problem's q, so every loop
 * over coordinates is unrolled and its accumulators can stay in registers */
#ifndef OBJ_Q
#error "objective_cpu.cl needs OBJ_Q (the latent dimension) defined"
#endif

/* Lanes 0 .. ni-1 of v into p[0 .. ni-1]. */
static inline void obj_store8(__global REAL *p, const REAL8 v, const int ni)
{
    if (ni == 8) {
        vstore8(v, 0, p);
        return;
    }
    REAL t[8];
    vstore8(v, 0, t);
    for (int r = 0; r < ni; r++) p[r] = t[r];
}

/* The RBF part of K_Y, R = b1 exp(-b2/2 |x_i - x_j|^2) (as gpdm_kern_rbf with Z = X, without
 * the noise: the host adds 1/b3 to the diagonal of its copy before factoring, and the
 * contraction reads R as it is); work-item (p, c): rows 8p .. 8p + 7, columns
 * OBJ_NB c .. + OBJ_NB - 1. X is n x OBJ_Q (ld n), R n x n (ld n). */
__kernel void gpdm_obj_rbf_v8(const int n, __global const REAL *X, const REAL b1, const REAL b2,
                              __global REAL *R)
{
    const int i0 = (int)get_global_id(0) * 8, j0 = (int)get_global_id(1) * OBJ_NB;
    if (i0 >= n || j0 >= n) return;
    const int ni = min(8, n - i0), nj = min(OBJ_NB, n - j0);
    REAL8 xi[OBJ_Q];
    _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++) xi[d] = vload8(0, X + GPDM_CM(i0, d, n));
    for (int c = 0; c < nj; c++) {
        const int j = j0 + c;
        REAL8 r2 = (REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++)
        {
            const REAL8 t = xi[d] - X[GPDM_CM(j, d, n)];
            r2 = fma(t, t, r2);
        }
        obj_store8(R + GPDM_CM(i0, j, n), b1 * exp((REAL)-0.5 * b2 * r2), ni);
    }
}

/* K_X without its noise, a1 exp(-a2/2 |u_i - u_j|^2) + a3 u_i.u_j (the host adds 1/a4 to the
 * diagonal of its copy), and its RBF part R (as gpdm_linrbf_build); U is nd x 2 OBJ_Q
 * (ld nd), K and R nd x nd. Same blocks as gpdm_obj_rbf_v8. */
__kernel void gpdm_obj_linrbf_v8(const int nd, __global const REAL *U, const REAL a1,
                                 const REAL a2, const REAL a3, __global REAL *K,
                                 __global REAL *R)
{
    const int i0 = (int)get_global_id(0) * 8, j0 = (int)get_global_id(1) * OBJ_NB;
    if (i0 >= nd || j0 >= nd) return;
    const int ni = min(8, nd - i0), nj = min(OBJ_NB, nd - j0);
    REAL8 ui[2 * OBJ_Q];
    _Pragma("unroll") for (int d = 0; d < 2 * OBJ_Q; d++) ui[d] = vload8(0, U + GPDM_CM(i0, d, nd));
    for (int c = 0; c < nj; c++) {
        const int j = j0 + c;
        REAL8 r2 = (REAL8)((REAL)0), dot = (REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < 2 * OBJ_Q; d++)
        {
            const REAL uj = U[GPDM_CM(j, d, nd)];
            const REAL8 t = ui[d] - uj;
            r2 = fma(t, t, r2);
            dot = fma(ui[d], (REAL8)(uj), dot);
        }
        const REAL8 r = a1 * exp((REAL)-0.5 * a2 * r2);
        obj_store8(R + GPDM_CM(i0, j, nd), r, ni);
        obj_store8(K + GPDM_CM(i0, j, nd), fma((REAL8)(a3), dot, r), ni);
    }
}

/* Lanes of G's diagonal for the rows i0 .. i0 + 7 (G n x n, ld n; lanes past n read 0). */
static inline REAL8 obj_diag8(__global const REAL *G, const int i0, const int n)
{
    REAL t[8];
    for (int r = 0; r < 8; r++) t[r] = i0 + r < n ? G[GPDM_CM(i0 + r, i0 + r, n)] : (REAL)0;
    return vload8(0, t);
}

/* The contraction of G = dL/dK_Y with K_Y's derivatives, as gpdm_obj_contract_y: for the
 * rows i of work-item p (8p .. 8p + 7), with R the RBF part of K_Y (gpdm_obj_rbf_v8),
 *   gX[i, d] = -2 b2 sum_j G[i,j] R[i,j] (x_i,d - x_j,d)
 *   P[i, 0] = sum_j G R,  P[i, 1] = sum_j G R r2_ij,  P[i, 2] = G[i,i]. */
__kernel void gpdm_obj_contract_y_v8(const int n, __global const REAL *X,
                                     __global const REAL *R, __global const REAL *G,
                                     const REAL b2, __global REAL *gX, __global REAL *P)
{
    const int i0 = (int)get_global_id(0) * 8;
    if (i0 >= n) return;
    const int ni = min(8, n - i0);
    REAL8 sM = (REAL8)((REAL)0), sMr = (REAL8)((REAL)0), xi[OBJ_Q], acc[OBJ_Q];
    _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++)
    {
        xi[d] = vload8(0, X + GPDM_CM(i0, d, n));
        acc[d] = (REAL8)((REAL)0);
    }
    for (int j = 0; j < n; j++) {
        const REAL8 m = vload8(0, G + GPDM_CM(i0, j, n)) * vload8(0, R + GPDM_CM(i0, j, n));
        REAL8 r2 = (REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++)
        {
            const REAL8 t = xi[d] - X[GPDM_CM(j, d, n)];
            r2 = fma(t, t, r2);
            acc[d] = fma(m, t, acc[d]);
        }
        sM += m;
        sMr = fma(m, r2, sMr);
    }
    _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++)
        obj_store8(gX + GPDM_CM(i0, d, n), (REAL)-2 * b2 * acc[d], ni);
    obj_store8(P + i0, sM, ni);
    obj_store8(P + GPDM_CM(i0, 1, n), sMr, ni);
    obj_store8(P + GPDM_CM(i0, 2, n), obj_diag8(G, i0, n), ni);
}

/* The contraction of G_X = dL/dK_X with K_X's derivatives, as gpdm_linrbf_contract, with
 * G_X formed on the fly instead of read (no nd x nd product and buffer):
 *   G[i,j] = c1 Kinv[i,j] + c2 sum_{d < q} Bx[i,d] Bx[j,d]      (c1 = lambda q/2,
 *                                                                 c2 = -lambda/2)
 *   dU[i, d] = -2 a2 sum_j G R (u_i,d - u_j,d) + 2 a3 sum_j G u_j,d
 *   P[i, 0] = sum_j G R,  P[i, 1] = sum_j G R r2,  P[i, 2] = sum_j G u_i.u_j,  P[i, 3] = G[i,i]
 * U is nd x 2 OBJ_Q, Kinv and R nd x nd, Bx nd x OBJ_Q, all ld nd. */
__kernel void gpdm_obj_contract_x_v8(const int nd, __global const REAL *U,
                                     __global const REAL *Kinv, __global const REAL *R,
                                     __global const REAL *Bx, const REAL c1, const REAL c2,
                                     const REAL a2, const REAL a3, __global REAL *dU,
                                     __global REAL *P)
{
    const int i0 = (int)get_global_id(0) * 8;
    if (i0 >= nd) return;
    const int ni = min(8, nd - i0);
    REAL8 sM = (REAL8)((REAL)0), sMr = (REAL8)((REAL)0), sGL = (REAL8)((REAL)0);
    REAL8 ui[2 * OBJ_Q], ar[2 * OBJ_Q], al[2 * OBJ_Q], bi[OBJ_Q];
    _Pragma("unroll") for (int d = 0; d < 2 * OBJ_Q; d++)
    {
        ui[d] = vload8(0, U + GPDM_CM(i0, d, nd));
        ar[d] = al[d] = (REAL8)((REAL)0);
    }
    _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++) bi[d] = c2 * vload8(0, Bx + GPDM_CM(i0, d, nd));
    for (int j = 0; j < nd; j++) {
        REAL8 g = c1 * vload8(0, Kinv + GPDM_CM(i0, j, nd));
        _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++)
            g = fma(bi[d], (REAL8)(Bx[GPDM_CM(j, d, nd)]), g);
        const REAL8 m = g * vload8(0, R + GPDM_CM(i0, j, nd));
        REAL8 r2 = (REAL8)((REAL)0), dot = (REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < 2 * OBJ_Q; d++)
        {
            const REAL uj = U[GPDM_CM(j, d, nd)];
            const REAL8 t = ui[d] - uj;
            r2 = fma(t, t, r2);
            dot = fma(ui[d], (REAL8)(uj), dot);
            ar[d] = fma(m, t, ar[d]);
            al[d] = fma(g, (REAL8)(uj), al[d]);
        }
        sM += m;
        sMr = fma(m, r2, sMr);
        sGL = fma(g, dot, sGL);
    }
    _Pragma("unroll") for (int d = 0; d < 2 * OBJ_Q; d++)
        obj_store8(dU + GPDM_CM(i0, d, nd), (REAL)-2 * a2 * ar[d] + (REAL)2 * a3 * al[d], ni);
    /* G[i,i] for the rows of this block, formed as in the loop */
    REAL8 gd = c1 * obj_diag8(Kinv, i0, nd);
    _Pragma("unroll") for (int d = 0; d < OBJ_Q; d++)
        gd = fma(bi[d], vload8(0, Bx + GPDM_CM(i0, d, nd)), gd);
    obj_store8(P + i0, sM, ni);
    obj_store8(P + GPDM_CM(i0, 1, nd), sMr, ni);
    obj_store8(P + GPDM_CM(i0, 2, nd), sGL, ni);
    obj_store8(P + GPDM_CM(i0, 3, nd), gd, ni);
}

/* out[off + k] = sum_{i < n} A[i ai + k ak] * B[i bi + k bk] (use_b != 0) or the sum of A's
 * elements alone, for k < ncols: one work-item per k, summing i in order (the reductions of
 * the CPU form: traces, the per-row partials' column sums). */
__kernel void gpdm_obj_sdot(const int n, const int ncols, __global const REAL *A, const int ai,
                            const int ak, __global const REAL *B, const int bi, const int bk,
                            const int use_b, __global REAL *out, const int off)
{
    const int k = (int)get_global_id(0);
    if (k >= ncols) return;
    REAL acc = (REAL)0;
    __global const REAL *a = A + (size_t)k * (size_t)ak;
    if (use_b) {
        __global const REAL *b = B + (size_t)k * (size_t)bk;
        for (int i = 0; i < n; i++) acc = fma(a[(size_t)i * (size_t)ai], b[(size_t)i * (size_t)bi], acc);
    } else {
        for (int i = 0; i < n; i++) acc += a[(size_t)i * (size_t)ai];
    }
    out[off + k] = acc;
}

/* S^T packed for gemm.cl's gpdm_gemm_p8 as its A (N x D in panels of 8 rows, k-major):
 *   Sp[(p D + k) 8 + r] = S[k, 8p + r]      (S is D x n, ld D; rows past n are zero)
 * one work-item per (k, p), k < D, p < ceil(n/8). */
__kernel void gpdm_obj_pack_st(const int n, const int D, __global const REAL *S,
                               __global REAL *Sp)
{
    const int k = (int)get_global_id(0), p = (int)get_global_id(1);
    if (k >= D || p * 8 >= n) return;
    REAL t[8];
    for (int r = 0; r < 8; r++) t[r] = 8 * p + r < n ? S[GPDM_CM(k, 8 * p + r, D)] : (REAL)0;
    vstore8(vload8(0, t), 0, Sp + ((size_t)p * (size_t)D + (size_t)k) * 8);
}
