/* test_cycle: does a training sequence close into a loop (gen/cycle.h), the sampler's
 * training start that walks around it (sample.h GPDM_SAMPLE_INIT_TRAINING), and the
 * low-pass of the sampled deviations (gpdm_sample_smooth_deviation). Known answers:
 * synthetic sequences (a circle: cyclic at its period; a spiral that never returns, and a
 * stand-still followed by one movement: not cyclic), the CMU walk 07_01 (cyclic, a gait
 * cycle of about 1.1 s) and kick 10_03 (not cyclic) - the test reads the pose data only, so
 * a few learning iterations suffice -, the training start equal to the training latents
 * along gpdm_cycle_next, and smoothing that keeps constant and linear deviations and damps
 * an alternating one by the exact kernel sum; and gpdm_cycle_find equal to the rule written
 * out plainly (every pair, exact spreads) on a model of four sequences. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "gen/cycle.h"
#include "gen/sample.h"
#include "model/gpdm_model.h"
#include "model/learn.h"
#include "test_util.h"

#ifndef M_PI
#define M_PI 3.14159265358979323846
#endif

/* a model of one sequence of N frames whose pose rows are y(t) (D = 2) */
static void synth(gpdm_model *m, int N, void (*y)(int t, double out[2]))
{
    gpdm_model_init(m);
    gpdm_err err;
    if (gpdm_model_alloc(m, N, 2, 2, 1, 1, &err)) return;
    for (int t = 0; t < N; t++) {
        double v[2];
        y(t, v);
        m->Y[t] = v[0];
        m->Y[t + N] = v[1];
    }
}

static void circle(int t, double o[2])
{
    o[0] = cos(2 * M_PI * t / 50.0);
    o[1] = sin(2 * M_PI * t / 50.0);
}
static void spiral(int t, double o[2])
{
    const double r = 1 + 0.02 * t;
    o[0] = r * cos(2 * M_PI * t / 50.0);
    o[1] = r * sin(2 * M_PI * t / 50.0);
}
static void stand_then_move(int t, double o[2])
{
    o[0] = t < 80 ? 0.001 * (t % 2) : 0.1 * (t - 80);
    o[1] = 0;
}

static void test_synthetic(void)
{
    const double ft = 1.0 / 60; /* min period 0.4 s = 24 frames */
    gpdm_model m;
    gpdm_cycle c;
    gpdm_err err;
    synth(&m, 150, circle);
    if (CHECK(gpdm_cycle_find(&m, 0, ft, &c, &err) == 0, "circle: %s", err.msg)) {
        CHECK(c.cyclic, "circle: cyclic (gap %g)", c.gap_steps);
        CHECK((c.loop_end - c.loop_start) % 50 == 0, "circle: period a multiple of 50, got %d",
              c.loop_end - c.loop_start);
        CHECK(c.gap_steps < 1e-9, "circle: gap 0, got %g", c.gap_steps);
        CHECK_CLOSE(c.period_s, (c.loop_end - c.loop_start) * ft, 1e-12, 0, "circle: period s");
        CHECK(c.first == 0 && c.last == 149, "circle: range");
        /* the walk: next of loop_end - 1 is loop_start, else f + 1, -1 past the end */
        CHECK(gpdm_cycle_next(&c, c.loop_end - 1) == c.loop_start, "circle: wraps");
        CHECK(gpdm_cycle_next(&c, 3) == 4, "circle: steps on");
    }
    gpdm_model_free(&m);
    synth(&m, 150, spiral);
    if (CHECK(gpdm_cycle_find(&m, 0, ft, &c, &err) == 0, "spiral: %s", err.msg))
        CHECK(!c.cyclic && c.gap_steps > GPDM_CYCLE_GAP, "spiral: not cyclic (gap %g)", c.gap_steps);
    CHECK(gpdm_cycle_next(&c, 148) == 149 && gpdm_cycle_next(&c, 149) == -1, "spiral: ends");
    gpdm_model_free(&m);
    /* the stand-still closes trivially; its segment does not move: not the motion */
    synth(&m, 150, stand_then_move);
    if (CHECK(gpdm_cycle_find(&m, 0, ft, &c, &err) == 0, "stand: %s", err.msg))
        CHECK(!c.cyclic, "stand then move: not cyclic (gap %g, loop %d..%d)", c.gap_steps,
              c.loop_start, c.loop_end);
    CHECK(gpdm_cycle_find(&m, 1, ft, &c, &err) == GPDM_ERR_INVALID, "bad sequence refused");
    CHECK(gpdm_cycle_find(&m, 0, 0, &c, &err) == GPDM_ERR_INVALID, "bad frame time refused");
    gpdm_model_free(&m);
}

