/* layout_study.cl: kernels of bench/bench_layout.c only (the library never builds this file).
 * Two per-chain operations of gen_energy.cl, each in several data layouts, to measure which
 * one a device (PoCL's CPU device in the first place) runs fastest:
 *   (a) Cholesky of C SPD np x np matrices S_c (lower, in place, right-looking), the solve
 *       B_c = S_c^-1 R_c with q right-hand sides, ld_c = ln|S_c| and
 *       E_c = q/2 ld_c + 1/2 sum R_c .* B_c (what gen_chol/gen_chol_v8 compute);
 *   (b) RBF kernel rows: for every new point u_cm (2q dims, cm = c np + m) against the nd
 *       training inputs U_i: k_i = a1 exp(-a2/2 |u_cm - U_i|^2), written out, and
 *       R[cm, :] = sum_i k_i A[i, :] with A nd x q (gen_rows/gen_rows_v8 without the linear
 *       term, the residual and the failure flags).
 * LS_Q = q is a compile-time define (as GEN_Q), LS_WG the work-group size of the
 * work-group form. No failure bookkeeping: a non-positive pivot gives NaN in ld and E.
 *
 * Layouts ("per chain" = as production; "interleaved" = 8 chains in the 8 lanes):
 *   per chain    S [c][j np + i] (column-major), R, B [c][i q + k], ld, E [c]
 *                Uh [cm][d], K [cm][i] (column cm contiguous), Rk [cm][k]
 *                U nd x 2q and A nd x q column-major; Up, Ap packed in 8-row panels
 *                (Up[(p 2q + d) 8 + r] = U(8p + r, d), rows past nd zero; gen_cl.c pack8)
 *   interleaved  g = c / 8, l = c % 8: S8 [g][(j np + i) 8 + l], R8, B8 [g][(i q + k) 8 + l]
 *                Uh8 [g][(m 2q + d) 8 + l], K8 [g][(m nd + i) 8 + l], Rk8 [g][(m q + k) 8 + l]
 *                (so a chain's whole per-chain block, element e, sits at [g][e 8 + l]:
 *                ls_to_il/ls_from_il convert any of them). C is a multiple of 8.
 * Kernel names: _il8 explicit REAL8 across 8 chains (one work-item per 8 chains, or per
 * 8 chains x column m); _v8 one work-item per chain/column with REAL8 over the data
 * (copies of the production gen_chol_v8/gen_rows_v8 loops); _pc1 plain scalar, one
 * work-item per chain/column, per-chain data; _il1 plain scalar, one work-item per chain
 * (or chain x column) on the interleaved data, consecutive work-items in consecutive
 * lanes (what PoCL's implicit vectorisation across work-items would need); _wg one
 * work-group per chain with barriers (the gen_chol form GPUs run). */
#ifndef LS_Q
#error "LS_Q (latent dimension) must be defined"
#endif
#define LS_Q2 (2 * LS_Q)
#ifndef LS_WG
#define LS_WG 64
#endif
#if (LS_WG & (LS_WG - 1)) != 0
#error "LS_WG must be a power of two"
#endif
#ifndef GPDM_REAL_FLOAT
#define LS_REAL8 double8
#else
#define LS_REAL8 float8
#endif

static REAL ls_hsum8(const LS_REAL8 a)
{
    return ((a.s0 + a.s1) + (a.s2 + a.s3)) + ((a.s4 + a.s5) + (a.s6 + a.s7));
}

/* y[0..n) -= a x[0..n), 8 at a time (gen_energy.cl gen_axmy). */
static void ls_axmy8(const int n, const REAL a, __global const REAL *x, __global REAL *y)
{
    int i = 0;
    for (; i + 8 <= n; i += 8) vstore8(vload8(0, y + i) - a * vload8(0, x + i), 0, y + i);
    for (; i < n; i++) y[i] -= a * x[i];
}

/* The same, one element at a time (left to the compiler's loop vectoriser). */
static void ls_axmy1(const int n, const REAL a, __global const REAL *x, __global REAL *y)
{
    for (int i = 0; i < n; i++) y[i] -= a * x[i];
}

/* ---- (a) Cholesky + solve + log-det ------------------------------------------------------ */

/* (1) one work-item per 8 chains g < G, every scalar operation of the factorisation a REAL8
 * operation over the 8 chains. */
