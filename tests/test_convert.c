/* test_convert: Z-Y-X Euler decomposition (random rotations, gimbal lock, continuity,
 * branch choice) and ASF/AMC -> BVH conversion of every CMU clip: convert, write, read
 * back, and compare FK of the read-back BVH with FK of the ASF skeleton for every frame and
 * every joint (by name, end sites included) to 1e-6 x skeleton height. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_convert.h"
#include "test_util.h"

static char tmp[256];

static double mat_diff(const double A[9], const double B[9])
{
    double d = 0;
    for (int i = 0; i < 9; i++)
        if (fabs(A[i] - B[i]) > d) d = fabs(A[i] - B[i]);
    return d;
}

static double recon_err(const double R[9], const double ang[3])
{
    double R2[9];
    gpdm_euler_to_mat("ZYX", ang, 0, R2);
    return mat_diff(R, R2);
}

static double wrap180(double a) { return a - 360.0 * nearbyint(a / 360.0); }

static void test_euler(void)
{
    uint64_t seed = 7;
    double worst = 0, worst_lock = 0, worst_cont = 0;
    int range_bad = 0;
    for (int i = 0; i < 20000; i++) {
        double a[3] = {180 * test_urand(&seed), 90 * test_urand(&seed), 180 * test_urand(&seed)};
        double R[9], o[3];
        gpdm_euler_to_mat("ZYX", a, 0, R);
        gpdm_euler_zyx_from_mat(R, NULL, o);
        double e = recon_err(R, o);
        if (e > worst) worst = e;
        /* without a reference: the solution closest to (0, 0, 0), so never farther than a */
        range_bad += !(o[0] * o[0] + o[1] * o[1] + o[2] * o[2] <= a[0] * a[0] + a[1] * a[1] + a[2] * a[2] + 1e-9 &&
                       fabs(o[0]) <= 180 + 1e-9 && fabs(o[1]) <= 180 + 1e-9 && fabs(o[2]) <= 180 + 1e-9);
        /* with a reference near the true angles (+ k*360), the true angles come back */
        double prev[3] = {a[0] + 360 * 3 + 1e-3, a[1] - 360 - 1e-3, a[2] - 720 + 2e-3};
        gpdm_euler_zyx_from_mat(R, prev, o);
        double d = fmax(fabs(o[0] - (a[0] + 1080)), fmax(fabs(o[1] - (a[1] - 360)), fabs(o[2] - (a[2] - 720))));
        if (fabs(fabs(a[1]) - 90) > 1) /* away from lock the solution is unique up to branches */
            if (d > worst_cont) worst_cont = d;
        /* the other branch, when the reference sits next to it */
        double alt[3] = {a[0] + 180, 180 - a[1], a[2] + 180};
        gpdm_euler_zyx_from_mat(R, alt, o);
        if (fabs(fabs(a[1]) - 90) > 1) {
            double dd = fmax(fabs(o[0] - alt[0]), fmax(fabs(o[1] - alt[1]), fabs(o[2] - alt[2])));
            if (dd > worst_cont) worst_cont = dd;
        }
        if (recon_err(R, o) > worst) worst = recon_err(R, o);
    }
    /* at and near gimbal lock: y = +-90 exactly and +-(90 - 10^-k) */
    for (int i = 0; i < 4000; i++) {
        double sgn = (i & 1) ? 1 : -1;
        int k = (i / 2) % 17;
        double y = sgn * (k == 16 ? 90.0 : 90.0 - pow(10.0, -k));
        double a[3] = {180 * test_urand(&seed), y, 180 * test_urand(&seed)};
        double R[9], o[3], prev[3] = {a[0] + 20 * test_urand(&seed), y, a[2] + 20 * test_urand(&seed)};
        gpdm_euler_to_mat("ZYX", a, 0, R);
        gpdm_euler_zyx_from_mat(R, NULL, o);
        double e = recon_err(R, o);
        gpdm_euler_zyx_from_mat(R, prev, o);
        e = fmax(e, recon_err(R, o));
        if (e > worst_lock) worst_lock = e;
    }
    /* exact lock built by hand (R20 = -1 exactly): z - x is free, the result must be the
     * family member closest to the reference */
    {
        double R[9] = {0, 0, 1, 0, 1, 0, -1, 0, 0}; /* Ry(90): z = x */
        double prev[3] = {40, 85, 10}, o[3];
        gpdm_euler_zyx_from_mat(R, prev, o);
        CHECK(recon_err(R, o) < 1e-15 && fabs(o[0] - 25) < 1e-12 && fabs(o[2] - 25) < 1e-12 &&
                  fabs(o[1] - 90) < 1e-12,
              "exact lock: closest family member (25, 90, 25), got (%g, %g, %g)", o[0], o[1], o[2]);
    }
    /* continuity along smooth paths: through lock, and x winding past 360 */
    double maxstep = 0, path_err = 0;
    double prev[3] = {0, 0, 0}, o[3];
    for (int t = 0; t <= 4000; t++) {
        double s = t / 4000.0;
        double a[3] = {30 + 200 * s, 89 * sin(3.14159265358979 * s) + 1.0 * s * (1 - s) * 4, -20 + 900 * s};
        double R[9];
        gpdm_euler_to_mat("ZYX", a, 0, R);
        gpdm_euler_zyx_from_mat(R, t ? prev : NULL, o);
        path_err = fmax(path_err, recon_err(R, o));
        if (t) {
            double st = fmax(fabs(o[0] - prev[0]), fmax(fabs(o[1] - prev[1]), fabs(o[2] - prev[2])));
            if (st > maxstep) maxstep = st;
        }
        memcpy(prev, o, sizeof o);
    }
    CHECK(fabs(wrap180(prev[2] - 880)) < 1e-6 && fabs(prev[2] - 880) < 1e-6,
          "x wound continuously to 880, got %.12g", prev[2]);
    printf("euler: random max err %.3g, lock max err %.3g, continuity err %.3g, path max step %.3g deg "
           "(path err %.3g)\n", worst, worst_lock, worst_cont, maxstep, path_err);
    CHECK(worst <= 1e-12, "random rotations reconstruct to 1e-12: %.3g", worst);
    CHECK(worst_lock <= 1e-12, "near gimbal lock reconstruct to 1e-12: %.3g", worst_lock);
    CHECK(worst_cont <= 1e-9, "closest solution to the reference: %.3g deg", worst_cont);
    CHECK(path_err <= 1e-12, "path reconstruct: %.3g", path_err);
    CHECK(maxstep < 2.0, "no flips along a smooth path through lock: max step %.3g deg", maxstep);
    CHECK(range_bad == 0, "without a reference: closest to 0 and within +-180: %d bad", range_bad);
}

