/* gpdm_status: one status enum for the whole library, and the error record that carries
 * the detailed message (FILE:LINE: what, the failing call, a build log).
 *
 * Convention: 0 is OK. Negative OpenCL codes (CL_*) pass through unchanged; our own codes
 * sit in a separate range (1000 and up), so a caller can tell the two apart. Library code
 * never calls exit(); it returns a status and fills a gpdm_err if one is given (NULL is
 * allowed everywhere an err is taken). */
#ifndef GPDM_STATUS_H
#define GPDM_STATUS_H

#include <stddef.h>

typedef enum gpdm_status {
    GPDM_OK = 0,
    GPDM_ERR_IO = 1000,    /* a file could not be opened, read, written or renamed */
    GPDM_ERR_PARSE,        /* malformed input file (message names FILE:LINE) */
    GPDM_ERR_INVALID,      /* an argument or option out of range, inconsistent shapes */
    GPDM_ERR_NOMEM,        /* allocation failed */
    GPDM_ERR_MISMATCH,     /* motion does not match skeleton, model does not match data */
    GPDM_ERR_NUMERIC,      /* non-finite value, matrix not positive definite, ... */
    GPDM_ERR_NO_OPENCL,    /* no OpenCL platform / device, or none matching the request */
    GPDM_ERR_CL_BUILD,     /* OpenCL program build failed (log is in the message) */
    GPDM_ERR_UNSUPPORTED,  /* feature not available (e.g. device without fp64) */
    GPDM_ERR_CANCELLED     /* stopped by a callback or a signal */
} gpdm_status;

/* Name of a status: our codes and every OpenCL error code. Never NULL. */
const char *gpdm_strerror(int code);

/* Error record. msg holds one line (plus, for build failures, the build log after it). */
#define GPDM_ERR_MSG_MAX 8192
typedef struct gpdm_err {
    int code;                   /* gpdm_status or a CL error code; 0 when nothing failed */
    char msg[GPDM_ERR_MSG_MAX]; /* "FILE:LINE: what is wrong" or "clCall: CL_NAME (-5)" */
} gpdm_err;

void gpdm_err_clear(gpdm_err *err);

/* Records code and a printf-style message (truncated to fit) and returns code, so that
 * `return gpdm_err_set(err, GPDM_ERR_PARSE, "%s:%d: bad value", path, line);` reads well.
 * err may be NULL. Does not overwrite an error already recorded unless overwrite is 1
 * (gpdm_err_set never overwrites; gpdm_err_reset does). */
#if defined(__GNUC__)
#define GPDM_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define GPDM_PRINTF(a, b)
#endif
int gpdm_err_set(gpdm_err *err, int code, const char *fmt, ...) GPDM_PRINTF(3, 4);
int gpdm_err_reset(gpdm_err *err, int code, const char *fmt, ...) GPDM_PRINTF(3, 4);
/* Re-records the message already in err as "PREFIX: message" (PREFIX printf-style) with
 * code, and returns code: how a caller names what it was doing when a lower layer failed
 * ("objective: K_Y: Cholesky failed ..."). err may be NULL. */
int gpdm_err_prefix(gpdm_err *err, int code, const char *fmt, ...) GPDM_PRINTF(3, 4);

#endif
