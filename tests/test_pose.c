/* test_pose: pose vector encode/decode (spec section 1): DOF sets, unwrapping, constant
 * channels, subsampling, several sequences, heading, codec text, and the round trip on every
 * CMU clip. Synthetic skeletons first, then the real data (skipped parts when absent). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "core/gpdm_io.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_skel.h"
#include "mocap/pose.h"
#include "test_util.h"

/* ---- synthetic skeletons --------------------------------------------------------------- */

static void add(gpdm_skel *s, const char *name, int parent, const double off[3], int nchan,
                const gpdm_chan *ch, const double C[9])
{
    gpdm_joint j;
    memset(&j, 0, sizeof j);
    snprintf(j.name, sizeof j.name, "%s", name);
    j.parent = parent;
    j.is_end = nchan == 0 && parent >= 0;
    memcpy(j.offset, off, sizeof j.offset);
    if (C)
        memcpy(j.C, C, sizeof j.C);
    else
        gpdm_mat3_identity(j.C);
    j.nchan = nchan;
    for (int k = 0; k < nchan; k++) j.chan[k] = ch[k];
    int r = gpdm_skel_add_joint(s, &j);
    if (r < 0) {
        fprintf(stderr, "out of memory\n");
        exit(1);
    }
}

/* root (3 translations + 3 rotations in rot_order), then a small tree:
 * lfemur (rx ry rz), ltibia (rx), lhand (rx rz), lhand_end, and for BVH a joint "slide" with
 * translation channels (role trans). Root C and some joint C non-trivial for ASF. */
static void make_skel(gpdm_skel *s, gpdm_skel_kind kind, const char rot_order[4],
                      const double root_off[3])
{
    memset(s, 0, sizeof *s);
    s->kind = kind;
    snprintf(s->name, sizeof s->name, "synthetic");
    snprintf(s->source, sizeof s->source, "synthetic.%s", kind == GPDM_SKEL_ASF ? "asf" : "bvh");
    s->length_unit = 1;
    s->angles_in_degrees = 1;
    gpdm_chan rc[6] = {GPDM_CH_TX, GPDM_CH_TY, GPDM_CH_TZ};
    for (int k = 0; k < 3; k++) rc[3 + k] = (gpdm_chan)(GPDM_CH_RX + (rot_order[k] - 'X'));
    double C[9], C2[9];
    const double ang[3] = {10, -25, 40}, ang2[3] = {-5, 15, 30};
    gpdm_euler_to_mat("XYZ", ang, 1, C);
    gpdm_euler_to_mat("ZXY", ang2, 1, C2);
    int asf = kind == GPDM_SKEL_ASF;
    add(s, "root", -1, root_off, 6, rc, asf ? C : NULL);
    const double o1[3] = {1, -0.5, 0.2}, o2[3] = {0, -4, 0.3}, o3[3] = {0.1, -4, 0}, o4[3] = {0, -1, 1};
    const gpdm_chan c3[3] = {GPDM_CH_RX, GPDM_CH_RY, GPDM_CH_RZ};
    const gpdm_chan c1[1] = {GPDM_CH_RX};
    const gpdm_chan c2[2] = {GPDM_CH_RX, GPDM_CH_RZ};
    add(s, "lfemur", 0, o1, 3, c3, asf ? C2 : NULL);
    add(s, "ltibia", 1, o2, 1, c1, NULL);
    add(s, "lhand", 2, o3, 2, c2, asf ? C : NULL);
    add(s, "lhand_end", 3, o4, 0, NULL, NULL);
    if (!asf) {
        const gpdm_chan ct[3] = {GPDM_CH_TX, GPDM_CH_TZ, GPDM_CH_RY};
        const double o5[3] = {0, 2, 0}, o6[3] = {0, 1, 0};
        add(s, "slide", 0, o5, 3, ct, NULL);
        add(s, "slide_end", 5, o6, 0, NULL, NULL);
    }
}

/* Smooth synthetic motion: channel c = base + amp*sin(w f + phase) + drift*f. */
static void make_motion(const gpdm_skel *s, gpdm_motion *m, int nframes, uint64_t seed)
{
    gpdm_motion_alloc(m, nframes, s->nchan, 1.0 / 120, NULL);
    uint64_t st = seed;
    for (int c = 0; c < s->nchan; c++) {
        double base = 60 * test_urand(&st), amp = 30 * test_urand(&st);
        double w = 0.05 + 0.05 * test_urand(&st), ph = 3 * test_urand(&st);
        double drift = c < 3 ? 0.3 * test_urand(&st) : 0.0;
        if (c == 4) drift = 0.8; /* root yaw keeps turning through 90 and beyond */
        for (int f = 0; f < nframes; f++)
            m->data[(size_t)f * s->nchan + c] = base + amp * sin(w * f + ph) + drift * f;
    }
}

static double *fk_all(const gpdm_skel *s, const gpdm_motion *m)
{
    double *P = malloc((size_t)m->nframes * s->njoints * 3 * sizeof *P);
    for (int f = 0; f < m->nframes; f++)
        gpdm_skel_fk(s, m->data + (size_t)f * s->nchan, P + (size_t)f * s->njoints * 3, NULL);
    return P;
}

static double wrap_diff(double a, double b) { return remainder(a - b, 360.0); }

/* ---- DOF sets -------------------------------------------------------------------------- */

static void test_dofset_synthetic(void)
{
    gpdm_skel s;
    make_skel(&s, GPDM_SKEL_ASF, "XYZ", (double[3]){0, 0, 0});
    gpdm_pose_dofset d;
    gpdm_pose_dofset_init(&d);
    gpdm_err err;
    gpdm_err_clear(&err);
    CHECK(gpdm_pose_dofset_default(&s, &d, &err) == 0, "default");
    CHECK(d.count == s.nchan - 2, "default drops lhand's 2 channels: %d of %d", d.count, s.nchan);
    int lh = gpdm_skel_find(&s, "lhand");
    CHECK(!d.in[s.joints[lh].chan_first] && !d.in[s.joints[lh].chan_first + 1], "lhand out");
    CHECK(gpdm_pose_dofset_all(&s, &d, &err) == 0 && d.count == s.nchan, "all");
    CHECK(gpdm_pose_dofset_parse(&s, "all", &d, &err) == 0 && d.count == s.nchan, "parse all");
    CHECK(gpdm_pose_dofset_parse(&s, " default ", &d, &err) == 0 && d.count == s.nchan - 2,
          "parse default");
    CHECK(gpdm_pose_dofset_parse(&s, "-lfemur.ry, -ltibia", &d, &err) == 0 &&
              d.count == s.nchan - 4,
          "exclusions from default: %d", d.count);
    int fe = gpdm_skel_find(&s, "lfemur");
    CHECK(d.in[s.joints[fe].chan_first] && !d.in[s.joints[fe].chan_first + 1], "lfemur.ry out");
    CHECK(gpdm_pose_dofset_parse(&s, "+lhand.rz", &d, &err) == 0 && d.count == s.nchan - 1,
          "addition to default");
    CHECK(gpdm_pose_dofset_parse(&s, "all,-root.tx,-lhand.RX", &d, &err) == 0 &&
              d.count == s.nchan - 2 && !d.in[0],
          "all with exclusions");
    CHECK(gpdm_pose_dofset_parse(&s, "root.Yrotation,lfemur", &d, &err) == 0 && d.count == 4 &&
              d.in[4] && d.in[s.joints[fe].chan_first + 2],
          "explicit list");
    const char *bad[][2] = {{"lfemr", "'lfemr'"},      {"-lhnd.rx", "'lhnd'"},
                            {"lfemur.rq", "'rq'"},     {"ltibia.rz", "no channel 'rz'"},
                            {"lfemur,,ltibia", "empty"}, {"-lhand,all", "first item"},
                            {"", "empty"}};
    for (size_t i = 0; i < sizeof bad / sizeof *bad; i++) {
        gpdm_err_clear(&err);
        int rc = gpdm_pose_dofset_parse(&s, bad[i][0], &d, &err);
        CHECK(rc == GPDM_ERR_INVALID && strstr(err.msg, bad[i][1]) && d.in == NULL,
              "bad dof set '%s' -> %d '%s'", bad[i][0], rc, err.msg);
    }
    char nm[GPDM_POSE_NAME_MAX];
    gpdm_pose_chan_name(&s, 4, nm, sizeof nm);
    CHECK(strcmp(nm, "root.ry") == 0, "channel name %s", nm);
    gpdm_pose_dofset_free(&d);
    gpdm_pose_dofset_free(&d);
    gpdm_skel_free(&s);
}

