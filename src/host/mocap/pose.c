/* pose: motion <-> pose vectors, and the codec that stores the mapping. See pose.h. */
#include "mocap/pose.h"

#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

#define DEG (M_PI / 180.0)
#define REWRAP_TOL 1e-6

static const char *const k_default_excluded[] = {"lhand",  "rhand",  "lfingers", "rfingers",
                                                 "lthumb", "rthumb", "ltoes",    "rtoes"};

static const char *role_name(gpdm_pose_role r)
{
    static const char *n[] = {"rootrot", "rootvel", "angle", "trans"};
    return (unsigned)r < 4 ? n[r] : "?";
}

static const char *state_name(gpdm_pose_state s)
{
    static const char *n[] = {"col", "drop", "out"};
    return (unsigned)s < 3 ? n[s] : "?";
}

static const char *skel_label(const gpdm_skel *s)
{
    if (s->source[0]) {
        const char *b = strrchr(s->source, '/');
        return b ? b + 1 : s->source;
    }
    return s->name[0] ? s->name : "(unnamed)";
}

/* ---- skeleton channel table ------------------------------------------------------------ */

/* joint[c], ch[c] for every channel c; checks the skeleton's channel bookkeeping. */
static int chan_table(const gpdm_skel *s, int *joint, gpdm_chan *ch, gpdm_err *err)
{
    if (!s || s->njoints < 1 || s->nchan < 1 || !s->joints)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: skeleton has no joints or no channels");
    if (s->joints[0].parent != -1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: joint 0 of %s is not a root",
                            skel_label(s));
    for (int c = 0; c < s->nchan; c++) joint[c] = -1;
    for (int j = 0; j < s->njoints; j++) {
        const gpdm_joint *jt = &s->joints[j];
        if (jt->nchan < 0 || jt->nchan > 6)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: joint %s has %d channels",
                                jt->name, jt->nchan);
        for (int k = 0; k < jt->nchan; k++) {
            int c = jt->chan_first + k;
            if (c < 0 || c >= s->nchan || joint[c] != -1 || (unsigned)jt->chan[k] > GPDM_CH_RZ)
                return gpdm_err_set(err, GPDM_ERR_INVALID,
                                    "pose: inconsistent channel table in skeleton %s (joint %s)",
                                    skel_label(s), jt->name);
            joint[c] = j;
            ch[c] = jt->chan[k];
        }
    }
    for (int c = 0; c < s->nchan; c++)
        if (joint[c] < 0)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "pose: channel %d of skeleton %s belongs to no joint", c,
                                skel_label(s));
    return GPDM_OK;
}

static gpdm_pose_role role_of(int joint, gpdm_chan ch)
{
    int rot = ch >= GPDM_CH_RX;
    if (joint == 0) return rot ? GPDM_POSE_ROOT_ROT : GPDM_POSE_ROOT_VEL;
    return rot ? GPDM_POSE_ANGLE : GPDM_POSE_TRANS;
}

static int is_rot_role(gpdm_pose_role r) { return r == GPDM_POSE_ROOT_ROT || r == GPDM_POSE_ANGLE; }

void gpdm_pose_chan_name(const gpdm_skel *s, int c, char *buf, size_t n)
{
    if (!buf || n == 0) return;
    buf[0] = '\0';
    for (int j = 0; j < s->njoints; j++) {
        const gpdm_joint *jt = &s->joints[j];
        if (jt->nchan > 0 && c >= jt->chan_first && c < jt->chan_first + jt->nchan) {
            snprintf(buf, n, "%s.%s", jt->name, gpdm_chan_asf_name(jt->chan[c - jt->chan_first]));
            return;
        }
    }
    snprintf(buf, n, "chan%d", c);
}

/* ---- DOF set --------------------------------------------------------------------------- */

void gpdm_pose_dofset_init(gpdm_pose_dofset *d) { memset(d, 0, sizeof *d); }

void gpdm_pose_dofset_free(gpdm_pose_dofset *d)
{
    if (!d) return;
    free(d->in);
    memset(d, 0, sizeof *d);
}

static void dofset_count(gpdm_pose_dofset *d)
{
    d->count = 0;
    for (int c = 0; c < d->nchan; c++) d->count += d->in[c] != 0;
}

static int dofset_alloc(const gpdm_skel *s, gpdm_pose_dofset *d, int value, gpdm_err *err)
{
    gpdm_pose_dofset_free(d);
    if (!s || s->nchan < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "dof set: skeleton has no channels");
    d->in = malloc((size_t)s->nchan);
    if (!d->in) return gpdm_err_set(err, GPDM_ERR_NOMEM, "dof set: out of memory");
    memset(d->in, value, (size_t)s->nchan);
    d->nchan = s->nchan;
    return GPDM_OK;
}

static void set_joint(const gpdm_skel *s, gpdm_pose_dofset *d, int j, int value)
{
    const gpdm_joint *jt = &s->joints[j];
    for (int k = 0; k < jt->nchan; k++) {
        int c = jt->chan_first + k;
        if (c >= 0 && c < d->nchan) d->in[c] = (unsigned char)value;
    }
}

int gpdm_pose_dofset_all(const gpdm_skel *s, gpdm_pose_dofset *out, gpdm_err *err)
{
    int rc = dofset_alloc(s, out, 1, err);
    if (rc) return rc;
    dofset_count(out);
    return GPDM_OK;
}

static void apply_default(const gpdm_skel *s, gpdm_pose_dofset *d)
{
    memset(d->in, 1, (size_t)d->nchan);
    for (size_t i = 0; i < sizeof k_default_excluded / sizeof *k_default_excluded; i++) {
        int j = gpdm_skel_find(s, k_default_excluded[i]);
        if (j >= 0) set_joint(s, d, j, 0);
    }
}

int gpdm_pose_dofset_default(const gpdm_skel *s, gpdm_pose_dofset *out, gpdm_err *err)
{
    int rc = dofset_alloc(s, out, 1, err);
    if (rc) return rc;
    apply_default(s, out);
    dofset_count(out);
    return GPDM_OK;
}

static int parse_chan_type(const char *t, gpdm_chan *out)
{
    for (int i = 0; i <= GPDM_CH_RZ; i++)
        if (strcasecmp(t, gpdm_chan_asf_name((gpdm_chan)i)) == 0 ||
            strcasecmp(t, gpdm_chan_bvh_name((gpdm_chan)i)) == 0) {
            *out = (gpdm_chan)i;
            return 1;
        }
    return 0;
}

