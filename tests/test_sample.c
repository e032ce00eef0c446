/* test_sample: the sampling driver (sample.h) and the reference reconstruction (recon.h) on
 * a small model learned in the test from 07_01 (subsample 4, q = 3, 300 SCG iterations of
 * the reference learner; saved and reloaded through the model file).
 *
 *  - recon: mean = gpdm_model_reconstruct + pose mean (1e-12), sigma_Y^2 = a brute-force
 *    k(x,x) - k^T K_Y^-1 k with an explicit inverse (1e-9 relative), 1/b3 <= sigma^2 <=
 *    b1 + 1/b3, small at the training latents and -> b1 + 1/b3 far away.
 *  - main run: 200 chains x 120 frames (ref; 40 chains under GPDM_TEST_QUICK=1), written as
 *    BVH: every motion decodes, every BVH reads back (T finite frames, root at its place on
 *    the line), the decoded motions re-encoded with the model's codec give the driver's poses
 *    back (angles mod 360), the distance to the nearest training pose recomputed from them
 *    equals the driver's; motions differ from each other and from the training poses but
 *    stay close; the mean and spread of that distance and of sigma_Y^2 are printed.
 *  - tau: tau = 4 spreads the chains more than tau = 1 (latent spread across chains and the
 *    energy above the optimised trajectory), on 16 chains of 40 frames.
 *  - determinism (BVH + AMC, 2 states per chain; every AMC reads back on the ASF): the same
 *    seed twice gives byte-identical motion files and latent.csv and
 *    sample.json equal up to its "timings"; the first 7 chains of a 7-chain run equal those
 *    of a 20-chain run (random start frames, 1 vs 2 threads).
 *  - pooled warm-up: 3 pilot chains, then 9 (and 6) chains at the pilot's step size and
 *    mass: no warm-up of their own, the first 6 of 9 equal to a 6-chain run, acceptance
 *    > 0.5, the spread across chains and the height above the optimum within a factor 2 of
 *    the per-chain warm-up's at the same tau.
 *  - settings errors; cl backend when a device exists (fewer iterations; sane; the 7 chains
 *    of a 7-chain run byte-identical to the first 7 of a 16-chain run).
 */
#include <cblas.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>

#include "cl/cl_util.h"
#include "core/gpdm_linalg.h"
#include "model/kern_rbf.h"
#include "model/learn.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"
#include "model/model_io.h"
#include "mocap/pose.h"
#include "gen/recon.h"
#include "gen/sample.h"
#include "test_util.h"

static int quick;
static char g_tmp[256];

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

/* ---- model ------------------------------------------------------------------------------ */

static int make_model(gpdm_model *m, char *path, size_t n)
{
    const char *mot[1] = {test_data("cmu/07_01.amc")};
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.subsample = 4;
    set.q = 3;
    set.max_iter = quick ? 60 : 300;
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_model tmp;
    gpdm_model_init(&tmp);
    gpdm_learn_result lr;
    double t0 = now_s();
    int rc = gpdm_learn_files(test_data("cmu/07.asf"), mot, 1, &set, 0, NULL, NULL, &tmp, &lr, &err);
    if (!CHECK(rc == 0, "learn: %s", err.msg)) return rc;
    snprintf(path, n, "%s/m.gpdm", g_tmp);
    rc = gpdm_model_io_save(path, &tmp, &err);
    gpdm_model_free(&tmp);
    if (!CHECK(rc == 0, "save: %s", err.msg)) return rc;
    rc = gpdm_model_io_load(path, m, &err);
    CHECK(rc == 0, "load: %s", err.msg);
    printf("model: N %d D %d q %d, %d iterations, %.2f s; a4 %.4g, b = %.4g %.4g %.4g\n", m->N,
           m->D, m->q, lr.iterations, now_s() - t0, m->a[3], m->b[0], m->b[1], m->b[2]);
    return rc;
}

/* ---- recon ------------------------------------------------------------------------------- */

