/* test_opt: scaled conjugate gradients on quadratics (well and ill conditioned), Rosenbrock,
 * objectives that fail or return NaN in a region, every stopping rule by name, progress
 * reporting and cancellation, the best-point contract and the workspace variant. */
#include "model/opt.h"
#include "core/gpdm_status.h"
#include "test_util.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ---- a recorder that wraps every objective: counts, best point, non-finite inputs ---- */
#include "opt_problems.h"

}

/* ---- tests ---- */
static void test_quadratic(int n, double cond, uint64_t seed, double beta_init)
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
    p.beta_init = beta_init;
    gpdm_opt_result res;
    double f;
    int rc = gpdm_opt_scg(n, x, &f, rec_eval, rec_progress, &R, &p, &res);
    char what[96];
    snprintf(what, sizeof what, "quadratic n=%d cond=%.0e b0=%.0e", n, cond, beta_init);
    print_result(what, rc, &res);
    printf("    iterations %d = %.2f n; accepted steps %d = %.2f n (exact-arithmetic CG: n)\n",
           res.iterations, (double)res.iterations / n, res.n_accepted,
           (double)res.n_accepted / n);
    CHECK(rc == GPDM_OK && res.status == GPDM_OPT_CONVERGED_GRAD, "%s: status %s", what,
          gpdm_opt_strstatus(res.status));
    double err = max_abs_diff(n, x, q.m);
    CHECK(err <= 1e-8, "%s: |x - x*|_inf = %.3g > 1e-8", what, err);
    CHECK(res.gnorm_inf <= 1e-10, "%s: |g| %.3g", what, res.gnorm_inf);
    CHECK(is_best(&R, x, f),
          "%s: returned point is not the best evaluated one", what);
    CHECK(R.prog_calls == res.iterations && R.prog_iter_gap == 0,
          "%s: progress calls %d vs iterations %d", what, R.prog_calls, res.iterations);
    CHECK(R.prog_increase == 0, "%s: reported f increased %d times", what, R.prog_increase);
    CHECK(R.prog_eval_bad == 0 && R.calls == res.n_eval, "%s: eval counts %d vs %d", what,
          R.calls, res.n_eval);
    CHECK(res.n_accepted + res.n_rejected + res.n_failed <= res.iterations,
          "%s: step counts", what);
    /* theory: SCG with its beta damping is not exact CG, but on a well-conditioned quadratic
     * it should stay within a small multiple of n */
    if (cond <= 10)
        CHECK(res.iterations <= 10 * n + 60, "%s: %d iterations for n=%d", what,
              res.iterations, n);
    /* with beta ~ 0 from the start SCG is CG with exact line search (the curvature probe
     * is exact on a quadratic up to rounding): about n steps; rounding adds a few */
    if (cond <= 10 && beta_init <= 1e-12)
        CHECK(res.iterations <= 2 * n + 5, "%s: %d iterations, theory ~n = %d", what,
              res.iterations, n);
    free(x);
    rec_free(&R);
    quad_free(&q);
}

static void test_rosenbrock(int n, int cap)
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
    gpdm_opt_result res;
    double f;
    int rc = gpdm_opt_scg(n, x, &f, rec_eval, rec_progress, &R, &p, &res);
    char what[64];
    snprintf(what, sizeof what, "rosenbrock n=%d cap=%d", n, cap);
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
    CHECK(is_best(&R, x, f),
          "%s: returned point is not the best evaluated one", what);
    CHECK(!R.bad_input, "%s: non-finite x passed to evaluate", what);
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
    int rc = gpdm_opt_scg(2, x, &f, rec_eval, rec_progress, &R, NULL, &res);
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

