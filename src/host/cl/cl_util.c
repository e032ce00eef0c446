/* cl_util: checked OpenCL calls, device discovery/selection and the gpdm_cl_ctx. */
#include "cl/cl_util.h"

#include <ctype.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef CL_PLATFORM_NOT_FOUND_KHR
#define CL_PLATFORM_NOT_FOUND_KHR -1001
#endif

int gpdm_cl_record(gpdm_err *err, cl_int code, const char *call, const char *file, int line)
{
    const char *base = strrchr(file, '/');
    base = base ? base + 1 : file;
    gpdm_err_set(err, code, "%s: %s (%d) [%s:%d]", call, gpdm_strerror(code), (int)code, base,
                 line);
    return code;
}

/* ---- info queries ----------------------------------------------------------------------- */

/* String info into a fixed buffer (truncated to fit, always NUL-terminated). */
static cl_int dev_str(cl_device_id d, cl_device_info what, char *buf, size_t cap)
{
    size_t need = 0;
    cl_int rc = clGetDeviceInfo(d, what, 0, NULL, &need);
    if (rc != CL_SUCCESS) return rc;
    char *tmp = malloc(need + 1);
    if (!tmp) return CL_OUT_OF_HOST_MEMORY;
    rc = clGetDeviceInfo(d, what, need, tmp, NULL);
    if (rc == CL_SUCCESS) {
        tmp[need] = '\0';
        snprintf(buf, cap, "%s", tmp);
    }
    free(tmp);
    return rc;
}

static cl_int plat_str(cl_platform_id p, cl_platform_info what, char *buf, size_t cap)
{
    size_t need = 0;
    cl_int rc = clGetPlatformInfo(p, what, 0, NULL, &need);
    if (rc != CL_SUCCESS) return rc;
    char *tmp = malloc(need + 1);
    if (!tmp) return CL_OUT_OF_HOST_MEMORY;
    rc = clGetPlatformInfo(p, what, need, tmp, NULL);
    if (rc == CL_SUCCESS) {
        tmp[need] = '\0';
        snprintf(buf, cap, "%s", tmp);
    }
    free(tmp);
    return rc;
}

/* 1 if the space-separated list has the exact token. */
static int has_token(const char *list, const char *tok)
{
    size_t n = strlen(tok);
    for (const char *p = list; (p = strstr(p, tok)) != NULL; p += n)
        if ((p == list || p[-1] == ' ') && (p[n] == '\0' || p[n] == ' ')) return 1;
    return 0;
}

static int query_device(gpdm_cl_device_info *di, gpdm_err *err)
{
    int status = GPDM_OK;
    char *ext = NULL;
    size_t need = 0;
    cl_device_fp_config dfp = 0;
    cl_device_id d = di->id;
    GPDM_CL_TRY(dev_str(d, CL_DEVICE_NAME, di->name, sizeof di->name));
    GPDM_CL_TRY(dev_str(d, CL_DEVICE_VERSION, di->version, sizeof di->version));
    GPDM_CL_TRY(dev_str(d, CL_DEVICE_OPENCL_C_VERSION, di->c_version, sizeof di->c_version));
    GPDM_CL_TRY(dev_str(d, CL_DRIVER_VERSION, di->driver, sizeof di->driver));
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_TYPE, sizeof di->type, &di->type, NULL));
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_GLOBAL_MEM_SIZE, sizeof di->global_mem,
                                &di->global_mem, NULL));
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_MAX_MEM_ALLOC_SIZE, sizeof di->max_alloc,
                                &di->max_alloc, NULL));
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_LOCAL_MEM_SIZE, sizeof di->local_mem,
                                &di->local_mem, NULL));
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_MAX_COMPUTE_UNITS, sizeof di->compute_units,
                                &di->compute_units, NULL));
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_MAX_WORK_GROUP_SIZE, sizeof di->max_wg_size,
                                &di->max_wg_size, NULL));
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_EXTENSIONS, 0, NULL, &need));
    ext = malloc(need + 1);
    if (!ext) {
        status = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory reading device extensions");
        goto fail;
    }
    GPDM_CL_TRY(clGetDeviceInfo(d, CL_DEVICE_EXTENSIONS, need, ext, NULL));
    ext[need] = '\0';
    /* CL_DEVICE_DOUBLE_FP_CONFIG is core since 1.2; an older device may reject the query */
    if (clGetDeviceInfo(d, CL_DEVICE_DOUBLE_FP_CONFIG, sizeof dfp, &dfp, NULL) != CL_SUCCESS)
        dfp = 0;
    di->fp64 = has_token(ext, "cl_khr_fp64") || dfp != 0;
fail:
    free(ext);
    return status;
}

