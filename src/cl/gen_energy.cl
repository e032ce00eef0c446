/* gen_energy.cl: the GPDM trajectory energy E and dE/dx for C chains at once (spec section 3,
 * the same maths as the reference src/host/gen/gen_dyn.c; host side in src/host/cl/gen_cl.c). The
 * dense products (V = L^-1 K_*, P = L^-T V, S = K_** - V^T V, H = -2 P G) are gemm.cl's
 * kernels; this file has everything else.
 *
 * Sizes: nd training pairs, np = T - 2 new pairs per chain, CM = C np columns. GEN_Q = q is a
 * compile-time define (the program is built per q), GEN_Q2 = 2q.
 *
 * Layouts (all column-major as on the host; "column cm" = pair m of chain c, cm = c np + m):
 *   x      C x n, n = np q: x[c n + (t-2) q + k] = coordinate k of frame t (t = 2..T-1)
 *   starts C x 2 x q: frames 0 and 1 of each chain
 *   U      nd x 2q training inputs, A nd x q = K_X^-1 X_out
 *   Uh     CM x 2q (u^ of column cm contiguous: [x_{m+1}; x_m])
 *   B1     nd x CM: K_* (column cm contiguous), later P = K_X^-1 K_*
 *   B2     nd x CM: V = L^-1 K_*, later H = -2 P G (joint)
 *   Kr     nd x CM: the RBF part of K_*
 *   R, Bt  CM x q (row cm contiguous): residual and Beta = dE/dR
 *   S, W   C x (np x np): per chain K_** -> S -> L (lower) -> G = dE/dS (full); W = L^-1
 *   Ep     CM: energy terms (markov: one per pair; joint: E at m = 0, zeros after)
 *   gd     CM: markov diag(G)     dU CM x 2q: dE/du^     fail C: chain cannot be evaluated
 *
 * Every kernel bounds-checks its indices (the host rounds global sizes up to the work-group
 * size); kernels with barriers return only uniformly (per work-group decisions). Reductions
 * are fixed trees in local memory, so results are deterministic run to run. A failed chain
 * only ever touches its own columns; gen_assemble writes E = +INF and a zero gradient. */
#ifndef GEN_Q
#error "GEN_Q (latent dimension) must be defined"
#endif
#define GEN_Q2 (2 * GEN_Q)
#ifndef GEN_WG
#define GEN_WG 64
#endif
#if (GEN_WG & (GEN_WG - 1)) != 0
#error "GEN_WG must be a power of two"
#endif

/* Sums red[lid * nv + v] over the work-group for v < nv (tree, fixed order); the total
 * ends in red[v]. Must be called by every work-item of the group. */
static void gen_reduce(__local REAL *red, const int nv, const int lid)
{
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = GEN_WG / 2; s > 0; s >>= 1) {
        if (lid < s)
            for (int v = 0; v < nv; v++) red[lid * nv + v] += red[(lid + s) * nv + v];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
}

#ifndef GPDM_REAL_FLOAT
#define GEN_REAL8 double8
#else
#define GEN_REAL8 float8
#endif
static REAL gen_hsum8(const GEN_REAL8 a)
{
    return ((a.s0 + a.s1) + (a.s2 + a.s3)) + ((a.s4 + a.s5) + (a.s6 + a.s7));
}

/* y[0..n) -= a x[0..n), 8 at a time (PoCL's CPU device vectorises REAL8, not this loop). */
static void gen_axmy(const int n, const REAL a, __global const REAL *x, __global REAL *y)
{
    int i = 0;
    for (; i + 8 <= n; i += 8) vstore8(vload8(0, y + i) - a * vload8(0, x + i), 0, y + i);
    for (; i < n; i++) y[i] -= a * x[i];
}

/* sum x[i] y[i], i < n: eight lane sums, a fixed tree, then the tail (deterministic). */
static REAL gen_dot(const int n, __global const REAL *x, __global const REAL *y)
{
    GEN_REAL8 acc = (GEN_REAL8)((REAL)0);
    int i = 0;
    for (; i + 8 <= n; i += 8) acc += vload8(0, x + i) * vload8(0, y + i);
    REAL s = gen_hsum8(acc);
    for (; i < n; i++) s += x[i] * y[i];
    return s;
}