static char *trim(char *p)
{
    while (*p == ' ' || *p == '\t') p++;
    size_t n = strlen(p);
    while (n > 0 && (p[n - 1] == ' ' || p[n - 1] == '\t')) p[--n] = '\0';
    return p;
}

/* Applies one item ("joint" or "joint.ch") with value 0/1. */
static int dofset_item(const gpdm_skel *s, gpdm_pose_dofset *d, const char *tok, const char *item,
                       int value, gpdm_err *err)
{
    if (!*item)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "dof set '%s': empty item", tok);
    int j = gpdm_skel_find(s, item);
    if (j >= 0) {
        set_joint(s, d, j, value);
        return GPDM_OK;
    }
    const char *dot = strrchr(item, '.');
    if (!dot)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "dof set '%s': no joint '%s' in skeleton %s",
                            tok, item, skel_label(s));
    char jn[GPDM_NAME_MAX];
    size_t n = (size_t)(dot - item);
    if (n == 0 || n >= sizeof jn)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "dof set '%s': no joint '%.*s' in skeleton %s",
                            tok, (int)n, item, skel_label(s));
    memcpy(jn, item, n);
    jn[n] = '\0';
    j = gpdm_skel_find(s, jn);
    if (j < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "dof set '%s': no joint '%s' in skeleton %s",
                            tok, jn, skel_label(s));
    gpdm_chan ch;
    if (!parse_chan_type(dot + 1, &ch))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "dof set '%s': unknown channel '%s' (tx ty tz rx ry rz)", tok, dot + 1);
    const gpdm_joint *jt = &s->joints[j];
    for (int k = 0; k < jt->nchan; k++)
        if (jt->chan[k] == ch) {
            int c = jt->chan_first + k;
            if (c >= 0 && c < d->nchan) d->in[c] = (unsigned char)value;
            return GPDM_OK;
        }
    return gpdm_err_set(err, GPDM_ERR_INVALID, "dof set '%s': joint '%s' has no channel '%s'", tok,
                        jn, gpdm_chan_asf_name(ch));
}

int gpdm_pose_dofset_parse(const gpdm_skel *s, const char *spec, gpdm_pose_dofset *out,
                           gpdm_err *err)
{
    gpdm_pose_dofset_free(out);
    if (!spec) return gpdm_err_set(err, GPDM_ERR_INVALID, "dof set: no specification");
    int rc = dofset_alloc(s, out, 0, err);
    if (rc) return rc;
    char *copy = strdup(spec);
    if (!copy) {
        gpdm_pose_dofset_free(out);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "dof set: out of memory");
    }
    int idx = 0;
    char *p = copy;
    for (;;) {
        char *comma = strchr(p, ',');
        if (comma) *comma = '\0';
        char *tok = trim(p);
        if (!*tok) {
            rc = gpdm_err_set(err, GPDM_ERR_INVALID, "dof set '%s': empty item", spec);
            goto fail;
        }
        if (strcasecmp(tok, "all") == 0 || strcasecmp(tok, "default") == 0) {
            if (idx != 0) {
                rc = gpdm_err_set(err, GPDM_ERR_INVALID,
                                  "dof set '%s': '%s' is allowed only as the first item", tok, tok);
                goto fail;
            }
            if (strcasecmp(tok, "all") == 0)
                memset(out->in, 1, (size_t)out->nchan);
            else
                apply_default(s, out);
        } else {
            int value = 1;
            const char *item = tok;
            if (*tok == '-' || *tok == '+') {
                value = *tok == '+';
                item = trim(tok + 1);
                if (idx == 0) apply_default(s, out);
            }
            rc = dofset_item(s, out, tok, item, value, err);
            if (rc) goto fail;
        }
        idx++;
        if (!comma) break;
        p = comma + 1;
    }
    free(copy);
    dofset_count(out);
    return GPDM_OK;
fail:
    free(copy);
    gpdm_pose_dofset_free(out);
    return rc;
}

/* ---- config, codec, data --------------------------------------------------------------- */

void gpdm_pose_config_init(gpdm_pose_config *cfg)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->step = 1;
    cfg->unwrap = 1;
    cfg->drop_constant = 1;
    cfg->const_tol = GPDM_POSE_CONST_TOL;
    cfg->center = 1;
}

void gpdm_pose_codec_init(gpdm_pose_codec *c) { memset(c, 0, sizeof *c); }

void gpdm_pose_codec_free(gpdm_pose_codec *c)
{
    if (!c) return;
    free(c->col_chan);
    free(c->col_role);
    free(c->col_mean);
    free(c->chan_name);
    free(c->chan_role);
    free(c->chan_state);
    free(c->chan_col);
    free(c->chan_const);
    free(c->chan_lo);
    free(c->chan_hi);
    memset(c, 0, sizeof *c);
}

static int codec_alloc_chan(gpdm_pose_codec *c, int nchan)
{
    size_t n = (size_t)nchan;
    c->nchan = nchan;
    c->chan_name = calloc(n, sizeof *c->chan_name);
    c->chan_role = calloc(n, sizeof *c->chan_role);
    c->chan_state = calloc(n, sizeof *c->chan_state);
    c->chan_col = malloc(n * sizeof *c->chan_col);
    c->chan_const = calloc(n, sizeof *c->chan_const);
    c->chan_lo = calloc(n, sizeof *c->chan_lo);
    c->chan_hi = calloc(n, sizeof *c->chan_hi);
    if (!c->chan_name || !c->chan_role || !c->chan_state || !c->chan_col || !c->chan_const ||
        !c->chan_lo || !c->chan_hi)
        return GPDM_ERR_NOMEM;
    for (int i = 0; i < nchan; i++) c->chan_col[i] = -1;
    return GPDM_OK;
}

static int codec_alloc_col(gpdm_pose_codec *c, int D)
{
    size_t n = (size_t)(D > 0 ? D : 1);
    c->D = D;
    c->col_chan = calloc(n, sizeof *c->col_chan);
    c->col_role = calloc(n, sizeof *c->col_role);
    c->col_mean = calloc(n, sizeof *c->col_mean);
    return (c->col_chan && c->col_role && c->col_mean) ? GPDM_OK : GPDM_ERR_NOMEM;
}

void gpdm_pose_data_init(gpdm_pose_data *d) { memset(d, 0, sizeof *d); }

void gpdm_pose_data_free(gpdm_pose_data *d)
{
    if (!d) return;
    free(d->Y);
    free(d->starts);
    memset(d, 0, sizeof *d);
}