static int learn(const char *asf, const char *amc, gpdm_model *m)
{
    const char *mot[1] = {test_data(amc)};
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.subsample = 2;
    set.q = 3;
    set.max_iter = 3;
    gpdm_err err;
    gpdm_learn_result lr;
    gpdm_model_init(m);
    int rc = gpdm_learn_files(test_data(asf), mot, 1, &set, 0, NULL, NULL, m, &lr, &err);
    CHECK(rc == 0, "learn %s: %s", amc, err.msg);
    return rc;
}

/* res->opt of a run with init TRAINING and no optimisation iterations is the start */
static void check_training_start(const gpdm_model *m, const gpdm_cycle *c, int T, int wrapped)
{
    gpdm_sample_settings s;
    gpdm_sample_settings_init(&s);
    s.chains = 2;
    s.frames = T;
    s.warmup = 0;
    s.iters = 1;
    s.leapfrog = 1;
    s.opt_iters = 0;
    s.threads = 1;
    s.init = GPDM_SAMPLE_INIT_TRAINING;
    gpdm_sample_result r;
    gpdm_sample_result_init(&r);
    gpdm_err err;
    if (!CHECK(gpdm_sample_run(m, &s, &r, &err) == 0, "training start run: %s", err.msg)) return;
    double worst = 0;
    int f = 0, n = 0, wraps = 0;
    for (int t = 0; t < T && f >= 0; t++, n++) {
        for (int k = 0; k < m->q; k++)
            worst = fmax(worst, fabs(r.opt[(size_t)t * m->q + k] - m->X[f + (size_t)k * m->N]));
        const int next = gpdm_cycle_next(c, f);
        wraps += next >= 0 && next != f + 1;
        f = next;
    }
    CHECK(worst == 0, "training start = the training latents along the loop (%d frames): %g", n,
          worst);
    CHECK(wrapped ? wraps > 0 : wraps == 0, "training start: %d wrap(s)", wraps);
    if (n < T) { /* past the end: the mean prediction, finite */
        int finite = 1;
        for (size_t i = (size_t)n * m->q; i < (size_t)T * m->q; i++) finite &= isfinite(r.opt[i]);
        CHECK(finite, "training start: continued past the clip's end");
    }
    gpdm_sample_result_free(&r);
}

static void test_cmu(void)
{
    gpdm_model m;
    gpdm_cycle c;
    gpdm_err err;
    if (learn("cmu/07.asf", "cmu/07_01.amc", &m) == 0) {
        const double ft = m.codec.frame_time * m.codec.step;
        if (CHECK(gpdm_cycle_find(&m, 0, ft, &c, &err) == 0, "07_01: %s", err.msg)) {
            printf("07_01: loop %d..%d, period %.3f s, gap %.3f steps, cover %.2f\n", c.loop_start,
                   c.loop_end, c.period_s, c.gap_steps, c.cover);
            CHECK(c.cyclic, "07_01 (a walk): cyclic");
            CHECK(c.period_s > 0.9 && c.period_s < 1.3, "07_01: one gait cycle, %g s", c.period_s);
            check_training_start(&m, &c, 2 * m.N, 1);
        }
        gpdm_model_free(&m);
    }
    if (learn("cmu/10.asf", "cmu/10_03.amc", &m) == 0) {
        const double ft = m.codec.frame_time * m.codec.step;
        if (CHECK(gpdm_cycle_find(&m, 0, ft, &c, &err) == 0, "10_03: %s", err.msg)) {
            printf("10_03: best loop gap %.3f steps\n", c.gap_steps);
            CHECK(!c.cyclic, "10_03 (a kick): not cyclic");
            check_training_start(&m, &c, m.N, 0);
            check_training_start(&m, &c, m.N + 20, 0);
        }
        gpdm_model_free(&m);
    }
}

