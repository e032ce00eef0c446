/* sample: the sampling driver (sample.h) as named stages: start states, trajectory
 * optimisation, HMC starts, HMC warm-up and sampling, diagnostics, the states to write,
 * reconstruction. Decoding and the output folder: sample_write.c. */
#include "gen/sample.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "cl/cl_util.h"
#include "cl/gen_cl.h"
#include "cl/hmc_cl.h"
#include "cl/precond_cl.h"
#include "core/gpdm_rng.h"
#include "gen/cycle.h"
#include "gen/hmc_adapt.h"
#include "gen/mcmc_diag.h"
#include "gen/precond.h"
#include "gen/recon.h"
#include "gen/sample_impl.h"
#include "model/opt.h"
#include "mocap/pose.h"

#define MAX_THREADS 16

/* ---- settings --------------------------------------------------------------------------- */

void gpdm_sample_settings_init(gpdm_sample_settings *s)
{
    memset(s, 0, sizeof *s);
    s->chains = GPDM_SAMPLE_CHAINS;
    s->frames = GPDM_SAMPLE_FRAMES;
    s->tau = 1.0;
    s->seed = 1;
    s->start_frame = 0;
    s->warmup = GPDM_SAMPLE_WARMUP;
    s->iters = GPDM_SAMPLE_ITERS;
    s->leapfrog = GPDM_SAMPLE_LEAPFROG;
    s->mode = GPDM_DYN_JOINT;
    s->backend = GPDM_SAMPLE_REF;
    s->formats = GPDM_SAMPLE_FMT_BVH;
    s->per_chain = 1;
    s->adapt_mass = 1;
    s->perturb = GPDM_SAMPLE_PERTURB;
    s->opt_iters = GPDM_SAMPLE_OPT_ITERS;
    s->place = GPDM_SAMPLE_PLACE_SAME;
    s->spacing = 0;
    s->keep_draws = 1;
    s->draws_out = 1;
    s->threads = 0;
    gpdm_gen_pred_opts_init(&s->predictor);
}

int gpdm_sample_precond_parse(const char *s, gpdm_sample_precond *out)
{
    gpdm_sample_precond p;
    if (s && !strcmp(s, "off")) p = GPDM_SAMPLE_PRECOND_OFF;
    else if (s && !strcmp(s, "laplace")) p = GPDM_SAMPLE_PRECOND_LAPLACE;
    else return 0;
    if (out) *out = p;
    return 1;
}

const char *gpdm_sample_precond_name(gpdm_sample_precond p)
{
    return p == GPDM_SAMPLE_PRECOND_LAPLACE ? "laplace" : "off";
}

int gpdm_sample_preset_parse(const char *s, gpdm_sample_preset *out)
{
    static const struct {
        const char *name;
        gpdm_sample_preset p;
    } tab[] = {{"fast", GPDM_SAMPLE_PRESET_FAST},
               {"balanced", GPDM_SAMPLE_PRESET_BALANCED},
               {"best", GPDM_SAMPLE_PRESET_BEST}};
    for (size_t i = 0; s && i < sizeof tab / sizeof tab[0]; i++)
        if (!strcmp(s, tab[i].name)) {
            if (out) *out = tab[i].p;
            return 1;
        }
    return 0;
}

const char *gpdm_sample_preset_name(gpdm_sample_preset p)
{
    switch (p) {
    case GPDM_SAMPLE_PRESET_FAST: return "fast";
    case GPDM_SAMPLE_PRESET_BEST: return "best";
    case GPDM_SAMPLE_PRESET_BALANCED: return "balanced";
    }
    return "?";
}

void gpdm_sample_preset_apply(gpdm_sample_settings *s, gpdm_sample_preset p)
{
    s->preset = p;
    s->pool = 0; /* every preset: each chain warms up on its own (chain c independent of C) */
    switch (p) {
    case GPDM_SAMPLE_PRESET_FAST:
        s->warmup = GPDM_SAMPLE_FAST_WARMUP;
        s->iters = GPDM_SAMPLE_FAST_ITERS;
        break;
    case GPDM_SAMPLE_PRESET_BEST:
        s->warmup = GPDM_SAMPLE_BEST_WARMUP;
        s->iters = GPDM_SAMPLE_BEST_ITERS;
        break;
    case GPDM_SAMPLE_PRESET_BALANCED:
        s->warmup = GPDM_SAMPLE_WARMUP;
        s->iters = GPDM_SAMPLE_ITERS;
        break;
    }
}

int gpdm_sample_settings_check(const gpdm_sample_settings *s, gpdm_err *err)
{
    if (!s) return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: no settings");
    if (s->chains < 1 || s->chains > 1000000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: chains must be 1 .. 1000000, got %d",
                            s->chains);
    if (s->frames < 3 || s->frames > 1000000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: frames must be 3 .. 1000000, got %d",
                            s->frames);
    if (!isfinite(s->tau) || !(s->tau > 0))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: tau must be finite and > 0");
    if (s->start_frame < GPDM_SAMPLE_START_SEQUENCES)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: bad start frame %d", s->start_frame);
    if (s->warmup < 0 || s->iters < 1 || s->leapfrog < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: need warmup >= 0, iters >= 1, leapfrog >= 1 (got %d, %d, %d)",
                            s->warmup, s->iters, s->leapfrog);
    if (s->mode != GPDM_DYN_JOINT && s->mode != GPDM_DYN_MARKOV)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: unknown energy mode");
    if (s->backend != GPDM_SAMPLE_REF && s->backend != GPDM_SAMPLE_CL)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: unknown backend");
    if (!s->formats || (s->formats & ~(GPDM_SAMPLE_FMT_BVH | GPDM_SAMPLE_FMT_AMC)))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: no (or an unknown) output format");
    if (!isfinite(s->perturb) || s->perturb < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: perturbation must be >= 0");
    if (s->init != GPDM_SAMPLE_INIT_MEAN && s->init != GPDM_SAMPLE_INIT_TRAINING)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: unknown start trajectory");
    if (s->opt_iters < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: optimisation iterations must be >= 0");
    if (s->place != GPDM_SAMPLE_PLACE_SAME && s->place != GPDM_SAMPLE_PLACE_LINE)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: unknown placement");
    if (!isfinite(s->spacing) || s->spacing < 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: spacing must be finite and >= 0");
    if (s->placement)
        for (int i = 0; i < 3 * s->chains; i++)
            if (!isfinite(s->placement[i]))
                return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: placement %d is not finite",
                                    i / 3);
    if (s->draws_out < 1 || s->draws_out > s->iters)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: draws per chain must be 1 .. iters (%d)", s->iters);
    if (s->draws_out > 1 && !s->keep_draws)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: more than one draw per chain needs "
                            "kept draws");
    if (!(s->smooth >= 0 && s->smooth <= 1000))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: smoothing must be 0 .. 1000 frames");
    if (s->pool < 0 || s->pool > 1000000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: pool must be 0 .. 1000000 chains");
    if (s->threads < 0 || s->threads > MAX_THREADS)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: threads must be 0 .. %d", MAX_THREADS);
    if (!gpdm_sample_preset_parse(gpdm_sample_preset_name(s->preset), NULL))
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: unknown preset");
    if (!(s->time_budget >= 0 && s->time_budget <= GPDM_SAMPLE_BUDGET_MAX_S))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: time budget must be 0 (off) or seconds in (0, %g]",
                            GPDM_SAMPLE_BUDGET_MAX_S);
    if (gpdm_gen_pred_opts_check(&s->predictor, err)) return GPDM_ERR_INVALID;
    if ((size_t)s->chains * (size_t)s->draws_out * (size_t)s->frames > (size_t)1 << 28)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: too many output frames (%d x %d x %d)",
                            s->chains, s->draws_out, s->frames);
    return GPDM_OK;
}

static int n_threads(const gpdm_sample_settings *s)
{
    if (s->threads > 0) return s->threads;
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    if (n < 1) n = 1;
    if (n > MAX_THREADS) n = MAX_THREADS;
    return (int)n;
}

/* ---- TIME BUDGET: cost model and choice (sample.h) -------------------------------------- */

/* The mass-matrix updates of an nw-iteration warm-up: the windows of Stan's schedule as
 * hmc_adapt.c's gpdm_hmc_window_setup / _end / _next place them (each update is followed by
 * a step-size search). */
static int mass_updates(int nw)
{
    if (nw < 20) return 0;
    int init = 75, term = 50, base = 25;
    if (init + term + base > nw) {
        init = (int)(0.15 * nw);
        term = (int)(0.1 * nw);
        base = nw - (init + term);
    }
    const int last = nw - term - 1;
    int next = init + base - 1, size = base, n = 0;
    while (next < nw) {
        n++;
        if (next == last) break;
        size *= 2;
        int nn = next + size;
        if (nn != last && nn + 2 * size >= nw - term) nn = last;
        next = nn;
    }
    return n;
}

double gpdm_sample_budget_predict(const gpdm_sample_budget_job *j, int w, int i)
{
    const double e = j->evals_per_iter;
    const int upd = j->adapt_mass && w >= GPDM_SAMPLE_MASS_MIN_WARMUP ? mass_updates(w) : 0;
    const double S = GPDM_SAMPLE_BUDGET_SEARCH * (1.0 + upd);
    if (j->pooled && w > 0)
        return j->spent_s + (1 + S + e * ((double)w + j->pilot_iters)) * j->eval_warm_s +
               (1 + e * (double)i) * j->eval_all_s;
    return j->spent_s + (1 + S + e * ((double)w + (double)i)) * j->eval_all_s;
}

int gpdm_sample_budget_pick(const gpdm_sample_budget_job *j, gpdm_sample_budget *out,
                            gpdm_err *err)
{
    if (!j || !out) return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: budget: no job");
    const char *bad = NULL;
    if (!(j->budget_s > 0) || !isfinite(j->budget_s)) bad = "budget_s > 0";
    else if (!(j->spent_s >= 0) || !isfinite(j->spent_s)) bad = "spent_s >= 0";
    else if (!(j->eval_warm_s >= 0) || !isfinite(j->eval_warm_s)) bad = "eval_warm_s >= 0";
    else if (!(j->eval_all_s >= 0) || !isfinite(j->eval_all_s)) bad = "eval_all_s >= 0";
    else if (j->evals_per_iter < 1) bad = "evals_per_iter >= 1";
    else if (j->pilot_iters < 0) bad = "pilot_iters >= 0";
    else if (j->warmup < 0 || j->iters < 1) bad = "warmup >= 0, iters >= 1";
    else if (j->min_warmup < 0 || j->min_warmup > j->warmup) bad = "0 <= min_warmup <= warmup";
    else if (j->min_iters < 1 || j->min_iters > j->iters) bad = "1 <= min_iters <= iters";
    else if (j->pooled && j->min_warmup < 1) bad = "min_warmup >= 1 when pooled (the pilot)";
    if (bad) return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: budget: need %s", bad);
    memset(out, 0, sizeof *out);
    out->budget_s = j->budget_s;
    out->want_warmup = j->warmup;
    out->want_iters = j->iters;
    out->eval_warm_s = j->eval_warm_s;
    out->eval_all_s = j->eval_all_s;
    out->evals_per_iter = j->evals_per_iter;
    out->spent_s = j->spent_s;
    const double B = j->budget_s;
    int w = j->warmup, i = j->min_iters;
    if (gpdm_sample_budget_predict(j, w, i) <= B) { /* the full warm-up fits: most iterations */
        int hi = j->iters;
        while (i < hi) {
            const int mid = i + (hi - i + 1) / 2;
            if (gpdm_sample_budget_predict(j, w, mid) <= B)
                i = mid;
            else
                hi = mid - 1;
        }
    } else { /* the floor's iterations: the longest warm-up that fits, or the floor */
        w = j->min_warmup;
        int hi = j->warmup;
        if (gpdm_sample_budget_predict(j, w, i) <= B)
            while (w < hi) {
                const int mid = w + (hi - w + 1) / 2;
                if (gpdm_sample_budget_predict(j, mid, i) <= B)
                    w = mid;
                else
                    hi = mid - 1;
            }
    }
    out->warmup = w;
    out->iters = i;
    out->predicted_s = gpdm_sample_budget_predict(j, w, i);
    out->fits = out->predicted_s <= B;
    out->trimmed = w < j->warmup || i < j->iters;
    return GPDM_OK;
}

