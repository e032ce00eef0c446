/* test_asf_amc: the ASF and AMC readers on the real CMU files (structure checked against
 * the raw text, values spot-checked against the raw text, FK sanity on the floor, height
 * and left/right), and AMC write -> read bit-exact round trips. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_skel.h"
#include "test_util.h"

#define M_PER_UNIT (0.0254 / 0.45)

/* ---- an independent, minimal reading of the raw text --------------------------------- */

/* Lines of a text file (LF or CRLF), trailing CR and blanks removed. */
typedef struct lines {
    char *buf;
    char **l;
    int n;
} lines;

static int lines_read(const char *path, lines *L)
{
    size_t len;
    memset(L, 0, sizeof *L);
    L->buf = test_read_file(path, &len);
    if (!L->buf) return -1;
    int cap = 1024;
    L->l = malloc((size_t)cap * sizeof *L->l);
    char *p = L->buf;
    while (*p) {
        char *e = strchr(p, '\n');
        if (e) *e = '\0';
        size_t k = strlen(p);
        while (k > 0 && (p[k - 1] == '\r' || p[k - 1] == ' ' || p[k - 1] == '\t')) p[--k] = '\0';
        if (L->n == cap) L->l = realloc(L->l, (size_t)(cap *= 2) * sizeof *L->l);
        L->l[L->n++] = p;
        if (!e) break;
        p = e + 1;
    }
    return 0;
}

static void lines_free(lines *L)
{
    free(L->buf);
    free(L->l);
    memset(L, 0, sizeof *L);
}

static const char *skip_ws(const char *s)
{
    while (*s == ' ' || *s == '\t') s++;
    return s;
}

/* Hierarchy of the raw ASF: pairs (parent, child) in file order. */
typedef struct hier {
    char parent[64][64];
    char child[64][64];
    int n;
} hier;

static void hier_read(const lines *L, hier *H)
{
    H->n = 0;
    int in = 0, begun = 0;
    for (int i = 0; i < L->n; i++) {
        const char *s = skip_ws(L->l[i]);
        if (strncmp(s, ":hierarchy", 10) == 0) {
            in = 1;
            continue;
        }
        if (!in || !*s) continue;
        if (strcmp(s, "begin") == 0) {
            begun = 1;
            continue;
        }
        if (strcmp(s, "end") == 0) break;
        if (!begun) continue;
        char tmp[1024];
        snprintf(tmp, sizeof tmp, "%s", s);
        char *save, *par = strtok_r(tmp, " \t", &save), *c;
        while ((c = strtok_r(NULL, " \t", &save)) && H->n < 64) {
            snprintf(H->parent[H->n], 64, "%s", par);
            snprintf(H->child[H->n], 64, "%s", c);
            H->n++;
        }
    }
}

/* Expected depth-first joint name order, recursively, children in listed order. */
static void dfs_names(const hier *H, const char *node, char names[][64], int *n)
{
    snprintf(names[(*n)++], 64, "%s", node);
    int kids = 0;
    for (int i = 0; i < H->n; i++)
        if (strcmp(H->parent[i], node) == 0) {
            kids++;
            dfs_names(H, H->child[i], names, n);
        }
    if (!kids && strcmp(node, "root") != 0) snprintf(names[(*n)++], 64, "%s_end", node);
}

/* Values of a bone block keyword in the raw ASF: "direction", "length", "axis". */
static int raw_bone_values(const lines *L, const char *bone, const char *key, double *v, int nmax)
{
    int in = 0;
    char want[80];
    snprintf(want, sizeof want, "name %s", bone);
    for (int i = 0; i < L->n; i++) {
        const char *s = skip_ws(L->l[i]);
        if (strcmp(s, "begin") == 0) in = 0;
        if (strcmp(s, want) == 0) in = 1;
        if (in && strncmp(s, key, strlen(key)) == 0 && s[strlen(key)] == ' ') {
            const char *p = s + strlen(key);
            int n = 0;
            char *e;
            for (;;) {
                double x = strtod(p, &e);
                if (e == p || n == nmax) break;
                v[n++] = x;
                p = e;
            }
            return n;
        }
    }
    return -1;
}

/* ---- ASF structure -------------------------------------------------------------------- */

