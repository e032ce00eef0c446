/* model_io: the model file (format in model_io.h and docs/model-format.md). One key table
 * drives both the writer and the reader, so they cannot drift apart. */
#include "model/model_io.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_io.h"

typedef enum { T_INT, T_U64, T_DBL, T_DBLV, T_FLAGS, T_STR, T_WMODE } kv_type;

typedef struct kv {
    const char *key;
    kv_type type;
    void *ptr;
    int n;         /* T_DBLV / T_FLAGS: values; T_STR: buffer size */
    double lo;     /* T_INT / T_DBL / T_DBLV: smallest allowed value */
    int strict_lo; /* 1: value must be > lo */
    int line;      /* where it was read (0 = not yet) */
    int optional;  /* 1: added after version 1 was in use; a file without it means the value
                      set_pre_key_values gives (the behaviour before the key existed) */
} kv;

enum { MAX_KEYS = 64 };

#define ADD(k, t, p, nn, l, s) (tab[n++] = (kv){(k), (t), (void *)(p), (nn), (l), (s), 0, 0})
#define ADD_OPT(k, t, p, nn, l, s) (tab[n++] = (kv){(k), (t), (void *)(p), (nn), (l), (s), 0, 1})

static int build_table(gpdm_model *m, kv *tab)
{
    int n = 0;
    gpdm_learn_settings *st = &m->settings;
    ADD("skeleton", T_STR, m->skel_path, (int)sizeof m->skel_path, 0, 0);
    ADD("skeleton_abs", T_STR, m->skel_abspath, (int)sizeof m->skel_abspath, 0, 0);
    ADD("motions", T_INT, &m->nmotion, 1, 0, 0);
    ADD("N", T_INT, &m->N, 1, 1, 0);
    ADD("D", T_INT, &m->D, 1, 1, 0);
    ADD("q", T_INT, &m->q, 1, 1, 0);
    ADD("S", T_INT, &m->S, 1, 1, 0);
    ADD("lambda", T_DBL, &m->lambda, 1, 0, 0);
    ADD("w_mode", T_WMODE, &m->w_mode, 1, 0, 0);
    ADD("kappa2", T_DBL, &m->kappa2, 1, 0, 1);
    ADD("fix_a", T_FLAGS, &m->fix_a, 4, 0, 0);
    ADD("fix_b", T_FLAGS, &m->fix_b, 3, 0, 0);
    ADD("a", T_DBLV, m->a, 4, 0, 1);
    ADD("b", T_DBLV, m->b, 3, 0, 1);
    ADD("objective", T_DBL, &m->objective, 1, -HUGE_VAL, 0);
    ADD("objective_init", T_DBL, &m->objective_init, 1, -HUGE_VAL, 0);
    ADD("gnorm_inf", T_DBL, &m->gnorm_inf, 1, 0, 0);
    ADD("iterations", T_INT, &m->iterations, 1, 0, 0);
    ADD_OPT("lead_rest", T_INT, &m->lead_rest, 1, 0, 0);
    ADD("stop_reason", T_STR, m->stop_reason, (int)sizeof m->stop_reason, 0, 0);
    ADD("jitter_y", T_DBL, &m->jitter_y, 1, 0, 0);
    ADD("jitter_x", T_DBL, &m->jitter_x, 1, 0, 0);
    ADD("learn.q", T_INT, &st->q, 1, 1, 0);
    ADD("learn.dofs", T_STR, st->dofs, (int)sizeof st->dofs, 0, 0);
    ADD("learn.subsample", T_INT, &st->subsample, 1, 1, 0);
    ADD("learn.lambda", T_STR, st->lambda_spec, (int)sizeof st->lambda_spec, 0, 0);
    ADD("learn.w", T_INT, &st->use_w, 1, 0, 0);
    ADD("learn.w_every", T_INT, &st->w_every, 1, 0, 0);
    ADD("learn.fix_a", T_FLAGS, &st->fix_a, 4, 0, 0);
    ADD("learn.fix_b", T_FLAGS, &st->fix_b, 3, 0, 0);
    ADD("learn.a0", T_DBLV, st->a0, 4, 0, 1);
    ADD("learn.b0", T_DBLV, st->b0, 3, 0, 1);
    ADD("learn.iters", T_INT, &st->max_iter, 1, 0, 0);
    ADD("learn.gtol", T_DBL, &st->gtol, 1, 0, 0);
    ADD("learn.ftol", T_DBL, &st->ftol, 1, 0, 0);
    ADD("learn.backend", T_STR, st->backend, (int)sizeof st->backend, 0, 0);
    ADD("learn.device", T_STR, st->device, (int)sizeof st->device, 0, 0);
    ADD("learn.seed", T_U64, &st->seed, 1, 0, 0);
    ADD("learn.fps", T_DBL, &st->fps, 1, 0, 1);
    ADD_OPT("learn.optimizer", T_STR, st->optimizer, (int)sizeof st->optimizer, 0, 0);
    ADD_OPT("learn.plateau_k", T_INT, &st->plateau_k, 1, 0, 0);
    ADD_OPT("learn.plateau_tol", T_DBL, &st->plateau_tol, 1, 0, 0);
    ADD_OPT("learn.inducing", T_INT, &st->inducing, 1, 0, 0);
    ADD_OPT("learn.sparse", T_STR, st->sparse, (int)sizeof st->sparse, 0, 0);
    ADD_OPT("learn.inducing_placement", T_STR, st->inducing_place, (int)sizeof st->inducing_place,
            0, 0);
    ADD_OPT("learn.keep_first", T_INT, &st->keep_first, 1, 0, 0);
    return n;
}
#undef ADD
#undef ADD_OPT

