/* gpdm_vmath: see the header. */
#include "core/gpdm_vmath.h"

#include <math.h>

static void vexp_libm(int n, double *v, double scale)
{
    for (int i = 0; i < n; i++) v[i] = scale * exp(v[i]);
}

#if defined(GPDM_HAVE_LIBMVEC) && defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#include <immintrin.h>

/* glibc's libmvec, AVX2 variant of exp (the vector ABI name; declared here because
 * <math.h> declares it only under -ffast-math). */
__m256d _ZGVdN4v_exp(__m256d x);

__attribute__((target("avx2"))) static void vexp_avx2(int n, double *v, double scale)
{
    const __m256d s = _mm256_set1_pd(scale);
    int i = 0;
    for (; i + 4 <= n; i += 4)
        _mm256_storeu_pd(v + i, _mm256_mul_pd(s, _ZGVdN4v_exp(_mm256_loadu_pd(v + i))));
    vexp_libm(n - i, v + i, scale);
}

int gpdm_vexp_vectorised(void) { return __builtin_cpu_supports("avx2") ? 1 : 0; }

void gpdm_vexp_scaled(int n, double *v, double scale)
{
    if (gpdm_vexp_vectorised())
        vexp_avx2(n, v, scale);
    else
        vexp_libm(n, v, scale);
}
#else
int gpdm_vexp_vectorised(void) { return 0; }

void gpdm_vexp_scaled(int n, double *v, double scale) { vexp_libm(n, v, scale); }
#endif
