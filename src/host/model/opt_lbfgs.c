/* opt_lbfgs: limited-memory BFGS behind the opt.h contract (see gpdm_opt_lbfgs there).
 * Direction d = -H g by the two-loop recursion over the newest m pairs (s, y), H0 = gamma I
 * with gamma = s^T y / y^T y of the newest pair; step by a strong-Wolfe line search
 * (Nocedal & Wright 2006, algorithms 3.5 and 3.6: bracket by expansion, then zoom with
 * safeguarded cubic interpolation). For the opt.h interface:
 * - failed or non-finite evaluations are treated as "too far": the failed step length
 *   becomes the upper end of the bracket (with no usable value), and the next trial is a
 *   quarter of the way from the last good step length to it;
 * - x is the best point ever evaluated successfully (line-search trials included);
 * - a line search that runs out of evaluations keeps its best Armijo point; without one the
 *   iteration is rejected and the history is dropped (restart along -g).
 * Workspace: xc, gc, xt, gt, xl, gl, d (7 n), S and Y (2 m n), rho and a (2 m). */
#include "model/opt.h"
#include "core/gpdm_status.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define LB_M_DEFAULT    10
#define LB_LS_DEFAULT   20
#define LB_C1_DEFAULT   1e-4
#define LB_C2_DEFAULT   0.9
#define LB_H0_DEFAULT   1 /* diagonal */
#define LB_M_MAX        1000
#define LB_EXPAND       4.0  /* bracketing: next trial = LB_EXPAND * current */
#define LB_FAIL_SHRINK  0.25 /* after a failure: lo + 0.25 (failed - lo) */

typedef struct lb_cfg {
    int m, ls_max, diag;
    double c1, c2;
} lb_cfg;

static int cfg_of(const gpdm_opt_params *p, lb_cfg *c)
{
    c->m = p->lbfgs_m ? p->lbfgs_m : LB_M_DEFAULT;
    c->ls_max = p->ls_max_eval ? p->ls_max_eval : LB_LS_DEFAULT;
    c->c1 = p->ls_c1 != 0 ? p->ls_c1 : LB_C1_DEFAULT;
    c->c2 = p->ls_c2 != 0 ? p->ls_c2 : LB_C2_DEFAULT;
    c->diag = p->lbfgs_h0 == 0 ? LB_H0_DEFAULT : p->lbfgs_h0 == GPDM_OPT_LBFGS_H0_DIAG;
    return (p->lbfgs_h0 == 0 || p->lbfgs_h0 == GPDM_OPT_LBFGS_H0_SCALAR ||
            p->lbfgs_h0 == GPDM_OPT_LBFGS_H0_DIAG) &&
           c->m >= 1 && c->m <= LB_M_MAX && c->ls_max >= 1 && isfinite(c->c1) &&
           isfinite(c->c2) && c->c1 > 0 && c->c1 < c->c2 && c->c2 < 1;
}

static int params_valid(const gpdm_opt_params *p)
{
    return p->max_iter >= 0 && p->max_eval >= 0 && p->max_fail >= 1 && p->gtol >= 0 &&
           p->ftol >= 0 && p->xtol >= 0 && isfinite(p->gtol) && isfinite(p->ftol) &&
           isfinite(p->xtol) && p->lbfgs_m >= 0 && p->ls_max_eval >= 0;
}

size_t gpdm_opt_lbfgs_work_size(int n, const gpdm_opt_params *params)
{
    gpdm_opt_params def;
    if (!params) {
        gpdm_opt_params_init(&def);
        params = &def;
    }
    lb_cfg c;
    if (n < 1 || !cfg_of(params, &c)) return 0;
    return (size_t)(8 + 2 * c.m) * (size_t)n + 2 * (size_t)c.m;
}