static void test_recon(const gpdm_model *m)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_recon r;
    if (!CHECK(gpdm_recon_init(&r, m, &err) == 0, "recon init: %s", err.msg)) return;
    const int N = m->N, D = m->D, q = m->q, P = N + 5;
    double *Xp = malloc((size_t)P * q * sizeof *Xp), *Xc = malloc((size_t)P * q * sizeof *Xc);
    double *Y = malloc((size_t)P * D * sizeof *Y), *Ym = malloc((size_t)P * D * sizeof *Ym);
    double *s2 = malloc((size_t)P * sizeof *s2);
    uint64_t st = 7;
    for (int p = 0; p < P; p++)
        for (int k = 0; k < q; k++) {
            double v = p < N ? m->X[p + (size_t)k * N] : 3.0 * test_urand(&st);
            if (p == P - 1) v = 1e3; /* far away */
            Xp[(size_t)p * q + k] = v;
            Xc[p + (size_t)k * P] = v;
        }
    CHECK(gpdm_recon_eval(&r, Xp, P, Y, P, s2, &err) == 0, "recon eval: %s", err.msg);
    CHECK(gpdm_model_reconstruct(m, Xc, P, Ym, &err) == 0, "model reconstruct: %s", err.msg);
    double wm = 0;
    for (int j = 0; j < D; j++)
        for (int p = 0; p < P; p++) {
            const double ref = Ym[p + (size_t)j * P] + m->codec.col_mean[j];
            wm = fmax(wm, fabs(Y[p + (size_t)j * P] - ref) / fmax(1, fabs(ref)));
        }
    CHECK(wm <= 1e-12, "mean = gpdm_model_reconstruct + mean (worst %.3g)", wm);
    /* brute force sigma^2 with an explicit inverse */
    double *K = malloc((size_t)N * N * sizeof *K), *Ki = malloc((size_t)N * N * sizeof *Ki);
    double *scr = malloc((size_t)N * sizeof *scr), *k = malloc((size_t)N * sizeof *k);
    gpdm_kern_rbf_compute(m->X, N, q, r.b, K, N, &err);
    gpdm_linalg_chol(N, K, N, GPDM_LINALG_JITTER_MAX_REL, scr, NULL, &err);
    gpdm_linalg_chol_inverse(N, K, N, Ki, N, &err);
    double ws = 0, s2_train = 0;
    int in_range = 1;
    for (int p = 0; p < P; p++) {
        for (int i = 0; i < N; i++) {
            double r2 = 0;
            for (int d = 0; d < q; d++) {
                double t = Xp[(size_t)p * q + d] - m->X[i + (size_t)d * N];
                r2 += t * t;
            }
            k[i] = r.b[0] * exp(-0.5 * r.b[1] * r2);
        }
        double quad = 0;
        for (int i = 0; i < N; i++)
            for (int j = 0; j < N; j++) quad += k[i] * Ki[i + (size_t)j * N] * k[j];
        double ref = r.b[0] + 1.0 / r.b[2] - quad;
        ws = fmax(ws, fabs(s2[p] - ref) / fabs(ref));
        in_range &= s2[p] >= 1.0 / r.b[2] && s2[p] <= r.b[0] + 1.0 / r.b[2] + 1e-12;
        if (p < N) s2_train = fmax(s2_train, s2[p]);
    }
    CHECK(ws <= 1e-9, "sigma2 = brute force k(x,x) - k^T K^-1 k (worst rel %.3g)", ws);
    CHECK(in_range, "1/b3 <= sigma2 <= b1 + 1/b3");
    CHECK(fabs(s2[P - 1] - r.kxx) <= 1e-12 * r.kxx, "far away: sigma2 = b1 + 1/b3 (%.6g vs %.6g)",
          s2[P - 1], r.kxx);
    CHECK(s2_train < 0.5 * r.kxx, "at the training latents sigma2 (max %.4g) is well below k(x,x) %.4g",
          s2_train, r.kxx);
    printf("recon: mean vs model_reconstruct %.2g, sigma2 vs brute force %.2g; sigma2 at training "
           "latents <= %.4g (1/b3 %.4g, k(x,x) %.4g)\n",
           wm, ws, s2_train, 1.0 / r.b[2], r.kxx);
    /* errors */
    gpdm_err_clear(&err);
    Xp[4] = NAN;
    CHECK(gpdm_recon_eval(&r, Xp, P, Y, P, s2, &err) == GPDM_ERR_NUMERIC, "NaN point refused");
    CHECK(gpdm_recon_eval(&r, Xp, P, Y, P - 1, s2, &err) == GPDM_ERR_INVALID, "ldy < P refused");
    gpdm_recon_free(&r);
    gpdm_recon_free(&r);
    free(Xp);
    free(Xc);
    free(Y);
    free(Ym);
    free(s2);
    free(K);
    free(Ki);
    free(scr);
    free(k);
}

/* ---- helpers ---------------------------------------------------------------------------- */

static int files_equal(const char *a, const char *b, const char *upto)
{
    size_t la, lb;
    char *fa = test_read_file(a, &la), *fb = test_read_file(b, &lb);
    int eq = fa && fb;
    if (eq && upto) {
        char *pa = strstr(fa, upto), *pb = strstr(fb, upto);
        eq = pa && pb && pa - fa == pb - fb && !memcmp(fa, fb, (size_t)(pa - fa));
    } else if (eq) {
        eq = la == lb && !memcmp(fa, fb, la);
    }
    free(fa);
    free(fb);
    return eq;
}