static void test_failing_region(int mode, const char *name, double beta_init, double x00)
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
    p.beta_init = beta_init;
    gpdm_opt_result res;
    int rc = gpdm_opt_scg(n, x, &f, rec_eval, rec_progress, &R, &p, &res);
    char what[80];
    snprintf(what, sizeof what, "x0>2 %s b=%g x0=%g", name, beta_init, x00);
    print_result(what, rc, &res);
    CHECK(rc == GPDM_OK && res.status == GPDM_OPT_CONVERGED_GRAD, "%s: status %s", what,
          gpdm_opt_strstatus(res.status));
    CHECK(max_abs_diff(n, x, h.m) <= 1e-8, "%s: |x - m| = %.3g", what, max_abs_diff(n, x, h.m));
    CHECK(!R.bad_input, "%s: NaN/Inf passed to evaluate", what);
    CHECK(isfinite(f) && f == R.best_f, "%s: f %.17g best %.17g", what, f, R.best_f);
    CHECK(R.prog_increase == 0, "%s: reports non-monotone or non-finite", what);
    if (mode != 0)
        CHECK(res.n_failed > 0, "%s: the start did not overshoot into the region (test is vacuous)",
              what);
    else
        CHECK(res.n_failed == 0, "%s: failures without a failing region", what);
    rec_free(&R);
}

static void test_start_failed(void)
{
    double x[3] = {1, 2, 3}, x0[3] = {1, 2, 3}, f = 0;
    gpdm_opt_result res;
    int rc = gpdm_opt_scg(3, x, &f, always_fail, NULL, NULL, NULL, &res);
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
    int rc = gpdm_opt_scg(2, x, &f, only_start_eval, NULL, &o, &p, &res);
    print_result("fails everywhere but the start", rc, &res);
    CHECK(rc == GPDM_ERR_NUMERIC && res.status == GPDM_OPT_EVAL_FAILED, "evalfail: status %s",
          gpdm_opt_strstatus(res.status));
    CHECK(res.n_failed == 9 && res.n_eval == 10, "evalfail: failed %d evals %d", res.n_failed,
          res.n_eval);
    CHECK(memcmp(x, o.x0, sizeof x) == 0, "evalfail: x is not the start");
    CHECK_CLOSE(f, 24.2, 1e-14, 0, "evalfail: f(start)");
}

static void run_rule(const char *what, gpdm_opt_params *p, int want_status, int want_rc)
{
    rec R;
    rec_init(&R, rosen_eval, NULL, 2);
    double x[2] = {-1.2, 1.0}, f;
    gpdm_opt_result res;
    int rc = gpdm_opt_scg(2, x, &f, rec_eval, rec_progress, &R, p, &res);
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
    /* gradient rule: exercised by the quadratics; here with the default params on Rosenbrock */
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

    /* all rules off but max_iter: stops only there, still finite */
    gpdm_opt_params_init(&p);
    p.gtol = p.ftol = p.xtol = 0;
    p.max_iter = 400;
    run_rule("rules off, max_iter=400", &p, GPDM_OPT_MAX_ITER, GPDM_OK);

    /* gradient exactly zero at the start */
    {
        double x[2] = {1, 1}, f;
        gpdm_opt_result res;
        int rc = gpdm_opt_scg(2, x, &f, rosen_eval, NULL, NULL, NULL, &res);
        print_result("start at the minimum", rc, &res);
        CHECK(rc == GPDM_OK && res.status == GPDM_OPT_CONVERGED_GRAD && res.iterations == 0 &&
                  f == 0 && x[0] == 1 && x[1] == 1,
              "zero gradient at start: %s", gpdm_opt_strstatus(res.status));
    }
    /* invalid arguments */
    {
        double x[2] = {0, 0}, f;
        gpdm_opt_result res;
        CHECK(gpdm_opt_scg(0, x, &f, rosen_eval, NULL, NULL, NULL, &res) == GPDM_ERR_INVALID &&
                  res.status == GPDM_OPT_INVALID,
              "n = 0 accepted");
        CHECK(gpdm_opt_scg(2, x, &f, NULL, NULL, NULL, NULL, &res) == GPDM_ERR_INVALID,
              "NULL evaluate accepted");
        gpdm_opt_params_init(&p);
        p.gtol = -1;
        CHECK(gpdm_opt_scg(2, x, &f, rosen_eval, NULL, NULL, &p, &res) == GPDM_ERR_INVALID,
              "negative gtol accepted");
        gpdm_opt_params_init(&p);
        p.max_fail = 0;
        CHECK(gpdm_opt_scg(2, x, &f, rosen_eval, NULL, NULL, &p, &res) == GPDM_ERR_INVALID,
              "max_fail = 0 accepted");
        double xn[2] = {NAN, 0};
        CHECK(gpdm_opt_scg(2, xn, &f, rosen_eval, NULL, NULL, NULL, &res) == GPDM_ERR_INVALID,
              "NaN start accepted");
        CHECK(gpdm_opt_scg_work_size(0) == 0 && gpdm_opt_scg_work_size(7) == 35,
              "work size");
    }
    /* every status has a distinct name */
    for (int s = GPDM_OPT_RUNNING; s <= GPDM_OPT_NOMEM; s++) {
        const char *a = gpdm_opt_strstatus(s);
        CHECK(a && strcmp(a, "unknown") != 0, "status %d has no name", s);
        for (int t = GPDM_OPT_RUNNING; t < s; t++)
            CHECK(strcmp(a, gpdm_opt_strstatus(t)) != 0, "statuses %d and %d share a name", s, t);
    }
    CHECK(strcmp(gpdm_opt_strstatus(12345), "unknown") == 0, "unknown status name");
}

