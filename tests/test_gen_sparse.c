/* test_gen_sparse: the sparse predictors of generation (gen/gen_pred.h; docs/sparse.md,
 * "Sampling from a sparse model") against the exact ones, on a model learned in the test
 * from 07_01 (subsample 4, q 3: N 79, N_d 77; SCG, the reference) - as learned (a4 at the
 * clamp 1e6: the dynamics noise of a learned B-GPDM) and with its noise raised to a4 = 100,
 * b3 = 50 (well-conditioned K_X + noise, where roundoff does not hide the formulas).
 *
 *  1. M >= N_d (every pair an inducing point, DTC and FITC, M = N_d and M > N_d): the energy
 *     E and its gradient (joint and markov, 3 chains of 30 frames), the mean prediction and
 *     the predictive variance equal the exact predictor's. Well-conditioned model, jitter
 *     floor 0: E to 1e-9 relative, every gradient component to 1e-8 of |g|_inf (measured
 *     ~1e-11); as learned, default floor: E to 1e-3 relative, gradient 1e-2 of |g|_inf - K_mm
 *     of all 77 pairs is numerically singular without noise, so its jitter (the learning's)
 *     moves the predictive in its near-null directions (docs/sparse.md states the figures).
 *  2. M < N_d, as learned: |E_sparse - E_exact| / |E_exact| at the training path for M = 10,
 *     20, 40 printed and bounded, for both placements, and falling from M 10 to M 40: evenly
 *     spaced DTC 0.2, 1e-2, 1e-4 (measured 4.2e-2 / 4.8e-2, 1.2e-3 / 2.3e-4, 1.4e-6 /
 *     5.6e-7 joint / markov); spread by the poses, an exact model's placement since
 *     session 8, 0.2, 2e-2, 2e-3 (measured 4.9e-2 / 3.8e-2, 3.6e-4 / 7.1e-4, 6.5e-6 /
 *     1.4e-5; GPDM_TEST_QUICK's 100 learning iterations 4.8e-2 / 0.105, 5.0e-3 / 6.8e-3,
 *     3.0e-4 / 3.6e-4).
 *  3. The gradient of the sparse energy (M 12 < N_d, DTC and FITC, joint and markov) against
 *     central finite differences: |g - g_fd| / max(1, |g|, |g_fd|) <= 1e-5 per component
 *     (house style; h = 1e-6 max(1, |x|)).
 *  4. Reconstruction: the sparse pose predictor at M >= N gives the exact poses and sigma_Y^2
 *     (1e-9 relative to the largest with b3 50 and floor 0, 1e-6 as learned) and at M 20 < N
 *     the error is printed and bounded (as learned: poses 1e-2 of the largest, sigma^2 0.2
 *     relative; measured 3.3e-3, 1.7e-2; even: 9.5e-4, 2.8e-2); the OpenCL reconstruction on the sparse predictor
 *     matches its reference (1e-10).
 *  5. The OpenCL energy (gen_cl.h) on the sparse predictor (M 20) matches the reference on
 *     it, joint and markov: E to 1e-9 relative, gradient components to 1e-8 of |g| + |g|_inf
 *     (measured 3e-11 .. 4e-11 and 6e-10 .. 1.6e-9; the exact predictor of the same learned
 *     model, printed beside it, shows the same order: the small dynamics noise, not the
 *     sparse form). 4-5's device parts are skipped (said so) without an OpenCL fp64 device.
 *  6. Selection: AUTO on an exact model is exact, on a model with learn.inducing the sparse
 *     predictor of its M and kind; --inducing / --sparse select sparse; bad combinations
 *     refused with one line; M < 2q + 1 refused; the build is deterministic (two builds
 *     bit-identical) and the exact choice is gpdm_dyn_init bit for bit; gpdm_dyn_copy is
 *     identical; gpdm_dyn_init_predictor / gpdm_recon_init_predictor refuse bad input. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cl/cl_util.h"
#include "cl/gen_cl.h"
#include "gen/gen_pred.h"
#include "model/learn.h"
#include "test_util.h"

#define IDX(i, j, ld) ((size_t)(i) + (size_t)(j) * (size_t)(ld))
#define T_LEN         30
#define CHAINS        3

static gpdm_cl_ctx g_ctx;
static int g_have_cl;

static int learn_model(gpdm_model *m)
{
    const char *mot[1] = {test_data("cmu/07_01.amc")};
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.subsample = 4;
    set.q = 3;
    set.max_iter = getenv("GPDM_TEST_QUICK") ? 100 : 300;
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_learn_result lr;
    int rc = gpdm_learn_files(test_data("cmu/07.asf"), mot, 1, &set, 0, NULL, NULL, m, &lr, &err);
    CHECK(rc == 0, "learn: %s", err.msg);
    if (!rc)
        printf("model: N %d D %d q %d, %d iterations; a4 %.4g, b3 %.4g\n", m->N, m->D, m->q,
               lr.iterations, m->a[3], m->b[2]);
    return rc;
}

/* The predictor choice: exact (M 0) or sparse with M and kind, the jitter floor jrel (< 0:
 * the default). */
