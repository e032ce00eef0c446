/* mocap_asf: Acclaim ASF skeleton reader (see mocap_asf.h for the model built). */
#include "mocap/mocap_asf.h"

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

#define ASF_NAME_MAX (GPDM_NAME_MAX - 1) /* 63 characters */

typedef struct asf_bone {
    char name[GPDM_NAME_MAX];
    int name_line;
    int begin_line;
    int id, have_id;
    double dir[3];
    int have_dir;
    double length;
    int have_len;
    double axis[3];
    char axis_order[4];
    int have_axis;
    int nchan;
    gpdm_chan chan[6];
    int have_dof;
    int nlim;
    double lim[6][2];
    int lim_line;   /* line of the `limits` keyword, 0 when none */
    int parent;     /* node index (0 = root, bone b = b + 1); -1 while unknown */
    int *kids;      /* node indices of children, in hierarchy order */
    int nkids, capkids;
} asf_bone;

typedef struct asf_parse {
    const char *path;
    gpdm_text t;
    gpdm_err *err;
    /* :units */
    double length_unit;
    int degrees;
    int units_line;
    /* :name */
    char name[GPDM_NAME_MAX];
    /* :root */
    int have_root;
    int root_nchan;
    gpdm_chan root_chan[6];
    int have_order;
    char root_axis[4];
    int have_root_axis;
    double root_pos[3], root_ori[3];
    int root_line;
    /* root's children (node indices) */
    int *root_kids;
    int nroot_kids, caproot_kids;
    /* :bonedata */
    int have_bonedata;
    asf_bone *bones;
    int nbones, capbones;
    /* :hierarchy */
    int have_hier;
    int hier_done; /* saw the `end` of the hierarchy */
} asf_parse;

/* ---- small helpers ------------------------------------------------------------------ */

/* Copy of a token safe for a one-line message: at most 40 bytes, non-printable bytes as '?'. */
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

/* Byte offset of the first byte that makes the line invalid UTF-8 or a control
 * character (other than TAB), or -1 when the line is clean text. */
static long bad_text_at(const char *s)
{
    const unsigned char *p = (const unsigned char *)s;
    long i = 0;
    while (p[i]) {
        unsigned c = p[i];
        if (c < 0x80) {
            if ((c < 0x20 && c != '\t') || c == 0x7f) return i;
            i++;
            continue;
        }
        int n;
        unsigned min;
        if (c >= 0xc2 && c <= 0xdf) n = 1, min = 0x80;
        else if (c >= 0xe0 && c <= 0xef) n = 2, min = 0x800;
        else if (c >= 0xf0 && c <= 0xf4) n = 3, min = 0x10000;
        else return i;
        unsigned cp = c & (0x3fu >> n);
        for (int k = 1; k <= n; k++) {
            if ((p[i + k] & 0xc0) != 0x80) return i;
            cp = (cp << 6) | (p[i + k] & 0x3fu);
        }
        if (cp < min || cp > 0x10ffff || (cp >= 0xd800 && cp <= 0xdfff)) return i;
        i += n + 1;
    }
    return -1;
}

static int perr(asf_parse *P, int code, int line, const char *fmt, ...) GPDM_PRINTF(4, 5);

static int perr(asf_parse *P, int code, int line, const char *fmt, ...)
{
    char what[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(what, sizeof what, fmt, ap);
    va_end(ap);
    return gpdm_err_set(P->err, code, "%s:%d: %s", P->path, line, what);
}

static int push_int(int **a, int *n, int *cap)
{
    if (*n < *cap) return 0;
    int nc = *cap ? *cap * 2 : 4;
    int *na = realloc(*a, (size_t)nc * sizeof *na);
    if (!na) return -1;
    *a = na;
    *cap = nc;
    return 0;
}

static int parse_order(const char *tok, char out[4])
{
    if (!tok || strlen(tok) != 3) return 0;
    int seen[3] = {0, 0, 0};
    for (int i = 0; i < 3; i++) {
        char c = tok[i];
        if (c >= 'a' && c <= 'z') c = (char)(c - 'a' + 'A');
        if (c < 'X' || c > 'Z' || seen[c - 'X']) return 0;
        seen[c - 'X'] = 1;
        out[i] = c;
    }
    out[3] = '\0';
    return 1;
}

static int parse_chan(const char *tok, gpdm_chan *c)
{
    static const char *n[] = {"tx", "ty", "tz", "rx", "ry", "rz"};
    for (int i = 0; i < 6; i++)
        if (strcasecmp(tok, n[i]) == 0) {
            *c = (gpdm_chan)i;
            return 1;
        }
    return 0;
}

/* Reads exactly n numbers from the rest of the line; what names the keyword. */
static int read_numbers(asf_parse *P, char **rest, const char *what, double *v, int n)
{
    char b[48];
    int got = 0;
    char *tok;
    while ((tok = gpdm_tok(rest))) {
        if (got == n)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "%s takes %d number%s, found more ('%s')",
                        what, n, n == 1 ? "" : "s", q(tok, b));
        if (!gpdm_parse_double(tok, &v[got]))
            return perr(P, GPDM_ERR_PARSE, P->t.line, "bad number '%s' in %s", q(tok, b), what);
        got++;
    }
    if (got != n)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "%s takes %d number%s, found %d", what, n,
                    n == 1 ? "" : "s", got);
    return GPDM_OK;
}

