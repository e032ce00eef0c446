/* cli_learn: `gpdm learn` - learn a GPDM from one or more motions and save the model. */
#include <getopt.h>
#include <math.h>
#include <signal.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
#include "mocap/mocap.h"
#include "model/learn.h"
#include "model/learn_ckpt.h"
#include "model/model_io.h"
#include "model/opt.h"

#define MAX_MOTIONS 256
#define CLI_STR_(x) #x
#define CLI_STR(x) CLI_STR_(x)

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm learn -a SKEL.asf -m CLIP.amc [-m CLIP2.amc ...] -o MODEL [options]\n"
            "       gpdm learn -a A.asf -m A_01.amc -a B.asf -m B_01.amc ... -o MODEL [options]\n"
            "       gpdm learn -m CLIP.bvh [-m CLIP2.bvh ...] -o MODEL [options]\n"
            "\n"
            "Learns a Gaussian process dynamical model (docs/gpdm-spec.md section 2) from the\n"
            "motions - each one a training sequence; dynamics never cross from one to the\n"
            "next - by scaled conjugate gradients from a PCA start, and saves it to MODEL\n"
            "(text, docs/model-format.md; written to a temporary file and renamed).\n"
            "Progress (iteration, objective L, |gradient|_inf, step) goes to stderr.\n"
            "\n"
            "  -a, --skeleton SKEL   ASF skeleton of the AMC motions after it (motions before\n"
            "                        the first -a take the first; default: SUBJECT.asf beside\n"
            "                        each SUBJECT_TRIAL.amc); BVH motions carry their own\n"
            "  -m, --motion FILE     training motion, .amc or .bvh; repeat for more sequences\n"
            "  -o, --output MODEL    model file to write\n"
            "  -d, --q-dim N         latent dimension q >= 1 (default 3)\n"
            "      --dofs SPEC       DOF set: 'default' (the paper's 50 of CMU's 62 channels,\n"
            "                        no hands/fingers/thumbs/toes), 'all', 'default,-lfemur',\n"
            "                        'root,lfemur.rx,...' (default: default)\n"
            "      --subsample K     keep every K-th frame (default 1)\n"
            "      --keep-first-frame  learn a motion's first frames even when they are a rest\n"
            "                        or bind pose (default: such a frame - a jump of more than\n"
            "                        4x any later step, the T-pose many BVH exports begin\n"
            "                        with - and the blend out of it are left out, and a note\n"
            "                        says so; mocap.h LEAD REST)\n"
            "      --lambda L        dynamics weight: 'balanced' = D/q (B-GPDM, default),\n"
            "                        1 (GPDM), 0 (GP-LVM, a held fixed) or any number >= 0\n"
            "      --no-w            no per-dimension scales W (the paper's model exactly;\n"
            "                        default: W learned)\n"
            "      --w-every K       0: ln W in the gradient (default %d); K > 0: W by the\n"
            "                        closed-form update every K iterations (Wang's code: 10)\n"
            "      --fix-a[=LIST]    hold the dynamics hyperparameters a1..a4: at their\n"
            "                        initial values (0.1,1,0.9,e), or at LIST = A1,A2,A3,A4\n"
            "                        where an item '-' leaves that one free\n"
            "      --fix-b[=LIST]    likewise for b1..b3 (initial 1,1,e); with W on, b1 is\n"
            "                        always held (it is redundant with W)\n"
            "      --iters N         iteration cap, >= 0 (default %d; 0 saves the PCA start)\n"
            "      --gtol G          stop when |dL/dtheta|_inf <= G (default %g)\n"
            "      --ftol F          stop when L decreases by less than F*max(1,|L|) over\n"
            "                        one step or one W-update interval (default %g)\n"
            "      --optimizer O     scg (scaled conjugate gradients) or lbfgs (L-BFGS with a\n"
            "                        strong-Wolfe line search) (default " GPDM_LEARN_OPTIMIZER ")\n"
            "      --plateau K,TOL   stop when L fell by less than TOL*max(1,|L|) over the\n"
            "                        last K iterations, e.g. "
            CLI_STR(GPDM_LEARN_PLATEAU_K_SUGGESTED) "," CLI_STR(GPDM_LEARN_PLATEAU_TOL_SUGGESTED)
            " (raise --iters so the\n"
            "                        cap does not stop first); 'off' or 0: none (default off)\n"
            "      --inducing M      sparse objective for long training sets (docs/sparse.md):\n"
            "                        both GPs on M inducing points tied to M evenly spaced\n"
            "                        frames (pairs), O(N M^2) per evaluation and no N x N\n"
            "                        matrix; M >= 2q+1; M >= N frames falls back to the exact\n"
            "                        objective with a note; 0: exact (default 0)\n"
            "      --sparse FORM     with --inducing: dtc (projected process, default) or fitc\n"
            "      --inducing-placement P\n"
            "                        with --inducing: which frames (pairs) are inducing:\n"
            "                        even (evenly spaced in time) or spread (farthest-point\n"
            "                        over the poses: rare poses get points, repeated cycles\n"
            "                        few; chosen once from Y)\n"
            "                        (default " GPDM_LEARN_INDUCING_PLACE ")\n"
            "      --backend B       objective backend: auto, ref (scalar C) or cl (OpenCL);\n"
            "                        auto (default): cl from 200 frames on when an OpenCL\n"
            "                        GPU with fp64 opens, else ref (on a CPU device the\n"
            "                        two-thread ref is faster); the last line says which\n"
            "                        ran; with --inducing the sparse objective's reference\n"
            "                        or OpenCL form, by the same rule\n"
            "      --device SPEC     OpenCL device for --backend cl (default: GPDM_DEVICE or\n"
            "                        the first GPU)\n"
            "      --threads N       host threads per evaluation of the ref backend: 1, or 2\n"
            "                        (K_Y and K_X sides at once; more act as 2); the model is\n"
            "                        bit-identical either way; auto (default): 2 when 2 or\n"
            "                        more CPUs are online, else 1\n"
            "      --seed S          random seed, recorded in the model (default 1; learning\n"
            "                        itself is deterministic)\n"
            "      --fps F           frame rate of AMC motions (default 120); given, it\n"
            "                        overrides a BVH's Frame Time too\n"
            "      --checkpoint FILE checkpoint file (default MODEL.ckpt): a model file of the\n"
            "                        best state so far plus what resuming needs; written\n"
            "                        periodically (the next two options) and on Ctrl-C /\n"
            "                        SIGTERM, removed when the run ends normally\n"
            "      --checkpoint-every N  iterations between checkpoints (default %d; 0: only\n"
            "                        on an interrupt)\n"
            "      --checkpoint-secs S  and at least S seconds between them (default %d; 0: no\n"
            "                        time rule): one is written at the first multiple of N\n"
            "                        iterations S seconds or more after the start or the\n"
            "                        previous one, so a run shorter than S writes none\n"
            "      --resume[=FILE]   continue an interrupted run from FILE (default\n"
            "                        MODEL.ckpt; a finished model works too): the set-up comes\n"
            "                        from it (only -o, --iters, --gtol, --ftol, --backend,\n"
            "                        --device, --threads and the checkpoint options may be\n"
            "                        given); the iteration count continues, --iters stays\n"
            "                        the total; it goes on from the best state so far with a\n"
            "                        fresh SCG search direction, so it is close to, not\n"
            "                        bit-identical with, an uninterrupted run\n"
            "      --info MODEL      print the summary and every term of L of a saved MODEL\n"
            "                        (as 'gpdm info MODEL'; with --json as JSON) and exit\n"
            "      --json            with --info: JSON output\n"
            "  -q, --quiet           print nothing on success\n"
            "  -v, --verbose         also print the set-up (sizes, backend) and, with --backend\n"
            "                        cl, the OpenCL kernels' build logs (default: kernels\n"
            "                        build silently)\n"
            "  -h, --help            this help\n"
            "\n"
            "Several motions make one model with one training sequence each; they may come from\n"
            "different skeletons (CMU subjects: the same bone names and DOFs, other bone\n"
            "lengths): every motion is mapped onto the FIRST motion's skeleton, the model's -\n"
            "joint angles as recorded, root translation times the ratio of the hip heights so\n"
            "that strides fit the model's legs (src/host/mocap/mocap_retarget.h), e.g.\n"
            "  gpdm learn -a 07.asf -m 07_01.amc -a 10.asf -m 10_03.amc -o walk_kick.gpdm\n"
            "  gpdm learn -m 07_01.amc -m 10_03.amc -o walk_kick.gpdm   (each SUBJECT.asf)\n"
            "Refused in one line naming both motions: skeletons with other joint names,\n"
            "hierarchy, DOFs or axes, AMC mixed with BVH, other frame rates (--fps F sets one\n"
            "rate for every motion). `gpdm crowd` spreads its agents over the sequences.\n"
            "\n"
            "Ctrl-C (SIGINT) or SIGTERM stops at the end of the current iteration, saves the\n"
            "checkpoint, prints where it is and how to resume, and exits 130 (143 for SIGTERM);\n"
            "a second Ctrl-C kills at once. MODEL is written only when the run ends.\n"
            "Exit status: 0 ok, 1 bad input or failure (one line 'gpdm: ...'; when learning\n"
            "itself fails midway, MODEL holds the last good state), 2 usage error.\n",
            GPDM_LEARN_W_EVERY, GPDM_LEARN_ITERS, GPDM_LEARN_GTOL, GPDM_LEARN_FTOL,
            GPDM_CKPT_EVERY, GPDM_CKPT_SECS);
}