static gpdm_gen_pred_choice choice_of(const gpdm_model *m, int M, gpdm_sparse_kind kind,
                                      double jrel)
{
    gpdm_gen_pred_opts po;
    gpdm_gen_pred_opts_init(&po);
    po.form = M ? GPDM_GEN_PRED_SPARSE : GPDM_GEN_PRED_EXACT;
    po.inducing = M;
    if (M) po.kind = kind;
    gpdm_gen_pred_choice c;
    gpdm_err err;
    gpdm_err_clear(&err);
    CHECK(gpdm_gen_pred_resolve(m, &po, &c, &err) == GPDM_OK, "resolve M %d: %s", M, err.msg);
    if (jrel >= 0) c.o.jitter_rel = jrel;
    return c;
}

static int build_dyn(const gpdm_model *m, int M, gpdm_sparse_kind kind, double jrel, gpdm_dyn *d)
{
    gpdm_gen_pred_choice c = choice_of(m, M, kind, jrel);
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_gen_pred_build(m, &c, d, NULL, &err);
    CHECK(rc == GPDM_OK, "build dyn M %d: %s", M, err.msg);
    return rc;
}

/* CHAINS trajectories of T_LEN frames (frame-major): the training path from frames 0, 20, 40
 * plus a little seeded noise on the free frames. */
static void make_paths(const gpdm_model *m, double *Xh)
{
    uint64_t rs = 7;
    const int q = m->q;
    for (int c = 0; c < CHAINS; c++)
        for (int t = 0; t < T_LEN; t++)
            for (int k = 0; k < q; k++)
                Xh[((size_t)c * T_LEN + t) * q + k] =
                    m->X[IDX(20 * c + t, k, m->N)] + (t >= 2 ? 0.002 * test_urand(&rs) : 0.0);
}

/* E and gradient of the paths under d (C = CHAINS). */
static int energy(const gpdm_dyn *d, gpdm_dyn_mode mode, const double *Xh, double *E, double *g)
{
    gpdm_dyn_work w;
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_dyn_work_init(&w, d, T_LEN, CHAINS, &err);
    if (!rc) rc = gpdm_dyn_energy_batch(d, mode, Xh, CHAINS, T_LEN, E, g, &w, &err);
    CHECK(rc == GPDM_OK, "energy: %s", err.msg);
    gpdm_dyn_work_free(&w);
    return rc;
}

/* Worst relative E error and gradient error over |g_ref|_inf of d against ref. */
static void energy_errors(const gpdm_dyn *ref, const gpdm_dyn *d, gpdm_dyn_mode mode,
                          const double *Xh, double *eE, double *eg)
{
    const size_t n = (size_t)CHAINS * T_LEN * ref->q;
    double E0[CHAINS], E1[CHAINS], *g0 = malloc(n * sizeof *g0), *g1 = malloc(n * sizeof *g1);
    *eE = *eg = INFINITY;
    if (!energy(ref, mode, Xh, E0, g0) && !energy(d, mode, Xh, E1, g1)) {
        double gi = 0, gd = 0, e = 0;
        for (size_t i = 0; i < n; i++) {
            gi = fmax(gi, fabs(g0[i]));
            gd = fmax(gd, fabs(g1[i] - g0[i]));
        }
        for (int c = 0; c < CHAINS; c++)
            e = fmax(e, fabs(E1[c] - E0[c]) / fabs(E0[c]));
        *eE = e;
        *eg = gd / gi;
    }
    free(g0);
    free(g1);
}

/* Worst mean error (over the largest |mu|) and relative sigma^2 error of d against ref at
 * points near the training pairs. */
