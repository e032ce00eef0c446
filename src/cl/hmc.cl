//@requires philox.clh
/* hmc.cl: the kernels of the OpenCL HMC driver (host side src/host/cl/hmc_cl.c; the maths and
 * the reference are src/host/gen/hmc.h and hmc.c, whose arithmetic these kernels repeat
 * operation for operation, in the same order, with contraction into FMA switched off, so
 * that given the same energy values a device trajectory is the host's bit for bit).
 *
 * Layout as hmc.h: chain c's vector at [c * n + i], per-chain scalars at [c]. All the
 * per-chain kernels run one work-group per chain (global size C * local size, any local
 * size: loops stride over n, so n need not be a multiple of it; every work-item reaches
 * every barrier: no early return ahead of one, which PoCL miscompiles into an endless loop
 * for small work-groups); sums over a chain's n
 * values (kinetic energy, the Gaussian's E) are taken by work-item 0 in index order, as the
 * host does, so they are deterministic, independent of C and of the work-group size, and
 * equal to the host's.
 *
 * Per-chain state flags: active[c] (1 while the chain's trajectory moves) and
 * out[c] = H0 - H1 at the end of the trajectory (0 if divergent), out[C + c] = 1 if
 * accepted, out[2C + c] = 1 if divergent: the only values the host reads back per
 * iteration. The host computes the acceptance statistic min(1, exp(H0 - H1)) from out[c]
 * with its own exp, so the adaptation sees the reference's values bit for bit; the accept
 * decision u < min(1, exp(H0 - H1)) is taken here with the device's exp (OpenCL allows it
 * 3 ulp), so it can differ from the host's only if u falls within those few ulp of the
 * acceptance probability (chance ~1e-15 per transition).
 * philox.clh (prepended by the host, "//@requires" above) draws the random numbers. */
#pragma OPENCL FP_CONTRACT OFF

#define GPDM_HMC_PURPOSE_ACCEPT 2u /* GPDM_RNG_ACCEPT */

/* sum_i p_i^2 m_i in index order (hmc.c gpdm_hmc_hamiltonian) */
double gpdm_hmc_kinetic(int n, __global const double *p, __global const double *m)
{
    double k = 0;
    for (int i = 0; i < n; i++)
        k += p[i] * p[i] * m[i];
    return k;
}

/* Start of a trajectory: p = z / sqrt(minv) with z the normals of (seed, chain, it,
 * purpose), xp = x, gp = grad, Ep = E, H0 = E / tau + K(p). all = 1 (a transition): every
 * chain, which also becomes active with out[] cleared; all = 0 (a step-size search
 * attempt): only the chains the host marked active. */
__kernel void gpdm_hmc_begin(int n, int C, ulong seed, uint it, uint purpose, int all, double tau,
                             __global const double *x, __global const double *E,
                             __global const double *grad, __global const double *minv,
                             __global double *xp, __global double *Ep, __global double *gp,
                             __global double *p, __global double *H0, __global int *active,
                             __global double *out)
{
    const int c = (int)get_group_id(0), lid = (int)get_local_id(0);
    const int wg = (int)get_local_size(0);
    const int on = all || active[c]; /* read by every work-item before the barrier */
    const size_t o = (size_t)c * n;
    if (on) {
        for (int b = lid; 2 * b < n; b += wg) {
            const double2 z = gpdm_philox_normal_pair(seed, (uint)c, it, purpose, (uint)b);
            const int i = 2 * b;
            p[o + i] = z.s0 / sqrt(minv[o + i]);
            if (i + 1 < n) p[o + i + 1] = z.s1 / sqrt(minv[o + i + 1]);
        }
        for (int i = lid; i < n; i += wg) {
            xp[o + i] = x[o + i];
            gp[o + i] = grad[o + i];
        }
    }
    barrier(CLK_GLOBAL_MEM_FENCE);
    if (on && lid == 0) {
        Ep[c] = E[c];
        H0[c] = E[c] / tau + 0.5 * gpdm_hmc_kinetic(n, p + o, minv + o);
        if (all) {
            active[c] = 1;
            out[c] = 0;
            out[C + c] = 0;
            out[2 * C + c] = 0;
        }
    }
}

/* The first half kick and the drift of an active chain: p -= (eps/2) gp / tau,
 * xp += eps minv p. */
__kernel void gpdm_hmc_kick_drift(int n, double tau, __global const int *active,
                                  __global const double *eps, __global const double *minv,
                                  __global const double *gp, __global double *p,
                                  __global double *xp)
{
    const int c = (int)get_group_id(0), lid = (int)get_local_id(0);
    const int wg = (int)get_local_size(0);
    if (!active[c]) return;
    const size_t o = (size_t)c * n;
    const double e = eps[c], s = 0.5 * e / tau;
    for (int i = lid; i < n; i += wg) {
        const double pi = p[o + i] - s * gp[o + i];
        p[o + i] = pi;
        xp[o + i] = xp[o + i] + e * minv[o + i] * pi;
    }
}