/* LIST of n items, each a positive number (held at it) or '-' (free). 0 on a bad list. */
static int parse_fix(const char *arg, int n, double *vals, unsigned *mask)
{
    if (!arg) {
        *mask = (1u << n) - 1u;
        return 1;
    }
    char buf[512];
    if (strlen(arg) >= sizeof buf) return 0;
    strcpy(buf, arg);
    unsigned mk = 0;
    int i = 0;
    char *save = NULL;
    for (char *tok = strtok_r(buf, ",", &save); tok; tok = strtok_r(NULL, ",", &save), i++) {
        if (i >= n) return 0;
        if (!strcmp(tok, "-")) continue;
        double v;
        if (!gpdm_parse_double(tok, &v) || !(v > 0)) return 0;
        vals[i] = v;
        mk |= 1u << i;
    }
    if (i != n) return 0;
    *mask = mk;
    return 1;
}

/* SIGINT / SIGTERM: the handler only records the signal; the progress callback sees it at
 * the end of the iteration and cancels. SA_RESETHAND: a second one acts as usual (kills). */
static volatile sig_atomic_t g_stop_signal = 0;

static void on_stop_signal(int sig)
{
    g_stop_signal = sig;
}

static void stop_signals(int install)
{
    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = install ? on_stop_signal : SIG_DFL;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = install ? SA_RESETHAND : 0;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

typedef struct progress_ctx {
    int verbosity;
    /* test hook GPDM_TEST_INTERRUPT_AT=K (GPDM_TEST_INTERRUPT_SIG=INT|TERM|KILL): raise the
     * signal at iteration K, for deterministic interrupt tests */
    int interrupt_at, interrupt_sig;
    /* checkpoints */
    const char *ckpt_path;
    gpdm_learn_ckpt base; /* counters of earlier runs (resume) */
    double t0;
    double ckpt_secs;   /* --checkpoint-secs */
    double ckpt_last;   /* when the last periodic checkpoint was written (0: none yet) */
    int ckpt_warned;
    gpdm_learn_report last; /* the last report (iteration 0: none yet) */
} progress_ctx;

static int on_progress(void *ctx, const gpdm_learn_report *r)
{
    progress_ctx *pc = ctx;
    pc->last = *r;
    if (pc->verbosity >= 1) {
        fprintf(stderr, "iter %5d  L %.10g  |g| %.4g  step %.4g%s", r->iteration, r->f,
                r->gnorm_inf, r->step_inf, r->accepted ? "" : " (rejected)");
        if (pc->verbosity > 1) fprintf(stderr, "  W updates %d", r->w_updates);
        fputc('\n', stderr);
    }
    if (pc->interrupt_at > 0 && r->iteration == pc->interrupt_at) raise(pc->interrupt_sig);
    return g_stop_signal != 0;
}

/* The checkpoint state of model m (at the best state) after report r of this run. */
static void ckpt_state(const progress_ctx *pc, const gpdm_learn_report *r, gpdm_learn_ckpt *c)
{
    *c = pc->base;
    c->present = 1;
    if (r->iteration > 0) {
        c->n_eval = pc->base.n_eval + r->n_eval;
        c->n_failed = pc->base.n_failed + r->n_failed;
        c->w_updates = r->w_updates;
        c->beta = isfinite(r->beta) && r->beta > 0 ? r->beta : 0;
    }
    c->seconds = pc->base.seconds + (now_s() - pc->t0);
}

static int on_snapshot(void *ctx, const gpdm_model *m, const gpdm_learn_report *r)
{
    progress_ctx *pc = ctx;
    /* the time rule: a run of a second need not write its state every few iterations */
    double t = now_s();
    if (t - (pc->ckpt_last > 0 ? pc->ckpt_last : pc->t0) < pc->ckpt_secs) return 0;
    pc->ckpt_last = t;
    gpdm_learn_ckpt c;
    ckpt_state(pc, r, &c);
    gpdm_err e;
    gpdm_err_clear(&e);
    if (gpdm_learn_ckpt_save(pc->ckpt_path, m, &c, &e) && !pc->ckpt_warned) {
        fprintf(stderr, "gpdm: warning: checkpoint not saved (learning goes on): %s\n", e.msg);
        pc->ckpt_warned = 1;
    }
    return 0;
}

/* 1 when a and b name the same existing file. */
static int same_file(const char *a, const char *b)
{
    if (!strcmp(a, b)) return 1;
    struct stat sa, sb;
    return !stat(a, &sa) && !stat(b, &sb) && sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
}

static void test_hook(progress_ctx *pc)
{
    const char *at = getenv("GPDM_TEST_INTERRUPT_AT"), *sg = getenv("GPDM_TEST_INTERRUPT_SIG");
    long k;
    if (!at || !gpdm_parse_int(at, &k) || k < 1 || k > 100000000) return;
    pc->interrupt_at = (int)k;
    pc->interrupt_sig = SIGINT;
    if (sg && !strcmp(sg, "TERM")) pc->interrupt_sig = SIGTERM;
    if (sg && !strcmp(sg, "KILL")) pc->interrupt_sig = SIGKILL;
}

typedef struct learn_job {
    const char *const *skels; /* nmot: each motion's ASF (an entry NULL: guessed) */
    const char *out, *ckpt, *resume_from;
    const char *const *motions;
    int nmot, fps_given, verbosity, ckpt_every, resume;
    const gpdm_learn_settings *set;
    int iters_given, gtol_given, ftol_given, backend_given, device_given;
    gpdm_model *rm;      /* resume: the loaded state (run_learning frees it) */
    gpdm_learn_ckpt rck; /* and its checkpoint block */
    double *scale;       /* nmot: each motion's translation scale onto the model's skeleton */
    double ckpt_secs;    /* --checkpoint-secs */
} learn_job;

/* The checkpoint counters of a run from its start: a fresh ctx pc for job (its output,
 * the test hook) and hooks hk that snapshot to job->ckpt every job->ckpt_every iterations. */
static void init_run(const learn_job *job, progress_ctx *pc /* OUT */,
                     gpdm_learn_hooks *hk /* OUT */)
{
    memset(pc, 0, sizeof *pc);
    pc->verbosity = job->verbosity;
    pc->ckpt_path = job->ckpt;
    pc->ckpt_secs = job->ckpt_secs;
    gpdm_learn_ckpt_init(&pc->base);
    test_hook(pc);
    snprintf(pc->base.output, sizeof pc->base.output, "%s", job->out);
    memset(hk, 0, sizeof *hk);
    hk->snapshot_every = job->ckpt_every;
    hk->snapshot = on_snapshot;
    hk->snapshot_ctx = pc;
}

/* --resume: the loaded settings st with the options the command line may change
 * (--iters, --gtol, --ftol, --backend, --device, --threads) put in, checked. */
static int resume_settings(const learn_job *job, gpdm_learn_settings *st, gpdm_err *err)
{
    if (job->iters_given) st->max_iter = job->set->max_iter;
    if (job->gtol_given) st->gtol = job->set->gtol;
    if (job->ftol_given) st->ftol = job->set->ftol;
    if (job->backend_given) memcpy(st->backend, job->set->backend, sizeof st->backend);
    if (job->device_given) memcpy(st->device, job->set->device, sizeof st->device);
    st->threads = job->set->threads; /* not in the model file */
    return gpdm_learn_settings_check(st, err);
}

/* --resume: goes on learning m (the loaded state) from its checkpoint block job->rck. */
static int learn_resumed(const learn_job *job, gpdm_model *m, progress_ctx *pc,
                         gpdm_learn_hooks *hk, gpdm_learn_result *res /* OUT */, gpdm_err *err)
{
    gpdm_learn_ckpt ck = job->rck;
    pc->base = ck;
    snprintf(pc->base.output, sizeof pc->base.output, "%s", job->out);
    hk->resume = 1;
    hk->beta_init = ck.beta;
    hk->w_updates = ck.w_updates;
    if (job->verbosity > 1)
        fprintf(stderr, "gpdm: resuming %s at iteration %d of %d (L %.10g)%s\n", job->resume_from,
                m->iterations, m->settings.max_iter, m->objective,
                ck.present ? "" : " (a model file, not a checkpoint)");
    pc->t0 = now_s();
    return gpdm_learn_run_hooked(m, hk, on_progress, pc, res, err);
}

/* A fresh run: learns m (OUT) from the job's motion files. */
static int learn_fresh(const learn_job *job, gpdm_model *m /* OUT */, progress_ctx *pc,
                       const gpdm_learn_hooks *hk, gpdm_learn_result *res /* OUT */, gpdm_err *err)
{
    const gpdm_learn_settings *set = job->set;
    if (job->verbosity > 1)
        fprintf(stderr, "gpdm: learning from %d motion(s), q %d, lambda %s, W %s, backend %s\n",
                job->nmot, set->q, set->lambda_spec,
                set->use_w ? (set->w_every ? "closed-form" : "gradient") : "off", set->backend);
    if (job->verbosity > 1 && set->inducing > 0)
        fprintf(stderr, "gpdm: sparse objective %s, M = %d inducing points per GP, placed %s\n",
                set->sparse, set->inducing, set->inducing_place);
    pc->t0 = now_s();
    return gpdm_learn_files_each(job->skels, job->motions, job->nmot, set, job->fps_given, hk,
                                 on_progress, pc, m, res, job->scale, err);
}

/* Interrupted by a signal: m is at its best state; saves the checkpoint (not MODEL), says
 * how to resume and frees m. Returns the exit status (128 + the signal, 1 when the
 * checkpoint could not be saved). */
static int save_interrupted(const learn_job *job, gpdm_model *m, const progress_ctx *pc)
{
    int sig = g_stop_signal;
    gpdm_learn_ckpt c;
    ckpt_state(pc, &pc->last, &c);
    gpdm_err err;
    gpdm_err_clear(&err);
    int src = gpdm_learn_ckpt_save(job->ckpt, m, &c, &err);
    int iter = m->iterations;
    double f = m->objective;
    gpdm_model_free(m);
    if (src) {
        fprintf(stderr,
                "gpdm: interrupted at iteration %d; the checkpoint could not be saved: %s\n", iter,
                err.msg);
        return 1;
    }
    fprintf(stderr,
            "gpdm: interrupted at iteration %d (L %.10g); checkpoint saved to %s; continue "
            "with: gpdm learn --resume=%s -o %s\n",
            iter, f, job->ckpt, job->ckpt, job->out);
    return 128 + sig;
}

/* MODEL is saved: removes the stale checkpoint and reports how the run ended (res; resumed
 * at start_iter). Returns the exit status: 1 when the objective failed at every step. */
static int report_finished(const learn_job *job, const gpdm_model *m, const gpdm_learn_result *res,
                           const progress_ctx *pc, int start_iter)
{
    const char *out = job->out;
    if (!same_file(job->ckpt, out)) unlink(job->ckpt);
    int failed = res->status == GPDM_OPT_EVAL_FAILED;
    if (failed) {
        fprintf(stderr,
                "gpdm: learning stopped at iteration %d: the objective failed at every "
                "step tried (last: %s); %s holds the last good state (L %.10g)\n",
                m->iterations, res->last_fail[0] ? res->last_fail : "unknown", out, m->objective);
    } else if (job->verbosity > 0) {
        char resumed[64] = "";
        if (job->resume) snprintf(resumed, sizeof resumed, ", resumed at %d", start_iter);
        fprintf(
            stderr,
            "gpdm: wrote %s (N %d frames in %d sequence(s), D %d, q %d, lambda %.6g; L %.10g -> "
            "%.10g in %d iterations%s, %s, %.2f s, backend %s)\n",
            out, m->N, m->S, m->D, m->q, m->lambda, res->f_init, res->f_final, m->iterations,
            resumed, m->stop_reason, pc->base.seconds + res->seconds,
            res->backend[0] ? res->backend : m->settings.backend);
        if (m->settings.inducing > 0)
            fprintf(stderr,
                    "gpdm: note: sparse objective (%s, M = %d inducing points per GP, N %d): L is "
                    "the sparse L\n",
                    m->settings.sparse, m->settings.inducing, m->N);
        else if (!job->resume && job->set->inducing > 0)
            fprintf(stderr,
                    "gpdm: note: --inducing %d >= N = %d frames: learned with the exact "
                    "objective\n",
                    job->set->inducing, m->N);
        if (res->jitter_y > 0 || res->jitter_x > 0)
            fprintf(stderr, "gpdm: note: jitter was needed (largest %.3g on K_Y, %.3g on K_X)\n",
                    res->jitter_y, res->jitter_x);
        if (res->n_failed > 0)
            fprintf(stderr, "gpdm: note: %d evaluation(s) failed and were rejected as steps\n",
                    res->n_failed);
        if (!job->resume && m->lead_rest > 0)
            fprintf(stderr,
                    "gpdm: note: left out %d leading frame(s): a rest pose at the start (a jump "
                    "of more than %gx any later step to the next frame) and the blend out of "
                    "it (--keep-first-frame keeps them)\n",
                    m->lead_rest, GPDM_LEAD_REST_RATIO);
        for (int i = 1; !job->resume && i < job->nmot; i++)
            if (job->scale[i] != 1.0)
                fprintf(stderr,
                        "gpdm: note: %s mapped onto the skeleton of %s: joint angles as "
                        "recorded, root translation x%.4g (ratio of the hip heights)\n",
                        job->motions[i], job->motions[0], job->scale[i]);
    }
    return failed ? 1 : 0;
}

/* Learns (fresh or resumed), with Ctrl-C / SIGTERM caught, then saves MODEL (or, when
 * interrupted, the checkpoint). Returns the exit status. */
static int run_learning(const learn_job *job)
{
    gpdm_err err;
    gpdm_err_clear(&err);
    gpdm_model m;
    gpdm_model_init(&m);
    if (job->rm) { /* take over the loaded state */
        m = *job->rm;
        gpdm_model_init(job->rm);
    }
    gpdm_learn_result res;
    memset(&res, 0, sizeof res);
    progress_ctx pc;
    gpdm_learn_hooks hk;
    init_run(job, &pc, &hk);
    int start_iter = 0, rc;

    stop_signals(1);
    if (job->resume) {
        rc = resume_settings(job, &m.settings, &err);
        if (rc) {
            gpdm_model_free(&m);
            stop_signals(0);
            return gpdm_cli_fail(&err);
        }
        start_iter = m.iterations;
        rc = learn_resumed(job, &m, &pc, &hk, &res, &err);
    } else {
        rc = learn_fresh(job, &m, &pc, &hk, &res, &err);
    }
    stop_signals(0);

    if (rc == GPDM_ERR_CANCELLED && g_stop_signal) return save_interrupted(job, &m, &pc);
    if (!rc) rc = gpdm_model_io_save(job->out, &m, &err);
    if (rc) {
        gpdm_model_free(&m);
        return gpdm_cli_fail(&err);
    }
    int st = report_finished(job, &m, &res, &pc, start_iter);
    gpdm_model_free(&m);
    return st;
}

/* What the option parsers return besides an exit status: GO_ON (the option was taken, or
 * parsing is done and the command runs), NOT_MINE (c is not one of this parser's options). */
enum { GO_ON = -1, NOT_MINE = -2 };

enum {
    O_DOFS = 256,
    O_SUB,
    O_KEEPFIRST,
    O_LAMBDA,
    O_NOW,
    O_WEVERY,
    O_FIXA,
    O_FIXB,
    O_ITERS,
    O_GTOL,
    O_FTOL,
    O_BACKEND,
    O_DEVICE,
    O_SEED,
    O_FPS,
    O_INFO,
    O_JSON,
    O_CKPT,
    O_CKPT_EVERY,
    O_CKPT_SECS,
    O_RESUME,
    O_OPTIMIZER,
    O_PLATEAU,
    O_INDUCING,
    O_SPARSE,
    O_INDUCING_PLACE,
    O_THREADS
};

static const struct option opts[] = {{"skeleton", required_argument, 0, 'a'},
                                     {"motion", required_argument, 0, 'm'},
                                     {"output", required_argument, 0, 'o'},
                                     {"q-dim", required_argument, 0, 'd'},
                                     {"dofs", required_argument, 0, O_DOFS},
                                     {"subsample", required_argument, 0, O_SUB},
                                     {"keep-first-frame", no_argument, 0, O_KEEPFIRST},
                                     {"lambda", required_argument, 0, O_LAMBDA},
                                     {"no-w", no_argument, 0, O_NOW},
                                     {"w-every", required_argument, 0, O_WEVERY},
                                     {"fix-a", optional_argument, 0, O_FIXA},
                                     {"fix-b", optional_argument, 0, O_FIXB},
                                     {"iters", required_argument, 0, O_ITERS},
                                     {"gtol", required_argument, 0, O_GTOL},
                                     {"ftol", required_argument, 0, O_FTOL},
                                     {"backend", required_argument, 0, O_BACKEND},
                                     {"device", required_argument, 0, O_DEVICE},
                                     {"seed", required_argument, 0, O_SEED},
                                     {"fps", required_argument, 0, O_FPS},
                                     {"info", required_argument, 0, O_INFO},
                                     {"json", no_argument, 0, O_JSON},
                                     {"checkpoint", required_argument, 0, O_CKPT},
                                     {"checkpoint-every", required_argument, 0, O_CKPT_EVERY},
                                     {"checkpoint-secs", required_argument, 0, O_CKPT_SECS},
                                     {"resume", optional_argument, 0, O_RESUME},
                                     {"optimizer", required_argument, 0, O_OPTIMIZER},
                                     {"plateau", required_argument, 0, O_PLATEAU},
                                     {"inducing", required_argument, 0, O_INDUCING},
                                     {"sparse", required_argument, 0, O_SPARSE},
                                     {"inducing-placement", required_argument, 0, O_INDUCING_PLACE},
                                     {"threads", required_argument, 0, O_THREADS},
                                     {"quiet", no_argument, 0, 'q'},
                                     {"verbose", no_argument, 0, 'v'},
                                     {"help", no_argument, 0, 'h'},
                                     {0, 0, 0, 0}};

/* The command line of `gpdm learn`, parsed. refused: the first option --resume does not
 * allow (0: none); *_given: whether the option was on the command line. */
typedef struct learn_cli {
    const char *out, *info, *ckpt, *resume_from;
    const char *motions[MAX_MOTIONS];
    const char *skels[MAX_MOTIONS]; /* every -a, in order, and the motions given before it */
    int skel_at[MAX_MOTIONS], nskel;
    const char *mskel[MAX_MOTIONS]; /* motion i's ASF (NULL: guessed), from resolve_skeletons */
    int nmot, json, fps_given, verbosity, ckpt_every, resume, refused;
    double ckpt_secs;
    int iters_given, gtol_given, ftol_given, backend_given, device_given, place_given;
    gpdm_learn_settings set;
} learn_cli;

/* Notes option c in o: the first one --resume refuses (it takes the model's set-up from
 * the checkpoint), and which of the ones it may override were given. */
static void note_option(int c, learn_cli *o)
{
    int allowed = c == 'o' || c == 'q' || c == 'v' || c == 'h' || c == O_ITERS || c == O_GTOL ||
                  c == O_FTOL || c == O_BACKEND || c == O_DEVICE || c == O_THREADS ||
                  c == O_CKPT || c == O_CKPT_EVERY || c == O_CKPT_SECS || c == O_RESUME ||
                  c == O_INFO || c == O_JSON || c == '?' || c == ':';
    if (!o->refused && !allowed) o->refused = c;
    o->iters_given |= c == O_ITERS;
    o->gtol_given |= c == O_GTOL;
    o->ftol_given |= c == O_FTOL;
    o->backend_given |= c == O_BACKEND;
    o->device_given |= c == O_DEVICE;
    o->place_given |= c == O_INDUCING_PLACE;
}

/* --threads auto: 2 when two or more CPUs are online (the K_X side on the second), else 1. */
static int auto_threads(void)
{
    long n = sysconf(_SC_NPROCESSORS_ONLN);
    return n >= 2 ? 2 : 1;
}

/* --plateau K,TOL (or off / 0: none) into s. 0 on a bad argument. */
static int parse_plateau(const char *arg, gpdm_learn_settings *s)
{
    const char *comma = strchr(arg, ',');
    char kbuf[32];
    size_t kl = comma ? (size_t)(comma - arg) : 0;
    double v;
    if (!strcmp(arg, "off") || !strcmp(arg, "0")) {
        s->plateau_k = 0;
        s->plateau_tol = 0;
        return 1;
    }
    if (comma && kl > 0 && kl < sizeof kbuf) {
        memcpy(kbuf, arg, kl);
        kbuf[kl] = '\0';
    } else {
        kbuf[0] = '\0';
    }
    if (!kbuf[0] || !gpdm_cli_parse_int(kbuf, 1, 100000000, &s->plateau_k) ||
        !gpdm_parse_double(comma + 1, &v) || !(v > 0))
        return 0;
    s->plateau_tol = v;
    return 1;
}

/* The model's options (latent dimension, DOFs, lambda, W, held hyperparameters, seed)
 * into s. */
static int parse_model_option(int c, const char *arg, gpdm_learn_settings *s)
{
    double v;
    switch (c) {
    case 'd':
        if (!gpdm_cli_parse_int(arg, 1, 1000000, &s->q))
            return gpdm_cli_usage_error("learn", "--q-dim needs an integer >= 1, got '%s'", arg);
        return GO_ON;
    case O_DOFS:
        if (!*arg || strlen(arg) >= sizeof s->dofs)
            return gpdm_cli_usage_error("learn", "--dofs needs a DOF set");
        snprintf(s->dofs, sizeof s->dofs, "%s", arg);
        return GO_ON;
    case O_SUB:
        if (!gpdm_cli_parse_int(arg, 1, 1000000, &s->subsample))
            return gpdm_cli_usage_error("learn", "--subsample needs an integer >= 1, got '%s'",
                                        arg);
        return GO_ON;
    case O_KEEPFIRST:
        s->keep_first = 1;
        return GO_ON;
    case O_LAMBDA:
        if (strcmp(arg, "balanced") && (!gpdm_parse_double(arg, &v) || v < 0))
            return gpdm_cli_usage_error(
                "learn", "--lambda needs 'balanced' or a number >= 0, got '%s'", arg);
        snprintf(s->lambda_spec, sizeof s->lambda_spec, "%s", arg);
        return GO_ON;
    case O_NOW: s->use_w = 0; return GO_ON;
    case O_WEVERY:
        if (!gpdm_cli_parse_int(arg, 0, 1000000, &s->w_every))
            return gpdm_cli_usage_error("learn", "--w-every needs an integer >= 0, got '%s'", arg);
        return GO_ON;
    case O_FIXA:
        if (!parse_fix(arg, 4, s->a0, &s->fix_a))
            return gpdm_cli_usage_error(
                "learn", "--fix-a takes A1,A2,A3,A4 (numbers > 0 or '-'), got '%s'", arg);
        return GO_ON;
    case O_FIXB:
        if (!parse_fix(arg, 3, s->b0, &s->fix_b))
            return gpdm_cli_usage_error(
                "learn", "--fix-b takes B1,B2,B3 (numbers > 0 or '-'), got '%s'", arg);
        return GO_ON;
    case O_SEED: {
        uint64_t v;
        if (!gpdm_cli_parse_seed(arg, &v))
            return gpdm_cli_usage_error("learn", "--seed needs an unsigned integer, got '%s'", arg);
        s->seed = v;
        return GO_ON;
    }
    default: return NOT_MINE;
    }
}

/* The optimiser's options (iterations, tolerances, optimizer, plateau, backend, device)
 * into s. */
static int parse_opt_option(int c, const char *arg, gpdm_learn_settings *s)
{
    double v;
    switch (c) {
    case O_ITERS:
        if (!gpdm_cli_parse_int(arg, 0, 100000000, &s->max_iter))
            return gpdm_cli_usage_error("learn", "--iters needs an integer >= 0, got '%s'", arg);
        return GO_ON;
    case O_GTOL:
    case O_FTOL:
        if (!gpdm_parse_double(arg, &v) || v < 0)
            return gpdm_cli_usage_error("learn", "--%s needs a number >= 0, got '%s'",
                                        c == O_GTOL ? "gtol" : "ftol", arg);
        if (c == O_GTOL)
            s->gtol = v;
        else
            s->ftol = v;
        return GO_ON;
    case O_BACKEND:
        if (strcmp(arg, "ref") && strcmp(arg, "cl") && strcmp(arg, "auto"))
            return gpdm_cli_usage_error("learn", "--backend must be auto, ref or cl, got '%s'",
                                        arg);
        snprintf(s->backend, sizeof s->backend, "%s", arg);
        return GO_ON;
    case O_DEVICE:
        if (strlen(arg) >= sizeof s->device)
            return gpdm_cli_usage_error("learn", "--device spec too long");
        snprintf(s->device, sizeof s->device, "%s", arg);
        return GO_ON;
    case O_OPTIMIZER:
        if (strcmp(arg, "scg") && strcmp(arg, "lbfgs"))
            return gpdm_cli_usage_error("learn", "--optimizer must be scg or lbfgs, got '%s'", arg);
        snprintf(s->optimizer, sizeof s->optimizer, "%s", arg);
        return GO_ON;
    case O_PLATEAU:
        if (!parse_plateau(arg, s))
            return gpdm_cli_usage_error(
                "learn", "--plateau needs K,TOL (integer K >= 1, number TOL > 0) or off, got '%s'",
                arg);
        return GO_ON;
    case O_INDUCING:
        if (!gpdm_cli_parse_int(arg, 0, 100000000, &s->inducing))
            return gpdm_cli_usage_error("learn", "--inducing needs an integer M >= 0, got '%s'",
                                        arg);
        return GO_ON;
    case O_SPARSE:
        if (strcmp(arg, "dtc") && strcmp(arg, "fitc"))
            return gpdm_cli_usage_error("learn", "--sparse must be dtc or fitc, got '%s'", arg);
        snprintf(s->sparse, sizeof s->sparse, "%s", arg);
        return GO_ON;
    case O_INDUCING_PLACE:
        if (strcmp(arg, "even") && strcmp(arg, "spread"))
            return gpdm_cli_usage_error(
                "learn", "--inducing-placement must be even or spread, got '%s'", arg);
        snprintf(s->inducing_place, sizeof s->inducing_place, "%s", arg);
        return GO_ON;
    case O_THREADS:
        if (!strcmp(arg, "auto")) {
            s->threads = auto_threads();
        } else if (!gpdm_cli_parse_int(arg, 1, 1024, &s->threads)) {
            return gpdm_cli_usage_error("learn", "--threads needs auto or an integer >= 1, got "
                                                 "'%s'", arg);
        }
        return GO_ON;
    default: return NOT_MINE;
    }
}

/* The inputs', outputs' and checkpoints' options, and -q, -v, -h, into o. */
static int parse_io_option(int c, const char *arg, const char *word, learn_cli *o)
{
    double v;
    switch (c) {
    case 'a':
        if (o->nskel >= MAX_MOTIONS)
            return gpdm_cli_usage_error("learn", "at most %d skeletons", MAX_MOTIONS);
        o->skel_at[o->nskel] = o->nmot;
        o->skels[o->nskel++] = arg;
        return GO_ON;
    case 'm':
        if (o->nmot >= MAX_MOTIONS)
            return gpdm_cli_usage_error("learn", "at most %d motions", MAX_MOTIONS);
        o->motions[o->nmot++] = arg;
        return GO_ON;
    case 'o': o->out = arg; return GO_ON;
    case O_FPS:
        if (!gpdm_parse_double(arg, &v) || !(v > 0) || v > 1e6)
            return gpdm_cli_usage_error("learn", "--fps needs a number > 0, got '%s'", arg);
        o->set.fps = v;
        o->fps_given = 1;
        return GO_ON;
    case O_INFO: o->info = arg; return GO_ON;
    case O_JSON: o->json = 1; return GO_ON;
    case O_CKPT:
        if (!*arg) return gpdm_cli_usage_error("learn", "--checkpoint needs a FILE");
        o->ckpt = arg;
        return GO_ON;
    case O_CKPT_EVERY:
        if (!gpdm_cli_parse_int(arg, 0, 100000000, &o->ckpt_every))
            return gpdm_cli_usage_error("learn",
                                        "--checkpoint-every needs an integer >= 0, got '%s'", arg);
        return GO_ON;
    case O_CKPT_SECS:
        if (!gpdm_parse_double(arg, &v) || !(v >= 0) || v > 1e9)
            return gpdm_cli_usage_error("learn", "--checkpoint-secs needs a number >= 0, got '%s'",
                                        arg);
        o->ckpt_secs = v;
        return GO_ON;
    case O_RESUME:
        o->resume = 1;
        if (arg && !*arg) return gpdm_cli_usage_error("learn", "--resume= needs a FILE");
        o->resume_from = arg;
        return GO_ON;
    case 'q': o->verbosity = 0; return GO_ON;
    case 'v': o->verbosity = 2; return GO_ON;
    case 'h': usage(stdout); return 0;
    default: return gpdm_cli_usage_error("learn", "unknown or incomplete option '%s'", word);
    }
}

/* argv into o (defaults first). GO_ON: go on; else the exit status (0 after --help, 2
 * after a usage error). */
static int parse_args(int argc, char **argv, learn_cli *o)
{
    memset(o, 0, sizeof *o);
    o->verbosity = gpdm_cli_verbosity;
    o->ckpt_every = GPDM_CKPT_EVERY;
    o->ckpt_secs = GPDM_CKPT_SECS;
    gpdm_learn_settings_init(&o->set);
    o->set.threads = auto_threads();
    optind = 1;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "a:m:o:d:qvh", opts, NULL)) != -1) {
        note_option(c, o);
        int st = parse_model_option(c, optarg, &o->set);
        if (st == NOT_MINE) st = parse_opt_option(c, optarg, &o->set);
        if (st == NOT_MINE) st = parse_io_option(c, optarg, argv[optind - 1], o);
        if (st != GO_ON) return st;
    }
    /* "--resume FILE": the one word left over is the FILE */
    if (o->resume && !o->resume_from && optind == argc - 1) o->resume_from = argv[optind++];
    if (optind != argc)
        return gpdm_cli_usage_error("learn", "unexpected argument '%s'", argv[optind]);
    gpdm_cli_kernel_logs(o->verbosity);
    return GO_ON;
}

