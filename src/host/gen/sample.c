/* sample: the sampling driver (sample.h): start frames, trajectory optimisation, HMC over
 * the GPDM trajectory energy, reconstruction, decoding and the output folder. */
#include "gen/sample.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "core/gpdm_io.h"
#include "core/gpdm_json.h"
#include "core/gpdm_rng.h"
#include "gen/hmc_adapt.h"
#include "gen/mcmc_diag.h"
#include "mocap/mocap.h"
#include "mocap/mocap_amc.h"
#include "mocap/mocap_asf.h"
#include "mocap/mocap_bvh.h"
#include "mocap/mocap_convert.h"
#include "model/opt.h"
#include "mocap/pose.h"
#include "gen/recon.h"

#if defined(__has_include)
#if __has_include("cl/gen_cl.h")
#define SAMPLE_HAVE_GEN_CL 1
#endif
#endif
#ifdef SAMPLE_HAVE_GEN_CL
#include "cl/cl_util.h"
#include "cl/gen_cl.h"
#if __has_include("cl/hmc_cl.h")
#define SAMPLE_HAVE_HMC_CL 1
#include "cl/hmc_cl.h"
#endif
#endif

#define MAX_THREADS 16

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec;
}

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
    if (s->start_frame < GPDM_SAMPLE_START_RANDOM)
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
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: draws per chain must be 1 .. iters (%d)",
                            s->iters);
    if (s->draws_out > 1 && !s->keep_draws)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: more than one draw per chain needs "
                                                   "kept draws");
    if (s->threads < 0 || s->threads > MAX_THREADS)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: threads must be 0 .. %d", MAX_THREADS);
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

/* ---- result ---------------------------------------------------------------------------- */

void gpdm_sample_result_init(gpdm_sample_result *r) { memset(r, 0, sizeof *r); }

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
    for (int t = 1; t <= started; t++) pthread_join(th[t], NULL);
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
    double *sd;        /* nopt x n: one-step predictive sd at the optimised trajectory */
    int done;
    pthread_mutex_t mu;
    int cancelled;
} opt_job;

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
    int rc;
    if (o->s->opt_iters > 0) {
        rc = gpdm_dyn_optimise(dyn, o->s->mode, x1, x2, T, &par, Xh, &info, err);
    } else {
        rc = gpdm_dyn_mean(dyn, x1, x2, T, Xh, NULL, NULL, err);
        if (!rc) {
            gpdm_dyn_work w;
            memset(&w, 0, sizeof w);
            rc = gpdm_dyn_work_init(&w, dyn, T, 1, err);
            if (!rc) rc = gpdm_dyn_energy(dyn, o->s->mode, Xh, T, &info.E_start, NULL, &w, err);
            info.E_end = info.E_start;
            gpdm_dyn_work_free(&w);
        }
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
        for (int k = 0; k < q; k++) o->sd[(size_t)j * n + (size_t)(t - 2) * q + k] = sqrt(s2);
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
        memcpy(re->grad + (size_t)c * n, th->g + ((size_t)j * T + 2) * q, (size_t)n * sizeof(double));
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

#ifdef SAMPLE_HAVE_GEN_CL
typedef struct cl_energy_cb {
    gpdm_cl_energy *e;
    gpdm_err err;
} cl_energy_cb;

static int cl_energy_fn(void *inst, int C, const double *x, double *E, double *grad)
{
    cl_energy_cb *ce = inst;
    if (C != ce->e->C) return GPDM_ERR_INVALID;
    gpdm_err_clear(&ce->err);
    int rc = gpdm_gen_cl_energy_eval(ce->e, x, E, grad, &ce->err);
    return rc == GPDM_ERR_NUMERIC ? GPDM_OK : rc;
}
#endif

/* ---- HMC progress ---------------------------------------------------------------------- */

typedef struct hmc_prog {
    const gpdm_sample_settings *s;
    const gpdm_hmc *h; /* the driver's adaptation state (ref: the driver, cl: its host copy) */
} hmc_prog;

static int hmc_progress(void *inst, const gpdm_hmc_report *r)
{
    hmc_prog *hp = inst;
    gpdm_sample_report o;
    memset(&o, 0, sizeof o);
    o.stage = r->warmup ? "warmup" : "sample";
    o.iteration = r->warmup ? r->iteration + 1 : r->iteration - hp->s->warmup + 1;
    o.total = r->warmup ? hp->s->warmup : hp->s->iters;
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
    for (size_t ck = 0; ck < CK; ck++) x[ck] = dj->draws[ck * dj->n + i];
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
    for (size_t i = 0; i < n; i++) ss += (v[i] - mean) * (v[i] - mean);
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
        for (int p = 0; p < P; p++) out[p] = NAN;
        return;
    }
    for (int j = 0; j < D; j++)
        if (m->codec.col_role[j] == GPDM_POSE_ROOT_ROT || m->codec.col_role[j] == GPDM_POSE_ANGLE)
            cols[na++] = j;
    if (na == 0)
        for (int j = 0; j < D; j++) cols[na++] = j;
    for (int p = 0; p < P; p++) {
        double best = INFINITY;
        for (int i = 0; i < N; i++) {
            double d2 = 0;
            for (int a = 0; a < na && d2 < best; a++) {
                const int j = cols[a];
                const double t = poses[p + (size_t)j * ldp] - m->codec.col_mean[j] - m->Y[i + (size_t)j * N];
                d2 += t * t;
            }
            if (d2 < best) best = d2;
        }
        out[p] = sqrt(best / na);
    }
    free(cols);
}

/* ---- the run ------------------------------------------------------------------------------ */

/* Latent trajectory (T x q frame-major) of chain c at kept draw k (-1: optimised start,
 * k == K or no draws: the final state xf). */