/* One work-item per chain: the new inputs u^ and the finiteness check of x. */
__kernel void gen_gather(const int C, const int np, __global const REAL *x,
                         __global const REAL *starts, __global REAL *Uh,
                         __global int *fail)
{
    const int c = (int)get_global_id(0);
    if (c >= C) return;
    const int n = np * GEN_Q;
    __global const REAL *xc = x + (size_t)c * (size_t)n;
    __global const REAL *s0 = starts + (size_t)c * GEN_Q2;
    int ok = 1;
    for (int i = 0; i < n; i++) ok &= isfinite(xc[i]) ? 1 : 0;
    fail[c] = !ok;
    __global REAL *u = Uh + (size_t)c * (size_t)np * GEN_Q2;
    for (int m = 0; m < np; m++) {
        /* frame t: t < 2 from starts, else x; pair m has input [x_{m+1}; x_m] */
        __global const REAL *f1 = m + 1 < 2 ? s0 + (m + 1) * GEN_Q : xc + (m - 1) * GEN_Q;
        __global const REAL *f0 = m < 2 ? s0 + m * GEN_Q : xc + (m - 2) * GEN_Q;
        for (int k = 0; k < GEN_Q; k++) {
            u[(size_t)m * GEN_Q2 + k] = f1[k];
            u[(size_t)m * GEN_Q2 + GEN_Q + k] = f0[k];
        }
    }
}

/* One work-group per column cm: K_*[:, cm] (and its RBF part) against every training
 * input, and R[cm, :] = x^_{m+2} - K_*[:, cm]^T A (reduced over the group). ha2 = a2 / 2.
 * A failed chain gets zeros (as the reference). */
__kernel __attribute__((reqd_work_group_size(GEN_WG, 1, 1)))
void gen_rows(const int nd, const int np, __global const REAL *U, __global const REAL *A,
              __global const REAL *Uh, __global const REAL *x, __global const int *fail,
              const REAL a1, const REAL ha2, const REAL a3, __global REAL *Ks,
              __global REAL *Kr, __global REAL *R)
{
    __local REAL red[GEN_WG * GEN_Q];
    const int cm = (int)get_group_id(0), lid = (int)get_local_id(0);
    const int c = cm / np, m = cm - c * np;
    const int bad = fail[c];
    REAL u[GEN_Q2], acc[GEN_Q];
    for (int d = 0; d < GEN_Q2; d++) u[d] = Uh[(size_t)cm * GEN_Q2 + d];
    for (int k = 0; k < GEN_Q; k++) acc[k] = (REAL)0;
    __global REAL *ks = Ks + (size_t)cm * (size_t)nd, *kr = Kr + (size_t)cm * (size_t)nd;
    for (int i = lid; i < nd; i += GEN_WG) {
        REAL r2 = (REAL)0, dot = (REAL)0;
        for (int d = 0; d < GEN_Q2; d++) {
            const REAL ui = U[GPDM_CM(i, d, nd)], df = ui - u[d];
            r2 += df * df;
            dot += ui * u[d];
        }
        REAL k = a1 * exp(-ha2 * r2), kv = k + a3 * dot;
        if (bad) k = kv = (REAL)0;
        kr[i] = k;
        ks[i] = kv;
        for (int q = 0; q < GEN_Q; q++) acc[q] += kv * A[GPDM_CM(i, q, nd)];
    }
    for (int q = 0; q < GEN_Q; q++) red[lid * GEN_Q + q] = acc[q];
    gen_reduce(red, GEN_Q, lid);
    for (int k = lid; k < GEN_Q; k += GEN_WG) {
        const REAL xo = x[(size_t)c * (size_t)np * GEN_Q + (size_t)m * GEN_Q + k];
        R[(size_t)cm * GEN_Q + k] = bad ? (REAL)0 : xo - red[k];
    }
}

/* Joint form: the lower triangle of K_** per chain into S; 2-D NDRange (np*np, C). */
__kernel void gen_kss(const int C, const int np, __global const REAL *Uh, const REAL a1,
                      const REAL a2, const REAL a3, const REAL noise, __global REAL *S)
{
    const int idx = (int)get_global_id(0), c = (int)get_global_id(1);
    if (idx >= np * np || c >= C) return;
    const int j = idx / np, i = idx - j * np;
    if (i < j) return;
    __global const REAL *ui = Uh + ((size_t)c * np + i) * GEN_Q2;
    __global const REAL *uj = Uh + ((size_t)c * np + j) * GEN_Q2;
    REAL r2 = (REAL)0, dot = (REAL)0;
    for (int d = 0; d < GEN_Q2; d++) {
        r2 += (ui[d] - uj[d]) * (ui[d] - uj[d]);
        dot += ui[d] * uj[d];
    }
    S[(size_t)c * np * np + GPDM_CM(i, j, np)] =
        a1 * exp(-(REAL)0.5 * a2 * r2) + a3 * dot + (i == j ? noise : (REAL)0);
}

/* gen_kss for a CPU device: work-item (j, c) fills column j of chain c's lower triangle,
 * rows i >= j, 8 rows at a time (exp on REAL8), and both triangles of the RBF part into Kq
 * (C x np x np) for gen_contract_v8, which then needs no exp of its own. */