void gpdm_sample_budget_describe(const gpdm_sample_budget *b, char *buf, size_t n)
{
    if (!buf || n == 0) return;
    if (!b || !(b->budget_s > 0)) {
        snprintf(buf, n, "no time budget");
        return;
    }
    snprintf(buf, n,
             "budget %g s: warm-up %d, %d sampling iteration(s)%s (probe: %.3g ms per "
             "evaluation of the warm-up chains, %.3g ms of all chains, %d evaluations per "
             "iteration; %.2f s spent before HMC; predicted %.2f s to the end of HMC)",
             b->budget_s, b->warmup, b->iters,
             !b->fits      ? ", the floor: over the budget"
             : b->trimmed ? ", lowered from the settings' to fit"
                          : ", the settings': they fit",
             1e3 * b->eval_warm_s, 1e3 * b->eval_all_s, b->evals_per_iter, b->spent_s,
             b->predicted_s);
}

/* ---- result ---------------------------------------------------------------------------- */

void gpdm_sample_result_init(gpdm_sample_result *r)
{
    memset(r, 0, sizeof *r);
}

void gpdm_sample_result_free(gpdm_sample_result *r)
{
    if (!r) return;
    free(r->chain);
    free(r->motion);
    free(r->latent);
    free(r->poses);
    free(r->sigma2);
    free(r->nearest);
    free(r->opt);
    free(r->opt_frame);
    free(r->opt_E0);
    free(r->opt_E);
    free(r->opt_iters);
    gpdm_hmc_result *h = &r->hmc;
    free(h->accept_rate);
    free(h->accept_stat);
    free(h->divergences);
    free(h->warmup_divergences);
    free(h->eps_chain);
    free(h->inv_mass);
    free(h->draws);
    free(h->energies);
    memset(r, 0, sizeof *r);
}

/* ---- a small parallel for -------------------------------------------------------------- */

typedef int (*par_fn)(void *inst, int item, int tid, gpdm_err *err);

typedef struct par_ctx {
    pthread_mutex_t mu;
    int next, n;
    par_fn fn;
    void *inst;
    int fail_item, fail_rc; /* lowest failing item and its status */
    gpdm_err fail_err;
} par_ctx;

typedef struct par_arg {
    par_ctx *p;
    int tid;
} par_arg;

static void par_loop(par_ctx *p, int tid)
{
    gpdm_err lerr;
    for (;;) {
        pthread_mutex_lock(&p->mu);
        int it = p->next < p->n ? p->next++ : -1;
        pthread_mutex_unlock(&p->mu);
        if (it < 0) return;
        gpdm_err_clear(&lerr);
        int rc = p->fn(p->inst, it, tid, &lerr);
        if (rc) {
            pthread_mutex_lock(&p->mu);
            if (p->fail_item < 0 || it < p->fail_item) {
                p->fail_item = it;
                p->fail_rc = rc;
                p->fail_err = lerr;
            }
            pthread_mutex_unlock(&p->mu);
        }
    }
}

static void *par_worker(void *arg)
{
    par_arg *a = arg;
    par_loop(a->p, a->tid);
    return NULL;
}

/* fn(inst, item, tid) for item 0..n-1 on up to nthreads threads (tid < nthreads). Returns
 * the status of the lowest failing item (its message into err), or GPDM_OK. */
static int par_run(int nthreads, int n, par_fn fn, void *inst, gpdm_err *err)
{
    par_ctx p;
    memset(&p, 0, sizeof p);
    p.n = n;
    p.fn = fn;
    p.inst = inst;
    p.fail_item = -1;
    if (nthreads > n) nthreads = n;
    if (nthreads < 1) nthreads = 1;
    pthread_mutex_init(&p.mu, NULL);
    pthread_t th[MAX_THREADS];
    par_arg args[MAX_THREADS];
    int started = 0;
    for (int t = 1; t < nthreads; t++) {
        args[t].p = &p;
        args[t].tid = t;
        if (pthread_create(&th[t], NULL, par_worker, &args[t]) != 0) break;
        started = t;
    }
    par_loop(&p, 0);
    for (int t = 1; t <= started; t++)
        pthread_join(th[t], NULL);
    pthread_mutex_destroy(&p.mu);
    if (p.fail_item >= 0) {
        if (err && !err->code) *err = p.fail_err;
        return p.fail_rc;
    }
    return GPDM_OK;
}

/* ---- start frames and optimisation ------------------------------------------------------ */

/* The k-th valid start frame (K with K + 1 in the same sequence) in frame order. */
static int valid_frame(const gpdm_model *m, int k)
{
    for (int s = 0; s < m->S; s++) {
        int cnt = m->starts[s + 1] - m->starts[s] - 1;
        if (k < cnt) return m->starts[s] + k;
        k -= cnt;
    }
    return -1;
}

/* the sequence holding row K */
static int seq_of(const gpdm_model *m, int K)
{
    for (int s = 0; s < m->S; s++)
        if (K < m->starts[s + 1]) return s;
    return m->S - 1;
}

int gpdm_sample_sequence_starts(const gpdm_model *m, int C, int slots, int *K, gpdm_err *err)
{
    const int S = m->S, U = slots > 0 && slots < C ? slots : C;
    if (C < 1) return GPDM_OK;
    long W = 0;
    int E = 0; /* sequences with a start (K, K + 1) */
    for (int s = 0; s < S; s++)
        if (m->starts[s + 1] - m->starts[s] >= 2) {
            W += m->starts[s + 1] - m->starts[s];
            E++;
        }
    if (!E) return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: no sequence has 2 frames");
    int *cnt = calloc((size_t)S, sizeof *cnt), *slot = malloc((size_t)U * sizeof *slot);
    double *rem = calloc((size_t)S, sizeof *rem), *cur = calloc((size_t)S, sizeof *cur);
    if (!cnt || !slot || !rem || !cur) {
        free(cnt), free(slot), free(rem), free(cur);
        return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
    }
    int given = 0; /* largest remainders of the quotas U N_s / W */
    for (int s = 0; s < S; s++) {
        const int len = m->starts[s + 1] - m->starts[s];
        if (len < 2) continue;
        const double quota = (double)U * len / (double)W;
        cnt[s] = (int)floor(quota);
        rem[s] = quota - cnt[s];
        given += cnt[s];
    }
    for (; given < U; given++) {
        int best = -1;
        for (int s = 0; s < S; s++)
            if (m->starts[s + 1] - m->starts[s] >= 2 && (best < 0 || rem[s] > rem[best])) best = s;
        cnt[best]++;
        rem[best] = -1;
    }
    for (int s = 0; U >= E && s < S; s++) /* every sequence at least once when U allows */
        if (m->starts[s + 1] - m->starts[s] >= 2 && cnt[s] == 0) {
            int big = 0;
            for (int t = 1; t < S; t++)
                if (cnt[t] > cnt[big]) big = t;
            cnt[big]--;
            cnt[s]++;
        }
    for (int u = 0; u < U; u++) { /* smooth weighted round robin */
        int pick = -1;
        for (int s = 0; s < S; s++) {
            cur[s] += cnt[s];
            if (cnt[s] > 0 && (pick < 0 || cur[s] > cur[pick])) pick = s;
        }
        cur[pick] -= U;
        slot[u] = m->starts[pick];
    }
    for (int c = 0; c < C; c++)
        K[c] = slot[c % U];
    free(cnt), free(slot), free(rem), free(cur);
    return GPDM_OK;
}

static int frame_ok(const gpdm_model *m, int K)
{
    for (int s = 0; s < m->S; s++)
        if (K >= m->starts[s] && K + 1 < m->starts[s + 1]) return 1;
    return 0;
}

typedef struct opt_job {
    const gpdm_dyn *d[MAX_THREADS]; /* one per thread: gpdm_dyn_optimise uses the dyn's own
                                       scratch (its mean prediction), so a dyn must not be
                                       shared by concurrent optimisations */
    const gpdm_model *m;
    const gpdm_sample_settings *s;
    gpdm_sample_result *res;
    double *sd; /* nopt x n: one-step predictive sd at the optimised trajectory */
    gpdm_cycle *cycles; /* S: each sequence's loop (init TRAINING), else NULL */
    int done;
    pthread_mutex_t mu;
    int cancelled;
} opt_job;

