/* test_asf_amc_bad: malformed ASF and AMC files (made by editing the real CMU text) must
 * fail with the right status and a one-line "PATH:LINE: what" message naming the right
 * line, leave the output zeroed, never crash and never leak (run under ASan too);
 * truncations at many offsets either parse or fail cleanly; CRLF parses the same; the AMC
 * writer refuses bad motions and never leaves partial files. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "test_util.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

static const char *tmp;
static char *asf07, *amc07;       /* raw text of 07.asf and 07_01.amc (LF) */
static size_t asf07_len, amc07_len;
static gpdm_skel skel07;          /* parsed 07.asf */
static int ncase;

/* ---- text editing ------------------------------------------------------------------- */

typedef struct buf {
    char *s;
    size_t n;
} buf;

static buf dup_text(const char *s, size_t n)
{
    buf b = {malloc(n + 1), n};
    memcpy(b.s, s, n);
    b.s[n] = '\0';
    return b;
}

/* 1-based line of byte offset off. */
static int line_of(const char *s, size_t off)
{
    int l = 1;
    for (size_t i = 0; i < off; i++) l += s[i] == '\n';
    return l;
}

/* Offset of the n-th (1-based) occurrence of needle, or -1. */
static long find_nth(const char *s, const char *needle, int n)
{
    const char *p = s;
    for (int k = 0; k < n; k++) {
        const char *h = strstr(p, needle);
        if (!h) return -1;
        if (k == n - 1) return (long)(h - s);
        p = h + 1;
    }
    return -1;
}

/* Replaces the n-th occurrence of old with new; returns the line of the edit (0 if the
 * text is not there: the test then fails loudly). */
static int replace_nth(buf *b, const char *old, const char *new, int n)
{
    long at = find_nth(b->s, old, n);
    if (!CHECK(at >= 0, "test setup: '%s' (#%d) not in the text", old, n)) return 0;
    size_t lo = strlen(old), ln = strlen(new);
    char *s = malloc(b->n - lo + ln + 1);
    memcpy(s, b->s, (size_t)at);
    memcpy(s + at, new, ln);
    memcpy(s + at + ln, b->s + at + lo, b->n - (size_t)at - lo + 1);
    free(b->s);
    b->s = s;
    b->n = b->n - lo + ln;
    return line_of(b->s, (size_t)at);
}

static int replace1(buf *b, const char *old, const char *new) { return replace_nth(b, old, new, 1); }

static buf to_crlf(const char *s, size_t n)
{
    buf b = {malloc(2 * n + 1), 0};
    for (size_t i = 0; i < n; i++) {
        if (s[i] == '\n') b.s[b.n++] = '\r';
        b.s[b.n++] = s[i];
    }
    b.s[b.n] = '\0';
    return b;
}

static const char *write_case(const char *ext, const char *text, size_t n)
{
    static char path[8][512];
    static int slot;
    char *p = path[slot++ % 8];
    snprintf(p, 512, "%s/case%03d.%s", tmp, ++ncase, ext);
    if (test_write_file(p, text, n) != 0) {
        fprintf(stderr, "cannot write %s\n", p);
        exit(1);
    }
    return p;
}

/* ---- checks of a failed call ---------------------------------------------------------- */

/* Message starts with "path:"; then, when line >= 0, "LINE:" (exactly line if > 0, any
 * number if 0); single line. */
static void check_msg(const char *what, const gpdm_err *err, const char *path, int line)
{
    size_t pl = strlen(path);
    const char *m = err->msg;
    CHECK(strncmp(m, path, pl) == 0 && m[pl] == ':', "%s: message does not start with the path: %s", what, m);
    CHECK(!strchr(m, '\n') && !strchr(m, '\r'), "%s: message is not one line: %s", what, m);
    if (line < 0 || strncmp(m, path, pl) != 0) return;
    char *e;
    long got = strtol(m + pl + 1, &e, 10);
    if (!CHECK(e != m + pl + 1 && *e == ':', "%s: no ':LINE:' after the path: %s", what, m)) return;
    if (line > 0) CHECK(got == line, "%s: reported line %ld, want %d: %s", what, got, line, m);
}

static int skel_zero(const gpdm_skel *s)
{
    return s->njoints == 0 && s->joints == NULL && s->nchan == 0;
}

/* ASF text must fail with status `want` at line `line` (see check_msg); msg must contain
 * `needle` if given. */
