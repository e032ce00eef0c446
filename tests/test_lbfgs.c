/* test_lbfgs: limited-memory BFGS (gpdm_opt_lbfgs) on quadratics (well and ill conditioned),
 * Rosenbrock 2-D and 10-D (several history lengths, an Armijo-only line search), objectives
 * that fail or return NaN/Inf in a region, a start that cannot be evaluated, failures
 * everywhere but the start, every stopping rule by name, progress reporting and
 * cancellation, the best-point contract, the workspace variant and bad arguments. Then the
 * learning driver's optimiser choice and plateau rule (learn.h) on 07_01 subsampled by 4:
 * the rule stops at the first iteration where it holds (checked against the progress
 * trace), for L-BFGS and SCG; a caller's cancel stays a cancel; bad settings; the model file
 * records optimizer and plateau, and a file written before those keys loads as SCG, off. */
#include "model/opt.h"
#include "core/gpdm_status.h"
#include "model/learn.h"
#include "model/model_io.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- a recorder that wraps every objective: counts, best point, non-finite inputs ---- */
#include "opt_problems.h"

}


/* ---- tests ---- */
static int h0_mode; /* params.lbfgs_h0 for the quadratic, Rosenbrock and failing-region runs */
static void test_quadratic(int n, double cond, uint64_t seed, int m)
{
    quad q;
    quad_make(&q, n, cond, seed);
    rec R;
    rec_init(&R, quad_eval, &q, n);
    double *x = calloc((size_t)n, sizeof(double));
    gpdm_opt_params p;
    gpdm_opt_params_init(&p);
    p.gtol = 1e-10;
    p.ftol = 0;
    p.xtol = 0;
    p.max_iter = 20000;
    p.lbfgs_m = m;
    p.lbfgs_h0 = h0_mode;
    gpdm_opt_result res;
    double f;
    int rc = gpdm_opt_lbfgs(n, x, &f, rec_eval, rec_progress, &R, &p, &res);
    char what[96];
    snprintf(what, sizeof what, "quadratic n=%d cond=%.0e m=%d h0=%d", n, cond, m, h0_mode);
    print_result(what, rc, &res);
    CHECK(rc == GPDM_OK && res.status == GPDM_OPT_CONVERGED_GRAD, "%s: status %s", what,
          gpdm_opt_strstatus(res.status));
    double err = max_abs_diff(n, x, q.m);
    CHECK(err <= 1e-8, "%s: |x - x*|_inf = %.3g > 1e-8", what, err);
    CHECK(res.gnorm_inf <= 1e-10, "%s: |g| %.3g", what, res.gnorm_inf);
    CHECK(is_best(&R, x, f), "%s: returned point is not the best evaluated one", what);
    CHECK(R.prog_calls == res.iterations && R.prog_iter_gap == 0,
          "%s: progress calls %d vs iterations %d", what, R.prog_calls, res.iterations);
    CHECK(R.prog_increase == 0, "%s: reported f increased %d times", what, R.prog_increase);
    CHECK(R.prog_eval_bad == 0 && R.calls == res.n_eval, "%s: eval counts %d vs %d", what,
          R.calls, res.n_eval);
    CHECK(res.n_accepted + res.n_rejected == res.iterations, "%s: step counts %d + %d vs %d",
          what, res.n_accepted, res.n_rejected, res.iterations);
    CHECK(res.n_failed == 0 && res.n_rejected == 0, "%s: failures/rejections on a quadratic",
          what);
    /* theory: on a quadratic with exact line searches L-BFGS (any m) generates the CG
     * directions, so ~n steps; the inexact (Wolfe, c2 = 0.9) search loses that, but on a
     * well-conditioned problem the count stays a small multiple of sqrt(cond)-ish CG rates */
    if (cond <= 10)
        CHECK(res.iterations <= 3 * n + 30, "%s: %d iterations for n=%d", what, res.iterations,
              n);
    /* the unit step is accepted nearly always: few evaluations per iteration */
    CHECK(res.n_eval <= 2 * res.iterations + 5, "%s: %d evaluations for %d iterations", what,
          res.n_eval, res.iterations);
    free(x);
    rec_free(&R);
    quad_free(&q);
}