static int nomem(gpdm_err *err) { return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory"); }

/* The model's frame time (seconds per training row), 1/120 s when the codec has none. */
static double model_frame_time(const gpdm_model *m)
{
    const double ft = m->codec.frame_time * m->codec.step;
    return ft > 0 ? ft : 1.0 / 120;
}

/* The training trajectory from frame K (frame-major T x q into Xh): a walk along K's
 * sequence that wraps around its loop when the sequence is cyclic (cycle.h), continued past
 * the sequence's end by the mean prediction from its last two frames. */
static int training_start(const gpdm_dyn *dyn, const gpdm_model *m, const gpdm_cycle *cyc, int K,
                          int T, double *Xh, gpdm_err *err)
{
    const int q = m->q;
    int have = 0;
    for (int f = K; f >= 0 && have < T; f = gpdm_cycle_next(cyc, f), have++)
        for (int k = 0; k < q; k++) Xh[(size_t)have * q + k] = m->X[f + (size_t)k * m->N];
    if (have >= T) return GPDM_OK;
    /* the rest: mean prediction of T - have + 2 frames from the last two training frames */
    const int rest = T - have + 2;
    double *tail = malloc((size_t)rest * q * sizeof *tail);
    if (!tail) return nomem(err);
    int rc = gpdm_dyn_mean(dyn, Xh + (size_t)(have - 2) * q, Xh + (size_t)(have - 1) * q, rest,
                           tail, NULL, NULL, err);
    if (!rc) memcpy(Xh + (size_t)have * q, tail + 2 * q, (size_t)(T - have) * q * sizeof *tail);
    free(tail);
    return rc;
}

static int opt_one(void *inst, int j, int tid, gpdm_err *err)
{
    opt_job *o = inst;
    const gpdm_dyn *dyn = o->d[tid];
    const gpdm_model *m = o->m;
    const int T = o->res->T, q = m->q, K = o->res->opt_frame[j];
    double x1[64], x2[64];
    for (int k = 0; k < q; k++) {
        x1[k] = m->X[K + (size_t)k * m->N];
        x2[k] = m->X[K + 1 + (size_t)k * m->N];
    }
    double *Xh = o->res->opt + (size_t)j * T * q;
    gpdm_opt_params par;
    gpdm_opt_params_init(&par);
    par.max_iter = o->s->opt_iters;
    gpdm_dyn_opt_info info;
    memset(&info, 0, sizeof info);
    int rc = o->s->init == GPDM_SAMPLE_INIT_TRAINING
                 ? training_start(dyn, m, &o->cycles[seq_of(m, K)], K, T, Xh, err)
                 : gpdm_dyn_mean(dyn, x1, x2, T, Xh, NULL, NULL, err);
    if (rc) return rc;
    if (o->s->opt_iters > 0) {
        rc = gpdm_dyn_optimise_from(dyn, o->s->mode, T, &par, Xh, &info, err);
    } else {
        gpdm_dyn_work w;
        memset(&w, 0, sizeof w);
        rc = gpdm_dyn_work_init(&w, dyn, T, 1, err);
        if (!rc) rc = gpdm_dyn_energy(dyn, o->s->mode, Xh, T, &info.E_start, NULL, &w, err);
        info.E_end = info.E_start;
        gpdm_dyn_work_free(&w);
    }
    if (rc) return rc;
    o->res->opt_E0[j] = info.E_start;
    o->res->opt_E[j] = info.E_end;
    o->res->opt_iters[j] = info.opt.iterations;
    /* one-step predictive sd along the optimised trajectory */
    double *scr = malloc((size_t)2 * dyn->Nd * sizeof *scr);
    if (!scr) return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
    const int n = (T - 2) * q;
    for (int t = 2; t < T && !rc; t++) {
        double u[128], mu[64], s2 = 0;
        for (int k = 0; k < q; k++) {
            u[k] = Xh[(size_t)(t - 1) * q + k];
            u[q + k] = Xh[(size_t)(t - 2) * q + k];
        }
        rc = gpdm_dyn_predict(dyn, u, mu, &s2, scr, err);
        for (int k = 0; k < q; k++)
            o->sd[(size_t)j * n + (size_t)(t - 2) * q + k] = sqrt(s2);
    }
    free(scr);
    if (rc) return rc;
    pthread_mutex_lock(&o->mu);
    o->done++;
    if (o->s->progress && !o->cancelled) {
        gpdm_sample_report r;
        memset(&r, 0, sizeof r);
        r.stage = "optimise";
        r.iteration = o->done;
        r.total = o->res->nopt;
        if (o->s->progress(o->s->progress_inst, &r)) o->cancelled = 1;
    }
    pthread_mutex_unlock(&o->mu);
    return GPDM_OK;
}

/* ---- energy callbacks -------------------------------------------------------------------- */

typedef struct ref_thread {
    gpdm_dyn_work w;
    double *Xh, *g, *E; /* G x T x q, G x T x q, G */
} ref_thread;

typedef struct ref_energy {
    const gpdm_dyn *d;
    gpdm_dyn_mode mode;
    int C, T, q, n, nthreads;
    const double *x12; /* C x 2q: the start frames of each chain */
    ref_thread th[MAX_THREADS];
    /* the current call */
    const double *x;
    double *E, *grad;
    gpdm_err err; /* the first hard failure of a call */
} ref_energy;

static int ref_block(void *inst, int b, int tid, gpdm_err *err)
{
    ref_energy *re = inst;
    ref_thread *th = &re->th[tid];
    const int G = GPDM_SAMPLE_BLOCK, T = re->T, q = re->q, n = re->n;
    const int c0 = b * G, c1 = c0 + G < re->C ? c0 + G : re->C;
    for (int j = 0; j < G; j++) {
        const int c = c0 + j < c1 ? c0 + j : c0; /* padding: copies of the block's first chain */
        double *X = th->Xh + (size_t)j * T * q;
        memcpy(X, re->x12 + (size_t)c * 2 * q, (size_t)2 * q * sizeof *X);
        memcpy(X + 2 * q, re->x + (size_t)c * n, (size_t)n * sizeof *X);
    }
    gpdm_err lerr;
    gpdm_err_clear(&lerr);
    int rc = gpdm_dyn_energy_batch(re->d, re->mode, th->Xh, G, T, th->E, th->g, &th->w, &lerr);
    if (rc && rc != GPDM_ERR_NUMERIC) {
        if (err) *err = lerr;
        return rc;
    }
    for (int c = c0; c < c1; c++) {
        const int j = c - c0;
        re->E[c] = th->E[j];
        memcpy(re->grad + (size_t)c * n, th->g + ((size_t)j * T + 2) * q,
               (size_t)n * sizeof(double));
    }
    return GPDM_OK;
}

static int ref_energy_cb(void *inst, int C, const double *x, double *E, double *grad)
{
    ref_energy *re = inst;
    if (C != re->C) return GPDM_ERR_INVALID;
    re->x = x;
    re->E = E;
    re->grad = grad;
    const int nblk = (C + GPDM_SAMPLE_BLOCK - 1) / GPDM_SAMPLE_BLOCK;
    gpdm_err_clear(&re->err);
    return par_run(re->nthreads, nblk, ref_block, re, &re->err);
}

static void ref_energy_free(ref_energy *re)
{
    for (int t = 0; t < MAX_THREADS; t++) {
        gpdm_dyn_work_free(&re->th[t].w);
        free(re->th[t].Xh);
        free(re->th[t].g);
        free(re->th[t].E);
        memset(&re->th[t], 0, sizeof re->th[t]);
    }
}

static int ref_energy_init(ref_energy *re, const gpdm_dyn *d, gpdm_dyn_mode mode, int C, int T,
                           const double *x12, int nthreads, gpdm_err *err)
{
    memset(re, 0, sizeof *re);
    re->d = d;
    re->mode = mode;
    re->C = C;
    re->T = T;
    re->q = d->q;
    re->n = (T - 2) * d->q;
    re->x12 = x12;
    const int nblk = (C + GPDM_SAMPLE_BLOCK - 1) / GPDM_SAMPLE_BLOCK;
    re->nthreads = nthreads < nblk ? nthreads : nblk;
    const size_t G = GPDM_SAMPLE_BLOCK, sz = G * (size_t)T * (size_t)d->q;
    for (int t = 0; t < re->nthreads; t++) {
        ref_thread *th = &re->th[t];
        int rc = gpdm_dyn_work_init(&th->w, d, T, GPDM_SAMPLE_BLOCK, err);
        if (rc) {
            ref_energy_free(re);
            return rc;
        }
        th->Xh = malloc(sz * sizeof *th->Xh);
        th->g = malloc(sz * sizeof *th->g);
        th->E = malloc(G * sizeof *th->E);
        if (!th->Xh || !th->g || !th->E) {
            ref_energy_free(re);
            return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory for the energy");
        }
    }
    return GPDM_OK;
}

/* ---- HMC progress ---------------------------------------------------------------------- */

typedef struct hmc_prog {
    const gpdm_sample_settings *s;
    const gpdm_hmc *h; /* the driver's adaptation state (ref: the driver, cl: its host copy) */
    int nwarm;         /* this run's warm-up iterations (the pooled main run: 0) */
    int pilot;         /* 1: the pooled warm-up's pilot (stage "pool", all its iterations) */
    int ptotal;        /* the pilot's warm-up + sampling iterations */
} hmc_prog;

static int hmc_progress(void *inst, const gpdm_hmc_report *r)
{
    hmc_prog *hp = inst;
    gpdm_sample_report o;
    memset(&o, 0, sizeof o);
    o.stage = hp->pilot ? "pool" : r->warmup ? "warmup" : "sample";
    o.iteration = hp->pilot || r->warmup ? r->iteration + 1 : r->iteration - hp->nwarm + 1;
    o.total = hp->pilot ? hp->ptotal : r->warmup ? hp->s->warmup : hp->s->iters;
    o.mean_accept = r->mean_accept;
    o.eps = r->eps;
    o.divergences = r->divergences;
    o.total_divergences = r->total_divergences;
    if (hp->h) {
        o.chains = hp->h->C;
        o.chain_accept = gpdm_hmc_iter_accept(hp->h);
        o.chain_eps = hp->h->epsc;
    }
    return hp->s->progress(hp->s->progress_inst, &o);
}

/* ---- diagnostics ----------------------------------------------------------------------- */

typedef struct diag_job {
    const double *draws; /* C x K x n */
    int C, K, n;
    double *rhat, *ess; /* n each */
    double *buf;        /* nthreads x C K */
} diag_job;

static int diag_one(void *inst, int i, int tid, gpdm_err *err)
{
    diag_job *dj = inst;
    const size_t CK = (size_t)dj->C * dj->K;
    double *x = dj->buf + (size_t)tid * CK;
    for (size_t ck = 0; ck < CK; ck++)
        x[ck] = dj->draws[ck * dj->n + i];
    gpdm_mcmc_diag dg;
    int rc = gpdm_mcmc_diag_compute(x, dj->C, dj->K, &dg, err);
    if (rc) return rc;
    dj->rhat[i] = dg.rhat;
    dj->ess[i] = dg.ess_bulk;
    return GPDM_OK;
}

static gpdm_sample_stat stat_of(const double *v, size_t n)
{
    gpdm_sample_stat s = {NAN, NAN, NAN, NAN};
    if (n == 0) return s;
    double sum = 0, mn = v[0], mx = v[0];
    for (size_t i = 0; i < n; i++) {
        sum += v[i];
        mn = fmin(mn, v[i]);
        mx = fmax(mx, v[i]);
    }
    const double mean = sum / (double)n;
    double ss = 0;
    for (size_t i = 0; i < n; i++)
        ss += (v[i] - mean) * (v[i] - mean);
    s.mean = mean;
    s.sd = n > 1 ? sqrt(ss / (double)(n - 1)) : 0;
    s.min = mn;
    s.max = mx;
    return s;
}

/* ---- nearest training pose -------------------------------------------------------------- */

static void nearest_pose(const gpdm_model *m, const double *poses, int P, int ldp, double *out)
{
    const int N = m->N, D = m->D;
    int *cols = malloc((size_t)D * sizeof *cols), na = 0;
    if (!cols) {
        for (int p = 0; p < P; p++)
            out[p] = NAN;
        return;
    }
    for (int j = 0; j < D; j++)
        if (m->codec.col_role[j] == GPDM_POSE_ROOT_ROT || m->codec.col_role[j] == GPDM_POSE_ANGLE)
            cols[na++] = j;
    if (na == 0)
        for (int j = 0; j < D; j++)
            cols[na++] = j;
    for (int p = 0; p < P; p++) {
        double best = INFINITY;
        for (int i = 0; i < N; i++) {
            double d2 = 0;
            for (int a = 0; a < na && d2 < best; a++) {
                const int j = cols[a];
                const double t =
                    poses[p + (size_t)j * ldp] - m->codec.col_mean[j] - m->Y[i + (size_t)j * N];
                d2 += t * t;
            }
            if (d2 < best) best = d2;
        }
        out[p] = sqrt(best / na);
    }
    free(cols);
}

/* ---- the run: stages ---------------------------------------------------------------------- */

/* Latent trajectory (T x q frame-major) of chain c at kept draw k (-1: optimised start,
 * k == K or no draws: the final state xf). */
static void state_latent(const gpdm_sample_result *res, const double *x12, const double *xfinal,
                         const double *opt_c, int c, int k, double *out)
{
    const int q = res->q, n = res->n;
    memcpy(out, x12 + (size_t)c * 2 * q, (size_t)2 * q * sizeof *out);
    const double *src;
    if (k < 0)
        src = opt_c + (size_t)2 * q;
    else if (res->hmc.draws && k < res->K)
        src = res->hmc.draws + ((size_t)c * res->K + (size_t)k) * n;
    else
        src = xfinal + (size_t)c * n;
    memcpy(out + (size_t)2 * q, src, (size_t)n * sizeof *out);
}


/* The model and settings can run: latent size, dynamics pairs, the start frame, the
 * predictors' form (pc, OUT) and a memory estimate (refuse runs that cannot fit rather than
 * let the allocator overcommit). */
static int run_check(const gpdm_model *m, const gpdm_sample_settings *s, gpdm_gen_pred_choice *pc,
                     gpdm_err *err)
{
    int rc = gpdm_sample_settings_check(s, err);
    if (rc) return rc;
    rc = gpdm_model_check(m, err);
    if (rc) return rc;
    if (m->q > 64)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: latent dimension %d > 64", m->q);
    if (m->N - 2 * m->S < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: the model has no dynamics pairs");
    for (int c = 0; c < (s->start_frames ? s->chains : 1); c++) {
        const int K = s->start_frames ? s->start_frames[c] : s->start_frame;
        if ((K >= 0 || s->start_frames) && !frame_ok(m, K))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "sample: start frame %d: frames %d and %d are not in one "
                                "training sequence (N = %d)",
                                K, K, K + 1, m->N);
    }
    if ((rc = gpdm_gen_pred_resolve(m, &s->predictor, pc, err))) return rc;
    /* Nd, Ny: the predictors' points (all pairs and frames, or the inducing ones) */
    const double Cd = s->chains, Td = s->frames, nd = (Td - 2) * m->q;
    const double MTd = Cd * s->draws_out * Td, Nd = pc->m_x, Ny = pc->m_y;
    double bytes = 8.0 * (MTd * (m->q + m->D + 2) + 12.0 * Cd * nd +
                          (s->keep_draws ? Cd * s->iters * (nd + 1) : 0) +
                          (double)GPDM_SAMPLE_BLOCK * Td * (2.0 * Nd + Td) * n_threads(s) +
                          (double)GPDM_RECON_CHUNK * Ny + Nd * Nd + Ny * Ny);
    if (s->backend == GPDM_SAMPLE_CL) bytes += 8.0 * Cd * Td * (3.0 * Nd + 2.0 * Td);
    if (bytes > GPDM_SAMPLE_MAX_BYTES)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: %d chains x %d frames need about %.3g GiB, more than the "
                            "%.0f GiB limit",
                            s->chains, s->frames, bytes / 1073741824.0,
                            GPDM_SAMPLE_MAX_BYTES / 1073741824.0);
    return GPDM_OK;
}

