/* fuzz_asf: libFuzzer harness for gpdm_asf_read (mocap_asf.h). Owner: fuzz.
 * The input is an ASF file. On success the skeleton must be usable: njoints >= 1, a root
 * first, parents before children, channel counts adding up, and forward kinematics and
 * the height run on the rest pose. On failure: a status and a one-line message. */
#include <math.h>

#include "fuzz_common.h"
#include "mocap/mocap_asf.h"

static void check_skel(const gpdm_skel *s)
{
    FUZZ_CHECK(s->njoints >= 1 && s->joints, "njoints %d", s->njoints);
    FUZZ_CHECK(s->joints[0].parent == -1, "joint 0 has parent %d", s->joints[0].parent);
    int nchan = 0;
    for (int j = 0; j < s->njoints; j++) {
        const gpdm_joint *jt = &s->joints[j];
        FUZZ_CHECK(j == 0 || (jt->parent >= 0 && jt->parent < j), "joint %d parent %d", j,
                   jt->parent);
        FUZZ_CHECK(jt->nchan >= 0 && jt->nchan <= 6, "joint %d nchan %d", j, jt->nchan);
        FUZZ_CHECK(jt->nchan == 0 || jt->chan_first == nchan, "joint %d chan_first %d != %d", j,
                   jt->chan_first, nchan);
        FUZZ_CHECK(memchr(jt->name, '\0', sizeof jt->name) != NULL, "joint %d name unterminated", j);
        nchan += jt->nchan;
    }
    FUZZ_CHECK(nchan == s->nchan, "channels %d != skel nchan %d", nchan, s->nchan);
    double *frame = calloc((size_t)s->nchan + 1, sizeof *frame);
    double *pos = malloc((size_t)s->njoints * 3 * sizeof *pos);
    double *rot = malloc((size_t)s->njoints * 9 * sizeof *rot);
    if (frame && pos && rot) {
        gpdm_skel_fk(s, frame, pos, rot);
        (void)gpdm_skel_height(s);
    }
    free(frame), free(pos), free(rot);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_write("input.asf", data, size);
    gpdm_skel s;
    memset(&s, 0xA5, sizeof s); /* OUT: must not be read before it is set */
    gpdm_err err = {0};
    int st = gpdm_asf_read(path, &s, &err);
    if (st == GPDM_OK) {
        check_skel(&s);
        gpdm_skel_free(&s);
    } else {
        fuzz_check_failure(st, &err);
        gpdm_skel_free(&s); /* "freed and zeroed" on failure: a second free is harmless */
    }
    return 0;
}
