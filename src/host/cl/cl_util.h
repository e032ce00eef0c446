/* cl_util: the OpenCL runtime layer. Checked calls, platform/device discovery and
 * selection, device info, and the gpdm_cl_ctx (context + in-order queue + the program and
 * kernel caches that cl_program.c fills). Only cl_util.c, cl_program.c and the cl_*.c
 * compute files include <CL/cl.h>; the rest of the library sees gpdm_cl_ctx as an opaque
 * struct (forward-declared in the headers that take one).
 *
 * Nothing here touches OpenCL until one of its functions is called, so commands that do
 * not need a device never load a platform.
 *
 * Errors: every OpenCL call goes through GPDM_CL_TRY (cl_int returns) or GPDM_CL_TRY_PAR
 * (APIs with *errcode_ret). On failure they record "CALL: CL_NAME (code) [file:line]" in
 * the function's gpdm_err and jump to its single `fail:` label with `status` set to the
 * CL code, which passes through unchanged (negative; see gpdm_status.h).
 *
 * Device selection, SPEC (from --device, else env GPDM_DEVICE, else the default):
 *   "P:D"        platform P, device D of that platform (0-based, as `gpdm devices` prints)
 *   "N"          flat index N over all devices of all platforms
 *   "cpu"/"gpu"/"accelerator"   the first device of that type (case-insensitive)
 *   anything else   the first device whose device name, platform name or platform vendor
 *                   contains SPEC (case-insensitive substring), e.g. "pocl", "nvidia", "H100"
 *   default      the first GPU with fp64, else the first CPU with fp64, else the first GPU,
 *                else the first CPU, else device 0 (fp64 preferred because every gpdm
 *                kernel is double precision; a device without it is refused at build)
 * No platform at all (CL_PLATFORM_NOT_FOUND_KHR or 0 platforms), no device, or no device
 * matching SPEC: GPDM_ERR_NO_OPENCL with a one-line message. */
#ifndef GPDM_CL_UTIL_H
#define GPDM_CL_UTIL_H

#include <CL/cl.h>

#include "core/gpdm_status.h"

/* ---- checked calls ----------------------------------------------------------------------
 * Both macros expect, in the calling function: `gpdm_err *err` (may be NULL), `int status`,
 * and a label `fail:`. Example:
 *     int status = GPDM_OK; cl_int clrc; cl_mem buf = NULL;
 *     GPDM_CL_TRY_PAR(buf = clCreateBuffer(ctx->context, CL_MEM_READ_ONLY, n, NULL, &clrc), clrc);
 *     GPDM_CL_TRY(clFinish(ctx->queue));
 *   fail:
 *     if (buf) clReleaseMemObject(buf);
 *     return status;                                                                     */
int gpdm_cl_record(gpdm_err *err, cl_int code, const char *call, const char *file, int line);

