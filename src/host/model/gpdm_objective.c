/* gpdm_objective: reference GPDM negative log posterior and gradient (see the header and
 * docs/gpdm-spec.md section 2).
 *
 * Cost per evaluation with gradient: two Cholesky factorisations and inverses (N^3/3 +
 * 2N^3/3, N_d likewise), K_Y^-1 Y as one dsymm with D columns (2 N^2 D), one dsyrk (N^2 D),
 * then O(N^2 q) contraction loops over the lower triangles. No allocation.
 *
 * TWO SIDES. An evaluation is the reconstruction side (K_Y: y_terms, y_grad) and the
 * dynamics side (K_X: dyn_side = pairs, K_X, its factor and inverse, the contraction into
 * dU and the a gradients), which share nothing they write: the dynamics side has its own
 * Cholesky scratch (scratch_x), jitter field (jitter_x), terms record and error record, and
 * writes no gradient entry. What it leaves in the work struct (dU, Bx, ga) is added into the
 * gradient afterwards by dyn_finish, with the start priors, in the same order whether the
 * sides ran one after the other (threads 1) or at once (threads 2, the dynamics side on the
 * work struct's persistent worker thread): the two are bit-identical. */
#include "model/gpdm_objective.h"

#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cblas.h>

#include "core/gpdm_linalg.h"
#include "core/gpdm_vmath.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

static const double LN_2PI = 1.8378770664093454835606594728112;

void gpdm_obj_problem_defaults(gpdm_obj_problem *p)
{
    memset(p, 0, sizeof *p);
    p->lambda = 1.0;
    p->w_mode = GPDM_OBJ_W_LEARN;
    p->b[0] = 1.0;
    p->b[1] = 1.0;
    p->b[2] = exp(1.0);
    p->a[0] = 0.1;
    p->a[1] = 1.0;
    p->a[2] = 0.9;
    p->a[3] = exp(1.0);
    p->kappa2 = GPDM_OBJ_KAPPA2_DEFAULT;
}

static unsigned eff_fix_b(const gpdm_obj_problem *p)
{
    return p->fix_b | (p->w_mode == GPDM_OBJ_W_LEARN ? 1u : 0u);
}

static double eff_kappa2(const gpdm_obj_problem *p)
{
    return p->kappa2 > 0.0 ? p->kappa2 : GPDM_OBJ_KAPPA2_DEFAULT;
}

static int good_pos(double v)
{
    return isfinite(v) && v > 0.0;
}

