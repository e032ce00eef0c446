/* mocap_bvh: BVH reader (token based, FILE:LINE errors) and atomic, round-trip-exact
 * writer. See mocap_bvh.h for the format accepted and written. */
#include "mocap/mocap_bvh.h"

#include <errno.h>
#include <stdarg.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "core/gpdm_io.h"

#define BVH_MAX_DEPTH 1000 /* nesting limit, the same for reading and writing */

/* ---- helpers shared by reader and writer ----------------------------------------------- */

/* A token made safe for a one-line message: at most 40 chars, non-printables as '?'. */
static const char *shown(const char *tok, char buf[48])
{
    if (!tok) return "end of file";
    size_t n = 0;
    for (; tok[n] && n < 40; n++) {
        unsigned char c = (unsigned char)tok[n];
        buf[n] = (c >= 32 && c < 127) ? (char)c : '?';
    }
    if (tok[n]) {
        buf[n++] = '.';
        buf[n++] = '.';
        buf[n++] = '.';
    }
    buf[n] = '\0';
    return buf;
}

static int chan_from_name(const char *s, gpdm_chan *c)
{
    static const char *names[6] = {"Xposition", "Yposition", "Zposition",
                                   "Xrotation", "Yrotation", "Zrotation"};
    for (int i = 0; i < 6; i++)
        if (strcasecmp(s, names[i]) == 0) {
            *c = (gpdm_chan)i;
            return 1;
        }
    return 0;
}

/* ---- reader ---------------------------------------------------------------------------- */

typedef struct bvh_lex {
    gpdm_text t;
    char *cur;       /* unread rest of the current line, NULL before the first line */
    int line;        /* number of the current line */
    char *peek;      /* a token put back, or NULL */
    int peek_line;
    const char *path;
    gpdm_err *err;
    gpdm_skel *skel; /* being built */
} bvh_lex;

/* Next token and its line, or NULL at end of file (*line = last line of the file). */
static char *lex_next(bvh_lex *L, int *line)
{
    if (L->peek) {
        char *tk = L->peek;
        L->peek = NULL;
        *line = L->peek_line;
        return tk;
    }
    for (;;) {
        if (L->cur) {
            char *tk = gpdm_tok(&L->cur);
            if (tk) {
                *line = L->line;
                return tk;
            }
        }
        char *s = gpdm_text_next(&L->t);
        if (!s) {
            L->cur = NULL;
            *line = L->t.line > 0 ? L->t.line : 1;
            return NULL;
        }
        L->cur = s;
        L->line = L->t.line;
    }
}

static void lex_unget(bvh_lex *L, char *tk, int line)
{
    L->peek = tk;
    L->peek_line = line;
}

static int is_kw(const char *tk, const char *kw) { return tk && strcasecmp(tk, kw) == 0; }

/* A joint name may be any token but a brace (even "root" or "End"). */
static int bad_name(const char *tk) { return !tk || strcmp(tk, "{") == 0 || strcmp(tk, "}") == 0; }

/* Tokens that can never be a channel name or a number: used to tell "too few names". */
static int is_structural(const char *tk)
{
    return is_kw(tk, "{") || is_kw(tk, "}") || is_kw(tk, "JOINT") || is_kw(tk, "End") ||
           is_kw(tk, "OFFSET") || is_kw(tk, "CHANNELS") || is_kw(tk, "ROOT") ||
           is_kw(tk, "MOTION");
}

