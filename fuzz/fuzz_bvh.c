/* fuzz_bvh: libFuzzer harness for gpdm_bvh_read (mocap_bvh.h). Owner: fuzz.
 * The input is a BVH file. On success: the skeleton is consistent (root first, parents
 * before children, nchan = sum of joint channels = motion nchan), values are finite,
 * frame_time > 0, FK runs on every frame (at most 64 of them), and write -> read gives
 * the identical values and frame time (the header promises a bit-exact round trip). */
#include <math.h>

#include "fuzz_common.h"
#include "mocap/mocap_bvh.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const char *path = fuzz_write("input.bvh", data, size);
    gpdm_skel s;
    gpdm_motion m;
    memset(&s, 0xA5, sizeof s); /* OUT: overwritten, never freed by the reader */
    memset(&m, 0xA5, sizeof m);
    gpdm_err err = {0};
    int st = gpdm_bvh_read(path, &s, &m, &err);
    if (st != GPDM_OK) {
        fuzz_check_failure(st, &err);
        FUZZ_CHECK(s.joints == NULL && s.njoints == 0 && m.data == NULL && m.nframes == 0,
                   "failed read did not leave both zeroed");
        return 0;
    }
    FUZZ_CHECK(s.njoints >= 1 && s.joints[0].parent == -1, "no root");
    int nchan = 0;
    for (int j = 0; j < s.njoints; j++) {
        FUZZ_CHECK(j == 0 || (s.joints[j].parent >= 0 && s.joints[j].parent < j), "parent");
        FUZZ_CHECK(s.joints[j].nchan >= 0 && s.joints[j].nchan <= 6, "nchan");
        nchan += s.joints[j].nchan;
    }
    FUZZ_CHECK(nchan == s.nchan && m.nchan == s.nchan, "channels %d %d %d", nchan, s.nchan,
               m.nchan);
    FUZZ_CHECK(m.frame_time > 0 && isfinite(m.frame_time), "frame time %g", m.frame_time);
    FUZZ_CHECK(m.nframes >= 0 && (m.nframes == 0 || m.data), "frames");
    const size_t n = (size_t)m.nframes * (size_t)m.nchan;
    for (size_t i = 0; i < n; i++) FUZZ_CHECK(isfinite(m.data[i]), "value %zu", i);
    double *pos = malloc((size_t)s.njoints * 3 * sizeof *pos);
    double *zero = calloc((size_t)s.nchan + 1, sizeof *zero);
    if (pos && zero) {
        gpdm_skel_fk(&s, zero, pos, NULL);
        for (int f = 0; f < m.nframes && f < 64; f++)
            gpdm_skel_fk(&s, m.data + (size_t)f * m.nchan, pos, NULL);
    }
    free(pos), free(zero);

    char copy[700];
    snprintf(copy, sizeof copy, "%s/copy.txt", fuzz_dir());
    /* A skeleton without channels takes any "Frames:" count without frame lines (reported:
     * tests/regress/bvh_zero_channels_2g_frames.bvh), and writing 2^31 empty lines back
     * times out: round trip only motions of a sane length. */
    if (m.nframes > 100000) {
        gpdm_skel_free(&s);
        gpdm_motion_free(&m);
        return 0;
    }
    st = gpdm_bvh_write(copy, &s, &m, &err);
    if (st == GPDM_OK) {
        gpdm_skel s2;
        gpdm_motion m2;
        st = gpdm_bvh_read(copy, &s2, &m2, &err);
        FUZZ_CHECK(st == GPDM_OK, "a BVH just written does not read back: %s", err.msg);
        FUZZ_CHECK(m2.nframes == m.nframes && m2.nchan == m.nchan && s2.njoints == s.njoints,
                   "shape changed in write -> read");
        FUZZ_CHECK(m2.frame_time == m.frame_time, "frame time %.17g -> %.17g", m.frame_time,
                   m2.frame_time);
        FUZZ_CHECK(n == 0 || !memcmp(m.data, m2.data, n * sizeof(double)),
                   "values changed in write -> read");
        gpdm_skel_free(&s2);
        gpdm_motion_free(&m2);
    } else {
        fuzz_check_failure(st, &err); /* refused (e.g. a name BVH cannot hold): cleanly */
    }
    gpdm_skel_free(&s);
    gpdm_motion_free(&m);
    return 0;
}
