/* bench_learn: whole learning runs (gpdm_learn_run: PCA start -> SCG over a backend) on real
 * CMU clips, reference backend vs OpenCL backend side by side in one run.
 *
 *   bench_learn [--data DIR] [--clips 07_01,10_03] [--backends ref,cl] [--device SPEC]
 *               [--modes gpdm,gplvm] [--gplvm-clips 07_01] [--reps 3] [--warmup-iters 5]
 *               [--iters 1000] [--gplvm-iters 300] [--csv] [--no-dgemm]
 *               [--dump-y FILE] [--dump-x FILE] [--dump-dir DIR] [--dump-only]
 *
 * Data: DIR/cmu/SUBJECT.asf + DIR/cmu/CLIP.amc (DIR from --data, else env GPDM_DATA_DIR,
 * else the data folder CMake found). Pose vectors: the default DOF set (50 of CMU's 62
 * channels; constant ones dropped, so 07_01 has D = 46), every frame, mean-subtracted.
 * A clip may be a part of one: CLIP@FIRST-LAST/K is frames FIRST..LAST (1-based, as the AMC
 * numbers them) of CLIP, every K-th (`gpdm learn --subsample K`; /K optional, default 1):
 * 07_01@1-260/2 is issue 14's 130-frame workload (07_01 cut at frame 260, at 60 fps).
 *
 * Modes (one row per clip x mode x backend):
 *   gpdm   the `gpdm learn` defaults: balanced lambda (D/q), W in the gradient, q = 3, SCG
 *          until a stopping rule (|g|_inf <= 1e-3, relative decrease < 1e-9) or --iters.
 *   gplvm  the like-for-like row for peer_gpy.py (GPy's GPLVM): lambda = 0 (plain GP-LVM,
 *          a held), W off, exactly --gplvm-iters SCG iterations (tolerances 0, so only a
 *          negligible step could stop it earlier). Parameters: X, ln b1, ln b2, ln b3 - the
 *          same set as GPy's GPLVM with an RBF kernel (ARD off) and Gaussian noise.
 *          nll = D/2 ln|K_Y| + 1/2 tr(K_Y^-1 Y Y^T) + N D/2 ln 2pi, the GP-LVM's
 *          -ln p(Y | X, b) (GPy's objective); f = nll + sum ln a (held, constant) +
 *          sum ln b (our 1/b hyperpriors): see bench/README.md.
 *
 * Timing: per clip x mode x backend, --warmup-iters iterations of an untimed run first
 * (kernel compile/cache, page faults), then --reps timed runs; each run starts from a fresh
 * gpdm_learn_init (untimed) and times gpdm_learn_run whole: backend creation (OpenCL
 * context, program build from the cache, buffers) included. Median, min, quartiles of the
 * wall time. BLAS: one OpenBLAS thread as `gpdm` uses (OPENBLAS_NUM_THREADS overrides);
 * the ceiling is cblas_dgemm 1024^3 at the machine's full thread count and at 1 thread.
 * FLOPs: n_eval x the analytic count of one evaluation (bench_flops.h) - the nominal cl
 * count for both backends, so GFLOP/s compare times.
 *
 * --dump-y / --dump-x write the first clip's Y (N x D) and PCA start X (N x q) as CSV
 * (one row per frame, %.17g, no header), for peer_gpy.py to fit the identical numbers;
 * --dump-dir DIR writes DIR/Y_TAG.csv and DIR/X0_TAG.csv for every --gplvm-clips clip, TAG
 * the clip with '@', '-' and '/' as '_' (07_01@1-260/2 -> 07_01_1_260_2).
 * With --csv, stdout carries CSV only (the table goes to stderr).
 *
 * OPTIMIZERS TO THE SAME L (--same-l; bench/README.md "Optimizers to the same L"):
 *   bench_learn --same-l [--clips ...] [--subsample 2] [--iters 1000] [--lbfgs-cap 3000]
 *               [--threads 1,2] [--csv]
 * per clip (default: the quality benchmark's eight, 07_01 ... 124_01, every 2nd frame), the
 * `gpdm learn` defaults on the ref backend: SCG runs to its cap (--iters); its final L is
 * the target; then L-BFGS runs until its L first reaches the target (stopped there) or
 * --lbfgs-cap iterations. Per run: the iteration and the evaluation count (deterministic)
 * at which L first reached the target, the wall and process CPU seconds to there (all
 * threads), and, for SCG, the whole run. Each at every --threads count (gpdm learn
 * --threads: the runs must be identical, else "(runs differ!)"). Load average before and
 * after each clip. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cblas.h>

#include "model/backend.h"
#include "bench_flops.h"
#include "bench_util.h"
#include "core/gpdm_io.h"
#include "model/learn.h"
#include "model/opt.h"

#ifndef GPDM_BENCH_DATA_DIR
#define GPDM_BENCH_DATA_DIR "data"
#endif

#define MAXLIST 16
#define BENCH_LN2PI 1.83787706640934548356

static double cpu_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct list {
    int n;
    char item[MAXLIST][64];
} list;

static int list_parse(const char *s, list *l)
{
    l->n = 0;
    char buf[1024];
    if (strlen(s) >= sizeof buf) return -1;
    strcpy(buf, s);
    char *save = NULL;
    for (char *t = strtok_r(buf, ",", &save); t; t = strtok_r(NULL, ",", &save)) {
        if (l->n >= MAXLIST || strlen(t) >= sizeof l->item[0]) return -1;
        strcpy(l->item[l->n++], t);
    }
    return l->n > 0 ? 0 : -1;
}

static int list_has(const list *l, const char *s)
{
    for (int i = 0; i < l->n; i++)
        if (!strcmp(l->item[i], s)) return 1;
    return 0;
}

typedef struct clip {
    char name[64];
    char asf[4096], amc[4096];
    int subsample; /* the learning's --subsample (CLIP@FIRST-LAST/K) */
    gpdm_skel skel;
    gpdm_motion *mot;
} clip;