/* ---- synthetic encode / decode --------------------------------------------------------- */

static void test_encode_layout(void)
{
    gpdm_skel s;
    make_skel(&s, GPDM_SKEL_BVH, "ZYX", (double[3]){1, 2, 3});
    gpdm_motion m;
    make_motion(&s, &m, 37, 11);
    /* lfemur.rz constant (tiny noise), to be dropped */
    int fe = gpdm_skel_find(&s, "lfemur"), cz = s.joints[fe].chan_first + 2;
    for (int f = 0; f < m.nframes; f++) m.data[(size_t)f * s.nchan + cz] = 12.5 + 1e-14 * (f % 3);
    gpdm_pose_codec c;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_data_init(&d);
    gpdm_err err;
    gpdm_err_clear(&err);
    const gpdm_motion *ms[1] = {&m};
    gpdm_pose_dofset all;
    gpdm_pose_dofset_init(&all);
    gpdm_pose_config cfg;
    gpdm_pose_config_init(&cfg);
    cfg.dofset = &all;
    int rc = gpdm_pose_dofset_parse(&s, "all", &all, &err);
    rc |= gpdm_pose_encode(&s, ms, 1, &cfg, &c, &d, &err);
    CHECK(rc == 0, "encode: %s", err.msg);
    if (rc) return;
    /* every channel, one dropped */
    CHECK(d.N == 37 && d.D == s.nchan - 1 && c.D == d.D, "N %d D %d (nchan %d)", d.N, d.D, s.nchan);
    CHECK(d.nseq == 1 && d.starts[0] == 0 && d.starts[1] == 37, "starts");
    CHECK(c.chan_state[cz] == GPDM_POSE_DROPPED && c.chan_col[cz] == -1, "constant dropped");
    CHECK_CLOSE(c.chan_const[cz], 12.5, 0, 1e-13, "dropped constant = mean");
    /* column order: root rotations (root channel order), root velocities, rest */
    CHECK(c.col_chan[0] == 3 && c.col_chan[1] == 4 && c.col_chan[2] == 5, "rot first");
    CHECK(c.col_chan[3] == 0 && c.col_chan[4] == 1 && c.col_chan[5] == 2, "vel next");
    CHECK(c.col_role[0] == GPDM_POSE_ROOT_ROT && c.col_role[3] == GPDM_POSE_ROOT_VEL &&
              c.col_role[6] == GPDM_POSE_ANGLE,
          "roles");
    int sl = gpdm_skel_find(&s, "slide");
    CHECK(c.chan_role[s.joints[sl].chan_first] == GPDM_POSE_TRANS, "non-root translation role");
    for (int j = 1; j < d.D; j++)
        if (c.col_role[j] >= GPDM_POSE_ANGLE && c.col_role[j - 1] >= GPDM_POSE_ANGLE)
            CHECK(c.col_chan[j] > c.col_chan[j - 1], "skeleton order of joint columns");
    /* velocity = difference of kept frames; first = second; column means zero */
    for (int a = 0; a < 3; a++) {
        const double *Yv = d.Y + (size_t)(3 + a) * d.N;
        double mu = c.col_mean[3 + a];
        CHECK_CLOSE(Yv[0] + mu, m.data[s.nchan + a] - m.data[a], 0, 1e-12, "v0 = v1");
        CHECK_CLOSE(Yv[10] + mu, m.data[10 * s.nchan + a] - m.data[9 * s.nchan + a], 0, 1e-12,
                    "v10");
    }
    for (int j = 0; j < d.D; j++) {
        double sum = 0;
        for (int i = 0; i < d.N; i++) sum += d.Y[i + (size_t)j * d.N];
        CHECK(fabs(sum / d.N) < 1e-12, "column %d mean %g", j, sum / d.N);
    }
    /* layout: column-major, ld = N */
    int j7 = 7, c7 = c.col_chan[j7];
    CHECK_CLOSE(d.Y[5 + (size_t)j7 * d.N] + c.col_mean[j7], m.data[5 * s.nchan + c7], 0, 1e-12,
                "Y[5 + 7 N] is frame 5 of column 7");
    CHECK_CLOSE(c.root_start[0], 1 + m.data[0], 0, 0, "root_start includes the offset");

    /* decode: exact round trip, start at the input's first frame */
    gpdm_pose_decode_opts o;
    gpdm_pose_decode_opts_from_frame(&s, m.data, &o);
    gpdm_motion out = {0};
    rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &out, &err);
    CHECK(rc == 0, "decode: %s", err.msg);
    if (!rc) {
        CHECK(out.nframes == 37 && out.nchan == s.nchan, "decoded shape");
        CHECK_CLOSE(out.frame_time, 1.0 / 120, 0, 0, "frame time");
        double emax = 0;
        for (size_t i = 0; i < (size_t)37 * s.nchan; i++)
            emax = fmax(emax, fabs(out.data[i] - m.data[i]));
        CHECK(emax <= 1e-9, "synthetic round trip max err %g", emax);
    }
    /* height from the data (start_y ignored unless height_given) */
    gpdm_pose_decode_opts_init(&c, &o);
    o.start_y = 999;
    rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &out, &err);
    CHECK(rc == 0 && fabs(out.data[1] - m.data[1]) < 1e-12 && fabs(out.data[0] - m.data[0]) < 1e-12,
          "decode with codec start");
    /* given start and height move the whole path */
    o.start_x = 100;
    o.start_z = -50;
    o.height_given = 1;
    o.start_y = 7;
    rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &out, &err);
    CHECK(rc == 0, "decode moved");
    if (!rc)
        for (int f = 0; f < 37; f += 9) {
            const double *a = out.data + (size_t)f * s.nchan, *b = m.data + (size_t)f * s.nchan;
            CHECK_CLOSE(a[0] - b[0], 100 - (1 + m.data[0]), 0, 1e-9, "moved x");
            CHECK_CLOSE(a[1] - b[1], 7 - (2 + m.data[1]), 0, 1e-9, "moved y");
            CHECK_CLOSE(a[2] - b[2], -50 - (3 + m.data[2]), 0, 1e-9, "moved z");
        }
    /* a sub-block of Y (ld > T) */
    rc = gpdm_pose_decode(&c, &s, d.Y + 10, 5, d.N, NULL, &out, &err);
    CHECK(rc == 0 && out.nframes == 5, "sub-block decode");
    if (!rc) CHECK_CLOSE(out.data[3], m.data[10 * s.nchan + 3], 0, 1e-12, "sub-block angle");

    /* a root translation outside the set: velocity 0, the root stays at its start height */
    {
        gpdm_pose_dofset ny;
        gpdm_pose_dofset_init(&ny);
        gpdm_pose_codec cy;
        gpdm_pose_data dy;
        gpdm_pose_codec_init(&cy);
        gpdm_pose_data_init(&dy);
        gpdm_motion oy = {0};
        rc = gpdm_pose_dofset_parse(&s, "all,-root.ty", &ny, &err);
        cfg.dofset = &ny;
        rc |= gpdm_pose_encode(&s, ms, 1, &cfg, &cy, &dy, &err);
        cfg.dofset = &all;
        gpdm_pose_decode_opts_from_frame(&s, m.data, &o);
        rc |= gpdm_pose_decode(&cy, &s, dy.Y, dy.N, dy.N, &o, &oy, &err);
        CHECK(rc == 0 && cy.D == d.D - 1 && cy.chan_state[1] == GPDM_POSE_OUTSIDE &&
                  cy.chan_const[1] == 0.0,
              "root.ty outside: %s", err.msg);
        double ey = 0, ex = 0;
        for (int f = 0; !rc && f < oy.nframes; f++) {
            ey = fmax(ey, fabs(oy.data[(size_t)f * s.nchan + 1] - m.data[1]));
            ex = fmax(ex, fabs(oy.data[(size_t)f * s.nchan + 0] - m.data[(size_t)f * s.nchan]));
        }
        CHECK(ey <= 1e-12 && ex <= 1e-9, "root y held at start (%g), x path kept (%g)", ey, ex);
        gpdm_motion_free(&oy);
        gpdm_pose_data_free(&dy);
        gpdm_pose_codec_free(&cy);
        gpdm_pose_dofset_free(&ny);
    }
    /* apply with the codec gives the same Y */
    gpdm_pose_data d2;
    gpdm_pose_data_init(&d2);
    rc = gpdm_pose_codec_apply(&c, &s, ms, 1, &d2, &err);
    gpdm_pose_dofset_free(&all);
    CHECK(rc == 0 && d2.N == d.N && d2.D == d.D &&
              memcmp(d2.Y, d.Y, (size_t)d.N * d.D * sizeof *d.Y) == 0,
          "apply reproduces Y");

    /* errors */
    gpdm_err_clear(&err);
    CHECK(gpdm_pose_decode(&c, &s, d.Y, 5, 4, NULL, &out, &err) == GPDM_ERR_INVALID, "ld < T");
    gpdm_skel s2;
    make_skel(&s2, GPDM_SKEL_ASF, "XYZ", (double[3]){0, 0, 0});
    gpdm_err_clear(&err);
    CHECK(gpdm_pose_decode(&c, &s2, d.Y, 5, d.N, NULL, &out, &err) == GPDM_ERR_MISMATCH &&
              out.data == NULL,
          "codec vs other skeleton: %s", err.msg);
    gpdm_motion bad = {0};
    gpdm_motion_alloc(&bad, 4, s.nchan - 1, 1.0 / 120, NULL);
    const gpdm_motion *bs[1] = {&bad};
    gpdm_err_clear(&err);
    CHECK(gpdm_pose_encode(&s, bs, 1, NULL, &c, &d2, &err) == GPDM_ERR_MISMATCH && c.D == 0,
          "motion with wrong channel count: %s", err.msg);
    gpdm_pose_config_init(&cfg);
    cfg.step = 0;
    gpdm_err_clear(&err);
    CHECK(gpdm_pose_encode(&s, ms, 1, &cfg, &c, &d2, &err) == GPDM_ERR_INVALID, "step 0");
    m.data[3 * s.nchan + 7] = NAN;
    gpdm_err_clear(&err);
    CHECK(gpdm_pose_encode(&s, ms, 1, NULL, &c, &d2, &err) == GPDM_ERR_NUMERIC, "NaN input: %s",
          err.msg);
    gpdm_motion_free(&bad);
    gpdm_motion_free(&out);
    gpdm_pose_data_free(&d2);
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_pose_codec_free(&c);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
    gpdm_skel_free(&s2);
}

