/* test_learn_faults: numerical faults during learning, checkpoints and resuming, at library
 * level (learn.h gpdm_learn_run_hooked, learn_ckpt.h). On 07_01 subsampled by 8 (N 40):
 *   - a degenerate latent start (all X equal, at 0 and off 0) and a motion that never moves
 *     (all frames equal): learning recovers or returns a clear status; never a NaN model;
 *   - hyperparameters at the clamps 1e-6 / 1e6 and far beyond, and a run whose objective is
 *     tilted to drive ln a1 and ln b3 to -inf / +inf: the model stays inside the clamps;
 *   - NaN / Inf / failure injected into the backend's results (eval_filter) for a few
 *     evaluations mid-run: rejected steps, the run goes on; from some evaluation on for
 *     good: the run stops with eval-failed, keeping exactly the best state evaluated before
 *     (objective and terms of L agree), with a message; a failing start point: a clear
 *     GPDM_ERR_NUMERIC, model untouched;
 *   - every model saved holds only finite numbers (the file's text is scanned);
 *   - hooks zeroed = gpdm_learn_run bit for bit; snapshots every k iterations carry the best
 *     state (its objective = L evaluated there), checkpoints save -> load exactly, resume
 *     continues the iteration count to the cap, and is deterministic; checkpoint block errors
 *     give FILE:LINE.
 * GPDM_TEST_QUICK=1 shrinks the iteration counts. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model/learn.h"
#include "model/learn_ckpt.h"
#include "model/model_io.h"
#include "model/opt.h"
#include "test_util.h"

static int quick;
static gpdm_skel g_skel;
static gpdm_motion *g_ms;

static int all_finite(const double *v, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (!isfinite(v[i])) return 0;
    return 1;
}

static int model_finite(const gpdm_model *m)
{
    return all_finite(m->X, (size_t)m->N * m->q) && all_finite(m->w, (size_t)m->D) &&
           all_finite(m->a, 4) && all_finite(m->b, 3) && isfinite(m->objective) &&
           isfinite(m->gnorm_inf);
}

static int in_clamps(const gpdm_model *m)
{
    for (int j = 0; j < 4; j++)
        if (!(m->a[j] >= GPDM_OBJ_HYP_MIN && m->a[j] <= GPDM_OBJ_HYP_MAX)) return 0;
    for (int j = 0; j < 3; j++)
        if (!(m->b[j] >= GPDM_OBJ_HYP_MIN && m->b[j] <= GPDM_OBJ_HYP_MAX)) return 0;
    for (int k = 0; k < m->D; k++)
        if (!(m->w[k] >= GPDM_OBJ_HYP_MIN && m->w[k] <= GPDM_OBJ_HYP_MAX)) return 0;
    return 1;
}

/* Number of whitespace-separated tokens of the file that are whole numbers but not finite
 * (nan, inf, infinity, any case or sign); -1 when the file cannot be read. */
static int nonfinite_tokens(const char *path)
{
    size_t len;
    char *t = test_read_file(path, &len);
    if (!t) return -1;
    int bad = 0;
    for (char *tok = strtok(t, " \t\r\n"); tok; tok = strtok(NULL, " \t\r\n")) {
        char *end;
        double v = strtod(tok, &end);
        if (end != tok && *end == '\0' && !isfinite(v)) bad++;
    }
    free(t);
    return bad;
}

/* Saves m and checks the file: saved, loads back, only finite numbers. */
static void check_saved_finite(const gpdm_model *m, const char *name)
{
    char path[600];
    snprintf(path, sizeof path, "%s/%s.gpdm", test_tmpdir(), name);
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_model_io_save(path, m, &err) == 0, "%s: save: %s", name, err.msg)) return;
    CHECK(nonfinite_tokens(path) == 0, "%s: saved model has %d non-finite numbers", name,
          nonfinite_tokens(path));
    gpdm_model m2;
    gpdm_model_init(&m2);
    CHECK(gpdm_model_io_load(path, &m2, &err) == 0, "%s: reload: %s", name, err.msg);
    gpdm_model_free(&m2);
}

static void base_settings(gpdm_learn_settings *set, int iters)
{
    gpdm_learn_settings_init(set);
    set->subsample = 8;
    set->max_iter = iters;
    set->gtol = 0;
    set->ftol = 0;
}