#define PERR(line, ...) bvh_perr(L, (line), __VA_ARGS__)
static int bvh_perr(bvh_lex *L, int line, const char *fmt, ...) GPDM_PRINTF(3, 4);
static int bvh_perr(bvh_lex *L, int line, const char *fmt, ...)
{
    char what[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    return gpdm_err_set(L->err, GPDM_ERR_PARSE, "%s:%d: %s", L->path, line, what);
}

/* Reads one number token for `what`. */
static int lex_number(bvh_lex *L, const char *what, double *v)
{
    int line;
    char b[48];
    char *tk = lex_next(L, &line);
    if (!tk) return PERR(line, "unexpected end of file: expected a number for %s", what);
    if (gpdm_parse_double(tk, v)) return GPDM_OK;
    char *end;
    double x = strtod(tk, &end);
    if (*end == '\0' && end != tk && !isfinite(x))
        return PERR(line, "%s is not finite ('%s')", what, shown(tk, b));
    return PERR(line, "%s: '%s' is not a number", what, shown(tk, b));
}

typedef struct pending {
    gpdm_joint j;
    int have_offset, have_channels;
    int index;      /* index in the skeleton once added, else -1 */
    int name_line;
    int open_line;  /* line of its '{' */
    int nend;       /* End Sites seen under it */
} pending;

/* Adds the joint to the skeleton (first child or closing brace reached). */
static int flush_joint(bvh_lex *L, pending *p, int line)
{
    if (p->index >= 0) return GPDM_OK;
    if (!p->have_offset)
        return PERR(line, "%s '%s' (line %d) has no OFFSET",
                    p->j.is_end ? "End Site" : "joint", p->j.name, p->name_line);
    if (gpdm_skel_find(L->skel, p->j.name) >= 0)
        return PERR(p->name_line, "duplicate joint name '%s'", p->j.name);
    p->index = gpdm_skel_add_joint(L->skel, &p->j);
    if (p->index < 0) return gpdm_err_set(L->err, GPDM_ERR_NOMEM, "%s: out of memory", L->path);
    return GPDM_OK;
}

/* Starts the pending joint `name` (read at name_line) under parent, checking the name. */
static int pending_init(bvh_lex *L, pending *p, int parent, const char *name, int name_line,
                        int is_end)
{
    char b[48];
    memset(p, 0, sizeof *p);
    p->index = -1;
    p->name_line = name_line;
    p->j.parent = parent;
    p->j.is_end = is_end;
    p->j.chan_first = -1;
    gpdm_mat3_identity(p->j.C);
    if (strlen(name) >= GPDM_NAME_MAX)
        return PERR(name_line, "joint name '%s' is longer than %d characters", shown(name, b),
                    GPDM_NAME_MAX - 1);
    for (const char *c = name; *c; c++)
        if ((unsigned char)*c < 32 || *c == 127 || *c == '{' || *c == '}')
            return PERR(name_line, "joint name '%s' contains a control character or a brace",
                        shown(name, b));
    memcpy(p->j.name, name, strlen(name) + 1);
    return GPDM_OK;
}

/* "OFFSET x y z" of p; the keyword was read at line. */
static int parse_offset(bvh_lex *L, pending *p, int line)
{
    if (p->have_offset) return PERR(line, "second OFFSET in '%s'", p->j.name);
    if (p->index >= 0)
        return PERR(line, "OFFSET of '%s' after its child joints is not supported", p->j.name);
    for (int i = 0; i < 3; i++) {
        char what[128];
        snprintf(what, sizeof what, "OFFSET %c of '%s'", 'x' + i, p->j.name);
        int rc = lex_number(L, what, &p->j.offset[i]);
        if (rc) return rc;
    }
    p->have_offset = 1;
    return GPDM_OK;
}

/* The n channel names of "CHANNELS n ..." (at line cline) into j->chan[0..n-1]. */
static int parse_channel_names(bvh_lex *L, gpdm_joint *j, long n, int cline)
{
    char b[48];
    int line;
    for (int k = 0; k < (int)n; k++) {
        char *tk = lex_next(L, &line);
        if (!tk || is_structural(tk))
            return PERR(line, "CHANNELS %ld (line %d) of '%s' lists only %d channel names", n,
                        cline, j->name, k);
        gpdm_chan c;
        if (!chan_from_name(tk, &c)) {
            double dummy;
            if (gpdm_parse_double(tk, &dummy))
                return PERR(line,
                            "CHANNELS %ld (line %d) of '%s' lists only %d channel "
                            "names (got number '%s')",
                            n, cline, j->name, k, shown(tk, b));
            return PERR(line, "bad channel name '%s' (expected Xposition ... Zrotation)",
                        shown(tk, b));
        }
        for (int q = 0; q < k; q++)
            if (j->chan[q] == c)
                return PERR(line, "channel %s listed twice in '%s'", gpdm_chan_bvh_name(c),
                            j->name);
        j->chan[k] = c;
    }
    return GPDM_OK;
}

/* "CHANNELS n name..." of p; the keyword was read at line. */
static int parse_channels(bvh_lex *L, pending *p, int line)
{
    char b[48];
    if (p->j.is_end) return PERR(line, "End Site '%s' cannot have CHANNELS", p->j.name);
    if (p->have_channels) return PERR(line, "second CHANNELS in '%s'", p->j.name);
    if (p->index >= 0)
        return PERR(line, "CHANNELS of '%s' after its child joints is not supported", p->j.name);
    int cline = line;
    long n;
    char *tk = lex_next(L, &line);
    if (!tk) return PERR(line, "unexpected end of file after CHANNELS");
    if (!gpdm_parse_int(tk, &n))
        return PERR(line, "CHANNELS count '%s' is not an integer", shown(tk, b));
    if (n < 0 || n > 6)
        return PERR(line, "CHANNELS %ld of '%s': a joint has 0 to 6 channels", n, p->j.name);
    int rc = parse_channel_names(L, &p->j, n, cline);
    if (rc) return rc;
    p->j.nchan = (int)n;
    /* a channel name right after the list means the count is too small */
    tk = lex_next(L, &line);
    gpdm_chan extra;
    if (tk && chan_from_name(tk, &extra))
        return PERR(line,
                    "CHANNELS %ld (line %d) of '%s' is followed by more channel "
                    "names ('%s')",
                    n, cline, p->j.name, shown(tk, b));
    if (tk) lex_unget(L, tk, line);
    p->have_channels = 1;
    return GPDM_OK;
}

static int parse_joint(bvh_lex *L, int parent, const char *name, int name_line, int is_end,
                       int depth);

/* "JOINT name { ... }" inside p (p at nesting depth); the keyword was read at line. */
static int parse_child_joint(bvh_lex *L, pending *p, int line, int depth)
{
    char b[48];
    if (p->j.is_end) return PERR(line, "End Site '%s' cannot have a JOINT", p->j.name);
    int rc = flush_joint(L, p, line);
    if (rc) return rc;
    int nl;
    char *nm = lex_next(L, &nl);
    if (bad_name(nm)) return PERR(nl, "JOINT without a name (got '%s')", shown(nm, b));
    return parse_joint(L, p->index, nm, nl, 0, depth + 1);
}

/* "End Site { ... }" inside p (p at nesting depth), named <p>_end, <p>_end2, ...; the
 * keyword was read at line. */
static int parse_end_site(bvh_lex *L, pending *p, int line, int depth)
{
    char b[48];
    if (p->j.is_end) return PERR(line, "End Site '%s' cannot have an End Site", p->j.name);
    int sl;
    char *site = lex_next(L, &sl);
    if (!is_kw(site, "Site"))
        return PERR(sl, "expected 'Site' after 'End', got '%s'", shown(site, b));
    int rc = flush_joint(L, p, line);
    if (rc) return rc;
    char en[GPDM_NAME_MAX + 16];
    p->nend++;
    if (p->nend == 1)
        snprintf(en, sizeof en, "%s_end", p->j.name);
    else
        snprintf(en, sizeof en, "%s_end%d", p->j.name, p->nend);
    return parse_joint(L, p->index, en, line, 1, depth + 1);
}

/* One joint or End Site block: its name was read at name_line, its '{' comes next. The
 * joint is added to the skeleton at its first child or at its '}'. */
static int parse_joint(bvh_lex *L, int parent, const char *name, int name_line, int is_end,
                       int depth)
{
    char b[48];
    int line;
    if (depth > BVH_MAX_DEPTH)
        return PERR(name_line, "joints nested deeper than %d levels", BVH_MAX_DEPTH);
    pending p;
    int rc = pending_init(L, &p, parent, name, name_line, is_end);
    if (rc) return rc;

    char *tk = lex_next(L, &line);
    if (!is_kw(tk, "{"))
        return PERR(line, "expected '{' after %s '%s', got '%s'", is_end ? "End Site" : "joint",
                    p.j.name, shown(tk, b));
    p.open_line = line;

    for (;;) {
        tk = lex_next(L, &line);
        if (!tk)
            return PERR(line, "unexpected end of file: '{' of %s '%s' (line %d) is not closed",
                        is_end ? "End Site" : "joint", p.j.name, p.open_line);
        if (is_kw(tk, "}")) {
            return flush_joint(L, &p, line);
        } else if (is_kw(tk, "OFFSET")) {
            rc = parse_offset(L, &p, line);
        } else if (is_kw(tk, "CHANNELS")) {
            rc = parse_channels(L, &p, line);
        } else if (is_kw(tk, "JOINT")) {
            rc = parse_child_joint(L, &p, line, depth);
        } else if (is_kw(tk, "End")) {
            rc = parse_end_site(L, &p, line, depth);
        } else if (is_kw(tk, "ROOT")) {
            return PERR(line, "ROOT inside joint '%s' (missing '}'?)", p.j.name);
        } else if (is_kw(tk, "MOTION")) {
            return PERR(line, "MOTION before the '}' of '%s' (line %d): missing '}'", p.j.name,
                        p.open_line);
        } else if (is_kw(tk, "{")) {
            return PERR(line, "unexpected '{' in '%s'", p.j.name);
        } else {
            return PERR(line, "unknown keyword '%s' in %s '%s'", shown(tk, b),
                        is_end ? "End Site" : "joint", p.j.name);
        }
        if (rc) return rc;
    }
}

static int line_is_blank(const char *s)
{
    for (; *s; s++)
        if (!(*s == ' ' || *s == '\t' || *s == '\v' || *s == '\f')) return 0;
    return 1;
}

static void skel_name_from_path(const char *path, char out[GPDM_NAME_MAX])
{
    const char *base = strrchr(path, '/');
    base = base ? base + 1 : path;
    size_t n = strlen(base);
    const char *dot = strrchr(base, '.');
    if (dot && dot != base) n = (size_t)(dot - base);
    if (n >= GPDM_NAME_MAX) n = GPDM_NAME_MAX - 1;
    memcpy(out, base, n);
    out[n] = '\0';
}

/* "Frames: n" after MOTION into *nframes; *line gets the line it was read on. */
static int read_frame_count(bvh_lex *L, long *nframes, int *line)
{
    char b[48];
    char *tk = lex_next(L, line);
    if (!tk) return PERR(*line, "unexpected end of file: expected 'Frames:' after MOTION");
    if (strncasecmp(tk, "Frames:", 7) != 0)
        return PERR(*line, "expected 'Frames:' after MOTION, got '%s'", shown(tk, b));
    const char *num = tk + 7;
    if (!*num) {
        num = lex_next(L, line);
        if (!num) return PERR(*line, "unexpected end of file: expected the number of frames");
    }
    if (!gpdm_parse_int(num, nframes))
        return PERR(*line, "Frames: '%s' is not an integer", shown(num, b));
    if (*nframes < 0) return PERR(*line, "Frames: %ld is negative", *nframes);
    if (*nframes > INT_MAX) return PERR(*line, "Frames: %ld is too large", *nframes);
    return GPDM_OK;
}

/* "Frame Time: t", alone at the end of its line, into *ft; *line gets its line. */
static int read_frame_time(bvh_lex *L, double *ft, int *line)
{
    char b[48];
    char *tk = lex_next(L, line);
    if (!is_kw(tk, "Frame")) return PERR(*line, "expected 'Frame Time:', got '%s'", shown(tk, b));
    tk = lex_next(L, line);
    if (!tk || strncasecmp(tk, "Time:", 5) != 0)
        return PERR(*line, "expected 'Frame Time:', got 'Frame %s'", shown(tk, b));
    const char *num = tk + 5;
    if (!*num) {
        num = lex_next(L, line);
        if (!num) return PERR(*line, "unexpected end of file: expected the frame time");
    }
    if (!gpdm_parse_double(num, ft)) {
        char *end;
        double x = strtod(num, &end);
        if (*end == '\0' && end != num && !isfinite(x))
            return PERR(*line, "Frame Time '%s' is not finite", shown(num, b));
        return PERR(*line, "Frame Time '%s' is not a number", shown(num, b));
    }
    if (!(*ft > 0)) return PERR(*line, "Frame Time %g must be > 0", *ft);
    if (L->peek || (L->cur && !line_is_blank(L->cur))) {
        char *rest = L->peek ? L->peek : gpdm_tok(&L->cur);
        return PERR(*line, "unexpected '%s' after Frame Time (frames start on the next line)",
                    shown(rest, b));
    }
    return GPDM_OK;
}

/* The nframes frame lines after the Frame Time (read at line) into m. */
static int read_frames(bvh_lex *L, long nframes, double ft, int line, gpdm_motion *m)
{
    char b[48];
    int nchan = L->skel->nchan;
    /* rows are collected as they come (never trusting Frames: for the allocation size) */
    size_t cap = nframes < 1024 ? (size_t)nframes : 1024, have = 0;
    double *data = malloc((cap ? cap : 1) * (size_t)(nchan ? nchan : 1) * sizeof(double));
    if (!data) return gpdm_err_set(L->err, GPDM_ERR_NOMEM, "%s: out of memory", L->path);
    int last_line = line;
    char *s;
    while ((s = gpdm_text_next(&L->t)) != NULL) {
        line = L->t.line;
        last_line = line;
        if (line_is_blank(s)) continue;
        if (have >= (size_t)nframes) {
            free(data);
            return PERR(line, "more frame lines than 'Frames: %ld'", nframes);
        }
        if (have == cap) {
            size_t ncap = cap * 2 > (size_t)nframes ? (size_t)nframes : cap * 2;
            double *nd = realloc(data, ncap * (size_t)nchan * sizeof(double));
            if (!nd) {
                free(data);
                return gpdm_err_set(L->err, GPDM_ERR_NOMEM, "%s: out of memory", L->path);
            }
            data = nd;
            cap = ncap;
        }
        double *row = data + have * (size_t)nchan;
        char *p = s, *v;
        int k = 0;
        while ((v = gpdm_tok(&p)) != NULL) {
            if (k >= nchan) {
                free(data);
                return PERR(line, "too many values in frame %zu: expected %d", have + 1, nchan);
            }
            if (!gpdm_parse_double(v, &row[k])) {
                char *end;
                double x = strtod(v, &end);
                int nonfinite = *end == '\0' && end != v && !isfinite(x);
                free(data);
                return PERR(line, "frame %zu value %d: '%s' is %s", have + 1, k + 1, shown(v, b),
                            nonfinite ? "not finite" : "not a number");
            }
            k++;
        }
        if (k < nchan) {
            free(data);
            return PERR(line, "too few values in frame %zu: %d of %d", have + 1, k, nchan);
        }
        have++;
    }
    if (nchan == 0) { /* nothing to animate; refusing also bounds what a tiny file can claim */
        free(data);
        return PERR(last_line, "the hierarchy has no channels: there is no motion to read");
    }
    if (have < (size_t)nframes) {
        free(data);
        return PERR(last_line, "file truncated: 'Frames: %ld' but %zu frame lines", nframes,
                    have);
    }
    m->nframes = (int)nframes;
    m->nchan = nchan;
    m->frame_time = ft;
    m->data = data;
    return GPDM_OK;
}

/* The MOTION section after its keyword: frame count, frame time and frames into m. */
static int bvh_read_motion(bvh_lex *L, gpdm_motion *m)
{
    long nframes = -1;
    double ft;
    int line;
    int rc = read_frame_count(L, &nframes, &line);
    if (rc) return rc;
    rc = read_frame_time(L, &ft, &line);
    if (rc) return rc;
    return read_frames(L, nframes, ft, line, m);
}

int gpdm_bvh_read(const char *path, gpdm_skel *skel_out, gpdm_motion *m_out, gpdm_err *err)
{
    memset(skel_out, 0, sizeof *skel_out);
    memset(m_out, 0, sizeof *m_out);
    bvh_lex lex, *L = &lex;
    memset(L, 0, sizeof *L);
    L->path = path;
    L->err = err;
    L->skel = skel_out;
    int rc = gpdm_text_open(&L->t, path, 0, err);
    if (rc) return rc;
    skel_out->kind = GPDM_SKEL_BVH;
    skel_out->length_unit = 1.0;
    skel_out->angles_in_degrees = 1;
    skel_name_from_path(path, skel_out->name);
    snprintf(skel_out->source, sizeof skel_out->source, "%s", path);

    char b[48];
    int line;
    char *tk = lex_next(L, &line);
    if (!is_kw(tk, "HIERARCHY")) {
        rc = PERR(line, "expected HIERARCHY at the start of a BVH file, got '%s'", shown(tk, b));
        goto fail;
    }
    tk = lex_next(L, &line);
    if (is_kw(tk, "MOTION") || !tk) {
        rc = PERR(line, "no ROOT joint in HIERARCHY (0 joints)");
        goto fail;
    }
    if (!is_kw(tk, "ROOT")) {
        rc = PERR(line, "expected ROOT after HIERARCHY, got '%s'", shown(tk, b));
        goto fail;
    }
    int nl;
    char *nm = lex_next(L, &nl);
    if (bad_name(nm)) {
        rc = PERR(nl, "ROOT without a name (got '%s')", shown(nm, b));
        goto fail;
    }
    rc = parse_joint(L, -1, nm, nl, 0, 0);
    if (rc) goto fail;
    tk = lex_next(L, &line);
    if (!tk) {
        rc = PERR(line, "unexpected end of file: no MOTION section");
        goto fail;
    }
    if (is_kw(tk, "ROOT")) {
        rc = PERR(line, "second ROOT: only one skeleton (ROOT) per BVH file is supported");
        goto fail;
    }
    if (is_kw(tk, "}")) {
        rc = PERR(line, "'}' without a matching '{'");
        goto fail;
    }
    if (!is_kw(tk, "MOTION")) {
        rc = PERR(line, "unknown keyword '%s' (expected MOTION)", shown(tk, b));
        goto fail;
    }
    rc = bvh_read_motion(L, m_out);
    if (rc) goto fail;
    gpdm_text_close(&L->t);
    return GPDM_OK;
fail:
    gpdm_text_close(&L->t);
    gpdm_skel_free(skel_out);
    gpdm_motion_free(m_out);
    memset(skel_out, 0, sizeof *skel_out);
    memset(m_out, 0, sizeof *m_out);
    return rc;
}

/* ---- writer ---------------------------------------------------------------------------- */

/* Fewest of 15, 16, 17 significant digits that read back to exactly v. */
static void fmt_exact(char *buf, size_t n, double v)
{
    for (int p = 15; p <= 17; p++) {
        snprintf(buf, n, "%.*g", p, v);
        if (p == 17 || strtod(buf, NULL) == v) return;
    }
}

static int name_ok(const char *s)
{
    size_t n = strnlen(s, GPDM_NAME_MAX);
    if (n == 0 || n >= GPDM_NAME_MAX) return 0;
    for (size_t i = 0; i < n; i++) {
        unsigned char c = (unsigned char)s[i];
        if (c <= 32 || c == 127 || c == '{' || c == '}') return 0;
    }
    return 1;
}

static int bvh_check(const char *path, const gpdm_skel *s, const gpdm_motion *m, gpdm_err *err)
{
    if (s->kind != GPDM_SKEL_BVH)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: skeleton '%s' is of ASF kind (axis pre-rotations): convert it "
                            "with gpdm_convert_to_bvh before writing BVH", path, s->name);
    if (s->njoints < 1 || !s->joints)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: skeleton has no joints", path);
    int total = 0;
    for (int j = 0; j < s->njoints; j++) {
        const gpdm_joint *jt = &s->joints[j];
        if (!name_ok(jt->name))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: joint %d has an empty, too long or blank-containing name",
                                path, j);
        if ((j == 0) != (jt->parent < 0) || jt->parent >= j)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: joint '%s': BVH needs one root first and every parent "
                                "before its children", path, jt->name);
        if (jt->nchan < 0 || jt->nchan > 6)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: joint '%s' has %d channels", path,
                                jt->name, jt->nchan);
        if (jt->is_end && (jt->nchan != 0 || j == 0))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: end site '%s' cannot have channels or be the root", path,
                                jt->name);
        if (jt->parent >= 0 && s->joints[jt->parent].is_end)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: joint '%s' is a child of end site '%s'", path, jt->name,
                                s->joints[jt->parent].name);
        for (int k = 0; k < jt->nchan; k++) {
            if ((unsigned)jt->chan[k] > GPDM_CH_RZ)
                return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: joint '%s' has a bad channel",
                                    path, jt->name);
            for (int q = 0; q < k; q++)
                if (jt->chan[q] == jt->chan[k])
                    return gpdm_err_set(err, GPDM_ERR_INVALID,
                                        "%s: joint '%s' lists channel %s twice", path, jt->name,
                                        gpdm_chan_bvh_name(jt->chan[k]));
        }
        if (jt->nchan > 0 && (jt->chan_first < 0 || jt->chan_first > s->nchan - jt->nchan))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "%s: joint '%s' channels lie outside the frame", path, jt->name);
        total += jt->nchan;
        for (int i = 0; i < 3; i++)
            if (!isfinite(jt->offset[i]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC, "%s: OFFSET of '%s' is not finite",
                                    path, jt->name);
        if (!jt->is_end)
            for (int q = 0; q < j; q++)
                if (!s->joints[q].is_end && strcmp(s->joints[q].name, jt->name) == 0)
                    return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: duplicate joint name '%s'",
                                        path, jt->name);
    }
    if (total != s->nchan)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "%s: skeleton nchan %d differs from the sum of joint channels %d",
                            path, s->nchan, total);
    if (!m || m->nchan != s->nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "%s: motion has %d channels per frame, skeleton '%s' has %d", path,
                            m ? m->nchan : -1, s->name, s->nchan);
    if (m->nframes < 0 || (m->nframes > 0 && m->nchan > 0 && !m->data))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: motion without data", path);
    if (!isfinite(m->frame_time) || !(m->frame_time > 0))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "%s: frame time %g must be finite and > 0",
                            path, m->frame_time);
    for (int f = 0; f < m->nframes; f++)
        for (int c = 0; c < m->nchan; c++)
            if (!isfinite(m->data[(size_t)f * (size_t)m->nchan + (size_t)c]))
                return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                    "%s: frame %d channel %d is not finite: nothing written",
                                    path, f + 1, c + 1);
    return GPDM_OK;
}