void gpdm_pose_root_position(const gpdm_skel *s, const double *frame, double p[3])
{
    const gpdm_joint *r = &s->joints[0];
    for (int i = 0; i < 3; i++) p[i] = r->offset[i];
    for (int k = 0; k < r->nchan; k++)
        if (r->chan[k] <= GPDM_CH_TZ) p[r->chan[k]] += frame[r->chan_first + k];
}

/* ---- features -------------------------------------------------------------------------- */

typedef struct feat {
    int N, nseq, nchan;
    int *starts;    /* nseq + 1 */
    double *F;      /* N x nchan, column-major: feature of channel c at row i is F[i + c*N] */
    double *lo, *hi; /* raw range per channel */
    int unwrapped;
} feat;

static void feat_free(feat *f)
{
    free(f->starts);
    free(f->F);
    free(f->lo);
    free(f->hi);
    memset(f, 0, sizeof *f);
}

static int check_motions(const gpdm_skel *s, const gpdm_motion *const *m, int nseq,
                         double frame_time, gpdm_err *err)
{
    if (nseq < 1 || !m)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: no training motions");
    for (int q = 0; q < nseq; q++) {
        if (!m[q] || !m[q]->data || m[q]->nframes < 1)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: motion %d has no frames", q + 1);
        if (m[q]->nchan != s->nchan)
            return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                                "pose: motion %d has %d channels, skeleton %s has %d", q + 1,
                                m[q]->nchan, skel_label(s), s->nchan);
        double ft = frame_time > 0 ? frame_time : m[0]->frame_time;
        if (!(m[q]->frame_time > 0) || !isfinite(m[q]->frame_time))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: motion %d has frame time %g", q + 1,
                                m[q]->frame_time);
        if (fabs(m[q]->frame_time - ft) > 1e-9 * ft)
            return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                                "pose: motion %d has frame time %.9g s, expected %.9g s", q + 1,
                                m[q]->frame_time, ft);
    }
    return GPDM_OK;
}

static int compute_features(const gpdm_skel *s, const gpdm_motion *const *m, int nseq, int step,
                            int unwrap, const gpdm_pose_role *role, feat *f, gpdm_err *err)
{
    memset(f, 0, sizeof *f);
    int nchan = s->nchan;
    f->nseq = nseq;
    f->nchan = nchan;
    f->starts = malloc((size_t)(nseq + 1) * sizeof *f->starts);
    if (!f->starts) goto nomem;
    long N = 0;
    for (int q = 0; q < nseq; q++) {
        f->starts[q] = (int)N;
        N += (m[q]->nframes + step - 1) / step;
        if (N > 100000000L) {
            feat_free(f);
            return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: too many frames");
        }
    }
    f->starts[nseq] = (int)N;
    f->N = (int)N;
    f->F = malloc((size_t)N * (size_t)nchan * sizeof *f->F);
    f->lo = malloc((size_t)nchan * sizeof *f->lo);
    f->hi = malloc((size_t)nchan * sizeof *f->hi);
    if (!f->F || !f->lo || !f->hi) goto nomem;
    for (int c = 0; c < nchan; c++) {
        f->lo[c] = HUGE_VAL;
        f->hi[c] = -HUGE_VAL;
    }
    for (int q = 0; q < nseq; q++) {
        const gpdm_motion *mo = m[q];
        int n = f->starts[q + 1] - f->starts[q];
        for (int c = 0; c < nchan; c++) {
            double *col = f->F + (size_t)c * (size_t)N + f->starts[q];
            int changed = 0;
            for (int i = 0; i < n; i++) {
                size_t fr = (size_t)i * (size_t)step;
                double raw = mo->data[fr * (size_t)nchan + (size_t)c];
                if (!isfinite(raw)) {
                    char nm[GPDM_POSE_NAME_MAX];
                    gpdm_pose_chan_name(s, c, nm, sizeof nm);
                    feat_free(f);
                    return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                        "pose: motion %d frame %zu channel %s is not finite", q + 1,
                                        fr + 1, nm);
                }
                if (raw < f->lo[c]) f->lo[c] = raw;
                if (raw > f->hi[c]) f->hi[c] = raw;
                double v = raw;
                if (role[c] == GPDM_POSE_ROOT_VEL) {
                    /* the root has no parent: world position = offset + channel, so the
                     * world-frame difference is the channel difference */
                    if (i > 0) {
                        v = raw - mo->data[(fr - (size_t)step) * (size_t)nchan + (size_t)c];
                    } else if (n > 1) {
                        v = mo->data[(size_t)step * (size_t)nchan + (size_t)c] - raw;
                    } else {
                        v = 0.0;
                    }
                } else if (unwrap && is_rot_role(role[c]) && i > 0) {
                    double k = round((col[i - 1] - raw) / 360.0);
                    if (k != 0.0) {
                        v = raw + 360.0 * k;
                        changed = 1;
                    }
                }
                col[i] = v;
            }
            f->unwrapped += changed;
        }
    }
    return GPDM_OK;
nomem:
    feat_free(f);
    return gpdm_err_set(err, GPDM_ERR_NOMEM, "pose: out of memory");
}

/* Fills name and role per channel from the skeleton. */
static int fill_chan_info(const gpdm_skel *s, gpdm_pose_codec *c, gpdm_err *err)
{
    int *joint = malloc((size_t)s->nchan * sizeof *joint);
    gpdm_chan *ch = malloc((size_t)s->nchan * sizeof *ch);
    int rc = (!joint || !ch) ? gpdm_err_set(err, GPDM_ERR_NOMEM, "pose: out of memory") : GPDM_OK;
    if (!rc) rc = chan_table(s, joint, ch, err);
    if (!rc)
        for (int i = 0; i < s->nchan; i++) {
            c->chan_role[i] = role_of(joint[i], ch[i]);
            snprintf(c->chan_name[i], sizeof c->chan_name[i], "%s.%s", s->joints[joint[i]].name,
                     gpdm_chan_asf_name(ch[i]));
        }
    free(joint);
    free(ch);
    return rc;
}