static void state_latent(const gpdm_sample_result *res, const double *x12, const double *xfinal,
                         const double *opt_c, int c, int k, double *out)
{
    const int T = res->T, q = res->q, n = res->n;
    memcpy(out, x12 + (size_t)c * 2 * q, (size_t)2 * q * sizeof *out);
    const double *src;
    if (k < 0)
        src = opt_c + (size_t)2 * q;
    else if (res->hmc.draws && k < res->K)
        src = res->hmc.draws + ((size_t)c * res->K + (size_t)k) * n;
    else
        src = xfinal + (size_t)c * n;
    memcpy(out + (size_t)2 * q, src, (size_t)n * sizeof *out);
    (void)T;
}

static int all_finite(const double *v, size_t n, size_t stride, size_t rows)
{
    for (size_t i = 0; i < n; i++)
        for (size_t r = 0; r < rows; r++)
            if (!isfinite(v[r + i * stride])) return 0;
    return 1;
}

int gpdm_sample_run(const gpdm_model *m, const gpdm_sample_settings *s, gpdm_sample_result *res,
                    gpdm_err *err)
{
    if (!res) return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: no result");
    gpdm_sample_result_free(res);
    int rc = gpdm_sample_settings_check(s, err);
    if (rc) return rc;
    rc = gpdm_model_check(m, err);
    if (rc) return rc;
    if (m->q > 64)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: latent dimension %d > 64", m->q);
    if (m->N - 2 * m->S < 1)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: the model has no dynamics pairs");
    if (s->start_frame >= 0 && !frame_ok(m, s->start_frame))
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: start frame %d: frames %d and %d are not in one training "
                            "sequence (N = %d)",
                            s->start_frame, s->start_frame, s->start_frame + 1, m->N);
#ifndef SAMPLE_HAVE_GEN_CL
    if (s->backend == GPDM_SAMPLE_CL)
        return gpdm_err_set(err, GPDM_ERR_UNSUPPORTED, "sample: backend cl is not built in");
#endif
    {
        /* refuse runs that cannot fit rather than let the allocator overcommit */
        const double Cd = s->chains, Td = s->frames, nd = (Td - 2) * m->q;
        const double MTd = Cd * s->draws_out * Td, Nd = m->N - 2 * m->S;
        double bytes = 8.0 * (MTd * (m->q + m->D + 2) + 12.0 * Cd * nd +
                              (s->keep_draws ? Cd * s->iters * (nd + 1) : 0) +
                              (double)GPDM_SAMPLE_BLOCK * Td * (2.0 * Nd + Td) * n_threads(s) +
                              (double)GPDM_RECON_CHUNK * m->N);
        if (s->backend == GPDM_SAMPLE_CL) bytes += 8.0 * Cd * Td * (3.0 * Nd + 2.0 * Td);
        if (bytes > GPDM_SAMPLE_MAX_BYTES)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "sample: %d chains x %d frames need about %.3g GiB, more than the "
                                "%.0f GiB limit",
                                s->chains, s->frames, bytes / 1073741824.0,
                                GPDM_SAMPLE_MAX_BYTES / 1073741824.0);
    }
    const double t_start = now_s();
    const int C = s->chains, T = s->frames, q = m->q, n = (T - 2) * q;
    const int nth = n_threads(s);
    res->C = C;
    res->T = T;
    res->q = q;
    res->D = m->D;
    res->n = n;
    res->K = s->keep_draws ? s->iters : 0;
    res->M = C * s->draws_out;
    const int M = res->M;
    const size_t MT = (size_t)M * T;

    gpdm_dyn d, dcopy[MAX_THREADS];
    memset(&d, 0, sizeof d);
    memset(dcopy, 0, sizeof dcopy);
    ref_energy re;
    memset(&re, 0, sizeof re);
    gpdm_hmc h;
    memset(&h, 0, sizeof h);
    double *x12 = NULL, *x0 = NULL, *sd = NULL, *xfinal = NULL, *Efinal = NULL, *zero = NULL;
    int *chain_opt = NULL;
    gpdm_recon rec;
    memset(&rec, 0, sizeof rec);
    opt_job oj;
    memset(&oj, 0, sizeof oj);
    pthread_mutex_init(&oj.mu, NULL);
#ifdef SAMPLE_HAVE_GEN_CL
    gpdm_cl_ctx ctx;
    memset(&ctx, 0, sizeof ctx);
    gpdm_cl_energy cle;
    memset(&cle, 0, sizeof cle);
    cl_energy_cb ccb;
    memset(&ccb, 0, sizeof ccb);
    gpdm_recon_cl *rcl = NULL;
#endif
#ifdef SAMPLE_HAVE_HMC_CL
    gpdm_hmc_cl hcl;
    memset(&hcl, 0, sizeof hcl);
