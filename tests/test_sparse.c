/* test_sparse: the sparse (DTC / FITC, tied inducing points) GPDM objective of
 * model/gpdm_sparse.h against the exact one (model/gpdm_objective.h).
 *  (1) M >= N (every frame and every pair an inducing point, Q = K_f): L and every gradient
 *      component equal gpdm_obj_eval's, |gs - ge| <= 1e-9 (|ge| + |g|_inf) and
 *      |Ls - Le| <= 1e-9 |Le|, with no jitter floor, over shapes with S = 1..3 sequences (one
 *      of 2 frames), lambda 1 / balanced / 0, the three W modes, held hyperparameters, DTC
 *      and FITC, M = N and M > N; with the default floor GPDM_SPARSE_JITTER_REL within 1e-6
 *      (the floor changes Q + s I by at most the jitter); the W update and the model RMS too;
 *  (2) central finite differences of the full gradient at M < N on awkward sizes (N = 37,
 *      M = 7, q = 2 and 3, two sequences, DTC and FITC, every W mode, b1 free or held):
 *      |ga - gn| / max(1, |ga|, |gn|) <= 1e-6 per component, gn the 5-point central
 *      difference (truncation O(h^4)) with h = 1e-4 max(1, |theta|);
 *  (3) on a smooth synthetic trajectory (N = 240, three loops) |L_sparse - L_exact| / |L_exact|
 *      falls as M grows (DTC and FITC, printed; docs/sparse.md quotes them), reaching roundoff
 *      at M = N;
 *  (4) the index sets (proportional, even, strictly increasing, deterministic) and bad input:
 *      M < 1, an unknown kind, a jitter floor out of range, a workspace of other sizes, a
 *      non-finite theta, the sparse backend without M - GPDM_ERR_INVALID / _NUMERIC with a
 *      message, never a NaN. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model/backend.h"
#include "model/gpdm_model.h"
#include "model/gpdm_objective.h"
#include "model/gpdm_sparse.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))
#define PI            3.14159265358979323846

/* ---- problems ------------------------------------------------------------------------- */

typedef struct prob {
    int N, D, q, S;
    int starts[8];
    double *Y, *X, *w, *theta;
    gpdm_obj_problem p;
    double a[4], b[3];
} prob;

static void prob_free(prob *t)
{
    free(t->Y);
    free(t->X);
    free(t->w);
    free(t->theta);
    memset(t, 0, sizeof *t);
}

/* X: a loop (cycles turns over the N frames) in R^q plus noise of size jit, or uniform in
 * [-spread, spread] when cycles = 0; Y a random linear map of [X, sin features] plus noise,
 * centred. Problem defaults with the given sequences. */
static void prob_make(prob *t, int N, int D, int q, int S, const int *starts, double cycles,
                      double spread, double jit, uint64_t seed)
{
    memset(t, 0, sizeof *t);
    t->N = N, t->D = D, t->q = q, t->S = S;
    memcpy(t->starts, starts, (size_t)S * sizeof *starts);
    t->Y = malloc((size_t)N * D * sizeof *t->Y);
    t->X = malloc((size_t)N * q * sizeof *t->X);
    t->w = malloc((size_t)D * sizeof *t->w);
    uint64_t s = seed;
    for (int i = 0; i < N; i++) {
        const double ph = 2 * PI * cycles * i / N;
        for (int d = 0; d < q; d++)
            t->X[IDX(i, d, N)] = cycles > 0
                                     ? cos(ph + 2.1 * d) * (1.0 - 0.2 * d) + jit * test_urand(&s)
                                     : spread * test_urand(&s);
    }
    for (int k = 0; k < D; k++) {
        double wc[3], mean = 0;
        for (int c = 0; c < 3; c++)
            wc[c] = test_urand(&s);
        for (int i = 0; i < N; i++) {
            double v = 0;
            for (int d = 0; d < q && d < 3; d++)
                v += wc[d] * t->X[IDX(i, d, N)];
            v += 0.3 * sin((1 + k % 3) * 2 * PI * i / N) + 0.05 * test_urand(&s);
            t->Y[IDX(i, k, N)] = (1 + k % 4) * v;
            mean += t->Y[IDX(i, k, N)];
        }
        for (int i = 0; i < N; i++)
            t->Y[IDX(i, k, N)] -= mean / N;
        t->w[k] = 0.5 + 0.25 * (k % 5) + 0.1 * test_urand(&s);
    }
    gpdm_obj_problem_defaults(&t->p);
    t->p.Y = t->Y;
    t->p.ldy = N;
    t->p.N = N, t->p.D = D, t->p.q = q, t->p.S = S;
    t->p.starts = t->starts;
    const double a[4] = {0.1, 1.0, 0.9, exp(1.0)}, b[3] = {1.0, 1.0, exp(1.0)};
    memcpy(t->a, a, sizeof a);
    memcpy(t->b, b, sizeof b);
}

