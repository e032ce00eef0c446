/* test_vmath: gpdm_vexp_scaled (core/gpdm_vmath.h) against libm's exp.
 *
 *  1. Every length 0 .. 37 (the 4-wide body and every tail), arguments over the kernels'
 *     range [-60, 0] and scales 1 and 0.37: |v - s exp(x)| <= 4 ulp of s exp(x) (glibc's
 *     stated bound for libmvec's exp; libm's own is < 1 ulp, so the bound holds on either
 *     path). The largest error in ulp is printed with the path taken.
 *  2. The far tail: arguments down to -745 (subnormal results, exp underflowing to 0) and
 *     up to +700 stay finite and within 4 ulp, or 4 ulp of the smallest subnormal.
 *  3. Arguments at exactly 0 give exactly the scale (K's diagonal entries of the RBF part).
 *  4. The values do not depend on where an entry sits in the array (the objective builds
 *     column runs of every length): the same argument at offsets 0 .. 7 of runs of lengths
 *     1 .. 12 gives the same bits as in a run of 4 when the vector path is taken, and libm's
 *     bits in the tail positions. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "core/gpdm_vmath.h"
#include "test_util.h"

static double ulps(double got, double ref)
{
    double u = fabs(nextafter(ref, INFINITY) - ref);
    if (!(u > 0.0)) u = DBL_TRUE_MIN;
    return fabs(got - ref) / u;
}

int main(void)
{
    uint64_t rs = 7;
    double v[64], x[64], worst = 0.0;
    printf("path: %s\n", gpdm_vexp_vectorised() ? "libmvec AVX2" : "libm");
    for (int rep = 0; rep < 200; rep++)
        for (int n = 0; n <= 37; n++)
            for (int si = 0; si < 2; si++) {
                const double s = si ? 0.37 : 1.0;
                for (int i = 0; i < n; i++) x[i] = v[i] = -30.0 * (1.0 + test_urand(&rs));
                v[n] = 12345.0; /* past the end: untouched */
                gpdm_vexp_scaled(n, v, s);
                CHECK(v[n] == 12345.0, "n %d: wrote past the end", n);
                for (int i = 0; i < n; i++) {
                    double e = ulps(v[i], s * exp(x[i]));
                    worst = fmax(worst, e);
                    if (!(e <= 4.0)) {
                        CHECK(0, "n %d, i %d: exp(%.17g) * %g = %.17g, libm %.17g (%.1f ulp)", n,
                              i, x[i], s, v[i], s * exp(x[i]), e);
                        break;
                    }
                }
            }
    printf("[-60, 0], lengths 0..37: largest error %.2f ulp of libm's\n", worst);
    CHECK(worst <= 4.0, "largest error %.2f ulp", worst);

    /* 2. the far tail */
    static const double far[] = {-745.0, -744.4, -720.5, -708.4, -708.3, -700.0, -300.0,
                                 -1e-300, 1e-300, 1.0, 300.0, 700.0};
    const int nf = (int)(sizeof far / sizeof far[0]);
    memcpy(v, far, sizeof far);
    gpdm_vexp_scaled(nf, v, 1.0);
    for (int i = 0; i < nf; i++) {
        double ref = exp(far[i]);
        CHECK(isfinite(v[i]) && (ulps(v[i], ref) <= 4.0 || fabs(v[i] - ref) <= 4 * DBL_TRUE_MIN),
              "exp(%g) = %.17g, libm %.17g", far[i], v[i], ref);
    }

    /* 3. zero arguments */
    for (int i = 0; i < 9; i++) v[i] = 0.0;
    gpdm_vexp_scaled(9, v, 2.5);
    int exact = 1;
    for (int i = 0; i < 9; i++) exact &= v[i] == 2.5;
    CHECK(exact, "exp(0) * 2.5 is 2.5 in every position");

    /* 4. position independence */
    const double a = -3.141592653589793;
    double ref4[4] = {a, a, a, a}, refl = exp(a) * 0.5;
    gpdm_vexp_scaled(4, ref4, 0.5);
    int same = 1;
    for (int n = 1; n <= 12; n++)
        for (int off = 0; off < n && off < 8; off++) {
            for (int i = 0; i < n; i++) v[i] = -1.0;
            v[off] = a;
            gpdm_vexp_scaled(n, v, 0.5);
            double want = off < n - n % 4 ? ref4[0] : refl;
            same &= memcmp(&v[off], &want, sizeof want) == 0;
        }
    CHECK(same, "an entry's value depends only on its argument and whether it is in the tail");
    return test_summary();
}