static void predict_errors(const gpdm_model *m, const gpdm_dyn *ref, const gpdm_dyn *d, double *em,
                           double *es)
{
    const int q = m->q;
    double wm = 0, big = 0, ws = 0;
    for (int t = 2; t < m->N; t++) {
        double u[128], mu0[64], mu1[64], s0 = 0, s1 = 0;
        for (int k = 0; k < q; k++) {
            u[k] = m->X[IDX(t - 1, k, m->N)] + 0.003;
            u[q + k] = m->X[IDX(t - 2, k, m->N)] - 0.002;
        }
        if (gpdm_dyn_predict(ref, u, mu0, &s0, NULL, NULL) ||
            gpdm_dyn_predict(d, u, mu1, &s1, NULL, NULL)) {
            wm = ws = INFINITY;
            break;
        }
        for (int k = 0; k < q; k++) {
            wm = fmax(wm, fabs(mu1[k] - mu0[k]));
            big = fmax(big, fabs(mu0[k]));
        }
        ws = fmax(ws, fabs(s1 - s0) / s0);
    }
    *em = wm / big;
    *es = ws;
}

/* ---- 1. M >= N_d: the exact predictor ------------------------------------------------------ */

static void test_full_m(const gpdm_model *learned, const gpdm_model *calm)
{
    const int Nd = learned->N - 2 * learned->S;
    double *Xh = malloc((size_t)CHAINS * T_LEN * learned->q * sizeof *Xh);
    static const struct {
        int calm;
        double jrel, tolE, tolg, tolm;
        const char *what;
    } cases[] = {{1, 0.0, 1e-9, 1e-8, 1e-9, "noise a4 100, floor 0"},
                 {0, -1.0, 1e-3, 1e-2, 1e-6, "as learned, default floor"}};
    for (int ci = 0; ci < 2; ci++) {
        const gpdm_model *m = cases[ci].calm ? calm : learned;
        make_paths(m, Xh);
        gpdm_dyn de;
        if (build_dyn(m, 0, GPDM_SPARSE_DTC, -1, &de)) continue;
        for (int kind = 0; kind < 2; kind++)
            for (int extra = 0; extra <= 10; extra += 10) {
                gpdm_dyn ds;
                if (build_dyn(m, Nd + extra, (gpdm_sparse_kind)kind, cases[ci].jrel, &ds)) continue;
                CHECK(ds.Nd == Nd && ds.inducing == Nd, "M %d: %d pairs", Nd + extra, ds.Nd);
                for (int mode = 0; mode < 2; mode++) {
                    double eE, eg, em, es;
                    energy_errors(&de, &ds, (gpdm_dyn_mode)mode, Xh, &eE, &eg);
                    predict_errors(m, &de, &ds, &em, &es);
                    printf("M = N_d + %2d, %s, %s, %s: E %.3g, grad %.3g of |g|_inf; mean %.3g, "
                           "sigma^2 %.3g\n",
                           extra, gpdm_sparse_kind_name((gpdm_sparse_kind)kind),
                           mode ? "markov" : "joint", cases[ci].what, eE, eg, em, es);
                    CHECK(eE <= cases[ci].tolE && eg <= cases[ci].tolg,
                          "M >= N_d (%s): E %.3g > %.0e or gradient %.3g > %.0e", cases[ci].what,
                          eE, cases[ci].tolE, eg, cases[ci].tolg);
                    CHECK(em <= cases[ci].tolm && es <= cases[ci].tolE,
                          "M >= N_d (%s): mean %.3g, sigma^2 %.3g", cases[ci].what, em, es);
                }
                gpdm_dyn_free(&ds);
            }
        gpdm_dyn_free(&de);
    }
    free(Xh);
}

/* ---- 2. M < N_d: the error ------------------------------------------------------------------ */

