/* test_objective_threads: the reference objective on two threads (gpdm_obj_work_set_threads,
 * gpdm_objective.h THREADS) against one thread, bit for bit:
 *  (1) L, every gradient component, L alone (no gradient), every term, the jitter, over
 *      shapes N 3..200, S 1 and 3 (2-frame sequences too: no dynamics pair), lambda 0 / 1 /
 *      D/q, the three W modes and held hyperparameters (below 40 dynamics pairs, and at
 *      lambda 0, threads 2 evaluates on one thread: those cases check that fallback); each
 *      case evaluated at two points in turn on one work struct per mode (no state from one
 *      evaluation leaks into the next);
 *  (2) failures: a K_X that cannot be factored (latent values ~1e160: its linear part
 *      overflows, K_Y stays finite) is GPDM_ERR_NUMERIC with the same "objective: K_X: ..."
 *      message as on one thread, and the next good evaluation is again identical; a Y with
 *      an Inf (the reconstruction side's result is not finite) has the same status and
 *      message in both modes; a K_X that needs jitter gets the same jitter and result;
 *  (3) the switch: threads 2 -> 1 -> 2 on one work struct, a zeroed struct, the "ref"
 *      backend's gpdm_obj_backend_set_threads (2, its description says so, same results);
 *  (4) informal timing, 1 vs 2 threads, at N = 64, 130 and 316.
 * BLAS at one thread, as the gpdm command runs it. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cblas.h>

#include "model/backend.h"
#include "model/gpdm_objective.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))

typedef struct tcase {
    const char *name;
    int N, D, q, S;
    int starts[4];
    double lambda; /* < 0: D/q */
    gpdm_obj_wmode wm;
    unsigned fix_a, fix_b;
} tcase;

typedef struct prob {
    gpdm_obj_problem p;
    double *Y, *w, *theta, *theta2;
    gpdm_obj_layout lay;
} prob;

static void prob_make(prob *r, const tcase *c, uint64_t seed)
{
    uint64_t rng = seed;
    memset(r, 0, sizeof *r);
    gpdm_obj_problem *p = &r->p;
    gpdm_obj_problem_defaults(p);
    p->N = c->N, p->D = c->D, p->q = c->q, p->S = c->S, p->starts = c->starts;
    p->lambda = c->lambda < 0 ? (double)c->D / c->q : c->lambda;
    p->w_mode = c->wm, p->fix_a = c->fix_a, p->fix_b = c->fix_b;
    p->ldy = c->N + 1;
    r->Y = calloc((size_t)p->ldy * c->D, sizeof *r->Y);
    r->w = malloc((size_t)c->D * sizeof *r->w);
    double *X = malloc((size_t)c->N * c->q * sizeof *X);
    if (!r->Y || !r->w || !X) abort();
    for (int d = 0; d < c->q; d++) {
        double ph = 3.0 * test_urand(&rng);
        for (int i = 0; i < c->N; i++)
            X[IDX(i, d, c->N)] = sin(0.3 * i * (d + 1) + ph) + 0.2 * test_urand(&rng);
    }
    for (int k = 0; k < c->D; k++) {
        for (int i = 0; i < c->N; i++) {
            double s = 0.0;
            for (int d = 0; d < c->q; d++) s += test_urand(&rng) * X[IDX(i, d, c->N)];
            r->Y[IDX(i, k, p->ldy)] = sin(s + k) + 0.1 * test_urand(&rng);
        }
        r->w[k] = exp(0.4 * test_urand(&rng));
    }
    p->Y = r->Y;
    p->w = r->w;
    double a[4], b[3];
    for (int j = 0; j < 4; j++) a[j] = p->a[j] * exp(0.3 * test_urand(&rng));
    for (int j = 0; j < 3; j++) b[j] = p->b[j] * exp(0.3 * test_urand(&rng));
    gpdm_obj_layout_get(p, &r->lay);
    r->theta = malloc(r->lay.n * sizeof *r->theta);
    r->theta2 = malloc(r->lay.n * sizeof *r->theta2);
    if (!r->theta || !r->theta2 || gpdm_obj_pack(p, X, c->N, a, b, r->w, r->theta, NULL))
        abort();
    for (size_t i = 0; i < r->lay.n; i++) r->theta2[i] = r->theta[i] + 0.05 * test_urand(&rng);
    free(X);
}

