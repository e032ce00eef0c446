/* test_quality: the motion-quality measures (crowd/quality.h) on cases with known answers,
 * on the CMU walk 07_01 (07.asf): a copy (jitter and skate ratio 1, nearest 0, coverage
 * 100 %), BVH copies in native units and in metres, the clip cropped in time, moved and
 * turned (nearest 0: root-relative), an elbow oscillation of known amplitude and frequency
 * (jitter up by the computed amount, skate unchanged), a root sliding at constant speed
 * (skate up by the slide speed within the triangle bounds, jitter unchanged), identical and
 * time-shifted agents (pairwise 0 at the right shift; beyond 0.6 s not 0), half the clip
 * (coverage about one half), other frame rates (subsampled and resampled), nearest and
 * pairwise figures against brute force on independently computed root-relative poses, bad
 * inputs refused, and the cost of 100 agents x 240 frames. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include <cblas.h>

#include "crowd/quality.h"
#include "mocap/mocap.h"
#include "mocap/mocap_convert.h"
#include "test_util.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static gpdm_skel S;   /* 07.asf */
static gpdm_motion M; /* 07_01.amc, 120 fps */
static double U;      /* metres per unit */
static const char *TRAIN = "07_01.amc";

static void crop(const gpdm_motion *src, int f0, int n, gpdm_motion *out)
{
    gpdm_motion_alloc(out, n, src->nchan, src->frame_time, NULL);
    memcpy(out->data, src->data + (size_t)f0 * src->nchan, (size_t)n * src->nchan * sizeof(double));
}

static gpdm_quality_input in_of(const gpdm_skel *s, const gpdm_motion *m, const char *name)
{
    gpdm_quality_input q = {s, m, 0, name};
    return q;
}

static int run(const gpdm_quality_input *ag, int n, const gpdm_quality_opts *o,
               gpdm_quality_result *r, gpdm_err *err)
{
    gpdm_quality_input t = in_of(&S, &M, TRAIN);
    gpdm_err_clear(err);
    return gpdm_quality_measure(&t, ag, n, o, r, err);
}

static int run1(const gpdm_skel *s, const gpdm_motion *m, const gpdm_quality_opts *o,
                gpdm_quality_result *r)
{
    gpdm_quality_input a = in_of(s, m, "agent.bvh");
    gpdm_err err;
    int rc = run(&a, 1, o, r, &err);
    if (rc) printf("  measure failed: %s\n", err.msg);
    return rc;
}

static int chan_col(const gpdm_skel *s, int j, gpdm_chan c)
{
    for (int k = 0; k < s->joints[j].nchan; k++)
        if (s->joints[j].chan[k] == c) return s->joints[j].chan_first + k;
    return -1;
}

/* turns a BVH-kind motion about +y by psi degrees and moves it by (dx, 0, dz) file units */
static void turn_place(const gpdm_skel *bs, gpdm_motion *bm, double psi, double dx, double dz)
{
    const int tx = chan_col(bs, 0, GPDM_CH_TX), rz = chan_col(bs, 0, GPDM_CH_RZ);
    CHECK(tx == 0 && rz == 3 && chan_col(bs, 0, GPDM_CH_RX) == 5, "BVH root channels XYZ ZYX");
    double Ry[9], prev[3];
    gpdm_rot_axis(1, psi, Ry);
    const double *off = bs->joints[0].offset;
    for (int f = 0; f < bm->nframes; f++) {
        double *r = bm->data + (size_t)f * bm->nchan, R[9], deg[3];
        gpdm_euler_to_mat("ZYX", r + 3, 0, R);
        gpdm_mat3_mul(Ry, R, R);
        gpdm_euler_zyx_from_mat(R, f ? prev : NULL, deg);
        memcpy(r + 3, deg, sizeof deg);
        memcpy(prev, deg, sizeof deg);
        const double p[3] = {off[0] + r[0], off[1] + r[1], off[2] + r[2]};
        const double q[3] = {Ry[0] * p[0] + Ry[1] * p[1] + Ry[2] * p[2] + dx,
                             Ry[3] * p[0] + Ry[4] * p[1] + Ry[5] * p[2],
                             Ry[6] * p[0] + Ry[7] * p[1] + Ry[8] * p[2] + dz};
        for (int i = 0; i < 3; i++)
            r[i] = q[i] - off[i];
    }
}

/* independent root-relative poses (metres) of the measured joints r->joints, at the
 * motion's own rate: FK, minus the root, turned by minus the root heading */
static double *rel_poses(const gpdm_skel *s, const gpdm_motion *m, double unit,
                         const gpdm_quality_result *r)
{
    const int J = r->njoints, D = 3 * (J - 1);
    double *out = malloc((size_t)m->nframes * D * sizeof(double));
    double *pos = malloc((size_t)s->njoints * 3 * sizeof(double));
    double *rot = malloc((size_t)s->njoints * 9 * sizeof(double));
    double h = 0;
    for (int f = 0; f < m->nframes; f++) {
        gpdm_skel_fk(s, m->data + (size_t)f * m->nchan, pos, rot);
        h = gpdm_quality_heading_deg(rot, h);
        double Rm[9];
        gpdm_rot_axis(1, -h, Rm);
        for (int k = 1; k < J; k++) {
            const int j = gpdm_skel_find(s, S.joints[r->joints[k]].name);
            double d[3];
            for (int i = 0; i < 3; i++)
                d[i] = unit * (pos[3 * j + i] - pos[i]);
            for (int i = 0; i < 3; i++)
                out[((size_t)f * (J - 1) + k - 1) * 3 + i] =
                    Rm[3 * i] * d[0] + Rm[3 * i + 1] * d[1] + Rm[3 * i + 2] * d[2];
        }
    }
    free(pos);
    free(rot);
    return out;
}

