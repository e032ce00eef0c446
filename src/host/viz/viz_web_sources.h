/* viz_web_sources: the report's web sources of src/web (the 3-D crowd view's script and
 * style sheet), embedded at build time by cmake/embed_cl.cmake into the generated file
 * build/generated/gpdm_web_sources.c, so that the gpdm binary writes them beside a report
 * page with nothing installed beside it. */
#ifndef GPDM_VIZ_WEB_SOURCES_H
#define GPDM_VIZ_WEB_SOURCES_H

#include <stddef.h>

typedef struct gpdm_web_source {
    const char *name; /* file name, e.g. "crowd_view.js" */
    const char *text;
    size_t len;
} gpdm_web_source;

extern const gpdm_web_source gpdm_web_sources[];
extern const size_t gpdm_web_sources_count;

#endif