static int no_more(asf_parse *P, char **rest, const char *what)
{
    char b[48];
    char *tok = gpdm_tok(rest);
    if (tok)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "unexpected '%s' after %s", q(tok, b), what);
    return GPDM_OK;
}

/* Next line that is not blank and not a '#' comment, checked for clean text; *s gets the
 * line with leading blanks skipped. Returns 1 with a line, 0 at end of file, <0 error
 * (the status, negated to keep it apart). */
static int next_line(asf_parse *P, char **s, int *st)
{
    char *l;
    *st = GPDM_OK;
    while ((l = gpdm_text_next(&P->t))) {
        long bad = bad_text_at(l);
        if (bad >= 0) {
            *st = perr(P, GPDM_ERR_PARSE, P->t.line,
                       "not UTF-8 text (byte 0x%02x at column %ld)",
                       (unsigned)(unsigned char)l[bad], bad + 1);
            return -1;
        }
        while (*l == ' ' || *l == '\t') l++;
        if (*l == '\0' || *l == '#') continue;
        *s = l;
        return 1;
    }
    return 0;
}

static int find_bone(const asf_parse *P, const char *name)
{
    for (int b = 0; b < P->nbones; b++)
        if (strcmp(P->bones[b].name, name) == 0) return b;
    return -1;
}

/* ---- limits: "(lo hi)" pairs, possibly over several lines ------------------------- */

static int is_inf_word(const char *s, double *v)
{
    const char *p = s;
    double sign = 1.0;
    if (*p == '+' || *p == '-') sign = *p++ == '-' ? -1.0 : 1.0;
    if (strcasecmp(p, "inf") == 0 || strcasecmp(p, "infinity") == 0) {
        *v = sign * HUGE_VAL;
        return 1;
    }
    return 0;
}

/* Parses pairs from s (one line). Returns status. */
static int limits_scan(asf_parse *P, asf_bone *B, char *s)
{
    char b[48];
    for (;;) {
        while (*s == ' ' || *s == '\t') s++;
        if (!*s) return GPDM_OK;
        if (*s != '(')
            return perr(P, GPDM_ERR_PARSE, P->t.line, "limits: expected '(' at '%s'", q(s, b));
        s++;
        double v[2];
        for (int k = 0; k < 2; k++) {
            while (*s == ' ' || *s == '\t') s++;
            char *e = s;
            while (*e && *e != ' ' && *e != '\t' && *e != ')' && *e != '(') e++;
            char num[64];
            size_t len = (size_t)(e - s);
            if (len == 0)
                return perr(P, GPDM_ERR_PARSE, P->t.line,
                            "limits: a pair needs 2 numbers '(lo hi)', found %d", k);
            if (len >= sizeof num) len = sizeof num - 1;
            memcpy(num, s, len);
            num[len] = '\0';
            if (!gpdm_parse_double(num, &v[k]) && !is_inf_word(num, &v[k]))
                return perr(P, GPDM_ERR_PARSE, P->t.line, "bad number '%s' in limits", q(num, b));
            s = e;
        }
        while (*s == ' ' || *s == '\t') s++;
        if (*s != ')')
            return perr(P, GPDM_ERR_PARSE, P->t.line,
                        "limits: a pair needs exactly 2 numbers '(lo hi)'%s", *s ? "" : ", no ')'");
        s++;
        if (B->nlim >= 6)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "limits: more than 6 pairs");
        B->lim[B->nlim][0] = v[0];
        B->lim[B->nlim][1] = v[1];
        B->nlim++;
    }
}

/* ---- sections ----------------------------------------------------------------------- */

static int parse_units(asf_parse *P, char *s)
{
    char b[48];
    char *rest = s;
    char *key = gpdm_tok(&rest);
    double v;
    if (strcasecmp(key, "mass") == 0) {
        return read_numbers(P, &rest, "mass", &v, 1);
    } else if (strcasecmp(key, "length") == 0) {
        int st = read_numbers(P, &rest, "length", &v, 1);
        if (st) return st;
        if (!(v > 0))
            return perr(P, GPDM_ERR_PARSE, P->t.line, "units length must be positive, got %g", v);
        P->length_unit = v;
    } else if (strcasecmp(key, "angle") == 0) {
        char *u = gpdm_tok(&rest);
        if (!u) return perr(P, GPDM_ERR_PARSE, P->t.line, "angle needs 'deg' or 'rad'");
        if (strcasecmp(u, "deg") == 0 || strcasecmp(u, "degrees") == 0) P->degrees = 1;
        else if (strcasecmp(u, "rad") == 0 || strcasecmp(u, "radians") == 0) P->degrees = 0;
        else
            return perr(P, GPDM_ERR_PARSE, P->t.line, "unknown angle unit '%s' (deg or rad)",
                        q(u, b));
        return no_more(P, &rest, "angle unit");
    } else {
        return perr(P, GPDM_ERR_PARSE, P->t.line, "unknown :units entry '%s'", q(key, b));
    }
    return GPDM_OK;
}