static void test_error_vs_m(const gpdm_model *m)
{
    static const int Ms[3] = {10, 20, 40};
    /* per placement: even (the bounds this test was written with), spread (an exact model's
     * default since session 8: at these M on a 77-pair model not uniformly closer at the
     * training path - its gain is on long varied clips, docs/sparse.md section 13 - and
     * after the quick run's 100 learning iterations 3e-4 at M 40) */
    static const double bound[2][3] = {{0.2, 1e-2, 1e-4}, {0.2, 2e-2, 2e-3}};
    static const gpdm_sparse_place places[2] = {GPDM_SPARSE_PLACE_EVEN, GPDM_SPARSE_PLACE_SPREAD};
    double *Xh = malloc((size_t)CHAINS * T_LEN * m->q * sizeof *Xh);
    make_paths(m, Xh);
    gpdm_dyn de;
    if (build_dyn(m, 0, GPDM_SPARSE_DTC, -1, &de)) {
        free(Xh);
        return;
    }
    for (int pl = 0; pl < 2; pl++)
        for (int mode = 0; mode < 2; mode++) {
            const char *pn = gpdm_sparse_place_name(places[pl]);
            double prev = INFINITY, first = 0, last = 0;
            printf("error against M (%s, DTC, %s, as learned, N_d %d):", mode ? "markov" : "joint",
                   pn, de.Nd);
            for (int i = 0; i < 3; i++) {
                gpdm_gen_pred_choice c = choice_of(m, Ms[i], GPDM_SPARSE_DTC, -1);
                c.o.place = places[pl];
                gpdm_dyn ds;
                gpdm_err err;
                gpdm_err_clear(&err);
                if (!CHECK(gpdm_gen_pred_build(m, &c, &ds, NULL, &err) == GPDM_OK,
                           "build dyn M %d %s: %s", Ms[i], pn, err.msg))
                    continue;
                double eE, eg;
                energy_errors(&de, &ds, (gpdm_dyn_mode)mode, Xh, &eE, &eg);
                printf("  M %d: E %.3g (grad %.3g)", Ms[i], eE, eg);
                CHECK(eE <= bound[pl][i], "M %d (%s, %s): |dE|/|E| %.3g > %.0e", Ms[i],
                      mode ? "markov" : "joint", pn, eE, bound[pl][i]);
                if (i == 0) first = eE;
                last = eE;
                prev = eE;
                gpdm_dyn_free(&ds);
            }
            printf("\n");
            CHECK(isfinite(prev) && last < first, "%s: error falls from M 10 (%.3g) to M 40 (%.3g)",
                  pn, first, last);
        }
    gpdm_dyn_free(&de);
    free(Xh);
}

/* ---- 3. finite differences ------------------------------------------------------------------- */

static void test_fd(const gpdm_model *m)
{
    const int q = m->q, T = 8;
    const size_t tq = (size_t)T * q;
    double X[8 * 3], g[8 * 3];
    uint64_t rs = 11;
    for (int t = 0; t < T; t++)
        for (int k = 0; k < q; k++)
            X[t * q + k] = m->X[IDX(5 + t, k, m->N)] + 0.01 * test_urand(&rs);
    double worst = 0;
    for (int kind = 0; kind < 2; kind++) {
        gpdm_dyn d;
        if (build_dyn(m, 12, (gpdm_sparse_kind)kind, -1, &d)) continue;
        gpdm_dyn_work w;
        gpdm_err err;
        gpdm_err_clear(&err);
        if (!CHECK(gpdm_dyn_work_init(&w, &d, T, 1, &err) == 0, "work: %s", err.msg)) continue;
        for (int mode = 0; mode < 2; mode++) {
            double E;
            CHECK(gpdm_dyn_energy(&d, (gpdm_dyn_mode)mode, X, T, &E, g, &w, &err) == 0, "E: %s",
                  err.msg);
            for (size_t i = 2 * (size_t)q; i < tq; i++) {
                const double x0 = X[i], h = 1e-6 * fmax(1.0, fabs(x0));
                double Ep, Em;
                X[i] = x0 + h;
                gpdm_dyn_energy(&d, (gpdm_dyn_mode)mode, X, T, &Ep, NULL, &w, NULL);
                X[i] = x0 - h;
                gpdm_dyn_energy(&d, (gpdm_dyn_mode)mode, X, T, &Em, NULL, &w, NULL);
                X[i] = x0;
                const double fd = (Ep - Em) / (2 * h);
                const double e = fabs(g[i] - fd) / fmax(1.0, fmax(fabs(g[i]), fabs(fd)));
                worst = fmax(worst, e);
                if (e > 1e-5)
                    CHECK(0, "fd %s %s comp %zu: analytic %.10g fd %.10g (err %.3g)",
                          gpdm_sparse_kind_name((gpdm_sparse_kind)kind), mode ? "markov" : "joint",
                          i, g[i], fd, e);
            }
        }
        gpdm_dyn_work_free(&w);
        gpdm_dyn_free(&d);
    }
    printf("finite differences of the sparse energy (M 12, noise a4 100): worst %.3g\n", worst);
    CHECK(worst <= 1e-5, "fd worst %.3g", worst);
}

/* ---- 4. reconstruction ------------------------------------------------------------------------
 */

/* r's poses and sigma^2 at the P points Xp, by the reference or (device) gpdm_recon_cl. */
static int recon_run(const gpdm_recon *r, int device, const double *Xp, int P, double *Y,
                     double *s2, gpdm_err *err)
{
    if (!device) return gpdm_recon_eval(r, Xp, P, Y, P, s2, err);
    gpdm_recon_cl *rc = NULL;
    int st = gpdm_recon_cl_create(&g_ctx, r, P, &rc, err);
    if (!st) st = gpdm_recon_cl_eval(rc, Xp, P, Y, P, s2, err);
    gpdm_recon_cl_free(&rc);
    return st;
}