static void test_rosenbrock(int n, int cap, int m, int ls_max)
{
    rec R;
    rec_init(&R, rosen_eval, NULL, n);
    double *x = malloc((size_t)n * sizeof(double));
    for (int i = 0; i < n; i++) x[i] = (i % 2 == 0) ? -1.2 : 1.0;
    gpdm_opt_params p;
    gpdm_opt_params_init(&p);
    p.max_iter = cap;
    p.gtol = 1e-8;
    p.ftol = 0;
    p.lbfgs_m = m;
    p.ls_max_eval = ls_max;
    p.lbfgs_h0 = h0_mode;
    gpdm_opt_result res;
    double f;
    int rc = gpdm_opt_lbfgs(n, x, &f, rec_eval, rec_progress, &R, &p, &res);
    char what[64];
    snprintf(what, sizeof what, "rosenbrock n=%d m=%d ls=%d h0=%d", n, m, ls_max, h0_mode);
    print_result(what, rc, &res);
    CHECK(rc == GPDM_OK && res.status != GPDM_OPT_MAX_ITER, "%s: status %s", what,
          gpdm_opt_strstatus(res.status));
    double err = 0;
    for (int i = 0; i < n; i++) err = fmax(err, fabs(x[i] - 1));
    CHECK(err <= 1e-6, "%s: |x - 1|_inf = %.3g", what, err);
    CHECK(f <= 1e-12, "%s: f = %.3g", what, f);
    CHECK(R.prog_calls == res.iterations && R.prog_increase == 0 && R.prog_iter_gap == 0,
          "%s: progress calls %d iterations %d increases %d", what, R.prog_calls,
          res.iterations, R.prog_increase);
    CHECK(R.prog_eval_bad == 0 && R.calls == res.n_eval, "%s: eval counts", what);
    CHECK(is_best(&R, x, f), "%s: returned point is not the best evaluated one", what);
    CHECK(!R.bad_input, "%s: non-finite x passed to evaluate", what);
    /* a quasi-Newton method must beat the SCG budget on this classic by a margin: SCG needs
     * ~100-200 iterations for n = 2 (test_opt); textbook L-BFGS needs ~35-60 */
    if (n == 2 && ls_max == 0)
        CHECK(res.iterations <= 100, "%s: %d iterations", what, res.iterations);
    free(x);
    rec_free(&R);
}

static void test_cancel(void)
{
    rec R;
    rec_init(&R, rosen_eval, NULL, 2);
    R.cancel_at = 7;
    double x[2] = {-1.2, 1.0}, f;
    gpdm_opt_result res;
    int rc = gpdm_opt_lbfgs(2, x, &f, rec_eval, rec_progress, &R, NULL, &res);
    print_result("cancel at iteration 7", rc, &res);
    CHECK(rc == GPDM_ERR_CANCELLED && res.status == GPDM_OPT_CANCELLED, "cancel: status %s",
          gpdm_opt_strstatus(res.status));
    CHECK(res.iterations == 7 && R.prog_calls == 7, "cancel: iterations %d calls %d",
          res.iterations, R.prog_calls);
    CHECK(is_best(&R, x, f) && f == res.f,
          "cancel: x is not the best so far (f %.17g best %.17g)", f, R.best_f);
    CHECK(f < 24.2, "cancel: no progress before cancelling (f %g)", f);
    rec_free(&R);
}

