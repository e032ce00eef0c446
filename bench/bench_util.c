/* bench_util: see bench_util.h. */
#include <math.h>
#include "bench_util.h"

#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <cblas.h>

double gpdm_bench_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int cmp_double(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static double quantile(const double *s, int n, double p)
{
    const double h = (n - 1) * p;
    const int lo = (int)h;
    const int hi = lo + 1 < n ? lo + 1 : lo;
    return s[lo] + (h - lo) * (s[hi] - s[lo]);
}

void gpdm_bench_stats_compute(double *samples, int n, gpdm_bench_stats *out)
{
    memset(out, 0, sizeof *out);
    if (n < 1) return;
    qsort(samples, (size_t)n, sizeof *samples, cmp_double);
    double sum = 0;
    for (int i = 0; i < n; i++) sum += samples[i];
    out->n = n;
    out->min = samples[0];
    out->max = samples[n - 1];
    out->mean = sum / n;
    out->q1 = quantile(samples, n, 0.25);
    out->median = quantile(samples, n, 0.5);
    out->q3 = quantile(samples, n, 0.75);
    out->iqr = out->q3 - out->q1;
}

void gpdm_bench_banner(FILE *fp, const char *device)
{
    char when[64] = "?";
    time_t t = time(NULL);
    struct tm tmv;
    if (gmtime_r(&t, &tmv)) strftime(when, sizeof when, "%Y-%m-%dT%H:%M:%SZ", &tmv);
    char cpu[256] = "?";
    FILE *ci = fopen("/proc/cpuinfo", "r");
    if (ci) {
        char line[512];
        while (fgets(line, sizeof line, ci)) {
            if (!strncmp(line, "model name", 10)) {
                const char *c = strchr(line, ':');
                if (c) {
                    c++;
                    while (*c == ' ' || *c == '\t') c++;
                    snprintf(cpu, sizeof cpu, "%s", c);
                    cpu[strcspn(cpu, "\r\n")] = '\0';
                }
                break;
            }
        }
        fclose(ci);
    }
    fprintf(fp, "# date: %s\n", when);
    fprintf(fp, "# cpu: %s, %ld cores online\n", cpu, sysconf(_SC_NPROCESSORS_ONLN));
    fprintf(fp, "# openblas: %s, %d threads\n", openblas_get_config(),
            openblas_get_num_threads());
    if (device) fprintf(fp, "# device: %s\n", device);
}

double gpdm_bench_dgemm_gflops(int n, int reps)
{
    const size_t nn = (size_t)n * (size_t)n;
    double *a = malloc(nn * sizeof *a), *b = malloc(nn * sizeof *b), *c = malloc(nn * sizeof *c);
    if (!a || !b || !c) {
        free(a), free(b), free(c);
        return -1.0;
    }
    for (size_t i = 0; i < nn; i++) {
        a[i] = (double)(i % 17) * 0.01 - 0.08;
        b[i] = (double)(i % 13) * 0.02 - 0.12;
        c[i] = 0.0;
    }
    double best = 1e300;
    for (int r = 0; r <= reps; r++) {
        const double t0 = gpdm_bench_now();
        cblas_dgemm(CblasColMajor, CblasNoTrans, CblasNoTrans, n, n, n, 1.0, a, n, b, n, 0.0, c,
                    n);
        const double dt = gpdm_bench_now() - t0;
        if (r > 0 && dt < best) best = dt; /* r = 0 is the warm-up */
    }
    free(a), free(b), free(c);
    return 2.0 * (double)n * (double)n * (double)n / best * 1e-9;
}

void gpdm_bench_csv_header(FILE *fp, const char *const *cols, int ncols)
{
    for (int i = 0; i < ncols; i++) fprintf(fp, "%s%s", i ? "," : "", cols[i]);
    fputc('\n', fp);
}

void gpdm_bench_csv_row(FILE *fp, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vfprintf(fp, fmt, ap);
    va_end(ap);
    fputc('\n', fp);
}

double gpdm_bench_urand(unsigned long long *s)
{
    *s = *s * 6364136223846793005ull + 1442695040888963407ull;
    return (double)(*s >> 11) * (1.0 / 9007199254740992.0) * 2.0 - 1.0;
}

void gpdm_bench_walk_latents(double *X, int N, int q, unsigned long long *s)
{
    for (int d = 0; d < q; d++) {
        double amp[3], om[3], ph[3];
        for (int j = 0; j < 3; j++) {
            amp[j] = (0.3 + 0.5 * fabs(gpdm_bench_urand(s))) / (j + 1);
            om[j] = (j + 1) * (2 * 3.14159265358979 / 105.0) * (1 + 0.1 * gpdm_bench_urand(s));
            ph[j] = 3.0 * gpdm_bench_urand(s);
        }
        for (int t = 0; t < N; t++) {
            double v = 0.005 * gpdm_bench_urand(s);
            for (int j = 0; j < 3; j++) v += amp[j] * sin(om[j] * t + ph[j]);
            X[t + (size_t)d * N] = v;
        }
    }
}