static double rms_cm(const double *a, const double *b, int D)
{
    double s = 0;
    for (int k = 0; k < D; k++)
        s += (a[k] - b[k]) * (a[k] - b[k]);
    return 100 * sqrt(s / (D / 3));
}

static void test_copy(gpdm_quality_result *base)
{
    gpdm_quality_result r;
    if (!CHECK(run1(&S, &M, NULL, &r) == 0, "copy: measured")) return;
    printf("copy: fps %g, J %d, feet %d, jitter %.4g m/s^2, skate %.4g m/s, windows %d, %.3f s\n",
           r.fps, r.njoints, r.nfeet, r.train_jitter, r.train_skate, r.windows, r.seconds);
    CHECK(r.fps == 120 && r.subsample == 1 && r.train_frames_measured == 316,
          "copy: 120 fps, all frames");
    CHECK(r.njoints == 31, "copy: 31 distinct joints of 38 (got %d)", r.njoints);
    CHECK(r.nfeet == 4, "copy: 4 feet found");
    CHECK_CLOSE(r.train_unit_m, 0.0254 / 0.45, 1e-15, 0, "CMU unit");
    CHECK_CLOSE(r.jitter_ratio, 1, 1e-12, 0, "copy: jitter ratio");
    CHECK_CLOSE(r.skate_ratio, 1, 1e-12, 0, "copy: skate ratio");
    CHECK(r.nearest_mean_cm < 1e-6 && r.nearest_max_cm < 1e-6, "copy: nearest 0 (%g, %g)",
          r.nearest_mean_cm, r.nearest_max_cm);
    CHECK(r.windows == (316 - 40) / 10 + 1 && r.window_frames == 40 && r.hop_frames == 10,
          "copy: windows of 40 frames hop 10 (%d %d %d)", r.windows, r.window_frames, r.hop_frames);
    CHECK(r.coverage == 1, "copy: coverage 100 %% (%g)", r.coverage);
    CHECK(r.npairs == 0 && isnan(r.pair_mean_cm) && r.agent[0].closest == -1, "copy: no pairs");
    CHECK(r.train_jitter > 0.5 && r.train_jitter < 200, "jitter plausible (%g m/s^2)",
          r.train_jitter);
    CHECK(r.train_skate > 0.005 && r.train_skate < 0.5, "skate plausible (%g m/s)", r.train_skate);
    *base = r;
}

static void test_bvh_copies(const gpdm_quality_result *base)
{
    gpdm_skel bs = {0}, ms = {0};
    gpdm_motion bm = {0}, mm = {0};
    gpdm_err err;
    CHECK(gpdm_convert_to_bvh(&S, &M, 1.0, &bs, &bm, &err) == 0, "convert");
    CHECK(gpdm_convert_to_bvh(&S, &M, U, &ms, &mm, &err) == 0, "convert to metres");
    gpdm_quality_result r;
    if (CHECK(run1(&bs, &bm, NULL, &r) == 0, "bvh copy")) {
        CHECK_CLOSE(r.agent[0].unit_m, U, 1e-12, 0, "bvh copy: unit from the skeleton size");
        CHECK_CLOSE(r.jitter_ratio, 1, 1e-9, 0, "bvh copy: jitter ratio");
        CHECK_CLOSE(r.skate_ratio, 1, 1e-9, 0, "bvh copy: skate ratio");
        CHECK(r.nearest_max_cm < 1e-6 && r.coverage == 1, "bvh copy: nearest 0, coverage 1");
        gpdm_quality_result_free(&r);
    }
    if (CHECK(run1(&ms, &mm, NULL, &r) == 0, "bvh copy in metres")) {
        CHECK_CLOSE(r.agent[0].unit_m, 1, 1e-12, 0, "metres copy: unit 1");
        CHECK_CLOSE(r.agent[0].jitter, base->train_jitter, 1e-9, 0, "metres copy: jitter");
        CHECK(r.nearest_max_cm < 1e-6 && r.coverage == 1, "metres copy: nearest 0, coverage 1");
        gpdm_quality_result_free(&r);
    }
    /* cropped, moved 4 m and turned 70 degrees: root-relative poses are the same */
    gpdm_motion cm = {0};
    crop(&bm, 40, 200, &cm);
    turn_place(&bs, &cm, 70, 4.0 / U, -2.5 / U);
    if (CHECK(run1(&bs, &cm, NULL, &r) == 0, "moved + turned")) {
        printf("moved + turned: nearest mean %.3g cm, max %.3g cm, jitter %.6g\n",
               r.nearest_mean_cm, r.nearest_max_cm, r.jitter_mean);
        CHECK(r.nearest_max_cm < 1e-6, "moved + turned: nearest 0 (%g cm)", r.nearest_max_cm);
        gpdm_quality_result_free(&r);
    }
    gpdm_quality_opts o;
    gpdm_quality_opts_default(&o);
    o.subsample = 2;
    if (CHECK(run1(&bs, &cm, &o, &r) == 0, "moved + turned at 60 fps")) {
        CHECK(r.fps == 60 && r.subsample == 2 && r.train_frames_measured == 158,
              "60 fps: every 2nd");
        CHECK(r.nearest_max_cm < 1e-6, "moved + turned at 60 fps: nearest 0 (%g cm)",
              r.nearest_max_cm);
        gpdm_quality_result_free(&r);
    }
    /* a heading is not a position: an unturned crop placed elsewhere differs only in place */
    gpdm_motion um = {0};
    crop(&bm, 40, 200, &um);
    for (int f = 0; f < um.nframes; f++)
        um.data[(size_t)f * um.nchan] += 10 / U;
    if (CHECK(run1(&bs, &um, NULL, &r) == 0, "moved")) {
        CHECK(r.nearest_max_cm < 1e-6, "moved: nearest 0");
        gpdm_quality_result_free(&r);
    }
    /* without the turn-back the turned clip would be far away: the test can fail */
    gpdm_quality_result_free(&r);
    gpdm_motion_free(&um);
    gpdm_motion_free(&cm);
    gpdm_skel_free(&bs);
    gpdm_skel_free(&ms);
    gpdm_motion_free(&bm);
    gpdm_motion_free(&mm);
}

