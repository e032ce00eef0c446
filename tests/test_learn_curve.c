/* test_learn_curve: the learning curve a model carries (gpdm_model.h LEARNING CURVE) on
 * 07_01 subsampled by 4 (ref backend):
 *   - one row per iteration, row 0 = the PCA start (objective_init), every row's L and
 *     |g|_inf equal to what the progress callback reported for that iteration, the last
 *     row equal to the saved objective, L never rising (SCG and L-BFGS report the current,
 *     accepted point);
 *   - the RMS column is the reconstruction error mu_Y(X) - Y computed the long way
 *     (gpdm_model_reconstruct) (it need not fall: learning trades it against dynamics);
 *   - closed-form W (chunks with W updates between them): the same rules;
 *   - save -> load -> save: same bytes and the same curve; a file without the curve (as
 *     written before it existed) loads with none; bad curves are refused with their line;
 *   - a run cancelled at iteration K and resumed goes on with rows K+1, ... (no gap, the
 *     first K+1 rows kept).
 * GPDM_TEST_QUICK=1 caps the iterations lower. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model/learn.h"
#include "model/model_io.h"
#include "model/opt.h"
#include "test_util.h"

#define MAXIT 400

typedef struct rec {
    int n, cancel_at;
    double f[MAXIT + 1], g[MAXIT + 1];
} rec;

static int on_progress(void *ctx, const gpdm_learn_report *r)
{
    rec *p = ctx;
    if (r->iteration >= 0 && r->iteration <= MAXIT) {
        p->f[r->iteration] = r->f;
        p->g[r->iteration] = r->gnorm_inf;
    }
    p->n++;
    return p->cancel_at > 0 && r->iteration >= p->cancel_at;
}

static double row(const gpdm_model *m, int r, int k)
{
    return m->curve[(size_t)r * GPDM_MODEL_CURVE_COLS + k];
}

/* RMS over the angle columns of mu_Y(X) - Y, the long way */
static double recon_rms_direct(const gpdm_model *m)
{
    const int N = m->N, D = m->D;
    double *Yh = malloc(sizeof(double) * (size_t)N * D);
    if (!Yh || gpdm_model_reconstruct(m, m->X, N, Yh, NULL)) {
        free(Yh);
        return NAN;
    }
    double se = 0;
    int cols = 0;
    for (int k = 0; k < D; k++) {
        if (m->codec.col_role[k] != GPDM_POSE_ANGLE && m->codec.col_role[k] != GPDM_POSE_ROOT_ROT)
            continue;
        for (int i = 0; i < N; i++) {
            double e = Yh[i + (size_t)k * N] - m->Y[i + (size_t)k * N];
            se += e * e;
        }
        cols++;
    }
    free(Yh);
    return sqrt(se / ((double)N * cols));
}

/* The rules every finished run's curve keeps; what = a label; w_every > 0: closed-form W
 * updates after every w_every iterations, whose rows hold L after the update (not above
 * the report). */
static void check_curve(const gpdm_model *m, const rec *pg, double f_init, int w_every,
                        const char *what)
{
    const int K = m->iterations;
    if (!CHECK(m->curve_n == K + 1, "%s: %d rows for %d iterations", what, m->curve_n, K)) return;
    CHECK(row(m, 0, 0) == 0 && row(m, 0, 1) == f_init, "%s: row 0 = PCA start (%.17g vs %.17g)",
          what, row(m, 0, 1), f_init);
    CHECK_CLOSE(row(m, 0, 1), m->objective_init, 1e-9, 0, "row 0 = objective_init");
    int bad_it = 0, bad_f = 0, rose = 0;
    for (int r = 1; r <= K; r++) {
        bad_it += row(m, r, 0) != r;
        /* every row but the last is exactly the report; the last is the saved state */
        if (r < K && w_every > 0 && r % w_every == 0)
            bad_f += row(m, r, 1) > pg->f[r];
        else if (r < K)
            bad_f += row(m, r, 1) != pg->f[r] || row(m, r, 2) != pg->g[r];
        rose += row(m, r, 1) > row(m, r - 1, 1);
    }
    CHECK(!bad_it, "%s: %d rows with the wrong iteration", what, bad_it);
    CHECK(!bad_f, "%s: %d rows differ from the progress reports", what, bad_f);
    CHECK(!rose, "%s: L rose at %d rows", what, rose);
    CHECK(row(m, K, 1) == m->objective && row(m, K, 2) == m->gnorm_inf,
          "%s: last row = saved L %.17g (got %.17g)", what, m->objective, row(m, K, 1));
    CHECK(row(m, K, 1) <= pg->f[K], "%s: last row not above the last report", what);
    double direct = recon_rms_direct(m);
    CHECK_CLOSE(row(m, K, 3), direct, 1e-6, 1e-9, "last rms = direct reconstruction error");
    int neg = 0;
    for (int r = 0; r <= K; r++)
        neg += !(row(m, r, 3) >= 0);
    CHECK(!neg, "%s: %d rows without an rms", what, neg);
    printf("%s: %d iterations, L %.6g -> %.6g, rms %.4f -> %.4f deg\n", what, K, row(m, 0, 1),
           row(m, K, 1), row(m, 0, 3), row(m, K, 3));
}