__kernel void ls_chol_il8(const int np, const int G, __global REAL *S, __global const REAL *R,
                          __global REAL *B, __global REAL *ld, __global REAL *E)
{
    const int g = (int)get_global_id(0);
    if (g >= G) return;
    __global REAL *Sg = S + (size_t)g * np * np * 8;
    LS_REAL8 ldet = (LS_REAL8)((REAL)0);
    for (int j = 0; j < np; j++) {
        __global REAL *cj = Sg + (size_t)j * np * 8;
        const LS_REAL8 ljj = sqrt(vload8(j, cj));
        ldet += log(ljj);
        vstore8(ljj, j, cj);
        for (int i = j + 1; i < np; i++) vstore8(vload8(i, cj) / ljj, i, cj);
        for (int k = j + 1; k < np; k++) {
            const LS_REAL8 lk = vload8(k, cj);
            __global REAL *ck = Sg + (size_t)k * np * 8;
            for (int i = k; i < np; i++) vstore8(vload8(i, ck) - lk * vload8(i, cj), i, ck);
        }
    }
    __global REAL *Bg = B + (size_t)g * np * LS_Q * 8;
    __global const REAL *Rg = R + (size_t)g * np * LS_Q * 8;
    LS_REAL8 tr = (LS_REAL8)((REAL)0);
    for (int k = 0; k < LS_Q; k++) {
        for (int i = 0; i < np; i++) vstore8(vload8(i * LS_Q + k, Rg), i * LS_Q + k, Bg);
        for (int j = 0; j < np; j++) { /* L y = r, column form */
            __global const REAL *cj = Sg + (size_t)j * np * 8;
            const LS_REAL8 y = vload8(j * LS_Q + k, Bg) / vload8(j, cj);
            vstore8(y, j * LS_Q + k, Bg);
            for (int i = j + 1; i < np; i++)
                vstore8(vload8(i * LS_Q + k, Bg) - vload8(i, cj) * y, i * LS_Q + k, Bg);
        }
        for (int j = np - 1; j >= 0; j--) { /* L^T b = y, dot form */
            __global const REAL *cj = Sg + (size_t)j * np * 8;
            LS_REAL8 s = vload8(j * LS_Q + k, Bg);
            for (int i = j + 1; i < np; i++) s -= vload8(i, cj) * vload8(i * LS_Q + k, Bg);
            vstore8(s / vload8(j, cj), j * LS_Q + k, Bg);
        }
    }
    for (int i = 0; i < np * LS_Q; i++) tr += vload8(i, Rg) * vload8(i, Bg);
    vstore8((REAL)2 * ldet, g, ld);
    vstore8((REAL)0.5 * LS_Q * ((REAL)2 * ldet) + (REAL)0.5 * tr, g, E);
}

/* The per-chain solve, ld and E of chain c (shared by _v8 and _pc1: the production
 * gen_chol_v8 solve, scalar in both). */
static void ls_solve_pc(const int np, __global const REAL *Sc, __global const REAL *Rc,
                        __global REAL *Bc, const REAL ldet, __global REAL *ldc,
                        __global REAL *Ec)
{
    REAL tr = (REAL)0;
    for (int k = 0; k < LS_Q; k++) {
        for (int i = 0; i < np; i++) Bc[i * LS_Q + k] = Rc[i * LS_Q + k];
        for (int j = 0; j < np; j++) { /* L y = r, column form */
            const REAL y = Bc[j * LS_Q + k] / Sc[GPDM_CM(j, j, np)];
            Bc[j * LS_Q + k] = y;
            for (int i = j + 1; i < np; i++) Bc[i * LS_Q + k] -= Sc[GPDM_CM(i, j, np)] * y;
        }
        for (int j = np - 1; j >= 0; j--) { /* L^T b = y, dot form */
            REAL s = Bc[j * LS_Q + k];
            for (int i = j + 1; i < np; i++) s -= Sc[GPDM_CM(i, j, np)] * Bc[i * LS_Q + k];
            Bc[j * LS_Q + k] = s / Sc[GPDM_CM(j, j, np)];
        }
    }
    for (int i = 0; i < np * LS_Q; i++) tr += Rc[i] * Bc[i];
    *ldc = (REAL)2 * ldet;
    *Ec = (REAL)0.5 * LS_Q * ((REAL)2 * ldet) + (REAL)0.5 * tr;
}