static int init_model(gpdm_model *m, const gpdm_learn_settings *set, const gpdm_motion *mo,
                      gpdm_err *err)
{
    const gpdm_motion *mp[1] = {mo ? mo : &g_ms[0]};
    gpdm_err_clear(err);
    return gpdm_learn_init(m, &g_skel, mp, 1, set, err);
}

/* the objective of the model's state (reference) agrees with m->objective */
static void check_objective_is_state(const gpdm_model *m, const char *what)
{
    gpdm_obj_terms t;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_model_terms(m, &t, &err) == 0, "%s: terms: %s", what, err.msg)) return;
    CHECK_CLOSE(t.total, m->objective, 1e-9, 1e-9, what);
}

/* ---- fault injection ------------------------------------------------------------------- */

typedef enum { F_NAN_F, F_NAN_G, F_INF_F, F_FAIL } fault_kind;

typedef struct fault {
    int count;         /* evaluations so far */
    int from, to;      /* evaluations from..to-1 (1-based) are faulty; to = 0: for good */
    fault_kind kind;
    double best_f;     /* lowest f of the good evaluations (before any fault) */
    int tilt_k;        /* > 0: add tilt * theta[tilt_k] to f (drive that parameter) */
    double tilt;
} fault;

static int filter(void *ctx, const double *theta, int n, double *f, double *g, int rc)
{
    fault *fl = ctx;
    fl->count++;
    if (!rc && fl->tilt != 0 && fl->tilt_k >= 0 && fl->tilt_k < n) {
        *f += fl->tilt * theta[fl->tilt_k];
        if (g) g[fl->tilt_k] += fl->tilt;
    }
    int faulty = fl->count >= fl->from && (fl->to == 0 || fl->count < fl->to) && fl->from > 0;
    if (!faulty) {
        int ok = !rc && isfinite(*f);
        for (int i = 0; ok && g && i < n; i++)
            ok = isfinite(g[i]);
        if (ok && *f < fl->best_f) fl->best_f = *f;
        return rc;
    }
    switch (fl->kind) {
    case F_NAN_F: *f = NAN; return 0;
    case F_NAN_G:
        if (g) g[n / 2] = NAN;
        return 0;
    case F_INF_F: *f = HUGE_VAL; return 0;
    case F_FAIL: return GPDM_ERR_NUMERIC;
    }
    return rc;
}

typedef struct watch {
    int calls, bad;
    double last_f;
} watch;

static int on_progress(void *ctx, const gpdm_learn_report *r)
{
    watch *w = ctx;
    if (!isfinite(r->f) || !isfinite(r->gnorm_inf) || (w->calls > 0 && r->f > w->last_f)) w->bad++;
    w->calls++;
    w->last_f = r->f;
    return 0;
}

static void test_transient_faults(void)
{
    static const char *names[] = {"NaN f", "NaN in g", "+Inf f", "failed evaluation"};
    int iters = quick ? 25 : 60;
    for (int k = 0; k < 4; k++) {
        gpdm_learn_settings set;
        base_settings(&set, iters);
        gpdm_model m;
        gpdm_model_init(&m);
        gpdm_err err;
        if (!CHECK(init_model(&m, &set, NULL, &err) == 0, "init: %s", err.msg)) continue;
        double L0 = m.objective;
        fault fl = {0, 8, 12, (fault_kind)k, HUGE_VAL, -1, 0};
        gpdm_learn_hooks hk;
        memset(&hk, 0, sizeof hk);
        hk.eval_filter = filter;
        hk.filter_ctx = &fl;
        watch w = {0, 0, 0};
        gpdm_learn_result res;
        gpdm_err_clear(&err);
        int rc = gpdm_learn_run_hooked(&m, &hk, on_progress, &w, &res, &err);
        printf("transient %-18s: rc %d, %d iterations, %d evals, %d failed, stop %s, L %.6f -> "
               "%.6f, last failure '%s'\n",
               names[k], rc, res.iterations, res.n_eval, res.n_failed, m.stop_reason, L0,
               m.objective, res.last_fail);
        CHECK(rc == 0, "%s: run goes on: %s", names[k], err.msg);
        CHECK(res.n_failed >= 4, "%s: the 4 faulty evaluations were rejected (%d)", names[k],
              res.n_failed);
        CHECK(res.iterations == iters, "%s: ran to the cap (%d)", names[k], res.iterations);
        CHECK(w.bad == 0 && w.calls == iters, "%s: reports finite, non-increasing (%d bad)",
              names[k], w.bad);
        CHECK(model_finite(&m) && m.objective < L0, "%s: finite model, L fell", names[k]);
        CHECK(res.last_fail[0] != '\0', "%s: the failure is described", names[k]);
        if (k != F_FAIL)
            CHECK(strstr(res.last_fail, "non-finite") != NULL, "%s: says non-finite: %s",
                  names[k], res.last_fail);
        check_objective_is_state(&m, "transient: objective = L of the model");
        check_saved_finite(&m, "transient");
        gpdm_model_free(&m);
    }
}

