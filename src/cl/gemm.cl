/* gemm.cl: a tiled dense matrix product for the objective (no clBLAS), column-major as on
 * the host (element (i, j) of A at A[i + j*lda]):
 *
 *   C = alpha * A * diag(s) * op(B) + beta * Cin        (diag(s) only when use_s != 0)
 *
 * A is M x K; op(B) is B (K x N, transb == 0) or B^T (B is N x K, transb != 0); s has K
 * entries; Cin and C are M x N with their own leading dimensions (they may be the same
 * buffer only if ldci == ldc; Cin is not read when beta == 0).
 *
 * Tiling (CLBlast "myGEMM" form): a work-group computes a GEMM_TS x GEMM_TS block of C with
 * GEMM_TS x (GEMM_TS / GEMM_WPT) work-items, each work-item GEMM_WPT elements of one row,
 * GEMM_TS / GEMM_WPT columns apart. Tiles of A and op(B) are staged in local memory, loads
 * outside the matrices read as 0 and stores outside C are skipped, so M, N, K need not be
 * multiples of GEMM_TS. The host launches global = (ceil(M/TS)*TS, ceil(N/TS)*TS/WPT) with
 * exactly this local size (reqd_work_group_size). Every element sums its K products in
 * index order 0..K-1, so the result is deterministic run to run. */
#ifndef GEMM_TS
#define GEMM_TS 16
#endif
#ifndef GEMM_WPT
#define GEMM_WPT 4
#endif
#define GEMM_RTS (GEMM_TS / GEMM_WPT)
#if GEMM_RTS * GEMM_WPT != GEMM_TS
#error "GEMM_WPT must divide GEMM_TS"
#endif