/* (2) one work-item per chain c < C, REAL8 axmy down the columns (gen_chol_v8's loops). */
__kernel void ls_chol_v8(const int np, const int C, __global REAL *S, __global const REAL *R,
                         __global REAL *B, __global REAL *ld, __global REAL *E)
{
    const int c = (int)get_global_id(0);
    if (c >= C) return;
    __global REAL *Sc = S + (size_t)c * np * np;
    REAL ldet = (REAL)0;
    for (int j = 0; j < np; j++) {
        __global REAL *cj = Sc + (size_t)j * np;
        const REAL ljj = sqrt(cj[j]);
        ldet += log(ljj);
        cj[j] = ljj;
        for (int i = j + 1; i < np; i++) cj[i] /= ljj;
        for (int k = j + 1; k < np; k++)
            ls_axmy8(np - k, cj[k], cj + k, Sc + (size_t)k * np + k);
    }
    ls_solve_pc(np, Sc, R + (size_t)c * np * LS_Q, B + (size_t)c * np * LS_Q, ldet, ld + c,
                E + c);
}

/* (3) the same with a scalar axmy. */
__kernel void ls_chol_pc1(const int np, const int C, __global REAL *S, __global const REAL *R,
                          __global REAL *B, __global REAL *ld, __global REAL *E)
{
    const int c = (int)get_global_id(0);
    if (c >= C) return;
    __global REAL *Sc = S + (size_t)c * np * np;
    REAL ldet = (REAL)0;
    for (int j = 0; j < np; j++) {
        __global REAL *cj = Sc + (size_t)j * np;
        const REAL ljj = sqrt(cj[j]);
        ldet += log(ljj);
        cj[j] = ljj;
        for (int i = j + 1; i < np; i++) cj[i] /= ljj;
        for (int k = j + 1; k < np; k++)
            ls_axmy1(np - k, cj[k], cj + k, Sc + (size_t)k * np + k);
    }
    ls_solve_pc(np, Sc, R + (size_t)c * np * LS_Q, B + (size_t)c * np * LS_Q, ldet, ld + c,
                E + c);
}

/* (3i) one scalar work-item per chain c < C on the interleaved data: element e of chain c
 * at [c / 8][e 8 + c % 8]. */
__kernel void ls_chol_il1(const int np, const int C, __global REAL *S, __global const REAL *R,
                          __global REAL *B, __global REAL *ld, __global REAL *E)
{
    const int c = (int)get_global_id(0);
    if (c >= C) return;
    const int l = c & 7;
    __global REAL *Sg = S + (size_t)(c >> 3) * np * np * 8 + l;
#define LS_S(i, j) Sg[((size_t)(j) * np + (i)) * 8]
    REAL ldet = (REAL)0;
    for (int j = 0; j < np; j++) {
        const REAL ljj = sqrt(LS_S(j, j));
        ldet += log(ljj);
        LS_S(j, j) = ljj;
        for (int i = j + 1; i < np; i++) LS_S(i, j) /= ljj;
        for (int k = j + 1; k < np; k++) {
            const REAL lk = LS_S(k, j);
            for (int i = k; i < np; i++) LS_S(i, k) -= lk * LS_S(i, j);
        }
    }
    __global REAL *Bg = B + (size_t)(c >> 3) * np * LS_Q * 8 + l;
    __global const REAL *Rg = R + (size_t)(c >> 3) * np * LS_Q * 8 + l;
    REAL tr = (REAL)0;
    for (int k = 0; k < LS_Q; k++) {
        for (int i = 0; i < np; i++) Bg[(i * LS_Q + k) * 8] = Rg[(i * LS_Q + k) * 8];
        for (int j = 0; j < np; j++) {
            const REAL y = Bg[(j * LS_Q + k) * 8] / LS_S(j, j);
            Bg[(j * LS_Q + k) * 8] = y;
            for (int i = j + 1; i < np; i++) Bg[(i * LS_Q + k) * 8] -= LS_S(i, j) * y;
        }
        for (int j = np - 1; j >= 0; j--) {
            REAL s = Bg[(j * LS_Q + k) * 8];
            for (int i = j + 1; i < np; i++) s -= LS_S(i, j) * Bg[(i * LS_Q + k) * 8];
            Bg[(j * LS_Q + k) * 8] = s / LS_S(j, j);
        }
    }
#undef LS_S
    for (int i = 0; i < np * LS_Q; i++) tr += Rg[i * 8] * Bg[i * 8];
    ld[c] = (REAL)2 * ldet;
    E[c] = (REAL)0.5 * LS_Q * ((REAL)2 * ldet) + (REAL)0.5 * tr;
}

