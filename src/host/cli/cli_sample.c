/* cli_sample: `gpdm sample` - new motions from a learned model (sample.h). */
#include <getopt.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cli/cli.h"
#include "core/gpdm_io.h"
#include "model/model_io.h"
#include "gen/sample.h"

static void usage(FILE *f)
{
    fprintf(f,
            "usage: gpdm sample MODEL -o DIR [-n CHAINS] [-T FRAMES] [options]\n"
            "\n"
            "Generates CHAINS new motions of FRAMES frames from a learned model (docs/gpdm-spec.md\n"
            "section 3): mean prediction from two training frames, trajectory optimisation,\n"
            "then Hamiltonian Monte Carlo on exp(-E/tau), one chain per motion, reconstruction\n"
            "of the poses and decoding on the model's skeleton. Writes DIR/chain_NNN.bvh (and/or\n"
            ".amc), DIR/latent.csv (the sampled latent trajectories with sigma_Y^2 and the\n"
            "distance to the nearest training pose per frame) and DIR/sample.json (settings,\n"
            "diagnostics, timings). DIR is created if missing; every file is written to a\n"
            "temporary file and renamed. Progress per HMC iteration goes to stderr.\n"
            "The same seed gives byte-identical motion files and latent.csv; chain i's files do\n"
            "not depend on the number of chains (step size and mass adapted per chain).\n"
            "\n"
            "  -o, --output DIR      output folder (required)\n"
            "  -n, --chains C        number of chains = motions (default %d)\n"
            "  -T, --frames T        frames per motion, >= 3 (default %d)\n"
            "      --tau T           temperature: 1 = the model's density, > 1 more varied\n"
            "                        (default 1; at tau 1 chains from one start frame come out\n"
            "                        nearly identical - 0.04 deg apart on 07_01 at 60 fps; tau\n"
            "                        1000-2000 with 50 HMC iterations gives 1.3-1.9 deg and\n"
            "                        stays close to the clip: docs/variety.md, gpdm crowd\n"
            "                        --variety)\n"
            "      --seed S          random seed, unsigned (default 1)\n"
            "      --start-frame K   start from training frames K, K+1 (0-based, one sequence),\n"
            "                        or 'random': a random training frame per chain (default 0)\n"
            "      --preset P        fast, balanced (default) or best: the warm-up and sampling\n"
            "                        iterations together (each chain warms up alone in all three):\n"
            "                          fast      --warmup %d --iters %d\n"
            "                          balanced  --warmup %d --iters %d\n"
            "                          best      --warmup %d --iters %d\n"
            "                        --warmup, --iters and --pool given as well override it\n"
            "                        (measured: docs/variety.md \"Presets\")\n"
            "      --time-budget S   seconds for the run up to the end of HMC (set-up, trajectory\n"
            "                        optimisation, warm-up, sampling; not the reconstruction and\n"
            "                        files): a probe times the energy of the chain batch, then\n"
            "                        the sampling iterations and, if needed, the warm-up are\n"
            "                        lowered until the predicted time fits (never below warm-up\n"
            "                        %d and %d iteration, or --draws; if even that does not fit it\n"
            "                        says so and runs those). The choice and the predicted and\n"
            "                        actual seconds go to stderr and sample.json. The counts then\n"
            "                        depend on the machine's speed and load: for results that\n"
            "                        repeat, use --seed with fixed --warmup/--iters (no budget)\n"
            "      --warmup W        HMC warm-up iterations (step size, mass matrix; default %d)\n"
            "      --pool P          pooled warm-up: P pilot chains warm up with one shared step\n"
            "                        size and mass matrix, then every chain samples with those\n"
            "                        (default 0: each chain warms up alone; sample.h)\n"
            "      --iters I         HMC sampling iterations, >= 1 (default %d)\n"
            "      --leapfrog L      leapfrog steps per iteration (default %d, jittered +-20%%)\n"
            "      --mode M          energy: joint (the GPDM's joint density, default) or markov\n"
            "                        (the paper's step-by-step form)\n"
            "      --precond P       laplace (default): HMC in coordinates whitened by the\n"
            "                        Hessian of E at each optimised trajectory (banded for\n"
            "                        markov, whole for joint; docs/variety.md \"The Laplace\n"
            "                        preconditioner\"): it moves along the directions the\n"
            "                        dynamics leave free, so the draws differ (07_01 at tau 1:\n"
            "                        3.1 cm apart instead of 0.1); off: the paper's HMC on the\n"
            "                        latents, whose draws stay at the optimised trajectory\n"
            "      --format F        bvh, amc (needs an ASF skeleton) or both (default bvh)\n"
            GPDM_CLI_PREDICTOR_HELP("")
            "      --backend B       ref (scalar C, threads) or cl (energy and reconstruction on\n"
            "                        an OpenCL device) (default ref)\n"
            "      --device SPEC     OpenCL device for --backend cl (default: GPDM_DEVICE or the\n"
            "                        first GPU)\n"
            "      --skeleton FILE   skeleton to decode on (default: the one the model names)\n"
            "      --placement P     same (every motion at the training start, default) or\n"
            "                        line (chain i at the start + i * spacing along x)\n"
            "      --spacing S       line spacing in skeleton file units (default 0 = one\n"
            "                        skeleton height)\n"
            "      --draws K         motions per chain: K states spaced over the sampling\n"
            "                        iterations, the last included (default 1: the final state)\n"
            "      --perturb P       start perturbation, in one-step predictive sd (default %g)\n"
            "      --opt-iters N     trajectory optimisation iterations (default %d)\n"
            "      --no-mass         no diagonal mass-matrix adaptation (default: adapted when\n"
            "                        warm-up >= %d)\n"
            "      --shared-step     one step size for all chains (default: per chain; shared\n"
            "                        makes each chain depend on the others)\n"
            "      --no-draws        keep no draws (less memory; no R-hat/ESS, no fallback to an\n"
            "                        earlier draw; default: kept)\n"
            "      --threads N       threads of the ref energy (default 0 = all cores)\n"
            "      --smooth S        low-pass each written latent trajectory's deviation from\n"
            "                        its optimised trajectory over time, Gaussian sd S seconds,\n"
            "                        before reconstruction (default 0: none, the paper's form;\n"
            "                        docs/variety.md)\n"
            "      --init I          start of the trajectory optimisation: mean (the mean\n"
            "                        prediction from the start frames, the paper's form,\n"
            "                        default) or training (the training path from the start\n"
            "                        frame, around its loop when the clip is cyclic)\n"
            "  -q, --quiet           print nothing on success\n"
            "  -v, --verbose         also print the set-up and, with --backend cl, the OpenCL\n"
            "                        kernels' build logs (default: kernels build silently)\n"
            "  -h, --help            this help\n"
            "\n"
            "Exit status: 0 ok, 1 bad model or failure (one line 'gpdm: ...'), 2 usage error.\n",
            GPDM_SAMPLE_CHAINS, GPDM_SAMPLE_FRAMES, GPDM_SAMPLE_FAST_WARMUP,
            GPDM_SAMPLE_FAST_ITERS, GPDM_SAMPLE_WARMUP, GPDM_SAMPLE_ITERS, GPDM_SAMPLE_BEST_WARMUP,
            GPDM_SAMPLE_BEST_ITERS, GPDM_SAMPLE_BUDGET_MIN_WARMUP, GPDM_SAMPLE_BUDGET_MIN_ITERS,
            GPDM_SAMPLE_WARMUP, GPDM_SAMPLE_ITERS, GPDM_SAMPLE_LEAPFROG, GPDM_SAMPLE_PERTURB,
            GPDM_SAMPLE_OPT_ITERS, GPDM_SAMPLE_MASS_MIN_WARMUP);
}

