/* test_lead_rest: a leading rest pose and the blend out of it (mocap.h LEAD REST), which
 * gpdm learn, gpdm quality and gpdm info leave out or report.
 *
 *  1. The data folder's BVH (bvh/10_01.bvh, a CMU conversion that starts in a T-pose and
 *     blends into the kick over 4 steps): 4 frames, ratio > GPDM_LEAD_REST_RATIO.
 *  2. The eight CMU AMC clips: 0 (they start in the motion; ratio printed, < 1).
 *  3. The same clip with its first 4 frames cut off: 0 (the rule sees the motion alone).
 *  4. 07_01 with a rest pose put before it (every channel 0 but the root's translation,
 *     which stays where the motion starts): 1 frame; with the rest pose held for two frames:
 *     0 - the rule looks at the first step only, which is then 0 (a limit mocap.h states);
 *     with its first frame repeated instead: 0 (a still frame is no jump).
 *  5. Too short (3 frames) and mismatched input: 0. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap.h"
#include "test_util.h"

/* m with k copies of frame row `row` (a frame of m->nchan values) put before it, into out */
static int prepend(const gpdm_motion *m, const double *row, int k, gpdm_motion *out)
{
    gpdm_err e = {0};
    if (gpdm_motion_alloc(out, m->nframes + k, m->nchan, m->frame_time, &e)) return 0;
    for (int i = 0; i < k; i++)
        memcpy(out->data + (size_t)i * m->nchan, row, (size_t)m->nchan * sizeof *row);
    memcpy(out->data + (size_t)k * m->nchan, m->data,
           (size_t)m->nframes * (size_t)m->nchan * sizeof *m->data);
    return 1;
}

int main(void)
{
    test_require_data();
    gpdm_skel s = {0};
    gpdm_motion m = {0};
    gpdm_err err = {0};
    double r = -1;

    /* 1. the T-pose BVH */
    if (CHECK(gpdm_mocap_load(NULL, test_data("bvh/10_01.bvh"), &s, &m, &err) == 0, "load: %s",
              err.msg)) {
        int k = gpdm_motion_lead_rest(&s, &m, &r);
        printf("bvh/10_01.bvh: %d leading frames, first step %.2f x the largest later one\n", k, r);
        CHECK(k == 4 && r > GPDM_LEAD_REST_RATIO, "bvh/10_01.bvh: %d frames (want 4), ratio %g", k,
              r);
        /* 3. without them */
        gpdm_motion cut = m;
        cut.nframes -= 4;
        cut.data += (size_t)4 * m.nchan;
        CHECK(gpdm_motion_lead_rest(&s, &cut, &r) == 0, "bvh/10_01.bvh from frame 5: %g", r);
        /* 5. too short, mismatched */
        cut = m;
        cut.nframes = 3;
        CHECK(gpdm_motion_lead_rest(&s, &cut, NULL) == 0, "3 frames");
        cut = m;
        cut.nchan = m.nchan - 1;
        CHECK(gpdm_motion_lead_rest(&s, &cut, NULL) == 0, "channels not the skeleton's");
        CHECK(gpdm_motion_lead_rest(NULL, &m, NULL) == 0 && gpdm_motion_lead_rest(&s, NULL, NULL) == 0,
              "NULL");
    }
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);

    /* 2. the CMU clips */
    static const char *const clips[] = {"07_01", "07_02", "07_05", "10_01",
                                        "10_03", "16_01", "16_05", "124_01"};
    for (int c = 0; c < 8; c++) {
        char asf[64], amc[64], subj[16];
        snprintf(subj, sizeof subj, "%s", clips[c]);
        subj[strcspn(subj, "_")] = '\0';
        snprintf(asf, sizeof asf, "cmu/%s.asf", subj);
        snprintf(amc, sizeof amc, "cmu/%s.amc", clips[c]);
        if (!CHECK(gpdm_mocap_load(test_data(asf), test_data(amc), &s, &m, &err) == 0, "load %s: %s",
                   clips[c], err.msg))
            continue;
        int k = gpdm_motion_lead_rest(&s, &m, &r);
        printf("%s: %d leading frames (first step %.2f x the largest later one)\n", clips[c], k, r);
        CHECK(k == 0 && r < 1, "%s starts in its motion: %d frames, ratio %g", clips[c], k, r);
        if (c == 0) {
            /* 4. a rest pose put before 07_01 */
            double *rest = calloc((size_t)m.nchan, sizeof *rest);
            gpdm_motion p = {0};
            for (int ch = 0; ch < 3 && ch < m.nchan; ch++) rest[ch] = m.data[ch]; /* root tx ty tz */
            if (rest && prepend(&m, rest, 1, &p)) {
                int k1 = gpdm_motion_lead_rest(&s, &p, &r);
                CHECK(k1 == 1 && r > GPDM_LEAD_REST_RATIO, "rest + 07_01: %d frames, ratio %g", k1, r);
            }
            gpdm_motion_free(&p);
            if (rest && prepend(&m, rest, 2, &p))
                CHECK(gpdm_motion_lead_rest(&s, &p, &r) == 0,
                      "two rest frames: the first step is 0, no jump (%g)", r);
            gpdm_motion_free(&p);
            if (prepend(&m, m.data, 1, &p))
                CHECK(gpdm_motion_lead_rest(&s, &p, &r) == 0, "first frame repeated: %g", r);
            gpdm_motion_free(&p);
            free(rest);
        }
        gpdm_motion_free(&m);
        gpdm_skel_free(&s);
    }
    return test_summary();
}