/* The codec fits skeleton s: same channels, names and roles. */
static int codec_check_skel(const gpdm_pose_codec *c, const gpdm_skel *s, gpdm_err *err)
{
    if (!c || c->nchan < 1 || !c->chan_role)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: empty codec");
    if (!s || s->nchan != c->nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "pose: the model has %d channels, skeleton %s has %d", c->nchan,
                            s ? skel_label(s) : "(none)", s ? s->nchan : 0);
    gpdm_pose_codec tmp;
    gpdm_pose_codec_init(&tmp);
    int rc = codec_alloc_chan(&tmp, s->nchan);
    if (rc) {
        gpdm_pose_codec_free(&tmp);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "pose: out of memory");
    }
    rc = fill_chan_info(s, &tmp, err);
    for (int i = 0; !rc && i < c->nchan; i++)
        if (strcmp(tmp.chan_name[i], c->chan_name[i]) != 0 || tmp.chan_role[i] != c->chan_role[i])
            rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                              "pose: channel %d is '%s' (%s) in the model but '%s' (%s) in "
                              "skeleton %s",
                              i, c->chan_name[i], role_name(c->chan_role[i]), tmp.chan_name[i],
                              role_name(tmp.chan_role[i]), skel_label(s));
    gpdm_pose_codec_free(&tmp);
    return rc;
}

static int make_data(const gpdm_pose_codec *c, const feat *f, gpdm_pose_data *d, gpdm_err *err)
{
    size_t N = (size_t)f->N;
    d->Y = malloc((N * (size_t)c->D > 0 ? N * (size_t)c->D : 1) * sizeof *d->Y);
    d->starts = malloc((size_t)(f->nseq + 1) * sizeof *d->starts);
    if (!d->Y || !d->starts) {
        gpdm_pose_data_free(d);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "pose: out of memory for Y");
    }
    d->N = f->N;
    d->D = c->D;
    d->nseq = f->nseq;
    d->unwrapped = f->unwrapped;
    memcpy(d->starts, f->starts, (size_t)(f->nseq + 1) * sizeof *d->starts);
    for (int j = 0; j < c->D; j++) {
        const double *src = f->F + (size_t)c->col_chan[j] * N;
        double *dst = d->Y + (size_t)j * N;
        double mu = c->col_mean[j];
        for (size_t i = 0; i < N; i++) dst[i] = src[i] - mu;
    }
    return GPDM_OK;
}

/* *cfg: cfg_in, or the defaults when NULL, checked. */
static int encode_config(const gpdm_pose_config *cfg_in, gpdm_pose_config *cfg, gpdm_err *err)
{
    if (cfg_in)
        *cfg = *cfg_in;
    else
        gpdm_pose_config_init(cfg);
    if (cfg->step < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: subsampling step %d (must be >= 1)",
                            cfg->step);
    if (!(cfg->const_tol >= 0) || !isfinite(cfg->const_tol))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: constant tolerance %g", cfg->const_tol);
    return GPDM_OK;
}

/* Statistics and state of every channel of codec (its channel arrays allocated) from the
 * features f: outside the dof set ds, dropped when constant to const_tol, else a column.
 * Returns the number of columns. */
static int set_chan_states(const feat *f, const gpdm_pose_dofset *ds, double const_tol,
                           gpdm_pose_codec *codec)
{
    int D = 0;
    for (int c = 0; c < f->nchan; c++) {
        const double *col = f->F + (size_t)c * (size_t)f->N;
        double sum = 0, lo = col[0], hi = col[0];
        for (int i = 0; i < f->N; i++) {
            sum += col[i];
            if (col[i] < lo) lo = col[i];
            if (col[i] > hi) hi = col[i];
        }
        double mean = sum / f->N;
        codec->chan_lo[c] = f->lo[c];
        codec->chan_hi[c] = f->hi[c];
        codec->chan_const[c] = mean;
        if (!ds->in[c]) {
            codec->chan_state[c] = GPDM_POSE_OUTSIDE;
            if (codec->chan_role[c] == GPDM_POSE_ROOT_VEL) codec->chan_const[c] = 0.0;
        } else if (codec->drop_constant && hi - lo <= const_tol) {
            codec->chan_state[c] = GPDM_POSE_DROPPED;
        } else {
            codec->chan_state[c] = GPDM_POSE_COLUMN;
            D++;
        }
    }
    return D;
}

/* The columns of codec (allocated, D of them) in order: root rotations, root velocities,
 * then the other channels, each channel in index order. */
static void order_columns(gpdm_pose_codec *codec)
{
    int j = 0;
    for (int pass = 0; pass < 3; pass++)
        for (int c = 0; c < codec->nchan; c++) {
            gpdm_pose_role r = codec->chan_role[c];
            int want = pass == 0   ? r == GPDM_POSE_ROOT_ROT
                       : pass == 1 ? r == GPDM_POSE_ROOT_VEL
                                   : (r == GPDM_POSE_ANGLE || r == GPDM_POSE_TRANS);
            if (!want || codec->chan_state[c] != GPDM_POSE_COLUMN) continue;
            codec->col_chan[j] = c;
            codec->col_role[j] = r;
            codec->col_mean[j] = codec->center ? codec->chan_const[c] : 0.0;
            codec->chan_col[c] = j;
            j++;
        }
}

/* The codec's channel table and settings from skeleton s, cfg and the first motion m0. */
static int codec_setup(const gpdm_skel *s, const gpdm_pose_config *cfg, const gpdm_motion *m0,
                       gpdm_pose_codec *codec, gpdm_err *err)
{
    if (codec_alloc_chan(codec, s->nchan))
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "pose: out of memory");
    int rc = fill_chan_info(s, codec, err);
    if (rc) return rc;
    codec->step = cfg->step;
    codec->unwrap = cfg->unwrap != 0;
    codec->center = cfg->center != 0;
    codec->drop_constant = cfg->drop_constant != 0;
    codec->const_tol = cfg->const_tol;
    codec->frame_time = m0->frame_time;
    gpdm_pose_root_position(s, m0->data, codec->root_start);
    return GPDM_OK;
}

int gpdm_pose_encode(const gpdm_skel *s, const gpdm_motion *const *motions, int nseq,
                     const gpdm_pose_config *cfg_in, gpdm_pose_codec *codec,
                     gpdm_pose_data *data, gpdm_err *err)
{
    gpdm_pose_codec_free(codec);
    gpdm_pose_data_free(data);
    gpdm_pose_config cfg;
    int rc = encode_config(cfg_in, &cfg, err);
    if (rc) return rc;
    if (!s || s->nchan < 1 || s->njoints < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: skeleton has no channels");
    rc = check_motions(s, motions, nseq, 0.0, err);
    if (rc) return rc;

    gpdm_pose_dofset dflt;
    gpdm_pose_dofset_init(&dflt);
    const gpdm_pose_dofset *ds = cfg.dofset;
    feat f;
    memset(&f, 0, sizeof f);
    if (!ds) {
        rc = gpdm_pose_dofset_default(s, &dflt, err);
        if (rc) return rc;
        ds = &dflt;
    }
    if (ds->nchan != s->nchan || !ds->in) {
        rc = gpdm_err_set(err, GPDM_ERR_MISMATCH,
                          "pose: dof set built for %d channels, skeleton %s has %d", ds->nchan,
                          skel_label(s), s->nchan);
        goto done;
    }
    rc = codec_setup(s, &cfg, motions[0], codec, err);
    if (rc) goto done;
    rc = compute_features(s, motions, nseq, cfg.step, codec->unwrap, codec->chan_role, &f, err);
    if (rc) goto done;
    int D = set_chan_states(&f, ds, cfg.const_tol, codec);
    if (D == 0) {
        rc = gpdm_err_set(err, GPDM_ERR_INVALID,
                          "pose: no channel of the dof set varies in the training data");
        goto done;
    }
    if (codec_alloc_col(codec, D)) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "pose: out of memory");
        goto done;
    }
    order_columns(codec);
    rc = make_data(codec, &f, data, err);