/* FK of every frame of (a, ma) vs (b, mb), joints matched by name; returns max distance. */
static double fk_compare(const gpdm_skel *a, const gpdm_motion *ma, const gpdm_skel *b,
                         const gpdm_motion *mb, double bscale, int *unmatched)
{
    double *pa = malloc((size_t)a->njoints * 3 * sizeof(double));
    double *pb = malloc((size_t)b->njoints * 3 * sizeof(double));
    int *map = malloc((size_t)a->njoints * sizeof(int));
    *unmatched = 0;
    for (int j = 0; j < a->njoints; j++) {
        map[j] = gpdm_skel_find(b, a->joints[j].name);
        if (map[j] < 0) ++*unmatched;
    }
    if (a->njoints != b->njoints) ++*unmatched;
    double maxe = 0;
    for (int f = 0; f < ma->nframes && f < mb->nframes; f++) {
        gpdm_skel_fk(a, ma->data + (size_t)f * (size_t)ma->nchan, pa, NULL);
        gpdm_skel_fk(b, mb->data + (size_t)f * (size_t)mb->nchan, pb, NULL);
        for (int j = 0; j < a->njoints; j++) {
            if (map[j] < 0) continue;
            double d = 0;
            for (int i = 0; i < 3; i++) {
                double e = pa[3 * j + i] * bscale - pb[3 * map[j] + i];
                d += e * e;
            }
            d = sqrt(d);
            if (!(d <= maxe)) maxe = d; /* NaN propagates */
        }
    }
    free(pa);
    free(pb);
    free(map);
    return maxe;
}