/* res's sizes and its per-chain, per-motion and per-frame arrays. */
static int result_alloc(const gpdm_model *m, const gpdm_sample_settings *s, gpdm_sample_result *res,
                        gpdm_err *err)
{
    const int C = s->chains, T = s->frames, q = m->q;
    res->C = C;
    res->T = T;
    res->q = q;
    res->D = m->D;
    res->n = (T - 2) * q;
    res->K = s->keep_draws ? s->iters : 0;
    res->M = C * s->draws_out;
    const size_t MT = (size_t)res->M * T;
    res->chain = calloc((size_t)C, sizeof *res->chain);
    res->motion = calloc((size_t)res->M, sizeof *res->motion);
    res->latent = malloc(MT * q * sizeof *res->latent);
    res->poses = malloc(MT * m->D * sizeof *res->poses);
    res->sigma2 = malloc(MT * sizeof *res->sigma2);
    res->nearest = malloc(MT * sizeof *res->nearest);
    if (!res->chain || !res->motion || !res->latent || !res->poses || !res->sigma2 || !res->nearest)
        return nomem(err);
    return GPDM_OK;
}

/* Stage 1, start states: each chain's start frame K (fixed or drawn from its own stream) and
 * its two fixed frames x12 (C x 2q: X_K, X_K+1); the distinct start frames, in frame order, in
 * res->opt_frame (res->nopt of them, with their res->opt* arrays allocated) and chain_opt[c],
 * the index of chain c's start among them; *sd (nopt x n) allocated for stage 2. */
static int stage_start_states(const gpdm_model *m, const gpdm_sample_settings *s,
                              gpdm_sample_result *res, double *x12 /* OUT C x 2q */,
                              int *chain_opt /* OUT C */, double **sd /* OUT */, gpdm_err *err)
{
    const int C = res->C, T = res->T, q = res->q, n = res->n, nvalid = m->N - m->S;
    unsigned char *used = calloc((size_t)m->N, 1);
    if (!used) return nomem(err);
    int *seqK = NULL; /* START_SEQUENCES: slots per the pool, so chain j P + p shares pilot p's */
    if (!s->start_frames && s->start_frame == GPDM_SAMPLE_START_SEQUENCES) {
        const int slots = s->pool > 0 && s->warmup > 0 ? s->pool : C;
        seqK = malloc((size_t)C * sizeof *seqK);
        int rc = seqK ? gpdm_sample_sequence_starts(m, C, slots, seqK, err) : nomem(err);
        if (rc) {
            free(seqK);
            free(used);
            return rc;
        }
    }
    for (int c = 0; c < C; c++) {
        int K = s->start_frames ? s->start_frames[c] : seqK ? seqK[c] : s->start_frame;
        if (K == GPDM_SAMPLE_START_RANDOM) {
            uint32_t u =
                gpdm_rng_u32(gpdm_rng_make(s->seed, (uint32_t)c), 0, GPDM_RNG_INIT_FRAME, 0);
            K = valid_frame(m, (int)(((uint64_t)u * (uint64_t)nvalid) >> 32));
        }
        res->chain[c].start_frame = K;
        used[K] = 1;
        for (int k = 0; k < q; k++) {
            x12[(size_t)c * 2 * q + k] = m->X[K + (size_t)k * m->N];
            x12[(size_t)c * 2 * q + q + k] = m->X[K + 1 + (size_t)k * m->N];
        }
    }
    free(seqK);
    int nopt = 0;
    for (int i = 0; i < m->N; i++)
        nopt += used[i];
    res->nopt = nopt;
    res->opt_frame = malloc((size_t)nopt * sizeof *res->opt_frame);
    res->opt_iters = calloc((size_t)nopt, sizeof *res->opt_iters);
    res->opt_E0 = malloc((size_t)nopt * sizeof *res->opt_E0);
    res->opt_E = malloc((size_t)nopt * sizeof *res->opt_E);
    res->opt = malloc((size_t)nopt * T * q * sizeof *res->opt);
    *sd = malloc((size_t)nopt * n * sizeof **sd);
    if (!res->opt_frame || !res->opt_iters || !res->opt_E0 || !res->opt_E || !res->opt || !*sd) {
        free(used);
        return nomem(err);
    }
    int j = 0;
    for (int i = 0; i < m->N; i++)
        if (used[i]) res->opt_frame[j++] = i;
    for (int c = 0; c < C; c++)
        for (int k = 0; k < nopt; k++)
            if (res->opt_frame[k] == res->chain[c].start_frame) chain_opt[c] = k;
    free(used);
    return GPDM_OK;
}

/* Stage 2, trajectory optimisation: for each distinct start, the trajectory res->opt that
 * minimises E (or the mean prediction with 0 iterations), its energies and the one-step
 * predictive sd along it (sd, nopt x n), on up to nth threads; each thread but the first gets
 * its own copy of the dynamics (dcopy[t], freed by the caller). */
static int stage_optimise(const gpdm_model *m, const gpdm_sample_settings *s, const gpdm_dyn *d,
                          gpdm_dyn *dcopy /* [MAX_THREADS] */, int nth, gpdm_sample_result *res,
                          double *sd /* OUT nopt x n */, gpdm_err *err)
{
    opt_job oj;
    memset(&oj, 0, sizeof oj);
    int rc = GPDM_OK;
    const int nd = nth < res->nopt ? nth : res->nopt;
    oj.d[0] = d;
    for (int t = 1; t < nd && !rc; t++) {
        rc = gpdm_dyn_copy(&dcopy[t], d, err);
        oj.d[t] = &dcopy[t];
    }
    if (rc) return rc;
    oj.m = m;
    oj.s = s;
    oj.res = res;
    oj.sd = sd;
    if (s->init == GPDM_SAMPLE_INIT_TRAINING) {
        oj.cycles = calloc((size_t)m->S, sizeof *oj.cycles);
        if (!oj.cycles) return nomem(err);
        for (int q = 0; q < m->S && !rc; q++)
            rc = gpdm_cycle_find(m, q, model_frame_time(m), &oj.cycles[q], err);
    }
    pthread_mutex_init(&oj.mu, NULL);
    if (!rc) rc = par_run(nth, res->nopt, opt_one, &oj, err);
    if (!rc && oj.cancelled) rc = gpdm_err_set(err, GPDM_ERR_CANCELLED, "sample: cancelled");
    pthread_mutex_destroy(&oj.mu);
    free(oj.cycles);
    return rc;
}

/* Stage 3, HMC starts: x0 (C x n) = each chain's optimised trajectory + perturb x its
 * one-step sd x a standard normal draw from the chain's stream. */
