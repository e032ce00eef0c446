/* cl_program: program registry, source assembly, build with log capture, kernel cache. */
#include "cl/cl_program.h"

#include <ctype.h>
#include <errno.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "cl/gpdm_cl_sources.h"
#include "core/gpdm_io.h"

/* ---- growable string -------------------------------------------------------------------- */
typedef struct sbuf {
    char *p;
    size_t len, cap;
    int oom;
} sbuf;

static void sb_add(sbuf *b, const char *s, size_t n)
{
    if (b->oom) return;
    if (b->len + n + 1 > b->cap) {
        size_t cap = b->cap ? b->cap : 1024;
        while (cap < b->len + n + 1) cap *= 2;
        char *q = realloc(b->p, cap);
        if (!q) {
            b->oom = 1;
            return;
        }
        b->p = q;
        b->cap = cap;
    }
    memcpy(b->p + b->len, s, n);
    b->len += n;
    b->p[b->len] = '\0';
}

static void sb_str(sbuf *b, const char *s) { sb_add(b, s, strlen(s)); }

/* ---- loading one file ------------------------------------------------------------------- */

/* The text of src/cl/<name>: from GPDM_CL_DIR when set, else the embedded table. *text is
 * malloc'd. */
static int load_file(const char *name, char **text, size_t *len, gpdm_err *err)
{
    const char *dir = getenv("GPDM_CL_DIR");
    *text = NULL;
    *len = 0;
    if (strchr(name, '/'))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "OpenCL source name '%s' has a '/'", name);
    if (!dir || !*dir) {
        for (size_t i = 0; i < gpdm_cl_sources_count; i++) {
            if (strcmp(gpdm_cl_sources[i].name, name) != 0) continue;
            *text = malloc(gpdm_cl_sources[i].len + 1);
            if (!*text) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
            memcpy(*text, gpdm_cl_sources[i].text, gpdm_cl_sources[i].len);
            (*text)[gpdm_cl_sources[i].len] = '\0';
            *len = gpdm_cl_sources[i].len;
            return GPDM_OK;
        }
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "no embedded OpenCL source '%s' (is it in src/cl/ and was cmake "
                            "re-run?)",
                            name);
    }
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *f = fopen(path, "rb");
    if (!f)
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot open (GPDM_CL_DIR is set): %s", path,
                            strerror(errno));
    sbuf b = {0};
    char chunk[8192];
    size_t n;
    while ((n = fread(chunk, 1, sizeof chunk, f)) > 0) sb_add(&b, chunk, n);
    int bad = ferror(f);
    fclose(f);
    if (bad || b.oom) {
        free(b.p);
        return gpdm_err_set(err, bad ? GPDM_ERR_IO : GPDM_ERR_NOMEM, "%s: read failed", path);
    }
    if (!b.p) sb_str(&b, ""); /* empty file */
    if (b.oom || memchr(b.p, '\0', b.len)) {
        free(b.p);
        return gpdm_err_set(err, b.oom ? GPDM_ERR_NOMEM : GPDM_ERR_PARSE,
                            "%s: not a text file (NUL byte)", path);
    }
    *text = b.p;
    *len = b.len;
    return GPDM_OK;
}

/* ---- preamble from the define list ------------------------------------------------------ */

static int add_defines(sbuf *b, const char *defines, gpdm_err *err)
{
    const char *p = defines ? defines : "";
    while (*p) {
        while (*p && isspace((unsigned char)*p)) p++;
        if (!*p) break;
        const char *s = p;
        while (*p && !isspace((unsigned char)*p)) p++;
        const char *eq = memchr(s, '=', (size_t)(p - s));
        const char *ne = eq ? eq : p;
        int ok = ne > s && (isalpha((unsigned char)*s) || *s == '_');
        for (const char *c = s; ok && c < ne; c++)
            ok = isalnum((unsigned char)*c) || *c == '_';
        if (!ok || (eq && eq + 1 == p))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "bad OpenCL define '%.*s' (want NAME or NAME=VALUE)",
                                (int)(p - s), s);
        sb_str(b, "#define ");
        sb_add(b, s, (size_t)(ne - s));
        sb_str(b, " ");
        if (eq)
            sb_add(b, eq + 1, (size_t)(p - eq - 1));
        else
            sb_str(b, "1");
        sb_str(b, "\n");
    }
    return GPDM_OK;
}