/* Worst pose error (relative to the largest pose value) and relative sigma^2 error of r (on
 * the device when device) against ref's reference at the P points Xp. */
static void recon_errors(const gpdm_recon *ref, const gpdm_recon *r, int device, const double *Xp,
                         int P, double *ey, double *es)
{
    const int D = ref->D;
    double *Y0 = malloc((size_t)P * D * sizeof *Y0), *Y1 = malloc((size_t)P * D * sizeof *Y1);
    double *s0 = malloc((size_t)P * sizeof *s0), *s1 = malloc((size_t)P * sizeof *s1);
    gpdm_err err;
    gpdm_err_clear(&err);
    *ey = *es = INFINITY;
    if (!recon_run(ref, 0, Xp, P, Y0, s0, &err) && !recon_run(r, device, Xp, P, Y1, s1, &err)) {
        double dy = 0, by = 0, ds = 0;
        for (size_t i = 0; i < (size_t)P * D; i++) {
            dy = fmax(dy, fabs(Y1[i] - Y0[i]));
            by = fmax(by, fabs(Y0[i]));
        }
        for (int p = 0; p < P; p++)
            ds = fmax(ds, fabs(s1[p] - s0[p]) / s0[p]);
        *ey = dy / by;
        *es = ds;
    }
    CHECK(isfinite(*ey), "recon eval%s: %s", device ? " (cl)" : "", err.msg);
    free(Y0), free(Y1), free(s0), free(s1);
}

static void recon_cl_check(const gpdm_recon *r, const double *Xp, int P)
{
    if (!g_have_cl) return;
    double ey, es;
    recon_errors(r, r, 1, Xp, P, &ey, &es);
    printf("reconstruction cl vs ref on the sparse predictor: Y %.3g, sigma^2 %.3g\n", ey, es);
    CHECK(ey <= 1e-10 && es <= 1e-10, "recon cl vs ref: Y %.3g, sigma^2 %.3g", ey, es);
}

static void test_recon(const gpdm_model *learned, const gpdm_model *calm)
{
    const int q = learned->q, P = 40;
    double *Xp = malloc((size_t)P * q * sizeof *Xp);
    uint64_t rs = 5;
    for (int p = 0; p < P; p++)
        for (int k = 0; k < q; k++)
            Xp[(size_t)p * q + k] =
                learned->X[IDX(2 * p % learned->N, k, learned->N)] + 0.01 * test_urand(&rs);
    const gpdm_model *ms[2] = {calm, learned};
    for (int mi = 0; mi < 2; mi++) {
        const gpdm_model *m = ms[mi];
        gpdm_err err;
        gpdm_err_clear(&err);
        gpdm_gen_pred_choice ce = choice_of(m, 0, GPDM_SPARSE_DTC, -1);
        gpdm_recon re;
        if (!CHECK(gpdm_gen_pred_build(m, &ce, NULL, &re, &err) == 0, "exact recon: %s", err.msg))
            continue;
        const int Ms[3] = {m->N, m->N + 5, 20};
        for (int i = 0; i < 3; i++) {
            gpdm_gen_pred_choice cs = choice_of(m, Ms[i], GPDM_SPARSE_DTC, mi == 0 ? 0.0 : -1);
            gpdm_recon rs_;
            if (!CHECK(gpdm_gen_pred_build(m, &cs, NULL, &rs_, &err) == 0, "sparse recon: %s",
                       err.msg))
                continue;
            double ey, es;
            recon_errors(&re, &rs_, 0, Xp, P, &ey, &es);
            printf("reconstruction, sparse M %d (of N %d, %s): poses %.3g, sigma^2 %.3g\n", Ms[i],
                   m->N, mi == 0 ? "b3 50, floor 0" : "as learned", ey, es);
            if (Ms[i] >= m->N)
                CHECK(ey <= (mi == 0 ? 1e-9 : 1e-6) && es <= (mi == 0 ? 1e-9 : 1e-6),
                      "recon M >= N: poses %.3g, sigma^2 %.3g", ey, es);
            else if (mi == 1) /* b3 50: sigma^2 is small, its relative error large */
                CHECK(ey <= 1e-2 && es <= 0.2, "recon M 20: poses %.3g, sigma^2 %.3g", ey, es);
            CHECK(rs_.inducing == (Ms[i] < m->N ? Ms[i] : m->N), "recon inducing %d", rs_.inducing);
            if (mi == 1 && i == 2) recon_cl_check(&rs_, Xp, P);
            gpdm_recon_free(&rs_);
        }
        gpdm_recon_free(&re);
    }
    free(Xp);
}

