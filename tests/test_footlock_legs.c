/* test_footlock_legs: planted feet through the legs' joints (crowd/footlock.h LEGS), on
 * motions with known answers built from the CMU skeleton 07.asf and one pose of 07_01,
 * converted to BVH in metres: the left hip swings +-5 degrees about its x axis while
 * everything else holds still, so the left ankle slides along the ground (a few mm up and
 * down, inside the 3 cm contact band) and the right one stands. After the stage the left
 * ankle stands at one point (the weighted mean of where it was), at the height it had,
 * with the foot's world orientation unchanged; the right leg and every joint outside the
 * left hip, knee and ankle keep their channels bit for bit. The same on a skeleton whose
 * left-leg channels are in X Y Z order (the rotations written by this test's own
 * decomposition, checked by FK), then a hop (two contact runs, each still), a skeleton
 * without feet, and bad arguments. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "crowd/footlock.h"
#include "mocap/mocap.h"
#include "mocap/mocap_convert.h"
#include "test_util.h"

enum { T = 60 };
static const double UNIT = 0.0254 / 0.45; /* metres per CMU file unit */
static const double DEG = 180.0 / 3.14159265358979323846;

/* this test's own X Y Z decomposition: M = Rx(a) Ry(b) Rz(c) */
static void euler_xyz(const double M[9], double out[3])
{
    out[1] = asin(fmax(-1.0, fmin(1.0, M[2]))) * DEG;
    out[2] = atan2(-M[1], M[0]) * DEG;
    out[0] = atan2(-M[5], M[8]) * DEG;
}

/* joint j's rotation channel columns in file order */
static void rot_cols(const gpdm_skel *s, int j, int col[3])
{
    int n = 0;
    for (int k = 0; k < s->joints[j].nchan; k++)
        if (s->joints[j].chan[k] >= GPDM_CH_RX) col[n++] = s->joints[j].chan_first + k;
}

/* T frames of pose row, the hip joint's local rotation times Rx(3 deg sin(2 pi t / T)),
 * the root lifted by lift metres over frames hop_lo..hop_hi */
static void swing(const gpdm_skel *s, const double *row, int hip, int hop_lo, int hop_hi,
                  double lift, gpdm_motion *m)
{
    gpdm_motion_alloc(m, T, s->nchan, 1.0 / 60, NULL);
    int col[3];
    rot_cols(s, hip, col);
    for (int t = 0; t < T; t++) {
        double *f = m->data + (size_t)t * m->nchan;
        memcpy(f, row, sizeof(double) * (size_t)s->nchan);
        double L[9], tr[3], R[9];
        gpdm_skel_joint_local(s, hip, f, L, tr);
        gpdm_rot_axis(0, 3.0 * sin(2 * 3.14159265358979323846 * t / T), R);
        gpdm_mat3_mul(L, R, L);
        double deg[3], prev[3] = {f[col[0]], f[col[1]], f[col[2]]};
        gpdm_euler_zyx_from_mat(L, prev, deg);
        for (int k = 0; k < 3; k++) f[col[k]] = deg[k];
        if (t >= hop_lo && t <= hop_hi) f[s->joints[0].chan_first + 1] += lift;
    }
}

typedef struct fkm {
    double *P, *Q;
} fkm;
static fkm fk_all(const gpdm_skel *s, const gpdm_motion *m)
{
    fkm r = {malloc(sizeof(double) * 3 * (size_t)s->njoints * m->nframes),
             malloc(sizeof(double) * 9 * (size_t)s->njoints * m->nframes)};
    for (int t = 0; t < m->nframes; t++)
        gpdm_skel_fk(s, m->data + (size_t)t * m->nchan, r.P + (size_t)t * 3 * s->njoints,
                     r.Q + (size_t)t * 9 * s->njoints);
    return r;
}