static void test_smooth(void)
{
    enum { T = 80, q = 2 };
    double Xs[T * q], X[T * q], ref[T * q];
    const double sd = 2.5;
    uint64_t st = 7;
    for (int i = 0; i < T * q; i++) Xs[i] = test_urand(&st);
    gpdm_err err;
    /* constant and linear deviations: kept (linear: away from the ends, where the kernel is
     * whole and symmetric) */
    for (int t = 0; t < T; t++) {
        X[t * q] = Xs[t * q] + 0.3;
        X[t * q + 1] = Xs[t * q + 1] + 0.01 * t;
    }
    memcpy(ref, X, sizeof X);
    CHECK(gpdm_sample_smooth_deviation(X, Xs, T, q, sd, &err) == 0, "smooth: %s", err.msg);
    double wc = 0, wl = 0;
    const int R = (int)ceil(3 * sd);
    for (int t = 0; t < T; t++) {
        wc = fmax(wc, fabs(X[t * q] - ref[t * q]));
        if (t >= R && t < T - R) wl = fmax(wl, fabs(X[t * q + 1] - ref[t * q + 1]));
    }
    CHECK(wc < 1e-12 && wl < 1e-12, "smooth: constant %g and linear %g deviations kept", wc, wl);
    /* alternating +-1: damped to sum w(d) (-1)^d / sum w(d) in the interior */
    for (int t = 0; t < T; t++) X[t * q] = Xs[t * q] + (t % 2 ? -1 : 1), X[t * q + 1] = Xs[t * q + 1];
    CHECK(gpdm_sample_smooth_deviation(X, Xs, T, q, sd, &err) == 0, "smooth: %s", err.msg);
    double num = 0, den = 0;
    for (int d = -R; d <= R; d++) {
        const double w = exp(-(double)d * d / (2 * sd * sd));
        num += (d % 2 ? -1 : 1) * w;
        den += w;
    }
    const double gain = num / den;
    double worst = 0;
    for (int t = R; t < T - R; t++)
        worst = fmax(worst, fabs((X[t * q] - Xs[t * q]) - (t % 2 ? -gain : gain)));
    CHECK(worst < 1e-12 && fabs(gain) < 1e-3, "smooth: alternating deviation x %.3g (err %g)", gain,
          worst);
    /* sd 0: unchanged; bad arguments refused */
    memcpy(ref, X, sizeof X);
    CHECK(gpdm_sample_smooth_deviation(X, Xs, T, q, 0, &err) == 0 && !memcmp(ref, X, sizeof X),
          "smooth 0: unchanged");
    CHECK(gpdm_sample_smooth_deviation(X, Xs, T, q, -1, &err) == GPDM_ERR_INVALID,
          "smooth: negative sd refused");
    CHECK(gpdm_sample_smooth_deviation(X, Xs, T, 65, 1, &err) == GPDM_ERR_INVALID,
          "smooth: q > 64 refused");
}

/* The rule of cycle.h written out as plainly as it reads - every pair, the exact two-pass
 * spread of each candidate, model frames throughout - against gpdm_cycle_find (which reads a
 * row-major copy and screens candidates by prefix sums): the same loop, gap and cover to the
 * bit, on a model of several sequences (offsets, a stand-still, noise, a walk-like loop). */
static double ref_d2(const gpdm_model *m, int a, int b)
{
    double s = 0;
    for (int j = 0; j < m->D; j++) {
        const double t = m->Y[a + (size_t)j * m->N] - m->Y[b + (size_t)j * m->N];
        s += t * t;
    }
    return s;
}
static double ref_spread(const gpdm_model *m, int lo, int hi)
{
    double ss = 0;
    for (int j = 0; j < m->D; j++) {
        const double *y = m->Y + (size_t)j * m->N;
        double mu = 0, v = 0;
        for (int i = lo; i < hi; i++) mu += y[i];
        mu /= (hi - lo);
        for (int i = lo; i < hi; i++) v += (y[i] - mu) * (y[i] - mu);
        ss += v;
    }
    return sqrt(ss / (hi - lo));
}
static int cmp_d(const void *a, const void *b)
{
    const double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}