/* ---- 5. OpenCL energy -------------------------------------------------------------------------
 */

static void test_cl_energy(const gpdm_model *m)
{
    if (!g_have_cl) return;
    const int q = m->q, n = (T_LEN - 2) * q;
    double *Xh = malloc((size_t)CHAINS * T_LEN * q * sizeof *Xh);
    double st[CHAINS * 2 * 3], x[CHAINS * (T_LEN - 2) * 3], gc[CHAINS * (T_LEN - 2) * 3];
    double Er[CHAINS], Ec[CHAINS], *gr = malloc((size_t)CHAINS * T_LEN * q * sizeof *gr);
    make_paths(m, Xh);
    for (int c = 0; c < CHAINS; c++) {
        memcpy(st + c * 2 * q, Xh + (size_t)c * T_LEN * q, 2 * (size_t)q * sizeof *st);
        memcpy(x + c * n, Xh + ((size_t)c * T_LEN + 2) * q, (size_t)n * sizeof *x);
    }
    for (int M = 0; M <= 20; M += 20) {
        gpdm_dyn d;
        if (build_dyn(m, M, GPDM_SPARSE_DTC, -1, &d)) continue;
        for (int mode = 0; mode < 2; mode++) {
            gpdm_cl_energy p;
            gpdm_err err;
            gpdm_err_clear(&err);
            int ok = energy(&d, (gpdm_dyn_mode)mode, Xh, Er, gr) == 0 &&
                     gpdm_gen_cl_energy_create(&g_ctx, &d, T_LEN, CHAINS, (gpdm_dyn_mode)mode, st,
                                               &p, &err) == 0;
            if (!CHECK(ok, "cl energy create: %s", err.msg)) continue;
            if (CHECK(gpdm_gen_cl_energy_eval(&p, x, Ec, gc, &err) == 0, "cl eval: %s", err.msg)) {
                double eE = 0, eg = 0;
                for (int c = 0; c < CHAINS; c++) {
                    const double *g0 = gr + ((size_t)c * T_LEN + 2) * q, *g1 = gc + c * n;
                    double gi = 0, gd = 0;
                    for (int i = 0; i < n; i++)
                        gi = fmax(gi, fabs(g0[i]));
                    for (int i = 0; i < n; i++)
                        gd = fmax(gd, fabs(g1[i] - g0[i]) / (fabs(g0[i]) + gi));
                    eE = fmax(eE, fabs(Ec[c] - Er[c]) / fabs(Er[c]));
                    eg = fmax(eg, gd);
                }
                printf("opencl energy vs ref, %s predictor (%s): E %.3g, grad %.3g\n",
                       M ? "sparse M 20" : "exact", mode ? "markov" : "joint", eE, eg);
                CHECK(eE <= 1e-9 && eg <= 1e-8, "cl vs ref (M %d, %s): E %.3g, grad %.3g", M,
                      mode ? "markov" : "joint", eE, eg);
            }
            gpdm_cl_energy_free(&p);
        }
        gpdm_dyn_free(&d);
    }
    free(Xh);
    free(gr);
}

/* ---- 6. selection, determinism, bad input ------------------------------------------------------
 */

static void expect_invalid(int rc, const gpdm_err *e, const char *needle, const char *what)
{
    CHECK(rc == GPDM_ERR_INVALID && strstr(e->msg, needle) && !strchr(e->msg, '\n'),
          "%s: rc %d, '%s' (want '%s')", what, rc, e->msg, needle);
}

