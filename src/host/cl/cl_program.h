/* cl_program: the program registry. Finds a kernel file's source, puts the generated
 * preamble and common.clh ahead of it, builds it once per gpdm_cl_ctx and caches the
 * program and its kernels in the ctx (released by gpdm_cl_ctx_free). No per-call
 * compilation: the compute functions ask for their kernel on every call and get the cached
 * handle after the first.
 *
 * Sources: the copies embedded at build time (gpdm_cl_sources.h, cmake/embed_cl.cmake);
 * when env GPDM_CL_DIR is set and non-empty, the same file names (common.clh and the
 * kernel file) are read from that folder instead, so kernels can be edited without a
 * rebuild (GPDM_CL_DIR=src/cl). The folder is read when a program is first built.
 *
 * The exact text handed to clCreateProgramWithSource is
 *     <generated preamble: one "#define NAME VALUE" per define>
 *     #line 1 "common.clh"
 *     <common.clh>
 *     #line 1 "<header>"        for each header the file requires (below), in order
 *     <header>
 *     #line 1 "<file>"
 *     <file>
 * (concatenated by the host, never #include'd), so build-log line numbers name the real
 * file and line. A kernel file requires a shared header (e.g. philox.clh) with a line
 * that starts with "//@requires" followed by whitespace-separated file names:
 *     //@requires philox.clh
 * Such lines may appear anywhere in the file (by convention at its top); each name is
 * prepended once, in order of first appearance, after common.clh (which is always there:
 * naming it is allowed and ignored); at most GPDM_CL_MAX_REQUIRES names; only the kernel
 * file's own directives count (a required header's are not followed, so no cycles).
 * Headers come from the same place as the file (embedded table or GPDM_CL_DIR). The
 * directive line itself stays in the file text, an ordinary comment to the compiler. The
 * preamble always defines GPDM_REAL_DOUBLE 1 unless the extra defines name GPDM_REAL_FLOAT.
 *
 * Build options: "-cl-std=CL1.2" (never -cl-fast-relaxed-math), plus "-w" (the OpenCL
 * option that inhibits all warnings) unless a build-log sink is set
 * (gpdm_cl_program_set_log): builds are silent by default. PoCL 3.1 would otherwise let
 * clang print "N warnings generated." on the process's stderr for every compiled program
 * (the warnings themselves only go into the build log); today's only warnings are clang's
 * -Wpsabi notes on double8 arguments (cl_program.c says why they are harmless). With a
 * sink set, programs are built without "-w" and each successful build writes a header line
 *     gpdm: kernel build log of FILE (defines 'DEFINES', options 'OPTS', DEVICE):
 * and then the device's build log (or "(no messages)") to the sink; that happens once per
 * (file, defines) and ctx, when the program is built (a cached program prints nothing). A
 * driver's own binary cache (PoCL's kernel cache, ~/.cache/pocl) keeps the log: a build it
 * serves from the cache still shows it.
 *
 * A double-precision program on a device without cl_khr_fp64 is refused with
 * GPDM_ERR_UNSUPPORTED before any compilation. A failed build returns GPDM_ERR_CL_BUILD
 * with err->msg = "clBuildProgram (FILE, options 'OPTS'): CL_BUILD_PROGRAM_FAILURE (-11)"
 * on the first line, then the build log of the device, warnings included: a silent build
 * that fails is built once more without "-w" for the whole log, and OPTS names the
 * options of that build (GPDM_CL_BUILD_OPTIONS). When env GPDM_CL_DUMP is set and
 * non-empty, the exact source of every program built is written (atomically) to
 * DIR/gpdm-<file>-<8 hex digits of its hash>.cl, DIR being GPDM_CL_DUMP if it names a
 * folder, else $TMPDIR or /tmp; a failed build names that file in its message. */
#ifndef GPDM_CL_PROGRAM_H
#define GPDM_CL_PROGRAM_H

#include <stddef.h>
#include <stdio.h>

#include "cl/cl_util.h"

/* Build options of every program when a build-log sink is set, and of the rebuild of a
 * failed silent build; GPDM_CL_BUILD_OPTIONS_QUIET otherwise (see above). */
#define GPDM_CL_BUILD_OPTIONS       "-cl-std=CL1.2"
#define GPDM_CL_BUILD_OPTIONS_QUIET GPDM_CL_BUILD_OPTIONS " -w"

/* The build-log sink of the process (all ctxs): NULL (the default) builds silently with
 * "-w"; a stream (the CLI's -v passes stderr) gets every successful build's log, warnings
 * included (see above). The stream stays the caller's; set it before building, not while
 * another thread builds. */
void gpdm_cl_program_set_log(FILE *sink);

/* Most headers one kernel file may name on its "//@requires" lines. */
#define GPDM_CL_MAX_REQUIRES 8

/* The full program text for file with the given extra defines (see above), as it would be
 * built. defines: NULL or a space-separated list of NAME or NAME=VALUE (e.g.
 * "WG_SIZE=128 GPDM_TILE=16"). *src is malloc'd (caller frees), NUL-terminated, *len its
 * length without the NUL (len may be NULL). */
int gpdm_cl_program_source(const char *file, const char *defines, char **src, size_t *len,
                           gpdm_err *err);

/* The built program for (file, defines), built on first use and cached in ctx (the ctx
 * owns it: do not release). */
int gpdm_cl_program_get(gpdm_cl_ctx *ctx, const char *file, const char *defines,
                        cl_program *out, gpdm_err *err);

/* The kernel `name` of program (file, defines), created on first use and cached in ctx by
 * (name, program) (the ctx owns it: do not release). Callers set its arguments on every
 * use; the ctx is not thread-safe. */
int gpdm_cl_kernel_get(gpdm_cl_ctx *ctx, const char *file, const char *defines,
                       const char *name, cl_kernel *out, gpdm_err *err);

#endif