/* Unwrap: a root yaw and a joint angle that cross +-180. */
static void test_unwrap(void)
{
    gpdm_skel s;
    make_skel(&s, GPDM_SKEL_ASF, "XYZ", (double[3]){0, 0, 0});
    gpdm_motion m;
    make_motion(&s, &m, 50, 5);
    int fe = gpdm_skel_find(&s, "lfemur"), cx = s.joints[fe].chan_first;
    for (int f = 0; f < 50; f++) {
        double u = 150 + 3.0 * f; /* 150 .. 297: crosses 180 at f = 10 */
        m.data[(size_t)f * s.nchan + cx] = u > 180 ? u - 360 : u;
        double r = -160 - 2.0 * f; /* crosses -180 at f = 10 */
        m.data[(size_t)f * s.nchan + 4] = r < -180 ? r + 360 : r;
    }
    gpdm_pose_codec c;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_data_init(&d);
    gpdm_err err;
    gpdm_err_clear(&err);
    const gpdm_motion *ms[1] = {&m};
    int rc = gpdm_pose_encode(&s, ms, 1, NULL, &c, &d, &err);
    CHECK(rc == 0, "encode: %s", err.msg);
    if (rc) return;
    CHECK(d.unwrapped == 2, "2 channels unwrapped, got %d", d.unwrapped);
    int j = c.chan_col[cx], jr = c.chan_col[4];
    for (int f = 0; f < 50; f++) {
        CHECK_CLOSE(d.Y[f + (size_t)j * d.N] + c.col_mean[j], 150 + 3.0 * f, 0, 1e-12, "unwrapped");
        CHECK_CLOSE(d.Y[f + (size_t)jr * d.N] + c.col_mean[jr], -160 - 2.0 * f, 0, 1e-12,
                    "unwrapped root");
    }
    CHECK_CLOSE(c.col_mean[j], 150 + 3.0 * 24.5, 0, 1e-12, "mean of unwrapped values");
    CHECK(c.chan_lo[cx] < -170 && c.chan_hi[cx] == 180, "raw range %g %g", c.chan_lo[cx],
          c.chan_hi[cx]);
    /* decode: continuous, equal modulo 360; rewrap: exact */
    gpdm_pose_decode_opts o;
    gpdm_pose_decode_opts_from_frame(&s, m.data, &o);
    gpdm_motion out = {0}, outw = {0};
    rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &out, &err);
    o.rewrap = 1;
    rc |= gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &outw, &err);
    CHECK(rc == 0, "decode: %s", err.msg);
    if (!rc) {
        int jumps = 0, mod_bad = 0, exact_bad = 0, shifted = 0;
        for (int f = 0; f < 50; f++)
            for (int ch = 0; ch < s.nchan; ch++) {
                double a = out.data[(size_t)f * s.nchan + ch], b = m.data[(size_t)f * s.nchan + ch];
                double w = outw.data[(size_t)f * s.nchan + ch];
                if (f > 0 && fabs(a - out.data[(size_t)(f - 1) * s.nchan + ch]) >= 180) jumps++;
                if (c.chan_state[ch] == GPDM_POSE_OUTSIDE) continue;
                if (fabs(wrap_diff(a, b)) > 1e-9) mod_bad++;
                if (fabs(a - b) > 1e-9) shifted++;
                if (fabs(w - b) > 1e-9) exact_bad++;
            }
        CHECK(jumps == 0, "decoded angles continuous (%d jumps)", jumps);
        CHECK(mod_bad == 0, "equal modulo 360 (%d bad)", mod_bad);
        CHECK(shifted == 2 * 39, "unwrapped values differ by 360 (%d)", shifted);
        CHECK(exact_bad == 0, "rewrap gives the input exactly (%d bad)", exact_bad);
    }
    /* rewrap of values the model may produce outside the training range: nearest turn */
    {
        int cy = cx + 1, jy = c.chan_col[cy];
        double lo = c.chan_lo[cy], hi = c.chan_hi[cy];
        CHECK(hi - lo < 150, "lfemur.ry range %g narrow", hi - lo);
        const double vin[4] = {hi + 100, hi + 370, lo - 370, lo - 200};
        const double vexp[4] = {hi + 100, hi + 10, lo - 10, lo + 160};
        double *Y2 = malloc((size_t)d.N * d.D * sizeof *Y2);
        memcpy(Y2, d.Y, (size_t)d.N * d.D * sizeof *Y2);
        for (int i = 0; i < 4; i++) Y2[i + (size_t)jy * d.N] = vin[i] - c.col_mean[jy];
        rc = gpdm_pose_decode(&c, &s, Y2, 4, d.N, &o, &outw, &err);
        for (int i = 0; !rc && i < 4; i++)
            CHECK_CLOSE(outw.data[(size_t)i * s.nchan + cy], vexp[i], 0, 1e-9, "rewrap nearest");
        free(Y2);
    }
    /* unwrap off: the raw jump stays */
    gpdm_pose_config cfg;
    gpdm_pose_config_init(&cfg);
    cfg.unwrap = 0;
    rc = gpdm_pose_encode(&s, ms, 1, &cfg, &c, &d, &err);
    CHECK(rc == 0 && d.unwrapped == 0 && c.unwrap == 0, "unwrap off");
    if (!rc) {
        j = c.chan_col[cx];
        CHECK(fabs(d.Y[11 + (size_t)j * d.N] - d.Y[10 + (size_t)j * d.N]) > 300, "raw jump kept");
    }
    /* subsampling k = 3 of 50 frames keeps 17; velocities across kept frames */
    cfg.unwrap = 1;
    cfg.step = 3;
    rc = gpdm_pose_encode(&s, ms, 1, &cfg, &c, &d, &err);
    CHECK(rc == 0 && d.N == 17 && c.step == 3, "k = 3 keeps 17 of 50: %d", d.N);
    if (!rc) {
        CHECK_CLOSE(d.Y[4 + (size_t)3 * d.N] + c.col_mean[3],
                    m.data[12 * s.nchan + 0] - m.data[9 * s.nchan + 0], 0, 1e-12, "k=3 velocity");
        rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &outw, &err);
        CHECK(rc == 0 && fabs(outw.frame_time - 3.0 / 120) < 1e-15, "k=3 frame time");
        double emax = 0;
        for (int f = 0; !rc && f < 17; f++)
            for (int ch = 0; ch < s.nchan; ch++)
                if (c.chan_state[ch] != GPDM_POSE_OUTSIDE)
                    emax = fmax(emax, fabs(outw.data[(size_t)f * s.nchan + ch] -
                                           m.data[(size_t)3 * f * s.nchan + ch]));
        CHECK(emax <= 1e-9, "k=3 round trip on kept frames (rewrap) %g", emax);
    }
    gpdm_motion_free(&out);
    gpdm_motion_free(&outw);
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