static void test_persistent_faults(void)
{
    for (int k = 0; k < 4; k += 3) { /* NaN f, failure */
        gpdm_learn_settings set;
        base_settings(&set, 200);
        gpdm_model m;
        gpdm_model_init(&m);
        gpdm_err err;
        if (!CHECK(init_model(&m, &set, NULL, &err) == 0, "init: %s", err.msg)) continue;
        fault fl = {0, 15, 0, (fault_kind)k, HUGE_VAL, -1, 0};
        gpdm_learn_hooks hk;
        memset(&hk, 0, sizeof hk);
        hk.eval_filter = filter;
        hk.filter_ctx = &fl;
        gpdm_learn_result res;
        gpdm_err_clear(&err);
        int rc = gpdm_learn_run_hooked(&m, &hk, NULL, NULL, &res, &err);
        printf("persistent %s from evaluation 15: rc %d, %d iterations, %d failed, stop %s, "
               "L %.9f (best before the fault %.9f), '%s'\n",
               k ? "failure" : "NaN", rc, res.iterations, res.n_failed, m.stop_reason,
               m.objective, fl.best_f, res.last_fail);
        CHECK(rc == 0 && res.status == GPDM_OPT_EVAL_FAILED && !strcmp(m.stop_reason, "eval-failed"),
              "stops with eval-failed (rc %d, %s)", rc, m.stop_reason);
        CHECK(res.iterations < 200, "stopped early (%d)", res.iterations);
        CHECK(m.objective == fl.best_f, "keeps the best state before the fault: %.17g vs %.17g",
              m.objective, fl.best_f);
        CHECK(model_finite(&m), "finite model");
        check_objective_is_state(&m, "persistent: objective = L of the kept state");
        CHECK(res.last_fail[0] != '\0', "failure described");
        check_saved_finite(&m, "persistent");
        gpdm_model_free(&m);
    }
    /* the start point fails: a clear error, the model untouched */
    gpdm_learn_settings set;
    base_settings(&set, 10);
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_err err;
    if (!CHECK(init_model(&m, &set, NULL, &err) == 0, "init")) return;
    size_t nx = (size_t)m.N * m.q;
    double *X0 = malloc(nx * sizeof *X0);
    memcpy(X0, m.X, nx * sizeof *X0);
    double L0 = m.objective;
    fault fl = {0, 1, 0, F_NAN_F, HUGE_VAL, -1, 0};
    gpdm_learn_hooks hk;
    memset(&hk, 0, sizeof hk);
    hk.eval_filter = filter;
    hk.filter_ctx = &fl;
    gpdm_err_clear(&err);
    int rc = gpdm_learn_run_hooked(&m, &hk, NULL, NULL, NULL, &err);
    printf("start fails: rc %d '%s'\n", rc, err.msg);
    CHECK(rc == GPDM_ERR_NUMERIC && strstr(err.msg, "start point") && strstr(err.msg, "non-finite"),
          "start failure: rc %d '%s'", rc, err.msg);
    CHECK(!memcmp(X0, m.X, nx * sizeof *X0) && m.objective == L0, "model untouched");
    free(X0);
    gpdm_model_free(&m);
}

/* ---- degenerate starts and data -------------------------------------------------------- */