static void test_failing_region(int mode, const char *name, double x00)
{
    huber h = {mode, {1.9, -1.0, 0.5, 2.5, -3.0}};
    const int n = 5;
    rec R;
    rec_init(&R, huber_eval, &h, n);
    double x[5] = {x00, 0, 0, 0, 0}, f;
    gpdm_opt_params p;
    gpdm_opt_params_init(&p);
    p.gtol = 1e-10;
    p.ftol = 0;
    p.xtol = 0;
    p.lbfgs_h0 = h0_mode;
    gpdm_opt_result res;
    int rc = gpdm_opt_lbfgs(n, x, &f, rec_eval, rec_progress, &R, &p, &res);
    char what[80];
    snprintf(what, sizeof what, "x0>2 %s x0=%g", name, x00);
    print_result(what, rc, &res);
    CHECK(rc == GPDM_OK && res.status == GPDM_OPT_CONVERGED_GRAD, "%s: status %s", what,
          gpdm_opt_strstatus(res.status));
    CHECK(max_abs_diff(n, x, h.m) <= 1e-8, "%s: |x - m| = %.3g", what, max_abs_diff(n, x, h.m));
    CHECK(!R.bad_input, "%s: NaN/Inf passed to evaluate", what);
    CHECK(isfinite(f) && f == R.best_f, "%s: f %.17g best %.17g", what, f, R.best_f);
    CHECK(R.prog_increase == 0, "%s: reports non-monotone or non-finite", what);
    if (mode != 0)
        CHECK(res.n_failed > 0, "%s: no trial landed in the region (test is vacuous)", what);
    else
        CHECK(res.n_failed == 0, "%s: failures without a failing region", what);
    rec_free(&R);
}

static void test_start_failed(void)
{
    double x[3] = {1, 2, 3}, x0[3] = {1, 2, 3}, f = 0;
    gpdm_opt_result res;
    int rc = gpdm_opt_lbfgs(3, x, &f, always_fail, NULL, NULL, NULL, &res);
    print_result("always failing objective", rc, &res);
    CHECK(rc == GPDM_ERR_NUMERIC && res.status == GPDM_OPT_START_FAILED, "start: status %s",
          gpdm_opt_strstatus(res.status));
    CHECK(memcmp(x, x0, sizeof x) == 0, "start: x changed");
    CHECK(isinf(f) && f > 0 && res.n_eval == 1, "start: f %g evals %d", f, res.n_eval);
}

static void test_eval_failed(void)
{
    only_start o = {{-1.2, 1.0}};
    double x[2] = {-1.2, 1.0}, f;
    gpdm_opt_params p;
    gpdm_opt_params_init(&p);
    p.max_fail = 9;
    gpdm_opt_result res;
    rec R;
    rec_init(&R, only_start_eval, &o, 2);
    int rc = gpdm_opt_lbfgs(2, x, &f, rec_eval, rec_progress, &R, &p, &res);
    print_result("fails everywhere but the start", rc, &res);
    CHECK(rc == GPDM_ERR_NUMERIC && res.status == GPDM_OPT_EVAL_FAILED, "evalfail: status %s",
          gpdm_opt_strstatus(res.status));
    CHECK(res.n_failed == 9 && res.n_eval == 10, "evalfail: failed %d evals %d", res.n_failed,
          res.n_eval);
    CHECK(memcmp(x, o.x0, sizeof x) == 0, "evalfail: x is not the start");
    CHECK_CLOSE(f, 24.2, 1e-14, 0, "evalfail: f(start)");
    CHECK(!R.bad_input && R.prog_increase == 0, "evalfail: bad input or report");
    rec_free(&R);
}

