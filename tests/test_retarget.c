/* test_retarget: motions of several skeletons in one pose vector (mocap/mocap_retarget.h),
 * the multi-skeleton loader of learning (gpdm_learn_load_each) and the crowd's spread of
 * chains over a model's sequences (gpdm_sample_sequence_starts).
 *   - a uniformly scaled copy of 07.asf carrying 07_01 with its translations scaled alike
 *     (a bigger subject doing the same motion) maps back onto 07.asf with every joint at the
 *     place FK of the original puts it, to rounding (the hip-height scale undoes the size);
 *   - the CMU subjects 07, 10, 16, 124 share one pose vector; a skeleton with a joint
 *     renamed, a DOF removed, an axis turned, or of the other kind does not, each with the
 *     phrase that says so; the same skeleton maps with scale exactly 1, bit for bit;
 *   - learning's loader maps 10_03 onto 07.asf (translations times the scale, angles as
 *     recorded), names both files when a skeleton or a frame rate does not fit;
 *   - the sequence spread: proportions, at least one chain per sequence when there are
 *     enough, interleaving, the pool's slots, one-frame sequences left out. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gen/sample.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_retarget.h"
#include "model/learn.h"
#include "test_util.h"

static int load_asf(const char *rel, gpdm_skel *s)
{
    gpdm_err e;
    gpdm_err_clear(&e);
    memset(s, 0, sizeof *s);
    int rc = gpdm_asf_read(test_data(rel), s, &e);
    CHECK(rc == 0, "read %s: %s", rel, e.msg);
    return rc;
}

static int copy_skel(const gpdm_skel *a, gpdm_skel *b)
{
    *b = *a;
    b->joints = malloc(sizeof *b->joints * (size_t)a->njoints);
    if (!b->joints) return 1;
    memcpy(b->joints, a->joints, sizeof *b->joints * (size_t)a->njoints);
    return 0;
}

/* a bigger subject: every offset (and bone length) times k, the motion's translations too */
static void test_scaled_copy(void)
{
    gpdm_skel s07, big;
    if (load_asf("cmu/07.asf", &s07)) return;
    gpdm_motion m = {0}, mb = {0}, back = {0};
    gpdm_err e;
    gpdm_err_clear(&e);
    if (!CHECK(gpdm_amc_read(test_data("cmu/07_01.amc"), &s07, &m, &e) == 0, "amc: %s", e.msg) ||
        !CHECK(copy_skel(&s07, &big) == 0, "copy")) {
        gpdm_skel_free(&s07);
        return;
    }
    const double k = 1.1;
    for (int j = 0; j < big.njoints; j++) {
        for (int d = 0; d < 3; d++)
            big.joints[j].offset[d] *= k;
        big.joints[j].length *= k;
    }
    CHECK(gpdm_retarget_check(&s07, &big, NULL, 0), "scaled copy shares the pose vector");
    CHECK(!gpdm_retarget_same_shape(&s07, &big), "scaled copy is another shape");
    CHECK_CLOSE(gpdm_retarget_hip_height(&big), k * gpdm_retarget_hip_height(&s07), 1e-12, 0,
                "hip height scales with the skeleton");
    CHECK(gpdm_retarget_hip_height(&s07) > 10 && gpdm_retarget_hip_height(&s07) < 20,
          "07 hip height %g units (0.89 m)", gpdm_retarget_hip_height(&s07));
    gpdm_motion_alloc(&mb, m.nframes, m.nchan, m.frame_time, &e);
    memcpy(mb.data, m.data, sizeof(double) * (size_t)m.nframes * m.nchan);
    for (int f = 0; f < m.nframes; f++)
        for (int c = 0; c < 3; c++) /* the root's tx ty tz */
            mb.data[(size_t)f * m.nchan + s07.joints[0].chan_first + c] *= k;
    double scale = 0;
    int rc = gpdm_retarget_motion(&s07, &big, &mb, &back, &scale, &e);
    if (CHECK(rc == 0, "retarget: %s", e.msg)) {
        CHECK_CLOSE(scale, 1 / k, 1e-12, 0, "scale = hip height ratio");
        CHECK(back.nframes == m.nframes && back.nchan == m.nchan && back.frame_time == m.frame_time,
              "frames, channels, frame time kept");
        double *p0 = malloc(sizeof(double) * 3 * (size_t)s07.njoints);
        double *p1 = malloc(sizeof(double) * 3 * (size_t)s07.njoints);
        double worst = 0, angle_diff = 0;
        for (int f = 0; f < m.nframes && p0 && p1; f += 7) {
            gpdm_skel_fk(&s07, m.data + (size_t)f * m.nchan, p0, NULL);
            gpdm_skel_fk(&s07, back.data + (size_t)f * m.nchan, p1, NULL);
            for (int i = 0; i < 3 * s07.njoints; i++)
                worst = fmax(worst, fabs(p0[i] - p1[i]));
            for (int c = 6; c < m.nchan; c++)
                angle_diff = fmax(angle_diff, fabs(m.data[(size_t)f * m.nchan + c] -
                                                   back.data[(size_t)f * m.nchan + c]));
        }
        CHECK(worst < 1e-9, "every joint where the original puts it (worst %.3g units)", worst);
        CHECK(angle_diff == 0, "joint angles copied exactly (%.3g)", angle_diff);
        free(p0);
        free(p1);
    }
    /* the same skeleton: scale exactly 1, an exact copy */
    gpdm_motion same = {0};
    rc = gpdm_retarget_motion(&s07, &s07, &m, &same, &scale, &e);
    CHECK(rc == 0 && scale == 1.0 &&
              !memcmp(same.data, m.data, sizeof(double) * (size_t)m.nframes * m.nchan),
          "same skeleton: scale 1, bit-identical copy");
    gpdm_motion_free(&same);
    gpdm_motion_free(&back);
    gpdm_motion_free(&mb);
    gpdm_motion_free(&m);
    free(big.joints);
    gpdm_skel_free(&s07);
}

