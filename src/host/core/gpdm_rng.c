/* gpdm_rng: Philox4x32-10 streams, exact uniforms, portable Box-Muller normals. The
 * arithmetic here is mirrored line by line in src/cl/philox.clh; change both or neither. */
#include "core/gpdm_rng.h"

#include <math.h>

/* An FMA rounds once where a*b+c rounds twice: the device code switches contraction off,
 * so must we (gcc: -std=c11 already implies -ffp-contract=off; this keeps it so under
 * -std=gnu11 or -march=native builds too). */
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#elif defined(__GNUC__)
#pragma GCC optimize("fp-contract=off")
#endif

/* ---- Philox4x32-10 (Random123 philox.h: philox4x32_R(10, ctr, key)) ------------------- */
#define PHILOX_M0 0xD2511F53u
#define PHILOX_M1 0xCD9E8D57u
#define PHILOX_W0 0x9E3779B9u
#define PHILOX_W1 0xBB67AE85u

void gpdm_philox4x32_10(const uint32_t ctr[4], const uint32_t key[2], uint32_t out[4])
{
    uint32_t c0 = ctr[0], c1 = ctr[1], c2 = ctr[2], c3 = ctr[3];
    uint32_t k0 = key[0], k1 = key[1];
    for (int r = 0; r < 10; r++) {
        if (r > 0) {
            k0 += PHILOX_W0;
            k1 += PHILOX_W1;
        }
        uint64_t p0 = (uint64_t)PHILOX_M0 * c0, p1 = (uint64_t)PHILOX_M1 * c2;
        uint32_t hi0 = (uint32_t)(p0 >> 32), lo0 = (uint32_t)p0;
        uint32_t hi1 = (uint32_t)(p1 >> 32), lo1 = (uint32_t)p1;
        c0 = hi1 ^ c1 ^ k0;
        c1 = lo1;
        c2 = hi0 ^ c3 ^ k1;
        c3 = lo0;
    }
    out[0] = c0;
    out[1] = c1;
    out[2] = c2;
    out[3] = c3;
}

gpdm_rng gpdm_rng_make(uint64_t seed, uint32_t chain)
{
    gpdm_rng r;
    r.key[0] = (uint32_t)(seed & 0xffffffffu);
    r.key[1] = chain;
    r.seed_hi = (uint32_t)(seed >> 32);
    return r;
}

void gpdm_rng_block(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t block,
                    uint32_t out[4])
{
    const uint32_t ctr[4] = {block, iteration, purpose, r.seed_hi};
    gpdm_philox4x32_10(ctr, r.key, out);
}

uint32_t gpdm_rng_u32(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k)
{
    uint32_t w[4];
    gpdm_rng_block(r, iteration, purpose, k >> 2, w);
    return w[k & 3];
}

double gpdm_rng_u01(uint32_t lo, uint32_t hi)
{
    uint64_t m = (((uint64_t)hi << 32) | lo) >> 12; /* 52 bits */
    return (double)(2 * m + 1) * 0x1p-53;           /* exact: 2m + 1 < 2^53 */
}

double gpdm_rng_uniform(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k)
{
    uint32_t w[4];
    gpdm_rng_block(r, iteration, purpose, k >> 1, w);
    unsigned h = 2 * (k & 1);
    return gpdm_rng_u01(w[h], w[h + 1]);
}

int gpdm_rng_int(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k, int lo, int hi)
{
    if (hi <= lo) return lo;
    double u = gpdm_rng_uniform(r, iteration, purpose, k);
    double span = (double)hi - (double)lo + 1.0;
    long v = (long)lo + (long)floor(u * span);
    return v > hi ? hi : (int)v; /* u < 1, so v <= hi; the guard is for span rounding */
}

/* ---- fdlibm kernels (FreeBSD msun e_log.c, k_sin.c, k_cos.c), constants as hex floats -- */
static const double LN2_HI = 0x1.62e42fee00000p-1, LN2_LO = 0x1.a39ef35793c76p-33;
static const double LG1 = 0x1.5555555555593p-1, LG2 = 0x1.999999997fa04p-2,
                    LG3 = 0x1.2492494229359p-2, LG4 = 0x1.c71c51d8e78afp-3,
                    LG5 = 0x1.7466496cb03dep-3, LG6 = 0x1.39a09d078c69fp-3,
                    LG7 = 0x1.2f112df3e5244p-3;