/* theta for the current problem settings (after lambda, W mode, masks are set). */
static void prob_pack(prob *t)
{
    free(t->theta);
    t->theta = malloc(gpdm_obj_nparams(&t->p) * sizeof *t->theta);
    gpdm_err e = {0};
    int rc = gpdm_obj_pack(&t->p, t->X, t->N, t->a, t->b, t->w, t->theta, &e);
    CHECK(rc == GPDM_OK, "pack: %s", e.msg);
}

static double inf_norm(const double *v, size_t n)
{
    double m = 0;
    for (size_t i = 0; i < n; i++)
        m = fmax(m, fabs(v[i]));
    return m;
}

/* Exact L, gradient (OUT: f, g) at t->theta. */
static int exact_eval(prob *t, double *f, double *g)
{
    gpdm_obj_work w;
    gpdm_err e = {0};
    int rc = gpdm_obj_work_init(&w, &t->p, &e);
    if (!rc) rc = gpdm_obj_eval(&t->p, t->theta, f, g, &w, &e);
    CHECK(rc == GPDM_OK, "exact eval: %s", e.msg);
    gpdm_obj_work_free(&w);
    return rc;
}

static int sparse_eval(prob *t, int M, gpdm_sparse_kind kind, double jrel, double *f, double *g,
                       double *jy, double *jx)
{
    gpdm_sparse_opts o;
    gpdm_sparse_opts_init(&o, M);
    o.kind = kind;
    o.jitter_rel = jrel;
    gpdm_sparse_work w;
    gpdm_err e = {0};
    int rc = gpdm_sparse_work_init(&w, &t->p, &o, &e);
    if (!rc) rc = gpdm_sparse_eval(&t->p, t->theta, f, g, &w, &e);
    CHECK(rc == GPDM_OK, "sparse eval (M %d, %s): %s", M, gpdm_sparse_kind_name(kind), e.msg);
    if (jy) *jy = w.jitter_y;
    if (jx) *jx = w.jitter_x;
    gpdm_sparse_work_free(&w);
    return rc;
}

/* ---- (1) M >= N equals the exact objective --------------------------------------------- */

static void compare_exact(prob *t, int M, gpdm_sparse_kind kind, double jrel, double tol,
                          const char *what)
{
    const size_t n = gpdm_obj_nparams(&t->p);
    double *ge = malloc(n * sizeof *ge), *gs = malloc(n * sizeof *gs);
    double fe = 0, fs = 0, jy = 0, jx = 0;
    if (!exact_eval(t, &fe, ge) && !sparse_eval(t, M, kind, jrel, &fs, gs, &jy, &jx)) {
        const double gn = inf_norm(ge, n);
        double worst = 0;
        size_t wi = 0;
        for (size_t i = 0; i < n; i++) {
            double r = fabs(gs[i] - ge[i]) / (fabs(ge[i]) + gn);
            if (r > worst) worst = r, wi = i;
        }
        const double fr = fabs(fs - fe) / fabs(fe);
        CHECK(fr <= tol, "%s (M %d, %s): L %.17g vs exact %.17g (rel %.2e > %.0e)", what, M,
              gpdm_sparse_kind_name(kind), fs, fe, fr, tol);
        CHECK(worst <= tol, "%s (M %d, %s): gradient %zu: %.17g vs exact %.17g (rel %.2e > %.0e)",
              what, M, gpdm_sparse_kind_name(kind), wi, gs[wi], ge[wi], worst, tol);
        if (jrel == 0) CHECK(jy == 0 && jx == 0, "%s: jitter %g / %g was needed", what, jy, jx);
        printf("  %-40s M %4d %-4s  |dL|/|L| %.1e  grad %.1e\n", what, M,
               gpdm_sparse_kind_name(kind), fr, worst);
    }
    free(ge);
    free(gs);
}