static void indent(FILE *fp, int depth)
{
    for (int i = 0; i < depth; i++) fputc('\t', fp);
}

/* first[j] / next[j]: first child of j and next sibling, -1 for none, children in index
 * order. */
static void child_lists(const gpdm_skel *skel, int *first, int *next)
{
    int n = skel->njoints;
    for (int j = 0; j < n; j++) first[j] = next[j] = -1;
    for (int j = n - 1; j > 0; j--) { /* children in index order */
        int p = skel->joints[j].parent;
        next[j] = first[p];
        first[p] = j;
    }
}

/* Refuses a skeleton nested deeper than the reader accepts; depth[] is scratch. */
static int check_depth(const char *path, const gpdm_skel *skel, int *depth, gpdm_err *err)
{
    depth[0] = 0;
    for (int j = 1; j < skel->njoints; j++) {
        depth[j] = depth[skel->joints[j].parent] + 1;
        if (depth[j] > BVH_MAX_DEPTH)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: skeleton nested deeper than %d", path,
                                BVH_MAX_DEPTH);
    }
    return GPDM_OK;
}

/* The header of joint jt (index j) at depth d: name, '{', OFFSET and CHANNELS. */
static void write_joint_head(FILE *fp, const gpdm_joint *jt, int j, int d)
{
    char num[64];
    indent(fp, d);
    if (jt->is_end)
        fputs("End Site\n", fp);
    else
        fprintf(fp, "%s %s\n", j == 0 ? "ROOT" : "JOINT", jt->name);
    indent(fp, d);
    fputs("{\n", fp);
    indent(fp, d + 1);
    fputs("OFFSET", fp);
    for (int i = 0; i < 3; i++) {
        fmt_exact(num, sizeof num, jt->offset[i]);
        fprintf(fp, " %s", num);
    }
    fputc('\n', fp);
    if (!jt->is_end) {
        indent(fp, d + 1);
        fprintf(fp, "CHANNELS %d", jt->nchan);
        for (int k = 0; k < jt->nchan; k++)
            fprintf(fp, " %s", gpdm_chan_bvh_name(jt->chan[k]));
        fputc('\n', fp);
    }
}