static int run_write(const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_settings *s,
                     const char *dir, gpdm_sample_result *res, double *secs)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    double t0 = now_s();
    int rc = gpdm_sample_run(m, s, res, &err);
    if (!CHECK(rc == 0, "sample run (%d chains): %s", s->chains, err.msg)) return rc;
    rc = gpdm_sample_write(dir, "m.gpdm", "07.asf", m, skel, s, res, &err);
    CHECK(rc == 0, "sample write: %s", err.msg);
    if (secs) *secs = now_s() - t0;
    return rc;
}

static double wrap180(double d)
{
    d = fmod(d, 360.0);
    if (d > 180) d -= 360;
    if (d < -180) d += 360;
    return d;
}

/* ---- main run ----------------------------------------------------------------------------- */

static void test_main_run(const gpdm_model *m, const gpdm_skel *skel)
{
    gpdm_sample_settings s;
    gpdm_sample_settings_init(&s);
    s.chains = quick ? 40 : 200;
    s.frames = 120;
    s.warmup = 3;
    s.iters = 2;
    s.leapfrog = 3;
    s.seed = 11;
    s.place = GPDM_SAMPLE_PLACE_LINE;
    char dir[512];
    snprintf(dir, sizeof dir, "%s/main/out", g_tmp); /* two levels: created */
    gpdm_sample_result res;
    gpdm_sample_result_init(&res);
    double secs = 0;
    if (run_write(m, skel, &s, dir, &res, &secs)) {
        gpdm_sample_result_free(&res);
        return;
    }
    const int C = s.chains, T = s.frames, D = m->D, M = res.M;
    printf("main run: %d chains x %d frames, %d+%d iterations x %d leapfrog: %.2f s (opt %.2f, "
           "hmc %.2f, recon %.2f, write %.2f); accept %.3f (harmonic %.3f), %ld divergences, "
           "eps %.4g\n",
           C, T, s.warmup, s.iters, s.leapfrog, secs, res.t_opt, res.t_hmc, res.t_recon,
           res.t_write, res.hmc.mean_accept, res.hmc.hmean_accept, res.hmc.total_divergences,
           res.hmc.eps);
    printf("  nearest training pose (deg, per frame): mean %.4f sd %.4f min %.4f max %.4f; "
           "per-motion means sd %.4f\n",
           res.nearest_stat.mean, res.nearest_stat.sd, res.nearest_stat.min, res.nearest_stat.max,
           res.chain_nearest_stat.sd);
    printf("  sigma_Y^2 (per frame): mean %.5g sd %.5g min %.5g max %.5g (1/b3 %.5g)\n",
           res.sigma2_stat.mean, res.sigma2_stat.sd, res.sigma2_stat.min, res.sigma2_stat.max,
           1.0 / m->b[2]);
    CHECK(M == C && res.fallbacks == 0, "one motion per chain, no fallback");
    CHECK(res.hmc.mean_accept > 0.2, "chains move (accept %.3f)", res.hmc.mean_accept);
    /* read every file back; re-encode the AMC motions */
    gpdm_motion *amc = calloc((size_t)C, sizeof *amc);
    const gpdm_motion **ap = calloc((size_t)C, sizeof *ap);
    int bvh_ok = 0, amc_ok = 0;
    gpdm_err err;
    for (int o = 0; o < C; o++) {
        char name[64], path[700];
        gpdm_sample_file_name(&res, o, "bvh", name, sizeof name);
        snprintf(path, sizeof path, "%s/%s", dir, name);
        gpdm_skel bs;
        gpdm_motion bm;
        gpdm_err_clear(&err);
        if (gpdm_bvh_read(path, &bs, &bm, &err) == 0) {
            int fin = 1;
            for (size_t i = 0; i < (size_t)bm.nframes * bm.nchan; i++) fin &= isfinite(bm.data[i]);
            /* the root starts at the chain's place on the line */
            double p0[3];
            gpdm_pose_root_position(&bs, bm.data, p0);
            bvh_ok += bm.nframes == T && fin &&
                      fabs(p0[0] - res.motion[o].start_x) < 1e-9 * fmax(1, fabs(p0[0])) &&
                      fabs(p0[2] - res.motion[o].start_z) < 1e-9 * fmax(1, fabs(p0[2]));
            gpdm_skel_free(&bs);
            gpdm_motion_free(&bm);
        } else if (o < 3) {
            printf("  bvh read: %s\n", err.msg);
        }
        gpdm_err_clear(&err);
        if (gpdm_sample_decode(m, skel, &res, o, &amc[o], &err) == 0 && amc[o].nframes == T)
            amc_ok++;
        ap[o] = &amc[o];
    }
    CHECK(bvh_ok == C, "every BVH reads back with %d finite frames at its place (%d of %d)", T,
          bvh_ok, C);
    CHECK(amc_ok == C, "every motion decodes on the ASF skeleton (%d of %d)", amc_ok, C);
    if (amc_ok == C) {
        gpdm_pose_data pd;
        gpdm_pose_data_init(&pd);
        gpdm_err_clear(&err);
        /* the decoded frames are the model's (already subsampled) frames: encode with step 1 */
        gpdm_pose_codec c1 = m->codec;
        c1.step = 1;
        c1.frame_time = m->codec.frame_time * m->codec.step;
        int rc = gpdm_pose_codec_apply(&c1, skel, ap, C, &pd, &err);
        if (CHECK(rc == 0 && pd.N == C * T && pd.D == D, "re-encode the decoded motions: %s", err.msg)) {
            double wa = 0, wn = 0, pair_min = INFINITY;
            const int MT = C * T;
            for (int j = 0; j < D; j++) {
                gpdm_pose_role role = m->codec.col_role[j];
                for (int p = 0; p < MT; p++) {
                    if (role == GPDM_POSE_ROOT_VEL && p % T == 0) continue; /* row 0 repeats row 1 */
                    double got = pd.Y[p + (size_t)j * MT] + m->codec.col_mean[j];
                    double ref = res.poses[p + (size_t)j * MT];
                    double e = role == GPDM_POSE_ROOT_VEL ? got - ref : wrap180(got - ref);
                    wa = fmax(wa, fabs(e));
                }
            }
            CHECK(wa < 1e-8, "decode -> encode gives the poses back (worst %.3g)", wa);
            /* nearest training pose from the re-encoded poses */
            int na = 0;
            for (int j = 0; j < D; j++)
                na += m->codec.col_role[j] == GPDM_POSE_ROOT_ROT || m->codec.col_role[j] == GPDM_POSE_ANGLE;
            double sum = 0;
            for (int p = 0; p < MT; p++) {
                double best = INFINITY;
                for (int i = 0; i < m->N; i++) {
                    double d2 = 0;
                    for (int j = 0; j < D; j++) {
                        gpdm_pose_role role = m->codec.col_role[j];
                        if (role != GPDM_POSE_ROOT_ROT && role != GPDM_POSE_ANGLE) continue;
                        double t = wrap180(pd.Y[p + (size_t)j * MT] + m->codec.col_mean[j] -
                                           m->codec.col_mean[j] - m->Y[i + (size_t)j * m->N]);
                        d2 += t * t;
                    }
                    best = fmin(best, d2);
                }
                double dist = sqrt(best / na);
                sum += dist;
                wn = fmax(wn, fabs(dist - res.nearest[p]));
            }
            CHECK(wn < 1e-6, "nearest-pose distance recomputed from the decoded motions (worst diff %.3g)", wn);
            /* motions differ from each other: RMS pose difference of neighbouring chains */
            for (int c = 0; c + 1 < C; c++) {
                double ss = 0;
                for (int j = 0; j < D; j++)
                    for (int t = 0; t < T; t++) {
                        double d = res.poses[c * T + t + (size_t)j * MT] -
                                   res.poses[(c + 1) * T + t + (size_t)j * MT];
                        ss += d * d;
                    }
                pair_min = fmin(pair_min, sqrt(ss / (D * T)));
            }
            printf("  neighbouring chains: smallest RMS pose difference %.4g\n", pair_min);
            CHECK(pair_min > 1e-3, "motions differ from each other (min RMS %.3g)", pair_min);
            CHECK(res.nearest_stat.mean > 0.05, "motions differ from the training poses (%.3g deg)",
                  res.nearest_stat.mean);
            CHECK(res.nearest_stat.mean < 10 && res.chain_nearest_stat.max < 15,
                  "but stay close to them (mean %.3g deg, worst motion %.3g deg)",
                  res.nearest_stat.mean, res.chain_nearest_stat.max);
            (void)sum;
        }
        gpdm_pose_data_free(&pd);
    }
    CHECK(res.sigma2_stat.min >= 1.0 / m->b[2] && res.sigma2_stat.max <= m->b[0] + 1.0 / m->b[2],
          "sigma2 within [1/b3, b1 + 1/b3]");
    for (int o = 0; o < C; o++) gpdm_motion_free(&amc[o]);
    free(amc);
    free(ap);
    char path[700];
    snprintf(path, sizeof path, "%s/sample.json", dir);
    size_t len;
    char *js = test_read_file(path, &len);
    CHECK(js && strstr(js, "\"nearest_training_pose_deg\"") && strstr(js, "\"timings\"") &&
              strstr(js, "\"hmean_accept\"") && js[len - 2] == '}',
          "sample.json written");
    free(js);
    snprintf(path, sizeof path, "%s/latent.csv", dir);
    js = test_read_file(path, &len);
    int lines = 0;
    for (size_t i = 0; js && i < len; i++) lines += js[i] == '\n';
    CHECK(lines == 1 + C * T, "latent.csv has a header and %d rows (%d lines)", C * T, lines);
    free(js);
    gpdm_sample_result_free(&res);
}

