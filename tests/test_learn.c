/* test_learn: the learning driver on real CMU data (ref backend).
 *   07_01 (all 316 frames, 50-DOF default set, q = 3, balanced GPDM, W in the gradient) from
 *   PCA: L falls by a real margin, the latent trajectory gets smoother than its PCA start
 *   (mean squared second difference of X over the variance of X), and mu_Y(x_t) reconstructs
 *   the training poses (RMS joint-angle error well below the data's per-channel std).
 *   Multi-sequence (07_01 + 07_02, subsampled by 4), q = 2, lambda = 0 (a held), W off,
 *   closed-form W, cancellation, progress contract, bad settings, mismatched skeletons.
 * GPDM_TEST_QUICK=1 (set it for sanitizer builds) caps the iterations much lower. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "model/learn.h"
#include "model/model_io.h"
#include "model/opt.h"
#include "test_util.h"

static int quick;

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* mean over frames with two predecessors (same sequence) of |x_t - 2x_{t-1} + x_{t-2}|^2,
 * divided by the mean squared deviation of X from its mean (both summed over dimensions) */
static double roughness(const gpdm_model *m, const double *X)
{
    int N = m->N, q = m->q;
    double acc = 0, var = 0;
    int cnt = 0;
    for (int d = 0; d < q; d++) {
        double mean = 0;
        for (int i = 0; i < N; i++)
            mean += X[i + d * N];
        mean /= N;
        for (int i = 0; i < N; i++)
            var += (X[i + d * N] - mean) * (X[i + d * N] - mean);
    }
    var /= N;
    for (int s = 0; s < m->S; s++)
        for (int t = m->starts[s] + 2; t < m->starts[s + 1]; t++) {
            double e = 0;
            for (int d = 0; d < q; d++) {
                double v = X[t + d * N] - 2 * X[t - 1 + d * N] + X[t - 2 + d * N];
                e += v * v;
            }
            acc += e;
            cnt++;
        }
    return (acc / cnt) / var;
}

/* RMS (degrees) of mu_Y(x_t) - y_t over the angle columns, and the RMS per-channel std of
 * those columns in the data */
static int recon_error(const gpdm_model *m, double *rms_err, double *rms_std)
{
    int N = m->N, D = m->D;
    double *Yh = malloc((size_t)N * D * sizeof *Yh);
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_model_reconstruct(m, m->X, N, Yh, &err);
    if (rc) {
        fprintf(stderr, "reconstruct: %s\n", err.msg);
        free(Yh);
        return rc;
    }
    double se = 0, sv = 0;
    int cols = 0;
    for (int k = 0; k < D; k++) {
        gpdm_pose_role r = m->codec.col_role[k];
        if (r != GPDM_POSE_ANGLE && r != GPDM_POSE_ROOT_ROT) continue;
        double mean = 0;
        for (int i = 0; i < N; i++)
            mean += m->Y[i + k * N];
        mean /= N;
        for (int i = 0; i < N; i++) {
            double e = Yh[i + k * N] - m->Y[i + k * N];
            se += e * e;
            sv += (m->Y[i + k * N] - mean) * (m->Y[i + k * N] - mean);
        }
        cols++;
    }
    *rms_err = sqrt(se / ((double)N * cols));
    *rms_std = sqrt(sv / ((double)N * cols));
    free(Yh);
    return 0;
}

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

typedef struct prog {
    int calls, last_iter, bad_order, f_rose, cancel_at;
    double last_f;
} prog;

static int on_progress(void *ctx, const gpdm_learn_report *r)
{
    prog *p = ctx;
    p->calls++;
    if (r->iteration != p->last_iter + 1) p->bad_order++;
    if (p->calls > 1 && r->f > p->last_f) p->f_rose++;
    if (!isfinite(r->f) || !isfinite(r->gnorm_inf)) p->f_rose++;
    p->last_iter = r->iteration;
    p->last_f = r->f;
    return p->cancel_at > 0 && r->iteration >= p->cancel_at;
}

