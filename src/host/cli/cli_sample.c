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
            "                        motions (default 1)\n"
            "      --seed S          random seed, unsigned (default 1)\n"
            "      --start-frame K   start from training frames K, K+1 (0-based, one sequence),\n"
            "                        or 'random': a random training frame per chain (default 0)\n"
            "      --warmup W        HMC warm-up iterations (step size, mass matrix; default %d)\n"
            "      --iters I         HMC sampling iterations, >= 1 (default %d)\n"
            "      --leapfrog L      leapfrog steps per iteration (default %d, jittered +-20%%)\n"
            "      --mode M          energy: joint (the GPDM's joint density, default) or markov\n"
            "                        (the paper's step-by-step form)\n"
            "      --format F        bvh, amc (needs an ASF skeleton) or both (default bvh)\n"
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
            "                        warm-up >= 20)\n"
            "      --shared-step     one step size for all chains (default: per chain; shared\n"
            "                        makes each chain depend on the others)\n"
            "      --no-draws        keep no draws (less memory; no R-hat/ESS, no fallback to an\n"
            "                        earlier draw; default: kept)\n"
            "      --threads N       threads of the ref energy (default 0 = all cores)\n"
            "  -q, --quiet           print nothing on success\n"
            "  -v, --verbose         also print the set-up\n"
            "  -h, --help            this help\n"
            "\n"
            "Exit status: 0 ok, 1 bad model or failure (one line 'gpdm: ...'), 2 usage error.\n",
            GPDM_SAMPLE_CHAINS, GPDM_SAMPLE_FRAMES, GPDM_SAMPLE_WARMUP, GPDM_SAMPLE_ITERS,
            GPDM_SAMPLE_LEAPFROG, GPDM_SAMPLE_PERTURB, GPDM_SAMPLE_OPT_ITERS);
}

static int parse_int_opt(const char *s, long lo, long hi, int *out)
{
    long v;
    if (!gpdm_parse_int(s, &v) || v < lo || v > hi) return 0;
    *out = (int)v;
    return 1;
}

typedef struct prog_ctx {
    int verbosity;
} prog_ctx;

static int on_progress(void *inst, const gpdm_sample_report *r)
{
    prog_ctx *pc = inst;
    if (pc->verbosity < 1) return 0;
    if (!strcmp(r->stage, "optimise")) {
        fprintf(stderr, "optimise %d/%d\n", r->iteration, r->total);
        return 0;
    }
    fprintf(stderr, "%-6s %5d/%d  accept %.3f  eps %.4g  div %ld (total %ld)\n", r->stage,
            r->iteration, r->total, r->mean_accept, r->eps, r->divergences, r->total_divergences);
    return 0;
}

