/* gpdm_rng: counter-based random numbers (Philox4x32-10, Salmon et al. 2011, as in
 * Random123), the only source of randomness in the library. A draw is a pure function of
 * (seed, chain, iteration, purpose, index): no state, no sequence, so chain c's numbers
 * do not depend on how many chains exist or in which order they are drawn, and the OpenCL
 * kernels (src/cl/philox.clh, the same code in OpenCL C) draw bit-identical numbers.
 *
 * ---- the exact mapping (host and device must keep it) ----------------------------------
 * Philox4x32 has a 2-word key and a 4-word counter. For a 64-bit seed and chain c:
 *     key = ( seed & 0xffffffff,  c )
 *     ctr = ( block,  iteration,  purpose,  seed >> 32 )
 * so the high half of the seed lives in the counter's last word (a 64-bit seed and a
 * 32-bit chain do not fit in two key words; putting seed_hi in the counter keeps all 96
 * bits distinct, and different (seed, chain, iteration, purpose, block) give different
 * (key, ctr) pairs, hence independent blocks). One block is 4 uint32 words, the Philox
 * output for that (key, ctr); it is Random123's philox4x32(ctr, key), R = 10 rounds.
 *
 * Draw k of one kind, for a given (seed, chain, iteration, purpose):
 *     u32      k: word (k & 3) of block k >> 2
 *     uniform  k: from words (2(k & 1), 2(k & 1) + 1) of block k >> 1
 *     normal   k: from block k >> 1: Box-Muller on that block's two uniforms, the cos
 *                 branch for even k, the sin branch for odd k
 * The kinds share blocks, so each (iteration, purpose) is used for one kind only.
 *
 * Uniform from words (lo, hi): m = ((hi << 32 | lo) >> 12) (52 bits), u = (2m + 1) 2^-53:
 * an odd multiple of 2^-53 in [2^-53, 1 - 2^-53], never 0 or 1, computed exactly (no
 * rounding anywhere, so identical on every IEEE machine).
 *
 * Normals from uniforms (u1, u2): r = sqrt(-2 log u1), z_even = r cos(2 pi u2),
 * z_odd = r sin(2 pi u2), with log and sin/cos NOT taken from the C or OpenCL library
 * (whose last-ulp results differ between glibc, PoCL and GPU vendors) but computed here by
 * fdlibm's polynomial kernels (e_log.c, k_sin.c, k_cos.c) using only +, -, *, /, frexp,
 * rint and sqrt, which IEEE 754 and OpenCL (for double) require to be exact or correctly
 * rounded. With floating-point contraction off (this file's .c and philox.clh both switch
 * it off: an FMA would round differently), host and device normals are bit-identical;
 * test_rng_cl checks that. Accuracy against long-double references (test_rng measures
 * it): log within 1 ulp (0.8 seen); sin/cos(2 pi u) within 2 ulp (1.8 seen: u is reduced
 * exactly to t = u - q/4, |t| <= 1/8, then 2 pi t is rounded once before the kernels).
 * |z| <= sqrt(-2 log 2^-53) = 8.57.
 *
 * Purposes: the values below are fixed (changing one changes every run's output). A
 * purpose word may carry a sub-stream number in its upper 24 bits, GPDM_RNG_SUB(p, s), for
 * draws repeated within one iteration (e.g. step-size search attempts). */
#ifndef GPDM_RNG_H
#define GPDM_RNG_H

#include <stdint.h>

typedef enum gpdm_rng_purpose {
    GPDM_RNG_MOMENTUM = 1,     /* HMC momentum p ~ N(0, M): normal k = dimension k */
    GPDM_RNG_ACCEPT = 2,       /* HMC Metropolis test: uniform 0 */
    GPDM_RNG_JITTER_STEPS = 3, /* HMC per-chain jitter: uniform 0 for L, uniform 1 for eps */
    GPDM_RNG_INIT_PERTURB = 4, /* per-chain start perturbation: normal k = dimension k */
    GPDM_RNG_EPS_INIT = 5,     /* HMC initial step-size search: normal k = dimension k,
                                  GPDM_RNG_SUB(GPDM_RNG_EPS_INIT, attempt) */
    GPDM_RNG_INIT_FRAME = 6,   /* choice of a start frame per chain: u32 0 */
    GPDM_RNG_PLACEMENT = 7,    /* crowd placement per agent (crowd.h): uniforms */
    GPDM_RNG_TEMPO = 8,        /* crowd tempo warp per agent (crowd.h THE TEMPO): uniforms 0..2 */
    GPDM_RNG_TEST = 255        /* tests only */
} gpdm_rng_purpose;

#define GPDM_RNG_SUB(purpose, sub) ((uint32_t)(purpose) | ((uint32_t)(sub) << 8))

/* A (seed, chain) stream: the Philox key and the seed's high word (see above). Plain
 * value, no allocation; make one per chain with gpdm_rng_make. */
typedef struct gpdm_rng {
    uint32_t key[2];  /* seed_lo, chain */
    uint32_t seed_hi; /* counter word 3 */
} gpdm_rng;

gpdm_rng gpdm_rng_make(uint64_t seed, uint32_t chain);

/* Raw Philox4x32-10: out = philox4x32(ctr, key) (Random123's convention and word order). */
void gpdm_philox4x32_10(const uint32_t ctr[4], const uint32_t key[2], uint32_t out[4] /* OUT */);

/* Block `block` of (iteration, purpose): the 4 words for ctr = (block, iteration, purpose,
 * seed_hi). */
void gpdm_rng_block(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t block,
                    uint32_t out[4] /* OUT */);

/* Draw k of each kind (mapping above). */
uint32_t gpdm_rng_u32(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k);
double gpdm_rng_uniform(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k);
double gpdm_rng_normal(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k);

/* out[j] = gpdm_rng_normal(r, iteration, purpose, k0 + j), j = 0..n-1, one Philox block per
 * pair (n >= 0; k0 + n must not pass 2^32). */
void gpdm_rng_normals(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k0, int n,
                      double *out /* OUT n */);

/* An integer uniform in [lo, hi] (lo <= hi) from uniform k: lo + floor(u (hi - lo + 1)). */
int gpdm_rng_int(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k, int lo, int hi);

/* The building blocks, exposed for tests and for code that derives its own draws. */
double gpdm_rng_u01(uint32_t lo, uint32_t hi); /* (2m + 1) 2^-53 */
void gpdm_rng_box_muller(double u1, double u2, double out[2] /* OUT cos, sin */);
double gpdm_rng_log(double x); /* fdlibm log for finite x > 0 (the RNG only needs (0, 1]) */
void gpdm_rng_sincos2pi(double u, double *s /* OUT */, double *c /* OUT */); /* u in [0, 1] */

#endif