static const double S1 = -0x1.5555555555549p-3, S2 = 0x1.111111110f8a6p-7,
                    S3 = -0x1.a01a019c161d5p-13, S4 = 0x1.71de357b1fe7dp-19,
                    S5 = -0x1.ae5e68a2b9cebp-26, S6 = 0x1.5d93a5acfd57cp-33;
static const double C1 = 0x1.555555555554cp-5, C2 = -0x1.6c16c16c15177p-10,
                    C3 = 0x1.a01a019cb1590p-16, C4 = -0x1.27e4f809c52adp-22,
                    C5 = 0x1.1ee9ebdb4b1c4p-29, C6 = -0x1.8fae9be8838d4p-37;
static const double TWO_PI = 0x1.921fb54442d18p+2;
static const double SQRT1_2 = 0x1.6a09e667f3bcdp-1;

double gpdm_rng_log(double x)
{
    int e;
    double m = frexp(x, &e); /* x = m 2^e, m in [0.5, 1) */
    if (m < SQRT1_2) {
        m *= 2.0;
        e -= 1;
    }
    /* x = 2^e (1 + f), sqrt(1/2) <= 1 + f < sqrt(2); f exact (Sterbenz) */
    double f = m - 1.0;
    double dk = (double)e;
    double s = f / (2.0 + f);
    double z = s * s;
    double w = z * z;
    double t1 = w * (LG2 + w * (LG4 + w * LG6));
    double t2 = z * (LG1 + w * (LG3 + w * (LG5 + w * LG7)));
    double R = t2 + t1;
    double hfsq = 0.5 * f * f;
    return dk * LN2_HI - ((hfsq - (s * (hfsq + R) + dk * LN2_LO)) - f);
}

static double kernel_sin(double x)
{
    double z = x * x;
    double w = z * z;
    double r = S2 + z * (S3 + z * S4) + z * w * (S5 + z * S6);
    double v = z * x;
    return x + v * (S1 + z * r);
}

static double kernel_cos(double x)
{
    double z = x * x;
    double w = z * z;
    double r = z * (C1 + z * (C2 + z * C3)) + w * w * (C4 + z * (C5 + z * C6));
    double hz = 0.5 * z;
    w = 1.0 - hz;
    return w + (((1.0 - w) - hz) + z * r);
}

void gpdm_rng_sincos2pi(double u, double *s, double *c)
{
    double q = rint(4.0 * u); /* nearest quarter turn; 4u and rint are exact */
    double t = u - 0.25 * q;  /* exact, |t| <= 1/8 */
    double a = t * TWO_PI;    /* |a| <= pi/4: the kernels' range */
    double sa = kernel_sin(a), ca = kernel_cos(a);
    switch (((long)q) & 3) {
    case 0:
        *s = sa;
        *c = ca;
        break;
    case 1:
        *s = ca;
        *c = -sa;
        break;
    case 2:
        *s = -sa;
        *c = -ca;
        break;
    default:
        *s = -ca;
        *c = sa;
        break;
    }
}

void gpdm_rng_box_muller(double u1, double u2, double out[2])
{
    double r = sqrt(-2.0 * gpdm_rng_log(u1));
    double s, c;
    gpdm_rng_sincos2pi(u2, &s, &c);
    out[0] = r * c;
    out[1] = r * s;
}

static void normal_pair(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t block,
                        double z[2])
{
    uint32_t w[4];
    gpdm_rng_block(r, iteration, purpose, block, w);
    gpdm_rng_box_muller(gpdm_rng_u01(w[0], w[1]), gpdm_rng_u01(w[2], w[3]), z);
}

double gpdm_rng_normal(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k)
{
    double z[2];
    normal_pair(r, iteration, purpose, k >> 1, z);
    return z[k & 1];
}

void gpdm_rng_normals(gpdm_rng r, uint32_t iteration, uint32_t purpose, uint32_t k0, int n,
                      double *out)
{
    int j = 0;
    double z[2];
    if (n <= 0) return;
    if (k0 & 1) { /* odd start: second half of the first pair */
        normal_pair(r, iteration, purpose, k0 >> 1, z);
        out[j++] = z[1];
    }
    for (; j + 1 < n; j += 2) {
        normal_pair(r, iteration, purpose, (k0 + (uint32_t)j) >> 1, z);
        out[j] = z[0];
        out[j + 1] = z[1];
    }
    if (j < n) {
        normal_pair(r, iteration, purpose, (k0 + (uint32_t)j) >> 1, z);
        out[j] = z[0];
    }
}