static void prob_free(prob *r)
{
    free(r->Y);
    free(r->w);
    free(r->theta);
    free(r->theta2);
}

/* Index of the first differing double of a and b (n), -1 when bit-identical. */
static long first_diff(const double *a, const double *b, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (memcmp(a + i, b + i, sizeof *a)) return (long)i;
    return -1;
}

static int same_bits(double a, double b)
{
    return !memcmp(&a, &b, sizeof a);
}

static int same_terms(const gpdm_obj_terms *a, const gpdm_obj_terms *b)
{
    const double va[] = {a->y_logdet, a->y_trace, a->w_logdet, a->w_prior, a->x_logdet,
                         a->x_trace,  a->x_start, a->hyp_a,    a->hyp_b,   a->constant,
                         a->total,    a->jitter_y, a->jitter_x};
    const double vb[] = {b->y_logdet, b->y_trace, b->w_logdet, b->w_prior, b->x_logdet,
                         b->x_trace,  b->x_start, b->hyp_a,    b->hyp_b,   b->constant,
                         b->total,    b->jitter_y, b->jitter_x};
    return first_diff(va, vb, sizeof va / sizeof va[0]) < 0 && a->Nd == b->Nd;
}

/* (1) one case: one work struct per thread count, two points each, f + gradient, f alone,
 * the terms. */
static void check_case(const tcase *c, uint64_t seed)
{
    prob r;
    prob_make(&r, c, seed);
    gpdm_obj_work w1, w2;
    gpdm_err e1, e2;
    gpdm_err_clear(&e1);
    gpdm_err_clear(&e2);
    if (!CHECK(gpdm_obj_work_init(&w1, &r.p, &e1) == 0 && gpdm_obj_work_init(&w2, &r.p, &e2) == 0,
               "%s: init: %s %s", c->name, e1.msg, e2.msg)) {
        prob_free(&r);
        return;
    }
    CHECK(w1.threads == 1, "%s: default threads %d, not 1", c->name, w1.threads);
    CHECK(gpdm_obj_work_set_threads(&w2, 2) == 2, "%s: set_threads 2", c->name);
    const size_t n = r.lay.n;
    double *g1 = malloc(n * sizeof *g1), *g2 = malloc(n * sizeof *g2);
    if (!g1 || !g2) abort();
    int ok = 1;
    for (int pt = 0; pt < 2; pt++) {
        const double *th = pt ? r.theta2 : r.theta;
        double f1 = NAN, f2 = NAN;
        for (size_t i = 0; i < n; i++) g1[i] = 1.0, g2[i] = -1.0; /* eval must overwrite */
        int s1 = gpdm_obj_eval(&r.p, th, &f1, g1, &w1, &e1);
        int s2 = gpdm_obj_eval(&r.p, th, &f2, g2, &w2, &e2);
        ok &= CHECK(s1 == 0 && s2 == 0, "%s pt %d: status %d / %d: %s | %s", c->name, pt, s1, s2,
                    e1.msg, e2.msg);
        if (s1 || s2) continue;
        long d = first_diff(g1, g2, n);
        ok &= CHECK(same_bits(f1, f2), "%s pt %d: L %.17g (1 thread) != %.17g (2)", c->name, pt,
                    f1, f2);
        ok &= CHECK(d < 0, "%s pt %d: gradient[%ld] %.17g (1 thread) != %.17g (2)", c->name, pt,
                    d, d < 0 ? 0.0 : g1[d], d < 0 ? 0.0 : g2[d]);
        ok &= CHECK(same_bits(w1.jitter_y, w2.jitter_y) && same_bits(w1.jitter_x, w2.jitter_x),
                    "%s pt %d: jitter differs", c->name, pt);
        double gmax = 0.0;
        for (size_t i = 0; i < r.lay.nx; i++) gmax = fmax(gmax, fabs(g2[i]));
        ok &= CHECK(isfinite(f2) && gmax > 0.0 && isfinite(gmax), "%s pt %d: L %g, |dL/dX| %g",
                    c->name, pt, f2, gmax);
        double h1 = NAN, h2 = NAN;
        s1 = gpdm_obj_eval(&r.p, th, &h1, NULL, &w1, &e1);
        s2 = gpdm_obj_eval(&r.p, th, &h2, NULL, &w2, &e2);
        ok &= CHECK(s1 == 0 && s2 == 0 && same_bits(h1, h2) && same_bits(h1, f1),
                    "%s pt %d: L without gradient %.17g / %.17g (with: %.17g)", c->name, pt, h1,
                    h2, f1);
        gpdm_obj_terms t1, t2;
        s1 = gpdm_obj_terms_eval(&r.p, th, &t1, &w1, &e1);
        s2 = gpdm_obj_terms_eval(&r.p, th, &t2, &w2, &e2);
        ok &= CHECK(s1 == 0 && s2 == 0 && same_terms(&t1, &t2) && same_bits(t1.total, f1),
                    "%s pt %d: terms differ", c->name, pt);
    }
    printf("%-44s N %3d D %2d q %d S %d Nd %3d: %s\n", c->name, c->N, c->D, c->q, c->S, w1.Nd,
           ok ? "bit-identical" : "DIFFERENT");
    free(g1);
    free(g2);
    gpdm_obj_work_free(&w1);
    gpdm_obj_work_free(&w2);
    prob_free(&r);
}