/* name: CLIP or CLIP@FIRST-LAST[/K] (see the top). */
static int clip_load(clip *c, const char *dir, const char *name, gpdm_err *err)
{
    memset(c, 0, sizeof *c);
    snprintf(c->name, sizeof c->name, "%s", name);
    c->subsample = 1;
    char base[64];
    snprintf(base, sizeof base, "%s", name);
    long first = 0, last = 0, k = 1;
    char *at = strchr(base, '@');
    if (at) {
        *at = '\0';
        char tail[32] = "";
        int n = sscanf(at + 1, "%ld-%ld%31s", &first, &last, tail);
        if (n >= 3 && sscanf(tail, "/%ld", &k) != 1) n = 0;
        if (n < 2 || first < 1 || last < first || k < 1 || k > 1000)
            return gpdm_err_set(err, GPDM_ERR_INVALID,
                                "clip '%s': want CLIP@FIRST-LAST or CLIP@FIRST-LAST/K", name);
        c->subsample = (int)k;
    }
    char subj[64];
    snprintf(subj, sizeof subj, "%s", base);
    subj[strcspn(subj, "_")] = '\0';
    snprintf(c->asf, sizeof c->asf, "%s/cmu/%s.asf", dir, subj);
    snprintf(c->amc, sizeof c->amc, "%s/cmu/%s.amc", dir, base);
    const char *m[1] = {c->amc};
    int rc = gpdm_learn_load(c->asf, m, 1, 0, 0, &c->skel, &c->mot, err);
    if (rc || !at) return rc;
    gpdm_motion *mo = c->mot;
    if (last > mo->nframes) {
        rc = gpdm_err_set(err, GPDM_ERR_INVALID, "clip '%s': %s has %d frames", name, c->amc,
                          mo->nframes);
        gpdm_learn_motions_free(&c->mot, 1);
        gpdm_skel_free(&c->skel);
        return rc;
    }
    memmove(mo->data, mo->data + (size_t)(first - 1) * (size_t)mo->nchan,
            (size_t)(last - first + 1) * (size_t)mo->nchan * sizeof *mo->data);
    mo->nframes = (int)(last - first + 1);
    return GPDM_OK;
}

/* The file tag of a clip name: '@', '-', '/' as '_'. */
static void clip_tag(const char *name, char *tag, size_t n)
{
    snprintf(tag, n, "%s", name);
    for (char *t = tag; *t; t++)
        if (*t == '@' || *t == '-' || *t == '/') *t = '_';
}

static void clip_free(clip *c)
{
    gpdm_learn_motions_free(&c->mot, 1);
    gpdm_skel_free(&c->skel);
}

static void settings_for(gpdm_learn_settings *s, const char *mode, const char *backend,
                         const char *device, int iters, int gplvm_iters, int subsample)
{
    gpdm_learn_settings_init(s);
    s->subsample = subsample;
    /* "ref-2t": the reference with its dynamics side on a second thread (gpdm learn's
     * default on two or more CPUs) */
    const int r2 = !strcmp(backend, "ref-2t");
    snprintf(s->backend, sizeof s->backend, "%s", r2 ? "ref" : backend);
    s->threads = r2 ? 2 : 1;
    if (device) snprintf(s->device, sizeof s->device, "%s", device);
    if (!strcmp(mode, "gplvm")) {
        snprintf(s->lambda_spec, sizeof s->lambda_spec, "0");
        s->use_w = 0;
        s->max_iter = gplvm_iters;
        s->gtol = 0;
        s->ftol = 0;
    } else {
        s->max_iter = iters;
    }
}

