/* test_status: the error record (core/gpdm_status.h): gpdm_err_set keeps the first error,
 * gpdm_err_reset overwrites it, gpdm_err_prefix names the caller's step in front of what a
 * lower layer recorded (code replaced, message kept whole), all accept NULL, and an
 * over-long message is cut to the buffer, still NUL-terminated. */
#include <string.h>

#include "core/gpdm_status.h"
#include "test_util.h"

int main(void)
{
    gpdm_err e;
    gpdm_err_clear(&e);
    CHECK(e.code == 0 && e.msg[0] == '\0', "clear");
    CHECK(gpdm_err_set(&e, GPDM_ERR_NUMERIC, "chol: not PD at column %d", 7) == GPDM_ERR_NUMERIC, "set returns code");
    CHECK(gpdm_err_set(&e, GPDM_ERR_IO, "second") == GPDM_ERR_IO && e.code == GPDM_ERR_NUMERIC &&
              !strcmp(e.msg, "chol: not PD at column 7"),
          "set keeps the first error: '%s'", e.msg);
    CHECK(gpdm_err_prefix(&e, GPDM_ERR_INVALID, "objective: %s", "K_Y") == GPDM_ERR_INVALID &&
              e.code == GPDM_ERR_INVALID && !strcmp(e.msg, "objective: K_Y: chol: not PD at column 7"),
          "prefix: '%s'", e.msg);
    CHECK(gpdm_err_prefix(&e, GPDM_ERR_INVALID, "sparse") == GPDM_ERR_INVALID &&
              !strcmp(e.msg, "sparse: objective: K_Y: chol: not PD at column 7"),
          "prefix twice: '%s'", e.msg);
    CHECK(gpdm_err_reset(&e, GPDM_ERR_IO, "fresh") == GPDM_ERR_IO && !strcmp(e.msg, "fresh"), "reset");
    CHECK(gpdm_err_prefix(NULL, GPDM_ERR_IO, "x") == GPDM_ERR_IO && gpdm_err_set(NULL, 3, "y") == 3,
          "NULL record");
    char big[GPDM_ERR_MSG_MAX + 100];
    memset(big, 'a', sizeof big - 1);
    big[sizeof big - 1] = '\0';
    gpdm_err_reset(&e, GPDM_ERR_IO, "%s", big);
    gpdm_err_prefix(&e, GPDM_ERR_NUMERIC, "step");
    CHECK(strlen(e.msg) == GPDM_ERR_MSG_MAX - 1 && !strncmp(e.msg, "step: aaa", 9),
          "long message cut to the buffer (%zu)", strlen(e.msg));
    return test_summary();
}