static void test_identical(void)
{
    static const tcase cases[] = {
        {"N 3, q 1, lambda 1, W learned", 3, 2, 1, 1, {0}, 1.0, GPDM_OBJ_W_LEARN, 0, 0},
        {"N 4 in two 2-frame sequences (Nd 0)", 4, 3, 1, 2, {0, 2}, 1.0, GPDM_OBJ_W_LEARN, 0, 0},
        {"N 6, S 3 of 2 frames (Nd 0), lambda D/q", 6, 4, 2, 3, {0, 2, 4}, -1, GPDM_OBJ_W_OFF, 0,
         0},
        {"N 17, q 2, lambda 0 (GP-LVM), W off", 17, 5, 2, 1, {0}, 0.0, GPDM_OBJ_W_OFF, 0xF, 0},
        {"N 23, S 3, lambda 0, W learned", 23, 6, 2, 3, {0, 7, 15}, 0.0, GPDM_OBJ_W_LEARN, 0xF,
         0},
        {"N 31, q 3, lambda 1, W fixed", 31, 7, 3, 1, {0}, 1.0, GPDM_OBJ_W_FIXED, 0, 0},
        {"N 40, S 3 (one of 2 frames), lambda D/q", 40, 9, 3, 3, {0, 18, 20}, -1,
         GPDM_OBJ_W_LEARN, 0x5, 0x4},
        {"N 64, q 3, lambda D/q, W learned", 64, 20, 3, 1, {0}, -1, GPDM_OBJ_W_LEARN, 0, 0},
        {"N 97, S 3, lambda 1, W off, b held", 97, 12, 2, 3, {0, 30, 61}, 1.0, GPDM_OBJ_W_OFF, 0,
         0x7},
        {"N 130, q 3, lambda D/q, W learned", 130, 46, 3, 1, {0}, -1, GPDM_OBJ_W_LEARN, 0, 0},
        {"N 200, S 3, q 4, lambda D/q, W fixed", 200, 30, 4, 3, {0, 70, 133}, -1,
         GPDM_OBJ_W_FIXED, 0, 0},
        {"N 200, q 3, lambda 0, W learned", 200, 30, 3, 1, {0}, 0.0, GPDM_OBJ_W_LEARN, 0xF, 0},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) check_case(&cases[i], 11 + i);
}