typedef struct prog_ctx {
    int verbosity;
} prog_ctx;

static int on_progress(void *inst, const gpdm_sample_report *r)
{
    prog_ctx *pc = inst;
    if (!strcmp(r->stage, "budget")) {
        gpdm_cli_budget_report("sample", r->budget, pc->verbosity);
        return 0;
    }
    if (pc->verbosity < 1) return 0;
    if (!strcmp(r->stage, "optimise")) {
        fprintf(stderr, "optimise %d/%d\n", r->iteration, r->total);
        return 0;
    }
    fprintf(stderr, "%-6s %5d/%d  accept %.3f  eps %.4g  div %ld (total %ld)\n", r->stage,
            r->iteration, r->total, r->mean_accept, r->eps, r->divergences, r->total_divergences);
    return 0;
}

/* What the option parsers return besides an exit status: GO_ON (the option was taken, or
 * parsing is done and the command runs), NOT_MINE (c is not one of this parser's options). */
enum { GO_ON = -1, NOT_MINE = -2 };

enum {
    O_TAU = 256,
    O_SEED,
    O_START,
    O_WARMUP,
    O_POOL,
    O_PRECOND,
    O_ITERS,
    O_LEAP,
    O_MODE,
    O_FORMAT,
    O_BACKEND,
    O_DEVICE,
    O_SKEL,
    O_PLACE,
    O_SPACING,
    O_DRAWS,
    O_PERTURB,
    O_OPTIT,
    O_NOMASS,
    O_SHARED,
    O_NODRAWS,
    O_THREADS,
    O_SMOOTH,
    O_INIT,
    O_PRESET,
    O_BUDGET
};