#endif

    res->chain = calloc((size_t)C, sizeof *res->chain);
    res->motion = calloc((size_t)M, sizeof *res->motion);
    res->latent = malloc(MT * q * sizeof *res->latent);
    res->poses = malloc(MT * m->D * sizeof *res->poses);
    res->sigma2 = malloc(MT * sizeof *res->sigma2);
    res->nearest = malloc(MT * sizeof *res->nearest);
    x12 = malloc((size_t)C * 2 * q * sizeof *x12);
    chain_opt = malloc((size_t)C * sizeof *chain_opt);
    if (!res->chain || !res->motion || !res->latent || !res->poses || !res->sigma2 ||
        !res->nearest || !x12 || !chain_opt) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
        goto fail;
    }

    /* 1. dynamics */
    double t0 = now_s();
    rc = gpdm_dyn_init(&d, m->X, m->N, q, m->N, m->starts, m->S, m->a, err);
    if (rc) goto fail;
    res->t_dyn = now_s() - t0;

    /* 2. start frames, and the distinct ones (in frame order) */
    {
        const int nvalid = m->N - m->S;
        unsigned char *used = calloc((size_t)m->N, 1);
        if (!used) {
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
            goto fail;
        }
        for (int c = 0; c < C; c++) {
            int K = s->start_frame;
            if (K == GPDM_SAMPLE_START_RANDOM) {
                uint32_t u = gpdm_rng_u32(gpdm_rng_make(s->seed, (uint32_t)c), 0,
                                          GPDM_RNG_INIT_FRAME, 0);
                K = valid_frame(m, (int)(((uint64_t)u * (uint64_t)nvalid) >> 32));
            }
            res->chain[c].start_frame = K;
            used[K] = 1;
            for (int k = 0; k < q; k++) {
                x12[(size_t)c * 2 * q + k] = m->X[K + (size_t)k * m->N];
                x12[(size_t)c * 2 * q + q + k] = m->X[K + 1 + (size_t)k * m->N];
            }
        }
        int nopt = 0;
        for (int i = 0; i < m->N; i++) nopt += used[i];
        res->nopt = nopt;
        res->opt_frame = malloc((size_t)nopt * sizeof *res->opt_frame);
        res->opt_iters = calloc((size_t)nopt, sizeof *res->opt_iters);
        res->opt_E0 = malloc((size_t)nopt * sizeof *res->opt_E0);
        res->opt_E = malloc((size_t)nopt * sizeof *res->opt_E);
        res->opt = malloc((size_t)nopt * T * q * sizeof *res->opt);
        sd = malloc((size_t)nopt * n * sizeof *sd);
        if (!res->opt_frame || !res->opt_iters || !res->opt_E0 || !res->opt_E || !res->opt || !sd) {
            free(used);
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
            goto fail;
        }
        int j = 0;
        for (int i = 0; i < m->N; i++)
            if (used[i]) res->opt_frame[j++] = i;
        for (int c = 0; c < C; c++)
            for (int k = 0; k < nopt; k++)
                if (res->opt_frame[k] == res->chain[c].start_frame) chain_opt[c] = k;
        free(used);
    }

    /* 3. trajectory optimisation per distinct start */
    t0 = now_s();
    {
        const int nd = nth < res->nopt ? nth : res->nopt;
        oj.d[0] = &d;
        for (int t = 1; t < nd && !rc; t++) {
            rc = gpdm_dyn_init(&dcopy[t], m->X, m->N, q, m->N, m->starts, m->S, m->a, err);
            oj.d[t] = &dcopy[t];
        }
        if (rc) goto fail;
    }
    oj.m = m;
    oj.s = s;
    oj.res = res;
    oj.sd = sd;
    rc = par_run(nth, res->nopt, opt_one, &oj, err);
    if (!rc && oj.cancelled) rc = gpdm_err_set(err, GPDM_ERR_CANCELLED, "sample: cancelled");
    if (rc) goto fail;
    res->t_opt = now_s() - t0;

    /* 4. HMC starts */
    x0 = malloc((size_t)C * n * sizeof *x0);
    zero = calloc((size_t)n, sizeof *zero);
    if (!x0 || !zero) {
        rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
        goto fail;
    }
    gpdm_hmc_perturb(s->seed, C, n, zero, 1.0, NULL, x0);
    for (int c = 0; c < C; c++) {
        const int j = chain_opt[c];
        const double *centre = res->opt + ((size_t)j * T + 2) * q, *sdj = sd + (size_t)j * n;
        double *x = x0 + (size_t)c * n;
        for (int i = 0; i < n; i++) x[i] = centre[i] + (s->perturb * sdj[i]) * x[i];
    }

    /* 5. HMC */
    t0 = now_s();
    {
        gpdm_hmc_opts ho;
        gpdm_hmc_opts_init(&ho);
        ho.seed = s->seed;
        ho.n_warmup = s->warmup;
        ho.n_iter = s->iters;
        ho.L = s->leapfrog;
        ho.tau = s->tau;
        ho.eps0 = sqrt(1.0 / d.a[3]); /* the dynamics noise sd: a model constant */
        ho.eps_search = 1;
        ho.adapt_eps = s->warmup > 0;
        ho.adapt_mass = s->adapt_mass && s->warmup >= 20;
        ho.per_chain = s->per_chain;
        ho.keep_draws = s->keep_draws;
        hmc_prog hp = {s, NULL};
        if (s->progress) {
            ho.progress = hmc_progress;
            ho.progress_inst = &hp;
        }
        gpdm_hmc_energy efn = ref_energy_cb;
        void *einst = &re;
        if (s->backend == GPDM_SAMPLE_REF) {
            rc = ref_energy_init(&re, &d, s->mode, C, T, x12, nth, err);
            if (rc) goto fail;
            snprintf(res->backend_desc, sizeof res->backend_desc, "ref (%d thread%s)", re.nthreads,
                     re.nthreads == 1 ? "" : "s");
        } else {
#ifdef SAMPLE_HAVE_GEN_CL
            rc = gpdm_cl_ctx_init(&ctx, s->device[0] ? s->device : NULL, err);
            if (rc) goto fail;
            rc = gpdm_gen_cl_energy_create(&ctx, &d, T, C, s->mode, x12, &cle, err);
            if (rc) goto fail;
            ccb.e = &cle;
            efn = cl_energy_fn;
            einst = &ccb;
            snprintf(res->backend_desc, sizeof res->backend_desc, "cl (%.180s, %.80s; %s)",
                     ctx.info.name, ctx.platform_name,
#ifdef SAMPLE_HAVE_HMC_CL
                     "energy and HMC on the device"
#else
                     "energy on the device, HMC on the host"
#endif
            );
#endif
        }
        const double *hx = NULL, *hE = NULL;
#ifdef SAMPLE_HAVE_HMC_CL
        if (s->backend == GPDM_SAMPLE_CL) {
            /* the whole trajectory on the device (hmc_cl.h) */
            rc = gpdm_hmc_cl_init(&hcl, &cle, &ho, x0, err);
            hp.h = &hcl.host;
            if (!rc) rc = gpdm_hmc_cl_run(&hcl, err);
            if (rc) goto fail;
            res->hmc = hcl.host.res;
            memset(&hcl.host.res, 0, sizeof hcl.host.res);
            hx = hcl.host.x;
            hE = hcl.host.E;
        } else
#endif
        {
            rc = gpdm_hmc_init(&h, C, n, &ho, efn, einst, x0, err);
            hp.h = &h;
            if (!rc) rc = gpdm_hmc_run(&h, err);
            if (rc && re.err.code && err && strstr(err->msg, "energy callback failed"))
                gpdm_err_reset(err, rc, "%s", re.err.msg);
#ifdef SAMPLE_HAVE_GEN_CL
            if (rc && ccb.err.code && err && strstr(err->msg, "energy callback failed"))
                gpdm_err_reset(err, rc, "%s", ccb.err.msg);
#endif
            if (rc) goto fail;
            res->hmc = h.res;
            memset(&h.res, 0, sizeof h.res);
            hx = h.x;
            hE = h.E;
        }
        xfinal = malloc((size_t)C * n * sizeof *xfinal);
        Efinal = malloc((size_t)C * sizeof *Efinal);
        if (!xfinal || !Efinal) {
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
            goto fail;
        }
        memcpy(xfinal, hx, (size_t)C * n * sizeof *xfinal);
        memcpy(Efinal, hE, (size_t)C * sizeof *Efinal);
        for (int c = 0; c < C; c++) {
            gpdm_sample_chain *ch = &res->chain[c];
            ch->accept_rate = res->hmc.accept_rate[c];
            ch->accept_stat = res->hmc.accept_stat[c];
            ch->eps = res->hmc.eps_chain[c];
            ch->divergences = res->hmc.divergences[c];
            ch->warmup_divergences = res->hmc.warmup_divergences[c];
        }
        gpdm_hmc_free(&h);
#ifdef SAMPLE_HAVE_HMC_CL
        gpdm_hmc_cl_free(&hcl);
#endif
        ref_energy_free(&re);
    }
    res->t_hmc = now_s() - t0;

    /* diagnostics */
    t0 = now_s();
    res->rhat_logp = res->rhat_basic_logp = res->ess_bulk_logp = res->ess_tail_logp = NAN;
    res->rhat_worst = res->ess_bulk_min = NAN;
    res->rhat_worst_frame = res->rhat_worst_dim = res->ess_min_frame = res->ess_min_dim = 0;
    if (res->hmc.draws && C >= 2 && res->K >= 2) {
        const size_t CK = (size_t)C * res->K;
        double *lp = malloc(CK * sizeof *lp);
        diag_job dj = {res->hmc.draws, C, res->K, n, NULL, NULL, NULL};
        dj.rhat = malloc((size_t)n * sizeof *dj.rhat);
        dj.ess = malloc((size_t)n * sizeof *dj.ess);
        dj.buf = malloc((size_t)nth * CK * sizeof *dj.buf);
        if (!lp || !dj.rhat || !dj.ess || !dj.buf) {
            free(lp);
            free(dj.rhat);
            free(dj.ess);
            free(dj.buf);
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory for diagnostics");
            goto fail;
        }
        for (size_t i = 0; i < CK; i++) lp[i] = -res->hmc.energies[i] / s->tau;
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
        free(lp);
        free(dj.rhat);
        free(dj.ess);
        free(dj.buf);
    }
    res->t_diag = now_s() - t0;

    /* 6. the states to write */
    for (int c = 0; c < C; c++)
        for (int j = 0; j < s->draws_out; j++) {
            const int o = c * s->draws_out + j;
            gpdm_sample_motion *mo = &res->motion[o];
            mo->chain = c;
            /* draws K-1 - (draws_out-1-j) * floor(K / draws_out), ascending in j */
            const int step = s->iters / s->draws_out;
            mo->draw = s->iters - 1 - (s->draws_out - 1 - j) * step;
            mo->E = res->hmc.energies ? res->hmc.energies[(size_t)c * res->K + mo->draw] : Efinal[c];
            state_latent(res, x12, xfinal, res->opt + (size_t)chain_opt[c] * T * q, c, mo->draw,
                         res->latent + (size_t)o * T * q);
        }

    /* 7. reconstruction */
    t0 = now_s();
    rc = gpdm_recon_init(&rec, m, err);
    if (rc) goto fail;
    {
        const int P = (int)MT;
        int rrc;
        gpdm_err lerr;
        gpdm_err_clear(&lerr);
#ifdef SAMPLE_HAVE_GEN_CL
        if (s->backend == GPDM_SAMPLE_CL) {
            rc = gpdm_recon_cl_create(&ctx, &rec, P, &rcl, err);
            if (rc) goto fail;
            rrc = gpdm_recon_cl_eval(rcl, res->latent, P, res->poses, P, res->sigma2, &lerr);
            if (rrc && rrc != GPDM_ERR_NUMERIC) {
                rc = rrc;
                if (err) *err = lerr;
                goto fail;
            }
        } else
#endif
        {
            /* one state (T frames) at a time: a state's poses must not depend on how many
             * states are reconstructed with it - OpenBLAS blocks the edges of a large
             * product differently, which changed the last chain's last frames by an ulp
             * between -n 3 and -n 7 (tests/cli_determinism.sh) */
            rrc = GPDM_OK;
            for (size_t o = 0; o < (size_t)M; o++) {
                int r1 = gpdm_recon_eval(&rec, res->latent + o * (size_t)T * q, T,
                                         res->poses + o * (size_t)T, P,
                                         res->sigma2 + o * (size_t)T, &lerr);
                if (r1 && (rrc == GPDM_OK || r1 != GPDM_ERR_NUMERIC)) rrc = r1;
                if (r1 == GPDM_ERR_NOMEM || r1 == GPDM_ERR_INVALID) break;
            }
        }
        if (rrc == GPDM_ERR_NOMEM || rrc == GPDM_ERR_INVALID) {
            rc = rrc;
            if (err) *err = lerr;
            goto fail;
        }
        /* per state: a non-finite pose or sigma^2 -> last good draw, else optimised start */
        double *Yt = malloc((size_t)T * m->D * sizeof *Yt), *st = malloc((size_t)T * sizeof *st);
        double *lt = malloc((size_t)T * q * sizeof *lt);
        if (!Yt || !st || !lt) {
            free(Yt);
            free(st);
            free(lt);
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
            goto fail;
        }
        for (int o = 0; o < M; o++) {
            gpdm_sample_motion *mo = &res->motion[o];
            double *Yo = res->poses + (size_t)o * T;
            if (all_finite(Yo, (size_t)m->D, MT, (size_t)T) &&
                all_finite(res->sigma2 + (size_t)o * T, 1, (size_t)T, (size_t)T))
                continue;
            /* candidates: earlier kept draws, newest first, then the optimised start (-1) */
            int k, ok = 0;
            for (k = res->hmc.draws ? mo->draw - 1 : -1; k >= -1; k--) {
                state_latent(res, x12, xfinal, res->opt + (size_t)chain_opt[mo->chain] * T * q,
                             mo->chain, k, lt);
                if (gpdm_recon_eval(&rec, lt, T, Yt, T, st, NULL) == GPDM_OK) {
                    ok = 1;
                    break;
                }
            }
            if (!ok) {
                free(Yt);
                free(st);
                free(lt);
                rc = gpdm_err_set(err, GPDM_ERR_NUMERIC,
                                  "sample: chain %d: no state reconstructs to finite poses",
                                  mo->chain);
                goto fail;
            }
            mo->fallback = k < 0 ? 2 : 1;
            mo->draw = k;
            if (k >= 0 && res->hmc.energies)
                mo->E = res->hmc.energies[(size_t)mo->chain * res->K + k];
            else
                mo->E = res->opt_E[chain_opt[mo->chain]];
            memcpy(res->latent + (size_t)o * T * q, lt, (size_t)T * q * sizeof *lt);
            for (int j = 0; j < m->D; j++)
                memcpy(Yo + (size_t)j * MT, Yt + (size_t)j * T, (size_t)T * sizeof *Yt);
            memcpy(res->sigma2 + (size_t)o * T, st, (size_t)T * sizeof *st);
            res->fallbacks++;
        }
        free(Yt);
        free(st);
        free(lt);
    }
    nearest_pose(m, res->poses, (int)MT, (int)MT, res->nearest);
    {
        double *cm = malloc((size_t)M * sizeof *cm), *cn = malloc((size_t)M * sizeof *cn);
        if (!cm || !cn) {
            free(cm);
            free(cn);
            rc = gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
            goto fail;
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
    }
    res->t_recon = now_s() - t0;
    res->t_total = now_s() - t_start;
    rc = GPDM_OK;
    goto done;
fail:
    gpdm_sample_result_free(res);
done:
#ifdef SAMPLE_HAVE_HMC_CL
    gpdm_hmc_cl_free(&hcl);
#endif
#ifdef SAMPLE_HAVE_GEN_CL
    gpdm_recon_cl_free(&rcl);
    gpdm_cl_energy_free(&cle);
    gpdm_cl_ctx_free(&ctx);
#endif
    gpdm_recon_free(&rec);
    gpdm_hmc_free(&h);
    ref_energy_free(&re);
    gpdm_dyn_free(&d);
    for (int t = 0; t < MAX_THREADS; t++) gpdm_dyn_free(&dcopy[t]);
    pthread_mutex_destroy(&oj.mu);
    free(x12);
    free(x0);
    free(sd);
    free(zero);
    free(xfinal);
    free(Efinal);
    free(chain_opt);
    return rc;
}

