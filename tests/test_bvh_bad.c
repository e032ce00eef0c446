/* test_bvh_bad: malformed BVH files built from the real 10_01.bvh (one defect each) give a
 * clean GPDM_ERR_PARSE with a one-line "PATH:LINE: ..." message naming the right line;
 * truncation at many offsets never crashes and reports the last line; refused writes
 * leave no file and do not change an existing one. */
#include <dirent.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mocap/mocap_bvh.h"
#include "test_util.h"

static char tmp[256];
static char *orig;
static size_t orig_len;

static const char *tpath(const char *name)
{
    static char b[4][512];
    static int slot;
    char *p = b[slot++ % 4];
    snprintf(p, sizeof b[0], "%s/%s", tmp, name);
    return p;
}

/* Reads path, expects failure with code and a one-line message "path:line: ..." that
 * contains `has` (if not NULL); outputs must be left zeroed. line 0: any line. */
static void expect_fail(const char *what, const char *path, int code, int line, const char *has)
{
    gpdm_skel s;
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    memset(&s, 0x5a, sizeof s);
    memset(&m, 0x5a, sizeof m);
    int rc = gpdm_bvh_read(path, &s, &m, &err);
    char want[600];
    snprintf(want, sizeof want, "%s:", path);
    size_t wl = strlen(want);
    int ok = CHECK(rc == code, "%s: rc %d, want %d (%s)", what, rc, code, err.msg);
    ok &= CHECK(strncmp(err.msg, want, wl) == 0 && !strchr(err.msg, '\n') && !strchr(err.msg, '\r'),
                "%s: message '%s' is not one line starting with the path", what, err.msg);
    if (line > 0) {
        int got = atoi(err.msg + (strncmp(err.msg, want, wl) == 0 ? wl : 0));
        ok &= CHECK(got == line, "%s: line %d, want %d: %s", what, got, line, err.msg);
    }
    if (has) ok &= CHECK(strstr(err.msg, has) != NULL, "%s: '%s' lacks '%s'", what, err.msg, has);
    CHECK(s.joints == NULL && s.njoints == 0 && m.data == NULL && m.nframes == 0,
          "%s: outputs not zeroed on failure", what);
    if (ok && getenv("VERBOSE")) printf("  %-28s %s\n", what, err.msg);
    if (rc == 0) {
        gpdm_skel_free(&s);
        gpdm_motion_free(&m);
    }
}

/* orig with the first occurrence of `from` (searched from byte `after`) replaced by `to`. */
static void variant(const char *what, const char *from, const char *to, size_t after, int line,
                    const char *has)
{
    char *at = strstr(orig + after, from);
    if (!CHECK(at != NULL, "%s: '%s' not in the file", what, from)) return;
    size_t pre = (size_t)(at - orig), fl = strlen(from), tl = strlen(to);
    size_t n = orig_len - fl + tl;
    char *b = malloc(n + 1);
    memcpy(b, orig, pre);
    memcpy(b + pre, to, tl);
    memcpy(b + pre + tl, at + fl, orig_len - pre - fl);
    b[n] = '\0';
    const char *p = tpath("bad.bvh");
    test_write_file(p, b, n);
    free(b);
    expect_fail(what, p, GPDM_ERR_PARSE, line, has);
}

static void text_case(const char *what, const char *text, size_t n, int line, const char *has)
{
    const char *p = tpath("text.bvh");
    test_write_file(p, text, n);
    expect_fail(what, p, GPDM_ERR_PARSE, line, has);
}

/* byte offset of the start of 1-based line `line` */
static size_t line_start(int line)
{
    size_t i = 0;
    for (int l = 1; l < line && i < orig_len; i++)
        if (orig[i] == '\n') l++;
    return i;
}