static int load(const char *const *names, int n, gpdm_skel *s, gpdm_motion **ms)
{
    const char *paths[4];
    for (int i = 0; i < n; i++)
        paths[i] = test_data(names[i]);
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_learn_load(test_data("cmu/07.asf"), paths, n, 120.0, 0, s, ms, &err);
    if (rc) fprintf(stderr, "load: %s\n", err.msg);
    return rc;
}

/* init + run; returns rc of run (or init) */
static int learn(const gpdm_skel *s, gpdm_motion *ms, int n, const gpdm_learn_settings *set,
                 gpdm_model *m, gpdm_learn_result *res, prog *pg, gpdm_err *err)
{
    const gpdm_motion *mp[4];
    for (int i = 0; i < n; i++)
        mp[i] = &ms[i];
    gpdm_err_clear(err);
    int rc = gpdm_learn_init(m, s, mp, n, set, err);
    if (rc) return rc;
    return gpdm_learn_run(m, pg ? on_progress : NULL, pg, res, err);
}

static void test_main_0701(void)
{
    const char *names[] = {"cmu/07_01.amc"};
    gpdm_skel s;
    gpdm_motion *ms = NULL;
    if (!CHECK(load(names, 1, &s, &ms) == 0, "load 07_01")) return;
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.max_iter = quick ? 30 : 200;
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_err err;
    gpdm_err_clear(&err);
    const gpdm_motion *mp[1] = {&ms[0]};
    int rc = gpdm_learn_init(&m, &s, mp, 1, &set, &err);
    if (!CHECK(rc == 0, "init: %s", err.msg)) goto out;
    CHECK(m.N == 316 && m.S == 1 && m.q == 3, "sizes N %d S %d q %d", m.N, m.S, m.q);
    /* 50-DOF set minus the channels that never change in 07_01 (clavicle ry/rz) */
    CHECK(m.D >= 40 && m.D <= 50, "D = %d from the 50-DOF set", m.D);
    CHECK(fabs(m.lambda - (double)m.D / 3) < 1e-12, "balanced lambda %g", m.lambda);
    CHECK(m.w_mode == GPDM_OBJ_W_LEARN && (m.fix_b & 1u), "W in the gradient, b1 held");
    double *Xpca = malloc((size_t)m.N * m.q * sizeof *Xpca);
    memcpy(Xpca, m.X, (size_t)m.N * m.q * sizeof *Xpca);
    double L0 = m.objective_init;
    double rough0 = roughness(&m, Xpca), e0, sd;
    recon_error(&m, &e0, &sd);

    prog pg = {0};
    gpdm_learn_result res;
    double t0 = now_s();
    rc = gpdm_learn_run(&m, on_progress, &pg, &res, &err);
    double wall = now_s() - t0;
    CHECK(rc == 0, "run: %s", err.msg);
    double rough1 = roughness(&m, m.X), e1, sd1;
    recon_error(&m, &e1, &sd1);
    printf("07_01 q=3 balanced: %d iterations (%d evals, %d failed), stop %s, %.2f s wall\n",
           res.iterations, res.n_eval, res.n_failed, m.stop_reason, wall);
    printf("  L %.6f -> %.6f; |g|_inf %.4g; jitter %.3g %.3g\n", L0, m.objective, m.gnorm_inf,
           m.jitter_y, m.jitter_x);
    printf("  roughness (mean sq 2nd diff / var X): PCA %.6g -> learned %.6g\n", rough0, rough1);
    printf("  RMS joint-angle error of mu_Y(x_t): PCA start %.4f deg -> learned %.4f deg "
           "(data per-channel std %.4f deg)\n",
           e0, e1, sd);
    printf("  a = %.4g %.4g %.4g %.4g, b = %.4g %.4g %.4g\n", m.a[0], m.a[1], m.a[2], m.a[3],
           m.b[0], m.b[1], m.b[2]);
    CHECK(res.iterations == set.max_iter || strcmp(m.stop_reason, "max-iter"),
          "iterations %d vs stop %s", res.iterations, m.stop_reason);
    CHECK(pg.calls == res.iterations && pg.bad_order == 0, "progress once per iteration");
    CHECK(pg.f_rose == 0, "reported L never rises (%d)", pg.f_rose);
    CHECK(fabs(pg.last_f - m.objective) <= 1e-9 * fabs(m.objective) ||
              strcmp(m.stop_reason, "max-iter"),
          "last report = final L");
    CHECK(m.objective < L0 - 0.5 * fabs(L0), "L falls by a real margin: %g -> %g", L0, m.objective);
    CHECK(rough1 < 0.5 * rough0, "smoother than PCA: %g -> %g", rough0, rough1);
    CHECK(e1 < 0.2 * sd, "reconstruction RMS %g deg well below data std %g deg", e1, sd);
    CHECK(e1 < e0, "reconstruction improves on the PCA start (%g -> %g)", e0, e1);
    CHECK(all_finite(m.X, (size_t)m.N * m.q) && all_finite(m.w, (size_t)m.D), "finite model");
    CHECK(m.b[0] == 1.0, "b1 held at 1 (%g)", m.b[0]);
    gpdm_err_clear(&err);
    CHECK(gpdm_model_check(&m, &err) == 0, "model check: %s", err.msg);
    /* the saved objective is the objective of the saved state */
    gpdm_obj_terms t;
    CHECK(gpdm_model_terms(&m, &t, &err) == 0, "terms");
    CHECK_CLOSE(t.total, m.objective, 1e-9, 1e-9, "terms total = final L");

    /* save/load keeps it: L of the reloaded model is the same number */
    char path[512];
    snprintf(path, sizeof path, "%s/m.gpdm", test_tmpdir());
    gpdm_err_clear(&err);
    CHECK(gpdm_model_io_save(path, &m, &err) == 0, "save: %s", err.msg);
    gpdm_model m2;
    gpdm_model_init(&m2);
    CHECK(gpdm_model_io_load(path, &m2, &err) == 0, "load: %s", err.msg);
    gpdm_obj_terms t2;
    if (m2.N == m.N) {
        CHECK(gpdm_model_terms(&m2, &t2, &err) == 0, "terms after load");
        CHECK(t2.total == t.total, "reloaded L identical (%.17g vs %.17g)", t2.total, t.total);
    }
    gpdm_model_free(&m2);
    free(Xpca);
out:
    gpdm_model_free(&m);
    gpdm_learn_motions_free(&ms, 1);
    gpdm_skel_free(&s);
}

