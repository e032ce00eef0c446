/* gen_cl: the GPDM trajectory energy E and dE/dx (spec section 3, joint and markov forms)
 * for C chains at once as OpenCL kernels, behind the device-side provider interface of
 * cl_energy.h. The maths, the failure rule and the results are those of the scalar
 * reference gpdm_dyn_energy_batch (gen_dyn.h), which the tests compare against.
 *
 * Variables: per chain the free frames x_3..x_T (0-based t = 2..T-1), n = (T-2) q,
 * chain-major x[c n + (t-2) q + k]; the gradient the same; E[c]. The two start frames of
 * every chain are fixed at create (starts: C x 2 x q, starts[(c*2 + s) q + k]).
 *
 * One evaluation (enqueue; all chains in one set of launches, src/cl/gen_energy.cl and the
 * products of src/cl/gemm.cl):
 *   gen_gather    u^ = [x_{t-1}; x_{t-2}] per chain, finiteness of x
 *   gen_rows      K_* (N_d x C(T-2)) and its RBF part, R = X^_out - K_*^T A
 *   product       V = L^-1 K_*: ONE (N_d x N_d) by (N_d x C(T-2)) product over all chains,
 *                 L^-1 (the inverse of the predictor's factor of K_X + jitter I, dtrtri at
 *                 create) is lower triangular, so only half of its k-range is read
 *   joint:  gen_kss (K_**), S = K_** - V^T V per chain (lower triangle, batched)
 *   markov: gen_markov (S_tt = k(u, u) - |v_t|^2 = sigma^2, E terms, Beta, diag G)
 *   product       P = L^-T V = K_X^-1 K_* (the second half of the solve, one product)
 *   joint:  gen_chol (per-chain Cholesky of S, one work-group per chain, E, Beta = S^-1 R),
 *           gen_trinv (L_S^-1), gen_ginv (G = q/2 S^-1 - 1/2 Beta Beta^T),
 *           H = -2 P G per chain (batched)
 *   gen_contract  dE/du^ (kernel-row derivatives, K_** terms), one work-group per pair
 *   gen_assemble  E[c] and dE/dx_t (output + two later inputs), failure rule
 * Why L^-1 and not K_X^-1: S = K_** - K_*^T K_X^-1 K_* cancels (S ~ 1/a4 while K_** ~ a1);
 * with an explicit K_X^-1 its error grows like cond(K_X)^2 eps and E was off by 5e-8
 * (relative) on a small-noise test model; V^T V with V = L^-1 K_* is what the reference's
 * dtrsm computes and matches it to 1e-11. The two triangular products together cost
 * 2 N_d^2 C (T-2) flops, the same as one dense K_X^-1 K_*.
 * CPU devices (PoCL) get their own kernel forms, chosen at create from the device type:
 * PoCL vectorises explicit vector types but neither a work-item loop around an inner k loop
 * nor a work-group loop around barriers. The products run gpdm_gemm_p8 (A packed in 8-row
 * panels once at create - L^-1, L^-T - or by the previous product - P for H = -2 P G -, 8 x 6
 * double8 register blocks, unrolled so they stay in registers: the triangular pair at the
 * OpenBLAS dgemm rate on 2 Zen cores, 3.2x the unpacked gpdm_gemm_v8) and gpdm_gemm_v8tn
 * (S = K_** - V^T V, vectors over k); the per-column and per-chain steps run one work-item per
 * column or chain with double8 over the training pairs (gen_rows_v8, gen_contract_v8,
 * gen_chol_v8). Other devices get the work-group forms above and the local-memory tiled
 * gpdm_gemm_batched. Figures: bench/bench_energy (--gemm p8,v8x16,tiled).
 * Failure rule (as the reference): a chain with a non-finite x, an S that is not positive
 * definite (no jitter), a non-positive S_tt (markov), or a non-finite E or gradient gets
 * E = +INFINITY and a zero gradient; the other chains are unaffected.
 *
 * Work-group sizes are -D defines (defaults in gen_energy.cl / gemm.cl); env overrides for
 * tuning, read at create: GPDM_GEN_WG=W (power of two 1..1024, the per-column and per-chain
 * kernels, default 64), GPDM_GEN_GEMM=p8 | p8xNB | v8 | v8x16 | tiled (product kernel: packed
 * 8 x 6 or 8 x NB, NB 1..16, unpacked 8 x 8 or 8 x 16 double8 blocks - these four also select
 * the CPU forms of the other steps -, or tiles with the work-group forms; default p8 on CPU
 * devices, tiled elsewhere), GPDM_GEN_TN=RxCxW (gpdm_gemm_v8tn's block and vector width,
 * default 4x4x8), GPDM_CL_GEMM=TS:WPT
 * (the tiled kernel's tile, default 16:4, the objective's variable).
 *
 * Allocation: every device buffer is created in create (plus x, E, grad buffers for the
 * host-side eval); enqueue creates nothing (no buffer, program, kernel or event unless
 * profiling is on), sets arguments and enqueues without blocking. Device memory is about
 * 3 N_d C(T-2) doubles (K_* / P, V / H, the RBF part), plus 2 C (T-2)^2 in joint form and
 * 2 N_d^2 (L^-1 and its transpose); the CPU forms add V^T packed (joint, about N_d C(T-2))
 * and the packed copies of L^-1, L^-T, U and A (about 2 N_d^2).
 *
 * Predictor: dyn may be the exact or the sparse one (gen_pred.h; the provider reads only its
 * U, L, A and a): N_d above is then its m inducing pairs.
 * Ownership: the provider keeps copies of what it needs from dyn and starts (neither is
 * borrowed); the ctx is borrowed and must outlive the provider. Free with
 * gpdm_cl_energy_free (cl_energy.h). Not thread-safe (one ctx queue). */