static void test_workspace(void)
{
    quad q;
    quad_make(&q, 17, 100, 99);
    double xa[17] = {0}, xb[17] = {0}, fa, fb;
    size_t sz = gpdm_opt_scg_work_size(17);
    double *w = malloc(sz * sizeof *w);
    for (size_t i = 0; i < sz; i++) w[i] = NAN; /* contents on entry must not matter */
    gpdm_opt_result ra, rb;
    int rca = gpdm_opt_scg(17, xa, &fa, quad_eval, NULL, &q, NULL, &ra);
    int rcb = gpdm_opt_scg_work(17, xb, &fb, quad_eval, NULL, &q, NULL, &rb, w);
    CHECK(rca == rcb && ra.status == rb.status && ra.iterations == rb.iterations &&
              fa == fb && memcmp(xa, xb, sizeof xa) == 0,
          "caller workspace gives a different run");
    CHECK(gpdm_opt_scg_work(17, xb, &fb, quad_eval, NULL, &q, NULL, &rb, NULL) ==
              GPDM_ERR_INVALID,
          "NULL workspace accepted");
    free(w);
    quad_free(&q);
}

int main(void)
{
    gpdm_opt_params p;
    gpdm_opt_params_init(&p);
    CHECK(p.max_iter == 1000 && p.gtol == 1e-6 && p.sigma0 == 1e-4 && p.beta_init == 1.0,
          "defaults");

    for (int b = 0; b < 2; b++) {
        double b0 = b == 0 ? 1.0 : 1e-15;
        test_quadratic(2, 1, 1, b0);
        test_quadratic(2, 1e4, 2, b0);
        test_quadratic(10, 10, 3, b0);
        test_quadratic(10, 1e4, 4, b0);
        test_quadratic(100, 10, 5, b0);
        test_quadratic(100, 1e4, 6, b0);
    }
    test_rosenbrock(2, 1000);
    test_rosenbrock(10, 5000);
    test_cancel();
    /* two starts whose first curvature-based step lands in x[0] > 2: from x = 0 with Moller's
     * small initial scale, and from far out on the flat side with Netlab's beta = 1 */
    for (int k = 0; k < 2; k++) {
        double b = k == 0 ? 1e-6 : 1.0, x00 = k == 0 ? 0.0 : -30.0;
        test_failing_region(0, "ok", b, x00);
        test_failing_region(1, "rc-1", b, x00);
        test_failing_region(2, "NaN-f", b, x00);
        test_failing_region(3, "Inf-g", b, x00);
        test_failing_region(4, "rc-1+NaN", b, x00);
    }
    test_start_failed();
    test_eval_failed();
    test_rules();
    test_workspace();
    return test_summary();
}