/* ---- discovery -------------------------------------------------------------------------- */

void gpdm_cl_devices_free(gpdm_cl_devices *l)
{
    if (!l) return;
    free(l->plat);
    free(l->dev);
    l->plat = NULL;
    l->dev = NULL;
    l->nplat = l->ndev = 0;
}

int gpdm_cl_devices_list(gpdm_cl_devices *out, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_uint np = 0;
    cl_platform_id *pids = NULL;
    cl_device_id *dids = NULL;
    memset(out, 0, sizeof *out);

    cl_int rc = clGetPlatformIDs(0, NULL, &np);
    if (rc == CL_PLATFORM_NOT_FOUND_KHR || (rc == CL_SUCCESS && np == 0)) {
        return gpdm_err_set(err, GPDM_ERR_NO_OPENCL,
                            "no OpenCL platform found (clGetPlatformIDs: %s): install an "
                            "OpenCL driver, e.g. the Debian package pocl-opencl-icd for the "
                            "CPU, and check /etc/OpenCL/vendors or OCL_ICD_VENDORS",
                            rc == CL_SUCCESS ? "0 platforms" : "CL_PLATFORM_NOT_FOUND_KHR (-1001)");
    }
    GPDM_CL_TRY(rc);
    pids = calloc(np, sizeof *pids);
    out->plat = calloc(np, sizeof *out->plat);
    if (!pids || !out->plat) goto nomem;
    GPDM_CL_TRY(clGetPlatformIDs(np, pids, NULL));
    out->nplat = (int)np;
    for (cl_uint p = 0; p < np; p++) {
        gpdm_cl_platform_info *pi = &out->plat[p];
        pi->id = pids[p];
        pi->first_device = out->ndev;
        GPDM_CL_TRY(plat_str(pids[p], CL_PLATFORM_NAME, pi->name, sizeof pi->name));
        GPDM_CL_TRY(plat_str(pids[p], CL_PLATFORM_VENDOR, pi->vendor, sizeof pi->vendor));
        GPDM_CL_TRY(plat_str(pids[p], CL_PLATFORM_VERSION, pi->version, sizeof pi->version));
        cl_uint nd = 0;
        rc = clGetDeviceIDs(pids[p], CL_DEVICE_TYPE_ALL, 0, NULL, &nd);
        if (rc == CL_DEVICE_NOT_FOUND) continue; /* a platform without devices */
        GPDM_CL_TRY(rc);
        if (nd == 0) continue;
        free(dids);
        dids = calloc(nd, sizeof *dids);
        gpdm_cl_device_info *grown =
            realloc(out->dev, (size_t)(out->ndev + (int)nd) * sizeof *out->dev);
        if (grown) out->dev = grown;
        if (!dids || !grown) goto nomem;
        GPDM_CL_TRY(clGetDeviceIDs(pids[p], CL_DEVICE_TYPE_ALL, nd, dids, NULL));
        for (cl_uint d = 0; d < nd; d++) {
            gpdm_cl_device_info *di = &out->dev[out->ndev];
            memset(di, 0, sizeof *di);
            di->platform = pids[p];
            di->id = dids[d];
            di->platform_index = (int)p;
            di->device_index = (int)d;
            di->flat_index = out->ndev;
            out->ndev++; /* counted before the query so that free sees a consistent list */
            status = query_device(di, err);
            if (status != GPDM_OK) goto fail;
        }
        pi->ndevices = (int)nd;
    }
    free(pids);
    free(dids);
    return GPDM_OK;
nomem:
    status = gpdm_err_set(err, GPDM_ERR_NOMEM, "out of memory listing OpenCL devices");
fail:
    free(pids);
    free(dids);
    gpdm_cl_devices_free(out);
    return status;
}

const char *gpdm_cl_device_type_name(cl_device_type t)
{
    static char buf[64];
    buf[0] = '\0';
    if (t & CL_DEVICE_TYPE_CPU) strcat(buf, "+CPU");
    if (t & CL_DEVICE_TYPE_GPU) strcat(buf, "+GPU");
    if (t & CL_DEVICE_TYPE_ACCELERATOR) strcat(buf, "+ACCELERATOR");
#ifdef CL_DEVICE_TYPE_CUSTOM
    if (t & CL_DEVICE_TYPE_CUSTOM) strcat(buf, "+CUSTOM");
#endif
    if (!buf[0]) return "OTHER";
    return buf + 1;
}

/* ---- selection -------------------------------------------------------------------------- */