static void test_selection(gpdm_model *m)
{
    gpdm_err err;
    gpdm_gen_pred_opts po;
    gpdm_gen_pred_choice c;
    char buf[128];
    gpdm_gen_pred_opts_init(&po);
    gpdm_err_clear(&err);
    CHECK(gpdm_gen_pred_resolve(m, &po, &c, &err) == 0 && !c.sparse && c.m_x == m->N - 2 &&
              c.m_y == m->N,
          "auto on an exact model: exact");
    gpdm_gen_pred_describe(&c, buf, sizeof buf);
    CHECK(!strcmp(buf, "exact (77 pairs, 79 frames)"), "describe exact: '%s'", buf);
    po.inducing = 25;
    CHECK(gpdm_gen_pred_resolve(m, &po, &c, &err) == 0 && c.sparse && c.o.M == 25 &&
              c.o.kind == GPDM_SPARSE_DTC && c.m_x == 25 && c.m_y == 25,
          "--inducing selects sparse DTC");
    gpdm_gen_pred_describe(&c, buf, sizeof buf);
    CHECK(!strcmp(buf, "sparse dtc, M 25 (25 pairs, 25 frames)"), "describe sparse: '%s'", buf);
    po.inducing = 78;
    CHECK(gpdm_gen_pred_resolve(m, &po, &c, &err) == 0 && c.m_x == 77 && c.m_y == 78,
          "M capped per GP: pairs %d frames %d", c.m_x, c.m_y);
    /* a model learned with --inducing: its own M and kind by default */
    m->settings.inducing = 30;
    snprintf(m->settings.sparse, sizeof m->settings.sparse, "fitc");
    gpdm_gen_pred_opts_init(&po);
    CHECK(gpdm_gen_pred_resolve(m, &po, &c, &err) == 0 && c.sparse && c.o.M == 30 &&
              c.o.kind == GPDM_SPARSE_FITC,
          "auto on a sparse model: its M and kind");
    po.form = GPDM_GEN_PRED_EXACT;
    CHECK(gpdm_gen_pred_resolve(m, &po, &c, &err) == 0 && !c.sparse, "--predictor exact wins");
    po.form = GPDM_GEN_PRED_AUTO;
    po.kind = GPDM_SPARSE_DTC;
    CHECK(gpdm_gen_pred_resolve(m, &po, &c, &err) == 0 && c.o.M == 30 &&
              c.o.kind == GPDM_SPARSE_DTC,
          "--sparse dtc over the model's fitc");
    m->settings.inducing = 0;
    snprintf(m->settings.sparse, sizeof m->settings.sparse, "dtc");
    /* refusals */
    gpdm_gen_pred_opts_init(&po);
    po.form = GPDM_GEN_PRED_SPARSE;
    gpdm_err_clear(&err);
    expect_invalid(gpdm_gen_pred_resolve(m, &po, &c, &err), &err, "needs a number of inducing",
                   "sparse on an exact model without M");
    po.inducing = 6;
    gpdm_err_clear(&err);
    expect_invalid(gpdm_gen_pred_resolve(m, &po, &c, &err), &err, "at least 2q + 1 = 7",
                   "M < 2q + 1");
    po.form = GPDM_GEN_PRED_EXACT;
    po.inducing = 20;
    gpdm_err_clear(&err);
    expect_invalid(gpdm_gen_pred_opts_check(&po, &err), &err, "takes no inducing", "exact + M");
    po.inducing = 0;
    po.kind = GPDM_SPARSE_FITC;
    gpdm_err_clear(&err);
    expect_invalid(gpdm_gen_pred_opts_check(&po, &err), &err, "takes no inducing", "exact + kind");
    po.form = (gpdm_gen_pred_form)7;
    gpdm_err_clear(&err);
    expect_invalid(gpdm_gen_pred_opts_check(&po, &err), &err, "unknown form", "bad form");
    gpdm_gen_pred_form f;
    CHECK(gpdm_gen_pred_form_parse("sparse", &f) && f == GPDM_GEN_PRED_SPARSE &&
              !gpdm_gen_pred_form_parse("dense", &f),
          "form names");

    /* determinism, the exact choice, copies */
    gpdm_dyn d1, d2, de, dc;
    if (!build_dyn(m, 20, GPDM_SPARSE_FITC, -1, &d1) &&
        !build_dyn(m, 20, GPDM_SPARSE_FITC, -1, &d2)) {
        const size_t nm = (size_t)d1.Nd;
        CHECK(!memcmp(d1.U, d2.U, nm * 2 * m->q * sizeof(double)) &&
                  !memcmp(d1.L, d2.L, nm * nm * sizeof(double)) &&
                  !memcmp(d1.A, d2.A, nm * m->q * sizeof(double)),
              "two sparse builds are bit-identical");
        gpdm_err_clear(&err);
        if (CHECK(gpdm_dyn_copy(&dc, &d1, &err) == 0, "copy: %s", err.msg)) {
            CHECK(dc.mem != d1.mem && !memcmp(dc.L, d1.L, nm * nm * sizeof(double)) && !dc.Xo &&
                      dc.inducing == 20 && !memcmp(dc.A, d1.A, nm * m->q * sizeof(double)),
                  "the copy is identical and independent");
            gpdm_dyn_free(&dc);
        }
    }
    gpdm_dyn_free(&d1);
    gpdm_dyn_free(&d2);
    gpdm_dyn ex;
    gpdm_err_clear(&err);
    if (!build_dyn(m, 0, GPDM_SPARSE_DTC, -1, &de) &&
        CHECK(gpdm_dyn_init(&ex, m->X, m->N, m->q, m->N, m->starts, m->S, m->a, &err) == 0,
              "init")) {
        const size_t nd = (size_t)ex.Nd;
        CHECK(de.inducing == 0 && !memcmp(de.L, ex.L, nd * nd * sizeof(double)) &&
                  !memcmp(de.A, ex.A, nd * m->q * sizeof(double)),
              "the exact choice is gpdm_dyn_init");
        gpdm_dyn_free(&ex);
    }
    gpdm_dyn_free(&de);

    /* init_predictor refusals */
    double U[4] = {0, 1, 0, 1}, L[4] = {1, 0.5, 0, 1}, A[2] = {0.1, 0.2}, a[4] = {1, 1, 0.1, 100};
    gpdm_dyn d;
    gpdm_recon r;
    double b[3] = {1, 1, 10};
    gpdm_err_clear(&err);
    CHECK(gpdm_dyn_init_predictor(&d, U, 2, 1, L, A, a, 0, &err) == 0 && d.Nd == 2 &&
              d.L[2] == 0.0 && d.inducing == 2,
          "init_predictor: %s", err.msg);
    gpdm_dyn_free(&d);
    L[3] = 0;
    gpdm_err_clear(&err);
    CHECK(gpdm_dyn_init_predictor(&d, U, 2, 1, L, A, a, 0, &err) == GPDM_ERR_NUMERIC && !d.mem,
          "zero factor diagonal refused");
    L[3] = 1;
    A[1] = NAN;
    gpdm_err_clear(&err);
    CHECK(gpdm_dyn_init_predictor(&d, U, 2, 1, L, A, a, 0, &err) == GPDM_ERR_NUMERIC && !d.mem,
          "non-finite weights refused");
    gpdm_err_clear(&err);
    CHECK(gpdm_recon_init_predictor(&r, U, 2, 1, L, A, 1, b, NULL, NULL, 0, &err) ==
                  GPDM_ERR_NUMERIC &&
              !r.mem,
          "recon: non-finite weights refused");
    A[1] = 0.2;
    gpdm_err_clear(&err);
    CHECK(gpdm_dyn_init_predictor(&d, U, 0, 1, L, A, a, 0, &err) == GPDM_ERR_INVALID &&
              gpdm_dyn_init_predictor(&d, NULL, 2, 1, L, A, a, 0, &err) == GPDM_ERR_INVALID,
          "bad sizes / NULL refused");
    gpdm_err_clear(&err);
    CHECK(gpdm_recon_init_predictor(&r, U, 2, 1, L, A, 1, b, NULL, NULL, 0, &err) == 0 &&
              r.inducing == 2 && r.L[2] == 0.0,
          "recon init_predictor: %s", err.msg);
    gpdm_recon_free(&r);
}