__kernel void gen_kss_v8(const int C, const int np, __global const REAL *Uh, const REAL a1,
                         const REAL a2, const REAL a3, const REAL noise, __global REAL *S,
                         __global REAL *Kq)
{
    const int j = (int)get_global_id(0), c = (int)get_global_id(1);
    if (j >= np || c >= C) return;
    __global const REAL *uc = Uh + (size_t)c * np * GEN_Q2;
    __global REAL *sc = S + (size_t)c * np * np + (size_t)j * np;
    REAL uj[GEN_Q2];
    _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++) uj[d] = uc[(size_t)j * GEN_Q2 + d];
    for (int i0 = j; i0 < np; i0 += 8) {
        const int n = min(8, np - i0);
        REAL ud[GEN_Q2][8];
        for (int r = 0; r < 8; r++)
            for (int d = 0; d < GEN_Q2; d++)
                ud[d][r] = r < n ? uc[(size_t)(i0 + r) * GEN_Q2 + d] : uj[d];
        GEN_REAL8 r2 = (GEN_REAL8)((REAL)0), dot = (GEN_REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++)
        {
            const GEN_REAL8 ui = vload8(0, ud[d]), df = ui - uj[d];
            r2 += df * df;
            dot += ui * uj[d];
        }
        const GEN_REAL8 kr = a1 * exp((REAL)-0.5 * a2 * r2);
        GEN_REAL8 v = kr + a3 * dot;
        if (i0 == j) v.s0 += noise;
        REAL t[8], tk[8];
        vstore8(v, 0, t);
        vstore8(kr, 0, tk);
        __global REAL *kq = Kq + (size_t)c * np * np;
        for (int r = 0; r < n; r++) {
            sc[i0 + r] = t[r];
            kq[GPDM_CM(i0 + r, j, np)] = tk[r];
            kq[GPDM_CM(j, i0 + r, np)] = tk[r];
        }
    }
}

/* Column k of Beta = S^-1 R for one chain from S's Cholesky factor L (lower, in Sc): b = r,
 * L y = b (column form), L^T b = y (dot form). Rc, Bc: np x q row-major. */
static void gen_chol_solve(const int np, __global const REAL *Sc, __global const REAL *Rc,
                           __global REAL *Bc, const int k)
{
    for (int i = 0; i < np; i++) Bc[i * GEN_Q + k] = Rc[i * GEN_Q + k];
    for (int j = 0; j < np; j++) { /* L y = r, column form */
        const REAL y = Bc[j * GEN_Q + k] / Sc[GPDM_CM(j, j, np)];
        Bc[j * GEN_Q + k] = y;
        for (int i = j + 1; i < np; i++) Bc[i * GEN_Q + k] -= Sc[GPDM_CM(i, j, np)] * y;
    }
    for (int j = np - 1; j >= 0; j--) { /* L^T b = y, dot form */
        REAL s = Bc[j * GEN_Q + k];
        for (int i = j + 1; i < np; i++) s -= Sc[GPDM_CM(i, j, np)] * Bc[i * GEN_Q + k];
        Bc[j * GEN_Q + k] = s / Sc[GPDM_CM(j, j, np)];
    }
}

/* Joint form, one work-group per chain: Cholesky of S (lower, in place, no jitter; a
 * non-positive or non-finite pivot fails the chain), Beta = S^-1 R (work-items k < q each
 * solve one column), E = q/2 ln|S| + 1/2 sum R .* Beta into Ep[c np] (zeros at the other
 * pairs). col: np doubles of local memory. */
__kernel __attribute__((reqd_work_group_size(GEN_WG, 1, 1)))
void gen_chol(const int np, __global REAL *S, __global const REAL *R, __global int *fail,
              __global REAL *Bt, __global REAL *Ep, __local REAL *col)
{
    __local REAL red[GEN_WG];
    const int c = (int)get_group_id(0), lid = (int)get_local_id(0);
    __global REAL *Sc = S + (size_t)c * np * np;
    __global REAL *Ec = Ep + (size_t)c * np;
    for (int m = lid; m < np; m += GEN_WG) Ec[m] = (REAL)0;
    if (fail[c]) {
        if (lid == 0) Ec[0] = INFINITY;
        return; /* uniform */
    }
    REAL ldet = (REAL)0;
    int ok = 1;
    for (int j = 0; j < np; j++) {
        const REAL d = Sc[GPDM_CM(j, j, np)]; /* the same value for every work-item */
        if (!(d > (REAL)0) || !isfinite(d)) {
            ok = 0;
            break; /* uniform */
        }
        const REAL ljj = sqrt(d);
        ldet += log(ljj);
        for (int i = j + 1 + lid; i < np; i += GEN_WG) {
            const REAL l = Sc[GPDM_CM(i, j, np)] / ljj;
            col[i] = l;
            Sc[GPDM_CM(i, j, np)] = l;
        }
        barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
        if (lid == 0) Sc[GPDM_CM(j, j, np)] = ljj;
        for (int i = j + 1 + lid; i < np; i += GEN_WG) {
            const REAL li = col[i];
            for (int k = j + 1; k <= i; k++) Sc[GPDM_CM(i, k, np)] -= li * col[k];
        }
        barrier(CLK_LOCAL_MEM_FENCE | CLK_GLOBAL_MEM_FENCE);
    }
    if (!ok) {
        if (lid == 0) {
            fail[c] = 1;
            Ec[0] = INFINITY;
        }
        return; /* uniform */
    }
    __global REAL *Bc = Bt + (size_t)c * np * GEN_Q;
    __global const REAL *Rc = R + (size_t)c * np * GEN_Q;
    for (int k = lid; k < GEN_Q; k += GEN_WG) gen_chol_solve(np, Sc, Rc, Bc, k);
    barrier(CLK_GLOBAL_MEM_FENCE);
    REAL tr = (REAL)0;
    for (int i = lid; i < np * GEN_Q; i += GEN_WG) tr += Rc[i] * Bc[i];
    red[lid] = tr;
    gen_reduce(red, 1, lid);
    if (lid == 0) {
        const REAL e = (REAL)0.5 * GEN_Q * ((REAL)2 * ldet) + (REAL)0.5 * red[0];
        Ec[0] = isfinite(e) ? e : INFINITY;
        if (!isfinite(e)) fail[c] = 1;
    }
}