static int dump_csv(const char *path, const double *A, int rows, int cols, gpdm_err *err)
{
    gpdm_afile f;
    int rc = gpdm_afile_open(&f, path, err);
    if (rc) return rc;
    for (int i = 0; i < rows; i++)
        for (int j = 0; j < cols; j++)
            fprintf(f.fp, "%.17g%c", A[i + (size_t)j * rows], j + 1 < cols ? ',' : '\n');
    if (ferror(f.fp)) {
        gpdm_afile_abort(&f);
        return gpdm_err_set(err, GPDM_ERR_IO, "%s: write failed", path);
    }
    return gpdm_afile_commit(&f, err);
}

typedef struct row {
    const char *clip, *mode, *backend;
    int N, D, q, S;
    double lambda;
    int reps, iterations, n_eval, n_failed;
    const char *stop;
    double f_init, f_final, nll, gnorm;
    gpdm_bench_stats st;
    double cpu_median; /* process CPU seconds (all threads), median over the runs */
    int deterministic;
    char describe[256];
} row;

/* One clip x mode x backend: warm-up, reps timed runs. 0 on success. */
static int run_case(clip *c, const char *mode, const char *backend, const char *device,
                    int iters, int gplvm_iters, int warm_iters, int reps, row *r)
{
    memset(r, 0, sizeof *r);
    r->clip = c->name, r->mode = mode, r->backend = backend, r->reps = reps;
    r->deterministic = 1;
    gpdm_learn_settings set;
    settings_for(&set, mode, backend, device, iters, gplvm_iters, c->subsample);
    const gpdm_motion *mots[1] = {c->mot};
    gpdm_err err = {0};
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_learn_result res;
    int rc = 0;
    double *samples = calloc((size_t)reps, sizeof *samples);
    double *cpus = calloc((size_t)reps, sizeof *cpus);
    if (!samples || !cpus) {
        free(samples);
        free(cpus);
        return GPDM_ERR_NOMEM;
    }
    for (int k = -1; k < reps && !rc; k++) {
        if (k < 0 && warm_iters <= 0) continue;
        gpdm_learn_settings s2 = set;
        if (k < 0) s2.max_iter = warm_iters;
        rc = gpdm_learn_init(&m, &c->skel, mots, 1, &s2, &err);
        if (rc) break;
        const double c0 = cpu_now(), t0 = gpdm_bench_now();
        rc = gpdm_learn_run(&m, NULL, NULL, &res, &err);
        const double dt = gpdm_bench_now() - t0, dc = cpu_now() - c0;
        if (rc) break;
        if (k < 0) continue;
        samples[k] = dt;
        cpus[k] = dc;
        if (k > 0 && (res.f_final != r->f_final || res.iterations != r->iterations))
            r->deterministic = 0;
        r->N = m.N, r->D = m.D, r->q = m.q, r->S = m.S, r->lambda = m.lambda;
        r->iterations = res.iterations, r->n_eval = res.n_eval, r->n_failed = res.n_failed;
        r->stop = gpdm_opt_strstatus(res.status);
        r->f_init = res.f_init, r->f_final = res.f_final, r->gnorm = res.gnorm_inf;
        gpdm_obj_terms t;
        if (gpdm_model_terms(&m, &t, NULL) == GPDM_OK && m.lambda == 0 && m.w_mode == GPDM_OBJ_W_OFF)
            r->nll = t.y_logdet + t.y_trace + 0.5 * m.N * m.D * BENCH_LN2PI;
        else
            r->nll = NAN;
    }
    if (rc) {
        fprintf(stderr, "bench_learn: %s %s %s: %s (%s)\n", c->name, mode, backend,
                gpdm_strerror(rc), err.msg);
    } else {
        gpdm_bench_stats_compute(samples, reps, &r->st);
        gpdm_bench_stats cst;
        gpdm_bench_stats_compute(cpus, reps, &cst);
        r->cpu_median = cst.median;
        if (!strcmp(backend, "cl")) {
            /* the device the runs used, for the banner */
            gpdm_obj_problem p;
            gpdm_model_problem(&m, &p);
            gpdm_obj_backend *b = NULL;
            gpdm_backend_opts o = {device, 0, 0, 0};
            if (gpdm_obj_backend_create("cl", &p, &o, &b, NULL) == GPDM_OK)
                snprintf(r->describe, sizeof r->describe, "%s", gpdm_obj_backend_describe(b));
            gpdm_obj_backend_free(&b);
        } else {
            snprintf(r->describe, sizeof r->describe, "reference (C, LAPACKE/OpenBLAS)");
        }
    }
    free(samples);
    free(cpus);
    gpdm_model_free(&m);
    return rc;
}

/* ---- optimizers to the same L (--same-l) ------------------------------------------------ */