/* ---- tau --------------------------------------------------------------------------------- */

static void spread_of(const gpdm_sample_result *r, double *lat_sd, double *egap)
{
    const int C = r->C, T = r->T, q = r->q;
    double ss = 0;
    for (int t = 2; t < T; t++)
        for (int k = 0; k < q; k++) {
            double mean = 0, v = 0;
            for (int c = 0; c < C; c++) mean += r->latent[((size_t)c * T + t) * q + k];
            mean /= C;
            for (int c = 0; c < C; c++) {
                double d = r->latent[((size_t)c * T + t) * q + k] - mean;
                v += d * d;
            }
            ss += v / (C - 1);
        }
    *lat_sd = sqrt(ss / ((T - 2) * q));
    double g = 0;
    for (int c = 0; c < C; c++) g += r->motion[c].E - r->opt_E[0];
    *egap = g / C;
}

static void test_tau(const gpdm_model *m, const gpdm_skel *skel)
{
    (void)skel;
    double sd[2], gap[2], near[2];
    const double taus[2] = {1, 4};
    for (int i = 0; i < 2; i++) {
        gpdm_sample_settings s;
        gpdm_sample_settings_init(&s);
        s.chains = 16;
        s.frames = 40;
        s.warmup = quick ? 25 : 40;
        s.iters = quick ? 10 : 20;
        s.leapfrog = 8;
        s.tau = taus[i];
        s.seed = 3;
        gpdm_sample_result res;
        gpdm_sample_result_init(&res);
        gpdm_err err;
        gpdm_err_clear(&err);
        double t0 = now_s();
        if (!CHECK(gpdm_sample_run(m, &s, &res, &err) == 0, "tau %g run: %s", taus[i], err.msg))
            return;
        spread_of(&res, &sd[i], &gap[i]);
        near[i] = res.nearest_stat.mean;
        printf("tau %g: latent sd across chains %.5g, E - E_opt %.4g (n/2 tau = %.4g), nearest "
               "%.4f deg, sigma2 mean %.5g, accept %.3f, R-hat(log p) %.3f, %.2f s\n",
               taus[i], sd[i], gap[i], 0.5 * res.n * taus[i], near[i], res.sigma2_stat.mean,
               res.hmc.mean_accept, res.rhat_logp, now_s() - t0);
        gpdm_sample_result_free(&res);
    }
    CHECK(sd[1] > 1.2 * sd[0], "tau 4 spreads the latents more (%.4g vs %.4g)", sd[1], sd[0]);
    CHECK(gap[1] > 1.5 * gap[0], "tau 4 sits higher in energy (%.4g vs %.4g)", gap[1], gap[0]);
}