static void test_equal_at_full_m(void)
{
    printf("(1) M >= N against the exact objective\n");
    prob t;
    /* a: one sequence, GPDM, W learned */
    int st1[1] = {0};
    prob_make(&t, 23, 5, 2, 1, st1, 0, 1.6, 0, 11);
    t.p.lambda = 1.0;
    prob_pack(&t);
    compare_exact(&t, 23, GPDM_SPARSE_DTC, 0, 1e-9, "S 1, lambda 1, W learned");
    compare_exact(&t, 23, GPDM_SPARSE_FITC, 0, 1e-9, "S 1, lambda 1, W learned");
    compare_exact(&t, 500, GPDM_SPARSE_DTC, 0, 1e-9, "S 1, lambda 1, M > N");
    compare_exact(&t, 23, GPDM_SPARSE_DTC, -1, 1e-6, "S 1, default jitter floor");
    prob_free(&t);
    /* b: two sequences, balanced, W fixed at non-unit values, b1 free */
    int st2[2] = {0, 14};
    prob_make(&t, 31, 7, 3, 2, st2, 0, 1.8, 0, 12);
    t.p.lambda = 7.0 / 3.0;
    t.p.w_mode = GPDM_OBJ_W_FIXED;
    t.p.w = t.w;
    t.b[1] = 2.0;
    prob_pack(&t);
    compare_exact(&t, 31, GPDM_SPARSE_DTC, 0, 1e-9, "S 2, balanced, W fixed, b1 free");
    compare_exact(&t, 31, GPDM_SPARSE_FITC, 0, 1e-9, "S 2, balanced, W fixed, b1 free");
    compare_exact(&t, 31, GPDM_SPARSE_FITC, -1, 1e-6, "S 2, default jitter floor");
    prob_free(&t);
    /* c: a 2-frame sequence (no pairs of its own), GP-LVM (lambda 0, a held), W off */
    int st3[2] = {0, 17};
    prob_make(&t, 19, 4, 2, 2, st3, 0, 1.5, 0, 13);
    t.p.lambda = 0.0;
    t.p.fix_a = 0xF;
    t.p.w_mode = GPDM_OBJ_W_OFF;
    prob_pack(&t);
    compare_exact(&t, 19, GPDM_SPARSE_DTC, 0, 1e-9, "S 2 (one of 2 frames), lambda 0, W off");
    t.p.lambda = 1.0; /* dynamics on, the 2-frame sequence contributes only start priors */
    t.p.fix_a = 0;
    prob_pack(&t);
    compare_exact(&t, 19, GPDM_SPARSE_FITC, 0, 1e-9, "S 2 (one of 2 frames), lambda 1, W off");
    prob_free(&t);
    /* d: three sequences, held hyperparameters (a1, a3 and b3 held), W learned */
    int st4[3] = {0, 9, 20};
    prob_make(&t, 29, 6, 3, 3, st4, 0, 1.7, 0, 14);
    t.p.lambda = 2.0;
    t.p.fix_a = 0x5;
    t.p.fix_b = 0x4;
    t.p.a[0] = 0.2, t.p.a[2] = 0.7, t.p.b[2] = 5.0;
    t.b[1] = 1.5;
    prob_pack(&t);
    compare_exact(&t, 29, GPDM_SPARSE_DTC, 0, 1e-9, "S 3, a1 a3 b3 held, W learned");
    compare_exact(&t, 29, GPDM_SPARSE_FITC, 0, 1e-9, "S 3, a1 a3 b3 held, W learned");

    /* the closed-form W update and the terms at M = N */
    {
        gpdm_sparse_opts o;
        gpdm_sparse_opts_init(&o, t.N);
        o.jitter_rel = 0;
        gpdm_sparse_work sw;
        gpdm_obj_work ew;
        gpdm_err e = {0};
        double *w1 = malloc((size_t)t.D * sizeof *w1), *w2 = malloc((size_t)t.D * sizeof *w2);
        int rc = gpdm_sparse_work_init(&sw, &t.p, &o, &e);
        if (!rc) rc = gpdm_obj_work_init(&ew, &t.p, &e);
        if (!rc) rc = gpdm_sparse_w_update(&t.p, t.theta, w1, &sw, &e);
        if (!rc) rc = gpdm_obj_w_update(&t.p, t.theta, w2, &ew, &e);
        CHECK(rc == GPDM_OK, "w update: %s", e.msg);
        double werr = 0;
        for (int k = 0; k < t.D && !rc; k++)
            werr = fmax(werr, fabs(w1[k] - w2[k]) / w2[k]);
        CHECK(!rc && werr <= 1e-9, "W update at M = N differs from the exact by %.2e", werr);
        gpdm_obj_terms ts, te;
        rc = gpdm_sparse_terms_eval(&t.p, t.theta, &ts, &sw, &e);
        if (!rc) rc = gpdm_obj_terms_eval(&t.p, t.theta, &te, &ew, &e);
        CHECK(rc == GPDM_OK, "terms: %s", e.msg);
        const double *a = &ts.y_logdet, *b = &te.y_logdet;
        for (int k = 0; k < 11 && !rc; k++) /* y_logdet .. total */
            CHECK_CLOSE(a[k], b[k], 1e-9, 1e-9 * fabs(te.total), "term");
        free(w1);
        free(w2);
        gpdm_sparse_work_free(&sw);
        gpdm_obj_work_free(&ew);
    }
    prob_free(&t);
}