static int parse_root(asf_parse *P, char *s)
{
    char b[48];
    char *rest = s;
    char *key = gpdm_tok(&rest);
    if (strcasecmp(key, "order") == 0) {
        if (P->have_order) return perr(P, GPDM_ERR_PARSE, P->t.line, "root order given twice");
        P->have_order = 1;
        char *tok;
        while ((tok = gpdm_tok(&rest))) {
            gpdm_chan c;
            if (!parse_chan(tok, &c))
                return perr(P, GPDM_ERR_PARSE, P->t.line, "unknown root channel '%s'", q(tok, b));
            for (int i = 0; i < P->root_nchan; i++)
                if (P->root_chan[i] == c)
                    return perr(P, GPDM_ERR_PARSE, P->t.line, "root channel '%s' listed twice",
                                q(tok, b));
            P->root_chan[P->root_nchan++] = c;
        }
        if (P->root_nchan == 0)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "root order lists no channels");
    } else if (strcasecmp(key, "axis") == 0) {
        char *tok = gpdm_tok(&rest);
        if (!tok) return perr(P, GPDM_ERR_PARSE, P->t.line, "root axis needs an order like XYZ");
        if (!parse_order(tok, P->root_axis))
            return perr(P, GPDM_ERR_PARSE, P->t.line,
                        "bad axis order '%s' (want a permutation of XYZ)", q(tok, b));
        P->have_root_axis = 1;
        return no_more(P, &rest, "root axis");
    } else if (strcasecmp(key, "position") == 0) {
        return read_numbers(P, &rest, "root position", P->root_pos, 3);
    } else if (strcasecmp(key, "orientation") == 0) {
        return read_numbers(P, &rest, "root orientation", P->root_ori, 3);
    } else {
        return perr(P, GPDM_ERR_PARSE, P->t.line, "unknown :root entry '%s'", q(key, b));
    }
    return GPDM_OK;
}

/* ---- one bone of :bonedata ---------------------------------------------------------- */

/* A new, empty bone at the end of P->bones (its block begins at begin_line), or NULL when
 * out of memory (*st says so). */
static asf_bone *new_bone(asf_parse *P, int begin_line, int *st)
{
    if (P->nbones == P->capbones) {
        int nc = P->capbones ? P->capbones * 2 : 32;
        asf_bone *nb = realloc(P->bones, (size_t)nc * sizeof *nb);
        if (!nb) {
            *st = perr(P, GPDM_ERR_NOMEM, begin_line, "out of memory");
            return NULL;
        }
        P->bones = nb;
        P->capbones = nc;
    }
    asf_bone *B = &P->bones[P->nbones];
    memset(B, 0, sizeof *B);
    B->parent = -1;
    B->begin_line = begin_line;
    P->nbones++; /* owned from now on (kids freed at cleanup) */
    *st = GPDM_OK;
    return B;
}

/* "id N": the rest of the line is in *rest. */
static int bone_id(asf_parse *P, asf_bone *B, char **rest)
{
    char b[48];
    if (B->have_id) return perr(P, GPDM_ERR_PARSE, P->t.line, "bone id given twice");
    char *tok = gpdm_tok(rest);
    long id;
    if (!tok) return perr(P, GPDM_ERR_PARSE, P->t.line, "id needs a number");
    if (!gpdm_parse_int(tok, &id) || id < 0 || id > 1000000000)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "bad bone id '%s'", q(tok, b));
    B->id = (int)id;
    B->have_id = 1;
    return no_more(P, rest, "id");
}

/* "name NAME": unique among the bones, not "root". */
static int bone_name(asf_parse *P, asf_bone *B, char **rest)
{
    char b[48];
    if (B->name_line) return perr(P, GPDM_ERR_PARSE, P->t.line, "bone name given twice");
    char *tok = gpdm_tok(rest);
    if (!tok) return perr(P, GPDM_ERR_PARSE, P->t.line, "name needs a value");
    size_t len = strlen(tok);
    if (len > ASF_NAME_MAX)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "bone name too long (%zu chars, max %d)", len,
                    ASF_NAME_MAX);
    if (strcmp(tok, "root") == 0)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "a bone cannot be called 'root'");
    if (find_bone(P, tok) >= 0)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "duplicate bone name '%s' (first at line %d)",
                    q(tok, b), P->bones[find_bone(P, tok)].name_line);
    memcpy(B->name, tok, len + 1);
    B->name_line = P->t.line;
    return no_more(P, rest, "name");
}

