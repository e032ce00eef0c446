/* test_device_faults: the OpenCL layer and the cl objective backend fail cleanly - a
 * status, a message naming the cause, nothing half built, no crash or leak - when:
 *   - there is no OpenCL platform (OCL_ICD_VENDORS = an empty folder; in a child process,
 *     since the ICD loader reads the vendors once per process): devices list, device
 *     select, ctx init and gpdm_obj_backend_create("cl") give GPDM_ERR_NO_OPENCL with a
 *     one-line message naming OpenCL; the reference backend still works;
 *   - no device of the requested kind / index / name exists (a type this machine lacks,
 *     "P:D" and "N" out of range, a name that matches nothing, a bad GPDM_DEVICE);
 *   - the device has no fp64 (simulated as test_kern_rbf_cl.c does: ctx.info.fp64 = 0):
 *     every gpdm program is refused with GPDM_ERR_UNSUPPORTED naming cl_khr_fp64, before
 *     any compilation (nothing cached);
 *   - a kernel does not compile (GPDM_CL_DIR = the embedded sources with objective.cl
 *     broken): gpdm_obj_backend_create("cl") gives GPDM_ERR_CL_BUILD with the build log
 *     (naming objective.cl and a line) and leaves no backend;
 *   - a buffer is too big: ctx scratch buffers over the device's max allocation (real and
 *     simulated limits, SIZE_MAX) give GPDM_ERR_NOMEM naming the sizes, and the ctx stays
 *     usable; a cl backend for an absurd N (10^6 frames) fails with a clean status.
 * Exit 77 (skip) for the device parts when this machine has no OpenCL device; the
 * no-platform part always runs. */
#define _POSIX_C_SOURCE 200809L
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "model/backend.h"
#include "cl/cl_program.h"
#include "cl/cl_util.h"
#include "cl/gpdm_cl_sources.h"
#include "model/gpdm_objective.h"
#include "test_util.h"

/* The absurd-N case asks malloc for petabytes: under ASan that must return NULL (as libc
 * does) instead of aborting the test. Merged with ASAN_OPTIONS from the environment. */
const char *__asan_default_options(void);
const char *__asan_default_options(void) { return "allocator_may_return_null=1"; }

static int one_line(const char *s) { return s && *s && !strchr(s, '\n'); }

/* A small well-posed problem: N frames of a 2-D circle-ish path, D = 3, q = 2. */
typedef struct small_problem {
    gpdm_obj_problem p;
    double Y[3 * 12];
    int starts[1];
} small_problem;

static void small_problem_init(small_problem *s)
{
    memset(s, 0, sizeof *s);
    gpdm_obj_problem_defaults(&s->p);
    uint64_t seed = 7;
    for (int i = 0; i < 36; i++) s->Y[i] = test_urand(&seed);
    s->p.Y = s->Y;
    s->p.ldy = 12;
    s->p.N = 12;
    s->p.D = 3;
    s->p.q = 2;
    s->p.S = 1;
    s->p.starts = s->starts;
}

/* ---- no platform (child process) ------------------------------------------------------ */
static int no_platform_child(void)
{
    char dir[512];
    snprintf(dir, sizeof dir, "%s", test_tmpdir()); /* empty */
    setenv("OCL_ICD_VENDORS", dir, 1);
    gpdm_err err = {0};
    gpdm_cl_devices l;
    int st = gpdm_cl_devices_list(&l, &err);
    CHECK(st == GPDM_ERR_NO_OPENCL, "no platform: devices list gives GPDM_ERR_NO_OPENCL (%d: %s)",
          st, err.msg);
    CHECK(one_line(err.msg) && strstr(err.msg, "OpenCL"), "one line naming OpenCL: %s", err.msg);
    CHECK(l.ndev == 0 && l.dev == NULL && l.plat == NULL, "list left empty");
    gpdm_cl_devices_free(&l);

    gpdm_err_clear(&err);
    gpdm_cl_ctx ctx = {0};
    st = gpdm_cl_ctx_init(&ctx, NULL, &err);
    CHECK(st == GPDM_ERR_NO_OPENCL && one_line(err.msg) && strstr(err.msg, "OpenCL"),
          "no platform: ctx init (%d: %s)", st, err.msg);
    CHECK(ctx.context == NULL && ctx.queue == NULL, "ctx left freed");
    gpdm_cl_ctx_free(&ctx);
    st = gpdm_cl_ctx_init(&ctx, "gpu", &err);
    CHECK(st == GPDM_ERR_NO_OPENCL, "no platform, --device gpu: GPDM_ERR_NO_OPENCL (%d)", st);
    gpdm_cl_ctx_free(&ctx);

    small_problem sp;
    small_problem_init(&sp);
    gpdm_obj_backend *b = (gpdm_obj_backend *)&sp; /* must be overwritten with NULL */
    gpdm_err_clear(&err);
    st = gpdm_obj_backend_create("cl", &sp.p, NULL, &b, &err);
    CHECK(st == GPDM_ERR_NO_OPENCL && b == NULL && one_line(err.msg) && strstr(err.msg, "OpenCL"),
          "no platform: cl backend create fails cleanly (%d: %s)", st, err.msg);
    gpdm_obj_backend_free(&b);
    st = gpdm_obj_backend_create("ref", &sp.p, NULL, &b, &err);
    CHECK(st == GPDM_OK && b, "the reference backend still works: %s", err.msg);
    gpdm_obj_backend_free(&b);
    return test_failed ? 1 : 0;
}