/* the CMU subjects, and skeletons that cannot share the pose vector */
static void test_check(void)
{
    gpdm_skel s07, o;
    if (load_asf("cmu/07.asf", &s07)) return;
    const char *others[] = {"cmu/10.asf", "cmu/16.asf", "cmu/124.asf"};
    for (int i = 0; i < 3; i++) {
        if (load_asf(others[i], &o)) continue;
        char why[256] = "";
        CHECK(gpdm_retarget_check(&s07, &o, why, sizeof why), "07 and %s share: %s", others[i],
              why);
        const double s = gpdm_retarget_scale(&s07, &o);
        CHECK(s > 0.9 && s < 0.97, "%s -> 07 translation scale %g (07 is the smallest)", others[i],
              s);
        CHECK_CLOSE(s, gpdm_retarget_hip_height(&s07) / gpdm_retarget_hip_height(&o), 1e-15, 0,
                    "the scale is the hip height ratio");
        gpdm_skel_free(&o);
    }
    struct {
        const char *what, *phrase;
    } cases[] = {{"renamed", "is 'lfemurX', not 'lfemur'"},
                 {"dof", "has channels rx ry, not rx ry rz"},
                 {"axis", "another axis"},
                 {"kind", "compose in opposite orders"},
                 {"parent", "hangs from"},
                 {"fewer", "joints /"}};
    for (size_t t = 0; t < sizeof cases / sizeof cases[0]; t++) {
        if (copy_skel(&s07, &o)) break;
        const int j = gpdm_skel_find(&o, "lfemur");
        switch (t) {
        case 0: strcpy(o.joints[j].name, "lfemurX"); break;
        case 1: o.joints[j].nchan = 2; break;
        case 2: o.joints[j].C[1] += 1e-3; break;
        case 3: o.kind = GPDM_SKEL_BVH; break;
        case 4: o.joints[j].parent = 0; break;
        case 5: o.njoints--; break;
        }
        char why[256] = "";
        const int ok = gpdm_retarget_check(&s07, &o, why, sizeof why);
        CHECK(!ok && strstr(why, cases[t].phrase), "%s: refused with '%s': '%s'", cases[t].what,
              cases[t].phrase, why);
        gpdm_motion m = {0}, out = {0};
        gpdm_err e;
        gpdm_err_clear(&e);
        gpdm_motion_alloc(&m, 2, o.nchan, 1.0 / 120, &e);
        CHECK(gpdm_retarget_motion(&s07, &o, &m, &out, NULL, &e) == GPDM_ERR_MISMATCH &&
                  out.data == NULL,
              "%s: the motion is refused, nothing returned", cases[t].what);
        gpdm_motion_free(&m);
        free(o.joints);
    }
    gpdm_skel_free(&s07);
}