/* gen_chol for a CPU device: one work-item per chain c < C, the same factorisation in
 * right-looking column form (each update a contiguous REAL8 axmy down a column). */
__kernel void gen_chol_v8(const int np, const int C, __global REAL *S, __global const REAL *R,
                          __global int *fail, __global REAL *Bt, __global REAL *Ep,
                          __global REAL *W)
{
    const int c = (int)get_global_id(0);
    if (c >= C) return;
    __global REAL *Sc = S + (size_t)c * np * np;
    __global REAL *Ec = Ep + (size_t)c * np;
    for (int m = 0; m < np; m++) Ec[m] = (REAL)0;
    if (fail[c]) {
        Ec[0] = INFINITY;
        return;
    }
    REAL ldet = (REAL)0;
    for (int j = 0; j < np; j++) {
        __global REAL *cj = Sc + (size_t)j * np;
        const REAL d = cj[j];
        if (!(d > (REAL)0) || !isfinite(d)) {
            fail[c] = 1;
            Ec[0] = INFINITY;
            return;
        }
        const REAL ljj = sqrt(d);
        ldet += log(ljj);
        cj[j] = ljj;
        for (int i = j + 1; i < np; i++) cj[i] /= ljj;
        for (int k = j + 1; k < np; k++)
            gen_axmy(np - k, cj[k], cj + k, Sc + (size_t)k * np + k);
    }
    __global REAL *Bc = Bt + (size_t)c * np * GEN_Q;
    __global const REAL *Rc = R + (size_t)c * np * GEN_Q;
    REAL tr = (REAL)0;
    /* the solves on one contiguous column at a time (chain c's W, overwritten later by
     * gen_trinv, is the scratch): both substitutions then run on REAL8 */
    __global REAL *w = W + (size_t)c * np * np;
    for (int k = 0; k < GEN_Q; k++) {
        for (int i = 0; i < np; i++) w[i] = Rc[i * GEN_Q + k];
        for (int j = 0; j < np; j++) { /* L y = r, column form */
            __global const REAL *lj = Sc + (size_t)j * np;
            const REAL y = w[j] / lj[j];
            w[j] = y;
            gen_axmy(np - j - 1, y, lj + j + 1, w + j + 1);
        }
        for (int j = np - 1; j >= 0; j--) { /* L^T b = y, dot form */
            __global const REAL *lj = Sc + (size_t)j * np;
            w[j] = (w[j] - gen_dot(np - j - 1, lj + j + 1, w + j + 1)) / lj[j];
        }
        for (int i = 0; i < np; i++) Bc[i * GEN_Q + k] = w[i];
    }
    for (int i = 0; i < np * GEN_Q; i++) tr += Rc[i] * Bc[i];
    const REAL e = (REAL)0.5 * GEN_Q * ((REAL)2 * ldet) + (REAL)0.5 * tr;
    Ec[0] = isfinite(e) ? e : INFINITY;
    if (!isfinite(e)) fail[c] = 1;
}

/* Joint form: W = L^-1 per chain, one work-item per (column j, chain c): column j of L^-1
 * by forward substitution (axpy form, contiguous in memory). */
__kernel void gen_trinv(const int C, const int np, __global const REAL *S,
                        __global const int *fail, __global REAL *W)
{
    const int j = (int)get_global_id(0), c = (int)get_global_id(1);
    if (j >= np || c >= C || fail[c]) return;
    __global const REAL *L = S + (size_t)c * np * np;
    __global REAL *w = W + (size_t)c * np * np + (size_t)j * np;
    for (int i = j; i < np; i++) w[i] = i == j ? (REAL)1 : (REAL)0;
    for (int k = j; k < np; k++) {
        const REAL xk = w[k] / L[GPDM_CM(k, k, np)];
        w[k] = xk;
        gen_axmy(np - k - 1, xk, L + (size_t)k * np + k + 1, w + k + 1);
    }
}

