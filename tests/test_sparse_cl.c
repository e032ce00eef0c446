/* test_sparse_cl: the OpenCL form of the sparse objective ("sparse-cl", "sparse-fitc-cl",
 * cl/backend_sparse_cl.c) against the reference sparse backends ("sparse", "sparse-fitc",
 * gpdm_sparse_eval) on seeded random problems: L and every gradient component.
 *
 * Sizes: N in {3, 5, 7, 13, 37, 203} (odd; 203 spans several row blocks of 8, column blocks of
 * 4 and GEMM tiles of 16), D in {1, 4, 9}, q in {1, 2, 3}, 1 and 3 sequences (3 with a
 * 2-frame sequence, so one sequence has no pairs; N 7 with 3 sequences: N_d = 1); M = 1, 2,
 * 3, about N/2, N - 1, N and N + 4 (M > N: every frame and pair an inducing point), DTC and
 * FITC; both forms of the backend (GPDM_CL_OBJ_FORM cpu: double8 row blocks and gemm.cl's
 * v8, v8tn, p8 kernels; wg: one row per work-item and gpdm_gemm_batched), whatever the device. Per
 * case one reference and one OpenCL backend are created and evaluated under several modes
 * by editing the borrowed problem between evaluations (lambda 1 / D/q / 0 x W learned /
 * fixed / off x nothing / a1 a2 a4 / b1 b3 held; all 27 at N 37, a rotating 4 elsewhere),
 * with ln b3 outside the clamp range in some.
 *
 * Tolerances (fp64; the two paths differ only in summation order, exp and the substitution
 * order of the triangular solves): |L_cl - L_ref| <= 1e-12 |L_ref|; every gradient component
 * |g_cl - g_ref| <= 1e-9 (|g_ref| + 1e-2 |g_ref|_inf) - roundoff of the largest terms,
 * amplified by K_mm's conditioning, reaches the small components (their values come out of
 * cancelling sums of the large ones). Where K_mm is ill-conditioned (near-coincident
 * inducing inputs: q = 1 with M near N) the reference itself moves by more than that when X
 * is nudged by 4 ulp; such a comparison passes when the errors of L and of the gradient
 * (inf-norm) are within 10 times the largest such move over 3 nudges (within_noise), and is
 * counted and printed. Measured worst cases are printed at the end.
 * Exact checks: a canary after the gradient stays untouched; a second evaluation is
 * bit-identical (no atomics, fixed reduction orders); f without the gradient equals f with
 * it; clamped hyperparameters get an exact 0 in both; the jitter reported is the
 * reference's.
 * The check can fail: at a theta with one coordinate of X moved by 1e-6 the OpenCL L and
 * gradient are compared with the reference at the unmoved theta and must differ by more
 * than the tolerances and by more than 10 times the reference's noise. Errors: a bad device spec
 * (GPDM_ERR_NO_OPENCL), M = 0, a problem of other sequences, a NaN theta (one line each, no backend
 * or no result). Exit 77 (skip) without an OpenCL fp64 device. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model/backend.h"
#include "model/gpdm_objective.h"
#include "test_util.h"

#define TOL_F   1e-12
#define TOL_G   1e-9
#define G_FLOOR 1e-2
#define NCANARY 5
static const double CANARY = -1234.5678e300;

/* ---- problems ------------------------------------------------------------------------- */

typedef struct tcase {
    int N, D, q, S, M, fitc;
} tcase;

typedef struct tprob {
    tcase c;
    int starts[3];
    double *Y, *w;
    gpdm_obj_problem p;
} tprob;

/* Y: N x D with ld N + 1 (a padded row, as a caller's Y may have), uniform in [-1.4, 1.4];
 * w around 1; with 3 sequences the middle one has 2 frames. */
static int tprob_init(tprob *t, tcase c, uint64_t *rng)
{
    memset(t, 0, sizeof *t);
    t->c = c;
    const int ld = c.N + 1;
    t->Y = malloc(sizeof(double) * (size_t)ld * (size_t)c.D);
    t->w = malloc(sizeof(double) * (size_t)c.D);
    if (!t->Y || !t->w) return -1;
    for (size_t k = 0; k < (size_t)ld * (size_t)c.D; k++)
        t->Y[k] = 1.4 * test_urand(rng);
    for (int k = 0; k < c.D; k++)
        t->w[k] = 1.0 + 0.5 * test_urand(rng);
    if (c.S == 3) {
        t->starts[1] = (c.N - 2) / 2;
        t->starts[2] = t->starts[1] + 2;
    }
    gpdm_obj_problem_defaults(&t->p);
    t->p.Y = t->Y, t->p.ldy = ld, t->p.starts = t->starts;
    t->p.N = c.N, t->p.D = c.D, t->p.q = c.q, t->p.S = c.S;
    return 0;
}