static int learn(const gpdm_skel *s, const gpdm_motion *ms, gpdm_learn_settings *set, gpdm_model *m,
                 gpdm_learn_result *res, rec *pg)
{
    const gpdm_motion *mp[1] = {ms};
    gpdm_err err;
    gpdm_err_clear(&err);
    int rc = gpdm_learn_init(m, s, mp, 1, set, &err);
    if (!rc) rc = gpdm_learn_run(m, on_progress, pg, res, &err);
    if (rc && rc != GPDM_ERR_CANCELLED) printf("learn: %s\n", err.msg);
    return rc;
}

static void test_io(const gpdm_model *m, const char *dir)
{
    char p1[4200], p2[4200], p3[4200];
    snprintf(p1, sizeof p1, "%s/a.gpdm", dir);
    snprintf(p2, sizeof p2, "%s/b.gpdm", dir);
    snprintf(p3, sizeof p3, "%s/c.gpdm", dir);
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_model l;
    gpdm_model_init(&l);
    if (!CHECK(gpdm_model_io_save(p1, m, &err) == 0, "save: %s", err.msg)) return;
    if (!CHECK(gpdm_model_io_load(p1, &l, &err) == 0, "load: %s", err.msg)) return;
    CHECK(l.curve_n == m->curve_n &&
              !memcmp(l.curve, m->curve, sizeof(double) * GPDM_MODEL_CURVE_COLS * m->curve_n),
          "curve survives save/load exactly");
    CHECK(gpdm_model_io_save(p2, &l, &err) == 0, "save again");
    size_t n1, n2;
    char *t1 = test_read_file(p1, &n1), *t2 = test_read_file(p2, &n2);
    CHECK(t1 && t2 && n1 == n2 && !memcmp(t1, t2, n1), "save -> load -> save: same bytes");
    free(t2);
    gpdm_model_free(&l);
    if (!t1) return;
    /* the file as written before the curve existed: cut the curve block out */
    char *cv = strstr(t1, "\ncurve ");
    char *end = cv ? strstr(cv, "\nend\n") : NULL;
    if (CHECK(cv && end, "curve block in the file")) {
        size_t a = (size_t)(cv - t1) + 1, b = (size_t)(end - t1) + 1;
        char *old = malloc(n1);
        memcpy(old, t1, a);
        memcpy(old + a, t1 + b, n1 - b);
        test_write_file(p3, old, a + n1 - b);
        CHECK(gpdm_model_io_load(p3, &l, &err) == 0 && l.curve_n == 0 && !l.curve,
              "a file without a curve loads (%s)", err.msg);
        gpdm_model_free(&l);
        /* bad curves: a row's iteration going back, a wrong column count */
        memcpy(old, t1, n1);
        char *r2 = strchr(strchr(old + a, '\n') + 1, '\n') + 1; /* the second curve row */
        r2[0] = '0';                                            /* iteration 1 -> 0 */
        test_write_file(p3, old, n1);
        gpdm_err_clear(&err);
        int line = 1;
        for (const char *q = old; q < old + a; q++)
            line += *q == '\n';
        char want[64];
        snprintf(want, sizeof want, ":%d: curve row 2", line);
        CHECK(gpdm_model_io_load(p3, &l, &err) == GPDM_ERR_PARSE && strstr(err.msg, want),
              "decreasing iteration refused at the header line (%s)", err.msg);
        memcpy(old, t1, n1);
        char *hdr = old + a + strlen("curve ");
        hdr = strchr(hdr, ' ') + 1;
        hdr[0] = '3'; /* "curve R 4" -> "curve R 3": rows then have a number too many */
        test_write_file(p3, old, n1);
        CHECK(gpdm_model_io_load(p3, &l, &err) == GPDM_ERR_PARSE, "3 columns refused (%s)",
              err.msg);
        free(old);
    }
    free(t1);
}