/* returns the X spread after the run; *reinit: result.x_reinit */
static double run_degenerate(gpdm_model *m, const char *what, int iters, int *reinit)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_obj_terms t;
    int trc = gpdm_model_terms(m, &t, &err);
    double Ls = trc ? NAN : t.total;
    gpdm_learn_result res;
    memset(&res, 0, sizeof res);
    gpdm_err_clear(&err);
    m->settings.max_iter = iters;
    int rc = gpdm_learn_run(m, NULL, NULL, &res, &err);
    /* spread of X after the run: does it leave the degenerate point? */
    double spread = 0;
    for (int d = 0; d < m->q; d++)
        for (int i = 1; i < m->N; i++)
            spread = fmax(spread, fabs(m->X[i + d * m->N] - m->X[d * m->N]));
    printf("%-34s: L at start %.6g, rc %d (%s), %d iterations, stop %s, L %.6g, X spread %.3g, "
           "jitter %.3g %.3g%s\n",
           what, Ls, rc, rc ? err.msg : "ok", res.iterations, m->stop_reason, m->objective, spread,
           res.jitter_y, res.jitter_x, res.x_reinit ? ", X re-initialised from PCA" : "");
    if (reinit) *reinit = res.x_reinit;
    CHECK(rc == 0 || (rc == GPDM_ERR_NUMERIC && err.msg[0]), "%s: ok or a clear numeric error (%d %s)",
          what, rc, err.msg);
    CHECK(model_finite(m) && in_clamps(m), "%s: finite model inside the clamps", what);
    if (rc == 0) {
        if (!res.x_reinit)
            CHECK(!(m->objective > Ls), "%s: L did not rise (%g -> %g)", what, Ls, m->objective);
        check_objective_is_state(m, what);
        check_saved_finite(m, "degenerate");
    }
    return spread;
}

static void test_degenerate(void)
{
    int iters = quick ? 20 : 60;
    double consts[2] = {0.0, 0.7};
    for (int c = 0; c < 2; c++) {
        gpdm_learn_settings set;
        base_settings(&set, iters);
        gpdm_model m;
        gpdm_model_init(&m);
        gpdm_err err;
        if (!CHECK(init_model(&m, &set, NULL, &err) == 0, "init")) continue;
        for (size_t i = 0; i < (size_t)m.N * m.q; i++)
            m.X[i] = consts[c];
        char what[64];
        snprintf(what, sizeof what, "all X = %g", consts[c]);
        int reinit = 0;
        double spread = run_degenerate(&m, what, iters, &reinit);
        /* without the re-initialisation, X = 0 stays exactly 0 (zero X-gradient) and L
         * falls far below the PCA run's by collapsing K_X: a model of nothing */
        CHECK(reinit == 1 && spread > 0.5, "%s: recovered (re-init %d, X spread %g)", what, reinit,
              spread);
        gpdm_model_free(&m);
    }
    /* all X equal with the noise at its smallest (b3 = 1e6 held) and b2 tiny: K_Y ~ ones */
    {
        gpdm_learn_settings set;
        base_settings(&set, iters);
        set.b0[1] = 1e-6;
        set.b0[2] = 1e6;
        set.fix_b = 0x6;
        gpdm_model m;
        gpdm_model_init(&m);
        gpdm_err err;
        int rc = init_model(&m, &set, NULL, &err);
        if (rc) {
            CHECK(rc == GPDM_ERR_NUMERIC && err.msg[0], "init refuses clearly: %d %s", rc, err.msg);
        } else {
            for (size_t i = 0; i < (size_t)m.N * m.q; i++)
                m.X[i] = 0.25;
            int reinit = 0;
            run_degenerate(&m, "all X equal, K_Y = ones + 1e-6 I", iters, &reinit);
            CHECK(reinit == 1, "K_Y = ones: X re-initialised");
        }
        gpdm_model_free(&m);
    }
    /* a motion that never moves: every frame = frame 0 */
    {
        gpdm_motion still = g_ms[0];
        still.data = malloc((size_t)still.nframes * still.nchan * sizeof *still.data);
        for (int f = 0; f < still.nframes; f++)
            memcpy(still.data + (size_t)f * still.nchan, g_ms[0].data,
                   (size_t)still.nchan * sizeof *still.data);
        gpdm_learn_settings set;
        base_settings(&set, iters);
        gpdm_model m;
        gpdm_model_init(&m);
        gpdm_err err;
        int rc = init_model(&m, &set, &still, &err);
        printf("motion that never moves: init rc %d '%s'\n", rc, rc ? err.msg : "");
        if (rc) {
            CHECK(err.msg[0] != '\0' && !strstr(err.msg, "nan"), "still motion: clear error '%s'",
                  err.msg);
        } else {
            CHECK(model_finite(&m), "still motion: finite start");
            run_degenerate(&m, "motion that never moves", iters, NULL);
        }
        gpdm_model_free(&m);
        free(still.data);
    }
}