/* "direction X Y Z": normalised unless already a unit vector to 1e-3. */
static int bone_direction(asf_parse *P, asf_bone *B, char **rest)
{
    int st;
    if (B->have_dir) return perr(P, GPDM_ERR_PARSE, P->t.line, "direction given twice");
    if ((st = read_numbers(P, rest, "direction", B->dir, 3))) return st;
    double n = sqrt(B->dir[0] * B->dir[0] + B->dir[1] * B->dir[1] + B->dir[2] * B->dir[2]);
    if (!(n > 1e-12) || !isfinite(n))
        return perr(P, GPDM_ERR_PARSE, P->t.line, "direction has zero length");
    if (fabs(n - 1.0) > 1e-3) /* keep the file's (rounded) unit vectors as they are */
        for (int i = 0; i < 3; i++)
            B->dir[i] /= n;
    B->have_dir = 1;
    return GPDM_OK;
}

/* "length L", L >= 0. */
static int bone_length(asf_parse *P, asf_bone *B, char **rest)
{
    int st;
    if (B->have_len) return perr(P, GPDM_ERR_PARSE, P->t.line, "length given twice");
    if ((st = read_numbers(P, rest, "length", &B->length, 1))) return st;
    if (B->length < 0)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "negative bone length %g", B->length);
    B->have_len = 1;
    return GPDM_OK;
}

/* "axis A B C XYZ": three angles and their order. */
static int bone_axis(asf_parse *P, asf_bone *B, char **rest)
{
    char b[48];
    int st;
    if (B->have_axis) return perr(P, GPDM_ERR_PARSE, P->t.line, "axis given twice");
    char *tok;
    int got = 0;
    while (got < 3 && (tok = gpdm_tok(rest))) {
        char ord[4];
        if (!gpdm_parse_double(tok, &B->axis[got]))
            return perr(P, GPDM_ERR_PARSE, P->t.line,
                        parse_order(tok, ord) ? "axis takes 3 angles before its order '%s'"
                                              : "bad number '%s' in axis",
                        q(tok, b));
        got++;
    }
    if (got < 3)
        return perr(P, GPDM_ERR_PARSE, P->t.line,
                    "axis takes 3 angles and an order (axis A B C XYZ), found %d numbers", got);
    tok = gpdm_tok(rest);
    if (!tok) return perr(P, GPDM_ERR_PARSE, P->t.line, "axis needs an order after its 3 angles");
    if (!parse_order(tok, B->axis_order))
        return perr(P, GPDM_ERR_PARSE, P->t.line, "bad axis order '%s' (want a permutation of XYZ)",
                    q(tok, b));
    if ((st = no_more(P, rest, "axis order"))) return st;
    B->have_axis = 1;
    return GPDM_OK;
}

/* "dof rx ry ...": distinct channels, at least one. */
static int bone_dof(asf_parse *P, asf_bone *B, char **rest)
{
    char b[48];
    if (B->have_dof) return perr(P, GPDM_ERR_PARSE, P->t.line, "dof given twice");
    B->have_dof = 1;
    char *tok;
    while ((tok = gpdm_tok(rest))) {
        gpdm_chan c;
        if (strcasecmp(tok, "l") == 0)
            return perr(P, GPDM_ERR_UNSUPPORTED, P->t.line,
                        "unsupported dof 'l' (bone length channel)");
        if (!parse_chan(tok, &c))
            return perr(P, GPDM_ERR_PARSE, P->t.line, "unknown dof '%s' (want rx ry rz tx ty tz)",
                        q(tok, b));
        for (int i = 0; i < B->nchan; i++)
            if (B->chan[i] == c)
                return perr(P, GPDM_ERR_PARSE, P->t.line, "dof '%s' listed twice", q(tok, b));
        B->chan[B->nchan++] = c;
    }
    if (B->nchan == 0) return perr(P, GPDM_ERR_PARSE, P->t.line, "dof lists nothing");
    return GPDM_OK;
}

/* "limits (lo hi) ...": the pairs on the rest of the line and on the continuation lines
 * that follow (those starting with '('). */
static int bone_limits(asf_parse *P, asf_bone *B, char *rest)
{
    int st;
    char *s;
    if (B->lim_line) return perr(P, GPDM_ERR_PARSE, P->t.line, "limits given twice");
    B->lim_line = P->t.line;
    if ((st = limits_scan(P, B, rest))) return st;
    for (;;) { /* continuation lines start with '(' */
        int r2 = next_line(P, &s, &st);
        if (r2 < 0) return st;
        if (r2 == 0) break; /* reported by the caller's loop */
        if (*s != '(') {
            gpdm_text_unget(&P->t);
            break;
        }
        if ((st = limits_scan(P, B, s))) return st;
    }
    if (B->nlim == 0) return perr(P, GPDM_ERR_PARSE, B->lim_line, "limits lists no pairs");
    return GPDM_OK;
}

/* One entry line of the bone block (begun at begin_line) other than "end": key and the rest
 * of the line in rest. */
