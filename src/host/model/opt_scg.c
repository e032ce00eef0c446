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

/* One SCG run: the callbacks, the best point (the caller's x, described by res), the current
 * point xc (fc, gc, gnorm), the trial buffers xt, gt, the direction d, and Moller's
 * quantities: mu = d.g, kappa = |d|^2, theta = d^T H d (from the probe), scale beta. */
typedef struct scg_run {
    int n;
    const gpdm_opt_params *p;
    gpdm_opt_evaluate evaluate;
    void *instance;
    double *x;
    gpdm_opt_result *res;
    double *xc, *xt, *gc, *gt, *d;
    double fc, gnorm;
    double beta, mu, kappa, theta;
    int need_probe, nsuccess, fail_run;
    double probe_scale; /* sigma multiplier for probe retries: 1, -1, 0.1, -0.1, ... */
} scg_run;

/* 1 when the arguments can start a run (x finite). */
static int args_valid(int n, const double *x, gpdm_opt_evaluate evaluate, const double *work,
                      const gpdm_opt_params *p)
{
    if (n < 1 || !x || !evaluate || !work || !params_valid(p)) return 0;
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i])) return 0;
    return 1;
}

/* The curvature probe along d at xc + sigma d: theta = d^T H d, or a failure (the next probe
 * retries with another sigma). Restarts d with -g first when it is not a descent direction.
 * Returns 1 when the run stops here (s->res->status set). */
static int scg_probe(scg_run *s)
{
    const int n = s->n;
    const gpdm_opt_params *p = s->p;
    double *d = s->d, *xt = s->xt, *gt = s->gt;
    const double *gc = s->gc;
    s->mu = dot(n, d, gc);
    if (!(s->mu < 0)) { /* not a descent direction: restart with steepest descent */
        for (int i = 0; i < n; i++) d[i] = -gc[i];
        s->nsuccess = 0;
        s->mu = dot(n, d, gc);
    }
    s->kappa = dot(n, d, d);
    if (!(s->kappa > 0) || !isfinite(s->kappa) || !(s->mu < 0)) {
        /* d = -g with g (numerically) zero or overflowing: nothing left to do */
        s->res->status = GPDM_OPT_CONVERGED_GRAD;
        return 1;
    }
    if (p->max_eval > 0 && s->res->n_eval >= p->max_eval) {
        s->res->status = GPDM_OPT_MAX_EVAL;
        return 1;
    }
    double sigma = s->probe_scale * p->sigma0 / sqrt(s->kappa);
    for (int i = 0; i < n; i++) xt[i] = s->xc[i] + sigma * d[i];
    s->res->n_eval++;
    double ft;
    if (eval_ok(s->evaluate, s->instance, xt, &ft, gt, n)) {
        double sum = 0;
        for (int i = 0; i < n; i++) sum += d[i] * (gt[i] - gc[i]);
        s->theta = sum / sigma;
        s->need_probe = 0;
        s->fail_run = 0;
        s->probe_scale = 1.0;
        keep_best(n, s->x, s->res, xt, ft, gt);
    } else {
        s->res->n_failed++;
        s->fail_run++;
        s->probe_scale = s->probe_scale > 0 ? -s->probe_scale : -s->probe_scale * 0.1;
    }
    return 0;
}

/* After an accepted step: the next conjugate direction (Polak-Ribiere type, gt holding the
 * old gradient), or -g every n successes; a probe is due. */
static void scg_direction(scg_run *s)
{
    const int n = s->n;
    double *d = s->d;
    const double *gc = s->gc, *gt = s->gt;
    if (s->nsuccess >= n) {
        for (int i = 0; i < n; i++) d[i] = -gc[i];
        s->nsuccess = 0;
    } else {
        double gamma = 0;
        for (int i = 0; i < n; i++) gamma += (gt[i] - gc[i]) * gc[i];
        gamma /= s->mu;
        for (int i = 0; i < n; i++) d[i] = gamma * d[i] - gc[i];
    }
    s->need_probe = 1;
}

/* The trial point xt (ft, gt) of step alpha (length step) evaluated fine: accepts it when the
 * comparison ratio Delta >= 0, adapts beta, checks the stopping rules, and after an accepted
 * step sets the next direction. Returns 1 when the step was accepted. */
static int scg_judge(scg_run *s, double ft, double alpha, double step)
{
    const int n = s->n;
    const gpdm_opt_params *p = s->p;
    gpdm_opt_result *res = s->res;
    int accepted = 0;
    s->fail_run = 0;
    keep_best(n, s->x, res, s->xt, ft, s->gt);
    double am = alpha * s->mu;
    double Delta = am < 0 ? 2.0 * (ft - s->fc) / am : (ft <= s->fc ? 0.0 : -1.0);
    double fold = s->fc;
    if (Delta >= 0) {
        accepted = 1;
        res->n_accepted++;
        s->nsuccess++;
        double *tmp = s->xc; s->xc = s->xt; s->xt = tmp;
        tmp = s->gc; s->gc = s->gt; s->gt = tmp; /* gt now holds the old gradient */
        s->fc = ft;
        s->gnorm = norm_inf(n, s->gc);
    } else {
        res->n_rejected++;
    }
    if (Delta < 0.25) s->beta = fmin(4.0 * s->beta, SCG_BETA_MAX);
    if (Delta > 0.75) s->beta = fmax(0.5 * s->beta, SCG_BETA_MIN);

    if (accepted && s->gnorm <= p->gtol)
        res->status = GPDM_OPT_CONVERGED_GRAD;
    else if (accepted && fabs(fold - s->fc) < p->ftol * fmax(1.0, fabs(fold)))
        res->status = GPDM_OPT_CONVERGED_F;
    else if (step < p->xtol * fmax(1.0, norm_inf(n, s->xc)))
        res->status = GPDM_OPT_CONVERGED_X;

    if (accepted) scg_direction(s);
    return accepted;
}