/* Sums red[lid] over the work-group (fixed tree); the total ends in red[0]. */
static void ls_reduce(__local REAL *red, const int lid)
{
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = LS_WG / 2; s > 0; s >>= 1) {
        if (lid < s) red[lid] += red[lid + s];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
}

/* (4) one work-group of LS_WG per chain, barriers between the steps (gen_chol's loops).
 * col: np REALs of local memory. */
__kernel __attribute__((reqd_work_group_size(LS_WG, 1, 1)))
void ls_chol_wg(const int np, __global REAL *S, __global const REAL *R, __global REAL *B,
                __global REAL *ld, __global REAL *E, __local REAL *col)
{
    __local REAL red[LS_WG];
    const int c = (int)get_group_id(0), lid = (int)get_local_id(0);
    __global REAL *Sc = S + (size_t)c * np * np;
    REAL ldet = (REAL)0;
    for (int j = 0; j < np; j++) {
        const REAL ljj = sqrt(Sc[GPDM_CM(j, j, np)]); /* the same for every work-item */
        ldet += log(ljj);
        for (int i = j + 1 + lid; i < np; i += LS_WG) {
            const REAL l = Sc[GPDM_CM(i, j, np)] / ljj;
            col[i] = l;
            Sc[GPDM_CM(i, j, np)] = l;
        }
        barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
        if (lid == 0) Sc[GPDM_CM(j, j, np)] = ljj;
        for (int i = j + 1 + lid; i < np; i += LS_WG) {
            const REAL li = col[i];
            for (int k = j + 1; k <= i; k++) Sc[GPDM_CM(i, k, np)] -= li * col[k];
        }
        barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
    }
    __global REAL *Bc = B + (size_t)c * np * LS_Q;
    __global const REAL *Rc = R + (size_t)c * np * LS_Q;
    for (int k = lid; k < LS_Q; k += LS_WG) {
        for (int i = 0; i < np; i++) Bc[i * LS_Q + k] = Rc[i * LS_Q + k];
        for (int j = 0; j < np; j++) {
            const REAL y = Bc[j * LS_Q + k] / Sc[GPDM_CM(j, j, np)];
            Bc[j * LS_Q + k] = y;
            for (int i = j + 1; i < np; i++) Bc[i * LS_Q + k] -= Sc[GPDM_CM(i, j, np)] * y;
        }
        for (int j = np - 1; j >= 0; j--) {
            REAL s = Bc[j * LS_Q + k];
            for (int i = j + 1; i < np; i++) s -= Sc[GPDM_CM(i, j, np)] * Bc[i * LS_Q + k];
            Bc[j * LS_Q + k] = s / Sc[GPDM_CM(j, j, np)];
        }
    }
    barrier(CLK_GLOBAL_MEM_FENCE);
    REAL tr = (REAL)0;
    for (int i = lid; i < np * LS_Q; i += LS_WG) tr += Rc[i] * Bc[i];
    red[lid] = tr;
    ls_reduce(red, lid);
    if (lid == 0) {
        ld[c] = (REAL)2 * ldet;
        E[c] = (REAL)0.5 * LS_Q * ((REAL)2 * ldet) + (REAL)0.5 * red[0];
    }
}

/* ---- (b) RBF kernel rows and their product with A ---------------------------------------- */

/* (1) one work-item per (8 chains g, column m), gm = g np + m < GM: the 8 chains' points in
 * the lanes, every training input a broadcast scalar. */
__kernel void ls_rows_il8(const int nd, const int GM, __global const REAL *U,
                          __global const REAL *A, __global const REAL *Uh, const REAL a1,
                          const REAL ha2, __global REAL *K, __global REAL *Rk)
{
    const int gm = (int)get_global_id(0);
    if (gm >= GM) return;
    LS_REAL8 u[LS_Q2], acc[LS_Q];
    _Pragma("unroll") for (int d = 0; d < LS_Q2; d++) u[d] = vload8((size_t)gm * LS_Q2 + d, Uh);
    _Pragma("unroll") for (int k = 0; k < LS_Q; k++) acc[k] = (LS_REAL8)((REAL)0);
    __global REAL *kg = K + (size_t)gm * nd * 8;
    for (int i = 0; i < nd; i++) {
        LS_REAL8 r2 = (LS_REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < LS_Q2; d++)
        {
            const LS_REAL8 df = U[GPDM_CM(i, d, nd)] - u[d];
            r2 += df * df;
        }
        const LS_REAL8 k = a1 * exp(-ha2 * r2);
        vstore8(k, i, kg);
        _Pragma("unroll") for (int q = 0; q < LS_Q; q++) acc[q] += k * A[GPDM_CM(i, q, nd)];
    }
    _Pragma("unroll") for (int k = 0; k < LS_Q; k++) vstore8(acc[k], (size_t)gm * LS_Q + k, Rk);
}