/* (2) failures and jitter: the same status, message and jitter on both thread counts. */
static void test_failures(void)
{
    static const tcase c = {"failures", 50, 8, 2, 3, {0, 20, 35}, 1.0, GPDM_OBJ_W_LEARN, 0, 0};
    prob r;
    prob_make(&r, &c, 77);
    gpdm_obj_work w1, w2;
    gpdm_err e1, e2;
    gpdm_err_clear(&e1);
    if (gpdm_obj_work_init(&w1, &r.p, &e1) || gpdm_obj_work_init(&w2, &r.p, &e1)) {
        CHECK(0, "failures: init: %s", e1.msg);
        prob_free(&r);
        return;
    }
    gpdm_obj_work_set_threads(&w2, 2);
    const size_t n = r.lay.n;
    double *th = malloc(n * sizeof *th), *g1 = malloc(n * sizeof *g1),
           *g2 = malloc(n * sizeof *g2), f1, f2;
    if (!th || !g1 || !g2) abort();

    /* K_X cannot be factored: u.u' ~ 1e320 overflows to Inf; K_Y's distances give exp(-Inf)
     * = 0, so the reconstruction side succeeds and the dynamics side alone fails */
    memcpy(th, r.theta, n * sizeof *th);
    for (size_t i = 0; i < r.lay.nx; i++) th[i] = 1e160 * (1.0 + (double)i / r.lay.nx);
    for (int grad = 0; grad < 2; grad++) {
        gpdm_err_clear(&e1);
        gpdm_err_clear(&e2);
        int s1 = gpdm_obj_eval(&r.p, th, &f1, grad ? g1 : NULL, &w1, &e1);
        int s2 = gpdm_obj_eval(&r.p, th, &f2, grad ? g2 : NULL, &w2, &e2);
        CHECK(s1 == GPDM_ERR_NUMERIC && s2 == GPDM_ERR_NUMERIC,
              "K_X failure%s: status %d (1 thread) / %d (2)", grad ? " with gradient" : "", s1,
              s2);
        CHECK(e1.code == s1 && e2.code == s2 && !strcmp(e1.msg, e2.msg),
              "K_X failure: messages differ: '%s' / '%s'", e1.msg, e2.msg);
        CHECK(!strncmp(e2.msg, "objective: K_X: ", 16), "K_X failure reported as '%s'", e2.msg);
        s2 = gpdm_obj_eval(&r.p, th, &f2, grad ? g2 : NULL, &w2, NULL);
        CHECK(s2 == GPDM_ERR_NUMERIC, "K_X failure without an error record: status %d", s2);
        if (grad) printf("dynamics side fails: 1 thread '%s', 2 threads '%s'\n", e1.msg, e2.msg);
    }
    /* the next good evaluation after the failure */
    int s1 = gpdm_obj_eval(&r.p, r.theta, &f1, g1, &w1, NULL);
    int s2 = gpdm_obj_eval(&r.p, r.theta, &f2, g2, &w2, NULL);
    CHECK(s1 == 0 && s2 == 0 && same_bits(f1, f2) && first_diff(g1, g2, n) < 0,
          "after a failure: status %d / %d, L %.17g / %.17g", s1, s2, f1, f2);

    /* a non-finite Y: the reconstruction side's values are not finite */
    double saved = r.Y[IDX(5, 2, r.p.ldy)];
    r.Y[IDX(5, 2, r.p.ldy)] = INFINITY;
    gpdm_err_clear(&e1);
    gpdm_err_clear(&e2);
    s1 = gpdm_obj_eval(&r.p, r.theta, &f1, g1, &w1, &e1);
    s2 = gpdm_obj_eval(&r.p, r.theta, &f2, g2, &w2, &e2);
    CHECK(s1 == GPDM_ERR_NUMERIC && s2 == s1 && !strcmp(e1.msg, e2.msg),
          "Inf in Y: status %d / %d, '%s' / '%s'", s1, s2, e1.msg, e2.msg);
    printf("Inf in Y: '%s' on both\n", e2.msg);
    r.Y[IDX(5, 2, r.p.ldy)] = saved;

    /* jitter on K_X: latent values ~1000, a1 = 1e-6, a3 = a4 = 1e6, so K_X is the rank-2q
     * linear part (entries ~1e12) plus 1e-6 on the diagonal: rounding beats the noise */
    memcpy(th, r.theta, n * sizeof *th);
    for (size_t i = 0; i < r.lay.nx; i++) th[i] *= 1000.0;
    th[r.lay.ia[0]] = log(1e-6);
    th[r.lay.ia[2]] = log(1e6);
    th[r.lay.ia[3]] = log(1e6);
    gpdm_err_clear(&e1);
    gpdm_err_clear(&e2);
    s1 = gpdm_obj_eval(&r.p, th, &f1, g1, &w1, &e1);
    s2 = gpdm_obj_eval(&r.p, th, &f2, g2, &w2, &e2);
    CHECK(s1 == s2 && (s1 != 0 || (same_bits(f1, f2) && first_diff(g1, g2, n) < 0)),
          "K_X needing jitter: status %d / %d", s1, s2);
    CHECK(same_bits(w1.jitter_y, w2.jitter_y) && same_bits(w1.jitter_x, w2.jitter_x),
          "K_X needing jitter: jitter %g %g (1 thread) / %g %g (2)", w1.jitter_y, w1.jitter_x,
          w2.jitter_y, w2.jitter_x);
    CHECK(s1 == 0 && w1.jitter_x > 0, "K_X needing jitter: status %d, jitter %g", s1,
          w1.jitter_x);
    printf("K_X needing jitter: status %d, jitter K_Y %g K_X %g on both\n", s2, w2.jitter_y,
           w2.jitter_x);
    free(th);
    free(g1);
    free(g2);
    gpdm_obj_work_free(&w1);
    gpdm_obj_work_free(&w2);
    prob_free(&r);
}

