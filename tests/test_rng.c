/* test_rng: gpdm_rng against Random123 (known-answer vectors from Random123's
 * tests/kat_vectors, and its philox4x32 as an oracle on random inputs), the documented
 * (seed, chain, iteration, purpose, index) mapping, exact uniforms, accuracy of the
 * portable log and sin/cos against long-double references, normal moments over 1e6 draws
 * within 4 Monte Carlo standard errors, and chain streams independent of the chain count. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <Random123/philox.h>

#include "core/gpdm_rng.h"
#include "test_util.h"

static void test_kat(void)
{
    /* Random123 tests/kat_vectors, "philox4x32 10" lines: ctr[4] key[2] -> out[4] */
    static const uint32_t kat[3][10] = {
        {0, 0, 0, 0, 0, 0, 0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8},
        {0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff, 0xffffffff, 0x408f276d,
         0x41c83b0e, 0xa20bc7c6, 0x6d5451fd},
        {0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344, 0xa4093822, 0x299f31d0, 0xd16cfe09,
         0x94fdcceb, 0x5001e420, 0x24126ea1},
    };
    for (int t = 0; t < 3; t++) {
        uint32_t out[4];
        gpdm_philox4x32_10(kat[t], kat[t] + 4, out);
        CHECK(memcmp(out, kat[t] + 6, sizeof out) == 0,
              "KAT %d: got %08x %08x %08x %08x want %08x %08x %08x %08x", t, out[0], out[1], out[2],
              out[3], kat[t][6], kat[t][7], kat[t][8], kat[t][9]);
        philox4x32_ctr_t c = {{kat[t][0], kat[t][1], kat[t][2], kat[t][3]}};
        philox4x32_key_t k = {{kat[t][4], kat[t][5]}};
        philox4x32_ctr_t r = philox4x32(c, k);
        CHECK(memcmp(r.v, kat[t] + 6, sizeof out) == 0, "Random123 itself disagrees on KAT %d", t);
    }
    /* oracle on random (ctr, key) */
    uint64_t s = 12345;
    int bad = 0;
    for (int t = 0; t < 20000; t++) {
        uint32_t ctr[4], key[2], out[4];
        for (int i = 0; i < 4; i++)
            ctr[i] = (uint32_t)(test_urand(&s) * 2147483648.0 + 2147483648.0);
        for (int i = 0; i < 2; i++)
            key[i] = (uint32_t)(test_urand(&s) * 2147483648.0 + 2147483648.0);
        gpdm_philox4x32_10(ctr, key, out);
        philox4x32_ctr_t c = {{ctr[0], ctr[1], ctr[2], ctr[3]}};
        philox4x32_key_t k = {{key[0], key[1]}};
        philox4x32_ctr_t r = philox4x32(c, k);
        bad += memcmp(out, r.v, sizeof out) != 0;
    }
    CHECK(bad == 0, "philox4x32-10 vs Random123 oracle: %d of 20000 random inputs differ", bad);
}