static int stage_hmc_starts(const gpdm_sample_settings *s, const gpdm_sample_result *res,
                            const int *chain_opt, const double *sd, double *x0 /* OUT C x n */,
                            gpdm_err *err)
{
    const int C = res->C, T = res->T, q = res->q, n = res->n;
    double *zero = calloc((size_t)n, sizeof *zero);
    if (!zero) return nomem(err);
    gpdm_hmc_perturb(s->seed, C, n, zero, 1.0, NULL, x0);
    free(zero);
    for (int c = 0; c < C; c++) {
        const int j = chain_opt[c];
        const double *centre = res->opt + ((size_t)j * T + 2) * q, *sdj = sd + (size_t)j * n;
        double *x = x0 + (size_t)c * n;
        for (int i = 0; i < n; i++)
            x[i] = centre[i] + (s->perturb * sdj[i]) * x[i];
    }
    return GPDM_OK;
}

/* The OpenCL side of a cl run: the context (kept for the reconstruction) and the energy
 * provider the HMC stage creates on it. */
typedef struct sample_device {
    gpdm_cl_ctx ctx;
    gpdm_cl_energy cle;
} sample_device;

static void sample_device_free(sample_device *dev)
{
    gpdm_cl_energy_free(&dev->cle);
    gpdm_cl_ctx_free(&dev->ctx);
}

static void hmc_options(const gpdm_sample_settings *s, const gpdm_dyn *d, gpdm_hmc_opts *ho)
{
    gpdm_hmc_opts_init(ho);
    ho->seed = s->seed;
    ho->n_warmup = s->warmup;
    ho->n_iter = s->iters;
    ho->L = s->leapfrog;
    ho->tau = s->tau;
    ho->eps0 = sqrt(1.0 / d->a[3]); /* the dynamics noise sd: a model constant */
    if (s->precond == GPDM_SAMPLE_PRECOND_LAPLACE)
        ho->eps0 = 1.0; /* z: unit Hessian at the mode (precond.h) */
    ho->eps_search = 1;
    ho->adapt_eps = s->warmup > 0;
    /* the mass matrix from a short warm-up: Stan's windows then hold a few iterations of
     * positions that barely moved at the first step size, and the step-size search after
     * the update can jump to a step that diverges (07_01 at tau 1, 16 chains, markov, 20
     * warm-up iterations: acceptance 0.32 per chain, 0.00 pooled; without the mass matrix
     * 0.89 and 0.84). Below GPDM_SAMPLE_MASS_MIN_WARMUP only the step size adapts. */
    ho->adapt_mass = s->adapt_mass && s->warmup >= GPDM_SAMPLE_MASS_MIN_WARMUP;
    ho->per_chain = s->per_chain;
    ho->keep_draws = s->keep_draws;
}

/* The whole HMC run on the device (hmc_cl.h): results into res->hmc, final states and
 * energies into xfinal (C x n) and Efinal (C). */
static int hmc_run_device(gpdm_cl_energy *cle, const gpdm_hmc_opts *ho, const double *x0,
                          hmc_prog *hp, gpdm_sample_result *res, double *xfinal, double *Efinal,
                          gpdm_err *err)
{
    gpdm_hmc_cl hcl;
    memset(&hcl, 0, sizeof hcl);
    int rc = gpdm_hmc_cl_init(&hcl, cle, ho, x0, err);
    hp->h = &hcl.host;
    if (!rc) rc = gpdm_hmc_cl_run(&hcl, err);
    if (!rc) {
        res->hmc = hcl.host.res;
        memset(&hcl.host.res, 0, sizeof hcl.host.res);
        memcpy(xfinal, hcl.host.x, (size_t)res->C * res->n * sizeof *xfinal);
        memcpy(Efinal, hcl.host.E, (size_t)res->C * sizeof *Efinal);
    }
    gpdm_hmc_cl_free(&hcl);
    return rc;
}

/* HMC on the host (hmc.h) over the energy callback efn: as hmc_run_device. cb_err is the
 * callback's own error record, whose message replaces the driver's generic one. */
static int hmc_run_host(gpdm_hmc_energy efn, void *einst, const gpdm_err *cb_err,
                        const gpdm_hmc_opts *ho, const double *x0, hmc_prog *hp,
                        gpdm_sample_result *res, double *xfinal, double *Efinal, gpdm_err *err)
{
    gpdm_hmc h;
    memset(&h, 0, sizeof h);
    int rc = gpdm_hmc_init(&h, res->C, res->n, ho, efn, einst, x0, err);
    hp->h = &h;
    if (!rc) rc = gpdm_hmc_run(&h, err);
    if (rc && cb_err->code && err && strstr(err->msg, "energy callback failed"))
        gpdm_err_reset(err, rc, "%s", cb_err->msg);
    if (!rc) {
        res->hmc = h.res;
        memset(&h.res, 0, sizeof h.res);
        memcpy(xfinal, h.x, (size_t)res->C * res->n * sizeof *xfinal);
        memcpy(Efinal, h.E, (size_t)res->C * sizeof *Efinal);
    }
    gpdm_hmc_free(&h);
    return rc;
}

/* Backend cl: dev's context (opened on first use) and its energy provider dev->cle made anew
 * for this run's res->C chains; res->backend_desc names the device. */
static int open_device_energy(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                              sample_device *dev, gpdm_sample_result *res, gpdm_err *err)
{
    int rc;
    if (!dev->ctx.context) {
        rc = gpdm_cl_ctx_init(&dev->ctx, s->device[0] ? s->device : NULL, err);
        if (rc) return rc;
    }
    gpdm_cl_energy_free(&dev->cle);
    rc = gpdm_gen_cl_energy_create(&dev->ctx, d, res->T, res->C, s->mode, x12, &dev->cle, err);
    if (rc) return rc;
    snprintf(res->backend_desc, sizeof res->backend_desc, "cl (%.180s, %.80s; %s)",
             dev->ctx.info.name, dev->ctx.platform_name, "energy and HMC on the device");
    return GPDM_OK;
}

/* ---- LAPLACE PRECONDITIONER (precond.h): its factors per distinct start ------------------ */

typedef struct sample_precond {
    gpdm_precond p;         /* J = 0: off */
    const int *chain_opt;   /* C: chain c's centre (its distinct start); a run of the first
                               C' chains uses the first C' entries */
} sample_precond;

/* The finite differences' energy: batches of B centres x 2G difference points through the
 * reference energy, each point with its centre's start frames (res->opt's first two frames).
 * Each centre's points fill whole GPDM_SAMPLE_BLOCK-chain blocks of their own (padded with
 * copies of its first point), so a centre's factor does not depend on which other starts the
 * run has (DETERMINISM); a short last batch leaves its unused blocks at the first centre's. */
typedef struct precond_fd {
    ref_energy re;
    const gpdm_sample_result *res;
    int B, G, per, call; /* per: 2G rounded up to whole blocks */
    double *x12, *x, *E, *g; /* re.C = B per: x 2q, x n, 1, x n */
} precond_fd;

static int precond_fd_cb(void *inst, int C, const double *x, double *E, double *grad)
{
    precond_fd *f = inst;
    const int q = f->res->q, T = f->res->T, n = f->res->n, two = 2 * f->G;
    if (C > f->B * two || C % two) return GPDM_ERR_INVALID;
    for (int c = 0; c < f->re.C; c++) {
        const int b = c / f->per < C / two ? c / f->per : 0, k = c % f->per;
        const int src = b * two + (k < two ? k : 0), j = f->call * f->B + b;
        memcpy(f->x12 + (size_t)c * 2 * q, f->res->opt + (size_t)j * T * q, sizeof(double) * 2 * q);
        memcpy(f->x + (size_t)c * n, x + (size_t)src * n, sizeof(double) * n);
    }
    f->call++;
    int rc = ref_energy_cb(&f->re, f->re.C, f->x, f->E, f->g);
    for (int c = 0; c < C; c++) {
        const size_t at = (size_t)(c / two) * f->per + c % two;
        E[c] = f->E[at];
        memcpy(grad + (size_t)c * n, f->g + at * n, sizeof(double) * n);
    }
    return rc;
}

/* Builds pc->p for every distinct start of res (its optimised trajectory the centre), on the
 * reference energy whatever the backend (so both backends precondition alike). */
static int stage_precond(const gpdm_sample_settings *s, const gpdm_dyn *d, const int *chain_opt,
                         int nth, const gpdm_sample_result *res, sample_precond *pc, gpdm_err *err)
{
    const int J = res->nopt, T = res->T, q = res->q, n = res->n;
    precond_fd f;
    memset(&f, 0, sizeof f);
    f.res = res;
    /* the markov energy's Hessian is banded (2 frames); the joint one couples all frames */
    const int window = s->mode == GPDM_DYN_MARKOV ? GPDM_PRECOND_FRAMES : T;
    f.G = gpdm_precond_groups(q, window, T - 2);
    f.B = J < 8 ? J : 8;
    f.per = (2 * f.G + GPDM_SAMPLE_BLOCK - 1) / GPDM_SAMPLE_BLOCK * GPDM_SAMPLE_BLOCK;
    const int full = f.B * f.per;
    double *centres = malloc(sizeof(double) * (size_t)J * n);
    f.x12 = malloc(sizeof(double) * (size_t)full * 2 * q);
    f.x = malloc(sizeof(double) * (size_t)full * n);
    f.g = malloc(sizeof(double) * (size_t)full * n);
    f.E = malloc(sizeof(double) * (size_t)full);
    int rc = centres && f.x12 && f.x && f.g && f.E ? GPDM_OK : nomem(err);
    if (!rc) rc = ref_energy_init(&f.re, d, s->mode, full, T, f.x12, nth, err);
    if (!rc) {
        for (int j = 0; j < J; j++)
            memcpy(centres + (size_t)j * n, res->opt + ((size_t)j * T + 2) * q, sizeof(double) * n);
        rc = gpdm_precond_build(&pc->p, J, n, q, window, centres, s->tau, precond_fd_cb, &f, f.B,
                                err);
        if (rc && f.re.err.code && err) gpdm_err_reset(err, rc, "%s", f.re.err.msg);
    }
    pc->chain_opt = chain_opt;
    ref_energy_free(&f.re);
    free(centres);
    free(f.x12);
    free(f.x);
    free(f.g);
    free(f.E);
    return rc;
}

/* hmc_run_backend on z (precond.h): the starts x0 into z, the energy wrapped, the final states
 * and kept draws back into x. The step size and inverse mass in res->hmc are z's. */
