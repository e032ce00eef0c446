/* test_bvh: BVH reader on the real CMU conversion 10_01.bvh (counts checked against the
 * text itself), bit-exact write -> read round trip and identical bytes on re-save, LF /
 * CRLF / CR / token-split versions of one file parse identically, channel-order variety
 * with an independent FK hand computation. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap_bvh.h"
#include "test_util.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static char tmp[256];

static const char *tpath(const char *name)
{
    static char b[4][512];
    static int slot;
    char *p = b[slot++ % 4];
    snprintf(p, sizeof b[0], "%s/%s", tmp, name);
    return p;
}

static int count_str(const char *text, const char *s)
{
    int n = 0;
    for (const char *p = text; (p = strstr(p, s)) != NULL; p += strlen(s)) n++;
    return n;
}

/* Same skeleton and motion, bit for bit. */
static int same_data(const gpdm_skel *a, const gpdm_motion *ma, const gpdm_skel *b,
                     const gpdm_motion *mb, const char *what)
{
    int ok = CHECK(a->njoints == b->njoints && a->nchan == b->nchan, "%s: joints %d/%d chans %d/%d",
                   what, a->njoints, b->njoints, a->nchan, b->nchan);
    if (!ok) return 0;
    int bad = 0;
    for (int j = 0; j < a->njoints; j++) {
        const gpdm_joint *x = &a->joints[j], *y = &b->joints[j];
        if (strcmp(x->name, y->name) || x->parent != y->parent || x->is_end != y->is_end ||
            memcmp(x->offset, y->offset, sizeof x->offset) || x->nchan != y->nchan ||
            memcmp(x->chan, y->chan, (size_t)x->nchan * sizeof x->chan[0]) ||
            x->chan_first != y->chan_first) {
            if (bad++ < 3) fprintf(stderr, "  %s: joint %d '%s' vs '%s' differs\n", what, j, x->name, y->name);
        }
    }
    CHECK(bad == 0, "%s: %d joints differ", what, bad);
    ok = CHECK(ma->nframes == mb->nframes && ma->nchan == mb->nchan, "%s: motion shape", what);
    if (!ok) return 0;
    CHECK(ma->frame_time == mb->frame_time, "%s: frame time %.17g vs %.17g", what, ma->frame_time,
          mb->frame_time);
    size_t n = (size_t)ma->nframes * (size_t)ma->nchan, diff = 0;
    for (size_t i = 0; i < n; i++)
        if (memcmp(&ma->data[i], &mb->data[i], sizeof(double)) != 0) {
            if (diff++ < 3)
                fprintf(stderr, "  %s: value %zu: %.17g vs %.17g\n", what, i, ma->data[i], mb->data[i]);
        }
    return CHECK(diff == 0, "%s: %zu values differ", what, diff) && bad == 0;
}