static int bone_entry(asf_parse *P, asf_bone *B, const char *key, char *rest, int begin_line)
{
    char b[48];
    if (strcmp(key, "begin") == 0)
        return perr(P, GPDM_ERR_PARSE, P->t.line,
                    "'begin' inside the bone block opened at line %d (no 'end')", begin_line);
    if (strcmp(key, "id") == 0) return bone_id(P, B, &rest);
    if (strcmp(key, "name") == 0) return bone_name(P, B, &rest);
    if (strcmp(key, "direction") == 0) return bone_direction(P, B, &rest);
    if (strcmp(key, "length") == 0) return bone_length(P, B, &rest);
    if (strcmp(key, "axis") == 0) return bone_axis(P, B, &rest);
    if (strcmp(key, "dof") == 0) return bone_dof(P, B, &rest);
    if (strcmp(key, "limits") == 0) return bone_limits(P, B, rest);
    if (strcmp(key, "bodymass") == 0 || strcmp(key, "cofmass") == 0) {
        double v;
        return read_numbers(P, &rest, key, &v, 1);
    }
    return perr(P, GPDM_ERR_PARSE, P->t.line, "unknown bone entry '%s'", q(key, b));
}

/* The checks at the bone block's 'end' (read at end_line). */
static int bone_complete(asf_parse *P, asf_bone *B, int begin_line, int end_line)
{
    if (!B->name_line)
        return perr(P, GPDM_ERR_PARSE, end_line, "bone (begin at line %d) has no name", begin_line);
    if (!B->have_dir)
        return perr(P, GPDM_ERR_PARSE, end_line, "bone '%s' has no direction", B->name);
    if (!B->have_len) return perr(P, GPDM_ERR_PARSE, end_line, "bone '%s' has no length", B->name);
    if (!B->have_axis) return perr(P, GPDM_ERR_PARSE, end_line, "bone '%s' has no axis", B->name);
    if (B->lim_line && B->nlim != B->nchan)
        return perr(P, GPDM_ERR_PARSE, B->lim_line, "bone '%s' has %d limits for %d dof", B->name,
                    B->nlim, B->nchan);
    if (!B->have_id) B->id = P->nbones;
    return GPDM_OK;
}

/* One begin ... end block; the `begin` line has been read. */
static int parse_bone(asf_parse *P)
{
    int begin_line = P->t.line, st;
    asf_bone *B = new_bone(P, begin_line, &st);
    if (!B) return st;
    char *s;
    for (;;) {
        int r = next_line(P, &s, &st);
        if (r < 0) return st;
        if (r == 0)
            return perr(P, GPDM_ERR_PARSE, P->t.line,
                        "file ends inside the bone 'begin' block opened at line %d (truncated?)",
                        begin_line);
        if (*s == ':')
            return perr(P, GPDM_ERR_PARSE, P->t.line,
                        "new section inside the bone 'begin' block opened at line %d (no 'end')",
                        begin_line);
        char *rest = s;
        char *key = gpdm_tok(&rest);
        if (strcmp(key, "end") == 0) {
            if ((st = no_more(P, &rest, "end"))) return st;
            break;
        }
        if ((st = bone_entry(P, B, key, rest, begin_line))) return st;
    }
    return bone_complete(P, B, begin_line, P->t.line);
}

/* One hierarchy line "parent child child ...". */
static int parse_hier_line(asf_parse *P, const char *ptok, char *rest)
{
    char b[48];
    int pnode;
    if (strcmp(ptok, "root") == 0) {
        pnode = 0;
    } else {
        int pb = find_bone(P, ptok);
        if (pb < 0)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "hierarchy names unknown bone '%s'", q(ptok, b));
        pnode = pb + 1;
    }
    char *ctok;
    int n = 0;
    while ((ctok = gpdm_tok(&rest))) {
        n++;
        if (strcmp(ctok, "root") == 0)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "root cannot be a child in the hierarchy");
        int cb = find_bone(P, ctok);
        if (cb < 0)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "hierarchy names unknown bone '%s'", q(ctok, b));
        asf_bone *C = &P->bones[cb];
        if (pnode == cb + 1)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "bone '%s' is its own parent (a cycle)", C->name);
        if (C->parent >= 0)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "bone '%s' has two parents ('%s' and '%s')",
                        C->name, C->parent == 0 ? "root" : P->bones[C->parent - 1].name,
                        pnode == 0 ? "root" : P->bones[pnode - 1].name);
        /* a cycle: the child is the parent itself or one of its ancestors */
        for (int a = pnode; a > 0; a = P->bones[a - 1].parent) {
            if (a == cb + 1)
                return perr(P, GPDM_ERR_PARSE, P->t.line, "hierarchy has a cycle through bone '%s'",
                            C->name);
            if (P->bones[a - 1].parent < 0) break;
        }
        C->parent = pnode;
        int **kids = pnode == 0 ? &P->root_kids : &P->bones[pnode - 1].kids;
        int *nk = pnode == 0 ? &P->nroot_kids : &P->bones[pnode - 1].nkids;
        int *ck = pnode == 0 ? &P->caproot_kids : &P->bones[pnode - 1].capkids;
        if (push_int(kids, nk, ck)) return perr(P, GPDM_ERR_NOMEM, P->t.line, "out of memory");
        (*kids)[(*nk)++] = cb + 1;
    }
    if (n == 0)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "hierarchy line names '%s' but no children",
                    q(ptok, b));
    return GPDM_OK;
}

