/* gen_pred: exact or sparse predictors for generation (see the header and docs/sparse.md,
 * "Sampling from a sparse model"). The sparse predictors are made from the sparse
 * objective's factor state at the model's saved state (gpdm_sparse_terms_eval leaves each
 * GP's Lm, A' factor and Z in its workspace), so learning and sampling share one
 * approximation and one set of inducing points. */
#include "gen/gen_pred.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "core/gpdm_json.h"
#include "core/gpdm_linalg.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

static int imin(int a, int b)
{
    return a < b ? a : b;
}

/* ---- selection --------------------------------------------------------------------------- */

void gpdm_gen_pred_opts_init(gpdm_gen_pred_opts *p)
{
    p->form = GPDM_GEN_PRED_AUTO;
    p->inducing = 0;
    p->kind = GPDM_GEN_PRED_KIND_MODEL;
}

int gpdm_gen_pred_form_parse(const char *s, gpdm_gen_pred_form *f)
{
    static const char *names[] = {"auto", "exact", "sparse"};
    for (int i = 0; s && i < 3; i++)
        if (!strcmp(s, names[i])) {
            *f = (gpdm_gen_pred_form)i;
            return 1;
        }
    return 0;
}

int gpdm_gen_pred_opts_check(const gpdm_gen_pred_opts *p, gpdm_err *err)
{
    if (!p) return gpdm_err_set(err, GPDM_ERR_INVALID, "predictor: no options");
    if (p->form != GPDM_GEN_PRED_AUTO && p->form != GPDM_GEN_PRED_EXACT &&
        p->form != GPDM_GEN_PRED_SPARSE)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "predictor: unknown form %d", (int)p->form);
    if (p->kind != GPDM_GEN_PRED_KIND_MODEL && p->kind != GPDM_SPARSE_DTC &&
        p->kind != GPDM_SPARSE_FITC)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "predictor: unknown sparse kind %d", p->kind);
    if (p->inducing < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "predictor: %d inducing points (must be >= 1)",
                            p->inducing);
    if (p->form == GPDM_GEN_PRED_EXACT && (p->inducing > 0 || p->kind != GPDM_GEN_PRED_KIND_MODEL))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "predictor: the exact predictor takes no inducing points or sparse "
                            "kind (--inducing, --sparse need --predictor sparse or auto)");
    return GPDM_OK;
}

int gpdm_gen_pred_resolve(const gpdm_model *m, const gpdm_gen_pred_opts *p, gpdm_gen_pred_choice *c,
                          gpdm_err *err)
{
    int rc = gpdm_gen_pred_opts_check(p, err);
    if (rc) return rc;
    memset(c, 0, sizeof *c);
    const int Nd = m->N - 2 * m->S;
    const int asked = p->inducing > 0 || p->kind != GPDM_GEN_PRED_KIND_MODEL;
    c->sparse = p->form == GPDM_GEN_PRED_SPARSE ||
                (p->form == GPDM_GEN_PRED_AUTO && (asked || m->settings.inducing > 0));
    c->by_rule = p->form == GPDM_GEN_PRED_AUTO && !c->sparse && Nd >= GPDM_GEN_PRED_AUTO_MIN_PAIRS;
    if (c->by_rule) c->sparse = 1;
    c->nd = Nd;
    if (!c->sparse) {
        c->m_x = Nd;
        c->m_y = m->N;
        return GPDM_OK;
    }
    const int M = c->by_rule ? (Nd + GPDM_GEN_PRED_AUTO_SHARE - 1) / GPDM_GEN_PRED_AUTO_SHARE
                             : p->inducing > 0 ? p->inducing : m->settings.inducing;
    c->from_model = !c->by_rule && p->inducing <= 0;
    if (M < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "predictor: the model was learned with the exact objective: a sparse "
                            "predictor needs a number of inducing points (--inducing M)");
    if (M < 2 * m->q + 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "predictor: %d inducing points: the sparse predictor needs at least "
                            "2q + 1 = %d",
                            M, 2 * m->q + 1);
    gpdm_sparse_opts_init(&c->o, M);
    if (p->kind != GPDM_GEN_PRED_KIND_MODEL)
        c->o.kind = (gpdm_sparse_kind)p->kind;
    else if (m->settings.inducing > 0)
        gpdm_sparse_kind_parse(m->settings.sparse, &c->o.kind);
    /* a sparse model: its learning's own sets; an exact model (the rule, or --inducing M):
     * placed by the poses - on 10_01 at M 100, spread against even: jitter x2.46 vs x5.70 */
    if (m->settings.inducing > 0)
        gpdm_sparse_place_parse(m->settings.inducing_place, &c->o.place);
    else
        c->o.place = GPDM_SPARSE_PLACE_SPREAD;
    c->m_x = imin(M, Nd);
    c->m_y = imin(M, m->N);
    return GPDM_OK;
}