done:
    feat_free(&f);
    gpdm_pose_dofset_free(&dflt);
    if (rc) {
        gpdm_pose_codec_free(codec);
        gpdm_pose_data_free(data);
    }
    return rc;
}

int gpdm_pose_codec_apply(const gpdm_pose_codec *codec, const gpdm_skel *s,
                          const gpdm_motion *const *motions, int nseq, gpdm_pose_data *data,
                          gpdm_err *err)
{
    gpdm_pose_data_free(data);
    int rc = codec_check_skel(codec, s, err);
    if (rc) return rc;
    if (codec->step < 1 || codec->D < 1 || !codec->col_chan)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: invalid codec");
    rc = check_motions(s, motions, nseq, codec->frame_time, err);
    if (rc) return rc;
    feat f;
    rc = compute_features(s, motions, nseq, codec->step, codec->unwrap, codec->chan_role, &f, err);
    if (rc) return rc;
    rc = make_data(codec, &f, data, err);
    feat_free(&f);
    return rc;
}

/* ---- decoding -------------------------------------------------------------------------- */

void gpdm_pose_decode_opts_init(const gpdm_pose_codec *c, gpdm_pose_decode_opts *o)
{
    memset(o, 0, sizeof *o);
    if (c) {
        o->start_x = c->root_start[0];
        o->start_y = c->root_start[1];
        o->start_z = c->root_start[2];
    }
}

void gpdm_pose_decode_opts_from_frame(const gpdm_skel *s, const double *frame,
                                      gpdm_pose_decode_opts *o)
{
    double p[3];
    memset(o, 0, sizeof *o);
    gpdm_pose_root_position(s, frame, p);
    o->start_x = p[0];
    o->start_y = p[1];
    o->start_z = p[2];
    o->height_given = 1;
}

static double nearest_turn(double x, double ref) { return x + 360.0 * round((ref - x) / 360.0); }

/* Tait-Bryan decomposition of M = R(ax[0], out[0]) R(ax[1], out[1]) R(ax[2], out[2]) (the
 * axes distinct, angles in degrees), choosing of the two solutions and their 360-degree
 * shifts the one closest to ref. */
static void euler_decompose(const int ax[3], const double M[9], const double ref[3], double out[3])
{
    int i = ax[0], j = ax[1], k = ax[2];
    double e = ((j - i + 3) % 3 == 1) ? 1.0 : -1.0; /* +1 for cyclic orders xyz, yzx, zxy */
#define E(r, c) M[3 * (r) + (c)]
    double cb = hypot(E(i, i), E(i, j));
    double b = atan2(e * E(i, k), cb), a, c;
    if (cb > 1e-12) {
        a = atan2(-e * E(j, k), E(k, k));
        c = atan2(-e * E(i, j), E(i, i));
    } else { /* gimbal lock: keep a at its reference, solve c from the rest */
        double Ri[9], Rj[9], N[9];
        a = ref[0] * DEG;
        gpdm_rot_axis(i, ref[0], Ri);
        gpdm_rot_axis(j, b / DEG, Rj);
        gpdm_mat3_transpose(Ri, Ri);
        gpdm_mat3_transpose(Rj, Rj);
        gpdm_mat3_mul(Ri, M, N);
        gpdm_mat3_mul(Rj, N, N); /* = R(k, c) */
        int p = (k + 1) % 3, q = (k + 2) % 3;
        c = atan2(N[3 * q + p], N[3 * p + p]);
    }
#undef E
    double cand[2][3] = {{a / DEG, b / DEG, c / DEG},
                         {a / DEG + 180.0, 180.0 - b / DEG, c / DEG + 180.0}};
    double best = HUGE_VAL;
    for (int n = 0; n < 2; n++) {
        double d2 = 0, v[3];
        for (int m = 0; m < 3; m++) {
            v[m] = nearest_turn(cand[n][m], ref[m]);
            d2 += (v[m] - ref[m]) * (v[m] - ref[m]);
        }
        if (d2 < best) {
            best = d2;
            memcpy(out, v, sizeof v);
        }
    }
}

static double rewrap(double v, double lo, double hi)
{
    if (!(lo <= hi)) return v;
    if (v >= lo - REWRAP_TOL && v <= hi + REWRAP_TOL) return v;
    if (v > hi) {
        double w = v - 360.0 * ceil((v - hi - REWRAP_TOL) / 360.0); /* <= hi + tol */
        if (w < lo - REWRAP_TOL && lo - w > w + 360.0 - hi) w += 360.0;
        return w;
    }
    double w = v + 360.0 * ceil((lo - REWRAP_TOL - v) / 360.0); /* >= lo - tol */
    if (w > hi + REWRAP_TOL && w - hi > lo - (w - 360.0)) w -= 360.0;
    return w;
}

/* For a heading: the root's rotation axes in decomposition order, M = R(dax[0]) R(dax[1])
 * R(dax[2]), and dchan[m] the channel that holds angle m. The root needs three distinct
 * rotation axes and translations along x and z. */
static int heading_axes(const gpdm_skel *s, int dax[3], int dchan[3], gpdm_err *err)
{
    const gpdm_joint *root = &s->joints[0];
    int nrot = 0, rot_chan[6], rot_axis[6], has_t[3] = {0, 0, 0};
    for (int k = 0; k < root->nchan; k++) {
        if (root->chan[k] >= GPDM_CH_RX) {
            rot_chan[nrot] = root->chan_first + k;
            rot_axis[nrot++] = (int)root->chan[k] - GPDM_CH_RX;
        } else {
            has_t[root->chan[k]] = 1;
        }
    }
    if (nrot != 3 || rot_axis[0] == rot_axis[1] || rot_axis[1] == rot_axis[2] ||
        rot_axis[0] == rot_axis[2])
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                            "pose: a heading needs a root with three distinct rotation "
                            "axes (%s has %d rotation channels)",
                            root->name, nrot);
    if (!has_t[0] || !has_t[2])
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED,
                            "pose: a heading needs root translation channels along x and z");
    int asf = s->kind == GPDM_SKEL_ASF; /* ASF: M = R(c3) R(c2) R(c1) */
    for (int m = 0; m < 3; m++) {
        int src = asf ? 2 - m : m;
        dax[m] = rot_axis[src];
        dchan[m] = rot_chan[src];
    }
    return GPDM_OK;
}