static void check_asf(const char *subject)
{
    char rel[64];
    snprintf(rel, sizeof rel, "cmu/%s.asf", subject);
    const char *path = test_data(rel);
    gpdm_skel s;
    gpdm_err err;
    gpdm_err_clear(&err);
    int st = gpdm_asf_read(path, &s, &err);
    if (!CHECK(st == GPDM_OK, "%s: read failed: %s", rel, err.msg)) return;
    lines L;
    if (!CHECK(lines_read(path, &L) == 0, "read raw %s", rel)) {
        gpdm_skel_free(&s);
        return;
    }
    hier H;
    hier_read(&L, &H);
    CHECK(H.n == 30, "%s: raw hierarchy has %d edges, want 30", rel, H.n);

    char names[128][64];
    int nn = 0;
    dfs_names(&H, "root", names, &nn);
    int bones = 0, ends = 0;
    for (int j = 0; j < s.njoints; j++) {
        if (s.joints[j].is_end) ends++;
        else if (j > 0) bones++;
    }
    CHECK(s.kind == GPDM_SKEL_ASF, "%s: kind", rel);
    CHECK(bones == 30, "%s: %d bone joints, want 30 (+ root)", rel, bones);
    CHECK(ends == 7, "%s: %d end sites, want 7", rel, ends);
    CHECK(s.njoints == nn, "%s: %d joints, expected %d", rel, s.njoints, nn);
    CHECK(s.nchan == 62, "%s: %d channels, want 62", rel, s.nchan);
    CHECK(strcmp(s.name, "VICON") == 0, "%s: name '%s'", rel, s.name);
    CHECK(s.length_unit == 0.45, "%s: length unit %g", rel, s.length_unit);
    CHECK(s.angles_in_degrees == 1, "%s: degrees", rel);
    CHECK(strcmp(s.source, path) == 0, "%s: source '%s'", rel, s.source);
    for (int j = 0; j < s.njoints && j < nn; j++)
        CHECK(strcmp(s.joints[j].name, names[j]) == 0, "%s: joint %d is '%s', depth-first order wants '%s'",
              rel, j, s.joints[j].name, names[j]);

    /* root */
    const gpdm_joint *r = &s.joints[0];
    CHECK(strcmp(r->name, "root") == 0 && r->parent == -1, "%s: root first", rel);
    CHECK(r->nchan == 6 && r->chan_first == 0, "%s: root channels", rel);
    static const gpdm_chan want_root[6] = {GPDM_CH_TX, GPDM_CH_TY, GPDM_CH_TZ,
                                           GPDM_CH_RX, GPDM_CH_RY, GPDM_CH_RZ};
    CHECK(memcmp(r->chan, want_root, sizeof want_root) == 0, "%s: root order TX TY TZ RX RY RZ", rel);

    /* every joint: parent before child, parent named by the hierarchy, channel layout */
    int chan = 0;
    for (int j = 1; j < s.njoints; j++) {
        const gpdm_joint *jt = &s.joints[j];
        CHECK(jt->parent >= 0 && jt->parent < j, "%s: joint %d parent %d", rel, j, jt->parent);
        if (jt->parent < 0 || jt->parent >= j) continue;
        const char *pn = s.joints[jt->parent].name;
        if (jt->is_end) {
            char want[80];
            snprintf(want, sizeof want, "%s_end", pn);
            CHECK(strcmp(jt->name, want) == 0 && jt->nchan == 0, "%s: end site %s", rel, jt->name);
            continue;
        }
        int found = 0;
        for (int i = 0; i < H.n; i++)
            if (strcmp(H.child[i], jt->name) == 0) found = strcmp(H.parent[i], pn) == 0 ? 1 : -1;
        CHECK(found == 1, "%s: joint %s has parent %s, not the hierarchy's", rel, jt->name, pn);
    }
    for (int j = 0; j < s.njoints; j++) {
        const gpdm_joint *jt = &s.joints[j];
        if (jt->nchan > 0) {
            CHECK(jt->chan_first == chan, "%s: %s chan_first %d want %d", rel, jt->name, jt->chan_first, chan);
            chan += jt->nchan;
        }
    }
    CHECK(chan == 62, "%s: channel sum %d", rel, chan);

    /* bone data against the raw text: dir, length, axis, offsets of children */
    for (int j = 1; j < s.njoints; j++) {
        const gpdm_joint *jt = &s.joints[j];
        if (jt->is_end) continue;
        double d[3] = {0, 0, 0}, len = 0, ax[3] = {0, 0, 0};
        if (!CHECK(raw_bone_values(&L, jt->name, "direction", d, 3) == 3, "%s: raw dir of %s", rel, jt->name) ||
            !CHECK(raw_bone_values(&L, jt->name, "length", &len, 1) == 1, "raw length") ||
            !CHECK(raw_bone_values(&L, jt->name, "axis", ax, 3) == 3, "raw axis"))
            continue;
        int ok = jt->length == len && jt->axis_deg[0] == ax[0] && jt->axis_deg[1] == ax[1] &&
                 jt->axis_deg[2] == ax[2] && strcmp(jt->axis_order, "XYZ") == 0;
        for (int i = 0; i < 3; i++) ok &= jt->dir[i] == d[i];
        CHECK(ok, "%s: bone %s data differs from the file", rel, jt->name);
        /* children (and the end site) sit at this bone's tip */
        for (int k = j + 1; k < s.njoints; k++)
            if (s.joints[k].parent == j)
                for (int i = 0; i < 3; i++)
                    CHECK(s.joints[k].offset[i] == d[i] * len, "%s: offset of %s", rel, s.joints[k].name);
        if (s.joints[jt->parent].parent == -1)
            CHECK(jt->offset[0] == 0 && jt->offset[1] == 0 && jt->offset[2] == 0,
                  "%s: child of root %s at the root", rel, jt->name);
        /* C = Rz(c) Ry(b) Rx(a) */
        double Rx[9], Ry[9], Rz[9], C[9];
        gpdm_rot_axis(0, ax[0], Rx);
        gpdm_rot_axis(1, ax[1], Ry);
        gpdm_rot_axis(2, ax[2], Rz);
        gpdm_mat3_mul(Ry, Rx, C);
        gpdm_mat3_mul(Rz, C, C);
        double e = 0;
        for (int i = 0; i < 9; i++) e = fmax(e, fabs(C[i] - jt->C[i]));
        CHECK(e < 1e-15, "%s: C of %s off by %g", rel, jt->name, e);
    }
    lines_free(&L);

    /* a few bones in detail (the same in all CMU ASFs) */
    int fe = gpdm_skel_find(&s, "lfemur"), lh = gpdm_skel_find(&s, "lhipjoint");
    int rh = gpdm_skel_find(&s, "rhipjoint"), lf = gpdm_skel_find(&s, "lfoot");
    if (CHECK(fe > 0 && lh > 0 && rh > 0 && lf > 0, "%s: bones found", rel)) {
        const gpdm_joint *f = &s.joints[fe];
        CHECK(f->asf_id == 2 && f->nchan == 3 && f->chan[0] == GPDM_CH_RX && f->chan[1] == GPDM_CH_RY &&
                  f->chan[2] == GPDM_CH_RZ, "%s: lfemur id/dof", rel);
        CHECK(f->has_limits && f->limits[0][0] == -160 && f->limits[0][1] == 20 && f->limits[1][0] == -70 &&
                  f->limits[1][1] == 70 && f->limits[2][0] == -60 && f->limits[2][1] == 70,
              "%s: lfemur limits", rel);
        CHECK(f->parent == lh, "%s: lfemur under lhipjoint", rel);
        CHECK(s.joints[lh].nchan == 0 && s.joints[lh].chan_first == -1 && !s.joints[lh].has_limits,
              "%s: lhipjoint has no dof", rel);
        CHECK(s.joints[rh].nchan == 0, "%s: rhipjoint has no dof", rel);
        CHECK(s.joints[lf].nchan == 2 && s.joints[lf].chan[0] == GPDM_CH_RX && s.joints[lf].chan[1] == GPDM_CH_RZ,
              "%s: lfoot dof rx rz", rel);
        CHECK(s.joints[lh].dir[0] > 0 && s.joints[rh].dir[0] < 0, "%s: left hip at +x, right at -x", rel);
    }
    gpdm_skel_free(&s);
    gpdm_skel_free(&s); /* idempotent */
}