static void load_avg(char *buf, size_t n)
{
    snprintf(buf, n, "?");
    FILE *f = fopen("/proc/loadavg", "r");
    if (!f) return;
    if (!fgets(buf, (int)n, f)) snprintf(buf, n, "?");
    fclose(f);
    buf[strcspn(buf, "\n")] = '\0';
    /* the three averages only */
    int sp = 0;
    for (char *c = buf; *c; c++)
        if (*c == ' ' && ++sp == 3) *c = '\0';
}

typedef struct trace_ctx {
    double target;            /* stop at the first L <= target (HUGE_VAL: never) */
    int stop_at_target;
    double t0, c0;            /* wall / CPU clock at the start of the run */
    int hit_iter, hit_eval;   /* first iteration (and evaluations so far) with L <= target */
    double hit_wall, hit_cpu;
    int n;                    /* iterations recorded */
    int cap;
    double *f, *wall, *cpu;   /* per iteration 1..cap at [iteration - 1] */
    int *ev;
} trace_ctx;

static int on_trace(void *ctx, const gpdm_learn_report *r)
{
    trace_ctx *t = ctx;
    const double w = gpdm_bench_now() - t->t0, c = cpu_now() - t->c0;
    if (r->iteration >= 1 && r->iteration <= t->cap) {
        int k = r->iteration - 1;
        t->f[k] = r->f, t->wall[k] = w, t->cpu[k] = c, t->ev[k] = r->n_eval;
        if (r->iteration > t->n) t->n = r->iteration;
    }
    if (t->hit_iter < 0 && r->f <= t->target) {
        t->hit_iter = r->iteration, t->hit_eval = r->n_eval, t->hit_wall = w, t->hit_cpu = c;
        if (t->stop_at_target) return 1;
    }
    return 0;
}

typedef struct same_row {
    const char *opt;
    int threads;
    int N;
    int hit_iter, hit_eval;     /* -1: not reached */
    double hit_wall, hit_cpu;
    int iters, n_eval;          /* the whole run */
    double wall, cpu, f_final;
    const char *stop;
} same_row;

/* One learning run of clip c with optimizer opt at threads, stopping at target when
 * stop_at_target. Fills r; the trace of L per iteration is left in t. */
static int same_run(clip *c, int subsample, const char *opt, int threads, int cap, double target,
                    int stop_at_target, trace_ctx *t, same_row *r)
{
    gpdm_learn_settings set;
    settings_for(&set, "gpdm", "ref", NULL, cap, 0, subsample * c->subsample);
    set.threads = threads;
    snprintf(set.optimizer, sizeof set.optimizer, "%s", opt);
    const gpdm_motion *mots[1] = {c->mot};
    gpdm_err err = {0};
    gpdm_model m;
    gpdm_model_init(&m);
    int rc = gpdm_learn_init(&m, &c->skel, mots, 1, &set, &err);
    if (rc) {
        fprintf(stderr, "bench_learn: %s: %s\n", c->name, err.msg);
        gpdm_model_free(&m);
        return rc;
    }
    t->target = target, t->stop_at_target = stop_at_target, t->cap = cap;
    t->hit_iter = t->hit_eval = -1, t->n = 0;
    gpdm_learn_result res;
    t->c0 = cpu_now(), t->t0 = gpdm_bench_now();
    rc = gpdm_learn_run(&m, on_trace, t, &res, &err);
    const double wall = gpdm_bench_now() - t->t0, cpu = cpu_now() - t->c0;
    if (rc == GPDM_ERR_CANCELLED && stop_at_target && t->hit_iter >= 0) rc = GPDM_OK;
    if (rc) {
        fprintf(stderr, "bench_learn: %s %s: %s (%s)\n", c->name, opt, gpdm_strerror(rc), err.msg);
        gpdm_model_free(&m);
        return rc;
    }
    memset(r, 0, sizeof *r);
    r->opt = opt, r->threads = threads, r->N = m.N;
    r->hit_iter = t->hit_iter, r->hit_eval = t->hit_eval;
    r->hit_wall = t->hit_wall, r->hit_cpu = t->hit_cpu;
    r->iters = res.iterations, r->n_eval = res.n_eval, r->wall = wall, r->cpu = cpu;
    r->f_final = res.f_final;
    r->stop = t->hit_iter >= 0 && stop_at_target ? "at-target" : gpdm_opt_strstatus(res.status);
    gpdm_model_free(&m);
    return GPDM_OK;
}

static void same_print(FILE *out, const char *clip, const same_row *r, double target, int cap,
                       const char *note)
{
    char it[32], ev[32], wl[32], cp[32];
    if (r->hit_iter >= 0) {
        snprintf(it, sizeof it, "%d", r->hit_iter);
        snprintf(ev, sizeof ev, "%d", r->hit_eval);
        snprintf(wl, sizeof wl, "%.2f", r->hit_wall);
        snprintf(cp, sizeof cp, "%.2f", r->hit_cpu);
    } else {
        snprintf(it, sizeof it, "> %d", cap);
        snprintf(ev, sizeof ev, "-");
        snprintf(wl, sizeof wl, "-");
        snprintf(cp, sizeof cp, "-");
    }
    fprintf(out, "%-7s %4d %-6s %2d %14.4f %7s %7s %8s %8s %6d %6d %8.2f %8.2f %-10s%s\n", clip,
            r->N, r->opt, r->threads, target, it, ev, wl, cp, r->iters, r->n_eval, r->wall,
            r->cpu, r->stop, note);
}

