/* test_util: checks with counters, tolerances, data paths and seeded fills shared by the
 * tests. Every test ends with test_summary(), which prints "N passed, N failed" and
 * returns the exit status (0 all passed, 1 any failed). */
#ifndef GPDM_TEST_UTIL_H
#define GPDM_TEST_UTIL_H

#include <stddef.h>
#include <stdint.h>

extern int test_passed, test_failed;

/* Records one check; prints "FAIL file:line: msg" when cond is false. Returns cond. */
int test_check_at(int cond, const char *file, int line, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));
#define CHECK(cond, ...) test_check_at(!!(cond), __FILE__, __LINE__, __VA_ARGS__)

/* |got - ref| <= atol + rtol * |ref|; prints index, reference, got, errors on failure. */
int test_close_at(double got, double ref, double rtol, double atol, const char *what,
                  const char *file, int line);
#define CHECK_CLOSE(got, ref, rtol, atol, what) \
    test_close_at((got), (ref), (rtol), (atol), (what), __FILE__, __LINE__)

/* Path of a file in the data folder (GPDM_DATA_DIR, else ../shared/data). Returns a static
 * buffer rotated among 8 slots. */
const char *test_data(const char *rel);
/* Exits 77 (skip) with a message if the data folder has no cmu/ folder. */
void test_require_data(void);

/* A fresh empty temporary directory (removed by nobody: under /tmp). */
const char *test_tmpdir(void);
/* Writes text to path (creating it); returns 0 on success. */
int test_write_file(const char *path, const char *text, size_t len);
/* Reads a whole file; returns malloc'd buffer (NUL-terminated) and its length, or NULL. */
char *test_read_file(const char *path, size_t *len);

/* Deterministic uniform [-1,1) numbers (splitmix64). */
double test_urand(uint64_t *state);

int test_summary(void);

/* The OpenCL tests' start: opens the default device into ctx and prints "device: NAME
 * (platform P), fp64 yes|no". Returns -1 to go on, else the exit status to return at once:
 * 77 (skip: no OpenCL, or a device without fp64 - ctx then freed) or test_summary()'s after
 * a failed open. */
struct gpdm_cl_ctx;
int test_cl_open(struct gpdm_cl_ctx *ctx);

#endif