static void test_real_file(void)
{
    const char *path = test_data("bvh/10_01.bvh");
    size_t len;
    char *text = test_read_file(path, &len);
    if (!CHECK(text != NULL, "read %s", path)) return;
    gpdm_skel s;
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_bvh_read(path, &s, &m, &err);
    if (!CHECK(rc == 0, "gpdm_bvh_read: %s", err.msg)) {
        free(text);
        return;
    }
    /* counts from the text itself */
    int njoint_kw = count_str(text, "JOINT"), nend_kw = count_str(text, "End Site");
    int nbody = 0, nend = 0;
    for (int j = 0; j < s.njoints; j++) {
        if (s.joints[j].is_end)
            nend++;
        else
            nbody++;
    }
    printf("10_01.bvh: %d joints (%d JOINT + ROOT), %d end sites, %d channels, %d frames, "
           "frame time %.8g\n", nbody, njoint_kw, nend, s.nchan, m.nframes, m.frame_time);
    CHECK(nbody == 43 && nbody == njoint_kw + 1, "43 joints: got %d (text has %d JOINT)", nbody,
          njoint_kw);
    CHECK(nend == nend_kw && nend == 14, "end sites %d (text %d)", nend, nend_kw);
    CHECK(s.nchan == 6 + 3 * 42, "nchan %d", s.nchan);
    CHECK(m.nframes == 802 && m.nchan == s.nchan, "frames %d", m.nframes);
    CHECK(m.frame_time == 0.00833333, "frame time %.17g", m.frame_time);
    CHECK(s.kind == GPDM_SKEL_BVH && strcmp(s.name, "10_01") == 0, "kind/name '%s'", s.name);
    CHECK(strcmp(s.joints[0].name, "hip") == 0 && s.joints[0].parent == -1, "root hip");
    gpdm_chan rootc[6] = {GPDM_CH_TX, GPDM_CH_TY, GPDM_CH_TZ, GPDM_CH_RZ, GPDM_CH_RY, GPDM_CH_RX};
    gpdm_chan jc[3] = {GPDM_CH_RZ, GPDM_CH_RX, GPDM_CH_RY};
    CHECK(s.joints[0].nchan == 6 && memcmp(s.joints[0].chan, rootc, sizeof rootc) == 0,
          "root channels");
    int badc = 0, badend = 0, badC = 0, running = 0;
    for (int j = 0; j < s.njoints; j++) {
        const gpdm_joint *jt = &s.joints[j];
        double I[9];
        gpdm_mat3_identity(I);
        badC += memcmp(jt->C, I, sizeof I) != 0;
        if (jt->is_end) {
            char want[GPDM_NAME_MAX + 8];
            snprintf(want, sizeof want, "%s_end", s.joints[jt->parent].name);
            badend += jt->nchan != 0 || strcmp(jt->name, want) != 0;
        } else if (j > 0) {
            badc += jt->nchan != 3 || memcmp(jt->chan, jc, sizeof jc) != 0;
        }
        if (jt->nchan) {
            badc += jt->chan_first != running;
            running += jt->nchan;
        }
        if (j > 0) badc += jt->parent < 0 || jt->parent >= j;
    }
    CHECK(badc == 0 && badend == 0 && badC == 0, "channels %d, end names %d, C %d", badc, badend, badC);
    int ab = gpdm_skel_find(&s, "abdomen"), le = gpdm_skel_find(&s, "leftEye_end");
    CHECK(ab == 1 && s.joints[ab].offset[0] == 0 && s.joints[ab].offset[1] == 20.6881 &&
              s.joints[ab].offset[2] == -0.73152,
          "abdomen offset");
    CHECK(le > 0 && s.joints[le].offset[0] == 1 && s.joints[le].is_end, "leftEye end site");
    CHECK(m.data[0] == 54.0582 && m.data[1] == 85.2368 && m.data[2] == -73.3944 && m.data[6] == 0.717221,
          "first frame values");
    CHECK(m.data[(size_t)m.nframes * (size_t)m.nchan - 1] == 3.00834, "last value %.17g",
          m.data[(size_t)m.nframes * (size_t)m.nchan - 1]);

    /* write -> read is bit-exact, and re-saving gives identical bytes */
    rc = gpdm_bvh_write(tpath("a.bvh"), &s, &m, &err);
    CHECK(rc == 0, "write: %s", err.msg);
    gpdm_skel s2;
    gpdm_motion m2;
    rc = gpdm_bvh_read(tpath("a.bvh"), &s2, &m2, &err);
    if (CHECK(rc == 0, "read back: %s", err.msg)) {
        same_data(&s, &m, &s2, &m2, "round trip");
        rc = gpdm_bvh_write(tpath("b.bvh"), &s2, &m2, &err);
        CHECK(rc == 0, "write 2: %s", err.msg);
        size_t la, lb;
        char *ta = test_read_file(tpath("a.bvh"), &la), *tb = test_read_file(tpath("b.bvh"), &lb);
        CHECK(ta && tb && la == lb && memcmp(ta, tb, la) == 0, "re-save gives identical bytes");
        const char *head = "HIERARCHY\nROOT hip\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition "
                           "Yposition Zposition Zrotation Yrotation Xrotation\n\tJOINT abdomen\n";
        CHECK(ta && strncmp(ta, head, strlen(head)) == 0, "written header text");
        CHECK(ta && strstr(ta, "\nMOTION\nFrames: 802\nFrame Time: 0.00833333\n") != NULL,
              "written MOTION header");
        CHECK(ta && !strchr(ta, '\r'), "LF only");
        CHECK(ta && strstr(ta, "\n\t\t\t\t\t\tEnd Site\n\t\t\t\t\t\t{\n\t\t\t\t\t\t\tOFFSET 1 0 0\n"
                             "\t\t\t\t\t\t}\n\t\t\t\t\t}\n\t\t\t\t\tJOINT rightEye\n"),
              "End Site of leftEye indented by depth");
        free(ta);
        free(tb);
        gpdm_skel_free(&s2);
        gpdm_motion_free(&m2);
    }

    /* LF only, CRLF everywhere, CR only, and every hierarchy token on its own line with tabs:
     * all parse to the same data as the original (mixed endings) */
    char *lf = malloc(len + 1), *crlf = malloc(2 * len + 1), *cr = malloc(len + 1),
         *split = malloc(3 * len + 1);
    size_t nlf = 0, ncrlf = 0, ncr = 0, nsplit = 0;
    for (size_t i = 0; i < len; i++) {
        if (text[i] == '\r') continue;
        lf[nlf++] = text[i];
    }
    for (size_t i = 0; i < nlf; i++) {
        if (lf[i] == '\n') {
            crlf[ncrlf++] = '\r';
            cr[ncr++] = '\r';
        } else {
            cr[ncr++] = lf[i];
        }
        crlf[ncrlf++] = lf[i];
    }
    char *motion = strstr(lf, "MOTION");
    size_t hier = (size_t)(motion - lf);
    for (size_t i = 0; i < nlf; i++) {
        char c = lf[i];
        if (i < hier && (c == ' ' || c == '\n')) {
            split[nsplit++] = '\n';
            split[nsplit++] = '\t';
        } else {
            split[nsplit++] = c;
        }
    }
    struct {
        const char *name;
        const char *buf;
        size_t n;
    } v[4] = {{"lf.bvh", lf, nlf}, {"crlf.bvh", crlf, ncrlf}, {"cr.bvh", cr, ncr}, {"split.bvh", split, nsplit}};
    for (int i = 0; i < 4; i++) {
        CHECK(test_write_file(tpath(v[i].name), v[i].buf, v[i].n) == 0, "write %s", v[i].name);
        rc = gpdm_bvh_read(tpath(v[i].name), &s2, &m2, &err);
        if (CHECK(rc == 0, "%s: %s", v[i].name, err.msg)) {
            same_data(&s, &m, &s2, &m2, v[i].name);
            gpdm_skel_free(&s2);
            gpdm_motion_free(&m2);
        }
    }
    /* a bad file in CRLF and LF reports the same line */
    char *bad = strstr(crlf, "-0.73152");
    memcpy(bad, "-0.7x152", 8);
    test_write_file(tpath("badcrlf.bvh"), crlf, ncrlf);
    bad = strstr(lf, "-0.73152");
    memcpy(bad, "-0.7x152", 8);
    test_write_file(tpath("badlf.bvh"), lf, nlf);
    gpdm_err e1, e2;
    gpdm_err_clear(&e1);
    gpdm_err_clear(&e2);
    int r1 = gpdm_bvh_read(tpath("badcrlf.bvh"), &s2, &m2, &e1);
    int r2 = gpdm_bvh_read(tpath("badlf.bvh"), &s2, &m2, &e2);
    CHECK(r1 == GPDM_ERR_PARSE && r2 == GPDM_ERR_PARSE && strstr(e1.msg, ":8: ") && strstr(e2.msg, ":8: "),
          "bad OFFSET on line 8 in both: '%s' / '%s'", e1.msg, e2.msg);
    free(lf);
    free(crlf);
    free(cr);
    free(split);
    free(text);
    gpdm_skel_free(&s);
    gpdm_motion_free(&m);
}