/* learning's loader: 10_03 onto 07.asf; refusals name both files */
static void test_load_each(void)
{
    gpdm_skel s10, s;
    if (load_asf("cmu/10.asf", &s10)) return;
    gpdm_motion m10 = {0}, *ms = NULL;
    gpdm_err e;
    gpdm_err_clear(&e);
    if (!CHECK(gpdm_amc_read(test_data("cmu/10_03.amc"), &s10, &m10, &e) == 0, "%s", e.msg)) {
        gpdm_skel_free(&s10);
        return;
    }
    const char *paths[] = {test_data("cmu/07_01.amc"), test_data("cmu/10_03.amc")};
    const char *skels[] = {test_data("cmu/07.asf"), test_data("cmu/10.asf")};
    double scale[2] = {0, 0};
    int rc = gpdm_learn_load_each(skels, paths, 2, 0, 0, &s, &ms, scale, &e);
    if (CHECK(rc == 0, "load 07_01 on 07.asf + 10_03 on 10.asf: %s", e.msg)) {
        CHECK(strstr(s.source, "07.asf") != NULL, "the model's skeleton is the first's");
        CHECK(scale[0] == 1.0 && scale[1] > 0.9 && scale[1] < 0.97, "scales %g %g", scale[0],
              scale[1]);
        CHECK_CLOSE(scale[1], gpdm_retarget_scale(&s, &s10), 1e-15, 0, "scale of 10 -> 07");
        int same_angles = ms[1].nframes == m10.nframes, tr_ok = same_angles;
        for (int f = 0; f < m10.nframes && same_angles; f++)
            for (int c = 0; c < m10.nchan; c++) {
                const double a = m10.data[(size_t)f * m10.nchan + c],
                             b = ms[1].data[(size_t)f * m10.nchan + c];
                if (c < 3)
                    tr_ok &= fabs(b - a * scale[1]) <= 1e-12 * (1 + fabs(a));
                else
                    same_angles &= a == b;
            }
        CHECK(same_angles && tr_ok, "10_03 on 07.asf: angles as recorded, translation scaled");
        gpdm_learn_motions_free(&ms, 2);
        gpdm_skel_free(&s);
    }
    /* per-motion default: SUBJECT.asf beside each SUBJECT_TRIAL.amc */
    rc = gpdm_learn_load_each(NULL, paths, 2, 0, 0, &s, &ms, scale, &e);
    CHECK(rc == 0 && scale[1] < 1, "guessed skeletons: %s (scale %g)", e.msg, scale[1]);
    if (!rc) {
        gpdm_learn_motions_free(&ms, 2);
        gpdm_skel_free(&s);
    }
    /* an ASF with a DOF line changed: refused naming both motions and both skeletons */
    size_t len;
    char *txt = test_read_file(test_data("cmu/10.asf"), &len);
    if (CHECK(txt != NULL, "read 10.asf")) {
        char *at = strstr(txt, "name ltibia");
        char *dof = at ? strstr(at, "dof rx") : NULL;
        if (dof) memcpy(dof, "dof ry", 6);
        char asf[512];
        snprintf(asf, sizeof asf, "%s/10x.asf", test_tmpdir());
        test_write_file(asf, txt, len);
        free(txt);
        const char *bad[] = {skels[0], asf};
        gpdm_err_clear(&e);
        rc = gpdm_learn_load_each(bad, paths, 2, 0, 0, &s, &ms, NULL, &e);
        CHECK(rc == GPDM_ERR_MISMATCH && strstr(e.msg, "10_03.amc on ") &&
                  strstr(e.msg, "10x.asf") && strstr(e.msg, "07_01.amc on ") &&
                  strstr(e.msg, "07.asf") && strstr(e.msg, "ltibia") && !strchr(e.msg, '\n') &&
                  ms == NULL,
              "changed DOF refused: %s", e.msg);
    }
    /* BVH frame rates that differ: refused naming both; --fps makes them one */
    txt = test_read_file(test_data("bvh/10_01.bvh"), &len);
    if (CHECK(txt != NULL, "read bvh")) {
        char *ft = strstr(txt, "Frame Time:");
        char *nl = ft ? strchr(ft, '\n') : NULL;
        char path[512];
        snprintf(path, sizeof path, "%s/slow.bvh", test_tmpdir());
        FILE *fp = fopen(path, "w");
        if (fp && ft && nl) {
            fwrite(txt, 1, (size_t)(ft - txt), fp);
            fputs("Frame Time: 0.0166666667\r", fp);
            fwrite(nl, 1, len - (size_t)(nl - txt), fp);
        }
        if (fp) fclose(fp);
        free(txt);
        const char *two[] = {test_data("bvh/10_01.bvh"), path};
        gpdm_err_clear(&e);
        rc = gpdm_learn_load_each(NULL, two, 2, 0, 0, &s, &ms, NULL, &e);
        CHECK(rc == GPDM_ERR_MISMATCH && strstr(e.msg, "slow.bvh: 60 fps, not the 120 fps of") &&
                  strstr(e.msg, "10_01.bvh"),
              "frame rates differ: %s", e.msg);
        rc = gpdm_learn_load_each(NULL, two, 2, 60, 1, &s, &ms, scale, &e);
        CHECK(rc == 0 && scale[1] == 1.0, "--fps gives both one rate: %s", e.msg);
        if (!rc) {
            gpdm_learn_motions_free(&ms, 2);
            gpdm_skel_free(&s);
        }
    }
    gpdm_motion_free(&m10);
    gpdm_skel_free(&s10);
}