/* 1 when two runs of one optimizer (other thread counts) are not identical. */
static int same_differs(const same_row *a, const same_row *b)
{
    return a->hit_iter != b->hit_iter || a->hit_eval != b->hit_eval || a->iters != b->iters ||
           a->n_eval != b->n_eval || memcmp(&a->f_final, &b->f_final, sizeof a->f_final);
}

static int same_l_main(clip *cl, int nclips, int subsample, int cap, int lbfgs_cap,
                       const list *threads, int csv)
{
    FILE *out = csv ? stderr : stdout;
    gpdm_bench_banner(out, NULL);
    if (!getenv("OPENBLAS_NUM_THREADS")) openblas_set_num_threads(1);
    fprintf(out, "# optimizers to the same L: ref backend, `gpdm learn` defaults, every %d%s "
                 "frame; target = SCG's L after %d iterations; L-BFGS stopped when it first "
                 "reaches it, at most %d iterations; %d OpenBLAS thread(s) per caller\n",
            subsample, subsample == 1 ? "" : (subsample == 2 ? "nd" : "th"), cap, lbfgs_cap,
            openblas_get_num_threads());
    if (csv) {
        static const char *const cols[] = {
            "clip",        "N",          "optimizer", "threads",   "target_L", "iters_to_target",
            "evals_to_target", "wall_s_to_target", "cpu_s_to_target", "reached", "iters",
            "n_eval",      "wall_s",     "cpu_s",     "f_final",   "stop",     "identical",
            "load_before", "load_after"};
        gpdm_bench_csv_header(stdout, cols, (int)(sizeof cols / sizeof cols[0]));
    }
    fprintf(out, "\n%-7s %4s %-6s %2s %14s %7s %7s %8s %8s %6s %6s %8s %8s %-10s\n", "clip", "N",
            "opt", "th", "target L", "iters", "evals", "wall s", "CPU s", "run it", "run ev",
            "run wall", "run CPU", "stop");
    fprintf(out, "%-7s %4s %-6s %2s %14s %7s %7s %8s %8s %6s %6s %8s %8s\n", "", "", "", "", "",
            "to L", "to L", "to L", "to L", "", "", "", "");
    const int maxcap = cap > lbfgs_cap ? cap : lbfgs_cap;
    trace_ctx t;
    memset(&t, 0, sizeof t);
    t.f = malloc((size_t)maxcap * sizeof *t.f);
    t.wall = malloc((size_t)maxcap * sizeof *t.wall);
    t.cpu = malloc((size_t)maxcap * sizeof *t.cpu);
    t.ev = malloc((size_t)maxcap * sizeof *t.ev);
    if (!t.f || !t.wall || !t.cpu || !t.ev) {
        free(t.f), free(t.wall), free(t.cpu), free(t.ev);
        return 1;
    }
    int status = 0;
    for (int ci = 0; ci < nclips; ci++) {
        char lb[128], la[128];
        load_avg(lb, sizeof lb);
        same_row scg[MAXLIST], lbf[MAXLIST];
        double target = NAN;
        int ok = 1;
        for (int ti = 0; ti < threads->n && ok; ti++) {
            const int th = atoi(threads->item[ti]);
            /* SCG to its cap; its final L (the best point's) is the target */
            ok = !same_run(&cl[ci], subsample, "scg", th, cap, -HUGE_VAL, 0, &t, &scg[ti]);
            if (!ok) break;
            if (ti == 0) target = scg[0].f_final;
            /* the first iteration at which SCG's own L reached its final value */
            for (int k = 0; k < t.n; k++)
                if (t.f[k] <= target) {
                    scg[ti].hit_iter = k + 1, scg[ti].hit_eval = t.ev[k];
                    scg[ti].hit_wall = t.wall[k], scg[ti].hit_cpu = t.cpu[k];
                    break;
                }
            ok = !same_run(&cl[ci], subsample, "lbfgs", th, lbfgs_cap, target, 1, &t, &lbf[ti]);
        }
        load_avg(la, sizeof la);
        if (!ok) {
            status = 1;
            continue;
        }
        for (int pass = 0; pass < 2; pass++) {
            const same_row *rows = pass ? lbf : scg;
            for (int ti = 0; ti < threads->n; ti++) {
                const int same = ti == 0 || !same_differs(&rows[0], &rows[ti]);
                same_print(out, cl[ci].name, &rows[ti], target, pass ? lbfgs_cap : cap,
                           same ? "" : " (runs differ!)");
                if (csv)
                    gpdm_bench_csv_row(stdout,
                                       "%s,%d,%s,%d,%.17g,%d,%d,%.6f,%.6f,%d,%d,%d,%.6f,%.6f,"
                                       "%.17g,%s,%d,%s,%s",
                                       cl[ci].name, rows[ti].N, rows[ti].opt, rows[ti].threads,
                                       target, rows[ti].hit_iter, rows[ti].hit_eval,
                                       rows[ti].hit_wall, rows[ti].hit_cpu, rows[ti].hit_iter >= 0,
                                       rows[ti].iters, rows[ti].n_eval, rows[ti].wall,
                                       rows[ti].cpu, rows[ti].f_final, rows[ti].stop, same, lb,
                                       la);
            }
        }
        fprintf(out, "#   %s: load average %s before, %s after\n", cl[ci].name, lb, la);
        fflush(stdout);
        fflush(out);
    }
    free(t.f), free(t.wall), free(t.cpu), free(t.ev);
    return status;
}