static void test_no_platform(void)
{
    fflush(stdout);
    pid_t pid = fork();
    if (pid == 0) {
        int rc = no_platform_child();
        printf("  (no-platform child: %d passed, %d failed)\n", test_passed, test_failed);
        fflush(stdout);
        _exit(rc);
    }
    int ws = 0;
    CHECK(pid > 0 && waitpid(pid, &ws, 0) == pid, "fork/wait");
    CHECK(WIFEXITED(ws) && WEXITSTATUS(ws) == 0,
          "no-platform checks (child) pass: status %d (exit %d, signal %d)", ws,
          WIFEXITED(ws) ? WEXITSTATUS(ws) : -1, WIFSIGNALED(ws) ? WTERMSIG(ws) : 0);
}

/* ---- no device of the requested kind ------------------------------------------------- */
static void test_no_such_device(const gpdm_cl_devices *l)
{
    static const struct { const char *spec; cl_device_type type; } kinds[] = {
        {"gpu", CL_DEVICE_TYPE_GPU}, {"accelerator", CL_DEVICE_TYPE_ACCELERATOR},
        {"cpu", CL_DEVICE_TYPE_CPU}};
    int tested = 0;
    for (size_t k = 0; k < sizeof kinds / sizeof kinds[0]; k++) {
        int have = 0;
        for (int i = 0; i < l->ndev; i++) have |= (l->dev[i].type & kinds[k].type) != 0;
        gpdm_err err = {0};
        int idx = -1;
        const char *which = NULL;
        int st = gpdm_cl_device_select(l, kinds[k].spec, &idx, &which, &err);
        if (have) {
            CHECK(st == GPDM_OK && idx >= 0 && idx < l->ndev &&
                      (l->dev[idx].type & kinds[k].type),
                  "--device %s selects a device of that type", kinds[k].spec);
            continue;
        }
        tested++;
        CHECK(st == GPDM_ERR_NO_OPENCL, "--device %s with none: GPDM_ERR_NO_OPENCL (%d)",
              kinds[k].spec, st);
        CHECK(one_line(err.msg) && strstr(err.msg, kinds[k].spec), "message names '%s': %s",
              kinds[k].spec, err.msg);
        /* "listing what exists": the message names an existing device, or says how to list */
        CHECK(strstr(err.msg, l->dev[0].name) || strstr(err.msg, "gpdm devices"),
              "message lists the devices or points to 'gpdm devices': %s", err.msg);
        gpdm_cl_ctx ctx = {0};
        gpdm_err_clear(&err);
        st = gpdm_cl_ctx_init(&ctx, kinds[k].spec, &err);
        CHECK(st == GPDM_ERR_NO_OPENCL && ctx.context == NULL,
              "ctx init --device %s: GPDM_ERR_NO_OPENCL, nothing created (%d)", kinds[k].spec, st);
        gpdm_cl_ctx_free(&ctx);
        if (tested == 1) printf("no %s here: \"%s\"\n", kinds[k].spec, err.msg);
    }
    printf("(%d device kind(s) absent on this machine, tested)\n", tested);

    char spec[64];
    const char *bad[4];
    char b0[64], b1[64];
    snprintf(b0, sizeof b0, "%d:0", l->nplat);         /* platform out of range */
    snprintf(b1, sizeof b1, "%d", l->ndev);             /* flat index out of range */
    bad[0] = b0, bad[1] = b1, bad[2] = "no-such-device-xyz", bad[3] = "0:999";
    for (int i = 0; i < 4; i++) {
        gpdm_err err = {0};
        int idx = -1;
        int st = gpdm_cl_device_select(l, bad[i], &idx, NULL, &err);
        CHECK(st == GPDM_ERR_NO_OPENCL && one_line(err.msg) && strstr(err.msg, bad[i]),
              "--device '%s': GPDM_ERR_NO_OPENCL naming it (%d: %s)", bad[i], st, err.msg);
    }
    snprintf(spec, sizeof spec, "no-such-device-env");
    setenv("GPDM_DEVICE", spec, 1);
    gpdm_err err = {0};
    int idx = -1;
    const char *which = NULL;
    int st = gpdm_cl_device_select(l, NULL, &idx, &which, &err);
    CHECK(st == GPDM_ERR_NO_OPENCL && strstr(err.msg, "GPDM_DEVICE") && strstr(err.msg, spec),
          "bad GPDM_DEVICE: error names the variable and value (%s)", err.msg);
    unsetenv("GPDM_DEVICE");
}

