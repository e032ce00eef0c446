/* test_footlock: planted feet by moving the root (crowd/footlock.h), on motions with known
 * answers built from the CMU skeleton 07.asf and one pose of 07_01: the pose held rigid while
 * the root slides at a constant speed (every foot in contact in every frame: the offsets are
 * exactly minus the slide, and the locked feet stand still), the same with a hop in the
 * middle (feet above the contact band: no correction there, so the offset holds), the
 * low-pass (interior steps still exact), a skeleton without feet (zero offsets), the feet
 * found by name, and bad arguments. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "crowd/footlock.h"
#include "mocap/mocap.h"
#include "test_util.h"

enum { T = 60 };
static const double UNIT = 0.0254 / 0.45; /* metres per CMU file unit */

static int chan_of(const gpdm_skel *s, gpdm_chan c)
{
    const gpdm_joint *r = &s->joints[0];
    for (int k = 0; k < r->nchan; k++)
        if (r->chan[k] == c) return r->chan_first + k;
    return -1;
}

/* pose 0 of src held for T frames, the root sliding dx file units per frame along x and,
 * for frames hop_lo..hop_hi, lifted by lift metres */
static void rigid(const gpdm_skel *s, const gpdm_motion *src, double dx, int hop_lo, int hop_hi,
                  double lift, gpdm_motion *out)
{
    gpdm_motion_alloc(out, T, src->nchan, 1.0 / 60, NULL);
    const int cx = chan_of(s, GPDM_CH_TX), cy = chan_of(s, GPDM_CH_TY);
    for (int t = 0; t < T; t++) {
        double *f = out->data + (size_t)t * out->nchan;
        memcpy(f, src->data, sizeof(double) * (size_t)src->nchan);
        f[cx] += dx * t;
        if (t >= hop_lo && t <= hop_hi) f[cy] += lift / UNIT;
    }
}

/* the largest horizontal step (m) of a foot over frame pairs where both frames are within
 * band of its lowest height, after adding the offsets to the root */
static double locked_slide(const gpdm_skel *s, gpdm_motion *m, const double *off, double band)
{
    const int cx = chan_of(s, GPDM_CH_TX), cz = chan_of(s, GPDM_CH_TZ);
    for (int t = 0; t < m->nframes; t++) {
        m->data[(size_t)t * m->nchan + cx] += off[2 * t] / UNIT;
        m->data[(size_t)t * m->nchan + cz] += off[2 * t + 1] / UNIT;
    }
    int feet[GPDM_FOOTLOCK_NFEET];
    const int nf = gpdm_footlock_feet(s, feet);
    double *P = malloc(sizeof(double) * 3 * (size_t)s->njoints * m->nframes), worst = 0;
    for (int t = 0; t < m->nframes; t++)
        gpdm_skel_fk(s, m->data + (size_t)t * m->nchan, P + (size_t)t * 3 * s->njoints, NULL);
    for (int k = 0; k < nf; k++) {
        double low = INFINITY;
        for (int t = 0; t < m->nframes; t++)
            low = fmin(low, P[((size_t)t * s->njoints + feet[k]) * 3 + 1] * UNIT);
        for (int t = 1; t < m->nframes; t++) {
            const double *a = P + ((size_t)(t - 1) * s->njoints + feet[k]) * 3;
            const double *b = P + ((size_t)t * s->njoints + feet[k]) * 3;
            if (a[1] * UNIT > low + band || b[1] * UNIT > low + band) continue;
            worst = fmax(worst, hypot(b[0] - a[0], b[2] - a[2]) * UNIT);
        }
    }
    free(P);
    return worst;
}

