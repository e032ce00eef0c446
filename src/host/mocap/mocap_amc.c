/* mocap_amc: Acclaim AMC motion reader and writer (see mocap_amc.h). */
#include "mocap/mocap_amc.h"

#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "core/gpdm_io.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define AMC_FRAME_TIME (1.0 / 120.0)
#define AMC_FRAME_NUM_MAX 1000000000L

/* Copy of a token safe for a one-line message: at most 40 bytes, non-printable as '?'. */
static const char *q(const char *s, char buf[48])
{
    size_t n = 0;
    for (; s[n] && n < 40; n++) {
        unsigned char c = (unsigned char)s[n];
        buf[n] = (c >= 0x20 && c < 0x7f) ? (char)c : '?';
    }
    if (s[n]) {
        buf[n++] = '.';
        buf[n++] = '.';
        buf[n++] = '.';
    }
    buf[n] = '\0';
    return buf;
}

/* Short name of the skeleton for messages: its source path, or its name. */
static const char *skel_label(const gpdm_skel *s)
{
    if (s->source[0]) return s->source;
    if (s->name[0]) return s->name;
    return "(unnamed)";
}

typedef struct amc_parse {
    const char *path;
    const gpdm_skel *skel;
    gpdm_text t;
    gpdm_err *err;
} amc_parse;

static int perr(amc_parse *P, int code, int line, const char *fmt, ...) GPDM_PRINTF(4, 5);
static int perr(amc_parse *P, int code, int line, const char *fmt, ...)
{
    char what[2048];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    return gpdm_err_set(P->err, code, "%s:%d: %s", P->path, line, what);
}

/* Joint with channels called name, -1 if none (end sites are not bones), -2 if a bone of
 * that name has no channels. */
static int find_chan_joint(const gpdm_skel *s, const char *name)
{
    for (int j = 0; j < s->njoints; j++)
        if (!s->joints[j].is_end && strcmp(s->joints[j].name, name) == 0)
            return s->joints[j].nchan > 0 ? j : -2;
    return -1;
}

static void dof_list(const gpdm_joint *jt, char *buf, size_t n)
{
    size_t at = 0;
    buf[0] = '\0';
    for (int k = 0; k < jt->nchan && at + 4 < n; k++)
        at += (size_t)snprintf(buf + at, n - at, "%s%s", k ? " " : "", gpdm_chan_asf_name(jt->chan[k]));
}

/* Checks that every joint with channels had a line in the frame that starts at
 * frame_line (number fnum). seen[j] == stamp for those that did. */
static int frame_complete(amc_parse *P, const int *seen, int stamp, long fnum, int frame_line)
{
    const gpdm_skel *s = P->skel;
    for (int j = 0; j < s->njoints; j++)
        if (s->joints[j].nchan > 0 && seen[j] != stamp)
            return perr(P, GPDM_ERR_PARSE, frame_line, "frame %ld has no line for bone '%s'", fnum,
                        s->joints[j].name);
    return GPDM_OK;
}

/* The frames read so far and the bookkeeping of the current one. */
typedef struct amc_frames {
    double *data; /* nframes x nchan, row-major; room for cap frames */
    size_t cap;
    long nframes;
    long fnum;      /* number of the current frame (as written in the file) */
    int frame_line; /* line of that number */
    double *row;    /* the current frame's values */
    int *seen;      /* per joint: index of the last frame with a line for it, else -1 */
    int *seen_line; /* per joint: line of that line */
} amc_frames;

/* A ':' keyword line (l, at line): :FULLY-SPECIFIED, :DEGREES or :RADIANS, only before the
 * first frame. *degrees (-1 while unknown) and *deg_line follow the angle unit. */
