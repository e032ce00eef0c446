/* sample_impl.h: what the two halves of the sampling module share (internal; sample.c runs
 * the pipeline, sample_write.c decodes and writes its result). */
#ifndef GPDM_SAMPLE_IMPL_H
#define GPDM_SAMPLE_IMPL_H

#include <math.h>
#include <stddef.h>
#include <time.h>

static inline double gpdm_sample_now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* every element v[r + i stride], i < n, r < rows, is finite */
static inline int gpdm_sample_all_finite(const double *v, size_t n, size_t stride, size_t rows)
{
    for (size_t i = 0; i < n; i++)
        for (size_t r = 0; r < rows; r++)
            if (!isfinite(v[r + i * stride])) return 0;
    return 1;
}

#endif