/* lradius (elbow) rx + A sin(w t): descendants turn about the world axis u = Q_parent C e_x
 * through the elbow, so each moves by A sin(w t) (u x r) for its lever arm r, and the second
 * difference adds (4 sin^2(w dt / 2) / dt^2)^2 A^2 sin^2(w t) |u x r|^2 to the mean square
 * acceleration (the cross term with the walk averages out) */
static void test_oscillation(const gpdm_quality_result *base)
{
    const int j = gpdm_skel_find(&S, "lradius"), col = chan_col(&S, j, GPDM_CH_RX);
    if (!CHECK(j > 0 && col >= 0, "lradius rx")) return;
    const double A = 5.0, fq = 15.0, dt = M.frame_time, w = 2 * M_PI * fq;
    gpdm_motion om = {0};
    crop(&M, 0, M.nframes, &om);
    for (int f = 0; f < om.nframes; f++)
        om.data[(size_t)f * om.nchan + col] += A * sin(w * f * dt);
    /* expected added mean square, from FK of the original */
    const int J = base->njoints, T = M.nframes;
    double *pos = malloc((size_t)S.njoints * 3 * sizeof(double));
    double *rot = malloc((size_t)S.njoints * 9 * sizeof(double));
    const double ce = 4 * sin(w * dt / 2) * sin(w * dt / 2) / (dt * dt), Ar = A * M_PI / 180;
    double add = 0;
    int ndesc = 0;
    for (int f = 1; f + 1 < T; f++) {
        gpdm_skel_fk(&S, M.data + (size_t)f * M.nchan, pos, rot);
        const double *Qp = rot + 9 * S.joints[j].parent, *C = S.joints[j].C;
        const double c0[3] = {C[0], C[3], C[6]};
        const double u[3] = {Qp[0] * c0[0] + Qp[1] * c0[1] + Qp[2] * c0[2],
                             Qp[3] * c0[0] + Qp[4] * c0[1] + Qp[5] * c0[2],
                             Qp[6] * c0[0] + Qp[7] * c0[1] + Qp[8] * c0[2]};
        const double s = sin(w * f * dt);
        ndesc = 0;
        for (int k = 0; k < J; k++) {
            int q = base->joints[k];
            while (q >= 0 && q != j)
                q = S.joints[q].parent;
            if (q != j || base->joints[k] == j) continue;
            ndesc++;
            const double *p = pos + 3 * base->joints[k], *o = pos + 3 * j;
            const double r[3] = {U * (p[0] - o[0]), U * (p[1] - o[1]), U * (p[2] - o[2])};
            const double x[3] = {u[1] * r[2] - u[2] * r[1], u[2] * r[0] - u[0] * r[2],
                                 u[0] * r[1] - u[1] * r[0]};
            add += ce * ce * Ar * Ar * s * s * (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        }
    }
    add /= (double)(T - 2) * J;
    free(pos);
    free(rot);
    const double expect = sqrt(base->train_jitter * base->train_jitter + add);
    gpdm_quality_result r;
    if (CHECK(run1(&S, &om, NULL, &r) == 0, "oscillation")) {
        printf("oscillation %g deg at %g Hz on lradius (%d measured joints move): jitter %.4g, "
               "expected %.4g (ratio %.4g), skate ratio %.12g\n",
               A, fq, ndesc, r.jitter_mean, expect, r.jitter_ratio, r.skate_ratio);
        CHECK(ndesc == 5, "oscillation: 5 measured joints below the elbow (%d)", ndesc);
        CHECK(r.jitter_ratio > 1.5, "oscillation raises jitter (ratio %g)", r.jitter_ratio);
        CHECK_CLOSE(r.jitter_mean, expect, 0.02, 0, "oscillation: jitter as computed");
        CHECK_CLOSE(r.skate_ratio, 1, 1e-9, 0, "oscillation: skate unchanged");
        gpdm_quality_result_free(&r);
    }
    gpdm_motion_free(&om);
}

/* the root slides sideways (x; the walk goes along +z) at v: every foot's horizontal
 * velocity in contact gains v, the contact frames stay the same, so the mean speed lies in
 * [v - s0, v + s0] (s0 the clip's skate); a constant velocity adds no acceleration */
static void test_slide(const gpdm_quality_result *base)
{
    const double v = 1.0;
    const int tx = chan_col(&S, 0, GPDM_CH_TX);
    gpdm_motion sm = {0};
    crop(&M, 0, M.nframes, &sm);
    for (int f = 0; f < sm.nframes; f++)
        sm.data[(size_t)f * sm.nchan + tx] += v * f * sm.frame_time / U;
    gpdm_quality_result r;
    if (CHECK(run1(&S, &sm, NULL, &r) == 0, "slide")) {
        const double s0 = base->train_skate, s = r.skate_mean;
        printf("slide %g m/s: skate %.4g m/s (clip %.4g, ratio %.4g), jitter ratio %.12g\n", v, s,
               s0, r.skate_ratio, r.jitter_ratio);
        CHECK(s >= v - s0 && s <= v + s0, "slide: skate %g in [%g, %g]", s, v - s0, v + s0);
        CHECK(r.skate_ratio > 2, "slide raises skate");
        CHECK_CLOSE(r.jitter_ratio, 1, 1e-6, 0, "slide: jitter unchanged");
        CHECK(r.nearest_max_cm < 1e-6, "slide: poses unchanged");
        gpdm_quality_result_free(&r);
    }
    gpdm_motion_free(&sm);
}

static void test_pairs(void)
{
    gpdm_err err;
    gpdm_quality_result r;
    gpdm_quality_input two[3] = {in_of(&S, &M, "a"), in_of(&S, &M, "b"), in_of(&S, &M, "c")};
    if (CHECK(run(two, 2, NULL, &r, &err) == 0, "two identical")) {
        CHECK(r.npairs == 1 && r.pair_min_cm < 1e-6 && r.pair_mean_cm < 1e-6,
              "identical: pairwise 0 (%g)", r.pair_min_cm);
        CHECK(r.agent[0].closest == 1 && r.agent[1].closest == 0 && r.agent[0].closest_shift == 0,
              "identical: closest each other at shift 0");
        gpdm_quality_result_free(&r);
    }
    /* offset in time by 0.4 s (48 frames): distance 0 at shift -48 */
    const int d = 48, n = M.nframes - d;
    gpdm_motion a = {0}, b = {0}, c = {0};
    crop(&M, 0, n, &a);
    crop(&M, d, n, &b);
    two[0] = in_of(&S, &a, "a");
    two[1] = in_of(&S, &b, "b");
    if (CHECK(run(two, 2, NULL, &r, &err) == 0, "offset 0.4 s")) {
        printf("offset 0.4 s: pairwise %.3g cm at shift %d\n", r.pair_min_cm,
               r.agent[0].closest_shift);
        CHECK(r.pair_min_cm < 1e-6, "offset 0.4 s: pairwise 0 (%g cm)", r.pair_min_cm);
        CHECK(r.agent[0].closest_shift == -d && r.agent[1].closest_shift == d,
              "offset 0.4 s: shift");
        gpdm_quality_result_free(&r);
    }
    /* offset 0.8 s: beyond the 0.6 s search, so not 0 */
    gpdm_motion_free(&a);
    gpdm_motion_free(&b);
    const int d2 = 96, n2 = M.nframes - d2;
    crop(&M, 0, n2, &a);
    crop(&M, d2, n2, &b);
    crop(&M, 20, 150, &c);
    two[0] = in_of(&S, &a, "a");
    two[1] = in_of(&S, &b, "b");
    two[2] = in_of(&S, &c, "c");
    if (CHECK(run(two, 2, NULL, &r, &err) == 0, "offset 0.8 s")) {
        printf("offset 0.8 s: pairwise %.3g cm at shift %d\n", r.pair_min_cm,
               r.agent[0].closest_shift);
        CHECK(r.pair_min_cm > 1, "offset 0.8 s: not 0 (%g cm)", r.pair_min_cm);
        gpdm_quality_result_free(&r);
    }
    /* three: a (0..219), b (96..315), c (20..169, shorter): a-c at shift 20 is 0 */
    if (CHECK(run(two, 3, NULL, &r, &err) == 0, "three")) {
        CHECK(r.npairs == 3 && r.pair_min_cm < 1e-6 && r.pair_min_a == 0 && r.pair_min_b == 2,
              "three: a and c closest (%d %d, %g)", r.pair_min_a, r.pair_min_b, r.pair_min_cm);
        CHECK(r.agent[0].closest == 2 && r.agent[0].closest_shift == -20 &&
                  r.agent[2].closest == 0 && r.agent[2].closest_shift == 20,
              "three: shifts (%d %d)", r.agent[0].closest_shift, r.agent[2].closest_shift);
        CHECK(r.agent[1].closest_cm > 1, "three: b far from both");
        gpdm_quality_result_free(&r);
    }
    gpdm_motion_free(&a);
    gpdm_motion_free(&b);
    gpdm_motion_free(&c);
}

/* Half of 07_01 covers all of it: the walk repeats and 158 frames (1.3 s) hold a whole
 * gait cycle. So the known answer uses a training clip of two halves that share no pose:
 * 07_01, then 07_01 with both arms raised 70 degrees; each half as the agent covers the
 * windows inside its own half (28 of 60) and none of the other's. */
static void test_coverage(void)
{
    gpdm_motion h = {0};
    crop(&M, 0, M.nframes / 2, &h);
    gpdm_quality_result r;
    if (CHECK(run1(&S, &h, NULL, &r) == 0, "half")) {
        printf("first half of 07_01: coverage %.3f (%d of %d windows)\n", r.coverage,
               r.windows_covered, r.windows);
        CHECK(r.coverage > 0.9, "first half of a repeating walk covers it (%g)", r.coverage);
        gpdm_quality_result_free(&r);
    }
    gpdm_motion_free(&h);
    const int T = M.nframes, C = M.nchan;
    const int cl = chan_col(&S, gpdm_skel_find(&S, "lhumerus"), GPDM_CH_RX);
    const int cr = chan_col(&S, gpdm_skel_find(&S, "rhumerus"), GPDM_CH_RX);
    gpdm_motion two = {0}, a = {0}, b = {0};
    gpdm_motion_alloc(&two, 2 * T, C, M.frame_time, NULL);
    memcpy(two.data, M.data, (size_t)T * C * sizeof(double));
    memcpy(two.data + (size_t)T * C, M.data, (size_t)T * C * sizeof(double));
    for (int f = T; f < 2 * T; f++) {
        two.data[(size_t)f * C + cl] -= 70;
        two.data[(size_t)f * C + cr] -= 70;
    }
    crop(&two, 0, T, &a);
    crop(&two, T, T, &b);
    gpdm_quality_input t = in_of(&S, &two, "two-part"), ia = in_of(&S, &a, "first"),
                       ib = in_of(&S, &b, "second");
    gpdm_err err;
    double cov[2] = {NAN, NAN};
    for (int k = 0; k < 2; k++) {
        if (!CHECK(gpdm_quality_measure(&t, k ? &ib : &ia, 1, NULL, &r, &err) == 0, "two-part: %s",
                   err.msg))
            continue;
        cov[k] = r.coverage;
        printf("two-part clip (%d frames), %s half as the agent: coverage %.3f (%d of %d windows), "
               "nearest %.3g cm\n",
               2 * T, k ? "second" : "first", r.coverage, r.windows_covered, r.windows,
               r.nearest_max_cm);
        CHECK(r.windows == 60 && r.windows_covered == 28, "two-part: 28 of 60 windows (%d of %d)",
              r.windows_covered, r.windows);
        CHECK(r.nearest_max_cm < 1e-6, "two-part: every agent frame is in the clip");
        gpdm_quality_result_free(&r);
    }
    gpdm_quality_input both[2] = {ia, ib};
    if (CHECK(gpdm_quality_measure(&t, both, 2, NULL, &r, &err) == 0, "two-part, both halves")) {
        /* all but the 4 windows across the junction (starts 280..310), which no agent has */
        CHECK(r.windows_covered == 56, "two-part: both halves cover 56 of 60 (%d)",
              r.windows_covered);
        CHECK(r.pair_min_cm > 10, "two-part: the halves differ (%g cm)", r.pair_min_cm);
        gpdm_quality_result_free(&r);
    }
    CHECK(cov[0] == cov[1], "two-part: the halves cover alike");
    gpdm_motion_free(&two);
    gpdm_motion_free(&a);
    gpdm_motion_free(&b);
}

static void test_rates(const gpdm_quality_result *base)
{
    /* every other frame at 60 fps: the default rate is 60, the clip subsampled by 2 */
    gpdm_motion h = {0};
    gpdm_motion_alloc(&h, (M.nframes + 1) / 2, M.nchan, 2 * M.frame_time, NULL);
    for (int f = 0; f < h.nframes; f++)
        memcpy(h.data + (size_t)f * h.nchan, M.data + (size_t)2 * f * M.nchan,
               (size_t)M.nchan * sizeof(double));
    gpdm_quality_result r;
    if (CHECK(run1(&S, &h, NULL, &r) == 0, "60 fps agent")) {
        CHECK(r.fps == 60 && r.subsample == 2 && r.agent[0].frames == 158,
              "60 fps agent: measured at 60");
        CHECK_CLOSE(r.jitter_ratio, 1, 1e-12, 0, "60 fps agent: jitter ratio");
        CHECK(r.nearest_max_cm < 1e-6 && r.coverage == 1, "60 fps agent: nearest 0, coverage 1");
        CHECK(r.window_frames == 20 && r.hop_frames == 5 && r.shift_frames == 36,
              "60 fps parameters");
        CHECK(r.train_jitter < base->train_jitter, "60 fps: less jitter than at 120 (%g, %g)",
              r.train_jitter, base->train_jitter);
        gpdm_quality_result_free(&r);
    }
    /* 50 fps: both resampled (ratios 2.4 and 1.2), close but not identical */
    gpdm_quality_opts o;
    gpdm_quality_opts_default(&o);
    o.fps = 50;
    if (CHECK(run1(&S, &h, &o, &r) == 0, "50 fps")) {
        printf("resampled to 50 fps: nearest mean %.3g cm max %.3g, jitter ratio %.4g, coverage "
               "%.3f\n",
               r.nearest_mean_cm, r.nearest_max_cm, r.jitter_ratio, r.coverage);
        CHECK(r.subsample == 0 && r.train_frames_measured == 132 && r.agent[0].frames == 131,
              "50 fps: resampled (%d %d)", r.train_frames_measured, r.agent[0].frames);
        CHECK(r.nearest_max_cm < 1.0 && r.nearest_mean_cm > 1e-6, "50 fps: nearest small, not 0");
        CHECK(fabs(r.jitter_ratio - 1) < 0.15, "50 fps: jitter ratio about 1");
        CHECK(r.coverage == 1, "50 fps: coverage 1");
        gpdm_quality_result_free(&r);
    }
    if (CHECK(run1(&S, &M, &o, &r) == 0, "50 fps copy")) {
        CHECK(r.nearest_max_cm < 1e-6 && fabs(r.jitter_ratio - 1) < 1e-12,
              "50 fps copy: identical");
        gpdm_quality_result_free(&r);
    }
    gpdm_motion_free(&h);
}

/* nearest and pairwise against brute force on poses computed here, with another clip */
static void test_brute(void)
{
    gpdm_skel s2 = {0};
    gpdm_motion m2 = {0}, a = {0}, b = {0};
    gpdm_err err;
    if (gpdm_mocap_load(test_data("cmu/07.asf"), test_data("cmu/07_02.amc"), &s2, &m2, &err)) {
        printf("SKIP brute force: %s\n", err.msg);
        return;
    }
    gpdm_skel bs = {0};
    gpdm_motion bm = {0};
    gpdm_convert_to_bvh(&S, &M, 1.0, &bs, &bm, &err);
    crop(&bm, 37, 250, &a);
    turn_place(&bs, &a, -120, 1 / U, 3 / U);
    crop(&m2, 10, 300, &b);
    gpdm_quality_input ag[3] = {in_of(&s2, &m2, "07_02"), in_of(&bs, &a, "07_01 turned"),
                                in_of(&S, &b, "07_02 crop")};
    gpdm_quality_result r;
    if (!CHECK(run(ag, 3, NULL, &r, &err) == 0, "brute: measured")) goto out;
    const int D = 3 * (r.njoints - 1), S0 = r.shift_frames;
    double *tr = rel_poses(&S, &M, U, &r);
    const gpdm_motion *mm[3] = {&m2, &a, &b};
    const gpdm_skel *ss[3] = {&s2, &bs, &S};
    double *rel[3];
    for (int i = 0; i < 3; i++)
        rel[i] = rel_poses(ss[i], mm[i], U, &r);
    double worst = 0, sum = 0;
    long nf = 0;
    for (int i = 0; i < 3; i++) {
        double si = 0, mi = 0;
        for (int f = 0; f < mm[i]->nframes; f++) {
            double best = INFINITY;
            for (int t = 0; t < M.nframes; t++)
                best = fmin(best, rms_cm(rel[i] + (size_t)f * D, tr + (size_t)t * D, D));
            si += best;
            mi = fmax(mi, best);
        }
        worst = fmax(worst, fabs(si / mm[i]->nframes - r.agent[i].nearest_mean_cm));
        worst = fmax(worst, fabs(mi - r.agent[i].nearest_max_cm));
        sum += si;
        nf += mm[i]->nframes;
    }
    worst = fmax(worst, fabs(sum / nf - r.nearest_mean_cm));
    double pw = 0, pmin = INFINITY, psum = 0;
    for (int i = 0; i < 3; i++)
        for (int k = i + 1; k < 3; k++) {
            const int Ti = mm[i]->nframes, Tk = mm[k]->nframes,
                      minov = ((Ti < Tk ? Ti : Tk) + 1) / 2;
            double best = INFINITY;
            for (int s = -S0; s <= S0; s++) {
                const int lo = s < 0 ? -s : 0, hi = Ti < Tk - s ? Ti : Tk - s;
                if (hi - lo < minov) continue;
                double acc = 0;
                for (int t = lo; t < hi; t++) {
                    const double e =
                        rms_cm(rel[i] + (size_t)t * D, rel[k] + (size_t)(t + s) * D, D);
                    acc += e * e;
                }
                best = fmin(best, sqrt(acc / (hi - lo)));
            }
            pmin = fmin(pmin, best);
            psum += best;
            const double ci = r.agent[i].closest == k ? r.agent[i].closest_cm : INFINITY;
            if (isfinite(ci)) pw = fmax(pw, fabs(ci - best));
        }
    pw = fmax(pw, fabs(pmin - r.pair_min_cm));
    pw = fmax(pw, fabs(psum / 3 - r.pair_mean_cm));
    printf("brute force: nearest %.4g cm (max %.4g), pairwise mean %.4g min %.4g; worst "
           "differences %.2g, %.2g cm\n",
           r.nearest_mean_cm, r.nearest_max_cm, r.pair_mean_cm, r.pair_min_cm, worst, pw);
    CHECK(worst < 1e-9, "nearest = brute force (%g cm)", worst);
    CHECK(pw < 1e-9, "pairwise = brute force (%g cm)", pw);
    CHECK(r.agent[0].nearest_mean_cm > 0.5, "07_02 is not 07_01 (%g cm)",
          r.agent[0].nearest_mean_cm);
    CHECK(r.agent[1].nearest_max_cm < 1e-6, "turned crop: nearest 0");
    free(tr);
    for (int i = 0; i < 3; i++)
        free(rel[i]);
    gpdm_quality_result_free(&r);
out:
    gpdm_skel_free(&s2);
    gpdm_skel_free(&bs);
    gpdm_motion_free(&m2);
    gpdm_motion_free(&bm);
    gpdm_motion_free(&a);
    gpdm_motion_free(&b);
}

static void expect_fail(const char *what, const gpdm_quality_input *t, const gpdm_quality_input *ag,
                        int n, const gpdm_quality_opts *o, int code, const char *needle)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_quality_result r;
    memset(&r, 0x5a, sizeof r);
    int rc = gpdm_quality_measure(t, ag, n, o, &r, &err);
    CHECK(rc == code, "%s: status %d, want %d (%s)", what, rc, code, err.msg);
    CHECK(!strchr(err.msg, '\n') && (!needle || strstr(err.msg, needle)),
          "%s: message '%s' (want '%s')", what, err.msg, needle ? needle : "");
    CHECK(r.agent == NULL && r.joints == NULL && r.nagents == 0, "%s: result zeroed", what);
    if (rc == code) printf("  refused %s: %s\n", what, err.msg);
}