/* The model-level RMS at M = N equals gpdm_model_recon_rms (no jitter needed). */
static void test_model_rms(void)
{
    prob t;
    int st[2] = {0, 12};
    prob_make(&t, 26, 5, 2, 2, st, 0, 1.6, 0, 21);
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_err e = {0};
    int rc = gpdm_model_alloc(&m, t.N, t.D, t.q, t.S, 0, &e);
    CHECK(rc == GPDM_OK, "model alloc: %s", e.msg);
    if (rc) return;
    memcpy(m.X, t.X, (size_t)t.N * t.q * sizeof *m.X);
    memcpy(m.Y, t.Y, (size_t)t.N * t.D * sizeof *m.Y);
    m.starts[0] = 0, m.starts[1] = 12, m.starts[2] = t.N;
    m.lambda = 1.0;
    m.w_mode = GPDM_OBJ_W_LEARN;
    m.fix_b = 1;
    m.kappa2 = GPDM_OBJ_KAPPA2_DEFAULT;
    memcpy(m.a, t.a, sizeof m.a);
    memcpy(m.b, t.b, sizeof m.b);
    m.b[2] = 7.0;
    gpdm_obj_problem p;
    gpdm_model_problem(&m, &p);
    gpdm_sparse_opts o;
    gpdm_sparse_opts_init(&o, t.N);
    o.jitter_rel = 0;
    gpdm_sparse_work w;
    double r1 = -1, r2 = -2, r3 = -3;
    rc = gpdm_sparse_work_init(&w, &p, &o, &e);
    if (!rc) rc = gpdm_sparse_model_rms(&m, &w, &r1, &e);
    if (!rc) rc = gpdm_model_recon_rms(&m, NULL, &r2, &e);
    CHECK(rc == GPDM_OK, "rms: %s", e.msg);
    CHECK_CLOSE(r1, r2, 1e-9, 0, "sparse RMS at M = N vs gpdm_model_recon_rms");
    gpdm_sparse_work_free(&w);
    /* at M < N the sparse predictor fits worse, never better than the data allow */
    o.M = 5;
    rc = gpdm_sparse_work_init(&w, &p, &o, &e);
    if (!rc) rc = gpdm_sparse_model_rms(&m, &w, &r3, &e);
    CHECK(rc == GPDM_OK && r3 > r2 && isfinite(r3), "RMS at M 5 (%g) should exceed exact (%g)", r3,
          r2);
    gpdm_sparse_work_free(&w);
    gpdm_model_free(&m);
    prob_free(&t);
}

