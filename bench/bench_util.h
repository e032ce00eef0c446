/* bench_util: small helpers shared by the benchmarks: a monotonic timer, summary statistics
 * of repeated timings (min, median, quartiles, IQR), the host/device banner, the dgemm
 * ceiling measured through cblas_dgemm, and CSV output. Not part of libgpdm. */
#ifndef GPDM_BENCH_UTIL_H
#define GPDM_BENCH_UTIL_H

#include <stdio.h>

/* Seconds from CLOCK_MONOTONIC (arbitrary origin). */
double gpdm_bench_now(void);

typedef struct gpdm_bench_stats {
    int n;
    double min, q1, median, q3, max, mean;
    double iqr; /* q3 - q1 */
} gpdm_bench_stats;

/* Statistics of n samples (n >= 1; the array is sorted in place). Quartiles by linear
 * interpolation between order statistics (the "type 7" rule of R and numpy). */
void gpdm_bench_stats_compute(double *samples, int n, gpdm_bench_stats *out /* OUT */);

/* Host facts on fp, one "# key: value" line each: date, CPU model, online cores, OpenBLAS
 * configuration and threads; then "# device: DEVICE" when device is not NULL. */
void gpdm_bench_banner(FILE *fp, const char *device);

/* Achieved GFLOP/s of cblas_dgemm on n x n x n (2 n^3 flops), best of reps after one
 * warm-up. Returns < 0 when the matrices cannot be allocated. */
double gpdm_bench_dgemm_gflops(int n, int reps);

/* Uniform in [-1, 1) from a 64-bit LCG state (deterministic across platforms). */
double gpdm_bench_urand(unsigned long long *s);

/* Smooth synthetic latents, N frames x q (column-major, X[t + d N]): three sinusoids per
 * coordinate with a period near 105 frames (a walk cycle's shape) plus noise 0.005, drawn
 * from the state s (bench_energy's and bench_layout's model). */
void gpdm_bench_walk_latents(double *X, int N, int q, unsigned long long *s);

/* CSV: a header line of comma-separated names, then rows. Strings are written as they are
 * (the callers pass names without commas or quotes). */
void gpdm_bench_csv_header(FILE *fp, const char *const *cols, int ncols);
void gpdm_bench_csv_row(FILE *fp, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

#endif