int main(void)
{
    test_require_data();
    const int quick = getenv("GPDM_TEST_QUICK") && atoi(getenv("GPDM_TEST_QUICK")) > 0;
    const char *dir = test_tmpdir();
    const char *paths[1] = {test_data("cmu/07_01.amc")};
    gpdm_skel s;
    gpdm_motion *ms = NULL;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_learn_load(test_data("cmu/07.asf"), paths, 1, 120.0, 0, &s, &ms, &err) == 0,
               "load: %s", err.msg))
        return test_summary();
    const int iters = quick ? 40 : 150;

    /* SCG, W in the gradient */
    gpdm_learn_settings set;
    gpdm_learn_settings_init(&set);
    set.subsample = 4;
    set.max_iter = iters;
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_learn_result res;
    rec *pg = calloc(1, sizeof *pg);
    if (CHECK(learn(&s, ms, &set, &m, &res, pg) == 0, "scg run")) {
        check_curve(&m, pg, res.f_init, 0, "scg");
        test_io(&m, dir);
    }

    /* resume: cancel at K, go on to the same cap */
    {
        const int K = iters / 3;
        gpdm_model r;
        gpdm_model_init(&r);
        rec *p2 = calloc(1, sizeof *p2);
        p2->cancel_at = K;
        int rc = learn(&s, ms, &set, &r, &res, p2);
        if (CHECK(rc == GPDM_ERR_CANCELLED && r.iterations == K && r.curve_n == K + 1,
                  "cancelled at %d: %d iterations, %d rows", K, r.iterations, r.curve_n)) {
            double *keep = malloc(sizeof(double) * GPDM_MODEL_CURVE_COLS * (K + 1));
            memcpy(keep, r.curve, sizeof(double) * GPDM_MODEL_CURVE_COLS * (K + 1));
            gpdm_learn_hooks hk;
            memset(&hk, 0, sizeof hk);
            hk.resume = 1;
            p2->cancel_at = 0;
            gpdm_err_clear(&err);
            rc = gpdm_learn_run_hooked(&r, &hk, on_progress, p2, &res, &err);
            if (CHECK(rc == 0, "resume: %s", err.msg)) {
                CHECK(r.iterations == iters && r.curve_n == iters + 1,
                      "resumed curve: %d rows for %d iterations", r.curve_n, r.iterations);
                CHECK(!memcmp(r.curve, keep, sizeof(double) * GPDM_MODEL_CURVE_COLS * K),
                      "rows before the interruption kept");
                int gap = 0, rose = 0;
                for (int i = 1; i < r.curve_n; i++) {
                    gap += row(&r, i, 0) != row(&r, i - 1, 0) + 1;
                    rose += row(&r, i, 1) > row(&r, i - 1, 1);
                }
                CHECK(!gap && !rose, "resumed curve continuous (%d gaps) and not rising (%d)", gap,
                      rose);
                CHECK(row(&r, r.curve_n - 1, 1) == r.objective, "resumed: last row = saved L");
            }
            free(keep);
        }
        gpdm_model_free(&r);
        free(p2);
    }

    /* L-BFGS and closed-form W: the same rules */
    for (int v = 0; v < 2; v++) {
        gpdm_learn_settings sv = set;
        if (v == 0)
            snprintf(sv.optimizer, sizeof sv.optimizer, "lbfgs");
        else
            sv.w_every = 10;
        sv.max_iter = quick ? 30 : 80;
        gpdm_model mv;
        gpdm_model_init(&mv);
        memset(pg, 0, sizeof *pg);
        if (CHECK(learn(&s, ms, &sv, &mv, &res, pg) == 0, "variant %d", v))
            check_curve(&mv, pg, res.f_init, sv.w_every, v ? "closed-form W" : "lbfgs");
        gpdm_model_free(&mv);
    }

    /* no iterations: the curve is the start alone */
    {
        gpdm_learn_settings s0 = set;
        s0.max_iter = 0;
        gpdm_model m0;
        gpdm_model_init(&m0);
        memset(pg, 0, sizeof *pg);
        if (CHECK(learn(&s, ms, &s0, &m0, &res, pg) == 0, "0 iterations"))
            CHECK(m0.curve_n == 1 && row(&m0, 0, 0) == 0 && row(&m0, 0, 1) == m0.objective,
                  "0 iterations: one row, the start");
        gpdm_model_free(&m0);
    }
    free(pg);
    gpdm_model_free(&m);
    gpdm_learn_motions_free(&ms, 1);
    gpdm_skel_free(&s);
    return test_summary();
}