static void test_cases(void)
{
    size_t motion = line_start(276); /* first frame line */
    /* structure */
    variant("missing '}'", "              OFFSET 1 0 0\r\n            }\r\n",
            "              OFFSET 1 0 0\r\n", 0, 272, "missing '}'");
    variant("extra '}'", "MOTION", "}\nMOTION", 0, 273, "without a matching");
    variant("missing '{'", "  JOINT abdomen\n  {\r\n", "  JOINT abdomen\n\r\n", 0, 8, "expected '{'");
    variant("unknown keyword", "OFFSET 0 20.6881", "OFSET 0 20.6881", 0, 8, "unknown keyword 'OFSET'");
    variant("bad channel name", "CHANNELS 3 Zrotation Xrotation Yrotation\r\n    JOINT chest",
            "CHANNELS 3 Zrotation Xrotatio Yrotation\r\n    JOINT chest", 0, 9, "bad channel name 'Xrotatio'");
    variant("channel count too big", "CHANNELS 3 Zrotation Xrotation Yrotation\r\n    JOINT chest",
            "CHANNELS 4 Zrotation Xrotation Yrotation\r\n    JOINT chest", 0, 10, "lists only 3");
    variant("channel count too small", "CHANNELS 3 Zrotation Xrotation Yrotation\r\n    JOINT chest",
            "CHANNELS 2 Zrotation Xrotation Yrotation\r\n    JOINT chest", 0, 9, "followed by more");
    variant("channel count 7", "CHANNELS 6 Xposition", "CHANNELS 7 Xposition", 0, 5, "0 to 6");
    variant("channel count -1", "CHANNELS 3 Zrotation Xrotation Yrotation\r\n    JOINT chest",
            "CHANNELS -1 Zrotation Xrotation Yrotation\r\n    JOINT chest", 0, 9, "0 to 6");
    variant("channel count word", "CHANNELS 6 Xposition", "CHANNELS six Xposition", 0, 5, "not an integer");
    variant("channel twice", "Zrotation Yrotation Xrotation", "Zrotation Yrotation Zrotation", 0, 5, "twice");
    variant("7 channel names", "Zrotation Yrotation Xrotation", "Zrotation Yrotation Xrotation Xrotation", 0, 5,
            "followed by more");
    variant("OFFSET not a number", "OFFSET 0 20.6881 -0.73152", "OFFSET 0 20.6881 -0.7315x", 0, 8, "not a number");
    variant("OFFSET NaN", "OFFSET 0 20.6881 -0.73152", "OFFSET 0 nan -0.73152", 0, 8, "not finite");
    variant("OFFSET short", "OFFSET 0 20.6881 -0.73152\r\n", "OFFSET 0 20.6881\r\n", 0, 9, "not a number");
    variant("duplicate joint", "JOINT chest", "JOINT abdomen", 0, 10, "duplicate joint name 'abdomen'");
    variant("second ROOT", "MOTION", "ROOT again\n{\n OFFSET 0 0 0\n}\nMOTION", 0, 273, "second ROOT");
    variant("End without Site", "End Site", "End Sight", 0, 26, "expected 'Site'");
    variant("CHANNELS in End Site", "              OFFSET 1 0 0\r\n",
            "              OFFSET 1 0 0 CHANNELS 1 Xrotation\r\n", 0, 28, "cannot have CHANNELS");
    variant("no HIERARCHY", "HIERARCHY", "HIERARCHX", 0, 1, "expected HIERARCHY");
    variant("missing MOTION", "MOTION", "MOTON", 0, 273, "unknown keyword");
    /* header */
    variant("Frames missing", "Frames:", "Frame:", 0, 274, "Frames:");
    variant("Frames word", "Frames:\t802", "Frames:\tmany", 0, 274, "not an integer");
    variant("Frames negative", "Frames:\t802", "Frames:\t-802", 0, 274, "negative");
    variant("Frames too small", "Frames:\t802", "Frames:\t801", 0, 1077, "more frame lines");
    variant("Frames too big", "Frames:\t802", "Frames:\t803", 0, 1077, "truncated");
    variant("Frame Time 0", "Frame Time:\t0.00833333", "Frame Time:\t0", 0, 275, "> 0");
    variant("Frame Time negative", "Frame Time:\t0.00833333", "Frame Time:\t-0.00833333", 0, 275, "> 0");
    variant("Frame Time word", "Frame Time:\t0.00833333", "Frame Time:\tfast", 0, 275, "not a number");
    variant("Frame Time inf", "Frame Time:\t0.00833333", "Frame Time:\tinf", 0, 275, "not finite");
    variant("Frame Time junk after", "Frame Time:\t0.00833333", "Frame Time:\t0.00833333 x", 0, 275, "after Frame Time");
    /* frames */
    size_t l300 = line_start(300), l301 = line_start(301);
    {
        /* drop the last value of line 300 */
        char *b = malloc(orig_len + 16);
        size_t e = l301 - 1; /* the '\n' ending line 300 */
        size_t s = e;
        while (orig[s - 1] != ' ') s--;
        memcpy(b, orig, s - 1);
        memcpy(b + s - 1, orig + e, orig_len - e);
        text_case("too few values", b, orig_len - (e - s) - 1, 300, "too few values in frame 25");
        /* one extra value on line 300 */
        memcpy(b, orig, e);
        memcpy(b + e, " 1.5", 4);
        memcpy(b + e + 4, orig + e, orig_len - e);
        text_case("too many values", b, orig_len + 4, 300, "too many values in frame 25");
        /* frame 25 split over two lines */
        memcpy(b, orig, orig_len);
        size_t sp = l300 + 40;
        while (b[sp] != ' ') sp++;
        b[sp] = '\n';
        text_case("frame split over lines", b, orig_len, 300, "too few values");
        free(b);
    }
    variant("value not a number", "0.717221", "0.71x221", motion, 276, "frame 1 value 7");
    variant("value NaN", "0.717221", "NaN", motion, 276, "not finite");
    variant("value Inf", "0.717221", "-inf", motion, 276, "not finite");
    variant("value overflow", "0.717221", "1e999", motion, 276, "not finite");
    variant("value hex junk", "0.717221", "0x", motion, 276, "not a number");
    {
        size_t cut = line_start(1068);
        text_case("truncated by lines", orig, cut, 1067, "truncated");
    }
    /* whole-file cases */
    text_case("empty file", "", 0, 1, "empty");
    text_case("blank file", "\r\n \t\n\n", 6, 1, "empty");
    {
        char bin[64];
        for (int i = 0; i < 64; i++) bin[i] = (char)(i * 37 + 1);
        bin[20] = '\0';
        text_case("binary with NUL", bin, sizeof bin, 0, "binary");
        for (int i = 0; i < 64; i++) bin[i] = (char)(0x80 + i);
        text_case("binary high bytes", bin, sizeof bin, 1, "expected HIERARCHY");
        char *b = malloc(orig_len);
        memcpy(b, orig, orig_len);
        b[line_start(100) + 5] = '\0';
        text_case("NUL inside", b, orig_len, 100, "binary");
        free(b);
    }
    const char *zero = "HIERARCHY\nMOTION\nFrames: 0\nFrame Time: 0.1\n";
    text_case("0 joints", zero, strlen(zero), 2, "0 joints");
    const char *noname = "HIERARCHY\nROOT\n{\nOFFSET 0 0 0\n}\nMOTION\nFrames: 0\nFrame Time: 0.1\n";
    text_case("ROOT without name", noname, strlen(noname), 3, "without a name");
    const char *nooff = "HIERARCHY\nROOT r\n{\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1\n";
    text_case("no OFFSET", nooff, strlen(nooff), 5, "no OFFSET");
    char longname[200];
    snprintf(longname, sizeof longname, "HIERARCHY\nROOT %070d\n{\nOFFSET 0 0 0\n}\nMOTION\n", 7);
    text_case("long name", longname, strlen(longname), 2, "longer than");
    /* deep nesting: an error, not a stack overflow */
    {
        size_t cap = 2000 * 40 + 100, n = 0;
        char *b = malloc(cap);
        n += (size_t)sprintf(b + n, "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\n");
        for (int i = 0; i < 1500; i++) n += (size_t)sprintf(b + n, "JOINT j%d { OFFSET 0 1 0\n", i);
        text_case("nested too deep", b, n, 1005, "deeper than");
        free(b);
    }
    expect_fail("missing file", tpath("nope.bvh"), GPDM_ERR_IO, 0, "cannot open");
}

