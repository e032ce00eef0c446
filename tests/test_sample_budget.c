/* test_sample_budget: the TIME BUDGET's cost model and choice (sample.h,
 * gpdm_sample_budget_predict / _pick: pure functions, no data) and the PRESETS of `gpdm
 * sample` and `gpdm crowd` (balanced is the defaults exactly; fast < balanced < best). */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "crowd/crowd.h"
#include "gen/sample.h"
#include "test_util.h"

/* A pooled job like the crowd's 100 agents on 2 cores: 13 pilots, 20 + 3 iterations. */
static gpdm_sample_budget_job pooled_job(void)
{
    gpdm_sample_budget_job j;
    memset(&j, 0, sizeof j);
    j.budget_s = 100;
    j.spent_s = 0.5;
    j.eval_warm_s = 0.01;
    j.eval_all_s = 0.05;
    j.evals_per_iter = 12;
    j.pooled = 1;
    j.pilot_iters = 16;
    j.adapt_mass = 1;
    j.warmup = 20;
    j.iters = 3;
    j.min_warmup = 10;
    j.min_iters = 1;
    return j;
}

static void test_predict(void)
{
    gpdm_sample_budget_job j = pooled_job();
    /* pilot: 1 start + 4 search + 12 (20 + 16); agents: 1 start + 12 x 3 */
    CHECK_CLOSE(gpdm_sample_budget_predict(&j, 20, 3), 0.5 + 437 * 0.01 + 37 * 0.05, 1e-12, 0,
                "pooled 20 + 3");
    CHECK_CLOSE(gpdm_sample_budget_predict(&j, 10, 1), 0.5 + 317 * 0.01 + 13 * 0.05, 1e-12, 0,
                "pooled 10 + 1");
    /* no warm-up: no pilot, every iteration on all chains (one search before iteration 0) */
    CHECK_CLOSE(gpdm_sample_budget_predict(&j, 0, 3), 0.5 + (1 + 4 + 36) * 0.05, 1e-12, 0,
                "pooled job without warm-up = not pooled");
    j.pooled = 0;
    j.pilot_iters = 0;
    CHECK_CLOSE(gpdm_sample_budget_predict(&j, 20, 3), 0.5 + (1 + 4 + 12 * 23) * 0.05, 1e-12, 0,
                "per-chain 20 + 3");
    /* mass-matrix windows: each update adds a search (4 evaluations). Stan's schedule: 40
     * iterations one window (15 % / 75 % / 10 %), 200 two (ends 99, 149), 500 four (99,
     * 149, 249, 449); below GPDM_SAMPLE_MASS_MIN_WARMUP (40) none. */
    const int w[] = {39, 40, 149, 150, 200, 500};
    const int upd[] = {0, 1, 1, 1, 2, 4};
    for (int k = 0; k < 6; k++) {
        j.adapt_mass = 1;
        const double with = gpdm_sample_budget_predict(&j, w[k], 5);
        j.adapt_mass = 0;
        const double without = gpdm_sample_budget_predict(&j, w[k], 5);
        CHECK_CLOSE(with - without, GPDM_SAMPLE_BUDGET_SEARCH * upd[k] * 0.05, 1e-9, 1e-12,
                    "mass-matrix updates' searches");
    }
}

/* The rule of gpdm_sample_budget_pick by brute force. */
static void brute(const gpdm_sample_budget_job *j, int *w, int *i, int *fits)
{
    const double B = j->budget_s;
    *w = j->warmup;
    *i = -1;
    for (int k = j->iters; k >= j->min_iters && *i < 0; k--)
        if (gpdm_sample_budget_predict(j, *w, k) <= B) *i = k;
    *fits = 1;
    if (*i >= 0) return;
    *i = j->min_iters;
    for (int k = j->warmup; k >= j->min_warmup; k--)
        if (gpdm_sample_budget_predict(j, k, *i) <= B) {
            *w = k;
            return;
        }
    *w = j->min_warmup;
    *fits = 0;
}

