/* opt_scg: scaled conjugate gradients (Moller 1993, Neural Networks 6:525-533), in the
 * form of Netlab's scg.m (which Wang's GPDM code and GPc use): no line search; the step
 * along a conjugate direction d is alpha = -mu / delta with mu = d.g and
 * delta = d^T H d + beta |d|^2, where d^T H d comes from one gradient difference at
 * x + sigma d (sigma = sigma0 / |d|), and the scale parameter beta (Moller's lambda) plays
 * the Levenberg-Marquardt role: raised when the quadratic model predicts the decrease badly
 * (comparison ratio Delta < 0.25, or the evaluation failed), lowered when it predicts it
 * well (Delta > 0.75). Directions: Polak-Ribiere-type update
 * d <- ((g_old - g_new).g_new / mu) d - g_new, restart with -g every n accepted steps or
 * when d is not a descent direction.
 *
 * Differences from scg.m, all for robustness at the interface (see opt.h):
 * - failed or non-finite evaluations are rejected steps (beta raised so that the next
 *   trial step is at most a quarter as long), not errors; a failed curvature probe is
 *   retried at -sigma, then at sigma/10, -sigma/10, ...;
 * - the returned x is the best point ever evaluated successfully;
 * - the three tolerances are independent stopping rules with named statuses, and a
 *   rejected step below xtol stops too (no decrease is left at that resolution).
 * One iteration = at most one curvature probe + at most one trial step (<= 2 evaluations). */
#include "model/opt.h"
#include "core/gpdm_status.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SCG_BETA_MIN 1e-15
#define SCG_BETA_MAX 1e100

const char *gpdm_opt_strstatus(int status)
{
    switch (status) {
    case GPDM_OPT_RUNNING: return "running";
    case GPDM_OPT_CONVERGED_GRAD: return "converged-grad";
    case GPDM_OPT_CONVERGED_F: return "converged-f";
    case GPDM_OPT_CONVERGED_X: return "converged-x";
    case GPDM_OPT_MAX_ITER: return "max-iter";
    case GPDM_OPT_MAX_EVAL: return "max-eval";
    case GPDM_OPT_CANCELLED: return "cancelled";
    case GPDM_OPT_EVAL_FAILED: return "eval-failed";
    case GPDM_OPT_START_FAILED: return "start-failed";
    case GPDM_OPT_INVALID: return "invalid";
    case GPDM_OPT_NOMEM: return "nomem";
    case GPDM_OPT_CONVERGED_PLATEAU: return "converged-plateau";
    default: return "unknown";
    }
}

void gpdm_opt_params_init(gpdm_opt_params *p)
{
    if (!p) return;
    memset(p, 0, sizeof *p);
    p->max_iter = 1000;
    p->max_eval = 0;
    p->max_fail = 20;
    p->gtol = 1e-6;
    p->ftol = 1e-12;
    p->xtol = 1e-10;
    p->sigma0 = 1e-4;
    p->beta_init = 1.0;
}