/* Truncation at many offsets: always a clean error at the last line of what is left,
 * except cuts inside the very last number (still a valid file). */
static void test_truncation(void)
{
    size_t last_tok = orig_len;
    while (last_tok > 0 && (orig[last_tok - 1] == '\n' || orig[last_tok - 1] == '\r')) last_tok--;
    while (last_tok > 0 && orig[last_tok - 1] != ' ') last_tok--;
    size_t hier_end = strstr(orig, "MOTION") - orig + 100;
    int n = 0, ok_valid = 0, bad = 0;
    const char *p = tpath("cut.bvh");
    /* dense in the hierarchy and header, sparse through the frames, every byte at the end */
    size_t tail = orig_len - 30;
    for (size_t cut = 0; cut <= orig_len;
         cut = (cut < tail && cut + (cut < hier_end ? 7 : 20011) > tail) ? tail
               : cut + (cut < hier_end ? 7 : (cut < tail ? 20011 : 1))) {
        test_write_file(p, orig, cut);
        gpdm_skel s;
        gpdm_motion m;
        gpdm_err err;
        gpdm_err_clear(&err);
        int rc = gpdm_bvh_read(p, &s, &m, &err);
        n++;
        if (cut > last_tok) {
            ok_valid += rc == 0 && m.nframes == 802;
            if (rc == 0) {
                gpdm_skel_free(&s);
                gpdm_motion_free(&m);
            } else if (bad++ < 3) {
                fprintf(stderr, "cut %zu (inside the last number) failed: %s\n", cut, err.msg);
            }
            continue;
        }
        int lines = 0;
        for (size_t i = 0; i < cut; i++) lines += orig[i] == '\n';
        if (cut == 0 || orig[cut - 1] != '\n') lines++;
        char want[600];
        snprintf(want, sizeof want, "%s:%d: ", p, lines);
        int good = rc == GPDM_ERR_PARSE && strncmp(err.msg, want, strlen(want)) == 0 && !strchr(err.msg, '\n') &&
                   s.joints == NULL && m.data == NULL;
        if (!good && bad++ < 5) fprintf(stderr, "cut %zu: rc %d, want line %d: %s\n", cut, rc, lines, err.msg);
        if (rc == 0) {
            gpdm_skel_free(&s);
            gpdm_motion_free(&m);
        }
    }
    /* the full file and cuts that only drop the final newline parse */
    test_write_file(p, orig, orig_len - 1);
    {
        gpdm_skel s;
        gpdm_motion m;
        int rc = gpdm_bvh_read(p, &s, &m, NULL);
        CHECK(rc == 0 && m.nframes == 802, "file without its final newline parses");
        if (rc == 0) {
            gpdm_skel_free(&s);
            gpdm_motion_free(&m);
        }
    }
    printf("truncation: %d cuts, %d inside the last number parsed, %d bad\n", n, ok_valid, bad);
    CHECK(bad == 0, "truncation: %d cuts gave a wrong result", bad);
    CHECK(n > 1250 && ok_valid >= 7, "enough cuts: %d, %d valid", n, ok_valid);
}