/* Several sequences: starts, velocity not crossing, mean over all. */
static void test_multi_synthetic(void)
{
    gpdm_skel s;
    make_skel(&s, GPDM_SKEL_ASF, "XYZ", (double[3]){0, 0, 0});
    gpdm_motion a, b, one;
    make_motion(&s, &a, 20, 1);
    make_motion(&s, &b, 13, 2);
    make_motion(&s, &one, 1, 3);
    gpdm_pose_codec c;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_data_init(&d);
    gpdm_err err;
    gpdm_err_clear(&err);
    const gpdm_motion *ms[3] = {&a, &b, &one};
    int rc = gpdm_pose_encode(&s, ms, 3, NULL, &c, &d, &err);
    CHECK(rc == 0, "encode 3: %s", err.msg);
    if (rc) return;
    CHECK(d.N == 34 && d.nseq == 3 && d.starts[1] == 20 && d.starts[2] == 33 && d.starts[3] == 34,
          "starts");
    double vx = d.Y[20 + (size_t)3 * d.N] + c.col_mean[3];
    CHECK_CLOSE(vx, b.data[s.nchan] - b.data[0], 0, 1e-12, "first velocity of seq 2 from seq 2");
    CHECK_CLOSE(d.Y[33 + (size_t)3 * d.N] + c.col_mean[3], 0, 0, 1e-12, "one-frame sequence v=0");
    double sum = 0;
    for (int f = 0; f < 20; f++) sum += a.data[(size_t)f * s.nchan + 7];
    for (int f = 0; f < 13; f++) sum += b.data[(size_t)f * s.nchan + 7];
    sum += one.data[7];
    CHECK_CLOSE(c.col_mean[c.chan_col[7]], sum / 34, 1e-14, 1e-12, "mean over all sequences");
    gpdm_pose_decode_opts o;
    gpdm_pose_decode_opts_from_frame(&s, b.data, &o);
    gpdm_motion out = {0};
    rc = gpdm_pose_decode(&c, &s, d.Y + 20, 13, d.N, &o, &out, &err);
    double emax = 0;
    for (size_t i = 0; !rc && i < (size_t)13 * s.nchan; i++)
        if (c.chan_state[i % s.nchan] != GPDM_POSE_OUTSIDE)
            emax = fmax(emax, fabs(out.data[i] - b.data[i]));
    CHECK(rc == 0 && emax <= 1e-9, "second sequence round trip %g", emax);
    /* frame time mismatch */
    b.frame_time = 1.0 / 60;
    gpdm_err_clear(&err);
    CHECK(gpdm_pose_encode(&s, ms, 3, NULL, &c, &d, &err) == GPDM_ERR_MISMATCH, "frame times: %s",
          err.msg);
    gpdm_motion_free(&out);
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_motion_free(&a);
    gpdm_motion_free(&b);
    gpdm_motion_free(&one);
    gpdm_skel_free(&s);
}

/* Heading: FK of the turned decode = FK of the plain decode rotated about y through the
 * start; all 6 root orders, both composition rules. */
static void heading_check(const gpdm_skel *s, const gpdm_motion *m, const gpdm_pose_codec *c,
                          const gpdm_pose_data *d, double heading, const char *what)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_pose_decode_opts o;
    gpdm_pose_decode_opts_from_frame(s, m->data, &o);
    gpdm_motion m0 = {0}, m1 = {0};
    int rc = gpdm_pose_decode(c, s, d->Y, d->N, d->N, &o, &m0, &err);
    o.heading_deg = heading;
    rc |= gpdm_pose_decode(c, s, d->Y, d->N, d->N, &o, &m1, &err);
    if (!CHECK(rc == 0, "%s: decode: %s", what, err.msg)) return;
    double *P0 = fk_all(s, &m0), *P1 = fk_all(s, &m1);
    double R[9], p0[3] = {o.start_x, o.start_y, o.start_z};
    gpdm_rot_axis(1, heading, R);
    double emax = 0, jump = 0;
    for (int f = 0; f < m0.nframes; f++) {
        for (int jn = 0; jn < s->njoints; jn++) {
            const double *q = P0 + ((size_t)f * s->njoints + jn) * 3;
            const double *g = P1 + ((size_t)f * s->njoints + jn) * 3;
            double v[3] = {q[0] - p0[0], q[1] - p0[1], q[2] - p0[2]};
            for (int i = 0; i < 3; i++)
                emax = fmax(emax, fabs(g[i] - (p0[i] + R[3 * i] * v[0] + R[3 * i + 1] * v[1] +
                                               R[3 * i + 2] * v[2])));
        }
        /* the middle Euler angle (channel 4 in both rules) is smooth even near gimbal lock,
         * where the outer two may legitimately turn fast together */
        if (f > 0)
            jump = fmax(jump, fabs(m1.data[(size_t)f * s->nchan + 4] -
                                   m1.data[(size_t)(f - 1) * s->nchan + 4]));
    }
    CHECK(emax <= 1e-9, "%s heading %g: FK rotated, max err %g", what, heading, emax);
    CHECK(jump < 10, "%s heading %g: middle root angle continuous (max step %g)", what, heading, jump);
    free(P0);
    free(P1);
    gpdm_motion_free(&m0);
    gpdm_motion_free(&m1);
}