/* Y and the PCA start X of clip c (as its gplvm rows learn them) as CSV into py / px (either
 * may be NULL). */
static int dump_clip(clip *c, const char *py, const char *px, int iters, int giters, FILE *out,
                     gpdm_err *err)
{
    gpdm_learn_settings set;
    settings_for(&set, "gplvm", "ref", NULL, iters, giters, c->subsample);
    gpdm_model m;
    gpdm_model_init(&m);
    const gpdm_motion *mots[1] = {c->mot};
    int rc = gpdm_learn_init(&m, &c->skel, mots, 1, &set, err);
    if (!rc && py) rc = dump_csv(py, m.Y, m.N, m.D, err);
    if (!rc && px) rc = dump_csv(px, m.X, m.N, m.q, err);
    if (!rc)
        fprintf(out, "# dumped %s: Y %d x %d%s%s, X %d x %d%s%s\n", c->name, m.N, m.D,
                py ? " -> " : "", py ? py : "", m.N, m.q, px ? " -> " : "", px ? px : "");
    gpdm_model_free(&m);
    return rc;
}

static void usage(void)
{
    fprintf(stderr,
            "usage: bench_learn [--data DIR] [--clips 07_01,10_03] [--backends ref,cl,ref-2t]\n"
            "                   [--device SPEC] [--modes gpdm,gplvm] [--gplvm-clips 07_01]\n"
            "                   [--reps 3] [--warmup-iters 5] [--iters 1000]\n"
            "                   [--gplvm-iters 300] [--csv] [--no-dgemm]\n"
            "                   [--dump-y FILE] [--dump-x FILE] [--dump-dir DIR] [--dump-only]\n"
            "  a clip: CLIP (07_01) or CLIP@FIRST-LAST/K (frames FIRST..LAST, every K-th)\n"
            "       bench_learn --same-l [--clips LIST] [--subsample 2] [--iters 1000]\n"
            "                   [--lbfgs-cap 3000] [--threads 1,2] [--data DIR] [--csv]\n");
}