static void tprob_free(tprob *t)
{
    free(t->Y);
    free(t->w);
    memset(t, 0, sizeof *t);
}

/* The 27 modes: lambda (mode % 3), W ((mode / 3) % 3), held hyperparameters (mode / 9). */
static const char *const LAMBDA_NAME[3] = {"1", "D/q", "0"};
static const char *const W_NAME[3] = {"learn", "fixed", "off"};
static const char *const HELD_NAME[3] = {"none", "a124", "b13"};
static const gpdm_obj_wmode W_MODE[3] = {GPDM_OBJ_W_LEARN, GPDM_OBJ_W_FIXED, GPDM_OBJ_W_OFF};
static const unsigned HELD_A[3] = {0x0, 0xB, 0x0}, HELD_B[3] = {0x0, 0x0, 0x5};
static const double A_HELD[4] = {0.3, 1.2, 0.6, 8.0}, B_HELD[3] = {1.1, 1.4, 25.0};

/* The problem in mode `mode`, its held values within 20 % of A_HELD, B_HELD at random. */
static void tprob_mode(tprob *t, int mode, uint64_t *rng)
{
    gpdm_obj_problem *p = &t->p;
    const double lambdas[3] = {1.0, (double)t->c.D / t->c.q, 0.0};
    p->lambda = lambdas[mode % 3];
    p->w_mode = W_MODE[(mode / 3) % 3];
    p->w = t->w;
    p->fix_a = HELD_A[mode / 9];
    p->fix_b = HELD_B[mode / 9];
    for (int j = 0; j < 7; j++) {
        double *v = j < 4 ? &p->a[j] : &p->b[j - 4];
        *v = (j < 4 ? A_HELD[j] : B_HELD[j - 4]) * (1.0 + 0.2 * test_urand(rng));
    }
}

/* theta for the problem's current layout: X uniform in [-1.5, 1.5], the free hyperparameters
 * around a = (0.2, 1.3, 0.7, 6), b = (1, 1.6, 30), ln w near 0; clamp: ln b3 = -16 (below
 * the clamp, so its gradient is an exact 0) where b3 is free. theta has nx + 1 extra slot. */
static double *make_theta(const gpdm_obj_problem *p, int clamp, uint64_t *rng)
{
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    double *th = malloc(sizeof(double) * lay.n);
    if (!th) return NULL;
    for (size_t k = 0; k < lay.nx; k++)
        th[k] = 1.5 * test_urand(rng);
    const double a[4] = {0.2, 1.3, 0.7, 6.0}, b[3] = {1.0, 1.6, 30.0};
    for (int j = 0; j < 4; j++)
        if (lay.ia[j] >= 0) th[lay.ia[j]] = log(a[j]) + 0.2 * test_urand(rng);
    for (int j = 0; j < 3; j++)
        if (lay.ib[j] >= 0) th[lay.ib[j]] = log(b[j]) + 0.2 * test_urand(rng);
    for (long k = 0; lay.iw >= 0 && k < p->D; k++)
        th[lay.iw + k] = 0.3 * test_urand(rng);
    if (clamp && lay.ib[2] >= 0) th[lay.ib[2]] = -16.0;
    return th;
}

/* ---- comparison ----------------------------------------------------------------------- */

static double worst_f, worst_g, worst_noise; /* the last: error / the reference's noise */
static int nevals, nnoisy;

typedef struct cmp {
    double ef, eg; /* relative error of L; largest error / allowance over the gradient */
    size_t ig;     /* its component */
    double einf;   /* max_k |g_cl - g_ref| */
} cmp;

/* f and gradient of b at theta into *f, g (n + NCANARY long: the canary tail is written
 * here and checked by the caller). */