/* ---- placement, decoding, skeleton ------------------------------------------------------ */

void gpdm_sample_place_of(const gpdm_model *m, const gpdm_skel *skel,
                          const gpdm_sample_settings *s, int c, double *x, double *z,
                          double *heading_deg)
{
    if (s->placement) {
        *x = s->placement[3 * c];
        *z = s->placement[3 * c + 1];
        *heading_deg = s->placement[3 * c + 2];
        return;
    }
    *x = m->codec.root_start[0];
    *z = m->codec.root_start[2];
    *heading_deg = 0;
    if (s->place == GPDM_SAMPLE_PLACE_LINE) {
        double sp = s->spacing > 0 ? s->spacing : (skel ? gpdm_skel_height(skel) : 1.0);
        *x += (double)c * sp;
    }
}

int gpdm_sample_decode(const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_result *res,
                       int o, gpdm_motion *out, gpdm_err *err)
{
    if (!m || !skel || !res || !res->poses || o < 0 || o >= res->M || !out)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: bad decode arguments");
    gpdm_pose_decode_opts op;
    gpdm_pose_decode_opts_init(&m->codec, &op);
    op.start_x = res->motion[o].start_x;
    op.start_z = res->motion[o].start_z;
    op.heading_deg = res->motion[o].heading_deg;
    op.rewrap = 1;
    const int T = res->T, D = res->D;
    const size_t ld = (size_t)res->M * T;
    /* the decoder adds the pose mean itself: hand it the mean-subtracted poses */
    double *Y = malloc((size_t)T * D * sizeof *Y);
    if (!Y) return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
    for (int j = 0; j < D; j++)
        for (int t = 0; t < T; t++)
            Y[t + (size_t)j * T] = res->poses[(size_t)o * T + t + j * ld] - m->codec.col_mean[j];
    int rc = gpdm_pose_decode(&m->codec, skel, Y, T, T, &op, out, err);
    free(Y);
    if (rc) return rc;
    if (!all_finite(out->data, (size_t)out->nframes * out->nchan, 1, 1)) {
        gpdm_motion_free(out);
        return gpdm_err_set(err, GPDM_ERR_NUMERIC, "sample: motion %d decodes to non-finite values",
                            o);
    }
    return GPDM_OK;
}