static void test_multi_seq(void)
{
    const char *names[] = {"cmu/07_01.amc", "cmu/07_02.amc"};
    gpdm_skel s;
    gpdm_motion *ms = NULL;
    if (!CHECK(load(names, 2, &s, &ms) == 0, "load 07_01 + 07_02")) return;
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.subsample = 4;
    set.max_iter = quick ? 20 : 150;
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_learn_result res;
    prog pg = {0};
    gpdm_err err;
    double t0 = now_s();
    int rc = learn(&s, ms, 2, &set, &m, &res, &pg, &err);
    double wall = now_s() - t0;
    if (!CHECK(rc == 0, "multi-seq learn: %s", err.msg)) goto out;
    CHECK(m.S == 2 && m.N == 79 + 83 && m.starts[1] == 79 && m.starts[2] == m.N,
          "two sequences: N %d starts %d %d", m.N, m.starts[1], m.starts[2]);
    double e, sd;
    recon_error(&m, &e, &sd);
    double r = roughness(&m, m.X);
    printf(
        "07_01+07_02 /4: N %d, %d iterations, %.2f s, L %.4f -> %.4f, roughness %.4g, RMS %.3f deg "
        "(std %.3f)\n",
        m.N, res.iterations, wall, m.objective_init, m.objective, r, e, sd);
    CHECK(m.objective < m.objective_init - 0.3 * fabs(m.objective_init), "L falls");
    CHECK(e < 0.3 * sd, "reconstruction %g vs std %g", e, sd);
    gpdm_obj_terms t;
    CHECK(gpdm_model_terms(&m, &t, &err) == 0 && t.Nd == m.N - 4, "Nd = N - 2S (%d)", t.Nd);
    /* a sequence left with one frame by subsampling is refused by name */
    gpdm_model_free(&m);
    set.subsample = 320;
    rc = learn(&s, ms, 2, &set, &m, &res, NULL, &err);
    CHECK(rc == GPDM_ERR_INVALID && strstr(err.msg, "motion 1 has 1 frame(s) after subsampling"),
          "1-frame sequence: %d %s", rc, err.msg);
out:
    gpdm_model_free(&m);
    gpdm_learn_motions_free(&ms, 2);
    gpdm_skel_free(&s);
}