static int wants_float(const char *defines)
{
    if (!defines) return 0;
    const char *p = defines;
    size_t n = strlen("GPDM_REAL_FLOAT");
    while ((p = strstr(p, "GPDM_REAL_FLOAT")) != NULL) {
        int start = p == defines || isspace((unsigned char)p[-1]);
        char e = p[n];
        if (start && (e == '\0' || e == '=' || isspace((unsigned char)e))) return 1;
        p += n;
    }
    return 0;
}

/* ---- "//@requires" headers ------------------------------------------------------------- */

/* Appends to b, for each header named on a "//@requires" line of body (see cl_program.h),
 * "#line 1 \"NAME\"\n" and the header's text, in order of appearance, each name once. */
static int add_required(sbuf *b, const char *file, const char *body, size_t blen, gpdm_err *err)
{
    static const char tag[] = "//@requires";
    const size_t tl = sizeof tag - 1;
    char names[GPDM_CL_MAX_REQUIRES][128];
    int nn = 0;
    for (size_t ls = 0; ls < blen;) {
        const char *line = body + ls, *nl = memchr(line, '\n', blen - ls);
        const size_t ll = nl ? (size_t)(nl - line) : blen - ls;
        ls += ll + 1;
        if (ll < tl || memcmp(line, tag, tl) != 0) continue;
        if (ll > tl && !isspace((unsigned char)line[tl]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: bad directive '%.*s'", file,
                                (int)(ll < 60 ? ll : 60), line);
        for (size_t k = tl; k < ll;) {
            while (k < ll && isspace((unsigned char)line[k])) k++;
            size_t s = k;
            while (k < ll && !isspace((unsigned char)line[k])) k++;
            if (k == s) break;
            if (k - s >= sizeof names[0])
                return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: //@requires name too long",
                                    file);
            char name[128];
            memcpy(name, line + s, k - s);
            name[k - s] = '\0';
            if (!strcmp(name, "common.clh")) continue; /* always there */
            if (!strcmp(name, file))
                return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: //@requires itself", file);
            int dup = 0;
            for (int i = 0; i < nn; i++) dup |= !strcmp(names[i], name);
            if (dup) continue;
            if (nn == GPDM_CL_MAX_REQUIRES)
                return gpdm_err_set(err, GPDM_ERR_INVALID,
                                    "%s: more than %d //@requires headers", file,
                                    GPDM_CL_MAX_REQUIRES);
            memcpy(names[nn++], name, k - s + 1);
        }
    }
    for (int i = 0; i < nn; i++) {
        char *text = NULL;
        size_t tlen = 0;
        int status = load_file(names[i], &text, &tlen, err);
        if (status != GPDM_OK) return status;
        sb_str(b, "#line 1 \"");
        sb_str(b, names[i]);
        sb_str(b, "\"\n");
        sb_add(b, text, tlen);
        if (tlen == 0 || text[tlen - 1] != '\n') sb_str(b, "\n");
        free(text);
    }
    return GPDM_OK;
}