/* ---- pooled warm-up ---------------------------------------------------------------------- */

/* sample.h POOLED WARM-UP: P = 3 pilot chains warm up, then 9 (and 6) chains sample at the
 * pilot's step size and mass: no warm-up of their own, chain c's output the same for C = 6
 * and 9, the cost counted, the acceptance near the pilot's target, and the chains as
 * spread as those of the per-chain warm-up at the same tau (same target). */
static void test_pool(const gpdm_model *m)
{
    gpdm_sample_settings s;
    gpdm_sample_settings_init(&s);
    s.frames = 40;
    s.warmup = 40;
    s.iters = 6;
    s.leapfrog = 8;
    s.tau = 4;
    s.seed = 5;
    s.threads = 1;
    gpdm_sample_result r[3];
    const int C[3] = {9, 6, 9}, pool[3] = {3, 3, 0};
    gpdm_err err;
    for (int i = 0; i < 3; i++) {
        gpdm_sample_result_init(&r[i]);
        s.chains = C[i];
        s.pool = pool[i];
        if (!CHECK(gpdm_sample_run(m, &s, &r[i], &err) == 0, "pool run %d: %s", i, err.msg)) {
            for (int k = 0; k < i; k++) gpdm_sample_result_free(&r[k]);
            return;
        }
    }
    const gpdm_sample_result *a = &r[0], *b = &r[1], *per = &r[2];
    CHECK(a->pool_chains == 3 && b->pool_chains == 3 && per->pool_chains == 0 && a->pool_eps > 0,
          "pool: 3 pilot chains (%d %d), eps %g", a->pool_chains, b->pool_chains, a->pool_eps);
    int same_eps = 1;
    long wdiv = 0;
    for (int c = 0; c < a->C; c++) {
        same_eps &= a->chain[c].eps == a->pool_eps;
        wdiv += a->chain[c].warmup_divergences;
    }
    CHECK(same_eps && wdiv == 0, "pool: every chain at the pilot's step size, no warm-up of its own");
    const long lmax = (long)ceil(1.2 * s.leapfrog) + 1;
    CHECK(a->hmc.energy_calls <= s.iters * lmax && per->hmc.energy_calls > s.warmup * s.leapfrog / 2,
          "pool: %ld energy calls for the chains (<= %ld), %ld with their own warm-up",
          a->hmc.energy_calls, s.iters * lmax, per->hmc.energy_calls);
    CHECK(a->pool_calls > s.warmup * s.leapfrog / 2, "pool: the pilot's warm-up ran (%ld calls)",
          a->pool_calls);
    const size_t nb = sizeof(double) * (size_t)b->C * b->T * b->q;
    CHECK(!memcmp(a->latent, b->latent, nb), "pool: the first 6 chains of 9 equal a 6-chain run");
    CHECK(memcmp(a->latent, per->latent, nb) != 0, "pool: differs from the per-chain warm-up");
    CHECK(a->hmc.mean_accept > 0.5, "pool: acceptance %.3f at the pilot's step size (per-chain %.3f)",
          a->hmc.mean_accept, per->hmc.mean_accept);
    double sd_a, sd_p, gap_a, gap_p;
    spread_of(a, &sd_a, &gap_a);
    spread_of(per, &sd_p, &gap_p);
    printf("pool: latent sd across chains %.5g (per-chain warm-up %.5g), E - E_opt %.4g (%.4g), "
           "accept %.3f (%.3f), chain evaluations %ld vs %ld\n", sd_a, sd_p, gap_a, gap_p,
           a->hmc.mean_accept, per->hmc.mean_accept,
           a->hmc.energy_calls * a->C + a->pool_calls * a->pool_chains,
           per->hmc.energy_calls * per->C);
    CHECK(sd_a > 0.5 * sd_p && sd_a < 2 * sd_p, "pool: the chains as spread as with their own "
          "warm-up (%.4g vs %.4g)", sd_a, sd_p);
    CHECK(gap_a > 0.5 * gap_p && gap_a < 2 * gap_p, "pool: at the same height above the optimum "
          "(%.4g vs %.4g)", gap_a, gap_p);
    for (int i = 0; i < 3; i++) gpdm_sample_result_free(&r[i]);
    /* more pilots than chains: P = C */
    s.chains = 2;
    s.pool = 20;
    s.warmup = 20;
    gpdm_sample_result one;
    gpdm_sample_result_init(&one);
    CHECK(gpdm_sample_run(m, &s, &one, &err) == 0 && one.pool_chains == 2, "pool 20 of 2 chains: %s",
          err.msg);
    gpdm_sample_result_free(&one);
    s.pool = -1;
    CHECK(gpdm_sample_settings_check(&s, &err) == GPDM_ERR_INVALID, "pool -1 refused: %s", err.msg);
}

