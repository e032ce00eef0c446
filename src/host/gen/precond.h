/* precond: the LAPLACE PRECONDITIONER of the trajectory sampler (an extension of the paper,
 * docs/variety.md "The Laplace preconditioner"; off = the paper's plain HMC, still selectable).
 *
 * WHY. At a chain's optimised trajectory x* the Hessian H of E/tau is extremely
 * ill-conditioned: on the 07_01 model (T 120, q 3, markov energy) its eigenvalues span
 * 2.9 .. 1.6e7, and a diagonal mass matrix leaves a condition number of 4.5e6 - the stiff
 * directions (a frame leaving its one-step prediction, variance 1/a4) fix the step size, and
 * the soft ones (whole trajectories that the dynamics also predict: the variety a crowd
 * wants) need thousands of steps to cross. The energy couples a frame only to its two
 * predecessors, so H is BANDED: entry (i, j) is zero unless the frames of i and j are at most
 * 2 apart (markov: exactly; joint: 0.25 % of its Frobenius norm lies outside, measured on the
 * same model), bandwidth kd = 3q - 1 in the flat variable index. The joint energy's small
 * long-range part still matters along the soft directions (07_01: posterior draws 0.6 cm
 * apart with the band, 3.1 cm with the whole Hessian), so the sampler keeps every frame for
 * it (window = all frames: the same code with kd = n - 1).
 *
 * WHAT. For each centre x*_j (a chain's optimised trajectory, n = (T - 2) q free values) the
 * banded part of H_j = d2(E/tau)/dx2 is taken by central finite differences of the gradient,
 * 2 x 5q evaluations with CURTIS-POWELL-REID COLOURING: columns whose frames are congruent
 * mod 5 (same coordinate k) never share a row of the band, so one perturbation moves them all
 * (step h_k = GPDM_PRECOND_FD_REL (1 + rms_t |x*_tk|)); the two estimates of each entry are
 * averaged (symmetric). Then L_j L_j^T = H_j + delta_j I (LAPACKE_dpbtrf, lower band), delta_j
 * = 0 when H_j's band is positive definite, else escalated from 1e-10 of its largest diagonal
 * entry by 10x until it is (a joint-energy band, or a centre short of the mode, can be
 * indefinite). The sampler then runs on z with
 *
 *     x = x*_j + L_j^-T z,   E_z(z) = E(x(z)),   dE_z/dz = L_j^-1 dE/dx,   z = L_j^T (x - x*_j)
 *
 * which is HMC on x with the constant mass matrix H_j + delta_j I: exact (a linear change of
 * variables has a constant Jacobian, so exp(-E_z/tau) is the same target), and at the mode the
 * target's Hessian in z is the identity. The diagonal mass adaptation and the step-size search
 * then work in z as before. Every transform is O(n kd) (banded triangular solves).
 *
 * Layouts: centres j = 0 .. J-1, rows of n (flat frame-major free values, as hmc.h's x); the
 * factor of centre j is L + j * ldab * n in LAPACK's lower band storage (ldab = kd + 1;
 * entry (i, c) at [(i - c) + c * ldab] for c <= i <= min(n - 1, c + kd)). The OpenCL wrapper
 * (cl/precond_cl.h) uploads exactly these arrays.
 *
 * Allocation: gpdm_precond_build allocates; gpdm_precond_free (idempotent, zeroed struct
 * too) releases. Transforms never allocate. Errors: GPDM_ERR_INVALID, GPDM_ERR_NOMEM,
 * GPDM_ERR_NUMERIC (a non-finite energy or gradient at a difference point, or no delta up to
 * the largest diagonal entry makes the band positive definite). */
#ifndef GPDM_PRECOND_H
#define GPDM_PRECOND_H

#include "core/gpdm_status.h"
#include "gen/hmc.h"

#define GPDM_PRECOND_FD_REL 1e-4 /* finite-difference step relative to 1 + rms |x*| per coord */
#define GPDM_PRECOND_FRAMES 2    /* the markov energy couples a frame to this many predecessors */

typedef struct gpdm_precond {
    int J, n, q, kd, ldab; /* centres, dimension, latent dim, bandwidth (window + 1) q - 1
                              (capped at n - 1), kd + 1 */
    int window;            /* frames of coupling kept (capped at frames - 1: dense) */
    double *centre;        /* J x n */
    double *L;             /* J x (ldab x n): lower band Cholesky factors */
    double *delta;         /* J: the diagonal shift each factor needed (0: none) */
    double tau;            /* the temperature H was divided by */
} gpdm_precond;

/* Colour groups of the finite differences for q, a coupling window of `window` frames and F
 * free frames: min(2 window + 1, F) q (frames congruent mod 2 window + 1, per coordinate;
 * window >= F - 1: every variable its own group, the dense Hessian). */
int gpdm_precond_groups(int q, int window, int F);

/* Builds the factors for J centres (J x n, n = (T - 2) q, q >= 1) of the target exp(-E/tau),
 * keeping the Hessian's entries between frames at most `window` apart (>= 0; the markov
 * energy: GPDM_PRECOND_FRAMES, exact; the joint energy couples every frame: window >= F - 1
 * keeps it dense, 2 n evaluations per centre instead of 10 q). efn is called with batches
 * of chains laid out as: chain c of call k belongs to centre k B + c / (2 G) (B =
 * batch_centres >= 1, G = gpdm_precond_groups); the callback must know each chain's start
 * frames from that rule (sample.c's wrapper does). */
int gpdm_precond_build(gpdm_precond *p /* OUT */, int J, int n, int q, int window,
                       const double *centres, double tau, gpdm_hmc_energy efn, void *einst,
                       int batch_centres, gpdm_err *err);
void gpdm_precond_free(gpdm_precond *p);

/* Centre j's transforms of one chain (n values each; out may not alias in). */
void gpdm_precond_to_x(const gpdm_precond *p, int j, const double *z, double *x /* OUT */);
void gpdm_precond_to_z(const gpdm_precond *p, int j, const double *x, double *z /* OUT */);
/* g (IN/OUT): dE/dx -> dE/dz = L_j^-1 g, in place. */
void gpdm_precond_grad_to_z(const gpdm_precond *p, int j, double *g);

/* ---- the host energy wrapper: HMC on z over an x-space batched energy -----------------------
 * chain c uses centre chain_centre[c]. x, g: C x n scratch owned by the wrapper. */
typedef struct gpdm_precond_energy {
    const gpdm_precond *p;      /* borrowed */
    const int *chain_centre;    /* borrowed, C */
    gpdm_hmc_energy inner;
    void *inner_inst;
    int C;
    double *x;                  /* C x n */
} gpdm_precond_energy;

int gpdm_precond_energy_init(gpdm_precond_energy *w, const gpdm_precond *p, int C,
                             const int *chain_centre, gpdm_hmc_energy inner, void *inner_inst,
                             gpdm_err *err);
void gpdm_precond_energy_free(gpdm_precond_energy *w);
/* A gpdm_hmc_energy (inst = the wrapper): x = x*(z), the inner energy, grad to z. */
int gpdm_precond_energy_cb(void *inst, int C, const double *z, double *E, double *grad);

/* Rows of chains (C x n, chain c of centre chain_centre[c]) between the two spaces, in place. */
void gpdm_precond_rows_to_x(const gpdm_precond *p, const int *chain_centre, int C, int rows_per,
                            double *v);
void gpdm_precond_rows_to_z(const gpdm_precond *p, const int *chain_centre, int C, double *v);

#endif