/* ---- no fp64 ------------------------------------------------------------------------- */
static void test_no_fp64(void)
{
    static const char *files[] = {"kern_rbf.cl", "kern_linrbf.cl", "gemm.cl", "objective.cl"};
    gpdm_cl_ctx ctx = {0};
    gpdm_err err = {0};
    if (!CHECK(gpdm_cl_ctx_init(&ctx, NULL, &err) == GPDM_OK, "ctx init: %s", err.msg)) return;
    ctx.info.fp64 = 0; /* simulate a device without cl_khr_fp64 */
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        cl_program prog = NULL;
        gpdm_err_clear(&err);
        int st = gpdm_cl_program_get(&ctx, files[i], NULL, &prog, &err);
        CHECK(st == GPDM_ERR_UNSUPPORTED && prog == NULL && strstr(err.msg, "cl_khr_fp64") &&
                  strstr(err.msg, ctx.info.name),
              "no fp64: %s refused naming cl_khr_fp64 and the device (%d: %s)", files[i], st,
              err.msg);
        cl_kernel k = NULL;
        st = gpdm_cl_kernel_get(&ctx, files[i], "GPDM_TILE=16", "gpdm_gemm", &k, &err);
        CHECK(st == GPDM_ERR_UNSUPPORTED && k == NULL, "no fp64: kernel get refused too (%d)", st);
    }
    CHECK(ctx.nprograms == 0 && ctx.nkernels == 0, "nothing compiled or cached (%d, %d)",
          ctx.nprograms, ctx.nkernels);
    gpdm_cl_ctx_free(&ctx);
}

/* ---- kernel build failure ------------------------------------------------------------- */
static void test_build_failure(void)
{
    char dir[512], path[1024];
    snprintf(dir, sizeof dir, "%s", test_tmpdir());
    for (size_t i = 0; i < gpdm_cl_sources_count; i++) {
        snprintf(path, sizeof path, "%s/%s", dir, gpdm_cl_sources[i].name);
        const char *text = gpdm_cl_sources[i].text;
        size_t len = gpdm_cl_sources[i].len;
        char *broken = NULL;
        if (!strcmp(gpdm_cl_sources[i].name, "objective.cl")) {
            const char *tail = "\n__kernel void gpdm_broken(__global double *x) { x[0] = 1.0 +* ; }\n";
            broken = malloc(len + strlen(tail) + 1);
            memcpy(broken, text, len);
            memcpy(broken + len, tail, strlen(tail) + 1);
            text = broken;
            len += strlen(tail);
        }
        CHECK(test_write_file(path, text, len) == 0, "write %s", path);
        free(broken);
    }
    setenv("GPDM_CL_DIR", dir, 1);
    small_problem sp;
    small_problem_init(&sp);
    gpdm_obj_backend *b = NULL;
    gpdm_err err = {0};
    int st = gpdm_obj_backend_create("cl", &sp.p, NULL, &b, &err);
    CHECK(st == GPDM_ERR_CL_BUILD && b == NULL,
          "broken objective.cl: GPDM_ERR_CL_BUILD and no backend (%d %s)", st, gpdm_strerror(st));
    CHECK(!strncmp(err.msg, "clBuildProgram (objective.cl", 28), "first line names the call "
          "and file: %.120s", err.msg);
    CHECK(strstr(err.msg, "build log") && strstr(err.msg, "objective.cl:"),
          "the build log follows, naming objective.cl:LINE");
    gpdm_obj_backend_free(&b);
    /* a second try fails the same way (nothing cached from the first) */
    gpdm_err_clear(&err);
    st = gpdm_obj_backend_create("cl", &sp.p, NULL, &b, &err);
    CHECK(st == GPDM_ERR_CL_BUILD && b == NULL, "second create fails the same way (%d)", st);
    unsetenv("GPDM_CL_DIR");
    /* and with the embedded sources the same problem builds and evaluates */
    gpdm_err_clear(&err);
    st = gpdm_obj_backend_create("cl", &sp.p, NULL, &b, &err);
    CHECK(st == GPDM_OK && b, "embedded sources build: %s", err.msg);
    gpdm_obj_backend_free(&b);
}