#define GPDM_CL_TRY(call)                                                             \
    do {                                                                              \
        cl_int gpdm_cl_rc_ = (call);                                                  \
        if (gpdm_cl_rc_ != CL_SUCCESS) {                                              \
            status = gpdm_cl_record(err, gpdm_cl_rc_, #call, __FILE__, __LINE__);     \
            goto fail;                                                                \
        }                                                                             \
    } while (0)

/* expr is evaluated (typically `h = clCreateX(..., &rc)`), then rc is checked. */
#define GPDM_CL_TRY_PAR(expr, rc)                                                     \
    do {                                                                              \
        (rc) = CL_SUCCESS;                                                            \
        expr;                                                                         \
        if ((rc) != CL_SUCCESS) {                                                     \
            status = gpdm_cl_record(err, (rc), #expr, __FILE__, __LINE__);            \
            goto fail;                                                                \
        }                                                                             \
    } while (0)

/* ---- discovery ------------------------------------------------------------------------ */
typedef struct gpdm_cl_platform_info {
    cl_platform_id id;
    char name[256];
    char vendor[256];
    char version[256];
    int first_device; /* flat index of its first device in gpdm_cl_devices.dev */
    int ndevices;
} gpdm_cl_platform_info;

typedef struct gpdm_cl_device_info {
    cl_platform_id platform;
    cl_device_id id;
    int platform_index; /* P of "P:D" */
    int device_index;   /* D of "P:D" */
    int flat_index;     /* N */
    char name[256];
    char version[256];   /* CL_DEVICE_VERSION, e.g. "OpenCL 3.0 PoCL ..." */
    char c_version[256]; /* CL_DEVICE_OPENCL_C_VERSION */
    char driver[256];
    cl_device_type type;
    int fp64;            /* 1: cl_khr_fp64 listed (or a non-zero double fp config) */
    cl_ulong global_mem; /* bytes */
    cl_ulong max_alloc;  /* bytes */
    cl_ulong local_mem;  /* bytes */
    cl_uint compute_units;
    size_t max_wg_size;
} gpdm_cl_device_info;

/* Every platform and device. Owns its two arrays; free with gpdm_cl_devices_free. */
typedef struct gpdm_cl_devices {
    gpdm_cl_platform_info *plat;
    int nplat;
    gpdm_cl_device_info *dev;
    int ndev;
} gpdm_cl_devices;

/* Lists platforms and devices. A platform with no device is listed with ndevices 0.
 * Fails with GPDM_ERR_NO_OPENCL when there is no platform (message says to install
 * pocl-opencl-icd), or with the CL code of a failing query. *out is zeroed first. */
int gpdm_cl_devices_list(gpdm_cl_devices *out, gpdm_err *err);
void gpdm_cl_devices_free(gpdm_cl_devices *l); /* idempotent */

/* Index (into l->dev) of the device that SPEC selects (rules above). spec NULL or "":
 * env GPDM_DEVICE if set and non-empty, else the default rule. Fails with
 * GPDM_ERR_NO_OPENCL when nothing matches (or l has no device). *which, if not NULL, is
 * set to a short description of the rule used ("--device 'x'", "GPDM_DEVICE='x'",
 * "default"): a static string or a pointer into spec/env. */
int gpdm_cl_device_select(const gpdm_cl_devices *l, const char *spec, int *index,
                          const char **which, gpdm_err *err);

/* "CPU", "GPU", "ACCELERATOR", "CUSTOM", or "CPU+GPU"-style combinations. Static buffer. */
const char *gpdm_cl_device_type_name(cl_device_type t);

/* ---- context -------------------------------------------------------------------------- */
typedef struct gpdm_cl_program_entry {
    char *key;         /* file name + "\n" + extra defines: the cache key (owned) */
    cl_program program;
} gpdm_cl_program_entry;

typedef struct gpdm_cl_kernel_entry {
    char *name;        /* kernel function name (owned) */
    int program;       /* index into gpdm_cl_ctx.programs */
    cl_kernel kernel;
} gpdm_cl_kernel_entry;

/* One device, one context, one in-order queue (profiling enabled), plus the caches.
 * Zero-initialise, then gpdm_cl_ctx_init; gpdm_cl_ctx_free releases everything and is
 * idempotent (also on a zeroed or partly initialised ctx). Not thread-safe. */
typedef struct gpdm_cl_ctx {
    gpdm_cl_device_info info; /* the selected device (copy) */
    char platform_name[256];
    cl_context context;
    cl_command_queue queue;
    gpdm_cl_program_entry *programs; /* built once per (file, defines); see cl_program.h */
    int nprograms, capprograms;
    gpdm_cl_kernel_entry *kernels;   /* created once per name */
    int nkernels, capkernels;
    cl_mem scratch[4];               /* reusable device buffers, see gpdm_cl_ctx_scratch */
    size_t scratch_size[4];
} gpdm_cl_ctx;

/* Discovers devices, selects one by spec (see gpdm_cl_device_select) and creates the
 * context and queue. On failure ctx is left freed (zeroed). */
int gpdm_cl_ctx_init(gpdm_cl_ctx *ctx, const char *spec, gpdm_err *err);
void gpdm_cl_ctx_free(gpdm_cl_ctx *ctx);

/* A device buffer of at least bytes in scratch slot 0..3, kept in ctx and grown on
 * demand (contents not preserved when it grows). The ctx owns it: do not release. */
#define GPDM_CL_SCRATCH_SLOTS 4
int gpdm_cl_ctx_scratch(gpdm_cl_ctx *ctx, int slot, size_t bytes, cl_mem *out, gpdm_err *err);

/* Per-stage profiling through CL events, shared by the compute files (backend_cl.c,
 * gen_cl.c). The caller owns arrays ev[cap] (NULL-initialised), stage[cap] and a count *n.
 * gpdm_cl_event_slot returns the next event slot for a command of `st`, or NULL when
 * profiling is off or the arrays are full (the command is then simply not timed).
 * gpdm_cl_events_collect adds each finished event's device time (ms) to ms[stage] and
 * counts it in cnt[stage], then releases the events; gpdm_cl_events_release only
 * releases. Both leave *n = 0 and the used slots NULL. */
cl_event *gpdm_cl_event_slot(int on, cl_event *ev, int *stage, int *n, int cap, int st);
void gpdm_cl_events_collect(cl_event *ev, const int *stage, int *n, double *ms, long *cnt);
void gpdm_cl_events_release(cl_event *ev, int *n);

#endif