static void test_pick(void)
{
    gpdm_err err;
    gpdm_sample_budget b;
    gpdm_sample_budget_job j = pooled_job();

    /* generous: the settings' counts */
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK, "pick: %s", err.msg);
    CHECK(b.warmup == 20 && b.iters == 3 && b.fits && !b.trimmed,
          "a generous budget keeps 20 + 3 (got %d + %d, fits %d, trimmed %d)", b.warmup, b.iters,
          b.fits, b.trimmed);
    CHECK(b.want_warmup == 20 && b.want_iters == 3 && b.budget_s == 100 && b.evals_per_iter == 12,
          "the record holds what was asked");
    CHECK_CLOSE(b.predicted_s, gpdm_sample_budget_predict(&j, 20, 3), 1e-15, 0, "its prediction");

    /* iterations lowered first: a budget between 20 + 1 and 20 + 2 */
    j.budget_s =
        0.5 * (gpdm_sample_budget_predict(&j, 20, 1) + gpdm_sample_budget_predict(&j, 20, 2));
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK, "pick: %s", err.msg);
    CHECK(b.warmup == 20 && b.iters == 1 && b.fits && b.trimmed,
          "iterations lowered first: 20 + 1 (got %d + %d)", b.warmup, b.iters);
    CHECK(b.predicted_s <= j.budget_s, "within the budget");

    /* then the warm-up: between 14 + 1 and 15 + 1 */
    j.budget_s =
        0.5 * (gpdm_sample_budget_predict(&j, 14, 1) + gpdm_sample_budget_predict(&j, 15, 1));
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK, "pick: %s", err.msg);
    CHECK(b.warmup == 14 && b.iters == 1 && b.fits && b.trimmed,
          "then the warm-up: 14 + 1 (got %d + %d)", b.warmup, b.iters);

    /* the floor does not fit: it is chosen anyway and flagged */
    j.budget_s = 0.5 * gpdm_sample_budget_predict(&j, 10, 1);
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK, "pick: %s", err.msg);
    CHECK(b.warmup == 10 && b.iters == 1 && !b.fits && b.trimmed && b.predicted_s > j.budget_s,
          "too short: the floor 10 + 1, fits 0 (got %d + %d, fits %d)", b.warmup, b.iters, b.fits);

    /* already over the budget before HMC: the floor */
    j = pooled_job();
    j.spent_s = 200;
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK && b.warmup == 10 && b.iters == 1 &&
              !b.fits,
          "spent beyond the budget: the floor");

    /* free evaluations: everything fits */
    j = pooled_job();
    j.eval_warm_s = j.eval_all_s = 0;
    j.budget_s = 1;
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK && b.warmup == 20 && b.iters == 3 &&
              b.fits,
          "zero cost: the settings' counts");

    /* a huge request is searched, not scanned: the largest count that fits */
    j = pooled_job();
    j.pooled = 0;
    j.pilot_iters = 0;
    j.warmup = 100000000;
    j.iters = 100000000;
    j.budget_s = 3600;
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK, "pick: %s", err.msg);
    CHECK(b.iters == 1 && b.fits && gpdm_sample_budget_predict(&j, b.warmup, 1) <= 3600 &&
              gpdm_sample_budget_predict(&j, b.warmup + 1, 1) > 3600,
          "1e8 + 1e8 in an hour: the longest warm-up that fits (%d)", b.warmup);

    /* floors equal to the counts: never more, never less */
    j = pooled_job();
    j.min_warmup = j.warmup;
    j.min_iters = j.iters;
    j.budget_s = 1e-9;
    CHECK(gpdm_sample_budget_pick(&j, &b, &err) == GPDM_OK && b.warmup == 20 && b.iters == 3 &&
              !b.fits && !b.trimmed,
          "floors at the settings: the settings, flagged over");

    /* against brute force on many jobs */
    uint64_t st = 7;
    int bad = 0;
    for (int t = 0; t < 2000; t++) {
        gpdm_sample_budget_job r;
        memset(&r, 0, sizeof r);
        r.warmup = (int)(30 * (test_urand(&st) + 1));
        r.iters = 1 + (int)(10 * (test_urand(&st) + 1));
        r.pooled = r.warmup > 0 && test_urand(&st) > 0;
        r.min_warmup = (int)((r.warmup + 1) * 0.5 * (test_urand(&st) + 1));
        if (r.min_warmup > r.warmup) r.min_warmup = r.warmup;
        if (r.pooled && r.min_warmup < 1) r.min_warmup = 1; /* a pool needs a warm-up */
        r.min_iters = 1 + (int)((r.iters - 1) * 0.5 * (test_urand(&st) + 1));
        if (r.min_iters > r.iters) r.min_iters = r.iters;
        r.pilot_iters = r.pooled ? (int)(20 * (test_urand(&st) + 1)) : 0;
        r.adapt_mass = test_urand(&st) > 0;
        r.evals_per_iter = 1 + (int)(6 * (test_urand(&st) + 1));
        r.eval_warm_s = 0.01 * (test_urand(&st) + 1.01);
        r.eval_all_s = 0.05 * (test_urand(&st) + 1.01);
        r.spent_s = 0.5 * (test_urand(&st) + 1);
        r.budget_s =
            gpdm_sample_budget_predict(&r, r.warmup, r.iters) * 0.6 * (test_urand(&st) + 1);
        int w, i, fits;
        brute(&r, &w, &i, &fits);
        if (gpdm_sample_budget_pick(&r, &b, &err) != GPDM_OK || b.warmup != w || b.iters != i ||
            b.fits != fits) {
            if (bad++ < 5)
                printf("job %d: want %d + %d (fits %d), got %d + %d (fits %d)\n", t, w, i, fits,
                       b.warmup, b.iters, b.fits);
        }
    }
    CHECK(bad == 0, "2000 random jobs: the brute-force choice (%d differ)", bad);

    /* bad jobs: one line naming the field */
    const char *what[] = {"budget_s",  "budget_s",   "eval_all_s", "evals_per_iter",
                          "min_iters", "min_warmup", "spent_s",    "pooled"};
    for (int k = 0; k < 8; k++) {
        j = pooled_job();
        switch (k) {
        case 0: j.budget_s = -1; break;
        case 1: j.budget_s = NAN; break;
        case 2: j.eval_all_s = NAN; break;
        case 3: j.evals_per_iter = 0; break;
        case 4: j.min_iters = 4; break;
        case 5: j.min_warmup = 21; break;
        case 6: j.spent_s = INFINITY; break;
        case 7: j.min_warmup = 0; break; /* pooled: the pilot needs a warm-up */
        }
        gpdm_err_clear(&err);
        const int rc = gpdm_sample_budget_pick(&j, &b, &err);
        CHECK(rc == GPDM_ERR_INVALID && strstr(err.msg, what[k]) && !strchr(err.msg, '\n'),
              "bad job %d refused naming %s (%d: %s)", k, what[k], rc, err.msg);
    }
}

