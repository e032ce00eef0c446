/* recon.cl: the two reconstruction steps that follow the cross-kernel block and the GEMM
 * (recon.h; host side recon_cl.c). Layouts as on the host, column-major:
 *   Kt  P x N, ld P: Kt[p + i*P] = k_Y(x_p, x_i) (cross kernel, no noise; kern_rbf.cl)
 *   L   N x N, ld N: lower Cholesky factor of K_Y + jitter I (only the lower triangle read)
 *   Y   P x D, ld P: pose column j of point p at Y[p + j*P]
 * 1-D NDRanges over points p (consecutive work-items read consecutive addresses); the host
 * rounds the global size up to the work-group size, and work-items with p >= P return. */

/* Y[p, j] += mean[j]: 2-D NDRange, dimension 0 over points, 1 over pose columns. */
__kernel void gpdm_recon_add_mean(const int P, const int D, __global const REAL *mean,
                                  __global REAL *Y)
{
    const int p = (int)get_global_id(0);
    const int j = (int)get_global_id(1);
    if (p >= P || j >= D) return;
    Y[GPDM_CM(p, j, P)] += mean[j];
}

/* sigma2[p] = max(kxx - |v|^2, floor_s2) with v = L^-1 k_Y(x_p), by forward substitution
 * v_i = (k_i - sum_{j<i} L_ij v_j) / L_ii, i = 0..N-1, in index order. Row p of Kt is
 * overwritten by v (each work-item touches only its own row). */
__kernel void gpdm_recon_sigma2(const int P, const int N, __global const REAL *L,
                                __global REAL *Kt, const REAL kxx, const REAL floor_s2,
                                __global REAL *sigma2)
{
    const int p = (int)get_global_id(0);
    if (p >= P) return;
    REAL acc = (REAL)0;
    for (int i = 0; i < N; i++) {
        REAL s = Kt[GPDM_CM(p, i, P)];
        for (int j = 0; j < i; j++) s -= L[GPDM_CM(i, j, N)] * Kt[GPDM_CM(p, j, P)];
        const REAL v = s / L[GPDM_CM(i, i, N)];
        Kt[GPDM_CM(p, i, P)] = v;
        acc += v * v;
    }
    const REAL s2 = kxx - acc;
    sigma2[p] = s2 > floor_s2 ? s2 : floor_s2;
}

/* ---- CPU forms (recon_cl.c picks them on a CPU device): one work-item per point, REAL8
 * vectors over 8 training points at a time (PoCL vectorises explicit vector types, not the
 * strided per-point loops above). The products between them are gemm.cl's gpdm_gemm_p8. */
#ifndef GPDM_REAL_FLOAT
#define RC_REAL8 double8
#else
#define RC_REAL8 float8
#endif

/* KtT (N x P, ld N: column p = k_Y(x_p, training)) from Z (P x q, ld P: the points) and the
 * training latents packed in 8-row panels, Xp[(i / 8 q + k) 8 + i % 8] = X(i, k) (rows past
 * N zero). */
__kernel void gpdm_recon_rows_v8(const int P, const int N, const int q, __global const REAL *Z,
                                 __global const REAL *Xp, const REAL b1, const REAL b2,
                                 __global REAL *KtT)
{
    const int p = (int)get_global_id(0);
    if (p >= P) return;
    __global REAL *kc = KtT + (size_t)p * (size_t)N;
    const int np = (N + 7) / 8;
    for (int c = 0; c < np; c++) {
        RC_REAL8 r2 = (RC_REAL8)((REAL)0);
        for (int k = 0; k < q; k++) {
            const RC_REAL8 df = vload8((size_t)c * q + k, Xp) - Z[GPDM_CM(p, k, P)];
            r2 += df * df;
        }
        const RC_REAL8 v = b1 * exp((REAL)-0.5 * b2 * r2);
        const int n = N - 8 * c;
        if (n >= 8) {
            vstore8(v, 0, kc + 8 * c);
        } else {
            REAL t[8];
            vstore8(v, 0, t);
            for (int r = 0; r < n; r++) kc[8 * c + r] = t[r];
        }
    }
}

/* sigma2[p] = max(kxx - |V[:, p]|^2, floor_s2) for V = L^-1 KtT (N x P, ld N). */
__kernel void gpdm_recon_sigma2_v8(const int P, const int N, __global const REAL *V,
                                   const REAL kxx, const REAL floor_s2, __global REAL *sigma2)
{
    const int p = (int)get_global_id(0);
    if (p >= P) return;
    __global const REAL *v = V + (size_t)p * (size_t)N;
    RC_REAL8 acc = (RC_REAL8)((REAL)0);
    int i = 0;
    for (; i + 8 <= N; i += 8) {
        const RC_REAL8 x = vload8(0, v + i);
        acc += x * x;
    }
    REAL s = ((acc.s0 + acc.s1) + (acc.s2 + acc.s3)) + ((acc.s4 + acc.s5) + (acc.s6 + acc.s7));
    for (; i < N; i++) s += v[i] * v[i];
    const REAL s2 = kxx - s;
    sigma2[p] = s2 > floor_s2 ? s2 : floor_s2;
}
