/* fuzz_model: libFuzzer harness for gpdm_model_io_load (model_io.h). Owner: fuzz.
 * The input is a .gpdm model file. On success the model must pass gpdm_model_check, and
 * save -> load -> save must be byte-identical (the header's round-trip promise); the
 * objective terms are evaluated too when the model is small (N <= 64), which runs the
 * loaded numbers through the whole reference objective. On failure: a status and a
 * one-line message. */
#include "fuzz_common.h"
#include "model/gpdm_objective.h"
#include "model/model_io.h"

static char *save_mem(const gpdm_model *m, size_t *len)
{
    char *buf = NULL;
    FILE *fp = open_memstream(&buf, len);
    FUZZ_CHECK(fp != NULL, "open_memstream");
    gpdm_err err = {0};
    int st = gpdm_model_io_write(fp, m, &err);
    fclose(fp);
    FUZZ_CHECK(st == GPDM_OK, "a loaded model does not write: %s", err.msg);
    return buf;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_write("input.gpdm", data, size);
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_err err = {0};
    int st = gpdm_model_io_load(path, &m, &err);
    if (st != GPDM_OK) {
        fuzz_check_failure(st, &err);
        gpdm_model_free(&m);
        return 0;
    }
    st = gpdm_model_check(&m, &err);
    FUZZ_CHECK(st == GPDM_OK, "a loaded model fails gpdm_model_check: %s", err.msg);
    size_t len1 = 0, len2 = 0;
    char *a = save_mem(&m, &len1);
    const char *copy = fuzz_write("copy.gpdm", (const uint8_t *)a, len1);
    gpdm_model m2;
    gpdm_model_init(&m2);
    st = gpdm_model_io_load(copy, &m2, &err);
    FUZZ_CHECK(st == GPDM_OK, "a saved model does not load: %s", err.msg);
    char *b = save_mem(&m2, &len2);
    FUZZ_CHECK(len1 == len2 && !memcmp(a, b, len1), "save -> load -> save differs (%zu vs %zu bytes)",
               len1, len2);
    if (m.N <= 64 && m.D <= 64) {
        gpdm_obj_terms t;
        (void)gpdm_model_terms(&m, &t, &err); /* may fail (not PD, ...): must not crash */
    }
    free(a), free(b);
    gpdm_model_free(&m2);
    gpdm_model_free(&m);
    return 0;
}