/* Joint form: G = q/2 S^-1 - 1/2 Beta Beta^T (both triangles, into S), S^-1 = W^T W with
 * W = L^-1 lower; one work-item per (i >= j, chain). */
__kernel void gen_ginv(const int C, const int np, __global const REAL *W,
                       __global const REAL *Bt, __global const int *fail, __global REAL *S)
{
    const int idx = (int)get_global_id(0), c = (int)get_global_id(1);
    if (idx >= np * np || c >= C || fail[c]) return;
    const int j = idx / np, i = idx - j * np;
    if (i < j) return;
    __global const REAL *Wc = W + (size_t)c * np * np;
    const REAL g = gen_dot(np - i, Wc + GPDM_CM(i, i, np), Wc + GPDM_CM(i, j, np));
    __global const REAL *bi = Bt + ((size_t)c * np + i) * GEN_Q;
    __global const REAL *bj = Bt + ((size_t)c * np + j) * GEN_Q;
    REAL bb = (REAL)0;
    for (int l = 0; l < GEN_Q; l++) bb += bi[l] * bj[l];
    const REAL v = (REAL)0.5 * GEN_Q * g - (REAL)0.5 * bb;
    __global REAL *Sc = S + (size_t)c * np * np;
    Sc[GPDM_CM(i, j, np)] = v;
    Sc[GPDM_CM(j, i, np)] = v;
}

/* gen_ginv for a CPU device: work-item (j, c) fills column j (rows i >= j, and the mirror
 * row) of chain c's G; the same dots as gen_ginv, fewer work-items. */
__kernel void gen_ginv_v8(const int C, const int np, __global const REAL *W,
                          __global const REAL *Bt, __global const int *fail, __global REAL *S)
{
    const int j = (int)get_global_id(0), c = (int)get_global_id(1);
    if (j >= np || c >= C || fail[c]) return;
    __global const REAL *Wc = W + (size_t)c * np * np;
    __global const REAL *bj = Bt + ((size_t)c * np + j) * GEN_Q;
    __global REAL *Sc = S + (size_t)c * np * np;
    for (int i = j; i < np; i++) {
        const REAL g = gen_dot(np - i, Wc + GPDM_CM(i, i, np), Wc + GPDM_CM(i, j, np));
        __global const REAL *bi = Bt + ((size_t)c * np + i) * GEN_Q;
        REAL bb = (REAL)0;
        for (int l = 0; l < GEN_Q; l++) bb += bi[l] * bj[l];
        const REAL v = (REAL)0.5 * GEN_Q * g - (REAL)0.5 * bb;
        Sc[GPDM_CM(i, j, np)] = v;
        Sc[GPDM_CM(j, i, np)] = v;
    }
}

/* Markov form, one work-group per column cm: S_mm = k(u, u) - |V[:, cm]|^2 (reduced), the pair's
 * energy term into Ep[cm] (+INF if S_mm is not > 0), Beta = R / S_mm, gd = diag(G). */
__kernel __attribute__((reqd_work_group_size(GEN_WG, 1, 1)))
void gen_markov(const int nd, const int np, __global const REAL *V,
                __global const REAL *Uh, __global const REAL *R, const REAL a1,
                const REAL a3, const REAL noise, __global REAL *Bt, __global REAL *gd,
                __global REAL *Ep)
{
    (void)np; /* unused: the column kernels' (nd, np, ...) head, which gen_cl.c sets */
    __local REAL red[GEN_WG];
    const int cm = (int)get_group_id(0), lid = (int)get_local_id(0);
    __global const REAL *v = V + (size_t)cm * nd;
    REAL dot = (REAL)0;
    for (int i = lid; i < nd; i += GEN_WG) dot += v[i] * v[i];
    red[lid] = dot;
    gen_reduce(red, 1, lid);
    if (lid != 0) return;
    REAL uu = (REAL)0;
    for (int d = 0; d < GEN_Q2; d++) uu += Uh[(size_t)cm * GEN_Q2 + d] * Uh[(size_t)cm * GEN_Q2 + d];
    const REAL s = a1 + a3 * uu + noise - red[0];
    if (!(s > (REAL)0) || !isfinite(s)) {
        Ep[cm] = INFINITY;
        gd[cm] = (REAL)0;
        for (int k = 0; k < GEN_Q; k++) Bt[(size_t)cm * GEN_Q + k] = (REAL)0;
        return;
    }
    REAL r2 = (REAL)0;
    for (int k = 0; k < GEN_Q; k++) r2 += R[(size_t)cm * GEN_Q + k] * R[(size_t)cm * GEN_Q + k];
    Ep[cm] = (REAL)0.5 * GEN_Q * log(s) + (REAL)0.5 * r2 / s;
    for (int k = 0; k < GEN_Q; k++) Bt[(size_t)cm * GEN_Q + k] = R[(size_t)cm * GEN_Q + k] / s;
    gd[cm] = (REAL)0.5 * GEN_Q / s - (REAL)0.5 * r2 / (s * s);
}