static void test_mapping(void)
{
    const uint64_t seed = 0x0123456789abcdefull;
    const uint32_t chain = 77, it = 1000, purpose = GPDM_RNG_SUB(GPDM_RNG_EPS_INIT, 3);
    gpdm_rng r = gpdm_rng_make(seed, chain);
    uint32_t w[4];
    gpdm_rng_block(r, it, purpose, 5, w);
    philox4x32_ctr_t c = {{5, it, purpose, (uint32_t)(seed >> 32)}};
    philox4x32_key_t k = {{(uint32_t)seed, chain}};
    philox4x32_ctr_t o = philox4x32(c, k);
    CHECK(memcmp(w, o.v, sizeof w) == 0,
          "block = philox4x32((b, it, purpose, seed_hi), (seed_lo, chain))");
    int ok = 1;
    for (uint32_t j = 0; j < 4; j++)
        ok &= gpdm_rng_u32(r, it, purpose, 20 + j) == w[j];
    CHECK(ok, "u32 draw k = word k&3 of block k>>2");
    CHECK(gpdm_rng_uniform(r, it, purpose, 10) == gpdm_rng_u01(w[0], w[1]) &&
              gpdm_rng_uniform(r, it, purpose, 11) == gpdm_rng_u01(w[2], w[3]),
          "uniform draw k from words 2(k&1), 2(k&1)+1 of block k>>1");
    double z[2];
    gpdm_rng_box_muller(gpdm_rng_u01(w[0], w[1]), gpdm_rng_u01(w[2], w[3]), z);
    CHECK(gpdm_rng_normal(r, it, purpose, 10) == z[0] &&
              gpdm_rng_normal(r, it, purpose, 11) == z[1],
          "normal draw k: Box-Muller of block k>>1, cos for even k, sin for odd");
    /* gpdm_rng_normals = per-draw, for odd and even starts and odd/even lengths */
    double buf[40];
    int same = 1;
    for (uint32_t k0 = 0; k0 < 4; k0++)
        for (int n = 0; n <= 9; n++) {
            for (int j = 0; j < 40; j++)
                buf[j] = -999;
            gpdm_rng_normals(r, it, GPDM_RNG_MOMENTUM, k0, n, buf);
            for (int j = 0; j < n; j++)
                same &= buf[j] == gpdm_rng_normal(r, it, GPDM_RNG_MOMENTUM, k0 + (uint32_t)j);
            same &= buf[n] == -999;
        }
    CHECK(same, "gpdm_rng_normals(k0, n) equals the per-draw normals and writes exactly n");
    /* every input word matters */
    uint32_t a[4], b[4];
    gpdm_rng_block(gpdm_rng_make(seed, chain), it, 1, 0, a);
    gpdm_rng_block(gpdm_rng_make(seed + (1ull << 32), chain), it, 1, 0, b);
    CHECK(memcmp(a, b, sizeof a) != 0, "the seed's high word changes the stream");
    gpdm_rng_block(gpdm_rng_make(seed, chain + 1), it, 1, 0, b);
    CHECK(memcmp(a, b, sizeof a) != 0, "the chain changes the stream");
    gpdm_rng_block(gpdm_rng_make(seed, chain), it + 1, 1, 0, b);
    CHECK(memcmp(a, b, sizeof a) != 0, "the iteration changes the stream");
    gpdm_rng_block(gpdm_rng_make(seed, chain), it, 2, 0, b);
    CHECK(memcmp(a, b, sizeof a) != 0, "the purpose changes the stream");
}

static void test_uniform(void)
{
    CHECK(gpdm_rng_u01(0, 0) == 0x1p-53, "smallest uniform is 2^-53 (got %.17g)",
          gpdm_rng_u01(0, 0));
    double top = gpdm_rng_u01(0xffffffffu, 0xffffffffu);
    CHECK(top == 1.0 - 0x1p-53 && top < 1.0, "largest uniform is 1 - 2^-53 (got %.17g)", top);
    CHECK(gpdm_rng_u01(0xfffu, 0) == 0x1p-53, "the low 12 bits are dropped");
    CHECK(gpdm_rng_u01(0x1000u, 0) == 3 * 0x1p-53, "bit 12 is the lowest used");
    gpdm_rng r = gpdm_rng_make(2024, 3);
    const int N = 1000000;
    double s = 0, s2 = 0;
    int outside = 0, bins[10] = {0};
    for (int k = 0; k < N; k++) {
        double u = gpdm_rng_uniform(r, 7, GPDM_RNG_TEST, (uint32_t)k);
        outside += !(u > 0 && u < 1);
        s += u;
        s2 += u * u;
        bins[(int)(u * 10)]++;
    }
    CHECK(outside == 0, "%d of %d uniforms outside (0, 1)", outside, N);
    double mean = s / N, var = s2 / N - mean * mean;
    CHECK(fabs(mean - 0.5) < 4 * sqrt(1.0 / 12 / N), "uniform mean %.6f (4 MCSE %.2g)", mean,
          4 * sqrt(1.0 / 12 / N));
    CHECK(fabs(var - 1.0 / 12) < 4 * sqrt(1.0 / 180 / N), "uniform variance %.6f", var);
    int binbad = 0;
    for (int b = 0; b < 10; b++)
        binbad += fabs(bins[b] - N / 10.0) > 4 * sqrt(N * 0.1 * 0.9);
    CHECK(binbad == 0, "%d of 10 deciles off by more than 4 sd", binbad);
    /* integers */
    int cnt[5] = {0}, bad = 0;
    for (int k = 0; k < 50000; k++) {
        int v = gpdm_rng_int(r, 8, GPDM_RNG_TEST, (uint32_t)k, 3, 7);
        if (v < 3 || v > 7)
            bad++;
        else
            cnt[v - 3]++;
    }
    int cbad = 0;
    for (int b = 0; b < 5; b++)
        cbad += fabs(cnt[b] - 10000.0) > 4 * sqrt(50000 * 0.2 * 0.8);
    CHECK(bad == 0 && cbad == 0, "gpdm_rng_int in [3, 7]: %d outside, %d counts off", bad, cbad);
    CHECK(gpdm_rng_int(r, 0, 0, 0, 5, 5) == 5 && gpdm_rng_int(r, 0, 0, 0, 5, 2) == 5,
          "gpdm_rng_int with hi <= lo returns lo");
}