static void test_clip(const char *asf, const char *amc, double scale)
{
    gpdm_skel s, b, r;
    gpdm_motion m, mb, mr;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_asf_read(test_data(asf), &s, &err) == 0, "%s: %s", asf, err.msg)) return;
    if (!CHECK(gpdm_amc_read(test_data(amc), &s, &m, &err) == 0, "%s: %s", amc, err.msg)) {
        gpdm_skel_free(&s);
        return;
    }
    int rc = gpdm_convert_to_bvh(&s, &m, scale, &b, &mb, &err);
    if (!CHECK(rc == 0, "convert %s: %s", amc, err.msg)) goto out0;
    char path[512];
    const char *base = strrchr(amc, '/');
    snprintf(path, sizeof path, "%s/%s.bvh", tmp, base ? base + 1 : amc);
    rc = gpdm_bvh_write(path, &b, &mb, &err);
    if (!CHECK(rc == 0, "write %s: %s", path, err.msg)) goto out1;
    rc = gpdm_bvh_read(path, &r, &mr, &err);
    if (!CHECK(rc == 0, "read back %s: %s", path, err.msg)) goto out1;
    double h = gpdm_skel_height(&s);
    int unmatched;
    double e = fk_compare(&s, &m, &r, &mr, scale, &unmatched);
    double e_direct = fk_compare(&s, &m, &b, &mb, scale, &unmatched);
    /* largest frame-to-frame change of any rotation channel (no +-360 / branch flips) */
    double maxjump = 0, geo = 0;
    int jj = 0, jf = 1;
    for (int j = 0; j < r.njoints; j++)
        for (int k = 0; k < r.joints[j].nchan; k++) {
            if (r.joints[j].chan[k] < GPDM_CH_RX) continue;
            int c = r.joints[j].chan_first + k;
            for (int f = 1; f < mr.nframes; f++) {
                double d = fabs(mr.data[(size_t)f * mr.nchan + c] - mr.data[(size_t)(f - 1) * mr.nchan + c]);
                if (d > maxjump) {
                    maxjump = d;
                    jj = j;
                    jf = f;
                }
            }
        }
    if (mr.nframes > 1) { /* the rotation itself between those frames (geodesic angle) */
        double L0[9], L1[9], t[3], tr = 0;
        int sj = gpdm_skel_find(&s, r.joints[jj].name);
        gpdm_skel_joint_local(&s, sj, m.data + (size_t)(jf - 1) * m.nchan, L0, t);
        gpdm_skel_joint_local(&s, sj, m.data + (size_t)jf * m.nchan, L1, t);
        for (int i = 0; i < 9; i++) tr += L0[i] * L1[i];
        geo = acos(fmax(-1.0, fmin(1.0, (tr - 1) / 2))) * 180 / 3.14159265358979323846;
    }
    printf("%-10s %4d frames, %2d joints, height %.4g: max FK error %.3g (%.3g x height), "
           "before write %.3g, max angle step %.3g deg (%s frame %d, "
           "rotation step %.3g deg)\n",
           amc, m.nframes, s.njoints, h, e, e / (h * scale), e_direct, maxjump, r.joints[jj].name, jf + 1,
           geo);
    CHECK(unmatched == 0, "%s: %d joints not matched by name", amc, unmatched);
    CHECK(mr.nframes == m.nframes && mr.frame_time == m.frame_time, "%s: frames/frame time", amc);
    CHECK(e <= 1e-6 * h * scale, "%s: FK max error %.3g > 1e-6 x height %.4g", amc, e, h * scale);
    CHECK(r.joints[0].offset[0] == s.joints[0].offset[0] * scale &&
              r.joints[0].offset[1] == s.joints[0].offset[1] * scale,
          "%s: root OFFSET = ASF root position", amc);
    CHECK(r.joints[0].offset[2] == s.joints[0].offset[2] * scale, "%s: root OFFSET z", amc);
    {
        gpdm_chan rc6[6] = {GPDM_CH_TX, GPDM_CH_TY, GPDM_CH_TZ, GPDM_CH_RZ, GPDM_CH_RY, GPDM_CH_RX};
        int badch = r.joints[0].nchan != 6 || memcmp(r.joints[0].chan, rc6, sizeof rc6) != 0, nend = 0;
        for (int j = 1; j < r.njoints; j++) {
            if (r.joints[j].is_end) {
                nend++;
                badch += gpdm_skel_find(&s, r.joints[j].name) < 0 || !s.joints[gpdm_skel_find(&s, r.joints[j].name)].is_end;
            } else {
                badch += r.joints[j].nchan != 3 || memcmp(r.joints[j].chan, rc6 + 3, 3 * sizeof rc6[0]) != 0;
            }
        }
        /* CMU: 7 leaf bones (head, thumbs, fingers, toes) */
        CHECK(badch == 0 && nend == 7, "%s: channels root XYZ-pos ZYX-rot, joints ZYX, 7 end sites (%d bad, %d ends)",
              amc, badch, nend);
    }
    int lh = gpdm_skel_find(&r, "lhipjoint");
    CHECK(lh > 0 && r.joints[lh].nchan == 3 && mr.data[r.joints[lh].chan_first] == 0,
          "%s: channel-less lhipjoint gets 3 zero rotations", amc);
    CHECK(maxjump < 180, "%s: angle step %.3g deg", amc, maxjump);
    gpdm_skel_free(&r);
    gpdm_motion_free(&mr);