/* ---- (2) finite differences at M < N -------------------------------------------------- */

static void fd_check(prob *t, int M, gpdm_sparse_kind kind, const char *what)
{
    const size_t n = gpdm_obj_nparams(&t->p);
    gpdm_sparse_opts o;
    gpdm_sparse_opts_init(&o, M);
    o.kind = kind;
    gpdm_sparse_work w;
    gpdm_err e = {0};
    int rc = gpdm_sparse_work_init(&w, &t->p, &o, &e);
    CHECK(rc == GPDM_OK, "%s: init: %s", what, e.msg);
    if (rc) return;
    double *g = malloc(n * sizeof *g), *th = malloc(n * sizeof *th), f0;
    rc = gpdm_sparse_eval(&t->p, t->theta, &f0, g, &w, &e);
    CHECK(rc == GPDM_OK, "%s: eval: %s", what, e.msg);
    double worst = 0;
    size_t wi = 0;
    int bad = 0;
    for (size_t i = 0; i < n && !rc; i++) {
        memcpy(th, t->theta, n * sizeof *th);
        const double h = 1e-4 * fmax(1.0, fabs(th[i]));
        double fv[4];
        static const double off[4] = {2, 1, -1, -2};
        for (int k = 0; k < 4 && !rc; k++) {
            th[i] = t->theta[i] + off[k] * h;
            rc = gpdm_sparse_eval(&t->p, th, &fv[k], NULL, &w, &e);
        }
        if (rc) break;
        const double gn = (-fv[0] + 8 * fv[1] - 8 * fv[2] + fv[3]) / (12 * h);
        const double r = fabs(g[i] - gn) / fmax(1.0, fmax(fabs(g[i]), fabs(gn)));
        if (r > worst) worst = r, wi = i;
        if (r > 1e-6) bad++;
    }
    CHECK(rc == GPDM_OK, "%s: eval: %s", what, e.msg);
    CHECK(bad == 0, "%s (M %d, %s): %d gradient components off; worst %zu (rel %.2e)", what, M,
          gpdm_sparse_kind_name(kind), bad, wi, worst);
    printf("  %-44s M %2d %-4s  worst rel FD error %.1e (component %zu of %zu)\n", what, M,
           gpdm_sparse_kind_name(kind), worst, wi, n);
    free(g);
    free(th);
    gpdm_sparse_work_free(&w);
}