static int hmc_run_precond(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                           const gpdm_hmc_opts *ho, const double *x0, int nth, sample_device *dev,
                           const sample_precond *pc, hmc_prog *hp, gpdm_sample_result *res,
                           double *xfinal, double *Efinal, gpdm_err *err)
{
    const int C = res->C, T = res->T, n = res->n;
    double *z0 = malloc(sizeof(double) * (size_t)C * n);
    if (!z0) return nomem(err);
    memcpy(z0, x0, sizeof(double) * (size_t)C * n);
    gpdm_precond_rows_to_z(&pc->p, pc->chain_opt, C, z0);
    int rc;
    if (s->backend == GPDM_SAMPLE_REF) {
        ref_energy re;
        gpdm_precond_energy pw;
        memset(&re, 0, sizeof re);
        memset(&pw, 0, sizeof pw);
        rc = ref_energy_init(&re, d, s->mode, C, T, x12, nth, err);
        if (!rc) rc = gpdm_precond_energy_init(&pw, &pc->p, C, pc->chain_opt, ref_energy_cb, &re, err);
        if (!rc) {
            snprintf(res->backend_desc, sizeof res->backend_desc,
                     "ref (%d thread%s; Laplace preconditioner)", re.nthreads,
                     re.nthreads == 1 ? "" : "s");
            rc = hmc_run_host(gpdm_precond_energy_cb, &pw, &re.err, ho, z0, hp, res, xfinal,
                              Efinal, err);
        }
        gpdm_precond_energy_free(&pw);
        ref_energy_free(&re);
    } else {
        gpdm_cl_energy pw;
        memset(&pw, 0, sizeof pw);
        rc = open_device_energy(s, d, x12, dev, res, err);
        if (!rc) rc = gpdm_precond_cl_create(&dev->cle, &pc->p, pc->chain_opt, &pw, err);
        if (!rc) {
            strncat(res->backend_desc, "; Laplace preconditioner",
                    sizeof res->backend_desc - strlen(res->backend_desc) - 1);
            rc = hmc_run_device(&pw, ho, z0, hp, res, xfinal, Efinal, err);
        }
        gpdm_cl_energy_free(&pw);
    }
    free(z0);
    if (rc) return rc;
    gpdm_precond_rows_to_x(&pc->p, pc->chain_opt, C, 1, xfinal);
    if (res->hmc.draws) gpdm_precond_rows_to_x(&pc->p, pc->chain_opt, C, res->hmc.K, res->hmc.draws);
    return GPDM_OK;
}

/* One HMC run of res->C chains from x0 on the settings' backend (ref: the energy in
 * 8-chain blocks on nth threads; cl: on dev's device, its context opened on first use, the
 * energy provider made for this run's chain count and freed after). x12: the runs' start
 * frames (res->C x 2q). */
static int hmc_run_backend(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                           const gpdm_hmc_opts *ho, const double *x0, int nth, sample_device *dev,
                           const sample_precond *pc, hmc_prog *hp, gpdm_sample_result *res,
                           double *xfinal, double *Efinal, gpdm_err *err)
{
    const int C = res->C, T = res->T;
    int rc;
    if (pc->p.J) return hmc_run_precond(s, d, x12, ho, x0, nth, dev, pc, hp, res, xfinal, Efinal, err);
    if (s->backend == GPDM_SAMPLE_REF) {
        ref_energy re;
        memset(&re, 0, sizeof re);
        rc = ref_energy_init(&re, d, s->mode, C, T, x12, nth, err);
        if (!rc) {
            snprintf(res->backend_desc, sizeof res->backend_desc, "ref (%d thread%s)", re.nthreads,
                     re.nthreads == 1 ? "" : "s");
            rc = hmc_run_host(ref_energy_cb, &re, &re.err, ho, x0, hp, res, xfinal, Efinal, err);
        }
        ref_energy_free(&re);
        return rc;
    }
    rc = open_device_energy(s, d, x12, dev, res, err);
    return rc ? rc : hmc_run_device(&dev->cle, ho, x0, hp, res, xfinal, Efinal, err);
}

/* POOLED WARM-UP (sample.h, settings.pool): P = min(pool, C) pilot chains - chains
 * 0 .. P-1's starts, their own seed (seed ^ GPDM_SAMPLE_POOL_SALT) - warm up with one step
 * size and mass shared among them, then sample GPDM_SAMPLE_POOL_THIN * ceil(C / P)
 * iterations; minv (n) is their adapted inverse mass, and x0 (IN/OUT,
 * C x n) every chain's start: chain c = j P + p starts from the pilot p's draw at sampling
 * iteration THIN (j + 1) - 1 (the same whatever C), moved from pilot p's optimised
 * trajectory onto chain c's (the deviation kept). Fills res->pool_*. */
static int stage_pool(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                      const int *chain_opt, double *x0, int nth, sample_device *dev,
                      const sample_precond *pc, gpdm_sample_result *res, double *minv,
                      gpdm_err *err)
{
    gpdm_sample_result pr;
    memset(&pr, 0, sizeof pr);
    const int C = res->C, n = res->n, T = res->T, q = res->q;
    const int P = s->pool < C ? s->pool : C, per = (C + P - 1) / P;
    pr.C = P, pr.T = T, pr.q = q, pr.n = n;
    res->pool_chains = P;
    gpdm_hmc_opts ho;
    hmc_options(s, d, &ho);
    ho.seed = s->seed ^ GPDM_SAMPLE_POOL_SALT;
    ho.n_iter = GPDM_SAMPLE_POOL_THIN * per;
    ho.per_chain = 0;
    ho.keep_draws = 1;
    hmc_prog hp = {s, NULL, s->warmup, 1, ho.n_warmup + ho.n_iter};
    if (s->progress) {
        ho.progress = hmc_progress;
        ho.progress_inst = &hp;
    }
    double *xf = malloc(sizeof(double) * (size_t)P * n), *Ef = malloc(sizeof(double) * P);
    int rc = xf && Ef ? hmc_run_backend(s, d, x12, &ho, x0, nth, dev, pc, &hp, &pr, xf, Ef, err)
                      : nomem(err);
    if (!rc) {
        res->pool_eps = pr.hmc.eps;
        res->pool_calls = pr.hmc.energy_calls;
        for (int i = 0; i < n; i++) minv[i] = pr.hmc.inv_mass[i]; /* shared: chain 0's row */
        const int K = pr.hmc.K;
        for (int c = 0; c < C; c++) {
            const int p = c % P, k = GPDM_SAMPLE_POOL_THIN * (c / P + 1) - 1;
            const double *draw = pr.hmc.draws + ((size_t)p * K + k) * n;
            const double *cp = res->opt + ((size_t)chain_opt[p] * T + 2) * q;
            const double *cc = res->opt + ((size_t)chain_opt[c] * T + 2) * q;
            double *x = x0 + (size_t)c * n;
            for (int i = 0; i < n; i++) x[i] = cc[i] + (draw[i] - cp[i]);
        }
    }
    free(xf);
    free(Ef);
    gpdm_sample_result_free(&pr);
    return rc;
}

/* Stage 4, HMC warm-up and sampling from x0 on the settings' backend; with settings.pool
 * the pilot's warm-up (stage_pool) and then every chain's sampling at its step size and
 * mass, no warm-up of their own. Fills res->hmc, res->backend_desc, the chains' acceptance
 * figures, and the final states xfinal (C x n) and energies Efinal (C). */
static int stage_hmc_run(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                         const int *chain_opt, double *x0, int nth, sample_device *dev,
                         const sample_precond *pc, gpdm_sample_result *res, double *xfinal,
                         double *Efinal, gpdm_err *err)
{
    const int C = res->C;
    gpdm_hmc_opts ho;
    hmc_options(s, d, &ho);
    hmc_prog hp = {s, NULL, s->warmup, 0, 0};
    if (s->progress) {
        ho.progress = hmc_progress;
        ho.progress_inst = &hp;
    }
    double *minv = NULL;
    int rc = GPDM_OK;
    if (s->pool > 0 && s->warmup > 0) {
        const double t0 = gpdm_sample_now_s();
        minv = malloc(sizeof(double) * (size_t)res->n);
        rc = minv ? stage_pool(s, d, x12, chain_opt, x0, nth, dev, pc, res, minv, err)
                  : nomem(err);
        res->t_pool = gpdm_sample_now_s() - t0;
        if (!rc) {
            ho.n_warmup = 0;
            ho.eps0 = res->pool_eps;
            ho.eps_search = 0;
            ho.adapt_eps = 0;
            ho.adapt_mass = 0;
            ho.inv_mass = minv;
            hp.nwarm = 0;
        }
    }
    if (!rc) rc = hmc_run_backend(s, d, x12, &ho, x0, nth, dev, pc, &hp, res, xfinal, Efinal, err);
    free(minv);
    if (rc) return rc;
    for (int c = 0; c < C; c++) {
        gpdm_sample_chain *ch = &res->chain[c];
        ch->accept_rate = res->hmc.accept_rate[c];
        ch->accept_stat = res->hmc.accept_stat[c];
        ch->eps = res->hmc.eps_chain[c];
        ch->divergences = res->hmc.divergences[c];
        ch->warmup_divergences = res->hmc.warmup_divergences[c];
    }
    return GPDM_OK;
}

/* Stage 4 with the LAPLACE PRECONDITIONER built first when the settings ask for it (its time
 * in res->t_precond, part of the HMC stage's). */
static int stage_hmc(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                     const int *chain_opt, double *x0, int nth, sample_device *dev,
                     gpdm_sample_result *res, double *xfinal /* OUT */, double *Efinal /* OUT */,
                     gpdm_err *err)
{
    sample_precond pc;
    memset(&pc, 0, sizeof pc);
    if (s->precond == GPDM_SAMPLE_PRECOND_LAPLACE) {
        const double t0 = gpdm_sample_now_s();
        int prc = stage_precond(s, d, chain_opt, n_threads(s), res, &pc, err);
        res->t_precond = gpdm_sample_now_s() - t0;
        if (prc) return prc;
    }
    int rc = stage_hmc_run(s, d, x12, chain_opt, x0, nth, dev, &pc, res, xfinal, Efinal, err);
    gpdm_precond_free(&pc.p);
    return rc;
}

/* TIME BUDGET's probe: evaluations of the first C chains' energy and gradient at x0 (rows of
 * n) with start frames x12, on the settings' backend as the HMC will run them: one untimed
 * (it pays for first use: workspaces, kernel builds), then timed ones until they add up to
 * GPDM_SAMPLE_PROBE_MIN_S or GPDM_SAMPLE_PROBE_MAX_EVALS of them; *cost (OUT) = their mean
 * (what the HMC's evaluations cost on average, other work on the machine included). A chain
 * whose energy fails numerically is left for the HMC (its start check names it). */