static int codec_matches(const gpdm_model *m, const gpdm_skel *s, const char *path, gpdm_err *err)
{
    if (s->nchan != m->codec.nchan)
        return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                            "%s: skeleton has %d channels, the model's pose codec %d", path,
                            s->nchan, m->codec.nchan);
    for (int c = 0; c < s->nchan; c++) {
        char nm[GPDM_POSE_NAME_MAX];
        gpdm_pose_chan_name(s, c, nm, sizeof nm);
        if (strcmp(nm, m->codec.chan_name[c]))
            return gpdm_err_set(err, GPDM_ERR_MISMATCH,
                                "%s: channel %d is '%s', the model's pose codec has '%s'", path, c,
                                nm, m->codec.chan_name[c]);
    }
    return GPDM_OK;
}

static int load_skel_file(const char *path, gpdm_skel *skel, gpdm_err *err)
{
    if (gpdm_mocap_format_of(path) == GPDM_FMT_BVH) {
        gpdm_motion mm;
        memset(&mm, 0, sizeof mm);
        int rc = gpdm_bvh_read(path, skel, &mm, err);
        gpdm_motion_free(&mm);
        return rc;
    }
    return gpdm_asf_read(path, skel, err);
}

int gpdm_sample_load_skeleton(const gpdm_model *m, const char *model_path, const char *override,
                              gpdm_skel *skel, char *used, gpdm_err *err)
{
    memset(skel, 0, sizeof *skel);
    char cand[3][GPDM_MODEL_PATH_MAX + 8];
    int nc = 0;
    if (override) {
        snprintf(cand[nc++], sizeof cand[0], "%s", override);
    } else {
        if (m->skel_path[0]) snprintf(cand[nc++], sizeof cand[0], "%s", m->skel_path);
        if (m->skel_path[0] && m->skel_path[0] != '/' && model_path && strchr(model_path, '/')) {
            int dl = (int)(strrchr(model_path, '/') - model_path);
            if ((size_t)dl + 1 + strlen(m->skel_path) < sizeof cand[0])
                snprintf(cand[nc++], sizeof cand[0], "%.*s/%s", dl, model_path, m->skel_path);
        }
        if (m->skel_abspath[0]) snprintf(cand[nc++], sizeof cand[0], "%s", m->skel_abspath);
    }
    if (nc == 0)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "%s: the model names no skeleton",
                            model_path ? model_path : "model");
    int pick = -1;
    for (int i = 0; i < nc && pick < 0; i++)
        if (access(cand[i], R_OK) == 0) pick = i;
    if (pick < 0)
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot read the skeleton (%s%s%s)",
                            model_path ? model_path : "model", cand[0], nc > 1 ? ", tried also " : "",
                            nc > 1 ? cand[nc - 1] : "");
    int rc = load_skel_file(cand[pick], skel, err);
    if (rc) return rc;
    rc = codec_matches(m, skel, cand[pick], err);
    if (rc) {
        gpdm_skel_free(skel);
        return rc;
    }
    if (used) {
        size_t len = strnlen(cand[pick], GPDM_MODEL_PATH_MAX - 1);
        memcpy(used, cand[pick], len);
        used[len] = '\0';
    }
    return GPDM_OK;
}