/* Channel values of frame t into row: column values of Y plus their mean, the constants
 * elsewhere. Returns the first column that is not finite, -1 when all are. */
static int decode_values(const gpdm_pose_codec *codec, const double *Y, int t, int ldy, double *row)
{
    for (int c = 0; c < codec->nchan; c++) {
        int j = codec->chan_col[c];
        double v = codec->chan_const[c];
        if (j >= 0) {
            v = Y[(size_t)t + (size_t)j * (size_t)ldy] + codec->col_mean[j];
            if (!isfinite(v)) return j;
        }
        row[c] = v;
    }
    return -1;
}

/* The root path at frame t: pos[] starts at o's start and then adds the velocities in row
 * (turned by Ry when turn); row's root translations get the position. */
static void root_path(const gpdm_skel *s, const gpdm_pose_codec *codec,
                      const gpdm_pose_decode_opts *o, int t, int turn, const double Ry[9],
                      double pos[3], double *row)
{
    const gpdm_joint *root = &s->joints[0];
    double vel[3] = {0, 0, 0};
    for (int k = 0; k < root->nchan; k++)
        if (root->chan[k] <= GPDM_CH_TZ) vel[root->chan[k]] = row[root->chan_first + k];
    if (t == 0) {
        pos[0] = o->start_x;
        pos[1] = o->height_given ? o->start_y : codec->root_start[1];
        pos[2] = o->start_z;
    } else if (turn) {
        for (int i = 0; i < 3; i++)
            pos[i] += Ry[3 * i] * vel[0] + Ry[3 * i + 1] * vel[1] + Ry[3 * i + 2] * vel[2];
    } else {
        for (int i = 0; i < 3; i++)
            pos[i] += vel[i];
    }
    for (int k = 0; k < root->nchan; k++)
        if (root->chan[k] <= GPDM_CH_TZ)
            row[root->chan_first + k] = pos[root->chan[k]] - root->offset[root->chan[k]];
}

/* Root orientation at frame t turned by the heading: L' = Ry L, back into the root's
 * channels dchan (axes dax), the angles nearest those of the frame before (prev). */
static void turn_root(const gpdm_skel *s, int t, const double Ry[9], const int dax[3],
                      const int dchan[3], double prev[3], double *row)
{
    double C[9], CT[9];
    memcpy(C, s->joints[0].C, sizeof C);
    gpdm_mat3_transpose(C, CT);
    double L[9], M[9], tr[3], ref[3], ang[3] = {0.0, 0.0, 0.0};
    gpdm_skel_joint_local(s, 0, row, L, tr);
    gpdm_mat3_mul(Ry, L, L);
    gpdm_mat3_mul(CT, L, M);
    gpdm_mat3_mul(M, C, M);
    for (int m = 0; m < 3; m++)
        ref[m] = t == 0 ? row[dchan[m]] : prev[m];
    euler_decompose(dax, M, ref, ang);
    for (int m = 0; m < 3; m++) {
        row[dchan[m]] = ang[m];
        prev[m] = ang[m];
    }
}

int gpdm_pose_decode(const gpdm_pose_codec *codec, const gpdm_skel *s, const double *Y, int T,
                     int ldy, const gpdm_pose_decode_opts *o_in, gpdm_motion *out, gpdm_err *err)
{
    gpdm_motion_free(out);
    int rc = codec_check_skel(codec, s, err);
    if (rc) return rc;
    if (T < 1 || ldy < T || (!Y && codec->D > 0))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: decode of %d frames with ld %d", T, ldy);
    if (codec->step < 1 || !(codec->frame_time > 0) || (codec->D > 0 && !codec->col_chan))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: invalid codec");
    gpdm_pose_decode_opts o;
    if (o_in)
        o = *o_in;
    else
        gpdm_pose_decode_opts_init(codec, &o);
    if (!isfinite(o.start_x) || !isfinite(o.start_y) || !isfinite(o.start_z) ||
        !isfinite(o.heading_deg))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: non-finite start or heading");

    int turn = o.heading_deg != 0.0;
    /* decomposition order: M = R(dax[0]) R(dax[1]) R(dax[2]), dchan[m] holds angle m */
    int dax[3] = {0, 0, 0}, dchan[3] = {0, 0, 0};
    if (turn && (rc = heading_axes(s, dax, dchan, err))) return rc;
    rc = gpdm_motion_alloc(out, T, s->nchan, codec->frame_time * codec->step, err);
    if (rc) return rc;

    double Ry[9];
    gpdm_rot_axis(1, o.heading_deg, Ry);
    double pos[3], prev[3] = {0, 0, 0};
    int nchan = s->nchan;
    for (int t = 0; t < T; t++) {
        double *row = out->data + (size_t)t * (size_t)nchan;
        int bad = decode_values(codec, Y, t, ldy, row);
        if (bad >= 0) {
            gpdm_motion_free(out);
            return gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                "pose: decoded frame %d column %d is not finite", t + 1, bad);
        }
        root_path(s, codec, &o, t, turn, Ry, pos, row);
        if (turn) turn_root(s, t, Ry, dax, dchan, prev, row);
        if (o.rewrap)
            for (int c = 0; c < nchan; c++)
                if (is_rot_role(codec->chan_role[c]))
                    row[c] = rewrap(row[c], codec->chan_lo[c], codec->chan_hi[c]);
    }
    return GPDM_OK;
}

/* ---- codec text ------------------------------------------------------------------------ */

