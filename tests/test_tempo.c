/* test_tempo: THE TEMPO of crowd.h - every agent replayed on its own clock. The clock:
 * tau(0) = 0, a clip that is not cyclic ends on time (tau(L) = L), the rate is tau's
 * derivative and stays positive, a cyclic clip's pace lies in 1 +- A, the draws depend only
 * on (seed, chain) and differ between chains. A crowd of the kick 10_03 with and without the
 * tempo (same seed, so the same sampled states): the warped latents and poses are the
 * unwarped ones interpolated at tau(t), the root velocity columns also scaled by the rate. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "crowd/crowd.h"
#include "model/learn.h"
#include "mocap/mocap.h"
#include "test_util.h"

enum { LEN = 181 };

static void test_clock(void)
{
    double tau[LEN], rate[LEN], tau2[LEN], rate2[LEN];
    const double A = 0.2;
    int differ = 0;
    for (int cyc = 0; cyc < 2; cyc++)
        for (int chain = 0; chain < 40; chain++) {
            gpdm_crowd_tempo_clock(A, cyc, 7, chain, LEN, tau, rate);
            gpdm_crowd_tempo_clock(A, cyc, 7, chain, LEN, tau2, rate2);
            CHECK(!memcmp(tau, tau2, sizeof tau) && !memcmp(rate, rate2, sizeof rate),
                  "clock: same (seed, chain), same clock");
            double worst_d = 0, minrate = INFINITY;
            for (int t = 1; t + 1 < LEN; t++) {
                worst_d = fmax(worst_d, fabs((tau[t + 1] - tau[t - 1]) / 2 - rate[t]));
                minrate = fmin(minrate, rate[t]);
            }
            CHECK(tau[0] == 0, "clock: starts at 0");
            CHECK(worst_d < 2e-3, "clock: rate = tau' (central difference off by %g)", worst_d);
            CHECK(minrate > 0, "clock: moves forward (rate >= %g)", minrate);
            if (!cyc) {
                CHECK(fabs(tau[LEN - 1] - (LEN - 1)) < 1e-9, "clock: not cyclic, ends on time (%g)",
                      tau[LEN - 1]);
                CHECK(minrate >= 1 - 1.5 * A - 1e-12, "clock: not cyclic, rate >= 1 - 1.5 A");
            } else {
                const double pace = tau[LEN - 1] / (LEN - 1);
                CHECK(pace >= 1 - A - 1e-12 && pace <= 1 + A + 1e-12, "clock: pace %g in 1 +- A",
                      pace);
            }
            if (chain > 0) {
                gpdm_crowd_tempo_clock(A, cyc, 7, chain - 1, LEN, tau2, rate2);
                differ += memcmp(tau, tau2, sizeof tau) != 0;
            }
        }
    CHECK(differ == 2 * 39, "clock: every chain its own (%d of 78 differ)", differ);
}

static void test_kick(void)
{
    const char *mot[1] = {test_data("cmu/10_03.amc")};
    gpdm_learn_settings ls;
    gpdm_learn_settings_init(&ls);
    ls.subsample = 2;
    ls.max_iter = 20;
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_learn_result lr;
    gpdm_err err;
    if (!CHECK(gpdm_learn_files(test_data("cmu/10.asf"), mot, 1, &ls, 0, NULL, NULL, &m, &lr,
                                &err) == 0,
               "learn: %s", err.msg))
        return;
    gpdm_skel skel;
    gpdm_motion tmp;
    CHECK(gpdm_mocap_load(test_data("cmu/10.asf"), mot[0], &skel, &tmp, &err) == 0, "skeleton");
    gpdm_motion_free(&tmp);
    gpdm_crowd_settings s;
    gpdm_crowd_settings_init(&s);
    s.agents = 3;
    s.sample.warmup = 4;
    s.sample.iters = 2;
    s.sample.leapfrog = 3;
    s.sample.threads = 1;
    s.max_drift = 0;
    s.foot_lock = 0;
    gpdm_crowd c0, c1;
    gpdm_crowd_init(&c0);
    gpdm_crowd_init(&c1);
    s.tempo = 0;
    int ok = CHECK(gpdm_crowd_build(&m, &skel, &s, &c0, &err) == 0, "crowd, no tempo: %s", err.msg);
    s.tempo = 0.2;
    ok &= CHECK(gpdm_crowd_build(&m, &skel, &s, &c1, &err) == 0, "crowd, tempo: %s", err.msg);
    if (ok && CHECK(c0.res.T == c1.res.T && c1.res.T == c1.len && !c1.cycle.cyclic,
                    "kick: not cyclic, as many frames sampled as shown (%d)", c1.res.T)) {
        const int T = c1.res.T, q = c1.res.q, D = c1.res.D;
        const size_t MT = (size_t)c1.res.M * T;
        double *tau = malloc(sizeof(double) * T), *rate = malloc(sizeof(double) * T);
        double wl = 0, wp = 0, wv = 0;
        int nvel = 0;
        for (int i = 0; i < c1.n; i++) {
            gpdm_crowd_tempo_clock(0.2, 0, c1.src_seed[i], c1.src_chain[i], T, tau, rate);
            for (int t = 0; t < T; t++) {
                const int t0 = (int)floor(tau[t]), t1 = t0 + 1 < T ? t0 + 1 : t0;
                const double f = tau[t] - t0;
                for (int k = 0; k < q; k++) {
                    const double *v = c0.res.latent + (size_t)i * T * q + k;
                    const double want = (1 - f) * v[(size_t)t0 * q] + f * v[(size_t)t1 * q];
                    wl = fmax(wl, fabs(c1.res.latent[((size_t)i * T + t) * q + k] - want));
                }
                for (int j = 0; j < D; j++) {
                    const double *v = c0.res.poses + (size_t)i * T + (size_t)j * MT;
                    double want = (1 - f) * v[t0] + f * v[t1];
                    const int vel = m.codec.col_role[j] == GPDM_POSE_ROOT_VEL;
                    if (vel) want *= rate[t];
                    const double got = c1.res.poses[(size_t)i * T + t + (size_t)j * MT];
                    if (vel) {
                        wv = fmax(wv, fabs(got - want));
                        nvel += t == 0 && i == 0;
                    } else {
                        wp = fmax(wp, fabs(got - want));
                    }
                }
            }
        }
        CHECK(wl < 1e-12 && wp < 1e-12, "kick: latents (%g) and poses (%g) interpolated at tau",
              wl, wp);
        CHECK(nvel > 0 && wv < 1e-12, "kick: %d root velocity columns scaled by the rate (%g)",
              nvel, wv);
        free(tau);
        free(rate);
    }
    gpdm_crowd_free(&c0);
    gpdm_crowd_free(&c1);
    s.tempo = 0.6;
    CHECK(gpdm_crowd_build(&m, &skel, &s, &c1, &err) == GPDM_ERR_INVALID, "tempo 0.6 refused");
    gpdm_skel_free(&skel);
    gpdm_model_free(&m);
}

int main(void)
{
    test_clock();
    struct stat sb;
    if (stat(test_data("cmu/10_03.amc"), &sb) == 0)
        test_kick();
    else
        printf("SKIP (crowd part): no data folder\n");
    return test_summary();
}