#ifndef GPDM_GEN_CL_H
#define GPDM_GEN_CL_H

#include "cl/cl_energy.h"
#include "gen/gen_dyn.h"
#include "core/gpdm_status.h"

/* Builds the provider for C >= 1 chains of T >= 3 frames (n = (T-2) q >= 1). starts: C x 2
 * x q finite values. GPDM_ERR_INVALID (bad arguments, sizes over the device's allocation
 * limit or C (T-2) > INT_MAX), GPDM_ERR_NUMERIC (non-finite starts), GPDM_ERR_NOMEM, CL
 * codes, GPDM_ERR_CL_BUILD. On failure *out is left freed (zeroed). */
int gpdm_gen_cl_energy_create(struct gpdm_cl_ctx *ctx, const gpdm_dyn *dyn, int T, int C,
                              gpdm_dyn_mode mode, const double *starts /* C x 2 x q */,
                              gpdm_cl_energy *out, gpdm_err *err);

/* Host-side convenience (tests, benchmarks): uploads x (C n values), enqueues, reads back E
 * (C values) and grad (C n values, may be NULL) and waits. Returns GPDM_OK, or
 * GPDM_ERR_NUMERIC when some chain failed (err names the first; E is +INF there, its
 * gradient 0, every other chain valid, as gpdm_dyn_energy_batch), or a CL code. */
int gpdm_gen_cl_energy_eval(gpdm_cl_energy *e, const double *x, double *E /* OUT */,
                            double *grad /* OUT */, gpdm_err *err);

/* Nominal FLOP count of one evaluation (also in gpdm_cl_energy.flops_per_eval); exp counted
 * as one flop; Q = 2q, M = T - 2:
 *   gen_rows       N_d C M (5Q + 2q + 4)          V and P (L^-1)   2 N_d^2 C M
 *   joint:  K_**   C M^2 (5Q + 4) / 2             S (lower)         N_d C M (M + 1)
 *           chol   C M^3 / 3, solves 2 C M^2 q,   L^-1  C M^3 / 3, G  C (M^3 / 3 + M^2 q)
 *           H      2 N_d C M^2                    K_** terms        C M^2 (4Q + 6)
 *   markov: 2 N_d C M + 6 C M q
 *   contract       N_d C M (4Q + 2q + 3)          assemble 2 C M q
 * The product V, P dominates: with N_d = 314, M = 118 it is 56 % of the joint total. */
double gpdm_gen_cl_flops(int Nd, int q, int T, int C, gpdm_dyn_mode mode);

/* ---- profiling (benchmarks) --------------------------------------------------------------
 * With profiling on, every command of an evaluation gets a CL event; the events are
 * collected (after the queue is idle) by gpdm_gen_cl_energy_eval, which adds each command's
 * device time to its stage. Stage names are static strings. */
#define GPDM_GEN_CL_STAGES 12
typedef struct gpdm_gen_cl_stage {
    const char *name;
    double ms;  /* summed device time */
    long count; /* commands timed */
} gpdm_gen_cl_stage;

void gpdm_gen_cl_energy_profile(gpdm_cl_energy *e, int on); /* also resets the sums */
/* Copies the GPDM_GEN_CL_STAGES stage sums into out; returns the number of evaluations
 * profiled. */
long gpdm_gen_cl_energy_stages(const gpdm_cl_energy *e, gpdm_gen_cl_stage *out);
/* The -D defines the provider's programs were built with (for reports). */
const char *gpdm_gen_cl_energy_config(const gpdm_cl_energy *e);

#endif