/* Seeded random byte edits (replace / delete / insert, 1-4 per file) on the hierarchy and
 * the first frames: never a crash; success, or a parse error with a one-line message
 * starting with the path. */
static void test_mutations(void)
{
    size_t small = line_start(282); /* hierarchy, header and 6 of the frames */
    char *b = malloc(small + 16);
    uint64_t seed = 2024;
    const char *p = tpath("mut.bvh");
    int nok = 0, nerr = 0, bad = 0;
    static const char pool[] = "{}\r\n \t0123456789.-+eEnaif:XYZrotationpsJOINTEndSite#\x01\xff";
    for (int it = 0; it < 1500; it++) {
        memcpy(b, orig, small);
        size_t n = small;
        /* keep Frames consistent with the 6 frame lines left */
        char *fr = strstr(b, "Frames:\t802");
        memcpy(fr, "Frames:\t006", 11);
        int edits = 1 + (int)((test_urand(&seed) + 1) * 2);
        for (int e = 0; e < edits; e++) {
            size_t at = (size_t)((test_urand(&seed) + 1) * 0.5 * (double)n);
            if (at >= n) at = n - 1;
            char c = pool[(size_t)((test_urand(&seed) + 1) * 0.5 * (sizeof pool - 1)) % (sizeof pool - 1)];
            double kind = test_urand(&seed);
            if (kind < -0.33) {
                b[at] = c;
            } else if (kind < 0.33) {
                memmove(b + at, b + at + 1, n - at - 1);
                n--;
            } else {
                memmove(b + at + 1, b + at, n - at);
                b[at] = c;
                n++;
            }
        }
        test_write_file(p, b, n);
        gpdm_skel s;
        gpdm_motion m;
        gpdm_err err;
        gpdm_err_clear(&err);
        int rc = gpdm_bvh_read(p, &s, &m, &err);
        if (rc == 0) {
            nok++;
            /* whatever the reader accepts, the writer writes and reads back identically */
            gpdm_skel s2;
            gpdm_motion m2;
            int w = gpdm_bvh_write(tpath("mut2.bvh"), &s, &m, &err);
            int r = w ? w : gpdm_bvh_read(tpath("mut2.bvh"), &s2, &m2, &err);
            size_t nv = (size_t)m.nframes * (size_t)m.nchan;
            int same = !r && s2.njoints == s.njoints && s2.nchan == s.nchan && m2.nframes == m.nframes &&
                       (nv == 0 || memcmp(m.data, m2.data, nv * sizeof(double)) == 0);
            if (!same && bad++ < 3) fprintf(stderr, "mutation %d: re-write/read: %s\n", it, err.msg);
            if (!r) {
                gpdm_skel_free(&s2);
                gpdm_motion_free(&m2);
            }
            gpdm_skel_free(&s);
            gpdm_motion_free(&m);
        } else {
            nerr++;
            int good = rc == GPDM_ERR_PARSE && strncmp(err.msg, p, strlen(p)) == 0 &&
                       err.msg[strlen(p)] == ':' && !strchr(err.msg, '\n') && s.joints == NULL && m.data == NULL;
            if (!good && bad++ < 3) fprintf(stderr, "mutation %d: rc %d '%s'\n", it, rc, err.msg);
        }
    }
    free(b);
    printf("mutations: %d parsed, %d rejected cleanly, %d bad\n", nok, nerr - bad, bad);
    CHECK(bad == 0 && nerr > 500, "mutations: %d bad, %d errors", bad, nerr);
}