/* What a file without an optional key was learned with: SCG, no plateau rule, the exact
 * objective, evenly spaced inducing points, every frame (no leading rest pose left out). */
static void set_pre_key_values(gpdm_model *m)
{
    m->settings.keep_first = 1;
    m->lead_rest = 0;
    snprintf(m->settings.optimizer, sizeof m->settings.optimizer, "scg");
    m->settings.plateau_k = 0;
    m->settings.plateau_tol = 0;
    m->settings.inducing = 0;
    snprintf(m->settings.sparse, sizeof m->settings.sparse, "dtc");
    snprintf(m->settings.inducing_place, sizeof m->settings.inducing_place, "even");
}

static const char *wmode_word(gpdm_obj_wmode w)
{
    return gpdm_model_wmode_name(w);
}

/* ---- writing --------------------------------------------------------------------------- */

static int has_break(const char *s)
{
    return strchr(s, '\n') || strchr(s, '\r');
}

static void write_matrix(FILE *fp, const char *name, const double *a, int rows, int cols, int ld)
{
    fprintf(fp, "%s %d %d\n", name, rows, cols);
    for (int i = 0; i < rows; i++) {
        for (int j = 0; j < cols; j++)
            fprintf(fp, j ? " %.17g" : "%.17g", a[i + (size_t)j * (size_t)ld]);
        fputc('\n', fp);
    }
}