/* |got - ref| in units of the last place of ref rounded to double. */
static double ulps(double got, long double ref)
{
    double r = (double)ref;
    double u = nextafter(fabs(r), INFINITY) - fabs(r);
    if (r == 0) return got == 0 ? 0 : INFINITY;
    return (double)(fabsl((long double)got - ref) / u);
}

static void test_math(void)
{
    /* inputs: uniforms from the generator plus edge cases of the reductions */
    double worst_log = 0, worst_sin = 0, worst_cos = 0, wl_at = 0, ws_at = 0, wc_at = 0;
    const long double TWO_PI_L = 6.283185307179586476925286766559005768L;
    gpdm_rng r = gpdm_rng_make(99, 0);
    const int N = 300000;
    for (int k = 0; k < N + 40; k++) {
        double u;
        if (k < N) {
            u = gpdm_rng_uniform(r, 1, GPDM_RNG_TEST, (uint32_t)k);
        } else {
            static const double edge[20] = {0x1p-53,
                                            1 - 0x1p-53,
                                            0.125,
                                            0.375,
                                            0.625,
                                            0.875,
                                            0.25,
                                            0.5,
                                            0.75,
                                            0.70710678118654746,
                                            0.70710678118654757,
                                            0.5 + 0x1p-53,
                                            0.5 - 0x1p-54,
                                            1e-300,
                                            3e-5,
                                            0.999999,
                                            0.125 + 0x1p-53,
                                            0.125 - 0x1p-55,
                                            1.0,
                                            0x1p-30};
            int e = (k - N) % 20;
            u = (k - N) < 20 ? edge[e] : nextafter(edge[e], 0.0);
        }
        double lg = gpdm_rng_log(u), s, c;
        gpdm_rng_sincos2pi(u, &s, &c);
        if (u < 1) {
            double el = ulps(lg, logl((long double)u));
            if (el > worst_log) worst_log = el, wl_at = u;
        } else {
            CHECK(lg == 0, "log(1) = 0 exactly (got %g)", lg);
        }
        /* reference: the exact quarter-turn reduction t = u - q/4 (exact in double, so
         * the reference does not lose the low bits near the zeros as 2 pi u would), then
         * sinl/cosl of 2 pi t in long double and the quadrant's rotation */
        double q = rint(4.0 * u), t = u - 0.25 * q;
        long double a = TWO_PI_L * (long double)t, sa = sinl(a), ca = cosl(a), rs, rc;
        switch (((long)q) & 3) {
        case 0: rs = sa, rc = ca; break;
        case 1: rs = ca, rc = -sa; break;
        case 2: rs = -sa, rc = -ca; break;
        default: rs = -ca, rc = sa; break;
        }
        /* at exact zeros (t == 0) the result must be an exact zero */
        double es = rs == 0 ? (s == 0 ? 0 : INFINITY) : ulps(s, rs);
        double ec = rc == 0 ? (c == 0 ? 0 : INFINITY) : ulps(c, rc);
        if (es > worst_sin) worst_sin = es, ws_at = u;
        if (ec > worst_cos) worst_cos = ec, wc_at = u;
    }
    printf("portable log: max %.3f ulp (at %.17g); sin(2 pi u): %.3f ulp (at %.17g); "
           "cos(2 pi u): %.3f ulp (at %.17g)\n",
           worst_log, wl_at, worst_sin, ws_at, worst_cos, wc_at);
    CHECK(worst_log <= 1.0, "log within 1 ulp (%.3f)", worst_log);
    CHECK(worst_sin <= 2.0 && worst_cos <= 2.0, "sin/cos(2 pi u) within 2 ulp (%.3f, %.3f)",
          worst_sin, worst_cos);
    /* general positive x for log (the host copy is used elsewhere only on (0, 1]) */
    double wg = 0;
    uint64_t st = 5;
    for (int k = 0; k < 20000; k++) {
        double x = exp(40 * test_urand(&st));
        double e = ulps(gpdm_rng_log(x), logl((long double)x));
        if (e > wg) wg = e;
    }
    CHECK(wg <= 1.0, "log within 1 ulp on exp(U(-40, 40)) (%.3f)", wg);
}

