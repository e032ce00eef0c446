/* backend_cl: extras of the OpenCL objective backend ("cl" in backend.h) for tests and
 * benchmarks: per-stage profiling and the device-memory footprint. The evaluation itself is
 * reached through backend.h only.
 *
 * Every function takes a backend made by gpdm_obj_backend_create("cl", ...) and refuses
 * any other with GPDM_ERR_INVALID. */
#ifndef GPDM_BACKEND_CL_H
#define GPDM_BACKEND_CL_H

#include <stddef.h>

#include "model/backend.h"

#define GPDM_CL_OBJ_PROF_MAX 20

/* Accumulated times since profiling was (re)enabled. Device stages are measured with
 * OpenCL profiling events (CL_PROFILING_COMMAND_START .. END: execution on the device,
 * summed over the commands of that stage); host stages (the LAPACKE Cholesky + inverse, and
 * the whole evaluation) with CLOCK_MONOTONIC. */
typedef struct gpdm_cl_obj_profile {
    int nstages;
    const char *stage[GPDM_CL_OBJ_PROF_MAX]; /* static names */
    int on_device[GPDM_CL_OBJ_PROF_MAX];     /* 1: event time, 0: host wall clock */
    double ms[GPDM_CL_OBJ_PROF_MAX];         /* total milliseconds */
    long count[GPDM_CL_OBJ_PROF_MAX];        /* commands (or host calls) measured */
    long evals;                              /* evaluations measured */
} gpdm_cl_obj_profile;

/* enable 1: start collecting (resets the totals); 0: stop. While on, every command of an
 * evaluation carries an event (created and released by the runtime per command), so keep
 * it off for timing the plain path. */
int gpdm_obj_backend_cl_profile(gpdm_obj_backend *b, int enable, gpdm_err *err);
int gpdm_obj_backend_cl_profile_get(const gpdm_obj_backend *b,
                                    gpdm_cl_obj_profile *out /* OUT */, gpdm_err *err);

/* Device buffers the backend created (all in create; none per evaluation) and their bytes. */
int gpdm_obj_backend_cl_buffers(const gpdm_obj_backend *b, int *count /* OUT */,
                                size_t *bytes /* OUT */, gpdm_err *err);

#endif
