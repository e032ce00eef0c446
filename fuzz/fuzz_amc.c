/* fuzz_amc: libFuzzer harness for gpdm_amc_read (mocap_amc.h). Owner: fuzz.
 * The input is an AMC file, read against the small hand-written skeleton of fuzz_skel.h
 * (parsed once, at the first input; no data files needed; env GPDM_FUZZ_ASF=PATH uses
 * that skeleton instead). On success the motion must
 * have the skeleton's channel count and finite values; then it is written back with
 * gpdm_amc_write and read again, which must give the identical values. */
#include <math.h>

#include "fuzz_common.h"
#include "fuzz_skel.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"

static gpdm_skel skel;
static int have_skel;

/* env GPDM_FUZZ_ASF names another skeleton (e.g. a CMU .asf, for CMU AMC input). */
static void load_skel(void)
{
    const char *p = getenv("GPDM_FUZZ_ASF");
    if (!p || !*p)
        p = fuzz_write("skel.asf", (const uint8_t *)fuzz_skel_asf, strlen(fuzz_skel_asf));
    gpdm_err err = {0};
    int st = gpdm_asf_read(p, &skel, &err);
    FUZZ_CHECK(st == GPDM_OK, "the built-in skeleton does not read: %s", err.msg);
    have_skel = 1;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (!have_skel) load_skel();
    const char *path = fuzz_write("input.amc", data, size);
    gpdm_motion m = {0};
    gpdm_err err = {0};
    int st = gpdm_amc_read(path, &skel, &m, &err);
    if (st != GPDM_OK) {
        fuzz_check_failure(st, &err);
        FUZZ_CHECK(m.data == NULL && m.nframes == 0, "failed read left data behind");
        return 0;
    }
    FUZZ_CHECK(m.nchan == skel.nchan, "nchan %d != %d", m.nchan, skel.nchan);
    FUZZ_CHECK(m.nframes >= 0 && (m.nframes == 0 || m.data), "nframes %d", m.nframes);
    for (size_t i = 0; i < (size_t)m.nframes * (size_t)m.nchan; i++)
        FUZZ_CHECK(isfinite(m.data[i]), "value %zu not finite", i);
    /* write -> read is bit-exact (%.17g) */
    char copy[700];
    snprintf(copy, sizeof copy, "%s/copy.txt", fuzz_dir());
    st = gpdm_amc_write(copy, &skel, &m, &err);
    FUZZ_CHECK(st == GPDM_OK, "write of a motion just read fails: %s", err.msg);
    gpdm_motion m2 = {0};
    st = gpdm_amc_read(copy, &skel, &m2, &err);
    FUZZ_CHECK(st == GPDM_OK || m.nframes == 0, "read back fails: %s", err.msg);
    if (st == GPDM_OK) {
        FUZZ_CHECK(m2.nframes == m.nframes && m2.nchan == m.nchan, "shape changed");
        FUZZ_CHECK(m.nframes == 0 ||
                       !memcmp(m.data, m2.data, (size_t)m.nframes * m.nchan * sizeof(double)),
                   "values changed in write -> read");
    }
    gpdm_motion_free(&m2);
    gpdm_motion_free(&m);
    return 0;
}