/* ---- output ------------------------------------------------------------------------------ */

void gpdm_sample_file_name(const gpdm_sample_result *res, int o, const char *ext, char *buf,
                           size_t n)
{
    const int per = res->M / (res->C > 0 ? res->C : 1);
    if (per <= 1)
        snprintf(buf, n, "chain_%03d.%s", res->motion[o].chain, ext);
    else
        snprintf(buf, n, "chain_%03d_d%02d.%s", res->motion[o].chain, o % per, ext);
}

static int mkdir_p(const char *dir, gpdm_err *err)
{
    char buf[GPDM_MODEL_PATH_MAX];
    if (!dir || !*dir || strlen(dir) >= sizeof buf)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: bad output folder");
    strcpy(buf, dir);
    for (char *p = buf + 1; *p; p++)
        if (*p == '/') {
            *p = '\0';
            if (mkdir(buf, 0777) != 0 && errno != EEXIST)
                return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot create folder: %s", buf,
                                    strerror(errno));
            *p = '/';
        }
    if (mkdir(buf, 0777) != 0 && errno != EEXIST)
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: cannot create folder: %s", buf, strerror(errno));
    struct stat st;
    if (stat(buf, &st) != 0 || !S_ISDIR(st.st_mode))
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: not a folder", buf);
    return GPDM_OK;
}

static int write_latent(const char *path, const gpdm_sample_result *res, gpdm_err *err)
{
    gpdm_afile f;
    int rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    fprintf(f.fp, "chain,draw,frame");
    for (int k = 0; k < res->q; k++) fprintf(f.fp, ",x%d", k + 1);
    fprintf(f.fp, ",sigma2_y,nearest_deg\n");
    for (int o = 0; o < res->M; o++)
        for (int t = 0; t < res->T; t++) {
            const size_t p = (size_t)o * res->T + t;
            fprintf(f.fp, "%d,%d,%d", res->motion[o].chain, res->motion[o].draw, t + 1);
            for (int k = 0; k < res->q; k++) fprintf(f.fp, ",%.17g", res->latent[p * res->q + k]);
            fprintf(f.fp, ",%.17g,%.17g\n", res->sigma2[p], res->nearest[p]);
        }
    return gpdm_afile_commit(&f, err);
}

static void json_stat(gpdm_json *j, const char *key, gpdm_sample_stat s)
{
    gpdm_json_obj_begin(j, key);
    gpdm_json_num(j, "mean", s.mean);
    gpdm_json_num(j, "sd", s.sd);
    gpdm_json_num(j, "min", s.min);
    gpdm_json_num(j, "max", s.max);
    gpdm_json_obj_end(j);
}