void gpdm_gen_pred_describe(const gpdm_gen_pred_choice *c, char *buf, size_t n)
{
    if (c->sparse && c->by_rule)
        snprintf(buf, n, "sparse %s, M %d (%d pairs, %d frames; auto: %d pairs >= %d, M = N_d / %d)",
                 gpdm_sparse_kind_name(c->o.kind), c->o.M, c->m_x, c->m_y, c->nd,
                 GPDM_GEN_PRED_AUTO_MIN_PAIRS, GPDM_GEN_PRED_AUTO_SHARE);
    else if (c->sparse)
        snprintf(buf, n, "sparse %s, M %d (%d pairs, %d frames)", gpdm_sparse_kind_name(c->o.kind),
                 c->o.M, c->m_x, c->m_y);
    else
        snprintf(buf, n, "exact (%d pairs, %d frames)", c->m_x, c->m_y);
}

void gpdm_gen_pred_json(gpdm_json *j, const gpdm_gen_pred_choice *c)
{
    gpdm_json_obj_begin(j, "predictor");
    gpdm_json_str(j, "form", c->sparse ? "sparse" : "exact");
    if (c->sparse) {
        gpdm_json_str(j, "kind", gpdm_sparse_kind_name(c->o.kind));
        gpdm_json_int(j, "inducing", c->o.M);
        gpdm_json_str(j, "placement", gpdm_sparse_place_name(c->o.place));
        gpdm_json_str(j, "rule", c->by_rule ? "auto" : c->from_model ? "model" : "asked");
    }
    gpdm_json_int(j, "pairs", c->m_x);
    gpdm_json_int(j, "frames", c->m_y);
    gpdm_json_obj_end(j);
}

/* ---- the sparse predictor of one GP ------------------------------------------------------- */

/* Re-records the linalg message as "predictor: I - A'^-1 of the WHAT GP: message". */
static int prefix_err(gpdm_err *err, int st, const char *what)
{
    return gpdm_err_prefix(err, st, "predictor: I - A'^-1 of the %s GP", what);
}

/* Scratch of gp_predictor for m points and d targets (doubles). */
static size_t gp_predictor_doubles(size_t m, size_t d)
{
    return 3 * m * m + m * d + m;
}

/* From one GP's factor state g (gpdm_sparse.c: Lm, Ap = chol(A'), Z): the factor L (OUT,
 * m x m lower, zeros above) with L L^T = B_m^-1 and A_m = Lm^-T Z (OUT, m x d), both ld m;
 * *jitter (OUT): what K_mm's diagonal got (floor + escalation). buf: gp_predictor_doubles.
 * what names the GP in errors. */
static int gp_predictor(const gpdm_sparse_gp *g, double jitter_rel, double *L, double *Am,
                        double *jitter, double *buf, const char *what, gpdm_err *err)
{
    const int m = g->m, d = g->d;
    double *Ainv = buf + (size_t)m * m, *E = Ainv + (size_t)m * m, *scr = E + (size_t)m * m;
    double md = 0;
    for (int j = 0; j < m; j++)
        md += g->Kmm[IDX(j, j, m)];
    *jitter = jitter_rel * md / m + g->jitter;
    /* A_m = Lm^-T Z */
    memcpy(Am, g->Z, (size_t)m * d * sizeof *Am);
    cblas_dtrsm(CblasColMajor, CblasLeft, CblasLower, CblasTrans, CblasNonUnit, m, d, 1.0, g->Lm, m,
                Am, m);
    /* I - A'^-1, reversed (row and column order), factored: Lr Lr^T; D = J Lr J is upper
     * triangular with D D^T = I - A'^-1 */
    int rc = gpdm_linalg_chol_inverse(m, g->Ap, m, Ainv, m, err);
    for (int j = 0; j < m && !rc; j++)
        for (int i = 0; i < m; i++)
            E[IDX(i, j, m)] = (i == j ? 1.0 : 0.0) - Ainv[IDX(m - 1 - i, m - 1 - j, m)];
    if (!rc) rc = gpdm_linalg_chol(m, E, m, GPDM_LINALG_JITTER_MAX_REL, scr, NULL, err);
    if (rc) return prefix_err(err, rc, what);
    double *Dm = Ainv;
    for (int j = 0; j < m; j++)
        for (int i = 0; i < m; i++) {
            Dm[IDX(i, j, m)] = i <= j ? E[IDX(m - 1 - i, m - 1 - j, m)] : 0.0;
            L[IDX(i, j, m)] = i >= j ? g->Lm[IDX(i, j, m)] : 0.0;
        }
    /* L = Lm D^-T: lower times lower, so lower */
    cblas_dtrsm(CblasColMajor, CblasRight, CblasUpper, CblasTrans, CblasNonUnit, m, m, 1.0, Dm, m,
                L, m);
    return GPDM_OK;
}