int gpdm_cl_program_source(const char *file, const char *defines, char **src, size_t *len,
                           gpdm_err *err)
{
    int status = GPDM_OK;
    char *common = NULL, *body = NULL;
    size_t clen = 0, blen = 0;
    sbuf b = {0};
    *src = NULL;
    if (len) *len = 0;
    status = load_file("common.clh", &common, &clen, err);
    if (status != GPDM_OK) goto fail;
    status = load_file(file, &body, &blen, err);
    if (status != GPDM_OK) goto fail;

    sb_str(&b, "/* gpdm: generated preamble for ");
    sb_str(&b, file);
    sb_str(&b, " */\n");
    if (!wants_float(defines)) sb_str(&b, "#define GPDM_REAL_DOUBLE 1\n");
    status = add_defines(&b, defines, err);
    if (status != GPDM_OK) goto fail;
    sb_str(&b, "#line 1 \"common.clh\"\n");
    sb_add(&b, common, clen);
    if (clen == 0 || common[clen - 1] != '\n') sb_str(&b, "\n");
    status = add_required(&b, file, body, blen, err);
    if (status != GPDM_OK) goto fail;
    sb_str(&b, "#line 1 \"");
    sb_str(&b, file);
    sb_str(&b, "\"\n");
    sb_add(&b, body, blen);
    if (blen == 0 || body[blen - 1] != '\n') sb_str(&b, "\n");
    if (b.oom) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory assembling %s", file);
        goto fail;
    }
    *src = b.p;
    b.p = NULL;
    if (len) *len = b.len;
fail:
    free(b.p);
    free(common);
    free(body);
    return status;
}

/* ---- dump ------------------------------------------------------------------------------- */

static uint32_t fnv1a(const char *s, size_t n)
{
    uint32_t h = 2166136261u;
    for (size_t i = 0; i < n; i++) {
        h ^= (unsigned char)s[i];
        h *= 16777619u;
    }
    return h;
}

/* Writes src to the dump file when GPDM_CL_DUMP is set; path[0] stays '\0' otherwise. */
static int dump_source(const char *file, const char *src, size_t len, char *path, size_t cap,
                       gpdm_err *err)
{
    const char *v = getenv("GPDM_CL_DUMP");
    path[0] = '\0';
    if (!v || !*v) return GPDM_OK;
    struct stat st;
    const char *dir = v;
    if (stat(v, &st) != 0 || !S_ISDIR(st.st_mode)) {
        dir = getenv("TMPDIR");
        if (!dir || !*dir) dir = "/tmp";
    }
    char stem[256];
    snprintf(stem, sizeof stem, "%s", file);
    char *dot = strrchr(stem, '.');
    if (dot) *dot = '\0';
    snprintf(path, cap, "%s/gpdm-%s-%08x.cl", dir, stem, (unsigned)fnv1a(src, len));
    gpdm_afile f;
    int status = gpdm_afile_open(&f, path, err);
    if (status != GPDM_OK) return status;
    if (fwrite(src, 1, len, f.fp) != len) {
        gpdm_afile_abort(&f);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: write failed (GPDM_CL_DUMP)", path);
    }
    return gpdm_afile_commit(&f, err);
}

/* ---- build and cache -------------------------------------------------------------------- */

/* Quiet builds. PoCL (3.1, CPU device) compiles with clang in-process: the diagnostics go
 * into the build log, but clang's summary line "N warnings generated." goes to the
 * process's stderr, once per compiled program (not when PoCL's kernel cache serves it).
 * Every warning left is clang's -Wpsabi note "AVX vector argument/return of type 'double8'
 * without 'avx512f' enabled changes the ABI", raised at each call that passes a double8 by
 * value - our double8 helpers and the vload8/vstore8/fma/exp builtins, which PoCL's
 * headers map to its own library functions. It only matters where code compiled with and
 * without AVX-512 calls across an object boundary; PoCL links its builtin library into the
 * kernel's module and generates code for the whole module for one CPU target, so there is
 * no such boundary. The double8 register blocks are the CPU kernel forms' point (gen_cl.h,
 * gemm.cl) and a builtin's call cannot be written otherwise, so the source keeps them and
 * the build is made quiet instead.
 *
 * How: the spec's "-w" (inhibit all warning messages), not fd 2 redirected around
 * clBuildProgram. PoCL hands -w to clang, which then counts no warnings and prints no
 * summary line; every conformant driver accepts it; it touches nothing outside the build.
 * Redirecting fd 2 (dup/dup2 to a temp file) would swallow, for the whole process and
 * every thread, whatever else is written to stderr meanwhile (progress lines, a driver's
 * genuine error), and needs a temp file on every build. With a sink set (-v) the build
 * goes without -w and its log is written to the sink; a silent build that fails is
 * rebuilt without -w, so the error message carries the whole log as before. */