static int parse_keyword(amc_parse *P, char *l, int line, long nframes, int *degrees, int *deg_line)
{
    char b[48];
    char *rest = l;
    char *key = gpdm_tok(&rest);
    if (nframes > 0)
        return perr(P, GPDM_ERR_PARSE, line, "keyword '%s' after the first frame", q(key, b));
    int d = -1;
    if (strcasecmp(key, ":FULLY-SPECIFIED") == 0) {
        /* the only layout there is */
    } else if (strcasecmp(key, ":DEGREES") == 0) {
        d = 1;
    } else if (strcasecmp(key, ":RADIANS") == 0) {
        d = 0;
    } else {
        return perr(P, GPDM_ERR_PARSE, line, "unknown keyword '%s'", q(key, b));
    }
    if (d >= 0) {
        if (*degrees >= 0 && *degrees != d)
            return perr(P, GPDM_ERR_PARSE, line, "both :DEGREES and :RADIANS (other at line %d)",
                        *deg_line);
        *degrees = d;
        *deg_line = line;
    }
    char *extra = gpdm_tok(&rest);
    if (extra) return perr(P, GPDM_ERR_PARSE, line, "unexpected '%s' after %s", q(extra, b), key);
    return GPDM_OK;
}

/* A line with one token, name (at line): the number of the next frame, which F gets (zeroed)
 * once the frame before it is complete. */
static int start_frame(amc_parse *P, const char *name, int line, amc_frames *F)
{
    const gpdm_skel *s = P->skel;
    char b[48];
    int nchan = s->nchan;
    const long max_frames = (long)(INT_MAX / (nchan > 0 ? nchan : 1));
    long v;
    if (!gpdm_parse_int(name, &v)) {
        int j = find_chan_joint(s, name);
        if (j == -2)
            return perr(P, GPDM_ERR_MISMATCH, line, "bone '%s' has no dof in skeleton %s",
                        q(name, b), skel_label(s));
        if (j >= 0)
            return perr(P, GPDM_ERR_PARSE, line, "bone '%s' line has no values", q(name, b));
        return perr(P, GPDM_ERR_PARSE, line, "bad frame number '%s'", q(name, b));
    }
    if (v < -AMC_FRAME_NUM_MAX || v > AMC_FRAME_NUM_MAX)
        return perr(P, GPDM_ERR_PARSE, line, "frame number %ld out of range", v);
    if (F->nframes > 0) {
        if (v != F->fnum + 1)
            return perr(P, GPDM_ERR_PARSE, line, "frame number %ld after frame %ld (want %ld)", v,
                        F->fnum, F->fnum + 1);
        int st = frame_complete(P, F->seen, (int)(F->nframes - 1), F->fnum, F->frame_line);
        if (st) return st;
    }
    if (F->nframes >= max_frames) return perr(P, GPDM_ERR_PARSE, line, "too many frames");
    if ((size_t)F->nframes == F->cap) {
        size_t nc = F->cap ? F->cap * 2 : 256;
        if (nc > (size_t)max_frames) nc = (size_t)max_frames;
        double *nd = realloc(F->data, nc * (size_t)(nchan > 0 ? nchan : 1) * sizeof *nd);
        if (!nd) return perr(P, GPDM_ERR_NOMEM, line, "out of memory");
        F->data = nd;
        F->cap = nc;
    }
    F->row = F->data + (size_t)F->nframes * (size_t)nchan;
    memset(F->row, 0, (size_t)nchan * sizeof *F->row);
    F->nframes++;
    F->fnum = v;
    F->frame_line = line;
    return GPDM_OK;
}

/* The values of bone jt on its line (at line): first, then the tokens left in *rest, into
 * row. degrees is the file's angle unit (-1: the skeleton's). */
static int read_bone_values(amc_parse *P, const gpdm_joint *jt, const char *name, char *first,
                            char **rest, int line, int degrees, double *row)
{
    const gpdm_skel *s = P->skel;
    char b[48], b2[48];
    int k = 0;
    for (char *tok = first; tok; tok = gpdm_tok(rest), k++) {
        double v;
        if (!gpdm_parse_double(tok, &v))
            return perr(P, GPDM_ERR_PARSE, line, "bad number '%s' for bone '%s'", q(tok, b),
                        q(name, b2));
        /* radians are converted to degrees at the end: refuse what would overflow */
        const int in_rad = degrees >= 0 ? !degrees : !s->angles_in_degrees;
        if (k < jt->nchan && in_rad && jt->chan[k] >= GPDM_CH_RX && !isfinite(v * (180.0 / M_PI)))
            return perr(P, GPDM_ERR_PARSE, line, "value '%s' for bone '%s' overflows in degrees",
                        q(tok, b), q(name, b2));
        if (k < jt->nchan) row[jt->chan_first + k] = v;
    }
    if (k != jt->nchan) {
        char dl[32];
        dof_list(jt, dl, sizeof dl);
        return perr(P, GPDM_ERR_MISMATCH, line,
                    "bone '%s' has %d value%s but skeleton %s gives it %d dof (%s)", jt->name, k,
                    k == 1 ? "" : "s", skel_label(s), jt->nchan, dl);
    }
    return GPDM_OK;
}