/* The model with its noise raised: a4 100, b3 50 (a copy of X, Y, w, starts). */
static int calm_copy(const gpdm_model *m, gpdm_model *c)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_model_init(c);
    if (!CHECK(gpdm_model_alloc(c, m->N, m->D, m->q, m->S, 0, &err) == 0, "alloc: %s", err.msg))
        return 1;
    memcpy(c->X, m->X, (size_t)m->N * m->q * sizeof *c->X);
    memcpy(c->Y, m->Y, (size_t)m->N * m->D * sizeof *c->Y);
    memcpy(c->w, m->w, (size_t)m->D * sizeof *c->w);
    memcpy(c->starts, m->starts, (size_t)(m->S + 1) * sizeof *c->starts);
    memcpy(c->a, m->a, sizeof c->a);
    memcpy(c->b, m->b, sizeof c->b);
    c->codec.D = m->D;
    c->lambda = m->lambda;
    c->w_mode = m->w_mode;
    c->kappa2 = m->kappa2;
    c->a[3] = 100;
    c->b[2] = 50;
    return 0;
}

int main(void)
{
    test_require_data();
    gpdm_err err;
    gpdm_err_clear(&err);
    g_have_cl = gpdm_cl_ctx_init(&g_ctx, NULL, &err) == 0 && g_ctx.info.fp64;
    if (!g_have_cl) printf("SKIP (parts 4-5 on the device): no OpenCL fp64 device: %s\n", err.msg);
    gpdm_model m, calm;
    gpdm_model_init(&m);
    gpdm_model_init(&calm);
    if (!learn_model(&m) && !calm_copy(&m, &calm)) {
        test_full_m(&m, &calm);
        test_error_vs_m(&m);
        test_fd(&calm);
        test_recon(&m, &calm);
        test_cl_energy(&m);
        test_selection(&m);
    }
    gpdm_model_free(&calm);
    gpdm_model_free(&m);
    gpdm_cl_ctx_free(&g_ctx);
    return test_summary();
}