static void test_fd(void)
{
    printf("(2) finite differences at M < N\n");
    int st[2] = {0, 20};
    for (int q = 2; q <= 3; q++) {
        prob t;
        prob_make(&t, 37, 6, q, 2, st, 2.0, 0, 0.15, 30 + q);
        t.p.lambda = 6.0 / q;
        t.a[1] = 0.8, t.a[3] = 20.0, t.b[1] = 1.7, t.b[2] = 30.0;
        prob_pack(&t);
        char what[96];
        snprintf(what, sizeof what, "N 37, q %d, S 2, balanced, W learned", q);
        fd_check(&t, 7, GPDM_SPARSE_DTC, what);
        fd_check(&t, 7, GPDM_SPARSE_FITC, what);
        /* W fixed at non-unit values, b1 free, lambda 1 */
        t.p.w_mode = GPDM_OBJ_W_FIXED;
        t.p.w = t.w;
        t.p.lambda = 1.0;
        t.b[0] = 1.3;
        prob_pack(&t);
        snprintf(what, sizeof what, "N 37, q %d, S 2, lambda 1, W fixed, b1 free", q);
        fd_check(&t, 7, GPDM_SPARSE_DTC, what);
        fd_check(&t, 11, GPDM_SPARSE_FITC, what);
        /* W off, a2 and b2 held */
        t.p.w_mode = GPDM_OBJ_W_OFF;
        t.p.fix_a = 0x2;
        t.p.fix_b = 0x2;
        t.p.a[1] = 0.6, t.p.b[1] = 2.2;
        prob_pack(&t);
        snprintf(what, sizeof what, "N 37, q %d, S 2, W off, a2 b2 held", q);
        fd_check(&t, 7, GPDM_SPARSE_DTC, what);
        prob_free(&t);
    }
}

/* ---- (3) the error falls as M grows ---------------------------------------------------- */

static void test_error_vs_m(void)
{
    printf("(3) |L_sparse - L_exact| / |L_exact| on a smooth trajectory (N 240, D 12, q 3, "
           "three loops)\n");
    int st[1] = {0};
    prob t;
    prob_make(&t, 240, 12, 3, 1, st, 3.0, 0, 0.02, 40);
    t.p.lambda = 4.0; /* balanced */
    t.b[1] = 2.0, t.b[2] = 50.0, t.a[3] = 50.0;
    prob_pack(&t);
    double fe;
    if (exact_eval(&t, &fe, NULL)) return;
    static const int Ms[] = {10, 20, 40, 80, 160, 240};
    enum { NM = sizeof Ms / sizeof Ms[0] };
    for (int kind = 0; kind < 2; kind++) {
        double err[NM];
        printf("  %-4s", gpdm_sparse_kind_name((gpdm_sparse_kind)kind));
        for (int k = 0; k < NM; k++) {
            double fs = NAN;
            sparse_eval(&t, Ms[k], (gpdm_sparse_kind)kind, -1, &fs, NULL, NULL, NULL);
            err[k] = fabs(fs - fe) / fabs(fe);
            printf("  M %3d: %.2e", Ms[k], err[k]);
        }
        printf("   (L_exact %.6g)\n", fe);
        for (int k = 1; k < NM - 1; k++)
            CHECK(err[k] < err[k - 1], "%s: error at M %d (%.2e) not below M %d (%.2e)",
                  gpdm_sparse_kind_name((gpdm_sparse_kind)kind), Ms[k], err[k], Ms[k - 1],
                  err[k - 1]);
        CHECK(err[0] > 1e-3, "M 10 should be a visible approximation (%.2e)", err[0]);
        CHECK(err[NM - 1] < 1e-6, "M = N should be the exact L to the jitter (%.2e)", err[NM - 1]);
    }
    prob_free(&t);
}

/* ---- (4) index sets, backend, bad input ------------------------------------------------ */