/* ---- AMC values against the raw text --------------------------------------------------- */

/* Compares every bone line of raw frames `which` (1-based numbers) with the motion. */
static void check_amc_frames(const char *rel, const gpdm_skel *s, const gpdm_motion *m, const lines *L,
                             const int *which, int nwhich)
{
    int frame = 0, checked = 0;
    for (int i = 0; i < L->n; i++) {
        const char *t = L->l[i];
        if (!*t || *t == '#' || *t == ':') continue;
        char *e;
        long v = strtol(t, &e, 10);
        if (*e == '\0' && e != t) {
            frame = (int)v;
            continue;
        }
        int want = 0;
        for (int k = 0; k < nwhich; k++) want |= which[k] == frame;
        if (!want) continue;
        char name[64];
        int nl = 0;
        while (t[nl] && t[nl] != ' ' && nl < 63) {
            name[nl] = t[nl];
            nl++;
        }
        name[nl] = '\0';
        int j = gpdm_skel_find(s, name);
        if (!CHECK(j >= 0, "%s: raw bone %s", rel, name)) continue;
        const char *p = t + nl;
        for (int k = 0;; k++) {
            double x = strtod(p, &e);
            if (e == p) {
                CHECK(k == s->joints[j].nchan, "%s: frame %d %s raw count %d", rel, frame, name, k);
                break;
            }
            p = e;
            if (k >= s->joints[j].nchan) continue;
            double got = m->data[(size_t)(frame - 1) * (size_t)m->nchan + (size_t)(s->joints[j].chan_first + k)];
            if (!CHECK(got == x, "%s: frame %d %s value %d: file %.17g read %.17g", rel, frame, name, k, x, got))
                return;
            checked++;
        }
    }
    CHECK(checked == 62 * nwhich, "%s: checked %d values, want %d", rel, checked, 62 * nwhich);
}