/* The command line of `gpdm sample`, parsed. */
typedef struct sample_cli {
    const char *out, *skel_override, *model_path;
    int verbosity;
    gpdm_sample_settings set;
    gpdm_sample_preset preset;
    int have_warmup, have_iters, have_pool; /* given explicitly: they override the preset */
} sample_cli;

/* The chains' options (sizes, start, HMC, energy) into s. */
static int parse_chain_option(int c, const char *arg, gpdm_sample_settings *s)
{
    double v;
    switch (c) {
    case 'n':
        if (!gpdm_cli_parse_int(arg, 1, 1000000, &s->chains))
            return gpdm_cli_usage_error("sample", "-n needs an integer 1 .. 1000000, got '%s'",
                                        arg);
        return GO_ON;
    case 'T':
        if (!gpdm_cli_parse_int(arg, 3, 1000000, &s->frames))
            return gpdm_cli_usage_error("sample", "-T needs an integer 3 .. 1000000, got '%s'",
                                        arg);
        return GO_ON;
    case O_TAU:
        if (!gpdm_parse_double(arg, &v) || !(v > 0))
            return gpdm_cli_usage_error("sample", "--tau needs a number > 0, got '%s'", arg);
        s->tau = v;
        return GO_ON;
    case O_SEED:
        if (!gpdm_cli_parse_seed(arg, &s->seed))
            return gpdm_cli_usage_error("sample", "--seed needs an unsigned integer, got '%s'",
                                        arg);
        return GO_ON;
    case O_START:
        if (!strcmp(arg, "random"))
            s->start_frame = GPDM_SAMPLE_START_RANDOM;
        else if (!gpdm_cli_parse_int(arg, 0, 100000000, &s->start_frame))
            return gpdm_cli_usage_error(
                "sample", "--start-frame needs a frame number >= 0 or 'random', got '%s'", arg);
        return GO_ON;
    case O_WARMUP:
        if (!gpdm_cli_parse_int(arg, 0, 100000000, &s->warmup))
            return gpdm_cli_usage_error("sample", "--warmup needs an integer >= 0, got '%s'", arg);
        return GO_ON;
    case O_POOL:
        if (!gpdm_cli_parse_int(arg, 0, 1000000, &s->pool))
            return gpdm_cli_usage_error("sample", "--pool needs chains 0 .. 1000000, got '%s'", arg);
        return GO_ON;
    case O_PRECOND:
        if (!gpdm_sample_precond_parse(arg, &s->precond))
            return gpdm_cli_usage_error("sample", "--precond must be off or laplace, got '%s'", arg);
        return GO_ON;
    case O_ITERS:
        if (!gpdm_cli_parse_int(arg, 1, 100000000, &s->iters))
            return gpdm_cli_usage_error("sample", "--iters needs an integer >= 1, got '%s'", arg);
        return GO_ON;
    case O_LEAP:
        if (!gpdm_cli_parse_int(arg, 1, 1000000, &s->leapfrog))
            return gpdm_cli_usage_error("sample", "--leapfrog needs an integer >= 1, got '%s'",
                                        arg);
        return GO_ON;
    case O_MODE:
        if (!strcmp(arg, "joint"))
            s->mode = GPDM_DYN_JOINT;
        else if (!strcmp(arg, "markov"))
            s->mode = GPDM_DYN_MARKOV;
        else
            return gpdm_cli_usage_error("sample", "--mode must be joint or markov, got '%s'", arg);
        return GO_ON;
    case O_PERTURB:
        if (!gpdm_parse_double(arg, &v) || v < 0)
            return gpdm_cli_usage_error("sample", "--perturb needs a number >= 0, got '%s'", arg);
        s->perturb = v;
        return GO_ON;
    case O_INIT:
        if (!strcmp(arg, "mean"))
            s->init = GPDM_SAMPLE_INIT_MEAN;
        else if (!strcmp(arg, "training"))
            s->init = GPDM_SAMPLE_INIT_TRAINING;
        else
            return gpdm_cli_usage_error("sample", "--init must be mean or training, got '%s'", arg);
        return GO_ON;
    case O_SMOOTH:
        if (!gpdm_parse_double(arg, &v) || !(v >= 0 && v <= 1000))
            return gpdm_cli_usage_error("sample", "--smooth needs seconds 0 .. 1000, got '%s'", arg);
        s->smooth = v; /* seconds until the model is loaded (run_sample) */
        return GO_ON;
    case O_OPTIT:
        if (!gpdm_cli_parse_int(arg, 0, 100000000, &s->opt_iters))
            return gpdm_cli_usage_error("sample", "--opt-iters needs an integer >= 0, got '%s'",
                                        arg);
        return GO_ON;
    case O_BUDGET:
        if (!gpdm_parse_double(arg, &v) || !(v > 0 && v <= GPDM_SAMPLE_BUDGET_MAX_S))
            return gpdm_cli_usage_error("sample", "--time-budget needs seconds in (0, %g], got '%s'",
                                        GPDM_SAMPLE_BUDGET_MAX_S, arg);
        s->time_budget = v;
        return GO_ON;
    case O_NOMASS: s->adapt_mass = 0; return GO_ON;
    case O_SHARED: s->per_chain = 0; return GO_ON;
    case O_NODRAWS: s->keep_draws = 0; return GO_ON;
    default: {
        const int st = gpdm_cli_parse_predictor("sample", c, arg, &s->predictor);
        return st < 0 ? NOT_MINE : st ? st : GO_ON;
    }
    }
}