int gpdm_model_io_write(FILE *fp, const gpdm_model *mc, gpdm_err *err)
{
    int rc = gpdm_model_check(mc, err);
    if (rc) return rc;
    gpdm_model *m = (gpdm_model *)mc; /* the table only reads through its pointers here */
    kv tab[MAX_KEYS];
    int nk = build_table(m, tab);
    for (int k = 0; k < nk; k++)
        if (tab[k].type == T_STR && has_break((const char *)tab[k].ptr))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "model: '%s' holds a line break",
                                tab[k].key);
    for (int i = 0; i < m->nmotion; i++)
        if (has_break(m->motion_path[i]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "model: motion path %d holds a line break",
                                i + 1);

    fprintf(fp, "%s %d\n", GPDM_MODEL_MAGIC, GPDM_MODEL_VERSION);
    fprintf(fp, "# gpdm-crowd GPDM model; format: docs/model-format.md\n");
    for (int k = 0; k < nk; k++) {
        const kv *e = &tab[k];
        switch (e->type) {
        case T_INT: fprintf(fp, "%s %d\n", e->key, *(const int *)e->ptr); break;
        case T_U64: fprintf(fp, "%s %llu\n", e->key, *(const unsigned long long *)e->ptr); break;
        case T_DBL: fprintf(fp, "%s %.17g\n", e->key, *(const double *)e->ptr); break;
        case T_DBLV:
            fprintf(fp, "%s", e->key);
            for (int i = 0; i < e->n; i++)
                fprintf(fp, " %.17g", ((const double *)e->ptr)[i]);
            fputc('\n', fp);
            break;
        case T_FLAGS:
            fprintf(fp, "%s", e->key);
            for (int i = 0; i < e->n; i++)
                fprintf(fp, " %u", (*(const unsigned *)e->ptr >> i) & 1u);
            fputc('\n', fp);
            break;
        case T_STR: {
            const char *s = e->ptr;
            if (*s)
                fprintf(fp, "%s %s\n", e->key, s);
            else
                fprintf(fp, "%s\n", e->key);
            break;
        }
        case T_WMODE:
            fprintf(fp, "%s %s\n", e->key, wmode_word(*(const gpdm_obj_wmode *)e->ptr));
            break;
        }
        if (e->ptr == &m->nmotion)
            for (int i = 0; i < m->nmotion; i++)
                fprintf(fp, "motion %s\n", m->motion_path[i]);
    }
    rc = gpdm_pose_codec_write(fp, &m->codec, err);
    if (rc) return rc;
    fprintf(fp, "starts 1 %d\n", m->S + 1);
    for (int s = 0; s <= m->S; s++)
        fprintf(fp, s ? " %d" : "%d", m->starts[s]);
    fputc('\n', fp);
    write_matrix(fp, "W", m->w, 1, m->D, 1);
    write_matrix(fp, "X", m->X, m->N, m->q, m->N);
    write_matrix(fp, "Y", m->Y, m->N, m->D, m->N);
    if (m->curve_n > 0) { /* optional (a file without it has no learning curve) */
        fprintf(fp, "curve %d %d\n", m->curve_n, GPDM_MODEL_CURVE_COLS);
        for (int r = 0; r < m->curve_n; r++) {
            const double *row = m->curve + (size_t)r * GPDM_MODEL_CURVE_COLS;
            fprintf(fp, "%.17g", row[0]);
            for (int k = 1; k < GPDM_MODEL_CURVE_COLS; k++)
                fprintf(fp, " %.17g", row[k]);
            fputc('\n', fp);
        }
    }
    fprintf(fp, "end\n");
    if (ferror(fp)) return gpdm_err_set(err, GPDM_ERR_IO, "model: write failed");
    return GPDM_OK;
}

int gpdm_model_io_save(const char *path, const gpdm_model *m, gpdm_err *err)
{
    int rc = gpdm_model_check(m, err);
    if (rc) return rc;
    gpdm_afile f;
    rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    rc = gpdm_model_io_write(f.fp, m, err);
    if (rc) {
        gpdm_afile_abort(&f);
        return rc;
    }
    return gpdm_afile_commit(&f, err);
}

/* ---- reading --------------------------------------------------------------------------- */

typedef struct mat {
    const char *name;
    int rows, cols, line; /* line of the header, 0 = not read */
    double *a;            /* rows x cols, column-major (ld rows) */
} mat;

static int pfail(gpdm_err *err, const char *path, int line, const char *fmt, ...) GPDM_PRINTF(4, 5);
static int pfail(gpdm_err *err, const char *path, int line, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return gpdm_err_set(err, GPDM_ERR_PARSE, "%s:%d: %s", path, line, msg);
}

static int parse_u64(const char *tok, unsigned long long *out)
{
    if (!tok || !*tok || *tok == '-' || *tok == '+') return 0;
    char *end;
    errno = 0;
    unsigned long long v = strtoull(tok, &end, 10);
    if (*end || errno == ERANGE) return 0;
    *out = v;
    return 1;
}