static void test_presets(void)
{
    gpdm_sample_preset p;
    CHECK(gpdm_sample_preset_parse("fast", &p) && p == GPDM_SAMPLE_PRESET_FAST, "parse fast");
    CHECK(gpdm_sample_preset_parse("balanced", &p) && p == GPDM_SAMPLE_PRESET_BALANCED,
          "parse balanced");
    CHECK(gpdm_sample_preset_parse("best", &p) && p == GPDM_SAMPLE_PRESET_BEST, "parse best");
    CHECK(!gpdm_sample_preset_parse("Fast", &p) && !gpdm_sample_preset_parse("", &p) &&
              !gpdm_sample_preset_parse(NULL, &p),
          "unknown names refused");
    CHECK(!strcmp(gpdm_sample_preset_name(GPDM_SAMPLE_PRESET_BEST), "best"), "name");

    /* gpdm sample: balanced = the defaults; fast < balanced < best */
    gpdm_sample_settings d, s[3];
    gpdm_sample_settings_init(&d);
    const gpdm_sample_preset order[3] = {GPDM_SAMPLE_PRESET_FAST, GPDM_SAMPLE_PRESET_BALANCED,
                                         GPDM_SAMPLE_PRESET_BEST};
    for (int k = 0; k < 3; k++) {
        gpdm_sample_settings_init(&s[k]);
        gpdm_sample_preset_apply(&s[k], order[k]);
        CHECK(s[k].preset == order[k], "sample preset recorded");
    }
    CHECK(!memcmp(&s[1], &d, sizeof d), "sample balanced = the defaults, byte for byte");
    CHECK(s[0].warmup + s[0].iters < s[1].warmup + s[1].iters &&
              s[1].warmup + s[1].iters < s[2].warmup + s[2].iters,
          "sample: fast < balanced < best in iterations");
    CHECK(s[2].warmup >= GPDM_SAMPLE_MASS_MIN_WARMUP, "sample best adapts the mass matrix");

    /* gpdm crowd: the same, with the pool */
    gpdm_crowd_settings cd, c[3];
    gpdm_crowd_settings_init(&cd);
    for (int k = 0; k < 3; k++) {
        gpdm_crowd_settings_init(&c[k]);
        gpdm_crowd_preset_apply(&c[k], order[k]);
    }
    CHECK(!memcmp(&c[1], &cd, sizeof cd), "crowd balanced = the defaults, byte for byte");
    CHECK(c[0].sample.warmup + c[0].sample.iters < c[1].sample.warmup + c[1].sample.iters &&
              c[1].sample.warmup + c[1].sample.iters < c[2].sample.warmup + c[2].sample.iters,
          "crowd: fast < balanced < best in iterations");
    CHECK(c[2].sample.warmup >= GPDM_SAMPLE_MASS_MIN_WARMUP, "crowd best adapts the mass matrix");
    const int n = 1000;
    CHECK(gpdm_crowd_pool_rule(c[0].sample.pool, n, c[0].pool_per) <
                  gpdm_crowd_pool_rule(c[1].sample.pool, n, c[1].pool_per) &&
              gpdm_crowd_pool_rule(c[2].sample.pool, n, c[2].pool_per) >=
                  gpdm_crowd_pool_rule(c[1].sample.pool, n, c[1].pool_per),
          "crowd pools at 1000 agents: fast's smaller, best's not smaller than balanced's");
    CHECK(gpdm_crowd_pool_rule(GPDM_CROWD_POOL_AUTO, n, GPDM_CROWD_POOL_PER) ==
                  gpdm_crowd_pool_of(GPDM_CROWD_POOL_AUTO, n) &&
              gpdm_crowd_pool_of(GPDM_CROWD_POOL_AUTO, 100) == 13 &&
              gpdm_crowd_pool_of(GPDM_CROWD_POOL_AUTO, 8) == 8 &&
              gpdm_crowd_pool_rule(GPDM_CROWD_POOL_AUTO, 100, 4) == 25 &&
              gpdm_crowd_pool_rule(5, 100, 4) == 5,
          "pool rule: max(8, ceil(n / per)), a given pool as given");

    /* the settings check: budget range, preset */
    gpdm_err err;
    gpdm_sample_settings b = d;
    b.time_budget = 10;
    CHECK(gpdm_sample_settings_check(&b, &err) == GPDM_OK, "budget 10 s accepted");
    const double badv[] = {-1, NAN, INFINITY, 2 * GPDM_SAMPLE_BUDGET_MAX_S};
    for (int k = 0; k < 4; k++) {
        b.time_budget = badv[k];
        gpdm_err_clear(&err);
        CHECK(gpdm_sample_settings_check(&b, &err) == GPDM_ERR_INVALID &&
                  strstr(err.msg, "time budget"),
              "budget %g refused (%s)", badv[k], err.msg);
    }
    b = d;
    b.preset = (gpdm_sample_preset)7;
    gpdm_err_clear(&err);
    CHECK(gpdm_sample_settings_check(&b, &err) == GPDM_ERR_INVALID, "unknown preset refused");

    /* the one-line description */
    gpdm_sample_budget r;
    gpdm_sample_budget_job j = pooled_job();
    j.budget_s = 1e-6;
    char line[512];
    CHECK(gpdm_sample_budget_pick(&j, &r, &err) == GPDM_OK, "pick");
    gpdm_sample_budget_describe(&r, line, sizeof line);
    CHECK(strstr(line, "warm-up 10, 1 sampling") && strstr(line, "over the budget") &&
              !strchr(line, '\n'),
          "description names the floor: %s", line);
}

int main(void)
{
    test_predict();
    test_pick();
    test_presets();
    return test_summary();
}