/* The trial step xc + alpha d with alpha = -mu / delta, delta = theta + beta kappa (made
 * positive); *alpha, *step (|alpha d|_inf) and *accepted describe it. A failed evaluation
 * raises beta so that the next step is at most a quarter as long. Returns 1 when the run
 * stops before the step (max_eval). */
static int scg_trial(scg_run *s, double *alpha, double *step, int *accepted)
{
    const int n = s->n;
    const gpdm_opt_params *p = s->p;
    double delta = s->theta + s->beta * s->kappa;
    if (delta <= 0) { /* make the local model positive definite (Netlab's rule) */
        delta = s->beta * s->kappa;
        s->beta = s->beta - s->theta / s->kappa;
        if (s->beta > SCG_BETA_MAX) s->beta = SCG_BETA_MAX;
    }
    *alpha = -s->mu / delta;
    if (p->max_eval > 0 && s->res->n_eval >= p->max_eval) {
        s->res->status = GPDM_OPT_MAX_EVAL;
        return 1;
    }
    for (int i = 0; i < n; i++) s->xt[i] = s->xc[i] + *alpha * s->d[i];
    *step = fabs(*alpha) * norm_inf(n, s->d);
    s->res->n_eval++;
    double ft;
    if (!eval_ok(s->evaluate, s->instance, s->xt, &ft, s->gt, n)) {
        s->res->n_failed++;
        s->fail_run++;
        /* next delta >= 4 * this delta, so the next step is <= alpha / 4 */
        double b4 = (4.0 * delta - s->theta) / s->kappa;
        s->beta = fmax(4.0 * s->beta, b4);
        if (!(s->beta <= SCG_BETA_MAX)) s->beta = SCG_BETA_MAX;
    } else {
        *accepted = scg_judge(s, ft, *alpha, *step);
    }
    return 0;
}

/* Calls progress with iteration iter's report; 1 when it asks to cancel. */
static int scg_report(const scg_run *s, gpdm_opt_progress progress, int iter, double alpha,
                      double step, int accepted)
{
    gpdm_opt_report r;
    r.iteration = iter;
    r.f = s->fc;
    r.gnorm_inf = s->gnorm;
    r.alpha = alpha;
    r.step_inf = step;
    r.beta = s->beta;
    r.accepted = accepted;
    r.n_eval = s->res->n_eval;
    r.n_rejected = s->res->n_rejected;
    r.n_failed = s->res->n_failed;
    return progress(s->instance, &r) != 0;
}

/* The iterations from the evaluated start in s until a stopping rule sets res->status. */
static void scg_iterate(scg_run *s, gpdm_opt_progress progress)
{
    const gpdm_opt_params *p = s->p;
    gpdm_opt_result *res = s->res;
    for (int iter = 1; res->status == GPDM_OPT_RUNNING; iter++) {
        if (iter > p->max_iter) {
            res->status = GPDM_OPT_MAX_ITER;
            break;
        }
        double alpha = 0, step = 0;
        int accepted = 0;
        if (s->need_probe && scg_probe(s)) break;
        if (!s->need_probe && scg_trial(s, &alpha, &step, &accepted)) break;

        res->iterations = iter;
        if (progress && scg_report(s, progress, iter, alpha, step, accepted) &&
            res->status == GPDM_OPT_RUNNING)
            res->status = GPDM_OPT_CANCELLED;
        if (res->status == GPDM_OPT_RUNNING && s->fail_run >= p->max_fail)
            res->status = GPDM_OPT_EVAL_FAILED;
        if (res->status == GPDM_OPT_RUNNING && p->max_eval > 0 && res->n_eval >= p->max_eval)
            res->status = GPDM_OPT_MAX_EVAL;
    }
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
    if (!args_valid(n, x, evaluate, work, params)) {
        res.status = GPDM_OPT_INVALID;
        goto done;
    }

    scg_run s;
    memset(&s, 0, sizeof s);
    s.n = n;
    s.p = params;
    s.evaluate = evaluate;
    s.instance = instance;
    s.x = x;
    s.res = &res;
    s.xc = work;
    s.xt = work + n;
    s.gc = work + 2 * (size_t)n;
    s.gt = work + 3 * (size_t)n;
    s.d = work + 4 * (size_t)n;

    memcpy(s.xc, x, (size_t)n * sizeof *s.xc);
    res.n_eval = 1;
    if (!eval_ok(evaluate, instance, s.xc, &s.fc, s.gc, n)) {
        res.n_failed = 1;
        res.status = GPDM_OPT_START_FAILED;
        goto done;
    }
    /* x holds the best point from here on; res.f / res.gnorm_inf describe it. */
    s.gnorm = norm_inf(n, s.gc);
    res.f = s.fc;
    res.gnorm_inf = s.gnorm;
    if (s.gnorm <= params->gtol) {
        res.status = GPDM_OPT_CONVERGED_GRAD;
        goto done;
    }

    for (int i = 0; i < n; i++) s.d[i] = -s.gc[i];
    s.beta = params->beta_init;
    s.need_probe = 1;
    s.probe_scale = 1.0;
    scg_iterate(&s, progress);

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