int gpdm_cli_sample(int argc, char **argv)
{
    enum {
        O_TAU = 256,
        O_SEED,
        O_START,
        O_WARMUP,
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
        O_THREADS
    };
    static const struct option opts[] = {{"output", required_argument, 0, 'o'},
                                         {"chains", required_argument, 0, 'n'},
                                         {"frames", required_argument, 0, 'T'},
                                         {"tau", required_argument, 0, O_TAU},
                                         {"seed", required_argument, 0, O_SEED},
                                         {"start-frame", required_argument, 0, O_START},
                                         {"warmup", required_argument, 0, O_WARMUP},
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
                                         {"quiet", no_argument, 0, 'q'},
                                         {"verbose", no_argument, 0, 'v'},
                                         {"help", no_argument, 0, 'h'},
                                         {0, 0, 0, 0}};
    const char *out = NULL, *skel_override = NULL, *model_path = NULL;
    int verbosity = gpdm_cli_verbosity, c;
    gpdm_sample_settings set;
    gpdm_sample_settings_init(&set);
    optind = 1;
    opterr = 0;
    while ((c = getopt_long(argc, argv, "o:n:T:qvh", opts, NULL)) != -1) {
        double v;
        switch (c) {
        case 'o': out = optarg; break;
        case 'n':
            if (!parse_int_opt(optarg, 1, 1000000, &set.chains))
                return gpdm_cli_usage_error("sample", "-n needs an integer 1 .. 1000000, got '%s'",
                                            optarg);
            break;
        case 'T':
            if (!parse_int_opt(optarg, 3, 1000000, &set.frames))
                return gpdm_cli_usage_error("sample", "-T needs an integer 3 .. 1000000, got '%s'",
                                            optarg);
            break;
        case O_TAU:
            if (!gpdm_parse_double(optarg, &v) || !(v > 0))
                return gpdm_cli_usage_error("sample", "--tau needs a number > 0, got '%s'", optarg);
            set.tau = v;
            break;
        case O_SEED: {
            char *end;
            if (!*optarg || *optarg == '-' || *optarg == '+' || *optarg == ' ')
                return gpdm_cli_usage_error("sample", "--seed needs an unsigned integer, got '%s'",
                                            optarg);
            unsigned long long sv = strtoull(optarg, &end, 0);
            if (*end)
                return gpdm_cli_usage_error("sample", "--seed needs an unsigned integer, got '%s'",
                                            optarg);
            set.seed = sv;
            break;
        }
        case O_START:
            if (!strcmp(optarg, "random"))
                set.start_frame = GPDM_SAMPLE_START_RANDOM;
            else if (!parse_int_opt(optarg, 0, 100000000, &set.start_frame))
                return gpdm_cli_usage_error(
                    "sample", "--start-frame needs a frame number >= 0 or 'random', got '%s'",
                    optarg);
            break;
        case O_WARMUP:
            if (!parse_int_opt(optarg, 0, 100000000, &set.warmup))
                return gpdm_cli_usage_error("sample", "--warmup needs an integer >= 0, got '%s'",
                                            optarg);
            break;
        case O_ITERS:
            if (!parse_int_opt(optarg, 1, 100000000, &set.iters))
                return gpdm_cli_usage_error("sample", "--iters needs an integer >= 1, got '%s'",
                                            optarg);
            break;
        case O_LEAP:
            if (!parse_int_opt(optarg, 1, 1000000, &set.leapfrog))
                return gpdm_cli_usage_error("sample", "--leapfrog needs an integer >= 1, got '%s'",
                                            optarg);
            break;
        case O_MODE:
            if (!strcmp(optarg, "joint"))
                set.mode = GPDM_DYN_JOINT;
            else if (!strcmp(optarg, "markov"))
                set.mode = GPDM_DYN_MARKOV;
            else
                return gpdm_cli_usage_error("sample", "--mode must be joint or markov, got '%s'",
                                            optarg);
            break;
        case O_FORMAT:
            if (!strcmp(optarg, "bvh"))
                set.formats = GPDM_SAMPLE_FMT_BVH;
            else if (!strcmp(optarg, "amc"))
                set.formats = GPDM_SAMPLE_FMT_AMC;
            else if (!strcmp(optarg, "both"))
                set.formats = GPDM_SAMPLE_FMT_BVH | GPDM_SAMPLE_FMT_AMC;
            else
                return gpdm_cli_usage_error("sample", "--format must be bvh, amc or both, got '%s'",
                                            optarg);
            break;
        case O_BACKEND:
            if (!strcmp(optarg, "ref"))
                set.backend = GPDM_SAMPLE_REF;
            else if (!strcmp(optarg, "cl"))
                set.backend = GPDM_SAMPLE_CL;
            else
                return gpdm_cli_usage_error("sample", "--backend must be ref or cl, got '%s'",
                                            optarg);
            break;
        case O_DEVICE:
            if (strlen(optarg) >= sizeof set.device)
                return gpdm_cli_usage_error("sample", "--device spec too long");
            snprintf(set.device, sizeof set.device, "%s", optarg);
            break;
        case O_SKEL: skel_override = optarg; break;
        case O_PLACE:
            if (!strcmp(optarg, "same"))
                set.place = GPDM_SAMPLE_PLACE_SAME;
            else if (!strcmp(optarg, "line"))
                set.place = GPDM_SAMPLE_PLACE_LINE;
            else
                return gpdm_cli_usage_error("sample", "--placement must be same or line, got '%s'",
                                            optarg);
            break;
        case O_SPACING:
            if (!gpdm_parse_double(optarg, &v) || v < 0)
                return gpdm_cli_usage_error("sample", "--spacing needs a number >= 0, got '%s'",
                                            optarg);
            set.spacing = v;
            break;
        case O_DRAWS:
            if (!parse_int_opt(optarg, 1, 1000000, &set.draws_out))
                return gpdm_cli_usage_error("sample", "--draws needs an integer >= 1, got '%s'",
                                            optarg);
            break;
        case O_PERTURB:
            if (!gpdm_parse_double(optarg, &v) || v < 0)
                return gpdm_cli_usage_error("sample", "--perturb needs a number >= 0, got '%s'",
                                            optarg);
            set.perturb = v;
            break;
        case O_OPTIT:
            if (!parse_int_opt(optarg, 0, 100000000, &set.opt_iters))
                return gpdm_cli_usage_error("sample", "--opt-iters needs an integer >= 0, got '%s'",
                                            optarg);
            break;
        case O_NOMASS: set.adapt_mass = 0; break;
        case O_SHARED: set.per_chain = 0; break;
        case O_NODRAWS: set.keep_draws = 0; break;
        case O_THREADS:
            if (!parse_int_opt(optarg, 0, 16, &set.threads))
                return gpdm_cli_usage_error("sample", "--threads needs an integer 0 .. 16, got '%s'",
                                            optarg);
            break;
        case 'q': verbosity = 0; break;
        case 'v': verbosity = 2; break;
        case 'h': usage(stdout); return 0;
        default:
            return gpdm_cli_usage_error("sample", "unknown or incomplete option '%s'",
                                        argv[optind - 1]);
        }
    }
    if (optind >= argc) return gpdm_cli_usage_error("sample", "no model file");
    model_path = argv[optind++];
    if (optind != argc)
        return gpdm_cli_usage_error("sample", "unexpected argument '%s'", argv[optind]);
    if (!out) return gpdm_cli_usage_error("sample", "no output folder (-o DIR)");
    if (set.draws_out > set.iters)
        return gpdm_cli_usage_error("sample", "--draws %d is more than --iters %d", set.draws_out,
                                    set.iters);
    if (set.draws_out > 1 && !set.keep_draws)
        return gpdm_cli_usage_error("sample", "--draws > 1 needs kept draws (drop --no-draws)");
    gpdm_err err;
    gpdm_err_clear(&err);
    if (gpdm_sample_settings_check(&set, &err))
        return gpdm_cli_usage_error("sample", "%s", err.msg + (strncmp(err.msg, "sample: ", 8) ? 0 : 8));

    gpdm_model m;
    gpdm_model_init(&m);
    gpdm_skel skel;
    memset(&skel, 0, sizeof skel);
    gpdm_sample_result res;
    gpdm_sample_result_init(&res);
    char skel_used[GPDM_MODEL_PATH_MAX];
    skel_used[0] = '\0';
    int rc = gpdm_model_io_load(model_path, &m, &err);
    if (!rc) rc = gpdm_sample_load_skeleton(&m, model_path, skel_override, &skel, skel_used, &err);
    if (!rc && (set.formats & GPDM_SAMPLE_FMT_AMC) && skel.kind != GPDM_SKEL_ASF)
        rc = gpdm_err_set(&err, GPDM_ERR_INVALID,
                          "%s: --format amc needs an ASF skeleton, the model's is a BVH",
                          model_path);
    if (rc) goto fail;
    if (verbosity > 1)
        fprintf(stderr,
                "gpdm: model %s (N %d, D %d, q %d), skeleton %s; %d chains x %d frames, tau %g, "
                "warm-up %d, %d iterations x %d leapfrog steps, %s backend\n",
                model_path, m.N, m.D, m.q, skel_used, set.chains, set.frames, set.tau, set.warmup,
                set.iters, set.leapfrog, set.backend == GPDM_SAMPLE_CL ? "cl" : "ref");
    prog_ctx pc = {verbosity};
    set.progress = on_progress;
    set.progress_inst = &pc;
    rc = gpdm_sample_run(&m, &set, &res, &err);
    if (rc) goto fail;
    rc = gpdm_sample_write(out, model_path, skel_used, &m, &skel, &set, &res, &err);
    if (rc) goto fail;
    if (res.fallbacks > 0)
        for (int o = 0; o < res.M; o++)
            if (res.motion[o].fallback)
                fprintf(stderr,
                        "gpdm: warning: chain %d: its state did not reconstruct; wrote %s\n",
                        res.motion[o].chain,
                        res.motion[o].fallback == 1 ? "its last good draw" : "its optimised start");
    if (verbosity > 0)
        fprintf(stderr,
                "gpdm: wrote %d motion(s) to %s (%s; accept mean %.3f, harmonic %.3f; %ld "
                "divergences; eps %.4g; R-hat(log p) %.4g; sigma_Y^2 mean %.4g; nearest training "
                "pose %.3f deg; %.2f s)\n",
                res.M, out, res.backend_desc, res.hmc.mean_accept, res.hmc.hmean_accept,
                res.hmc.total_divergences, res.hmc.eps, res.rhat_logp, res.sigma2_stat.mean,
                res.nearest_stat.mean, res.t_total + res.t_write);
    gpdm_sample_result_free(&res);
    gpdm_skel_free(&skel);
    gpdm_model_free(&m);
    return 0;
fail:
    gpdm_sample_result_free(&res);
    gpdm_skel_free(&skel);
    gpdm_model_free(&m);
    return gpdm_cli_fail(&err);
}