/* After the energy at xp: the second half kick and the end-of-step logic of an active
 * chain.
 *   mode 0 (transition step `step`, 1-based): non-finite Ep or gp, or H1 - H0 > max_dH
 *     (NaN included): divergent: inactive, out = (0, 0, 1), xp = x again. Else at
 *     step == Lc: inactive, out[c] = H0 - H1, a = min(1, exp(H0 - H1)), accept iff
 *     u < a (u = uniform 0 of ACCEPT at iteration it): x, grad, E = xp, gp, Ep.
 *   mode 1 (step-size search): out[c] = H0 - H1, -INFINITY when not finite; no state change.
 *   mode 2 (plain leapfrog, gpdm_hmc_cl_leapfrog): the kick only, unconditionally. */
__kernel void gpdm_hmc_kick_check(int n, int C, int mode, int step, ulong seed, uint it, double tau,
                                  double max_dH, __global int *active, __global const int *Lc,
                                  __global const double *eps, __global const double *minv,
                                  __global const double *H0, __global double *p,
                                  __global double *xp, __global const double *Ep,
                                  __global const double *gp, __global double *x, __global double *E,
                                  __global double *grad, __global double *out)
{
    __local int bad, fate;
    const int c = (int)get_group_id(0), lid = (int)get_local_id(0);
    const int wg = (int)get_local_size(0);
    const int on = active[c]; /* read by every work-item before work-item 0 may clear it */
    const size_t o = (size_t)c * n;
    if (lid == 0) {
        bad = on && mode != 2 && !isfinite(Ep[c]);
        fate = 0;
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (on && mode != 2)
        for (int i = lid; i < n; i += wg)
            if (!isfinite(gp[o + i])) atomic_or(&bad, 1);
    barrier(CLK_LOCAL_MEM_FENCE);
    const int fin = !bad;
    if (on && fin) {
        const double s = 0.5 * eps[c] / tau;
        for (int i = lid; i < n; i += wg)
            p[o + i] = p[o + i] - s * gp[o + i];
    }
    barrier(CLK_GLOBAL_MEM_FENCE);
    if (on && mode != 2 && lid == 0) {
        double H1 = NAN;
        if (fin) H1 = Ep[c] / tau + 0.5 * gpdm_hmc_kinetic(n, p + o, minv + o);
        if (mode == 1) {
            double dH = -INFINITY;
            if (fin && isfinite(H1)) dH = H0[c] - H1;
            out[c] = dH;
        } else if (!(H1 - H0[c] <= max_dH)) {
            active[c] = 0;
            out[c] = 0;
            out[2 * C + c] = 1;
            fate = 1;
        } else if (step >= Lc[c]) {
            active[c] = 0;
            const double dH = H0[c] - H1;
            const double a = dH >= 0 ? 1.0 : exp(dH);
            out[c] = dH; /* the host takes a = min(1, exp(dH)) with its own exp */
            const double u = gpdm_philox_uniform(seed, (uint)c, it, GPDM_HMC_PURPOSE_ACCEPT, 0u);
            if (u < a) {
                out[C + c] = 1;
                E[c] = Ep[c];
                fate = 2;
            }
        }
    }
    barrier(CLK_LOCAL_MEM_FENCE);
    if (fate == 1) {
        for (int i = lid; i < n; i += wg)
            xp[o + i] = x[o + i];
    } else if (fate == 2) {
        for (int i = lid; i < n; i += wg) {
            x[o + i] = xp[o + i];
            grad[o + i] = gp[o + i];
        }
    }
}

/* Welford update of the mass window with the current positions (k = draws so far,
 * this one included; hmc_adapt.c gpdm_hmc_welford_add). One work-item per value. */
__kernel void gpdm_hmc_welford(int total, double k, __global const double *x, __global double *mean,
                               __global double *m2)
{
    const int j = (int)get_global_id(0);
    if (j >= total) return;
    const double xj = x[j], d = xj - mean[j];
    const double mj = mean[j] + d / k;
    mean[j] = mj;
    m2[j] = m2[j] + d * (xj - mj);
}

/* The Gaussian test energy (hmc_cl.h gpdm_hmc_cl_gauss_init), one work-group per chain:
 * d = x - mu, grad = P d (dense: P row-major n x n, row i summed in index order; else P
 * holds the n diagonal values), E = 0.5 sum_i d_i grad_i in index order, and E = +INFINITY
 * where x_0 > wall. */
__kernel void gpdm_hmc_gauss(int n, int dense, double wall, __global const double *mu,
                             __global const double *P, __global const double *x, __global double *E,
                             __global double *grad)
{
    const int c = (int)get_group_id(0), lid = (int)get_local_id(0);
    const int wg = (int)get_local_size(0);
    const size_t o = (size_t)c * n;
    for (int i = lid; i < n; i += wg) {
        double g;
        if (dense) {
            __global const double *Pi = P + (size_t)i * n;
            g = 0;
            for (int j = 0; j < n; j++)
                g += Pi[j] * (x[o + j] - mu[j]);
        } else {
            g = P[i] * (x[o + i] - mu[i]);
        }
        grad[o + i] = g;
    }
    barrier(CLK_GLOBAL_MEM_FENCE);
    if (lid == 0) {
        double s = 0;
        for (int i = 0; i < n; i++)
            s += (x[o + i] - mu[i]) * grad[o + i];
        E[c] = x[o] > wall ? INFINITY : 0.5 * s;
    }
}