static void check_amc(const char *subject, const char *clip, int frames, const char *tmp)
{
    char rel_asf[64], rel[64];
    snprintf(rel_asf, sizeof rel_asf, "cmu/%s.asf", subject);
    snprintf(rel, sizeof rel, "cmu/%s.amc", clip);
    gpdm_skel s;
    gpdm_motion m, m2;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_asf_read(test_data(rel_asf), &s, &err) == GPDM_OK, "%s: %s", rel_asf, err.msg)) return;
    const char *path = test_data(rel);
    int st = gpdm_amc_read(path, &s, &m, &err);
    if (!CHECK(st == GPDM_OK, "%s: read failed: %s", rel, err.msg)) {
        gpdm_skel_free(&s);
        return;
    }
    CHECK(m.nframes == frames, "%s: %d frames, want %d", rel, m.nframes, frames);
    CHECK(m.nchan == 62, "%s: %d channels", rel, m.nchan);
    CHECK(fabs(m.frame_time - 1.0 / 120.0) < 1e-15, "%s: frame time %g", rel, m.frame_time);
    lines L;
    if (CHECK(lines_read(path, &L) == 0, "raw %s", rel)) {
        int which[4] = {1, 2, frames / 2, frames};
        check_amc_frames(rel, &s, &m, &L, which, 4);
        lines_free(&L);
    }

    /* write -> read is bit-exact, and write -> read -> write gives identical bytes */
    char out[512], out2[512];
    snprintf(out, sizeof out, "%s/%s.amc", tmp, clip);
    snprintf(out2, sizeof out2, "%s/%s-2.amc", tmp, clip);
    gpdm_err_clear(&err);
    st = gpdm_amc_write(out, &s, &m, &err);
    if (CHECK(st == GPDM_OK, "%s: write: %s", rel, err.msg)) {
        st = gpdm_amc_read(out, &s, &m2, &err);
        if (CHECK(st == GPDM_OK, "%s: re-read: %s", rel, err.msg)) {
            CHECK(m2.nframes == m.nframes && m2.nchan == m.nchan &&
                      memcmp(m.data, m2.data, (size_t)m.nframes * (size_t)m.nchan * sizeof(double)) == 0,
                  "%s: round trip not bit-exact", rel);
            CHECK(gpdm_amc_write(out2, &s, &m2, &err) == GPDM_OK, "%s: second write: %s", rel, err.msg);
            size_t n1, n2;
            char *t1 = test_read_file(out, &n1), *t2 = test_read_file(out2, &n2);
            CHECK(t1 && t2 && n1 == n2 && memcmp(t1, t2, n1) == 0, "%s: write/read/write bytes differ", rel);
            if (t1) {
                char head[600];
                snprintf(head, sizeof head, "#!OML:ASF %s\n:FULLY-SPECIFIED\n:DEGREES\n1\nroot ", s.source);
                CHECK(strncmp(t1, head, strlen(head)) == 0, "%s: written header", rel);
            }
            free(t1);
            free(t2);
            gpdm_motion_free(&m2);
        }
    }
    gpdm_motion_free(&m);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

/* ---- forward kinematics sanity on 07_01 ------------------------------------------------ */