static int write_json(const char *path, const char *model_path, const char *skel_path,
                      const gpdm_model *m, const gpdm_sample_settings *s,
                      const gpdm_sample_result *res, double t_write, gpdm_err *err)
{
    gpdm_afile f;
    int rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    gpdm_json j;
    gpdm_json_init(&j, f.fp);
    gpdm_json_obj_begin(&j, NULL);
    gpdm_json_str(&j, "type", "sample");
    gpdm_json_int(&j, "version", 1);
    gpdm_json_str(&j, "model", model_path ? model_path : "");
    gpdm_json_str(&j, "skeleton", skel_path ? skel_path : "");
    gpdm_json_obj_begin(&j, "settings");
    gpdm_json_int(&j, "chains", s->chains);
    gpdm_json_int(&j, "frames", s->frames);
    gpdm_json_num(&j, "tau", s->tau);
    char seed[32];
    snprintf(seed, sizeof seed, "%llu", (unsigned long long)s->seed);
    gpdm_json_str(&j, "seed", seed);
    if (s->start_frame == GPDM_SAMPLE_START_RANDOM)
        gpdm_json_str(&j, "start_frame", "random");
    else
        gpdm_json_int(&j, "start_frame", s->start_frame);
    gpdm_json_int(&j, "warmup", s->warmup);
    gpdm_json_int(&j, "iters", s->iters);
    gpdm_json_int(&j, "leapfrog", s->leapfrog);
    gpdm_json_str(&j, "mode", s->mode == GPDM_DYN_MARKOV ? "markov" : "joint");
    gpdm_json_str(&j, "backend", s->backend == GPDM_SAMPLE_CL ? "cl" : "ref");
    gpdm_json_str(&j, "device", s->device);
    gpdm_json_str(&j, "format",
                  s->formats == (GPDM_SAMPLE_FMT_BVH | GPDM_SAMPLE_FMT_AMC)
                      ? "both"
                      : (s->formats == GPDM_SAMPLE_FMT_AMC ? "amc" : "bvh"));
    gpdm_json_bool(&j, "per_chain_adaptation", s->per_chain);
    gpdm_json_bool(&j, "adapt_mass", s->adapt_mass && s->warmup >= 20);
    gpdm_json_num(&j, "perturb", s->perturb);
    gpdm_json_int(&j, "opt_iters", s->opt_iters);
    gpdm_json_str(&j, "placement",
                  s->placement ? "given" : (s->place == GPDM_SAMPLE_PLACE_LINE ? "line" : "same"));
    gpdm_json_num(&j, "spacing", s->spacing);
    gpdm_json_bool(&j, "keep_draws", s->keep_draws);
    gpdm_json_int(&j, "draws_out", s->draws_out);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_begin(&j, "model_sizes");
    gpdm_json_int(&j, "N", m->N);
    gpdm_json_int(&j, "D", m->D);
    gpdm_json_int(&j, "q", m->q);
    gpdm_json_int(&j, "S", m->S);
    gpdm_json_int(&j, "variables_per_chain", res->n);
    gpdm_json_obj_end(&j);
    gpdm_json_arr_begin(&j, "optimise");
    for (int i = 0; i < res->nopt; i++) {
        gpdm_json_obj_begin(&j, NULL);
        gpdm_json_int(&j, "start_frame", res->opt_frame[i]);
        gpdm_json_num(&j, "E_mean_prediction", res->opt_E0[i]);
        gpdm_json_num(&j, "E_optimised", res->opt_E[i]);
        gpdm_json_int(&j, "iterations", res->opt_iters[i]);
        gpdm_json_obj_end(&j);
    }
    gpdm_json_arr_end(&j);
    gpdm_json_obj_begin(&j, "hmc");
    gpdm_json_num(&j, "mean_accept", res->hmc.mean_accept);
    gpdm_json_num(&j, "hmean_accept", res->hmc.hmean_accept);
    gpdm_json_num(&j, "mean_accept_stat", res->hmc.mean_accept_stat);
    long wdiv = 0;
    for (int c = 0; c < res->C; c++) wdiv += res->chain[c].warmup_divergences;
    gpdm_json_int(&j, "divergences", res->hmc.total_divergences);
    gpdm_json_int(&j, "warmup_divergences", wdiv);
    gpdm_json_num(&j, "eps_final", res->hmc.eps);
    gpdm_json_int(&j, "energy_calls", res->hmc.energy_calls);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_begin(&j, "diagnostics");
    gpdm_json_int(&j, "kept_draws_per_chain", res->K);
    gpdm_json_bool(&j, "same_target", s->start_frame != GPDM_SAMPLE_START_RANDOM);
    gpdm_json_obj_begin(&j, "log_density");
    gpdm_json_num(&j, "rhat", res->rhat_logp);
    gpdm_json_num(&j, "rhat_basic", res->rhat_basic_logp);
    gpdm_json_num(&j, "ess_bulk", res->ess_bulk_logp);
    gpdm_json_num(&j, "ess_tail", res->ess_tail_logp);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_begin(&j, "worst_rhat_latent");
    gpdm_json_num(&j, "rhat", res->rhat_worst);
    gpdm_json_int(&j, "frame", res->rhat_worst_frame);
    gpdm_json_int(&j, "dim", res->rhat_worst_dim);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_begin(&j, "min_ess_bulk_latent");
    gpdm_json_num(&j, "ess_bulk", res->ess_bulk_min);
    gpdm_json_int(&j, "frame", res->ess_min_frame);
    gpdm_json_int(&j, "dim", res->ess_min_dim);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_begin(&j, "confidence_sigma2");
    json_stat(&j, "frames", res->sigma2_stat);
    json_stat(&j, "motion_means", res->chain_sigma2_stat);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_begin(&j, "nearest_training_pose_deg");
    json_stat(&j, "frames", res->nearest_stat);
    json_stat(&j, "motion_means", res->chain_nearest_stat);
    gpdm_json_obj_end(&j);
    gpdm_json_int(&j, "fallbacks", res->fallbacks);
    gpdm_json_arr_begin(&j, "chains");
    for (int c = 0; c < res->C; c++) {
        const gpdm_sample_chain *ch = &res->chain[c];
        gpdm_json_obj_begin(&j, NULL);
        gpdm_json_int(&j, "chain", c);
        gpdm_json_int(&j, "start_frame", ch->start_frame);
        gpdm_json_num(&j, "accept_rate", ch->accept_rate);
        gpdm_json_num(&j, "accept_stat", ch->accept_stat);
        gpdm_json_num(&j, "eps", ch->eps);
        gpdm_json_int(&j, "divergences", ch->divergences);
        gpdm_json_int(&j, "warmup_divergences", ch->warmup_divergences);
        gpdm_json_obj_end(&j);
    }
    gpdm_json_arr_end(&j);
    gpdm_json_arr_begin(&j, "motions");
    for (int o = 0; o < res->M; o++) {
        const gpdm_sample_motion *mo = &res->motion[o];
        char fb[64], fa[64];
        gpdm_sample_file_name(res, o, "bvh", fb, sizeof fb);
        gpdm_sample_file_name(res, o, "amc", fa, sizeof fa);
        gpdm_json_obj_begin(&j, NULL);
        gpdm_json_int(&j, "chain", mo->chain);
        gpdm_json_int(&j, "draw", mo->draw);
        gpdm_json_arr_begin(&j, "files");
        if (s->formats & GPDM_SAMPLE_FMT_BVH) gpdm_json_str(&j, NULL, fb);
        if (s->formats & GPDM_SAMPLE_FMT_AMC) gpdm_json_str(&j, NULL, fa);
        gpdm_json_arr_end(&j);
        gpdm_json_str(&j, "fallback",
                      mo->fallback == 0 ? "none" : (mo->fallback == 1 ? "earlier-draw" : "optimised-start"));
        gpdm_json_num(&j, "start_x", mo->start_x);
        gpdm_json_num(&j, "start_z", mo->start_z);
        gpdm_json_num(&j, "heading_deg", mo->heading_deg);
        gpdm_json_num(&j, "E", mo->E);
        gpdm_json_num(&j, "sigma2_mean", mo->sigma2_mean);
        gpdm_json_num(&j, "sigma2_max", mo->sigma2_max);
        gpdm_json_num(&j, "nearest_mean_deg", mo->nearest_mean);
        gpdm_json_num(&j, "nearest_max_deg", mo->nearest_max);
        gpdm_json_obj_end(&j);
    }
    gpdm_json_arr_end(&j);
    gpdm_json_str(&j, "backend_used", res->backend_desc);
    /* timings last: the only member that differs between two runs with the same seed */
    gpdm_json_obj_begin(&j, "timings");
    gpdm_json_num(&j, "dynamics_s", res->t_dyn);
    gpdm_json_num(&j, "optimise_s", res->t_opt);
    gpdm_json_num(&j, "hmc_s", res->t_hmc);
    gpdm_json_num(&j, "diagnostics_s", res->t_diag);
    gpdm_json_num(&j, "reconstruct_s", res->t_recon);
    gpdm_json_num(&j, "write_s", t_write);
    gpdm_json_num(&j, "total_s", res->t_total + t_write);
    gpdm_json_obj_end(&j);
    gpdm_json_obj_end(&j);
    fputc('\n', f.fp);
    return gpdm_afile_commit(&f, err);
}