/* The n < 8 leading elements of p, zeros after (gen_energy.cl gen_load8/gen_store8). */
static void ls_store8(const LS_REAL8 v, __global REAL *p, const int n)
{
    if (n >= 8) {
        vstore8(v, 0, p);
        return;
    }
    REAL t[8];
    vstore8(v, 0, t);
    for (int r = 0; r < n; r++) p[r] = t[r];
}

/* (2) one work-item per column cm < CM, REAL8 over 8 training pairs of the packed Up, Ap
 * (gen_rows_v8's loops). */
__kernel void ls_rows_v8(const int nd, const int CM, __global const REAL *Up,
                         __global const REAL *Ap, __global const REAL *Uh, const REAL a1,
                         const REAL ha2, __global REAL *K, __global REAL *Rk)
{
    const int cm = (int)get_global_id(0);
    if (cm >= CM) return;
    REAL u[LS_Q2];
    LS_REAL8 acc[LS_Q];
    _Pragma("unroll") for (int d = 0; d < LS_Q2; d++) u[d] = Uh[(size_t)cm * LS_Q2 + d];
    _Pragma("unroll") for (int k = 0; k < LS_Q; k++) acc[k] = (LS_REAL8)((REAL)0);
    __global REAL *kc = K + (size_t)cm * (size_t)nd;
    const int P = (nd + 7) / 8;
    for (int p = 0; p < P; p++) {
        LS_REAL8 r2 = (LS_REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < LS_Q2; d++)
        {
            const LS_REAL8 df = vload8((size_t)p * LS_Q2 + d, Up) - u[d];
            r2 += df * df;
        }
        const LS_REAL8 k = a1 * exp(-ha2 * r2);
        _Pragma("unroll") for (int q = 0; q < LS_Q; q++)
            acc[q] += k * vload8((size_t)p * LS_Q + q, Ap);
        ls_store8(k, kc + 8 * p, nd - 8 * p);
    }
    for (int k = 0; k < LS_Q; k++) Rk[(size_t)cm * LS_Q + k] = ls_hsum8(acc[k]);
}

/* (3) one scalar work-item per column cm < CM, column-major U and A. */
__kernel void ls_rows_pc1(const int nd, const int CM, __global const REAL *U,
                          __global const REAL *A, __global const REAL *Uh, const REAL a1,
                          const REAL ha2, __global REAL *K, __global REAL *Rk)
{
    const int cm = (int)get_global_id(0);
    if (cm >= CM) return;
    REAL u[LS_Q2], acc[LS_Q];
    _Pragma("unroll") for (int d = 0; d < LS_Q2; d++) u[d] = Uh[(size_t)cm * LS_Q2 + d];
    _Pragma("unroll") for (int k = 0; k < LS_Q; k++) acc[k] = (REAL)0;
    __global REAL *kc = K + (size_t)cm * (size_t)nd;
    for (int i = 0; i < nd; i++) {
        REAL r2 = (REAL)0;
        _Pragma("unroll") for (int d = 0; d < LS_Q2; d++)
        {
            const REAL df = U[GPDM_CM(i, d, nd)] - u[d];
            r2 += df * df;
        }
        const REAL k = a1 * exp(-ha2 * r2);
        kc[i] = k;
        _Pragma("unroll") for (int q = 0; q < LS_Q; q++) acc[q] += k * A[GPDM_CM(i, q, nd)];
    }
    for (int k = 0; k < LS_Q; k++) Rk[(size_t)cm * LS_Q + k] = acc[k];
}

/* (3i) one scalar work-item per (chain, column) on the interleaved data: w = gm 8 + l,
 * w < 8 GM, lane l = chain % 8. */