/* Each motion's ASF into o->mskel: the last -a before it, for the motions before the first
 * -a the first one (so one -a anywhere applies to every motion), none: guessed. GO_ON, or 2
 * when an -a after the first is followed by no motion (it would apply to nothing). */
static int resolve_skeletons(learn_cli *o)
{
    for (int k = 1; k < o->nskel; k++)
        if (o->skel_at[k] >= (k + 1 < o->nskel ? o->skel_at[k + 1] : o->nmot))
            return gpdm_cli_usage_error("learn",
                                        "-a %s is followed by no -m motion: give each skeleton "
                                        "before its motions (-a A.asf -m A_01.amc -a B.asf -m "
                                        "B_01.amc)",
                                        o->skels[k]);
    for (int i = 0, k = 0; i < o->nmot; i++) {
        while (k + 1 < o->nskel && o->skel_at[k + 1] <= i) k++;
        o->mskel[i] = o->nskel ? o->skels[k] : NULL;
    }
    return GO_ON;
}

/* The usage error for option refused (an opts value) given with --resume. Returns 2. */
static int refused_error(int refused)
{
    const char *name = "?";
    char sh[3] = {'-', (char)refused, 0};
    for (int i = 0; opts[i].name; i++)
        if (opts[i].val == refused) name = opts[i].name;
    return gpdm_cli_usage_error(
        "learn", "%s%s cannot be given with --resume (the set-up comes from the checkpoint)",
        refused < 256 ? sh : "--", refused < 256 ? "" : name);
}