static FILE *build_log_sink;

void gpdm_cl_program_set_log(FILE *sink) { build_log_sink = sink; }

/* The build log of prog on ctx's device, trailing blank lines trimmed: malloc'd (caller
 * frees), or NULL when there is none or it cannot be read. */
static char *build_log(gpdm_cl_ctx *ctx, cl_program prog)
{
    size_t need = 0;
    char *log = NULL;
    if (clGetProgramBuildInfo(prog, ctx->info.id, CL_PROGRAM_BUILD_LOG, 0, NULL, &need) ==
            CL_SUCCESS &&
        (log = malloc(need + 1)) != NULL) {
        if (clGetProgramBuildInfo(prog, ctx->info.id, CL_PROGRAM_BUILD_LOG, need, log, NULL) !=
            CL_SUCCESS)
            need = 0;
        log[need] = '\0';
    }
    /* trim trailing blank lines / NULs of the log */
    size_t n = log ? strlen(log) : 0;
    while (n > 0 && (log[n - 1] == '\n' || log[n - 1] == ' ' || log[n - 1] == '\r'))
        log[--n] = '\0';
    if (log && !n) {
        free(log);
        log = NULL;
    }
    return log;
}

static int build_failed(gpdm_cl_ctx *ctx, cl_program prog, const char *file, const char *opts,
                        cl_int rc, const char *dump_path, gpdm_err *err)
{
    char *log = build_log(ctx, prog);
    gpdm_err_set(err, GPDM_ERR_CL_BUILD,
                 "clBuildProgram (%s, options '%s'): %s (%d)\n%s%s%sbuild log (%s):\n%s", file,
                 opts, gpdm_strerror(rc), (int)rc, dump_path[0] ? "source: " : "", dump_path,
                 dump_path[0] ? "\n" : "", ctx->info.name, log ? log : "(empty)");
    free(log);
    return GPDM_ERR_CL_BUILD;
}

/* A successful build's log to the sink (set: -v). */
static void build_log_show(gpdm_cl_ctx *ctx, cl_program prog, const char *file,
                           const char *defines, const char *opts)
{
    char *log = build_log(ctx, prog);
    fprintf(build_log_sink,
            "gpdm: kernel build log of %s (defines '%s', options '%s', %s):\n%s\n", file,
            defines ? defines : "", opts, ctx->info.name, log ? log : "(no messages)");
    fflush(build_log_sink);
    free(log);
}

/* Builds prog for ctx's device: silently (GPDM_CL_BUILD_OPTIONS_QUIET) without a sink,
 * and once more with GPDM_CL_BUILD_OPTIONS if that fails (CL_BUILD_PROGRAM_FAILURE, or
 * CL_INVALID_BUILD_OPTIONS from a driver that does not take -w). *opts: the options of
 * the last build. Returns its clBuildProgram code. */
static cl_int build(gpdm_cl_ctx *ctx, cl_program prog, const char **opts)
{
    *opts = build_log_sink ? GPDM_CL_BUILD_OPTIONS : GPDM_CL_BUILD_OPTIONS_QUIET;
    cl_int rc = clBuildProgram(prog, 1, &ctx->info.id, *opts, NULL, NULL);
    if (!build_log_sink && (rc == CL_BUILD_PROGRAM_FAILURE || rc == CL_INVALID_BUILD_OPTIONS)) {
        *opts = GPDM_CL_BUILD_OPTIONS;
        rc = clBuildProgram(prog, 1, &ctx->info.id, *opts, NULL, NULL);
    }
    return rc;
}