static void test_bad(void)
{
    gpdm_quality_input t = in_of(&S, &M, TRAIN);
    gpdm_skel ws = {0};
    gpdm_motion wm = {0};
    gpdm_err err;
    /* a renamed joint */
    gpdm_convert_to_bvh(&S, &M, 1.0, &ws, &wm, &err);
    strcpy(ws.joints[gpdm_skel_find(&ws, "lfemur")].name, "LeftUpLeg");
    gpdm_quality_input a = in_of(&ws, &wm, "other.bvh");
    expect_fail("renamed joint", &t, &a, 1, NULL, GPDM_ERR_MISMATCH,
                "other.bvh: skeleton does not match");
    strcpy(ws.joints[gpdm_skel_find(&ws, "LeftUpLeg")].name, "LFEMUR"); /* case does not matter */
    gpdm_quality_result r;
    if (CHECK(gpdm_quality_measure(&t, &a, 1, NULL, &r, &err) == 0,
              "names match case-insensitively"))
        gpdm_quality_result_free(&r);
    /* a bone of another length, another rest direction */
    const int tib = gpdm_skel_find(&ws, "ltibia");
    for (int i = 0; i < 3; i++)
        ws.joints[tib].offset[i] *= 1.4;
    expect_fail("longer thigh", &t, &a, 1, NULL, GPDM_ERR_MISMATCH, "'ltibia'");
    for (int i = 0; i < 3; i++)
        ws.joints[tib].offset[i] /= 1.4;
    const int hum = gpdm_skel_find(&ws, "lhumerus");
    const double ox = ws.joints[hum].offset[0];
    ws.joints[hum].offset[0] = -ox;
    expect_fail("other rest direction", &t, &a, 1, NULL, GPDM_ERR_MISMATCH, "'lhumerus'");
    ws.joints[hum].offset[0] = ox;
    /* another skeleton altogether */
    gpdm_skel s10 = {0};
    gpdm_motion m10 = {0};
    if (gpdm_mocap_load(NULL, test_data("bvh/10_01.bvh"), &s10, &m10, &err) == 0) {
        gpdm_quality_input b = in_of(&s10, &m10, "10_01.bvh");
        expect_fail("another subject's BVH", &t, &b, 1, NULL, GPDM_ERR_MISMATCH,
                    "10_01.bvh: skeleton does not match");
    }
    gpdm_skel_free(&s10);
    gpdm_motion_free(&m10);
    /* empty, too short, NaN, channel count */
    gpdm_motion e = {0};
    gpdm_motion_alloc(&e, 0, M.nchan, M.frame_time, NULL);
    gpdm_quality_input ea = in_of(&S, &e, "empty.amc");
    expect_fail("empty motion", &t, &ea, 1, NULL, GPDM_ERR_INVALID, "empty.amc");
    gpdm_motion_free(&e);
    crop(&M, 0, 2, &e);
    expect_fail("2 frames", &t, &ea, 1, NULL, GPDM_ERR_INVALID, "fewer than 3");
    gpdm_motion_free(&e);
    crop(&M, 0, 100, &e);
    e.data[57 * e.nchan + 10] = NAN;
    gpdm_quality_input ok = in_of(&S, &M, "ok.amc");
    gpdm_quality_input two[2] = {ok, ea};
    two[1].name = "nan.amc";
    expect_fail("NaN", &t, two, 2, NULL, GPDM_ERR_NUMERIC, "nan.amc: frame 57");
    gpdm_quality_input tn = in_of(&S, &e, "nan-train.amc");
    expect_fail("NaN in the training clip", &tn, &ok, 1, NULL, GPDM_ERR_NUMERIC, "nan-train.amc");
    e.data[57 * e.nchan + 10] = 0;
    e.frame_time = NAN;
    expect_fail("frame time NaN", &t, &ea, 1, NULL, GPDM_ERR_NUMERIC, "frame time");
    e.frame_time = M.frame_time;
    e.nchan--;
    expect_fail("channel count", &t, &ea, 1, NULL, GPDM_ERR_MISMATCH, "channels");
    e.nchan++;
    gpdm_motion_free(&e);
    expect_fail("no agents", &t, &ok, 0, NULL, GPDM_ERR_INVALID, "no agents");
    gpdm_quality_opts o;
    gpdm_quality_opts_default(&o);
    o.hop = 0;
    expect_fail("hop 0", &t, &ok, 1, &o, GPDM_ERR_INVALID, NULL);
    gpdm_quality_opts_default(&o);
    o.fps = 1; /* 07_01 is 2.6 s: 3 frames at 1 fps, an agent of 100 frames 1 */
    gpdm_motion s3 = {0};
    crop(&M, 0, 100, &s3);
    gpdm_quality_input sa = in_of(&S, &s3, "short.amc");
    expect_fail("too few frames at the rate", &t, &sa, 1, &o, GPDM_ERR_INVALID, "short.amc");
    gpdm_motion_free(&s3);
    /* a BVH training clip needs its unit */
    gpdm_quality_input bt = in_of(&ws, &wm, "train.bvh");
    expect_fail("BVH training without a unit", &bt, &ok, 1, NULL, GPDM_ERR_INVALID, "unit");
    bt.unit_m = U;
    if (CHECK(gpdm_quality_measure(&bt, &ok, 1, NULL, &r, &err) == 0,
              "BVH training with its unit")) {
        CHECK(r.nearest_max_cm < 1e-6 && fabs(r.jitter_ratio - 1) < 1e-9,
              "AMC agent of a BVH clip");
        gpdm_quality_result_free(&r);
    }
    gpdm_skel_free(&ws);
    gpdm_motion_free(&wm);
}