/* ---- hyperparameters at the clamps and beyond ------------------------------------------ */

static void test_clamps(void)
{
    int iters = quick ? 15 : 40;
    const double vals[4] = {GPDM_OBJ_HYP_MIN, GPDM_OBJ_HYP_MAX, 1e-300, 1e300};
    for (int v = 0; v < 4; v++)
        for (int which = 0; which < 2; which++) { /* 0: all a, 1: b2, b3 */
            gpdm_learn_settings set;
            base_settings(&set, iters);
            if (which == 0)
                for (int j = 0; j < 4; j++)
                    set.a0[j] = vals[v];
            else
                set.b0[1] = set.b0[2] = vals[v];
            gpdm_model m;
            gpdm_model_init(&m);
            gpdm_err err;
            int rc = init_model(&m, &set, NULL, &err);
            char what[64];
            snprintf(what, sizeof what, "%s = %g", which ? "b2, b3" : "a1..a4", vals[v]);
            if (v >= 2) { /* beyond the clamps L is flat: such a start could never move */
                printf("%-34s: init refuses: %s\n", what, err.msg);
                CHECK(rc == GPDM_ERR_INVALID && strstr(err.msg, "outside [1e-06, 1e+06]"),
                      "%s: refused clearly (%d '%s')", what, rc, err.msg);
                gpdm_model_free(&m);
                continue;
            }
            if (!CHECK(rc == 0, "%s: init: %s", what, err.msg)) continue;
            CHECK(in_clamps(&m), "%s: start inside the clamps", what);
            run_degenerate(&m, what, iters, NULL);
            gpdm_model_free(&m);
        }
    /* a tilted objective drives ln a1 to -inf and ln b3 to +inf: the model stays clamped */
    for (int dir = 0; dir < 2; dir++) {
        gpdm_learn_settings set;
        base_settings(&set, quick ? 20 : 50);
        gpdm_model m;
        gpdm_model_init(&m);
        gpdm_err err;
        if (!CHECK(init_model(&m, &set, NULL, &err) == 0, "init")) continue;
        gpdm_obj_problem p;
        gpdm_model_problem(&m, &p);
        gpdm_obj_layout lay;
        gpdm_obj_layout_get(&p, &lay);
        fault fl = {0, 0, 0, F_NAN_F, HUGE_VAL, dir ? lay.ib[2] : lay.ia[0], dir ? -1e4 : 1e4};
        gpdm_learn_hooks hk;
        memset(&hk, 0, sizeof hk);
        hk.eval_filter = filter;
        hk.filter_ctx = &fl;
        gpdm_learn_result res;
        gpdm_err_clear(&err);
        int rc = gpdm_learn_run_hooked(&m, &hk, NULL, NULL, &res, &err);
        printf("tilt drives %s: rc %d, %d iterations, stop %s, a1 %.3g b3 %.3g\n",
               dir ? "ln b3 -> +inf" : "ln a1 -> -inf", rc, res.iterations, m.stop_reason, m.a[0],
               m.b[2]);
        CHECK(fl.tilt_k >= 0, "layout index");
        CHECK(rc == 0 || (rc == GPDM_ERR_NUMERIC && err.msg[0]), "tilt: rc %d %s", rc, err.msg);
        CHECK(model_finite(&m) && in_clamps(&m), "tilt: finite model inside the clamps");
        if (dir)
            CHECK(m.b[2] == GPDM_OBJ_HYP_MAX, "b3 went to the upper clamp (%g)", m.b[2]);
        else
            CHECK(m.a[0] == GPDM_OBJ_HYP_MIN, "a1 went to the lower clamp (%g)", m.a[0]);
        check_saved_finite(&m, "tilt");
        gpdm_model_free(&m);
    }
}

/* ---- snapshots, checkpoints, resume ---------------------------------------------------- */

typedef struct snaps {
    int calls, bad_state, bad_iter;
    double last_f;
    int save_at;
    char path[600];
    gpdm_learn_ckpt ck;
} snaps;