/* ---- out of memory on buffer creation ------------------------------------------------- */
static void test_oom(void)
{
    gpdm_cl_ctx ctx = {0};
    gpdm_err err = {0};
    if (!CHECK(gpdm_cl_ctx_init(&ctx, NULL, &err) == GPDM_OK, "ctx init: %s", err.msg)) return;
    cl_mem m = NULL;
    const cl_ulong max = ctx.info.max_alloc;
    const size_t sizes[] = {(size_t)max + 1, (size_t)max * 4, SIZE_MAX};
    for (size_t i = 0; i < sizeof sizes / sizeof sizes[0]; i++) {
        char want[32];
        snprintf(want, sizeof want, "%zu", sizes[i]);
        gpdm_err_clear(&err);
        m = NULL;
        int st = gpdm_cl_ctx_scratch(&ctx, 0, sizes[i], &m, &err);
        CHECK(st == GPDM_ERR_NOMEM && m == NULL && one_line(err.msg) && strstr(err.msg, want),
              "scratch of %zu bytes (max alloc %llu): GPDM_ERR_NOMEM naming the size (%d: %s)",
              sizes[i], (unsigned long long)max, st, err.msg);
    }
    /* simulated small device: a 1 MiB limit refuses 2 MiB and names the limit */
    ctx.info.max_alloc = 1 << 20;
    gpdm_err_clear(&err);
    int st = gpdm_cl_ctx_scratch(&ctx, 1, 2 << 20, &m, &err);
    CHECK(st == GPDM_ERR_NOMEM && strstr(err.msg, "1048576"),
          "simulated 1 MiB max alloc: 2 MiB refused naming the limit (%s)", err.msg);
    ctx.info.max_alloc = max;
    /* the ctx is still usable */
    m = NULL;
    gpdm_err_clear(&err);
    st = gpdm_cl_ctx_scratch(&ctx, 0, 4096, &m, &err);
    CHECK(st == GPDM_OK && m != NULL, "after the refusals a 4 KiB scratch works: %s", err.msg);
    cl_mem m2 = NULL;
    st = gpdm_cl_ctx_scratch(&ctx, 0, 1024, &m2, &err);
    CHECK(st == GPDM_OK && m2 == m, "a smaller request reuses the slot");
    gpdm_cl_ctx_free(&ctx);

    /* the objective backend for N = 10^6 frames, the most gpdm_obj_problem_check allows
     * (K_Y alone would be 8 TB) */
    const int N = 1000000;
    double *Y = calloc((size_t)N, sizeof *Y);
    if (!CHECK(Y != NULL, "calloc Y")) return;
    for (int i = 0; i < N; i++) Y[i] = (double)(i % 7) - 3.0;
    int starts[1] = {0};
    gpdm_obj_problem p;
    gpdm_obj_problem_defaults(&p);
    p.Y = Y, p.ldy = N, p.N = N, p.D = 1, p.q = 1, p.S = 1, p.starts = starts;
    gpdm_obj_backend *b = NULL;
    gpdm_err_clear(&err);
    st = gpdm_obj_backend_create("cl", &p, NULL, &b, &err);
    CHECK((st == GPDM_ERR_NOMEM || st == GPDM_ERR_UNSUPPORTED || st == GPDM_ERR_INVALID) &&
              b == NULL && one_line(err.msg),
          "cl backend with N = 10^6: clean failure, no backend (%d %s: %s)", st,
          gpdm_strerror(st), err.msg);
    printf("N = 10^6 cl backend: \"%s\"\n", err.msg);
    gpdm_obj_backend_free(&b);
    free(Y);
}

int main(void)
{
    test_no_platform();
    gpdm_cl_devices l;
    gpdm_err err = {0};
    int st = gpdm_cl_devices_list(&l, &err);
    if (st != GPDM_OK || l.ndev == 0) {
        printf("SKIP (device parts): %s\n", st ? err.msg : "no OpenCL device");
        gpdm_cl_devices_free(&l);
        int rc = test_summary();
        return rc ? rc : 77;
    }
    test_no_such_device(&l);
    gpdm_cl_devices_free(&l);
    gpdm_cl_ctx ctx = {0};
    st = gpdm_cl_ctx_init(&ctx, NULL, &err);
    int fp64 = st == GPDM_OK && ctx.info.fp64;
    gpdm_cl_ctx_free(&ctx);
    test_no_fp64();
    if (fp64) {
        test_build_failure();
        test_oom();
    } else {
        printf("note: the default device has no fp64: build-failure and OOM parts skipped\n");
    }
    return test_summary();
}