/* ---- building the gpdm_skel --------------------------------------------------------- */

static double rad2deg(double v, int degrees) { return degrees ? v : v * (180.0 / M_PI); }

/* The root joint: position, orientation axis and channels of :root. */
static int add_root_joint(asf_parse *P, gpdm_skel *out)
{
    gpdm_joint J;
    memset(&J, 0, sizeof J);
    snprintf(J.name, sizeof J.name, "root");
    J.parent = -1;
    memcpy(J.offset, P->root_pos, sizeof J.offset);
    for (int i = 0; i < 3; i++) J.axis_deg[i] = rad2deg(P->root_ori[i], P->degrees);
    memcpy(J.axis_order, P->root_axis, 4);
    gpdm_euler_to_mat(J.axis_order, J.axis_deg, 1, J.C);
    J.nchan = P->root_nchan;
    memcpy(J.chan, P->root_chan, sizeof J.chan);
    if (gpdm_skel_add_joint(out, &J) < 0) return perr(P, GPDM_ERR_NOMEM, P->t.line, "out of memory");
    return GPDM_OK;
}

/* The joint of bone B, a child of node (0 = root, else bone node - 1) whose joint index is
 * parent: it sits at the tip of its parent bone. */
static void bone_joint(const asf_parse *P, const asf_bone *B, int node, int parent, gpdm_joint *J)
{
    memset(J, 0, sizeof *J);
    memcpy(J->name, B->name, sizeof J->name);
    J->parent = parent;
    if (node > 0) {
        const asf_bone *pb = &P->bones[node - 1];
        for (int i = 0; i < 3; i++)
            J->offset[i] = pb->dir[i] * pb->length;
    }
    for (int i = 0; i < 3; i++)
        J->axis_deg[i] = rad2deg(B->axis[i], P->degrees);
    memcpy(J->axis_order, B->axis_order, 4);
    gpdm_euler_to_mat(J->axis_order, J->axis_deg, 1, J->C);
    J->nchan = B->nchan;
    memcpy(J->chan, B->chan, sizeof J->chan);
    J->asf_id = B->id;
    memcpy(J->dir, B->dir, sizeof J->dir);
    J->length = B->length;
    J->has_limits = B->lim_line != 0;
    for (int k = 0; k < B->nlim; k++) {
        int rot = B->chan[k] >= GPDM_CH_RX;
        J->limits[k][0] = rot ? rad2deg(B->lim[k][0], P->degrees) : B->lim[k][0];
        J->limits[k][1] = rot ? rad2deg(B->lim[k][1], P->degrees) : B->lim[k][1];
    }
}

/* The end site "<name>_end" at the tip of leaf bone B, whose joint index is ji. */
static int add_end_site(asf_parse *P, gpdm_skel *out, const asf_bone *B, int ji)
{
    gpdm_joint E;
    memset(&E, 0, sizeof E);
    if (strlen(B->name) + 4 > ASF_NAME_MAX)
        return perr(P, GPDM_ERR_PARSE, B->name_line,
                    "bone name '%s' too long for its end site '<name>_end' (max %d chars)", B->name,
                    ASF_NAME_MAX - 4);
    size_t bl = strlen(B->name);
    memcpy(E.name, B->name, bl);
    memcpy(E.name + bl, "_end", 5);
    int other = find_bone(P, E.name);
    if (other >= 0)
        return perr(P, GPDM_ERR_PARSE, P->bones[other].name_line,
                    "bone name '%s' clashes with the end site of bone '%s'", E.name, B->name);
    E.parent = ji;
    E.is_end = 1;
    for (int i = 0; i < 3; i++)
        E.offset[i] = B->dir[i] * B->length;
    gpdm_mat3_identity(E.C);
    memcpy(E.axis_order, "XYZ", 4);
    memcpy(E.dir, B->dir, sizeof E.dir);
    if (gpdm_skel_add_joint(out, &E) < 0)
        return perr(P, GPDM_ERR_NOMEM, P->t.line, "out of memory");
    return GPDM_OK;
}

/* The bones' joints below the root, depth first in hierarchy order; stack holds 2 ints
 * (node, next kid) per level and jidx the joint index of each node (both n = nbones + 1). */
static int add_bone_joints(asf_parse *P, gpdm_skel *out, int *stack, int *jidx)
{
    gpdm_joint J;
    int st = GPDM_OK, sp = 0;
    jidx[0] = 0;
    stack[0] = 0;
    stack[1] = 0;
    sp = 1;
    while (sp > 0 && st == GPDM_OK) {
        int node = stack[2 * (sp - 1)], *next = &stack[2 * (sp - 1) + 1];
        int nk = node == 0 ? P->nroot_kids : P->bones[node - 1].nkids;
        const int *kids = node == 0 ? P->root_kids : P->bones[node - 1].kids;
        if (*next >= nk) {
            sp--;
            continue;
        }
        int kid = kids[(*next)++];
        const asf_bone *B = &P->bones[kid - 1];
        bone_joint(P, B, node, jidx[node], &J);
        int ji = gpdm_skel_add_joint(out, &J);
        if (ji < 0) {
            st = perr(P, GPDM_ERR_NOMEM, P->t.line, "out of memory");
            break;
        }
        jidx[kid] = ji;
        if (B->nkids > 0) {
            stack[2 * sp] = kid;
            stack[2 * sp + 1] = 0;
            sp++;
        } else if ((st = add_end_site(P, out, B, ji))) {
            break;
        }
    }
    return st;
}