static int on_snapshot(void *ctx, const gpdm_model *m, const gpdm_learn_report *r)
{
    snaps *s = ctx;
    s->calls++;
    if (m->iterations != r->iteration || strcmp(m->stop_reason, "running")) s->bad_iter++;
    gpdm_obj_terms t;
    gpdm_err err;
    gpdm_err_clear(&err);
    if (gpdm_model_terms(m, &t, &err) ||
        fabs(t.total - m->objective) > 1e-9 * fmax(1.0, fabs(m->objective)) ||
        (s->calls > 1 && m->objective > s->last_f))
        s->bad_state++;
    s->last_f = m->objective;
    if (r->iteration == s->save_at) {
        gpdm_learn_ckpt_init(&s->ck);
        s->ck.n_eval = r->n_eval;
        s->ck.n_failed = r->n_failed;
        s->ck.w_updates = r->w_updates;
        s->ck.beta = r->beta;
        s->ck.seconds = 0.5;
        snprintf(s->ck.output, sizeof s->ck.output, "out dir/model.gpdm");
        if (gpdm_learn_ckpt_save(s->path, m, &s->ck, &err)) s->bad_state += 100;
    }
    return 0;
}

static int save_model(const gpdm_model *m, const char *name, char *path, size_t n)
{
    snprintf(path, n, "%s/%s", test_tmpdir(), name);
    gpdm_err err;
    gpdm_err_clear(&err);
    return gpdm_model_io_save(path, m, &err);
}

static int files_equal(const char *a, const char *b)
{
    size_t la, lb;
    char *x = test_read_file(a, &la), *y = test_read_file(b, &lb);
    int eq = x && y && la == lb && !memcmp(x, y, la);
    free(x);
    free(y);
    return eq;
}