int gpdm_pose_codec_write(FILE *fp, const gpdm_pose_codec *c, gpdm_err *err)
{
    if (!fp || !c || c->nchan < 1 || !c->chan_name || (c->D > 0 && !c->col_chan))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: writing an empty codec");
    fprintf(fp, "pose_codec %d\n", GPDM_POSE_CODEC_VERSION);
    fprintf(fp, "pose.nchan %d\n", c->nchan);
    fprintf(fp, "pose.step %d\n", c->step);
    fprintf(fp, "pose.frame_time %.17g\n", c->frame_time);
    fprintf(fp, "pose.unwrap %d\n", c->unwrap);
    fprintf(fp, "pose.center %d\n", c->center);
    fprintf(fp, "pose.drop_constant %d\n", c->drop_constant);
    fprintf(fp, "pose.const_tol %.17g\n", c->const_tol);
    fprintf(fp, "pose.root_start %.17g %.17g %.17g\n", c->root_start[0], c->root_start[1],
            c->root_start[2]);
    for (int i = 0; i < c->nchan; i++)
        fprintf(fp, "pose.chan %d %s %s %s %.17g %.17g %.17g\n", i, c->chan_name[i],
                role_name(c->chan_role[i]), state_name(c->chan_state[i]), c->chan_const[i],
                c->chan_lo[i], c->chan_hi[i]);
    fprintf(fp, "pose.ncol %d\n", c->D);
    for (int j = 0; j < c->D; j++)
        fprintf(fp, "pose.col %d %d %s %.17g\n", j, c->col_chan[j], role_name(c->col_role[j]),
                c->col_mean[j]);
    fprintf(fp, "pose.end\n");
    if (ferror(fp)) return gpdm_err_set(err, GPDM_ERR_IO, "pose: writing the codec failed");
    return GPDM_OK;
}

static int parse_role(const char *t, gpdm_pose_role *r)
{
    for (int i = 0; i < 4; i++)
        if (t && strcmp(t, role_name((gpdm_pose_role)i)) == 0) {
            *r = (gpdm_pose_role)i;
            return 1;
        }
    return 0;
}

static int parse_state(const char *t, gpdm_pose_state *st)
{
    for (int i = 0; i < 3; i++)
        if (t && strcmp(t, state_name((gpdm_pose_state)i)) == 0) {
            *st = (gpdm_pose_state)i;
            return 1;
        }
    return 0;
}

static int get_int(char **p, long lo, long hi, long *out)
{
    return gpdm_parse_int(gpdm_tok(p), out) && *out >= lo && *out <= hi;
}

static int get_dbl(char **p, double *out) { return gpdm_parse_double(gpdm_tok(p), out); }

static int parse_fail(gpdm_err *err, const char *path, int line, const char *fmt, ...)
    GPDM_PRINTF(4, 5);
static int parse_fail(gpdm_err *err, const char *path, int line, const char *fmt, ...)
{
    char msg[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    return gpdm_err_set(err, GPDM_ERR_PARSE, "%s:%d: %s", path, line, msg);
}

enum { K_NCHAN, K_STEP, K_FT, K_UNWRAP, K_CENTER, K_DROP, K_TOL, K_START, K_NCOL, K_COUNT };

static const char *const k_codec_keys[K_COUNT] = {
    "pose.nchan",         "pose.step",      "pose.frame_time", "pose.unwrap", "pose.center",
    "pose.drop_constant", "pose.const_tol", "pose.root_start", "pose.ncol"};

/* The codec readers below report a parse error at `line` of `path` through this. */
#define CODEC_FAIL(...) return parse_fail(err, path, line, __VA_ARGS__)

/* The first line, "pose_codec VERSION" (key and the rest p). */
static int codec_read_header(const char *key, char *p, const char *path, int line, gpdm_err *err)
{
    long v;
    if (strcmp(key, "pose_codec") != 0)
        CODEC_FAIL("expected 'pose_codec %d', got '%s'", GPDM_POSE_CODEC_VERSION, key);
    if (!get_int(&p, 0, 1000000, &v)) CODEC_FAIL("bad pose codec version");
    if (v != GPDM_POSE_CODEC_VERSION)
        CODEC_FAIL("pose codec version %ld is not supported (this program reads %d)", v,
                   GPDM_POSE_CODEC_VERSION);
    return GPDM_OK;
}

/* "pose.end" (p: the rest of the line): every key seen, ncol_read columns for c->D, as
 * many channels in state 'col'. */
static int codec_read_end(char *p, const int seen[K_COUNT], int ncol_read, const gpdm_pose_codec *c,
                          const char *path, int line, gpdm_err *err)
{
    if (gpdm_tok(&p)) CODEC_FAIL("trailing text after 'pose.end'");
    for (int k = 0; k < K_COUNT; k++)
        if (!seen[k]) CODEC_FAIL("'pose.end' before '%s'", k_codec_keys[k]);
    if (ncol_read != c->D) CODEC_FAIL("%d of %d 'pose.col' lines", ncol_read, c->D);
    int ncolstate = 0;
    for (int i = 0; i < c->nchan; i++)
        ncolstate += c->chan_state[i] == GPDM_POSE_COLUMN;
    if (ncolstate != c->D)
        CODEC_FAIL("%d channels have state 'col' but there are %d columns", ncolstate, c->D);
    return GPDM_OK;
}

/* "pose.chan I NAME ROLE STATE CONST LO HI" (p: after the key), channel I = nchan_read of
 * out. */
static int codec_read_chan(char *p, const int seen[K_COUNT], int nchan_read, gpdm_pose_codec *out,
                           const char *path, int line, gpdm_err *err)
{
    long c;
    if (!seen[K_NCHAN]) CODEC_FAIL("'pose.chan' before 'pose.nchan'");
    if (seen[K_NCOL]) CODEC_FAIL("'pose.chan' after 'pose.ncol'");
    if (!get_int(&p, 0, out->nchan - 1, &c) || c != nchan_read)
        CODEC_FAIL("expected channel index %d", nchan_read);
    char *name = gpdm_tok(&p);
    if (!name || strlen(name) >= GPDM_POSE_NAME_MAX || !strchr(name, '.'))
        CODEC_FAIL("bad channel name");
    memcpy(out->chan_name[c], name, strlen(name) + 1);
    if (!parse_role(gpdm_tok(&p), &out->chan_role[c]))
        CODEC_FAIL("bad channel role (rootrot rootvel angle trans)");
    if (!parse_state(gpdm_tok(&p), &out->chan_state[c]))
        CODEC_FAIL("bad channel state (col drop out)");
    if (!get_dbl(&p, &out->chan_const[c]) || !get_dbl(&p, &out->chan_lo[c]) ||
        !get_dbl(&p, &out->chan_hi[c]))
        CODEC_FAIL("channel %ld needs three finite numbers: constant, low, high", c);
    if (out->chan_lo[c] > out->chan_hi[c]) CODEC_FAIL("channel %ld: low > high", c);
    if (gpdm_tok(&p)) CODEC_FAIL("trailing text");
    return GPDM_OK;
}

/* "pose.col J CHAN ROLE MEAN" (p: after the key), column J = ncol_read of out. */
static int codec_read_col(char *p, const int seen[K_COUNT], int ncol_read, gpdm_pose_codec *out,
                          const char *path, int line, gpdm_err *err)
{
    long j, c;
    gpdm_pose_role r;
    if (!seen[K_NCOL]) CODEC_FAIL("'pose.col' before 'pose.ncol'");
    if (!get_int(&p, 0, out->D - 1, &j) || j != ncol_read)
        CODEC_FAIL("expected column index %d", ncol_read);
    if (!get_int(&p, 0, out->nchan - 1, &c)) CODEC_FAIL("bad channel index");
    if (!parse_role(gpdm_tok(&p), &r)) CODEC_FAIL("bad column role");
    if (!get_dbl(&p, &out->col_mean[j])) CODEC_FAIL("bad column mean");
    if (gpdm_tok(&p)) CODEC_FAIL("trailing text");
    if (out->chan_state[c] != GPDM_POSE_COLUMN)
        CODEC_FAIL("column %ld: channel %ld has state '%s'", j, c, state_name(out->chan_state[c]));
    if (out->chan_col[c] >= 0)
        CODEC_FAIL("column %ld: channel %ld is already column %d", j, c, out->chan_col[c]);
    if (r != out->chan_role[c])
        CODEC_FAIL("column %ld has role '%s' but channel %ld has '%s'", j, role_name(r), c,
                   role_name(out->chan_role[c]));
    out->col_chan[j] = (int)c;
    out->col_role[j] = r;
    out->chan_col[c] = (int)j;
    return GPDM_OK;
}

/* The value of key k (one of k_codec_keys, named key) from p into out; pose.nchan and
 * pose.ncol allocate out's per-channel and per-column arrays. */
static int codec_read_value(int k, const char *key, char **p, const int seen[K_COUNT],
                            int nchan_read, gpdm_pose_codec *out, const char *path, int line,
                            gpdm_err *err)
{
    long v;
    double d;
    switch (k) {
    case K_NCHAN:
        if (!get_int(p, 1, 100000, &v)) CODEC_FAIL("bad channel count (1..100000)");
        if (codec_alloc_chan(out, (int)v))
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
        break;
    case K_STEP:
        if (!get_int(p, 1, 1000000, &v)) CODEC_FAIL("bad subsampling step (integer >= 1)");
        out->step = (int)v;
        break;
    case K_FT:
        if (!get_dbl(p, &d) || !(d > 0)) CODEC_FAIL("bad frame time (seconds > 0)");
        out->frame_time = d;
        break;
    case K_UNWRAP:
    case K_CENTER:
    case K_DROP:
        if (!get_int(p, 0, 1, &v)) CODEC_FAIL("'%s' must be 0 or 1", key);
        if (k == K_UNWRAP) out->unwrap = (int)v;
        if (k == K_CENTER) out->center = (int)v;
        if (k == K_DROP) out->drop_constant = (int)v;
        break;
    case K_TOL:
        if (!get_dbl(p, &d) || d < 0) CODEC_FAIL("bad constant tolerance");
        out->const_tol = d;
        break;
    case K_START:
        for (int i = 0; i < 3; i++)
            if (!get_dbl(p, &out->root_start[i])) CODEC_FAIL("root start needs 3 numbers");
        break;
    case K_NCOL:
        if (!seen[K_NCHAN]) CODEC_FAIL("'pose.ncol' before 'pose.nchan'");
        if (nchan_read != out->nchan)
            CODEC_FAIL("'pose.ncol' after %d of %d 'pose.chan' lines", nchan_read, out->nchan);
        if (!get_int(p, 1, out->nchan, &v)) CODEC_FAIL("bad column count (1..%d)", out->nchan);
        if (codec_alloc_col(out, (int)v))
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "%s: out of memory", path);
        break;
    }
    return GPDM_OK;
}