static int build(asf_parse *P, gpdm_skel *out)
{
    for (int b = 0; b < P->nbones; b++)
        if (P->bones[b].parent < 0)
            return perr(P, GPDM_ERR_PARSE, P->bones[b].name_line,
                        "bone '%s' is not reachable from root (not a child in :hierarchy)",
                        P->bones[b].name);
    out->kind = GPDM_SKEL_ASF;
    snprintf(out->name, sizeof out->name, "%s", P->name);
    out->length_unit = P->length_unit;
    out->angles_in_degrees = P->degrees;
    snprintf(out->source, sizeof out->source, "%s", P->path);
    int st = add_root_joint(P, out);
    if (st) return st;

    /* iterative depth-first walk: stack of (node, next kid), joint index of each bone */
    int n = P->nbones + 1;
    int *stack = malloc((size_t)n * 2 * sizeof *stack);
    int *jidx = malloc((size_t)n * sizeof *jidx);
    if (!stack || !jidx) {
        free(stack);
        free(jidx);
        return perr(P, GPDM_ERR_NOMEM, P->t.line, "out of memory");
    }
    st = add_bone_joints(P, out, stack, jidx);
    free(stack);
    free(jidx);
    return st;
}

/* ---- the reader ------------------------------------------------------------------------ */

enum { SEC_NONE, SEC_VERSION, SEC_NAME, SEC_UNITS, SEC_DOC, SEC_ROOT, SEC_BONEDATA, SEC_HIER };

/* A section line ":name ..." (s): *sec gets the section; *hier_line the line of
 * :hierarchy. */
static int section_line(asf_parse *P, char *s, int *sec, int *hier_line)
{
    char b[48];
    int st;
    char *rest = s;
    char *key = gpdm_tok(&rest);
    if (strcmp(key, ":version") == 0) {
        *sec = SEC_VERSION; /* the value (if any) is not used */
    } else if (strcmp(key, ":name") == 0) {
        *sec = SEC_NAME;
        char *tok = gpdm_tok(&rest);
        if (tok) {
            if (strlen(tok) > ASF_NAME_MAX)
                return perr(P, GPDM_ERR_PARSE, P->t.line,
                            "skeleton name too long (%zu chars, max %d)", strlen(tok),
                            ASF_NAME_MAX);
            snprintf(P->name, sizeof P->name, "%s", tok);
        }
    } else if (strcmp(key, ":units") == 0) {
        *sec = SEC_UNITS;
        if (gpdm_tok(&rest))
            return perr(P, GPDM_ERR_PARSE, P->t.line, "put :units entries on their own lines");
    } else if (strcmp(key, ":documentation") == 0) {
        *sec = SEC_DOC;
    } else if (strcmp(key, ":root") == 0) {
        if (P->have_root) return perr(P, GPDM_ERR_PARSE, P->t.line, "second :root section");
        P->have_root = 1;
        P->root_line = P->t.line;
        *sec = SEC_ROOT;
    } else if (strcmp(key, ":bonedata") == 0) {
        if (P->have_bonedata) return perr(P, GPDM_ERR_PARSE, P->t.line, "second :bonedata section");
        P->have_bonedata = 1;
        *sec = SEC_BONEDATA;
    } else if (strcmp(key, ":hierarchy") == 0) {
        if (P->have_hier) return perr(P, GPDM_ERR_PARSE, P->t.line, "second :hierarchy section");
        if (!P->have_bonedata)
            return perr(P, GPDM_ERR_PARSE, P->t.line, ":hierarchy before :bonedata");
        P->have_hier = 1;
        *hier_line = P->t.line;
        *sec = SEC_HIER;
    } else {
        return perr(P, GPDM_ERR_PARSE, P->t.line, "unknown section '%s'", q(key, b));
    }
    if (*sec != SEC_VERSION && (st = no_more(P, &rest, key))) return st;
    return GPDM_OK;
}

/* A line of :bonedata (s): the 'begin' of a bone block, which is then read. */
static int bonedata_line(asf_parse *P, char *s)
{
    char b[48];
    int st;
    char *rest = s;
    char *key = gpdm_tok(&rest);
    if (strcmp(key, "begin") != 0)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "expected 'begin' in :bonedata, got '%s'",
                    q(key, b));
    if ((st = no_more(P, &rest, "begin"))) return st;
    return parse_bone(P);
}

