/* test_util: shared helpers for the CTest executables. */
#define _GNU_SOURCE
#include "test_util.h"

#include "cl/cl_util.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

int test_passed, test_failed;

int test_check_at(int cond, const char *file, int line, const char *fmt, ...)
{
    if (cond) {
        test_passed++;
        return 1;
    }
    test_failed++;
    fprintf(stderr, "FAIL %s:%d: ", file, line);
    va_list ap;
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    return 0;
}

int test_close_at(double got, double ref, double rtol, double atol, const char *what,
                  const char *file, int line)
{
    double ae = fabs(got - ref);
    int ok = isfinite(got) && ae <= atol + rtol * fabs(ref);
    if (ok) {
        test_passed++;
        return 1;
    }
    test_failed++;
    fprintf(stderr, "FAIL %s:%d: %s: reference %.17g got %.17g abs err %.3g rel err %.3g\n",
            file, line, what, ref, got, ae, ref != 0 ? ae / fabs(ref) : ae);
    return 0;
}

const char *test_data(const char *rel)
{
    static char buf[8][4096];
    static int slot;
    const char *dir = getenv("GPDM_DATA_DIR");
    if (!dir || !*dir) dir = "../shared/data";
    char *b = buf[slot++ % 8];
    snprintf(b, sizeof buf[0], "%s/%s", dir, rel);
    return b;
}

void test_require_data(void)
{
    struct stat st;
    if (stat(test_data("cmu/07.asf"), &st) != 0) {
        printf("SKIP: no CMU data at %s (set GPDM_DATA_DIR or run scripts/get-data)\n",
               test_data("cmu"));
        exit(77);
    }
}

const char *test_tmpdir(void)
{
    static char buf[256];
    snprintf(buf, sizeof buf, "/tmp/gpdm-test-XXXXXX");
    if (!mkdtemp(buf)) {
        perror("mkdtemp");
        exit(1);
    }
    return buf;
}

int test_write_file(const char *path, const char *text, size_t len)
{
    FILE *f = fopen(path, "wb");
    if (!f) return -1;
    size_t n = fwrite(text, 1, len, f);
    return (fclose(f) == 0 && n == len) ? 0 : -1;
}

char *test_read_file(const char *path, size_t *len)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    size_t cap = 4096, n = 0;
    char *b = malloc(cap);
    for (;;) {
        if (n + 1 >= cap) b = realloc(b, cap *= 2);
        size_t r = fread(b + n, 1, cap - 1 - n, f);
        if (r == 0) break;
        n += r;
    }
    fclose(f);
    b[n] = '\0';
    if (len) *len = n;
    return b;
}

double test_urand(uint64_t *s)
{
    uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    z ^= z >> 31;
    return (double)(z >> 11) * (2.0 / 9007199254740992.0) - 1.0;
}

int test_summary(void)
{
    printf("%d passed, %d failed\n", test_passed, test_failed);
    return test_failed ? 1 : 0;
}

int test_cl_open(gpdm_cl_ctx *ctx)
{
    gpdm_err err = {0};
    int st = gpdm_cl_ctx_init(ctx, NULL, &err);
    if (st == GPDM_ERR_NO_OPENCL) {
        printf("SKIP: %s\n", err.msg);
        return 77;
    }
    if (!CHECK(st == GPDM_OK, "gpdm_cl_ctx_init: %s", err.msg)) return test_summary();
    printf("device: %s (platform %s), fp64 %s\n", ctx->info.name, ctx->platform_name,
           ctx->info.fp64 ? "yes" : "no");
    if (!ctx->info.fp64) {
        gpdm_cl_ctx_free(ctx);
        printf("SKIP: device has no fp64\n");
        return 77;
    }
    return -1;
}