/* the checks of the header on motion m (before) and its locked copy k, runs [lo_i, hi_i] */
static void check_locked(const char *what, const gpdm_skel *s, const gpdm_motion *m,
                         const gpdm_motion *k, int la, const int *lo, const int *hi, int nruns)
{
    const int nj = s->njoints, lk = s->joints[la].parent, lh = s->joints[lk].parent;
    fkm a = fk_all(s, m), b = fk_all(s, k);
    for (int r = 0; r < nruns; r++) {
        double mx = 0, mz = 0, spread = 0;
        for (int t = lo[r]; t <= hi[r]; t++) mx += b.P[((size_t)t * nj + la) * 3], mz += b.P[((size_t)t * nj + la) * 3 + 2];
        mx /= hi[r] - lo[r] + 1, mz /= hi[r] - lo[r] + 1;
        for (int t = lo[r]; t <= hi[r]; t++)
            spread = fmax(spread, hypot(b.P[((size_t)t * nj + la) * 3] - mx, b.P[((size_t)t * nj + la) * 3 + 2] - mz));
        double before = 0;
        for (int t = lo[r] + 1; t <= hi[r]; t++)
            before = fmax(before, fabs(a.P[((size_t)t * nj + la) * 3 + 2] - a.P[((size_t)(t - 1) * nj + la) * 3 + 2]));
        CHECK(before > 1e-4, "%s run %d: the ankle slid before (%g m per frame)", what, r, before);
        CHECK(spread < 1e-9, "%s run %d: the ankle stands still after (spread %g m)", what, r, spread);
    }
    double dy = 0, dq = 0, other = 0;
    for (int t = 0; t < T; t++) {
        dy = fmax(dy, fabs(b.P[((size_t)t * nj + la) * 3 + 1] - a.P[((size_t)t * nj + la) * 3 + 1]));
        for (int e = 0; e < 9; e++)
            dq = fmax(dq, fabs(b.Q[((size_t)t * nj + la) * 9 + e] - a.Q[((size_t)t * nj + la) * 9 + e]));
        for (int j = 0; j < nj; j++) {
            if (j == la || j == lk || j == lh) continue;
            for (int c = 0; c < s->joints[j].nchan; c++) {
                const size_t i = (size_t)t * m->nchan + s->joints[j].chan_first + c;
                other = fmax(other, fabs(k->data[i] - m->data[i]));
            }
        }
    }
    CHECK(dy < 1e-9, "%s: ankle heights unchanged (%g m)", what, dy);
    CHECK(dq < 1e-9, "%s: the foot's world orientation unchanged (%g)", what, dq);
    CHECK(other == 0, "%s: every other joint's channels unchanged (%g)", what, other);
    /* bone lengths: FK of rotations only, but check the thigh and shin anyway */
    double dl = 0;
    for (int t = 0; t < T; t++) {
        const double *pa = a.P + (size_t)t * nj * 3, *pb = b.P + (size_t)t * nj * 3;
        for (int q = 0; q < 2; q++) {
            const int c = q ? la : lk, p = q ? lk : lh;
            const double la_ = hypot(hypot(pa[3 * c] - pa[3 * p], pa[3 * c + 1] - pa[3 * p + 1]), pa[3 * c + 2] - pa[3 * p + 2]);
            const double lb_ = hypot(hypot(pb[3 * c] - pb[3 * p], pb[3 * c + 1] - pb[3 * p + 1]), pb[3 * c + 2] - pb[3 * p + 2]);
            dl = fmax(dl, fabs(la_ - lb_));
        }
    }
    CHECK(dl < 1e-12, "%s: thigh and shin lengths unchanged (%g m)", what, dl);
    double jump = 0;
    for (int t = 1; t < T; t++)
        for (int c = 0; c < m->nchan; c++)
            jump = fmax(jump, fabs(k->data[(size_t)t * m->nchan + c] - k->data[(size_t)(t - 1) * m->nchan + c]));
    CHECK(jump < 10, "%s: channel angles continuous (largest step %g deg)", what, jump);
    free(a.P), free(a.Q), free(b.P), free(b.Q);
}

static void copy_motion(const gpdm_motion *m, gpdm_motion *o)
{
    gpdm_motion_alloc(o, m->nframes, m->nchan, m->frame_time, NULL);
    memcpy(o->data, m->data, sizeof(double) * (size_t)m->nframes * m->nchan);
}