int main(void)
{
    test_require_data();
    gpdm_skel s;
    gpdm_motion src;
    gpdm_err err;
    if (!CHECK(gpdm_mocap_load(test_data("cmu/07.asf"), test_data("cmu/07_01.amc"), &s, &src,
                               &err) == 0,
               "load: %s", err.msg))
        return test_summary();
    int feet[GPDM_FOOTLOCK_NFEET];
    const int nf = gpdm_footlock_feet(&s, feet);
    CHECK(nf == 4 && !strcmp(s.joints[feet[0]].name, "lfoot") &&
              !strcmp(s.joints[feet[1]].name, "ltoes") && !strcmp(s.joints[feet[2]].name, "rfoot") &&
              !strcmp(s.joints[feet[3]].name, "rtoes"),
          "feet: lfoot ltoes rfoot rtoes (%d found)", nf);

    gpdm_footlock_opts o;
    gpdm_footlock_opts_init(&o);
    double off[2 * T];
    gpdm_footlock_stat st;
    const double dx = 0.3; /* file units per frame: 1.0 m/s at 60 fps */

    /* 1. a rigid slide, no low-pass: offset_t = -dx t exactly, feet locked */
    gpdm_motion m;
    rigid(&s, &src, dx, -1, -1, 0, &m);
    o.smooth = 0;
    CHECK(gpdm_footlock_offsets(&s, &m, UNIT, &o, off, &st, &err) == 0, "slide: %s", err.msg);
    double worst = 0;
    for (int t = 0; t < T; t++)
        worst = fmax(worst, fabs(off[2 * t] + dx * UNIT * t) + fabs(off[2 * t + 1]));
    CHECK(worst < 1e-12, "slide: offsets = minus the slide (err %g m)", worst);
    CHECK(st.contact_pairs == T - 1, "slide: every pair in contact (%d)", st.contact_pairs);
    CHECK_CLOSE(st.slide_before, dx * UNIT * 60, 1e-9, 0, "slide: speed before (m/s)");
    CHECK_CLOSE(st.max_offset_m, dx * UNIT * (T - 1), 1e-9, 0, "slide: largest offset");
    const double after = locked_slide(&s, &m, off, o.contact_m);
    CHECK(after < 1e-9, "slide: feet still after the lock (%g m per frame)", after);
    gpdm_motion_free(&m);

    /* 2. a hop over frames 20..29 (10 cm up): pairs touching it are out of contact */
    rigid(&s, &src, dx, 20, 29, 0.10, &m);
    CHECK(gpdm_footlock_offsets(&s, &m, UNIT, &o, off, &st, &err) == 0, "hop: %s", err.msg);
    CHECK(st.contact_pairs == T - 1 - 11, "hop: %d contact pairs, want %d", st.contact_pairs,
          T - 1 - 11);
    worst = 0;
    for (int t = 20; t <= 30; t++) worst = fmax(worst, fabs(off[2 * t] - off[2 * 19]));
    CHECK(worst < 1e-12, "hop: no correction in the air (%g)", worst);
    CHECK(fabs(off[2 * 31] - off[2 * 30] + dx * UNIT) < 1e-12, "hop: locked again on landing");
    gpdm_motion_free(&m);

    /* 3. with the low-pass: the steps away from the start are still exact */
    rigid(&s, &src, dx, -1, -1, 0, &m);
    gpdm_footlock_opts_init(&o);
    CHECK(gpdm_footlock_offsets(&s, &m, UNIT, &o, off, &st, &err) == 0, "smooth: %s", err.msg);
    const int R = (int)ceil(3 * o.smooth);
    worst = 0;
    for (int t = R + 2; t < T - R; t++) worst = fmax(worst, fabs(off[2 * t] - off[2 * (t - 1)] + dx * UNIT));
    CHECK(worst < 1e-12 && off[0] == 0 && off[1] == 0, "smooth: interior steps exact (%g), frame 0 at 0",
          worst);

    /* 4. no feet: zero offsets; bad arguments */
    gpdm_skel nofeet = s;
    nofeet.joints = malloc(sizeof *nofeet.joints * (size_t)s.njoints);
    memcpy(nofeet.joints, s.joints, sizeof *nofeet.joints * (size_t)s.njoints);
    for (int k = 0; k < nf; k++) snprintf(nofeet.joints[feet[k]].name, GPDM_NAME_MAX, "x%d", k);
    CHECK(gpdm_footlock_offsets(&nofeet, &m, UNIT, &o, off, &st, &err) == 0, "no feet: %s", err.msg);
    worst = 0;
    for (int t = 0; t < 2 * T; t++) worst = fmax(worst, fabs(off[t]));
    CHECK(worst == 0 && st.contact_pairs == 0, "no feet: zero offsets");
    free(nofeet.joints);
    CHECK(gpdm_footlock_offsets(&s, &m, 0, &o, off, &st, &err) == GPDM_ERR_INVALID, "unit 0 refused");
    o.contact_m = 0;
    CHECK(gpdm_footlock_offsets(&s, &m, UNIT, &o, off, &st, &err) == GPDM_ERR_INVALID,
          "band 0 refused: %s", err.msg);
    gpdm_motion_free(&m);
    gpdm_motion_free(&src);
    gpdm_skel_free(&s);
    return test_summary();
}