static void check_fk(void)
{
    gpdm_skel s;
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_asf_read(test_data("cmu/07.asf"), &s, &err) == GPDM_OK, "%s", err.msg)) return;
    if (!CHECK(gpdm_amc_read(test_data("cmu/07_01.amc"), &s, &m, &err) == GPDM_OK, "%s", err.msg)) {
        gpdm_skel_free(&s);
        return;
    }
    /* frame 1 root as in the file */
    const double root1[6] = {8.87208, 15.7511, -31.7081, 5.5217, 4.9122, 3.70117};
    for (int i = 0; i < 6; i++) CHECK(m.data[i] == root1[i], "07_01 frame 1 root[%d] = %.17g", i, m.data[i]);
    int ltib = gpdm_skel_find(&s, "ltibia");
    CHECK(ltib > 0 && m.data[s.joints[ltib].chan_first] == -1.90833e-014, "07_01 frame 1 ltibia");
    int lfoot_j = gpdm_skel_find(&s, "lfoot");
    CHECK(lfoot_j > 0 && m.data[s.joints[lfoot_j].chan_first + 1] == -5.77693, "07_01 frame 1 lfoot rz");

    double h = gpdm_skel_height(&s) * M_PER_UNIT;
    CHECK(h > 1.5 && h < 1.9, "07 skeleton height %.3f m, want 1.5-1.9", h);

    int nj = s.njoints;
    double *pos = malloc((size_t)nj * 3 * sizeof *pos);
    int lf = gpdm_skel_find(&s, "lfoot"), rf = gpdm_skel_find(&s, "rfoot");
    int lt = gpdm_skel_find(&s, "ltoes_end"), lfe = gpdm_skel_find(&s, "lfemur"), rfe = gpdm_skel_find(&s, "rfemur");
    double lo_min = 1e9, lo_max = -1e9, hip_min = 1e9, hip_max = -1e9, side = 0, toe = 0;
    double r0[3] = {0, 0, 0}, r1[3] = {0, 0, 0};
    for (int f = 0; f < m.nframes; f++) {
        gpdm_skel_fk(&s, m.data + (size_t)f * 62, pos, NULL);
        double lo = 1e9;
        for (int j = 0; j < nj; j++) lo = fmin(lo, pos[3 * j + 1]);
        lo *= M_PER_UNIT;
        lo_min = fmin(lo_min, lo);
        lo_max = fmax(lo_max, lo);
        double hip = pos[1] * M_PER_UNIT;
        hip_min = fmin(hip_min, hip);
        hip_max = fmax(hip_max, hip);
        if (f == 0) memcpy(r0, pos, sizeof r0);
        if (f == m.nframes - 1) memcpy(r1, pos, sizeof r1);
    }
    /* walking direction (horizontal), and left = up x forward */
    double fw[3] = {r1[0] - r0[0], 0, r1[2] - r0[2]};
    double fl = sqrt(fw[0] * fw[0] + fw[2] * fw[2]) * M_PER_UNIT;
    CHECK(fl > 3.0 && fl < 4.2, "07_01 walks %.2f m, want about 3.6", fl);
    double left[3] = {fw[2], 0, -fw[0]}; /* (0,1,0) x fw */
    for (int f = 0; f < m.nframes; f++) {
        gpdm_skel_fk(&s, m.data + (size_t)f * 62, pos, NULL);
        for (int i = 0; i < 3; i += 2) {
            side += (pos[3 * lfe + i] - pos[3 * rfe + i]) * left[i];
            side += (pos[3 * lf + i] - pos[3 * rf + i]) * left[i];
            toe += (pos[3 * lt + i] - pos[3 * lf + i]) * fw[i];
        }
    }
    printf("07_01: lowest joint %.3f..%.3f m, root %.3f..%.3f m, height %.3f m, walked %.2f m\n", lo_min,
           lo_max, hip_min, hip_max, h, fl);
    CHECK(lo_min > -0.02 && lo_max < 0.08, "07_01 lowest joint %.3f..%.3f m, want near the floor", lo_min, lo_max);
    CHECK(hip_min > 0.8 && hip_max < 1.0, "07_01 root height %.3f..%.3f m, want 0.8-1.0", hip_min, hip_max);
    CHECK(side > 0, "07_01 left hip/foot not on the walker's left (%g)", side);
    CHECK(toe > 0, "07_01 left toes do not point along the walk (%g)", toe);
    free(pos);
    gpdm_motion_free(&m);
    gpdm_skel_free(&s);
}

int main(void)
{
    test_require_data();
    const char *subjects[] = {"07", "10", "16", "124"};
    for (int i = 0; i < 4; i++) check_asf(subjects[i]);

    const char *tmp = test_tmpdir();
    struct {
        const char *subject, *clip;
        int frames;
    } clips[] = {{"07", "07_01", 316}, {"07", "07_02", 329}, {"07", "07_05", 517}, {"10", "10_01", 801},
                 {"10", "10_03", 362}, {"124", "124_01", 643}, {"16", "16_01", 322}, {"16", "16_05", 295}};
    for (size_t i = 0; i < sizeof clips / sizeof clips[0]; i++)
        check_amc(clips[i].subject, clips[i].clip, clips[i].frames, tmp);
    check_fk();
    return test_summary();
}