/* The HIERARCHY section, depth first (first/next from child_lists; cursor and stack are
 * scratch of njoints). order[] gets the joints with channels in written order; returns
 * their count. */
static int write_hierarchy(FILE *fp, const gpdm_skel *skel, const int *first, const int *next,
                           int *cursor, int *stack, int *order)
{
    int norder = 0, n = skel->njoints;
    fputs("HIERARCHY\n", fp);
    int sp = 0;
    stack[sp++] = 0;
    cursor[0] = -2; /* -2: not opened yet */
    for (int j = 1; j < n; j++) cursor[j] = -2;
    while (sp > 0) {
        int j = stack[sp - 1], d = sp - 1;
        const gpdm_joint *jt = &skel->joints[j];
        if (cursor[j] == -2) {
            write_joint_head(fp, jt, j, d);
            if (!jt->is_end) order[norder++] = j;
            cursor[j] = first[j];
            continue;
        }
        int c = cursor[j];
        if (c >= 0) {
            cursor[j] = next[c];
            stack[sp++] = c;
        } else {
            indent(fp, d);
            fputs("}\n", fp);
            sp--;
        }
    }
    return norder;
}

/* The MOTION section: one line per frame, the channels of order[0..norder) in turn. */
static void write_motion(FILE *fp, const gpdm_skel *skel, const gpdm_motion *m, const int *order,
                         int norder)
{
    char num[64];
    fputs("MOTION\n", fp);
    fprintf(fp, "Frames: %d\n", m->nframes);
    snprintf(num, sizeof num, "%.8g", m->frame_time);
    if (strtod(num, NULL) != m->frame_time) fmt_exact(num, sizeof num, m->frame_time);
    fprintf(fp, "Frame Time: %s\n", num);
    for (int f = 0; f < m->nframes; f++) {
        const double *row = m->data + (size_t)f * (size_t)m->nchan;
        int firstval = 1;
        for (int o = 0; o < norder; o++) {
            const gpdm_joint *jt = &skel->joints[order[o]];
            for (int k = 0; k < jt->nchan; k++) {
                fmt_exact(num, sizeof num, row[jt->chan_first + k]);
                if (!firstval) fputc(' ', fp);
                fputs(num, fp);
                firstval = 0;
            }
        }
        fputc('\n', fp);
    }
}