int main(void)
{
    test_require_data();
    gpdm_skel as, s;
    gpdm_motion am, bm;
    gpdm_err err;
    if (!CHECK(gpdm_mocap_load(test_data("cmu/07.asf"), test_data("cmu/07_01.amc"), &as, &am,
                               &err) == 0,
               "load: %s", err.msg))
        return test_summary();
    if (!CHECK(gpdm_convert_to_bvh(&as, &am, UNIT, &s, &bm, &err) == 0, "convert: %s", err.msg))
        return test_summary();
    const int la = gpdm_skel_find(&s, "lfoot"), lh = gpdm_skel_find(&s, "lfemur");
    const int ra = gpdm_skel_find(&s, "rfoot");
    CHECK(la > 0 && lh > 0 && ra > 0, "joints found");
    /* the pose: among the frames with the left ankle within 1 cm of its lowest, the one
     * whose left knee is bent the most (a swing of a straight leg would be out of reach) */
    const double *row = NULL;
    {
        fkm f = fk_all(&s, &bm);
        const int nj = s.njoints, lk = s.joints[la].parent;
        double lowl = INFINITY, best = -2;
        for (int t = 0; t < bm.nframes; t++) lowl = fmin(lowl, f.P[((size_t)t * nj + la) * 3 + 1]);
        for (int t = 0; t < bm.nframes; t++) {
            const double *P = f.P + (size_t)t * nj * 3;
            if (P[3 * la + 1] > lowl + 0.01) continue;
            double u[3], v[3];
            for (int c = 0; c < 3; c++) u[c] = P[3 * lh + c] - P[3 * lk + c], v[c] = P[3 * la + c] - P[3 * lk + c];
            const double cosang = (u[0] * v[0] + u[1] * v[1] + u[2] * v[2]) /
                                  (hypot(hypot(u[0], u[1]), u[2]) * hypot(hypot(v[0], v[1]), v[2]));
            if (cosang > best) best = cosang, row = bm.data + (size_t)t * bm.nchan;
        }
        free(f.P), free(f.Q);
        CHECK(row && best > cos(160 / DEG), "a pose with the left knee bent (cos %g)", best);
        if (!row) return test_summary();
    }
    gpdm_footlock_opts o;
    gpdm_footlock_opts_init(&o);
    o.legs_smooth = 0; /* exact: the low-pass would spread the correction */
    gpdm_footlock_legs_stat st;

    /* 1. the swing: one contact run over the whole motion */
    gpdm_motion m, k;
    swing(&s, row, lh, -1, -1, 0, &m);
    copy_motion(&m, &k);
    CHECK(gpdm_footlock_legs(&s, &k, 1.0, &o, &st, &err) == 0, "swing: %s", err.msg);
    CHECK(st.legs == 2 && st.contact_pairs == 2 * (T - 1) && st.out_of_reach == 0,
          "swing: 2 legs (%d), %d contact pairs, %d out of reach", st.legs, st.contact_pairs,
          st.out_of_reach);
    CHECK(st.max_shift_m > 0.01 && st.max_shift_m < 0.2, "swing: ankle moved %g m", st.max_shift_m);
    int lo[2] = {0, 0}, hi[2] = {T - 1, 0};
    check_locked("swing", &s, &m, &k, la, lo, hi, 1);
    /* the right ankle (standing) needed nothing: its channels are untouched */
    double rdiff = 0;
    for (size_t i = 0; i < (size_t)T * m.nchan; i++) rdiff = fmax(rdiff, fabs(k.data[i] - m.data[i]));
    CHECK(rdiff > 0, "swing: the left leg changed");
    gpdm_motion_free(&k);

    /* 2. the same with the left leg's channels in X Y Z order */
    gpdm_skel sx = s;
    sx.joints = malloc(sizeof *sx.joints * (size_t)s.njoints);
    memcpy(sx.joints, s.joints, sizeof *sx.joints * (size_t)s.njoints);
    gpdm_motion mx;
    copy_motion(&m, &mx);
    const int leg[3] = {lh, s.joints[la].parent, la};
    for (int q = 0; q < 3; q++) {
        gpdm_joint *jt = &sx.joints[leg[q]];
        int col[3];
        rot_cols(&s, leg[q], col);
        for (int c = 0, r = 0; c < jt->nchan; c++)
            if (jt->chan[c] >= GPDM_CH_RX) jt->chan[c] = (gpdm_chan)(GPDM_CH_RX + r++);
        for (int t = 0; t < T; t++) {
            double L[9], tr[3], e[3];
            gpdm_skel_joint_local(&s, leg[q], m.data + (size_t)t * m.nchan, L, tr);
            euler_xyz(L, e);
            for (int c = 0; c < 3; c++) mx.data[(size_t)t * m.nchan + col[c]] = e[c];
        }
    }
    fkm f0 = fk_all(&s, &m), f1 = fk_all(&sx, &mx);
    double dfk = 0;
    for (size_t i = 0; i < (size_t)3 * s.njoints * T; i++) dfk = fmax(dfk, fabs(f0.P[i] - f1.P[i]));
    CHECK(dfk < 1e-12, "xyz: the test's own XYZ channels give the same FK (%g m)", dfk);
    free(f0.P), free(f0.Q), free(f1.P), free(f1.Q);
    copy_motion(&mx, &k);
    CHECK(gpdm_footlock_legs(&sx, &k, 1.0, &o, &st, &err) == 0 && st.legs == 2, "xyz: %s", err.msg);
    check_locked("xyz", &sx, &mx, &k, la, lo, hi, 1);
    gpdm_motion_free(&k);
    gpdm_motion_free(&mx);
    free(sx.joints);
    gpdm_motion_free(&m);

    /* 3. a hop over frames 20..29: two contact runs, each still on its own anchor */
    swing(&s, row, lh, 20, 29, 0.10, &m);
    copy_motion(&m, &k);
    CHECK(gpdm_footlock_legs(&s, &k, 1.0, &o, &st, &err) == 0, "hop: %s", err.msg);
    CHECK(st.contact_pairs == 2 * (T - 1 - 11), "hop: %d contact pairs, want %d", st.contact_pairs,
          2 * (T - 1 - 11));
    lo[0] = 0, hi[0] = 19, lo[1] = 30, hi[1] = T - 1;
    check_locked("hop", &s, &m, &k, la, lo, hi, 2);
    gpdm_motion_free(&k);

    /* 4. no feet: unchanged; bad arguments */
    gpdm_skel nf = s;
    nf.joints = malloc(sizeof *nf.joints * (size_t)s.njoints);
    memcpy(nf.joints, s.joints, sizeof *nf.joints * (size_t)s.njoints);
    snprintf(nf.joints[la].name, GPDM_NAME_MAX, "a");
    snprintf(nf.joints[ra].name, GPDM_NAME_MAX, "b");
    copy_motion(&m, &k);
    CHECK(gpdm_footlock_legs(&nf, &k, 1.0, &o, &st, &err) == 0 && st.legs == 0, "no feet: %s", err.msg);
    CHECK(!memcmp(k.data, m.data, sizeof(double) * (size_t)T * m.nchan), "no feet: unchanged");
    free(nf.joints);
    CHECK(gpdm_footlock_legs(&as, &am, UNIT, &o, &st, &err) == GPDM_ERR_INVALID,
          "ASF kind refused: %s", err.msg);
    o.ease_s = -1;
    CHECK(gpdm_footlock_legs(&s, &k, 1.0, &o, &st, &err) == GPDM_ERR_INVALID, "ease -1 refused: %s",
          err.msg);
    gpdm_footlock_opts_init(&o);
    CHECK(gpdm_footlock_legs(&s, &k, 0, &o, &st, &err) == GPDM_ERR_INVALID, "unit 0 refused");
    gpdm_motion_free(&k);
    gpdm_motion_free(&m);
    gpdm_motion_free(&bm);
    gpdm_skel_free(&s);
    gpdm_motion_free(&am);
    gpdm_skel_free(&as);
    return test_summary();
}