/* ---- determinism ------------------------------------------------------------------------- */

static void test_determinism(const gpdm_model *m, const gpdm_skel *skel)
{
    gpdm_sample_settings s;
    gpdm_sample_settings_init(&s);
    s.chains = 7;
    s.frames = 40;
    s.warmup = 25; /* >= 20: the mass matrix is adapted too */
    s.iters = 5;
    s.leapfrog = 5;
    s.seed = 5;
    s.start_frame = GPDM_SAMPLE_START_RANDOM;
    s.threads = 2;
    s.draws_out = 2;
    s.formats = GPDM_SAMPLE_FMT_BVH | GPDM_SAMPLE_FMT_AMC;
    char d1[512], d2[512], d3[512];
    snprintf(d1, sizeof d1, "%s/det1", g_tmp);
    snprintf(d2, sizeof d2, "%s/det2", g_tmp);
    snprintf(d3, sizeof d3, "%s/det3", g_tmp);
    gpdm_sample_result r1, r2, r3;
    gpdm_sample_result_init(&r1);
    gpdm_sample_result_init(&r2);
    gpdm_sample_result_init(&r3);
    if (run_write(m, skel, &s, d1, &r1, NULL) || run_write(m, skel, &s, d2, &r2, NULL)) goto out;
    s.chains = 20;
    s.threads = 1;
    if (run_write(m, skel, &s, d3, &r3, NULL)) goto out;
    {
        int same12 = 1, same13 = 1, valid = 1, distinct = 0, amc_ok = 0;
        for (int o = 0; o < r1.M; o++) {
            char name[64], a[700], b[700], c[700];
            gpdm_sample_file_name(&r1, o, "bvh", name, sizeof name);
            snprintf(a, sizeof a, "%s/%s", d1, name);
            snprintf(b, sizeof b, "%s/%s", d2, name);
            snprintf(c, sizeof c, "%s/%s", d3, name);
            same12 &= files_equal(a, b, NULL);
            same13 &= files_equal(a, c, NULL);
            gpdm_sample_file_name(&r1, o, "amc", name, sizeof name);
            snprintf(a, sizeof a, "%s/%s", d1, name);
            snprintf(b, sizeof b, "%s/%s", d2, name);
            snprintf(c, sizeof c, "%s/%s", d3, name);
            same12 &= files_equal(a, b, NULL);
            same13 &= files_equal(a, c, NULL);
            gpdm_motion am;
            gpdm_err e2;
            gpdm_err_clear(&e2);
            int ok = gpdm_amc_read(a, skel, &am, &e2) == 0 && am.nframes == r1.T;
            amc_ok += ok;
            if (ok) gpdm_motion_free(&am);
        }
        CHECK(amc_ok == r1.M, "every AMC reads back on the ASF (%d of %d)", amc_ok, r1.M);
        for (int c = 0; c < r3.C; c++) {
            int K = r3.chain[c].start_frame;
            valid &= K >= 0 && K + 1 < m->N; /* one training sequence */
            valid &= r3.latent[(size_t)(2 * c) * r3.T * r3.q] == m->X[K];
            distinct += c > 0 && K != r3.chain[0].start_frame;
        }
        CHECK(r1.M == 14 && r3.M == 40, "two states per chain written");
        CHECK(valid, "random start frames are valid training frames and start the trajectories");
        CHECK(distinct > 0, "random start frames differ between chains (%d of 19 differ)", distinct);
        CHECK(same12, "same seed: byte-identical motion files");
        char a[700], b[700], c[700];
        snprintf(a, sizeof a, "%s/latent.csv", d1);
        snprintf(b, sizeof b, "%s/latent.csv", d2);
        CHECK(files_equal(a, b, NULL), "same seed: byte-identical latent.csv");
        snprintf(a, sizeof a, "%s/sample.json", d1);
        snprintf(b, sizeof b, "%s/sample.json", d2);
        CHECK(files_equal(a, b, "\"timings\""), "same seed: sample.json equal up to its timings");
        CHECK(same13, "chains 0..6 of a 20-chain run (1 thread) = the 7-chain run (2 threads)");
        /* latent.csv of the 7-chain run is a prefix of the 20-chain one */
        snprintf(a, sizeof a, "%s/latent.csv", d1);
        snprintf(c, sizeof c, "%s/latent.csv", d3);
        size_t la, lc;
        char *fa = test_read_file(a, &la), *fc = test_read_file(c, &lc);
        CHECK(fa && fc && la < lc && !memcmp(fa, fc, la), "latent.csv rows of chains 0..6 equal");
        free(fa);
        free(fc);
        int hmc_same = 1;
        for (int cc = 0; cc < 7; cc++)
            hmc_same &= r1.chain[cc].eps == r3.chain[cc].eps &&
                        r1.chain[cc].accept_rate == r3.chain[cc].accept_rate;
        CHECK(hmc_same, "per-chain step sizes and acceptance equal in both runs");
    }
out:
    gpdm_sample_result_free(&r1);
    gpdm_sample_result_free(&r2);
    gpdm_sample_result_free(&r3);
}