static void test_checkpoint_resume(void)
{
    int iters = quick ? 30 : 80, every = 7, cut = 14;
    gpdm_learn_settings set;
    base_settings(&set, iters);
    gpdm_model a, b, r1, r2;
    gpdm_model_init(&a);
    gpdm_model_init(&b);
    gpdm_model_init(&r1);
    gpdm_model_init(&r2);
    gpdm_err err;
    if (!CHECK(init_model(&a, &set, NULL, &err) == 0, "init") ||
        !CHECK(init_model(&b, &set, NULL, &err) == 0, "init"))
        goto out;
    /* plain run vs hooked run with snapshots: bit for bit the same model */
    gpdm_learn_result ra, rb;
    CHECK(gpdm_learn_run(&a, NULL, NULL, &ra, &err) == 0, "plain run: %s", err.msg);
    snaps sn;
    memset(&sn, 0, sizeof sn);
    sn.save_at = cut;
    snprintf(sn.path, sizeof sn.path, "%s/run.ckpt", test_tmpdir());
    gpdm_learn_hooks hk;
    memset(&hk, 0, sizeof hk);
    hk.snapshot_every = every;
    hk.snapshot = on_snapshot;
    hk.snapshot_ctx = &sn;
    CHECK(gpdm_learn_run_hooked(&b, &hk, NULL, NULL, &rb, &err) == 0, "hooked run: %s", err.msg);
    char pa[700], pb[700];
    CHECK(save_model(&a, "plain.gpdm", pa, sizeof pa) == 0 &&
              save_model(&b, "hooked.gpdm", pb, sizeof pb) == 0,
          "save both");
    CHECK(files_equal(pa, pb), "snapshots do not change the run: model files byte-identical");
    CHECK(sn.calls == iters / every, "snapshot every %d of %d iterations: %d calls", every, iters,
          sn.calls);
    CHECK(sn.bad_iter == 0, "snapshot model: iterations = report's, stop_reason running");
    CHECK(sn.bad_state == 0, "snapshot model: objective = L of its state, non-increasing (%d)",
          sn.bad_state);
    /* the checkpoint loads back exactly */
    gpdm_learn_ckpt ck;
    gpdm_err_clear(&err);
    if (!CHECK(gpdm_learn_ckpt_load(sn.path, &r1, &ck, &err) == 0, "ckpt load: %s", err.msg))
        goto out;
    CHECK(ck.present && ck.iterations == cut && r1.iterations == cut && ck.n_eval == sn.ck.n_eval &&
              ck.beta == sn.ck.beta && ck.seconds == 0.5 &&
              !strcmp(ck.output, "out dir/model.gpdm") && ck.w_updates == 0,
          "ckpt state round-trips (iter %d, n_eval %d/%d, beta %.17g/%.17g, output '%s')",
          ck.iterations, ck.n_eval, sn.ck.n_eval, ck.beta, sn.ck.beta, ck.output);
    CHECK(nonfinite_tokens(sn.path) == 0, "checkpoint holds only finite numbers");
    {
        char pc[700];
        gpdm_learn_ckpt ck2 = ck;
        gpdm_err_clear(&err);
        snprintf(pc, sizeof pc, "%s/again.ckpt", test_tmpdir());
        CHECK(gpdm_learn_ckpt_save(pc, &r1, &ck2, &err) == 0 && files_equal(pc, sn.path),
              "checkpoint save -> load -> save byte-identical");
        gpdm_model pm;
        gpdm_model_init(&pm);
        CHECK(gpdm_model_io_load(sn.path, &pm, &err) == 0, "a checkpoint is a model file: %s",
              err.msg);
        gpdm_model_free(&pm);
    }
    /* resume: the count continues to the cap; twice from the same checkpoint: identical */
    CHECK(gpdm_learn_ckpt_load(sn.path, &r2, &ck, &err) == 0, "ckpt load 2");
    double ck_f = r2.objective;
    gpdm_learn_hooks rh;
    memset(&rh, 0, sizeof rh);
    rh.resume = 1;
    rh.beta_init = ck.beta;
    gpdm_learn_result res1, res2;
    CHECK(gpdm_learn_run_hooked(&r1, &rh, NULL, NULL, &res1, &err) == 0, "resume 1: %s", err.msg);
    CHECK(gpdm_learn_run_hooked(&r2, &rh, NULL, NULL, &res2, &err) == 0, "resume 2: %s", err.msg);
    CHECK(r1.iterations == iters && res1.iterations == iters && !strcmp(r1.stop_reason, "max-iter"),
          "resumed run ends at the cap: %d iterations, %s", r1.iterations, r1.stop_reason);
    char p1[700], p2[700];
    save_model(&r1, "res1.gpdm", p1, sizeof p1);
    save_model(&r2, "res2.gpdm", p2, sizeof p2);
    CHECK(files_equal(p1, p2), "resume is deterministic: byte-identical models");
    CHECK(r1.objective_init == a.objective_init, "objective_init kept (L at the PCA start)");
    printf("resume at %d of %d: uninterrupted L %.9f, interrupted + resumed L %.9f (beta %.3g at "
           "the cut)\n",
           cut, iters, a.objective, r1.objective, ck.beta);
    CHECK(r1.objective < ck_f && isfinite(r1.objective),
          "resumed run makes progress from the checkpoint (%g -> %g)", ck_f, r1.objective);
    /* resume from a finished model: nothing left to do at the cap; more with a larger cap */
    {
        gpdm_learn_result rr;
        int it0 = a.iterations;
        double f0 = a.objective;
        CHECK(gpdm_learn_run_hooked(&a, &rh, NULL, NULL, &rr, &err) == 0 && a.iterations == it0 &&
                  a.objective == f0,
              "resume of a finished model at its cap: no change (%d)", a.iterations);
        a.settings.max_iter = it0 + 5;
        CHECK(gpdm_learn_run_hooked(&a, &rh, NULL, NULL, &rr, &err) == 0 &&
                  a.iterations == it0 + 5 && a.objective <= f0,
              "resume with a larger cap: %d iterations", a.iterations);
    }
out:
    gpdm_model_free(&a);
    gpdm_model_free(&b);
    gpdm_model_free(&r1);
    gpdm_model_free(&r2);
}