/* (3) switching threads on one work struct and through the backend. */
static void test_switch(void)
{
    static const tcase c = {"switch", 45, 10, 3, 1, {0}, -1, GPDM_OBJ_W_LEARN, 0, 0};
    prob r;
    prob_make(&r, &c, 31);
    gpdm_obj_work z;
    memset(&z, 0, sizeof z);
    CHECK(gpdm_obj_work_set_threads(&z, 2) == 1 && !z.worker,
          "a zeroed work struct started a worker");
    gpdm_obj_work_free(&z);
    gpdm_obj_work w;
    if (!CHECK(gpdm_obj_work_init(&w, &r.p, NULL) == 0, "switch: init")) {
        prob_free(&r);
        return;
    }
    const size_t n = r.lay.n;
    double *g = malloc(n * sizeof *g), *g0 = malloc(n * sizeof *g0), f, f0;
    if (!g || !g0) abort();
    CHECK(gpdm_obj_eval(&r.p, r.theta, &f0, g0, &w, NULL) == 0, "switch: 1 thread");
    static const int seq[] = {2, 2, 1, 2, 5, 0};
    for (int i = 0; i < 6; i++) {
        int want = seq[i] >= 2 ? 2 : 1;
        CHECK(gpdm_obj_work_set_threads(&w, seq[i]) == want && w.threads == want &&
                  (want == 2) == (w.worker != NULL),
              "switch: set_threads(%d) -> %d (worker %p)", seq[i], w.threads, w.worker);
        CHECK(gpdm_obj_eval(&r.p, r.theta, &f, g, &w, NULL) == 0 && same_bits(f, f0) &&
                  first_diff(g, g0, n) < 0,
              "switch: after set_threads(%d) L %.17g, not %.17g", seq[i], f, f0);
    }
    gpdm_obj_work_set_threads(&w, 2);
    gpdm_obj_work_free(&w); /* ends the worker */
    CHECK(!w.worker && w.threads == 0, "work_free left the worker");

    gpdm_obj_backend *b1 = NULL, *b2 = NULL;
    gpdm_err e;
    gpdm_err_clear(&e);
    if (CHECK(gpdm_obj_backend_create("ref", &r.p, NULL, &b1, &e) == 0 &&
                  gpdm_obj_backend_create("ref", &r.p, NULL, &b2, &e) == 0,
              "ref backends: %s", e.msg)) {
        CHECK(gpdm_obj_backend_set_threads(b2, 2) == 2, "ref backend: set_threads(2)");
        CHECK(strstr(gpdm_obj_backend_describe(b2), "2nd thread") &&
                  !strstr(gpdm_obj_backend_describe(b1), "thread"),
              "ref backend descriptions: '%s' / '%s'", gpdm_obj_backend_describe(b1),
              gpdm_obj_backend_describe(b2));
        CHECK(gpdm_obj_backend_eval(b1, r.theta2, &f0, g0, NULL) == 0 &&
                  gpdm_obj_backend_eval(b2, r.theta2, &f, g, NULL) == 0 && same_bits(f, f0) &&
                  first_diff(g, g0, n) < 0,
              "ref backend: 2 threads L %.17g, 1 thread %.17g", f, f0);
        printf("ref backend on 2 threads: %s\n", gpdm_obj_backend_describe(b2));
        CHECK(gpdm_obj_backend_set_threads(b2, 1) == 1, "ref backend: set_threads(1)");
        CHECK(gpdm_obj_backend_set_threads(NULL, 2) == 1, "no backend: set_threads(2)");
    }
    gpdm_obj_backend_free(&b1);
    gpdm_obj_backend_free(&b2);
    free(g);
    free(g0);
    prob_free(&r);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* (4) informal: min over reps of one eval + gradient, 1 and 2 threads, interleaved. */
static void test_timing(void)
{
    static const int Ns[] = {64, 130, 316};
    for (int k = 0; k < 3; k++) {
        tcase c = {"timing", Ns[k], 46, 3, 1, {0}, -1, GPDM_OBJ_W_LEARN, 0, 0};
        prob r;
        prob_make(&r, &c, 5);
        gpdm_obj_work w[2];
        if (!CHECK(gpdm_obj_work_init(&w[0], &r.p, NULL) == 0 &&
                       gpdm_obj_work_init(&w[1], &r.p, NULL) == 0,
                   "timing init")) {
            prob_free(&r);
            return;
        }
        gpdm_obj_work_set_threads(&w[1], 2);
        double *g = malloc(r.lay.n * sizeof *g), f, best[2] = {INFINITY, INFINITY};
        if (!g) abort();
        const int reps = Ns[k] > 200 ? 10 : 40;
        for (int i = 0; i < reps; i++)
            for (int t = 0; t < 2; t++) {
                double t0 = now_s();
                int st = gpdm_obj_eval(&r.p, r.theta, &f, g, &w[t], NULL);
                double dt = now_s() - t0;
                CHECK(st == 0, "timing eval");
                best[t] = fmin(best[t], dt);
            }
        printf("timing N %d D 46 q 3 (informal, shared machine): eval+grad min %.3f ms on 1 "
               "thread, %.3f ms on 2 (%.2fx)\n",
               Ns[k], 1e3 * best[0], 1e3 * best[1], best[0] / best[1]);
        free(g);
        gpdm_obj_work_free(&w[0]);
        gpdm_obj_work_free(&w[1]);
        prob_free(&r);
    }
}

int main(void)
{
    openblas_set_num_threads(1); /* as the gpdm command runs it */
    test_identical();
    test_failures();
    test_switch();
    test_timing();
    return test_summary();
}