/* Reads a matrix body of rows x cols numbers after its header; 0 or a parse error. */
static int read_matrix(gpdm_text *t, mat *mt, int integers, gpdm_err *err)
{
    const char *path = t->path;
    size_t cnt = (size_t)mt->rows * (size_t)mt->cols;
    /* every number takes at least 2 bytes ("0 " or "0\n"): a header claiming more cannot be
     * satisfied by this file, so it is truncated or corrupt - refuse before allocating */
    if (cnt > t->len / 2 + 1)
        return pfail(err, path, mt->line,
                     "matrix '%s' %d x %d holds more numbers than the file "
                     "(truncated?)",
                     mt->name, mt->rows, mt->cols);
    mt->a = malloc(cnt * sizeof *mt->a);
    if (!mt->a) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    for (int i = 0; i < mt->rows; i++) {
        char *line = gpdm_text_next(t);
        if (!line)
            return pfail(err, path, t->line,
                         "file ends in matrix '%s' after %d of %d rows "
                         "(truncated)",
                         mt->name, i, mt->rows);
        char *p = line;
        for (int j = 0; j < mt->cols; j++) {
            char *tok = gpdm_tok(&p);
            double v;
            long iv;
            if (!tok)
                return pfail(err, path, t->line, "matrix '%s' row %d: %d of %d numbers", mt->name,
                             i + 1, j, mt->cols);
            if (integers) {
                if (!gpdm_parse_int(tok, &iv) || iv < 0 || iv > (1L << 30))
                    return pfail(err, path, t->line, "matrix '%s': bad integer '%s'", mt->name,
                                 tok);
                v = (double)iv;
            } else if (!gpdm_parse_double(tok, &v)) {
                return pfail(err, path, t->line, "matrix '%s': '%s' is not a finite number",
                             mt->name, tok);
            }
            mt->a[i + (size_t)j * (size_t)mt->rows] = v;
        }
        if (gpdm_tok(&p))
            return pfail(err, path, t->line, "matrix '%s' row %d: more than %d numbers", mt->name,
                         i + 1, mt->cols);
    }
    return GPDM_OK;
}

static int line_of(const kv *tab, int nk, const void *ptr)
{
    for (int k = 0; k < nk; k++)
        if (tab[k].ptr == ptr) return tab[k].line;
    return 0;
}

static int read_value(const char *path, int line, kv *e, char *p, gpdm_err *err)
{
    switch (e->type) {
    case T_STR: {
        size_t len = strlen(p);
        if (len >= (size_t)e->n) return pfail(err, path, line, "'%s' is too long", e->key);
        memcpy(e->ptr, p, len + 1);
        return GPDM_OK;
    }
    case T_INT: {
        long v;
        if (!gpdm_parse_int(gpdm_tok(&p), &v) || v < (long)e->lo || v > (1L << 30))
            return pfail(err, path, line, "'%s' needs an integer >= %g", e->key, e->lo);
        *(int *)e->ptr = (int)v;
        break;
    }
    case T_U64:
        if (!parse_u64(gpdm_tok(&p), (unsigned long long *)e->ptr))
            return pfail(err, path, line, "'%s' needs an unsigned integer", e->key);
        break;
    case T_DBL:
    case T_DBLV:
        for (int i = 0; i < e->n; i++) {
            double v;
            if (!gpdm_parse_double(gpdm_tok(&p), &v))
                return pfail(err, path, line, "'%s' needs %d finite number%s", e->key, e->n,
                             e->n > 1 ? "s" : "");
            if (e->strict_lo ? !(v > e->lo) : !(v >= e->lo))
                return pfail(err, path, line, "'%s' = %.17g is out of range (must be %s %g)",
                             e->key, v, e->strict_lo ? ">" : ">=", e->lo);
            ((double *)e->ptr)[i] = v;
        }
        break;
    case T_FLAGS: {
        unsigned mask = 0;
        for (int i = 0; i < e->n; i++) {
            long v;
            if (!gpdm_parse_int(gpdm_tok(&p), &v) || (v != 0 && v != 1))
                return pfail(err, path, line, "'%s' needs %d flags 0|1", e->key, e->n);
            mask |= (unsigned)v << i;
        }
        *(unsigned *)e->ptr = mask;
        break;
    }
    case T_WMODE: {
        const char *w = gpdm_tok(&p);
        gpdm_obj_wmode modes[3] = {GPDM_OBJ_W_OFF, GPDM_OBJ_W_FIXED, GPDM_OBJ_W_LEARN};
        int k;
        for (k = 0; k < 3; k++)
            if (w && !strcmp(w, wmode_word(modes[k]))) break;
        if (k == 3) return pfail(err, path, line, "'w_mode' must be off, closed-form or gradient");
        *(gpdm_obj_wmode *)e->ptr = modes[k];
        break;
    }
    }
    if (gpdm_tok(&p)) return pfail(err, path, line, "trailing text after '%s'", e->key);
    return GPDM_OK;
}