static void run_rule(const char *what, gpdm_opt_params *p, int want_status, int want_rc)
{
    rec R;
    rec_init(&R, rosen_eval, NULL, 2);
    double x[2] = {-1.2, 1.0}, f;
    gpdm_opt_result res;
    int rc = gpdm_opt_lbfgs(2, x, &f, rec_eval, rec_progress, &R, p, &res);
    print_result(what, rc, &res);
    CHECK(rc == want_rc && res.status == want_status, "%s: status %s (%s), want %s", what,
          gpdm_opt_strstatus(res.status), gpdm_strerror(rc), gpdm_opt_strstatus(want_status));
    CHECK(is_best(&R, x, f), "%s: not the best point", what);
    CHECK(R.prog_calls == res.iterations, "%s: progress %d vs iterations %d", what,
          R.prog_calls, res.iterations);
    if (p && p->max_iter < 1000)
        CHECK(res.iterations == p->max_iter, "%s: iterations %d", what, res.iterations);
    if (p && p->max_eval > 0)
        CHECK(res.n_eval <= p->max_eval && res.n_eval == R.calls, "%s: evals %d", what,
              res.n_eval);
    rec_free(&R);
}

static void test_rules(void)
{
    gpdm_opt_params p;
    gpdm_opt_params_init(&p);
    p.gtol = 1e-4;
    p.ftol = 0;
    p.xtol = 0;
    run_rule("rule gtol=1e-4", &p, GPDM_OPT_CONVERGED_GRAD, GPDM_OK);

    gpdm_opt_params_init(&p);
    p.gtol = 0;
    p.xtol = 0;
    p.ftol = 1e-3;
    run_rule("rule ftol=1e-3", &p, GPDM_OPT_CONVERGED_F, GPDM_OK);

    gpdm_opt_params_init(&p);
    p.gtol = 0;
    p.ftol = 0;
    p.xtol = 1e-3;
    run_rule("rule xtol=1e-3", &p, GPDM_OPT_CONVERGED_X, GPDM_OK);

    gpdm_opt_params_init(&p);
    p.max_iter = 3;
    run_rule("rule max_iter=3", &p, GPDM_OPT_MAX_ITER, GPDM_OK);

    gpdm_opt_params_init(&p);
    p.max_eval = 7;
    run_rule("rule max_eval=7", &p, GPDM_OPT_MAX_EVAL, GPDM_OK);

    /* all rules off but max_iter: past the minimum the searches find no decrease and stop
     * with converged-x (the step resolution rule cannot be switched off below rounding) or
     * run to the cap; either way finite and the best point */
    {
        gpdm_opt_params_init(&p);
        p.gtol = p.ftol = p.xtol = 0;
        p.max_iter = 400;
        rec R;
        rec_init(&R, rosen_eval, NULL, 2);
        double x[2] = {-1.2, 1.0}, f;
        gpdm_opt_result res;
        int rc = gpdm_opt_lbfgs(2, x, &f, rec_eval, rec_progress, &R, &p, &res);
        print_result("rules off, max_iter=400", rc, &res);
        CHECK(rc == GPDM_OK && isfinite(f) && is_best(&R, x, f) && f <= 1e-20,
              "rules off: %s f %g", gpdm_opt_strstatus(res.status), f);
        rec_free(&R);
    }

    /* gradient exactly zero at the start */
    {
        double x[2] = {1, 1}, f;
        gpdm_opt_result res;
        int rc = gpdm_opt_lbfgs(2, x, &f, rosen_eval, NULL, NULL, NULL, &res);
        print_result("start at the minimum", rc, &res);
        CHECK(rc == GPDM_OK && res.status == GPDM_OPT_CONVERGED_GRAD && res.iterations == 0 &&
                  f == 0 && x[0] == 1 && x[1] == 1,
              "zero gradient at start: %s", gpdm_opt_strstatus(res.status));
    }
    /* invalid arguments */
    {
        double x[2] = {0, 0}, f;
        gpdm_opt_result res;
        CHECK(gpdm_opt_lbfgs(0, x, &f, rosen_eval, NULL, NULL, NULL, &res) == GPDM_ERR_INVALID &&
                  res.status == GPDM_OPT_INVALID,
              "n = 0 accepted");
        CHECK(gpdm_opt_lbfgs(2, x, &f, NULL, NULL, NULL, NULL, &res) == GPDM_ERR_INVALID,
              "NULL evaluate accepted");
        struct {
            const char *what;
            int m, ls;
            double c1, c2, gtol;
            int max_fail;
        } bad[] = {
            {"negative gtol", 0, 0, 0, 0, -1, 20},  {"max_fail = 0", 0, 0, 0, 0, 1e-6, 0},
            {"m < 0", -1, 0, 0, 0, 1e-6, 20},       {"m huge", 100000, 0, 0, 0, 1e-6, 20},
            {"ls < 0", 0, -2, 0, 0, 1e-6, 20},      {"c1 >= c2", 0, 0, 0.5, 0.4, 1e-6, 20},
            {"c2 >= 1", 0, 0, 0, 1.0, 1e-6, 20},    {"c1 < 0", 0, 0, -1e-4, 0, 1e-6, 20},
            {"c1 NaN", 0, 0, NAN, 0, 1e-6, 20},
        };
        gpdm_opt_params_init(&p);
        p.lbfgs_h0 = 3;
        CHECK(gpdm_opt_lbfgs(2, x, &f, rosen_eval, NULL, NULL, &p, &res) == GPDM_ERR_INVALID,
              "lbfgs_h0 = 3 accepted");
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
            gpdm_opt_params_init(&p);
            p.lbfgs_m = bad[i].m;
            p.ls_max_eval = bad[i].ls;
            p.ls_c1 = bad[i].c1;
            p.ls_c2 = bad[i].c2;
            p.gtol = bad[i].gtol;
            p.max_fail = bad[i].max_fail;
            x[0] = x[1] = 0;
            CHECK(gpdm_opt_lbfgs(2, x, &f, rosen_eval, NULL, NULL, &p, &res) ==
                          GPDM_ERR_INVALID &&
                      res.status == GPDM_OPT_INVALID && x[0] == 0 && x[1] == 0,
                  "%s accepted", bad[i].what);
        }
        double xn[2] = {NAN, 0};
        CHECK(gpdm_opt_lbfgs(2, xn, &f, rosen_eval, NULL, NULL, NULL, &res) == GPDM_ERR_INVALID,
              "NaN start accepted");
        gpdm_opt_params_init(&p);
        p.lbfgs_m = 3;
        CHECK(gpdm_opt_lbfgs_work_size(0, NULL) == 0 &&
                  gpdm_opt_lbfgs_work_size(7, NULL) == (8 + 20) * 7 + 20 &&
                  gpdm_opt_lbfgs_work_size(7, &p) == (8 + 6) * 7 + 6,
              "work size");
        p.lbfgs_m = -1;
        CHECK(gpdm_opt_lbfgs_work_size(7, &p) == 0, "work size of bad params");
    }
    /* the status the learning driver's plateau rule uses has its own name */
    CHECK(strcmp(gpdm_opt_strstatus(GPDM_OPT_CONVERGED_PLATEAU), "converged-plateau") == 0,
          "plateau status name");
}