static void test_heading_synthetic(void)
{
    static const char *orders[] = {"XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"};
    for (int kind = 0; kind < 2; kind++)
        for (int i = 0; i < 6; i++) {
            gpdm_skel s;
            make_skel(&s, (gpdm_skel_kind)kind, orders[i], (double[3]){0.5, 1, -2});
            gpdm_motion m;
            make_motion(&s, &m, 300, 100 + i);
            gpdm_pose_codec c;
            gpdm_pose_data d;
            gpdm_pose_codec_init(&c);
            gpdm_pose_data_init(&d);
            gpdm_err err;
            gpdm_err_clear(&err);
            const gpdm_motion *ms[1] = {&m};
            if (CHECK(gpdm_pose_encode(&s, ms, 1, NULL, &c, &d, &err) == 0, "encode %s", err.msg)) {
                char what[64];
                snprintf(what, sizeof what, "%s root %s", kind ? "BVH" : "ASF", orders[i]);
                heading_check(&s, &m, &c, &d, 90, what);
                heading_check(&s, &m, &c, &d, -37.5, what);
                heading_check(&s, &m, &c, &d, 180, what);
            }
            gpdm_pose_data_free(&d);
            gpdm_pose_codec_free(&c);
            gpdm_motion_free(&m);
            gpdm_skel_free(&s);
        }
    /* a root with only one rotation channel cannot take a heading */
    gpdm_skel s;
    memset(&s, 0, sizeof s);
    s.kind = GPDM_SKEL_BVH;
    const gpdm_chan rc[4] = {GPDM_CH_TX, GPDM_CH_TY, GPDM_CH_TZ, GPDM_CH_RY};
    const gpdm_chan c1[1] = {GPDM_CH_RX};
    add(&s, "hip", -1, (double[3]){0, 0, 0}, 4, rc, NULL);
    add(&s, "leg", 0, (double[3]){0, -1, 0}, 1, c1, NULL);
    gpdm_motion m;
    make_motion(&s, &m, 10, 9);
    gpdm_pose_codec c;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_data_init(&d);
    gpdm_err err;
    gpdm_err_clear(&err);
    const gpdm_motion *ms[1] = {&m};
    int r = gpdm_pose_encode(&s, ms, 1, NULL, &c, &d, &err);
    gpdm_pose_decode_opts o;
    gpdm_pose_decode_opts_init(&c, &o);
    o.heading_deg = 45;
    gpdm_motion out = {0};
    CHECK(r == 0 && gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &out, &err) ==
                        GPDM_ERR_UNSUPPORTED,
          "heading on a 1-rotation root: %s", err.msg);
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

/* ---- codec text ------------------------------------------------------------------------ */

static char *codec_text(const gpdm_pose_codec *c, size_t *len)
{
    char *buf = NULL;
    FILE *fp = open_memstream(&buf, len);
    int rc = gpdm_pose_codec_write(fp, c, NULL);
    fclose(fp);
    CHECK(rc == 0, "codec write");
    return buf;
}

static int read_codec_text(const char *dir, const char *name, const char *text,
                           gpdm_pose_codec *out, gpdm_err *err)
{
    char path[512];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    test_write_file(path, text, strlen(text));
    gpdm_text t;
    int rc = gpdm_text_open(&t, path, 0, err);
    if (rc) return rc;
    t.path = path;
    rc = gpdm_pose_codec_read(&t, out, err);
    gpdm_text_close(&t);
    return rc;
}

/* text with line `lineno` (1-based) replaced by `repl` (NULL: removed) */
static char *edit_line(const char *text, int lineno, const char *repl)
{
    size_t n = strlen(text);
    char *o = malloc(n + (repl ? strlen(repl) : 0) + 2);
    size_t w = 0;
    int ln = 1;
    const char *p = text;
    while (*p) {
        const char *e = strchr(p, '\n');
        size_t l = e ? (size_t)(e - p) + 1 : strlen(p);
        if (ln == lineno) {
            if (repl) {
                memcpy(o + w, repl, strlen(repl));
                w += strlen(repl);
                o[w++] = '\n';
            }
        } else {
            memcpy(o + w, p, l);
            w += l;
        }
        p += l;
        ln++;
    }
    o[w] = '\0';
    return o;
}

static void test_codec_text(void)
{
    gpdm_skel s;
    make_skel(&s, GPDM_SKEL_ASF, "XYZ", (double[3]){0, 0, 0});
    gpdm_motion m;
    make_motion(&s, &m, 40, 21);
    gpdm_pose_codec c, c2;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_codec_init(&c2);
    gpdm_pose_data_init(&d);
    gpdm_err err;
    gpdm_err_clear(&err);
    const gpdm_motion *ms[1] = {&m};
    gpdm_pose_config cfg;
    gpdm_pose_config_init(&cfg);
    cfg.step = 2;
    int rc = gpdm_pose_encode(&s, ms, 1, &cfg, &c, &d, &err);
    CHECK(rc == 0, "encode");
    if (rc) return;
    size_t n1, n2;
    char *t1 = codec_text(&c, &n1);
    const char *dir = test_tmpdir();
    rc = read_codec_text(dir, "ok.txt", t1, &c2, &err);
    CHECK(rc == 0, "codec read: %s", err.msg);
    char *t2 = rc ? NULL : codec_text(&c2, &n2);
    CHECK(t2 && n1 == n2 && memcmp(t1, t2, n1) == 0, "write -> read -> write identical");
    CHECK(c2.D == c.D && c2.step == 2 && memcmp(c2.col_mean, c.col_mean, c.D * sizeof(double)) == 0 &&
              memcmp(c2.chan_const, c.chan_const, c.nchan * sizeof(double)) == 0,
          "read values bit-exact");
    /* the read codec decodes like the original */
    gpdm_motion o1 = {0}, o2 = {0};
    rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, NULL, &o1, &err);
    rc |= gpdm_pose_decode(&c2, &s, d.Y, d.N, d.N, NULL, &o2, &err);
    CHECK(rc == 0 && memcmp(o1.data, o2.data, (size_t)d.N * s.nchan * sizeof(double)) == 0,
          "read codec decodes identically");
    /* embedded in a larger file: comments and blank lines, text after pose.end left */
    size_t lt = strlen(t1);
    char *emb = malloc(lt + 64);
    snprintf(emb, lt + 64, "# model\n\n%spose.after 1\n", t1);
    {
        char path[512];
        snprintf(path, sizeof path, "%s/emb.txt", dir);
        test_write_file(path, emb, strlen(emb));
        gpdm_text t;
        rc = gpdm_text_open(&t, path, 0, &err);
        if (!rc) rc = gpdm_pose_codec_read(&t, &c2, &err);
        const char *next = rc ? NULL : gpdm_text_next(&t);
        CHECK(rc == 0 && next && strcmp(next, "pose.after 1") == 0, "embedded read stops at end");
        gpdm_text_close(&t);
    }
    free(emb);

    /* bad texts: each must fail with PATH:LINE naming the line */
    int nl = 0;
    for (const char *p = t1; *p; p++) nl += *p == '\n';
    int chan0 = 10, col0 = 10 + c.nchan + 1, endl = nl; /* line numbers (1-based) */
    char buf[256];
    struct {
        int line;
        const char *repl;
        int expect_line;
        const char *msg;
    } cases[] = {
        {1, "pose_codec 2", 1, "version"},
        {1, "codec 1", 1, "expected"},
        {2, "pose.nchan x", 2, "channel count"},
        {3, "pose.step 0", 3, "step"},
        {4, "pose.frame_time nan", 4, "frame time"},
        {5, "pose.unwrap 2", 5, "0 or 1"},
        {6, "pose.colour 1", 6, "unknown key"},
        {9, "pose.root_start 1 2", 9, "3 numbers"},
        {9, "pose.step 2", 9, "twice"},
        {chan0, "pose.chan 1 root.tx rootvel col 0 0 0", chan0, "channel index"},
        {chan0, "pose.chan 0 root.tx rootvel maybe 0 0 0", chan0, "state"},
        {chan0, "pose.chan 0 root.tx flying col 0 0 0", chan0, "role"},
        {chan0, "pose.chan 0 root.tx rootvel col 0 1 0", chan0, "low > high"},
        {chan0, "pose.chan 0 root.tx rootvel col 0 0 0 extra", chan0, "trailing"},
        {col0 - 2, NULL, col0 - 2, "'pose.chan' lines"},
        {col0 - 1, "pose.ncol 0", col0 - 1, "column count"},
        {col0, "pose.col 0 5 rootvel 0", col0, "role"},
        {col0, "pose.col 1 0 rootrot 0", col0, "column index"},
        {endl - 1, NULL, endl - 1, "'pose.col' lines"},
        {endl, NULL, endl - 1, "ends before"},
        {endl, "pose.end now", endl, "trailing"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof *cases; i++) {
        char *bad = edit_line(t1, cases[i].line, cases[i].repl);
        gpdm_err_clear(&err);
        rc = read_codec_text(dir, "bad.txt", bad, &c2, &err);
        snprintf(buf, sizeof buf, "/bad.txt:%d: ", cases[i].expect_line);
        CHECK(rc == GPDM_ERR_PARSE && strstr(err.msg, buf) && strstr(err.msg, cases[i].msg) &&
                  c2.nchan == 0 && !strchr(err.msg, '\n'),
              "bad codec case %zu (line %d): rc %d msg '%s'", i, cases[i].line, rc, err.msg);
        free(bad);
    }
    /* a column pointing at a channel that is not a column */
    int cdrop = -1;
    for (int ch = 0; ch < c.nchan; ch++)
        if (c.chan_state[ch] != GPDM_POSE_COLUMN) cdrop = ch;
    if (cdrop >= 0) {
        snprintf(buf, sizeof buf, "pose.col 0 %d %s 0", cdrop,
                 c.chan_role[cdrop] == GPDM_POSE_ROOT_ROT ? "rootrot" : "angle");
        char *bad = edit_line(t1, col0, buf);
        gpdm_err_clear(&err);
        rc = read_codec_text(dir, "bad.txt", bad, &c2, &err);
        CHECK(rc == GPDM_ERR_PARSE && strstr(err.msg, "has state"), "col on non-col channel: %s",
              err.msg);
        free(bad);
    }
    free(t1);
    free(t2);
    gpdm_motion_free(&o1);
    gpdm_motion_free(&o2);
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_pose_codec_free(&c2);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

/* ---- real CMU data --------------------------------------------------------------------- */

static int load_clip(const char *asf, const char *amc, gpdm_skel *s, gpdm_motion *m)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    char pa[64], pm[64];
    snprintf(pa, sizeof pa, "cmu/%s", asf);
    snprintf(pm, sizeof pm, "cmu/%s", amc);
    int rc = gpdm_asf_read(test_data(pa), s, &err);
    if (!rc) rc = gpdm_amc_read(test_data(pm), s, m, &err);
    CHECK(rc == 0, "load %s %s: %s", asf, amc, err.msg);
    return rc;
}