/* The outputs' and the device's options (format, backend, placement, draws) into s. */
static int parse_output_option(int c, const char *arg, gpdm_sample_settings *s)
{
    double v;
    switch (c) {
    case O_FORMAT:
        if (!strcmp(arg, "bvh"))
            s->formats = GPDM_SAMPLE_FMT_BVH;
        else if (!strcmp(arg, "amc"))
            s->formats = GPDM_SAMPLE_FMT_AMC;
        else if (!strcmp(arg, "both"))
            s->formats = GPDM_SAMPLE_FMT_BVH | GPDM_SAMPLE_FMT_AMC;
        else
            return gpdm_cli_usage_error("sample", "--format must be bvh, amc or both, got '%s'",
                                        arg);
        return GO_ON;
    case O_BACKEND:
        if (!strcmp(arg, "ref"))
            s->backend = GPDM_SAMPLE_REF;
        else if (!strcmp(arg, "cl"))
            s->backend = GPDM_SAMPLE_CL;
        else
            return gpdm_cli_usage_error("sample", "--backend must be ref or cl, got '%s'", arg);
        return GO_ON;
    case O_DEVICE:
        if (strlen(arg) >= sizeof s->device)
            return gpdm_cli_usage_error("sample", "--device spec too long");
        snprintf(s->device, sizeof s->device, "%s", arg);
        return GO_ON;
    case O_PLACE:
        if (!strcmp(arg, "same"))
            s->place = GPDM_SAMPLE_PLACE_SAME;
        else if (!strcmp(arg, "line"))
            s->place = GPDM_SAMPLE_PLACE_LINE;
        else
            return gpdm_cli_usage_error("sample", "--placement must be same or line, got '%s'",
                                        arg);
        return GO_ON;
    case O_SPACING:
        if (!gpdm_parse_double(arg, &v) || v < 0)
            return gpdm_cli_usage_error("sample", "--spacing needs a number >= 0, got '%s'", arg);
        s->spacing = v;
        return GO_ON;
    case O_DRAWS:
        if (!gpdm_cli_parse_int(arg, 1, 1000000, &s->draws_out))
            return gpdm_cli_usage_error("sample", "--draws needs an integer >= 1, got '%s'", arg);
        return GO_ON;
    case O_THREADS:
        if (!gpdm_cli_parse_int(arg, 0, 16, &s->threads))
            return gpdm_cli_usage_error("sample", "--threads needs an integer 0 .. 16, got '%s'",
                                        arg);
        return GO_ON;
    default: return NOT_MINE;
    }
}