static void test_index_sets(void)
{
    gpdm_obj_problem p;
    gpdm_obj_problem_defaults(&p);
    int st[3] = {0, 10, 40};
    p.N = 100, p.D = 2, p.q = 2, p.S = 3, p.starts = st;
    int I[100], J[100], I2[100];
    for (int M = 1; M <= 100; M++) {
        gpdm_sparse_index_sets(&p, M, I, J);
        gpdm_sparse_index_sets(&p, M, I2, NULL);
        int ok = !memcmp(I, I2, (size_t)M * sizeof *I);
        for (int j = 1; j < M; j++)
            ok &= I[j] > I[j - 1];
        ok &= I[0] >= 0 && I[M - 1] < 100;
        const int mx = M < 94 ? M : 94; /* N_d = 100 - 6 */
        for (int j = 1; j < mx; j++)
            ok &= J[j] > J[j - 1];
        ok &= J[0] >= 0 && J[mx - 1] < 94;
        /* shares: sequence lengths 10, 30, 60 -> within one of M * len / N */
        int c[3] = {0, 0, 0};
        for (int j = 0; j < M; j++)
            c[I[j] < 10 ? 0 : I[j] < 40 ? 1 : 2]++;
        const int len[3] = {10, 30, 60};
        for (int s = 0; s < 3; s++)
            ok &= abs(c[s] * 100 - M * len[s]) < 100;
        CHECK(ok, "index sets for M = %d: not increasing / not proportional / not deterministic",
              M);
    }
    gpdm_sparse_index_sets(&p, 100, I, J);
    int id = 1;
    for (int j = 0; j < 100; j++)
        id &= I[j] == j;
    for (int j = 0; j < 94; j++)
        id &= J[j] == j;
    CHECK(id, "M = N must take every frame and every pair");
    gpdm_sparse_index_sets(&p, 4, I, NULL);
    CHECK(I[0] == 5 && I[1] == 25 && I[2] == 55 && I[3] == 85,
          "M = 4 over lengths 10/30/60: %d %d %d %d (want 5 25 55 85)", I[0], I[1], I[2], I[3]);
}

static void expect_err(int rc, int want, const gpdm_err *e, const char *needle, const char *what)
{
    CHECK(rc == want, "%s: status %d, want %d", what, rc, want);
    CHECK(e->msg[0] && strstr(e->msg, needle), "%s: message '%s' lacks '%s'", what, e->msg, needle);
}