static int eval(gpdm_obj_backend *b, const double *theta, size_t n, double *f, double *g,
                const char *what)
{
    for (int k = 0; k < NCANARY; k++)
        g[n + k] = CANARY;
    gpdm_err e = {0};
    int st = gpdm_obj_backend_eval(b, theta, f, g, &e);
    CHECK(st == GPDM_OK, "%s: %s eval: %s (%s)", what, gpdm_obj_backend_name(b), gpdm_strerror(st),
          e.msg);
    return st;
}

static cmp compare(double fr, const double *gr, double fc, const double *gc, size_t n)
{
    cmp c = {fabs(fc - fr) / fabs(fr), 0, 0, 0};
    double gmax = 0;
    for (size_t k = 0; k < n; k++)
        gmax = fmax(gmax, fabs(gr[k]));
    for (size_t k = 0; k < n; k++) {
        const double e = fabs(gc[k] - gr[k]), allow = TOL_G * (fabs(gr[k]) + G_FLOOR * gmax);
        const double r = e / (allow > 0 ? allow : 1e-300);
        if (r > c.eg) c.eg = r, c.ig = k;
        c.einf = fmax(c.einf, e);
    }
    return c;
}

/* Where the plain tolerances fail: the reference's own roundoff noise at theta, the largest
 * change of |L'/L - 1| and of |g' - g|_inf over NOISE_SAMPLES thetas' with every coordinate
 * of X scaled by 1 +- 2^-50 (4 ulp, random signs). Returns 1 when c is within NOISE_K times
 * it (the ratio into *ratio): where K_mm is ill-conditioned (near-coincident inducing
 * inputs) roundoff of that size is inherent, and the two paths make roundoff of the same
 * size (measured: at most 1.9 times it). */
#define NOISE_SAMPLES 3
#define NOISE_K       10.0
static int within_noise(gpdm_obj_backend *ref, const double *theta, const gpdm_obj_layout *lay,
                        double fr, const double *gr, const cmp *c, double *ratio)
{
    static uint64_t rng = 99;
    const size_t n = lay->n;
    double *th = malloc(sizeof(double) * n), *g = malloc(sizeof(double) * (n + NCANARY));
    double nf = 0, ng = 0, f = 0;
    if (!th || !g) exit(1);
    for (int r = 0; r < NOISE_SAMPLES; r++) {
        memcpy(th, theta, n * sizeof *th);
        for (size_t k = 0; k < lay->nx; k++)
            th[k] *= 1.0 + (test_urand(&rng) < 0 ? -1 : 1) * 0x1p-50;
        if (eval(ref, th, n, &f, g, "noise")) break;
        nf = fmax(nf, fabs(f - fr) / fabs(fr));
        for (size_t k = 0; k < n; k++)
            ng = fmax(ng, fabs(g[k] - gr[k]));
    }
    free(th);
    free(g);
    *ratio = fmax(c->ef > TOL_F ? c->ef / nf : 0, c->eg > 1.0 ? c->einf / ng : 0);
    return *ratio <= NOISE_K;
}