static int ci_contains(const char *hay, const char *needle)
{
    size_t n = strlen(needle);
    if (n == 0) return 0;
    for (; *hay; hay++) {
        size_t k = 0;
        while (k < n && hay[k] &&
               tolower((unsigned char)hay[k]) == tolower((unsigned char)needle[k]))
            k++;
        if (k == n) return 1;
    }
    return 0;
}

static int ci_equal(const char *a, const char *b)
{
    for (; *a && *b; a++, b++)
        if (tolower((unsigned char)*a) != tolower((unsigned char)*b)) return 0;
    return *a == *b;
}

/* Parses a non-negative decimal of at most 6 digits spanning [s, end). -1 if not one. */
static int parse_index(const char *s, const char *end)
{
    if (s == end || end - s > 6) return -1;
    int v = 0;
    for (; s < end; s++) {
        if (*s < '0' || *s > '9') return -1;
        v = v * 10 + (*s - '0');
    }
    return v;
}

static int first_of(const gpdm_cl_devices *l, cl_device_type t, int need_fp64)
{
    for (int i = 0; i < l->ndev; i++)
        if ((l->dev[i].type & t) && (!need_fp64 || l->dev[i].fp64)) return i;
    return -1;
}

int gpdm_cl_device_select(const gpdm_cl_devices *l, const char *spec, int *index,
                          const char **which, gpdm_err *err)
{
    const char *rule = "default";
    if (spec && *spec) {
        rule = "--device";
    } else {
        spec = getenv("GPDM_DEVICE");
        if (spec && *spec)
            rule = "GPDM_DEVICE";
        else
            spec = NULL;
    }
    if (which) *which = rule;
    if (l->ndev == 0)
        return gpdm_err_set(err, GPDM_ERR_NO_OPENCL,
                            "no OpenCL device found on %d platform(s): install a driver for "
                            "your device, or pocl-opencl-icd for the CPU",
                            l->nplat);
    int found = -1;
    if (!spec) {
        found = first_of(l, CL_DEVICE_TYPE_GPU, 1);
        if (found < 0) found = first_of(l, CL_DEVICE_TYPE_CPU, 1);
        if (found < 0) found = first_of(l, CL_DEVICE_TYPE_GPU, 0);
        if (found < 0) found = first_of(l, CL_DEVICE_TYPE_CPU, 0);
        if (found < 0) found = 0;
        *index = found;
        return GPDM_OK;
    }
    const char *end = spec + strlen(spec);
    const char *colon = strchr(spec, ':');
    if (colon) {
        int p = parse_index(spec, colon), d = parse_index(colon + 1, end);
        if (p >= 0 && d >= 0) {
            if (p < l->nplat && d < l->plat[p].ndevices) found = l->plat[p].first_device + d;
            if (found < 0)
                return gpdm_err_set(err, GPDM_ERR_NO_OPENCL,
                                    "%s '%s': no such OpenCL device (%d platform(s); run "
                                    "'gpdm devices' to list them)",
                                    rule, spec, l->nplat);
            *index = found;
            return GPDM_OK;
        }
    }
    int n = parse_index(spec, end);
    if (n >= 0) {
        if (n >= l->ndev)
            return gpdm_err_set(err, GPDM_ERR_NO_OPENCL,
                                "%s '%s': no such OpenCL device (there are %d; run 'gpdm "
                                "devices' to list them)",
                                rule, spec, l->ndev);
        *index = n;
        return GPDM_OK;
    }
    if (ci_equal(spec, "cpu"))
        found = first_of(l, CL_DEVICE_TYPE_CPU, 0);
    else if (ci_equal(spec, "gpu"))
        found = first_of(l, CL_DEVICE_TYPE_GPU, 0);
    else if (ci_equal(spec, "accelerator"))
        found = first_of(l, CL_DEVICE_TYPE_ACCELERATOR, 0);
    else
        for (int i = 0; i < l->ndev && found < 0; i++)
            if (ci_contains(l->dev[i].name, spec) ||
                ci_contains(l->plat[l->dev[i].platform_index].name, spec) ||
                ci_contains(l->plat[l->dev[i].platform_index].vendor, spec))
                found = i;
    if (found < 0)
        return gpdm_err_set(err, GPDM_ERR_NO_OPENCL,
                            "%s '%s': no OpenCL device matches (run 'gpdm devices' to list "
                            "them)",
                            rule, spec);
    *index = found;
    return GPDM_OK;
}

/* ---- context ---------------------------------------------------------------------------- */