static void test_bad_input(void)
{
    prob t;
    int st[2] = {0, 20};
    prob_make(&t, 37, 4, 2, 2, st, 2.0, 0, 0.1, 50);
    prob_pack(&t);
    gpdm_sparse_opts o;
    gpdm_sparse_work w;
    gpdm_err e = {0};
    gpdm_sparse_opts_init(&o, 0);
    expect_err(gpdm_sparse_work_init(&w, &t.p, &o, &e), GPDM_ERR_INVALID, &e, "M = 0", "M 0");
    CHECK(w.mem == NULL, "failed init must leave the work freed");
    gpdm_err_clear(&e);
    gpdm_sparse_opts_init(&o, -3);
    expect_err(gpdm_sparse_work_init(&w, &t.p, &o, &e), GPDM_ERR_INVALID, &e, "M = -3", "M -3");
    gpdm_err_clear(&e);
    gpdm_sparse_opts_init(&o, 5);
    o.kind = (gpdm_sparse_kind)7;
    expect_err(gpdm_sparse_work_init(&w, &t.p, &o, &e), GPDM_ERR_INVALID, &e, "kind", "kind 7");
    gpdm_err_clear(&e);
    gpdm_sparse_opts_init(&o, 5);
    o.jitter_rel = 0.5;
    expect_err(gpdm_sparse_work_init(&w, &t.p, &o, &e), GPDM_ERR_INVALID, &e, "jitter",
               "jitter 0.5");
    gpdm_err_clear(&e);
    expect_err(gpdm_sparse_opts_check(NULL, &e), GPDM_ERR_INVALID, &e, "no options", "NULL opts");
    gpdm_sparse_kind k;
    CHECK(gpdm_sparse_kind_parse("fitc", &k) && k == GPDM_SPARSE_FITC &&
              gpdm_sparse_kind_parse("dtc", &k) && k == GPDM_SPARSE_DTC &&
              !gpdm_sparse_kind_parse("vfe", &k),
          "kind names");
    /* a bad problem */
    gpdm_err_clear(&e);
    gpdm_obj_problem bp = t.p;
    bp.S = 0;
    gpdm_sparse_opts_init(&o, 5);
    expect_err(gpdm_sparse_work_init(&w, &bp, &o, &e), GPDM_ERR_INVALID, &e, "sequences", "S 0");
    /* a workspace of other sizes / sequences */
    gpdm_err_clear(&e);
    int rc = gpdm_sparse_work_init(&w, &t.p, &o, &e);
    CHECK(rc == GPDM_OK, "init: %s", e.msg);
    double f = NAN;
    bp = t.p;
    int st2[2] = {0, 21};
    bp.starts = st2;
    expect_err(gpdm_sparse_eval(&bp, t.theta, &f, NULL, &w, &e), GPDM_ERR_INVALID, &e, "workspace",
               "other sequences");
    gpdm_err_clear(&e);
    bp = t.p;
    bp.N = 36;
    bp.starts = st;
    expect_err(gpdm_sparse_eval(&bp, t.theta, &f, NULL, &w, &e), GPDM_ERR_INVALID, &e, "workspace",
               "other N");
    /* non-finite theta */
    gpdm_err_clear(&e);
    const double keep = t.theta[3];
    t.theta[3] = NAN;
    expect_err(gpdm_sparse_eval(&t.p, t.theta, &f, NULL, &w, &e), GPDM_ERR_NUMERIC, &e,
               "non-finite", "NaN theta");
    t.theta[3] = keep;
    gpdm_err_clear(&e);
    expect_err(gpdm_sparse_eval(&t.p, NULL, &f, NULL, &w, &e), GPDM_ERR_INVALID, &e, "parameter",
               "NULL theta");
    gpdm_sparse_work_free(&w);
    gpdm_sparse_work_free(&w); /* idempotent */

    /* the backend: needs M; agrees with gpdm_sparse_eval */
    gpdm_obj_backend *b = NULL;
    gpdm_backend_opts bo = {NULL, 0, 0, 0};
    gpdm_err_clear(&e);
    expect_err(gpdm_obj_backend_create("sparse", &t.p, &bo, &b, &e), GPDM_ERR_INVALID, &e,
               "inducing", "sparse backend without M");
    CHECK(b == NULL, "failed backend create leaves NULL");
    gpdm_err_clear(&e);
    expect_err(gpdm_obj_backend_create("sparse", &t.p, NULL, &b, &e), GPDM_ERR_INVALID, &e,
               "inducing", "sparse backend without opts");
    for (int fitc = 0; fitc < 2; fitc++) {
        const size_t n = gpdm_obj_nparams(&t.p);
        double *g1 = malloc(n * sizeof *g1), *g2 = malloc(n * sizeof *g2), f1 = 0, f2 = 0;
        bo.inducing = 9;
        gpdm_err_clear(&e);
        rc = gpdm_obj_backend_create(fitc ? "sparse-fitc" : "sparse", &t.p, &bo, &b, &e);
        CHECK(rc == GPDM_OK, "backend create: %s", e.msg);
        if (!rc) rc = gpdm_obj_backend_eval(b, t.theta, &f1, g1, &e);
        if (!rc)
            rc = sparse_eval(&t, 9, fitc ? GPDM_SPARSE_FITC : GPDM_SPARSE_DTC, -1, &f2, g2, NULL,
                             NULL);
        CHECK(rc == GPDM_OK && f1 == f2 && !memcmp(g1, g2, n * sizeof *g1),
              "backend %s differs from gpdm_sparse_eval", fitc ? "sparse-fitc" : "sparse");
        if (b)
            CHECK(!strcmp(gpdm_obj_backend_name(b), fitc ? "sparse-fitc" : "sparse") &&
                      strstr(gpdm_obj_backend_describe(b), "M = 9"),
                  "backend name / description: %s / %s", gpdm_obj_backend_name(b),
                  gpdm_obj_backend_describe(b));
        gpdm_obj_backend_free(&b);
        free(g1);
        free(g2);
    }
    prob_free(&t);
}

int main(void)
{
    test_equal_at_full_m();
    test_model_rms();
    test_fd();
    test_error_vs_m();
    test_index_sets();
    test_bad_input();
    return test_summary();
}
