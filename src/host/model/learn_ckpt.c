/* learn_ckpt: a model file plus the resume block after its "end" (format in learn_ckpt.h). */
#include "model/learn_ckpt.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "core/gpdm_io.h"
#include "model/model_io.h"

void gpdm_learn_ckpt_init(gpdm_learn_ckpt *c)
{
    memset(c, 0, sizeof *c);
}

int gpdm_learn_ckpt_default_path(const char *model_path, char *out, size_t n)
{
    int k = snprintf(out, n, "%s.ckpt", model_path ? model_path : "");
    if (k < 0 || (size_t)k >= n) {
        if (n) out[0] = '\0';
        return 0;
    }
    return 1;
}

int gpdm_learn_ckpt_write(FILE *fp, const gpdm_model *m, const gpdm_learn_ckpt *c, gpdm_err *err)
{
    if (!c || c->n_eval < 0 || c->n_failed < 0 || c->w_updates < 0 || !(c->beta >= 0) ||
        !isfinite(c->beta) || !(c->seconds >= 0) || !isfinite(c->seconds))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "checkpoint: bad optimiser state");
    if (strchr(c->output, '\n') || strchr(c->output, '\r'))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "checkpoint: the output path holds a line break");
    int rc = gpdm_model_io_write(fp, m, err);
    if (rc) return rc;
    fprintf(fp, "# %s %d\n", GPDM_CKPT_MAGIC, GPDM_CKPT_VERSION);
    fprintf(fp, "# ckpt.iterations %d\n", m->iterations);
    fprintf(fp, "# ckpt.n_eval %d\n", c->n_eval);
    fprintf(fp, "# ckpt.n_failed %d\n", c->n_failed);
    fprintf(fp, "# ckpt.w_updates %d\n", c->w_updates);
    fprintf(fp, "# ckpt.beta %.17g\n", c->beta);
    fprintf(fp, "# ckpt.seconds %.17g\n", c->seconds);
    fprintf(fp, c->output[0] ? "# ckpt.output %s\n" : "# ckpt.output%s\n", c->output);
    fprintf(fp, "# ckpt.end\n");
    if (ferror(fp)) return gpdm_err_set(err, GPDM_ERR_IO, "checkpoint: write failed");
    return GPDM_OK;
}

int gpdm_learn_ckpt_save(const char *path, const gpdm_model *m, const gpdm_learn_ckpt *c,
                         gpdm_err *err)
{
    int rc = gpdm_model_check(m, err);
    if (rc) return rc;
    gpdm_afile f;
    rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    rc = gpdm_learn_ckpt_write(f.fp, m, c, err);
    if (rc) {
        gpdm_afile_abort(&f);
        return rc;
    }
    return gpdm_afile_commit(&f, err);
}

/* ---- reading --------------------------------------------------------------------------- */

static int cfail(gpdm_err *err, const char *path, int line, const char *fmt, ...) GPDM_PRINTF(4, 5);
static int cfail(gpdm_err *err, const char *path, int line, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return gpdm_err_set(err, GPDM_ERR_PARSE, "%s:%d: %s", path, line, msg);
}

enum { K_ITER, K_NEVAL, K_NFAIL, K_WUPD, K_BETA, K_SECS, K_OUT, K_N };
static const char *const key_names[K_N] = {"iterations", "n_eval", "n_failed", "w_updates",
                                            "beta",       "seconds", "output"};

/* One "# ckpt.KEY VALUE" line (p after "ckpt."); 0 or a parse error. */
static int read_key(const char *path, int ln, char *p, gpdm_learn_ckpt *c, int *seen,
                    gpdm_err *err)
{
    char *key = p;
    char *val = p + strcspn(p, " \t");
    if (*val) *val++ = '\0'; /* the value: the rest after the single separator */
    int k;
    for (k = 0; k < K_N; k++)
        if (!strcmp(key, key_names[k])) break;
    if (k == K_N) return cfail(err, path, ln, "unknown checkpoint key 'ckpt.%s'", key);
    if (seen[k]) return cfail(err, path, ln, "'ckpt.%s' given twice (first on line %d)", key, seen[k]);
    seen[k] = ln;
    if (k == K_OUT) {
        size_t len = strlen(val);
        if (len >= sizeof c->output) return cfail(err, path, ln, "'ckpt.output' is too long");
        memcpy(c->output, val, len + 1);
        return GPDM_OK;
    }
    char *q = val;
    char *tok = gpdm_tok(&q);
    if (k == K_BETA || k == K_SECS) {
        double v;
        if (!gpdm_parse_double(tok, &v) || v < 0 || gpdm_tok(&q))
            return cfail(err, path, ln, "'ckpt.%s' needs one finite number >= 0", key);
        if (k == K_BETA)
            c->beta = v;
        else
            c->seconds = v;
        return GPDM_OK;
    }
    long v;
    if (!gpdm_parse_int(tok, &v) || v < 0 || v > (1L << 30) || gpdm_tok(&q))
        return cfail(err, path, ln, "'ckpt.%s' needs one integer >= 0", key);
    int *dst[] = {&c->iterations, &c->n_eval, &c->n_failed, &c->w_updates};
    *dst[k] = (int)v;
    return GPDM_OK;
}