/* One work-group per column cm: dE/du^_m. With h = dE/dK_*[:, cm] (joint: H from the
 * batched product -2 P G, minus A Beta_m; markov: -2 g_m P - A Beta_m) and w = h .* K_rbf:
 *   dU = a3 U^T h + a2 U^T w - a2 u_m sum(w) + 2 a3 G_mm u_m
 *        + sum_{s != m} 2 G_sm (-a2 k_rbf(u_m, u_s) (u_m - u_s) + a3 u_s)   (joint only)
 * HP: H (joint) or P (markov); G: the chain's G (joint) or gd (markov). */
#define GEN_NV (3 * GEN_Q2 + 1)
__kernel __attribute__((reqd_work_group_size(GEN_WG, 1, 1)))
void gen_contract(const int nd, const int np, const int joint, __global const REAL *U,
                  __global const REAL *A, __global const REAL *Kr, __global const REAL *HP,
                  __global const REAL *Bt, __global const REAL *G, __global const REAL *Uh,
                  __global const int *fail, const REAL a1, const REAL a2, const REAL a3,
                  __global REAL *dU)
{
    __local REAL red[GEN_WG * GEN_NV];
    const int cm = (int)get_group_id(0), lid = (int)get_local_id(0);
    const int c = cm / np, m = cm - c * np;
    if (fail[c]) return; /* uniform */
    REAL um[GEN_Q2], bm[GEN_Q], ah[GEN_Q2], aw[GEN_Q2], ak[GEN_Q2], as = (REAL)0;
    for (int d = 0; d < GEN_Q2; d++) {
        um[d] = Uh[(size_t)cm * GEN_Q2 + d];
        ah[d] = aw[d] = ak[d] = (REAL)0;
    }
    for (int k = 0; k < GEN_Q; k++) bm[k] = Bt[(size_t)cm * GEN_Q + k];
    __global const REAL *Gc = G + (size_t)c * np * np;
    const REAL gmm = joint ? Gc[GPDM_CM(m, m, np)] : G[cm];
    const REAL hs = joint ? (REAL)1 : (REAL)-2 * gmm;
    __global const REAL *hp = HP + (size_t)cm * nd, *kr = Kr + (size_t)cm * nd;
    for (int i = lid; i < nd; i += GEN_WG) {
        REAL h = hs * hp[i];
        for (int k = 0; k < GEN_Q; k++) h -= A[GPDM_CM(i, k, nd)] * bm[k];
        const REAL w = h * kr[i];
        as += w;
        for (int d = 0; d < GEN_Q2; d++) {
            const REAL ud = U[GPDM_CM(i, d, nd)];
            ah[d] += ud * h;
            aw[d] += ud * w;
        }
    }
    if (joint)
        for (int s = lid; s < np; s += GEN_WG) {
            if (s == m) continue;
            __global const REAL *us = Uh + ((size_t)c * np + s) * GEN_Q2;
            REAL r2 = (REAL)0;
            for (int d = 0; d < GEN_Q2; d++) r2 += (um[d] - us[d]) * (um[d] - us[d]);
            const REAL gs = (REAL)2 * Gc[GPDM_CM(s, m, np)];
            const REAL k = a1 * exp(-(REAL)0.5 * a2 * r2);
            for (int d = 0; d < GEN_Q2; d++) ak[d] += gs * (-a2 * k * (um[d] - us[d]) + a3 * us[d]);
        }
    __local REAL *r = red + lid * GEN_NV;
    for (int d = 0; d < GEN_Q2; d++) {
        r[d] = ah[d];
        r[GEN_Q2 + d] = aw[d];
        r[2 * GEN_Q2 + d] = ak[d];
    }
    r[3 * GEN_Q2] = as;
    gen_reduce(red, GEN_NV, lid);
    for (int d = lid; d < GEN_Q2; d += GEN_WG) {
        dU[(size_t)cm * GEN_Q2 + d] = a3 * red[d] + a2 * red[GEN_Q2 + d] -
                                      a2 * red[3 * GEN_Q2] * um[d] + (REAL)2 * a3 * gmm * um[d] +
                                      red[2 * GEN_Q2 + d];
    }
}

/* ---- CPU forms of gen_rows and gen_contract ------------------------------------------------
 * One work-item per column cm (no local memory, no barriers) with REAL8 vectors over 8
 * training pairs at a time, over the training data packed in panels of 8 rows (the host packs
 * them once, as gemm.cl's gpdm_gemm_p8 does): Up[(p 2q + d) 8 + r] = U(8p + r, d),
 * Ap[(p q + k) 8 + r] = A(8p + r, k), rows past nd zero. PoCL on a CPU vectorises explicit
 * vector types (exp included) but not a work-group loop around barriers: these are the
 * kernels its CPU device runs; GPUs keep the work-group forms above. Same maths and failure
 * rule; the sums over the training pairs run in lanes then a fixed tree, so they differ
 * from the work-group forms only in rounding, and are deterministic. */