static void test_workspace(void)
{
    quad q;
    quad_make(&q, 17, 100, 99);
    double xa[17] = {0}, xb[17] = {0}, fa, fb;
    size_t sz = gpdm_opt_lbfgs_work_size(17, NULL);
    double *w = malloc(sz * sizeof *w);
    for (size_t i = 0; i < sz; i++) w[i] = NAN; /* contents on entry must not matter */
    gpdm_opt_result ra, rb;
    int rca = gpdm_opt_lbfgs(17, xa, &fa, quad_eval, NULL, &q, NULL, &ra);
    int rcb = gpdm_opt_lbfgs_work(17, xb, &fb, quad_eval, NULL, &q, NULL, &rb, w);
    CHECK(rca == rcb && ra.status == rb.status && ra.iterations == rb.iterations && fa == fb &&
              memcmp(xa, xb, sizeof xa) == 0,
          "caller workspace gives a different run");
    CHECK(gpdm_opt_lbfgs_work(17, xb, &fb, quad_eval, NULL, &q, NULL, &rb, NULL) ==
              GPDM_ERR_INVALID,
          "NULL workspace accepted");
    free(w);
    quad_free(&q);
}

/* L-BFGS against SCG on the same ill-conditioned quadratic: fewer evaluations to the same
 * gradient tolerance (the point of having it) */