/* ---- channel-order variety, checked against an FK written out by hand -------------- */

static void rx(double a, double R[9])
{
    double c = cos(a * M_PI / 180), s = sin(a * M_PI / 180);
    double M[9] = {1, 0, 0, 0, c, -s, 0, s, c};
    memcpy(R, M, sizeof M);
}
static void ry(double a, double R[9])
{
    double c = cos(a * M_PI / 180), s = sin(a * M_PI / 180);
    double M[9] = {c, 0, s, 0, 1, 0, -s, 0, c};
    memcpy(R, M, sizeof M);
}
static void rz(double a, double R[9])
{
    double c = cos(a * M_PI / 180), s = sin(a * M_PI / 180);
    double M[9] = {c, -s, 0, s, c, 0, 0, 0, 1};
    memcpy(R, M, sizeof M);
}
static void mul(const double A[9], const double B[9], double C[9])
{
    double T[9];
    for (int i = 0; i < 3; i++)
        for (int k = 0; k < 3; k++) T[3 * i + k] = A[3 * i] * B[k] + A[3 * i + 1] * B[3 + k] + A[3 * i + 2] * B[6 + k];
    memcpy(C, T, sizeof T);
}
static void apply(const double R[9], const double v[3], double o[3])
{
    for (int i = 0; i < 3; i++) o[i] = R[3 * i] * v[0] + R[3 * i + 1] * v[1] + R[3 * i + 2] * v[2];
}