/* The n < 8 leading elements of p, zeros after. */
static GEN_REAL8 gen_load8(__global const REAL *p, const int n)
{
    if (n >= 8) return vload8(0, p);
    REAL t[8];
    for (int r = 0; r < 8; r++) t[r] = r < n ? p[r] : (REAL)0;
    return vload8(0, t);
}

static void gen_store8(const GEN_REAL8 v, __global REAL *p, const int n)
{
    if (n >= 8) {
        vstore8(v, 0, p);
        return;
    }
    REAL t[8];
    vstore8(v, 0, t);
    for (int r = 0; r < n; r++) p[r] = t[r];
}

/* gen_rows for one column cm = get_global_id(0) < CM (gen_rows' arguments, then CM). */
__kernel void gen_rows_v8(const int nd, const int np, __global const REAL *Up,
                          __global const REAL *Ap, __global const REAL *Uh,
                          __global const REAL *x, __global const int *fail, const REAL a1,
                          const REAL ha2, const REAL a3, __global REAL *Ks, __global REAL *Kr,
                          __global REAL *R, const int CM)
{
    const int cm = (int)get_global_id(0);
    if (cm >= CM) return;
    const int c = cm / np, m = cm - c * np;
    const int bad = fail[c];
    REAL u[GEN_Q2];
    GEN_REAL8 acc[GEN_Q];
    _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++) u[d] = Uh[(size_t)cm * GEN_Q2 + d];
    _Pragma("unroll") for (int k = 0; k < GEN_Q; k++) acc[k] = (GEN_REAL8)((REAL)0);
    __global REAL *ks = Ks + (size_t)cm * (size_t)nd, *kr = Kr + (size_t)cm * (size_t)nd;
    const int P = (nd + 7) / 8;
    for (int p = 0; p < P; p++) {
        GEN_REAL8 r2 = (GEN_REAL8)((REAL)0), dot = (GEN_REAL8)((REAL)0);
        _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++)
        {
            const GEN_REAL8 ui = vload8((size_t)p * GEN_Q2 + d, Up), df = ui - u[d];
            r2 += df * df;
            dot += ui * u[d];
        }
        GEN_REAL8 k = a1 * exp(-ha2 * r2), kv = k + a3 * dot;
        if (bad) k = kv = (GEN_REAL8)((REAL)0);
        _Pragma("unroll") for (int q = 0; q < GEN_Q; q++)
            acc[q] += kv * vload8((size_t)p * GEN_Q + q, Ap);
        gen_store8(k, kr + 8 * p, nd - 8 * p);
        gen_store8(kv, ks + 8 * p, nd - 8 * p);
    }
    for (int k = 0; k < GEN_Q; k++) {
        const REAL xo = x[(size_t)c * (size_t)np * GEN_Q + (size_t)m * GEN_Q + k];
        R[(size_t)cm * GEN_Q + k] = bad ? (REAL)0 : xo - gen_hsum8(acc[k]);
    }
}

/* gen_contract for one column cm = get_global_id(0) < CM (gen_contract's arguments, then
 * CM and, joint form, Kq: the RBF part of K_** from gen_kss_v8, so a1 is unused). */