static void asf_bad(const char *what, const char *text, size_t n, int want, int line, const char *needle)
{
    const char *path = write_case("asf", text, n);
    gpdm_skel s;
    gpdm_err err;
    gpdm_err_clear(&err);
    memset(&s, 0x5a, sizeof s);
    int st = gpdm_asf_read(path, &s, &err);
    CHECK(st == want, "%s: status %d (%s), want %d: %s", what, st, gpdm_strerror(st), want, err.msg);
    CHECK(err.code == st, "%s: err.code %d", what, err.code);
    if (getenv("GPDM_TEST_VERBOSE")) printf("%-36s %s\n", what, err.msg);
    if (st != GPDM_OK) CHECK(skel_zero(&s), "%s: output not zeroed", what);
    if (st != GPDM_OK) check_msg(what, &err, path, line);
    if (needle) CHECK(strstr(err.msg, needle) != NULL, "%s: message lacks '%s': %s", what, needle, err.msg);
    if (st == GPDM_OK) gpdm_skel_free(&s);
}

static void asf_bad_buf(const char *what, buf *b, int want, int line, const char *needle)
{
    asf_bad(what, b->s, b->n, want, line, needle);
    free(b->s);
    b->s = NULL;
}

static void amc_bad(const char *what, const gpdm_skel *sk, const char *text, size_t n, int want, int line,
                    const char *needle)
{
    const char *path = write_case("amc", text, n);
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    memset(&m, 0x5a, sizeof m);
    int st = gpdm_amc_read(path, sk, &m, &err);
    CHECK(st == want, "%s: status %d (%s), want %d: %s", what, st, gpdm_strerror(st), want, err.msg);
    if (getenv("GPDM_TEST_VERBOSE")) printf("%-36s %s\n", what, err.msg);
    if (st != GPDM_OK) CHECK(m.nframes == 0 && m.data == NULL && m.nchan == 0, "%s: output not zeroed", what);
    if (st != GPDM_OK) check_msg(what, &err, path, line);
    if (needle) CHECK(strstr(err.msg, needle) != NULL, "%s: message lacks '%s': %s", what, needle, err.msg);
    if (st == GPDM_OK) gpdm_motion_free(&m);
}

static void amc_bad_buf(const char *what, buf *b, int want, int line, const char *needle)
{
    amc_bad(what, &skel07, b->s, b->n, want, line, needle);
    free(b->s);
    b->s = NULL;
}

/* ---- ASF cases ------------------------------------------------------------------------ */