static void test_normal(void)
{
    const int N = 1000000;
    gpdm_rng r = gpdm_rng_make(0xfeedfacecafebeefull, 12);
    double *z = malloc(sizeof(double) * N);
    if (!z) {
        CHECK(0, "out of memory");
        return;
    }
    gpdm_rng_normals(r, 3, GPDM_RNG_MOMENTUM, 0, N, z);
    double s = 0, s2 = 0, s3 = 0, s4 = 0, zmax = 0;
    long below = 0, pairs_c = 0;
    int bad = 0;
    for (int k = 0; k < N; k++) {
        double v = z[k];
        bad += !isfinite(v);
        s += v;
        s2 += v * v;
        s3 += v * v * v;
        s4 += v * v * v * v;
        below += v < 1.959963984540054;
        if (fabs(v) > zmax) zmax = fabs(v);
    }
    (void)pairs_c;
    double mean = s / N, m2 = s2 / N, skew = s3 / N, kurt = s4 / N;
    CHECK(bad == 0, "%d non-finite normals", bad);
    CHECK(fabs(mean) < 4 / sqrt((double)N), "normal mean %.5f (4 MCSE %.4f)", mean,
          4 / sqrt((double)N));
    CHECK(fabs(m2 - 1) < 4 * sqrt(2.0 / N), "normal E z^2 %.5f (4 MCSE %.4f)", m2,
          4 * sqrt(2.0 / N));
    CHECK(fabs(skew) < 4 * sqrt(15.0 / N), "normal E z^3 %.5f", skew);
    CHECK(fabs(kurt - 3) < 4 * sqrt(96.0 / N), "normal E z^4 %.5f", kurt);
    double p = (double)below / N;
    CHECK(fabs(p - 0.975) < 4 * sqrt(0.975 * 0.025 / N), "P(z < 1.96) = %.5f", p);
    CHECK(zmax <= 8.5717, "|z| <= sqrt(-2 log 2^-53) (max %.4f)", zmax);
    /* the two halves of a pair are uncorrelated, and so are neighbouring chains */
    double c01 = 0, cch = 0;
    for (int k = 0; k + 1 < N; k += 2)
        c01 += z[k] * z[k + 1];
    c01 /= N / 2;
    CHECK(fabs(c01) < 4 / sqrt(N / 2.0), "corr(cos, sin halves) %.5f", c01);
    gpdm_rng r2 = gpdm_rng_make(0xfeedfacecafebeefull, 13);
    for (int k = 0; k < 100000; k++)
        cch += z[k] * gpdm_rng_normal(r2, 3, GPDM_RNG_MOMENTUM, (uint32_t)k);
    cch /= 100000;
    CHECK(fabs(cch) < 4 / sqrt(100000.0), "corr(chain 12, chain 13) %.5f", cch);
    printf("normals: mean %.5f, E z^2 %.5f, E z^3 %.5f, E z^4 %.5f, P(z<1.96) %.5f, max |z| %.3f\n",
           mean, m2, skew, kurt, p, zmax);
    free(z);
}

/* Chain c's draws are the same whether 7 or 256 chains draw, in any order. */
static void test_chain_count(void)
{
    const uint64_t seed = 42;
    const int n = 13, iters = 5;
    double *a = malloc(sizeof(double) * 7 * iters * n);
    double *b = malloc(sizeof(double) * 256 * iters * n);
    if (!a || !b) {
        CHECK(0, "out of memory");
        free(a), free(b);
        return;
    }
    for (int it = 0; it < iters; it++)
        for (int c = 0; c < 7; c++)
            gpdm_rng_normals(gpdm_rng_make(seed, (uint32_t)c), (uint32_t)it, GPDM_RNG_MOMENTUM, 0,
                             n, a + ((size_t)c * iters + it) * n);
    for (int c = 255; c >= 0; c--) /* other order: chain-major, reversed */
        for (int it = iters - 1; it >= 0; it--)
            for (int d = 0; d < n; d++)
                b[((size_t)c * iters + it) * n + d] = gpdm_rng_normal(
                    gpdm_rng_make(seed, (uint32_t)c), (uint32_t)it, GPDM_RNG_MOMENTUM, (uint32_t)d);
    CHECK(memcmp(a, b, sizeof(double) * 7 * iters * n) == 0,
          "first 7 chains of 256 draw exactly what 7 chains draw");
    free(a);
    free(b);
}

int main(void)
{
    test_kat();
    test_mapping();
    test_uniform();
    test_math();
    test_normal();
    test_chain_count();
    return test_summary();
}