__kernel void gen_contract_v8(const int nd, const int np, const int joint,
                              __global const REAL *Up, __global const REAL *Ap,
                              __global const REAL *Kr, __global const REAL *HP,
                              __global const REAL *Bt, __global const REAL *G,
                              __global const REAL *Uh, __global const int *fail, const REAL a1,
                              const REAL a2, const REAL a3, __global REAL *dU, const int CM,
                              __global const REAL *Kq)
{
    (void)a1; /* unused: gen_contract's arguments, set by one host routine; K comes in Kq */
    const int cm = (int)get_global_id(0);
    if (cm >= CM) return;
    const int c = cm / np, m = cm - c * np;
    if (fail[c]) return;
    REAL um[GEN_Q2], bm[GEN_Q], ak[GEN_Q2];
    GEN_REAL8 ah[GEN_Q2], aw[GEN_Q2], as = (GEN_REAL8)((REAL)0);
    _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++)
    {
        um[d] = Uh[(size_t)cm * GEN_Q2 + d];
        ak[d] = (REAL)0;
        ah[d] = aw[d] = (GEN_REAL8)((REAL)0);
    }
    _Pragma("unroll") for (int k = 0; k < GEN_Q; k++) bm[k] = Bt[(size_t)cm * GEN_Q + k];
    __global const REAL *Gc = G + (size_t)c * np * np;
    const REAL gmm = joint ? Gc[GPDM_CM(m, m, np)] : G[cm];
    const REAL hs = joint ? (REAL)1 : (REAL)-2 * gmm;
    __global const REAL *hp = HP + (size_t)cm * nd, *kr = Kr + (size_t)cm * nd;
    const int P = (nd + 7) / 8;
    for (int p = 0; p < P; p++) {
        const int n = nd - 8 * p;
        GEN_REAL8 h = hs * gen_load8(hp + 8 * p, n);
        _Pragma("unroll") for (int k = 0; k < GEN_Q; k++)
            h -= vload8((size_t)p * GEN_Q + k, Ap) * bm[k];
        const GEN_REAL8 w = h * gen_load8(kr + 8 * p, n);
        as += w;
        _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++)
        {
            const GEN_REAL8 ud = vload8((size_t)p * GEN_Q2 + d, Up);
            ah[d] += ud * h;
            aw[d] += ud * w;
        }
    }
    if (joint) {
        /* the other pairs s of the chain, 8 at a time (G_sm = 0 stands in for s = m and for
         * the lanes past np); the row of G is column m, contiguous */
        GEN_REAL8 akv[GEN_Q2];
        _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++) akv[d] = (GEN_REAL8)((REAL)0);
        __global const REAL *uc = Uh + (size_t)c * np * GEN_Q2, *gm = Gc + (size_t)m * np;
        __global const REAL *km = Kq + (size_t)c * np * np + (size_t)m * np;
        for (int s0 = 0; s0 < np; s0 += 8) {
            REAL t[8], tk[8], ud[GEN_Q2][8];
            for (int r = 0; r < 8; r++) {
                const int s = s0 + r, ok = s < np && s != m;
                t[r] = ok ? (REAL)2 * gm[s] : (REAL)0;
                tk[r] = ok ? km[s] : (REAL)0;
                for (int d = 0; d < GEN_Q2; d++) ud[d][r] = ok ? uc[(size_t)s * GEN_Q2 + d] : um[d];
            }
            const GEN_REAL8 gs = vload8(0, t), k = vload8(0, tk);
            GEN_REAL8 us[GEN_Q2];
            _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++) us[d] = vload8(0, ud[d]);
            _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++)
                akv[d] += gs * (-a2 * k * (um[d] - us[d]) + a3 * us[d]);
        }
        _Pragma("unroll") for (int d = 0; d < GEN_Q2; d++) ak[d] = gen_hsum8(akv[d]);
    }
    const REAL sw = gen_hsum8(as);
    for (int d = 0; d < GEN_Q2; d++)
        dU[(size_t)cm * GEN_Q2 + d] = a3 * gen_hsum8(ah[d]) + a2 * gen_hsum8(aw[d]) -
                                      a2 * sw * um[d] + (REAL)2 * a3 * gmm * um[d] + ak[d];
}

/* One work-group per chain: E[c] = sum of its energy terms and dE/dx_t = Beta_{t-2} +
 * dU[first half of pair t-1] + dU[second half of pair t]; a failed chain, or one whose E or
 * gradient is not finite, gets E = +INF and a zero gradient. */
__kernel __attribute__((reqd_work_group_size(GEN_WG, 1, 1)))
void gen_assemble(const int np, __global const REAL *Ep, __global const int *fail,
                  __global const REAL *Bt, __global const REAL *dU, __global REAL *E,
                  __global REAL *grad)
{
    __local int okl[GEN_WG];
    __local REAL e0;
    const int c = (int)get_group_id(0), lid = (int)get_local_id(0);
    const int n = np * GEN_Q;
    if (lid == 0) {
        REAL e = (REAL)0;
        for (int m = 0; m < np; m++) e += Ep[(size_t)c * np + m];
        e0 = e;
    }
    const int bad = fail[c];
    __global REAL *g = grad + (size_t)c * n;
    int ok = 1;
    if (!bad)
        for (int i = lid; i < n; i += GEN_WG) {
            const int m = i / GEN_Q, k = i - m * GEN_Q;
            const size_t cm = (size_t)c * np + m;
            REAL v = Bt[cm * GEN_Q + k];
            if (m + 1 < np) v += dU[(cm + 1) * GEN_Q2 + k];
            if (m + 2 < np) v += dU[(cm + 2) * GEN_Q2 + GEN_Q + k];
            ok &= isfinite(v) ? 1 : 0;
            g[i] = v;
        }
    okl[lid] = ok;
    barrier(CLK_LOCAL_MEM_FENCE);
    for (int s = GEN_WG / 2; s > 0; s >>= 1) {
        if (lid < s) okl[lid] &= okl[lid + s];
        barrier(CLK_LOCAL_MEM_FENCE);
    }
    const int good = !bad && okl[0] && isfinite(e0);
    if (lid == 0) E[c] = good ? e0 : INFINITY;
    if (!good)
        for (int i = lid; i < n; i += GEN_WG) g[i] = (REAL)0;
}