/* One theta: both backends, the tolerances, the exact checks; the comparison into *out. */
static void check_theta(gpdm_obj_backend *ref, gpdm_obj_backend *cl, const gpdm_obj_problem *p,
                        const double *theta, const char *what, cmp *out)
{
    gpdm_obj_layout lay;
    gpdm_obj_layout_get(p, &lay);
    const size_t n = lay.n;
    double *gr = malloc(sizeof(double) * (n + NCANARY)),
           *gc = malloc(sizeof(double) * (n + NCANARY));
    double *g2 = malloc(sizeof(double) * (n + NCANARY));
    if (!gr || !gc || !g2) exit(1);
    double fr = 0, fc = 0, f2 = 0, f0 = 0;
    if (eval(ref, theta, n, &fr, gr, what) || eval(cl, theta, n, &fc, gc, what)) goto done;
    nevals++;
    const cmp c = compare(fr, gr, fc, gc, n);
    if (c.ef <= TOL_F && c.eg <= 1.0) {
        out->ef = fmax(out->ef, c.ef);
        out->eg = fmax(out->eg, c.eg);
    } else {
        double r = 0;
        const int ok = within_noise(ref, theta, &lay, fr, gr, &c, &r);
        CHECK(ok,
              "%s: L ref %.17g cl %.17g (rel %.2e), gradient %zu (nx %zu) ref %.17g cl %.17g "
              "(%.2f x the allowance): %.1f x the reference's own roundoff noise",
              what, fr, fc, c.ef, c.ig, lay.nx, gr[c.ig], gc[c.ig], c.eg, r);
        printf(
            "    conditioning-limited: %s: |dL|/|L| %.1e, gradient %.1f x the allowance = %.2f x "
            "the reference's noise\n",
            what, c.ef, c.eg, r);
        nnoisy++;
        worst_noise = fmax(worst_noise, r);
    }
    int tail = 0;
    for (int k = 0; k < NCANARY; k++)
        tail += gc[n + k] != CANARY;
    CHECK(tail == 0, "%s: %d canary doubles after the gradient overwritten", what, tail);
    for (int j = 0; j < 3; j++)
        if (lay.ib[j] >= 0 && theta[lay.ib[j]] < -13.9)
            CHECK(gc[lay.ib[j]] == 0.0 && gr[lay.ib[j]] == 0.0, "%s: clamped b%d: %g / %g", what,
                  j + 1, gc[lay.ib[j]], gr[lay.ib[j]]);
    if (!eval(cl, theta, n, &f2, g2, what))
        CHECK(f2 == fc && !memcmp(g2, gc, n * sizeof *gc), "%s: second evaluation differs", what);
    gpdm_err e = {0};
    CHECK(gpdm_obj_backend_eval(cl, theta, &f0, NULL, &e) == GPDM_OK && f0 == fc,
          "%s: f without the gradient %.17g, with %.17g (%s)", what, f0, fc, e.msg);
    double jr[2], jc[2];
    gpdm_obj_backend_jitter(ref, &jr[0], &jr[1]);
    gpdm_obj_backend_jitter(cl, &jc[0], &jc[1]);
    CHECK(jr[0] == jc[0] && jr[1] == jc[1], "%s: jitter ref %g/%g cl %g/%g", what, jr[0], jr[1],
          jc[0], jc[1]);
done:
    free(gr);
    free(gc);
    free(g2);
}

/* The backends of case c ("sparse[-fitc]" and "sparse[-fitc]-cl") over t's problem. */
static int make_pair(tprob *t, gpdm_obj_backend **ref, gpdm_obj_backend **cl)
{
    gpdm_backend_opts o = {NULL, 0, t->c.M, 0};
    gpdm_err e = {0};
    const char *rn = t->c.fitc ? "sparse-fitc" : "sparse",
               *cn = t->c.fitc ? "sparse-fitc-cl" : "sparse-cl";
    int st = gpdm_obj_backend_create(rn, &t->p, &o, ref, &e);
    if (!st) st = gpdm_obj_backend_create(cn, &t->p, &o, cl, &e);
    CHECK(st == GPDM_OK, "create N %d D %d q %d S %d M %d %s: %s", t->c.N, t->c.D, t->c.q, t->c.S,
          t->c.M, cn, e.msg);
    return st;
}

static void run_case(tcase c, int all_modes, uint64_t *rng)
{
    static int rot;
    tprob t;
    if (tprob_init(&t, c, rng)) exit(1);
    tprob_mode(&t, 0, rng);
    gpdm_obj_backend *ref = NULL, *cl = NULL;
    cmp worst = {0, 0, 0, 0};
    if (!make_pair(&t, &ref, &cl)) {
        const int nm = all_modes ? 27 : 4;
        for (int i = 0; i < nm; i++) {
            const int mode = all_modes ? i : (7 * (i + rot) + i) % 27;
            tprob_mode(&t, mode, rng);
            for (int clamp = 0; clamp < 1 + (i % 3 == 0); clamp++) {
                double *theta = make_theta(&t.p, clamp, rng);
                if (!theta) exit(1);
                char what[160];
                snprintf(what, sizeof what, "N %d D %d q %d S %d M %d %s lambda %s W %s held %s%s",
                         c.N, c.D, c.q, c.S, c.M, c.fitc ? "fitc" : "dtc", LAMBDA_NAME[mode % 3],
                         W_NAME[(mode / 3) % 3], HELD_NAME[mode / 9], clamp ? " clamped" : "");
                check_theta(ref, cl, &t.p, theta, what, &worst);
                free(theta);
            }
        }
        rot++;
    }
    printf("  N %3d D %d q %d S %d M %3d %-4s  |dL|/|L| <= %.1e  grad err/allowed <= %.3f\n", c.N,
           c.D, c.q, c.S, c.M, c.fitc ? "fitc" : "dtc", worst.ef, worst.eg);
    worst_f = fmax(worst_f, worst.ef);
    worst_g = fmax(worst_g, worst.eg);
    gpdm_obj_backend_free(&ref);
    gpdm_obj_backend_free(&cl);
    gpdm_obj_backend_free(&cl); /* idempotent */
    tprob_free(&t);
}

