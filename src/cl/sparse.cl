/* sparse.cl: the device kernels of the sparse (inducing-point) objective's OpenCL form
 * (host side src/host/cl/backend_sparse_cl.c; the mathematics docs/sparse.md, the reference
 * src/host/model/gpdm_sparse.c). The products run on gemm.cl, the column dots on
 * objective.cl's gpdm_obj_coldot; here is the rest: the two GPs' kernel matrices, the
 * row-wise triangular solves and the row-wise and elementwise steps between the products.
 *
 * Layout: column-major, an n x k matrix with leading dimension n (element (i, j) at
 * A[i + j n]) unless an ld argument says otherwise.
 *
 * ROW BLOCKS. The row kernels give each work-item SP_W consecutive rows: SP_W = 8 holds one
 * column segment in a REALW = double8 (the CPU form: PoCL turns explicit vectors into SIMD
 * code, not its loop over work-items around an inner loop), SP_W = 1 one row (the GPU form:
 * consecutive work-items on consecutive addresses). Lanes past row n are loaded as 0 and
 * never stored, so no buffer needs padding. Every sum of a row runs in a fixed index order:
 * deterministic and independent of the launch shape. No local memory, no barriers, no
 * atomics; any local size; work-items past the end return at once. */
#ifndef SP_W
#define SP_W 8
#endif
/* columns per step of the triangular solves (their register block) */
#ifndef SP_JB
#define SP_JB 4
#endif
#if SP_W == 8
#ifndef GPDM_REAL_FLOAT
typedef double8 REALW;
#else
typedef float8 REALW;
#endif
#define SP_VLOAD(p)     vload8(0, (p))
#define SP_VSTORE(v, p) vstore8((v), 0, (p))
#elif SP_W == 1
typedef REAL REALW;
#define SP_VLOAD(p)     (*(p))
#define SP_VSTORE(v, p) (*(p) = (v))
#else
#error "SP_W must be 1 or 8"
#endif

/* Rows 0 .. ni-1 of a column segment (the lanes past ni read as 0). */
static inline REALW sp_load(__global const REAL *p, const int ni)
{
    if (ni == SP_W) return SP_VLOAD(p);
    REAL t[SP_W];
    for (int r = 0; r < SP_W; r++)
        t[r] = r < ni ? p[r] : (REAL)0;
    return SP_VLOAD(t);
}

/* Lanes 0 .. ni-1 of v into p[0 .. ni-1]. */
static inline void sp_store(__global REAL *p, const REALW v, const int ni)
{
    if (ni == SP_W) {
        SP_VSTORE(v, p);
        return;
    }
    REAL t[SP_W];
    SP_VSTORE(v, t);
    for (int r = 0; r < ni; r++)
        p[r] = t[r];
}

/* A GP's noise-free kernel between the rows of A (n x din, ld lda) and of Z (m x din, ld
 * ldz); work-item (p, j): rows SP_W p .. SP_W p + SP_W - 1, column j:
 *   R[i, j] = h1 exp(-h2/2 |a_i - z_j|^2)        (the pose GP's kernel: K = R)
 *   K[i, j] = R[i, j] + h3 a_i . z_j              (split: the dynamics GP's, R into KR too)
 * (K, KR ld ldk). r2 and the dot product are summed over d in order, so K(Z, Z) is
 * symmetric. */
__kernel void gpdm_sparse_kern(const int n, const int m, const int din, __global const REAL *A,
                               const int lda, __global const REAL *Z, const int ldz, const REAL h1,
                               const REAL h2, const REAL h3, const int split, __global REAL *K,
                               __global REAL *KR, const int ldk)
{
    const int i0 = (int)get_global_id(0) * SP_W, j = (int)get_global_id(1);
    if (i0 >= n || j >= m) return;
    const int ni = min(SP_W, n - i0);
    REALW r2 = (REALW)((REAL)0), dot = (REALW)((REAL)0);
    for (int d = 0; d < din; d++) {
        const REALW a = sp_load(A + GPDM_CM(i0, d, lda), ni);
        const REAL z = Z[GPDM_CM(j, d, ldz)];
        r2 += (a - z) * (a - z);
        dot += a * z;
    }
    REALW r = h1 * exp((REAL)-0.5 * h2 * r2);
    if (split) {
        sp_store(KR + GPDM_CM(i0, j, ldk), r, ni);
        r += h3 * dot;
    }
    sp_store(K + GPDM_CM(i0, j, ldk), r, ni);
}

/* Y = X C^-1 row by row (dtrsm's right-side solves; X and Y n x m, ld n, may be the same
 * buffer; C m x m, ld m, triangular, only its triangle read):
 *   back == 0, C upper:  y_j = (x_j - sum_{l<j} C[l, j] y_l) / C[j, j],  j = 0, 1, ...
 *   back == 1, C lower:  y_j = (x_j - sum_{l>j} C[l, j] y_l) / C[j, j],  j = m-1, m-2, ...
 * With L lower, C = L^T gives X L^-T (forward substitution) and C = L gives X L^-1 (back
 * substitution). Both walk the columns in solve order through col(t) (t = 0 .. m-1), SP_JB
 * at a time: first the updates from every solved column (one load of y_l serves SP_JB
 * accumulators), then the triangle inside the block. */