out1:
    gpdm_skel_free(&b);
    gpdm_motion_free(&mb);
out0:
    gpdm_skel_free(&s);
    gpdm_motion_free(&m);
}

static void test_bvh_source(void)
{
    gpdm_skel s, b;
    gpdm_motion m, mb;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_bvh_read(test_data("bvh/10_01.bvh"), &s, &m, &err) == 0, "%s", err.msg)) return;
    int rc = gpdm_convert_to_bvh(&s, &m, 2.5, &b, &mb, &err);
    if (CHECK(rc == 0, "convert bvh: %s", err.msg)) {
        int unmatched;
        double e = fk_compare(&s, &m, &b, &mb, 2.5, &unmatched);
        double h = gpdm_skel_height(&s);
        printf("10_01.bvh x 2.5: max FK error %.3g (height %.4g)\n", e, h);
        CHECK(unmatched == 0 && e <= 1e-12 * h * 2.5, "BVH source scaled: %.3g", e);
        CHECK(b.nchan == s.nchan && memcmp(b.joints[1].chan, s.joints[1].chan, sizeof s.joints[1].chan) == 0 &&
                  mb.data[3] == m.data[3] && mb.data[0] == 2.5 * m.data[0],
              "channels kept, rotations copied, positions scaled");
        gpdm_skel_free(&b);
        gpdm_motion_free(&mb);
    }
    /* refused arguments */
    gpdm_err_clear(&err);
    CHECK(gpdm_convert_to_bvh(&s, &m, 0, &b, &mb, &err) == GPDM_ERR_INVALID && b.joints == NULL, "scale 0");
    CHECK(gpdm_convert_to_bvh(&s, &m, NAN, &b, &mb, NULL) == GPDM_ERR_INVALID, "scale NaN");
    m.nchan--;
    CHECK(gpdm_convert_to_bvh(&s, &m, 1, &b, &mb, NULL) == GPDM_ERR_MISMATCH, "nchan mismatch");
    m.nchan++;
    m.data[17] = INFINITY;
    CHECK(gpdm_convert_to_bvh(&s, &m, 1, &b, &mb, NULL) == GPDM_ERR_NUMERIC && mb.data == NULL, "Inf value");
    gpdm_skel_free(&s);
    gpdm_motion_free(&m);
}

int main(void)
{
    test_euler();
    test_require_data();
    snprintf(tmp, sizeof tmp, "%s", test_tmpdir());
    static const char *clips[][2] = {
        {"cmu/07.asf", "cmu/07_01.amc"}, {"cmu/07.asf", "cmu/07_02.amc"},   {"cmu/07.asf", "cmu/07_05.amc"},
        {"cmu/10.asf", "cmu/10_01.amc"}, {"cmu/10.asf", "cmu/10_03.amc"},   {"cmu/124.asf", "cmu/124_01.amc"},
        {"cmu/16.asf", "cmu/16_01.amc"}, {"cmu/16.asf", "cmu/16_05.amc"},
    };
    for (size_t i = 0; i < sizeof clips / sizeof clips[0]; i++) test_clip(clips[i][0], clips[i][1], 1.0);
    test_clip("cmu/07.asf", "cmu/07_01.amc", 0.056444); /* to metres */
    test_bvh_source();
    return test_summary();
}