__kernel void ls_rows_il1(const int nd, const int GM, __global const REAL *U,
                          __global const REAL *A, __global const REAL *Uh, const REAL a1,
                          const REAL ha2, __global REAL *K, __global REAL *Rk)
{
    const int w = (int)get_global_id(0);
    if (w >= 8 * GM) return;
    const int gm = w >> 3, l = w & 7;
    REAL u[LS_Q2], acc[LS_Q];
    _Pragma("unroll") for (int d = 0; d < LS_Q2; d++) u[d] = Uh[((size_t)gm * LS_Q2 + d) * 8 + l];
    _Pragma("unroll") for (int k = 0; k < LS_Q; k++) acc[k] = (REAL)0;
    __global REAL *kg = K + (size_t)gm * nd * 8 + l;
    for (int i = 0; i < nd; i++) {
        REAL r2 = (REAL)0;
        _Pragma("unroll") for (int d = 0; d < LS_Q2; d++)
        {
            const REAL df = U[GPDM_CM(i, d, nd)] - u[d];
            r2 += df * df;
        }
        const REAL k = a1 * exp(-ha2 * r2);
        kg[(size_t)i * 8] = k;
        _Pragma("unroll") for (int q = 0; q < LS_Q; q++) acc[q] += k * A[GPDM_CM(i, q, nd)];
    }
    for (int k = 0; k < LS_Q; k++) Rk[((size_t)gm * LS_Q + k) * 8 + l] = acc[k];
}

/* ---- layout conversion ------------------------------------------------------------------- */

/* Per chain [c][e] (e < En) -> interleaved [c / 8][e 8 + c % 8]: one work-item per block of
 * 8 elements x 8 chains (eb < ceil(En / 8), g < C / 8; 2-D NDRange): 8 REAL8 loads of 8
 * contiguous elements, an in-register 8 x 8 transpose, 8 REAL8 stores of 8 contiguous
 * lanes; a last partial block (En % 8 elements) element by element. ls_from_il is the
 * inverse. */
#define LS_COL(r) (LS_REAL8)(v0.s##r, v1.s##r, v2.s##r, v3.s##r, v4.s##r, v5.s##r, v6.s##r, v7.s##r)
#define LS_T8(st, d)                                                                         \
    do {                                                                                     \
        st(LS_COL(0), 0, d); st(LS_COL(1), 1, d); st(LS_COL(2), 2, d); st(LS_COL(3), 3, d);  \
        st(LS_COL(4), 4, d); st(LS_COL(5), 5, d); st(LS_COL(6), 6, d); st(LS_COL(7), 7, d);  \
    } while (0)

__kernel void ls_to_il(const int En, const int G, __global const REAL *src, __global REAL *dst)
{
    const int eb = (int)get_global_id(0), g = (int)get_global_id(1);
    if (8 * eb >= En || g >= G) return;
    const int e0 = 8 * eb;
    __global const REAL *s = src + (size_t)g * 8 * En + e0;
    __global REAL *d = dst + ((size_t)g * En + e0) * 8;
    if (En - e0 < 8) {
        for (int r = 0; r < En - e0; r++)
            for (int l = 0; l < 8; l++) d[r * 8 + l] = s[(size_t)l * En + r];
        return;
    }
    const LS_REAL8 v0 = vload8(0, s), v1 = vload8(0, s + En), v2 = vload8(0, s + 2 * (size_t)En),
                   v3 = vload8(0, s + 3 * (size_t)En), v4 = vload8(0, s + 4 * (size_t)En),
                   v5 = vload8(0, s + 5 * (size_t)En), v6 = vload8(0, s + 6 * (size_t)En),
                   v7 = vload8(0, s + 7 * (size_t)En);
    LS_T8(vstore8, d);
}

/* vstore8 at row r of an element-major block, and at lane l of a chain-major one. */
#define LS_ST_CM(v, l, d) vstore8((v), 0, (d) + (size_t)(l) * En)

__kernel void ls_from_il(const int En, const int G, __global const REAL *src,
                         __global REAL *dst)
{
    const int eb = (int)get_global_id(0), g = (int)get_global_id(1);
    if (8 * eb >= En || g >= G) return;
    const int e0 = 8 * eb;
    __global const REAL *s = src + ((size_t)g * En + e0) * 8;
    __global REAL *d = dst + (size_t)g * 8 * En + e0;
    if (En - e0 < 8) {
        for (int r = 0; r < En - e0; r++)
            for (int l = 0; l < 8; l++) d[(size_t)l * En + r] = s[r * 8 + l];
        return;
    }
    const LS_REAL8 v0 = vload8(0, s), v1 = vload8(1, s), v2 = vload8(2, s), v3 = vload8(3, s),
                   v4 = vload8(4, s), v5 = vload8(5, s), v6 = vload8(6, s), v7 = vload8(7, s);
    LS_T8(LS_ST_CM, d);
}