/* The first line: "<magic> <version>" with a version this program reads. */
static int read_magic(gpdm_text *t, const char *path, gpdm_err *err)
{
    char *line = gpdm_text_next(t);
    char *p = line;
    char *magic = gpdm_tok(&p);
    long v;
    if (!magic || strcmp(magic, GPDM_MODEL_MAGIC))
        return pfail(err, path, t->line, "not a gpdm model (the first line must be '%s %d')",
                     GPDM_MODEL_MAGIC, GPDM_MODEL_VERSION);
    char *vt = gpdm_tok(&p);
    if (!gpdm_parse_int(vt, &v) || v < 1 || gpdm_tok(&p))
        return pfail(err, path, t->line, "bad model format version '%s'", vt ? vt : "");
    if (v > GPDM_MODEL_VERSION)
        return pfail(err, path, t->line,
                     "model format version %ld is newer than this program reads (%d)", v,
                     GPDM_MODEL_VERSION);
    return GPDM_OK;
}

/* the first 4 are required; "curve" (the learning curve) is optional */
enum { NMAT = 5, NMAT_REQUIRED = 4, MAT_CURVE = 4 };

/* What gpdm_model_io_load has read besides the model's own fields. */
typedef struct loaded {
    kv tab[MAX_KEYS]; /* the keys, pointing into the model; .line once read */
    int nk;
    mat mats[NMAT];                      /* starts, W, X, Y, curve */
    int nmot_read;                       /* 'motion' lines so far */
    int codec_line;                      /* line of 'pose_codec', 0 = not read */
    int end_line;                        /* line of 'end', 0 = not read */
    char (*mpaths)[GPDM_MODEL_PATH_MAX]; /* the 'motion' paths ('motions' of them) */
} loaded;

/* "pose_codec ..." at line ln (key and the rest p, cut by gpdm_tok): the codec block, read
 * by the codec reader from its first line on. */
static int read_codec_block(gpdm_text *t, char *key, char *p, int ln, int *codec_line,
                            gpdm_pose_codec *codec, const char *path, gpdm_err *err)
{
    if (*codec_line)
        return pfail(err, path, ln, "'pose_codec' given twice (first on line %d)", *codec_line);
    *codec_line = ln;
    /* the codec reader wants its own first line: rebuild it from the tokens */
    gpdm_text_unget(t);
    /* gpdm_tok cut the line at the key: put the separator back */
    if (p > key + strlen(key)) key[strlen(key)] = ' ';
    return gpdm_pose_codec_read(t, codec, err);
}

/* "motion PATH" at line ln (p: the path): the next of the m->nmotion paths in ld. */
static int read_motion_line(const char *p, int ln, const gpdm_model *m, loaded *ld,
                            const char *path, gpdm_err *err)
{
    if (!line_of(ld->tab, ld->nk, &m->nmotion))
        return pfail(err, path, ln, "'motion' before 'motions'");
    if (ld->nmot_read >= m->nmotion)
        return pfail(err, path, ln, "more 'motion' lines than 'motions' %d", m->nmotion);
    if (strlen(p) >= GPDM_MODEL_PATH_MAX) return pfail(err, path, ln, "motion path too long");
    memcpy(ld->mpaths[ld->nmot_read++], p, strlen(p) + 1);
    return GPDM_OK;
}