static void asf_cases(void)
{
    buf b;
    int ln;
    const int nlines = line_of(asf07, asf07_len) - 1; /* file ends in '\n' */

    asf_bad("empty", "", 0, GPDM_ERR_PARSE, 1, "empty");
    asf_bad("blank", "  \n\n \n", 6, GPDM_ERR_PARSE, 1, NULL);
    asf_bad("comments only", "# x\n# y\n", 8, GPDM_ERR_PARSE, 2, ":root");
    asf_bad("binary junk", "\x7f" "ELF\x02\x01\x01\0\0\0junk", 14, GPDM_ERR_PARSE, 1, NULL);
    {
        char path[600];
        snprintf(path, sizeof path, "%s/does-not-exist.asf", tmp);
        gpdm_skel s;
        gpdm_err err;
        gpdm_err_clear(&err);
        CHECK(gpdm_asf_read(path, &s, &err) == GPDM_ERR_IO && skel_zero(&s), "missing file: %s", err.msg);
        check_msg("missing file", &err, path, -1);
    }

    /* truncated: no :bonedata, no :hierarchy, inside a bone, inside the hierarchy */
    long at = find_nth(asf07, ":bonedata", 1);
    asf_bad("no bonedata", asf07, (size_t)at, GPDM_ERR_PARSE, line_of(asf07, (size_t)at) - 1, ":bonedata");
    at = find_nth(asf07, ":hierarchy", 1);
    asf_bad("no hierarchy", asf07, (size_t)at, GPDM_ERR_PARSE, line_of(asf07, (size_t)at) - 1, ":hierarchy");
    at = find_nth(asf07, "     name lfemur", 1);
    asf_bad("open begin", asf07, (size_t)at, GPDM_ERR_PARSE, line_of(asf07, (size_t)at) - 1, "begin");
    at = find_nth(asf07, "    rhand rfingers", 1);
    asf_bad("open hierarchy", asf07, (size_t)at, GPDM_ERR_PARSE, line_of(asf07, (size_t)at) - 1, "end");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "  end\n:hierarchy", ":hierarchy"); /* last bone loses its end */
    asf_bad_buf("section inside begin", &b, GPDM_ERR_PARSE, ln, "begin");

    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, ":documentation", ":documentatio");
    asf_bad_buf("unknown section", &b, GPDM_ERR_PARSE, ln, "unknown section");

    /* numbers */
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "length 6.92462", "length abc");
    asf_bad_buf("abc length", &b, GPDM_ERR_PARSE, ln, "bad number 'abc'");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "direction 0.34202 -0.939693 0", "direction 0.34202 nan 0");
    asf_bad_buf("nan direction", &b, GPDM_ERR_PARSE, ln, "nan");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "axis 0 0 20", "axis 0 1e999 20");
    asf_bad_buf("1e999 axis", &b, GPDM_ERR_PARSE, ln, "1e999");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "position 0 0 0", "position 0 inf 0");
    asf_bad_buf("inf position", &b, GPDM_ERR_PARSE, ln, "inf");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "(-160.0 20.0)", "(-160.0 nan)");
    asf_bad_buf("nan limit", &b, GPDM_ERR_PARSE, ln, "nan");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "(-70.0 70.0)", "(-70.0 7x)");
    asf_bad_buf("bad limit on a continuation line", &b, GPDM_ERR_PARSE, ln, "7x");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "direction 0.34202 -0.939693 0", "direction 0.34202 -0.939693");
    asf_bad_buf("2-value direction", &b, GPDM_ERR_PARSE, ln, "found 2");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "length 6.92462", "length 6.92462 1");
    asf_bad_buf("2-value length", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "axis 0 0 20", "axis 0 20");
    asf_bad_buf("2-angle axis", &b, GPDM_ERR_PARSE, ln, "3 angles");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "position 0 0 0", "position 0 0");
    asf_bad_buf("2-value position", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "id 2 ", "id 2.5 ");
    asf_bad_buf("bad id", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "(-160.0 20.0)", "(-160.0 20.0 5)");
    asf_bad_buf("3-value limit", &b, GPDM_ERR_PARSE, ln, NULL);

    /* geometry */
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "direction 0.34202 -0.939693 0", "direction 0 0 0");
    asf_bad_buf("zero direction", &b, GPDM_ERR_PARSE, ln, "zero length");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "length 6.92462", "length -6.92462");
    asf_bad_buf("negative length", &b, GPDM_ERR_PARSE, ln, "negative");

    /* dof and limits */
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "dof rx ry rz", "dof rx rw rz");
    asf_bad_buf("unknown dof", &b, GPDM_ERR_PARSE, ln, "'rw'");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "dof rx ry rz", "dof rx ry rz l");
    asf_bad_buf("dof l", &b, GPDM_ERR_UNSUPPORTED, ln, "unsupported dof");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "dof rx ry rz", "dof rx ry rx");
    asf_bad_buf("dof twice", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "limits (-160.0 20.0)\n           (-70.0 70.0)\n", "limits (-160.0 20.0)\n");
    asf_bad_buf("2 limits for 3 dof", &b, GPDM_ERR_PARSE, ln, "limits");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "    limits (-10.0 170.0)", "    limits (-10.0 170.0) (0 1)");
    asf_bad_buf("2 limits for 1 dof", &b, GPDM_ERR_PARSE, ln, "limits");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "axis 0 0 20  XYZ", "axis 0 0 20  XYY");
    asf_bad_buf("bad axis order", &b, GPDM_ERR_PARSE, ln, "axis order");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "axis XYZ", "axis XZ");
    asf_bad_buf("bad root axis order", &b, GPDM_ERR_PARSE, ln, "axis order");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "order TX TY TZ RX RY RZ", "order TX TY TZ RX RY RQ");
    asf_bad_buf("bad root order", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "     id 3 \n", "     frob 3 \n");
    asf_bad_buf("unknown bone keyword", &b, GPDM_ERR_PARSE, ln, "frob");

    /* names */
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "name ltibia", "name lfemur");
    asf_bad_buf("duplicate bone", &b, GPDM_ERR_PARSE, ln, "duplicate");
    {
        char longname[80], rep[100];
        memset(longname, 'b', 64);
        longname[64] = '\0';
        snprintf(rep, sizeof rep, "name %s", longname);
        b = dup_text(asf07, asf07_len);
        ln = replace1(&b, "name lhipjoint", rep);
        asf_bad_buf("64-char name", &b, GPDM_ERR_PARSE, ln, "too long");
        /* 63 characters is allowed for a bone with children (lhipjoint) */
        longname[63] = '\0';
        char rep2[100];
        snprintf(rep, sizeof rep, "name %s", longname);
        snprintf(rep2, sizeof rep2, "root %s rhipjoint", longname);
        b = dup_text(asf07, asf07_len);
        replace1(&b, "name lhipjoint", rep);
        replace1(&b, "root lhipjoint rhipjoint", rep2);
        snprintf(rep2, sizeof rep2, "    %s lfemur", longname);
        replace1(&b, "    lhipjoint lfemur", rep2);
        asf_bad_buf("63-char name parses", &b, GPDM_OK, 0, NULL);
    }

    /* hierarchy */
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "lfemur ltibia", "lfemur lxibia");
    asf_bad_buf("unknown bone in hierarchy", &b, GPDM_ERR_PARSE, ln, "'lxibia'");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "    lfemur ltibia", "    lxemur ltibia");
    asf_bad_buf("unknown parent in hierarchy", &b, GPDM_ERR_PARSE, ln, "'lxemur'");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "    rhand rfingers\n", "    rhand rfingers\n    rfemur ltibia\n") + 1;
    asf_bad_buf("two parents", &b, GPDM_ERR_PARSE, ln, "two parents");
    b = dup_text(asf07, asf07_len);
    replace1(&b, "    lhipjoint lfemur", "    ltoes lfemur"); /* lfemur ltibia lfoot ltoes lfemur */
    ln = line_of(b.s, (size_t)find_nth(b.s, "    lfoot ltoes", 1));
    asf_bad_buf("cycle", &b, GPDM_ERR_PARSE, ln, "cycle");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "    lfoot ltoes", "    lfoot lfoot");
    asf_bad_buf("self parent", &b, GPDM_ERR_PARSE, ln, "cycle");
    b = dup_text(asf07, asf07_len);
    replace1(&b, "root lhipjoint rhipjoint lowerback", "root lhipjoint lowerback");
    ln = line_of(b.s, (size_t)find_nth(b.s, "name rhipjoint", 1));
    asf_bad_buf("unreachable bone", &b, GPDM_ERR_PARSE, ln, "not reachable");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "    rhand rfingers\n", "    rhand rfingers\n    rfingers root\n") + 1;
    asf_bad_buf("root as a child", &b, GPDM_ERR_PARSE, ln, NULL);

    /* junk */
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "     id 3 \n", "     id 3 \n\xff\xfe\x80junk\x01\n") + 1;
    asf_bad_buf("non-UTF-8 line", &b, GPDM_ERR_PARSE, ln, "UTF-8");
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "VICON BodyBuilder", "VICON Body\xc3\x28uilder");
    asf_bad_buf("bad UTF-8 in documentation", &b, GPDM_ERR_PARSE, ln, "UTF-8");
    b = dup_text(asf07, asf07_len);
    replace1(&b, "VICON BodyBuilder", "VICON Bodyb\xc3\xbc" "ilder"); /* valid UTF-8 */
    asf_bad_buf("UTF-8 documentation parses", &b, GPDM_OK, 0, NULL);
    b = dup_text(asf07, asf07_len);
    ln = replace1(&b, "     id 3 \n", "     id 3 \n\x01\x02\x03\n") + 1;
    asf_bad_buf("control chars", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(asf07, asf07_len);
    ln = line_of(b.s, (size_t)find_nth(b.s, "name rtibia", 1));
    b.s[find_nth(b.s, "name rtibia", 1) + 2] = '\0'; /* NUL inside */
    asf_bad_buf("NUL byte", &b, GPDM_ERR_PARSE, ln, "NUL");

    /* 1 MB lines: one in the documentation parses, one in a bone fails cleanly */
    {
        size_t big = 1 << 20;
        char *line = malloc(big + 32);
        memset(line, 'x', big);
        memcpy(line, "   ", 3);
        line[big] = '\n';
        line[big + 1] = '\0';
        b = dup_text(asf07, asf07_len);
        replace1(&b, "   VICON BodyBuilder", line);
        asf_bad_buf("1 MB documentation line parses", &b, GPDM_OK, 0, NULL);
        for (size_t i = 0; i + 2 < big; i += 2) memcpy(line + i, "1 ", 2);
        memcpy(line, "direction ", 10);
        line[big] = '\0';
        b = dup_text(asf07, asf07_len);
        ln = replace1(&b, "direction 0.34202 -0.939693 0", line);
        asf_bad_buf("1 MB direction line", &b, GPDM_ERR_PARSE, ln, "direction");
        memset(line, 'n', big);
        memcpy(line, "name ", 5);
        b = dup_text(asf07, asf07_len);
        ln = replace1(&b, "name lfemur", line);
        asf_bad_buf("1 MB name", &b, GPDM_ERR_PARSE, ln, "too long");
        free(line);
    }

    /* CRLF: parses to the very same skeleton */
    {
        buf c = to_crlf(asf07, asf07_len);
        const char *path = write_case("asf", c.s, c.n);
        gpdm_skel s;
        gpdm_err err;
        gpdm_err_clear(&err);
        if (CHECK(gpdm_asf_read(path, &s, &err) == GPDM_OK, "CRLF ASF: %s", err.msg)) {
            CHECK(s.njoints == skel07.njoints && s.nchan == skel07.nchan &&
                      memcmp(s.joints, skel07.joints, (size_t)s.njoints * sizeof *s.joints) == 0,
                  "CRLF ASF differs from LF");
            gpdm_skel_free(&s);
        }
        free(c.s);
    }

    /* radians: axis angles and rotation limits are converted to degrees */
    {
        b = dup_text(asf07, asf07_len);
        replace1(&b, "angle deg", "angle rad");
        replace1(&b, "axis 0 0 20  XYZ", "axis 0 0 0.5  XYZ");
        const char *path = write_case("asf", b.s, b.n);
        gpdm_skel s;
        gpdm_err err;
        gpdm_err_clear(&err);
        if (CHECK(gpdm_asf_read(path, &s, &err) == GPDM_OK, "radian ASF: %s", err.msg)) {
            int f = gpdm_skel_find(&s, "lfemur");
            CHECK(s.angles_in_degrees == 0, "radians flagged");
            if (CHECK(f > 0, "lfemur")) {
                CHECK_CLOSE(s.joints[f].axis_deg[2], 0.5 * 180 / M_PI, 1e-14, 0, "rad axis");
                CHECK_CLOSE(s.joints[f].limits[0][0], -160.0 * 180 / M_PI, 1e-14, 0, "rad limit");
            }
            gpdm_skel_free(&s);
        }
        free(b.s);
    }

    /* dof in any order and subset, and Acclaim's unbounded "(-inf inf)" limits */
    {
        b = dup_text(asf07, asf07_len);
        replace1(&b, "dof rx ry rz\n    limits (-160.0 20.0)", "dof rz tx ry\n    limits (-inf inf)");
        const char *path = write_case("asf", b.s, b.n);
        gpdm_skel s;
        gpdm_err err;
        gpdm_err_clear(&err);
        if (CHECK(gpdm_asf_read(path, &s, &err) == GPDM_OK, "dof rz tx ry: %s", err.msg)) {
            int f = gpdm_skel_find(&s, "lfemur");
            if (CHECK(f > 0, "lfemur")) {
                const gpdm_joint *j = &s.joints[f];
                CHECK(j->nchan == 3 && j->chan[0] == GPDM_CH_RZ && j->chan[1] == GPDM_CH_TX &&
                          j->chan[2] == GPDM_CH_RY, "dof order kept");
                CHECK(j->limits[0][0] == -HUGE_VAL && j->limits[0][1] == HUGE_VAL && j->limits[1][0] == -70,
                      "inf limits");
            }
            gpdm_skel_free(&s);
        }
        free(b.s);
    }

    /* truncation at every 97th byte: parses or fails cleanly, never crashes */
    int ok = 0, failed = 0;
    for (size_t off = 0; off < asf07_len; off += 97) {
        const char *path = write_case("asf", asf07, off);
        gpdm_skel s;
        gpdm_err err;
        gpdm_err_clear(&err);
        int st = gpdm_asf_read(path, &s, &err);
        if (st == GPDM_OK) {
            ok++;
            gpdm_skel_free(&s);
        } else {
            failed++;
            CHECK(st == GPDM_ERR_PARSE && skel_zero(&s), "truncated at %zu: status %d", off, st);
            check_msg("truncated ASF", &err, path, 0);
        }
        unlink(path);
    }
    CHECK(failed > 60, "truncated ASFs: %d parsed, %d failed", ok, failed);
    printf("ASF truncations: %d parsed, %d failed cleanly (file of %d lines)\n", ok, failed, nlines);
}