/* ---- the check can fail; errors --------------------------------------------------------- */

/* With x_1 moved by 1e-6 the OpenCL L and gradient must be outside the tolerances of the
 * reference's at the unmoved theta (else the comparison above could not see an error of
 * that size). */
static void test_sensitivity(uint64_t *rng)
{
    tprob t;
    if (tprob_init(&t, (tcase){37, 4, 2, 1, 11, 0}, rng)) exit(1);
    tprob_mode(&t, 0, rng);
    gpdm_obj_backend *ref = NULL, *cl = NULL;
    double *theta = make_theta(&t.p, 0, rng);
    const size_t n = gpdm_obj_nparams(&t.p);
    double *gr = malloc(sizeof(double) * (n + NCANARY)),
           *gc = malloc(sizeof(double) * (n + NCANARY));
    if (!theta || !gr || !gc) exit(1);
    double fr = 0, fc = 0;
    if (!make_pair(&t, &ref, &cl) && !eval(ref, theta, n, &fr, gr, "sensitivity")) {
        theta[0] += 1e-6;
        if (!eval(cl, theta, n, &fc, gc, "sensitivity")) {
            const cmp c = compare(fr, gr, fc, gc, n);
            gpdm_obj_layout lay;
            gpdm_obj_layout_get(&t.p, &lay);
            theta[0] -= 1e-6;
            double r = 0;
            const int hidden = within_noise(ref, theta, &lay, fr, gr, &c, &r);
            CHECK(c.ef > TOL_F && c.eg > 1.0 && !hidden,
                  "a moved theta passes: |dL|/|L| %.2e (tolerance %.0e), grad %.2f x allowance, "
                  "%.1f x the noise",
                  c.ef, TOL_F, c.eg, r);
            printf("x_1 + 1e-6 against the unmoved reference: |dL|/|L| %.1e (%.0fx the tolerance), "
                   "gradient %.0fx the allowance, %.0fx the reference's noise\n",
                   c.ef, c.ef / TOL_F, c.eg, r);
        }
    }
    free(theta);
    free(gr);
    free(gc);
    gpdm_obj_backend_free(&ref);
    gpdm_obj_backend_free(&cl);
    tprob_free(&t);
}

static void test_errors(uint64_t *rng)
{
    tprob t;
    if (tprob_init(&t, (tcase){13, 4, 2, 3, 5, 0}, rng)) exit(1);
    tprob_mode(&t, 0, rng);
    gpdm_err e = {0};
    gpdm_obj_backend *b = (gpdm_obj_backend *)&e; /* must come back NULL */
    gpdm_backend_opts o = {"no-such-device-zz9", 0, 5, 0};
    int st = gpdm_obj_backend_create("sparse-cl", &t.p, &o, &b, &e);
    CHECK(st == GPDM_ERR_NO_OPENCL && !b && e.msg[0], "bad device: %d (%s)", st, e.msg);
    printf("bad device spec -> %s\n", e.msg);
    gpdm_err_clear(&e);
    o.device = NULL;
    o.inducing = 0;
    st = gpdm_obj_backend_create("sparse-fitc-cl", &t.p, &o, &b, &e);
    CHECK(st == GPDM_ERR_INVALID && !b && strstr(e.msg, "inducing"), "M 0: %d (%s)", st, e.msg);
    printf("M = 0 -> %s\n", e.msg);
    gpdm_err_clear(&e);
    o.inducing = 5;
    st = gpdm_obj_backend_create("sparse-cl", &t.p, &o, &b, &e);
    if (CHECK(st == GPDM_OK, "create: %s", e.msg)) {
        CHECK(!strcmp(gpdm_obj_backend_name(b), "sparse-cl"), "name %s", gpdm_obj_backend_name(b));
        printf("describe: %s\n", gpdm_obj_backend_describe(b));
        double *theta = make_theta(&t.p, 0, rng), f = 0;
        double *g = malloc(sizeof(double) * gpdm_obj_nparams(&t.p));
        if (!theta || !g) exit(1);
        theta[2] = NAN;
        st = gpdm_obj_backend_eval(b, theta, &f, g, &e);
        CHECK(st == GPDM_ERR_NUMERIC && strstr(e.msg, "non-finite"), "NaN theta: %d (%s)", st,
              e.msg);
        theta[2] = 0.5;
        gpdm_err_clear(&e);
        t.starts[2]++; /* other sequences than the backend was built for */
        st = gpdm_obj_backend_eval(b, theta, &f, g, &e);
        CHECK(st == GPDM_ERR_INVALID && strstr(e.msg, "sequences"), "moved sequence: %d (%s)", st,
              e.msg);
        printf("other sequences -> %s\n", e.msg);
        t.starts[2]--;
        gpdm_err_clear(&e);
        CHECK(gpdm_obj_backend_eval(b, theta, &f, g, &e) == GPDM_OK && isfinite(f),
              "the restored problem evaluates: %s", e.msg);
        free(theta);
        free(g);
    }
    gpdm_obj_backend_free(&b);
    tprob_free(&t);
}