/* A bone line "name first ..." (at line; *rest holds the tokens after first) of the current
 * frame of F. */
static int parse_bone_line(amc_parse *P, char *name, char *first, char **rest, int line,
                           int degrees, amc_frames *F)
{
    const gpdm_skel *s = P->skel;
    char b[48];
    if (F->nframes == 0)
        return perr(P, GPDM_ERR_PARSE, line, "bone line '%s' before the first frame number",
                    q(name, b));
    int j = find_chan_joint(s, name);
    if (j < 0) {
        if (j == -2)
            return perr(P, GPDM_ERR_MISMATCH, line, "bone '%s' has no dof in skeleton %s",
                        q(name, b), skel_label(s));
        return perr(P, GPDM_ERR_MISMATCH, line, "bone '%s' is not in skeleton %s", q(name, b),
                    skel_label(s));
    }
    const gpdm_joint *jt = &s->joints[j];
    if (F->seen[j] == (int)(F->nframes - 1))
        return perr(P, GPDM_ERR_PARSE, line,
                    "bone '%s' appears twice in frame %ld (first at line %d)", jt->name, F->fnum,
                    F->seen_line[j]);
    F->seen[j] = (int)(F->nframes - 1);
    F->seen_line[j] = line;
    return read_bone_values(P, jt, name, first, rest, line, degrees, F->row);
}

/* The rotation channels of every frame of data (nframes x s->nchan), radians to degrees. */
static void rotations_to_degrees(const gpdm_skel *s, long nframes, double *data)
{
    int nchan = s->nchan;
    for (int j = 0; j < s->njoints; j++) {
        const gpdm_joint *jt = &s->joints[j];
        for (int k = 0; k < jt->nchan; k++) {
            if (jt->chan[k] < GPDM_CH_RX) continue;
            for (long f = 0; f < nframes; f++)
                data[(size_t)f * (size_t)nchan + (size_t)(jt->chan_first + k)] *= 180.0 / M_PI;
        }
    }
}

/* The lines of the file into F; *degrees gets the angle unit given (-1: none). */
static int read_lines(amc_parse *P, amc_frames *F, int *degrees)
{
    int st, deg_line = 0;
    char *l;
    while ((l = gpdm_text_next(&P->t))) {
        int line = P->t.line;
        while (*l == ' ' || *l == '\t') l++;
        if (*l == '\0' || *l == '#') continue;
        if (*l == ':') {
            if ((st = parse_keyword(P, l, line, F->nframes, degrees, &deg_line))) return st;
            continue;
        }
        char *rest = l;
        char *name = gpdm_tok(&rest);
        if (!name) continue; /* only white space (e.g. \v or \f, which the trim above keeps) */
        char *first = gpdm_tok(&rest);
        if (!first) /* a line with one token: a frame number */
            st = start_frame(P, name, line, F);
        else
            st = parse_bone_line(P, name, first, &rest, line, *degrees, F);
        if (st) return st;
    }
    int last = P->t.line > 0 ? P->t.line : 1;
    if (F->nframes == 0) return perr(P, GPDM_ERR_PARSE, last, "no frames");
    return frame_complete(P, F->seen, (int)(F->nframes - 1), F->fnum, F->frame_line);
}

static int amc_parse_file(amc_parse *P, gpdm_motion *out)
{
    const gpdm_skel *s = P->skel;
    int st = GPDM_OK, degrees = -1;
    int nchan = s->nchan;
    amc_frames F;
    memset(&F, 0, sizeof F);

    F.seen = malloc((size_t)s->njoints * sizeof *F.seen);
    F.seen_line = malloc((size_t)s->njoints * sizeof *F.seen_line);
    if (!F.seen || !F.seen_line) {
        st = perr(P, GPDM_ERR_NOMEM, 1, "out of memory");
        goto done;
    }
    for (int j = 0; j < s->njoints; j++)
        F.seen[j] = -1;

    if ((st = read_lines(P, &F, &degrees))) goto done;
    if (degrees < 0) degrees = s->angles_in_degrees ? 1 : 0;
    if ((st = gpdm_motion_alloc(out, (int)F.nframes, nchan, AMC_FRAME_TIME, P->err))) goto done;
    memcpy(out->data, F.data, (size_t)F.nframes * (size_t)nchan * sizeof *F.data);
    if (!degrees) rotations_to_degrees(s, F.nframes, out->data);
done:
    free(F.data);
    free(F.seen);
    free(F.seen_line);
    return st;
}