/* A line of :hierarchy (s): 'begin' (*hier_begin_line gets its line), 'end' or a
 * "parent child ..." line. */
static int hierarchy_line(asf_parse *P, char *s, int *hier_begin_line)
{
    char b[48];
    int st;
    char *rest = s;
    char *key = gpdm_tok(&rest);
    if (P->hier_done)
        return perr(P, GPDM_ERR_PARSE, P->t.line, "text after the 'end' of :hierarchy: '%s'",
                    q(key, b));
    if (!*hier_begin_line) {
        if (strcmp(key, "begin") != 0)
            return perr(P, GPDM_ERR_PARSE, P->t.line, "expected 'begin' in :hierarchy, got '%s'",
                        q(key, b));
        *hier_begin_line = P->t.line;
        if ((st = no_more(P, &rest, "begin"))) return st;
    } else if (strcmp(key, "end") == 0) {
        P->hier_done = 1;
        if ((st = no_more(P, &rest, "end"))) return st;
    } else {
        if ((st = parse_hier_line(P, key, rest))) return st;
    }
    return GPDM_OK;
}

/* One line (s) that is not a section line, in section sec. */
static int section_body_line(asf_parse *P, int sec, char *s, int *hier_begin_line)
{
    char b[48];
    switch (sec) {
    case SEC_NONE:
        return perr(P, GPDM_ERR_PARSE, P->t.line, "text before the first section: '%s'", q(s, b));
    case SEC_VERSION:
    case SEC_NAME: return perr(P, GPDM_ERR_PARSE, P->t.line, "unexpected text '%s'", q(s, b));
    case SEC_DOC: break; /* free text */
    case SEC_UNITS: return parse_units(P, s);
    case SEC_ROOT: return parse_root(P, s);
    case SEC_BONEDATA: return bonedata_line(P, s);
    case SEC_HIER: return hierarchy_line(P, s, hier_begin_line);
    }
    return GPDM_OK;
}

/* The checks at the end of the file: every section there, :hierarchy (at hier_line, its
 * 'begin' at hier_begin_line) closed. */
static int file_complete(asf_parse *P, int hier_line, int hier_begin_line)
{
    int last = P->t.line > 0 ? P->t.line : 1;
    if (!P->have_root) return perr(P, GPDM_ERR_PARSE, last, "no :root section (truncated?)");
    if (!P->have_order) return perr(P, GPDM_ERR_PARSE, P->root_line, ":root has no 'order'");
    if (!P->have_root_axis) return perr(P, GPDM_ERR_PARSE, P->root_line, ":root has no 'axis'");
    if (!P->have_bonedata) return perr(P, GPDM_ERR_PARSE, last, "no :bonedata section (truncated?)");
    if (!P->have_hier) return perr(P, GPDM_ERR_PARSE, last, "no :hierarchy section (truncated?)");
    if (!hier_begin_line)
        return perr(P, GPDM_ERR_PARSE, last, ":hierarchy (line %d) has no 'begin' (truncated?)",
                    hier_line);
    if (!P->hier_done)
        return perr(P, GPDM_ERR_PARSE, last,
                    "file ends before the 'end' of :hierarchy (begin at line %d; truncated?)",
                    hier_begin_line);
    return GPDM_OK;
}

static int parse_file(asf_parse *P)
{
    int sec = SEC_NONE, st = GPDM_OK, hier_begin_line = 0;
    int hier_line = 0;
    char *s;
    for (;;) {
        int r = next_line(P, &s, &st);
        if (r < 0) return st;
        if (r == 0) break;
        if (*s == ':') {
            if (sec == SEC_HIER && !P->hier_done)
                return perr(P, GPDM_ERR_PARSE, P->t.line,
                            hier_begin_line
                                ? "new section before the 'end' of :hierarchy (begin at line %d)"
                                : "new section before the 'begin' of :hierarchy (at line %d)",
                            hier_begin_line ? hier_begin_line : hier_line);
            if ((st = section_line(P, s, &sec, &hier_line))) return st;
            continue;
        }
        if ((st = section_body_line(P, sec, s, &hier_begin_line))) return st;
    }
    return file_complete(P, hier_line, hier_begin_line);
}

int gpdm_asf_read(const char *path, gpdm_skel *out, gpdm_err *err)
{
    if (!out) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_asf_read: no output skeleton");
    memset(out, 0, sizeof *out);
    if (!path) return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_asf_read: no path");
    asf_parse *P = calloc(1, sizeof *P);
    if (!P) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    P->path = path;
    P->err = err;
    P->length_unit = 1.0;
    P->degrees = 1;
    int st = gpdm_text_open(&P->t, path, 0, err);
    if (st == GPDM_OK) st = parse_file(P);
    if (st == GPDM_OK) st = build(P, out);
    gpdm_text_close(&P->t);
    for (int b = 0; b < P->nbones; b++) free(P->bones[b].kids);
    free(P->bones);
    free(P->root_kids);
    free(P);
    if (st != GPDM_OK) {
        gpdm_skel_free(out);
        memset(out, 0, sizeof *out);
    }
    return st;
}