int gpdm_learn_ckpt_load(const char *path, gpdm_model *m, gpdm_learn_ckpt *c, gpdm_err *err)
{
    gpdm_learn_ckpt_init(c);
    int rc = gpdm_model_io_load(path, m, err);
    if (rc) return rc;
    gpdm_text t;
    rc = gpdm_text_open(&t, path, 0, err);
    if (rc) {
        gpdm_model_free(m);
        return rc;
    }
    /* The model reader accepted the file: its one line "end" is followed by nothing but
     * comments and empty lines. The block is among those comments. */
    const size_t ml = strlen(GPDM_CKPT_MAGIC);
    int seen[K_N] = {0};
    int after_end = 0, magic_line = 0, done_line = 0;
    char *line;
    while (!rc && (line = gpdm_text_next(&t))) {
        int ln = t.line;
        char *p = line + strspn(line, " \t");
        if (!after_end) {
            char *q = p;
            char *tok = gpdm_tok(&q);
            if (tok && !strcmp(tok, "end") && !gpdm_tok(&q)) after_end = 1;
            continue;
        }
        if (*p != '#' || p[1] != ' ') continue; /* empty, or a comment not of ours */
        p += 2;
        if (!strncmp(p, GPDM_CKPT_MAGIC, ml) && (p[ml] == ' ' || p[ml] == '\0')) {
            char *q = p + ml;
            char *vt = gpdm_tok(&q);
            long v;
            if (magic_line)
                rc = cfail(err, path, ln, "'%s' given twice (first on line %d)", GPDM_CKPT_MAGIC,
                           magic_line);
            else if (!gpdm_parse_int(vt, &v) || v < 1 || gpdm_tok(&q))
                rc = cfail(err, path, ln, "bad checkpoint format version '%s'", vt ? vt : "");
            else if (v > GPDM_CKPT_VERSION)
                rc = cfail(err, path, ln,
                           "checkpoint format version %ld is newer than this program reads (%d)",
                           v, GPDM_CKPT_VERSION);
            magic_line = ln;
            continue;
        }
        if (strncmp(p, "ckpt.", 5)) continue; /* another comment */
        p += 5;
        if (!magic_line)
            rc = cfail(err, path, ln, "'ckpt.%s' before the '# %s' line", p, GPDM_CKPT_MAGIC);
        else if (done_line)
            rc = cfail(err, path, ln, "'ckpt.%s' after 'ckpt.end'", p);
        else if (!strncmp(p, "end", 3) && (p[3] == ' ' || p[3] == '\t' || p[3] == '\0')) {
            char *q = p + 3;
            if (gpdm_tok(&q)) rc = cfail(err, path, ln, "trailing text after 'ckpt.end'");
            done_line = ln;
        } else
            rc = read_key(path, ln, p, c, seen, err);
    }
    int last_line = t.line;
    gpdm_text_close(&t);
    if (!rc && magic_line) {
        if (!done_line)
            rc = cfail(err, path, last_line, "checkpoint block without 'ckpt.end' (truncated)");
        for (int k = 0; !rc && k < K_N; k++)
            if (!seen[k])
                rc = cfail(err, path, done_line, "missing checkpoint key 'ckpt.%s'", key_names[k]);
        if (!rc && c->iterations != m->iterations)
            rc = cfail(err, path, seen[K_ITER],
                       "'ckpt.iterations %d' differs from the model's 'iterations %d'",
                       c->iterations, m->iterations);
        c->present = 1;
    }
    if (rc) {
        gpdm_model_free(m);
        gpdm_learn_ckpt_init(c);
        return rc;
    }
    if (!magic_line) c->iterations = m->iterations;
    return GPDM_OK;
}