/* --resume: the FILE (default MODEL.ckpt, in resume_buf), loaded into rm and rck; the
 * output from the checkpoint when -o is not given; the checkpoint to go on updating.
 * GO_ON, or the exit status. */
static int resolve_resume(learn_cli *o, char *resume_buf, size_t resume_size,
                          gpdm_model *rm /* OUT */, gpdm_learn_ckpt *rck /* OUT */)
{
    if (o->refused) return refused_error(o->refused);
    if (!o->resume_from) {
        if (!o->out)
            return gpdm_cli_usage_error("learn", "--resume needs a FILE, or -o MODEL to resume "
                                                 "from MODEL.ckpt");
        if (!gpdm_learn_ckpt_default_path(o->out, resume_buf, resume_size))
            return gpdm_cli_usage_error("learn", "output path too long");
        o->resume_from = resume_buf;
    }
    gpdm_err e;
    gpdm_err_clear(&e);
    if (gpdm_learn_ckpt_load(o->resume_from, rm, rck, &e)) return gpdm_cli_fail(&e);
    if (!o->out) { /* the output recorded in the checkpoint */
        if (!rck->output[0]) {
            gpdm_model_free(rm);
            return gpdm_cli_usage_error("learn", "%s names no output model: give -o MODEL",
                                        o->resume_from);
        }
        o->out = rck->output;
    }
    /* a checkpoint goes on being updated where it is (a plain model never is) */
    if (!o->ckpt && rck->present) o->ckpt = o->resume_from;
    return GO_ON;
}