static void test_vs_scg(void)
{
    const int n = 100;
    quad q;
    quad_make(&q, n, 1e4, 6);
    double *xa = calloc(n, sizeof *xa), *xb = calloc(n, sizeof *xb), fa, fb;
    gpdm_opt_params p;
    gpdm_opt_params_init(&p);
    p.gtol = 1e-8;
    p.ftol = p.xtol = 0;
    p.max_iter = 20000;
    gpdm_opt_result ra, rb;
    gpdm_opt_lbfgs(n, xa, &fa, quad_eval, NULL, &q, &p, &ra);
    gpdm_opt_scg(n, xb, &fb, quad_eval, NULL, &q, &p, &rb);
    printf("quadratic n=100 cond=1e4 to |g| 1e-8: L-BFGS %d evals, SCG %d evals\n", ra.n_eval,
           rb.n_eval);
    CHECK(ra.status == GPDM_OPT_CONVERGED_GRAD && rb.status == GPDM_OPT_CONVERGED_GRAD,
          "both converge");
    CHECK(ra.n_eval < rb.n_eval, "L-BFGS %d evals vs SCG %d", ra.n_eval, rb.n_eval);
    free(xa);
    free(xb);
    quad_free(&q);
}

/* ---- the learning driver: optimizer and plateau rule ---- */
typedef struct trace {
    int n, cap, cancel_at;
    double *f; /* f[i]: L after iteration i + 1 */
} trace;

static int trace_progress(void *ctx, const gpdm_learn_report *r)
{
    trace *t = ctx;
    if (r->iteration == t->n + 1 && t->n < t->cap) t->f[t->n++] = r->f;
    return t->cancel_at > 0 && r->iteration >= t->cancel_at;
}

/* first iteration it >= K + 1 (1-based) with f[it-K] - f[it] < tol max(1,|f[it]|); 0: none */
static int plateau_first(const trace *t, int K, double tol)
{
    for (int it = K + 1; it <= t->n; it++) {
        double now = t->f[it - 1], then = t->f[it - 1 - K];
        if (then - now < tol * fmax(1.0, fabs(now))) return it;
    }
    return 0;
}

static int learn_sub4(const char *opt, int K, double tol, int iters, int cancel_at, trace *t,
                      gpdm_model *m, gpdm_learn_result *res, gpdm_err *err)
{
    const char *paths[1] = {test_data("cmu/07_01.amc")};
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.subsample = 4;
    set.max_iter = iters;
    set.plateau_k = K;
    set.plateau_tol = tol;
    snprintf(set.optimizer, sizeof set.optimizer, "%s", opt);
    t->n = 0;
    t->cancel_at = cancel_at;
    gpdm_err_clear(err);
    return gpdm_learn_files(test_data("cmu/07.asf"), paths, 1, &set, 0, trace_progress, t, m,
                            res, err);
}