/* ---- AMC cases ------------------------------------------------------------------------ */

static void amc_cases(void)
{
    buf b;
    int ln;
    /* the first 2 frames of 07_01 (header 3 lines, then 30 lines a frame) */
    long f3 = find_nth(amc07, "\n3\n", 1) + 1;
    const char *two = amc07;
    size_t two_n = (size_t)f3;

    amc_bad("empty", &skel07, "", 0, GPDM_ERR_PARSE, 1, NULL);
    amc_bad("header only", &skel07, amc07, (size_t)(find_nth(amc07, "\n1\n", 1) + 1), GPDM_ERR_PARSE, 3,
            "no frames");
    amc_bad("binary junk", &skel07, "1\nroot \0\0\xff", 10, GPDM_ERR_PARSE, 2, NULL);
    amc_bad("two frames parse", &skel07, two, two_n, GPDM_OK, 0, NULL);

    b = dup_text(two, two_n);
    ln = replace1(&b, "\n2\n", "\nx\n") + 1;
    amc_bad_buf("frame number x", &b, GPDM_ERR_PARSE, ln, "'x'");
    b = dup_text(two, two_n);
    ln = replace1(&b, "\n2\n", "\n2.0\n") + 1;
    amc_bad_buf("frame number 2.0", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(two, two_n);
    ln = replace1(&b, "\n2\n", "\n3\n") + 1;
    amc_bad_buf("frame 3 after 1", &b, GPDM_ERR_PARSE, ln, "frame");
    b = dup_text(two, two_n);
    ln = replace1(&b, "\n2\n", "\n1\n") + 1;
    amc_bad_buf("frame 1 twice", &b, GPDM_ERR_PARSE, ln, "frame");

    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014", "rtibia nan");
    amc_bad_buf("nan value", &b, GPDM_ERR_PARSE, ln, "nan");
    b = dup_text(two, two_n);
    ln = replace1(&b, "root 8.87208", "root 1e999");
    amc_bad_buf("1e999 value", &b, GPDM_ERR_PARSE, ln, "1e999");
    b = dup_text(two, two_n);
    ln = replace1(&b, "lowerback -6.36782", "lowerback abc");
    amc_bad_buf("abc value", &b, GPDM_ERR_PARSE, ln, "abc");
    b = dup_text(two, two_n);
    ln = replace1(&b, "rfemur -38.858 0.527314 17.3997", "rfemur -38.858 0.527314");
    amc_bad_buf("dropped value", &b, GPDM_ERR_MISMATCH, ln, "rfemur");
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014", "rtibia 30.0014 1");
    amc_bad_buf("extra value", &b, GPDM_ERR_MISMATCH, ln, "rtibia");
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014", "rtibia");
    amc_bad_buf("no values", &b, GPDM_ERR_PARSE, ln, "rtibia");
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014\n", "rtibia 30.0014\nrtibia 30.0014\n") + 1;
    amc_bad_buf("duplicated bone", &b, GPDM_ERR_PARSE, ln, "twice");
    {
        b = dup_text(two, two_n);
        long at2 = find_nth(b.s, "\n2\n", 1) + 1;
        long rt = find_nth(b.s + at2, "rtibia ", 1) + at2;
        long eol = (long)(strchr(b.s + rt, '\n') - b.s) + 1;
        memmove(b.s + rt, b.s + eol, b.n - (size_t)eol + 1);
        b.n -= (size_t)(eol - rt);
        amc_bad_buf("missing bone", &b, GPDM_ERR_PARSE, line_of(amc07, (size_t)at2), "rtibia");
        /* missing in the last frame: reported at that frame's number line too */
        size_t cut = two_n - 1; /* drop frame 2's last line */
        while (cut > 0 && two[cut - 1] != '\n') cut--;
        b = dup_text(two, cut);
        amc_bad_buf("missing bone in last frame", &b, GPDM_ERR_PARSE, line_of(amc07, (size_t)at2), "ltoes");
    }
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014", "rtibiaX 30.0014");
    amc_bad_buf("unknown bone", &b, GPDM_ERR_MISMATCH, ln, "is not in skeleton");
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014", "lhipjoint 30.0014");
    amc_bad_buf("bone without dof", &b, GPDM_ERR_MISMATCH, ln, "lhipjoint");
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014", "ltoes_end 30.0014");
    amc_bad_buf("end site named", &b, GPDM_ERR_MISMATCH, ln, "is not in skeleton");
    b = dup_text(two, two_n);
    ln = replace1(&b, ":DEGREES\n1\n", ":DEGREES\nroot 1 2 3 4 5 6\n1\n") + 1;
    amc_bad_buf("bone before the first frame", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(two, two_n);
    ln = replace1(&b, "\n2\n", "\n:DEGREES\n2\n") + 1;
    amc_bad_buf("keyword after the frames", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(two, two_n);
    ln = replace1(&b, ":DEGREES", ":DEGREEZ");
    amc_bad_buf("unknown keyword", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014\n", "rtibia 30.0014\n\xff\xfe\n") + 1;
    amc_bad_buf("junk line", &b, GPDM_ERR_PARSE, ln, NULL);
    b = dup_text(two, two_n);
    ln = replace1(&b, "rtibia 30.0014", "rt\xc3ibia 30.0014");
    amc_bad_buf("junk bone name", &b, GPDM_ERR_MISMATCH, ln, NULL);

    /* 1 MB lines: a comment is fine, a bone line of 500k values fails cleanly */
    {
        size_t big = 1 << 20;
        char *line = malloc(big + 8);
        memset(line, 'c', big);
        line[0] = '#';
        line[big] = '\0';
        b = dup_text(two, two_n);
        replace1(&b, "#!OML", line);
        amc_bad_buf("1 MB comment parses", &b, GPDM_OK, 0, NULL);
        for (size_t i = 0; i + 2 <= big; i += 2) memcpy(line + i, "1 ", 2);
        memcpy(line, "rtibia ", 7);
        line[big - 1] = '1';
        b = dup_text(two, two_n);
        ln = replace1(&b, "rtibia 30.0014", line);
        amc_bad_buf("1 MB bone line", &b, GPDM_ERR_MISMATCH, ln, "rtibia");
        free(line);
    }

    /* the skeleton lacks a bone the AMC has */
    {
        buf a = dup_text(asf07, asf07_len);
        long s0 = find_nth(a.s, "  begin\n     id 10 \n", 1);
        long s1 = find_nth(a.s, "  begin\n     id 11 \n", 1);
        CHECK(s0 > 0 && s1 > s0, "test setup: rtoes block");
        memmove(a.s + s0, a.s + s1, a.n - (size_t)s1 + 1);
        a.n -= (size_t)(s1 - s0);
        replace1(&a, "    rfoot rtoes\n", "");
        const char *apath = write_case("asf", a.s, a.n);
        gpdm_skel s;
        gpdm_err err;
        gpdm_err_clear(&err);
        if (CHECK(gpdm_asf_read(apath, &s, &err) == GPDM_OK, "ASF without rtoes: %s", err.msg)) {
            CHECK(s.nchan == 61 && gpdm_skel_find(&s, "rfoot_end") > 0, "ASF without rtoes: shape");
            char want[600];
            snprintf(want, sizeof want, "bone 'rtoes' is not in skeleton %s", apath);
            amc_bad("AMC vs ASF lacking rtoes", &s, amc07, amc07_len, GPDM_ERR_MISMATCH,
                    line_of(amc07, (size_t)find_nth(amc07, "\nrtoes ", 1) + 1), want);
            gpdm_skel_free(&s);
        }
        free(a.s);
    }

    /* CRLF gives the same numbers; :RADIANS converts rotations only */
    {
        buf c = to_crlf(two, two_n);
        const char *p1 = write_case("amc", two, two_n), *p2 = write_case("amc", c.s, c.n);
        gpdm_motion m1, m2;
        gpdm_err err;
        gpdm_err_clear(&err);
        int s1 = gpdm_amc_read(p1, &skel07, &m1, &err), s2 = gpdm_amc_read(p2, &skel07, &m2, &err);
        if (CHECK(s1 == GPDM_OK && s2 == GPDM_OK, "CRLF AMC: %s", err.msg)) {
            CHECK(m1.nframes == 2 && m2.nframes == 2 && memcmp(m1.data, m2.data, 2 * 62 * sizeof(double)) == 0,
                  "CRLF AMC differs");
            buf r = dup_text(two, two_n);
            replace1(&r, ":DEGREES", ":RADIANS");
            const char *p3 = write_case("amc", r.s, r.n);
            gpdm_motion m3;
            if (CHECK(gpdm_amc_read(p3, &skel07, &m3, &err) == GPDM_OK, "radian AMC: %s", err.msg)) {
                CHECK(m3.data[0] == m1.data[0] && m3.data[2] == m1.data[2], "radians: translation kept");
                CHECK_CLOSE(m3.data[3], m1.data[3] * 180 / M_PI, 1e-15, 0, "radians: root rx");
                CHECK_CLOSE(m3.data[62 + 61], m1.data[62 + 61] * 180 / M_PI, 1e-15, 0, "radians: last channel");
                gpdm_motion_free(&m3);
            }
            free(r.s);
        }
        gpdm_motion_free(&m1);
        gpdm_motion_free(&m2);
        free(c.s);
    }

    /* truncation of the first 20 KB at every 97th byte */
    int ok = 0, failed = 0;
    size_t lim = amc07_len < 20000 ? amc07_len : 20000;
    for (size_t off = 0; off < lim; off += 97) {
        const char *path = write_case("amc", amc07, off);
        gpdm_motion m;
        gpdm_err err;
        gpdm_err_clear(&err);
        int st = gpdm_amc_read(path, &skel07, &m, &err);
        if (st == GPDM_OK) {
            ok++;
            CHECK(m.nframes >= 1 && m.nframes <= 25, "truncated AMC at %zu: %d frames", off, m.nframes);
            gpdm_motion_free(&m);
        } else {
            failed++;
            CHECK((st == GPDM_ERR_PARSE || st == GPDM_ERR_MISMATCH) && m.data == NULL && m.nframes == 0,
                  "truncated AMC at %zu: status %d", off, st);
            check_msg("truncated AMC", &err, path, 0);
        }
        unlink(path);
    }
    CHECK(failed > 150, "truncated AMCs: %d parsed, %d failed", ok, failed);
    printf("AMC truncations: %d parsed, %d failed cleanly\n", ok, failed);
}

/* ---- writer refusals ------------------------------------------------------------------ */

static void write_cases(void)
{
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    const char *p = write_case("amc", amc07, amc07_len);
    if (!CHECK(gpdm_amc_read(p, &skel07, &m, &err) == GPDM_OK, "07_01: %s", err.msg)) return;

    char path[600];
    snprintf(path, sizeof path, "%s/no/such/dir/out.amc", tmp);
    gpdm_err_clear(&err);
    int st = gpdm_amc_write(path, &skel07, &m, &err);
    CHECK(st == GPDM_ERR_IO, "write into a missing folder: status %d: %s", st, err.msg);
    CHECK(strncmp(err.msg, path, strlen(path)) == 0 && !strchr(err.msg, '\n'), "missing folder message: %s",
          err.msg);
    struct stat sb;
    char dir[600];
    snprintf(dir, sizeof dir, "%s/no", tmp);
    CHECK(stat(path, &sb) != 0 && stat(dir, &sb) != 0, "write into a missing folder left something");

    /* a good file, then refused writes leave it as it was */
    snprintf(path, sizeof path, "%s/keep.amc", tmp);
    gpdm_err_clear(&err);
    CHECK(gpdm_amc_write(path, &skel07, &m, &err) == GPDM_OK, "write keep.amc: %s", err.msg);
    size_t n0, n1;
    char *before = test_read_file(path, &n0);

    double saved = m.data[100 * 62 + 7];
    m.data[100 * 62 + 7] = NAN;
    gpdm_err_clear(&err);
    st = gpdm_amc_write(path, &skel07, &m, &err);
    CHECK(st == GPDM_ERR_NUMERIC, "NaN write: status %d: %s", st, err.msg);
    CHECK(strstr(err.msg, "frame 101") != NULL, "NaN write message names the frame: %s", err.msg);
    m.data[100 * 62 + 7] = INFINITY;
    gpdm_err_clear(&err);
    CHECK(gpdm_amc_write(path, &skel07, &m, &err) == GPDM_ERR_NUMERIC, "Inf write: %s", err.msg);
    m.data[100 * 62 + 7] = saved;

    gpdm_motion bad = m;
    bad.nchan = 61;
    gpdm_err_clear(&err);
    st = gpdm_amc_write(path, &skel07, &bad, &err);
    CHECK(st == GPDM_ERR_MISMATCH, "nchan 61 write: status %d: %s", st, err.msg);
    CHECK(strncmp(err.msg, path, strlen(path)) == 0, "nchan message: %s", err.msg);
    bad.nframes = 0;
    bad.nchan = 62;
    gpdm_err_clear(&err);
    CHECK(gpdm_amc_write(path, &skel07, &bad, &err) == GPDM_ERR_INVALID, "0-frame write: %s", err.msg);

    char *after = test_read_file(path, &n1);
    CHECK(before && after && n0 == n1 && memcmp(before, after, n0) == 0, "refused writes changed keep.amc");
    free(before);
    free(after);
    /* no temp files left beside it */
    char tmpname[700];
    snprintf(tmpname, sizeof tmpname, "%s.tmp.%ld", path, (long)getpid());
    CHECK(stat(tmpname, &sb) != 0, "temp file left: %s", tmpname);
    gpdm_motion_free(&m);
}

int main(void)
{
    test_require_data();
    tmp = test_tmpdir();
    asf07 = test_read_file(test_data("cmu/07.asf"), &asf07_len);
    amc07 = test_read_file(test_data("cmu/07_01.amc"), &amc07_len);
    if (!asf07 || !amc07 || memchr(asf07, '\r', asf07_len) || memchr(amc07, '\r', amc07_len)) {
        printf("FAIL: cannot read 07.asf / 07_01.amc as LF text\n");
        return 1;
    }
    gpdm_err err;
    gpdm_err_clear(&err);
    if (gpdm_asf_read(test_data("cmu/07.asf"), &skel07, &err) != GPDM_OK) {
        printf("FAIL: 07.asf: %s\n", err.msg);
        return 1;
    }
    asf_cases();
    amc_cases();
    write_cases();
    gpdm_skel_free(&skel07);
    free(asf07);
    free(amc07);
    return test_summary();
}