/* ---- settings ------------------------------------------------------------------------------ */

static void test_settings(const gpdm_model *m)
{
    gpdm_sample_settings s;
    gpdm_sample_result res;
    gpdm_sample_result_init(&res);
    gpdm_err err;
    struct {
        const char *what;
        int field, value;
    } bad[] = {{"chains 0", 0, 0},   {"frames 2", 1, 2},   {"iters 0", 2, 0},
               {"leapfrog 0", 3, 0}, {"warmup -1", 4, -1}, {"draws > iters", 5, 1000},
               {"start frame at the end of the sequence", 6, 0}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        gpdm_sample_settings_init(&s);
        s.iters = 10;
        switch (bad[i].field) {
        case 0: s.chains = bad[i].value; break;
        case 1: s.frames = bad[i].value; break;
        case 2: s.iters = bad[i].value; break;
        case 3: s.leapfrog = bad[i].value; break;
        case 4: s.warmup = bad[i].value; break;
        case 5: s.draws_out = bad[i].value; break;
        case 6: s.start_frame = m->N - 1; break;
        }
        gpdm_err_clear(&err);
        int rc = gpdm_sample_run(m, &s, &res, &err);
        CHECK(rc == GPDM_ERR_INVALID && err.msg[0] && !strchr(err.msg, '\n') && !res.poses,
              "%s refused: %s", bad[i].what, err.msg);
    }
    gpdm_sample_settings_init(&s);
    s.tau = NAN;
    CHECK(gpdm_sample_settings_check(&s, NULL) == GPDM_ERR_INVALID, "tau NaN refused");
    gpdm_sample_settings_init(&s);
    s.draws_out = 2;
    s.keep_draws = 0;
    CHECK(gpdm_sample_settings_check(&s, NULL) == GPDM_ERR_INVALID, "draws > 1 without kept draws");
    gpdm_sample_result_free(&res);
    gpdm_sample_result_free(&res);
}