/* The checkpoint path (default MODEL.ckpt, in ckpt_buf), which must not be the output
 * model (then rm is freed). GO_ON, or 2 after a usage error. */
static int resolve_checkpoint(learn_cli *o, char *ckpt_buf, size_t ckpt_size, gpdm_model *rm)
{
    if (!o->ckpt) {
        if (!gpdm_learn_ckpt_default_path(o->out, ckpt_buf, ckpt_size))
            return gpdm_cli_usage_error("learn", "output path too long");
        o->ckpt = ckpt_buf;
    }
    if (same_file(o->ckpt, o->out)) {
        gpdm_model_free(rm);
        return gpdm_cli_usage_error("learn", "--checkpoint must not be the output model");
    }
    return GO_ON;
}

int gpdm_cli_learn(int argc, char **argv)
{
    learn_cli o;
    int st = parse_args(argc, argv, &o);
    if (st != GO_ON) return st;
    if (o.info) return gpdm_cli_info_model(o.info, o.json);
    char ckpt_buf[GPDM_MODEL_PATH_MAX + 8], resume_buf[GPDM_MODEL_PATH_MAX];
    gpdm_learn_ckpt rck;
    gpdm_learn_ckpt_init(&rck);
    gpdm_model rm;
    gpdm_model_init(&rm);
    if (o.resume) {
        st = resolve_resume(&o, resume_buf, sizeof resume_buf, &rm, &rck);
        if (st != GO_ON) return st;
    } else {
        if (o.nmot == 0) return gpdm_cli_usage_error("learn", "no training motion (-m FILE)");
        if (!o.out) return gpdm_cli_usage_error("learn", "no output model (-o MODEL)");
        if (o.set.inducing > 0 && o.set.inducing < 2 * o.set.q + 1)
            return gpdm_cli_usage_error("learn",
                                        "--inducing %d is too few for q = %d: at least 2q + 1 = "
                                        "%d (the dynamics inputs have 2q dimensions), or 0 for "
                                        "the exact objective",
                                        o.set.inducing, o.set.q, 2 * o.set.q + 1);
        if (o.set.inducing == 0 && strcmp(o.set.sparse, "dtc"))
            return gpdm_cli_usage_error("learn", "--sparse %s needs --inducing M", o.set.sparse);
        if (o.set.inducing == 0 && o.place_given)
            return gpdm_cli_usage_error("learn", "--inducing-placement %s needs --inducing M",
                                        o.set.inducing_place);
        st = resolve_skeletons(&o);
        if (st != GO_ON) return st;
    }
    st = resolve_checkpoint(&o, ckpt_buf, sizeof ckpt_buf, &rm);
    if (st != GO_ON) return st;
    double scale[MAX_MOTIONS];
    for (int i = 0; i < MAX_MOTIONS; i++)
        scale[i] = 1.0;
    learn_job job = {o.mskel,        o.out,         o.ckpt,       o.resume_from, o.motions,
                     o.nmot,         o.fps_given,   o.verbosity,  o.ckpt_every,  o.resume,
                     &o.set,         o.iters_given, o.gtol_given, o.ftol_given,  o.backend_given,
                     o.device_given, &rm,           rck,          scale,         o.ckpt_secs};
    st = run_learning(&job);
    gpdm_model_free(&rm);
    return st;
}