static void test_channel_orders(void)
{
    /* root: rotations Y X Z then positions; joint: Xposition between rotations (position on a
     * non-root joint), order X Z Y; a leaf joint with only "Zrotation Yrotation"; End Site. */
    const char *text =
        "HIERARCHY\n"
        "ROOT base\n{\n  OFFSET 1 2 3\n"
        "  CHANNELS 6 Yrotation Xrotation Zrotation Xposition Zposition Yposition\n"
        "  JOINT mid\n  {\n    OFFSET 0 10 0\n"
        "    CHANNELS 4 Xrotation Xposition Zrotation Yrotation\n"
        "    JOINT tip\n    {\n      OFFSET 0 0 5\n      CHANNELS 2 Zrotation Yrotation\n"
        "      End Site\n      {\n        OFFSET 2 0 0\n      }\n    }\n  }\n}\n"
        "MOTION\nFrames: 2\nFrame Time: 0.04\n"
        "10 20 30 0.5 -0.25 1.5 -40 2 50 60 70 -80\n"
        "0 0 0 0 0 0 0 0 0 0 0 0\n";
    const char *p = tpath("orders.bvh");
    test_write_file(p, text, strlen(text));
    gpdm_skel s;
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_bvh_read(p, &s, &m, &err);
    if (!CHECK(rc == 0, "orders.bvh: %s", err.msg)) return;
    CHECK(s.njoints == 4 && s.nchan == 12 && m.nframes == 2 && m.frame_time == 0.04, "shape");
    gpdm_chan c0[6] = {GPDM_CH_RY, GPDM_CH_RX, GPDM_CH_RZ, GPDM_CH_TX, GPDM_CH_TZ, GPDM_CH_TY};
    gpdm_chan c1[4] = {GPDM_CH_RX, GPDM_CH_TX, GPDM_CH_RZ, GPDM_CH_RY};
    gpdm_chan c2[2] = {GPDM_CH_RZ, GPDM_CH_RY};
    CHECK(memcmp(s.joints[0].chan, c0, sizeof c0) == 0 && memcmp(s.joints[1].chan, c1, sizeof c1) == 0 &&
              memcmp(s.joints[2].chan, c2, sizeof c2) == 0 && s.joints[2].nchan == 2,
          "channel orders kept");
    CHECK(s.joints[1].chan_first == 6 && s.joints[2].chan_first == 10 && s.joints[3].chan_first == -1 &&
              strcmp(s.joints[3].name, "tip_end") == 0,
          "chan_first and end name");
    /* hand FK for frame 0 (BVH rule: listed order multiplies left to right) */
    const double *f = m.data;
    double A[9], B[9], Cc[9], Q0[9], Q1[9], Q2[9], M1[9];
    ry(f[0], A);
    rx(f[1], B);
    rz(f[2], Cc);
    mul(A, B, Q0);
    mul(Q0, Cc, Q0);
    double p0[3] = {1 + f[3], 2 + f[5], 3 + f[4]};
    rx(f[6], A);
    rz(f[8], B);
    ry(f[9], Cc);
    mul(A, B, M1);
    mul(M1, Cc, M1);
    double v1[3] = {0 + f[7], 10, 0}, o[3], p1[3], p2[3], p3[3];
    apply(Q0, v1, o);
    for (int i = 0; i < 3; i++) p1[i] = p0[i] + o[i];
    mul(Q0, M1, Q1);
    double v2[3] = {0, 0, 5};
    apply(Q1, v2, o);
    for (int i = 0; i < 3; i++) p2[i] = p1[i] + o[i];
    rz(f[10], A);
    ry(f[11], B);
    mul(A, B, M1);
    mul(Q1, M1, Q2);
    double v3[3] = {2, 0, 0};
    apply(Q2, v3, o);
    for (int i = 0; i < 3; i++) p3[i] = p2[i] + o[i];
    double pos[12], ref[12];
    memcpy(ref, p0, sizeof p0);
    memcpy(ref + 3, p1, sizeof p1);
    memcpy(ref + 6, p2, sizeof p2);
    memcpy(ref + 9, p3, sizeof p3);
    gpdm_skel_fk(&s, f, pos, NULL);
    for (int i = 0; i < 12; i++) CHECK_CLOSE(pos[i], ref[i], 0, 1e-12, "FK vs hand computation");
    /* frame 1 (all zero): rest pose */
    gpdm_skel_fk(&s, m.data + 12, pos, NULL);
    double rest[12] = {1, 2, 3, 1, 12, 3, 1, 12, 8, 3, 12, 8};
    for (int i = 0; i < 12; i++) CHECK_CLOSE(pos[i], rest[i], 0, 0, "rest pose");

    /* written and read back: orders and values kept exactly */
    rc = gpdm_bvh_write(tpath("orders2.bvh"), &s, &m, &err);
    CHECK(rc == 0, "write orders: %s", err.msg);
    gpdm_skel s2;
    gpdm_motion m2;
    rc = gpdm_bvh_read(tpath("orders2.bvh"), &s2, &m2, &err);
    if (CHECK(rc == 0, "read orders2: %s", err.msg)) {
        same_data(&s, &m, &s2, &m2, "orders round trip");
        char *t2 = test_read_file(tpath("orders2.bvh"), NULL);
        CHECK(t2 && strstr(t2, "\tCHANNELS 4 Xrotation Xposition Zrotation Yrotation\n") &&
                  strstr(t2, "\nFrame Time: 0.04\n10 20 30 0.5 -0.25 1.5 -40 2 50 60 70 -80\n"),
              "written channel line and shortest exact numbers");
        free(t2);
        gpdm_skel_free(&s2);
        gpdm_motion_free(&m2);
    }

    /* a joint without CHANNELS, "CHANNELS 0", lower-case "End site", 0 frames */
    const char *t0 = "HIERARCHY ROOT r { OFFSET 0 0 0 CHANNELS 3 Zrotation Xrotation Yrotation\n"
                     "JOINT a { OFFSET 1 0 0 JOINT b { OFFSET 0 1 0 CHANNELS 0 End site { OFFSET 0 0 1 } } } }\n"
                     "MOTION Frames: 0 Frame Time: 0.5\n";
    test_write_file(tpath("nochan.bvh"), t0, strlen(t0));
    rc = gpdm_bvh_read(tpath("nochan.bvh"), &s2, &m2, &err);
    if (CHECK(rc == 0, "nochan.bvh: %s", err.msg)) {
        CHECK(s2.njoints == 4 && s2.nchan == 3 && s2.joints[1].nchan == 0 && s2.joints[2].nchan == 0 &&
                  s2.joints[3].is_end && m2.nframes == 0 && m2.frame_time == 0.5,
              "joints without channels, 0 frames");
        gpdm_skel s3;
        gpdm_motion m3;
        rc = gpdm_bvh_write(tpath("nochan2.bvh"), &s2, &m2, &err);
        CHECK(rc == 0, "write nochan: %s", err.msg);
        rc = gpdm_bvh_read(tpath("nochan2.bvh"), &s3, &m3, &err);
        if (CHECK(rc == 0, "read nochan2: %s", err.msg)) {
            same_data(&s2, &m2, &s3, &m3, "nochan round trip");
            gpdm_skel_free(&s3);
            gpdm_motion_free(&m3);
        }
        gpdm_skel_free(&s2);
        gpdm_motion_free(&m2);
    }

    /* random values: shortest-exact printing still round-trips every bit */
    uint64_t seed = 42;
    for (int i = 0; i < 12; i++) {
        m.data[i] = test_urand(&seed) * pow(10.0, 6 * test_urand(&seed));
        m.data[12 + i] = (i % 3 == 0) ? -0.0 : test_urand(&seed) * 1e-300;
    }
    s.joints[1].offset[0] = 1.0 / 3.0;
    m.frame_time = 1.0 / 120.0;
    rc = gpdm_bvh_write(tpath("rand.bvh"), &s, &m, &err);
    CHECK(rc == 0, "write rand: %s", err.msg);
    rc = gpdm_bvh_read(tpath("rand.bvh"), &s2, &m2, &err);
    if (CHECK(rc == 0, "read rand: %s", err.msg)) {
        same_data(&s, &m, &s2, &m2, "random values round trip");
        CHECK(signbit(m2.data[12]), "-0 kept");
        gpdm_skel_free(&s2);
        gpdm_motion_free(&m2);
    }
    gpdm_skel_free(&s);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s); /* idempotent */
}

int main(void)
{
    test_require_data();
    snprintf(tmp, sizeof tmp, "%s", test_tmpdir());
    test_real_file();
    test_channel_orders();
    return test_summary();
}