/* ---- cl ------------------------------------------------------------------------------------- */

static void test_cl(const gpdm_model *m, const gpdm_skel *skel)
{
    gpdm_cl_devices dl;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (gpdm_cl_devices_list(&dl, &err) != 0 || dl.ndev == 0) {
        printf("cl: no OpenCL device, skipped\n");
        gpdm_cl_devices_free(&dl);
        return;
    }
    gpdm_cl_devices_free(&dl);
    gpdm_sample_settings s;
    gpdm_sample_settings_init(&s);
    s.backend = GPDM_SAMPLE_CL;
    s.chains = 16;
    s.frames = 120;
    s.warmup = 3;
    s.iters = 2;
    s.leapfrog = 3;
    s.seed = 11;
    char d1[512], d2[512];
    snprintf(d1, sizeof d1, "%s/cl1", g_tmp);
    snprintf(d2, sizeof d2, "%s/cl2", g_tmp);
    gpdm_sample_result r1, r2;
    gpdm_sample_result_init(&r1);
    gpdm_sample_result_init(&r2);
    double secs = 0;
    gpdm_err_clear(&err);
    int rc = gpdm_sample_run(m, &s, &r1, &err);
    if (rc == GPDM_ERR_UNSUPPORTED || rc == GPDM_ERR_NO_OPENCL) {
        printf("cl: not available (%s), skipped\n", err.msg);
        return;
    }
    gpdm_sample_result_free(&r1);
    if (run_write(m, skel, &s, d1, &r1, &secs)) goto out;
    s.chains = 7;
    if (run_write(m, skel, &s, d2, &r2, NULL)) goto out;
    printf("cl run (%s): %d chains x %d frames: %.2f s; accept %.3f, nearest %.4f deg, sigma2 "
           "mean %.5g\n",
           r1.backend_desc, r1.C, s.frames, secs, r1.hmc.mean_accept, r1.nearest_stat.mean,
           r1.sigma2_stat.mean);
    CHECK(r1.hmc.mean_accept > 0.2 && r1.fallbacks == 0, "cl: chains move, no fallback");
    CHECK(r1.nearest_stat.mean > 0.05 && r1.nearest_stat.mean < 10, "cl: close to the training poses");
    {
        int same = 1;
        for (int o = 0; o < r2.M; o++) {
            char name[64], a[700], b[700];
            gpdm_sample_file_name(&r2, o, "bvh", name, sizeof name);
            snprintf(a, sizeof a, "%s/%s", d1, name);
            snprintf(b, sizeof b, "%s/%s", d2, name);
            same &= files_equal(a, b, NULL);
        }
        CHECK(same, "cl: chains 0..6 of a 7-chain run = those of the 16-chain run (byte-identical)");
    }
out:
    gpdm_sample_result_free(&r1);
    gpdm_sample_result_free(&r2);
}

int main(void)
{
    test_require_data();
    const char *qe = getenv("GPDM_TEST_QUICK");
    quick = qe && *qe && strcmp(qe, "0");
    if (quick) printf("GPDM_TEST_QUICK: fewer chains and iterations\n");
    if (!getenv("OPENBLAS_NUM_THREADS")) openblas_set_num_threads(1);
    snprintf(g_tmp, sizeof g_tmp, "%s", test_tmpdir());
    gpdm_model m;
    gpdm_model_init(&m);
    char mpath[600];
    if (make_model(&m, mpath, sizeof mpath) != 0) return test_summary();
    gpdm_skel skel;
    gpdm_err err;
    gpdm_err_clear(&err);
    char used[GPDM_MODEL_PATH_MAX];
    int rc = gpdm_sample_load_skeleton(&m, mpath, NULL, &skel, used, &err);
    if (CHECK(rc == 0, "skeleton: %s", err.msg)) {
        CHECK(strstr(used, "07.asf") != NULL, "the model's skeleton (%s)", used);
        test_recon(&m);
        test_settings(&m);
        test_main_run(&m, &skel);
        test_tau(&m, &skel);
        test_pool(&m);
        test_determinism(&m, &skel);
        test_cl(&m, &skel);
        gpdm_skel_free(&skel);
    }
    gpdm_model_free(&m);
    return test_summary();
}