/* A "pose.<key> value..." line (key, the rest p) for one of k_codec_keys, each at most
 * once (seen). */
static int codec_read_key(const char *key, char *p, int seen[K_COUNT], int nchan_read,
                          gpdm_pose_codec *out, const char *path, int line, gpdm_err *err)
{
    int k;
    for (k = 0; k < K_COUNT; k++)
        if (strcmp(key, k_codec_keys[k]) == 0) break;
    if (k == K_COUNT) CODEC_FAIL("unknown key '%s'", key);
    if (seen[k]) CODEC_FAIL("'%s' given twice", key);
    int rc = codec_read_value(k, key, &p, seen, nchan_read, out, path, line, err);
    if (rc) return rc;
    if (gpdm_tok(&p)) CODEC_FAIL("trailing text after '%s'", key);
    seen[k] = 1;
    return GPDM_OK;
}

#undef CODEC_FAIL

int gpdm_pose_codec_read(gpdm_text *t, gpdm_pose_codec *out, gpdm_err *err)
{
    gpdm_pose_codec_free(out);
    const char *path = (t && t->path) ? t->path : "(codec)";
    int seen[K_COUNT] = {0};
    int nchan_read = 0, ncol_read = 0, header = 0, rc = GPDM_OK;
    char *line;
    if (!t) return gpdm_err_set(err, GPDM_ERR_INVALID, "pose: no text to read the codec from");
    for (;;) {
        line = gpdm_text_next(t);
        if (!line) {
            rc = gpdm_err_set(err, GPDM_ERR_PARSE, "%s:%d: pose codec ends before 'pose.end'",
                              path, t->line);
            goto fail;
        }
        char *p = line;
        char *key = gpdm_tok(&p);
        if (!key || key[0] == '#') continue;
        if (!header) {
            rc = codec_read_header(key, p, path, t->line, err);
            if (!rc) header = 1;
        } else if (strcmp(key, "pose.end") == 0) {
            rc = codec_read_end(p, seen, ncol_read, out, path, t->line, err);
            if (!rc) return GPDM_OK;
        } else if (strcmp(key, "pose.chan") == 0) {
            rc = codec_read_chan(p, seen, nchan_read, out, path, t->line, err);
            if (!rc) nchan_read++;
        } else if (strcmp(key, "pose.col") == 0) {
            rc = codec_read_col(p, seen, ncol_read, out, path, t->line, err);
            if (!rc) ncol_read++;
        } else {
            rc = codec_read_key(key, p, seen, nchan_read, out, path, t->line, err);
        }
        if (rc) goto fail;
    }
fail:
    gpdm_pose_codec_free(out);
    return rc ? rc : GPDM_ERR_PARSE;
}