__kernel void gpdm_sparse_trsm_rows(const int n, const int m, __global const REAL *C,
                                    const int back, __global const REAL *X, __global REAL *Y)
{
    const int i0 = (int)get_global_id(0) * SP_W;
    if (i0 >= n) return;
    const int ni = min(SP_W, n - i0);
#define SP_COL(t) (back ? m - 1 - (t) : (t))
    for (int t0 = 0; t0 < m; t0 += SP_JB) {
        const int nb = min(SP_JB, m - t0);
        int cj[SP_JB];
        REALW acc[SP_JB];
        _Pragma("unroll") for (int b = 0; b < SP_JB; b++)
        {
            cj[b] = SP_COL(t0 + min(b, nb - 1));
            acc[b] = sp_load(X + GPDM_CM(i0, cj[b], n), ni);
        }
        for (int t = 0; t < t0; t++) {
            const int cl = SP_COL(t);
            const REALW y = sp_load(Y + GPDM_CM(i0, cl, n), ni);
            _Pragma("unroll") for (int b = 0; b < SP_JB; b++) acc[b] -=
                C[GPDM_CM(cl, cj[b], m)] * y;
        }
        for (int b = 0; b < nb; b++) {
            const REALW y = acc[b] / C[GPDM_CM(cj[b], cj[b], m)];
            sp_store(Y + GPDM_CM(i0, cj[b], n), y, ni);
            for (int c = b + 1; c < nb; c++)
                acc[c] -= C[GPDM_CM(cj[b], cj[c], m)] * y;
        }
    }
#undef SP_COL
}

/* Lambda and S1 = Lambda^-1 Vt (Vt n x m): lam_i = s (fitc == 0), or s + kd_i - sum_j
 * Vt[i, j]^2 (FITC, j ascending); S1[i, j] = Vt[i, j] (1 / lam_i). pack (SP_W 8 only): S1 also
 * into S1p in gemm.cl's packed panel form for gpdm_gemm_p8 (panels of 8 rows, k-major:
 * S1p[(i / 8 * m + j) * 8 + i % 8]; the lanes past n are zeros). */
__kernel void gpdm_sparse_lambda(const int n, const int m, const REAL s, const int fitc,
                                 __global const REAL *kd, __global const REAL *Vt,
                                 __global REAL *lam, __global REAL *S1, const int pack,
                                 __global REAL *S1p)
{
    const int i0 = (int)get_global_id(0) * SP_W;
    if (i0 >= n) return;
    const int ni = min(SP_W, n - i0);
    REALW l = (REALW)(s);
    if (fitc) {
        l += sp_load(kd + i0, ni);
        for (int j = 0; j < m; j++) {
            const REALW v = sp_load(Vt + GPDM_CM(i0, j, n), ni);
            l -= v * v;
        }
    }
    sp_store(lam + i0, l, ni);
    const REALW r = (REAL)1 / l;
    for (int j = 0; j < m; j++) {
        const REALW v = sp_load(Vt + GPDM_CM(i0, j, n), ni) * r;
        sp_store(S1 + GPDM_CM(i0, j, n), v, ni);
        if (pack) SP_VSTORE(v, S1p + ((size_t)(i0 / SP_W) * (size_t)m + (size_t)j) * SP_W);
    }
}

/* B[i, k] = T[i, k] / lam_i (T n x d, ld ldt; B ld n), one work-item per element. */
__kernel void gpdm_sparse_rdiv(const int n, const int d, __global const REAL *T, const int ldt,
                               __global const REAL *lam, __global REAL *B)
{
    const size_t e = get_global_id(0);
    if (e >= (size_t)n * (size_t)d) return;
    const int i = (int)(e % (size_t)n), k = (int)(e / (size_t)n);
    B[e] = T[GPDM_CM(i, k, ldt)] / lam[i];
}

/* FITC's g_i = dL/dLambda_ii = c (hdd (1/lam_i - sum_j P[i, j] S1[i, j]) - 1/2 sum_k
 * (w_k B[i, k])^2) (P, S1 n x m; B n x d; hdd = dd/2). */
__kernel void gpdm_sparse_fitc_g(const int n, const int m, const int d, const REAL c,
                                 const REAL hdd, __global const REAL *lam, __global const REAL *P,
                                 __global const REAL *S1, __global const REAL *B,
                                 __global const REAL *w, __global REAL *g)
{
    const int i0 = (int)get_global_id(0) * SP_W;
    if (i0 >= n) return;
    const int ni = min(SP_W, n - i0);
    REALW a = (REAL)1 / sp_load(lam + i0, ni);
    for (int j = 0; j < m; j++)
        a -= sp_load(P + GPDM_CM(i0, j, n), ni) * sp_load(S1 + GPDM_CM(i0, j, n), ni);
    a *= hdd;
    for (int k = 0; k < d; k++) {
        const REALW bw = sp_load(B + GPDM_CM(i0, k, n), ni) * w[k];
        a -= (REAL)0.5 * bw * bw;
    }
    sp_store(g + i0, c * a, ni);
}

/* FITC's diagonal part of F and of K_mm's gradient (Vt, F, S1 n x m), per element:
 *   F[i, j] -= 2 g_i Vt[i, j],   S1[i, j] = g_i Vt[i, j]   (diag(g) Vt, for Vt^T diag(g) Vt) */
__kernel void gpdm_sparse_fitc_f(const int n, const int m, __global const REAL *g,
                                 __global const REAL *Vt, __global REAL *F, __global REAL *S1)
{
    const size_t e = get_global_id(0);
    if (e >= (size_t)n * (size_t)m) return;
    const REAL gv = g[e % (size_t)n] * Vt[e];
    F[e] -= (REAL)2 * gv;
    S1[e] = gv;
}

/* E = A .* B over len elements (the contraction's e = F .* K). */
__kernel void gpdm_sparse_mul(const long len, __global const REAL *A, __global const REAL *B,
                              __global REAL *E)
{
    const size_t e = get_global_id(0);
    if (e >= (size_t)len) return;
    E[e] = A[e] * B[e];
}