int gpdm_amc_read(const char *path, const gpdm_skel *skel, gpdm_motion *out, gpdm_err *err)
{
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_amc_read: no output motion");
    memset(out, 0, sizeof *out);
    if (!path) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_amc_read: no path");
    if (!skel || skel->njoints <= 0 || !skel->joints || skel->nchan <= 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: gpdm_amc_read: empty skeleton", path);
    amc_parse P;
    memset(&P, 0, sizeof P);
    P.path = path;
    P.skel = skel;
    P.err = err;
    int st = gpdm_text_open(&P.t, path, 0, err);
    if (st == GPDM_OK) st = amc_parse_file(&P, out);
    gpdm_text_close(&P.t);
    if (st != GPDM_OK) {
        gpdm_motion_free(out);
        memset(out, 0, sizeof *out);
    }
    return st;
}

int gpdm_amc_write(const char *path, const gpdm_skel *skel, const gpdm_motion *m, gpdm_err *err)
{
    if (!path) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_amc_write: no path");
    if (!skel || skel->njoints <= 0 || !skel->joints)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: gpdm_amc_write: empty skeleton", path);
    if (!m || m->nframes <= 0 || !m->data)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: gpdm_amc_write: motion has no frames", path);
    if (m->nchan != skel->nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "%s: motion has %d channels per frame but skeleton %s has %d", path,
                            m->nchan, skel_label(skel), skel->nchan);
    for (int j = 0; j < skel->njoints; j++) {
        const gpdm_joint *jt = &skel->joints[j];
        if (jt->nchan > 0 && (jt->chan_first < 0 || jt->chan_first + jt->nchan > skel->nchan))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: skeleton joint '%s' has bad channel indices",
                                path, jt->name);
        for (const char *c = jt->name; *c; c++)
            if ((unsigned char)*c <= ' ')
                return gpdm_err_set(err, GPDM_ERR_INVALID,
                                    "%s: joint name '%s' cannot be written to an AMC line", path,
                                    jt->name);
    }
    size_t n = (size_t)m->nframes * (size_t)m->nchan;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(m->data[i])) {
            int f = (int)(i / (size_t)m->nchan), c = (int)(i % (size_t)m->nchan);
            const char *jn = "?";
            for (int j = 0; j < skel->njoints; j++)
                if (skel->joints[j].nchan > 0 && c >= skel->joints[j].chan_first &&
                    c < skel->joints[j].chan_first + skel->joints[j].nchan)
                    jn = skel->joints[j].name;
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "%s: refusing to write a non-finite value (frame %d, channel %d of bone '%s')",
                                path, f + 1, c, jn);
        }

    gpdm_afile f;
    int st = gpdm_afile_open(&f, path, err);
    if (st) return st;
    char src[sizeof skel->source];
    snprintf(src, sizeof src, "%s", skel->source[0] ? skel->source : skel->name);
    for (char *c = src; *c; c++)
        if (*c == '\n' || *c == '\r') *c = ' ';
    fprintf(f.fp, "#!OML:ASF %s\n:FULLY-SPECIFIED\n:DEGREES\n", src);
    for (int fr = 0; fr < m->nframes; fr++) {
        const double *row = m->data + (size_t)fr * (size_t)m->nchan;
        fprintf(f.fp, "%d\n", fr + 1);
        for (int j = 0; j < skel->njoints; j++) {
            const gpdm_joint *jt = &skel->joints[j];
            if (jt->nchan <= 0) continue;
            fputs(jt->name, f.fp);
            for (int k = 0; k < jt->nchan; k++) fprintf(f.fp, " %.17g", row[jt->chan_first + k]);
            fputc('\n', f.fp);
        }
        if (ferror(f.fp)) break;
    }
    return gpdm_afile_commit(&f, err);
}