/* own unwrap + mean of channel c over kept frames (independent of pose.c) */
static double own_mean(const gpdm_motion *m, int c, int step)
{
    double sum = 0, prev = 0;
    int n = 0;
    for (int f = 0; f < m->nframes; f += step) {
        double v = m->data[(size_t)f * m->nchan + c];
        if (n > 0) {
            while (v - prev > 180) v -= 360;
            while (v - prev < -180) v += 360;
        }
        prev = v;
        sum += v;
        n++;
    }
    return sum / n;
}

/* Compares decoded (plain and rewrapped) with the input's kept frames. Returns the number of
 * channels in which decoded angles differ from the input by a non-zero multiple of 360. */
static int compare_clip(const char *name, const gpdm_skel *s, const gpdm_motion *in, int step,
                        const gpdm_pose_codec *c, const gpdm_motion *dec, const gpdm_motion *decw)
{
    int nch = s->nchan, unwrapped_ch = 0;
    double e_exact = 0, e_mod = 0, e_rewrap = 0, e_path = 0, e_drop = 0, e_out = 0;
    int bad_const = 0;
    for (int ch = 0; ch < nch; ch++) {
        gpdm_pose_role r = c->chan_role[ch];
        double out_mean = c->chan_state[ch] == GPDM_POSE_OUTSIDE ? own_mean(in, ch, step) : 0;
        int shifted = 0;
        for (int f = 0; f < dec->nframes; f++) {
            double a = dec->data[(size_t)f * nch + ch], w = decw->data[(size_t)f * nch + ch];
            double b = in->data[(size_t)f * step * nch + ch];
            if (c->chan_state[ch] == GPDM_POSE_OUTSIDE) {
                if (a != c->chan_const[ch] || w != c->chan_const[ch]) bad_const++;
                e_out = fmax(e_out, fabs(c->chan_const[ch] - out_mean));
            } else if (c->chan_state[ch] == GPDM_POSE_DROPPED) {
                if (a != c->chan_const[ch]) bad_const++;
                e_drop = fmax(e_drop, fabs(a - b));
            } else if (r == GPDM_POSE_ROOT_VEL) {
                e_path = fmax(e_path, fabs(a - b));
            } else {
                double dm = fabs(wrap_diff(a, b));
                e_mod = fmax(e_mod, dm);
                if (fabs(a - b) > 1e-9 && dm <= 1e-9)
                    shifted = 1;
                else
                    e_exact = fmax(e_exact, fabs(a - b));
                e_rewrap = fmax(e_rewrap, fabs(w - b));
            }
        }
        unwrapped_ch += shifted;
    }
    printf("  %-8s k=%d D=%d frames=%d unwrapped channels=%d | max err: angles %.2g "
           "(mod 360 %.2g, rewrap %.2g), root path %.2g, dropped-vs-input %.2g, "
           "outside const-vs-mean %.2g\n",
           name, step, c->D, dec->nframes, unwrapped_ch, e_exact, e_mod, e_rewrap, e_path, e_drop,
           e_out);
    CHECK(e_exact <= 1e-9, "%s k=%d: angles exact where not unwrapped (%g)", name, step, e_exact);
    CHECK(e_mod <= 1e-9, "%s k=%d: angles modulo 360 (%g)", name, step, e_mod);
    CHECK(e_path <= 1e-9, "%s k=%d: root path (%g units)", name, step, e_path);
    CHECK(e_drop <= c->const_tol, "%s k=%d: dropped channels within tol of input (%g)", name, step,
          e_drop);
    CHECK(e_out <= 1e-9, "%s k=%d: outside channels = training mean (%g)", name, step, e_out);
    CHECK(bad_const == 0, "%s k=%d: %d values differ from their stored constant", name, step,
          bad_const);
    return unwrapped_ch;
}

static int has_wide_range(const gpdm_pose_codec *c)
{
    for (int ch = 0; ch < c->nchan; ch++)
        if (c->chan_state[ch] == GPDM_POSE_COLUMN && c->chan_role[ch] != GPDM_POSE_ROOT_VEL &&
            c->chan_hi[ch] - c->chan_lo[ch] >= 360)
            return 1;
    return 0;
}

static void clip_round_trip(const char *asf, const char *amc, int step)
{
    gpdm_skel s = {0};
    gpdm_motion m = {0};
    if (load_clip(asf, amc, &s, &m)) return;
    gpdm_pose_codec c;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_data_init(&d);
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_pose_config cfg;
    gpdm_pose_config_init(&cfg);
    cfg.step = step;
    const gpdm_motion *ms[1] = {&m};
    int rc = gpdm_pose_encode(&s, ms, 1, &cfg, &c, &d, &err);
    CHECK(rc == 0, "%s encode: %s", amc, err.msg);
    if (!rc) {
        CHECK(d.N == (m.nframes + step - 1) / step, "%s k=%d keeps ceil(N/k) = %d frames (%d)", amc,
              step, (m.nframes + step - 1) / step, d.N);
        gpdm_pose_dofset ds;
        gpdm_pose_dofset_init(&ds);
        gpdm_pose_dofset_default(&s, &ds, NULL);
        CHECK(s.nchan == 62 && ds.count == 50, "%s: 62 channels, default set 50 (%d %d)", amc,
              s.nchan, ds.count);
        gpdm_pose_dofset_free(&ds);
        gpdm_pose_decode_opts o;
        gpdm_pose_decode_opts_from_frame(&s, m.data, &o);
        gpdm_motion dec = {0}, decw = {0};
        rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &dec, &err);
        o.rewrap = 1;
        rc |= gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &decw, &err);
        CHECK(rc == 0, "%s decode: %s", amc, err.msg);
        if (!rc) {
            char nm[64];
            snprintf(nm, sizeof nm, "%.*s", (int)(strlen(amc) - 4), amc);
            int un = compare_clip(nm, &s, &m, step, &c, &dec, &decw);
            CHECK(d.unwrapped >= un, "%s: encoder reports %d unwrapped, compare found %d", amc,
                  d.unwrapped, un);
            CHECK_CLOSE(dec.frame_time, m.frame_time * step, 1e-15, 0, "decoded frame time");
            /* rewrap exact wherever the raw range is < 360 (all in-set channels here) */
            if (!has_wide_range(&c) || un == 0) {
                double e = 0;
                for (int f = 0; f < d.N; f++)
                    for (int ch = 0; ch < s.nchan; ch++)
                        if (c.chan_state[ch] == GPDM_POSE_COLUMN)
                            e = fmax(e, fabs(decw.data[(size_t)f * s.nchan + ch] -
                                             m.data[(size_t)f * step * s.nchan + ch]));
                CHECK(e <= 1e-9, "%s k=%d: rewrapped decode exact (%g)", amc, step, e);
            }
        }
        gpdm_motion_free(&dec);
        gpdm_motion_free(&decw);
    }
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