static int probe_eval(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                      const double *x0, int C, int n, int T, int nth, sample_device *dev,
                      double *cost /* OUT */, gpdm_err *err)
{
    double *E = malloc(sizeof(double) * (size_t)C), *g = malloc(sizeof(double) * (size_t)C * n);
    int rc = E && g ? GPDM_OK : nomem(err);
    if (!rc && s->backend == GPDM_SAMPLE_REF) {
        ref_energy re;
        memset(&re, 0, sizeof re);
        rc = ref_energy_init(&re, d, s->mode, C, T, x12, nth, err);
        double sum = 0;
        int k = 0;
        for (double t0 = 0; !rc && k <= GPDM_SAMPLE_PROBE_MAX_EVALS &&
                            (k < 2 || sum < GPDM_SAMPLE_PROBE_MIN_S);
             k++) {
            t0 = gpdm_sample_now_s();
            rc = ref_energy_cb(&re, C, x0, E, g);
            if (k > 0) sum += gpdm_sample_now_s() - t0;
            if (rc && err) *err = re.err;
        }
        if (!rc) *cost = sum / (k - 1);
        ref_energy_free(&re);
    } else if (!rc) {
        if (!dev->ctx.context) rc = gpdm_cl_ctx_init(&dev->ctx, s->device[0] ? s->device : NULL, err);
        gpdm_cl_energy cle;
        memset(&cle, 0, sizeof cle);
        if (!rc) rc = gpdm_gen_cl_energy_create(&dev->ctx, d, T, C, s->mode, x12, &cle, err);
        double sum = 0;
        int k = 0;
        for (double t0 = 0; !rc && k <= GPDM_SAMPLE_PROBE_MAX_EVALS &&
                            (k < 2 || sum < GPDM_SAMPLE_PROBE_MIN_S);
             k++) {
            gpdm_err lerr;
            gpdm_err_clear(&lerr);
            t0 = gpdm_sample_now_s();
            rc = gpdm_gen_cl_energy_eval(&cle, x0, E, g, &lerr);
            if (k > 0) sum += gpdm_sample_now_s() - t0;
            if (rc == GPDM_ERR_NUMERIC) rc = GPDM_OK;
            if (rc && err) *err = lerr;
        }
        if (!rc) *cost = sum / (k - 1);
        gpdm_cl_energy_free(&cle);
    }
    free(E);
    free(g);
    return rc;
}

/* TIME BUDGET (sample.h): the probe's costs of the HMC's batches (the pilot's P chains when
 * pooled, all C) at the starts x0, then the counts the budget allows into run->warmup and
 * run->iters (and run->tau by tau_of), the choice into res->budget and a "budget" progress
 * report. t_start: when gpdm_sample_run began. */
static int stage_budget(const gpdm_sample_settings *s, const gpdm_dyn *d, const double *x12,
                        const double *x0, int nth, sample_device *dev, double t_start,
                        gpdm_sample_result *res, gpdm_sample_settings *run /* IN/OUT */,
                        gpdm_err *err)
{
    const int C = res->C, pooled = s->pool > 0 && s->warmup > 0;
    const int P = pooled && s->pool < C ? s->pool : C;
    double c_all = 0, c_warm = 0;
    int rc = probe_eval(s, d, x12, x0, C, res->n, res->T, nth, dev, &c_all, err);
    c_warm = c_all;
    if (!rc && P < C) rc = probe_eval(s, d, x12, x0, P, res->n, res->T, nth, dev, &c_warm, err);
    if (rc) return rc;
    gpdm_hmc_opts ho;
    hmc_options(s, d, &ho);
    const int Lmin = (int)fmax(1, lround(ho.L * (1 - ho.L_jitter)));
    const int Lmax = (int)fmax(Lmin, lround(ho.L * (1 + ho.L_jitter)));
    gpdm_sample_budget_job j;
    memset(&j, 0, sizeof j);
    j.budget_s = s->time_budget;
    j.eval_warm_s = c_warm;
    j.eval_all_s = c_all;
    j.evals_per_iter = Lmax;
    j.pooled = pooled;
    j.pilot_iters = pooled ? GPDM_SAMPLE_POOL_THIN * ((C + P - 1) / P) : 0;
    j.adapt_mass = s->adapt_mass;
    j.warmup = s->warmup;
    j.iters = s->iters;
    j.min_warmup = s->warmup < GPDM_SAMPLE_BUDGET_MIN_WARMUP ? s->warmup
                                                             : GPDM_SAMPLE_BUDGET_MIN_WARMUP;
    j.min_iters = s->draws_out > GPDM_SAMPLE_BUDGET_MIN_ITERS ? s->draws_out
                                                              : GPDM_SAMPLE_BUDGET_MIN_ITERS;
    if (j.min_iters > s->iters) j.min_iters = s->iters;
    j.spent_s = gpdm_sample_now_s() - t_start;
    rc = gpdm_sample_budget_pick(&j, &res->budget, err);
    if (rc) return rc;
    run->warmup = res->budget.warmup;
    run->iters = res->budget.iters;
    if (s->tau_of) {
        const double t = s->tau_of(s->tau_inst, run->warmup, run->iters);
        if (!isfinite(t) || !(t > 0))
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "sample: the temperature for warm-up %d, %d iterations is not "
                                "finite and > 0",
                                run->warmup, run->iters);
        run->tau = t;
    }
    if (s->progress) {
        gpdm_sample_report r;
        memset(&r, 0, sizeof r);
        r.stage = "budget";
        r.iteration = r.total = 1;
        r.budget = &res->budget;
        if (s->progress(s->progress_inst, &r))
            return gpdm_err_set(err, GPDM_ERR_CANCELLED, "sample: cancelled");
    }
    return GPDM_OK;
}

/* Stage 5, diagnostics: split R-hat and ESS of the log density over the chains' kept draws,
 * and the worst latent coordinate's (NaN where there are too few chains or draws). */
static int stage_diagnostics(const gpdm_sample_settings *s, int nth, gpdm_sample_result *res,
                             gpdm_err *err)
{
    const int C = res->C, n = res->n, q = res->q;
    res->rhat_logp = res->rhat_basic_logp = res->ess_bulk_logp = res->ess_tail_logp = NAN;
    res->rhat_worst = res->ess_bulk_min = NAN;
    res->rhat_worst_frame = res->rhat_worst_dim = res->ess_min_frame = res->ess_min_dim = 0;
    if (!res->hmc.draws || C < 2 || res->K < 2) return GPDM_OK;
    const size_t CK = (size_t)C * res->K;
    double *lp = malloc(CK * sizeof *lp);
    diag_job dj = {res->hmc.draws, C, res->K, n, NULL, NULL, NULL};
    dj.rhat = malloc((size_t)n * sizeof *dj.rhat);
    dj.ess = malloc((size_t)n * sizeof *dj.ess);
    dj.buf = malloc((size_t)nth * CK * sizeof *dj.buf);
    int rc = GPDM_OK;
    if (!lp || !dj.rhat || !dj.ess || !dj.buf) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory for diagnostics");
        goto out;
    }
    for (size_t i = 0; i < CK; i++)
        lp[i] = -res->hmc.energies[i] / s->tau;
    gpdm_mcmc_diag dg;
    if (gpdm_mcmc_diag_compute(lp, C, res->K, &dg, NULL) == GPDM_OK) {
        res->rhat_logp = dg.rhat;
        res->rhat_basic_logp = dg.rhat_basic;
        res->ess_bulk_logp = dg.ess_bulk;
        res->ess_tail_logp = dg.ess_tail;
    }
    if (par_run(nth, n, diag_one, &dj, NULL) == GPDM_OK) {
        int iw = -1, ie = -1;
        for (int i = 0; i < n; i++) {
            if (isfinite(dj.rhat[i]) && (iw < 0 || dj.rhat[i] > dj.rhat[iw])) iw = i;
            if (isfinite(dj.ess[i]) && (ie < 0 || dj.ess[i] < dj.ess[ie])) ie = i;
        }
        if (iw >= 0) {
            res->rhat_worst = dj.rhat[iw];
            res->rhat_worst_frame = iw / q + 3;
            res->rhat_worst_dim = iw % q + 1;
        }
        if (ie >= 0) {
            res->ess_bulk_min = dj.ess[ie];
            res->ess_min_frame = ie / q + 3;
            res->ess_min_dim = ie % q + 1;
        }
    }
out:
    free(lp);
    free(dj.rhat);
    free(dj.ess);
    free(dj.buf);
    return rc;
}

/* Stage 6, the states to write: draws_out per chain, spread evenly over the kept draws and
 * ending with the last (draw K-1 - (draws_out-1-j) floor(K / draws_out), ascending in j), or
 * the final state when no draws are kept; their latent trajectories into res->latent. */
static void stage_select_states(const gpdm_sample_settings *s, const double *x12,
                                const double *xfinal, const double *Efinal, const int *chain_opt,
                                gpdm_sample_result *res)
{
    const int T = res->T, q = res->q;
    for (int c = 0; c < res->C; c++)
        for (int j = 0; j < s->draws_out; j++) {
            const int o = c * s->draws_out + j;
            gpdm_sample_motion *mo = &res->motion[o];
            mo->chain = c;
            const int step = s->iters / s->draws_out;
            mo->draw = s->iters - 1 - (s->draws_out - 1 - j) * step;
            mo->E =
                res->hmc.energies ? res->hmc.energies[(size_t)c * res->K + mo->draw] : Efinal[c];
            state_latent(res, x12, xfinal, res->opt + (size_t)chain_opt[c] * T * q, c, mo->draw,
                         res->latent + (size_t)o * T * q);
        }
}

int gpdm_sample_smooth_deviation(double *X, const double *Xs, int T, int q, double sd,
                                 gpdm_err *err)
{
    if (!X || !Xs || T < 1 || q < 1 || q > 64 || !(sd >= 0) || sd > 1000)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: bad smoothing arguments");
    if (!(sd > 0)) return GPDM_OK;
    const int R = (int)ceil(3 * sd);
    double *w = malloc((size_t)(2 * R + 1) * sizeof *w), *dev = malloc((size_t)T * q * sizeof *dev);
    if (!w || !dev) {
        free(w);
        free(dev);
        return nomem(err);
    }
    for (int d = -R; d <= R; d++) w[d + R] = exp(-(double)d * d / (2 * sd * sd));
    for (size_t i = 0; i < (size_t)T * q; i++) dev[i] = X[i] - Xs[i];
    for (int t = 0; t < T; t++) {
        const int lo = t - R < 0 ? 0 : t - R, hi = t + R >= T ? T - 1 : t + R;
        double ws = 0, acc[64] = {0};
        for (int u = lo; u <= hi; u++) {
            const double wu = w[u - t + R];
            ws += wu;
            for (int k = 0; k < q; k++) acc[k] += wu * dev[(size_t)u * q + k];
        }
        for (int k = 0; k < q; k++) X[(size_t)t * q + k] = Xs[(size_t)t * q + k] + acc[k] / ws;
    }
    free(w);
    free(dev);
    return GPDM_OK;
}

/* Stage 6b (settings.smooth > 0): each selected latent trajectory's deviation from its
 * chain's optimised trajectory low-passed over time (PIPELINE 6 in sample.h). */
static int stage_smooth_states(double smooth, const int *chain_opt, gpdm_sample_result *res,
                               gpdm_err *err)
{
    const size_t Tq = (size_t)res->T * res->q;
    int rc = GPDM_OK;
    for (int o = 0; o < res->M && !rc && smooth > 0; o++)
        rc = gpdm_sample_smooth_deviation(res->latent + o * Tq,
                                          res->opt + (size_t)chain_opt[res->motion[o].chain] * Tq,
                                          res->T, res->q, smooth, err);
    return rc;
}

/* Poses and sigma^2 of every selected state (res->latent -> res->poses, res->sigma2): on the
 * device for a cl run (rcl created here on dev's context), else one state at a time - a
 * state's poses must not depend on how many states are reconstructed with it: OpenBLAS
 * blocks the edges of a large product differently, which changed the last chain's last
 * frames by an ulp between -n 3 and -n 7 (tests/cli_determinism.sh). Numeric failures of
 * single states are left for reconstruct_fallbacks. */