/* 77 (after a SKIP line) when no OpenCL fp64 device can run the backend, 0 when one can,
 * 1 on any other failure. */
static int device_status(void)
{
    uint64_t rng = 5;
    tprob t;
    gpdm_obj_backend *b = NULL;
    gpdm_err e = {0};
    const gpdm_backend_opts o = {NULL, 0, 3, 0};
    if (tprob_init(&t, (tcase){5, 2, 2, 1, 3, 0}, &rng)) return 1;
    const int st = gpdm_obj_backend_create("sparse-cl", &t.p, &o, &b, &e);
    tprob_free(&t);
    gpdm_obj_backend_free(&b);
    if (st == GPDM_ERR_NO_OPENCL || st == GPDM_ERR_UNSUPPORTED) {
        printf("SKIP: %s\n", e.msg);
        return 77;
    }
    return CHECK(st == GPDM_OK, "sparse-cl backend: %s (%s)", gpdm_strerror(st), e.msg) ? 0 : 1;
}

int main(void)
{
    const int dev = device_status();
    if (dev) return dev == 77 ? 77 : test_summary();
    static const tcase cases[] = {
        {3, 2, 1, 1, 1, 0},     {3, 2, 1, 1, 3, 1},    {5, 4, 2, 1, 2, 1},   {5, 1, 1, 1, 9, 0},
        {7, 4, 2, 3, 3, 0},     {7, 9, 3, 3, 7, 1},    {13, 4, 3, 1, 1, 0},  {13, 9, 2, 1, 6, 1},
        {13, 1, 1, 3, 12, 0},   {37, 9, 3, 3, 36, 1},  {37, 1, 1, 3, 41, 0}, {203, 9, 3, 1, 50, 0},
        {203, 4, 3, 3, 101, 1}, {203, 9, 2, 1, 203, 0}};
    static const char *const forms[2] = {"cpu", "wg"};
    uint64_t rng = 42;
    for (int f = 0; f < 2; f++) {
        setenv("GPDM_CL_OBJ_FORM", forms[f], 1);
        printf("-- form %s\n", forms[f]);
        for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
            run_case(cases[i], 0, &rng);
        run_case((tcase){37, 4, 2, 1, 18, 0}, 1, &rng); /* all 27 modes */
        run_case((tcase){37, 4, 2, 1, 18, 1}, 1, &rng);
    }
    unsetenv("GPDM_CL_OBJ_FORM");
    test_sensitivity(&rng);
    test_errors(&rng);
    printf("%d comparisons: %d within the tolerances, worst |dL|/|L| %.2e (limit %.0e), worst "
           "gradient error %.3f of the allowance %.0e (|g| + %.0e |g|_inf); %d "
           "conditioning-limited, worst %.2f x the reference's own noise (limit %.0f)\n",
           nevals, nevals - nnoisy, worst_f, TOL_F, worst_g, TOL_G, G_FLOOR, nnoisy, worst_noise,
           NOISE_K);
    return test_summary();
}
