/* fuzz_common: helpers shared by the libFuzzer harnesses fuzz/fuzz_*.c. Owner: fuzz.
 *
 * The readers under test take a path, so every input is written to a per-process file
 * (fuzz_input_path: /dev/shm/gpdm-fuzz-PID/, else $TMPDIR or /tmp) and parsed from there;
 * the folder is removed at exit. FUZZ_CHECK aborts (a libFuzzer "crash", input saved) when
 * a property that the headers promise does not hold, e.g. a failed read that does not fill
 * err->msg with one line, or a save -> load -> save that is not byte-identical. */
#ifndef GPDM_FUZZ_COMMON_H
#define GPDM_FUZZ_COMMON_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "core/gpdm_status.h"

#define FUZZ_CHECK(cond, ...)                                                          \
    do {                                                                               \
        if (!(cond)) {                                                                 \
            fprintf(stderr, "fuzz check failed (%s:%d): %s: ", __FILE__, __LINE__, #cond); \
            fprintf(stderr, __VA_ARGS__);                                              \
            fputc('\n', stderr);                                                       \
            abort();                                                                   \
        }                                                                              \
    } while (0)

static char fuzz_dir_[512];

static void fuzz_cleanup_(void)
{
    char p[640];
    static const char *names[] = {"input.asf", "input.amc", "input.bvh", "input.gpdm",
                                  "input.txt", "skel.asf", "copy.gpdm", "copy.txt"};
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        snprintf(p, sizeof p, "%s/%s", fuzz_dir_, names[i]);
        unlink(p);
    }
    rmdir(fuzz_dir_);
}

/* The per-process folder, created on first use. */
static const char *fuzz_dir(void)
{
    if (fuzz_dir_[0]) return fuzz_dir_;
    struct stat st;
    const char *base = (stat("/dev/shm", &st) == 0 && S_ISDIR(st.st_mode)) ? "/dev/shm" : NULL;
    if (!base) base = getenv("TMPDIR");
    if (!base || !*base) base = "/tmp";
    snprintf(fuzz_dir_, sizeof fuzz_dir_, "%s/gpdm-fuzz-%ld", base, (long)getpid());
    if (mkdir(fuzz_dir_, 0700) != 0 && (stat(fuzz_dir_, &st) != 0 || !S_ISDIR(st.st_mode))) {
        fprintf(stderr, "fuzz: cannot create %s\n", fuzz_dir_);
        abort();
    }
    atexit(fuzz_cleanup_);
    return fuzz_dir_;
}

/* Writes data to DIR/name and returns that path (static buffer, one per name slot). */
static const char *fuzz_write(const char *name, const uint8_t *data, size_t size)
{
    static char paths[4][640];
    static int slot;
    char *p = paths[slot++ & 3];
    snprintf(p, sizeof paths[0], "%s/%s", fuzz_dir(), name);
    FILE *fp = fopen(p, "wb");
    if (!fp || (size && fwrite(data, 1, size, fp) != size) || fclose(fp) != 0) {
        fprintf(stderr, "fuzz: cannot write %s\n", p);
        abort();
    }
    return p;
}

/* What every failed read must leave: one of our status codes (>= GPDM_ERR_IO) and a
 * non-empty message of one line. */
static void fuzz_check_failure(int st, const gpdm_err *err)
{
    FUZZ_CHECK(st >= GPDM_ERR_IO && st <= GPDM_ERR_CANCELLED, "status %d", st);
    FUZZ_CHECK(err->msg[0] != '\0', "failure %d (%s) without a message", st, gpdm_strerror(st));
    FUZZ_CHECK(strchr(err->msg, '\n') == NULL, "message of more than one line: %s", err->msg);
}

#endif
