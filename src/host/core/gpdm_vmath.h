/* gpdm_vmath: elementary functions over arrays, for the kernel builds' hot loops.
 *
 * gpdm_vexp_scaled(n, v, s): v[i] = s * exp(v[i]) for i < n, in place.
 *
 * On x86-64 CPUs with AVX2 (detected at run time) the exponentials are glibc's libmvec
 * (_ZGVdN4v_exp, four at a time; part of libc6, no extra package), else libm's exp; the
 * last n mod 4 always libm's. libmvec's exp is within 4 ulp of the true value (glibc's
 * stated bound; measured 3 ulp over [-40, 0]) against libm's < 1 ulp, and ~3x faster
 * (1.7 vs 5.2 ns here): at N 130 the exponentials were half of K_Y's build. A kernel
 * entry's relative error stays ~1e-15, far below what the Cholesky factors lose to the
 * kernel matrices' conditioning, but the values are not libm's bit for bit, and a machine
 * without AVX2 computes them through libm (different in the last bits). Every caller that
 * must agree with another bit for bit (K_X of the objective and of gen_dyn.c) builds
 * through the same function: gpdm_obj_kx_build. */
#ifndef GPDM_VMATH_H
#define GPDM_VMATH_H

void gpdm_vexp_scaled(int n, double *v, double scale);

/* 1 when gpdm_vexp_scaled runs libmvec's AVX2 exponential on this CPU (for reports). */
int gpdm_vexp_vectorised(void);

#endif