/* FK of the decode turned by heading = FK of the input rotated about y through the start,
 * for every joint whose position depends only on channels inside the DOF set. */
static void cmu_heading(const char *label, const gpdm_skel *s, const gpdm_motion *m,
                        const gpdm_pose_codec *c, const gpdm_pose_data *d, double heading,
                        int first_step /* continuity from this frame on */)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc;
    {
        gpdm_pose_decode_opts o;
        gpdm_pose_decode_opts_from_frame(s, m->data, &o);
        o.heading_deg = heading;
        gpdm_motion dec = {0};
        rc = gpdm_pose_decode(c, s, d->Y, d->N, d->N, &o, &dec, &err);
        CHECK(rc == 0, "decode heading %g: %s", heading, err.msg);
        if (!rc) {
            double *Pin = fk_all(s, m), *Pd = fk_all(s, &dec);
            double p0[3] = {o.start_x, o.start_y, o.start_z}, R[9];
            gpdm_rot_axis(1, heading, R);
            /* joints whose position depends only on in-set channels (no strict ancestor with
             * a channel outside the set or dropped) must match exactly */
            int nj = s->njoints, *affected = calloc((size_t)nj, sizeof *affected);
            for (int j = 1; j < nj; j++) {
                int pj = s->joints[j].parent;
                affected[j] = affected[pj];
                for (int k = 0; k < s->joints[pj].nchan; k++)
                    if (c->chan_state[s->joints[pj].chan_first + k] == GPDM_POSE_OUTSIDE)
                        affected[j] = 1;
            }
            double eroot = 0, ejoint = 0, erel = 0;
            int ncmp = 0;
            for (int f = 0; f < d->N; f++)
                for (int j = 0; j < nj; j++) {
                    if (affected[j]) continue;
                    const double *q = Pin + ((size_t)f * nj + j) * 3;
                    const double *g = Pd + ((size_t)f * nj + j) * 3;
                    const double *q0 = Pin + (size_t)f * nj * 3, *g0 = Pd + (size_t)f * nj * 3;
                    double v[3] = {q[0] - p0[0], q[1] - p0[1], q[2] - p0[2]};
                    double rl[3] = {q[0] - q0[0], q[1] - q0[1], q[2] - q0[2]};
                    for (int i = 0; i < 3; i++) {
                        double ex = p0[i] + R[3 * i] * v[0] + R[3 * i + 1] * v[1] + R[3 * i + 2] * v[2];
                        double er = R[3 * i] * rl[0] + R[3 * i + 1] * rl[1] + R[3 * i + 2] * rl[2];
                        if (j == 0)
                            eroot = fmax(eroot, fabs(g[i] - ex));
                        else
                            ejoint = fmax(ejoint, fabs(g[i] - ex));
                        erel = fmax(erel, fabs((g[i] - g0[i]) - er));
                    }
                    ncmp++;
                }
            /* the path turned: net displacement (dx, dz) -> (dz, -dx) */
            const double *a0 = Pin, *a1 = Pin + (size_t)(d->N - 1) * nj * 3;
            const double *b0 = Pd, *b1 = Pd + (size_t)(d->N - 1) * nj * 3;
            double jump[3] = {0, 0, 0};
            for (int f = first_step; f < d->N; f++)
                for (int k = 0; k < 3; k++)
                    jump[k] = fmax(jump[k], fabs(dec.data[(size_t)f * s->nchan + 3 + k] -
                                                 dec.data[(size_t)(f - 1) * s->nchan + 3 + k]));
            printf("  %s heading %g: %d joint positions compared; max err root %.2g, joints "
                   "%.2g, relative to root %.2g; net travel (%.2f, %.2f) -> (%.2f, %.2f); max "
                   "step of root rotation channels %.3g %.3g %.3g\n",
                   label, heading, ncmp, eroot, ejoint, erel, a1[0] - a0[0], a1[2] - a0[2],
                   b1[0] - b0[0], b1[2] - b0[2], jump[0], jump[1], jump[2]);
            CHECK(eroot <= 1e-9, "heading %g: root path rotated (%g)", heading, eroot);
            CHECK(ejoint <= 1e-9 && erel <= 1e-9, "heading %g: joints rotated (%g, %g)", heading,
                  ejoint, erel);
            if (heading == 90) {
                CHECK_CLOSE(b1[0] - b0[0], a1[2] - a0[2], 0, 1e-9, "dx' = dz");
                CHECK_CLOSE(b1[2] - b0[2], -(a1[0] - a0[0]), 0, 1e-9, "dz' = -dx");
                /* yaw ~ 90 is the gimbal lock of Rz Ry Rx: rx and rz turn together there,
                 * only ry (the middle angle, channel 4) must stay smooth */
                CHECK(jump[1] < 20, "%s heading 90: root ry continuous (max step %g)", label,
                      jump[1]);
            } else {
                CHECK(jump[0] < 20 && jump[1] < 20 && jump[2] < 20,
                      "%s heading %g: root angles continuous (max steps %g %g %g)", label, heading,
                      jump[0], jump[1], jump[2]);
            }
            free(affected);
            free(Pin);
            free(Pd);
        }
        gpdm_motion_free(&dec);
    }
}