int gpdm_bvh_write(const char *path, const gpdm_skel *skel, const gpdm_motion *m, gpdm_err *err)
{
    int rc = bvh_check(path, skel, m, err);
    if (rc) return rc;
    int n = skel->njoints;
    int *first = malloc((size_t)n * sizeof(int)), *next = malloc((size_t)n * sizeof(int));
    int *cursor = malloc((size_t)n * sizeof(int)), *stack = malloc((size_t)n * sizeof(int));
    int *order = malloc((size_t)n * sizeof(int)); /* joints in written order */
    gpdm_afile af;
    memset(&af, 0, sizeof af);
    if (!first || !next || !cursor || !stack || !order) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
        goto done;
    }
    child_lists(skel, first, next);
    /* depth check before opening the file (cursor reused as scratch) */
    rc = check_depth(path, skel, cursor, err);
    if (rc) goto done;
    rc = gpdm_afile_open(&af, path, err);
    if (rc) goto done;
    int norder = write_hierarchy(af.fp, skel, first, next, cursor, stack, order);
    write_motion(af.fp, skel, m, order, norder);
    rc = gpdm_afile_commit(&af, err);
done:
    if (rc) gpdm_afile_abort(&af);
    free(first);
    free(next);
    free(cursor);
    free(stack);
    free(order);
    return rc;
}