int main(int argc, char **argv)
{
    const char *dir = getenv("GPDM_DATA_DIR");
    if (!dir || !*dir) dir = GPDM_BENCH_DATA_DIR;
    const char *device = NULL, *dump_y = NULL, *dump_x = NULL, *dump_dir = NULL;
    list clips, backends, modes, gclips;
    list_parse("07_01,10_03", &clips);
    list_parse("ref,cl", &backends);
    list_parse("gpdm,gplvm", &modes);
    list_parse("07_01", &gclips);
    int reps = 3, warm = 5, iters = GPDM_LEARN_ITERS, giters = 300, csv = 0, dgemm = 1;
    int dump_only = 0, same_l = 0, clips_given = 0, subsample = 0, lbfgs_cap = 3000;
    list threads;
    list_parse("1,2", &threads);
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        const char *v = i + 1 < argc ? argv[i + 1] : NULL;
        long lv;
        int bad = 0;
        if (!strcmp(a, "--data") && v) {
            dir = v, i++;
        } else if (!strcmp(a, "--clips") && v) {
            bad = list_parse(v, &clips), i++;
            clips_given = 1;
        } else if (!strcmp(a, "--same-l")) {
            same_l = 1;
        } else if (!strcmp(a, "--threads") && v) {
            bad = list_parse(v, &threads), i++;
            for (int k = 0; !bad && k < threads.n; k++)
                bad = !gpdm_parse_int(threads.item[k], &lv) || lv < 1 || lv > 64;
        } else if ((!strcmp(a, "--subsample") || !strcmp(a, "--lbfgs-cap")) && v) {
            if (!gpdm_parse_int(v, &lv) || lv < 1 || lv > 100000000)
                bad = 1;
            else if (!strcmp(a, "--subsample"))
                subsample = (int)lv;
            else
                lbfgs_cap = (int)lv;
            i++;
        } else if (!strcmp(a, "--backends") && v) {
            bad = list_parse(v, &backends), i++;
        } else if (!strcmp(a, "--modes") && v) {
            bad = list_parse(v, &modes), i++;
        } else if (!strcmp(a, "--gplvm-clips") && v) {
            bad = list_parse(v, &gclips), i++;
        } else if (!strcmp(a, "--device") && v) {
            device = v, i++;
        } else if ((!strcmp(a, "--reps") || !strcmp(a, "--warmup-iters") ||
                    !strcmp(a, "--iters") || !strcmp(a, "--gplvm-iters")) &&
                   v) {
            if (!gpdm_parse_int(v, &lv) || lv < 0 || lv > 100000000) {
                bad = 1;
            } else if (!strcmp(a, "--reps")) {
                reps = (int)lv;
            } else if (!strcmp(a, "--warmup-iters")) {
                warm = (int)lv;
            } else if (!strcmp(a, "--iters")) {
                iters = (int)lv;
            } else {
                giters = (int)lv;
            }
            i++;
        } else if (!strcmp(a, "--dump-y") && v) {
            dump_y = v, i++;
        } else if (!strcmp(a, "--dump-x") && v) {
            dump_x = v, i++;
        } else if (!strcmp(a, "--dump-dir") && v) {
            dump_dir = v, i++;
        } else if (!strcmp(a, "--dump-only")) {
            dump_only = 1;
        } else if (!strcmp(a, "--csv")) {
            csv = 1;
        } else if (!strcmp(a, "--no-dgemm")) {
            dgemm = 0;
        } else {
            bad = 1;
        }
        if (bad) {
            usage();
            return 2;
        }
    }
    if (reps < 1) {
        usage();
        return 2;
    }
    for (int i = 0; i < backends.n; i++)
        if (strcmp(backends.item[i], "ref") && strcmp(backends.item[i], "cl") &&
            strcmp(backends.item[i], "ref-2t")) {
            fprintf(stderr, "bench_learn: unknown backend '%s'\n", backends.item[i]);
            return 2;
        }
    for (int i = 0; i < modes.n; i++)
        if (strcmp(modes.item[i], "gpdm") && strcmp(modes.item[i], "gplvm")) {
            fprintf(stderr, "bench_learn: unknown mode '%s'\n", modes.item[i]);
            return 2;
        }

    if (same_l && !clips_given)
        list_parse("07_01,07_02,07_05,10_01,10_03,16_01,16_05,124_01", &clips);
    if (same_l && subsample == 0) subsample = 2;
    if (subsample == 0) subsample = 1;
    if (!same_l && subsample != 1) {
        fprintf(stderr, "bench_learn: --subsample is for --same-l\n");
        return 2;
    }
    FILE *out = csv ? stderr : stdout;
    clip cl[MAXLIST];
    gpdm_err err = {0};
    for (int i = 0; i < clips.n; i++) {
        if (clip_load(&cl[i], dir, clips.item[i], &err)) {
            fprintf(stderr, "bench_learn: %s (data folder %s; set --data or GPDM_DATA_DIR)\n",
                    err.msg, dir);
            for (int j = 0; j <= i; j++) clip_free(&cl[j]);
            return 1;
        }
    }
    if (same_l) {
        int st = same_l_main(cl, clips.n, subsample, iters, lbfgs_cap, &threads, csv);
        for (int i = 0; i < clips.n; i++) clip_free(&cl[i]);
        return st;
    }
    int rc = 0;
    if (dump_y || dump_x) rc = dump_clip(&cl[0], dump_y, dump_x, iters, giters, out, &err);
    for (int i = 0; dump_dir && !rc && i < clips.n; i++) {
        if (!list_has(&gclips, clips.item[i])) continue;
        char tag[64], py[4096], px[4096];
        clip_tag(cl[i].name, tag, sizeof tag);
        snprintf(py, sizeof py, "%s/Y_%s.csv", dump_dir, tag);
        snprintf(px, sizeof px, "%s/X0_%s.csv", dump_dir, tag);
        rc = dump_clip(&cl[i], py, px, iters, giters, out, &err);
    }
    if (rc) fprintf(stderr, "bench_learn: dump: %s\n", err.msg);
    if (rc || dump_only) {
        for (int i = 0; i < clips.n; i++) clip_free(&cl[i]);
        return rc ? 1 : 0;
    }

    gpdm_bench_banner(out, NULL);
    const int threads_all = openblas_get_num_threads();
    double peak = NAN, peak1 = NAN;
    if (dgemm) peak = gpdm_bench_dgemm_gflops(1024, 3);
    /* one BLAS thread for the runs, as the gpdm command */
    if (!getenv("OPENBLAS_NUM_THREADS")) openblas_set_num_threads(1);
    const int threads_run = openblas_get_num_threads();
    if (dgemm) peak1 = threads_run == threads_all ? peak : gpdm_bench_dgemm_gflops(1024, 3);
    fprintf(out, "# ceiling: cblas_dgemm 1024^3 = %.2f GFLOP/s at %d thread(s), %.2f at %d "
                 "(best of 3)\n",
            peak, threads_all, peak1, threads_run);
    fprintf(out, "# learning: %d OpenBLAS thread(s); %d warm-up iterations + %d timed whole "
                 "runs per row; gpdm rows: cap %d iterations; gplvm rows: %d iterations, "
                 "lambda 0, W off\n",
            threads_run, warm, reps, iters, giters);
    if (csv) {
        static const char *const cols[] = {
            "clip",      "mode",     "backend",   "N",          "D",           "q",
            "lambda",    "reps",     "iters",     "n_eval",     "n_failed",    "stop",
            "f_init",    "f_final",  "nll_final", "gnorm_inf",  "median_s",    "min_s",
            "q1_s",      "q3_s",     "iqr_s",     "cpu_median_s",     "ms_per_eval", "mflop_per_eval",
            "gflops",    "dgemm_gflops", "dgemm1_gflops", "frac_peak", "blas_threads",
            "deterministic"};
        gpdm_bench_csv_header(stdout, cols, (int)(sizeof cols / sizeof cols[0]));
    }
    fprintf(out, "\n%-13s %-5s %-6s %4s %3s %6s %6s %-10s %14s %10s %9s %8s %8s %9s %8s\n", "clip",
            "mode", "be", "N", "D", "iters", "evals", "stop", "L final", "median s", "IQR s",
            "ms/eval", "GFLOP/s", "of peak", "ref/cl");
    int status = 0;
    char described[4][256];
    int ndescribed = 0;
    for (int ci = 0; ci < clips.n; ci++) {
        for (int mi = 0; mi < modes.n; mi++) {
            const char *mode = modes.item[mi];
            if (!strcmp(mode, "gplvm") && !list_has(&gclips, clips.item[ci])) continue;
            double ref_median = NAN;
            for (int bi = 0; bi < backends.n; bi++) {
                row r;
                if (run_case(&cl[ci], mode, backends.item[bi], device, iters, giters, warm, reps,
                             &r)) {
                    status = 1;
                    continue;
                }
                int seen = 0;
                for (int k = 0; k < ndescribed; k++) seen |= !strcmp(described[k], r.describe);
                if (!seen && ndescribed < 4) {
                    fprintf(out, "# backend %s: %s\n", r.backend, r.describe);
                    snprintf(described[ndescribed++], sizeof described[0], "%s", r.describe);
                }
                const double fe = gpdm_bench_flops_obj(r.N, r.D, r.q, r.S, r.lambda > 0);
                const double g = fe * r.n_eval / r.st.median * 1e-9;
                const double mspe = 1e3 * r.st.median / (r.n_eval > 0 ? r.n_eval : 1);
                char ratio[32] = "";
                if (!strcmp(r.backend, "ref")) ref_median = r.st.median;
                else if (isfinite(ref_median))
                    snprintf(ratio, sizeof ratio, "%.2fx", ref_median / r.st.median);
                fprintf(out,
                        "%-13s %-5s %-6s %4d %3d %6d %6d %-10s %14.6f %10.3f %9.3f %8.3f %8.2f "
                        "%8.1f%% %8s%s\n",
                        r.clip, r.mode, r.backend, r.N, r.D, r.iterations, r.n_eval, r.stop,
                        r.f_final, r.st.median, r.st.iqr, mspe, g, 100.0 * g / peak, ratio,
                        r.deterministic ? "" : " (runs differ!)");
                if (csv)
                    gpdm_bench_csv_row(stdout,
                                       "%s,%s,%s,%d,%d,%d,%.17g,%d,%d,%d,%d,%s,%.17g,%.17g,%.17g,"
                                       "%.6g,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.6f,%.4f,%.3f,%.3f,"
                                       "%.5f,%d,%d",
                                       r.clip, r.mode, r.backend, r.N, r.D, r.q, r.lambda, r.reps,
                                       r.iterations, r.n_eval, r.n_failed, r.stop, r.f_init,
                                       r.f_final, r.nll, r.gnorm, r.st.median, r.st.min, r.st.q1,
                                       r.st.q3, r.st.iqr, r.cpu_median, mspe, fe * 1e-6, g, peak, peak1,
                                       g / peak, threads_run, r.deterministic);
                fflush(stdout);
                fflush(out);
            }
        }
    }
    for (int i = 0; i < clips.n; i++) clip_free(&cl[i]);
    return status;
}