/* "<key> ROWS COLS" at line ln (p: the shape) and the matrix body after it into mt. */
static int read_matrix_block(gpdm_text *t, mat *mt, int integers, const char *key, char *p, int ln,
                             const char *path, gpdm_err *err)
{
    long r, c;
    if (mt->line)
        return pfail(err, path, ln, "matrix '%s' given twice (first on line %d)", key, mt->line);
    if (!gpdm_parse_int(gpdm_tok(&p), &r) || !gpdm_parse_int(gpdm_tok(&p), &c) || r < 1 || c < 1 ||
        r > (1L << 24) || c > (1L << 24) || gpdm_tok(&p))
        return pfail(err, path, ln, "matrix '%s' needs a shape 'ROWS COLS' (both >= 1)", key);
    mt->rows = (int)r;
    mt->cols = (int)c;
    mt->line = ln;
    return read_matrix(t, mt, integers, err);
}

/* "<key> value..." at line ln (p: the values) for a key of the table; 'motions' also makes
 * room for the paths in ld->mpaths. */
static int read_key_line(const gpdm_text *t, const char *key, char *p, int ln, const gpdm_model *m,
                         loaded *ld, const char *path, gpdm_err *err)
{
    int k;
    for (k = 0; k < ld->nk; k++)
        if (!strcmp(key, ld->tab[k].key)) break;
    if (k == ld->nk) return pfail(err, path, ln, "unknown key '%s'", key);
    if (ld->tab[k].line)
        return pfail(err, path, ln, "'%s' given twice (first on line %d)", key, ld->tab[k].line);
    int rc = read_value(path, ln, &ld->tab[k], p, err);
    if (rc) return rc;
    ld->tab[k].line = ln;
    if (ld->tab[k].ptr == &m->nmotion && m->nmotion > 0) {
        /* each 'motion' line takes at least 8 bytes: refuse a count this file cannot
         * hold before allocating nmotion paths of GPDM_MODEL_PATH_MAX bytes */
        if ((size_t)m->nmotion > t->len / 8 + 1)
            return pfail(err, path, ln, "'motions %d' is more than the file can hold (truncated?)",
                         m->nmotion);
        ld->mpaths = calloc((size_t)m->nmotion, sizeof *ld->mpaths);
        if (!ld->mpaths) return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
    }
    return GPDM_OK;
}

/* The lines after the first, up to and including 'end', into m and ld. */
static int read_lines(gpdm_text *t, gpdm_model *m, loaded *ld, const char *path, gpdm_err *err)
{
    char *line;
    while ((line = gpdm_text_next(t))) {
        int ln = t->line, rc;
        char *p = line;
        char *key = gpdm_tok(&p);
        if (!key || key[0] == '#') continue;
        if (ld->end_line) return pfail(err, path, ln, "text after 'end'");
        if (!strcmp(key, "end")) {
            if (gpdm_tok(&p)) return pfail(err, path, ln, "trailing text after 'end'");
            ld->end_line = ln;
            continue;
        }
        int mi;
        for (mi = 0; mi < NMAT; mi++)
            if (!strcmp(key, ld->mats[mi].name)) break;
        if (!strcmp(key, "pose_codec"))
            rc = read_codec_block(t, key, p, ln, &ld->codec_line, &m->codec, path, err);
        else if (!strcmp(key, "motion"))
            rc = read_motion_line(p, ln, m, ld, path, err);
        else if (mi < NMAT)
            rc = read_matrix_block(t, &ld->mats[mi], mi == 0, key, p, ln, path, err);
        else
            rc = read_key_line(t, key, p, ln, m, ld, path, err);
        if (rc) return rc;
    }
    if (!ld->end_line) return pfail(err, path, t->line, "file ends without 'end' (truncated)");
    return GPDM_OK;
}

/* Everything required is there (keys, codec, matrices, motion lines) with the shapes the
 * model's sizes give. */