static void test_learn_plateau(void)
{
    FILE *probe = fopen(test_data("cmu/07.asf"), "r");
    if (!probe) {
        printf("note: no CMU data (%s): learning-driver part skipped\n", test_data("cmu"));
        return;
    }
    fclose(probe);
    trace t = {0, 4000, 0, calloc(4000, sizeof(double))};
    gpdm_err err;
    gpdm_learn_result res;
    const char *opts[2] = {"lbfgs", "scg"};
    for (int k = 0; k < 2; k++) {
        const int K = 20;
        const double tol = 1e-3;
        gpdm_model m;
        gpdm_model_init(&m);
        int rc = learn_sub4(opts[k], K, tol, 3000, 0, &t, &m, &res, &err);
        if (!CHECK(rc == 0, "%s + plateau: %s", opts[k], err.msg)) {
            gpdm_model_free(&m);
            continue;
        }
        int want = plateau_first(&t, K, tol);
        printf("07_01/4 %s plateau %d,%g: stop %s at %d (trace says %d), L %.4f -> %.4f, %.2f s\n",
               opts[k], K, tol, m.stop_reason, res.iterations, want, m.objective_init,
               m.objective, res.seconds);
        CHECK(t.n == res.iterations, "%s: one report per iteration (%d vs %d)", opts[k], t.n,
              res.iterations);
        CHECK(want > 0 && res.iterations == want && !strcmp(m.stop_reason, "converged-plateau") &&
                  res.status == GPDM_OPT_CONVERGED_PLATEAU,
              "%s: plateau stop at the first iteration it holds (%d, trace %d, %s)", opts[k],
              res.iterations, want, m.stop_reason);
        CHECK(m.objective < m.objective_init - 0.3 * fabs(m.objective_init), "%s: L falls",
              opts[k]);
        CHECK(!strcmp(m.settings.optimizer, opts[k]) && m.settings.plateau_k == K &&
                  m.settings.plateau_tol == tol,
              "%s: settings kept in the model", opts[k]);
        if (k == 0) {
            /* record in the model file, and read back */
            char path[512], old[512];
            snprintf(path, sizeof path, "%s/lbfgs.gpdm", test_tmpdir());
            snprintf(old, sizeof old, "%s/old.gpdm", test_tmpdir());
            gpdm_err_clear(&err);
            CHECK(gpdm_model_io_save(path, &m, &err) == 0, "save: %s", err.msg);
            gpdm_model m2;
            gpdm_model_init(&m2);
            CHECK(gpdm_model_io_load(path, &m2, &err) == 0 &&
                      !strcmp(m2.settings.optimizer, "lbfgs") && m2.settings.plateau_k == K &&
                      m2.settings.plateau_tol == tol,
                  "optimizer and plateau recorded: %s", err.msg);
            gpdm_model_free(&m2);
            /* a file from before these keys: drop their lines */
            size_t len;
            char *txt = test_read_file(path, &len);
            if (CHECK(txt != NULL, "read model back")) {
                const char *keys[3] = {"\nlearn.optimizer ", "\nlearn.plateau_k ",
                                       "\nlearn.plateau_tol "};
                int found = 0;
                for (int i = 0; i < 3; i++) {
                    char *a = strstr(txt, keys[i]);
                    if (!a) continue;
                    char *e = strchr(a + 1, '\n');
                    memmove(a, e, strlen(e) + 1);
                    found++;
                }
                CHECK(found == 3, "all three keys written (%d)", found);
                test_write_file(old, txt, strlen(txt));
                CHECK(gpdm_model_io_load(old, &m2, &err) == 0 &&
                          !strcmp(m2.settings.optimizer, "scg") && m2.settings.plateau_k == 0 &&
                          m2.settings.plateau_tol == 0,
                      "old file loads as SCG without plateau: %s", err.msg);
                gpdm_model_free(&m2);
                /* an unknown optimizer name is refused with its line */
                free(txt);
                txt = test_read_file(path, &len);
                char *a = txt ? strstr(txt, "\nlearn.optimizer lbfgs") : NULL;
                if (CHECK(a != NULL, "optimizer line")) {
                    memcpy(a + 17, "lbfgz", 5);
                    int line = 1;
                    for (char *c = txt; c <= a; c++) line += *c == '\n';
                    test_write_file(old, txt, strlen(txt));
                    char want_msg[600];
                    snprintf(want_msg, sizeof want_msg, "%s:%d: ", old, line);
                    gpdm_err_clear(&err);
                    int lrc = gpdm_model_io_load(old, &m2, &err);
                    CHECK(lrc != 0 && strstr(err.msg, want_msg) && strstr(err.msg, "optimizer"),
                          "bad optimizer in a model: %d '%s'", lrc, err.msg);
                    gpdm_model_free(&m2);
                }
                free(txt);
            }
        }
        gpdm_model_free(&m);
    }
    /* a caller's cancel with the plateau rule on is still a cancel */
    {
        gpdm_model m;
        gpdm_model_init(&m);
        int rc = learn_sub4("lbfgs", 1000, 1e-12, 100, 5, &t, &m, &res, &err);
        CHECK(rc == GPDM_ERR_CANCELLED && res.iterations == 5 &&
                  !strcmp(m.stop_reason, "cancelled"),
              "cancel with plateau on: rc %d, %d iterations, %s", rc, res.iterations,
              m.stop_reason);
        gpdm_model_free(&m);
    }
    /* L-BFGS without the rule runs to the cap (or another rule), not a plateau */
    {
        gpdm_model m;
        gpdm_model_init(&m);
        int rc = learn_sub4("lbfgs", 0, 0, 40, 0, &t, &m, &res, &err);
        CHECK(rc == 0 && res.iterations == 40 && !strcmp(m.stop_reason, "max-iter"),
              "lbfgs, no plateau: rc %d, %d iterations, %s", rc, res.iterations, m.stop_reason);
        gpdm_model_free(&m);
    }
    /* bad settings */
    {
        struct {
            const char *what, *opt;
            int K;
            double tol;
        } bad[] = {{"optimizer newton", "newton", 0, 0},
                   {"plateau K < 0", "lbfgs", -1, 1e-3},
                   {"plateau TOL 0", "scg", 10, 0},
                   {"plateau TOL NaN", "scg", 10, NAN}};
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
            gpdm_model m;
            gpdm_model_init(&m);
            int rc = learn_sub4(bad[i].opt, bad[i].K, bad[i].tol, 10, 0, &t, &m, &res, &err);
            CHECK(rc == GPDM_ERR_INVALID && (strstr(err.msg, "optimizer") ||
                                             strstr(err.msg, "plateau")),
                  "%s: rc %d '%s'", bad[i].what, rc, err.msg);
            gpdm_model_free(&m);
        }
    }
    free(t.f);
}