static void test_variants(void)
{
    const char *names[] = {"cmu/07_01.amc"};
    gpdm_skel s;
    gpdm_motion *ms = NULL;
    if (!CHECK(load(names, 1, &s, &ms) == 0, "load")) return;
    gpdm_err err;
    gpdm_learn_result res;

    /* q = 2, full clip */
    {
        gpdm_learn_settings set;
        gpdm_learn_settings_init(&set);
        set.q = 2;
        set.max_iter = quick ? 20 : 150;
        gpdm_model m;
        gpdm_model_init(&m);
        prog pg = {0};
        double t0 = now_s();
        int rc = learn(&s, ms, 1, &set, &m, &res, &pg, &err);
        if (CHECK(rc == 0, "q=2: %s", err.msg)) {
            double e, sd, r0 = 0;
            recon_error(&m, &e, &sd);
            printf("07_01 q=2: %d iterations, %.2f s, L %.4f -> %.4f, RMS %.3f deg (std %.3f)\n",
                   res.iterations, now_s() - t0, m.objective_init, m.objective, e, sd);
            (void)r0;
            CHECK(m.q == 2 && fabs(m.lambda - m.D / 2.0) < 1e-12, "q 2, lambda D/2");
            CHECK(m.objective < m.objective_init - 0.3 * fabs(m.objective_init), "q=2 L falls");
            CHECK(e < 0.3 * sd, "q=2 reconstruction %g vs std %g", e, sd);
        }
        gpdm_model_free(&m);
    }
    /* lambda = 0 (GP-LVM): a held; W off: w stays 1; q = 1 works */
    {
        gpdm_learn_settings set;
        gpdm_learn_settings_init(&set);
        set.subsample = 4;
        snprintf(set.lambda_spec, sizeof set.lambda_spec, "0");
        set.use_w = 0;
        set.q = 1;
        set.max_iter = quick ? 10 : 40;
        gpdm_model m;
        gpdm_model_init(&m);
        prog pg = {0};
        int rc = learn(&s, ms, 1, &set, &m, &res, &pg, &err);
        if (CHECK(rc == 0, "lambda 0: %s", err.msg)) {
            CHECK(m.lambda == 0 && m.fix_a == 0xF, "lambda 0 holds a");
            for (int j = 0; j < 4; j++)
                CHECK(m.a[j] == set.a0[j], "a%d unchanged", j + 1);
            int ones = 1;
            for (int k = 0; k < m.D; k++)
                ones &= m.w[k] == 1.0;
            CHECK(ones && m.w_mode == GPDM_OBJ_W_OFF, "W off keeps w = 1");
            CHECK(m.objective < m.objective_init, "L falls (%g -> %g)", m.objective_init,
                  m.objective);
        }
        gpdm_model_free(&m);
    }
    /* closed-form W every 10 iterations, plain GPDM, b fully held */
    {
        gpdm_learn_settings set;
        gpdm_learn_settings_init(&set);
        set.subsample = 4;
        set.w_every = 10;
        snprintf(set.lambda_spec, sizeof set.lambda_spec, "1");
        set.fix_b = 0x7;
        set.b0[1] = 2.0;
        set.max_iter = quick ? 20 : 60;
        gpdm_model m;
        gpdm_model_init(&m);
        prog pg = {0};
        int rc = learn(&s, ms, 1, &set, &m, &res, &pg, &err);
        if (CHECK(rc == 0, "closed-form W: %s", err.msg)) {
            CHECK(m.w_mode == GPDM_OBJ_W_FIXED && res.w_updates >= 1, "W updates %d",
                  res.w_updates);
            CHECK(m.b[0] == 1.0 && m.b[1] == 2.0 && m.b[2] == set.b0[2], "b held");
            CHECK(m.lambda == 1.0, "lambda 1");
            int moved = 0;
            for (int k = 0; k < m.D; k++)
                moved += m.w[k] != 1.0;
            CHECK(moved == m.D, "every w_k updated (%d of %d)", moved, m.D);
            CHECK(m.objective < m.objective_init, "L falls");
            CHECK(pg.f_rose == 0, "reported L never rises across W updates");
        }
        gpdm_model_free(&m);
    }
    /* cancellation after 5 iterations keeps a valid best state */
    {
        gpdm_learn_settings set;
        gpdm_learn_settings_init(&set);
        set.subsample = 4;
        set.max_iter = 50;
        gpdm_model m;
        gpdm_model_init(&m);
        prog pg = {0};
        pg.cancel_at = 5;
        int rc = learn(&s, ms, 1, &set, &m, &res, &pg, &err);
        CHECK(rc == GPDM_ERR_CANCELLED, "cancel returns GPDM_ERR_CANCELLED (%d)", rc);
        CHECK(res.iterations == 5 && m.iterations == 5 && !strcmp(m.stop_reason, "cancelled"),
              "stopped at 5 (%d, %s)", res.iterations, m.stop_reason);
        CHECK(m.objective <= pg.last_f && m.objective < m.objective_init,
              "best state kept (%.17g, last report %.17g)", m.objective, pg.last_f);
        gpdm_err_clear(&err);
        CHECK(gpdm_model_check(&m, &err) == 0, "cancelled model valid");
        gpdm_model_free(&m);
    }
    /* iterations 0: the PCA start as it is */
    {
        gpdm_learn_settings set;
        gpdm_learn_settings_init(&set);
        set.subsample = 4;
        set.max_iter = 0;
        gpdm_model m;
        gpdm_model_init(&m);
        prog pg = {0};
        int rc = learn(&s, ms, 1, &set, &m, &res, &pg, &err);
        CHECK(rc == 0 && m.iterations == 0 && pg.calls == 0 && m.objective == m.objective_init,
              "0 iterations");
        gpdm_model_free(&m);
    }
    /* impossible settings */
    {
        struct {
            const char *what, *lambda;
            int q, sub, iters;
            const char *want;
        } bad[] = {
            {"q 0", "balanced", 0, 1, 10, "q = 0"},
            {"q > D", "balanced", 100, 4, 10, "larger than the pose dimension"},
            {"subsample 0", "balanced", 3, 0, 10, "subsampling 0"},
            {"lambda < 0", "-1", 3, 4, 10, "lambda '-1'"},
            {"lambda NaN", "nan", 3, 4, 10, "lambda 'nan'"},
            {"iterations < 0", "1", 3, 4, -1, "iterations -1"},
        };
        for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
            gpdm_learn_settings set;
            gpdm_learn_settings_init(&set);
            snprintf(set.lambda_spec, sizeof set.lambda_spec, "%s", bad[i].lambda);
            set.q = bad[i].q;
            set.subsample = bad[i].sub;
            set.max_iter = bad[i].iters;
            gpdm_model m;
            gpdm_model_init(&m);
            int rc = learn(&s, ms, 1, &set, &m, &res, NULL, &err);
            CHECK(rc == GPDM_ERR_INVALID && strstr(err.msg, bad[i].want), "%s: rc %d msg '%s'",
                  bad[i].what, rc, err.msg);
            CHECK(m.X == NULL && m.N == 0, "%s: model left freed", bad[i].what);
        }
    }
    /* the cl backend: either works or fails cleanly (no OpenCL backend yet) */
    {
        gpdm_learn_settings set;
        gpdm_learn_settings_init(&set);
        set.subsample = 4;
        set.max_iter = 3;
        snprintf(set.backend, sizeof set.backend, "cl");
        gpdm_model m;
        gpdm_model_init(&m);
        int rc = learn(&s, ms, 1, &set, &m, &res, NULL, &err);
        CHECK(rc == 0 || (rc != 0 && err.msg[0]), "cl backend: rc %d '%s'", rc, err.msg);
        printf("cl backend: %s\n", rc ? err.msg : "ran");
        if (rc == 0) { /* the driver does not know which backend it has: same run, same L */
            double fcl = m.objective;
            snprintf(set.backend, sizeof set.backend, "ref");
            gpdm_model_free(&m);
            rc = learn(&s, ms, 1, &set, &m, &res, NULL, &err);
            CHECK(rc == 0, "ref: %s", err.msg);
            printf("  3 iterations: L cl %.12g, ref %.12g\n", fcl, m.objective);
            CHECK_CLOSE(fcl, m.objective, 1e-6, 0, "cl vs ref L after 3 iterations");
        }
        gpdm_model_free(&m);
    }
    gpdm_learn_motions_free(&ms, 1);
    gpdm_skel_free(&s);
}