static void ref_cycle(const gpdm_model *m, int seq, double ft, int *ls, int *le, double *gap,
                      double *cover)
{
    const int lo = m->starts[seq], hi = m->starts[seq + 1], minp = (int)ceil(0.4 / ft);
    *ls = *le = -1;
    *gap = INFINITY;
    *cover = 0;
    if (hi - lo < minp + 2) return;
    const int n = hi - lo - 1;
    double *d = malloc(sizeof *d * (size_t)n), best = INFINITY;
    for (int i = 0; i < n; i++) d[i] = sqrt(ref_d2(m, lo + i, lo + i + 1));
    qsort(d, (size_t)n, sizeof *d, cmp_d);
    const double step = n % 2 ? d[n / 2] : 0.5 * (d[n / 2 - 1] + d[n / 2]);
    free(d);
    const double whole = ref_spread(m, lo, hi);
    for (int j = lo + minp + 1; j < hi; j++)
        for (int i = lo + 1; i <= j - minp; i++) {
            const double g2 = 0.5 * (ref_d2(m, i, j) + ref_d2(m, i - 1, j - 1));
            if (!(g2 < best) || ref_spread(m, i, j) / whole < GPDM_CYCLE_COVER) continue;
            best = g2, *ls = i, *le = j, *cover = ref_spread(m, i, j) / whole;
        }
    if (*le >= 0) *gap = sqrt(best) / step;
}

static void test_against_rule(void)
{
    const int len[4] = {150, 97, 260, 61}, D = 7;
    int N = 0;
    for (int s = 0; s < 4; s++) N += len[s];
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_err err;
    if (!CHECK(gpdm_model_alloc(&m, N, D, 2, 4, 1, &err) == 0, "alloc: %s", err.msg)) return;
    unsigned u = 12345;
    for (int s = 0, t0 = 0; s < 4; t0 += len[s++]) {
        m.starts[s] = t0;
        for (int t = 0; t < len[s]; t++)
            for (int j = 0; j < D; j++) {
                u = u * 1103515245u + 12345u;
                const double noise = 1e-2 * ((double)(u >> 8) / (1 << 24) - 0.5);
                const double ph = 2 * M_PI * t / (37.0 + 9 * s) + j;
                /* sequence 2 stands still for 90 frames first (segments that close but do
                 * not move), sequence 3 drifts away (no loop) */
                double v = s == 2 && t < 90 ? 0.3 : sin(ph) * (1 + 0.3 * j) + 10 * (j == 1);
                if (s == 3) v += 0.05 * t;
                m.Y[t0 + t + (size_t)j * N] = v + noise;
            }
    }
    m.starts[4] = N;
    for (int s = 0; s < 4; s++) {
        gpdm_cycle c;
        int ls, le;
        double gap, cover;
        ref_cycle(&m, s, 1.0 / 60, &ls, &le, &gap, &cover);
        if (!CHECK(gpdm_cycle_find(&m, s, 1.0 / 60, &c, &err) == 0, "rule %d: %s", s, err.msg))
            continue;
        CHECK(c.loop_start == ls && c.loop_end == le, "sequence %d: loop %d..%d, the rule's %d..%d",
              s, c.loop_start, c.loop_end, ls, le);
        CHECK(c.gap_steps == gap && c.cover == cover, "sequence %d: gap %.17g cover %.17g, the "
              "rule's %.17g %.17g", s, c.gap_steps, c.cover, gap, cover);
    }
    gpdm_model_free(&m);
}

int main(void)
{
    test_synthetic();
    test_against_rule();
    test_smooth();
    struct stat sb;
    if (stat(test_data("cmu/10_03.amc"), &sb) == 0 && stat(test_data("cmu/07_01.amc"), &sb) == 0)
        test_cmu();
    else
        printf("SKIP (CMU part): no data folder\n");
    return test_summary();
}