/* argv into o (defaults first). GO_ON: run the command; else the exit status (0 after
 * --help, 2 after a usage error). */
static int parse_args(int argc, char **argv, sample_cli *o)
{
    static const struct option opts[] = {{"output", required_argument, 0, 'o'},
                                         {"chains", required_argument, 0, 'n'},
                                         {"frames", required_argument, 0, 'T'},
                                         {"tau", required_argument, 0, O_TAU},
                                         {"seed", required_argument, 0, O_SEED},
                                         {"start-frame", required_argument, 0, O_START},
                                         {"warmup", required_argument, 0, O_WARMUP},
                                         {"pool", required_argument, 0, O_POOL},
                                         {"precond", required_argument, 0, O_PRECOND},
                                         {"iters", required_argument, 0, O_ITERS},
                                         {"leapfrog", required_argument, 0, O_LEAP},
                                         {"mode", required_argument, 0, O_MODE},
                                         {"format", required_argument, 0, O_FORMAT},
                                         {"backend", required_argument, 0, O_BACKEND},
                                         {"device", required_argument, 0, O_DEVICE},
                                         {"skeleton", required_argument, 0, O_SKEL},
                                         {"placement", required_argument, 0, O_PLACE},
                                         {"spacing", required_argument, 0, O_SPACING},
                                         {"draws", required_argument, 0, O_DRAWS},
                                         {"perturb", required_argument, 0, O_PERTURB},
                                         {"opt-iters", required_argument, 0, O_OPTIT},
                                         {"no-mass", no_argument, 0, O_NOMASS},
                                         {"shared-step", no_argument, 0, O_SHARED},
                                         {"no-draws", no_argument, 0, O_NODRAWS},
                                         {"threads", required_argument, 0, O_THREADS},
                                         {"smooth", required_argument, 0, O_SMOOTH},
                                         {"init", required_argument, 0, O_INIT},
                                         {"preset", required_argument, 0, O_PRESET},
                                         {"time-budget", required_argument, 0, O_BUDGET},
                                         GPDM_CLI_PREDICTOR_LONGOPTS,
                                         {"quiet", no_argument, 0, 'q'},
                                         {"verbose", no_argument, 0, 'v'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    memset(o, 0, sizeof *o);
    o->verbosity = gpdm_cli_verbosity;
    gpdm_sample_settings_init(&o->set);
    o->set.precond = GPDM_SAMPLE_PRECOND_LAPLACE; /* the command's default (--precond) */
    optind = 1;
    opterr = 0;
    int c;
    while ((c = getopt_long(argc, argv, "o:n:T:qvh", opts, NULL)) != -1) {
        int st = parse_chain_option(c, optarg, &o->set);
        if (st == NOT_MINE) st = parse_output_option(c, optarg, &o->set);
        if (st != NOT_MINE) {
            if (st != GO_ON) return st;
            o->have_warmup |= c == O_WARMUP;
            o->have_iters |= c == O_ITERS;
            o->have_pool |= c == O_POOL;
            continue;
        }
        switch (c) {
        case O_PRESET:
            if (!gpdm_sample_preset_parse(optarg, &o->preset))
                return gpdm_cli_usage_error("sample",
                                            "--preset must be fast, balanced or best, got '%s'",
                                            optarg);
            break;
        case 'o': o->out = optarg; break;
        case O_SKEL: o->skel_override = optarg; break;
        case 'q': o->verbosity = 0; break;
        case 'v': o->verbosity = 2; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("sample", "unknown or incomplete option '%s'",
                                        argv[optind - 1]);
        }
    }
    if (optind >= argc) return gpdm_cli_usage_error("sample", "no model file");
    o->model_path = argv[optind++];
    if (optind != argc)
        return gpdm_cli_usage_error("sample", "unexpected argument '%s'", argv[optind]);
    if (!o->out) return gpdm_cli_usage_error("sample", "no output folder (-o DIR)");
    /* the preset, then what was given explicitly over it (in any order on the line) */
    const gpdm_sample_settings given = o->set;
    gpdm_sample_preset_apply(&o->set, o->preset);
    if (o->have_warmup) o->set.warmup = given.warmup;
    if (o->have_iters) o->set.iters = given.iters;
    if (o->have_pool) o->set.pool = given.pool;
    gpdm_cli_kernel_logs(o->verbosity);
    return GO_ON;
}

/* The settings' consistency (--draws against --iters and --no-draws, then the library's
 * check). GO_ON, or 2 after a usage error. */
static int check_settings(const gpdm_sample_settings *set, gpdm_err *err)
{
    if (set->draws_out > set->iters)
        return gpdm_cli_usage_error("sample", "--draws %d is more than --iters %d", set->draws_out,
                                    set->iters);
    if (set->draws_out > 1 && !set->keep_draws)
        return gpdm_cli_usage_error("sample", "--draws > 1 needs kept draws (drop --no-draws)");
    gpdm_err_clear(err);
    if (gpdm_sample_settings_check(set, err))
        return gpdm_cli_usage_error("sample", "%s",
                                    err->msg + (strncmp(err->msg, "sample: ", 8) ? 0 : 8));
    return GO_ON;
}

/* The model at o->model_path and the skeleton to decode on (skel_used: its path); an AMC
 * output needs an ASF skeleton. */
static int load_inputs(const sample_cli *o, gpdm_model *m, gpdm_skel *skel,
                       char skel_used[GPDM_MODEL_PATH_MAX], gpdm_err *err)
{
    int rc = gpdm_model_io_load(o->model_path, m, err);
    if (!rc)
        rc = gpdm_sample_load_skeleton(m, o->model_path, o->skel_override, skel, skel_used, err);
    if (!rc && (o->set.formats & GPDM_SAMPLE_FMT_AMC) && skel->kind != GPDM_SKEL_ASF)
        rc = gpdm_err_set(err, GPDM_ERR_INVALID,
                          "%s: --format amc needs an ASF skeleton, the model's is a BVH",
                          o->model_path);
    return rc;
}

/* After writing: a warning per chain that fell back to an earlier state, then (unless -q)
 * the summary line, both on stderr. */
static void report_result(const sample_cli *o, const gpdm_sample_result *res)
{
    if (res->fallbacks > 0)
        for (int k = 0; k < res->M; k++)
            if (res->motion[k].fallback)
                fprintf(
                    stderr, "gpdm: warning: chain %d: its state did not reconstruct; wrote %s\n",
                    res->motion[k].chain,
                    res->motion[k].fallback == 1 ? "its last good draw" : "its optimised start");
    char pred[128];
    gpdm_gen_pred_describe(&res->predictor, pred, sizeof pred);
    if (o->verbosity > 0)
        fprintf(stderr,
                "gpdm: wrote %d motion(s) to %s (%s; predictor %s; accept mean %.3f, harmonic "
                "%.3f; %ld divergences; eps %.4g; R-hat(log p) %.4g; sigma_Y^2 mean %.4g; nearest "
                "training pose %.3f deg; %.2f s)\n",
                res->M, o->out, res->backend_desc, pred, res->hmc.mean_accept, res->hmc.hmean_accept,
                res->hmc.total_divergences, res->hmc.eps, res->rhat_logp, res->sigma2_stat.mean,
                res->nearest_stat.mean, res->t_total + res->t_write);
    if (o->verbosity > 0 && res->budget.budget_s > 0)
        fprintf(stderr,
                "gpdm: time budget %g s: warm-up %d, %d iteration(s); up to the end of HMC "
                "predicted %.2f s, took %.2f s\n",
                res->budget.budget_s, res->warmup, res->iters, res->budget.predicted_s,
                res->budget.actual_s);
}

/* Loads, samples, writes DIR and reports. Returns the exit status. */
static int run_sample(sample_cli *o, gpdm_err *err)
{
    const gpdm_sample_settings *set = &o->set;
    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_skel skel;
    memset(&skel, 0, sizeof skel);
    gpdm_sample_result res;
    gpdm_sample_result_init(&res);
    char skel_used[GPDM_MODEL_PATH_MAX];
    skel_used[0] = '\0';
    int rc = load_inputs(o, &m, &skel, skel_used, err);
    if (!rc && o->set.smooth > 0) { /* seconds -> frames of the model's rate */
        const double ft = m.codec.frame_time * m.codec.step;
        o->set.smooth /= ft > 0 ? ft : 1.0 / 120;
        if (o->set.smooth > 1000) o->set.smooth = 1000;
    }
    if (!rc && o->verbosity > 1)
        fprintf(stderr,
                "gpdm: model %s (N %d, D %d, q %d), skeleton %s; %d chains x %d frames, tau %g, "
                "warm-up %d, %d iterations x %d leapfrog steps, %s backend\n",
                o->model_path, m.N, m.D, m.q, skel_used, set->chains, set->frames, set->tau,
                set->warmup, set->iters, set->leapfrog,
                set->backend == GPDM_SAMPLE_CL ? "cl" : "ref");
    prog_ctx pc = {o->verbosity};
    o->set.progress = on_progress;
    o->set.progress_inst = &pc;
    if (!rc) rc = gpdm_sample_run(&m, set, &res, err);
    if (!rc) rc = gpdm_sample_write(o->out, o->model_path, skel_used, &m, &skel, set, &res, err);
    if (!rc) report_result(o, &res);
    gpdm_sample_result_free(&res);
    gpdm_skel_free(&skel);
    gpdm_model_free(&m);
    return rc ? gpdm_cli_fail(err) : 0;
}

int gpdm_cli_sample(int argc, char **argv)
{
    sample_cli o;
    int st = parse_args(argc, argv, &o);
    if (st != GO_ON) return st;
    gpdm_err err;
    st = check_settings(&o.set, &err);
    if (st != GO_ON) return st;
    return run_sample(&o, &err);
}