static void test_skeleton_mismatch(void)
{
    gpdm_err err;
    gpdm_skel s;
    gpdm_motion *ms = NULL;
    /* AMC and BVH mixed */
    const char *mixed[] = {test_data("cmu/07_01.amc"), test_data("bvh/10_01.bvh")};
    gpdm_err_clear(&err);
    int rc = gpdm_learn_load(test_data("cmu/07.asf"), mixed, 2, 120, 0, &s, &ms, &err);
    CHECK(rc == GPDM_ERR_MISMATCH && strstr(err.msg, "10_01.bvh"), "mixed: %s", err.msg);
    CHECK(ms == NULL, "nothing returned");
    /* two BVH files whose skeletons differ (a joint renamed) */
    size_t len;
    char *txt = test_read_file(test_data("bvh/10_01.bvh"), &len);
    if (!CHECK(txt != NULL, "read bvh")) return;
    char *at = strstr(txt, "rShin");
    if (at) at[1] = 'X';
    char path[512];
    snprintf(path, sizeof path, "%s/other.bvh", test_tmpdir());
    test_write_file(path, txt, len);
    free(txt);
    const char *two[] = {test_data("bvh/10_01.bvh"), path};
    gpdm_err_clear(&err);
    rc = gpdm_learn_load(NULL, two, 2, 0, 0, &s, &ms, &err);
    CHECK(rc == GPDM_ERR_MISMATCH && strstr(err.msg, "other.bvh") && strstr(err.msg, "skeleton"),
          "different skeletons: %s", err.msg);
    /* the same BVH twice is fine, and a BVH model learns */
    const char *same[] = {test_data("bvh/10_01.bvh"), test_data("bvh/10_01.bvh")};
    gpdm_err_clear(&err);
    rc = gpdm_learn_load(NULL, same, 2, 0, 0, &s, &ms, &err);
    CHECK(rc == 0, "same bvh twice: %s", err.msg);
    if (rc == 0) {
        CHECK(fabs(ms[0].frame_time - 1.0 / 120) < 1e-6, "BVH frame time kept");
        gpdm_learn_motions_free(&ms, 2);
        gpdm_skel_free(&s);
    }
    /* a bad motion file names FILE:LINE */
    char bad[512];
    snprintf(bad, sizeof bad, "%s/bad.amc", test_tmpdir());
    txt = test_read_file(test_data("cmu/07_01.amc"), &len);
    if (txt) {
        test_write_file(bad, txt, 3000);
        free(txt);
        const char *one[] = {bad};
        gpdm_err_clear(&err);
        rc = gpdm_learn_load(test_data("cmu/07.asf"), one, 1, 120, 0, &s, &ms, &err);
        CHECK(rc != 0 && strstr(err.msg, "bad.amc:"), "truncated amc: %s", err.msg);
    }
}

int main(void)
{
    test_require_data();
    const char *qe = getenv("GPDM_TEST_QUICK");
    quick = qe && *qe && strcmp(qe, "0");
    if (quick) printf("GPDM_TEST_QUICK: reduced iteration caps\n");
    test_main_0701();
    test_multi_seq();
    test_variants();
    test_skeleton_mismatch();
    return test_summary();
}