void gpdm_cl_ctx_free(gpdm_cl_ctx *ctx)
{
    if (!ctx) return;
    for (int i = 0; i < ctx->nkernels; i++) {
        if (ctx->kernels[i].kernel) clReleaseKernel(ctx->kernels[i].kernel);
        free(ctx->kernels[i].name);
    }
    free(ctx->kernels);
    for (int i = 0; i < ctx->nprograms; i++) {
        if (ctx->programs[i].program) clReleaseProgram(ctx->programs[i].program);
        free(ctx->programs[i].key);
    }
    free(ctx->programs);
    for (int i = 0; i < GPDM_CL_SCRATCH_SLOTS; i++)
        if (ctx->scratch[i]) clReleaseMemObject(ctx->scratch[i]);
    if (ctx->queue) clReleaseCommandQueue(ctx->queue);
    if (ctx->context) clReleaseContext(ctx->context);
    memset(ctx, 0, sizeof *ctx);
}

int gpdm_cl_ctx_init(gpdm_cl_ctx *ctx, const char *spec, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    gpdm_cl_devices l = {0};
    int idx = -1;
    memset(ctx, 0, sizeof *ctx);
    status = gpdm_cl_devices_list(&l, err);
    if (status != GPDM_OK) goto fail;
    status = gpdm_cl_device_select(&l, spec, &idx, NULL, err);
    if (status != GPDM_OK) goto fail;
    ctx->info = l.dev[idx];
    snprintf(ctx->platform_name, sizeof ctx->platform_name, "%s",
             l.plat[ctx->info.platform_index].name);
    cl_context_properties props[] = {CL_CONTEXT_PLATFORM,
                                     (cl_context_properties)ctx->info.platform, 0};
    GPDM_CL_TRY_PAR(ctx->context = clCreateContext(props, 1, &ctx->info.id, NULL, NULL, &clrc),
                    clrc);
    GPDM_CL_TRY_PAR(ctx->queue = clCreateCommandQueue(ctx->context, ctx->info.id,
                                                      CL_QUEUE_PROFILING_ENABLE, &clrc),
                    clrc);
    gpdm_cl_devices_free(&l);
    return GPDM_OK;
fail:
    gpdm_cl_devices_free(&l);
    gpdm_cl_ctx_free(ctx);
    return status;
}

int gpdm_cl_ctx_scratch(gpdm_cl_ctx *ctx, int slot, size_t bytes, cl_mem *out, gpdm_err *err)
{
    int status = GPDM_OK;
    cl_int clrc;
    if (slot < 0 || slot >= GPDM_CL_SCRATCH_SLOTS)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "scratch slot %d out of range", slot);
    if (bytes == 0) bytes = 1;
    if (bytes > ctx->info.max_alloc)
        return gpdm_err_set(err, GPDM_ERR_NOMEM,
                            "a %zu-byte buffer exceeds the device's max allocation (%llu bytes)",
                            bytes, (unsigned long long)ctx->info.max_alloc);
    if (ctx->scratch[slot] && ctx->scratch_size[slot] >= bytes) {
        *out = ctx->scratch[slot];
        return GPDM_OK;
    }
    if (ctx->scratch[slot]) clReleaseMemObject(ctx->scratch[slot]);
    ctx->scratch[slot] = NULL;
    ctx->scratch_size[slot] = 0;
    GPDM_CL_TRY_PAR(ctx->scratch[slot] = clCreateBuffer(ctx->context, CL_MEM_READ_WRITE, bytes,
                                                        NULL, &clrc),
                    clrc);
    ctx->scratch_size[slot] = bytes;
    *out = ctx->scratch[slot];
    return GPDM_OK;
fail:
    ctx->scratch[slot] = NULL;
    return status;
}

cl_event *gpdm_cl_event_slot(int on, cl_event *ev, int *stage, int *n, int cap, int st)
{
    if (!on || *n >= cap) return NULL;
    stage[*n] = st;
    ev[*n] = NULL;
    return &ev[(*n)++];
}

void gpdm_cl_events_release(cl_event *ev, int *n)
{
    for (int i = 0; i < *n; i++) {
        if (ev[i]) clReleaseEvent(ev[i]);
        ev[i] = NULL;
    }
    *n = 0;
}

void gpdm_cl_events_collect(cl_event *ev, const int *stage, int *n, double *ms, long *cnt)
{
    for (int i = 0; i < *n; i++) {
        cl_ulong t0 = 0, t1 = 0;
        if (ev[i] &&
            clGetEventProfilingInfo(ev[i], CL_PROFILING_COMMAND_START, sizeof t0, &t0, NULL) ==
                CL_SUCCESS &&
            clGetEventProfilingInfo(ev[i], CL_PROFILING_COMMAND_END, sizeof t1, &t1, NULL) ==
                CL_SUCCESS &&
            t1 >= t0) {
            ms[stage[i]] += 1e-6 * (double)(t1 - t0);
            cnt[stage[i]]++;
        }
    }
    gpdm_cl_events_release(ev, n);
}