static double dot(int n, const double *a, const double *b)
{
    double s = 0;
    for (int i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}

static double norm_inf(int n, const double *a)
{
    double m = 0;
    for (int i = 0; i < n; i++) {
        double v = fabs(a[i]);
        if (v > m) m = v;
    }
    return m;
}

static int map_status(int st)
{
    switch (st) {
    case GPDM_OPT_CANCELLED: return GPDM_ERR_CANCELLED;
    case GPDM_OPT_EVAL_FAILED:
    case GPDM_OPT_START_FAILED: return GPDM_ERR_NUMERIC;
    case GPDM_OPT_INVALID: return GPDM_ERR_INVALID;
    case GPDM_OPT_NOMEM: return GPDM_ERR_NOMEM;
    default: return GPDM_OK;
    }
}

/* Everything the line search needs to evaluate and to keep the best point. */
typedef struct lb_run {
    int n;
    gpdm_opt_evaluate evaluate;
    void *instance;
    const gpdm_opt_params *p;
    gpdm_opt_result *res;
    double *xbest; /* the caller's x */
    int fail_run;
} lb_run;

/* One evaluation at xt: 1 ok (finite f, g), 0 failed. Updates counters and the best point. */
static int lb_eval(lb_run *r, const double *xt, double *ft, double *gt)
{
    int n = r->n;
    r->res->n_eval++;
    *ft = NAN;
    int rc = r->evaluate(r->instance, xt, ft, gt, n);
    int ok = rc == 0 && isfinite(*ft);
    for (int i = 0; ok && i < n; i++)
        if (!isfinite(gt[i])) ok = 0;
    if (!ok) {
        r->res->n_failed++;
        r->fail_run++;
        return 0;
    }
    r->fail_run = 0;
    if (*ft <= r->res->f) {
        double gn = norm_inf(n, gt);
        if (*ft < r->res->f || gn < r->res->gnorm_inf) {
            memcpy(r->xbest, xt, (size_t)n * sizeof *xt);
            r->res->f = *ft;
            r->res->gnorm_inf = gn;
        }
    }
    return 1;
}

/* Minimiser of the cubic through (a, fa, da), (b, fb, db), or NAN when it has none. */
static double cubic_min(double a, double fa, double da, double b, double fb, double db)
{
    double d1 = da + db - 3 * (fa - fb) / (a - b);
    double disc = d1 * d1 - da * db;
    if (!(disc >= 0)) return NAN;
    double d2 = (b > a ? 1.0 : -1.0) * sqrt(disc);
    double den = db - da + 2 * d2;
    if (den == 0) return NAN;
    return b - (b - a) * (db + d2 - d1) / den;
}

/* line-search outcomes: a Wolfe point; only an Armijo point; no decrease within ls_max
 * evaluations; no decrease in a bracket narrower than xtol; no decrease and max_eval or
 * max_fail reached */
enum { LS_WOLFE, LS_ARMIJO, LS_NONE, LS_TINY, LS_MAXEVAL_NONE, LS_FAILED_NONE };

/* Strong-Wolfe line search from xc (f0, g0) along d (dg0 = g0.d < 0), first trial a0.
 * On LS_WOLFE / LS_ARMIJO the accepted point is in xl, gl, *fl, step *al. *a_last: the last
 * step length tried. Never more than cfg.ls_max evaluations (nor past max_eval / max_fail). */
static int line_search(lb_run *r, const lb_cfg *cfg, const double *xc, double f0, double dg0,
                       const double *d, double a0, double *xt, double *gt, double *xl, double *gl,
                       double *fl, double *al, double *a_last, double dinf, double xtol_abs)
{
    int n = r->n;
    const gpdm_opt_params *p = r->p;
    /* lo: best step so far with sufficient decrease (0 = the start); hi: other bracket end */
    double lo = 0, f_lo = f0, d_lo = dg0;
    double hi = 0, f_hi = 0, d_hi = 0;
    int have_hi = 0, hi_valid = 0, zoom = 0, have_lo = 0, tiny = 0;
    double a = a0;
    *a_last = 0;
    for (int k = 0; k < cfg->ls_max; k++) {
        if (p->max_eval > 0 && r->res->n_eval >= p->max_eval) break;
        if (r->fail_run >= p->max_fail) break;
        if (!(a > 0) || !isfinite(a)) break;
        /* a bracket narrower than the resolution: nothing more to find */
        if (have_hi && fabs(hi - lo) * dinf < xtol_abs) {
            tiny = 1;
            break;
        }
        for (int i = 0; i < n; i++) xt[i] = xc[i] + a * d[i];
        *a_last = a;
        double ft;
        if (!lb_eval(r, xt, &ft, gt)) {
            hi = a;
            have_hi = 1;
            hi_valid = 0;
            zoom = 1;
            a = lo + LB_FAIL_SHRINK * (hi - lo);
            continue;
        }
        double dt = dot(n, gt, d);
        int armijo = ft <= f0 + cfg->c1 * a * dg0;
        if (!armijo || (have_lo && ft >= f_lo)) {
            /* too far: [lo, a] brackets */
            hi = a, f_hi = ft, d_hi = dt;
            have_hi = hi_valid = zoom = 1;
        } else {
            if (fabs(dt) <= -cfg->c2 * dg0) {
                memcpy(xl, xt, (size_t)n * sizeof *xl);
                memcpy(gl, gt, (size_t)n * sizeof *gl);
                *fl = ft;
                *al = a;
                return LS_WOLFE;
            }
            /* the minimum lies back towards lo: the old lo becomes the other end */
            if (zoom ? dt * (hi - lo) >= 0 : dt >= 0) {
                hi = lo, f_hi = f_lo, d_hi = d_lo;
                have_hi = hi_valid = zoom = 1;
            }
            lo = a, f_lo = ft, d_lo = dt;
            have_lo = 1;
            memcpy(xl, xt, (size_t)n * sizeof *xl);
            memcpy(gl, gt, (size_t)n * sizeof *gl);
            *fl = ft;
            *al = a;
        }
        /* next trial */
        if (!zoom) {
            double an = LB_EXPAND * a;
            a = an;
            continue;
        }
        if (!hi_valid) {
            a = lo + LB_FAIL_SHRINK * (hi - lo);
            continue;
        }
        double lo_b = fmin(lo, hi), hi_b = fmax(lo, hi), w = hi_b - lo_b;
        double c = cubic_min(lo, f_lo, d_lo, hi, f_hi, d_hi);
        if (!isfinite(c) || c < lo_b + 0.1 * w || c > hi_b - 0.1 * w) c = 0.5 * (lo + hi);
        a = c;
    }
    if (have_lo) return LS_ARMIJO;
    if (r->fail_run >= p->max_fail) return LS_FAILED_NONE;
    if (p->max_eval > 0 && r->res->n_eval >= p->max_eval) return LS_MAXEVAL_NONE;
    return tiny ? LS_TINY : LS_NONE;
}

/* Diagonal B0 (Gilbert & Lemarechal 1989, Math. Prog. 45:407-435): the diagonal of the BFGS
 * update of diag(bd) by the pair (s, y), b_i + y_i^2 / s^T y - (b_i s_i)^2 / s^T B s, started
 * at (y^T y / s^T y) I; kept within [1e-10, 1e10] times y^T y / s^T y of the newest pair, so
 * the scaling between variables can follow curvatures 1e20 apart but stays positive. */
static void diag_update(int n, double *bd, int *have, const double *s, const double *y, double sy,
                        double yy)
{
    double c = yy / sy;
    if (!*have) {
        for (int i = 0; i < n; i++) bd[i] = c;
        *have = 1;
    }
    double sbs = 0;
    for (int i = 0; i < n; i++) sbs += bd[i] * s[i] * s[i];
    if (!(sbs > 0) || !isfinite(sbs)) return;
    double lo = 1e-10 * c, hi = 1e10 * c;
    for (int i = 0; i < n; i++) {
        double bs = bd[i] * s[i];
        double b = bd[i] + y[i] * y[i] / sy - bs * bs / sbs;
        bd[i] = b < lo ? lo : b > hi ? hi : b;
    }
}

/* The correction pairs (s, y) in the rings S, Y (m columns of n, rho = 1 / s^T y, al: the
 * two-loop's scratch) and the initial inverse Hessian: gamma I, or diag(bd)^-1 once have_bd. */
typedef struct lb_hist {
    int n, m;
    double *S, *Y, *rho, *al, *bd;
    int npair, head; /* pairs stored; next slot to write */
    double gamma;
    int have_bd; /* bd holds a diagonal B0 (diagonal mode, after the first pair) */
} lb_hist;

/* Drops the pairs (and the initial Hessian they gave). */
static void hist_reset(lb_hist *h)
{
    h->npair = h->head = 0;
    h->gamma = 1.0;
    h->have_bd = 0;
}

/* d = -H g by the two-loop recursion, newest pair first. */
static void two_loop(lb_hist *h, const double *g, double *d)
{
    const int n = h->n, m = h->m;
    const size_t N = (size_t)n;
    for (int i = 0; i < n; i++) d[i] = -g[i];
    for (int k = 0; k < h->npair; k++) {
        int j = (h->head - 1 - k + m) % m;
        h->al[j] = h->rho[j] * dot(n, h->S + (size_t)j * N, d);
        double *yj = h->Y + (size_t)j * N;
        for (int i = 0; i < n; i++) d[i] -= h->al[j] * yj[i];
    }
    if (h->have_bd)
        for (int i = 0; i < n; i++) d[i] /= h->bd[i];
    else
        for (int i = 0; i < n; i++) d[i] *= h->gamma;
    for (int k = h->npair - 1; k >= 0; k--) {
        int j = (h->head - 1 - k + m) % m;
        double b = h->rho[j] * dot(n, h->Y + (size_t)j * N, d);
        double *sj = h->S + (size_t)j * N;
        for (int i = 0; i < n; i++) d[i] += (h->al[j] - b) * sj[i];
    }
}

/* Writes the pair s = xl - xc, y = gl - gc into slot head and keeps it when its curvature
 * s^T y is safely positive (then gamma, bd and the ring move on). */
static void hist_push(lb_hist *h, const lb_cfg *cfg, const double *xl, const double *xc,
                      const double *gl, const double *gc)
{
    const int n = h->n;
    double *sj = h->S + (size_t)h->head * (size_t)n, *yj = h->Y + (size_t)h->head * (size_t)n;
    for (int i = 0; i < n; i++) {
        sj[i] = xl[i] - xc[i];
        yj[i] = gl[i] - gc[i];
    }
    double sy = dot(n, sj, yj), yy = dot(n, yj, yj), ss = dot(n, sj, sj);
    if (sy > 1e-12 * sqrt(ss * yy) && isfinite(sy) && yy > 0 && isfinite(yy)) {
        h->rho[h->head] = 1.0 / sy;
        h->gamma = sy / yy;
        if (cfg->diag) diag_update(n, h->bd, &h->have_bd, sj, yj, sy, yy);
        h->head = (h->head + 1) % h->m;
        if (h->npair < h->m) h->npair++;
    }
}

/* 1 when the arguments can start a run (x finite); fills cfg. */
static int args_valid(int n, const double *x, gpdm_opt_evaluate evaluate, const double *work,
                      const gpdm_opt_params *p, lb_cfg *cfg)
{
    if (n < 1 || !x || !evaluate || !work || !params_valid(p) || !cfg_of(p, cfg)) return 0;
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* The evaluation at the start xc: 1 ok (finite f, g into *fc, gc). */
static int start_ok(int n, gpdm_opt_evaluate evaluate, void *instance, const double *xc,
                    double *fc, double *gc)
{
    int rc = evaluate(instance, xc, fc, gc, n);
    int ok = rc == 0 && isfinite(*fc);
    for (int i = 0; ok && i < n; i++)
        if (!isfinite(gc[i])) ok = 0;
    return ok;
}

/* The status after a rejected iteration (line-search outcome ls; npair pairs were stored):
 * GPDM_OPT_RUNNING when the run goes on (along -g). */
static int rejected_status(int ls, int npair)
{
    if (ls == LS_FAILED_NONE) return GPDM_OPT_EVAL_FAILED;
    if (ls == LS_MAXEVAL_NONE) return GPDM_OPT_MAX_EVAL;
    if (ls == LS_TINY && npair == 0)
        return GPDM_OPT_CONVERGED_X; /* no decrease along -g at this resolution */
    return GPDM_OPT_RUNNING;
}

/* The status after an accepted step from fold to fc (|g|_inf gnorm, length step). */
static int accepted_status(const gpdm_opt_params *p, double fold, double fc, double gnorm,
                           double step, double xtol_abs)
{
    if (gnorm <= p->gtol) return GPDM_OPT_CONVERGED_GRAD;
    if (fabs(fold - fc) < p->ftol * fmax(1.0, fabs(fold))) return GPDM_OPT_CONVERGED_F;
    if (step < xtol_abs) return GPDM_OPT_CONVERGED_X;
    return GPDM_OPT_RUNNING;
}

/* Calls progress with iteration iter's report; 1 when it asks to cancel. */
static int lb_report(gpdm_opt_progress progress, void *instance, const gpdm_opt_result *res,
                     int iter, double fc, double gnorm, double alpha, double step, double gamma,
                     int accepted)
{
    gpdm_opt_report rp;
    rp.iteration = iter;
    rp.f = fc;
    rp.gnorm_inf = gnorm;
    rp.alpha = alpha;
    rp.step_inf = step;
    rp.beta = gamma;
    rp.accepted = accepted;
    rp.n_eval = res->n_eval;
    rp.n_rejected = res->n_rejected;
    rp.n_failed = res->n_failed;
    return progress(instance, &rp) != 0;
}

/* The search direction d from gc (two-loop; -g after dropping the pairs when that is not a
 * descent direction): *dg0 = d.g, *dinf = |d|_inf. 0 when no descent is left (g numerically
 * zero or overflowing). */
static int lb_direction(lb_hist *h, const double *gc, double *d, double *dg0, double *dinf)
{
    const int n = h->n;
    two_loop(h, gc, d);
    *dg0 = dot(n, d, gc);
    if (!(*dg0 < 0) || !isfinite(*dg0)) { /* not a descent direction: drop the pairs */
        hist_reset(h);
        for (int i = 0; i < n; i++) d[i] = -gc[i];
        *dg0 = dot(n, d, gc);
    }
    *dinf = norm_inf(n, d);
    return (*dg0 < 0) && isfinite(*dg0) && (*dinf > 0);
}

/* The current point xc (fc, gc, gnorm) and the line search's buffers: trial point xt, gt,
 * accepted point xl, gl, and the direction d. */
typedef struct lb_pts {
    double *xc, *gc, *xt, *gt, *xl, *gl, *d;
    double fc, gnorm;
} lb_pts;

/* One iteration from pt->xc: direction, line search, then an accepted step (pair stored,
 * pt->xc moved on, the stopping rules checked) or a rejected one (history dropped, the next
 * first trial capped by *a0_cap). *alpha, *step: the step length tried and |alpha d|_inf.
 * Returns 1 accepted, 0 rejected, -1 when no descent direction is left (status set). */
static int lb_step(lb_run *run, const lb_cfg *cfg, lb_hist *h, lb_pts *pt, double *a0_cap,
                   double *alpha, double *step)
{
    const int n = run->n;
    const gpdm_opt_params *p = run->p;
    gpdm_opt_result *res = run->res;
    double dg0, dinf;
    if (!lb_direction(h, pt->gc, pt->d, &dg0, &dinf)) {
        res->status = GPDM_OPT_CONVERGED_GRAD; /* g numerically zero or overflowing */
        return -1;
    }
    double a0 = h->npair > 0 ? 1.0 : fmin(1.0, 1.0 / sqrt(-dg0));
    if (*a0_cap > 0 && a0 > *a0_cap) a0 = *a0_cap;
    double xtol_abs = p->xtol * fmax(1.0, norm_inf(n, pt->xc));
    double fl = pt->fc, a_acc = 0, a_last = 0;
    int ls = line_search(run, cfg, pt->xc, pt->fc, dg0, pt->d, a0, pt->xt, pt->gt, pt->xl,
                         pt->gl, &fl, &a_acc, &a_last, dinf, xtol_abs);
    int accepted = ls == LS_WOLFE || ls == LS_ARMIJO;
    *alpha = accepted ? a_acc : a_last;
    *step = *alpha * dinf;
    double fold = pt->fc;
    if (accepted) {
        res->n_accepted++;
        *a0_cap = 0;
        hist_push(h, cfg, pt->xl, pt->xc, pt->gl, pt->gc);
        double *t = pt->xc; pt->xc = pt->xl; pt->xl = t;
        t = pt->gc; pt->gc = pt->gl; pt->gl = t;
        pt->fc = fl;
        pt->gnorm = norm_inf(n, pt->gc);
        res->status = accepted_status(p, fold, pt->fc, pt->gnorm, *step, xtol_abs);
    } else {
        res->n_rejected++;
        res->status = rejected_status(ls, h->npair);
        hist_reset(h);
        *a0_cap = LB_FAIL_SHRINK * a_last;
    }
    return accepted;
}

int gpdm_opt_lbfgs_work(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
                        gpdm_opt_progress progress, void *instance,
                        const gpdm_opt_params *params, gpdm_opt_result *result, double *work)
{
    gpdm_opt_params defaults;
    gpdm_opt_result res;
    memset(&res, 0, sizeof res);
    res.f = HUGE_VAL;
    res.gnorm_inf = HUGE_VAL;
    if (!params) {
        gpdm_opt_params_init(&defaults);
        params = &defaults;
    }
    lb_cfg cfg;
    if (!args_valid(n, x, evaluate, work, params, &cfg)) {
        res.status = GPDM_OPT_INVALID;
        goto done;
    }

    const gpdm_opt_params *p = params;
    const size_t N = (size_t)n;
    const int m = cfg.m;
    lb_pts pt = {work, work + N, work + 2 * N, work + 3 * N, work + 4 * N, work + 5 * N,
                 work + 6 * N, 0, 0};
    lb_hist h = {n, m, NULL, NULL, NULL, NULL, NULL, 0, 0, 1.0, 0};
    h.bd = work + 7 * N; /* diagonal of the initial Hessian approximation B0 */
    h.S = work + 8 * N;
    h.Y = h.S + (size_t)m * N;
    h.rho = h.Y + (size_t)m * N;
    h.al = h.rho + m;
    lb_run run = {n, evaluate, instance, p, &res, x, 0};

    memcpy(pt.xc, x, N * sizeof *pt.xc);
    res.n_eval = 1;
    if (!start_ok(n, evaluate, instance, pt.xc, &pt.fc, pt.gc)) {
        res.n_failed = 1;
        res.status = GPDM_OPT_START_FAILED;
        goto done;
    }
    pt.gnorm = norm_inf(n, pt.gc);
    res.f = pt.fc;
    res.gnorm_inf = pt.gnorm;
    if (pt.gnorm <= p->gtol) {
        res.status = GPDM_OPT_CONVERGED_GRAD;
        goto done;
    }

    double a0_cap = 0; /* after a rejected iteration: the next first trial is at most this */
    for (int iter = 1; res.status == GPDM_OPT_RUNNING; iter++) {
        if (iter > p->max_iter) {
            res.status = GPDM_OPT_MAX_ITER;
            break;
        }
        if (p->max_eval > 0 && res.n_eval >= p->max_eval) {
            res.status = GPDM_OPT_MAX_EVAL;
            break;
        }
        double alpha, step;
        int accepted = lb_step(&run, &cfg, &h, &pt, &a0_cap, &alpha, &step);
        if (accepted < 0) break;

        res.iterations = iter;
        if (progress &&
            lb_report(progress, instance, &res, iter, pt.fc, pt.gnorm, alpha, step, h.gamma,
                      accepted) &&
            res.status == GPDM_OPT_RUNNING)
            res.status = GPDM_OPT_CANCELLED;
        if (res.status == GPDM_OPT_RUNNING && run.fail_run >= p->max_fail)
            res.status = GPDM_OPT_EVAL_FAILED;
        if (res.status == GPDM_OPT_RUNNING && p->max_eval > 0 && res.n_eval >= p->max_eval)
            res.status = GPDM_OPT_MAX_EVAL;
    }

done:
    if (f_out) *f_out = res.f;
    if (result) *result = res;
    return map_status(res.status);
}

int gpdm_opt_lbfgs(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
                   gpdm_opt_progress progress, void *instance, const gpdm_opt_params *params,
                   gpdm_opt_result *result)
{
    size_t sz = gpdm_opt_lbfgs_work_size(n, params);
    double *work = sz ? malloc(sz * sizeof *work) : NULL;
    if (sz && !work) {
        gpdm_opt_result res;
        memset(&res, 0, sizeof res);
        res.status = GPDM_OPT_NOMEM;
        res.f = HUGE_VAL;
        res.gnorm_inf = HUGE_VAL;
        if (f_out) *f_out = res.f;
        if (result) *result = res;
        return GPDM_ERR_NOMEM;
    }
    /* sz == 0 (bad n or params): the work variant reports GPDM_OPT_INVALID */
    int rc = gpdm_opt_lbfgs_work(n, x, f_out, evaluate, progress, instance, params, result, work);
    free(work);
    return rc;
}