int main(void)
{
    /* every run with the diagonal initial Hessian (the default) and with gamma I */
    for (h0_mode = 0; h0_mode <= GPDM_OPT_LBFGS_H0_SCALAR; h0_mode += GPDM_OPT_LBFGS_H0_SCALAR) {
    int ms[3] = {0, 1, 5};
    for (int k = 0; k < 3; k++) {
        test_quadratic(2, 1, 1, ms[k]);
        test_quadratic(2, 1e4, 2, ms[k]);
        test_quadratic(10, 10, 3, ms[k]);
        test_quadratic(10, 1e4, 4, ms[k]);
        test_quadratic(100, 10, 5, ms[k]);
        test_quadratic(100, 1e4, 6, ms[k]);
    }
    test_rosenbrock(2, 1000, 0, 0);
    test_rosenbrock(10, 5000, 0, 0);
    test_rosenbrock(2, 1000, 1, 0);
    test_rosenbrock(10, 5000, 3, 0);
    test_rosenbrock(2, 5000, 0, 1); /* one evaluation per line search: Armijo-or-reject */
    test_rosenbrock(10, 5000, 0, 2);
    test_cancel();
    for (int k = 0; k < 2; k++) {
        double x00 = k == 0 ? 0.0 : -30.0;
        test_failing_region(0, "ok", x00);
        test_failing_region(1, "rc-1", x00);
        test_failing_region(2, "NaN-f", x00);
        test_failing_region(3, "Inf-g", x00);
        test_failing_region(4, "rc-1+NaN", x00);
    }
    }
    h0_mode = 0;
    test_start_failed();
    test_eval_failed();
    test_rules();
    test_workspace();
    test_vs_scg();
    test_learn_plateau();
    return test_summary();
}
