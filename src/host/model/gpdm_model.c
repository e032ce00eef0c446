/* gpdm_model: the learned-model struct, its objective problem and mean reconstruction. */
#include "model/gpdm_model.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "core/gpdm_linalg.h"
#include "model/kern_rbf.h"

void gpdm_learn_settings_init(gpdm_learn_settings *s)
{
    memset(s, 0, sizeof *s);
    s->q = 3;
    snprintf(s->dofs, sizeof s->dofs, "default");
    s->subsample = 1;
    snprintf(s->lambda_spec, sizeof s->lambda_spec, "balanced");
    s->use_w = 1;
    s->w_every = GPDM_LEARN_W_EVERY;
    gpdm_obj_problem p;
    gpdm_obj_problem_defaults(&p);
    memcpy(s->a0, p.a, sizeof s->a0);
    memcpy(s->b0, p.b, sizeof s->b0);
    s->max_iter = GPDM_LEARN_ITERS;
    s->gtol = GPDM_LEARN_GTOL;
    s->ftol = GPDM_LEARN_FTOL;
    snprintf(s->backend, sizeof s->backend, "auto");
    s->seed = 1;
    s->fps = 120.0;
    snprintf(s->optimizer, sizeof s->optimizer, "%s", GPDM_LEARN_OPTIMIZER);
    s->plateau_k = GPDM_LEARN_PLATEAU_K;
    s->plateau_tol = GPDM_LEARN_PLATEAU_TOL;
    s->inducing = 0;
    snprintf(s->sparse, sizeof s->sparse, "dtc");
    snprintf(s->inducing_place, sizeof s->inducing_place, "%s", GPDM_LEARN_INDUCING_PLACE);
}

void gpdm_model_init(gpdm_model *m)
{
    memset(m, 0, sizeof *m);
    gpdm_pose_codec_init(&m->codec);
    gpdm_learn_settings_init(&m->settings);
}

void gpdm_model_free(gpdm_model *m)
{
    if (!m) return;
    free(m->motion_path);
    free(m->starts);
    free(m->w);
    free(m->X);
    free(m->Y);
    free(m->curve);
    gpdm_pose_codec_free(&m->codec);
    memset(m, 0, sizeof *m);
}

int gpdm_model_curve_push(gpdm_model *m, double iteration, double f, double gnorm_inf, double rms,
                          gpdm_err *err)
{
    if (m->curve_n >= m->curve_cap) {
        if (m->curve_cap > (1 << 26)) /* 2^26 rows of 4 doubles: 2 GiB */
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "model: learning curve too long");
        int cap = m->curve_cap ? 2 * m->curve_cap : 256;
        double *nc = realloc(m->curve, (size_t)cap * GPDM_MODEL_CURVE_COLS * sizeof *nc);
        if (!nc) return gpdm_err_set(err, GPDM_ERR_NOMEM, "model: out of memory (learning curve)");
        m->curve = nc;
        m->curve_cap = cap;
    }
    double *r = m->curve + (size_t)m->curve_n * GPDM_MODEL_CURVE_COLS;
    r[0] = iteration;
    r[1] = f;
    r[2] = gnorm_inf;
    r[3] = rms;
    m->curve_n++;
    return GPDM_OK;
}

void gpdm_model_curve_clear(gpdm_model *m)
{
    free(m->curve);
    m->curve = NULL;
    m->curve_n = m->curve_cap = 0;
}

int gpdm_model_alloc(gpdm_model *m, int N, int D, int q, int S, int nmotion, gpdm_err *err)
{
    free(m->motion_path);
    free(m->starts);
    free(m->w);
    free(m->X);
    free(m->Y);
    m->motion_path = NULL;
    m->starts = NULL;
    m->w = m->X = m->Y = NULL;
    if (N < 1 || D < 1 || q < 1 || S < 1 || nmotion < 0 || N > (1 << 24) || D > (1 << 20) ||
        q > (1 << 20) || S > N)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model: bad sizes N %d D %d q %d S %d", N, D, q,
                            S);
    m->N = N;
    m->D = D;
    m->q = q;
    m->S = S;
    m->nmotion = nmotion;
    m->starts = calloc((size_t)S + 1, sizeof *m->starts);
    m->w = malloc((size_t)D * sizeof *m->w);
    m->X = calloc((size_t)N * (size_t)q, sizeof *m->X);
    m->Y = calloc((size_t)N * (size_t)D, sizeof *m->Y);
    if (nmotion > 0) m->motion_path = calloc((size_t)nmotion, sizeof *m->motion_path);
    if (!m->starts || !m->w || !m->X || !m->Y || (nmotion > 0 && !m->motion_path))
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "model: out of memory (N %d, D %d)", N, D);
    for (int k = 0; k < D; k++)
        m->w[k] = 1.0;
    m->starts[S] = N;
    return GPDM_OK;
}