static void test_heading(void)
{
    double R[9], R2[9];
    gpdm_rot_axis(1, 30, R);
    CHECK_CLOSE(gpdm_quality_heading_deg(R, 0), 30, 1e-12, 1e-12, "heading of Ry(30)");
    gpdm_rot_axis(0, 20, R2);
    gpdm_mat3_mul(R, R2, R2); /* pitch does not change the heading */
    CHECK_CLOSE(gpdm_quality_heading_deg(R2, 0), 30, 1e-12, 1e-12, "heading of Ry(30) Rx(20)");
    gpdm_rot_axis(0, 90, R);
    CHECK(gpdm_quality_heading_deg(R, 12.5) == 12.5, "vertical forward axis keeps the heading");
    CHECK(gpdm_quality_is_foot("LTOES") && gpdm_quality_is_foot("RightToeBase") &&
              !gpdm_quality_is_foot("lfemur"),
          "foot names");
}

/* 100 agents x 240 frames (crops of 07_02, placed apart), 31 joints, against the 316 frames */
static void test_cost(void)
{
    gpdm_skel s2 = {0};
    gpdm_motion m2 = {0};
    gpdm_err err;
    if (gpdm_mocap_load(test_data("cmu/07.asf"), test_data("cmu/07_02.amc"), &s2, &m2, &err))
        return;
    const int n = 100, T = 240;
    gpdm_motion *am = calloc(n, sizeof *am);
    gpdm_quality_input *ag = calloc(n, sizeof *ag);
    for (int i = 0; i < n; i++) {
        crop(&m2, i % (m2.nframes - T), T, &am[i]);
        for (int f = 0; f < T; f++)
            am[i].data[(size_t)f * am[i].nchan] += 0.5 * i; /* placed apart */
        ag[i] = in_of(&s2, &am[i], NULL);
    }
    gpdm_quality_result r;
    const clock_t c0 = clock();
    if (CHECK(run(ag, n, NULL, &r, &err) == 0, "cost: measured (%s)", err.msg)) {
        const double cpu = (double)(clock() - c0) / CLOCKS_PER_SEC;
        printf(
            "cost: %d agents x %d frames x %d joints vs %d frames: %.3f s (cpu %.3f s); pairwise "
            "mean %.3g min %.3g cm, coverage %.3f\n",
            n, T, r.njoints, r.train_frames_measured, r.seconds, cpu, r.pair_mean_cm, r.pair_min_cm,
            r.coverage);
        CHECK(r.npairs == n * (n - 1) / 2 && r.pair_min_cm < 1e-6, "cost: pairs (crops overlap)");
        /* the time is printed, not asserted: speed is measured in bench/, not in tests */
        gpdm_quality_result_free(&r);
    }
    for (int i = 0; i < n; i++)
        gpdm_motion_free(&am[i]);
    free(am);
    free(ag);
    gpdm_skel_free(&s2);
    gpdm_motion_free(&m2);
}

int main(void)
{
    test_require_data();
    struct stat st;
    if (stat(test_data("cmu/07_01.amc"), &st) != 0) {
        printf("SKIP: no %s\n", test_data("cmu/07_01.amc"));
        return 77;
    }
    gpdm_err err;
    if (!CHECK(gpdm_mocap_load(test_data("cmu/07.asf"), test_data("cmu/07_01.amc"), &S, &M, &err) ==
                   0,
               "load 07_01: %s", err.msg))
        return test_summary();
    U = gpdm_skel_unit_m(&S);
    openblas_set_num_threads(1); /* as the gpdm command runs it */
    test_heading();
    gpdm_quality_result base;
    memset(&base, 0, sizeof base);
    test_copy(&base);
    if (base.agent) {
        test_bvh_copies(&base);
        test_oscillation(&base);
        test_slide(&base);
        test_rates(&base);
    }
    test_pairs();
    test_coverage();
    test_brute();
    test_bad();
    test_cost();
    gpdm_quality_result_free(&base);
    gpdm_skel_free(&S);
    gpdm_motion_free(&M);
    return test_summary();
}