int gpdm_obj_problem_check(const gpdm_obj_problem *p, gpdm_err *err)
{
    if (!p) return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: no problem given");
    if (p->N < 2 || p->D < 1 || p->q < 1 || p->N > 1000000 || p->D > 1000000 || p->q > 1000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: bad sizes N=%d D=%d q=%d",
                            p->N, p->D, p->q);
    if (!p->Y || p->ldy < p->N)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: Y missing or ldy %d < N %d",
                            p->ldy, p->N);
    if (p->S < 1 || !p->starts)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: no sequences");
    if (p->starts[0] != 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: first sequence starts at %d, "
                            "not 0", p->starts[0]);
    for (int s = 0; s < p->S; s++) {
        long end = s + 1 < p->S ? p->starts[s + 1] : p->N;
        if (end - p->starts[s] < 2)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "objective: sequence %d (frames %d..%ld) has fewer than 2 "
                                "frames",
                                s + 1, p->starts[s], end - 1);
    }
    if (!isfinite(p->lambda) || p->lambda < 0.0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: lambda %g is not >= 0",
                            p->lambda);
    if (p->w_mode != GPDM_OBJ_W_OFF && p->w_mode != GPDM_OBJ_W_FIXED &&
        p->w_mode != GPDM_OBJ_W_LEARN)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: bad W mode %d", (int)p->w_mode);
    if ((p->fix_a & ~0xFu) || (p->fix_b & ~0x7u))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: bad fixed-hyperparameter mask");
    for (int j = 0; j < 4; j++)
        if ((p->fix_a >> j & 1u) && !good_pos(p->a[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: held a%d = %g is not > 0",
                                j + 1, p->a[j]);
    unsigned fb = eff_fix_b(p);
    for (int j = 0; j < 3; j++)
        if ((fb >> j & 1u) && !good_pos(p->b[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: held b%d = %g is not > 0",
                                j + 1, p->b[j]);
    if (p->w_mode == GPDM_OBJ_W_FIXED && p->w)
        for (int k = 0; k < p->D; k++)
            if (!good_pos(p->w[k]))
                return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: w%d = %g is not > 0",
                                    k + 1, p->w[k]);
    if (isnan(p->kappa2) || isinf(p->kappa2))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: kappa^2 %g", p->kappa2);
    return GPDM_OK;
}

void gpdm_obj_layout_get(const gpdm_obj_problem *p, gpdm_obj_layout *lay)
{
    size_t k = (size_t)p->N * (size_t)p->q;
    lay->nx = k;
    for (int j = 0; j < 4; j++) lay->ia[j] = (p->fix_a >> j & 1u) ? -1 : (int)k++;
    unsigned fb = eff_fix_b(p);
    for (int j = 0; j < 3; j++) lay->ib[j] = (fb >> j & 1u) ? -1 : (int)k++;
    if (p->w_mode == GPDM_OBJ_W_LEARN) {
        lay->iw = (long)k;
        k += (size_t)p->D;
    } else {
        lay->iw = -1;
    }
    lay->n = k;
}

size_t gpdm_obj_nparams(const gpdm_obj_problem *p)
{
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    return lay.n;
}

int gpdm_obj_pack(const gpdm_obj_problem *p, const double *X, int ldx, const double a[4],
                  const double b[3], const double *w, double *theta, gpdm_err *err)
{
    if (!p || !X || !theta || ldx < p->N || p->N < 1 || p->q < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_obj_pack: bad arguments");
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    for (int d = 0; d < p->q; d++)
        for (int i = 0; i < p->N; i++) theta[IDX(i, d, p->N)] = X[IDX(i, d, ldx)];
    for (int j = 0; j < 4; j++) {
        if (lay.ia[j] < 0) continue;
        if (!a || !good_pos(a[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_obj_pack: a%d not > 0", j + 1);
        theta[lay.ia[j]] = log(a[j]);
    }
    for (int j = 0; j < 3; j++) {
        if (lay.ib[j] < 0) continue;
        if (!b || !good_pos(b[j]))
            return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_obj_pack: b%d not > 0", j + 1);
        theta[lay.ib[j]] = log(b[j]);
    }
    if (lay.iw >= 0)
        for (int k = 0; k < p->D; k++) {
            double v = w ? w[k] : 1.0;
            if (!good_pos(v))
                return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_obj_pack: w%d not > 0", k + 1);
            theta[lay.iw + k] = log(v);
        }
    return GPDM_OK;
}

/* exp(l) clamped to [HYP_MIN, HYP_MAX]; *active = 1 when not clamped. */
static double hyp_from_log(double l, double *active)
{
    double h = exp(l);
    if (h < GPDM_OBJ_HYP_MIN) {
        *active = 0.0;
        return GPDM_OBJ_HYP_MIN;
    }
    if (h > GPDM_OBJ_HYP_MAX) {
        *active = 0.0;
        return GPDM_OBJ_HYP_MAX;
    }
    *active = 1.0;
    return h;
}

static double hyp_clamp(double h)
{
    return h < GPDM_OBJ_HYP_MIN ? GPDM_OBJ_HYP_MIN : h > GPDM_OBJ_HYP_MAX ? GPDM_OBJ_HYP_MAX : h;
}

typedef gpdm_obj_hyp hyp; /* resolved hyperparameters (gpdm_objective.h) */

static void resolve_ab(const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                       const double *theta, hyp *h)
{
    for (int j = 0; j < 4; j++) {
        if (lay->ia[j] >= 0) {
            h->a[j] = hyp_from_log(theta[lay->ia[j]], &h->act_a[j]);
        } else {
            h->a[j] = hyp_clamp(p->a[j]);
            h->act_a[j] = 0.0;
        }
    }
    for (int j = 0; j < 3; j++) {
        if (lay->ib[j] >= 0) {
            h->b[j] = hyp_from_log(theta[lay->ib[j]], &h->act_b[j]);
        } else {
            h->b[j] = hyp_clamp(p->b[j]);
            h->act_b[j] = 0.0;
        }
    }
}

static void resolve_w(const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                      const double *theta, double *wv, double *wact)
{
    for (int k = 0; k < p->D; k++) {
        if (p->w_mode == GPDM_OBJ_W_LEARN) {
            wv[k] = hyp_from_log(theta[lay->iw + k], &wact[k]);
        } else {
            wv[k] = (p->w_mode == GPDM_OBJ_W_FIXED && p->w) ? hyp_clamp(p->w[k]) : 1.0;
            wact[k] = 0.0;
        }
    }
}

void gpdm_obj_resolve(const gpdm_obj_problem *p, const gpdm_obj_layout *lay, const double *theta,
                      gpdm_obj_hyp *h, double *wv, double *wact)
{
    resolve_ab(p, lay, theta, h);
    resolve_w(p, lay, theta, wv, wact);
}

void gpdm_obj_unpack(const gpdm_obj_problem *p, const double *theta, double *X, double a[4],
                     double b[3], double *w)
{
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    if (X) memcpy(X, theta, lay.nx * sizeof *X);
    hyp h;
    resolve_ab(p, &lay, theta, &h);
    if (a) memcpy(a, h.a, sizeof h.a);
    if (b) memcpy(b, h.b, sizeof h.b);
    if (w) {
        for (int k = 0; k < p->D; k++) {
            double act;
            if (p->w_mode == GPDM_OBJ_W_LEARN)
                w[k] = hyp_from_log(theta[lay.iw + k], &act);
            else
                w[k] = (p->w_mode == GPDM_OBJ_W_FIXED && p->w) ? hyp_clamp(p->w[k]) : 1.0;
        }
    }
}

/* ---- workspace ------------------------------------------------------------------------ */

static size_t work_doubles(size_t N, size_t D, size_t q, size_t Nd)
{
    return 3 * N * N + 2 * N * D + 3 * D + 3 * Nd * Nd + 2 * q * Nd * 2 + 2 * q * Nd +
           (N > Nd ? N : Nd) + Nd;
}

size_t gpdm_obj_work_size(const gpdm_obj_problem *p)
{
    if (p->S < 1 || (long)p->N < 2L * p->S || p->D < 1 || p->q < 1) return 0;
    size_t Nd = (size_t)(p->N - 2 * p->S);
    return work_doubles((size_t)p->N, (size_t)p->D, (size_t)p->q, Nd);
}

static void worker_stop(gpdm_obj_work *w);

void gpdm_obj_work_free(gpdm_obj_work *w)
{
    if (!w) return;
    worker_stop(w);
    free(w->mem);
    free(w->pair_t);
    memset(w, 0, sizeof *w);
}

int gpdm_obj_work_init(gpdm_obj_work *w, const gpdm_obj_problem *p, gpdm_err *err)
{
    memset(w, 0, sizeof *w);
    int st = gpdm_obj_problem_check(p, err);
    if (st) return st;
    size_t N = (size_t)p->N, D = (size_t)p->D, q = (size_t)p->q;
    size_t Nd = (size_t)(p->N - 2 * p->S);
    w->mem = malloc(work_doubles(N, D, q, Nd) * sizeof(double));
    w->pair_t = malloc((Nd ? Nd : 1) * sizeof(int));
    if (!w->mem || !w->pair_t) {
        gpdm_obj_work_free(w);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "objective: out of memory (N=%zu)", N);
    }
    double *m = w->mem;
    w->Ky = m; m += N * N;
    w->Gy = m; m += N * N;
    w->Ry = m; m += N * N;
    w->By = m; m += N * D;
    w->BWy = m; m += N * D;
    w->cy = m; m += D;
    w->wv = m; m += D;
    w->wact = m; m += D;
    w->Kx = m; m += Nd * Nd;
    w->Gx = m; m += Nd * Nd;
    w->Rx = m; m += Nd * Nd;
    w->U = m; m += 2 * q * Nd;
    w->dU = m; m += 2 * q * Nd;
    w->Xo = m; m += q * Nd;
    w->Bx = m; m += q * Nd;
    w->scratch_x = m; m += Nd;
    w->scratch = m;
    w->threads = 1;
    w->N = p->N;
    w->D = p->D;
    w->q = p->q;
    w->S = p->S;
    w->Nd = (int)Nd;
    return GPDM_OK;
}

static int work_matches(const gpdm_obj_problem *p, const gpdm_obj_work *w, gpdm_err *err)
{
    if (!w || !w->mem || w->N != p->N || w->D != p->D || w->q != p->q || w->S != p->S)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "objective: workspace was not built for this problem's sizes");
    return GPDM_OK;
}

/* ---- the pieces ----------------------------------------------------------------------- */

/* Re-records the linalg message as "objective: WHAT: message". */
static int prefix_err(gpdm_err *err, int st, const char *what)
{
    return gpdm_err_prefix(err, st, "objective: %s", what);
}

/* The kernels' exponentials: gpdm_vexp_scaled (core/gpdm_vmath.h, libmvec's AVX2 exp where
 * the CPU has it) over each column's contiguous run of arguments -b/2 r^2. gen_dyn.c builds
 * its K_X through gpdm_obj_kx_build, so the two stay equal bit for bit (test_gen_energy). */

/* The kernel builds' and contractions' loops, also compiled for AVX2 and picked at run time
 * (an ifunc): 4 doubles a step instead of SSE2's 2. AVX2 without FMA: the same IEEE
 * operations in the same order (no contraction, no reassociation: the reductions stay in
 * order), so the values are bit-identical whichever clone runs (K_X stays gen_dyn.c's). */
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__)
#define HOT_LOOPS __attribute__((target_clones("avx2", "default")))
#else
#define HOT_LOOPS
#endif

/* r2[i] = |x_i - x_j|^2 for i = j+1 .. N-1 (X N x q, column-major), the coordinates
 * outermost so every loop is contiguous in i; inlined into each caller's clone, so K_Y's
 * build and its gradient see the same values bit for bit. */
static inline void sqdist_column(int N, int q, const double *X, int j, double *r2)
{
    for (int i = j + 1; i < N; i++) r2[i] = 0.0;
    for (int d = 0; d < q; d++) {
        const double *xd = X + IDX(0, d, N);
        const double xj = xd[j];
        for (int i = j + 1; i < N; i++) {
            double df = xd[i] - xj;
            r2[i] += df * df;
        }
    }
}

/* K_Y from X and b; factor, K_Y^-1 (lower triangle, into w->Gy: y_grad takes it from there),
 * K_Y^-1 Y as one dsymm with it, diag(Y^T K_Y^-1 Y). *ldet = ln|K_Y|. The gradient needs
 * K_Y^-1 anyway, and the dsymm takes 2/3 of the time of dpotrs's two triangular solves with D
 * right-hand sides (at N 130, D 46: 60 vs 88 us). Evaluations without the gradient (rare:
 * `gpdm info`, the start, the W update) take the same path, so L does not depend on whether
 * the gradient was asked for (test_objective_threads). */
HOT_LOOPS static int build_ky(const gpdm_obj_problem *p, const double *X, const double b[3],
                              gpdm_obj_work *w, double *ldet, gpdm_err *err)
{
    const int N = p->N, D = p->D, q = p->q;
    const double b1 = b[0], hb2 = 0.5 * b[1], noise = 1.0 / b[2];
    double *K = w->Ky, *R = w->Ry;
    for (int j = 0; j < N; j++) { /* column j of the lower triangles, then row j of K's upper */
        double *rc = R + IDX(0, j, N), *kc = K + IDX(0, j, N);
        rc[j] = b1;
        kc[j] = b1 + noise;
        sqdist_column(N, q, X, j, rc);
        for (int i = j + 1; i < N; i++) rc[i] = -hb2 * rc[i];
        gpdm_vexp_scaled(N - j - 1, rc + j + 1, b1);
        for (int i = j + 1; i < N; i++) kc[i] = K[IDX(j, i, N)] = rc[i];
    }
    int st = gpdm_linalg_chol(N, K, N, GPDM_LINALG_JITTER_MAX_REL, w->scratch, &w->jitter_y,
                              err);
    if (st) return prefix_err(err, st, "K_Y");
    *ldet = gpdm_linalg_chol_logdet(N, K, N);
    if ((st = gpdm_linalg_chol_inverse_lower(N, K, N, w->Gy, N, err))) return st;
    cblas_dsymm(CblasColMajor, CblasLeft, CblasLower, N, D, 1.0, w->Gy, N, p->Y, p->ldy, 0.0,
                w->By, N);
    for (int k = 0; k < D; k++) {
        const double *y = p->Y + IDX(0, k, p->ldy), *bk = w->By + IDX(0, k, N);
        double s = 0.0;
        for (int i = 0; i < N; i++) s += y[i] * bk[i];
        w->cy[k] = s;
    }
    return GPDM_OK;
}

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

/* ---- the terms of L and their gradients ------------------------------------------------ */

/* The reconstruction terms y_logdet, y_trace into t; leaves K_Y factored and inverted in w
 * (build_ky). */
static int y_terms(const gpdm_obj_problem *p, const double *X, const hyp *h, gpdm_obj_work *w,
                   gpdm_obj_terms *t, gpdm_err *err)
{
    const int D = p->D;
    double ldet;
    int st = build_ky(p, X, h->b, w, &ldet, err);
    if (st) return st;
    t->y_logdet = 0.5 * D * ldet;
    double tr = 0.0;
    for (int k = 0; k < D; k++) tr += w->wv[k] * w->wv[k] * w->cy[k];
    t->y_trace = 0.5 * tr;
    return GPDM_OK;
}

/* Gradient of the reconstruction terms (with the b hyperpriors) from y_terms' state in w:
 * adds dL/dX into grad[0 .. N q), writes dL/d ln b_j at grad[lay->ib[j]]. */
HOT_LOOPS static void y_grad(const gpdm_obj_problem *p, const gpdm_obj_layout *lay,
                             const double *X, const hyp *h, gpdm_obj_work *w, double *grad)
{
    const int N = p->N, D = p->D, q = p->q;
    double *G = w->Gy, *R = w->Ry, *gX = grad; /* G: K_Y^-1 from y_terms */
    for (int k = 0; k < D; k++) {
        double wk = w->wv[k];
        const double *bk = w->By + IDX(0, k, N);
        double *o = w->BWy + IDX(0, k, N);
        for (int i = 0; i < N; i++) o[i] = bk[i] * wk;
    }
    /* G_Y = D/2 K^-1 - 1/2 (K^-1 Y W)(K^-1 Y W)^T, lower triangle */
    cblas_dsyrk(CblasColMajor, CblasLower, CblasNoTrans, N, D, -0.5, w->BWy, N, 0.5 * D, G, N);
    /* dL/dx_i = sum_j c_ij (x_i - x_j), c_ij = -2 b2 G_ij K_rbf,ij (i != j): gX += P X with
     * P = diag(row sums of C) - C, which overwrites G's lower triangle (one dsymm) */
    const double b2 = h->b[1];
    double sumM = 0.0, sumMr = 0.0, trG = 0.0;
    double *rs = w->scratch, *r2 = w->BWy; /* BWy is spent (dsyrk above): a column of r^2 */
    memset(rs, 0, (size_t)N * sizeof *rs);
    for (int j = 0; j < N; j++) {
        double gjj = G[IDX(j, j, N)];
        trG += gjj;
        sumM += gjj * R[IDX(j, j, N)];
        sqdist_column(N, q, X, j, r2);
        double *gc = G + IDX(0, j, N);
        const double *rc = R + IDX(0, j, N);
        double rsj = 0.0;
        for (int i = j + 1; i < N; i++) {
            double m = gc[i] * rc[i];
            sumM += 2.0 * m;
            sumMr += 2.0 * m * r2[i];
            double c = -2.0 * b2 * m;
            gc[i] = -c;
            rs[i] += c;
            rsj += c;
        }
        rs[j] += rsj;
    }
    for (int j = 0; j < N; j++) G[IDX(j, j, N)] = rs[j];
    cblas_dsymm(CblasColMajor, CblasLeft, CblasLower, N, q, 1.0, G, N, X, N, 1.0, gX, N);
    double gb[3] = {sumM + 1.0, -0.5 * b2 * sumMr + 1.0, -trG / h->b[2] + 1.0};
    for (int j = 0; j < 3; j++)
        if (lay->ib[j] >= 0) grad[lay->ib[j]] = h->act_b[j] * gb[j];
}

/* The dynamics pairs from X: w->pair_t (each pair's output frame), w->U (inputs
 * u_t = [x_{t-1}; x_{t-2}]) and w->Xo (outputs x_t). */
static void x_pairs(const gpdm_obj_problem *p, const double *X, gpdm_obj_work *w)
{
    const int N = p->N, q = p->q, S = p->S, Nd = w->Nd;
    int np = 0;
    for (int s = 0; s < S; s++) {
        int end = s + 1 < S ? p->starts[s + 1] : N;
        for (int tt = p->starts[s] + 2; tt < end; tt++) w->pair_t[np++] = tt;
    }
    /* np == Nd by the sequence rule */
    double *U = w->U, *Xo = w->Xo;
    for (int pi = 0; pi < Nd; pi++) {
        int tt = w->pair_t[pi];
        for (int d = 0; d < q; d++) {
            U[IDX(pi, d, Nd)] = X[IDX(tt - 1, d, N)];
            U[IDX(pi, q + d, Nd)] = X[IDX(tt - 2, d, N)];
            Xo[IDX(pi, d, Nd)] = X[IDX(tt, d, N)];
        }
    }
}

/* K_X (gpdm_objective.h): column j of the lower triangles, then row j of K's upper. */
HOT_LOOPS void gpdm_obj_kx_build(int Nd, int q2, const double *U, const double a[4], double *K,
                                 double *R, double *col)
{
    const double a1 = a[0], a2 = a[1], a3 = a[2], a4 = a[3];
    for (int j = 0; j < Nd; j++) {
        double *rc = R ? R + IDX(0, j, Nd) : col, *kc = K + IDX(0, j, Nd);
        for (int i = j; i < Nd; i++) rc[i] = kc[i] = 0.0; /* r^2, u_i.u_j: d outermost */
        for (int d = 0; d < q2; d++) {
            const double *ud = U + IDX(0, d, Nd);
            const double uj = ud[j];
            for (int i = j; i < Nd; i++) {
                double ui = ud[i];
                rc[i] += (ui - uj) * (ui - uj);
                kc[i] += ui * uj;
            }
        }
        for (int i = j; i < Nd; i++) {
            rc[i] = -0.5 * a2 * rc[i];
            kc[i] = a3 * kc[i];
        }
        gpdm_vexp_scaled(Nd - j, rc + j, a1);
        kc[j] = rc[j] + kc[j] + 1.0 / a4;
        for (int i = j + 1; i < Nd; i++) kc[i] = K[IDX(j, i, Nd)] = rc[i] + kc[i];
    }
}

/* The dynamics terms x_logdet, x_trace into t from K_X in w->Kx: factors it and leaves
 * K_X^-1 X_out in w->Bx. */
static int x_terms(const gpdm_obj_problem *p, gpdm_obj_work *w, gpdm_obj_terms *t,
                   gpdm_err *err)
{
    const int q = p->q, Nd = w->Nd;
    const double lambda = p->lambda;
    double *K = w->Kx, *Xo = w->Xo;
    double ldx = 0.0, trx = 0.0;
    if (Nd > 0) {
        int st = gpdm_linalg_chol(Nd, K, Nd, GPDM_LINALG_JITTER_MAX_REL, w->scratch_x,
                                  &w->jitter_x, err);
        if (st) return prefix_err(err, st, "K_X");
        ldx = gpdm_linalg_chol_logdet(Nd, K, Nd);
        memcpy(w->Bx, Xo, (size_t)Nd * (size_t)q * sizeof(double));
        if ((st = gpdm_linalg_chol_solve(Nd, q, K, Nd, w->Bx, Nd, err))) return st;
        for (size_t i = 0; i < (size_t)Nd * (size_t)q; i++) trx += Xo[i] * w->Bx[i];
    }
    t->x_logdet = lambda * 0.5 * q * ldx;
    t->x_trace = lambda * 0.5 * trx;
    return GPDM_OK;
}

/* Contracts G_X (lower triangle, Nd x Nd) with the kernel's derivatives over the inputs U:
 * dL/dU into dU and the sums the a gradients need,
 * s = {sum G.*K_rbf, sum G.*K_rbf.*r^2, sum G.*(U U^T), trace G}.
 * dL/du_i = sum_j c_ij (u_i - u_j) + 2 a3 G_ij u_j with c_ij = -2 a2 G_ij K_rbf,ij (i != j),
 * i.e. dU = P U with P = 2 a3 G - C + diag(row sums of C): P (lower triangle) overwrites G
 * and one dsymm forms the product. scratch: Nd doubles (the row sums). */
HOT_LOOPS static void x_contract(int Nd, int q2, const double *U, double *G, const double *R,
                                 double a2, double a3, double *dU, double *scratch,
                                 double s[4])
{
    double *rs = scratch, *r2 = dU; /* dU is free until the product: a column of r^2 */
    memset(rs, 0, (size_t)Nd * sizeof *rs);
    double sumM = 0.0, sumMr = 0.0, sumGL = 0.0, trG = 0.0;
    for (int j = 0; j < Nd; j++) {
        double gjj = G[IDX(j, j, Nd)], dj = 0.0;
        for (int d = 0; d < q2; d++) {
            double uj = U[IDX(j, d, Nd)];
            dj += uj * uj;
        }
        trG += gjj;
        sumM += gjj * R[IDX(j, j, Nd)];
        sumGL += gjj * dj;
        /* r^2 and u_i.u_j of the column, d outermost (contiguous in i) */
        double *dot = r2 + Nd;
        for (int i = j + 1; i < Nd; i++) r2[i] = dot[i] = 0.0;
        for (int d = 0; d < q2; d++) {
            const double *ud = U + IDX(0, d, Nd);
            const double uj = ud[j];
            for (int i = j + 1; i < Nd; i++) {
                double df = ud[i] - uj;
                r2[i] += df * df;
                dot[i] += ud[i] * uj;
            }
        }
        double *gc = G + IDX(0, j, Nd);
        const double *rc = R + IDX(0, j, Nd);
        double rsj = 0.0;
        for (int i = j + 1; i < Nd; i++) {
            double g = gc[i];
            double m = g * rc[i];
            double c = -2.0 * a2 * m;
            sumM += 2.0 * m;
            sumMr += 2.0 * m * r2[i];
            sumGL += 2.0 * g * dot[i];
            gc[i] = 2.0 * a3 * g - c;
            rs[i] += c;
            rsj += c;
        }
        rs[j] += rsj;
    }
    for (int j = 0; j < Nd; j++) G[IDX(j, j, Nd)] = 2.0 * a3 * G[IDX(j, j, Nd)] + rs[j];
    cblas_dsymm(CblasColMajor, CblasLeft, CblasLower, Nd, q2, 1.0, G, Nd, U, Nd, 0.0, dU, Nd);
    s[0] = sumM;
    s[1] = sumMr;
    s[2] = sumGL;
    s[3] = trG;
}

/* Gradient of the dynamics terms from x_terms' state in w (Nd > 0), all but adding it into
 * the X gradient: dL/dU into w->dU (x_scatter adds it), dL/d ln a_j (before the activity
 * factor) into ga. */
static int x_grad(const gpdm_obj_problem *p, const hyp *h, gpdm_obj_work *w, double ga[4],
                  gpdm_err *err)
{
    const int q = p->q, Nd = w->Nd, q2 = 2 * q;
    const double lambda = p->lambda, a2 = h->a[1], a3 = h->a[2], a4 = h->a[3];
    double *G = w->Gx, *dU = w->dU;
    int st = gpdm_linalg_chol_inverse_lower(Nd, w->Kx, Nd, G, Nd, err);
    if (st) return st;
    /* G_X = lambda (q/2 K^-1 - 1/2 B B^T), lower triangle */
    cblas_dsyrk(CblasColMajor, CblasLower, CblasNoTrans, Nd, q, -0.5 * lambda, w->Bx, Nd,
                0.5 * q * lambda, G, Nd);
    double s[4];
    x_contract(Nd, q2, w->U, G, w->Rx, a2, a3, dU, w->scratch_x, s);
    ga[0] = s[0] + 1.0;
    ga[1] = -0.5 * a2 * s[1] + 1.0;
    ga[2] = a3 * s[2] + 1.0;
    ga[3] = -s[3] / a4 + 1.0;
    return GPDM_OK;
}

/* Adds x_grad's dL/dU (w->dU) and dL/dX_out (lambda K_X^-1 X_out) into gX[0 .. N q). */
static void x_scatter(const gpdm_obj_problem *p, const gpdm_obj_work *w, double *gX)
{
    const int N = p->N, q = p->q, Nd = w->Nd;
    const double lambda = p->lambda;
    const double *dU = w->dU;
    for (int pi = 0; pi < Nd; pi++) {
        int tt = w->pair_t[pi];
        for (int d = 0; d < q; d++) {
            gX[IDX(tt - 1, d, N)] += dU[IDX(pi, d, Nd)];
            gX[IDX(tt - 2, d, N)] += dU[IDX(pi, q + d, Nd)];
            gX[IDX(tt, d, N)] += lambda * w->Bx[IDX(pi, d, Nd)];
        }
    }
}

/* The start priors 1/2 |x_1|^2 + 1/2 |x_2 - x_1|^2 summed over the sequences (before the
 * lambda factor); with gX, adds their lambda-weighted gradient into it. */
double gpdm_obj_start_prior(const gpdm_obj_problem *p, const double *X, double *gX)
{
    const int N = p->N, q = p->q;
    const double lambda = p->lambda;
    double sp = 0.0;
    for (int s = 0; s < p->S; s++) {
        int t0 = p->starts[s];
        for (int d = 0; d < q; d++) {
            double x1 = X[IDX(t0, d, N)], x2 = X[IDX(t0 + 1, d, N)], dx = x2 - x1;
            sp += 0.5 * (x1 * x1 + dx * dx);
            if (gX) {
                gX[IDX(t0, d, N)] += lambda * (x1 - dx);
                gX[IDX(t0 + 1, d, N)] += lambda * dx;
            }
        }
    }
    return sp;
}

/* The dynamics side of an evaluation (lambda > 0): what it reads is read-only for the
 * reconstruction side, what it writes is its own (see TWO SIDES). */
typedef struct dyn_job {
    const gpdm_obj_problem *p;
    const double *X;
    const hyp *h;
    gpdm_obj_work *w;
    int want_grad;
    double ga[4];       /* OUT: dL/d ln a_j before the activity factor */
    gpdm_obj_terms t;   /* OUT: x_logdet, x_trace */
    gpdm_err *err;      /* the caller's (one thread) or own_err (two threads) */
    gpdm_err own_err;
    int st;             /* OUT */
} dyn_job;

/* x_logdet, x_trace into j->t; with j->want_grad, dU and ga in the work struct / j (Nd > 0).
 * Leaves the gradient alone. */
static void dyn_side(dyn_job *j)
{
    const gpdm_obj_problem *p = j->p;
    gpdm_obj_work *w = j->w;
    for (int k = 0; k < 4; k++) j->ga[k] = 1.0;
    x_pairs(p, j->X, w);
    gpdm_obj_kx_build(w->Nd, 2 * p->q, w->U, j->h->a, w->Kx, w->Rx, NULL);
    j->st = x_terms(p, w, &j->t, j->err);
    if (!j->st && j->want_grad && w->Nd > 0) j->st = x_grad(p, j->h, w, j->ga, j->err);
}

/* ---- the second thread: a persistent worker per work struct -------------------------- *
 * The caller posts the dynamics side (state POSTED), runs the reconstruction side, then
 * takes the job back if the worker has not started it (POSTED -> TAKEN by compare-and-swap:
 * on a busy machine the caller never waits for a worker that got no CPU), else waits for
 * DONE. Whoever runs it runs the same dyn_side, so the result does not depend on which. */
enum { JOB_IDLE = 0, JOB_POSTED, JOB_TAKEN, JOB_DONE };

/* Fewer dynamics pairs than this: one thread even at threads 2. Measured (D 46, q 3, 2 idle
 * Zen cores): at N 32 and below the worker never starts before the reconstruction side ends
 * (1.00x, and 0.9x on a busy machine: the hand-off's cost), at N 40 1.07x, 48 1.66x. */
#define OBJ_THREADS_MIN_ND 40

typedef struct obj_worker {
    pthread_t th;
    pthread_mutex_t mu;
    pthread_cond_t cv_post; /* the worker waits here for a job or quit */
    pthread_cond_t cv_done; /* the caller waits here for DONE */
    dyn_job *job;           /* under mu: the posted job, NULL once taken */
    int quit;               /* under mu */
    atomic_int state;       /* JOB_* */
} obj_worker;

static void *worker_main(void *arg)
{
    obj_worker *k = arg;
    pthread_mutex_lock(&k->mu);
    for (;;) {
        while (!k->quit && !k->job) pthread_cond_wait(&k->cv_post, &k->mu);
        if (k->quit) break;
        dyn_job *j = k->job;
        k->job = NULL;
        int expect = JOB_POSTED;
        if (!atomic_compare_exchange_strong(&k->state, &expect, JOB_TAKEN))
            continue; /* the caller took it back */
        pthread_mutex_unlock(&k->mu);
        dyn_side(j);
        pthread_mutex_lock(&k->mu);
        atomic_store(&k->state, JOB_DONE);
        pthread_cond_signal(&k->cv_done);
    }
    pthread_mutex_unlock(&k->mu);
    return NULL;
}

/* OpenBLAS starts its own server threads when it loads (one per CPU but one) and they spin
 * (sched_yield) for ~0.1 s before they sleep; with the BLAS set to one thread (main.c) they
 * never get work, but while they spin they hold the CPU the worker needs: at N 130 the first
 * ~160 evaluations of a learning run found the worker not started and ran both sides here
 * (~70 ms of a 0.85 s run, under chrt -f). So the worker's start shuts them down when the
 * BLAS is single-threaded (OpenBLAS re-creates them if it is given more threads later).
 * Weak: another BLAS without the symbol links too, and this does nothing. */
extern int blas_thread_shutdown_(void) __attribute__((weak));

static void blas_idle_threads_off(void)
{
    if (blas_thread_shutdown_ && openblas_get_num_threads() == 1) blas_thread_shutdown_();
}

/* Starts w's worker (none yet). 0 on success; on failure nothing is left behind. */
static int worker_start(gpdm_obj_work *w)
{
    blas_idle_threads_off();
    obj_worker *k = calloc(1, sizeof *k);
    if (!k) return -1;
    atomic_init(&k->state, JOB_IDLE);
    if (pthread_mutex_init(&k->mu, NULL)) goto fail_mu;
    if (pthread_cond_init(&k->cv_post, NULL)) goto fail_post;
    if (pthread_cond_init(&k->cv_done, NULL)) goto fail_done;
    if (pthread_create(&k->th, NULL, worker_main, k)) goto fail_thread;
    w->worker = k;
    return 0;
fail_thread:
    pthread_cond_destroy(&k->cv_done);
fail_done:
    pthread_cond_destroy(&k->cv_post);
fail_post:
    pthread_mutex_destroy(&k->mu);
fail_mu:
    free(k);
    return -1;
}

static void worker_stop(gpdm_obj_work *w)
{
    obj_worker *k = w->worker;
    if (!k) return;
    pthread_mutex_lock(&k->mu);
    k->quit = 1;
    pthread_cond_signal(&k->cv_post);
    pthread_mutex_unlock(&k->mu);
    pthread_join(k->th, NULL);
    pthread_cond_destroy(&k->cv_done);
    pthread_cond_destroy(&k->cv_post);
    pthread_mutex_destroy(&k->mu);
    free(k);
    w->worker = NULL;
}

int gpdm_obj_work_set_threads(gpdm_obj_work *w, int n)
{
    if (!w) return 1;
    if (n >= 2 && !w->worker && w->mem) worker_start(w);
    if (n < 2) worker_stop(w);
    w->threads = w->worker ? 2 : 1;
    return w->threads;
}

/* Posts j to the worker. */
static void worker_post(obj_worker *k, dyn_job *j)
{
    pthread_mutex_lock(&k->mu);
    k->job = j;
    atomic_store(&k->state, JOB_POSTED);
    pthread_cond_signal(&k->cv_post);
    pthread_mutex_unlock(&k->mu);
}

/* After the caller's own side: runs j here if the worker has not taken it, else waits until
 * the worker is done with it. */
static void worker_finish(obj_worker *k, dyn_job *j)
{
    int expect = JOB_POSTED;
    if (atomic_compare_exchange_strong(&k->state, &expect, JOB_TAKEN)) {
        pthread_mutex_lock(&k->mu);
        k->job = NULL;
        pthread_mutex_unlock(&k->mu);
        dyn_side(j);
    } else {
        pthread_mutex_lock(&k->mu);
        while (atomic_load(&k->state) != JOB_DONE) pthread_cond_wait(&k->cv_done, &k->mu);
        pthread_mutex_unlock(&k->mu);
    }
    atomic_store(&k->state, JOB_IDLE);
}

/* After dyn_side succeeded: its terms into t; with grad, its X gradient added into grad (after
 * the reconstruction side's), the ln a entries written, and the start priors (value into t,
 * gradient added) - one fixed order whatever thread dyn_side ran on. */
static void dyn_finish(const dyn_job *j, const gpdm_obj_layout *lay, double *grad,
                       gpdm_obj_terms *t)
{
    const gpdm_obj_problem *p = j->p;
    t->x_logdet = j->t.x_logdet;
    t->x_trace = j->t.x_trace;
    if (grad && j->w->Nd > 0) x_scatter(p, j->w, grad);
    if (grad)
        for (int k = 0; k < 4; k++)
            if (lay->ia[k] >= 0) grad[lay->ia[k]] = j->h->act_a[k] * j->ga[k];
    t->x_start = p->lambda * gpdm_obj_start_prior(p, j->X, grad);
}

/* The reconstruction side, then the dynamics side (lambda > 0), both into t and grad: on one
 * thread, or with w->threads 2 the dynamics side on the worker (or here, after the
 * reconstruction side, when the worker has not started it by then). A failure is reported
 * as on one thread: the reconstruction side's first. */
static int both_sides(const gpdm_obj_problem *p, const gpdm_obj_layout *lay, const double *X,
                      const hyp *h, gpdm_obj_work *w, double *grad, gpdm_obj_terms *t,
                      gpdm_err *err)
{
    int st;
    if (!(p->lambda > 0.0)) { /* GP-LVM: no dynamics side */
        if ((st = y_terms(p, X, h, w, t, err))) return st;
        if (grad) y_grad(p, lay, X, h, w, grad);
        if (grad)
            for (int k = 0; k < 4; k++)
                if (lay->ia[k] >= 0) grad[lay->ia[k]] = h->act_a[k];
        return GPDM_OK;
    }
    dyn_job j;
    j.p = p;
    j.X = X;
    j.h = h;
    j.w = w;
    j.want_grad = grad != NULL;
    j.st = GPDM_OK;
    memset(&j.t, 0, sizeof j.t);
    obj_worker *wk = w->threads >= 2 && w->Nd >= OBJ_THREADS_MIN_ND ? w->worker : NULL;
    if (wk) {
        gpdm_err_clear(&j.own_err);
        j.err = err ? &j.own_err : NULL;
        worker_post(wk, &j);
    } else {
        j.err = err;
    }
    st = y_terms(p, X, h, w, t, err);
    if (!st && grad) y_grad(p, lay, X, h, w, grad);
    if (wk) {
        worker_finish(wk, &j);
        if (st) w->jitter_x = 0.0; /* as on one thread, where the dynamics side never ran */
        if (!st && j.st && err && !err->code) *err = j.own_err;
    } else if (!st) {
        dyn_side(&j);
    }
    if (st) return st;
    if (j.st) return j.st;
    dyn_finish(&j, lay, grad, t);
    return GPDM_OK;
}

/* The W terms w_logdet, w_prior and their constants (added to t->constant) into t; with
 * grad, dL/d ln w_k at grad[lay->iw + k]. */
void gpdm_obj_w_terms(const gpdm_obj_problem *p, const gpdm_obj_layout *lay, const double *wv,
                      const double *wact, const double *cy, int cy_weighted, double *grad,
                      gpdm_obj_terms *t)
{
    const int N = p->N, D = p->D;
    const double kappa2 = eff_kappa2(p);
    double sl = 0.0, s2 = 0.0;
    for (int k = 0; k < D; k++) {
        double wk = wv[k];
        sl += log(wk);
        s2 += wk * wk;
        const double wc = cy_weighted ? cy[k] : wk * wk * cy[k];
        if (grad && lay->iw >= 0)
            grad[lay->iw + k] = wact[k] * (wc - (double)N + wk * wk / kappa2);
    }
    t->w_logdet = -(double)N * sl;
    t->w_prior = s2 / (2.0 * kappa2);
    t->constant += -D * log(2.0) + 0.5 * D * (LN_2PI + log(kappa2));
}

static int compute(const gpdm_obj_problem *p, const double *theta, double *grad,
                   gpdm_obj_terms *t, gpdm_obj_work *w, gpdm_err *err)
{
    int st = gpdm_obj_problem_check(p, err);
    if (st) return st;
    if ((st = work_matches(p, w, err))) return st;
    if (!theta) return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: no parameter vector");
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    if (!all_finite(theta, lay.n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "objective: non-finite parameter");

    const int N = p->N, D = p->D, q = p->q, S = p->S, Nd = w->Nd;
    const double lambda = p->lambda;
    const double *X = theta;
    hyp h;
    resolve_ab(p, &lay, theta, &h);
    resolve_w(p, &lay, theta, w->wv, w->wact);
    memset(t, 0, sizeof *t);
    t->Nd = Nd;
    w->jitter_x = 0.0;
    if (grad) memset(grad, 0, lay.n * sizeof *grad);

    /* reconstruction: K_Y; dynamics: K_X over u_t = [x_{t-1}; x_{t-2}], the start priors */
    if ((st = both_sides(p, &lay, X, &h, w, grad, t, err))) return st;

    /* W terms, hyperpriors, constants */
    t->constant = (0.5 * N * D + lambda * (0.5 * Nd * q + (double)S * q)) * LN_2PI;
    if (p->w_mode != GPDM_OBJ_W_OFF)
        gpdm_obj_w_terms(p, &lay, w->wv, w->wact, w->cy, 0, grad, t);
    for (int j = 0; j < 4; j++) t->hyp_a += log(h.a[j]);
    for (int j = 0; j < 3; j++) t->hyp_b += log(h.b[j]);
    t->jitter_y = w->jitter_y;
    t->jitter_x = w->jitter_x;
    t->total = t->y_logdet + t->y_trace + t->w_logdet + t->w_prior + t->x_logdet + t->x_trace +
               t->x_start + t->hyp_a + t->hyp_b + t->constant;
    if (!isfinite(t->total))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "objective: L is not finite");
    if (grad && !all_finite(grad, lay.n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "objective: gradient is not finite");
    return GPDM_OK;
}

int gpdm_obj_eval(const gpdm_obj_problem *p, const double *theta, double *f, double *grad,
                  gpdm_obj_work *work, gpdm_err *err)
{
    gpdm_obj_terms t;
    int st = compute(p, theta, grad, &t, work, err);
    if (st) return st;
    if (f) *f = t.total;
    return GPDM_OK;
}

int gpdm_obj_terms_eval(const gpdm_obj_problem *p, const double *theta, gpdm_obj_terms *t,
                        gpdm_obj_work *work, gpdm_err *err)
{
    if (!t) return gpdm_err_set(err, GPDM_ERR_INVALID, "objective: no terms record");
    return compute(p, theta, NULL, t, work, err);
}

int gpdm_obj_w_update(const gpdm_obj_problem *p, const double *theta, double *w_out,
                      gpdm_obj_work *work, gpdm_err *err)
{
    int st = gpdm_obj_problem_check(p, err);
    if (st) return st;
    if ((st = work_matches(p, work, err))) return st;
    if (!theta || !w_out)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "gpdm_obj_w_update: NULL argument");
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    if (!all_finite(theta, lay.n))
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "objective: non-finite parameter");
    hyp h;
    resolve_ab(p, &lay, theta, &h);
    double ldet;
    if ((st = build_ky(p, theta, h.b, work, &ldet, err))) return st;
    double ik = 1.0 / eff_kappa2(p);
    for (int k = 0; k < p->D; k++) {
        double den = work->cy[k] + ik;
        if (!(den > 0.0) || !isfinite(den))
            return gpdm_err_set(err, GPDM_ERR_NUMERIC, "gpdm_obj_w_update: bad (Y^T K^-1 Y)_kk");
        w_out[k] = sqrt((double)p->N / den);
    }
    return GPDM_OK;
}
