/* gpdm_cl_sources: the OpenCL C sources of src/cl, embedded at build time by
 * cmake/embed_cl.cmake (generated file build/generated/gpdm_cl_sources.c). */
#ifndef GPDM_CL_SOURCES_H
#define GPDM_CL_SOURCES_H

#include <stddef.h>

typedef struct gpdm_cl_source {
    const char *name; /* file name, e.g. "kern_rbf.cl" */
    const char *text;
    size_t len;
} gpdm_cl_source;

extern const gpdm_cl_source gpdm_cl_sources[];
extern const size_t gpdm_cl_sources_count;

#endif