/* Rows idx[0..n) of the din columns of V (ld ldv) into out (n x din, ld n). */
static void gather_rows(const double *V, int ldv, int din, const int *idx, int n, double *out)
{
    for (int k = 0; k < din; k++)
        for (int j = 0; j < n; j++)
            out[IDX(j, k, n)] = V[IDX(idx[j], k, ldv)];
}

/* The sparse predictors (either of d, r may be NULL) of model m with options o. */
static int sparse_build(const gpdm_model *m, const gpdm_sparse_opts *o, gpdm_dyn *d, gpdm_recon *r,
                        gpdm_err *err)
{
    gpdm_obj_problem p;
    gpdm_model_problem(m, &p);
    p.lambda = 1.0; /* the dynamics GP's factors do not depend on lambda (which may be 0) */
    gpdm_sparse_work w;
    int rc = gpdm_sparse_work_init(&w, &p, o, err);
    if (rc) return rc;
    const int q = m->q, D = m->D, mm = w.mx > w.my ? w.mx : w.my;
    const size_t np = gp_predictor_doubles((size_t)mm, (size_t)(D > q ? D : q));
    double *buf = malloc(
        (np + (size_t)mm * mm + (size_t)mm * (D > q ? D : q) + (size_t)mm * 2 * q) * sizeof *buf);
    double *L = buf ? buf + np : NULL, *Am = L ? L + (size_t)mm * mm : NULL;
    double *Zin = Am ? Am + (size_t)mm * (D > q ? D : q) : NULL, jit = 0;
    gpdm_obj_terms t;
    if (!buf) rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "predictor: out of memory (M %d)", o->M);
    if (!rc) rc = gpdm_model_theta(m, &p, w.theta, err);
    if (!rc) rc = gpdm_sparse_terms_eval(&p, w.theta, &t, &w, err);
    if (!rc && d) rc = gp_predictor(&w.x, w.jitter_rel, L, Am, &jit, buf, "dynamics", err);
    if (!rc && d) {
        gather_rows(w.U, w.Nd, 2 * q, w.jx, w.mx, Zin);
        rc = gpdm_dyn_init_predictor(d, Zin, w.mx, q, L, Am, m->a, jit, err);
    }
    if (!rc && r) rc = gp_predictor(&w.y, w.jitter_rel, L, Am, &jit, buf, "pose", err);
    if (!rc && r) {
        gather_rows(m->X, m->N, q, w.iy, w.my, Zin);
        rc = gpdm_recon_init_predictor(r, Zin, w.my, q, L, Am, D, m->b, m->codec.col_mean, m->w,
                                       jit, err);
    }
    free(buf);
    gpdm_sparse_work_free(&w);
    return rc;
}

int gpdm_gen_pred_build(const gpdm_model *m, const gpdm_gen_pred_choice *c, gpdm_dyn *d,
                        gpdm_recon *r, gpdm_err *err)
{
    if (d) memset(d, 0, sizeof *d);
    if (r) memset(r, 0, sizeof *r);
    if (!m || !c) return gpdm_err_set(err, GPDM_ERR_INVALID, "predictor: NULL argument");
    int rc = gpdm_model_check(m, err);
    if (rc) return rc;
    if (c->sparse) {
        rc = sparse_build(m, &c->o, d, r, err);
    } else {
        if (d) rc = gpdm_dyn_init(d, m->X, m->N, m->q, m->N, m->starts, m->S, m->a, err);
        if (!rc && r) rc = gpdm_recon_init(r, m, err);
    }
    if (rc) {
        gpdm_dyn_free(d);
        gpdm_recon_free(r);
    }
    return rc;
}