size_t gpdm_opt_scg_work_size(int n)
{
    return n < 1 ? 0 : (size_t)5 * (size_t)n;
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

/* One evaluation; 1 when it succeeded and everything it returned is finite. */
static int eval_ok(gpdm_opt_evaluate evaluate, void *instance, const double *x, double *f,
                   double *g, int n)
{
    *f = NAN;
    int rc = evaluate(instance, x, f, g, n);
    if (rc != 0 || !isfinite(*f)) return 0;
    for (int i = 0; i < n; i++)
        if (!isfinite(g[i])) return 0;
    return 1;
}

/* x / res->f / res->gnorm_inf track the best point: lowest f, ties going to the smaller
 * gradient (near a minimum f stops resolving before g does). */
static void keep_best(int n, double *x, gpdm_opt_result *res, const double *xt, double ft,
                      const double *gt)
{
    if (ft > res->f) return;
    double gn = norm_inf(n, gt);
    if (ft == res->f && !(gn < res->gnorm_inf)) return;
    memcpy(x, xt, (size_t)n * sizeof *x);
    res->f = ft;
    res->gnorm_inf = gn;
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

static int params_valid(const gpdm_opt_params *p)
{
    return p->max_iter >= 0 && p->max_eval >= 0 && p->max_fail >= 1 && p->gtol >= 0 &&
           p->ftol >= 0 && p->xtol >= 0 && isfinite(p->gtol) && isfinite(p->ftol) &&
           isfinite(p->xtol) && p->sigma0 > 0 && isfinite(p->sigma0) && p->beta_init > 0 &&
           p->beta_init <= SCG_BETA_MAX;
}

int gpdm_opt_scg_work(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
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
    if (n < 1 || !x || !evaluate || !work || !params_valid(params)) {
        res.status = GPDM_OPT_INVALID;
        goto done;
    }
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) {
            res.status = GPDM_OPT_INVALID;
            goto done;
        }

    const gpdm_opt_params *p = params;
    double *xc = work, *xt = work + n, *gc = work + 2 * (size_t)n, *gt = work + 3 * (size_t)n;
    double *d = work + 4 * (size_t)n;
    double fc, ft;

    memcpy(xc, x, (size_t)n * sizeof *xc);
    res.n_eval = 1;
    if (!eval_ok(evaluate, instance, xc, &fc, gc, n)) {
        res.n_failed = 1;
        res.status = GPDM_OPT_START_FAILED;
        goto done;
    }
    /* x holds the best point from here on; res.f / res.gnorm_inf describe it. */
    double gnorm = norm_inf(n, gc);
    res.f = fc;
    res.gnorm_inf = gnorm;
    if (gnorm <= p->gtol) {
        res.status = GPDM_OPT_CONVERGED_GRAD;
        goto done;
    }

    for (int i = 0; i < n; i++) d[i] = -gc[i];
    double beta = p->beta_init;
    double mu = 0, kappa = 0, theta = 0;
    int need_probe = 1, nsuccess = 0, fail_run = 0;
    double probe_scale = 1.0; /* sigma multiplier for probe retries: 1, -1, 0.1, -0.1, ... */

    for (int iter = 1; res.status == GPDM_OPT_RUNNING; iter++) {
        if (iter > p->max_iter) {
            res.status = GPDM_OPT_MAX_ITER;
            break;
        }
        double alpha = 0, step = 0;
        int accepted = 0;

        if (need_probe) {
            mu = dot(n, d, gc);
            if (!(mu < 0)) { /* not a descent direction: restart with steepest descent */
                for (int i = 0; i < n; i++) d[i] = -gc[i];
                nsuccess = 0;
                mu = dot(n, d, gc);
            }
            kappa = dot(n, d, d);
            if (!(kappa > 0) || !isfinite(kappa) || !(mu < 0)) {
                /* d = -g with g (numerically) zero or overflowing: nothing left to do */
                res.status = GPDM_OPT_CONVERGED_GRAD;
                break;
            }
            if (p->max_eval > 0 && res.n_eval >= p->max_eval) {
                res.status = GPDM_OPT_MAX_EVAL;
                break;
            }
            double sigma = probe_scale * p->sigma0 / sqrt(kappa);
            for (int i = 0; i < n; i++) xt[i] = xc[i] + sigma * d[i];
            res.n_eval++;
            if (eval_ok(evaluate, instance, xt, &ft, gt, n)) {
                double s = 0;
                for (int i = 0; i < n; i++) s += d[i] * (gt[i] - gc[i]);
                theta = s / sigma;
                need_probe = 0;
                fail_run = 0;
                probe_scale = 1.0;
                keep_best(n, x, &res, xt, ft, gt);
            } else {
                res.n_failed++;
                fail_run++;
                probe_scale = probe_scale > 0 ? -probe_scale : -probe_scale * 0.1;
            }
        }

        if (!need_probe) {
            double delta = theta + beta * kappa;
            if (delta <= 0) { /* make the local model positive definite (Netlab's rule) */
                delta = beta * kappa;
                beta = beta - theta / kappa;
                if (beta > SCG_BETA_MAX) beta = SCG_BETA_MAX;
            }
            alpha = -mu / delta;
            if (p->max_eval > 0 && res.n_eval >= p->max_eval) {
                res.status = GPDM_OPT_MAX_EVAL;
                break;
            }
            for (int i = 0; i < n; i++) xt[i] = xc[i] + alpha * d[i];
            step = fabs(alpha) * norm_inf(n, d);
            res.n_eval++;
            if (!eval_ok(evaluate, instance, xt, &ft, gt, n)) {
                res.n_failed++;
                fail_run++;
                /* next delta >= 4 * this delta, so the next step is <= alpha / 4 */
                double b4 = (4.0 * delta - theta) / kappa;
                beta = fmax(4.0 * beta, b4);
                if (!(beta <= SCG_BETA_MAX)) beta = SCG_BETA_MAX;
            } else {
                fail_run = 0;
                keep_best(n, x, &res, xt, ft, gt);
                double am = alpha * mu;
                double Delta = am < 0 ? 2.0 * (ft - fc) / am : (ft <= fc ? 0.0 : -1.0);
                double fold = fc;
                if (Delta >= 0) {
                    accepted = 1;
                    res.n_accepted++;
                    nsuccess++;
                    double *tmp = xc; xc = xt; xt = tmp;
                    tmp = gc; gc = gt; gt = tmp; /* gt now holds the old gradient */
                    fc = ft;
                    gnorm = norm_inf(n, gc);
                } else {
                    res.n_rejected++;
                }
                if (Delta < 0.25) beta = fmin(4.0 * beta, SCG_BETA_MAX);
                if (Delta > 0.75) beta = fmax(0.5 * beta, SCG_BETA_MIN);

                if (accepted && gnorm <= p->gtol)
                    res.status = GPDM_OPT_CONVERGED_GRAD;
                else if (accepted && fabs(fold - fc) < p->ftol * fmax(1.0, fabs(fold)))
                    res.status = GPDM_OPT_CONVERGED_F;
                else if (step < p->xtol * fmax(1.0, norm_inf(n, xc)))
                    res.status = GPDM_OPT_CONVERGED_X;

                if (accepted) {
                    if (nsuccess >= n) {
                        for (int i = 0; i < n; i++) d[i] = -gc[i];
                        nsuccess = 0;
                    } else {
                        double gamma = 0;
                        for (int i = 0; i < n; i++) gamma += (gt[i] - gc[i]) * gc[i];
                        gamma /= mu;
                        for (int i = 0; i < n; i++) d[i] = gamma * d[i] - gc[i];
                    }
                    need_probe = 1;
                }
            }
        }

        res.iterations = iter;
        if (progress) {
            gpdm_opt_report r;
            r.iteration = iter;
            r.f = fc;
            r.gnorm_inf = gnorm;
            r.alpha = alpha;
            r.step_inf = step;
            r.beta = beta;
            r.accepted = accepted;
            r.n_eval = res.n_eval;
            r.n_rejected = res.n_rejected;
            r.n_failed = res.n_failed;
            if (progress(instance, &r) != 0 && res.status == GPDM_OPT_RUNNING)
                res.status = GPDM_OPT_CANCELLED;
        }
        if (res.status == GPDM_OPT_RUNNING && fail_run >= p->max_fail)
            res.status = GPDM_OPT_EVAL_FAILED;
        if (res.status == GPDM_OPT_RUNNING && p->max_eval > 0 && res.n_eval >= p->max_eval)
            res.status = GPDM_OPT_MAX_EVAL;
    }

done:
    if (f_out) *f_out = res.f;
    if (result) *result = res;
    return map_status(res.status);
}

int gpdm_opt_scg(int n, double *x, double *f_out, gpdm_opt_evaluate evaluate,
                 gpdm_opt_progress progress, void *instance, const gpdm_opt_params *params,
                 gpdm_opt_result *result)
{
    size_t sz = gpdm_opt_scg_work_size(n);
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
    int rc = gpdm_opt_scg_work(n, x, f_out, evaluate, progress, instance, params, result, work);
    free(work);
    return rc;
}