static int count_files(const char *dir)
{
    DIR *d = opendir(dir);
    int n = 0;
    struct dirent *e;
    while (d && (e = readdir(d)) != NULL) n += e->d_name[0] != '.';
    if (d) closedir(d);
    return n;
}

static void test_refused_writes(void)
{
    gpdm_skel s;
    gpdm_motion m;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_bvh_read(test_data("bvh/10_01.bvh"), &s, &m, &err) == 0, "%s", err.msg)) return;
    char dir[300];
    snprintf(dir, sizeof dir, "%s/w", tmp);
    char cmd[400];
    snprintf(cmd, sizeof cmd, "mkdir -p %s", dir);
    CHECK(system(cmd) == 0, "mkdir");
    char newp[400], oldp[400];
    snprintf(newp, sizeof newp, "%s/new.bvh", dir);
    snprintf(oldp, sizeof oldp, "%s/old.bvh", dir);
    const char *old_text = "not a bvh, but must survive\n";
    test_write_file(oldp, old_text, strlen(old_text));

    struct {
        const char *what;
        int code;
    } cases[] = {{"ASF kind", GPDM_ERR_INVALID}, {"NaN value", GPDM_ERR_NUMERIC}, {"Inf value", GPDM_ERR_NUMERIC},
                 {"nchan mismatch", GPDM_ERR_MISMATCH}, {"name with space", GPDM_ERR_INVALID},
                 {"frame time 0", GPDM_ERR_NUMERIC}, {"NaN offset", GPDM_ERR_NUMERIC},
                 {"end site with channels", GPDM_ERR_INVALID}, {"duplicate name", GPDM_ERR_INVALID}};
    for (int c = 0; c < (int)(sizeof cases / sizeof cases[0]); c++) {
        gpdm_joint save1 = s.joints[1];
        gpdm_motion mm = m;
        double keep = m.data[500];
        int le = gpdm_skel_find(&s, "leftEye_end");
        gpdm_joint save_le = s.joints[le];
        switch (c) {
        case 0: s.kind = GPDM_SKEL_ASF; break;
        case 1: m.data[500] = NAN; break;
        case 2: m.data[500] = -INFINITY; break;
        case 3: mm.nchan--; break;
        case 4: strcpy(s.joints[1].name, "ab domen"); break;
        case 5: mm.frame_time = 0; break;
        case 6: s.joints[1].offset[2] = NAN; break;
        case 7: s.joints[le].nchan = 1; break;
        case 8: strcpy(s.joints[1].name, "chest"); break;
        }
        for (int t = 0; t < 2; t++) {
            const char *p = t ? oldp : newp;
            gpdm_err_clear(&err);
            int rc = gpdm_bvh_write(p, &s, &mm, &err);
            CHECK(rc == cases[c].code, "%s: rc %d want %d (%s)", cases[c].what, rc, cases[c].code, err.msg);
            CHECK(strncmp(err.msg, p, strlen(p)) == 0 && !strchr(err.msg, '\n'), "%s: message '%s'",
                  cases[c].what, err.msg);
        }
        s.kind = GPDM_SKEL_BVH;
        s.joints[1] = save1;
        s.joints[le] = save_le;
        m.data[500] = keep;
        FILE *f = fopen(newp, "rb");
        CHECK(f == NULL, "%s: no file created", cases[c].what);
        if (f) fclose(f);
        char *t = test_read_file(oldp, NULL);
        CHECK(t && strcmp(t, old_text) == 0, "%s: existing file unchanged", cases[c].what);
        free(t);
        CHECK(count_files(dir) == 1, "%s: no temp file left (%d files)", cases[c].what, count_files(dir));
    }
    if (getenv("VERBOSE")) {
        s.kind = GPDM_SKEL_ASF;
        gpdm_err_clear(&err);
        gpdm_bvh_write(newp, &s, &m, &err);
        printf("  ASF refusal: %s\n", err.msg);
        s.kind = GPDM_SKEL_BVH;
    }
    /* unwritable folder: IO error, nothing left */
    char nodir[400];
    snprintf(nodir, sizeof nodir, "%s/no/such/dir/x.bvh", tmp);
    CHECK(gpdm_bvh_write(nodir, &s, &m, &err) == GPDM_ERR_IO, "missing folder: IO error");
    /* a good write over the old file replaces it atomically and leaves no temp */
    CHECK(gpdm_bvh_write(oldp, &s, &m, &err) == 0, "overwrite: %s", err.msg);
    CHECK(count_files(dir) == 1, "overwrite: one file");
    gpdm_skel s2;
    gpdm_motion m2;
    CHECK(gpdm_bvh_read(oldp, &s2, &m2, &err) == 0 && m2.nframes == 802, "overwritten file reads");
    gpdm_skel_free(&s2);
    gpdm_motion_free(&m2);
    gpdm_skel_free(&s);
    gpdm_motion_free(&m);
}

int main(void)
{
    test_require_data();
    snprintf(tmp, sizeof tmp, "%s", test_tmpdir());
    orig = test_read_file(test_data("bvh/10_01.bvh"), &orig_len);
    if (!CHECK(orig != NULL && orig_len > 100000, "read 10_01.bvh")) return test_summary();
    test_cases();
    test_truncation();
    test_mutations();
    test_refused_writes();
    free(orig);
    return test_summary();
}