int gpdm_sample_write(const char *dir, const char *model_path, const char *skel_path,
                      const gpdm_model *m, const gpdm_skel *skel, const gpdm_sample_settings *s,
                      gpdm_sample_result *res, gpdm_err *err)
{
    if (!dir || !m || !skel || !s || !res || !res->poses)
        return gpdm_err_set(err, GPDM_ERR_INVALID, "sample: nothing to write");
    if ((s->formats & GPDM_SAMPLE_FMT_AMC) && skel->kind != GPDM_SKEL_ASF)
        return gpdm_err_set(err, GPDM_ERR_INVALID,
                            "sample: AMC output needs an ASF skeleton (this model's is BVH)");
    const double t0 = now_s();
    int rc = mkdir_p(dir, err);
    if (rc) return rc;
    for (int o = 0; o < res->M; o++)
        gpdm_sample_place_of(m, skel, s, res->motion[o].chain, &res->motion[o].start_x,
                             &res->motion[o].start_z, &res->motion[o].heading_deg);
    /* decode everything first: a motion that cannot be decoded stops the write before any
     * motion file exists */
    gpdm_motion *mot = calloc((size_t)res->M, sizeof *mot);
    if (!mot) return gpdm_err_set(err, GPDM_ERR_NOMEM, "sample: out of memory");
    for (int o = 0; o < res->M && !rc; o++) rc = gpdm_sample_decode(m, skel, res, o, &mot[o], err);
    const size_t dl = strlen(dir);
    char path[GPDM_MODEL_PATH_MAX + 64];
    for (int o = 0; o < res->M && !rc; o++) {
        char name[64];
        if (s->formats & GPDM_SAMPLE_FMT_BVH) {
            gpdm_sample_file_name(res, o, "bvh", name, sizeof name);
            snprintf(path, sizeof path, "%.*s/%s", (int)dl, dir, name);
            gpdm_skel bs;
            gpdm_motion bm;
            rc = gpdm_convert_to_bvh(skel, &mot[o], 1.0, &bs, &bm, err);
            if (!rc) {
                rc = gpdm_bvh_write(path, &bs, &bm, err);
                gpdm_skel_free(&bs);
                gpdm_motion_free(&bm);
            }
        }
        if (!rc && (s->formats & GPDM_SAMPLE_FMT_AMC)) {
            gpdm_sample_file_name(res, o, "amc", name, sizeof name);
            snprintf(path, sizeof path, "%.*s/%s", (int)dl, dir, name);
            rc = gpdm_amc_write(path, skel, &mot[o], err);
        }
    }
    for (int o = 0; o < res->M; o++) gpdm_motion_free(&mot[o]);
    free(mot);
    if (rc) return rc;
    snprintf(path, sizeof path, "%.*s/latent.csv", (int)dl, dir);
    rc = write_latent(path, res, err);
    if (rc) return rc;
    res->t_write = now_s() - t0;
    snprintf(path, sizeof path, "%.*s/sample.json", (int)dl, dir);
    return write_json(path, model_path, skel_path, m, s, res, res->t_write, err);
}