static int check_complete(const gpdm_model *m, const loaded *ld, const char *path, gpdm_err *err)
{
    const int end_line = ld->end_line;
    const mat *mats = ld->mats;
    for (int k = 0; k < ld->nk; k++)
        if (!ld->tab[k].line && !ld->tab[k].optional)
            return pfail(err, path, end_line, "missing key '%s'", ld->tab[k].key);
    if (!ld->codec_line)
        return pfail(err, path, end_line, "missing the pose codec block ('pose_codec')");
    for (int i = 0; i < NMAT_REQUIRED; i++)
        if (!mats[i].line) return pfail(err, path, end_line, "missing matrix '%s'", mats[i].name);
    if (ld->nmot_read != m->nmotion)
        return pfail(err, path, end_line, "%d 'motion' lines, 'motions' says %d", ld->nmot_read,
                     m->nmotion);
    int want[4][2] = {{1, m->S + 1}, {1, m->D}, {m->N, m->q}, {m->N, m->D}};
    for (int i = 0; i < 4; i++)
        if (mats[i].rows != want[i][0] || mats[i].cols != want[i][1])
            return pfail(err, path, mats[i].line, "matrix '%s' is %d x %d, the model needs %d x %d",
                         mats[i].name, mats[i].rows, mats[i].cols, want[i][0], want[i][1]);
    return GPDM_OK;
}

/* The learning curve cv, when there is one: see gpdm_model.h, LEARNING CURVE. */
static int check_curve(const gpdm_model *m, const mat *cv, const char *path, gpdm_err *err)
{
    if (!cv->line) return GPDM_OK;
    if (cv->cols != GPDM_MODEL_CURVE_COLS)
        return pfail(err, path, cv->line,
                     "matrix 'curve' has %d columns, it needs %d (iteration, L, |g|, rms)",
                     cv->cols, GPDM_MODEL_CURVE_COLS);
    for (int r = 0; r < cv->rows; r++) {
        const double it = cv->a[r], gn = cv->a[r + 2 * (size_t)cv->rows],
                     rms = cv->a[r + 3 * (size_t)cv->rows];
        if (!(it >= 0) || it != floor(it) || it > m->iterations || (r > 0 && !(it > cv->a[r - 1])))
            return pfail(err, path, cv->line,
                         "curve row %d: iteration %.17g (whole numbers, increasing, at most "
                         "'iterations' %d)",
                         r + 1, it, m->iterations);
        if (!(gn >= 0) || !(rms >= 0 || rms == -1))
            return pfail(err, path, cv->line, "curve row %d: |g| %.17g or rms %.17g out of range",
                         r + 1, gn, rms);
    }
    return GPDM_OK;
}

/* The values that must agree with each other: optimizer, codec width, q, S, the sequence
 * starts and W. */
static int check_values(const gpdm_model *m, const loaded *ld, const char *path, gpdm_err *err)
{
    const kv *tab = ld->tab;
    const int nk = ld->nk;
    const mat *mats = ld->mats;
    if (strcmp(m->settings.optimizer, "scg") && strcmp(m->settings.optimizer, "lbfgs"))
        return pfail(err, path, line_of(tab, nk, m->settings.optimizer),
                     "'learn.optimizer' must be scg or lbfgs");
    if (strcmp(m->settings.sparse, "dtc") && strcmp(m->settings.sparse, "fitc"))
        return pfail(err, path, line_of(tab, nk, m->settings.sparse),
                     "'learn.sparse' must be dtc or fitc");
    if (strcmp(m->settings.inducing_place, "even") && strcmp(m->settings.inducing_place, "spread"))
        return pfail(err, path, line_of(tab, nk, m->settings.inducing_place),
                     "'learn.inducing_placement' must be even or spread");
    if (m->codec.D != m->D)
        return pfail(err, path, ld->codec_line, "the pose codec has %d columns, D is %d",
                     m->codec.D, m->D);
    if (m->q > m->D)
        return pfail(err, path, line_of(tab, nk, &m->q), "q = %d is larger than D = %d", m->q,
                     m->D);
    if (m->S > m->N)
        return pfail(err, path, line_of(tab, nk, &m->S), "S = %d sequences for N = %d frames", m->S,
                     m->N);
    const double *st = mats[0].a;
    if (st[0] != 0 || st[m->S] != m->N)
        return pfail(err, path, mats[0].line, "sequence starts must begin at 0 and end at N = %d",
                     m->N);
    for (int s = 0; s < m->S; s++)
        if (st[s + 1] - st[s] < 2)
            return pfail(err, path, mats[0].line, "sequence %d has fewer than 2 frames", s + 1);
    for (int i = 0; i < m->D; i++)
        if (!(mats[1].a[i] > 0))
            return pfail(err, path, mats[1].line, "W entry %d is %.17g (must be > 0)", i + 1,
                         mats[1].a[i]);
    return GPDM_OK;
}