const char *gpdm_model_wmode_name(gpdm_obj_wmode w)
{
    switch (w) {
    case GPDM_OBJ_W_OFF: return "off";
    case GPDM_OBJ_W_FIXED: return "closed-form";
    case GPDM_OBJ_W_LEARN: return "gradient";
    }
    return "?";
}

void gpdm_model_problem(const gpdm_model *m, gpdm_obj_problem *p)
{
    gpdm_obj_problem_defaults(p);
    p->Y = m->Y;
    p->ldy = m->N;
    p->N = m->N;
    p->D = m->D;
    p->q = m->q;
    p->S = m->S;
    p->starts = m->starts;
    p->lambda = m->lambda;
    p->w_mode = m->w_mode;
    p->fix_a = m->fix_a;
    p->fix_b = m->fix_b;
    memcpy(p->a, m->a, sizeof p->a);
    memcpy(p->b, m->b, sizeof p->b);
    p->w = m->w;
    p->kappa2 = m->kappa2;
}

int gpdm_model_theta(const gpdm_model *m, const gpdm_obj_problem *p, double *theta, gpdm_err *err)
{
    return gpdm_obj_pack(p, m->X, m->N, m->a, m->b, m->w, theta, err);
}

void gpdm_model_set_theta(gpdm_model *m, const gpdm_obj_problem *p, const double *theta)
{
    gpdm_obj_unpack(p, theta, m->X, m->a, m->b, p->w_mode == GPDM_OBJ_W_LEARN ? m->w : NULL);
}

int gpdm_model_terms(const gpdm_model *m, gpdm_obj_terms *t, gpdm_err *err)
{
    gpdm_obj_problem p;
    gpdm_model_problem(m, &p);
    gpdm_obj_work w;
    memset(&w, 0, sizeof w);
    int rc = gpdm_obj_work_init(&w, &p, err);
    if (rc) return rc;
    double *theta = malloc(gpdm_obj_nparams(&p) * sizeof *theta);
    if (!theta) {
        gpdm_obj_work_free(&w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "model: out of memory");
    }
    rc = gpdm_model_theta(m, &p, theta, err);
    if (!rc) rc = gpdm_obj_terms_eval(&p, theta, t, &w, err);
    free(theta);
    gpdm_obj_work_free(&w);
    return rc;
}

int gpdm_model_reconstruct(const gpdm_model *m, const double *Xq, int T, double *Yq, gpdm_err *err)
{
    int N = m->N, D = m->D, q = m->q;
    if (T < 1 || !Xq || !Yq) return gpdm_err_set(err, GPDM_ERR_INVALID, "reconstruct: no points");
    double b[3];
    for (int i = 0; i < 3; i++) {
        b[i] = m->b[i];
        if (b[i] < GPDM_OBJ_HYP_MIN) b[i] = GPDM_OBJ_HYP_MIN;
        if (b[i] > GPDM_OBJ_HYP_MAX) b[i] = GPDM_OBJ_HYP_MAX;
    }
    size_t nn = (size_t)N * (size_t)N;
    double *K = malloc(nn * sizeof *K);
    double *B = malloc((size_t)N * (size_t)D * sizeof *B);
    double *Kc = malloc((size_t)N * (size_t)T * sizeof *Kc);
    double *scr = malloc((size_t)N * sizeof *scr);
    int rc = GPDM_OK;
    if (!K || !B || !Kc || !scr) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "reconstruct: out of memory");
        goto done;
    }
    rc = gpdm_kern_rbf_compute(m->X, N, q, b, K, N, err);
    if (rc) goto done;
    rc = gpdm_linalg_chol(N, K, N, GPDM_LINALG_JITTER_MAX_REL, scr, NULL, err);
    if (rc) goto done;
    memcpy(B, m->Y, (size_t)N * (size_t)D * sizeof *B);
    rc = gpdm_linalg_chol_solve(N, D, K, N, B, N, err);
    if (rc) goto done;
    /* Kc = K_Y(X, Xq), N x T */
    rc = gpdm_kern_rbf_cross(m->X, N, Xq, T, q, b, Kc, N, err);
    if (rc) goto done;
    /* Yq = Kc^T B  (T x D) */
    cblas_dgemm(CblasColMajor, CblasTrans, CblasNoTrans, T, D, N, 1.0, Kc, N, B, N, 0.0, Yq, T);
done:
    free(K);
    free(B);
    free(Kc);
    free(scr);
    return rc;
}

static int is_angle_col(const gpdm_model *m, int j)
{
    return m->codec.col_role &&
           (m->codec.col_role[j] == GPDM_POSE_ROOT_ROT || m->codec.col_role[j] == GPDM_POSE_ANGLE);
}

/* (noise + jitter) * sqrt(sum B^2 / (N na)) over B (N na values; B NULL: sum given as ssq),
 * noise = 1 / b3 clamped as the objective uses it. */