static void test_07_01_details(void)
{
    gpdm_skel s = {0};
    gpdm_motion m = {0}, m2 = {0};
    if (load_clip("07.asf", "07_01.amc", &s, &m)) return;
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_amc_read(test_data("cmu/07_02.amc"), &s, &m2, &err);
    CHECK(rc == 0, "07_02: %s", err.msg);
    gpdm_pose_codec c;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_data_init(&d);
    const gpdm_motion *ms1[1] = {&m};
    rc = gpdm_pose_encode(&s, ms1, 1, NULL, &c, &d, &err);
    CHECK(rc == 0, "encode 07_01");
    if (!rc) {
        int ndrop = 0, dropped_ok = 1;
        for (int ch = 0; ch < c.nchan; ch++)
            if (c.chan_state[ch] == GPDM_POSE_DROPPED) {
                ndrop++;
                const char *n = c.chan_name[ch];
                dropped_ok &= strncmp(n, "lclavicle.", 10) == 0 || strncmp(n, "rclavicle.", 10) == 0;
            }
        printf("  07_01: default set 50 channels, D after dropping constant channels = %d "
               "(%d dropped)\n", c.D, ndrop);
        CHECK(c.D == 46 && ndrop == 4 && dropped_ok,
              "07_01: D = 50 - 4 clavicle ry/rz = 46 (D %d, %d dropped)", c.D, ndrop);
        CHECK(c.col_role[0] == GPDM_POSE_ROOT_ROT && c.col_role[3] == GPDM_POSE_ROOT_VEL &&
                  strcmp(c.chan_name[c.col_chan[0]], "root.rx") == 0 &&
                  strcmp(c.chan_name[c.col_chan[5]], "root.tz") == 0,
              "07_01 column order");
        int lf = gpdm_skel_find(&s, "lfingers");
        int cf = s.joints[lf].chan_first;
        CHECK(c.chan_state[cf] == GPDM_POSE_OUTSIDE, "lfingers outside the set");

        cmu_heading("07_01", &s, &m, &c, &d, 90, 1);
        cmu_heading("07_01", &s, &m, &c, &d, 30, 1);
        cmu_heading("07_01", &s, &m, &c, &d, 180, 1);
    }
    /* 07_01 + 07_02 in one Y */
    const gpdm_motion *ms2[2] = {&m, &m2};
    rc = gpdm_pose_encode(&s, ms2, 2, NULL, &c, &d, &err);
    CHECK(rc == 0, "encode 07_01 + 07_02: %s", err.msg);
    if (!rc) {
        CHECK(d.nseq == 2 && d.starts[0] == 0 && d.starts[1] == 316 && d.starts[2] == 316 + 329,
              "starts {0, 316} (N %d)", d.N);
        for (int a = 0; a < 3; a++) {
            int j = c.chan_col[a];
            double v316 = d.Y[316 + (size_t)j * d.N] + c.col_mean[j];
            double v317 = d.Y[317 + (size_t)j * d.N] + c.col_mean[j];
            CHECK(v316 == v317, "first velocity of 07_02 = its second");
            CHECK_CLOSE(v317, m2.data[s.nchan + a] - m2.data[a], 0, 1e-12, "07_02 velocity");
        }
        int bad_mean = 0;
        for (int j = 0; j < c.D; j++) {
            int ch = c.col_chan[j];
            double mu;
            if (c.col_role[j] == GPDM_POSE_ROOT_VEL) {
                double sum = (m.data[s.nchan + ch] - m.data[ch]) + (m2.data[s.nchan + ch] - m2.data[ch]);
                for (int f = 1; f < m.nframes; f++)
                    sum += m.data[(size_t)f * s.nchan + ch] - m.data[(size_t)(f - 1) * s.nchan + ch];
                for (int f = 1; f < m2.nframes; f++)
                    sum += m2.data[(size_t)f * s.nchan + ch] - m2.data[(size_t)(f - 1) * s.nchan + ch];
                mu = sum / d.N;
            } else {
                mu = (own_mean(&m, ch, 1) * m.nframes + own_mean(&m2, ch, 1) * m2.nframes) / d.N;
            }
            if (fabs(mu - c.col_mean[j]) > 1e-9) bad_mean++;
        }
        CHECK(bad_mean == 0, "mean over both sequences (%d columns off)", bad_mean);
        gpdm_pose_decode_opts o;
        gpdm_motion dec = {0};
        double e = 0;
        for (int q = 0; q < 2; q++) {
            const gpdm_motion *src = q ? &m2 : &m;
            gpdm_pose_decode_opts_from_frame(&s, src->data, &o);
            rc = gpdm_pose_decode(&c, &s, d.Y + d.starts[q], d.starts[q + 1] - d.starts[q], d.N, &o,
                                  &dec, &err);
            CHECK(rc == 0, "decode sequence %d", q);
            for (int f = 0; !rc && f < dec.nframes; f++)
                for (int ch = 0; ch < s.nchan; ch++)
                    if (c.chan_state[ch] == GPDM_POSE_COLUMN)
                        e = fmax(e, fabs(dec.data[(size_t)f * s.nchan + ch] -
                                         src->data[(size_t)f * s.nchan + ch]));
        }
        printf("  07_01 + 07_02: N = %d, D = %d, starts {%d, %d}, round trip max err %.2g\n", d.N,
               c.D, d.starts[0], d.starts[1], e);
        CHECK(e <= 1e-9, "two-sequence round trip (%g)", e);
        gpdm_motion_free(&dec);
        /* codec of real data: text round trip */
        size_t n1, n2;
        char *t1 = codec_text(&c, &n1);
        const char *dir = test_tmpdir();
        gpdm_pose_codec c2;
        gpdm_pose_codec_init(&c2);
        rc = read_codec_text(dir, "cmu.txt", t1, &c2, &err);
        char *t2 = rc ? NULL : codec_text(&c2, &n2);
        CHECK(rc == 0 && t2 && n1 == n2 && memcmp(t1, t2, n1) == 0, "CMU codec text round trip");
        free(t1);
        free(t2);
        gpdm_pose_codec_free(&c2);
    }
    /* a codec of 07 on the 10 skeleton: same channel layout, so it fits */
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_motion_free(&m);
    gpdm_motion_free(&m2);
    gpdm_skel_free(&s);
}

/* The BVH conversion of 10_01 (Daz skeleton, root Xposition Yposition Zposition Zrotation
 * Yrotation Xrotation; frame 0 a T-pose): no CMU joint names, so the default set is every
 * channel. Round trip and heading on a BVH skeleton. */
static void test_bvh_real(void)
{
    gpdm_skel s = {0};
    gpdm_motion m = {0};
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_bvh_read(test_data("bvh/10_01.bvh"), &s, &m, &err);
    if (!CHECK(rc == 0, "read 10_01.bvh: %s", err.msg)) return;
    gpdm_pose_codec c;
    gpdm_pose_data d;
    gpdm_pose_codec_init(&c);
    gpdm_pose_data_init(&d);
    const gpdm_motion *ms[1] = {&m};
    rc = gpdm_pose_encode(&s, ms, 1, NULL, &c, &d, &err);
    CHECK(rc == 0, "encode 10_01.bvh: %s", err.msg);
    if (!rc) {
        int nout = 0, ndrop = 0;
        for (int ch = 0; ch < c.nchan; ch++) {
            nout += c.chan_state[ch] == GPDM_POSE_OUTSIDE;
            ndrop += c.chan_state[ch] == GPDM_POSE_DROPPED;
        }
        CHECK(nout == 0 && c.D + ndrop == s.nchan, "BVH default set = all channels");
        CHECK(c.col_role[0] == GPDM_POSE_ROOT_ROT && c.col_chan[0] == 3 &&
                  c.col_role[3] == GPDM_POSE_ROOT_VEL && c.col_chan[3] == 0,
              "BVH root columns");
        gpdm_pose_decode_opts o;
        gpdm_pose_decode_opts_from_frame(&s, m.data, &o);
        gpdm_motion dec = {0}, decw = {0};
        rc = gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &dec, &err);
        o.rewrap = 1;
        rc |= gpdm_pose_decode(&c, &s, d.Y, d.N, d.N, &o, &decw, &err);
        CHECK(rc == 0, "decode 10_01.bvh: %s", err.msg);
        if (!rc) {
            printf("  10_01.bvh: %d joints, %d channels, %d dropped as constant\n", s.njoints,
                   s.nchan, ndrop);
            compare_clip("10_01bvh", &s, &m, 1, &c, &dec, &decw);
        }
        gpdm_motion_free(&dec);
        gpdm_motion_free(&decw);
        cmu_heading("10_01.bvh", &s, &m, &c, &d, 90, 2);
        cmu_heading("10_01.bvh", &s, &m, &c, &d, 30, 2);
    }
    gpdm_pose_data_free(&d);
    gpdm_pose_codec_free(&c);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

static void test_cmu(void)
{
    struct stat st;
    if (stat(test_data("cmu/07.asf"), &st) != 0) {
        printf("SKIP real-data tests: no CMU data at %s\n", test_data("cmu"));
        return;
    }
    static const char *clips[][2] = {{"07.asf", "07_01.amc"},  {"07.asf", "07_02.amc"},
                                     {"07.asf", "07_05.amc"},  {"10.asf", "10_01.amc"},
                                     {"10.asf", "10_03.amc"},  {"124.asf", "124_01.amc"},
                                     {"16.asf", "16_01.amc"},  {"16.asf", "16_05.amc"}};
    printf("round trip, default 50-DOF set, start = input frame 0, heading 0:\n");
    for (size_t i = 0; i < sizeof clips / sizeof *clips; i++) clip_round_trip(clips[i][0], clips[i][1], 1);
    printf("subsampled k = 4 (compared with the kept input frames):\n");
    for (size_t i = 0; i < sizeof clips / sizeof *clips; i++) clip_round_trip(clips[i][0], clips[i][1], 4);
    test_07_01_details();
    if (stat(test_data("bvh/10_01.bvh"), &st) == 0) test_bvh_real();
}

int main(void)
{
    test_dofset_synthetic();
    test_encode_layout();
    test_unwrap();
    test_multi_synthetic();
    test_heading_synthetic();
    test_codec_text();
    test_cmu();
    return test_summary();
}