static int reconstruct_states(const gpdm_sample_settings *s, const gpdm_recon *rec,
                              sample_device *dev, gpdm_recon_cl **rcl, gpdm_sample_result *res,
                              gpdm_err *err)
{
    const int T = res->T, q = res->q, M = res->M, P = M * T;
    int rrc;
    gpdm_err lerr;
    gpdm_err_clear(&lerr);
    if (s->backend == GPDM_SAMPLE_CL) {
        int rc = gpdm_recon_cl_create(&dev->ctx, rec, P, rcl, err);
        if (rc) return rc;
        rrc = gpdm_recon_cl_eval(*rcl, res->latent, P, res->poses, P, res->sigma2, &lerr);
        if (rrc && rrc != GPDM_ERR_NUMERIC) {
            if (err) *err = lerr;
            return rrc;
        }
    } else {
        rrc = GPDM_OK;
        for (size_t o = 0; o < (size_t)M; o++) {
            int r1 =
                gpdm_recon_eval(rec, res->latent + o * (size_t)T * q, T, res->poses + o * (size_t)T,
                                P, res->sigma2 + o * (size_t)T, &lerr);
            if (r1 && (rrc == GPDM_OK || r1 != GPDM_ERR_NUMERIC)) rrc = r1;
            if (r1 == GPDM_ERR_NOMEM || r1 == GPDM_ERR_INVALID) break;
        }
    }
    if (rrc == GPDM_ERR_NOMEM || rrc == GPDM_ERR_INVALID) {
        if (err) *err = lerr;
        return rrc;
    }
    return GPDM_OK;
}

/* Per state: a non-finite pose or sigma^2 -> the newest earlier kept draw that reconstructs,
 * else the optimised start (motion.fallback 1 or 2, res->fallbacks counted); an error when no
 * state of the chain reconstructs. */
static int reconstruct_fallbacks(const gpdm_recon *rec, const double *x12, const double *xfinal,
                                 const int *chain_opt, gpdm_sample_result *res, gpdm_err *err)
{
    const int T = res->T, q = res->q, D = res->D, M = res->M;
    const size_t MT = (size_t)M * T;
    double *Yt = malloc((size_t)T * D * sizeof *Yt), *st = malloc((size_t)T * sizeof *st);
    double *lt = malloc((size_t)T * q * sizeof *lt);
    int rc = GPDM_OK;
    if (!Yt || !st || !lt) {
        rc = nomem(err);
        goto out;
    }
    for (int o = 0; o < M; o++) {
        gpdm_sample_motion *mo = &res->motion[o];
        double *Yo = res->poses + (size_t)o * T;
        if (gpdm_sample_all_finite(Yo, (size_t)D, MT, (size_t)T) &&
            gpdm_sample_all_finite(res->sigma2 + (size_t)o * T, 1, (size_t)T, (size_t)T))
            continue;
        /* candidates: earlier kept draws, newest first, then the optimised start (-1) */
        int k, ok = 0;
        for (k = res->hmc.draws ? mo->draw - 1 : -1; k >= -1; k--) {
            state_latent(res, x12, xfinal, res->opt + (size_t)chain_opt[mo->chain] * T * q,
                         mo->chain, k, lt);
            if (gpdm_recon_eval(rec, lt, T, Yt, T, st, NULL) == GPDM_OK) {
                ok = 1;
                break;
            }
        }
        if (!ok) {
            rc = gpdm_err_set(err, GPDM_ERR_NUMERIC,
                              "sample: chain %d: no state reconstructs to finite poses", mo->chain);
            goto out;
        }
        mo->fallback = k < 0 ? 2 : 1;
        mo->draw = k;
        if (k >= 0 && res->hmc.energies)
            mo->E = res->hmc.energies[(size_t)mo->chain * res->K + k];
        else
            mo->E = res->opt_E[chain_opt[mo->chain]];
        memcpy(res->latent + (size_t)o * T * q, lt, (size_t)T * q * sizeof *lt);
        for (int j = 0; j < D; j++)
            memcpy(Yo + (size_t)j * MT, Yt + (size_t)j * T, (size_t)T * sizeof *Yt);
        memcpy(res->sigma2 + (size_t)o * T, st, (size_t)T * sizeof *st);
        res->fallbacks++;
    }
out:
    free(Yt);
    free(st);
    free(lt);
    return rc;
}

/* The nearest training pose of every output frame and the per-motion and run statistics of
 * it and of sigma^2. */
static int pose_summaries(const gpdm_model *m, gpdm_sample_result *res, gpdm_err *err)
{
    const int T = res->T, M = res->M;
    const size_t MT = (size_t)M * T;
    nearest_pose(m, res->poses, (int)MT, (int)MT, res->nearest);
    double *cm = malloc((size_t)M * sizeof *cm), *cn = malloc((size_t)M * sizeof *cn);
    if (!cm || !cn) {
        free(cm);
        free(cn);
        return nomem(err);
    }
    for (int o = 0; o < M; o++) {
        gpdm_sample_stat a = stat_of(res->sigma2 + (size_t)o * T, (size_t)T);
        gpdm_sample_stat b = stat_of(res->nearest + (size_t)o * T, (size_t)T);
        res->motion[o].sigma2_mean = cm[o] = a.mean;
        res->motion[o].sigma2_max = a.max;
        res->motion[o].nearest_mean = cn[o] = b.mean;
        res->motion[o].nearest_max = b.max;
    }
    res->sigma2_stat = stat_of(res->sigma2, MT);
    res->nearest_stat = stat_of(res->nearest, MT);
    res->chain_sigma2_stat = stat_of(cm, (size_t)M);
    res->chain_nearest_stat = stat_of(cn, (size_t)M);
    free(cm);
    free(cn);
    return GPDM_OK;
}

/* Stage 7, reconstruction: poses and sigma^2 of the selected states, fallbacks for states
 * that do not reconstruct, nearest training poses and statistics. */
static int stage_reconstruct(const gpdm_model *m, const gpdm_sample_settings *s, const double *x12,
                             const double *xfinal, const int *chain_opt, sample_device *dev,
                             gpdm_sample_result *res, gpdm_err *err)
{
    gpdm_recon rec;
    memset(&rec, 0, sizeof rec);
    gpdm_recon_cl *rcl = NULL;
    int rc = gpdm_gen_pred_build(m, &res->predictor, NULL, &rec, err);
    if (!rc) rc = reconstruct_states(s, &rec, dev, &rcl, res, err);
    if (!rc) rc = reconstruct_fallbacks(&rec, x12, xfinal, chain_opt, res, err);
    if (!rc) rc = pose_summaries(m, res, err);
    gpdm_recon_cl_free(&rcl);
    gpdm_recon_free(&rec);
    return rc;
}

/* ---- the run ------------------------------------------------------------------------------ */

/* The pipeline: each stage's inputs and outputs are in its signature; this function owns the
 * buffers passed between stages and the timings. */
int gpdm_sample_run(const gpdm_model *m, const gpdm_sample_settings *s, gpdm_sample_result *res,
                    gpdm_err *err)
{
    if (!res) return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: no result");
    gpdm_sample_result_free(res);
    gpdm_gen_pred_choice pc;
    int rc = run_check(m, s, &pc, err);
    if (rc) return rc;
    const double t_start = gpdm_sample_now_s();
    const int C = s->chains, n = (s->frames - 2) * m->q, nth = n_threads(s);

    gpdm_dyn d, dcopy[MAX_THREADS];
    memset(&d, 0, sizeof d);
    memset(dcopy, 0, sizeof dcopy);
    sample_device dev;
    memset(&dev, 0, sizeof dev);
    double *sd = NULL, *x12 = malloc((size_t)C * 2 * m->q * sizeof *x12);
    double *x0 = malloc((size_t)C * n * sizeof *x0),
           *xfinal = malloc((size_t)C * n * sizeof *xfinal);
    double *Efinal = malloc((size_t)C * sizeof *Efinal);
    int *chain_opt = malloc((size_t)C * sizeof *chain_opt);
    rc = result_alloc(m, s, res, err);
    if (!rc && (!x12 || !x0 || !xfinal || !Efinal || !chain_opt)) rc = nomem(err);
    if (rc) goto done;
    res->predictor = pc;

    double t0 = gpdm_sample_now_s();
    rc = gpdm_gen_pred_build(m, &pc, &d, NULL, err);
    if (rc) goto done;
    res->t_dyn = gpdm_sample_now_s() - t0;

    rc = stage_start_states(m, s, res, x12, chain_opt, &sd, err);
    if (rc) goto done;
    t0 = gpdm_sample_now_s();
    rc = stage_optimise(m, s, &d, dcopy, nth, res, sd, err);
    if (rc) goto done;
    res->t_opt = gpdm_sample_now_s() - t0;
    rc = stage_hmc_starts(s, res, chain_opt, sd, x0, err);
    if (rc) goto done;

    /* from here on the run's own counts and temperature: the settings', or the TIME
     * BUDGET's (its probe is part of the HMC stage's time) */
    gpdm_sample_settings run = *s;
    t0 = gpdm_sample_now_s();
    if (s->time_budget > 0)
        rc = stage_budget(s, &d, x12, x0, nth, &dev, t_start, res, &run, err);
    if (rc) goto done;
    res->warmup = run.warmup;
    res->iters = run.iters;
    res->tau = run.tau;
    res->K = run.keep_draws ? run.iters : 0;
    rc = stage_hmc(&run, &d, x12, chain_opt, x0, nth, &dev, res, xfinal, Efinal, err);
    if (rc) goto done;
    res->t_hmc = gpdm_sample_now_s() - t0;
    if (s->time_budget > 0) res->budget.actual_s = gpdm_sample_now_s() - t_start;

    t0 = gpdm_sample_now_s();
    rc = stage_diagnostics(&run, nth, res, err);
    if (rc) goto done;
    res->t_diag = gpdm_sample_now_s() - t0;

    stage_select_states(&run, x12, xfinal, Efinal, chain_opt, res);
    rc = stage_smooth_states(run.smooth, chain_opt, res, err);
    if (rc) goto done;
    t0 = gpdm_sample_now_s();
    rc = stage_reconstruct(m, &run, x12, xfinal, chain_opt, &dev, res, err);
    if (rc) goto done;
    res->t_recon = gpdm_sample_now_s() - t0;
    res->t_total = gpdm_sample_now_s() - t_start;
done:
    if (rc) gpdm_sample_result_free(res);
    sample_device_free(&dev);
    gpdm_dyn_free(&d);
    for (int t = 0; t < MAX_THREADS; t++)
        gpdm_dyn_free(&dcopy[t]);
    free(x12);
    free(x0);
    free(sd);
    free(xfinal);
    free(Efinal);
    free(chain_opt);
    return rc;
}