int gpdm_cl_program_get(gpdm_cl_ctx *ctx, const char *file, const char *defines,
                        cl_program *out, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    char *key = NULL, *src = NULL;
    size_t srclen = 0;
    cl_program prog = NULL;
    char dump_path[4096];
    *out = NULL;
    if (!ctx->context)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_cl_ctx used before gpdm_cl_ctx_init");

    size_t klen = strlen(file) + 1 + (defines ? strlen(defines) : 0) + 1;
    key = malloc(klen);
    if (!key) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    snprintf(key, klen, "%s\n%s", file, defines ? defines : "");
    for (int i = 0; i < ctx->nprograms; i++)
        if (!strcmp(ctx->programs[i].key, key)) {
            free(key);
            *out = ctx->programs[i].program;
            return GPDM_OK;
        }

    if (!wants_float(defines) && !ctx->info.fp64) {
        status = gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                              "OpenCL device '%s' has no cl_khr_fp64 (double precision), which "
                              "%s needs: pick another with --device or GPDM_DEVICE",
                              ctx->info.name, file);
        goto fail;
    }
    if (ctx->nprograms == ctx->capprograms) {
        int cap = ctx->capprograms ? 2 * ctx->capprograms : 8;
        gpdm_cl_program_entry *q = realloc(ctx->programs, (size_t)cap * sizeof *q);
        if (!q) {
            status = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
            goto fail;
        }
        ctx->programs = q;
        ctx->capprograms = cap;
    }
    status = gpdm_cl_program_source(file, defines, &src, &srclen, err);
    if (status != GPDM_OK) goto fail;
    status = dump_source(file, src, srclen, dump_path, sizeof dump_path, err);
    if (status != GPDM_OK) goto fail;

    const char *srcs[1] = {src};
    GPDM_CL_TRY_PAR(prog = clCreateProgramWithSource(ctx->context, 1, srcs, &srclen, &clrc), clrc);
    const char *opts = NULL;
    clrc = build(ctx, prog, &opts);
    if (clrc == CL_BUILD_PROGRAM_FAILURE) {
        status = build_failed(ctx, prog, file, opts, clrc, dump_path, err);
        goto fail;
    }
    GPDM_CL_TRY(clrc);
    if (build_log_sink) build_log_show(ctx, prog, file, defines, opts);
    ctx->programs[ctx->nprograms].key = key;
    ctx->programs[ctx->nprograms].program = prog;
    ctx->nprograms++;
    *out = prog;
    free(src);
    return GPDM_OK;
fail:
    if (prog) clReleaseProgram(prog);
    free(src);
    free(key);
    return status;
}

int gpdm_cl_kernel_get(gpdm_cl_ctx *ctx, const char *file, const char *defines,
                       const char *name, cl_kernel *out, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    cl_program prog = NULL;
    cl_kernel k = NULL;
    char *kname = NULL;
    *out = NULL;
    status = gpdm_cl_program_get(ctx, file, defines, &prog, err);
    if (status != GPDM_OK) return status;
    int pi = -1;
    for (int i = 0; i < ctx->nprograms; i++)
        if (ctx->programs[i].program == prog) pi = i;
    for (int i = 0; i < ctx->nkernels; i++)
        if (ctx->kernels[i].program == pi && !strcmp(ctx->kernels[i].name, name)) {
            *out = ctx->kernels[i].kernel;
            return GPDM_OK;
        }
    if (ctx->nkernels == ctx->capkernels) {
        int cap = ctx->capkernels ? 2 * ctx->capkernels : 16;
        gpdm_cl_kernel_entry *q = realloc(ctx->kernels, (size_t)cap * sizeof *q);
        if (!q) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
        ctx->kernels = q;
        ctx->capkernels = cap;
    }
    kname = strdup(name);
    if (!kname) return gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory");
    k = clCreateKernel(prog, name, &clrc);
    if (clrc != CL_SUCCESS) {
        char call[512];
        snprintf(call, sizeof call, "clCreateKernel(%s from %s)", name, file);
        status = gpdm_cl_record(err, clrc, call, __FILE__, __LINE__);
        goto fail;
    }
    ctx->kernels[ctx->nkernels].name = kname;
    ctx->kernels[ctx->nkernels].program = pi;
    ctx->kernels[ctx->nkernels].kernel = k;
    ctx->nkernels++;
    *out = k;
    return GPDM_OK;
fail:
    free(kname);
    return status;
}