__kernel __attribute__((reqd_work_group_size(GEMM_TS, GEMM_RTS, 1)))
void gpdm_gemm(const int M, const int N, const int K, const REAL alpha,
               __global const REAL *A, const int lda,
               __global const REAL *B, const int ldb, const int transb,
               __global const REAL *s, const int use_s,
               const REAL beta, __global const REAL *Cin, const int ldci,
               __global REAL *C, const int ldc)
{
    __local REAL As[GEMM_TS][GEMM_TS]; /* As[k][row] */
    __local REAL Bs[GEMM_TS][GEMM_TS]; /* Bs[col][k] */
    const int row = (int)get_local_id(0);
    const int col = (int)get_local_id(1);
    const int r0 = (int)get_group_id(0) * GEMM_TS;
    const int c0 = (int)get_group_id(1) * GEMM_TS;
    const int gr = r0 + row;
    REAL acc[GEMM_WPT];
    for (int w = 0; w < GEMM_WPT; w++) acc[w] = (REAL)0;

    for (int t = 0; t < K; t += GEMM_TS) {
        for (int w = 0; w < GEMM_WPT; w++) {
            const int kk = t + col + w * GEMM_RTS; /* k index of this A element */
            REAL a = (REAL)0;
            if (gr < M && kk < K) {
                a = A[GPDM_CM(gr, kk, lda)];
                if (use_s) a *= s[kk];
            }
            As[col + w * GEMM_RTS][row] = a;
            REAL b = (REAL)0;
            if (transb) {
                /* B is N x K: consecutive work-items (row) read consecutive rows of B */
                const int cb = c0 + row, kb = t + col + w * GEMM_RTS;
                if (cb < N && kb < K) b = B[GPDM_CM(cb, kb, ldb)];
                Bs[row][col + w * GEMM_RTS] = b;
            } else {
                /* B is K x N: consecutive work-items read consecutive k of one column */
                const int kb = t + row, cb = c0 + col + w * GEMM_RTS;
                if (cb < N && kb < K) b = B[GPDM_CM(kb, cb, ldb)];
                Bs[col + w * GEMM_RTS][row] = b;
            }
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        for (int k = 0; k < GEMM_TS; k++) {
            const REAL av = As[k][row];
            for (int w = 0; w < GEMM_WPT; w++) acc[w] += av * Bs[col + w * GEMM_RTS][k];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    if (gr >= M) return; /* after the last barrier: safe */
    for (int w = 0; w < GEMM_WPT; w++) {
        const int gc = c0 + col + w * GEMM_RTS;
        if (gc < N) {
            REAL v = alpha * acc[w];
            if (beta != (REAL)0) v += beta * Cin[GPDM_CM(gr, gc, ldci)];
            C[GPDM_CM(gr, gc, ldc)] = v;
        }
    }
}

/* Batched variant (added for the trajectory energy, gen_cl.c; gpdm_gemm above is unchanged).
 * Batch b = get_group_id(2), X_b = X + b * sX for A, B and C:
 *
 *   C_b = alpha * op(A_b) * B_b + beta * C_b     op(A) = A (M x K, transa == 0) or A^T
 *                                                (A stored K x M, transa != 0)
 *
 * tri: 0 dense; 1 op(A) is lower triangular (its strict upper triangle must hold zeros in
 * memory: only the k-tiles up to the tile's last row are read); 2 op(A) is upper triangular
 * (zeros below the diagonal in memory: the k-tiles from the tile's first row on). lower != 0:
 * only elements with row >= column are computed and stored (tiles wholly above the
 * diagonal return at once). C is read (beta != 0) and written in place. Same tile as
 * gpdm_gemm (GEMM_TS x GEMM_TS of C per work-group of GEMM_TS x GEMM_RTS items); the tile
 * loads are spread over the whole group so that consecutive work-items read consecutive
 * addresses for either transa. Every element sums its products in k order: deterministic. */
__kernel __attribute__((reqd_work_group_size(GEMM_TS, GEMM_RTS, 1)))
void gpdm_gemm_batched(const int M, const int N, const int K, const REAL alpha,
                       __global const REAL *A, const int lda, const long sa, const int transa,
                       const int tri, __global const REAL *B, const int ldb, const long sb,
                       const REAL beta, __global REAL *C, const int ldc, const long sc,
                       const int lower)
{
    __local REAL As[GEMM_TS][GEMM_TS + 1]; /* As[k][row] */
    __local REAL Bs[GEMM_TS][GEMM_TS + 1]; /* Bs[col][k] */
    const int row = (int)get_local_id(0), col = (int)get_local_id(1);
    const int r0 = (int)get_group_id(0) * GEMM_TS, c0 = (int)get_group_id(1) * GEMM_TS;
    const size_t b = get_group_id(2);
    if (lower && r0 + GEMM_TS - 1 < c0) return; /* uniform: the whole tile is above */
    __global const REAL *Ab = A + b * (size_t)sa;
    __global const REAL *Bb = B + b * (size_t)sb;
    __global REAL *Cb = C + b * (size_t)sc;
    const int f = row + col * GEMM_TS;
    const int kbeg = tri == 2 ? r0 : 0;
    const int kend = tri == 1 ? min(K, r0 + GEMM_TS) : K;
    REAL acc[GEMM_WPT];
    for (int w = 0; w < GEMM_WPT; w++) acc[w] = (REAL)0;
    for (int t = kbeg; t < kend; t += GEMM_TS) {
        for (int w = 0; w < GEMM_WPT; w++) {
            const int e = f + w * GEMM_TS * GEMM_RTS;
            const int lo = e % GEMM_TS, hi = e / GEMM_TS;
            const int ar = transa ? hi : lo, ak = transa ? lo : hi;
            REAL a = (REAL)0;
            if (r0 + ar < M && t + ak < K)
                a = transa ? Ab[GPDM_CM(t + ak, r0 + ar, lda)] : Ab[GPDM_CM(r0 + ar, t + ak, lda)];
            As[ak][ar] = a;
            REAL bv = (REAL)0;
            if (c0 + hi < N && t + lo < K) bv = Bb[GPDM_CM(t + lo, c0 + hi, ldb)];
            Bs[hi][lo] = bv;
        }
        barrier(CLK_LOCAL_MEM_FENCE);
        for (int k = 0; k < GEMM_TS; k++) {
            const REAL av = As[k][row];
            for (int w = 0; w < GEMM_WPT; w++) acc[w] += av * Bs[col + w * GEMM_RTS][k];
        }
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    const int gr = r0 + row;
    if (gr >= M) return;
    for (int w = 0; w < GEMM_WPT; w++) {
        const int gc = c0 + col + w * GEMM_RTS;
        if (gc < N && (!lower || gr >= gc)) {
            REAL v = alpha * acc[w];
            if (beta != (REAL)0) v += beta * Cb[GPDM_CM(gr, gc, ldc)];
            Cb[GPDM_CM(gr, gc, ldc)] = v;
        }
    }
}

/* CPU-friendly variant (added for the trajectory energy; nothing above changes): explicit
 * double8 register blocks instead of local-memory tiles, because PoCL on a CPU vectorises
 * explicit vector types but not its work-item loop around an inner k loop. Work-item
 * (gi, gj, b) computes rows 8 gi .. 8 gi + 7 and columns GEMM_V8_NB gj .. + GEMM_V8_NB - 1
 * of batch b (X_b = X + b * sX):
 *
 *   C_b = alpha * A_b * B_b + beta * C_b       A M x K (no transpose), B K x N
 *
 * tri: 0 dense; 1 A lower triangular (zeros above the diagonal in memory: k only up to the
 * block's last row); 2 A upper triangular (zeros below in memory: k from the block's first
 * row). Any global size >= (ceil(M/8), ceil(N/NB), batches) and any local size work (no
 * local memory, no barriers). Every element sums its products in k order: deterministic,
 * and independent of the launch shape. */
#ifndef GEMM_V8_NB
#define GEMM_V8_NB 8
#endif
#ifndef GPDM_REAL_FLOAT
#define GEMM_REAL8 double8
#else
#define GEMM_REAL8 float8
#endif
__kernel void gpdm_gemm_v8(const int M, const int N, const int K, const REAL alpha,
                           __global const REAL *A, const int lda, const long sa, const int tri,
                           __global const REAL *B, const int ldb, const long sb,
                           const REAL beta, __global REAL *C, const int ldc, const long sc)
{
    const int i0 = (int)get_global_id(0) * 8, j0 = (int)get_global_id(1) * GEMM_V8_NB;
    const size_t b = get_global_id(2);
    if (i0 >= M || j0 >= N) return;
    __global const REAL *Ab = A + b * (size_t)sa;
    __global const REAL *Bb = B + b * (size_t)sb;
    __global REAL *Cb = C + b * (size_t)sc;
    const int kbeg = tri == 2 ? i0 : 0;
    const int kend = tri == 1 ? min(K, i0 + 8) : K;
    const int nj = min(GEMM_V8_NB, N - j0);
    __global const REAL *bc[GEMM_V8_NB];
    for (int j = 0; j < GEMM_V8_NB; j++) bc[j] = Bb + (size_t)(j0 + min(j, nj - 1)) * (size_t)ldb;
    GEMM_REAL8 acc[GEMM_V8_NB];
    for (int j = 0; j < GEMM_V8_NB; j++) acc[j] = (GEMM_REAL8)((REAL)0);
    if (i0 + 8 <= M) {
        for (int k = kbeg; k < kend; k++) {
            const GEMM_REAL8 a = vload8(0, Ab + GPDM_CM(i0, k, lda));
            for (int j = 0; j < GEMM_V8_NB; j++) acc[j] = fma(a, (GEMM_REAL8)(bc[j][k]), acc[j]);
        }
    } else {
        const int ni = M - i0;
        for (int k = kbeg; k < kend; k++) {
            REAL t[8];
            for (int r = 0; r < 8; r++) t[r] = r < ni ? Ab[GPDM_CM(i0 + r, k, lda)] : (REAL)0;
            const GEMM_REAL8 a = vload8(0, t);
            for (int j = 0; j < GEMM_V8_NB; j++) acc[j] = fma(a, (GEMM_REAL8)(bc[j][k]), acc[j]);
        }
    }
    const int ni = min(8, M - i0);
    for (int j = 0; j < nj; j++) {
        REAL t[8];
        vstore8(acc[j], 0, t);
        __global REAL *cc = Cb + GPDM_CM(i0, j0 + j, ldc);
        for (int r = 0; r < ni; r++) {
            REAL v = alpha * t[r];
            if (beta != (REAL)0) v += beta * cc[r];
            cc[r] = v;
        }
    }
}

/* CPU product with A packed (the form that reaches the dgemm rate on PoCL; nothing above
 * changes). A_b (M x K) is held in panels of 8 rows, each panel k-major, so that one k step
 * of a work-item reads 8 consecutive, aligned values:
 *
 *   A_b(i, k) = Ap[b * sa + (i / 8 * K + k) * 8 + i % 8]      (rows M .. 8 ceil(M/8) - 1 zero)
 *
 *   C_b = alpha * A_b * B_b + beta * C_b        B_b K x N column-major (ldb, batch stride sb)
 *
 * C_b is column-major (ldc, sc) when pn == 0 (lower != 0: only elements with row >= column
 * are computed and stored); when pn > 0 it is written packed like A (beta and lower unused),
 * with the N columns taken as consecutive batches of pn columns (column j: batch j / pn,
 * panel column j % pn, batch stride 8 ceil(M/8) pn): the next product can read it as its A.
 * tpn > 0 also writes C^T packed like A into Ct, the N columns as batches of tpn (column j =
 * row j % tpn of batch j / tpn's C^T, a tpn x M matrix; batch stride 8 ceil(tpn/8) M; the
 * lanes past tpn are never written, the caller zeroes them once).
 * Work-item (p, jb, b) computes rows 8p .. 8p + 7 and columns GEMM_P8_NB jb .. + NB - 1 into
 * NB double8 accumulators; the unrolled loops keep them in registers (without the unroll
 * LLVM keeps the array in memory and the kernel runs at a third of the rate). tri: 0 dense;
 * 1 A lower triangular (k < 8p + 8 only); 2 upper (k >= 8p only). Any launch shape works (no
 * local memory, no barriers); every element sums its products in k order: deterministic. */
#ifndef GEMM_P8_NB
#define GEMM_P8_NB 6
#endif
__kernel void gpdm_gemm_p8(const int M, const int N, const int K, const REAL alpha,
                           __global const REAL *Ap, const long sa, const int tri,
                           __global const REAL *B, const int ldb, const long sb,
                           const REAL beta, __global REAL *C, const int ldc, const long sc,
                           const int pn, const int lower, __global REAL *Ct, const int tpn)
{
    const int p = (int)get_global_id(0), j0 = (int)get_global_id(1) * GEMM_P8_NB;
    const int i0 = p * 8;
    const size_t b = get_global_id(2);
    if (i0 >= M || j0 >= N || (lower && j0 > i0 + 7)) return;
    __global const REAL *ap = Ap + b * (size_t)sa + (size_t)p * (size_t)K * 8;
    __global const REAL *Bb = B + b * (size_t)sb;
    const int kbeg = tri == 2 ? i0 : 0;
    const int kend = tri == 1 ? min(K, i0 + 8) : K;
    const int nj = min(GEMM_P8_NB, N - j0);
    __global const REAL *bc[GEMM_P8_NB];
    GEMM_REAL8 acc[GEMM_P8_NB];
    _Pragma("unroll") for (int j = 0; j < GEMM_P8_NB; j++)
    {
        bc[j] = Bb + (size_t)(j0 + min(j, nj - 1)) * (size_t)ldb;
        acc[j] = (GEMM_REAL8)((REAL)0);
    }
    for (int k = kbeg; k < kend; k++) {
        const GEMM_REAL8 a = vload8(k, ap);
        _Pragma("unroll") for (int j = 0; j < GEMM_P8_NB; j++)
            acc[j] = fma(a, (GEMM_REAL8)(bc[j][k]), acc[j]);
    }
    if (pn > 0) {
        const size_t pstride = (size_t)((M + 7) / 8) * (size_t)pn * 8;
        for (int j = 0; j < nj; j++) {
            const int jj = j0 + j;
            __global REAL *cc = C + b * (size_t)sc + (size_t)(jj / pn) * pstride +
                                ((size_t)p * (size_t)pn + (size_t)(jj % pn)) * 8;
            vstore8(alpha * acc[j], 0, cc);
        }
        return;
    }
    const int ni = min(8, M - i0);
    if (tpn > 0) {
        const size_t tstride = (size_t)((tpn + 7) / 8) * (size_t)M * 8;
        for (int j = 0; j < nj; j++) {
            const int jj = j0 + j, kk = jj % tpn;
            __global REAL *ct = Ct + (size_t)(jj / tpn) * tstride +
                                ((size_t)(kk / 8) * (size_t)M + (size_t)i0) * 8 + kk % 8;
            REAL t[8];
            vstore8(alpha * acc[j], 0, t);
            for (int r = 0; r < ni; r++) ct[8 * r] = t[r];
        }
    }
    __global REAL *Cb = C + b * (size_t)sc;
    for (int j = 0; j < nj; j++) {
        __global REAL *cc = Cb + GPDM_CM(i0, j0 + j, ldc);
        GEMM_REAL8 v = alpha * acc[j];
        if (ni == 8 && !lower) {
            if (beta != (REAL)0) v += beta * vload8(0, cc);
            vstore8(v, 0, cc);
        } else {
            REAL t[8];
            vstore8(v, 0, t);
            for (int r = 0; r < ni; r++)
                if (!lower || i0 + r >= j0 + j) cc[r] = beta != (REAL)0 ? t[r] + beta * cc[r] : t[r];
        }
    }
}

/* CPU-friendly transposed product (added for the trajectory energy), vectors over k:
 *
 *   C_b = alpha * A_b^T * B_b + beta * Cin_b     A K x M, B K x N (columns contiguous in k)
 *
 * Work-item (gi, gj, b) computes the GEMM_TN_R x GEMM_TN_C block at rows GEMM_TN_R gi,
 * columns GEMM_TN_C gj of batch b, with vectors of GEMM_TN_W (4 or 8) values over k; the
 * default is 4 x 4 double8 (the host sets all three; on 2 Zen cores smaller blocks that fit
 * AVX2's 16 registers - 4 x 2 or 3 x 3 double4, 2 x 2 double8 - measured no faster). lower != 0: only elements with row >= column are computed
 * and stored. Cin may be C. Each element: W partial sums over k = W l + r (r = lane), added
 * in a fixed tree, then the k tail: deterministic and independent of the launch shape. */
#ifndef GEMM_TN_R
#define GEMM_TN_R 4
#endif
#ifndef GEMM_TN_C
#define GEMM_TN_C 4
#endif
#ifndef GEMM_TN_W
#define GEMM_TN_W 8
#endif
#if GEMM_TN_W == 8
#define GEMM_TN_VT GEMM_REAL8
#define GEMM_TN_LOAD vload8
#define GEMM_TN_HSUM(a) (((a).s0 + (a).s1) + ((a).s2 + (a).s3)) + (((a).s4 + (a).s5) + ((a).s6 + (a).s7))
#elif GEMM_TN_W == 4
#ifndef GPDM_REAL_FLOAT
#define GEMM_TN_VT double4
#else
#define GEMM_TN_VT float4
#endif
#define GEMM_TN_LOAD vload4
#define GEMM_TN_HSUM(a) (((a).s0 + (a).s1) + ((a).s2 + (a).s3))
#else
#error "GEMM_TN_W must be 4 or 8"
#endif
__kernel void gpdm_gemm_v8tn(const int M, const int N, const int K, const REAL alpha,
                             __global const REAL *A, const int lda, const long sa,
                             __global const REAL *B, const int ldb, const long sb,
                             const REAL beta, __global const REAL *Cin, __global REAL *C,
                             const int ldc, const long sc, const int lower)
{
    const int i0 = (int)get_global_id(0) * GEMM_TN_R, j0 = (int)get_global_id(1) * GEMM_TN_C;
    const size_t b = get_global_id(2);
    if (i0 >= M || j0 >= N || (lower && i0 + GEMM_TN_R - 1 < j0)) return;
    __global const REAL *ai[GEMM_TN_R], *bj[GEMM_TN_C];
    _Pragma("unroll") for (int r = 0; r < GEMM_TN_R; r++)
        ai[r] = A + b * (size_t)sa + (size_t)min(i0 + r, M - 1) * (size_t)lda;
    _Pragma("unroll") for (int c = 0; c < GEMM_TN_C; c++)
        bj[c] = B + b * (size_t)sb + (size_t)min(j0 + c, N - 1) * (size_t)ldb;
    GEMM_TN_VT acc[GEMM_TN_R][GEMM_TN_C];
    _Pragma("unroll") for (int r = 0; r < GEMM_TN_R; r++)
        _Pragma("unroll") for (int c = 0; c < GEMM_TN_C; c++) acc[r][c] = (GEMM_TN_VT)((REAL)0);
    const int kw = K - K % GEMM_TN_W;
    for (int k = 0; k < kw; k += GEMM_TN_W) {
        GEMM_TN_VT av[GEMM_TN_R], bv[GEMM_TN_C];
        _Pragma("unroll") for (int r = 0; r < GEMM_TN_R; r++) av[r] = GEMM_TN_LOAD(0, ai[r] + k);
        _Pragma("unroll") for (int c = 0; c < GEMM_TN_C; c++) bv[c] = GEMM_TN_LOAD(0, bj[c] + k);
        _Pragma("unroll") for (int r = 0; r < GEMM_TN_R; r++)
            _Pragma("unroll") for (int c = 0; c < GEMM_TN_C; c++)
                acc[r][c] = fma(av[r], bv[c], acc[r][c]);
    }
    __global REAL *Cb = C + b * (size_t)sc;
    __global const REAL *Cib = Cin + b * (size_t)sc;
    for (int r = 0; r < GEMM_TN_R; r++)
        for (int c = 0; c < GEMM_TN_C; c++) {
            const int i = i0 + r, j = j0 + c;
            if (i >= M || j >= N || (lower && i < j)) continue;
            REAL s = GEMM_TN_HSUM(acc[r][c]);
            for (int k = kw; k < K; k++) s += ai[r][k] * bj[c][k];
            REAL v = alpha * s;
            if (beta != (REAL)0) v += beta * Cib[GPDM_CM(i, j, ldc)];
            Cb[GPDM_CM(i, j, ldc)] = v;
        }
}