static int rms_of(const double *B, double ssq, int N, int na, double b3, double jit, double *rms,
                  gpdm_err *err)
{
    double s = ssq;
    if (B) {
        s = 0;
        for (size_t k = 0; k < (size_t)N * na; k++) s += B[k] * B[k];
    }
    b3 = fmin(fmax(b3, GPDM_OBJ_HYP_MIN), GPDM_OBJ_HYP_MAX);
    *rms = (1.0 / b3 + jit) * sqrt(s / ((double)N * na));
    if (!isfinite(*rms)) return gpdm_err_set(err, GPDM_ERR_NUMERIC, "recon rms: not finite");
    return GPDM_OK;
}

size_t gpdm_model_recon_rms_work_size(const gpdm_model *m)
{
    if (!m || m->N < 1 || m->D < 1) return 0;
    return (size_t)m->N * (size_t)m->N + (size_t)m->N * (size_t)m->D + (size_t)m->N;
}

int gpdm_model_recon_rms(const gpdm_model *m, double *work, double *rms, gpdm_err *err)
{
    const size_t need = gpdm_model_recon_rms_work_size(m);
    if (!need || !m->X || !m->Y || !rms)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "recon rms: empty model");
    double *own = NULL;
    if (!work) {
        work = own = malloc(need * sizeof *work);
        if (!own) return gpdm_err_set(err, GPDM_ERR_NOMEM, "recon rms: out of memory");
    }
    const int N = m->N, D = m->D;
    double *K = work, *B = K + (size_t)N * N, *scr = B + (size_t)N * D;
    double b[3];
    for (int i = 0; i < 3; i++)
        b[i] = fmin(fmax(m->b[i], GPDM_OBJ_HYP_MIN), GPDM_OBJ_HYP_MAX);
    int na = 0;
    for (int j = 0; j < D; j++)
        if (is_angle_col(m, j)) na++;
    const int all = na == 0;
    if (all) na = D;
    double jit = 0;
    int rc = gpdm_kern_rbf_compute(m->X, N, m->q, b, K, N, err);
    if (!rc) rc = gpdm_linalg_chol(N, K, N, GPDM_LINALG_JITTER_MAX_REL, scr, &jit, err);
    if (!rc) {
        for (int j = 0, a = 0; j < D; j++)
            if (all || is_angle_col(m, j))
                memcpy(B + (size_t)a++ * N, m->Y + (size_t)j * N, (size_t)N * sizeof *B);
        rc = gpdm_linalg_chol_solve(N, na, K, N, B, N, err);
    }
    if (!rc) rc = rms_of(B, N, N, na, b[2], jit, rms, err);
    free(own);
    return rc;
}

int gpdm_model_recon_rms_solved(const gpdm_model *m, const double *By, int ldb, double jitter,
                                double *rms, gpdm_err *err)
{
    if (!m || m->N < 1 || m->D < 1 || !By || ldb < m->N || !rms)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "recon rms: bad arguments");
    const int N = m->N, D = m->D;
    int na = 0;
    for (int j = 0; j < D; j++)
        if (is_angle_col(m, j)) na++;
    const int all = na == 0;
    double s = 0;
    for (int j = 0; j < D; j++) {
        if (!all && !is_angle_col(m, j)) continue;
        const double *c = By + (size_t)j * (size_t)ldb;
        for (int i = 0; i < N; i++) s += c[i] * c[i];
    }
    return rms_of(NULL, s, N, all ? D : na, m->b[2], jitter, rms, err);
}

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

int gpdm_model_check(const gpdm_model *m, gpdm_err *err)
{
    if (!m || m->N < 1 || m->D < 1 || m->q < 1 || m->S < 1 || !m->starts || !m->X || !m->Y || !m->w)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model: empty or incomplete");
    if (m->starts[0] != 0 || m->starts[m->S] != m->N)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model: sequence starts must run 0 .. N");
    for (int s = 0; s < m->S; s++)
        if (m->starts[s + 1] - m->starts[s] < 2)
            return gpdm_err_set(err, GPDM_ERR_INVALID, "model: sequence %d has fewer than 2 frames",
                                s + 1);
    if (m->codec.D != m->D)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model: pose codec has %d columns, Y has %d",
                            m->codec.D, m->D);
    if (!(m->lambda >= 0) || !isfinite(m->lambda))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model: lambda %g", m->lambda);
    for (int j = 0; j < 4; j++)
        if (!(m->a[j] > 0) || !isfinite(m->a[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "model: a%d = %g", j + 1, m->a[j]);
    for (int j = 0; j < 3; j++)
        if (!(m->b[j] > 0) || !isfinite(m->b[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "model: b%d = %g", j + 1, m->b[j]);
    for (int k = 0; k < m->D; k++)
        if (!(m->w[k] > 0) || !isfinite(m->w[k]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "model: w%d = %g", k + 1, m->w[k]);
    if (!all_finite(m->X, (size_t)m->N * m->q) || !all_finite(m->Y, (size_t)m->N * m->D))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model: non-finite X or Y");
    if (m->curve_n < 0 || (m->curve_n > 0 && !m->curve) ||
        !all_finite(m->curve, (size_t)m->curve_n * GPDM_MODEL_CURVE_COLS))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "model: bad learning curve");
    return GPDM_OK;
}