/* Allocates the model at the sizes read and moves the matrices and motion paths of ld into
 * it (ld->mpaths is the model's from then on, also on failure). */
static int move_into_model(gpdm_model *m, loaded *ld, gpdm_err *err)
{
    const mat *mats = ld->mats;
    gpdm_pose_codec keep = m->codec;
    char(*mp)[GPDM_MODEL_PATH_MAX] = ld->mpaths;
    int nm = m->nmotion;
    int rc = gpdm_model_alloc(m, m->N, m->D, m->q, m->S, 0, err);
    m->codec = keep;
    m->nmotion = nm;
    m->motion_path = mp;
    ld->mpaths = NULL;
    if (rc) return rc;
    for (int s = 0; s <= m->S; s++)
        m->starts[s] = (int)mats[0].a[s];
    memcpy(m->w, mats[1].a, (size_t)m->D * sizeof *m->w);
    memcpy(m->X, mats[2].a, (size_t)m->N * (size_t)m->q * sizeof *m->X);
    memcpy(m->Y, mats[3].a, (size_t)m->N * (size_t)m->D * sizeof *m->Y);
    const mat *cv = &mats[MAT_CURVE];
    for (int r = 0; r < cv->rows && !rc; r++)
        rc = gpdm_model_curve_push(m, cv->a[r], cv->a[r + (size_t)cv->rows],
                                   cv->a[r + 2 * (size_t)cv->rows], cv->a[r + 3 * (size_t)cv->rows],
                                   err);
    return rc;
}

/* gpdm_model_check on the model read; its complaint becomes a parse error at end_line. */
static int check_model(const gpdm_model *m, int end_line, const char *path, gpdm_err *err)
{
    int rc = gpdm_model_check(m, err);
    if (rc) {
        char msg[GPDM_ERR_MSG_MAX];
        snprintf(msg, sizeof msg, "%s", err ? err->msg : "inconsistent model");
        if (err) gpdm_err_clear(err);
        return pfail(err, path, end_line, "%s", msg);
    }
    return GPDM_OK;
}

int gpdm_model_io_load(const char *path, gpdm_model *m, gpdm_err *err)
{
    gpdm_model_free(m);
    gpdm_model_init(m);
    gpdm_text t;
    int rc = gpdm_text_open(&t, path, 0, err);
    if (rc) return rc;
    loaded ld = {.mats = {{"starts", 0, 0, 0, NULL},
                          {"W", 0, 0, 0, NULL},
                          {"X", 0, 0, 0, NULL},
                          {"Y", 0, 0, 0, NULL},
                          {"curve", 0, 0, 0, NULL}}};
    ld.nk = build_table(m, ld.tab);
    set_pre_key_values(m);

    if ((rc = read_magic(&t, path, err))) goto fail;
    if ((rc = read_lines(&t, m, &ld, path, err))) goto fail;
    if ((rc = check_complete(m, &ld, path, err))) goto fail;
    if ((rc = check_curve(m, &ld.mats[MAT_CURVE], path, err))) goto fail;
    if ((rc = check_values(m, &ld, path, err))) goto fail;
    if ((rc = move_into_model(m, &ld, err))) goto fail;
    if ((rc = check_model(m, ld.end_line, path, err))) goto fail;
    for (int i = 0; i < NMAT; i++)
        free(ld.mats[i].a);
    gpdm_text_close(&t);
    return GPDM_OK;
fail:
    for (int i = 0; i < NMAT; i++)
        free(ld.mats[i].a);
    free(ld.mpaths);
    gpdm_text_close(&t);
    gpdm_model_free(m);
    return rc ? rc : GPDM_ERR_PARSE;
}