/* checkpoint blocks that are wrong: FILE:LINE, nothing loaded */
static void test_ckpt_errors(void)
{
    gpdm_learn_settings set;
    base_settings(&set, 3);
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_err err;
    if (!CHECK(init_model(&m, &set, NULL, &err) == 0, "init")) return;
    gpdm_learn_run(&m, NULL, NULL, NULL, &err);
    char good[700], mpath[700];
    snprintf(good, sizeof good, "%s/good.ckpt", test_tmpdir());
    gpdm_learn_ckpt ck;
    gpdm_learn_ckpt_init(&ck);
    ck.beta = 0.25;
    CHECK(gpdm_learn_ckpt_save(good, &m, &ck, &err) == 0, "save: %s", err.msg);
    save_model(&m, "plain3.gpdm", mpath, sizeof mpath);
    /* a plain model loads as a resumable state */
    gpdm_model m2;
    gpdm_model_init(&m2);
    gpdm_learn_ckpt c2;
    CHECK(gpdm_learn_ckpt_load(mpath, &m2, &c2, &err) == 0 && !c2.present && c2.iterations == 3,
          "a plain model is accepted (present %d, iterations %d)", c2.present, c2.iterations);
    gpdm_model_free(&m2);
    size_t len;
    char *text = test_read_file(good, &len);
    if (!CHECK(text != NULL, "read")) goto out;
    char *blk = strstr(text, "# gpdm-checkpoint 1\n");
    if (!CHECK(blk != NULL, "block present")) goto out;
    int block_line = 1;
    for (char *p = text; p < blk; p++)
        block_line += *p == '\n';
    struct {
        const char *from, *to; /* replace in the block */
        int dline;             /* line of the error, relative to the magic line */
        const char *msg;
    } cases[] = {
        {"# ckpt.beta 0.25\n", "# ckpt.beta -1\n", 5, "needs one finite number"},
        {"# ckpt.beta 0.25\n", "# ckpt.beta nan\n", 5, "needs one finite number"},
        {"# ckpt.beta 0.25\n", "", 7, "missing checkpoint key 'ckpt.beta'"},
        {"# ckpt.iterations 3\n", "# ckpt.iterations 4\n", 1, "differs from the model"},
        {"# ckpt.n_eval 0\n", "# ckpt.n_eval 0\n# ckpt.n_eval 1\n", 3, "given twice"},
        {"# ckpt.n_eval 0\n", "# ckpt.bogus 0\n", 2, "unknown checkpoint key"},
        {"# gpdm-checkpoint 1\n", "# gpdm-checkpoint 2\n", 0, "newer"},
        {"# ckpt.end\n", "", 7, "without 'ckpt.end'"},
        {"# ckpt.end\n", "# ckpt.end\n# ckpt.n_eval 1\n", 9, "after 'ckpt.end'"},
        {"# ckpt.end\n", "# ckpt.end\nX 1 1\n", 9, "after 'end'"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char *at = strstr(blk, cases[i].from);
        if (!CHECK(at != NULL, "case %zu pattern", i)) continue;
        size_t pre = (size_t)(at - text), fl = strlen(cases[i].from), tl = strlen(cases[i].to);
        char *bad = malloc(len + tl + 1);
        memcpy(bad, text, pre);
        memcpy(bad + pre, cases[i].to, tl);
        memcpy(bad + pre + tl, at + fl, len - pre - fl);
        bad[len - fl + tl] = '\0';
        char path[700];
        snprintf(path, sizeof path, "%s/bad%zu.ckpt", test_tmpdir(), i);
        test_write_file(path, bad, strlen(bad));
        free(bad);
        gpdm_model mm;
        gpdm_model_init(&mm);
        gpdm_learn_ckpt cc;
        gpdm_err_clear(&err);
        int rc = gpdm_learn_ckpt_load(path, &mm, &cc, &err);
        char want[800];
        snprintf(want, sizeof want, "%s:%d: ", path, block_line + cases[i].dline);
        CHECK(rc == GPDM_ERR_PARSE && strstr(err.msg, want) == err.msg &&
                  strstr(err.msg, cases[i].msg) && mm.X == NULL && !strchr(err.msg, '\n'),
              "bad block %zu: rc %d '%s' (want '%s...%s')", i, rc, err.msg, want, cases[i].msg);
        gpdm_model_free(&mm);
    }
out:
    free(text);
    gpdm_model_free(&m);
}

int main(void)
{
    test_require_data();
    quick = getenv("GPDM_TEST_QUICK") && atoi(getenv("GPDM_TEST_QUICK")) > 0;
    const char *paths[1] = {test_data("cmu/07_01.amc")};
    gpdm_err err;
    gpdm_err_clear(&err);
    if (gpdm_learn_load(test_data("cmu/07.asf"), paths, 1, 120.0, 0, &g_skel, &g_ms, &err)) {
        fprintf(stderr, "load: %s\n", err.msg);
        return 1;
    }
    test_transient_faults();
    test_persistent_faults();
    test_degenerate();
    test_clamps();
    test_checkpoint_resume();
    test_ckpt_errors();
    gpdm_learn_motions_free(&g_ms, 1);
    gpdm_skel_free(&g_skel);
    return test_summary();
}