/* the spread of C chains over the sequences */
static void test_sequence_starts(void)
{
    gpdm_model m;
    memset(&m, 0, sizeof m);
    int st[5] = {0, 10, 30, 100, 101}; /* lengths 10, 20, 70 and a one-frame sequence */
    m.S = 4;
    m.N = 101;
    m.starts = st;
    int K[40], cnt[4];
    gpdm_err e;
    gpdm_err_clear(&e);
    CHECK(gpdm_sample_sequence_starts(&m, 10, 10, K, &e) == 0, "spread: %s", e.msg);
    memset(cnt, 0, sizeof cnt);
    for (int c = 0; c < 10; c++)
        for (int q = 0; q < 4; q++)
            cnt[q] += K[c] == st[q];
    CHECK(cnt[0] == 1 && cnt[1] == 2 && cnt[2] == 7 && cnt[3] == 0,
          "10 chains: 1 / 2 / 7 / 0 (got %d %d %d %d)", cnt[0], cnt[1], cnt[2], cnt[3]);
    /* interleaved: every prefix within 1 of its proportional share */
    int worst_ok = 1;
    for (int p = 1; p <= 10; p++) {
        int c2 = 0;
        for (int c = 0; c < p; c++)
            c2 += K[c] == st[2];
        worst_ok &= fabs(c2 - 0.7 * p) <= 1.0;
    }
    CHECK(worst_ok, "interleaved: each prefix near the proportions");
    /* few chains: each sequence still once */
    CHECK(gpdm_sample_sequence_starts(&m, 3, 3, K, &e) == 0, "3 chains");
    CHECK(K[0] != K[1] && K[1] != K[2] && K[0] != K[2] && K[0] != st[3] && K[1] != st[3] &&
              K[2] != st[3],
          "3 chains over 3 sequences: one each (%d %d %d)", K[0], K[1], K[2]);
    /* fewer chains than sequences: the largest quotas */
    CHECK(gpdm_sample_sequence_starts(&m, 1, 1, K, &e) == 0 && K[0] == st[2],
          "1 chain: the longest sequence");
    /* pool slots: chain j P + p takes slot p */
    CHECK(gpdm_sample_sequence_starts(&m, 37, 8, K, &e) == 0, "37 chains, 8 slots");
    int slot_ok = 1;
    for (int c = 8; c < 37; c++)
        slot_ok &= K[c] == K[c % 8];
    CHECK(slot_ok, "chain c shares slot c mod 8's sequence");
    /* one sequence: frame 0 for all (the old default) */
    int one[2] = {0, 50};
    m.S = 1;
    m.N = 50;
    m.starts = one;
    CHECK(gpdm_sample_sequence_starts(&m, 5, 0, K, &e) == 0 && K[0] == 0 && K[4] == 0,
          "one sequence: frame 0");
    int none[3] = {0, 1, 2};
    m.S = 2;
    m.N = 2;
    m.starts = none;
    CHECK(gpdm_sample_sequence_starts(&m, 2, 2, K, &e) == GPDM_ERR_INVALID,
          "no sequence of 2 frames: refused");
}

int main(void)
{
    test_require_data();
    test_scaled_copy();
    test_check();
    test_load_each();
    test_sequence_starts();
    return test_summary();
}
